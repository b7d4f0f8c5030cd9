//! `[inputs.detections] udp`: a detector that only sends. One JSON detection per datagram
//! (`{"frame":N,"id":K,"u":U,"v":V,"sigma_px":S}`, as `?DETECT` takes it) is handed to the
//! runtime's [`Locator::detect`], the same path as `?DETECT` (located against the recent EOs,
//! then the fusion loop's tracker). A datagram that does not parse, or a detection that is
//! refused, is counted and logged (the first at `warn`, the others at `debug`): UDP has no
//! one to answer.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use podd_core::track::Detection;
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;

use crate::service::config::Config;
use crate::service::server::Locator;

/// Largest datagram read; a detection is under 100 bytes.
const MAX_DATAGRAM: usize = 2048;

/// Binds `[inputs.detections] udp` (if configured) and starts its reader on the current
/// runtime.
pub async fn start(
    config: &Config,
    locator: Arc<dyn Locator>,
) -> std::io::Result<Option<JoinHandle<()>>> {
    let Some(d) = &config.inputs.detections else {
        return Ok(None);
    };
    let socket = UdpSocket::bind(d.udp).await?;
    tracing::info!("detections on udp {}", socket.local_addr()?);
    Ok(Some(tokio::spawn(read(socket, locator))))
}

async fn read(socket: UdpSocket, locator: Arc<dyn Locator>) {
    let bad = AtomicU64::new(0);
    let mut buf = vec![0u8; MAX_DATAGRAM];
    loop {
        let n = match socket.recv_from(&mut buf).await {
            Ok((n, _)) => n,
            Err(e) => {
                tracing::debug!("inputs.detections: {e}");
                continue;
            }
        };
        let res = serde_json::from_slice::<Detection>(&buf[..n])
            .map_err(|e| e.to_string())
            .and_then(|d| locator.detect(d).map_err(|e| e.to_string()));
        if let Err(e) = res {
            if bad.fetch_add(1, Ordering::Relaxed) == 0 {
                tracing::warn!("inputs.detections: a datagram refused: {e} (later ones at debug)");
            } else {
                tracing::debug!("inputs.detections: {e}");
            }
        }
    }
}

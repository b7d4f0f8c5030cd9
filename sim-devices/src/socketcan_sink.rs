//! CAN output of `podsim run` on a SocketCAN interface (e.g. `vcan0`), where the kernel has CAN.
//!
//! podsim opens one raw socket on the interface through `drivers`' [`SocketCanLink`] (no
//! filters, kernel receive timestamps moved onto `CLOCK_MONOTONIC` by a [`SharedOffset`]) and
//! writes every simulated frame (encoder TPDOs, heartbeats, trigger reports, podsim's SYNC
//! unless the host produces it) at its delivery time. `rig.json` says
//! `{"transport": "socketcan", "iface": …}`.
//!
//! * **Send time**: [`CanSink::send`] returns `CLOCK_MONOTONIC` read right after `write(2)`
//!   returned, not the kernel's loopback stamp (reading that back would need
//!   `CAN_RAW_RECV_OWN_MSGS` and a receive per send). On vcan the frame is echoed to the other
//!   sockets inside the `write` call, so this is at most the syscall's return path late.
//! * **Own frames**: the socket keeps the kernel default `CAN_RAW_RECV_OWN_MSGS = 0`, so the
//!   frames podsim writes are looped back to every *other* socket on the host (podd, candump)
//!   but never to podsim's own receive thread: only other nodes' frames reach
//!   [`CanSink::subscribe`], as `can.sync_from_host` needs.
//! * **Host frames**: their time is the kernel's receive stamp on podsim's socket
//!   (`SO_TIMESTAMPING` software RX, `CLOCK_REALTIME` → `CLOCK_MONOTONIC`). On vcan that is the
//!   instant the sender's frame was looped through the stack, the same instant podd's own SYNC
//!   socket reports for its SYNC; `sent_host_ns` is `None` (SocketCAN carries no sender stamp).

use std::sync::Arc;

use drivers::can::socketcan_link::{SocketCanLink, interface_is_up};
use drivers::clock::{SharedOffset, monotonic_ns};
use protocols::can::CanFrame;

use crate::can_sink::{CanSink, HostFrame};
use crate::error::SimError;

/// Why a SocketCAN interface could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum SocketCanSinkError {
    /// `socket(AF_CAN)` fails: the kernel has no CAN.
    #[error(
        "CAN interface {iface}: this kernel has no SocketCAN (socket(AF_CAN) fails); \
         omit --can-iface / transports.can_iface to use the datagram CAN bus"
    )]
    NoAfCan {
        /// The interface asked for.
        iface: String,
    },
    /// No network interface of that name.
    #[error(
        "CAN interface {iface} does not exist (for a virtual bus: \
         `ip link add dev {iface} type vcan && ip link set up {iface}`)"
    )]
    NoInterface {
        /// The interface asked for.
        iface: String,
    },
    /// The interface exists but is down.
    #[error("CAN interface {iface} is down (`ip link set up {iface}`)")]
    Down {
        /// The interface asked for.
        iface: String,
    },
    /// Opening or configuring the socket failed.
    #[error("CAN interface {iface}: {source}")]
    Io {
        /// The interface asked for.
        iface: String,
        /// The error.
        source: std::io::Error,
    },
    /// The runtime driving the socket could not be built.
    #[error("CAN interface {iface}: runtime: {source}")]
    Runtime {
        /// The interface asked for.
        iface: String,
        /// The error.
        source: std::io::Error,
    },
}

/// A SocketCAN interface driven from podsim's (synchronous) threads. Its runtime has one worker
/// thread of its own, which drives the socket (and the receive task once subscribed).
pub struct SocketCanSink {
    rt: tokio::runtime::Runtime,
    link: Arc<SocketCanLink>,
}

impl SocketCanSink {
    /// Open `iface` (which must exist and be up).
    pub fn open(iface: &str) -> Result<Self, SocketCanSinkError> {
        let iface_s = || iface.to_string();
        if !drivers::can::af_can_available() {
            return Err(SocketCanSinkError::NoAfCan { iface: iface_s() });
        }
        if iface.is_empty()
            || iface.contains('/')
            || !std::path::Path::new("/sys/class/net").join(iface).exists()
        {
            return Err(SocketCanSinkError::NoInterface { iface: iface_s() });
        }
        if !interface_is_up(iface) {
            return Err(SocketCanSinkError::Down { iface: iface_s() });
        }
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("podsim-socketcan")
            .enable_io()
            .enable_time()
            .build()
            .map_err(|source| SocketCanSinkError::Runtime { iface: iface_s(), source })?;
        // The tokio socket registers with the runtime's reactor: open it inside the runtime.
        let link = rt
            .block_on(async { SocketCanLink::open(iface, &[], false, SharedOffset::default()) })
            .map_err(|source| SocketCanSinkError::Io { iface: iface_s(), source })?;
        Ok(Self { rt, link: Arc::new(link) })
    }

    /// The interface name.
    pub fn interface(&self) -> &str {
        self.link.interface()
    }
}

impl CanSink for SocketCanSink {
    /// Nothing to send: the host's kernel loopback stamped its SYNC when it left.
    fn confirm(&mut self, _h: &HostFrame, _wire_mono_ns: i64) -> Result<(), SimError> {
        Ok(())
    }

    fn send(&mut self, frame: &CanFrame, _wire_mono_ns: i64) -> Result<i64, SimError> {
        let link = &self.link;
        self.rt.block_on(link.send(frame)).map_err(|source| SimError::Bus {
            id: frame.id(),
            iface: link.interface().to_string(),
            source,
        })?;
        Ok(monotonic_ns())
    }

    fn carries_wire_time(&self) -> bool {
        false
    }

    fn describe(&self) -> serde_json::Value {
        serde_json::json!({
            "transport": "socketcan",
            "iface": self.link.interface(),
        })
    }

    fn subscribe(
        &mut self,
        mut on_frame: Box<dyn FnMut(HostFrame) + Send>,
    ) -> Result<(), SimError> {
        let link = self.link.clone();
        self.rt.spawn(async move {
            loop {
                match link.recv().await {
                    // No SYNC socket is open, so nothing comes back flagged as our own.
                    Ok((rx, _step)) if !rx.own => on_frame(HostFrame {
                        frame: rx.frame,
                        sent_host_ns: None,
                        rx_host_ns: rx.rx_mono_ns,
                        reply_to: None,
                    }),
                    Ok(_) => {}
                    Err(e) => {
                        eprintln!(
                            "podsim: receiving on CAN interface {} failed, no more host frames: {e}",
                            link.interface()
                        );
                        return;
                    }
                }
            }
        });
        Ok(())
    }
}

//! CAN output of `podsim run` on the `drivers` datagram CAN bus (hosts without SocketCAN).
//!
//! podsim joins the bus directory as one endpoint and sends every simulated frame (SYNC,
//! encoder TPDOs, heartbeats, trigger reports, error frames) at its delivery time; podd joins the
//! same directory under another name (`rig.json`: `{"transport": "datagram", "bus_dir": …}`).
//! With `can.sync_from_host` podsim also listens: every frame another endpoint sends is handed
//! to the real-time bus ([`CanSink::subscribe`]), which answers the host's SYNCs.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use drivers::can::datagram::DatagramEndpoint;
use protocols::can::CanFrame;

use crate::error::SimError;

/// A frame another endpoint put on the bus, as podsim's CAN endpoint received it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HostFrame {
    /// The frame.
    pub frame: CanFrame,
    /// When the sender put it on the bus, host `CLOCK_MONOTONIC` ns, where the transport says
    /// (the datagram bus carries the sender's send stamp).
    pub sent_host_ns: Option<i64>,
    /// When podsim received it, host `CLOCK_MONOTONIC` ns.
    pub rx_host_ns: i64,
    /// Where a confirmation of it goes (the datagram bus: the sender's endpoint).
    pub reply_to: Option<std::net::SocketAddr>,
}

/// Where `run` puts CAN frames: the datagram CAN bus ([`DatagramSink`]) or a
/// SocketCAN interface ([`crate::socketcan_sink::SocketCanSink`]).
pub trait CanSink: Send {
    /// Send a frame now; returns the host `CLOCK_MONOTONIC` send time, ns.
    /// Put `frame` on the bus; `wire_mono_ns` is when the model bus had its last bit
    /// (`CLOCK_MONOTONIC`). Returns the frame's time as the bus stamps it: the datagram bus
    /// carries `wire_mono_ns` (clamped to the send instant), so a late sending thread does not
    /// move the frame on the wire; SocketCAN stamps frames itself (the send instant).
    fn send(&mut self, frame: &CanFrame, wire_mono_ns: i64) -> Result<i64, SimError>;
    /// Whether frames carry the model's wire time (`send`'s `wire_mono_ns`) rather than the
    /// send instant: the model bus may then run behind real time
    /// ([`crate::host_sync_bus::MODEL_LAG_NS`]) without moving a frame on the wire.
    fn carries_wire_time(&self) -> bool;
    /// What `rig.json` says about this sink (`{"transport": …}`).
    fn describe(&self) -> serde_json::Value;
    /// From now on hand every frame other endpoints send to `on_frame` (called from the sink's
    /// own receive thread). Used with `can.sync_from_host`.
    fn subscribe(&mut self, on_frame: Box<dyn FnMut(HostFrame) + Send>) -> Result<(), SimError>;
    /// The host's SYNC `h` had its last bit on the model bus at `wire_mono_ns`: tell its sender,
    /// as a CAN controller's transmit confirmation does. The datagram bus sends a confirmation
    /// datagram ([`drivers::can::datagram`]); SocketCAN's kernel loopback already stamped it.
    fn confirm(&mut self, h: &HostFrame, wire_mono_ns: i64) -> Result<(), SimError>;
}

/// A datagram-bus endpoint driven from podsim's (synchronous) threads. Its runtime has one
/// worker thread of its own, which drives the socket (and the receive task once subscribed).
pub struct DatagramSink {
    rt: tokio::runtime::Runtime,
    ep: Arc<DatagramEndpoint>,
    bus_dir: PathBuf,
    name: String,
}

impl DatagramSink {
    /// Join the bus in `bus_dir` as `name`.
    pub fn join(bus_dir: &Path, name: &str) -> Result<Self, SimError> {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("podsim-can")
            .enable_io()
            .enable_time()
            .build()?;
        let ep = Arc::new(rt.block_on(DatagramEndpoint::join(bus_dir, name))?);
        Ok(Self { rt, ep, bus_dir: bus_dir.to_path_buf(), name: name.to_string() })
    }
}

impl CanSink for DatagramSink {
    fn confirm(&mut self, h: &HostFrame, wire_mono_ns: i64) -> Result<(), SimError> {
        if let Some(to) = h.reply_to {
            self.rt.block_on(self.ep.confirm(&h.frame, wire_mono_ns, to))?;
        }
        Ok(())
    }

    fn send(&mut self, frame: &CanFrame, wire_mono_ns: i64) -> Result<i64, SimError> {
        Ok(self.rt.block_on(self.ep.send_stamped(frame, wire_mono_ns))?)
    }

    fn carries_wire_time(&self) -> bool {
        true
    }

    fn describe(&self) -> serde_json::Value {
        serde_json::json!({
            "transport": "datagram",
            "bus_dir": self.bus_dir,
            "podsim_endpoint": self.name,
        })
    }

    fn subscribe(
        &mut self,
        mut on_frame: Box<dyn FnMut(HostFrame) + Send>,
    ) -> Result<(), SimError> {
        // From now on this endpoint is the bus model that places the host's SYNCs: say so, so
        // that the host's driver waits for each SYNC's confirmation (its wire time).
        self.ep.announce_sync_confirmations()?;
        let ep = self.ep.clone();
        self.rt.spawn(async move {
            loop {
                match ep.recv().await {
                    Ok(rx) => on_frame(HostFrame {
                        frame: rx.wire.frame,
                        sent_host_ns: Some(rx.wire.sender_mono_ns),
                        rx_host_ns: rx.rx_mono_ns,
                        reply_to: Some(rx.from),
                    }),
                    Err(e) => {
                        eprintln!("podsim: datagram CAN receive failed, no more host frames: {e}");
                        return;
                    }
                }
            }
        });
        Ok(())
    }
}

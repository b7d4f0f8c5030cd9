//! The CAN task: open the transport, deliver frames and error events, send frames and SYNC,
//! recover from interface down/up without a restart.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::Duration;

use protocols::can::CanFrame;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::MissedTickBehavior;

use super::bus_error::BusErrorInfo;
use super::datagram::DatagramEndpoint;
use super::filter::CanFilter;
use super::link::{CanLink, LinkError};
use super::received::{Received, StampSource};
use super::socketcan_link::{SocketCanLink, interface_is_up};
use crate::backoff::{Backoff, OutageTracker};
use crate::clock::{ClockStep, SharedOffset, monotonic_ns};
use crate::serial::DisconnectReason;

/// How often the transport's state (interface up) is checked.
pub const HEALTH_PERIOD: Duration = Duration::from_millis(100);

/// Which transport to use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TransportConfig {
    /// A SocketCAN interface such as `can0` or `vcan0`.
    SocketCan {
        /// Interface name.
        interface: String,
    },
    /// A datagram bus (see [`super::datagram`]).
    Datagram {
        /// The bus directory.
        bus_dir: PathBuf,
        /// This endpoint's unique name on the bus.
        name: String,
    },
}

/// Periodic SYNC production (CiA 301 SYNC, COB-ID 0x080).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncConfig {
    /// Period between SYNCs.
    pub period: Duration,
    /// With `Some(n)` (CiA 301: 2..=240) each SYNC carries a one-byte counter 1..=n, wrapping
    /// back to 1; with `None` SYNC has no data.
    pub counter_overflow: Option<u8>,
}

/// Configuration of one CAN task.
#[derive(Debug, Clone)]
pub struct CanConfig {
    /// The transport.
    pub transport: TransportConfig,
    /// Acceptance filters (empty = all frames).
    pub filters: Vec<CanFilter>,
    /// SYNC production, if this node is the SYNC producer.
    pub sync: Option<SyncConfig>,
    /// First recovery delay.
    pub backoff_initial: Duration,
    /// Largest recovery delay.
    pub backoff_max: Duration,
}

impl CanConfig {
    /// A config with no filters, no SYNC, 20 ms…500 ms back-off.
    pub fn new(transport: TransportConfig) -> Self {
        Self {
            transport,
            filters: Vec::new(),
            sync: None,
            backoff_initial: Duration::from_millis(20),
            backoff_max: Duration::from_millis(500),
        }
    }
}

/// What a CAN task reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CanEvent {
    /// The transport opened for the first time.
    Up {
        /// Interface or endpoint name.
        name: String,
    },
    /// A data or remote frame.
    Frame(Received),
    /// An error frame, classified.
    BusError {
        /// What it says.
        info: BusErrorInfo,
        /// When it was received, `CLOCK_MONOTONIC` ns.
        rx_mono_ns: i64,
    },
    /// A SYNC we sent; `sample_mono_ns` is its kernel loopback stamp (SocketCAN) or send time
    /// (datagram bus): the sample instant of synchronous PDOs.
    SyncSent {
        /// Counter byte, if configured.
        counter: Option<u8>,
        /// Sample instant, `CLOCK_MONOTONIC` ns.
        sample_mono_ns: i64,
        /// How the instant was taken.
        stamp: StampSource,
    },
    /// The transport failed (interface down, removed, …).
    Down {
        /// Why.
        reason: DisconnectReason,
        /// When noticed, `CLOCK_MONOTONIC` ns.
        at_mono_ns: i64,
    },
    /// The transport is back.
    Recovered {
        /// Outage length, ns.
        outage_ns: i64,
        /// Outages so far.
        outages: u64,
    },
    /// `CLOCK_REALTIME` stepped; kernel stamps around it are suspect.
    ClockStep(ClockStep),
}

/// Handle to a running CAN task.
#[derive(Debug)]
pub struct CanHandle {
    tx: mpsc::Sender<CanFrame>,
    task: JoinHandle<()>,
}

impl CanHandle {
    /// Queue a frame for sending (dropped while the transport is down).
    pub async fn send(&self, frame: CanFrame) -> Result<(), CanClosed> {
        self.tx.send(frame).await.map_err(|_| CanClosed)
    }
    /// Tells the task to end (closing the outgoing channel): it closes the transport at its
    /// next wake-up, at once while up, after the current back-off sleep while down. Returns
    /// the task to await.
    pub fn close(self) -> JoinHandle<()> {
        drop(self.tx);
        self.task
    }

    /// [`CanHandle::close`] without waiting for the task.
    pub fn shutdown(self) {
        drop(self.close());
    }
}

/// The CAN task has ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("CAN task has ended")]
pub struct CanClosed;

/// Start a CAN task; events go to `events`. Realtime kernel stamps are converted with `offset`.
pub fn spawn_can(
    config: CanConfig,
    offset: SharedOffset,
    events: mpsc::Sender<CanEvent>,
) -> CanHandle {
    let (tx, rx) = mpsc::channel(256);
    let task = tokio::spawn(run(config, offset, events, rx));
    CanHandle { tx, task }
}

async fn open(config: &CanConfig, offset: &SharedOffset) -> Result<(CanLink, String), LinkError> {
    match &config.transport {
        TransportConfig::SocketCan { interface } => {
            if !interface_is_up(interface) {
                return Err(LinkError::Io(std::io::Error::from_raw_os_error(libc::ENETDOWN)));
            }
            let l = SocketCanLink::open(
                interface,
                &config.filters,
                config.sync.is_some(),
                offset.clone(),
            )?;
            Ok((CanLink::SocketCan(l), interface.clone()))
        }
        TransportConfig::Datagram { bus_dir, name } => {
            let endpoint = DatagramEndpoint::join(bus_dir, name).await?;
            Ok((CanLink::Datagram { endpoint, filters: config.filters.clone() }, name.clone()))
        }
    }
}

fn reason_of(e: &LinkError, name: &str) -> DisconnectReason {
    let LinkError::Io(io) = e;
    if io.raw_os_error() == Some(libc::ENETDOWN) {
        DisconnectReason::InterfaceDown { interface: name.to_owned() }
    } else {
        DisconnectReason::Io { errno: io.raw_os_error(), message: io.to_string() }
    }
}

/// The SYNC frame with counter `c`.
pub fn sync_frame(counter: Option<u8>) -> CanFrame {
    match counter {
        Some(c) => CanFrame::standard(super::SYNC_ID, &[c]),
        None => CanFrame::standard(super::SYNC_ID, &[]),
    }
    .expect("SYNC id and length are valid")
}

/// CiA 301 SYNC counter: 1..=overflow, then back to 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncCounter {
    overflow: Option<u8>,
    next: u8,
}

impl SyncCounter {
    /// A counter wrapping after `overflow` (None: no counter).
    pub fn new(overflow: Option<u8>) -> Self {
        Self { overflow, next: 1 }
    }
    /// The next counter value.
    pub fn advance(&mut self) -> Option<u8> {
        let max = self.overflow?.max(1);
        let c = self.next;
        self.next = if c >= max { 1 } else { c + 1 };
        Some(c)
    }
}

async fn run(
    config: CanConfig,
    offset: SharedOffset,
    events: mpsc::Sender<CanEvent>,
    mut outgoing: mpsc::Receiver<CanFrame>,
) {
    let mut backoff = Backoff::new(config.backoff_initial, config.backoff_max, 2.0);
    let mut outages = OutageTracker::default();
    let mut counter = SyncCounter::new(config.sync.and_then(|s| s.counter_overflow));
    let mut announced = false;
    loop {
        let (link, name) = match open(&config, &offset).await {
            Ok(l) => l,
            Err(e) => {
                if !announced && backoff.attempts() == 0 {
                    tracing::warn!(error = %e, "CAN open failed");
                }
                // drain frames queued while down: a CAN bus does not hold them either
                while outgoing.try_recv().is_ok() {}
                tokio::time::sleep(backoff.next_delay()).await;
                if events.is_closed() || outgoing.is_closed() {
                    return;
                }
                continue;
            }
        };
        backoff.reset();
        let ev = match outages.up(monotonic_ns()) {
            Some(outage_ns) => CanEvent::Recovered { outage_ns, outages: outages.outages() },
            None => CanEvent::Up { name: name.clone() },
        };
        announced = true;
        if events.send(ev).await.is_err() {
            return;
        }
        let err = match serve(&config, &link, &events, &mut outgoing, &mut counter).await {
            Some(e) => e,
            None => return,
        };
        drop(link);
        let now = monotonic_ns();
        outages.down(now);
        let reason = reason_of(&err, &name);
        tracing::warn!(%reason, "CAN transport lost");
        if events.send(CanEvent::Down { reason, at_mono_ns: now }).await.is_err() {
            return;
        }
        tokio::time::sleep(backoff.next_delay()).await;
        if outgoing.is_closed() {
            return;
        }
    }
}

async fn serve(
    config: &CanConfig,
    link: &CanLink,
    events: &mpsc::Sender<CanEvent>,
    outgoing: &mut mpsc::Receiver<CanFrame>,
    counter: &mut SyncCounter,
) -> Option<LinkError> {
    let mut ticker = config.sync.map(|s| {
        let mut t = tokio::time::interval(s.period);
        t.set_missed_tick_behavior(MissedTickBehavior::Skip);
        t
    });
    let mut health = tokio::time::interval(HEALTH_PERIOD);
    health.set_missed_tick_behavior(MissedTickBehavior::Delay);
    // SYNCs sent whose loopback stamp is still to come (SocketCAN)
    let mut pending: VecDeque<(Option<u8>, CanFrame)> = VecDeque::new();
    loop {
        let tick = async {
            match ticker.as_mut() {
                Some(t) => {
                    t.tick().await;
                }
                None => std::future::pending::<()>().await,
            }
        };
        tokio::select! {
            r = link.recv() => {
                let (rx, step) = match r { Ok(x) => x, Err(e) => return Some(e) };
                if let Some(step) = step {
                    events.send(CanEvent::ClockStep(step)).await.ok()?;
                }
                let ev = if let Some(info) = BusErrorInfo::from_frame(&rx.frame) {
                    CanEvent::BusError { info, rx_mono_ns: rx.rx_mono_ns }
                } else if rx.own {
                    // own SYNC loopback (MSG_CONFIRM): pair it with the pending SYNC of that content
                    match pending.iter().position(|(_, f)| *f == rx.frame) {
                        Some(i) => {
                            let (c, _) = pending.remove(i).expect("index valid");
                            pending.drain(..i); // older ones lost their loopback
                            // On the wire when sent (the datagram bus's own send stamp; the
                            // kernel's loopback stamp on SocketCAN), not when read back.
                            CanEvent::SyncSent {
                                counter: c,
                                sample_mono_ns: rx.wire_mono_ns(),
                                stamp: rx.stamp,
                            }
                        }
                        None => continue, // its pending entry was already dropped (queue cap)
                    }
                } else {
                    CanEvent::Frame(rx)
                };
                events.send(ev).await.ok()?;
            }
            () = tick => {
                let c = counter.advance();
                let f = sync_frame(c);
                match link.send_sync(&f).await {
                    Ok(Some(t)) => {
                        events.send(CanEvent::SyncSent { counter: c, sample_mono_ns: t, stamp: StampSource::Userspace }).await.ok()?;
                    }
                    Ok(None) => {
                        pending.push_back((c, f));
                        if pending.len() > 64 {
                            pending.pop_front();
                        }
                    }
                    Err(e) => return Some(e),
                }
            }
            _ = health.tick() => {
                if let Err(e) = link.check() {
                    return Some(e);
                }
            }
            f = outgoing.recv() => {
                let f = f?;
                if let Err(e) = link.send(&f).await {
                    return Some(e);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sync_counter_wraps_cia301() {
        let mut c = SyncCounter::new(Some(3));
        let v: Vec<_> = (0..7).map(|_| c.advance().unwrap()).collect();
        assert_eq!(v, vec![1, 2, 3, 1, 2, 3, 1]);
        assert_eq!(SyncCounter::new(None).advance(), None);
        assert_eq!(sync_frame(Some(7)).data(), &[7]);
        assert_eq!(sync_frame(None).id(), 0x080);
    }
}

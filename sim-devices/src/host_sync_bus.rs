//! The CAN bus of `podsim run` when the host produces SYNC (`can.sync_from_host = true`).
//!
//! The serial streams and podsim's own SYNCs are generated up to 400 ms ahead, but nobody knows
//! in advance when the host will send a SYNC, so in this mode one thread owns the
//! [`CanBusModel`] and steps it in real time:
//!
//! * the generator feeds it each window's producers (heartbeats, the trigger board's exposure
//!   and PPS reports) as it generates them ([`BusInput::Feed`]); the bus never runs past what
//!   was fed;
//! * podsim's CAN endpoint hands it every frame another endpoint sends ([`BusInput::Host`]).
//!   A SYNC (COB-ID 0x080, standard, data frame, 0 or 1 byte: the optional CiA 301 counter) is
//!   mapped onto the GPS timebase through the run's host↔truth mapping,
//!   `gps = start + (mono − mono₀)`, at the host's stamp of it (the datagram's send stamp; the
//!   receive time where a transport carries none). That stamp is taken as the end of the
//!   SYNC's last bit on a free bus — what it means on SocketCAN too, where the host's stamp is
//!   the transmit-complete loopback, and what the datagram bus promises its SYNC producer (the
//!   send time is the sample instant) — so the SYNC is queued with [`CanBusModel::host_sync`]
//!   one SYNC frame time (DLC 0; a counter byte's extra bits are not modelled) earlier. It then
//!   arbitrates like any frame (a frame already on the bus delays it, by up to one frame); the
//!   encoders sample the true gimbal angles when its last bit arrives and queue their TPDOs
//!   after the configured reply delay. Other host frames are counted and ignored;
//! * frames are delivered no earlier than their model time and sent when their last bit is
//!   due (TPDOs, heartbeats, trigger reports). The host's SYNC is the host's: it is logged and,
//!   on the datagram bus, confirmed to its sender with its model last bit
//!   ([`CanSink::confirm`], the bus's counterpart of SocketCAN's transmit loopback), so a SYNC
//!   a frame held back is stamped at its true wire time, not the host's send.
//!
//! Without host SYNCs the encoders stay silent (CiA 301 synchronous PDOs are sent only on
//! SYNC); heartbeats and trigger reports go on. Truth: `can.log`, `encoders.csv` (sample instant
//! = the SYNC's last bit on the model bus) and `host_sync.csv` (every SYNC taken from the host).

use std::collections::VecDeque;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

use protocols::can::CanFrame;

use crate::devices::can_bus::{BusFrame, CanBusModel, CanMessage};
use crate::devices::gnss::PpsEdge;
use crate::devices::trigger::{Exposure, TriggerModel};
use crate::error::SimError;
use crate::faults::FaultSchedule;
use drivers::clock::monotonic_ns;

use crate::can_sink::{CanSink, HostFrame};
use crate::wire::Encoders;
use crate::world::World;

/// How far the model bus runs behind real time, ns. A host SYNC reaches podsim some time after
/// its stamp (the datagram, podsim's receive thread, this thread's wake-up: ~0.1 ms idle, ms
/// under load); the frames the model delivered in between would otherwise hold the SYNC back,
/// and the encoders would sample after the instant the host stamped — a truth no real bus
/// produces, since the stamp is when the SYNC was on the wire. Running the model this far
/// behind lets a SYNC that arrives within it take its place at its stamp; every frame is still
/// stamped with its wire time (the datagram carries it), so only podsim's delivery is later.
/// A SYNC that arrives later still is placed when the bus is next free, and counted
/// ([`HostSyncCounts::host_syncs_late`]). Only on a sink that carries wire times
/// ([`CanSink::carries_wire_time`]): SocketCAN stamps frames when they are sent, so there the
/// model keeps to real time.
pub const MODEL_LAG_NS: i64 = 5_000_000;

/// Longest wait between two looks at the stop flag, ns.
const MAX_WAIT_NS: i64 = 20_000_000;

/// How often the truth files are flushed, ns.
const FLUSH_EVERY_NS: i64 = 50_000_000;

/// What the real-time bus is told.
#[derive(Debug)]
pub enum BusInput {
    /// The generator's producers up to `until_gps_ns`.
    Feed {
        /// Everything up to here has been fed, GPS ns.
        until_gps_ns: i64,
        /// Exposures of the window (the trigger board reports them).
        exposures: Vec<Exposure>,
        /// PPS edges of the window (the board latches them).
        pps: Vec<PpsEdge>,
    },
    /// A frame another endpoint sent.
    Host(HostFrame),
}

/// What the real-time bus did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct HostSyncCounts {
    /// Host SYNCs queued on the model bus.
    pub host_syncs: u64,
    /// Of those, SYNCs that reached podsim after the model bus had passed their stamp with
    /// another frame ([`MODEL_LAG_NS`]): they went on the model bus late, and the encoders'
    /// truth samples with them.
    pub host_syncs_late: u64,
    /// Host frames that were not a SYNC, or a SYNC before the scenario start (ignored).
    pub host_frames_ignored: u64,
    /// Frames podsim sent (TPDOs, heartbeats, trigger reports, error frames).
    pub frames_sent: u64,
    /// Latest podsim sent a frame after its last bit was due on the model bus, less the
    /// model's lag ([`MODEL_LAG_NS`]), ns (how far a busy machine held the emulator back; the datagram bus
    /// still carries the due time).
    pub max_late_ns: i64,
}

/// Whether `f` is a CANopen SYNC: COB-ID 0x080, standard data frame, no data or the one-byte
/// counter (CiA 301).
pub fn is_sync(f: &CanFrame) -> bool {
    f.id() == u32::from(drivers::can::SYNC_ID)
        && !f.is_extended()
        && !f.is_remote()
        && !f.is_error()
        && f.len() <= 1
}

/// The real-time bus: model, world, outputs.
pub struct HostSyncBus {
    /// The world (truth at the sample instants).
    pub world: World,
    /// The trigger board's clock (for the PPS reports).
    pub trigger: TriggerModel,
    /// The faults (encoder silent, bus-off, error frames, duplicates).
    pub faults: FaultSchedule,
    /// The bus model, built not to produce SYNC.
    pub bus: CanBusModel,
    /// CAN frame encoder.
    pub enc: Box<dyn Encoders + Send>,
    /// Where frames go, and host frames come from.
    pub sink: Box<dyn CanSink>,
    /// Host `CLOCK_MONOTONIC` of the scenario start, ns.
    pub mono0_ns: i64,
}

struct Truth {
    can_log: std::io::BufWriter<std::fs::File>,
    encoders: std::io::BufWriter<std::fs::File>,
    syncs: std::io::BufWriter<std::fs::File>,
}

impl HostSyncBus {
    fn gps(&self, mono_ns: i64) -> i64 {
        self.world.start_gps_ns + (mono_ns - self.mono0_ns)
    }

    /// How far the model runs behind real time ([`MODEL_LAG_NS`] when the sink carries wire
    /// times, else 0).
    fn lag_ns(&self) -> i64 {
        if self.sink.carries_wire_time() { MODEL_LAG_NS } else { 0 }
    }

    fn mono(&self, gps_ns: i64) -> i64 {
        self.mono0_ns + (gps_ns - self.world.start_gps_ns)
    }

    /// Run until `stop` or `end_gps_ns`, writing `can.log`, `encoders.csv` and
    /// `host_sync.csv` into `truth_dir`. `inputs` must be the channel the generator feeds and
    /// the sink's subscription sends into.
    pub fn run(
        mut self,
        inputs: Receiver<BusInput>,
        end_gps_ns: Option<i64>,
        truth_dir: &Path,
        stop: &AtomicBool,
    ) -> Result<HostSyncCounts, SimError> {
        let file = |name: &str| -> std::io::Result<std::io::BufWriter<std::fs::File>> {
            Ok(std::io::BufWriter::new(std::fs::File::create(truth_dir.join(name))?))
        };
        let mut truth = Truth {
            can_log: file("can.log")?,
            encoders: file("encoders.csv")?,
            syncs: file("host_sync.csv")?,
        };
        writeln!(truth.encoders, "{}", crate::emit::ENCODERS_HEADER)?;
        writeln!(truth.syncs, "sent_host_ns,rx_host_ns,stamp_gps_ns,counter,handled_host_ns")?;
        let mut counts = HostSyncCounts::default();
        let mut fed_until = self.world.start_gps_ns;
        // Delivered frames waiting for their last bit, in delivery order.
        let mut outbox: VecDeque<BusFrame> = VecDeque::new();
        // The host's SYNC frames queued on the model bus with the model's counter, in order
        // (logged as the host sent them).
        let mut host_frames: VecDeque<(u64, HostFrame)> = VecDeque::new();
        let mut inputs_open = true;
        let mut last_flush_ns = monotonic_ns();
        loop {
            if stop.load(Ordering::SeqCst) {
                break;
            }
            let now_ns = monotonic_ns();
            // The truth on disk follows real time.
            if now_ns - last_flush_ns >= FLUSH_EVERY_NS {
                truth.can_log.flush()?;
                truth.encoders.flush()?;
                truth.syncs.flush()?;
                last_flush_ns = now_ns;
            }
            if end_gps_ns.is_some_and(|e| self.gps(now_ns) >= e) {
                break;
            }
            // The model's "now", behind real time by the lag.
            let now_gps = self.gps(now_ns) - self.lag_ns();
            // Deliver every frame that starts by then (never past what the generator fed).
            let mut fresh =
                self.bus.deliver(&self.world, (now_gps + 1).min(fed_until), &self.faults);
            if !fresh.is_empty() {
                outbox.extend(fresh.drain(..));
                outbox.make_contiguous().sort_by_key(|f| f.delivered_gps_ns);
            }
            while outbox.front().is_some_and(|f| f.delivered_gps_ns <= now_gps) {
                let f = outbox.pop_front().expect("non-empty");
                self.put(&f, &mut host_frames, &mut truth, &mut counts)?;
            }
            // Sleep until the next frame is due or can start, or an input arrives.
            let mut wake_gps = now_gps + MAX_WAIT_NS;
            if let Some(f) = outbox.front() {
                wake_gps = wake_gps.min(f.delivered_gps_ns);
            }
            if let Some(t) = self.bus.next_start_ns().filter(|&t| t < fed_until) {
                wake_gps = wake_gps.min(t);
            }
            let wait_ns = (self.mono(wake_gps + self.lag_ns()) - monotonic_ns()).max(0);
            let timeout = Duration::from_nanos(wait_ns as u64);
            if !inputs_open {
                std::thread::sleep(timeout);
                continue;
            }
            let first = match inputs.recv_timeout(timeout) {
                Ok(i) => i,
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => {
                    inputs_open = false;
                    continue;
                }
            };
            let mut next = Some(first);
            while let Some(input) = next {
                match input {
                    BusInput::Feed { until_gps_ns, exposures, pps } => {
                        self.bus.queue(&self.trigger, until_gps_ns, &exposures, &pps, &self.faults);
                        fed_until = fed_until.max(until_gps_ns);
                    }
                    BusInput::Host(h) => {
                        self.on_host(&h, &mut host_frames, &mut truth, &mut counts)?;
                    }
                }
                next = inputs.try_recv().ok();
            }
        }
        truth.can_log.flush()?;
        truth.encoders.flush()?;
        truth.syncs.flush()?;
        Ok(counts)
    }

    fn on_host(
        &mut self,
        h: &HostFrame,
        host_frames: &mut VecDeque<(u64, HostFrame)>,
        truth: &mut Truth,
        counts: &mut HostSyncCounts,
    ) -> Result<(), SimError> {
        // When the bus took it: frames the bus put on the wire before this (those starting by
        // the last delivery) may hold the SYNC back — podsim's own lateness, recorded as truth.
        let handled_host_ns = monotonic_ns();
        let sent = h.sent_host_ns.unwrap_or(h.rx_host_ns);
        let stamp_gps = self.gps(sent);
        if !is_sync(&h.frame) || stamp_gps < self.world.start_gps_ns {
            counts.host_frames_ignored += 1;
            return Ok(());
        }
        let ready_gps = stamp_gps - self.bus.frame_ns(&CanMessage::Sync { counter: 0 });
        if self.bus.busy_until_ns() > ready_gps {
            // A frame the model already delivered overlaps its place (or a frame was on the
            // bus then: the SYNC would have waited on a real bus too — counted alike).
            counts.host_syncs_late += 1;
        }
        let model_counter = self.bus.host_sync(ready_gps);
        host_frames.push_back((model_counter, *h));
        counts.host_syncs += 1;
        let counter = h.frame.data().first().map(|c| c.to_string()).unwrap_or_default();
        writeln!(truth.syncs, "{sent},{},{stamp_gps},{counter},{handled_host_ns}", h.rx_host_ns)?;
        Ok(())
    }

    fn put(
        &mut self,
        f: &BusFrame,
        host_frames: &mut VecDeque<(u64, HostFrame)>,
        truth: &mut Truth,
        counts: &mut HostSyncCounts,
    ) -> Result<(), SimError> {
        let (frame, t) = match f.msg {
            // The host's SYNC is already on the wire: log it at its model last bit.
            // (A duplicated-frames fault delivers it twice: logged twice, sent by nobody.)
            CanMessage::Sync { counter } => {
                while host_frames.front().is_some_and(|(c, _)| *c < counter) {
                    host_frames.pop_front();
                }
                match host_frames.front() {
                    Some((c, h)) if *c == counter => {
                        let t = self.mono(f.delivered_gps_ns);
                        // The sender learns when its SYNC was on the wire (held back by a
                        // frame already on the bus, or placed late: the truth either way).
                        self.sink.confirm(h, t)?;
                        (h.frame, t)
                    }
                    _ => return Ok(()),
                }
            }
            _ => {
                let frame = self.enc.can(&f.msg)?;
                let due = self.mono(f.delivered_gps_ns);
                counts.max_late_ns = counts.max_late_ns.max(monotonic_ns() - due - self.lag_ns());
                let t = self.sink.send(&frame, due)?;
                counts.frames_sent += 1;
                (frame, t)
            }
        };
        let line = crate::emit::can_log_line(t, &frame)?;
        writeln!(truth.can_log, "{line}")?;
        crate::emit::write_encoder_row(&mut truth.encoders, f)?;
        Ok(())
    }
}

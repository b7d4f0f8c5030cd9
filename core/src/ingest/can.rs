//! Gimbal-bus CAN frames → engine inputs.
//!
//! Encoder TPDOs answer a SYNC: the sample instant is the SYNC's own kernel timestamp, not the
//! TPDO's arrival. Frames carry their wire times (kernel or sender stamps), and on a busy host
//! they are read late — a SYNC podd sent itself may be handled before the previous SYNC's
//! answers are read — so the adapter keeps the recent SYNC times and stamps each position value
//! with the latest SYNC on the wire before it (a TPDO more than `max_sync_age_ns` after every
//! recent SYNC is stamped with its own time and counted). Trigger-board reports go through the board's
//! [`TriggerTracker`] (counter and clock unwrapping); the board's boot-up message resets the
//! tracker and tells fusion ([`Input::TriggerRestart`]).

use protocols::can::CanFrame;
use protocols::canopen::profile::{Axis as CanAxis, GimbalCanProfile, PodCanMessage};
use protocols::canopen::{CanOpenMessage, NmtState};
use protocols::pulse::PulseKind;
use protocols::trigger::TriggerTracker;

use crate::clock::{BoardNs, HostNs};
use crate::fusion::engine::{Axis, Input};

/// Counters of the CAN adapter.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CanIngestStats {
    /// SYNC frames seen.
    pub syncs: u64,
    /// Encoder positions stamped with their SYNC.
    pub positions: u64,
    /// Encoder positions with no recent SYNC (stamped on arrival).
    pub positions_without_sync: u64,
    /// Encoder positions per axis (azimuth, elevation), with or without SYNC.
    pub positions_by_axis: [u64; 2],
    /// Trigger-board reports.
    pub trigger_reports: u64,
    /// Trigger-board boot-up messages (restarts).
    pub trigger_restarts: u64,
    /// Error frames.
    pub error_frames: u64,
    /// Frames of no configured device.
    pub undecoded: u64,
}

/// SYNC times kept for pairing (at 1 kHz SYNC, 16 ms of read lateness).
const RECENT_SYNCS: usize = 16;

/// Wire stamps kept to find the frame before a trigger report (a few ms of a busy bus).
const RECENT_WIRE_STAMPS: usize = 64;

/// Stateful CAN → input adapter.
#[derive(Debug)]
pub struct CanIngest {
    profile: GimbalCanProfile,
    tracker: Option<TriggerTracker>,
    /// Wire times of the recent SYNCs, oldest first.
    recent_syncs_ns: std::collections::VecDeque<i64>,
    max_sync_age_ns: i64,
    /// Wire stamps of the recent frames on the bus (any frame, podd's own SYNCs included), in
    /// the order they were handed over — not always wire order: podd's own SYNCs are known at
    /// once, other nodes' frames when read.
    recent_wire_ns: std::collections::VecDeque<i64>,
    stats: CanIngestStats,
}

impl CanIngest {
    /// An adapter for the bus described by `profile`.
    pub fn new(profile: GimbalCanProfile, max_sync_age_ns: i64) -> Self {
        let tracker = profile.trigger_tracker();
        Self {
            profile,
            tracker,
            recent_syncs_ns: std::collections::VecDeque::new(),
            max_sync_age_ns,
            recent_wire_ns: std::collections::VecDeque::new(),
            stats: CanIngestStats::default(),
        }
    }

    /// Counters.
    pub fn stats(&self) -> CanIngestStats {
        self.stats
    }

    /// A SYNC this host transmitted, with its loopback kernel timestamp (when podd is the SYNC
    /// producer the received copy is not needed).
    pub fn on_own_sync(&mut self, host_ns: HostNs) {
        self.note_wire(host_ns.ns());
        self.push_sync(host_ns.ns());
    }

    /// A frame was on the wire at `host_ns`.
    fn note_wire(&mut self, host_ns: i64) {
        if self.recent_wire_ns.len() >= RECENT_WIRE_STAMPS {
            self.recent_wire_ns.pop_front();
        }
        self.recent_wire_ns.push_back(host_ns);
    }

    /// How long after the latest recent frame stamped before it a frame at `host_ns` was on the
    /// wire (None: none known).
    fn bus_idle_before(&self, host_ns: i64) -> Option<i64> {
        let before = self.recent_wire_ns.iter().copied().filter(|&t| t < host_ns).max();
        before.map(|b| host_ns - b)
    }

    fn push_sync(&mut self, host_ns: i64) {
        self.stats.syncs += 1;
        if self.recent_syncs_ns.len() >= RECENT_SYNCS {
            self.recent_syncs_ns.pop_front();
        }
        self.recent_syncs_ns.push_back(host_ns);
    }

    /// The latest recent SYNC at or before `t_ns`, if within `max_sync_age_ns`.
    fn sync_before(&self, t_ns: i64) -> Option<i64> {
        self.recent_syncs_ns
            .iter()
            .rev()
            .copied()
            .filter(|&s| s <= t_ns)
            .max()
            .filter(|&s| t_ns - s <= self.max_sync_age_ns)
    }

    /// A received frame with its host receive time; appends the inputs it carries.
    pub fn on_frame(&mut self, host_rx: HostNs, frame: &CanFrame, out: &mut Vec<Input>) {
        let host_rx_ns = host_rx.ns();
        self.note_wire(host_rx_ns);
        match self.profile.decode(frame) {
            PodCanMessage::CanOpen(CanOpenMessage::Sync { .. }) => {
                self.push_sync(host_rx_ns);
                out.push(Input::BusSync { host_ns: host_rx });
            }
            PodCanMessage::CanOpen(CanOpenMessage::Heartbeat {
                node,
                state: NmtState::BootUp,
                ..
            }) if self.tracker.as_ref().is_some_and(|t| t.node() == node) => {
                // The board rebooted: its tracker forgets the old counter and clock (the
                // tracker's own boot-up handling), and fusion re-anchors.
                if let Some(tr) = self.tracker.as_mut() {
                    let _ = tr.feed(frame);
                }
                self.stats.trigger_restarts += 1;
                out.push(Input::TriggerRestart);
            }
            PodCanMessage::EncoderPosition { axis, angle_rad, .. } => {
                let t = match self.sync_before(host_rx_ns) {
                    Some(s) => {
                        self.stats.positions += 1;
                        s
                    }
                    None => {
                        self.stats.positions_without_sync += 1;
                        host_rx_ns
                    }
                };
                let axis = match axis {
                    CanAxis::Azimuth => Axis::Azimuth,
                    CanAxis::Elevation => Axis::Elevation,
                };
                self.stats.positions_by_axis[usize::from(axis == Axis::Elevation)] += 1;
                out.push(Input::Encoder { axis, host_ns: HostNs(t), angle_rad });
            }
            PodCanMessage::TriggerExposure { .. } | PodCanMessage::TriggerPps { .. } => {
                self.stats.trigger_reports += 1;
                let bus_idle_ns = self.bus_idle_before(host_rx_ns);
                if let Some(tr) = self.tracker.as_mut()
                    && let Ok(Some(p)) = tr.feed(frame)
                {
                    out.push(match p.kind {
                        PulseKind::Exposure => Input::TriggerExposure {
                            board_ns: BoardNs(p.time_ns),
                            counter: p.sequence,
                            exposure_ns: p.exposure_ns.unwrap_or(0),
                            host_rx_ns: host_rx,
                            bus_idle_ns,
                        },
                        PulseKind::Pps => {
                            Input::TriggerPps { board_ns: BoardNs(p.time_ns), host_rx_ns: host_rx }
                        }
                    });
                }
            }
            PodCanMessage::ErrorFrame { .. } => self.stats.error_frames += 1,
            PodCanMessage::Undecoded { .. } => self.stats.undecoded += 1,
            PodCanMessage::CanOpen(_) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocols::trigger::{ExposureReport, TriggerMessage};

    /// The board's exposure report (1 ms strobe).
    fn exposure_report(node: u8, board_time_us: u32, frame_counter: u16) -> CanFrame {
        TriggerMessage::Exposure(ExposureReport { board_time_us, frame_counter, exposure_us: 1000 })
            .encode(node)
            .unwrap()
    }

    #[test]
    fn the_trigger_boards_boot_up_resets_its_tracker_and_tells_fusion() {
        let profile = GimbalCanProfile::default();
        let node = profile.trigger_node;
        let mut ing = CanIngest::new(profile, 20_000_000);
        let report = |us: u32, counter: u16| exposure_report(node, us, counter);
        let mut out = Vec::new();
        ing.on_frame(HostNs(0), &report(4_000_000_000, 65_000), &mut out);
        ing.on_frame(HostNs(1), &report(4_000_040_000, 65_001), &mut out);
        // Boot-up (0x700 + node, data 00): the tracker forgets, fusion is told.
        let boot = CanFrame::standard(0x700 + u16::from(node), &[0]).unwrap();
        ing.on_frame(HostNs(2), &boot, &mut out);
        ing.on_frame(HostNs(3), &report(1_000_000, 0), &mut out);
        let kinds: Vec<_> = out
            .iter()
            .map(|i| match i {
                Input::TriggerExposure { board_ns, counter, .. } => Some((board_ns.ns(), *counter)),
                Input::TriggerRestart => None,
                other => panic!("unexpected {other:?}"),
            })
            .collect();
        // After the restart the board time and counter start again (not a forward wrap of
        // 2^32 µs and 2^16 frames).
        assert_eq!(
            kinds,
            vec![
                Some((4_000_000_000_000, 65_000)),
                Some((4_000_040_000_000, 65_001)),
                None,
                Some((1_000_000_000, 0)),
            ]
        );
        assert_eq!(ing.stats().trigger_restarts, 1);
        // Another node's boot-up is not the board's.
        ing.on_frame(HostNs(4), &CanFrame::standard(0x701, &[0]).unwrap(), &mut out);
        assert_eq!(ing.stats().trigger_restarts, 1);
    }

    /// Each exposure report says how long after the frame before it (by wire stamp, whatever
    /// order the frames were handed over in) it was on the wire: the host clock leaves out the
    /// ones another frame may have held back.
    #[test]
    fn an_exposure_report_carries_the_bus_idle_time_before_it() {
        let profile = GimbalCanProfile::default();
        let node = profile.trigger_node;
        let tpdo = CanFrame::standard(0x180 + u16::from(profile.azimuth.node), &[0; 4]).unwrap();
        let mut ing = CanIngest::new(profile, 20_000_000);
        let report = |us: u32, counter: u16| exposure_report(node, us, counter);
        let mut out = Vec::new();
        // The first frame on the bus: nothing known before it.
        ing.on_frame(HostNs(1_000_000), &report(10, 0), &mut out);
        // A TPDO at 2 ms, the next report 90 µs later (held behind it, maybe).
        ing.on_frame(HostNs(2_000_000), &tpdo, &mut out);
        ing.on_frame(HostNs(2_090_000), &report(40_010, 1), &mut out);
        // podd's own SYNC at 3.5 ms is handed over before a report stamped at 3.0 ms (other
        // nodes' frames come when read): the report's predecessor is the 2.09 ms report.
        ing.on_own_sync(HostNs(3_500_000));
        ing.on_frame(HostNs(3_000_000), &report(80_010, 2), &mut out);
        let idle: Vec<_> = out
            .iter()
            .filter_map(|i| match i {
                Input::TriggerExposure { bus_idle_ns, host_rx_ns, .. } => {
                    Some((host_rx_ns.ns(), *bus_idle_ns))
                }
                _ => None,
            })
            .collect();
        assert_eq!(
            idle,
            vec![(1_000_000, None), (2_090_000, Some(90_000)), (3_000_000, Some(910_000))]
        );
    }

    #[test]
    fn a_position_read_after_the_next_sync_is_stamped_with_its_own_sync() {
        let profile = GimbalCanProfile::default();
        let tpdo = CanFrame::standard(
            0x180 + u16::from(profile.azimuth.node),
            &(1u32 << 18).to_le_bytes(),
        )
        .unwrap();
        let mut ing = CanIngest::new(profile, 20_000_000);
        let mut out = Vec::new();
        // SYNC k at 10 ms, SYNC k+1 at 15 ms handled first; then k's answer (on the wire at
        // 10.3 ms) and k+1's (15.3 ms) are read.
        ing.on_own_sync(HostNs(10_000_000));
        ing.on_own_sync(HostNs(15_000_000));
        ing.on_frame(HostNs(10_300_000), &tpdo, &mut out);
        ing.on_frame(HostNs(15_300_000), &tpdo, &mut out);
        // One before any kept SYNC, one long after: stamped on their own time, counted.
        ing.on_frame(HostNs(9_000_000), &tpdo, &mut out);
        ing.on_frame(HostNs(90_000_000), &tpdo, &mut out);
        let stamps: Vec<i64> = out
            .iter()
            .map(|i| match i {
                Input::Encoder { host_ns, .. } => host_ns.ns(),
                other => panic!("unexpected {other:?}"),
            })
            .collect();
        assert_eq!(stamps, vec![10_000_000, 15_000_000, 9_000_000, 90_000_000]);
        assert_eq!(ing.stats().positions, 2);
        assert_eq!(ing.stats().positions_without_sync, 2);
    }
}

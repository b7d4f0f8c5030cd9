//! The CAN bus as a discrete-event model: SYNC producer, two CiA 406 encoders answering SYNC,
//! heartbeats, the trigger board's exposure and PPS reports, error frames and bus-off.
//!
//! Frames wait in a queue from their ready time; whenever the bus is free the lowest identifier
//! among the ready frames wins arbitration and occupies the bus for its bit time (standard frame:
//! 47 + 8·DLC bits plus worst-case stuff bits ⌊(34 + 8·DLC − 1)/4⌋, at the configured bit rate).
//! An encoder samples its shaft when the SYNC's last bit arrives and queues its TPDO after a
//! reply delay drawn in [min, max]. The SYNC producer is the model itself, or the host
//! ([`CanBusModel::host_sync`], driven in real time by [`crate::host_sync_bus`]); `step` =
//! `queue` (producers) + `deliver` (arbitration), which that real-time bus calls separately.

use rand::rngs::StdRng;

use super::{
    encoder::EncoderModel,
    gnss::PpsEdge,
    trigger::{Exposure, TriggerModel},
    uniform,
};
use crate::faults::FaultSchedule;
use crate::scenario::{FaultKind, Scenario};
use crate::world::World;

/// SocketCAN error class for bus-off (`CAN_ERR_BUSOFF`, linux/can/error.h).
pub const CAN_ERR_BUSOFF: u32 = 0x0000_0040;
/// SocketCAN error class for protocol violations (`CAN_ERR_PROT`).
pub const CAN_ERR_PROT: u32 = 0x0000_0008;

/// One message on the bus, as values.
#[derive(Debug, Clone, PartialEq)]
pub enum CanMessage {
    /// CANopen SYNC (COB-ID 0x080), with the sequence number the producer keeps.
    Sync {
        /// Sync counter (1..=240 when a counter is used; kept here for truth).
        counter: u64,
    },
    /// CiA 406 position value in TPDO1 (0x180 + node).
    EncoderPosition {
        /// Node.
        node: u8,
        /// Position count.
        count: u32,
        /// True gimbal angle at the sample instant, rad (truth, not on the wire).
        true_angle_rad: f64,
        /// Sample instant = SYNC arrival, GPS ns (truth).
        sample_gps_ns: i64,
    },
    /// NMT heartbeat (0x700 + node), state 0x05 operational.
    Heartbeat {
        /// Node.
        node: u8,
        /// NMT state.
        state: u8,
    },
    /// Trigger board: one exposure.
    TriggerExposure {
        /// Board node.
        node: u8,
        /// Frame counter.
        frame_counter: u64,
        /// Board clock at the strobe, µs.
        board_us: u64,
        /// Exposure length, µs.
        exposure_us: u32,
    },
    /// Trigger board: a latched PPS edge.
    TriggerPps {
        /// Board node.
        node: u8,
        /// PPS counter.
        pps_counter: u64,
        /// Board clock at the edge, µs.
        board_us: u64,
    },
    /// A controller error frame (SocketCAN error class bits).
    ErrorFrame {
        /// `CAN_ERR_*` class.
        class: u32,
    },
}

impl CanMessage {
    /// Identifier used for arbitration (error frames are not on the wire: 0).
    pub fn cob_id(&self) -> u32 {
        match *self {
            CanMessage::Sync { .. } => 0x080,
            CanMessage::EncoderPosition { node, .. } => 0x180 + u32::from(node),
            CanMessage::Heartbeat { node, .. } => 0x700 + u32::from(node),
            CanMessage::TriggerExposure { node, .. } => 0x180 + u32::from(node),
            CanMessage::TriggerPps { node, .. } => 0x280 + u32::from(node),
            CanMessage::ErrorFrame { .. } => 0,
        }
    }

    /// Data length code.
    pub fn dlc(&self) -> u32 {
        match self {
            CanMessage::Sync { .. } => 0,
            CanMessage::EncoderPosition { .. } => 4,
            CanMessage::Heartbeat { .. } => 1,
            CanMessage::TriggerExposure { .. } => 8,
            CanMessage::TriggerPps { .. } => 6,
            CanMessage::ErrorFrame { .. } => 8,
        }
    }
}

/// A message delivered on the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct BusFrame {
    /// End of the frame's last bit (the receivers' timestamp), GPS ns.
    pub delivered_gps_ns: i64,
    /// The message.
    pub msg: CanMessage,
}

#[derive(Debug, Clone)]
struct Pending {
    ready_ns: i64,
    msg: CanMessage,
}

/// The bus model.
#[derive(Debug)]
pub struct CanBusModel {
    bitrate: f64,
    sync_period_ns: Option<i64>,
    next_sync_ns: i64,
    sync_counter: u64,
    hb_period_ns: i64,
    next_hb_ns: i64,
    reply_us: (f64, f64),
    /// Azimuth and elevation encoders.
    pub encoders: [EncoderModel; 2],
    trigger_node: u8,
    trigger_delay_ns: i64,
    exposure_us: u32,
    pps_counter: u64,
    /// Boot-up messages are queued for reboots ending before this GPS time.
    boots_queued_until_ns: i64,
    pending: Vec<Pending>,
    busy_until_ns: i64,
    next_error_ns: Option<i64>,
    bus_off_logged: Vec<usize>,
    rng: StdRng,
}

impl CanBusModel {
    /// Build from the scenario; `produce_sync` false when the host sends SYNC.
    pub fn new(s: &Scenario, produce_sync: bool, rng: StdRng) -> Self {
        let start = s.start_gps_ns();
        Self {
            bitrate: f64::from(s.can.bitrate),
            sync_period_ns: produce_sync.then(|| (1e9 / s.can.sync_rate_hz).round() as i64),
            next_sync_ns: start,
            sync_counter: 0,
            hb_period_ns: (s.can.heartbeat_ms * 1e6).round() as i64,
            next_hb_ns: start,
            reply_us: (s.can.reply_delay_min_us, s.can.reply_delay_max_us),
            encoders: [
                EncoderModel::new(&s.mounting.azimuth_encoder),
                EncoderModel::new(&s.mounting.elevation_encoder),
            ],
            trigger_node: s.can.trigger.node_id,
            trigger_delay_ns: (s.can.trigger.report_delay_us * 1e3).round() as i64,
            exposure_us: s.camera.exposure_us.round() as u32,
            pps_counter: 0,
            boots_queued_until_ns: i64::MIN,
            pending: Vec::new(),
            busy_until_ns: i64::MIN,
            next_error_ns: None,
            bus_off_logged: Vec::new(),
            rng,
        }
    }

    /// Bit time of a frame, ns.
    pub fn frame_ns(&self, msg: &CanMessage) -> i64 {
        let n = msg.dlc();
        let bits = 47 + 8 * n + (34 + 8 * n - 1) / 4;
        (f64::from(bits) * 1e9 / self.bitrate).ceil() as i64
    }

    /// A SYNC the host put on the bus at `gps_ns` (`run` with `can.sync_from_host`): it
    /// arbitrates from then like any frame, and the encoders sample when its last bit arrives.
    /// Returns the counter the model gave it (`CanMessage::Sync::counter` when delivered).
    pub fn host_sync(&mut self, gps_ns: i64) -> u64 {
        self.sync_counter += 1;
        self.pending.push(Pending {
            ready_ns: gps_ns,
            msg: CanMessage::Sync { counter: self.sync_counter },
        });
        self.sync_counter
    }

    /// When the last frame delivered so far ends on the bus, GPS ns (`i64::MIN`: none yet).
    pub fn busy_until_ns(&self) -> i64 {
        self.busy_until_ns
    }

    /// Whether this model produces SYNC itself (false when the host does).
    pub fn produces_sync(&self) -> bool {
        self.sync_period_ns.is_some()
    }

    /// The earliest time the next pending frame can start (its ready time, or when the bus
    /// frees up), GPS ns; `None` when nothing is queued.
    pub fn next_start_ns(&self) -> Option<i64> {
        self.pending.iter().map(|p| p.ready_ns).min().map(|t| t.max(self.busy_until_ns))
    }

    /// Run the bus up to `until_gps_ns`: queue this window's producers, then deliver
    /// ([`queue`](Self::queue) + [`deliver`](Self::deliver)).
    pub fn step(
        &mut self,
        world: &World,
        trigger: &TriggerModel,
        until_gps_ns: i64,
        exposures: &[Exposure],
        pps: &[PpsEdge],
        faults: &FaultSchedule,
    ) -> Vec<BusFrame> {
        self.queue(trigger, until_gps_ns, exposures, pps, faults);
        self.deliver(world, until_gps_ns, faults)
    }

    /// Queue the producers up to `until_gps_ns`: own SYNCs (if this model produces them),
    /// heartbeats, and the trigger board's reports of `exposures` and `pps`.
    pub fn queue(
        &mut self,
        trigger: &TriggerModel,
        until_gps_ns: i64,
        exposures: &[Exposure],
        pps: &[PpsEdge],
        faults: &FaultSchedule,
    ) {
        if let Some(p) = self.sync_period_ns {
            while self.next_sync_ns < until_gps_ns {
                self.sync_counter += 1;
                self.pending.push(Pending {
                    ready_ns: self.next_sync_ns,
                    msg: CanMessage::Sync { counter: self.sync_counter },
                });
                self.next_sync_ns += p;
            }
        }
        while self.next_hb_ns < until_gps_ns && self.hb_period_ns > 0 {
            let t = self.next_hb_ns;
            let nodes = [self.encoders[0].node_id, self.encoders[1].node_id, self.trigger_node];
            for node in nodes {
                let rebooting = node == self.trigger_node && !trigger.running(t);
                if !self.silent(faults, node, t) && !rebooting {
                    self.pending.push(Pending {
                        ready_ns: t,
                        msg: CanMessage::Heartbeat { node, state: 0x05 },
                    });
                }
            }
            self.next_hb_ns += self.hb_period_ns;
        }
        for e in exposures.iter().filter(|e| !e.missed) {
            self.pending.push(Pending {
                // Reported after the strobe's falling edge (end of the exposure).
                ready_ns: e.start_gps_ns + e.exposure_ns + self.trigger_delay_ns,
                msg: CanMessage::TriggerExposure {
                    node: self.trigger_node,
                    frame_counter: e.board_counter,
                    board_us: e.board_us,
                    exposure_us: self.exposure_us,
                },
            });
        }
        // The board's boot-up message (CiA 301: heartbeat COB-ID, NMT state 0x00) when it
        // comes back from a reboot; its PPS counter starts again.
        for boot in trigger.boot_times() {
            if boot >= self.boots_queued_until_ns && boot < until_gps_ns {
                self.pending.push(Pending {
                    ready_ns: boot,
                    msg: CanMessage::Heartbeat { node: self.trigger_node, state: 0x00 },
                });
                self.pps_counter = 0;
            }
        }
        self.boots_queued_until_ns = self.boots_queued_until_ns.max(until_gps_ns);
        for p in pps.iter().filter(|p| trigger.running(p.edge_gps_ns)) {
            self.pps_counter += 1;
            self.pending.push(Pending {
                ready_ns: p.edge_gps_ns + self.trigger_delay_ns,
                msg: CanMessage::TriggerPps {
                    node: self.trigger_node,
                    pps_counter: self.pps_counter,
                    board_us: trigger.board_us(p.edge_gps_ns),
                },
            });
        }
    }

    /// Deliver every queued frame that starts before `until_gps_ns` (arbitration, bit time,
    /// encoders answering each SYNC, faults), in delivery order. Frames ready later stay queued,
    /// so a host SYNC queued meanwhile still arbitrates against them.
    pub fn deliver(
        &mut self,
        world: &World,
        until_gps_ns: i64,
        faults: &FaultSchedule,
    ) -> Vec<BusFrame> {
        let mut out = Vec::new();
        self.error_frames(faults, until_gps_ns, &mut out);
        // Earliest ready time among pending frames.
        while let Some(earliest) = self.pending.iter().map(|p| p.ready_ns).min() {
            let start = earliest.max(self.busy_until_ns);
            if start >= until_gps_ns {
                break;
            }
            // Arbitration: lowest identifier among frames ready at `start`.
            let idx = (0..self.pending.len())
                .filter(|&i| self.pending[i].ready_ns <= start)
                .min_by_key(|&i| (self.pending[i].msg.cob_id(), self.pending[i].ready_ns))
                .expect("one is ready");
            let p = self.pending.swap_remove(idx);
            let end = start + self.frame_ns(&p.msg);
            self.busy_until_ns = end;
            if faults.active(FaultKind::BusOff, None, start).is_some() {
                continue; // the controller is off the bus: nothing is delivered
            }
            if let CanMessage::Sync { .. } = p.msg {
                let truth = world.truth(end);
                for (k, enc) in self.encoders.clone().iter().enumerate() {
                    if self.silent(faults, enc.node_id, end) {
                        continue;
                    }
                    let angle = if k == 0 { truth.gimbal_az_rad } else { truth.gimbal_el_rad };
                    let d = uniform(&mut self.rng, self.reply_us.0, self.reply_us.1);
                    self.pending.push(Pending {
                        ready_ns: end + (d * 1e3).round() as i64,
                        msg: CanMessage::EncoderPosition {
                            node: enc.node_id,
                            count: enc.count(angle),
                            true_angle_rad: angle,
                            sample_gps_ns: end,
                        },
                    });
                }
            }
            let dup = faults
                .active(FaultKind::DuplicateFrames, Some(crate::scenario::FaultTarget::Can), start)
                .is_some();
            if dup {
                out.push(BusFrame { delivered_gps_ns: end, msg: p.msg.clone() });
            }
            out.push(BusFrame { delivered_gps_ns: end, msg: p.msg });
        }
        out.sort_by_key(|f| f.delivered_gps_ns);
        out
    }

    fn silent(&self, faults: &FaultSchedule, node: u8, t: i64) -> bool {
        faults
            .specs()
            .iter()
            .filter(|f| f.kind == FaultKind::EncoderSilent && f.node_id == Some(node))
            .any(|f| {
                let (a, b) = faults.window_ns(f);
                t >= a && t < b
            })
    }

    fn error_frames(&mut self, faults: &FaultSchedule, until: i64, out: &mut Vec<BusFrame>) {
        for (i, f) in faults.specs().iter().enumerate() {
            let (a, b) = faults.window_ns(f);
            match f.kind {
                FaultKind::BusOff if a < until && !self.bus_off_logged.contains(&i) => {
                    self.bus_off_logged.push(i);
                    out.push(BusFrame {
                        delivered_gps_ns: a,
                        msg: CanMessage::ErrorFrame { class: CAN_ERR_BUSOFF },
                    });
                }
                FaultKind::CanErrorFrames => {
                    let period = (1e9 / f.rate_hz.unwrap_or(1.0)).round() as i64;
                    let mut t = self.next_error_ns.unwrap_or(a).max(a);
                    while t < b.min(until) {
                        out.push(BusFrame {
                            delivered_gps_ns: t,
                            msg: CanMessage::ErrorFrame { class: CAN_ERR_PROT },
                        });
                        t += period;
                    }
                    self.next_error_ns = Some(t);
                }
                _ => {}
            }
        }
    }
}

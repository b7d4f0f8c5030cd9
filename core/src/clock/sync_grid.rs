//! Host → GPS from a GPS-locked SYNC producer's frames on the gimbal bus.
//!
//! A CANopen SYNC producer disciplined by the GNSS PPS (a trigger board or gimbal controller
//! whose timer is steered by the PPS) puts each SYNC on the bus at a known GPS instant: the
//! grid `phase_ns + k·period_ns`. The transport stamps the frame when its last bit is on the
//! wire (SocketCAN's kernel stamp, or the sender's stamp on the datagram bus), and a busy host
//! does not delay that stamp. So every SYNC is a time-transfer point: its host stamp is its grid
//! instant plus the frame's latency. At 200 Hz that is two hundred points a second, against
//! one PPS report or a few hundred serial arrivals whose read times a loaded host spreads over
//! milliseconds.
//!
//! Labelling — which grid instant a SYNC is — is the hazard: a SYNC labelled one slot off moves
//! the clock by a whole period. The first label comes from the coarse host clock, only when its
//! 3σ is inside half a period of the nearest slot (as [`super::label_second`] does for seconds).
//! Later SYNCs are labelled by continuity (the host stamps' spacing, in whole periods; 50 ppm
//! of host frequency error is 0.25 µs over a 5 ms period), and each continuity label is
//! checked against the coarse clock: a disagreement beyond its 3σ plus half a period (a POS
//! time jump, a producer that lost lock, a missed reboot) drops the model and relabels from the
//! coarse clock. A SYNC may wait on the bus behind a frame already being sent (CAN does not
//! pre-empt): the lower envelope of the stamps ([`EnvelopeClock`], per bucket the SYNC that was
//! not held) is the grid; a held SYNC shows as a minimum above it.
//!
//! What the grid cannot see is its producer losing the PPS lock: free-running, its SYNCs drift
//! (20 ppm: 20 µs a second) and the grid follows them with its µs σ. [`super::host::HostClock`]
//! checks the grid against the other sources and stops trusting it alone beyond 4 combined σ
//! (≈ 0.4–0.7 ms with a POS envelope); inside that gate such a drift is not detected. A
//! producer's own lock status (an EMCY or heartbeat state) would close that gap; none of the
//! emulated devices sends one.

use super::envelope::{EnvelopeClock, EnvelopeConfig};
use super::{SyncState, TimeEstimate};

/// A GPS-locked SYNC producer (`[clock.sync_grid]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SyncGridConfig {
    /// SYNC period, ns (the producer's communication cycle period, CiA 301 object 0x1006).
    pub period_ns: i64,
    /// GPS time of one grid instant modulo `period_ns`, ns: when the producer starts a SYNC
    /// (0 for a producer aligned to the PPS).
    #[serde(default)]
    pub phase_ns: i64,
    /// The envelope over the SYNC stamps: `latency_min_ns` is the least time from the grid
    /// instant to the SYNC's stamp (the producer's own delay plus the frame's bit time),
    /// `latency_sigma_ns` its uncertainty (the producer's timer jitter and resolution).
    pub envelope: EnvelopeConfig,
}

impl SyncGridConfig {
    /// Every setting within its physically sensible range (keys relative to the table).
    pub fn check(&self) -> Result<(), super::RangeError> {
        super::check_i64("period_ns", self.period_ns, 100_000, 10_000_000_000)?;
        super::check_i64("phase_ns", self.phase_ns, 0, self.period_ns - 1)?;
        self.envelope.check().map_err(|e| e.within("envelope"))
    }
}

/// Counters of a [`SyncGrid`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SyncGridStats {
    /// SYNCs labelled with their grid instant and used.
    pub labelled: u64,
    /// SYNCs not used: no coarse clock yet, or it was too uncertain to pick the slot.
    pub unlabelled: u64,
    /// Continuity labels the coarse clock contradicted: the model was dropped and relabelled.
    pub relabels: u64,
}

/// The SYNC-grid clock model.
#[derive(Debug, Clone)]
pub struct SyncGrid {
    cfg: SyncGridConfig,
    envelope: EnvelopeClock,
    /// Host stamp and grid label of the last labelled SYNC.
    last: Option<(i64, i64)>,
    stats: SyncGridStats,
}

/// Longest gap (in periods) over which SYNCs are labelled by continuity; beyond it the coarse
/// clock labels again (a host frequency error of 50 ppm keeps 1000 periods within 5 % of one).
const MAX_CONTINUITY_PERIODS: i64 = 1000;

impl SyncGrid {
    /// An empty model. `cfg.period_ns` must be positive.
    pub fn new(cfg: SyncGridConfig) -> Self {
        Self {
            cfg,
            envelope: EnvelopeClock::new(cfg.envelope),
            last: None,
            stats: SyncGridStats::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SyncGridConfig {
        &self.cfg
    }

    /// Counters.
    pub fn stats(&self) -> SyncGridStats {
        self.stats
    }

    /// The envelope over the labelled SYNCs (for status reports).
    pub fn envelope(&self) -> &EnvelopeClock {
        &self.envelope
    }

    /// The grid instant nearest `gps_ns`, and how far `gps_ns` is from it.
    fn nearest_slot(&self, gps_ns: i64) -> (i64, i64) {
        let p = self.cfg.period_ns.max(1);
        let k = (gps_ns - self.cfg.phase_ns + p / 2).div_euclid(p);
        let slot = self.cfg.phase_ns + k * p;
        (slot, gps_ns - slot)
    }

    /// Whether the coarse estimate `coarse` (of the grid instant) picks one slot safely.
    fn slot_from_coarse(&self, coarse: TimeEstimate) -> Option<i64> {
        let (slot, miss) = self.nearest_slot(coarse.gps_ns.ns());
        let half = self.cfg.period_ns as f64 / 2.0;
        (miss.abs() as f64 + 3.0 * coarse.sigma_ns < half).then_some(slot)
    }

    /// A SYNC stamped at `host_ns`; `coarse` is the host clock's estimate of that instant from
    /// the other sources. Returns whether it was labelled and used.
    pub fn on_sync(&mut self, host_ns: i64, coarse: Option<TimeEstimate>) -> bool {
        let latency = self.cfg.envelope.latency_min_ns;
        let p = self.cfg.period_ns.max(1);
        // The coarse clock's estimate of the grid instant this SYNC was sent at.
        let coarse_slot_gps = coarse.map(|c| TimeEstimate { gps_ns: c.gps_ns - latency, ..c });
        let by_continuity = self.last.and_then(|(h, label)| {
            let periods = ((host_ns - h) as f64 / p as f64).round() as i64;
            (periods > 0 && periods <= MAX_CONTINUITY_PERIODS).then_some(label + periods * p)
        });
        let label = match (by_continuity, coarse_slot_gps) {
            (Some(l), Some(c)) => {
                if ((l - c.gps_ns.ns()).abs() as f64) > 3.0 * c.sigma_ns + p as f64 / 2.0 {
                    self.stats.relabels += 1;
                    self.envelope = EnvelopeClock::new(self.cfg.envelope);
                    self.last = None;
                    self.slot_from_coarse(c)
                } else {
                    Some(l)
                }
            }
            (Some(l), None) => Some(l),
            (None, Some(c)) => self.slot_from_coarse(c),
            (None, None) => None,
        };
        let Some(label) = label else {
            self.stats.unlabelled += 1;
            return false;
        };
        self.last = Some((host_ns, label));
        self.envelope.on_message(host_ns, label);
        self.stats.labelled += 1;
        true
    }

    /// GPS time of host time `host_ns`, from the grid (state `Locked`: a PPS-disciplined
    /// source, µs-level), if labelled SYNCs are recent.
    pub fn to_gps(&self, host_ns: i64) -> Option<TimeEstimate> {
        self.envelope.to_gps(host_ns).map(|e| TimeEstimate { state: SyncState::Locked, ..e })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::GpsNs;

    const GPS0: i64 = 1_400_000_000_000_000_000;
    const HOST0: i64 = 90_000_000_000;
    const P: i64 = 5_000_000;
    const FRAME: i64 = 55_000;

    fn cfg() -> SyncGridConfig {
        SyncGridConfig {
            period_ns: P,
            phase_ns: 0,
            envelope: EnvelopeConfig {
                latency_min_ns: FRAME,
                latency_sigma_ns: 1_000.0,
                bucket_ns: 1_000_000_000,
                stale_after_ns: 1_000_000_000,
                ..EnvelopeConfig::default()
            },
        }
    }

    /// Host clock 30 ppm slow: host reading at GPS time `g`.
    fn host_at(g: i64) -> i64 {
        HOST0 + ((g - GPS0) as f64 * (1.0 - 30e-6)) as i64
    }

    fn coarse(g: i64, sigma_ns: f64) -> Option<TimeEstimate> {
        Some(TimeEstimate { gps_ns: GpsNs(g), sigma_ns, state: SyncState::Coarse })
    }

    #[test]
    fn sync_stamps_give_the_host_clock_at_the_microsecond() {
        let mut grid = SyncGrid::new(cfg());
        // 4 s of SYNCs; every 7th held behind a frame for 0-135 µs. The coarse clock is 0.3 ms
        // off with σ 0.2 ms.
        for k in 0..800i64 {
            let g = GPS0 + k * P;
            let held = if k % 7 == 3 { (k * 7919) % 135_000 } else { 0 };
            let stamp = host_at(g + FRAME + held);
            assert!(grid.on_sync(stamp, coarse(g + FRAME + 300_000, 200_000.0)), "SYNC {k}");
        }
        let g = GPS0 + 799 * P + 2_000_000;
        let e = grid.to_gps(host_at(g)).unwrap();
        assert_eq!(e.state, SyncState::Locked);
        assert!((e.gps_ns.ns() - g).abs() < 2_000, "error {} ns", e.gps_ns.ns() - g);
        assert!(e.sigma_ns < 10_000.0 && (e.gps_ns.ns() - g).abs() as f64 <= 3.0 * e.sigma_ns);
        assert_eq!(grid.stats().relabels, 0);
    }

    #[test]
    fn an_uncertain_coarse_clock_labels_nothing() {
        let mut grid = SyncGrid::new(cfg());
        // 3σ = 3 ms > half a period: which slot is unknown.
        assert!(!grid.on_sync(host_at(GPS0 + FRAME), coarse(GPS0 + FRAME, 1_000_000.0)));
        assert!(!grid.on_sync(host_at(GPS0 + P + FRAME), None));
        assert_eq!(grid.stats().unlabelled, 2);
        assert!(grid.to_gps(host_at(GPS0 + P)).is_none());
    }

    /// The coarse clock steps by 20 ms (a POS time jump the other way would do the same):
    /// continuity labels now disagree with it by 4 periods, so the grid relabels rather than
    /// keep answering — and a mislabel never survives beyond the SYNC that exposed it.
    #[test]
    fn a_contradicted_continuity_label_restarts_the_grid() {
        let mut grid = SyncGrid::new(cfg());
        for k in 0..100i64 {
            let g = GPS0 + k * P;
            grid.on_sync(host_at(g + FRAME), coarse(g + FRAME, 100_000.0));
        }
        for k in 100..200i64 {
            let g = GPS0 + k * P;
            grid.on_sync(host_at(g + FRAME), coarse(g + FRAME + 20_000_000, 100_000.0));
        }
        assert_eq!(grid.stats().relabels, 1);
        // Relabelled from the (now shifted) coarse clock: follows it, by whole periods.
        let g = GPS0 + 199 * P;
        let e = grid.to_gps(host_at(g + FRAME)).unwrap();
        assert_eq!(e.gps_ns.ns() - (g + FRAME), 20_000_000);
    }
}

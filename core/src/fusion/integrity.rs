//! Integrity: why an EO cannot be trusted, and the online checks that find out.
//!
//! Every EO carries a [`Reasons`] set. Empty means every input was checked and the EO's
//! covariance accounts for what was seen; otherwise the EO is `degraded` and the set names
//! each cause, in the EO, the daemon's HEALTH and the recording.
//!
//! The checks here are the ones that need state across inputs:
//!
//! * [`PosTimeMonitor`] — POS time continuity against the host clock. A POS whose clock jumps
//!   labels correct positions with wrong times; interpolating those at an exposure time gives
//!   a confidently wrong pose (2 s at 40 m/s is 80 m). Two signs of a jump, each beyond the
//!   tolerance:
//!   - *ahead*: the solution's GPS time is later than the host clock model's GPS time at the
//!     frame's arrival (checked *before* the solution is fed to that model). A frame cannot
//!     arrive before its epoch, so this is a forward jump. A solution *behind* the host clock
//!     is only late (a stalled or buffered link) and is not a time fault.
//!   - *backwards*: the solution's GPS time is earlier than the newest one seen (a backward
//!     jump; duplicated or slightly reordered logs stay within the tolerance).
//!
//!   Either starts (or extends) a hold during which every EO is degraded with
//!   [`Reasons::POS_TIME_JUMP`], long enough for the clock models to relearn the time base.

use serde::Serialize;

/// Why an EO is degraded: a set of causes (empty: not degraded).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Reasons(u16);

impl Reasons {
    /// No cause: the EO is good.
    pub const NONE: Reasons = Reasons(0);
    /// The POS pose was extrapolated beyond the limit, or bracketed across a gap too long to
    /// bound, or there was no POS sample at all.
    pub const POS_STALE: Reasons = Reasons(1 << 0);
    /// The POS reported a bad INS status at a bracketing sample.
    pub const POS_STATUS: Reasons = Reasons(1 << 1);
    /// The gimbal azimuth was extrapolated beyond the limit, across a gap, or missing.
    pub const AZIMUTH_STALE: Reasons = Reasons(1 << 2);
    /// The gimbal elevation was extrapolated beyond the limit, across a gap, or missing.
    pub const ELEVATION_STALE: Reasons = Reasons(1 << 3);
    /// The exposure time could not be put on GPS time with a synchronised clock.
    pub const TIME_UNSYNCED: Reasons = Reasons(1 << 4);
    /// The POS's time jumped against the host clock recently ([`PosTimeMonitor`]).
    pub const POS_TIME_JUMP: Reasons = Reasons(1 << 5);
    /// The POS's own solution at the strobe (MARKxPVA) disagrees with podd's interpolation.
    pub const MARK_DISAGREES: Reasons = Reasons(1 << 6);
    /// The exposure source restarted (trigger-board reboot) recently.
    pub const TRIGGER_RESTART: Reasons = Reasons(1 << 7);
    /// An encoder sample near the exposure implied a gimbal rate beyond the configured limit
    /// (a corrupt or foreign frame on the bus) and was refused.
    pub const ENCODER_IMPLAUSIBLE: Reasons = Reasons(1 << 8);

    /// The mounting or lens is a nominal design with no stated tolerance
    /// (`[engine] uncalibrated`): the EO's error cannot be bounded until it is calibrated.
    pub const UNCALIBRATED: Reasons = Reasons(1 << 9);
    /// The zoom position at the exposure was extrapolated beyond the limit, bracketed across
    /// a gap too long to bound, or missing (a zoom camera: `fusion::zoom`).
    pub const ZOOM_STALE: Reasons = Reasons(1 << 10);
    /// The zoom position at the exposure lies outside the lens table's calibrated nodes (the
    /// nearest node's interior orientation was carried, never an extrapolation).
    pub const ZOOM_RANGE: Reasons = Reasons(1 << 11);

    /// Every single cause with its name, in a fixed order.
    pub const ALL: &'static [(Reasons, &'static str)] = &Self::NAMES;

    const NAMES: [(Reasons, &'static str); 12] = [
        (Self::POS_STALE, "pos_stale"),
        (Self::POS_STATUS, "pos_status"),
        (Self::AZIMUTH_STALE, "azimuth_stale"),
        (Self::ELEVATION_STALE, "elevation_stale"),
        (Self::TIME_UNSYNCED, "time_unsynced"),
        (Self::POS_TIME_JUMP, "pos_time_jump"),
        (Self::MARK_DISAGREES, "mark_disagrees"),
        (Self::TRIGGER_RESTART, "trigger_restart"),
        (Self::ENCODER_IMPLAUSIBLE, "encoder_implausible"),
        (Self::UNCALIBRATED, "uncalibrated"),
        (Self::ZOOM_STALE, "zoom_stale"),
        (Self::ZOOM_RANGE, "zoom_range"),
    ];

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }

    /// Whether every cause of `other` is in the set.
    pub fn contains(self, other: Reasons) -> bool {
        self.0 & other.0 == other.0
    }

    /// Adds `other`'s causes when `cond` holds.
    pub fn add_if(&mut self, cond: bool, other: Reasons) {
        if cond {
            self.0 |= other.0;
        }
    }

    /// The causes' names (`pos_stale`, …), in a fixed order.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES.into_iter().filter(move |(r, _)| self.contains(*r)).map(|(_, n)| n)
    }

    /// The names joined by `+` (`""` when empty), for CSV cells and log lines.
    pub fn joined(self) -> String {
        self.names().collect::<Vec<_>>().join("+")
    }
}

impl std::ops::BitOr for Reasons {
    type Output = Reasons;
    fn bitor(self, rhs: Reasons) -> Reasons {
        Reasons(self.0 | rhs.0)
    }
}

impl std::ops::BitOrAssign for Reasons {
    fn bitor_assign(&mut self, rhs: Reasons) {
        self.0 |= rhs.0;
    }
}

/// Serialised as the list of names, e.g. `["pos_time_jump"]`.
impl Serialize for Reasons {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.names())
    }
}

/// Read back from the list of names (recordings); an unknown name is an error.
impl<'de> serde::Deserialize<'de> for Reasons {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let names = Vec::<String>::deserialize(d)?;
        let mut r = Reasons::NONE;
        for n in &names {
            match Self::NAMES.iter().find(|(_, k)| k == n) {
                Some((x, _)) => r |= *x,
                None => return Err(serde::de::Error::unknown_variant(n, &[])),
            }
        }
        Ok(r)
    }
}

/// Tuning of the POS time check (`[engine]` keys `pos_time_tolerance_ns`, `pos_time_hold_ns`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PosTimeCheck {
    /// Largest accepted |POS time − host clock's GPS time at arrival| beyond the host clock's
    /// own 4σ, ns. Covers the POS output latency spread (the host clock already removes the
    /// fixed part).
    pub tolerance_ns: i64,
    /// How long after the last inconsistent solution EOs stay degraded (host time), ns: the
    /// time the clock models need to relearn a new time base.
    pub hold_ns: i64,
}

/// Counters of a [`PosTimeMonitor`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PosTimeStats {
    /// Solutions checked against the host clock.
    pub checked: u64,
    /// Solutions whose time disagreed with the host clock beyond the tolerance.
    pub inconsistent: u64,
    /// Separate episodes (an inconsistent solution after a consistent one).
    pub jumps: u64,
    /// Largest |disagreement| seen, ns.
    pub max_abs_ns: i64,
}

/// POS time continuity against the host clock (see the module docs).
#[derive(Debug, Clone)]
pub struct PosTimeMonitor {
    cfg: PosTimeCheck,
    hold_until_host_ns: Option<i64>,
    newest_gps_ns: Option<i64>,
    in_episode: bool,
    stats: PosTimeStats,
}

impl PosTimeMonitor {
    /// A monitor with no history.
    pub fn new(cfg: PosTimeCheck) -> Self {
        Self {
            cfg,
            hold_until_host_ns: None,
            newest_gps_ns: None,
            in_episode: false,
            stats: PosTimeStats::default(),
        }
    }

    /// Counters.
    pub fn stats(&self) -> PosTimeStats {
        self.stats
    }

    /// A solution of GPS time `pos_gps_ns` whose frame began arriving at host time
    /// `host_rx_ns`, when the host clock (not yet fed with it) put that host time at
    /// `host_gps` = (GPS ns, 1σ ns), if it had an estimate. Returns whether the solution is
    /// consistent.
    pub fn on_solution(
        &mut self,
        host_rx_ns: i64,
        pos_gps_ns: i64,
        host_gps: Option<(i64, f64)>,
    ) -> bool {
        self.stats.checked += 1;
        // Arrival is after the epoch: the host clock's time at arrival minus the POS time is
        // the latency beyond its fixed part, ≥ 0 up to clock error.
        let ahead_ns = host_gps.map_or(0, |(g, sigma_ns)| {
            let d = pos_gps_ns - g;
            if d as f64 > self.cfg.tolerance_ns as f64 + 4.0 * sigma_ns { d } else { 0 }
        });
        let back_ns = self
            .newest_gps_ns
            .map_or(0, |n| if n - pos_gps_ns > self.cfg.tolerance_ns { n - pos_gps_ns } else { 0 });
        self.newest_gps_ns = Some(self.newest_gps_ns.map_or(pos_gps_ns, |n| n.max(pos_gps_ns)));
        if back_ns > 0 {
            // Follow the POS's new time base from here on.
            self.newest_gps_ns = Some(pos_gps_ns);
        }
        let d = ahead_ns.max(back_ns);
        let ok = d == 0;
        if ok {
            self.in_episode = false;
        } else {
            self.stats.inconsistent += 1;
            self.stats.max_abs_ns = self.stats.max_abs_ns.max(d.abs());
            if !self.in_episode {
                self.stats.jumps += 1;
                self.in_episode = true;
            }
            self.hold_until_host_ns = Some(host_rx_ns + self.cfg.hold_ns);
        }
        ok
    }

    /// Whether EOs fused at host time `now_ns` are within a hold.
    pub fn holding(&self, now_ns: i64) -> bool {
        self.hold_until_host_ns.is_some_and(|t| now_ns <= t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reasons_name_themselves_in_a_fixed_order() {
        let mut r = Reasons::NONE;
        assert!(r.is_empty() && r.joined().is_empty());
        r.add_if(true, Reasons::MARK_DISAGREES);
        r.add_if(false, Reasons::POS_STATUS);
        r |= Reasons::POS_STALE;
        assert_eq!(r.joined(), "pos_stale+mark_disagrees");
        assert!(r.contains(Reasons::POS_STALE) && !r.contains(Reasons::POS_STATUS));
        // Names out and back; unknown names refused.
        let v: serde::de::value::SeqDeserializer<_, serde::de::value::Error> =
            serde::de::value::SeqDeserializer::new(r.names().map(String::from));
        assert_eq!(<Reasons as serde::Deserialize>::deserialize(v), Ok(r));
        let bad: serde::de::value::SeqDeserializer<_, serde::de::value::Error> =
            serde::de::value::SeqDeserializer::new(["nope".to_string()].into_iter());
        assert!(<Reasons as serde::Deserialize>::deserialize(bad).is_err());
    }

    #[test]
    fn a_time_jump_holds_for_the_configured_time_after_its_last_solution() {
        let cfg = PosTimeCheck { tolerance_ns: 20_000_000, hold_ns: 5_000_000_000 };
        let mut m = PosTimeMonitor::new(cfg);
        let clock = |g: i64| Some((g, 200_000.0));
        // 3 ms latency, host clock σ 0.2 ms: consistent; so is a late (stalled) solution.
        assert!(m.on_solution(1_000, 0, clock(3_000_000)));
        assert!(m.on_solution(2_000, 10_000_000, clock(900_000_000)));
        assert!(!m.holding(2_000));
        // +2 s jump: ahead of the host clock, for 3 solutions.
        for k in 0..3 {
            let h = 10_000_000 * (k + 1);
            assert!(!m.on_solution(h, 2_000_000_000 + h, clock(h + 3_000_000)));
        }
        assert!(m.holding(30_000_000 + 5_000_000_000));
        assert!(!m.holding(30_000_001 + 5_000_000_000));
        // Back to the true time: backwards against the newest solution (same episode).
        assert!(!m.on_solution(40_000_000, 40_000_000, clock(43_000_000)));
        assert!(m.on_solution(50_000_000, 50_000_000, clock(53_000_000)));
        // A duplicate, and a log 10 ms out of order, are no jump.
        assert!(m.on_solution(51_000_000, 50_000_000, clock(54_000_000)));
        assert!(m.on_solution(52_000_000, 40_000_000, clock(55_000_000)));
        // −0.5 s: a second episode (no clock estimate needed).
        assert!(!m.on_solution(60_000_000, -440_000_000, None));
        let s = m.stats();
        assert_eq!((s.checked, s.inconsistent, s.jumps), (10, 5, 2));
        assert_eq!(s.max_abs_ns, 1_997_000_000);
    }
}

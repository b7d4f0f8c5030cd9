//! The host clock model: host `CLOCK_MONOTONIC` → GPS time.
//!
//! Three sources:
//! 1. PPS edges stamped on the host clock (a `/dev/ppsN` or GPIO input), each labelled with its
//!    GPS second using the best estimate available at the time (the PPS fit itself when locked,
//!    otherwise the envelopes). µs-level.
//! 2. The lower envelope of POS (or NMEA) message arrival delay. Sub-ms; on a busy host, the
//!    serial reads are late and the floor is reached rarely.
//! 3. Optionally, the lower envelope of the trigger board's PPS reports on the gimbal bus
//!    ([`HostClock::with_pps_reports`]): the board sends one a fixed firmware delay after each
//!    GPS second, and a CAN frame carries its wire time (kernel or sender stamp), which a busy
//!    host does not delay. Tens of µs where the POS envelope gives hundreds.
//! 4. Optionally, the lower envelope of the trigger board's exposure reports
//!    ([`HostClock::with_exposure_reports`]): each is sent a fixed firmware delay after the
//!    strobe's falling edge, whose GPS time the board's own PPS-disciplined counter gives
//!    (µs), and is wire-stamped like the PPS reports — but 20–60 of them a second instead of
//!    one, so every bucket holds reports that no other frame held back and the floor is
//!    reached: a few µs, where the PPS reports' sparse floor leaves a σ of a bus frame or two.
//!    Like the SYNC grid it is precise, so it is gated against the coarse sources, not averaged
//!    with them.
//! 5. Optionally, a GPS-locked SYNC producer's frames on the gimbal bus
//!    ([`HostClock::with_sync_grid`], [`super::sync_grid`]): every SYNC starts on a known GPS
//!    grid and is wire-stamped; 200 time-transfer points a second, µs-level under any host load.
//!
//! `to_gps` answers from the PPS fit while its σ beats the envelopes (so a short PPS outage stays
//! in holdover), else from the envelopes (state `Coarse`): with both envelopes, their
//! inverse-variance mean — their errors have independent causes (serial reads, bus schedule).
//! Their disagreement `d` is the evidence on whether their σ are honest (`combine`): the
//! combined σ is scaled by the Birge ratio `|d|/√(σa² + σb²)` when that exceeds 1 (the Particle
//! Data Group's scale factor for inconsistent measurements), and it never falls below half of
//! what the heavier-weighted source moved the mean, so that source being wholly wrong stays
//! within 2σ. The case this is for: the POS envelope's floor sits above the device's latency by
//! the host's own receive path (timer slack, the tty layer, two thread wake-ups), a bias the
//! envelope cannot see in its own data; on the live rig it was 0.2 ms — 1.9σ — and the encoder
//! sample times through this clock were 1.5× less certain than their σ said (issue 12).

use super::envelope::{EnvelopeClock, EnvelopeConfig};
use super::pps::{PpsClock, PpsConfig};
use super::sync_grid::{SyncGrid, SyncGridConfig};
use super::{GpsNs, HostNs, SyncState, TimeEstimate, label_second};

/// The host clock from the trigger board's exposure reports
/// ([`HostClock::with_exposure_reports`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ExposureReportConfig {
    /// The report frame's longest time on the wire plus the interframe space, ns (8 data
    /// bytes: 135 bits with worst-case stuffing, + 3). A report whose wire stamp follows the
    /// previous frame's by no more than this may have waited behind it (CAN sends a pending
    /// frame as soon as the bus is idle): it is not used. The rest were sent when they were
    /// ready, so their floor is the firmware delay, whatever the bus schedule — a schedule
    /// locked to the exposures (GPS-locked SYNC and trigger) can otherwise hold every report
    /// behind the same frame, and the envelope would sit one frame late with a µs σ.
    pub frame_ns: i64,
    /// The envelope of the unheld reports: `latency_min_ns` = firmware delay after the
    /// strobe's falling edge + the frame's own bit time; `latency_sigma_ns` = the board's µs
    /// quantisation, its firmware jitter and the stuff bits' spread.
    pub envelope: EnvelopeConfig,
}

impl ExposureReportConfig {
    /// Every setting within its physically sensible range (keys relative to the table).
    pub fn check(&self) -> Result<(), super::RangeError> {
        super::check_i64("frame_ns", self.frame_ns, 0, 100_000_000)?;
        self.envelope.check().map_err(|e| e.within("envelope"))
    }
}

/// Host clock model.
#[derive(Debug, Clone)]
pub struct HostClock {
    pps: PpsClock,
    envelope: EnvelopeClock,
    reports: Option<EnvelopeClock>,
    exposure_reports: Option<(EnvelopeClock, i64)>,
    /// Exposure reports not used because another frame may have held them.
    exposure_reports_held: u64,
    sync_grid: Option<SyncGrid>,
    unlabelled_edges: u64,
}

impl HostClock {
    /// A model with no data yet.
    pub fn new(pps: PpsConfig, envelope: EnvelopeConfig) -> Self {
        Self {
            pps: PpsClock::new(pps),
            envelope: EnvelopeClock::new(envelope),
            reports: None,
            exposure_reports: None,
            exposure_reports_held: 0,
            sync_grid: None,
            unlabelled_edges: 0,
        }
    }

    /// Also model the host clock from the trigger board's PPS reports: `cfg.latency_min_ns` is
    /// the least time from the GPS second to the report's wire stamp (board firmware delay plus
    /// the frame's bit time), `cfg.latency_sigma_ns` its uncertainty.
    pub fn with_pps_reports(mut self, cfg: EnvelopeConfig) -> Self {
        self.reports = Some(EnvelopeClock::new(cfg));
        self
    }

    /// Also model the host clock from the trigger board's exposure reports
    /// ([`ExposureReportConfig`]).
    pub fn with_exposure_reports(mut self, cfg: ExposureReportConfig) -> Self {
        self.exposure_reports = Some((EnvelopeClock::new(cfg.envelope), cfg.frame_ns));
        self
    }

    /// A trigger-board exposure report was on the wire at `host_ns`, `bus_idle_ns` after the
    /// previous frame on the bus; the strobe's falling edge it reports was at GPS
    /// `falling_edge_gps_ns` (the board clock's mapping of its stamp plus the reported strobe
    /// length), with 1σ `falling_edge_sigma_ns`. Used only when no frame can have held it
    /// ([`ExposureReportConfig::frame_ns`]) and the edge's σ is within the configured latency
    /// σ (a board clock in its first seconds, or in holdover, would move the floor by more than
    /// the envelope allows for); returns whether it was used.
    pub fn on_exposure_report(
        &mut self,
        host_ns: HostNs,
        bus_idle_ns: Option<i64>,
        falling_edge_gps_ns: GpsNs,
        falling_edge_sigma_ns: f64,
    ) -> bool {
        let Some((r, frame_ns)) = self.exposure_reports.as_mut() else { return false };
        if bus_idle_ns.is_some_and(|idle| idle <= *frame_ns) {
            self.exposure_reports_held += 1;
            return false;
        }
        if falling_edge_sigma_ns > r.config().latency_sigma_ns {
            return false;
        }
        r.on_message(host_ns.ns(), falling_edge_gps_ns.ns());
        true
    }

    /// The exposure-report envelope, if configured (for status reports).
    pub fn exposure_reports(&self) -> Option<&EnvelopeClock> {
        self.exposure_reports.as_ref().map(|(r, _)| r)
    }

    /// Exposure reports not used because a frame just before them may have held them.
    pub fn exposure_reports_held(&self) -> u64 {
        self.exposure_reports_held
    }

    /// Also model the host clock from a GPS-locked SYNC producer's frames ([`SyncGrid`]).
    pub fn with_sync_grid(mut self, cfg: SyncGridConfig) -> Self {
        self.sync_grid = Some(SyncGrid::new(cfg));
        self
    }

    /// A SYNC from the bus's (GPS-locked) producer was on the wire at `host_ns`. Labelled by
    /// continuity and checked against the other sources; returns whether it was used (false
    /// without a configured grid).
    pub fn on_sync(&mut self, host_ns: HostNs) -> bool {
        if self.sync_grid.is_none() {
            return false;
        }
        let coarse = self.to_gps_from(host_ns, false);
        self.sync_grid.as_mut().is_some_and(|g| g.on_sync(host_ns.ns(), coarse))
    }

    /// The SYNC grid, if configured (for status reports).
    pub fn sync_grid(&self) -> Option<&SyncGrid> {
        self.sync_grid.as_ref()
    }

    /// A trigger-board PPS report was on the wire at `host_ns`. It is labelled with the GPS
    /// second it follows (from the best estimate available, less the report latency); returns
    /// whether it was used.
    pub fn on_pps_report(&mut self, host_ns: HostNs) -> bool {
        let Some(latency_ns) = self.reports.as_ref().map(|r| r.config().latency_min_ns) else {
            return false;
        };
        let Some(coarse) = self.to_gps(host_ns) else { return false };
        let Some(second) = label_second(coarse.gps_ns - latency_ns, coarse.sigma_ns) else {
            return false;
        };
        if let Some(r) = self.reports.as_mut() {
            r.on_message(host_ns.ns(), second.ns());
        }
        true
    }

    /// A message carrying device GPS time arrived at `host_rx_ns` (start of frame).
    pub fn on_message(&mut self, host_rx_ns: HostNs, gps_ns: GpsNs) {
        self.envelope.on_message(host_rx_ns.ns(), gps_ns.ns());
    }

    /// A PPS edge was stamped at `host_ns`. Returns whether it could be labelled and was accepted.
    pub fn on_pps(&mut self, host_ns: HostNs) -> bool {
        let Some(coarse) = self.to_gps(host_ns) else {
            self.unlabelled_edges += 1;
            return false;
        };
        match label_second(coarse.gps_ns, coarse.sigma_ns) {
            Some(sec) => self.pps.on_edge(host_ns.ns(), sec.ns()),
            None => {
                self.unlabelled_edges += 1;
                false
            }
        }
    }

    /// GPS time of host time `host_ns`, from the better source.
    pub fn to_gps(&self, host_ns: HostNs) -> Option<TimeEstimate> {
        self.to_gps_from(host_ns, true)
    }

    /// [`Self::to_gps`], with or without the SYNC grid (which is checked against the rest).
    fn to_gps_from(&self, host_ns: HostNs, with_grid: bool) -> Option<TimeEstimate> {
        let host_ns = host_ns.ns();
        let r = self.reports.as_ref().and_then(|r| r.to_gps(host_ns));
        let e = match (self.envelope.to_gps(host_ns), r) {
            (Some(a), Some(b)) => Some(combine(a, b)),
            (a, b) => a.or(b),
        };
        let g =
            if with_grid { self.sync_grid.as_ref().and_then(|g| g.to_gps(host_ns)) } else { None };
        let x = self.exposure_reports().and_then(|x| x.to_gps(host_ns));
        // The precise sources are only as good as their assumptions: a SYNC producer that lost
        // its lock free-runs on its crystal, and the grid follows its SYNCs with a µs σ; a
        // board whose firmware delay is not the configured one shifts the exposure reports'
        // floor. Each is checked against the coarse sources (independent errors): beyond
        // GRID_GATE combined σ it is not trusted alone — the combination's σ then covers the
        // gap (`combine`), state `Coarse`.
        let gate = |p: Option<TimeEstimate>| match (p, e) {
            (Some(p), Some(e))
                if ((p.gps_ns - e.gps_ns).abs() as f64)
                    > GRID_GATE * p.sigma_ns.hypot(e.sigma_ns) =>
            {
                Some(TimeEstimate { state: SyncState::Coarse, ..combine(p, e) })
            }
            (p, _) => p,
        };
        // Two precise sources with independent causes (the SYNC producer's lock, the trigger
        // board's PPS-disciplined counter and firmware delay) are also checked against each
        // other: a producer drifting inside the coarse gate (hundreds of µs with a POS
        // envelope) is caught once it leaves the exposure reports' few µs. Two disagreeing
        // cannot say which is wrong: the answer is their combination, whose σ covers the gap
        // (`combine`), state `Coarse`.
        let (g, x) = match (gate(g), gate(x)) {
            (Some(a), Some(b))
                if ((a.gps_ns - b.gps_ns).abs() as f64)
                    > GRID_GATE * a.sigma_ns.hypot(b.sigma_ns) =>
            {
                (Some(TimeEstimate { state: SyncState::Coarse, ..combine(a, b) }), None)
            }
            other => other,
        };
        [self.pps.to_gps(host_ns), g, x, e]
            .into_iter()
            .flatten()
            .min_by(|a, b| a.sigma_ns.total_cmp(&b.sigma_ns))
    }

    /// Current state at host time `host_ns`.
    pub fn state(&self, host_ns: HostNs) -> SyncState {
        self.to_gps(host_ns).map_or(SyncState::Unsynced, |e| e.state)
    }

    /// The PPS part (for status reports).
    pub fn pps(&self) -> &PpsClock {
        &self.pps
    }

    /// The envelope part (for status reports).
    pub fn envelope(&self) -> &EnvelopeClock {
        &self.envelope
    }

    /// The PPS-report envelope, if configured (for status reports).
    pub fn pps_reports(&self) -> Option<&EnvelopeClock> {
        self.reports.as_ref()
    }

    /// PPS edges that could not be labelled (no coarse time yet, or too ambiguous).
    pub fn unlabelled_edges(&self) -> u64 {
        self.unlabelled_edges
    }
}

/// Disagreement (in combined σ) beyond which the SYNC grid is not trusted alone: 4σ, 6·10⁻⁵ of
/// honest pairs.
const GRID_GATE: f64 = 4.0;

/// Two independent estimates of one instant: their inverse-variance mean, with σ scaled by the
/// Birge ratio `|d|/√(σa² + σb²)` of their disagreement `d` when it exceeds 1, and at least
/// `w·|d|/2` for the larger weight `w` (the heavier source wholly wrong: the mean moved `w·|d|`
/// from the other, which is then within 2σ).
fn combine(a: TimeEstimate, b: TimeEstimate) -> TimeEstimate {
    let (va, vb) = (a.sigma_ns.powi(2).max(1.0), b.sigma_ns.powi(2).max(1.0));
    let wa = vb / (va + vb);
    let d_ns = (b.gps_ns - a.gps_ns) as f64;
    let gps_ns = a.gps_ns + ((1.0 - wa) * d_ns).round() as i64;
    let birge = d_ns.abs() / (va + vb).sqrt();
    let sigma_ns =
        ((va * vb / (va + vb)).sqrt() * birge.max(1.0)).max(wa.max(1.0 - wa) * d_ns.abs() / 2.0);
    TimeEstimate { gps_ns, sigma_ns, state: a.state }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GPS0: i64 = 1_350_000_000_000_000_000;
    const HOST0: i64 = 80_000_000_000;

    /// Host clock 12 ppm fast; true host reading at GPS time `g`.
    fn host_at(g: i64) -> HostNs {
        HostNs(HOST0 + ((g - GPS0) as f64 * (1.0 + 12e-6)) as i64)
    }

    #[test]
    fn two_envelopes_are_averaged_and_their_disagreement_widens_sigma() {
        let t = |gps_ns, sigma_ns| TimeEstimate {
            gps_ns: GpsNs(gps_ns),
            sigma_ns,
            state: SyncState::Coarse,
        };
        // Equal σ: the middle, σ/√2.
        let c = combine(t(1_000, 100.0), t(1_100, 100.0));
        assert_eq!(c.gps_ns, GpsNs(1_050));
        assert!((c.sigma_ns - 100.0 / 2f64.sqrt()).abs() < 1e-9);
        // 3:1 in σ: 9:1 in weight.
        let c = combine(t(0, 300.0), t(1_000, 100.0));
        assert_eq!(c.gps_ns, GpsNs(900));
        // 1 ms apart with σ 100 µs each: one is wrong; the Birge ratio (7.07) scales σ/√2 to
        // half the gap.
        let c = combine(t(0, 100_000.0), t(1_000_000, 100_000.0));
        assert_eq!(c.gps_ns, GpsNs(500_000));
        assert!((c.sigma_ns - 500_000.0).abs() < 1e-6, "{}", c.sigma_ns);
        // Consistent within their σ (ratio 0.5): σ is the plain combination.
        let c = combine(t(0, 100_000.0), t(70_711, 100_000.0));
        assert!((c.sigma_ns - 100_000.0 / 2f64.sqrt()).abs() < 1.0, "{}", c.sigma_ns);
        // The live rig's case (issue 12): the POS envelope 0.17 ms early with σ 104 µs, the
        // reports right with σ 124 µs. Plain σ 80 µs left the mean's 99 µs error at 1.25σ
        // with no sign of trouble; the ratio 1.07 scales σ to 85 µs.
        let c = combine(t(-168_000, 104_000.0), t(5_000, 124_000.0));
        let plain = (104_000f64.powi(2) * 124_000f64.powi(2)
            / (104_000f64.powi(2) + 124_000f64.powi(2)))
        .sqrt();
        assert!((c.sigma_ns / plain - 173.0 / 161.8).abs() < 0.01, "{} vs {plain}", c.sigma_ns);
        // A precise source far off a loose one: the mean sits near the precise one, and σ keeps
        // it within 2σ of the loose one (σ ≥ w·d/2).
        let c = combine(t(0, 20_000.0), t(600_000, 400_000.0));
        let w = 400_000f64.powi(2) / (400_000f64.powi(2) + 20_000f64.powi(2));
        assert!(c.sigma_ns >= w * 600_000.0 / 2.0 - 1.0, "{}", c.sigma_ns);
        assert!((600_000 - c.gps_ns.ns()) as f64 <= 2.0 * c.sigma_ns + 1.0);
    }

    /// A SYNC producer that lost its PPS lock free-runs 20 ppm fast: the grid follows its
    /// SYNCs with a µs σ while the POS envelope (σ ≈ 110 µs) stays right. Once they disagree by
    /// more than 4 combined σ the answer's σ covers the grid's error; before that the error is
    /// within the gate.
    #[test]
    fn a_grid_that_drifts_from_the_other_sources_is_not_trusted_alone() {
        let env = EnvelopeConfig {
            latency_min_ns: 3_000_000,
            latency_sigma_ns: 100_000.0,
            ..Default::default()
        };
        let grid = SyncGridConfig {
            period_ns: 5_000_000,
            phase_ns: 0,
            envelope: EnvelopeConfig {
                latency_min_ns: 55_000,
                latency_sigma_ns: 1_000.0,
                bucket_ns: 250_000_000,
                window_buckets: 40,
                stale_after_ns: 1_000_000_000,
                single_message_sigma_ns: 135_000.0,
                ..Default::default()
            },
        };
        let mut c = HostClock::new(PpsConfig::default(), env).with_sync_grid(grid);
        let (mut worst_inside, mut gated) = (0.0f64, 0);
        for k in 0..10_000i64 {
            // 5 ms steps of GPS time: a POS message every 10 ms, a SYNC every 5 ms.
            let g = GPS0 + k * 5_000_000;
            if k % 2 == 0 {
                c.on_message(host_at(g) + 3_000_000 + (k * 7919 % 300_000), GpsNs(g));
            }
            // After 10 s the producer free-runs: its SYNC k is due at g + 20 ppm of the time since.
            let drift_ns = if k > 2_000 { (k - 2_000) * 100 } else { 0 };
            c.on_sync(host_at(g + 55_000 + drift_ns));
            if k % 50 == 0 && k > 400 {
                let h = host_at(g + 1_000_000);
                let e = c.to_gps(h).unwrap();
                let err = (e.gps_ns.ns() - (g + 1_000_000)).abs() as f64;
                if e.state == SyncState::Coarse {
                    gated += 1;
                    assert!(err <= 2.0 * e.sigma_ns + 1.0, "k {k}: error {err}, σ {}", e.sigma_ns);
                } else {
                    worst_inside = worst_inside.max(err);
                }
            }
        }
        // Drift reaches the gate (4·√(1² + ~110²) µs ≈ 0.44 ms) after ~22 s of the 40 s left.
        assert!(gated > 0, "the drifting grid was never gated");
        assert!(worst_inside < 4.5 * 110_000.0, "error inside the gate {worst_inside} ns");
    }

    /// The drifting producer of the test above beside a trigger board whose exposure reports
    /// time the host to ~2 µs: the grid and the reports disagree beyond 4 combined σ once the
    /// grid's estimate has followed the drift ~11 µs off (its window fit lags the SYNCs: ~1.5 s
    /// at 20 ppm), where the coarse gate alone took ~22 s and ~0.44 ms, and every gated answer
    /// covers the truth within 2σ.
    #[test]
    fn a_grid_that_drifts_from_the_exposure_reports_is_not_trusted() {
        let env = EnvelopeConfig {
            latency_min_ns: 3_000_000,
            latency_sigma_ns: 100_000.0,
            ..Default::default()
        };
        let precise = |latency_min_ns, latency_sigma_ns| EnvelopeConfig {
            latency_min_ns,
            latency_sigma_ns,
            bucket_ns: 250_000_000,
            window_buckets: 40,
            stale_after_ns: 1_000_000_000,
            single_message_sigma_ns: 135_000.0,
            ..Default::default()
        };
        let grid = SyncGridConfig {
            period_ns: 5_000_000,
            phase_ns: 0,
            envelope: precise(55_000, 1_000.0),
        };
        let reports =
            ExposureReportConfig { frame_ns: 138_000, envelope: precise(335_000, 2_000.0) };
        let mut c = HostClock::new(PpsConfig::default(), env)
            .with_sync_grid(grid)
            .with_exposure_reports(reports);
        let (mut worst_inside, mut worst_z, mut gated, mut first_gated) = (0.0f64, 0.0f64, 0, None);
        for k in 0..6_000i64 {
            let g = GPS0 + k * 5_000_000;
            if k % 2 == 0 {
                c.on_message(host_at(g) + 3_000_000 + (k * 7919 % 300_000), GpsNs(g));
            }
            // 25 fps: an exposure report every 8 SYNC periods, sent when ready.
            if k % 8 == 3 {
                let fall = g + 1_000_000;
                c.on_exposure_report(host_at(fall + 335_000), Some(1_000_000), GpsNs(fall), 500.0);
            }
            let drift_ns = if k > 2_000 { (k - 2_000) * 100 } else { 0 };
            c.on_sync(host_at(g + 55_000 + drift_ns));
            if k % 10 == 0 && k > 400 {
                let h = host_at(g + 1_000_000);
                let e = c.to_gps(h).unwrap();
                let err = (e.gps_ns.ns() - (g + 1_000_000)).abs() as f64;
                if e.state == SyncState::Coarse {
                    gated += 1;
                    first_gated.get_or_insert(k);
                    worst_z = worst_z.max(err / e.sigma_ns);
                } else {
                    worst_inside = worst_inside.max(err);
                }
            }
        }
        assert!(gated > 0, "the drifting grid was never gated");
        // Within 2 s of the drift's start (k 2000; measured k 2310), where the coarse gate alone
        // took ~22 s.
        let first = first_gated.unwrap();
        assert!(first < 2_000 + 400, "first gated at k {first}");
        assert!(worst_inside < 15_000.0, "error inside the gate {worst_inside} ns");
        assert!(worst_z <= 2.0, "a gated answer {worst_z:.2} σ off");
    }

    /// 30 s of a 25 fps camera whose trigger board reports each exposure 200 µs after the
    /// strobe's falling edge (+ 135 µs of frame), beside a POS envelope (σ 100 µs). `held(k)`:
    /// how long another frame held report k back (0: sent when ready), and the bus idle time
    /// before it that the ingest measured. Returns the worst |error| and the σ at its time, over
    /// the last 25 s.
    fn exposure_report_run(firmware_delay_ns: i64, held: impl Fn(i64) -> i64) -> (f64, f64, u64) {
        let env = EnvelopeConfig {
            latency_min_ns: 3_000_000,
            latency_sigma_ns: 100_000.0,
            ..Default::default()
        };
        let reports = ExposureReportConfig {
            frame_ns: 138_000,
            envelope: EnvelopeConfig {
                latency_min_ns: 335_000,
                latency_sigma_ns: 2_000.0,
                bucket_ns: 500_000_000,
                window_buckets: 40,
                stale_after_ns: 2_000_000_000,
                single_message_sigma_ns: 10_000.0,
                ..Default::default()
            },
        };
        let mut c = HostClock::new(PpsConfig::default(), env).with_exposure_reports(reports);
        let (mut worst, mut sigma_at_worst) = (0.0f64, 0.0);
        for k in 0..750i64 {
            let g = GPS0 + k * 40_000_000;
            for j in 0..4 {
                let gp = g + j * 10_000_000;
                c.on_message(
                    host_at(gp) + 3_000_000 + (k * 7919 + j * 104_729) % 400_000,
                    GpsNs(gp),
                );
            }
            let fall = g + 1_000_000;
            let hold = held(k);
            let idle = if hold > 0 { 3_000 } else { 1_000_000 };
            let stamp = host_at(fall + firmware_delay_ns + 135_000 + hold);
            c.on_exposure_report(stamp, Some(idle), GpsNs(fall), 500.0);
            if k > 125 {
                let t = g + 20_000_000;
                let e = c.to_gps(host_at(t)).unwrap();
                let err = (e.gps_ns.ns() - t).abs() as f64;
                if err > worst {
                    (worst, sigma_at_worst) = (err, e.sigma_ns);
                }
            }
        }
        (worst, sigma_at_worst, c.exposure_reports_held())
    }

    /// The exposure reports time the host clock to µs when some are sent as soon as they are
    /// ready; reports that another frame may have held are left out, so a bus schedule locked
    /// to the exposures (every report behind the same frame) costs the precision, not the
    /// honesty; a wrong firmware delay is caught by the coarse sources.
    #[test]
    fn exposure_reports_time_the_host_clock_and_held_ones_are_left_out() {
        // Two of three held back by 20–130 µs: the unheld third sets the floor.
        let (err, sigma, held) = exposure_report_run(200_000, |k| {
            if k % 3 == 0 { 0 } else { 20_000 + (k * 37_813) % 110_000 }
        });
        assert!(err < 3_000.0 && sigma < 5_000.0, "error {err} ns, σ {sigma} ns");
        assert_eq!(held, 500);
        // Every report behind the same 100 µs frame: none used; the POS envelope answers, with
        // its own σ.
        let (err, sigma, held) = exposure_report_run(200_000, |_| 100_000);
        assert_eq!(held, 750);
        assert!(sigma > 50_000.0 && err <= 3.0 * sigma, "error {err} ns, σ {sigma} ns");
        // The board's firmware waits 2 ms, not the configured 200 µs: the reports' floor is
        // 1.8 ms off, far beyond the gate against the POS envelope — the reports are not
        // trusted alone, and the answer is the coarse one with its σ.
        let (err, sigma, _) = exposure_report_run(2_000_000, |_| 0);
        assert!(sigma > 50_000.0 && err <= 3.0 * sigma, "error {err} ns, σ {sigma} ns");
    }

    #[test]
    fn pps_takes_over_then_holdover_then_envelope() {
        let env = EnvelopeConfig { latency_min_ns: 3_000_000, ..Default::default() };
        let mut c = HostClock::new(PpsConfig::default(), env);
        assert_eq!(c.state(HostNs(HOST0)), SyncState::Unsynced);
        // 100 Hz POS messages with 3..5 ms latency; PPS every second with 1 µs of jitter.
        for k in 0..2000i64 {
            let g = GPS0 + k * 10_000_000;
            c.on_message(host_at(g) + 3_000_000 + (k * 7919 % 2_000_000), GpsNs(g));
            if k % 100 == 0 {
                assert!(c.on_pps(host_at(g) + (k % 3) * 500), "edge {k} rejected");
            }
        }
        let g = GPS0 + 19_995_000_000;
        let e = c.to_gps(host_at(g)).unwrap();
        assert_eq!(e.state, SyncState::Locked);
        assert!((e.gps_ns.ns() - g).abs() < 3_000, "locked error {}", e.gps_ns.ns() - g);
        // Messages continue but PPS stops: holdover first, envelope (Coarse) once holdover σ is worse.
        for k in 2000..40_000i64 {
            let g = GPS0 + k * 10_000_000;
            c.on_message(host_at(g) + 3_000_000 + (k * 7919 % 2_000_000), GpsNs(g));
        }
        let g5 = GPS0 + 25_000_000_000;
        assert_eq!(c.to_gps(host_at(g5)).unwrap().state, SyncState::Holdover);
        let g_late = GPS0 + 399_000_000_000;
        let late = c.to_gps(host_at(g_late)).unwrap();
        assert_eq!(late.state, SyncState::Coarse);
        assert!(
            (late.gps_ns.ns() - g_late).abs() < 500_000,
            "coarse error {}",
            late.gps_ns.ns() - g_late
        );
    }
}

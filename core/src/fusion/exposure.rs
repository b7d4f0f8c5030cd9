//! Exposure timing: every camera pulse turned into a numbered exposure with its mid-exposure GPS
//! time, that time's 1σ and its sync state.
//!
//! Pulses come from three kinds of source (see `protocols::pulse`):
//! * POS event marks — already GPS time (MARKxTIME), σ = the mark resolution.
//! * The trigger board — its µs counter mapped to GPS by the board's own PPS reports
//!   ([`TriggerBoardClock`]), each labelled with its GPS second through the host clock.
//! * Host-stamped strobes (PPS/GPIO line) — host monotonic mapped through the host clock model.
//!
//! The strobe edge is the start of the exposure unless configured otherwise; mid-exposure is
//! `edge + exposure/2` (exposure length from the board frame or the camera config).
//!
//! Frame numbers: a source with its own counter (trigger board) uses it, unwrapped; a source
//! without (event marks, GPIO) counts pulses, and a gap of k frame periods between consecutive
//! pulses advances the number by k, so a missing pulse does not shift every later frame. Pulses
//! closer than half a period to the previous one are rejected as duplicates (counted).
//!
//! A timer that replaces another (the daemon rebuilds its pipeline when a reload changes the
//! engine) continues the old one's numbering from its [`FrameMark`]
//! ([`ExposureTimer::resume_after`]), so frame numbers stay unique across the recordings of
//! one daemon run: a board counter above the mark is kept (stable per board frame), anything
//! else numbers on from the mark by the time gap.

use crate::clock::host::HostClock;
use crate::clock::pps::{PpsClock, PpsConfig};
use crate::clock::{BoardNs, GpsNs, HostNs, SyncState, TimeEstimate, label_second};

/// Where the strobe edge sits in the exposure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StrobeEdge {
    /// The edge marks the start of the exposure.
    Start,
    /// The edge marks the middle of the exposure.
    Middle,
    /// The edge marks the end of the exposure.
    End,
}

/// Exposure timing configuration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ExposureConfig {
    /// Nominal frame period (ns), for gap detection: 1e9 / fps.
    pub frame_period_ns: i64,
    /// Exposure length (ns) when the pulse source does not report it.
    pub exposure_ns: i64,
    /// Which edge the strobe marks.
    pub strobe_edge: StrobeEdge,
    /// 1σ of an event mark's time (ns).
    pub mark_sigma_ns: f64,
}

/// One exposure, on GPS time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Exposure {
    /// Frame number.
    pub frame: u64,
    /// Mid-exposure GPS time.
    pub mid_gps_ns: GpsNs,
    /// 1σ of `mid_gps_ns`, ns.
    pub sigma_ns: f64,
    /// Sync state of the time.
    pub state: SyncState,
    /// Exposure length used, ns.
    pub exposure_ns: i64,
}

/// Where an [`ExposureTimer`]'s numbering stands: its last frame and that frame's
/// mid-exposure GPS time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FrameMark {
    /// The last frame numbered.
    pub frame: u64,
    /// Its mid-exposure GPS time, ns.
    pub mid_gps_ns: i64,
}

/// Counters of an [`ExposureTimer`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ExposureStats {
    /// Exposures produced.
    pub exposures: u64,
    /// Frames inferred missing from gaps or counter jumps.
    pub missing: u64,
    /// Pulses rejected as duplicates.
    pub duplicates: u64,
    /// Pulses dropped because their time could not be put on GPS time.
    pub unsynced: u64,
}

/// Turns pulse edges into numbered exposures.
#[derive(Debug, Clone)]
pub struct ExposureTimer {
    cfg: ExposureConfig,
    last: Option<(u64, i64)>,
    /// Added to the source's counter: nonzero once the source restarted (its counter began
    /// again from 0) so that frame numbers keep increasing.
    counter_base: u64,
    /// The source restarted and no pulse has come since: the next one re-anchors the base.
    restarted: bool,
    /// `last` is another timer's ([`ExposureTimer::resume_after`]) and no pulse has come since.
    resumed: bool,
    stats: ExposureStats,
}

impl ExposureTimer {
    /// A timer whose first exposure will be frame 0 (or the source's counter).
    pub fn new(cfg: ExposureConfig) -> Self {
        Self {
            cfg,
            last: None,
            counter_base: 0,
            restarted: false,
            resumed: false,
            stats: ExposureStats::default(),
        }
    }

    /// The last frame numbered, if any.
    pub fn last_frame(&self) -> Option<FrameMark> {
        self.last.map(|(frame, mid_gps_ns)| FrameMark { frame, mid_gps_ns })
    }

    /// Continue the numbering of the timer this one replaces, whose last frame was `mark`.
    /// The next pulse becomes: its counter, when the source has one and it is above
    /// `mark.frame` (a trigger board's frame keeps its number); otherwise `mark.frame + k`
    /// for a pulse k frame periods after `mark` (at least 1). A pulse within half a period
    /// of `mark` is a duplicate of that frame. Call it before the first pulse.
    pub fn resume_after(&mut self, mark: FrameMark) {
        if self.last.is_none() {
            self.last = Some((mark.frame, mark.mid_gps_ns));
            self.resumed = true;
        }
    }

    /// The pulse source restarted (a trigger board's boot-up): its counter begins again. The
    /// board triggers the camera, so while it was down nothing was exposed: its new counter
    /// (from 0 at boot) continues the numbering after the last frame; a source without a
    /// counter goes on with the next frame.
    pub fn on_source_restart(&mut self) {
        self.restarted = true;
    }

    /// Counters.
    pub fn stats(&self) -> ExposureStats {
        self.stats
    }

    fn mid(&self, edge_gps_ns: i64, exposure_ns: i64) -> i64 {
        match self.cfg.strobe_edge {
            StrobeEdge::Start => edge_gps_ns + exposure_ns / 2,
            StrobeEdge::Middle => edge_gps_ns,
            StrobeEdge::End => edge_gps_ns - exposure_ns / 2,
        }
    }

    /// A pulse whose edge is on GPS time (`edge` from a clock model or an event mark), with the
    /// source's frame counter if it has one (already unwrapped) and exposure length if reported.
    pub fn on_pulse(
        &mut self,
        edge: Option<TimeEstimate>,
        counter: Option<u64>,
        exposure_ns: Option<i64>,
    ) -> Option<Exposure> {
        let Some(edge) = edge else {
            self.stats.unsynced += 1;
            return None;
        };
        let exposure_ns = exposure_ns.unwrap_or(self.cfg.exposure_ns);
        let mid = self.mid(edge.gps_ns.ns(), exposure_ns);
        let period = self.cfg.frame_period_ns.max(1);
        if let (true, Some((lf, lt))) = (self.restarted, self.last) {
            if mid - lt < period / 2 {
                self.stats.duplicates += 1;
                return None;
            }
            // The board that fires the camera was down: nothing was exposed meanwhile. Its new
            // counter counts the exposures since it booted (pulses dropped while its clock was
            // not yet synchronised included); event marks have no counter.
            let frame = lf + 1 + counter.unwrap_or(0);
            if counter.is_some() {
                self.counter_base = lf + 1;
            }
            self.restarted = false;
            return Some(self.numbered(frame, mid, &edge, exposure_ns));
        }
        self.restarted = false;
        if let (true, Some((lf, lt))) = (self.resumed, self.last) {
            let dt = mid - lt;
            if dt < period / 2 {
                self.stats.duplicates += 1;
                return None;
            }
            self.resumed = false;
            let by_time = lf.saturating_add(((dt + period / 2) / period).max(1) as u64);
            let frame = match counter {
                Some(c) if c > lf => c,
                Some(c) => {
                    self.counter_base = by_time - c;
                    by_time
                }
                None => by_time,
            };
            self.stats.missing += frame - lf - 1;
            return Some(self.numbered(frame, mid, &edge, exposure_ns));
        }
        let counter = counter.map(|c| c + self.counter_base);
        let frame = match (self.last, counter) {
            (None, c) => c.unwrap_or(0),
            (Some((lf, _)), Some(c)) => {
                if c <= lf {
                    self.stats.duplicates += 1;
                    return None;
                }
                self.stats.missing += c - lf - 1;
                c
            }
            (Some((lf, lt)), None) => {
                let dt = mid - lt;
                if dt < period / 2 {
                    self.stats.duplicates += 1;
                    return None;
                }
                let k = ((dt + period / 2) / period).max(1) as u64;
                self.stats.missing += k - 1;
                lf + k
            }
        };
        Some(self.numbered(frame, mid, &edge, exposure_ns))
    }

    /// Exposure `frame` at mid-exposure `mid` (GPS ns) with `edge`'s σ and state: the last
    /// frame from now on, counted.
    fn numbered(
        &mut self,
        frame: u64,
        mid: i64,
        edge: &TimeEstimate,
        exposure_ns: i64,
    ) -> Exposure {
        self.last = Some((frame, mid));
        self.stats.exposures += 1;
        Exposure {
            frame,
            mid_gps_ns: crate::clock::GpsNs(mid),
            sigma_ns: edge.sigma_ns,
            state: edge.state,
            exposure_ns,
        }
    }

    /// An event-mark pulse (GPS time already).
    pub fn on_mark(&mut self, edge_gps_ns: GpsNs) -> Option<Exposure> {
        let e = TimeEstimate {
            gps_ns: edge_gps_ns,
            sigma_ns: self.cfg.mark_sigma_ns,
            state: SyncState::Locked,
        };
        self.on_pulse(Some(e), None, None)
    }
}

/// The trigger board's µs counter → GPS time, from the board's PPS reports.
#[derive(Debug, Clone)]
pub struct TriggerBoardClock {
    pps: PpsClock,
    unlabelled: u64,
}

impl TriggerBoardClock {
    /// A model with no PPS report yet. `cfg.edge_sigma_ns` is the board's edge resolution.
    pub fn new(cfg: PpsConfig) -> Self {
        Self { pps: PpsClock::new(cfg), unlabelled: 0 }
    }

    /// The board reported a PPS edge at `board_ns`; its frame reached the host at `host_rx_ns`,
    /// which the host clock puts near the GPS second it marks.
    pub fn on_pps_report(
        &mut self,
        board_ns: BoardNs,
        host_rx_ns: HostNs,
        host: &HostClock,
    ) -> bool {
        let label = host.to_gps(host_rx_ns).and_then(|c| label_second(c.gps_ns, c.sigma_ns));
        match label {
            Some(sec) => self.pps.on_edge(board_ns.ns(), sec.ns()),
            None => {
                self.unlabelled += 1;
                false
            }
        }
    }

    /// The model of the same board after it rebooted: its counter starts again, so every edge
    /// is forgotten, but it runs on the same oscillator, so the frequency learnt so far carries
    /// over as a prior (widened by the oscillator's configured wander): the first labelled PPS
    /// report after the boot already times its pulses.
    pub fn rebooted(&self) -> Self {
        let cfg = *self.pps.config();
        let prior = self.pps.frequency_for_successor();
        Self { pps: PpsClock::new(cfg).with_frequency_prior(prior), unlabelled: self.unlabelled }
    }

    /// GPS time of a board time.
    pub fn to_gps(&self, board_ns: BoardNs) -> Option<TimeEstimate> {
        self.pps.to_gps(board_ns.ns())
    }

    /// Board clock frequency error relative to GPS.
    pub fn drift(&self) -> Option<f64> {
        self.pps.drift()
    }

    /// PPS reports that could not be labelled.
    pub fn unlabelled(&self) -> u64 {
        self.unlabelled
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::envelope::EnvelopeConfig;

    fn cfg() -> ExposureConfig {
        ExposureConfig {
            frame_period_ns: 40_000_000,
            exposure_ns: 2_000_000,
            strobe_edge: StrobeEdge::Start,
            mark_sigma_ns: 20.0,
        }
    }

    #[test]
    fn marks_number_frames_across_gaps_and_duplicates() {
        let mut t = ExposureTimer::new(cfg());
        let g0 = 1_400_000_000_000_000_000i64;
        let e0 = t.on_mark(GpsNs(g0)).unwrap();
        assert_eq!((e0.frame, e0.mid_gps_ns.ns()), (0, g0 + 1_000_000));
        assert_eq!(t.on_mark(GpsNs(g0 + 40_000_100)).unwrap().frame, 1);
        // Two pulses missing: the next arrives 3 periods later.
        assert_eq!(t.on_mark(GpsNs(g0 + 160_000_000)).unwrap().frame, 4);
        assert!(t.on_mark(GpsNs(g0 + 160_000_500)).is_none()); // duplicate
        let s = t.stats();
        assert_eq!((s.exposures, s.missing, s.duplicates), (3, 2, 1));
    }

    #[test]
    fn counter_source_and_edge_positions() {
        let mut t = ExposureTimer::new(ExposureConfig { strobe_edge: StrobeEdge::End, ..cfg() });
        let e =
            |g| Some(TimeEstimate { gps_ns: GpsNs(g), sigma_ns: 500.0, state: SyncState::Locked });
        assert_eq!(
            t.on_pulse(e(1_000_000_000), Some(7), Some(4_000_000)).unwrap().mid_gps_ns.ns(),
            998_000_000
        );
        assert_eq!(t.on_pulse(e(1_080_000_000), Some(9), None).unwrap().frame, 9);
        assert!(t.on_pulse(e(1_120_000_000), Some(9), None).is_none());
        assert!(t.on_pulse(None, Some(10), None).is_none());
        assert_eq!(t.stats().missing, 1);
        assert_eq!(t.stats().unsynced, 1);
    }

    #[test]
    fn a_restarted_counter_numbers_on_from_the_last_frame() {
        let mut t = ExposureTimer::new(cfg());
        let e =
            |g| Some(TimeEstimate { gps_ns: GpsNs(g), sigma_ns: 500.0, state: SyncState::Locked });
        let g0 = 1_400_000_000_000_000_000i64;
        assert_eq!(t.on_pulse(e(g0), Some(1000), None).unwrap().frame, 1000);
        assert_eq!(t.on_pulse(e(g0 + 40_000_000), Some(1001), None).unwrap().frame, 1001);
        // The board reboots; its counter restarts at 0. Without the restart the pulse is
        // a duplicate (counter ≤ last).
        let mut plain = t.clone();
        assert!(plain.on_pulse(e(g0 + 2_040_000_000), Some(0), None).is_none());
        t.on_source_restart();
        // Pulses before the board clock is synchronised again are dropped and keep the restart.
        assert!(t.on_pulse(None, Some(0), None).is_none());
        // Nothing was exposed while the board was down: its counter 0 (dropped above, no
        // clock yet) was frame 1002, so counter 1 is frame 1003; later frames follow the
        // counter, gaps included.
        let f = t.on_pulse(e(g0 + 2_040_000_000), Some(1), None).unwrap();
        assert_eq!(f.frame, 1003);
        assert_eq!(t.on_pulse(e(g0 + 2_080_000_000), Some(2), None).unwrap().frame, 1004);
        assert_eq!(t.on_pulse(e(g0 + 2_160_000_000), Some(4), None).unwrap().frame, 1006);
        assert_eq!(t.stats().missing, 1);
        // Event marks (no counter) after a restart: the next frame too, not the time gap.
        let mut m = ExposureTimer::new(cfg());
        assert_eq!(m.on_mark(GpsNs(g0)).unwrap().frame, 0);
        m.on_source_restart();
        assert_eq!(m.on_mark(GpsNs(g0 + 1_000_000_000)).unwrap().frame, 1);
        assert_eq!(m.on_mark(GpsNs(g0 + 1_080_000_000)).unwrap().frame, 3);
    }

    #[test]
    fn a_timer_resumed_after_another_numbers_on_without_repeating() {
        let e =
            |g| Some(TimeEstimate { gps_ns: GpsNs(g), sigma_ns: 500.0, state: SyncState::Locked });
        let g0 = 1_400_000_000_000_000_000i64;
        let mut old = ExposureTimer::new(cfg());
        for k in 0..400 {
            old.on_mark(GpsNs(g0 + k * 40_000_000));
        }
        let mark = old.last_frame().unwrap();
        assert_eq!((mark.frame, mark.mid_gps_ns), (399, g0 + 399 * 40_000_000 + 1_000_000));
        // Event marks: the new timer's first pulse 2 s later is frame 399 + 50, then on.
        let mut m = ExposureTimer::new(cfg());
        m.resume_after(mark);
        assert!(m.on_mark(GpsNs(g0 + 399 * 40_000_000 + 300)).is_none(), "a duplicate of 399");
        assert_eq!(m.on_mark(GpsNs(g0 + 449 * 40_000_000)).unwrap().frame, 449);
        assert_eq!(m.on_mark(GpsNs(g0 + 450 * 40_000_000)).unwrap().frame, 450);
        // A board counter above the mark keeps its number ...
        let mut b = ExposureTimer::new(cfg());
        b.resume_after(mark);
        assert_eq!(b.on_pulse(e(g0 + 410 * 40_000_000), Some(410), None).unwrap().frame, 410);
        assert_eq!(b.on_pulse(e(g0 + 411 * 40_000_000), Some(411), None).unwrap().frame, 411);
        // ... one at or below it (a board restarted since) numbers on by time, and later
        // pulses follow its counter from there.
        let mut r = ExposureTimer::new(cfg());
        r.resume_after(mark);
        assert_eq!(r.on_pulse(e(g0 + 402 * 40_000_000), Some(5), None).unwrap().frame, 402);
        assert_eq!(r.on_pulse(e(g0 + 403 * 40_000_000), Some(6), None).unwrap().frame, 403);
        assert_eq!(r.on_pulse(e(g0 + 405 * 40_000_000), Some(8), None).unwrap().frame, 405);
        // Resuming is only for a fresh timer.
        let mut used = ExposureTimer::new(cfg());
        used.on_mark(GpsNs(g0));
        used.resume_after(mark);
        assert_eq!(used.last_frame().unwrap().frame, 0);
    }

    #[test]
    fn trigger_board_clock_maps_drifting_counter() {
        // Host clock: 100 Hz POS messages, 1 ms latency, host == GPS − 5e17 (no drift).
        let mut host = HostClock::new(
            PpsConfig::default(),
            EnvelopeConfig { latency_min_ns: 1_000_000, ..Default::default() },
        );
        let g0 = 1_400_000_000_000_000_000i64;
        let off = 500_000_000_000_000_000i64;
        for k in 0..1000 {
            let g = g0 + k * 10_000_000;
            host.on_message(HostNs(g - off + 1_000_000), GpsNs(g));
        }
        // Board runs 50 ppm fast, reports each PPS edge ~2 ms later over CAN.
        let mut b =
            TriggerBoardClock::new(PpsConfig { edge_sigma_ns: 1_000.0, ..Default::default() });
        let board = |g: i64| 3_000_000_000i64 + ((g - g0) as f64 * (1.0 + 50e-6)) as i64;
        for s in 0..10 {
            let g = g0 + s * 1_000_000_000;
            assert!(b.on_pps_report(BoardNs(board(g)), HostNs(g - off + 2_000_000), &host));
        }
        let g = g0 + 9_500_000_000;
        let e = b.to_gps(BoardNs(board(g))).unwrap();
        assert!((e.gps_ns.ns() - g).abs() < 1_000, "board→GPS error {}", e.gps_ns.ns() - g);
        assert!((b.drift().unwrap() + 50e-6).abs() < 1e-7);
    }
}

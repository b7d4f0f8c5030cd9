//! The fusion engine: sans-IO, `feed(now, input)` then `poll()` for exposure EOs.
//!
//! Inputs are decoded device messages with the times the drivers measured; the engine owns the
//! clock models that put them on GPS time, one [`TimeSeries`] per stream, and the exposure queue.
//! An exposure is fused once the POS and every gimbal axis have samples on both sides of its
//! mid-exposure time, or, when they do not arrive, once `max_wait_ns` of GPS time has passed:
//! then the nearest samples are extrapolated up to `max_extrapolation_ns` (flagged
//! `extrapolated`) and beyond that the output is flagged `degraded` — never silently.
//!
//! Per exposure: POS position by cubic Hermite with velocity in ECEF, attitude by slerp of
//! `ecef_from_body` (so the local frames of the two samples cannot disagree), each encoder
//! angle linearly with unwrapping; the kinematic chain gives the camera pose; covariance is
//! propagated from the POS σ (latest INSSTDEV, or the configured default if none is fresh),
//! encoder quantisation plus encoder time σ × gimbal rate, exposure time σ × platform and
//! gimbal rates, and boresight σ. Where the POS reported MARKxPVA for the exposure's strobe, the
//! engine compares it with its own interpolation at the strobe time and reports the difference.
//!
//! The parts: [`super::input`] (what it is fed), [`super::config`] (how it is configured),
//! [`super::interpolation`] (pose and angles at an instant), [`super::eo`] (what it produces);
//! their public items are re-exported here.

use std::collections::VecDeque;

use georef::chain::{ChainError, ChainSigmas, GimbalAngles, KinematicChain, PosPose, PoseRates};
use georef::interpolate::wrap_pi;
use georef::intersect::Ellipsoid;
use nalgebra::SMatrix;
use serde::Serialize;

use super::config::mounting_covariance;
pub use super::config::{
    DEFAULT_MARK_TOLERANCE_M, DEFAULT_MARK_TOLERANCE_RAD, DEFAULT_MAX_GIMBAL_RATE_RAD_S,
    DEFAULT_POS_TIME_HOLD_NS, DEFAULT_POS_TIME_TOLERANCE_NS, EngineConfig, FusionOptions,
    StrobeSource,
};
pub use super::eo::{EoFlags, ExposureEo, MarkCheck, SampleQuality};
use super::exposure::{Exposure, ExposureTimer, StrobeEdge, TriggerBoardClock};
use super::input::AngleSample;
pub use super::input::{Axis, Input, PosSample, PosSigma};
use super::integrity::{PosTimeCheck, PosTimeMonitor, PosTimeStats, Reasons};
use super::interpolation::{AngleAt, InterpPose, Interpolator};
use super::sample_log::{SampleLog, SampleTime, Stream};
use super::series::{Bracket, TimeSeries};
use crate::clock::host::HostClock;
use crate::clock::{BoardNs, GpsNs, HostNs, SyncState, TimeEstimate};

/// EOs within this of a refused encoder sample are degraded, ns.
pub const IMPLAUSIBLE_HOLD_NS: i64 = 500_000_000;

/// Consecutive refused samples of an axis after which the new values are taken (the gimbal
/// really is there, e.g. an encoder re-homed): 0.1 s at 200 Hz. The refusals degrade the EOs
/// around them either way.
pub const IMPLAUSIBLE_REANCHOR: u32 = 20;

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct EngineStats {
    /// EOs produced.
    pub eos: u64,
    /// EOs flagged degraded.
    pub degraded: u64,
    /// Encoder samples dropped because the host clock had no GPS mapping yet and the
    /// holding buffer ([`UNSYNCED_ENCODER_HOLD`]) was full.
    pub encoder_unsynced: u64,
    /// Marks on other inputs than the strobe input (ignored).
    pub other_marks: u64,
    /// POS time continuity against the host clock.
    pub pos_time: PosTimeStats,
    /// EOs whose MARKxPVA disagreed with podd's interpolation beyond the tolerance.
    pub mark_disagreements: u64,
    /// Trigger-board restarts (boot-up message) seen.
    pub trigger_restarts: u64,
    /// Encoder samples refused as implausible (beyond the gimbal's rate limit).
    pub encoder_implausible: u64,
    /// Encoder samples re-timed when the host clock improved ([`RETIME_ABOVE_NS`]).
    pub encoder_retimed: u64,
}

/// The engine.
#[derive(Debug)]
pub struct Engine {
    cfg: EngineConfig,
    chain: KinematicChain,
    ell: Ellipsoid,
    host: HostClock,
    board: TriggerBoardClock,
    timer: ExposureTimer,
    pos: TimeSeries<PosSample>,
    az: TimeSeries<AngleSample>,
    el: TimeSeries<AngleSample>,
    mark_pva: VecDeque<PosSample>,
    sigma: Option<PosSigma>,
    leap_s: Option<i32>,
    pending: VecDeque<(Exposure, i64)>,
    out: VecDeque<ExposureEo>,
    /// Encoder samples (axis, host ns, angle) that arrived before the host clock had a GPS
    /// mapping: held, and mapped once it has one (the run's first exposures need them).
    unsynced_encoders: VecDeque<(Axis, HostNs, f64)>,
    /// Encoder samples in the series timed with σ above [`RETIME_ABOVE_NS`] and not re-timed
    /// yet, oldest first, as they are in the series: re-timed when the host clock improves
    /// (`retime_encoders`).
    provisional: VecDeque<(Axis, AngleSample)>,
    /// Samples re-timed whose σ is still above [`RETIME_ABOVE_NS`], oldest first: re-timed
    /// again when the clock improves again.
    retimed_coarse: VecDeque<(Axis, AngleSample)>,
    /// Trigger-board exposure reports that arrived before the board clock had a GPS mapping
    /// (start-up, or after the board rebooted until its first labelled PPS report): held,
    /// oldest first, and timed once it has one.
    unsynced_pulses: VecDeque<HeldPulse>,
    pos_time: PosTimeMonitor,
    stats: EngineStats,
    samples: SampleLog,
    /// GPS times of recently refused encoder samples (both axes), oldest first.
    implausible_gps_ns: VecDeque<i64>,
    /// Consecutive refusals per axis (azimuth, elevation).
    refused_in_row: [u32; 2],
    /// The mounting's covariance when its correlations are configured (rad, m), built once.
    mounting_covariance: Option<SMatrix<f64, 8, 8>>,
    /// The host time of the last input (where exposures were last completed).
    last_now_ns: Option<HostNs>,
}

/// Encoder samples held while the host clock has no GPS mapping (≈ 2 s of two axes at 200 Hz).
pub const UNSYNCED_ENCODER_HOLD: usize = 1024;

/// An encoder sample timed with a σ above this (ns) is re-timed when the host clock can place
/// it [`RETIME_GAIN`] times better: the precise sources (SYNC grid, PPS, exposure reports) give
/// 1–5 µs; above 10 µs the sample was timed by the coarse envelopes or an extrapolation.
pub const RETIME_ABOVE_NS: f64 = 10_000.0;

/// A sample is re-timed once the clock's σ for it is at most this fraction of its own.
pub const RETIME_GAIN: f64 = 0.5;

/// At most this many encoder samples wait for re-timing in each of the engine's two lists
/// (both axes; beyond the encoder buffers of any sensible configuration at 200 Hz); the oldest
/// are dropped first.
pub const PROVISIONAL_HOLD: usize = 8192;

/// Trigger-board exposure reports held while the board clock has no GPS mapping: at most this
/// many (≈ 4 s at 120 fps) ...
pub const UNSYNCED_PULSE_HOLD: usize = 512;
/// ... spanning at most this much board time (ns). A board PPS report comes every second, so a
/// board with PPS wired has a mapping again within ≈ 2 s of a boot; the span stays well inside
/// the POS and encoder buffers (`buffer_samples`), so a held exposure is still interpolated,
/// never extrapolated, once it is timed.
pub const UNSYNCED_PULSE_SPAN_NS: i64 = 4_000_000_000;

/// The trigger board reports strobe lengths up to 0xFFFE µs; 0xFFFF means "this long or
/// longer" (`protocols::trigger`), so its falling edge is unknown.
const MAX_REPORTED_EXPOSURE_NS: i64 = 65_535_000;

/// A trigger-board exposure report waiting for the board clock.
#[derive(Debug, Clone, Copy)]
struct HeldPulse {
    board_ns: BoardNs,
    counter: u64,
    exposure_ns: i64,
}

impl Engine {
    /// An engine with empty buffers.
    pub fn new(cfg: EngineConfig) -> Result<Self, ChainError> {
        let chain = KinematicChain::from_config(&cfg.chain)?;
        let cap = cfg.options.buffer_samples.max(8);
        Ok(Self {
            chain,
            ell: Ellipsoid::WGS84,
            host: {
                let mut h = HostClock::new(cfg.host_pps, cfg.envelope);
                if let Some(r) = cfg.trigger_pps_reports {
                    h = h.with_pps_reports(r);
                }
                if let Some(r) = cfg.trigger_exposure_reports {
                    h = h.with_exposure_reports(r);
                }
                if let Some(g) = cfg.sync_grid {
                    h = h.with_sync_grid(g);
                }
                h
            },
            board: TriggerBoardClock::new(cfg.trigger_pps),
            timer: ExposureTimer::new(cfg.options.exposure),
            pos: TimeSeries::new(cap),
            az: TimeSeries::new(cap),
            el: TimeSeries::new(cap),
            mark_pva: VecDeque::new(),
            sigma: None,
            leap_s: None,
            pending: VecDeque::new(),
            out: VecDeque::new(),
            unsynced_encoders: VecDeque::new(),
            provisional: VecDeque::new(),
            retimed_coarse: VecDeque::new(),
            unsynced_pulses: VecDeque::new(),
            pos_time: PosTimeMonitor::new(PosTimeCheck {
                tolerance_ns: cfg.options.pos_time_tolerance_ns,
                hold_ns: cfg.options.pos_time_hold_ns,
            }),
            stats: EngineStats::default(),
            samples: SampleLog::default(),
            implausible_gps_ns: VecDeque::new(),
            refused_in_row: [0; 2],
            mounting_covariance: mounting_covariance(&cfg.options),
            last_now_ns: None,
            cfg,
        })
    }

    /// Counters.
    pub fn stats(&self) -> EngineStats {
        EngineStats { pos_time: self.pos_time.stats(), ..self.stats }
    }

    /// Whether the POS time check holds EOs degraded at host time `now_ns` (a POS time jump
    /// within the hold, [`PosTimeMonitor`]).
    pub fn pos_time_holding(&self, now_ns: HostNs) -> bool {
        self.pos_time.holding(now_ns.ns())
    }

    /// The host clock model (for status and for mapping other host times).
    pub fn host_clock(&self) -> &HostClock {
        &self.host
    }

    /// The trigger board clock model.
    pub fn board_clock(&self) -> &TriggerBoardClock {
        &self.board
    }

    /// The exposure timer's counters.
    pub fn exposure_stats(&self) -> super::exposure::ExposureStats {
        self.timer.stats()
    }

    /// The last exposure numbered, if any (see [`super::exposure::FrameMark`]).
    pub fn last_frame(&self) -> Option<super::exposure::FrameMark> {
        self.timer.last_frame()
    }

    /// Number exposures on after `mark`, the last frame of the engine this one replaces
    /// ([`super::exposure::ExposureTimer::resume_after`]); before the first exposure only.
    pub fn resume_frames_after(&mut self, mark: super::exposure::FrameMark) {
        self.timer.resume_after(mark);
    }

    /// Leap seconds learned from the POS, if any.
    pub fn leap_seconds(&self) -> Option<i32> {
        self.leap_s
    }

    /// Record the GPS time given to every input sample from now on (off by default: the log
    /// grows without bound). For alignment figures against a truth ([`SampleLog`]).
    pub fn record_sample_times(&mut self, on: bool) {
        self.samples.set_recording(on);
    }

    /// The sample times recorded since the last call, in arrival order.
    pub fn take_sample_times(&mut self) -> Vec<SampleTime> {
        self.samples.take()
    }

    /// Feed one input observed at host monotonic time `now_ns`.
    pub fn feed(&mut self, now_ns: HostNs, input: Input) {
        match input {
            Input::Pos { host_rx_ns, sample } => {
                if let Some(h) = host_rx_ns {
                    // Checked against the clock as it was before this solution.
                    let est = self.host.to_gps(h).map(|e| (e.gps_ns.ns(), e.sigma_ns));
                    self.pos_time.on_solution(h.ns(), sample.gps_ns.ns(), est);
                    self.host.on_message(h, sample.gps_ns);
                }
                self.samples.push(Stream::PosEpoch, sample.gps_ns.ns(), sample.gps_ns.ns(), 0.0);
                self.pos.push(sample);
            }
            Input::PosSigma(s) => self.sigma = Some(s),
            Input::Mark { input, edge_gps_ns } => {
                self.samples.push(Stream::Mark, edge_gps_ns.ns(), edge_gps_ns.ns(), 0.0);
                if self.cfg.options.strobe_source == StrobeSource::Mark
                    && input == self.cfg.options.mark_input
                {
                    if let Some(e) = self.timer.on_mark(edge_gps_ns) {
                        self.pending.push_back((e, edge_gps_ns.ns()));
                    }
                } else {
                    self.stats.other_marks += 1;
                }
            }
            Input::MarkPva { input, sample } => {
                if input == self.cfg.options.mark_input {
                    self.mark_pva.push_back(sample);
                    while self.mark_pva.len() > 64 {
                        self.mark_pva.pop_front();
                    }
                }
            }
            Input::LeapSeconds(s) => self.leap_s = Some(s),
            Input::HostPps { host_ns } => {
                if let Some(t) = self.host.to_gps(host_ns) {
                    self.samples.push(Stream::HostPps, host_ns.ns(), t.gps_ns.ns(), t.sigma_ns);
                }
                self.host.on_pps(host_ns);
            }
            Input::HostStrobe { host_ns } => {
                if self.cfg.options.strobe_source == StrobeSource::HostStrobe {
                    let t = self.host.to_gps(host_ns);
                    if let Some(e) = self.timer.on_pulse(t, None, None) {
                        self.pending.push_back((e, t.map_or(e.mid_gps_ns.ns(), |t| t.gps_ns.ns())));
                    }
                }
            }
            Input::TriggerPps { board_ns, host_rx_ns } => {
                self.host.on_pps_report(host_rx_ns);
                if let Some(t) = self.board.to_gps(board_ns) {
                    self.samples.push(Stream::TriggerPps, board_ns.ns(), t.gps_ns.ns(), t.sigma_ns);
                }
                self.board.on_pps_report(board_ns, host_rx_ns, &self.host);
                self.release_held_pulses();
            }
            Input::TriggerRestart => {
                // A rebooted board's counter starts again: forget its PPS edges (keeping the
                // oscillator's frequency as a prior) and number its frames on from the last one.
                // Reports held from before the boot were counted by the old counter, which no
                // clock can map any more: dropped.
                self.stats.trigger_restarts += 1;
                self.board = self.board.rebooted();
                for _ in self.unsynced_pulses.drain(..) {
                    self.timer.on_pulse(None, None, None);
                }
                self.timer.on_source_restart();
            }
            Input::TriggerExposure { board_ns, counter, exposure_ns, host_rx_ns, bus_idle_ns } => {
                // A time-transfer point for the host clock: the report left a fixed delay after
                // the strobe's falling edge, which the board's counter times on GPS. Not when
                // the length is missing or saturated (0xFFFF µs: "65.535 ms or longer").
                if (1..MAX_REPORTED_EXPOSURE_NS).contains(&exposure_ns)
                    && let Some(t) = self.board.to_gps(board_ns + exposure_ns)
                {
                    self.host.on_exposure_report(host_rx_ns, bus_idle_ns, t.gps_ns, t.sigma_ns);
                }
                if self.cfg.options.strobe_source == StrobeSource::TriggerBoard {
                    let p = HeldPulse { board_ns, counter, exposure_ns };
                    if self.board.to_gps(board_ns).is_some() {
                        self.release_held_pulses();
                        self.board_pulse(p);
                    } else {
                        self.hold_pulse(p);
                    }
                }
            }
            Input::Encoder { axis, host_ns, angle_rad } => {
                if self.host.to_gps(host_ns).is_none() {
                    if self.unsynced_encoders.len() >= UNSYNCED_ENCODER_HOLD {
                        self.unsynced_encoders.pop_front();
                        self.stats.encoder_unsynced += 1;
                    }
                    self.unsynced_encoders.push_back((axis, host_ns, angle_rad));
                } else {
                    // Held samples first (older), mapped with the clock as it is now.
                    while let Some((a, h, x)) = self.unsynced_encoders.pop_front() {
                        self.push_encoder(a, h, x);
                    }
                    self.push_encoder(axis, host_ns, angle_rad);
                }
            }
            Input::BusSync { host_ns } => {
                self.host.on_sync(host_ns);
            }
            Input::Tick => {}
        }
        self.complete(now_ns);
    }

    /// Times one trigger-board exposure report with the board clock and queues its exposure.
    fn board_pulse(&mut self, p: HeldPulse) {
        let t = self.board.to_gps(p.board_ns);
        if let Some(e) = self.timer.on_pulse(t, Some(p.counter), Some(p.exposure_ns)) {
            self.pending.push_back((e, t.map_or(e.mid_gps_ns.ns(), |t| t.gps_ns.ns())));
        }
    }

    /// Holds a report the board clock cannot time yet; the oldest beyond
    /// [`UNSYNCED_PULSE_HOLD`] or [`UNSYNCED_PULSE_SPAN_NS`] are dropped as unsynchronised.
    fn hold_pulse(&mut self, p: HeldPulse) {
        self.unsynced_pulses.push_back(p);
        while let Some(old) = self.unsynced_pulses.front()
            && (self.unsynced_pulses.len() > UNSYNCED_PULSE_HOLD
                || p.board_ns - old.board_ns > UNSYNCED_PULSE_SPAN_NS)
        {
            self.unsynced_pulses.pop_front();
            self.timer.on_pulse(None, None, None);
        }
    }

    /// Times the held reports, oldest first, once the board clock maps them.
    fn release_held_pulses(&mut self) {
        while let Some(&p) = self.unsynced_pulses.front() {
            if self.board.to_gps(p.board_ns).is_none() {
                break;
            }
            self.unsynced_pulses.pop_front();
            self.board_pulse(p);
        }
    }

    fn push_encoder(&mut self, axis: Axis, host_ns: HostNs, angle_rad: f64) {
        let Some(t) = self.host.to_gps(host_ns) else {
            self.stats.encoder_unsynced += 1;
            return;
        };
        let s = AngleSample {
            host_ns: host_ns.ns(),
            gps_ns: t.gps_ns.ns(),
            angle_rad,
            sigma_t_ns: t.sigma_ns,
        };
        let k = match axis {
            Axis::Azimuth => 0,
            Axis::Elevation => 1,
        };
        let prev = match axis {
            Axis::Azimuth => self.az.newest().copied(),
            Axis::Elevation => self.el.newest().copied(),
        };
        if let Some(p) = prev {
            let dt_s = (s.gps_ns - p.gps_ns).abs() as f64 * 1e-9;
            let allowed = self.cfg.options.max_gimbal_rate_rad_s * dt_s
                + 6.0 * self.cfg.options.encoder_sigma_rad[k];
            if wrap_pi(s.angle_rad - p.angle_rad).abs() > allowed
                && self.refused_in_row[k] < IMPLAUSIBLE_REANCHOR
            {
                self.refused_in_row[k] += 1;
                self.stats.encoder_implausible += 1;
                if self.implausible_gps_ns.len() >= 256 {
                    self.implausible_gps_ns.pop_front();
                }
                self.implausible_gps_ns.push_back(s.gps_ns);
                return;
            }
        }
        self.refused_in_row[k] = 0;
        let stream = match axis {
            Axis::Azimuth => Stream::EncoderAzimuth,
            Axis::Elevation => Stream::EncoderElevation,
        };
        self.samples.push(stream, host_ns.ns(), t.gps_ns.ns(), t.sigma_ns);
        let kept = match axis {
            Axis::Azimuth => self.az.push(s),
            Axis::Elevation => self.el.push(s),
        };
        if kept && t.sigma_ns > RETIME_ABOVE_NS {
            if self.provisional.len() >= PROVISIONAL_HOLD {
                self.provisional.pop_front();
            }
            self.provisional.push_back((axis, s));
        }
    }

    /// Re-times the encoder samples timed while the host clock was less certain than
    /// [`RETIME_ABOVE_NS`] (start-up, before its precise sources answer; an outage; a host
    /// clock with only the coarse envelopes, whose fit later spans a sample it first
    /// extrapolated to), once it can place them at least [`RETIME_GAIN`] times better. Each
    /// list is taken oldest first and stops at its first sample that does not improve, so a
    /// sample costs one conversion each time it improves (at most log₂ of its σ over
    /// [`RETIME_ABOVE_NS`] times, ≈ 9 from a 5 ms start-up σ) and each input two probes.
    /// Samples stay in the series in time order; exposures fused from here on interpolate
    /// between the re-timed samples.
    fn retime_encoders(&mut self) {
        for list in 0..2 {
            loop {
                let queue = if list == 0 { &self.provisional } else { &self.retimed_coarse };
                let Some(&(axis, s)) = queue.front() else { break };
                let Some(t) = self
                    .host
                    .to_gps(HostNs(s.host_ns))
                    .filter(|t| t.sigma_ns <= RETIME_GAIN * s.sigma_t_ns)
                else {
                    break;
                };
                if list == 0 {
                    self.provisional.pop_front();
                } else {
                    self.retimed_coarse.pop_front();
                }
                let new = AngleSample { gps_ns: t.gps_ns.ns(), sigma_t_ns: t.sigma_ns, ..s };
                let (series, stream) = match axis {
                    Axis::Azimuth => (&mut self.az, Stream::EncoderAzimuth),
                    Axis::Elevation => (&mut self.el, Stream::EncoderElevation),
                };
                if !series.retime(s.gps_ns, new) {
                    continue; // fell off the buffer (or would collide): nothing to re-time
                }
                self.stats.encoder_retimed += 1;
                self.samples.retime(stream, s.host_ns, new.gps_ns, new.sigma_t_ns);
                if new.sigma_t_ns > RETIME_ABOVE_NS {
                    if self.retimed_coarse.len() >= PROVISIONAL_HOLD {
                        self.retimed_coarse.pop_front();
                    }
                    self.retimed_coarse.push_back((axis, new));
                }
            }
        }
    }

    /// Exposures numbered and still waiting for their data (not yet fused).
    pub fn waiting(&self) -> usize {
        self.pending.len()
    }

    /// End of input at host time `now_ns`: every exposure still waiting is fused now with
    /// the samples there are (extrapolated or flagged as at its `max_wait_ns` deadline), since
    /// nothing more will come. Without it an exposure whose deadline the host clock can no
    /// longer map (its sources stale) would never leave the engine.
    pub fn finish(&mut self, now_ns: HostNs) {
        self.complete(now_ns);
        while let Some((e, edge)) = self.pending.pop_front() {
            self.fuse_out(e, edge, now_ns);
        }
    }

    /// Fuses exposure `e` (its strobe edge `edge_gps_ns`), counts it and queues its EO.
    fn fuse_out(&mut self, e: Exposure, edge_gps_ns: i64, now_ns: HostNs) {
        let eo = self.fuse(e, edge_gps_ns, now_ns);
        self.stats.eos += 1;
        if eo.flags.degraded {
            self.stats.degraded += 1;
        }
        self.out.push_back(eo);
    }

    /// Next EO, in exposure order.
    pub fn poll(&mut self) -> Option<ExposureEo> {
        self.out.pop_front()
    }

    /// The earliest host time (ns) at which the engine would finalise an exposure without new
    /// input, quinn-style: feed [`Input::Tick`] at that instant (not before) and [`Engine::poll`]
    /// gives the EO. `None` when nothing waits, or when no host instant can release it (the
    /// host clock has no GPS mapping, or loses it first: only new input can).
    ///
    /// Exposures leave in order, so only the oldest waiting one counts: its `max_wait_ns`
    /// deadline on GPS time, mapped to host time through the host clock as it is now (any input
    /// may move it, so ask again after each). Nothing else finalises without input: the POS
    /// time hold and the encoder-implausible window only flag the EOs fused while they last.
    pub fn poll_timeout(&self) -> Option<HostNs> {
        let &(e, _) = self.pending.front()?;
        let lo = self.last_now_ns?.ns();
        let t = e.mid_gps_ns.ns();
        let max_wait = self.cfg.options.max_wait_ns;
        // `complete`'s own test; false at `lo`, where it last ran.
        let due = |h: i64| self.now_gps(HostNs(h)).is_some_and(|n| n - t > max_wait);
        if due(lo) {
            return Some(HostNs(lo));
        }
        let first_due_gps = t.checked_add(max_wait)?.checked_add(1)?;
        // Newton steps on the host→GPS line (its rate is 1 within ppm) land at the deadline or
        // a few ns past it; then doubling, for a model far from rate 1.
        let mut hi = lo;
        let mut found = false;
        for _ in 0..8 {
            let g = self.host.to_gps(HostNs(hi))?.gps_ns.ns();
            hi = hi.checked_add(first_due_gps.saturating_sub(g).max(1))?;
            if due(hi) {
                found = true;
                break;
            }
        }
        let mut step = (hi - lo).max(1);
        while !found {
            self.host.to_gps(HostNs(hi))?;
            hi = hi.checked_add(step)?;
            step = step.checked_mul(2)?;
            found = due(hi);
        }
        if hi - 1 > lo && !due(hi - 1) {
            return Some(HostNs(hi));
        }
        // Bisect down to the first due instant (near `hi` after the Newton steps).
        let mut lo = lo;
        if let Some(near) = hi.checked_sub(64)
            && near > lo
            && !due(near)
        {
            lo = near;
        }
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if due(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Some(HostNs(hi))
    }

    /// Best current GPS time: the host clock at `now`, else the newest POS sample.
    fn now_gps(&self, now_ns: HostNs) -> Option<i64> {
        let h = self.host.to_gps(now_ns).map(|t| t.gps_ns.ns());
        let p = self.pos.newest().map(|s| s.gps_ns.ns());
        match (h, p) {
            (Some(h), Some(p)) => Some(h.max(p)),
            (h, p) => h.or(p),
        }
    }

    fn ready(&self, t: i64) -> bool {
        fn between<T>(b: Bracket<'_, T>) -> bool {
            matches!(b, Bracket::Between { .. })
        }
        let pos = between(self.pos.bracket(t));
        if !self.cfg.options.gimbal_present {
            return pos;
        }
        pos && between(self.az.bracket(t)) && between(self.el.bracket(t))
    }

    fn complete(&mut self, now_ns: HostNs) {
        self.last_now_ns = Some(now_ns);
        self.retime_encoders();
        let now_gps = self.now_gps(now_ns);
        while let Some(&(e, edge)) = self.pending.front() {
            let t = e.mid_gps_ns.ns();
            let timed_out = now_gps.is_some_and(|n| n - t > self.cfg.options.max_wait_ns);
            if !self.ready(t) && !timed_out {
                break;
            }
            self.pending.pop_front();
            self.fuse_out(e, edge, now_ns);
        }
    }

    /// The interpolation of the series with this engine's limits.
    fn interpolator(&self) -> Interpolator<'_> {
        Interpolator {
            ell: &self.ell,
            max_extrapolation_ns: self.cfg.options.max_extrapolation_ns,
            gimbal_accel_sigma_rps2: self.cfg.options.gimbal_accel_sigma_rps2,
        }
    }

    fn fuse(&mut self, e: Exposure, edge_gps_ns: i64, now_ns: HostNs) -> ExposureEo {
        let t = e.mid_gps_ns.ns();
        let (pos, pos_q, status_ok) = self.interpolator().pos_at(&self.pos, t);
        let fixed = AngleAt {
            angle: 0.0,
            rate: 0.0,
            sigma_t_ns: 0.0,
            extra_rad: 0.0,
            quality: SampleQuality::Interpolated,
        };
        let (azs, els) = if self.cfg.options.gimbal_present {
            (self.interpolator().angle_at(&self.az, t), self.interpolator().angle_at(&self.el, t))
        } else {
            (fixed, fixed)
        };
        let (az, az_rate, az_q) = (azs.angle, azs.rate, azs.quality);
        let (el, el_rate, el_q) = (els.angle, els.rate, els.quality);
        let gimbal = GimbalAngles { azimuth_rad: az, elevation_rad: el };
        let fresh = self
            .sigma
            .filter(|s| (t - s.gps_ns.ns()).abs() <= self.cfg.options.pos_sigma_max_age_ns);
        let sig_pos = fresh.map_or(self.cfg.options.default_position_sigma_m, |s| s.position_ned_m);
        let sig_att = fresh
            .map_or(self.cfg.options.default_attitude_sigma_deg.map(f64::to_radians), |s| {
                s.attitude_rad
            });
        // Encoder σ: quantisation/noise plus (sample-time σ × rate), in quadrature.
        let enc = [
            (self.cfg.options.encoder_sigma_rad[0].powi(2)
                + (az_rate * azs.sigma_t_ns * 1e-9).powi(2)
                + azs.extra_rad.powi(2))
            .sqrt(),
            (self.cfg.options.encoder_sigma_rad[1].powi(2)
                + (el_rate * els.sigma_t_ns * 1e-9).powi(2)
                + els.extra_rad.powi(2))
            .sqrt(),
        ];
        let sigmas = ChainSigmas {
            position_ned_m: sig_pos,
            attitude_rpy_rad: sig_att,
            gimbal_rad: if self.cfg.options.gimbal_present { enc } else { [0.0; 2] },
            time_s: e.sigma_ns * 1e-9,
            boresight_rad: self.cfg.options.boresight_sigma_deg.map(f64::to_radians),
            lever_arm_m: self.cfg.options.lever_arm_sigma_m,
            zero_offset_rad: if self.cfg.options.gimbal_present {
                self.cfg.options.zero_offset_sigma_deg.map(f64::to_radians)
            } else {
                [0.0; 2]
            },
            mounting_covariance: self.mounting_covariance,
        };
        let mark_check = self.mark_check(edge_gps_ns);
        let mark_disagrees = mark_check.is_some_and(|m| {
            m.position_m > self.cfg.options.mark_tolerance_m
                || m.attitude_rad > self.cfg.options.mark_tolerance_rad
        });
        self.stats.mark_disagreements += u64::from(mark_disagrees);
        let mut reasons = Reasons::NONE;
        reasons.add_if(pos_q.is_bad() || pos.is_none(), Reasons::POS_STALE);
        reasons.add_if(!status_ok, Reasons::POS_STATUS);
        reasons.add_if(az_q.is_bad(), Reasons::AZIMUTH_STALE);
        reasons.add_if(el_q.is_bad(), Reasons::ELEVATION_STALE);
        reasons.add_if(matches!(e.state, SyncState::Unsynced), Reasons::TIME_UNSYNCED);
        reasons.add_if(self.pos_time.holding(now_ns.ns()), Reasons::POS_TIME_JUMP);
        reasons.add_if(mark_disagrees, Reasons::MARK_DISAGREES);
        reasons.add_if(self.cfg.options.uncalibrated, Reasons::UNCALIBRATED);
        reasons.add_if(
            self.implausible_gps_ns
                .iter()
                .any(|&t| (t - e.mid_gps_ns.ns()).abs() <= IMPLAUSIBLE_HOLD_NS),
            Reasons::ENCODER_IMPLAUSIBLE,
        );
        let flags = EoFlags {
            pos: pos_q,
            azimuth: az_q,
            elevation: el_q,
            pos_status_ok: status_ok,
            pos_sigma_fresh: fresh.is_some(),
            time_state: e.state,
            degraded: !reasons.is_empty(),
            reasons,
        };
        match pos {
            Some(InterpPose { pose, sample, vel_ned, body_rate }) => {
                let mut pose = pose;
                // With the strobe at mid-exposure, MARKxPVA *is* the POS solution at that instant.
                if self.cfg.options.exposure.strobe_edge == StrobeEdge::Middle
                    && let Some(m) =
                        self.mark_pva.iter().find(|m| (m.gps_ns.ns() - edge_gps_ns).abs() < 1_000)
                {
                    pose = PosPose::from_geodetic(
                        &self.ell,
                        m.lat_rad,
                        m.lon_rad,
                        m.height_m,
                        georef::attitude::body_to_local(m.roll_rad, m.pitch_rad, m.azimuth_rad),
                    );
                }
                let rates = PoseRates {
                    velocity_ned_mps: vel_ned,
                    body_rate_rps: body_rate,
                    gimbal_rate_rps: [az_rate, el_rate],
                };
                let cam = self.chain.camera_pose(&pose, &gimbal);
                let cov = self.chain.pose_covariance(&pose, &gimbal, &rates, &sigmas);
                let q = cam.ecef_from_cam.quaternion();
                ExposureEo {
                    exposure: e,
                    camera_ecef_m: cam.position_ecef_m.into(),
                    ecef_from_cam_wxyz: [q.w, q.i, q.j, q.k],
                    covariance: std::array::from_fn(|r| std::array::from_fn(|c| cov[(r, c)])),
                    pos: sample,
                    gimbal_rad: [az, el],
                    flags,
                    mark_check,
                    interior: None,
                }
            }
            None => ExposureEo {
                exposure: e,
                camera_ecef_m: [f64::NAN; 3],
                ecef_from_cam_wxyz: [f64::NAN; 4],
                covariance: [[f64::NAN; 6]; 6],
                pos: PosSample {
                    gps_ns: GpsNs(t),
                    lat_rad: f64::NAN,
                    lon_rad: f64::NAN,
                    height_m: f64::NAN,
                    vel_ned_mps: [f64::NAN; 3],
                    roll_rad: f64::NAN,
                    pitch_rad: f64::NAN,
                    azimuth_rad: f64::NAN,
                    status_ok: false,
                },
                gimbal_rad: [az, el],
                flags,
                mark_check,
                interior: None,
            },
        }
    }

    fn mark_check(&self, edge_gps_ns: i64) -> Option<MarkCheck> {
        let m = self.mark_pva.iter().find(|m| (m.gps_ns.ns() - edge_gps_ns).abs() < 1_000)?;
        let (own, q, _) = self.interpolator().pos_at(&self.pos, m.gps_ns.ns());
        if q != SampleQuality::Interpolated {
            return None;
        }
        let own_pose = own?.pose;
        let theirs = PosPose::from_geodetic(
            &self.ell,
            m.lat_rad,
            m.lon_rad,
            m.height_m,
            georef::attitude::body_to_local(m.roll_rad, m.pitch_rad, m.azimuth_rad),
        );
        Some(MarkCheck {
            position_m: (own_pose.position_ecef_m - theirs.position_ecef_m).norm(),
            attitude_rad: own_pose.ned_from_body.angle_to(&theirs.ned_from_body),
        })
    }

    /// Map a host time through the engine's host clock.
    pub fn host_to_gps(&self, host_ns: HostNs) -> Option<TimeEstimate> {
        self.host.to_gps(host_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::envelope::EnvelopeConfig;
    use crate::clock::pps::PpsConfig;
    use crate::fusion::exposure::ExposureConfig;
    use georef::chain::ChainConfig;
    use georef::intersect::{ecef_to_geodetic, geodetic_to_ecef};
    use nalgebra::Vector3;

    const G0: i64 = 1_400_000_000_000_000_000;
    const HOST_OFF: i64 = G0 - 10_000_000_000; // host = gps − HOST_OFF
    const LAT: f64 = 0.593_411_945_678_072; // 34°
    const LON: f64 = 1.954_768_762_233_649; // 112°

    fn cfg(gimbal: bool) -> EngineConfig {
        EngineConfig {
            chain: ChainConfig::default(),
            host_pps: PpsConfig::default(),
            envelope: EnvelopeConfig {
                latency_min_ns: 1_000_000,
                latency_sigma_ns: 1_000.0,
                ..Default::default()
            },
            trigger_pps: PpsConfig::default(),
            trigger_pps_reports: None,
            trigger_exposure_reports: None,
            sync_grid: None,
            options: FusionOptions {
                exposure: ExposureConfig {
                    frame_period_ns: 40_000_000,
                    exposure_ns: 2_000_000,
                    strobe_edge: StrobeEdge::Start,
                    mark_sigma_ns: 20.0,
                },
                strobe_source: StrobeSource::Mark,
                mark_input: 1,
                gimbal_present: gimbal,
                max_extrapolation_ns: 20_000_000,
                max_wait_ns: 200_000_000,
                pos_sigma_max_age_ns: 2_000_000_000,
                default_position_sigma_m: [0.02; 3],
                default_attitude_sigma_deg: [0.015, 0.005, 0.015],
                encoder_sigma_rad: [1e-6; 2],
                boresight_sigma_deg: [0.0; 3],
                lever_arm_sigma_m: [0.0; 3],
                zero_offset_sigma_deg: [0.0; 2],
                mounting_correlation: None,
                uncalibrated: false,
                gimbal_accel_sigma_rps2: 1.0,
                buffer_samples: 4096,
                pos_time_tolerance_ns: DEFAULT_POS_TIME_TOLERANCE_NS,
                pos_time_hold_ns: DEFAULT_POS_TIME_HOLD_NS,
                mark_tolerance_m: DEFAULT_MARK_TOLERANCE_M,
                mark_tolerance_rad: DEFAULT_MARK_TOLERANCE_RAD,
                max_gimbal_rate_rad_s: DEFAULT_MAX_GIMBAL_RATE_RAD_S,
            },
        }
    }

    /// Straight-line truth: 10 m/s north-east-ish in ECEF from a point 40 m above (34°N, 112°E).
    fn truth(t_ns: i64) -> (Vector3<f64>, Vector3<f64>) {
        let ell = Ellipsoid::WGS84;
        let p0 = geodetic_to_ecef(&ell, LAT, LON, 40.0);
        let ned = georef::attitude::ecef_from_ned(LAT, LON);
        let v = ned * Vector3::new(8.0, 6.0, 0.0);
        (p0 + v * ((t_ns - G0) as f64 * 1e-9), v)
    }

    fn sample(t_ns: i64) -> PosSample {
        let ell = Ellipsoid::WGS84;
        let (p, v) = truth(t_ns);
        let (lat, lon, h) = ecef_to_geodetic(&ell, &p);
        let v_ned = georef::attitude::ecef_from_ned(lat, lon).inverse() * v;
        PosSample {
            gps_ns: GpsNs(t_ns),
            lat_rad: lat,
            lon_rad: lon,
            height_m: h,
            vel_ned_mps: v_ned.into(),
            roll_rad: 0.0,
            pitch_rad: 0.0,
            azimuth_rad: 0.0,
            status_ok: true,
        }
    }

    fn feed_pos(e: &mut Engine, from: i64, to: i64) {
        let mut t = from;
        while t <= to {
            e.feed(
                HostNs(t - HOST_OFF + 1_000_000),
                Input::Pos {
                    host_rx_ns: Some(HostNs(t - HOST_OFF + 1_000_000)),
                    sample: sample(t),
                },
            );
            t += 10_000_000;
        }
    }

    /// End of input: an exposure still waiting for the samples after it leaves at `finish`,
    /// flagged, however near its deadline (a reload that replaces the pipeline, or a replay's
    /// end, must not swallow it).
    #[test]
    fn finish_fuses_every_waiting_exposure() {
        let mut e = Engine::new(cfg(false)).unwrap();
        feed_pos(&mut e, G0, G0 + 100_000_000);
        let at = HostNs(G0 + 100_000_000 - HOST_OFF + 2_000_000);
        e.feed(at, Input::Mark { input: 1, edge_gps_ns: GpsNs(G0 + 100_000_000) });
        assert_eq!(e.waiting(), 1, "no POS after the mark yet");
        assert!(e.poll().is_none());
        e.finish(at);
        assert_eq!(e.waiting(), 0);
        let eo = e.poll().expect("the waiting exposure fused at finish");
        assert_eq!(eo.exposure.mid_gps_ns, GpsNs(G0 + 101_000_000));
        assert!(matches!(eo.flags.pos, SampleQuality::Extrapolated(_)), "{:?}", eo.flags.pos);
        assert!(e.poll().is_none());
    }

    #[test]
    fn interpolates_pose_at_mid_exposure() {
        let mut e = Engine::new(cfg(false)).unwrap();
        feed_pos(&mut e, G0, G0 + 500_000_000);
        // Strobe 3.3 ms after a POS epoch; mid-exposure 1 ms later.
        let edge = G0 + 200_000_000 + 3_300_000;
        e.feed(HostNs(edge - HOST_OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
        let eo = e.poll().expect("bracketed exposure fused at once");
        assert_eq!(eo.exposure.mid_gps_ns.ns(), edge + 1_000_000);
        let (p_true, _) = truth(edge + 1_000_000);
        let err = (Vector3::from(eo.camera_ecef_m) - p_true).norm();
        assert!(err < 1e-6, "position error {err} m");
        assert_eq!(eo.flags.pos, SampleQuality::Interpolated);
        assert!(!eo.flags.degraded);
        assert!(!eo.flags.pos_sigma_fresh);
        // Level, azimuth 0, no gimbal: the camera looks along the POS forward axis = north.
        let (lat, lon, _) = ecef_to_geodetic(&Ellipsoid::WGS84, &p_true);
        let ned_from_ecef = georef::attitude::ecef_from_ned(lat, lon).inverse();
        let los = ned_from_ecef * (eo.camera_pose().ecef_from_cam * Vector3::z());
        assert!((los - Vector3::x()).norm() < 1e-8, "line of sight {los}");
        // Covariance: position σ from the default POS σ plus velocity × 20 ns of time σ.
        let c = eo.covariance_matrix();
        assert!((c[(0, 0)].sqrt() - 0.02).abs() < 1e-6, "σN {}", c[(0, 0)].sqrt());
    }

    /// Start-up: encoder samples timed by the first POS message alone (3 ms late, σ the
    /// single-message prior) are re-timed once host PPS edges lock the clock; an exposure fused
    /// after that interpolates between µs-timed samples.
    #[test]
    fn encoder_samples_timed_at_start_up_are_re_timed_when_the_clock_locks() {
        let mut e = Engine::new(cfg(true)).unwrap();
        e.record_sample_times(true);
        // One POS solution whose message was held 3 ms beyond the envelope's floor.
        let h0 = G0 - HOST_OFF + 1_000_000 + 3_000_000;
        e.feed(HostNs(h0), Input::Pos { host_rx_ns: Some(HostNs(h0)), sample: sample(G0) });
        let enc = |e: &mut Engine, t: i64| {
            for (axis, a) in [(Axis::Azimuth, 30f64), (Axis::Elevation, -90f64)] {
                let h = HostNs(t - HOST_OFF);
                e.feed(h, Input::Encoder { axis, host_ns: h, angle_rad: a.to_radians() });
            }
        };
        let mut t = G0 + 5_000_000;
        while t <= G0 + 500_000_000 {
            enc(&mut e, t);
            t += 5_000_000;
        }
        let is_enc =
            |s: &SampleTime| matches!(s.stream, Stream::EncoderAzimuth | Stream::EncoderElevation);
        // Taken: re-timing then adds records.
        let early: Vec<SampleTime> = e.take_sample_times().into_iter().filter(is_enc).collect();
        assert!(!early.is_empty());
        for s in &early {
            let err_ns = s.gps_ns - (s.source_ns + HOST_OFF);
            assert!((err_ns + 3_000_000).abs() < 10_000, "start-up timing {err_ns} ns");
            assert!(s.sigma_ns > RETIME_ABOVE_NS, "σ {} ns", s.sigma_ns);
        }
        assert_eq!(e.stats().encoder_retimed, 0);
        // Host PPS edges on the next GPS seconds, exact on the host clock.
        let first_second = (G0 / 1_000_000_000 + 1) * 1_000_000_000;
        for k in 0..4 {
            let sec = first_second + k * 1_000_000_000;
            e.feed(HostNs(sec - HOST_OFF), Input::HostPps { host_ns: HostNs(sec - HOST_OFF) });
        }
        let n = e.stats().encoder_retimed as usize;
        assert!(n >= early.len(), "{n} re-timings of {} samples", early.len());
        let log = e.take_sample_times();
        let retimed: Vec<&SampleTime> = log.iter().filter(|s| is_enc(s)).collect();
        assert_eq!(retimed.len(), early.len());
        for s in retimed {
            let err_ns = s.gps_ns - (s.source_ns + HOST_OFF);
            assert!(err_ns.abs() < 100, "re-timed {err_ns} ns");
            assert!(s.sigma_ns <= RETIME_ABOVE_NS, "re-timed σ {} ns", s.sigma_ns);
        }
        assert!(e.provisional.is_empty() && e.retimed_coarse.is_empty());
        // The series is re-timed too: an exposure fused now takes the µs-timed samples.
        let (a, _) = match e.az.bracket(G0 + 250_000_000) {
            Bracket::Between { before, after } => (before, after),
            other => panic!("{other:?}"),
        };
        assert_eq!(a.gps_ns, a.host_ns + HOST_OFF);
    }

    #[test]
    fn gimbal_angles_enter_the_chain() {
        let mut e = Engine::new(cfg(true)).unwrap();
        feed_pos(&mut e, G0, G0 + 500_000_000);
        // Encoders at 200 Hz on the host clock: azimuth 30°, elevation −90° (nadir).
        let mut t = G0;
        while t <= G0 + 500_000_000 {
            e.feed(
                HostNs(t - HOST_OFF),
                Input::Encoder {
                    axis: Axis::Azimuth,
                    host_ns: HostNs(t - HOST_OFF),
                    angle_rad: 30f64.to_radians(),
                },
            );
            e.feed(
                HostNs(t - HOST_OFF),
                Input::Encoder {
                    axis: Axis::Elevation,
                    host_ns: HostNs(t - HOST_OFF),
                    angle_rad: -90f64.to_radians(),
                },
            );
            t += 5_000_000;
        }
        let edge = G0 + 300_000_000;
        e.feed(HostNs(edge - HOST_OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
        let eo = e.poll().expect("fused");
        assert_eq!(eo.flags.azimuth, SampleQuality::Interpolated);
        let (lat, lon, _) = ecef_to_geodetic(&Ellipsoid::WGS84, &Vector3::from(eo.camera_ecef_m));
        let ned_from_ecef = georef::attitude::ecef_from_ned(lat, lon).inverse();
        let q = eo.camera_pose().ecef_from_cam;
        let los = ned_from_ecef * (q * Vector3::z());
        let right = ned_from_ecef * (q * Vector3::x());
        assert!((los - Vector3::z()).norm() < 1e-6, "nadir line of sight {los}");
        // Image x (right) = payload y turned 30° about down: (−sin 30°, cos 30°, 0) in NED.
        assert!((right - Vector3::new(-0.5, 0.75f64.sqrt(), 0.0)).norm() < 1e-6, "image x {right}");
    }

    /// An exposure before the first encoder samples: with two samples after it the angle is
    /// extrapolated with their rate; with one the rate is unknown and the EO is degraded
    /// rather than holding the angle of a moving gimbal.
    #[test]
    fn extrapolation_without_a_rate_is_stale() {
        for samples in [1, 2] {
            let mut e = Engine::new(cfg(true)).unwrap();
            feed_pos(&mut e, G0, G0 + 500_000_000);
            let edge = G0 + 200_000_000;
            let mid = edge + 1_000_000;
            // Azimuth sweeping at 10°/s, samples from 4 ms after mid-exposure.
            let rate = 10f64.to_radians();
            for k in 0..samples {
                let ts = mid + 4_000_000 + k * 5_000_000;
                let angle = 0.3 + rate * (ts - mid) as f64 * 1e-9;
                for (axis, a) in [(Axis::Azimuth, angle), (Axis::Elevation, -1.2)] {
                    e.feed(
                        HostNs(ts - HOST_OFF),
                        Input::Encoder { axis, host_ns: HostNs(ts - HOST_OFF), angle_rad: a },
                    );
                }
            }
            e.feed(HostNs(edge - HOST_OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
            e.feed(HostNs(edge - HOST_OFF + 400_000_000), Input::Tick);
            let eo = e.poll().expect("fused");
            if samples == 1 {
                assert_eq!(eo.flags.azimuth, SampleQuality::Stale(4_000_000));
                assert!(eo.flags.degraded);
            } else {
                assert_eq!(eo.flags.azimuth, SampleQuality::Extrapolated(4_000_000));
                assert!(!eo.flags.degraded, "{:?}", eo.flags);
                assert!((eo.gimbal_rad[0] - 0.3).abs() < 1e-9, "az {}", eo.gimbal_rad[0]);
            }
        }
    }

    #[test]
    fn stale_pos_is_flagged_not_hidden() {
        let mut e = Engine::new(cfg(false)).unwrap();
        feed_pos(&mut e, G0, G0 + 1_000_000_000);
        // POS goes silent; a strobe 300 ms after the last solution.
        let edge = G0 + 1_300_000_000;
        e.feed(HostNs(edge - HOST_OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
        assert!(e.poll().is_none(), "waits for POS first");
        e.feed(HostNs(edge - HOST_OFF + 150_000_000), Input::Tick);
        assert!(e.poll().is_none(), "still within max_wait");
        e.feed(HostNs(edge - HOST_OFF + 250_000_000), Input::Tick);
        let eo = e.poll().expect("fused after max_wait");
        assert!(
            matches!(eo.flags.pos, SampleQuality::Stale(gap) if gap == 301_000_000),
            "{:?}",
            eo.flags.pos
        );
        assert!(eo.flags.degraded);
        assert_eq!(e.stats().degraded, 1);
    }

    #[test]
    fn short_gap_is_extrapolated_within_limit() {
        let mut e = Engine::new(cfg(false)).unwrap();
        feed_pos(&mut e, G0, G0 + 1_000_000_000);
        let edge = G0 + 1_005_000_000; // mid 6 ms past the last solution
        e.feed(HostNs(edge - HOST_OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
        e.feed(HostNs(edge - HOST_OFF + 300_000_000), Input::Tick);
        let eo = e.poll().unwrap();
        assert_eq!(eo.flags.pos, SampleQuality::Extrapolated(6_000_000));
        assert!(!eo.flags.degraded);
        let (p_true, _) = truth(edge + 1_000_000);
        assert!((Vector3::from(eo.camera_ecef_m) - p_true).norm() < 1e-6);
    }

    #[test]
    fn mark_pva_cross_check() {
        let mut e = Engine::new(cfg(false)).unwrap();
        feed_pos(&mut e, G0, G0 + 500_000_000);
        let edge = G0 + 123_456_789;
        e.feed(HostNs(edge - HOST_OFF), Input::MarkPva { input: 1, sample: sample(edge) });
        e.feed(HostNs(edge - HOST_OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
        let eo = e.poll().unwrap();
        let mc = eo.mark_check.expect("MARK1PVA matched");
        assert!(mc.position_m < 1e-6 && mc.attitude_rad < 1e-8, "{mc:?}");
    }

    /// `poll_timeout`: an exposure waiting for POS data that will not come is due at its
    /// `max_wait_ns` deadline, mapped to host time; a tick 1 ns before it releases nothing, a
    /// tick at it releases the EO; the next waiting exposure's deadline follows.
    #[test]
    fn poll_timeout_is_the_waiting_exposures_deadline() {
        let mut e = Engine::new(cfg(false)).unwrap();
        assert_eq!(e.poll_timeout(), None, "nothing fed");
        feed_pos(&mut e, G0, G0 + 1_000_000_000);
        assert_eq!(e.poll_timeout(), None, "nothing waits");
        // POS goes silent; two strobes 300 and 340 ms after the last solution.
        let edge = G0 + 1_300_000_000;
        e.feed(HostNs(edge - HOST_OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
        e.feed(
            HostNs(edge - HOST_OFF + 40_000_000),
            Input::Mark { input: 1, edge_gps_ns: GpsNs(edge + 40_000_000) },
        );
        assert!(e.poll().is_none(), "waits for POS");
        let due = e.poll_timeout().expect("a waiting exposure has a deadline").ns();
        // On GPS time: the first host instant more than max_wait after mid-exposure.
        let mid = edge + 1_000_000;
        let max_wait = 200_000_000;
        assert!(e.host_to_gps(HostNs(due)).unwrap().gps_ns.ns() - mid > max_wait);
        assert!(e.host_to_gps(HostNs(due - 1)).unwrap().gps_ns.ns() - mid <= max_wait);
        // On host time: the POS frames arrived exactly `latency_min_ns` after their GPS time,
        // so the envelope maps host → GPS by HOST_OFF; 1 µs allows the fit's rounding.
        let expected = mid + max_wait + 1 - HOST_OFF;
        assert!((due - expected).abs() < 1_000, "deadline {due}, expected {expected}");
        e.feed(HostNs(due - 1), Input::Tick);
        assert!(e.poll().is_none(), "not before its deadline");
        assert_eq!(e.poll_timeout(), Some(HostNs(due)), "a tick before it does not move it");
        e.feed(HostNs(due), Input::Tick);
        let eo = e.poll().expect("released at its deadline");
        assert_eq!(eo.exposure.mid_gps_ns.ns(), mid);
        assert!(eo.flags.degraded, "fused without POS: stale, flagged");
        assert!(e.poll().is_none());
        let next = e.poll_timeout().expect("the second exposure waits").ns();
        assert!((next - (due + 40_000_000)).abs() < 1_000, "next {next}, first {due}");
        e.feed(HostNs(next), Input::Tick);
        assert_eq!(e.poll().map(|eo| eo.exposure.mid_gps_ns.ns()), Some(mid + 40_000_000));
        assert_eq!(e.poll_timeout(), None, "nothing waits any more");
    }

    /// Without a host→GPS mapping no host instant releases a waiting exposure: `None`.
    #[test]
    fn poll_timeout_without_host_clock_is_none() {
        let mut e = Engine::new(cfg(false)).unwrap();
        let mut t = G0;
        while t <= G0 + 1_000_000_000 {
            e.feed(HostNs(t - HOST_OFF), Input::Pos { host_rx_ns: None, sample: sample(t) });
            t += 10_000_000;
        }
        let edge = G0 + 1_300_000_000;
        e.feed(HostNs(edge - HOST_OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
        assert!(e.poll().is_none());
        assert!(e.host_to_gps(HostNs(edge - HOST_OFF)).is_none(), "no host clock");
        assert_eq!(e.poll_timeout(), None);
    }
}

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

use std::collections::VecDeque;

use georef::chain::{
    CameraPose, ChainConfig, ChainError, ChainSigmas, GimbalAngles, KinematicChain, PosPose,
    PoseRates,
};
use georef::interpolate::{
    PositionSample, hermite_position, interpolate_angle, slerp_attitude, wrap_pi,
};
use georef::intersect::Ellipsoid;
use nalgebra::{SMatrix, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::exposure::{Exposure, ExposureConfig, ExposureTimer, StrobeEdge, TriggerBoardClock};
use super::integrity::{PosTimeCheck, PosTimeMonitor, PosTimeStats, Reasons};
use super::sample_log::{SampleLog, SampleTime, Stream};
use super::series::{Bracket, TimeSeries, Timed};
use crate::clock::envelope::EnvelopeConfig;
use crate::clock::host::HostClock;
use crate::clock::pps::PpsConfig;
use crate::clock::{SyncState, TimeEstimate};

/// One POS navigation solution (INSPVA/INSPVAS/INSPVAX/MARKxPVA), on GPS time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PosSample {
    /// GPS time of the solution, ns.
    pub gps_ns: i64,
    /// Geodetic latitude, rad.
    pub lat_rad: f64,
    /// Longitude, rad.
    pub lon_rad: f64,
    /// Ellipsoidal height, m.
    pub height_m: f64,
    /// Velocity north, east, down, m/s.
    pub vel_ned_mps: [f64; 3],
    /// NovAtel roll, rad.
    pub roll_rad: f64,
    /// NovAtel pitch, rad.
    pub pitch_rad: f64,
    /// NovAtel azimuth, rad.
    pub azimuth_rad: f64,
    /// Whether the INS status is a usable solution (INS_SOLUTION_GOOD or better).
    pub status_ok: bool,
}

impl Timed for PosSample {
    fn gps_ns(&self) -> i64 {
        self.gps_ns
    }
}

/// POS standard deviations (INSSTDEV), on GPS time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PosSigma {
    /// GPS time, ns.
    pub gps_ns: i64,
    /// Position σ north, east, down, m.
    pub position_ned_m: [f64; 3],
    /// Roll, pitch, azimuth σ, rad.
    pub attitude_rad: [f64; 3],
}

/// A gimbal axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// Axis 1, azimuth.
    Azimuth,
    /// Axis 2, elevation.
    Elevation,
}

/// An encoder angle at an instant, as [`Engine::angle_at`] found it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AngleAt {
    angle: f64,
    rate: f64,
    sigma_t_ns: f64,
    extra_rad: f64,
    quality: SampleQuality,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct AngleSample {
    gps_ns: i64,
    angle_rad: f64,
    sigma_t_ns: f64,
}

impl Timed for AngleSample {
    fn gps_ns(&self) -> i64 {
        self.gps_ns
    }
}

/// What the engine is fed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// A POS navigation solution; `host_rx_ns` is its start-of-frame host time, if measured.
    Pos {
        /// Host monotonic time the frame began arriving.
        host_rx_ns: Option<i64>,
        /// The solution.
        sample: PosSample,
    },
    /// POS standard deviations.
    PosSigma(PosSigma),
    /// MARKxTIME: a strobe edge on GPS time.
    Mark {
        /// Event input 1..=4.
        input: u8,
        /// Edge time, GPS ns.
        edge_gps_ns: i64,
    },
    /// MARKxPVA: the POS solution at a strobe edge.
    MarkPva {
        /// Event input 1..=4.
        input: u8,
        /// The solution (its `gps_ns` is the edge time).
        sample: PosSample,
    },
    /// Leap seconds reported by the POS (TIME log: −utc_offset).
    LeapSeconds(i32),
    /// A PPS edge stamped on the host monotonic clock.
    HostPps {
        /// Host time of the edge.
        host_ns: i64,
    },
    /// A camera strobe stamped on the host monotonic clock (GPIO/PPS line).
    HostStrobe {
        /// Host time of the edge.
        host_ns: i64,
    },
    /// Trigger board: a PPS report.
    TriggerPps {
        /// Board time of the edge, ns (unwrapped µs × 1000).
        board_ns: i64,
        /// Host time the frame arrived.
        host_rx_ns: i64,
    },
    /// Trigger board: an exposure report.
    TriggerExposure {
        /// Board time of the strobe edge, ns.
        board_ns: i64,
        /// Frame counter (unwrapped).
        counter: u64,
        /// Exposure length, ns.
        exposure_ns: i64,
    },
    /// Trigger board: its boot-up message — its µs clock and frame counter start again.
    TriggerRestart,
    /// A gimbal encoder angle sampled at host time `host_ns` (the SYNC's kernel timestamp).
    Encoder {
        /// Which axis.
        axis: Axis,
        /// Host monotonic time of the sample instant.
        host_ns: i64,
        /// Angle, rad (resolution, direction and zero of the encoder already applied).
        angle_rad: f64,
    },
    /// Nothing new: lets the engine finalise exposures whose data will not come.
    Tick,
}

/// How a stream's value at the exposure was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "beyond_ns")]
pub enum SampleQuality {
    /// Between two samples.
    Interpolated,
    /// Extrapolated this far beyond the nearest sample, within the configured limit.
    Extrapolated(i64),
    /// Extrapolated this far beyond the limit: the value is a guess.
    Stale(i64),
    /// No sample at all.
    Missing,
}

impl SampleQuality {
    fn is_bad(self) -> bool {
        matches!(self, SampleQuality::Stale(_) | SampleQuality::Missing)
    }
}

/// Quality flags of one EO.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EoFlags {
    /// POS pose.
    pub pos: SampleQuality,
    /// Gimbal azimuth.
    pub azimuth: SampleQuality,
    /// Gimbal elevation.
    pub elevation: SampleQuality,
    /// POS INS status usable at both bracketing samples.
    pub pos_status_ok: bool,
    /// Whether the POS σ came from a fresh INSSTDEV (else the configured default).
    pub pos_sigma_fresh: bool,
    /// Sync state of the exposure time.
    pub time_state: SyncState,
    /// Anything that makes this EO untrustworthy: stale/missing inputs, bad POS status,
    /// unsynchronised time, a POS time jump, a MARKxPVA disagreement. `degraded` is exactly
    /// `!reasons.is_empty()`.
    pub degraded: bool,
    /// Why it is degraded (empty when it is not).
    #[serde(default)]
    pub reasons: Reasons,
}

/// MARKxPVA compared with the engine's own interpolation at the strobe time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkCheck {
    /// Position difference (m).
    pub position_m: f64,
    /// Attitude difference (rad).
    pub attitude_rad: f64,
}

/// The exterior orientation of one exposure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExposureEo {
    /// Frame number, mid-exposure time and its quality.
    pub exposure: Exposure,
    /// Camera perspective centre, ECEF m.
    pub camera_ecef_m: [f64; 3],
    /// Camera attitude, optical frame → ECEF, quaternion `[w, x, y, z]`.
    pub ecef_from_cam_wxyz: [f64; 4],
    /// Camera pose covariance: position NED (m²) then attitude rotation vector NED (rad²).
    pub covariance: [[f64; 6]; 6],
    /// The interpolated POS solution at mid-exposure (lat/lon/h, NED velocity, angles).
    pub pos: PosSample,
    /// Gimbal angles used (rad).
    pub gimbal_rad: [f64; 2],
    /// Quality flags.
    pub flags: EoFlags,
    /// MARKxPVA cross-check, when the POS reported one for this strobe.
    pub mark_check: Option<MarkCheck>,
}

impl ExposureEo {
    /// The camera pose as georef's type.
    pub fn camera_pose(&self) -> CameraPose {
        let [w, x, y, z] = self.ecef_from_cam_wxyz;
        CameraPose {
            position_ecef_m: Vector3::from(self.camera_ecef_m),
            ecef_from_cam: UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, x, y, z)),
        }
    }

    /// The 6×6 pose covariance as a matrix.
    pub fn covariance_matrix(&self) -> SMatrix<f64, 6, 6> {
        SMatrix::from_fn(|r, c| self.covariance[r][c])
    }
}

/// Engine configuration: the kinematic chain, the clock models and the fusion options.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EngineConfig {
    /// Kinematic chain (mount, lever arm, gimbal zeros, boresight).
    pub chain: ChainConfig,
    /// Host PPS discipline.
    #[serde(default)]
    pub host_pps: PpsConfig,
    /// Host envelope model.
    #[serde(default)]
    pub envelope: EnvelopeConfig,
    /// Trigger board PPS discipline.
    #[serde(default)]
    pub trigger_pps: PpsConfig,
    /// Host clock from the trigger board's PPS reports on the gimbal bus
    /// ([`HostClock::with_pps_reports`]); none: not used.
    #[serde(default)]
    pub trigger_pps_reports: Option<EnvelopeConfig>,
    /// The fusion engine's own options.
    pub options: FusionOptions,
}

/// The fusion engine's own options (podd's `[engine]` configuration table).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FusionOptions {
    /// Exposure timing.
    pub exposure: ExposureConfig,
    /// Which strobe source numbers frames (`mark`, `trigger_board`, `host_strobe`).
    pub strobe_source: StrobeSource,
    /// POS event input used for strobes (1..=4) when `strobe_source = "mark"`.
    #[serde(default = "default_mark_input")]
    pub mark_input: u8,
    /// Whether a gimbal is present (false: camera fixed to the POS through the mount only).
    pub gimbal_present: bool,
    /// Longest extrapolation accepted without flagging degraded, ns.
    pub max_extrapolation_ns: i64,
    /// How long (GPS time) to wait for bracketing samples before fusing anyway, ns.
    pub max_wait_ns: i64,
    /// INSSTDEV older than this is not fresh, ns.
    pub pos_sigma_max_age_ns: i64,
    /// POS σ used when no fresh INSSTDEV: north, east, down (m).
    pub default_position_sigma_m: [f64; 3],
    /// POS σ used when no fresh INSSTDEV: roll, pitch, azimuth (deg).
    pub default_attitude_sigma_deg: [f64; 3],
    /// Encoder angle σ per axis (rad): quantisation step/√12 plus noise.
    pub encoder_sigma_rad: [f64; 2],
    /// Boresight calibration σ roll, pitch, yaw (deg).
    pub boresight_sigma_deg: [f64; 3],
    /// Lever arm σ in POS body axes (m): the survey's, a calibration's, or an unsurveyed
    /// mounting's design tolerance. Default 0 (surveyed exactly).
    #[serde(default)]
    pub lever_arm_sigma_m: [f64; 3],
    /// Encoder zero offset σ azimuth, elevation (deg). Default 0.
    #[serde(default)]
    pub zero_offset_sigma_deg: [f64; 2],
    /// Correlations of the mounting's σ above (boresight roll, pitch, yaw, lever arm x, y, z,
    /// zero offset azimuth, elevation: `georef::chain::MOUNTING_PARAMETERS`), from a
    /// calibration file; `None` (default): independent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mounting_correlation: Option<[[f64; 8]; 8]>,
    /// The mounting or the lens is the integrator's nominal design with no stated tolerance:
    /// its error cannot be bounded, so every EO is degraded (`uncalibrated`) until a
    /// calibration (or stated σ) replaces it. Default false.
    #[serde(default)]
    pub uncalibrated: bool,
    /// Angular-acceleration σ of a gimbal axis (rad/s²), for the σ of extrapolated angles.
    #[serde(default = "default_gimbal_accel")]
    pub gimbal_accel_sigma_rps2: f64,
    /// Samples kept per stream.
    #[serde(default = "default_capacity")]
    pub buffer_samples: usize,
    /// POS time check: largest accepted |POS time − host clock at arrival| beyond the host
    /// clock's 4σ, ns ([`PosTimeMonitor`]).
    #[serde(default = "default_pos_time_tolerance")]
    pub pos_time_tolerance_ns: i64,
    /// After a POS time inconsistency, EOs stay degraded this long (host time), ns.
    #[serde(default = "default_pos_time_hold")]
    pub pos_time_hold_ns: i64,
    /// MARKxPVA cross-check: largest accepted position difference from podd's own
    /// interpolation at the strobe, m.
    #[serde(default = "default_mark_tolerance_m")]
    pub mark_tolerance_m: f64,
    /// MARKxPVA cross-check: largest accepted attitude difference, rad.
    #[serde(default = "default_mark_tolerance_rad")]
    pub mark_tolerance_rad: f64,
    /// Fastest a gimbal axis can turn, rad/s: an encoder sample implying more against the
    /// previous one (plus 6 encoder σ) is refused and the EOs around it are degraded
    /// (`encoder_implausible`).
    #[serde(default = "default_max_gimbal_rate")]
    pub max_gimbal_rate_rad_s: f64,
}

/// Default `max_gimbal_rate_rad_s`: 3 rad/s (172°/s), beyond any stabilised pod's slew.
pub const DEFAULT_MAX_GIMBAL_RATE_RAD_S: f64 = 3.0;

fn default_max_gimbal_rate() -> f64 {
    DEFAULT_MAX_GIMBAL_RATE_RAD_S
}

/// EOs within this of a refused encoder sample are degraded, ns.
pub const IMPLAUSIBLE_HOLD_NS: i64 = 500_000_000;

/// Consecutive refused samples of an axis after which the new values are taken (the gimbal
/// really is there, e.g. an encoder re-homed): 0.1 s at 200 Hz. The refusals degrade the EOs
/// around them either way.
pub const IMPLAUSIBLE_REANCHOR: u32 = 20;

/// Default `pos_time_tolerance_ns`: 20 ms, beyond a POS's output-latency spread.
pub const DEFAULT_POS_TIME_TOLERANCE_NS: i64 = 20_000_000;
/// Default `pos_time_hold_ns`: 30 s, the host clock envelope's window (30 buckets of 1 s).
pub const DEFAULT_POS_TIME_HOLD_NS: i64 = 30_000_000_000;
/// Default `mark_tolerance_m`: MARKxPVA is the POS's own solution at the strobe, so a correct
/// exposure time agrees with podd's interpolation to millimetres; 0.5 m is a timing error.
pub const DEFAULT_MARK_TOLERANCE_M: f64 = 0.5;
/// Default `mark_tolerance_rad` (2 mrad).
pub const DEFAULT_MARK_TOLERANCE_RAD: f64 = 2e-3;

fn default_pos_time_tolerance() -> i64 {
    DEFAULT_POS_TIME_TOLERANCE_NS
}
fn default_pos_time_hold() -> i64 {
    DEFAULT_POS_TIME_HOLD_NS
}
fn default_mark_tolerance_m() -> f64 {
    DEFAULT_MARK_TOLERANCE_M
}
fn default_mark_tolerance_rad() -> f64 {
    DEFAULT_MARK_TOLERANCE_RAD
}

fn default_mark_input() -> u8 {
    1
}
fn default_gimbal_accel() -> f64 {
    1.0
}
fn default_capacity() -> usize {
    4096
}

/// Which source numbers the exposures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StrobeSource {
    /// POS event marks (MARKxTIME).
    Mark,
    /// The CAN trigger board.
    TriggerBoard,
    /// A host-stamped strobe line.
    HostStrobe,
}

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
}

/// The POS pose at an instant with the rates covariance propagation needs.
#[derive(Debug, Clone, Copy)]
struct InterpPose {
    pose: PosPose,
    sample: PosSample,
    vel_ned: Vector3<f64>,
    body_rate: Vector3<f64>,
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
    unsynced_encoders: VecDeque<(Axis, i64, f64)>,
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
}

/// Encoder samples held while the host clock has no GPS mapping (≈ 2 s of two axes at 200 Hz).
pub const UNSYNCED_ENCODER_HOLD: usize = 1024;

/// Trigger-board exposure reports held while the board clock has no GPS mapping: at most this
/// many (≈ 4 s at 120 fps) ...
pub const UNSYNCED_PULSE_HOLD: usize = 512;
/// ... spanning at most this much board time (ns). A board PPS report comes every second, so a
/// board with PPS wired has a mapping again within ≈ 2 s of a boot; the span stays well inside
/// the POS and encoder buffers (`buffer_samples`), so a held exposure is still interpolated,
/// never extrapolated, once it is timed.
pub const UNSYNCED_PULSE_SPAN_NS: i64 = 4_000_000_000;

/// The mounting's 8×8 covariance (rad, m) from the σ and their correlations, when configured;
/// a camera on no gimbal has no zero offsets.
fn mounting_covariance(o: &FusionOptions) -> Option<SMatrix<f64, 8, 8>> {
    let rho = o.mounting_correlation?;
    let zero = if o.gimbal_present { o.zero_offset_sigma_deg } else { [0.0; 2] };
    let sd = [
        o.boresight_sigma_deg[0].to_radians(),
        o.boresight_sigma_deg[1].to_radians(),
        o.boresight_sigma_deg[2].to_radians(),
        o.lever_arm_sigma_m[0],
        o.lever_arm_sigma_m[1],
        o.lever_arm_sigma_m[2],
        zero[0].to_radians(),
        zero[1].to_radians(),
    ];
    Some(SMatrix::from_fn(|i, j| sd[i] * sd[j] * rho[i][j]))
}

/// A trigger-board exposure report waiting for the board clock.
#[derive(Debug, Clone, Copy)]
struct HeldPulse {
    board_ns: i64,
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
            host: match cfg.trigger_pps_reports {
                Some(r) => HostClock::new(cfg.host_pps, cfg.envelope).with_pps_reports(r),
                None => HostClock::new(cfg.host_pps, cfg.envelope),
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
            cfg,
        })
    }

    /// Counters.
    pub fn stats(&self) -> EngineStats {
        EngineStats { pos_time: self.pos_time.stats(), ..self.stats }
    }

    /// Whether the POS time check holds EOs degraded at host time `now_ns` (a POS time jump
    /// within the hold, [`PosTimeMonitor`]).
    pub fn pos_time_holding(&self, now_ns: i64) -> bool {
        self.pos_time.holding(now_ns)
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
    pub fn feed(&mut self, now_ns: i64, input: Input) {
        match input {
            Input::Pos { host_rx_ns, sample } => {
                if let Some(h) = host_rx_ns {
                    // Checked against the clock as it was before this solution.
                    let est = self.host.to_gps(h).map(|e| (e.gps_ns, e.sigma_ns));
                    self.pos_time.on_solution(h, sample.gps_ns, est);
                    self.host.on_message(h, sample.gps_ns);
                }
                self.samples.push(Stream::PosEpoch, sample.gps_ns, sample.gps_ns, 0.0);
                self.pos.push(sample);
            }
            Input::PosSigma(s) => self.sigma = Some(s),
            Input::Mark { input, edge_gps_ns } => {
                self.samples.push(Stream::Mark, edge_gps_ns, edge_gps_ns, 0.0);
                if self.cfg.options.strobe_source == StrobeSource::Mark
                    && input == self.cfg.options.mark_input
                {
                    if let Some(e) = self.timer.on_mark(edge_gps_ns) {
                        self.pending.push_back((e, edge_gps_ns));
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
                    self.samples.push(Stream::HostPps, host_ns, t.gps_ns, t.sigma_ns);
                }
                self.host.on_pps(host_ns);
            }
            Input::HostStrobe { host_ns } => {
                if self.cfg.options.strobe_source == StrobeSource::HostStrobe {
                    let t = self.host.to_gps(host_ns);
                    if let Some(e) = self.timer.on_pulse(t, None, None) {
                        self.pending.push_back((e, t.map_or(e.mid_gps_ns, |t| t.gps_ns)));
                    }
                }
            }
            Input::TriggerPps { board_ns, host_rx_ns } => {
                self.host.on_pps_report(host_rx_ns);
                if let Some(t) = self.board.to_gps(board_ns) {
                    self.samples.push(Stream::TriggerPps, board_ns, t.gps_ns, t.sigma_ns);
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
            Input::TriggerExposure { board_ns, counter, exposure_ns } => {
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
            Input::Tick => {}
        }
        self.complete(now_ns);
    }

    /// Times one trigger-board exposure report with the board clock and queues its exposure.
    fn board_pulse(&mut self, p: HeldPulse) {
        let t = self.board.to_gps(p.board_ns);
        if let Some(e) = self.timer.on_pulse(t, Some(p.counter), Some(p.exposure_ns)) {
            self.pending.push_back((e, t.map_or(e.mid_gps_ns, |t| t.gps_ns)));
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

    fn push_encoder(&mut self, axis: Axis, host_ns: i64, angle_rad: f64) {
        let Some(t) = self.host.to_gps(host_ns) else {
            self.stats.encoder_unsynced += 1;
            return;
        };
        let s = AngleSample { gps_ns: t.gps_ns, angle_rad, sigma_t_ns: t.sigma_ns };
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
        self.samples.push(stream, host_ns, t.gps_ns, t.sigma_ns);
        match axis {
            Axis::Azimuth => self.az.push(s),
            Axis::Elevation => self.el.push(s),
        };
    }

    /// Next EO, in exposure order.
    pub fn poll(&mut self) -> Option<ExposureEo> {
        self.out.pop_front()
    }

    /// Best current GPS time: the host clock at `now`, else the newest POS sample.
    fn now_gps(&self, now_ns: i64) -> Option<i64> {
        let h = self.host.to_gps(now_ns).map(|t| t.gps_ns);
        let p = self.pos.newest().map(|s| s.gps_ns);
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

    fn complete(&mut self, now_ns: i64) {
        let now_gps = self.now_gps(now_ns);
        while let Some(&(e, edge)) = self.pending.front() {
            let t = e.mid_gps_ns;
            let timed_out = now_gps.is_some_and(|n| n - t > self.cfg.options.max_wait_ns);
            if !self.ready(t) && !timed_out {
                break;
            }
            self.pending.pop_front();
            let eo = self.fuse(e, edge, now_ns);
            self.stats.eos += 1;
            if eo.flags.degraded {
                self.stats.degraded += 1;
            }
            self.out.push_back(eo);
        }
    }

    /// POS pose (and rates) at `t`.
    fn pos_at(&self, t: i64) -> (Option<InterpPose>, SampleQuality, bool) {
        let ell = &self.ell;
        let ecef_body = |s: &PosSample| {
            let pose = PosPose::from_geodetic(
                ell,
                s.lat_rad,
                s.lon_rad,
                s.height_m,
                georef::attitude::body_to_local(s.roll_rad, s.pitch_rad, s.azimuth_rad),
            );
            let ecef_from_ned = UnitQuaternion::from_rotation_matrix(&pose.ecef_from_ned());
            let v_ecef = ecef_from_ned * Vector3::from(s.vel_ned_mps);
            (pose, ecef_from_ned * pose.ned_from_body, v_ecef)
        };
        match self.pos.bracket(t) {
            Bracket::Empty => (None, SampleQuality::Missing, false),
            Bracket::Between { before, after } => {
                let (p0, q0, v0) = ecef_body(before);
                let (p1, q1, v1) = ecef_body(after);
                if before.gps_ns == after.gps_ns {
                    let rate = Vector3::zeros();
                    return (
                        Some(InterpPose {
                            pose: p0,
                            sample: *before,
                            vel_ned: Vector3::from(before.vel_ned_mps),
                            body_rate: rate,
                        }),
                        SampleQuality::Interpolated,
                        before.status_ok,
                    );
                }
                let a = PositionSample {
                    t_ns: before.gps_ns,
                    position_m: p0.position_ecef_m,
                    velocity_mps: v0,
                };
                let b = PositionSample {
                    t_ns: after.gps_ns,
                    position_m: p1.position_ecef_m,
                    velocity_mps: v1,
                };
                let (pos, _vel) = hermite_position(&a, &b, t).unwrap_or((p0.position_ecef_m, v0));
                let s = (t - before.gps_ns) as f64 / (after.gps_ns - before.gps_ns) as f64;
                let q = slerp_attitude(&q0, &q1, s);
                let dt_s = (after.gps_ns - before.gps_ns) as f64 * 1e-9;
                // Body rate (FRD axes): log(q0⁻¹ q1) / dt.
                let rate = (q0.inverse() * q1).scaled_axis() / dt_s;
                let mut pose = PosPose::from_ecef(ell, pos, UnitQuaternion::identity());
                let ned_from_ecef =
                    UnitQuaternion::from_rotation_matrix(&pose.ecef_from_ned()).inverse();
                pose.ned_from_body = ned_from_ecef * q;
                let lerp = |x: f64, y: f64| x + (y - x) * s;
                let (lat, lon, h) = georef::intersect::ecef_to_geodetic(ell, &pos);
                let ang = georef::attitude::body_to_novatel_angles(&pose.ned_from_body);
                let v = [0, 1, 2].map(|i| lerp(before.vel_ned_mps[i], after.vel_ned_mps[i]));
                let sample = PosSample {
                    gps_ns: t,
                    lat_rad: lat,
                    lon_rad: lon,
                    height_m: h,
                    vel_ned_mps: v,
                    roll_rad: ang.roll_rad,
                    pitch_rad: ang.pitch_rad,
                    azimuth_rad: ang.azimuth_rad,
                    status_ok: before.status_ok && after.status_ok,
                };
                (
                    Some(InterpPose { pose, sample, vel_ned: Vector3::from(v), body_rate: rate }),
                    self.across_gap(before.gps_ns, after.gps_ns, t),
                    sample.status_ok,
                )
            }
            Bracket::Outside { nearest, gap_ns, newer } => {
                // Constant-velocity, constant-attitude extrapolation from the nearest sample.
                let (p0, q0, v0) = ecef_body(nearest);
                let dt = if newer { gap_ns } else { -gap_ns } as f64 * 1e-9;
                let pos = p0.position_ecef_m + v0 * dt;
                let mut pose = PosPose::from_ecef(ell, pos, UnitQuaternion::identity());
                let ned_from_ecef =
                    UnitQuaternion::from_rotation_matrix(&pose.ecef_from_ned()).inverse();
                pose.ned_from_body = ned_from_ecef * q0;
                let (lat, lon, h) = georef::intersect::ecef_to_geodetic(ell, &pos);
                let sample =
                    PosSample { gps_ns: t, lat_rad: lat, lon_rad: lon, height_m: h, ..*nearest };
                let q = if gap_ns <= self.cfg.options.max_extrapolation_ns {
                    SampleQuality::Extrapolated(gap_ns)
                } else {
                    SampleQuality::Stale(gap_ns)
                };
                (
                    Some(InterpPose {
                        pose,
                        sample,
                        vel_ned: Vector3::from(nearest.vel_ned_mps),
                        body_rate: Vector3::zeros(),
                    }),
                    q,
                    nearest.status_ok,
                )
            }
        }
    }

    /// Quality of a value interpolated at `t` between samples at `t0` and `t1`: a bracket across
    /// a gap is only as good as the distance to its nearer sample, judged like an
    /// extrapolation (a 2 s encoder silence must not pass as "interpolated").
    fn across_gap(&self, t0: i64, t1: i64, t: i64) -> SampleQuality {
        let nearest = (t - t0).min(t1 - t).max(0);
        if nearest > self.cfg.options.max_extrapolation_ns {
            SampleQuality::Stale(nearest)
        } else {
            SampleQuality::Interpolated
        }
    }

    /// Encoder angle, its rate, its sample-time σ (ns) and an extrapolation σ (rad), at `t`.
    ///
    /// Outside the covered span the angle is extrapolated with the rate of the two nearest
    /// samples; its σ grows as ½·a·gap² with `a` the configured angular-acceleration σ.
    fn angle_at(&self, series: &TimeSeries<AngleSample>, t: i64) -> AngleAt {
        match series.bracket(t) {
            Bracket::Empty => AngleAt {
                angle: 0.0,
                rate: 0.0,
                sigma_t_ns: 0.0,
                extra_rad: 0.0,
                quality: SampleQuality::Missing,
            },
            Bracket::Between { before, after } => {
                if before.gps_ns == after.gps_ns {
                    return AngleAt {
                        angle: before.angle_rad,
                        rate: 0.0,
                        sigma_t_ns: before.sigma_t_ns,
                        extra_rad: 0.0,
                        quality: SampleQuality::Interpolated,
                    };
                }
                let s = (t - before.gps_ns) as f64 / (after.gps_ns - before.gps_ns) as f64;
                let angle = interpolate_angle(before.angle_rad, after.angle_rad, s);
                let rate = wrap_pi(after.angle_rad - before.angle_rad)
                    / ((after.gps_ns - before.gps_ns) as f64 * 1e-9);
                let quality = self.across_gap(before.gps_ns, after.gps_ns, t);
                // Across a gap the axis may have accelerated: with |acceleration| ≤ a the path
                // leaves the chord by at most a·(t − t0)(t1 − t)/2.
                let extra_rad =
                    if after.gps_ns - before.gps_ns > self.cfg.options.max_extrapolation_ns {
                        let (d0, d1) =
                            ((t - before.gps_ns) as f64 * 1e-9, (after.gps_ns - t) as f64 * 1e-9);
                        0.5 * self.cfg.options.gimbal_accel_sigma_rps2 * d0 * d1
                    } else {
                        0.0
                    };
                AngleAt {
                    angle,
                    rate,
                    sigma_t_ns: before.sigma_t_ns.max(after.sigma_t_ns),
                    extra_rad,
                    quality,
                }
            }
            Bracket::Outside { nearest, gap_ns, newer } => {
                let w: Vec<&AngleSample> = series.window(t, 2).collect();
                let pair = if newer {
                    w.len().checked_sub(2).map(|i| (w[i], w[i + 1]))
                } else {
                    (w.len() >= 2).then(|| (w[0], w[1]))
                };
                // With a single sample the rate is unknown: holding the angle would be a
                // guess of a moving gimbal (the first exposures of a run, before the encoder
                // samples have a host→GPS mapping), so only an exact hit is not stale.
                let quality = if gap_ns > self.cfg.options.max_extrapolation_ns
                    || (pair.is_none() && gap_ns > 0)
                {
                    SampleQuality::Stale(gap_ns)
                } else {
                    SampleQuality::Extrapolated(gap_ns)
                };
                let rate = pair.map_or(0.0, |(a, b)| {
                    let dt = (b.gps_ns - a.gps_ns) as f64 * 1e-9;
                    if dt > 0.0 { wrap_pi(b.angle_rad - a.angle_rad) / dt } else { 0.0 }
                });
                let dt_s = (t - nearest.gps_ns) as f64 * 1e-9;
                let gap_s = gap_ns as f64 * 1e-9;
                AngleAt {
                    angle: wrap_pi(nearest.angle_rad + rate * dt_s),
                    rate,
                    sigma_t_ns: nearest.sigma_t_ns,
                    extra_rad: 0.5 * self.cfg.options.gimbal_accel_sigma_rps2 * gap_s * gap_s,
                    quality,
                }
            }
        }
    }

    fn fuse(&mut self, e: Exposure, edge_gps_ns: i64, now_ns: i64) -> ExposureEo {
        let t = e.mid_gps_ns;
        let (pos, pos_q, status_ok) = self.pos_at(t);
        let fixed = AngleAt {
            angle: 0.0,
            rate: 0.0,
            sigma_t_ns: 0.0,
            extra_rad: 0.0,
            quality: SampleQuality::Interpolated,
        };
        let (azs, els) = if self.cfg.options.gimbal_present {
            (self.angle_at(&self.az, t), self.angle_at(&self.el, t))
        } else {
            (fixed, fixed)
        };
        let (az, az_rate, az_q) = (azs.angle, azs.rate, azs.quality);
        let (el, el_rate, el_q) = (els.angle, els.rate, els.quality);
        let gimbal = GimbalAngles { azimuth_rad: az, elevation_rad: el };
        let fresh =
            self.sigma.filter(|s| (t - s.gps_ns).abs() <= self.cfg.options.pos_sigma_max_age_ns);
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
        reasons.add_if(self.pos_time.holding(now_ns), Reasons::POS_TIME_JUMP);
        reasons.add_if(mark_disagrees, Reasons::MARK_DISAGREES);
        reasons.add_if(self.cfg.options.uncalibrated, Reasons::UNCALIBRATED);
        reasons.add_if(
            self.implausible_gps_ns
                .iter()
                .any(|&t| (t - e.mid_gps_ns).abs() <= IMPLAUSIBLE_HOLD_NS),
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
                        self.mark_pva.iter().find(|m| (m.gps_ns - edge_gps_ns).abs() < 1_000)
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
                }
            }
            None => ExposureEo {
                exposure: e,
                camera_ecef_m: [f64::NAN; 3],
                ecef_from_cam_wxyz: [f64::NAN; 4],
                covariance: [[f64::NAN; 6]; 6],
                pos: PosSample {
                    gps_ns: t,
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
            },
        }
    }

    fn mark_check(&self, edge_gps_ns: i64) -> Option<MarkCheck> {
        let m = self.mark_pva.iter().find(|m| (m.gps_ns - edge_gps_ns).abs() < 1_000)?;
        let (own, q, _) = self.pos_at(m.gps_ns);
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
    pub fn host_to_gps(&self, host_ns: i64) -> Option<TimeEstimate> {
        self.host.to_gps(host_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::exposure::ExposureConfig;
    use georef::intersect::{ecef_to_geodetic, geodetic_to_ecef};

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
            gps_ns: t_ns,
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
                t - HOST_OFF + 1_000_000,
                Input::Pos { host_rx_ns: Some(t - HOST_OFF + 1_000_000), sample: sample(t) },
            );
            t += 10_000_000;
        }
    }

    #[test]
    fn interpolates_pose_at_mid_exposure() {
        let mut e = Engine::new(cfg(false)).unwrap();
        feed_pos(&mut e, G0, G0 + 500_000_000);
        // Strobe 3.3 ms after a POS epoch; mid-exposure 1 ms later.
        let edge = G0 + 200_000_000 + 3_300_000;
        e.feed(edge - HOST_OFF, Input::Mark { input: 1, edge_gps_ns: edge });
        let eo = e.poll().expect("bracketed exposure fused at once");
        assert_eq!(eo.exposure.mid_gps_ns, edge + 1_000_000);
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

    #[test]
    fn gimbal_angles_enter_the_chain() {
        let mut e = Engine::new(cfg(true)).unwrap();
        feed_pos(&mut e, G0, G0 + 500_000_000);
        // Encoders at 200 Hz on the host clock: azimuth 30°, elevation −90° (nadir).
        let mut t = G0;
        while t <= G0 + 500_000_000 {
            e.feed(
                t - HOST_OFF,
                Input::Encoder {
                    axis: Axis::Azimuth,
                    host_ns: t - HOST_OFF,
                    angle_rad: 30f64.to_radians(),
                },
            );
            e.feed(
                t - HOST_OFF,
                Input::Encoder {
                    axis: Axis::Elevation,
                    host_ns: t - HOST_OFF,
                    angle_rad: -90f64.to_radians(),
                },
            );
            t += 5_000_000;
        }
        let edge = G0 + 300_000_000;
        e.feed(edge - HOST_OFF, Input::Mark { input: 1, edge_gps_ns: edge });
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
                        ts - HOST_OFF,
                        Input::Encoder { axis, host_ns: ts - HOST_OFF, angle_rad: a },
                    );
                }
            }
            e.feed(edge - HOST_OFF, Input::Mark { input: 1, edge_gps_ns: edge });
            e.feed(edge - HOST_OFF + 400_000_000, Input::Tick);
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
        e.feed(edge - HOST_OFF, Input::Mark { input: 1, edge_gps_ns: edge });
        assert!(e.poll().is_none(), "waits for POS first");
        e.feed(edge - HOST_OFF + 150_000_000, Input::Tick);
        assert!(e.poll().is_none(), "still within max_wait");
        e.feed(edge - HOST_OFF + 250_000_000, Input::Tick);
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
        e.feed(edge - HOST_OFF, Input::Mark { input: 1, edge_gps_ns: edge });
        e.feed(edge - HOST_OFF + 300_000_000, Input::Tick);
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
        e.feed(edge - HOST_OFF, Input::MarkPva { input: 1, sample: sample(edge) });
        e.feed(edge - HOST_OFF, Input::Mark { input: 1, edge_gps_ns: edge });
        let eo = e.poll().unwrap();
        let mc = eo.mark_check.expect("MARK1PVA matched");
        assert!(mc.position_m < 1e-6 && mc.attitude_rad < 1e-8, "{mc:?}");
    }
}

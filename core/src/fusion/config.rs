//! The fusion engine's configuration: [`EngineConfig`] (kinematic chain, clock models) and
//! [`FusionOptions`] (podd's `[engine]` table) with their defaults.

use georef::chain::ChainConfig;
use nalgebra::SMatrix;
use serde::Serialize;

use super::exposure::ExposureConfig;
use crate::clock::envelope::EnvelopeConfig;
use crate::clock::host::ExposureReportConfig;
use crate::clock::pps::PpsConfig;
use crate::clock::sync_grid::SyncGridConfig;
use crate::clock::{RangeError, check_f64, check_i64, check_usize};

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
    /// ([`crate::clock::host::HostClock::with_pps_reports`]); none: not used.
    #[serde(default)]
    pub trigger_pps_reports: Option<EnvelopeConfig>,
    /// Host clock from the trigger board's exposure reports on the gimbal bus
    /// ([`crate::clock::host::HostClock::with_exposure_reports`]); none: not used.
    #[serde(default)]
    pub trigger_exposure_reports: Option<ExposureReportConfig>,
    /// Host clock from a GPS-locked SYNC producer on the gimbal bus
    /// ([`crate::clock::host::HostClock::with_sync_grid`]); none: SYNCs only time encoder
    /// samples. Never with podd as the SYNC producer: its SYNCs follow the host's timer.
    #[serde(default)]
    pub sync_grid: Option<SyncGridConfig>,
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
    /// clock's 4σ, ns ([`super::integrity::PosTimeMonitor`]).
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

impl FusionOptions {
    /// Every setting within its physically sensible range (keys relative to `[engine]`):
    /// durations positive where a zero would stall fusion, σ finite and ≥ 0, and upper bounds
    /// that keep buffers and timers bounded (`buffer_samples` is allocated up front).
    pub fn check(&self) -> Result<(), RangeError> {
        const S: i64 = 1_000_000_000;
        if self.strobe_source == StrobeSource::Mark && !(1..=4).contains(&self.mark_input) {
            return Err(RangeError {
                key: "mark_input".into(),
                message: format!("{} is outside 1..=4", self.mark_input),
            });
        }
        let x = &self.exposure;
        check_i64("exposure.frame_period_ns", x.frame_period_ns, 1, 10 * S)?;
        check_i64("exposure.exposure_ns", x.exposure_ns, 0, 10 * S)?;
        check_f64("exposure.mark_sigma_ns", x.mark_sigma_ns, 0.0, 1e9)?;
        check_i64("max_extrapolation_ns", self.max_extrapolation_ns, 0, 10 * S)?;
        check_i64("max_wait_ns", self.max_wait_ns, 1, 60 * S)?;
        check_i64("pos_sigma_max_age_ns", self.pos_sigma_max_age_ns, 1, 3_600 * S)?;
        for (key, v) in [
            ("default_position_sigma_m", &self.default_position_sigma_m[..]),
            ("default_attitude_sigma_deg", &self.default_attitude_sigma_deg[..]),
            ("encoder_sigma_rad", &self.encoder_sigma_rad[..]),
            ("boresight_sigma_deg", &self.boresight_sigma_deg[..]),
            ("lever_arm_sigma_m", &self.lever_arm_sigma_m[..]),
            ("zero_offset_sigma_deg", &self.zero_offset_sigma_deg[..]),
        ] {
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                return Err(RangeError {
                    key: key.into(),
                    message: format!("{x} is not a σ (a finite number ≥ 0)"),
                });
            }
        }
        if let Some(rho) = &self.mounting_correlation {
            georef::chain::check_mounting_correlation(rho).map_err(|e| RangeError {
                key: "mounting_correlation".into(),
                message: e.to_string(),
            })?;
        }
        check_f64("gimbal_accel_sigma_rps2", self.gimbal_accel_sigma_rps2, 0.0, 1e4)?;
        // A million samples per stream is over an hour at 200 Hz.
        check_usize("buffer_samples", self.buffer_samples, 2, 1_000_000)?;
        check_i64("pos_time_tolerance_ns", self.pos_time_tolerance_ns, 0, 10 * S)?;
        check_i64("pos_time_hold_ns", self.pos_time_hold_ns, 0, 3_600 * S)?;
        check_f64("mark_tolerance_m", self.mark_tolerance_m, 0.0, 1e4)?;
        check_f64("mark_tolerance_rad", self.mark_tolerance_rad, 0.0, std::f64::consts::PI)?;
        check_f64("max_gimbal_rate_rad_s", self.max_gimbal_rate_rad_s, 1e-3, 100.0)
    }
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

/// The mounting's 8×8 covariance (rad, m) from the σ and their correlations, when configured;
/// a camera on no gimbal has no zero offsets.
pub(super) fn mounting_covariance(o: &FusionOptions) -> Option<SMatrix<f64, 8, 8>> {
    let rho = o.mounting_correlation?;
    let zero = if o.gimbal_present { o.zero_offset_sigma_deg } else { [0.0; 2] };
    Some(georef::chain::mounting_covariance(o.boresight_sigma_deg, o.lever_arm_sigma_m, zero, &rho))
}

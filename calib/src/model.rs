//! Inputs and options of the adjustment: exposures with their POS pose and σ, points with their
//! role, image observations, which parameters are free, the drift model and robust settings.

use georef::camera::CameraConfig;
use georef::chain::{ChainConfig, GimbalAngles, PosPose};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// One exposure: the POS solution interpolated at mid-exposure (as reported, errors included),
/// its 1σ, and the gimbal encoder angles as reported.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExposureInput {
    /// Exposure id (the board frame counter); observations refer to it.
    pub id: u64,
    /// Mid-exposure GPS time (ns); the drift model's time variable.
    pub mid_gps_ns: i64,
    /// Strip (line) number; the drift model can be per strip.
    pub strip: u32,
    /// Reported POS pose.
    pub pos: PosPose,
    /// POS position 1σ north, east, down (m).
    pub pos_sigma_ned_m: [f64; 3],
    /// POS attitude 1σ as a small rotation about the body x, y, z axes (rad) — for a level
    /// platform these are the roll, pitch and heading σ.
    pub att_sigma_body_rad: [f64; 3],
    /// Gimbal angles as reported (before zero offsets).
    pub gimbal: GimbalAngles,
}

/// What a point is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointRole {
    /// Surveyed control point: its coordinates are a weighted observation (σ in ENU).
    Control,
    /// Surveyed check point: never used in the adjustment, only to evaluate it.
    Check,
    /// Tie point: coordinates unknown (the given position is only the starting value).
    Tie,
}

/// A ground point.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundPoint {
    /// Point id; observations refer to it.
    pub id: String,
    /// WGS84 ECEF position (m): surveyed value, or the approximate one for a tie point.
    pub ecef_m: Vector3<f64>,
    /// Survey 1σ east, north, up (m). A zero σ holds the coordinate fixed.
    pub sigma_enu_m: [f64; 3],
    /// Role in the adjustment.
    pub role: PointRole,
}

/// A measured image point.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageObservation {
    /// Exposure id.
    pub exposure: u64,
    /// Point id.
    pub point_id: String,
    /// Pixel u (georef convention: centre of the top-left pixel at (0, 0), u right).
    pub u_px: f64,
    /// Pixel v (v down).
    pub v_px: f64,
    /// 1σ of u and v (px).
    pub sigma_px: f64,
}

/// Everything the adjustment reads.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibInputs {
    /// Initial (nominal) kinematic chain; the free parameters start from it.
    pub chain: ChainConfig,
    /// Initial interior orientation.
    pub camera: CameraConfig,
    /// Exposures.
    pub exposures: Vec<ExposureInput>,
    /// Ground points (control, check, tie).
    pub points: Vec<GroundPoint>,
    /// Image observations.
    pub observations: Vec<ImageObservation>,
}

/// Which calibration parameters are free (the others stay at their initial value).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FreeParams {
    /// Boresight roll, pitch, yaw.
    pub boresight: [bool; 3],
    /// Lever arm x, y, z (POS body axes).
    pub lever_arm: [bool; 3],
    /// Gimbal encoder zero offsets (azimuth, elevation).
    pub encoder_zero: [bool; 2],
    /// Focal length.
    pub focal_length: bool,
    /// Principal point offset x0, y0.
    pub principal_point: bool,
    /// Brown–Conrady k1, k2, k3, p1, p2.
    pub distortion: [bool; 5],
}

impl Default for FreeParams {
    /// Everything free except k3 (rarely determinable from a narrow-angle lens) and the
    /// elevation encoder zero offset: the chain is `Rz(θaz − z_az)·Ry(θel − z_el)·R(boresight)`,
    /// so `z_el` and the boresight pitch are rotations about the same axis and differ only at
    /// second order (they cannot be separated; free both and the report flags ρ ≈ ±1).
    fn default() -> Self {
        Self {
            boresight: [true; 3],
            lever_arm: [true; 3],
            encoder_zero: [true, false],
            focal_length: true,
            principal_point: true,
            distortion: [true, true, false, true, true],
        }
    }
}

/// Which drift terms of the paper's eqs. (4)–(9) are estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriftTerms {
    /// No drift model.
    #[default]
    None,
    /// Constant offsets only.
    Constant,
    /// Linear-in-time rates only (the constant is left to boresight/lever arm).
    Linear,
    /// Constant and linear.
    ConstantAndLinear,
}

impl DriftTerms {
    /// Constant terms estimated.
    pub fn constant(self) -> bool {
        matches!(self, DriftTerms::Constant | DriftTerms::ConstantAndLinear)
    }
    /// Linear terms estimated.
    pub fn linear(self) -> bool {
        matches!(self, DriftTerms::Linear | DriftTerms::ConstantAndLinear)
    }
}

/// Grouping of the drift parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriftGrouping {
    /// One set for the whole flight.
    #[default]
    PerFlight,
    /// One set per strip.
    PerStrip,
}

/// The drift model: POS reported = truth + c + r·(t − t_ref) + noise, per component
/// (north, east, down position; body x, y, z rotation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DriftModel {
    /// Terms estimated.
    pub terms: DriftTerms,
    /// Grouping.
    pub grouping: DriftGrouping,
}

/// Robust estimation and blunder detection settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobustOptions {
    /// Huber threshold (in units of the robust σ) for the image points during the robust phase;
    /// `None` skips the robust phase.
    pub huber_k: Option<f64>,
    /// χ²(2) threshold on `(e_u² + e_v²)/σ̂²` above which an image point is excluded as a
    /// blunder (27.6 is α = 1e-6).
    pub chi2_threshold: f64,
    /// Maximum exclusion rounds.
    pub max_rounds: usize,
}

impl Default for RobustOptions {
    fn default() -> Self {
        Self { huber_k: Some(3.0), chi2_threshold: 27.63, max_rounds: 5 }
    }
}

/// Adjustment options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibOptions {
    /// Free parameters.
    pub free: FreeParams,
    /// Drift model.
    pub drift: DriftModel,
    /// Robust settings.
    pub robust: RobustOptions,
    /// Maximum Levenberg–Marquardt iterations per solve.
    pub max_iterations: usize,
    /// Scale the covariance by the a posteriori σ₀² (standard practice).
    pub scale_covariance_by_sigma0: bool,
    /// Correlations with |ρ| above this are flagged in the report.
    pub high_correlation: f64,
    /// A priori σ of the drift constants (north, east, down m; rotation about body x, y, z
    /// rad), prior mean 0: the POS's bias over the flight, e.g. its Gauss–Markov σ when the
    /// correlation time is longer than the flight. `None`: the constants are free. With a
    /// constant heading a position drift constant is the lever arm seen from the ground, so
    /// free both and the normal matrix is singular; with this prior the lever arm's σ includes
    /// the POS bias honestly.
    #[serde(default)]
    pub drift_constant_sigma: Option<[f64; 6]>,
    /// Correlation time τ (s) of the POS errors per component (north, east, down position;
    /// rotation about body x, y, z): the POS is modelled as first-order Gauss–Markov with the
    /// exposures' POS σ as its steady-state σ (the POS spec sheet's values; 0 = white for that
    /// component). `None`: white POS errors after the drift model. The estimate is the same;
    /// the covariance is the estimator's true one under the correlated errors
    /// ([`crate::correlated`]) — with the white model it is overconfident by up to
    /// √(exposures per τ) for the parameters the POS attitude pins down.
    #[serde(default)]
    pub pos_correlation_time_s: Option<[f64; 6]>,
    /// A priori 1σ of the starting values (the integrator's tolerances of the nominal system).
    /// A parameter held fixed with a prior σ > 0 is a *consider* parameter: its value stays
    /// fixed, but the covariance of every estimate includes the effect of its error
    /// ([`crate::consider`]), and it is reported with its prior σ and its correlations with
    /// the free parameters. `None` (or a zero σ): a fixed parameter is taken as exact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior_sigma: Option<PriorSigmas>,
}

/// A priori 1σ of the system parameters, in report units (deg, m, px, 1), independent of each
/// other: what the starting values are known to (a mechanical drawing, a tape measure, a lens
/// data sheet). Only the parameters the adjustment holds fixed use them ([`CalibOptions::prior_sigma`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PriorSigmas {
    /// Boresight roll, pitch, yaw σ (deg).
    pub boresight_rpy_deg: [f64; 3],
    /// Lever arm x, y, z σ (m).
    pub lever_arm_m: [f64; 3],
    /// Encoder zero offset σ azimuth, elevation (deg).
    pub zero_offset_deg: [f64; 2],
    /// Focal length σ (px).
    pub focal_length_px: f64,
    /// Principal point offset x0, y0 σ (px).
    pub principal_point_offset_px: [f64; 2],
    /// k1, k2, k3, p1, p2 σ.
    pub distortion: [f64; 5],
}

impl CalibOptions {
    /// Whether the POS errors are modelled as Gauss–Markov (some correlation time > 0): the
    /// covariance is then the sandwich of [`crate::correlated`].
    pub fn pos_errors_correlated(&self) -> bool {
        self.pos_correlation_time_s.is_some_and(|t| t.iter().any(|&x| x > 0.0))
    }
}

impl Default for CalibOptions {
    fn default() -> Self {
        Self {
            free: FreeParams::default(),
            drift: DriftModel::default(),
            robust: RobustOptions::default(),
            max_iterations: 30,
            scale_covariance_by_sigma0: true,
            high_correlation: 0.9,
            drift_constant_sigma: None,
            pos_correlation_time_s: None,
            prior_sigma: None,
        }
    }
}

//! Scenario files: TOML, every table `deny_unknown_fields`, documented in `SCENARIO.md`.
//!
//! Four scenarios are built in ([`BUILTIN`]); any other is a file path. Defaults are the paper's
//! numbers; a scenario may omit any table that has defaults.

use serde::{Deserialize, Serialize};

/// Built-in scenarios: (name, TOML text).
pub const BUILTIN: &[(&str, &str)] = &[
    ("tower-crane", include_str!("../scenarios/tower-crane.toml")),
    ("helicopter-orbit", include_str!("../scenarios/helicopter-orbit.toml")),
    ("tower-crane-uncalibrated", include_str!("../scenarios/tower-crane-uncalibrated.toml")),
    ("zoom-perfect", include_str!("../scenarios/zoom-perfect.toml")),
];

/// Why a fault (a `[[faults]]` entry or a `--fault` argument) is not valid.
#[derive(Debug, thiserror::Error)]
pub enum FaultSpecError {
    /// A `--fault` item without `=`.
    #[error("{0:?} is not key=value")]
    NotKeyValue(String),
    /// A `--fault` key that is not a TOML bare key.
    #[error("bad key {0:?}")]
    BadKey(String),
    /// The `--fault` items do not make a fault entry (unknown key or kind, wrong type).
    #[error(transparent)]
    Parse(Box<toml::de::Error>),
    /// The kind acts on a serial link and names none.
    #[error("{0:?} needs device = \"pos\" | \"gnss\"")]
    NeedsDevice(FaultKind),
    /// The kind acts on a serial link and names the CAN bus.
    #[error("{0:?} acts on a serial link (pos or gnss), not can")]
    SerialOnly(FaultKind),
    /// The kind's probability (`what`: `ber` or `probability`) is missing or outside [0, 1].
    #[error("{kind:?} needs {what} in [0, 1]")]
    NeedsProbability {
        /// The fault kind.
        kind: FaultKind,
        /// The parameter.
        what: &'static str,
    },
    /// `pos_time_jump` without `jump_s`.
    #[error("pos_time_jump needs jump_s")]
    NeedsJump,
    /// `can_error_frames` without a positive `rate_hz`.
    #[error("can_error_frames needs rate_hz > 0")]
    NeedsRate,
    /// `encoder_silent` without `node_id`.
    #[error("encoder_silent needs node_id")]
    NeedsNode,
}

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// Not a built-in name and the file could not be read.
    #[error("scenario {name:?} is neither built in ({builtins}) nor a readable file: {source}")]
    NotFound {
        /// What was asked for.
        name: String,
        /// The built-in names.
        builtins: String,
        /// The read error.
        source: std::io::Error,
    },
    /// TOML syntax or schema error (the message names the key).
    #[error("scenario {name}: {source}")]
    Parse {
        /// Scenario name or path.
        name: String,
        /// The TOML error.
        source: Box<toml::de::Error>,
    },
    /// A value out of range.
    #[error("scenario {name}: {what}")]
    Invalid {
        /// Scenario name or path.
        name: String,
        /// What is wrong.
        what: String,
    },
}

/// A complete scenario.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Seed of every random process (the CLI may override it).
    #[serde(default)]
    pub seed: u64,
    /// UTC start of the scenario, `YYYY-MM-DDTHH:MM:SS`.
    pub start_utc: String,
    /// GPS − UTC, s.
    #[serde(default = "d_leap")]
    pub leap_seconds: i32,
    /// Where the rig is.
    pub site: Site,
    /// Motion of the POS body.
    pub trajectory: Trajectory,
    /// Gimbal pointing program.
    pub gimbal: GimbalProgram,
    /// Camera interior orientation and timing.
    pub camera: CameraSpec,
    /// Kinematic chain constants and encoder conventions.
    #[serde(default)]
    pub mounting: Mounting,
    /// What the integrator *believes* the mounting and camera are (design values before
    /// calibration). podsim ignores it (the truth is `[mounting]` and `[camera]`); podd's
    /// scenario configuration takes its nominal values from here where given. Absent: podd
    /// is told the true values (a perfectly calibrated pod).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal: Option<Nominal>,
    /// Surveyed control points / targets.
    pub control_points: ControlPoints,
    /// POS (NovAtel) model.
    #[serde(default)]
    pub pos: PosSpec,
    /// GNSS (NMEA + PPS) model.
    #[serde(default)]
    pub gnss: GnssSpec,
    /// CAN bus, encoders and trigger board.
    #[serde(default)]
    pub can: CanSpec,
    /// Host clock and transport endpoints.
    #[serde(default)]
    pub transports: Transports,
    /// Truth output options.
    #[serde(default)]
    pub truth: TruthSpec,
    /// Scheduled faults.
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
    /// Ships on the sea surface (`[[ships]]`, see [`crate::ships`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ships: Vec<ShipSpec>,
    /// The video detector emulator (`[detector]`, see [`crate::detector`]); absent: no
    /// detections.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector: Option<DetectorSpec>,
}

/// One ship (`[[ships]]`): its start in the site's local frame on the sea surface (`site.h_m`),
/// course and speed, and its manoeuvres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShipSpec {
    /// Ship id (unique in the scenario; the truth's `ship_id`, the gimbal's `ship`).
    pub id: u32,
    /// Start north of the site origin, m.
    pub north_m: f64,
    /// Start east of the site origin, m.
    pub east_m: f64,
    /// Start course, deg clockwise from the local north.
    pub course_deg: f64,
    /// Start speed, m/s (≥ 0).
    pub speed_mps: f64,
    /// Manoeuvres (`[[ships.manoeuvre]]`); between them course and speed are constant.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub manoeuvre: Vec<ManoeuvreSpec>,
}

/// A manoeuvre: constant turn rate and acceleration over `[start_s, start_s + duration_s)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManoeuvreSpec {
    /// Start, s after the scenario start.
    pub start_s: f64,
    /// Length, s (> 0).
    pub duration_s: f64,
    /// Turn rate, deg/s (+ = starboard, clockwise seen from above).
    #[serde(default)]
    pub turn_rate_dps: f64,
    /// Acceleration along the track, m/s² (signed).
    #[serde(default)]
    pub accel_mps2: f64,
}

/// The video detector emulator (`[detector]`): noisy pixel detections of the ships in each
/// exposure, misses, false alarms, id switches, output latency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorSpec {
    /// σ of the pixel noise per axis, px (also the `sigma_px` the detector states).
    #[serde(default = "d_one")]
    pub sigma_px: f64,
    /// Probability a ship inside the image is detected in an exposure.
    #[serde(default = "d_one")]
    pub p_detect: f64,
    /// Mean number of false alarms per exposure (Poisson), uniform over the image.
    #[serde(default)]
    pub false_alarms_per_frame: f64,
    /// Probability per exposure that the detector's id for a ship in the image changes to a
    /// fresh id.
    #[serde(default)]
    pub id_switch_prob: f64,
    /// Delay from the exposure's end to the detector's output, ms.
    #[serde(default = "d_det_latency")]
    pub latency_ms: f64,
    /// Width of the uniform jitter added to `latency_ms`, ms.
    #[serde(default = "d_det_jitter")]
    pub latency_jitter_ms: f64,
    /// `run`: send each detection as a UDP datagram to this `HOST:PORT` (`--detector-udp`
    /// overrides it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub udp: Option<String>,
}

fn d_det_latency() -> f64 {
    60.0
}
fn d_det_jitter() -> f64 {
    5.0
}

fn d_leap() -> i32 {
    18
}

/// Site: the geodetic origin of the local frame.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Site {
    /// Latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
    /// Ellipsoidal height of the ground (or sea surface) at the origin, m.
    pub h_m: f64,
    /// Geoid undulation N (ellipsoid − geoid), m; reported by the POS/GNSS.
    #[serde(default)]
    pub geoid_undulation_m: f64,
}

/// Motion of the POS body.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Trajectory {
    /// The pod hangs from a cable and shuttles along it (trapezoidal speed profile).
    CableShuttle {
        /// Direction of the cable from tower A to tower B, deg clockwise from north.
        azimuth_deg: f64,
        /// Usable cable length between the turnaround points, m.
        length_m: f64,
        /// Height of the POS above the ground (site h), m.
        height_m: f64,
        /// Cruise speed, m/s.
        cruise_speed_mps: f64,
        /// Acceleration and deceleration, m/s².
        accel_mps2: f64,
        /// Stop at each end before reversing, s.
        #[serde(default)]
        dwell_s: f64,
        /// Along-cable offset of tower A from the site origin, m (negative: behind).
        #[serde(default)]
        start_offset_m: f64,
        /// Pendulum sway: roll amplitude, deg.
        #[serde(default)]
        sway_roll_deg: f64,
        /// Pendulum sway: pitch amplitude, deg.
        #[serde(default)]
        sway_pitch_deg: f64,
        /// Pendulum period, s.
        #[serde(default = "d_sway_period")]
        sway_period_s: f64,
    },
    /// A helicopter orbiting a centre at constant height and speed in a coordinated turn.
    Orbit {
        /// Orbit centre north of the site origin, m.
        #[serde(default)]
        centre_north_m: f64,
        /// Orbit centre east of the site origin, m.
        #[serde(default)]
        centre_east_m: f64,
        /// Radius, m.
        radius_m: f64,
        /// Height above the site h (sea surface), m.
        height_m: f64,
        /// Ground speed, m/s.
        speed_mps: f64,
        /// Turn clockwise seen from above (else anticlockwise).
        #[serde(default = "d_true")]
        clockwise: bool,
        /// Starting bearing of the helicopter from the centre, deg.
        #[serde(default)]
        start_bearing_deg: f64,
    },
}

fn d_sway_period() -> f64 {
    4.0
}
fn d_true() -> bool {
    true
}

/// Gimbal pointing program. Gimbal azimuth turns about the mount z (down) axis, elevation about
/// the rotated y (right) axis; elevation −90° is nadir.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum GimbalProgram {
    /// Fixed axis angles.
    Fixed {
        /// Azimuth, deg.
        azimuth_deg: f64,
        /// Elevation, deg (−90 nadir).
        elevation_deg: f64,
    },
    /// Stare at a point given in the site's local frame, optionally sweeping the azimuth.
    Stare {
        /// Point north of the site origin, m.
        north_m: f64,
        /// Point east of the site origin, m.
        east_m: f64,
        /// Point height above the site h, m.
        #[serde(default)]
        up_m: f64,
        /// Triangle-wave azimuth sweep amplitude around the stare direction, deg.
        #[serde(default)]
        sweep_amplitude_deg: f64,
        /// Sweep rate, deg/s.
        #[serde(default)]
        sweep_rate_dps: f64,
    },
    /// Stare at a moving ship (`[[ships]]` id `ship`), optionally sweeping the azimuth.
    Track {
        /// The ship's id.
        ship: u32,
        /// Triangle-wave azimuth sweep amplitude around the ship's direction, deg.
        #[serde(default)]
        sweep_amplitude_deg: f64,
        /// Sweep rate, deg/s.
        #[serde(default)]
        sweep_rate_dps: f64,
    },
    /// Triangle-wave azimuth scan at a fixed elevation.
    Scan {
        /// Scan centre, deg.
        centre_azimuth_deg: f64,
        /// Half-width, deg.
        amplitude_deg: f64,
        /// Rate, deg/s.
        rate_dps: f64,
        /// Elevation, deg.
        elevation_deg: f64,
    },
}

/// Camera interior orientation and exposure timing.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Pixel pitch, µm.
    pub pixel_pitch_um: f64,
    /// Focal length, mm.
    pub focal_length_mm: f64,
    /// Principal point offset from the image centre, px (u, v).
    #[serde(default)]
    pub principal_offset_px: [f64; 2],
    /// Radial distortion k1.
    #[serde(default)]
    pub k1: f64,
    /// Radial distortion k2.
    #[serde(default)]
    pub k2: f64,
    /// Radial distortion k3.
    #[serde(default)]
    pub k3: f64,
    /// Tangential distortion p1.
    #[serde(default)]
    pub p1: f64,
    /// Tangential distortion p2.
    #[serde(default)]
    pub p2: f64,
    /// Frame rate, Hz (on the trigger board's clock).
    pub fps: f64,
    /// Exposure length, µs.
    pub exposure_us: f64,
    /// σ of the simulated image measurement noise, px.
    #[serde(default = "d_obs_sigma")]
    pub observation_sigma_px: f64,
    /// A zoom lens read back and driven over VISCA (`[camera.zoom]`, see [`crate::zoom`]);
    /// absent: the fixed lens above.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zoom: Option<crate::zoom::ZoomSpec>,
}

fn d_obs_sigma() -> f64 {
    0.5
}

/// One gimbal axis encoder.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderSpec {
    /// CANopen node id.
    pub node_id: u8,
    /// Bits per revolution.
    #[serde(default = "d_bits")]
    pub resolution_bits: u32,
    /// Reading at gimbal angle zero, deg.
    #[serde(default)]
    pub zero_offset_deg: f64,
    /// +1 counts up with the angle, −1 counts down.
    #[serde(default = "d_dir")]
    pub direction: i8,
}

fn d_bits() -> u32 {
    20
}
fn d_dir() -> i8 {
    1
}

/// Kinematic chain constants.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mounting {
    /// Gimbal rotation centre in the POS body frame (FRD), m.
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// Mount rotation body ← gimbal base, Z-Y-X Euler [roll, pitch, yaw], deg.
    #[serde(default)]
    pub mount_rotation_deg: [f64; 3],
    /// Boresight payload ← camera-axes, Z-Y-X Euler [roll, pitch, yaw], deg.
    #[serde(default)]
    pub boresight_deg: [f64; 3],
    /// Projection centre offset from the gimbal centre, payload frame, m.
    #[serde(default)]
    pub camera_offset_m: [f64; 3],
    /// Azimuth encoder.
    #[serde(default = "d_az_enc")]
    pub azimuth_encoder: EncoderSpec,
    /// Elevation encoder.
    #[serde(default = "d_el_enc")]
    pub elevation_encoder: EncoderSpec,
}

fn d_az_enc() -> EncoderSpec {
    EncoderSpec { node_id: 0x11, resolution_bits: 20, zero_offset_deg: 0.0, direction: 1 }
}
fn d_el_enc() -> EncoderSpec {
    EncoderSpec { node_id: 0x12, resolution_bits: 20, zero_offset_deg: 0.0, direction: 1 }
}

impl Default for Mounting {
    fn default() -> Self {
        Self {
            lever_arm_m: [0.0; 3],
            mount_rotation_deg: [0.0; 3],
            boresight_deg: [0.0; 3],
            camera_offset_m: [0.0; 3],
            azimuth_encoder: d_az_enc(),
            elevation_encoder: d_el_enc(),
        }
    }
}

/// The integrator's nominal (uncalibrated) mounting and camera: every key optional, a missing
/// key means the true value (from `[mounting]` / `[camera]`) is known.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Nominal {
    /// Lever arm, body FRD, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lever_arm_m: Option<[f64; 3]>,
    /// Boresight Z-Y-X Euler [roll, pitch, yaw], deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boresight_deg: Option<[f64; 3]>,
    /// Azimuth encoder reading at gimbal angle zero, deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub azimuth_zero_offset_deg: Option<f64>,
    /// Elevation encoder reading at gimbal angle zero, deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_zero_offset_deg: Option<f64>,
    /// Focal length, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focal_length_mm: Option<f64>,
    /// Principal point offset from the image centre, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub principal_offset_px: Option<[f64; 2]>,
    /// Brown–Conrady `[k1, k2, k3, p1, p2]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<[f64; 5]>,
    /// The integrator's stated 1σ tolerance of `lever_arm_m`, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lever_arm_sigma_m: Option<[f64; 3]>,
    /// Stated 1σ tolerance of `boresight_deg`, deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boresight_sigma_deg: Option<[f64; 3]>,
    /// Stated 1σ tolerance of the encoder zero offsets (azimuth, elevation), deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zero_offset_sigma_deg: Option<[f64; 2]>,
    /// Stated 1σ tolerance of `focal_length_mm`, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focal_length_sigma_mm: Option<f64>,
    /// Stated 1σ tolerance of `principal_offset_px`, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub principal_offset_sigma_px: Option<[f64; 2]>,
    /// Stated 1σ tolerance of `distortion` `[k1, k2, k3, p1, p2]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion_sigma: Option<[f64; 5]>,
}

/// Control points or targets.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ControlPoints {
    /// Explicit list in the site's local frame.
    List {
        /// The points.
        points: Vec<LocalPoint>,
    },
    /// A regular grid, rotated to `azimuth_deg`, centred at (centre_north_m, centre_east_m).
    Grid {
        /// Rows (across).
        rows: u32,
        /// Columns (along).
        cols: u32,
        /// Along-axis spacing, m.
        along_spacing_m: f64,
        /// Across-axis spacing, m.
        across_spacing_m: f64,
        /// Along axis direction, deg from north.
        #[serde(default)]
        azimuth_deg: f64,
        /// Grid centre north of origin, m.
        #[serde(default)]
        centre_north_m: f64,
        /// Grid centre east of origin, m.
        #[serde(default)]
        centre_east_m: f64,
        /// σ of random height relief added to each point, m.
        #[serde(default)]
        height_sigma_m: f64,
    },
    /// Uniform random points in a rectangle (along × across) or, with `radius_m`, a disc.
    Random {
        /// How many.
        count: u32,
        /// Along extent, m (rectangle).
        #[serde(default)]
        along_m: f64,
        /// Across extent, m (rectangle).
        #[serde(default)]
        across_m: f64,
        /// Disc radius, m (used when > 0).
        #[serde(default)]
        radius_m: f64,
        /// Along axis direction, deg from north.
        #[serde(default)]
        azimuth_deg: f64,
        /// Centre north of origin, m.
        #[serde(default)]
        centre_north_m: f64,
        /// Centre east of origin, m.
        #[serde(default)]
        centre_east_m: f64,
        /// σ of random height relief, m.
        #[serde(default)]
        height_sigma_m: f64,
    },
}

/// One point in the site's local frame.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalPoint {
    /// Identifier.
    pub id: String,
    /// North of the origin, m.
    pub north_m: f64,
    /// East of the origin, m.
    pub east_m: f64,
    /// Up from the site h, m.
    #[serde(default)]
    pub up_m: f64,
}

/// A Gauss–Markov error spec: σ and τ.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GmSpec {
    /// Steady-state 1σ.
    pub sigma: f64,
    /// Correlation time, s.
    pub tau_s: f64,
}

/// POS error model (all 1σ, first-order Gauss–Markov per axis).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PosErrors {
    /// North position, m.
    #[serde(default = "d_pos_err")]
    pub north_m: GmSpec,
    /// East position, m.
    #[serde(default = "d_pos_err")]
    pub east_m: GmSpec,
    /// Down position, m.
    #[serde(default = "d_pos_err")]
    pub down_m: GmSpec,
    /// Roll, deg.
    #[serde(default = "d_roll_err")]
    pub roll_deg: GmSpec,
    /// Pitch, deg.
    #[serde(default = "d_pitch_err")]
    pub pitch_deg: GmSpec,
    /// Heading (azimuth), deg.
    #[serde(default = "d_roll_err")]
    pub heading_deg: GmSpec,
    /// Velocity white noise per axis, m/s.
    #[serde(default = "d_vel_noise")]
    pub velocity_sigma_mps: f64,
}

fn d_pos_err() -> GmSpec {
    GmSpec { sigma: 0.02, tau_s: 60.0 }
}
fn d_roll_err() -> GmSpec {
    GmSpec { sigma: 0.015, tau_s: 100.0 }
}
fn d_pitch_err() -> GmSpec {
    GmSpec { sigma: 0.005, tau_s: 100.0 }
}
fn d_vel_noise() -> f64 {
    0.005
}

impl Default for PosErrors {
    fn default() -> Self {
        Self {
            north_m: d_pos_err(),
            east_m: d_pos_err(),
            down_m: d_pos_err(),
            roll_deg: d_roll_err(),
            pitch_deg: d_pitch_err(),
            heading_deg: d_roll_err(),
            velocity_sigma_mps: d_vel_noise(),
        }
    }
}

/// POS device model.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PosSpec {
    /// Solution rate, Hz (INSPVAX-class log per epoch).
    #[serde(default = "d_pos_rate")]
    pub rate_hz: f64,
    /// Output latency after the epoch's GPS time: minimum, ms.
    #[serde(default = "d_lat_min")]
    pub latency_min_ms: f64,
    /// Output latency: maximum, ms (uniform between).
    #[serde(default = "d_lat_max")]
    pub latency_max_ms: f64,
    /// Serial baud rate.
    #[serde(default = "d_pos_baud")]
    pub baud: u32,
    /// Solution log per epoch: `INSPVAS` (short header), `INSPVA` or `INSPVAX` (long header).
    #[serde(default = "d_sol_log")]
    pub solution_log: String,
    /// Rate of the standard-deviation log (INSSTDEVS), Hz (0 = none).
    #[serde(default = "d_one")]
    pub stdev_rate_hz: f64,
    /// Emit an event-mark log (MARK1PVA/MARK1TIME) per camera strobe.
    #[serde(default = "d_true")]
    pub event_marks: bool,
    /// Error model.
    #[serde(default)]
    pub errors: PosErrors,
}

fn d_sol_log() -> String {
    "INSPVAS".into()
}
fn d_pos_rate() -> f64 {
    200.0
}
fn d_lat_min() -> f64 {
    1.0
}
fn d_lat_max() -> f64 {
    3.0
}
fn d_pos_baud() -> u32 {
    460_800
}
fn d_one() -> f64 {
    1.0
}

impl Default for PosSpec {
    fn default() -> Self {
        Self {
            rate_hz: d_pos_rate(),
            latency_min_ms: d_lat_min(),
            latency_max_ms: d_lat_max(),
            baud: d_pos_baud(),
            solution_log: d_sol_log(),
            stdev_rate_hz: 1.0,
            event_marks: true,
            errors: PosErrors::default(),
        }
    }
}

/// GNSS receiver model.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssSpec {
    /// Fix rate, Hz (1–10).
    #[serde(default = "d_one")]
    pub rate_hz: f64,
    /// Sentences per fix, in order (GGA, RMC, ZDA, GST, GSA, GSV; GSA/GSV add a modelled sky,
    /// see `devices::gnss`).
    #[serde(default = "d_sentences")]
    pub sentences: Vec<String>,
    /// Talker id.
    #[serde(default = "d_talker")]
    pub talker: String,
    /// First byte of a fix's burst after the fix epoch: minimum, ms.
    #[serde(default = "d_gnss_dmin")]
    pub delay_min_ms: f64,
    /// Maximum, ms (uniform between).
    #[serde(default = "d_gnss_dmax")]
    pub delay_max_ms: f64,
    /// Serial baud rate.
    #[serde(default = "d_gnss_baud")]
    pub baud: u32,
    /// Antenna in the POS body frame (FRD), m.
    #[serde(default)]
    pub antenna_lever_arm_m: [f64; 3],
    /// Horizontal position error (Gauss–Markov per axis), m.
    #[serde(default = "d_gnss_h")]
    pub horizontal_error: GmSpec,
    /// Vertical position error, m.
    #[serde(default = "d_gnss_v")]
    pub vertical_error: GmSpec,
    /// PPS edge jitter σ, ns.
    #[serde(default = "d_pps_jitter")]
    pub pps_jitter_ns: f64,
    /// Satellites used.
    #[serde(default = "d_sats")]
    pub satellites: u32,
    /// HDOP reported.
    #[serde(default = "d_hdop")]
    pub hdop: f64,
}

fn d_sentences() -> Vec<String> {
    ["GGA", "RMC", "ZDA", "GST"].iter().map(|s| s.to_string()).collect()
}
fn d_talker() -> String {
    "GN".into()
}
fn d_gnss_dmin() -> f64 {
    50.0
}
fn d_gnss_dmax() -> f64 {
    300.0
}
fn d_gnss_baud() -> u32 {
    115_200
}
fn d_gnss_h() -> GmSpec {
    GmSpec { sigma: 0.015, tau_s: 30.0 }
}
fn d_gnss_v() -> GmSpec {
    GmSpec { sigma: 0.03, tau_s: 30.0 }
}
fn d_pps_jitter() -> f64 {
    20.0
}
fn d_sats() -> u32 {
    18
}
fn d_hdop() -> f64 {
    0.7
}

impl Default for GnssSpec {
    fn default() -> Self {
        toml::from_str("").expect("all GNSS fields have defaults")
    }
}

/// CAN bus, encoders and the trigger board.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanSpec {
    /// Bus bit rate, bit/s.
    #[serde(default = "d_bitrate")]
    pub bitrate: u32,
    /// SYNC rate, Hz (podsim produces SYNC in `emit`; in `run` with `sync_from_host`, the host does).
    #[serde(default = "d_pos_rate")]
    pub sync_rate_hz: f64,
    /// In `run`, answer SYNCs sent by the host instead of producing them.
    #[serde(default)]
    pub sync_from_host: bool,
    /// Encoder reply delay after SYNC: minimum, µs.
    #[serde(default = "d_reply_min")]
    pub reply_delay_min_us: f64,
    /// Maximum, µs.
    #[serde(default = "d_reply_max")]
    pub reply_delay_max_us: f64,
    /// Heartbeat period of every node, ms.
    #[serde(default = "d_hb")]
    pub heartbeat_ms: f64,
    /// Trigger board.
    #[serde(default)]
    pub trigger: TriggerSpec,
}

fn d_bitrate() -> u32 {
    1_000_000
}
fn d_reply_min() -> f64 {
    80.0
}
fn d_reply_max() -> f64 {
    250.0
}
fn d_hb() -> f64 {
    1000.0
}

impl Default for CanSpec {
    fn default() -> Self {
        toml::from_str("").expect("all CAN fields have defaults")
    }
}

/// Camera trigger board with a free-running µs clock.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerSpec {
    /// CANopen node id.
    #[serde(default = "d_trig_node")]
    pub node_id: u8,
    /// Board clock rate error, ppm (board runs fast when positive); |ppm| ≤ 50 on real boards.
    #[serde(default = "d_ppm")]
    pub clock_ppm: f64,
    /// Board clock reading at the scenario start, µs.
    #[serde(default)]
    pub clock_offset_us: f64,
    /// Trigger edge jitter σ, ns.
    #[serde(default = "d_trig_jitter")]
    pub jitter_ns: f64,
    /// Frame delay of the board's reports after the event, µs.
    #[serde(default = "d_reply_max")]
    pub report_delay_us: f64,
}

fn d_trig_node() -> u8 {
    16
}
fn d_ppm() -> f64 {
    23.0
}
fn d_trig_jitter() -> f64 {
    200.0
}

impl Default for TriggerSpec {
    fn default() -> Self {
        toml::from_str("").expect("all trigger fields have defaults")
    }
}

/// Host clock and transport endpoints.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transports {
    /// Host `CLOCK_MONOTONIC` reading at the scenario start in `emit`, ns.
    #[serde(default = "d_host0")]
    pub host_start_ns: i64,
    /// Host clock rate error vs GPS in `emit`, ppm.
    #[serde(default)]
    pub host_clock_ppm: f64,
    /// Fixed delay from a serial frame's last byte to the host's read (UART FIFO, USB), µs.
    #[serde(default = "d_rx_latency")]
    pub rx_latency_us: f64,
    /// Mean of the exponential host scheduling jitter added to each read, µs.
    #[serde(default = "d_rx_jitter")]
    pub rx_jitter_us: f64,
    /// Stable symlink path of the POS pty in `run`.
    #[serde(default = "d_pos_link")]
    pub pos_link: String,
    /// Stable symlink path of the GNSS pty in `run`.
    #[serde(default = "d_gnss_link")]
    pub gnss_link: String,
    /// Stable symlink path of the VISCA camera pty in `run` (with `[camera.zoom]`).
    #[serde(default = "d_camera_link")]
    pub camera_link: String,
    /// Serve the VISCA camera over IP on this UDP address (e.g. `127.0.0.1:52381`) instead of
    /// the pty (with `[camera.zoom]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_udp: Option<String>,
    /// Directory of the datagram CAN bus (`drivers::can::datagram`) in `run`.
    #[serde(default = "d_can_bus")]
    pub can_bus_dir: String,
    /// SocketCAN interface (e.g. `vcan0`) for `run`'s CAN traffic instead of the datagram bus;
    /// unset: the datagram bus in `can_bus_dir`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub can_iface: Option<String>,
}

fn d_rx_latency() -> f64 {
    60.0
}
fn d_rx_jitter() -> f64 {
    40.0
}
fn d_host0() -> i64 {
    1_000_000_000_000
}
fn d_pos_link() -> String {
    "/tmp/podsim/pos".into()
}
fn d_gnss_link() -> String {
    "/tmp/podsim/gnss".into()
}
fn d_camera_link() -> String {
    "/tmp/podsim/camera".into()
}
fn d_can_bus() -> String {
    "/tmp/podsim/canbus".into()
}

impl Default for Transports {
    fn default() -> Self {
        toml::from_str("").expect("all transport fields have defaults")
    }
}

/// Truth output options.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthSpec {
    /// Continuous pose sampling rate, Hz.
    #[serde(default = "d_pos_rate")]
    pub pose_rate_hz: f64,
}

impl Default for TruthSpec {
    fn default() -> Self {
        Self { pose_rate_hz: 200.0 }
    }
}

/// Which device a fault acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultTarget {
    /// The POS serial link.
    Pos,
    /// The GNSS serial link.
    Gnss,
    /// The CAN bus.
    Can,
}

/// Fault kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Flip bits at `ber` on a serial link (`device`).
    BitErrors,
    /// Drop bytes with `probability` per byte on a serial link.
    DropBytes,
    /// Insert a random byte after a byte with `probability` on a serial link.
    InsertBytes,
    /// The device stops sending for the duration; queued output then bursts out at line rate.
    Stall,
    /// The serial link disappears for the duration (output lost; the pty is replugged in `run`).
    Unplug,
    /// Every frame on a serial link (or CAN) is sent twice.
    DuplicateFrames,
    /// POS header times are offset by `jump_s` for the duration.
    PosTimeJump,
    /// GNSS has no fix and no PPS for the duration.
    GnssOutage,
    /// CAN error frames at `rate_hz`.
    CanErrorFrames,
    /// The bus goes off (nothing delivered) for the duration, announced by an error frame.
    BusOff,
    /// Encoder `node_id` stops answering SYNC and its heartbeat stops.
    EncoderSilent,
    /// Trigger pulses are missed with `probability` (no strobe, no mark, no board report).
    MissingTriggers,
    /// The trigger board reboots: for the duration it fires no exposure and sends nothing
    /// (no reports, no heartbeat); then its boot-up message, and its µs clock, frame counter
    /// and PPS counter start again from 0.
    TriggerReboot,
    /// The detector (`[detector]`) outputs nothing for the duration (no detections, no false
    /// alarms).
    DetectorSilent,
}

/// A scheduled fault: when, what, and the parameters its kind needs (see `SCENARIO.md`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// Start, s after the scenario start.
    pub at_s: f64,
    /// Length, s (0 for instantaneous faults).
    #[serde(default)]
    pub duration_s: f64,
    /// What happens.
    pub kind: FaultKind,
    /// Which link (serial-byte faults, stall, unplug, duplicate_frames).
    #[serde(default)]
    pub device: Option<FaultTarget>,
    /// Bit error rate (bit_errors).
    #[serde(default)]
    pub ber: Option<f64>,
    /// Probability (drop_bytes, insert_bytes, missing_triggers).
    #[serde(default)]
    pub probability: Option<f64>,
    /// Time offset, s (pos_time_jump).
    #[serde(default)]
    pub jump_s: Option<f64>,
    /// Rate, Hz (can_error_frames).
    #[serde(default)]
    pub rate_hz: Option<f64>,
    /// Node (encoder_silent).
    #[serde(default)]
    pub node_id: Option<u8>,
}

impl FaultSpec {
    /// A fault of `kind` over `[at_s, at_s + duration_s)` with no parameters set (add the
    /// kind's own with struct update syntax).
    pub fn new(kind: FaultKind, at_s: f64, duration_s: f64) -> Self {
        FaultSpec {
            at_s,
            duration_s,
            kind,
            device: None,
            ber: None,
            probability: None,
            jump_s: None,
            rate_hz: None,
            node_id: None,
        }
    }

    /// Parse the CLI form `kind=unplug,at_s=12,duration_s=3,device=pos` (same keys as a
    /// `[[faults]]` entry; numbers as numbers, anything else as a string).
    pub fn parse_cli(text: &str) -> Result<FaultSpec, FaultSpecError> {
        let mut items = Vec::new();
        for kv in text.split(',').filter(|p| !p.trim().is_empty()) {
            let (k, v) =
                kv.split_once('=').ok_or_else(|| FaultSpecError::NotKeyValue(kv.to_string()))?;
            let (k, v) = (k.trim(), v.trim());
            if !k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(FaultSpecError::BadKey(k.to_string()));
            }
            let value = if v.parse::<f64>().is_ok() { v.to_string() } else { format!("{v:?}") };
            items.push(format!("{k} = {value}"));
        }
        let f: FaultSpec =
            toml::from_str(&items.join("\n")).map_err(|e| FaultSpecError::Parse(Box::new(e)))?;
        f.check()?;
        Ok(f)
    }

    /// Check that the parameters the kind needs are present and in range.
    pub fn check(&self) -> Result<(), FaultSpecError> {
        use FaultKind::*;
        let need_dev = matches!(
            self.kind,
            BitErrors | DropBytes | InsertBytes | Stall | Unplug | DuplicateFrames
        );
        if need_dev && self.device.is_none() {
            return Err(FaultSpecError::NeedsDevice(self.kind));
        }
        if matches!(self.kind, BitErrors | DropBytes | InsertBytes | Stall | Unplug)
            && self.device == Some(FaultTarget::Can)
        {
            return Err(FaultSpecError::SerialOnly(self.kind));
        }
        let prob = |p: Option<f64>, what: &'static str| match p {
            Some(p) if (0.0..=1.0).contains(&p) => Ok(()),
            _ => Err(FaultSpecError::NeedsProbability { kind: self.kind, what }),
        };
        match self.kind {
            BitErrors => prob(self.ber, "ber"),
            DropBytes | InsertBytes | MissingTriggers => prob(self.probability, "probability"),
            PosTimeJump => self.jump_s.map(|_| ()).ok_or(FaultSpecError::NeedsJump),
            CanErrorFrames => match self.rate_hz {
                Some(r) if r > 0.0 => Ok(()),
                _ => Err(FaultSpecError::NeedsRate),
            },
            EncoderSilent => self.node_id.map(|_| ()).ok_or(FaultSpecError::NeedsNode),
            _ => Ok(()),
        }
    }

    /// Whether the fault is active at `t_s` (s after start): `[at_s, at_s + duration_s)`.
    pub fn active_at(&self, t_s: f64) -> bool {
        t_s >= self.at_s && t_s < self.at_s + self.duration_s
    }
}

/// Strictly positive (NaN is not).
fn positive(x: f64) -> bool {
    x > 0.0
}

impl Scenario {
    /// Parse a scenario from TOML text.
    pub fn from_toml(name: &str, text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text)
            .map_err(|e| ScenarioError::Parse { name: name.into(), source: Box::new(e) })?;
        s.validate(name)?;
        Ok(s)
    }

    /// Load a built-in scenario by name or a scenario file by path.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            return Self::from_toml(name_or_path, text);
        }
        let text = std::fs::read_to_string(name_or_path).map_err(|e| ScenarioError::NotFound {
            name: name_or_path.into(),
            builtins: BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
            source: e,
        })?;
        Self::from_toml(name_or_path, &text)
    }

    /// Range checks serde cannot express.
    pub fn validate(&self, name: &str) -> Result<(), ScenarioError> {
        let bad = |what: String| Err(ScenarioError::Invalid { name: name.into(), what });
        if crate::gps_time::parse_utc_to_gps_ns(&self.start_utc, self.leap_seconds).is_none() {
            return bad(format!("start_utc {:?} is not YYYY-MM-DDTHH:MM:SS", self.start_utc));
        }
        let c = &self.camera;
        if c.width_px == 0
            || c.height_px == 0
            || !positive(c.pixel_pitch_um)
            || !positive(c.focal_length_mm)
        {
            return bad(
                "camera: width_px, height_px, pixel_pitch_um and focal_length_mm must be > 0"
                    .into(),
            );
        }
        if let Some(f) = self.nominal.as_ref().and_then(|n| n.focal_length_mm)
            && !positive(f)
        {
            return bad("nominal: focal_length_mm must be > 0".into());
        }
        if c.observation_sigma_px < 0.0 || c.exposure_us < 0.0 {
            return bad("camera: observation_sigma_px and exposure_us must be ≥ 0".into());
        }
        match &self.trajectory {
            Trajectory::CableShuttle {
                length_m,
                cruise_speed_mps,
                accel_mps2,
                sway_period_s,
                dwell_s,
                ..
            } => {
                if !(*length_m > 0.0
                    && *cruise_speed_mps > 0.0
                    && *accel_mps2 > 0.0
                    && *sway_period_s > 0.0)
                    || *dwell_s < 0.0
                {
                    return bad("trajectory: length_m, cruise_speed_mps, accel_mps2, sway_period_s must be > 0, dwell_s ≥ 0".into());
                }
            }
            Trajectory::Orbit { radius_m, speed_mps, .. } => {
                if !(positive(*radius_m) && positive(*speed_mps)) {
                    return bad("trajectory: radius_m and speed_mps must be > 0".into());
                }
            }
        }
        for (name, g) in [
            ("north_m", self.pos.errors.north_m),
            ("east_m", self.pos.errors.east_m),
            ("down_m", self.pos.errors.down_m),
            ("roll_deg", self.pos.errors.roll_deg),
            ("pitch_deg", self.pos.errors.pitch_deg),
            ("heading_deg", self.pos.errors.heading_deg),
            ("gnss horizontal_error", self.gnss.horizontal_error),
            ("gnss vertical_error", self.gnss.vertical_error),
        ] {
            if g.sigma < 0.0 || !positive(g.tau_s) {
                return bad(format!("{name}: sigma must be ≥ 0 and tau_s > 0"));
            }
        }
        if !(self.camera.fps > 0.0 && self.camera.fps <= 1000.0) {
            return bad(format!("camera.fps {} must be in (0, 1000]", self.camera.fps));
        }
        if self.camera.exposure_us * 1e-6 * self.camera.fps >= 1.0 {
            return bad("camera.exposure_us is longer than the frame period".into());
        }
        if let Some(z) = &self.camera.zoom
            && let Err(e) = z.check()
        {
            return bad(e.to_string());
        }
        // Beyond a real SPAN's output rates (an IMU's, at most a few hundred Hz): the upper
        // end is for load tests (the soak benchmark runs 10× the nominal 200 Hz).
        if !(self.pos.rate_hz > 0.0 && self.pos.rate_hz <= 2000.0) {
            return bad(format!("pos.rate_hz {} must be in (0, 2000]", self.pos.rate_hz));
        }
        if self.pos.latency_min_ms > self.pos.latency_max_ms || self.pos.latency_min_ms < 0.0 {
            return bad("pos.latency_min_ms must be ≥ 0 and ≤ pos.latency_max_ms".into());
        }
        if !["INSPVAS", "INSPVA", "INSPVAX"].contains(&self.pos.solution_log.as_str()) {
            return bad(format!(
                "pos.solution_log {:?} is not one of INSPVAS INSPVA INSPVAX",
                self.pos.solution_log
            ));
        }
        if !(self.gnss.rate_hz >= 1.0 && self.gnss.rate_hz <= 10.0) {
            return bad(format!("gnss.rate_hz {} must be in [1, 10]", self.gnss.rate_hz));
        }
        if self.gnss.delay_min_ms > self.gnss.delay_max_ms || self.gnss.delay_min_ms < 0.0 {
            return bad("gnss.delay_min_ms must be ≥ 0 and ≤ gnss.delay_max_ms".into());
        }
        for s in &self.gnss.sentences {
            if !["GGA", "RMC", "ZDA", "GST", "GSA", "GSV"].contains(&s.as_str()) {
                return bad(format!("gnss.sentences: {s:?} is not one of GGA RMC ZDA GST GSA GSV"));
            }
        }
        for (axis, e) in [
            ("azimuth", &self.mounting.azimuth_encoder),
            ("elevation", &self.mounting.elevation_encoder),
        ] {
            if !(1..=32).contains(&e.resolution_bits) {
                return bad(format!("mounting.{axis}_encoder.resolution_bits must be in 1..=32"));
            }
            if e.direction != 1 && e.direction != -1 {
                return bad(format!("mounting.{axis}_encoder.direction must be 1 or -1"));
            }
        }
        if self.pos.baud == 0 || self.gnss.baud == 0 || self.can.bitrate == 0 {
            return bad("baud and bitrate must be > 0".into());
        }
        if self.truth.pose_rate_hz <= 0.0 {
            return bad("truth.pose_rate_hz must be > 0".into());
        }
        if let Err(what) = self.validate_ships() {
            return bad(what);
        }
        for (i, f) in self.faults.iter().enumerate() {
            if f.at_s < 0.0 || f.duration_s < 0.0 {
                return bad(format!("faults[{i}]: at_s and duration_s must be ≥ 0"));
            }
            if let Err(e) = f.check() {
                return bad(format!("faults[{i}]: {e}"));
            }
        }
        Ok(())
    }

    /// Range checks of `[[ships]]`, `[detector]` and the gimbal's tracked ship.
    fn validate_ships(&self) -> Result<(), String> {
        let finite = |x: f64| x.is_finite();
        for (i, s) in self.ships.iter().enumerate() {
            if self.ships[..i].iter().any(|o| o.id == s.id) {
                return Err(format!("ships[{i}]: id {} is used twice", s.id));
            }
            let ok = [s.north_m, s.east_m, s.course_deg, s.speed_mps].into_iter().all(finite);
            if !(ok && s.speed_mps >= 0.0) {
                return Err(format!(
                    "ships[{i}] (id {}): north_m, east_m, course_deg must be finite and speed_mps ≥ 0",
                    s.id
                ));
            }
            let mut ms = s.manoeuvre.clone();
            ms.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
            let mut speed = s.speed_mps;
            let mut end = 0.0;
            for m in &ms {
                let ok = [m.start_s, m.duration_s, m.turn_rate_dps, m.accel_mps2]
                    .into_iter()
                    .all(finite);
                if !(ok && m.start_s >= 0.0 && positive(m.duration_s)) {
                    return Err(format!(
                        "ships[{i}] (id {}): a manoeuvre needs start_s ≥ 0, duration_s > 0 and finite turn_rate_dps, accel_mps2",
                        s.id
                    ));
                }
                if m.start_s < end {
                    return Err(format!(
                        "ships[{i}] (id {}): the manoeuvre at start_s = {} overlaps the one before (ends at {end} s)",
                        s.id, m.start_s
                    ));
                }
                speed += m.accel_mps2 * m.duration_s;
                if speed < 0.0 {
                    return Err(format!(
                        "ships[{i}] (id {}): the manoeuvre at start_s = {} makes the speed negative ({speed:.3} m/s)",
                        s.id, m.start_s
                    ));
                }
                end = m.start_s + m.duration_s;
            }
        }
        if let GimbalProgram::Track { ship, .. } = self.gimbal
            && !self.ships.iter().any(|s| s.id == ship)
        {
            return Err(format!("gimbal: track ship = {ship} is not a [[ships]] id"));
        }
        if let Some(d) = &self.detector {
            if !(d.sigma_px >= 0.0 && finite(d.sigma_px)) {
                return Err("detector.sigma_px must be ≥ 0".into());
            }
            for (k, p) in [("p_detect", d.p_detect), ("id_switch_prob", d.id_switch_prob)] {
                if !(0.0..=1.0).contains(&p) {
                    return Err(format!("detector.{k} must be in [0, 1]"));
                }
            }
            if !(0.0..=1000.0).contains(&d.false_alarms_per_frame) {
                return Err("detector.false_alarms_per_frame must be in [0, 1000]".into());
            }
            let ok = finite(d.latency_ms) && finite(d.latency_jitter_ms);
            if !(ok && d.latency_ms >= 0.0 && d.latency_jitter_ms >= 0.0) {
                return Err("detector.latency_ms and latency_jitter_ms must be ≥ 0".into());
            }
            if let Some(u) = &d.udp
                && u.rsplit_once(':').is_none_or(|(h, p)| h.is_empty() || p.parse::<u16>().is_err())
            {
                return Err(format!("detector.udp {u:?} is not HOST:PORT"));
            }
        }
        Ok(())
    }

    /// GPS time of the scenario start, ns.
    pub fn start_gps_ns(&self) -> i64 {
        crate::gps_time::parse_utc_to_gps_ns(&self.start_utc, self.leap_seconds).expect("validated")
    }
}

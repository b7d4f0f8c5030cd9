//! The global parameter vector: layout, names, units and conversion to and from the georef
//! configs.
//!
//! Layout (internal units): 0–2 boresight roll/pitch/yaw (rad), 3–5 lever arm x/y/z (m),
//! 6–7 encoder zero offsets azimuth/elevation (rad), 8 focal length (px), 9–10 principal point
//! offset x0/y0 (px), 11–15 k1 k2 k3 p1 p2; then per drift group 6 constants (north, east,
//! down m; rotation about body x, y, z rad) and 6 rates (per second); then, for a calibration
//! across zoom steps ([`crate::zoom`]), one interior block of [`N_INTERIOR`] (f, x0, y0, k1 k2
//! k3 p1 p2) per zoom step after the first (the first step's interior is 8–15).

use georef::camera::{BrownConrady, CameraConfig, CameraModel};
use georef::chain::ChainConfig;

use crate::error::CalibError;
use crate::model::{DriftTerms, FreeParams};

/// Number of chain + camera parameters.
pub const N_SYSTEM: usize = 16;
/// Parameters per drift group (6 constants + 6 rates).
pub const N_DRIFT: usize = 12;
/// Index of the first chain parameter that enters the kinematic chain (all of 0–7 do).
pub const N_CHAIN: usize = 8;
/// Index of the focal length.
pub const I_FOCAL: usize = 8;
/// Parameters of one interior orientation (f, x0, y0, k1, k2, k3, p1, p2).
pub const N_INTERIOR: usize = 8;

/// Full-vector index of interior parameter `k` (0 = f … 7 = p2) of interior block `step`, with
/// `n_drift_groups` drift groups: block 0 is the system's (8–15), block `s > 0` follows the
/// drift groups.
pub fn interior_index(n_drift_groups: usize, step: usize, k: usize) -> usize {
    if step == 0 {
        I_FOCAL + k
    } else {
        N_SYSTEM + N_DRIFT * n_drift_groups + N_INTERIOR * (step - 1) + k
    }
}

/// Name and report unit of full parameter `i` when interior blocks for the zoom positions
/// `steps` exist (empty: one interior, [`name_and_unit`]): an interior parameter is named
/// `focal_length@0x2000` after its block's zoom position.
pub fn name_and_unit_steps(
    i: usize,
    n_drift_groups: usize,
    steps: &[u16],
) -> (String, &'static str) {
    if steps.is_empty() {
        return name_and_unit(i);
    }
    let base = N_SYSTEM + N_DRIFT * n_drift_groups;
    let (step, k) = if (I_FOCAL..N_SYSTEM).contains(&i) {
        (0, i - I_FOCAL)
    } else if i >= base {
        (1 + (i - base) / N_INTERIOR, (i - base) % N_INTERIOR)
    } else {
        return name_and_unit(i);
    };
    let (n, u) = SYSTEM_NAMES[I_FOCAL + k];
    let pos = steps.get(step).copied().unwrap_or(u16::MAX);
    (format!("{n}@{pos:#06x}"), u)
}

/// The parameter name without a zoom step's `@0xPPPP` suffix.
pub fn base_name(name: &str) -> &str {
    name.split('@').next().unwrap_or(name)
}

const SYSTEM_NAMES: [(&str, &str); N_SYSTEM] = [
    ("boresight_roll", "deg"),
    ("boresight_pitch", "deg"),
    ("boresight_yaw", "deg"),
    ("lever_arm_x", "m"),
    ("lever_arm_y", "m"),
    ("lever_arm_z", "m"),
    ("azimuth_zero_offset", "deg"),
    ("elevation_zero_offset", "deg"),
    ("focal_length", "px"),
    ("principal_point_x0", "px"),
    ("principal_point_y0", "px"),
    ("k1", "1"),
    ("k2", "1"),
    ("k3", "1"),
    ("p1", "1"),
    ("p2", "1"),
];

const DRIFT_NAMES: [(&str, &str); N_DRIFT] = [
    ("drift_north", "m"),
    ("drift_east", "m"),
    ("drift_down", "m"),
    ("drift_rot_x", "deg"),
    ("drift_rot_y", "deg"),
    ("drift_rot_z", "deg"),
    ("drift_rate_north", "m/s"),
    ("drift_rate_east", "m/s"),
    ("drift_rate_down", "m/s"),
    ("drift_rate_rot_x", "deg/s"),
    ("drift_rate_rot_y", "deg/s"),
    ("drift_rate_rot_z", "deg/s"),
];

/// Name and report unit of full parameter `i` (`group` names the drift group).
pub fn name_and_unit(i: usize) -> (String, &'static str) {
    if i < N_SYSTEM {
        let (n, u) = SYSTEM_NAMES[i];
        (n.to_string(), u)
    } else {
        let g = (i - N_SYSTEM) / N_DRIFT;
        let (n, u) = DRIFT_NAMES[(i - N_SYSTEM) % N_DRIFT];
        (format!("{n}[{g}]"), u)
    }
}

/// Factor from internal units to report units for full parameter `i` (rad → deg where named so).
pub fn report_scale(i: usize) -> f64 {
    let (_, unit) = name_and_unit(i);
    if unit.starts_with("deg") { 180.0 / std::f64::consts::PI } else { 1.0 }
}

/// Full parameter vector from the configs (drift all zero).
pub fn full_from_configs(
    chain: &ChainConfig,
    camera: &CameraConfig,
    n_groups: usize,
) -> Result<Vec<f64>, CalibError> {
    let cam = CameraModel::from_config(camera).map_err(CalibError::Camera)?;
    let mut v = vec![0.0; N_SYSTEM + N_DRIFT * n_groups];
    for k in 0..3 {
        v[k] = chain.boresight_rpy_deg[k].to_radians();
        v[3 + k] = chain.lever_arm_m[k];
    }
    v[6] = chain.gimbal.azimuth_zero_offset_deg.to_radians();
    v[7] = chain.gimbal.elevation_zero_offset_deg.to_radians();
    v[I_FOCAL] = cam.focal_length_px;
    v[9] = camera.principal_point_offset_px[0];
    v[10] = camera.principal_point_offset_px[1];
    let d = cam.distortion;
    v[11..16].copy_from_slice(&[d.k1, d.k2, d.k3, d.p1, d.p2]);
    Ok(v)
}

/// The interior block (f px, x0, y0, k1, k2, k3, p1, p2) of a camera config.
pub fn interior_of(camera: &CameraConfig) -> Result<[f64; N_INTERIOR], CalibError> {
    let cam = CameraModel::from_config(camera).map_err(CalibError::Camera)?;
    let d = cam.distortion;
    let p = camera.principal_point_offset_px;
    Ok([cam.focal_length_px, p[0], p[1], d.k1, d.k2, d.k3, d.p1, d.p2])
}

/// Chain config with the chain parameters of `v` (other fields from `base`).
pub fn chain_with(base: &ChainConfig, v: &[f64]) -> ChainConfig {
    let mut c = base.clone();
    for k in 0..3 {
        c.boresight_rpy_deg[k] = v[k].to_degrees();
        c.lever_arm_m[k] = v[3 + k];
    }
    c.gimbal.azimuth_zero_offset_deg = v[6].to_degrees();
    c.gimbal.elevation_zero_offset_deg = v[7].to_degrees();
    c
}

/// Camera config with the camera parameters of `v`; keeps `base`'s style (mm + pitch or px).
pub fn camera_with(base: &CameraConfig, v: &[f64]) -> CameraConfig {
    let mut c = base.clone();
    match (base.focal_length_mm, base.pixel_pitch_um) {
        (Some(_), Some(pitch)) => c.focal_length_mm = Some(v[I_FOCAL] * pitch / 1000.0),
        _ => c.focal_length_px = Some(v[I_FOCAL]),
    }
    c.principal_point_offset_px = [v[9], v[10]];
    c.distortion = BrownConrady { k1: v[11], k2: v[12], k3: v[13], p1: v[14], p2: v[15] };
    c
}

/// Pinhole + distortion values used by the projection (principal point in pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length (px).
    pub f_px: f64,
    /// Principal point u (px).
    pub cx_px: f64,
    /// Principal point v (px).
    pub cy_px: f64,
    /// k1, k2, k3, p1, p2.
    pub dist: [f64; 5],
}

impl Intrinsics {
    /// From the full vector and the image size.
    pub fn from_full(v: &[f64], width_px: u32, height_px: u32) -> Self {
        Self::from_interior(&v[I_FOCAL..N_SYSTEM], width_px, height_px)
    }

    /// From an interior block (f px, x0, y0, k1, k2, k3, p1, p2) and the image size.
    pub fn from_interior(v: &[f64], width_px: u32, height_px: u32) -> Self {
        Self {
            f_px: v[0],
            cx_px: (f64::from(width_px) - 1.0) / 2.0 + v[1],
            cy_px: (f64::from(height_px) - 1.0) / 2.0 + v[2],
            dist: [v[3], v[4], v[5], v[6], v[7]],
        }
    }
}

/// Which entries of the full vector are free.
pub fn free_mask(free: &FreeParams, terms: DriftTerms, n_groups: usize) -> Vec<bool> {
    let mut m = vec![false; N_SYSTEM + N_DRIFT * n_groups];
    m[0..3].copy_from_slice(&free.boresight);
    m[3..6].copy_from_slice(&free.lever_arm);
    m[6..8].copy_from_slice(&free.encoder_zero);
    m[8] = free.focal_length;
    m[9] = free.principal_point;
    m[10] = free.principal_point;
    m[11..16].copy_from_slice(&free.distortion);
    for g in 0..n_groups {
        let o = N_SYSTEM + N_DRIFT * g;
        for k in 0..6 {
            m[o + k] = terms.constant();
            m[o + 6 + k] = terms.linear();
        }
    }
    m
}

/// The σ of `prior` in the adjustment's internal units (rad, m, px, 1), in the layout of the
/// system parameters (indices 0–15).
pub fn prior_internal(prior: &crate::model::PriorSigmas) -> [f64; N_SYSTEM] {
    let b = prior.boresight_rpy_deg.map(f64::to_radians);
    let z = prior.zero_offset_deg.map(f64::to_radians);
    let l = prior.lever_arm_m;
    let p = prior.principal_point_offset_px;
    let d = prior.distortion;
    [
        b[0],
        b[1],
        b[2],
        l[0],
        l[1],
        l[2],
        z[0],
        z[1],
        prior.focal_length_px,
        p[0],
        p[1],
        d[0],
        d[1],
        d[2],
        d[3],
        d[4],
    ]
}

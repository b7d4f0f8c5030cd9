//! Synthetic tower-crane-like data built with an independent forward model: georef's kinematic
//! chain and georef's camera model (`CameraModel::cam_point_to_pixel`), not the adjustment's
//! own projection code. Truth is known, errors are injected with known statistics.
#![allow(dead_code)]

use calib::{CalibInputs, ExposureInput, GroundPoint, ImageObservation, PointRole};
use georef::Ellipsoid;
use georef::attitude::{body_to_local, ecef_from_enu};
use georef::camera::{BrownConrady, CameraConfig, CameraModel};
use georef::chain::{ChainConfig, GimbalAngles, GimbalConfig, KinematicChain, PosPose};
use georef::intersect::geodetic_to_ecef;
use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// Site of the tower-crane scenario.
pub(crate) const LAT_DEG: f64 = 30.5283;
pub(crate) const LON_DEG: f64 = 114.3572;
pub(crate) const GROUND_H_M: f64 = 50.0;
pub(crate) const CABLE_AZ_DEG: f64 = 30.0;

/// Scene settings.
#[derive(Debug, Clone)]
pub(crate) struct Scene {
    pub seed: u64,
    /// Gimbal (az, el) per strip, degrees (true axis angles).
    pub strips: Vec<(f64, f64)>,
    pub exposures_per_strip: usize,
    pub pixel_sigma_px: f64,
    pub pos_sigma_m: f64,
    pub att_sigma_deg: [f64; 3],
    pub cp_sigma_m: f64,
    /// Every `control_every`-th point (staggered over the rows) is a control point, the others check points
    /// (1 = all control).
    pub control_every: usize,
    /// Injected drift per strip (missing = none): constants (N, E, D m; x, y, z rad) and rates per second.
    pub drift: Vec<([f64; 6], [f64; 6])>,
    /// The drift's time reference: the flight's mid time (true) or each strip's (false).
    pub drift_per_flight: bool,
    /// Blunders: (observation index, du px, dv px).
    pub blunders: Vec<(usize, f64, f64)>,
    /// POS error correlation time per component (N, E, D, body x, y, z; s): the POS noise is a
    /// first-order Gauss–Markov process (steady-state σ = the POS σ above) running through the
    /// whole flight, strip gaps included; `None` = white.
    pub pos_tau_s: Option<[f64; 6]>,
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            seed: 1,
            strips: vec![(0.0, -90.0), (0.0, -75.0), (180.0, -75.0), (90.0, -78.0), (-90.0, -78.0)],
            exposures_per_strip: 24,
            pixel_sigma_px: 0.5,
            pos_sigma_m: 0.02,
            att_sigma_deg: [0.015, 0.005, 0.015],
            cp_sigma_m: 0.005,
            control_every: 3,
            drift: Vec::new(),
            drift_per_flight: false,
            blunders: Vec::new(),
            pos_tau_s: None,
        }
    }
}

/// True system.
pub(crate) fn true_chain() -> ChainConfig {
    ChainConfig {
        lever_arm_m: [0.05, 0.0, 0.25],
        boresight_rpy_deg: [0.1, -0.1, 0.1],
        gimbal: GimbalConfig { azimuth_zero_offset_deg: 0.2, elevation_zero_offset_deg: -0.15 },
        ..Default::default()
    }
}

pub(crate) fn true_camera() -> CameraConfig {
    CameraConfig {
        image_width_px: 1920,
        image_height_px: 1080,
        pixel_pitch_um: Some(5.5),
        focal_length_mm: Some(17.0),
        focal_length_px: None,
        principal_point_offset_px: [3.2, -2.1],
        distortion: BrownConrady { k1: -0.021, k2: 0.0048, k3: 0.0, p1: 1.2e-5, p2: -2.0e-5 },
        sigma: Default::default(),
    }
}

/// Nominal (uncalibrated) system: boresight 0, lever arm off by 5 cm per axis, encoder offsets
/// 0, focal length +0.3 %, no distortion, principal point at the centre.
/// The elevation zero offset is known (it cannot be separated from the boresight pitch).
pub(crate) fn nominal_chain() -> ChainConfig {
    ChainConfig {
        lever_arm_m: [0.0, 0.05, 0.20],
        gimbal: GimbalConfig { azimuth_zero_offset_deg: 0.0, ..true_chain().gimbal },
        ..Default::default()
    }
}

pub(crate) fn nominal_camera() -> CameraConfig {
    CameraConfig {
        focal_length_mm: Some(17.0 * 1.003),
        principal_point_offset_px: [0.0, 0.0],
        distortion: BrownConrady::default(),
        ..true_camera()
    }
}

/// Truth values in the report units of calib's parameter names.
pub(crate) fn truth_value(name: &str) -> Option<f64> {
    let c = true_chain();
    let cam = true_camera();
    let f_px = 17.0 * 1000.0 / 5.5;
    Some(match name {
        "boresight_roll" => c.boresight_rpy_deg[0],
        "boresight_pitch" => c.boresight_rpy_deg[1],
        "boresight_yaw" => c.boresight_rpy_deg[2],
        "lever_arm_x" => c.lever_arm_m[0],
        "lever_arm_y" => c.lever_arm_m[1],
        "lever_arm_z" => c.lever_arm_m[2],
        "azimuth_zero_offset" => c.gimbal.azimuth_zero_offset_deg,
        "elevation_zero_offset" => c.gimbal.elevation_zero_offset_deg,
        "focal_length" => f_px,
        "principal_point_x0" => cam.principal_point_offset_px[0],
        "principal_point_y0" => cam.principal_point_offset_px[1],
        "k1" => cam.distortion.k1,
        "k2" => cam.distortion.k2,
        "k3" => cam.distortion.k3,
        "p1" => cam.distortion.p1,
        "p2" => cam.distortion.p2,
        _ => return None,
    })
}

/// Ground points: 3 rows × 33 columns (8 m across, 2 m along the cable), heights ±5 cm.
fn points(rng: &mut StdRng, scene: &Scene) -> (Vec<GroundPoint>, Vec<Vector3<f64>>) {
    let ell = Ellipsoid::WGS84;
    let (lat, lon) = (LAT_DEG.to_radians(), LON_DEG.to_radians());
    let origin = geodetic_to_ecef(&ell, lat, lon, GROUND_H_M);
    let r = ecef_from_enu(lat, lon);
    let az = CABLE_AZ_DEG.to_radians();
    let along = Vector3::new(az.sin(), az.cos(), 0.0);
    let across = Vector3::new(az.cos(), -az.sin(), 0.0);
    let hn = Normal::new(0.0, 0.05).unwrap();
    let sn = Normal::new(0.0, scene.cp_sigma_m).unwrap();
    let mut out = Vec::new();
    let mut truth = Vec::new();
    let mut k = 0;
    for col in 0..33 {
        for row in 0..3 {
            let enu = along * ((col as f64 - 16.0) * 2.0)
                + across * ((row as f64 - 1.0) * 8.0)
                + Vector3::new(0.0, 0.0, hn.sample(rng));
            let x = origin + r * enu;
            // Control points spread over all three rows (every `control_every`-th along each row).
            let control = (col + row) % scene.control_every == 0;
            let noise = r * Vector3::new(sn.sample(rng), sn.sample(rng), sn.sample(rng));
            out.push(GroundPoint {
                id: format!("CP{:03}", k + 1),
                ecef_m: if control { x + noise } else { x },
                sigma_enu_m: [scene.cp_sigma_m; 3],
                role: if control { PointRole::Control } else { PointRole::Check },
            });
            truth.push(x);
            k += 1;
        }
    }
    (out, truth)
}

/// Generated data: inputs for calib, plus the truth.
pub(crate) struct Data {
    pub inputs: CalibInputs,
    pub true_pos: Vec<PosPose>,
}

pub(crate) fn generate(scene: &Scene) -> Data {
    let mut rng = StdRng::seed_from_u64(scene.seed);
    let ell = Ellipsoid::WGS84;
    let (points, truth) = points(&mut rng, scene);
    let (lat, lon) = (LAT_DEG.to_radians(), LON_DEG.to_radians());
    let r_enu = ecef_from_enu(lat, lon);
    let origin = geodetic_to_ecef(&ell, lat, lon, GROUND_H_M + 40.0);
    let az = CABLE_AZ_DEG.to_radians();
    let along = Vector3::new(az.sin(), az.cos(), 0.0);
    let chain = KinematicChain::from_config(&true_chain()).unwrap();
    let cam = CameraModel::from_config(&true_camera()).unwrap();
    let pn = Normal::new(0.0, scene.pos_sigma_m).unwrap();
    let an: Vec<Normal<f64>> =
        scene.att_sigma_deg.iter().map(|s| Normal::new(0.0, s.to_radians()).unwrap()).collect();
    let un = Normal::new(0.0, scene.pixel_sigma_px).unwrap();
    let t0: i64 = 1_462_415_418_000_000_000;
    let mut exposures = Vec::new();
    let mut observations = Vec::new();
    let mut true_pos = Vec::new();
    let zeros = true_chain().gimbal;
    let mut id = 0u64;
    let n_e = scene.exposures_per_strip as f64;
    let t_first = t0 + (40e9 * 0.5 / n_e) as i64;
    let t_last =
        t0 + (scene.strips.len() as i64 - 1) * 60_000_000_000 + (40e9 * (n_e - 0.5) / n_e) as i64;
    let flight_mid = t_first + (t_last - t_first) / 2;
    // Gauss–Markov state of the POS noise: (time ns, value per component).
    let mut gm_last: Option<(i64, [f64; 6])> = None;
    let mut gm = [0.0; 6];
    for (s, &(gaz, gel)) in scene.strips.iter().enumerate() {
        let n = scene.exposures_per_strip;
        let strip_t0 = t0 + s as i64 * 60_000_000_000;
        let strip_dur_ns: i64 = 40_000_000_000;
        let (c, rate) = scene.drift.get(s).copied().unwrap_or(([0.0; 6], [0.0; 6]));
        let strip_mid = if scene.drift_per_flight {
            flight_mid
        } else {
            let first = strip_t0 + (strip_dur_ns as f64 * 0.5 / n_e) as i64;
            let last = strip_t0 + (strip_dur_ns as f64 * (n_e - 0.5) / n_e) as i64;
            first + (last - first) / 2
        };
        for k in 0..n {
            let frac = (k as f64 + 0.5) / n as f64;
            let frac = if s % 2 == 0 { frac } else { 1.0 - frac };
            let t = strip_t0 + (strip_dur_ns as f64 * (k as f64 + 0.5) / n as f64) as i64;
            let pos_enu = along * (-30.0 + 60.0 * frac);
            let p = origin + r_enu * pos_enu;
            let (plat, plon, _) = georef::intersect::ecef_to_geodetic(&ell, &p);
            let ts = (t - t0) as f64 * 1e-9;
            let roll = 0.3f64.to_radians() * (ts * std::f64::consts::TAU / 4.0).sin();
            let pitch = 0.2f64.to_radians() * (ts * std::f64::consts::TAU / 4.0).cos();
            let q = body_to_local(roll, pitch, az);
            let truth_pose = PosPose::from_ecef(&ell, p, q);
            // Reported gimbal = true axis angle + zero offset.
            let gimbal = GimbalAngles {
                azimuth_rad: (gaz + zeros.azimuth_zero_offset_deg).to_radians(),
                elevation_rad: (gel + zeros.elevation_zero_offset_deg).to_radians(),
            };
            let pose = chain.camera_pose(&truth_pose, &gimbal);
            for (j, x) in truth.iter().enumerate() {
                let pc = pose.ecef_from_cam.inverse() * (x - pose.position_ecef_m);
                let Some(uv) = cam.cam_point_to_pixel(&pc) else { continue };
                if !cam.contains(uv[0], uv[1]) {
                    continue;
                }
                observations.push(ImageObservation {
                    exposure: id,
                    point_id: points[j].id.clone(),
                    u_px: uv[0] + un.sample(&mut rng),
                    v_px: uv[1] + un.sample(&mut rng),
                    sigma_px: scene.pixel_sigma_px,
                });
            }
            // Reported POS = truth + drift + white noise (position along NED, attitude as a
            // rotation about the body axes).
            let dt = (t - strip_mid) as f64 * 1e-9;
            let err: [f64; 6] = std::array::from_fn(|i| {
                let w = if i < 3 { pn.sample(&mut rng) } else { an[i - 3].sample(&mut rng) };
                let noise = match (scene.pos_tau_s, gm_last) {
                    // Exact discretisation: x_k = φ x_{k−1} + √(1 − φ²) w, w ~ N(0, σ²).
                    (Some(tau), Some((t_prev, x_prev))) => {
                        let phi = (-((t - t_prev) as f64 * 1e-9) / tau[i]).exp();
                        phi * x_prev[i] + (1.0 - phi * phi).sqrt() * w
                    }
                    _ => w, // white, or the stationary first sample
                };
                gm[i] = noise;
                c[i] + rate[i] * dt + noise
            });
            gm_last = Some((t, gm));
            let rep = PosPose {
                position_ecef_m: p + truth_pose.ecef_from_ned()
                    * Vector3::new(err[0], err[1], err[2]),
                ned_from_body: q * UnitQuaternion::from_scaled_axis(Vector3::new(
                    err[3], err[4], err[5],
                )),
                ..truth_pose
            };
            exposures.push(ExposureInput {
                id,
                mid_gps_ns: t,
                strip: s as u32,
                pos: PosPose { lat_rad: plat, lon_rad: plon, ..rep },
                pos_sigma_ned_m: [scene.pos_sigma_m; 3],
                att_sigma_body_rad: scene.att_sigma_deg.map(f64::to_radians),
                gimbal,
            });
            true_pos.push(truth_pose);
            id += 1;
        }
    }
    for &(i, du, dv) in &scene.blunders {
        observations[i].u_px += du;
        observations[i].v_px += dv;
    }
    let _ = rng.random::<u8>();
    Data {
        inputs: CalibInputs {
            chain: nominal_chain(),
            camera: nominal_camera(),
            exposures,
            points,
            observations,
        },
        true_pos,
    }
}

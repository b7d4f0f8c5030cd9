//! Check-point evaluation: direct georeferencing of the check points with a calibrated system
//! and the residual table in the paper's Table 1 layout.
//!
//! For every check point, each observed pixel becomes a ray from the camera pose computed from
//! the *reported* POS pose (minus the estimated drift, when given) through the calibrated chain
//! and camera; all rays of the point are intersected by least squares (the point minimising the
//! sum of squared perpendicular distances, each ray weighted by its pixel σ at the point's
//! range). The error is the intersected point minus the surveyed one, in local east/north/up at
//! the surveyed point.
//!
//! A point whose rays all come from nearly the same place (seen in two consecutive frames at
//! the edge of the swath, say) has no depth: its intersection error is metres of pixel noise
//! along the line of sight and says nothing about the calibration. Such points are not put in
//! the table but listed as skipped, with their triangulation angle (the widest angle between
//! two of their rays), when that angle is below [`MIN_TRIANGULATION_ANGLE_DEG`]. Every point
//! in the table carries the σ its ray geometry and pixel σ alone predict.

use georef::camera::CameraModel;
use georef::chain::{ChainConfig, KinematicChain, PosPose};
use georef::local::rotation_ecef_to_enu;
use georef::{Ecef, Ellipsoid};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

use crate::error::CalibError;
use crate::model::{CalibInputs, PointRole};

/// Drift correction to apply to the reported POS: per exposure id, the 6 drift values
/// (north, east, down m; body x, y, z rad) to subtract.
pub type DriftCorrection = HashMap<u64, [f64; 6]>;

/// Check points whose rays converge at less than this (degrees) are skipped: at 5° and 40 m
/// range a single pair of 0.5 px rays already leaves ≈ 0.07 m along the line of sight.
pub const MIN_TRIANGULATION_ANGLE_DEG: f64 = 5.0;

/// Error of one check point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckPointError {
    /// Point id.
    pub id: String,
    /// Rays used.
    pub rays: usize,
    /// Error east (X), north (Y), up (height), m.
    pub error_enu_m: [f64; 3],
    /// 1σ east, north, up the intersection would have from the pixel σ and the ray geometry
    /// alone (no calibration or POS error), m.
    #[serde(default)]
    pub sigma_enu_m: [f64; 3],
    /// Widest angle between two of the point's rays (degrees).
    #[serde(default)]
    pub triangulation_angle_deg: f64,
}

/// A check point observed but left out of the table, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedCheckPoint {
    /// Point id.
    pub id: String,
    /// Rays.
    pub rays: usize,
    /// Widest angle between two of its rays (degrees); 0 with a single ray.
    pub triangulation_angle_deg: f64,
}

/// RMSE, mean and maximum absolute value of one error component.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    /// Root mean square (m).
    pub rmse_m: f64,
    /// Mean (m).
    pub mean_m: f64,
    /// Largest absolute value (m).
    pub max_abs_m: f64,
}

impl Stat {
    fn of(v: &[f64]) -> Self {
        let n = v.len().max(1) as f64;
        Self {
            rmse_m: (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
            mean_m: v.iter().sum::<f64>() / n,
            max_abs_m: v.iter().fold(0.0, |m, x| m.max(x.abs())),
        }
    }
}

/// The paper's Table 1: X (east), Y (north), plane, height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckTable {
    /// Per-point errors.
    pub points: Vec<CheckPointError>,
    /// X = east.
    pub x: Stat,
    /// Y = north.
    pub y: Stat,
    /// Plane `√(X² + Y²)` (its mean is the mean radial error).
    pub plane: Stat,
    /// Height.
    pub height: Stat,
    /// Observed check points left out for weak ray geometry.
    #[serde(default)]
    pub skipped: Vec<SkippedCheckPoint>,
}

/// A ray: origin and unit direction (ECEF).
pub type Ray = (Vector3<f64>, Vector3<f64>);

/// Least-squares intersection of rays (the point minimising the squared perpendicular
/// distances); `None` if the rays are all parallel.
pub fn intersect_rays(rays: &[Ray]) -> Option<Vector3<f64>> {
    intersect_weighted(rays.iter().map(|r| (r, 1.0))).map(|(x, _)| x)
}

/// Weighted least-squares intersection: the point and the inverse of the normal matrix
/// `(Σ wᵢ (I − dᵢdᵢᵀ))⁻¹` (its covariance when `wᵢ = 1/σᵢ²`, σᵢ the perpendicular 1σ in m).
fn intersect_weighted<'a>(
    rays: impl Iterator<Item = (&'a Ray, f64)>,
) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for ((o, d), w) in rays {
        let p = (Matrix3::identity() - d * d.transpose()) * w;
        a += p;
        b += p * o;
    }
    let c = a.cholesky()?;
    Some((c.solve(&b), c.inverse()))
}

/// Widest angle (rad) between two of the rays' directions: the widest from the first ray's
/// direction, and the widest from the ray found there (within a factor of the true one).
fn triangulation_angle_rad(rays: &[Ray]) -> f64 {
    let widest = |from: &Vector3<f64>| {
        rays.iter()
            .map(|(_, d)| (d, from.angle(d)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map_or((*from, 0.0), |(d, a)| (*d, a))
    };
    let Some((_, d0)) = rays.first() else { return 0.0 };
    let (d1, a1) = widest(d0);
    let (_, a2) = widest(&d1);
    a1.max(a2)
}

/// Evaluates the check points of `inputs` with the given chain, camera and drift correction.
/// Points with fewer than 2 rays are skipped.
pub fn evaluate_check_points(
    inputs: &CalibInputs,
    chain: &ChainConfig,
    camera: &georef::camera::CameraConfig,
    drift: Option<&DriftCorrection>,
) -> Result<CheckTable, CalibError> {
    let chain = KinematicChain::from_config(chain).map_err(CalibError::Chain)?;
    let cam = CameraModel::from_config(camera).map_err(CalibError::Camera)?;
    let exps: HashMap<u64, usize> =
        inputs.exposures.iter().enumerate().map(|(i, e)| (e.id, i)).collect();
    // Rays per point, with the pixel σ converted to radians (σ_px / f).
    let mut rays: HashMap<&str, Vec<(Ray, f64)>> = HashMap::new();
    let check: HashMap<&str, &crate::model::GroundPoint> = inputs
        .points
        .iter()
        .filter(|p| p.role == PointRole::Check)
        .map(|p| (p.id.as_str(), p))
        .collect();
    for o in &inputs.observations {
        if !check.contains_key(o.point_id.as_str()) {
            continue;
        }
        let Some(&i) = exps.get(&o.exposure) else { continue };
        let e = &inputs.exposures[i];
        let mut pos = e.pos;
        if let Some(d) = drift.and_then(|m| m.get(&e.id)) {
            pos = PosPose {
                position_ecef_m: pos.position_ecef_m
                    - pos.ecef_from_ned() * Vector3::new(d[0], d[1], d[2]),
                ned_from_body: pos.ned_from_body
                    * UnitQuaternion::from_scaled_axis(-Vector3::new(d[3], d[4], d[5])),
                ..pos
            };
        }
        let pose = chain.camera_pose(&pos, &e.gimbal);
        let Ok(r) = cam.pixel_to_ray_cam(o.u_px, o.v_px) else { continue };
        rays.entry(o.point_id.as_str()).or_default().push((
            (pose.position_ecef_m, pose.ecef_from_cam * r.into_inner()),
            o.sigma_px / cam.focal_length_px,
        ));
    }
    let mut points = Vec::new();
    let mut skipped = Vec::new();
    let mut ids: Vec<&&str> = rays.keys().collect();
    ids.sort();
    for id in ids {
        let rs = &rays[*id];
        let r: Vec<Ray> = rs.iter().map(|x| x.0).collect();
        let angle_deg = triangulation_angle_rad(&r).to_degrees();
        if r.len() < 2 || angle_deg < MIN_TRIANGULATION_ANGLE_DEG {
            skipped.push(SkippedCheckPoint {
                id: id.to_string(),
                rays: r.len(),
                triangulation_angle_deg: angle_deg,
            });
            continue;
        }
        let Some(x0) = intersect_rays(&r) else { continue };
        // Weight each ray by its perpendicular σ at the point's range.
        let w = rs.iter().map(|((o, _), s)| 1.0 / ((x0 - o).norm() * s).powi(2).max(1e-30));
        let Some((x, cov)) = intersect_weighted(r.iter().zip(w)) else { continue };
        let truth = check[*id].ecef_m;
        let g = Ellipsoid::WGS84.ecef_to_geodetic(&Ecef::from_vector(&truth));
        let rot = rotation_ecef_to_enu(g.lat_rad, g.lon_rad);
        let enu = rot * (x - truth);
        let cov_enu = rot * cov * rot.transpose();
        points.push(CheckPointError {
            id: id.to_string(),
            rays: r.len(),
            error_enu_m: enu.into(),
            sigma_enu_m: std::array::from_fn(|k| cov_enu[(k, k)].max(0.0).sqrt()),
            triangulation_angle_deg: angle_deg,
        });
    }
    if points.is_empty() {
        return Err(CalibError::Input(format!(
            "no check point seen from rays {MIN_TRIANGULATION_ANGLE_DEG}° or more apart \
             ({} observed with weaker geometry)",
            skipped.len()
        )));
    }
    let col = |k: usize| points.iter().map(|p| p.error_enu_m[k]).collect::<Vec<_>>();
    let plane: Vec<f64> = points.iter().map(|p| p.error_enu_m[0].hypot(p.error_enu_m[1])).collect();
    Ok(CheckTable {
        x: Stat::of(&col(0)),
        y: Stat::of(&col(1)),
        plane: Stat::of(&plane),
        height: Stat::of(&col(2)),
        points,
        skipped,
    })
}

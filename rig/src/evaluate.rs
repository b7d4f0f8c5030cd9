//! Every control-point observation located from podd's EOs and compared with podsim's truth.
//!
//! * Single image on known ground: each observed pixel is intersected with the ellipsoid raised
//!   to the control point's surveyed height (the "known ground"), with the covariance of the
//!   located point propagated from the EO covariance and the pixel σ. Residual = located −
//!   surveyed, in the local north/east at the point.
//! * Height: for each point, the two observations on good EOs with the widest camera baseline
//!   are intersected (forward intersection of two rays); residual = geodetic height − surveyed.
//! * Exposure-time alignment: the EO's mid-exposure time against the truth's, matched by time.
//!
//! Observations on exposures flagged degraded are counted but not used: a degraded EO says its
//! inputs were stale or its POS status bad, so its error is not the system's accuracy.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use georef::attitude::ecef_from_ned;
use georef::camera::CameraModel;
use georef::interpolate::wrap_pi;
use georef::intersect::{
    Ellipsoid, RayObservation, ecef_to_geodetic, intersect_rays_with_covariance,
    locate_with_covariance,
};
use nalgebra::{Quaternion, Unit, UnitQuaternion, Vector3};

use crate::replay::{Csv, ReplayError};
use crate::report::{Report, ReportInputs, Residual};
use podd_core::fusion::engine::ExposureEo;
use podd_core::fusion::integrity::Reasons;
use podd_core::pipeline::PipelineConfig;

/// A camera ray: origin (ECEF) and direction.
/// A located observation's ray (origin, direction) and what its covariance needs: the EO and
/// the pixel.
/// The last: the EO's interior orientation (a zoom camera's at its zoom).
type Ray<'a> = (Vector3<f64>, Unit<Vector3<f64>>, &'a ExposureEo, f64, f64, CameraModel);

/// Truth of one exposure.
#[derive(Debug, Clone, Copy)]
struct TruthExposure {
    index: i64,
    mid_gps_ns: i64,
    missed: bool,
    cam_ecef_m: Vector3<f64>,
    ecef_from_cam: UnitQuaternion<f64>,
    gimbal_deg: [f64; 2],
}

/// Extra counts beside the report.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct EvaluationCounts {
    /// Observations whose exposure has no EO (missed pulse, or before fusion started).
    pub observations_without_eo: usize,
    /// Observations on degraded EOs (not used).
    pub observations_on_degraded: usize,
    /// Observations whose ray did not reach the ground.
    pub observations_failed: usize,
    /// EOs that matched no truth exposure.
    pub eos_unmatched: usize,
    /// Matched EOs whose frame number is not the camera's exposure index (podsim's frame
    /// counter): the numbering the observation files use went wrong.
    pub frames_mismatched: usize,
    /// Points with a multi-ray height.
    pub multi_ray_points: usize,
    /// RMS of the EO perspective-centre error against the true camera pose (m).
    pub eo_position_rms_m: f64,
    /// RMS of the EO attitude error against the true camera attitude (µrad).
    pub eo_attitude_rms_urad: f64,
    /// RMS of the gimbal azimuth used against the truth (µrad).
    pub gimbal_az_rms_urad: f64,
    /// RMS of the gimbal elevation used against the truth (µrad).
    pub gimbal_el_rms_urad: f64,
    /// Hazardously misleading outputs: located points on *non-degraded* EOs whose horizontal
    /// error against the survey has a squared Mahalanobis distance (2 dof, with podd's own
    /// covariance) above [`HAZARD_MAHALANOBIS2`] — a confident answer that is wrong.
    pub hazardous: usize,
    /// Of the hazardous outputs, those on exposures in the first [`START_UP_NS`] of the run,
    /// counted apart (not included in `hazardous`): start-up is where the clock models rest
    /// on the least data (helicopter-orbit seed 4 had 82 here, from a host-clock slope fitted
    /// over a few ms, before the envelope's minimum slope span).
    pub hazardous_start_up: usize,
    /// Largest squared Mahalanobis distance of a located point on a non-degraded EO.
    pub max_mahalanobis2: f64,
    /// Largest horizontal error of a located point on a non-degraded EO (m).
    pub max_plane_error_m: f64,
}

/// The start-up period whose hazardous outputs are counted apart, ns after the first EO.
pub const START_UP_NS: i64 = 2_500_000_000;

/// Squared Mahalanobis distance (2 dof) beyond which a located point on a non-degraded EO is
/// hazardously misleading: 30 ≈ 5.5σ; a 2-dof χ² exceeds it with probability e^−15 ≈ 3e-7.
pub const HAZARD_MAHALANOBIS2: f64 = 30.0;

/// One located observation (the `--residuals` CSV row).
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationRow {
    /// Frame (podsim's exposure index).
    pub frame: i64,
    /// Control point id.
    pub point_id: String,
    /// Located latitude, deg.
    pub lat_deg: f64,
    /// Located longitude, deg.
    pub lon_deg: f64,
    /// Located ellipsoidal height, m.
    pub h_m: f64,
    /// Covariance in local north/east/up at the point, m².
    pub cov_neu_m2: [[f64; 3]; 3],
    /// The EO was degraded.
    pub degraded: bool,
    /// Why.
    pub reasons: Reasons,
}

/// `--residuals` CSV header (fixed: scripts rely on it).
pub const RESIDUALS_HEADER: &str = "frame,point_id,lat_deg,lon_deg,h_m,cov_nn_m2,cov_ne_m2,cov_nu_m2,cov_ee_m2,cov_eu_m2,cov_uu_m2,degraded,reasons";

impl ObservationRow {
    /// The CSV line (no newline), in [`RESIDUALS_HEADER`]'s columns.
    pub fn csv(&self) -> String {
        let c = &self.cov_neu_m2;
        format!(
            "{},{},{:.10},{:.10},{:.4},{:e},{:e},{:e},{:e},{:e},{:e},{},{}",
            self.frame,
            self.point_id,
            self.lat_deg,
            self.lon_deg,
            self.h_m,
            c[0][0],
            c[0][1],
            c[0][2],
            c[1][1],
            c[1][2],
            c[2][2],
            u8::from(self.degraded),
            self.reasons.joined()
        )
    }
}

/// Everything [`evaluate_observations`] finds.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The Table-1 report.
    pub report: Report,
    /// Counts beside it.
    pub counts: EvaluationCounts,
    /// Every observation located on an EO (degraded ones included), in observation order.
    pub rows: Vec<ObservationRow>,
}

/// Evaluate `eos` against the truth folder `truth` (podsim's `truth/`).
pub fn evaluate(
    scenario: &str,
    truth: &Path,
    eos: &[ExposureEo],
    cfg: &PipelineConfig,
) -> Result<(Report, EvaluationCounts), ReplayError> {
    let e = evaluate_observations(scenario, truth, eos, cfg)?;
    Ok((e.report, e.counts))
}

/// [`evaluate`], with every located observation's row.
pub fn evaluate_observations(
    scenario: &str,
    truth: &Path,
    eos: &[ExposureEo],
    cfg: &PipelineConfig,
) -> Result<Evaluation, ReplayError> {
    let ell = Ellipsoid::WGS84;
    let ex = Csv::load(&truth.join("exposures.csv"))?;
    let (ci, cm, cx) = (ex.col("index")?, ex.col("mid_gps_ns")?, ex.col("missed")?);
    let cc = [ex.col("cam_ecef_x_m")?, ex.col("cam_ecef_y_m")?, ex.col("cam_ecef_z_m")?];
    let cq = [
        ex.col("q_ecef_cam_w")?,
        ex.col("q_ecef_cam_x")?,
        ex.col("q_ecef_cam_y")?,
        ex.col("q_ecef_cam_z")?,
    ];
    let cg = [ex.col("gimbal_az_deg")?, ex.col("gimbal_el_deg")?];
    let mut texp = Vec::with_capacity(ex.rows.len());
    for r in &ex.rows {
        let missed: i64 = ex.get(r, cx)?;
        let c = [ex.get(r, cc[0])?, ex.get(r, cc[1])?, ex.get(r, cc[2])?];
        let q = [ex.get(r, cq[0])?, ex.get(r, cq[1])?, ex.get(r, cq[2])?, ex.get(r, cq[3])?];
        texp.push(TruthExposure {
            index: ex.get(r, ci)?,
            mid_gps_ns: ex.get(r, cm)?,
            missed: missed != 0,
            cam_ecef_m: Vector3::from(c),
            ecef_from_cam: UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3])),
            gimbal_deg: [ex.get(r, cg[0])?, ex.get(r, cg[1])?],
        });
    }
    texp.sort_by_key(|t| t.mid_gps_ns);

    let cps = Csv::load(&truth.join("control_points.csv"))?;
    let (pid, plat, plon, ph) =
        (cps.col("id")?, cps.col("lat_deg")?, cps.col("lon_deg")?, cps.col("h_m")?);
    let mut points: HashMap<String, (f64, f64, f64)> = HashMap::new();
    for r in &cps.rows {
        let id: String = cps.get(r, pid)?;
        let lat: f64 = cps.get(r, plat)?;
        let lon: f64 = cps.get(r, plon)?;
        points.insert(id, (lat.to_radians(), lon.to_radians(), cps.get(r, ph)?));
    }

    let mut counts = EvaluationCounts::default();
    let period = cfg.engine.options.exposure.frame_period_ns;
    // EO per truth exposure index, matched by nearest mid-exposure time.
    let mut eo_of: HashMap<i64, &ExposureEo> = HashMap::new();
    let mut alignment = Vec::new();
    let (mut pos_err2, mut att_err2, mut gaz_err2, mut gel_err2) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for eo in eos {
        let t = eo.exposure.mid_gps_ns.ns();
        let k = texp.partition_point(|x| x.mid_gps_ns < t);
        let best = [k.checked_sub(1), Some(k)]
            .into_iter()
            .flatten()
            .filter_map(|i| texp.get(i))
            .min_by_key(|x| (x.mid_gps_ns - t).abs());
        match best {
            Some(x) if (x.mid_gps_ns - t).abs() < period / 2 && !x.missed => {
                alignment.push(t - x.mid_gps_ns);
                eo_of.insert(x.index, eo);
                counts.frames_mismatched += usize::from(eo.exposure.frame as i64 != x.index);
                if !eo.flags.degraded {
                    let pose = eo.camera_pose();
                    pos_err2.push((pose.position_ecef_m - x.cam_ecef_m).norm_squared());
                    att_err2.push(pose.ecef_from_cam.angle_to(&x.ecef_from_cam).powi(2));
                    gaz_err2.push(wrap_pi(eo.gimbal_rad[0] - x.gimbal_deg[0].to_radians()).powi(2));
                    gel_err2.push(wrap_pi(eo.gimbal_rad[1] - x.gimbal_deg[1].to_radians()).powi(2));
                }
            }
            _ => counts.eos_unmatched += 1,
        }
    }

    let obs = Csv::load(&truth.join("observations.csv"))?;
    let (oe, op, ou, ov) =
        (obs.col("exposure")?, obs.col("point_id")?, obs.col("u_obs_px")?, obs.col("v_obs_px")?);
    let mut residuals = Vec::new();
    let mut rows = Vec::new();
    let first_eo_ns = eos.iter().map(|e| e.exposure.mid_gps_ns.ns()).min().unwrap_or(0);
    let mut seen_points: BTreeMap<String, Vec<Ray>> = BTreeMap::new();
    for r in &obs.rows {
        let exposure: i64 = obs.get(r, oe)?;
        let id: String = obs.get(r, op)?;
        let (u, v) = crate::config::podd_pixel(obs.get(r, ou)?, obs.get(r, ov)?);
        let Some(eo) = eo_of.get(&exposure) else {
            counts.observations_without_eo += 1;
            continue;
        };
        let Some(&(lat, lon, h)) = points.get(&id) else {
            return Err(ReplayError::Csv {
                path: truth.join("observations.csv"),
                line: r.0,
                what: format!("point {id} not in control_points.csv"),
            });
        };
        let pose = eo.camera_pose();
        let cov = eo.covariance_matrix();
        // A zoom camera's EO carries the interior orientation at its zoom.
        let camera = eo.camera_model(&cfg.camera);
        let located = locate_with_covariance(
            &ell,
            &camera,
            &pose,
            &cov,
            u,
            v,
            cfg.pixel_sigma_px,
            h,
            cfg.ground_height_sigma_m,
        );
        if let Ok(l) = &located {
            let (la, lo, hh) = ecef_to_geodetic(&ell, &l.point_ecef_m);
            let c = l.covariance_ned_m2;
            // NED → NEU: the third axis flips sign.
            let sgn = [1.0, 1.0, -1.0];
            rows.push(ObservationRow {
                frame: exposure,
                point_id: id.clone(),
                lat_deg: la.to_degrees(),
                lon_deg: lo.to_degrees(),
                h_m: hh,
                cov_neu_m2: std::array::from_fn(|r| {
                    std::array::from_fn(|k| c[(r, k)] * sgn[r] * sgn[k])
                }),
                degraded: eo.flags.degraded,
                reasons: eo.flags.reasons,
            });
        }
        if eo.flags.degraded {
            counts.observations_on_degraded += 1;
            continue;
        }
        let Ok(located) = located else {
            counts.observations_failed += 1;
            continue;
        };
        let truth_ecef = georef::intersect::geodetic_to_ecef(&ell, lat, lon, h);
        let d = ecef_from_ned(lat, lon).inverse() * (located.point_ecef_m - truth_ecef);
        let c = located.covariance_ned_m2;
        let c2 = nalgebra::Matrix2::new(c[(0, 0)], c[(0, 1)], c[(1, 0)], c[(1, 1)]);
        let e2 = nalgebra::Vector2::new(d.x, d.y);
        let m2 = c2.try_inverse().map_or(f64::INFINITY, |ci| (e2.transpose() * ci * e2)[0]);
        let hazard = m2.is_nan() || m2 > HAZARD_MAHALANOBIS2;
        if eo.exposure.mid_gps_ns.ns() - first_eo_ns < START_UP_NS {
            counts.hazardous_start_up += usize::from(hazard);
        } else {
            counts.hazardous += usize::from(hazard);
            counts.max_mahalanobis2 = counts.max_mahalanobis2.max(m2);
            counts.max_plane_error_m = counts.max_plane_error_m.max(e2.norm());
        }
        residuals.push(Residual {
            dx_m: d.x,
            dy_m: d.y,
            cov_m2: [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]],
        });
        if let Ok(ray) = camera.pixel_to_ray_cam(u, v) {
            let dir = Unit::new_normalize(pose.ecef_from_cam * ray.into_inner());
            seen_points.entry(id).or_default().push((pose.position_ecef_m, dir, eo, u, v, camera));
        }
    }

    // Multi-ray heights: every ray of a point, each weighted by its own σ, the pose errors
    // correlated over the POS's correlation time; in point-id order (a fixed seed gives a
    // bit-identical report).
    let mut heights = Vec::new();
    let mut height_sigmas = Vec::new();
    for (id, rays) in &seen_points {
        let Some(&(_, _, h)) = points.get(id) else { continue };
        let obs: Vec<RayObservation<'_>> = rays
            .iter()
            .map(|r: &Ray<'_>| RayObservation {
                camera: &r.5,
                pose: r.2.camera_pose(),
                pose_covariance: r.2.covariance_matrix(),
                u_px: r.3,
                v_px: r.4,
                pixel_sigma_px: cfg.pixel_sigma_px,
            })
            .collect();
        let times: Vec<i64> = rays.iter().map(|r| r.2.exposure.mid_gps_ns.ns()).collect();
        let min_angle = 3f64.to_radians();
        if let Ok(fix) = intersect_rays_with_covariance(
            &ell,
            &obs,
            &times,
            cfg.pos_error_correlation_time_ns,
            min_angle,
        ) {
            let (_, _, hh) = ecef_to_geodetic(&ell, &fix.point_ecef_m);
            heights.push(hh - h);
            height_sigmas.push(fix.covariance_ned_m2[(2, 2)].max(0.0).sqrt());
        }
    }
    counts.multi_ray_points = heights.len();
    let rms = |v: &[f64]| {
        if v.is_empty() { f64::NAN } else { (v.iter().sum::<f64>() / v.len() as f64).sqrt() }
    };
    counts.eo_position_rms_m = rms(&pos_err2);
    counts.eo_attitude_rms_urad = rms(&att_err2) * 1e6;
    counts.gimbal_az_rms_urad = rms(&gaz_err2) * 1e6;
    counts.gimbal_el_rms_urad = rms(&gel_err2) * 1e6;

    let inputs = ReportInputs {
        scenario: scenario.to_string(),
        points: seen_points.len(),
        residuals,
        height_residuals_m: heights,
        height_sigmas_m: height_sigmas,
        alignment_errors_ns: alignment,
        exposures: eos.len(),
        degraded_exposures: eos.iter().filter(|e| e.flags.degraded).count(),
        degraded_reasons: Reasons::ALL
            .iter()
            .filter_map(|&(r, name)| {
                let n = eos.iter().filter(|e| e.flags.reasons.contains(r)).count();
                (n > 0).then(|| (name.to_string(), n))
            })
            .collect(),
        grid: false,
    };
    Ok(Evaluation { report: Report::compute(&inputs), counts, rows })
}

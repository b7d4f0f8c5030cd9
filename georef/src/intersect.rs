//! Ray ∩ ellipsoid at a given height, two-ray forward intersection, and the covariance of a
//! located point.
//!
//! # Ray ∩ "ellipsoid raised by h"
//!
//! The surface of constant geodetic height `h` is not an ellipsoid, but it is within millimetres
//! of the ellipsoid with semi-axes `a + h`, `b + h` for airborne heights. [`intersect_height`]
//! therefore solves the quadratic for that ellipsoid first (nearest root in front of the ray
//! origin), then refines the ray parameter `t` with Newton steps on `h(t) − h`, where the geodetic
//! height `h(t)` of `origin + t·dir` comes from an exact closed-form ECEF→geodetic conversion
//! (Vermeille 2002) and `dh/dt ≈ n·dir` with `n` the outward normal. It returns once the
//! geodetic height of the current point is verified to be within [`HEIGHT_TOLERANCE_M`]
//! (0.01 mm) of `h`, or after a Newton step whose remaining error is bounded below 1 µm (see the
//! code). The raised ellipsoid is exact at `h = 0` and off by ~0.1 mm at 100 m and ~4 mm at
//! 3 km, so one height evaluation (plus, off sea level, one Newton step) is the usual cost.
//!
//! For the sea surface pass `height_m` = geoid undulation (+ tide) — the POS's undulation or a
//! configured value; for known ground, the surveyed ellipsoidal height.
//!
//! [`geodetic_to_ecef`] and [`ecef_to_geodetic`] are conveniences over [`crate::ecef`] taking and
//! returning nalgebra vectors.

use nalgebra::{Matrix3, SMatrix, Unit, Vector3};

use crate::attitude::ecef_from_ned;
use crate::camera::{CameraError, CameraModel};
use crate::chain::CameraPose;

use crate::ecef::rotation_ecef_to_ned_at;
pub use crate::ecef::{ecef_to_geodetic, geodetic_to_ecef};
pub use crate::ellipsoid::Ellipsoid;

/// Errors of the intersection routines.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntersectError {
    /// The ray misses the surface (e.g. above the horizon).
    #[error("ray does not intersect the surface at height {height_m} m")]
    NoIntersection {
        /// The requested height.
        height_m: f64,
    },
    /// The ray origin is below the requested surface (it would hit from inside).
    #[error("ray origin is below the surface at height {height_m} m")]
    OriginBelowSurface {
        /// The requested height.
        height_m: f64,
    },
    /// Newton refinement did not converge (grazing ray).
    #[error("height refinement did not converge (grazing ray?)")]
    NotConverged,
    /// The two rays are (nearly) parallel.
    #[error("rays are parallel to within {angle_rad} rad")]
    ParallelRays {
        /// Angle between the rays.
        angle_rad: f64,
    },
    /// The closest approach lies behind one of the ray origins.
    #[error("closest approach is behind ray {ray}")]
    BehindRay {
        /// 1 or 2 (for a multi-ray intersection: the ray's index + 1, saturated at 255).
        ray: u8,
    },
    /// Fewer than two rays, or normal equations that cannot be solved.
    #[error("multi-ray intersection needs at least two usable rays ({rays} given)")]
    TooFewRays {
        /// Rays given.
        rays: usize,
    },
    /// The pixel could not be turned into a ray.
    #[error(transparent)]
    Camera(#[from] CameraError),
}

/// Geodetic height only (no trigonometry): the hot path of [`intersect_height`], kept apart
/// from [`crate::ecef`] because it skips the latitude/longitude work (Vermeille 2002 core,
/// valid away from the Earth's centre, which a ray from an aircraft never approaches).
pub fn ecef_height(ell: &Ellipsoid, p: &Vector3<f64>) -> f64 {
    let (d, z, k, e2) = vermeille_core(ell, p);
    (k + e2 - 1.0) / k * (d * d + z * z).sqrt()
}

#[inline]
fn vermeille_core(ell: &Ellipsoid, p: &Vector3<f64>) -> (f64, f64, f64, f64) {
    let a2 = ell.a_m() * ell.a_m();
    let e2 = ell.e2();
    let e4 = e2 * e2;
    let rho2 = p.x * p.x + p.y * p.y;
    let pp = rho2 / a2;
    let q = (1.0 - e2) * p.z * p.z / a2;
    let r = (pp + q - e4) / 6.0;
    let s = e4 * pp * q / (4.0 * r * r * r);
    let t = (1.0 + s + (s * (2.0 + s)).sqrt()).cbrt();
    let u = r * (1.0 + t + 1.0 / t);
    let v = (u * u + e4 * q).sqrt();
    let w = e2 * (u + v - q) / (2.0 * v);
    let k = (u + v + w * w).sqrt() - w;
    let d = k * rho2.sqrt() / (k + e2);
    (d, p.z, k, e2)
}

/// Geodetic-height tolerance of [`intersect_height`] (m): the returned point is verified to lie
/// within this of the requested height.
pub const HEIGHT_TOLERANCE_M: f64 = 1e-5;

/// Intersects the ray `origin + t·dir` (`t > 0`, `dir` unit, ECEF) with the surface of constant
/// geodetic height `height_m`, returning the ECEF point (see the module documentation).
pub fn intersect_height(
    ell: &Ellipsoid,
    origin: &Vector3<f64>,
    dir: &Unit<Vector3<f64>>,
    height_m: f64,
) -> Result<Vector3<f64>, IntersectError> {
    let ah = ell.a_m() + height_m;
    let bh = ell.b_m() + height_m;
    // Scale to the unit sphere: x/ah, y/ah, z/bh.
    let wa = 1.0 / (ah * ah);
    let wb = 1.0 / (bh * bh);
    let (o, d) = (origin, dir.as_ref());
    let qa = (d.x * d.x + d.y * d.y) * wa + d.z * d.z * wb;
    let qb = 2.0 * ((o.x * d.x + o.y * d.y) * wa + o.z * d.z * wb);
    let qc = (o.x * o.x + o.y * o.y) * wa + o.z * o.z * wb - 1.0;
    if qc <= 0.0 {
        // Inside the raised ellipsoid (which matches the height-h surface to ~h²·1e-9 /m, i.e.
        // exactly at h = 0 and to 4 mm at h = 3 km).
        return Err(IntersectError::OriginBelowSurface { height_m });
    }
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return Err(IntersectError::NoIntersection { height_m });
    }
    // Nearest root; numerically stable form (qc > 0 outside, so both roots have the same sign).
    let sq = disc.sqrt();
    let qq = -0.5 * (qb + qb.signum() * sq);
    let (t1, t2) = (qq / qa, qc / qq);
    let mut t = t1.min(t2);
    if t <= 0.0 {
        return Err(IntersectError::NoIntersection { height_m });
    }
    for _ in 0..8 {
        let p = o + d * t;
        let dh = ecef_height(ell, &p) - height_m;
        if dh.abs() < HEIGHT_TOLERANCE_M {
            return Ok(p);
        }
        // Outward normal of the raised ellipsoid, good enough as dh/dt for Newton.
        let n = Vector3::new(p.x * wa, p.y * wa, p.z * wb);
        let slope = n.dot(d) / n.norm();
        if slope >= 0.0 {
            return Err(IntersectError::NotConverged);
        }
        t -= dh / slope;
        // Accept after this step without re-evaluating when the remaining error is provably tiny:
        // the raised ellipsoid's normal differs from the geodetic normal by < 3e-6 rad for
        // |h| < 10 km, so with |slope| > 0.05 (incidence > ~3°) the slope is off by < 6e-5
        // relative and the residual after a step of |dh| < 1 cm is < 1e-6 m (curvature adds
        // ~1e-9 m). Otherwise loop and verify.
        if dh.abs() < 1e-2 && slope < -0.05 && height_m.abs() < 10_000.0 {
            return Ok(o + d * t);
        }
    }
    Err(IntersectError::NotConverged)
}

/// Pixel → ECEF point on the surface of geodetic height `height_m` (the hot path measured by
/// `benches/locate.rs`).
pub fn locate_pixel(
    ell: &Ellipsoid,
    camera: &CameraModel,
    pose: &CameraPose,
    u_px: f64,
    v_px: f64,
    height_m: f64,
) -> Result<Vector3<f64>, IntersectError> {
    let ray_cam = camera.pixel_to_ray_cam(u_px, v_px)?;
    let dir = Unit::new_unchecked(pose.ecef_from_cam * ray_cam.into_inner());
    intersect_height(ell, &pose.position_ecef_m, &dir, height_m)
}

/// Result of a two-ray forward intersection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoRayFix {
    /// Midpoint of the common perpendicular (ECEF, m).
    pub point_ecef_m: Vector3<f64>,
    /// Length of the common perpendicular (m): how far the rays miss each other.
    pub miss_distance_m: f64,
    /// Distance along ray 1 to its closest point (m).
    pub range1_m: f64,
    /// Distance along ray 2 to its closest point (m).
    pub range2_m: f64,
    /// Angle between the two rays (rad) — small angles mean a weak geometry.
    pub intersection_angle_rad: f64,
}

/// Forward intersection of two rays (`o + t·d`, `d` unit): the midpoint of their closest approach
/// and the miss distance. Rejects rays closer than `min_angle_rad` to parallel and closest points
/// behind either origin.
pub fn intersect_two_rays(
    o1: &Vector3<f64>,
    d1: &Unit<Vector3<f64>>,
    o2: &Vector3<f64>,
    d2: &Unit<Vector3<f64>>,
    min_angle_rad: f64,
) -> Result<TwoRayFix, IntersectError> {
    let w0 = o1 - o2;
    let b = d1.dot(d2);
    let denom = 1.0 - b * b; // a = c = 1
    let angle = d1.cross(d2).norm().atan2(b);
    if denom <= 0.0 || angle < min_angle_rad {
        return Err(IntersectError::ParallelRays { angle_rad: angle });
    }
    let dd = d1.dot(&w0);
    let e = d2.dot(&w0);
    let t1 = (b * e - dd) / denom;
    let t2 = (e - b * dd) / denom;
    if t1 <= 0.0 {
        return Err(IntersectError::BehindRay { ray: 1 });
    }
    if t2 <= 0.0 {
        return Err(IntersectError::BehindRay { ray: 2 });
    }
    let p1 = o1 + d1.as_ref() * t1;
    let p2 = o2 + d2.as_ref() * t2;
    Ok(TwoRayFix {
        point_ecef_m: (p1 + p2) * 0.5,
        miss_distance_m: (p1 - p2).norm(),
        range1_m: t1,
        range2_m: t2,
        intersection_angle_rad: angle,
    })
}

/// A located ground point with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocatedPoint {
    /// The point (ECEF, m).
    pub point_ecef_m: Vector3<f64>,
    /// Covariance of the point in the local NED frame at the point (m²).
    pub covariance_ned_m2: Matrix3<f64>,
    /// Horizontal (2-D, radial) 1σ: `sqrt(σN² + σE²)` (m).
    pub sigma_horizontal_m: f64,
    /// 3-D 1σ: `sqrt(trace)` (m).
    pub sigma_3d_m: f64,
}

/// Locates a pixel on the surface of height `height_m` and propagates uncertainty into the
/// point.
///
/// Inputs whose uncertainty is propagated (9 parameters): the camera pose errors described by
/// `pose_covariance` (6×6, the output of [`crate::chain::KinematicChain::pose_covariance`]:
/// position error in local NED (m), then attitude error as a small rotation vector in local NED,
/// applied on the left: `ned_from_cam' = exp([δθ]×)·ned_from_cam`), the pixel measurement (`σ`
/// `pixel_sigma_px` in u and v, independent, plus the camera's interior-orientation σ as
/// [`CameraModel::pixel_covariance_px2`] gives them) and the surface height (`height_sigma_m`).
///
/// The Jacobian is analytic. The point `x = o + t·d` (origin `o`, unit direction `d`, range
/// `t`) lies on the surface `h(x) = H` whose gradient is the unit geodetic normal `n` at `x`, so
/// by the implicit function theorem `δx = (I − d·nᵀ/(n·d))·(δo + t·δd) + d·δH/(n·d)`. A position
/// error is `δo` (NED at the camera), an attitude error `δθ` turns the ray, `δd = δθ × d`, and a
/// pixel error moves it by the derivative of [`CameraModel::pixel_to_ray_cam_with_jacobian`]
/// (the undistortion's by the implicit function theorem). Before, this was central finite
/// differences of [`locate_pixel`] (steps 1 cm, 100 µrad, 0.1 px, 1 cm), 18 intersections per
/// point; georef's `locate_covariance_reference` test keeps that version and shows the two agree
/// to the differences' own error (< 3e-6 relative for rays steeper than 10°, mostly their
/// height column, which `intersect_height`'s 1e-5 m tolerance leaves 1.4e-6 off; up to 9e-5 at
/// 2° below the horizon, where their truncation error grows), and `benches/locate.rs` runs both.
#[allow(clippy::too_many_arguments)]
pub fn locate_with_covariance(
    ell: &Ellipsoid,
    camera: &CameraModel,
    pose: &CameraPose,
    pose_covariance: &SMatrix<f64, 6, 6>,
    u_px: f64,
    v_px: f64,
    pixel_sigma_px: f64,
    height_m: f64,
    height_sigma_m: f64,
) -> Result<LocatedPoint, IntersectError> {
    let (ray_cam, dray_dpx) = camera.pixel_to_ray_cam_with_jacobian(u_px, v_px)?;
    // The same direction and point as `locate_pixel`.
    let d = pose.ecef_from_cam * ray_cam.into_inner();
    let o = pose.position_ecef_m;
    let point = intersect_height(ell, &o, &Unit::new_unchecked(d), height_m)?;
    let ned0_from_ecef = rotation_ecef_to_ned_at(ell, &o);
    let ned_from_ecef = rotation_ecef_to_ned_at(ell, &point);
    let up = -ned_from_ecef.row(2).transpose();
    let nd = up.dot(&d);
    let t = (point - o).dot(&d);
    // δx_ned = A·(δo + t·δd) + b·δH.
    let a = ned_from_ecef * (Matrix3::identity() - d * (up.transpose() / nd));
    let b = ned_from_ecef * (d / nd);
    let ecef_from_ned0 = ned0_from_ecef.transpose();
    let mut j_pose = SMatrix::<f64, 3, 6>::zeros();
    j_pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a * ecef_from_ned0));
    // δθ × d = −[d]×·δθ.
    j_pose
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(a * (d.cross_matrix() * (-t)) * ecef_from_ned0));
    let j_px = a * (pose.ecef_from_cam.to_rotation_matrix().matrix() * (dray_dpx * t));
    let c_px = camera.pixel_covariance_px2(u_px, v_px, pixel_sigma_px);
    let cov = j_pose * pose_covariance * j_pose.transpose()
        + j_px * c_px * j_px.transpose()
        + b * b.transpose() * (height_sigma_m * height_sigma_m);
    Ok(LocatedPoint {
        point_ecef_m: point,
        covariance_ned_m2: cov,
        sigma_horizontal_m: (cov[(0, 0)] + cov[(1, 1)]).max(0.0).sqrt(),
        sigma_3d_m: cov.trace().max(0.0).sqrt(),
    })
}

/// Finite-difference steps of the 9 parameters a located point depends on: position north,
/// east, down (1 cm), attitude about north, east, down (100 µrad), u and v (0.1 px), surface
/// height (1 cm).
const COV_STEPS: [f64; 9] = [1e-2, 1e-2, 1e-2, 1e-4, 1e-4, 1e-4, 1e-1, 1e-1, 1e-2];

/// The covariance of `point_ecef_m`, located from `pose` and pixel `(u, v)` with σ
/// `pixel_sigma_px` (`pixel`), by central finite differences of `locate(pose, u, v, dh)` —
/// the point for a perturbed pose, pixel and surface-height offset `dh` — over the 9
/// parameters of [`locate_with_covariance`], with the surface height's σ `height_sigma_m`. The
/// propagation for the surfaces of [`crate::surface`], whose height may vary under the point
/// (a constant height has the analytic [`locate_with_covariance`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn propagate_covariance<E>(
    ell: &Ellipsoid,
    camera: &CameraModel,
    pose: &CameraPose,
    pose_covariance: &SMatrix<f64, 6, 6>,
    pixel: (f64, f64, f64),
    point_ecef_m: Vector3<f64>,
    height_sigma_m: f64,
    locate: impl Fn(&CameraPose, f64, f64, f64) -> Result<Vector3<f64>, E>,
) -> Result<LocatedPoint, E> {
    let (u_px, v_px, pixel_sigma_px) = pixel;
    let (lat0, lon0, _) = ecef_to_geodetic(ell, &pose.position_ecef_m);
    let ecef_from_ned0 = ecef_from_ned(lat0, lon0);
    let (lat, lon, _) = ecef_to_geodetic(ell, &point_ecef_m);
    let ned_from_ecef = ecef_from_ned(lat, lon).inverse();
    let eval = |i: usize, sign: f64| -> Result<Vector3<f64>, E> {
        let h = COV_STEPS[i] * sign;
        let mut p = *pose;
        let (mut u, mut v, mut dh) = (u_px, v_px, 0.0);
        match i {
            0..=2 => {
                let mut d = Vector3::zeros();
                d[i] = h;
                p.position_ecef_m += ecef_from_ned0 * d;
            }
            3..=5 => {
                let mut d = Vector3::zeros();
                d[i - 3] = h;
                let rot = nalgebra::UnitQuaternion::from_scaled_axis(ecef_from_ned0 * d);
                p.ecef_from_cam = rot * p.ecef_from_cam;
            }
            6 => u += h,
            7 => v += h,
            _ => dh = h,
        }
        locate(&p, u, v, dh)
    };
    let mut jac = SMatrix::<f64, 3, 9>::zeros();
    for (i, step) in COV_STEPS.iter().enumerate() {
        let plus = eval(i, 1.0)?;
        let minus = eval(i, -1.0)?;
        let col = ned_from_ecef * (plus - minus) / (2.0 * step);
        jac.set_column(i, &col);
    }
    let mut cov_in = SMatrix::<f64, 9, 9>::zeros();
    cov_in.fixed_view_mut::<6, 6>(0, 0).copy_from(pose_covariance);
    cov_in.fixed_view_mut::<2, 2>(6, 6).copy_from(&camera.pixel_covariance_px2(
        u_px,
        v_px,
        pixel_sigma_px,
    ));
    cov_in[(8, 8)] = height_sigma_m * height_sigma_m;
    let cov = jac * cov_in * jac.transpose();
    Ok(LocatedPoint {
        point_ecef_m,
        covariance_ned_m2: cov,
        sigma_horizontal_m: (cov[(0, 0)] + cov[(1, 1)]).max(0.0).sqrt(),
        sigma_3d_m: cov.trace().max(0.0).sqrt(),
    })
}

/// One image measurement for forward intersection: a camera, its pose and pose covariance (as
/// from [`crate::chain::KinematicChain::pose_covariance`]), the pixel and its σ.
#[derive(Debug, Clone, Copy)]
pub struct RayObservation<'a> {
    /// Interior orientation.
    pub camera: &'a CameraModel,
    /// Exterior orientation.
    pub pose: CameraPose,
    /// 6×6 pose covariance: position NED (m²), attitude rotation vector NED (rad²).
    pub pose_covariance: SMatrix<f64, 6, 6>,
    /// Pixel u.
    pub u_px: f64,
    /// Pixel v.
    pub v_px: f64,
    /// σ of u and v (px).
    pub pixel_sigma_px: f64,
}

impl RayObservation<'_> {
    /// The ECEF ray, with parameter `i` (0–2 position NED, 3–5 attitude NED, 6–7 pixel)
    /// perturbed by `h`, about the NED frame `ecef_from_ned`.
    fn ray(
        &self,
        ecef_from_ned: &nalgebra::Rotation3<f64>,
        i: Option<usize>,
        h: f64,
    ) -> Result<(Vector3<f64>, Unit<Vector3<f64>>), IntersectError> {
        let mut p = self.pose;
        let (mut u, mut v) = (self.u_px, self.v_px);
        match i {
            Some(i @ 0..=2) => {
                let mut d = Vector3::zeros();
                d[i] = h;
                p.position_ecef_m += ecef_from_ned * d;
            }
            Some(i @ 3..=5) => {
                let mut d = Vector3::zeros();
                d[i - 3] = h;
                p.ecef_from_cam =
                    nalgebra::UnitQuaternion::from_scaled_axis(ecef_from_ned * d) * p.ecef_from_cam;
            }
            Some(6) => u += h,
            Some(7) => v += h,
            _ => {}
        }
        let r = self.camera.pixel_to_ray_cam(u, v)?;
        Ok((p.position_ecef_m, Unit::new_unchecked(p.ecef_from_cam * r.into_inner())))
    }
}

/// Two-ray forward intersection with the covariance of the midpoint (local NED at the point,
/// m²), propagated from both observations' pose covariances and pixel σ's (16 parameters, central
/// finite differences, steps 1 cm, 100 µrad and 0.1 px as in `propagate_covariance`). The two
/// observations are treated as independent (POS errors are time-correlated in reality — the caller can
/// inflate the pose covariances accordingly).
pub fn intersect_two_rays_with_covariance(
    ell: &Ellipsoid,
    a: &RayObservation<'_>,
    b: &RayObservation<'_>,
    min_angle_rad: f64,
) -> Result<(TwoRayFix, Matrix3<f64>), IntersectError> {
    let frame = |o: &RayObservation<'_>| {
        let (lat, lon, _) = ecef_to_geodetic(ell, &o.pose.position_ecef_m);
        ecef_from_ned(lat, lon)
    };
    let (fa, fb) = (frame(a), frame(b));
    let solve = |ia: Option<usize>, ib: Option<usize>, h: f64| {
        let (o1, d1) = a.ray(&fa, ia, h)?;
        let (o2, d2) = b.ray(&fb, ib, h)?;
        intersect_two_rays(&o1, &d1, &o2, &d2, min_angle_rad)
    };
    let fix = solve(None, None, 0.0)?;
    let (lat, lon, _) = ecef_to_geodetic(ell, &fix.point_ecef_m);
    let ned_from_ecef = ecef_from_ned(lat, lon).inverse();
    const STEPS: [f64; 8] = [1e-2, 1e-2, 1e-2, 1e-4, 1e-4, 1e-4, 1e-1, 1e-1];
    let mut jac = SMatrix::<f64, 3, 16>::zeros();
    for k in 0..16 {
        let (i, which_a) = (k % 8, k < 8);
        let h = STEPS[i];
        let (pa, pb) = if which_a {
            (solve(Some(i), None, h)?, solve(Some(i), None, -h)?)
        } else {
            (solve(None, Some(i), h)?, solve(None, Some(i), -h)?)
        };
        let col = ned_from_ecef * (pa.point_ecef_m - pb.point_ecef_m) / (2.0 * h);
        jac.set_column(k, &col);
    }
    let mut cov_in = SMatrix::<f64, 16, 16>::zeros();
    for (off, o) in [(0usize, a), (8, b)] {
        cov_in.fixed_view_mut::<6, 6>(off, off).copy_from(&o.pose_covariance);
        cov_in.fixed_view_mut::<2, 2>(off + 6, off + 6).copy_from(&o.camera.pixel_covariance_px2(
            o.u_px,
            o.v_px,
            o.pixel_sigma_px,
        ));
    }
    Ok((fix, jac * cov_in * jac.transpose()))
}

/// A least-squares intersection of every ray of one point ([`intersect_rays_with_covariance`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultiRayFix {
    /// The point (ECEF, m): minimises the weighted sum of squared perpendicular distances.
    pub point_ecef_m: Vector3<f64>,
    /// Its covariance in local NED at the point (m²).
    pub covariance_ned_m2: Matrix3<f64>,
    /// Rays used.
    pub rays: usize,
    /// RMS of the rays' perpendicular distances from the point (m).
    pub rms_miss_m: f64,
    /// Largest angle between two of the rays (rad): the geometry's strength.
    pub spread_angle_rad: f64,
}

/// Forward intersection of every ray of one point, each weighted by its own lateral σ at the
/// point, with the covariance of the result.
///
/// **Estimate.** Each ray `i` (origin `oᵢ`, direction `dᵢ`) gets the weight `wᵢ = 1/sᵢ²`,
/// `sᵢ² = tr(C_pos,i)/3 + rᵢ²·(tr(C_att,i)/3 + σ_px²/f²)` (its lateral variance at the range
/// `rᵢ` of an unweighted first solution); the point solves `Σ wᵢ Pᵢ (x − oᵢ) = 0` with
/// `Pᵢ = I − dᵢdᵢᵀ`.
///
/// **Covariance** (a sandwich: the weights need not be optimal). Each ray's 8 inputs (camera
/// pose error as in [`locate_with_covariance`], then the pixel) are propagated by central
/// differences of the solution with that one ray moved (steps 1 cm, 100 µrad, 0.1 px).
/// Pixels are independent between rays (with the camera's
/// interior σ, [`CameraModel::pixel_covariance_px2`]); the pose errors of two exposures are
/// correlated by `exp(−|tᵢ − tⱼ|/τ)` with `τ = correlation_time_ns` (a Gauss–Markov POS,
/// the cross-covariance `ρᵢⱼ·Sᵢ·Sⱼ` with `S` the symmetric square roots, which keeps the joint
/// covariance positive semi-definite), or independent when `None`. Correlated POS errors
/// largely cancel in the parallax that fixes a multi-ray height: treating them as independent
/// over-states its σ.
///
/// **Cost.** Linear in the number of rays for the estimate and the covariance: the correlated
/// cross-covariance over all pairs is summed by the exponential kernel's recursion in time order
/// (see `correlated_cross_sum`), not pair by pair. The spread angle skips the pairs a bound
/// rules out (see `spread_angle_rad`: O(n log n) for rays along a pass, O(n²) dot products at
/// worst, for rays spread evenly around their mean; exact either way).
///
/// Errors: fewer than two rays, rays spread by less than `min_angle_rad`, a point behind a ray.
pub fn intersect_rays_with_covariance(
    ell: &Ellipsoid,
    obs: &[RayObservation<'_>],
    times_ns: &[i64],
    correlation_time_ns: Option<i64>,
    min_angle_rad: f64,
) -> Result<MultiRayFix, IntersectError> {
    let n = obs.len();
    if n < 2 || times_ns.len() != n {
        return Err(IntersectError::TooFewRays { rays: n });
    }
    let frames: Vec<_> = obs
        .iter()
        .map(|o| {
            let (lat, lon, _) = ecef_to_geodetic(ell, &o.pose.position_ecef_m);
            ecef_from_ned(lat, lon)
        })
        .collect();
    let rays =
        obs.iter().zip(&frames).map(|(o, f)| o.ray(f, None, 0.0)).collect::<Result<Vec<_>, _>>()?;
    let dirs: Vec<Vector3<f64>> = rays.iter().map(|r| r.1.into_inner()).collect();
    let spread = spread_angle_rad(&dirs);
    if spread < min_angle_rad {
        return Err(IntersectError::ParallelRays { angle_rad: spread });
    }
    // Origins relative to the first, so no digits cancel against the ECEF coordinates.
    let r0 = rays[0].0;
    let proj = |d: &Unit<Vector3<f64>>| Matrix3::identity() - d.into_inner() * d.transpose();
    let normal = |w: &[f64]| {
        let mut a = Matrix3::zeros();
        let mut b = Vector3::zeros();
        for ((o, d), wi) in rays.iter().zip(w) {
            let p = proj(d) * *wi;
            a += p;
            b += p * (o - r0);
        }
        (a, b)
    };
    let solve = |a: &Matrix3<f64>, b: &Vector3<f64>| {
        a.try_inverse().map(|ai| ai * b).ok_or(IntersectError::TooFewRays { rays: n })
    };
    let (a, b) = normal(&vec![1.0; n]);
    let x0 = solve(&a, &b)?;
    let w: Vec<f64> = obs
        .iter()
        .zip(&rays)
        .map(|(o, (org, _))| {
            let c = &o.pose_covariance;
            let range = (x0 - (org - r0)).norm();
            let ang = (c[(3, 3)] + c[(4, 4)] + c[(5, 5)]) / 3.0
                + (o.pixel_sigma_px / o.camera.focal_length_px).powi(2);
            let s2 = (c[(0, 0)] + c[(1, 1)] + c[(2, 2)]) / 3.0 + range * range * ang;
            if s2 > 0.0 && s2.is_finite() { 1.0 / s2 } else { 1.0 }
        })
        .collect();
    let (a, b) = normal(&w);
    let x = solve(&a, &b)?;
    for (i, (o, d)) in rays.iter().enumerate() {
        if (x - (o - r0)).dot(d) <= 0.0 {
            return Err(IntersectError::BehindRay { ray: u8::try_from(i + 1).unwrap_or(u8::MAX) });
        }
    }
    let point = r0 + x;
    let (lat, lon, _) = ecef_to_geodetic(ell, &point);
    let ned_from_ecef = ecef_from_ned(lat, lon).inverse();
    // Jacobian of the solution with respect to each ray's 8 inputs (only that ray moved).
    const STEPS: [f64; 8] = [1e-2, 1e-2, 1e-2, 1e-4, 1e-4, 1e-4, 1e-1, 1e-1];
    let mut pose_g = Vec::with_capacity(n); // J_pose,i · S_i (3×6)
    let mut cov = Matrix3::zeros();
    for (i, o) in obs.iter().enumerate() {
        let (oi, di) = &rays[i];
        let pi = proj(di) * w[i];
        let mut jac = SMatrix::<f64, 3, 8>::zeros();
        for (k, h) in STEPS.iter().enumerate() {
            let moved = |sign: f64| -> Result<Vector3<f64>, IntersectError> {
                let (om, dm) = o.ray(&frames[i], Some(k), sign * h)?;
                let pm = proj(&dm) * w[i];
                let am = a - pi + pm;
                let bm = b - pi * (oi - r0) + pm * (om - r0);
                solve(&am, &bm)
            };
            let col = ned_from_ecef * (moved(1.0)? - moved(-1.0)?) / (2.0 * h);
            jac.set_column(k, &col);
        }
        let jp = jac.fixed_view::<3, 2>(0, 6).into_owned();
        cov +=
            jp * o.camera.pixel_covariance_px2(o.u_px, o.v_px, o.pixel_sigma_px) * jp.transpose();
        let c = o.pose_covariance;
        let eig = nalgebra::SymmetricEigen::new((c + c.transpose()) / 2.0);
        let sqrt = eig.eigenvectors
            * SMatrix::<f64, 6, 6>::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0).sqrt()))
            * eig.eigenvectors.transpose();
        pose_g.push(jac.fixed_view::<3, 6>(0, 0).into_owned() * sqrt);
    }
    for g in &pose_g {
        cov += g * g.transpose();
    }
    if let Some(tau) = correlation_time_ns.filter(|t| *t > 0) {
        let cross = correlated_cross_sum(&pose_g, times_ns, tau);
        cov += cross + cross.transpose();
    }
    let rms_miss =
        (rays.iter().map(|(o, d)| (proj(d) * (x - (o - r0))).norm_squared()).sum::<f64>()
            / n as f64)
            .sqrt();
    Ok(MultiRayFix {
        point_ecef_m: point,
        covariance_ned_m2: cov,
        rays: n,
        rms_miss_m: rms_miss,
        spread_angle_rad: spread,
    })
}

/// Largest angle between two of the directions (rad): `acos` of the smallest dot product of two
/// directions, which is the largest of the pairwise `acos(dᵢ·dⱼ)` (acos decreases), with one
/// `acos` per improvement instead of one per pair.
///
/// Pairs that cannot hold the smallest dot product are skipped, exactly: with `c` the unit mean
/// direction and `θᵢ` the angle of ray `i` from it, the angle between rays `i` and `j` is at most
/// `θᵢ + θⱼ` (triangle inequality on the sphere). The rays are visited by decreasing `θ`, the
/// pairs of the farthest ray first give a spread `s`, and a pair with `θᵢ + θⱼ < s − 10⁻⁹` is
/// skipped, as is every later one (their bound only decreases). The margin covers the rounding
/// of `θ` (atan2, ~10⁻¹⁵ rad) and of the dot products (~10⁻¹⁵, i.e. `10⁻¹⁵/sin s` rad), so
/// the skipped pairs' dot products are not below the smallest: the result is the all-pairs one
/// bit for bit (georef's `multi_ray_reference` test compares). Rays along a pass cost about
/// O(n log n); rays spread evenly around `c` (a full orbit) keep most pairs, O(n²) dot products
/// at worst. Below 10⁻⁴ rad or above π − 10⁻⁴, where the margin argument weakens, and with a
/// non-finite direction, all pairs are compared.
fn spread_angle_rad(dirs: &[Vector3<f64>]) -> f64 {
    const MARGIN_RAD: f64 = 1e-9;
    let acos = |d: f64| d.clamp(-1.0, 1.0).acos();
    let all_pairs = || {
        let mut min_dot = f64::INFINITY;
        for (i, a) in dirs.iter().enumerate() {
            for b in &dirs[i + 1..] {
                min_dot = min_dot.min(a.dot(b));
            }
        }
        if min_dot.is_finite() { acos(min_dot) } else { 0.0 }
    };
    let sum: Vector3<f64> = dirs.iter().sum();
    if dirs.len() < 3 || !sum.iter().all(|v| v.is_finite()) {
        return all_pairs();
    }
    // Any unit vector bounds the pairs; the mean direction bounds them tightly.
    let c = if sum.norm() > 1e-6 { sum.normalize() } else { dirs[0] };
    let mut by_theta: Vec<(f64, usize)> =
        dirs.iter().enumerate().map(|(i, d)| (c.cross(d).norm().atan2(c.dot(d)), i)).collect();
    by_theta.sort_unstable_by(|a, b| b.0.total_cmp(&a.0));
    let far = dirs[by_theta[0].1];
    let mut min_dot =
        by_theta[1..].iter().map(|&(_, j)| far.dot(&dirs[j])).fold(f64::INFINITY, f64::min);
    let mut spread = acos(min_dot);
    if !(1e-4..std::f64::consts::PI - 1e-4).contains(&spread) {
        return all_pairs();
    }
    for (k, &(ta, a)) in by_theta.iter().enumerate().skip(1) {
        let rest = &by_theta[k + 1..];
        if rest.first().is_none_or(|&(tb, _)| ta + tb < spread - MARGIN_RAD) {
            break;
        }
        let da = dirs[a];
        for &(tb, b) in rest {
            if ta + tb < spread - MARGIN_RAD {
                break;
            }
            let d = da.dot(&dirs[b]);
            if d < min_dot {
                min_dot = d;
                spread = acos(d);
            }
        }
    }
    spread
}

/// `Σ_{i<j} ρᵢⱼ·Gᵢ·Gⱼᵀ` over every pair of rays with `ρᵢⱼ = exp(−|tᵢ − tⱼ|/τ)`, in O(n): with
/// the rays in time order the kernel factorises, `ρᵢⱼ = Π_{i≤k<j} aₖ` with
/// `aₖ = exp(−(tₖ₊₁ − tₖ)/τ)`, so `Hⱼ = Σ_{i<j} ρᵢⱼ·Gᵢ` follows from `Hⱼ₊₁ = aⱼ·(Hⱼ + Gⱼ)` and the
/// sum is `Σⱼ Hⱼ·Gⱼᵀ` (each pair once, as `Gᵢ·Gⱼᵀ` or `Gⱼ·Gᵢᵀ`: the caller adds the transpose).
/// Equal times give `a = 1`; the order among them does not matter.
fn correlated_cross_sum(
    pose_g: &[SMatrix<f64, 3, 6>],
    times_ns: &[i64],
    tau_ns: i64,
) -> Matrix3<f64> {
    let mut order: Vec<usize> = (0..pose_g.len()).collect();
    order.sort_by_key(|&i| times_ns[i]);
    let mut h = SMatrix::<f64, 3, 6>::zeros();
    let mut cross = Matrix3::zeros();
    let mut prev_ns = order.first().map_or(0, |&i| times_ns[i]);
    for &j in &order {
        let gap_ns = times_ns[j].abs_diff(prev_ns);
        h *= (-(gap_ns as f64) / tau_ns as f64).exp();
        cross += h * pose_g[j].transpose();
        h += pose_g[j];
        prev_ns = times_ns[j];
    }
    cross
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geodetic_round_trip_extremes() {
        let ell = Ellipsoid::WGS84;
        for &lat in &[-90.0f64, -89.999, -45.0, 0.0, 1e-9, 30.0, 89.9999, 90.0] {
            for &h in &[-100.0, 0.0, 40.0, 10_000.0, 400_000.0] {
                let p = geodetic_to_ecef(&ell, lat.to_radians(), 0.7, h);
                let (la, lo, hh) = ecef_to_geodetic(&ell, &p);
                assert!((la - lat.to_radians()).abs() < 1e-13, "{lat} {h}");
                if lat.abs() < 90.0 {
                    assert!((lo - 0.7).abs() < 1e-12);
                }
                assert!((hh - h).abs() < 1e-7, "{lat} {h} {hh}");
            }
        }
    }

    #[test]
    fn parallel_rays_rejected() {
        let d = Unit::new_normalize(Vector3::new(1.0, 0.0, 0.0));
        let r = intersect_two_rays(&Vector3::zeros(), &d, &Vector3::new(0.0, 1.0, 0.0), &d, 1e-6);
        assert!(matches!(r, Err(IntersectError::ParallelRays { .. })));
    }
}

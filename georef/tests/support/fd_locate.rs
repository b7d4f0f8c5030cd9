//! The finite-difference `locate_with_covariance` that the analytic one replaced, kept as the
//! reference of `tests/locate_covariance_reference.rs` and the baseline of `benches/locate.rs`
//! (both include this file). Central differences of `locate_pixel` over the 9 parameters,
//! steps 1 cm (position NED), 100 µrad (attitude NED), 0.1 px (u, v), 1 cm (surface height),
//! arithmetic as before.

use georef::attitude::ecef_from_ned;
use georef::camera::CameraModel;
use georef::chain::CameraPose;
use georef::intersect::{Ellipsoid, IntersectError, LocatedPoint, ecef_to_geodetic, locate_pixel};
use nalgebra::{SMatrix, UnitQuaternion, Vector3};

/// Finite-difference steps: position N, E, D; attitude N, E, D; u; v; surface height.
const COV_STEPS: [f64; 9] = [1e-2, 1e-2, 1e-2, 1e-4, 1e-4, 1e-4, 1e-1, 1e-1, 1e-2];

/// `locate_with_covariance` by central finite differences (the former implementation), with the
/// steps scaled by `step_scale` (1 for the former steps).
#[allow(clippy::too_many_arguments)]
pub(crate) fn locate_with_covariance_fd(
    ell: &Ellipsoid,
    camera: &CameraModel,
    pose: &CameraPose,
    pose_covariance: &SMatrix<f64, 6, 6>,
    u_px: f64,
    v_px: f64,
    pixel_sigma_px: f64,
    height_m: f64,
    height_sigma_m: f64,
    step_scale: f64,
) -> Result<LocatedPoint, IntersectError> {
    let point = locate_pixel(ell, camera, pose, u_px, v_px, height_m)?;
    let (lat0, lon0, _) = ecef_to_geodetic(ell, &pose.position_ecef_m);
    let ecef_from_ned0 = ecef_from_ned(lat0, lon0);
    let (lat, lon, _) = ecef_to_geodetic(ell, &point);
    let ned_from_ecef = ecef_from_ned(lat, lon).inverse();
    let eval = |i: usize, sign: f64| -> Result<Vector3<f64>, IntersectError> {
        let h = COV_STEPS[i] * step_scale * sign;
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
                let rot = UnitQuaternion::from_scaled_axis(ecef_from_ned0 * d);
                p.ecef_from_cam = rot * p.ecef_from_cam;
            }
            6 => u += h,
            7 => v += h,
            _ => dh = h,
        }
        locate_pixel(ell, camera, &p, u, v, height_m + dh)
    };
    let mut jac = SMatrix::<f64, 3, 9>::zeros();
    for (i, step) in COV_STEPS.iter().enumerate() {
        let plus = eval(i, 1.0)?;
        let minus = eval(i, -1.0)?;
        let col = ned_from_ecef * (plus - minus) / (2.0 * step * step_scale);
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
        point_ecef_m: point,
        covariance_ned_m2: cov,
        sigma_horizontal_m: (cov[(0, 0)] + cov[(1, 1)]).max(0.0).sqrt(),
        sigma_3d_m: cov.trace().max(0.0).sqrt(),
    })
}

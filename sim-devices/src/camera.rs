//! The camera's interior orientation and the ground → pixel projection (collinearity with
//! Brown–Conrady distortion). podsim's own implementation, independent of the daemon's.
//!
//! Camera frame: optical, x right, y down, z along the line of sight. Pixel coordinates: `u` to the
//! right, `v` down, origin at the outer top-left corner of the image, so the image spans
//! `[0, width] × [0, height]` and the centre of pixel (i, j) is (i + 0.5, j + 0.5). The principal
//! point is the image centre plus `principal_offset_px`.
//!
//! Distortion acts on normalised coordinates `x = X/Z`, `y = Y/Z`, `r² = x² + y²`:
//! `x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)`,
//! `y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y`,
//! then `u = cx + f_px x_d`, `v = cy + f_px y_d` with `f_px = f / pitch`.
//!
//! The radial polynomial is a lens model only up to its fold: beyond the first radius where
//! `d(r·radial)/dr = 1 + 3k1 r² + 5k2 r⁴ + 7k3 r⁶` reaches 0 it turns back, and a point far
//! outside the field of view would land inside the image (a ghost). Points beyond the fold are
//! not projected.

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::scenario::CameraSpec;

/// Interior orientation of the camera in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Image width, px.
    pub width_px: f64,
    /// Image height, px.
    pub height_px: f64,
    /// Focal length in pixels.
    pub f_px: f64,
    /// Principal point, px.
    pub cx_px: f64,
    /// Principal point, px.
    pub cy_px: f64,
    /// Radial distortion coefficients.
    pub k: [f64; 3],
    /// Tangential (decentring) distortion coefficients p1, p2.
    pub p: [f64; 2],
    /// r² of the radial polynomial's fold (∞ when it does not fold within r = 10).
    pub fold_r2: f64,
}

/// Smallest r² in (0, 100] where `1 + 3k1 r² + 5k2 r⁴ + 7k3 r⁶` reaches 0 (∞ if none): a
/// scan in steps of 10⁻⁴ (r ≈ 0.01 near the axis), refined by bisection.
fn fold_r2(k: [f64; 3]) -> f64 {
    let d = |s: f64| 1.0 + 3.0 * k[0] * s + 5.0 * k[1] * s * s + 7.0 * k[2] * s * s * s;
    let step = 1e-4;
    let mut lo = 0.0;
    while lo < 100.0 {
        let hi = lo + step;
        if d(hi) <= 0.0 {
            let (mut a, mut b) = (lo, hi);
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if d(m) > 0.0 { a = m } else { b = m }
            }
            return a;
        }
        lo = hi;
    }
    f64::INFINITY
}

impl CameraModel {
    /// Model of a scenario camera.
    pub fn from_spec(c: &CameraSpec) -> Self {
        Self {
            width_px: f64::from(c.width_px),
            height_px: f64::from(c.height_px),
            f_px: c.focal_length_mm / (c.pixel_pitch_um * 1e-3),
            cx_px: f64::from(c.width_px) / 2.0 + c.principal_offset_px[0],
            cy_px: f64::from(c.height_px) / 2.0 + c.principal_offset_px[1],
            k: [c.k1, c.k2, c.k3],
            p: [c.p1, c.p2],
            fold_r2: fold_r2([c.k1, c.k2, c.k3]),
        }
    }

    /// Pixel of a point given in the camera frame (m). `None` behind the camera or beyond the
    /// distortion polynomial's fold.
    pub fn project_camera_frame(&self, x_cam: &Vector3<f64>) -> Option<Vector2<f64>> {
        if x_cam.z <= 0.0 {
            return None;
        }
        let x = x_cam.x / x_cam.z;
        let y = x_cam.y / x_cam.z;
        let r2 = x * x + y * y;
        if r2 >= self.fold_r2 {
            return None;
        }
        let radial = 1.0 + self.k[0] * r2 + self.k[1] * r2 * r2 + self.k[2] * r2 * r2 * r2;
        let [p1, p2] = self.p;
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        Some(Vector2::new(self.cx_px + self.f_px * xd, self.cy_px + self.f_px * yd))
    }

    /// The same sensor with another focal length, principal point and radial k1, k2 (a zoom
    /// lens at one position; k3 and the tangential terms kept), its fold recomputed.
    pub fn zoomed(&self, f_px: f64, cx_px: f64, cy_px: f64, k1: f64, k2: f64) -> Self {
        let k = [k1, k2, self.k[2]];
        Self { f_px, cx_px, cy_px, k, fold_r2: fold_r2(k), ..*self }
    }

    /// Whether a pixel lies on the sensor.
    pub fn in_image(&self, uv: &Vector2<f64>) -> bool {
        uv.x >= 0.0 && uv.x <= self.width_px && uv.y >= 0.0 && uv.y <= self.height_px
    }
}

/// Exterior orientation of the camera: projection centre and attitude, in ECEF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Projection centre, ECEF m.
    pub centre_ecef_m: Vector3<f64>,
    /// Rotation taking camera-frame components to ECEF components (`R_ecef←cam`).
    pub r_ecef_cam: Matrix3<f64>,
}

impl CameraPose {
    /// Pixel of an ECEF ground point seen from this pose (collinearity), if in front of the camera.
    pub fn project(&self, model: &CameraModel, p_ecef_m: &Vector3<f64>) -> Option<Vector2<f64>> {
        let x_cam = self.r_ecef_cam.transpose() * (p_ecef_m - self.centre_ecef_m);
        model.project_camera_frame(&x_cam)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_beyond_the_fold_are_not_imaged() {
        // k1 = −0.1: d/dr(r + k1 r³) = 1 − 0.3 r² = 0 at r² = 1/0.3.
        assert!((fold_r2([-0.1, 0.0, 0.0]) - 1.0 / 0.3).abs() < 1e-9);
        assert!(fold_r2([0.05, 0.0, 0.0]).is_infinite());
        let m = CameraModel {
            width_px: 1000.0,
            height_px: 1000.0,
            f_px: 500.0,
            cx_px: 500.0,
            cy_px: 500.0,
            k: [-0.1, 0.0, 0.0],
            p: [0.0, 0.0],
            fold_r2: fold_r2([-0.1, 0.0, 0.0]),
        };
        // x = 3.5 lies beyond the fold (r² = 12.25 > 3.33); the polynomial would put it at
        // x_d = 3.5 − 0.1·42.9 = −0.79, u = 107: inside the image, on the wrong side.
        assert!(m.project_camera_frame(&Vector3::new(3.5, 0.0, 1.0)).is_none());
        let uv = m.project_camera_frame(&Vector3::new(0.5, 0.0, 1.0)).unwrap();
        assert!((uv.x - (500.0 + 500.0 * (0.5 - 0.1 * 0.125))).abs() < 1e-9);
    }
}

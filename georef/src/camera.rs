//! Interior orientation: focal length, principal point, Brown–Conrady distortion, pixel ⇄ ray.
//!
//! # Conventions
//!
//! * **Camera (optical) frame**: x right, y down, z along the line of sight (DESIGN §4).
//! * **Pixel coordinates** `(u, v)`: u right, v down, continuous, with the *centre* of the
//!   top-left pixel at `(0, 0)`; the image centre is `((width − 1)/2, (height − 1)/2)`.
//! * **Principal point** `(cx, cy)` in pixel coordinates; the config gives it as an offset
//!   `(x0, y0)` from the image centre in the same axes (x right, y down).
//! * Square pixels; one focal length `f_px` (= `focal_length_mm / pixel_pitch_mm`).
//! * **Brown–Conrady distortion** acts on *normalised* coordinates `x = X/Z`, `y = Y/Z` (the
//!   convention of OpenCV and most calibration tools):
//!
//! ```text
//! r² = x² + y²
//! x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)
//! y_d = y·(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y
//! u = cx + f_px·x_d,   v = cy + f_px·y_d
//! ```
//!
//! Coefficients expressed for photo coordinates in millimetres (`Δx = x̄(K1 r̄² + …)` with `r̄` in
//! mm, as in many photogrammetry texts) convert as `k1 = K1·f_mm²`, `k2 = K2·f_mm⁴`,
//! `k3 = K3·f_mm⁶`, `p1,p2 = P·f_mm` (with the sign of y flipped for a y-up photo frame).
//!
//! Forward distortion is exact; undistortion is Newton's method on the 2×2 system with the
//! analytic Jacobian, iterated until the residual is below 1e-7 px (so the undistorted point is
//! good to ≪ 1e-6 px), failing with [`CameraError::UndistortDiverged`] where the model folds over
//! (outside its valid radius).
//!
//! # Interior-orientation uncertainty
//!
//! A camera model may carry 1σ uncertainties of its own parameters ([`InteriorSigmas`]: an
//! uncalibrated lens's design tolerance, or a calibration's σ). [`CameraModel::pixel_covariance_px2`]
//! turns them into the covariance of the equivalent pixel displacement at a given pixel (each
//! parameter moved by ±σ, the pixel's ray re-projected with the model's own parameters, the
//! parameters taken as independent), so that a located point's σ covers an interior orientation
//! that is only known to its tolerance.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Unit, Vector3};
use serde::{Deserialize, Serialize};

/// Brown–Conrady coefficients (normalised-coordinate convention, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrownConrady {
    /// Radial r² coefficient.
    #[serde(default)]
    pub k1: f64,
    /// Radial r⁴ coefficient.
    #[serde(default)]
    pub k2: f64,
    /// Radial r⁶ coefficient.
    #[serde(default)]
    pub k3: f64,
    /// Tangential (decentring) coefficient 1.
    #[serde(default)]
    pub p1: f64,
    /// Tangential (decentring) coefficient 2.
    #[serde(default)]
    pub p2: f64,
}

impl BrownConrady {
    /// True when all coefficients are zero (the fast path skips the iteration).
    pub fn is_zero(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0 && self.k3 == 0.0 && self.p1 == 0.0 && self.p2 == 0.0
    }

    /// Forward distortion of normalised coordinates (exact).
    #[inline]
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xy = x * y;
        (
            x * radial + 2.0 * self.p1 * xy + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * xy,
        )
    }

    /// Distortion and its Jacobian `[[∂xd/∂x, ∂xd/∂y], [∂yd/∂x, ∂yd/∂y]]`.
    #[inline]
    fn distort_with_jacobian(&self, x: f64, y: f64) -> ((f64, f64), [[f64; 2]; 2]) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r²)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let xy = x * y;
        let d = (
            x * radial + 2.0 * self.p1 * xy + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * xy,
        );
        let cross = 2.0 * xy * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let j = [
            [radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x, cross],
            [cross, radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x],
        ];
        (d, j)
    }

    /// Inverts [`Self::distort`] by Newton iteration until `|distort(x) − (xd, yd)|` is below
    /// `tol` (normalised units).
    pub fn undistort(&self, xd: f64, yd: f64, tol: f64) -> Result<(f64, f64), CameraError> {
        if self.is_zero() {
            return Ok((xd, yd));
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..30 {
            let ((fx, fy), j) = self.distort_with_jacobian(x, y);
            let (rx, ry) = (fx - xd, fy - yd);
            if rx.abs() < tol && ry.abs() < tol {
                return Ok((x, y));
            }
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if det.is_nan() || det <= 0.0 {
                return Err(CameraError::UndistortDiverged { xd, yd });
            }
            x -= (j[1][1] * rx - j[0][1] * ry) / det;
            y -= (-j[1][0] * rx + j[0][0] * ry) / det;
        }
        Err(CameraError::UndistortDiverged { xd, yd })
    }
}

/// Errors of the camera model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// Neither or both of `focal_length_mm` / `focal_length_px` were given.
    #[error("camera config: give exactly one of focal_length_mm and focal_length_px")]
    FocalLengthAmbiguous,
    /// A parameter is out of range (non-finite, non-positive focal length or pitch, empty image).
    #[error("camera config: {field} = {value} is invalid")]
    Invalid {
        /// The config key.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// Newton undistortion failed (the point is outside the distortion model's valid region).
    #[error("undistortion did not converge at normalised ({xd}, {yd})")]
    UndistortDiverged {
        /// Distorted normalised x.
        xd: f64,
        /// Distorted normalised y.
        yd: f64,
    },
}

/// Serde-deserialisable interior orientation, units in the names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width (px).
    pub image_width_px: u32,
    /// Image height (px).
    pub image_height_px: u32,
    /// Pixel pitch (µm), needed with `focal_length_mm`.
    #[serde(default)]
    pub pixel_pitch_um: Option<f64>,
    /// Focal length (mm); give this or `focal_length_px`.
    #[serde(default)]
    pub focal_length_mm: Option<f64>,
    /// Focal length (px); give this or `focal_length_mm`.
    #[serde(default)]
    pub focal_length_px: Option<f64>,
    /// Principal point minus image centre `(x0, y0)` in pixel axes (x right, y down), px.
    #[serde(default)]
    pub principal_point_offset_px: [f64; 2],
    /// Lens distortion.
    #[serde(default)]
    pub distortion: BrownConrady,
    /// 1σ uncertainties of the interior orientation (`[camera.sigma]`; default: exact).
    #[serde(default, skip_serializing_if = "InteriorSigmas::is_zero")]
    pub sigma: InteriorSigmas,
}

/// 1σ uncertainties of the interior orientation, taken as independent (all zero: known exactly).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InteriorSigmas {
    /// Focal length σ (px).
    #[serde(default)]
    pub focal_length_px: f64,
    /// Principal point σ in u and v (px).
    #[serde(default)]
    pub principal_point_px: [f64; 2],
    /// σ of the Brown–Conrady coefficients `[k1, k2, k3, p1, p2]`.
    #[serde(default)]
    pub distortion: [f64; 5],
}

impl InteriorSigmas {
    /// True when every σ is zero (the interior orientation is taken as exact).
    pub fn is_zero(&self) -> bool {
        self.focal_length_px == 0.0
            && self.principal_point_px == [0.0; 2]
            && self.distortion == [0.0; 5]
    }

    /// The first σ that is negative or not finite, named as in the config.
    pub fn invalid(&self) -> Option<(&'static str, f64)> {
        let d = self.distortion;
        [
            ("focal_length_px", self.focal_length_px),
            ("principal_point_px", self.principal_point_px[0]),
            ("principal_point_px", self.principal_point_px[1]),
            ("distortion (k1)", d[0]),
            ("distortion (k2)", d[1]),
            ("distortion (k3)", d[2]),
            ("distortion (p1)", d[3]),
            ("distortion (p2)", d[4]),
        ]
        .into_iter()
        .find(|(_, v)| !(v.is_finite() && *v >= 0.0))
    }
}

/// A calibrated pinhole camera with Brown–Conrady distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Focal length (px).
    pub focal_length_px: f64,
    /// Principal point u (px).
    pub cx_px: f64,
    /// Principal point v (px).
    pub cy_px: f64,
    /// Image width (px).
    pub width_px: u32,
    /// Image height (px).
    pub height_px: u32,
    /// Lens distortion.
    pub distortion: BrownConrady,
    /// 1σ uncertainties of the parameters above (zero unless set with
    /// [`Self::with_interior_sigma`] or a config's `sigma`).
    pub interior_sigma: InteriorSigmas,
}

/// Residual at which undistortion stops, in pixels.
pub const UNDISTORT_TOLERANCE_PX: f64 = 1e-7;

impl CameraModel {
    /// Builds a model from explicit values.
    pub fn new(
        focal_length_px: f64,
        cx_px: f64,
        cy_px: f64,
        width_px: u32,
        height_px: u32,
        distortion: BrownConrady,
    ) -> Result<Self, CameraError> {
        if !(focal_length_px.is_finite() && focal_length_px > 0.0) {
            return Err(CameraError::Invalid { field: "focal_length_px", value: focal_length_px });
        }
        for (field, value) in [("cx_px", cx_px), ("cy_px", cy_px)] {
            if !value.is_finite() {
                return Err(CameraError::Invalid { field, value });
            }
        }
        if width_px == 0 || height_px == 0 {
            return Err(CameraError::Invalid { field: "image size", value: 0.0 });
        }
        let d = distortion;
        for (field, value) in [("k1", d.k1), ("k2", d.k2), ("k3", d.k3), ("p1", d.p1), ("p2", d.p2)]
        {
            if !value.is_finite() {
                return Err(CameraError::Invalid { field, value });
            }
        }
        Ok(Self {
            focal_length_px,
            cx_px,
            cy_px,
            width_px,
            height_px,
            distortion,
            interior_sigma: InteriorSigmas::default(),
        })
    }

    /// The same camera with these interior-orientation σ; refuses a negative or non-finite σ.
    pub fn with_interior_sigma(mut self, sigma: InteriorSigmas) -> Result<Self, CameraError> {
        if let Some((field, value)) = sigma.invalid() {
            return Err(CameraError::Invalid { field, value });
        }
        self.interior_sigma = sigma;
        Ok(self)
    }

    /// Covariance (px²) of the pixel `(u, v)` as a measurement: `pixel_sigma_px²·I` plus the
    /// displacement the interior-orientation σ ([`Self::interior_sigma`]) cause there. For each
    /// parameter with a σ, the ray through the pixel is computed with that parameter moved by
    /// ±σ and re-projected (undistorted normalised coordinates × f) with the model's own
    /// parameters; half the difference is that parameter's 1σ displacement.
    pub fn pixel_covariance_px2(&self, u_px: f64, v_px: f64, pixel_sigma_px: f64) -> Matrix2<f64> {
        let mut cov = Matrix2::identity() * (pixel_sigma_px * pixel_sigma_px);
        let s = &self.interior_sigma;
        if s.is_zero() {
            return cov;
        }
        // Normalised undistorted coordinates of the pixel's ray with a perturbed model.
        let xy = |m: &CameraModel| -> Option<[f64; 2]> {
            let xd = (u_px - m.cx_px) / m.focal_length_px;
            let yd = (v_px - m.cy_px) / m.focal_length_px;
            let (x, y) = m.distortion.undistort(xd, yd, 1e-12).ok()?;
            Some([x, y])
        };
        let sig = [
            s.focal_length_px,
            s.principal_point_px[0],
            s.principal_point_px[1],
            s.distortion[0],
            s.distortion[1],
            s.distortion[2],
            s.distortion[3],
            s.distortion[4],
        ];
        for (i, &sg) in sig.iter().enumerate() {
            if sg == 0.0 {
                continue;
            }
            let moved = |h: f64| {
                let mut m = *self;
                match i {
                    0 => m.focal_length_px += h,
                    1 => m.cx_px += h,
                    2 => m.cy_px += h,
                    3 => m.distortion.k1 += h,
                    4 => m.distortion.k2 += h,
                    5 => m.distortion.k3 += h,
                    6 => m.distortion.p1 += h,
                    _ => m.distortion.p2 += h,
                }
                xy(&m)
            };
            // A perturbation that folds the model over at this pixel: the displacement is not
            // bounded by the linearisation; take it as a whole image diagonal.
            let d = match (moved(sg), moved(-sg)) {
                (Some(p), Some(m)) => [
                    (p[0] - m[0]) / 2.0 * self.focal_length_px,
                    (p[1] - m[1]) / 2.0 * self.focal_length_px,
                ],
                _ => {
                    let diag = f64::from(self.width_px).hypot(f64::from(self.height_px));
                    [diag, diag]
                }
            };
            cov[(0, 0)] += d[0] * d[0];
            cov[(0, 1)] += d[0] * d[1];
            cov[(1, 0)] += d[0] * d[1];
            cov[(1, 1)] += d[1] * d[1];
        }
        cov
    }

    /// Builds a model from its config.
    pub fn from_config(c: &CameraConfig) -> Result<Self, CameraError> {
        let f_px = match (c.focal_length_mm, c.focal_length_px) {
            (Some(mm), None) => {
                let pitch = c
                    .pixel_pitch_um
                    .ok_or(CameraError::Invalid { field: "pixel_pitch_um", value: f64::NAN })?;
                if !(pitch.is_finite() && pitch > 0.0) {
                    return Err(CameraError::Invalid { field: "pixel_pitch_um", value: pitch });
                }
                mm * 1000.0 / pitch
            }
            (None, Some(px)) => px,
            _ => return Err(CameraError::FocalLengthAmbiguous),
        };
        let cx = (f64::from(c.image_width_px) - 1.0) / 2.0 + c.principal_point_offset_px[0];
        let cy = (f64::from(c.image_height_px) - 1.0) / 2.0 + c.principal_point_offset_px[1];
        Self::new(f_px, cx, cy, c.image_width_px, c.image_height_px, c.distortion)?
            .with_interior_sigma(c.sigma)
    }

    /// The same camera with another focal length (zoom), principal point and distortion kept.
    pub fn with_focal_length_px(&self, focal_length_px: f64) -> Result<Self, CameraError> {
        Ok(Self {
            interior_sigma: self.interior_sigma,
            ..Self::new(
                focal_length_px,
                self.cx_px,
                self.cy_px,
                self.width_px,
                self.height_px,
                self.distortion,
            )?
        })
    }

    /// Unit ray in the camera (optical) frame through pixel `(u, v)` (distortion removed).
    #[inline]
    pub fn pixel_to_ray_cam(
        &self,
        u_px: f64,
        v_px: f64,
    ) -> Result<Unit<Vector3<f64>>, CameraError> {
        let xd = (u_px - self.cx_px) / self.focal_length_px;
        let yd = (v_px - self.cy_px) / self.focal_length_px;
        let (x, y) =
            self.distortion.undistort(xd, yd, UNDISTORT_TOLERANCE_PX / self.focal_length_px)?;
        Ok(Unit::new_normalize(Vector3::new(x, y, 1.0)))
    }

    /// The ray of [`Self::pixel_to_ray_cam`] (the same vector) and its derivatives with respect
    /// to `u` and `v` (columns, camera frame, per px).
    ///
    /// The undistorted normalised point `(x, y)` solves `distort(x, y) = ((u − cx)/f, (v − cy)/f)`;
    /// by the implicit function theorem its derivative is the inverse of the distortion's
    /// Jacobian at the solution, divided by `f`. The unit ray `m/|m|`, `m = (x, y, 1)`, adds
    /// `(I − r·rᵀ)/|m|`. Fails where [`Self::pixel_to_ray_cam`] does, and where the
    /// distortion's Jacobian is singular at the solution (a fold of the model).
    pub fn pixel_to_ray_cam_with_jacobian(
        &self,
        u_px: f64,
        v_px: f64,
    ) -> Result<(Unit<Vector3<f64>>, Matrix3x2<f64>), CameraError> {
        let f = self.focal_length_px;
        let xd = (u_px - self.cx_px) / f;
        let yd = (v_px - self.cy_px) / f;
        let (x, y) = self.distortion.undistort(xd, yd, UNDISTORT_TOLERANCE_PX / f)?;
        let m = Vector3::new(x, y, 1.0);
        let ray = Unit::new_normalize(m);
        let inv = if self.distortion.is_zero() {
            Matrix2::identity()
        } else {
            let (_, j) = self.distortion.distort_with_jacobian(x, y);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !(det.is_finite() && det > 0.0) {
                return Err(CameraError::UndistortDiverged { xd, yd });
            }
            Matrix2::new(j[1][1], -j[0][1], -j[1][0], j[0][0]) / det
        };
        let dm = Matrix3x2::new(inv[(0, 0)], inv[(0, 1)], inv[(1, 0)], inv[(1, 1)], 0.0, 0.0) / f;
        let r = ray.into_inner();
        let jac = (Matrix3::identity() - r * r.transpose()) * dm / m.norm();
        Ok((ray, jac))
    }

    /// Pixel of a point given in the camera (optical) frame; `None` if it is not in front of the
    /// camera (`z ≤ 0`). The pixel may lie outside the image; see [`Self::contains`].
    #[inline]
    pub fn cam_point_to_pixel(&self, p_cam: &Vector3<f64>) -> Option<[f64; 2]> {
        if p_cam.z.is_nan() || p_cam.z <= 0.0 {
            return None;
        }
        let (xd, yd) = self.distortion.distort(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        Some([self.cx_px + self.focal_length_px * xd, self.cy_px + self.focal_length_px * yd])
    }

    /// Whether a pixel lies on the sensor (pixel edges at −0.5 and size − 0.5).
    pub fn contains(&self, u_px: f64, v_px: f64) -> bool {
        u_px >= -0.5
            && v_px >= -0.5
            && u_px <= f64::from(self.width_px) - 0.5
            && v_px <= f64::from(self.height_px) - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pod_camera(d: BrownConrady) -> CameraModel {
        // DESIGN §1: 1920×1080, 5.5 µm pitch, f = 17 mm.
        CameraModel::from_config(&CameraConfig {
            image_width_px: 1920,
            image_height_px: 1080,
            pixel_pitch_um: Some(5.5),
            focal_length_mm: Some(17.0),
            focal_length_px: None,
            principal_point_offset_px: [3.0, -2.0],
            distortion: d,
            sigma: Default::default(),
        })
        .unwrap()
    }

    #[test]
    fn focal_length_from_mm() {
        let c = pod_camera(BrownConrady::default());
        // 17 mm / 5.5 µm = 3090.909… px; centre (959.5, 539.5) + offset.
        assert!((c.focal_length_px - 3_090.909_090_909_091).abs() < 1e-9);
        assert_eq!((c.cx_px, c.cy_px), (962.5, 537.5));
    }

    #[test]
    fn hand_computed_distortion() {
        // x = 0.1, y = 0.05: r² = 0.0125; k1 = −0.2 → radial = 1 − 0.0025 = 0.9975;
        // p1 = 0.001: Δx = 2·0.001·0.005 = 1e-5, Δy = 0.001·(0.0125 + 0.005) = 1.75e-5.
        let d = BrownConrady { k1: -0.2, p1: 0.001, ..Default::default() };
        let (xd, yd) = d.distort(0.1, 0.05);
        assert!((xd - (0.09975 + 1e-5)).abs() < 1e-15);
        assert!((yd - (0.049875 + 1.75e-5)).abs() < 1e-15);
    }

    #[test]
    fn undistort_converges_over_the_image() {
        let c = pod_camera(BrownConrady { k1: -0.25, k2: 0.12, k3: -0.03, p1: 4e-4, p2: -3e-4 });
        let mut worst = 0.0f64;
        for i in 0..=24 {
            for j in 0..=12 {
                let (u, v) = (i as f64 * 80.0 - 0.5, j as f64 * 90.0 - 0.5);
                let ray = c.pixel_to_ray_cam(u, v).unwrap();
                let back = c.cam_point_to_pixel(&ray).unwrap();
                worst = worst.max((back[0] - u).abs()).max((back[1] - v).abs());
            }
        }
        assert!(worst < 1e-6, "worst round trip {worst} px");
    }

    #[test]
    fn behind_camera_is_none_and_bad_config_rejected() {
        let c = pod_camera(BrownConrady::default());
        assert!(c.cam_point_to_pixel(&Vector3::new(0.0, 0.0, -1.0)).is_none());
        let bad = CameraConfig {
            image_width_px: 10,
            image_height_px: 10,
            pixel_pitch_um: None,
            focal_length_mm: Some(17.0),
            focal_length_px: Some(100.0),
            principal_point_offset_px: [0.0, 0.0],
            distortion: BrownConrady::default(),
            sigma: Default::default(),
        };
        assert_eq!(CameraModel::from_config(&bad), Err(CameraError::FocalLengthAmbiguous));
    }

    #[test]
    fn folded_model_reports_divergence() {
        // Strong barrel distortion folds over beyond r ≈ 0.7: no inverse there.
        let d = BrownConrady { k1: -1.0, ..Default::default() };
        assert!(d.undistort(0.9, 0.0, 1e-12).is_err());
    }

    #[test]
    fn interior_sigmas_become_the_pixel_displacements_of_the_textbook() {
        // No distortion: a focal length error δf moves a pixel at distance d from the principal
        // point by d·δf/f along the radius; a principal point error moves every pixel by itself;
        // a k1 error moves it by f·x·r²·δk1 (x = d/f normalised, r = x here).
        let cam = pod_camera(BrownConrady::default());
        let f = cam.focal_length_px;
        let (d, px) = (800.0, 0.5);
        let (u, v) = (cam.cx_px + d, cam.cy_px);
        let only = |s: InteriorSigmas| cam.with_interior_sigma(s).unwrap();
        assert_eq!(
            only(InteriorSigmas::default()).pixel_covariance_px2(u, v, px),
            Matrix2::identity() * px * px
        );
        let c = only(InteriorSigmas { focal_length_px: 10.0, ..Default::default() })
            .pixel_covariance_px2(u, v, 0.0);
        // (The ±σ difference is exact to (σ/f)² ≈ 1e-5 relative.)
        assert!((c[(0, 0)].sqrt() - d * 10.0 / f).abs() < 1e-4 * d * 10.0 / f, "{c}");
        assert!(c[(1, 1)].abs() < 1e-12 && c[(0, 1)].abs() < 1e-12);
        let c = only(InteriorSigmas { principal_point_px: [2.0, 3.0], ..Default::default() })
            .pixel_covariance_px2(u, v, 0.0);
        assert!((c[(0, 0)] - 4.0).abs() < 1e-6 && (c[(1, 1)] - 9.0).abs() < 1e-6, "{c}");
        let sk1 = 0.01;
        let c =
            only(InteriorSigmas { distortion: [sk1, 0.0, 0.0, 0.0, 0.0], ..Default::default() })
                .pixel_covariance_px2(u, v, 0.0);
        let x = d / f;
        let expect = f * x * x * x * sk1;
        assert!(
            (c[(0, 0)].sqrt() - expect).abs() < 1e-3 * expect,
            "{} vs {expect}",
            c[(0, 0)].sqrt()
        );
        // At the principal point neither f nor k1 moves anything.
        let c = only(InteriorSigmas {
            focal_length_px: 10.0,
            distortion: [sk1, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        })
        .pixel_covariance_px2(cam.cx_px, cam.cy_px, 0.0);
        assert!(c.norm() < 1e-12);
    }

    #[test]
    fn a_negative_or_nan_interior_sigma_is_refused_by_name() {
        let cam = pod_camera(BrownConrady::default());
        let e = cam
            .with_interior_sigma(InteriorSigmas {
                principal_point_px: [1.0, -1.0],
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("principal_point_px"), "{e}");
        let e = cam
            .with_interior_sigma(InteriorSigmas { focal_length_px: f64::NAN, ..Default::default() })
            .unwrap_err();
        assert!(e.to_string().contains("focal_length_px"), "{e}");
    }
}

//! Per-exposure camera pose in the forms photogrammetry tools import: geodetic position,
//! ω/φ/κ in a local or grid mapping frame, and camera yaw/pitch/roll.
//!
//! # Frames
//!
//! * **Photo frame** (georef's [`georef::collinearity`]): x right, y up in the image, z out of
//!   the back of the camera (the camera looks along −z).
//! * **Local ENU** at the camera centre: x east, y true north, z up (ellipsoid normal).
//! * **Grid** frame of a transverse Mercator zone (UTM): x grid east, y grid north, z up. Grid
//!   north lies at bearing γ (meridian convergence) clockwise from true north, so a vector's
//!   grid coordinates are `Rz(γ)` times its ENU ones and `R_grid = Rz(γ) · R_enu`, with `Rz`
//!   the right-handed rotation about up. Scale and the
//!   curvature between images do not change a rotation and are not applied (the usual
//!   per-image tangent-plane approximation of POS-derived ω/φ/κ).
//!
//! # ω/φ/κ
//!
//! `R = map_from_photo = Rx(ω)·Ry(φ)·Rz(κ)` ([`OpkConvention::OmegaPhiKappa`]): the
//! convention Pix4D, Metashape and Applanix POSPac document for "omega, phi, kappa". A nadir
//! image whose top points north (true north for ENU, grid north for grid) has ω = φ = κ = 0;
//! top pointing east gives κ = −90°; looking 10° forward of nadir (top north) gives ω = +10°.
//!
//! # Yaw/pitch/roll (OpenDroneMap `geo.txt`)
//!
//! ODM's own convention, as its code reads `geo.txt` (`opendm/geo.py` takes columns 5–7 as yaw,
//! pitch, roll in degrees; `opendm/photo.py` `compute_opk` turns them into ω/φ/κ without the
//! DJI `90 + pitch` fix it applies to XMP gimbal tags). Camera body axes: x toward the image
//! top, y image right, z along the line of sight (ODM's `cbb`: image x/y swapped, z flipped);
//! `R_ned_from_body = Rz(yaw)·Ry(pitch)·Rx(roll)` (Bäumker's `cnb`). A nadir image whose top
//! points north is (0, 0, 0); top east is yaw = 90°; pitch = +90° looks at the horizon ahead
//! (toward the image top's azimuth). A near-nadir camera is far from the singularity (pitch
//! ±90°), so its angles are as steady as the camera.

use georef::attitude::ecef_from_enu;
use georef::chain::CameraPose;
use georef::collinearity::{ExteriorOrientation, MappingFrame, OpkConvention};
use georef::intersect::{Ellipsoid, ecef_to_geodetic};
use georef::projection::{TransverseMercator, Zone};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use podd_core::fusion::engine::ExposureEo;

/// What an export needs of one exposure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExportEo {
    /// Frame number.
    pub frame: u64,
    /// Mid-exposure GPS time, ns.
    pub mid_gps_ns: i64,
    /// Perspective centre, ECEF m.
    pub camera_ecef_m: [f64; 3],
    /// Optical frame (x right, y down, z line of sight) → ECEF, `[w, x, y, z]`.
    pub ecef_from_cam_wxyz: [f64; 4],
    /// Position σ north, east, down (m), from the EO covariance diagonal.
    pub position_sigma_ned_m: [f64; 3],
    /// The EO's 6×6 pose covariance (position error in local NED, m², then attitude error as a
    /// rotation vector in local NED, rad²), as [`ExposureEo::covariance`].
    pub covariance: [[f64; 6]; 6],
    /// The engine flagged this EO untrustworthy.
    pub degraded: bool,
}

impl From<&ExposureEo> for ExportEo {
    fn from(eo: &ExposureEo) -> Self {
        Self {
            frame: eo.exposure.frame,
            mid_gps_ns: eo.exposure.mid_gps_ns.ns(),
            camera_ecef_m: eo.camera_ecef_m,
            ecef_from_cam_wxyz: eo.ecef_from_cam_wxyz,
            position_sigma_ned_m: [0, 1, 2].map(|i| eo.covariance[i][i].max(0.0).sqrt()),
            covariance: eo.covariance,
            degraded: eo.flags.degraded,
        }
    }
}

/// Why a recorded `/eo` payload is not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("/eo message: {0}")]
pub struct EoJsonError(String);

impl ExportEo {
    /// From a recorded `/eo` JSON payload (the serialisation of [`ExposureEo`]).
    pub fn from_json(payload: &[u8]) -> Result<Self, EoJsonError> {
        let v: serde_json::Value =
            serde_json::from_slice(payload).map_err(|e| EoJsonError(e.to_string()))?;
        let num = |p: &str| -> Result<f64, EoJsonError> {
            v.pointer(p).and_then(|x| x.as_f64()).ok_or_else(|| EoJsonError(format!("no {p}")))
        };
        let int = |p: &str| -> Result<i64, EoJsonError> {
            v.pointer(p).and_then(|x| x.as_i64()).ok_or_else(|| EoJsonError(format!("no {p}")))
        };
        let frame = v
            .pointer("/exposure/frame")
            .and_then(|x| x.as_u64())
            .ok_or_else(|| EoJsonError("no /exposure/frame".into()))?;
        let c = |i: usize| num(&format!("/camera_ecef_m/{i}"));
        let q = |i: usize| num(&format!("/ecef_from_cam_wxyz/{i}"));
        let s = |i: usize| num(&format!("/covariance/{i}/{i}")).map(|x| x.max(0.0).sqrt());
        let mut covariance = [[0.0; 6]; 6];
        for (r, row) in covariance.iter_mut().enumerate() {
            for (c, x) in row.iter_mut().enumerate() {
                *x = num(&format!("/covariance/{r}/{c}"))?;
            }
        }
        Ok(Self {
            frame,
            mid_gps_ns: int("/exposure/mid_gps_ns")?,
            camera_ecef_m: [c(0)?, c(1)?, c(2)?],
            ecef_from_cam_wxyz: [q(0)?, q(1)?, q(2)?, q(3)?],
            position_sigma_ned_m: [s(0)?, s(1)?, s(2)?],
            covariance,
            degraded: v.pointer("/flags/degraded").and_then(|x| x.as_bool()).unwrap_or(true),
        })
    }

    /// As georef's camera pose.
    pub fn pose(&self) -> CameraPose {
        let [w, x, y, z] = self.ecef_from_cam_wxyz;
        CameraPose {
            position_ecef_m: Vector3::from(self.camera_ecef_m),
            ecef_from_cam: UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, x, y, z)),
        }
    }

    /// Geodetic position on WGS84: (lat rad, lon rad, ellipsoidal height m).
    pub fn geodetic(&self) -> (f64, f64, f64) {
        ecef_to_geodetic(&Ellipsoid::WGS84, &Vector3::from(self.camera_ecef_m))
    }

    /// `map_from_photo` in the local ENU frame at the camera.
    pub fn enu_from_photo(&self) -> Matrix3<f64> {
        let (lat, lon, h) = self.geodetic();
        let frame = MappingFrame::local_enu(&Ellipsoid::WGS84, lat, lon, h);
        ExteriorOrientation::from_pose(&self.pose(), &frame).rotation
    }

    /// ω/φ/κ (rad) in the local ENU frame (true north).
    pub fn opk_enu_rad(&self) -> [f64; 3] {
        opk(self.enu_from_photo())
    }

    /// ω/φ/κ (rad) in the grid frame of `tm` (grid north), and the convergence γ (rad) used.
    pub fn opk_grid_rad(&self, tm: &TransverseMercator) -> Result<([f64; 3], f64), ExportError> {
        let (lat, lon, _) = self.geodetic();
        let f = tm.forward(lat, lon).map_err(|e| ExportError::Projection(e.to_string()))?;
        let grid_from_enu =
            Rotation3::from_axis_angle(&Vector3::z_axis(), f.convergence_rad).into_inner();
        Ok((opk(grid_from_enu * self.enu_from_photo()), f.convergence_rad))
    }

    /// OpenDroneMap camera yaw/pitch/roll (rad), as described in the module docs. At pitch
    /// ±90° (camera level with the horizon) yaw and roll are one rotation: roll is set to 0.
    pub fn odm_yaw_pitch_roll_rad(&self) -> [f64; 3] {
        let (lat, lon, _) = self.geodetic();
        let ecef_from_cam = self.pose().ecef_from_cam.to_rotation_matrix().into_inner();
        let ned_from_enu = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
        let enu_from_ecef = ecef_from_enu(lat, lon).inverse().into_inner();
        // Body x = image top = −optical y, body y = optical x, body z = optical z.
        let cam_from_body = Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let r = ned_from_enu * enu_from_ecef * ecef_from_cam * cam_from_body;
        let s = (-r[(2, 0)]).clamp(-1.0, 1.0);
        let pitch = s.asin();
        if s.abs() > 1.0 - 1e-12 {
            // R = Rz(yaw)·Ry(±90°): roll folded into yaw.
            [(-r[(0, 1)]).atan2(r[(1, 1)]), pitch, 0.0]
        } else {
            [r[(1, 0)].atan2(r[(0, 0)]), pitch, r[(2, 1)].atan2(r[(2, 2)])]
        }
    }

    /// Horizontal and vertical 1σ accuracy (m): `sqrt((σn² + σe²)/2)` and `σd`.
    pub fn accuracy_m(&self) -> (f64, f64) {
        let [n, e, d] = self.position_sigma_ned_m;
        (((n * n + e * e) / 2.0).sqrt(), d)
    }
}

fn opk(r: Matrix3<f64>) -> [f64; 3] {
    let eo = ExteriorOrientation { centre_m: Vector3::zeros(), rotation: r };
    let a = eo.opk(OpkConvention::OmegaPhiKappa);
    [a.omega_rad, a.phi_rad, a.kappa_rad]
}

/// The UTM zone (WGS84) of a point, as a projection.
pub fn utm_for(lat_rad: f64, lon_rad: f64) -> (Zone, TransverseMercator) {
    let z = Zone::utm_for(lat_rad, lon_rad);
    let tm = z.projection(&Ellipsoid::WGS84);
    (z, tm)
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A point could not be projected.
    #[error("projection: {0}")]
    Projection(String),
    /// Writing failed.
    #[error("write: {0}")]
    Io(#[from] std::io::Error),
    /// Nothing to export.
    #[error("no exposures to export")]
    Empty,
    /// The recording could not be read.
    #[error("recording: {0}")]
    Read(String),
}

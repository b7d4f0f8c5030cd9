//! What the fusion engine produces: [`ExposureEo`], one exposure's exterior orientation, and
//! its quality flags.

use georef::camera::{BrownConrady, CameraModel, InteriorSigmas};
use georef::chain::CameraPose;
use nalgebra::{SMatrix, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::exposure::Exposure;
use super::input::PosSample;
use super::integrity::Reasons;
use crate::clock::SyncState;

/// How a stream's value at the exposure was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "beyond_ns")]
pub enum SampleQuality {
    /// Between two samples.
    Interpolated,
    /// Extrapolated this far beyond the nearest sample, within the configured limit.
    Extrapolated(i64),
    /// Extrapolated this far beyond the limit: the value is a guess.
    Stale(i64),
    /// No sample at all.
    Missing,
}

impl SampleQuality {
    /// Stale or missing: the value is a guess.
    pub(super) fn is_bad(self) -> bool {
        matches!(self, SampleQuality::Stale(_) | SampleQuality::Missing)
    }
}

/// Quality flags of one EO.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EoFlags {
    /// POS pose.
    pub pos: SampleQuality,
    /// Gimbal azimuth.
    pub azimuth: SampleQuality,
    /// Gimbal elevation.
    pub elevation: SampleQuality,
    /// POS INS status usable at both bracketing samples.
    pub pos_status_ok: bool,
    /// Whether the POS σ came from a fresh INSSTDEV (else the configured default).
    pub pos_sigma_fresh: bool,
    /// Sync state of the exposure time.
    pub time_state: SyncState,
    /// Anything that makes this EO untrustworthy: stale/missing inputs, bad POS status,
    /// unsynchronised time, a POS time jump, a MARKxPVA disagreement. `degraded` is exactly
    /// `!reasons.is_empty()`.
    pub degraded: bool,
    /// Why it is degraded (empty when it is not).
    #[serde(default)]
    pub reasons: Reasons,
}

/// MARKxPVA compared with the engine's own interpolation at the strobe time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkCheck {
    /// Position difference (m).
    pub position_m: f64,
    /// Attitude difference (rad).
    pub attitude_rad: f64,
}

/// The exterior orientation of one exposure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExposureEo {
    /// Frame number, mid-exposure time and its quality.
    pub exposure: Exposure,
    /// Camera perspective centre, ECEF m.
    pub camera_ecef_m: [f64; 3],
    /// Camera attitude, optical frame → ECEF, quaternion `[w, x, y, z]`.
    pub ecef_from_cam_wxyz: [f64; 4],
    /// Camera pose covariance: position NED (m²) then attitude rotation vector NED (rad²).
    pub covariance: [[f64; 6]; 6],
    /// The interpolated POS solution at mid-exposure (lat/lon/h, NED velocity, angles).
    pub pos: PosSample,
    /// Gimbal angles used (rad).
    pub gimbal_rad: [f64; 2],
    /// Quality flags.
    pub flags: EoFlags,
    /// MARKxPVA cross-check, when the POS reported one for this strobe.
    pub mark_check: Option<MarkCheck>,
    /// The interior orientation at this exposure's zoom, for a zoom camera
    /// ([`super::zoom`]); `None`: the configured fixed camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interior: Option<InteriorUsed>,
}

/// The interior orientation an EO was given: the zoom position at mid-exposure and the
/// lens table's interior orientation there, with its σ (node σ, interpolation error and the
/// position's σ through the lens's slope: `georef::zoom`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InteriorUsed {
    /// Zoom position at mid-exposure, counts (fractional while the lens moves).
    pub zoom_position: f64,
    /// Its 1σ, counts.
    pub zoom_position_sigma: f64,
    /// How it was obtained from the zoom samples.
    pub zoom_quality: SampleQuality,
    /// Focal length, px.
    pub focal_length_px: f64,
    /// Principal point `(cx, cy)`, px (centre of the top-left pixel at 0, 0).
    pub principal_point_px: [f64; 2],
    /// Lens distortion.
    pub distortion: BrownConrady,
    /// 1σ of the parameters above.
    pub sigma: InteriorSigmas,
    /// Focus position at mid-exposure, counts (None: the focus is not polled or its reading
    /// was stale; a lens table with focus then answered at an unknown focus).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focus_position: Option<f64>,
    /// Its 1σ, counts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focus_position_sigma: Option<f64>,
}

impl InteriorUsed {
    /// From the lens model's answer at `zoom_position`.
    pub fn new(
        zoom_position: f64,
        zoom_position_sigma: f64,
        zoom_quality: SampleQuality,
        camera: &CameraModel,
        sigma: InteriorSigmas,
    ) -> Self {
        Self {
            zoom_position,
            zoom_position_sigma,
            zoom_quality,
            focal_length_px: camera.focal_length_px,
            principal_point_px: [camera.cx_px, camera.cy_px],
            distortion: camera.distortion,
            sigma,
            focus_position: None,
            focus_position_sigma: None,
        }
    }

    /// With the focus position `(counts, 1σ)` it was given at (None: none).
    pub fn with_focus(mut self, focus: Option<(f64, f64)>) -> Self {
        self.focus_position = focus.map(|f| f.0);
        self.focus_position_sigma = focus.map(|f| f.1);
        self
    }

    /// The camera model: `base`'s image size with this interior orientation and σ (`base`
    /// itself if the values cannot make a model, which a lens table's answer never gives).
    pub fn camera(&self, base: &CameraModel) -> CameraModel {
        CameraModel::new(
            self.focal_length_px,
            self.principal_point_px[0],
            self.principal_point_px[1],
            base.width_px,
            base.height_px,
            self.distortion,
        )
        .and_then(|c| c.with_interior_sigma(self.sigma))
        .unwrap_or(*base)
    }
}

impl ExposureEo {
    /// The camera pose as georef's type.
    pub fn camera_pose(&self) -> CameraPose {
        let [w, x, y, z] = self.ecef_from_cam_wxyz;
        CameraPose {
            position_ecef_m: Vector3::from(self.camera_ecef_m),
            ecef_from_cam: UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, x, y, z)),
        }
    }

    /// The camera model of this exposure: its zoom's interior orientation when it has one,
    /// else `fixed`.
    pub fn camera_model(&self, fixed: &CameraModel) -> CameraModel {
        self.interior.map_or(*fixed, |i| i.camera(fixed))
    }

    /// The 6×6 pose covariance as a matrix.
    pub fn covariance_matrix(&self) -> SMatrix<f64, 6, 6> {
        SMatrix::from_fn(|r, c| self.covariance[r][c])
    }
}

//! The calibration file podd reads: TOML with a `[chain]` table
//! ([`georef::chain::ChainConfig`] field names: `boresight_rpy_deg`, `lever_arm_m`,
//! `[chain.gimbal]` encoder zero offsets, …), a `[camera]` table
//! ([`georef::camera::CameraConfig`] field names: focal length, principal point offset,
//! `[camera.distortion]`), and a `[sigma]` table with the 1σ of the calibrated values (podd's
//! covariance propagation takes the boresight, lever arm, zero offset and interior σ from it)
//! and the correlations of the eight mounting parameters (`mounting_correlation`), with which
//! podd propagates the mounting as one correlated whole. A parameter the adjustment held fixed
//! with a prior σ (a consider parameter, [`crate::consider`]) has that σ, its consider
//! correlations with the free ones, and its name in `sigma.fixed`; one held fixed as exact has
//! σ 0. The interior parameters are still taken as independent, of each other and of the
//! mounting (their cross-covariances are in the report's `covariance`).
//!
//! A zoom camera's file adds a `[lens]` table: `[[lens.node]]` entries
//! ([`georef::zoom::LensNode`]: `position` on the zoom encoder, `focal_length_px`,
//! `principal_point_offset_px`, `[lens.node.distortion]`, `[lens.node.sigma]`), the interior
//! orientation at each calibrated zoom position, interpolated between them by
//! [`georef::zoom::ZoomLens`]. The image size is the `[camera]` table's. A bad node is refused
//! naming its index and its line in the file.

use georef::camera::CameraConfig;
use georef::chain::ChainConfig;
use georef::zoom::{LensNode, ZoomLens};
use serde::{Deserialize, Serialize};

use crate::calibrate::Calibration;
use crate::error::CalibError;

/// 1σ of the calibrated values, in the units of the config fields (0 = held fixed, not
/// estimated).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSigmas {
    /// Boresight roll, pitch, yaw σ (deg).
    pub boresight_rpy_deg: [f64; 3],
    /// Lever arm σ (m).
    pub lever_arm_m: [f64; 3],
    /// Encoder zero offsets σ azimuth, elevation (deg).
    pub zero_offset_deg: [f64; 2],
    /// Focal length σ (px).
    pub focal_length_px: f64,
    /// Principal point offset σ (px).
    pub principal_point_offset_px: [f64; 2],
    /// k1, k2, k3, p1, p2 σ.
    pub distortion: [f64; 5],
    /// A posteriori σ₀ of the adjustment.
    pub sigma0: f64,
    /// Correlations of the mounting parameters (boresight roll, pitch, yaw, lever arm x, y, z,
    /// azimuth and elevation zero offset: [`georef::chain::MOUNTING_PARAMETERS`]) from the
    /// adjustment; a parameter held fixed has 1 on the diagonal and 0 elsewhere. podd then
    /// propagates the mounting as one correlated whole instead of eight independent σ
    /// (a calibration determines combinations far better than each alone). Absent in files
    /// written before: the σ are then taken as independent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mounting_correlation: Option<[[f64; 8]; 8]>,
    /// Parameters the adjustment held fixed at their starting value whose σ above is their
    /// prior σ and whose correlations with the free ones (`mounting_correlation`) are the
    /// consider treatment's ([`crate::consider`]): the free parameters absorbed part of their
    /// error, so podd's propagation of the mounting as a whole includes it once. Absent: none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fixed: Vec<String>,
}

impl CalibrationSigmas {
    /// The interior-orientation σ, for the camera model's covariance propagation.
    pub fn interior(&self) -> georef::camera::InteriorSigmas {
        georef::camera::InteriorSigmas {
            focal_length_px: self.focal_length_px,
            principal_point_px: self.principal_point_offset_px,
            distortion: self.distortion,
        }
    }
}

/// The mounting parameters' correlation matrix of an adjustment, in the order of
/// [`georef::chain::MOUNTING_PARAMETERS`] (identity rows for the ones it held fixed).
fn mounting_correlation(c: &Calibration) -> [[f64; 8]; 8] {
    let names = georef::chain::MOUNTING_PARAMETERS;
    let at = |n: &str| c.correlation_names.iter().position(|x| x == n);
    std::array::from_fn(|i| {
        std::array::from_fn(|j| match (at(names[i]), at(names[j])) {
            _ if i == j => 1.0,
            (Some(a), Some(b)) => {
                c.correlation.get(a).and_then(|r| r.get(b)).copied().unwrap_or(0.0)
            }
            _ => 0.0,
        })
    })
}

/// The calibration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Kinematic chain.
    pub chain: ChainConfig,
    /// Interior orientation.
    pub camera: CameraConfig,
    /// Uncertainties.
    pub sigma: CalibrationSigmas,
    /// The zoom lens table, for a zoom camera (absent: the `[camera]` interior orientation
    /// holds at every zoom).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lens: Option<LensTable>,
}

/// `[lens]`: a zoom lens's calibrated nodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LensTable {
    /// `[[lens.node]]`, in zoom position order.
    #[serde(rename = "node")]
    pub nodes: Vec<LensNode>,
}

impl LensTable {
    /// The interpolating lens of a camera of this image size (the table's checks:
    /// [`ZoomLens::new`]).
    pub fn zoom_lens(
        &self,
        width_px: u32,
        height_px: u32,
    ) -> Result<ZoomLens, georef::zoom::ZoomLensError> {
        ZoomLens::new(width_px, height_px, self.nodes.clone())
    }
}

/// The 1-based line of the `index`-th (0-based) `[[lens.node]]` header of `text`, if written so.
pub fn lens_node_line(text: &str, index: usize) -> Option<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| {
            let t: String = l.chars().filter(|c| !c.is_whitespace()).collect();
            t.starts_with("[[lens.node]]")
        })
        .nth(index)
        .map(|(i, _)| i + 1)
}

impl CalibrationFile {
    /// From an adjustment result.
    pub fn from_calibration(c: &Calibration) -> Self {
        let s = |name: &str| c.parameters.iter().find(|p| p.name == name).map_or(0.0, |p| p.sigma);
        CalibrationFile {
            chain: c.chain.clone(),
            camera: c.camera.clone(),
            sigma: CalibrationSigmas {
                boresight_rpy_deg: [s("boresight_roll"), s("boresight_pitch"), s("boresight_yaw")],
                lever_arm_m: [s("lever_arm_x"), s("lever_arm_y"), s("lever_arm_z")],
                zero_offset_deg: [s("azimuth_zero_offset"), s("elevation_zero_offset")],
                focal_length_px: s("focal_length"),
                principal_point_offset_px: [s("principal_point_x0"), s("principal_point_y0")],
                distortion: [s("k1"), s("k2"), s("k3"), s("p1"), s("p2")],
                sigma0: c.sigma0_aposteriori,
                mounting_correlation: Some(mounting_correlation(c)),
                fixed: c.parameters.iter().filter(|p| p.fixed).map(|p| p.name.clone()).collect(),
            },
            lens: None,
        }
    }

    /// The mounting's 8×8 covariance in georef's units (rad, m), in the order of
    /// [`georef::chain::MOUNTING_PARAMETERS`], when the file has its correlations.
    pub fn mounting_covariance(&self) -> Option<nalgebra::SMatrix<f64, 8, 8>> {
        let rho = self.sigma.mounting_correlation?;
        let g = &self.sigma;
        Some(georef::chain::mounting_covariance(
            g.boresight_rpy_deg,
            g.lever_arm_m,
            g.zero_offset_deg,
            &rho,
        ))
    }

    /// The zoom lens of the `[lens]` table (`None` without one), with the `[camera]` image
    /// size.
    pub fn zoom_lens(&self) -> Result<Option<ZoomLens>, georef::zoom::ZoomLensError> {
        self.lens
            .as_ref()
            .map(|t| t.zoom_lens(self.camera.image_width_px, self.camera.image_height_px))
            .transpose()
    }

    /// TOML text.
    pub fn to_toml(&self) -> Result<String, CalibError> {
        let body = toml::to_string(self).map_err(|e| CalibError::Output(e.to_string()))?;
        Ok(format!(
            "# podd calibration written by calib (self-calibrating bundle adjustment)\n{body}"
        ))
    }

    /// Parses the TOML text (unknown keys are errors that name the key).
    pub fn from_toml(text: &str) -> Result<Self, CalibError> {
        let f: Self = toml::from_str(text).map_err(|e| CalibError::Output(e.to_string()))?;
        f.validate()?;
        if let Err(e) = f.zoom_lens() {
            let at = match &e {
                georef::zoom::ZoomLensError::Unsorted { index, .. }
                | georef::zoom::ZoomLensError::FocusUnsorted { index, .. }
                | georef::zoom::ZoomLensError::NotMonotone { index, .. }
                | georef::zoom::ZoomLensError::Invalid { index, .. } => {
                    let line = lens_node_line(text, *index)
                        .map_or(String::new(), |l| format!(" (line {l})"));
                    format!("lens.node[{index}]{line}")
                }
                _ => "lens".to_string(),
            };
            return Err(CalibError::Output(format!("calibration file: {at}: {e}")));
        }
        Ok(f)
    }

    /// Refuses a file whose values or σ no adjustment of a real mounting can give (a
    /// boresight of 17 000°, a metre-level lever-arm σ): such a file comes from an
    /// ill-posed calibration ([`crate::determinable`]) and would make podd's every σ
    /// meaningless. The error names the key.
    pub fn validate(&self) -> Result<(), CalibError> {
        let bad = |key: &str, what: String| {
            Err(CalibError::Output(format!(
                "calibration file: {key} = {what}: not a determined calibration"
            )))
        };
        let sig = &self.sigma;
        let all_sigmas = sig
            .boresight_rpy_deg
            .iter()
            .chain(&sig.lever_arm_m)
            .chain(&sig.zero_offset_deg)
            .chain(std::iter::once(&sig.focal_length_px))
            .chain(&sig.principal_point_offset_px)
            .chain(&sig.distortion);
        if let Some(x) = all_sigmas.copied().find(|x| !x.is_finite() || *x < 0.0) {
            return bad("sigma", format!("{x}"));
        }
        for (k, (&v, &s)) in
            self.chain.boresight_rpy_deg.iter().zip(&sig.boresight_rpy_deg).enumerate()
        {
            let key = ["roll", "pitch", "yaw"][k];
            if !v.is_finite() || v.abs() > 10.0 {
                return bad(&format!("chain.boresight_rpy_deg ({key})"), format!("{v} deg"));
            }
            if s > 1.0 {
                return bad(&format!("sigma.boresight_rpy_deg ({key})"), format!("{s} deg"));
            }
        }
        for (k, (&v, &s)) in self.chain.lever_arm_m.iter().zip(&sig.lever_arm_m).enumerate() {
            let key = ["x", "y", "z"][k];
            if !v.is_finite() || v.abs() > 20.0 {
                return bad(&format!("chain.lever_arm_m ({key})"), format!("{v} m"));
            }
            if s > 0.5 {
                return bad(&format!("sigma.lever_arm_m ({key})"), format!("{s} m"));
            }
        }
        for (k, &s) in sig.zero_offset_deg.iter().enumerate() {
            if s > 1.0 {
                let key = ["azimuth", "elevation"][k];
                return bad(&format!("sigma.zero_offset_deg ({key})"), format!("{s} deg"));
            }
        }
        if let Some(name) = sig.fixed.iter().find(|n| {
            !(0..crate::params::N_SYSTEM).any(|i| crate::params::name_and_unit(i).0 == **n)
        }) {
            return bad("sigma.fixed", format!("{name:?}: no such parameter"));
        }
        if let Some(rho) = &sig.mounting_correlation
            && let Err(e) = georef::chain::check_mounting_correlation(rho)
        {
            return bad("sigma.mounting_correlation", e.to_string());
        }
        Ok(())
    }
}

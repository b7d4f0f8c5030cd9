//! The bridge between podd's fusion and the `calib` crate: podd's exposure EOs → the
//! adjustment's exposures, the rig's nominal system → the adjustment's starting values, and a
//! calibration file → the rig's [`PipelineConfig`].
//!
//! Pixel convention: one, podd's — the centre of the top-left pixel is (0, 0) — in the rig's
//! camera model, georef's [`CameraConfig`] and so the calibration file (podsim's corner-origin
//! pixels are converted where the rig reads them).

use calib::ExposureInput;
use calib::output::CalibrationFile;
use georef::Ellipsoid;
use georef::attitude::body_to_local;
use georef::camera::{CameraConfig, CameraError, CameraModel};
use georef::chain::{ChainConfig, GimbalAngles, PosPose};
use nalgebra::Matrix3;

use podd_core::fusion::engine::ExposureEo;

use podd_core::pipeline::PipelineConfig;

/// The nominal system of a rig configuration as calib's starting values: the engine's chain
/// and its camera with the principal point in georef's convention (focal length in px).
pub fn nominal_system(cfg: &PipelineConfig) -> (ChainConfig, CameraConfig) {
    let c = &cfg.camera;
    let camera = CameraConfig {
        image_width_px: c.width_px,
        image_height_px: c.height_px,
        pixel_pitch_um: None,
        focal_length_mm: None,
        focal_length_px: Some(c.focal_length_px),
        // cx = (w − 1)/2 + offset.
        principal_point_offset_px: [
            c.cx_px - (f64::from(c.width_px) - 1.0) / 2.0,
            c.cy_px - (f64::from(c.height_px) - 1.0) / 2.0,
        ],
        distortion: c.distortion,
        sigma: Default::default(),
    };
    (cfg.engine.chain.clone(), camera)
}

/// The nominal system's stated tolerances (the mounting's boresight, lever arm and zero offset
/// σ, the camera's interior σ) as the adjustment's prior σ: a parameter it holds fixed keeps
/// its nominal value and, with a σ > 0, enters every σ of the result as a consider parameter
/// ([`calib::consider`]). All zero for a configuration that states none (taken as exact).
pub fn prior_sigmas(cfg: &PipelineConfig) -> calib::PriorSigmas {
    let o = &cfg.engine.options;
    let i = &cfg.camera.interior_sigma;
    calib::PriorSigmas {
        boresight_rpy_deg: o.boresight_sigma_deg,
        lever_arm_m: o.lever_arm_sigma_m,
        zero_offset_deg: if o.gimbal_present { o.zero_offset_sigma_deg } else { [0.0; 2] },
        focal_length_px: i.focal_length_px,
        principal_point_offset_px: i.principal_point_px,
        distortion: i.distortion,
    }
}

/// An earlier calibration file's σ as the prior σ of a recalibration that starts from it
/// (`podctl calibrate --initial FILE`): what it held exact (σ 0) stays exact.
pub fn prior_sigmas_of_file(cal: &CalibrationFile) -> calib::PriorSigmas {
    let s = &cal.sigma;
    calib::PriorSigmas {
        boresight_rpy_deg: s.boresight_rpy_deg,
        lever_arm_m: s.lever_arm_m,
        zero_offset_deg: s.zero_offset_deg,
        focal_length_px: s.focal_length_px,
        principal_point_offset_px: s.principal_point_offset_px,
        distortion: s.distortion,
    }
}

/// The configuration to fuse with for a self-calibration: the same, but with the mounting and
/// lens taken as exact (no boresight, lever arm, zero offset or interior σ, not `uncalibrated`).
/// The adjustment estimates those parameters, so the EO σ it weights the POS with must be the
/// POS's own, not inflated by the tolerance of what it solves for.
pub fn for_adjustment(cfg: &PipelineConfig) -> PipelineConfig {
    let mut c = cfg.clone();
    let o = &mut c.engine.options;
    o.boresight_sigma_deg = [0.0; 3];
    o.lever_arm_sigma_m = [0.0; 3];
    o.zero_offset_sigma_deg = [0.0; 2];
    o.mounting_correlation = None;
    o.uncalibrated = false;
    c.camera.interior_sigma = georef::camera::InteriorSigmas::default();
    c
}

/// Replace the rig configuration's chain, camera and mounting/interior σ by a calibration file's;
/// its lens table, if it has one, becomes the zoom camera's lens (keeping the configured VISCA
/// link and zoom options, or the defaults).
pub fn apply_calibration(
    cfg: &mut PipelineConfig,
    cal: &CalibrationFile,
) -> Result<(), CameraError> {
    cfg.camera =
        CameraModel::from_config(&cal.camera)?.with_interior_sigma(cal.sigma.interior())?;
    // `CalibrationFile::from_toml` has refused a bad table by node and line already.
    if let Some(lens) =
        cal.zoom_lens().map_err(|_| CameraError::Invalid { field: "lens.node", value: f64::NAN })?
    {
        let (link, options) =
            cfg.zoom.as_ref().map_or_else(Default::default, |z| (z.link, z.options));
        cfg.zoom = Some(podd_core::pipeline::ZoomConfig { lens, link, options });
    }
    cfg.engine.chain = cal.chain.clone();
    let o = &mut cfg.engine.options;
    o.boresight_sigma_deg = cal.sigma.boresight_rpy_deg;
    o.lever_arm_sigma_m = cal.sigma.lever_arm_m;
    o.zero_offset_sigma_deg = cal.sigma.zero_offset_deg;
    o.mounting_correlation = cal.sigma.mounting_correlation;
    // The calibration replaces the nominal beliefs whose tolerance was unstated.
    o.uncalibrated = false;
    Ok(())
}

/// One of podd's exposure EOs as an adjustment exposure: the interpolated POS solution at
/// mid-exposure (as reported), the gimbal angles podd used, and the POS σ from podd's pose
/// covariance (position NED diagonal; attitude block turned into POS body axes). `id` is the
/// exposure id the observations refer to. `None` for degraded EOs (stale or missing inputs,
/// bad POS status, unsynchronised time) or a non-positive σ.
pub fn exposure_input(eo: &ExposureEo, id: u64, strip: u32) -> Option<ExposureInput> {
    // An EO degraded only because the mounting is uncalibrated is what a calibration uses.
    if eo.flags.degraded && eo.flags.reasons != podd_core::fusion::integrity::Reasons::UNCALIBRATED
    {
        return None;
    }
    let p = &eo.pos;
    let q = body_to_local(p.roll_rad, p.pitch_rad, p.azimuth_rad);
    let pos = PosPose::from_geodetic(&Ellipsoid::WGS84, p.lat_rad, p.lon_rad, p.height_m, q);
    let cov = eo.covariance_matrix();
    let pos_sigma_ned_m: [f64; 3] = std::array::from_fn(|k| cov[(k, k)].max(0.0).sqrt());
    let att_ned = Matrix3::from_fn(|r, c| cov[(3 + r, 3 + c)]);
    let r = *pos.ned_from_body.to_rotation_matrix().matrix();
    let att_body = r.transpose() * att_ned * r;
    let att_sigma_body_rad: [f64; 3] = std::array::from_fn(|k| att_body[(k, k)].max(0.0).sqrt());
    if !pos_sigma_ned_m.iter().chain(&att_sigma_body_rad).all(|&s| s.is_finite() && s > 0.0) {
        return None;
    }
    Some(ExposureInput {
        id,
        mid_gps_ns: eo.exposure.mid_gps_ns.ns(),
        strip,
        pos,
        pos_sigma_ned_m,
        att_sigma_body_rad,
        gimbal: GimbalAngles { azimuth_rad: eo.gimbal_rad[0], elevation_rad: eo.gimbal_rad[1] },
    })
}

//! The fusion configuration ([`PipelineConfig`]) a service configuration file describes.

use georef::camera::{CameraError, CameraModel};
use podd_core::pipeline::{PipelineConfig, ZoomConfig};

use crate::service::config::Config;

/// The pipeline configuration of a `podd.toml`: engine (geometry, clock, options), camera, CAN
/// profile, POS line (baud and framing), and the target σ's of `[target]`. A lens table
/// (`[[lens.node]]`, from the file or its calibration) makes the pod a zoom camera
/// ([`PipelineConfig::zoom`]) on the `[devices.camera]` VISCA link (its line speed and the
/// camera's processing time); without a camera device to read the zoom back (the default
/// link, no sample ever), its EOs are then `zoom_stale` (the zoom is unknown), never silently
/// at one focal length.
pub fn from_config(c: &Config) -> Result<PipelineConfig, CameraError> {
    Ok(PipelineConfig {
        engine: c.engine_config(),
        camera: CameraModel::from_config(&c.camera)?,
        zoom: zoom_config(c)?,
        can: c.devices.can.as_ref().map(|d| d.profile).unwrap_or_default(),
        pos_line: protocols::line::LineTiming::new(
            c.devices.pos.baud,
            c.devices.pos.framing.line(),
        ),
        pos_dialect: c.devices.pos.protocol,
        pixel_sigma_px: c.target.pixel_sigma_px,
        ground_height_sigma_m: c.target.height_sigma_m,
        pos_error_correlation_time_ns: c.devices.pos.error_correlation_time_s.as_ref().and_then(
            |t| {
                let tau_s = t.iter().copied().filter(|x| *x > 0.0).fold(f64::INFINITY, f64::min);
                tau_s.is_finite().then(|| (tau_s * 1e9).round() as i64)
            },
        ),
    })
}

/// The zoom camera of a configuration's lens table (validated by `Config::validate`, which
/// names the bad node; a table that fails here anyway is reported as the `lens.node` key).
fn zoom_config(c: &Config) -> Result<Option<ZoomConfig>, CameraError> {
    let Some(table) = &c.lens else { return Ok(None) };
    let lens = table
        .zoom_lens(c.camera.image_width_px, c.camera.image_height_px)
        .map_err(|_| CameraError::Invalid { field: "lens.node", value: f64::NAN })?;
    let link = c.devices.camera.as_ref().map(|d| d.link()).unwrap_or_default();
    Ok(Some(ZoomConfig { lens, link, options: Default::default() }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_config_maps_field_by_field() {
        let text = include_str!("../../podd.example.toml");
        let c = crate::service::config::parse(text, "podd.example.toml").unwrap();
        let p = from_config(&c).unwrap();
        assert_eq!(p.pos_line.baud(), 230_400);
        // 8N1: 10 bits a byte; an 8E1 port's 11 reach the pipeline.
        assert_eq!(p.pos_line.duration_ns(1), 43_403);
        let mut c8e1 = c.clone();
        c8e1.devices.pos.framing = crate::service::config::Framing {
            parity: crate::service::config::Parity::Even,
            ..c.devices.pos.framing
        };
        let p = from_config(&c8e1).unwrap();
        // 1000 bytes: 11 000 bits / 230 400 baud = 47.743 ms, 4.34 ms more than 8N1.
        assert_eq!(p.pos_line.duration_ns(1000), 47_743_056);
        // 35 mm / 3.76 µm.
        assert!((p.camera.focal_length_px - 35.0e3 / 3.76).abs() < 1e-9);
        assert_eq!(p.can.trigger_node, 16);
        assert_eq!(p.engine.options.exposure.frame_period_ns, 500_000_000);
        assert_eq!(p.engine.chain.lever_arm_m, [0.12, -0.03, 0.25]);
    }
}

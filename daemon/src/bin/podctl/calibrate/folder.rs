//! `podctl calibrate --data FOLDER` for a `podsim emit` folder (or any folder in its layout):
//! the nominal system from its `scenario.toml`, podd's EOs from its raw streams. Needs the
//! `sim-rig` feature (the scenario format is podsim's).

use std::path::Path;

use anyhow::{Context, ensure};
use calib::io::PixelOrigin;
use podd::calibration::nominal_system;
use podd_core::pipeline::{Pipeline, PipelineConfig};
use podd_rig::replay::load_emit_folder;
use podsim::scenario::Scenario;

use super::fused::{FusedData, pos_correlation_times};

/// The scenario, the rig configuration to fuse with and the nominal tolerances (prior σ) of a
/// podsim folder.
fn folder_config(dir: &Path) -> anyhow::Result<(Scenario, PipelineConfig, calib::PriorSigmas)> {
    let s = podd_rig::replay::folder_scenario(dir)
        .with_context(|| format!("{} is not a podsim emit folder", dir.display()))?;
    let cfg = podd_rig::config::from_scenario(&s, false)?;
    let prior = podd::calibration::prior_sigmas(&cfg);
    Ok((s, podd::calibration::for_adjustment(&cfg), prior))
}

/// Runs podd's pipeline over the folder; returns the EOs.
fn fuse(
    dir: &Path,
    cfg: &PipelineConfig,
) -> anyhow::Result<Vec<podd_core::fusion::engine::ExposureEo>> {
    let events = load_emit_folder(dir)?;
    let mut p = Pipeline::new(cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    let bar = crate::progress::items(events.len() as u64, "fusing raw streams");
    let eos = p.run_to_eos(events.iter().enumerate().map(|(i, ev)| {
        if i % 4096 == 0 {
            bar.set_position(i as u64);
        }
        ev
    }));
    bar.finish_and_clear();
    Ok(eos)
}

/// The lens table `podctl calibrate --zoom` starts from for a podsim folder. The rig
/// configuration's table is podsim's true lens (podd_rig gives podd a calibrated pod), so the
/// integrator's belief is made from the nominal camera as the scenario's `[nominal]` states it:
/// every node's f scaled by the nominal over the true `[camera]` focal length, the principal
/// point offset and distortion the nominal camera's at every node (a lens data sheet gives no
/// per-zoom values), σ 0.
fn nominal_lens(
    truth: &georef::zoom::ZoomLens,
    scenario: &Scenario,
    nominal: &georef::camera::CameraConfig,
) -> Option<georef::zoom::ZoomLens> {
    let true_f_px = scenario.camera.focal_length_mm / (scenario.camera.pixel_pitch_um * 1e-3);
    let scale = nominal.focal_length_px? / true_f_px;
    // One node per zoom position (a focus-indexed truth table gives its lowest focus column):
    // the calibration across zoom solves one interior per held zoom step.
    let mut seen = std::collections::BTreeSet::new();
    let nodes = truth
        .nodes()
        .iter()
        .filter(|n| seen.insert(n.position))
        .map(|n| georef::zoom::LensNode {
            position: n.position,
            focus: None,
            focal_length_px: n.focal_length_px * scale,
            principal_point_offset_px: nominal.principal_point_offset_px,
            distortion: nominal.distortion,
            sigma: Default::default(),
        })
        .collect();
    let (w, h) = truth.image_size_px();
    georef::zoom::ZoomLens::new(w, h, nodes).ok()
}

/// A podsim folder's nominal system (its scenario) and podd's EOs, id = podd's frame number.
/// `pos_correlation_time`: the `--pos-correlation-time` values, if given (else the scenario's
/// `[pos.errors]` τ).
pub(super) fn load(
    dir: &Path,
    frame_offset: Option<i64>,
    pos_correlation_time: Option<&[f64]>,
) -> anyhow::Result<FusedData> {
    ensure!(frame_offset.is_none(), "--frame-offset applies to recordings only");
    let (scenario, cfg, prior_sigma) = folder_config(dir)?;
    let e = &scenario.pos.errors;
    let scenario_tau_s =
        [&e.north_m, &e.east_m, &e.down_m, &e.roll_deg, &e.pitch_deg, &e.heading_deg]
            .map(|g| g.tau_s);
    let pos_correlation_time_s = pos_correlation_times(pos_correlation_time, Some(scenario_tau_s))?;
    let (chain, camera) = nominal_system(&cfg);
    let lens = cfg.zoom.as_ref().and_then(|z| nominal_lens(&z.lens, &scenario, &camera));
    let eos = fuse(dir, &cfg)?;
    ensure!(!eos.is_empty(), "{}: podd fused no exposure", dir.display());
    let eos = eos.into_iter().map(|eo| (eo.exposure.frame, eo)).collect();
    Ok(FusedData {
        chain,
        camera,
        eos,
        pos_correlation_time_s,
        auto_origin: PixelOrigin::Corner,
        prior_sigma,
        lens,
    })
}

//! Calibration across the zoom range on podsim's `zoom-calibration` scenario (the paper's cable
//! rig, its lens held at six steps 17–340 mm over a multi-scale point field): every step's f,
//! principal point and k1 within 3σ of podsim's true lens (`ZoomSpec::lens_at`), pooled over
//! seeds; the interpolated f between the calibrated nodes within 0.1 % of the truth; and the
//! calibration file's `[[lens.node]]` table read back into the lens podd uses.
//!
//! The POS input is podsim's *true* pose at mid-exposure with a tight σ (as `podsim_truth`),
//! so the pixel noise (0.5 px) is the only error: the test isolates the per-step interior and
//! the shared mounting, and one emit is one independent draw of that noise.
#![allow(clippy::unwrap_used)]

mod podsim_common;

use std::path::{Path, PathBuf};

use calib::io::{PixelOrigin, load_observations};
use calib::output::CalibrationFile;
use calib::zoom::held_steps;
use calib::{
    CalibInputs, CalibOptions, ExposureZoom, FreeParams, ZoomCalibration, ZoomOptions,
    calibrate_zoom,
};
use georef::camera::{BrownConrady, CameraConfig, InteriorSigmas};
use georef::chain::ChainConfig;
use georef::zoom::{LensNode, ZoomLens};
use podsim::zoom::ZoomSpec;
use podsim_common::{csv, podsim_points, truth_exposures};

const PITCH_MM: f64 = 5.5e-3;

fn scenario_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/zoom-calibration.toml")
}

/// The zoom state of every exposure from podsim's `truth/zoom.csv` (its exposure rows).
fn truth_zoom(truth: &Path) -> Vec<ExposureZoom> {
    let (h, rows) = csv(&truth.join("zoom.csv"));
    rows.iter()
        .filter(|r| r[h["kind"]] == "exposure")
        .map(|r| ExposureZoom {
            exposure: r[h["index"]].parse().unwrap(),
            position: r[h["zoom_position"]].parse().ok(),
            rate_per_s: r[h["zoom_rate_per_s"]].parse().unwrap(),
        })
        .collect()
}

/// The true interior at `position` as a lens node (podd's conventions: principal point offset
/// from the image centre, f in px).
fn true_node(spec: &ZoomSpec, offset_px: [f64; 2], position: u16) -> LensNode {
    let l = spec.lens_at(f64::from(position));
    LensNode {
        focus: None,
        position,
        focal_length_px: l.f_mm / PITCH_MM,
        principal_point_offset_px: [
            offset_px[0] + l.principal_wander_px[0],
            offset_px[1] + l.principal_wander_px[1],
        ],
        distortion: BrownConrady { k1: l.k1, k2: l.k2, ..Default::default() },
        sigma: InteriorSigmas::default(),
    }
}

/// A nominal lens (the data sheet): podsim's focal-length curve +0.3 %, no principal point
/// offset, no distortion, at nine nodes 0x0000 … 0x4000.
fn nominal_lens(spec: &ZoomSpec) -> ZoomLens {
    let nodes = (0..=8u16)
        .map(|k| {
            let p = k * 0x800;
            LensNode {
                focus: None,
                position: p,
                focal_length_px: spec.lens_at(f64::from(p)).f_mm / PITCH_MM * 1.003,
                principal_point_offset_px: [0.0, 0.0],
                distortion: BrownConrady::default(),
                sigma: InteriorSigmas::default(),
            }
        })
        .collect();
    ZoomLens::new(1920, 1080, nodes).unwrap()
}

struct Run {
    cal: ZoomCalibration,
    spec: ZoomSpec,
    offset_px: [f64; 2],
}

fn run(seed: u64) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let mut scenario = podsim::scenario::Scenario::load(scenario_path().to_str().unwrap()).unwrap();
    scenario.seed = seed;
    let spec = scenario.camera.zoom.clone().unwrap();
    let offset_px = scenario.camera.principal_offset_px;
    podsim::emit::emit(podsim::world::World::new(scenario.clone()), 20_000_000_000, dir.path())
        .unwrap();
    let truth = dir.path().join("truth");
    // Every second exposure: ≈ 30 per held step.
    let exposures = truth_exposures(&truth, 2, 0.0002, 3e-6);
    let ids: std::collections::HashSet<u64> = exposures.iter().map(|e| e.id).collect();
    let mut observations =
        load_observations(&truth.join("observations.csv"), 0.5, PixelOrigin::Corner).unwrap();
    observations.retain(|o| ids.contains(&o.exposure));
    let zoom: Vec<ExposureZoom> =
        truth_zoom(&truth).into_iter().filter(|z| ids.contains(&z.exposure)).collect();
    let n = scenario.nominal.as_ref().unwrap();
    let inputs = CalibInputs {
        chain: ChainConfig { lever_arm_m: n.lever_arm_m.unwrap(), ..Default::default() },
        camera: CameraConfig {
            image_width_px: 1920,
            image_height_px: 1080,
            pixel_pitch_um: None,
            focal_length_mm: None,
            focal_length_px: Some(17.0 / PITCH_MM),
            principal_point_offset_px: [0.0, 0.0],
            distortion: BrownConrady::default(),
            sigma: Default::default(),
        },
        exposures,
        points: podsim_points(&truth, 0.0),
        observations,
    };
    let options = CalibOptions {
        // f, principal point, k1 and k2 per step; the scenario's lens has no decentring.
        free: FreeParams { distortion: [true, true, false, false, false], ..FreeParams::default() },
        ..CalibOptions::default()
    };
    let cal =
        calibrate_zoom(&inputs, &zoom, &nominal_lens(&spec), &ZoomOptions::default(), &options)
            .unwrap();
    Run { cal, spec, offset_px }
}

#[test]
fn held_steps_are_found_and_motion_is_left_out() {
    let z = |exposure, position: Option<f64>, rate_per_s| ExposureZoom {
        exposure,
        position,
        rate_per_s,
    };
    let mut zoom = Vec::new();
    for k in 0..10 {
        zoom.push(z(k, Some(0x2000 as f64 + 0.4 * (k % 3) as f64), 0.0));
        zoom.push(z(100 + k, Some(0x3000 as f64), 0.0));
    }
    zoom.push(z(200, Some(9000.0), 4096.0)); // moving
    zoom.push(z(201, None, 0.0)); // no reading
    zoom.push(z(202, Some(12000.0), 0.0)); // held alone: no step
    let (steps, left) = held_steps(&zoom, &ZoomOptions::default());
    assert_eq!(steps.iter().map(|s| s.position).collect::<Vec<_>>(), vec![0x2000, 0x3000]);
    assert_eq!(steps[0].exposures.len(), 10);
    assert_eq!((left.moving, left.no_reading, left.between_steps), (1, 1, 1));
}

/// Interpolation alone (a property of podsim's lens curve and podd's PCHIP in ln f): the
/// worst |Δf|/f at mid-interval positions, nodes every `spacing` counts over `[lo, 0x4000]`,
/// from the true node values.
fn interpolation_error(spec: &ZoomSpec, lo: u16, spacing: u16) -> f64 {
    let nodes: Vec<LensNode> =
        (lo..=0x4000).step_by(usize::from(spacing)).map(|p| true_node(spec, [0.0; 2], p)).collect();
    let lens = ZoomLens::new(1920, 1080, nodes).unwrap();
    let mut worst: f64 = 0.0;
    for p in
        (lo..0x4000).step_by(usize::from(spacing) / 8).filter(|p| !(p - lo).is_multiple_of(spacing))
    {
        let f = lens.focal_length_px_at(f64::from(p)).unwrap().0;
        let t = spec.lens_at(f64::from(p)).f_mm / PITCH_MM;
        worst = worst.max((f / t - 1.0).abs());
    }
    worst
}

#[test]
fn node_spacing_for_a_tenth_of_a_percent() {
    let spec = ZoomSpec::default();
    let e800 = interpolation_error(&spec, 0x2000, 0x800);
    let e1000 = interpolation_error(&spec, 0x2000, 0x1000);
    let wide = interpolation_error(&spec, 0, 0x800);
    eprintln!(
        "interpolated f vs podsim's lens: nodes every 0x800 from 0x2000: {e800:.2e}; every \
         0x1000 from 0x2000: {e1000:.2e}; every 0x800 from 0: {wide:.2e}"
    );
    // 0x800 spacing holds 0.1 % over the tele half with 4e-4 left for the calibration's own
    // error of f; halving the node count does not, nor does 0x800 at the wide end, where ln f
    // is flat and curved (d ln f/dz → 0: PCHIP degrades towards linear).
    assert!(e800 < 6.5e-4, "{e800}");
    assert!(e1000 > 1e-3, "{e1000}");
    assert!(wide > 1e-3, "{wide}");
}

#[test]
fn zoom_steps_recover_the_true_lens_within_three_sigma() {
    let seeds = [11, 12];
    let mut z2 = Vec::new();
    let mut worst_held_out: f64 = 0.0;
    for seed in seeds {
        let Run { cal, spec, offset_px } = run(seed);
        eprintln!("seed {seed}\n{}", cal.to_text());
        assert_eq!(
            cal.steps.iter().map(|s| s.position).collect::<Vec<_>>(),
            vec![0, 0x2000, 0x2800, 0x3000, 0x3800, 0x4000],
            "held steps"
        );
        assert!(cal.left_out.moving > 0, "exposures during zoom motion are left out");
        assert!(cal.undetermined().is_empty(), "undetermined: {:?}", cal.undetermined());
        let s0 = cal.calibration.sigma0_aposteriori;
        assert!((s0 - 1.0).abs() < 0.1, "σ0 {s0}");
        for st in &cal.steps {
            let t = true_node(&spec, offset_px, st.position);
            let n = &st.node;
            let g = &n.sigma;
            let checks = [
                ("f", n.focal_length_px, t.focal_length_px, g.focal_length_px),
                (
                    "x0",
                    n.principal_point_offset_px[0],
                    t.principal_point_offset_px[0],
                    g.principal_point_px[0],
                ),
                (
                    "y0",
                    n.principal_point_offset_px[1],
                    t.principal_point_offset_px[1],
                    g.principal_point_px[1],
                ),
                ("k1", n.distortion.k1, t.distortion.k1, g.distortion[0]),
            ];
            for (name, v, truth, sigma) in checks {
                let z = (v - truth) / sigma;
                eprintln!(
                    "seed {seed} step {:#06x} {name}: error {:+.6} σ {:.6} ({z:+.2}σ)",
                    st.position,
                    v - truth,
                    sigma
                );
                assert!(sigma > 0.0 && z.abs() < 3.0, "{name}@{:#06x}: {z:+.2}σ", st.position);
                z2.push(z * z);
            }
        }
        // The file podd reads: written, read back, the same lens.
        let text = cal.to_file().to_toml().unwrap();
        let file = CalibrationFile::from_toml(&text).unwrap();
        let lens = file.zoom_lens().unwrap().unwrap();
        assert_eq!(lens.nodes().len(), 6);
        let f_wide = lens.focal_length_px_at(f64::from(0x1000u16)).unwrap().0;
        let t_wide = spec.lens_at(f64::from(0x1000u16)).f_mm / PITCH_MM;
        eprintln!(
            "seed {seed} held-out 0x1000 (nodes 0x0000, 0x2000): error {:+.2e}",
            f_wide / t_wide - 1.0
        );
        // Held-out positions between the tele-half nodes, spaced 0x800 (the table without the
        // wide node: its 0x2000-count gap also bends PCHIP's slope at 0x2000, by ≈ 1 % at
        // 0x2400).
        let tele = ZoomLens::new(1920, 1080, lens.nodes()[1..].to_vec()).unwrap();
        for p in [0x2400, 0x2c00, 0x3400, 0x3c00] {
            let f = tele.focal_length_px_at(f64::from(p)).unwrap().0;
            let t = spec.lens_at(f64::from(p)).f_mm / PITCH_MM;
            let e = f / t - 1.0;
            eprintln!(
                "seed {seed} held-out {p:#06x}: f {f:.2} px, truth {t:.2} px, error {e:+.2e}"
            );
            worst_held_out = worst_held_out.max(e.abs());
        }
    }
    let mean_z2 = z2.iter().sum::<f64>() / z2.len() as f64;
    eprintln!(
        "pooled over {} seeds: mean z² of f, x0, y0, k1 over the steps {mean_z2:.2} ({} values); \
         worst held-out |Δf|/f {worst_held_out:.2e}",
        seeds.len(),
        z2.len()
    );
    // 48 values of χ²(1): mean 1, sampling σ √(2/48) = 0.2; 2.0 is 5σ out.
    assert!(mean_z2 < 2.0, "mean z² {mean_z2}");
    assert!(worst_held_out < 1e-3, "held-out f error {worst_held_out}");
}

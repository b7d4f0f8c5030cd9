//! Calibration on podsim's tower-crane output (an independent forward model: podsim's own chain,
//! camera and pixel convention) recovers podsim's scenario mounting and camera within 3σ.
//!
//! The POS input is podsim's *true* pose at mid-exposure (`truth/exposures.csv`) with a tight σ,
//! so the test isolates the conventions (chain, boresight angles, pixel origin, distortion):
//! podsim's POS errors are Gauss–Markov with τ = 60–100 s, i.e. nearly constant over a short
//! run, and with a fixed nadir gimbal and constant heading a constant POS attitude error is
//! indistinguishable from the boresight (see the report's gaps).

#![allow(clippy::unwrap_used)]

mod podsim_common;

use calib::io::{PixelOrigin, load_observations};
use calib::{CalibInputs, CalibOptions, FreeParams, calibrate};
use georef::camera::{BrownConrady, CameraConfig};
use georef::chain::ChainConfig;
use podsim_common::{podsim_points, truth_exposures};

#[test]
fn recovers_podsim_tower_crane_mounting_and_camera() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = podsim::scenario::Scenario::load("tower-crane").unwrap();
    podsim::emit::emit(podsim::world::World::new(scenario), 20_000_000_000, dir.path()).unwrap();
    let truth = dir.path().join("truth");
    let exposures = truth_exposures(&truth, 5, 0.001, 1e-5);
    let ids: std::collections::HashSet<u64> = exposures.iter().map(|e| e.id).collect();
    let mut observations =
        load_observations(&truth.join("observations.csv"), 0.5, PixelOrigin::Corner).unwrap();
    observations.retain(|o| ids.contains(&o.exposure));
    let points = podsim_points(&truth, 0.0);
    let inputs = CalibInputs {
        // The lever arm is taken as measured (podsim's value): over flat ground seen only at
        // nadir, the camera height (lever arm z) and the focal length are inseparable.
        chain: ChainConfig { lever_arm_m: [0.05, 0.0, 0.25], ..Default::default() },
        camera: CameraConfig {
            image_width_px: 1920,
            image_height_px: 1080,
            pixel_pitch_um: Some(5.5),
            focal_length_mm: Some(17.0 * 1.003),
            focal_length_px: None,
            principal_point_offset_px: [0.0, 0.0],
            distortion: BrownConrady::default(),
            sigma: Default::default(),
        },
        exposures,
        points,
        observations,
    };
    let options = CalibOptions {
        // Fixed nadir gimbal: the azimuth zero offset turns about the line of sight like the
        // boresight roll, so it stays fixed (podsim's true axis angles are used).
        free: FreeParams {
            encoder_zero: [false, false],
            lever_arm: [false; 3],
            ..FreeParams::default()
        },
        ..CalibOptions::default()
    };
    let cal = calibrate(&inputs, &options).unwrap();
    let f = cal.parameters.iter().find(|p| p.name == "focal_length").unwrap();
    assert!(f.sigma < 1.0, "focal length σ {} px", f.sigma);
    eprintln!("{}", calib::report::to_text(&cal));
    // podsim's tower-crane.toml: [mounting] and [camera].
    let expected = [
        ("boresight_roll", 0.05),
        ("boresight_pitch", -0.03),
        ("boresight_yaw", 0.08),
        ("focal_length", 17.0 / 5.5e-3),
        ("principal_point_x0", 3.2),
        ("principal_point_y0", -2.1),
        ("k1", -0.021),
        ("k2", 0.0048),
        ("p1", 1.2e-5),
        ("p2", -2.0e-5),
    ];
    assert!((cal.sigma0_aposteriori - 1.0).abs() < 0.15, "σ0 {}", cal.sigma0_aposteriori);
    for (name, truth) in expected {
        let p = cal.parameters.iter().find(|p| p.name == name).unwrap();
        let z = (p.value - truth) / p.sigma;
        assert!(z.abs() < 3.0, "{name}: {} ± {} vs {truth} ({z:+.2}σ)", p.value, p.sigma);
    }
    let check = cal.check.as_ref().unwrap();
    assert!(check.plane.rmse_m < 0.01, "check plane RMSE {}", check.plane.rmse_m);
}

/// Seeds study on demand (`cargo test -p calib --release --test podsim_truth -- --ignored
/// --nocapture`): podsim's *true* pose and gimbal angles at mid-exposure of
/// `tower-crane-uncalibrated` (staring, sweeping gimbal) with a tight σ, all exposures, so only
/// the pixel noise is random: the normalised errors of the image parameters must have unit
/// variance if calib's model and covariance agree with podsim's forward model.
#[test]
#[ignore = "seeds study"]
fn truth_pose_seeds_study() {
    let seeds: u64 =
        std::env::var("CALIB_PODSIM_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(8);
    let mut z: Vec<(String, f64)> = Vec::new();
    let mut s0 = Vec::new();
    for seed in 0..seeds {
        let dir = tempfile::tempdir().unwrap();
        let mut scenario = podsim::scenario::Scenario::load("tower-crane-uncalibrated").unwrap();
        scenario.seed = 300 + seed;
        podsim::emit::emit(podsim::world::World::new(scenario.clone()), 60_000_000_000, dir.path())
            .unwrap();
        let truth = dir.path().join("truth");
        let exposures = truth_exposures(&truth, 1, 0.0002, 3e-6);
        let observations =
            load_observations(&truth.join("observations.csv"), 0.5, PixelOrigin::Corner).unwrap();
        let points = podsim_points(&truth, 0.005);
        let n = scenario.nominal.as_ref().unwrap();
        let inputs = CalibInputs {
            chain: ChainConfig { lever_arm_m: n.lever_arm_m.unwrap(), ..Default::default() },
            camera: CameraConfig {
                image_width_px: 1920,
                image_height_px: 1080,
                pixel_pitch_um: Some(5.5),
                focal_length_mm: n.focal_length_mm,
                focal_length_px: None,
                principal_point_offset_px: [0.0, 0.0],
                distortion: BrownConrady::default(),
                sigma: Default::default(),
            },
            exposures,
            points,
            observations,
        };
        let cal = calibrate(&inputs, &CalibOptions::default()).unwrap();
        s0.push(cal.sigma0_aposteriori);
        let m = &scenario.mounting;
        let c = &scenario.camera;
        let expected = [
            ("boresight_roll", m.boresight_deg[0]),
            ("boresight_pitch", m.boresight_deg[1]),
            ("boresight_yaw", m.boresight_deg[2]),
            ("lever_arm_x", m.lever_arm_m[0]),
            ("lever_arm_y", m.lever_arm_m[1]),
            ("lever_arm_z", m.lever_arm_m[2]),
            ("azimuth_zero_offset", 0.0),
            ("focal_length", c.focal_length_mm / 5.5e-3),
            ("principal_point_x0", c.principal_offset_px[0]),
            ("principal_point_y0", c.principal_offset_px[1]),
            ("k1", c.k1),
            ("k2", c.k2),
            ("p1", c.p1),
            ("p2", c.p2),
        ];
        for (name, t) in expected {
            let p = cal.parameters.iter().find(|p| p.name == name).unwrap();
            z.push((name.to_string(), (p.value - t) / p.sigma));
        }
    }
    let names: Vec<String> = z.iter().take(14).map(|x| x.0.clone()).collect();
    for name in &names {
        let v: Vec<f64> = z.iter().filter(|x| &x.0 == name).map(|x| x.1).collect();
        let ms = v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64;
        let m = v.iter().sum::<f64>() / v.len() as f64;
        eprintln!("{name:22} mean z {m:+.2} mean z² {ms:.2}");
    }
    let all = z.iter().map(|x| x.1 * x.1).sum::<f64>() / z.len() as f64;
    eprintln!("{seeds} seeds: mean z² {all:.3}, σ0 {s0:?}");
}

//! Consider parameters against podsim's truth (an independent forward model): on
//! `tower-crane-uncalibrated` (staring, sweeping gimbal) the adjustment holds the elevation
//! encoder zero offset (the default: it turns about the boresight pitch's axis) and the lever
//! arm z ("measured with a tape") fixed at values off podsim's truth by a draw from their
//! prior σ. The free parameters absorb those errors; pooled over seeds the NEES of the free
//! block against the truth must be its degrees of freedom with the consider covariance, and
//! far beyond them with the adjustment's plain covariance (today's σ, which treats the fixed
//! values as exact).
//!
//! POS input: podsim's *true* pose and gimbal axis angles at mid-exposure
//! (`truth/exposures.csv`) with a tight σ, so the pixel noise, the fixed values' errors and
//! the control points are podsim's exact coordinates (held fixed): the pixel noise and the fixed
//! values' errors are the only errors. The truth of every free parameter is podsim's
//! `[mounting]`/`[camera]`, the zero offsets' is 0.

#![allow(clippy::unwrap_used)]

mod podsim_common;

use std::collections::HashMap;

use calib::io::{PixelOrigin, load_observations};
use calib::{CalibInputs, CalibOptions, FreeParams, PriorSigmas, calibrate};
use georef::camera::{BrownConrady, CameraConfig};
use georef::chain::{ChainConfig, GimbalConfig};
use nalgebra::{DMatrix, DVector};
use podsim_common::{podsim_points, truth_exposures};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

/// Prior σ of the two fixed parameters: elevation zero offset (deg), lever arm z (m).
const PRIOR_EL_ZERO_DEG: f64 = 0.05;
const PRIOR_LEVER_Z_M: f64 = 0.02;

/// NEES of the free block against the truth, with the consider and the plain covariance.
struct SeedNees {
    consider: f64,
    plain: f64,
    dof: usize,
}

fn nees(cal: &calib::Calibration, truth: &HashMap<&str, f64>) -> (f64, usize) {
    let free: Vec<usize> =
        (0..cal.parameters.len()).filter(|&i| !cal.parameters[i].fixed).collect();
    let e = DVector::from_iterator(
        free.len(),
        free.iter().map(|&i| cal.parameters[i].value - truth[cal.parameters[i].name.as_str()]),
    );
    let p = DMatrix::from_fn(free.len(), free.len(), |a, b| cal.covariance[free[a]][free[b]]);
    let v = e.dot(&(p.cholesky().unwrap().solve(&e)));
    (v, free.len())
}

fn one_seed(seed: u64, seconds: i64) -> SeedNees {
    let dir = tempfile::tempdir().unwrap();
    let mut scenario = podsim::scenario::Scenario::load("tower-crane-uncalibrated").unwrap();
    scenario.seed = seed;
    podsim::emit::emit(
        podsim::world::World::new(scenario.clone()),
        seconds * 1_000_000_000,
        dir.path(),
    )
    .unwrap();
    let truth_dir = dir.path().join("truth");
    let exposures = truth_exposures(&truth_dir, 2, 0.0002, 3e-6);
    let ids: std::collections::HashSet<u64> = exposures.iter().map(|e| e.id).collect();
    let mut observations =
        load_observations(&truth_dir.join("observations.csv"), 0.5, PixelOrigin::Corner).unwrap();
    observations.retain(|o| ids.contains(&o.exposure));
    let points = podsim_points(&truth_dir, 0.0);
    let m = &scenario.mounting;
    let c = &scenario.camera;
    let n = scenario.nominal.as_ref().unwrap();
    // The fixed values: truth (0 for the zero offset of the true axis angles; podsim's lever
    // arm z) plus a draw from the prior.
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed);
    let el_zero_deg = Normal::new(0.0, PRIOR_EL_ZERO_DEG).unwrap().sample(&mut rng);
    let lever_z_m = m.lever_arm_m[2] + Normal::new(0.0, PRIOR_LEVER_Z_M).unwrap().sample(&mut rng);
    let nominal_lever = n.lever_arm_m.unwrap();
    let inputs = CalibInputs {
        chain: ChainConfig {
            lever_arm_m: [nominal_lever[0], nominal_lever[1], lever_z_m],
            gimbal: GimbalConfig {
                azimuth_zero_offset_deg: 0.0,
                elevation_zero_offset_deg: el_zero_deg,
            },
            ..Default::default()
        },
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
    let plain_options = CalibOptions {
        free: FreeParams { lever_arm: [true, true, false], ..FreeParams::default() },
        ..CalibOptions::default()
    };
    let options = CalibOptions {
        prior_sigma: Some(PriorSigmas {
            lever_arm_m: [0.0, 0.0, PRIOR_LEVER_Z_M],
            zero_offset_deg: [0.0, PRIOR_EL_ZERO_DEG],
            ..PriorSigmas::default()
        }),
        ..plain_options
    };
    let cal = calibrate(&inputs, &options).unwrap();
    let plain = calibrate(&inputs, &plain_options).unwrap();
    let truth: HashMap<&str, f64> = [
        ("boresight_roll", m.boresight_deg[0]),
        ("boresight_pitch", m.boresight_deg[1]),
        ("boresight_yaw", m.boresight_deg[2]),
        ("lever_arm_x", m.lever_arm_m[0]),
        ("lever_arm_y", m.lever_arm_m[1]),
        ("azimuth_zero_offset", 0.0),
        ("focal_length", c.focal_length_mm / (c.pixel_pitch_um * 1e-3)),
        ("principal_point_x0", c.principal_offset_px[0]),
        ("principal_point_y0", c.principal_offset_px[1]),
        ("k1", c.k1),
        ("k2", c.k2),
        ("p1", c.p1),
        ("p2", c.p2),
    ]
    .into_iter()
    .collect();
    // The same estimate; the consider run reports the two fixed parameters with their prior.
    for (a, b) in cal.parameters.iter().zip(&plain.parameters) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.value, b.value, "{}", a.name);
        assert!(a.sigma >= b.sigma * (1.0 - 1e-9), "{}: consider σ below the plain σ", a.name);
    }
    let fixed: Vec<(&str, f64)> =
        cal.parameters.iter().filter(|p| p.fixed).map(|p| (p.name.as_str(), p.sigma)).collect();
    assert_eq!(fixed.len(), 2, "{fixed:?}");
    assert!(fixed.contains(&("lever_arm_z", PRIOR_LEVER_Z_M)), "{fixed:?}");
    let (name, s) = fixed.iter().find(|f| f.0 == "elevation_zero_offset").unwrap();
    assert!((s - PRIOR_EL_ZERO_DEG).abs() < 1e-12, "{name} {s}");
    assert!(cal.undetermined.is_empty() && plain.undetermined.is_empty(), "{:?}", cal.undetermined);
    // The report and the calibration file name the fixed parameters with their prior σ.
    let text = calib::report::to_text(&cal);
    assert!(text.contains("fixed, prior σ (consider)") && text.contains("effect is included"));
    let file = calib::output::CalibrationFile::from_calibration(&cal);
    let back = calib::output::CalibrationFile::from_toml(&file.to_toml().unwrap()).unwrap();
    assert_eq!(back, file);
    let mut names = back.sigma.fixed.clone();
    names.sort();
    assert_eq!(names, ["elevation_zero_offset", "lever_arm_z"]);
    assert_eq!(back.sigma.lever_arm_m[2], PRIOR_LEVER_Z_M);
    assert!((back.sigma.zero_offset_deg[1] - PRIOR_EL_ZERO_DEG).abs() < 1e-12);
    // The boresight pitch absorbs the elevation zero offset's error (the chain turns by
    // `Ry(θ − z_el)·R(boresight)`: a zero offset δ too high is a pitch δ too high), so the two
    // are strongly correlated, positively (indices of georef::chain::MOUNTING_PARAMETERS:
    // 1 pitch, 7 elevation zero).
    let rho = back.sigma.mounting_correlation.unwrap();
    assert!(rho[1][7] > 0.5, "pitch × elevation zero {}", rho[1][7]);
    let plain_file = calib::output::CalibrationFile::from_calibration(&plain);
    assert!(plain_file.sigma.fixed.is_empty() && plain_file.sigma.lever_arm_m[2] == 0.0);
    let mut bad = back.clone();
    bad.sigma.fixed.push("lever_arm_w".into());
    assert!(bad.validate().unwrap_err().to_string().contains("sigma.fixed"));
    let (consider, dof) = nees(&cal, &truth);
    let (plain_nees, _) = nees(&plain, &truth);
    let pitch = |c: &calib::Calibration| {
        c.parameters.iter().find(|p| p.name == "boresight_pitch").unwrap().sigma
    };
    eprintln!(
        "seed {seed}: fixed el zero {el_zero_deg:+.4}° (truth 0), lever z {lever_z_m:.4} m \
         (truth {:.4}); pitch σ consider {:.5}° plain {:.5}°; NEES consider {consider:.2}, \
         plain {plain_nees:.1} ({dof} dof)",
        m.lever_arm_m[2],
        pitch(&cal),
        pitch(&plain)
    );
    SeedNees { consider, plain: plain_nees, dof }
}

#[test]
fn consider_covariance_covers_the_fixed_parameters_errors_against_podsim_truth() {
    let seeds: u64 =
        std::env::var("CALIB_CONSIDER_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(16);
    let runs: Vec<SeedNees> = (0..seeds).map(|k| one_seed(600 + k, 20)).collect();
    let dof = runs[0].dof as f64;
    let n = runs.len() as f64;
    let consider = runs.iter().map(|r| r.consider).sum::<f64>() / n;
    let plain = runs.iter().map(|r| r.plain).sum::<f64>() / n;
    // Mean of `seeds` χ²(dof) draws: σ = √(2·dof/seeds) (1.27 for 13 dof, 16 seeds); the band is
    // ±3σ of that.
    let band = 3.0 * (2.0 * dof / n).sqrt();
    eprintln!(
        "{seeds} seeds: mean NEES of the free block ({dof} dof): consider {consider:.2}, plain \
         {plain:.1}; honest band {:.1}..{:.1}",
        dof - band,
        dof + band
    );
    assert!((consider - dof).abs() < band, "consider NEES {consider} vs {dof} dof ± {band}");
    assert!(plain > dof + 5.0 * band, "plain NEES {plain}: not over-confident");
}

//! The drift model of eqs. (4)–(9): injected constant and linear POS drift is recovered within
//! 3σ, per strip (rates, with the full self-calibration) and per flight (constants and rates).

#![allow(clippy::unwrap_used)]

mod common;

use calib::{CalibOptions, DriftGrouping, DriftModel, DriftTerms, FreeParams, calibrate};
use common::{Scene, generate, truth_value};

/// Truth of a drift parameter `drift_<what>[g]` in report units (deg for rotations).
fn drift_truth(name: &str, drift: &[([f64; 6], [f64; 6])], per_strip: bool) -> Option<f64> {
    let (base, g) = name.strip_suffix(']')?.split_once('[')?;
    let g: usize = g.parse().ok()?;
    let comps = ["north", "east", "down", "rot_x", "rot_y", "rot_z"];
    let (rate, comp) = match base.strip_prefix("drift_rate_") {
        Some(c) => (true, c),
        None => (false, base.strip_prefix("drift_")?),
    };
    let k = comps.iter().position(|c| *c == comp)?;
    let (c, r) = drift[if per_strip { g } else { 0 }];
    let v = if rate { r[k] } else { c[k] };
    Some(if k >= 3 { v.to_degrees() } else { v })
}

fn check(cal: &calib::Calibration, drift: &[([f64; 6], [f64; 6])], per_strip: bool) {
    let mut n_drift = 0;
    for p in &cal.parameters {
        let truth =
            truth_value(&p.name).or_else(|| drift_truth(&p.name, drift, per_strip)).unwrap();
        let z = (p.value - truth) / p.sigma;
        if p.name.starts_with("drift") {
            n_drift += 1;
            eprintln!(
                "{:24} est {:+.6} ± {:.6} truth {:+.6} z {:+.2}",
                p.name, p.value, p.sigma, truth, z
            );
        }
        assert!(z.abs() < 3.0, "{} off by {z:.2}σ", p.name);
    }
    assert!(n_drift > 0);
}

#[test]
fn linear_drift_per_strip_with_full_self_calibration() {
    let rate = |s: usize| -> ([f64; 6], [f64; 6]) {
        let k = s as f64 - 1.5;
        ([0.0; 6], [1.5e-3 * k, -1.0e-3 * k, 0.8e-3, 4e-6 * k, -3e-6, 5e-6 * k])
    };
    let drift: Vec<_> = (0..5).map(rate).collect();
    let scene =
        Scene { seed: 21, exposures_per_strip: 16, drift: drift.clone(), ..Scene::default() };
    let data = generate(&scene);
    let options = CalibOptions {
        drift: DriftModel { terms: DriftTerms::Linear, grouping: DriftGrouping::PerStrip },
        ..CalibOptions::default()
    };
    let cal = calibrate(&data.inputs, &options).unwrap();
    check(&cal, &drift, true);
}

#[test]
fn constant_and_linear_drift_per_flight_with_known_mounting() {
    // With the mounting known, constants and rates of all six components are estimable.
    let drift =
        vec![([0.03, -0.02, 0.04, 2e-4, -1.5e-4, 3e-4], [2e-4, 1e-4, -3e-4, 1e-6, 2e-6, -1e-6]); 5];
    let scene = Scene {
        seed: 22,
        exposures_per_strip: 16,
        drift: drift.clone(),
        drift_per_flight: true,
        ..Scene::default()
    };
    let mut data = generate(&scene);
    data.inputs.chain = common::true_chain();
    let options = CalibOptions {
        free: FreeParams {
            boresight: [false; 3],
            lever_arm: [false; 3],
            encoder_zero: [false; 2],
            ..FreeParams::default()
        },
        drift: DriftModel {
            terms: DriftTerms::ConstantAndLinear,
            grouping: DriftGrouping::PerFlight,
        },
        ..CalibOptions::default()
    };
    let cal = calibrate(&data.inputs, &options).unwrap();
    check(&cal, &drift, false);
}

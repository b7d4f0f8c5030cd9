//! σ honesty: across seeds, the normalised errors (estimate − truth)/σ of every parameter have
//! zero mean and unit variance (±20 %).

#![allow(clippy::unwrap_used)]

mod common;

use calib::{CalibOptions, RobustOptions, calibrate};
use common::{Scene, generate, truth_value};

#[test]
fn normalised_errors_have_unit_variance_across_seeds() {
    let seeds: u64 =
        std::env::var("CALIB_HONESTY_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(30);
    let mut z_all = Vec::new();
    let mut per_param: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    let options = CalibOptions {
        robust: RobustOptions { huber_k: None, ..RobustOptions::default() },
        scale_covariance_by_sigma0: false,
        ..CalibOptions::default()
    };
    for seed in 0..seeds {
        // All 99 points as control points held fixed (σ = 0) keeps the debug run short; control
        // points as weighted observations are exercised by the recovery test.
        let scene = Scene {
            seed: 1000 + seed,
            exposures_per_strip: 6,
            control_every: 1,
            cp_sigma_m: 0.0,
            ..Scene::default()
        };
        let data = generate(&scene);
        let cal = calibrate(&data.inputs, &options).unwrap();
        for p in &cal.parameters {
            let z = (p.value - truth_value(&p.name).unwrap()) / p.sigma;
            z_all.push(z);
            per_param.entry(p.name.clone()).or_default().push(z);
        }
    }
    for (name, z) in &per_param {
        let m = z.iter().sum::<f64>() / z.len() as f64;
        let v = z.iter().map(|x| x * x).sum::<f64>() / z.len() as f64;
        eprintln!("{name:24} mean z {m:+.2}  mean z² {v:.2}");
    }
    let n = z_all.len() as f64;
    let var = z_all.iter().map(|z| z * z).sum::<f64>() / n;
    let mean = z_all.iter().sum::<f64>() / n;
    eprintln!("{} normalised errors: mean {mean:+.3}, mean square {var:.3}", z_all.len());
    assert!((var - 1.0).abs() < 0.2, "variance of normalised errors {var}");
    assert!(mean.abs() < 3.0 / n.sqrt() * 2.0, "mean {mean}");
}

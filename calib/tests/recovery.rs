//! Injected errors (boresight 0.1°/axis, lever arm 5 cm, encoder zero offsets, focal length
//! +0.3 %, distortion, principal point) are recovered within 3σ, and the check points get back
//! to the error-free accuracy.

#![allow(clippy::unwrap_used)]

mod common;

use calib::check::evaluate_check_points;
use calib::{CalibOptions, calibrate};
use common::{Scene, generate, true_camera, true_chain, truth_value};

#[test]
fn recovers_every_parameter_within_3_sigma_and_check_points_recover() {
    let seed = std::env::var("CALIB_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    let scene = Scene { seed, exposures_per_strip: 40, ..Scene::default() };
    let data = generate(&scene);
    let t = std::time::Instant::now();
    let cal = calibrate(&data.inputs, &CalibOptions::default()).unwrap();
    eprintln!(
        "adjusted in {:?}, {} iterations, σ0 = {:.3}, r = {}",
        t.elapsed(),
        cal.iterations,
        cal.sigma0_aposteriori,
        cal.redundancy
    );
    assert!(cal.blunders.is_empty(), "false blunders: {:?}", cal.blunders);
    let mut worst = (String::new(), 0.0f64);
    for p in &cal.parameters {
        let truth = truth_value(&p.name).unwrap();
        let z = (p.value - truth) / p.sigma;
        eprintln!(
            "{:24} init {:>12.6} est {:>12.6} ± {:>10.6} truth {:>12.6} z {:+.2}",
            p.name, p.initial, p.value, p.sigma, truth, z
        );
        if z.abs() > worst.1.abs() {
            worst = (p.name.clone(), z);
        }
    }
    for h in &cal.high_correlations {
        eprintln!("high correlation {} / {}: {:+.3}", h.a, h.b, h.rho);
    }
    assert!(worst.1.abs() < 3.0, "{} off by {:.2}σ", worst.0, worst.1);
    assert!((cal.sigma0_aposteriori - 1.0).abs() < 0.1, "σ0 {}", cal.sigma0_aposteriori);
    // The adjustment's own table (all strips) for the record.
    let all = cal.check.as_ref().unwrap();
    eprintln!("all strips after: plane {:.4} height {:.4}", all.plane.rmse_m, all.height.rmse_m);
    // The paper's configuration: the nadir strip alone, check points by forward intersection.
    let mut nadir = data.inputs.clone();
    nadir.exposures.retain(|e| e.strip == 0);
    let ids: std::collections::HashSet<u64> = nadir.exposures.iter().map(|e| e.id).collect();
    nadir.observations.retain(|o| ids.contains(&o.exposure));
    let before =
        evaluate_check_points(&nadir, &data.inputs.chain, &data.inputs.camera, None).unwrap();
    let after = evaluate_check_points(&nadir, &cal.chain, &cal.camera, None).unwrap();
    let ideal = evaluate_check_points(&nadir, &true_chain(), &true_camera(), None).unwrap();
    for (name, tab) in [("before", &before), ("after", &after), ("error-free", &ideal)] {
        eprintln!(
            "{name:10} n={} X rmse {:.4} Y {:.4} plane {:.4} height {:.4} (max plane {:.4})",
            tab.points.len(),
            tab.x.rmse_m,
            tab.y.rmse_m,
            tab.plane.rmse_m,
            tab.height.rmse_m,
            tab.plane.max_abs_m
        );
    }
    // Before: the injected errors partly cancel in plane (boresight vs principal point), the
    // focal-length error shows in height; the 3D RMSE is above the ~7 cm budget.
    let before_3d = before.plane.rmse_m.hypot(before.height.rmse_m);
    assert!(before_3d >= 0.07 && before.plane.rmse_m >= 0.04, "before {before_3d}");
    assert!(
        after.plane.rmse_m <= 1.1 * ideal.plane.rmse_m,
        "plane {} vs {}",
        after.plane.rmse_m,
        ideal.plane.rmse_m
    );
    assert!(
        after.height.rmse_m <= 1.1 * ideal.height.rmse_m,
        "height {} vs {}",
        after.height.rmse_m,
        ideal.height.rmse_m
    );
}

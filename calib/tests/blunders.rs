//! Blunders injected into the image observations are found, excluded and reported, and the
//! estimate stays within 3σ of the truth.

#![allow(clippy::unwrap_used)]

mod common;

use calib::{CalibOptions, calibrate};
use common::{Scene, generate, truth_value};

#[test]
fn injected_blunders_are_found_and_excluded() {
    let mut scene =
        Scene { seed: 3, exposures_per_strip: 16, control_every: 3, ..Scene::default() };
    let clean = generate(&scene);
    // Pick three control-point observations (check points are not in the adjustment).
    let control: Vec<usize> = clean
        .inputs
        .observations
        .iter()
        .enumerate()
        .filter(|(_, o)| {
            clean
                .inputs
                .points
                .iter()
                .any(|p| p.id == o.point_id && p.role == calib::PointRole::Control)
        })
        .map(|(i, _)| i)
        .collect();
    let picks = [control[10], control[control.len() / 2], control[control.len() - 7]];
    scene.blunders = vec![(picks[0], 12.0, 0.0), (picks[1], 0.0, -8.0), (picks[2], 5.0, 5.0)];
    let data = generate(&scene);
    let cal = calibrate(&data.inputs, &CalibOptions::default()).unwrap();
    for b in &cal.blunders {
        eprintln!(
            "excluded {} {} residual {:?} test {:.1} round {}",
            b.exposure, b.point_id, b.residual_px, b.test_value, b.round
        );
    }
    for &i in &picks {
        let o = &data.inputs.observations[i];
        assert!(
            cal.blunders.iter().any(|b| b.exposure == o.exposure && b.point_id == o.point_id),
            "blunder {} {} not found",
            o.exposure,
            o.point_id
        );
    }
    assert_eq!(cal.blunders.len(), 3, "false exclusions");
    // The test values of the accepted points are χ²(2): mean 2, and ~1 % above 9.21.
    let n = cal.residuals.len() as f64;
    let mean = cal.residuals.iter().map(|r| r.test_value).sum::<f64>() / n;
    let above = cal.residuals.iter().filter(|r| r.test_value > 9.21).count() as f64 / n;
    let red = cal.residuals.iter().map(|r| r.redundancy).sum::<f64>() / n;
    eprintln!(
        "mean test value {mean:.3}, share above χ²(2, 0.99) {above:.4}, mean redundancy {red:.3}"
    );
    assert!((mean - 2.0).abs() < 0.2, "mean test value {mean}");
    assert!(above < 0.03);
    assert!(red > 0.3 && red < 1.0);
    assert!((cal.sigma0_aposteriori - 1.0).abs() < 0.15, "σ0 {}", cal.sigma0_aposteriori);
    for p in &cal.parameters {
        let z = (p.value - truth_value(&p.name).unwrap()) / p.sigma;
        assert!(z.abs() < 3.0, "{} off by {z:.2}σ", p.name);
    }
    // Data snooping alone (no robust phase) finds them too, in successive rounds.
    let mut opt = CalibOptions::default();
    opt.robust.huber_k = None;
    let snoop = calibrate(&data.inputs, &opt).unwrap();
    for b in &snoop.blunders {
        eprintln!(
            "snooping excluded {} {} test {:.1} round {}",
            b.exposure, b.point_id, b.test_value, b.round
        );
    }
    assert_eq!(snoop.blunders.len(), 3);
    for &i in &picks {
        let o = &data.inputs.observations[i];
        assert!(
            snoop.blunders.iter().any(|b| b.exposure == o.exposure && b.point_id == o.point_id)
        );
    }
    // Without the robust phase and exclusion the same data give a visibly inflated σ0.
    let mut opt = CalibOptions::default();
    opt.robust.huber_k = None;
    opt.robust.max_rounds = 1;
    let naive = calibrate(&data.inputs, &opt).unwrap();
    eprintln!(
        "σ0 with blunders kept: {:.3}, excluded: {:.3}",
        naive.sigma0_aposteriori, cal.sigma0_aposteriori
    );
    assert!(naive.blunders.is_empty());
    assert!(naive.sigma0_aposteriori > 1.2);
}

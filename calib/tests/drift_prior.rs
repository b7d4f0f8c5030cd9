//! The prior on the drift constants (`CalibOptions::drift_constant_sigma`): a POS position bias
//! over a flight with a constant heading looks exactly like a lever-arm error. Without a drift
//! model the lever arm takes the bias with a σ that does not know it (far outside 3σ); with the
//! constants a priori 0 ± the bias σ every parameter is within 3σ of the truth and the lever
//! arm's σ is the bias σ.

#![allow(clippy::unwrap_used)]

mod common;

use calib::{CalibOptions, DriftGrouping, DriftModel, DriftTerms, calibrate};
use common::{Scene, generate, truth_value};

const BIAS_SIGMA_M: f64 = 0.02;

fn scene() -> Scene {
    // One constant POS position bias for the whole flight (about 1σ of 2 cm per axis).
    let c = [0.021, -0.018, 0.015, 0.0, 0.0, 0.0];
    Scene {
        seed: 5,
        exposures_per_strip: 16,
        drift: vec![(c, [0.0; 6]); 5],
        drift_per_flight: true,
        ..Scene::default()
    }
}

fn lever_z_scores(cal: &calib::Calibration) -> Vec<(String, f64, f64)> {
    cal.parameters
        .iter()
        .filter(|p| p.name.starts_with("lever_arm"))
        .map(|p| (p.name.clone(), (p.value - truth_value(&p.name).unwrap()) / p.sigma, p.sigma))
        .collect()
}

#[test]
fn without_a_drift_model_the_lever_arm_takes_the_pos_bias_unknowingly() {
    let data = generate(&scene());
    let cal = calibrate(&data.inputs, &CalibOptions::default()).unwrap();
    let z = lever_z_scores(&cal);
    eprintln!("{z:?}");
    assert!(z.iter().any(|(_, z, _)| z.abs() > 5.0), "{z:?}");
}

#[test]
fn with_the_constant_prior_every_parameter_is_within_3_sigma() {
    let data = generate(&scene());
    let att = 0.015f64.to_radians();
    let options = CalibOptions {
        drift: DriftModel { terms: DriftTerms::Constant, grouping: DriftGrouping::PerFlight },
        drift_constant_sigma: Some([BIAS_SIGMA_M, BIAS_SIGMA_M, BIAS_SIGMA_M, att, att, att]),
        ..CalibOptions::default()
    };
    let cal = calibrate(&data.inputs, &options).unwrap();
    for p in &cal.parameters {
        let Some(t) = truth_value(&p.name) else { continue };
        let z = (p.value - t) / p.sigma;
        eprintln!("{:24} est {:+.6} ± {:.6} truth {:+.6} z {z:+.2}", p.name, p.value, p.sigma, t);
        assert!(z.abs() < 3.0, "{} off by {z:.2}σ", p.name);
    }
    // The inseparable lever arm / bias pair: the horizontal lever arm's σ is about the bias σ
    // (z is also tied to the focal length over near-flat ground, its σ is larger).
    for (name, _, s) in lever_z_scores(&cal).into_iter().take(2) {
        assert!(s > 0.5 * BIAS_SIGMA_M && s < 1.5 * BIAS_SIGMA_M, "{name} σ {s}");
    }
    let idx = |n: &str| cal.correlation_names.iter().position(|x| x == n).unwrap();
    let rho = |a: &str, b: &str| cal.correlation[idx(a)][idx(b)];
    let (rn, re) = (rho("lever_arm_x", "drift_north[0]"), rho("lever_arm_x", "drift_east[0]"));
    eprintln!("ρ(lever_arm_x, drift_north) {rn:+.3}, ρ(lever_arm_x, drift_east) {re:+.3}");
    assert!(rn.abs().max(re.abs()) > 0.5);
}

//! Statistics of the error models against the scenario's configured values.
#![allow(clippy::unwrap_used)]

mod common;

use podsim::devices::pos::{PosMessage, PosModel};
use podsim::devices::rng_for;
use podsim::faults::FaultSchedule;
use podsim::gauss_markov::GaussMarkov;
use podsim::scenario::GmSpec;
use podsim::world::World;

/// σ and τ of a Gauss–Markov sequence sampled at `dt_s`: τ = −Δt / ln ρ(Δt).
fn estimate(x: &[f64], dt_s: f64) -> (f64, f64) {
    let (_, sd, rho) = common::stats(x);
    (sd, -dt_s / rho.ln())
}

#[test]
fn gauss_markov_matches_every_tower_crane_axis() {
    // The relative error of a τ estimate is ≈ √(2τ/T) for any Δt ≪ τ, so sample at Δt = τ/20
    // over T = 20 000 τ (400 000 samples): σ_τ/τ ≈ 1 %, the 5 % bound is 5σ.
    let s = common::builtin("tower-crane");
    let e = &s.pos.errors;
    let axes: [(&str, GmSpec); 6] = [
        ("north", e.north_m),
        ("east", e.east_m),
        ("down", e.down_m),
        ("roll", e.roll_deg),
        ("pitch", e.pitch_deg),
        ("heading", e.heading_deg),
    ];
    // The paper's POS spec (1σ): position 0.02 m, roll 0.015°, pitch 0.005°, heading 0.015°.
    assert_eq!(
        [e.north_m.sigma, e.roll_deg.sigma, e.pitch_deg.sigma, e.heading_deg.sigma],
        [0.02, 0.015, 0.005, 0.015]
    );
    for (k, (name, spec)) in axes.iter().enumerate() {
        let mut gm = GaussMarkov::new(spec.sigma, spec.tau_s);
        let mut rng = rng_for(99, k as u64);
        let dt_ns = (spec.tau_s / 20.0 * 1e9) as i64;
        let x: Vec<f64> = (0..400_000).map(|i| gm.sample_at(i * dt_ns, &mut rng)).collect();
        let (sd, tau) = estimate(&x, dt_ns as f64 * 1e-9);
        eprintln!("{name}: σ {sd:.6} (spec {}), τ {tau:.2} s (spec {})", spec.sigma, spec.tau_s);
        assert!((sd / spec.sigma - 1.0).abs() < 0.05, "{name}: σ {sd} vs {}", spec.sigma);
        assert!((tau / spec.tau_s - 1.0).abs() < 0.05, "{name}: τ {tau} vs {}", spec.tau_s);
    }
}

#[test]
fn white_noise_would_fail_the_tau_check() {
    // Guard that the estimator can tell: independent samples give ρ ≈ 0, τ ≈ 0.
    let mut rng = rng_for(5, 5);
    let mut gm = GaussMarkov::new(1.0, 1e-6);
    let x: Vec<f64> = (0..100_000).map(|i| gm.sample_at(i * 5_000_000, &mut rng)).collect();
    let (_, _, rho) = common::stats(&x);
    assert!(rho.abs() < 0.02);
}

#[test]
fn pos_model_errors_are_gauss_markov_at_the_pos_rate() {
    // The POS model's own error sequence at 200 Hz, with τ shortened so a test-length run holds
    // T = 10 000 τ (σ_τ/τ ≈ 1.4 %).
    let mut s = common::builtin("tower-crane");
    let tau = 0.1;
    for g in [
        &mut s.pos.errors.north_m,
        &mut s.pos.errors.east_m,
        &mut s.pos.errors.down_m,
        &mut s.pos.errors.roll_deg,
        &mut s.pos.errors.pitch_deg,
        &mut s.pos.errors.heading_deg,
    ] {
        g.tau_s = tau;
    }
    s.pos.event_marks = false;
    let sigmas = [0.02, 0.02, 0.02, 0.015, 0.005, 0.015];
    let w = World::new(s.clone());
    let mut pos = PosModel::new(&s, rng_for(1, 1));
    let faults = FaultSchedule::default();
    let mut errs: Vec<[f64; 6]> = Vec::new();
    let mut t = w.start_gps_ns;
    let mut last_epoch = None;
    while errs.len() < 200_000 {
        t += 1_000_000_000;
        for m in pos.step(&w, t, &[], &faults) {
            if let PosMessage::Solution(sol) = m.value {
                if let Some(prev) = last_epoch {
                    assert_eq!(sol.epoch_gps_ns - prev, 5_000_000, "200 Hz epochs");
                }
                last_epoch = Some(sol.epoch_gps_ns);
                errs.push(sol.errors);
            }
        }
    }
    for k in 0..6 {
        let x: Vec<f64> = errs.iter().map(|e| e[k]).collect();
        let (sd, tau_hat) = estimate(&x, 0.005);
        eprintln!(
            "POS model axis {k}: σ {sd:.6} (spec {}), τ {tau_hat:.4} s (spec {tau})",
            sigmas[k]
        );
        assert!((sd / sigmas[k] - 1.0).abs() < 0.05, "axis {k}: σ {sd}");
        assert!((tau_hat / tau - 1.0).abs() < 0.05, "axis {k}: τ {tau_hat}");
    }
}

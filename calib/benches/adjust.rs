//! 99 control points × 1000 exposures (5 strips of 200, tower-crane geometry) adjusted with
//! the default options (robust phase, blunder tests, covariance, check points none), plain least
//! squares, and the default with the Gauss–Markov POS covariance (τ 60 s / 100 s).

#![allow(clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};

#[path = "../tests/common/mod.rs"]
mod common;

fn adjust(c: &mut Criterion) {
    let scene = common::Scene {
        seed: 5,
        exposures_per_strip: 200,
        control_every: 1,
        ..common::Scene::default()
    };
    let data = common::generate(&scene);
    eprintln!(
        "{} exposures, {} points, {} image observations",
        data.inputs.exposures.len(),
        data.inputs.points.len(),
        data.inputs.observations.len()
    );
    let options = calib::CalibOptions::default();
    let t = std::time::Instant::now();
    let cal = calib::calibrate(&data.inputs, &options).unwrap();
    eprintln!(
        "one run: {:?}, {} LM iterations, sigma0 {:.3}, {} blunders",
        t.elapsed(),
        cal.iterations,
        cal.sigma0_aposteriori,
        cal.blunders.len()
    );
    let mut g = c.benchmark_group("adjust");
    g.sample_size(10);
    g.bench_function("99pts_1000exp_default", |b| {
        b.iter(|| calib::calibrate(&data.inputs, &options).unwrap())
    });
    let ls = calib::CalibOptions {
        robust: calib::RobustOptions { huber_k: None, max_rounds: 1, ..Default::default() },
        ..Default::default()
    };
    g.bench_function("99pts_1000exp_plain_least_squares", |b| {
        b.iter(|| calib::calibrate(&data.inputs, &ls).unwrap())
    });
    let gm = calib::CalibOptions {
        pos_correlation_time_s: Some([60.0, 60.0, 60.0, 100.0, 100.0, 100.0]),
        ..Default::default()
    };
    g.bench_function("99pts_1000exp_default_gauss_markov_pos", |b| {
        b.iter(|| calib::calibrate(&data.inputs, &gm).unwrap())
    });
    g.finish();
}

criterion_group!(benches, adjust);
criterion_main!(benches);

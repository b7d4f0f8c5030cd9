//! Exposure-to-EO latency: the engine's work from the moment the last input an exposure waits for
//! arrives (a POS solution bracketing it) to the EO being ready — interpolation, kinematic chain
//! and covariance propagation — measured against a baseline of feeding a POS solution that
//! completes no exposure, in the same run.
#![allow(clippy::unwrap_used)]

use podd_core::clock::{GpsNs, HostNs};
use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use podd_core::fusion::engine::{Axis, Engine, Input, PosSample};

const G0: i64 = 1_400_000_000_000_000_000;
const OFF: i64 = G0 - 10_000_000_000;

fn sample(t: i64) -> PosSample {
    PosSample {
        gps_ns: GpsNs(t),
        lat_rad: 30.5f64.to_radians(),
        lon_rad: 114.35f64.to_radians(),
        height_m: 90.0 + (t - G0) as f64 * 1e-12,
        vel_ned_mps: [1.3, 0.75, 0.0],
        roll_rad: 0.001,
        pitch_rad: -0.002,
        azimuth_rad: 0.52,
        status_ok: true,
    }
}

fn engine() -> Engine {
    let s = podsim::scenario::Scenario::load("tower-crane").unwrap();
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let mut e = Engine::new(cfg.engine).unwrap();
    for k in 0..400 {
        let t = G0 + k * 5_000_000;
        e.feed(
            HostNs(t - OFF + 1_000_000),
            Input::Pos { host_rx_ns: Some(HostNs(t - OFF + 1_000_000)), sample: sample(t) },
        );
        e.feed(
            HostNs(t - OFF),
            Input::Encoder { axis: Axis::Azimuth, host_ns: HostNs(t - OFF), angle_rad: 0.0 },
        );
        e.feed(
            HostNs(t - OFF),
            Input::Encoder {
                axis: Axis::Elevation,
                host_ns: HostNs(t - OFF),
                angle_rad: -std::f64::consts::FRAC_PI_2,
            },
        );
    }
    e
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("exposure_to_eo");
    // Baseline: a POS solution that completes nothing.
    g.bench_function("baseline_pos_input", |b| {
        let mut e = engine();
        let mut t = G0 + 400 * 5_000_000;
        b.iter(|| {
            t += 5_000_000;
            e.feed(
                HostNs(t - OFF + 1_000_000),
                Input::Pos { host_rx_ns: Some(HostNs(t - OFF + 1_000_000)), sample: sample(t) },
            );
            black_box(e.poll());
        });
    });
    // A strobe whose mid-exposure is already bracketed: fused at once (fresh engine per sample).
    g.bench_function("mark_to_eo", |b| {
        b.iter_batched(
            engine,
            |mut e| {
                let edge = G0 + 1_000_000_000 + 1_234_567;
                e.feed(HostNs(edge - OFF), Input::Mark { input: 1, edge_gps_ns: GpsNs(edge) });
                black_box(e.poll().expect("fused"))
            },
            BatchSize::LargeInput,
        );
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

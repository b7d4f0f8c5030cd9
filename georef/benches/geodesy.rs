//! Throughput of the geodesy kernels: geodetic → ECEF, ECEF → geodetic, transverse Mercator
//! forward and inverse.

#![allow(clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use georef::projection::{Hemisphere, Zone};
use georef::{Ecef, Ellipsoid, Geodetic};

/// A fixed spread of airborne points (deterministic, no RNG dependency).
fn points() -> Vec<Geodetic> {
    (0..1000)
        .map(|i| {
            let t = f64::from(i);
            Geodetic::from_degrees(
                -80.0 + (t * 0.161_803) % 160.0,
                -180.0 + (t * 0.377_777) % 360.0,
                -500.0 + (t * 37.1) % 12_000.0,
            )
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let w = Ellipsoid::WGS84;
    let pts = points();
    let ecef: Vec<Ecef> = pts.iter().map(|g| w.geodetic_to_ecef(g)).collect();
    // TM inputs within ±3° of zone 31's central meridian (3°E).
    let tm = Zone::utm(31, Hemisphere::North).expect("zone").projection(&w);
    let tm_in: Vec<(f64, f64)> =
        pts.iter().map(|g| (g.lat_rad, (3.0 + (g.lon_deg() % 3.0)).to_radians())).collect();
    let tm_out: Vec<(f64, f64)> = tm_in
        .iter()
        .map(|&(la, lo)| {
            let f = tm.forward(la, lo).expect("in domain");
            (f.easting_m, f.northing_m)
        })
        .collect();

    let mut g = c.benchmark_group("geodesy");
    g.throughput(Throughput::Elements(pts.len() as u64));
    g.bench_function("geodetic_to_ecef", |b| {
        b.iter(|| {
            for p in &pts {
                black_box(w.geodetic_to_ecef(black_box(p)));
            }
        })
    });
    g.bench_function("ecef_to_geodetic", |b| {
        b.iter(|| {
            for p in &ecef {
                black_box(w.ecef_to_geodetic(black_box(p)));
            }
        })
    });
    g.bench_function("tm_forward", |b| {
        b.iter(|| {
            for &(la, lo) in &tm_in {
                black_box(tm.forward(black_box(la), black_box(lo)).ok());
            }
        })
    });
    g.bench_function("tm_inverse", |b| {
        b.iter(|| {
            for &(e, n) in &tm_out {
                black_box(tm.inverse(black_box(e), black_box(n)).ok());
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

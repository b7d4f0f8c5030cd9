//! Pixel → ground throughput (one core): `cargo bench -p georef --bench locate`.
//!
//! Each iteration locates a 32×32 grid of pixels spread over a 1920×1080 image on the surface of
//! a given ellipsoidal height (0 m, or 150 m to exercise the Newton step); the reported throughput is solutions per second.
//! `locate_with_covariance_cpu_time` does the same grid with covariance, analytic and by the
//! former finite differences, and prints the ratio (issue 18: ≥ 2 M/s per core).

#![allow(clippy::unwrap_used)]

use std::hint::black_box;

use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use georef::attitude::body_to_local;
use georef::camera::{BrownConrady, CameraConfig, CameraModel};
use georef::chain::{ChainConfig, ChainSigmas, GimbalAngles, KinematicChain, PosPose, PoseRates};
use georef::intersect::{Ellipsoid, locate_pixel, locate_with_covariance};

#[path = "../tests/support/fd_locate.rs"]
mod fd_locate;

/// Per-thread CPU time (`CLOCK_THREAD_CPUTIME_ID`): on this shared 2-core machine (load ≈ 8)
/// wall time measures the scheduler, not the code; CPU time gives the per-core figure.
struct ThreadCpuTime {
    wall: WallTime,
}

fn thread_cpu_now() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec we own; the clock id is a constant.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

impl Measurement for ThreadCpuTime {
    type Intermediate = Duration;
    type Value = Duration;

    fn start(&self) -> Duration {
        thread_cpu_now()
    }
    fn end(&self, i: Duration) -> Duration {
        thread_cpu_now() - i
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        self.wall.formatter()
    }
}

fn camera(d: BrownConrady) -> CameraModel {
    CameraModel::from_config(&CameraConfig {
        image_width_px: 1920,
        image_height_px: 1080,
        pixel_pitch_um: Some(5.5),
        focal_length_mm: Some(17.0),
        focal_length_px: None,
        principal_point_offset_px: [2.0, -1.5],
        distortion: d,
        sigma: Default::default(),
    })
    .unwrap()
}

fn setup(elevation_deg: f64, height_m: f64) -> (KinematicChain, PosPose, GimbalAngles) {
    let chain = KinematicChain::from_config(&ChainConfig {
        lever_arm_m: [0.3, -0.2, 0.5],
        boresight_rpy_deg: [0.05, -0.03, 0.1],
        ..Default::default()
    })
    .unwrap();
    let pos = PosPose::from_geodetic(
        &Ellipsoid::WGS84,
        30f64.to_radians(),
        114f64.to_radians(),
        height_m,
        body_to_local(0.02, -0.01, 0.8),
    );
    let g = GimbalAngles { azimuth_rad: 0.6, elevation_rad: elevation_deg.to_radians() };
    (chain, pos, g)
}

fn pixels() -> Vec<(f64, f64)> {
    let mut v = Vec::with_capacity(1024);
    for i in 0..32 {
        for j in 0..32 {
            v.push((i as f64 * 61.9 + 0.3, j as f64 * 34.8 + 0.7));
        }
    }
    v
}

fn bench_throughput(c: &mut Criterion<ThreadCpuTime>) {
    let ell = Ellipsoid::WGS84;
    let px = pixels();
    let mut group = c.benchmark_group("pixel_to_ground_cpu_time");
    group.throughput(Throughput::Elements(px.len() as u64));
    let dist = BrownConrady { k1: -0.15, k2: 0.05, k3: -0.01, p1: 2e-4, p2: -1e-4 };
    for (name, cam, elevation, height, ground) in [
        ("nadir_40m_no_distortion", camera(BrownConrady::default()), -90.0, 40.0, 0.0),
        ("oblique_1000m_distortion", camera(dist), -35.0, 1000.0, 0.0),
        ("oblique_1000m_distortion_ground_h150", camera(dist), -35.0, 1000.0, 150.0),
    ] {
        let (chain, pos, g) = setup(elevation, height);
        let pose = chain.camera_pose(&pos, &g);
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for &(u, v) in &px {
                    let p = locate_pixel(&ell, &cam, black_box(&pose), u, v, ground).unwrap();
                    acc += p.x;
                }
                acc
            })
        });
    }
    group.finish();
}

fn bench_pose(c: &mut Criterion) {
    let ell = Ellipsoid::WGS84;
    let (chain, pos, g) = setup(-35.0, 1000.0);
    let cam = camera(BrownConrady::default());
    c.bench_function("chain_camera_pose", |b| {
        b.iter(|| chain.camera_pose(black_box(&pos), black_box(&g)))
    });
    let sig = ChainSigmas {
        position_ned_m: [0.02; 3],
        attitude_rpy_rad: [2.6e-4, 8.7e-5, 2.6e-4],
        gimbal_rad: [1e-5; 2],
        time_s: 5e-5,
        boresight_rad: [1e-4; 3],
        ..Default::default()
    };
    let rates = PoseRates::default();
    c.bench_function("chain_pose_covariance", |b| {
        b.iter(|| chain.pose_covariance(black_box(&pos), &g, &rates, &sig))
    });
    let cov = chain.pose_covariance(&pos, &g, &rates, &sig);
    let pose = chain.camera_pose(&pos, &g);
    c.bench_function("locate_with_covariance", |b| {
        b.iter(|| {
            locate_with_covariance(&ell, &cam, black_box(&pose), &cov, 900.0, 500.0, 0.5, 0.0, 0.3)
                .unwrap()
        })
    });
}

/// `locate_with_covariance` (analytic Jacobian) against the finite-difference version it
/// replaced (`tests/support/fd_locate.rs`) in the same run, per core (thread CPU time): the
/// bench's oblique geometry with distortion, on the ellipsoid and at 150 m (a Newton step), and
/// the ratio of the two printed at the end.
fn bench_covariance(c: &mut Criterion<ThreadCpuTime>) {
    let ell = Ellipsoid::WGS84;
    let sig = ChainSigmas {
        position_ned_m: [0.02; 3],
        attitude_rpy_rad: [2.6e-4, 8.7e-5, 2.6e-4],
        gimbal_rad: [1e-5; 2],
        time_s: 5e-5,
        boresight_rad: [1e-4; 3],
        ..Default::default()
    };
    let dist = BrownConrady { k1: -0.15, k2: 0.05, k3: -0.01, p1: 2e-4, p2: -1e-4 };
    let cam = camera(dist);
    let px = pixels();
    let mut group = c.benchmark_group("locate_with_covariance_cpu_time");
    group.throughput(Throughput::Elements(px.len() as u64));
    let mut rates = Vec::new();
    for (name, ground) in
        [("oblique_1000m_distortion", 0.0), ("oblique_1000m_distortion_ground_h150", 150.0)]
    {
        let (chain, pos, g) = setup(-35.0, 1000.0);
        let pose = chain.camera_pose(&pos, &g);
        let cov = chain.pose_covariance(&pos, &g, &PoseRates::default(), &sig);
        let analytic = || {
            let mut acc = 0.0;
            for &(u, v) in &px {
                let p = locate_with_covariance(
                    &ell,
                    &cam,
                    black_box(&pose),
                    &cov,
                    u,
                    v,
                    0.5,
                    ground,
                    0.3,
                )
                .unwrap();
                acc += p.sigma_3d_m;
            }
            acc
        };
        let fd = || {
            let mut acc = 0.0;
            for &(u, v) in &px {
                let p = fd_locate::locate_with_covariance_fd(
                    &ell,
                    &cam,
                    black_box(&pose),
                    &cov,
                    u,
                    v,
                    0.5,
                    ground,
                    0.3,
                    1.0,
                )
                .unwrap();
                acc += p.sigma_3d_m;
            }
            acc
        };
        group.bench_function(format!("{name}/analytic"), |b| b.iter(analytic));
        group.bench_function(format!("{name}/finite_differences"), |b| b.iter(fd));
        // The ratio from a direct timing of both in this run (thread CPU time, 1 s each).
        let rate = |f: &dyn Fn() -> f64| {
            let (start, mut n) = (thread_cpu_now(), 0u64);
            while thread_cpu_now() - start < Duration::from_secs(1) {
                black_box(f());
                n += px.len() as u64;
            }
            n as f64 / (thread_cpu_now() - start).as_secs_f64()
        };
        rates.push((name, rate(&analytic), rate(&fd)));
    }
    group.finish();
    for (name, a, f) in rates {
        println!(
            "locate_with_covariance {name}: analytic {:.2} M/s, finite differences {:.3} M/s per core: {:.1}×",
            a / 1e6,
            f / 1e6,
            a / f
        );
    }
}

criterion_group! {
    name = throughput;
    config = Criterion::default().with_measurement(ThreadCpuTime { wall: WallTime });
    targets = bench_throughput
}
criterion_group! {
    name = covariance;
    config = Criterion::default().with_measurement(ThreadCpuTime { wall: WallTime });
    targets = bench_covariance
}
criterion_group!(pose, bench_pose);
criterion_main!(throughput, covariance, pose);

//! `locate_with_covariance` (analytic Jacobian) against the finite-difference version it
//! replaced (`support/fd_locate.rs`, the former code).
//!
//! Random poses, pixels and surface heights: cameras 30 m to 3 km above the surface, rays from
//! nadir down to 2° below the horizon, surfaces at 0 m (where the raised ellipsoid is exact and
//! `intersect_height` needs no Newton step), 150 m (one Newton step) and random heights, with and
//! without lens distortion and interior-orientation σ. The located point must be the same bit
//! for bit (the same ray and intersection); the covariance must agree to the finite
//! differences' own error, which has two parts:
//!
//! * truncation: central differences are off by `h²/6·f‴/f′`; the ray's depression ε makes the
//!   map sharper (the range goes as 1/sin ε), so the bound is stated in terms of
//!   `(100 µrad/sin ε)²`, the squared relative change a 100 µrad attitude step makes (< 3e-7
//!   steeper than 10°). Near the horizon, where it dominates, halving the steps brings the
//!   finite differences about 4× closer to the analytic value, which shows the difference is
//!   theirs;
//! * the height column: `intersect_height` accepts a point within 1e-5 m of the surface, which
//!   leaves the former differences' height column 1.4e-6 relative off on a surface at 0 m
//!   (2.8e-6 in its variance; `height_column_against_a_tight_intersection`).

#![allow(clippy::unwrap_used)]

#[path = "support/fd_locate.rs"]
mod fd_locate;

use fd_locate::locate_with_covariance_fd;
use georef::attitude::ecef_from_ned;
use georef::camera::{BrownConrady, CameraConfig, CameraModel, InteriorSigmas};
use georef::chain::CameraPose;
use georef::intersect::{Ellipsoid, LocatedPoint, geodetic_to_ecef, locate_with_covariance};
use nalgebra::{Matrix3, SMatrix, Unit, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

const ELL: Ellipsoid = Ellipsoid::WGS84;

fn camera(distortion: BrownConrady, sigma: InteriorSigmas) -> CameraModel {
    CameraModel::from_config(&CameraConfig {
        image_width_px: 1920,
        image_height_px: 1080,
        pixel_pitch_um: Some(5.5),
        focal_length_mm: Some(17.0),
        focal_length_px: None,
        principal_point_offset_px: [2.0, -1.5],
        distortion,
        sigma,
    })
    .unwrap()
}

fn normal(rng: &mut StdRng) -> f64 {
    StandardNormal.sample(rng)
}

/// A random pose covariance: position σ 1 cm–0.5 m, attitude σ 10 µrad–1 mrad, axes correlated.
fn pose_covariance(rng: &mut StdRng) -> SMatrix<f64, 6, 6> {
    let m = SMatrix::<f64, 6, 6>::from_fn(|_, _| normal(rng));
    let mut d = SMatrix::<f64, 6, 6>::zeros();
    for k in 0..3 {
        d[(k, k)] = 10f64.powf(rng.random_range(-2.0..-0.3));
        d[(k + 3, k + 3)] = 10f64.powf(rng.random_range(-5.0..-3.0));
    }
    d * (m * m.transpose() / 6.0 + SMatrix::identity() * 0.2) * d
}

/// One random case: the camera, a pose whose pixel `(u, v)` looks `depression_rad` below the
/// horizon, the surface height.
struct Case {
    camera: CameraModel,
    pose: CameraPose,
    cov: SMatrix<f64, 6, 6>,
    u: f64,
    v: f64,
    pixel_sigma: f64,
    height: f64,
    height_sigma: f64,
    depression_rad: f64,
}

impl Case {
    fn analytic(&self) -> LocatedPoint {
        locate_with_covariance(
            &ELL,
            &self.camera,
            &self.pose,
            &self.cov,
            self.u,
            self.v,
            self.pixel_sigma,
            self.height,
            self.height_sigma,
        )
        .unwrap()
    }
    fn fd(&self, step_scale: f64) -> LocatedPoint {
        locate_with_covariance_fd(
            &ELL,
            &self.camera,
            &self.pose,
            &self.cov,
            self.u,
            self.v,
            self.pixel_sigma,
            self.height,
            self.height_sigma,
            step_scale,
        )
        .unwrap()
    }
}

fn random_case(rng: &mut StdRng, k: usize) -> Case {
    let distortion = if k.is_multiple_of(2) {
        BrownConrady::default()
    } else {
        BrownConrady { k1: -0.15, k2: 0.05, k3: -0.01, p1: 2e-4, p2: -1e-4 }
    };
    let sigma = if k.is_multiple_of(3) {
        InteriorSigmas {
            focal_length_px: 3.0,
            principal_point_px: [1.0, 1.5],
            distortion: [1e-3, 5e-4, 1e-4, 1e-5, 1e-5],
        }
    } else {
        InteriorSigmas::default()
    };
    let camera = camera(distortion, sigma);
    let height = match k % 3 {
        0 => 0.0,
        1 => 150.0,
        _ => rng.random_range(-80.0..2000.0),
    };
    let lat = rng.random_range(-70f64..70.0).to_radians();
    let lon = rng.random_range(-180f64..180.0).to_radians();
    let position = geodetic_to_ecef(&ELL, lat, lon, height + rng.random_range(30.0..3000.0));
    // Depression from 2° (near the horizon) to the nadir; a third of the cases below 10°.
    let depression_rad = if k % 3 == 2 {
        rng.random_range(2f64..10.0).to_radians()
    } else {
        rng.random_range(10f64..90.0).to_radians()
    };
    let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
    let ned = Vector3::new(
        depression_rad.cos() * azimuth.cos(),
        depression_rad.cos() * azimuth.sin(),
        depression_rad.sin(),
    );
    let want = Unit::new_normalize(ecef_from_ned(lat, lon) * ned);
    let (u, v) = (rng.random_range(0.0..1919.0), rng.random_range(0.0..1079.0));
    let ray = camera.pixel_to_ray_cam(u, v).unwrap();
    let turn = UnitQuaternion::rotation_between_axis(&ray, &want).unwrap();
    let roll = UnitQuaternion::from_axis_angle(&want, rng.random_range(0.0..std::f64::consts::TAU));
    Case {
        camera,
        pose: CameraPose { position_ecef_m: position, ecef_from_cam: roll * turn },
        cov: pose_covariance(rng),
        u,
        v,
        pixel_sigma: rng.random_range(0.1..1.0),
        height,
        height_sigma: rng.random_range(0.0..2.0),
        depression_rad,
    }
}

/// Largest element difference relative to the largest element.
fn rel(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

#[test]
fn analytic_covariance_is_the_finite_difference_one() {
    let mut rng = StdRng::seed_from_u64(2_000_000);
    let (mut worst_steep, mut worst_grazing) = (0.0f64, 0.0f64);
    let mut worst_sigma = 0.0f64;
    let mut worst_grazing_case: Option<(f64, usize)> = None;
    let cases = 3000;
    let mut all = Vec::with_capacity(cases);
    for k in 0..cases {
        let c = random_case(&mut rng, k);
        let a = c.analytic();
        let f = c.fd(1.0);
        assert_eq!(a.point_ecef_m, f.point_ecef_m, "case {k}: point");
        let r = rel(&a.covariance_ned_m2, &f.covariance_ned_m2);
        // The finite differences' truncation error scale at this depression, plus the error
        // of their height column (see `height_column_against_a_tight_intersection`).
        let scale = (1e-4 / c.depression_rad.sin()).powi(2);
        assert!(
            r < 4e-6 + 30.0 * scale,
            "case {k}: covariance off by {r:e} (ε {:.1}°)",
            c.depression_rad.to_degrees()
        );
        let s = (a.sigma_3d_m / f.sigma_3d_m - 1.0).abs();
        if c.depression_rad > 10f64.to_radians() {
            worst_steep = worst_steep.max(r);
            worst_sigma = worst_sigma.max(s);
        } else {
            worst_grazing = worst_grazing.max(r);
            if worst_grazing_case.is_none_or(|(w, _)| r > w) {
                worst_grazing_case = Some((r, k));
            }
        }
        all.push(c);
    }
    eprintln!(
        "{cases} cases: covariance difference ≤ {worst_steep:e} relative (depression > 10°), \
         ≤ {worst_grazing:e} (2–10°); σ_3d within {worst_sigma:e} relative (> 10°)"
    );
    // Near the horizon the truncation error dominates: halving the finite-difference steps
    // must bring them about 4× closer to the analytic value.
    let (r, k) = worst_grazing_case.unwrap();
    let c = &all[k];
    let a = c.analytic().covariance_ned_m2;
    let half = rel(&a, &c.fd(0.5).covariance_ned_m2);
    eprintln!(
        "worst grazing case {k} (ε {:.1}°, height {} m): {r:e} with the former steps, {half:e} \
         with half",
        c.depression_rad.to_degrees(),
        c.height
    );
    assert!(half < r / 3.0, "halving the steps: {r:e} → {half:e}");
}

/// The ray's point at geodetic height `height_m`, to rounding: Newton on the exact
/// `ecef_to_geodetic` height from `locate_pixel`'s point (quadratic convergence: four steps).
fn tight_hit(c: &Case, height_m: f64) -> Vector3<f64> {
    let d = c.pose.ecef_from_cam * c.camera.pixel_to_ray_cam(c.u, c.v).unwrap().into_inner();
    let mut x =
        georef::intersect::locate_pixel(&ELL, &c.camera, &c.pose, c.u, c.v, height_m).unwrap();
    for _ in 0..4 {
        let (lat, lon, h) = georef::intersect::ecef_to_geodetic(&ELL, &x);
        let up = -(ecef_from_ned(lat, lon) * Vector3::z());
        x -= d * ((h - height_m) / up.dot(&d));
    }
    x
}

#[test]
fn height_column_against_a_tight_intersection() {
    // `intersect_height` accepts a point within 1e-5 m of the surface, and for a 1 cm step the
    // raised ellipsoid it starts from is within that (it is off by ~1.4e-6·h): the former
    // finite differences' height column was off by up to 1.4e-6 relative, 2.8e-6 in the
    // variance it gives. Central differences
    // (±1 m: the map is linear to ~1e-13 over that) of an intersection tightened to rounding
    // agree with the analytic column to < 1e-8.
    let mut rng = StdRng::seed_from_u64(99);
    let mut worst_fd = 0.0f64;
    let mut worst_tight = 0.0f64;
    for k in 0..300 {
        let mut c = random_case(&mut rng, 3 * k + 1);
        c.camera.interior_sigma = InteriorSigmas::default();
        (c.cov, c.pixel_sigma, c.height_sigma, c.height) = (SMatrix::zeros(), 0.0, 1.0, 0.0);
        // Only the height: the covariance is b·bᵀ, b the point's shift per metre.
        let a = c.analytic().covariance_ned_m2;
        let f = c.fd(1.0).covariance_ned_m2;
        let (lat, lon, _) = georef::intersect::ecef_to_geodetic(&ELL, &tight_hit(&c, 0.0));
        let b =
            ecef_from_ned(lat, lon).inverse() * (tight_hit(&c, 1.0) - tight_hit(&c, -1.0)) / 2.0;
        worst_fd = worst_fd.max(rel(&a, &f));
        worst_tight = worst_tight.max(rel(&a, &(b * b.transpose())));
    }
    eprintln!(
        "height column: former finite differences {worst_fd:e} relative, tight ones {worst_tight:e}"
    );
    assert!(worst_tight < 1e-8, "{worst_tight:e}");
}

#[test]
fn the_150_m_newton_case_and_a_ray_near_the_horizon_of_the_bench() {
    // The bench's geometry (30° N 114° E, 1000 m, 35° down) on the ellipsoid and at 150 m, and
    // the same camera 2.5° below the horizon.
    let cam = camera(
        BrownConrady { k1: -0.15, k2: 0.05, k3: -0.01, p1: 2e-4, p2: -1e-4 },
        InteriorSigmas::default(),
    );
    let (lat, lon) = (30f64.to_radians(), 114f64.to_radians());
    let position = geodetic_to_ecef(&ELL, lat, lon, 1000.0);
    let sig = [0.02, 0.02, 0.03, 2.6e-4, 8.7e-5, 2.6e-4];
    let cov = SMatrix::<f64, 6, 6>::from_diagonal(&nalgebra::SVector::from(sig.map(|s| s * s)));
    for (depression_deg, height, tol) in
        [(35.0, 0.0, 1e-6), (35.0, 150.0, 1e-6), (2.5, 150.0, 1e-4)]
    {
        let e = f64::to_radians(depression_deg);
        let want = Unit::new_normalize(
            ecef_from_ned(lat, lon) * Vector3::new(e.cos() * 0.6, e.cos() * 0.8, e.sin()),
        );
        let ray = cam.pixel_to_ray_cam(900.0, 500.0).unwrap();
        let pose = CameraPose {
            position_ecef_m: position,
            ecef_from_cam: UnitQuaternion::rotation_between_axis(&ray, &want).unwrap(),
        };
        let c = Case {
            camera: cam,
            pose,
            cov,
            u: 900.0,
            v: 500.0,
            pixel_sigma: 0.5,
            height,
            height_sigma: 0.3,
            depression_rad: e,
        };
        let (a, f) = (c.analytic(), c.fd(1.0));
        let r = rel(&a.covariance_ned_m2, &f.covariance_ned_m2);
        eprintln!(
            "ε {depression_deg}°, h {height} m: σ_3d {:.6} m (finite differences {:.6} m), \
             covariance difference {r:e}",
            a.sigma_3d_m, f.sigma_3d_m
        );
        assert_eq!(a.point_ecef_m, f.point_ecef_m);
        assert!(r < tol, "ε {depression_deg}°, h {height}: {r:e}");
    }
}

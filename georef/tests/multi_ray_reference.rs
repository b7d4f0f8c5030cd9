//! `intersect_rays_with_covariance` against the pairwise formula it replaced.
//!
//! The library sums the correlated cross-covariance `Σ_{i<j} ρᵢⱼ·Gᵢ·Gⱼᵀ` with the exponential
//! kernel's recursion in time order (O(n)) and finds the spread angle with a bounded pair
//! search; [`pairwise_reference`] below is the former implementation, kept here verbatim in its
//! arithmetic: every pair visited, `ρᵢⱼ = exp(−|tᵢ − tⱼ|/τ)` evaluated per pair, one `acos` per
//! pair. On random geometries (passes, orbits, scattered cameras; unsorted and repeated exposure
//! times; with and without correlation; with lens distortion) the two must agree: the point and
//! the RMS miss exactly (the same arithmetic), the spread angle bit for bit (the bound only skips
//! pairs that cannot be the widest), the covariance to 1e-9 relative to its largest element (the
//! sums are taken in another order, so they differ by rounding only).

#![allow(clippy::unwrap_used)]

use georef::attitude::ecef_from_ned;
use georef::camera::{BrownConrady, CameraConfig, CameraModel};
use georef::chain::CameraPose;
use georef::intersect::{
    Ellipsoid, IntersectError, MultiRayFix, RayObservation, ecef_to_geodetic, geodetic_to_ecef,
    intersect_rays_with_covariance,
};
use nalgebra::{Matrix3, SMatrix, Unit, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

const ELL: Ellipsoid = Ellipsoid::WGS84;

/// The ray of an observation with parameter `i` (0–2 position NED, 3–5 attitude NED, 6–7 pixel)
/// moved by `h` (the library's private `RayObservation::ray`, from public parts).
fn ray(
    o: &RayObservation<'_>,
    ecef_from_ned: &nalgebra::Rotation3<f64>,
    i: Option<usize>,
    h: f64,
) -> Result<(Vector3<f64>, Unit<Vector3<f64>>), IntersectError> {
    let mut p = o.pose;
    let (mut u, mut v) = (o.u_px, o.v_px);
    match i {
        Some(i @ 0..=2) => {
            let mut d = Vector3::zeros();
            d[i] = h;
            p.position_ecef_m += ecef_from_ned * d;
        }
        Some(i @ 3..=5) => {
            let mut d = Vector3::zeros();
            d[i - 3] = h;
            p.ecef_from_cam = UnitQuaternion::from_scaled_axis(ecef_from_ned * d) * p.ecef_from_cam;
        }
        Some(6) => u += h,
        Some(7) => v += h,
        _ => {}
    }
    let r = o.camera.pixel_to_ray_cam(u, v)?;
    Ok((p.position_ecef_m, Unit::new_unchecked(p.ecef_from_cam * r.into_inner())))
}

/// The former O(n²) `intersect_rays_with_covariance`: the same estimate and per-ray Jacobians,
/// the spread as the largest pairwise `acos`, the cross-covariance pair by pair.
fn pairwise_reference(
    ell: &Ellipsoid,
    obs: &[RayObservation<'_>],
    times_ns: &[i64],
    correlation_time_ns: Option<i64>,
    min_angle_rad: f64,
) -> Result<MultiRayFix, IntersectError> {
    let n = obs.len();
    if n < 2 || times_ns.len() != n {
        return Err(IntersectError::TooFewRays { rays: n });
    }
    let frames: Vec<_> = obs
        .iter()
        .map(|o| {
            let (lat, lon, _) = ecef_to_geodetic(ell, &o.pose.position_ecef_m);
            ecef_from_ned(lat, lon)
        })
        .collect();
    let rays = obs
        .iter()
        .zip(&frames)
        .map(|(o, f)| ray(o, f, None, 0.0))
        .collect::<Result<Vec<_>, _>>()?;
    let mut spread = 0.0f64;
    for (i, a) in rays.iter().enumerate() {
        for b in &rays[i + 1..] {
            spread = spread.max(a.1.dot(&b.1).clamp(-1.0, 1.0).acos());
        }
    }
    if spread < min_angle_rad {
        return Err(IntersectError::ParallelRays { angle_rad: spread });
    }
    let r0 = rays[0].0;
    let proj = |d: &Unit<Vector3<f64>>| Matrix3::identity() - d.into_inner() * d.transpose();
    let normal = |w: &[f64]| {
        let mut a = Matrix3::zeros();
        let mut b = Vector3::zeros();
        for ((o, d), wi) in rays.iter().zip(w) {
            let p = proj(d) * *wi;
            a += p;
            b += p * (o - r0);
        }
        (a, b)
    };
    let solve = |a: &Matrix3<f64>, b: &Vector3<f64>| {
        a.try_inverse().map(|ai| ai * b).ok_or(IntersectError::TooFewRays { rays: n })
    };
    let (a, b) = normal(&vec![1.0; n]);
    let x0 = solve(&a, &b)?;
    let w: Vec<f64> = obs
        .iter()
        .zip(&rays)
        .map(|(o, (org, _))| {
            let c = &o.pose_covariance;
            let range = (x0 - (org - r0)).norm();
            let ang = (c[(3, 3)] + c[(4, 4)] + c[(5, 5)]) / 3.0
                + (o.pixel_sigma_px / o.camera.focal_length_px).powi(2);
            let s2 = (c[(0, 0)] + c[(1, 1)] + c[(2, 2)]) / 3.0 + range * range * ang;
            if s2 > 0.0 && s2.is_finite() { 1.0 / s2 } else { 1.0 }
        })
        .collect();
    let (a, b) = normal(&w);
    let x = solve(&a, &b)?;
    for (i, (o, d)) in rays.iter().enumerate() {
        if (x - (o - r0)).dot(d) <= 0.0 {
            return Err(IntersectError::BehindRay { ray: u8::try_from(i + 1).unwrap_or(u8::MAX) });
        }
    }
    let point = r0 + x;
    let (lat, lon, _) = ecef_to_geodetic(ell, &point);
    let ned_from_ecef = ecef_from_ned(lat, lon).inverse();
    const STEPS: [f64; 8] = [1e-2, 1e-2, 1e-2, 1e-4, 1e-4, 1e-4, 1e-1, 1e-1];
    let mut pose_g = Vec::with_capacity(n);
    let mut cov = Matrix3::zeros();
    for (i, o) in obs.iter().enumerate() {
        let (oi, di) = &rays[i];
        let pi = proj(di) * w[i];
        let mut jac = SMatrix::<f64, 3, 8>::zeros();
        for (k, h) in STEPS.iter().enumerate() {
            let moved = |sign: f64| -> Result<Vector3<f64>, IntersectError> {
                let (om, dm) = ray(o, &frames[i], Some(k), sign * h)?;
                let pm = proj(&dm) * w[i];
                let am = a - pi + pm;
                let bm = b - pi * (oi - r0) + pm * (om - r0);
                solve(&am, &bm)
            };
            let col = ned_from_ecef * (moved(1.0)? - moved(-1.0)?) / (2.0 * h);
            jac.set_column(k, &col);
        }
        let jp = jac.fixed_view::<3, 2>(0, 6).into_owned();
        cov +=
            jp * o.camera.pixel_covariance_px2(o.u_px, o.v_px, o.pixel_sigma_px) * jp.transpose();
        let c = o.pose_covariance;
        let eig = nalgebra::SymmetricEigen::new((c + c.transpose()) / 2.0);
        let sqrt = eig.eigenvectors
            * SMatrix::<f64, 6, 6>::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0).sqrt()))
            * eig.eigenvectors.transpose();
        pose_g.push(jac.fixed_view::<3, 6>(0, 0).into_owned() * sqrt);
    }
    for i in 0..n {
        cov += pose_g[i] * pose_g[i].transpose();
        if let Some(tau) = correlation_time_ns.filter(|t| *t > 0) {
            for j in i + 1..n {
                let rho = (-((times_ns[i] - times_ns[j]).abs() as f64) / tau as f64).exp();
                let cross = pose_g[i] * pose_g[j].transpose() * rho;
                cov += cross + cross.transpose();
            }
        }
    }
    let rms_miss =
        (rays.iter().map(|(o, d)| (proj(d) * (x - (o - r0))).norm_squared()).sum::<f64>()
            / n as f64)
            .sqrt();
    Ok(MultiRayFix {
        point_ecef_m: point,
        covariance_ned_m2: cov,
        rays: n,
        rms_miss_m: rms_miss,
        spread_angle_rad: spread,
    })
}

fn camera(distortion: BrownConrady) -> CameraModel {
    CameraModel::from_config(&CameraConfig {
        image_width_px: 1920,
        image_height_px: 1080,
        pixel_pitch_um: Some(5.5),
        focal_length_mm: Some(17.0),
        focal_length_px: None,
        principal_point_offset_px: [2.0, -1.5],
        distortion,
        sigma: Default::default(),
    })
    .unwrap()
}

/// How the cameras are placed around the target.
#[derive(Debug, Clone, Copy)]
enum Layout {
    /// Along a straight line over the target (a survey pass).
    Pass,
    /// On a circle around it (a helicopter orbit, a slewing crane jib): every ray at about the
    /// same angle from the mean, the bound prunes little.
    Orbit,
    /// Anywhere in a box above it.
    Scattered,
}

fn normal(rng: &mut StdRng) -> f64 {
    StandardNormal.sample(rng)
}

/// A random symmetric positive semi-definite pose covariance: position σ 1 cm–0.5 m, attitude
/// σ 10 µrad–1 mrad, correlated between axes.
fn pose_covariance(rng: &mut StdRng) -> SMatrix<f64, 6, 6> {
    let m = SMatrix::<f64, 6, 6>::from_fn(|_, _| normal(rng));
    let mut d = SMatrix::<f64, 6, 6>::zeros();
    for k in 0..3 {
        d[(k, k)] = 10f64.powf(rng.random_range(-2.0..-0.3));
        d[(k + 3, k + 3)] = 10f64.powf(rng.random_range(-5.0..-3.0));
    }
    d * (m * m.transpose() / 6.0 + SMatrix::identity() * 0.2) * d
}

/// `n` observations of one ground point under `layout`, the point near the image centre with a
/// few pixels of noise.
fn scene<'a>(
    rng: &mut StdRng,
    cam: &'a CameraModel,
    layout: Layout,
    n: usize,
) -> Vec<RayObservation<'a>> {
    let lat = rng.random_range(-60f64..60.0).to_radians();
    let lon = rng.random_range(-180f64..180.0).to_radians();
    let target = geodetic_to_ecef(&ELL, lat, lon, rng.random_range(-50.0..500.0));
    let enu_to_ecef = {
        let f = ecef_from_ned(lat, lon);
        // ENU axes in ECEF: east = NED y, north = NED x, up = −NED z.
        [f * Vector3::y(), f * Vector3::x(), -(f * Vector3::z())]
    };
    let enu =
        |e: f64, nn: f64, u: f64| enu_to_ecef[0] * e + enu_to_ecef[1] * nn + enu_to_ecef[2] * u;
    let height = rng.random_range(30.0..1500.0);
    let reach = height * rng.random_range(0.3..2.0);
    let heading = rng.random_range(0.0..std::f64::consts::TAU);
    let mut obs = Vec::with_capacity(n);
    while obs.len() < n {
        let k = obs.len() as f64 / (n.max(2) - 1) as f64;
        let offset = match layout {
            Layout::Pass => {
                let s = -reach + 2.0 * reach * k;
                enu(s * heading.cos(), s * heading.sin(), height)
            }
            Layout::Orbit => {
                let a = heading + std::f64::consts::TAU * k;
                enu(reach * a.cos(), reach * a.sin(), height * rng.random_range(0.98..1.02))
            }
            Layout::Scattered => enu(
                rng.random_range(-reach..reach),
                rng.random_range(-reach..reach),
                height * rng.random_range(0.5..1.5),
            ),
        };
        let position = target + offset;
        let look = Unit::new_normalize(-offset);
        let up = Vector3::new(normal(rng), normal(rng), normal(rng));
        let aim = UnitQuaternion::face_towards(&look, &up);
        let wobble = UnitQuaternion::from_scaled_axis(Vector3::new(
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
        ));
        let pose = CameraPose { position_ecef_m: position, ecef_from_cam: aim * wobble };
        let Some(px) =
            cam.cam_point_to_pixel(&(pose.ecef_from_cam.inverse() * (target - position)))
        else {
            continue;
        };
        let (u, v) = (px[0] + 2.0 * normal(rng), px[1] + 2.0 * normal(rng));
        if !cam.contains(u, v) {
            continue;
        }
        obs.push(RayObservation {
            camera: cam,
            pose,
            pose_covariance: pose_covariance(rng),
            u_px: u,
            v_px: v,
            pixel_sigma_px: rng.random_range(0.1..1.0),
        });
    }
    obs
}

/// Exposure times, unsorted: a shuffled sequence at 20–200 ms with some repeated instants.
fn times(rng: &mut StdRng, n: usize) -> Vec<i64> {
    let mut t = rng.random_range(0..1_000_000_000_000i64);
    let mut v: Vec<i64> = (0..n)
        .map(|_| {
            if rng.random_bool(0.8) {
                t += rng.random_range(20_000_000..200_000_000);
            }
            t
        })
        .collect();
    for i in (1..n).rev() {
        v.swap(i, rng.random_range(0..=i));
    }
    v
}

fn assert_agree(new: &MultiRayFix, old: &MultiRayFix, what: &str) {
    assert_eq!(new.point_ecef_m, old.point_ecef_m, "{what}: point");
    assert_eq!(new.rays, old.rays, "{what}: rays");
    assert_eq!(new.rms_miss_m, old.rms_miss_m, "{what}: rms miss");
    assert_eq!(new.spread_angle_rad, old.spread_angle_rad, "{what}: spread");
    let scale = old.covariance_ned_m2.amax();
    let diff = (new.covariance_ned_m2 - old.covariance_ned_m2).amax();
    assert!(
        scale > 0.0 && diff <= 1e-9 * scale,
        "{what}: covariance off by {:e} relative",
        diff / scale
    );
}

#[test]
fn multi_ray_covariance_is_the_pairwise_sum_on_random_geometries() {
    let mut rng = StdRng::seed_from_u64(18);
    let plain = camera(BrownConrady::default());
    let distorted = camera(BrownConrady { k1: -0.15, k2: 0.05, k3: -0.01, p1: 2e-4, p2: -1e-4 });
    let mut worst = 0.0f64;
    let mut compared = 0;
    for case in 0..240 {
        let layout = [Layout::Pass, Layout::Orbit, Layout::Scattered][case % 3];
        let cam = if case % 2 == 0 { &plain } else { &distorted };
        let n = [2, 3, 5, 17, 60][case % 5];
        let obs = scene(&mut rng, cam, layout, n);
        let t = times(&mut rng, n);
        // τ from 1 ms (nearly independent) to 10 min (nearly fully correlated), or none.
        let tau = (case % 4 != 3).then(|| 10f64.powf(rng.random_range(6.0..11.8)) as i64);
        let what = format!("case {case} ({layout:?}, {n} rays, τ {tau:?} ns)");
        let new = intersect_rays_with_covariance(&ELL, &obs, &t, tau, 1e-3);
        let old = pairwise_reference(&ELL, &obs, &t, tau, 1e-3);
        match (&new, &old) {
            (Ok(a), Ok(b)) => {
                assert_agree(a, b, &what);
                let d = (a.covariance_ned_m2 - b.covariance_ned_m2).amax();
                worst = worst.max(d / b.covariance_ned_m2.amax());
                compared += 1;
            }
            _ => assert_eq!(new, old, "{what}"),
        }
    }
    eprintln!("{compared} fixes compared; worst covariance difference {worst:e} relative");
    // Most scenes must give a fix, or the comparison proves little.
    assert!(compared > 200, "only {compared} fixes");
}

#[test]
fn many_rays_of_one_point_agree_with_the_pairwise_sum() {
    // The sizes the rig sees (thousands of rays per control point), where the pairwise sum
    // was the cost; every layout, times unsorted, correlated.
    let mut rng = StdRng::seed_from_u64(1818);
    let cam = camera(BrownConrady { k1: -0.15, k2: 0.05, k3: -0.01, p1: 2e-4, p2: -1e-4 });
    for layout in [Layout::Pass, Layout::Orbit, Layout::Scattered] {
        let n = 700;
        let obs = scene(&mut rng, &cam, layout, n);
        let t = times(&mut rng, n);
        let tau = Some(60_000_000_000);
        let new = intersect_rays_with_covariance(&ELL, &obs, &t, tau, 1e-3).unwrap();
        let old = pairwise_reference(&ELL, &obs, &t, tau, 1e-3).unwrap();
        assert_agree(&new, &old, &format!("{layout:?}"));
    }
}

#[test]
fn equal_times_are_fully_correlated_and_order_does_not_matter() {
    // All exposures at one instant: ρ = 1 for every pair, so the pose part of the covariance
    // is (Σ Gᵢ)(Σ Gᵢ)ᵀ; permuting the observations (with their times) changes nothing but
    // rounding.
    let mut rng = StdRng::seed_from_u64(7);
    let cam = camera(BrownConrady::default());
    let obs = scene(&mut rng, &cam, Layout::Scattered, 12);
    let same = vec![5_000_000_000i64; obs.len()];
    let new = intersect_rays_with_covariance(&ELL, &obs, &same, Some(1_000_000_000), 1e-3).unwrap();
    let old = pairwise_reference(&ELL, &obs, &same, Some(1_000_000_000), 1e-3).unwrap();
    assert_agree(&new, &old, "equal times");
    let t = times(&mut rng, obs.len());
    let mut order: Vec<usize> = (0..obs.len()).collect();
    order.reverse();
    order.swap(2, 7);
    let obs2: Vec<_> = order.iter().map(|&i| obs[i]).collect();
    let t2: Vec<_> = order.iter().map(|&i| t[i]).collect();
    let a = intersect_rays_with_covariance(&ELL, &obs, &t, Some(3_000_000_000), 1e-3).unwrap();
    let b = intersect_rays_with_covariance(&ELL, &obs2, &t2, Some(3_000_000_000), 1e-3).unwrap();
    let scale = a.covariance_ned_m2.amax();
    assert!((a.covariance_ned_m2 - b.covariance_ned_m2).amax() <= 1e-9 * scale);
    assert_eq!(a.spread_angle_rad, b.spread_angle_rad);
}

//! One pixel convention: podd's, as documented (DESIGN.md, `?LOCATE`): pixel centres at
//! integers, (0, 0) the centre of the top-left pixel, u right, v down. A pixel given that way
//! to podd's own locate (the daemon's `?LOCATE` path, `podd_core::locate`) lands on the
//! surveyed point.
//!
//! Truth: podsim's exact projection of each control point (`u_true_px`, origin at the image's
//! outer corner, so the documented pixel is `u_true − ½`), with every sensor error off. The
//! test also shows it can tell: the same pixel taken in podsim's convention lands centimetres
//! away (½ px at these ranges).

#![allow(clippy::unwrap_used)]

use georef::intersect::{Ellipsoid, geodetic_to_ecef};
use podd_core::locate::{TargetConfig, locate};
use podd_rig::evaluate::START_UP_NS;
use podsim::scenario::Scenario;

fn csv(path: &std::path::Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap().split(',').map(String::from).collect();
    (head, lines.map(|l| l.split(',').map(String::from).collect()).collect())
}

#[test]
fn a_pixel_given_as_documented_locates_the_surveyed_point() {
    // Bounds: tower-crane (40 m, fixed gimbal) is exact to < 1 mm; helicopter-orbit (≈ 1 km
    // slant range, 10°/s sweep) keeps the linear interpolation of the gimbal across the
    // sweep's turnarounds, a few µrad: < 1 cm.
    for (name, bound_m) in [("tower-crane", 1e-3), ("helicopter-orbit", 1e-2)] {
        let mut s = Scenario::load(name).unwrap();
        podd_rig::config::make_perfect(&mut s);
        let cfg = podd_rig::config::from_scenario(&s, true).unwrap();
        let dir = tempfile::tempdir().unwrap();
        podsim::emit::emit(podsim::world::World::new(s), 8_000_000_000, dir.path()).unwrap();
        let out = podd_rig::replay::replay(dir.path(), &cfg).unwrap();
        let (oh, obs) = csv(&dir.path().join("truth/observations.csv"));
        let (ph, pts) = csv(&dir.path().join("truth/control_points.csv"));
        let col = |h: &[String], n: &str| h.iter().position(|x| x == n).unwrap();
        let (oe, op, ou, ov) = (
            col(&oh, "exposure"),
            col(&oh, "point_id"),
            col(&oh, "u_true_px"),
            col(&oh, "v_true_px"),
        );
        let (pid, plat, plon, phh) =
            (col(&ph, "id"), col(&ph, "lat_deg"), col(&ph, "lon_deg"), col(&ph, "h_m"));
        let ell = Ellipsoid::WGS84;
        let first_ns = out.eos.iter().map(|e| e.exposure.mid_gps_ns).min().unwrap();
        let (mut n, mut worst_m, mut corner_min_m) = (0, 0.0f64, f64::INFINITY);
        for r in obs.iter().step_by(7) {
            let frame: u64 = r[oe].parse().unwrap();
            let Some(eo) = out.eos.iter().find(|e| e.exposure.frame == frame) else { continue };
            // Past the start-up, where the clocks rest on the POS envelope alone (a sweeping
            // gimbal then has µrad-level timing errors even with perfect sensors).
            if eo.flags.degraded || eo.exposure.mid_gps_ns - first_ns < START_UP_NS {
                continue;
            }
            let p = pts.iter().find(|p| p[pid] == r[op]).unwrap();
            let (lat, lon, h): (f64, f64, f64) =
                (p[plat].parse().unwrap(), p[plon].parse().unwrap(), p[phh].parse().unwrap());
            let truth = geodetic_to_ecef(&ell, lat.to_radians(), lon.to_radians(), h);
            let target = TargetConfig { height_m: h, ..TargetConfig::default() };
            let (u, v): (f64, f64) = (r[ou].parse().unwrap(), r[ov].parse().unwrap());
            let miss = |u: f64, v: f64| {
                let t = locate(&cfg.camera, &target.ellipsoid(), target.pixel_sigma_px, eo, u, v)
                    .unwrap();
                (nalgebra::Vector3::from(t.ecef_m) - truth).norm()
            };
            // The documented convention: the top-left pixel's centre is (0, 0).
            worst_m = worst_m.max(miss(u - 0.5, v - 0.5));
            corner_min_m = corner_min_m.min(miss(u, v));
            n += 1;
        }
        eprintln!(
            "{name}: {n} pixels; documented convention misses by ≤ {:.2} mm, podsim's by ≥ {:.1} mm",
            worst_m * 1e3,
            corner_min_m * 1e3
        );
        assert!(n > 50, "{name}: only {n} observations");
        assert!(worst_m < bound_m, "{name}: a documented pixel lands {worst_m} m off");
        assert!(corner_min_m > 5.0 * worst_m.max(1e-4), "{name}: the test cannot tell ½ px");
    }
}

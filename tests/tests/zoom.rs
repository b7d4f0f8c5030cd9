//! The zoom lens through podd, end to end with perfect sensors: podsim emits the VISCA
//! conversation (podd's 20 Hz zoom inquiries and the camera's replies) and projects the control
//! points with the true lens at each exposure's mid-time; podd stamps the replies, interpolates
//! the zoom to each exposure, takes the interior orientation from a lens table sampled from
//! podsim's lens (`rig::config::zoom_config`) and locates every observation with it.

#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use georef::intersect::{Ellipsoid, geodetic_to_ecef};
use podd_rig::replay::Csv;
use podsim::scenario::Scenario;

fn scenario() -> Scenario {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/zoom-perfect.toml");
    Scenario::load(path.to_str().unwrap()).unwrap()
}

/// podd's zoom sample stamps (`ingest::visca`: the window from the inquiry written and the
/// reply read, its middle) against podsim's truth of when the camera sampled its lens
/// (`truth/zoom.csv` reply rows, on the host clock through the emit's host clock): (samples,
/// largest |stamp − truth| ns, RMS ns, truth instants outside their window by more than 1 µs).
fn stamp_alignment(
    dir: &Path,
    s: &Scenario,
    link: podd_core::ingest::visca::ViscaLink,
) -> (usize, i64, f64, usize) {
    use podd_core::pipeline::EventKind;
    let events = podd_rig::replay::load_emit_folder(dir).unwrap();
    let mut stream = podd_core::ingest::visca::ViscaStream::new(link);
    let mut samples = Vec::new();
    for ev in &events {
        match &ev.kind {
            EventKind::CameraWrite { bytes, written_host_ns } => {
                stream.on_written_between(ev.host_ns.ns(), *written_host_ns, bytes)
            }
            EventKind::CameraBytes(b) => stream.on_read(ev.host_ns.ns(), b, &mut samples),
            _ => {}
        }
    }
    let host = podsim::emit::HostClock::new(&podsim::world::World::new(s.clone()));
    let z = Csv::load(&dir.join("truth/zoom.csv")).unwrap();
    let (ck, ct) = (z.col("kind").unwrap(), z.col("t_gps_ns").unwrap());
    let truth: Vec<i64> = z
        .rows
        .iter()
        .filter(|r| z.get::<String>(r, ck).unwrap() == "reply")
        .map(|r| host.host_ns(z.get(r, ct).unwrap()))
        .collect();
    assert_eq!(samples.len(), truth.len(), "a sample per zoom reply");
    let (mut max, mut ss, mut outside) = (0i64, 0.0, 0);
    for (smp, &t) in samples.iter().zip(&truth) {
        let d = smp.host_ns() - t;
        max = max.max(d.abs());
        ss += (d as f64).powi(2);
        // (1 µs of slack: the emit rounds its host clock to whole ns, its rate is not 1.)
        outside += usize::from(t < smp.earliest_host_ns - 1_000 || t > smp.latest_host_ns + 1_000);
    }
    (samples.len(), max, (ss / samples.len() as f64).sqrt(), outside)
}

/// Located points < 1 mm at every zoom step (0x0000 … 0x4000: 17, 21.8, 40.2, 101.3,
/// 340 mm), figures per step printed; while the lens moves, every located point within 3σ of
/// its own covariance (honest), and < 2.5 mm while it moves at a steady speed.
///
/// While moving the floor is the camera's: VISCA reports whole encoder counts, so two readings
/// of a steady ramp interpolate to the true position only within ±0.5 count (measured 2.0 mm
/// max, at 2.1 km). Where the motor starts or stops between two readings the position is known
/// only within the speed-change bound of `podd_core::fusion::zoom` (tens of counts): those
/// located points are off by up to ~17 cm and their σ says so (not flagged: their error is
/// bounded).
#[test]
fn perfect_sensors_locate_within_a_millimetre_at_every_zoom_step_and_ramp() {
    let mut s = scenario();
    podd_rig::config::make_perfect(&mut s);
    let cfg = podd_rig::config::from_scenario(&s, true).unwrap();
    assert!(cfg.zoom.is_some(), "a zoom camera");
    let dir = tempfile::tempdir().unwrap();
    let duration_ns = 38_000_000_000;
    podsim::emit::emit(podsim::world::World::new(s.clone()), duration_ns, dir.path()).unwrap();
    assert!(dir.path().join("camera.visca.csv").exists());
    let out = podd_rig::replay::replay(dir.path(), &cfg).unwrap();
    let truth = dir.path().join("truth");
    let ev = podd_rig::evaluate::evaluate_observations(&s.name, &truth, &out.eos, &cfg).unwrap();
    // The zoom stamps: with no camera jitter the window is the camera's latency exactly; the
    // host clock's rate (host_clock_ppm) over the 5-byte line time is the only difference.
    let (n, max_ns, rms_ns, outside) =
        stamp_alignment(dir.path(), &s, cfg.zoom.as_ref().unwrap().link);
    eprintln!("zoom stamps: {n} samples, |stamp − truth| max {max_ns} ns, RMS {rms_ns:.1} ns");
    assert!(n > 700 && outside == 0 && max_ns < 1_000, "{n} {max_ns} {outside}");

    // Control points and each EO's zoom.
    let cps = Csv::load(&truth.join("control_points.csv")).unwrap();
    let (pid, plat, plon, ph) = (
        cps.col("id").unwrap(),
        cps.col("lat_deg").unwrap(),
        cps.col("lon_deg").unwrap(),
        cps.col("h_m").unwrap(),
    );
    let ell = Ellipsoid::WGS84;
    let mut points = HashMap::new();
    for r in &cps.rows {
        let id: String = cps.get(r, pid).unwrap();
        let (la, lo, h): (f64, f64, f64) =
            (cps.get(r, plat).unwrap(), cps.get(r, plon).unwrap(), cps.get(r, ph).unwrap());
        points.insert(id, geodetic_to_ecef(&ell, la.to_radians(), lo.to_radians(), h));
    }
    let eo_of: HashMap<i64, &podd_core::fusion::engine::ExposureEo> =
        out.eos.iter().map(|e| (e.exposure.frame as i64, e)).collect();
    let degraded_eos = out.eos.iter().filter(|e| e.flags.degraded).count();
    let without_interior = out.eos.iter().filter(|e| e.interior.is_none()).count();

    // Per zoom state: a step (the lens at rest, by its position) or the ramps.
    #[derive(Default, Debug)]
    struct Stat {
        n: usize,
        degraded: usize,
        max_mm: f64,
        f_mm: f64,
        max_over_sigma: f64,
    }
    let mut stats: BTreeMap<String, Stat> = BTreeMap::new();
    for row in &ev.rows {
        let eo = eo_of[&row.frame];
        let Some(i) = eo.interior else { continue };
        let key = if i.zoom_position_sigma == 0.0 {
            format!("step {:#06x}", i.zoom_position as u32)
        } else if i.zoom_position_sigma < 2.0 {
            "moving, steady".to_string()
        } else {
            "moving, speed change".to_string()
        };
        let st = stats.entry(key).or_default();
        st.f_mm = st.f_mm.max(i.focal_length_px * 5.5e-3);
        if row.degraded {
            st.degraded += 1;
            continue;
        }
        let p = geodetic_to_ecef(&ell, row.lat_deg.to_radians(), row.lon_deg.to_radians(), row.h_m);
        let e = (p - points[&row.point_id]).norm();
        let sigma = (row.cov_neu_m2[0][0] + row.cov_neu_m2[1][1]).sqrt();
        st.n += 1;
        st.max_mm = st.max_mm.max(e * 1e3);
        st.max_over_sigma = st.max_over_sigma.max(e / sigma);
    }
    eprintln!(
        "{} EOs, {degraded_eos} degraded, {without_interior} without an interior",
        out.eos.len()
    );
    for (k, st) in &stats {
        eprintln!(
            "{k:>14}: f {:7.2} mm, {:5} observations ({} on degraded EOs), max error {:.4} mm, \
             max error/σ {:.2}",
            st.f_mm, st.n, st.degraded, st.max_mm, st.max_over_sigma
        );
    }
    let steps: Vec<_> = stats.iter().filter(|(k, _)| k.starts_with("step")).collect();
    for want in ["0x0000", "0x1000", "0x2000", "0x3000", "0x4000"] {
        assert!(
            steps.iter().any(|(k, st)| k.ends_with(want) && st.n > 50),
            "no observations at rest at {want}: {stats:?}"
        );
    }
    for (k, st) in &stats {
        if k.starts_with("step") {
            assert!(st.max_mm < 1.0, "{k}: max located error {} mm", st.max_mm);
        }
        assert!(st.max_over_sigma < 3.0, "{k}: error/σ {}", st.max_over_sigma);
    }
    let steady = &stats["moving, steady"];
    assert!(steady.max_mm < 2.5, "steady zoom: {} mm", steady.max_mm);
    assert_eq!(degraded_eos, 0, "a perfect run has no degraded EO");
    assert_eq!(without_interior, 0, "every EO carries its interior orientation");
    assert!(
        stats.iter().any(|(k, m)| k.starts_with("moving") && m.n > 50),
        "no observations while zooming"
    );
}

/// Per zoom state (a step at rest, or moving) over `seeds` runs of the zoom scenario with the
/// paper's sensor errors: (observations, Σ|e|², Σ trace C, Σ NEES) of the plane residuals on
/// good EOs.
fn noisy_runs(seeds: &[u64]) -> BTreeMap<String, (usize, f64, f64, f64)> {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/zoom-perfect.toml"),
    )
    .unwrap()
    // The paper's errors: the scenario defaults (POS, GNSS, trigger), 0.5 px image noise,
    // 20-bit encoders, 2 ms VISCA reply jitter.
    .replace("observation_sigma_px = 0.0", "observation_sigma_px = 0.5")
    .replace("resolution_bits = 26", "resolution_bits = 20")
    .replace("reply_jitter_us = 0.0", "reply_jitter_us = 2000.0")
    .replace("name = \"zoom-perfect\"", "name = \"zoom-noisy\"");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("zoom-noisy.toml");
    std::fs::write(&path, text).unwrap();
    let base = Scenario::load(path.to_str().unwrap()).unwrap();
    let ell = Ellipsoid::WGS84;
    let mut acc: BTreeMap<String, (usize, f64, f64, f64)> = BTreeMap::new();
    for &seed in seeds {
        let mut s = base.clone();
        s.seed = seed;
        let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
        let run = tempfile::tempdir().unwrap();
        podsim::emit::emit(podsim::world::World::new(s.clone()), 38_000_000_000, run.path())
            .unwrap();
        let out = podd_rig::replay::replay(run.path(), &cfg).unwrap();
        // With 2 ms of reply jitter the window is 2 ms wide: the truth inside it, the stamp
        // (its middle) within 1 ms.
        let (n, max_ns, rms_ns, outside) =
            stamp_alignment(run.path(), &s, cfg.zoom.as_ref().unwrap().link);
        eprintln!(
            "seed {seed}: zoom stamps {n}, |stamp − truth| max {max_ns} ns, RMS {rms_ns:.0} ns"
        );
        assert!(outside == 0 && max_ns <= 1_000_000, "{n} {max_ns} {outside}");
        let truth = run.path().join("truth");
        let ev =
            podd_rig::evaluate::evaluate_observations(&s.name, &truth, &out.eos, &cfg).unwrap();
        let cps = Csv::load(&truth.join("control_points.csv")).unwrap();
        let c = [
            cps.col("id").unwrap(),
            cps.col("lat_deg").unwrap(),
            cps.col("lon_deg").unwrap(),
            cps.col("h_m").unwrap(),
        ];
        let mut points = HashMap::new();
        for r in &cps.rows {
            let id: String = cps.get(r, c[0]).unwrap();
            let (la, lo, h): (f64, f64, f64) =
                (cps.get(r, c[1]).unwrap(), cps.get(r, c[2]).unwrap(), cps.get(r, c[3]).unwrap());
            points.insert(id, (la.to_radians(), lo.to_radians(), h));
        }
        let eo_of: HashMap<i64, &podd_core::fusion::engine::ExposureEo> =
            out.eos.iter().map(|e| (e.exposure.frame as i64, e)).collect();
        for row in ev.rows.iter().filter(|r| !r.degraded) {
            let Some(i) = eo_of[&row.frame].interior else { continue };
            // At rest: both readings equal, the position exact (σ 0).
            let key = if i.zoom_position_sigma == 0.0 {
                format!("step {:#06x}", i.zoom_position as u32)
            } else {
                "moving".to_string()
            };
            let (la, lo, h) = points[&row.point_id];
            let t = geodetic_to_ecef(&ell, la, lo, h);
            let p =
                geodetic_to_ecef(&ell, row.lat_deg.to_radians(), row.lon_deg.to_radians(), row.h_m);
            let d = georef::attitude::ecef_from_ned(la, lo).inverse() * (p - t);
            let cm = nalgebra::Matrix2::new(
                row.cov_neu_m2[0][0],
                row.cov_neu_m2[0][1],
                row.cov_neu_m2[1][0],
                row.cov_neu_m2[1][1],
            );
            let e = nalgebra::Vector2::new(d.x, d.y);
            let nees = cm.try_inverse().map_or(f64::INFINITY, |ci| (e.transpose() * ci * e)[0]);
            let a = acc.entry(key).or_default();
            a.0 += 1;
            a.1 += e.norm_squared();
            a.2 += cm.trace();
            a.3 += nees;
        }
    }
    acc
}

/// The paper's sensor errors with the zoom lens moving, pooled over 8 seeds: RMSE/predicted and
/// the mean 2-D NEES per zoom step and while moving, printed. POS errors are Gauss–Markov with
/// τ = 60–100 s, so a 38 s run is nearly one realisation per step: 8 seeds bound the pooled
/// ratio only loosely; the assertion is the honesty one (no zoom state over-confident by more
/// than 1.5× in RMSE, NEES mean below 4.5) and the figures are for the note.
#[test]
fn paper_errors_per_zoom_step_are_honest() {
    let seeds: Vec<u64> = (300..308).collect();
    let acc = noisy_runs(&seeds);
    for (k, (n, e2, tr, nees)) in &acc {
        let n_f = *n as f64;
        eprintln!(
            "{k:>14}: {n:6} observations, RMSE {:.3} m, predicted {:.3} m, RMSE/predicted {:.3}, \
             NEES {:.3}",
            (e2 / n_f).sqrt(),
            (tr / n_f).sqrt(),
            (e2 / tr).sqrt(),
            nees / n_f
        );
    }
    for want in ["0x0000", "0x1000", "0x2000", "0x3000", "0x4000"] {
        assert!(acc.keys().any(|k| k.ends_with(want)), "no step at {want}: {acc:?}");
    }
    for (k, (n, e2, tr, nees)) in &acc {
        let ratio = (e2 / tr).sqrt();
        assert!(ratio < 1.5, "{k}: RMSE/predicted {ratio}");
        assert!(nees / *n as f64 <= 4.5, "{k}: NEES {}", nees / *n as f64);
    }
}

/// Located errors per lens state of a replay of `dir` through `cfg`: for each observation on
/// an EO with an interior orientation, (key, error m, error/σ, degraded). The key is the focus
/// at rest (`focus 0x…` at zoom `0x…`, both readings around the exposure equal: σ 0) or
/// `focus moving` (a focus step between the readings around the exposure) or `zoom moving`.
fn focus_errors(
    s: &Scenario,
    dir: &Path,
    cfg: &podd_core::pipeline::PipelineConfig,
) -> Vec<(String, f64, f64, bool)> {
    let out = podd_rig::replay::replay(dir, cfg).unwrap();
    let truth = dir.join("truth");
    let ev = podd_rig::evaluate::evaluate_observations(&s.name, &truth, &out.eos, cfg).unwrap();
    let cps = Csv::load(&truth.join("control_points.csv")).unwrap();
    let c = [
        cps.col("id").unwrap(),
        cps.col("lat_deg").unwrap(),
        cps.col("lon_deg").unwrap(),
        cps.col("h_m").unwrap(),
    ];
    let ell = Ellipsoid::WGS84;
    let mut points = HashMap::new();
    for r in &cps.rows {
        let id: String = cps.get(r, c[0]).unwrap();
        let (la, lo, h): (f64, f64, f64) =
            (cps.get(r, c[1]).unwrap(), cps.get(r, c[2]).unwrap(), cps.get(r, c[3]).unwrap());
        points.insert(id, geodetic_to_ecef(&ell, la.to_radians(), lo.to_radians(), h));
    }
    let eo_of: HashMap<i64, &podd_core::fusion::engine::ExposureEo> =
        out.eos.iter().map(|e| (e.exposure.frame as i64, e)).collect();
    let mut rows = Vec::new();
    for row in &ev.rows {
        let Some(i) = eo_of[&row.frame].interior else { continue };
        let key = if i.zoom_position_sigma != 0.0 {
            "zoom moving".to_string()
        } else {
            match (i.focus_position, i.focus_position_sigma) {
                (Some(f), Some(0.0)) => {
                    format!("zoom {:#06x} focus {:#06x}", i.zoom_position as u32, f as u32)
                }
                (Some(_), _) => "focus moving".to_string(),
                (None, _) => "focus unknown".to_string(),
            }
        };
        let p = geodetic_to_ecef(&ell, row.lat_deg.to_radians(), row.lon_deg.to_radians(), row.h_m);
        let e = (p - points[&row.point_id]).norm();
        let sigma = (row.cov_neu_m2[0][0] + row.cov_neu_m2[1][1]).sqrt();
        rows.push((key, e, e / sigma, row.degraded));
    }
    rows
}

/// Focus as the lens table's second index, end to end with perfect sensors: the lens held at
/// tele (then at 0x3000) while the manual focus steps across its range (podsim's true lens
/// breathes: f by 1.5 % over the range at tele), podd polling zoom and focus at 20 Hz. With
/// the focus-indexed table every located point at rest is < 1 mm, and every one is within 3σ
/// of its covariance (also those whose focus stepped between two readings: the speed-change
/// term of `fusion::zoom` bounds them). With the same conversation but a table indexed by
/// zoom only (the auto-focus lens: podd ignoring the focus) the error at a manual focus is the
/// breathing's: at tele the auto focus is 0x2000, so focus 0x1000 changes f by
/// 1.5 %·4096/45056 = 0.14 % and 0xC000 by 1.36 %; at ≈ 500 px off-axis that is 0.7 … 7 px,
/// 2 … 23 cm on the ground at 2.1 km with 5.5 µm/340 mm pixels (3.4 cm/px). Measured (the
/// farthest control point): 17.7 mm at 0x1000, 174.5 mm at 0xC000, 91.3 mm at 0x3000 focus
/// 0xA000; the focus-indexed table: ≤ 0.16 mm at every focus step. Asserted > 10 mm blind at
/// the three manual steps, so a podd that drops the focus fails this test.
#[test]
fn perfect_sensors_locate_within_a_millimetre_at_every_focus_step() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/zoom-focus.toml");
    let mut s = Scenario::load(path.to_str().unwrap()).unwrap();
    podd_rig::config::make_perfect(&mut s);
    let cfg = podd_rig::config::from_scenario(&s, true).unwrap();
    assert!(cfg.zoom.as_ref().unwrap().lens.has_focus(), "a lens table with focus");
    let dir = tempfile::tempdir().unwrap();
    podsim::emit::emit(podsim::world::World::new(s.clone()), 28_000_000_000, dir.path()).unwrap();

    let rows = focus_errors(&s, dir.path(), &cfg);
    let mut stats: BTreeMap<String, (usize, f64, f64, usize)> = BTreeMap::new();
    for (k, e, r, degraded) in &rows {
        let st = stats.entry(k.clone()).or_default();
        if *degraded {
            st.3 += 1;
            continue;
        }
        st.0 += 1;
        st.1 = st.1.max(e * 1e3);
        st.2 = st.2.max(*r);
    }
    for (k, (n, max_mm, max_r, deg)) in &stats {
        eprintln!(
            "{k:>24}: {n:5} observations ({deg} on degraded EOs), max error {max_mm:.4} mm, \
             max error/σ {max_r:.2}"
        );
    }
    for want in [
        "zoom 0x4000 focus 0x2000",
        "zoom 0x4000 focus 0x1000",
        "zoom 0x4000 focus 0x6000",
        "zoom 0x4000 focus 0xc000",
        "zoom 0x4000 focus 0x3800",
        "zoom 0x3000 focus 0xa000",
    ] {
        assert!(
            stats.get(want).is_some_and(|st| st.0 > 50),
            "no observations at {want}: {stats:?}"
        );
    }
    for (k, (_, max_mm, max_r, deg)) in &stats {
        assert_eq!(*deg, 0, "{k}: degraded EOs in a perfect run");
        if k.starts_with("zoom 0x") {
            assert!(*max_mm < 1.0, "{k}: max located error {max_mm} mm");
        }
        assert!(*max_r < 3.0, "{k}: error/σ {max_r}");
    }
    assert!(stats.contains_key("focus moving"), "no exposure across a focus step: {stats:?}");

    // The same run through a table without focus: the breathing is not modelled.
    let blind = podd_core::pipeline::PipelineConfig {
        zoom: podd_rig::config::zoom_config_without_focus(&s),
        ..cfg.clone()
    };
    assert!(!blind.zoom.as_ref().unwrap().lens.has_focus());
    let mut worst: BTreeMap<String, f64> = BTreeMap::new();
    for (k, e, _, _) in focus_errors(&s, dir.path(), &blind) {
        let w = worst.entry(k).or_default();
        *w = w.max(e * 1e3);
    }
    eprintln!("focus ignored, max error per state (mm): {worst:.1?}");
    for k in ["zoom 0x4000 focus 0x1000", "zoom 0x4000 focus 0xc000", "zoom 0x3000 focus 0xa000"] {
        assert!(worst[k] > 10.0, "{k}: the focus-blind table is within {} mm", worst[k]);
    }
    // At the auto focus the two tables agree.
    assert!(worst["zoom 0x4000 focus 0x2000"] < 1.0, "{worst:?}");
}

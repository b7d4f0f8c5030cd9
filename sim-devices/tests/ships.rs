//! Ships, the tracking gimbal and the detector emulator: ship kinematics against closed forms
//! and an independent fine integration, the tracked ship at the image centre, the detector's
//! noise, detection rate, false alarms, id switches, latency and silence measured on an
//! emitted run, and `detections.jsonl` against `truth/exposures.csv`.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::Vector3;
use podsim::geodesy::Geodetic;
use podsim::scenario::{FaultKind, FaultSpec, GimbalProgram, ManoeuvreSpec, Scenario, ShipSpec};
use podsim::ships::Ship;
use podsim::world::World;

use common::Csv;

fn ship_track() -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/ship-track.toml");
    Scenario::load(p.to_str().unwrap()).unwrap()
}

fn spec(manoeuvre: Vec<ManoeuvreSpec>) -> ShipSpec {
    ShipSpec { id: 7, north_m: 1200.0, east_m: -300.0, course_deg: 30.0, speed_mps: 6.0, manoeuvre }
}

#[test]
fn constant_course_is_a_straight_line_at_constant_speed() {
    let site = ship_track().site;
    let ship = Ship::new(&site, &spec(vec![]));
    let c = 30f64.to_radians();
    for t in [0.0, 1.0, 100.0, 3600.0] {
        let (ne, course, speed) = ship.local(t);
        let want = (1200.0 + 6.0 * t * c.cos(), -300.0 + 6.0 * t * c.sin());
        assert!((ne.x - want.0).abs() < 1e-9 && (ne.y - want.1).abs() < 1e-9, "{t}: {ne:?}");
        assert!((course - c).abs() < 1e-15 && (speed - 6.0).abs() < 1e-15);
    }
    // The truth velocity against the ship's own ECEF positions ±0.5 s apart (an independent
    // derivative): along a straight line the difference quotient is exact to the curvature of
    // the surface (v²/R ≈ 6 µm/s² ⇒ 3 µm/s over ±0.5 s); the bound 1e-4 m/s leaves room for it
    // and the µm rounding of ECEF.
    for t_s in [10i64, 500] {
        let t = t_s * 1_000_000_000;
        let s = ship.state(t);
        let d = (ship.state(t + 500_000_000).ecef_m - ship.state(t - 500_000_000).ecef_m) / 1.0;
        let v_ned = s.geodetic.r_ecef_ned().transpose() * d;
        assert!((v_ned - s.vel_ned_mps).norm() < 1e-4, "{v_ned:?} vs {:?}", s.vel_ned_mps);
        assert!(s.vel_ned_mps.z.abs() < 1e-6, "the ship stays on the sea surface");
        assert!((s.geodetic.h_m - site.h_m).abs() < 1e-6);
        // Speed on the surface: the local frame's 6 m/s to 10⁻⁶ (the map's scale at < 2 km).
        assert!((s.speed_mps() - 6.0).abs() < 6e-6, "{}", s.speed_mps());
        // Course: the local frame's plus the meridian convergence, < 0.02° here (≤ 1.6 km east).
        assert!((s.course_deg() - 30.0).abs() < 0.02, "{}", s.course_deg());
    }
}

#[test]
fn a_turn_is_a_circle_of_radius_v_over_omega() {
    let site = ship_track().site;
    let m = ManoeuvreSpec { start_s: 20.0, duration_s: 30.0, turn_rate_dps: 3.0, accel_mps2: 0.0 };
    let ship = Ship::new(&site, &spec(vec![m]));
    let (p0, c0, _) = ship.local(20.0);
    let w = 3f64.to_radians();
    let r = 6.0 / w; // 114.59 m
    // Starboard turn: the centre lies 90° clockwise of the course.
    let centre = p0
        + r * nalgebra::Vector2::new(
            (c0 + 0.5 * std::f64::consts::PI).cos(),
            (c0 + 0.5 * std::f64::consts::PI).sin(),
        );
    for k in 0..=30 {
        let t = 20.0 + f64::from(k);
        let (p, course, speed) = ship.local(t);
        assert!(((p - centre).norm() - r).abs() < 1e-6, "t {t}: radius {}", (p - centre).norm());
        assert!((course - (c0 + w * (t - 20.0))).abs() < 1e-12 && (speed - 6.0).abs() < 1e-12);
    }
    // 90° turned, then straight on the new course.
    let (p1, c1, _) = ship.local(50.0);
    assert!((c1 - c0 - 0.5 * std::f64::consts::PI).abs() < 1e-12);
    let (p2, _, _) = ship.local(150.0);
    let want = p1 + 600.0 * nalgebra::Vector2::new(c1.cos(), c1.sin());
    assert!((p2 - want).norm() < 1e-6, "{}", (p2 - want).norm());
    // Port turn: the same radius on the other side.
    let port = ManoeuvreSpec { turn_rate_dps: -3.0, ..m };
    let ship = Ship::new(&site, &spec(vec![port]));
    let centre = p0
        + r * nalgebra::Vector2::new(
            (c0 - 0.5 * std::f64::consts::PI).cos(),
            (c0 - 0.5 * std::f64::consts::PI).sin(),
        );
    let (p, _, _) = ship.local(35.0);
    assert!(((p - centre).norm() - r).abs() < 1e-6);
}

/// Course and speed are piecewise linear in time, so the position is the integral of
/// `v(t)·(cos ψ(t), sin ψ(t))`: Simpson's rule at 1 ms steps (error ~ h⁴·|f''''|·T/180 ≪ 1 µm)
/// is an independent reference for the closed form, to < 1 mm.
#[test]
fn manoeuvres_match_an_independent_fine_integration() {
    let site = ship_track().site;
    let ms = vec![
        ManoeuvreSpec { start_s: 40.0, duration_s: 30.0, turn_rate_dps: 3.0, accel_mps2: 0.1 },
        ManoeuvreSpec { start_s: 150.0, duration_s: 30.0, turn_rate_dps: -2.0, accel_mps2: -0.05 },
        ManoeuvreSpec { start_s: 70.0, duration_s: 10.0, turn_rate_dps: 0.0, accel_mps2: -0.2 },
        ManoeuvreSpec { start_s: 200.0, duration_s: 5.0, turn_rate_dps: 1e-7, accel_mps2: 0.0 },
    ];
    let ship = Ship::new(&site, &spec(ms.clone()));
    let kin = |t: f64| -> (f64, f64) {
        let (mut course, mut speed) = (30f64.to_radians(), 6.0);
        for m in &ms {
            let dt = (t - m.start_s).clamp(0.0, m.duration_s);
            course += m.turn_rate_dps.to_radians() * dt;
            speed += m.accel_mps2 * dt;
        }
        (course, speed)
    };
    let f = |t: f64| {
        let (c, v) = kin(t);
        nalgebra::Vector2::new(v * c.cos(), v * c.sin())
    };
    let h: f64 = 1e-3;
    let mut p = nalgebra::Vector2::new(1200.0, -300.0);
    let mut t: f64 = 0.0;
    for check in [39.0, 40.0, 55.5, 70.0, 75.0, 80.0, 149.99, 165.0, 180.0, 202.0, 260.0] {
        let n = ((check - t) / h).round() as usize;
        let step = (check - t) / n as f64;
        for k in 0..n {
            let a = t + k as f64 * step;
            p += (f(a) + 4.0 * f(a + 0.5 * step) + f(a + step)) * (step / 6.0);
        }
        t = check;
        let (q, course, speed) = ship.local(t);
        let (c, v) = kin(t);
        assert!((q - p).norm() < 1e-3, "t {t}: closed form vs integration {} m", (q - p).norm());
        assert!((course - c).abs() < 1e-12 && (speed - v).abs() < 1e-12, "t {t}");
    }
}

#[test]
fn bad_ship_tables_are_rejected_by_name() {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/ship-track.toml"),
    )
    .unwrap();
    for (from, to, says) in [
        ("ship = 1", "ship = 9", "ship = 9"),
        ("id = 2\n", "id = 1\n", "used twice"),
        ("start_s = 150.0", "start_s = 60.0", "overlaps"),
        ("accel_mps2 = -0.05", "accel_mps2 = -0.5", "negative"),
        ("p_detect = 0.9", "p_detect = 1.9", "p_detect"),
        ("latency_ms = 60.0", "latency_ms = 60.0\nudp = \"nowhere\"", "HOST:PORT"),
        ("turn_rate_dps = 3.0", "turn_rate_dps = 3.0\nturn = 1", "unknown field `turn`"),
    ] {
        assert!(base.contains(from), "{from}");
        let err = Scenario::from_toml("t", &base.replacen(from, to, 1)).unwrap_err().to_string();
        assert!(err.contains(says), "{from} → {to}: {err}");
    }
}

/// The angle between the camera axis and the nominal line of sight that `track` puts through
/// the ship: the boresight's pitch and yaw (`cos θ = cos p·cos y`; roll turns about the line of
/// sight). With the projection centre at the gimbal centre (`camera_offset_m` = 0) and no
/// distortion, the ship projects exactly `f·tan θ` from the principal point.
fn boresight_offset_px(s: &Scenario, f_px: f64) -> f64 {
    let [_, p, y] = s.mounting.boresight_deg.map(f64::to_radians);
    f_px * (p.cos() * y.cos()).acos().tan()
}

#[test]
fn the_tracked_ship_projects_to_the_image_centre_within_the_sweep() {
    let mut s = ship_track();
    assert_eq!(s.mounting.camera_offset_m, [0.0; 3]);
    let (amp_deg, rate) = match s.gimbal {
        GimbalProgram::Track { sweep_amplitude_deg, sweep_rate_dps, .. } => {
            (sweep_amplitude_deg, sweep_rate_dps)
        }
        _ => panic!("ship-track tracks"),
    };
    assert!(amp_deg > 0.0 && rate > 0.0);
    // Without the sweep: exactly the boresight offset, every frame of a turn-rich 200 s.
    if let GimbalProgram::Track { sweep_amplitude_deg, .. } = &mut s.gimbal {
        *sweep_amplitude_deg = 0.0;
    }
    let w = World::new(s.clone());
    let want = boresight_offset_px(&s, w.camera.f_px);
    assert!(want > 3.0, "the boresight is visible: {want} px");
    for k in 0..400 {
        let t = w.start_gps_ns + k * 500_000_000;
        let ship = w.ships[0].state(t - w.start_gps_ns);
        let uv = w.truth(t).camera.project(&w.camera, &ship.ecef_m).unwrap();
        let d = (uv - nalgebra::Vector2::new(w.camera.cx_px, w.camera.cy_px)).norm();
        assert!((d - want).abs() < 0.01, "t {k}/2 s: {d} px from the principal point, want {want}");
    }
    // With the sweep: within f·tan(amplitude + θ) of the centre, and the sweep is seen: the
    // azimuth swing moves the line of sight by amplitude·cos(elevation above the mount's base),
    // the base banked 11.5° in the orbit and the depression under 16° (cos > 0.9), less the
    // boresight's θ = 0.05°: the largest offset over 120 s exceeds 0.8·f·tan(amplitude).
    let w = World::new(ship_track());
    let amp = amp_deg.to_radians();
    let bound = w.camera.f_px * (amp + (want / w.camera.f_px).atan()).tan() + 0.01;
    let mut largest: f64 = 0.0;
    for k in 0..1200 {
        let t = w.start_gps_ns + k * 100_000_000;
        let ship = w.ships[0].state(t - w.start_gps_ns);
        let uv = w.truth(t).camera.project(&w.camera, &ship.ecef_m).unwrap();
        let d = (uv - nalgebra::Vector2::new(w.camera.cx_px, w.camera.cy_px)).norm();
        assert!(d <= bound, "{d} px > {bound}");
        largest = largest.max(d);
    }
    assert!(largest > 0.8 * w.camera.f_px * amp.tan(), "largest offset {largest} px");
}

/// An emitted ship-track run of `seconds` with `seed`, plus missed triggers 10–20 s.
fn emit(dir: &Path, seed: u64, seconds: i64) -> Scenario {
    let mut s = ship_track();
    s.seed = seed;
    s.faults.push(FaultSpec {
        probability: Some(0.3),
        ..FaultSpec::new(FaultKind::MissingTriggers, 10.0, 10.0)
    });
    podsim::emit::emit(World::new(s.clone()), seconds * 1_000_000_000, dir).unwrap();
    s
}

struct Run {
    /// Exposure index → (start_gps_ns, exposure_ns, missed).
    exposures: HashMap<i64, (i64, i64, bool)>,
    /// (frame, ship_id) → (in_image, u_true, v_true).
    ships: HashMap<(i64, u32), (bool, f64, f64)>,
    /// Rows of truth/detections.csv: frame, det_id, ship_id, u_true, v_true.
    truth: Vec<(i64, u64, Option<u32>, f64, f64)>,
    /// detections.jsonl, parsed: frame, id, u, v, sigma.
    jsonl: Vec<(i64, u64, f64, f64, f64)>,
    /// detections.times.csv: frame, ready_gps_ns.
    times: Vec<(i64, i64)>,
    start_gps_ns: i64,
}

fn read(dir: &Path, s: &Scenario) -> Run {
    let ex = Csv::read(&dir.join("truth/exposures.csv"));
    let exposures = ex
        .rows
        .iter()
        .map(|r| {
            let missed = ex.str(r, "missed") == "1";
            (ex.i64(r, "index"), (ex.i64(r, "start_gps_ns"), ex.i64(r, "exposure_ns"), missed))
        })
        .collect();
    let sh = Csv::read(&dir.join("truth/ships.csv"));
    let ships = sh
        .rows
        .iter()
        .map(|r| {
            let in_image = sh.str(r, "in_image") == "1";
            let (u, v) = if sh.str(r, "u_px").is_empty() {
                (f64::NAN, f64::NAN)
            } else {
                (sh.f64(r, "u_px"), sh.f64(r, "v_px"))
            };
            ((sh.i64(r, "frame"), sh.i64(r, "ship_id") as u32), (in_image, u, v))
        })
        .collect();
    let dc = Csv::read(&dir.join("truth/detections.csv"));
    let truth = dc
        .rows
        .iter()
        .map(|r| {
            let ship = dc.str(r, "ship_id");
            let (u, v) = if ship.is_empty() {
                assert!(dc.str(r, "u_px").is_empty() && dc.str(r, "v_px").is_empty());
                (f64::NAN, f64::NAN)
            } else {
                (dc.f64(r, "u_px"), dc.f64(r, "v_px"))
            };
            (dc.i64(r, "frame"), dc.i64(r, "det_id") as u64, ship.parse().ok(), u, v)
        })
        .collect();
    let text = std::fs::read_to_string(dir.join("detections.jsonl")).unwrap();
    let jsonl = text
        .lines()
        .map(|l| {
            assert!(l.starts_with("{\"frame\":") && l.ends_with('}'), "{l}");
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let o = v.as_object().unwrap();
            let keys: HashSet<&str> = o.keys().map(String::as_str).collect();
            assert_eq!(keys, HashSet::from(["frame", "id", "u", "v", "sigma_px"]), "{l}");
            (
                v["frame"].as_i64().unwrap(),
                v["id"].as_u64().unwrap(),
                v["u"].as_f64().unwrap(),
                v["v"].as_f64().unwrap(),
                v["sigma_px"].as_f64().unwrap(),
            )
        })
        .collect();
    let tc = Csv::read(&dir.join("detections.times.csv"));
    let times = tc.rows.iter().map(|r| (tc.i64(r, "frame"), tc.i64(r, "ready_gps_ns"))).collect();
    Run { exposures, ships, truth, jsonl, times, start_gps_ns: s.start_gps_ns() }
}

#[test]
fn emit_writes_detections_whose_frames_are_exposures() {
    let dir = tempfile::tempdir().unwrap();
    let s = emit(dir.path(), 16, 30);
    let r = read(dir.path(), &s);
    assert!(r.jsonl.len() > 1000, "{} detections", r.jsonl.len());
    assert_eq!(r.jsonl.len(), r.truth.len());
    assert_eq!(r.jsonl.len(), r.times.len());
    let sigma = s.detector.as_ref().unwrap().sigma_px;
    let mut last = -1;
    for (k, (frame, id, u, v, sig)) in r.jsonl.iter().enumerate() {
        let (_, _, missed) = r.exposures[frame];
        assert!(!missed, "detection in missed frame {frame}");
        assert!(*frame >= last, "exposure order");
        last = *frame;
        assert_eq!((r.truth[k].0, r.truth[k].1), (*frame, *id), "line {k}");
        assert_eq!(r.times[k].0, *frame);
        assert_eq!(*sig, sigma);
        // podd's convention: the sensor spans [−½, width − ½] × [−½, height − ½].
        assert!((-0.5..=1919.5).contains(u) && (-0.5..=1079.5).contains(v), "{u} {v}");
    }
    // Frames with missed exposures exist in the run (the fault), and have no detection.
    let missed: HashSet<i64> = r.exposures.iter().filter(|(_, e)| e.2).map(|(i, _)| *i).collect();
    assert!(missed.len() > 50, "{} missed", missed.len());
    // Every row of ships.csv is an exposure; every detection of a ship is of a ship in the image.
    assert!(r.ships.keys().all(|(f, _)| r.exposures.contains_key(f)));
    for (frame, _, ship, u, v) in &r.truth {
        if let Some(id) = ship {
            let (in_image, ut, vt) = r.ships[&(*frame, *id)];
            assert!(in_image && *u == ut && *v == vt, "frame {frame} ship {id}");
        }
    }
    // Rerunning gives the same bytes (the detector has its own seeded stream).
    let again = tempfile::tempdir().unwrap();
    emit(again.path(), 16, 30);
    for f in ["detections.jsonl", "truth/detections.csv", "truth/ships.csv"] {
        assert_eq!(
            std::fs::read(dir.path().join(f)).unwrap(),
            std::fs::read(again.path().join(f)).unwrap(),
            "{f}"
        );
    }
    // The emitted scenario.toml reloads with its ships and detector.
    let back = Scenario::load(dir.path().join("scenario.toml").to_str().unwrap()).unwrap();
    assert_eq!(back.ships, s.ships);
    assert_eq!(back.detector, s.detector);
}

/// Detector statistics over two seeds × 120 s (≈ 7 200 exposures, ≈ 15 000 ship detections):
/// each figure is checked against its stated value within 5 standard errors of its estimate.
#[test]
fn detector_statistics_match_the_scenario() {
    let s = ship_track();
    let d = s.detector.clone().unwrap();
    let (mut err_u, mut err_v) = (Vec::new(), Vec::new());
    let (mut chances, mut detected) = (0u64, 0u64);
    let (mut fa, mut frames_out) = (0u64, 0u64);
    let mut fa_u = Vec::new();
    let (mut switches, mut in_image_frames) = (0u64, 0u64);
    let mut latency_ns = Vec::new();
    for seed in [16u64, 17] {
        let dir = tempfile::tempdir().unwrap();
        let s = emit(dir.path(), seed, 120);
        let r = read(dir.path(), &s);
        let silent = (r.start_gps_ns + 120_000_000_000, r.start_gps_ns + 125_000_000_000);
        // Detections per frame, from the truth (ship id) and the output (pixels).
        let mut by_frame: HashMap<i64, Vec<usize>> = HashMap::new();
        for (k, t) in r.truth.iter().enumerate() {
            by_frame.entry(t.0).or_default().push(k);
        }
        let ready: HashMap<i64, i64> = r.times.iter().copied().collect();
        for (&frame, &(start, exposure, missed)) in &r.exposures {
            if let Some(&t) = ready.get(&frame) {
                assert!(!(silent.0..silent.1).contains(&t), "frame {frame} output while silent");
                latency_ns.push(t - start - exposure);
            }
            if missed {
                continue;
            }
            // A frame whose output fell in the silence has no detection at all; skip those
            // (the output time is the exposure end + 60–65 ms).
            let out_ns = start + exposure + 60_000_000;
            if (silent.0 - 5_000_000..silent.1).contains(&out_ns) {
                continue;
            }
            frames_out += 1;
            let dets = by_frame.get(&frame).map_or(&[][..], Vec::as_slice);
            fa += dets.iter().filter(|&&k| r.truth[k].2.is_none()).count() as u64;
            for &k in dets.iter().filter(|&&k| r.truth[k].2.is_none()) {
                fa_u.push(r.jsonl[k].2);
            }
            for ship in [1u32, 2, 3] {
                let (in_image, ut, vt) = r.ships[&(frame, ship)];
                // Well inside the sensor (6σ from every edge): the noisy pixel stays on it.
                let inside = in_image
                    && ut > 6.0 * d.sigma_px
                    && ut < 1920.0 - 6.0 * d.sigma_px
                    && vt > 6.0 * d.sigma_px
                    && vt < 1080.0 - 6.0 * d.sigma_px;
                if !inside {
                    continue;
                }
                chances += 1;
                if let Some(&k) = dets.iter().find(|&&k| r.truth[k].2 == Some(ship)) {
                    detected += 1;
                    // podd's pixel = podsim's − ½.
                    err_u.push(r.jsonl[k].2 + 0.5 - r.truth[k].3);
                    err_v.push(r.jsonl[k].3 + 0.5 - r.truth[k].4);
                }
            }
        }
        // Id switches: each ship's detector id over its detections, in frame order; ids are
        // never shared between ships nor with false alarms.
        let mut owner: HashMap<u64, Option<u32>> = HashMap::new();
        for (_, id, ship, _, _) in &r.truth {
            assert_eq!(*owner.entry(*id).or_insert(*ship), *ship, "id {id} reused");
        }
        for ship in [1u32, 2, 3] {
            let ids: Vec<u64> = r.truth.iter().filter(|t| t.2 == Some(ship)).map(|t| t.1).collect();
            switches += ids.windows(2).filter(|w| w[0] != w[1]).count() as u64;
            in_image_frames +=
                r.ships.iter().filter(|((_, id), v)| *id == ship && v.0).count() as u64;
        }
    }
    let n = err_u.len() as f64;
    let (mu, su, _) = common::stats(&err_u);
    let (mv, sv, _) = common::stats(&err_v);
    // Mean: SE σ/√n; σ: SE σ/√(2n).
    let (se_m, se_s) = (d.sigma_px / n.sqrt(), d.sigma_px / (2.0 * n).sqrt());
    eprintln!("pixel error: n {n}, mean ({mu:.4}, {mv:.4}) px, σ ({su:.4}, {sv:.4}) px");
    assert!(n > 10_000.0);
    assert!(mu.abs() < 5.0 * se_m && mv.abs() < 5.0 * se_m, "mean ({mu}, {mv})");
    assert!((su - d.sigma_px).abs() < 5.0 * se_s && (sv - d.sigma_px).abs() < 5.0 * se_s);
    let p = detected as f64 / chances as f64;
    let se_p = (d.p_detect * (1.0 - d.p_detect) / chances as f64).sqrt();
    eprintln!("detection rate {p:.4} over {chances} chances (stated {})", d.p_detect);
    assert!((p - d.p_detect).abs() < 5.0 * se_p, "{p}");
    let rate = fa as f64 / frames_out as f64;
    let se_fa = (d.false_alarms_per_frame / frames_out as f64).sqrt();
    eprintln!("false alarms {rate:.4}/frame over {frames_out} frames");
    assert!((rate - d.false_alarms_per_frame).abs() < 5.0 * se_fa, "{rate}");
    // Uniform over the image: mean u at the centre within 5 SE (width/√12/√n).
    let (m_fa, s_fa, _) = common::stats(&fa_u);
    let se_u = 1920.0 / 12f64.sqrt() / (fa_u.len() as f64).sqrt();
    assert!((m_fa - 959.5).abs() < 5.0 * se_u, "false alarm mean u {m_fa}");
    assert!((s_fa - 1920.0 / 12f64.sqrt()).abs() < 0.1 * s_fa, "false alarm σ_u {s_fa}");
    // Switches: a Poisson count of mean p·(in-image ship frames); an undetected switch between
    // two detections, or two in a row, hides one (≤ 1 %).
    let expect = d.id_switch_prob * in_image_frames as f64;
    eprintln!("id switches {switches} (expected {expect:.1})");
    assert!(expect > 15.0);
    assert!((switches as f64 - expect).abs() < 5.0 * expect.sqrt(), "{switches} vs {expect}");
    // Latency: exposure end + latency_ms + U(0, latency_jitter_ms).
    let (lo, hi) = (d.latency_ms * 1e6, (d.latency_ms + d.latency_jitter_ms) * 1e6);
    assert!(latency_ns.iter().all(|&l| (lo - 1.0..=hi + 1.0).contains(&(l as f64))));
    let mean = latency_ns.iter().sum::<i64>() as f64 / latency_ns.len() as f64;
    assert!((mean - 0.5 * (lo + hi)).abs() < 0.1e6, "mean latency {mean} ns");
}

#[test]
fn the_silence_leaves_a_gap_and_the_other_frames_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let s = emit(dir.path(), 16, 130);
    let r = read(dir.path(), &s);
    let (a, b) = (r.start_gps_ns + 120_000_000_000, r.start_gps_ns + 125_000_000_000);
    assert!(r.times.iter().all(|&(_, t)| !(a..b).contains(&t)));
    // Output up to 0.1 s before it and from 0.1 s after it.
    assert!(r.times.iter().any(|&(_, t)| (a - 100_000_000..a).contains(&t)));
    assert!(r.times.iter().any(|&(_, t)| (b..b + 100_000_000).contains(&t)));
    // Without the fault the same frames outside the window carry the same detections.
    let mut quiet = s.clone();
    quiet.faults.retain(|f| f.kind != FaultKind::DetectorSilent);
    let dir2 = tempfile::tempdir().unwrap();
    podsim::emit::emit(World::new(quiet.clone()), 130_000_000_000, dir2.path()).unwrap();
    let q = read(dir2.path(), &quiet);
    let outside = |run: &Run| -> Vec<(i64, u64, u64, u64)> {
        run.jsonl
            .iter()
            .zip(&run.times)
            .filter(|(_, t)| !(a..b).contains(&t.1))
            .map(|(j, _)| (j.0, j.1, j.2.to_bits(), j.3.to_bits()))
            .collect()
    };
    assert_eq!(outside(&r), outside(&q));
    assert!(q.jsonl.len() > r.jsonl.len() + 200, "the silence removed 5 s of detections");
}

#[test]
fn the_ships_truth_is_the_ship_model_at_mid_exposure() {
    let dir = tempfile::tempdir().unwrap();
    let s = emit(dir.path(), 16, 5);
    let w = World::new(s);
    let sh = Csv::read(&dir.path().join("truth/ships.csv"));
    let ex = Csv::read(&dir.path().join("truth/exposures.csv"));
    let mid: HashMap<i64, i64> =
        ex.rows.iter().map(|r| (ex.i64(r, "index"), ex.i64(r, "mid_gps_ns"))).collect();
    assert_eq!(sh.rows.len(), 3 * mid.len());
    for r in &sh.rows {
        let t = sh.i64(r, "mid_gps_ns");
        assert_eq!(t, mid[&sh.i64(r, "frame")]);
        let ship = w.ships.iter().find(|x| i64::from(x.id) == sh.i64(r, "ship_id")).unwrap();
        let st = ship.state(t - w.start_gps_ns);
        let g = Geodetic::from_deg(sh.f64(r, "lat_deg"), sh.f64(r, "lon_deg"), sh.f64(r, "h_m"));
        assert!((g.to_ecef() - st.ecef_m).norm() < 1e-3);
        assert!((sh.f64(r, "north_m") - st.north_m).abs() < 1e-5);
        let v = Vector3::new(sh.f64(r, "vel_n_mps"), sh.f64(r, "vel_e_mps"), 0.0);
        assert!((v - Vector3::new(st.vel_ned_mps.x, st.vel_ned_mps.y, 0.0)).norm() < 1e-5);
        let course = sh.f64(r, "course_deg").to_radians();
        let speed = sh.f64(r, "speed_mps");
        assert!(
            (speed * course.cos() - v.x).abs() < 1e-5 && (speed * course.sin() - v.y).abs() < 1e-5
        );
    }
}

/// `run` sends each detection as one UDP datagram at its output time: the datagrams are the
/// lines of the truth folder's `detections.jsonl`, in order, each received no earlier than its
/// `ready_host_ns` and — on a loaded 2-core machine, where the writer thread sleeps at most 5 ms
/// between looks and may be descheduled — at most 300 ms after it.
#[test]
fn run_sends_detections_over_udp_at_their_output_time() {
    let dir = tempfile::tempdir().unwrap();
    let listener = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    listener.set_read_timeout(Some(std::time::Duration::from_millis(100))).unwrap();
    let mut s = ship_track();
    s.transports.pos_link = dir.path().join("pos").to_str().unwrap().into();
    s.transports.gnss_link = dir.path().join("gnss").to_str().unwrap().into();
    s.detector.as_mut().unwrap().udp = Some(listener.local_addr().unwrap().to_string());
    let truth_dir = dir.path().join("truth");
    let opts = podsim::run::RunOptions {
        duration_ns: Some(3_000_000_000),
        rig_file: dir.path().join("rig.json"),
        truth_dir: truth_dir.clone(),
    };
    let start_gps_ns = s.start_gps_ns();
    let runner = std::thread::spawn(move || {
        let mut enc = podsim::protocol_encoders::ProtocolEncoders::new(&s);
        podsim::run::run(World::new(s), &mut enc, None, &opts).unwrap()
    });
    let mut got: Vec<(String, i64)> = Vec::new();
    let mut buf = [0u8; 2048];
    let mut quiet = 0;
    while quiet < 20 {
        match listener.recv(&mut buf) {
            Ok(n) => {
                let at = drivers::clock::monotonic_ns();
                got.push((String::from_utf8(buf[..n].to_vec()).unwrap(), at));
                quiet = 0;
            }
            Err(_) => quiet += usize::from(runner.is_finished()),
        }
    }
    let sum = runner.join().unwrap();
    let rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("rig.json")).unwrap())
            .unwrap();
    assert_eq!(rig["detector_udp"].as_str().unwrap(), listener.local_addr().unwrap().to_string());
    let lines: Vec<String> = std::fs::read_to_string(truth_dir.join("detections.jsonl"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let tc = Csv::read(&truth_dir.join("detections.times.csv"));
    assert_eq!(tc.rows.len(), lines.len());
    // Everything due in the first 2.5 s was sent (the run lasts 3 s), and nothing else but
    // what was due before the end.
    let due_early =
        tc.rows.iter().filter(|r| tc.i64(r, "ready_gps_ns") < start_gps_ns + 2_500_000_000).count();
    assert!(due_early > 100, "{due_early}");
    assert!(got.len() >= due_early && got.len() <= lines.len(), "{} of {}", got.len(), lines.len());
    assert_eq!(sum.detections_sent, got.len() as u64);
    assert_eq!(sum.detection_send_errors, 0);
    let late_ms = |k: usize| (got[k].1 - tc.i64(&tc.rows[k], "ready_host_ns")) as f64 / 1e6;
    let worst = (0..got.len()).map(late_ms).fold(0.0, f64::max);
    eprintln!(
        "{} datagrams of {} lines, latest {worst:.3} ms after its due time",
        got.len(),
        lines.len()
    );
    for (k, (payload, at)) in got.iter().enumerate() {
        assert_eq!(payload, &lines[k], "datagram {k}");
        let due = tc.i64(&tc.rows[k], "ready_host_ns");
        assert!(*at >= due, "datagram {k} {} ns early", due - at);
        assert!(*at - due < 300_000_000, "datagram {k} {} ms late", (*at - due) / 1_000_000);
    }
    // The truth folder has the ships too.
    assert!(Csv::read(&truth_dir.join("ships.csv")).rows.len() >= 3 * 85);
}

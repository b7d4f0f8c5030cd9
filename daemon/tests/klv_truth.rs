//! podd's ST 0601 packets (daemon/src/klv/packet.rs) from podsim runs, checked against podsim's
//! truth and by independent decoders, on the paper's rig (tower-crane: nadir, 40 m over flat
//! ground, 25 fps) and the oblique 600 m orbit over the sea (helicopter-orbit, 30 fps):
//!
//! * protocols' decoder: every packet's checksum is valid, tag 2 (MISP time) strictly increases
//!   at the frame period, and decodes back to the EO's mid-exposure time;
//! * klvdata and pymisb (PyPI, run by protocols/tests/klv_decoders.py) decode every packet with
//!   valid checksums and give every tag podd wrote to the tag's quantisation;
//! * the frame centre and the four corners (decoded lat/lon on the `[target]` surface) lie within
//!   podd's predicted σ of the exact intersection of the same pixels' rays from the TRUE camera
//!   pose (podsim's `truth/exposures.csv`): per point the horizontal Mahalanobis² against the
//!   covariance georef's `locate_with_covariance` gives from the EO's pose covariance (the same
//!   surface both times, so no height or pixel error enters) — mean (NEES) and maximum reported,
//!   every point below χ²(2, 99.9 %) = 13.8;
//! * the decoded platform heading/pitch/roll and sensor-relative az/el/roll, composed, give back
//!   the EO's line of sight (angle conventions and frames).
//! * ST 1107 (`st1107_pose_and_covariance_match_truth`): decoded with protocols' ST 1107 and
//!   ST 1010 decoders, the sensor position and absolute azimuth/pitch/roll give back the EO's
//!   pose to the tags' quantisation, the frame centre intersected from the packet's own pose and
//!   interior orientation equals the ST 0601 frame centre, and the SDCC-FLP covariance is
//!   honest for the TRUE pose (angles computed here from podsim's quaternion with the test's own
//!   formulas): the mean squared Mahalanobis distance (6 dof) pooled over seeds;
//! * tags 40–42 (target location) are the frame centre, and its CE90 (tag 45) holds 90 % of the
//!   true frame centres: pooled over 50 seeds of each rig, within the binomial bound taken with
//!   the POS errors' correlation (`frame_centre_is_inside_ce90_ninety_percent_of_the_time`).
#![allow(clippy::unwrap_used)]

mod klv_common;
use klv_common::python_with_decoders;

use std::path::{Path, PathBuf};
use std::process::Command;

use georef::attitude::ecef_from_ned;
use georef::intersect::{Ellipsoid, ecef_to_geodetic, locate_pixel, locate_with_covariance};
use nalgebra::{Matrix2, Quaternion, UnitQuaternion, Vector3};
use podd::klv::packet::{
    PacketContext, ecef_of, frame_pixels, metric_geopositioning, misp_time_us, ned_from_body_of,
    uas_datalink,
};
use podd::service::config::KlvOutput;
use podd_core::fusion::engine::ExposureEo;
use podd_core::locate::TargetConfig;
use podd_rig::replay::{Csv, replay};
use podsim::scenario::Scenario;
use protocols::klv::st0601::{self, UasDatalink};
use serde_json::{Value, json};

/// χ²(2 dof) at 99.9 %.
const CHI2_2DOF_999: f64 = 13.815_510_557_964_274;

struct TruthPose {
    mid_gps_ns: i64,
    cam_ecef_m: Vector3<f64>,
    ecef_from_cam: UnitQuaternion<f64>,
}

fn truth_poses(truth: &Path) -> Vec<TruthPose> {
    let ex = Csv::load(&truth.join("exposures.csv")).unwrap();
    let col = |n: &str| ex.col(n).unwrap();
    let (cm, cx) = (col("mid_gps_ns"), col("missed"));
    let cc = [col("cam_ecef_x_m"), col("cam_ecef_y_m"), col("cam_ecef_z_m")];
    let cq = [col("q_ecef_cam_w"), col("q_ecef_cam_x"), col("q_ecef_cam_y"), col("q_ecef_cam_z")];
    let mut v: Vec<TruthPose> = ex
        .rows
        .iter()
        .filter(|r| ex.get::<i64>(r, cx).unwrap() == 0)
        .map(|r| {
            let g = |c: usize| ex.get::<f64>(r, c).unwrap();
            TruthPose {
                mid_gps_ns: ex.get(r, cm).unwrap(),
                cam_ecef_m: Vector3::new(g(cc[0]), g(cc[1]), g(cc[2])),
                ecef_from_cam: UnitQuaternion::new_normalize(Quaternion::new(
                    g(cq[0]),
                    g(cq[1]),
                    g(cq[2]),
                    g(cq[3]),
                )),
            }
        })
        .collect();
    v.sort_by_key(|t| t.mid_gps_ns);
    v
}

/// What klv_decoders.py compares, per packet: every tag podd wrote.
fn expected(p: &UasDatalink) -> Value {
    let mut m = serde_json::Map::new();
    m.insert("2".into(), json!({"kind": "t", "v": p.precision_time_stamp_us, "tol": 1}));
    for (tag, s) in
        [(3, &p.mission_id), (10, &p.platform_designation), (11, &p.image_source_sensor)]
    {
        m.insert(tag.to_string(), json!({"kind": "s", "v": s}));
    }
    m.insert("65".into(), json!({"kind": "u", "v": p.uas_ls_version}));
    m.insert("48".into(), json!({"kind": "sec", "v": 1}));
    for &tag in st0601::KNOWN_TAGS {
        if let (Some(map), Some(v)) = (st0601::mapping(tag), p.mapped_value(tag)) {
            let tol = map.step() / 2.0 * (1.0 + 1e-6) + 1e-9 * v.abs().max(1.0);
            m.insert(tag.to_string(), json!({"kind": "f", "v": v, "tol": tol}));
        }
    }
    Value::Object(m)
}

struct Figures {
    packets: usize,
    points: usize,
    nees: f64,
    max_m2: f64,
    worst_los_deg: f64,
}

fn run(name: &str, duration_s: i64) -> Figures {
    let emit = tempfile::tempdir().unwrap();
    let s = Scenario::load(name).expect("built-in scenario");
    podsim::emit::emit(podsim::world::World::new(s), duration_s * 1_000_000_000, emit.path())
        .expect("podsim emit");
    let text = std::fs::read_to_string(emit.path().join("scenario.toml")).unwrap();
    let s = Scenario::from_toml("scenario.toml", &text).unwrap();
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let eos: Vec<ExposureEo> =
        replay(emit.path(), &cfg).unwrap().eos.into_iter().filter(|e| !e.flags.degraded).collect();
    assert!(eos.len() as i64 > duration_s * 20, "{name}: {} EOs", eos.len());
    let truth = truth_poses(&emit.path().join("truth"));

    // The surface: the site's ellipsoidal height (flat ground; for the sea, the geoid).
    let target = TargetConfig { height_m: s.site.h_m, ..TargetConfig::default() };
    let names = KlvOutput::default();
    let ctx = PacketContext {
        camera: &cfg.camera,
        target: &target,
        surface: &target.ellipsoid(),
        names: &names,
        geoid_undulation_m: Some(s.site.geoid_undulation_m),
        geoid: None,
        pixel_pitch_mm: None,
    };
    let t0 = std::time::Instant::now();
    let packets: Vec<UasDatalink> = eos.iter().map(|e| uas_datalink(e, &ctx)).collect();
    let mut bytes = Vec::new();
    for p in &packets {
        p.encode(&mut bytes);
    }
    // Printed, not asserted (a shared machine): what one exposure's packet costs.
    println!(
        "{name}: {:.1} µs per packet (uas_datalink + encode)",
        t0.elapsed().as_secs_f64() * 1e6 / packets.len() as f64
    );

    // protocols' decoder: checksums, time stamps at the frame period.
    let period_us = cfg.engine.options.exposure.frame_period_ns / 1000;
    let mut decoded = Vec::new();
    let mut rest = &bytes[..];
    while !rest.is_empty() {
        // Key, BER length, value.
        let (vlen, lsize) = protocols::klv::ber::read_length(&rest[16..]).unwrap();
        let len = lsize + vlen;
        let d = st0601::decode(&rest[..16 + len]).unwrap();
        assert!(d.checksum.is_valid(), "{name}: checksum {:?}", d.checksum);
        decoded.push(d.set);
        rest = &rest[16 + len..];
    }
    assert_eq!(decoded.len(), packets.len());
    for (d, e) in decoded.iter().zip(&eos) {
        assert_eq!(d.precision_time_stamp_us, Some(misp_time_us(e.exposure.mid_gps_ns.ns())));
    }
    for w in decoded.windows(2) {
        let dt = w[1].precision_time_stamp_us.unwrap() as i64
            - w[0].precision_time_stamp_us.unwrap() as i64;
        // A whole number of frame periods (a dropped frame makes two) to within the time
        // stamp's µs and podd's exposure-time estimate (a few µs on these rigs; 1 % bound).
        let k = (dt as f64 / period_us as f64).round();
        assert!(
            k >= 1.0 && (dt as f64 - k * period_us as f64).abs() < 0.01 * period_us as f64,
            "{name}: tag 2 step {dt} µs, period {period_us} µs"
        );
    }

    // klvdata and pymisb.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("packets.bin"), &bytes).unwrap();
    let exp: Vec<Value> = packets.iter().map(expected).collect();
    std::fs::write(dir.path().join("expected.json"), serde_json::to_vec(&exp).unwrap()).unwrap();
    let py = python_with_decoders();
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../protocols/tests/klv_decoders.py");
    let out = Command::new(&py).arg(&script).arg(dir.path()).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let summary: Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("{e}: {stdout} {}", String::from_utf8_lossy(&out.stderr)));
    println!("{name} decoders: {summary}");
    assert!(out.status.success(), "{name}: decoders disagree: {summary:#}");
    for dec in ["klvdata", "pymisb"] {
        assert_eq!(summary[dec]["packets"], packets.len(), "{name} {dec}");
        assert_eq!(summary[dec]["checksums_valid"], packets.len(), "{name} {dec}");
    }
    assert_eq!(summary["klvdata"]["not_decoded"], json!([]), "{name}");

    // Frame centre and corners against the exact intersection from the true pose.
    let ell = Ellipsoid::WGS84;
    let px = frame_pixels(&cfg.camera);
    let (mut sum, mut n, mut max_m2, mut worst_los) = (0.0, 0usize, 0.0f64, 0.0f64);
    for (e, d) in eos.iter().zip(&decoded) {
        let t = e.exposure.mid_gps_ns.ns();
        let k = truth.partition_point(|x| x.mid_gps_ns < t);
        let Some(tp) = [k.checked_sub(1), Some(k)]
            .into_iter()
            .flatten()
            .filter_map(|i| truth.get(i))
            .min_by_key(|x| (x.mid_gps_ns - t).abs())
        else {
            continue;
        };
        if (tp.mid_gps_ns - t).abs() > cfg.engine.options.exposure.frame_period_ns / 2 {
            continue;
        }
        let true_pose = georef::chain::CameraPose {
            position_ecef_m: tp.cam_ecef_m,
            ecef_from_cam: tp.ecef_from_cam,
        };
        let lats = [
            d.frame_center_latitude_deg,
            d.corner_latitude_deg[0],
            d.corner_latitude_deg[1],
            d.corner_latitude_deg[2],
            d.corner_latitude_deg[3],
        ];
        let lons = [
            d.frame_center_longitude_deg,
            d.corner_longitude_deg[0],
            d.corner_longitude_deg[1],
            d.corner_longitude_deg[2],
            d.corner_longitude_deg[3],
        ];
        for (i, uv) in px.iter().enumerate() {
            let (Some(lat), Some(lon)) = (lats[i], lons[i]) else {
                panic!("{name}: point {i} missing from a packet (all rays hit the surface here)");
            };
            let got = ecef_of(lat, lon, target.height_m);
            let exact =
                locate_pixel(&ell, &cfg.camera, &true_pose, uv[0], uv[1], target.height_m).unwrap();
            let lp = locate_with_covariance(
                &ell,
                &cfg.camera,
                &e.camera_pose(),
                &e.covariance_matrix(),
                uv[0],
                uv[1],
                0.0,
                target.height_m,
                0.0,
            )
            .unwrap();
            let (la, lo, _) = ecef_to_geodetic(&ell, &exact);
            let dn = ecef_from_ned(la, lo).inverse() * (got - exact);
            let c = Matrix2::new(
                lp.covariance_ned_m2[(0, 0)],
                lp.covariance_ned_m2[(0, 1)],
                lp.covariance_ned_m2[(1, 0)],
                lp.covariance_ned_m2[(1, 1)],
            );
            let x = nalgebra::Vector2::new(dn.x, dn.y);
            let m2 = (x.transpose() * c.try_inverse().unwrap() * x)[(0, 0)];
            sum += m2;
            n += 1;
            max_m2 = max_m2.max(m2);
        }
        // Line of sight from the decoded angles against the EO's.
        let ned_from_body = ned_from_body_of(
            d.platform_heading_deg.unwrap(),
            d.platform_pitch_full_deg.unwrap(),
            d.platform_roll_full_deg.unwrap(),
        );
        let body_from_sensor = ned_from_body_of(
            d.sensor_relative_azimuth_deg.unwrap(),
            d.sensor_relative_elevation_deg.unwrap(),
            d.sensor_relative_roll_deg.unwrap(),
        );
        let los = ned_from_body * body_from_sensor * Vector3::x();
        let ned_from_ecef = ecef_from_ned(e.pos.lat_rad, e.pos.lon_rad).inverse();
        let want = ned_from_ecef * (e.camera_pose().ecef_from_cam * Vector3::z());
        worst_los = worst_los.max(los.angle(&want).to_degrees());
    }
    Figures {
        packets: packets.len(),
        points: n,
        nees: sum / n as f64,
        max_m2,
        worst_los_deg: worst_los,
    }
}

fn check(name: &str, duration_s: i64) {
    let f = run(name, duration_s);
    println!(
        "{name}: {} packets, {} points: horizontal NEES {:.3} (2 expected), max Mahalanobis² \
         {:.2}; line of sight from the decoded angles within {:.4}°",
        f.packets, f.points, f.nees, f.max_m2, f.worst_los_deg
    );
    assert!(f.max_m2 < CHI2_2DOF_999, "{name}: a point {:.1} σ² from the truth", f.max_m2);
    // Heading (tag 5) steps 0.0055°, the other angles finer: half a step each, summed.
    assert!(f.worst_los_deg < 0.01, "{name}: line of sight off by {}°", f.worst_los_deg);
}

#[test]
fn tower_crane_frame_centre_and_corners_match_truth() {
    check("tower-crane", 6);
}

#[test]
fn helicopter_orbit_frame_centre_and_corners_match_truth() {
    check("helicopter-orbit", 6);
}

/// podsim's `name` emitted for `duration_s` with `seed` and replayed by podd: the folder, the
/// scenario as emitted, podd's configuration, the non-degraded EOs and the true poses.
fn emit_and_replay(
    name: &str,
    seed: u64,
    duration_s: i64,
) -> (
    tempfile::TempDir,
    Scenario,
    podd_core::pipeline::PipelineConfig,
    Vec<ExposureEo>,
    Vec<TruthPose>,
) {
    let emit = tempfile::tempdir().unwrap();
    let mut s = Scenario::load(name).expect("built-in scenario");
    s.seed = seed;
    podsim::emit::emit(podsim::world::World::new(s), duration_s * 1_000_000_000, emit.path())
        .expect("podsim emit");
    let text = std::fs::read_to_string(emit.path().join("scenario.toml")).unwrap();
    let s = Scenario::from_toml("scenario.toml", &text).unwrap();
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let eos: Vec<ExposureEo> =
        replay(emit.path(), &cfg).unwrap().eos.into_iter().filter(|e| !e.flags.degraded).collect();
    let truth = truth_poses(&emit.path().join("truth"));
    (emit, s, cfg, eos, truth)
}

/// One short run of `name` with `seed`: (frame centres inside CE90, frame centres compared).
/// The packets are made with `[target]` σ 0 (pixel and height), so tag 45 holds the pose part
/// of the error only — what the exact intersection from the true pose on the same surface
/// measures. The CE90 compared is the one podd computed, before the tag's 0.0625 m
/// quantisation (these rigs' CE90 is a few cm, a step or two of the tag).
fn ce90_run(name: &str, seed: u64, duration_s: i64) -> (usize, usize, f64) {
    let (_emit, s, cfg, eos, truth) = emit_and_replay(name, seed, duration_s);
    let target = TargetConfig {
        height_m: s.site.h_m,
        height_sigma_m: 0.0,
        pixel_sigma_px: 0.0,
        ..TargetConfig::default()
    };
    let names = KlvOutput::default();
    let ctx = PacketContext {
        camera: &cfg.camera,
        target: &target,
        surface: &target.ellipsoid(),
        names: &names,
        geoid_undulation_m: None,
        geoid: None,
        pixel_pitch_mm: None,
    };
    let ell = Ellipsoid::WGS84;
    let c = frame_pixels(&cfg.camera)[0];
    let (mut inside, mut n, mut ce_sum) = (0, 0, 0.0);
    for e in &eos {
        let t = e.exposure.mid_gps_ns.ns();
        let Some(tp) = truth.iter().min_by_key(|x| (x.mid_gps_ns - t).abs()) else { continue };
        if (tp.mid_gps_ns - t).abs() > cfg.engine.options.exposure.frame_period_ns / 2 {
            continue;
        }
        let p = uas_datalink(e, &ctx);
        let ce90 = p.target_error_estimate_ce90_m.expect("tag 45 in every packet");
        let le90 = p.target_error_estimate_le90_m.expect("tag 46 in every packet");
        assert!(le90.abs() < 1e-6, "{name}: LE90 {le90} m with the height given exactly");
        assert_eq!(p.target_location_latitude_deg, p.frame_center_latitude_deg);
        let got = ecef_of(
            p.target_location_latitude_deg.unwrap(),
            p.target_location_longitude_deg.unwrap(),
            target.height_m,
        );
        let true_pose = georef::chain::CameraPose {
            position_ecef_m: tp.cam_ecef_m,
            ecef_from_cam: tp.ecef_from_cam,
        };
        let exact =
            locate_pixel(&ell, &cfg.camera, &true_pose, c[0], c[1], target.height_m).unwrap();
        let (la, lo, _) = ecef_to_geodetic(&ell, &exact);
        let d = ecef_from_ned(la, lo).inverse() * (got - exact);
        inside += usize::from(d.x.hypot(d.y) <= ce90);
        n += 1;
        ce_sum += ce90;
    }
    (inside, n, ce_sum / n.max(1) as f64)
}

/// Tags 40–42 (target = frame centre) and 45 (CE90): pooled over `SEEDS` independent runs of
/// each rig (tower-crane, helicopter-orbit), the fraction of frame centres whose true
/// horizontal error is inside their CE90 is 0.9 within the binomial bound. The POS errors
/// are Gauss–Markov with τ = 30–100 s (podsim's POS model, drawn stationary at the start), so
/// within a 3 s run the frames are nearly one draw: the bound takes each run as ONE sample
/// (its fraction ∈ [0, 1], mean 0.9, variance ≤ 0.9·0.1), K = 2·SEEDS runs, σ ≤ 0.3/√K;
/// |pooled − 0.9| < 3.29 σ is the two-sided 99.9 % bound. Different seeds are independent.
#[test]
fn frame_centre_is_inside_ce90_ninety_percent_of_the_time() {
    const SEEDS: u64 = 50;
    let mut fractions = Vec::new();
    let (mut inside, mut total) = (0, 0);
    for name in ["tower-crane", "helicopter-orbit"] {
        let mut ce = 0.0;
        for seed in 1..=SEEDS {
            let (i, n, c) = ce90_run(name, 1000 + seed, 3);
            assert!(n > 30, "{name} seed {seed}: {n} frame centres");
            fractions.push(i as f64 / n as f64);
            inside += i;
            total += n;
            ce += c / SEEDS as f64;
        }
        println!("{name}: mean CE90 {ce:.4} m");
    }
    let k = fractions.len() as f64;
    let pooled = fractions.iter().sum::<f64>() / k;
    let bound = 3.29 * 0.3 / k.sqrt();
    println!(
        "CE90: {inside} of {total} frame centres inside ({:.3}); per-run mean {pooled:.3} over {k} \
         runs, bound ±{bound:.3}; per-run fractions {fractions:.2?}",
        inside as f64 / total as f64
    );
    assert!((pooled - 0.9).abs() < bound, "pooled fraction {pooled:.3}, bound ±{bound:.3}");
}

/// Azimuth, pitch, roll (rad) of an optical-frame attitude in NED, by this test's own formulas:
/// the boresight b = R·ẑ gives azimuth atan2(b_E, b_N) and pitch atan2(−b_D, |b_NE|); roll is the
/// angle of the image-right axis R·x̂ from the unrolled right axis (−sin az, cos az, 0), positive
/// towards image-down (clockwise looking along the boresight).
fn angles_of(ned_from_cam: &nalgebra::Matrix3<f64>) -> [f64; 3] {
    let b = ned_from_cam * Vector3::z();
    let right = ned_from_cam * Vector3::x();
    let az = b.y.atan2(b.x);
    let pitch = (-b.z).atan2(b.x.hypot(b.y));
    let y0 = Vector3::new(-az.sin(), az.cos(), 0.0);
    let z0 = b.normalize().cross(&y0);
    let roll = right.dot(&z0).atan2(right.dot(&y0));
    [az.rem_euclid(std::f64::consts::TAU), pitch, roll]
}

/// One run of `name` with `seed`: (Σ d², count, worst position mismatch m, worst boresight
/// mismatch rad, worst frame-centre mismatch m) of the ST 1107 packets against the EO and the
/// truth.
fn st1107_run(name: &str, seed: u64, duration_s: i64) -> (f64, usize, f64, f64, f64) {
    use protocols::klv::{st1010, st1107};
    let (_emit, s, cfg, eos, truth) = emit_and_replay(name, seed, duration_s);
    let target = TargetConfig { height_m: s.site.h_m, ..TargetConfig::default() };
    let names = KlvOutput { st1107: true, ..KlvOutput::default() };
    let pitch_mm = s.camera.pixel_pitch_um * 1e-3;
    let ctx = PacketContext {
        camera: &cfg.camera,
        target: &target,
        surface: &target.ellipsoid(),
        names: &names,
        geoid_undulation_m: None,
        geoid: None,
        pixel_pitch_mm: Some(pitch_mm),
    };
    let ell = Ellipsoid::WGS84;
    let (mut d2_sum, mut n, mut worst_pos, mut worst_los, mut worst_fc) =
        (0.0, 0, 0.0f64, 0.0f64, 0.0f64);
    for e in &eos {
        let t = e.exposure.mid_gps_ns.ns();
        let Some(tp) = truth.iter().min_by_key(|x| (x.mid_gps_ns - t).abs()) else { continue };
        if (tp.mid_gps_ns - t).abs() > cfg.engine.options.exposure.frame_period_ns / 2 {
            continue;
        }
        let bytes = metric_geopositioning(e, &ctx).to_bytes();
        let d = st1107::decode(&bytes).unwrap();
        assert_eq!(d.checksum, protocols::klv::ChecksumVerdict::Valid, "{name}: ST 1107 checksum");
        let m = d.set;
        let v = |x: Option<st1107::Imapped>| x.unwrap().value;
        let pos = Vector3::new(
            v(m.sensor_ecef_position_m[0]),
            v(m.sensor_ecef_position_m[1]),
            v(m.sensor_ecef_position_m[2]),
        );
        let pi = std::f64::consts::PI;
        let ang = [
            v(m.sensor_absolute_azimuth_semicircles) * pi,
            v(m.sensor_absolute_pitch_semicircles) * pi,
            v(m.sensor_absolute_roll_semicircles) * pi,
        ];
        assert_eq!(m.precision_time_stamp_us, Some(misp_time_us(t)));
        // The pose the packet states, against the EO's.
        let eo_pose = e.camera_pose();
        worst_pos = worst_pos.max((pos - eo_pose.position_ecef_m).norm());
        // NED where the packet's writer took it: at the EO's perspective centre (the decoded
        // one is 15 µm away, and the geodetic conversion's own tolerance, ~1e-8 rad, would
        // show).
        let (la, lo, _) = ecef_to_geodetic(&ell, &eo_pose.position_ecef_m);
        let n_from_e = ecef_from_ned(la, lo).inverse();
        let ned_from_cam_eo = (n_from_e * eo_pose.ecef_from_cam.to_rotation_matrix()).into_inner();
        let b = ned_from_cam_eo * Vector3::z();
        let b_pkt =
            Vector3::new(ang[1].cos() * ang[0].cos(), ang[1].cos() * ang[0].sin(), -ang[1].sin());
        // (atan2 of cross and dot: `angle`'s acos cannot resolve below ~1.5e-8 rad)
        worst_los = worst_los.max(b.cross(&b_pkt).norm().atan2(b.dot(&b_pkt)));
        // The frame centre from the packet alone: f and the principal point in mm, pixel size.
        let f_px = v(m.effective_focal_length_mm) / v(m.pixel_size_x_mm);
        let cx = v(m.principal_point_offset_x_mm) / v(m.pixel_size_x_mm)
            + (f64::from(m.image_columns.unwrap()) - 1.0) / 2.0;
        let cy = -v(m.principal_point_offset_y_mm) / v(m.pixel_size_y_mm)
            + (f64::from(m.image_rows.unwrap()) - 1.0) / 2.0;
        let cam = georef::camera::CameraModel::new(
            f_px,
            cx,
            cy,
            u32::from(m.image_columns.unwrap()),
            u32::from(m.image_rows.unwrap()),
            georef::camera::BrownConrady::default(),
        )
        .unwrap();
        // ned_from_cam from the packet's angles (Z-Y-X of the sensor frame, x boresight, y
        // right, z down; optical x = sensor y, optical y = sensor z, optical z = sensor x).
        let r_sensor = nalgebra::Rotation3::from_euler_angles(ang[2], ang[1], ang[0]).into_inner();
        let cam_from_sensor = nalgebra::Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0);
        let ned_from_cam_pkt = r_sensor * cam_from_sensor.transpose();
        let pkt_pose = georef::chain::CameraPose {
            position_ecef_m: pos,
            ecef_from_cam: UnitQuaternion::from_matrix(
                &(ecef_from_ned(la, lo).into_inner() * ned_from_cam_pkt),
            ),
        };
        let c = frame_pixels(&cfg.camera)[0];
        let from_pkt = locate_pixel(&ell, &cam, &pkt_pose, c[0], c[1], target.height_m).unwrap();
        let p0601 = uas_datalink(e, &ctx);
        let fc = ecef_of(
            p0601.frame_center_latitude_deg.unwrap(),
            p0601.frame_center_longitude_deg.unwrap(),
            target.height_m,
        );
        worst_fc = worst_fc.max((from_pkt - fc).norm());
        // The covariance (tag 32, members 1, 2, 3, 7, 8, 9) against the TRUE pose.
        let raw = m.unknown.iter().find(|r| r.tag == 32).expect("tag 32");
        let sd = st1010::decode(&raw.value, None).unwrap();
        assert_eq!(sd.n, 6);
        let cov = sd.covariance();
        let cov = nalgebra::SMatrix::<f64, 6, 6>::from_fn(|i, j| cov[i][j]);
        let tn = (n_from_e * tp.ecef_from_cam.to_rotation_matrix()).into_inner();
        let ta = angles_of(&tn);
        let wrap = |a: f64| (a + pi).rem_euclid(2.0 * pi) - pi;
        let err = nalgebra::SVector::<f64, 6>::from_column_slice(&[
            tp.cam_ecef_m.x - pos.x,
            tp.cam_ecef_m.y - pos.y,
            tp.cam_ecef_m.z - pos.z,
            wrap(ta[0] - ang[0]) / pi,
            (ta[1] - ang[1]) / pi,
            wrap(ta[2] - ang[2]) / pi,
        ]);
        let d2 = (err.transpose() * cov.try_inverse().expect("invertible") * err)[(0, 0)];
        d2_sum += d2;
        n += 1;
    }
    (d2_sum, n, worst_pos, worst_los, worst_fc)
}

/// ST 1107 per exposure: the packet's pose is the EO's to its quantisation (position ≤ 0.1 mm for
/// the 6-byte 15 µm step; boresight ≤ 1e-9 rad for 5-byte angles), the frame centre from the
/// packet's own pose and camera equals ST 0601's (≤ 1 cm; the packet has no distortion, which
/// is zero at the frame centre when the principal point is there — both rigs), and its ST 1010
/// covariance is honest against the truth: the mean d² over `SEEDS` runs of each rig, each run
/// nearly one draw of the correlated POS error, lies within [0.3, 2.5] × 6 (6 dof; loose
/// because the runs are few draws — the figure is printed).
#[test]
fn st1107_pose_and_covariance_match_truth() {
    const SEEDS: u64 = 6;
    for name in ["tower-crane", "helicopter-orbit"] {
        let (mut sum, mut n, mut pos, mut los, mut fc) = (0.0, 0, 0.0f64, 0.0f64, 0.0f64);
        let mut per_run = Vec::new();
        for seed in 1..=SEEDS {
            let (s, k, p, l, f) = st1107_run(name, 2000 + seed, 3);
            assert!(k > 30, "{name} seed {seed}: {k} packets");
            per_run.push(s / k as f64);
            sum += s;
            n += k;
            pos = pos.max(p);
            los = los.max(l);
            fc = fc.max(f);
        }
        let mean = per_run.iter().sum::<f64>() / per_run.len() as f64;
        println!(
            "{name}: ST 1107 {n} packets; position ≤ {:.2} mm, boresight ≤ {los:.2e} rad, frame \
             centre ≤ {:.2} mm off ST 0601; mean d² {mean:.2} (6 = honest; all {:.2}), per run \
             {per_run:.2?}",
            pos * 1e3,
            fc * 1e3,
            sum / n as f64
        );
        assert!(pos < 1e-4, "{name}: position {pos} m");
        assert!(los < 1e-9, "{name}: boresight {los} rad");
        assert!(fc < 0.01, "{name}: frame centre {fc} m");
        assert!((0.3 * 6.0..=2.5 * 6.0).contains(&mean), "{name}: mean d² {mean:.2}");
    }
}

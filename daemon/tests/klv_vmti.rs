//! ST 0903 VMTI from podd's ship tracks (`[outputs.klv] vmti`), checked against the track
//! reports, an independent decoder and podsim's truth.
//!
//! podsim's `ship-track` scenario (the helicopter orbit at 600 m, three ships 2–5 km away, the
//! detector's noisy pixel detections) is emitted for [`DURATION_S`] with each of [`SEEDS`],
//! replayed by podd into EOs, and run as the daemon runs it: each EO's KLV packet is made by
//! the daemon's [`KlvStream`] with `vmti = true` from the tracker reports it was given before,
//! and the detections of a frame reach the tracker [`LAG_FRAMES`] frames after that frame's EO
//! (podsim's detector sends 60 ms after the exposure, at 30 fps).
//!
//! The packets are decoded by `vmti_decode.py`, a decoder written from the public ST 0601 /
//! 0903 / 1201 text (no podd code; klvdata and pymisb decode no ST 0903, see its docstring),
//! and checked:
//! * every packet's ST 0601 checksum is valid, and the VMTI header equals the ST 0601 packet's
//!   time stamp and FOV (to the two tags' quantisations) and the EO's frame and image size;
//! * the VTargets are exactly the tracks alive (latest report within `coast_s`), each VTarget's
//!   location the latest `TRACK` report moved to the exposure time by the constant-velocity
//!   model (written out here: `p + v·dt`, `F P Fᵀ + Q`) to the location pack's IMAPB step, its
//!   σ east/north and ρ from that covariance, its velocity pack the report's; ids, UUIDs and
//!   start times never change for a track, and a track is present in one unbroken run of
//!   packets;
//! * against podsim's ship truth at each packet's frame, the VTargets' horizontal errors in
//!   their own σ and ρ: the mean 2-dof NEES pooled over the seeds lies in [0.25, 4] (2 is
//!   honest; a filter whose σ ignored the shared pose error would sit far above, see the
//!   tracker's own tests), and the centroid pixels lie near the ships' true projections.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use georef::ecef::Geodetic;
use georef::ellipsoid::Ellipsoid;
use georef::local::{LocalFrame, Ned};
use georef::surface::EllipsoidHeight;
use podd::klv::live::KlvStream;
use podd::klv::packet::misp_time_us;
use podd::klv::vmti::{born_gps_ns, track_uuid};
use podd::service::config::KlvOutput;
use podd_core::fusion::engine::ExposureEo;
use podd_core::locate::TargetConfig;
use podd_core::pipeline::Output;
use podd_core::track::{TrackConfig, TrackReport, Tracker, locate_detection};
use podd_rig::replay::Csv;
use podsim::scenario::Scenario;
use protocols::klv::st0903;
use serde_json::Value;

const SEEDS: [u64; 3] = [21, 22, 23];
/// Each run, s (the suite's ship-track runs: the detector's 5 s silence at 120 s included).
const DURATION_S: i64 = 130;
/// Frames between an exposure and its detections reaching the tracker.
const LAG_FRAMES: u64 = 2;

fn scenario(seed: u64) -> Scenario {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/ship-track.toml");
    let mut s = Scenario::load(path.to_str().unwrap()).unwrap();
    s.seed = seed;
    s
}

/// The report `r` at `t_ns` by the constant-velocity model with white acceleration `q`
/// (m²/s³): lat, lon, h, and the N/E position covariance `[nn, ne, ee]`.
fn cv_predict(r: &TrackReport, t_ns: i64, q: f64) -> (f64, f64, f64, [f64; 3]) {
    let dt = ((t_ns - r.gps_ns) as f64 * 1e-9).max(0.0);
    let f = LocalFrame::new(Ellipsoid::WGS84, Geodetic::from_degrees(r.lat, r.lon, r.alt_hae));
    let g = f.ned_to_geodetic(&Ned {
        north_m: r.vel_ne_mps[0] * dt,
        east_m: r.vel_ne_mps[1] * dt,
        down_m: 0.0,
    });
    let [pnn, pne, pee] = r.cov_pos_ne_m2;
    let [vnn, vne, vee] = r.cov_vel_ne_m2;
    let [xnn, xne, xen, xee] = r.cov_pos_vel_ne_m2ps; // pN·vN, pN·vE, pE·vN, pE·vE
    let q3 = q * dt.powi(3) / 3.0;
    let nn = pnn + 2.0 * dt * xnn + dt * dt * vnn + q3;
    let ee = pee + 2.0 * dt * xee + dt * dt * vee + q3;
    let ne = pne + dt * (xne + xen) + dt * dt * vne;
    (g.lat_deg(), g.lon_deg(), r.alt_hae, [nn, ne, ee])
}

struct Run {
    dir: tempfile::TempDir,
    /// The image size, px.
    size: (u64, u64),
    /// Per packet: the EO, and the latest report of every track given to the stream before it.
    packets: Vec<(ExposureEo, BTreeMap<u64, TrackReport>)>,
    bytes: Vec<u8>,
}

fn run(seed: u64) -> Run {
    let s = scenario(seed);
    let dir = tempfile::tempdir().unwrap();
    podsim::emit::emit(
        podsim::world::World::new(s.clone()),
        DURATION_S * 1_000_000_000,
        dir.path(),
    )
    .unwrap();
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let eos = podd_rig::replay::replay(dir.path(), &cfg).unwrap().eos;
    let sea_h = podd_rig::tracks::truth_sea_height_m(dir.path()).unwrap().unwrap();
    let sea = EllipsoidHeight { height_m: sea_h, sigma_m: 0.5 };
    let dets = podd_rig::tracks::load_detections(&dir.path().join("detections.jsonl")).unwrap();
    let tcfg = TrackConfig::default();
    let target = TargetConfig { height_m: sea_h, height_sigma_m: 0.5, ..TargetConfig::default() };
    let names = KlvOutput { vmti: true, ..KlvOutput::default() };
    let mut k =
        KlvStream::new(cfg.camera, target, Arc::new(sea), None, names).with_track_config(&tcfg);
    let mut tracker = Tracker::new(tcfg);
    let by_frame: HashMap<u64, &ExposureEo> = eos.iter().map(|e| (e.exposure.frame, e)).collect();
    let mut latest: BTreeMap<u64, TrackReport> = BTreeMap::new();
    let (mut next, mut packets, mut bytes) = (0usize, Vec::new(), Vec::new());
    for e in &eos {
        while next < dets.len() && dets[next].frame + LAG_FRAMES <= e.exposure.frame {
            let d = &dets[next];
            next += 1;
            let Some(eo) = by_frame.get(&d.frame) else { continue };
            let Ok(l) = locate_detection(&cfg.camera, &sea, eo, d) else { continue };
            for r in tracker.process(&l).unwrap_or_default() {
                k.on_track(&r);
                latest.insert(r.id, r);
            }
        }
        if let Some(p) = k.on_output(&Output::Eo(Box::new(*e))) {
            bytes.extend_from_slice(&p.bytes);
            packets.push((*e, latest.clone()));
        }
    }
    let size = (u64::from(cfg.camera.width_px), u64::from(cfg.camera.height_px));
    Run { dir, size, packets, bytes }
}

fn decode(bytes: &[u8]) -> Vec<Value> {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("packets.bin");
    std::fs::write(&f, bytes).unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/vmti_decode.py");
    let out = Command::new("python3").arg(&script).arg(&f).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout} {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str::<Value>(stdout.trim()).unwrap().as_array().unwrap().clone()
}

/// A ship at a frame: id, lat, lon, h, its true pixel (podd's convention) when in the image.
type ShipAt = (u64, f64, f64, f64, Option<[f64; 2]>);

struct Truth {
    /// Per frame, the ships.
    by_frame: HashMap<u64, Vec<ShipAt>>,
}

fn truth(dir: &Path) -> Truth {
    let csv = Csv::load(&dir.join("truth/ships.csv")).unwrap();
    let c = |n: &str| csv.col(n).unwrap();
    let (fr, id, la, lo, h, u, v, inimg) = (
        c("frame"),
        c("ship_id"),
        c("lat_deg"),
        c("lon_deg"),
        c("h_m"),
        c("u_px"),
        c("v_px"),
        c("in_image"),
    );
    let mut by_frame: HashMap<u64, Vec<_>> = HashMap::new();
    for row in &csv.rows {
        let px = if csv.get::<u8>(row, inimg).unwrap() == 1 {
            match (csv.get::<f64>(row, u), csv.get::<f64>(row, v)) {
                (Ok(u), Ok(v)) => Some([u - 0.5, v - 0.5]),
                _ => None,
            }
        } else {
            None
        };
        by_frame.entry(csv.get(row, fr).unwrap()).or_default().push((
            csv.get(row, id).unwrap(),
            csv.get(row, la).unwrap(),
            csv.get(row, lo).unwrap(),
            csv.get(row, h).unwrap(),
            px,
        ));
    }
    Truth { by_frame }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// `podctl decode --format klv` prints each packet's VMTI with its VTargets: the same ids and
/// (to the digits JSON keeps) the same locations as the independent decoder.
fn podctl_shows_the_targets(bytes: &[u8], decoded: &[Value]) {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("vmti.klv");
    std::fs::write(&file, bytes).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["decode", "--format", "klv"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|v: &Value| v["set"] == "st0601")
        .collect();
    assert_eq!(lines.len(), decoded.len());
    let mut shown = 0;
    for (l, d) in lines.iter().zip(decoded) {
        let (Some(v), Some(dv)) = (l["vmti"].as_object(), d["vmti"].as_object()) else {
            assert!(l["vmti"].is_null() && d["vmti"].is_null());
            continue;
        };
        let targets = v["targets"].as_array().unwrap();
        let want = dv["targets"].as_array().unwrap();
        assert_eq!(targets.len(), want.len());
        for (t, w) in targets.iter().zip(want) {
            assert_eq!(t["id"], w["id"]);
            assert_eq!(t["centroid_pixel"], w["pixel"]);
            let u = w["tracker"]["uuid"].as_str().unwrap();
            let canonical =
                format!("{}-{}-{}-{}-{}", &u[..8], &u[8..12], &u[12..16], &u[16..20], &u[20..]);
            assert_eq!(t["tracker"]["track_uuid"].as_str(), Some(canonical.as_str()));
            let (a, b) = (f(&t["location"]["lat_deg"]), f(&w["location"]["lat"]));
            assert!((a - b).abs() < 1e-9, "{a} {b}");
            shown += 1;
        }
    }
    assert!(shown > 0);
}

#[test]
fn vmti_targets_are_the_tracks_at_each_exposure_and_cover_the_ships_truth() {
    let [mlat, mlon, mhae, msig, mrho] = st0903::location_mappings();
    let [mvel, mvsig, mvrho] = st0903::velocity_mappings();
    let q = TrackConfig::default().accel_psd_m2ps3;
    let coast_ns = (TrackConfig::default().coast_s * 1e9) as i64;
    let (mut n, mut nees, mut beyond, mut px_err) = (0usize, 0.0, 0usize, Vec::new());
    // The same NEES of the latest TRACK reports themselves (at their own frames): what the
    // tracker's σ does before the VMTI's prediction to the exposure.
    let (mut n_rep, mut nees_rep) = (0usize, 0.0);
    let (mut packets_total, mut with_vmti, mut targets_total) = (0usize, 0usize, 0usize);
    for seed in SEEDS {
        let rn = run(seed);
        let decoded = decode(&rn.bytes);
        assert_eq!(decoded.len(), rn.packets.len(), "seed {seed}: packets decoded");
        let t = truth(rn.dir.path());
        let mut seen: BTreeMap<u64, (String, u64, usize, usize)> = BTreeMap::new();
        packets_total += decoded.len();
        for (i, (d, (eo, latest))) in decoded.iter().zip(&rn.packets).enumerate() {
            assert_eq!(d["checksum_ok"], true, "seed {seed} packet {i}");
            let t_ns = eo.exposure.mid_gps_ns.ns();
            let alive: Vec<&TrackReport> =
                latest.values().filter(|r| t_ns - r.last_update_gps_ns <= coast_ns).collect();
            let Some(v) = d["vmti"].as_object() else {
                assert!(
                    alive.is_empty(),
                    "seed {seed} packet {i}: no VMTI with {} tracks",
                    alive.len()
                );
                continue;
            };
            with_vmti += 1;
            assert!(v["unknown"].as_array().unwrap().is_empty(), "{v:?}");
            assert_eq!(v["ts_us"], d["ts_us"]);
            assert_eq!(v["ts_us"].as_u64(), Some(misp_time_us(t_ns)));
            assert_eq!(v["frame"].as_u64(), Some(eo.exposure.frame));
            assert_eq!(
                (v["width"].as_u64(), v["height"].as_u64()),
                (Some(rn.size.0), Some(rn.size.1))
            );
            // ST 0601: uint16 over 0..180 (half a step); ST 0903: IMAPB, one step below.
            for (a, b) in [("hfov", "hfov_deg"), ("vfov", "vfov_deg")] {
                let tol = 0.5 * 180.0 / 65535.0 + st0903::fov_mapping().precision() + 1e-9;
                assert!((f(&v[a]) - f(&d[b])).abs() <= tol, "{a}: {} vs {}", v[a], d[b]);
            }
            assert_eq!(v["system"], "podd");
            assert_eq!(v["version"].as_u64(), Some(6));
            let targets = v["targets"].as_array().unwrap();
            assert_eq!(v["total"].as_u64(), Some(targets.len() as u64));
            let ids: Vec<u64> = targets.iter().map(|x| x["id"].as_u64().unwrap()).collect();
            assert_eq!(ids, alive.iter().map(|r| r.id).collect::<Vec<_>>(), "packet {i}");
            targets_total += targets.len();
            for (x, rep) in targets.iter().zip(&alive) {
                assert!(x["unknown"].as_array().unwrap().is_empty(), "{x}");
                let (lat, lon, h, [nn, ne, ee]) = cv_predict(rep, t_ns, q);
                let l = &x["location"];
                let below = |got: f64, want: f64, step: f64, what: &str| {
                    assert!(
                        got <= want + 1e-9 && got >= want - step - 1e-9,
                        "seed {seed} packet {i} track {}: {what} {got} for {want}",
                        rep.id
                    );
                };
                below(f(&l["lat"]), lat, mlat.precision(), "lat");
                below(f(&l["lon"]), lon, mlon.precision(), "lon");
                below(f(&l["hae"]), h, mhae.precision(), "hae");
                let s = l["sigma"].as_array().unwrap();
                below(f(&s[0]), ee.sqrt(), msig.precision(), "σ east");
                below(f(&s[1]), nn.sqrt(), msig.precision(), "σ north");
                below(f(&s[2]), 0.5, msig.precision(), "σ up");
                let rho = l["rho"].as_array().unwrap();
                below(f(&rho[0]), ne / (nn * ee).sqrt(), mrho.precision(), "ρ en");
                let tr = &x["tracker"];
                let vel = &tr["velocity"];
                below(f(&vel["enu"][0]), rep.vel_ne_mps[1], mvel.precision(), "v east");
                below(f(&vel["enu"][1]), rep.vel_ne_mps[0], mvel.precision(), "v north");
                let [vnn, vne, vee] = rep.cov_vel_ne_m2;
                below(f(&vel["sigma"][0]), vee.sqrt(), mvsig.precision(), "σ v east");
                below(f(&vel["sigma"][1]), vnn.sqrt(), mvsig.precision(), "σ v north");
                below(f(&vel["rho"][0]), vne / (vnn * vee).sqrt(), mvrho.precision(), "ρ v");
                assert_eq!(x["history"].as_u64(), Some(rep.detections));
                let born = misp_time_us(born_gps_ns(rep));
                let uuid: String =
                    track_uuid(rep.id, born).iter().map(|b| format!("{b:02x}")).collect();
                assert_eq!(tr["uuid"].as_str(), Some(uuid.as_str()));
                assert_eq!(tr["start_us"].as_u64(), Some(born));
                assert_eq!(tr["end_us"].as_u64(), Some(misp_time_us(rep.last_update_gps_ns)));
                let age = t_ns - rep.last_update_gps_ns;
                assert_eq!(tr["status"].as_u64(), Some(if age <= 1_000_000_000 { 1 } else { 2 }));
                // Stable id: the same UUID and start, present in one unbroken run of packets.
                let e = seen.entry(rep.id).or_insert((uuid.clone(), born, i, i));
                assert_eq!((&e.0, e.1), (&uuid, born), "track {} changed identity", rep.id);
                assert!(e.3 == i || e.3 + 1 == i, "track {} left and came back", rep.id);
                e.3 = i;
                // Against the truth: the nearest ship within 100 m, tracks 5 s old or more.
                let age_s = (t_ns - born_gps_ns(rep)) as f64 * 1e-9;
                let Some(ships) = t.by_frame.get(&eo.exposure.frame) else { continue };
                let (gl, go) = (f(&l["lat"]), f(&l["lon"]));
                let frame = LocalFrame::new(Ellipsoid::WGS84, Geodetic::from_degrees(gl, go, h));
                let near = ships
                    .iter()
                    .map(|s| (s, frame.geodetic_to_ned(&Geodetic::from_degrees(s.1, s.2, s.3))))
                    .min_by(|a, b| {
                        a.1.north_m.hypot(a.1.east_m).total_cmp(&b.1.north_m.hypot(b.1.east_m))
                    });
                let Some((ship, e_ned)) = near else { continue };
                if age_s < 5.0 || e_ned.north_m.hypot(e_ned.east_m) > 100.0 {
                    continue;
                }
                let (se, sn, r) = (f(&s[0]), f(&s[1]), f(&rho[0]));
                let c = nalgebra::Matrix2::new(se * se, r * se * sn, r * se * sn, sn * sn);
                let err = nalgebra::Vector2::new(e_ned.east_m, e_ned.north_m);
                let d2 = (err.transpose() * c.try_inverse().unwrap() * err)[(0, 0)];
                n += 1;
                nees += d2;
                beyond += usize::from(d2 > 13.82);
                if let Some(ships) = t.by_frame.get(&rep.frame)
                    && let Some(s0) = ships.iter().find(|x| x.0 == ship.0)
                {
                    let fr = LocalFrame::new(
                        Ellipsoid::WGS84,
                        Geodetic::from_degrees(rep.lat, rep.lon, rep.alt_hae),
                    );
                    let e = fr.geodetic_to_ned(&Geodetic::from_degrees(s0.1, s0.2, s0.3));
                    let [a, b, c2] = rep.cov_pos_ne_m2;
                    let cm = nalgebra::Matrix2::new(a, b, b, c2);
                    let ev = nalgebra::Vector2::new(e.north_m, e.east_m);
                    n_rep += 1;
                    nees_rep += (ev.transpose() * cm.try_inverse().unwrap() * ev)[(0, 0)];
                }
                if let (Some(p), Some(tp)) = (x["pixel"].as_u64(), ship.4) {
                    let (row, col) = ((p - 1) / rn.size.0, (p - 1) % rn.size.0);
                    px_err.push((col as f64 - tp[0]).hypot(row as f64 - tp[1]));
                }
            }
        }
        assert!(seen.len() >= 3, "seed {seed}: {} tracks in the VMTI", seen.len());
        if seed == SEEDS[0] {
            podctl_shows_the_targets(&rn.bytes, &decoded);
        }
    }
    px_err.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        px_err.get(((px_err.len() as f64 - 1.0) * q) as usize).copied().unwrap_or(f64::NAN)
    };
    let mean = nees / n as f64;
    eprintln!(
        "VMTI over {} seeds × {DURATION_S} s: {packets_total} packets, {with_vmti} with tag 74, \
         {targets_total} VTargets; {n} scored against truth: mean 2-dof NEES {mean:.2} (2 honest), \
         {beyond} beyond χ²(2) 99.9 % (the TRACK reports themselves at their frames: {:.2} over \
         {n_rep}); centroid − true pixel median {:.1} px, 95 % {:.1} px ({} pixels)",
        SEEDS.len(),
        nees_rep / n_rep as f64,
        pct(0.5),
        pct(0.95),
        px_err.len()
    );
    assert!(n >= 1000, "only {n} VTargets scored");
    assert!((0.25..=4.0).contains(&mean), "mean NEES {mean:.2}");
    assert!(!px_err.is_empty() && pct(0.5) < 20.0, "centroid pixels far from the ships");
}

/// The spec decoder itself, on jMISB's ST 0903 vector (`../shared/testdata/klv/jmisb_0903.bin`,
/// standalone packets): what jMISB's own tests and the bytes say — five packets with valid
/// checksums, system "Example Targeting System", ST 0903.4, frame 1 of 1000 × 600 from
/// "EO Nose", two VTargets each (ids 0 to 9; the first's centroid 0x05EA12, bounding box
/// 0x08127A / 0x063FD6, confidence 15) and the algorithm and ontology series (102, 103) it does
/// not read.
#[test]
fn the_spec_decoder_reads_jmisbs_vmti_vector() {
    let v = podd_testkit::testdata().join("klv/jmisb_0903.bin");
    let decoded = decode(&std::fs::read(v).unwrap());
    assert_eq!(decoded.len(), 5);
    let mut ids = Vec::new();
    for d in &decoded {
        assert_eq!(d["set"], "st0903");
        assert_eq!(d["checksum_ok"], true);
        let s = &d["vmti"];
        assert_eq!(s["system"], "Example Targeting System");
        assert_eq!((s["version"].as_u64(), s["frame"].as_u64()), (Some(4), Some(1)));
        assert_eq!((s["width"].as_u64(), s["height"].as_u64()), (Some(1000), Some(600)));
        assert_eq!(s["sensor"], "EO Nose");
        assert_eq!(s["unknown"], serde_json::json!([102, 103]));
        let t = s["targets"].as_array().unwrap();
        assert_eq!(t.len(), 2);
        ids.extend(t.iter().map(|x| x["id"].as_u64().unwrap()));
    }
    assert_eq!(ids, (0..10).collect::<Vec<_>>());
    let t0 = &decoded[0]["vmti"]["targets"][0];
    assert_eq!(t0["pixel"].as_u64(), Some(0x05EA12));
    assert_eq!(t0["bbox_top_left"].as_u64(), Some(0x08127A));
    assert_eq!(t0["bbox_bottom_right"].as_u64(), Some(0x063FD6));
    assert_eq!(t0["confidence"].as_u64(), Some(15));
}

//! NovAtel roll/pitch/azimuth → rotation, checked two independent ways:
//!
//! 1. against the definitions in the OEM7 SPAN manual (INSPVA/INSPVAS/INSPVAX field
//!    descriptions: roll = right-handed about the vehicle y (forward) axis, pitch = right-handed
//!    about x (right), azimuth = left-handed about z (up), clockwise from north, order Z-X-Y);
//! 2. against the orientation quaternions NovAtel's own ROS driver (`novatel_oem7_driver`)
//!    published from the same logs, in every `testdata/novatel/*.bag.decoded.jsonl` file. The
//!    driver publishes REP-103 `enu_from_flu` (ENU world, body x forward / y left / z up) in
//!    `sensor_msgs/Imu` (from the cached INSPVAS) and `nav_msgs/Odometry` (from INSPVA).
//!    The angles come from the decoded INSPVA/INSPVAX messages in the same bag and from the
//!    INSPVA/INSPVAS/INSPVAX binary frames of the sibling `.gps` capture (CRC checked).

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use georef::attitude::{NovatelAngles, body_to_local, enu_flu_from_ned_frd};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use podd_testkit::testdata;

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
    (a - b).norm() < tol
}

// ---------- 1. the manual's definitions ----------

#[test]
fn pure_azimuth_90_points_forward_east() {
    let q = body_to_local(0.0, 0.0, 90f64.to_radians());
    // FRD forward → NED east; right → south; down stays down.
    assert!(close(&(q * Vector3::x()), &Vector3::new(0.0, 1.0, 0.0), 1e-15));
    assert!(close(&(q * Vector3::y()), &Vector3::new(-1.0, 0.0, 0.0), 1e-15));
    assert!(close(&(q * Vector3::z()), &Vector3::z(), 1e-15));
    // Azimuth is clockwise from north seen from above: 30° is between north and east.
    let f = body_to_local(0.0, 0.0, 30f64.to_radians()) * Vector3::x();
    assert!(close(&f, &Vector3::new(30f64.to_radians().cos(), 0.5, 0.0), 1e-15));
}

#[test]
fn positive_pitch_is_nose_up() {
    let p = 10f64.to_radians();
    let f = body_to_local(0.0, p, 0.0) * Vector3::x();
    // Up is −D in NED.
    assert!(close(&f, &Vector3::new(p.cos(), 0.0, -p.sin()), 1e-15));
}

#[test]
fn positive_roll_is_right_wing_down() {
    let r = 10f64.to_radians();
    let right = body_to_local(r, 0.0, 0.0) * Vector3::y();
    assert!(close(&right, &Vector3::new(0.0, r.cos(), r.sin()), 1e-15));
}

#[test]
fn rotation_order_is_z_x_y() {
    // Roll is applied last, about the body forward axis: the forward axis depends only on
    // azimuth and pitch. Pitch is applied about the right axis before roll: with roll 0 the
    // right axis stays horizontal whatever the pitch.
    let (a, p) = (90f64.to_radians(), 30f64.to_radians());
    for roll_deg in [-120.0f64, -40.0, 0.0, 40.0, 170.0] {
        let f = body_to_local(roll_deg.to_radians(), p, a) * Vector3::x();
        assert!(close(&f, &Vector3::new(0.0, p.cos(), -p.sin()), 1e-15), "{roll_deg}");
    }
    let right = body_to_local(0.0, p, a) * Vector3::y();
    assert!(close(&right, &Vector3::new(-1.0, 0.0, 0.0), 1e-15));
    // Pitch +30 then roll +20 at azimuth 0: the right wing drops by sin(20°) from level,
    // measured in the (already pitched) local vertical: right = (0, cos20, sin20) rotated by
    // nothing else, since pitch is about the right axis itself.
    let r = 20f64.to_radians();
    let right = body_to_local(r, p, 0.0) * Vector3::y();
    // Hand computation: right axis after Rx(p)Ry(r) in the vehicle frame is
    // (cos r, 0, −sin r) → rotated by pitch about x: (cos r, sin p sin r, −cos p sin r) in ENU
    // (x east, y north, z up) → NED: (sin p sin r, cos r, cos p sin r).
    assert!(close(&right, &Vector3::new(p.sin() * r.sin(), r.cos(), p.cos() * r.sin()), 1e-15));
}

#[test]
fn equals_aerospace_zyx_in_ned() {
    // The NovAtel Z-X-Y sequence in the RFU vehicle frame is the aerospace yaw-pitch-roll (Z-Y-X)
    // sequence in NED/FRD: nalgebra's from_euler_angles(roll, pitch, yaw) = Rz·Ry·Rx.
    for &(r, p, a) in &[
        (1.0f64, 2.0f64, 3.0f64),
        (-45.0, 12.0, 200.0),
        (170.0, -80.0, 359.0),
        (-1.42, -1.13, 90.0013),
    ] {
        let ours = NovatelAngles::from_deg(r, p, a).ned_from_frd();
        let zyx = UnitQuaternion::from_euler_angles(r.to_radians(), p.to_radians(), a.to_radians());
        assert!(ours.angle_to(&zyx) < 1e-14, "{r} {p} {a}");
    }
}

// ---------- 2. NovAtel's driver output ----------

/// One attitude solution: GPS time (ms since GPS epoch) and the three angles in degrees.
#[derive(Debug, Clone, Copy)]
struct AttRecord {
    gps_ms: i64,
    roll_deg: f64,
    pitch_deg: f64,
    azimuth_deg: f64,
    source: &'static str,
}

fn gps_ms(week: i64, ms: i64) -> i64 {
    week * 604_800_000 + ms
}

fn novatel_crc(data: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new_with_initial(0xFFFF_FFFF);
    h.update(data);
    !h.finalize()
}

fn f64_at(b: &[u8], off: usize) -> f64 {
    f64::from_le_bytes(b[off..off + 8].try_into().unwrap())
}

/// INSPVA (507, long), INSPVAS (508, short), INSPVAX (1465, long): roll/pitch/azimuth are at
/// body offsets 60/68/76 in all three (OEM7 manual field tables).
fn decode_gps_attitudes(bytes: &[u8]) -> Vec<AttRecord> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 12 <= bytes.len() {
        if bytes[i] != 0xAA || bytes[i + 1] != 0x44 {
            i += 1;
            continue;
        }
        let (hdr_len, body_len, id, week, ms) = match bytes[i + 2] {
            0x12 if i + 28 <= bytes.len() => (
                bytes[i + 3] as usize,
                u16::from_le_bytes([bytes[i + 8], bytes[i + 9]]) as usize,
                u16::from_le_bytes([bytes[i + 4], bytes[i + 5]]),
                u16::from_le_bytes([bytes[i + 14], bytes[i + 15]]),
                u32::from_le_bytes(bytes[i + 16..i + 20].try_into().unwrap()),
            ),
            0x13 => (
                12,
                bytes[i + 3] as usize,
                u16::from_le_bytes([bytes[i + 4], bytes[i + 5]]),
                u16::from_le_bytes([bytes[i + 6], bytes[i + 7]]),
                u32::from_le_bytes(bytes[i + 8..i + 12].try_into().unwrap()),
            ),
            _ => {
                i += 1;
                continue;
            }
        };
        let end = i + hdr_len + body_len + 4;
        if end > bytes.len() {
            i += 1;
            continue;
        }
        let stored = u32::from_le_bytes(bytes[end - 4..end].try_into().unwrap());
        if novatel_crc(&bytes[i..end - 4]) != stored {
            i += 1;
            continue;
        }
        let body = &bytes[i + hdr_len..end - 4];
        let source = match id {
            507 => "INSPVA(.gps)",
            508 => "INSPVAS(.gps)",
            1465 => "INSPVAX(.gps)",
            _ => "",
        };
        if !source.is_empty() && body.len() >= 84 {
            out.push(AttRecord {
                gps_ms: gps_ms(i64::from(week), i64::from(ms)),
                roll_deg: f64_at(body, 60),
                pitch_deg: f64_at(body, 68),
                azimuth_deg: f64_at(body, 76),
                source,
            });
        }
        i = end;
    }
    out
}

fn quat_of(v: &serde_json::Value) -> Option<UnitQuaternion<f64>> {
    let g = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
    let q = Quaternion::new(g("w")?, g("x")?, g("y")?, g("z")?);
    if q.norm() < 0.5 {
        return None; // the driver publishes all zeros before the first INSPVAS
    }
    Some(UnitQuaternion::from_quaternion(q))
}

/// Component-wise distance between unit quaternions, sign-insensitive.
fn qdist(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let d1 = (a.coords - b.coords).amax();
    let d2 = (a.coords + b.coords).amax();
    d1.min(d2)
}

#[test]
fn matches_novatel_oem7_driver_quaternions() {
    let dir = testdata().join("novatel");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("testdata missing at {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with(".bag.decoded.jsonl"))
        })
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no *.bag.decoded.jsonl in {}", dir.display());

    let mut total_checked = 0usize;
    let mut worst = 0.0f64;
    let mut per_source: BTreeMap<&'static str, (usize, usize)> = BTreeMap::new();
    for path in &files {
        let text = std::fs::read_to_string(path).unwrap();
        let mut records: Vec<AttRecord> = Vec::new();
        // (reference GPS ms = the latest nov_header time seen before it, the quaternion)
        let mut orientations: Vec<(i64, UnitQuaternion<f64>, String)> = Vec::new();
        let mut last_gps_ms: Option<i64> = None;
        for (n, line) in text.lines().enumerate() {
            let v: serde_json::Value = serde_json::from_str(line)
                .unwrap_or_else(|e| panic!("{}:{}: {e}", path.display(), n + 1));
            let ty = v["type"].as_str().unwrap_or("");
            let msg = &v["msg"];
            if let Some(h) = msg.get("nov_header") {
                let t = gps_ms(
                    h["gps_week_number"].as_i64().unwrap(),
                    h["gps_week_milliseconds"].as_i64().unwrap(),
                );
                last_gps_ms = Some(t);
                if ty.ends_with("/INSPVA") || ty.ends_with("/INSPVAX") {
                    records.push(AttRecord {
                        gps_ms: t,
                        roll_deg: msg["roll"].as_f64().unwrap(),
                        pitch_deg: msg["pitch"].as_f64().unwrap(),
                        azimuth_deg: msg["azimuth"].as_f64().unwrap(),
                        source: if ty.ends_with("/INSPVA") {
                            "INSPVA(bag)"
                        } else {
                            "INSPVAX(bag)"
                        },
                    });
                }
            }
            let q = match ty {
                "sensor_msgs/msg/Imu" => quat_of(&msg["orientation"]),
                "nav_msgs/msg/Odometry" => quat_of(&msg["pose"]["pose"]["orientation"]),
                _ => None,
            };
            if let (Some(q), Some(t)) = (q, last_gps_ms) {
                orientations.push((t, q, format!("{}:{} {ty}", path.display(), n + 1)));
            }
        }
        let gps = path.to_str().unwrap().replace(".bag.decoded.jsonl", ".gps");
        if let Ok(bytes) = std::fs::read(&gps) {
            records.extend(decode_gps_attitudes(&bytes));
        }
        if orientations.is_empty() {
            continue;
        }
        let ours: Vec<(AttRecord, UnitQuaternion<f64>)> = records
            .iter()
            .map(|r| {
                let ned_frd =
                    NovatelAngles::from_deg(r.roll_deg, r.pitch_deg, r.azimuth_deg).ned_from_frd();
                (*r, enu_flu_from_ned_frd(&ned_frd))
            })
            .collect();
        assert!(!ours.is_empty(), "{}: orientations but no attitude logs", path.display());
        let mut matched = vec![false; ours.len()];
        for (t, q, what) in &orientations {
            // Candidates: attitude solutions within 1.5 s of the last NovAtel time seen.
            let best = ours
                .iter()
                .enumerate()
                .filter(|(_, (r, _))| (r.gps_ms - t).abs() <= 1500)
                .map(|(k, (_, m))| (qdist(q, m), k))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let (d, k) = best.unwrap_or_else(|| panic!("{what}: no attitude log near {t} ms"));
            assert!(d < 1e-9, "{what}: nearest NovAtel attitude differs by {d:e}");
            // Every record with the same angles counts as matched (INSPVAS and INSPVAX of the
            // same epoch carry identical angles).
            for (j, (_, m)) in ours.iter().enumerate() {
                if qdist(m, &ours[k].1) < 1e-12 {
                    matched[j] = true;
                }
            }
            worst = worst.max(d);
            total_checked += 1;
        }
        // Every attitude record inside the span of published orientations must have been used by
        // the driver (the last record may arrive after the final published message).
        let t_last = orientations.iter().map(|o| o.0).max().unwrap();
        let t_first = orientations.iter().map(|o| o.0).min().unwrap();
        for (j, (r, _)) in ours.iter().enumerate() {
            let e = per_source.entry(r.source).or_default();
            e.0 += 1;
            if matched[j] {
                e.1 += 1;
            } else {
                assert!(
                    r.gps_ms >= t_last || r.gps_ms < t_first - 1000,
                    "{}: {} at {} ms never published by the driver",
                    path.display(),
                    r.source,
                    r.gps_ms
                );
            }
        }
    }
    eprintln!(
        "checked {total_checked} driver orientations, worst {worst:e}; records (total, matched): {per_source:?}"
    );
    assert!(total_checked >= 700, "only {total_checked} orientations checked");
    assert!(per_source.contains_key("INSPVAX(bag)") && per_source.contains_key("INSPVA(bag)"));
}

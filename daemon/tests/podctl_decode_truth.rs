//! `podctl decode`'s numbers against independent readings of the same captures: the JSON writer
//! must print every value exactly (bit for bit once parsed back), not just valid JSON.
//!
//! - NovAtel: NovAtel's own ROS driver (`novatel_oem7_driver_*.bag.decoded.jsonl`, the messages
//!   it published for the matching `.gps`). Every log podctl decodes is matched on message id,
//!   GPS week and milliseconds, and every non-integral number of the driver's message must be
//!   one of podctl's values for that log, bit-identical as f64 (or, where the driver's value
//!   is an f32 widened to f64, bit-identical as that f32).
//! - NMEA: the sentences themselves, read by a small Python reader (stdlib only: split at the
//!   commas, checksum checked, `float()`), for GGA and RMC of clean gpsd captures. Fields podctl
//!   passes through (HDOP, altitudes, course, magnetic variation, DGPS age, satellite count, fix
//!   quality) must be bit-identical to Python's `float()`/`int()` of the field; latitude and
//!   longitude (converted from ddmm.mmmm) and speed (knots → m/s) within 2 ulp of Python's
//!   `deg + min / 60` and `knots * 1852 / 3600`, which round differently.
#![allow(clippy::unwrap_used)]

use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Stdio};

use podd_testkit::testdata;
use serde_json::Value;

/// podctl's stdout for `args`, with its exit status checked.
fn podctl_decode(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .arg("decode")
        .args(args)
        .output()
        .expect("run podctl");
    assert!(
        out.status.success(),
        "podctl decode {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

/// Every number under `v` (arrays and objects walked), skipping the keys in `skip` at the top.
fn numbers(v: &Value, skip: &[&str], out: &mut Vec<f64>) {
    match v {
        Value::Number(n) => out.extend(n.as_f64()),
        Value::Array(a) => a.iter().for_each(|x| numbers(x, &[], out)),
        Value::Object(m) => {
            for (k, x) in m {
                if !skip.contains(&k.as_str()) {
                    numbers(x, &[], out);
                }
            }
        }
        _ => {}
    }
}

/// Whether podctl printed `truth` among `mine`: the same f64, or the same f32 when `truth` is an
/// f32 widened (podctl prints an f32 field with f32's shortest digits).
fn printed(truth: f64, mine: &[f64]) -> bool {
    let is_f32 = f64::from(truth as f32).to_bits() == truth.to_bits();
    mine.iter().any(|&m| m.to_bits() == truth.to_bits() || (is_f32 && f64::from(m as f32) == truth))
}

#[test]
fn novatel_values_are_the_ros_drivers_bit_for_bit() {
    let dir = testdata().join("novatel");
    let mut truths: Vec<_> = std::fs::read_dir(&dir)
        .expect("testdata/novatel")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(".bag.decoded.jsonl"))
        .collect();
    truths.sort();
    assert!(truths.len() >= 6, "{} ROS truth files", truths.len());
    let (mut logs, mut floats, mut undecoded) = (0u64, 0u64, 0u64);
    let mut failures = Vec::new();
    for t in &truths {
        let name = t.file_name().unwrap().to_string_lossy();
        let gps = dir.join(name.replace(".bag.decoded.jsonl", ".gps"));
        let text = podctl_decode(&["--format", "novatel", gps.to_str().unwrap()]);
        // podctl's binary logs by (id, week, ms).
        let mut mine: HashMap<(u64, u64, u64), Vec<Value>> = HashMap::new();
        for l in text.lines() {
            let v: Value = serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"));
            if v["proto"] == "novatel" && v.get("format").is_none() && v.get("id").is_some() {
                let key = (
                    v["id"].as_u64().unwrap(),
                    v["week"].as_u64().unwrap(),
                    v["tow_ms"].as_u64().unwrap(),
                );
                mine.entry(key).or_default().push(v);
            }
        }
        for line in std::fs::read_to_string(t).unwrap().lines() {
            let ros: Value = serde_json::from_str(line).unwrap();
            let msg = &ros["msg"];
            let Some(h) = msg.get("nov_header") else { continue }; // /gps/fix, /odom …: derived
            let key = (
                h["message_id"].as_u64().unwrap(),
                h["gps_week_number"].as_u64().unwrap(),
                h["gps_week_milliseconds"].as_u64().unwrap(),
            );
            let ctx = format!("{name}: {} week {} ms {}", h["message_name"], key.1, key.2);
            let Some(cands) = mine.get(&key) else {
                failures.push(format!("{ctx}: podctl printed no log with this id and time"));
                continue;
            };
            if cands.iter().all(|c| c["decoded"] == false) {
                undecoded += 1; // podctl prints no body for this id (e.g. INSCONFIG)
                continue;
            }
            let mut truth = Vec::new();
            numbers(msg, &["header", "nov_header"], &mut truth);
            let mut values = Vec::new();
            for c in cands {
                numbers(c, &["id", "week", "tow_ms", "gps_ns", "sequence"], &mut values);
            }
            logs += 1;
            for x in truth.into_iter().filter(|x| x.fract() != 0.0) {
                floats += 1;
                if !printed(x, &values) {
                    failures.push(format!(
                        "{ctx}: the driver's {x:e} is not among podctl's {values:?}"
                    ));
                }
            }
        }
    }
    eprintln!("{logs} logs, {floats} values compared, {undecoded} logs podctl does not decode");
    assert!(failures.is_empty(), "{} mismatches:\n{}", failures.len(), failures.join("\n"));
    // The six captures: 766 CORRIMU, 29 INSSTDEV, 10 INSPVA, 6 TIME … logs with their floats.
    assert!(
        logs > 800 && floats > 5000,
        "{logs} logs, {floats} values compared, {undecoded} undecoded"
    );
}

/// The Python reader of the NMEA check: podctl's lines (GGA and RMC only) on stdin, the capture
/// as argv[1]; prints `OK n` or the first mismatches.
const NMEA_READER: &str = r##"
import json, struct, sys
ULP2 = lambda a, b: abs(a - b) <= 2 * abs(b) * 2.0**-52
def sentences(path):
    for raw in open(path, "rb").read().split(b"\n"):
        s = raw.strip(b"\r").decode("ascii", "replace")
        if not s.startswith("$") or "*" not in s or s.startswith("#"):
            continue
        body, _, cs = s[1:].partition("*")
        x = 0
        for c in body.encode():
            x ^= c
        if len(cs) < 2 or cs[:2].upper() != "%02X" % x:
            continue
        f = body.split(",")
        if len(f[0]) == 5 and f[0][2:] in ("GGA", "RMC"):
            yield f
def latlon(v, h, w):
    if not v:
        return None
    d = float(v[:w]) + float(v[w:]) / 60
    return -d if h in "SW" else d
bad, n = [], 0
mine = [json.loads(l) for l in sys.stdin if '"type":"GGA"' in l or '"type":"RMC"' in l]
mine = [m for m in mine if m["proto"] == "nmea"]
truth = list(sentences(sys.argv[1]))
if len(mine) != len(truth):
    print("COUNT podctl %d python %d" % (len(mine), len(truth))); sys.exit(1)
for m, f in zip(mine, truth):
    t = f[0][2:]
    if m["type"] != t or m["talker"] != f[0][:2]:
        bad.append("order %s %s" % (m["type"], f[0])); break
    def same(key, want):
        global n
        got = m.get(key)
        n += 1
        if want is None:
            ok = got is None
        elif isinstance(want, int):
            ok = got == want and type(got) is int
        else:
            ok = got is not None and struct.pack("<d", got) == struct.pack("<d", want)
        if not ok:
            bad.append("%s %s: podctl %r, python %r (%s)" % (t, key, got, want, ",".join(f)))
    def near(key, want):
        global n
        got = m.get(key)
        n += 1
        if (want is None) != (got is None) or (want is not None and not ULP2(got, want)):
            bad.append("%s %s: podctl %r, python %r (%s)" % (t, key, got, want, ",".join(f)))
    num = lambda s: float(s) if s else None
    if t == "GGA":
        near("lat_deg", latlon(f[2], f[3], 2)); near("lon_deg", latlon(f[4], f[5], 3))
        same("fix_quality", int(f[6]) if f[6] else None)
        same("num_sats", int(f[7]) if f[7] else None)
        same("hdop", num(f[8])); same("alt_msl_m", num(f[9])); same("geoid_sep_m", num(f[11]))
        if len(f) > 13:
            same("dgps_age_s", num(f[13]))
    else:
        if f[2] in "AV" and f[2]:
            near("lat_deg", latlon(f[3], f[4], 2)); near("lon_deg", latlon(f[5], f[6], 3))
            kn = num(f[7])
            near("speed_mps", kn * 1852 / 3600 if kn is not None else None)
            same("course_deg", num(f[8]))
            if f[10]:
                mv = float(f[10])
                same("magvar_deg", -mv if f[11] == "W" else mv)
if bad:
    print("\n".join(bad[:20])); sys.exit(1)
print("OK %d" % n)
"##;

#[test]
fn nmea_values_are_the_sentences_fields() {
    let mut checked = 0u64;
    for capture in [
        "gpsd_nmea-rtk.log",
        "gpsd_ublox-zed-f9p-nmea.log",
        "gpsd_quectel-l76k-nmea.log",
        "gpsd_hemi.log",
        "gpsd_furuno_gl_ga.log",
    ] {
        let path = testdata().join("nmea").join(capture);
        assert!(Path::new(&path).is_file(), "{} missing", path.display());
        // Two-digit years as sent: the date is not compared, and the output must not depend on
        // the host clock here.
        let text = podctl_decode(&["--format", "nmea", path.to_str().unwrap()]);
        let mut py = Command::new("python3")
            .args(["-c", NMEA_READER, path.to_str().unwrap()])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("python3");
        std::io::Write::write_all(&mut py.stdin.take().unwrap(), text.as_bytes()).unwrap();
        let verdict = py.wait_with_output().unwrap();
        let verdict = String::from_utf8_lossy(&verdict.stdout);
        assert!(verdict.starts_with("OK "), "{capture}:\n{verdict}");
        checked += verdict.trim()["OK ".len()..].parse::<u64>().unwrap();
    }
    eprintln!("{checked} NMEA values compared");
    assert!(checked > 3000, "{checked} values compared");
}

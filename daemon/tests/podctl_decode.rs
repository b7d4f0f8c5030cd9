//! `podctl decode` on every real capture in `../shared/testdata/`: never panics, prints one JSON
//! object per line with the fixed keys and no key twice (checked by Python's `json` with a
//! hook that rejects duplicates), and ends with a summary whose counts agree with the lines
//! printed; exits 0 when it found messages, and otherwise warns naming the formats tried and
//! exits non-zero. A missing file is a clear error with a non-zero exit.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use podd_testkit::testdata;
use serde_json::Value;

fn all_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).expect("testdata folder").flatten().collect();
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if p.is_dir() {
            all_files(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn decode(args: &[&str]) -> (i32, Vec<Value>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .arg("decode")
        .args(args)
        .output()
        .expect("run podctl");
    let stdout = String::from_utf8(out.stdout).expect("utf-8 output");
    let lines = stdout
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    (out.status.code().unwrap_or(-1), lines, String::from_utf8_lossy(&out.stderr).into_owned())
}

fn has(v: &Value, keys: &[&str]) {
    for k in keys {
        assert!(v.get(*k).is_some(), "missing key {k} in {v}");
    }
}

#[test]
fn every_capture_decodes_with_the_schema() {
    let mut files = Vec::new();
    all_files(&testdata(), &mut files);
    assert!(files.len() > 50, "testdata looks incomplete: {} files", files.len());
    let mut novatel_frames = 0;
    let mut nmea_sentences = 0;
    for f in &files {
        let (code, lines, stderr) = decode(&[f.to_str().unwrap()]);
        let summary = lines.last().unwrap_or_else(|| panic!("{}: no output", f.display()));
        assert_eq!(summary["proto"], "summary", "{}", f.display());
        assert!(!stderr.contains("panicked"), "{}: {stderr}", f.display());
        if summary["frames"] == 0 {
            assert_eq!(code, 1, "{}: nothing decoded, exit {code}", f.display());
            assert!(
                stderr.contains("no message found") && stderr.contains("auto-detection"),
                "{}: {stderr}",
                f.display()
            );
            continue;
        }
        assert_eq!(code, 0, "{}: exit {code}, stderr {stderr}", f.display());
        has(summary, &["frames", "crc_errors", "bytes_skipped", "unknown", "types"]);
        let mut counted = 0u64;
        for v in &lines[..lines.len() - 1] {
            match v["proto"].as_str().unwrap_or_else(|| panic!("no proto: {v}")) {
                "novatel" => {
                    has(v, &["msg", "week", "tow_ms"]);
                    counted += 1;
                    novatel_frames += 1;
                    match v["msg"].as_str().unwrap() {
                        "INSPVA" | "INSPVAS" | "INSPVAX" | "MARK1PVA" | "MARK2PVA"
                            if v.get("format").is_none() =>
                        {
                            has(
                                v,
                                &[
                                    "id",
                                    "lat_deg",
                                    "lon_deg",
                                    "height_m",
                                    "north_vel_mps",
                                    "east_vel_mps",
                                    "up_vel_mps",
                                    "roll_deg",
                                    "pitch_deg",
                                    "azimuth_deg",
                                    "ins_status",
                                ],
                            )
                        }
                        "BESTPOS" if v.get("format").is_none() => has(
                            v,
                            &[
                                "id",
                                "lat_deg",
                                "lon_deg",
                                "height_m",
                                "undulation_m",
                                "sol_status",
                                "pos_type",
                                "lat_sigma_m",
                                "lon_sigma_m",
                                "height_sigma_m",
                            ],
                        ),
                        "TIME" if v.get("format").is_none() => {
                            has(v, &["utc_offset_s", "clock_status"])
                        }
                        _ => {}
                    }
                    if v["msg"] == "INSPVAX" && v.get("format").is_none() {
                        has(
                            v,
                            &["undulation_m", "lat_sigma_m", "roll_sigma_deg", "azimuth_sigma_deg"],
                        );
                    }
                }
                "nmea" => {
                    if v.get("error").is_none() {
                        has(v, &["talker", "type"]);
                    }
                    counted += 1;
                    nmea_sentences += 1;
                }
                "can" => {
                    has(v, &["id", "data", "kind"]);
                    counted += 1;
                }
                "text" => has(v, &["text"]),
                // testdata/klv/: MISB KLV packets (auto-detected by their key).
                "klv" => {
                    has(v, &["set", "len"]);
                    counted += 1;
                }
                other => panic!("{}: unexpected proto {other}", f.display()),
            }
        }
        assert_eq!(
            summary["frames"].as_u64().unwrap(),
            counted,
            "{}: summary frames vs lines",
            f.display()
        );
    }
    // The captures hold thousands of each; a decoder that found none would be broken.
    assert!(novatel_frames > 10_000, "{novatel_frames} NovAtel frames");
    assert!(nmea_sentences > 5_000, "{nmea_sentences} NMEA sentences");
}

/// Python's `json.loads` with an `object_pairs_hook` that raises on a repeated key (a
/// last-key-wins reader would silently lose the first value): reads JSON lines on stdin,
/// prints `OK <lines>` or the first offending line.
const STRICT_JSON: &str = r#"
import json, sys
def once(pairs):
    keys = [k for k, _ in pairs]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError("duplicate key(s) %s" % dup)
    return dict(pairs)
n = 0
for line in sys.stdin:
    try:
        json.loads(line, object_pairs_hook=once)
    except ValueError as e:
        print("DUP %s: %s" % (e, line.strip()[:400]))
        sys.exit(1)
    n += 1
print("OK %d" % n)
"#;

#[test]
fn no_capture_decodes_to_a_line_with_a_key_twice() {
    let mut files = Vec::new();
    all_files(&testdata(), &mut files);
    let (mut lines, mut emcy, mut short) = (0u64, 0, 0);
    for f in &files {
        let out = Command::new(env!("CARGO_BIN_EXE_podctl"))
            .arg("decode")
            .arg(f)
            .output()
            .expect("run podctl");
        let text = String::from_utf8(out.stdout).unwrap();
        emcy += text.lines().filter(|l| l.contains(r#""kind":"emcy""#)).count();
        short += text.lines().filter(|l| l.contains(r#""header":"short""#)).count();
        let mut py = Command::new("python3")
            .args(["-c", STRICT_JSON])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("python3");
        std::io::Write::write_all(&mut py.stdin.take().unwrap(), text.as_bytes()).unwrap();
        let verdict = py.wait_with_output().unwrap();
        let verdict = String::from_utf8_lossy(&verdict.stdout);
        assert!(verdict.starts_with("OK "), "{}: {verdict}", f.display());
        lines += verdict.trim()["OK ".len()..].parse::<u64>().unwrap();
    }
    // The captures that had the duplicates: short-header NovAtel logs (their body's `week`)
    // and CANopen EMCY frames (their manufacturer bytes `data` beside the frame's).
    assert!(short > 1000 && emcy > 0, "{short} short-header logs, {emcy} EMCY frames");
    assert!(lines > 30_000, "{lines} lines checked");
}

#[test]
fn emcy_keeps_the_frame_and_its_manufacturer_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("emcy.log");
    // CiA 301 EMCY from node 1: error code 0x5000, register 0x01, manufacturer bytes 2F14000000.
    std::fs::write(
        &p,
        "(0.000100) can0 081#0050012F14000000\n(0.000200) can0 081#0050012F14000001\n",
    )
    .unwrap();
    let (code, lines, stderr) = decode(&[p.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(lines[0]["kind"], "emcy");
    assert_eq!(lines[0]["data"], "0050012F14000000");
    assert_eq!(lines[0]["emcy_data"], "2F14000000");
    assert_eq!(lines[0]["error_code"], 0x5000);
    assert_eq!(lines[1]["emcy_data"], "2F14000001");
}

#[test]
fn input_without_a_message_warns_and_fails() {
    // A NovAtel OEM3 binary log (sync AA 44 11, a format podd does not decode), and garbage.
    let oem3 = testdata().join("novatel/rtklib_oem3_20090410.gps");
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.bin");
    let bytes: Vec<u8> = (0..5000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
    std::fs::write(&junk, &bytes).unwrap();
    let empty = dir.path().join("empty");
    std::fs::write(&empty, b"").unwrap();
    for (f, extra) in [(&oem3, None), (&junk, None), (&empty, None), (&oem3, Some("novatel"))] {
        let mut args = vec![];
        if let Some(fmt) = extra {
            args.extend(["--format", fmt]);
        }
        args.push(f.to_str().unwrap());
        let (code, lines, stderr) = decode(&args);
        assert_eq!(code, 1, "{}: exit {code}", f.display());
        // The summary still comes, then the warning.
        assert_eq!(lines.last().unwrap()["frames"], 0);
        assert!(stderr.contains("no message found"), "{stderr}");
        assert!(stderr.contains(f.file_name().unwrap().to_str().unwrap()), "{stderr}");
        match extra {
            None => assert!(stderr.contains("candump") && stderr.contains("NovAtel"), "{stderr}"),
            Some(fmt) => assert!(stderr.contains(&format!("format {fmt}")), "{stderr}"),
        }
    }
}

#[test]
fn nmea_keys_and_values_from_a_known_sentence() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("one.nmea");
    // GGA from the NMEA 0183 examples; checksum computed over the content.
    let body = "GPGGA,123519.000,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,";
    let cs = body.bytes().fold(0u8, |a, b| a ^ b);
    std::fs::write(&p, format!("${body}*{cs:02X}\r\n")).unwrap();
    let (code, lines, _) = decode(&["--format", "nmea", p.to_str().unwrap()]);
    assert_eq!(code, 0);
    let g = &lines[0];
    assert_eq!(g["talker"], "GP");
    assert_eq!(g["type"], "GGA");
    assert_eq!(g["utc_time"], "12:35:19.000");
    assert!((g["lat_deg"].as_f64().unwrap() - (48.0 + 7.038 / 60.0)).abs() < 1e-12);
    assert!((g["lon_deg"].as_f64().unwrap() - (11.0 + 31.0 / 60.0)).abs() < 1e-12);
    assert_eq!(g["alt_msl_m"], 545.4);
    assert_eq!(g["geoid_sep_m"], 46.9);
    assert_eq!(g["fix_quality"], 1);
    assert_eq!(g["num_sats"], 8);
    assert_eq!(g["hdop"], 0.9);
}

#[test]
fn corrupt_input_is_counted_and_missing_file_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("junk.bin");
    let mut junk: Vec<u8> =
        (0..5000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
    junk.extend_from_slice(b"$GPGGA,1*00\r\n"); // bad checksum
    std::fs::write(&p, &junk).unwrap();
    let (code, lines, _) = decode(&[p.to_str().unwrap()]);
    // One sentence framed (its checksum fails): a message was found, so exit 0.
    let s = lines.last().unwrap();
    assert_eq!(code, i32::from(s["frames"] == 0), "{s}");
    assert!(s["bytes_skipped"].as_u64().unwrap() > 4000, "{s}");
    let (code, lines, stderr) = decode(&[dir.path().join("nope.gps").to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(lines.is_empty());
    assert!(stderr.contains("nope.gps"), "{stderr}");
}

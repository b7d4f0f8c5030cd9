//! `podd --config` against podsim's live tower-crane rig (see `runtime_common`) with gpsd's own
//! clients, as a user runs them:
//!
//! * `gpsmon HOST:PORT:GNSS` (curses, under a pty rendered by pyte through `pty_screen.py`):
//!   the NMEA monitor shows the receiver's fix (latitude, longitude, altitude) and satellites,
//!   not only VERSION; `gpsmon -n HOST:PORT:POS` shows the POS's pseudo-NMEA fix.
//! * `cgps` (curses, under a pty): Seen/Used non-zero and the rig's position.
//! * `gpspipe -r`: real NMEA with valid checksums from both devices — the GNSS receiver's own
//!   sentences (GN GGA/RMC/GSA, GP/GA GSV) and pseudo-NMEA made from the POS solution (GP GGA,
//!   RMC, ZDA, GST) — which gpsdecode (gpsd's decoder, an independent reader) turns into TPVs at
//!   the rig and a SKY.
//! * The JSON stream: SKY from GSV/GSA (nSat, uSat, satellites with PRN/el/az/ss/used, DOPs),
//!   TPV altMSL/geoidSep/altHAE from GGA, the POS TPV with the GNSS receiver's geoid separation.
//!
//! Needs gpsd-clients, gpsd-tools and pyte (`.ci/run`); fails without them.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::path::Path;
use std::process::Command;

use runtime_common::*;
use serde_json::Value;

/// The rig: near 30.5283° N 114.3572° E (podsim's tower-crane site).
const LAT: f64 = 30.5283;
const LON: f64 = 114.3572;

fn screen(cols: u32, rows: u32, max_s: u32, patterns: &[&str], cmd: &[&str]) -> (bool, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/pty_screen.py");
    let mut c = Command::new("python3");
    c.arg(script).args([cols.to_string(), rows.to_string(), max_s.to_string()]);
    c.args(patterns).arg("--").args(cmd);
    let out = c.output().unwrap_or_else(|e| panic!("python3 pty_screen.py: {e}"));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    eprintln!("--- screen of {cmd:?} (exit {:?}) ---\n{text}\n---", out.status.code());
    if !out.stderr.is_empty() {
        eprintln!("stderr: {}", String::from_utf8_lossy(&out.stderr));
    }
    (out.status.code() == Some(0), text)
}

/// XOR checksum of an NMEA line (`$…*hh`), computed here, independently of podd's encoder.
fn checksum_ok(line: &str) -> bool {
    let Some(body) = line.strip_prefix('$') else { return false };
    let Some((content, sum)) = body.rsplit_once('*') else { return false };
    let x = content.bytes().fold(0u8, |a, b| a ^ b);
    u8::from_str_radix(sum, 16).ok() == Some(x) && sum.len() == 2
}

fn run(cmd: &mut Command, stdin: Option<&str>) -> String {
    use std::io::Write;
    let mut child = cmd
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e} (install gpsd-clients, gpsd-tools)"));
    if let Some(s) = stdin {
        child.stdin.take().unwrap().write_all(s.as_bytes()).unwrap();
    }
    drop(child.stdin.take());
    let out = child.wait_with_output().unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn near_rig(v: &Value) -> bool {
    v["lat"].as_f64().is_some_and(|x| (x - LAT).abs() < 0.01)
        && v["lon"].as_f64().is_some_and(|x| (x - LON).abs() < 0.01)
}

#[test]
fn gpsd_clients_against_podd_and_podsim() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    let _sim = start_podsim(d, 90.0);
    let podd = start_podd(d, &cfg, &[]);
    let gnss = d.join("gnss").display().to_string();
    let pos = d.join("pos").display().to_string();
    let server = format!("127.0.0.1:{port}");

    // JSON: `?WATCH={"json":true}` without "enable" starts the stream (gpsd's default).
    let mut c = Client::connect(port);
    assert_eq!(c.next()["class"], "VERSION");
    c.send(r#"?WATCH={"json":true}"#);
    assert_eq!(c.next()["class"], "DEVICES");
    let w = c.next();
    assert_eq!((w["class"].as_str(), w["enable"].as_bool()), (Some("WATCH"), Some(true)), "{w}");
    // podsim's GNSS sends one fix a second; a burst ends within the second.
    let sky = c.until("SKY", 2000);
    eprintln!("SKY: {sky}");
    assert_eq!(sky["device"], gnss.as_str());
    let sats = sky["satellites"].as_array().unwrap();
    let (n_sat, u_sat) = (sky["nSat"].as_u64().unwrap(), sky["uSat"].as_u64().unwrap());
    assert_eq!(n_sat as usize, sats.len());
    assert!(n_sat >= 8 && u_sat >= 4 && u_sat <= n_sat, "{sky}");
    assert_eq!(u_sat as usize, sats.iter().filter(|s| s["used"] == true).count());
    for s in sats {
        let (el, az, ss) = (s["el"].as_f64().unwrap(), s["az"].as_f64().unwrap(), s["ss"].as_f64());
        assert!((5.0..=90.0).contains(&el) && (0.0..360.0).contains(&az) && ss.is_some(), "{s}");
        assert!(s["PRN"].as_u64().unwrap() > 0);
    }
    // GPS (PRN 1–32) and Galileo (gpsd's 301–336) both in view.
    assert!(sats.iter().any(|s| s["PRN"].as_u64() < Some(33)), "{sky}");
    assert!(sats.iter().any(|s| s["PRN"].as_u64() > Some(300)), "{sky}");
    for k in ["hdop", "vdop", "pdop"] {
        let x = sky[k].as_f64().unwrap_or(0.0);
        assert!(x > 0.3 && x < 10.0, "{k} {sky}");
    }
    // The GNSS TPV: altMSL + geoidSep = altHAE (GGA's two heights).
    let mut gnss_tpv = None;
    let mut pos_tpv = None;
    for _ in 0..4000 {
        let v = c.next();
        if v["class"] == "TPV" && v["mode"] == 3 {
            if v["device"] == gnss.as_str() {
                gnss_tpv = Some(v);
            } else if v["device"] == pos.as_str() && v["geoidSep"].is_f64() {
                pos_tpv = Some(v);
            }
        }
        if gnss_tpv.is_some() && pos_tpv.is_some() {
            break;
        }
    }
    let (g, p) = (gnss_tpv.expect("GNSS TPV"), pos_tpv.expect("POS TPV with geoidSep"));
    eprintln!("GNSS TPV: {g}\nPOS TPV: {p}");
    for v in [&g, &p] {
        assert!(near_rig(v), "{v}");
        let (msl, sep, hae) =
            (v["altMSL"].as_f64().unwrap(), v["geoidSep"].as_f64().unwrap(), v["altHAE"].as_f64());
        assert!((msl + sep - hae.unwrap()).abs() < 1e-6, "{v}");
        assert!(v["time"].as_str().unwrap().ends_with('Z'));
    }
    // The POS's geoid separation is the GNSS receiver's (same pod); heights agree to the
    // antenna lever arm (0.35 m) and the receivers' errors (well under 2 m).
    assert_eq!(g["geoidSep"], p["geoidSep"]);
    assert!((g["altHAE"].as_f64().unwrap() - p["altHAE"].as_f64().unwrap()).abs() < 2.0);
    // ?POLL carries the latest SKY.
    c.send("?POLL;");
    let poll = c.until("POLL", 4000);
    assert!(poll["sky"].as_array().is_some_and(|s| !s.is_empty()), "{poll}");
    drop(c);

    // gpspipe -r: NMEA from the GNSS (talker GN/GP/GA) and pseudo-NMEA from the POS (GP).
    let raw =
        run(Command::new("timeout").args(["30", "gpspipe", "-r", "-n", "400", &server]), None);
    let nmea: Vec<&str> = raw.lines().filter(|l| l.starts_with('$')).collect();
    eprintln!(
        "gpspipe -r: {} lines, {} NMEA; first NMEA:\n{}",
        raw.lines().count(),
        nmea.len(),
        nmea.iter().take(16).copied().collect::<Vec<_>>().join("\n")
    );
    assert!(nmea.len() > 100, "{raw}");
    let bad: Vec<_> = nmea.iter().filter(|l| !checksum_ok(l)).collect();
    assert!(bad.is_empty(), "bad checksums: {bad:?}");
    let has = |p: &str| nmea.iter().any(|l| l.starts_with(p));
    for p in ["$GNGGA,", "$GNRMC,", "$GNGSA,", "$GPGSV,", "$GAGSV,", "$GNGST,", "$GNZDA,"] {
        assert!(has(p), "no {p} from the GNSS receiver");
    }
    for p in ["$GPGGA,", "$GPRMC,", "$GPZDA,"] {
        assert!(has(p), "no {p} pseudo-NMEA from the POS");
    }
    // gpsdecode reads them as gpsd would: TPVs at the rig from both, a SKY from the GSVs.
    let text = nmea.iter().map(|l| format!("{l}\r\n")).collect::<String>();
    let decoded = run(Command::new("timeout").args(["20", "gpsdecode"]), Some(&text));
    let objs: Vec<Value> = decoded.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    eprintln!("gpsdecode: {} objects", objs.len());
    assert!(objs.iter().any(|v| v["class"] == "TPV" && near_rig(v)), "{decoded}");
    assert!(
        objs.iter().any(|v| v["class"] == "SKY" && v["satellites"].as_array().is_some()),
        "{decoded}"
    );

    // gpsmon on the GNSS receiver (raw = 2: its NMEA as received): fix fields, not only VERSION.
    let (ok, text) = screen(
        120,
        40,
        40,
        // gpsmon prints degrees and minutes: 30.5283° = 30 31.7'.
        &[r"Lat: 30 31\.", r"Lon: 114 21\.", r"GGA", r"GSV"],
        &["gpsmon", &format!("{server}:{gnss}")],
    );
    assert!(ok, "gpsmon (GNSS) shows no fix:\n{text}");
    // gpsmon -n on the POS (pseudo-NMEA made from the INS solution).
    let (ok, text) = screen(
        120,
        40,
        40,
        &[r"Lat: 30 31\.", r"Lon: 114 21\."],
        &["gpsmon", "-n", &format!("{server}:{pos}")],
    );
    assert!(ok, "gpsmon -n (POS) shows no fix:\n{text}");

    // cgps on the GNSS receiver: Seen/Used and the position.
    let (ok, text) = screen(
        100,
        40,
        40,
        &[r"Seen\W+[1-9]", r"Used\W+[1-9]", r"30\.52", r"114\.35"],
        &["cgps", &format!("{server}:{gnss}")],
    );
    assert!(ok, "cgps:\n{text}");
    // And on every device at once (the POS TPVs at 10 Hz, the GNSS SKY at 1 Hz).
    let (ok, text) =
        screen(100, 40, 40, &[r"Seen\W+[1-9]", r"Used\W+[1-9]", r"30\.52"], &["cgps", &server]);
    assert!(ok, "cgps (all devices):\n{text}");
    drop(podd);
}

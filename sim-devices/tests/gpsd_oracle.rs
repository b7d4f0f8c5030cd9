//! podsim's NMEA stream read by gpsd's own decoder (`gpsdecode`, from Debian's gpsd-clients, which
//! `.ci/run` installs): every fix comes back with podsim's position, altitude, geoid separation
//! and UTC time, and an outage is seen as no fix. The test fails if `gpsdecode` is missing.
#![allow(clippy::unwrap_used)]

mod common;

use std::io::Write;
use std::process::{Command, Stdio};

use common::Csv;
use podsim::scenario::{FaultKind, FaultSpec};
use podsim::world::World;

#[test]
fn gpsd_decodes_the_emitted_nmea() {
    let mut s = common::builtin("tower-crane");
    s.faults = vec![FaultSpec::new(FaultKind::GnssOutage, 5.0, 2.0)];
    let tmp = tempfile::tempdir().unwrap();
    let w = World::new(s);
    let leap = w.scenario.leap_seconds;
    podsim::emit::emit(w, 10_000_000_000, tmp.path()).unwrap();
    let nmea = std::fs::read(tmp.path().join("gnss.nmea")).unwrap();
    let mut child = Command::new("gpsdecode")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("gpsdecode (Debian package gpsd-clients) must be installed");
    child.stdin.take().unwrap().write_all(&nmea).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let fixes = Csv::read(&tmp.path().join("gnss.fixes.csv"));
    let mut matched = 0;
    let mut no_fix = 0;
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if v["class"] != "TPV" {
            continue;
        }
        // gpsd's UTC time → GPS ns.
        let t = v["time"].as_str().unwrap().trim_end_matches('Z');
        let (whole, frac) = t.split_once('.').unwrap_or((t, "0"));
        let gps = podsim::gps_time::parse_utc_to_gps_ns(whole, leap).unwrap()
            + frac.parse::<i64>().unwrap() * 10i64.pow(9 - frac.len() as u32);
        let row = fixes
            .rows
            .iter()
            .find(|r| fixes.i64(r, "epoch_gps_ns") == gps)
            .expect("TPV time is a fix epoch");
        if fixes.str(row, "valid") == "0" {
            assert!(v["mode"].as_i64().unwrap_or(0) <= 1, "outage: {line}");
            no_fix += 1;
            continue;
        }
        if v["mode"].as_i64() != Some(3) {
            continue;
        }
        // NMEA carries 1e-7 arc-minutes and 1 mm; gpsd prints 1e-9 degrees and 0.1 mm.
        assert!((v["lat"].as_f64().unwrap() - fixes.f64(row, "lat_deg")).abs() < 1e-8, "{line}");
        assert!((v["lon"].as_f64().unwrap() - fixes.f64(row, "lon_deg")).abs() < 1e-8, "{line}");
        assert!((v["altHAE"].as_f64().unwrap() - fixes.f64(row, "h_m")).abs() < 2e-3, "{line}");
        assert_eq!(v["geoidSep"].as_f64(), Some(-12.5));
        matched += 1;
    }
    assert!(matched >= 6, "{matched} fixes matched");
    assert!(no_fix >= 1, "the outage is visible to gpsd");
}

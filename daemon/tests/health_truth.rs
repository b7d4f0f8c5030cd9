//! HEALTH tells the truth (issue 17 "HEALTH must tell the truth", issue 12 "in HEALTH"): a device
//! is ok only while it delivers valid, useful messages, and the gimbal bus only while each of its
//! encoders does. `podd --config` runs against podsim's live tower-crane rig with the azimuth
//! encoder (node 17) silent from 8 s to 13 s of the run:
//!
//! * before the fault every device of every HEALTH report is ok (the 1 Hz GNSS included: no
//!   flapping), with a useful-message rate;
//! * during it `can` is reported DOWN with the reason "azimuth encoder silent for … s", although
//!   the bus still carries the elevation encoder and the trigger board;
//! * after it `can` is ok again.
//!
//! Time bounds: HEALTH comes once a second and an encoder is called silent after 1 s without a
//! position (it answers every 5 ms SYNC), so a 5 s silence gives ≥ 3 DOWN reports; the test
//! orders reports (ok before, DOWN during, ok after) instead of timing them, so a loaded machine
//! that delays podsim or podd shifts them but does not fail it.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::time::{Duration, Instant};

use podsim::scenario::{FaultKind, FaultSpec, Scenario};
use runtime_common::*;

fn device<'a>(h: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    h["devices"]
        .as_array()
        .and_then(|d| d.iter().find(|d| d["name"] == name))
        .unwrap_or_else(|| panic!("no device {name} in {h}"))
}

#[test]
fn a_silent_encoder_takes_the_bus_down_by_name_and_healthy_devices_never_flap() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    let mut s = Scenario::load("tower-crane").unwrap();
    s.faults =
        vec![FaultSpec { node_id: Some(17), ..FaultSpec::new(FaultKind::EncoderSilent, 8.0, 5.0) }];
    let t0 = Instant::now();
    let _sim = start_podsim_scenario(d, s, 22.0);
    let podd = start_podd(d, &cfg, &[]);
    let mut c = Client::connect(port);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);
    let mut reports = Vec::new();
    while t0.elapsed() < Duration::from_secs(20) {
        let v = c.next();
        if v["class"] == "HEALTH" {
            reports.push((t0.elapsed().as_secs_f64(), v));
        }
    }
    for (t, h) in &reports {
        eprintln!("{t:5.1} s: {}", h["status"]);
    }
    let can_down = |h: &serde_json::Value| device(h, "can")["ok"] == false;
    let first_down = reports
        .iter()
        .position(|(_, h)| can_down(h))
        .unwrap_or_else(|| panic!("can never DOWN; log:\n{}", podd.log_text()));
    let last_down = reports.iter().rposition(|(_, h)| can_down(h)).unwrap();
    // During: the reason names the silent part.
    for (t, h) in &reports[first_down..=last_down] {
        let why = device(h, "can")["reason"].as_str().unwrap_or_default().to_string();
        assert!(why.starts_with("azimuth encoder silent"), "{t:.1} s: reason {why:?} in {h}");
    }
    assert!(
        last_down - first_down + 1 >= 3,
        "a 5 s silence: only {} DOWN reports",
        last_down - first_down + 1
    );
    // Before: every device ok in every report once all had delivered (the first 3 s are
    // start-up: devices open and the first 1 Hz GNSS fix arrives).
    let before: Vec<_> = reports[..first_down].iter().filter(|(t, _)| *t > 3.0).collect();
    assert!(before.len() >= 3, "only {} reports before the fault", before.len());
    for (t, h) in before {
        for dev in h["devices"].as_array().unwrap() {
            assert_eq!(dev["ok"], true, "{t:.1} s: {dev} not ok before the fault: {h}");
            // (A 1 Hz receiver's sentences come in one burst a second, so a one-second window
            // may hold none or two of them: only the ≥ 200 Hz streams have a rate every time.)
            if dev["name"] != "gnss" {
                assert!(dev["rate_hz"].as_f64().unwrap() > 0.0, "{t:.1} s: {dev}");
            }
        }
    }
    // After: the bus is ok again.
    assert!(
        reports[last_down + 1..].iter().any(|(_, h)| device(h, "can")["ok"] == true),
        "can not ok again after the silence"
    );
}

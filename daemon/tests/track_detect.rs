//! The ship tracker in the running daemon, on podsim's tower-crane rig (see `runtime_common`):
//! `?DETECT` on the socket and detections over `[inputs.detections] udp` become `TRACK`s for
//! a watcher and for `podctl watch --class TRACK`; bad detections (pixel off the image, unknown
//! frame, σ ≤ 0, bad JSON) get an `ERROR`; the recording has `/detect` and `/track`, and replay
//! rebuilds `/track` byte for byte from `/detect`. (The tracker's accuracy against truth is
//! `podd_core::track`'s tests; here the detections are one fixed pixel, a point that moves on
//! the ground as the crane's camera moves.)
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use runtime_common::*;

#[test]
fn detections_on_the_socket_and_over_udp_become_tracks_that_replay_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let udp_port = {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap().port()
    };
    let cfg = write_config(d, port, |t| {
        format!(
            "{t}\n[inputs.detections]\nudp = \"127.0.0.1:{udp_port}\"\n\n[track]\nconfirm_m = 3\n\
             confirm_n = 5\ncoast_s = 5.0\n"
        )
    });
    let mut sim = start_podsim(d, 10.0);
    let mut podd = start_podd(d, &cfg, &[]);
    let mut c = Client::connect(port);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);
    // The first EO: find a pixel that locates (rays above the horizon do not).
    let t0 = Instant::now();
    let first = loop {
        let v = c.next();
        if v["class"] == "EO" {
            break v["frame"].as_u64().unwrap();
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "no EO; log:\n{}", podd.log_text());
    };
    let mut pixel = None;
    for (u, v) in [(959.5, 900.0), (959.5, 539.5), (640.0, 360.0), (100.0, 1070.0)] {
        c.send(&format!(r#"?LOCATE={{"frame":{first},"u":{u},"v":{v}}};"#));
        let m = (0..200)
            .map(|_| c.next())
            .find(|m| m["class"] == "TARGET" || m["class"] == "ERROR")
            .unwrap();
        if m["class"] == "TARGET" {
            pixel = Some((u, v));
            break;
        }
    }
    let (u, v) = pixel.expect("a pixel that locates");
    // podctl watch --class TRACK, started now, shows the first two.
    let watch = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["watch", "--class", "TRACK", "--count", "2", "--port", &port.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    // One detection per EO: 40 on the socket (the detector's id 7), then 40 over UDP (id 8:
    // the id switch must not split the track).
    let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
    let (mut sent, mut tracks, mut errors) = (0, Vec::new(), Vec::new());
    let t0 = Instant::now();
    while sent < 80 && t0.elapsed() < Duration::from_secs(30) {
        let m = c.next();
        match m["class"].as_str() {
            Some("EO") => {
                let frame = m["frame"].as_u64().unwrap();
                let det = |id: u32| {
                    format!(r#"{{"frame":{frame},"id":{id},"u":{u},"v":{v},"sigma_px":1.0}}"#)
                };
                if sent < 40 {
                    c.send(&format!("?DETECT={};", det(7)));
                } else {
                    udp.send_to(det(8).as_bytes(), ("127.0.0.1", udp_port)).unwrap();
                }
                sent += 1;
            }
            Some("TRACK") => tracks.push(m),
            Some("ERROR") => errors.push(m),
            _ => {}
        }
    }
    assert_eq!(sent, 80, "EOs stopped; log:\n{}", podd.log_text());
    let t1 = Instant::now();
    while t1.elapsed() < Duration::from_millis(500) {
        let m = c.next();
        if m["class"] == "TRACK" {
            tracks.push(m);
        }
    }
    assert!(errors.is_empty(), "{errors:?}");
    eprintln!("{} TRACKs; first {}; last {}", tracks.len(), tracks[0], tracks[tracks.len() - 1]);
    // Confirmed on the 3rd detection, then one a detection (coasting ones aside).
    assert!(tracks.len() >= 60, "{} TRACKs for 80 detections", tracks.len());
    let t = &tracks[tracks.len() - 1];
    for k in ["id", "lat", "lon", "altHAE", "course_deg", "speed_mps", "cov_pos_ne_m2", "age_s"] {
        assert!(!t[k].is_null(), "TRACK without {k}: {t}");
    }
    assert_eq!(t["det_id"], 8, "the UDP detections reached the tracker: {t}");
    assert!(tracks.iter().any(|t| t["det_id"] == 7));
    assert!(t["detections"].as_u64().unwrap() >= 20, "{t}");

    // Refused detections: ERROR, naming why.
    let frame = t["frame"].as_u64().unwrap();
    for (req, why) in [
        (format!(r#"?DETECT={{"frame":{frame},"u":5000,"v":5000,"sigma_px":1}};"#), "outside the"),
        (r#"?DETECT={"frame":99999999,"u":10,"v":10,"sigma_px":1};"#.to_string(), "no EO"),
        (format!(r#"?DETECT={{"frame":{frame},"u":{u},"v":{v},"sigma_px":0}};"#), "sigma_px"),
        (r#"?DETECT={"frame":1,"u":"x"};"#.to_string(), "Invalid DETECT"),
    ] {
        c.send(&req);
        let e = c.until("ERROR", 500);
        assert!(e["message"].as_str().unwrap().contains(why), "{req}: {e}");
    }

    let out = watch.wait_with_output().unwrap();
    let shown = String::from_utf8_lossy(&out.stdout);
    eprintln!("podctl watch --class TRACK:\n{shown}");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(shown.lines().filter(|l| l.starts_with("TRACK ")).count(), 2, "{shown}");
    assert!(shown.contains("cog") && shown.contains("sog") && shown.contains("kn"), "{shown}");

    sim.join();
    assert!(podd.terminate().success(), "{}", podd.log_text());
    let report = podd::record::replay::replay_recording(&d.join("recordings")).unwrap();
    eprintln!(
        "replay: {} detections, track {:?}, eo {:?}",
        report.detects, report.track, report.eo
    );
    assert!(report.detects >= 80, "{} /detect", report.detects);
    assert!(report.track.recorded >= 60, "{:?}", report.track);
    assert!(report.track.identical(), "{:?}", report.track);
    assert!(report.eo.identical(), "{:?}", report.eo);
}

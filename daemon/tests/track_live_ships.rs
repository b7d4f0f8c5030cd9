//! The ship tracker live, end to end: podsim's `ship-track` rig in real time (the helicopter
//! orbit at 600 m, three ships 2–5 km away, the video detector sending its noisy pixel
//! detections over UDP 60 ms after each exposure) and `podd --config
//! daemon/podsim-ship-track.example.toml` (its paths moved to a temp folder). Every `TRACK` a
//! watcher receives is scored against podsim's truth (`truth/ships.csv`) with the offline
//! evaluation's own rules (`podd_rig::tracks`: confirmed reports at least 5 s old, matched to
//! the nearest ship within 100 m).
//!
//! Bounds, and why:
//! - each ship followed by at most 2 tracks: the filter coasts through a 5 s detector silence
//!   and an id switch; a second track is allowed for a gap a loaded machine may add (EOs
//!   degraded, detections refused), more would be a tracker that loses its ships;
//! - no track that never came near a ship: false alarms are 0.2 per frame at random pixels, and
//!   the M-of-N confirmation needs 3 of 5 of them consistent (offline, 0 false tracks over
//!   3 × 130 s);
//! - track position RMSE ≤ 3 × the tracks' own predicted σ (one run is one draw of the POS
//!   error, correlated over 60–100 s, so its RMSE is not an average; 3σ is a bound an honest
//!   filter fails with probability ≈ 1 %; offline the RMSE is 0.6× the σ);
//! - speed RMSE ≤ 2 m/s, a quarter of the ships' 5–8 m/s: a course and speed a user can act on.
//!
//! The example configuration has `[outputs.klv] vmti = true` and records: the recording's
//! `/klv` packets carry the tracks as ST 0903 VMTI (ST 0601 tag 74) — every VTarget id a track
//! the watcher got a `TRACK` of — and `podd::record::replay` rebuilds `/eo`, `/track` and `/klv`
//! byte for byte (the VMTI from the replayed tracks, at the places the live loop took the
//! detections), as does `podctl export --format klv`'s source from `/eo` and `/detect`.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::net::UdpSocket;
use std::path::Path;
use std::time::{Duration, Instant};

use podd_core::track::TrackReport;
use runtime_common::*;

/// Real time the rig runs, s: 5 s to confirm and settle a track, then 30 s of scored reports,
/// including ship 2's turn from 40 s.
const RUN_S: f64 = 45.0;

#[test]
fn live_daemon_tracks_podsim_ships() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let det_port = {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap().port()
    };
    let det = format!("127.0.0.1:{det_port}");
    let cfg = write_example_config("podsim-ship-track.example.toml", d, port, |t| {
        assert!(t.contains("udp = \"127.0.0.1:5600\""), "no detections udp in the example");
        t.replace("udp = \"127.0.0.1:5600\"", &format!("udp = \"{det}\""))
    });
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/ship-track.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut s = podsim::scenario::Scenario::from_toml("ship-track.toml", &text).unwrap();
    s.detector.as_mut().expect("the scenario's [detector]").udp = Some(det.clone());
    let mut sim = start_podsim_scenario(d, s, RUN_S);
    let mut podd = start_podd(d, &cfg, &[]);
    let mut c = Client::connect(port);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);
    let mut reports: Vec<TrackReport> = Vec::new();
    let mut eos = 0usize;
    // A hang guard, not a bound on the result: the rig stops after RUN_S.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs_f64(RUN_S + 2.0) {
        let v = c.next();
        match v["class"].as_str() {
            Some("TRACK") => reports.push(serde_json::from_value(v).unwrap()),
            Some("EO") => eos += 1,
            _ => {}
        }
    }
    sim.join();
    let status = podd.terminate();
    assert!(status.success(), "podd: {status:?}\n{}", podd.log_text());
    let fig =
        podd_rig::tracks::score_track_reports(&reports, &sim.truth.join("ships.csv")).unwrap();
    eprintln!(
        "{eos} EOs, {} TRACK reports: {} tracks, {} scored; position RMSE {:.2} m (σ {:.2} m), \
         speed {:.2} m/s, course {:.1}°, NEES {:.2} (4 honest); tracks per ship {:?}, false {}",
        reports.len(),
        fig.tracks,
        fig.scored,
        fig.position_rmse_m,
        fig.position_sigma_m,
        fig.speed_rmse_mps,
        fig.course_rmse_deg,
        fig.nees_mean,
        fig.tracks_per_ship,
        fig.false_tracks
    );
    assert!(
        fig.scored >= 300,
        "only {} settled reports scored (30 s × 30 fps per ship)",
        fig.scored
    );
    assert!(!fig.tracks_per_ship.is_empty(), "no ship tracked");
    for (ship, n) in &fig.tracks_per_ship {
        assert!(*n <= 2, "ship {ship} split into {n} tracks");
    }
    assert_eq!(fig.false_tracks, 0, "tracks that never came within 100 m of a ship");
    assert!(
        fig.position_rmse_m <= 3.0 * fig.position_sigma_m,
        "track RMSE {:.2} m beyond 3 × its σ {:.2} m",
        fig.position_rmse_m,
        fig.position_sigma_m
    );
    assert!(fig.speed_rmse_mps <= 2.0, "speed RMSE {:.2} m/s", fig.speed_rmse_mps);

    // The VMTI on /klv, its replay and its export.
    let rec = d.join("recordings-ship-track");
    let report = podd::record::replay::replay_recording(&rec).unwrap();
    let klv = report.klv.clone().expect("a /klv channel");
    eprintln!("replay: eo {:?}, track {:?}, klv {klv:?}", report.eo, report.track);
    assert!(report.eo.identical(), "{:?}", report.eo);
    assert!(report.track.identical(), "{:?}", report.track);
    assert!(klv.identical() && klv.recorded > 0, "{klv:?}");
    let files = podd::record::reader::recording_files(&rec).unwrap();
    let recorded: Vec<Vec<u8>> = podd::record::replay::read_recording(&files)
        .unwrap()
        .messages
        .into_iter()
        .filter(|m| m.topic == podd::record::channels::KLV)
        .map(|m| m.data)
        .collect();
    let ids: std::collections::BTreeSet<u64> = reports.iter().map(|r| r.id).collect();
    let (mut with_vmti, mut targets) = (0usize, 0usize);
    for p in &recorded {
        let n = 16 + {
            let (len, k) = protocols::klv::ber::read_length(&p[16..]).unwrap();
            len + k
        };
        let u = protocols::klv::st0601::decode(&p[..n]).unwrap();
        assert!(u.checksum.is_valid());
        if let Some(v) = &u.set.vmti {
            with_vmti += 1;
            for t in v.targets.as_deref().unwrap_or(&[]) {
                targets += 1;
                assert!(ids.contains(&t.id), "VTarget {} is no track a watcher saw", t.id);
            }
        }
    }
    eprintln!("/klv: {} packets, {with_vmti} with VMTI, {targets} VTargets", recorded.len());
    assert!(with_vmti * 2 >= recorded.len(), "{with_vmti} of {} packets with VMTI", recorded.len());
    let export = podd::export::klv::KlvSource::from_recording(&rec).unwrap().packets(false);
    assert_eq!(export.len(), recorded.len(), "exported packets");
    for (i, ((_, e), r)) in export.iter().zip(&recorded).enumerate() {
        assert!(e == r, "exported packet {i} differs from the recorded one");
    }
}

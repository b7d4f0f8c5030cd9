//! Exposures numbered by a camera strobe read on a host input (GPIO line / PPS-style device
//! with role `host_strobe`): the strobe's host CLOCK_MONOTONIC stamp goes through podd's host
//! clock (disciplined by the POS PPS on the host) onto GPS time.
//!
//! This host has no GPIO or PPS hardware, so the edges are built from podsim's truth: each true
//! strobe time (truth/exposures.csv `start_gps_ns`) is put on the simulated host clock by
//! interpolating between the PPS edges podsim stamped on that clock (pps.csv
//! `edge_gps_ns` → `edge_host_ns`) — what a kernel-stamped GPIO interrupt would give, without
//! its few-µs latency. The POS byte stream, CAN bus and PPS edges are podsim's own.
#![allow(clippy::unwrap_used)]

use podd_core::clock::HostNs;
use podd_core::fusion::engine::StrobeSource;
use podd_core::pipeline::{Event, EventKind, Pipeline};
use podd_rig::replay::{Csv, load_emit_folder};
use podsim::scenario::Scenario;

#[test]
fn host_strobe_edges_time_the_exposures_on_gps_time() {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::load("tower-crane").unwrap();
    let world = podsim::world::World::new(s.clone());
    podsim::emit::emit(world, 20_000_000_000, dir.path()).unwrap();

    let pps = Csv::load(&dir.path().join("pps.csv")).unwrap();
    let (cg, ch) = (pps.col("edge_gps_ns").unwrap(), pps.col("edge_host_ns").unwrap());
    let edges: Vec<(i64, i64)> = pps
        .rows
        .iter()
        .map(|r| (pps.get::<i64>(r, cg).unwrap(), pps.get::<i64>(r, ch).unwrap()))
        .collect();
    assert!(edges.len() >= 15, "{} PPS edges", edges.len());
    let to_host = |g: i64| -> Option<i64> {
        let w = edges.windows(2).find(|w| w[0].0 <= g && g < w[1].0)?;
        let ((g0, h0), (g1, h1)) = (w[0], w[1]);
        Some(h0 + ((g - g0) as i128 * (h1 - h0) as i128 / (g1 - g0) as i128) as i64)
    };

    let exp = Csv::load(&dir.path().join("truth").join("exposures.csv")).unwrap();
    let (cs, cm, cx) = (
        exp.col("start_gps_ns").unwrap(),
        exp.col("mid_gps_ns").unwrap(),
        exp.col("missed").unwrap(),
    );
    let mut truth_mid = Vec::new();
    let mut events = load_emit_folder(dir.path()).unwrap();
    for r in &exp.rows {
        if exp.get::<u8>(r, cx).unwrap() == 1 {
            continue;
        }
        if let Some(h) = to_host(exp.get::<i64>(r, cs).unwrap()) {
            events.push(Event { host_ns: HostNs(h), kind: EventKind::Strobe });
            truth_mid.push(exp.get::<i64>(r, cm).unwrap());
        }
    }
    events.sort_by_key(|e| e.host_ns);
    assert!(truth_mid.len() >= 300, "{} strobes", truth_mid.len());

    let mut cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    cfg.engine.options.strobe_source = StrobeSource::HostStrobe;
    let mut p = Pipeline::new(&cfg).unwrap();
    let eos = p.run_to_eos(&events);

    // Every strobe after the host clock synchronised gives an EO whose mid-exposure time is the
    // true one; the ones before are dropped as unsynchronised, never guessed.
    let unsynced = p.engine().exposure_stats().unsynced;
    assert_eq!(eos.len() as u64 + unsynced, truth_mid.len() as u64, "EOs + unsynced = strobes");
    assert!(eos.len() * 10 >= truth_mid.len() * 8, "{} EOs of {}", eos.len(), truth_mid.len());
    let mut errs = Vec::new();
    for eo in &eos {
        let t = eo.exposure.mid_gps_ns.ns();
        let nearest = truth_mid.iter().min_by_key(|m| (*m - t).abs()).unwrap();
        errs.push((t - nearest) as f64);
        // The reported σ covers the error (4σ), and a degraded EO says so.
        if !eo.flags.degraded {
            assert!((t - nearest).abs() as f64 <= 4.0 * eo.exposure.sigma_ns.max(1.0) + 1_000.0);
        }
    }
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    let max = errs.iter().fold(0f64, |m, e| m.max(e.abs()));
    eprintln!(
        "host strobe: {} EOs of {} strobes ({} before sync), mid-time error RMS {:.0} ns, max {:.0} ns",
        eos.len(),
        truth_mid.len(),
        unsynced,
        rms,
        max
    );
    // Well under the 0.47 ms alignment budget (DESIGN §9) once the PPS disciplines the host clock.
    assert!(rms < 20_000.0, "mid-time error RMS {rms} ns");
    // Frames are numbered consecutively (no duplicates, no invented gaps).
    for w in eos.windows(2) {
        assert_eq!(w[1].exposure.frame, w[0].exposure.frame + 1);
    }
}

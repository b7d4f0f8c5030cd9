//! Rates, latencies, quantisation, trigger clock drift and faults, checked on `emit` output.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::PathBuf;
use std::sync::OnceLock;

use common::Csv;
use podsim::devices::encoder::EncoderModel;
use podsim::scenario::{FaultKind, FaultSpec, FaultTarget, Scenario};
use podsim::world::World;

const DURATION_S: i64 = 40;

fn fault(at_s: f64, duration_s: f64, kind: FaultKind) -> FaultSpec {
    FaultSpec::new(kind, at_s, duration_s)
}

fn scenario() -> Scenario {
    let mut s = common::builtin("tower-crane");
    s.faults = vec![
        fault(10.0, 3.0, FaultKind::GnssOutage),
        FaultSpec { node_id: Some(18), ..fault(15.0, 2.0, FaultKind::EncoderSilent) },
        fault(20.0, 1.5, FaultKind::BusOff),
        FaultSpec { probability: Some(1.0), ..fault(25.0, 1.0, FaultKind::MissingTriggers) },
        FaultSpec { jump_s: Some(2.5), ..fault(30.0, 1.0, FaultKind::PosTimeJump) },
        FaultSpec { rate_hz: Some(10.0), ..fault(33.0, 1.0, FaultKind::CanErrorFrames) },
        FaultSpec { device: Some(FaultTarget::Pos), ..fault(35.0, 1.0, FaultKind::Unplug) },
    ];
    s.validate("test").unwrap();
    s
}

struct Run {
    dir: PathBuf,
    start: i64,
    _tmp: tempfile::TempDir,
}

fn run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let w = World::new(scenario());
        let start = w.start_gps_ns;
        podsim::emit::emit(w, DURATION_S * 1_000_000_000, tmp.path()).unwrap();
        Run { dir: tmp.path().to_path_buf(), start, _tmp: tmp }
    })
}

fn in_window(t: i64, start: i64, a_s: f64, d_s: f64) -> bool {
    let a = start + (a_s * 1e9) as i64;
    t >= a && t < a + (d_s * 1e9) as i64
}

#[test]
fn pos_rate_and_latency() {
    let r = run();
    let c = Csv::read(&r.dir.join("truth/pos_solutions.csv"));
    assert_eq!(c.rows.len() as i64, DURATION_S * 200);
    let mut prev = None;
    for row in &c.rows {
        let e = c.i64(row, "epoch_gps_ns");
        let lat = c.i64(row, "ready_gps_ns") - e;
        assert!((1_000_000..=3_000_000).contains(&lat), "latency {lat} ns");
        assert_eq!(e % 5_000_000, 0, "epochs on the 5 ms grid");
        if let Some(p) = prev {
            assert_eq!(e - p, 5_000_000);
        }
        prev = Some(e);
        let rep = c.i64(row, "reported_gps_ns");
        let jump = if in_window(e, r.start, 30.0, 1.0) { 2_500_000_000 } else { 0 };
        assert_eq!(rep - e, jump, "time-jump fault only inside its window");
    }
}

#[test]
fn gnss_rate_delay_outage_and_pps() {
    let r = run();
    let c = Csv::read(&r.dir.join("gnss.fixes.csv"));
    assert_eq!(c.rows.len() as i64, DURATION_S);
    for row in &c.rows {
        let e = c.i64(row, "epoch_gps_ns");
        assert_eq!(e % 1_000_000_000, 0);
        let d = c.i64(row, "ready_gps_ns") - e;
        assert!((50_000_000..=300_000_000).contains(&d), "delay {d}");
        let valid = c.str(row, "valid") == "1";
        assert_eq!(valid, !in_window(e, r.start, 10.0, 3.0), "fix at {e}");
    }
    let p = Csv::read(&r.dir.join("pps.csv"));
    assert_eq!(p.rows.len() as i64, DURATION_S - 3, "three seconds without PPS");
    for row in &p.rows {
        let s = p.i64(row, "second_gps_ns");
        assert!(!in_window(s, r.start, 10.0, 3.0));
        assert!((p.i64(row, "edge_gps_ns") - s).abs() < 200, "PPS jitter σ 20 ns");
    }
}

#[test]
fn encoders_quantise_and_answer_every_sync() {
    let r = run();
    let s = scenario();
    let az = EncoderModel::new(&s.mounting.azimuth_encoder);
    let el = EncoderModel::new(&s.mounting.elevation_encoder);
    // Hand values: azimuth 0° with zero offset 12.5° → round(12.5/360 · 2²⁰) = round(36408.9);
    // elevation −90° counting down with zero −3.2° → round((90 − 3.2)/360 · 2²⁰) = round(252823.1).
    assert_eq!(az.count(0.0), 36409);
    assert_eq!(el.count((-90f64).to_radians()), 252_823);
    let lsb = std::f64::consts::TAU / 1_048_576.0;
    let c = Csv::read(&r.dir.join("truth/encoders.csv"));
    let mut per_node = [0usize; 2];
    for row in &c.rows {
        let node = c.i64(row, "node") as u8;
        let m = if node == 17 { &az } else { &el };
        let count = c.i64(row, "count") as u32;
        let truth = c.f64(row, "true_angle_deg").to_radians();
        let err = m.angle_of_count(count) - truth;
        assert!(err.abs() <= lsb / 2.0 + 1e-12, "quantisation error {err}");
        let lag = c.i64(row, "delivered_gps_ns") - c.i64(row, "sample_gps_ns");
        // Reply delay 80–250 µs, then the 4-byte TPDO's bit time (47 + 32 bits + 16 worst-case
        // stuff bits at 1 Mbit/s = 95 µs), plus at most a few frames won by lower identifiers.
        assert!(
            (80_000 + 95_000..=250_000 + 95_000 + 400_000).contains(&lag),
            "reply {lag} ns after SYNC"
        );
        let sample = c.i64(row, "sample_gps_ns");
        assert!(!in_window(sample, r.start, 20.0, 1.5), "bus off");
        if node == 18 {
            assert!(!in_window(sample, r.start, 15.0, 2.0), "node 18 silent");
        }
        per_node[(node - 17) as usize] += 1;
    }
    // 200 Hz SYNC for 40 s, minus 1.5 s of bus-off (both), minus 2 s silent (node 18).
    assert!((per_node[0] as i64 - 7700).abs() <= 2, "{per_node:?}");
    assert!((per_node[1] as i64 - 7300).abs() <= 2, "{per_node:?}");
}

#[test]
fn heartbeats_and_error_frames() {
    let r = run();
    let c = Csv::read(&r.dir.join("can.values.csv"));
    let mut hb18 = Vec::new();
    let mut err_frames = 0;
    let mut busoff = 0;
    for row in &c.rows {
        let t = c.i64(row, "delivered_gps_ns");
        let m = &row[c.cols["message"]..].join(",");
        if m.starts_with("Heartbeat { node: 18") {
            hb18.push(t);
        }
        if m.starts_with("ErrorFrame { class: 8") {
            assert!(in_window(t, r.start, 33.0, 1.0));
            err_frames += 1;
        }
        if m.starts_with("ErrorFrame { class: 64") {
            assert_eq!(t, r.start + 20_000_000_000);
            busoff += 1;
        }
    }
    assert_eq!(err_frames, 10);
    assert_eq!(busoff, 1);
    // 1 Hz heartbeat, none at 15 s and 16 s (silent) nor at 20 s and 21 s (bus off 20–21.5 s).
    assert_eq!(hb18.len() as i64, DURATION_S - 4);
    for t in hb18 {
        assert!(!in_window(t, r.start, 15.0, 2.0) && !in_window(t, r.start, 20.0, 1.5));
    }
}

#[test]
fn trigger_clock_drift_and_missing_pulses() {
    let r = run();
    let c = Csv::read(&r.dir.join("truth/exposures.csv"));
    // The board runs 23 ppm fast, so it fires frame k at k · 40 ms / (1 + 23e-6) GPS time:
    // 40 s hold frames 0..=1000 (frame 1000 at 39.99908 s).
    assert_eq!(c.rows.len(), 1001);
    // Least-squares slope of board µs vs GPS time: 1 + 23 ppm.
    let xs: Vec<f64> =
        c.rows.iter().map(|r0| (c.i64(r0, "start_gps_ns") - r.start) as f64 * 1e-3).collect();
    let ys: Vec<f64> = c.rows.iter().map(|r0| c.f64(r0, "board_us")).collect();
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    let ppm = (sxy / sxx - 1.0) * 1e6;
    assert!((ppm - 23.0).abs() < 0.1, "board clock {ppm} ppm");
    // The board fires on its own clock: frame k at k × 40 000 µs board time (± 1 µs latch).
    for row in &c.rows {
        let k = c.i64(row, "index");
        assert!((c.i64(row, "board_us") - k * 40_000).abs() <= 1);
        let missed = c.str(row, "missed") == "1";
        assert_eq!(missed, in_window(c.i64(row, "start_gps_ns"), r.start, 25.0, 1.0));
        assert_eq!(c.i64(row, "mid_gps_ns") - c.i64(row, "start_gps_ns"), 1_000_000);
    }
    // Missed pulses have no POS mark; all others have exactly one.
    let marks = Csv::read(&r.dir.join("truth/pos_marks.csv"));
    let missed = c.rows.iter().filter(|r0| c.str(r0, "missed") == "1").count();
    assert_eq!(missed, 25);
    assert!(
        marks.rows.len() + missed + 1 >= c.rows.len() && marks.rows.len() + missed <= c.rows.len()
    );
    // Board PPS reports: consecutive latched board times differ by 1 s × (1 + 23 ppm).
    let can = Csv::read(&r.dir.join("can.values.csv"));
    let pps: Vec<i64> = can
        .rows
        .iter()
        .filter_map(|row| {
            let m = row[can.cols["message"]..].join(",");
            m.strip_prefix("TriggerPps")?
                .split("board_us: ")
                .nth(1)?
                .trim_end_matches(" }")
                .parse()
                .ok()
        })
        .collect();
    assert!(pps.len() > 30);
    for d in pps.windows(2).map(|w| w[1] - w[0]).filter(|d| *d < 1_500_000) {
        assert!((d - 1_000_023).abs() <= 1, "PPS interval {d} µs");
    }
}

#[test]
fn observations_have_configured_noise_and_lie_in_the_image() {
    let r = run();
    let c = Csv::read(&r.dir.join("truth/observations.csv"));
    assert!(c.rows.len() > 5000);
    let mut du = Vec::new();
    for row in &c.rows {
        let (u, v) = (c.f64(row, "u_true_px"), c.f64(row, "v_true_px"));
        assert!((0.0..=1920.0).contains(&u) && (0.0..=1080.0).contains(&v));
        du.push(c.f64(row, "u_obs_px") - u);
        du.push(c.f64(row, "v_obs_px") - v);
    }
    let (m, sd, _) = common::stats(&du);
    assert!(m.abs() < 0.02 && (sd - 0.5).abs() < 0.02, "mean {m} σ {sd}");
    let f = Csv::read(&r.dir.join("faults.csv"));
    assert_eq!(f.rows.len(), 7);
}

#[test]
fn emit_is_deterministic_given_the_seed() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let c = tempfile::tempdir().unwrap();
    let mut s = scenario();
    podsim::emit::emit(World::new(s.clone()), 3_000_000_000, a.path()).unwrap();
    podsim::emit::emit(World::new(s.clone()), 3_000_000_000, b.path()).unwrap();
    s.seed += 1;
    podsim::emit::emit(World::new(s), 3_000_000_000, c.path()).unwrap();
    for f in [
        "pos.bin",
        "gnss.nmea",
        "can.log",
        "pos.times.csv",
        "truth/pos_solutions.csv",
        "truth/observations.csv",
        "can.values.csv",
        "pps.csv",
    ] {
        let x = std::fs::read(a.path().join(f)).unwrap();
        assert_eq!(x, std::fs::read(b.path().join(f)).unwrap(), "{f}");
        assert_ne!(x, std::fs::read(c.path().join(f)).unwrap(), "{f} with another seed");
    }
    // The scenario.toml written into the folder reproduces it bit for bit.
    let d = tempfile::tempdir().unwrap();
    let again = Scenario::load(a.path().join("scenario.toml").to_str().unwrap()).unwrap();
    podsim::emit::emit(World::new(again), 3_000_000_000, d.path()).unwrap();
    for f in ["pos.bin", "gnss.nmea", "can.log", "truth/observations.csv", "faults.csv"] {
        assert_eq!(
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(d.path().join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn helicopter_orbit_emits_oblique_observations_of_sea_targets() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::builtin("helicopter-orbit");
    let w = World::new(s);
    let sum = podsim::emit::emit(w, 3_000_000_000, tmp.path()).unwrap();
    // 30 fps for 3 s, 100 Hz POS, 5 Hz GNSS.
    assert!((sum.exposures as i64 - 90).abs() <= 1);
    assert_eq!(sum.pos_solutions, 300);
    assert_eq!(sum.gnss_fixes, 15);
    assert!(sum.observations > 90, "targets seen: {}", sum.observations);
    let cp = Csv::read(&tmp.path().join("truth/control_points.csv"));
    for row in &cp.rows {
        assert!((cp.f64(row, "h_m") - 8.0).abs() < 1e-6, "targets on the sea surface (h = N)");
    }
}

#[test]
fn encoders_answer_host_sync() {
    use podsim::devices::can_bus::{CanBusModel, CanMessage};
    use podsim::devices::rng_for;
    use podsim::devices::trigger::TriggerModel;
    let s = common::builtin("tower-crane");
    let w = World::new(s.clone());
    let faults = podsim::faults::FaultSchedule::default();
    let trig = TriggerModel::new(&s, rng_for(1, 1));
    let mut bus = CanBusModel::new(&s, false, rng_for(1, 2));
    let t0 = w.start_gps_ns + 10_000_000;
    bus.host_sync(t0);
    bus.host_sync(t0 + 3_000_000);
    let out = bus.step(&w, &trig, w.start_gps_ns + 20_000_000, &[], &[], &faults);
    let syncs: Vec<i64> = out
        .iter()
        .filter(|f| matches!(f.msg, CanMessage::Sync { .. }))
        .map(|f| f.delivered_gps_ns)
        .collect();
    assert_eq!(syncs.len(), 2, "no SYNC of its own, the host's two");
    let replies: Vec<i64> = out
        .iter()
        .filter_map(|f| match f.msg {
            CanMessage::EncoderPosition { sample_gps_ns, .. } => Some(sample_gps_ns),
            _ => None,
        })
        .collect();
    // Two encoders answer each SYNC, sampled at the SYNC's arrival.
    assert_eq!(replies.len(), 4);
    assert_eq!(replies.iter().filter(|t| **t == syncs[0]).count(), 2);
    assert_eq!(replies.iter().filter(|t| **t == syncs[1]).count(), 2);
}

/// A receiver sends its logs in epoch order: with latency drawn over more than one output
/// period, a long draw holds the following logs (ready times never go back), and the byte
/// stream carries the epochs in order.
#[test]
fn pos_logs_leave_in_epoch_order_when_latency_exceeds_the_period() {
    let mut s = common::builtin("tower-crane");
    s.faults.clear();
    s.pos.latency_min_ms = 1.0;
    s.pos.latency_max_ms = 25.0; // 5 periods of 5 ms
    s.validate("test").unwrap();
    let tmp = tempfile::tempdir().unwrap();
    podsim::emit::emit(World::new(s), 3_000_000_000, tmp.path()).unwrap();
    let c = Csv::read(&tmp.path().join("truth/pos_solutions.csv"));
    let mut held = 0;
    let mut prev_ready = i64::MIN;
    for row in &c.rows {
        let (e, ready) = (c.i64(row, "epoch_gps_ns"), c.i64(row, "ready_gps_ns"));
        assert!(ready >= prev_ready, "epoch {e} ready before the previous epoch's log");
        assert!(ready - e >= 1_000_000, "latency below the minimum");
        // Held: ready exactly when the log ahead of it was (a tie a draw would not give).
        held += usize::from(ready == prev_ready);
        prev_ready = ready;
    }
    assert!(held > 0, "no log was held: the test exercises nothing");
    let t = Csv::read(&tmp.path().join("pos.times.csv"));
    let mut prev = i64::MIN;
    for row in &t.rows {
        if t.str(row, "message") == "MARK1TIME" || t.str(row, "message") == "MARK1PVA" {
            continue;
        }
        let g = t.i64(row, "gps_time_ns");
        assert!(g >= prev, "a log of epoch {g} after one of {prev} on the line");
        prev = g;
    }
}

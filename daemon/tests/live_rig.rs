//! The live rig (`podd`'s default command): podsim's emulators in real time on ptys and the
//! datagram CAN bus, podd's real drivers and pipeline, evaluated against podsim's truth —
//! with podsim as the gimbal bus's SYNC producer, and with podd producing SYNC
//! (`can.sync_from_host`). Each is compared with the offline replay of the same scenario and
//! seed (`podsim emit` + replay), whose SYNC times are exact by construction.
//!
//! The scenario is tower-crane with the gimbal scanning in azimuth (±3° at 6°/s about nadir)
//! instead of fixed, so that a wrongly timed encoder sample shows as gimbal angle error
//! (6°/s ≈ 0.1 rad/s: 100 µs of timing error ≈ 10 µrad; one 20-bit count is 6 µrad).
#![allow(clippy::unwrap_used)]

use podd_rig::evaluate::{EvaluationCounts, evaluate};
use podd_rig::{live, replay};
use podsim::scenario::{GimbalProgram, Scenario};

const DURATION_S: f64 = 8.0;

fn scenario(sync_from_host: bool) -> Scenario {
    let mut s = Scenario::load("tower-crane").unwrap();
    s.gimbal = GimbalProgram::Scan {
        centre_azimuth_deg: 0.0,
        amplitude_deg: 3.0,
        rate_dps: 6.0,
        elevation_deg: -90.0,
    };
    s.can.sync_from_host = sync_from_host;
    s
}

/// Signed gimbal azimuth error of each EO against the truth at its own mid-exposure time, µrad:
/// (mean, median |e|, 95th percentile |e|, max |e|).
fn az_errors(eos: &[podd_core::fusion::engine::ExposureEo], s: &Scenario) -> (f64, f64, f64, f64) {
    let world = podsim::world::World::new(s.clone());
    let e: Vec<f64> = eos
        .iter()
        .map(|eo| {
            let t = world.truth(eo.exposure.mid_gps_ns.ns()).gimbal_az_rad;
            georef::interpolate::wrap_pi(eo.gimbal_rad[0] - t) * 1e6
        })
        .collect();
    let mut a: Vec<f64> = e.iter().map(|x| x.abs()).collect();
    a.sort_by(f64::total_cmp);
    let n = a.len();
    (e.iter().sum::<f64>() / n as f64, a[n / 2], a[n * 95 / 100], a[n - 1])
}

struct Run {
    /// The engine's host clock error at the middle of the run, ns (its host → GPS mapping minus
    /// podsim's `gps = start_gps_ns + (mono − start_host_ns)`).
    host_clock_err_ns: Option<i64>,
    az: (f64, f64, f64, f64),
    eos: usize,
    counts: EvaluationCounts,
    can: podd_core::ingest::can::CanIngestStats,
    syncs_sent: Vec<i64>,
    truth_dir: std::path::PathBuf,
    alignment: Vec<podd_rig::report::StreamAlignment>,
}

fn live_run(sync_from_host: bool, dir: &std::path::Path) -> Run {
    let s = scenario(sync_from_host);
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let out = live::run_live(s.clone(), &cfg, DURATION_S, dir, |_, _| {}).unwrap();
    let (_, counts) = evaluate(&s.name, &out.truth_dir, &out.eos, &cfg).unwrap();
    let alignment = podd_rig::alignment::sample_alignment(
        &out.truth_dir,
        &out.truth_dir,
        &cfg,
        &out.sample_times,
        &out.pos_frames,
    )
    .unwrap();
    let rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("rig.json")).unwrap()).unwrap();
    let (g0, m0) = (rig["start_gps_ns"].as_i64().unwrap(), rig["start_host_ns"].as_i64().unwrap());
    let mid_host = m0 + (DURATION_S * 0.5e9) as i64;
    let host_clock_err_ns = out
        .engine
        .host_to_gps(podd_core::clock::HostNs(mid_host))
        .map(|t| t.gps_ns.ns() - (g0 + (mid_host - m0)));
    let hc = out.engine.host_clock();
    let err = |e: Option<podd_core::clock::TimeEstimate>| {
        e.map(|t| (t.gps_ns.ns() - (g0 + (mid_host - m0)), t.sigma_ns.round() as i64))
    };
    eprintln!(
        "host clock at mid-run (error, σ) ns: POS envelope {:?}, trigger PPS reports {:?}, exposure reports {:?} ({} left out as maybe held)",
        err(hc.envelope().to_gps(mid_host)),
        err(hc.pps_reports().and_then(|r| r.to_gps(mid_host))),
        err(hc.exposure_reports().and_then(|r| r.to_gps(mid_host))),
        hc.exposure_reports_held()
    );
    Run {
        host_clock_err_ns,
        az: az_errors(&out.eos, &s),
        eos: out.eos.len(),
        counts,
        can: out.can_stats,
        syncs_sent: out.syncs_sent_mono_ns,
        truth_dir: out.truth_dir,
        alignment,
    }
}

/// A CSV's data rows, split at commas (podsim's truth files have no quoting).
struct Csv {
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(path: &std::path::Path) -> Csv {
        let text = std::fs::read_to_string(path).unwrap();
        Csv {
            rows: text.lines().skip(1).map(|l| l.split(',').map(String::from).collect()).collect(),
        }
    }
}

#[test]
fn live_rig_fuses_with_podsim_sync_and_with_podds_own_sync() {
    let tmp = tempfile::tempdir().unwrap();

    // Offline reference.
    let s = scenario(false);
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let off_dir = tmp.path().join("offline");
    podsim::emit::emit(podsim::world::World::new(s.clone()), (DURATION_S * 1e9) as i64, &off_dir)
        .unwrap();
    let off = replay::replay(&off_dir, &cfg).unwrap();
    let (_, off_counts) = evaluate(&s.name, &off_dir.join("truth"), &off.eos, &cfg).unwrap();

    let podsim_sync = live_run(false, &tmp.path().join("podsim-sync"));
    let host_sync = live_run(true, &tmp.path().join("host-sync"));
    for (name, r) in
        [("offline", None), ("podsim SYNC", Some(&podsim_sync)), ("host SYNC", Some(&host_sync))]
    {
        let c = r.map_or(off_counts, |r| r.counts);
        let az = r.map_or_else(|| az_errors(&off.eos, &s), |r| r.az);
        eprintln!("{name}: engine host clock error {:?} ns", r.and_then(|r| r.host_clock_err_ns));
        eprintln!(
            "{name}: gimbal az error vs truth at the EO's time: mean {:.1}, median |e| {:.1}, p95 {:.1}, max {:.1} µrad",
            az.0, az.1, az.2, az.3
        );
        eprintln!(
            "{name}: {} EOs, gimbal az/el RMS {:.1}/{:.1} µrad, EO attitude RMS {:.1} µrad, CAN {:?}, podd SYNCs {}",
            r.map_or(off.eos.len(), |r| r.eos),
            c.gimbal_az_rms_urad,
            c.gimbal_el_rms_urad,
            c.eo_attitude_rms_urad,
            r.map_or(off.can_stats, |r| r.can),
            r.map_or(0, |r| r.syncs_sent.len()),
        );
    }

    // 25 fps for 8 s: ~200 exposures offline; live loses at most the first few while the
    // drivers attach.
    assert!(off.eos.len() >= 195, "{} offline EOs", off.eos.len());
    for r in [&podsim_sync, &host_sync] {
        assert!(r.eos + 10 >= off.eos.len(), "{} live EOs vs {} offline", r.eos, off.eos.len());
        // Encoder samples are stamped with their SYNC, not on arrival.
        assert!(r.can.positions > 2_500, "{:?}", r.can);
        assert!(r.can.positions_without_sync <= 4, "unsynced encoder samples: {:?}", r.can);
    }
    // Integrity on whatever load the machine has (CI runs the suite under a CPU hog): no located
    // point on a non-degraded EO beyond d² = 30, and the encoder sample times' σ covers their
    // error. (Their errors are correlated through the host clock model, so a biased stretch is
    // many samples at once; ≤ 2 % beyond 3σ allows one such stretch of 0.16 s in 8 s — an
    // honest Gaussian σ gives 0.27 %; measured under stress-ng --cpu 2: 0–0.5 %.)
    for (name, r) in [("podsim SYNC", &podsim_sync), ("host SYNC", &host_sync)] {
        assert_eq!(r.counts.hazardous + r.counts.hazardous_start_up, 0, "{name}: {:?}", r.counts);
        for a in r.alignment.iter().filter(|a| a.stream.starts_with("encoder")) {
            eprintln!(
                "{name}: {} time error RMS {:.1} µs ({:.1} µs after the start-up), median σ {:.1} µs, {:?} of {} beyond 3σ",
                a.stream,
                a.rms_ns * 1e-3,
                a.rms_after_start_up_ns * 1e-3,
                a.median_sigma_ns * 1e-3,
                a.beyond_3_sigma,
                a.samples
            );
            // 8 s at 200 Hz per axis, less what the drivers miss while attaching.
            assert!(a.samples > 1_400, "{name} {}: {} samples", a.stream, a.samples);
            let beyond = a.beyond_3_sigma.unwrap_or(usize::MAX);
            assert!(beyond * 50 <= a.samples, "{name} {}: {a:?}", a.stream);
        }
    }
    // podsim's SYNC producer runs on GPS time, and the datagram bus carries each SYNC's wire
    // stamp: the SYNC grid times the host clock (issue 12's goal: < 50 µs live on a loaded
    // machine). What is left after the start-up is a SYNC held behind a frame already on the
    // bus (at most one 8-byte frame, 135 µs at 1 Mbit/s) on the few SYNCs that are, and the
    // drift of the line between bucket minima; a CPU hog delays the reads, not the stamps.
    // With podd's own SYNC (host timer), the samples are stamped on the host clock, which the
    // trigger board's exposure reports time: 25 a second, each a fixed delay after a strobe
    // edge the board times on GPS, wire-stamped, and used only when no frame just before can
    // have held it — so the floor is the firmware delay, µs, under any load that delays reads
    // but not stamps. Measured: 1.4 µs RMS after the start-up (168 µs from the POS and PPS
    // envelopes alone, before). The bound is the goal.
    for (name, r) in [("podsim SYNC", &podsim_sync), ("host SYNC", &host_sync)] {
        for a in r.alignment.iter().filter(|a| a.stream.starts_with("encoder")) {
            assert!(
                a.rms_after_start_up_ns < 50_000.0,
                "{name} {}: {:.1} µs RMS after the start-up",
                a.stream,
                a.rms_after_start_up_ns * 1e-3
            );
        }
    }
    // podsim answered every SYNC it produced: 2 positions per SYNC (host mode: below).
    assert!(podsim_sync.can.positions + 8 >= 2 * podsim_sync.can.syncs, "{:?}", podsim_sync.can);
    // Who produced SYNC: podsim (podd sent none), or podd at 200 Hz (podsim answered them).
    assert!(podsim_sync.syncs_sent.is_empty());
    let sent = &host_sync.syncs_sent;
    let expected = (DURATION_S * 200.0) as usize;
    assert!(sent.len() >= expected * 9 / 10, "{} SYNCs sent", sent.len());
    // podsim took podd's SYNCs (every one sent while its scenario ran) …
    let rig: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(host_sync.truth_dir.join("../rig.json")).unwrap(),
    )
    .unwrap();
    let (g0, m0) = (rig["start_gps_ns"].as_i64().unwrap(), rig["start_host_ns"].as_i64().unwrap());
    let end = m0 + (DURATION_S * 1e9) as i64;
    let in_run = sent.iter().filter(|&&t| t >= m0 && t < end - 5_000_000).count();
    let taken = Csv::read(&host_sync.truth_dir.join("host_sync.csv"));
    assert!(taken.rows.len() >= in_run, "{} of {in_run} SYNCs taken", taken.rows.len());
    let positions = host_sync.can.positions;
    assert!(
        positions + 8 >= 2 * taken.rows.len() as u64,
        "{positions} positions for {} SYNCs",
        taken.rows.len()
    );
    // podd's stamp of a SYNC is its wire time from the bus model's confirmation: the send
    // stamp on a free bus, up to one frame (135 µs) later when a frame held it, or as late as
    // podsim placed a SYNC it took late (within its model lag, 5 ms, and a frame). So each SYNC
    // podsim took (at its send stamp) has podd's stamp at or after it, within 10 ms — except
    // those of the run's last 10 ms: podsim logs a SYNC when it takes it but places (and
    // confirms) it up to its model lag later, and stops at the end of its run.
    for r in &taken.rows {
        let t_sent: i64 = r[0].parse().unwrap();
        if t_sent >= end - 10_000_000 {
            continue;
        }
        let i = sent.partition_point(|&t| t < t_sent);
        assert!(
            sent.get(i).is_some_and(|&t| t - t_sent <= 10_000_000),
            "a SYNC podd did not send (sent at {t_sent}; podd's stamps around it {:?}; first {:?})",
            &sent[i.saturating_sub(3)..(i + 3).min(sent.len())],
            &sent[..5.min(sent.len())]
        );
    }
    // … and its encoders sampled at podd's SYNC stamps (the instant podd stamps the samples
    // with): exactly, since the bus model confirms each SYNC's wire time (before podd's driver
    // has read the model's announcement, its first SYNCs carry their send stamp: up to one
    // frame early, or more for one podsim took late).
    let enc = Csv::read(&host_sync.truth_dir.join("encoders.csv"));
    let (mut exact, mut max_lag) = (0, 0);
    for r in &enc.rows {
        let sample_host = m0 + (r[0].parse::<i64>().unwrap() - g0);
        let i = sent.partition_point(|&t| t <= sample_host);
        assert!(i > 0, "a sample before podd's first SYNC");
        let lag = sample_host - sent[i - 1];
        // (a SYNC podsim receives more than its model lag late may queue behind frames it
        // already put on the bus)
        assert!((0..5_000_000).contains(&lag), "encoder sample {lag} ns after podd's SYNC");
        exact += usize::from(lag == 0);
        max_lag = max_lag.max(lag);
    }
    eprintln!(
        "host SYNC: {exact} of {} encoder samples exactly at podd's SYNC stamp, latest {max_lag} ns after",
        enc.rows.len()
    );
    assert!(exact * 10 >= enc.rows.len() * 9);
    assert!(Csv::read(&podsim_sync.truth_dir.join("encoders.csv")).rows.len() > 2_500);

    // Gimbal angle error against the truth at each EO's time. The RMS is dominated by the few
    // exposures at the scan's turnarounds (linear interpolation across the kink: up to
    // ~500 µrad, offline too), so the median is the timing figure: at 0.1 rad/s, 40 µrad is
    // ~400 µs. Live, podd's host clock comes from podsim's GPS-locked SYNC grid or, with
    // podd's own SYNC, from the trigger board's exposure reports (no PPS on the live rig);
    // both µs-level (measured: median 1.3 and 1.8 µrad; 15–20 µrad with podd's SYNC before the
    // exposure reports timed the host clock). So this bounds gross SYNC-path errors (a sample
    // stamped a SYNC period off is 500 µrad), while the alignment check above is the precise
    // one.
    let off_az = az_errors(&off.eos, &s);
    assert!(off_az.1 < 6.0, "offline median gimbal error {:.1} µrad", off_az.1);
    for (name, r) in [("podsim SYNC", &podsim_sync), ("host SYNC", &host_sync)] {
        assert!(r.az.1 < off_az.1 + 40.0, "{name}: median gimbal error {:.1} µrad", r.az.1);
    }
}

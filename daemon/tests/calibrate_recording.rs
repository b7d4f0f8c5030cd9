//! `podctl calibrate --data REC.mcap|DIR` (issue 7) on real daemon recordings: podsim runs
//! `tower-crane-uncalibrated` live (in-process, see `runtime_common`) for 30 s; `podd --config`
//! with the integrator's nominal calibration (the scenario's `[nominal]`) records from 1 s to
//! 9 s, is stopped with SIGTERM, and a restarted podd records from 11 s to 29 s — so neither run
//! numbers its frames from podsim's first exposure. Then the built `podctl calibrate` runs on
//! the second `.mcap` alone (trigger-board mapping, then `--frame-offset` with the offset the
//! truth gives: the same ids) and on the recordings folder (both runs), with podsim's truth
//! control points and observations, and on a `podsim emit` folder of the same scenario.
//!
//! Everything expected comes from podsim's truth files and the scenario file, never from podd:
//! * exposure ids — every EO's id (report `exposures.csv`) must be the podsim exposure index
//!   whose true mid-exposure time (truth `exposures.csv`) is the EO's, unique across both runs,
//!   and differ from podd's own frame numbers (by the frames podsim exposed before each run);
//! * the number of exposures used — close to podsim's exposures while podd was recording (the
//!   recordings' host times mapped onto GPS through `rig.json`'s `start_host_ns`);
//! * the calibration — within 3σ of the injected truth (`calib_truth::truth`) for the boresight,
//!   lever arm, azimuth zero offset and focal length;
//! * the same calibration, to a small fraction of its σ, as from `podsim emit`'s folder of the
//!   same scenario with the observations of the same exposures: the live path (recording,
//!   replay, id mapping) adds nothing the emulated one does not have.
//!
//! 25 s of the rig is short (σ of the boresight ~0.03°, lever arm ~2–3 cm): measured, the
//! estimates sit within 1.8σ of the truth, as do the emitted folder's (the POS error
//! realisation over 25 s, not the recording path); `calibrate_cli` tests the statistics on
//! 60 s.
//!
//! Before each daemon run the test reads and discards podsim's serial output, as a closed UART
//! would. A pty instead keeps its buffer's worth (~50 kB, 2 s of POS), which the next podd reads
//! in one burst seconds late; podd's host clock is then wrong by up to ~30 ms for ~6 s without
//! flagging its EOs (gimbal angles off by up to 0.3° at the 10°/s sweep: a calibration 2σ off
//! the emitted folder's), and once its trigger-board clock was so wrong that the board's reports
//! landed on strobes up to 7 frames away — the case `podctl calibrate`'s single-offset check
//! exists for.
#![allow(clippy::unwrap_used)]

mod calib_truth;
mod runtime_common;

use std::collections::HashMap;
use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use podsim::scenario::Scenario;
use runtime_common::{Csv, free_port, start_podd, start_podsim_scenario, write_config};

use serde_json::Value;

/// The first daemon run (s after podsim starts).
const RUN1: (f64, f64) = (1.0, 9.0);
/// The restarted daemon.
const RUN2: (f64, f64) = (11.0, 29.0);

fn podctl(args: &[&std::ffi::OsStr]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_podctl")).arg("calibrate").args(args).output();
    o.unwrap_or_else(|e| panic!("cannot run podctl: {e}"))
}

/// The tower-crane example configuration with the integrator's beliefs of `s` (`[nominal]`):
/// lever arm, boresight, encoder zero offsets (`z = direction·zero`, as the example documents),
/// focal length, principal point (podsim's offset: the offset from the image centre is the same
/// in podsim's corner-origin pixels and podd's pixel-centre ones) and distortion.
fn nominal_config(text: String, s: &Scenario) -> String {
    let n = s.nominal.as_ref().expect("[nominal]");
    let mut t: toml::Table = text.parse().unwrap();
    let geometry = t["geometry"].as_table_mut().unwrap();
    let arr = |v: &[f64]| toml::Value::Array(v.iter().map(|&x| toml::Value::Float(x)).collect());
    geometry.insert("lever_arm_m".into(), arr(&n.lever_arm_m.unwrap()));
    geometry.insert("boresight_rpy_deg".into(), arr(&n.boresight_deg.unwrap()));
    let profile = t["devices"]["can"]["profile"].as_table_mut().unwrap();
    for (axis, spec, zero) in [
        ("azimuth", &s.mounting.azimuth_encoder, n.azimuth_zero_offset_deg.unwrap()),
        ("elevation", &s.mounting.elevation_encoder, n.elevation_zero_offset_deg.unwrap()),
    ] {
        let a = profile[axis].as_table_mut().unwrap();
        let dir = if spec.direction < 0 { "reverse" } else { "forward" };
        assert_eq!(a["direction"].as_str(), Some(dir), "{axis} direction");
        let z = f64::from(spec.direction.signum()) * zero.to_radians();
        a.insert("zero_offset_rad".into(), toml::Value::Float(z));
    }
    let camera = t["camera"].as_table_mut().unwrap();
    camera.insert("focal_length_mm".into(), toml::Value::Float(n.focal_length_mm.unwrap()));
    let pp = n.principal_offset_px.unwrap();
    camera.insert("principal_point_offset_px".into(), arr(&pp));
    let [k1, k2, k3, p1, p2] = n.distortion.unwrap();
    let mut d = toml::Table::new();
    for (k, v) in [("k1", k1), ("k2", k2), ("k3", k3), ("p1", p1), ("p2", p2)] {
        d.insert(k.into(), toml::Value::Float(v));
    }
    camera.insert("distortion".into(), toml::Value::Table(d));
    // The POS spec sheet's error correlation times (the scenario's [pos.errors]), recorded
    // with the configuration for the calibration.
    let e = &s.pos.errors;
    let tau = [&e.north_m, &e.east_m, &e.down_m, &e.roll_deg, &e.pitch_deg, &e.heading_deg]
        .map(|g| g.tau_s);
    t["devices"]["pos"]
        .as_table_mut()
        .unwrap()
        .insert("error_correlation_time_s".into(), arr(&tau));
    toml::to_string(&t).unwrap()
}

/// Runs podd from `from_s` to `to_s` after `t0`, stops it with SIGTERM; returns its new
/// recording.
fn run_podd(d: &Path, cfg: &Path, t0: Instant, from_s: f64, to_s: f64) -> PathBuf {
    let before = mcap_files(&d.join("recordings"));
    std::thread::sleep(Duration::from_secs_f64(from_s).saturating_sub(t0.elapsed()));
    let mut podd = start_podd(d, cfg, &[]);
    std::thread::sleep(Duration::from_secs_f64(to_s).saturating_sub(t0.elapsed()));
    podd.signal("-TERM");
    let t1 = Instant::now();
    let status = loop {
        if let Some(s) = podd.child.try_wait().unwrap() {
            break s;
        }
        assert!(t1.elapsed() < Duration::from_secs(10), "podd did not exit");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "podd exit {status:?}:\n{}", podd.log_text());
    let new: Vec<PathBuf> =
        mcap_files(&d.join("recordings")).into_iter().filter(|f| !before.contains(f)).collect();
    assert_eq!(new.len(), 1, "{new:?}");
    new.into_iter().next().unwrap()
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect()
        })
        .unwrap_or_default()
}

/// Reads and discards what podsim writes on its serial links while no podd has them open, as a
/// closed UART does. (A pty keeps up to its buffer's worth of bytes, which the next podd reads
/// seconds late in one burst; podd's clocks take a while to get over that — see the module
/// doc.)
struct Drain {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<u64>>,
}

impl Drain {
    fn start(d: &Path) -> Drain {
        let stop = Arc::new(AtomicBool::new(false));
        let links = [d.join("pos"), d.join("gnss")];
        let s = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut files: Vec<std::fs::File> = links
                .iter()
                .map(|p| {
                    let t0 = Instant::now();
                    loop {
                        match std::fs::OpenOptions::new()
                            .read(true)
                            .custom_flags(nix::libc::O_NONBLOCK | nix::libc::O_NOCTTY)
                            .open(p)
                        {
                            Ok(f) => break f,
                            Err(e) if t0.elapsed() > Duration::from_secs(5) => {
                                panic!("{}: {e}", p.display())
                            }
                            Err(_) => std::thread::sleep(Duration::from_millis(5)),
                        }
                    }
                })
                .collect();
            let mut buf = [0u8; 65536];
            let mut n = 0u64;
            while !s.load(Ordering::SeqCst) {
                for f in &mut files {
                    while let Ok(k) = f.read(&mut buf) {
                        if k == 0 {
                            break;
                        }
                        n += k as u64;
                    }
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            n
        });
        Drain { stop, thread: Some(thread) }
    }

    fn stop(mut self) -> u64 {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.take().unwrap().join().unwrap()
    }
}

/// `podctl calibrate` → its report.json; stderr echoed.
fn calibrate(
    data: &Path,
    cps: &Path,
    obs: &Path,
    tau: Option<&str>,
    report: &Path,
    extra: &[&str],
) -> (Value, String) {
    let out = report.join("out.toml");
    let mut args: Vec<&std::ffi::OsStr> = extra.iter().map(|a| a.as_ref()).collect();
    args.extend_from_slice(&[
        // podsim's observations: origin at the image's outer corner.
        "--pixel-origin".as_ref(),
        "corner".as_ref(),
        "--data".as_ref(),
        data.as_os_str(),
        "--control-points".as_ref(),
        cps.as_os_str(),
        "--observations".as_ref(),
        obs.as_os_str(),
        "--check-points".as_ref(),
        "66".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
        "--report".as_ref(),
        report.as_os_str(),
    ]);
    if let Some(t) = tau {
        args.extend_from_slice(&["--pos-correlation-time".as_ref(), t.as_ref()]);
    }
    let o = podctl(&args);
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    eprintln!("{stderr}");
    assert!(o.status.success(), "podctl calibrate --data {} failed: {stderr}", data.display());
    for f in ["calibration.toml", "report.json", "report.txt", "exposures.csv"]
        .into_iter()
        .chain(calib::plot::FILES)
    {
        let p = report.join(f);
        assert!(std::fs::metadata(&p).is_ok_and(|m| m.len() > 100), "{} missing", p.display());
    }
    assert!(std::fs::read_to_string(&out).unwrap().contains("[chain]"));
    let text = std::fs::read_to_string(report.join("report.json")).unwrap();
    (serde_json::from_str(&text).unwrap(), stderr)
}

/// podsim's truth exposures: index → (true mid-exposure GPS ns, missed).
fn truth_exposures(truth: &Path) -> HashMap<u64, (i64, bool)> {
    let c = Csv::load(&truth.join("exposures.csv"));
    let (i, m, x) = (c.col("index"), c.col("mid_gps_ns"), c.col("missed"));
    c.rows.iter().map(|r| (r[i].parse().unwrap(), (r[m].parse().unwrap(), r[x] == "1"))).collect()
}

/// A report's `exposures.csv` checked against podsim's truth: every id is the podsim exposure
/// whose true mid time is the EO's, ids are unique. Returns (id − podd frame offsets, ids
/// used).
fn check_ids(report: &Path, truth: &HashMap<u64, (i64, bool)>) -> (Vec<i64>, Vec<u64>) {
    let c = Csv::load(&report.join("exposures.csv"));
    let (ie, ifr, im, iu) =
        (c.col("exposure"), c.col("podd_frame"), c.col("mid_gps_ns"), c.col("used"));
    let mut offsets = Vec::new();
    let mut used = Vec::new();
    let mut seen = std::collections::HashSet::new();
    let mut max_dt_ns = 0i64;
    for r in &c.rows {
        let id: u64 = r[ie].parse().unwrap();
        let frame: i64 = r[ifr].parse().unwrap();
        let mid: i64 = r[im].parse().unwrap();
        assert!(seen.insert(id), "exposure id {id} twice");
        let (t, _) =
            truth.get(&id).unwrap_or_else(|| panic!("exposure {id} not in podsim's truth"));
        max_dt_ns = max_dt_ns.max((mid - t).abs());
        if !offsets.contains(&(id as i64 - frame)) {
            offsets.push(id as i64 - frame);
        }
        if r[iu] == "1" {
            used.push(id);
        }
    }
    eprintln!(
        "{}: {} EOs, {} used; id − podd frame {offsets:?}; max |EO mid − podsim mid of its id| \
         {:.3} µs",
        report.display(),
        c.rows.len(),
        used.len(),
        max_dt_ns as f64 / 1e3
    );
    // A wrong id is ≥ 1 frame period (40 ms) off; podd's mark times are within µs.
    assert!(max_dt_ns < 10_000, "an EO's id is not the podsim exposure of its time");
    (offsets, used)
}

/// podsim's exposures (not missed) while `mcap` was recording: its host times mapped onto GPS
/// with `rig.json`'s `start_host_ns`.
fn exposed_while_recording(
    d: &Path,
    mcap: &Path,
    truth: &HashMap<u64, (i64, bool)>,
    frame_ns: i64,
) -> usize {
    let rec = podd::record::reader::read_file(mcap).unwrap();
    let first = rec.messages.iter().map(|m| m.host_ns).min().unwrap();
    let last = rec.messages.iter().map(|m| m.host_ns).max().unwrap();
    let rig: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("rig.json")).unwrap()).unwrap();
    let (g0, h0) = (rig["start_gps_ns"].as_i64().unwrap(), rig["start_host_ns"].as_i64().unwrap());
    // An exposure whose mid lies up to a frame before the first recorded message still has
    // its trigger report (sent after the exposure) in the recording.
    truth
        .values()
        .filter(|(mid, missed)| !missed && (first - frame_ns..=last).contains(&(mid - g0 + h0)))
        .count()
}

fn param(cal: &Value, name: &str) -> (f64, f64, f64) {
    let p = cal["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("no parameter {name}"));
    let f = |k: &str| p[k].as_f64().unwrap();
    (f("initial"), f("value"), f("sigma"))
}

#[test]
fn calibrate_from_daemon_recordings_of_a_restarted_daemon() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let scenario = Scenario::load("tower-crane-uncalibrated").unwrap();
    let port = free_port();
    let cfg = write_config(d, port, |t| nominal_config(t, &scenario));
    let t0 = Instant::now();
    let mut sim = start_podsim_scenario(d, scenario.clone(), RUN2.1 + 1.0);
    let drain = Drain::start(d);
    std::thread::sleep(Duration::from_secs_f64(RUN1.0).saturating_sub(t0.elapsed()));
    eprintln!("before the first run: {} bytes of serial data discarded", drain.stop());
    let rec1 = run_podd(d, &cfg, t0, RUN1.0, RUN1.1);
    let drain = Drain::start(d);
    std::thread::sleep(Duration::from_secs_f64(RUN2.0).saturating_sub(t0.elapsed()));
    eprintln!("between the runs: {} bytes of serial data discarded", drain.stop());
    let rec2 = run_podd(d, &cfg, t0, RUN2.0, RUN2.1);
    sim.join();
    let truth_dir = d.join("truth");
    let truth = truth_exposures(&truth_dir);
    let frame_ns = (1e9 / scenario.camera.fps) as i64;
    let (cps, obs) = (truth_dir.join("control_points.csv"), truth_dir.join("observations.csv"));
    // The POS τ from its spec (the scenario's [pos.errors]).
    let e = &scenario.pos.errors;
    let tau = [&e.north_m, &e.east_m, &e.down_m, &e.roll_deg, &e.pitch_deg, &e.heading_deg]
        .map(|g| g.tau_s.to_string())
        .join(",");

    // The restarted daemon's recording alone: its frame 0 is podsim's exposure ~RUN1.1·fps.
    // τ from the recorded configuration (devices.pos.error_correlation_time_s).
    let (_, err2) = calibrate(&rec2, &cps, &obs, None, &d.join("report2"), &[]);
    assert!(err2.contains("from the recorded configuration"), "{err2}");
    assert!(err2.contains("exposure id = the frame counter of the trigger board"), "{err2}");
    assert!(err2.contains("the replayed EOs are the recorded /eo"), "{err2}");
    let (offsets2, used2) = check_ids(&d.join("report2"), &truth);
    let min_offset = (RUN1.1 * scenario.camera.fps) as i64;
    assert!(offsets2.iter().all(|&o| o >= min_offset), "{offsets2:?}: podd numbered from 0");
    let exposed2 = exposed_while_recording(d, &rec2, &truth, frame_ns);
    eprintln!("recording 2: podsim exposed {exposed2}, calibrate used {}", used2.len());
    assert!(used2.len() <= exposed2 && used2.len() as f64 >= 0.9 * exposed2 as f64);
    // `--frame-offset N` (the path for a pod without trigger board) with the offset podsim's
    // truth gives: the same ids.
    assert_eq!(offsets2.len(), 1, "{offsets2:?}");
    let n = offsets2[0].to_string();
    let extra = ["--frame-offset", n.as_str()];
    let (_, err3) = calibrate(&rec2, &cps, &obs, Some(&tau), &d.join("report3"), &extra);
    assert!(err3.contains("(--frame-offset)"), "{err3}");
    assert_eq!(check_ids(&d.join("report3"), &truth), (offsets2.clone(), used2.clone()));

    // Both recordings (the folder): ids unique across the two runs.
    let (cal, err) = calibrate(&d.join("recordings"), &cps, &obs, None, &d.join("report"), &[]);
    assert_eq!(
        err.matches("exposure id = the frame counter of the trigger board").count(),
        2,
        "{err}"
    );
    let (offsets, used) = check_ids(&d.join("report"), &truth);
    assert!(offsets.len() >= 2, "{offsets:?}");
    let exposed = exposed_while_recording(d, &rec1, &truth, frame_ns) + exposed2;
    eprintln!("both: podsim exposed {exposed}, calibrate used {}", used.len());
    assert!(used.len() <= exposed && used.len() as f64 >= 0.9 * exposed as f64);

    // Against the injected truth (principal point in podd's convention here: podsim's + ½ px,
    // see `nominal_config`).
    let mut z = HashMap::new();
    for (name, t) in calib_truth::truth(&scenario) {
        let t = if name.starts_with("principal_point") { t + 0.5 } else { t };
        let (init, v, s) = param(&cal, name);
        eprintln!(
            "{name:22} initial {init:>12.6} estimate {v:>12.6} ± {s:>9.6} truth {t:>12.6} z {:+.2} \
             (nominal {:+.2})",
            (v - t) / s,
            (init - t) / s
        );
        assert!(s > 0.0 && s.is_finite(), "{name} σ {s}");
        z.insert(name, ((v - t) / s, (init - t) / s));
    }
    for name in [
        "boresight_roll",
        "boresight_pitch",
        "boresight_yaw",
        "lever_arm_x",
        "lever_arm_y",
        "lever_arm_z",
        "azimuth_zero_offset",
        "focal_length",
    ] {
        assert!(z[name].0.abs() < 3.0, "{name}: {:+.2}σ from the truth", z[name].0);
    }
    // The injected errors were significant: the nominal values are far outside 3σ.
    for name in ["boresight_roll", "azimuth_zero_offset", "focal_length"] {
        assert!(z[name].1.abs() > 3.0, "{name}: nominal only {:+.2}σ off", z[name].1);
    }

    // The same exposures from `podsim emit` of the same scenario (same seed: the same POS error
    // and observation realisation, host timing emulated instead of live), calibrated from the
    // folder with the observations of the recordings' exposures only: the live recordings'
    // calibration must be that one, well within its σ.
    let emitted = d.join("emit");
    podsim::emit::emit(
        podsim::world::World::new(scenario.clone()),
        ((RUN2.1 + 1.0) * 1e9) as i64,
        &emitted,
    )
    .unwrap();
    let used_set: std::collections::HashSet<String> = used.iter().map(u64::to_string).collect();
    let text = std::fs::read_to_string(&obs).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let ie = header.split(',').position(|h| h == "exposure").unwrap();
    let subset: Vec<&str> = std::iter::once(header)
        .chain(lines.filter(|l| used_set.contains(l.split(',').nth(ie).unwrap_or(""))))
        .collect();
    let obs_subset = d.join("observations-recorded.csv");
    std::fs::write(&obs_subset, subset.join("\n") + "\n").unwrap();
    // The recorded configuration states no tolerance of the nominal system, the scenario's
    // `[nominal]` does: its fixed parameters (elevation zero offset, k3) would be consider
    // parameters in the folder's calibration only. Taken as exact in both.
    let (reference, _) = calibrate(
        &emitted,
        &cps,
        &obs_subset,
        Some(&tau),
        &d.join("report-emit"),
        &["--fixed-exact"],
    );
    let mut worst = (0.0f64, "");
    let mut sum_sq = 0.0;
    for (name, _) in calib_truth::truth(&scenario) {
        let (_, v, s) = param(&cal, name);
        // (Both in podd's pixel convention: one convention everywhere.)
        let (_, r, rs) = param(&reference, name);
        let dz = (v - r) / s;
        eprintln!(
            "{name:22} recording {v:>12.6} ± {s:>9.6}  emit {r:>12.6} ± {rs:>9.6}  Δ {dz:+.2}σ"
        );
        sum_sq += dz * dz;
        if dz.abs() > worst.0.abs() {
            worst = (dz, name);
        }
        assert!((s / rs - 1.0).abs() < 0.1, "{name}: σ {s} vs emitted {rs}");
    }
    eprintln!(
        "recording − emit: RMS {:.2}σ, worst {} {:+.2}σ",
        (sum_sq / 14.0).sqrt(),
        worst.1,
        worst.0
    );
    // Live host timing (the encoders' SYNC receive times on a loaded host) is not emit's
    // emulated one, so the two may differ — by a small fraction of the calibration's σ
    // (measured over runs: RMS 0.01–0.03σ, worst ≤ 0.07σ).
    assert!(
        worst.0.abs() < 0.3,
        "{}: recording {:+.2}σ from the emitted folder's",
        worst.1,
        worst.0
    );
}

#[test]
fn a_file_that_is_not_a_daemon_recording_is_refused_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cps = d.join("cp.csv");
    let obs = d.join("obs.csv");
    std::fs::write(&cps, "id,lat_deg,lon_deg,h_m\nA,30.5,114.3,50\n").unwrap();
    std::fs::write(&obs, "exposure,point_id,u_px,v_px\n0,A,10,10\n").unwrap();
    let run = |data: &Path| {
        let o = podctl(&[
            "--data".as_ref(),
            data.as_os_str(),
            "--control-points".as_ref(),
            cps.as_os_str(),
            "--observations".as_ref(),
            obs.as_os_str(),
            "--out".as_ref(),
            d.join("c.toml").as_os_str(),
            "--report".as_ref(),
            d.join("r").as_os_str(),
        ]);
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };

    // An MCAP file without the daemon's configuration (podd.config metadata without config.toml).
    let mut rc = podd::record::writer::RecorderConfig::new(d.join("bare"));
    rc.prefix = "bare".into();
    let mut r = podd::record::writer::Recorder::create_at(rc, 1_767_484_800).unwrap();
    for i in 0..3 {
        r.write_tick(1_000_000_000 + i * 100_000_000).unwrap();
    }
    let bare = r.current_path().unwrap().to_path_buf();
    r.finish().unwrap();
    let err = run(&bare);
    eprintln!("{err}");
    assert!(err.contains(&bare.display().to_string()) && err.contains("config.toml"), "{err}");

    // Not an MCAP file at all.
    let junk = d.join("junk.mcap");
    std::fs::write(&junk, b"this is not an mcap recording\n").unwrap();
    let err = run(&junk);
    eprintln!("{err}");
    assert!(err.contains(&junk.display().to_string()) && err.contains("not an MCAP"), "{err}");

    // A folder with neither recordings nor a scenario.toml.
    let empty = d.join("empty");
    std::fs::create_dir(&empty).unwrap();
    let err = run(&empty);
    eprintln!("{err}");
    assert!(err.contains(&empty.display().to_string()) && err.contains("scenario.toml"), "{err}");
}

//! `podd --config` against podsim's zooming VISCA camera on a pty (`[devices.camera]`): the
//! tower-crane rig of `runtime_common` with a `[camera.zoom]` added (17–340 mm, steps and a
//! ramp, podsim's 8 ms processing time with 2 ms jitter) and podd's configuration given the
//! camera device and a lens table sampled from podsim's lens.
//!
//! `daemon_polls_the_zoom_camera_and_eos_follow_the_lens`: HEALTH shows the camera (ok, zoom
//! position, f, counts); the EOs are not `zoom_stale`; each EO's interior f is podsim's true f
//! at its mid-exposure (`truth/zoom.csv`) within 3σ of the EO's own f σ (at most 1 % beyond,
//! none beyond 5σ); the EOs span the zoom range; the recording replays every EO byte for byte.
//!
//! `live_rig_polls_the_zoom_camera`: the live rig (`podd --scenario zoom-perfect`,
//! `podd_rig::live`) with perfect sensors polls podsim's camera on its pty: the EOs are not
//! `zoom_stale`, their f is the true f within 3σ (at most 1 % beyond, none beyond 5σ) at every
//! zoom step and while zooming, and the located points within 5σ of the control points (figures
//! per zoom state printed).
//!
//! The two run one at a time (podsim's run keeps one stop flag per process).
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use runtime_common::*;

/// podsim runs one at a time in a process.
static ONE_RUN: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Scenario seconds podsim runs.
const RUN_S: f64 = 20.0;
/// Lens-table node spacing for the test, counts: every 8th node of the rig's 8-count table
/// (257 nodes). The steps land on it; in between, the table's interpolation-error estimate is
/// part of the EO's f σ.
const NODE_STRIDE: usize = 8;

/// The tower-crane scenario with a zoom camera: 3 s at 17 mm, steps to 0x1000, 0x2800, 0x4000
/// (340 mm) at 3, 6, 9 s (full speed, 4096 counts/s: 1 s or less each), then a ramp back to
/// the wide end at 2048 counts/s from 12 s (8 s).
fn zoom_scenario(d: &Path) -> podsim::scenario::Scenario {
    let base =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/tower-crane.toml");
    let mut text = std::fs::read_to_string(base).unwrap();
    text.push_str(
        r#"
[camera.zoom]
reply_latency_us = 8000.0
reply_jitter_us = 2000.0
host_poll_hz = 20.0

[[camera.zoom.program]]
at_s = 3.0
position = 4096

[[camera.zoom.program]]
at_s = 6.0
position = 10240

[[camera.zoom.program]]
at_s = 9.0
position = 16384

[[camera.zoom.program]]
at_s = 12.0
position = 0
speed_per_s = 2048.0
"#,
    );
    let path = d.join("tower-crane-zoom.toml");
    std::fs::write(&path, text).unwrap();
    let mut s = podsim::scenario::Scenario::load(path.to_str().unwrap()).unwrap();
    s.transports.camera_link = d.join("camera").to_string_lossy().into_owned();
    s
}

/// `[devices.camera]` on podsim's camera pty with its documented minimum processing time, and
/// the lens table (`[[lens.node]]`) sampled from podsim's lens. No `reply_jitter_ns`: the
/// emulated camera shares this (possibly loaded) host, so its reply comes later than its stated
/// jitter whenever its thread waits for a core (`podd_rig::config::for_live_rig`).
fn camera_config(d: &Path, s: &podsim::scenario::Scenario) -> String {
    let z = s.camera.zoom.as_ref().unwrap();
    let zc = podd_rig::config::zoom_config(s).unwrap();
    let link = match &s.transports.camera_udp {
        Some(a) => format!("udp = \"{a}\""),
        None => format!("path = \"{}\"", d.join("camera").display()),
    };
    let mut t = format!(
        "\n[devices.camera]\n{link}\nbaud = {}\npoll_hz = 20.0\nreply_latency_ns = {}\n",
        z.baud,
        (z.reply_latency_us * 1e3).round() as i64,
    );
    for n in zc.lens.nodes().iter().step_by(NODE_STRIDE) {
        let b = n.distortion;
        let _ = write!(
            t,
            "\n[[lens.node]]\nposition = {}\nfocal_length_px = {:?}\nprincipal_point_offset_px = [{:?}, {:?}]\ndistortion = {{ k1 = {:?}, k2 = {:?}, k3 = {:?}, p1 = {:?}, p2 = {:?} }}\n",
            n.position,
            n.focal_length_px,
            n.principal_point_offset_px[0],
            n.principal_point_offset_px[1],
            b.k1,
            b.k2,
            b.k3,
            b.p1,
            b.p2,
        );
    }
    t
}

/// Every EO and HEALTH a `?WATCH` client reads until podsim's run ends, or `limit` has passed
/// (a backstop for a run that never ends: the tests' figures come from what was read).
fn eos_and_healths_until_done(
    c: &mut Client,
    sim: &Sim,
    limit: Duration,
) -> (Vec<serde_json::Value>, Vec<serde_json::Value>) {
    let (mut eos, mut healths) = (Vec::new(), Vec::new());
    let t0 = Instant::now();
    while !sim.thread.as_ref().unwrap().is_finished() && t0.elapsed() < limit {
        let v = c.next();
        match v["class"].as_str() {
            Some("EO") => eos.push(v),
            Some("HEALTH") => healths.push(v),
            _ => {}
        }
    }
    (eos, healths)
}

#[test]
fn daemon_polls_the_zoom_camera_and_eos_follow_the_lens() {
    daemon_against_podsims_camera(false);
}

/// The same over VISCA over IP: podsim serves the camera on a UDP port (`serve_udp`), podd's
/// `[devices.camera] udp` sends each inquiry in a datagram (payload type 0110, sequence
/// numbers after a RESET) and reads the reply datagrams.
#[test]
fn daemon_polls_a_visca_over_ip_camera() {
    daemon_against_podsims_camera(true);
}

fn daemon_against_podsims_camera(udp: bool) {
    let _one = ONE_RUN.lock().unwrap_or_else(|p| p.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let mut s = zoom_scenario(d);
    if udp {
        // A free port: bound by the OS, released, then bound by podsim.
        let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        s.transports.camera_udp = Some(format!("127.0.0.1:{port}"));
    }
    let pitch_mm = s.camera.pixel_pitch_um * 1e-3;
    let port = free_port();
    let extra = camera_config(d, &s);
    let cfg = write_config(d, port, |t| t + &extra);
    let mut sim = start_podsim_scenario(d, s, RUN_S);
    let podd = start_podd(d, &cfg, &[]);
    let mut c = Client::connect(port);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);

    // Every EO and HEALTH until podsim's run ends (60 s: the run's 20 s and the daemon's start
    // many times over on a loaded machine).
    let (eos, healths) = eos_and_healths_until_done(&mut c, &sim, Duration::from_secs(60));
    sim.join();
    let log = podd.log_text();
    assert!(log.contains("camera: open"), "camera not opened:\n{log}");

    // HEALTH: the camera, delivering, with its reading and counters. A report while the run
    // was on (the last few come after podsim stopped answering).
    let cam_of = |h: &serde_json::Value| {
        h["devices"].as_array().unwrap().iter().find(|d| d["name"] == "camera").cloned()
    };
    let on: Vec<serde_json::Value> = healths
        .iter()
        .filter_map(cam_of)
        .filter(|c| c["ok"] == true && c["camera"]["zoom_position"].is_u64())
        .collect();
    assert!(!on.is_empty(), "no HEALTH with the camera ok: {healths:?}");
    let last = on.last().unwrap();
    eprintln!("HEALTH camera: {last}");
    let cam = &last["camera"];
    let (inq, rep) = (cam["inquiries"].as_u64().unwrap(), cam["replies"].as_u64().unwrap());
    // 20 Hz polls for most of the 20 s run: hundreds of replies. Bound: a quarter of the poll
    // rate over 10 s (a loaded machine delays the poll timer, never the camera's answers).
    assert!(rep >= 50 && rep <= inq, "{cam}");
    // Every reply pairs with an inquiry; a loss is one inquiry in flight when podsim stopped.
    assert!(inq - rep <= 3 + cam["timeouts"].as_u64().unwrap(), "{cam}");
    assert_eq!(cam["errors"].as_u64(), Some(0), "{cam}");
    assert!(cam["focal_length_mm"].as_f64().unwrap() >= 16.9, "{cam}");
    assert!(last["rate_hz"].as_f64().unwrap() > 5.0, "{last}");

    // The EOs against the lens truth at their mid-exposure.
    let z = Csv::load(&sim.truth.join("zoom.csv"));
    let (ck, ct, cf, cz, cr) = (
        z.col("kind"),
        z.col("t_gps_ns"),
        z.col("f_mm"),
        z.col("zoom_position"),
        z.col("zoom_rate_per_s"),
    );
    let truth: Vec<(i64, f64, f64, f64)> = z
        .rows
        .iter()
        .filter(|r| r[ck] == "exposure")
        .map(|r| {
            (
                r[ct].parse().unwrap(),
                r[cf].parse().unwrap(),
                r[cz].parse().unwrap(),
                r[cr].parse().unwrap(),
            )
        })
        .collect();
    let (mut matched, mut stale, mut moving, mut beyond_3) = (0, 0, 0, 0);
    let (mut f_min, mut f_max, mut worst) = (f64::INFINITY, 0.0f64, 0.0f64);
    for e in &eos {
        let reasons: Vec<&str> = e["flags"]["reasons"]
            .as_array()
            .map(|a| a.iter().filter_map(|r| r.as_str()).collect())
            .unwrap_or_default();
        let t = e["gps_ns"].as_i64().unwrap();
        // 25 fps: exposures 40 ms apart; the EO's time is within µs of its exposure's.
        let Some(&(_, f_true, z_true, rate)) = truth.iter().find(|x| (x.0 - t).abs() < 1_000_000)
        else {
            continue;
        };
        matched += 1;
        if reasons.contains(&"zoom_stale") {
            stale += 1;
            continue;
        }
        let i = &e["interior"];
        let f_mm =
            i["focal_length_px"].as_f64().unwrap_or_else(|| panic!("no interior: {e}")) * pitch_mm;
        let sigma_mm = i["sigma"]["focal_length_px"].as_f64().unwrap() * pitch_mm;
        let err = (f_mm - f_true).abs();
        // The EO's own f σ (1e-6 of f for the truth file's printed digits): beyond 3σ on at
        // most 1 % of the EOs (a 1σ figure, hundreds of EOs), never beyond 5σ.
        let bound = 3.0 * sigma_mm + 1e-6 * f_true;
        beyond_3 += usize::from(err > bound);
        assert!(
            err <= 5.0 / 3.0 * bound,
            "EO at {t}: f {f_mm:.4} mm vs true {f_true:.4} mm (zoom {} vs {z_true:.1}, rate {rate}), σ {sigma_mm:.4} mm",
            i["zoom_position"]
        );
        worst = worst.max(err / bound);
        f_min = f_min.min(f_true);
        f_max = f_max.max(f_true);
        moving += usize::from(rate != 0.0);
    }
    eprintln!(
        "{} EOs, {matched} matched to the truth, {stale} zoom_stale, {moving} while the lens moved; \
         true f {f_min:.1} … {f_max:.1} mm; largest |Δf| / 3σ {worst:.3}; {beyond_3} beyond 3σ",
        eos.len()
    );
    // 25 fps over most of the run.
    assert!(matched >= 200, "{matched} EOs matched");
    assert!(beyond_3 * 100 <= matched, "{beyond_3} of {matched} EOs with f beyond 3σ");
    // A sample every 50 ms and EOs wait 500 ms for the one after their mid-time: a stale zoom
    // takes a host stall of > 250 ms (five polls, `max_gap_ns`). At most 1 % on a loaded host.
    assert!(stale * 100 <= matched, "{stale} of {matched} EOs zoom_stale");
    assert!(f_min < 17.5 && f_max > 339.0, "the run spans the zoom range: {f_min} … {f_max}");
    assert!(moving >= 50, "{moving} EOs while zooming");

    // The recording holds the VISCA conversation (`/camera/tx`, `/camera/raw`) and replays
    // every EO, interior orientation included, byte for byte.
    let mut podd = podd;
    let status = podd.terminate();
    assert!(status.success(), "exit status {status:?}:\n{}", podd.log_text());
    let rec = d.join("recordings");
    let files: Vec<_> = std::fs::read_dir(&rec).unwrap().map(|e| e.unwrap().path()).collect();
    let r = podd::record::reader::read_file(&files[0]).unwrap();
    let count = |topic: &str| r.messages.iter().filter(|m| m.topic == topic).count();
    let (tx, raw) = (count("/camera/tx"), count("/camera/raw"));
    eprintln!("recording: /camera/tx {tx}, /camera/raw {raw}, /eo {}", count("/eo"));
    assert!(tx as u64 >= rep && raw > 0, "{tx} {raw}");
    let report = podd::record::replay::replay_recording(&rec).unwrap();
    eprintln!("replay: {} events, eo {:?}", report.events, report.eo);
    assert!(report.eo.recorded >= 200 && report.eo.identical(), "{:?}", report.eo);
}

/// Live seconds of the zoom-perfect scenario: its four steps (17 mm → 0x4000 by 16 s, each held
/// ≥ 3 s) and 5 s of the ramp back that starts at 21 s.
const LIVE_S: f64 = 26.0;

#[test]
fn live_rig_polls_the_zoom_camera() {
    let _one = ONE_RUN.lock().unwrap_or_else(|p| p.into_inner());
    let mut s = podsim::scenario::Scenario::load("zoom-perfect").unwrap();
    podd_rig::config::make_perfect(&mut s);
    let cfg = podd_rig::config::for_live_rig(podd_rig::config::from_scenario(&s, true).unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let out = podd_rig::live::run_live(s.clone(), &cfg, LIVE_S, tmp.path(), |_, _| {}).unwrap();
    let visca = out.visca.expect("a zoom camera");
    eprintln!("VISCA: {visca:?}");
    // 20 Hz for 26 s is 520 polls; a quarter of that on a loaded machine.
    assert!(visca.zoom_samples >= 130, "{visca:?}");
    assert_eq!(visca.errors + visca.bad_answers + visca.unpaired_answers, 0, "{visca:?}");
    let ev =
        podd_rig::evaluate::evaluate_observations(&s.name, &out.truth_dir, &out.eos, &cfg).unwrap();
    let states =
        podd_rig::zoom::zoom_states(&out.truth_dir, &out.eos, &ev.rows, s.camera.pixel_pitch_um)
            .unwrap();
    eprint!("{}", podd_rig::zoom::table(&states));
    let eos: usize = states.iter().map(|z| z.eos).sum();
    let stale: usize = states.iter().map(|z| z.zoom_stale).sum();
    assert!(eos >= 300, "{eos} EOs (30 fps for 26 s)");
    // As in the daemon test: a stale zoom takes a host stall of more than 250 ms.
    assert!(stale * 100 <= eos, "{stale} of {eos} EOs zoom_stale");
    for want in ["step 0x0000", "step 0x1000", "step 0x2000", "step 0x3000", "step 0x4000"] {
        let z = states.iter().find(|z| z.state == want).unwrap_or_else(|| panic!("no {want}"));
        assert!(z.observations >= 20, "{want}: {z:?}");
    }
    assert!(states.iter().any(|z| z.state == "moving" && z.observations >= 20), "{states:?}");
    for z in &states {
        // f honest: its error beyond 3σ of the EO's own f σ on at most 1 % of the EOs (a 1σ
        // figure: over hundreds of EOs a few may pass 3σ) and never beyond 5σ. At rest on
        // the lens table's nodes the σ is ~0 and the f exact (1e-9 of f: float rounding).
        assert!(z.f_beyond_3_sigma * 100 <= z.eos, "{}: {z:?}", z.state);
        assert!(
            z.max_f_error_over_sigma <= 5.0 || z.max_f_rel_error < 1e-9,
            "{}: f off by {:.2e} (rel), {:.2} σ",
            z.state,
            z.max_f_rel_error,
            z.max_f_error_over_sigma
        );
        // The located points inherit the f's error/σ while the lens moves (a start or stop
        // between two readings: the speed-change bound), 3-D error over the horizontal σ:
        // measured 1.3–1.7 in this 26 s run, up to 4.1 in a 38 s one (whose EOs were all within
        // the report's Mahalanobis hazard bound), 1.3–1.8 at rest.
        assert!(z.max_error_over_sigma < 5.0, "{}: {z:?}", z.state);
    }
}

/// VISCA over IP with the camera going away and coming back: podsim's IP camera closes its
/// port at 8 s for 3 s (`udp_outages`, a camera block rebooting) and reopens it on the same
/// port; podd polls zoom and focus (`poll_focus`). HEALTH reports the camera lost (not ok)
/// during the outage and ok again after, with its reply count growing; the EOs whose
/// mid-exposure lies in the outage are flagged `zoom_stale` (never extrapolated silently); after
/// the restart podd resumes (a new socket, RESET, sequence numbers from 0) and the EOs carry a
/// fresh zoom (and focus) again.
///
/// Bounds from physics: the last zoom reply before the outage was sampled before 8.0 s, so an
/// exposure at mid-time ≥ 8.0 s + `max_extrapolation_ns` (100 ms) has no sample within the
/// extrapolation limit before it, and none after it before 11.0 s: all of those up to 11.0 s are
/// stale (this cannot depend on the host's load). podd's back-off while the camera stays away
/// doubles from 100 ms to at most 5 s, so it has sent its RESET again by 11.0 + 5 s; with
/// 3 s of slack for a loaded host (a stalled poll timer, the EO's 500 ms wait) the EOs from
/// 19 s on must be fresh (at most 1 % stale, as the steady test allows), 5 s of 25 fps EOs.
#[test]
fn daemon_rides_out_a_visca_over_ip_camera_restart() {
    let _one = ONE_RUN.lock().unwrap_or_else(|p| p.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let mut s = zoom_scenario(d);
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    s.transports.camera_udp = Some(format!("127.0.0.1:{port}"));
    let (down_s, up_s, run_s) = (8.0, 11.0, 24.0);
    s.camera.zoom.as_mut().unwrap().udp_outages = vec![[down_s, up_s - down_s]];
    let start_gps = s.start_gps_ns();
    let tcp = free_port();
    let extra =
        camera_config(d, &s).replace("poll_hz = 20.0\n", "poll_hz = 20.0\npoll_focus = true\n");
    let cfg = write_config(d, tcp, |t| t + &extra);
    let mut sim = start_podsim_scenario(d, s, run_s);
    let podd = start_podd(d, &cfg, &[]);
    let mut c = Client::connect(tcp);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);
    // 80 s: the 24 s run, the 5 s back-off cap after the outage and the daemon's start, many
    // times over on a loaded machine.
    let (eos, healths) = eos_and_healths_until_done(&mut c, &sim, Duration::from_secs(80));
    sim.join();
    let log = podd.log_text();
    assert!(log.contains("camera lost"), "the camera's loss not logged:\n{log}");

    // HEALTH: ok, then lost, then ok again with more replies.
    let cams: Vec<serde_json::Value> = healths
        .iter()
        .filter_map(|h| {
            h["devices"].as_array().unwrap().iter().find(|d| d["name"] == "camera").cloned()
        })
        .collect();
    let first_ok = cams.iter().position(|c| c["ok"] == true).expect("camera never ok");
    let lost = first_ok
        + cams[first_ok..]
            .iter()
            .position(|c| c["ok"] == false)
            .unwrap_or_else(|| panic!("HEALTH never reported the camera lost: {cams:?}"));
    let back = lost
        + cams[lost..]
            .iter()
            .position(|c| c["ok"] == true)
            .unwrap_or_else(|| panic!("HEALTH never reported the camera back: {cams:?}"));
    let replies = |c: &serde_json::Value| c["camera"]["replies"].as_u64().unwrap_or(0);
    let last = cams.last().unwrap();
    eprintln!("HEALTH camera lost: {}\nback: {}\nlast: {last}", cams[lost], cams[back]);
    assert!(replies(last) > replies(&cams[lost]) + 50, "no replies after the restart: {last}");
    assert!(last["camera"]["focus_position"].is_u64(), "no focus in HEALTH: {last}");
    assert!(last["camera"]["focus_replies"].as_u64().unwrap_or(0) >= 50, "{last}");

    // The EOs by their mid-exposure time into the run.
    let (mut in_outage, mut in_outage_stale, mut after, mut after_stale, mut before) =
        (0, 0, 0, 0, 0);
    for e in &eos {
        let t_s = (e["gps_ns"].as_i64().unwrap() - start_gps) as f64 * 1e-9;
        let stale =
            e["flags"]["reasons"].as_array().is_some_and(|a| a.iter().any(|r| r == "zoom_stale"));
        if t_s >= down_s + 0.1 && t_s < up_s {
            in_outage += 1;
            in_outage_stale += usize::from(stale);
        } else if t_s >= up_s + 8.0 {
            after += 1;
            after_stale += usize::from(stale);
            if !stale {
                let i = &e["interior"];
                assert!(i["focal_length_px"].is_f64(), "a fresh EO without interior: {e}");
                assert!(i["focus_position"].is_f64(), "a fresh EO without focus: {e}");
            }
        } else if t_s < down_s - 1.0 && t_s > 3.0 {
            before += usize::from(!stale);
        }
    }
    eprintln!(
        "{} EOs: before the outage {before} fresh; in it {in_outage} ({in_outage_stale} zoom_stale); \
         from {} s {after} ({after_stale} zoom_stale)",
        eos.len(),
        up_s + 8.0
    );
    assert!(before >= 50, "{before} fresh EOs before the outage");
    // 25 fps over 2.9 s: ≈ 72; a loaded host may delay, never invent, EOs.
    assert!(in_outage >= 40, "{in_outage} EOs in the outage");
    assert_eq!(in_outage_stale, in_outage, "an EO in the outage not flagged zoom_stale");
    assert!(after >= 60, "{after} EOs after the restart");
    assert!(after_stale * 100 <= after, "{after_stale} of {after} EOs stale after the restart");
    let mut podd = podd;
    let status = podd.terminate();
    assert!(status.success(), "exit status {status:?}:\n{}", podd.log_text());
    // The recording (both inquiries of each poll on /camera/tx, the replies on /camera/raw,
    // the outage included) replays every EO, focus and stale flags included, byte for byte.
    let report = podd::record::replay::replay_recording(&d.join("recordings")).unwrap();
    eprintln!("replay: {} events, eo {:?}", report.events, report.eo);
    assert!(report.eo.recorded >= 300 && report.eo.identical(), "{:?}", report.eo);
}

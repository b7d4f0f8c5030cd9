//! `podd --config` as a daemon against podsim's live tower-crane rig (see `runtime_common`):
//!
//! * `run_against_podsim_end_to_end`: a fake NOTIFY_SOCKET sees READY=1, STATUS= lines and
//!   WATCHDOG=1 at half of WATCHDOG_USEC; `gpspipe -w` and the Python `gps` client read TPV
//!   (mode 3) and ATT; EO messages stream; `?LOCATE` for frames with control points answers
//!   TARGET within a few σ of the surveyed point; a real `chronyd -x` lists podd's SOCK source
//!   as reachable; SIGHUP with a bad file keeps running, SIGHUP with a changed GNSS baud reopens
//!   only the GNSS port; SIGTERM sends STOPPING=1, exits 0, removes the socket; the recording has
//!   a footer, opens with the Python `mcap` reader and replays /eo bit for bit and every
//!   `/locate` request as it was answered.
//! * `stuck_client_and_kill_9`: a client that never reads does not delay EO delivery to another
//!   client (inter-arrival gaps compared before/after it connects) and loses messages (its
//!   dropped count > 0); then `kill -9` loses ≤ 1 s of recording.
#![allow(clippy::unwrap_used)]

mod chronyd_common;
mod runtime_common;

use std::io::Write;
use std::process::Command;
use std::time::{Duration, Instant};

use chronyd_common::{chronyc, start_chronyd};
use runtime_common::*;

fn run_tool(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

#[test]
fn run_against_podsim_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (_chronyd, _refsock, cmd_sock) = start_chronyd(d);
    let port = free_port();
    let cfg = write_config(d, port, |t| t.replace("# chrony_sock", "chrony_sock"));
    let notify = NotifyLog::bind(d.join("notify.sock"));
    let mut sim = start_podsim(d, 24.0);
    let t_start = Instant::now();
    let podd = start_podd(
        d,
        &cfg,
        &[
            ("NOTIFY_SOCKET", notify.path.display().to_string()),
            ("WATCHDOG_USEC", "2000000".into()),
        ],
    );

    // READY=1 once the POS, GNSS and CAN are open.
    let ready = notify.wait_for("READY=1", 0, Duration::from_secs(15));
    assert!(ready.is_some(), "no READY=1; log:\n{}", podd.log_text());
    let log = podd.log_text();
    for dev in ["pos: open", "gnss: open", "can: up"] {
        assert!(log.contains(dev), "{dev} not logged before READY:\n{log}");
    }
    eprintln!("READY=1 after {:.2} s", t_start.elapsed().as_secs_f64());

    // gpspipe -w.
    let gp = run_tool(Command::new("timeout").args([
        "20",
        "gpspipe",
        "-w",
        "-n",
        "40",
        &format!("127.0.0.1:{port}"),
    ]));
    eprintln!(
        "gpspipe -w -n 40 (first lines):\n{}",
        gp.lines().take(8).collect::<Vec<_>>().join("\n")
    );
    let lines: Vec<serde_json::Value> =
        gp.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    assert!(
        lines.iter().any(|v| v["class"] == "TPV" && v["mode"] == 3 && v["lat"].is_f64()),
        "no 3-D TPV from gpspipe:\n{gp}"
    );
    assert!(lines.iter().any(|v| v["class"] == "ATT" && v["heading"].is_f64()), "no ATT:\n{gp}");
    let tpv = lines.iter().find(|v| v["class"] == "TPV" && v["mode"] == 3).unwrap();
    // The rig is near 30.53° N 114.36° E, ~90 m ellipsoidal (50 m ground + 40 m).
    assert!((tpv["lat"].as_f64().unwrap() - 30.5283).abs() < 0.01, "{tpv}");
    assert!((tpv["lon"].as_f64().unwrap() - 114.3572).abs() < 0.01, "{tpv}");

    // Python gps client.
    let script = format!(
        r#"
import gps
s = gps.gps(host="127.0.0.1", port={port}, mode=gps.WATCH_ENABLE | gps.WATCH_JSON)
seen = set()
for _ in range(400):
    r = s.next()
    c = r.get("class")
    if c == "TPV" and r.get("mode") == 3:
        seen.add("TPV")
    if c == "ATT" and "heading" in r:
        seen.add("ATT")
    if seen == {{"TPV", "ATT"}}:
        break
print("SEEN", " ".join(sorted(seen)))
"#
    );
    let py = run_tool(Command::new("timeout").args(["20", "/usr/bin/python3", "-c", &script]));
    assert!(py.contains("SEEN ATT TPV"), "python gps client: {py}");

    // EOs, with the rate of TPVs limited to tpv_rate_hz = 10.
    let mut c = Client::connect(port);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);
    let (mut eos, mut tpvs) = (Vec::new(), 0);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(3) {
        let v = c.next();
        match v["class"].as_str() {
            Some("EO") => eos.push(v),
            // The POS's (the GNSS receiver's own TPVs come once a fix, 1 Hz).
            Some("TPV") if v["device"] == d.join("pos").display().to_string().as_str() => tpvs += 1,
            _ => {}
        }
    }
    eprintln!("in 3 s: {} EO, {tpvs} TPV", eos.len());
    assert!(eos.len() >= 50, "25 fps camera: {} EOs in 3 s", eos.len());
    assert!((20..=40).contains(&tpvs), "TPV at ~10 Hz: {tpvs} in 3 s");

    // CLOCK and HEALTH.
    let health = c.until("HEALTH", 200);
    eprintln!("HEALTH: {health}");
    assert!(health["status"].as_str().unwrap().contains("pos ok"), "{health}");
    // Timing monitors: the loop's delay after each datum's own time, and the SYNC against
    // the example's [clock.sync_grid] period. No bound on the delays (they measure this host's
    // load); the figures must be well-formed and the SYNC stream seen at its period.
    let dev = |n: &str| {
        health["devices"].as_array().unwrap().iter().find(|d| d["name"] == n).cloned().unwrap()
    };
    for n in ["pos", "can"] {
        let l = &dev(n)["latency"];
        eprintln!("{n} latency: {l}");
        let f = |k: &str| l[k].as_f64().unwrap_or_else(|| panic!("{n} latency.{k}: {health}"));
        assert!(f("samples") > 0.0 && f("p50_us") <= f("p99_us") && f("p99_us") <= f("max_us"));
        assert!(f("max_us") <= f("max_ever_us"), "{l}");
    }
    let sync = &dev("can")["sync"];
    eprintln!("can sync: {sync}");
    let grid_period_us = good_period_us(&std::fs::read_to_string(&cfg).unwrap());
    assert_eq!(sync["period_us"].as_f64(), Some(grid_period_us), "{sync}");
    // One report interval (≈ 1 s) of SYNC at 5 ms: about 200, whatever was missed.
    let seen = sync["syncs"].as_u64().unwrap() + sync["missed"].as_u64().unwrap();
    assert!(seen as f64 > 0.5e6 / grid_period_us, "{sync}");
    let clock = c.until("CLOCK", 200);
    eprintln!("CLOCK: {clock}");
    assert_ne!(clock["sources"][0]["state"], "unsynced");
    // The example's [clock.sync_grid]: podsim's GPS-locked SYNCs time the host clock, and the
    // host source answers with the grid's σ (µs: the SYNCs' 1 µs jitter allowance and the
    // line's drift between bucket minima), not the POS envelope's 100 µs latency σ.
    let sources = clock["sources"].as_array().unwrap();
    let grid = sources.iter().find(|s| s["name"] == "sync_grid").expect("sync_grid source");
    assert_eq!(grid["state"], "locked", "{clock}");
    let host_sigma_ns = clock["sources"][0]["sigma_ns"].as_f64().unwrap();
    assert!(host_sigma_ns < 20_000.0, "host σ {host_sigma_ns} ns: {clock}");

    // Bad file on SIGHUP: logged with key and line, the daemon keeps running.
    let good = std::fs::read_to_string(&cfg).unwrap();
    let bad = good.replace("baud = 115200", "baud = 115201");
    let bad_line = bad.lines().position(|l| l.starts_with("baud = 115201")).unwrap() + 1;
    std::fs::write(&cfg, &bad).unwrap();
    let n0 = notify.len();
    podd.signal("-HUP");
    assert!(notify.wait_for("RELOADING=1", n0, Duration::from_secs(5)).is_some());
    assert!(notify.wait_for("READY=1", n0, Duration::from_secs(5)).is_some());
    let log = podd.log_text();
    assert!(
        log.contains("reload failed")
            && log.contains("devices.gnss.baud")
            && log.contains(&format!(":{bad_line}:")),
        "bad reload not reported with key and line:\n{log}"
    );
    // A changed GNSS baud: only the GNSS port is reopened.
    std::fs::write(&cfg, good.replace("baud = 115200", "baud = 9600")).unwrap();
    let n1 = notify.len();
    podd.signal("-HUP");
    assert!(notify.wait_for("RELOADING=1", n1, Duration::from_secs(5)).is_some());
    assert!(notify.wait_for("READY=1", n1, Duration::from_secs(5)).is_some());
    std::thread::sleep(Duration::from_millis(500));
    let log = podd.log_text();
    assert_eq!(log.matches("reopening device gnss").count(), 1, "{log}");
    assert_eq!(log.matches("reopening device pos").count(), 0, "{log}");
    assert_eq!(log.matches("reopening device can").count(), 0, "{log}");
    assert!(log.matches("gnss: open").count() >= 2, "gnss not reopened:\n{log}");

    // chrony: podd's source reachable.
    std::thread::sleep(Duration::from_secs(4));
    let sources = chronyc(&cmd_sock, &["sources"]);
    eprintln!("chronyc sources:\n{sources}");
    let row = sources.lines().find(|l| l.contains("PODD")).unwrap_or_else(|| panic!("{sources}"));
    // Columns: MS Name Stratum Poll Reach LastRx …; Reach is an octal register, 0 = never.
    let reach = row.split_whitespace().nth(4).unwrap();
    assert_ne!(u32::from_str_radix(reach, 8).unwrap(), 0, "PODD not reached: {row}");

    // LOCATE after podsim has finished (its truth files are complete); EOs stay in the store.
    sim.join();
    let truth = &sim.truth;
    let exposures = Csv::load(&truth.join("exposures.csv"));
    let obs = Csv::load(&truth.join("observations.csv"));
    let cps = Csv::load(&truth.join("control_points.csv"));
    let (ei, em) = (exposures.col("index"), exposures.col("mid_gps_ns"));
    let mid_of = |idx: &str| -> Option<i64> {
        exposures.rows.iter().find(|r| r[ei] == idx).map(|r| r[em].parse().unwrap())
    };
    // Every EO seen on the stream so far, by time.
    let mut all_eos = eos.clone();
    c.send(r#"?POLL;"#);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(1) {
        let v = c.next();
        if v["class"] == "EO" {
            all_eos.push(v);
        }
    }
    let (oe, op, ou, ov) =
        (obs.col("exposure"), obs.col("point_id"), obs.col("u_obs_px"), obs.col("v_obs_px"));
    let (ci, clat, clon, ch) =
        (cps.col("id"), cps.col("lat_deg"), cps.col("lon_deg"), cps.col("h_m"));
    // A client that does not watch (a watcher also gets every TARGET broadcast).
    let mut loc = Client::connect(port);
    let mut located = 0;
    let mut last_frame = None;
    for r in &obs.rows {
        if located == 5 {
            break;
        }
        let Some(mid) = mid_of(&r[oe]) else { continue };
        let Some(eo) =
            all_eos.iter().find(|e| (e["gps_ns"].as_i64().unwrap() - mid).abs() < 1_000_000)
        else {
            continue;
        };
        let frame = eo["frame"].as_u64().unwrap();
        // podsim's pixels (outer-corner origin) in podd's convention (top-left pixel centre).
        let (u, v) = podd_rig::config::podd_pixel(r[ou].parse().unwrap(), r[ov].parse().unwrap());
        loc.send(&format!(r#"?LOCATE={{"frame":{frame},"u":{u},"v":{v}}};"#));
        let t = loc.until("TARGET", 5);
        assert_eq!(t["frame"].as_u64(), Some(frame));
        let cp = cps.rows.iter().find(|x| x[ci] == r[op]).unwrap();
        let (lat, lon, h): (f64, f64, f64) =
            (cp[clat].parse().unwrap(), cp[clon].parse().unwrap(), cp[ch].parse().unwrap());
        let dn = (t["lat"].as_f64().unwrap() - lat).to_radians() * 6_378_137.0;
        let de =
            (t["lon"].as_f64().unwrap() - lon).to_radians() * 6_378_137.0 * lat.to_radians().cos();
        let s = &t["sigma_neu_m"];
        let (sn, se) = (s[0].as_f64().unwrap(), s[1].as_f64().unwrap());
        eprintln!(
            "TARGET frame {frame} point {}: dN {dn:+.3} m dE {de:+.3} m (σ {sn:.3}/{se:.3} m), h {:.2} vs {h:.2}",
            r[op],
            t["altHAE"].as_f64().unwrap()
        );
        assert!(dn.abs() < 5.0 * sn && de.abs() < 5.0 * se, "target off truth by > 5σ: {t}");
        located += 1;
        last_frame = Some(frame);
    }
    assert!(located >= 3, "only {located} observations could be located");
    // Pixels off the image (issue 13: 5000,5000 and −50,2000 gave confident targets) are
    // refused by the daemon's locate path, naming the image size, for every client.
    let frame = last_frame.expect("a located frame");
    for (u, v) in [(5000.0, 5000.0), (-50.0, 2000.0)] {
        loc.send(&format!(r#"?LOCATE={{"frame":{frame},"u":{u},"v":{v}}};"#));
        let e = loc.until("ERROR", 5);
        let m = e["message"].as_str().unwrap();
        assert!(m.contains("outside the") && m.contains('×') && m.contains("image"), "{e}");
    }
    // An unknown frame is an ERROR.
    loc.send(r#"?LOCATE={"frame":99999999,"u":10,"v":10};"#);
    let e = loc.until("ERROR", 5);
    assert!(e["message"].as_str().unwrap().contains("no EO"), "{e}");

    // Watchdog: WATCHDOG_USEC = 2 s → pings every ~1 s from the loop.
    let pings: Vec<Instant> = notify
        .messages
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, m)| m.contains("WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    let gaps: Vec<f64> = pings.windows(2).map(|w| (w[1] - w[0]).as_secs_f64()).collect();
    let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
    let max = gaps.iter().cloned().fold(0.0, f64::max);
    eprintln!("watchdog: {} pings, mean interval {mean:.3} s, max {max:.3} s", pings.len());
    assert!(pings.len() >= 10, "{} watchdog pings", pings.len());
    assert!((0.95..=1.25).contains(&mean) && max < 1.9, "watchdog mean {mean} max {max}");
    let statuses =
        notify.messages.lock().unwrap().iter().filter(|(_, m)| m.contains("STATUS=")).count();
    assert!(statuses >= 10, "{statuses} STATUS= lines");

    // An output setting on SIGHUP: the sockets are rebound (clients reconnect), the
    // recording and the devices keep running.
    let running = good.replace("baud = 115200", "baud = 9600");
    std::fs::write(&cfg, running.replace("tpv_rate_hz = 10.0", "tpv_rate_hz = 4.0")).unwrap();
    let n3 = notify.len();
    podd.signal("-HUP");
    assert!(notify.wait_for("READY=1", n3, Duration::from_secs(5)).is_some());
    let log = podd.log_text();
    assert!(log.contains("engine false, outputs true, recording false"), "{log}");
    let mut c2 = Client::connect(port);
    c2.send(r#"?WATCH={"enable":true,"json":true};"#);
    c2.send(r#"?POLL;"#);
    c2.until("POLL", 50);
    // (podsim has finished, so no new TPV; HEALTH still lists every device, none reopened.)
    let h = c2.until("HEALTH", 50);
    assert_eq!(h["devices"].as_array().unwrap().len(), 3, "{h}");
    // Each HEALTH device names its DEVICES path (podctl status joins them on it).
    c2.send(r#"?DEVICES;"#);
    let listed = c2.until("DEVICES", 50);
    let paths: Vec<&str> =
        listed["devices"].as_array().unwrap().iter().filter_map(|x| x["path"].as_str()).collect();
    for dev in h["devices"].as_array().unwrap() {
        let p = dev["path"].as_str().unwrap_or_else(|| panic!("no path in {dev}"));
        assert!(paths.contains(&p), "{p} not in DEVICES {paths:?}");
    }
    assert_eq!(podd.log_text().matches("reopening device").count(), 1);

    // SIGTERM: STOPPING=1, exit 0, socket removed, recording finished.
    let n2 = notify.len();
    let mut podd = podd;
    podd.signal("-TERM");
    assert!(notify.wait_for("STOPPING=1", n2, Duration::from_secs(5)).is_some());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = podd.child.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "podd did not exit");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "exit status {status:?}:\n{}", podd.log_text());
    assert!(!d.join("podd.sock").exists(), "unix socket not removed");

    let rec = d.join("recordings");
    let files: Vec<_> = std::fs::read_dir(&rec).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let bytes = std::fs::read(&files[0]).unwrap();
    assert!(bytes.ends_with(b"\x89MCAP0\r\n"), "no footer magic");
    let py = run_tool(Command::new("python3").args([
        "-c",
        "import sys\nfrom mcap.reader import make_reader\nr = make_reader(open(sys.argv[1], 'rb'))\ns = r.get_summary()\nn = {}\nfor sch, ch, m in r.iter_messages():\n    n[ch.topic] = n.get(ch.topic, 0) + 1\nmd = [m.name for m in r.iter_metadata()]\nprint('SUMMARY', s is not None, 'METADATA', md, 'TOPICS', sorted(n.items()))",
    ]).arg(&files[0]));
    eprintln!("python mcap: {py}");
    assert!(py.contains("SUMMARY True") && py.contains("podd.config"), "{py}");
    for topic in ["/pos/raw", "/gnss/raw", "/can/raw", "/eo", "/tick", "/locate"] {
        assert!(py.contains(&format!("('{topic}', ")), "{topic} missing: {py}");
    }
    // What a viewer sees, checked by Python's mcap reader and jsonschema: log times on UTC
    // (this run's wall clock, not 1970); every EO also on /eo/pose and /eo/fix from the first
    // one on (no wait for a leap second); every ?LOCATE on /locate as a 34-byte
    // `podd.locate.v2` record and no /target or /target/fix (the TARGETs are derived, see the
    // replay below); every /health a HEALTH object valid against its schema.
    let viewer = run_tool(Command::new("python3").args(["-c", VIEWER_CHECK]).arg(&files[0]));
    eprintln!("viewer check: {viewer}");
    let v: serde_json::Value = serde_json::from_str(viewer.trim()).expect("viewer check JSON");
    let now_s =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
    let (first_s, last_s) = (v["first_log_s"].as_f64().unwrap(), v["last_log_s"].as_f64().unwrap());
    // The run took well under 10 min; the recording ended before `now`.
    assert!(now_s - 600.0 < first_s && first_s <= last_s && last_s <= now_s + 1.0, "{v}");
    let n = |t: &str| v["counts"][t].as_u64().unwrap_or(0);
    assert!(n("/eo") > 300 && n("/eo/pose") == n("/eo") && n("/eo/fix") == n("/eo"), "{v}");
    assert!(n("/locate") >= 3 && n("/target") == 0 && n("/target/fix") == 0, "{v}");
    assert_eq!(v["locate_formats"], serde_json::json!([["podd.locate.v2", 34]]), "{v}");
    // HEALTH once a second, as sent, valid against its schema (the run is several seconds).
    assert!(n("/health") >= 3, "{v}");
    assert_eq!(v["invalid"], serde_json::json!([]), "{v}");
    // The host time comes back exactly: log time − the recorded offset.
    let r = podd::record::reader::read_file(&files[0]).unwrap();
    let offset_now = drivers::clock::sample_offset(5).offset_ns();
    // realtime may be slewed by NTP during the run (≤ 500 ppm): well under 1 s.
    assert!(
        (r.host_to_log_ns - offset_now).abs() < 1_000_000_000,
        "{} vs {offset_now}",
        r.host_to_log_ns
    );
    assert!(r.messages.iter().all(|m| m.log_time_ns as i64 - m.host_ns == r.host_to_log_ns));

    let report = podd::record::replay::replay_recording(&rec).unwrap();
    eprintln!(
        "replay: {} events, {} ticks, eo {:?}, target {:?}",
        report.events, report.ticks, report.eo, report.target
    );
    assert!(report.truncated.is_empty());
    assert!(report.eo.recorded > 300 && report.eo.identical(), "{:?}", report.eo);
    assert!(report.locate.recorded >= 3 && report.locate.identical(), "{:?}", report.locate);
    assert!(report.replayed_target_json.len() >= 3 && report.target.identical());
    assert!(report.decoded.identical(), "{:?}", report.decoded);
}

/// Python: reads a finished recording with `mcap`, validates the JSON channels that have a
/// schema with `jsonschema`, prints one JSON object.
const VIEWER_CHECK: &str = r#"
import json, sys
import jsonschema
from mcap.reader import make_reader
r = make_reader(open(sys.argv[1], "rb"))
counts, invalid, first, last, locate = {}, [], None, None, set()
for schema, channel, message in r.iter_messages(log_time_order=True):
    t = channel.topic
    counts[t] = counts.get(t, 0) + 1
    first = message.log_time if first is None else first
    last = message.log_time
    if t == "/locate":
        locate.add((channel.message_encoding, len(message.data)))
    if channel.message_encoding == "json" and schema is not None and t in ("/target", "/target/fix", "/eo/fix", "/health"):
        s = json.loads(schema.data)
        try:
            jsonschema.validate(json.loads(message.data), s)
        except jsonschema.ValidationError as e:
            invalid.append("%s: %s" % (t, e.message))
print(json.dumps({"counts": counts, "first_log_s": first / 1e9, "last_log_s": last / 1e9,
                  "invalid": invalid[:5], "locate_formats": sorted(locate)}))
"#;

/// EO arrivals at a watching client over `secs`: (host monotonic arrival − EO GPS time) per
/// EO, ns. The constant host−GPS offset cancels when two phases are compared; what remains is
/// the delivery delay.
fn eo_delays(c: &mut Client, secs: f64) -> Vec<i64> {
    let mut v = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < secs {
        let m = c.next();
        if m["class"] == "EO" {
            v.push(drivers::clock::monotonic_ns() - m["gps_ns"].as_i64().unwrap());
        }
    }
    v.sort_unstable();
    v
}

fn pct(v: &[i64], p: f64) -> i64 {
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn stuck_client_and_kill_9() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| t.replace("client_queue = 1024", "client_queue = 64"));
    let mut sim = start_podsim(d, 30.0);
    let mut podd = start_podd(d, &cfg, &[]);
    let mut a = Client::connect(port);
    a.send(r#"?WATCH={"enable":true,"json":true};"#);
    // Let the host clock settle, then measure without the stuck client.
    let _ = eo_delays(&mut a, 2.0);
    let before = eo_delays(&mut a, 4.0);

    // The stuck client: watches on the Unix socket, never reads.
    let mut stuck = std::os::unix::net::UnixStream::connect(d.join("podd.sock")).unwrap();
    stuck.write_all(b"?WATCH={\"enable\":true,\"json\":true};\n").unwrap();
    // Until its socket buffer and its 64-message queue are full, and then some.
    let mut dropped = 0;
    let mut during = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(15) {
        let m = a.next();
        match m["class"].as_str() {
            Some("EO") => {
                during.push(drivers::clock::monotonic_ns() - m["gps_ns"].as_i64().unwrap())
            }
            Some("HEALTH") => {
                dropped = m["dropped"].as_u64().unwrap();
                if dropped > 0 && t0.elapsed() > Duration::from_secs(4) {
                    break;
                }
            }
            _ => {}
        }
    }
    assert!(dropped > 0, "the stuck client never lost a message");
    let after = eo_delays(&mut a, 3.0);
    let (m0, m1) = (pct(&before, 0.5), pct(&after, 0.5));
    eprintln!(
        "EO delivery (arrival − GPS time, offset removed): without stuck client median 0 ms p95 {:+.1} ms max {:+.1} ms ({} EOs); \
         with it (after {dropped} drops) median {:+.1} ms p95 {:+.1} ms max {:+.1} ms ({} EOs)",
        (pct(&before, 0.95) - m0) as f64 * 1e-6,
        (pct(&before, 1.0) - m0) as f64 * 1e-6,
        before.len(),
        (m1 - m0) as f64 * 1e-6,
        (pct(&after, 0.95) - m0) as f64 * 1e-6,
        (pct(&after, 1.0) - m0) as f64 * 1e-6,
        after.len()
    );
    // 25 fps in both phases, and no added delay beyond scheduling noise.
    assert!(before.len() >= 90 && after.len() >= 65, "{} / {}", before.len(), after.len());
    assert!((m1 - m0).abs() < 20_000_000, "median delay moved by {} ms", (m1 - m0) / 1_000_000);
    assert!(pct(&after, 0.95) - m0 < 100_000_000);
    drop(stuck);

    // kill -9 mid-run: the recording loses ≤ 1 s.
    std::thread::sleep(Duration::from_millis(700));
    let kill_ns = drivers::clock::monotonic_ns();
    podd.child.kill().unwrap();
    podd.child.wait().unwrap();
    let rec = d.join("recordings");
    let files: Vec<_> = std::fs::read_dir(&rec).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 1);
    let r = podd::record::reader::read_file(&files[0]).unwrap();
    assert!(r.truncated.is_some(), "a killed recording has no footer");
    let last = r.messages.iter().map(|m| m.host_ns).max().unwrap();
    let lost_s = (kill_ns - last) as f64 * 1e-9;
    eprintln!(
        "kill -9: last recorded log time {lost_s:.3} s before the kill ({} messages kept)",
        r.messages.len()
    );
    assert!((0.0..=1.0).contains(&lost_s), "lost {lost_s} s");
    // What survived replays as a prefix.
    let rep = podd::record::replay::replay_recording(&rec).unwrap();
    assert!(rep.eo.recorded > 100 && rep.eo.recorded_is_prefix(), "{:?}", rep.eo);
    sim.join();
}

/// The `[clock.sync_grid] period_ns` of a podd configuration, µs.
fn good_period_us(cfg: &str) -> f64 {
    let v: toml::Value = toml::from_str(cfg).unwrap();
    v["clock"]["sync_grid"]["period_ns"].as_integer().expect("[clock.sync_grid] period_ns") as f64
        / 1000.0
}

//! `podctl status`, `watch` and `locate` against an in-process podd client server (`Server` +
//! `Hub`) that publishes hand-built EO, TARGET, HEALTH, CLOCK and TPV messages: the readable
//! output shows the published values, `--json` output parses back to the published objects,
//! Ctrl-C ends `watch` cleanly, and an unreachable daemon is a non-zero exit naming the address.
//! Also: `podctl completions bash` names every subcommand.
#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use podd::service::gpsd_json::{
    Clock, ClockSource, Device, DeviceHealth, Eo, Health, Message, Target, Tpv,
};
use podd::service::server::{Hub, LocateFailure, Locator, Server, ServerConfig};
use podd_core::clock::SyncState;
use podd_core::fusion::engine::{ExposureEo, SampleQuality};
use podd_core::fusion::integrity::Reasons;
use podd_testkit::fixtures::{GPS_2017_NS, eo_fixture};
use serde_json::Value;

fn exposure_eo(frame: u64) -> ExposureEo {
    let mut e = eo_fixture(frame, GPS_2017_NS + frame as i64 * 40_000_000);
    e.flags.elevation = SampleQuality::Extrapolated(2_000_000);
    e.flags.degraded = frame % 2 == 1;
    e.flags.reasons = if frame % 2 == 1 { Reasons::POS_STALE } else { Reasons::NONE };
    e
}

fn eo(frame: u64) -> Eo {
    Eo::from_eo("pod", &exposure_eo(frame), Some(18))
}

fn target(frame: u64, u: f64, v: f64) -> Target {
    Target {
        frame,
        u,
        v,
        lat: 47.401_234_5,
        lon: 8.550_987_6,
        alt_hae: 412.5,
        ecef_m: [4_272_800.0, 642_300.0, 4_670_300.0],
        gps_ns: 1_450_000_000_000_000_000,
        sigma_neu_m: [0.42, 0.37, 1.25],
        cov_neu_m2: [0.1764, 0.05, 0.0, 0.1369, 0.0, 1.5625],
        range_m: 612.3,
        surface: georef::surface::SurfaceKind::SeaLevel,
        surface_sigma_m: 1.0,
        degraded: false,
        reasons: Reasons::NONE,
    }
}

fn health() -> Health {
    Health {
        status: "fusing: 2 of 3 devices ok".into(),
        devices: vec![
            DeviceHealth {
                name: "/dev/ttyUSB0".into(),
                path: None,
                ok: true,
                rate_hz: 200.0,
                errors: 3,
                reason: None,
                latency: None,
                sync: None,
                camera: None,
            },
            DeviceHealth {
                name: "can".into(),
                path: Some("can0".into()),
                ok: false,
                rate_hz: 0.0,
                errors: 17,
                reason: Some("azimuth encoder silent for 2.0 s".into()),
                latency: Some(podd::service::gpsd_json::LatencyHealth {
                    samples: 600,
                    p50_us: 150.0,
                    p99_us: 3250.0,
                    max_us: 5600.0,
                    max_ever_us: 9000.0,
                }),
                sync: Some(podd::service::gpsd_json::SyncHealth {
                    period_us: 5000.0,
                    syncs: 198,
                    missed: 2,
                    missed_total: 11,
                    max_gap_us: 15000.0,
                    jitter_p99_us: 1.5,
                }),
                camera: None,
            },
            DeviceHealth {
                name: "/dev/pps0".into(),
                path: None,
                ok: true,
                rate_hz: 1.0,
                errors: 0,
                reason: None,
                latency: None,
                sync: None,
                camera: None,
            },
        ],
        eos: 1234,
        degraded: 5,
        degraded_reasons: [("pos_stale".to_string(), 4), ("time_unsynced".to_string(), 2)]
            .into_iter()
            .collect(),
        clients: 1,
        dropped: 7,
        klv: None,
        recording: None,
    }
}

fn clock() -> Clock {
    Clock {
        time: Some("2017-01-01T00:00:01.000Z".into()),
        leapseconds: Some(18),
        leapsource: Some("device".into()),
        sources: vec![
            ClockSource {
                name: "host_pps".into(),
                state: SyncState::Locked,
                offset_ns: Some(-1234),
                freq_ppb: Some(12.5),
                sigma_ns: Some(45.0),
            },
            ClockSource {
                name: "trigger_board".into(),
                state: SyncState::Holdover,
                offset_ns: Some(987_654),
                freq_ppb: None,
                sigma_ns: Some(2500.0),
            },
        ],
    }
}

struct TestLocator;

impl Locator for TestLocator {
    fn locate(&self, frame: u64, u: f64, v: f64) -> Result<Target, LocateFailure> {
        if frame == 42 {
            Ok(target(frame, u, v))
        } else {
            Err(LocateFailure::NoEo { frame, kept: 1 })
        }
    }
}

/// A server publishing EO (frame n), TARGET, HEALTH, CLOCK and TPV every 20 ms until dropped.
struct Daemon {
    rt: tokio::runtime::Runtime,
    tcp: SocketAddr,
    unix: PathBuf,
    _dir: tempfile::TempDir,
    stop: Arc<AtomicBool>,
}

impl Daemon {
    fn start() -> Daemon {
        Daemon::start_with(health(), clock())
    }

    /// A server publishing `health` and `clock` (and the rest as [`Daemon::start`]).
    fn start_with(health: Health, clock: Clock) -> Daemon {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let unix = dir.path().join("podd.sock");
        let hub = Hub::new(256);
        hub.set_devices(vec![
            Device {
                path: "/dev/ttyUSB0".into(),
                driver: Some("NovAtel".into()),
                bps: Some(230_400),
                native: Some(1),
                ..Device::default()
            },
            Device { path: "can0".into(), driver: Some("CANopen".into()), ..Device::default() },
        ]);
        let cfg = ServerConfig {
            unix_socket: Some(unix.clone()),
            tcp: Some("127.0.0.1:0".parse().unwrap()),
        };
        let server = rt.block_on(Server::start(&cfg, hub.clone(), Arc::new(TestLocator))).unwrap();
        let tcp = server.tcp_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        rt.spawn(async move {
            let mut frame = 100;
            while !stop2.load(Ordering::Relaxed) {
                hub.publish(&Message::Tpv(Tpv::from_eo(
                    "/dev/ttyUSB0",
                    &exposure_eo(frame),
                    Some(18),
                )));
                hub.publish(&Message::Eo(Box::new(eo(frame))));
                hub.publish(&Message::Target(target(frame, 640.5, 480.75)));
                hub.publish(&Message::Health(health.clone()));
                hub.publish(&Message::Clock(clock.clone()));
                frame += 1;
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            server.shutdown(Duration::from_secs(10)).await;
        });
        // Let the first TPV land so that POLL has a fix.
        std::thread::sleep(Duration::from_millis(100));
        Daemon { rt, tcp, unix, _dir: dir, stop }
    }

    fn tcp_args(&self) -> Vec<String> {
        vec!["--port".into(), self.tcp.port().to_string()]
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        std::thread::sleep(Duration::from_millis(50));
        let _ = &self.rt;
    }
}

fn podctl(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_podctl")).args(args).output().expect("run podctl")
}

fn args(a: &[&str], extra: &[String]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).chain(extra.iter().cloned()).collect()
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn status_shows_devices_rates_errors_and_clock() {
    let d = Daemon::start();
    let o = podctl(&args(&["status"], &d.tcp_args()));
    let (out, err) = text(&o);
    // One device of three is DOWN: the report, then exit 3 naming it.
    assert_eq!(o.status.code(), Some(3), "stdout {out}\nstderr {err}");
    assert!(err.contains("is degraded: can DOWN"), "{err}");
    eprintln!("{out}");
    for want in [
        env!("CARGO_PKG_VERSION"),
        "protocol 3.14",
        "fusing: 2 of 3 devices ok",
        "EOs 1234 (5 degraded)",
        "degraded EOs by reason: pos_stale 4, time_unsynced 2",
        "dropped to slow clients 7",
        "timing can: handled 0.15 ms after its own time (p50), p99 3.25 ms, max 5.60 ms; \
         SYNC 198 at 5.000 ms, 2 missed (11 since start), jitter p99 1.5 µs",
        "/dev/ttyUSB0",
        "NovAtel",
        "230400",
        "200.0",
        "CANopen",
        "DOWN",
        "17",
        "/dev/pps0",
        "host_pps",
        "locked",
        "-1234",
        "12.500",
        "45.0",
        "trigger_board",
        "holdover",
        "987654",
        "GPS − UTC 18 s",
        "lat 47.3977419 lon 8.5455938 h 488.25 m",
    ] {
        assert!(out.contains(want), "status lacks {want:?}:\n{out}");
    }
    // The device row joins DEVICES and HEALTH.
    let row = out.lines().find(|l| l.starts_with("/dev/ttyUSB0")).unwrap();
    let cols: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(cols, ["/dev/ttyUSB0", "NovAtel", "230400", "ok", "200.0", "3"], "{row}");
    let row = out.lines().find(|l| l.starts_with("can0")).unwrap();
    let cols: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(cols[..6], ["can0", "CANopen", "-", "DOWN", "0.0", "17"], "{row}");
    // HEALTH's reason in the WHY column.
    assert!(row.trim_end().ends_with("azimuth encoder silent for 2.0 s"), "{row}");
}

#[test]
fn status_json_round_trips_over_the_unix_socket() {
    let d = Daemon::start();
    let o = podctl(&args(&["status", "--json", "--socket", d.unix.to_str().unwrap()], &[]));
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(3), "stdout {out}\nstderr {err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 1, "{out}");
    let v: Value = serde_json::from_str(lines[0]).unwrap();
    assert_eq!(v["class"], "STATUS");
    assert_eq!(v["address"], d.unix.to_str().unwrap());
    let h: Health = serde_json::from_value(v["health"].clone()).unwrap();
    assert_eq!(h, health());
    let c: Clock = serde_json::from_value(v["clock"].clone()).unwrap();
    assert_eq!(c, clock());
    assert_eq!(v["version"]["release"], env!("CARGO_PKG_VERSION"));
    assert_eq!(v["devices"]["devices"][0]["path"], "/dev/ttyUSB0");
    assert_eq!(v["devices"]["devices"][0]["bps"], 230_400);
    assert_eq!(v["poll"]["tpv"][0]["device"], "/dev/ttyUSB0");
    assert_eq!(v["poll"]["tpv"][0]["mode"], 3);
}

#[test]
fn status_exit_code_says_whether_the_daemon_is_healthy() {
    // Every device up, host clock locked: 0.
    let mut all_up = health();
    for d in &mut all_up.devices {
        d.ok = true;
    }
    let d = Daemon::start_with(all_up, clock());
    let o = podctl(&args(&["status"], &d.tcp_args()));
    assert_eq!(o.status.code(), Some(0), "{:?}", text(&o));
    drop(d);

    // Every device DOWN, the host clock unsynced with the offset the daemon sends then
    // (CLOCK_MONOTONIC − GPS time): exit 4, and no offset printed as a number.
    let mut all_down = health();
    for d in &mut all_down.devices {
        d.ok = false;
    }
    let mut c = clock();
    c.sources.insert(
        0,
        ClockSource {
            name: "host".into(),
            state: SyncState::Unsynced,
            offset_ns: Some(-1_462_414_524_399_929_168),
            freq_ppb: None,
            sigma_ns: None,
        },
    );
    let d = Daemon::start_with(all_down, c);
    let o = podctl(&args(&["status"], &d.tcp_args()));
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(4), "stdout {out}\nstderr {err}");
    assert!(err.contains("no device is up"), "{err}");
    assert!(!out.contains("1462414524399929168"), "{out}");
    let row = out.lines().find(|l| l.starts_with("host ")).unwrap();
    let cols: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(cols, ["host", "unsynced", "-", "-", "-"], "{row}");
    // --json carries the daemon's values as sent.
    let o = podctl(&args(&["status", "--json"], &d.tcp_args()));
    assert_eq!(o.status.code(), Some(4));
    assert!(text(&o).0.contains("-1462414524399929168"));
}

/// Runs podctl with its stdout a pipe whose reader goes away: before podctl starts
/// (`lines = 0`: the reader is closed before the spawn, so the first write fails whatever the
/// scheduling — closing it after the spawn raced a fast writer on a loaded machine, whose whole
/// output fit the 64 KiB pipe buffer before the close) or after reading `lines` lines. Returns
/// the exit code and stderr.
fn closed_pipe(a: &[String], lines: usize) -> (Option<i32>, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_podctl"));
    cmd.args(a).stderr(Stdio::piped());
    let mut child = if lines == 0 {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        cmd.stdout(writer).spawn().unwrap()
    } else {
        let mut child = cmd.stdout(Stdio::piped()).spawn().unwrap();
        let mut r = BufReader::new(child.stdout.take().unwrap());
        for _ in 0..lines {
            let mut l = String::new();
            assert!(r.read_line(&mut l).unwrap() > 0, "{a:?}: output ended early");
        }
        drop(r);
        child
    };
    // The parent's copy of the write end went with `cmd`'s Stdio; only podctl holds it.
    drop(cmd);
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    (child.wait().unwrap().code(), err)
}

#[test]
fn no_subcommand_panics_on_a_closed_pipe() {
    let d = Daemon::start();
    let capture =
        podd_testkit::testdata().join("novatel/novatel_span_driver_propak6-span-fix.tcpstream.gps");
    let capture = capture.to_str().unwrap();
    let cases: Vec<(Vec<String>, usize)> = vec![
        (args(&["status"], &d.tcp_args()), 0),
        (args(&["status", "--json"], &d.tcp_args()), 0),
        (args(&["watch"], &d.tcp_args()), 0),
        // watch never ends by itself: the closed pipe must end it.
        (args(&["watch", "--json", "--class", "ALL"], &d.tcp_args()), 3),
        (args(&["locate", "--frame", "42", "--pixel", "1,2"], &d.tcp_args()), 0),
        (args(&["completions", "bash"], &[]), 0),
        (args(&["decode", capture], &[]), 0),
        // Megabytes of JSON lines, far more than a pipe buffer (64 KiB) holds: the writes
        // after the reader left fail.
        (args(&["decode", capture], &[]), 1),
    ];
    for (a, lines) in cases {
        let (code, err) = closed_pipe(&a, lines);
        assert!(!err.contains("panicked"), "{a:?}: {err}");
        // 141 = 128 + SIGPIPE (see podd::stdio), quietly.
        assert_eq!(code, Some(141), "{a:?}: {err}");
        assert!(err.is_empty(), "{a:?}: {err}");
    }
}

#[test]
fn unreachable_daemon_is_an_error_naming_the_address() {
    // A port nobody listens on: bind one, then free it.
    let port = podd_testkit::free_tcp_port();
    for cmd in
        [&["status"][..], &["watch", "--count", "1"], &["locate", "--frame", "1", "--pixel", "1,2"]]
    {
        let o = podctl(&args(cmd, &["--port".into(), port.to_string()]));
        let (_, err) = text(&o);
        assert!(!o.status.success(), "{cmd:?} succeeded");
        assert!(err.contains(&format!("127.0.0.1:{port}")), "{cmd:?}: {err}");
        assert!(err.contains("cannot reach podd"), "{cmd:?}: {err}");
    }
    let o = podctl(&args(&["status", "--socket", "/nonexistent/podd.sock"], &[]));
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("/nonexistent/podd.sock"), "{err}");
}

#[test]
fn watch_prints_eo_and_target_lines() {
    let d = Daemon::start();
    let o = podctl(&args(&["watch", "--count", "6"], &d.tcp_args()));
    let (out, err) = text(&o);
    assert!(o.status.success(), "stdout {out}\nstderr {err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 6, "{out}");
    let eos: Vec<&&str> = lines.iter().filter(|l| l.starts_with("EO ")).collect();
    let targets: Vec<&&str> = lines.iter().filter(|l| l.starts_with("TARGET ")).collect();
    assert_eq!(eos.len() + targets.len(), 6, "only EO and TARGET by default: {out}");
    assert!(eos.len() >= 2 && targets.len() >= 2, "{out}");
    for l in &eos {
        // Frame n is published at 2017-01-01T00:00:00 + n·40 ms.
        let frame: u64 = l.split_whitespace().nth(2).unwrap().parse().unwrap();
        let ms = frame * 40;
        let t = format!("2017-01-01T00:00:{:02}.{:03}Z", ms / 1000, ms % 1000);
        for want in [
            t.as_str(),
            "lat 47.3977419 lon 8.5455938 h 488.25 m",
            "rph 1.500 -2.250 123.500°",
            "gimbal 42.972 -28.648°",
            "σ 0.030 0.040 0.050 m",
            "time locked ±1500 ns",
        ] {
            assert!(l.contains(want), "EO line lacks {want:?}: {l}");
        }
        assert_eq!(l.ends_with("DEGRADED"), frame % 2 == 1, "{l}");
    }
    for l in &targets {
        for want in [
            "px 640.5,480.8",
            "lat 47.4012345 lon 8.5509876 h 412.50 m",
            "σ N 0.420 E 0.370 U 1.250 m",
            "range 612.3 m",
        ] {
            assert!(l.contains(want), "TARGET line lacks {want:?}: {l}");
        }
    }
}

#[test]
fn watch_json_round_trips_the_published_messages() {
    let d = Daemon::start();
    let o = podctl(&args(
        &["--json", "watch", "--class", "EO,TARGET,CLOCK", "--count", "9"],
        &d.tcp_args(),
    ));
    let (out, err) = text(&o);
    assert!(o.status.success(), "stdout {out}\nstderr {err}");
    let mut classes = std::collections::BTreeSet::new();
    for l in out.lines() {
        let m: Message = serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"));
        match m {
            Message::Eo(e) => {
                assert_eq!(*e, eo(e.frame));
                classes.insert("EO");
            }
            Message::Target(t) => {
                assert_eq!(t, target(t.frame, 640.5, 480.75));
                classes.insert("TARGET");
            }
            Message::Clock(c) => {
                assert_eq!(c, clock());
                classes.insert("CLOCK");
            }
            other => panic!("unexpected class: {other:?}"),
        }
    }
    assert_eq!(out.lines().count(), 9);
    assert_eq!(classes.len(), 3, "{out}");
}

#[test]
fn watch_stops_cleanly_on_ctrl_c() {
    let d = Daemon::start();
    let mut child = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(args(&["watch", "--class", "EO"], &d.tcp_args()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    assert!(first.starts_with("EO "), "{first}");
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGINT,
    )
    .unwrap();
    let t0 = Instant::now();
    let status = child.wait().unwrap();
    assert!(t0.elapsed() < Duration::from_secs(5));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{status:?} {err}");
    assert!(err.contains("interrupted after"), "{err}");
}

#[test]
fn locate_prints_the_target_or_the_error() {
    let d = Daemon::start();
    let o = podctl(&args(&["locate", "--frame", "42", "--pixel", "100.5,-20"], &d.tcp_args()));
    let (out, err) = text(&o);
    assert!(o.status.success(), "stdout {out}\nstderr {err}");
    assert!(
        out.starts_with("TARGET frame 42 px 100.5,-20.0 lat 47.4012345 lon 8.5509876 h 412.50 m"),
        "{out}"
    );
    assert!(out.contains("σ N 0.420 E 0.370 U 1.250 m") && out.contains("range 612.3 m"), "{out}");
    assert!(out.contains("range 612.3 m  on sea-level σ 1.000 m"), "{out}");

    let o = podctl(&args(&["--json", "locate", "--frame", "42", "--pixel", "7,8"], &d.tcp_args()));
    let (out, _) = text(&o);
    assert!(o.status.success());
    let m: Message = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(m, Message::Target(target(42, 7.0, 8.0)));

    let o = podctl(&args(&["locate", "--frame", "7", "--pixel", "1,2"], &d.tcp_args()));
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("LOCATE: no EO for frame 7"), "{err}");

    let o = podctl(&args(&["locate", "--frame", "7", "--pixel", "1"], &d.tcp_args()));
    assert!(!o.status.success(), "a malformed pixel is refused");
}

#[test]
fn bash_completions_name_every_subcommand() {
    let o = podctl(&args(&["completions", "bash"], &[]));
    assert!(o.status.success());
    let (out, _) = text(&o);
    for sub in ["decode", "status", "watch", "locate", "sniff", "replay", "export", "completions"] {
        assert!(out.contains(&format!("podctl__subcmd__{sub}")), "bash completion lacks {sub}");
    }
    assert!(out.contains("--json"));
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let o = podctl(&args(&["completions", shell], &[]));
        assert!(o.status.success() && o.stdout.len() > 1000, "{shell}");
    }
}

#[test]
fn each_subcommand_takes_only_its_options() {
    let help = |sub: &str| {
        let o = podctl(&args(&[sub, "--help"], &[]));
        assert!(o.status.success(), "{sub} --help");
        text(&o).0
    };
    for sub in ["status", "watch", "locate"] {
        let h = help(sub);
        for opt in ["--host", "--port", "--socket", "--json"] {
            assert!(h.contains(opt), "{sub} lacks {opt}:\n{h}");
        }
    }
    for sub in ["sniff", "replay", "export", "calibrate"] {
        let h = help(sub);
        assert!(h.contains("--json"), "{sub} lacks --json:\n{h}");
        assert!(!h.contains("--socket") && !h.contains("--host"), "{sub}:\n{h}");
    }
    for sub in ["decode", "completions"] {
        let h = help(sub);
        for opt in ["--host", "--port", "--socket", "--json"] {
            assert!(!h.contains(opt), "{sub} has {opt}:\n{h}");
        }
    }
    // The options are refused where they mean nothing.
    let o = podctl(&args(&["decode", "--port", "1", "-"], &[]));
    assert_eq!(o.status.code(), Some(2), "{:?}", text(&o));
    let o = podctl(&args(&["--json", "completions", "bash"], &[]));
    assert!(!o.status.success(), "{:?}", text(&o));
}

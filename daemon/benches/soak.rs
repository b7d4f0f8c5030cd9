//! The soak benchmark (issue 17, "Done when"): `podd --config` against a live `podsim run` at
//! N× the nominal rig's rates (10× by default: POS 2 kHz, SYNC 2 kHz with both encoders
//! answering, 250 fps, GNSS 10 Hz), for a duration (600 s by default), with slow clients (50 by
//! default: they connect, `?WATCH={"enable":true,"json":true}` and never read) and one
//! watcher that reads everything.
//!
//! It reports, over the measured window (it starts once the slow clients are connected and
//! their queues have had 5 s to fill):
//! - podd's CPU, % of one core (`utime + stime` of `/proc/PID/stat` over the window);
//! - podd's RSS every second (`VmRSS`), its least-squares slope (KiB/min) and maximum;
//! - exposures lost: podsim's exposures (`truth/exposures.csv`) over the GPS span of the EOs
//!   the watcher received in the window, against those EOs and the recording's `/eo` over the
//!   same frames (0 expected), and gaps in the watcher's frame numbers;
//! - the watcher's EO latency p50/p99/max: its `CLOCK_MONOTONIC` receive time minus the EO's
//!   host time in the recording (the read time of the device input that completed the EO), as
//!   `daemon/tests/runtime_clients.rs` measures it;
//! - context switches (voluntary, involuntary; summed over podd's threads from
//!   `/proc/PID/task/*/status`) per input message (podsim's frames written on the POS and GNSS
//!   links and sent on the CAN bus, per second of its run, times the window);
//! - the load average (`/proc/loadavg`) at the window's start and end.
//!
//! Output: a JSON summary (stdout, and `--out FILE`) and a table for a person (stderr).
//!
//! A `harness = false` bench rather than a test: it is a measurement that takes minutes and
//! asserts nothing, and `cargo bench` builds it optimised with `CARGO_BIN_EXE_podd` at hand;
//! `podsim` is a separate binary (`--podsim PATH`, by default beside podd) so that podd and
//! the emulators are separate processes as on the bench. `scripts/bench-soak.sh` builds both
//! and runs it. Without `--bench` (as `cargo test --benches` runs it) it only says so.
//!
//! Options: `--duration-s S` (600), `--scale K` (10), `--slow-clients N` (50), `--out FILE`,
//! `--keep DIR` (keep the run's folder: config, scenario, logs, recording, truth there).
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// Command-line options.
struct Opts {
    duration_s: f64,
    scale: f64,
    slow_clients: usize,
    out: Option<PathBuf>,
    keep: Option<PathBuf>,
    podsim: PathBuf,
}

fn parse_opts() -> Option<Opts> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if !args.iter().any(|a| a == "--bench") {
        eprintln!(
            "soak: a benchmark; run it with scripts/bench-soak.sh (cargo bench -p podd --bench soak)"
        );
        return None;
    }
    let podd = PathBuf::from(env!("CARGO_BIN_EXE_podd"));
    let mut o = Opts {
        duration_s: 600.0,
        scale: 10.0,
        slow_clients: 50,
        out: None,
        keep: None,
        podsim: podd.with_file_name("podsim"),
    };
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--duration-s" => o.duration_s = val().parse().expect("--duration-s S"),
            "--scale" => o.scale = val().parse().expect("--scale K"),
            "--slow-clients" => o.slow_clients = val().parse().expect("--slow-clients N"),
            "--out" => o.out = Some(val().into()),
            "--keep" => o.keep = Some(val().into()),
            "--podsim" => o.podsim = val().into(),
            "--bench" => {}
            other => panic!("unknown option {other}"),
        }
    }
    assert!(o.duration_s >= 10.0, "--duration-s: at least 10 s");
    assert!(o.scale > 0.0 && o.scale <= 10.0, "--scale: in (0, 10]");
    Some(o)
}

/// The rates of one run.
#[derive(Debug, Clone, Copy)]
struct Rates {
    pos_hz: f64,
    stdev_hz: f64,
    sync_hz: f64,
    fps: f64,
    gnss_hz: f64,
    pos_baud: u32,
}

/// podsim's tower-crane at `scale`× its rates (GNSS at most 10 Hz, podsim's limit; the POS
/// line at the smallest standard baud rate with 1.5× the bytes a second the POS then writes).
fn scenario(scale: f64) -> (podsim::scenario::Scenario, Rates) {
    let mut s = podsim::scenario::Scenario::load("tower-crane").unwrap();
    s.name = format!("tower-crane-{scale}x");
    s.pos.rate_hz *= scale;
    s.pos.stdev_rate_hz *= scale;
    s.can.sync_rate_hz *= scale;
    s.camera.fps *= scale;
    let gnss = (s.gnss.rate_hz * scale).clamp(1.0, 10.0);
    // The burst is ready 50–300 ms after its epoch at 1 Hz: keep it within the fix period.
    let k = s.gnss.rate_hz / gnss;
    s.gnss.rate_hz = gnss;
    s.gnss.delay_min_ms *= k;
    s.gnss.delay_max_ms *= k;
    // INSPVAS 104 bytes an epoch; MARK1TIME + MARK1PVA about 200 bytes a strobe; INSSTDEVS 100.
    let bytes_per_s = 104.0 * s.pos.rate_hz + 200.0 * s.camera.fps + 100.0 * s.pos.stdev_rate_hz;
    let need = 1.5 * 10.0 * bytes_per_s;
    let baud = podd::service::config::STANDARD_BAUDS
        .iter()
        .copied()
        .find(|b| *b as f64 >= need.max(460_800.0))
        .unwrap_or(4_000_000);
    s.pos.baud = baud;
    s.validate(&s.name).unwrap();
    let r = Rates {
        pos_hz: s.pos.rate_hz,
        stdev_hz: s.pos.stdev_rate_hz,
        sync_hz: s.can.sync_rate_hz,
        fps: s.camera.fps,
        gnss_hz: s.gnss.rate_hz,
        pos_baud: baud,
    };
    (s, r)
}

/// `daemon/podsim-rig.example.toml` with its paths in `dir`, TCP port `port` and the rates.
fn podd_config(dir: &Path, port: u16, r: &Rates) -> String {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("podsim-rig.example.toml");
    let mut t = std::fs::read_to_string(example).unwrap();
    let d = dir.display().to_string();
    let ns = |hz: f64| (1e9 / hz).round() as i64;
    for (from, to) in [
        ("/tmp/podsim/".to_string(), format!("{d}/")),
        ("/tmp/podd/".to_string(), format!("{d}/")),
        ("tcp_port = 2948".to_string(), format!("tcp_port = {port}")),
        ("baud = 460800".to_string(), format!("baud = {}", r.pos_baud)),
        (
            "LOG INSPVASB ONTIME 0.005".to_string(),
            format!("LOG INSPVASB ONTIME {}", 1.0 / r.pos_hz),
        ),
        ("period_ns = 5000000".to_string(), format!("period_ns = {}", ns(r.sync_hz))),
        ("frame_period_ns = 40000000".to_string(), format!("frame_period_ns = {}", ns(r.fps))),
    ] {
        assert!(t.contains(&from), "the example config has no {from:?}");
        t = t.replacen(&from, &to, if from.starts_with("/tmp") { usize::MAX } else { 1 });
    }
    t
}

/// A child process, killed on drop.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    fn pid(&self) -> i32 {
        self.0.id() as i32
    }
    fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.pid(), sig);
        }
    }
    /// Waits up to `limit` for the exit.
    fn wait_exit(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if let Some(s) = self.0.try_wait().unwrap() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

/// `utime + stime` of `pid`, s.
fn cpu_s(pid: i32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = after.split_whitespace().collect();
    // Fields 14 and 15 of proc(5); `after` starts at field 3.
    let ticks: u64 = f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap();
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    ticks as f64 / hz
}

/// A `key:  value kB`-style number of a `/proc/.../status` file.
fn status_field(text: &str, key: &str) -> Option<u64> {
    text.lines()
        .find(|l| l.starts_with(key) && l[key.len()..].starts_with(':'))
        .and_then(|l| l[key.len() + 1..].split_whitespace().next()?.parse().ok())
}

/// podd's RSS, KiB.
fn rss_kib(pid: i32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status_field(&s, "VmRSS").unwrap()
}

/// Voluntary and involuntary context switches summed over `pid`'s threads (a thread that
/// ended took its counts with it).
fn ctx_switches(pid: i32) -> (u64, u64, usize) {
    let (mut v, mut n, mut threads) = (0, 0, 0);
    for e in std::fs::read_dir(format!("/proc/{pid}/task")).unwrap().flatten() {
        if let Ok(s) = std::fs::read_to_string(e.path().join("status")) {
            v += status_field(&s, "voluntary_ctxt_switches").unwrap_or(0);
            n += status_field(&s, "nonvoluntary_ctxt_switches").unwrap_or(0);
            threads += 1;
        }
    }
    (v, n, threads)
}

fn loadavg() -> [f64; 3] {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap();
    let f: Vec<f64> = s.split_whitespace().take(3).map(|x| x.parse().unwrap()).collect();
    [f[0], f[1], f[2]]
}

/// What the reading watcher saw.
#[derive(Default)]
struct Watched {
    /// (frame, receive CLOCK_MONOTONIC ns, degraded).
    eos: Vec<(u64, i64, bool)>,
    /// The last HEALTH.
    health: Option<Value>,
    /// Per HEALTH: receive CLOCK_MONOTONIC ns, the POS and GNSS `errors` (an overrun serial
    /// line loses bytes, which the framers count as CRC or checksum failures).
    errors: Vec<(i64, u64)>,
    /// Lines read.
    lines: u64,
    /// Why reading stopped.
    end: Option<String>,
}

fn connect(port: u16) -> TcpStream {
    let t0 = Instant::now();
    loop {
        match TcpStream::connect(("127.0.0.1", port)) {
            Ok(s) => return s,
            Err(e) if t0.elapsed() < Duration::from_secs(60) => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(100));
            }
            Err(e) => panic!("connect 127.0.0.1:{port}: {e}"),
        }
    }
}

const WATCH: &[u8] = b"?WATCH={\"enable\":true,\"json\":true};\n";

fn watcher(port: u16, out: Arc<Mutex<Watched>>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut s = connect(port);
        s.write_all(WATCH).unwrap();
        let mut r = BufReader::with_capacity(1 << 16, s);
        let mut line = String::new();
        loop {
            line.clear();
            match r.read_line(&mut line) {
                Ok(0) => {
                    out.lock().unwrap().end = Some("podd closed the connection".into());
                    return;
                }
                Ok(_) => {}
                Err(e) => {
                    out.lock().unwrap().end = Some(e.to_string());
                    return;
                }
            }
            let now = drivers::clock::monotonic_ns();
            let mut w = out.lock().unwrap();
            w.lines += 1;
            let class = line
                .split_once(r#""class":""#)
                .and_then(|(_, r)| r.split_once('"'))
                .map_or("", |c| c.0);
            if class == "EO" {
                let v: Value = serde_json::from_str(&line).unwrap();
                let degraded = v["degraded"].as_bool().unwrap_or(false);
                w.eos.push((v["frame"].as_u64().unwrap(), now, degraded));
            } else if class == "HEALTH" {
                w.health = serde_json::from_str(&line).ok();
                let n = w.health.as_ref().and_then(|h| h["devices"].as_array()).map_or(0, |d| {
                    d.iter()
                        .filter(|x| x["name"] == "pos" || x["name"] == "gnss")
                        .map(|x| x["errors"].as_u64().unwrap_or(0))
                        .sum()
                });
                w.errors.push((now, n));
            }
        }
    })
}

/// p-quantile of `v` (sorted here), ms.
fn quantile_ms(v: &mut [i64], p: f64) -> f64 {
    v.sort_unstable();
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v.get(i).map_or(f64::NAN, |x| *x as f64 / 1e6)
}

/// Least-squares slope of `y` over `x`.
fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

/// Every `/eo` of the recordings in `dir`: frame → (host ns, mid-exposure GPS ns); and the
/// recordings' bytes.
fn recorded_eos(dir: &Path) -> (BTreeMap<u64, (i64, i64)>, u64) {
    let mut eos = BTreeMap::new();
    let mut bytes = 0;
    for f in podd::record::reader::recording_files(dir).unwrap() {
        bytes += std::fs::metadata(&f).map_or(0, |m| m.len());
        for m in podd::record::reader::read_file(&f).unwrap().messages {
            if m.topic == podd::record::channels::EO {
                let v: Value = serde_json::from_slice(&m.data).unwrap();
                let x = &v["exposure"];
                eos.insert(
                    x["frame"].as_u64().unwrap(),
                    (m.host_ns, x["mid_gps_ns"].as_i64().unwrap()),
                );
            }
        }
    }
    (eos, bytes)
}

/// `mid_gps_ns` of podsim's exposures.
fn truth_exposures(truth: &Path) -> Vec<i64> {
    let text = std::fs::read_to_string(truth.join("exposures.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "mid_gps_ns").unwrap();
    lines.filter_map(|l| l.split(',').nth(col)?.parse().ok()).collect()
}

fn main() {
    let Some(o) = parse_opts() else { return };
    assert!(
        o.podsim.exists(),
        "{}: build it (cargo build --release -p podsim)",
        o.podsim.display()
    );
    let tmp = tempfile::tempdir().unwrap();
    let dir = match &o.keep {
        Some(k) => {
            std::fs::create_dir_all(k).unwrap();
            k.canonicalize().unwrap()
        }
        None => tmp.path().to_path_buf(),
    };
    let (s, rates) = scenario(o.scale);
    let scen = dir.join("soak-scenario.toml");
    std::fs::write(&scen, toml::to_string(&s).unwrap()).unwrap();
    let port = podd_testkit::free_tcp_port();
    let cfg = dir.join("podd.toml");
    std::fs::write(&cfg, podd_config(&dir, port, &rates)).unwrap();
    eprintln!(
        "soak: {}× nominal (POS {} Hz at {} baud, INSSTDEVS {} Hz, SYNC {} Hz, {} fps, GNSS {} Hz), \
         {} s, {} slow clients; folder {}",
        o.scale,
        rates.pos_hz,
        rates.pos_baud,
        rates.stdev_hz,
        rates.sync_hz,
        rates.fps,
        rates.gnss_hz,
        o.duration_s,
        o.slow_clients,
        dir.display()
    );

    // podsim: it runs until it is stopped (after podd), or this long.
    let mut sim = Proc(
        Command::new(&o.podsim)
            .args(["run", "--json", "--scenario"])
            .arg(&scen)
            .arg("--duration")
            .arg(format!("{}", o.duration_s + 180.0))
            .arg("--rig-file")
            .arg(dir.join("rig.json"))
            .arg("--truth-dir")
            .arg(dir.join("truth"))
            .arg("--pos-link")
            .arg(dir.join("pos"))
            .arg("--gnss-link")
            .arg(dir.join("gnss"))
            .arg("--can-bus-dir")
            .arg(dir.join("canbus"))
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(dir.join("podsim.log")).unwrap())
            .spawn()
            .unwrap(),
    );
    let mut sim_out = BufReader::new(sim.0.stdout.take().unwrap());
    let mut ready = String::new();
    sim_out.read_line(&mut ready).unwrap();
    assert!(ready.contains("\"ready\""), "podsim: {ready:?}");
    let sim_lines =
        std::thread::spawn(move || sim_out.lines().map_while(Result::ok).collect::<Vec<String>>());

    let mut podd = Proc(
        Command::new(env!("CARGO_BIN_EXE_podd"))
            .arg("--config")
            .arg(&cfg)
            .env("RUST_LOG", "info")
            .env("PODD_LOG", "stderr")
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("podd.log")).unwrap())
            .spawn()
            .unwrap(),
    );
    let pid = podd.pid();
    let watched = Arc::new(Mutex::new(Watched::default()));
    let w_thread = watcher(port, watched.clone());
    let t0 = Instant::now();
    while watched.lock().unwrap().eos.is_empty() {
        assert!(
            t0.elapsed() < Duration::from_secs(90),
            "no EO in 90 s; see {}",
            dir.join("podd.log").display()
        );
        assert!(podd.0.try_wait().unwrap().is_none(), "podd exited");
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!("soak: first EO {:.1} s after podd's start", t0.elapsed().as_secs_f64());
    let slow: Vec<TcpStream> = (0..o.slow_clients)
        .map(|_| {
            let mut s = connect(port);
            s.write_all(WATCH).unwrap();
            s
        })
        .collect();
    std::thread::sleep(Duration::from_secs(5));

    // The window.
    let load0 = loadavg();
    let (cpu0, ctx0) = (cpu_s(pid), ctx_switches(pid));
    let mono0 = drivers::clock::monotonic_ns();
    let w0 = Instant::now();
    let mut rss: Vec<(f64, u64)> = Vec::new();
    let mut next = w0;
    while w0.elapsed().as_secs_f64() < o.duration_s {
        rss.push((w0.elapsed().as_secs_f64(), rss_kib(pid)));
        if rss.len().is_multiple_of(60) {
            let w = watched.lock().unwrap();
            eprintln!(
                "soak: {:.0} s, RSS {} KiB, {} EOs watched, podd CPU {:.1} %",
                w0.elapsed().as_secs_f64(),
                rss.last().unwrap().1,
                w.eos.len(),
                100.0 * (cpu_s(pid) - cpu0) / w0.elapsed().as_secs_f64()
            );
        }
        assert!(podd.0.try_wait().unwrap().is_none(), "podd exited during the run");
        next += Duration::from_secs(1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let window_s = w0.elapsed().as_secs_f64();
    let (cpu1, ctx1) = (cpu_s(pid), ctx_switches(pid));
    let mono1 = drivers::clock::monotonic_ns();
    let load1 = loadavg();

    // Stop: podd first (it closes its recording), then podsim (its truth is complete then).
    podd.signal(libc::SIGTERM);
    let podd_exit = podd.wait_exit(Duration::from_secs(60));
    drop(slow);
    w_thread.join().unwrap();
    sim.signal(libc::SIGINT);
    let sim_exit = sim.wait_exit(Duration::from_secs(60));
    let sim_summary: Value = sim_lines
        .join()
        .unwrap()
        .iter()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .find(|v| v["event"] == "summary")
        .unwrap_or(Value::Null);

    // The window's EOs as the watcher got them, against the recording and podsim's truth.
    let w = std::mem::take(&mut *watched.lock().unwrap());
    let in_window: Vec<&(u64, i64, bool)> =
        w.eos.iter().filter(|e| (mono0..=mono1).contains(&e.1)).collect();
    let (rec, rec_bytes) = recorded_eos(&dir.join("recordings"));
    let truth = truth_exposures(&dir.join("truth"));
    let (first, last) = (in_window[0].0, in_window[in_window.len() - 1].0);
    let gaps = in_window.windows(2).filter(|p| p[1].0 != p[0].0 + 1).count();
    let recorded_in = rec.range(first..=last).count();
    let (g0, g1) = (rec[&first].1, rec[&last].1);
    let fired = truth.iter().filter(|g| (g0 - 1_000_000..=g1 + 1_000_000).contains(*g)).count();
    let watched_n = in_window.len();
    let degraded = in_window.iter().filter(|e| e.2).count();
    let mut lat: Vec<i64> =
        in_window.iter().filter_map(|e| rec.get(&e.0).map(|r| e.1 - r.0)).collect();
    let (p50, p99, max) =
        (quantile_ms(&mut lat, 0.5), quantile_ms(&mut lat, 0.99), quantile_ms(&mut lat, 1.0));

    let xs: Vec<f64> = rss.iter().map(|r| r.0 / 60.0).collect();
    let ys: Vec<f64> = rss.iter().map(|r| r.1 as f64).collect();
    let rss_slope = slope(&xs, &ys);
    // The second half alone: a warm-up (allocator arenas, queues reaching their bound) is not
    // a leak.
    let h = xs.len() / 2;
    let rss_slope_2nd = slope(&xs[h..], &ys[h..]);
    // POS + GNSS decode errors over the window (HEALTH at or before each end).
    let errors_at = |t: i64| w.errors.iter().take_while(|e| e.0 <= t).last().map_or(0, |e| e.1);
    let input_errors = errors_at(mono1).saturating_sub(errors_at(mono0));
    let rss_max = rss.iter().map(|r| r.1).max().unwrap();
    let cpu_pct = 100.0 * (cpu1 - cpu0) / window_s;
    // podsim's input messages a second, over its whole run.
    let sim_msgs = sim_summary["frames"][0].as_u64().unwrap_or(0)
        + sim_summary["frames"][1].as_u64().unwrap_or(0)
        + sim_summary["can_frames"].as_u64().unwrap_or(0);
    let sim_s = sim_summary["ran_ns"].as_f64().unwrap_or(f64::NAN) / 1e9;
    let msg_rate = sim_msgs as f64 / sim_s;
    let msgs = msg_rate * window_s;
    let (dv, dn) = (ctx1.0 - ctx0.0, ctx1.1 - ctx0.1);
    let summary = json!({
        "bench": "soak",
        "scale": o.scale,
        "rates": {"pos_hz": rates.pos_hz, "pos_baud": rates.pos_baud, "insstdevs_hz": rates.stdev_hz,
                  "sync_hz": rates.sync_hz, "fps": rates.fps, "gnss_hz": rates.gnss_hz},
        "duration_s": window_s,
        "slow_clients": o.slow_clients,
        "input_msgs_per_s": msg_rate,
        "podd": {
            "cpu_pct_of_core": cpu_pct,
            "cpu_us_per_msg": 1e6 * (cpu1 - cpu0) / msgs,
            "rss_kib_first": rss.first().map(|r| r.1),
            "rss_kib_last": rss.last().map(|r| r.1),
            "rss_kib_max": rss_max,
            "rss_slope_kib_per_min": rss_slope,
            "rss_slope_second_half_kib_per_min": rss_slope_2nd,
            "rss_samples": rss.len(),
            "threads": ctx1.2,
            "ctx_voluntary": dv,
            "ctx_involuntary": dn,
            "ctx_voluntary_per_msg": dv as f64 / msgs,
            "ctx_involuntary_per_msg": dn as f64 / msgs,
            "exit": podd_exit.map(|s| s.to_string()),
        },
        "exposures": {
            "frames": [first, last],
            "podsim_fired": fired,
            "watcher_received": watched_n,
            "recorded": recorded_in,
            "lost_watcher": fired as i64 - watched_n as i64,
            "lost_recording": fired as i64 - recorded_in as i64,
            "watcher_frame_gaps": gaps,
            "degraded": degraded,
        },
        "input_errors_in_window": input_errors,
        "eo_latency_ms": {"p50": p50, "p99": p99, "max": max, "samples": lat.len()},
        "watcher": {"lines": w.lines, "end": w.end},
        "health_last": w.health.as_ref().map(|h| json!({
            "status": h["status"], "dropped": h["dropped"], "clients": h["clients"],
            "eos": h["eos"], "degraded": h["degraded"]})),
        "loadavg": {"start": load0, "end": load1},
        "podsim": {"summary": sim_summary, "exit": sim_exit.map(|s| s.to_string())},
        "recording_bytes": rec_bytes,
    });
    let text = serde_json::to_string_pretty(&summary).unwrap();
    println!("{text}");
    if let Some(p) = &o.out {
        std::fs::write(p, format!("{text}\n")).unwrap();
    }
    let rows = [
        ("input", format!("{msg_rate:.0} msg/s ({}× nominal)", o.scale)),
        ("window", format!("{window_s:.0} s, {} slow clients + 1 watcher", o.slow_clients)),
        ("podd CPU", format!("{cpu_pct:.1} % of a core, {:.1} µs/msg", 1e6 * (cpu1 - cpu0) / msgs)),
        (
            "podd RSS",
            format!(
                "max {:.1} MiB, slope {rss_slope:+.1} KiB/min, second half {rss_slope_2nd:+.1} \
                 KiB/min ({} samples)",
                rss_max as f64 / 1024.0,
                rss.len()
            ),
        ),
        (
            "exposures",
            format!(
                "podsim {fired}, watcher {watched_n}, recorded {recorded_in}: lost {} / {}; \
                 {gaps} frame gaps, {degraded} degraded",
                fired as i64 - watched_n as i64,
                fired as i64 - recorded_in as i64
            ),
        ),
        ("EO latency", format!("p50 {p50:.2} ms, p99 {p99:.2} ms, max {max:.2} ms")),
        (
            "device input",
            format!(
                "POS + GNSS decode errors in the window {input_errors}; podsim's bytes overrun \
                 over its whole run (start and stop included) POS {} GNSS {}",
                sim_summary["overrun_bytes"][0], sim_summary["overrun_bytes"][1]
            ),
        ),
        (
            "ctx switches",
            format!(
                "{:.3} voluntary + {:.3} involuntary per msg ({} threads)",
                dv as f64 / msgs,
                dn as f64 / msgs,
                ctx1.2
            ),
        ),
        (
            "load average",
            format!(
                "{:.2} {:.2} {:.2} at the start, {:.2} {:.2} {:.2} at the end",
                load0[0], load0[1], load0[2], load1[0], load1[1], load1[2]
            ),
        ),
    ];
    eprintln!("\n| soak | |\n|---|---|");
    for (k, v) in rows {
        eprintln!("| {k} | {v} |");
    }
}

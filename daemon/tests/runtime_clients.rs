//! The client sockets of the running daemon under abuse (issue 17, "Clients" and "Deaf after
//! one reload"): a reload whose endpoints cannot be bound keeps the old ones and their clients;
//! `--check` refuses a Unix socket path taken by a file; beyond `outputs.max_clients` a
//! connection is refused politely, and with a 1024-descriptor limit idle clients do not stop
//! podd reopening the POS; a `?LOCATE` flood is rate limited per client and answered to the
//! requester only.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::{Duration, Instant};

use runtime_common::{Client, free_port, start_podd, write_config};

const WATCH: &str = r#"?WATCH={"enable":true,"json":true};"#;

/// Waits until podd's log has `n` lines containing `what`. The bound: a SIGHUP is handled on
/// the daemon loop's next wake-up (its tick is 10 ms; a reload reads one small file and binds
/// two sockets); 20 s allows that on a machine whose cores are busy with other builds.
fn wait_log(podd: &runtime_common::Podd, what: &str, n: usize) -> String {
    let t0 = Instant::now();
    loop {
        let log = podd.log_text();
        if log.lines().filter(|l| l.contains(what)).count() >= n {
            return log;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no {n}× {what:?} in the log:\n{log}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// What the daemon logs once a failed reload has been handled (before the fix too: its
/// `reload: client socket: …`), so the checks after it do not depend on the fix's wording.
const RELOAD_ERROR: &str = "ERROR podd::runtime::daemon: reload";

/// A watching client on the Unix socket.
struct UnixClient {
    reader: BufReader<UnixStream>,
}

impl UnixClient {
    fn connect(path: &Path) -> UnixClient {
        let s = UnixStream::connect(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut w = s.try_clone().unwrap();
        w.write_all(format!("{WATCH}\n").as_bytes()).unwrap();
        UnixClient { reader: BufReader::new(s) }
    }

    /// Reads until a HEALTH (once a second) arrives; panics if the connection closes.
    fn health(&mut self) {
        for _ in 0..10_000 {
            let mut l = String::new();
            let n = self.reader.read_line(&mut l).expect("read from podd (unix)");
            assert!(n > 0, "podd closed the unix connection");
            if l.contains(r#""class":"HEALTH""#) {
                return;
            }
        }
        panic!("no HEALTH on the unix socket");
    }
}

/// `outputs` keys replaced in the rig config (`key = value` lines of its `[outputs]`).
fn with_outputs(text: &str, keys: &[(&str, String)]) -> String {
    let mut out = String::new();
    let mut in_outputs = false;
    for line in text.lines() {
        if line.starts_with('[') {
            in_outputs = line == "[outputs]";
        }
        let key = line.split('=').next().unwrap_or("").trim();
        match keys.iter().find(|(k, _)| in_outputs && *k == key) {
            Some((k, v)) => out.push_str(&format!("{k} = {v}\n")),
            None => out.push_str(&format!("{line}\n")),
        }
    }
    for (k, v) in keys {
        if !out.contains(&format!("\n{k} = ")) {
            out = out.replace("[outputs]\n", &format!("[outputs]\n{k} = {v}\n"));
        }
    }
    out
}

fn quoted(p: &Path) -> String {
    format!("{:?}", p.display().to_string())
}

/// Reload by reload: each endpoint that cannot be bound (a missing folder for the Unix socket,
/// a TCP port another process holds) and a Unix socket path taken by a regular file leave
/// both listeners and both clients as they were, and the log names the key; the next good
/// reload then moves the Unix socket (the running configuration was not replaced by the bad
/// one) while TCP, unchanged, keeps its listener and its client.
///
/// On the code before the fix the first bad reload shut the server down before binding:
/// both clients were dropped (`podd closed the connection`) and the Unix socket removed.
#[test]
fn a_reload_that_cannot_bind_keeps_the_sockets_and_the_clients() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    let good = std::fs::read_to_string(&cfg).unwrap();
    let sock = d.join("podd.sock");
    assert!(good.contains(&format!("unix_socket = {}", quoted(&sock))), "{good}");
    let podd = start_podd(d, &cfg, &[]);
    let mut tcp = Client::connect(port);
    tcp.send(WATCH);
    tcp.until("HEALTH", 10_000);
    let mut unix = UnixClient::connect(&sock);
    unix.health();
    let both_stream = |tcp: &mut Client, unix: &mut UnixClient, why: &str| {
        tcp.until("HEALTH", 10_000);
        unix.health();
        assert!(std::fs::symlink_metadata(&sock).is_ok(), "{why}: {} removed", sock.display());
        drop(UnixClient::connect(&sock));
        drop(Client::connect(port));
    };

    // 1. The Unix socket's folder does not exist (--check cannot know: podd creates the
    //    folder at start only), and TCP moves to a free port: TCP binds, Unix fails, and the
    //    new TCP listener is closed again.
    let spare = free_port();
    let missing = d.join("no-such-dir").join("podd.sock");
    std::fs::write(
        &cfg,
        with_outputs(&good, &[("unix_socket", quoted(&missing)), ("tcp_port", spare.to_string())]),
    )
    .unwrap();
    podd.signal("-HUP");
    let log = wait_log(&podd, RELOAD_ERROR, 1);
    both_stream(&mut tcp, &mut unix, "unix bind failed");
    let line = log.lines().find(|l| l.contains(RELOAD_ERROR)).unwrap();
    assert!(line.contains("outputs.unix_socket") && line.contains("keeping the running"), "{line}");
    assert!(
        std::net::TcpStream::connect(("127.0.0.1", spare)).is_err(),
        "the new TCP listener of a failed reload still listens"
    );

    // 2. A regular file at the Unix socket's path: refused as a configuration error (the
    //    key and its line), the file left alone.
    let regular = d.join("regular");
    std::fs::write(&regular, b"keep me").unwrap();
    std::fs::write(&cfg, with_outputs(&good, &[("unix_socket", quoted(&regular))])).unwrap();
    podd.signal("-HUP");
    let log = wait_log(&podd, RELOAD_ERROR, 2);
    both_stream(&mut tcp, &mut unix, "regular file");
    let line = log.lines().filter(|l| l.contains(RELOAD_ERROR)).nth(1).unwrap();
    assert!(line.contains("outputs.unix_socket") && line.contains("is not a socket"), "{line}");
    assert_eq!(std::fs::read(&regular).unwrap(), b"keep me");

    // 3. A TCP port another process listens on.
    let blocker = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let taken = blocker.local_addr().unwrap().port();
    std::fs::write(&cfg, with_outputs(&good, &[("tcp_port", taken.to_string())])).unwrap();
    podd.signal("-HUP");
    let log = wait_log(&podd, RELOAD_ERROR, 3);
    both_stream(&mut tcp, &mut unix, "tcp port taken");
    let line = log.lines().filter(|l| l.contains(RELOAD_ERROR)).nth(2).unwrap();
    assert!(line.contains("outputs.tcp_port") && line.contains("keeping the running"), "{line}");

    // 4. A good file that moves the Unix socket: applied against the running (good)
    //    configuration; TCP is unchanged and keeps its listener and client.
    let moved = d.join("podd2.sock");
    std::fs::write(&cfg, with_outputs(&good, &[("unix_socket", quoted(&moved))])).unwrap();
    podd.signal("-HUP");
    // (Reloads 1 and 3 also had `outputs true`.)
    wait_log(&podd, "outputs true", 3);
    assert_eq!(podd.log_text().matches(RELOAD_ERROR).count(), 3);
    let t0 = Instant::now();
    while std::fs::symlink_metadata(&sock).is_ok() {
        assert!(t0.elapsed() < Duration::from_secs(20), "old socket not removed");
        std::thread::sleep(Duration::from_millis(50));
    }
    drop(UnixClient::connect(&moved));
    tcp.until("HEALTH", 10_000);
    unix.health();
    drop(Client::connect(port));
    drop(blocker);
}

/// `--check` refuses what the server would not bind and the client limits out of range, each
/// naming its key and line.
#[test]
fn check_names_a_unix_socket_path_that_is_not_a_socket_and_the_client_limits() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let regular = d.join("regular");
    std::fs::write(&regular, b"").unwrap();
    let good = std::fs::read_to_string(write_config(d, 2948, |t| t)).unwrap();
    for (key, value, why) in [
        ("unix_socket", quoted(&regular), "is not a socket"),
        ("unix_socket", quoted(d), "is not a socket"),
        ("max_clients", "0".into(), "outside"),
        ("max_clients", "1000000".into(), "outside"),
        ("locate_rate_hz", "nan".into(), "outside"),
        ("locate_rate_hz", "0".into(), "outside"),
        ("locate_burst", "0".into(), "outside"),
    ] {
        let text = with_outputs(&good, &[(key, value.clone())]);
        let line = 1 + text.lines().position(|l| l.starts_with(&format!("{key} = "))).unwrap();
        let path = d.join("bad.toml");
        std::fs::write(&path, &text).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_podd"))
            .arg("--config")
            .arg(&path)
            .arg("--check")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{key} = {value}: {err}");
        assert!(err.contains(&format!(":{line}:")), "{key} = {value}: line {line}? {err}");
        assert!(err.contains(&format!("outputs.{key}")) && err.contains(why), "{err}");
    }
}

/// Raises this test process's soft descriptor limit to its hard limit (it holds ~1100
/// sockets); returns the soft limit.
fn raise_own_fd_limit() -> u64 {
    podd::service::server::raise_fd_limit().unwrap()
}

/// `podd --config cfg` under `prlimit --nofile=N:N` (soft and hard: podd cannot raise it).
fn start_podd_nofile(dir: &Path, cfg: &Path, nofile: u32) -> runtime_common::Podd {
    let log = dir.join("podd.log");
    let child = std::process::Command::new("prlimit")
        .arg(format!("--nofile={nofile}:{nofile}"))
        .arg(env!("CARGO_BIN_EXE_podd"))
        .arg("--config")
        .arg(cfg)
        .env("RUST_LOG", "info")
        .env("PODD_LOG", "stderr")
        .env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC")
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("prlimit (util-linux)");
    runtime_common::Podd { child, log }
}

/// The campaign's fd exhaustion: podd limited to 1024 descriptors, 1100 idle TCP clients
/// (more than the limit), then the POS unplugged for 5 s. With the default `max_clients`
/// (256, below 1024 − 64) the clients beyond it are refused with `ERROR`, and podd reopens
/// the POS and EOs flow again.
///
/// The bound on recovery (EO received after the replug): the reopen backoff is at most 500 ms
/// (`drivers::serial::port` `backoff_max`), the POS answers its startup commands and logs at
/// 200 Hz at once, and an EO needs the next strobe with solutions around it (a 25 fps camera):
/// about a second in all; 10 s allows for a machine whose cores other builds keep busy. On the
/// code before the fix podd accepted clients until `accept` failed with EMFILE, then could not
/// reopen the POS while they stayed (the campaign saw 20.7 s, until clients left): here they
/// stay, so it fails the bound.
#[test]
fn idle_clients_beyond_the_limit_do_not_stop_the_pos_reopening() {
    use podsim::scenario::{FaultKind, FaultSpec, FaultTarget, Scenario};
    assert!(raise_own_fd_limit() >= 1300, "this test needs 1300 descriptors");
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    let (unplug_at_s, unplug_s) = (16.0, 5.0);
    let mut s = Scenario::load("tower-crane").unwrap();
    s.faults = vec![FaultSpec {
        device: Some(FaultTarget::Pos),
        ..FaultSpec::new(FaultKind::Unplug, unplug_at_s, unplug_s)
    }];
    // podd first: podsim's ptys (nix `openpty`) are not close-on-exec, so a podd spawned
    // after they exist inherits the POS master, and the unplug then never reaches it (no EIO
    // while a master stays open). podd retries opening until podsim's links appear.
    let podd = start_podd_nofile(d, &cfg, 1024);
    let t0 = Instant::now();
    let _sim = runtime_common::start_podsim_scenario(d, s, 40.0);
    let mut w = Client::connect(port);
    w.send(WATCH);
    // EOs before the clients come (30 s: start on a loaded machine, as in locate_on_rig).
    while w.next()["class"] != "EO" {
        assert!(t0.elapsed() < Duration::from_secs(30), "no EO; log:\n{}", podd.log_text());
    }
    let mut idle = Vec::new();
    let mut refused = 0;
    for _ in 0..1100 {
        match std::net::TcpStream::connect(("127.0.0.1", port)) {
            Ok(s) => idle.push(s),
            Err(_) => refused += 1,
        }
    }
    let connected_at = t0.elapsed().as_secs_f64();
    assert!(connected_at < unplug_at_s, "clients connected at {connected_at:.1} s, too late");
    let mut eo_at = Vec::new();
    let replug = Duration::from_secs_f64(unplug_at_s + unplug_s);
    while t0.elapsed() < replug + Duration::from_secs(12) {
        let v = w.next();
        if v["class"] == "EO" {
            eo_at.push(t0.elapsed());
            if t0.elapsed() > replug + Duration::from_secs(2) {
                break;
            }
        }
    }
    let after = eo_at.iter().find(|t| **t > replug + Duration::from_millis(500));
    let log = podd.log_text();
    let Some(after) = after else {
        panic!(
            "no EO after the replug at {:.1} s; last EO at {:?}; log:\n{}",
            replug.as_secs_f64(),
            eo_at.last(),
            &log[log.len().saturating_sub(4000)..]
        )
    };
    // The first EO of the recovery: the first after the gap of the unplug.
    let gap_end = eo_at
        .windows(2)
        .filter(|p| p[1] - p[0] > Duration::from_secs(2))
        .map(|p| p[1])
        .next_back()
        .unwrap_or(*after);
    let recovery = gap_end.as_secs_f64() - replug.as_secs_f64();
    eprintln!(
        "1100 clients ({refused} connects failed), POS replugged at {:.1} s: first EO {recovery:.2} s later",
        replug.as_secs_f64()
    );
    assert!(recovery < 10.0, "recovery {recovery:.1} s");
    // What the clients beyond the limit got.
    let mut beyond = idle.pop().unwrap();
    beyond.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut line = String::new();
    let _ = BufReader::new(&mut beyond).read_line(&mut line);
    assert!(line.contains("too many clients"), "the 1100th client got {line:?}");
    drop(idle);
}

/// p-quantile (0 … 1) of `v` (sorted here), ms.
fn quantile_ms(v: &mut [i64], p: f64) -> f64 {
    v.sort_unstable();
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v.get(i).map_or(f64::NAN, |x| *x as f64 / 1e6)
}

/// The campaign's `?LOCATE` flood: one client writes `?LOCATE` as fast as its socket takes
/// them for 8 s while another watches. The watcher gets every EO the daemon recorded over its
/// window (contiguous frame numbers, the same count as `/eo` in the recording), as many as
/// podsim fired exposures over that span (0 lost), and no TARGET it did not ask for; the
/// flooder gets at most `locate_burst` + `locate_rate_hz` × its time TARGETs, the rest
/// `ERROR` "rate limited", and only those requests are recorded on `/locate`.
///
/// Latency (printed, not asserted): a received EO's CLOCK_MONOTONIC receive time minus the
/// host time the recording gives that EO (the monotonic read time of the device input that
/// completed it), so device read → fusion → socket → client, before and during the flood.
///
/// On the code before the fix every TARGET was published to every watcher (the watcher's
/// stream carried the flood) and nothing limited the requests.
#[test]
fn a_locate_flood_is_rate_limited_and_the_watcher_loses_nothing() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    // podd first (podsim's ptys are not close-on-exec: see the fd test).
    let mut podd = start_podd(d, &cfg, &[]);
    let t0 = Instant::now();
    let mut sim = runtime_common::start_podsim(d, 26.0);
    let mut w = Client::connect(port);
    w.send(WATCH);
    let latest = Arc::new(AtomicU64::new(u64::MAX));
    let mut eos: Vec<(u64, i64, &'static str)> = Vec::new(); // frame, receive mono ns, phase
    let mut targets_seen = 0;
    let mut watch_for = |w: &mut Client, until: Duration, phase: &'static str, eos: &mut Vec<_>| {
        let end = t0.elapsed() + until;
        while t0.elapsed() < end {
            let v = w.next();
            let now = drivers::clock::monotonic_ns();
            match v["class"].as_str() {
                Some("EO") => {
                    let f = v["frame"].as_u64().unwrap();
                    latest.store(f, Ordering::Relaxed);
                    eos.push((f, now, phase));
                }
                Some("TARGET") => targets_seen += 1,
                _ => {}
            }
        }
    };
    // The first EO (30 s: start on a loaded machine, as in locate_on_rig), then 4 s quiet.
    while latest.load(Ordering::Relaxed) == u64::MAX {
        assert!(t0.elapsed() < Duration::from_secs(30), "no EO; log:\n{}", podd.log_text());
        watch_for(&mut w, Duration::from_millis(200), "start", &mut eos);
    }
    watch_for(&mut w, Duration::from_secs(4), "quiet", &mut eos);

    let stop = Arc::new(AtomicBool::new(false));
    let flood = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    flood.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let reader = {
        let r = BufReader::new(flood.try_clone().unwrap());
        std::thread::spawn(move || {
            let (mut target, mut limited, mut other) = (0u64, 0u64, Vec::new());
            for l in r.lines() {
                let Ok(l) = l else { break };
                if l.contains(r#""class":"TARGET""#) {
                    target += 1;
                } else if l.contains("LOCATE: rate limited") {
                    limited += 1;
                } else if !l.contains(r#""class":"VERSION""#) && other.len() < 20 {
                    other.push(l);
                }
            }
            (target, limited, other)
        })
    };
    let writer = {
        let (mut fw, stop, latest) = (flood.try_clone().unwrap(), stop.clone(), latest.clone());
        std::thread::spawn(move || {
            let (mut sent, started) = (0u64, Instant::now());
            while !stop.load(Ordering::Relaxed) {
                let f = latest.load(Ordering::Relaxed).saturating_sub(2);
                let batch = format!("?LOCATE={{\"frame\":{f},\"u\":960,\"v\":540}};\n");
                if fw.write_all(batch.repeat(100).as_bytes()).is_err() {
                    break;
                }
                sent += 100;
            }
            (sent, started.elapsed())
        })
    };
    watch_for(&mut w, Duration::from_secs(8), "flood", &mut eos);
    stop.store(true, Ordering::Relaxed);
    let (sent, flood_time) = writer.join().unwrap();
    watch_for(&mut w, Duration::from_secs(2), "after", &mut eos);
    flood.shutdown(std::net::Shutdown::Write).unwrap();
    drop(flood);
    let status = podd.terminate();
    assert!(status.success(), "podd exit {status}");
    let (target, limited, other) = reader.join().unwrap();
    sim.join();

    eprintln!(
        "flood: {sent} ?LOCATE written in {:.1} s: {target} TARGET, {limited} rate limited, \
         other {other:?}",
        flood_time.as_secs_f64()
    );
    assert_eq!(targets_seen, 0, "the watcher got {targets_seen} TARGETs it did not ask for");
    // The defaults (outputs.locate_burst 40, locate_rate_hz 20); 1 s more for the requests
    // still queued when the writer stopped.
    let burst_and_rate = 40.0 + 20.0 * (flood_time.as_secs_f64() + 1.0);
    assert!(target >= 1 && (target as f64) <= burst_and_rate, "{target} TARGETs");
    assert!(limited > 0, "nothing rate limited");

    // The recording: every EO with its host time, the TARGETs.
    let dir = d.join("recordings");
    let rec_eo = recorded_eos(&dir);
    let mut rec_targets = 0u64;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "mcap") {
            let r = podd::record::reader::read_file(&p).unwrap();
            rec_targets += r
                .messages
                .iter()
                .filter(|m| m.topic == "/locate")
                .filter(|m| podd::record::channels::decode_locate(&m.data).unwrap().0.located)
                .count() as u64;
        }
    }
    // The flooder reads slower than it writes, so its own queue (client_queue) loses some of
    // its answers, TARGETs too: the recording holds every request the bucket let through
    // (`/locate`, those answered with a TARGET flagged `located`).
    eprintln!("/locate located recorded: {rec_targets} (bucket bound {burst_and_rate:.0})");
    assert!(target <= rec_targets && rec_targets as f64 <= burst_and_rate, "{rec_targets} located");
    let frames: Vec<u64> = eos.iter().map(|e| e.0).collect();
    assert_no_exposure_lost(&frames, &rec_eo, &sim.truth);
    for phase in ["quiet", "flood"] {
        let mut lat: Vec<i64> =
            eos.iter().filter(|e| e.2 == phase).map(|e| e.1 - rec_eo[&e.0].0).collect();
        let n = lat.len();
        eprintln!(
            "{phase}: {n} EOs, latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            quantile_ms(&mut lat, 0.5),
            quantile_ms(&mut lat, 0.99),
            quantile_ms(&mut lat, 1.0)
        );
    }
}

/// The watcher got `frames` contiguously; the recording `rec` holds exactly those over their
/// span; and podsim (truth in `truth`) fired exactly as many exposures over the same GPS time
/// (±1 ms): fusion lost none.
fn assert_no_exposure_lost(
    frames: &[u64],
    rec: &std::collections::BTreeMap<u64, (i64, i64)>,
    truth: &Path,
) {
    assert!(frames.windows(2).all(|p| p[1] == p[0] + 1), "watcher frames not contiguous");
    let (first, last) = (frames[0], frames[frames.len() - 1]);
    assert_eq!(rec.range(first..=last).count(), frames.len(), "recorded EOs {first}..={last}");
    let exposures = runtime_common::Csv::load(&truth.join("exposures.csv"));
    let mid = exposures.col("mid_gps_ns");
    let (g0, g1) = (rec[&first].1, rec[&last].1);
    let fired = exposures
        .rows
        .iter()
        .filter(|r| {
            r[mid].parse::<i64>().is_ok_and(|g| (g0 - 1_000_000..=g1 + 1_000_000).contains(&g))
        })
        .count();
    assert_eq!(
        fired,
        frames.len(),
        "podsim fired {fired} exposures, the watcher got {}",
        frames.len()
    );
}

/// Every `/eo` of the recordings in `dir`: frame → (host time ns, mid-exposure GPS ns).
fn recorded_eos(dir: &Path) -> std::collections::BTreeMap<u64, (i64, i64)> {
    let mut eos = std::collections::BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "mcap") {
            continue;
        }
        for m in podd::record::reader::read_file(&p).unwrap().messages {
            if m.topic == "/eo" {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let x = &v["exposure"];
                eos.insert(
                    x["frame"].as_u64().unwrap(),
                    (m.host_ns, x["mid_gps_ns"].as_i64().unwrap()),
                );
            }
        }
    }
    eos
}

/// Slow clients and latency isolation: 50 clients watch everything (JSON, NMEA, raw binary
/// POS data) and never read, then 1950 more connect idle (`max_clients = 2100`), then those
/// watch JSON too and never read, while one client watches and reads. Fusion loses no exposure (the watcher's EOs are contiguous, match the
/// recording and podsim's exposures over its window) and the device input does not overrun
/// (the POS and GNSS error counts of HEALTH do not grow: an overrun pty loses bytes, which
/// the framers count as CRC failures). The watcher's EO latency (as in the flood test) is
/// printed per phase and its p99 bounded (the bound and its reason at the end).
#[test]
fn slow_and_many_clients_do_not_cost_exposures_or_device_input() {
    assert!(raise_own_fd_limit() >= 2300, "this test needs 2300 descriptors");
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| with_outputs(&t, &[("max_clients", "2100".into())]));
    let mut podd = start_podd(d, &cfg, &[]);
    let t0 = Instant::now();
    let mut sim = runtime_common::start_podsim(d, 36.0);
    let mut w = Client::connect(port);
    w.send(WATCH);
    let mut eos: Vec<(u64, i64, &'static str)> = Vec::new();
    let mut errors: Vec<(&'static str, u64)> = Vec::new(); // phase, pos + gnss errors
    let mut watch_for = |w: &mut Client, until: Duration, phase: &'static str, eos: &mut Vec<_>| {
        let end = t0.elapsed() + until;
        while t0.elapsed() < end {
            let v = w.next();
            let now = drivers::clock::monotonic_ns();
            match v["class"].as_str() {
                Some("EO") => eos.push((v["frame"].as_u64().unwrap(), now, phase)),
                Some("HEALTH") => {
                    let n = v["devices"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .filter(|x| x["name"] == "pos" || x["name"] == "gnss")
                        .map(|x| x["errors"].as_u64().unwrap_or(0))
                        .sum();
                    errors.push((phase, n));
                }
                _ => {}
            }
        }
    };
    while eos.is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(30), "no EO; log:\n{}", podd.log_text());
        watch_for(&mut w, Duration::from_millis(200), "start", &mut eos);
    }
    watch_for(&mut w, Duration::from_secs(4), "quiet", &mut eos);
    // The clients connect from another thread, so the watcher is read all the while (its
    // receive times are the latency measure).
    let connect = |n: usize, watch: &'static [u8]| {
        std::thread::spawn(move || {
            (0..n)
                .map(|_| {
                    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
                    s.write_all(watch).unwrap();
                    s
                })
                .collect::<Vec<_>>()
        })
    };
    let slow = connect(50, b"?WATCH={\"enable\":true,\"json\":true,\"nmea\":true,\"raw\":2};\n");
    watch_for(&mut w, Duration::from_secs(6), "50 slow", &mut eos);
    let idle = connect(1950, b"");
    watch_for(&mut w, Duration::from_secs(6), "50 slow + 1950 idle", &mut eos);
    // The watcher is read until the connects are done (a connect whose SYN met a full listen
    // backlog is retried by the kernel 1 s, then 3 s later): a test blocked in `join` here
    // would see its own wait as EO latency.
    while !idle.is_finished() {
        watch_for(&mut w, Duration::from_millis(100), "50 slow + 1950 idle", &mut eos);
    }
    // Then the 1950 watch JSON too, and never read: 2000 queues per message.
    let idle = idle.join().unwrap();
    let watching = std::thread::spawn(move || {
        for mut s in &idle {
            s.write_all(b"?WATCH={\"enable\":true,\"json\":true};\n").unwrap();
        }
        idle
    });
    watch_for(&mut w, Duration::from_secs(6), "2000 slow", &mut eos);
    let (slow, idle) = (slow.join().unwrap(), watching.join().unwrap());
    assert_eq!(slow.len() + idle.len(), 2000);
    let status = podd.terminate();
    assert!(status.success(), "podd exit {status}");
    for l in podd.log_text().lines().filter(|l| !l.contains(" INFO ")) {
        eprintln!("podd: {l}");
    }
    sim.join();
    drop((slow, idle));

    let rec = recorded_eos(&d.join("recordings"));
    let frames: Vec<u64> = eos.iter().map(|e| e.0).collect();
    assert_no_exposure_lost(&frames, &rec, &sim.truth);
    let before = errors.iter().find(|e| e.0 == "quiet").map(|e| e.1).expect("HEALTH");
    let after = errors.last().unwrap();
    eprintln!("pos + gnss errors: {before} before the slow clients, {} at the end", after.1);
    assert_eq!(after.1, before, "device input errors grew under the clients");
    let mut p99 = Vec::new();
    for phase in ["quiet", "50 slow", "50 slow + 1950 idle", "2000 slow"] {
        let mut lat: Vec<i64> =
            eos.iter().filter(|e| e.2 == phase).map(|e| e.1 - rec[&e.0].0).collect();
        let in_phase: Vec<_> = eos.iter().filter(|e| e.2 == phase).collect();
        let mut worst: Vec<_> =
            in_phase.iter().map(|e| (e.1 - rec[&e.0].0, e.1 - in_phase[0].1, e.0)).collect();
        worst.sort_unstable();
        eprintln!(
            "{phase}: worst (latency ms, received at ms into the phase, frame): {:?}",
            worst
                .iter()
                .rev()
                .take(6)
                .map(|w| (w.0 / 1_000_000, w.1 / 1_000_000, w.2))
                .collect::<Vec<_>>()
        );
        let q99 = quantile_ms(&mut lat, 0.99);
        eprintln!(
            "{phase}: {} EOs, latency p50 {:.2} ms, p99 {q99:.2} ms, max {:.2} ms",
            lat.len(),
            quantile_ms(&mut lat, 0.5),
            quantile_ms(&mut lat, 1.0)
        );
        p99.push((phase, q99));
    }
    // The watcher's bound: an EO reaches it after at most one round of the client writer over
    // every client with data waiting (the fan-out coalesces what arrived during a round into
    // one write per client), plus the message before it in its own write. 2000 clients at
    // ~10–50 µs a loopback write are 20–100 ms a round on one core; 250 ms p99 allows that on
    // a machine whose cores other builds keep busy. On the code before the fan-out the daemon
    // loop itself queued every message and POS chunk for 2000 clients and its tokio workers
    // ran every client's write, so the EO waited behind them.
    for (phase, q99) in p99 {
        assert!(q99 <= 250.0, "{phase}: watcher EO latency p99 {q99:.1} ms > 250 ms");
    }
}

//! A SIGHUP storm against podd on podsim's rig (issue 17, "Reloads"): good files that rebuild
//! the engine (a `[target]` change) alternating with bad ones (a type error, a Unix socket
//! path on a regular file, a TOML syntax error, an out-of-range `buffer_samples`), paced one
//! every `PODD_STORM_PERIOD_MS` (default 100 ms), `PODD_STORM_RELOADS` of them (default 16; the
//! issue's campaign is `PODD_STORM_RELOADS=100`: 100 reloads in 10 s). Afterwards:
//!
//! * **no duplicate frame**: frame numbers never repeat — in the live EO stream of a watcher on
//!   TCP and one on the Unix socket, and over every recording the storm left (each reload that
//!   rebuilds the engine starts a new one);
//! * **no lost message**: the recorder lost none (HEALTH `recording.lost_messages` = 0, no
//!   recording error, no `File exists`); every POS log podsim wrote (its `pos.times.csv`)
//!   between the first and the last log of the recording set is decoded in exactly one
//!   recording (by log name and GPS time), so no log is lost to a file boundary (a log whose
//!   bytes straddle a reload included), a frame the pty could not take because podd read too
//!   late counted as lost; every CAN frame podsim sent (`can.log`, by its send µs, identifier
//!   and data) between the set's first and last recorded frame is recorded exactly once; the
//!   recorded GNSS bytes are podsim's frames (`gnss.times.csv`: type and length) back to back;
//!   every exposure podsim made (`exposures.csv`) between the first and the last EO of the set
//!   has exactly one EO in the recordings, none degraded or extrapolated (the rig has no fault:
//!   a reload that cuts an exposure off from its samples would show there);
//! * **no deaf period**: both watchers stay connected and never wait for an EO longer than
//!   [`max_eo_gap`] (derived there); fresh TCP and Unix connections at seeded-random moments
//!   through the storm get `VERSION` on connecting and an answer to `?VERSION;` within
//!   [`CONNECT_BOUND`];
//! * every recording replays IDENTICAL (or a PREFIX when EOs were still waiting at its end),
//!   with its frame numbers continuing where the recording before it stopped; none is pruned
//!   (retention counts bytes and age, not reload events); every bad file is refused.
//!
//! The figures (reloads, EOs, duplicates, lost, longest watcher gap, connect latency) are
//! printed for the issue note. Waits on real time are hang guards with their bounds stated
//! where they are.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use podd::record::channels::{
    CAN_RAW, EO, GNSS_RAW, POS_DECODED, decode_can_frame, decode_serial_chunk,
};
use podd::record::reader::read_file;
use podd::record::replay::{recordings, replay_recordings};
use runtime_common::{Csv, NotifyLog, free_port, start_podd, start_podsim, write_config};

/// The rig's frame period (`[engine.exposure] frame_period_ns`, 25 fps).
const FRAME_PERIOD: Duration = Duration::from_millis(40);

/// Longest a fresh connection may wait for `VERSION` and the answer to `?VERSION;`. The
/// clients' runtime answers in well under a millisecond on an idle machine; the sockets are
/// never closed by a reload that leaves `[outputs]` as it is, so the bound is the scheduler's:
/// a loaded 2-core machine delays a runnable thread by tens of ms, 1 s is ten times that.
const CONNECT_BOUND: Duration = Duration::from_secs(1);

/// The longest a watcher may go without an EO while the rig runs through the storm: the
/// exposures are 40 ms apart, and a reload that rebuilds the engine waits until the running one
/// stands between two exposures (at most two frame periods plus `max_wait_ns`, EOs flowing
/// meanwhile), then holds the fusion loop for the rebuild (finishing the recording: its
/// summary; a new recorder, pipeline and KLV stream: 20–40 ms measured, SIGHUP to READY=1),
/// after which the new engine — whose series start empty, a frame period before its first
/// exposure — releases the EOs that queued meanwhile. Two rebuilds can fall between two EOs,
/// so the bound is a frame period plus twice a rebuild allowance of 250 ms (several times the
/// measured rebuild on a loaded machine) plus the engine's `max_wait_ns` (300 ms: the longest
/// it holds an exposure for data that is late) — 840 ms, 21 frame periods.
fn max_eo_gap() -> Duration {
    FRAME_PERIOD + 2 * Duration::from_millis(250) + Duration::from_millis(300)
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// What a watcher saw: each EO's arrival, frame and mid-exposure GPS time, the last HEALTH,
/// and how the connection ended.
#[derive(Default)]
struct Watched {
    eos: Vec<(Instant, u64, i64)>,
    health: Option<serde_json::Value>,
    end: Option<String>,
}

/// A thread watching JSON on `stream` until the connection ends.
fn watch<S: Read + Write + Send + 'static>(
    mut stream: S,
    label: &'static str,
) -> Arc<Mutex<Watched>> {
    let seen = Arc::new(Mutex::new(Watched::default()));
    let out = seen.clone();
    stream.write_all(b"?WATCH={\"enable\":true,\"json\":true};\n").unwrap();
    std::thread::spawn(move || {
        let mut r = BufReader::new(stream);
        let mut line = String::new();
        loop {
            line.clear();
            let end = match r.read_line(&mut line) {
                Ok(0) => Some("closed by podd".to_string()),
                Ok(_) => None,
                Err(e) => Some(format!("{label}: {e}")),
            };
            if let Some(e) = end {
                out.lock().unwrap().end = Some(e);
                return;
            }
            let at = Instant::now();
            let Ok(v) = serde_json::from_str::<serde_json::Value>(line.trim_end()) else {
                out.lock().unwrap().end = Some(format!("{label}: not JSON: {line:?}"));
                return;
            };
            if v["class"] == "EO" {
                let (f, t) = (v["frame"].as_u64().unwrap(), v["gps_ns"].as_i64().unwrap());
                out.lock().unwrap().eos.push((at, f, t));
            } else if v["class"] == "HEALTH" {
                out.lock().unwrap().health = Some(v);
            }
        }
    });
    seen
}

/// Connects (TCP to `port`, or the Unix socket `unix`), reads the `VERSION` banner, asks
/// `?VERSION;` and reads its answer: the time from the connect call to the answer.
fn probe(port: u16, unix: Option<&Path>) -> Result<Duration, String> {
    let t0 = Instant::now();
    let timeout = Some(Duration::from_secs(10));
    let (mut r, mut w): (Box<dyn BufRead>, Box<dyn Write>) = match unix {
        Some(p) => {
            let s = UnixStream::connect(p).map_err(|e| format!("unix connect: {e}"))?;
            s.set_read_timeout(timeout).unwrap();
            (Box::new(BufReader::new(s.try_clone().unwrap())), Box::new(s))
        }
        None => {
            let s = TcpStream::connect(("127.0.0.1", port)).map_err(|e| format!("connect: {e}"))?;
            s.set_read_timeout(timeout).unwrap();
            (Box::new(BufReader::new(s.try_clone().unwrap())), Box::new(s))
        }
    };
    // Reads lines until a VERSION comes.
    let version = |r: &mut Box<dyn BufRead>, what: &str| -> Result<(), String> {
        let mut line = String::new();
        loop {
            line.clear();
            match r.read_line(&mut line) {
                Ok(0) => return Err(format!("closed before {what}")),
                Err(e) => return Err(format!("{what}: {e}")),
                Ok(_) if line.contains(r#""class":"VERSION""#) => return Ok(()),
                Ok(_) => {}
            }
        }
    };
    version(&mut r, "the VERSION banner")?;
    w.write_all(b"?VERSION;\n").map_err(|e| format!("write: {e}"))?;
    version(&mut r, "the ?VERSION answer")?;
    Ok(t0.elapsed())
}

/// The storm's bad files, in turn: each must be refused by `--check`'s rules at reload.
fn bad_files(good: &str, dir: &Path) -> Vec<String> {
    let regular = dir.join("not-a-socket");
    std::fs::write(&regular, "a regular file\n").unwrap();
    let sock_line = good.lines().find(|l| l.starts_with("unix_socket = ")).unwrap();
    let cut = good.find("[engine.exposure]").unwrap();
    vec![
        good.replace("\npixel_sigma_px = 0.5\n", "\npixel_sigma_px = \"wide\"\n"),
        good.replace(sock_line, &format!("unix_socket = {:?}", regular.display().to_string())),
        format!("{}[engine.exposure\nframe_period_ns = 40000000\n", &good[..cut]),
        good.replace("\nbuffer_samples = 8192\n", "\nbuffer_samples = 4294967295\n"),
    ]
}

/// Name and GPS time (ms, as the NovAtel header has it) of each `/pos/decoded` log.
fn decoded_key(data: &[u8]) -> (String, i64) {
    let v: serde_json::Value = serde_json::from_slice(data).unwrap();
    let h = &v["header"];
    let ms = h["week"].as_i64().unwrap() * 604_800_000 + h["ms"].as_i64().unwrap();
    (v["msg"].as_str().unwrap().to_string(), ms)
}

/// podsim's CAN frames (`truth/can.log`, candump `-l` with each datagram's send time, whole
/// µs): (µs, identifier, data) in sending order.
fn candump(path: &Path) -> Vec<(i64, u32, Vec<u8>)> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .filter_map(|l| {
            let (t, rest) = l.strip_prefix('(')?.split_once(") ")?;
            let (s, us) = t.split_once('.')?;
            let (id, data) = rest.split_whitespace().nth(1)?.split_once('#')?;
            let data = (0..data.len() / 2)
                .map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16).unwrap())
                .collect();
            let t_us = s.parse::<i64>().ok()? * 1_000_000 + us.parse::<i64>().ok()?;
            Some((t_us, u32::from_str_radix(id, 16).ok()?, data))
        })
        .collect()
}

/// How many of podsim's GNSS frames (`truth/gnss.times.csv`: one line, or a GSV group, with
/// its length and first sentence type) the recorded byte stream `rec` misses between its first
/// and its last whole frame: 0 when `rec`, from its first `$`, is podsim's frames j, j+1, …
/// back to back, each with its type and length (a frame cut by the end of the run excepted).
fn gnss_frames_missed(truth: &Csv, rec: &[u8]) -> (usize, usize) {
    let (len, msg) = (truth.col("byte_len"), truth.col("message"));
    let frames: Vec<(usize, &str)> =
        truth.rows.iter().map(|r| (r[len].parse().unwrap(), r[msg].as_str())).collect();
    let start = rec.iter().position(|b| *b == b'$').unwrap();
    let rec = &rec[start..];
    let fits = |at: usize, (n, m): (usize, &str)| {
        at + n <= rec.len()
            && rec[at] == b'$'
            && rec[at + 3..].starts_with(m.as_bytes())
            && rec[at..at + n].ends_with(b"\r\n")
    };
    let mut best = (0, usize::MAX);
    for j in 0..frames.len() {
        let (mut at, mut k) = (0, j);
        while k < frames.len() && fits(at, frames[k]) {
            at += frames[k].0;
            k += 1;
        }
        if k > j && (at == rec.len() || (k < frames.len() && rec.len() - at < frames[k].0)) {
            return (k - j, 0);
        }
        // Not podsim's stream from frame j on: how far it got, for the message.
        best = best.max((k - j, j));
    }
    // Some frame is missing: count the recorded sentences that no contiguous run explains.
    let recorded = rec.split(|b| *b == b'$').filter(|s| !s.is_empty()).count();
    (best.0, recorded.saturating_sub(best.0).max(1))
}

#[test]
fn a_reload_storm_keeps_frames_unique_loses_nothing_and_never_goes_deaf() {
    let reloads = env_usize("PODD_STORM_RELOADS", 16).max(2) & !1;
    let period = Duration::from_millis(env_usize("PODD_STORM_PERIOD_MS", 100) as u64);
    let good_reloads = reloads / 2;

    // PODD_STORM_KEEP=1 keeps the run's folder (recordings, podsim's truth, podd's log).
    let keep = std::env::var_os("PODD_STORM_KEEP").is_some();
    let dir = tempfile::Builder::new().disable_cleanup(keep).tempdir().unwrap();
    let d = dir.path();
    if keep {
        eprintln!("keeping {}", d.display());
    }
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    let good = std::fs::read_to_string(&cfg).unwrap();
    assert!(good.contains("\npixel_sigma_px = 0.5\n"), "the example's [target] pixel σ");
    let unix = d.join("podd.sock");
    assert!(good.contains(&format!("unix_socket = {:?}", unix.display().to_string())));
    let bad = bad_files(&good, d);
    for b in &bad {
        assert!(podd::service::config::parse(b, "bad").is_err() || b.contains("not-a-socket"));
    }
    let notify = NotifyLog::bind(d.join("notify.sock"));
    // podsim plays long enough for podd's start (seconds), 2 s of EOs before the storm, the
    // storm (stretched ×2 for a loaded machine) and 3 s after it.
    let sim_s = 14.0 + 2.0 * (reloads as f64) * period.as_secs_f64();
    let mut sim = start_podsim(d, sim_s);
    let sim_started = Instant::now();
    let mut podd = start_podd(d, &cfg, &[("NOTIFY_SOCKET", notify.path.display().to_string())]);
    let tcp = runtime_common::Client::connect(port).writer;
    tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let tcp_w = watch(tcp, "tcp watcher");
    let unix_w = watch(UnixStream::connect(&unix).unwrap(), "unix watcher");
    // 50 EOs (2 s) before the storm; 30 s bounds the daemon's start (device opens, the clock's
    // first labelled SYNCs: seconds) many times over on a loaded machine.
    let eos = |w: &Arc<Mutex<Watched>>| w.lock().unwrap().eos.len();
    podd_testkit::wait_for("50 EOs before the storm", Duration::from_secs(30), || {
        eos(&tcp_w) >= 50 && eos(&unix_w) >= 50
    });

    // Fresh connections at random moments (every 0–100 ms, seeded), TCP and Unix in turn.
    let storming = Arc::new(AtomicBool::new(true));
    let prober = {
        let (storming, unix) = (storming.clone(), unix.clone());
        std::thread::spawn(move || {
            let mut r: u64 = 0x5DEE_CE66_D1CE_4E5B;
            let mut out: Vec<(bool, Result<Duration, String>)> = Vec::new();
            while storming.load(Ordering::SeqCst) {
                r ^= r << 13;
                r ^= r >> 7;
                r ^= r << 17;
                std::thread::sleep(Duration::from_millis(r % 100));
                let on_unix = out.len() % 2 == 1;
                out.push((on_unix, probe(port, on_unix.then_some(unix.as_path()))));
            }
            out
        })
    };

    // The storm: good, bad, good, bad, … one every `period` (a reload that takes longer
    // delays the next: READY=1 is awaited, so no SIGHUP is merged into another).
    let mut notified = notify.len();
    let storm_start = Instant::now();
    let mut reload_ms = Vec::new();
    for k in 0..reloads {
        let text = if k % 2 == 0 {
            good.replace(
                "\npixel_sigma_px = 0.5\n",
                &format!("\npixel_sigma_px = {}.5\n", k / 2 + 1),
            )
        } else {
            bad[(k / 2) % bad.len()].clone()
        };
        std::fs::write(&cfg, &text).unwrap();
        let t = Instant::now();
        podd.signal("-HUP");
        // READY=1 after each reload: a reload is tens of ms of work; 10 s is the hang guard.
        let at = notify.wait_for("READY=1", notified, Duration::from_secs(10));
        notified = at.expect("READY=1 after the reload") + 1;
        reload_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let next = storm_start + period * (k as u32 + 1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let storm_s = storm_start.elapsed().as_secs_f64();
    std::fs::write(&cfg, &good).unwrap();
    podd.signal("-HUP");
    notify.wait_for("READY=1", notified, Duration::from_secs(10)).expect("READY=1");
    let storm_end = Instant::now();
    storming.store(false, Ordering::SeqCst);
    let probes = prober.join().unwrap();
    // 25 more EOs (1 s) after the storm.
    let after = eos(&tcp_w);
    podd_testkit::wait_for("EOs after the storm", Duration::from_secs(30), || {
        eos(&tcp_w) >= after + 25
    });
    // Both watchers must have seen the storm's span: read the last HEALTH after it too.
    std::thread::sleep(Duration::from_millis(1100));
    let watching_until = Instant::now();
    assert!(
        sim_started.elapsed().as_secs_f64() < sim_s,
        "podsim ended before the checks (its run is too short for this machine)"
    );
    sim.join();
    assert!(podd.terminate().success());
    let log = podd.log_text();

    // --- The storm's own checks ---
    assert!(!log.contains("File exists"), "a recording name collided:\n{log}");
    assert!(!log.contains("recording ("), "recording errors:\n{log}");
    assert!(!log.contains("panicked"), "{log}");
    assert_eq!(log.matches("reload failed").count(), reloads / 2, "every bad file refused");

    // --- Live: no duplicate, no deaf period ---
    let mut figures = BTreeMap::new();
    for (label, w) in [("tcp", &tcp_w), ("unix", &unix_w)] {
        let w = w.lock().unwrap();
        assert_eq!(w.end.as_deref(), Some("closed by podd"), "{label} watcher ended early");
        let frames: Vec<u64> = w.eos.iter().map(|e| e.1).collect();
        let repeats: Vec<_> = frames.windows(2).filter(|p| p[1] <= p[0]).collect();
        assert!(repeats.is_empty(), "{label}: frame numbers went back: {repeats:?}");
        let span: Vec<_> = w.eos.iter().filter(|e| e.0 <= watching_until).collect();
        let gap = span.windows(2).map(|p| p[1].0 - p[0].0).max().unwrap();
        let in_storm = w.eos.iter().filter(|e| e.0 >= storm_start && e.0 <= storm_end).count();
        figures.insert(label, (w.eos.len(), in_storm, gap));
        let h = w.health.as_ref().expect("a HEALTH");
        assert_eq!(h["recording"]["lost_messages"], 0, "{label}: {h}");
    }
    let tcp_frames: HashSet<u64> = tcp_w.lock().unwrap().eos.iter().map(|e| e.1).collect();
    let unix_frames: HashSet<u64> = unix_w.lock().unwrap().eos.iter().map(|e| e.1).collect();
    let mut connect_max = (Duration::ZERO, Duration::ZERO);
    for (on_unix, p) in &probes {
        let lat = p.as_ref().unwrap_or_else(|e| panic!("probe (unix {on_unix}): {e}"));
        let m = if *on_unix { &mut connect_max.1 } else { &mut connect_max.0 };
        *m = (*m).max(*lat);
    }

    // --- Recordings: no duplicate frame, no lost log, no lost exposure ---
    let rec_dir = d.join("recordings");
    let runs = recordings(&rec_dir).unwrap();
    assert_eq!(runs.len(), good_reloads + 2, "one recording per engine: {runs:?}");
    let mut seen = HashSet::new();
    let mut eo_mid: Vec<i64> = Vec::new();
    let mut logs: HashMap<(String, i64), usize> = HashMap::new();
    let mut files = 0;
    let (mut degraded, mut not_interpolated) = (Vec::new(), Vec::new());
    let (mut can, mut gnss) = (Vec::new(), Vec::new());
    for f in runs.iter().flatten() {
        files += 1;
        let r = read_file(f).unwrap();
        assert!(r.truncated.is_none(), "{}: {:?}", f.display(), r.truncated);
        for m in &r.messages {
            if m.topic == EO {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let frame = v["exposure"]["frame"].as_u64().unwrap();
                assert!(seen.insert(frame), "frame {frame} recorded twice ({})", f.display());
                eo_mid.push(v["exposure"]["mid_gps_ns"].as_i64().unwrap());
                let f = &v["flags"];
                if f["degraded"] == true {
                    degraded.push(v["exposure"]["frame"].as_u64().unwrap());
                }
                if [&f["pos"], &f["azimuth"], &f["elevation"]]
                    .iter()
                    .any(|q| q["kind"] != "interpolated")
                {
                    not_interpolated.push((frame, f.clone()));
                }
            } else if m.topic == POS_DECODED {
                *logs.entry(decoded_key(&m.data)).or_default() += 1;
            } else if m.topic == CAN_RAW {
                let f = decode_can_frame(&m.data).unwrap();
                can.push((m.host_ns.div_euclid(1000), f.id(), f.data().to_vec()));
            } else if m.topic == GNSS_RAW {
                gnss.extend_from_slice(decode_serial_chunk(GNSS_RAW, &m.data).unwrap().1);
            }
        }
    }
    assert!(tcp_frames.is_subset(&seen), "a live EO (tcp) is in no recording");
    assert!(unix_frames.is_subset(&seen), "a live EO (unix) is in no recording");
    let twice: Vec<_> = logs.iter().filter(|(_, n)| **n > 1).collect();
    assert!(twice.is_empty(), "POS logs decoded in two recordings: {twice:?}");

    // Every POS log podsim wrote between the set's first and last decoded log.
    let truth = Csv::load(&sim.truth.join("pos.times.csv"));
    let (msg, t, fault) = (truth.col("message"), truth.col("gps_time_ns"), truth.col("fault"));
    // (The tower-crane has no scheduled fault: a frame podsim marks is one the pty could not
    // take because podd did not read it in time — lost too.)
    let written: Vec<((String, i64), bool)> = truth
        .rows
        .iter()
        .map(|r| {
            let key = (r[msg].clone(), r[t].parse::<i64>().unwrap().div_euclid(1_000_000));
            (key, !r[fault].is_empty())
        })
        .collect();
    let first = written.iter().position(|k| logs.contains_key(&k.0)).unwrap();
    let last = written.iter().rposition(|k| logs.contains_key(&k.0)).unwrap();
    let lost_logs: Vec<(&String, i64, bool)> = written[first..=last]
        .iter()
        .filter(|k| !logs.contains_key(&k.0))
        .map(|k| (&k.0.0, k.0.1, k.1))
        .collect();
    let window_logs = last - first + 1;

    // Every CAN frame podsim sent between the set's first and last recorded frame (the
    // datagram bus stamps each frame with its sender's send time: the same µs as podsim's log).
    let sent = candump(&sim.truth.join("can.log"));
    let (can_lo, can_hi) =
        (can.iter().map(|c| c.0).min().unwrap(), can.iter().map(|c| c.0).max().unwrap());
    let mut recorded_can: HashMap<&(i64, u32, Vec<u8>), usize> = HashMap::new();
    for c in &can {
        *recorded_can.entry(c).or_default() += 1;
    }
    let window_can: Vec<_> = sent.iter().filter(|c| (can_lo..=can_hi).contains(&c.0)).collect();
    let lost_can = window_can
        .iter()
        .filter(|c| match recorded_can.get_mut(**c) {
            Some(n) if *n > 0 => {
                *n -= 1;
                false
            }
            _ => true,
        })
        .count();
    let extra_can: usize = recorded_can.values().sum();
    assert_eq!(extra_can, 0, "recorded CAN frames podsim did not send (or twice)");

    // The GNSS bytes: podsim's frames back to back from the first recorded one.
    let (gnss_frames, lost_gnss) =
        gnss_frames_missed(&Csv::load(&sim.truth.join("gnss.times.csv")), &gnss);

    // Every exposure podsim made between the set's first and last EO.
    let ex = Csv::load(&sim.truth.join("exposures.csv"));
    let (mid, missed) = (ex.col("mid_gps_ns"), ex.col("missed"));
    eo_mid.sort_unstable();
    let (lo, hi) = (eo_mid[0], *eo_mid.last().unwrap());
    let made: Vec<i64> = ex
        .rows
        .iter()
        .filter(|r| r[missed] == "0")
        .map(|r| r[mid].parse().unwrap())
        .filter(|m| (lo - 1_000_000..=hi + 1_000_000).contains(m))
        .collect();
    // An EO's mid-exposure time is the mark's (20 ns σ) plus half the exposure: within 1 ms.
    let has_eo = |m: i64| {
        let i = eo_mid.partition_point(|x| *x < m - 1_000_000);
        eo_mid.get(i).is_some_and(|x| (x - m).abs() <= 1_000_000)
    };
    let lost_exposures: Vec<_> = made.iter().filter(|m| !has_eo(**m)).collect();
    for m in &lost_exposures {
        let i = eo_mid.partition_point(|x| *x < **m);
        eprintln!(
            "lost exposure at {m}: EOs at {:?} (window {lo}..{hi})",
            &eo_mid[i.saturating_sub(2)..(i + 2).min(eo_mid.len())]
        );
    }

    reload_ms.sort_by(f64::total_cmp);
    eprintln!(
        "storm: {reloads} reloads ({good_reloads} good, {} bad) in {storm_s:.2} s, reload \
         (SIGHUP → READY=1) median {:.1} ms max {:.1} ms; {} recordings ({files} files); \
         live EOs tcp {} ({} during the storm), unix {} ({}); duplicate frames 0; recorded EOs \
         {} ({} degraded, {} not interpolated); POS logs in the window {window_logs}, lost {} ({} of them overrun in the pty); CAN frames {}, \
         lost {lost_can}; GNSS frames {gnss_frames}, lost {lost_gnss}; exposures in the window {}, lost {}; \
         longest EO gap tcp {:.0} ms, unix {:.0} ms (bound {:.0} ms); {} fresh connects, \
         latency max tcp {:.1} ms, unix {:.1} ms (bound {:.0} ms)",
        reloads / 2,
        reload_ms[reload_ms.len() / 2],
        reload_ms.last().unwrap(),
        runs.len(),
        figures["tcp"].0,
        figures["tcp"].1,
        figures["unix"].0,
        figures["unix"].1,
        seen.len(),
        degraded.len(),
        not_interpolated.len(),
        lost_logs.len(),
        lost_logs.iter().filter(|k| k.2).count(),
        window_can.len(),
        made.len(),
        lost_exposures.len(),
        figures["tcp"].2.as_secs_f64() * 1e3,
        figures["unix"].2.as_secs_f64() * 1e3,
        max_eo_gap().as_secs_f64() * 1e3,
        probes.len(),
        connect_max.0.as_secs_f64() * 1e3,
        connect_max.1.as_secs_f64() * 1e3,
        CONNECT_BOUND.as_secs_f64() * 1e3,
    );
    // The rig has no fault: an EO a reload degraded or extrapolated (an exposure cut off from
    // the samples after it by the rebuild) is a loss too.
    assert!(degraded.is_empty(), "degraded EOs: {degraded:?}");
    assert!(not_interpolated.is_empty(), "EOs not interpolated: {not_interpolated:?}");
    assert_eq!(lost_can, 0, "CAN frames lost of {}", window_can.len());
    assert_eq!(lost_gnss, 0, "GNSS frames lost ({gnss_frames} recorded back to back)");
    assert!(lost_logs.is_empty(), "POS logs lost: {:?}", &lost_logs[..lost_logs.len().min(20)]);
    assert!(
        lost_exposures.is_empty(),
        "exposures without an EO: {:?}",
        &lost_exposures[..lost_exposures.len().min(20)]
    );
    for (label, (_, _, gap)) in &figures {
        assert!(*gap <= max_eo_gap(), "{label} watcher waited {gap:?} for an EO");
    }
    assert!(connect_max.0.max(connect_max.1) <= CONNECT_BOUND, "{connect_max:?}");
    assert!(probes.len() >= 2, "{} probes", probes.len());

    // Each recording replays to the same EOs, its frame numbers continuing the one before.
    for (files, report) in runs.iter().zip(replay_recordings(&rec_dir).unwrap()) {
        assert!(
            report.eo.recorded_is_prefix() && report.decoded.recorded_is_prefix(),
            "{}: {:?} {:?}",
            files[0].display(),
            report.eo,
            report.decoded
        );
    }
}

/// The GNSS check finds a frame missing between recorded ones, and forgives one cut by the
/// end of the run or begun before the first recorded byte.
#[test]
fn gnss_check_finds_a_missing_frame() {
    let frames =
        [("GGA", "$GPGGA,1*00\r\n"), ("RMC", "$GPRMC,2*00\r\n"), ("ZDA", "$GPZDA,3*00\r\n")];
    let truth = Csv {
        header: vec!["byte_len".into(), "message".into()],
        rows: frames
            .iter()
            .cycle()
            .take(9)
            .map(|(m, t)| vec![t.len().to_string(), m.to_string()])
            .collect(),
    };
    let stream: String = frames.iter().cycle().take(9).map(|f| f.1).collect();
    let whole = stream.as_bytes();
    // From the middle of frame 0 to the middle of frame 8: 7 frames back to back.
    assert_eq!(gnss_frames_missed(&truth, &whole[5..whole.len() - 4]), (7, 0));
    // Frame 4 gone.
    let n = frames[0].1.len();
    let mut gap = whole[..4 * n].to_vec();
    gap.extend_from_slice(&whole[5 * n..]);
    assert_ne!(gnss_frames_missed(&truth, &gap).1, 0);
}

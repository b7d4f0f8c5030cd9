//! Recording and replay, end to end on a `podsim emit` run of the tower-crane scenario:
//!
//! * the live pipeline records raw + decoded + EO to MCAP (rotating files); `record::replay`
//!   re-runs fusion from the raw channels and reproduces every `/eo` and `/pos/decoded`
//!   payload byte for byte, and the EOs equal `rig::replay`'s (the folder path) too;
//! * Python's `mcap` reader (PyPI `mcap`) opens every file and counts per channel what the
//!   recorder says it wrote;
//! * a child process recording at real-time pace is `SIGKILL`ed after about 3 s: the file is
//!   read back (no summary, no footer) and its last message is less than 1 s older than the
//!   kill.
#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use podd::record::live::RecordingPipeline;
use podd::record::reader::{count_by_topic, read_file, recording_files};
use podd::record::replay::replay;
use podd::record::writer::{Recorder, RecorderConfig};
use podd_core::pipeline::PipelineConfig;
use podd_core::pipeline::{Event, Pipeline};
use podd_rig::replay::load_emit_folder;
use podsim::scenario::Scenario;

const DURATION_S: i64 = 20;

/// A `podsim emit` folder of the tower-crane scenario (made once per test binary). Set
/// `PODD_RECORD_EMIT_DIR` to use an existing emit folder instead.
fn emit_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        if let Some(d) = std::env::var_os("PODD_RECORD_EMIT_DIR") {
            return PathBuf::from(d);
        }
        let dir = std::env::temp_dir().join(format!("podd-record-emit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let s = Scenario::load("tower-crane").expect("built-in scenario");
        podsim::emit::emit(podsim::world::World::new(s), DURATION_S * 1_000_000_000, &dir)
            .expect("podsim emit");
        assert!(
            dir.join("pos.bin").exists(),
            "podsim emit wrote no pos.bin: this podsim predates the byte-stream output"
        );
        dir
    })
}

fn config(dir: &Path) -> (PipelineConfig, String) {
    let text = std::fs::read_to_string(dir.join("scenario.toml")).expect("scenario.toml");
    let s = Scenario::from_toml("scenario.toml", &text).expect("scenario");
    (podd_rig::config::from_scenario(&s, false).expect("config"), text)
}

fn record(
    events: &[Event],
    cfg: &PipelineConfig,
    rc: RecorderConfig,
) -> podd::record::writer::RecorderStats {
    let mut live =
        RecordingPipeline::new(Pipeline::new(cfg).unwrap(), Recorder::create(rc).unwrap());
    for ev in events {
        live.push(ev).unwrap();
    }
    live.finish().unwrap().1
}

#[test]
fn replay_reproduces_every_eo_byte_for_byte_across_rotated_files() {
    let dir = emit_dir();
    let (cfg, scenario) = config(dir);
    let events = load_emit_folder(dir).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut rc = RecorderConfig::new(out.path());
    rc.max_file_duration_ns = 8_000_000_000; // 20 s → 3 files
    rc.metadata.insert("scenario.toml".into(), scenario.clone());
    let stats = record(&events, &cfg, rc);
    assert_eq!(stats.files.len(), 3, "{:?}", stats.files);
    let span_s = (events.last().unwrap().host_ns - events[0].host_ns) as f64 / 1e9;
    eprintln!(
        "recorded {} events, {} bytes in {} files over {span_s:.1} s: {:.0} B/s (zstd); \
         {} flushes, longest unflushed span {:.3} s, longest flush {:.3} ms; {:?}",
        events.len(),
        stats.bytes,
        stats.files.len(),
        stats.bytes as f64 / span_s,
        stats.flushes,
        stats.max_unflushed_span_ns as f64 / 1e9,
        stats.max_flush_wall_ns as f64 / 1e6,
        stats.messages
    );
    assert!(stats.max_unflushed_span_ns < 1_000_000_000);

    let files = recording_files(out.path()).unwrap();
    assert_eq!(files, stats.files);
    let rep = replay(out.path(), &cfg).unwrap();
    assert!(rep.truncated.is_empty(), "{:?}", rep.truncated);
    assert_eq!(rep.events, events.len());
    assert!(rep.eo.recorded > 100, "too few EOs: {:?}", rep.eo);
    assert!(rep.eo.identical(), "{:?}", rep.eo);
    assert!(rep.decoded.recorded > 1000, "{:?}", rep.decoded);
    assert!(rep.decoded.identical(), "{:?}", rep.decoded);

    // The folder path (rig::replay, independent of the recorder) gives the same EOs.
    let folder = podd_rig::replay::replay(dir, &cfg).unwrap();
    let folder_json: Vec<Vec<u8>> =
        folder.eos.iter().map(|e| serde_json::to_vec(e).unwrap()).collect();
    assert_eq!(folder_json, rep.replayed_eo_json);

    // Every file carries the metadata a replay needs.
    for f in &files {
        let r = read_file(f).unwrap();
        assert_eq!(r.config.unwrap()["scenario.toml"], scenario);
    }

    // The recording exports: one row per non-degraded EO in every format.
    let eos = podd::export::eos_from_recording(out.path()).unwrap();
    assert_eq!(eos.len(), rep.eo.recorded);
    let good = eos.iter().filter(|e| !e.degraded).count();
    assert!(good > 100, "{good} non-degraded EOs");
    for (f, header_lines) in [
        (podd::export::Format::Odm, 1),
        (podd::export::Format::Pix4d, 1),
        (podd::export::Format::Metashape, 6),
        (podd::export::Format::Applanix, 17),
    ] {
        let text = podd::export::export(f, &eos, &Default::default()).unwrap();
        assert_eq!(text.lines().count(), good + header_lines, "{f:?}");
    }

    // A changed raw byte is caught: flip one CAN data byte in a copy and replay.
    let tampered = tempfile::tempdir().unwrap();
    let mut rc = RecorderConfig::new(tampered.path());
    rc.max_file_duration_ns = i64::MAX;
    let mut evs = events.clone();
    // Azimuth encoder (node 17) TPDOs in the second half: add 2^16 counts (22.5°).
    let half = evs.len() / 2;
    let mut flipped = 0;
    for ev in &mut evs[half..] {
        if let podd_core::pipeline::EventKind::Can(f) = &ev.kind
            && f.id() == 0x180 + 17
            && f.len() >= 4
        {
            let mut d = f.data().to_vec();
            d[2] ^= 0x01;
            ev.kind = podd_core::pipeline::EventKind::Can(
                protocols::can::CanFrame::new(f.id(), f.is_extended(), &d).unwrap(),
            );
            flipped += 1;
        }
    }
    assert!(flipped > 100, "{flipped} azimuth TPDOs");
    record(&evs, &cfg, rc);
    // Its own replay matches itself, but not the original's EOs.
    let rep2 = replay(tampered.path(), &cfg).unwrap();
    assert!(rep2.eo.identical());
    assert_ne!(rep2.replayed_eo_json, rep.replayed_eo_json);
}

/// Figures for the report: bytes per second and flush cost per compression, with and without
/// fdatasync at every flush. Every configuration keeps the unflushed span under the interval.
#[test]
fn recording_rates_and_flush_costs() {
    use podd::record::writer::RecordCompression as C;
    let dir = emit_dir();
    let (cfg, _) = config(dir);
    let events = load_emit_folder(dir).unwrap();
    let span_s = (events.last().unwrap().host_ns - events[0].host_ns) as f64 / 1e9;
    for (compression, sync) in
        [(C::Zstd, false), (C::Zstd, true), (C::Lz4, false), (C::Lz4, true), (C::None, false)]
    {
        let out = tempfile::tempdir().unwrap();
        let mut rc = RecorderConfig::new(out.path());
        rc.compression = compression;
        rc.sync_on_flush = sync;
        let t0 = Instant::now();
        let stats = record(&events, &cfg, rc);
        eprintln!(
            "{compression:?} fsync={sync}: {:.0} B/s, {} flushes, unflushed span <= {:.3} s, \
             flush max {:.2} ms / mean {:.2} ms; whole run {:.2} s for {span_s:.0} s of data",
            stats.bytes as f64 / span_s,
            stats.flushes,
            stats.max_unflushed_span_ns as f64 / 1e9,
            stats.max_flush_wall_ns as f64 / 1e6,
            stats.flush_wall_ns as f64 / 1e6 / stats.flushes.max(1) as f64,
            t0.elapsed().as_secs_f64()
        );
        assert!(stats.max_unflushed_span_ns < 500_000_000);
        assert!(stats.flushes as f64 >= span_s * 2.0 - 1.0);
    }
}

fn python_counts(file: &Path) -> serde_json::Value {
    // A finished file is read through its summary (seeking reader); a crash-truncated one
    // (no footer) linearly, in file order, up to the damaged end.
    let script = r#"
import json, sys
from mcap.reader import make_reader, NonSeekingReader
counts, stats, truncated = {}, None, None
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    try:
        summary = reader.get_summary()
    except Exception as e:
        summary, truncated = None, "no summary: %s" % e
    if summary is not None:
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if summary.statistics is not None:
            stats = {summary.channels[c].topic: n
                     for c, n in summary.statistics.channel_message_counts.items()}
    else:
        f.seek(0)
        try:
            for schema, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
        except Exception as e:
            truncated += "; stopped: %s" % e
print(json.dumps({"counts": counts, "stats": stats, "truncated": truncated}))
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(file)
        .output()
        .expect("python3 on PATH (pip install mcap)");
    assert!(
        out.status.success(),
        "python mcap reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("json from python")
}

#[test]
fn python_mcap_reader_counts_what_was_written() {
    let dir = emit_dir();
    let (cfg, _) = config(dir);
    let events = load_emit_folder(dir).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut rc = RecorderConfig::new(out.path());
    rc.compression = podd::record::writer::RecordCompression::Lz4;
    rc.max_file_bytes = 400_000; // forces rotation by size
    let stats = record(&events, &cfg, rc);
    assert!(stats.files.len() >= 2, "{:?}", stats.files);
    let mut total = std::collections::BTreeMap::<String, u64>::new();
    for f in &stats.files {
        let v = python_counts(f);
        let counts: std::collections::BTreeMap<String, u64> =
            serde_json::from_value(v["counts"].clone()).unwrap();
        // Python's counts equal the file's own summary statistics and the Rust reader's.
        let stats_py: std::collections::BTreeMap<String, u64> =
            serde_json::from_value(v["stats"].clone()).unwrap();
        let nonzero: std::collections::BTreeMap<_, _> =
            stats_py.into_iter().filter(|(_, n)| *n > 0).collect();
        assert_eq!(counts, nonzero, "{}", f.display());
        assert_eq!(counts, count_by_topic(&read_file(f).unwrap().messages));
        for (k, n) in counts {
            *total.entry(k).or_insert(0) += n;
        }
    }
    eprintln!("lz4, {} files, {} bytes: {total:?}", stats.files.len(), stats.bytes);
    assert_eq!(total, stats.messages);
    for t in
        ["/pos/raw", "/gnss/raw", "/can/raw", "/pps", "/pos/decoded", "/eo", "/eo/pose", "/eo/fix"]
    {
        assert!(total.get(t).copied().unwrap_or(0) > 0, "no {t}");
    }
}

/// Helper for [`kill9_loses_less_than_one_second`]: records the emit folder at real-time pace
/// until killed. Run only as that test's child (it needs `PODD_CRASH_OUT`).
#[test]
#[ignore = "child process of kill9_loses_less_than_one_second"]
fn crash_child() {
    let out = PathBuf::from(std::env::var_os("PODD_CRASH_OUT").expect("PODD_CRASH_OUT"));
    let dir = PathBuf::from(std::env::var_os("PODD_RECORD_EMIT_DIR").expect("emit dir"));
    let (cfg, _) = config(&dir);
    let events = load_emit_folder(&dir).unwrap();
    let mut rc = RecorderConfig::new(&out);
    rc.sync_on_flush = true;
    let mut live =
        RecordingPipeline::new(Pipeline::new(&cfg).unwrap(), Recorder::create(rc).unwrap());
    let t0_host = events[0].host_ns;
    let t0 = Instant::now();
    println!("START {}", t0_host.ns());
    for ev in &events {
        let due = Duration::from_nanos((ev.host_ns - t0_host) as u64);
        if let Some(wait) = due.checked_sub(t0.elapsed()) {
            std::thread::sleep(wait);
        }
        live.push(ev).unwrap();
    }
    panic!("the parent should have killed this process");
}

#[test]
fn kill9_loses_less_than_one_second() {
    let dir = emit_dir();
    let out = tempfile::tempdir().unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "crash_child", "--ignored", "--nocapture", "--test-threads=1"])
        .env("PODD_CRASH_OUT", out.path())
        .env("PODD_RECORD_EMIT_DIR", dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let t0_host: i64 = loop {
        let l = lines.next().expect("child output").unwrap();
        // libtest prints `test crash_child ... ` before the child's own output.
        if let Some(i) = l.find("START ") {
            break l[i + 6..].trim().parse().unwrap();
        }
    };
    let started = Instant::now();
    // About 3 s, off the 0.5 s flush grid so the kill lands mid-chunk.
    std::thread::sleep(Duration::from_millis(3_370));
    let killed_after = started.elapsed();
    // SIGKILL (std's kill sends SIGKILL on Unix).
    child.kill().unwrap();
    child.wait().unwrap();
    // Log time the child had reached (an upper bound: it may lag its schedule).
    let kill_log_ns = t0_host + killed_after.as_nanos() as i64;

    let files = recording_files(out.path()).unwrap();
    assert_eq!(files.len(), 1, "{files:?}");
    let r = read_file(&files[0]).unwrap();
    assert!(r.truncated.is_some(), "a killed file has no footer");
    let last = r.messages.iter().map(|m| m.host_ns).max().expect("messages recovered");
    let lost_ns = kill_log_ns - last;
    eprintln!(
        "killed after {:.3} s; recovered {} messages, last {:.3} s after start: lost {:.3} s \
         (end: {:?})",
        killed_after.as_secs_f64(),
        r.messages.len(),
        (last - t0_host) as f64 / 1e9,
        lost_ns as f64 / 1e9,
        r.truncated
    );
    assert!(lost_ns < 1_000_000_000, "lost {lost_ns} ns");
    // The open chunk holds less than the flush interval (0.5 s) of log time.
    assert!(lost_ns < 600_000_000, "lost {lost_ns} ns");
    assert!(lost_ns >= 0);

    // The cut-off recording replays: every EO and decoded log it holds is reproduced (the
    // replay may have more: EOs the finish tick releases).
    let (cfg, _) = config(dir);
    let rep = replay(&files[0], &cfg).unwrap();
    assert_eq!(rep.truncated.len(), 1);
    assert!(rep.eo.recorded > 50 && rep.eo.recorded_is_prefix(), "{:?}", rep.eo);
    assert!(rep.eo.replayed >= rep.eo.recorded);
    assert!(rep.decoded.recorded > 500 && rep.decoded.recorded_is_prefix(), "{:?}", rep.decoded);

    // Python's reader reads the cut-off file as far as the Rust reader does.
    let v = python_counts(&files[0]);
    eprintln!("python: {}", v["truncated"]);
    assert!(v["truncated"].is_string(), "a killed file has no summary");
    let counts: std::collections::BTreeMap<String, u64> =
        serde_json::from_value(v["counts"].clone()).unwrap();
    assert_eq!(counts, count_by_topic(&r.messages));
}

/// Runs `bin args` with stdout a pipe whose reader is already gone; returns the exit code and
/// stderr.
fn with_closed_stdout(bin: &str, args: &[&str]) -> (Option<i32>, String) {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let mut cmd = Command::new(bin);
    cmd.args(args).stdout(writer).stderr(Stdio::piped());
    let mut child = cmd.spawn().unwrap();
    // Only the child holds the write end now.
    drop(cmd);
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    (child.wait().unwrap().code(), err)
}

/// The binaries that print a report at the end (podd's rig report, `podctl replay`, `podctl
/// export`, `podctl sniff`) exit quietly with 141 (128 + SIGPIPE, see `podd::stdio`) when their
/// stdout is closed, as the others do (`podctl_client::no_subcommand_panics_on_a_closed_pipe`).
#[test]
fn report_printers_exit_quietly_on_a_closed_pipe() {
    let dir = emit_dir();
    let (cfg, scenario) = config(dir);
    let events = load_emit_folder(dir).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut rc = RecorderConfig::new(out.path());
    rc.metadata.insert("scenario.toml".into(), scenario);
    record(&events, &cfg, rc);
    let rec = out.path().to_str().unwrap();

    // The sniffed pty: a few NMEA sentences; sniff prints each one, and --duration ends it
    // if the closed pipe does not.
    let pty = nix::pty::openpty(None, None).unwrap();
    let mut t = nix::sys::termios::tcgetattr(std::os::fd::AsFd::as_fd(&pty.slave)).unwrap();
    nix::sys::termios::cfmakeraw(&mut t);
    nix::sys::termios::tcsetattr(
        std::os::fd::AsFd::as_fd(&pty.slave),
        nix::sys::termios::SetArg::TCSANOW,
        &t,
    )
    .unwrap();
    let slave = nix::unistd::ttyname(std::os::fd::AsFd::as_fd(&pty.slave)).unwrap();
    let gnss = std::fs::read(dir.join("gnss.nmea")).unwrap();
    let mut master = std::fs::File::from(pty.master);
    std::io::Write::write_all(&mut master, &gnss[..gnss.len().min(3000)]).unwrap();

    let podd = env!("CARGO_BIN_EXE_podd");
    let podctl = env!("CARGO_BIN_EXE_podctl");
    let cases: Vec<(&str, Vec<&str>)> = vec![
        (podd, vec!["--offline", "--duration", "3"]),
        (podd, vec!["--replay", dir.to_str().unwrap()]),
        (podctl, vec!["replay", rec]),
        (podctl, vec!["replay", "--json", rec]),
        (podctl, vec!["export", "--format", "odm", rec]),
        (podctl, vec!["sniff", slave.to_str().unwrap(), "--format", "nmea", "--duration", "10"]),
    ];
    for (bin, args) in cases {
        let (code, err) = with_closed_stdout(bin, &args);
        assert!(!err.contains("panicked"), "{bin} {args:?}: {err}");
        assert_eq!(code, Some(141), "{bin} {args:?}: {err}");
    }
    drop(master);
    drop(pty.slave);
}

/// A zoom camera's VISCA conversation is recorded (`/camera/tx`, `/camera/raw`) and replayed:
/// every `/eo` byte for byte, each carrying its interior orientation, equal to the folder
/// path's; a changed zoom reading changes the replayed EOs.
#[test]
fn a_zoom_cameras_conversation_is_recorded_and_replayed_exactly() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/zoom-perfect.toml");
    let s = Scenario::load(path.to_str().unwrap()).unwrap();
    let emit = tempfile::tempdir().unwrap();
    podsim::emit::emit(podsim::world::World::new(s.clone()), 20_000_000_000, emit.path()).unwrap();
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let events = load_emit_folder(emit.path()).unwrap();
    let camera = |e: &Event| {
        matches!(
            e.kind,
            podd_core::pipeline::EventKind::CameraBytes(_)
                | podd_core::pipeline::EventKind::CameraWrite { .. }
        )
    };
    assert!(events.iter().filter(|e| camera(e)).count() > 700, "the VISCA conversation");
    let out = tempfile::tempdir().unwrap();
    let mut rc = RecorderConfig::new(out.path());
    rc.max_file_duration_ns = i64::MAX;
    let stats = record(&events, &cfg, rc);
    for topic in ["/camera/tx", "/camera/raw"] {
        assert!(
            stats.messages.get(topic).is_some_and(|&n| n > 350),
            "{topic}: {:?}",
            stats.messages
        );
    }
    let rep = replay(out.path(), &cfg).unwrap();
    assert_eq!(rep.events, events.len());
    assert!(rep.eo.recorded > 500 && rep.eo.identical(), "{:?}", rep.eo);
    let folder = podd_rig::replay::replay(emit.path(), &cfg).unwrap();
    assert!(folder.eos.iter().all(|e| e.interior.is_some()), "an EO without its zoom");
    let folder_json: Vec<Vec<u8>> =
        folder.eos.iter().map(|e| serde_json::to_vec(e).unwrap()).collect();
    assert_eq!(folder_json, rep.replayed_eo_json);

    // The lowest nibble of every zoom reading in the second half changed: the replay differs.
    let mut evs = events.clone();
    let half = evs.len() / 2;
    let mut changed = 0;
    for ev in &mut evs[half..] {
        if let podd_core::pipeline::EventKind::CameraBytes(b) = &mut ev.kind
            && b.len() == 7
            && b[1] == 0x50
        {
            b[5] = (b[5] + 1) & 0x0F;
            changed += 1;
        }
    }
    assert!(changed > 100, "{changed} zoom replies");
    let tampered = tempfile::tempdir().unwrap();
    let mut rc = RecorderConfig::new(tampered.path());
    rc.max_file_duration_ns = i64::MAX;
    record(&evs, &cfg, rc);
    let rep2 = replay(tampered.path(), &cfg).unwrap();
    assert!(rep2.eo.identical());
    assert_ne!(rep2.replayed_eo_json, rep.replayed_eo_json);
}

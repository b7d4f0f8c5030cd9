//! A SIGHUP storm against podd on podsim's rig: reloads that rebuild the engine (a `[target]`
//! change), several within one second, with bad files between them. Afterwards:
//!
//! * frame numbers never repeat — in the live EO stream, and over every recording the storm
//!   left (each reload that rebuilds the engine starts a new one);
//! * no recording file name collides and no message is lost to it (no recording error);
//! * every recording replays IDENTICAL (or a PREFIX when EOs were still waiting at its end),
//!   with its frame numbers continuing where the recording before it stopped;
//! * no recording is pruned: retention counts bytes and age, not reload events;
//! * the watcher stays connected throughout.
//!
//! Waits on real time are hang guards with their bounds stated where they are.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::collections::HashSet;
use std::time::{Duration, Instant};

use podd::record::channels::EO;
use podd::record::reader::read_file;
use podd::record::replay::{recordings, replay_recordings};
use runtime_common::{Client, NotifyLog, free_port, start_podd, start_podsim, write_config};

/// Good reloads (each changes `[target] pixel_sigma_px`, so the engine is rebuilt).
const GOOD_RELOADS: usize = 8;

/// Reads EOs until `n` more have come. The 30 s bound is the daemon's (or a rebuilt engine's)
/// start-up — device opens, the clock's first labelled SYNCs: seconds — many times over on a
/// loaded machine; it is a hang guard, the caller asserts the count.
fn read_eos(watcher: &mut Client, n: usize, frames: &mut Vec<u64>) {
    let (want, t0) = (frames.len() + n, Instant::now());
    while frames.len() < want && t0.elapsed() < Duration::from_secs(30) {
        let v = watcher.next();
        if v["class"] == "EO" {
            frames.push(v["frame"].as_u64().unwrap());
        }
    }
}

#[test]
fn a_reload_storm_keeps_frames_unique_and_recordings_whole() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    let good = std::fs::read_to_string(&cfg).unwrap();
    assert!(good.contains("\npixel_sigma_px = 0.5\n"), "the example's [target] pixel σ");
    let notify = NotifyLog::bind(d.join("notify.sock"));
    let mut sim = start_podsim(d, 24.0);
    let mut podd = start_podd(d, &cfg, &[("NOTIFY_SOCKET", notify.path.display().to_string())]);
    let mut watcher = Client::connect(port);
    watcher.send(r#"?WATCH={"enable":true,"json":true};"#);
    let mut frames: Vec<u64> = Vec::new();
    read_eos(&mut watcher, 25, &mut frames);
    assert!(frames.len() >= 25, "{} EOs before the storm; log:\n{}", frames.len(), podd.log_text());

    // The storm: a good file, a bad one, a good one, … Every other pair back to back (two
    // reloads well inside one second: the recording names of one second must not collide).
    let bad = good.replace("\npixel_sigma_px = 0.5\n", "\npixel_sigma_px = \"wide\"\n");
    let mut notified = notify.len();
    for k in 0..GOOD_RELOADS {
        let text =
            good.replace("\npixel_sigma_px = 0.5\n", &format!("\npixel_sigma_px = {}.5\n", k + 1));
        for file in [&text, &bad] {
            std::fs::write(&cfg, file).unwrap();
            podd.signal("-HUP");
            // READY=1 after each reload: a reload is a few ms of work; 10 s is the bound on a
            // loaded machine.
            let at = notify.wait_for("READY=1", notified, Duration::from_secs(10));
            notified = at.expect("READY=1 after the reload") + 1;
        }
        if k % 2 == 1 {
            // Let the new engine sync and produce EOs (the watcher keeps reading meanwhile).
            read_eos(&mut watcher, 5, &mut frames);
        }
    }
    std::fs::write(&cfg, &good).unwrap();
    podd.signal("-HUP");
    notify.wait_for("READY=1", notified, Duration::from_secs(10)).expect("READY=1");
    let before_last = frames.len();
    read_eos(&mut watcher, 25, &mut frames);
    assert!(
        frames.len() >= before_last + 25,
        "EOs stopped after the storm; log:\n{}",
        podd.log_text()
    );
    sim.join();
    assert!(podd.terminate().success());
    let log = podd.log_text();

    // Live: strictly increasing frame numbers on one connection through every reload.
    let repeats: Vec<_> = frames.windows(2).filter(|w| w[1] <= w[0]).collect();
    assert!(repeats.is_empty(), "frame numbers went back: {repeats:?} in {frames:?}");
    assert!(!log.contains("File exists"), "a recording name collided:\n{log}");
    assert!(!log.contains("recording ("), "recording errors:\n{log}");
    assert_eq!(log.matches("reload failed").count(), GOOD_RELOADS, "every bad file refused");

    // Recordings: one per engine rebuild (the start, each good reload, the last one back to
    // the original file), none pruned, every file readable, no frame twice anywhere.
    let rec_dir = d.join("recordings");
    let runs = recordings(&rec_dir).unwrap();
    assert_eq!(runs.len(), GOOD_RELOADS + 2, "{runs:?}");
    let mut seen = HashSet::new();
    let mut recorded = 0usize;
    for f in runs.iter().flatten() {
        let r = read_file(f).unwrap();
        assert!(r.truncated.is_none(), "{}: {:?}", f.display(), r.truncated);
        for m in r.messages.iter().filter(|m| m.topic == EO) {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let frame = v["exposure"]["frame"].as_u64().unwrap();
            assert!(seen.insert(frame), "frame {frame} recorded twice ({})", f.display());
            recorded += 1;
        }
    }
    let live: HashSet<u64> = frames.iter().copied().collect();
    assert!(live.is_subset(&seen), "a live EO is in no recording");
    eprintln!("{} runs, {recorded} EOs recorded, {} watched", runs.len(), frames.len());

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

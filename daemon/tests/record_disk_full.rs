//! A full disk under a running podd: the recording folder is a 64 MiB tmpfs (mounted by the
//! test: CI runs as root), filled by a ballast file while podd records podsim's rig, then
//! freed. HEALTH must say `suspended` while it is full and `recording` again with one resume
//! once it is freed; fusion goes on throughout (EOs keep coming); the recording resumes into
//! the next file of the same recording with a `podd.gap` record, and `podctl replay` replays
//! up to the gap and says so.
//!
//! Waits on real time are hang guards; their bounds are stated where they are.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use podd::record::reader::read_file;
use runtime_common::{Client, free_port, start_podd, start_podsim, write_config};

/// A tmpfs mounted for the test's life.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Tmpfs {
        std::fs::create_dir_all(dir).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .output()
            .expect("run mount");
        assert!(
            out.status.success(),
            "this test mounts a tmpfs and needs root (CI runs as root): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Tmpfs(dir.to_path_buf())
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Fills the file system of `path` with a file there until it is full.
fn fill(path: &Path) -> u64 {
    let mut f = std::fs::File::create(path).unwrap();
    let block = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        match f.write(&block) {
            Ok(0) | Err(_) => break,
            Ok(k) => n += k as u64,
        }
    }
    let _ = f.flush();
    n
}

/// The next HEALTH's `recording` object, reading at most 400 messages (HEALTH comes once a
/// second among ~40 others).
fn recording_health(c: &mut Client) -> serde_json::Value {
    c.until("HEALTH", 400)["recording"].clone()
}

/// The first of the next 15 HEALTH reports (one a second) whose `recording.state` is `state`.
fn health_in_state(c: &mut Client, state: &str) -> Option<serde_json::Value> {
    (0..15).map(|_| recording_health(c)).find(|h| h["state"] == state)
}

#[test]
fn recording_resumes_after_a_full_disk_is_freed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let rec = d.join("recordings");
    let _fs = Tmpfs::mount(&rec, "64m");
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    let mut sim = start_podsim(d, 20.0);
    let mut podd = start_podd(d, &cfg, &[]);
    let mut c = Client::connect(port);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);
    let h = recording_health(&mut c);
    assert_eq!(h["state"], "recording", "{h}");

    // Fill the disk. The recorder writes at least every 0.5 s (its chunk flush), so its next
    // write fails; HEALTH within a few reports. 15 reports is the bound on a loaded machine.
    let ballast = rec.join("ballast");
    let filled = fill(&ballast);
    eprintln!("ballast {filled} bytes");
    let suspended = health_in_state(&mut c, "suspended")
        .unwrap_or_else(|| panic!("never suspended:\n{}", podd.log_text()));
    eprintln!("suspended: {suspended}");
    assert!(suspended["reason"].as_str().unwrap().contains("No space left"), "{suspended}");
    // Fusion goes on while the disk is full.
    let frame_full = c.until("EO", 400)["frame"].as_u64().unwrap();

    // Free it: the recorder checks once a second (host time) for 16 MiB free and resumes, so
    // the next report or the one after says so; 15 reports is the bound on a loaded machine.
    std::fs::remove_file(&ballast).unwrap();
    let resumed = health_in_state(&mut c, "recording")
        .unwrap_or_else(|| panic!("never resumed:\n{}", podd.log_text()));
    eprintln!("resumed: {resumed}");
    assert_eq!(resumed["suspensions"], 1, "{resumed}");
    assert_eq!(resumed["resumes"], 1, "{resumed}");
    let lost = resumed["lost_messages"].as_u64().unwrap();
    assert!(lost > 0, "{resumed}");
    let after = c.until("EO", 400)["frame"].as_u64().unwrap();
    assert!(after > frame_full);
    // A few seconds of recording after the resume.
    for _ in 0..3 {
        c.until("HEALTH", 400);
    }
    sim.join();
    assert!(podd.terminate().success());

    // The recording: file 0 cut at the full disk, file 1 resumed with the gap record and
    // EOs after the gap.
    let mut files: Vec<PathBuf> = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 2, "{files:?}");
    let first = read_file(&files[0]).unwrap();
    assert!(first.gap.is_none());
    let second = read_file(&files[1]).unwrap();
    let gap = second.gap.as_ref().expect("podd.gap in the resumed file");
    assert_eq!(gap["lost_messages"].parse::<u64>().unwrap(), lost, "{gap:?}");
    let eo_frames: Vec<u64> = second
        .messages
        .iter()
        .filter(|m| m.topic == podd::record::channels::EO)
        .map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).unwrap())
        .map(|v| v["exposure"]["frame"].as_u64().unwrap())
        .collect();
    assert!(eo_frames.iter().any(|f| *f >= after), "no EO recorded after the resume");

    // podctl replay: reproduced up to the gap, and it says so.
    let out =
        Command::new(env!("CARGO_BIN_EXE_podctl")).args(["replay"]).arg(&rec).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "podctl replay failed");
    assert!(text.contains(&format!("gap: {lost} messages were not recorded")), "{text}");
    assert!(text.contains("UP TO THE GAP: every message recorded before the gap"), "{text}");
}

#[test]
fn a_resumed_recorder_waits_for_space_and_marks_the_gap() {
    use podd::record::writer::{Recorder, RecorderConfig, RecorderState};
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("r");
    let _fs = Tmpfs::mount(&rec, "24m");
    let mut cfg = RecorderConfig::new(&rec);
    cfg.prefix = "podd".into();
    cfg.compression = podd::record::writer::RecordCompression::None;
    let mut r = Recorder::create_at(cfg, 1_767_484_800).unwrap();
    let payload = vec![7u8; 4096];
    let ballast = rec.join("ballast");
    fill(&ballast);
    // Host time in 10 ms steps: writes fail once the buffered chunk reaches the disk.
    let mut t = 1_000_000_000i64;
    let mut first_error = None;
    for _ in 0..5_000 {
        t += 10_000_000;
        if let Err(e) = r.write_raw("/pos/raw", t, &payload) {
            first_error = Some(e.to_string());
            break;
        }
    }
    let first_error = first_error.expect("a full disk fails a write");
    assert!(first_error.contains("No space left"), "{first_error}");
    assert!(matches!(r.state(), RecorderState::Suspended { .. }));
    // Still full: no resume at the retry, messages counted lost.
    for _ in 0..300 {
        t += 10_000_000;
        assert!(r.write_raw("/pos/raw", t, &payload).is_err());
    }
    assert_eq!(r.stats().resumes, 0);
    std::fs::remove_file(&ballast).unwrap();
    // Within one retry period (1 s of host time) it resumes.
    let mut resumed_at = None;
    for k in 0..200 {
        t += 10_000_000;
        if r.write_raw("/pos/raw", t, &payload).is_ok() {
            resumed_at = Some(k);
            break;
        }
    }
    assert!(resumed_at.is_some_and(|k| k <= 100), "{resumed_at:?}");
    let stats = r.finish().unwrap();
    assert_eq!((stats.suspensions, stats.resumes), (1, 1));
    assert_eq!(stats.files.len(), 2, "{:?}", stats.files);
    let gap = read_file(&stats.files[1]).unwrap().gap.expect("podd.gap");
    assert_eq!(gap["lost_messages"].parse::<u64>().unwrap(), stats.lost_messages);
    assert!(stats.lost_messages >= 300);
}

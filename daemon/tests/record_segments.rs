//! Rotated recordings: a later file replays through the chain of files before it, a folder
//! replays each recording whole, and a chain whose first files are gone is an error that names
//! them (never a MISMATCH). Recorded through the live path ([`RecordingPipeline`]) from a short
//! `podsim emit` run of the tower-crane scenario, rotated every 2 s of host time.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use podd::record::live::RecordingPipeline;
use podd::record::replay::{ReplayError, ReplayReport, recordings, replay_files};
use podd::record::writer::{Recorder, RecorderConfig};
use podd_core::pipeline::Pipeline;
use podd_core::pipeline::PipelineConfig;
use podd_rig::replay::load_emit_folder;
use podsim::scenario::Scenario;

const DURATION_S: i64 = 9;

/// Emits the scenario and records it rotated; returns the folder and its files in order.
fn rotated_recording(root: &Path) -> (PathBuf, Vec<PathBuf>, PipelineConfig) {
    let emit = root.join("emit");
    std::fs::create_dir_all(&emit).unwrap();
    let s = Scenario::load("tower-crane").expect("built-in scenario");
    podsim::emit::emit(podsim::world::World::new(s), DURATION_S * 1_000_000_000, &emit)
        .expect("podsim emit");
    let text = std::fs::read_to_string(emit.join("scenario.toml")).unwrap();
    let scenario = Scenario::from_toml("scenario.toml", &text).unwrap();
    let cfg = podd_rig::config::from_scenario(&scenario, false).unwrap();
    let rec = root.join("rec");
    let mut rc = RecorderConfig::new(&rec);
    rc.prefix = "podd".into();
    rc.max_file_duration_ns = 2_000_000_000;
    rc.metadata.insert("scenario.toml".into(), text);
    let mut live =
        RecordingPipeline::new(Pipeline::new(&cfg).unwrap(), Recorder::create(rc).unwrap());
    for ev in &load_emit_folder(&emit).unwrap() {
        live.push(ev).unwrap();
    }
    let (_, stats) = live.finish().unwrap();
    (rec, stats.files, cfg)
}

/// Replays what `path` stands for (a folder's one recording, or a file with its chain).
fn replay(path: &Path, cfg: &PipelineConfig) -> Result<ReplayReport, ReplayError> {
    let mut groups = recordings(path)?;
    assert_eq!(groups.len(), 1, "{groups:?}");
    replay_files(&groups.remove(0), cfg)
}

fn podctl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_podctl")).args(args).output().expect("run podctl")
}

#[test]
fn a_later_file_replays_through_its_chain_and_a_broken_chain_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let (rec, files, cfg) = rotated_recording(tmp.path());
    assert!(
        files.len() >= 4,
        "expected ≥ 4 files from {DURATION_S} s rotated every 2 s: {files:?}"
    );

    // The whole folder: one recording, identical.
    let whole = replay(&rec, &cfg).unwrap();
    assert!(whole.eo.identical() && whole.eo.recorded > 100, "{:?}", whole.eo);
    assert!(!whole.continues);

    // Each later file: replayed with the files before it; every recorded EO up to its end is
    // reproduced, and the replay says the recording continues (except for the last file).
    for (i, f) in files.iter().enumerate().skip(1) {
        let r = replay(f, &cfg).unwrap();
        assert_eq!(r.files, files[..=i], "file {i}");
        assert!(r.eo.recorded_is_prefix() && r.eo.recorded > 0, "file {i}: {:?}", r.eo);
        assert!(r.decoded.recorded_is_prefix(), "file {i}: {:?}", r.decoded);
        assert_eq!(r.continues, i + 1 < files.len(), "file {i}");
        if i + 1 == files.len() {
            assert!(r.eo.identical(), "last file: {:?}", r.eo);
        }
    }

    // podctl: a middle file exits 0 and says how it was replayed.
    let mid = &files[files.len() / 2];
    let o = podctl(&["replay", mid.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    eprintln!("{out}");
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("of a rotated recording: replayed from its first file"), "{out}");
    // Identical when no EO was waiting at the rotation, else a prefix that says why.
    assert!(
        out.contains("IDENTICAL")
            || out.contains("PREFIX: the recording continues in a later file"),
        "{out}"
    );
    assert!(!out.contains("MISMATCH"), "{out}");

    // The first file gone (as an over-eager pruning would do): an error naming it.
    std::fs::remove_file(&files[0]).unwrap();
    match replay(mid, &cfg) {
        Err(ReplayError::BrokenChain { missing, .. }) => assert_eq!(missing, vec![0]),
        other => panic!("expected BrokenChain, got {other:?}"),
    }
    match replay(&rec, &cfg) {
        Err(ReplayError::BrokenChain { index: 1, .. }) => {}
        other => panic!("expected BrokenChain from file 1, got {other:?}"),
    }
    let o = podctl(&["replay", mid.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("are not in the folder"), "{err}");
    assert!(!String::from_utf8_lossy(&o.stdout).contains("MISMATCH"));
}

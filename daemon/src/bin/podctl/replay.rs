//! `podctl replay FILE.mcap|DIR`: re-run fusion from a recording's raw channels
//! (`podd::record::replay`) and compare with the recorded `/eo`, `/pos/decoded`, `/target`,
//! `/locate` and `/klv` streams (every `/locate` request is answered again: its outcome must be
//! the recorded one, and in recordings made before the compact `/locate` its TARGET must be
//! the recorded `/target`; `/klv` rebuilt
//! from the replayed EOs with the recorded `[outputs.klv]`; a recording without `/klv` messages
//! — made before the channel existed — has it "not recorded, not compared").
//!
//! The pod configuration comes from, in order: `--config FILE` (a podd configuration file),
//! `--scenario FILE` (a podsim scenario, for rig recordings), the recording's `podd.config`
//! metadata key `config.toml` (the daemon's configuration text), or its key `scenario.toml`.
//!
//! Exit 0 only when every recorded message is reproduced byte for byte and nothing extra comes
//! out — or, for a recording whose end was cut off (a crash), when the recorded streams are a
//! prefix of the replayed ones, which is said so. Otherwise the first mismatching index is
//! printed and the exit is non-zero.
//!
//! A later file of a rotated recording (`podd-…-N.mcap`, N > 0) is replayed together with the
//! files before it (fusion state carries across rotations); its recorded streams then end
//! where the recorder rotated, so "prefix" is the expected verdict. Missing earlier files are
//! an error that names them.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use podd::record::channels::{EO, KLV, LOCATE, TARGET, TRACK};
use podd::record::reader::read_file;
use podd::record::replay::{
    ReplayReport, StreamComparison, recordings, replay_files, replay_files_with_config,
};
use podd::service::config::Config;
use podd_core::pipeline::PipelineConfig;

use crate::progress;

// Metadata key of the daemon's (effective) configuration.
use podd::record::replay::CONFIG_TOML_KEY as CONFIG_KEY;
/// Metadata key of a podsim scenario (rig recordings).
pub(crate) const SCENARIO_KEY: &str = "scenario.toml";

/// What to replay.
pub(crate) struct ReplayArgs {
    /// Recording file or folder.
    pub recording: PathBuf,
    /// podd configuration file override.
    pub config: Option<PathBuf>,
    /// podsim scenario file override.
    pub scenario: Option<PathBuf>,
    /// Machine-readable report.
    pub json: bool,
}

/// Where the pipeline configuration comes from.
enum Source {
    /// A podd configuration file (also re-answers `/locate` with its `[target]`).
    Daemon(Box<Config>),
    /// A podsim scenario (rig recordings).
    Rig(Box<PipelineConfig>),
}

/// The configuration for a scenario's pod, treating an all-noise-off scenario as perfect
/// sensors (as `podd --replay` does).
#[cfg(feature = "sim-rig")]
fn pod_config_from_scenario(name: &str, text: &str) -> anyhow::Result<PipelineConfig> {
    use podd_rig::config::is_perfect;
    use podsim::scenario::Scenario;
    let s = Scenario::from_toml(name, text).with_context(|| format!("scenario {name}"))?;
    podd_rig::config::from_scenario(&s, is_perfect(&s)).with_context(|| format!("scenario {name}"))
}

/// Without the simulated rig podctl cannot read a podsim scenario.
#[cfg(not(feature = "sim-rig"))]
fn pod_config_from_scenario(name: &str, _text: &str) -> anyhow::Result<PipelineConfig> {
    anyhow::bail!(
        "{name}: a podsim scenario (a rig recording); this podctl was built without the \
         `sim-rig` feature: give --config FILE"
    )
}

/// Picks the configuration (see the module doc); returns it and where it came from.
fn pod_config(
    a: &ReplayArgs,
    metadata: Option<&BTreeMap<String, String>>,
) -> anyhow::Result<(Source, String)> {
    if let Some(p) = &a.config {
        let c = podd::service::config::load(p)?;
        return Ok((Source::Daemon(Box::new(c)), format!("--config {}", p.display())));
    }
    if let Some(p) = &a.scenario {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let name = p.display().to_string();
        let cfg = pod_config_from_scenario(&name, &text)?;
        return Ok((Source::Rig(Box::new(cfg)), format!("--scenario {name}")));
    }
    let meta = metadata.ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no podd.config metadata; give --config FILE or --scenario FILE",
            a.recording.display()
        )
    })?;
    if let Some(text) = meta.get(CONFIG_KEY) {
        let c = podd::service::config::parse(text, CONFIG_KEY)?;
        return Ok((Source::Daemon(Box::new(c)), format!("metadata {CONFIG_KEY}")));
    }
    if let Some(text) = meta.get(SCENARIO_KEY) {
        let cfg = pod_config_from_scenario(SCENARIO_KEY, text)?;
        return Ok((Source::Rig(Box::new(cfg)), format!("metadata {SCENARIO_KEY}")));
    }
    anyhow::bail!(
        "{}: the podd.config metadata has neither {CONFIG_KEY} nor {SCENARIO_KEY} (keys: {}); \
         give --config FILE or --scenario FILE",
        a.recording.display(),
        meta.keys().cloned().collect::<Vec<_>>().join(", ")
    )
}

/// The outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    Identical,
    RecordedIsPrefix,
    Mismatch,
}

fn verdict(r: &ReplayReport) -> Verdict {
    let mut streams = vec![&r.eo, &r.decoded, &r.target, &r.locate, &r.track];
    streams.extend(r.klv.as_ref());
    if streams.iter().all(|s| s.identical()) {
        Verdict::Identical
    } else if (!r.truncated.is_empty() || r.continues)
        && streams.iter().all(|s| s.recorded_is_prefix())
    {
        Verdict::RecordedIsPrefix
    } else {
        Verdict::Mismatch
    }
}

fn stream_json(s: &StreamComparison) -> serde_json::Value {
    serde_json::json!({
        "recorded": s.recorded,
        "replayed": s.replayed,
        "equal_prefix": s.equal_prefix,
        "first_mismatch": s.first_mismatch,
        "identical": s.identical(),
    })
}

fn stream_line(topic: &str, s: &StreamComparison) -> String {
    let what = if s.identical() {
        "identical".to_string()
    } else if let Some(i) = s.first_mismatch {
        format!("FIRST MISMATCH at message {i}")
    } else {
        format!("recorded is a prefix ({} more replayed)", s.replayed - s.recorded)
    };
    format!(
        "{topic:<13} recorded {:>7}  replayed {:>7}  equal prefix {:>7}  {what}",
        s.recorded, s.replayed, s.equal_prefix
    )
}

/// The frame numbers of the recorded and replayed EO at `index` (for the mismatch message).
fn frames_at(files: &[PathBuf], replayed: &[Vec<u8>], index: usize) -> (Option<u64>, Option<u64>) {
    let frame = |b: &[u8]| {
        serde_json::from_slice::<serde_json::Value>(b)
            .ok()
            .and_then(|v| v.pointer("/exposure/frame").and_then(|f| f.as_u64()))
    };
    let mut seen = 0;
    let mut recorded = None;
    for f in files {
        let Ok(r) = read_file(f) else { break };
        for m in r.messages.iter().filter(|m| m.topic == EO) {
            if seen == index {
                recorded = frame(&m.data);
            }
            seen += 1;
        }
        if recorded.is_some() {
            break;
        }
    }
    (recorded, replayed.get(index).and_then(|b| frame(b)))
}

/// Runs `replay`: every recording at the path (a folder may hold several daemon runs, each
/// replayed on its own with its own configuration); fails if any of them differs.
pub(crate) fn run(a: &ReplayArgs) -> anyhow::Result<()> {
    let groups =
        recordings(&a.recording).with_context(|| format!("reading {}", a.recording.display()))?;
    anyhow::ensure!(!groups.is_empty(), "{}: no .mcap files", a.recording.display());
    let mut failed = Vec::new();
    for files in &groups {
        if groups.len() > 1 && !a.json {
            podd::outln!("== recording {}", files[0].display())?;
        }
        if let Err(e) = run_one(a, files) {
            if groups.len() == 1 {
                return Err(e);
            }
            if e.chain().any(podd::stdio::is_stdout_closed) {
                return Err(e);
            }
            podd::errln!("podctl: {e:#}");
            failed.push(files[0].display().to_string());
        }
    }
    anyhow::ensure!(
        failed.is_empty(),
        "{} of {} recordings differ: {}",
        failed.len(),
        groups.len(),
        failed.join(", ")
    );
    Ok(())
}

/// Replays one recording (its files in order).
fn run_one(a: &ReplayArgs, files: &[PathBuf]) -> anyhow::Result<()> {
    let files = files.to_vec();
    let first = read_file(&files[0]).with_context(|| format!("reading {}", files[0].display()))?;
    let (cfg, source) = pod_config(a, first.config.as_ref())?;
    drop(first);
    let total: u64 = files.iter().map(|f| std::fs::metadata(f).map_or(0, |m| m.len())).sum();
    let bar = progress::spinner(&format!(
        "replaying {} file(s), {:.1} MB",
        files.len(),
        total as f64 / 1e6
    ));
    let report = match &cfg {
        Source::Daemon(c) => replay_files_with_config(&files, c),
        Source::Rig(p) => replay_files(&files, p),
    };
    bar.finish_and_clear();
    let report = report.with_context(|| format!("replaying {}", a.recording.display()))?;
    let v = verdict(&report);
    let mismatch = [
        (EO, &report.eo),
        ("/pos/decoded", &report.decoded),
        (TARGET, &report.target),
        (LOCATE, &report.locate),
        (TRACK, &report.track),
    ]
    .into_iter()
    .chain(report.klv.as_ref().map(|k| (KLV, k)))
    .find_map(|(t, s)| s.first_mismatch.map(|i| (t, i)));
    let frames = match mismatch {
        Some((t, i)) if t == EO => Some(frames_at(&files, &report.replayed_eo_json, i)),
        _ => None,
    };
    if a.json {
        let obj = serde_json::json!({
            "class": "REPLAY",
            "recording": a.recording.display().to_string(),
            "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
            "bytes": total,
            "config": source,
            "truncated": report.truncated.iter()
                .map(|(f, why)| serde_json::json!({"file": f.display().to_string(), "reason": why}))
                .collect::<Vec<_>>(),
            "events": report.events,
            "eo": stream_json(&report.eo),
            "decoded": stream_json(&report.decoded),
            "target": stream_json(&report.target),
            "locate": stream_json(&report.locate),
            "targets_replayed": report.replayed_target_json.len(),
            "track": stream_json(&report.track),
            "detects": report.detects,
            "klv": report.klv.as_ref().map(stream_json),
            "locates": report.locates,
            "ticks": report.ticks,
            "continues": report.continues,
            "verdict": match v {
                Verdict::Identical => "identical",
                Verdict::RecordedIsPrefix => "recorded_is_prefix",
                Verdict::Mismatch => "mismatch",
            },
            "first_mismatch": mismatch.map(|(t, i)| serde_json::json!({
                "topic": t,
                "index": i,
                "recorded_frame": frames.and_then(|f| f.0),
                "replayed_frame": frames.and_then(|f| f.1),
            })),
        });
        podd::outln!("{obj}")?;
    } else {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "replayed {} file(s), {:.1} MB, {} raw events; configuration from {source}",
            files.len(),
            total as f64 / 1e6,
            report.events
        );
        if a.recording.is_file() && files.len() > 1 {
            let _ = writeln!(
                s,
                "{} is file {} of a rotated recording: replayed from its first file, {}",
                a.recording.display(),
                files.len() - 1,
                files[0].display()
            );
        }
        for (f, why) in &report.truncated {
            let _ = writeln!(s, "cut off: {}: {why}", f.display());
        }
        if let Some(g) = &report.gap {
            let _ = writeln!(
                s,
                "gap: {} messages were not recorded ({:.3} s, the recorder was suspended — a \
                 full disk?) before {} resumed the recording; replayed and compared up to the gap",
                g.lost_messages,
                g.to_host_ns.saturating_sub(g.from_host_ns) as f64 * 1e-9,
                g.file.display()
            );
        }
        let _ = writeln!(s, "{}", stream_line(EO, &report.eo));
        let _ = writeln!(s, "{}", stream_line("/pos/decoded", &report.decoded));
        let _ = writeln!(s, "{}", stream_line(TARGET, &report.target));
        let _ = writeln!(
            s,
            "{} ({} TARGETs answered again)",
            stream_line(LOCATE, &report.locate),
            report.replayed_target_json.len()
        );
        let _ = writeln!(s, "{}", stream_line(TRACK, &report.track));
        match &report.klv {
            Some(k) => {
                let _ = writeln!(s, "{}", stream_line(KLV, k));
            }
            None => {
                let _ = writeln!(s, "{KLV:<13} not recorded, not compared");
            }
        }
        if let Some((Some(r), Some(p))) = frames {
            let _ =
                writeln!(s, "at the first /eo mismatch: recorded frame {r}, replayed frame {p}");
        }
        let _ = writeln!(
            s,
            "{}",
            match v {
                Verdict::Identical | Verdict::RecordedIsPrefix if report.gap.is_some() =>
                    "UP TO THE GAP: every message recorded before the gap is reproduced byte for \
                     byte; what came after it depends on the lost messages and is not compared",
                Verdict::Identical =>
                    "IDENTICAL: the replay reproduces the recording byte for byte",
                Verdict::RecordedIsPrefix if report.truncated.is_empty() =>
                    "PREFIX: the recording continues in a later file; every recorded message up to \
                     here is reproduced byte for byte (the replay also gives the EOs that were \
                     still waiting at the rotation)",
                Verdict::RecordedIsPrefix =>
                    "PREFIX: the recording was cut off; every recorded message is reproduced byte \
                     for byte and the replay continues past its end",
                Verdict::Mismatch => "MISMATCH: the replay differs from the recording",
            }
        );
        podd::out!("{s}")?;
    }
    match (v, mismatch) {
        (Verdict::Mismatch, Some((t, i))) => {
            anyhow::bail!("replay differs from {}: {t} first mismatch at message {i}", path(a))
        }
        (Verdict::Mismatch, None) => anyhow::bail!(
            "replay differs from {}: /eo {} recorded vs {} replayed, /pos/decoded {} vs {}, \
             /target {} vs {}, /locate {} vs {}, /track {} vs {}",
            path(a),
            report.eo.recorded,
            report.eo.replayed,
            report.decoded.recorded,
            report.decoded.replayed,
            report.target.recorded,
            report.target.replayed,
            report.locate.recorded,
            report.locate.replayed,
            report.track.recorded,
            report.track.replayed
        ),
        _ => Ok(()),
    }
}

fn path(a: &ReplayArgs) -> std::path::Display<'_> {
    Path::display(&a.recording)
}

//! Replay of a `podsim emit` folder (or any folder in its layout) through podd's own path:
//! NovAtel framer → ingest → engine, candump → CAN ingest → engine, PPS edges → host clock.
//!
//! [`load_emit_folder`] merges the streams in host-time order, as the daemon would have read them
//! (POS and GNSS bytes at their last-byte host times, candump frames, PPS edges); [`replay`] runs
//! them through the daemon's [`Pipeline`].

use std::path::{Path, PathBuf};

use protocols::candump::parse_line;

use podd_core::clock::HostNs;
use podd_core::fusion::engine::{Engine, ExposureEo};
use podd_core::pipeline::{Event, EventKind, Output, Pipeline, RunItem, Step};

use podd_core::pipeline::{PipelineConfig, PipelineError};

/// Why a replay folder could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The folder's `scenario.toml` is not a valid scenario.
    #[error("{path}: {what}")]
    Scenario {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A CSV row does not have the documented columns.
    #[error("{path}:{line}: {what}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        what: String,
    },
    /// The configuration does not build a pipeline (the engine refused it).
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

/// The scenario a `podsim emit` folder was made from (its `scenario.toml`).
pub fn folder_scenario(dir: &Path) -> Result<podsim::scenario::Scenario, ReplayError> {
    let path = dir.join("scenario.toml");
    let text = String::from_utf8_lossy(&read(&path)?).into_owned();
    podsim::scenario::Scenario::from_toml(&path.display().to_string(), &text)
        .map_err(|e| ReplayError::Scenario { path, what: e.to_string() })
}

/// Read a whole file.
pub fn read(path: &Path) -> Result<Vec<u8>, ReplayError> {
    std::fs::read(path).map_err(|source| ReplayError::Io { path: path.to_path_buf(), source })
}

/// A CSV file as header → column index and rows of string fields.
pub struct Csv {
    path: PathBuf,
    header: Vec<String>,
    /// Rows (line number, fields).
    pub rows: Vec<(usize, Vec<String>)>,
}

impl Csv {
    /// Load a comma-separated file with a header line (no quoting, as podsim writes them).
    pub fn load(path: &Path) -> Result<Csv, ReplayError> {
        let text = String::from_utf8_lossy(&read(path)?).into_owned();
        let mut lines = text.lines().enumerate();
        let header =
            lines.next().map(|(_, h)| h.split(',').map(str::to_string).collect()).ok_or_else(
                || ReplayError::Csv { path: path.into(), line: 1, what: "empty file".into() },
            )?;
        let rows = lines
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| (i + 1, l.split(',').map(str::to_string).collect()))
            .collect();
        Ok(Csv { path: path.into(), header, rows })
    }

    /// Column index of `name`.
    pub fn col(&self, name: &str) -> Result<usize, ReplayError> {
        self.header.iter().position(|h| h == name).ok_or_else(|| ReplayError::Csv {
            path: self.path.clone(),
            line: 1,
            what: format!("no column `{name}`"),
        })
    }

    /// Field `c` of a row parsed as `T`.
    pub fn get<T: std::str::FromStr>(
        &self,
        row: &(usize, Vec<String>),
        c: usize,
    ) -> Result<T, ReplayError> {
        let s = row.1.get(c).map(String::as_str).unwrap_or("");
        s.trim().parse().map_err(|_| ReplayError::Csv {
            path: self.path.clone(),
            line: row.0,
            what: format!(
                "column `{}`: cannot parse {s:?}",
                self.header.get(c).map_or("?", |h| h.as_str())
            ),
        })
    }
}

/// A decoded POS log's start-of-frame host time, as the pipeline estimated it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PosFrameTime {
    /// Log name (`INSPVAX`, `MARK1TIME`, …).
    pub message: String,
    /// The header's GPS time, ns (millisecond resolution).
    pub header_gps_ns: i64,
    /// podd's start-of-frame host time, ns.
    pub start_host_ns: i64,
}

/// What a run's pipeline outputs are collected into.
#[derive(Debug, Default)]
pub struct Collected {
    /// Exposure EOs, in exposure order.
    pub eos: Vec<ExposureEo>,
    /// Every decoded POS log's start-of-frame time.
    pub pos_frames: Vec<PosFrameTime>,
}

impl Collected {
    /// Move `out`'s outputs in.
    pub fn take(&mut self, out: &mut Vec<Output>) {
        for o in out.drain(..) {
            self.push(o);
        }
    }

    /// Keep one output.
    pub fn push(&mut self, o: Output) {
        match o {
            Output::Eo(eo) => self.eos.push(*eo),
            Output::Decoded(d) => self.pos_frames.push(PosFrameTime {
                message: d.log.name().to_string(),
                header_gps_ns: d.log.stamp_gps_ns(),
                start_host_ns: d.start_host_ns,
            }),
        }
    }
}

/// What a replay produced.
#[derive(Debug)]
pub struct ReplayOutput {
    /// Every exposure's EO, in exposure order.
    pub eos: Vec<ExposureEo>,
    /// The engine after the run (clock models and counters).
    pub engine: Engine,
    /// POS stream counters.
    pub pos_stats: podd_core::pipeline::PosStreamStats,
    /// POS frames whose body could not be decoded.
    pub pos_decode_errors: u64,
    /// CAN adapter counters.
    pub can_stats: podd_core::ingest::can::CanIngestStats,
    /// The GPS time fusion gave every input sample.
    pub sample_times: Vec<podd_core::fusion::sample_log::SampleTime>,
    /// Every decoded POS log's start-of-frame host time.
    pub pos_frames: Vec<PosFrameTime>,
}

/// Replay the folder `dir` with configuration `cfg` through [`Pipeline`].
pub fn replay(dir: &Path, cfg: &PipelineConfig) -> Result<ReplayOutput, ReplayError> {
    replay_with_progress(dir, cfg, &mut |_, _| {})
}

/// [`replay`] with `progress(done_ns, total_ns)` as in [`replay_events_with_progress`].
pub fn replay_with_progress(
    dir: &Path,
    cfg: &PipelineConfig,
    progress: &mut dyn FnMut(i64, i64),
) -> Result<ReplayOutput, ReplayError> {
    let events = load_emit_folder(dir)?;
    Ok(replay_events_with_progress(&events, cfg, progress)?)
}

/// Run `events` (in order) through [`Pipeline`] with configuration `cfg` — what [`replay`] does
/// with a folder's events; for callers that change the events first (fault injection). The
/// error is the pipeline's configuration error.
pub fn replay_events(
    events: &[Event],
    cfg: &PipelineConfig,
) -> Result<ReplayOutput, PipelineError> {
    replay_events_with_progress(events, cfg, &mut |_, _| {})
}

/// Progress is reported at most this often in replayed (host) time, ns.
const PROGRESS_STEP_NS: i64 = 100_000_000;

/// [`replay_events`], calling `progress(done_ns, total_ns)` as the replay goes, for a progress
/// bar: `done_ns` is the host time of the event being run less the first event's (the span
/// of the recording in scenario time), `total_ns` the last event's less the first's. Calls
/// come at most every 0.1 s of replayed time with `done_ns` increasing, and a last one with
/// `done_ns == total_ns` (none for no events).
pub fn replay_events_with_progress(
    events: &[Event],
    cfg: &PipelineConfig,
    progress: &mut dyn FnMut(i64, i64),
) -> Result<ReplayOutput, PipelineError> {
    let mut p = Pipeline::new(cfg)?;
    p.record_sample_times(true);
    let mut got = Collected::default();
    // Host-time order is the folder loader's; a caller's reordered events still give
    // non-decreasing progress (the largest time seen so far).
    let first = events.iter().map(|e| e.host_ns).min().unwrap_or_default();
    let total = events.iter().map(|e| e.host_ns).max().unwrap_or_default() - first;
    let mut reported = 0i64;
    p.run_with(events, |_, item| match item {
        RunItem::Output { output, .. } => got.push(output),
        RunItem::Step(Step::Event(ev)) => {
            let done = ev.host_ns - first;
            if done >= reported + PROGRESS_STEP_NS && done < total {
                reported = done;
                progress(done, total);
            }
        }
        RunItem::Step(Step::Tick(_)) => {}
    });
    if !events.is_empty() {
        progress(total, total);
    }
    Ok(ReplayOutput {
        eos: got.eos,
        pos_frames: got.pos_frames,
        sample_times: p.take_sample_times(),
        pos_stats: p.framer_stats(),
        pos_decode_errors: p.stats().pos_decode_errors,
        can_stats: p.can_stats(),
        engine: p.into_engine(),
    })
}

/// Byte chunks of one serial stream from `<stem>.bin`/`<stem>.nmea` and `<stem>.times.csv`
/// (columns `byte_offset`, `byte_len`, `last_byte_host_ns`).
fn serial_events(
    bytes_path: &Path,
    times_path: &Path,
    kind: fn(Vec<u8>) -> EventKind,
    events: &mut Vec<(i64, u8, Event)>,
    order: u8,
) -> Result<(), ReplayError> {
    let bytes = read(bytes_path)?;
    let times = Csv::load(times_path)?;
    let (c_off, c_len, c_last) =
        (times.col("byte_offset")?, times.col("byte_len")?, times.col("last_byte_host_ns")?);
    for r in &times.rows {
        let offset: usize = times.get(r, c_off)?;
        let len: usize = times.get(r, c_len)?;
        let t: i64 = times.get(r, c_last)?;
        if let Some(chunk) = offset.checked_add(len).and_then(|end| bytes.get(offset..end)) {
            events.push((t, order, Event { host_ns: HostNs(t), kind: kind(chunk.to_vec()) }));
        }
    }
    Ok(())
}

/// The events a live daemon would have seen for a `podsim emit` folder, in host-time order
/// (ties: POS, GNSS, CAN, PPS — the order `rig::replay` uses). `gnss.nmea`, `can.log` and
/// `pps.csv` are optional; `pos.bin` and `pos.times.csv` are required.
pub fn load_emit_folder(dir: &Path) -> Result<Vec<Event>, ReplayError> {
    let mut events: Vec<(i64, u8, Event)> = Vec::new();
    serial_events(
        &dir.join("pos.bin"),
        &dir.join("pos.times.csv"),
        EventKind::PosBytes,
        &mut events,
        0,
    )?;
    if dir.join("gnss.nmea").exists() && dir.join("gnss.times.csv").exists() {
        serial_events(
            &dir.join("gnss.nmea"),
            &dir.join("gnss.times.csv"),
            EventKind::GnssBytes,
            &mut events,
            1,
        )?;
    }
    let can_path = dir.join("can.log");
    if can_path.exists() {
        let text = String::from_utf8_lossy(&read(&can_path)?).into_owned();
        for l in text.lines() {
            if let Ok(Some(rec)) = parse_line(l)
                && let Some(t) = rec.time_ns
            {
                events.push((t, 2, Event { host_ns: HostNs(t), kind: EventKind::Can(rec.frame) }));
            }
        }
    }
    let visca_path = dir.join("camera.visca.csv");
    if visca_path.exists() {
        let visca = Csv::load(&visca_path)?;
        let (c_dir, c_t, c_b) =
            (visca.col("direction")?, visca.col("host_ns")?, visca.col("bytes")?);
        for r in &visca.rows {
            let t: i64 = visca.get(r, c_t)?;
            let d: String = visca.get(r, c_dir)?;
            let hex: String = visca.get(r, c_b)?;
            let bytes: Vec<u8> = (0..hex.len() / 2)
                .filter_map(|i| hex.get(2 * i..2 * i + 2))
                .filter_map(|h| u8::from_str_radix(h, 16).ok())
                .collect();
            let (order, kind) = match d.as_str() {
                "tx" => (4, EventKind::CameraWrite { bytes, written_host_ns: t }),
                _ => (5, EventKind::CameraBytes(bytes)),
            };
            events.push((t, order, Event { host_ns: HostNs(t), kind }));
        }
    }
    let pps_path = dir.join("pps.csv");
    if pps_path.exists() {
        let pps = Csv::load(&pps_path)?;
        let c = pps.col("edge_host_ns")?;
        for r in &pps.rows {
            let t: i64 = pps.get(r, c)?;
            events.push((t, 3, Event { host_ns: HostNs(t), kind: EventKind::Pps }));
        }
    }
    events.sort_by_key(|(t, k, _)| (*t, *k));
    Ok(events.into_iter().map(|(_, _, e)| e).collect())
}

#[cfg(test)]
mod progress_tests {
    use super::*;

    #[test]
    fn progress_rises_up_to_the_span_of_the_events() {
        let scenario = podsim::scenario::Scenario::load("tower-crane").unwrap();
        let cfg = crate::config::from_scenario(&scenario, false).unwrap();
        // 3 s of POS bytes (not a valid log: the progress is about time, not content) at
        // 20 ms, starting at host time 5 s.
        let events: Vec<Event> = (0..=150)
            .map(|k| Event {
                host_ns: HostNs(5_000_000_000 + k * 20_000_000),
                kind: EventKind::PosBytes(vec![0xAA, 0x44, 0x12]),
            })
            .collect();
        let mut calls = Vec::new();
        replay_events_with_progress(&events, &cfg, &mut |d, t| calls.push((d, t))).unwrap();
        assert!(calls.iter().all(|&(_, t)| t == 3_000_000_000), "{calls:?}");
        assert!(calls.windows(2).all(|w| w[1].0 > w[0].0), "{calls:?}");
        assert!(calls.windows(2).all(|w| w[1].0 - w[0].0 >= PROGRESS_STEP_NS), "{calls:?}");
        assert_eq!(calls.last(), Some(&(3_000_000_000, 3_000_000_000)));
        // Every 0.1 s of the 3 s: 29 steps below the end, then the end.
        assert_eq!(calls.len(), 30, "{calls:?}");
        let mut none = Vec::new();
        replay_events_with_progress(&[], &cfg, &mut |d, t| none.push((d, t))).unwrap();
        assert!(none.is_empty());
    }
}

//! `podctl replay FILE.mcap`: re-run fusion from a recording's raw channels and check that it
//! reproduces the recorded `/eo` (and `/pos/decoded`) streams byte for byte.
//!
//! The raw channels are read back in file order — the order the live pipeline processed them
//! (log times are each event's own host time: a CAN frame's wire time may precede the event
//! before it) — and turned back into [`Event`]s; the [`Pipeline`] is run
//! on them and its outputs serialised exactly as the recorder does. Replay ends with
//! [`Pipeline::finish`], as a clean shutdown does; a recording cut off by a crash lacks those
//! last EOs, so its recorded stream is a prefix of the replayed one.
//!
//! A recording made by the daemon also holds `/tick` (the live loop's engine ticks, which
//! finalise exposures on `max_wait`: replayed at the same place in the stream) and `/locate`
//! (every `?LOCATE`, re-answered against the replayed EOs — see [`podd_core::locate`] — each
//! request's outcome compared with its record, and in recordings made before the compact
//! `/locate` each TARGET with `/target`; [`ReplayReport::replayed_target_json`] holds the
//! TARGETs), `/detect` (every detection, located again against the replayed
//! EOs and run through the recording's `[track]` tracker: compared with `/track`) and `/klv` (each EO's ST 0601 packet: rebuilt from the replayed
//! outputs with the recording's camera, `[target]` and `[outputs.klv]`, see
//! [`crate::klv::live`]; with `vmti`, the replayed tracks enter the packets where each
//! `/detect` stands among the raw events, [`pipeline_outputs_marked`]). The daemon stores its configuration file in the `podd.config`
//! metadata record (key [`CONFIG_TOML_KEY`]); [`replay_recording`] needs only the file.

use podd_core::clock::HostNs;
use std::path::{Path, PathBuf};

use super::channels::{self as ch, LocateFormat, PayloadError};
use super::reader::{ReadError, RecordedMessage, read_file};
use crate::klv::live::KlvStream;
use crate::service::config::{Config, TargetConfig};
use georef::camera::CameraModel;
use georef::surface::TargetSurface;
use podd_core::fusion::engine::ExposureEo;
use podd_core::fusion::exposure::FrameMark;
use podd_core::locate::{LocateRecord, Target, find_in_prefix, locate};
use podd_core::pipeline::PipelineConfig;
use podd_core::pipeline::{Event, EventKind, Output, Pipeline, PipelineError};
use podd_core::track::{DetectRecord, TrackConfig, TrackReport, Tracker, locate_detection};

/// Key of the effective configuration ([`Config::to_effective_toml`]) in the `podd.config`
/// metadata record.
pub const CONFIG_TOML_KEY: &str = "config.toml";
/// Metadata key of the configuration file's text as written (comments, `calibration` key);
/// informational — replay uses [`CONFIG_TOML_KEY`], which is self-contained.
pub const CONFIG_SOURCE_KEY: &str = "config.source.toml";
/// Key of the `podd.config` metadata record: the [`FrameMark`] (JSON) this recording's frame
/// numbers continue after — the last frame of the recording before it in the same daemon run,
/// when a reload rebuilt the pipeline. Replay resumes its numbering the same way.
pub const FRAMES_AFTER_KEY: &str = "frames_after";

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A file could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A raw payload is malformed.
    #[error("message {index}: {source}")]
    Payload {
        /// Index among the recording's messages.
        index: usize,
        /// The error.
        source: PayloadError,
    },
    /// The engine configuration is invalid.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// Serialising an output failed.
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
    /// The recording holds no usable configuration.
    #[error("recorded configuration: {0}")]
    Config(String),
    /// A grid the recording's `[target]` used is gone or has changed.
    #[error(transparent)]
    Grid(#[from] super::grids::GridError),
    /// A later file of a rotated recording was asked for, but files before it are gone (e.g.
    /// pruned by `recording.keep_bytes`, which prunes whole recordings to prevent this).
    #[error(
        "{file}: file {index} of recording {run} replays only from the recording's first file          (fusion state carries across files), but file(s) {missing:?} of it are not in the folder"
    )]
    BrokenChain {
        /// The file asked for.
        file: PathBuf,
        /// Its recorder run (the name without `-N.mcap`).
        run: String,
        /// Its number in the run.
        index: u64,
        /// The earlier numbers that are missing.
        missing: Vec<u64>,
    },
}

/// One recorded stream compared with its replay.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StreamComparison {
    /// Messages in the recording.
    pub recorded: usize,
    /// Messages the replay produced.
    pub replayed: usize,
    /// Leading messages byte-equal in both.
    pub equal_prefix: usize,
    /// Index of the first recorded message that differs from the replay, if any.
    pub first_mismatch: Option<usize>,
}

impl StreamComparison {
    fn compare(recorded: &[&[u8]], replayed: &[Vec<u8>]) -> Self {
        let equal_prefix =
            recorded.iter().zip(replayed).take_while(|(a, b)| **a == b.as_slice()).count();
        let first_mismatch = (equal_prefix < recorded.len()).then_some(equal_prefix);
        Self { recorded: recorded.len(), replayed: replayed.len(), equal_prefix, first_mismatch }
    }

    /// Every recorded message reproduced and nothing extra.
    pub fn identical(&self) -> bool {
        self.first_mismatch.is_none() && self.recorded == self.replayed
    }

    /// Every recorded message reproduced (the replay may have more: a cut-off recording).
    pub fn recorded_is_prefix(&self) -> bool {
        self.first_mismatch.is_none()
    }
}

/// Result of a replay.
#[derive(Debug, Clone, Default)]
pub struct ReplayReport {
    /// The recording's first gap, if it has one: only the messages before it were replayed
    /// and compared.
    pub gap: Option<RecordingGap>,
    /// The files read, in order.
    pub files: Vec<PathBuf>,
    /// Files whose end was damaged (path, reason).
    pub truncated: Vec<(PathBuf, String)>,
    /// Raw events replayed.
    pub events: usize,
    /// `/eo`.
    pub eo: StreamComparison,
    /// `/pos/decoded`.
    pub decoded: StreamComparison,
    /// The replayed `/eo` payloads.
    pub replayed_eo_json: Vec<Vec<u8>>,
    /// `/target`, re-answered from `/locate`: the TARGETs of the requests recorded in the JSON
    /// format of recordings before the compact `/locate` (which wrote each on `/target`);
    /// empty in a compact recording. Empty replay when no `[target]` configuration was
    /// available.
    pub target: StreamComparison,
    /// `/locate`, each request re-answered and encoded again in its recorded format with the
    /// replay's outcome (`located`): byte-equal when every request located, or failed, as it
    /// did live.
    pub locate: StreamComparison,
    /// Every TARGET the replay answered, in request order (what each requester got live: the
    /// socket's `TARGET` without its `class`), of either format.
    pub replayed_target_json: Vec<Vec<u8>>,
    /// `/klv`, rebuilt from the replayed outputs with the recording's configuration. `None`:
    /// not compared, because the recording has no `/klv` message (made before the channel
    /// existed, or by a tool recording without KLV) or no configuration to build packets with.
    pub klv: Option<StreamComparison>,
    /// `/tick` messages applied.
    pub ticks: usize,
    /// `/locate` requests re-answered.
    pub locates: usize,
    /// `/track`, rebuilt from `/detect` by the recording's `[track]` tracker (empty when no
    /// configuration was available).
    pub track: StreamComparison,
    /// `/detect` detections replayed.
    pub detects: usize,
    /// A later file of the same recording exists: the replayed files end where the recorder
    /// rotated, not where fusion stopped, so EOs still waiting at the end were recorded in the
    /// next file and the recorded streams are a prefix of the replayed ones.
    pub continues: bool,
}

/// One step of a replay, in recording order.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayStep {
    /// A driver event.
    Event(Event),
    /// An engine tick at this host time.
    Tick(i64),
    /// A `?LOCATE` request.
    Locate(LocateRecord),
    /// A detection for the tracker.
    Detect(DetectRecord),
}

/// Raw, `/tick` and `/locate` messages → replay steps (in the given order).
pub fn replay_steps(messages: &[RecordedMessage]) -> Result<Vec<ReplayStep>, ReplayError> {
    let mut steps = Vec::new();
    for (index, m) in messages.iter().enumerate() {
        let json_err = |topic: &'static str, e: serde_json::Error| ReplayError::Payload {
            index,
            source: PayloadError::Json { topic, what: e.to_string() },
        };
        match m.topic.as_str() {
            ch::TICK => {
                let t: ch::Tick =
                    serde_json::from_slice(&m.data).map_err(|e| json_err(ch::TICK, e))?;
                steps.push(ReplayStep::Tick(t.now_host_ns));
            }
            ch::LOCATE => {
                let (r, _) = ch::decode_locate(&m.data)
                    .map_err(|source| ReplayError::Payload { index, source })?;
                steps.push(ReplayStep::Locate(r));
            }
            ch::DETECT => {
                let r: DetectRecord =
                    serde_json::from_slice(&m.data).map_err(|e| json_err(ch::DETECT, e))?;
                steps.push(ReplayStep::Detect(r));
            }
            _ => {
                let one = raw_events(std::slice::from_ref(m)).map_err(|e| match e {
                    ReplayError::Payload { source, .. } => ReplayError::Payload { index, source },
                    other => other,
                })?;
                steps.extend(one.into_iter().map(ReplayStep::Event));
            }
        }
    }
    Ok(steps)
}

/// Raw messages → events (in the given order).
pub fn raw_events(messages: &[RecordedMessage]) -> Result<Vec<Event>, ReplayError> {
    let mut events = Vec::new();
    for (index, m) in messages.iter().enumerate() {
        let host_ns = m.host_ns;
        let kind = match m.topic.as_str() {
            ch::POS_RAW => EventKind::PosBytes(
                ch::decode_serial_chunk(ch::POS_RAW, &m.data)
                    .map_err(|source| ReplayError::Payload { index, source })?
                    .1
                    .to_vec(),
            ),
            ch::GNSS_RAW => EventKind::GnssBytes(
                ch::decode_serial_chunk(ch::GNSS_RAW, &m.data)
                    .map_err(|source| ReplayError::Payload { index, source })?
                    .1
                    .to_vec(),
            ),
            ch::CAMERA_RAW => EventKind::CameraBytes(
                ch::decode_serial_chunk(ch::CAMERA_RAW, &m.data)
                    .map_err(|source| ReplayError::Payload { index, source })?
                    .1
                    .to_vec(),
            ),
            // The chunk's stamp: the write issued; the log time: the write returned.
            ch::CAMERA_TX => {
                let (issued_ns, bytes) = ch::decode_serial_chunk(ch::CAMERA_TX, &m.data)
                    .map_err(|source| ReplayError::Payload { index, source })?;
                let kind =
                    EventKind::CameraWrite { bytes: bytes.to_vec(), written_host_ns: host_ns };
                events.push(Event { host_ns: HostNs(issued_ns), kind });
                continue;
            }
            ch::CAN_RAW => EventKind::Can(
                ch::decode_can_frame(&m.data)
                    .map_err(|source| ReplayError::Payload { index, source })?,
            ),
            ch::PPS => {
                let e: ch::PpsEdge =
                    serde_json::from_slice(&m.data).map_err(|e| ReplayError::Payload {
                        index,
                        source: PayloadError::Json { topic: ch::PPS, what: e.to_string() },
                    })?;
                events.push(Event { host_ns: HostNs(e.edge_host_ns), kind: EventKind::Pps });
                continue;
            }
            ch::STROBE => {
                let e: ch::PpsEdge =
                    serde_json::from_slice(&m.data).map_err(|e| ReplayError::Payload {
                        index,
                        source: PayloadError::Json { topic: ch::STROBE, what: e.to_string() },
                    })?;
                events.push(Event { host_ns: HostNs(e.edge_host_ns), kind: EventKind::Strobe });
                continue;
            }
            _ => continue,
        };
        events.push(Event { host_ns: HostNs(host_ns), kind });
    }
    Ok(events)
}

/// Replay the recording made of `files` (in order) with configuration `cfg`. `/locate`
/// requests are re-answered when the recording's `podd.config` metadata holds a configuration
/// file (its `[target]` surface).
pub fn replay_files(files: &[PathBuf], cfg: &PipelineConfig) -> Result<ReplayReport, ReplayError> {
    let (rec, report) = read_all(files)?;
    if let (Some(g), Some(c)) = (&rec.grids, &rec.config) {
        super::grids::check_grids(g, &c.target)?;
    }
    let target = rec.config.as_ref().map(|c| c.target.clone());
    let klv = rec.config.as_ref().map(|c| klv_stream(c, cfg)).transpose()?;
    let track = rec.config.as_ref().map(|c| c.track.clone());
    run(rec.messages, report, cfg, rec.frames_after, target.as_ref(), track.as_ref(), klv)
}

/// The KLV stream a recording made with `config` carries (camera from `cfg`, the pipeline's;
/// the `[target]` surface with its grid read again, as `?LOCATE`'s replay does).
fn klv_stream(config: &Config, cfg: &PipelineConfig) -> Result<KlvStream, ReplayError> {
    let surface = crate::service::config::target_surface(&config.target)
        .map_err(|e| ReplayError::Config(format!("[target] surface: {e}")))?;
    let geoid = crate::service::config::target_geoid(&config.target)
        .map_err(|e| ReplayError::Config(format!("[target] geoid_grid: {e}")))?;
    Ok(KlvStream::new(
        cfg.camera,
        config.target.clone(),
        surface,
        geoid,
        config.outputs.klv.clone(),
    )
    .with_pixel_pitch_um(config.camera.pixel_pitch_um)
    .with_track_config(&config.track))
}

/// A recording read back: the messages of its files in file order (the order the live pipeline
/// processed them), the files whose end was damaged, and the configuration stored in the first
/// `podd.config` metadata record that has [`CONFIG_TOML_KEY`].
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The files read, in order.
    pub files: Vec<PathBuf>,
    /// Every message, in file order.
    pub messages: Vec<RecordedMessage>,
    /// Files whose end was damaged (path, reason).
    pub truncated: Vec<(PathBuf, String)>,
    /// The daemon configuration the recording was made with, if stored.
    pub config: Option<Config>,
    /// The frame its numbering continues after ([`FRAMES_AFTER_KEY`]), if any.
    pub frames_after: Option<FrameMark>,
    /// The first gap: a file that resumed the recording after messages were lost.
    pub gap: Option<RecordingGap>,
    /// The grids' digests as recorded ([`super::grids::GRIDS_KEY`]), if any.
    pub grids: Option<String>,
}

/// Messages a recording lost (the recorder was suspended, e.g. by a full disk) before
/// `file` resumed it. A replay reproduces the recording up to the gap only: the fusion state
/// after it depended on what was not recorded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingGap {
    /// The file that resumed the recording.
    pub file: PathBuf,
    /// Index in [`Recording::messages`] of its first message.
    pub message_index: usize,
    /// Host time of the first lost message, ns.
    pub from_host_ns: u64,
    /// Host time of the resume, ns.
    pub to_host_ns: u64,
    /// Messages lost.
    pub lost_messages: u64,
}

/// Reads the recording made of `files` (in order).
pub fn read_recording(files: &[PathBuf]) -> Result<Recording, ReplayError> {
    let mut rec = Recording { files: files.to_vec(), ..Recording::default() };
    for f in files {
        let r = read_file(f)?;
        if let Some(why) = r.truncated {
            rec.truncated.push((f.clone(), why));
        }
        if rec.config.is_none()
            && let Some(mark) = r.config.as_ref().and_then(|m| m.get(FRAMES_AFTER_KEY))
        {
            rec.frames_after = Some(serde_json::from_str(mark).map_err(|e| {
                ReplayError::Config(format!("{}: {FRAMES_AFTER_KEY} {mark:?}: {e}", f.display()))
            })?);
        }
        if rec.config.is_none()
            && let Some(g) = r.config.as_ref().and_then(|m| m.get(super::grids::GRIDS_KEY))
        {
            rec.grids = Some(g.clone());
        }
        if rec.config.is_none()
            && let Some(text) = r.config.as_ref().and_then(|m| m.get(CONFIG_TOML_KEY))
        {
            let name = format!("{}:{CONFIG_TOML_KEY}", f.display());
            rec.config = Some(
                crate::service::config::parse(text, &name)
                    .map_err(|e| ReplayError::Config(e.to_string()))?,
            );
        }
        if rec.gap.is_none()
            && let Some(g) = &r.gap
        {
            use super::writer::{GAP_FROM_KEY, GAP_LOST_KEY, GAP_TO_KEY};
            let n = |k: &str| g.get(k).and_then(|v| v.parse().ok()).unwrap_or(0);
            rec.gap = Some(RecordingGap {
                file: f.clone(),
                message_index: rec.messages.len(),
                from_host_ns: n(GAP_FROM_KEY),
                to_host_ns: n(GAP_TO_KEY),
                lost_messages: n(GAP_LOST_KEY),
            });
        }
        rec.messages.extend(r.messages);
    }
    Ok(rec)
}

fn read_all(files: &[PathBuf]) -> Result<(Recording, ReplayReport), ReplayError> {
    if let Some(first) = files.first()
        && let Some((run, index)) = run_and_index(first)
        && index > 0
    {
        let missing = (0..index).collect();
        return Err(ReplayError::BrokenChain { file: first.clone(), run, index, missing });
    }
    let rec = read_recording(files)?;
    let continues = files.last().is_some_and(|f| {
        run_and_index(f).is_some_and(|(run, i)| {
            f.parent().is_some_and(|d| d.join(format!("{run}-{}.mcap", i + 1)).exists())
        })
    });
    let mut rec = rec;
    if let Some(g) = &rec.gap {
        rec.messages.truncate(g.message_index);
    }
    let report = ReplayReport {
        files: rec.files.clone(),
        truncated: rec.truncated.clone(),
        continues,
        gap: rec.gap.clone(),
        ..ReplayReport::default()
    };
    Ok((rec, report))
}

/// A recorder file's run (name without `-N.mcap`) and number `N`.
pub fn run_and_index(file: &Path) -> Option<(String, u64)> {
    let stem = file.file_stem()?.to_str()?;
    let (run, n) = stem.rsplit_once('-')?;
    Some((run.to_string(), n.parse().ok()?))
}

/// The files a replay of `file` needs: the recorder's files of its run from number 0 up to it
/// (fusion state — clocks, counters, the engine's buffers — carries across rotations, so a
/// later file is reproduced only by replaying the run from its start). A file that is not a
/// recorder file, or is file 0, is replayed alone.
pub fn chain_for(file: &Path) -> Result<Vec<PathBuf>, ReplayError> {
    let Some((run, index)) = run_and_index(file) else { return Ok(vec![file.to_path_buf()]) };
    let dir = file.parent().unwrap_or(Path::new("."));
    let chain: Vec<PathBuf> = (0..=index).map(|i| dir.join(format!("{run}-{i}.mcap"))).collect();
    let missing: Vec<u64> = (0..index).filter(|i| !chain[*i as usize].exists()).collect();
    if !missing.is_empty() {
        return Err(ReplayError::BrokenChain { file: file.to_path_buf(), run, index, missing });
    }
    Ok(chain)
}

/// Runs `cfg`'s pipeline over replay steps as the live loop did: events pushed, `/tick`s
/// applied in place, [`Pipeline::finish`] at the end (`/locate` steps are skipped), frames
/// numbered on after `frames_after` when the recording continues another
/// ([`Recording::frames_after`]). Returns the outputs in order.
pub fn pipeline_outputs(
    steps: &[ReplayStep],
    cfg: &PipelineConfig,
    frames_after: Option<FrameMark>,
) -> Result<Vec<Output>, PipelineError> {
    Ok(pipeline_outputs_marked(steps, cfg, frames_after)?.0)
}

/// [`pipeline_outputs`], and for each `/detect` step, in order, how many outputs came before
/// it: where the live loop's tracker took that detection between the EOs (its reports enter
/// the KLV packets of the outputs after it, [`crate::klv::vmti`]).
pub fn pipeline_outputs_marked(
    steps: &[ReplayStep],
    cfg: &PipelineConfig,
    frames_after: Option<FrameMark>,
) -> Result<(Vec<Output>, Vec<usize>), PipelineError> {
    let mut pipeline = Pipeline::new(cfg)?;
    if let Some(mark) = frames_after {
        pipeline.resume_frames_after(mark);
    }
    let (mut out, mut marks) = (Vec::new(), Vec::new());
    for step in steps {
        match step {
            ReplayStep::Event(ev) => pipeline.push(ev, &mut out),
            ReplayStep::Tick(t) => pipeline.tick(HostNs(*t), &mut out),
            ReplayStep::Detect(_) => marks.push(out.len()),
            ReplayStep::Locate(_) => {}
        }
    }
    pipeline.finish(&mut out);
    Ok((out, marks))
}

/// The reports the recording's tracker `cfg` gives for each of `detections` (one list per
/// detection, in order), each located with `camera` on `surface` against the last `keep` of
/// the first `eo_seq` of `eos`, as the live daemon did ([`podd_core::track::replay_tracks`], per detection).
pub fn tracks_per_detection(
    cfg: &TrackConfig,
    camera: &CameraModel,
    surface: &dyn TargetSurface,
    eos: &[ExposureEo],
    keep: usize,
    detections: &[DetectRecord],
) -> Vec<Vec<TrackReport>> {
    let mut tracker = Tracker::new(cfg.clone());
    detections
        .iter()
        .map(|r| {
            if !r.located {
                return Vec::new();
            }
            find_in_prefix(eos, r.eo_seq, keep, r.detection.frame)
                .and_then(|eo| locate_detection(camera, surface, eo, &r.detection).ok())
                .and_then(|l| tracker.process(&l).ok())
                .unwrap_or_default()
        })
        .collect()
}

/// The KLV packets of `out`, with the reports of each detection (`per_detection`) given to the
/// stream after the first `marks[i]` outputs — the order the live loop made them in.
pub fn klv_packets_with_tracks(
    k: &mut KlvStream,
    out: &[Output],
    per_detection: &[Vec<TrackReport>],
    marks: &[usize],
) -> Vec<Vec<u8>> {
    let mut packets = Vec::new();
    let mut next = 0;
    for (reports, &m) in per_detection.iter().zip(marks) {
        while next < m.min(out.len()) {
            packets.extend(k.on_output(&out[next]).map(|p| p.bytes));
            next += 1;
        }
        reports.iter().for_each(|r| k.on_track(r));
    }
    packets.extend(out[next..].iter().filter_map(|o| k.on_output(o)).map(|p| p.bytes));
    packets
}

fn run(
    messages: Vec<RecordedMessage>,
    mut report: ReplayReport,
    cfg: &PipelineConfig,
    frames_after: Option<FrameMark>,
    target: Option<&TargetConfig>,
    track: Option<&TrackConfig>,
    klv: Option<KlvStream>,
) -> Result<ReplayReport, ReplayError> {
    let steps = replay_steps(&messages)?;
    let (out, marks) = pipeline_outputs_marked(&steps, cfg, frames_after)?;
    let mut requests = Vec::new();
    let mut detections = Vec::new();
    for step in &steps {
        match step {
            ReplayStep::Event(_) => report.events += 1,
            ReplayStep::Tick(_) => report.ticks += 1,
            ReplayStep::Locate(r) => requests.push(*r),
            ReplayStep::Detect(r) => detections.push(*r),
        }
    }
    let mut eo_json = Vec::new();
    let mut dec_json = Vec::new();
    let mut eos: Vec<ExposureEo> = Vec::new();
    for o in &out {
        match o {
            Output::Eo(eo) => {
                eo_json.push(serde_json::to_vec(eo.as_ref())?);
                eos.push(**eo);
            }
            Output::Decoded(d) => dec_json.push(serde_json::to_vec(d.as_ref())?),
        }
    }
    // A request's answer depends only on the EOs before it (see runtime::locate).
    let formats = messages
        .iter()
        .filter(|m| m.topic == ch::LOCATE)
        .map(|m| ch::decode_locate(&m.data).map_or(LocateFormat::BinaryV2, |d| d.1));
    let mut target_json = Vec::new();
    let mut v1_target_json = Vec::new();
    let mut locate_again = Vec::new();
    if let Some(t) = target {
        report.locates = requests.len();
        let surface = crate::service::config::target_surface(t)
            .map_err(|e| ReplayError::Config(format!("[target] surface: {e}")))?;
        for (r, format) in requests.iter().zip(formats) {
            let tg = find_in_prefix(&eos, r.eo_seq, t.keep_exposures, r.frame)
                .and_then(|eo| locate(&cfg.camera, &*surface, t.pixel_sigma_px, eo, r.u, r.v).ok());
            let again = LocateRecord { located: tg.is_some(), ..*r };
            locate_again.push(ch::encode_locate_as(&again, format));
            if let Some(tg) = tg {
                let j = serde_json::to_vec(&tg)?;
                if format == LocateFormat::JsonV1 {
                    v1_target_json.push(j.clone());
                }
                target_json.push(j);
            }
        }
    }
    // The tracker's reports depend only on the detections and the EOs before each.
    let mut track_json = Vec::new();
    let mut per_detection = Vec::new();
    if let (Some(t), Some(k)) = (target, track) {
        report.detects = detections.len();
        let surface = crate::service::config::target_surface(t)
            .map_err(|e| ReplayError::Config(format!("[target] surface: {e}")))?;
        per_detection =
            tracks_per_detection(k, &cfg.camera, &*surface, &eos, t.keep_exposures, &detections);
        for r in per_detection.iter().flatten() {
            track_json.push(serde_json::to_vec(r)?);
        }
    }
    let recorded = |topic: &str| -> Vec<&[u8]> {
        messages.iter().filter(|m| m.topic == topic).map(|m| m.data.as_slice()).collect()
    };
    report.eo = StreamComparison::compare(&recorded(ch::EO), &eo_json);
    report.decoded = StreamComparison::compare(&recorded(ch::POS_DECODED), &dec_json);
    report.target = StreamComparison::compare(&recorded(ch::TARGET), &v1_target_json);
    report.locate = StreamComparison::compare(&recorded(ch::LOCATE), &locate_again);
    report.replayed_target_json = target_json;
    report.track = StreamComparison::compare(&recorded(ch::TRACK), &track_json);
    let recorded_klv = recorded(ch::KLV);
    if let Some(mut k) = klv.filter(|_| !recorded_klv.is_empty()) {
        let packets = klv_packets_with_tracks(&mut k, &out, &per_detection, &marks);
        report.klv = Some(StreamComparison::compare(&recorded_klv, &packets));
    }
    report.replayed_eo_json = eo_json;
    Ok(report)
}

/// The TARGETs of a recording's `?LOCATE` answers (`messages` in file order), in recorded
/// order: each `/target` message (recordings before the compact `/locate`, whose JSON
/// requests were answered there) and, for each `podd.locate.v2` request answered with a
/// TARGET, the target located again on the recorded `/eo` the live locator had (the newest EO
/// of the frame among the last `keep_exposures` of the first `eo_seq`), with `camera` (the
/// pipeline's, [`crate::service::pipeline_config::from_config`]), `[target]` and its surface.
/// That is what replay answers too; a request whose EO is not in `messages` (a later file of
/// a rotated recording read alone) is left out.
pub fn recorded_targets(
    messages: &[RecordedMessage],
    camera: &CameraModel,
    target: &TargetConfig,
    surface: &dyn TargetSurface,
) -> Result<Vec<Target>, ReplayError> {
    // The EOs are read only when a compact request needs them.
    let compact = messages.iter().any(|m| {
        m.topic == ch::LOCATE
            && ch::decode_locate(&m.data)
                .is_ok_and(|(r, f)| r.located && f == LocateFormat::BinaryV2)
    });
    let mut eos: Vec<ExposureEo> = Vec::new();
    let mut out = Vec::new();
    for (index, m) in messages.iter().enumerate() {
        let json = |topic: &'static str, e: serde_json::Error| ReplayError::Payload {
            index,
            source: PayloadError::Json { topic, what: e.to_string() },
        };
        match m.topic.as_str() {
            ch::EO if compact => {
                eos.push(serde_json::from_slice(&m.data).map_err(|e| json(ch::EO, e))?)
            }
            ch::TARGET => {
                out.push(serde_json::from_slice(&m.data).map_err(|e| json(ch::TARGET, e))?)
            }
            ch::LOCATE => {
                let (r, format) = ch::decode_locate(&m.data)
                    .map_err(|source| ReplayError::Payload { index, source })?;
                if format == LocateFormat::BinaryV2
                    && r.located
                    && let Some(eo) = find_in_prefix(&eos, r.eo_seq, target.keep_exposures, r.frame)
                    && let Ok(t) = locate(camera, surface, target.pixel_sigma_px, eo, r.u, r.v)
                {
                    out.push(t);
                }
            }
            _ => {}
        }
    }
    Ok(out)
}

/// The recordings at `path`: the file itself, or the folder's files grouped by recorder run
/// (name without the trailing `-N` file number), each group in file order, groups by name
/// (the names carry the start time). A daemon that restarted leaves several in its folder.
///
/// A single file that is a later file of a rotated recording stands for its chain
/// ([`chain_for`]).
pub fn recordings(path: &Path) -> Result<Vec<Vec<PathBuf>>, ReplayError> {
    if !path.is_dir() {
        return Ok(vec![chain_for(path)?]);
    }
    let mut groups: Vec<(String, Vec<PathBuf>)> = Vec::new();
    for f in super::reader::recording_files(path)? {
        let stem = f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let run = stem.rsplit_once('-').map_or(stem.clone(), |(h, _)| h.to_string());
        match groups.iter_mut().find(|(r, _)| *r == run) {
            Some((_, v)) => v.push(f),
            None => groups.push((run, vec![f])),
        }
    }
    Ok(groups.into_iter().map(|(_, v)| v).collect())
}

/// Replay every recording at `path` separately, each with the configuration stored in it.
pub fn replay_recordings(path: &Path) -> Result<Vec<ReplayReport>, ReplayError> {
    recordings(path)?.iter().map(|files| replay_recording_files(files)).collect()
}

/// Replay a daemon recording (a file, or a folder holding one recording) with the
/// configuration stored in it. A folder with several recordings is an error (see
/// [`replay_recordings`]).
pub fn replay_recording(path: &Path) -> Result<ReplayReport, ReplayError> {
    let mut groups = recordings(path)?;
    if groups.len() != 1 {
        return Err(ReplayError::Config(format!(
            "{} holds {} recordings; replay them one by one",
            path.display(),
            groups.len()
        )));
    }
    replay_recording_files(&groups.remove(0))
}

fn replay_recording_files(files: &[PathBuf]) -> Result<ReplayReport, ReplayError> {
    let (mut rec, report) = read_all(files)?;
    if let (Some(g), Some(c)) = (&rec.grids, &rec.config) {
        super::grids::check_grids(g, &c.target)?;
    }
    let config = rec.config.take().ok_or_else(|| {
        ReplayError::Config(format!("no `{CONFIG_TOML_KEY}` in the podd.config metadata"))
    })?;
    run_with_config(rec, report, &config)
}

/// Replay `rec` with the daemon configuration `config`: its pipeline, `[target]` (for
/// `/locate`), `[track]` (for `/detect`) and KLV stream.
fn run_with_config(
    rec: Recording,
    report: ReplayReport,
    config: &Config,
) -> Result<ReplayReport, ReplayError> {
    let cfg = crate::service::pipeline_config::from_config(config)
        .map_err(|e| ReplayError::Config(e.to_string()))?;
    let klv = klv_stream(config, &cfg)?;
    run(
        rec.messages,
        report,
        &cfg,
        rec.frames_after,
        Some(&config.target),
        Some(&config.track),
        Some(klv),
    )
}

/// Replay the recording made of `files` with a daemon configuration given by the caller (e.g.
/// `podctl replay --config`) instead of the one stored in the recording; `/locate` requests are
/// re-answered with its `[target]` surface.
pub fn replay_files_with_config(
    files: &[PathBuf],
    config: &Config,
) -> Result<ReplayReport, ReplayError> {
    let (rec, report) = read_all(files)?;
    if let Some(g) = &rec.grids {
        super::grids::check_grids(g, &config.target)?;
    }
    run_with_config(rec, report, config)
}

/// Replay a recording file, or every file of a recording folder.
pub fn replay(path: &Path, cfg: &PipelineConfig) -> Result<ReplayReport, ReplayError> {
    let files = super::reader::recording_files(path)?;
    replay_files(&files, cfg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::writer::{Recorder, RecorderConfig};

    #[test]
    fn a_folder_with_two_daemon_runs_replays_as_two_recordings() {
        let dir = tempfile::tempdir().unwrap();
        let text = include_str!("../../podsim-rig.example.toml");
        for (stamp, ticks) in [(1_767_484_800, 3i64), (1_767_484_900, 5)] {
            let mut rc = RecorderConfig::new(dir.path());
            rc.prefix = "podd".into();
            rc.metadata.insert(CONFIG_TOML_KEY.into(), text.into());
            let mut r = Recorder::create_at(rc, stamp).unwrap();
            for i in 0..ticks {
                r.write_tick(1_000_000_000 + i * 100_000_000).unwrap();
            }
            r.finish().unwrap();
        }
        let groups = recordings(dir.path()).unwrap();
        assert_eq!(groups.len(), 2, "{groups:?}");
        let reports = replay_recordings(dir.path()).unwrap();
        assert_eq!(reports.iter().map(|r| r.ticks).collect::<Vec<_>>(), [3, 5]);
        assert!(matches!(replay_recording(dir.path()), Err(ReplayError::Config(_))));
        assert_eq!(replay_recording(&groups[1][0]).unwrap().ticks, 5);
    }
}

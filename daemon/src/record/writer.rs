//! The MCAP recorder: chunked, compressed (zstd or lz4), indexed, flushed at least every
//! `flush_interval_ns` of log time, rotated by size and duration.
//!
//! # Crash safety
//!
//! The mcap writer streams a chunk's compressed bytes to the file as it goes, but a chunk is
//! readable only once it is finished (its header carries the lengths and CRC, and the
//! compressor's stream is closed). [`Recorder`] finishes the open chunk
//! ([`mcap::Writer::flush`]) before it writes a message whose log time is `flush_interval_ns`
//! or more after the first message of that chunk, and [`Recorder::tick`] does the same from a
//! timer when no messages come. A `kill -9` therefore loses at most the open chunk: less than
//! `flush_interval_ns` of log time plus the gap since the last message (default interval 0.5 s,
//! so well inside the 1 s budget; `tests/record_replay.rs` measures 0.37 s for a kill 0.37 s
//! after a flush). With [`RecorderConfig::sync_on_flush`] every flush also `fdatasync`s the
//! file (measured ≈ 2 ms a flush), so a power loss loses no more. A file cut off that way has
//! no summary or footer; it is read linearly ([`super::reader`], Python `mcap`'s
//! `NonSeekingReader`).
//!
//! # A full disk
//!
//! A write that fails on the file system (disk full, I/O error) suspends the recorder: the
//! file is dropped as it is (readable up to the failure), and every message from then on is
//! counted lost ([`RecordError::Suspended`]) while fusion goes on. At most once every
//! [`RESUME_RETRY_NS`] of host time the recorder checks the folder's free space and, once at
//! least [`RESUME_FREE_BYTES`] are free, resumes into the next file of the same recording. That
//! file carries a [`GAP_METADATA`] record (host times and messages lost): replay reproduces
//! the recording up to the gap and says where it stopped ([`super::replay`]).
//!
//! # Files
//!
//! `<dir>/<prefix>-YYYYmmddTHHMMSS-N.mcap`: the UTC wall-clock time the recorder was created
//! and the file's number in this recording (0, 1, …). A new file starts when the current one
//! reaches `max_file_bytes` or spans `max_file_duration_ns` of log time; each file repeats the
//! schemas, channels and the metadata record, and is complete on its own.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use mcap::Compression;
use mcap::records::{MessageHeader, Metadata};
use serde::Serialize;

use super::channels::{self as ch, PpsEdge};
use super::foxglove;
use podd_core::fusion::engine::ExposureEo;
use podd_core::locate::{LocateRecord, Target};
use podd_core::pipeline::{DecodedLog, Event, EventKind};
use protocols::time::tabulated_leap_seconds;

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordCompression {
    /// zstd (better ratio).
    Zstd,
    /// lz4 (faster).
    Lz4,
    /// Uncompressed chunks.
    None,
}

/// Recorder settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderConfig {
    /// Folder the files go in (created if missing).
    pub dir: PathBuf,
    /// File name prefix.
    pub prefix: String,
    /// Chunk compression.
    pub compression: RecordCompression,
    /// zstd worker threads (0: compress in the calling thread). Set explicitly: the mcap
    /// crate's default is the number of physical cores.
    pub compression_threads: u32,
    /// Target uncompressed chunk size (a chunk also ends at every flush).
    pub chunk_size_bytes: u64,
    /// Longest log-time span of data left in an unfinished chunk, ns.
    pub flush_interval_ns: i64,
    /// `fdatasync` the file at every flush (power-loss safety).
    pub sync_on_flush: bool,
    /// Start a new file once this many bytes are written.
    pub max_file_bytes: u64,
    /// Start a new file once a file spans this much log time, ns.
    pub max_file_duration_ns: i64,
    /// Also write `/eo/pose` (`foxglove.PoseInFrame`) and `/eo/fix` (`foxglove.LocationFix`).
    pub foxglove: bool,
    /// Key/value pairs written as the `podd.config` metadata record of every file (e.g. the
    /// configuration a replay needs).
    pub metadata: BTreeMap<String, String>,
    /// `log_time − host time`, ns: every message's MCAP `log_time` (and `publish_time`) is its
    /// host `CLOCK_MONOTONIC` time plus this constant, written in every file's
    /// [`CLOCK_METADATA`] record so readers get the host time back exactly
    /// ([`super::reader::RecordedMessage::host_ns`]). [`RecorderConfig::new`] measures
    /// `CLOCK_REALTIME − CLOCK_MONOTONIC` once, so log times are Unix (UTC) ns — viewers'
    /// timelines show the date, and recordings of successive boots do not overlap — while the
    /// times inside a recording stay on the one monotonic clock (a realtime step during the
    /// recording moves nothing). 0 keeps log times on the host clock.
    pub host_to_log_ns: i64,
}

impl RecorderConfig {
    /// Defaults: zstd in the calling thread, 1 MiB chunks, flushed every 0.5 s (no fsync),
    /// 1 GiB / 1 h files, Foxglove channels on.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            prefix: "rec".into(),
            compression: RecordCompression::Zstd,
            compression_threads: 0,
            chunk_size_bytes: 1 << 20,
            flush_interval_ns: 500_000_000,
            sync_on_flush: false,
            max_file_bytes: 1 << 30,
            max_file_duration_ns: 3_600_000_000_000,
            foxglove: true,
            metadata: BTreeMap::new(),
            host_to_log_ns: drivers::clock::sample_offset(5).offset_ns(),
        }
    }
}

/// Name of the metadata record holding [`RecorderConfig::metadata`].
pub const CONFIG_METADATA: &str = "podd.config";
/// Name of the metadata record that says what `log_time` is (keys [`LOG_TIME_KEY`],
/// [`HOST_TO_LOG_KEY`], [`HOST_CLOCK_KEY`]).
pub const CLOCK_METADATA: &str = "podd.clock";
/// `podd.clock` key: the clock of `log_time` (`unix_utc_ns`, or `host_monotonic_ns` when the
/// offset is 0).
pub const LOG_TIME_KEY: &str = "log_time";
/// `podd.clock` key: `log_time − host time`, ns, decimal.
pub const HOST_TO_LOG_KEY: &str = "host_to_log_ns";
/// `podd.clock` key: the host clock every `*_host_ns` field and the decoded host time are on.
pub const HOST_CLOCK_KEY: &str = "host_clock";

/// Name of the metadata record of a file that resumed after a gap (a full disk): keys
/// [`GAP_FROM_KEY`], [`GAP_TO_KEY`], [`GAP_LOST_KEY`].
pub const GAP_METADATA: &str = "podd.gap";
/// `podd.gap` key: host time of the first message lost, ns.
pub const GAP_FROM_KEY: &str = "from_host_ns";
/// `podd.gap` key: host time of the resume, ns.
pub const GAP_TO_KEY: &str = "to_host_ns";
/// `podd.gap` key: messages lost in the gap.
pub const GAP_LOST_KEY: &str = "lost_messages";
/// How often (host time) a suspended recorder tries to resume.
pub const RESUME_RETRY_NS: u64 = 1_000_000_000;
/// Free space a suspended recorder waits for before it resumes: a few chunks (default
/// 1 MiB each) plus a file's schemas and summary, so a resume is not lost at once again.
pub const RESUME_FREE_BYTES: u64 = 16 << 20;

/// Why recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The error.
        source: io::Error,
    },
    /// The mcap writer failed (an I/O error shows its cause: "No space left on device").
    #[error("{path}: mcap: {}", mcap_cause(source))]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The error.
        source: mcap::McapError,
    },
    /// A log time before the epoch of its clock (MCAP times are unsigned).
    #[error("negative log time {0} ns")]
    NegativeTime(i64),
    /// A JSON payload could not be serialised.
    #[error("{topic}: {source}")]
    Json {
        /// Channel.
        topic: &'static str,
        /// The error.
        source: serde_json::Error,
    },
    /// The recorder was already finished.
    #[error("recorder already finished")]
    Finished,
    /// Recording is suspended after a file-system error (see the module doc); the message
    /// was not recorded.
    #[error(
        "recording suspended since host time {since_host_ns} ns ({lost} messages lost): {reason}"
    )]
    Suspended {
        /// Host time of the first lost message, ns.
        since_host_ns: u64,
        /// Messages lost so far in this gap.
        lost: u64,
        /// The error that suspended it.
        reason: String,
    },
}

/// An mcap error's text, with the operating system's reason for an I/O error (the mcap crate's
/// own text for it does not say which).
fn mcap_cause(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => format!("{e}: {io}"),
        e => e.to_string(),
    }
}

impl RecordError {
    /// A file-system failure of the recording (disk full, I/O error) — what suspends it.
    fn is_storage(&self) -> bool {
        matches!(self, RecordError::Io { .. } | RecordError::Mcap { .. })
    }
}

/// A recorder stopped by a file-system error, waiting for space.
#[derive(Debug, Clone)]
struct Suspended {
    since_host_ns: u64,
    last_try_host_ns: u64,
    lost: u64,
    reason: String,
}

/// What a [`Recorder`] is doing (for HEALTH).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RecorderState {
    /// Writing (or waiting for its first message).
    Recording,
    /// Suspended after a file-system error since `since_host_ns`, `lost` messages so far.
    Suspended {
        /// Host time of the first lost message, ns.
        since_host_ns: u64,
        /// Messages lost so far in this gap.
        lost: u64,
        /// The error.
        reason: String,
    },
    /// Finished.
    Finished,
}

/// A `BufWriter<File>` that tracks its position and size without system calls and can
/// `fdatasync` on flush.
struct RecFile {
    inner: BufWriter<File>,
    pos: u64,
    len: u64,
    /// `len`, shared with the recorder (the mcap writer owns the file).
    shared_len: Arc<AtomicU64>,
    sync: bool,
}

impl Write for RecFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        if self.pos > self.len {
            self.len = self.pos;
            self.shared_len.store(self.len, Ordering::Relaxed);
        }
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()?;
        if self.sync {
            self.inner.get_ref().sync_data()?;
        }
        Ok(())
    }
}

impl Seek for RecFile {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        if to == SeekFrom::Current(0) {
            return Ok(self.pos);
        }
        self.pos = self.inner.seek(to)?;
        Ok(self.pos)
    }

    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.pos)
    }
}

const TOPICS: [&str; 19] = [
    ch::POS_RAW,
    ch::GNSS_RAW,
    ch::CAMERA_RAW,
    ch::CAMERA_TX,
    ch::CAN_RAW,
    ch::PPS,
    ch::STROBE,
    ch::POS_DECODED,
    ch::EO,
    ch::EO_POSE,
    ch::EO_FIX,
    ch::TICK,
    ch::LOCATE,
    ch::DETECT,
    ch::TRACK,
    ch::TARGET_FIX,
    ch::KLV,
    ch::HEALTH,
    // Last: unknown topics fall back to it.
    ch::TARGET,
];

struct OpenFile {
    path: PathBuf,
    writer: mcap::Writer<RecFile>,
    channel_ids: [u16; TOPICS.len()],
    first_host_ns: Option<u64>,
    len: Arc<AtomicU64>,
}

/// Counters and measurements of a recorder.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RecorderStats {
    /// Messages written per topic.
    pub messages: BTreeMap<String, u64>,
    /// Chunk flushes (forced chunk ends).
    pub flushes: u64,
    /// Longest log-time span of the messages of one flushed chunk, ns.
    pub max_unflushed_span_ns: u64,
    /// Longest wall time one flush took, ns.
    pub max_flush_wall_ns: u64,
    /// Total wall time spent in flushes, ns.
    pub flush_wall_ns: u64,
    /// Bytes written to finished files (the open file's count is added on finish).
    pub bytes: u64,
    /// Files written, in order.
    pub files: Vec<PathBuf>,
    /// Times recording was suspended by a file-system error.
    pub suspensions: u64,
    /// Times it resumed into a new file.
    pub resumes: u64,
    /// Messages lost while suspended.
    pub lost_messages: u64,
}

/// Writes a podd recording.
pub struct Recorder {
    cfg: RecorderConfig,
    stamp: String,
    next_index: u32,
    file: Option<OpenFile>,
    sequences: [u32; TOPICS.len()],
    unflushed_since: Option<u64>,
    last_host_ns: u64,
    stats: RecorderStats,
    scratch: Vec<u8>,
    finished: bool,
    suspended: Option<Suspended>,
    /// The gap the next file opens after (its [`GAP_METADATA`] record).
    pending_gap: Option<BTreeMap<String, String>>,
}

/// `YYYYmmddTHHMMSS` of a Unix time (UTC, proleptic Gregorian).
pub fn utc_stamp(unix_s: i64) -> String {
    let days = unix_s.div_euclid(86_400);
    let secs = unix_s.rem_euclid(86_400);
    // Days since 1970-01-01 → civil date (era-based computation on 400-year cycles).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}", secs / 3600, secs / 60 % 60, secs % 60)
}

/// `stamp`, or `stamp_NN` with the smallest NN ≥ 1 (two digits at least, so the names sort in
/// order) such that no `PREFIX-STAMP…-N.mcap` of it is in `dir`.
fn free_stamp(dir: &Path, prefix: &str, stamp: &str) -> String {
    let taken: std::collections::HashSet<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter_map(|name| {
            let run = name.strip_suffix(".mcap")?.rsplit_once('-')?.0;
            Some(run.strip_prefix(prefix)?.strip_prefix('-')?.to_string())
        })
        .collect();
    (0u32..)
        .map(|n| if n == 0 { stamp.to_string() } else { format!("{stamp}_{n:02}") })
        .find(|s| !taken.contains(s))
        .unwrap_or_else(|| stamp.to_string())
}

fn unsigned(ns: i64) -> Result<u64, RecordError> {
    u64::try_from(ns).map_err(|_| RecordError::NegativeTime(ns))
}

fn topic_index(topic: &str) -> usize {
    TOPICS.iter().position(|t| *t == topic).unwrap_or(TOPICS.len() - 1)
}

impl Recorder {
    /// A recorder whose file names carry the current UTC time.
    pub fn create(cfg: RecorderConfig) -> Result<Self, RecordError> {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs() as i64);
        Self::create_at(cfg, now)
    }

    /// A recorder whose file names carry the UTC time `unix_s`: `PREFIX-STAMP-N.mcap`, where
    /// STAMP is [`utc_stamp`] and, when a recording of that second is already in the folder
    /// (a reload or a restart within the second), `STAMP_01`, `STAMP_02`, … — names stay
    /// unique and sort in start order.
    pub fn create_at(cfg: RecorderConfig, unix_s: i64) -> Result<Self, RecordError> {
        std::fs::create_dir_all(&cfg.dir)
            .map_err(|source| RecordError::Io { path: cfg.dir.clone(), source })?;
        let stamp = free_stamp(&cfg.dir, &cfg.prefix, &utc_stamp(unix_s));
        Ok(Self {
            cfg,
            stamp,
            next_index: 0,
            file: None,
            sequences: [0; TOPICS.len()],
            unflushed_since: None,
            last_host_ns: 0,
            stats: RecorderStats::default(),
            scratch: Vec::new(),
            finished: false,
            suspended: None,
            pending_gap: None,
        })
    }

    /// Whether it is recording, suspended or finished.
    pub fn state(&self) -> RecorderState {
        match (&self.suspended, self.finished) {
            (_, true) => RecorderState::Finished,
            (Some(s), false) => RecorderState::Suspended {
                since_host_ns: s.since_host_ns,
                lost: s.lost,
                reason: s.reason.clone(),
            },
            (None, false) => RecorderState::Recording,
        }
    }

    /// A storage error at host time `t`: drop the open file as it is (readable up to here; its
    /// writer's drop tries to finish it) and count from now on.
    fn suspend(&mut self, t: u64, e: &RecordError) {
        if let Some(f) = self.file.take() {
            self.stats.bytes += f.writer_len();
            drop(f);
        }
        self.unflushed_since = None;
        self.stats.suspensions += 1;
        self.suspended = Some(Suspended {
            since_host_ns: t,
            last_try_host_ns: t,
            lost: 0,
            reason: e.to_string(),
        });
    }

    /// While suspended: count a lost message at host time `t`, and at most every
    /// [`RESUME_RETRY_NS`] resume if the folder has [`RESUME_FREE_BYTES`] free. `Ok` when
    /// recording (again).
    fn check_suspended(&mut self, t: u64) -> Result<(), RecordError> {
        let Some(s) = self.suspended.as_mut() else { return Ok(()) };
        let lost = |s: &mut Suspended| {
            s.lost += 1;
            RecordError::Suspended {
                since_host_ns: s.since_host_ns,
                lost: s.lost,
                reason: s.reason.clone(),
            }
        };
        if t.saturating_sub(s.last_try_host_ns) < RESUME_RETRY_NS {
            self.stats.lost_messages += 1;
            return Err(lost(s));
        }
        s.last_try_host_ns = t;
        let free = nix::sys::statvfs::statvfs(&self.cfg.dir)
            .map(|v| v.blocks_available().saturating_mul(v.fragment_size()))
            .unwrap_or(0);
        if free < RESUME_FREE_BYTES {
            self.stats.lost_messages += 1;
            return Err(lost(s));
        }
        let gap = BTreeMap::from([
            (GAP_FROM_KEY.to_string(), s.since_host_ns.to_string()),
            (GAP_TO_KEY.to_string(), t.to_string()),
            (GAP_LOST_KEY.to_string(), s.lost.to_string()),
        ]);
        self.pending_gap = Some(gap);
        match self.open() {
            Ok(()) => {
                self.suspended = None;
                self.stats.resumes += 1;
                Ok(())
            }
            Err(e) => {
                self.pending_gap = None;
                let s = self.suspended.as_mut().expect("suspended");
                s.reason = e.to_string();
                self.stats.lost_messages += 1;
                Err(lost(s))
            }
        }
    }

    /// Sets `key` of the `podd.config` metadata record of the files opened from now on (call
    /// it before the first write for it to be in every file).
    pub fn set_metadata(&mut self, key: &str, value: String) {
        self.cfg.metadata.insert(key.to_string(), value);
    }

    /// The path the next file will get.
    fn next_path(&self) -> PathBuf {
        self.cfg.dir.join(format!("{}-{}-{}.mcap", self.cfg.prefix, self.stamp, self.next_index))
    }

    fn open(&mut self) -> Result<(), RecordError> {
        let path = self.next_path();
        self.next_index += 1;
        let io_err = |source| RecordError::Io { path: path.clone(), source };
        let f = File::options().write(true).create_new(true).open(&path).map_err(io_err)?;
        self.stats.files.push(path.clone());
        let len = Arc::new(AtomicU64::new(0));
        let rf = RecFile {
            inner: BufWriter::with_capacity(64 * 1024, f),
            pos: 0,
            len: 0,
            shared_len: len.clone(),
            sync: self.cfg.sync_on_flush,
        };
        let (compression, level) = match self.cfg.compression {
            RecordCompression::Zstd => (Some(Compression::Zstd), 3),
            RecordCompression::Lz4 => (Some(Compression::Lz4), 0),
            RecordCompression::None => (None, 0),
        };
        let m_err = |source| RecordError::Mcap { path: path.clone(), source };
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("podd ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .compression_level(level)
            .compression_threads(self.cfg.compression_threads)
            .chunk_size(Some(self.cfg.chunk_size_bytes))
            .create(rf)
            .map_err(m_err)?;
        let mut channel_ids = [0u16; TOPICS.len()];
        for (i, topic) in TOPICS.iter().enumerate() {
            let (schema_id, encoding) = match *topic {
                ch::POS_RAW | ch::GNSS_RAW | ch::CAMERA_RAW | ch::CAMERA_TX => {
                    (0, ch::SERIAL_CHUNK_ENCODING)
                }
                ch::CAN_RAW => (0, ch::CAN_FRAME_ENCODING),
                ch::KLV => (0, ch::KLV_ENCODING),
                ch::LOCATE => (0, ch::LOCATE_ENCODING),
                t => {
                    let (name, text) = ch::json_schema(t).unwrap_or(("podd.Json", "{}"));
                    (writer.add_schema(name, "jsonschema", text.as_bytes()).map_err(m_err)?, "json")
                }
            };
            channel_ids[i] =
                writer.add_channel(schema_id, topic, encoding, &BTreeMap::new()).map_err(m_err)?;
        }
        writer
            .write_metadata(&Metadata {
                name: CONFIG_METADATA.into(),
                metadata: self.cfg.metadata.clone(),
            })
            .map_err(m_err)?;
        let clock = if self.cfg.host_to_log_ns == 0 { "host_monotonic_ns" } else { "unix_utc_ns" };
        writer
            .write_metadata(&Metadata {
                name: CLOCK_METADATA.into(),
                metadata: BTreeMap::from([
                    (LOG_TIME_KEY.to_string(), clock.to_string()),
                    (HOST_TO_LOG_KEY.to_string(), self.cfg.host_to_log_ns.to_string()),
                    (HOST_CLOCK_KEY.to_string(), "CLOCK_MONOTONIC".to_string()),
                ]),
            })
            .map_err(m_err)?;
        if let Some(gap) = self.pending_gap.take() {
            writer
                .write_metadata(&Metadata { name: GAP_METADATA.into(), metadata: gap })
                .map_err(m_err)?;
            // A resumed file's start reaches the disk now: no space shows here, not later.
            writer.flush().map_err(m_err)?;
        }
        self.file = Some(OpenFile { path, writer, channel_ids, first_host_ns: None, len });
        self.unflushed_since = None;
        Ok(())
    }

    fn close_file(&mut self) -> Result<(), RecordError> {
        if let Some(mut f) = self.file.take() {
            let path = f.path.clone();
            f.writer.finish().map_err(|source| RecordError::Mcap { path: path.clone(), source })?;
            let mut inner = f.writer.into_inner();
            inner.flush().map_err(|source| RecordError::Io { path: path.clone(), source })?;
            inner
                .inner
                .get_ref()
                .sync_all()
                .map_err(|source| RecordError::Io { path: path.clone(), source })?;
            self.stats.bytes += inner.len;
        }
        self.unflushed_since = None;
        Ok(())
    }

    /// Finish the open chunk now (and fsync if configured).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        let Some(f) = self.file.as_mut() else { return Ok(()) };
        let Some(since) = self.unflushed_since.take() else { return Ok(()) };
        let t0 = Instant::now();
        f.writer.flush().map_err(|source| RecordError::Mcap { path: f.path.clone(), source })?;
        let wall = t0.elapsed().as_nanos() as u64;
        let s = &mut self.stats;
        s.flushes += 1;
        s.max_unflushed_span_ns = s.max_unflushed_span_ns.max(self.last_host_ns - since);
        s.max_flush_wall_ns = s.max_flush_wall_ns.max(wall);
        s.flush_wall_ns += wall;
        Ok(())
    }

    /// Timer hook: flush if the open chunk holds data older than the flush interval at host
    /// time `now_host_ns` (call it a few times a second so a quiet input is flushed too). A
    /// file-system error suspends the recorder, as in [`Recorder::write_raw`].
    pub fn tick(&mut self, now_host_ns: i64) -> Result<(), RecordError> {
        if let Some(since) = self.unflushed_since
            && now_host_ns >= 0
            && (now_host_ns as u64).saturating_sub(since) >= self.cfg.flush_interval_ns as u64
            && let Err(e) = self.flush()
        {
            if e.is_storage() {
                self.suspend(now_host_ns as u64, &e);
            }
            return Err(e);
        }
        Ok(())
    }

    /// Write one message on `topic` at host time `host_ns`. A file-system error suspends the
    /// recorder (see the module doc) and is returned; while suspended, messages are counted
    /// lost ([`RecordError::Suspended`]) until it resumes.
    pub fn write_raw(
        &mut self,
        topic: &str,
        host_ns: i64,
        payload: &[u8],
    ) -> Result<(), RecordError> {
        if self.finished {
            return Err(RecordError::Finished);
        }
        let t = unsigned(host_ns)?;
        self.check_suspended(t)?;
        let r = self.write_to_file(topic, host_ns, t, payload);
        if let Err(e) = &r
            && e.is_storage()
        {
            self.suspend(t, e);
        }
        r
    }

    fn write_to_file(
        &mut self,
        topic: &str,
        host_ns: i64,
        t: u64,
        payload: &[u8],
    ) -> Result<(), RecordError> {
        // Rotation and flushing run on host time; the header carries the log time.
        let log_ns = unsigned(host_ns.saturating_add(self.cfg.host_to_log_ns))?;
        // Rotation.
        if let Some(f) = &self.file {
            let span = f.first_host_ns.map_or(0, |t0| t.saturating_sub(t0));
            if f.writer_len() >= self.cfg.max_file_bytes
                || span >= self.cfg.max_file_duration_ns as u64
            {
                self.close_file()?;
            }
        }
        if self.file.is_none() {
            self.open()?;
        }
        // Flush policy: the chunk never spans flush_interval of log time.
        if let Some(since) = self.unflushed_since
            && t.saturating_sub(since) >= self.cfg.flush_interval_ns as u64
        {
            self.flush()?;
        }
        let i = topic_index(topic);
        let Some(f) = self.file.as_mut() else { return Err(RecordError::Finished) };
        let seq = self.sequences[i];
        self.sequences[i] = seq.wrapping_add(1);
        f.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: f.channel_ids[i],
                    sequence: seq,
                    log_time: log_ns,
                    publish_time: log_ns,
                },
                payload,
            )
            .map_err(|source| RecordError::Mcap { path: f.path.clone(), source })?;
        f.first_host_ns.get_or_insert(t);
        self.unflushed_since.get_or_insert(t);
        self.last_host_ns = self.last_host_ns.max(t);
        *self.stats.messages.entry(TOPICS[i].to_string()).or_insert(0) += 1;
        Ok(())
    }

    fn write_json<T: Serialize + ?Sized>(
        &mut self,
        topic: &'static str,
        host_ns: i64,
        value: &T,
    ) -> Result<(), RecordError> {
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        let r = serde_json::to_writer(&mut buf, value)
            .map_err(|source| RecordError::Json { topic, source })
            .and_then(|()| self.write_raw(topic, host_ns, &buf));
        self.scratch = buf;
        r
    }

    /// Record a driver event on its raw channel. `first_byte_host_ns`: the chunk's first-byte
    /// estimate for serial chunks (ignored for others).
    pub fn write_event(&mut self, ev: &Event, first_byte_host_ns: i64) -> Result<(), RecordError> {
        let mut buf = std::mem::take(&mut self.scratch);
        let r = match &ev.kind {
            EventKind::PosBytes(b) => {
                ch::encode_serial_chunk(first_byte_host_ns, b, &mut buf);
                self.write_raw(ch::POS_RAW, ev.host_ns.ns(), &buf)
            }
            EventKind::GnssBytes(b) => {
                ch::encode_serial_chunk(first_byte_host_ns, b, &mut buf);
                self.write_raw(ch::GNSS_RAW, ev.host_ns.ns(), &buf)
            }
            EventKind::CameraBytes(b) => {
                ch::encode_serial_chunk(first_byte_host_ns, b, &mut buf);
                self.write_raw(ch::CAMERA_RAW, ev.host_ns.ns(), &buf)
            }
            // The chunk's stamp is when the write was issued, the message's log time when it
            // returned (older recordings: both the issue stamp).
            EventKind::CameraWrite { bytes, written_host_ns } => {
                ch::encode_serial_chunk(ev.host_ns.ns(), bytes, &mut buf);
                self.write_raw(ch::CAMERA_TX, *written_host_ns, &buf)
            }
            EventKind::Can(f) => {
                self.write_raw(ch::CAN_RAW, ev.host_ns.ns(), &ch::encode_can_frame(f))
            }
            EventKind::Pps => {
                self.scratch = buf;
                return self.write_json(
                    ch::PPS,
                    ev.host_ns.ns(),
                    &PpsEdge { edge_host_ns: ev.host_ns.ns() },
                );
            }
            EventKind::Strobe => {
                self.scratch = buf;
                let edge = PpsEdge { edge_host_ns: ev.host_ns.ns() };
                return self.write_json(ch::STROBE, ev.host_ns.ns(), &edge);
            }
        };
        self.scratch = buf;
        r
    }

    /// Record a decoded NovAtel log.
    pub fn write_decoded(&mut self, host_ns: i64, log: &DecodedLog) -> Result<(), RecordError> {
        self.write_json(ch::POS_DECODED, host_ns, log)
    }

    /// Record an EO on `/eo` and, if configured, `/eo/pose` and `/eo/fix`. `leap_seconds`
    /// (GPS − UTC, from a device or the configuration) puts the Foxglove timestamps on Unix
    /// time; until one has said, the built-in table of past leap seconds labels them
    /// ([`tabulated_leap_seconds`]) so the first exposures of a session are on the viewer's
    /// timeline too (`/eo` itself carries GPS time and needs no leap second).
    pub fn write_eo(
        &mut self,
        host_ns: i64,
        eo: &ExposureEo,
        leap_seconds: Option<i32>,
    ) -> Result<(), RecordError> {
        self.write_json(ch::EO, host_ns, eo)?;
        if self.cfg.foxglove {
            let leap =
                leap_seconds.unwrap_or_else(|| tabulated_leap_seconds(eo.exposure.mid_gps_ns.ns()));
            let stamp = foxglove::Time::from_gps_ns(eo.exposure.mid_gps_ns.ns(), leap);
            self.write_json(ch::EO_POSE, host_ns, &foxglove::PoseInFrame::from_eo(stamp, eo))?;
            self.write_json(ch::EO_FIX, host_ns, &foxglove::LocationFix::from_eo(stamp, eo))?;
        }
        Ok(())
    }

    /// Record a HEALTH report (the JSON object the socket sends) on `/health`.
    pub fn write_health<T: Serialize + ?Sized>(
        &mut self,
        host_ns: i64,
        health: &T,
    ) -> Result<(), RecordError> {
        self.write_json(ch::HEALTH, host_ns, health)
    }

    /// Record an exposure's ST 0601 packet on `/klv` at the host time of its `/eo`.
    pub fn write_klv(&mut self, host_ns: i64, packet: &[u8]) -> Result<(), RecordError> {
        self.write_raw(ch::KLV, host_ns, packet)
    }

    /// Record a located target on `/target` and, if Foxglove channels are on, `/target/fix`
    /// (stamped with the frame's mid-exposure time; `leap_seconds` as for [`Self::write_eo`]):
    /// the form recordings made before the compact `/locate` carry for each answered
    /// `?LOCATE`. The daemon no longer writes it (its TARGETs are derived from `/locate`); a
    /// tool that locates targets of its own may.
    pub fn write_target(
        &mut self,
        host_ns: i64,
        target: &Target,
        leap_seconds: Option<i32>,
    ) -> Result<(), RecordError> {
        self.write_json(ch::TARGET, host_ns, target)?;
        if self.cfg.foxglove {
            let leap = leap_seconds.unwrap_or_else(|| tabulated_leap_seconds(target.gps_ns));
            let stamp = foxglove::Time::from_gps_ns(target.gps_ns, leap);
            self.write_json(
                ch::TARGET_FIX,
                host_ns,
                &foxglove::LocationFix::from_target(stamp, target),
            )?;
        }
        Ok(())
    }

    /// Record an engine tick (`/tick`): the live loop's timer let the engine finalise
    /// exposures whose data did not come; replay re-applies it at the same place.
    pub fn write_tick(&mut self, now_host_ns: i64) -> Result<(), RecordError> {
        self.write_json(ch::TICK, now_host_ns, &ch::Tick { now_host_ns })
    }

    /// Record a `?LOCATE` request (`/locate`, a `podd.locate.v2` record) at the host time it
    /// was answered. Its TARGET is not recorded: replay and the exports derive it
    /// ([`super::replay::recorded_targets`]).
    pub fn write_locate(
        &mut self,
        host_ns: i64,
        request: &LocateRecord,
    ) -> Result<(), RecordError> {
        self.write_raw(ch::LOCATE, host_ns, &ch::encode_locate(request))
    }

    /// Record a detection taken for the tracker (`/detect`) at the host time it was taken.
    pub fn write_detect<T: Serialize + ?Sized>(
        &mut self,
        host_ns: i64,
        record: &T,
    ) -> Result<(), RecordError> {
        self.write_json(ch::DETECT, host_ns, record)
    }

    /// Record a track report (`/track`).
    pub fn write_track<T: Serialize + ?Sized>(
        &mut self,
        host_ns: i64,
        report: &T,
    ) -> Result<(), RecordError> {
        self.write_json(ch::TRACK, host_ns, report)
    }

    /// Counters so far.
    pub fn stats(&self) -> &RecorderStats {
        &self.stats
    }

    /// The file being written, if any.
    pub fn current_path(&self) -> Option<&Path> {
        self.file.as_ref().map(|f| f.path.as_path())
    }

    /// Finish the open file (summary, footer, fsync) and return the counters. Later writes fail
    /// with [`RecordError::Finished`].
    pub fn finish(&mut self) -> Result<RecorderStats, RecordError> {
        if !self.finished {
            self.finished = true;
            self.close_file()?;
        }
        Ok(self.stats.clone())
    }
}

impl OpenFile {
    fn writer_len(&self) -> u64 {
        self.len.load(Ordering::Relaxed)
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recorder_can_move_to_a_writer_thread() {
        fn send<T: Send>() {}
        send::<Recorder>();
        send::<crate::record::live::RecordingPipeline>();
    }

    #[test]
    fn utc_stamps_of_known_instants() {
        assert_eq!(utc_stamp(0), "19700101T000000");
        // 2000-02-29 (leap day of a /400 year): 10957 + 59 days.
        assert_eq!(utc_stamp(951_782_400 + 3_723), "20000229T010203");
        assert_eq!(utc_stamp(1_767_484_800 - 1), "20260103T235959");
        assert_eq!(utc_stamp(-1), "19691231T235959");
    }

    #[test]
    fn rotates_by_duration_and_flushes_on_tick() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = RecorderConfig::new(dir.path());
        cfg.max_file_duration_ns = 2_000_000_000;
        let mut r = Recorder::create_at(cfg, 1_767_484_800).unwrap();
        for i in 0..50i64 {
            r.write_raw(ch::PPS, 1_000_000_000 + i * 100_000_000, b"{\"edge_host_ns\":0}").unwrap();
        }
        // 5 s of log time in 2 s files → 3 files.
        let names: Vec<String> = r
            .stats()
            .files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "rec-20260104T000000-0.mcap",
                "rec-20260104T000000-1.mcap",
                "rec-20260104T000000-2.mcap"
            ]
        );
        let before = r.stats().flushes;
        // The open chunk starts at 5.5 s (flushed at 5.0 and 5.5; interval 0.5 s).
        r.tick(5_900_000_000).unwrap();
        assert_eq!(r.stats().flushes, before);
        r.tick(6_000_000_000).unwrap();
        assert_eq!(r.stats().flushes, before + 1);
        r.tick(9_000_000_000).unwrap(); // nothing pending
        assert_eq!(r.stats().flushes, before + 1);
        let s = r.finish().unwrap();
        assert_eq!(s.messages[ch::PPS], 50);
        assert!(matches!(r.write_raw(ch::PPS, 1, b"{}"), Err(RecordError::Finished)));
        assert!(matches!(
            Recorder::create_at(RecorderConfig::new(dir.path()), 0).unwrap().write_raw(
                ch::PPS,
                -1,
                b""
            ),
            Err(RecordError::NegativeTime(-1))
        ));
    }
}

//! Reading podd recordings back, including files cut off by a crash (no summary, no footer,
//! maybe a half-written chunk at the end).
//!
//! Files are read linearly with [`mcap::MessageStream`] (chunks in file order, so messages come
//! back in the order they were written). At the first damaged record the reader stops and
//! reports it in [`FileRead::truncated`]: everything before it — every finished chunk — is
//! returned. Chunk CRCs are verified, so a damaged chunk ends the read rather than yielding
//! altered payloads.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::writer::{CLOCK_METADATA, CONFIG_METADATA, GAP_METADATA, HOST_TO_LOG_KEY};

/// MCAP magic (starts and ends a finished file).
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedMessage {
    /// Channel topic.
    pub topic: String,
    /// MCAP log time, ns: Unix (UTC) ns in recordings with a `podd.clock` record (see
    /// [`super::channels`]), else the host time.
    pub log_time_ns: u64,
    /// Host `CLOCK_MONOTONIC` time of the event the message came from, ns: `log_time_ns` less
    /// the file's `host_to_log_ns`.
    pub host_ns: i64,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// Payload.
    pub data: Vec<u8>,
}

/// What was read from one file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FileRead {
    /// Messages in file order.
    pub messages: Vec<RecordedMessage>,
    /// Why reading stopped early (damaged or cut-off end), if it did.
    pub truncated: Option<String>,
    /// The `podd.config` metadata record, if read.
    pub config: Option<BTreeMap<String, String>>,
    /// `log_time − host time` from the `podd.clock` record, ns (0 without one).
    pub host_to_log_ns: i64,
    /// The `podd.gap` record: the file resumed the recording after a gap (a full disk).
    pub gap: Option<BTreeMap<String, String>>,
}

/// Why a recording could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Not an MCAP file (bad magic or header).
    #[error("{path}: not an MCAP file: {source}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// The error.
        source: mcap::McapError,
    },
}

/// Read one file's messages (tolerating a cut-off end).
pub fn read_file(path: &Path) -> Result<FileRead, ReadError> {
    let buf =
        std::fs::read(path).map_err(|source| ReadError::Io { path: path.to_path_buf(), source })?;
    read_bytes(&buf).map_err(|source| ReadError::NotMcap { path: path.to_path_buf(), source })
}

/// Read messages from an in-memory file (tolerating a cut-off end).
///
/// Driven through mcap's sans-IO linear reader with chunk CRCs checked *before* a chunk's
/// records are released, so a damaged chunk yields nothing of itself.
pub fn read_bytes(buf: &[u8]) -> Result<FileRead, mcap::McapError> {
    use mcap::records::Record;
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

    let mut out = FileRead::default();
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default().with_skip_end_magic(true).with_prevalidate_chunk_crcs(true),
    );
    let mut rest = buf;
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut footer = false;
    let mut first = true;
    while let Some(event) = reader.next_event() {
        let record = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                continue;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => mcap::parse_record(opcode, data),
            Err(e) => Err(e),
        };
        match record {
            Ok(Record::Channel(c)) => {
                topics.insert(c.id, c.topic);
            }
            Ok(Record::Message { header, data }) => out.messages.push(RecordedMessage {
                topic: topics.get(&header.channel_id).cloned().unwrap_or_default(),
                log_time_ns: header.log_time,
                host_ns: (header.log_time as i64).wrapping_sub(out.host_to_log_ns),
                sequence: header.sequence,
                data: data.into_owned(),
            }),
            Ok(Record::Metadata(m)) if m.name == CONFIG_METADATA => {
                out.config.get_or_insert(m.metadata);
            }
            Ok(Record::Metadata(m)) if m.name == GAP_METADATA => {
                out.gap.get_or_insert(m.metadata);
            }
            // Written before any message of the file (see the writer).
            Ok(Record::Metadata(m)) if m.name == CLOCK_METADATA => {
                out.host_to_log_ns =
                    m.metadata.get(HOST_TO_LOG_KEY).and_then(|v| v.parse().ok()).unwrap_or(0);
            }
            Ok(Record::Footer(_)) => footer = true,
            Ok(_) => {}
            Err(e) if first => return Err(e),
            Err(e) => {
                out.truncated = Some(e.to_string());
                break;
            }
        }
        first = false;
    }
    // A finished file ends with a footer record and the closing magic.
    let finished = footer && buf.len() > 2 * MAGIC.len() && buf.ends_with(MAGIC);
    if !finished && out.truncated.is_none() {
        out.truncated = Some("no footer: the file was not finished".into());
    }
    Ok(out)
}

/// The files of a recording: `path` itself if it is a file, else every `*.mcap` in the folder,
/// in name order (the recorder's names sort by start time, then file number — but note that
/// number 10 sorts before 2 by name, so files are ordered by their trailing number).
pub fn recording_files(path: &Path) -> Result<Vec<PathBuf>, ReadError> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let io = |source| ReadError::Io { path: path.to_path_buf(), source };
    let mut files = Vec::new();
    for e in std::fs::read_dir(path).map_err(io)? {
        let p = e.map_err(io)?.path();
        if p.extension().is_some_and(|x| x == "mcap") {
            files.push(p);
        }
    }
    files.sort_by_key(|p| {
        let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let (head, n) = match stem.rsplit_once('-') {
            Some((h, n)) => (h.to_string(), n.parse::<u64>().unwrap_or(u64::MAX)),
            None => (stem.clone(), u64::MAX),
        };
        (head, n, stem)
    });
    Ok(files)
}

/// Message counts per topic.
pub fn count_by_topic(messages: &[RecordedMessage]) -> BTreeMap<String, u64> {
    let mut c = BTreeMap::new();
    for m in messages {
        *c.entry(m.topic.clone()).or_insert(0) += 1;
    }
    c
}

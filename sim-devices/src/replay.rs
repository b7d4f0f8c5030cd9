//! `podsim replay`: play a recorded byte stream over a pty in real time — a real capture (a
//! NovAtel `.gps`, an NMEA log) paced at a baud rate, or a `podsim emit` stream at its recorded
//! last-byte times (`pos.times.csv` / `gnss.times.csv`).

use std::path::Path;

use crate::error::SimError;
use crate::pty_link::PtyLink;
use drivers::clock::monotonic_ns;

/// One chunk to write: `bytes[offset..offset + len]` when the clock reaches `at_ns` (relative).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chunk {
    /// Offset into the stream.
    pub offset: usize,
    /// Length.
    pub len: usize,
    /// When its last byte is due, ns after the start.
    pub at_ns: i64,
}

/// Chunks of `chunk_len` bytes, each due when its last byte has left a UART at `baud` (8N1).
pub fn paced(total_len: usize, baud: u32, chunk_len: usize) -> Vec<Chunk> {
    let chunk_len = chunk_len.max(1);
    (0..total_len)
        .step_by(chunk_len)
        .map(|offset| {
            let len = chunk_len.min(total_len - offset);
            let end = (offset + len) as u64;
            Chunk {
                offset,
                len,
                at_ns: (end * 10 * 1_000_000_000).div_ceil(u64::from(baud.max(1))) as i64,
            }
        })
        .collect()
}

/// Chunks from a `*.times.csv` of `podsim emit` (`byte_offset`, `byte_len`, `last_byte_host_ns`),
/// times relative to the first frame's last byte.
pub fn from_times_csv(path: &Path) -> Result<Vec<Chunk>, SimError> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |column: &'static str| {
        header
            .iter()
            .position(|c| *c == column)
            .ok_or_else(|| SimError::ReplayColumn { path: path.to_path_buf(), column })
    };
    let (co, cl, ct) = (col("byte_offset")?, col("byte_len")?, col("last_byte_host_ns")?);
    let mut out = Vec::new();
    let mut t0 = None;
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let get = |c: usize| -> Result<i64, SimError> {
            f.get(c).and_then(|v| v.parse().ok()).ok_or_else(|| SimError::Replay {
                path: path.to_path_buf(),
                line: i + 2,
                field: c,
            })
        };
        let t = get(ct)?;
        let t0 = *t0.get_or_insert(t);
        out.push(Chunk { offset: get(co)? as usize, len: get(cl)? as usize, at_ns: t - t0 });
    }
    Ok(out)
}

/// Write `bytes` to `link` chunk by chunk at the chunks' times (from now). Returns how late the
/// latest write was, ns.
pub fn play(
    bytes: &[u8],
    chunks: &[Chunk],
    link: &mut PtyLink,
    stop: &dyn Fn() -> bool,
) -> Result<i64, SimError> {
    let t0 = monotonic_ns();
    let mut max_late = 0;
    for c in chunks {
        if stop() {
            break;
        }
        let due = t0 + c.at_ns;
        loop {
            let now = monotonic_ns();
            if now >= due {
                break;
            }
            std::thread::sleep(std::time::Duration::from_nanos((due - now).min(20_000_000) as u64));
        }
        max_late = max_late.max(monotonic_ns() - due);
        let end = (c.offset + c.len).min(bytes.len());
        if c.offset > end {
            return Err(SimError::ChunkBeyondStream { offset: c.offset, len: bytes.len() });
        }
        link.write(&bytes[c.offset..end]);
    }
    Ok(max_late)
}

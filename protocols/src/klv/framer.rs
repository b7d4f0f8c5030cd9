//! Streaming, sans-IO framer for KLV packets in a byte stream (a file, a UDP payload, the data
//! of an MPEG-TS metadata stream).
//!
//! The framer looks for the 4-byte SMPTE prefix `06 0E 2B 34`, then for one of the configured
//! 16-byte Universal Labels, a BER length no greater than the limit, and (for local-set keys)
//! a value whose items tile it exactly. A candidate that fails any of these skips **one** byte
//! and the scan goes on, so garbage, damaged packets and false prefixes cost at most themselves.
//! A candidate whose value has not fully arrived is waited for; [`Framer::finish`] at the end of
//! the input gives up on it and scans on. Skipped bytes are counted in [`Stats`].
//!
//! The framer does not check checksums: a framed packet whose checksum fails is handed out as it
//! is, and its decoder ([`super::st0601::decode`], [`super::st0903::decode`]) reports it.

use super::packet::UniversalLabel;
use super::{ber, set};

const PREFIX: [u8; 4] = [0x06, 0x0E, 0x2B, 0x34];

/// Longest value the framer accepts by default (bytes).
pub const DEFAULT_MAX_VALUE_LEN: usize = 65_535;

/// A key the framer looks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeySpec {
    /// The Universal Label.
    pub key: UniversalLabel,
    /// The value is a local set (BER-OID tag, BER length items): checked to tile the value.
    pub local_set: bool,
}

/// A packet found in the stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// The packet's Universal Label.
    pub key: UniversalLabel,
    /// The whole packet: key, BER length and value.
    pub bytes: Vec<u8>,
}

/// Counters of what the framer has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Packets handed out.
    pub packets: u64,
    /// Bytes skipped as not belonging to any packet.
    pub skipped_bytes: u64,
    /// Candidates (a known key) rejected for a bad length or a value that is not a local set.
    pub rejected_candidates: u64,
}

/// The streaming framer: [`feed`](Framer::feed) bytes, [`poll`](Framer::poll) packets.
#[derive(Debug, Clone)]
pub struct Framer {
    keys: Vec<KeySpec>,
    max_value_len: usize,
    buf: Vec<u8>,
    pos: usize,
    eof: bool,
    stats: Stats,
}

impl Default for Framer {
    /// A framer for the ST 0601 UAS Datalink LS, ST 0903 VMTI LS, ST 0102 Security LS and
    /// ST 1107 Metric Geopositioning LS keys.
    fn default() -> Self {
        Self::new(
            vec![
                KeySpec { key: super::st0601::KEY, local_set: true },
                KeySpec { key: super::st0903::KEY, local_set: true },
                KeySpec { key: super::st0102::KEY, local_set: true },
                KeySpec { key: super::st1107::KEY, local_set: true },
            ],
            DEFAULT_MAX_VALUE_LEN,
        )
    }
}

impl Framer {
    /// A framer for `keys`, accepting values of at most `max_value_len` bytes.
    pub fn new(keys: Vec<KeySpec>, max_value_len: usize) -> Self {
        Self { keys, max_value_len, buf: Vec::new(), pos: 0, eof: false, stats: Stats::default() }
    }

    /// Appends bytes that arrived.
    pub fn feed(&mut self, bytes: &[u8]) {
        if self.pos > 0 && self.pos >= self.buf.len() / 2 {
            self.buf.drain(..self.pos);
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Marks the end of the input: a candidate still incomplete is given up and the rest scanned.
    pub fn finish(&mut self) {
        self.eof = true;
    }

    /// What the framer has counted so far.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    fn skip(&mut self, n: usize) {
        self.pos += n;
        self.stats.skipped_bytes += n as u64;
    }

    /// The next packet, or `None` when more bytes are needed.
    pub fn poll(&mut self) -> Option<Packet> {
        loop {
            let rest = &self.buf[self.pos..];
            let Some(at) = memchr::memmem::find(rest, &PREFIX) else {
                // Keep a tail that may be the start of a prefix, unless the input has ended.
                let keep = if self.eof { 0 } else { rest.len().min(PREFIX.len() - 1) };
                let n = rest.len() - keep;
                self.skip(n);
                return None;
            };
            self.skip(at);
            match self.candidate() {
                Candidate::Packet(len) => {
                    let bytes = self.buf[self.pos..self.pos + len].to_vec();
                    self.pos += len;
                    self.stats.packets += 1;
                    let key = bytes[..16].try_into().unwrap_or([0; 16]);
                    return Some(Packet { key, bytes });
                }
                Candidate::Incomplete if !self.eof => return None,
                Candidate::Incomplete | Candidate::NotAKey => self.skip(1),
                Candidate::Rejected => {
                    self.stats.rejected_candidates += 1;
                    self.skip(1);
                }
            }
        }
    }

    fn candidate(&self) -> Candidate {
        let rest = &self.buf[self.pos..];
        let Some(key) = rest.get(..16) else {
            let known = self.keys.iter().any(|k| k.key.starts_with(rest));
            return if known { Candidate::Incomplete } else { Candidate::NotAKey };
        };
        let Some(spec) = self.keys.iter().find(|k| k.key == key) else {
            return Candidate::NotAKey;
        };
        let (len, n) = match ber::read_length(&rest[16..]) {
            Ok(v) => v,
            Err(super::error::Error::Truncated { .. }) => return Candidate::Incomplete,
            Err(_) => return Candidate::Rejected,
        };
        if len > self.max_value_len {
            return Candidate::Rejected;
        }
        let total = 16 + n + len;
        let Some(value) = rest.get(16 + n..total) else {
            return Candidate::Incomplete;
        };
        if spec.local_set && set::Reader::new(value).any(|r| r.is_err()) {
            return Candidate::Rejected;
        }
        Candidate::Packet(total)
    }
}

enum Candidate {
    Packet(usize),
    Incomplete,
    NotAKey,
    Rejected,
}

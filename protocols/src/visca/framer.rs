//! The streaming VISCA framer for a serial line: bytes in, decoded packets out.
//!
//! `FF` is the only synchronisation VISCA has: it ends every packet and appears nowhere else,
//! while parameter bytes may take any other value (a preset number `pp` can be `81`). So the
//! framer works in packets between terminators:
//!
//! ```text
//!            byte is a header (81–88, 90–F0)             byte ≠ FF, fewer than 16 bytes
//!   ┌──────┐ ─────────────────────────────────▶ ┌────────┐ ◀──────┐
//!   │ Hunt │                                    │ Packet │ ───────┘
//!   └──────┘ ◀───────────────────────────────── └────────┘
//!     ▲  │    FF: decode the bytes collected           │ 16 bytes and no FF: reject
//!     └──┘ any other byte: junk                        ▼ as TooLong, drop up to the next
//!                                                        header byte after the first
//! ```
//!
//! * **Hunt**: bytes that cannot start a packet are skipped and counted as junk.
//! * **Packet**: bytes are collected until `FF`. Then the packet is decoded from its start; if
//!   that fails, from each later header byte in it, and the first start that decodes wins (the
//!   bytes before it are junk). A damaged or truncated packet therefore costs only itself: the
//!   next one starts at a header byte and is found. If no start decodes, the whole packet is
//!   reported as [`Event::Rejected`] with the reason its first start gave.
//! * **TooLong**: 16 bytes without `FF` cannot be one packet (VISCA's limit), so the framer
//!   rejects them and resumes at the next header byte within them (or in Hunt, if none).
//!
//! A packet that decodes from its first byte is always taken as it is, even if a later byte
//! would also start a valid packet: in an undamaged stream every packet starts right after the
//! previous `FF`.

use super::error::DecodeError;
use super::message::{MAX_PACKET_LEN, Message, TERMINATOR, decode, header_kind};
use serde::Serialize;

/// Running counts since the framer was created.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct FramerStats {
    /// Packets that decoded.
    pub packets_ok: u64,
    /// Terminated packets that did not decode from any start.
    pub decode_errors: u64,
    /// Runs of 16 bytes without a terminator.
    pub too_long: u64,
    /// Bytes outside any decoded packet (rejected packets included).
    pub bytes_skipped: u64,
}

/// Why bytes were rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, thiserror::Error)]
pub enum Rejection {
    /// A terminated packet that does not decode.
    #[error("{0}")]
    Decode(#[from] DecodeError),
    /// 16 bytes without a terminator.
    #[error("16 bytes without a terminator")]
    TooLong,
}

/// What [`Framer::poll`] produces.
#[derive(Debug, Clone, PartialEq)]
pub enum Event<'a> {
    /// A packet that decoded.
    Packet {
        /// Its bytes, header through `FF`.
        raw: &'a [u8],
        /// The message.
        message: Message,
    },
    /// Bytes dropped.
    Rejected {
        /// The bytes (a terminated packet, or the 16 bytes without terminator).
        raw: &'a [u8],
        /// Why.
        reason: Rejection,
    },
}

/// The sans-IO VISCA framer. Feed it bytes as they arrive; poll it until it returns `None`.
///
/// ```
/// use protocols::visca::{Event, Framer, Inquiry, Message, Reply, ReplyBody};
/// let mut f = Framer::new();
/// f.feed(&[0x13, 0x90, 0x50, 0x01, 0x02, 0x03, 0x04, 0xFF, 0x90, 0x41, 0xFF]);
/// match f.poll() {
///     Some(Event::Packet { message: Message::Reply(r), .. }) => {
///         assert_eq!(r.answer(Inquiry::ZoomPosition).unwrap(),
///                    protocols::visca::Answer::ZoomPosition(0x1234));
///     }
///     other => panic!("{other:?}"),
/// }
/// assert!(matches!(f.poll(), Some(Event::Packet { message: Message::Reply(Reply {
///     body: ReplyBody::Ack(_), .. }), .. })));
/// assert_eq!(f.poll(), None);
/// assert_eq!(f.stats().bytes_skipped, 1);
/// ```
#[derive(Debug, Clone, Default)]
pub struct Framer {
    input: Vec<u8>,
    pos: usize,
    buf: [u8; MAX_PACKET_LEN],
    len: usize,
    /// Start of the emitted packet in `buf` and its length, valid until the next poll.
    out: (usize, usize),
    stats: FramerStats,
}

impl Framer {
    /// A framer in the Hunt state.
    pub fn new() -> Framer {
        Framer::default()
    }

    /// Running counts.
    pub fn stats(&self) -> FramerStats {
        self.stats
    }

    /// Bytes held in a packet not yet terminated.
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Appends received bytes.
    pub fn feed(&mut self, bytes: &[u8]) {
        if self.pos == self.input.len() {
            self.input.clear();
            self.pos = 0;
        } else if self.pos > 4096 {
            self.input.drain(..self.pos);
            self.pos = 0;
        }
        self.input.extend_from_slice(bytes);
    }

    /// The next packet or rejection, `None` when every byte fed so far is consumed (a partial
    /// packet stays buffered).
    pub fn poll(&mut self) -> Option<Event<'_>> {
        if self.out.1 != 0 {
            // The previous event's bytes were read; drop them.
            self.buf.copy_within(self.out.0 + self.out.1..self.len, 0);
            self.len -= self.out.0 + self.out.1;
            self.out = (0, 0);
        }
        while self.pos < self.input.len() {
            let b = self.input[self.pos];
            self.pos += 1;
            if self.len == 0 {
                if b != TERMINATOR && header_kind(b).is_some() {
                    self.buf[0] = b;
                    self.len = 1;
                } else {
                    self.stats.bytes_skipped += 1;
                }
                continue;
            }
            self.buf[self.len] = b;
            self.len += 1;
            if b == TERMINATOR {
                return Some(self.terminated());
            }
            if self.len == MAX_PACKET_LEN {
                return Some(self.too_long());
            }
        }
        None
    }

    fn terminated(&mut self) -> Event<'_> {
        let n = self.len;
        let first = decode(&self.buf[..n]);
        let mut found = first.map(|m| (0, m));
        if found.is_err() {
            for s in 1..n - 1 {
                if header_kind(self.buf[s]).is_some()
                    && let Ok(m) = decode(&self.buf[s..n])
                {
                    found = Ok((s, m));
                    break;
                }
            }
        }
        match found {
            Ok((s, message)) => {
                self.stats.packets_ok += 1;
                self.stats.bytes_skipped += s as u64;
                self.out = (s, n - s);
                // Bytes before `s` are junk; the event borrows `s..n`, dropped on next poll.
                Event::Packet { raw: &self.buf[s..n], message }
            }
            Err(e) => {
                self.stats.decode_errors += 1;
                self.stats.bytes_skipped += n as u64;
                self.out = (0, n);
                Event::Rejected { raw: &self.buf[..n], reason: Rejection::Decode(e) }
            }
        }
    }

    fn too_long(&mut self) -> Event<'_> {
        self.stats.too_long += 1;
        let n = self.len;
        // Resume at the next header byte after the first; everything before it is dropped.
        let keep = (1..n).find(|&i| header_kind(self.buf[i]).is_some()).unwrap_or(n);
        self.stats.bytes_skipped += keep as u64;
        // Report the 16 bytes; on the next poll only `..keep` is dropped.
        self.out = (0, keep);
        Event::Rejected { raw: &self.buf[..n], reason: Rejection::TooLong }
    }
}

//! Whole KLV packets: the key and length around a value, and the ST 0601 / ST 0903 checksum.

use super::error::Error;
use super::{ber, set};

/// A 16-byte SMPTE Universal Label (the key of a KLV packet).
pub type UniversalLabel = [u8; 16];

/// Whether a packet's checksum (tag 1) matched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChecksumVerdict {
    /// The stored checksum equals the one computed over the packet.
    Valid,
    /// The stored checksum differs from the one computed.
    Mismatch {
        /// The checksum in the packet.
        stored: u16,
        /// The checksum computed over the packet's bytes.
        computed: u16,
    },
    /// The packet has no checksum item (ST 0601 and ST 0903 make it mandatory).
    Missing,
}

impl ChecksumVerdict {
    /// `true` only for [`ChecksumVerdict::Valid`].
    pub fn is_valid(&self) -> bool {
        matches!(self, Self::Valid)
    }
}

/// A decoded packet and the verdict on its checksum: a packet whose checksum fails is still
/// decoded (so it can be shown and logged), and the verdict says it is bad.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded<T> {
    /// The decoded set.
    pub set: T,
    /// The checksum verdict.
    pub checksum: ChecksumVerdict,
}

/// The ST 0601 / ST 0903 checksum: the 16-bit running sum of the bytes taken as big-endian
/// 16-bit words (byte `i` shifted left by 8 when `i` is even), modulo 2^16. It is computed over
/// the packet from the first byte of the key through the checksum item's length byte.
pub fn checksum16(bytes: &[u8]) -> u16 {
    let mut sum: u16 = 0;
    let mut words = bytes.chunks_exact(2);
    for w in &mut words {
        sum = sum.wrapping_add(u16::from_be_bytes([w[0], w[1]]));
    }
    if let [last] = words.remainder() {
        sum = sum.wrapping_add(u16::from(*last) << 8);
    }
    sum
}

/// Splits one whole KLV packet `key | BER length | value` into its key and value. The packet
/// must be exactly one KLV triplet (no trailing bytes).
pub fn split_packet(packet: &[u8]) -> Result<(UniversalLabel, &[u8]), Error> {
    let key: UniversalLabel = packet
        .get(..16)
        .and_then(|k| k.try_into().ok())
        .ok_or(Error::Truncated { what: "universal label", need: 16, have: packet.len() })?;
    let (len, n) = ber::read_length(&packet[16..])?;
    let start = 16 + n;
    let rest = packet.len() - start;
    if len > rest {
        return Err(Error::Truncated { what: "packet value", need: len, have: rest });
    }
    if len < rest {
        return Err(Error::TrailingBytes(rest - len));
    }
    Ok((key, &packet[start..]))
}

/// Decodes a local set whose last item is the checksum (tag 1): checks the key, walks the items
/// and hands each one but the checksum to `item`, then returns the checksum verdict.
pub(crate) fn decode_checksummed(
    packet: &[u8],
    key: &UniversalLabel,
    name: &'static str,
    item: impl FnMut(u64, &[u8]) -> Result<(), Error>,
) -> Result<ChecksumVerdict, Error> {
    decode_with_checksum(packet, key, name, 1, checksum16, &[], item)
}

/// [`decode_checksummed`] with the checksum's tag and algorithm given (ST 1107: tag 45, CRC-16),
/// and the tags that may occur more than once.
pub(crate) fn decode_with_checksum(
    packet: &[u8],
    key: &UniversalLabel,
    name: &'static str,
    checksum_tag: u64,
    algorithm: fn(&[u8]) -> u16,
    repeatable: &[u64],
    mut item: impl FnMut(u64, &[u8]) -> Result<(), Error>,
) -> Result<ChecksumVerdict, Error> {
    let (found, value) = split_packet(packet)?;
    if &found != key {
        return Err(Error::WrongKey { expected: name, found });
    }
    let value_start = packet.len() - value.len();
    let mut verdict = ChecksumVerdict::Missing;
    let mut seen = set::SeenTags::default();
    let mut reader = set::Reader::new(value);
    while let Some(it) = reader.next_item()? {
        if !repeatable.contains(&it.tag) {
            seen.insert(it.tag)?;
        }
        if matches!(verdict, ChecksumVerdict::Valid | ChecksumVerdict::Mismatch { .. }) {
            return Err(Error::ChecksumNotLast);
        }
        if it.tag == checksum_tag {
            let stored: [u8; 2] = it.value.try_into().map_err(|_| Error::BadLength {
                tag: checksum_tag,
                len: it.value.len(),
                allowed: "2",
            })?;
            let stored = u16::from_be_bytes(stored);
            let end_of_len = value_start + reader.offset() - 2;
            let computed = algorithm(&packet[..end_of_len]);
            verdict = if stored == computed {
                ChecksumVerdict::Valid
            } else {
                ChecksumVerdict::Mismatch { stored, computed }
            };
        } else {
            item(it.tag, it.value)?;
        }
    }
    Ok(verdict)
}

/// Appends `key | BER length | body | 01 02 checksum` to `out`: `body` writes the items, then
/// the length is put in front and the checksum computed over everything before its two bytes.
pub(crate) fn encode_checksummed(
    key: &UniversalLabel,
    out: &mut Vec<u8>,
    body: impl FnOnce(&mut Vec<u8>),
) {
    encode_with_checksum(key, 1, checksum16, out, body)
}

/// [`encode_checksummed`] with the checksum's tag (< 128) and algorithm given.
pub(crate) fn encode_with_checksum(
    key: &UniversalLabel,
    checksum_tag: u8,
    algorithm: fn(&[u8]) -> u16,
    out: &mut Vec<u8>,
    body: impl FnOnce(&mut Vec<u8>),
) {
    let start = out.len();
    out.extend_from_slice(key);
    let len_at = out.len();
    out.push(0);
    body(out);
    let len = out.len() - len_at - 1 + 4;
    super::set::put_length_at(out, len_at, len);
    out.extend_from_slice(&[checksum_tag, 0x02]);
    let sum = algorithm(&out[start..]);
    out.extend_from_slice(&sum.to_be_bytes());
}

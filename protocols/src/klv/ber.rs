//! BER lengths and BER-OID tags (SMPTE ST 336, MISB ST 0107).
//!
//! A BER length is one byte `< 0x80` (short form), or `0x80 | n` followed by `n` big-endian
//! length bytes (long form; `n` = 1..8 here, `0x80` alone — the indefinite form — is rejected).
//! A BER-OID tag is a big-endian base-128 number whose bytes all but the last have the high bit
//! set. The writers always produce the minimal form.

use super::error::Error;

/// Reads a BER length at the start of `buf`: returns the length and the number of bytes it took.
pub fn read_length(buf: &[u8]) -> Result<(usize, usize), Error> {
    let first = *buf.first().ok_or(Error::Truncated { what: "BER length", need: 1, have: 0 })?;
    if first < 0x80 {
        return Ok((usize::from(first), 1));
    }
    let n = usize::from(first & 0x7F);
    if n == 0 || n > 8 {
        return Err(Error::BadBerLength(n));
    }
    let bytes = buf.get(1..=n).ok_or(Error::Truncated {
        what: "BER long-form length",
        need: n + 1,
        have: buf.len(),
    })?;
    let v = bytes.iter().fold(0u64, |a, &b| (a << 8) | u64::from(b));
    let v = usize::try_from(v).map_err(|_| Error::BadBerLength(n))?;
    Ok((v, n + 1))
}

/// Appends the minimal BER encoding of `len` to `out`.
pub fn write_length(len: usize, out: &mut Vec<u8>) {
    if len < 0x80 {
        out.push(len as u8);
        return;
    }
    let be = (len as u64).to_be_bytes();
    let skip = be.iter().take_while(|&&b| b == 0).count();
    out.push(0x80 | (8 - skip) as u8);
    out.extend_from_slice(&be[skip..]);
}

/// Number of bytes [`write_length`] writes for `len`.
pub fn length_size(len: usize) -> usize {
    if len < 0x80 { 1 } else { 1 + (8 - (len as u64).leading_zeros() as usize / 8) }
}

/// Reads a BER-OID tag at the start of `buf`: returns the tag and the number of bytes it took.
/// A first byte of `0x80` (a non-minimal leading zero group) is rejected.
pub fn read_oid(buf: &[u8]) -> Result<(u64, usize), Error> {
    let mut v: u64 = 0;
    for (i, &b) in buf.iter().enumerate() {
        if i == 0 && b == 0x80 {
            return Err(Error::BadTag);
        }
        if v > (u64::MAX >> 7) {
            return Err(Error::BadTag);
        }
        v = (v << 7) | u64::from(b & 0x7F);
        if b & 0x80 == 0 {
            return Ok((v, i + 1));
        }
    }
    Err(Error::Truncated { what: "BER-OID tag", need: buf.len() + 1, have: buf.len() })
}

/// Appends the minimal BER-OID encoding of `tag` to `out`.
pub fn write_oid(tag: u64, out: &mut Vec<u8>) {
    let groups = ((64 - tag.leading_zeros()).max(1)).div_ceil(7);
    for g in (0..groups).rev() {
        let b = ((tag >> (7 * g)) & 0x7F) as u8;
        out.push(if g == 0 { b } else { b | 0x80 });
    }
}

//! Local sets: a sequence of `tag (BER-OID) | length (BER) | value` items.

use super::ber;
use super::error::Error;

/// One item of a local set, borrowed from the packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Item<'a> {
    /// The item's tag.
    pub tag: u64,
    /// The item's value bytes.
    pub value: &'a [u8],
}

/// An item a decoder does not know, kept as it came so that the encoder writes it back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawItem {
    /// The item's tag.
    pub tag: u64,
    /// The item's value bytes.
    pub value: Vec<u8>,
}

/// Reads the items of a local set's value one after the other. A truncated or malformed item is
/// an error, after which the reader yields nothing more.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    failed: bool,
}

impl<'a> Reader<'a> {
    /// A reader over the bytes of a local set's value.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0, failed: false }
    }

    /// Offset of the next item in the value (after an item: the offset just past it).
    pub fn offset(&self) -> usize {
        self.pos
    }

    /// The next item, `Ok(None)` at the end of the value.
    pub fn next_item(&mut self) -> Result<Option<Item<'a>>, Error> {
        if self.failed || self.pos >= self.buf.len() {
            return Ok(None);
        }
        let r = self.read();
        if r.is_err() {
            self.failed = true;
        }
        r.map(Some)
    }

    fn read(&mut self) -> Result<Item<'a>, Error> {
        let rest = &self.buf[self.pos..];
        let (tag, nt) = ber::read_oid(rest)?;
        let (len, nl) = ber::read_length(&rest[nt..])?;
        let start = nt + nl;
        let have = rest.len() - start;
        if len > have {
            return Err(Error::Truncated { what: "item value", need: len, have });
        }
        self.pos += start + len;
        Ok(Item { tag, value: &rest[start..start + len] })
    }
}

impl<'a> Iterator for Reader<'a> {
    type Item = Result<Item<'a>, Error>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_item().transpose()
    }
}

/// Appends one item `tag | BER length | value` to `out`.
pub fn write_item(tag: u64, value: &[u8], out: &mut Vec<u8>) {
    ber::write_oid(tag, out);
    ber::write_length(value.len(), out);
    out.extend_from_slice(value);
}

/// Appends one item whose value is produced by `f` (written in place, then its length is put in
/// front: values shorter than 128 bytes are written without moving anything).
pub fn write_item_with(tag: u64, out: &mut Vec<u8>, f: impl FnOnce(&mut Vec<u8>)) {
    ber::write_oid(tag, out);
    let len_at = out.len();
    out.push(0);
    f(out);
    let len = out.len() - len_at - 1;
    put_length_at(out, len_at, len);
}

/// Replaces the one placeholder byte at `len_at` by the BER length `len` (in place when it is
/// below 128, else the long form is spliced in).
pub(crate) fn put_length_at(out: &mut Vec<u8>, len_at: usize, len: usize) {
    if len < 0x80 {
        out[len_at] = len as u8;
    } else {
        let mut l = Vec::with_capacity(9);
        ber::write_length(len, &mut l);
        out.splice(len_at..=len_at, l);
    }
}

/// Writes the `known` tags in their order with `item`, and the raw items of unknown tags
/// (those not in `known`, and never `checksum_tag`, which the packet writes itself) merged in
/// ascending tag order, so a decoded packet in ascending order re-encodes as it came.
pub(crate) fn write_in_tag_order(
    known: &[u64],
    raw: &[RawItem],
    checksum_tag: u64,
    out: &mut Vec<u8>,
    mut item: impl FnMut(u64, &mut Vec<u8>),
) {
    let mut unknown: Vec<&RawItem> =
        raw.iter().filter(|r| r.tag != checksum_tag && !known.contains(&r.tag)).collect();
    unknown.sort_by_key(|r| r.tag);
    let mut u = unknown.into_iter().peekable();
    for &tag in known {
        while let Some(r) = u.next_if(|r| r.tag < tag) {
            write_item(r.tag, &r.value, out);
        }
        item(tag, out);
    }
    for r in u {
        write_item(r.tag, &r.value, out);
    }
}

/// An 8-byte big-endian value (the precision time stamps); any other length is an error.
pub(crate) fn read_u64_exact(tag: u64, v: &[u8]) -> Result<u64, Error> {
    let b: [u8; 8] =
        v.try_into().map_err(|_| Error::BadLength { tag, len: v.len(), allowed: "8" })?;
    Ok(u64::from_be_bytes(b))
}

/// Tags already seen in one set: a duplicate is an error.
#[derive(Debug, Default)]
pub(crate) struct SeenTags {
    low: [u64; 4],
    high: Vec<u64>,
}

impl SeenTags {
    /// Records `tag`; [`Error::DuplicateTag`] if it was seen before.
    pub(crate) fn insert(&mut self, tag: u64) -> Result<(), Error> {
        let dup = if tag < 256 {
            let (w, b) = ((tag / 64) as usize, tag % 64);
            let d = self.low[w] & (1 << b) != 0;
            self.low[w] |= 1 << b;
            d
        } else if self.high.contains(&tag) {
            true
        } else {
            self.high.push(tag);
            false
        };
        if dup { Err(Error::DuplicateTag(tag)) } else { Ok(()) }
    }
}

/// Big-endian unsigned integer of 1 to 8 bytes (ST 0903's variable-length uints).
pub(crate) fn read_uint(tag: u64, v: &[u8], max_len: usize) -> Result<u64, Error> {
    if v.is_empty() || v.len() > max_len.min(8) {
        return Err(Error::BadLength { tag, len: v.len(), allowed: "1 to the tag's maximum" });
    }
    Ok(v.iter().fold(0u64, |a, &b| (a << 8) | u64::from(b)))
}

/// Appends `v` as a minimal-length (at least 1 byte) big-endian unsigned integer.
pub(crate) fn write_uint(v: u64, out: &mut Vec<u8>) {
    let be = v.to_be_bytes();
    let skip = (v.leading_zeros() as usize / 8).min(7);
    out.extend_from_slice(&be[skip..]);
}

/// A UTF-8 string value.
pub(crate) fn read_string(tag: u64, v: &[u8]) -> Result<String, Error> {
    std::str::from_utf8(v)
        .map(str::to_owned)
        .map_err(|_| Error::BadValue { tag, reason: "string is not UTF-8" })
}

//! MISB ST 0102 Security Metadata Local Set, the minimal part a pod needs: the classification,
//! the country coding methods and countries, and the ST 0102 version. It is nested in ST 0601
//! as tag 48 (the value of that item is this set's items, without key or checksum), or sent on
//! its own under [`KEY`]. Other tags are kept raw.

use super::error::Error;
use super::packet::{UniversalLabel, split_packet};
use super::set::{self, RawItem};

/// The Universal Label of a stand-alone ST 0102 Security Metadata Local Set.
pub const KEY: UniversalLabel = [
    0x06, 0x0E, 0x2B, 0x34, 0x02, 0x03, 0x01, 0x01, 0x0E, 0x01, 0x03, 0x03, 0x02, 0x00, 0x00, 0x00,
];

/// ST 0102 tag 1 value: UNCLASSIFIED.
pub const UNCLASSIFIED: u8 = 0x01;

/// ST 0102 version this crate writes by default (tag 22).
pub const VERSION: u16 = 12;

/// The ST 0102 security local set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SecurityLocalSet {
    /// Tag 1, security classification: 1 UNCLASSIFIED, 2 RESTRICTED, 3 CONFIDENTIAL, 4 SECRET,
    /// 5 TOP SECRET.
    pub classification: Option<u8>,
    /// Tag 2, classifying country and releasing instructions country coding method (ST 0102's
    /// table of coding methods).
    pub classifying_country_coding_method: Option<u8>,
    /// Tag 3, classifying country, e.g. `//USA`.
    pub classifying_country: Option<String>,
    /// Tag 12, object country coding method.
    pub object_country_coding_method: Option<u8>,
    /// Tag 13, object country codes (UTF-16BE on the wire, as ST 0102 specifies).
    pub object_country_codes: Option<String>,
    /// Tag 22, ST 0102 version (2 bytes).
    pub version: Option<u16>,
    /// Every other tag, as it came.
    pub unknown: Vec<RawItem>,
}

impl SecurityLocalSet {
    /// A minimal UNCLASSIFIED set: classification 1, the given coding method and classifying
    /// country for both the classifying and the object country, and version [`VERSION`].
    pub fn unclassified(coding_method: u8, country: &str) -> Self {
        Self {
            classification: Some(UNCLASSIFIED),
            classifying_country_coding_method: Some(coding_method),
            classifying_country: Some(format!("//{country}")),
            object_country_coding_method: Some(coding_method),
            object_country_codes: Some(country.to_owned()),
            version: Some(VERSION),
            unknown: Vec::new(),
        }
    }

    /// Decodes the items of a security local set (the value of ST 0601 tag 48).
    pub fn decode_items(value: &[u8]) -> Result<Self, Error> {
        let mut s = Self::default();
        let mut seen = set::SeenTags::default();
        for it in set::Reader::new(value) {
            let it = it?;
            seen.insert(it.tag)?;
            let byte = |v: &[u8]| match v {
                [b] => Ok(*b),
                _ => Err(Error::BadLength { tag: it.tag, len: v.len(), allowed: "1" }),
            };
            match it.tag {
                1 => s.classification = Some(byte(it.value)?),
                2 => s.classifying_country_coding_method = Some(byte(it.value)?),
                3 => s.classifying_country = Some(set::read_string(3, it.value)?),
                12 => s.object_country_coding_method = Some(byte(it.value)?),
                13 => {
                    if it.value.len() % 2 != 0 {
                        return Err(Error::BadLength {
                            tag: 13,
                            len: it.value.len(),
                            allowed: "an even number (UTF-16)",
                        });
                    }
                    let units = it.value.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]]));
                    let text: Result<String, _> = char::decode_utf16(units).collect();
                    s.object_country_codes =
                        Some(text.map_err(|_| Error::BadValue { tag: 13, reason: "not UTF-16" })?);
                }
                22 => {
                    let v: [u8; 2] = it.value.try_into().map_err(|_| Error::BadLength {
                        tag: 22,
                        len: it.value.len(),
                        allowed: "2",
                    })?;
                    s.version = Some(u16::from_be_bytes(v));
                }
                tag => s.unknown.push(RawItem { tag, value: it.value.to_vec() }),
            }
        }
        Ok(s)
    }

    /// Appends the set's items (ascending tags, unknown ones merged in) to `out`.
    pub fn encode_items(&self, out: &mut Vec<u8>) {
        let mut unknown: Vec<&RawItem> = self.unknown.iter().collect();
        unknown.sort_by_key(|r| r.tag);
        let mut u = unknown.into_iter().peekable();
        for tag in [1u64, 2, 3, 12, 13, 22] {
            while let Some(r) = u.next_if(|r| r.tag < tag) {
                set::write_item(r.tag, &r.value, out);
            }
            match tag {
                1 => self.classification.map(|v| set::write_item(1, &[v], out)),
                2 => self.classifying_country_coding_method.map(|v| set::write_item(2, &[v], out)),
                3 => {
                    self.classifying_country.as_ref().map(|v| set::write_item(3, v.as_bytes(), out))
                }
                12 => self.object_country_coding_method.map(|v| set::write_item(12, &[v], out)),
                13 => self.object_country_codes.as_ref().map(|v| {
                    set::write_item_with(13, out, |o| {
                        v.encode_utf16().for_each(|c| o.extend_from_slice(&c.to_be_bytes()))
                    })
                }),
                _ => self.version.map(|v| set::write_item(22, &v.to_be_bytes(), out)),
            };
        }
        for r in u {
            set::write_item(r.tag, &r.value, out);
        }
    }

    /// Decodes a stand-alone ST 0102 packet (key [`KEY`], no checksum).
    pub fn decode(packet: &[u8]) -> Result<Self, Error> {
        let (key, value) = split_packet(packet)?;
        if key != KEY {
            return Err(Error::WrongKey { expected: "ST 0102 security local set", found: key });
        }
        Self::decode_items(value)
    }

    /// Appends a stand-alone ST 0102 packet to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut items = Vec::new();
        self.encode_items(&mut items);
        out.extend_from_slice(&KEY);
        super::ber::write_length(items.len(), out);
        out.extend_from_slice(&items);
    }
}

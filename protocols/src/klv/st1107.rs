//! MISB ST 1107 Metric Geopositioning Metadata Local Set: the sensor's pose and interior
//! orientation as photogrammetry needs them — ECEF position and velocity, absolute attitude,
//! boresight offsets, principal point, focal length, lens distortion, image size and pixel
//! pitch, slant range — so that an exploitation tool can intersect any pixel rigorously.
//!
//! Encodings (ST 1107's tag table; the ranges as KWIVER's `klv_1107` gives them):
//!
//! * **IMAPB** tags (ST 1201) whose byte length is the item's length: an [`Imapped`] value
//!   keeps its length, so a decoded packet re-encodes bit for bit;
//! * **float** tags (IEEE 754, 4 or 8 bytes): written as 4 bytes when the value is exactly an
//!   `f32`, else 8;
//! * image rows/columns `u16`, slant range pedigree `u8`, precision time stamp `u64` (MISP µs),
//!   document version (BER-OID), leap seconds (signed, minimal length).
//!
//! The checksum is tag 45, a CRC-16-CCITT ([`crc16_ccitt`]) over the packet from the key
//! through the checksum's length byte, written last.
//!
//! **Not decoded (kept raw, written back as they came):** tag 32, the ST 1010 SDCC-FLP
//! standard-deviation and correlation pack (the covariance of the other tags), and tag 33, the
//! ST 1202 generalized transformation local set. Both may occur several times, and an SDCC-FLP
//! pack applies to the items just before it, so item order matters in ST 1107: the decoder
//! records it ([`MetricGeopositioning::item_order`]) and the encoder follows it, then writes any
//! other items in ascending tag order. A decoded packet therefore re-encodes bit for bit.

use super::error::Error;
use super::imapb::Imapb;
use super::packet::{ChecksumVerdict, Decoded, UniversalLabel};
use super::set::{self, RawItem};

/// The Universal Label of the ST 1107 Metric Geopositioning Local Set.
pub const KEY: UniversalLabel = [
    0x06, 0x0E, 0x2B, 0x34, 0x02, 0x0B, 0x01, 0x01, 0x0E, 0x01, 0x03, 0x03, 0x22, 0x00, 0x00, 0x00,
];

/// The checksum's tag.
pub const CHECKSUM_TAG: u8 = 45;

/// CRC-16-CCITT as MISB uses it: polynomial 0x1021, MSB first, register 0xFFFF with 16 zero
/// bits appended to the message (equivalently: initial value 0x1D0F, nothing appended).
/// "123456789" → 0xE5CC.
pub fn crc16_ccitt(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0x1D0F;
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ 0x1021 } else { crc << 1 };
        }
    }
    crc
}

/// An IMAPB value with the field length it is (to be) encoded in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Imapped {
    /// The value, in the unit of the field's name.
    pub value: f64,
    /// Field length, 1..=8 bytes (more bytes, finer steps: see [`imapb_range`]).
    pub bytes: u8,
}

impl Imapped {
    /// `value` in a field of `bytes` bytes.
    pub fn new(value: f64, bytes: u8) -> Self {
        Self { value, bytes }
    }
}

/// The IMAPB range `[a, b]` of an IMAPB tag.
pub fn imapb_range(tag: u64) -> Option<(f64, f64)> {
    Some(match tag {
        1..=3 => (-1e9, 1e9),
        4..=6 => (-25e3, 25e3),
        7 => (0.0, 2.0),
        8..=12 => (-1.0, 1.0),
        13..=15 => (-300.0, 300.0),
        16..=18 => (-0.25, 0.25),
        19 | 20 => (-25.0, 25.0),
        21 => (0.0, 10_000.0),
        36 | 37 => (1e-4, 1e-1),
        47 => (0.0, 100_000.0),
        _ => return None,
    })
}

/// The IMAPB mapping of tag `tag` in a field of `bytes` bytes.
pub fn imapb(tag: u64, bytes: usize) -> Option<Imapb> {
    imapb_range(tag).and_then(|(a, b)| Imapb::new(a, b, bytes))
}

/// One ST 1107 packet. Angles are in semicircles (half-circles: 1 = 180°) as ST 1107 carries
/// them; lengths on the focal plane in millimetres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MetricGeopositioning {
    /// Tags 1–3, sensor ECEF position X, Y, Z (m).
    pub sensor_ecef_position_m: [Option<Imapped>; 3],
    /// Tags 4–6, sensor ECEF velocity X, Y, Z (m/s).
    pub sensor_ecef_velocity_m_s: [Option<Imapped>; 3],
    /// Tag 7, sensor absolute azimuth, 0..2 semicircles from true north.
    pub sensor_absolute_azimuth_semicircles: Option<Imapped>,
    /// Tag 8, sensor absolute pitch, ±1 semicircle.
    pub sensor_absolute_pitch_semicircles: Option<Imapped>,
    /// Tag 9, sensor absolute roll, ±1 semicircle.
    pub sensor_absolute_roll_semicircles: Option<Imapped>,
    /// Tags 10–12, azimuth, pitch and roll rates (semicircles/s).
    pub sensor_absolute_rate_semicircles_s: [Option<Imapped>; 3],
    /// Tags 13–15, boresight offset delta X, Y, Z (m).
    pub boresight_offset_m: [Option<Imapped>; 3],
    /// Tags 16–18, boresight delta angles 1, 2, 3 (semicircles).
    pub boresight_delta_angle_semicircles: [Option<Imapped>; 3],
    /// Tag 19, focal plane principal point offset Y (mm).
    pub principal_point_offset_y_mm: Option<Imapped>,
    /// Tag 20, focal plane principal point offset X (mm).
    pub principal_point_offset_x_mm: Option<Imapped>,
    /// Tag 21, calibrated / effective focal length (mm).
    pub effective_focal_length_mm: Option<Imapped>,
    /// Tags 22–25, radial distortion constant (r¹) and parameters 1–3 (r³, r⁵, r⁷).
    pub radial_distortion: [Option<f64>; 4],
    /// Tags 26–28, tangential / decentring parameters P1–P3.
    pub tangential_distortion: [Option<f64>; 3],
    /// Tag 29, differential scale affine parameter.
    pub differential_scale: Option<f64>,
    /// Tag 30, skewness affine parameter.
    pub skewness: Option<f64>,
    /// Tag 31, slant range (m).
    pub slant_range_m: Option<f64>,
    /// Tag 34, image rows.
    pub image_rows: Option<u16>,
    /// Tag 35, image columns.
    pub image_columns: Option<u16>,
    /// Tag 36, pixel size X (mm).
    pub pixel_size_x_mm: Option<Imapped>,
    /// Tag 37, pixel size Y (mm).
    pub pixel_size_y_mm: Option<Imapped>,
    /// Tag 38, slant range pedigree: 0 other, 1 measured, 2 calculated.
    pub slant_range_pedigree: Option<u8>,
    /// Tag 39, line coordinate of the measured point.
    pub line_coordinate: Option<f64>,
    /// Tag 40, sample coordinate of the measured point.
    pub sample_coordinate: Option<f64>,
    /// Tag 41, laser range finder divergence.
    pub lrf_divergence: Option<f64>,
    /// Tag 42, radial distortion valid range (mm).
    pub radial_distortion_valid_range_mm: Option<f64>,
    /// Tag 43, precision time stamp (MISP µs).
    pub precision_time_stamp_us: Option<u64>,
    /// Tag 44, ST 1107 document version.
    pub document_version: Option<u64>,
    /// Tag 46, leap seconds (s).
    pub leap_seconds: Option<i64>,
    /// Tag 47, effective focal length, extended range (mm).
    pub effective_focal_length_extended_mm: Option<Imapped>,
    /// Every other tag (32 SDCC-FLP, 33 generalized transformation, …), as it came.
    pub unknown: Vec<RawItem>,
    /// The tags in the order they came (empty for a set built here): the encoder writes
    /// these first, in this order.
    pub item_order: Vec<u64>,
}

/// Tags that may occur more than once in one set (SDCC-FLP, generalized transformation).
pub const REPEATABLE_TAGS: &[u64] = &[32, 33];

macro_rules! slots {
    ($get:ident, $get_mut:ident, $ty:ty; $($tag:literal => $field:ident $([$i:literal])?),* $(,)?) => {
        impl MetricGeopositioning {
            /// The field of tag `tag` (`None` if the tag is not of this kind).
            pub fn $get_mut(&mut self, tag: u64) -> Option<&mut Option<$ty>> {
                match tag {
                    $($tag => Some(&mut self.$field $([$i])?),)*
                    _ => None,
                }
            }

            /// The value of tag `tag`, if present and of this kind.
            pub fn $get(&self, tag: u64) -> Option<$ty> {
                match tag {
                    $($tag => self.$field $([$i])?,)*
                    _ => None,
                }
            }
        }
    };
}

slots! { imapped, imapped_mut, Imapped;
    1 => sensor_ecef_position_m[0], 2 => sensor_ecef_position_m[1], 3 => sensor_ecef_position_m[2],
    4 => sensor_ecef_velocity_m_s[0], 5 => sensor_ecef_velocity_m_s[1],
    6 => sensor_ecef_velocity_m_s[2],
    7 => sensor_absolute_azimuth_semicircles, 8 => sensor_absolute_pitch_semicircles,
    9 => sensor_absolute_roll_semicircles,
    10 => sensor_absolute_rate_semicircles_s[0], 11 => sensor_absolute_rate_semicircles_s[1],
    12 => sensor_absolute_rate_semicircles_s[2],
    13 => boresight_offset_m[0], 14 => boresight_offset_m[1], 15 => boresight_offset_m[2],
    16 => boresight_delta_angle_semicircles[0], 17 => boresight_delta_angle_semicircles[1],
    18 => boresight_delta_angle_semicircles[2],
    19 => principal_point_offset_y_mm, 20 => principal_point_offset_x_mm,
    21 => effective_focal_length_mm, 36 => pixel_size_x_mm, 37 => pixel_size_y_mm,
    47 => effective_focal_length_extended_mm,
}

slots! { float, float_mut, f64;
    22 => radial_distortion[0], 23 => radial_distortion[1], 24 => radial_distortion[2],
    25 => radial_distortion[3],
    26 => tangential_distortion[0], 27 => tangential_distortion[1],
    28 => tangential_distortion[2],
    29 => differential_scale, 30 => skewness, 31 => slant_range_m,
    39 => line_coordinate, 40 => sample_coordinate, 41 => lrf_divergence,
    42 => radial_distortion_valid_range_mm,
}

/// Tags decoded into typed fields, ascending (the encoder's order; the checksum goes last).
pub const KNOWN_TAGS: &[u64] = &[
    1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26,
    27, 28, 29, 30, 31, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 46, 47,
];

impl MetricGeopositioning {
    fn decode_item(&mut self, tag: u64, v: &[u8]) -> Result<(), Error> {
        self.item_order.push(tag);
        if let Some(slot) = self.imapped_mut(tag) {
            let m = imapb(tag, v.len()).ok_or(Error::BadLength {
                tag,
                len: v.len(),
                allowed: "1..8 (IMAPB)",
            })?;
            let value = m.decode_f64(v)?;
            *slot = Some(Imapped { value, bytes: v.len() as u8 });
            return Ok(());
        }
        if let Some(slot) = self.float_mut(tag) {
            *slot = Some(match v.len() {
                4 => f64::from(f32::from_be_bytes([v[0], v[1], v[2], v[3]])),
                8 => f64::from_be_bytes(v.try_into().unwrap_or([0; 8])),
                _ => return Err(Error::BadLength { tag, len: v.len(), allowed: "4 or 8" }),
            });
            return Ok(());
        }
        match tag {
            34 | 35 => {
                let n = u16::try_from(set::read_uint(tag, v, 2)?).unwrap_or(u16::MAX);
                if tag == 34 {
                    self.image_rows = Some(n);
                } else {
                    self.image_columns = Some(n);
                }
            }
            38 => match v {
                [p] => self.slant_range_pedigree = Some(*p),
                _ => return Err(Error::BadLength { tag, len: v.len(), allowed: "1" }),
            },
            43 => self.precision_time_stamp_us = Some(super::set::read_u64_exact(43, v)?),
            44 => {
                let (n, used) = super::ber::read_oid(v)?;
                if used != v.len() {
                    return Err(Error::BadValue { tag, reason: "bytes after the BER-OID" });
                }
                self.document_version = Some(n);
            }
            46 => {
                if v.is_empty() || v.len() > 8 {
                    return Err(Error::BadLength { tag, len: v.len(), allowed: "1..8" });
                }
                let raw = v.iter().fold(0u64, |a, &b| (a << 8) | u64::from(b));
                let shift = 64 - 8 * v.len() as u32;
                self.leap_seconds = Some(((raw << shift) as i64) >> shift);
            }
            _ => self.unknown.push(RawItem { tag, value: v.to_vec() }),
        }
        Ok(())
    }

    fn encode_item(&self, tag: u64, out: &mut Vec<u8>) {
        if let Some(Imapped { value, bytes }) = self.imapped(tag) {
            // A length outside 1..8 is written as 8 bytes.
            let n = if (1..=8).contains(&bytes) { usize::from(bytes) } else { 8 };
            if let Some(m) = imapb(tag, n) {
                set::write_item_with(tag, out, |o| m.encode(value, o));
            }
            return;
        }
        if let Some(x) = self.float(tag) {
            let f = x as f32;
            if f64::from(f) == x || x.is_nan() {
                set::write_item(tag, &f.to_be_bytes(), out);
            } else {
                set::write_item(tag, &x.to_be_bytes(), out);
            }
            return;
        }
        match tag {
            34 | 35 => {
                let v = if tag == 34 { self.image_rows } else { self.image_columns };
                if let Some(v) = v {
                    set::write_item(tag, &v.to_be_bytes(), out);
                }
            }
            38 => {
                if let Some(p) = self.slant_range_pedigree {
                    set::write_item(38, &[p], out);
                }
            }
            43 => {
                if let Some(t) = self.precision_time_stamp_us {
                    set::write_item(43, &t.to_be_bytes(), out);
                }
            }
            44 => {
                if let Some(v) = self.document_version {
                    set::write_item_with(44, out, |o| super::ber::write_oid(v, o));
                }
            }
            46 => {
                if let Some(s) = self.leap_seconds {
                    // Minimal two's complement: drop leading bytes that only repeat the sign.
                    let be = s.to_be_bytes();
                    let mut k = 0;
                    while k < 7
                        && ((be[k] == 0 && be[k + 1] < 0x80)
                            || (be[k] == 0xFF && be[k + 1] >= 0x80))
                    {
                        k += 1;
                    }
                    set::write_item(46, &be[k..], out);
                }
            }
            _ => {}
        }
    }

    /// Appends the items to `out` (no checksum): first those of [`Self::item_order`] in that
    /// order, then the remaining ones in ascending tag order, unknown ones merged in.
    pub fn encode_items(&self, out: &mut Vec<u8>) {
        let tag_c = u64::from(CHECKSUM_TAG);
        let mut used = vec![false; self.unknown.len()];
        let mut written = [false; 48];
        for &tag in &self.item_order {
            if KNOWN_TAGS.contains(&tag) {
                let w = &mut written[tag as usize];
                if !*w {
                    self.encode_item(tag, out);
                    *w = true;
                }
            } else if let Some(i) =
                (0..self.unknown.len()).find(|&i| !used[i] && self.unknown[i].tag == tag)
            {
                used[i] = true;
                if tag != tag_c {
                    set::write_item(tag, &self.unknown[i].value, out);
                }
            }
        }
        let mut unknown: Vec<&RawItem> = self
            .unknown
            .iter()
            .zip(&used)
            .filter(|(r, u)| !**u && r.tag != tag_c && !KNOWN_TAGS.contains(&r.tag))
            .map(|(r, _)| r)
            .collect();
        unknown.sort_by_key(|r| r.tag);
        let mut u = unknown.into_iter().peekable();
        for &tag in KNOWN_TAGS {
            while let Some(r) = u.next_if(|r| r.tag < tag) {
                set::write_item(r.tag, &r.value, out);
            }
            if !written[tag as usize] {
                self.encode_item(tag, out);
            }
        }
        for r in u {
            set::write_item(r.tag, &r.value, out);
        }
    }

    /// Appends the whole packet (key, length, items, CRC-16 checksum) to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        super::packet::encode_with_checksum(&KEY, CHECKSUM_TAG, crc16_ccitt, out, |o| {
            self.encode_items(o)
        });
    }

    /// The whole packet as a new vector.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(256);
        self.encode(&mut v);
        v
    }
}

/// Decodes one whole ST 1107 packet; a checksum that does not match is reported in
/// [`Decoded::checksum`], not as an error.
pub fn decode(packet: &[u8]) -> Result<Decoded<MetricGeopositioning>, Error> {
    let mut s = MetricGeopositioning::default();
    let checksum: ChecksumVerdict = super::packet::decode_with_checksum(
        packet,
        &KEY,
        "ST 1107 metric geopositioning LS",
        u64::from(CHECKSUM_TAG),
        crc16_ccitt,
        REPEATABLE_TAGS,
        |tag, v| s.decode_item(tag, v),
    )?;
    Ok(Decoded { set: s, checksum })
}

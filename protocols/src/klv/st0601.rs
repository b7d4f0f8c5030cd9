//! MISB ST 0601 UAS Datalink Local Set: decode and encode a typed packet.
//!
//! Values are `f64` in the units their names carry (`_deg`, `_m`, `_m_s`); the integer mapping
//! of each tag is its [`Mapping`] ([`mapping`] gives it by tag), taken from ST 0601's tag table.
//!
//! * **Signed** tags (`±(2^(8n−1)−1)` ↔ `±range`) reserve `−2^(8n−1)` (`0x8000`, `0x80000000`) for
//!   "out of range / error": the decoder gives `NaN` for it, and the encoder writes it for `NaN`
//!   and for any value outside the range.
//! * **Unsigned** tags (`0..2^(8n)−1` ↔ `[min, max]`) have no reserved value: the encoder
//!   saturates values outside the range, and leaves a `NaN` value out of the packet.
//! * Integers are rounded to nearest, so one tag's quantisation is half its [`Mapping::step`].
//!
//! Tag 2 is the precision time stamp: MISP time (ST 0603), a count of microseconds since the
//! MISP epoch (1970-01-01) that does not step at leap seconds. This codec carries the count as
//! it is given; converting podd's GPS time into it is the caller's business.
//!
//! The encoder writes the items in ascending tag order (tags this module does not know, kept
//! raw in [`UasDatalink::unknown`], merged in by tag), then the checksum (tag 1) last. A packet
//! written that way by another encoder re-encodes bit for bit.

use super::error::Error;
use super::packet::{ChecksumVerdict, Decoded, UniversalLabel};
use super::set::{self, RawItem};
use super::st0102::SecurityLocalSet;
use super::st0903::VmtiLocalSet;

/// The Universal Label of the UAS Datalink Local Set.
pub const KEY: UniversalLabel = [
    0x06, 0x0E, 0x2B, 0x34, 0x02, 0x0B, 0x01, 0x01, 0x0E, 0x01, 0x03, 0x01, 0x01, 0x00, 0x00, 0x00,
];

/// The UAS LS version this encoder implements (tag 65): ST 0601.19.
pub const UAS_LS_VERSION: u8 = 19;

/// The integer mapping of a scaled ST 0601 tag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mapping {
    /// `0..2^(8·bytes)−1` ↔ `[min, max]`, no reserved value.
    Unsigned {
        /// Field length.
        bytes: u8,
        /// Value of integer 0.
        min: f64,
        /// Value of the largest integer.
        max: f64,
    },
    /// `±(2^(8·bytes−1)−1)` ↔ `±range`; `−2^(8·bytes−1)` is "out of range".
    Signed {
        /// Field length.
        bytes: u8,
        /// Value of the largest integer.
        range: f64,
    },
}

impl Mapping {
    /// Field length in bytes.
    pub fn bytes(&self) -> usize {
        match *self {
            Self::Unsigned { bytes, .. } | Self::Signed { bytes, .. } => usize::from(bytes),
        }
    }

    /// The value of one integer step.
    pub fn step(&self) -> f64 {
        match *self {
            Self::Unsigned { bytes, min, max } => {
                (max - min) / (((8 * u32::from(bytes)) as f64).exp2() - 1.0)
            }
            Self::Signed { bytes, range } => {
                range / (((8 * u32::from(bytes) - 1) as f64).exp2() - 1.0)
            }
        }
    }

    /// The wire integer for `v` (two's complement for signed tags, in the low `bytes` bytes);
    /// `None` for a `NaN` in an unsigned tag (left out).
    pub fn to_wire(&self, v: f64) -> Option<u64> {
        match *self {
            Self::Unsigned { bytes, min, max } => {
                if v.is_nan() {
                    return None;
                }
                let top = ((8 * u32::from(bytes)) as f64).exp2() - 1.0;
                let i = ((v.clamp(min, max) - min) / (max - min) * top).round().clamp(0.0, top);
                Some(i as u64)
            }
            Self::Signed { bytes, range } => {
                let bits = 8 * u32::from(bytes);
                let top = ((bits - 1) as f64).exp2() - 1.0;
                let i = if v.is_nan() || v.abs() > range {
                    -(1i64 << (bits - 1))
                } else {
                    (v / range * top).round().clamp(-top, top) as i64
                };
                Some((i as u64) & (u64::MAX >> (64 - bits)))
            }
        }
    }

    /// The value of a field of exactly [`Mapping::bytes`] bytes (`NaN` for the reserved value).
    pub fn from_wire(&self, field: &[u8]) -> f64 {
        let raw = field.iter().fold(0u64, |a, &b| (a << 8) | u64::from(b));
        match *self {
            Self::Unsigned { bytes, min, max } => {
                let top = ((8 * u32::from(bytes)) as f64).exp2() - 1.0;
                min + raw as f64 * (max - min) / top
            }
            Self::Signed { bytes, range } => {
                let bits = 8 * u32::from(bytes);
                let i = ((raw << (64 - bits)) as i64) >> (64 - bits);
                if i == -(1i64 << (bits - 1)) {
                    return f64::NAN;
                }
                let top = ((bits - 1) as f64).exp2() - 1.0;
                i as f64 * range / top
            }
        }
    }
}

const fn u(bytes: u8, min: f64, max: f64) -> Mapping {
    Mapping::Unsigned { bytes, min, max }
}
const fn s(bytes: u8, range: f64) -> Mapping {
    Mapping::Signed { bytes, range }
}

/// The mapping of a scaled tag this module decodes, by tag number.
pub fn mapping(tag: u64) -> Option<Mapping> {
    Some(match tag {
        5 => u(2, 0.0, 360.0),
        6 => s(2, 20.0),
        7 => s(2, 50.0),
        8 | 9 | 56 => u(1, 0.0, 255.0),
        13 | 23 | 40 | 82 | 84 | 86 | 88 => s(4, 90.0),
        14 | 24 | 41 | 83 | 85 | 87 | 89 => s(4, 180.0),
        15 | 25 | 42 | 75 | 78 => u(2, -900.0, 19_000.0),
        16 | 17 => u(2, 0.0, 180.0),
        18 | 20 => u(4, 0.0, 360.0),
        19 => s(4, 180.0),
        21 | 57 => u(4, 0.0, 5_000_000.0),
        22 => u(2, 0.0, 10_000.0),
        26..=33 => s(2, 0.075),
        45 | 46 => u(2, 0.0, 4095.0),
        90 | 91 => s(4, 90.0),
        _ => return None,
    })
}

/// One ST 0601 packet. Every field is optional (absent from the packet when `None`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UasDatalink {
    /// Tag 2, precision time stamp: MISP time, µs since 1970 (ST 0603).
    pub precision_time_stamp_us: Option<u64>,
    /// Tag 3, mission id.
    pub mission_id: Option<String>,
    /// Tag 4, platform tail number.
    pub platform_tail_number: Option<String>,
    /// Tag 5, platform heading, 0..360°.
    pub platform_heading_deg: Option<f64>,
    /// Tag 6, platform pitch, ±20°.
    pub platform_pitch_deg: Option<f64>,
    /// Tag 7, platform roll, ±50°.
    pub platform_roll_deg: Option<f64>,
    /// Tag 8, platform true airspeed, 0..255 m/s.
    pub platform_true_airspeed_m_s: Option<f64>,
    /// Tag 9, platform indicated airspeed, 0..255 m/s.
    pub platform_indicated_airspeed_m_s: Option<f64>,
    /// Tag 10, platform designation.
    pub platform_designation: Option<String>,
    /// Tag 11, image source sensor.
    pub image_source_sensor: Option<String>,
    /// Tag 12, image coordinate system.
    pub image_coordinate_system: Option<String>,
    /// Tag 13, sensor latitude, ±90° (WGS 84).
    pub sensor_latitude_deg: Option<f64>,
    /// Tag 14, sensor longitude, ±180°.
    pub sensor_longitude_deg: Option<f64>,
    /// Tag 15, sensor true altitude (above MSL), −900..19000 m.
    pub sensor_true_altitude_m: Option<f64>,
    /// Tag 16, sensor horizontal field of view, 0..180°.
    pub sensor_horizontal_fov_deg: Option<f64>,
    /// Tag 17, sensor vertical field of view, 0..180°.
    pub sensor_vertical_fov_deg: Option<f64>,
    /// Tag 18, sensor relative azimuth, 0..360°.
    pub sensor_relative_azimuth_deg: Option<f64>,
    /// Tag 19, sensor relative elevation, ±180°.
    pub sensor_relative_elevation_deg: Option<f64>,
    /// Tag 20, sensor relative roll, 0..360°.
    pub sensor_relative_roll_deg: Option<f64>,
    /// Tag 21, slant range, 0..5e6 m.
    pub slant_range_m: Option<f64>,
    /// Tag 22, target width, 0..10000 m.
    pub target_width_m: Option<f64>,
    /// Tag 23, frame centre latitude, ±90°.
    pub frame_center_latitude_deg: Option<f64>,
    /// Tag 24, frame centre longitude, ±180°.
    pub frame_center_longitude_deg: Option<f64>,
    /// Tag 25, frame centre elevation (MSL), −900..19000 m.
    pub frame_center_elevation_m: Option<f64>,
    /// Tags 26, 28, 30, 32: offset corner latitude of points 1–4 from the frame centre, ±0.075°.
    pub offset_corner_latitude_deg: [Option<f64>; 4],
    /// Tags 27, 29, 31, 33: offset corner longitude of points 1–4, ±0.075°.
    pub offset_corner_longitude_deg: [Option<f64>; 4],
    /// Tag 40, target location latitude, ±90°.
    pub target_location_latitude_deg: Option<f64>,
    /// Tag 41, target location longitude, ±180°.
    pub target_location_longitude_deg: Option<f64>,
    /// Tag 42, target location elevation (MSL), −900..19000 m.
    pub target_location_elevation_m: Option<f64>,
    /// Tag 45, target error estimate CE90, 0..4095 m.
    pub target_error_estimate_ce90_m: Option<f64>,
    /// Tag 46, target error estimate LE90, 0..4095 m.
    pub target_error_estimate_le90_m: Option<f64>,
    /// Tag 47, generic flag data (bit field).
    pub generic_flag_data: Option<u8>,
    /// Tag 48, security local set (ST 0102).
    pub security: Option<SecurityLocalSet>,
    /// Tag 74, the VMTI local set (ST 0903) nested: its items without key and checksum.
    pub vmti: Option<VmtiLocalSet>,
    /// Tag 56, platform ground speed, 0..255 m/s.
    pub platform_ground_speed_m_s: Option<f64>,
    /// Tag 57, ground range, 0..5e6 m.
    pub ground_range_m: Option<f64>,
    /// Tag 65, UAS LS version number.
    pub uas_ls_version: Option<u8>,
    /// Tag 75, sensor ellipsoid height, −900..19000 m.
    pub sensor_ellipsoid_height_m: Option<f64>,
    /// Tag 78, frame centre height above ellipsoid, −900..19000 m.
    pub frame_center_hae_m: Option<f64>,
    /// Tags 82, 84, 86, 88: full corner latitude of points 1–4, ±90°.
    pub corner_latitude_deg: [Option<f64>; 4],
    /// Tags 83, 85, 87, 89: full corner longitude of points 1–4, ±180°.
    pub corner_longitude_deg: [Option<f64>; 4],
    /// Tag 90, platform pitch (full range), ±90°.
    pub platform_pitch_full_deg: Option<f64>,
    /// Tag 91, platform roll (full range), ±90°.
    pub platform_roll_full_deg: Option<f64>,
    /// Every other tag, as it came (the encoder writes them back in tag order).
    pub unknown: Vec<RawItem>,
}

macro_rules! mapped_fields {
    ($($tag:literal => $field:ident $([$i:literal])?),* $(,)?) => {
        impl UasDatalink {
            /// The field of a scaled tag by number (`None` if `tag` is not a scaled tag).
            pub fn mapped_value_mut(&mut self, tag: u64) -> Option<&mut Option<f64>> {
                match tag {
                    $($tag => Some(&mut self.$field $([$i])?),)*
                    _ => None,
                }
            }

            /// The value of a scaled tag by number (`None` if absent or not a scaled tag).
            pub fn mapped_value(&self, tag: u64) -> Option<f64> {
                match tag {
                    $($tag => self.$field $([$i])?,)*
                    _ => None,
                }
            }
        }
    };
}

mapped_fields! {
    5 => platform_heading_deg, 6 => platform_pitch_deg, 7 => platform_roll_deg,
    8 => platform_true_airspeed_m_s, 9 => platform_indicated_airspeed_m_s,
    13 => sensor_latitude_deg, 14 => sensor_longitude_deg, 15 => sensor_true_altitude_m,
    16 => sensor_horizontal_fov_deg, 17 => sensor_vertical_fov_deg,
    18 => sensor_relative_azimuth_deg, 19 => sensor_relative_elevation_deg,
    20 => sensor_relative_roll_deg, 21 => slant_range_m, 22 => target_width_m,
    23 => frame_center_latitude_deg, 24 => frame_center_longitude_deg,
    25 => frame_center_elevation_m,
    26 => offset_corner_latitude_deg[0], 27 => offset_corner_longitude_deg[0],
    28 => offset_corner_latitude_deg[1], 29 => offset_corner_longitude_deg[1],
    30 => offset_corner_latitude_deg[2], 31 => offset_corner_longitude_deg[2],
    32 => offset_corner_latitude_deg[3], 33 => offset_corner_longitude_deg[3],
    40 => target_location_latitude_deg, 41 => target_location_longitude_deg,
    42 => target_location_elevation_m,
    45 => target_error_estimate_ce90_m, 46 => target_error_estimate_le90_m,
    56 => platform_ground_speed_m_s, 57 => ground_range_m,
    75 => sensor_ellipsoid_height_m, 78 => frame_center_hae_m,
    82 => corner_latitude_deg[0], 83 => corner_longitude_deg[0],
    84 => corner_latitude_deg[1], 85 => corner_longitude_deg[1],
    86 => corner_latitude_deg[2], 87 => corner_longitude_deg[2],
    88 => corner_latitude_deg[3], 89 => corner_longitude_deg[3],
    90 => platform_pitch_full_deg, 91 => platform_roll_full_deg,
}

/// Every tag this module decodes into a typed field, ascending (the encoder's order).
pub const KNOWN_TAGS: &[u64] = &[
    2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27,
    28, 29, 30, 31, 32, 33, 40, 41, 42, 45, 46, 47, 48, 56, 57, 65, 74, 75, 78, 82, 83, 84, 85, 86,
    87, 88, 89, 90, 91,
];

impl UasDatalink {
    fn string_slot(&mut self, tag: u64) -> Option<&mut Option<String>> {
        match tag {
            3 => Some(&mut self.mission_id),
            4 => Some(&mut self.platform_tail_number),
            10 => Some(&mut self.platform_designation),
            11 => Some(&mut self.image_source_sensor),
            12 => Some(&mut self.image_coordinate_system),
            _ => None,
        }
    }

    fn string_value(&self, tag: u64) -> Option<&str> {
        match tag {
            3 => self.mission_id.as_deref(),
            4 => self.platform_tail_number.as_deref(),
            10 => self.platform_designation.as_deref(),
            11 => self.image_source_sensor.as_deref(),
            12 => self.image_coordinate_system.as_deref(),
            _ => None,
        }
    }

    fn decode_item(&mut self, tag: u64, v: &[u8]) -> Result<(), Error> {
        if let Some(m) = mapping(tag) {
            if v.len() != m.bytes() {
                return Err(Error::BadLength {
                    tag,
                    len: v.len(),
                    allowed: "the tag's fixed length",
                });
            }
            if let Some(slot) = self.mapped_value_mut(tag) {
                *slot = Some(m.from_wire(v));
            }
            return Ok(());
        }
        if let Some(slot) = self.string_slot(tag) {
            if v.is_empty() || v.len() > 127 {
                return Err(Error::BadLength { tag, len: v.len(), allowed: "1..127" });
            }
            *slot = Some(set::read_string(tag, v)?);
            return Ok(());
        }
        let byte = |v: &[u8]| match v {
            [b] => Ok(*b),
            _ => Err(Error::BadLength { tag, len: v.len(), allowed: "1" }),
        };
        match tag {
            2 => self.precision_time_stamp_us = Some(set::read_u64_exact(2, v)?),
            47 => self.generic_flag_data = Some(byte(v)?),
            65 => self.uas_ls_version = Some(byte(v)?),
            48 => self.security = Some(SecurityLocalSet::decode_items(v)?),
            74 => self.vmti = Some(VmtiLocalSet::decode_items(v)?),
            _ => self.unknown.push(RawItem { tag, value: v.to_vec() }),
        }
        Ok(())
    }

    fn encode_item(&self, tag: u64, out: &mut Vec<u8>) {
        if let Some(m) = mapping(tag) {
            if let Some(w) = self.mapped_value(tag).and_then(|v| m.to_wire(v)) {
                let n = m.bytes();
                set::write_item(tag, &w.to_be_bytes()[8 - n..], out);
            }
            return;
        }
        if let Some(s) = self.string_value(tag) {
            let b = s.as_bytes();
            // ST 0601 strings are 1..127 bytes: cut at a character boundary.
            let mut n = b.len().min(127);
            while !s.is_char_boundary(n) {
                n -= 1;
            }
            if n > 0 {
                set::write_item(tag, &b[..n], out);
            }
            return;
        }
        match tag {
            2 => {
                if let Some(t) = self.precision_time_stamp_us {
                    set::write_item(2, &t.to_be_bytes(), out);
                }
            }
            47 => {
                if let Some(f) = self.generic_flag_data {
                    set::write_item(47, &[f], out);
                }
            }
            65 => {
                if let Some(f) = self.uas_ls_version {
                    set::write_item(65, &[f], out);
                }
            }
            48 => {
                if let Some(sec) = &self.security {
                    set::write_item_with(48, out, |o| sec.encode_items(o));
                }
            }
            74 => {
                if let Some(v) = &self.vmti {
                    set::write_item_with(74, out, |o| v.encode_items(o));
                }
            }
            _ => {}
        }
    }

    /// Appends the whole packet (key, length, items, checksum) to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        super::packet::encode_checksummed(&KEY, out, |out| {
            set::write_in_tag_order(KNOWN_TAGS, &self.unknown, 1, out, |tag, out| {
                self.encode_item(tag, out)
            });
        });
    }

    /// The whole packet as a new vector.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(320);
        self.encode(&mut v);
        v
    }
}

/// Decodes one whole ST 0601 packet (key, BER length, value; nothing after it). A checksum that
/// does not match is not an error: the packet is decoded and [`Decoded::checksum`] says so.
pub fn decode(packet: &[u8]) -> Result<Decoded<UasDatalink>, Error> {
    let mut p = UasDatalink::default();
    let checksum: ChecksumVerdict =
        super::packet::decode_checksummed(packet, &KEY, "ST 0601 UAS Datalink LS", |tag, v| {
            p.decode_item(tag, v)
        })?;
    Ok(Decoded { set: p, checksum })
}

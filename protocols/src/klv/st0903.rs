//! MISB ST 0903 VMTI (Video Moving Target Indicator) Local Set, the part that carries located
//! targets: the set's header items, and the VTarget series (tag 101) whose VTarget packs carry a
//! target id, the centroid and bounding-box pixels, the confidence, the target history, the
//! target location (tag 17, a location pack of IMAPB latitude/longitude/HAE with optional σ and
//! ρ) and the VTracker local set (tag 104: track UUID, detection status, start and end time,
//! algorithm, velocity pack). Other tags, at every level, are kept raw and written back in tag
//! order.
//!
//! The set travels standalone (its own Universal Label and checksum: [`decode`],
//! [`VmtiLocalSet::encode`]) or nested in ST 0601 tag 74, where the item's value is the set's
//! items alone — no key, no length, no checksum, the enclosing ST 0601 checksum covers them
//! ([`VmtiLocalSet::decode_items`], [`VmtiLocalSet::encode_items`]).
//!
//! Pixel numbers follow ST 0903: `row · frame_width + column + 1`, counting from 1.

use super::ber;
use super::error::Error;
use super::imapb::Imapb;
use super::packet::{Decoded, UniversalLabel};
use super::set::{self, RawItem};

/// The Universal Label of the VMTI Local Set.
pub const KEY: UniversalLabel = [
    0x06, 0x0E, 0x2B, 0x34, 0x02, 0x0B, 0x01, 0x01, 0x0E, 0x01, 0x03, 0x03, 0x06, 0x00, 0x00, 0x00,
];

/// The ST 0903 version this encoder implements (tag 4): ST 0903.6.
pub const VERSION: u64 = 6;

fn imapb(a: f64, b: f64, len: usize) -> Imapb {
    // The ranges below are constants for which Imapb::new always succeeds.
    Imapb::new(a, b, len).unwrap_or_else(|| unreachable!("constant IMAPB range"))
}

/// ST 0903 location pack mappings: latitude, longitude, HAE, σ, ρ.
pub fn location_mappings() -> [Imapb; 5] {
    [
        imapb(-90.0, 90.0, 4),
        imapb(-180.0, 180.0, 4),
        imapb(-900.0, 19_000.0, 2),
        imapb(0.0, 650.0, 2),
        imapb(-1.0, 1.0, 2),
    ]
}

/// ST 0903 velocity pack mappings (VTracker tag 10): east/north/up component (m/s), σ (m/s),
/// ρ.
pub fn velocity_mappings() -> [Imapb; 3] {
    [imapb(-900.0, 900.0, 2), imapb(0.0, 650.0, 2), imapb(-1.0, 1.0, 2)]
}

/// VMTI horizontal/vertical field of view mapping (tags 11, 12).
pub fn fov_mapping() -> Imapb {
    imapb(0.0, 180.0, 2)
}

/// A target location (ST 0903 location pack).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetLocation {
    /// Latitude, ±90° (IMAPB 4 bytes).
    pub latitude_deg: f64,
    /// Longitude, ±180° (IMAPB 4 bytes).
    pub longitude_deg: f64,
    /// Height above the WGS 84 ellipsoid, −900..19000 m (IMAPB 2 bytes).
    pub hae_m: f64,
    /// Standard deviations east, north, up, 0..650 m.
    pub sigma_m: Option<[f64; 3]>,
    /// Correlations east-north, east-up, north-up, ±1 (only with `sigma_m`).
    pub rho: Option<[f64; 3]>,
}

impl TargetLocation {
    fn decode(v: &[u8]) -> Result<Self, Error> {
        if !matches!(v.len(), 10 | 16 | 22) {
            return Err(Error::BadLength { tag: 17, len: v.len(), allowed: "10, 16 or 22" });
        }
        let [lat, lon, hae, sig, rho] = location_mappings();
        let three = |m: &Imapb, at: usize| three_of_two_bytes(m, v, at);
        Ok(Self {
            latitude_deg: lat.decode_f64(&v[0..4])?,
            longitude_deg: lon.decode_f64(&v[4..8])?,
            hae_m: hae.decode_f64(&v[8..10])?,
            sigma_m: if v.len() >= 16 { Some(three(&sig, 10)?) } else { None },
            rho: if v.len() == 22 { Some(three(&rho, 16)?) } else { None },
        })
    }

    fn encode(&self, out: &mut Vec<u8>) {
        let [lat, lon, hae, sig, rho] = location_mappings();
        lat.encode(self.latitude_deg, out);
        lon.encode(self.longitude_deg, out);
        hae.encode(self.hae_m, out);
        encode_sigma_rho(self.sigma_m, self.rho, (&sig, &rho), out);
    }
}

/// Three 2-byte IMAPB values of `m` from `v[at..at + 6]` (a pack's east/north/up triple).
fn three_of_two_bytes(m: &Imapb, v: &[u8], at: usize) -> Result<[f64; 3], Error> {
    Ok([
        m.decode_f64(&v[at..at + 2])?,
        m.decode_f64(&v[at + 2..at + 4])?,
        m.decode_f64(&v[at + 4..at + 6])?,
    ])
}

/// A pack's optional tail: the three σ, then (only with them) the three ρ, each 2-byte IMAPB.
fn encode_sigma_rho(
    sigma: Option<[f64; 3]>,
    rho: Option<[f64; 3]>,
    (sig_map, rho_map): (&Imapb, &Imapb),
    out: &mut Vec<u8>,
) {
    if let Some(s) = sigma {
        s.iter().for_each(|&x| sig_map.encode(x, out));
        if let Some(r) = rho {
            r.iter().for_each(|&x| rho_map.encode(x, out));
        }
    }
}

/// One VTarget pack of the VTarget series.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VTarget {
    /// Target id (BER-OID), unique within the VMTI stream.
    pub id: u64,
    /// Tag 1, centroid pixel number.
    pub centroid_pixel: Option<u64>,
    /// Tag 2, bounding box top-left pixel number.
    pub bbox_top_left_pixel: Option<u64>,
    /// Tag 3, bounding box bottom-right pixel number.
    pub bbox_bottom_right_pixel: Option<u64>,
    /// Tag 5, detection confidence, 0..100 %.
    pub confidence_pct: Option<u8>,
    /// Tag 6, target history: the number of previous times the target was detected
    /// (1–2 bytes).
    pub history: Option<u64>,
    /// Tag 17, target location.
    pub location: Option<TargetLocation>,
    /// Tag 19, centroid pixel row (from 1).
    pub centroid_row_px: Option<u64>,
    /// Tag 20, centroid pixel column (from 1).
    pub centroid_column_px: Option<u64>,
    /// Tag 104, the VTracker local set.
    pub tracker: Option<VTracker>,
    /// Every other tag, as it came.
    pub unknown: Vec<RawItem>,
}

/// A velocity pack (VTracker tag 10): east, north, up (m/s, IMAPB 2 bytes each, ±900), with
/// optional σ (0..650 m/s) and ρ east-north, east-up, north-up (±1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityPack {
    /// Velocity east, north, up, m/s.
    pub enu_mps: [f64; 3],
    /// Standard deviations east, north, up, m/s.
    pub sigma_mps: Option<[f64; 3]>,
    /// Correlations east-north, east-up, north-up (only with `sigma_mps`).
    pub rho: Option<[f64; 3]>,
}

impl VelocityPack {
    fn decode(v: &[u8]) -> Result<Self, Error> {
        if !matches!(v.len(), 6 | 12 | 18) {
            return Err(Error::BadLength { tag: 10, len: v.len(), allowed: "6, 12 or 18" });
        }
        let [vel, sig, rho] = velocity_mappings();
        let three = |m: &Imapb, at: usize| three_of_two_bytes(m, v, at);
        Ok(Self {
            enu_mps: three(&vel, 0)?,
            sigma_mps: if v.len() >= 12 { Some(three(&sig, 6)?) } else { None },
            rho: if v.len() == 18 { Some(three(&rho, 12)?) } else { None },
        })
    }

    fn encode(&self, out: &mut Vec<u8>) {
        let [vel, sig, rho] = velocity_mappings();
        self.enu_mps.iter().for_each(|&x| vel.encode(x, out));
        encode_sigma_rho(self.sigma_mps, self.rho, (&sig, &rho), out);
    }
}

/// The VTracker local set of a VTarget (tag 104): what a tracker knows of the target's track.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VTracker {
    /// Tag 1, the track's UUID (16 bytes, ISO/IEC 9834-8).
    pub track_id: Option<[u8; 16]>,
    /// Tag 2, detection status: 0 inactive, 1 active, 2 dropped, 3 stopped.
    pub detection_status: Option<u8>,
    /// Tag 3, time of the first observation, MISP µs (8 bytes).
    pub start_time_us: Option<u64>,
    /// Tag 4, time of the most recent observation, MISP µs (8 bytes).
    pub end_time_us: Option<u64>,
    /// Tag 6, the algorithm that made the track (0..127 bytes UTF-8).
    pub algorithm: Option<String>,
    /// Tag 7, track confidence, 0..100 %.
    pub confidence_pct: Option<u8>,
    /// Tag 10, velocity at the time of the last observation.
    pub velocity: Option<VelocityPack>,
    /// Every other tag, as it came.
    pub unknown: Vec<RawItem>,
}

/// VTracker detection status: the entity's detections are established or updated.
pub const DETECTION_ACTIVE: u8 = 1;
/// VTracker detection status: the entity could not be correlated with a detection for longer
/// than a threshold, and may resume.
pub const DETECTION_DROPPED: u8 = 2;

impl VTracker {
    fn decode(v: &[u8]) -> Result<Self, Error> {
        let mut t = Self::default();
        let mut seen = set::SeenTags::default();
        for it in set::Reader::new(v) {
            let it = it?;
            seen.insert(it.tag)?;
            let v = it.value;
            match it.tag {
                1 => {
                    let id: [u8; 16] = v.try_into().map_err(|_| Error::BadLength {
                        tag: 1,
                        len: v.len(),
                        allowed: "16",
                    })?;
                    t.track_id = Some(id);
                }
                2 => match v {
                    [s] if *s <= 3 => t.detection_status = Some(*s),
                    [_] => {
                        return Err(Error::BadValue { tag: 2, reason: "detection status above 3" });
                    }
                    _ => return Err(Error::BadLength { tag: 2, len: v.len(), allowed: "1" }),
                },
                3 => t.start_time_us = Some(set::read_u64_exact(3, v)?),
                4 => t.end_time_us = Some(set::read_u64_exact(4, v)?),
                6 => {
                    if v.len() > 127 {
                        return Err(Error::BadLength { tag: 6, len: v.len(), allowed: "0..127" });
                    }
                    t.algorithm = Some(set::read_string(6, v)?);
                }
                7 => t.confidence_pct = Some(confidence(7, v)?),
                10 => t.velocity = Some(VelocityPack::decode(v)?),
                tag => t.unknown.push(RawItem { tag, value: v.to_vec() }),
            }
        }
        Ok(t)
    }

    fn encode(&self, out: &mut Vec<u8>) {
        const TAGS: [u64; 7] = [1, 2, 3, 4, 6, 7, 10];
        set::write_in_tag_order(&TAGS, &self.unknown, 0, out, |tag, out| match tag {
            1 => {
                if let Some(id) = &self.track_id {
                    set::write_item(1, id, out);
                }
            }
            2 => {
                if let Some(s) = self.detection_status {
                    set::write_item(2, &[s], out);
                }
            }
            3 | 4 => {
                let t = if tag == 3 { self.start_time_us } else { self.end_time_us };
                if let Some(t) = t {
                    set::write_item(tag, &t.to_be_bytes(), out);
                }
            }
            6 => {
                if let Some(a) = &self.algorithm {
                    set::write_item(6, &a.as_bytes()[..str_prefix(a, 127)], out);
                }
            }
            7 => {
                if let Some(c) = self.confidence_pct {
                    set::write_item(7, &[c], out);
                }
            }
            _ => {
                if let Some(v) = &self.velocity {
                    set::write_item_with(10, out, |o| v.encode(o));
                }
            }
        });
    }
}

/// The length of the longest prefix of `s` of at most `max` bytes that ends on a character
/// boundary.
fn str_prefix(s: &str, max: usize) -> usize {
    let mut n = s.len().min(max);
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    n
}

/// A confidence byte, 0..100 %.
fn confidence(tag: u64, v: &[u8]) -> Result<u8, Error> {
    match v {
        [c] if *c <= 100 => Ok(*c),
        [_] => Err(Error::BadValue { tag, reason: "confidence above 100 %" }),
        _ => Err(Error::BadLength { tag, len: v.len(), allowed: "1" }),
    }
}

impl VTarget {
    fn decode(pack: &[u8]) -> Result<Self, Error> {
        let (id, n) = ber::read_oid(pack)?;
        let mut t = Self { id, ..Self::default() };
        let mut seen = set::SeenTags::default();
        for it in set::Reader::new(&pack[n..]) {
            let it = it?;
            seen.insert(it.tag)?;
            let v = it.value;
            match it.tag {
                1 => t.centroid_pixel = Some(set::read_uint(1, v, 8)?),
                2 => t.bbox_top_left_pixel = Some(set::read_uint(2, v, 8)?),
                3 => t.bbox_bottom_right_pixel = Some(set::read_uint(3, v, 8)?),
                5 => t.confidence_pct = Some(confidence(5, v)?),
                6 => t.history = Some(set::read_uint(6, v, 2)?),
                17 => t.location = Some(TargetLocation::decode(v)?),
                19 => t.centroid_row_px = Some(set::read_uint(19, v, 8)?),
                20 => t.centroid_column_px = Some(set::read_uint(20, v, 8)?),
                104 => t.tracker = Some(VTracker::decode(v)?),
                tag => t.unknown.push(RawItem { tag, value: v.to_vec() }),
            }
        }
        Ok(t)
    }

    fn encode(&self, out: &mut Vec<u8>) {
        ber::write_oid(self.id, out);
        let mut unknown: Vec<&RawItem> = self.unknown.iter().collect();
        unknown.sort_by_key(|r| r.tag);
        let mut u = unknown.into_iter().peekable();
        for tag in [1u64, 2, 3, 5, 6, 17, 19, 20, 104] {
            while let Some(r) = u.next_if(|r| r.tag < tag) {
                set::write_item(r.tag, &r.value, out);
            }
            let uint = |v: Option<u64>, out: &mut Vec<u8>| {
                if let Some(v) = v {
                    set::write_item_with(tag, out, |o| set::write_uint(v, o));
                }
            };
            match tag {
                1 => uint(self.centroid_pixel, out),
                2 => uint(self.bbox_top_left_pixel, out),
                3 => uint(self.bbox_bottom_right_pixel, out),
                5 => uint(self.confidence_pct.map(u64::from), out),
                6 => uint(self.history.map(|h| h.min(0xFFFF)), out),
                17 => {
                    if let Some(l) = &self.location {
                        set::write_item_with(17, out, |o| l.encode(o));
                    }
                }
                19 => uint(self.centroid_row_px, out),
                20 => uint(self.centroid_column_px, out),
                _ => {
                    if let Some(t) = &self.tracker {
                        set::write_item_with(104, out, |o| t.encode(o));
                    }
                }
            }
        }
        for r in u {
            set::write_item(r.tag, &r.value, out);
        }
    }
}

/// One VMTI local set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VmtiLocalSet {
    /// Tag 2, precision time stamp, MISP µs since 1970.
    pub precision_time_stamp_us: Option<u64>,
    /// Tag 3, VMTI system name.
    pub system_name: Option<String>,
    /// Tag 4, ST 0903 version.
    pub version: Option<u64>,
    /// Tag 5, total number of targets detected in the frame.
    pub total_targets: Option<u64>,
    /// Tag 6, number of targets reported.
    pub reported_targets: Option<u64>,
    /// Tag 7, motion imagery frame number.
    pub frame_number: Option<u64>,
    /// Tag 8, frame width (pixels).
    pub frame_width_px: Option<u64>,
    /// Tag 9, frame height (pixels).
    pub frame_height_px: Option<u64>,
    /// Tag 10, VMTI source sensor.
    pub source_sensor: Option<String>,
    /// Tag 11, VMTI horizontal field of view, 0..180° (IMAPB 2 bytes).
    pub horizontal_fov_deg: Option<f64>,
    /// Tag 12, VMTI vertical field of view, 0..180° (IMAPB 2 bytes).
    pub vertical_fov_deg: Option<f64>,
    /// Tag 101, the VTarget series (`Some(vec![])` for an empty series item).
    pub targets: Option<Vec<VTarget>>,
    /// Every other tag (e.g. 102 algorithm series, 103 ontology series), as it came.
    pub unknown: Vec<RawItem>,
}

impl VmtiLocalSet {
    fn decode_item(&mut self, tag: u64, v: &[u8]) -> Result<(), Error> {
        let string = |v: &[u8]| -> Result<String, Error> {
            if v.len() > 127 {
                return Err(Error::BadLength { tag, len: v.len(), allowed: "0..127" });
            }
            set::read_string(tag, v)
        };
        match tag {
            2 => self.precision_time_stamp_us = Some(set::read_u64_exact(2, v)?),
            3 => self.system_name = Some(string(v)?),
            4 => self.version = Some(set::read_uint(4, v, 2)?),
            5 => self.total_targets = Some(set::read_uint(5, v, 3)?),
            6 => self.reported_targets = Some(set::read_uint(6, v, 3)?),
            7 => self.frame_number = Some(set::read_uint(7, v, 4)?),
            8 => self.frame_width_px = Some(set::read_uint(8, v, 3)?),
            9 => self.frame_height_px = Some(set::read_uint(9, v, 3)?),
            10 => self.source_sensor = Some(string(v)?),
            11 => self.horizontal_fov_deg = Some(fov_mapping().decode_f64(v)?),
            12 => self.vertical_fov_deg = Some(fov_mapping().decode_f64(v)?),
            101 => {
                let mut targets = Vec::new();
                let mut rest = v;
                while !rest.is_empty() {
                    let (len, n) = ber::read_length(rest)?;
                    let pack = rest.get(n..n + len).ok_or(Error::Truncated {
                        what: "VTarget pack",
                        need: len,
                        have: rest.len() - n,
                    })?;
                    targets.push(VTarget::decode(pack)?);
                    rest = &rest[n + len..];
                }
                self.targets = Some(targets);
            }
            _ => self.unknown.push(RawItem { tag, value: v.to_vec() }),
        }
        Ok(())
    }

    fn encode_item(&self, tag: u64, out: &mut Vec<u8>) {
        let uint = |v: Option<u64>, out: &mut Vec<u8>| {
            if let Some(v) = v {
                set::write_item_with(tag, out, |o| set::write_uint(v, o));
            }
        };
        let string = |v: &Option<String>, out: &mut Vec<u8>| {
            if let Some(s) = v {
                let mut n = s.len().min(127);
                while !s.is_char_boundary(n) {
                    n -= 1;
                }
                set::write_item(tag, &s.as_bytes()[..n], out);
            }
        };
        let fov = |v: Option<f64>, out: &mut Vec<u8>| {
            if let Some(v) = v {
                set::write_item_with(tag, out, |o| fov_mapping().encode(v, o));
            }
        };
        match tag {
            2 => {
                if let Some(t) = self.precision_time_stamp_us {
                    set::write_item(2, &t.to_be_bytes(), out);
                }
            }
            3 => string(&self.system_name, out),
            4 => uint(self.version, out),
            5 => uint(self.total_targets, out),
            6 => uint(self.reported_targets, out),
            7 => uint(self.frame_number, out),
            8 => uint(self.frame_width_px, out),
            9 => uint(self.frame_height_px, out),
            10 => string(&self.source_sensor, out),
            11 => fov(self.horizontal_fov_deg, out),
            12 => fov(self.vertical_fov_deg, out),
            _ => {
                if let Some(targets) = &self.targets {
                    set::write_item_with(101, out, |o| {
                        let mut pack = Vec::new();
                        for t in targets {
                            pack.clear();
                            t.encode(&mut pack);
                            ber::write_length(pack.len(), o);
                            o.extend_from_slice(&pack);
                        }
                    });
                }
            }
        }
    }

    /// Appends the whole packet (key, length, items, checksum) to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        super::packet::encode_checksummed(&KEY, out, |out| self.encode_items(out));
    }

    /// Appends the set's items alone, in tag order (no key, length or checksum): the value of
    /// ST 0601 tag 74.
    pub fn encode_items(&self, out: &mut Vec<u8>) {
        const TAGS: [u64; 12] = [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 101];
        set::write_in_tag_order(&TAGS, &self.unknown, 1, out, |tag, out| {
            self.encode_item(tag, out)
        });
    }

    /// Decodes the items of a set nested without key and checksum (the value of ST 0601 tag
    /// 74). A duplicate tag is an error; a tag 1 (a checksum has no place here) is ignored.
    pub fn decode_items(value: &[u8]) -> Result<Self, Error> {
        let mut s = Self::default();
        let mut seen = set::SeenTags::default();
        for it in set::Reader::new(value) {
            let it = it?;
            seen.insert(it.tag)?;
            if it.tag != 1 {
                s.decode_item(it.tag, it.value)?;
            }
        }
        Ok(s)
    }

    /// The whole packet as a new vector.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::new();
        self.encode(&mut v);
        v
    }
}

/// Decodes one whole ST 0903 packet; a checksum that does not match is reported in
/// [`Decoded::checksum`], not as an error.
pub fn decode(packet: &[u8]) -> Result<Decoded<VmtiLocalSet>, Error> {
    let mut s = VmtiLocalSet::default();
    let checksum = super::packet::decode_checksummed(packet, &KEY, "ST 0903 VMTI LS", |tag, v| {
        s.decode_item(tag, v)
    })?;
    Ok(Decoded { set: s, checksum })
}

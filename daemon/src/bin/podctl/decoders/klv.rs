//! `podctl decode --format klv|ts`: MISB KLV packets, bare (a `.klv` file, `podd`'s
//! `[outputs.klv] file`, `ffmpeg -map 0:d -f data`) or in an MPEG-TS (`.ts`, a capture of the
//! UDP output), one JSON object per packet.
//!
//! * **KLV**: protocols' streaming [`Framer`] finds the packets (ST 0601, ST 0903, ST 0102,
//!   ST 1107 keys) and resynchronises after garbage one byte at a time. An ST 0601 packet is
//!   decoded ([`st0601::decode`]) into its tags by name, with units in the names (`_deg`, `_m`,
//!   `_us`); out-of-range values (the reserved value) are `null`; tags the decoder does not
//!   know are listed raw (`unknown`: tag and hex). Every packet line says `checksum`: `valid`,
//!   `mismatch` (with `checksum_stored` and `checksum_computed`) or `missing`. An ST 0903 VMTI
//!   set, standalone or nested in ST 0601 tag 74 (`vmti`), gives its header tags by name and
//!   each VTarget (`targets`: id, centroid pixel and its row/column from 1 (and tags 19/20
//!   when given), bounding-box pixel numbers, confidence,
//!   history, location with σ east/north/up and ρ, and the VTracker's track UUID, detection
//!   status, start/end time, algorithm and velocity east/north/up with σ and ρ); ST 1107 packets their tags by name
//!   in the set's own units (`_semicircles`, `_mm` on the focal plane, `_m`) and each ST 1010
//!   SDCC-FLP (tag 32) as `sdcc_flp` σ and ρ; ST 0102 packets their key and length. A packet
//!   that does not decode is a line with `error`.
//! * **TS**: 188-byte packets found by their sync byte (out of sync, a 0x47 followed by another
//!   188 bytes later; in sync, a 0x47 right after the last packet; anything else is skipped and
//!   counted); PAT → PMT → the KLV streams: stream type
//!   0x06 with the `KLVA` registration descriptor (asynchronous) or stream type 0x15
//!   (synchronous, metadata AU cells). Their PES packets are reassembled per PID (a continuity
//!   counter gap drops the PES being assembled, counted in `decode_errors`), the payload (the
//!   AU cells' data for 0x15) goes through the KLV framer, and each packet line also has the
//!   PES `pts` (90 kHz) and the `pid`. PSI sections with a bad CRC-32 count as `crc_errors`.

use std::collections::HashMap;
use std::io::{self, Write};

use protocols::klv::framer::{Framer, Packet};
use protocols::klv::{ChecksumVerdict, st0102, st0601, st0903, st1010, st1107};
use serde_json::{Map, Value, json};

use super::summary::Summary;
use podd::klv::ts::{PACKET, crc32_mpeg2};

/// The name of a set by its key.
fn set_name(key: &[u8; 16]) -> &'static str {
    if *key == st0601::KEY {
        "st0601"
    } else if *key == st0903::KEY {
        "st0903"
    } else if *key == st0102::KEY {
        "st0102"
    } else if *key == st1107::KEY {
        "st1107"
    } else {
        "unknown"
    }
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02X}")).collect()
}

fn checksum_fields(c: &ChecksumVerdict, m: &mut Map<String, Value>, sum: &mut Summary) {
    match *c {
        ChecksumVerdict::Valid => {
            m.insert("checksum".into(), "valid".into());
        }
        ChecksumVerdict::Mismatch { stored, computed } => {
            sum.crc_errors += 1;
            m.insert("checksum".into(), "mismatch".into());
            m.insert("checksum_stored".into(), format!("{stored:04X}").into());
            m.insert("checksum_computed".into(), format!("{computed:04X}").into());
        }
        ChecksumVerdict::Missing => {
            sum.crc_errors += 1;
            m.insert("checksum".into(), "missing".into());
        }
    }
}

/// The tags of an ST 0601 packet by name (absent tags left out).
fn uas_fields(p: &st0601::UasDatalink, m: &mut Map<String, Value>) {
    macro_rules! put {
        ($($f:ident),* $(,)?) => {
            $(if let Some(v) = &p.$f {
                m.insert(stringify!($f).into(), json!(v));
            })*
        };
    }
    put!(
        precision_time_stamp_us,
        mission_id,
        platform_tail_number,
        platform_heading_deg,
        platform_pitch_deg,
        platform_roll_deg,
        platform_true_airspeed_m_s,
        platform_indicated_airspeed_m_s,
        platform_designation,
        image_source_sensor,
        image_coordinate_system,
        sensor_latitude_deg,
        sensor_longitude_deg,
        sensor_true_altitude_m,
        sensor_horizontal_fov_deg,
        sensor_vertical_fov_deg,
        sensor_relative_azimuth_deg,
        sensor_relative_elevation_deg,
        sensor_relative_roll_deg,
        slant_range_m,
        target_width_m,
        frame_center_latitude_deg,
        frame_center_longitude_deg,
        frame_center_elevation_m,
        target_location_latitude_deg,
        target_location_longitude_deg,
        target_location_elevation_m,
        target_error_estimate_ce90_m,
        target_error_estimate_le90_m,
        generic_flag_data,
        platform_ground_speed_m_s,
        ground_range_m,
        uas_ls_version,
        sensor_ellipsoid_height_m,
        frame_center_hae_m,
        platform_pitch_full_deg,
        platform_roll_full_deg,
    );
    macro_rules! corners {
        ($($f:ident),* $(,)?) => {
            $(if p.$f.iter().any(Option::is_some) {
                m.insert(stringify!($f).into(), json!(p.$f));
            })*
        };
    }
    corners!(
        offset_corner_latitude_deg,
        offset_corner_longitude_deg,
        corner_latitude_deg,
        corner_longitude_deg
    );
    if let Some(v) = &p.vmti {
        let mut vm = Map::new();
        vmti_fields(v, &mut vm);
        m.insert("vmti".into(), Value::Object(vm));
    }
    if let Some(s) = &p.security {
        let mut sec = Map::new();
        let mut put = |k: &str, v: Value| {
            if !v.is_null() {
                sec.insert(k.into(), v);
            }
        };
        put("classification", json!(s.classification));
        put("classifying_country_coding_method", json!(s.classifying_country_coding_method));
        put("classifying_country", json!(s.classifying_country));
        put("object_country_coding_method", json!(s.object_country_coding_method));
        put("object_country_codes", json!(s.object_country_codes));
        put("version", json!(s.version));
        if !s.unknown.is_empty() {
            let u: Vec<Value> =
                s.unknown.iter().map(|i| json!({"tag": i.tag, "hex": hex(&i.value)})).collect();
            put("unknown", Value::Array(u));
        }
        m.insert("security".into(), Value::Object(sec));
    }
    if !p.unknown.is_empty() {
        let u: Vec<Value> =
            p.unknown.iter().map(|i| json!({"tag": i.tag, "hex": hex(&i.value)})).collect();
        m.insert("unknown".into(), Value::Array(u));
    }
}

/// Inserts the non-null `(key, value)` pairs into `m`.
fn put_some(m: &mut Map<String, Value>, kv: impl IntoIterator<Item = (&'static str, Value)>) {
    for (k, v) in kv {
        if !v.is_null() {
            m.insert(k.into(), v);
        }
    }
}

fn raw_items(items: &[protocols::klv::set::RawItem]) -> Value {
    items.iter().map(|i| json!({"tag": i.tag, "hex": hex(&i.value)})).collect()
}

/// A UUID in its canonical text form (8-4-4-4-12 lowercase hex digits).
fn uuid_text(u: &[u8; 16]) -> String {
    let h: String = u.iter().map(|b| format!("{b:02x}")).collect();
    format!("{}-{}-{}-{}-{}", &h[..8], &h[8..12], &h[12..16], &h[16..20], &h[20..])
}

/// An ST 0903 VMTI set's tags by name, its VTargets with their location and VTracker.
fn vmti_fields(s: &st0903::VmtiLocalSet, m: &mut Map<String, Value>) {
    put_some(
        m,
        [
            ("precision_time_stamp_us", json!(s.precision_time_stamp_us)),
            ("system_name", json!(s.system_name)),
            ("version", json!(s.version)),
            ("total_targets", json!(s.total_targets)),
            ("reported_targets", json!(s.reported_targets)),
            ("frame_number", json!(s.frame_number)),
            ("frame_width_px", json!(s.frame_width_px)),
            ("frame_height_px", json!(s.frame_height_px)),
            ("source_sensor", json!(s.source_sensor)),
            ("horizontal_fov_deg", json!(s.horizontal_fov_deg)),
            ("vertical_fov_deg", json!(s.vertical_fov_deg)),
        ],
    );
    let width = s.frame_width_px.filter(|w| *w > 0);
    if let Some(targets) = &s.targets {
        let list: Vec<Value> = targets
            .iter()
            .map(|t| {
                let mut o = Map::new();
                o.insert("id".into(), json!(t.id));
                // Pixel number n = row · width + column + 1 (rows and columns from 0 here).
                let rc = t.centroid_pixel.zip(width).filter(|(n, _)| *n > 0).map(|(n, w)| {
                    let z = n - 1;
                    (z / w + 1, z % w + 1)
                });
                put_some(
                    &mut o,
                    [
                        ("centroid_pixel", json!(t.centroid_pixel)),
                        ("centroid_row", json!(rc.map(|r| r.0))),
                        ("centroid_column", json!(rc.map(|r| r.1))),
                        ("centroid_row_px", json!(t.centroid_row_px)),
                        ("centroid_column_px", json!(t.centroid_column_px)),
                        ("bbox_top_left_pixel", json!(t.bbox_top_left_pixel)),
                        ("bbox_bottom_right_pixel", json!(t.bbox_bottom_right_pixel)),
                        ("confidence_pct", json!(t.confidence_pct)),
                        ("history", json!(t.history)),
                    ],
                );
                if let Some(l) = &t.location {
                    let mut lo = Map::new();
                    put_some(
                        &mut lo,
                        [
                            ("lat_deg", json!(l.latitude_deg)),
                            ("lon_deg", json!(l.longitude_deg)),
                            ("hae_m", json!(l.hae_m)),
                            ("sigma_enu_m", json!(l.sigma_m)),
                            ("rho_en_eu_nu", json!(l.rho)),
                        ],
                    );
                    o.insert("location".into(), Value::Object(lo));
                }
                if let Some(tr) = &t.tracker {
                    let mut to = Map::new();
                    put_some(
                        &mut to,
                        [
                            ("track_uuid", json!(tr.track_id.map(|u| uuid_text(&u)))),
                            ("detection_status", json!(tr.detection_status)),
                            ("start_time_us", json!(tr.start_time_us)),
                            ("end_time_us", json!(tr.end_time_us)),
                            ("algorithm", json!(tr.algorithm)),
                            ("confidence_pct", json!(tr.confidence_pct)),
                        ],
                    );
                    if let Some(v) = &tr.velocity {
                        put_some(
                            &mut to,
                            [
                                ("velocity_enu_mps", json!(v.enu_mps)),
                                ("velocity_sigma_enu_mps", json!(v.sigma_mps)),
                                ("velocity_rho_en_eu_nu", json!(v.rho)),
                            ],
                        );
                    }
                    if !tr.unknown.is_empty() {
                        to.insert("unknown".into(), raw_items(&tr.unknown));
                    }
                    o.insert("tracker".into(), Value::Object(to));
                }
                if !t.unknown.is_empty() {
                    o.insert("unknown".into(), raw_items(&t.unknown));
                }
                Value::Object(o)
            })
            .collect();
        m.insert("targets".into(), Value::Array(list));
    }
    if !s.unknown.is_empty() {
        m.insert("unknown".into(), raw_items(&s.unknown));
    }
}

/// The tags of an ST 1107 packet by name, in the set's own units (semicircles, mm on the focal
/// plane); an SDCC-FLP (tag 32) as its σ and ρ (absent tags left out).
fn metric_fields(p: &st1107::MetricGeopositioning, m: &mut Map<String, Value>) {
    let v = |x: Option<st1107::Imapped>| x.map(|x| x.value);
    let mut put = |k: &str, v: Value| {
        if !v.is_null() && v != json!([null, null, null]) {
            m.insert(k.into(), v);
        }
    };
    put("precision_time_stamp_us", json!(p.precision_time_stamp_us));
    put("document_version", json!(p.document_version));
    put("sensor_ecef_position_m", json!(p.sensor_ecef_position_m.map(v)));
    put("sensor_ecef_velocity_m_s", json!(p.sensor_ecef_velocity_m_s.map(v)));
    put("sensor_absolute_azimuth_semicircles", json!(v(p.sensor_absolute_azimuth_semicircles)));
    put("sensor_absolute_pitch_semicircles", json!(v(p.sensor_absolute_pitch_semicircles)));
    put("sensor_absolute_roll_semicircles", json!(v(p.sensor_absolute_roll_semicircles)));
    put("principal_point_offset_x_mm", json!(v(p.principal_point_offset_x_mm)));
    put("principal_point_offset_y_mm", json!(v(p.principal_point_offset_y_mm)));
    put("effective_focal_length_mm", json!(v(p.effective_focal_length_mm)));
    put("effective_focal_length_extended_mm", json!(v(p.effective_focal_length_extended_mm)));
    put("image_rows", json!(p.image_rows));
    put("image_columns", json!(p.image_columns));
    put("pixel_size_x_mm", json!(v(p.pixel_size_x_mm)));
    put("pixel_size_y_mm", json!(v(p.pixel_size_y_mm)));
    put("slant_range_m", json!(p.slant_range_m));
    put("slant_range_pedigree", json!(p.slant_range_pedigree));
    put("line_coordinate", json!(p.line_coordinate));
    put("sample_coordinate", json!(p.sample_coordinate));
    put("leap_seconds", json!(p.leap_seconds));
    let mut sdcc = Vec::new();
    let mut unknown = Vec::new();
    for i in &p.unknown {
        match (i.tag, st1010::decode(&i.value, None)) {
            (32, Ok(d)) => sdcc.push(json!({"n": d.n, "sigma": d.sigma, "rho": d.rho})),
            _ => unknown.push(json!({"tag": i.tag, "hex": hex(&i.value)})),
        }
    }
    if !sdcc.is_empty() {
        m.insert("sdcc_flp".into(), Value::Array(sdcc));
    }
    if !unknown.is_empty() {
        m.insert("unknown".into(), Value::Array(unknown));
    }
}

/// Decodes bare KLV into JSON lines.
#[derive(Debug, Default)]
pub(crate) struct KlvDecoder {
    framer: Framer,
}

impl KlvDecoder {
    /// Feed a chunk; writes the packets it completes.
    pub(crate) fn feed(
        &mut self,
        chunk: &[u8],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        self.feed_with(chunk, &[], out, sum)
    }

    /// Feed a chunk whose packets get the extra fields `extra` (the TS `pid` and `pts`).
    fn feed_with(
        &mut self,
        chunk: &[u8],
        extra: &[(&str, Value)],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        self.framer.feed(chunk);
        self.drain(extra, out, sum)
    }

    fn drain(
        &mut self,
        extra: &[(&str, Value)],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        let before = self.framer.stats().skipped_bytes;
        while let Some(p) = self.framer.poll() {
            packet_line(&p, extra, out, sum)?;
        }
        sum.bytes_skipped += self.framer.stats().skipped_bytes - before;
        Ok(())
    }

    /// End of input: gives up on an incomplete packet and scans the rest.
    pub(crate) fn finish(&mut self, out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        self.framer.finish();
        self.drain(&[], out, sum)
    }
}

/// One packet's JSON line.
fn packet_line(
    p: &Packet,
    extra: &[(&str, Value)],
    out: &mut impl Write,
    sum: &mut Summary,
) -> io::Result<()> {
    sum.frames += 1;
    let name = set_name(&p.key);
    sum.count("klv", name);
    let mut m = Map::new();
    m.insert("proto".into(), "klv".into());
    m.insert("set".into(), name.into());
    m.insert("len".into(), p.bytes.len().into());
    for (k, v) in extra {
        m.insert((*k).into(), v.clone());
    }
    match name {
        "st0601" => match st0601::decode(&p.bytes) {
            Ok(d) => {
                checksum_fields(&d.checksum, &mut m, sum);
                uas_fields(&d.set, &mut m);
            }
            Err(e) => {
                sum.decode_errors += 1;
                m.insert("error".into(), e.to_string().into());
            }
        },
        "st0903" => match st0903::decode(&p.bytes) {
            Ok(d) => {
                checksum_fields(&d.checksum, &mut m, sum);
                vmti_fields(&d.set, &mut m);
            }
            Err(e) => {
                sum.decode_errors += 1;
                m.insert("error".into(), e.to_string().into());
            }
        },
        "st1107" => match st1107::decode(&p.bytes) {
            Ok(d) => {
                checksum_fields(&d.checksum, &mut m, sum);
                metric_fields(&d.set, &mut m);
            }
            Err(e) => {
                sum.decode_errors += 1;
                m.insert("error".into(), e.to_string().into());
            }
        },
        _ => {
            sum.unknown += 1;
        }
    }
    serde_json::to_writer(&mut *out, &Value::Object(m))?;
    out.write_all(b"\n")
}

/// A PES packet being reassembled on a KLV PID.
#[derive(Debug, Default)]
struct Pes {
    buf: Vec<u8>,
    /// The continuity counter expected next.
    next_cc: Option<u8>,
    /// Synchronous (0x15: AU cells) rather than asynchronous.
    sync: bool,
}

/// Decodes an MPEG-TS's KLV streams into JSON lines.
#[derive(Debug, Default)]
pub(crate) struct TsDecoder {
    buf: Vec<u8>,
    /// The last packet ended where the buffer now starts.
    locked: bool,
    pmt_pids: Vec<u16>,
    klv: HashMap<u16, Pes>,
    /// One KLV framer per stream.
    framers: HashMap<u16, KlvDecoder>,
}

/// TS packet size, bytes.
pub(crate) const TS_PACKET: usize = PACKET;

/// Longest PES kept while waiting for its end (a KLV packet is at most 64 KiB).
const MAX_PES: usize = 1 << 17;

impl TsDecoder {
    /// Feed a chunk.
    pub(crate) fn feed(
        &mut self,
        chunk: &[u8],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        self.buf.extend_from_slice(chunk);
        self.scan(false, out, sum)
    }

    /// End of input.
    pub(crate) fn finish(&mut self, out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        self.scan(true, out, sum)?;
        // PES still open: complete ones were handed out when their length was reached; an
        // unbounded one (length 0) ends here.
        let pids: Vec<u16> = self.klv.keys().copied().collect();
        for pid in pids {
            if let Some(p) = self.klv.get_mut(&pid) {
                let b = std::mem::take(&mut p.buf);
                if !b.is_empty() {
                    self.pes_done(pid, &b, out, sum)?;
                }
            }
        }
        let mut pids: Vec<u16> = self.framers.keys().copied().collect();
        pids.sort_unstable();
        for pid in pids {
            if let Some(f) = self.framers.get_mut(&pid) {
                f.finish(out, sum)?;
            }
        }
        Ok(())
    }

    fn scan(&mut self, eof: bool, out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        let mut pos = 0;
        let buf = std::mem::take(&mut self.buf);
        while pos + PACKET <= buf.len() {
            if buf[pos] != 0x47 {
                self.locked = false;
                pos += 1;
                sum.bytes_skipped += 1;
                continue;
            }
            // In sync, a packet follows the last one; out of sync, the next packet's sync byte
            // must confirm this one (unless the input ends here).
            if !self.locked {
                match buf.get(pos + PACKET) {
                    Some(&0x47) => {}
                    None if eof => {}
                    None => break,
                    Some(_) => {
                        pos += 1;
                        sum.bytes_skipped += 1;
                        continue;
                    }
                }
                self.locked = true;
            }
            self.ts_packet(&buf[pos..pos + PACKET], out, sum)?;
            pos += PACKET;
        }
        if eof {
            sum.bytes_skipped += (buf.len() - pos) as u64;
            pos = buf.len();
        }
        self.buf = buf;
        self.buf.drain(..pos);
        Ok(())
    }

    fn ts_packet(&mut self, p: &[u8], out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        sum.count("ts", "packets");
        let start = p[1] & 0x40 != 0;
        let pid = (u16::from(p[1] & 0x1F) << 8) | u16::from(p[2]);
        let afc = (p[3] >> 4) & 3;
        let cc = p[3] & 0x0F;
        let mut at = 4;
        if afc & 2 != 0 {
            at += 1 + usize::from(p[4]);
        }
        if afc & 1 == 0 || at > PACKET {
            if at > PACKET {
                sum.decode_errors += 1;
            }
            return Ok(());
        }
        let payload = &p[at..];
        if pid == 0 {
            if start && let Some(s) = section(payload, sum) {
                self.pat(s);
            }
        } else if self.pmt_pids.contains(&pid) {
            if start && let Some(s) = section(payload, sum) {
                self.pmt(s);
            }
        } else if let Some(pes) = self.klv.get_mut(&pid) {
            if pes.next_cc.is_some_and(|n| n != cc) && !start {
                // A lost TS packet: the PES being assembled is incomplete.
                sum.decode_errors += 1;
                pes.buf.clear();
                pes.next_cc = None;
                return Ok(());
            }
            pes.next_cc = Some((cc + 1) & 0x0F);
            if start {
                let prev = std::mem::take(&mut pes.buf);
                pes.buf.extend_from_slice(payload);
                if !prev.is_empty() {
                    self.pes_done(pid, &prev, out, sum)?;
                }
            } else if !pes.buf.is_empty() {
                pes.buf.extend_from_slice(payload);
            }
            let Some(pes) = self.klv.get_mut(&pid) else { return Ok(()) };
            // A PES with a length is complete when that many bytes are in.
            if pes.buf.len() >= 6 {
                let len = usize::from(u16::from_be_bytes([pes.buf[4], pes.buf[5]]));
                if len != 0 && pes.buf.len() >= 6 + len {
                    let mut b = std::mem::take(&mut pes.buf);
                    b.truncate(6 + len);
                    self.pes_done(pid, &b, out, sum)?;
                } else if pes.buf.len() > MAX_PES {
                    sum.decode_errors += 1;
                    pes.buf.clear();
                }
            }
        }
        Ok(())
    }

    fn pat(&mut self, s: &[u8]) {
        if s[0] != 0x00 {
            return;
        }
        // After the 8 header bytes: (program_number, PID) pairs, then the CRC.
        let body = &s[8..s.len() - 4];
        for e in body.chunks_exact(4) {
            let program = u16::from_be_bytes([e[0], e[1]]);
            let pid = (u16::from(e[2] & 0x1F) << 8) | u16::from(e[3]);
            if program != 0 && !self.pmt_pids.contains(&pid) {
                self.pmt_pids.push(pid);
            }
        }
    }

    fn pmt(&mut self, s: &[u8]) {
        if s[0] != 0x02 || s.len() < 16 {
            return;
        }
        let program_info = usize::from(u16::from_be_bytes([s[10] & 0x0F, s[11]]));
        let end = s.len() - 4;
        let mut i = 12 + program_info;
        while i + 5 <= end {
            let stream_type = s[i];
            let pid = (u16::from(s[i + 1] & 0x1F) << 8) | u16::from(s[i + 2]);
            let es_len = usize::from(u16::from_be_bytes([s[i + 3] & 0x0F, s[i + 4]]));
            let es = s.get(i + 5..(i + 5 + es_len).min(end)).unwrap_or(&[]);
            let klva = descriptors(es).any(|(tag, d)| tag == 0x05 && d.starts_with(b"KLVA"));
            let is_klv = stream_type == 0x15 || (stream_type == 0x06 && klva);
            if is_klv {
                self.klv.entry(pid).or_default().sync = stream_type == 0x15;
            }
            i += 5 + es_len;
        }
    }

    fn pes_done(
        &mut self,
        pid: u16,
        pes: &[u8],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        let sync = self.klv.get(&pid).is_some_and(|p| p.sync);
        let Some((pts, data)) = pes_payload(pes) else {
            sum.decode_errors += 1;
            return Ok(());
        };
        let mut extra = vec![("pid", json!(pid))];
        if let Some(t) = pts {
            extra.push(("pts", json!(t)));
        }
        let framer = self.framers.entry(pid).or_default();
        if sync {
            // Metadata AU cells: service id, sequence number, flags, 16-bit length, data.
            let mut rest = data;
            while rest.len() >= 5 {
                let len = usize::from(u16::from_be_bytes([rest[3], rest[4]]));
                let Some(cell) = rest.get(5..5 + len) else {
                    sum.decode_errors += 1;
                    break;
                };
                framer.feed_with(cell, &extra, out, sum)?;
                rest = &rest[5 + len..];
            }
            Ok(())
        } else {
            framer.feed_with(data, &extra, out, sum)
        }
    }
}

/// The PSI section at the start of a payload (pointer field first), CRC checked.
fn section<'a>(payload: &'a [u8], sum: &mut Summary) -> Option<&'a [u8]> {
    let ptr = usize::from(*payload.first()?);
    let s = payload.get(1 + ptr..)?;
    if s.len() < 3 {
        return None;
    }
    let len = usize::from(u16::from_be_bytes([s[1] & 0x0F, s[2]]));
    let s = s.get(..3 + len)?;
    if s.len() < 12 {
        return None;
    }
    if crc32_mpeg2(s) != 0 {
        sum.crc_errors += 1;
        return None;
    }
    Some(s)
}

/// The (tag, body) of each descriptor in a descriptor loop.
fn descriptors(mut d: &[u8]) -> impl Iterator<Item = (u8, &[u8])> {
    std::iter::from_fn(move || {
        if d.len() < 2 {
            return None;
        }
        let (tag, len) = (d[0], usize::from(d[1]));
        let body = d.get(2..2 + len)?;
        d = &d[2 + len..];
        Some((tag, body))
    })
}

/// A PES packet's PTS (if any) and payload.
fn pes_payload(p: &[u8]) -> Option<(Option<u64>, &[u8])> {
    if p.len() < 9 || p[..3] != [0, 0, 1] {
        return None;
    }
    let header_len = usize::from(p[8]);
    let data = p.get(9 + header_len..)?;
    let pts = (p[7] & 0x80 != 0 && header_len >= 5).then(|| {
        let b = &p[9..14];
        (u64::from(b[0] >> 1 & 0x07) << 30)
            | (u64::from(b[1]) << 22)
            | (u64::from(b[2] >> 1) << 15)
            | (u64::from(b[3]) << 7)
            | u64::from(b[4] >> 1)
    });
    Some((pts, data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use podd::klv::ts::TsWriter;

    fn packet(t_us: u64) -> Vec<u8> {
        st0601::UasDatalink {
            precision_time_stamp_us: Some(t_us),
            mission_id: Some("M".into()),
            platform_heading_deg: Some(90.0),
            ..Default::default()
        }
        .to_bytes()
    }

    fn lines(out: &[u8]) -> Vec<Value> {
        out.split(|&b| b == b'\n')
            .filter(|l| !l.is_empty())
            .map(|l| serde_json::from_slice(l).unwrap())
            .collect()
    }

    #[test]
    fn klv_resyncs_after_garbage_and_reports_a_bad_checksum() {
        let mut bad = packet(2);
        let n = bad.len();
        bad[n - 1] ^= 0xFF;
        let input =
            [b"garbage\x06\x0E\x2B\x34".to_vec(), packet(1), bad, b"tail".to_vec()].concat();
        let (mut d, mut out, mut sum) = (KlvDecoder::default(), Vec::new(), Summary::new("klv"));
        // Byte by byte: the framer waits for what it needs.
        for b in input.chunks(1) {
            d.feed(b, &mut out, &mut sum).unwrap();
        }
        d.finish(&mut out, &mut sum).unwrap();
        let l = lines(&out);
        assert_eq!(l.len(), 2, "{l:?}");
        assert_eq!(l[0]["checksum"], "valid");
        assert_eq!(l[0]["precision_time_stamp_us"], 1);
        assert_eq!(l[0]["mission_id"], "M");
        assert_eq!(l[0]["platform_heading_deg"].as_f64().unwrap().round(), 90.0);
        assert_eq!(l[1]["checksum"], "mismatch");
        assert_eq!((sum.frames, sum.crc_errors), (2, 1));
        assert_eq!(sum.bytes_skipped, 11 + 4);
    }

    #[test]
    fn ts_gives_each_packet_with_its_pts_in_both_carriages_and_survives_garbage() {
        for carriage in [podd::klv::ts::Carriage::Async, podd::klv::ts::Carriage::Sync] {
            let mut w = TsWriter::with_carriage(carriage);
            let mut ts = b"junk".to_vec();
            for i in 0..5 {
                w.write_klv(1_000_000_000 + i * 40_000_000, &packet(i as u64), &mut ts);
            }
            let (mut d, mut out, mut sum) = (TsDecoder::default(), Vec::new(), Summary::new("ts"));
            for c in ts.chunks(100) {
                d.feed(c, &mut out, &mut sum).unwrap();
            }
            d.finish(&mut out, &mut sum).unwrap();
            let l = lines(&out);
            assert_eq!(l.len(), 5, "{carriage:?}: {l:?}");
            for (i, v) in l.iter().enumerate() {
                assert_eq!(v["pts"], 90_000 + i as u64 * 3600, "{carriage:?}");
                assert_eq!(v["checksum"], "valid");
                assert_eq!(v["precision_time_stamp_us"], i as u64);
            }
            assert_eq!(sum.bytes_skipped, 4);
        }
    }

    #[test]
    fn truncated_and_random_input_never_panics() {
        let mut w = TsWriter::new();
        let mut ts = Vec::new();
        w.write_klv(0, &packet(7), &mut ts);
        let mut x = 0x1234_5678u32;
        for cut in (0..ts.len()).step_by(7) {
            let mut input = ts[..cut].to_vec();
            for _ in 0..50 {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                input.push(x as u8);
            }
            let (mut t, mut k) = (TsDecoder::default(), KlvDecoder::default());
            let (mut out, mut sum) = (Vec::new(), Summary::new("x"));
            t.feed(&input, &mut out, &mut sum).unwrap();
            t.finish(&mut out, &mut sum).unwrap();
            k.feed(&input, &mut out, &mut sum).unwrap();
            k.finish(&mut out, &mut sum).unwrap();
        }
    }
}

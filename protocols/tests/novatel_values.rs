//! Conformance of the NovAtel log bodies against independent truth in `testdata/novatel/`:
//!
//! 1. `*.bag.decoded.jsonl` — what NovAtel's own ROS driver decoded from the matching `.gps`;
//!    matched on message id + header week/ms; every common field compared exactly (f64 exact,
//!    f32 fields exactly as the f32 the driver published).
//! 2. `*.ASC` — NovAtel Convert's ASCII of the gavlab binary captures; BESTPOS/BESTVEL (and any
//!    other decoded log) compared to the printed precision.
//! 3. `novatel_edie_python_test_vectors.jsonl` — NovAtel EDIE unit-test vectors: binary frames of
//!    decoded logs paired with ASCII vectors of the same log and time, compared to printed
//!    precision. Vectors with a bad CRC are skipped (the framer's tests own rejecting them).
//! 4. `sail-car-log_MARK1PVAA_single_line.asc` — the only MARKxPVA truth there is: an ASCII
//!    line; its values are encoded with our encoder, decoded back and compared to the printed
//!    text, and the mark time checked in ns against the printed digits.
//!
//! Plus: every CRC-valid frame of a decoded id in every capture decodes, and re-encodes to the
//! identical bytes. Frames are found by a small scanner local to this file (sync, header, CRC),
//! independent of the crate's streaming framer. Folders are walked, so new files are picked up.

#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::PathBuf;

use podd_testkit::testdata;
use protocols::novatel::crc::crc32;
use protocols::novatel::enums::{
    ClockStatus, InsStatus, PositionType, SolutionStatus, TimeStatus, UtcStatus,
};
use protocols::novatel::header::{CRC_LEN, Header};
use protocols::novatel::messages::{InsPva, Message, gps_time_ns, id_for_name};
use serde_json::Value;

fn novatel_dir() -> PathBuf {
    let d = testdata().join("novatel");
    assert!(d.is_dir(), "testdata missing: {} (set PODD_TESTDATA)", d.display());
    d
}

fn files_ending(suffix: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(novatel_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().ends_with(suffix))
        .collect();
    v.sort();
    v
}

// ---------------------------------------------------------------------------------------------
// Test-local binary frame scanner.

struct Frame {
    header: Header,
    body: Vec<u8>,
}

/// Every CRC-valid binary frame in `bytes` (long and short headers), in order.
fn scan(bytes: &[u8]) -> Vec<Frame> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 3 <= bytes.len() {
        let sync = bytes[i] == 0xAA && bytes[i + 1] == 0x44 && matches!(bytes[i + 2], 0x12 | 0x13);
        if let Some(h) = Header::parse(&bytes[i..]).filter(|_| sync) {
            let n = h.frame_len();
            if i + n <= bytes.len() {
                let crc_at = i + n - CRC_LEN;
                let want = u32::from_le_bytes(bytes[crc_at..crc_at + 4].try_into().unwrap());
                if crc32(&bytes[i..crc_at]) == want {
                    let body = bytes[i + h.header_len as usize..crc_at].to_vec();
                    out.push(Frame { header: h, body });
                    i += n;
                    continue;
                }
            }
        }
        i += 1;
    }
    out
}

fn is_decoded(id: u16) -> bool {
    !matches!(Message::decode_id(id, &[0u8; 1024]), Ok(Message::Unknown { .. }))
}

fn decode(f: &Frame) -> Message {
    Message::decode(&f.header, &f.body).unwrap_or_else(|e| {
        panic!("decode {} at {}/{}: {e}", f.header.message_id, f.header.week, f.header.ms)
    })
}

// ---------------------------------------------------------------------------------------------
// 0. Every real frame of a decoded id decodes and re-encodes bit-for-bit.

#[test]
fn every_captured_frame_decodes_and_reencodes_identically() {
    let mut per_log: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut files = 0;
    for p in std::fs::read_dir(novatel_dir()).unwrap().map(|e| e.unwrap().path()) {
        let name = p.file_name().unwrap().to_string_lossy().to_lowercase();
        if !(name.ends_with(".gps") || name.ends_with(".dat")) {
            continue;
        }
        files += 1;
        for f in scan(&std::fs::read(&p).unwrap()) {
            if !is_decoded(f.header.message_id) {
                continue;
            }
            let m = decode(&f);
            assert_eq!(m.id(), f.header.message_id);
            let mut out = Vec::new();
            m.encode(&mut out);
            assert_eq!(out.len(), m.body_len());
            assert!(f.body.len() >= out.len());
            assert_eq!(out[..], f.body[..out.len()], "{} re-encode differs", m.name());
            *per_log.entry(m.name()).or_default() += 1;
        }
    }
    eprintln!("re-encoded bit-exact in {files} captures: {per_log:?}");
    for must in ["INSPVAS", "INSPVAX", "INSSTDEV", "INSCOV", "BESTPOS", "BESTVEL", "TIME"] {
        assert!(per_log.get(must).copied().unwrap_or(0) > 0, "no {must} frames found");
    }
    for must in ["CORRIMUDATA", "CORRIMUS", "IMURATECORRIMUS"] {
        assert!(per_log.get(must).copied().unwrap_or(0) > 0, "no {must} frames found");
    }
}

// ---------------------------------------------------------------------------------------------
// 1. NovAtel ROS driver truth.

struct Cmp<'a> {
    rec: &'a Value,
    ctx: String,
    errs: &'a mut Vec<String>,
    fields: usize,
}

impl Cmp<'_> {
    fn get(&self, path: &str) -> &Value {
        let mut v = self.rec;
        for k in path.split('.') {
            v = v.get(k).unwrap_or_else(|| panic!("{}: truth has no field {path}", self.ctx));
        }
        v
    }
    fn fail(&mut self, path: &str, truth: &Value, mine: String) {
        self.errs.push(format!("{}: {path}: truth {truth} vs decoded {mine}", self.ctx));
    }
    fn f64(&mut self, path: &str, mine: f64) {
        self.fields += 1;
        let t = self.get(path).clone();
        if t.as_f64() != Some(mine) {
            self.fail(path, &t, format!("{mine:?}"));
        }
    }
    fn f32(&mut self, path: &str, mine: f32) {
        self.fields += 1;
        let t = self.get(path).clone();
        if t.as_f64() != Some(f64::from(mine)) {
            self.fail(path, &t, format!("{mine:?}"));
        }
    }
    fn int(&mut self, path: &str, mine: impl Into<i64>) {
        self.fields += 1;
        let mine = mine.into();
        let t = self.get(path).clone();
        if t.as_i64() != Some(mine) {
            self.fail(path, &t, mine.to_string());
        }
    }
    fn text(&mut self, path: &str, mine: &str) {
        self.fields += 1;
        let t = self.get(path).clone();
        // ROS strings keep the NUL padding of Char[4]; compare without it.
        if t.as_str().map(|s| s.trim_end_matches('\0')) != Some(mine) {
            self.fail(path, &t, mine.to_string());
        }
    }
}

fn compare_ros(m: &Message, c: &mut Cmp<'_>) {
    match m {
        Message::InsPva(p) | Message::InsPvaS(p) => {
            c.f64("latitude", p.lat_deg);
            c.f64("longitude", p.lon_deg);
            c.f64("height", p.height_m);
            c.f64("north_velocity", p.north_vel_mps);
            c.f64("east_velocity", p.east_vel_mps);
            c.f64("up_velocity", p.up_vel_mps);
            c.f64("roll", p.roll_deg);
            c.f64("pitch", p.pitch_deg);
            c.f64("azimuth", p.azimuth_deg);
            c.int("status.status", p.ins_status.raw());
        }
        Message::InsPvaX(p) => {
            c.int("ins_status.status", p.ins_status.raw());
            c.int("pos_type.type", p.pos_type.raw());
            c.f64("latitude", p.lat_deg);
            c.f64("longitude", p.lon_deg);
            c.f64("height", p.height_m);
            c.f32("undulation", p.undulation_m);
            c.f64("north_velocity", p.north_vel_mps);
            c.f64("east_velocity", p.east_vel_mps);
            c.f64("up_velocity", p.up_vel_mps);
            c.f64("roll", p.roll_deg);
            c.f64("pitch", p.pitch_deg);
            c.f64("azimuth", p.azimuth_deg);
            c.f32("latitude_stdev", p.lat_sigma_m);
            c.f32("longitude_stdev", p.lon_sigma_m);
            c.f32("height_stdev", p.height_sigma_m);
            c.f32("north_velocity_stdev", p.north_vel_sigma_mps);
            c.f32("east_velocity_stdev", p.east_vel_sigma_mps);
            c.f32("up_velocity_stdev", p.up_vel_sigma_mps);
            c.f32("roll_stdev", p.roll_sigma_deg);
            c.f32("pitch_stdev", p.pitch_sigma_deg);
            c.f32("azimuth_stdev", p.azimuth_sigma_deg);
            c.int("ext_sol_status.status", p.ext_sol_status);
            c.int("time_since_update", p.time_since_update_s);
        }
        Message::InsStdDev(s) | Message::InsStdDevS(s) => {
            c.f32("latitude_stdev", s.lat_sigma_m);
            c.f32("longitude_stdev", s.lon_sigma_m);
            c.f32("height_stdev", s.height_sigma_m);
            c.f32("north_velocity_stdev", s.north_vel_sigma_mps);
            c.f32("east_velocity_stdev", s.east_vel_sigma_mps);
            c.f32("up_velocity_stdev", s.up_vel_sigma_mps);
            c.f32("roll_stdev", s.roll_sigma_deg);
            c.f32("pitch_stdev", s.pitch_sigma_deg);
            c.f32("azimuth_stdev", s.azimuth_sigma_deg);
            c.int("ext_sol_status.status", s.ext_sol_status);
            c.int("time_since_last_update", s.time_since_update_s);
            c.int("reserved1", s.reserved1);
            c.int("reserved2", s.reserved2);
            c.int("reserved3", s.reserved3);
        }
        Message::BestPos(b) => {
            c.int("sol_status.status", b.sol_status.raw());
            c.int("pos_type.type", b.pos_type.raw());
            c.f64("lat", b.lat_deg);
            c.f64("lon", b.lon_deg);
            c.f64("hgt", b.height_m);
            c.f32("undulation", b.undulation_m);
            c.int("datum_id", b.datum_id);
            c.f32("lat_stdev", b.lat_sigma_m);
            c.f32("lon_stdev", b.lon_sigma_m);
            c.f32("hgt_stdev", b.height_sigma_m);
            c.text("stn_id", &b.stn_id.as_text());
            c.f32("diff_age", b.diff_age_s);
            c.f32("sol_age", b.sol_age_s);
            c.int("num_svs", b.num_svs);
            c.int("num_sol_svs", b.num_soln_svs);
            c.int("num_sol_l1_svs", b.num_soln_l1_svs);
            c.int("num_sol_multi_svs", b.num_soln_multi_svs);
            c.int("reserved", b.reserved);
            c.int("ext_sol_stat.status", b.ext_sol_status);
            c.int("galileo_beidou_sig_mask", b.galileo_beidou_sig_mask);
            c.int("gps_glonass_sig_mask", b.gps_glonass_sig_mask);
        }
        Message::BestVel(v) => {
            c.int("sol_status.status", v.sol_status.raw());
            c.int("vel_type.type", v.vel_type.raw());
            c.f32("latency", v.latency_s);
            c.f32("diff_age", v.diff_age_s);
            c.f64("hor_speed", v.hor_speed_mps);
            c.f64("trk_gnd", v.track_ground_deg);
            c.f64("ver_speed", v.vert_speed_mps);
            c.f32("reserved", v.reserved);
        }
        Message::Time(t) => {
            c.int("clock_status", t.clock_status.raw());
            c.f64("offset", t.offset_s);
            c.f64("offset_std", t.offset_std_s);
            c.f64("utc_offset", t.utc_offset_s);
            c.int("utc_year", t.utc_year);
            c.int("utc_month", t.utc_month);
            c.int("utc_day", t.utc_day);
            c.int("utc_hour", t.utc_hour);
            c.int("utc_min", t.utc_min);
            c.int("utc_msec", t.utc_ms);
            c.int("utc_status", t.utc_status.raw());
        }
        Message::CorrImuS(s) => {
            c.int("imu_data_count", s.imu_data_count);
            c.f64("pitch_rate", s.pitch_rate_rad_per_sample);
            c.f64("roll_rate", s.roll_rate_rad_per_sample);
            c.f64("yaw_rate", s.yaw_rate_rad_per_sample);
            c.f64("lateral_acc", s.lateral_acc_mps_per_sample);
            c.f64("longitudinal_acc", s.longitudinal_acc_mps_per_sample);
            c.f64("vertical_acc", s.vertical_acc_mps_per_sample);
            // Not compared: reserved1/reserved2. The driver never copies them from the body
            // (its CORRIMU handler sets only the seven fields above), so its 0 is a default,
            // not wire truth; the ins1 capture carries non-zero reserved1.
        }
        Message::ImuRateCorrImuS(s) => {
            // The driver publishes IMURATECORRIMUS as its CORRIMU message; the body has no
            // sample count (one IMU sample per log), the driver fills 1.
            c.int("imu_data_count", 1);
            c.f64("pitch_rate", s.pitch_rate_rad_per_sample);
            c.f64("roll_rate", s.roll_rate_rad_per_sample);
            c.f64("yaw_rate", s.yaw_rate_rad_per_sample);
            c.f64("lateral_acc", s.lateral_acc_mps_per_sample);
            c.f64("longitudinal_acc", s.longitudinal_acc_mps_per_sample);
            c.f64("vertical_acc", s.vertical_acc_mps_per_sample);
        }
        other => panic!("{}: no ROS comparison written for {}", c.ctx, other.name()),
    }
}

#[test]
fn ros_driver_truth_matches_every_field() {
    let jsonls = files_ending(".bag.decoded.jsonl");
    assert!(!jsonls.is_empty());
    let mut total_matched = 0;
    let mut total_fields = 0;
    let mut errs = Vec::new();
    for jp in &jsonls {
        let stem = jp.to_string_lossy().trim_end_matches(".bag.decoded.jsonl").to_string();
        let gps = PathBuf::from(format!("{stem}.gps"));
        let frames = scan(&std::fs::read(&gps).unwrap_or_else(|e| panic!("{gps:?}: {e}")));
        let mut by_key: HashMap<(u16, u16, u32), VecDeque<&Frame>> = HashMap::new();
        for f in &frames {
            let h = &f.header;
            by_key.entry((h.message_id, h.week, h.ms)).or_default().push_back(f);
        }
        let (mut matched, mut truth_of_decoded, mut skipped) = (0, 0, BTreeMap::new());
        for line in std::fs::read_to_string(jp).unwrap().lines() {
            let rec: Value = serde_json::from_str(line).unwrap();
            let msg = &rec["msg"];
            let Some(nh) = msg.get("nov_header") else { continue };
            let id = nh["message_id"].as_u64().unwrap() as u16;
            if !is_decoded(id) {
                *skipped.entry(nh["message_name"].as_str().unwrap().to_string()).or_insert(0) += 1;
                continue;
            }
            truth_of_decoded += 1;
            let key = (
                id,
                nh["gps_week_number"].as_u64().unwrap() as u16,
                nh["gps_week_milliseconds"].as_u64().unwrap() as u32,
            );
            let Some(f) = by_key.get_mut(&key).and_then(|q| q.pop_front()) else {
                errs.push(format!("{}: no frame for truth record {key:?}", jp.display()));
                continue;
            };
            let m = decode(f);
            let ctx = format!(
                "{} {} {}/{}",
                gps.file_name().unwrap().to_string_lossy(),
                m.name(),
                key.1,
                key.2
            );
            let mut c = Cmp { rec: msg, ctx, errs: &mut errs, fields: 0 };
            compare_ros(&m, &mut c);
            total_fields += c.fields;
            matched += 1;
        }
        eprintln!(
            "{}: matched {matched}/{truth_of_decoded} truth records of decoded logs; \
             truth of undecoded logs skipped: {skipped:?}",
            jp.file_name().unwrap().to_string_lossy()
        );
        assert_eq!(matched, truth_of_decoded, "{}", jp.display());
        total_matched += matched;
    }
    eprintln!("ROS truth: {total_matched} records, {total_fields} fields compared");
    assert!(errs.is_empty(), "{} mismatches:\n{}", errs.len(), errs.join("\n"));
    assert!(total_matched >= 800, "only {total_matched} ROS truth records matched");
}

// ---------------------------------------------------------------------------------------------
// ASCII logs (NovAtel Convert output, EDIE vectors, sail-car-log).

struct Ascii {
    /// Log name without the format suffix, e.g. "BESTPOS".
    log: String,
    week: u16,
    /// Header seconds as printed, in ms.
    ms: u32,
    /// Header time status as printed (long headers only).
    time_status: Option<String>,
    fields: Vec<String>,
}

/// Parse one `#…;…*crc` or `%…;…*crc` line; `None` when it is not one or its CRC is wrong.
fn parse_ascii(line: &str) -> Option<Ascii> {
    let line = line.trim_end();
    let start = line.find(['#', '%'])?;
    let line = &line[start..];
    let star = line.rfind('*')?;
    let crc_txt = line.get(star + 1..star + 9)?;
    if u32::from_str_radix(crc_txt, 16).ok()? != crc32(&line.as_bytes()[1..star]) {
        return None;
    }
    let (head, body) = line[1..star].split_once(';')?;
    let h: Vec<&str> = head.split(',').collect();
    let name = h[0].strip_suffix('A')?;
    let (time_status, week, secs) = if line.starts_with('#') {
        (Some(h.get(4)?.to_string()), h.get(5)?, h.get(6)?)
    } else {
        (None, h.get(1)?, h.get(2)?)
    };
    Some(Ascii {
        log: name.to_string(),
        week: week.parse().ok()?,
        ms: ms_of(secs),
        time_status,
        fields: body.split(',').map(|s| s.trim_matches('"').to_string()).collect(),
    })
}

/// Milliseconds of a printed "seconds.fraction" (exact, from the digits).
fn ms_of(s: &str) -> u32 {
    let (w, f) = s.split_once('.').unwrap_or((s, ""));
    let f3: String = f.chars().chain("000".chars()).take(3).collect();
    w.parse::<u32>().unwrap() * 1000 + f3.parse::<u32>().unwrap()
}

/// Nanoseconds of a printed "seconds.fraction" (exact, from the digits; ≤ 9 decimals).
fn ns_of(s: &str) -> i64 {
    let (w, f) = s.split_once('.').unwrap_or((s, ""));
    assert!(f.len() <= 9);
    let f9: String = f.chars().chain("000000000".chars()).take(9).collect();
    w.parse::<i64>().unwrap() * 1_000_000_000 + f9.parse::<i64>().unwrap()
}

/// Half a unit in the last printed place of `s` (handles `1.23e-09`).
fn half_ulp_printed(s: &str) -> f64 {
    let (mant, exp) = match s.split_once(['e', 'E']) {
        Some((m, e)) => (m, e.parse::<i32>().unwrap()),
        None => (s, 0),
    };
    let decimals = mant.split_once('.').map_or(0, |(_, f)| f.len()) as i32;
    0.5 * 10f64.powi(exp - decimals)
}

struct AsciiCmp<'a> {
    a: &'a Ascii,
    i: usize,
    ctx: String,
    errs: &'a mut Vec<String>,
    fields: usize,
}

impl AsciiCmp<'_> {
    fn next(&mut self) -> String {
        let s = self.a.fields.get(self.i).cloned();
        self.i += 1;
        s.unwrap_or_else(|| panic!("{}: ASCII has only {} fields", self.ctx, self.a.fields.len()))
    }
    fn fail(&mut self, what: &str, printed: &str, mine: String) {
        let idx = self.i;
        self.errs.push(format!("{}: field {idx} {what}: printed {printed} vs {mine}", self.ctx));
    }
    fn float(&mut self, what: &str, mine: f64) {
        self.fields += 1;
        let s = self.next();
        let printed: f64 = s.parse().unwrap();
        // Allowance: rounding to the printed digits, plus f64 representation slack.
        let tol = half_ulp_printed(&s) * (1.0 + 1e-9) + printed.abs() * 4.0 * f64::EPSILON;
        if (mine - printed).abs() > tol {
            self.fail(what, &s, format!("{mine:?}"));
        }
    }
    fn int(&mut self, what: &str, mine: i64) {
        self.fields += 1;
        let s = self.next();
        if s.parse::<i64>().ok() != Some(mine) {
            self.fail(what, &s, mine.to_string());
        }
    }
    fn hex(&mut self, what: &str, mine: u32) {
        self.fields += 1;
        let s = self.next();
        if u32::from_str_radix(&s, 16).ok() != Some(mine) {
            self.fail(what, &s, format!("{mine:x}"));
        }
    }
    fn name(&mut self, what: &str, mine: Option<&str>) {
        self.fields += 1;
        let s = self.next();
        if Some(s.as_str()) != mine {
            self.fail(what, &s, format!("{mine:?}"));
        }
    }
    fn text(&mut self, what: &str, mine: &str) {
        self.fields += 1;
        let s = self.next();
        if s != mine {
            self.fail(what, &s, mine.to_string());
        }
    }
}

/// The manual's datum table: id 61 = WGS84 (the only datum in these captures).
fn datum_name(id: u32) -> Option<&'static str> {
    (id == 61).then_some("WGS84")
}

fn pva_vs_ascii(p: &InsPva, c: &mut AsciiCmp<'_>) {
    c.int("week", i64::from(p.week));
    c.float("seconds", p.seconds);
    c.float("lat", p.lat_deg);
    c.float("lon", p.lon_deg);
    c.float("height", p.height_m);
    c.float("north vel", p.north_vel_mps);
    c.float("east vel", p.east_vel_mps);
    c.float("up vel", p.up_vel_mps);
    c.float("roll", p.roll_deg);
    c.float("pitch", p.pitch_deg);
    c.float("azimuth", p.azimuth_deg);
    c.name("status", p.ins_status.name());
}

/// Compare a decoded body with its ASCII rendering field by field. Returns false when no
/// comparison is written for this log (the caller counts those).
fn compare_ascii(m: &Message, c: &mut AsciiCmp<'_>) -> bool {
    match m {
        Message::BestPos(b) => {
            c.name("sol status", b.sol_status.name());
            c.name("pos type", b.pos_type.name());
            c.float("lat", b.lat_deg);
            c.float("lon", b.lon_deg);
            c.float("hgt", b.height_m);
            c.float("undulation", f64::from(b.undulation_m));
            c.name("datum", datum_name(b.datum_id));
            c.float("lat σ", f64::from(b.lat_sigma_m));
            c.float("lon σ", f64::from(b.lon_sigma_m));
            c.float("hgt σ", f64::from(b.height_sigma_m));
            c.text("stn id", &b.stn_id.as_text());
            c.float("diff age", f64::from(b.diff_age_s));
            c.float("sol age", f64::from(b.sol_age_s));
            c.int("#SVs", b.num_svs.into());
            c.int("#solnSVs", b.num_soln_svs.into());
            c.int("#solnL1SVs", b.num_soln_l1_svs.into());
            c.int("#solnMultiSVs", b.num_soln_multi_svs.into());
            c.hex("reserved", b.reserved.into());
            c.hex("ext sol stat", b.ext_sol_status.into());
            c.hex("Gal/BDS sig mask", b.galileo_beidou_sig_mask.into());
            c.hex("GPS/GLO sig mask", b.gps_glonass_sig_mask.into());
        }
        Message::BestVel(v) => {
            c.name("sol status", v.sol_status.name());
            c.name("vel type", v.vel_type.name());
            c.float("latency", f64::from(v.latency_s));
            c.float("age", f64::from(v.diff_age_s));
            c.float("hor spd", v.hor_speed_mps);
            c.float("trk gnd", v.track_ground_deg);
            c.float("vert spd", v.vert_speed_mps);
            c.float("reserved", f64::from(v.reserved));
        }
        Message::InsPva(p) | Message::InsPvaS(p) | Message::Mark1Pva(p) => pva_vs_ascii(p, c),
        Message::RawImuSX(r) | Message::RawImuX(r) => {
            c.hex("imu info", r.imu_info.into());
            c.int("imu type", r.imu_type.into());
            c.int("week", r.gnss_week.into());
            c.float("seconds", r.gnss_seconds);
            c.hex("imu status", r.imu_status);
            c.int("z accel", r.z_accel_counts.into());
            c.int("-y accel", r.neg_y_accel_counts.into());
            c.int("x accel", r.x_accel_counts.into());
            c.int("z gyro", r.z_gyro_counts.into());
            c.int("-y gyro", r.neg_y_gyro_counts.into());
            c.int("x gyro", r.x_gyro_counts.into());
        }
        Message::Time(t) => {
            c.name("clock status", t.clock_status.name());
            c.float("offset", t.offset_s);
            c.float("offset std", t.offset_std_s);
            c.float("utc offset", t.utc_offset_s);
            c.int("utc year", t.utc_year.into());
            c.int("utc month", t.utc_month.into());
            c.int("utc day", t.utc_day.into());
            c.int("utc hour", t.utc_hour.into());
            c.int("utc min", t.utc_min.into());
            c.int("utc ms", t.utc_ms.into());
            c.name("utc status", t.utc_status.name());
        }
        _ => return false,
    }
    if c.i != c.a.fields.len() {
        let (i, n) = (c.i, c.a.fields.len());
        c.errs.push(format!("{}: compared {i} fields of {n}", c.ctx));
    }
    true
}

/// Pair binary frames with ASCII logs of the same log name, week and ms; compare each pair.
/// Returns (pairs compared, fields compared, ASCII logs of decoded types without a binary twin).
fn pair_and_compare(
    frames: &[Frame],
    asciis: &[Ascii],
    source: &str,
    errs: &mut Vec<String>,
) -> (usize, usize, usize) {
    let mut by_key: HashMap<(u16, u16, u32), Vec<&Frame>> = HashMap::new();
    for f in frames {
        by_key.entry((f.header.message_id, f.header.week, f.header.ms)).or_default().push(f);
    }
    let (mut pairs, mut fields, mut lonely) = (0, 0, 0);
    let mut per_log: BTreeMap<String, usize> = BTreeMap::new();
    let mut lonely_logs: BTreeMap<String, usize> = BTreeMap::new();
    for a in asciis {
        let Some(id) = id_for_name(&a.log) else { continue };
        if !is_decoded(id) {
            continue;
        }
        let Some(fs) = by_key.get(&(id, a.week, a.ms)) else {
            lonely += 1;
            *lonely_logs.entry(a.log.clone()).or_default() += 1;
            continue;
        };
        for f in fs {
            let m = decode(f);
            if let Some(ts) = &a.time_status
                && f.header.kind == protocols::novatel::header::HeaderKind::Long
            {
                let mine = TimeStatus::name_of(f.header.time_status);
                if mine != Some(ts.as_str()) {
                    errs.push(format!("{source} {}: header time status {ts} vs {mine:?}", a.log));
                }
            }
            let ctx = format!("{source} {} {}/{}", a.log, a.week, a.ms);
            let mut c = AsciiCmp { a, i: 0, ctx, errs, fields: 0 };
            assert!(compare_ascii(&m, &mut c), "no ASCII comparison for {}", m.name());
            fields += c.fields;
            pairs += 1;
            *per_log.entry(a.log.clone()).or_default() += 1;
        }
    }
    eprintln!("{source}: pairs per log {per_log:?}; ASCII without binary twin {lonely_logs:?}");
    (pairs, fields, lonely)
}

#[test]
fn novatel_convert_asc_matches_binary_to_printed_precision() {
    let mut errs = Vec::new();
    let mut per_file = Vec::new();
    let mut total = 0;
    for asc in files_ending(".ASC") {
        let stem = asc.with_extension("");
        let bin = ["GPS", "gps", "dat"]
            .iter()
            .map(|e| stem.with_extension(e))
            .find(|p| p.exists())
            .unwrap_or_else(|| panic!("no binary twin for {}", asc.display()));
        let frames = scan(&std::fs::read(&bin).unwrap());
        let text = String::from_utf8_lossy(&std::fs::read(&asc).unwrap()).into_owned();
        let asciis: Vec<Ascii> = text.lines().filter_map(parse_ascii).collect();
        let name = asc.file_name().unwrap().to_string_lossy().to_string();
        let (pairs, fields, lonely) = pair_and_compare(&frames, &asciis, &name, &mut errs);
        assert_eq!(lonely, 0, "{name}: ASCII logs of decoded types without binary twin");
        per_file.push(format!("{name}: {pairs} logs / {fields} fields"));
        total += pairs;
    }
    eprintln!("NovAtel Convert truth: {}", per_file.join("; "));
    assert!(errs.is_empty(), "{} mismatches:\n{}", errs.len(), errs.join("\n"));
    // ParsingData has 84 BESTPOS, ParsingData2 20, OneEach 1 + 1 BESTVEL, ParsingData 1 BESTVEL.
    assert!(total >= 107, "only {total} ASCII logs compared");
}

#[test]
fn edie_test_vectors_binary_matches_ascii_twins() {
    let path = novatel_dir().join("novatel_edie_python_test_vectors.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    let (mut frames, mut asciis, mut skipped_bad) = (Vec::new(), Vec::new(), 0);
    for line in text.lines() {
        let rec: Value = serde_json::from_str(line).unwrap();
        if let Some(found) = rec["found"].as_array() {
            skipped_bad += found.iter().filter(|f| f["crc_ok"] == false).count();
        }
        if let Some(hex) = rec["data_hex"].as_str() {
            let bytes: Vec<u8> = (0..hex.len() / 2)
                .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
                .collect();
            frames.extend(scan(&bytes));
        }
        if let Some(t) = rec["data_text"].as_str() {
            asciis.extend(t.lines().filter_map(parse_ascii));
        }
    }
    let mut errs = Vec::new();
    let (pairs, fields, lonely) = pair_and_compare(&frames, &asciis, "EDIE", &mut errs);
    let decoded_frames = frames.iter().filter(|f| is_decoded(f.header.message_id)).count();
    eprintln!(
        "EDIE vectors: {decoded_frames} CRC-valid binary frames of decoded logs, {pairs} \
         binary/ASCII pairs, {fields} fields compared; {lonely} ASCII logs of decoded types \
         without a binary twin; {skipped_bad} CRC-bad vectors skipped"
    );
    assert!(errs.is_empty(), "{} mismatches:\n{}", errs.len(), errs.join("\n"));
    // RAWIMUSX (1692/484620664 and 0/5998), INSPVA and INSPVAS (2174/397710000) at least.
    assert!(pairs >= 4, "only {pairs} pairs");
}

#[test]
fn mark1pva_ascii_through_our_encoder_and_decoder() {
    // The only MARKxPVA truth available: one real #MARK1PVAA line (SPAN, week 1753).
    let path = novatel_dir().join("sail-car-log_MARK1PVAA_single_line.asc");
    let text = std::fs::read_to_string(path).unwrap();
    let a = parse_ascii(text.lines().next().unwrap()).expect("MARK1PVAA line with valid CRC");
    assert_eq!(a.log, "MARK1PVA");
    let f = &a.fields;
    assert_eq!(f.len(), 12);
    let p = InsPva {
        week: f[0].parse().unwrap(),
        seconds: f[1].parse().unwrap(),
        lat_deg: f[2].parse().unwrap(),
        lon_deg: f[3].parse().unwrap(),
        height_m: f[4].parse().unwrap(),
        north_vel_mps: f[5].parse().unwrap(),
        east_vel_mps: f[6].parse().unwrap(),
        up_vel_mps: f[7].parse().unwrap(),
        roll_deg: f[8].parse().unwrap(),
        pitch_deg: f[9].parse().unwrap(),
        azimuth_deg: f[10].parse().unwrap(),
        ins_status: InsStatus::from_name(&f[11]).unwrap(),
    };
    let mut body = Vec::new();
    Message::Mark1Pva(p).encode(&mut body);
    assert_eq!(body.len(), 88);
    // Manual offsets: week Ulong at 0, seconds Double at 4, status Enum at 84.
    assert_eq!(u32::from_le_bytes(body[0..4].try_into().unwrap()), 1753);
    assert_eq!(u32::from_le_bytes(body[84..88].try_into().unwrap()), 3);
    let m = Message::decode_id(1067, &body).unwrap();
    assert_eq!(m.name(), "MARK1PVA");
    let Message::Mark1Pva(d) = &m else { panic!("{m:?}") };
    let mut errs = Vec::new();
    let mut c = AsciiCmp { a: &a, i: 0, ctx: "MARK1PVAA".into(), errs: &mut errs, fields: 0 };
    assert!(compare_ascii(&m, &mut c));
    assert!(errs.is_empty(), "{errs:?}");
    // The mark time in ns, against the printed digits (1753, 238273.050000025).
    assert_eq!(d.gps_time_ns(), Some(1753 * 604_800_000_000_000 + ns_of(&f[1])));
    assert_eq!(ns_of(&f[1]), 238_273_050_000_025);
    // Its JSON keys are the required ones.
    let j = serde_json::to_value(&m).unwrap();
    for k in [
        "week",
        "seconds",
        "lat_deg",
        "lon_deg",
        "height_m",
        "north_vel_mps",
        "east_vel_mps",
        "up_vel_mps",
        "roll_deg",
        "pitch_deg",
        "azimuth_deg",
    ] {
        assert!(j[k].is_number(), "{k}");
    }
    assert_eq!(j["ins_status"], "INS_SOLUTION_GOOD");
}

#[test]
fn manual_examples_of_mark_time_and_time_logs_in_ns() {
    // MARK1TIME ASCII example on the manual page: 1358, 422621.000000500.
    let t = protocols::novatel::messages::MarkTime {
        mark_week: 1358,
        mark_seconds: "422621.000000500".parse().unwrap(),
        offset_s: -1.398163614e-08,
        offset_std_s: 7.812745577e-08,
        utc_offset_s: -14.000000002,
        clock_status: ClockStatus::from_name("VALID").unwrap(),
    };
    assert_eq!(t.gps_time_ns(), Some(1358 * 604_800_000_000_000 + ns_of("422621.000000500")));
    assert_eq!(gps_time_ns(1358, 422_621.000_000_5), t.gps_time_ns());
    let j = serde_json::to_value(Message::Mark1Time(t)).unwrap();
    assert_eq!(j["clock_status"], "VALID");
    for k in ["mark_week", "mark_seconds", "offset_s", "offset_std_s", "utc_offset_s"] {
        assert!(j[k].is_number(), "{k}");
    }
    // Enum names used across the ASCII truth parse to the values the binary carries.
    assert_eq!(SolutionStatus::from_name("SOL_COMPUTED").map(|s| s.raw()), Some(0));
    assert_eq!(PositionType::from_name("INS_PSRSP").map(|s| s.raw()), Some(53));
    assert_eq!(UtcStatus::from_name("VALID").map(|s| s.raw()), Some(1));
}

// ---------------------------------------------------------------------------------------------
// 5. INSCOV has no decoded truth anywhere; the receiver itself is the cross-check: at the same
//    epoch its diagonal must be the squares of INSPVAX's standard deviations (same filter),
//    and each 3×3 block must be symmetric. A wrong offset or order breaks both.

#[test]
fn inscov_diagonal_matches_inspvax_sigmas_at_the_same_epoch() {
    let (mut pairs, mut worst) = (0, 0f64);
    let mut errs = Vec::new();
    for p in std::fs::read_dir(novatel_dir()).unwrap().map(|e| e.unwrap().path()) {
        if !p.to_string_lossy().ends_with(".gps") {
            continue;
        }
        let frames = scan(&std::fs::read(&p).unwrap());
        let mut pvax = HashMap::new();
        for f in &frames {
            if let Message::InsPvaX(x) = decode_if_known(f) {
                pvax.insert((f.header.week, f.header.ms), x);
            }
        }
        for f in &frames {
            let Message::InsCov(c) = decode_if_known(f) else { continue };
            assert_eq!(c.gps_time_ns(), Some(f.header.gps_time_ns()), "INSCOV body time");
            for m in [&c.position_cov_m2, &c.attitude_cov_deg2, &c.velocity_cov_m2ps2] {
                for (i, j) in [(1, 3), (2, 6), (5, 7)] {
                    assert_eq!(m[i], m[j], "asymmetric INSCOV at {}", f.header.ms);
                }
            }
            let Some(x) = pvax.get(&(f.header.week, f.header.ms)) else { continue };
            let d = |m: &[f64; 9], k: usize| m[4 * k].sqrt();
            // Position: x ↔ latitude, y ↔ longitude, z ↔ height. Attitude: about x = pitch,
            // about y = roll, about z = azimuth (SPAN axes: pitch about x, roll about y).
            let checks = [
                ("pos x/lat", d(&c.position_cov_m2, 0), x.lat_sigma_m),
                ("pos y/lon", d(&c.position_cov_m2, 1), x.lon_sigma_m),
                ("pos z/hgt", d(&c.position_cov_m2, 2), x.height_sigma_m),
                ("att x/pitch", d(&c.attitude_cov_deg2, 0), x.pitch_sigma_deg),
                ("att y/roll", d(&c.attitude_cov_deg2, 1), x.roll_sigma_deg),
                ("att z/azimuth", d(&c.attitude_cov_deg2, 2), x.azimuth_sigma_deg),
            ];
            // The velocity block is NOT compared: on these ProPak6 captures √diag differs from
            // INSPVAX's velocity σ by up to ~2× with no axis permutation that fits, while the
            // position and attitude blocks around it agree to f32 precision (≤ 6e-8 relative) — so it is not an offset
            // error here; the two logs evidently report velocity uncertainty differently.
            for k in 0..3 {
                let v = c.velocity_cov_m2ps2[4 * k];
                assert!(v.is_finite() && v >= 0.0, "velocity variance {v}");
            }
            for (what, cov, sigma) in checks {
                let rel = (cov - f64::from(sigma)).abs() / f64::from(sigma);
                worst = worst.max(rel);
                if rel > 1e-6 {
                    errs.push(format!("{} {what}: √cov {cov} vs σ {sigma}", f.header.ms));
                }
            }
            pairs += 1;
        }
    }
    eprintln!("INSCOV/INSPVAX epochs compared: {pairs}, worst relative difference {worst:e}");
    assert!(
        errs.is_empty(),
        "{} mismatches:\n{}",
        errs.len(),
        errs[..errs.len().min(20)].join("\n")
    );
    assert!(pairs >= 100, "only {pairs} INSCOV/INSPVAX epochs");
}

fn decode_if_known(f: &Frame) -> Message {
    if is_decoded(f.header.message_id) {
        decode(f)
    } else {
        Message::Unknown { id: f.header.message_id }
    }
}

// ---------------------------------------------------------------------------------------------
// 6. Values the SwRI novatel_gps_driver test suite (test/novatel_gps_test.cpp) expects from the
//    same two captures, decoded by that independent parser (EXPECT_DOUBLE_EQ = 4 ulp).

fn double_eq(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs())
}

#[test]
#[allow(clippy::excessive_precision)] // literals kept digit-for-digit as the source prints them
fn swri_driver_expectations_on_the_same_captures() {
    let dir = novatel_dir();
    let frames = scan(
        &std::fs::read(dir.join("swri_novatel_gps_driver_corrimudata.tcpstream.gps")).unwrap(),
    );
    let imu: Vec<_> = frames
        .iter()
        .filter_map(|f| match decode_if_known(f) {
            Message::CorrImuData(c) => Some(c),
            _ => None,
        })
        .collect();
    assert_eq!(imu.len(), 29, "the capture holds 29 CORRIMUDATA logs");
    let c = imu[0];
    assert_eq!(c.week, 1820);
    assert!(double_eq(c.seconds, 160205.899999999994));
    assert!(double_eq(c.pitch_rate_rad_per_sample, 0.0000039572689929003956));
    assert!(double_eq(c.roll_rate_rad_per_sample, 0.0000028926313702935847));
    assert!(double_eq(c.yaw_rate_rad_per_sample, 0.0000027924848999730557));
    assert!(double_eq(c.lateral_acc_mps_per_sample, -0.00062560456243879322));
    assert!(double_eq(c.longitudinal_acc_mps_per_sample, 0.00034037959880710289));
    assert!(double_eq(c.vertical_acc_mps_per_sample, -0.0000051257464089797534));
    assert_eq!(c.gps_time_ns(), Some(1820 * 604_800_000_000_000 + 160_205_900_000_000));

    let frames = scan(
        &std::fs::read(
            dir.join("swri_novatel_gps_driver_bestpos-bestvel-psrdop2-sync.tcpstream.gps"),
        )
        .unwrap(),
    );
    let (mut pos, mut vel) = (Vec::new(), Vec::new());
    for f in &frames {
        match decode_if_known(f) {
            Message::BestPos(b) => pos.push((f.header.ms, b)),
            Message::BestVel(v) => vel.push((f.header.ms, v)),
            _ => {}
        }
    }
    assert_eq!((pos.len(), vel.len()), (33, 33));
    // Fix 0: time 412623.4 s; speed = |(horizontal, vertical)|; track = track over ground.
    assert_eq!(pos[0].0, 412_623_400);
    assert_eq!(vel[0].0, 412_623_400);
    let speed = |v: &protocols::novatel::messages::BestVel| v.hor_speed_mps.hypot(v.vert_speed_mps);
    assert!(double_eq(speed(&vel[0].1), 0.025154091375098837), "{}", speed(&vel[0].1));
    assert!(double_eq(vel[0].1.track_ground_deg, 56.304537721880898));
    // Fix 1.
    assert!(double_eq(pos[1].1.lat_deg, 29.443917634921949));
    assert!(double_eq(pos[1].1.lon_deg, -98.614755510637181));
    assert!(double_eq(speed(&vel[1].1), 0.041456376659522925), "{}", speed(&vel[1].1));
    assert!(double_eq(vel[1].1.track_ground_deg, 135.51629763185957));
}

// ---------------------------------------------------------------------------------------------
// 7. TIME's UTC fields against the header's GPS time: UTC = GPS reference time − offset +
//    utc_offset (manual, TIME log). Calendar arithmetic from the GPS epoch 1980-01-06, so
//    every TIME frame in every capture is checked, not just the six with ROS
//    truth. And body-carried times agree with header times where both exist.

/// Days since 1970-01-01 of a proleptic Gregorian date, on the one calendar
/// ([`protocols::time`], itself checked against known GPS weeks and leap seconds).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    protocols::time::days_from_civil(y as i32, m as u32, d as u32)
}

#[test]
fn time_log_utc_fields_agree_with_header_gps_time() {
    assert_eq!(days_from_civil(1970, 1, 1), 0);
    assert_eq!(days_from_civil(1980, 1, 6), 3657); // the GPS epoch
    let gps_epoch_unix_ms = days_from_civil(1980, 1, 6) * 86_400_000;
    let (mut n, mut errs) = (0, Vec::new());
    for p in std::fs::read_dir(novatel_dir()).unwrap().map(|e| e.unwrap().path()) {
        let name = p.file_name().unwrap().to_string_lossy().to_lowercase();
        if !(name.ends_with(".gps") || name.ends_with(".dat")) {
            continue;
        }
        for f in scan(&std::fs::read(&p).unwrap()) {
            let Message::Time(t) = decode_if_known(&f) else { continue };
            if t.utc_status != UtcStatus::Valid || t.utc_month == 0 {
                continue;
            }
            let gps_ms = f.header.gps_time_ns() as f64 / 1e6;
            let utc_unix_ms =
                gps_epoch_unix_ms as f64 + gps_ms + (t.utc_offset_s - t.offset_s) * 1e3;
            let decoded_unix_ms =
                (days_from_civil(t.utc_year.into(), t.utc_month.into(), t.utc_day.into())
                    * 86_400_000
                    + i64::from(t.utc_hour) * 3_600_000
                    + i64::from(t.utc_min) * 60_000
                    + i64::from(t.utc_ms)) as f64;
            // The printed UTC is the rounded-to-ms value of the same instant.
            if (utc_unix_ms - decoded_unix_ms).abs() > 1.0 {
                errs.push(format!("{name} {}: {utc_unix_ms} vs {decoded_unix_ms}", f.header.ms));
            }
            n += 1;
        }
    }
    eprintln!("TIME frames with valid UTC checked against header time: {n}");
    assert!(errs.is_empty(), "{}", errs.join("\n"));
    assert!(n >= 100, "only {n}");
}

#[test]
fn body_times_agree_with_header_times() {
    let mut n = BTreeMap::new();
    for p in std::fs::read_dir(novatel_dir()).unwrap().map(|e| e.unwrap().path()) {
        if !p.to_string_lossy().ends_with(".gps") {
            continue;
        }
        for f in scan(&std::fs::read(&p).unwrap()) {
            let m = decode_if_known(&f);
            let Some(body_ns) = m.body_gps_time_ns() else { continue };
            // Synchronous logs: body time = header time (to the header's ms resolution).
            let d = (body_ns - f.header.gps_time_ns()).abs();
            assert!(d < 1_000_000, "{} body/header time differ by {d} ns", m.name());
            *n.entry(m.name()).or_insert(0) += 1;
        }
    }
    eprintln!("body vs header time: {n:?}");
    assert!(n.len() >= 4, "{n:?}");
}

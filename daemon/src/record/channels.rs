//! The channels of a podd recording and the layout of their messages.
//!
//! Every message is stamped with the host `CLOCK_MONOTONIC` time (ns) of the driver event it came
//! from, so the recording merges all devices on one clock. Its MCAP `log_time` (and
//! `publish_time`) is that host time plus one constant per recording, `host_to_log_ns`, stored in
//! every file's `podd.clock` metadata record: the daemon measures `CLOCK_REALTIME −
//! CLOCK_MONOTONIC` when it starts recording, so `log_time` is Unix (UTC) ns and Foxglove's
//! timeline shows the date; a reader subtracts the constant to get the host time back exactly
//! (`record::reader::RecordedMessage::host_ns`). Below, "host time" is the monotonic one; the
//! `*_host_ns` fields in payloads are on it too. Recordings without `podd.clock` (before
//! 2026-12) have `log_time` = host time.
//!
//! | topic | message encoding | schema | payload |
//! |---|---|---|---|
//! | `/pos/raw` | `podd.serial_chunk.v1` | none | `i64` LE first-byte host time estimate, then the bytes as read; stamped with the host time the read returned |
//! | `/gnss/raw` | `podd.serial_chunk.v1` | none | same, for the GNSS NMEA port |
//! | `/camera/raw` | `podd.serial_chunk.v1` | none | same, for the zoom camera's VISCA replies (the bytes read) |
//! | `/camera/tx` | `podd.serial_chunk.v1` | none | podd's VISCA inquiries to the zoom camera, as written; the `i64` is the host time the write was issued, the message's log time when it returned (the same stamp in recordings before 2026-12-25) |
//! | `/can/raw` | `podd.can_frame.v1` | none | Linux `struct can_frame`, 16 bytes: `u32` LE `can_id` (with `CAN_EFF_FLAG` 0x80000000, `CAN_RTR_FLAG` 0x40000000, `CAN_ERR_FLAG` 0x20000000), `u8 len`, 3 pad bytes, 8 data bytes; stamped with the receive (wire) time |
//! | `/pps` | `json` | `podd.PpsEdge` | `{"edge_host_ns": …}`; stamped with the edge |
//! | `/strobe` | `json` | `podd.StrobeEdge` | a camera strobe edge on a host input: `{"edge_host_ns": …}`; stamped with the edge |
//! | `/pos/decoded` | `json` | `podd.NovatelLog` | `{"start_host_ns", "msg", "header", "body"}` |
//! | `/eo` | `json` | `podd.ExposureEo` | `serde_json` of [`podd_core::fusion::engine::ExposureEo`] |
//! | `/eo/pose` | `json` | `foxglove.PoseInFrame` | camera pose in frame `ecef` (optical frame: x right, y down, z line of sight) |
//! | `/eo/fix` | `json` | `foxglove.LocationFix` | camera centre, WGS84 lat/lon/ellipsoidal height |
//! | `/target` | `json` | `podd.Target` | a located target ([`podd_core::locate::Target`]: frame, pixel, WGS84 lat/lon/ellipsoidal height, ECEF, mid-exposure GPS time, σ and covariance in north/east/up, range, degraded and reasons). Written by podd before the compact `/locate` (2026-12), one per answered `?LOCATE`; no longer written: the TARGETs of a recording are derived from `/locate` and `/eo` ([`super::replay::recorded_targets`]) |
//! | `/target/fix` | `json` | `foxglove.LocationFix` | the same target for Foxglove's Map panel (`frame_id` `target`, ENU covariance m², stamped with the frame's mid-exposure time); like `/target`, only in recordings made before the compact `/locate` |
//! | `/tick` | `json` | `podd.Tick` | `{"now_host_ns": …}`: the live loop ticked the engine (finalising exposures on `max_wait`) |
//! | `/klv` | `misb.st0601` | none | the live KLV output's ST 0601 packet of an exposure ([`crate::klv::live`]: one per EO, degraded ones only with `[outputs.klv] include_degraded`; with `vmti`, the ship tracks nested as ST 0903 in tag 74, [`crate::klv::vmti`]), the bytes a `transport = "klv"` datagram carries (`"ts"` wraps the same packet in TS packets); stamped like its `/eo` |
//! | `/locate` | `podd.locate.v2` | none | a `?LOCATE` request ([`podd_core::locate::LocateRecord`]) at the host time it was answered, [`LOCATE_RECORD_LEN`] = 34 bytes, little-endian: `u8` format version 2; `u64` frame asked for; `f64` u, px; `f64` v, px (the request's pixel as parsed); `u64` eo_seq (EOs the locator's store had received when it answered); `u8` flags (bit 0: answered with a TARGET, else an ERROR; bits 1–7 zero). The TARGET is not recorded: it is the locate of (u, v) on the newest EO of the frame among the last `[target] keep_exposures` of the first eo_seq EOs, with the recording's camera and `[target]` — replay and the exports compute it again. Recordings made before 2026-12 hold `json` (schema `podd.Locate`) `{"frame","u","v","eo_seq","located"}` here, plus the TARGET on `/target` and `/target/fix`; [`decode_locate`] reads both |
//! | `/detect` | `json` | `podd.Detect` | a detection taken (`?DETECT` or `[inputs.detections]`) `{"detection":{"frame","id","u","v","sigma_px"},"eo_seq","located"}` (`podd_core::track::DetectRecord`) at the host time it was taken |
//! | `/track` | `json` | `podd.Track` | a confirmed track's report as the socket's `TRACK` sends it, without `class` ([`podd_core::track::TrackReport`]); replay rebuilds it from `/detect` |
//! | `/health` | `json` | `podd.Health` | the daemon's HEALTH report as the socket sent it (`{"class":"HEALTH","status","devices",…}`, see GPSD-PROTOCOL.md), once a second; not an input of replay; `podctl export --format parquet` makes `health.parquet` of it |
//!
//! The raw channels alone are enough to re-run fusion (`record::replay`); the others are for
//! viewers (Foxglove) and for checking a replay against what the pod computed.

use podd_core::locate::LocateRecord;
use protocols::can::{CAN_ERR_FLAG, CanFrame};

/// POS serial bytes.
pub const POS_RAW: &str = "/pos/raw";
/// GNSS NMEA serial bytes.
pub const GNSS_RAW: &str = "/gnss/raw";
/// Zoom camera VISCA bytes read.
pub const CAMERA_RAW: &str = "/camera/raw";
/// Zoom camera VISCA bytes podd wrote.
pub const CAMERA_TX: &str = "/camera/tx";
/// CAN frames.
pub const CAN_RAW: &str = "/can/raw";
/// PPS edges.
pub const PPS: &str = "/pps";
/// Camera strobe edges read on a host input.
pub const STROBE: &str = "/strobe";
/// Decoded NovAtel logs.
pub const POS_DECODED: &str = "/pos/decoded";
/// Exposure EOs (podd's own JSON).
pub const EO: &str = "/eo";
/// Exposure camera poses (`foxglove.PoseInFrame`).
pub const EO_POSE: &str = "/eo/pose";
/// Exposure camera positions (`foxglove.LocationFix`).
pub const EO_FIX: &str = "/eo/fix";
/// Located targets.
pub const TARGET: &str = "/target";
/// Located targets as `foxglove.LocationFix`.
pub const TARGET_FIX: &str = "/target/fix";
/// Engine ticks of the live loop.
pub const TICK: &str = "/tick";
/// `?LOCATE` requests.
pub const LOCATE: &str = "/locate";
/// Detections taken for the tracker.
pub const DETECT: &str = "/detect";
/// Confirmed track reports.
pub const TRACK: &str = "/track";
/// MISB ST 0601 packets, one per exposure.
pub const KLV: &str = "/klv";
/// The daemon's HEALTH report, once a second (the socket's `HEALTH` object, as sent).
pub const HEALTH: &str = "/health";

/// Message encoding of the serial channels.
pub const SERIAL_CHUNK_ENCODING: &str = "podd.serial_chunk.v1";
/// Message encoding of the KLV channel (an ST 0601 UAS Datalink LS packet, key to checksum).
pub const KLV_ENCODING: &str = "misb.st0601";
/// Message encoding of the CAN channel.
pub const CAN_FRAME_ENCODING: &str = "podd.can_frame.v1";
/// Message encoding of the `/locate` channel (the fixed layout in the module doc; version 1
/// was the JSON `podd.Locate`).
pub const LOCATE_ENCODING: &str = "podd.locate.v2";
/// Size of a `podd.locate.v2` record.
pub const LOCATE_RECORD_LEN: usize = 34;
/// First byte of a `podd.locate.v2` record.
const LOCATE_V2: u8 = 2;

/// Linux `CAN_EFF_FLAG`.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
/// Linux `CAN_RTR_FLAG`.
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
/// Size of a Linux `struct can_frame`.
pub const CAN_FRAME_LEN: usize = 16;

/// Why a recorded payload could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PayloadError {
    /// Shorter than its fixed part.
    #[error("{topic}: payload of {len} bytes is shorter than {min}")]
    Short {
        /// Channel.
        topic: &'static str,
        /// Actual length.
        len: usize,
        /// Minimum length.
        min: usize,
    },
    /// A CAN frame that is not a valid classic frame.
    #[error("/can/raw: {0}")]
    Can(String),
    /// A `/locate` record that is neither format.
    #[error("/locate: {0}")]
    Locate(String),
    /// A JSON payload that does not parse.
    #[error("{topic}: {what}")]
    Json {
        /// Channel.
        topic: &'static str,
        /// What is wrong.
        what: String,
    },
}

/// Encode a serial chunk: first-byte estimate then the bytes.
pub fn encode_serial_chunk(first_byte_host_ns: i64, bytes: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&first_byte_host_ns.to_le_bytes());
    out.extend_from_slice(bytes);
}

/// Decode a serial chunk into (first-byte estimate, bytes).
pub fn decode_serial_chunk<'a>(
    topic: &'static str,
    payload: &'a [u8],
) -> Result<(i64, &'a [u8]), PayloadError> {
    let (head, bytes) = payload.split_at_checked(8).ok_or(PayloadError::Short {
        topic,
        len: payload.len(),
        min: 8,
    })?;
    let mut t = [0u8; 8];
    t.copy_from_slice(head);
    Ok((i64::from_le_bytes(t), bytes))
}

/// Encode a `?LOCATE` request as a `podd.locate.v2` record (layout in the module doc).
pub fn encode_locate(r: &LocateRecord) -> [u8; LOCATE_RECORD_LEN] {
    let mut b = [0u8; LOCATE_RECORD_LEN];
    b[0] = LOCATE_V2;
    b[1..9].copy_from_slice(&r.frame.to_le_bytes());
    b[9..17].copy_from_slice(&r.u.to_le_bytes());
    b[17..25].copy_from_slice(&r.v.to_le_bytes());
    b[25..33].copy_from_slice(&r.eo_seq.to_le_bytes());
    b[33] = u8::from(r.located);
    b
}

/// The format of a `/locate` payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LocateFormat {
    /// JSON `podd.Locate` (recordings before 2026-12: the TARGET is on `/target`).
    JsonV1,
    /// `podd.locate.v2` (the TARGET is derived).
    BinaryV2,
}

/// Decode a `/locate` payload, either format: a JSON object (version 1) or a
/// `podd.locate.v2` record.
pub fn decode_locate(payload: &[u8]) -> Result<(LocateRecord, LocateFormat), PayloadError> {
    match payload.first() {
        Some(b'{') => serde_json::from_slice(payload)
            .map(|r| (r, LocateFormat::JsonV1))
            .map_err(|e| PayloadError::Json { topic: LOCATE, what: e.to_string() }),
        Some(&LOCATE_V2) => {
            let b: &[u8; LOCATE_RECORD_LEN] = payload.try_into().map_err(|_| {
                PayloadError::Locate(format!(
                    "a version 2 record is {LOCATE_RECORD_LEN} bytes, not {}",
                    payload.len()
                ))
            })?;
            let u64_at = |i: usize| {
                let mut x = [0u8; 8];
                x.copy_from_slice(&b[i..i + 8]);
                x
            };
            if b[33] > 1 {
                return Err(PayloadError::Locate(format!("flags {:#04x}: bits 1–7 set", b[33])));
            }
            let r = LocateRecord {
                frame: u64::from_le_bytes(u64_at(1)),
                u: f64::from_le_bytes(u64_at(9)),
                v: f64::from_le_bytes(u64_at(17)),
                eo_seq: u64::from_le_bytes(u64_at(25)),
                located: b[33] == 1,
            };
            Ok((r, LocateFormat::BinaryV2))
        }
        Some(v) => Err(PayloadError::Locate(format!("unknown format (first byte {v:#04x})"))),
        None => Err(PayloadError::Short { topic: LOCATE, len: 0, min: LOCATE_RECORD_LEN }),
    }
}

/// Encode `r` in `format` (the JSON as the recorder of version 1 wrote it).
pub fn encode_locate_as(r: &LocateRecord, format: LocateFormat) -> Vec<u8> {
    match format {
        LocateFormat::BinaryV2 => encode_locate(r).to_vec(),
        // A struct of numbers and a bool: serialising it cannot fail.
        LocateFormat::JsonV1 => serde_json::to_vec(r).unwrap_or_default(),
    }
}

/// Encode a frame as a Linux `struct can_frame`.
pub fn encode_can_frame(f: &CanFrame) -> [u8; CAN_FRAME_LEN] {
    let mut id = f.id();
    if f.is_error() {
        id |= CAN_ERR_FLAG;
    } else if f.is_extended() {
        id |= CAN_EFF_FLAG;
    }
    if f.is_remote() {
        id |= CAN_RTR_FLAG;
    }
    let mut b = [0u8; CAN_FRAME_LEN];
    b[..4].copy_from_slice(&id.to_le_bytes());
    b[4] = f.len() as u8;
    b[8..8 + f.data().len()].copy_from_slice(f.data());
    b
}

/// Decode a Linux `struct can_frame`.
pub fn decode_can_frame(payload: &[u8]) -> Result<CanFrame, PayloadError> {
    if payload.len() < CAN_FRAME_LEN {
        return Err(PayloadError::Short { topic: CAN_RAW, len: payload.len(), min: CAN_FRAME_LEN });
    }
    let id = u32::from_le_bytes([payload[0], payload[1], payload[2], payload[3]]);
    let len = payload[4];
    if len > 8 {
        return Err(PayloadError::Can(format!("length {len} > 8")));
    }
    let data = &payload[8..8 + len as usize];
    let bare = id & 0x1FFF_FFFF;
    let r = if id & CAN_ERR_FLAG != 0 {
        CanFrame::error_frame(bare, data)
    } else if id & CAN_RTR_FLAG != 0 {
        CanFrame::remote(bare, id & CAN_EFF_FLAG != 0, len)
    } else {
        CanFrame::new(bare, id & CAN_EFF_FLAG != 0, data)
    };
    r.map_err(|e| PayloadError::Can(e.to_string()))
}

/// Payload of a `/pps` message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PpsEdge {
    /// Host monotonic time of the edge, ns.
    pub edge_host_ns: i64,
}

/// Payload of a `/tick` message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Tick {
    /// Host monotonic time of the tick, ns.
    pub now_host_ns: i64,
}

/// A JSON schema (`jsonschema` encoding) for each JSON channel: name and text. These describe
/// the payloads for viewers; the Foxglove ones list the fields of the documented
/// `foxglove.PoseInFrame` / `foxglove.LocationFix` messages.
pub fn json_schema(topic: &str) -> Option<(&'static str, &'static str)> {
    Some(match topic {
        PPS => (
            "podd.PpsEdge",
            r#"{"type":"object","properties":{"edge_host_ns":{"type":"integer"}}}"#,
        ),
        STROBE => (
            "podd.StrobeEdge",
            r#"{"type":"object","properties":{"edge_host_ns":{"type":"integer"}}}"#,
        ),
        POS_DECODED => (
            "podd.NovatelLog",
            r#"{"type":"object","properties":{"start_host_ns":{"type":"integer"},"msg":{"type":"string"},"header":{"type":"object"},"body":{"type":"object"}}}"#,
        ),
        EO => (
            "podd.ExposureEo",
            r#"{"type":"object","properties":{"exposure":{"type":"object","properties":{"frame":{"type":"integer"},"mid_gps_ns":{"type":"integer"},"sigma_ns":{"type":"number"},"state":{"type":"string"},"exposure_ns":{"type":"integer"}}},"camera_ecef_m":{"type":"array","items":{"type":"number"}},"ecef_from_cam_wxyz":{"type":"array","items":{"type":"number"}},"covariance":{"type":"array"},"pos":{"type":"object"},"gimbal_rad":{"type":"array","items":{"type":"number"}},"flags":{"type":"object"},"mark_check":{},"interior":{"type":"object","description":"a zoom camera's interior orientation at this exposure: zoom_position, zoom_position_sigma, zoom_quality, focal_length_px, principal_point_px, distortion, sigma"}}}"#,
        ),
        EO_POSE => (
            "foxglove.PoseInFrame",
            r#"{"title":"foxglove.PoseInFrame","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}"#,
        ),
        EO_FIX => (
            "foxglove.LocationFix",
            r#"{"title":"foxglove.LocationFix","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"latitude":{"type":"number"},"longitude":{"type":"number"},"altitude":{"type":"number"},"position_covariance":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9},"position_covariance_type":{"type":"integer"}}}"#,
        ),
        TARGET => (
            "podd.Target",
            r#"{"title":"podd.Target","type":"object","required":["frame","u","v","lat","lon","altHAE","ecef_m","sigma_neu_m","range_m","degraded"],"properties":{"frame":{"type":"integer","description":"frame number asked for"},"u":{"type":"number","description":"pixel column, px (pixel-centre origin)"},"v":{"type":"number","description":"pixel row, px"},"lat":{"type":"number","description":"WGS84 latitude, deg"},"lon":{"type":"number","description":"WGS84 longitude, deg"},"altHAE":{"type":"number","description":"ellipsoidal height, m"},"ecef_m":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3},"gps_ns":{"type":"integer","description":"mid-exposure GPS time of the frame, ns since 1980-01-06"},"sigma_neu_m":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"1-sigma north, east, up, m"},"cov_neu_m2":{"type":"array","items":{"type":"number"},"minItems":6,"maxItems":6,"description":"covariance nn, ne, nu, ee, eu, uu, m^2"},"range_m":{"type":"number","description":"slant range camera to target, m"},"surface":{"type":"string","enum":["ellipsoid","sea-level","terrain"],"description":"the target surface it was located on"},"surface_sigma_m":{"type":"number","description":"1-sigma of the surface height there, m"},"degraded":{"type":"boolean"},"reasons":{"type":"array","items":{"type":"string"}}}}"#,
        ),
        HEALTH => (
            "podd.Health",
            r#"{"title":"podd.Health","type":"object","required":["class","status","devices","eos","degraded"],"properties":{"class":{"const":"HEALTH"},"status":{"type":"string"},"devices":{"type":"array","items":{"type":"object","required":["name","ok","rate_hz","errors"],"properties":{"name":{"type":"string"},"path":{"type":["string","null"]},"ok":{"type":"boolean"},"rate_hz":{"type":"number"},"errors":{"type":"integer"},"reason":{"type":["string","null"]},"latency":{"type":"object","required":["samples","p50_us","p99_us","max_us","max_ever_us"],"properties":{"samples":{"type":"integer"},"p50_us":{"type":"number"},"p99_us":{"type":"number"},"max_us":{"type":"number"},"max_ever_us":{"type":"number"}}},"sync":{"type":"object","required":["period_us","syncs","missed","missed_total","max_gap_us","jitter_p99_us"],"properties":{"period_us":{"type":"number"},"syncs":{"type":"integer"},"missed":{"type":"integer"},"missed_total":{"type":"integer"},"max_gap_us":{"type":"number"},"jitter_p99_us":{"type":"number"}}}}}},"eos":{"type":"integer"},"degraded":{"type":"integer"},"degraded_reasons":{"type":"object"},"clients":{"type":"integer"},"dropped":{"type":"integer"},"klv":{"type":"object"},"recording":{"type":"object"}}}"#,
        ),
        TARGET_FIX => (
            "foxglove.LocationFix",
            r#"{"title":"foxglove.LocationFix","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"latitude":{"type":"number"},"longitude":{"type":"number"},"altitude":{"type":"number"},"position_covariance":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9},"position_covariance_type":{"type":"integer"}}}"#,
        ),
        TICK => {
            ("podd.Tick", r#"{"type":"object","properties":{"now_host_ns":{"type":"integer"}}}"#)
        }
        DETECT => (
            "podd.Detect",
            r#"{"title":"podd.Detect","type":"object","required":["detection","eo_seq","located"],"properties":{"detection":{"type":"object","required":["frame","u","v","sigma_px"],"properties":{"frame":{"type":"integer","description":"trigger board frame counter"},"id":{"type":"integer","description":"the detector's object id (a hint)"},"u":{"type":"number","description":"pixel column, px (pixel-centre origin)"},"v":{"type":"number","description":"pixel row, px"},"sigma_px":{"type":"number","description":"1-sigma of u and v, px"}}},"eo_seq":{"type":"integer","description":"EOs received when it was taken"},"located":{"type":"boolean"}}}"#,
        ),
        TRACK => (
            "podd.Track",
            r#"{"title":"podd.Track","type":"object","required":["id","state","gps_ns","lat","lon","altHAE","course_deg","speed_mps","cov_pos_ne_m2","cov_vel_ne_m2","age_s","detections"],"properties":{"id":{"type":"integer","description":"podd's track id"},"state":{"type":"string","enum":["confirmed","coasting"]},"gps_ns":{"type":"integer","description":"GPS time of this state, ns since 1980-01-06"},"last_update_gps_ns":{"type":"integer"},"frame":{"type":"integer","description":"frame of the last detection"},"det_id":{"type":"integer","description":"the detector's id of the last detection"},"lat":{"type":"number","description":"WGS84 latitude, deg"},"lon":{"type":"number","description":"WGS84 longitude, deg"},"altHAE":{"type":"number","description":"ellipsoidal height, m"},"vel_ne_mps":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2},"course_deg":{"type":"number","description":"course over ground, deg from true north"},"course_sigma_deg":{"type":"number"},"speed_mps":{"type":"number","description":"speed over ground, m/s"},"speed_sigma_mps":{"type":"number"},"cov_pos_ne_m2":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"position covariance nn, ne, ee, m^2"},"cov_vel_ne_m2":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"velocity covariance nn, ne, ee, m^2/s^2"},"cov_pos_vel_ne_m2ps":{"type":"array","items":{"type":"number"},"minItems":4,"maxItems":4},"age_s":{"type":"number"},"detections":{"type":"integer"},"degraded":{"type":"boolean"}}}"#,
        ),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn can_frames_round_trip_through_struct_can_frame() {
        let frames = [
            CanFrame::standard(0x181, &[1, 2, 3, 4]).unwrap(),
            CanFrame::new(0x1234_5678, true, &[0xFF; 8]).unwrap(),
            CanFrame::remote(0x701, false, 1).unwrap(),
            CanFrame::error_frame(0x04, &[0, 8, 0, 0, 0, 0, 0, 0]).unwrap(),
            CanFrame::standard(0x080, &[]).unwrap(),
        ];
        for f in frames {
            let b = encode_can_frame(&f);
            assert_eq!(decode_can_frame(&b).unwrap(), f);
        }
        // Hand-built: standard id 0x181, two bytes.
        let b = encode_can_frame(&CanFrame::standard(0x181, &[0xAA, 0x55]).unwrap());
        assert_eq!(b, [0x81, 0x01, 0, 0, 2, 0, 0, 0, 0xAA, 0x55, 0, 0, 0, 0, 0, 0]);
        // Extended id sets bit 31.
        let b = encode_can_frame(&CanFrame::new(0x10, true, &[]).unwrap());
        assert_eq!(&b[..4], &[0x10, 0, 0, 0x80]);
    }

    #[test]
    fn locate_records_round_trip_in_both_formats() {
        let r = LocateRecord {
            frame: 0x0102_0304_0506_0708,
            u: 960.25,
            v: -0.5,
            eo_seq: 77,
            located: true,
        };
        let b = encode_locate(&r);
        assert_eq!(b.len(), LOCATE_RECORD_LEN);
        assert_eq!(b[0], 2);
        assert_eq!(&b[1..9], &[8, 7, 6, 5, 4, 3, 2, 1]);
        assert_eq!(&b[9..17], &960.25f64.to_le_bytes());
        assert_eq!(&b[25..33], &77u64.to_le_bytes());
        assert_eq!(b[33], 1);
        assert_eq!(decode_locate(&b).unwrap(), (r, LocateFormat::BinaryV2));
        let old = br#"{"frame":12,"u":1.5,"v":2.0,"eo_seq":3,"located":false}"#;
        let (o, f) = decode_locate(old).unwrap();
        assert_eq!(f, LocateFormat::JsonV1);
        assert_eq!(o, LocateRecord { frame: 12, u: 1.5, v: 2.0, eo_seq: 3, located: false });
        assert_eq!(encode_locate_as(&o, f), old.to_vec());
        // Truncated, unknown version, stray flag bits, empty: errors.
        assert!(decode_locate(&b[..33]).is_err());
        let mut bad = b;
        bad[0] = 3;
        assert!(decode_locate(&bad).is_err());
        bad = b;
        bad[33] = 2;
        assert!(decode_locate(&bad).is_err());
        assert!(decode_locate(&[]).is_err());
        assert!(decode_locate(b"{").is_err());
    }

    #[test]
    fn bad_payloads_are_errors_not_panics() {
        assert!(decode_can_frame(&[0; 15]).is_err());
        let mut b = [0u8; 16];
        b[4] = 9;
        assert!(decode_can_frame(&b).is_err());
        assert!(decode_serial_chunk(POS_RAW, &[1, 2, 3]).is_err());
        let mut p = Vec::new();
        encode_serial_chunk(-5, b"abc", &mut p);
        assert_eq!(decode_serial_chunk(POS_RAW, &p).unwrap(), (-5, &b"abc"[..]));
    }
}

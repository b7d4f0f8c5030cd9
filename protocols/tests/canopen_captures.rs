//! Real CANopen traffic: the candump excerpts of CANopenNode's CANopenDemo tutorial.
//!
//! The expected meanings below are written from the CiA 301 definitions and the tutorial's own
//! explanation of each frame (tutorial/README.md and tutorial/PDO.md at the commit named in the
//! file header), not from the decoder.

#![allow(clippy::unwrap_used)]

use podd_testkit::testdata;
use protocols::candump::{self, LineFormat};
use protocols::canopen::{
    CanOpenMessage, EncoderAxisConfig, GimbalCanProfile, NmtState, PodCanMessage, SdoAction,
};

const EXCERPT: &str = "canopen/CANopenDemo_tutorial_candump_excerpts.txt";

/// The frame lines of the excerpt file, including the one the tutorial pasted as
/// `#candump: can0  384 …` (a candump line behind a comment marker).
fn excerpt_records(text: &str) -> Vec<(usize, candump::CandumpRecord<'_>)> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim_start().strip_prefix("#candump:").unwrap_or(line);
        match candump::parse_line(line) {
            Ok(Some(r)) => out.push((i + 1, r)),
            Ok(None) => {}
            Err(e) => panic!("line {}: {e}: {line:?}", i + 1),
        }
    }
    out
}

/// What each frame is, per CiA 301 and the tutorial text.
#[derive(Debug, Clone, Copy)]
enum Expect {
    /// Heartbeat / boot-up from `node` in `state` (0x700 + node, 1 byte).
    Heartbeat(u8, NmtState),
    /// EMCY from `node`: error code, error register, manufacturer bytes.
    Emcy(u8, u16, u8, [u8; 5]),
    /// SDO client → server to `node`: action, index, subindex, expedited data.
    SdoReq(u8, SdoAction, u16, u8, Option<&'static [u8]>),
    /// SDO server → client from `node`.
    SdoResp(u8, SdoAction, u16, u8, Option<&'static [u8]>),
    /// TPDO n of node with data.
    Tpdo(u8, u8, &'static [u8]),
}

#[test]
fn tutorial_frames_mean_what_the_tutorial_says() {
    use Expect::*;
    let path = testdata().join(EXCERPT);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let expected = [
        // "Boot-up message from canopend" (node 1): 0x700 + 1, state 0x00.
        Heartbeat(1, NmtState::BootUp),
        // "Emergency from canopend": code 0x5000 (device hardware), register 0x01 (generic),
        // byte 3 = 0x2F (CO_EM_NON_VOLATILE_MEMORY), bytes 4..7 = 0x00000014.
        Emcy(1, 0x5000, 0x01, [0x2F, 0x14, 0, 0, 0]),
        // "Boot-up message from demoDevice" (node 4).
        Heartbeat(4, NmtState::BootUp),
        // "Emergency from demoDevice": same code and register, info 0x00000074.
        Emcy(4, 0x5000, 0x01, [0x2F, 0x74, 0, 0, 0]),
        // `cocomm "4 read 0x1017 0 u16"`: initiate upload (ccs 2, 0x40) of 0x1017:00 …
        SdoReq(4, SdoAction::InitiateUpload, 0x1017, 0, None),
        // … answered expedited, size indicated, n = 2 (0x4B): two bytes, value 0 ("heartbeat
        // producer is disabled").
        SdoResp(4, SdoAction::InitiateUploadResponse, 0x1017, 0, Some(&[0, 0])),
        // "7F means device is in NMT pre-operational state".
        Heartbeat(1, NmtState::PreOperational),
        // `cocomm "4 write 0x1017 0 u16 1000"`: expedited download (0x2B: ccs 1, n = 2, e, s)
        // of 1000 = 0x03E8 little-endian.
        SdoReq(4, SdoAction::InitiateDownload, 0x1017, 0, Some(&[0xE8, 0x03])),
        // Download response (scs 3 = 0x60).
        SdoResp(4, SdoAction::InitiateDownloadResponse, 0x1017, 0, None),
        Heartbeat(4, NmtState::PreOperational),
        Heartbeat(1, NmtState::PreOperational),
        // After restoring storage and resetting: boot-ups, then TPDO1 (0x184, 2 bytes of
        // digital inputs) and TPDO2 (0x284, four 16-bit analog inputs).
        Heartbeat(1, NmtState::BootUp),
        Heartbeat(4, NmtState::BootUp),
        Tpdo(1, 4, &[0, 0]),
        Tpdo(2, 4, &[0; 8]),
        // PDO.md: TPDO3 (0x384) mapping 0x2110:01 (u32), first 0, then after writing
        // 0xAB00CDEF the value little-endian.
        Tpdo(3, 4, &[0, 0, 0, 0]),
        Tpdo(3, 4, &[0xEF, 0xCD, 0x00, 0xAB]),
    ];
    let records = excerpt_records(&text);
    assert_eq!(records.len(), expected.len(), "frame lines in {}", path.display());
    for ((line, rec), exp) in records.iter().zip(&expected) {
        assert_eq!(rec.iface, "can0", "line {line}");
        assert_eq!(rec.format, LineFormat::Screen);
        assert_eq!(rec.time_ns, None);
        let msg = CanOpenMessage::decode(&rec.frame).unwrap_or_else(|e| panic!("line {line}: {e}"));
        let ok = match (*exp, msg) {
            (Heartbeat(n, s), CanOpenMessage::Heartbeat { node, state, toggle }) => {
                (node, state, toggle) == (n, s, false)
            }
            (Emcy(n, c, r, d), CanOpenMessage::Emcy { node, error_code, error_register, data }) => {
                (node, error_code, error_register, data) == (n, c, r, d)
            }
            (SdoReq(n, a, i, s, d), CanOpenMessage::SdoRequest { node, sdo }) => {
                (node, sdo.action(true), sdo.index, sdo.subindex, sdo.expedited_data())
                    == (n, a, i, s, d)
            }
            (SdoResp(n, a, i, s, d), CanOpenMessage::SdoResponse { node, sdo }) => {
                (node, sdo.action(false), sdo.index, sdo.subindex, sdo.expedited_data())
                    == (n, a, i, s, d)
            }
            (Tpdo(p, n, d), CanOpenMessage::Tpdo { pdo, node, data }) => {
                (pdo, node, data.as_slice()) == (p, n, d)
            }
            _ => false,
        };
        assert!(ok, "line {line}: expected {exp:?}, decoded {msg:?}");
        // Lossless: encoding the meaning gives the frame back.
        assert_eq!(msg.encode().unwrap(), rec.frame, "line {line}");
    }
}

/// The tutorial's TPDO3 carries a u32 written as 0xAB00CDEF: read as a CiA 406-style position
/// value (TPDO3 of node 4, 4 bytes LE) it must be that number.
#[test]
fn tutorial_tpdo3_is_a_little_endian_u32() {
    let path = testdata().join(EXCERPT);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let profile = GimbalCanProfile {
        azimuth: EncoderAxisConfig { node: 4, tpdo: 3, ..EncoderAxisConfig::default() },
        ..GimbalCanProfile::default()
    };
    let last = excerpt_records(&text).last().map(|(_, r)| r.frame).unwrap();
    match profile.decode(&last) {
        PodCanMessage::EncoderPosition { position_counts, .. } => {
            assert_eq!(position_counts, 0xAB00_CDEF)
        }
        m => panic!("{m:?}"),
    }
}

/// Every candump text (`*.txt`, `*.log`, `*.candump`) in `testdata/canopen/`, present and
/// future, parses line by line, and every frame has a CiA 301 meaning that encodes back to the
/// same frame.
#[test]
fn every_canopen_capture_decodes() {
    let dir = testdata().join("canopen");
    let mut files = 0;
    let mut frames = 0;
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        let is_candump_text =
            path.extension().is_some_and(|e| e == "txt" || e == "log" || e == "candump");
        if !path.is_file() || !is_candump_text {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        files += 1;
        for (line, rec) in candump::parse_lines(&text) {
            let rec = rec.unwrap_or_else(|e| panic!("{}:{line}: {e}", path.display()));
            let msg = CanOpenMessage::decode(&rec.frame)
                .unwrap_or_else(|e| panic!("{}:{line}: {e}", path.display()));
            assert_eq!(msg.encode().unwrap(), rec.frame);
            let json =
                serde_json::to_value(GimbalCanProfile::default().decode(&rec.frame)).unwrap();
            assert!(json["kind"].is_string());
            frames += 1;
        }
    }
    assert!(files >= 1 && frames >= 16, "{files} files, {frames} frames in {}", dir.display());
}

//! Property tests of the CAN-side codecs (candump, CANopen, CiA 406 encoder, trigger board) and
//! checks of the candump writer against the real can-utils (`log2asc`, `log2long`).

#![allow(clippy::unwrap_used)]

use std::f64::consts::{PI, TAU};
use std::process::Command;

use proptest::collection::vec;
use proptest::prelude::*;
use protocols::can::CanFrame;
use protocols::candump::{self, LineFormat};
use protocols::canopen::encoder::wrap_pi;
use protocols::canopen::{
    CanOpenMessage, Direction, EncoderAxisConfig, GimbalCanProfile, NmtCommand, NmtState, Payload,
    SdoFrame,
};
use protocols::trigger::{ExposureReport, PpsReport, TriggerMessage, Unwrapper};

fn config() -> ProptestConfig {
    ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() }
}

fn arb_frame() -> impl Strategy<Value = CanFrame> {
    prop_oneof![
        (0u32..=0x7FF, vec(any::<u8>(), 0..=8))
            .prop_map(|(id, d)| CanFrame::new(id, false, &d).unwrap()),
        (0u32..=0x1FFF_FFFF, vec(any::<u8>(), 0..=8))
            .prop_map(|(id, d)| CanFrame::new(id, true, &d).unwrap()),
        (0u32..=0x7FF, 0u8..=8).prop_map(|(id, n)| CanFrame::remote(id, false, n).unwrap()),
        (0u32..=0x1FFF_FFFF, 0u8..=8).prop_map(|(id, n)| CanFrame::remote(id, true, n).unwrap()),
        (0u32..=0x1FFF_FFFF, vec(any::<u8>(), 0..=8))
            .prop_map(|(c, d)| CanFrame::error_frame(c, &d).unwrap()),
    ]
}

/// Frames on CANopen-looking ids, so the decoder's accepting paths get exercised too.
fn arb_canopen_frame() -> impl Strategy<Value = CanFrame> {
    prop_oneof![
        3 => (0u32..=0x7FF, vec(any::<u8>(), 0..=8)).prop_map(|(id, d)| CanFrame::new(id, false, &d).unwrap()),
        1 => (0u32..=0x7FF, 0u8..=8).prop_map(|(id, n)| CanFrame::remote(id, false, n).unwrap()),
        1 => arb_frame(),
    ]
}

fn arb_payload() -> impl Strategy<Value = Payload> {
    vec(any::<u8>(), 0..=8).prop_map(|d| Payload::new(&d).unwrap())
}

fn arb_sdo() -> impl Strategy<Value = SdoFrame> {
    (any::<u8>(), any::<u16>(), any::<u8>(), any::<[u8; 4]>())
        .prop_map(|(command, index, subindex, data)| SdoFrame { command, index, subindex, data })
}

fn arb_message() -> impl Strategy<Value = CanOpenMessage> {
    let node = 1u8..=127;
    let cmd = prop_oneof![
        Just(NmtCommand::Start),
        Just(NmtCommand::Stop),
        Just(NmtCommand::EnterPreOperational),
        Just(NmtCommand::ResetNode),
        Just(NmtCommand::ResetCommunication)
    ];
    let state = prop_oneof![
        Just(NmtState::BootUp),
        Just(NmtState::Stopped),
        Just(NmtState::Operational),
        Just(NmtState::PreOperational)
    ];
    prop_oneof![
        (cmd, 0u8..=127).prop_map(|(command, node)| CanOpenMessage::Nmt { command, node }),
        proptest::option::of(any::<u8>()).prop_map(|counter| CanOpenMessage::Sync { counter }),
        (node.clone(), any::<u16>(), any::<u8>(), any::<[u8; 5]>()).prop_map(
            |(node, error_code, error_register, data)| {
                CanOpenMessage::Emcy { node, error_code, error_register, data }
            }
        ),
        (any::<u32>(), any::<u16>()).prop_map(|(ms_after_midnight, days_since_1984)| {
            CanOpenMessage::Time { ms_after_midnight, days_since_1984 }
        }),
        (1u8..=4, node.clone(), arb_payload()).prop_map(|(pdo, node, data)| CanOpenMessage::Tpdo {
            pdo,
            node,
            data
        }),
        (1u8..=4, node.clone(), arb_payload()).prop_map(|(pdo, node, data)| CanOpenMessage::Rpdo {
            pdo,
            node,
            data
        }),
        (1u8..=4, node.clone(), 0u8..=8).prop_map(|(pdo, node, len)| CanOpenMessage::TpdoRequest {
            pdo,
            node,
            len
        }),
        (node.clone(), arb_sdo()).prop_map(|(node, sdo)| CanOpenMessage::SdoRequest { node, sdo }),
        (node.clone(), arb_sdo()).prop_map(|(node, sdo)| CanOpenMessage::SdoResponse { node, sdo }),
        (node.clone(), state, any::<bool>())
            .prop_map(|(node, state, toggle)| CanOpenMessage::Heartbeat { node, state, toggle }),
        (node, 0u8..=8).prop_map(|(node, len)| CanOpenMessage::NodeGuardRequest { node, len }),
        any::<[u8; 8]>()
            .prop_map(|d| CanOpenMessage::LssRequest { data: Payload::new(&d).unwrap() }),
        any::<[u8; 8]>()
            .prop_map(|d| CanOpenMessage::LssResponse { data: Payload::new(&d).unwrap() }),
    ]
}

fn arb_axis() -> impl Strategy<Value = EncoderAxisConfig> {
    (
        prop_oneof![Just(1u32 << 20), Just(1u32 << 16), Just(u32::MAX), 2u32..=u32::MAX],
        any::<bool>(),
        any::<bool>(),
        -(1i64 << 40)..(1i64 << 40),
        -10.0f64..10.0,
    )
        .prop_map(|(steps, rev, signed, zc, zr)| EncoderAxisConfig {
            steps_per_turn: steps,
            direction: if rev { Direction::Reverse } else { Direction::Forward },
            signed,
            zero_offset_counts: zc,
            zero_offset_rad: zr,
            ..EncoderAxisConfig::default()
        })
}

/// Candump-ish text: the characters candump lines are made of, in random order.
fn candumpish() -> impl Strategy<Value = String> {
    "[ ()#.0-9A-Fa-fRr\\[\\]x_'a-z\t-]{0,70}"
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn frame_compact_form_round_trips(f in arb_frame()) {
        prop_assert_eq!(candump::parse_frame(&f.to_string()), Ok(f));
    }

    #[test]
    fn log_line_round_trips(
        f in arb_frame(),
        t in proptest::option::of((i64::MIN + 1)..=i64::MAX),
        iface in "[a-z][a-z0-9_-]{0,14}",
        pad in 0usize..4,
    ) {
        let width = iface.len() + pad;
        let mut line = String::new();
        candump::write_log_line(&mut line, t, &iface, width, &f).unwrap();
        let rec = candump::parse_line(&line).unwrap().unwrap();
        prop_assert_eq!(rec.frame, f);
        prop_assert_eq!(rec.time_ns, t);
        prop_assert_eq!(rec.iface, iface.as_str());
        prop_assert_eq!(rec.format, LineFormat::Log);
        let mut again = String::new();
        rec.write_log(&mut again).unwrap();
        prop_assert_eq!(again, line);
    }

    #[test]
    fn screen_line_round_trips(
        f in arb_frame(),
        t in proptest::option::of(0i64..=i64::MAX),
        iface in "[a-z][a-z0-9_-]{0,14}",
        indent_sff in any::<bool>(),
        ascii in any::<bool>(),
    ) {
        let mut line = String::new();
        let style = candump::ScreenStyle { indent_sff, ascii };
        candump::write_screen_line(&mut line, t, &iface, iface.len(), &f, style).unwrap();
        let rec = candump::parse_line(&line).unwrap().unwrap();
        prop_assert_eq!(rec.frame, f);
        prop_assert_eq!(rec.time_ns, t);
        prop_assert_eq!(rec.iface, iface.as_str());
        prop_assert_eq!(rec.format, LineFormat::Screen);
    }

    #[test]
    fn candump_never_panics_on_bytes(bytes in vec(any::<u8>(), 0..200)) {
        let text = String::from_utf8_lossy(&bytes);
        for (_, r) in candump::parse_lines(&text) {
            let _ = r;
        }
        let _ = candump::parse_frame(&text);
    }

    #[test]
    fn candump_never_panics_on_candumpish(s in candumpish(), t in candumpish()) {
        let _ = candump::parse_line(&s);
        let _ = candump::parse_line(&format!("(1436509052.249713) {s} {t}"));
        let _ = candump::parse_line(&format!("  can0  {s}   [4]  {t}"));
        let _ = candump::parse_frame(&s);
    }

    #[test]
    fn candump_never_panics_on_mutated_lines(f in arb_frame(), pos in any::<prop::sample::Index>(), c in any::<char>(), del in any::<bool>()) {
        let mut line = String::new();
        candump::write_log_line(&mut line, Some(1_436_509_052_249_713_000), "vcan0", 5, &f).unwrap();
        let chars: Vec<char> = line.chars().collect();
        let i = pos.index(chars.len());
        let mutated: String = if del {
            chars.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, c)| *c).collect()
        } else {
            chars[..i].iter().chain(std::iter::once(&c)).chain(&chars[i..]).collect()
        };
        if let Ok(Some(r)) = candump::parse_line(&mutated) {
            // Whatever parses must write back to a line that parses to the same record.
            let mut out = String::new();
            r.write_log(&mut out).unwrap();
            let back = candump::parse_line(&out).unwrap().unwrap();
            prop_assert_eq!(back.frame, r.frame);
            prop_assert_eq!(back.time_ns, r.time_ns);
        }
    }

    #[test]
    fn canopen_decode_is_lossless(f in arb_canopen_frame()) {
        if let Ok(m) = CanOpenMessage::decode(&f) {
            prop_assert_eq!(m.encode(), Ok(f));
        }
        // The pod-level decoder never panics and always serialises.
        let pod = GimbalCanProfile::default().decode(&f);
        let v = serde_json::to_value(pod).unwrap();
        prop_assert!(v["kind"].is_string());
        let _ = pod.to_string();
    }

    #[test]
    fn canopen_encode_decode_round_trip(m in arb_message()) {
        let f = m.encode().unwrap();
        prop_assert_eq!(CanOpenMessage::decode(&f), Ok(m));
        prop_assert!(!f.is_extended());
    }

    #[test]
    fn trigger_round_trip(
        node in 1u8..=127,
        t in any::<u32>(),
        c in any::<u16>(),
        len in any::<u16>(),
        pps in any::<bool>(),
    ) {
        let m = if pps {
            TriggerMessage::Pps(PpsReport { board_time_us: t, pps_counter: c })
        } else {
            TriggerMessage::Exposure(ExposureReport { board_time_us: t, frame_counter: c, exposure_us: len })
        };
        let f = m.encode(node).unwrap();
        prop_assert_eq!(TriggerMessage::decode(node, &f), Ok(Some(m)));
        // And it is a well-formed CANopen TPDO of that node.
        let expected_pdo = if pps { 2 } else { 1 };
        let is_own_tpdo = matches!(CanOpenMessage::decode(&f),
            Ok(CanOpenMessage::Tpdo { pdo, node: n, .. }) if pdo == expected_pdo && n == node);
        prop_assert!(is_own_tpdo);
    }

    #[test]
    fn unwrapper_follows_steps_under_half_period(
        start in any::<u32>(),
        steps in vec(-(1i64 << 31) + 1..(1i64 << 31), 1..200),
    ) {
        let mut u = Unwrapper::new(32);
        let mut truth = i64::from(start);
        prop_assert_eq!(u.unwrap(u64::from(start)), truth);
        for s in steps {
            truth += s;
            let raw = truth.rem_euclid(1 << 32) as u64;
            prop_assert_eq!(u.unwrap(raw), truth);
        }
    }

    #[test]
    fn encoder_angle_counts_within_half_step(cfg in arb_axis(), a in -20.0f64..20.0) {
        let counts = cfg.counts_for_angle(a);
        let n = i64::from(cfg.steps_per_turn);
        if cfg.signed {
            prop_assert!(2 * counts > -n && 2 * counts <= n, "{counts}");
        } else {
            prop_assert!((0..n).contains(&counts), "{counts}");
        }
        let back = cfg.angle_rad(counts);
        prop_assert!(back > -PI && back <= PI);
        let err = wrap_pi(back - a).abs();
        prop_assert!(err <= cfg.step_rad() / 2.0 * (1.0 + 1e-9) + 1e-12, "err {err} step {}", cfg.step_rad());
    }

    #[test]
    fn encoder_counts_angle_counts_is_identity_mod_turn(cfg in arb_axis(), c in any::<i64>()) {
        let c = c >> 8; // keep the zero-offset subtraction far from overflow
        let n = i64::from(cfg.steps_per_turn);
        let back = cfg.counts_for_angle(cfg.angle_rad(c));
        prop_assert_eq!(back.rem_euclid(n), c.rem_euclid(n));
    }

    #[test]
    fn encoder_tpdo_position_round_trip(counts in any::<u32>(), len in 1u8..=4, off in 0u8..=4, signed in any::<bool>()) {
        let cfg = EncoderAxisConfig { length_bytes: len, offset_bytes: off, signed, ..EncoderAxisConfig::default() };
        let bits = 8 * u32::from(len);
        let v = i64::from(counts) & ((1i64 << bits) - 1);
        let v = if signed && v >= 1i64 << (bits - 1) { v - (1i64 << bits) } else { v };
        let f = cfg.encode_position(v).unwrap();
        prop_assert_eq!(cfg.position_counts(f.data()), Some(v));
    }
}

#[test]
fn encoder_quantisation_figures() {
    // One 20-bit step: 2π / 2^20 = 5.992e-6 rad = 1.236 arcsec; at 40 m that is 0.24 mm.
    let cfg = EncoderAxisConfig::default();
    assert!((cfg.step_rad() - 5.992_112e-6).abs() < 1e-11);
    assert!((cfg.step_rad().to_degrees() * 3600.0 - 1.235_9).abs() < 1e-3);
    assert!((cfg.step_rad() * 40.0 - 0.000_239_7).abs() < 1e-7);
    assert_eq!(TAU / cfg.step_rad(), 1_048_576.0);
}

// ---------- against the real can-utils ----------

/// Whether the can-utils tools must be present (in CI they are installed).
fn require_can_utils() -> bool {
    std::env::var_os("CI").is_some() || std::env::var_os("PODD_REQUIRE_CAN_UTILS").is_some()
}

fn have(tool: &str) -> bool {
    let found = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).any(|d| d.join(tool).is_file()))
        .unwrap_or(false);
    if !found {
        assert!(!require_can_utils(), "{tool} (can-utils) is required here but not on PATH");
        eprintln!("skipping: {tool} (can-utils) not installed");
    }
    found
}

/// A deterministic mixed set of frames (xorshift), every kind and length, with times.
fn sample_log() -> Vec<(i64, CanFrame)> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut t = 1_436_509_052_249_713_000i64;
    let mut out = Vec::new();
    for i in 0..400 {
        let r = next();
        let len = (r % 9) as usize;
        let data: Vec<u8> = (0..len).map(|k| (r >> (8 * k)) as u8 ^ (i as u8)).collect();
        let f = match i % 5 {
            0 | 1 => CanFrame::new((r >> 20) as u32 & 0x7FF, false, &data).unwrap(),
            2 => CanFrame::new((r >> 24) as u32 & 0x1FFF_FFFF, true, &data).unwrap(),
            3 => CanFrame::remote((r >> 24) as u32 & 0x7FF, r & 1 == 0, len as u8).unwrap(),
            _ => {
                CanFrame::error_frame((r >> 30) as u32 & 0x1FF, &[0, 4, 0, 0, 0, 0, 0, 0]).unwrap()
            }
        };
        t += 1000 * ((next() % 5_000_000) as i64); // up to 5 s between frames, whole µs
        out.push((t, f));
    }
    out
}

fn write_sample(frames: &[(i64, CanFrame)]) -> String {
    let mut text = String::new();
    for (t, f) in frames {
        candump::write_log_line(&mut text, Some(*t), "vcan0", 5, f).unwrap();
        text.push('\n');
    }
    text
}

/// `log2asc` (can-utils) reads our log: one ASC event per frame, same id/kind/dlc/data, and
/// times relative to the first frame to the µs.
#[test]
fn log2asc_reads_every_frame_we_write() {
    if !have("log2asc") {
        return;
    }
    let frames = sample_log();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sample.log");
    std::fs::write(&path, write_sample(&frames)).unwrap();
    let out = Command::new("log2asc").arg("-I").arg(&path).arg("vcan0").output().unwrap();
    assert!(out.status.success(), "log2asc: {}", String::from_utf8_lossy(&out.stderr));
    let asc = String::from_utf8(out.stdout).unwrap();
    let events: Vec<&str> = asc
        .lines()
        .filter(|l| l.trim_start().chars().next().is_some_and(|c| c.is_ascii_digit()))
        .collect();
    assert_eq!(events.len(), frames.len(), "{asc}");
    let t0 = frames[0].0;
    for (line, (t, f)) in events.iter().zip(&frames) {
        let tok: Vec<&str> = line.split_whitespace().collect();
        let rel_us = (t - t0) / 1000;
        assert_eq!(tok[0], format!("{}.{:06}", rel_us / 1_000_000, rel_us % 1_000_000), "{line}");
        assert_eq!(tok[1], "1", "{line}");
        if f.is_error() {
            assert_eq!(tok[2], "ErrorFrame", "{line}");
            continue;
        }
        let id = if f.is_extended() { format!("{:X}x", f.id()) } else { format!("{:X}", f.id()) };
        assert_eq!(tok[2], id, "{line}");
        assert_eq!(tok[3], "Rx", "{line}");
        assert_eq!(tok[4], if f.is_remote() { "r" } else { "d" }, "{line}");
        assert_eq!(tok[5], f.len().to_string(), "{line}");
        let data: Vec<String> = f.data().iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(&tok[6..], &data.iter().map(String::as_str).collect::<Vec<_>>()[..], "{line}");
    }
}

/// `log2long` (can-utils) turns our log into candump's screen format: our screen writer makes
/// the same bytes, and our screen parser reads them back to the same frames and times.
#[test]
fn log2long_output_parses_back_to_the_same_frames() {
    if !have("log2long") {
        return;
    }
    let frames = sample_log();
    let mut child = Command::new("log2long")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        child.stdin.take().unwrap().write_all(write_sample(&frames).as_bytes()).unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), frames.len());
    // Our screen writer produces log2long's lines byte for byte (log2long leaves out the
    // single leading space candump prints).
    let style = candump::ScreenStyle { indent_sff: true, ascii: true };
    for (theirs, (t, f)) in text.lines().zip(&frames) {
        let mut ours = String::new();
        candump::write_screen_line(&mut ours, Some(*t), "vcan0", 5, f, style).unwrap();
        assert_eq!(ours, format!(" {theirs}"));
    }
    let recs: Vec<_> = candump::parse_lines(&text).collect();
    assert_eq!(recs.len(), frames.len());
    for ((line, rec), (t, f)) in recs.into_iter().zip(&frames) {
        let rec =
            rec.unwrap_or_else(|e| panic!("line {line}: {e}: {:?}", text.lines().nth(line - 1)));
        assert_eq!(rec.format, LineFormat::Screen);
        assert_eq!(rec.iface, "vcan0");
        assert_eq!(rec.time_ns, Some(*t));
        assert_eq!(rec.frame, *f, "line {line}");
    }
}

/// The round trip the other way: a log in candump's own byte format (written here by hand in
/// `%010ld.%06ld` / `%*s` style, two interfaces of different name lengths) survives
/// parse → write byte for byte.
#[test]
fn candump_log_bytes_survive_parse_and_write() {
    let log = "(1436509052.249713)  can0 123#DEADBEEF\n\
               (1436509052.249800) vcan10 12345678#R\n\
               (1436509052.250001)  can0 701#7F\n\
               (1436509052.250002) vcan10 20000080#0000000000000000\n\
               (1436509052.250003)  can0 080#\n\
               (1436509052.250004)  can0 604#R8\n";
    let mut out = String::new();
    for (_, r) in candump::parse_lines(log) {
        r.unwrap().write_log(&mut out).unwrap();
        out.push('\n');
    }
    assert_eq!(out, log);
}

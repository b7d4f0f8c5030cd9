//! Property tests for the NovAtel framer: arbitrary input never panics and never yields a frame
//! with a bad CRC; damaged real captures still yield every frame the damage did not touch.
//!
//! The frame positions of the real captures come from `testdata/tools/novscan.py` (an
//! independent Python scanner), and CRCs are re-checked with a bit-by-bit reference written from
//! the CRC definition, not with the crate's own CRC function.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

use podd_testkit::testdata;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use protocols::novatel::framer::{Event, Framer, Stats};
use protocols::novatel::header::{Header, HeaderKind, build_frame};

/// CRC-32 as NovAtel defines it (reflected 0xEDB88320, init 0, no final xor), bit by bit.
fn crc_ref(bytes: &[u8]) -> u32 {
    let mut crc = 0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    crc
}

fn crc_ok(frame: &[u8]) -> bool {
    let n = frame.len();
    n >= 4 && crc_ref(&frame[..n - 4]).to_le_bytes() == frame[n - 4..]
}

/// Feed `bytes` split at the given chunk sizes (cycled), then finish and drain.
fn run_chunked(bytes: &[u8], chunks: &[usize]) -> (Vec<Event>, Stats) {
    let mut f = Framer::new();
    let mut events = Vec::new();
    let mut i = 0;
    let mut k = 0;
    while i < bytes.len() {
        let n = chunks.get(k % chunks.len().max(1)).copied().unwrap_or(usize::MAX).max(1);
        let n = n.min(bytes.len() - i);
        f.feed(&bytes[i..i + n]);
        i += n;
        k += 1;
        while let Some(e) = f.poll() {
            events.push(e);
        }
    }
    f.finish();
    while let Some(e) = f.poll() {
        events.push(e);
    }
    (events, *f.stats())
}

fn frames(events: &[Event]) -> Vec<Vec<u8>> {
    events
        .iter()
        .filter_map(|e| if let Event::Frame(f) = e { Some(f.bytes().to_vec()) } else { None })
        .collect()
}

fn check_invariants(bytes: &[u8], events: &[Event], stats: &Stats) -> Result<(), TestCaseError> {
    for e in events {
        if let Event::Frame(f) = e {
            prop_assert!(crc_ok(f.bytes()), "frame with bad CRC accepted");
            prop_assert_eq!(f.header().frame_len(), f.bytes().len());
        }
        if let Event::Skipped { len } = e {
            prop_assert!(*len > 0);
        }
    }
    prop_assert_eq!(
        stats.frame_bytes + stats.line_bytes + stats.bytes_skipped,
        bytes.len() as u64,
        "every byte accounted for once"
    );
    let skipped: usize =
        events.iter().map(|e| if let Event::Skipped { len } = e { *len } else { 0 }).sum();
    prop_assert_eq!(skipped as u64, stats.bytes_skipped);
    Ok(())
}

/// A real capture and its frames' (offset, length) as found by novscan.
struct Capture {
    name: String,
    bytes: Vec<u8>,
    frames: Vec<(usize, usize)>,
}

/// The small real captures (≤ 70 kB, so each case stays fast in a debug build).
fn captures() -> &'static [Capture] {
    static C: OnceLock<Vec<Capture>> = OnceLock::new();
    C.get_or_init(|| {
        let dir = testdata().join("novatel");
        let tool = testdata().join("tools/novscan.py");
        let mut v = Vec::new();
        let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("testdata missing at {}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        paths.sort();
        for path in paths {
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            let raw = name.ends_with(".gps") || name.ends_with(".GPS") || name.ends_with(".dat");
            if !raw || name.starts_with("rtklib_oem3_") {
                continue;
            }
            let bytes = std::fs::read(&path).unwrap();
            if bytes.len() > 70_000 {
                continue;
            }
            let out = Command::new("python3")
                .arg(&tool)
                .arg("--frames=1000000")
                .arg(&path)
                .output()
                .expect("python3 is needed (installed in CI)");
            assert!(out.status.success(), "novscan failed on {name}");
            let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            let frames: Vec<(usize, usize)> = j["frames_head"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| (f[1].as_u64().unwrap() as usize, f[7].as_u64().unwrap() as usize))
                .collect();
            v.push(Capture { name, bytes, frames });
        }
        assert!(v.len() >= 8, "expected the small NovAtel captures, found {}", v.len());
        v
    })
}

/// One damage to a byte stream.
#[derive(Debug, Clone)]
enum Damage {
    /// Flip bit `bit` of the byte at the relative position.
    Flip { at: f64, bit: u8 },
    /// Insert bytes before the relative position.
    Insert { at: f64, bytes: Vec<u8> },
    /// Delete `len` bytes from the relative position.
    Delete { at: f64, len: usize },
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        (0.0..1.0f64, 0u8..8).prop_map(|(at, bit)| Damage::Flip { at, bit }),
        (0.0..1.0f64, prop::collection::vec(any::<u8>(), 1..24))
            .prop_map(|(at, bytes)| Damage::Insert { at, bytes }),
        (0.0..1.0f64, 1usize..40).prop_map(|(at, len)| Damage::Delete { at, len }),
    ]
}

/// Apply damages (positions in original coordinates) and return the damaged stream plus the
/// original byte ranges each damage touched: `[lo, hi)` — an insertion before byte `p` touches
/// the gap between `p-1` and `p`, recorded as `(p, p)` meaning "strictly inside a frame".
fn apply(orig: &[u8], damages: &[Damage], truncate: Option<f64>) -> (Vec<u8>, Vec<(usize, usize)>) {
    let n = orig.len();
    // Resolve to (original position, edit) sorted by position, applied back to front.
    let mut edits: Vec<(usize, usize, Vec<u8>)> = Vec::new(); // (start, delete_len, insert)
    for d in damages {
        match d {
            Damage::Flip { at, bit } => {
                let p = ((at * n as f64) as usize).min(n - 1);
                edits.push((p, 1, vec![orig[p] ^ (1 << bit)]));
            }
            Damage::Insert { at, bytes } => {
                let p = ((at * n as f64) as usize).min(n);
                edits.push((p, 0, bytes.clone()));
            }
            Damage::Delete { at, len } => {
                let p = ((at * n as f64) as usize).min(n - 1);
                edits.push((p, (*len).min(n - p), Vec::new()));
            }
        }
    }
    edits.sort_by_key(|e| std::cmp::Reverse(e.0));
    // Apply back to front; clamp each edit so it never reaches into the (higher) edit applied
    // before it, so every edit works on original bytes only and its recorded range is exact.
    let mut out = orig.to_vec();
    let mut touched = Vec::new();
    let mut applied: Vec<(usize, usize, usize)> = Vec::new(); // (pos, deleted, inserted)
    let mut limit = n;
    for (p, del, ins) in &edits {
        if *p > limit {
            continue;
        }
        let del = (*del).min(limit - p);
        let ins: &[u8] = if del == 0 && ins.len() == 1 && *p < n && *p + 1 > limit {
            // A flip clamped to nothing: drop it rather than turn it into an insertion.
            &[]
        } else {
            ins
        };
        if del == 0 && ins.is_empty() {
            continue;
        }
        out.splice(*p..p + del, ins.iter().copied());
        touched.push((*p, p + del));
        applied.push((*p, del, ins.len()));
        limit = *p;
    }
    if let Some(t) = truncate.map(|t| ((t * n as f64) as usize).min(n)) {
        // Truncate at original position t (moved back to the start of a deletion that spans
        // it), shifted by the edits applied before it.
        let t = applied
            .iter()
            .filter(|(p, del, _)| *p < t && t < p + del)
            .map(|(p, _, _)| *p)
            .min()
            .unwrap_or(t);
        let shift: isize = applied
            .iter()
            .filter(|(p, _, _)| *p < t)
            .map(|(_, del, ins)| *ins as isize - *del as isize)
            .sum();
        let cut = (t as isize + shift).clamp(0, out.len() as isize) as usize;
        out.truncate(cut);
        touched.push((t, usize::MAX));
    }
    (out, touched)
}

/// Whether the original frame `[s, e)` is untouched by every damage.
fn untouched(s: usize, e: usize, touched: &[(usize, usize)]) -> bool {
    touched.iter().all(|&(lo, hi)| {
        if lo == hi {
            // Insertion before byte `lo`: touches the frame if it lands strictly inside.
            !(s < lo && lo < e)
        } else {
            hi <= s || lo >= e
        }
    })
}

/// `cases` per property, or `PROPTEST_CASES` from the environment for a deeper run.
fn config(cases: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(cases);
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(256))]

    /// Arbitrary bytes: no panic, no bad-CRC frame, bytes accounted for, chunking irrelevant.
    #[test]
    fn random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..3000),
                    chunks in prop::collection::vec(1usize..300, 1..8)) {
        let (whole, stats) = run_chunked(&bytes, &[usize::MAX]);
        check_invariants(&bytes, &whole, &stats)?;
        let (chunked, chunked_stats) = run_chunked(&bytes, &chunks);
        prop_assert_eq!(&chunked, &whole);
        prop_assert_eq!(chunked_stats, stats);
    }

    /// Random bytes biased towards sync bytes and NovAtel punctuation, to reach deep states.
    /// (Generated as plain bytes and mapped, which is much cheaper than a per-byte union.)
    #[test]
    fn sync_heavy_bytes(raw in prop::collection::vec(any::<u8>(), 0..3000),
                        chunks in prop::collection::vec(1usize..64, 1..8)) {
        const SPECIAL: [u8; 10] = [0xAA, 0x44, 0x12, 0x13, b'#', b'*', b'\r', b'\n', 28, 0];
        let bytes: Vec<u8> =
            raw.iter().map(|&b| if b < 120 { SPECIAL[b as usize % 10] } else { b }).collect();
        let (whole, stats) = run_chunked(&bytes, &[usize::MAX]);
        check_invariants(&bytes, &whole, &stats)?;
        let (chunked, _) = run_chunked(&bytes, &chunks);
        prop_assert_eq!(&chunked, &whole);
    }
}

#[derive(Debug, Clone)]
enum Segment {
    Long { id: u16, body: Vec<u8>, extra_header: u8 },
    Short { id: u16, body: Vec<u8> },
    Ascii { text: String },
    Text { text: String },
    Garbage(Vec<u8>),
}

fn segment() -> impl Strategy<Value = Segment> {
    let body = prop::collection::vec(
        prop_oneof![Just(0xAAu8), Just(0x44), Just(0x12), Just(0x13), any::<u8>()],
        0..300,
    );
    prop_oneof![
        (any::<u16>(), body.clone(), prop_oneof![Just(0u8), 0u8..8])
            .prop_map(|(id, body, extra_header)| Segment::Long { id, body, extra_header }),
        (
            any::<u16>(),
            body.clone().prop_map(|mut b| {
                b.truncate(255);
                b
            })
        )
            .prop_map(|(id, body)| Segment::Short { id, body }),
        (
            prop::sample::select(vec!["BESTPOSA", "INSPVAXA", "VERSIONA", "SENDR", "TIMEA"]),
            any::<u32>(),
            prop::collection::vec(b'0'..=b'9', 0..60)
        )
            .prop_map(|(name, n, digits)| Segment::Ascii {
                text: format!("{name},COM1,0,{n};{}", String::from_utf8(digits).unwrap()),
            }),
        (
            prop::sample::select(vec![
                "<OK",
                "<ERROR:Invalid Message",
                "[COM1]",
                "$GPGGA,1,2*47",
                "log com1 bestposb ontime 1"
            ]),
            any::<u16>()
        )
            .prop_map(|(t, n)| Segment::Text { text: format!("{t}{n}") }),
        prop::collection::vec(any::<u8>(), 1..100).prop_map(Segment::Garbage),
    ]
}

fn header(kind: HeaderKind, id: u16, extra: u8) -> Header {
    Header {
        kind,
        header_len: 28 + extra,
        message_id: id,
        message_type: 0,
        port_address: 0x20,
        message_length: 0,
        sequence: 7,
        idle_time: 0,
        time_status: 180,
        week: 2134,
        ms: 506_710_000,
        receiver_status: 0,
        reserved: 0,
        receiver_sw_version: 32768,
    }
}

proptest! {
    #![proptest_config(config(64))]

    /// A synthetic stream of frames (with false syncs in bodies), ASCII logs, text and random
    /// garbage: every frame comes out exactly once and in order, every ASCII log and text line
    /// (each on its own line) comes out, whatever the chunking.
    #[test]
    fn synthetic_streams(segs in prop::collection::vec(segment(), 0..30),
                         chunks in prop::collection::vec(1usize..500, 1..6)) {
        let mut stream = Vec::new();
        let mut want_frames = Vec::new();
        let mut want_lines: Vec<Vec<u8>> = Vec::new();
        for s in &segs {
            match s {
                Segment::Long { id, body, extra_header } => {
                    let start = stream.len();
                    build_frame(&header(HeaderKind::Long, *id, *extra_header), body, &mut stream);
                    want_frames.push(stream[start..].to_vec());
                }
                Segment::Short { id, body } => {
                    let start = stream.len();
                    build_frame(&header(HeaderKind::Short, *id, 0), body, &mut stream);
                    want_frames.push(stream[start..].to_vec());
                }
                Segment::Ascii { text } => {
                    let line = format!("#{text}*{:08x}", crc_ref(text.as_bytes()));
                    stream.extend_from_slice(b"\r\n");
                    stream.extend_from_slice(line.as_bytes());
                    stream.extend_from_slice(b"\r\n");
                    want_lines.push(line.into_bytes());
                }
                Segment::Text { text } => {
                    stream.extend_from_slice(b"\r\n");
                    stream.extend_from_slice(text.as_bytes());
                    stream.extend_from_slice(b"\r\n");
                    want_lines.push(text.clone().into_bytes());
                }
                Segment::Garbage(g) => stream.extend_from_slice(g),
            }
        }
        let (events, stats) = run_chunked(&stream, &chunks);
        check_invariants(&stream, &events, &stats)?;
        prop_assert_eq!(frames(&events), want_frames);
        let got_lines: Vec<Vec<u8>> = events
            .iter()
            .filter_map(|e| match e {
                Event::AsciiLog(a) if a.crc_ok => Some(a.bytes.clone()),
                Event::TextLine(t) => Some(t.clone()),
                _ => None,
            })
            .collect();
        let mut it = got_lines.iter();
        for w in &want_lines {
            prop_assert!(it.any(|g| g == w), "line {:?} missing", String::from_utf8_lossy(w));
        }
    }
}

proptest! {
    #![proptest_config(config(96))]

    /// Real captures with bit flips, insertions, deletions and truncation: no panic, no bad-CRC
    /// frame, every frame the damage did not touch is recovered (resync within one frame),
    /// nothing but real frames comes out, and chunking does not matter.
    #[test]
    fn damaged_real_captures(which in 0usize..64,
                             damages in prop::collection::vec(damage(), 1..5),
                             truncate in prop::option::weighted(0.2, 0.0..1.0f64),
                             chunks in prop::collection::vec(1usize..5000, 1..4)) {
        let caps = captures();
        let cap = &caps[which % caps.len()];
        let (bytes, touched) = apply(&cap.bytes, &damages, truncate);
        let (events, stats) = run_chunked(&bytes, &chunks);
        check_invariants(&bytes, &events, &stats)?;
        let got = frames(&events);
        let mut it = got.iter();
        let mut expected = 0;
        for &(s, len) in &cap.frames {
            if untouched(s, s + len, &touched) {
                expected += 1;
                let want = &cap.bytes[s..s + len];
                prop_assert!(it.any(|g| g.as_slice() == want),
                    "{}: untouched frame at {} (len {}) not recovered; damage {:?}",
                    cap.name, s, len, damages);
            }
        }
        // Nothing else: every emitted frame is one of the original frames (a damaged frame
        // cannot pass the CRC except with probability 2^-32).
        for g in &got {
            prop_assert!(cap.frames.iter().any(|&(s, l)| &cap.bytes[s..s + l] == g.as_slice()),
                "{}: a frame not in the original capture was emitted", cap.name);
        }
        prop_assert!(got.len() >= expected);
    }
}

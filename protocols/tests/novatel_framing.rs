//! The NovAtel framer against every real capture in `testdata/novatel/`.
//!
//! Truth comes from outside this crate: the per-message-id CRC-valid frame counts recorded in
//! `testdata/manifest.json` (written when the captures were collected) and, independently, the
//! output of `testdata/tools/novscan.py` run on the same file now.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use podd_testkit::testdata;
use protocols::novatel::framer::{Event, Framer, Stats};
use protocols::novatel::header::HeaderKind;

/// Raw NovAtel captures: `*.gps`, `*.GPS`, `*.dat` (which covers `*.tcpstream.gps`).
fn captures() -> Vec<PathBuf> {
    let dir = testdata().join("novatel");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("testdata missing at {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.ends_with(".gps") || n.ends_with(".GPS") || n.ends_with(".dat")
        })
        .collect();
    v.sort();
    assert!(v.len() >= 10, "expected the NovAtel captures, found {}", v.len());
    v
}

/// OEM3 uses a different protocol (sync `AA 44 11`, XOR checksum): no OEM4+ frames expected.
fn is_oem3(p: &Path) -> bool {
    p.file_name().unwrap().to_string_lossy().starts_with("rtklib_oem3_")
}

/// Key of a binary frame in the truth tables: (long header?, message id, response bit).
type Key = (bool, u16, bool);

fn run(bytes: &[u8], chunks: &mut dyn FnMut() -> usize) -> (Vec<Event>, Stats) {
    let mut f = Framer::new();
    let mut events = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let n = chunks().max(1).min(bytes.len() - i);
        f.feed(&bytes[i..i + n]);
        i += n;
        while let Some(e) = f.poll() {
            events.push(e);
        }
    }
    f.finish();
    while let Some(e) = f.poll() {
        events.push(e);
    }
    assert_eq!(f.buffered(), 0);
    (events, *f.stats())
}

fn frame_counts(events: &[Event]) -> BTreeMap<Key, u64> {
    let mut m = BTreeMap::new();
    for e in events {
        if let Event::Frame(f) = e {
            let h = f.header();
            *m.entry((h.kind == HeaderKind::Long, h.message_id, h.is_response())).or_insert(0) += 1;
        }
    }
    m
}

fn ascii_counts(events: &[Event]) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    for e in events {
        if let Event::AsciiLog(a) = e
            && a.crc_ok
        {
            let k = format!("{}{}", a.bytes[0] as char, String::from_utf8_lossy(a.name()));
            *m.entry(k).or_insert(0) += 1;
        }
    }
    m
}

/// Parse a Python dict literal of `'NAME(ID)[ [response]]': count` pairs.
fn parse_frame_dict(kind: HeaderKind, dict: &str, out: &mut BTreeMap<Key, u64>) {
    for (k, v) in parse_py_dict(dict) {
        let open = k.rfind('(').expect("key has (id)");
        let close = k.rfind(')').unwrap();
        let id: u16 = k[open + 1..close].parse().unwrap();
        let response = k.ends_with("[response]");
        *out.entry((kind == HeaderKind::Long, id, response)).or_insert(0) += v;
    }
}

fn parse_py_dict(dict: &str) -> Vec<(String, u64)> {
    let inner = dict.trim().trim_start_matches('{').trim_end_matches('}');
    if inner.trim().is_empty() {
        return Vec::new();
    }
    inner
        .split(", '")
        .map(|item| {
            let item = item.trim().trim_start_matches('\'');
            let (k, v) = item.rsplit_once("': ").unwrap_or_else(|| panic!("bad item {item:?}"));
            (k.to_string(), v.trim().parse().unwrap())
        })
        .collect()
}

/// The `{…}` right after `label` in `text`, if present.
fn dict_after<'a>(text: &'a str, label: &str) -> Option<&'a str> {
    let start = text.find(label)? + label.len();
    let rest = &text[start..];
    let open = rest.find('{')?;
    let close = rest.find('}')?;
    Some(&rest[open..=close])
}

struct ManifestTruth {
    frames: BTreeMap<Key, u64>,
    ascii: BTreeMap<String, u64>,
}

fn manifest_truth(file_name: &str) -> ManifestTruth {
    let text = std::fs::read_to_string(testdata().join("manifest.json")).unwrap();
    let rows: serde_json::Value = serde_json::from_str(&text).unwrap();
    let want = format!("novatel/{file_name}");
    let row = rows
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["file"] == want.as_str())
        .unwrap_or_else(|| panic!("{want} has no row in manifest.json"));
    let desc = row["description"].as_str().unwrap();
    let mut frames = BTreeMap::new();
    if let Some(d) = dict_after(desc, "long-header binary frames (CRC OK):") {
        parse_frame_dict(HeaderKind::Long, d, &mut frames);
    }
    if let Some(d) = dict_after(desc, "short-header binary frames (CRC OK):") {
        parse_frame_dict(HeaderKind::Short, d, &mut frames);
    }
    let ascii = dict_after(desc, "ASCII logs (CRC OK):")
        .map(|d| parse_py_dict(d).into_iter().collect())
        .unwrap_or_default();
    ManifestTruth { frames, ascii }
}

#[test]
fn frame_counts_match_manifest_for_every_capture() {
    let mut checked = 0;
    for path in captures() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&path).unwrap();
        let (events, stats) = run(&bytes, &mut || usize::MAX);
        let got = frame_counts(&events);
        if is_oem3(&path) {
            assert_eq!(stats.frames(), 0, "{name}: OEM3 stream must yield no OEM4+ frames");
            continue;
        }
        let truth = manifest_truth(&name);
        assert_eq!(got, truth.frames, "{name}: per-id CRC-valid frame counts vs manifest");
        let n_long: u64 = got.iter().filter(|(k, _)| k.0).map(|(_, v)| v).sum();
        assert_eq!(stats.frames_long, n_long);
        assert_eq!(stats.frames(), got.values().sum::<u64>());
        // The manifest lists ASCII logs for some captures; every listed one must be found.
        let ascii = ascii_counts(&events);
        for (k, v) in &truth.ascii {
            assert_eq!(ascii.get(k), Some(v), "{name}: ASCII log {k}");
        }
        // Byte accounting closes.
        assert_eq!(
            stats.frame_bytes + stats.line_bytes + stats.bytes_skipped,
            bytes.len() as u64,
            "{name}: byte accounting"
        );
        checked += 1;
    }
    assert!(checked >= 15, "only {checked} captures checked");
}

/// Independent cross-check: run the Python scanner on each capture and compare frame counts per
/// id, CRC failures and ASCII log counts.
#[test]
fn frame_counts_match_novscan() {
    let tool = testdata().join("tools/novscan.py");
    for path in captures() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let out = Command::new("python3")
            .arg(&tool)
            .arg(&path)
            .output()
            .expect("python3 is needed for this cross-check (it is installed in CI)");
        assert!(out.status.success(), "novscan failed on {name}");
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let mut want = BTreeMap::new();
        for (field, kind) in [
            ("long_header_frames_crc_ok", HeaderKind::Long),
            ("short_header_frames_crc_ok", HeaderKind::Short),
        ] {
            for (k, n) in v[field].as_object().unwrap() {
                let open = k.rfind('(').unwrap();
                let id: u16 = k[open + 1..k.rfind(')').unwrap()].parse().unwrap();
                *want
                    .entry((kind == HeaderKind::Long, id, k.ends_with("[response]")))
                    .or_insert(0) += n.as_u64().unwrap();
            }
        }
        let bytes = std::fs::read(&path).unwrap();
        let (events, stats) = run(&bytes, &mut || usize::MAX);
        assert_eq!(frame_counts(&events), want, "{name}: frames vs novscan");

        let fails: u64 = ["long_crc_fail_candidates", "short_crc_fail_candidates"]
            .iter()
            .flat_map(|f| v[*f].as_object().unwrap().values())
            .map(|n| n.as_u64().unwrap())
            .sum();
        // novscan CRC-checks every fully buffered candidate; the framer rejects oversize bodies
        // before the CRC, so those count on its side as implausible headers instead.
        assert!(
            stats.crc_failures <= fails && fails <= stats.crc_failures + stats.implausible_headers,
            "{name}: CRC failures {} (+{} implausible) vs novscan {fails}",
            stats.crc_failures,
            stats.implausible_headers
        );

        let want_ascii: BTreeMap<String, u64> = v["novatel_ascii_crc_ok"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, n)| (k.clone(), n.as_u64().unwrap()))
            .collect();
        assert_eq!(ascii_counts(&events), want_ascii, "{name}: ASCII logs vs novscan");

        assert_eq!(
            stats.truncated,
            v["truncated_frame_at_end"].as_u64().unwrap(),
            "{name}: truncated candidates at end of input vs novscan"
        );
        // novscan's "bytes not in valid frames" are the bytes outside CRC-valid binary frames,
        // CRC-valid ASCII logs and checksum-valid NMEA sentences.
        if v["nmea_ok"].as_object().unwrap().is_empty() {
            let ascii_ok_bytes: u64 = events
                .iter()
                .map(|e| match e {
                    Event::AsciiLog(a) if a.crc_ok => a.bytes.len() as u64,
                    _ => 0,
                })
                .sum();
            assert_eq!(
                bytes.len() as u64 - stats.frame_bytes - ascii_ok_bytes,
                v["bytes_not_in_valid_frames"].as_u64().unwrap(),
                "{name}: bytes outside valid frames and ASCII logs vs novscan"
            );
        }
    }
}

/// Chunking must not change the output: 1, 7, 4096 bytes and pseudo-random sizes.
#[test]
fn chunked_feeding_gives_identical_events() {
    for path in captures() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&path).unwrap();
        let (whole, whole_stats) = run(&bytes, &mut || usize::MAX);
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut random = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % 3000) as usize + 1
        };
        // 1-byte chunks only on the smaller files to keep the debug-build run short.
        let sizes: &[usize] = if bytes.len() <= 300_000 { &[1, 7, 4096] } else { &[7, 4096] };
        for &n in sizes {
            let (ev, st) = run(&bytes, &mut || n);
            assert_eq!(ev, whole, "{name}: chunks of {n}");
            assert_eq!(st, whole_stats, "{name}: stats, chunks of {n}");
        }
        let (ev, _) = run(&bytes, &mut random);
        assert_eq!(ev, whole, "{name}: random chunks");
    }
}

/// What the messy GAVLab stream contains besides frames, checked against the bytes seen with
/// `tools/gaps.py`: command echoes, `<OK`/`<ERROR` replies and `[COM1]` prompts as text lines,
/// and the one RANGECMP frame with 9 inserted bytes (gap 230610..231519, 909 bytes, per
/// gaps.py) as a CRC mismatch followed by nothing but skipped bytes and at most a short text
/// fragment until the next good frame.
#[test]
fn messy_stream_text_and_damage() {
    let bytes = std::fs::read(testdata().join("novatel/gavlab_novatel_test2_rcvr1.dat")).unwrap();
    let mut f = Framer::new();
    f.feed(&bytes);
    f.finish();
    let consumed = |s: &Stats| s.frame_bytes + s.line_bytes + s.bytes_skipped;
    let mut lines = Vec::new();
    let mut mismatch_at = None;
    let mut gap = None;
    let mut skipped_in_gap = 0;
    while let Some(e) = f.poll() {
        match e {
            Event::TextLine(t) => lines.push(t),
            Event::CrcMismatch { header } if header.message_id == 140 => {
                mismatch_at = Some(consumed(f.stats()) - 1);
            }
            Event::Skipped { len } if mismatch_at.is_some() && gap.is_none() => {
                skipped_in_gap += len
            }
            Event::Frame(fr) if mismatch_at.is_some() && gap.is_none() => {
                let start = consumed(f.stats()) - fr.bytes().len() as u64;
                gap = Some((mismatch_at.unwrap(), start));
            }
            _ => {}
        }
    }
    assert_eq!(lines[0], b"log com1 gpsephemb once");
    assert_eq!(lines[1], b"<OK");
    assert_eq!(lines[2], b"[COM1]");
    assert!(lines.contains(&b"<ERROR:Invalid Message. Field = BSTXYZB".to_vec()));
    assert!(lines.contains(&b"\x1b[?62;9;c".to_vec()), "terminal reply before a frame");
    // An operator typed `log rangecmpb ontime 1` while frames streamed: the echoed keystrokes sit
    // between frames with no newline (gaps.py shows them at offsets 3621..4939).
    let typed: Vec<&[u8]> = vec![b"l", b"og ", b"ra", b"nge", b"cm", b"pb", b" on", b"time 1"];
    let at = lines.iter().position(|l| l == b"l").expect("first echoed keystroke");
    assert_eq!(lines[at..at + typed.len()].to_vec(), typed);
    assert_eq!(gap, Some((230_610, 231_519)), "damaged RANGECMP reported, next frame found");
    assert!(skipped_in_gap >= 909 - 8, "skipped {skipped_in_gap} of the 909-byte gap");
    assert_eq!(f.stats().crc_failures, 1);
}

/// NovAtel's own EDIE unit-test vectors (some deliberately corrupt): per vector, the CRC-valid
/// binary frames (kind, id), the CRC-failed binary candidates and the ASCII logs with good and
/// bad CRC must match what the vector file records for it.
#[test]
fn edie_test_vectors() {
    let text =
        std::fs::read_to_string(testdata().join("novatel/novatel_edie_python_test_vectors.jsonl"))
            .unwrap();
    let mut checked = 0;
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let bytes: Vec<u8> = if let Some(h) = v["data_hex"].as_str() {
            (0..h.len()).step_by(2).map(|i| u8::from_str_radix(&h[i..i + 2], 16).unwrap()).collect()
        } else if let Some(t) = v["data_text"].as_str() {
            t.as_bytes().to_vec()
        } else {
            continue;
        };
        let what = format!("{} line {}", v["file"], v["line"]);
        let mut want_frames: Vec<(bool, u16)> = Vec::new();
        let mut want_bad_frames = 0u64;
        let mut want_ascii: BTreeMap<(String, bool), u64> = BTreeMap::new();
        for f in v["found"].as_array().unwrap() {
            let fmt = f["fmt"].as_str().unwrap();
            let ok = f["crc_ok"].as_bool().unwrap();
            let count = f["count"].as_u64().unwrap_or(1);
            match (fmt, ok) {
                ("binary_long" | "binary_short", true) => {
                    want_frames.push((fmt == "binary_long", f["id"].as_u64().unwrap() as u16))
                }
                ("binary_long" | "binary_short", false) => want_bad_frames += count,
                ("ascii", _) => {
                    *want_ascii.entry((f["msg"].as_str().unwrap().to_string(), ok)).or_insert(0) +=
                        count
                }
                _ => panic!("{what}: unknown fmt {fmt}"),
            }
        }
        let (events, stats) = run(&bytes, &mut || usize::MAX);
        let got_frames: Vec<(bool, u16)> = events
            .iter()
            .filter_map(|e| match e {
                Event::Frame(f) => {
                    Some((f.header().kind == HeaderKind::Long, f.header().message_id))
                }
                _ => None,
            })
            .collect();
        assert_eq!(got_frames, want_frames, "{what}: frames");
        assert!(
            stats.crc_failures <= want_bad_frames
                && want_bad_frames <= stats.crc_failures + stats.implausible_headers,
            "{what}: CRC failures {} vs {want_bad_frames}",
            stats.crc_failures
        );
        let mut got_ascii: BTreeMap<(String, bool), u64> = BTreeMap::new();
        for e in &events {
            if let Event::AsciiLog(a) = e {
                let k = format!("{}{}", a.bytes[0] as char, String::from_utf8_lossy(a.name()));
                *got_ascii.entry((k, a.crc_ok)).or_insert(0) += 1;
            }
        }
        assert_eq!(got_ascii, want_ascii, "{what}: ASCII logs");
        checked += 1;
    }
    assert!(checked >= 300, "only {checked} vectors");
}

//! Property tests for the NMEA framer and codecs: no panics on any input, no bad checksum ever
//! accepted, every undamaged sentence recovered after damage, and encode → decode round trips.

#![allow(clippy::unwrap_used)]

use podd_testkit::testdata;
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence};
use protocols::nmea::encode::encode_to_string;
use protocols::nmea::sentences::MPS_PER_KNOT;
use protocols::nmea::*;
use std::collections::HashMap;
use std::path::PathBuf;

fn cfg(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::default()
    }
}

/// Every gpsd log, comment lines kept (they are just junk to the framer).
fn logs() -> Vec<Vec<u8>> {
    let dir = testdata().join("nmea");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("testdata missing at {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "log"))
        .collect();
    v.sort();
    assert!(!v.is_empty());
    v.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// Independent checksum check of an accepted sentence (not the framer's code).
fn checksum_ok(raw: &str) -> bool {
    let b = raw.as_bytes();
    let n = b.len();
    if n < 4 || !matches!(b[0], b'$' | b'!') || b[n - 3] != b'*' {
        return false;
    }
    let x = b[1..n - 3].iter().fold(0u8, |a, &c| a ^ c);
    u8::from_str_radix(&raw[n - 2..], 16) == Ok(x) && b.iter().all(|&c| (0x20..=0x7E).contains(&c))
}

/// Runs the framer over `bytes` in chunks of the given sizes (cycled); returns accepted lines.
fn run(bytes: &[u8], chunks: &[usize]) -> Vec<String> {
    let mut f = Framer::new();
    let mut out = Vec::new();
    let mut i = 0;
    let mut k = 0;
    while i < bytes.len() {
        let n = chunks[k % chunks.len()].max(1).min(bytes.len() - i);
        f.feed(&bytes[i..i + n]);
        i += n;
        k += 1;
        while let Some(ev) = f.poll() {
            match ev {
                Event::Sentence { raw, .. } | Event::Invalid { raw, .. } => {
                    assert!(checksum_ok(raw), "accepted a bad sentence: {raw:?}");
                    out.push(raw.to_string());
                }
                Event::Rejected { .. } => {}
            }
        }
    }
    let s = f.stats();
    assert_eq!(s.sentences_ok as usize, out.len());
    out
}

/// Accepted sentences of a clean log with their byte range `[start, end]` (`end` = terminator).
fn sentences_with_ranges(bytes: &[u8]) -> Vec<(usize, usize, String)> {
    let mut v = Vec::new();
    let mut pos = 0;
    for line in bytes.split_inclusive(|&b| b == b'\n') {
        let text = String::from_utf8_lossy(line);
        let t = text.trim_end_matches(['\r', '\n']);
        if let Some(dollar) = t.find('$') {
            let s = &t[dollar..];
            let term = pos + t.len();
            if checksum_ok(s) && s[1..].find(['$', '!']).is_none() && term < bytes.len() {
                v.push((pos + dollar, term, s.to_string()));
            }
        }
        pos += line.len();
    }
    v
}

#[derive(Debug, Clone)]
enum Damage {
    Flip(usize, u8),
    Insert(usize, u8),
    Delete(usize),
}

impl Damage {
    fn at(&self) -> usize {
        match *self {
            Damage::Flip(p, _) | Damage::Insert(p, _) | Damage::Delete(p) => p,
        }
    }
    /// Whether this edit touches the sentence occupying `[start, end]`.
    fn hits(&self, start: usize, end: usize) -> bool {
        match *self {
            Damage::Flip(p, _) | Damage::Delete(p) => (start..=end).contains(&p),
            // Inserting before `start` leaves the sentence intact.
            Damage::Insert(p, _) => p > start && p <= end,
        }
    }
}

fn damage_strategy() -> impl Strategy<Value = Damage> {
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(p, b)| Damage::Flip(p, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Damage::Insert(p, b)),
        any::<usize>().prop_map(Damage::Delete),
    ]
}

proptest! {
    #![proptest_config(cfg(512))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600),
                                chunks in proptest::collection::vec(1usize..64, 1..5)) {
        run(&bytes, &chunks);
        if let Ok(s) = std::str::from_utf8(&bytes) {
            let _ = parse_sentence(s);
            let _ = decode_content(s);
        }
    }

    #[test]
    /// Sentence-shaped text with a valid checksum (at most 6 + 14 × 13 + 3 < 200 bytes) is
    /// always accepted, whatever its fields.
    fn sentence_shaped_noise_never_panics(body in "[A-Z]{2,6}(,[-+0-9.A-Z]{0,12}){0,14}") {
        let line = format!("${body}*{:02X}\r\n", body.bytes().fold(0u8, |a, b| a ^ b));
        let out = run(line.as_bytes(), &[line.len()]);
        prop_assert_eq!(out.len(), 1);
    }
}

proptest! {
    #![proptest_config(cfg(96))]

    #[test]
    fn damaged_logs_recover_every_undamaged_sentence(
        which in any::<prop::sample::Index>(),
        damage in proptest::collection::vec(damage_strategy(), 1..40),
        truncate in proptest::option::of(any::<prop::sample::Index>()),
        chunks in proptest::collection::vec(1usize..300, 1..4),
    ) {
        let all = logs();
        let orig = &all[which.index(all.len())];
        let clean = sentences_with_ranges(orig);
        let mut bytes = orig.clone();
        let cut = truncate.map(|t| t.index(bytes.len() + 1)).unwrap_or(bytes.len());
        bytes.truncate(cut);
        let mut edits: Vec<Damage> = damage.into_iter().map(|d| match d {
            Damage::Flip(p, b) => Damage::Flip(p % cut.max(1), b),
            Damage::Insert(p, b) => Damage::Insert(p % (cut + 1), b),
            Damage::Delete(p) => Damage::Delete(p % cut.max(1)),
        }).filter(|d| d.at() < cut || matches!(d, Damage::Insert(..))).collect();
        edits.sort_by_key(|d| std::cmp::Reverse(d.at()));
        for d in &edits {
            match *d {
                Damage::Flip(p, bit) if p < bytes.len() => bytes[p] ^= 1 << bit,
                Damage::Insert(p, b) if p <= bytes.len() => bytes.insert(p, b),
                Damage::Delete(p) if p < bytes.len() => { bytes.remove(p); }
                _ => {}
            }
        }
        let got = run(&bytes, &chunks);
        let mut have: HashMap<&str, usize> = HashMap::new();
        for s in &got {
            *have.entry(s.as_str()).or_default() += 1;
        }
        for (start, end, s) in &clean {
            if *end >= cut || edits.iter().any(|d| d.hits(*start, *end)) {
                continue;
            }
            let n = have.get(s.as_str()).copied().unwrap_or(0);
            prop_assert!(n > 0, "undamaged sentence lost: {}", s);
            have.insert(s.as_str(), n - 1);
        }
    }
}

// ---- encode → decode round trips: values on each field's printed grid come back bit-exact.

fn time() -> impl Strategy<Value = Option<UtcTime>> {
    proptest::option::of(
        (0u8..24, 0u8..60, 0u8..61, 0u32..1000)
            .prop_map(|(h, m, s, ms)| UtcTime::new(h, m, s, ms * 1_000_000).unwrap()),
    )
}

/// Degrees on the encoder's 1e-7-minute grid, built the way the decoder builds them.
fn angle(max_deg: u64) -> impl Strategy<Value = Option<f64>> {
    proptest::option::of((0..=max_deg * 60 * 10_000_000, any::<bool>()).prop_map(|(t, neg)| {
        let unit = 10_000_000u64;
        let v = (t / (60 * unit)) as f64 + (t % (60 * unit)) as f64 / (60 * unit) as f64;
        if neg && t != 0 { -v } else { v }
    }))
}

/// A real printed with `decimals` decimals.
fn real(max: i64, decimals: u32, signed: bool) -> impl Strategy<Value = Option<f64>> {
    let scale = 10i64.pow(decimals);
    let lo = if signed { -max * scale } else { 0 };
    proptest::option::of((lo..=max * scale).prop_map(move |m| m as f64 / scale as f64))
}

fn knots_mps() -> impl Strategy<Value = Option<f64>> {
    proptest::option::of((0i64..100_000).prop_map(|k| k as f64 / 1000.0 * MPS_PER_KNOT))
}

fn ch(letters: &'static str) -> impl Strategy<Value = Option<char>> {
    proptest::option::of(proptest::sample::select(letters.chars().collect::<Vec<_>>()))
}

fn date2() -> impl Strategy<Value = Option<NmeaDate>> {
    proptest::option::of(
        (0u8..100, 1u8..13, 1u8..29)
            .prop_map(|(y, m, d)| NmeaDate::new_two_digit(y, m, d).unwrap()),
    )
}

fn body() -> impl Strategy<Value = Body<'static>> {
    let gga = (
        time(),
        angle(90),
        angle(180),
        proptest::option::of(0u8..9),
        proptest::option::of(0u8..100),
        real(99, 2, false),
        real(9000, 3, true),
        real(200, 3, true),
        real(999, 1, false),
        proptest::option::of(0u16..1024),
    )
        .prop_map(|(t, la, lo, q, n, h, a, g, age, st)| {
            Body::Gga(Gga {
                utc_time: t,
                lat_deg: la,
                lon_deg: lo,
                fix_quality: q,
                num_sats: n,
                hdop: h,
                alt_msl_m: a,
                geoid_sep_m: g,
                dgps_age_s: age,
                dgps_station: st,
            })
        });
    let rmc = (
        time(),
        ch("AV"),
        angle(90),
        angle(180),
        knots_mps(),
        real(359, 2, false),
        date2(),
        real(179, 2, true),
        ch("ADEFMNPRS"),
        ch("SCUV"),
    )
        .prop_map(|(t, s, la, lo, sp, c, d, mv, mo, ns)| {
            Body::Rmc(Rmc {
                utc_time: t,
                status: s,
                lat_deg: la,
                lon_deg: lo,
                speed_mps: sp,
                course_deg: c,
                date: d,
                magvar_deg: mv,
                mode: mo,
                nav_status: ns,
            })
        });
    let gns = (
        time(),
        angle(90),
        angle(180),
        "[ADEFMNPRS]{0,6}",
        proptest::option::of(0u8..100),
        real(99, 2, false),
        real(9000, 3, true),
        real(200, 3, true),
        real(99, 1, false),
        proptest::option::of(0u16..1024),
        ch("SCUV"),
    )
        .prop_map(|(t, la, lo, mode, n, h, a, g, age, st, ns)| {
            Body::Gns(Gns {
                utc_time: t,
                lat_deg: la,
                lon_deg: lo,
                mode: ModeIndicators::new(mode.as_bytes()).unwrap(),
                num_sats: n,
                hdop: h,
                alt_msl_m: a,
                geoid_sep_m: g,
                dgps_age_s: age,
                dgps_station: st,
                nav_status: ns,
            })
        });
    let gll =
        (angle(90), angle(180), time(), ch("AV"), ch("ADEN")).prop_map(|(la, lo, t, s, m)| {
            Body::Gll(Gll { lat_deg: la, lon_deg: lo, utc_time: t, status: s, mode: m })
        });
    let zda = (
        time(),
        proptest::option::of((1980u16..2100, 1u8..13, 1u8..29)),
        proptest::option::of(-13i16..14),
        proptest::option::of(0u8..60),
    )
        .prop_map(|(t, d, zh, zm)| {
            Body::Zda(Zda {
                utc_time: t,
                date: d.map(|(y, m, d)| NmeaDate::new(y, m, d).unwrap()),
                zone_hours: zh,
                zone_minutes: zm,
            })
        });
    let gst = (
        time(),
        real(999, 3, false),
        real(999, 3, false),
        real(999, 3, false),
        real(179, 1, false),
        real(999, 3, false),
        real(999, 3, false),
        real(999, 3, false),
    )
        .prop_map(|(t, a, b, c, d, e, f, g)| {
            Body::Gst(Gst {
                utc_time: t,
                range_rms_m: a,
                semi_major_sigma_m: b,
                semi_minor_sigma_m: c,
                orientation_deg: d,
                lat_sigma_m: e,
                lon_sigma_m: f,
                alt_sigma_m: g,
            })
        });
    let gsa = (
        ch("AM"),
        proptest::option::of(1u8..4),
        proptest::collection::vec(1u16..400, 0..13),
        real(99, 2, false),
        real(99, 2, false),
        real(99, 2, false),
        proptest::option::of(1u8..7),
    )
        .prop_map(|(m, f, ids, p, h, v, sys)| {
            let mut sat_ids = SatIds::default();
            for id in ids {
                sat_ids.push(id);
            }
            Body::Gsa(Gsa {
                selection_mode: m,
                fix_type: f,
                sat_ids,
                pdop: p,
                hdop: h,
                vdop: v,
                system_id: sys,
                tdop: None,
            })
        });
    let sat = (
        proptest::option::of(1u16..400),
        proptest::option::of(-90i16..91),
        proptest::option::of(0u16..360),
        proptest::option::of(0u8..100),
    )
        .prop_map(|(id, e, a, s)| SatInView {
            id,
            elevation_deg: e,
            azimuth_deg: a,
            snr_dbhz: s,
        });
    let gsv = (
        proptest::option::of(1u8..10),
        proptest::option::of(1u8..10),
        proptest::option::of(0u16..100),
        proptest::collection::vec(sat, 0..5),
        proptest::option::of(0u8..16),
    )
        .prop_map(|(n, k, v, s, sig)| {
            let mut sats = GsvSats::default();
            for x in s {
                sats.push(x);
            }
            Body::Gsv(Gsv { num_msgs: n, msg_num: k, sats_in_view: v, sats, signal_id: sig })
        });
    let vtg = (real(359, 2, false), real(359, 2, false), knots_mps(), ch("ADEN")).prop_map(
        |(c, m, s, mo)| Body::Vtg(Vtg { course_deg: c, course_mag_deg: m, speed_mps: s, mode: mo }),
    );
    let hdt = real(359, 3, false).prop_map(|h| Body::Hdt(Hdt { heading_deg: h }));
    let ths = (real(359, 3, false), ch("AEMSV"))
        .prop_map(|(h, m)| Body::Ths(Ths { heading_deg: h, mode: m }));
    let pashr = (
        time().prop_filter("PASHR is recognised by its time", Option::is_some),
        real(359, 2, false),
        real(90, 2, true),
        real(90, 2, true),
        real(99, 2, true),
        real(9, 3, false),
        real(9, 3, false),
        real(9, 3, false),
        proptest::option::of(0u8..3),
        proptest::option::of(0u8..2),
    )
        .prop_map(|(t, h, r, p, hv, rs, ps, hs, a, i)| {
            Body::Pashr(Pashr {
                utc_time: t,
                heading_deg: h,
                roll_deg: r,
                pitch_deg: p,
                heave_m: hv,
                roll_sigma_deg: rs,
                pitch_sigma_deg: ps,
                heading_sigma_deg: hs,
                aiding_status: a,
                ins_status: i,
            })
        });
    prop_oneof![gga, rmc, gns, gll, zda, gst, gsa, gsv, vtg, hdt, ths, pashr]
}

fn talker() -> impl Strategy<Value = &'static str> {
    proptest::sample::select(vec!["GP", "GN", "GL", "GA", "GB", "BD", "QZ", "GI", "IN", "HE", "AP"])
}

proptest! {
    #![proptest_config(cfg(2048))]

    #[test]
    fn encode_decode_round_trip(b in body(), t in talker()) {
        let talker = if matches!(b, Body::Pashr(_)) { "PASH" } else { t };
        let msg = Message::new(talker, b);
        let text = encode_to_string(&msg).unwrap();
        prop_assert!(text.ends_with("\r\n"));
        let back = parse_sentence(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
        prop_assert_eq!(back, msg, "{}", text);
        // And through the framer, byte by byte.
        let out = run(text.as_bytes(), &[1]);
        prop_assert_eq!(out, vec![text.trim_end().to_string()]);
    }
}

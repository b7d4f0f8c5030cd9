//! Conformance against gpsd's regression outputs: every `testdata/nmea/*.log` with its
//! `.log.chk` (what gpsd 3.2x printed for it under `gpsfake -p`: the sentences its lexer
//! accepted, echoed, each followed by the JSON reports it produced).
//!
//! (a) The sequence of sentences our framer accepts equals gpsd's echoed sequence.
//! (b) Every TPV gpsd printed right after a GGA/RMC/GNS/GLL/ZDA agrees with our decode of that
//!     sentence — `lat`, `lon`, `altMSL` (or `alt` in older outputs), `time` — to gpsd's printed
//!     precision; for a TPV after RMC, `altMSL` is matched by time to the cycle's GGA/GNS.
//!
//! Disagreements are explicit, each with its reason (see `gpsd_lexer_drops` and
//! `gpsd_takes_fix`); there is no numeric tolerance beyond half a unit of gpsd's last printed
//! digit.

#![allow(clippy::unwrap_used)]

use podd_testkit::testdata;
use protocols::nmea::{Body, Event, Framer, Message, NmeaDate, UtcTime, parse_sentence};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Every `*.log` in `testdata/nmea` (fails if the folder is missing or empty).
fn logs() -> Vec<PathBuf> {
    let dir = testdata().join("nmea");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("testdata missing at {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "log"))
        .collect();
    v.sort();
    assert!(v.len() >= 20, "expected the gpsd logs in {}", dir.display());
    v
}

fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

/// The log without its `#` comment lines (gpsfake drops them too).
fn strip_comments(raw: &[u8]) -> Vec<u8> {
    raw.split_inclusive(|&b| b == b'\n')
        .filter(|l| !l.starts_with(b"#"))
        .flatten()
        .copied()
        .collect()
}

/// Lines of the `.chk` file, CR stripped, empty lines dropped.
fn chk_lines(log: &Path) -> Vec<String> {
    let chk = log.with_extension("log.chk");
    let raw = std::fs::read(&chk).unwrap_or_else(|e| panic!("{}: {e}", chk.display()));
    raw.split(|&b| b == b'\n')
        .map(|l| String::from_utf8_lossy(l).trim_end_matches('\r').to_string())
        .filter(|l| !l.is_empty())
        .collect()
}

/// Sentences our framer accepts from `bytes`, fed in chunks of `chunk` bytes.
fn accepted(bytes: &[u8], chunk: usize) -> Vec<String> {
    let mut f = Framer::new();
    let mut out = Vec::new();
    for c in bytes.chunks(chunk) {
        f.feed(c);
        while let Some(ev) = f.poll() {
            match ev {
                Event::Sentence { raw, .. } => out.push(raw.to_string()),
                Event::Invalid { raw, error } => panic!("decode error {error} in {raw}"),
                Event::Rejected { .. } => {}
            }
        }
    }
    out
}

/// Checksum-valid sentences gpsd's lexer drops, and why. gpsd's NMEA lexer only enters the
/// sentence state for talker IDs it knows; `IM` (the Android GPSD Forwarder's NavIC GSA —
/// NMEA 4.11 assigns NavIC the `GI` talker) is not one of them. podd accepts any two-character
/// talker: the checksum is valid and the sentence is well formed.
fn gpsd_lexer_drops(raw: &str) -> Option<&'static str> {
    raw.starts_with("$IM").then_some("talker IM unknown to gpsd's lexer")
}

#[test]
fn accepted_sentences_equal_gpsd_echo() {
    let mut total = 0;
    let mut dropped_by_gpsd = 0;
    for log in logs() {
        let bytes = strip_comments(&std::fs::read(&log).unwrap());
        let ours = accepted(&bytes, 4096);
        // Byte-at-a-time and odd chunkings give the same sentences.
        assert_eq!(accepted(&bytes, 1), ours, "{}", name(&log));
        assert_eq!(accepted(&bytes, 37), ours, "{}", name(&log));
        let theirs: Vec<String> =
            chk_lines(&log).into_iter().filter(|l| !l.starts_with('{')).collect();
        let (excepted, kept): (Vec<String>, Vec<String>) =
            ours.into_iter().partition(|s| gpsd_lexer_drops(s).is_some());
        for s in &excepted {
            assert!(!theirs.contains(s), "{}: gpsd did accept {s}", name(&log));
        }
        assert_eq!(kept, theirs, "{}", name(&log));
        total += kept.len();
        dropped_by_gpsd += excepted.len();
    }
    // 51 `$IMGSA` in gpsd_gpsdf.log are the only difference.
    assert_eq!(dropped_by_gpsd, 51);
    assert!(total > 9000, "{total}");
}

/// Whether gpsd takes a fix from this sentence. gpsd only reports a position from a sentence
/// that claims one: GGA with a fix quality ≥ 1 *and* at least one satellite used (hemi.log,
/// furuno_gl_ga.log and saab-r4.log print quality 1/2 with 0 or no satellites, and gpsd reports
/// no fix), RMC and GLL with status `A`, GNS with a mode other than all-`N` and a navigational
/// status other than `V` (NMEA 4.1 "not valid"). We decode the printed position regardless and
/// carry the validity flags; the caller decides.
fn gpsd_takes_fix(m: &Message<'_>) -> bool {
    match m.body {
        Body::Gga(g) => g.fix_quality.unwrap_or(0) >= 1 && g.num_sats.unwrap_or(0) >= 1,
        Body::Rmc(r) => r.status == Some('A'),
        Body::Gll(g) => g.status == Some('A'),
        Body::Gns(g) => !g.mode.as_str().bytes().all(|c| c == b'N') && g.nav_status != Some('V'),
        _ => false,
    }
}

/// `v` as printed by gpsd, and its number of decimals.
fn printed(v: &Value) -> Option<(f64, i32)> {
    let s = v.to_string();
    let d = s.find('.').map_or(0, |i| (s.len() - i - 1) as i32);
    Some((v.as_f64()?, d))
}

/// Equal to gpsd's printed digits: within half a unit of the last printed decimal, plus the
/// two f64 roundings (ours and the parse of gpsd's text, 1 ulp each). The ulps matter only for
/// exact ties: nmea-fuzzy-cases.log's `4134.49822493` is exactly 41.5749704155°, half-way
/// between gpsd's 9-decimal neighbours, which gpsd printed as …416.
fn same_as_printed(ours: f64, theirs: &Value) -> bool {
    let Some((g, d)) = printed(theirs) else { return false };
    let ulp = f64::EPSILON * g.abs().max(ours.abs());
    (ours - g).abs() <= 0.5 * 10f64.powi(-d) + 2.0 * ulp
}

/// gpsd's ISO time `2020-03-18T13:28:19.600Z` → (date, time of day in ms).
fn gpsd_time(s: &str) -> (NmeaDate, i64) {
    let n = |a: usize, b: usize| s[a..b].parse::<u32>().unwrap();
    let date = NmeaDate::new(n(0, 4) as u16, n(5, 7) as u8, n(8, 10) as u8).unwrap();
    let (h, m) = (n(11, 13) as i64, n(14, 16) as i64);
    let sec: f64 = s[17..s.len() - 1].parse().unwrap();
    (date, (h * 3600 + m * 60) * 1000 + (sec * 1000.0).round() as i64)
}

fn tod_ms(t: UtcTime) -> i64 {
    t.tod_ns() / 1_000_000
}

/// The reference year for RMC's two-digit years: these captures span 2006–2026, so any year
/// in 1977–2055 places them; 2025 is simply "about now".
const REFERENCE_YEAR: u16 = 2025;

#[derive(Default, Debug)]
struct Tally {
    positions: usize,
    altitudes: usize,
    times: usize,
    dates: usize,
    invalid_fix_skipped: usize,
}

#[test]
fn positions_and_times_equal_gpsd_tpv() {
    let mut tally = Tally::default();
    for log in logs() {
        let file = name(&log);
        let lines = chk_lines(&log);
        // Altitude of the latest GGA/GNS, with its time of day.
        let mut last_alt: Option<(Option<i64>, f64)> = None;
        let mut prev: Option<&str> = None;
        for line in &lines {
            if !line.starts_with('{') {
                prev = Some(line);
                if line.starts_with("$PASHR,POS,") {
                    // gpsd decodes Ashtech's proprietary position reply and takes its altitude
                    // (ellipsoidal, turned into MSL with gpsd's own geoid model: ac12_binary.log
                    // 058.48 → altMSL 73.492). podd leaves `$PASHR,POS` as an unknown sentence,
                    // so the cycle's altitude is no longer the GGA's.
                    last_alt = None;
                }
                if let Ok(m) = parse_sentence(line) {
                    match m.body {
                        Body::Gga(g) if gpsd_takes_fix(&m) => {
                            last_alt = g.alt_msl_m.map(|a| (g.utc_time.map(tod_ms), a))
                        }
                        Body::Gns(g) if gpsd_takes_fix(&m) => {
                            last_alt = g.alt_msl_m.map(|a| (g.utc_time.map(tod_ms), a))
                        }
                        _ => {}
                    }
                }
                continue;
            }
            let Ok(j) = serde_json::from_str::<Value>(line) else { continue };
            if j["class"] != "TPV" {
                continue;
            }
            let Some(s) = prev else { continue };
            let m = parse_sentence(s).unwrap_or_else(|e| panic!("{file}: {e} in {s}"));
            let ctx = format!("{file}: {s}\n  gpsd: {line}");
            let tpv_time = j["time"].as_str().map(gpsd_time);
            let (lat, lon, alt, time) = match m.body {
                Body::Gga(g) => (g.lat_deg, g.lon_deg, g.alt_msl_m, g.utc_time),
                Body::Gns(g) => (g.lat_deg, g.lon_deg, g.alt_msl_m, g.utc_time),
                Body::Rmc(r) => (r.lat_deg, r.lon_deg, None, r.utc_time),
                Body::Gll(g) => (g.lat_deg, g.lon_deg, None, g.utc_time),
                Body::Zda(z) => {
                    // ZDA sets gpsd's date and time outright.
                    let (Some(t), Some(d)) = (z.utc_time, z.date) else { continue };
                    let (gd, gt) = tpv_time.unwrap_or_else(|| panic!("no time: {ctx}"));
                    assert_eq!((d, tod_ms(t)), (gd, gt), "{ctx}");
                    tally.times += 1;
                    tally.dates += 1;
                    continue;
                }
                _ => continue,
            };
            if !gpsd_takes_fix(&m) {
                // gpsd reports no fix from it (checked), and for RMC `V` it also keeps the
                // previous time (unicore-um621.log: `000706.00,V` → TPV 00:07:05).
                assert!(
                    j["mode"].as_i64().unwrap_or(0) <= 1 && j["lat"].is_null(),
                    "gpsd took a fix from an invalid sentence: {ctx}"
                );
                tally.invalid_fix_skipped += 1;
                continue;
            }
            let (Some(lat), Some(lon)) = (lat, lon) else {
                panic!("valid fix, no position: {ctx}")
            };
            assert!(same_as_printed(lat, &j["lat"]), "lat {lat}: {ctx}");
            assert!(same_as_printed(lon, &j["lon"]), "lon {lon}: {ctx}");
            tally.positions += 1;
            let g_alt = if j["altMSL"].is_null() { &j["alt"] } else { &j["altMSL"] };
            let alt = alt.or_else(|| {
                // RMC carries no altitude: gpsd merged the cycle's GGA/GNS of the same time.
                let (t, a) = last_alt?;
                (t.is_some() && t == time.map(tod_ms)).then_some(a)
            });
            if let Some(a) = alt {
                assert!(same_as_printed(a, g_alt), "alt {a}: {ctx}");
                tally.altitudes += 1;
            }
            if let (Some(t), Some((gd, gt))) = (time, tpv_time) {
                assert_eq!(tod_ms(t), gt, "time: {ctx}");
                tally.times += 1;
                if let Body::Rmc(r) = m.body
                    && let Some(d) = r.date
                {
                    assert_eq!(d.resolve_century(REFERENCE_YEAR), Some(gd), "date: {ctx}");
                    tally.dates += 1;
                }
            }
        }
    }
    println!("{tally:?}");
    // Floors from the logs present on 2026-12-12 (397 / 350 / 717 / 591 / 238): more logs may
    // only raise them.
    assert!(tally.positions >= 397, "{tally:?}");
    assert!(tally.altitudes >= 350, "{tally:?}");
    assert!(tally.times >= 717, "{tally:?}");
    assert!(tally.dates >= 591, "{tally:?}");
}

/// gpsd_hp58534a.log has no checksums: gpsd 3.23 (the `.chk`) ignores every line, and so does
/// podd by default (checked above). With `accept_missing_checksum` podd decodes them. The
/// installed `gpsdecode` 3.22 also accepts them (`grep -v '^#' gpsd_hp58534a.log | gpsdecode`
/// prints one TPV: lat -33.817228333, lon 18.732136667, altMSL 115.4000) — but dated
/// `2030-06-10T22:24:50Z`: it "corrects" the ZDA's 2010-10-25 by 1024 GPS weeks (a rollover
/// fix misapplied). The ZDA and the log header (`# Date: 2010-10-26`, submitted the next day)
/// agree on 2010; podd keeps the printed date.
#[test]
fn hp58534a_without_checksums_when_configured() {
    use protocols::nmea::FramerConfig;
    let log = testdata().join("nmea/gpsd_hp58534a.log");
    let bytes = strip_comments(&std::fs::read(&log).unwrap());
    let cfg = FramerConfig { accept_missing_checksum: true, ..FramerConfig::default() };
    let mut f = Framer::with_config(cfg);
    f.feed(&bytes);
    let (mut n, mut zda, mut gga) = (0, None, None);
    while let Some(ev) = f.poll() {
        match ev {
            Event::Sentence { message, .. } => {
                n += 1;
                match message.body {
                    Body::Zda(z) => zda = Some(z),
                    Body::Gga(g) if gga.is_none() => gga = Some(g),
                    _ => {}
                }
            }
            other => panic!("{other:?}"),
        }
    }
    assert_eq!((n, f.stats().missing_checksum), (13, 13));
    let z = zda.unwrap();
    assert_eq!(z.date.unwrap().to_string(), "2010-10-25");
    assert_eq!(z.utc_time.unwrap().to_string(), "22:24:49.000");
    let g = gga.unwrap();
    let j: Value = serde_json::json!({"lat": -33.817228333, "lon": 18.732136667, "alt": 115.4});
    assert!(same_as_printed(g.lat_deg.unwrap(), &j["lat"]));
    assert!(same_as_printed(g.lon_deg.unwrap(), &j["lon"]));
    assert_eq!(g.alt_msl_m, Some(115.4));
}

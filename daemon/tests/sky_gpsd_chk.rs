//! SKY's `used` flags against gpsd's own regression outputs for real receivers.
//!
//! Each capture in `../shared/testdata/nmea/` comes with gpsd's `.chk` file: the JSON that
//! gpsd's regression suite expects from that log (written by a gpsd newer than Debian 12's
//! 3.22). This test feeds the capture, as bytes, through podd's NMEA reports
//! (`runtime::nmea_out::GnssReports`) and compares, SKY by SKY, the set of satellites marked
//! used — per constellation, so GSA's NMEA 4.11 system id must reach the right satellites.
//!
//! Why it exists: gpsmon and cgps of gpsd 3.22 show the Galileo satellites of a `$GNGSA …,3`
//! sentence as unused. That is gpsd 3.22's own decoding: fed a real u-blox ZED-F9P log by
//! `gpsfake`, 3.22 marks every Galileo satellite unused, while the `.chk` of the same log
//! (newer gpsd) marks 307, 312, … used. podd follows the newer gpsd and NMEA 4.11, and this
//! test holds it there.
//!
//! gpsd re-reports SKY as each GSA or GSV sentence of a cycle arrives, so its `.chk` also holds
//! the partial used sets of a cycle; podd reports once per cycle. So: every used set podd
//! reports must be one that gpsd reports, and over the whole log both must use the same
//! satellites.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeSet;

use podd::runtime::nmea_out::{GnssOut, GnssReports};
use podd::service::gpsd_json::Message;

/// (gnssid, svid) of the used satellites of one SKY.
type UsedSet = BTreeSet<(u8, u16)>;

/// Captures whose GSA carries NMEA 4.11 system ids, Galileo (3) among them, with the receiver.
const CAPTURES: &[(&str, &str)] = &[
    ("gpsd_ublox-zed-f9p-nmea.log", "u-blox ZED-F9P"),
    ("gpsd_unicore-um621.log", "Unicore UM621"),
];

fn dedup(sets: Vec<UsedSet>) -> Vec<UsedSet> {
    let mut out: Vec<UsedSet> = Vec::new();
    for s in sets {
        if !s.is_empty() && out.last() != Some(&s) {
            out.push(s);
        }
    }
    out
}

/// The used sets of gpsd's SKY lines in a `.chk` file.
fn gpsd_used(chk: &str) -> Vec<UsedSet> {
    let sets = chk
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["class"] == "SKY" && v["satellites"].is_array())
        .map(|v| {
            v["satellites"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|s| s["used"] == true)
                .filter_map(|s| Some((s["gnssid"].as_u64()? as u8, s["svid"].as_u64()? as u16)))
                .collect()
        })
        .collect();
    dedup(sets)
}

/// The used sets of podd's SKY reports for the capture's bytes, and how many SKYs it made.
fn podd_used(log: &[u8]) -> (Vec<UsedSet>, usize) {
    let mut reports = GnssReports::new("gnss", 2022);
    let mut out = Vec::new();
    // Fed in 64-byte reads, as a serial port delivers them.
    for chunk in log.chunks(64) {
        reports.on_bytes(chunk, Some(18), &mut out);
    }
    let sets: Vec<UsedSet> = out
        .into_iter()
        .filter_map(|o| match o {
            GnssOut::Report(m) => match *m {
                Message::Sky(s) => Some(
                    s.satellites
                        .iter()
                        .filter(|s| s.used)
                        .filter_map(|s| Some((s.gnssid?, s.svid?)))
                        .collect(),
                ),
                _ => None,
            },
            GnssOut::Sentence(_) => None,
        })
        .collect();
    let n = sets.len();
    (dedup(sets), n)
}

#[test]
fn used_satellites_follow_gpsd_regression_outputs_galileo_included() {
    for (name, receiver) in CAPTURES {
        let path = podd_testkit::capture(format!("nmea/{name}"));
        let log = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let chk_path = path.with_file_name(format!("{name}.chk"));
        let chk = std::fs::read_to_string(&chk_path)
            .unwrap_or_else(|e| panic!("{}: {e}", chk_path.display()));

        let expected = gpsd_used(&chk);
        let (got, skys) = podd_used(&log);
        // One SKY per NMEA cycle (a cycle holds one GGA), less the first and last cycle.
        let cycles =
            log.split(|b| *b == b'\n').filter(|l| l.windows(4).any(|w| w == b"GGA,")).count();
        assert!(skys + 2 >= cycles, "{name}: {skys} SKY reports for {cycles} cycles");
        assert!(expected.len() >= 3, "{name}: only {} used sets in gpsd's .chk", expected.len());
        let galileo = |sets: &[UsedSet]| sets.iter().flatten().filter(|(g, _)| *g == 2).count();
        assert!(galileo(&expected) > 0, "{name}: gpsd's .chk uses no Galileo satellite");
        println!(
            "{name} ({receiver}): {cycles} cycles, {skys} SKY from podd; {} distinct used sets \
             in gpsd's .chk, {} in podd's; Galileo used entries {} / {}",
            expected.len(),
            got.len(),
            galileo(&expected),
            galileo(&got)
        );
        // gpsd re-reports SKY as each GSA/GSV of a cycle arrives, so its list holds the
        // partial sets of a cycle too; podd reports once per cycle. Every set podd reports must
        // be one gpsd reports, and over the log both must use the same satellites.
        for s in &got {
            assert!(expected.contains(s), "{name}: podd reports a used set gpsd never does: {s:?}");
        }
        let union = |sets: &[UsedSet]| sets.iter().flatten().copied().collect::<UsedSet>();
        assert_eq!(union(&got), union(&expected), "{name}: satellites used over the log");
    }
}

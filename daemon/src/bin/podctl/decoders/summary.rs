//! The closing summary object of `podctl decode`.

use std::collections::BTreeMap;

use serde::Serialize;

/// Counts over one decoded input. Serialized as the last JSON line, `"proto": "summary"`.
#[derive(Debug, Clone, Default, Serialize)]
pub(crate) struct Summary {
    /// Always `"summary"`.
    pub proto: &'static str,
    /// Input format used (after auto-detection).
    pub format: &'static str,
    /// Bytes read.
    pub bytes: u64,
    /// Messages framed and checksum-valid, all protocols (NovAtel binary + ASCII logs, NMEA
    /// sentences, CAN frames).
    pub frames: u64,
    /// Frames/sentences/logs whose CRC or checksum failed.
    pub crc_errors: u64,
    /// Bytes that belonged to nothing recognisable.
    pub bytes_skipped: u64,
    /// Valid messages of a type not interpreted (NovAtel ids without a body decoder, NMEA types
    /// not interpreted, CAN ids of no configured device).
    pub unknown: u64,
    /// Known messages whose body could not be decoded (e.g. too short).
    pub decode_errors: u64,
    /// Text lines that are neither NMEA nor NovAtel ASCII logs (command replies, prompts, echoes).
    pub text_lines: u64,
    /// NovAtel binary frames still incomplete at end of input.
    pub truncated: u64,
    /// NMEA sentences rejected (too long, no checksum, bad characters).
    pub nmea_rejected: u64,
    /// candump lines that could not be parsed.
    pub bad_lines: u64,
    /// Count per protocol and message type, e.g. `{"nmea": {"GGA": 12}, "novatel": {"INSPVAX": 2}}`.
    pub types: BTreeMap<&'static str, BTreeMap<String, u64>>,
}

impl Summary {
    /// An empty summary for `format`.
    pub(crate) fn new(format: &'static str) -> Self {
        Summary { proto: "summary", format, ..Default::default() }
    }

    /// Count one message of a type.
    pub(crate) fn count(&mut self, proto: &'static str, kind: &str) {
        let per = self.types.entry(proto).or_default();
        match per.get_mut(kind) {
            Some(n) => *n += 1,
            None => {
                per.insert(kind.to_string(), 1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_per_type() {
        let mut s = Summary::new("auto");
        s.count("nmea", "GGA");
        s.count("nmea", "GGA");
        s.count("novatel", "INSPVAX");
        s.count("nmea", "G");
        assert_eq!(s.types["nmea"]["GGA"], 2);
        assert_eq!(s.types["novatel"]["INSPVAX"], 1);
        assert_eq!(s.types["nmea"]["G"], 1);
        assert_eq!(s.types.len(), 2);
    }
}

//! The POS dialects podd speaks: one table from a configured dialect to its byte stream
//! (framer, decoder, byte timing, ingest), and the dialect-neutral decoded log the rest of podd
//! sees.
//!
//! Adding a POS dialect is one ingest file (`ingest/<dialect>.rs`: a stream type with `feed`,
//! `finish` and `stats` that emits [`Decoded`] logs, and a log type with a name, its geoid
//! undulation and its recorded fields) plus one arm in each enum of this file: [`PosDialect`] (the configuration name),
//! [`PosLog`] (its decoded logs) and [`PosStream`] (its state).

use protocols::line::LineTiming;

pub use super::decoded::{Decoded, PosStreamStats};
use super::novatel::{NovatelLog, NovatelStream};

/// Which protocol the POS speaks on its serial port (the service configuration's
/// `devices.pos.protocol`).
/// Serialised by its configuration name ([`PosDialect::name`]).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum PosDialect {
    /// NovAtel OEM7 / SPAN binary and ASCII logs (INSPVA(S/X), INSSTDEV(S), MARKxTIME/PVA, TIME).
    #[default]
    #[serde(rename = "novatel-oem7")]
    NovatelOem7,
}

impl PosDialect {
    /// Every dialect, in the order the configuration documentation lists them.
    pub const ALL: [PosDialect; 1] = [PosDialect::NovatelOem7];

    /// The configuration name (`devices.pos.protocol = "novatel-oem7"`).
    pub fn name(self) -> &'static str {
        match self {
            PosDialect::NovatelOem7 => "novatel-oem7",
        }
    }

    /// The dialect a configuration name stands for.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == name)
    }
}

impl std::fmt::Display for PosDialect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One decoded POS log, in its dialect's own types.
#[derive(Debug, Clone, PartialEq)]
pub enum PosLog {
    /// A NovAtel log: its header and decoded body.
    Novatel(NovatelLog),
}

impl PosLog {
    /// The log's name as its dialect spells it (`INSPVAS`, …).
    pub fn name(&self) -> &'static str {
        match self {
            PosLog::Novatel(l) => l.message.name(),
        }
    }

    /// The GPS time the log is stamped with, ns (NovAtel: its header's, millisecond
    /// resolution).
    pub fn stamp_gps_ns(&self) -> i64 {
        match self {
            PosLog::Novatel(l) => l.header.gps_time_ns(),
        }
    }

    /// The geoid undulation (geoid above the ellipsoid, m) the log reports, if it carries one
    /// (NovAtel INSPVAX and BESTPOS do).
    pub fn geoid_undulation_m(&self) -> Option<f64> {
        match self {
            PosLog::Novatel(l) => l.geoid_undulation_m(),
        }
    }
}

/// A decoded POS log, with the host time its first byte is estimated to have arrived, and
/// the fusion inputs derived from it ([`Decoded`]).
pub type DecodedLog = Decoded<PosLog>;

impl From<NovatelLog> for PosLog {
    fn from(l: NovatelLog) -> Self {
        PosLog::Novatel(l)
    }
}

/// Serialised as `{"start_host_ns", "msg", …the dialect's fields}` (the `/pos/decoded`
/// payload; NovAtel: `"header"`, `"body"`).
impl serde::Serialize for DecodedLog {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        match &self.log {
            PosLog::Novatel(l) => {
                let mut st = s.serialize_struct("DecodedLog", 4)?;
                st.serialize_field("start_host_ns", &self.start_host_ns)?;
                st.serialize_field("msg", self.log.name())?;
                st.serialize_field("header", &l.header)?;
                st.serialize_field("body", &l.message)?;
                st.end()
            }
        }
    }
}

/// The state of one POS byte stream: framer, decoder and byte timing of its dialect.
#[derive(Debug)]
pub enum PosStream {
    /// NovAtel OEM7.
    Novatel(NovatelStream),
}

impl PosStream {
    /// A stream of `dialect` on a line with `line` timing.
    pub fn new(dialect: PosDialect, line: LineTiming) -> Self {
        match dialect {
            PosDialect::NovatelOem7 => PosStream::Novatel(NovatelStream::new(line)),
        }
    }

    /// Feed the bytes of one read that returned at `host_ns` (the host time of its last
    /// byte); appends every log completed by them.
    pub fn feed(&mut self, host_ns: i64, bytes: &[u8], out: &mut Vec<DecodedLog>) {
        match self {
            PosStream::Novatel(s) => s.feed(host_ns, bytes, out),
        }
    }

    /// End of input (the last read returned at `host_ns`): emit what is still buffered.
    pub fn finish(&mut self, host_ns: i64, out: &mut Vec<DecodedLog>) {
        match self {
            PosStream::Novatel(s) => s.finish(host_ns, out),
        }
    }

    /// Counters.
    pub fn stats(&self) -> PosStreamStats {
        match self {
            PosStream::Novatel(s) => s.stats(),
        }
    }

    /// The line's timing.
    pub fn line(&self) -> LineTiming {
        match self {
            PosStream::Novatel(s) => s.line(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_dialect_has_a_unique_name_that_reads_back() {
        for d in PosDialect::ALL {
            assert_eq!(PosDialect::from_name(d.name()), Some(d));
        }
        assert_eq!(PosDialect::from_name("novatel"), None);
        assert_eq!(PosDialect::default(), PosDialect::NovatelOem7);
        // The serde name is the configuration name.
        #[derive(serde::Deserialize)]
        struct W {
            d: PosDialect,
        }
        for d in PosDialect::ALL {
            let w: W = serde::Deserialize::deserialize(serde::de::value::MapDeserializer::<
                _,
                serde::de::value::Error,
            >::new(
                [("d", d.name())].into_iter()
            ))
            .unwrap();
            assert_eq!(w.d, d);
        }
    }
}

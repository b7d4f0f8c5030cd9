//! NMEA 0183: the GNSS receiver's language.
//!
//! * [`framer`] — the streaming, sans-IO sentence framer ([`Framer`]: `feed` bytes, `poll`
//!   events). It enforces checksums, a length limit, skips and counts junk and resyncs at the
//!   next `$`/`!` after any damage, the way gpsd's packet lexer does.
//! * [`sentences`] — typed bodies of GGA, RMC, GNS, GLL, ZDA, GST, GSA, GSV, VTG, HDT, THS and
//!   the PASHR attitude sentence, decoded from any talker.
//! * [`encode`] — writes every one of them back out with a checksum (podsim emits GGA, RMC, ZDA,
//!   GST).
//! * [`fields`] — the zero-copy field splitter and exact number parsing under both.
//! * [`time`] — UTC time of day (leap second `hhmm60` accepted), dates, two-digit years.
//!
//! A checksum-valid sentence of a type this module does not interpret still decodes, as
//! [`Body::Unknown`] with its raw fields. Empty fields are `None`, never zero.
//!
//! [`Message`] serialises (serde) with the keys `talker`, `type`, `utc_tod_ns` (when the
//! sentence has a time) and the body's fields (`utc_time` as `"hh:mm:ss.sss"`, `date` as
//! `"YYYY-MM-DD"`, `lat_deg`, `lon_deg`, `alt_msl_m`, …; `fields` for unknown types).

pub mod encode;
pub mod error;
pub mod fields;
pub mod framer;
pub mod sentences;
pub mod time;

pub use error::{DecodeError, DecodeErrorKind};
pub use framer::{Event, Framer, FramerConfig, FramerStats, Rejection};
pub use sentences::{
    Gga, Gll, Gns, Gsa, Gst, Gsv, GsvSats, Hdt, ModeIndicators, Pashr, Rmc, SatIds, SatInView, Ths,
    Vtg, Zda,
};
pub use time::{NmeaDate, UtcTime};

use sentences::Reader;
use serde::{Serialize, Serializer};

/// The raw comma-separated fields of a sentence (after the address), borrowed.
/// Serialises as an array of strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fields<'a> {
    payload: &'a str,
}

impl<'a> Fields<'a> {
    /// Wraps a payload (the text between the address's comma and the `*`).
    pub fn new(payload: &'a str) -> Self {
        Fields { payload }
    }
    /// The whole payload text.
    pub fn as_str(&self) -> &'a str {
        self.payload
    }
    /// The fields in order (one empty field for an empty payload).
    pub fn iter(&self) -> impl Iterator<Item = &'a str> + 'a {
        self.payload.split(',')
    }
}

impl Serialize for Fields<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

/// The decoded body of one sentence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Body<'a> {
    /// GGA fix data.
    Gga(Gga),
    /// RMC recommended minimum data.
    Rmc(Rmc),
    /// GNS fix data.
    Gns(Gns),
    /// GLL position.
    Gll(Gll),
    /// ZDA time and date.
    Zda(Zda),
    /// GST error statistics.
    Gst(Gst),
    /// GSA DOP and active satellites.
    Gsa(Gsa),
    /// GSV satellites in view.
    Gsv(Gsv),
    /// VTG course and speed.
    Vtg(Vtg),
    /// HDT true heading.
    Hdt(Hdt),
    /// THS true heading and status.
    Ths(Ths),
    /// PASHR attitude.
    Pashr(Pashr),
    /// A valid sentence of a type not interpreted here.
    Unknown {
        /// Its raw fields.
        fields: Fields<'a>,
    },
}

impl Body<'_> {
    /// The sentence formatter this body encodes as (`"GGA"`, …; `"R"` for PASHR, whose address
    /// is `P` + `ASH` + `R`); `None` for unknown bodies.
    pub fn sentence_type(&self) -> Option<&'static str> {
        Some(match self {
            Body::Gga(_) => "GGA",
            Body::Rmc(_) => "RMC",
            Body::Gns(_) => "GNS",
            Body::Gll(_) => "GLL",
            Body::Zda(_) => "ZDA",
            Body::Gst(_) => "GST",
            Body::Gsa(_) => "GSA",
            Body::Gsv(_) => "GSV",
            Body::Vtg(_) => "VTG",
            Body::Hdt(_) => "HDT",
            Body::Ths(_) => "THS",
            Body::Pashr(_) => "R",
            Body::Unknown { .. } => return None,
        })
    }

    /// The UTC time of day the body carries, if any.
    pub fn utc_time(&self) -> Option<UtcTime> {
        match self {
            Body::Gga(b) => b.utc_time,
            Body::Rmc(b) => b.utc_time,
            Body::Gns(b) => b.utc_time,
            Body::Gll(b) => b.utc_time,
            Body::Zda(b) => b.utc_time,
            Body::Gst(b) => b.utc_time,
            Body::Pashr(b) => b.utc_time,
            _ => None,
        }
    }
}

/// One decoded sentence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Message<'a> {
    /// Talker ID: two letters (`GP`, `GN`, `GL`, `GA`, `GB`, `BD`, `QZ`, `GI`, `IN`, `HE`, `AP`,
    /// …) or, for proprietary sentences, `P` + the three-letter manufacturer (`PASH`, `PGLO`).
    pub talker: &'a str,
    /// Sentence formatter (`GGA`, …; the rest of the address for proprietary sentences, e.g.
    /// `R` for `$PASHR`, `001` for `$PMTK001`).
    #[serde(rename = "type")]
    pub sentence_type: &'a str,
    /// The body's UTC time of day as integer nanoseconds since midnight (for clock models).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub utc_tod_ns: Option<i64>,
    /// The decoded fields.
    #[serde(flatten)]
    pub body: Body<'a>,
}

impl<'a> Message<'a> {
    /// A message for encoding: `talker` (`"GN"`; `"PASH"` for PASHR) and a typed body; the
    /// sentence type and `utc_tod_ns` follow from the body. Unknown bodies get an empty type.
    pub fn new(talker: &'a str, body: Body<'a>) -> Self {
        Message {
            talker,
            sentence_type: body.sentence_type().unwrap_or(""),
            utc_tod_ns: body.utc_time().map(|t| t.tod_ns()),
            body,
        }
    }

    /// Whether this is a proprietary (`$P…`) sentence.
    pub fn is_proprietary(&self) -> bool {
        self.talker.starts_with('P')
    }

    /// Places any two-digit year in the century nearest `reference_year` (see
    /// [`NmeaDate::resolve_century`]); dates that cannot be placed are left as given.
    pub fn resolve_century(&mut self, reference_year: u16) {
        if let Body::Rmc(r) = &mut self.body
            && let Some(d) = r.date
        {
            r.date = Some(d.resolve_century(reference_year).unwrap_or(d));
        }
    }
}

/// Splits an address field into talker and type: `P` + 3 letters for proprietary sentences,
/// else the first two characters.
fn split_address(addr: &str) -> Result<(&str, &str), DecodeError> {
    let b = addr.as_bytes();
    let ok = (3..=15).contains(&b.len()) && b.iter().all(u8::is_ascii_alphanumeric);
    if !ok {
        return Err(DecodeError { field: 0, kind: DecodeErrorKind::BadAddress });
    }
    let cut = if b[0] == b'P' && b.len() >= 4 { 4 } else { 2 };
    Ok((&addr[..cut], &addr[cut..]))
}

/// Decodes the body of a framed, checksum-checked sentence: `content` is the text between the
/// start character and the `*` (e.g. `GNGGA,132819.60,…`).
#[inline]
pub fn decode_content(content: &str) -> Result<Message<'_>, DecodeError> {
    let (addr, payload) = match content.find(',') {
        Some(i) => (&content[..i], &content[i + 1..]),
        None => (content, ""),
    };
    let (talker, sentence_type) = split_address(addr)?;
    let p = payload.as_bytes();
    let mut r = Reader::new(p);
    let body = if talker.len() == 2 {
        match sentence_type.as_bytes() {
            b"GGA" => Body::Gga(Gga::decode(&mut r)?),
            b"RMC" => Body::Rmc(Rmc::decode(&mut r)?),
            b"GNS" => Body::Gns(Gns::decode(&mut r)?),
            b"GLL" => Body::Gll(Gll::decode(&mut r)?),
            b"ZDA" => Body::Zda(Zda::decode(&mut r)?),
            b"GST" => Body::Gst(Gst::decode(&mut r)?),
            b"GSA" => Body::Gsa(Gsa::decode(&mut r, sentences::n_fields(p))?),
            b"GSV" => Body::Gsv(Gsv::decode(&mut r)?),
            b"VTG" => Body::Vtg(Vtg::decode(&mut r)?),
            b"HDT" => Body::Hdt(Hdt::decode(&mut r)?),
            b"THS" => Body::Ths(Ths::decode(&mut r)?),
            _ => Body::Unknown { fields: Fields::new(payload) },
        }
    } else if talker == "PASH" && sentence_type == "R" && Pashr::is_attitude(p) {
        Body::Pashr(Pashr::decode(&mut r)?)
    } else {
        Body::Unknown { fields: Fields::new(payload) }
    };
    Ok(Message { talker, sentence_type, utc_tod_ns: body.utc_time().map(|t| t.tod_ns()), body })
}

/// Checks and decodes one complete sentence line (`$…*hh`, trailing CR/LF allowed). For streams
/// use [`Framer`]; this is for single lines (tests, command replies).
pub fn parse_sentence(line: &str) -> Result<Message<'_>, DecodeError> {
    let line = line.trim_end_matches(['\r', '\n']);
    let not = DecodeError { field: 0, kind: DecodeErrorKind::NotASentence };
    let b = line.as_bytes();
    if b.len() < 4 || !matches!(b[0], b'$' | b'!') || b[b.len() - 3] != b'*' {
        return Err(not);
    }
    let content = &line[1..line.len() - 3];
    let given = fields::hex_val(b[b.len() - 2])
        .zip(fields::hex_val(b[b.len() - 1]))
        .map(|(h, l)| h << 4 | l)
        .ok_or(not)?;
    if fields::xor_checksum(content.as_bytes()) != given {
        return Err(DecodeError { field: 0, kind: DecodeErrorKind::Checksum });
    }
    decode_content(content)
}

#[cfg(test)]
mod tests;

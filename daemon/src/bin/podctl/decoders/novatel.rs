//! `podctl decode` for NovAtel streams: binary frames, ASCII logs, command replies, and NMEA
//! sentences found between them (handed to the NMEA decoder).

use std::io::{self, Write};

use protocols::novatel::framer::{AsciiKind, AsciiLogRef, EventRef, Framer};
use protocols::novatel::header::HeaderKind;
use protocols::novatel::messages::{Message, id_for_name};

use super::json::Line;
use super::nmea::NmeaDecoder;
use super::summary::Summary;

/// Decodes a NovAtel port stream into JSON lines.
#[derive(Debug, Default)]
pub(crate) struct NovatelDecoder {
    framer: Framer,
    nmea: NmeaDecoder,
    line: Line,
}

impl NovatelDecoder {
    /// A decoder with an empty framer; `reference_year` as for [`NmeaDecoder::new`].
    pub(crate) fn new(reference_year: u16) -> Self {
        Self { nmea: NmeaDecoder::new(reference_year), ..Self::default() }
    }

    /// Feed a chunk; write one JSON line per message found.
    pub(crate) fn feed(
        &mut self,
        chunk: &[u8],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        self.framer.feed(chunk);
        self.drain(out, sum)
    }

    /// End of input: flush what is left and fill the summary's counters.
    pub(crate) fn finish(&mut self, out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        self.framer.finish();
        self.drain(out, sum)?;
        self.nmea.finish(out, sum)?;
        let st = self.framer.stats();
        sum.crc_errors += st.crc_failures + st.ascii_logs_bad_crc;
        sum.bytes_skipped += st.bytes_skipped;
        sum.truncated += st.truncated;
        Ok(())
    }

    /// The counters so far while the stream goes on: `sum` plus the framers' CRC failures and
    /// skipped bytes, which [`Self::finish`] folds in only at the end (`podctl sniff`'s rates).
    pub(crate) fn live_summary(&self, sum: &Summary) -> Summary {
        let mut s = self.nmea.live_summary(sum);
        let st = self.framer.stats();
        s.crc_errors += st.crc_failures + st.ascii_logs_bad_crc;
        s.bytes_skipped += st.bytes_skipped;
        s
    }

    fn drain(&mut self, out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        loop {
            let Some(ev) = self.framer.poll_ref() else { return Ok(()) };
            match ev {
                EventRef::Frame(f) => {
                    let h = *f.header();
                    sum.frames += 1;
                    let l = self.line.begin();
                    l.str("proto", "novatel");
                    match Message::decode(&h, f.body()) {
                        Ok(m) => {
                            let name = m.name();
                            sum.count("novatel", name);
                            l.str("msg", name).int("id", h.message_id.into());
                            header_fields(l, &h);
                            if let Message::Unknown { .. } = m {
                                sum.unknown += 1;
                                l.bool("decoded", false).int("body_len", f.body().len() as i64);
                            } else {
                                l.flatten(&m, "body_");
                            }
                        }
                        Err(e) => {
                            sum.decode_errors += 1;
                            let name = protocols::novatel::messages::name_for_id(h.message_id)
                                .unwrap_or("UNKNOWN");
                            sum.count("novatel", name);
                            l.str("msg", name).int("id", h.message_id.into());
                            header_fields(l, &h);
                            l.str("error", &e.to_string());
                        }
                    }
                    out.write_all(l.end())?;
                }
                EventRef::AsciiLog(a) => {
                    if a.crc_ok {
                        sum.frames += 1;
                        write_ascii_log(&mut self.line, &a, out, sum)?;
                    }
                }
                EventRef::TextLine(t) => {
                    if matches!(t.first(), Some(b'$' | b'!')) {
                        self.nmea.feed_line(t, out, sum)?;
                    } else {
                        sum.text_lines += 1;
                        let l = self.line.begin();
                        l.str("proto", "text").str("text", &String::from_utf8_lossy(t));
                        out.write_all(l.end())?;
                    }
                }
                EventRef::CrcMismatch { .. } | EventRef::Skipped { .. } => {}
            }
        }
    }
}

fn header_fields(l: &mut Line, h: &protocols::novatel::header::Header) {
    l.str("header", if h.kind == HeaderKind::Long { "long" } else { "short" });
    l.int("week", h.week.into()).int("tow_ms", h.ms.into()).int("gps_ns", h.gps_time_ns());
    if h.kind == HeaderKind::Long {
        let ts = protocols::novatel::enums::TimeStatus::name_of(h.time_status);
        match ts {
            Some(n) => l.str("time_status", n),
            None => l.int("time_status", h.time_status.into()),
        };
        l.int("sequence", h.sequence.into()).bool("response", h.is_response());
    }
}

/// An ASCII log `#NAMEA,port,seq,idle,time_status,week,seconds,rxstatus,reserved,swver;fields*crc`:
/// header fields parsed, body fields passed through as strings.
fn write_ascii_log(
    line: &mut Line,
    a: &AsciiLogRef<'_>,
    out: &mut impl Write,
    sum: &mut Summary,
) -> io::Result<()> {
    let name_full = String::from_utf8_lossy(a.name()).into_owned();
    let content = String::from_utf8_lossy(a.content()).into_owned();
    let (head, body) = content.split_once(';').unwrap_or((content.as_str(), ""));
    let hf: Vec<&str> = head.split(',').collect();
    // Strip the format suffix: A (ASCII) for long logs; short ASCII logs end in "A" too ("INSPVASA").
    let name = name_full.strip_suffix('A').unwrap_or(&name_full);
    sum.count("novatel", name);
    let l = line.begin();
    l.str("proto", "novatel").str("msg", name).str("format", "ascii");
    if let Some(id) = id_for_name(name) {
        l.int("id", id.into());
    }
    // Long ASCII header: name,port,seq,idle,time status,week,seconds,... ; short: name,week,seconds.
    let long = a.kind == AsciiKind::Long;
    let (week, secs) = if long { (hf.get(5), hf.get(6)) } else { (hf.get(1), hf.get(2)) };
    if let (Some(w), Some(s)) = (week.and_then(|w| w.parse::<u32>().ok()), secs) {
        l.int("week", w.into());
        if let Some(ms) = parse_seconds_to_ms(s) {
            l.int("tow_ms", ms as i64);
        }
    }
    if long && hf.len() > 4 {
        l.str("time_status", hf[4]);
    }
    let fields: Vec<&str> = if body.is_empty() { Vec::new() } else { body.split(',').collect() };
    l.value("fields", &fields);
    out.write_all(l.end())
}

/// "329760.000" → 329760000 ms, exactly (no floating point).
fn parse_seconds_to_ms(s: &str) -> Option<u64> {
    let (whole, frac) = s.split_once('.').unwrap_or((s, ""));
    let w: u64 = whole.parse().ok()?;
    let mut ms = 0u64;
    for (i, c) in frac.bytes().take(3).enumerate() {
        if !c.is_ascii_digit() {
            return None;
        }
        ms += u64::from(c - b'0') * [100, 10, 1][i];
    }
    Some(w * 1000 + ms)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_to_ms() {
        assert_eq!(parse_seconds_to_ms("329760.000"), Some(329_760_000));
        assert_eq!(parse_seconds_to_ms("1.5"), Some(1500));
        assert_eq!(parse_seconds_to_ms("12"), Some(12_000));
        assert_eq!(parse_seconds_to_ms("x"), None);
    }
}

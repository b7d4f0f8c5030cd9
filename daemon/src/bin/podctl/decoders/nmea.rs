//! `podctl decode` for NMEA 0183 streams (and the NMEA lines inside NovAtel streams).

use std::io::{self, Write};

use protocols::nmea::{Body, Event, Framer, Rejection};

use super::json::Line;
use super::summary::Summary;

/// Decodes NMEA sentences into JSON lines.
#[derive(Debug, Default)]
pub(crate) struct NmeaDecoder {
    framer: Framer,
    line: Line,
    counted_skips: u64,
    key: String,
    reference_year: u16,
}

impl NmeaDecoder {
    /// A decoder with an empty framer. Two-digit RMC years are placed in the century nearest
    /// `reference_year` (0: left as sent).
    pub(crate) fn new(reference_year: u16) -> Self {
        Self { reference_year, ..Self::default() }
    }

    /// Feed a chunk of raw bytes.
    pub(crate) fn feed(
        &mut self,
        chunk: &[u8],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        self.framer.feed(chunk);
        self.drain(out, sum)
    }

    /// Feed one line that another framer already separated (no terminator).
    pub(crate) fn feed_line(
        &mut self,
        line: &[u8],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        self.framer.feed(line);
        self.framer.feed(b"\r\n");
        self.drain(out, sum)
    }

    /// End of input: fold the framer's counters into the summary.
    pub(crate) fn finish(&mut self, out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        // A final sentence without terminator is incomplete by definition; terminate it so the
        // framer judges it (checksum) rather than silently dropping it.
        if self.framer.buffered_len() > 0 {
            self.framer.feed(b"\r\n");
            self.drain(out, sum)?;
        }
        let skipped = self.framer.stats().bytes_skipped;
        sum.bytes_skipped += skipped - self.counted_skips;
        self.counted_skips = skipped;
        Ok(())
    }

    /// The counters so far while the stream goes on: `sum` plus the skipped bytes not yet folded
    /// in by [`Self::finish`].
    pub(crate) fn live_summary(&self, sum: &Summary) -> Summary {
        let mut s = sum.clone();
        s.bytes_skipped += self.framer.stats().bytes_skipped - self.counted_skips;
        s
    }

    fn drain(&mut self, out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        while let Some(ev) = self.framer.poll() {
            match ev {
                Event::Sentence { mut message, .. } => {
                    if self.reference_year != 0 {
                        message.resolve_century(self.reference_year);
                    }
                    sum.frames += 1;
                    let l = self.line.begin();
                    l.str("proto", "nmea")
                        .str("talker", message.talker)
                        .str("type", message.sentence_type);
                    if message.is_proprietary() {
                        self.key.clear();
                        self.key.push_str(message.talker);
                        self.key.push_str(message.sentence_type);
                        sum.count("nmea", &self.key);
                    } else {
                        sum.count("nmea", message.sentence_type);
                    }
                    if let Body::Unknown { .. } = message.body {
                        sum.unknown += 1;
                    }
                    if let Some(t) = message.utc_tod_ns {
                        l.int("utc_tod_ns", t);
                    }
                    l.flatten(&message.body, "body_");
                    out.write_all(l.end())?;
                }
                Event::Invalid { raw, error } => {
                    sum.frames += 1;
                    sum.decode_errors += 1;
                    let l = self.line.begin();
                    l.str("proto", "nmea").str("raw", raw).str("error", &error.to_string());
                    out.write_all(l.end())?;
                }
                Event::Rejected { reason, .. } => match reason {
                    Rejection::ChecksumMismatch { .. } => sum.crc_errors += 1,
                    _ => sum.nmea_rejected += 1,
                },
            }
        }
        Ok(())
    }
}

//! `podctl decode` for can-utils candump logs: every frame with its meaning on the pod's bus
//! (encoder positions, trigger-board reports, CANopen NMT/SYNC/EMCY/heartbeat …).

use std::io::{self, Write};

use protocols::can::CanFrame;
use protocols::candump::parse_line;
use protocols::canopen::profile::{GimbalCanProfile, PodCanMessage};

use super::json::Line;
use super::summary::Summary;

/// Longest line kept while waiting for its end (a candump line is < 100 bytes).
const MAX_LINE: usize = 4096;

/// Whether the first lines of `head` are candump frames.
pub(crate) fn looks_like_candump(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(head);
    let mut seen = 0;
    for l in text.lines().take(20) {
        match parse_line(l) {
            Ok(None) => continue,
            Ok(Some(_)) => seen += 1,
            Err(_) => return false,
        }
        if seen >= 2 {
            return true;
        }
    }
    seen >= 1
}

/// Decodes a candump log into JSON lines.
#[derive(Debug, Default)]
pub(crate) struct CandumpDecoder {
    partial: Vec<u8>,
    profile: GimbalCanProfile,
    line: Line,
}

impl CandumpDecoder {
    /// Feed a chunk.
    pub(crate) fn feed(
        &mut self,
        chunk: &[u8],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        let mut rest = chunk;
        while let Some(i) = memchr::memchr(b'\n', rest) {
            let (l, r) = rest.split_at(i);
            rest = &r[1..];
            if self.partial.is_empty() {
                self.line_bytes(l, out, sum)?;
            } else {
                self.partial.extend_from_slice(l);
                let p = std::mem::take(&mut self.partial);
                self.line_bytes(&p, out, sum)?;
            }
        }
        self.partial.extend_from_slice(rest);
        if self.partial.len() > MAX_LINE {
            sum.bad_lines += 1;
            sum.bytes_skipped += self.partial.len() as u64;
            self.partial.clear();
        }
        Ok(())
    }

    /// End of input: decode a last line without newline.
    pub(crate) fn finish(&mut self, out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        if !self.partial.is_empty() {
            let p = std::mem::take(&mut self.partial);
            self.line_bytes(&p, out, sum)?;
        }
        Ok(())
    }

    fn line_bytes(&mut self, l: &[u8], out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        let Ok(text) = std::str::from_utf8(l) else {
            sum.bad_lines += 1;
            sum.bytes_skipped += l.len() as u64 + 1;
            return Ok(());
        };
        let rec = match parse_line(text) {
            Ok(None) => return Ok(()),
            Ok(Some(r)) => r,
            Err(_) => {
                sum.bad_lines += 1;
                sum.bytes_skipped += l.len() as u64 + 1;
                return Ok(());
            }
        };
        self.frame(&rec.frame, rec.iface, rec.time_ns, out, sum)
    }

    /// Decode one frame received on `iface` (at `time_ns`, if known), as a candump line of it
    /// would be: the same JSON line and the same counts (`podctl sniff` on a live bus).
    pub(crate) fn frame(
        &mut self,
        f: &CanFrame,
        iface: &str,
        time_ns: Option<i64>,
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        sum.frames += 1;
        let f = *f;
        let meaning = self.profile.decode(&f);
        sum.count("can", meaning.kind());
        if matches!(meaning, PodCanMessage::Undecoded { .. }) {
            sum.unknown += 1;
        }
        let mut hex = String::with_capacity(16);
        for b in f.data() {
            hex.push_str(&format!("{b:02X}"));
        }
        let l = self.line.begin();
        l.str("proto", "can").str("iface", iface).int("id", f.id().into()).str("data", &hex);
        if f.is_extended() {
            l.bool("extended", true);
        }
        if f.is_remote() {
            l.bool("remote", true);
        }
        if f.is_error() {
            l.bool("error_frame", true);
        }
        if let Some(t) = time_ns {
            l.int("t_ns", t).value("t_s", &(t as f64 * 1e-9));
        }
        // A field of the meaning named like one of the frame's keys: dropped when it repeats
        // it (an undecoded frame's id and data), else kept under `KIND_name` (an EMCY's
        // manufacturer bytes: `emcy_data`).
        l.flatten(&meaning, &format!("{}_", meaning.kind()));
        out.write_all(l.end())
    }
}

//! `podctl decode`: every message of a capture as one JSON object per line, then a summary —
//! what `gpsdecode` is to gpsd, for all of the pod's protocols.
//!
//! Formats: `novatel` (binary frames, ASCII logs, replies; NMEA sentences between them are
//! decoded too), `nmea` (sentences; binary junk skipped), `candump` (can-utils logs), `klv` (MISB
//! KLV packets back to back) and `ts` (MPEG-TS with KLV streams, see [`klv`]), `visca` (Sony
//! VISCA camera packets, both directions; never auto-detected), and `auto`, which looks at the
//! first bytes: a KLV key (`06 0E 2B 34`) at the start → `klv`; TS sync bytes at 0, 188 and 376
//! → `ts`; candump lines → `candump`; a NovAtel sync or ASCII log → `novatel`; otherwise `nmea`.
//! Corrupt input is counted in the summary and never fatal.
//!
//! Output keys are fixed (see the README): every object has `proto` (`novatel`, `nmea`, `can`,
//! `klv`, `visca`, `text`, `summary`); the protocol-specific keys come from the codecs'
//! serialized types.

pub(crate) mod candump;
pub(crate) mod json;
pub(crate) mod klv;
pub(crate) mod nmea;
pub(crate) mod novatel;
pub(crate) mod summary;
pub(crate) mod visca;

use std::io::{self, Read, Write};

use summary::Summary;

/// Input format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Format {
    /// Detect from the first bytes.
    Auto,
    /// NovAtel OEM binary/ASCII port stream.
    Novatel,
    /// NMEA 0183 sentences.
    Nmea,
    /// can-utils candump log.
    Candump,
    /// MISB KLV packets back to back (`.klv`).
    Klv,
    /// MPEG-TS with KLV metadata streams (`.ts`).
    Ts,
    /// Sony VISCA (zoom camera block), both directions.
    Visca,
}

/// How many leading bytes auto-detection looks at.
pub(crate) const SNIFF_LEN: usize = 64 * 1024;

/// Pick a format from the first bytes of the input.
pub(crate) fn detect(head: &[u8]) -> Format {
    if head.starts_with(&[0x06, 0x0E, 0x2B, 0x34]) {
        return Format::Klv;
    }
    if head.len() > 2 * klv::TS_PACKET && (0..3).all(|i| head[i * klv::TS_PACKET] == 0x47) {
        return Format::Ts;
    }
    if candump::looks_like_candump(head) {
        return Format::Candump;
    }
    let novatel_sync =
        head.windows(3).any(|w| w[0] == 0xAA && w[1] == 0x44 && (w[2] == 0x12 || w[2] == 0x13));
    let ascii_log = head.split(|&b| b == b'\n').any(|l| {
        let l = l.strip_suffix(b"\r").unwrap_or(l);
        // `#NAMEA,…*xxxxxxxx` (possibly after a `[COM1]` prompt), or a `<` reply / abbreviated log.
        let crc_tail = l.len() > 9
            && l[l.len() - 9] == b'*'
            && l[l.len() - 8..].iter().all(u8::is_ascii_hexdigit);
        let has_sync = l.iter().any(|&b| b == b'#' || b == b'%');
        (crc_tail && has_sync)
            || l.starts_with(b"<OK")
            || l.starts_with(b"<ERROR")
            || l.starts_with(b"[COM")
            || (l.len() > 2 && l[0] == b'<' && l[1].is_ascii_uppercase())
    });
    if novatel_sync || ascii_log { Format::Novatel } else { Format::Nmea }
}

/// The format's name as the summary reports it.
pub(crate) fn format_name(f: Format) -> &'static str {
    match f {
        Format::Auto => "auto",
        Format::Novatel => "novatel",
        Format::Nmea => "nmea",
        Format::Candump => "candump",
        Format::Klv => "klv",
        Format::Ts => "ts",
        Format::Visca => "visca",
    }
}

/// Decode all of `input` in `format`, writing JSON lines to `out`; returns the summary (also
/// written as the last line). Two-digit NMEA years go to the century nearest `reference_year`
/// (0 leaves them as sent).
pub(crate) fn decode_stream(
    format: Format,
    reference_year: u16,
    mut input: impl Read,
    out: &mut impl Write,
) -> io::Result<Summary> {
    let mut buf = vec![0u8; 256 * 1024];
    // Read the sniff window first (needed by auto; harmless otherwise).
    let mut head_len = 0;
    while head_len < SNIFF_LEN {
        let n = input.read(&mut buf[head_len..SNIFF_LEN])?;
        if n == 0 {
            break;
        }
        head_len += n;
    }
    let format = if format == Format::Auto { detect(&buf[..head_len]) } else { format };
    let mut sum = Summary::new(format_name(format));
    sum.bytes = head_len as u64;
    enum D {
        Nov(Box<novatel::NovatelDecoder>),
        Nmea(Box<nmea::NmeaDecoder>),
        Can(Box<candump::CandumpDecoder>),
        Klv(Box<klv::KlvDecoder>),
        Ts(Box<klv::TsDecoder>),
        Visca(Box<visca::ViscaDecoder>),
    }
    let mut d = match format {
        Format::Novatel | Format::Auto => {
            D::Nov(Box::new(novatel::NovatelDecoder::new(reference_year)))
        }
        Format::Nmea => D::Nmea(Box::new(nmea::NmeaDecoder::new(reference_year))),
        Format::Candump => D::Can(Box::default()),
        Format::Klv => D::Klv(Box::default()),
        Format::Ts => D::Ts(Box::default()),
        Format::Visca => D::Visca(Box::default()),
    };
    let mut feed = |d: &mut D, chunk: &[u8], sum: &mut Summary| match d {
        D::Nov(x) => x.feed(chunk, out, sum),
        D::Nmea(x) => x.feed(chunk, out, sum),
        D::Can(x) => x.feed(chunk, out, sum),
        D::Klv(x) => x.feed(chunk, out, sum),
        D::Ts(x) => x.feed(chunk, out, sum),
        D::Visca(x) => x.feed(chunk, out, sum),
    };
    feed(&mut d, &buf[..head_len], &mut sum)?;
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        sum.bytes += n as u64;
        feed(&mut d, &buf[..n], &mut sum)?;
    }
    match &mut d {
        D::Nov(x) => x.finish(out, &mut sum)?,
        D::Nmea(x) => x.finish(out, &mut sum)?,
        D::Can(x) => x.finish(out, &mut sum)?,
        D::Klv(x) => x.finish(out, &mut sum)?,
        D::Ts(x) => x.finish(out, &mut sum)?,
        D::Visca(x) => x.finish(out, &mut sum)?,
    }
    serde_json::to_writer(&mut *out, &sum)?;
    out.write_all(b"\n")?;
    out.flush()?;
    Ok(sum)
}

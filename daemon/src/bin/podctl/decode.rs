//! `podctl decode`: a capture file (or stdin) → one JSON object per message, then a summary.
//!
//! Input in which no format finds a single message (an OEM3 binary log, garbage, an empty file)
//! still gets its summary line, and then a warning on stderr naming the formats tried and a
//! non-zero exit: silence and exit 0 would read as "decoded, nothing to report".

use std::fs::File;
use std::io::{self, BufWriter, Read};
use std::path::Path;

use crate::decoders::{Format, decode_stream, format_name};
use anyhow::Context;
use podd::stdio;

/// This year by the host clock (the reference for two-digit NMEA years).
fn current_year() -> u16 {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    protocols::time::civil_from_days(secs.div_euclid(86_400)).0 as u16
}

/// The formats a decode in `asked` format tried, for the "nothing found" message.
fn tried(asked: Format, used: &str) -> String {
    match asked {
        Format::Auto => format!(
            "auto-detection looked for candump lines and NovAtel OEM4-7 binary sync/ASCII logs in \
             the first {} KiB and decoded as {used} (NMEA 0183 sentences are decoded in the \
             novatel and nmea formats)",
            crate::decoders::SNIFF_LEN / 1024
        ),
        f => format!("format {} (as asked)", format_name(f)),
    }
}

/// Decode `file` (`-` = stdin) in `format` to stdout.
pub(crate) fn run(format: Format, file: &Path) -> anyhow::Result<()> {
    let input: Box<dyn Read> = if file.as_os_str() == "-" {
        Box::new(io::stdin().lock())
    } else {
        Box::new(File::open(file).with_context(|| format!("cannot open {}", file.display()))?)
    };
    let mut out = BufWriter::with_capacity(1 << 20, stdio::stdout());
    let sum = decode_stream(format, current_year(), input, &mut out)
        .with_context(|| format!("decoding {}", file.display()))?;
    if sum.frames == 0 {
        anyhow::bail!(
            "{}: no message found in {} bytes ({} bytes skipped, {} CRC errors); tried {}",
            file.display(),
            sum.bytes,
            sum.bytes_skipped,
            sum.crc_errors,
            tried(format, sum.format)
        );
    }
    Ok(())
}

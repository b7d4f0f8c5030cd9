//! `podctl decode`: a capture file (or stdin) → one JSON object per message, then a summary.

use std::fs::File;
use std::io::{self, BufWriter, Read};
use std::path::Path;

use anyhow::Context;
use podd::decode::{Format, decode_stream};

/// This year by the host clock (the reference for two-digit NMEA years).
fn current_year() -> u16 {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    podd_core::clock::gps_time::civil_from_days(secs.div_euclid(86_400)).0 as u16
}

/// Decode `file` (`-` = stdin) in `format` to stdout.
pub fn run(format: Format, file: &Path) -> anyhow::Result<()> {
    let input: Box<dyn Read> = if file.as_os_str() == "-" {
        Box::new(io::stdin().lock())
    } else {
        Box::new(File::open(file).with_context(|| format!("cannot open {}", file.display()))?)
    };
    let stdout = io::stdout().lock();
    let mut out = BufWriter::with_capacity(1 << 20, stdout);
    match decode_stream(format, current_year(), input, &mut out) {
        Ok(_) => Ok(()),
        // A closed pipe (`podctl decode f | head`) is not an error.
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(e).with_context(|| format!("reading {}", file.display())),
    }
}

//! Standard output and error for the binaries (`podd`, `podctl`), without panics on a closed
//! pipe.
//!
//! `println!` panics when the reader of standard output went away (`podctl decode f | head`:
//! EPIPE, Rust ignores SIGPIPE), and `eprintln!` likewise on a closed standard error. Every
//! write of the binaries to standard output goes through [`stdout`] (or the [`outln!`] and
//! [`out!`] macros), whose error on a closed pipe is tagged [`StdoutClosed`]; `main` turns an
//! error so tagged into a quiet exit with [`EXIT_STDOUT_CLOSED`] (141 = 128 + SIGPIPE, the
//! status a shell reports for a program a closed pipe ended, so `set -o pipefail` scripts see
//! what they see of `cat`). Any other write error (a full disk) stays an error. Diagnostics go
//! through [`errln!`], which drops what a closed standard error cannot take.
//!
//! Only standard output is tagged: a broken pipe on a socket (the daemon went away) is a real
//! error and is reported as one.

use std::io::{self, Write};

/// Exit status when standard output was closed by its reader: 128 + SIGPIPE (13).
pub const EXIT_STDOUT_CLOSED: u8 = 141;

/// The reader of standard output went away (EPIPE on a write to it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("standard output closed by its reader")]
pub struct StdoutClosed;

/// Standard output, locked; a write refused with EPIPE fails with an [`io::Error`] of kind
/// `BrokenPipe` wrapping [`StdoutClosed`] (see [`is_stdout_closed`]).
#[derive(Debug)]
pub struct Stdout {
    inner: io::StdoutLock<'static>,
}

/// Standard output (locked for the life of the value; `std`'s line buffering applies).
pub fn stdout() -> Stdout {
    Stdout { inner: io::stdout().lock() }
}

fn tag(e: io::Error) -> io::Error {
    if e.kind() == io::ErrorKind::BrokenPipe {
        io::Error::new(io::ErrorKind::BrokenPipe, StdoutClosed)
    } else {
        e
    }
}

impl Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner.write(buf).map_err(tag)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.inner.write_all(buf).map_err(tag)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush().map_err(tag)
    }
}

/// Writes `bytes` to standard output and flushes.
pub fn write_out(bytes: &[u8]) -> io::Result<()> {
    let mut o = stdout();
    o.write_all(bytes)?;
    o.flush()
}

/// Whether `e` (one link of an error chain) is a write to a closed standard output.
pub fn is_stdout_closed(e: &(dyn std::error::Error + 'static)) -> bool {
    e.is::<StdoutClosed>()
        || e.downcast_ref::<io::Error>()
            .and_then(|io| io.get_ref())
            .is_some_and(|inner| inner.is::<StdoutClosed>())
}

/// Writes a diagnostic line to standard error; a closed standard error drops it (never panics).
pub fn write_err(text: &str) {
    let mut e = io::stderr().lock();
    let _ = e.write_all(text.as_bytes());
    let _ = e.write_all(b"\n");
}

/// `println!` to standard output through [`stdout`]: evaluates to `std::io::Result<()>`
/// (use `?`).
#[macro_export]
macro_rules! outln {
    () => {
        $crate::stdio::write_out(b"\n")
    };
    ($($arg:tt)*) => {
        $crate::stdio::write_out(format!("{}\n", format_args!($($arg)*)).as_bytes())
    };
}

/// `print!` to standard output through [`stdout`]: evaluates to `std::io::Result<()>`.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::stdio::write_out(format!($($arg)*).as_bytes())
    };
}

/// `eprintln!` that never panics (a closed standard error drops the line).
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::stdio::write_err(&format!($($arg)*))
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_tagged_broken_pipe_counts_as_stdout_closed() {
        let tagged = tag(io::Error::from(io::ErrorKind::BrokenPipe));
        assert!(is_stdout_closed(&tagged));
        assert!(is_stdout_closed(&StdoutClosed));
        // A socket's EPIPE, or another error on stdout, is not.
        assert!(!is_stdout_closed(&io::Error::from(io::ErrorKind::BrokenPipe)));
        assert!(!is_stdout_closed(&tag(io::Error::from(io::ErrorKind::StorageFull))));
    }
}

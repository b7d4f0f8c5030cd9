//! Logging setup: tracing to journald when its socket exists, else to stderr.

use tracing_subscriber::EnvFilter;
use tracing_subscriber::prelude::*;

/// Where log events go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogSink {
    /// The systemd journal (native protocol, structured fields).
    Journald,
    /// Formatted lines on stderr.
    Stderr,
}

/// Installs the global subscriber: journald if `/run/systemd/journal/socket` answers, else
/// stderr. The level filter comes from `RUST_LOG` (default `info`). `PODD_LOG=stderr` forces
/// stderr (tests that read the daemon's log). Call once, early.
pub fn init() -> LogSink {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let journal = if std::env::var_os("PODD_LOG").is_some_and(|v| v == "stderr") {
        Err(std::io::Error::other("stderr forced"))
    } else {
        tracing_journald::layer()
    };
    match journal {
        Ok(journal) => {
            let _ = tracing_subscriber::registry().with(filter).with(journal).try_init();
            LogSink::Journald
        }
        Err(_) => {
            let fmt = tracing_subscriber::fmt::layer().with_writer(std::io::stderr);
            let _ = tracing_subscriber::registry().with(filter).with(fmt).try_init();
            LogSink::Stderr
        }
    }
}

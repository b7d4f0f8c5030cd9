//! Logging setup: tracing to journald when standard error is the journal, else formatted lines
//! on standard error (coloured only on a terminal).
//!
//! systemd documents (systemd.exec(5), `$JOURNAL_STREAM`) that a service whose standard error
//! is connected to the journal gets `JOURNAL_STREAM=DEVICE:INODE` (decimal) naming that
//! stream, and that a program should switch to the native journal protocol only when the
//! device and inode of its standard error match — a child whose stderr was redirected (to a
//! file, a pipe, a terminal) inherits the variable but must keep writing to stderr. The
//! journal socket merely existing says nothing about where this process's output goes.

use std::io::IsTerminal;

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

/// Parses `JOURNAL_STREAM`'s `DEVICE:INODE` (decimal, as systemd writes it).
pub fn parse_journal_stream(v: &str) -> Option<(u64, u64)> {
    let (dev, ino) = v.trim().split_once(':')?;
    Some((dev.parse().ok()?, ino.parse().ok()?))
}

/// The device and inode of standard error, if it is open.
pub fn stderr_device_inode() -> Option<(u64, u64)> {
    use std::os::fd::AsFd;
    use std::os::unix::fs::MetadataExt;
    let fd = std::io::stderr().as_fd().try_clone_to_owned().ok()?;
    let m = std::fs::File::from(fd).metadata().ok()?;
    Some((m.dev(), m.ino()))
}

/// The sink for these facts: `PODD_LOG` (`stderr` or `journald` force one), `JOURNAL_STREAM`,
/// and standard error's device and inode. Journald only when `JOURNAL_STREAM` names standard
/// error (or when forced).
pub fn choose_sink(
    podd_log: Option<&str>,
    journal_stream: Option<&str>,
    stderr_id: Option<(u64, u64)>,
) -> LogSink {
    match podd_log {
        Some("stderr") => return LogSink::Stderr,
        Some("journald") => return LogSink::Journald,
        _ => {}
    }
    match (journal_stream.and_then(parse_journal_stream), stderr_id) {
        (Some(j), Some(e)) if j == e => LogSink::Journald,
        _ => LogSink::Stderr,
    }
}

/// Whether stderr lines get ANSI colours: only on a terminal, and not when `NO_COLOR` is set
/// to a non-empty value (<https://no-color.org>).
pub fn use_colour(stderr_is_terminal: bool, no_color: Option<&std::ffi::OsStr>) -> bool {
    stderr_is_terminal && no_color.is_none_or(|v| v.is_empty())
}

/// Installs the global subscriber on the sink [`choose_sink`] picks from the environment
/// (falling back to stderr when the journal socket cannot be opened). The level filter comes
/// from `RUST_LOG` (default `info`). Call once, early.
pub fn init() -> LogSink {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let podd_log = std::env::var("PODD_LOG").ok();
    let journal_stream = std::env::var("JOURNAL_STREAM").ok();
    let sink = choose_sink(podd_log.as_deref(), journal_stream.as_deref(), stderr_device_inode());
    if sink == LogSink::Journald
        && let Ok(journal) = tracing_journald::layer()
    {
        let _ = tracing_subscriber::registry().with(filter).with(journal).try_init();
        return LogSink::Journald;
    }
    let colour =
        use_colour(std::io::stderr().is_terminal(), std::env::var_os("NO_COLOR").as_deref());
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        // Its fallback report of a failed write is an `eprintln!`, which panics on a closed
        // stderr; a log line nobody can read is dropped.
        .log_internal_errors(false);
    let _ = tracing_subscriber::registry().with(filter).with(fmt).try_init();
    LogSink::Stderr
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::OsStr;

    #[test]
    fn journald_only_when_journal_stream_names_stderr() {
        let me = Some((64769, 123_456));
        assert_eq!(choose_sink(None, Some("64769:123456"), me), LogSink::Journald);
        // Inherited from a service whose child redirected stderr, or garbage: stderr.
        assert_eq!(choose_sink(None, Some("64769:999"), me), LogSink::Stderr);
        assert_eq!(choose_sink(None, Some("nonsense"), me), LogSink::Stderr);
        assert_eq!(choose_sink(None, None, me), LogSink::Stderr);
        assert_eq!(choose_sink(None, Some("64769:123456"), None), LogSink::Stderr);
        assert_eq!(choose_sink(Some("stderr"), Some("64769:123456"), me), LogSink::Stderr);
        assert_eq!(choose_sink(Some("journald"), None, me), LogSink::Journald);
        assert_eq!(parse_journal_stream("8:17\n"), Some((8, 17)));
    }

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        assert!(use_colour(true, None));
        assert!(use_colour(true, Some(OsStr::new(""))));
        assert!(!use_colour(true, Some(OsStr::new("1"))));
        assert!(!use_colour(false, None));
    }

    #[test]
    fn stderr_has_a_device_and_inode() {
        // The test harness's stderr is open (a pipe, file or terminal), so it has both.
        assert!(stderr_device_inode().is_some());
    }
}

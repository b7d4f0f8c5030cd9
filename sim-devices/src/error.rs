//! Why an emit, a real-time run, its CAN endpoint or a replay failed ([`SimError`]).
//!
//! Errors podsim only passes on (file IO, the pty links, the encoders, the scenario's TOML, a
//! signal handler) are transparent: their message is the one the user saw before podsim had an
//! error type of its own.

use std::path::PathBuf;

use crate::pty_link::PtyError;
use crate::wire::WireError;

/// Why `podsim emit`, `podsim run` (its generator, real-time bus, CAN sink) or `podsim replay`
/// failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Reading or writing a file, a pty, a socket or the CAN bus failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A pty link could not be opened or replugged.
    #[error(transparent)]
    Pty(#[from] PtyError),
    /// A simulated value could not be encoded on the wire.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The scenario could not be written as TOML (`scenario.toml` of an emit folder).
    #[error(transparent)]
    ScenarioToml(#[from] toml::ser::Error),
    /// The SIGINT/SIGTERM handler of a real-time run could not be installed.
    #[error(transparent)]
    Signal(#[from] nix::errno::Errno),
    /// A frame could not be written as a `candump -l` line.
    #[error("candump line: {0}")]
    CandumpLine(#[source] std::fmt::Error),
    /// A SocketCAN interface did not take a frame.
    #[error("sending {id:03X} on CAN interface {iface}: {source}")]
    Bus {
        /// The frame's CAN identifier.
        id: u32,
        /// The interface.
        iface: String,
        /// The send error.
        source: std::io::Error,
    },
    /// One of a real-time run's threads (generator, CAN bus, VISCA camera) panicked.
    #[error("{0} thread panicked")]
    ThreadPanicked(&'static str),
    /// The detector's UDP destination (`[detector] udp`, `--detector-udp`) does not resolve.
    #[error("detector.udp {addr:?}: {source}")]
    DetectorUdp {
        /// The address as given.
        addr: String,
        /// Why it does not resolve (or resolves to nothing).
        source: std::io::Error,
    },
    /// `can.sync_from_host` without a CAN sink to receive the host's SYNC on.
    #[error("can.sync_from_host needs a CAN transport to receive the host's SYNC on")]
    HostSyncWithoutCan,
    /// A `*.times.csv` to replay lacks a column.
    #[error("{}: no column {column}", .path.display())]
    ReplayColumn {
        /// The times file.
        path: PathBuf,
        /// The missing column.
        column: &'static str,
    },
    /// A row of a `*.times.csv` to replay has a field that is not an integer.
    #[error("{} line {line}: bad field {field}", .path.display())]
    Replay {
        /// The times file.
        path: PathBuf,
        /// The 1-based line number (the header is line 1).
        line: usize,
        /// The 0-based column index of the bad field.
        field: usize,
    },
    /// A replay chunk starts past the end of the byte stream.
    #[error("chunk at {offset} is beyond the stream ({len} bytes)")]
    ChunkBeyondStream {
        /// The chunk's byte offset.
        offset: usize,
        /// The stream's length, bytes.
        len: usize,
    },
}

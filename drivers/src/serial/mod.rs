//! Serial ports and ptys.
//!
//! * [`timing`]: line framing, byte time and start-of-frame arithmetic (sans-IO).
//! * [`read`]: the classification of read results into data / retry / unplug (sans-IO).
//! * [`port`]: the tokio task that opens a port by path (symlinks re-resolved on every reopen),
//!   stamps every read with `CLOCK_MONOTONIC`, writes device commands, and reconnects with
//!   back-off after an unplug, reporting the outage.

pub mod port;
pub mod read;

pub use port::{SerialChunk, SerialConfig, SerialEvent, SerialHandle, SerialWriter, spawn_serial};
pub use protocols::line::{Framing, LineTiming, Parity, byte_time_ns};
pub use read::{DisconnectReason, ReadClassifier, ReadVerdict};

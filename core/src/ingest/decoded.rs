//! What a device stream emits, whatever its dialect: a decoded log with its start-of-frame
//! host time and the fusion inputs derived from it, and the stream's counters. Below the
//! dialect modules and the dialect table ([`super::pos`]), which both use it.

use crate::fusion::engine::Input;

/// A decoded log `L`, with the host time its first byte is estimated to have arrived.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded<L> {
    /// Start-of-frame host time estimate, ns.
    pub start_host_ns: i64,
    /// The decoded log.
    pub log: L,
    /// What podd derived from it for fusion (a POS solution, its σ, a mark event), exactly as
    /// fed to the engine — so consumers (the daemon's TPV/ATT publisher) never decode or
    /// ingest the log a second time. Not part of the recorded payload: replay derives it again.
    pub inputs: Vec<Input>,
}

/// Counters of a POS byte stream, whatever its dialect.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PosStreamStats {
    /// Bytes fed.
    pub bytes_fed: u64,
    /// Frames whose checksum held.
    pub frames: u64,
    /// Frame candidates whose checksum failed.
    pub crc_failures: u64,
    /// Checksum-valid frames whose body could not be decoded.
    pub decode_errors: u64,
}

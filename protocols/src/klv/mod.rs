//! MISB KLV (SMPTE ST 336 key-length-value) metadata: the generic framing and the MISB local sets
//! a surveillance pod emits beside its video.
//!
//! | module | what |
//! |---|---|
//! | [`ber`] | BER short/long lengths and BER-OID tags (ST 336 / MISB ST 0107) |
//! | [`set`] | a local-set item reader that yields `(tag, value bytes)` and an item writer |
//! | [`framer`] | a streaming framer that finds packets in a byte stream by their 16-byte Universal Label |
//! | [`imapb`] | MISB ST 1201 IMAPB floating-point-to-integer mapping |
//! | [`st0601`] | MISB ST 0601 UAS Datalink Local Set (UAS LS version 19) |
//! | [`st0102`] | MISB ST 0102 Security Metadata Local Set, the part ST 0601 tag 48 nests |
//! | [`st0903`] | MISB ST 0903 VMTI Local Set: target reports (VTarget packs with their locations) |
//! | [`st1010`] | MISB ST 1010 SDCC-FLP: standard deviations and correlation coefficients of a set's items (ST 1107's covariance pack) |
//! | [`st1107`] | MISB ST 1107 Metric Geopositioning Local Set: pose, interior orientation, distortion (its covariance pack kept raw; [`st1010`] reads and writes it) |
//!
//! Sans-IO: nothing here reads a clock or does IO. Decoders never panic: truncation, bad lengths
//! and bad values come back as [`Error`]s; tags a decoder does not know are kept raw
//! ([`set::RawItem`]) and written back unchanged by the encoder.

pub mod ber;
pub mod error;
pub mod framer;
pub mod imapb;
pub mod packet;
pub mod set;
pub mod st0102;
pub mod st0601;
pub mod st0903;
pub mod st1010;
pub mod st1107;

pub use error::Error;
pub use packet::{ChecksumVerdict, Decoded, UniversalLabel, checksum16, split_packet};

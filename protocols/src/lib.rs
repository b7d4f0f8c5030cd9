//! Sans-IO codecs for every device on the pod.
//!
//! This crate owns the bytes ⇄ typed-message boundary and nothing else: it never does IO, never
//! reads a clock and never allocates per byte. Each device protocol lives in its own module:
//!
//! | module | device | wire format |
//! |---|---|---|
//! | [`novatel`] | fibre-optic POS (GNSS/INS) | NovAtel OEM7 binary, long and short headers, CRC-32 |
//! | [`nmea`] | GNSS receiver | NMEA 0183 sentences |
//! | [`can`] | — | the classic CAN 2.0 frame type shared by the CAN protocols |
//! | [`canopen`] | gimbal encoders | CANopen (CiA 301) with CiA 406 encoder position values |
//! | [`trigger`] | camera trigger board | this project's two CAN frames (exposure, PPS) |
//! | [`candump`] | — | can-utils `candump -l` log lines |
//! | [`klv`] | — (video metadata out) | MISB KLV: ST 0601 UAS Datalink LS, ST 0102, ST 0903 VMTI, ST 1201 IMAPB |
//! | [`pulse`] | — | the camera/PPS pulse event common to every pulse source |
//! | [`visca`] | zoom camera block | Sony VISCA over serial and over IP (UDP) |
//!
//! Streaming framers follow the `feed(bytes)` / `poll()` pattern: bytes go in as they arrive, typed
//! frames or events come out, garbage is skipped and counted, and the framer resyncs on its own.

pub mod can;
pub mod candump;
pub mod canopen;
pub mod klv;
pub mod line;
pub mod nmea;
pub mod novatel;
pub mod pulse;
pub mod time;
pub mod trigger;
pub mod visca;

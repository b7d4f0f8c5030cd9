//! The daemon runtime: `podd --config FILE`.
//!
//! One tokio runtime; one loop task (the *fusion loop*, [`daemon`]) owns the pipeline, the
//! recorder and the outputs. Driver tasks ([`devices`]) send their events into it; it pushes
//! each through the [`crate::record::live::RecordingPipeline`] (or a bare
//! [`podd_core::pipeline::Pipeline`] when recording is off) and publishes what comes out through the
//! client socket's [`crate::service::server::Hub`], which never waits for a client. A 100 ms
//! timer ticks the engine (recorded on `/tick`, so replay is exact), flushes the recording,
//! pings the systemd watchdog — from this loop, so a stuck loop stops the pings — and once a
//! second publishes CLOCK and HEALTH, sends STATUS= and feeds chrony.
//!

//! * [`devices`] — opening devices, forwarding their events, reopening on SIGHUP.
//! * [`locate`] — `?LOCATE` → TARGET against the recent EOs, and `?DETECT` to the tracker, replayable.
//! * [`detections`] — `[inputs.detections] udp`: detections from a detector that only sends.
//! * [`health`] — per-device counters, HEALTH and CLOCK.
//! * [`klv_out`] — the live MISB KLV output (`[outputs.klv] udp`/`file`).
//! * [`outputs`] — TPV/ATT rate limiting, TOFF/PPS and chrony samples.
//! * [`nmea_out`] — the GNSS receiver's NMEA → sentences, TPV, SKY; pseudo-NMEA for the POS.
//! * [`daemon`] — the loop, signals and sd_notify.
//! * [`probe`] — `podd --check --probe`: open each device and say what it delivers.

pub mod daemon;
pub mod detections;
pub mod devices;
pub mod health;
pub mod klv_out;
pub mod locate;
pub mod nmea_out;
pub mod outputs;
pub mod probe;
pub mod timing;

pub use daemon::{RuntimeError, run};

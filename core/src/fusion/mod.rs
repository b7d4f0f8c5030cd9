//! Fusion: POS pose, gimbal angles and exposure times brought together at each exposure.
//!
//! * [`series`] — time-ordered sample buffers and the bracket query.
//! * [`exposure`] — pulses → numbered exposures on GPS time; the trigger board clock.
//! * [`integrity`] — why an EO is degraded, and the online checks across inputs.
//! * [`sample_log`] — the GPS time each input sample was given (for alignment figures).

pub mod engine;
pub mod exposure;
pub mod integrity;
pub mod sample_log;
pub mod series;

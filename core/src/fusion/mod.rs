//! Fusion: POS pose, gimbal angles and exposure times brought together at each exposure.
//!
//! * [`series`] — time-ordered sample buffers and the bracket query.
//! * [`exposure`] — pulses → numbered exposures on GPS time; the trigger board clock.

pub mod engine;
pub mod exposure;
pub mod series;

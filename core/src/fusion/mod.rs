//! Fusion: POS pose, gimbal angles and exposure times brought together at each exposure.
//!
//! * [`engine`] — the state machine: `feed(now, input)`, `poll()` for EOs, `poll_timeout()`.
//! * [`input`] — what the engine is fed ([`input::Input`]) and the sample types.
//! * [`config`] — [`config::EngineConfig`] and the fusion options.
//! * [`interpolation`] — POS pose and gimbal angles at an instant.
//! * [`eo`] — what it produces: [`eo::ExposureEo`] and its quality flags.
//! * [`series`] — time-ordered sample buffers and the bracket query.
//! * [`exposure`] — pulses → numbered exposures on GPS time; the trigger board clock.
//! * [`integrity`] — why an EO is degraded, and the online checks across inputs.
//! * [`sample_log`] — the GPS time each input sample was given (for alignment figures).
//! * [`zoom`] — a zoom camera's position at each exposure and the interior orientation there.

pub mod config;
pub mod engine;
pub mod eo;
pub mod exposure;
pub mod input;
pub mod integrity;
pub mod interpolation;
pub mod sample_log;
pub mod series;
pub mod zoom;

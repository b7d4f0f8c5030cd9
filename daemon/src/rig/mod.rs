//! podd's built-in simulated rig: podsim scenarios turned into podd configuration, replay of a
//! `podsim emit` folder through the same decode → ingest → fusion path the daemon uses, and the
//! evaluation of every located control point against podsim's truth.
//!
//! * [`config`] — scenario → [`config::PodConfig`] (what an integrator would write for that pod).
//! * [`replay`] — emitted byte streams → engine → exposure EOs.
//! * [`evaluate`] — EOs + observations → located points → [`crate::report::Report`].
//! * [`calibration`] — EOs → `calib` exposures, the nominal system, a calibration file → config.

pub mod calibration;
pub mod config;
pub mod evaluate;
pub mod live;
pub mod replay;

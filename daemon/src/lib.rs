//! podd, the service: the daemon runtime, its configuration, the gpsd-compatible client
//! protocol, MCAP recording and replay, exports, and the calibration bridge; shared by the
//! `podd` and `podctl` binaries.
//!
//! What podd computes lives in `podd-core` (sans-IO); the simulated rig in `podd-rig`, linked
//! only with the default feature `sim-rig`.

pub mod calibration;
pub mod export;
pub mod klv;
pub mod manpage;
pub mod record;
pub mod runtime;
pub mod service;
pub mod stdio;

//! podd-rig: podd's built-in simulated rig.
//!
//! podsim scenarios turned into podd configuration, the live rig (podsim's emulators on ptys and
//! the datagram CAN bus, read through podd's real drivers), replay of a `podsim emit` folder
//! through the same decode → ingest → fusion path the daemon uses, and the evaluation of every
//! located control point against podsim's truth. It depends on `podd-core`, `podsim` and
//! `drivers`, never on the daemon crate `podd`: the production daemon can be built without it.
//!
//! * [`config`] — scenario → [`podd_core::pipeline::PipelineConfig`] (what an integrator would
//!   write for that pod).
//! * [`replay`] — emitted byte streams → engine → exposure EOs.
//! * [`live`] — podsim's emulators in real time, read through the drivers.
//! * [`evaluate`] — EOs + observations → located points → [`report::Report`].
//! * [`report`] — the accuracy report in the reference paper's Table 1 layout.
//! * [`alignment`] — per-stream sample-time alignment of a run against the truth.
//! * [`tracks`] — a folder's `detections.jsonl` → podd's ship tracker → figures against
//!   `truth/ships.csv`.
//! * [`zoom`] — a zoom camera's run per zoom state: interior and located points vs truth.

pub mod alignment;
pub mod config;
pub mod evaluate;
pub mod live;
pub mod replay;
pub mod report;
pub mod tracks;
pub mod zoom;

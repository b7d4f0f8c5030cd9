//! podd-core: everything podd computes, and nothing it does to the outside world.
//!
//! Deterministic and sans-IO, in the manner of quinn-proto and smoltcp: every function is given
//! the times the drivers measured (host `CLOCK_MONOTONIC` or GPS, in `i64` ns) and never reads a
//! clock, a file or a socket. The same events in the same order give the same outputs, bit for
//! bit — which is what makes a recording replayable. No tokio, no serde_json.
//!
//! * [`clock`] — clock models: host, PPS, envelope, trigger board → GPS time.
//! * [`fusion`] — the fusion engine: POS pose, gimbal angles and exposure times → exposure EO.
//! * [`ingest`] — one module per device dialect: decoded messages → fusion inputs.
//! * [`pipeline`] — driver events → framers → ingest → engine → outputs; [`pipeline::PipelineConfig`].
//! * [`locate`] — the pure half of `?LOCATE`: an EO and a pixel → a target with its σ.
//! * [`track`] — ship tracks: located pixel detections → Kalman tracks with a shared-bias model.

pub mod clock;
pub mod fusion;
pub mod ingest;
pub mod locate;
pub mod pipeline;
pub mod track;

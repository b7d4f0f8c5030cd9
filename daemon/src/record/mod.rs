//! Recording: every driver event and every fusion output into MCAP files, and replay of a
//! recording through the same pipeline, checked byte for byte.
//!
//! * [`podd_core::pipeline`] — the sans-IO event → decode → ingest → engine path (shared with the
//!   live rig and folder replay).
//! * [`channels`] — topics, encodings, raw payload layouts, JSON schemas.
//! * [`foxglove`] — `foxglove.PoseInFrame` / `foxglove.LocationFix` JSON.
//! * [`writer`] — the MCAP [`writer::Recorder`] (chunking, compression, flush policy,
//!   rotation).
//! * [`live`] — pipeline + recorder per event, as the runtime calls it.
//! * [`reader`] — reading files back, tolerating a crash-truncated end.
//! * [`replay`] — raw channels → pipeline → comparison with the recorded EOs.
//! * [`retention`] — which files `recording.keep_bytes` / `keep_age_s` delete (whole recordings only).

pub mod channels;
pub mod foxglove;
pub mod grids;
pub mod live;
pub mod reader;
pub mod replay;
pub mod retention;
pub mod writer;

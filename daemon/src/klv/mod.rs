//! MISB KLV beside the video: one ST 0601 packet per exposure from podd's EO, and its MPEG-TS
//! transport.
//!
//! * [`packet`] — an [`ExposureEo`](podd_core::fusion::engine::ExposureEo) with the camera
//!   model, the `[target]` surface and the `[outputs.klv]` names → an ST 0601 UAS Datalink LS
//!   (its tags, their frames and how the time stamp is made are documented there).
//! * [`live`] — the pipeline's outputs → one packet per EO, for the daemon's live outputs and
//!   the recording's `/klv` channel (and its replay).
//! * [`vmti`] — with `[outputs.klv] vmti`, the ship tracks at each exposure as an ST 0903 VMTI
//!   local set nested in the ST 0601 packet (tag 74).
//! * [`ts`] — an ISO 13818-1 transport stream with one asynchronous KLV metadata stream
//!   (ST 1402: stream type 0x06, registration descriptor `KLVA`), PTS from the exposure's
//!   mid-time on the 90 kHz clock.

pub mod live;
pub mod packet;
pub mod ts;
pub mod vmti;

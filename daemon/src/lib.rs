//! podd: clock models, fusion, target location and outputs; shared by the `podd` and `podctl` binaries.

pub mod clock;
pub mod decode;
pub mod export;
pub mod fusion;
pub mod ingest;
pub mod pipeline;
pub mod record;
pub mod report;
pub mod rig;
pub mod runtime;
pub mod service;

//! `podctl export`: per-exposure camera positions and orientations for photogrammetry tools
//! (OpenDroneMap, Pix4D, Metashape, Applanix-style EO text), from a recording's `/eo` channel
//! or directly from EOs.
//!
//! * [`pose`] — what is exported of an EO and the angle conventions (ω/φ/κ frames,
//!   yaw/pitch/roll).
//! * [`formats`] — the file layouts.
//! * [`columnar`] — (Geo)Parquet tables of exposures and targets.
//! * [`map`] — GeoJSON and KML: exposure centres, image footprints, located targets and
//!   their error ellipses.
//! * [`klv`] — MISB ST 0601 KLV, bare or in an MPEG-TS.

pub mod columnar;
pub mod formats;
pub mod klv;
pub mod map;
pub mod pose;

use std::path::Path;

use crate::record::channels::{EO, TARGET};
use crate::record::reader::{read_file, recording_files};
use crate::record::replay::{read_recording, recorded_targets};

pub use formats::{ExportOptions, Format};
pub use pose::{ExportEo, ExportError};

/// Every `/eo` message of a recording (a file, or all files of a folder), in recorded order.
pub fn eos_from_recording(path: &Path) -> Result<Vec<ExportEo>, ExportError> {
    let files = recording_files(path).map_err(|e| ExportError::Read(e.to_string()))?;
    let mut eos = Vec::new();
    for f in files {
        let r = read_file(&f).map_err(|e| ExportError::Read(e.to_string()))?;
        for m in r.messages.iter().filter(|m| m.topic == EO) {
            eos.push(ExportEo::from_json(&m.data).map_err(|e| ExportError::Read(e.to_string()))?);
        }
    }
    Ok(eos)
}

/// Everything a map export draws from a recording (a file, or all files of a folder): its
/// `/eo` and `/health` messages in recorded order, its TARGETs (the `/target` messages of a
/// recording made before the compact `/locate`, and those of the `/locate` requests, located
/// again: [`crate::record::replay::recorded_targets`]), and the camera and `[target]` surface
/// of its recorded configuration (`podd.config` metadata, key `config.toml`), if it has one
/// (without one, only `/target` messages give targets).
pub fn map_data_from_recording(path: &Path) -> Result<map::MapData, ExportError> {
    let files = recording_files(path).map_err(|e| ExportError::Read(e.to_string()))?;
    let rec = read_recording(&files).map_err(|e| ExportError::Read(e.to_string()))?;
    let mut d = map::MapData::default();
    for m in &rec.messages {
        if m.topic == EO {
            d.eos.push(ExportEo::from_json(&m.data).map_err(|e| ExportError::Read(e.to_string()))?);
        } else if m.topic == TARGET && rec.config.is_none() {
            d.targets.push(
                serde_json::from_slice(&m.data)
                    .map_err(|e| ExportError::Read(format!("/target message: {e}")))?,
            );
        } else if m.topic == crate::record::channels::HEALTH {
            d.health.push(map::RecordedHealth {
                log_time_ns: m.log_time_ns,
                host_ns: m.host_ns,
                health: serde_json::from_slice(&m.data)
                    .map_err(|e| ExportError::Read(format!("/health message: {e}")))?,
            });
        }
    }
    if let Some(cfg) = &rec.config {
        let camera = georef::camera::CameraModel::from_config(&cfg.camera)
            .map_err(|e| ExportError::Read(format!("recorded camera: {e}")))?;
        let surface = crate::service::config::target_surface(&cfg.target)
            .map_err(|e| ExportError::Read(format!("recorded [target] surface: {e}")))?;
        let pipeline = crate::service::pipeline_config::from_config(cfg)
            .map_err(|e| ExportError::Read(format!("recorded configuration: {e}")))?;
        d.targets = recorded_targets(&rec.messages, &pipeline.camera, &cfg.target, &*surface)
            .map_err(|e| ExportError::Read(e.to_string()))?;
        d.surface = Some(map::Surface { camera, target: cfg.target.clone(), surface });
    }
    Ok(d)
}

/// Write `eos` in `format`. The map formats get exposure centres only here; footprints and
/// targets need the recording ([`export_map`] with [`map_data_from_recording`]).
pub fn export(
    format: Format,
    eos: &[ExportEo],
    opts: &ExportOptions,
) -> Result<String, ExportError> {
    match format {
        Format::Geojson | Format::Kml => {
            export_map(format, &map::MapData { eos: eos.to_vec(), ..Default::default() }, opts)
        }
        f => formats::export_table(f, eos, opts),
    }
}

/// Write `d` in `format`: GeoJSON or KML with everything in `d`; the tabular formats export
/// `d.eos` as [`export`] does.
pub fn export_map(
    format: Format,
    d: &map::MapData,
    opts: &ExportOptions,
) -> Result<String, ExportError> {
    match format {
        Format::Geojson => map::geojson(d, opts),
        Format::Kml => map::kml(d, opts),
        f => formats::export_table(f, &d.eos, opts),
    }
}

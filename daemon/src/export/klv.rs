//! `podctl export --format klv|ts|ts-sync`: a recording's EOs as MISB ST 0601 KLV (the packets back to
//! back, as `.klv` files carry them) or as an MPEG-TS with one asynchronous (`ts`) or
//! synchronous (`ts-sync`) KLV stream ([`crate::klv::ts`]), rebuilt with [`crate::klv::packet::uas_datalink`].
//!
//! The packets need the camera, the `[target]` surface and the `[outputs.klv]` names: they come
//! from the recording's own configuration (`podd.config` metadata), so a recording without one
//! cannot be exported this way. Frame centre and corners lie on the recorded `[target]` surface:
//! for `surface = "sea-level"` its geoid grid is read again from the recorded path (an error
//! when it is gone). A recording carries no geoid model of the POS, so the MSL tags (15 sensor
//! true altitude, 25 frame centre elevation) are left out; the ellipsoid heights (75, 78) are
//! there.
//!
//! With `[outputs.klv] vmti` recorded, the VMTI local set (ST 0601 tag 74, [`crate::klv::vmti`])
//! is rebuilt from the recording's `/detect`: each detection located again on the recorded EOs
//! and run through the recorded `[track]` tracker, its reports entering the packets of the EOs
//! recorded after it — the order the live loop took them in, so the export carries the live
//! stream's VMTI.

use std::path::Path;
use std::sync::Arc;

use georef::camera::CameraModel;
use georef::surface::TargetSurface;
use podd_core::fusion::engine::ExposureEo;
use podd_core::locate::TargetConfig;

use crate::klv::packet::{PacketContext, metric_geopositioning, uas_datalink};
use crate::klv::ts::{Carriage, TsWriter};
use crate::klv::vmti::{TrackTable, vmti_local_set};
use crate::record::channels::{DETECT, EO};
use crate::record::reader::recording_files;
use crate::record::replay::read_recording;
use crate::service::config::KlvOutput;
use podd_core::track::{DetectRecord, TrackConfig, TrackReport};

use super::pose::ExportError;

/// What a KLV export is made of.
#[derive(Debug, Clone)]
pub struct KlvSource {
    /// Every recorded EO, in recorded order.
    pub eos: Vec<ExposureEo>,
    /// The recorded camera.
    pub camera: CameraModel,
    /// The recorded `[target]` σ's.
    pub target: TargetConfig,
    /// The recorded `[target]` surface (its grid loaded).
    pub surface: Arc<dyn TargetSurface>,
    /// The recorded `[target] geoid_grid`, read (the MSL tags 15 and 25).
    pub geoid: Option<Arc<georef::geoid::GeoidGrid>>,
    /// The recorded `[outputs.klv]` names.
    pub names: KlvOutput,
    /// The recorded `[camera] pixel_pitch_um`, mm (ST 1107's focal-plane lengths).
    pub pixel_pitch_mm: Option<f64>,
    /// The recorded `[track]` (the VMTI's coast time and manoeuvre noise).
    pub track_config: TrackConfig,
    /// The tracks for the VMTI: each report with the number of `eos` recorded before the
    /// detection that made it (empty without `[outputs.klv] vmti`).
    pub track_reports: Vec<(usize, TrackReport)>,
}

impl KlvSource {
    /// Reads a recording (a file, or all files of a folder): its `/eo` messages and its
    /// configuration.
    pub fn from_recording(path: &Path) -> Result<Self, ExportError> {
        let files = recording_files(path).map_err(|e| ExportError::Read(e.to_string()))?;
        let rec = read_recording(&files).map_err(|e| ExportError::Read(e.to_string()))?;
        let cfg = rec.config.ok_or_else(|| {
            ExportError::Read(
                "the recording carries no configuration (camera, [target]) to build KLV from"
                    .into(),
            )
        })?;
        let camera = CameraModel::from_config(&cfg.camera)
            .map_err(|e| ExportError::Read(format!("recorded camera: {e}")))?;
        let mut eos: Vec<ExposureEo> = Vec::new();
        let mut detections: Vec<(usize, DetectRecord)> = Vec::new();
        for m in rec.messages.iter() {
            if m.topic == EO {
                eos.push(
                    serde_json::from_slice(&m.data)
                        .map_err(|e| ExportError::Read(format!("/eo message: {e}")))?,
                );
            } else if m.topic == DETECT && cfg.outputs.klv.vmti {
                detections.push((
                    eos.len(),
                    serde_json::from_slice(&m.data)
                        .map_err(|e| ExportError::Read(format!("/detect message: {e}")))?,
                ));
            }
        }
        let surface = crate::service::config::target_surface(&cfg.target)
            .map_err(|e| ExportError::Read(format!("recorded [target] surface: {e}")))?;
        let records: Vec<DetectRecord> = detections.iter().map(|d| d.1).collect();
        let per = crate::record::replay::tracks_per_detection(
            &cfg.track,
            &camera,
            &*surface,
            &eos,
            cfg.target.keep_exposures,
            &records,
        );
        let track_reports = detections
            .iter()
            .zip(per)
            .flat_map(|((mark, _), reports)| reports.into_iter().map(move |r| (*mark, r)))
            .collect();
        let geoid = crate::service::config::target_geoid(&cfg.target)
            .map_err(|e| ExportError::Read(format!("recorded [target] geoid_grid: {e}")))?;
        let pixel_pitch_mm = cfg.camera.pixel_pitch_um.map(|p| p * 1e-3);
        Ok(Self {
            eos,
            camera,
            target: cfg.target,
            surface,
            geoid,
            names: cfg.outputs.klv,
            pixel_pitch_mm,
            track_config: cfg.track,
            track_reports,
        })
    }

    /// The packets, one per exported EO: `(mid-exposure GPS ns, ST 0601 packet)`, degraded EOs
    /// only with `include_degraded`.
    pub fn packets(&self, include_degraded: bool) -> Vec<(i64, Vec<u8>)> {
        let ctx = PacketContext {
            camera: &self.camera,
            target: &self.target,
            surface: &*self.surface,
            names: &self.names,
            geoid_undulation_m: None,
            geoid: self.geoid.as_deref(),
            pixel_pitch_mm: self.pixel_pitch_mm,
        };
        let mut table = TrackTable::new(&self.track_config);
        let mut reports = self.track_reports.iter().peekable();
        let mut out = Vec::new();
        for (i, e) in self.eos.iter().enumerate() {
            while let Some((_, r)) = reports.next_if(|(mark, _)| *mark <= i) {
                table.on_report(r);
            }
            if e.flags.degraded && !include_degraded {
                continue;
            }
            let mut uas = uas_datalink(e, &ctx);
            if self.names.vmti {
                let tracks = table.at(e.exposure.mid_gps_ns.ns());
                uas.vmti = vmti_local_set(e, &ctx, &uas, &tracks, table.coast_ns());
            }
            let mut bytes = uas.to_bytes();
            if self.names.st1107 {
                metric_geopositioning(e, &ctx).encode(&mut bytes);
            }
            out.push((e.exposure.mid_gps_ns.ns(), bytes));
        }
        out
    }
}

/// The packets back to back.
pub fn klv_bytes(packets: &[(i64, Vec<u8>)]) -> Vec<u8> {
    packets.iter().flat_map(|(_, p)| p.iter().copied()).collect()
}

/// The packets as an MPEG transport stream.
pub fn ts_bytes(packets: &[(i64, Vec<u8>)], carriage: Carriage) -> Vec<u8> {
    let mut w = TsWriter::with_carriage(carriage);
    let mut out = Vec::new();
    for (t, p) in packets {
        w.write_klv(*t, p, &mut out);
    }
    out
}

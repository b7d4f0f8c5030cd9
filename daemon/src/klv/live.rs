//! The live KLV stream: one ST 0601 packet ([`super::packet::uas_datalink`]), and with
//! `[outputs.klv] st1107` the ST 1107 packet ([`super::packet::metric_geopositioning`]), per EO the
//! pipeline outputs, made from the pipeline's outputs alone so that `podctl replay` rebuilds
//! the recorded `/klv` channel exactly.
//!
//! * With `[outputs.klv] vmti`, the ST 0601 packet nests the VMTI local set of the ship tracks
//!   at that exposure ([`super::vmti`]): the stream is fed the tracker's reports
//!   ([`KlvStream::on_track`]) in the order the fusion loop made them.
//! * EOs flagged degraded get no packet unless `[outputs.klv] include_degraded` (their pose
//!   may be wrong and ST 0601 has no field that says so).
//! * The geoid undulation N for the MSL tags (15 sensor true altitude, 25 frame centre
//!   elevation) is the configured `[target] geoid_grid`'s at each point when there is one
//!   (replay reads the same grid again); else the POS's own, from its latest INSPVAX or BESTPOS
//!   log among the outputs; until one came (or with a POS that logs neither), those two tags
//!   are left out. (The
//!   GNSS receiver's GGA geoid, which TPV falls back to, is not used: it is not a pipeline
//!   output, so a replay could not reproduce it.)

use std::sync::Arc;

use georef::camera::CameraModel;
use georef::geoid::GeoidGrid;
use georef::surface::TargetSurface;
use podd_core::locate::TargetConfig;
use podd_core::pipeline::Output;
use podd_core::track::{TrackConfig, TrackReport};

use super::packet::{PacketContext, metric_geopositioning, uas_datalink};
use super::vmti::{TrackTable, vmti_local_set};
use crate::service::config::KlvOutput;

/// One packet of the stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KlvPacket {
    /// The exposure's mid-time (GPS ns): the packet's time stamp (tag 2) and TS PTS.
    pub mid_gps_ns: i64,
    /// The ST 0601 packet (16-byte key, BER length, value with its checksum), followed by the
    /// exposure's ST 1107 packet with `[outputs.klv] st1107`.
    pub bytes: Vec<u8>,
}

/// Pipeline outputs → KLV packets.
#[derive(Debug, Clone)]
pub struct KlvStream {
    camera: CameraModel,
    target: TargetConfig,
    surface: Arc<dyn TargetSurface>,
    names: KlvOutput,
    geoid: Option<Arc<GeoidGrid>>,
    undulation_m: Option<f64>,
    pixel_pitch_mm: Option<f64>,
    tracks: TrackTable,
}

impl KlvStream {
    /// A stream for this camera, `[target]` σ's, surface (its grid loaded:
    /// [`crate::service::config::target_surface`]) and geoid grid (for the MSL tags:
    /// [`crate::service::config::target_geoid`]), and `[outputs.klv]` settings.
    pub fn new(
        camera: CameraModel,
        target: TargetConfig,
        surface: Arc<dyn TargetSurface>,
        geoid: Option<Arc<GeoidGrid>>,
        names: KlvOutput,
    ) -> Self {
        Self {
            camera,
            target,
            surface,
            names,
            geoid,
            undulation_m: None,
            pixel_pitch_mm: None,
            tracks: TrackTable::new(&TrackConfig::default()),
        }
    }

    /// The `[track]` settings of the tracker whose reports feed the VMTI (coast time,
    /// manoeuvre noise); the default tracker's without.
    pub fn with_track_config(mut self, cfg: &TrackConfig) -> Self {
        self.tracks = TrackTable::new(cfg);
        self
    }

    /// A `TRACK` report of the fusion loop's tracker (kept for the next packets' VMTI).
    pub fn on_track(&mut self, r: &TrackReport) {
        if self.names.vmti {
            self.tracks.on_report(r);
        }
    }

    /// The tracker was reset: forget its tracks.
    pub fn clear_tracks(&mut self) {
        self.tracks.clear();
    }

    /// The sensor's pixel pitch (`[camera] pixel_pitch_um`), for ST 1107's focal-plane
    /// lengths.
    pub fn with_pixel_pitch_um(mut self, pixel_pitch_um: Option<f64>) -> Self {
        self.pixel_pitch_mm = pixel_pitch_um.map(|p| p * 1e-3);
        self
    }

    /// The packet of one output: `Some` for an EO (not degraded, or `include_degraded`);
    /// decoded POS logs only update the geoid undulation.
    pub fn on_output(&mut self, o: &Output) -> Option<KlvPacket> {
        match o {
            Output::Decoded(d) => {
                if let Some(u) = d.log.geoid_undulation_m() {
                    self.undulation_m = Some(u);
                }
                None
            }
            Output::Eo(eo) => {
                if eo.flags.degraded && !self.names.include_degraded {
                    return None;
                }
                let ctx = PacketContext {
                    camera: &self.camera,
                    target: &self.target,
                    surface: &*self.surface,
                    names: &self.names,
                    geoid_undulation_m: self.undulation_m,
                    geoid: self.geoid.as_deref(),
                    pixel_pitch_mm: self.pixel_pitch_mm,
                };
                let mut uas = uas_datalink(eo, &ctx);
                if self.names.vmti {
                    let tracks = self.tracks.at(eo.exposure.mid_gps_ns.ns());
                    let coast_ns = self.tracks.coast_ns();
                    uas.vmti = vmti_local_set(eo, &ctx, &uas, &tracks, coast_ns);
                }
                let mut bytes = uas.to_bytes();
                if self.names.st1107 {
                    metric_geopositioning(eo, &ctx).encode(&mut bytes);
                }
                Some(KlvPacket { mid_gps_ns: eo.exposure.mid_gps_ns.ns(), bytes })
            }
        }
    }

    /// The packets of `outputs`, in order, appended to `out`.
    pub fn on_outputs(&mut self, outputs: &[Output], out: &mut Vec<KlvPacket>) {
        out.extend(outputs.iter().filter_map(|o| self.on_output(o)));
    }
}

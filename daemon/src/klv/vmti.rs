//! MISB ST 0903 VMTI from podd's ship tracks: with `[outputs.klv] vmti = true`, each exposure's
//! ST 0601 packet nests (tag 74) a VMTI local set whose VTargets are the confirmed and coasting
//! tracks the tracker ([`podd_core::track`]) has when the packet is made.
//!
//! # Which tracks, at what time
//!
//! [`TrackTable`] keeps the latest `TRACK` report of every track, fed in the order the fusion
//! loop produced them (live: as the tracker emits them; replay and export: as the recording's
//! `/detect` messages, re-tracked, stand between its raw events). A packet is made when its EO
//! leaves the pipeline, before the detector has seen that frame, so each track is **predicted
//! to the exposure's mid-time** with the tracker's constant-velocity model
//! ([`podd_core::track::predict_report`], `[track] accel_psd_m2ps3`): the location and its σ
//! are the track's at this frame's time stamp. A track whose last update is more than
//! `[track] coast_s` before the exposure is gone (the tracker deletes it then too).
//!
//! # The local set (ST 0903.6)
//!
//! * **Header**: 2 precision time stamp, 7 frame number (the EO's frame, the trigger board's
//!   counter `?DETECT` uses, modulo 2³²), 8/9 frame width/height, 11/12 HFOV/VFOV — the ST 0601 packet's own
//!   tag 2, 16 and 17 values (the two sets' quantisations differ); 3 system name `podd`,
//!   4 version 6, 5/6 total and reported targets (both the number of tracks), 10 source sensor
//!   (`[outputs.klv] image_source_sensor`, ST 0601 tag 11).
//! * **VTarget** (tag 101 series, one pack per track, ascending id): target id = podd's track id
//!   (stable for the track's life); 1 centroid pixel number (`row · width + column + 1`, from
//!   the track's predicted position projected into this exposure with the EO's pose and
//!   interior orientation; left out when it falls outside the image or behind the camera);
//!   5 confidence; 6 target history (the detections the track was updated with); 17 location
//!   pack: latitude, longitude, HAE, σ east/north/up, ρ east-north/east-up/north-up — the
//!   horizontal σ and ρ from the predicted track covariance, σ up the `[target]` surface's
//!   height σ there (the track lies on the surface; the up correlations are written 0: the
//!   report carries no up covariance).
//! * **VTracker** (VTarget tag 104): 1 track UUID ([`track_uuid`]), 2 detection status
//!   (1 active: updated within [`DROPPED_AFTER_NS`] of the exposure; else 2 dropped, the
//!   tracker coasting), 3 start time (the track's first detection), 4 end time (its last
//!   update), 6 algorithm ([`ALGORITHM`]), 10 velocity pack — east, north, up = 0 (a track on
//!   the surface) with σ and ρ from the report's velocity covariance, as the report has it
//!   (ST 0903: the velocity at the time of the last observation).
//!
//! **Confidence** (VTarget tag 5) is the share of the coast window left: `100 · (1 − age /
//! coast_s)` rounded, `age` = exposure time − last update; a track just updated is near 100,
//! one about to be deleted near 0. It says how fresh the track is, not a detection
//! probability (podd's detector input carries none).

use std::collections::BTreeMap;

use georef::intersect::Ellipsoid;
use podd_core::fusion::engine::ExposureEo;
use podd_core::track::{TrackConfig, TrackReport, predict_report};
use protocols::klv::st0601::UasDatalink;
use protocols::klv::st0903::{
    self, DETECTION_ACTIVE, DETECTION_DROPPED, TargetLocation, VTarget, VTracker, VelocityPack,
    VmtiLocalSet,
};

use super::packet::{PacketContext, misp_time_us};

/// VMTI tag 3, the system name.
pub const SYSTEM_NAME: &str = "podd";
/// VTracker tag 6, the algorithm.
pub const ALGORITHM: &str = "podd: gated NN, CV Kalman with Gauss-Markov bias state";
/// A track not updated for longer than this before the exposure is reported as dropped
/// (VTracker detection status 2), ns: the tracker's coasting report period.
pub const DROPPED_AFTER_NS: i64 = 1_000_000_000;

/// A track at an exposure: its latest report, and that report predicted to the exposure.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackAt {
    /// The latest report predicted to the exposure time (location and its covariance).
    pub now: TrackReport,
    /// The latest report as received (velocity, times, detections).
    pub latest: TrackReport,
}

/// The latest report of every live track (module docs).
#[derive(Debug, Clone)]
pub struct TrackTable {
    reports: BTreeMap<u64, TrackReport>,
    coast_ns: i64,
    accel_psd_m2ps3: f64,
}

impl TrackTable {
    /// An empty table for a tracker configured `cfg` (its coast time and manoeuvre noise).
    pub fn new(cfg: &TrackConfig) -> Self {
        Self {
            reports: BTreeMap::new(),
            coast_ns: (cfg.coast_s * 1e9) as i64,
            accel_psd_m2ps3: cfg.accel_psd_m2ps3,
        }
    }

    /// Takes one `TRACK` report: it replaces the track's older one.
    pub fn on_report(&mut self, r: &TrackReport) {
        match self.reports.get(&r.id) {
            Some(old) if old.gps_ns > r.gps_ns => {}
            _ => {
                self.reports.insert(r.id, r.clone());
            }
        }
    }

    /// Forgets every track (the tracker was reset).
    pub fn clear(&mut self) {
        self.reports.clear();
    }

    /// The tracks alive at `t_ns` (GPS), ascending id, each predicted to `t_ns`; tracks last
    /// updated more than `coast_s` before are dropped from the table.
    pub fn at(&mut self, t_ns: i64) -> Vec<TrackAt> {
        let coast_ns = self.coast_ns;
        self.reports.retain(|_, r| t_ns - r.last_update_gps_ns <= coast_ns);
        self.reports
            .values()
            .map(|r| TrackAt {
                now: predict_report(r, t_ns, self.accel_psd_m2ps3),
                latest: r.clone(),
            })
            .collect()
    }

    /// The latest report of track `id`, as received.
    pub fn latest(&self, id: u64) -> Option<&TrackReport> {
        self.reports.get(&id)
    }

    /// The coast window, ns.
    pub fn coast_ns(&self) -> i64 {
        self.coast_ns
    }
}

/// The track's UUID (VTracker tag 1), stable for its life: an RFC 9562 version-8 UUID whose
/// first 8 bytes are the MISP time (µs) of the track's first detection and the last 8 podd's
/// track id, big-endian, with the version nibble (byte 6) and variant bits (byte 8) set.
pub fn track_uuid(id: u64, born_misp_us: u64) -> [u8; 16] {
    let mut u = [0u8; 16];
    u[..8].copy_from_slice(&born_misp_us.to_be_bytes());
    u[8..].copy_from_slice(&id.to_be_bytes());
    u[6] = 0x80 | (u[6] & 0x0F);
    u[8] = 0x80 | (u[8] & 0x3F);
    u
}

/// The GPS time (ns) of a report's first detection.
pub fn born_gps_ns(r: &TrackReport) -> i64 {
    r.gps_ns - (r.age_s * 1e9).round() as i64
}

/// VTarget tag 5 of a track `age_ns` after its last update with coast window `coast_ns`.
pub fn confidence_pct(age_ns: i64, coast_ns: i64) -> u8 {
    if coast_ns <= 0 {
        return 0;
    }
    let left = 1.0 - age_ns.max(0) as f64 / coast_ns as f64;
    (100.0 * left).round().clamp(0.0, 100.0) as u8
}

fn rho(c: f64, a: f64, b: f64) -> f64 {
    let d = (a * b).sqrt();
    if d > 0.0 { (c / d).clamp(-1.0, 1.0) } else { 0.0 }
}

/// The VMTI local set of exposure `eo` whose ST 0601 packet is `uas` (its time stamp and FOV
/// are copied), for the `tracks` at the exposure ([`TrackTable::at`]); `None` without tracks.
pub fn vmti_local_set(
    eo: &ExposureEo,
    ctx: &PacketContext<'_>,
    uas: &UasDatalink,
    tracks: &[TrackAt],
    coast_ns: i64,
) -> Option<VmtiLocalSet> {
    if tracks.is_empty() {
        return None;
    }
    let c = eo.camera_model(ctx.camera);
    let pose = eo.camera_pose();
    let cam_from_ecef = pose.ecef_from_cam.inverse();
    let t_ns = eo.exposure.mid_gps_ns.ns();
    let targets = tracks
        .iter()
        .map(|TrackAt { now: r, latest }| {
            let (lat, lon) = (r.lat.to_radians(), r.lon.to_radians());
            let p = georef::intersect::geodetic_to_ecef(&Ellipsoid::WGS84, lat, lon, r.alt_hae);
            let centroid = c
                .cam_point_to_pixel(&(cam_from_ecef * (p - pose.position_ecef_m)))
                .filter(|[u, v]| c.contains(*u, *v))
                .map(|[u, v]| {
                    let col = u.round().clamp(0.0, f64::from(c.width_px) - 1.0) as u64;
                    let row = v.round().clamp(0.0, f64::from(c.height_px) - 1.0) as u64;
                    row * u64::from(c.width_px) + col + 1
                });
            let [nn, ne, ee] = r.cov_pos_ne_m2;
            let up_sigma = ctx.surface.height_at(lat, lon).map_or(f64::NAN, |h| h.sigma_m);
            let location = TargetLocation {
                latitude_deg: r.lat,
                longitude_deg: r.lon,
                hae_m: r.alt_hae,
                sigma_m: Some([ee.max(0.0).sqrt(), nn.max(0.0).sqrt(), up_sigma]),
                rho: Some([rho(ne, ee, nn), 0.0, 0.0]),
            };
            let [vnn, vne, vee] = latest.cov_vel_ne_m2;
            let velocity = VelocityPack {
                enu_mps: [latest.vel_ne_mps[1], latest.vel_ne_mps[0], 0.0],
                sigma_mps: Some([vee.max(0.0).sqrt(), vnn.max(0.0).sqrt(), 0.0]),
                rho: Some([rho(vne, vee, vnn), 0.0, 0.0]),
            };
            let age_ns = t_ns - latest.last_update_gps_ns;
            let born = misp_time_us(born_gps_ns(latest));
            VTarget {
                id: r.id,
                centroid_pixel: centroid,
                confidence_pct: Some(confidence_pct(age_ns, coast_ns)),
                history: Some(latest.detections),
                location: Some(location),
                tracker: Some(VTracker {
                    track_id: Some(track_uuid(r.id, born)),
                    detection_status: Some(if age_ns <= DROPPED_AFTER_NS {
                        DETECTION_ACTIVE
                    } else {
                        DETECTION_DROPPED
                    }),
                    start_time_us: Some(born),
                    end_time_us: Some(misp_time_us(latest.last_update_gps_ns)),
                    algorithm: Some(ALGORITHM.into()),
                    velocity: Some(velocity),
                    ..VTracker::default()
                }),
                ..VTarget::default()
            }
        })
        .collect::<Vec<_>>();
    let n = targets.len() as u64;
    Some(VmtiLocalSet {
        precision_time_stamp_us: uas.precision_time_stamp_us,
        system_name: Some(SYSTEM_NAME.into()),
        version: Some(st0903::VERSION),
        total_targets: Some(n),
        reported_targets: Some(n),
        // ST 0903's frame number is 4 bytes: it wraps.
        frame_number: Some(eo.exposure.frame & 0xFFFF_FFFF),
        frame_width_px: Some(u64::from(c.width_px)),
        frame_height_px: Some(u64::from(c.height_px)),
        source_sensor: Some(ctx.names.image_source_sensor.clone()),
        horizontal_fov_deg: uas.sensor_horizontal_fov_deg,
        vertical_fov_deg: uas.sensor_vertical_fov_deg,
        targets: Some(targets),
        ..VmtiLocalSet::default()
    })
}

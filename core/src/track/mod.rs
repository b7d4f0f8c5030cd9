//! Ship tracks from pixel detections: a multi-target tracker on the target surface (issue 16,
//! "Ship tracks"). Sans-IO, with explicit time: every detection carries the mid-exposure GPS
//! time of its frame's EO, and the same detections in the same order give the same tracks, bit
//! for bit (the recording replays them).
//!
//! # From a pixel to a measurement
//!
//! A [`Detection`] (frame, pixel, σ, the detector's id) is located on the configured surface
//! with its frame's EO ([`locate_detection`], the same ray and covariance as `?LOCATE`). The
//! located point's covariance is split in two, both from [`crate::locate::pixel_with_covariance`]:
//!
//! * the **common** part `Σc` — the located covariance with a zero pixel σ: the EO's pose error
//!   (POS position and attitude, mounting and gimbal), the camera's interior-orientation σ and
//!   the surface's height σ. These errors change slowly (POS errors are Gauss–Markov with τ of
//!   60–100 s; calibration and geoid errors are constant), so successive detections share them;
//! * the **independent** part `Ri` — the rest, `Σ − Σc`: the detection's pixel σ through the
//!   ray's Jacobian (the covariance is linear in the pixel variance).
//!
//! # The filter
//!
//! Each track runs a Kalman filter in its own local tangent frame (`georef::local::LocalFrame`
//! NED at its first detection; positions are N/E there) with the state
//! `[p_N, p_E, v_N, v_E, b_N, b_E]`: a **constant-velocity** target with white-acceleration
//! manoeuvre noise of spectral density `q` ([`TrackConfig::accel_psd_m2ps3`]; no IMM), and a
//! **bias state** `b`, the common error of the track's located detections, a first-order
//! Gauss–Markov process of time constant [`TrackConfig::bias_tau_s`] whose stationary
//! covariance is the current detection's `Σc` (plus [`TrackConfig::bias_sigma_m`]² for errors
//! the EO covariance does not carry). A detection measures `z = p + b + n` with `n ~ N(0, Ri)`.
//!
//! What this does: the sum `p + b` is known to the independent noise after a few detections,
//! but `p` alone never better than the bias, so the position σ stays at or above the common
//! floor however many detections are averaged, while the velocity (the bias hardly moves
//! within τ) is estimated from the independent part. A filter that fed `Σ` as if independent
//! ([`TrackConfig::bias_state`] = `false`) shrinks the position σ as 1/√n below the real error;
//! the tests show its NEES far outside the 95 % band where this one's is inside.
//!
//! The bias is per track: two ships seen in the same frames share most of their common error,
//! which this tracker does not exploit (their relative position is better than either σ says).
//!
//! # Association and track life
//!
//! Detections are taken one at a time, in time order. A detection is compared with every track
//! not yet updated in its frame, predicted to its time: the squared Mahalanobis distance of the
//! innovation (covariance `H P Hᵀ + Ri`) against the χ²(2) gate [`TrackConfig::gate_chi2`]. Among
//! the tracks inside the gate, one whose last detector id equals the detection's is preferred,
//! then a confirmed one, then the likeliest (the smallest `d² + ln det S`: sequential gated
//! nearest neighbour). The id is only a hint: outside the
//! gate it is ignored, and a changed id does not split a track. A detection no track takes
//! starts a tentative track. A tentative track is confirmed when it has been updated in `M` of
//! the `N` frames ("scans": frames with at least one detection) since its birth
//! ([`TrackConfig::confirm_m`] of [`TrackConfig::confirm_n`]), else deleted; a track of either
//! kind is deleted [`TrackConfig::coast_s`] after its last update. Only confirmed tracks are
//! reported ([`TrackReport`]): on each update, and as a `coasting` prediction at most once a
//! second while they miss frames.

mod filter;

use georef::camera::CameraModel;
use georef::ecef::{Ecef, Geodetic};
use georef::ellipsoid::Ellipsoid;
use georef::local::LocalFrame;
use georef::surface::TargetSurface;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::fusion::engine::ExposureEo;
use crate::locate::{LocateError, pixel_with_covariance};
use filter::CvBiasFilter;

/// The tracker's settings (`[track]` in the daemon's configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// Spectral density of the white acceleration of the constant-velocity model, m²/s³
    /// (manoeuvre noise). 0.2 follows a ship turning at 2–3°/s at 5–10 m/s within the gate.
    pub accel_psd_m2ps3: f64,
    /// Gate on the squared Mahalanobis distance of a detection to a track, χ²(2 dof):
    /// 13.82 = 99.9 % (9.21 = 99 %).
    pub gate_chi2: f64,
    /// Confirmation: updates needed…
    pub confirm_m: u32,
    /// …in this many scans from the track's birth (M of N, N ≤ 32).
    pub confirm_n: u32,
    /// A track is deleted this long after its last update, s.
    pub coast_s: f64,
    /// Time constant of the common (pose/mounting) error's Gauss–Markov process, s.
    pub bias_tau_s: f64,
    /// 1σ per horizontal axis of a common error the EO covariance does not carry (added to each
    /// detection's common part), m.
    pub bias_sigma_m: f64,
    /// Whether the common error is a bias state (`true`, the model of this module). `false`
    /// feeds each detection's full covariance as independent — the naive filter, overconfident
    /// as soon as the common error dominates; kept to show that in the tests.
    pub bias_state: bool,
    /// 1σ per axis of a new track's unknown velocity, m/s (15 m/s ≈ 29 kn).
    pub initial_speed_sigma_mps: f64,
    /// How many tracks are kept at most (a new tentative track beyond that is not started).
    pub max_tracks: usize,
}

impl Default for TrackConfig {
    fn default() -> Self {
        TrackConfig {
            accel_psd_m2ps3: 0.2,
            gate_chi2: 13.82,
            confirm_m: 3,
            confirm_n: 5,
            coast_s: 10.0,
            bias_tau_s: 80.0,
            bias_sigma_m: 0.0,
            bias_state: true,
            initial_speed_sigma_mps: 15.0,
            max_tracks: 256,
        }
    }
}

impl TrackConfig {
    /// The first setting out of its range: its name and why.
    pub fn invalid(&self) -> Option<(&'static str, &'static str)> {
        let pos = |x: f64| x.is_finite() && x >= 0.0;
        if !pos(self.accel_psd_m2ps3) {
            return Some(("accel_psd_m2ps3", "must be finite and ≥ 0"));
        }
        if !(self.gate_chi2.is_finite() && self.gate_chi2 > 0.0) {
            return Some(("gate_chi2", "must be finite and > 0"));
        }
        if self.confirm_n == 0 || self.confirm_n > 32 {
            return Some(("confirm_n", "must be 1 to 32"));
        }
        if self.confirm_m == 0 || self.confirm_m > self.confirm_n {
            return Some(("confirm_m", "must be 1 to confirm_n"));
        }
        if !(self.coast_s.is_finite() && self.coast_s > 0.0) {
            return Some(("coast_s", "must be finite and > 0"));
        }
        if self.bias_tau_s.is_nan() || self.bias_tau_s <= 0.0 {
            return Some(("bias_tau_s", "must be > 0 (inf: a constant bias)"));
        }
        if !pos(self.bias_sigma_m) {
            return Some(("bias_sigma_m", "must be finite and ≥ 0"));
        }
        if !(self.initial_speed_sigma_mps.is_finite() && self.initial_speed_sigma_mps > 0.0) {
            return Some(("initial_speed_sigma_mps", "must be finite and > 0"));
        }
        if self.max_tracks == 0 {
            return Some(("max_tracks", "must be ≥ 1"));
        }
        None
    }
}

/// A detector's pixel detection (`?DETECT`, the UDP input, `detections.jsonl`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Detection {
    /// Trigger-board frame counter of the exposure (as `?LOCATE`'s).
    pub frame: u64,
    /// The detector's object id (a hint), if it gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u64>,
    /// Pixel column (podd's convention: 0 = centre of the left column).
    pub u: f64,
    /// Pixel row (0 = centre of the top row).
    pub v: f64,
    /// 1σ of the detection in u and v, px.
    pub sigma_px: f64,
}

/// A detection located on the target surface, the tracker's input.
#[derive(Debug, Clone, PartialEq)]
pub struct LocatedDetection {
    /// The detection.
    pub detection: Detection,
    /// Mid-exposure GPS time of its frame, ns.
    pub gps_ns: i64,
    /// The located point, ECEF m.
    pub point_ecef_m: Vector3<f64>,
    /// Its full covariance in local NED at the point, m².
    pub cov_ned_m2: Matrix3<f64>,
    /// The part of it shared with other detections of nearby frames (pose, interior
    /// orientation, surface height: the covariance with a zero pixel σ), m².
    pub common_cov_ned_m2: Matrix3<f64>,
    /// The EO of the frame was degraded.
    pub degraded: bool,
}

/// Why a detection was not used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// It could not be located (pixel off the image, ray misses the surface…).
    #[error(transparent)]
    Locate(#[from] LocateError),
    /// Its σ is not a positive finite number of pixels.
    #[error("sigma_px {0} is not a positive finite number")]
    BadSigma(f64),
    /// Its pixel is not a finite number.
    #[error("pixel ({0}, {1}) is not finite")]
    BadPixel(f64, f64),
    /// It is older than a detection already processed (detections are taken in time order).
    #[error("detection at {gps_ns} ns is older than the tracker's time {tracker_ns} ns")]
    OutOfOrder {
        /// The detection's frame time, GPS ns.
        gps_ns: i64,
        /// The newest frame time processed, GPS ns.
        tracker_ns: i64,
    },
}

/// Locates `det` with its frame's EO `eo` on `surface` (the camera `camera` unless the EO has
/// its own interior orientation), splitting the covariance into its common and independent
/// parts (module docs).
pub fn locate_detection(
    camera: &CameraModel,
    surface: &dyn TargetSurface,
    eo: &ExposureEo,
    det: &Detection,
) -> Result<LocatedDetection, TrackError> {
    if !(det.sigma_px.is_finite() && det.sigma_px > 0.0) {
        return Err(TrackError::BadSigma(det.sigma_px));
    }
    if !(det.u.is_finite() && det.v.is_finite()) {
        return Err(TrackError::BadPixel(det.u, det.v));
    }
    let camera = &eo.camera_model(camera);
    if !camera.contains(det.u, det.v) {
        return Err(LocateError::OutsideImage {
            u_px: det.u,
            v_px: det.v,
            width_px: camera.width_px,
            height_px: camera.height_px,
        }
        .into());
    }
    let pose = eo.camera_pose();
    let cov = eo.covariance_matrix();
    let (_, full) =
        pixel_with_covariance(camera, &pose, &cov, surface, det.sigma_px, det.u, det.v)?;
    let (_, common) = pixel_with_covariance(camera, &pose, &cov, surface, 0.0, det.u, det.v)?;
    Ok(LocatedDetection {
        detection: *det,
        gps_ns: eo.exposure.mid_gps_ns.ns(),
        point_ecef_m: full.point_ecef_m,
        cov_ned_m2: full.covariance_ned_m2,
        common_cov_ned_m2: common.covariance_ned_m2,
        degraded: eo.flags.degraded,
    })
}

/// A track's state in its reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackState {
    /// Not yet confirmed (never reported).
    Tentative,
    /// Confirmed and updated by this report's detection.
    Confirmed,
    /// Confirmed, missing detections: the report is a prediction.
    Coasting,
}

/// podd `TRACK`: a confirmed track's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackReport {
    /// podd's track id (not the detector's).
    pub id: u64,
    /// Confirmed (updated now) or coasting (predicted).
    pub state: TrackState,
    /// GPS time of this state, ns.
    pub gps_ns: i64,
    /// GPS time of the last update, ns.
    pub last_update_gps_ns: i64,
    /// Frame of the last detection.
    pub frame: u64,
    /// The detector's id of the last detection, if it gave one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub det_id: Option<u64>,
    /// Latitude, deg.
    pub lat: f64,
    /// Longitude, deg.
    pub lon: f64,
    /// Ellipsoidal height (the surface's, where the last detection landed), m.
    #[serde(rename = "altHAE")]
    pub alt_hae: f64,
    /// Velocity north, east, m/s.
    pub vel_ne_mps: [f64; 2],
    /// Course over ground, deg from true north, [0, 360).
    pub course_deg: f64,
    /// 1σ of the course, deg (linearised; large at low speed).
    pub course_sigma_deg: f64,
    /// Speed over ground, m/s.
    pub speed_mps: f64,
    /// 1σ of the speed, m/s (linearised).
    pub speed_sigma_mps: f64,
    /// Position covariance, local north/east, m²: `[nn, ne, ee]`.
    pub cov_pos_ne_m2: [f64; 3],
    /// Velocity covariance, local north/east, m²/s²: `[nn, ne, ee]`.
    pub cov_vel_ne_m2: [f64; 3],
    /// Position–velocity cross covariance, m²/s: `[pN·vN, pN·vE, pE·vN, pE·vE]`.
    pub cov_pos_vel_ne_m2ps: [f64; 4],
    /// Time since the track's first detection, s.
    pub age_s: f64,
    /// Detections the track was updated with.
    pub detections: u64,
    /// The last detection's EO was degraded.
    pub degraded: bool,
}

/// Counters of a [`Tracker`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TrackStats {
    /// Detections processed.
    pub detections: u64,
    /// Detections that updated a track.
    pub associated: u64,
    /// Tracks started (tentative).
    pub started: u64,
    /// Tracks confirmed.
    pub confirmed: u64,
    /// Tracks deleted (tentative that failed M of N, or coasted out).
    pub deleted: u64,
    /// Detections refused as older than the tracker's time.
    pub out_of_order: u64,
}

#[derive(Debug, Clone)]
struct Track {
    id: u64,
    frame: LocalFrame,
    filter: CvBiasFilter,
    /// Time of the filter's state, GPS ns.
    t_ns: i64,
    born_ns: i64,
    /// Bit 0: updated in the current scan; bit k: k scans ago.
    history: u32,
    /// Scans since birth, the birth scan included.
    scans: u32,
    /// Scan index of the last update.
    updated_scan: u64,
    confirmed: bool,
    det_id: Option<u64>,
    last_frame: u64,
    /// Up of the last detection in the track frame, m.
    up_m: f64,
    /// Common covariance (N/E) of the last detection, m².
    common: Matrix2<f64>,
    detections: u64,
    degraded: bool,
    last_coast_report_ns: i64,
}

/// A measurement in a track's frame: N/E position, independent and common covariance, up.
struct Measured {
    z: Vector2<f64>,
    r: Matrix2<f64>,
    common: Matrix2<f64>,
    up_m: f64,
}

/// An association candidate: the track's index, its rank (same id, confirmed, cost), the
/// measurement in its frame and its prediction.
type Candidate = (usize, (bool, bool, f64), Measured, CvBiasFilter);

/// The multi-target tracker (module docs).
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackConfig,
    tracks: Vec<Track>,
    next_id: u64,
    /// Current scan: its frame, its time and its index.
    scan: Option<(u64, i64)>,
    scan_index: u64,
    stats: TrackStats,
}

const ELL: Ellipsoid = Ellipsoid::WGS84;
/// Coasting reports of a track are at most this often, ns.
const COAST_REPORT_EVERY_NS: i64 = 1_000_000_000;

impl Tracker {
    /// An empty tracker (the configuration is used as given: check [`TrackConfig::invalid`]).
    pub fn new(cfg: TrackConfig) -> Self {
        Self {
            cfg,
            tracks: Vec::new(),
            next_id: 1,
            scan: None,
            scan_index: 0,
            stats: TrackStats::default(),
        }
    }

    /// Its configuration.
    pub fn config(&self) -> &TrackConfig {
        &self.cfg
    }

    /// Its counters.
    pub fn stats(&self) -> TrackStats {
        self.stats
    }

    /// Tracks alive (tentative and confirmed).
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    /// Whether it has no tracks.
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// The confirmed tracks' states at their last update (no prediction).
    pub fn confirmed(&self) -> Vec<TrackReport> {
        self.tracks
            .iter()
            .filter(|t| t.confirmed)
            .map(|t| report(t, &t.filter, t.t_ns, TrackState::Confirmed))
            .collect()
    }

    /// Takes one located detection: a new scan if its frame is not the current one (tracks
    /// age, fail M of N or coast out), association, update or a new tentative track. Returns
    /// the reports it produced: the updated track's if it is confirmed, and coasting
    /// predictions of confirmed tracks that missed the last scan.
    pub fn process(&mut self, det: &LocatedDetection) -> Result<Vec<TrackReport>, TrackError> {
        let t_ns = det.gps_ns;
        let mut out = Vec::new();
        match self.scan {
            Some((_, scan_ns)) if t_ns < scan_ns => {
                self.stats.out_of_order += 1;
                return Err(TrackError::OutOfOrder { gps_ns: t_ns, tracker_ns: scan_ns });
            }
            Some((frame, _)) if frame == det.detection.frame => {}
            _ => self.open_scan(det.detection.frame, t_ns, &mut out),
        }
        self.stats.detections += 1;
        let scan = self.scan_index;
        // Association: the gated tracks, the detector's id preferred, else the nearest.
        // Ranked by: same detector id, confirmed, then the innovation's negative log-likelihood
        // d² + ln det S (d² alone would favour a vague new track over a settled one).
        let mut best: Option<Candidate> = None;
        for (i, tr) in self.tracks.iter().enumerate() {
            if tr.updated_scan == scan {
                continue;
            }
            let m = self.measure(&tr.frame, det);
            let pred = tr.filter.predicted(
                (t_ns - tr.t_ns) as f64 * 1e-9,
                self.cfg.accel_psd_m2ps3,
                self.cfg.bias_tau_s,
                &m.common,
            );
            let Some((_, s, d2)) = pred.innovation(&m.z, &m.r) else { continue };
            if d2 > self.cfg.gate_chi2 {
                continue;
            }
            let same_id = det.detection.id.is_some() && det.detection.id == tr.det_id;
            let key = (same_id, tr.confirmed, d2 + s.determinant().max(1e-300).ln());
            let better = match &best {
                None => true,
                Some((_, b, _, _)) => {
                    (key.0, key.1) > (b.0, b.1) || ((key.0, key.1) == (b.0, b.1) && key.2 < b.2)
                }
            };
            if better {
                best = Some((i, key, m, pred));
            }
        }
        if let Some((i, _, m, mut pred)) = best {
            if !pred.update(&m.z, &m.r) {
                return Ok(out);
            }
            self.stats.associated += 1;
            let (m_req, n_mask) = (self.cfg.confirm_m, window_mask(self.cfg.confirm_n));
            let tr = &mut self.tracks[i];
            tr.filter = pred;
            tr.t_ns = t_ns;
            tr.history |= 1;
            tr.updated_scan = scan;
            tr.det_id = det.detection.id;
            tr.last_frame = det.detection.frame;
            tr.up_m = m.up_m;
            tr.common = m.common;
            tr.detections += 1;
            tr.degraded = det.degraded;
            if !tr.confirmed && (tr.history & n_mask).count_ones() >= m_req {
                tr.confirmed = true;
                self.stats.confirmed += 1;
            }
            if tr.confirmed {
                out.push(report(tr, &tr.filter, t_ns, TrackState::Confirmed));
            }
        } else if self.tracks.len() < self.cfg.max_tracks {
            let origin = ELL.ecef_to_geodetic(&Ecef::from_vector(&det.point_ecef_m));
            let frame = LocalFrame::new(ELL, Geodetic { height_m: 0.0, ..origin });
            let m = self.measure(&frame, det);
            let filter =
                CvBiasFilter::start(m.z, &m.r, &m.common, self.cfg.initial_speed_sigma_mps);
            let confirmed = self.cfg.confirm_m <= 1;
            let tr = Track {
                id: self.next_id,
                frame,
                filter,
                t_ns,
                born_ns: t_ns,
                history: 1,
                scans: 1,
                updated_scan: scan,
                confirmed,
                det_id: det.detection.id,
                last_frame: det.detection.frame,
                up_m: m.up_m,
                common: m.common,
                detections: 1,
                degraded: det.degraded,
                last_coast_report_ns: t_ns,
            };
            self.next_id += 1;
            self.stats.started += 1;
            if confirmed {
                self.stats.confirmed += 1;
                out.push(report(&tr, &tr.filter, t_ns, TrackState::Confirmed));
            }
            self.tracks.push(tr);
        }
        Ok(out)
    }

    /// A new scan at `frame`, `t_ns`: histories shift, tentative tracks past N scans without
    /// M updates and tracks `coast_s` past their last update are deleted, confirmed tracks that
    /// missed the closed scan report a coasting prediction (at most once a second).
    fn open_scan(&mut self, frame: u64, t_ns: i64, out: &mut Vec<TrackReport>) {
        let had_scan = self.scan.is_some();
        self.scan = Some((frame, t_ns));
        self.scan_index += if had_scan { 1 } else { 0 };
        let coast_ns = (self.cfg.coast_s * 1e9) as i64;
        let n = self.cfg.confirm_n;
        let before = self.tracks.len();
        self.tracks.retain(|tr| t_ns - tr.t_ns <= coast_ns && (tr.confirmed || tr.scans < n));
        self.stats.deleted += (before - self.tracks.len()) as u64;
        let (q, tau, bias) = (self.cfg.accel_psd_m2ps3, self.cfg.bias_tau_s, self.cfg.bias_state);
        for tr in &mut self.tracks {
            tr.history <<= 1;
            tr.scans = tr.scans.saturating_add(1);
            // Missed the scan just closed (index − 1).
            let missed = tr.updated_scan + 1 < self.scan_index;
            if tr.confirmed && missed && t_ns - tr.last_coast_report_ns >= COAST_REPORT_EVERY_NS {
                let common = if bias { tr.common } else { Matrix2::zeros() };
                let pred = tr.filter.predicted((t_ns - tr.t_ns) as f64 * 1e-9, q, tau, &common);
                out.push(report(tr, &pred, t_ns, TrackState::Coasting));
                tr.last_coast_report_ns = t_ns;
            }
        }
    }

    /// `det` in `frame`: N/E, the independent and common covariances (rotated from the point's
    /// NED to the frame's), the up coordinate.
    fn measure(&self, frame: &LocalFrame, det: &LocatedDetection) -> Measured {
        let p = frame.ecef_to_ned(&Ecef::from_vector(&det.point_ecef_m));
        let (lat, lon, _) = georef::ecef::ecef_to_geodetic(&ELL, &det.point_ecef_m);
        let ned_pt_from_ecef = georef::local::rotation_ecef_to_ned(lat, lon);
        let rot = frame.rotation_ecef_to_ned() * ned_pt_from_ecef.transpose();
        let full = rot * det.cov_ned_m2 * rot.transpose();
        let common3 = rot * det.common_cov_ned_m2 * rot.transpose();
        let extra = self.cfg.bias_sigma_m * self.cfg.bias_sigma_m;
        let full2 = full.fixed_view::<2, 2>(0, 0).into_owned() + Matrix2::identity() * extra;
        let mut common =
            common3.fixed_view::<2, 2>(0, 0).into_owned() + Matrix2::identity() * extra;
        // The independent part, kept positive definite against rounding.
        let mut r = full2 - common;
        r = (r + r.transpose()) * 0.5;
        let floor = 1e-6 * full2.trace().max(1e-12);
        if r.determinant() <= floor * floor || r[(0, 0)] <= 0.0 {
            r += Matrix2::identity() * floor;
        }
        if !self.cfg.bias_state {
            r = full2;
            common = Matrix2::zeros();
        }
        Measured { z: Vector2::new(p.north_m, p.east_m), r, common, up_m: -p.down_m }
    }
}

fn window_mask(n: u32) -> u32 {
    if n >= 32 { u32::MAX } else { (1u32 << n) - 1 }
}

/// The report of `tr` with the filter state `f` at `t_ns`.
fn report(tr: &Track, f: &CvBiasFilter, t_ns: i64, state: TrackState) -> TrackReport {
    let p = f.position();
    let v = f.velocity();
    let g = tr.frame.ned_to_geodetic(&georef::local::Ned {
        north_m: p.x,
        east_m: p.y,
        down_m: -tr.up_m,
    });
    let pc = f.position_cov();
    let vc = f.velocity_cov();
    let speed = v.norm();
    let course = v.y.atan2(v.x).to_degrees().rem_euclid(360.0);
    let (speed_sigma, course_sigma) = speed_course_sigma(&v, &vc);
    TrackReport {
        id: tr.id,
        state,
        gps_ns: t_ns,
        last_update_gps_ns: tr.t_ns,
        frame: tr.last_frame,
        det_id: tr.det_id,
        lat: g.lat_deg(),
        lon: g.lon_deg(),
        alt_hae: g.height_m,
        vel_ne_mps: [v.x, v.y],
        course_deg: if course >= 360.0 { 0.0 } else { course },
        course_sigma_deg: course_sigma,
        speed_mps: speed,
        speed_sigma_mps: speed_sigma,
        cov_pos_ne_m2: [pc[(0, 0)], pc[(0, 1)], pc[(1, 1)]],
        cov_vel_ne_m2: [vc[(0, 0)], vc[(0, 1)], vc[(1, 1)]],
        cov_pos_vel_ne_m2ps: [f.p[(0, 2)], f.p[(0, 3)], f.p[(1, 2)], f.p[(1, 3)]],
        age_s: (t_ns - tr.born_ns) as f64 * 1e-9,
        detections: tr.detections,
        degraded: tr.degraded,
    }
}

/// `r`'s state predicted to `t_ns` by the tracker's constant-velocity model with white
/// acceleration of spectral density `accel_psd_m2ps3` (m²/s³, [`TrackConfig::accel_psd_m2ps3`]):
/// the position moved by `v·dt` in the local north/east plane at the report's point (its
/// ellipsoidal height kept: the surface's), the covariance of `[p_N, p_E, v_N, v_E]` propagated
/// as `F P Fᵀ + Q`. The bias state of the filter does not enter: the report's position
/// covariance is already the marginal one, and the bias evolves on its own. Velocity, course
/// and speed are unchanged (their σ grow with `Q`), `gps_ns` and `age_s` follow `t_ns`; the
/// rest (state, last update, detections) is the report's. `t_ns` at or before the report's
/// time gives the report as it is (the model does not run backwards).
pub fn predict_report(r: &TrackReport, t_ns: i64, accel_psd_m2ps3: f64) -> TrackReport {
    let dt = (t_ns - r.gps_ns) as f64 * 1e-9;
    if dt <= 0.0 {
        return r.clone();
    }
    let origin = LocalFrame::new(ELL, Geodetic::from_degrees(r.lat, r.lon, r.alt_hae));
    let g = origin.ned_to_geodetic(&georef::local::Ned {
        north_m: r.vel_ne_mps[0] * dt,
        east_m: r.vel_ne_mps[1] * dt,
        down_m: 0.0,
    });
    let (_, p) = report_state_ne(r, &origin);
    let mut f = nalgebra::Matrix4::identity();
    f[(0, 2)] = dt;
    f[(1, 3)] = dt;
    let q = accel_psd_m2ps3;
    let (q11, q12, q22) = (q * dt.powi(3) / 3.0, q * dt * dt / 2.0, q * dt);
    let mut qm = nalgebra::Matrix4::zeros();
    for a in 0..2 {
        qm[(a, a)] = q11;
        qm[(a, a + 2)] = q12;
        qm[(a + 2, a)] = q12;
        qm[(a + 2, a + 2)] = q22;
    }
    let p = f * p * f.transpose() + qm;
    let p = (p + p.transpose()) * 0.5;
    let vc = Matrix2::new(p[(2, 2)], p[(2, 3)], p[(3, 2)], p[(3, 3)]);
    let v = Vector2::new(r.vel_ne_mps[0], r.vel_ne_mps[1]);
    let (speed_sigma, course_sigma) = speed_course_sigma(&v, &vc);
    TrackReport {
        gps_ns: t_ns,
        lat: g.lat_deg(),
        lon: g.lon_deg(),
        alt_hae: r.alt_hae,
        course_sigma_deg: course_sigma,
        speed_sigma_mps: speed_sigma,
        cov_pos_ne_m2: [p[(0, 0)], p[(0, 1)], p[(1, 1)]],
        cov_vel_ne_m2: [p[(2, 2)], p[(2, 3)], p[(3, 3)]],
        cov_pos_vel_ne_m2ps: [p[(0, 2)], p[(0, 3)], p[(1, 2)], p[(1, 3)]],
        age_s: r.age_s + dt,
        ..r.clone()
    }
}

/// The N/E position and velocity of a report in the local frame of `origin`, and the 4×4
/// covariance of `[p_N, p_E, v_N, v_E]` (for a NEES against truth; `origin` near the track, the
/// frames' rotation difference neglected).
pub fn report_state_ne(r: &TrackReport, origin: &LocalFrame) -> ([f64; 4], nalgebra::Matrix4<f64>) {
    let p = origin.geodetic_to_ned(&Geodetic::from_degrees(r.lat, r.lon, r.alt_hae));
    let c = &r.cov_pos_ne_m2;
    let w = &r.cov_vel_ne_m2;
    let mut m = nalgebra::Matrix4::zeros();
    m[(0, 0)] = c[0];
    m[(0, 1)] = c[1];
    m[(1, 0)] = c[1];
    m[(1, 1)] = c[2];
    m[(2, 2)] = w[0];
    m[(2, 3)] = w[1];
    m[(3, 2)] = w[1];
    m[(3, 3)] = w[2];
    let x = &r.cov_pos_vel_ne_m2ps;
    for (k, (i, j)) in [(0, 2), (0, 3), (1, 2), (1, 3)].into_iter().enumerate() {
        m[(i, j)] = x[k];
        m[(j, i)] = x[k];
    }
    ([p.north_m, p.east_m, r.vel_ne_mps[0], r.vel_ne_mps[1]], m)
}

/// A detection as the daemon records it on `/detect`, at the host time it was taken: replay
/// locates it again against the view of the EOs it had (`eo_seq`, as [`crate::locate::LocateRecord`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetectRecord {
    /// The detection.
    pub detection: Detection,
    /// EOs the store had received when it was taken.
    pub eo_seq: u64,
    /// Whether it was located (and given to the tracker).
    pub located: bool,
}

/// The reports a tracker configured `cfg` gives for the recorded detections `records`, each
/// located against the last `keep` of the first `eo_seq` of `eos` ([`crate::locate::find_in_prefix`])
/// as the live daemon did: replay rebuilds `/track` from `/detect` with it.
pub fn replay_tracks(
    cfg: &TrackConfig,
    camera: &CameraModel,
    surface: &dyn TargetSurface,
    eos: &[ExposureEo],
    keep: usize,
    records: &[DetectRecord],
) -> Vec<TrackReport> {
    let mut tracker = Tracker::new(cfg.clone());
    let mut out = Vec::new();
    for r in records.iter().filter(|r| r.located) {
        let Some(eo) = crate::locate::find_in_prefix(eos, r.eo_seq, keep, r.detection.frame) else {
            continue;
        };
        if let Ok(l) = locate_detection(camera, surface, eo, &r.detection)
            && let Ok(mut reps) = tracker.process(&l)
        {
            out.append(&mut reps);
        }
    }
    out
}

/// σ of the speed (m/s) and of the course (deg, at most 180) of a N/E velocity `v` with
/// covariance `vc`, to first order; a ship at rest has no course (180°) and the speed σ of the
/// whole covariance.
fn speed_course_sigma(v: &Vector2<f64>, vc: &Matrix2<f64>) -> (f64, f64) {
    let speed = v.norm();
    if speed > 0.0 {
        let js = v / speed;
        let jc = Vector2::new(-v.y, v.x) / (speed * speed);
        (
            (js.transpose() * vc * js)[(0, 0)].max(0.0).sqrt(),
            (jc.transpose() * vc * jc)[(0, 0)].max(0.0).sqrt().to_degrees().min(180.0),
        )
    } else {
        (vc.trace().max(0.0).sqrt(), 180.0)
    }
}

#[cfg(test)]
mod tests;

//! Ship tracks offline: a `podsim emit` folder's `detections.jsonl` (one detection per line,
//! `{"frame":N,"id":K,"u":U,"v":V,"sigma_px":S}`, podd's pixel convention) located with the
//! replayed EOs and run through podd's tracker ([`podd_core::track`]) in file order, then
//! compared with `truth/ships.csv` (one row per frame and ship: `frame, mid_gps_ns, ship_id,
//! lat_deg, lon_deg, h_m, …, vel_n_mps, vel_e_mps, course_deg, speed_mps, …`).
//!
//! Every confirmed report (not the coasting predictions) of a track at least
//! [`SETTLED_S`] old is compared with the truth of the nearest ship at the report's frame:
//! horizontal position (north/east at the ship), speed, course and the NEES of the 4-D state
//! `[p_N, p_E, v_N, v_E]`. The single-frame figure is every located detection against the
//! nearest ship at its frame (false alarms far from every ship, beyond
//! [`SINGLE_FRAME_MATCH_M`], left out).

use std::collections::HashMap;
use std::path::Path;

use georef::camera::CameraModel;
use georef::ecef::Geodetic;
use georef::ellipsoid::Ellipsoid;
use georef::local::LocalFrame;
use georef::surface::TargetSurface;
use nalgebra::Vector4;
use podd_core::fusion::engine::ExposureEo;
use podd_core::track::{
    Detection, TrackConfig, TrackReport, TrackState, Tracker, locate_detection, report_state_ne,
};

use crate::replay::{Csv, ReplayError, read};

/// Reports of tracks younger than this are not scored (the filter settles), s.
pub const SETTLED_S: f64 = 5.0;
/// A located detection farther than this from every ship is a false alarm, not scored, m.
pub const SINGLE_FRAME_MATCH_M: f64 = 100.0;

/// The tracking figures of a run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackFigures {
    /// Detections read.
    pub detections: usize,
    /// Detections located (their frame's EO found, the pixel on the image and the surface).
    pub located: usize,
    /// Distinct confirmed tracks.
    pub tracks: usize,
    /// Confirmed reports scored.
    pub scored: usize,
    /// Single-frame horizontal RMSE of the located detections, m.
    pub single_frame_rmse_m: f64,
    /// Their mean predicted horizontal σ (√ of the mean N + E variance), m.
    pub single_frame_sigma_m: f64,
    /// Track horizontal position RMSE, m.
    pub position_rmse_m: f64,
    /// Track predicted horizontal σ (√ of the mean N + E variance), m.
    pub position_sigma_m: f64,
    /// Speed RMSE, m/s.
    pub speed_rmse_mps: f64,
    /// Course RMSE, deg (errors wrapped to ±180°).
    pub course_rmse_deg: f64,
    /// Mean NEES of `[p_N, p_E, v_N, v_E]` (4 for an honest filter).
    pub nees_mean: f64,
    /// Per ship id, the distinct confirmed tracks that followed it (a settled report within
    /// [`SINGLE_FRAME_MATCH_M`] of it, nearer than any other ship): 1 when a gap, an id switch
    /// or a false alarm split nothing.
    pub tracks_per_ship: std::collections::BTreeMap<u64, usize>,
    /// Confirmed tracks none of whose settled reports came within [`SINGLE_FRAME_MATCH_M`] of a
    /// ship: tracks of false alarms.
    pub false_tracks: usize,
}

impl TrackFigures {
    /// One line for the rig's report.
    pub fn line(&self) -> String {
        format!(
            "tracks: {} detections ({} located), {} confirmed tracks, {} reports scored (age ≥ {SETTLED_S} s): \
             single frame RMSE {:.2} m (σ {:.2}); track position RMSE {:.2} m (σ {:.2}), speed RMSE \
             {:.3} m/s ({:.3} kn), course RMSE {:.2}°, mean NEES {:.2} (4 dof); tracks per ship \
             {:?}, false tracks {}",
            self.detections,
            self.located,
            self.tracks,
            self.scored,
            self.single_frame_rmse_m,
            self.single_frame_sigma_m,
            self.position_rmse_m,
            self.position_sigma_m,
            self.speed_rmse_mps,
            self.speed_rmse_mps * 3600.0 / 1852.0,
            self.course_rmse_deg,
            self.nees_mean,
            self.tracks_per_ship,
            self.false_tracks
        )
    }
}

/// One ship's truth at one frame.
#[derive(Debug, Clone, Copy)]
struct ShipTruth {
    ship_id: u64,
    lat_deg: f64,
    lon_deg: f64,
    h_m: f64,
    vel_n_mps: f64,
    vel_e_mps: f64,
    speed_mps: f64,
    course_deg: f64,
}

fn load_truth(path: &Path) -> Result<HashMap<u64, Vec<ShipTruth>>, ReplayError> {
    let csv = Csv::load(path)?;
    let c = |n: &str| csv.col(n);
    let (fr, la, lo, h) = (c("frame")?, c("lat_deg")?, c("lon_deg")?, c("h_m")?);
    let (vn, ve, sp, co) = (c("vel_n_mps")?, c("vel_e_mps")?, c("speed_mps")?, c("course_deg")?);
    let id = c("ship_id")?;
    let mut by_frame: HashMap<u64, Vec<ShipTruth>> = HashMap::new();
    for row in &csv.rows {
        by_frame.entry(csv.get(row, fr)?).or_default().push(ShipTruth {
            ship_id: csv.get(row, id)?,
            lat_deg: csv.get(row, la)?,
            lon_deg: csv.get(row, lo)?,
            h_m: csv.get(row, h)?,
            vel_n_mps: csv.get(row, vn)?,
            vel_e_mps: csv.get(row, ve)?,
            speed_mps: csv.get(row, sp)?,
            course_deg: csv.get(row, co)?,
        });
    }
    Ok(by_frame)
}

/// The detections of `path`, one JSON object a line (blank lines skipped).
pub fn load_detections(path: &Path) -> Result<Vec<Detection>, ReplayError> {
    let text = String::from_utf8_lossy(&read(path)?).into_owned();
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        out.push(serde_json::from_str(l).map_err(|e| ReplayError::Csv {
            path: path.into(),
            line: i + 1,
            what: e.to_string(),
        })?);
    }
    Ok(out)
}

/// The mean ellipsoidal height of the ships in `dir/truth/ships.csv`, m: the rig's sea surface
/// (the scenario's; a pod is given it by `[target]`). `None` without the file.
pub fn truth_sea_height_m(dir: &Path) -> Result<Option<f64>, ReplayError> {
    let path = dir.join("truth").join("ships.csv");
    if !path.exists() {
        return Ok(None);
    }
    let t = load_truth(&path)?;
    let hs: Vec<f64> = t.values().flatten().map(|s| s.h_m).collect();
    Ok((!hs.is_empty()).then(|| hs.iter().sum::<f64>() / hs.len() as f64))
}

/// The nearest truth of `ships` to (`lat_deg`, `lon_deg`), its frame and distance (m).
fn nearest(
    ships: &[ShipTruth],
    lat_deg: f64,
    lon_deg: f64,
) -> Option<(ShipTruth, LocalFrame, f64)> {
    ships
        .iter()
        .map(|s| {
            let f = LocalFrame::new(
                Ellipsoid::WGS84,
                Geodetic::from_degrees(s.lat_deg, s.lon_deg, s.h_m),
            );
            let p = f.geodetic_to_ned(&Geodetic::from_degrees(lat_deg, lon_deg, s.h_m));
            (*s, f, p.north_m.hypot(p.east_m))
        })
        .min_by(|a, b| a.2.total_cmp(&b.2))
}

/// Tracks from `dir/detections.jsonl` against `eos` (by frame), scored against
/// `dir/truth/ships.csv`. `None` when the folder has no detections.
pub fn evaluate_tracks(
    dir: &Path,
    eos: &[ExposureEo],
    camera: &CameraModel,
    surface: &dyn TargetSurface,
    cfg: &TrackConfig,
) -> Result<Option<TrackFigures>, ReplayError> {
    let path = dir.join("detections.jsonl");
    if !path.exists() {
        return Ok(None);
    }
    let dets = load_detections(&path)?;
    let truth = load_truth(&dir.join("truth").join("ships.csv"))?;
    let by_frame: HashMap<u64, &ExposureEo> = eos.iter().map(|e| (e.exposure.frame, e)).collect();
    let mut tracker = Tracker::new(cfg.clone());
    let mut fig = TrackFigures { detections: dets.len(), ..TrackFigures::default() };
    let (mut n1, mut se1, mut var1) = (0.0, 0.0, 0.0);
    let mut reports: Vec<TrackReport> = Vec::new();
    for d in &dets {
        let Some(eo) = by_frame.get(&d.frame) else { continue };
        let Ok(l) = locate_detection(camera, surface, eo, d) else { continue };
        fig.located += 1;
        if let Some(ships) = truth.get(&d.frame) {
            let (lat, lon, _) = georef::ecef::ecef_to_geodetic(&Ellipsoid::WGS84, &l.point_ecef_m);
            if let Some((_, _, dist)) = nearest(ships, lat.to_degrees(), lon.to_degrees())
                && dist < SINGLE_FRAME_MATCH_M
            {
                n1 += 1.0;
                se1 += dist * dist;
                var1 += l.cov_ned_m2[(0, 0)] + l.cov_ned_m2[(1, 1)];
            }
        }
        if let Ok(mut r) = tracker.process(&l) {
            reports.append(&mut r);
        }
    }
    score_reports(&reports, &truth, &mut fig);
    let rms = |s: f64, k: f64| if k > 0.0 { (s / k).sqrt() } else { f64::NAN };
    fig.single_frame_rmse_m = rms(se1, n1);
    fig.single_frame_sigma_m = rms(var1, n1);
    Ok(Some(fig))
}

/// A tracker's reports (the live daemon's `TRACK`s, or [`evaluate_tracks`]' own run) scored
/// against a truth folder's `ships.csv`: the track figures of [`TrackFigures`] (the
/// single-frame ones, which need the detections, left at 0).
pub fn score_track_reports(
    reports: &[TrackReport],
    ships_csv: &Path,
) -> Result<TrackFigures, ReplayError> {
    let truth = load_truth(ships_csv)?;
    let mut fig = TrackFigures::default();
    score_reports(reports, &truth, &mut fig);
    Ok(fig)
}

/// Fills the track figures of `fig` from `reports` against `truth` (by frame).
fn score_reports(
    reports: &[TrackReport],
    truth: &HashMap<u64, Vec<ShipTruth>>,
    fig: &mut TrackFigures,
) {
    let mut ids: Vec<u64> = reports.iter().map(|r| r.id).collect();
    ids.sort_unstable();
    ids.dedup();
    fig.tracks = ids.len();
    let (mut n, mut se_p, mut var_p, mut se_v, mut se_c, mut nees) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut followed: std::collections::BTreeMap<u64, std::collections::BTreeSet<u64>> =
        std::collections::BTreeMap::new();
    let mut on_a_ship: std::collections::BTreeSet<u64> = std::collections::BTreeSet::new();
    let mut settled: std::collections::BTreeSet<u64> = std::collections::BTreeSet::new();
    for r in reports.iter().filter(|r| r.state == TrackState::Confirmed && r.age_s >= SETTLED_S) {
        settled.insert(r.id);
        let Some(ships) = truth.get(&r.frame) else { continue };
        let Some((s, frame, dist)) = nearest(ships, r.lat, r.lon) else { continue };
        if dist >= SINGLE_FRAME_MATCH_M {
            continue;
        }
        on_a_ship.insert(r.id);
        followed.entry(s.ship_id).or_default().insert(r.id);
        let (x, c) = report_state_ne(r, &frame);
        let e = Vector4::new(x[0], x[1], x[2] - s.vel_n_mps, x[3] - s.vel_e_mps);
        let Some(ci) = c.try_inverse() else { continue };
        n += 1.0;
        se_p += dist * dist;
        var_p += c[(0, 0)] + c[(1, 1)];
        se_v += (r.speed_mps - s.speed_mps).powi(2);
        se_c += ((r.course_deg - s.course_deg + 540.0).rem_euclid(360.0) - 180.0).powi(2);
        nees += (e.transpose() * ci * e)[(0, 0)];
    }
    fig.scored = n as usize;
    fig.tracks_per_ship = followed.into_iter().map(|(k, v)| (k, v.len())).collect();
    fig.false_tracks = settled.difference(&on_a_ship).count();
    let rms = |s: f64, k: f64| if k > 0.0 { (s / k).sqrt() } else { f64::NAN };
    fig.position_rmse_m = rms(se_p, n);
    fig.position_sigma_m = rms(var_p, n);
    fig.speed_rmse_mps = rms(se_v, n);
    fig.course_rmse_deg = rms(se_c, n);
    fig.nees_mean = if n > 0.0 { nees / n } else { f64::NAN };
}

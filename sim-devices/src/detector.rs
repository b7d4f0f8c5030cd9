//! The video detector emulator and the ships' truth per exposure.
//!
//! Per exposure, each ship ([`crate::ships`]) is projected at the exposure's mid-time through
//! the true camera pose and lens, exactly as the control points' observations are
//! ([`crate::truth`]): [`ship_views`]. A ship is *in the image* when the projection exists
//! (in front of the camera, inside the lens model's fold), lies on the sensor, and the camera is
//! above the ship's horizon (above the tangent plane of the sea surface at the ship; the surface
//! is convex, so this is exact).
//!
//! The [`Detector`] (`[detector]`) then, per exposure, with its own random stream:
//! 1. for each ship in the image, in scenario order: its detector id changes to a fresh id with
//!    `id_switch_prob` (a ship gets its first id, a fresh one, the first time it is in the
//!    image); it is detected with `p_detect`, at the true pixel + N(0, `sigma_px`²) per axis;
//!    a detection whose noisy pixel falls off the sensor is dropped;
//! 2. Poisson(`false_alarms_per_frame`) false alarms, uniform over the sensor, each with a fresh
//!    id.
//!
//! The draws are made for every exposure; the frame's output is then dropped when the exposure
//! was missed (`missing_triggers`: nothing was exposed) or its output time falls in a
//! `detector_silent` fault, so a fault never changes the other frames' detections. Fresh ids
//! count up from 1 and are never reused; they are not the scenario's ship ids.
//!
//! Output time: the exposure's end (strobe + exposure length) + `latency_ms` + U(0,
//! `latency_jitter_ms`). Pixels of the output are in podd's convention (pixel (0, 0) = the
//! centre of the top-left pixel: podsim's corner-origin pixel − ½); the truth files keep
//! podsim's convention (`TRUTH.md`).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use nalgebra::{Vector2, Vector3};
use rand::{Rng, rngs::StdRng};
use rand_distr::{Distribution, Poisson, StandardNormal};

use crate::camera::CameraModel;
use crate::devices::trigger::Exposure;
use crate::faults::FaultSchedule;
use crate::scenario::{DetectorSpec, FaultKind};
use crate::ships::ShipState;
use crate::world::World;

/// Header of `truth/ships.csv`.
pub const SHIPS_HEADER: &str = "frame,mid_gps_ns,ship_id,lat_deg,lon_deg,h_m,north_m,east_m,vel_n_mps,vel_e_mps,course_deg,speed_mps,in_image,u_px,v_px";
/// Header of `truth/detections.csv`.
pub const DETECTIONS_HEADER: &str = "frame,det_id,ship_id,u_px,v_px";
/// Header of `detections.times.csv`.
pub const DETECTION_TIMES_HEADER: &str = "line,frame,ready_gps_ns,ready_host_ns";

/// One ship as one exposure sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShipView {
    /// The ship's true state at the exposure's mid-time.
    pub state: ShipState,
    /// Its true pixel (podsim's corner-origin convention), when it projects.
    pub uv_px: Option<Vector2<f64>>,
    /// Whether it is in the image (projects onto the sensor, above the camera's horizon).
    pub in_image: bool,
}

/// Every ship of `world` seen at GPS time `gps_ns` through the interior orientation `camera`.
pub fn ship_views(world: &World, gps_ns: i64, camera: &CameraModel) -> Vec<ShipView> {
    if world.ships.is_empty() {
        return Vec::new();
    }
    let pose = world.truth(gps_ns).camera;
    world
        .ships
        .iter()
        .map(|ship| {
            let state = ship.state(gps_ns - world.start_gps_ns);
            let up = -(state.geodetic.r_ecef_ned() * Vector3::z());
            let above_horizon = (pose.centre_ecef_m - state.ecef_m).dot(&up) > 0.0;
            let uv_px = pose.project(camera, &state.ecef_m);
            let in_image = above_horizon && uv_px.is_some_and(|uv| camera.in_image(&uv));
            ShipView { state, uv_px, in_image }
        })
        .collect()
}

/// One detection the detector outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// The detector's id (fresh ids from 1; switches give a ship a new one).
    pub det_id: u64,
    /// The scenario's ship id; `None` for a false alarm.
    pub ship_id: Option<u32>,
    /// Detected pixel, podd's convention (centre of the top-left pixel = (0, 0)), px.
    pub u_px: f64,
    /// Same, v.
    pub v_px: f64,
    /// The ship's true pixel, podsim's convention (`None` for a false alarm).
    pub true_uv_px: Option<Vector2<f64>>,
}

/// The detector's output for one exposure.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameDetections {
    /// Frame number: the exposure index (`truth/exposures.csv`), the number podd's EOs carry.
    pub frame: u64,
    /// GPS time the detector outputs them, ns.
    pub ready_gps_ns: i64,
    /// The detections (ships in scenario order, then false alarms).
    pub detections: Vec<Detection>,
    /// The σ the detector states, px.
    pub sigma_px: f64,
}

impl FrameDetections {
    /// The JSON object of detection `k` as the detector sends it:
    /// `{"frame":N,"id":K,"u":U,"v":V,"sigma_px":S}`.
    pub fn json(&self, k: usize) -> String {
        let d = &self.detections[k];
        format!(
            "{{\"frame\":{},\"id\":{},\"u\":{:.4},\"v\":{:.4},\"sigma_px\":{}}}",
            self.frame, d.det_id, d.u_px, d.v_px, self.sigma_px
        )
    }
}

/// The detector emulator.
#[derive(Debug, Clone)]
pub struct Detector {
    spec: DetectorSpec,
    rng: StdRng,
    /// Current detector id per ship (`world.ships` order); `None` before it was first seen.
    ids: Vec<Option<u64>>,
    next_id: u64,
    poisson: Option<Poisson<f64>>,
}

impl Detector {
    /// The detector of `world`'s scenario (`None` without `[detector]`), drawing from `rng`.
    pub fn new(world: &World, rng: StdRng) -> Option<Self> {
        let spec = world.scenario.detector.clone()?;
        let poisson = Poisson::new(spec.false_alarms_per_frame).ok();
        Some(Self { rng, ids: vec![None; world.ships.len()], next_id: 1, poisson, spec })
    }

    fn fresh(&mut self) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        id
    }

    /// The output for exposure `e` whose ships are `views` (from [`ship_views`] at its
    /// mid-time through `camera`); `None` when the exposure was missed or the detector is
    /// silent at its output time.
    pub fn exposure(
        &mut self,
        e: &Exposure,
        views: &[ShipView],
        camera: &CameraModel,
        faults: &FaultSchedule,
    ) -> Option<FrameDetections> {
        let sigma = self.spec.sigma_px;
        let mut detections = Vec::new();
        for (k, v) in views.iter().enumerate() {
            let Some(uv) = v.uv_px.filter(|_| v.in_image) else { continue };
            let switch = self.rng.random::<f64>() < self.spec.id_switch_prob;
            if switch || self.ids[k].is_none() {
                self.ids[k] = Some(self.fresh());
            }
            let detected = self.rng.random::<f64>() < self.spec.p_detect;
            let du: f64 = self.rng.sample(StandardNormal);
            let dv: f64 = self.rng.sample(StandardNormal);
            let noisy = Vector2::new(uv.x + sigma * du, uv.y + sigma * dv);
            if detected && camera.in_image(&noisy) {
                detections.push(Detection {
                    det_id: self.ids[k].unwrap_or_default(),
                    ship_id: Some(v.state.id),
                    u_px: noisy.x - 0.5,
                    v_px: noisy.y - 0.5,
                    true_uv_px: Some(uv),
                });
            }
        }
        let n_false = match &self.poisson {
            Some(p) => p.sample(&mut self.rng) as u64,
            None => 0,
        };
        for _ in 0..n_false {
            let u = self.rng.random::<f64>() * camera.width_px;
            let v = self.rng.random::<f64>() * camera.height_px;
            let det_id = self.fresh();
            detections.push(Detection {
                det_id,
                ship_id: None,
                u_px: u - 0.5,
                v_px: v - 0.5,
                true_uv_px: None,
            });
        }
        let jitter_ms = self.rng.random::<f64>() * self.spec.latency_jitter_ms;
        let ready_gps_ns = e.start_gps_ns
            + e.exposure_ns
            + ((self.spec.latency_ms + jitter_ms) * 1e6).round() as i64;
        if e.missed || faults.active(FaultKind::DetectorSilent, None, ready_gps_ns).is_some() {
            return None;
        }
        Some(FrameDetections { frame: e.index, ready_gps_ns, detections, sigma_px: sigma })
    }
}

fn create(path: &Path, header: &str) -> std::io::Result<BufWriter<File>> {
    let mut w = BufWriter::new(File::create(path)?);
    writeln!(w, "{header}")?;
    Ok(w)
}

/// The detector with its three files: `truth/detections.csv`, `detections.jsonl`,
/// `detections.times.csv`.
type DetectorFiles = (Detector, BufWriter<File>, BufWriter<File>, BufWriter<File>);

/// Writers of the ships' truth and the detector's output, shared by `emit` and `run`: in
/// `truth_dir` `ships.csv` (with `[[ships]]`) and `detections.csv` (with `[detector]`); in
/// `output_dir` `detections.jsonl` and `detections.times.csv` (with `[detector]`).
pub struct ShipsWriter {
    ships: Option<BufWriter<File>>,
    detections: Option<DetectorFiles>,
    lines: u64,
}

impl ShipsWriter {
    /// Create the files `world`'s scenario calls for; `rng` is the detector's stream.
    pub fn new(
        world: &World,
        truth_dir: &Path,
        output_dir: &Path,
        rng: StdRng,
    ) -> std::io::Result<Self> {
        let ships = if world.ships.is_empty() {
            None
        } else {
            Some(create(&truth_dir.join("ships.csv"), SHIPS_HEADER)?)
        };
        let detections = match Detector::new(world, rng) {
            None => None,
            Some(d) => Some((
                d,
                create(&truth_dir.join("detections.csv"), DETECTIONS_HEADER)?,
                BufWriter::new(File::create(output_dir.join("detections.jsonl"))?),
                create(&output_dir.join("detections.times.csv"), DETECTION_TIMES_HEADER)?,
            )),
        };
        Ok(Self { ships, detections, lines: 0 })
    }

    /// Whether the scenario has neither ships nor a detector (nothing to write).
    pub fn is_idle(&self) -> bool {
        self.ships.is_none() && self.detections.is_none()
    }

    /// Exposure `e` seen through `camera`: its ship rows and the detector's output (returned,
    /// for `run` to send; `host_ns` maps a GPS time to the host clock for the times file).
    pub fn exposure(
        &mut self,
        world: &World,
        e: &Exposure,
        camera: &CameraModel,
        faults: &FaultSchedule,
        host_ns: &dyn Fn(i64) -> i64,
    ) -> std::io::Result<Option<FrameDetections>> {
        if self.is_idle() {
            return Ok(None);
        }
        let views = ship_views(world, e.mid_gps_ns, camera);
        if let Some(w) = &mut self.ships {
            for v in &views {
                let s = &v.state;
                let (u, vv) = match v.uv_px {
                    Some(uv) => (format!("{:.6}", uv.x), format!("{:.6}", uv.y)),
                    None => (String::new(), String::new()),
                };
                writeln!(
                    w,
                    "{},{},{},{:.11},{:.11},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{u},{vv}",
                    e.index,
                    e.mid_gps_ns,
                    s.id,
                    s.geodetic.lat_rad.to_degrees(),
                    s.geodetic.lon_rad.to_degrees(),
                    s.geodetic.h_m,
                    s.north_m,
                    s.east_m,
                    s.vel_ned_mps.x,
                    s.vel_ned_mps.y,
                    s.course_deg(),
                    s.speed_mps(),
                    u8::from(v.in_image),
                )?;
            }
        }
        let Some((det, csv, jsonl, times)) = &mut self.detections else { return Ok(None) };
        let Some(out) = det.exposure(e, &views, camera, faults) else { return Ok(None) };
        for (k, d) in out.detections.iter().enumerate() {
            let (ship, u, v) = match (d.ship_id, d.true_uv_px) {
                (Some(id), Some(uv)) => {
                    (id.to_string(), format!("{:.6}", uv.x), format!("{:.6}", uv.y))
                }
                _ => (String::new(), String::new(), String::new()),
            };
            writeln!(csv, "{},{},{ship},{u},{v}", out.frame, d.det_id)?;
            writeln!(jsonl, "{}", out.json(k))?;
            writeln!(
                times,
                "{},{},{},{}",
                self.lines,
                out.frame,
                out.ready_gps_ns,
                host_ns(out.ready_gps_ns)
            )?;
            self.lines += 1;
        }
        Ok(Some(out))
    }

    /// Flush every file.
    pub fn flush(&mut self) -> std::io::Result<()> {
        if let Some(w) = &mut self.ships {
            w.flush()?;
        }
        if let Some((_, a, b, c)) = &mut self.detections {
            a.flush()?;
            b.flush()?;
            c.flush()?;
        }
        Ok(())
    }
}

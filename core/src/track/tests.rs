//! The tracker against synthetic truth: ships on the sea (ellipsoid height 0) seen from a
//! helicopter 600 m up at 2.5–3.5 km slant range, the camera pointed at the ship. Each frame's
//! true pose is perturbed by a realised Gauss–Markov pose error (τ 80 s, the σ's the EO's
//! covariance states) to give the EO podd would have; the ship's true position is projected
//! through the *true* pose with the camera model, pixel noise added, and located with the
//! erroneous EO by [`locate_detection`] — so the located points carry a common error that is
//! correlated over the run, as a POS's is.

use super::*;
use crate::clock::{GpsNs, SyncState};
use crate::fusion::engine::{EoFlags, PosSample, SampleQuality};
use crate::fusion::eo::ExposureEo;
use crate::fusion::exposure::Exposure;
use crate::fusion::integrity::Reasons;
use georef::camera::BrownConrady;
use georef::local::Ned;
use georef::surface::EllipsoidHeight;
use nalgebra::{Matrix4, Rotation3, UnitQuaternion};

/// xorshift64* with Box–Muller normals.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// Pose error σ's: position N, E, D (m), attitude about N, E, D (rad).
const POSE_SIGMA: [f64; 6] = [0.05, 0.05, 0.08, 2.0e-4, 2.0e-4, 4.0e-4];
const TAU_S: f64 = 80.0;
const RATE_HZ: f64 = 10.0;

/// A ship's true state at time `t_s`: position N/E (m) and velocity N/E (m/s) in the
/// scene frame.
type Truth = ([f64; 2], [f64; 2]);

struct Scene {
    origin: LocalFrame,
    camera: CameraModel,
    surface: EllipsoidHeight,
    /// The helicopter's NED position at t = 0 (m) and velocity (m/s).
    heli0: [f64; 3],
    heli_v: [f64; 3],
}

impl Scene {
    fn new() -> Self {
        Scene {
            origin: LocalFrame::new(ELL, Geodetic::from_degrees(54.3, 10.2, 0.0)),
            camera: CameraModel::new(3000.0, 959.5, 539.5, 1920, 1080, BrownConrady::default())
                .unwrap(),
            surface: EllipsoidHeight { height_m: 0.0, sigma_m: 0.3 },
            heli0: [-2900.0, -600.0, -600.0],
            heli_v: [0.0, 25.0, 0.0],
        }
    }

    fn ecef(&self, ned: [f64; 3]) -> Vector3<f64> {
        self.origin
            .ned_to_ecef(&Ned { north_m: ned[0], east_m: ned[1], down_m: ned[2] })
            .to_vector()
    }

    /// The true camera pose at `t_s`, looking at `aim` (scene N/E on the sea).
    fn true_pose(&self, t_s: f64, aim: [f64; 2]) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let o = self.ecef([
            self.heli0[0] + self.heli_v[0] * t_s,
            self.heli0[1] + self.heli_v[1] * t_s,
            self.heli0[2] + self.heli_v[2] * t_s,
        ]);
        let target = self.ecef([aim[0], aim[1], 0.0]);
        let z = (target - o).normalize();
        let (lat, lon, _) = georef::ecef::ecef_to_geodetic(&ELL, &o);
        let up = georef::local::rotation_ecef_to_enu(lat, lon).row(2).transpose();
        let x = z.cross(&up).normalize();
        let y = z.cross(&x);
        let m = Matrix3::from_columns(&[x, y, z]);
        (o, UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)))
    }
}

/// The realised pose error: a first-order Gauss–Markov 6-vector.
struct PoseError {
    e: [f64; 6],
}

impl PoseError {
    fn new(rng: &mut Rng) -> Self {
        let mut e = [0.0; 6];
        for (x, s) in e.iter_mut().zip(POSE_SIGMA) {
            *x = s * rng.normal();
        }
        PoseError { e }
    }
    fn step(&mut self, rng: &mut Rng, dt_s: f64) {
        let phi = (-dt_s / TAU_S).exp();
        for (x, s) in self.e.iter_mut().zip(POSE_SIGMA) {
            *x = phi * *x + (1.0 - phi * phi).sqrt() * s * rng.normal();
        }
    }
}

/// The EO podd would give for frame `frame` at `t_s`: the true pose with the error `err`.
fn eo(
    frame: u64,
    t_s: f64,
    o: Vector3<f64>,
    q: UnitQuaternion<f64>,
    err: &PoseError,
) -> ExposureEo {
    let (lat, lon, h) = georef::ecef::ecef_to_geodetic(&ELL, &o);
    let ecef_from_ned = georef::local::rotation_ecef_to_ned(lat, lon).transpose();
    let dp = ecef_from_ned * Vector3::new(err.e[0], err.e[1], err.e[2]);
    let dth = ecef_from_ned * Vector3::new(err.e[3], err.e[4], err.e[5]);
    let q_rep = UnitQuaternion::from_scaled_axis(dth) * q;
    let o_rep = o + dp;
    let mut covariance = [[0.0; 6]; 6];
    for (i, row) in covariance.iter_mut().enumerate() {
        row[i] = POSE_SIGMA[i] * POSE_SIGMA[i];
    }
    ExposureEo {
        exposure: Exposure {
            frame,
            mid_gps_ns: GpsNs((t_s * 1e9).round() as i64 + 1_000_000_000_000_000),
            sigma_ns: 0.0,
            state: SyncState::Locked,
            exposure_ns: 0,
        },
        camera_ecef_m: [o_rep.x, o_rep.y, o_rep.z],
        ecef_from_cam_wxyz: [q_rep.w, q_rep.i, q_rep.j, q_rep.k],
        covariance,
        pos: PosSample {
            gps_ns: GpsNs(0),
            lat_rad: lat,
            lon_rad: lon,
            height_m: h,
            vel_ned_mps: [0.0; 3],
            roll_rad: 0.0,
            pitch_rad: 0.0,
            azimuth_rad: 0.0,
            status_ok: true,
        },
        gimbal_rad: [0.0; 2],
        flags: EoFlags {
            pos: SampleQuality::Interpolated,
            azimuth: SampleQuality::Interpolated,
            elevation: SampleQuality::Interpolated,
            pos_status_ok: true,
            pos_sigma_fresh: true,
            time_state: SyncState::Locked,
            degraded: false,
            reasons: Reasons::NONE,
        },
        mark_check: None,
        interior: None,
    }
}

/// A synthetic ship.
#[derive(Clone)]
struct Ship {
    p: [f64; 2],
    v: [f64; 2],
    /// Turn rate, rad/s (positive: clockwise seen from above, course increasing), and when.
    turn_rad_s: f64,
    turn_from_s: f64,
    turn_to_s: f64,
    /// White-acceleration PSD of the truth, m²/s³ (0: deterministic).
    q: f64,
}

impl Ship {
    fn cv(p: [f64; 2], v: [f64; 2]) -> Self {
        Ship { p, v, turn_rad_s: 0.0, turn_from_s: 0.0, turn_to_s: 0.0, q: 0.0 }
    }
    fn truth(&self) -> Truth {
        (self.p, self.v)
    }
    /// Advances by `dt_s` at time `t_s`.
    fn step(&mut self, rng: &mut Rng, t_s: f64, dt_s: f64) {
        if t_s >= self.turn_from_s && t_s < self.turn_to_s {
            let a = self.turn_rad_s * dt_s;
            let (s, c) = a.sin_cos();
            // Course increasing = rotating N → E.
            let v = [c * self.v[0] - s * self.v[1], s * self.v[0] + c * self.v[1]];
            self.p = [
                self.p[0] + 0.5 * (self.v[0] + v[0]) * dt_s,
                self.p[1] + 0.5 * (self.v[1] + v[1]) * dt_s,
            ];
            self.v = v;
        } else if self.q > 0.0 {
            // Exact discretisation of white acceleration: (dp, dv) ~ N(0, q·[dt³/3 dt²/2; dt²/2 dt]).
            for a in 0..2 {
                let (w1, w2) = (rng.normal(), rng.normal());
                let s11 = (self.q * dt_s.powi(3) / 3.0).sqrt();
                let l21 = self.q * dt_s * dt_s / 2.0 / s11;
                let l22 = (self.q * dt_s - l21 * l21).max(0.0).sqrt();
                let dp = s11 * w1;
                let dv = l21 * w1 + l22 * w2;
                self.p[a] += self.v[a] * dt_s + dp;
                self.v[a] += dv;
            }
        } else {
            self.p = [self.p[0] + self.v[0] * dt_s, self.p[1] + self.v[1] * dt_s];
        }
    }
}

/// What a run gives: per frame, the reports and the ships' truths at that time.
struct Run {
    frames: Vec<(f64, Vec<TrackReport>, Vec<Truth>)>,
    /// The first ship's single-frame located points: time, N/E error (m), trace of the
    /// horizontal common covariance (m²), trace of the horizontal full covariance (m²).
    single: Vec<(f64, [f64; 2], f64, f64)>,
    tracker: Tracker,
}

/// Options of a run.
struct Opts {
    duration_s: f64,
    sigma_px: f64,
    /// Detections of all ships are dropped in `[gap.0, gap.1)` s.
    gap: (f64, f64),
    /// Probability per frame of one false alarm anywhere in the image.
    false_alarm_p: f64,
    /// The detector's id of ship `i` at time `t`.
    ids: fn(usize, f64) -> Option<u64>,
}

impl Default for Opts {
    fn default() -> Self {
        Opts {
            duration_s: 60.0,
            sigma_px: 1.0,
            gap: (-1.0, -1.0),
            false_alarm_p: 0.0,
            ids: |i, _| Some(i as u64 + 1),
        }
    }
}

fn simulate(cfg: &TrackConfig, ships: &[Ship], opts: &Opts, seed: u64) -> Run {
    let scene = Scene::new();
    let mut rng = Rng::new(seed);
    let mut err = PoseError::new(&mut rng);
    let mut ships = ships.to_vec();
    let mut tracker = Tracker::new(cfg.clone());
    let dt = 1.0 / RATE_HZ;
    let n = (opts.duration_s * RATE_HZ).round() as u64;
    let mut frames = Vec::new();
    let mut single = Vec::new();
    for k in 0..n {
        let t = k as f64 * dt;
        if k > 0 {
            err.step(&mut rng, dt);
            for s in &mut ships {
                s.step(&mut rng, t - dt, dt);
            }
        }
        // The gimbal points at the first ship, with a wandering lead of a few tens of metres.
        let aim = [ships[0].p[0] + 30.0 * (0.1 * t).sin(), ships[0].p[1] + 20.0];
        let (o, q) = scene.true_pose(t, aim);
        let e = eo(1000 + k, t, o, q, &err);
        let cam_from_ecef = q.inverse();
        let mut dets = Vec::new();
        for (i, s) in ships.iter().enumerate() {
            if t >= opts.gap.0 && t < opts.gap.1 {
                continue;
            }
            let x = scene.ecef([s.p[0], s.p[1], 0.0]);
            let Some([u, v]) = scene.camera.cam_point_to_pixel(&(cam_from_ecef * (x - o))) else {
                continue;
            };
            let (u, v) = (u + opts.sigma_px * rng.normal(), v + opts.sigma_px * rng.normal());
            if scene.camera.contains(u, v) {
                dets.push(Detection {
                    frame: 1000 + k,
                    id: (opts.ids)(i, t),
                    u,
                    v,
                    sigma_px: opts.sigma_px,
                });
            }
        }
        if rng.uniform() < opts.false_alarm_p {
            let u = rng.uniform() * 1919.0 - 0.5;
            let v = rng.uniform() * 1079.0 - 0.5;
            let at = (rng.uniform() * (dets.len() + 1) as f64) as usize;
            dets.insert(
                at.min(dets.len()),
                Detection { frame: 1000 + k, id: Some(99), u, v, sigma_px: opts.sigma_px },
            );
        }
        let mut reports = Vec::new();
        for d in &dets {
            let Ok(l) = locate_detection(&scene.camera, &scene.surface, &e, d) else { continue };
            if d.id == (opts.ids)(0, t) && d.id != Some(99) {
                let p = scene.origin.ecef_to_ned(&Ecef::from_vector(&l.point_ecef_m));
                let c = l.common_cov_ned_m2.fixed_view::<2, 2>(0, 0).trace();
                let f = l.cov_ned_m2.fixed_view::<2, 2>(0, 0).trace();
                single.push((t, [p.north_m - ships[0].p[0], p.east_m - ships[0].p[1]], c, f));
            }
            reports.extend(tracker.process(&l).unwrap());
        }
        frames.push((t, reports, ships.iter().map(Ship::truth).collect()));
    }
    Run { frames, single, tracker }
}

/// Error of a report against a truth: `[dN, dE, dvN, dvE]` and the report's 4×4 covariance.
fn error(r: &TrackReport, truth: &Truth) -> (Vector4, Matrix4<f64>) {
    let scene = Scene::new();
    let (x, c) = report_state_ne(r, &scene.origin);
    let e =
        Vector4::new(x[0] - truth.0[0], x[1] - truth.0[1], x[2] - truth.1[0], x[3] - truth.1[1]);
    (e, c)
}

type Vector4 = nalgebra::Vector4<f64>;

fn nees(e: &Vector4, c: &Matrix4<f64>) -> f64 {
    (e.transpose() * c.try_inverse().unwrap() * e)[(0, 0)]
}

/// The last confirmed report of each track at or before `t_s`, with the truth then.
fn last_reports(run: &Run, t_s: f64) -> Vec<(TrackReport, Vec<Truth>)> {
    let mut out: Vec<(TrackReport, Vec<Truth>)> = Vec::new();
    for (t, reps, truth) in &run.frames {
        if *t > t_s + 1e-9 {
            break;
        }
        for r in reps.iter().filter(|r| r.state == TrackState::Confirmed) {
            if let Some(slot) = out.iter_mut().find(|(o, _)| o.id == r.id) {
                *slot = (r.clone(), truth.clone());
            } else {
                out.push((r.clone(), truth.clone()));
            }
        }
    }
    out
}

/// The ids of the confirmed tracks ever reported.
fn confirmed_ids(run: &Run) -> Vec<u64> {
    let mut ids: Vec<u64> =
        run.frames.iter().flat_map(|(_, r, _)| r.iter().map(|r| r.id)).collect();
    ids.sort_unstable();
    ids.dedup();
    ids
}

/// The two-sided 95 % band of the mean of `n` χ²(`dof`) draws (Wilson–Hilferty).
fn chi2_mean_band(dof: f64, n: f64) -> (f64, f64) {
    let k = dof * n;
    let q = |z: f64| k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3) / n;
    (q(-1.959_964), q(1.959_964))
}

fn ship_ne() -> Ship {
    // 7 m/s (13.6 kn) on course 060°.
    let c = 60f64.to_radians();
    Ship::cv([0.0, 0.0], [7.0 * c.cos(), 7.0 * c.sin()])
}

#[test]
fn a_constant_velocity_ship_is_one_confirmed_track_with_its_course_and_speed() {
    let cfg = TrackConfig::default();
    let run = simulate(&cfg, &[ship_ne()], &Opts::default(), 1);
    assert_eq!(confirmed_ids(&run), vec![1]);
    // Confirmed on its 3rd detection (3 of 5, one detection a frame).
    let first = run.frames.iter().position(|(_, r, _)| !r.is_empty()).unwrap();
    assert_eq!(first, 2);
    let (r, truth) = last_reports(&run, 60.0).pop().unwrap();
    let (e, c) = error(&r, &truth[0]);
    assert_eq!(r.detections, 600);
    // Within 3σ per component, and close in absolute terms: at 3 km, σ's of a few m and dm/s.
    for i in 0..4 {
        assert!(e[i].abs() < 3.0 * c[(i, i)].sqrt(), "component {i}: {e} vs {c}");
    }
    // Speed and course within 3σ of their own σ's, which the manoeuvre noise q = 0.2 m²/s³
    // keeps at ~0.5 m/s and ~5° (a ship may turn at any time).
    assert!((r.speed_mps - 7.0).abs() < 3.0 * r.speed_sigma_mps, "{r:?}");
    assert!((r.course_deg - 60.0).abs() < 3.0 * r.course_sigma_deg, "{r:?}");
    assert!(r.speed_sigma_mps < 1.0 && r.course_sigma_deg < 8.0, "{r:?}");
    assert!(r.age_s > 59.8 && r.age_s < 60.0, "{r:?}");
}

#[test]
fn the_position_sigma_never_drops_below_the_common_floor() {
    // 600 detections with a ~1 m independent σ each would average to cm; the common error
    // (the pose's, several m along the range) stays.
    let cfg = TrackConfig::default();
    let scene = Scene::new();
    let run = simulate(&cfg, &[ship_ne()], &Opts::default(), 2);
    let (r, _) = last_reports(&run, 60.0).pop().unwrap();
    let err = PoseError { e: [0.0; 6] };
    let (o, q) = scene.true_pose(59.9, [ship_ne().v[0] * 59.9, ship_ne().v[1] * 59.9]);
    let e = eo(1, 59.9, o, q, &err);
    let l = locate_detection(
        &scene.camera,
        &scene.surface,
        &e,
        &Detection { frame: 1, id: None, u: 959.5, v: 539.5, sigma_px: 1.0 },
    )
    .unwrap();
    let floor = l.common_cov_ned_m2.fixed_view::<2, 2>(0, 0).trace();
    let trace = r.cov_pos_ne_m2[0] + r.cov_pos_ne_m2[2];
    assert!(floor > 4.0, "common part {floor} m²: the test needs a dominant common error");
    assert!(trace >= 0.9 * floor, "track position variance {trace} m² below the floor {floor} m²");
    // The naive filter goes far below it.
    let naive = TrackConfig { bias_state: false, ..TrackConfig::default() };
    let run = simulate(&naive, &[ship_ne()], &Opts::default(), 2);
    let (r, _) = last_reports(&run, 60.0).pop().unwrap();
    let trace = r.cov_pos_ne_m2[0] + r.cov_pos_ne_m2[2];
    assert!(trace < 0.25 * floor, "naive {trace} m² vs floor {floor} m²");
}

#[test]
fn nees_of_the_track_state_is_in_the_95_percent_band_pooled_over_seeds_and_the_naive_filter_is_not()
{
    // The truth ship has white acceleration of the filter's q (so that the model is right and
    // the NEES tests the error model, the common bias included). One draw per seed at 30 s and
    // at 60 s: the epochs of one run are correlated (the bias), the seeds are independent.
    let q = 0.01;
    let mut ship = ship_ne();
    ship.q = q;
    let seeds = 40u64;
    let good = TrackConfig { accel_psd_m2ps3: q, ..TrackConfig::default() };
    let naive = TrackConfig { bias_state: false, ..good.clone() };
    let (lo, hi) = chi2_mean_band(4.0, seeds as f64);
    for (cfg, must_pass) in [(&good, true), (&naive, false)] {
        for at_s in [30.0, 59.9] {
            let mut sum = 0.0;
            for seed in 0..seeds {
                let run = simulate(cfg, std::slice::from_ref(&ship), &Opts::default(), 100 + seed);
                let reps = last_reports(&run, at_s);
                assert_eq!(reps.len(), 1, "seed {seed}: {} tracks", reps.len());
                let (r, truth) = &reps[0];
                let (e, c) = error(r, &truth[0]);
                sum += nees(&e, &c);
            }
            let mean = sum / seeds as f64;
            let inside = mean >= lo && mean <= hi;
            eprintln!(
                "bias_state={} t={at_s} s: mean NEES {mean:.2}, band [{lo:.2}, {hi:.2}]",
                cfg.bias_state
            );
            if must_pass {
                assert!(inside, "NEES {mean:.2} outside [{lo:.2}, {hi:.2}] at {at_s} s");
            } else {
                assert!(mean > hi, "naive NEES {mean:.2} not above {hi:.2} at {at_s} s");
            }
        }
    }
}

#[test]
fn a_turning_ship_stays_one_track_and_its_course_follows_the_turn() {
    // 8 m/s on course 000°, turning 3°/s from 20 s to 50 s: course 090° after it.
    let mut ship = Ship::cv([0.0, 0.0], [8.0, 0.0]);
    ship.turn_rad_s = 3f64.to_radians();
    ship.turn_from_s = 20.0;
    ship.turn_to_s = 50.0;
    let cfg = TrackConfig::default();
    for seed in 0..5 {
        let run = simulate(&cfg, std::slice::from_ref(&ship), &Opts::default(), 200 + seed);
        assert_eq!(confirmed_ids(&run), vec![1], "seed {seed}");
        // In mid-turn the CV filter lags (the q of 0.2 m²/s³ allows it some), after it recovers.
        let (r, _) = last_reports(&run, 35.0).pop().unwrap();
        let true_course = 45.0; // 15 s × 3°/s
        let lag = (r.course_deg - true_course).abs();
        assert!(lag < 3.0 * r.course_sigma_deg, "seed {seed} mid-turn: {r:?}");
        let (r, truth) = last_reports(&run, 59.9).pop().unwrap();
        assert!((r.course_deg - 90.0).abs() < 3.0 * r.course_sigma_deg, "seed {seed}: {r:?}");
        assert!((r.speed_mps - 8.0).abs() < 3.0 * r.speed_sigma_mps, "seed {seed}: {r:?}");
        let (e, c) = error(&r, &truth[0]);
        assert!(nees(&e, &c) < 18.5, "seed {seed}: NEES {} (χ²(4) 99.9 % = 18.5)", nees(&e, &c));
    }
}

#[test]
fn a_5_s_gap_in_the_detections_keeps_the_track_and_a_shorter_coast_loses_it() {
    let opts = Opts { gap: (25.0, 30.0), ..Opts::default() };
    let cfg = TrackConfig::default();
    for seed in 0..5 {
        let run = simulate(&cfg, &[ship_ne()], &opts, 300 + seed);
        assert_eq!(confirmed_ids(&run), vec![1], "seed {seed}");
        // Updated again right after the gap (by the first detection).
        let after = run.frames.iter().find(|(t, _, _)| *t >= 30.0 - 1e-9).unwrap();
        assert_eq!(after.1.len(), 1, "seed {seed}");
        assert_eq!(after.1[0].state, TrackState::Confirmed);
    }
    // With coast_s 4 s the track is gone after the gap and a new one starts.
    let short = TrackConfig { coast_s: 4.0, ..TrackConfig::default() };
    let run = simulate(&short, &[ship_ne()], &opts, 300);
    assert_eq!(confirmed_ids(&run), vec![1, 2]);
}

#[test]
fn false_alarms_never_become_confirmed_tracks() {
    // One false alarm in 3 frames anywhere in the image (~2 km wide on the sea), with the
    // detector's id 99.
    let cfg = TrackConfig::default();
    let mut alarms = 0;
    for seed in 0..5 {
        let opts = Opts { false_alarm_p: 0.3, ..Opts::default() };
        let run = simulate(&cfg, &[ship_ne()], &opts, 400 + seed);
        let s = run.tracker.stats();
        alarms += s.started - 1;
        // One track confirmed, on the ship, all through the run.
        assert_eq!(s.confirmed, 1, "seed {seed}: {s:?}");
        assert_eq!(confirmed_ids(&run).len(), 1, "seed {seed}");
        for (t, reps, truth) in &run.frames {
            for r in reps {
                let (e, c) = error(r, &truth[0]);
                assert!(nees(&e, &c) < 18.5, "seed {seed} at {t} s: {e}");
            }
        }
    }
    assert!(alarms > 5 * 150, "{alarms} false alarms only");
    // False alarms only, and at every frame: nothing is confirmed.
    let none = |_: usize, _: f64| None;
    let opts = Opts { false_alarm_p: 1.0, gap: (0.0, 100.0), ids: none, ..Opts::default() };
    let run = simulate(&cfg, &[ship_ne()], &opts, 499);
    assert!(confirmed_ids(&run).is_empty());
    assert!(run.tracker.stats().started > 500);
}

#[test]
fn an_id_switch_does_not_split_a_track_nor_swap_two() {
    // One ship whose id changes at 30 s.
    let cfg = TrackConfig::default();
    let switch = Opts { ids: |_, t| Some(if t < 30.0 { 4 } else { 17 }), ..Opts::default() };
    let run = simulate(&cfg, &[ship_ne()], &switch, 500);
    assert_eq!(confirmed_ids(&run), vec![1]);
    let (r, _) = last_reports(&run, 59.9).pop().unwrap();
    assert_eq!(r.det_id, Some(17));
    assert_eq!(r.detections, 600);
    // Two ships 150 m apart whose ids the detector swaps at 30 s: each track keeps its ship.
    let b =
        Ship::cv([150.0, 0.0], [7.0 * 60f64.to_radians().cos(), 7.0 * 60f64.to_radians().sin()]);
    let swap =
        Opts { ids: |i, t| Some(if (t < 30.0) == (i == 0) { 1 } else { 2 }), ..Opts::default() };
    let run = simulate(&cfg, &[ship_ne(), b], &swap, 501);
    assert_eq!(confirmed_ids(&run), vec![1, 2]);
    for (r, truth) in last_reports(&run, 59.9) {
        let ship = (r.id - 1) as usize;
        let (e, _) = error(&r, &truth[ship]);
        assert!(e.fixed_rows::<2>(0).norm() < 30.0, "track {} is not on ship {ship}: {e}", r.id);
        assert_eq!(r.detections, 600);
    }
}

#[test]
fn detections_out_of_time_order_and_bad_sigma_are_refused() {
    let scene = Scene::new();
    let err = PoseError { e: [0.0; 6] };
    let (o, q) = scene.true_pose(0.0, [0.0, 0.0]);
    let d = Detection { frame: 2, id: None, u: 959.5, v: 539.5, sigma_px: 1.0 };
    let e2 = eo(2, 1.0, o, q, &err);
    let e1 = eo(1, 0.0, o, q, &err);
    let mut t = Tracker::new(TrackConfig::default());
    t.process(&locate_detection(&scene.camera, &scene.surface, &e2, &d).unwrap()).unwrap();
    let l1 =
        locate_detection(&scene.camera, &scene.surface, &e1, &Detection { frame: 1, ..d }).unwrap();
    assert!(matches!(t.process(&l1), Err(TrackError::OutOfOrder { .. })));
    for s in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let r =
            locate_detection(&scene.camera, &scene.surface, &e2, &Detection { sigma_px: s, ..d });
        assert!(matches!(r, Err(TrackError::BadSigma(_))), "{s}: {r:?}");
    }
    let r = locate_detection(&scene.camera, &scene.surface, &e2, &Detection { u: 1920.0, ..d });
    assert!(matches!(r, Err(TrackError::Locate(LocateError::OutsideImage { .. }))), "{r:?}");
    assert!(TrackConfig::default().invalid().is_none());
    assert_eq!(
        TrackConfig { confirm_m: 6, ..TrackConfig::default() }.invalid().map(|x| x.0),
        Some("confirm_m")
    );
}

#[test]
fn tracking_gains_over_a_single_frame_only_down_to_the_common_error() {
    // 20 seeds × 60 s of the 7 m/s ship at ~3 km slant range, 10 Hz, 1 px: RMSE over seeds
    // and over t ≥ 10 s of the single-frame located points and of the track (position,
    // speed, course), against the common (pose) error's floor. The figures are printed for
    // the issue note; the bounds are what the model says: the track beats one frame (it
    // averages the pixel noise away) but not the common floor (the bias is not averaged).
    let cfg = TrackConfig::default();
    let (mut n1, mut se1, mut floor, mut full) = (0.0, 0.0, 0.0, 0.0);
    let (mut n, mut se_p, mut se_v, mut se_c, mut tr_p) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut nees_sum, mut nees_n) = (0.0, 0.0);
    for seed in 0..20 {
        let run = simulate(&cfg, &[ship_ne()], &Opts::default(), 600 + seed);
        for (t, e, c, f) in &run.single {
            if *t >= 10.0 {
                n1 += 1.0;
                se1 += e[0] * e[0] + e[1] * e[1];
                floor += c;
                full += f;
            }
        }
        for (t, reps, truth) in &run.frames {
            for r in reps.iter().filter(|r| *t >= 10.0 && r.state == TrackState::Confirmed) {
                let (e, c) = error(r, &truth[0]);
                n += 1.0;
                se_p += e[0] * e[0] + e[1] * e[1];
                se_v += (r.speed_mps - 7.0).powi(2);
                se_c += (r.course_deg - 60.0).powi(2);
                tr_p += c[(0, 0)] + c[(1, 1)];
                nees_sum += nees(&e, &c);
                nees_n += 1.0;
            }
        }
    }
    let single_rmse = (se1 / n1).sqrt();
    let floor_rms = (floor / n1).sqrt();
    let single_sigma = (full / n1).sqrt();
    let pos_rmse = (se_p / n).sqrt();
    let pos_sigma = (tr_p / n).sqrt();
    let speed_rmse = (se_v / n).sqrt();
    let course_rmse = (se_c / n).sqrt();
    eprintln!(
        "single frame: horizontal RMSE {single_rmse:.2} m (predicted σ {single_sigma:.2} m, \
         common part {floor_rms:.2} m); track: position RMSE {pos_rmse:.2} m (predicted σ \
         {pos_sigma:.2} m), speed RMSE {speed_rmse:.3} m/s ({:.3} kn), course RMSE \
         {course_rmse:.2}°, mean NEES {:.2} (4 dof)",
        speed_rmse * 3600.0 / 1852.0,
        nees_sum / nees_n
    );
    assert!(single_rmse < 1.3 * single_sigma && single_rmse > 0.7 * single_sigma);
    assert!(pos_rmse < 0.9 * single_rmse, "no gain: {pos_rmse} vs {single_rmse}");
    assert!(pos_rmse > 0.5 * floor_rms, "below the common floor: {pos_rmse} vs {floor_rms}");
    assert!(pos_rmse < 1.3 * pos_sigma, "track σ too small: {pos_rmse} vs {pos_sigma}");
    assert!(speed_rmse < 1.0 && course_rmse < 8.0);
}

#[test]
fn predict_report_is_the_trackers_own_coasting_prediction() {
    // A confirmed track, then 2.5 s without its ship: far-away detections of two later frames
    // open two scans, and at the second the tracker reports the track coasting — its filter predicted by the
    // constant-velocity model with the bias state. `predict_report` of the last confirmed
    // report gives the same position (mm) and covariance (1e-4 relative) from the report alone.
    let cfg = TrackConfig::default();
    let mut run = simulate(&cfg, &[ship_ne()], &Opts { duration_s: 20.0, ..Opts::default() }, 7);
    let last = run.frames.iter().rev().find_map(|(_, r, _)| r.last().cloned()).unwrap();
    assert_eq!(last.state, TrackState::Confirmed);
    let t_ns = last.gps_ns + 2_500_000_000;
    let scene = Scene::new();
    let far = LocatedDetection {
        detection: Detection { frame: 1_000_000, id: None, u: 0.0, v: 0.0, sigma_px: 1.0 },
        gps_ns: t_ns,
        point_ecef_m: scene.ecef([5000.0, -3000.0, 0.0]),
        cov_ned_m2: Matrix3::identity() * 25.0,
        common_cov_ned_m2: Matrix3::identity() * 16.0,
        degraded: false,
    };
    let first = LocatedDetection {
        detection: Detection { frame: 999_999, ..far.detection },
        gps_ns: t_ns - 1_000_000_000,
        ..far.clone()
    };
    assert!(run.tracker.process(&first).unwrap().is_empty());
    let out = run.tracker.process(&far).unwrap();
    let coast = out.iter().find(|r| r.id == last.id).expect("a coasting report");
    assert_eq!(coast.state, TrackState::Coasting);
    let p = predict_report(&last, t_ns, cfg.accel_psd_m2ps3);
    assert_eq!(
        (p.gps_ns, p.id, p.last_update_gps_ns),
        (coast.gps_ns, coast.id, coast.last_update_gps_ns)
    );
    let origin = LocalFrame::new(ELL, Geodetic::from_degrees(coast.lat, coast.lon, coast.alt_hae));
    let d = origin.geodetic_to_ned(&Geodetic::from_degrees(p.lat, p.lon, p.alt_hae));
    assert!(d.north_m.hypot(d.east_m) < 1e-3, "{d:?}");
    let moved = LocalFrame::new(ELL, Geodetic::from_degrees(last.lat, last.lon, last.alt_hae))
        .geodetic_to_ned(&Geodetic::from_degrees(p.lat, p.lon, p.alt_hae));
    assert!((moved.north_m.hypot(moved.east_m) - 2.5 * last.speed_mps).abs() < 1e-3);
    let (_, cp) = report_state_ne(&p, &origin);
    let (_, cc) = report_state_ne(coast, &origin);
    assert!((cp - cc).norm() <= 1e-4 * cc.norm(), "{cp} vs {cc}");
    assert!(cp[(0, 0)] > report_state_ne(&last, &origin).1[(0, 0)], "the σ grows");
    // No prediction backwards.
    assert_eq!(predict_report(&last, last.gps_ns - 1, cfg.accel_psd_m2ps3), last);
}

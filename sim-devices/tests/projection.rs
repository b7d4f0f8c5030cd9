//! Projection tests against hand-computed geometry (f = 17 mm, 5.5 µm pixels, 40 m).
#![allow(clippy::unwrap_used)]

mod common;

use nalgebra::Vector3;
use podsim::camera::CameraModel;
use podsim::scenario::{CameraSpec, Trajectory};
use podsim::world::World;

/// The tower-crane rig made ideal: no boresight, no lever arm, no sway, no principal offset and
/// no distortion, so the camera looks straight down from the POS.
fn ideal_world() -> World {
    let mut s = common::builtin("tower-crane");
    s.mounting.boresight_deg = [0.0; 3];
    s.mounting.lever_arm_m = [0.0; 3];
    s.camera.principal_offset_px = [0.0, 0.0];
    s.camera.k1 = 0.0;
    s.camera.k2 = 0.0;
    s.camera.p1 = 0.0;
    s.camera.p2 = 0.0;
    if let Trajectory::CableShuttle { sway_roll_deg, sway_pitch_deg, .. } = &mut s.trajectory {
        *sway_roll_deg = 0.0;
        *sway_pitch_deg = 0.0;
    }
    World::new(s)
}

#[test]
fn nadir_point_projects_to_principal_point() {
    let w = ideal_world();
    for dt_s in [0i64, 7, 23] {
        let t = w.start_gps_ns + dt_s * 1_000_000_000;
        let s = w.truth(t);
        // The ground point 40 m below the camera along the local vertical.
        let mut g = podsim::geodesy::Geodetic::from_ecef(&s.camera.centre_ecef_m);
        g.h_m -= 40.0;
        let uv = s.camera.project(&w.camera, &g.to_ecef()).expect("in front");
        assert!((uv.x - 960.0).abs() < 1e-6 && (uv.y - 540.0).abs() < 1e-6, "{uv:?}");
    }
}

#[test]
fn footprint_edges_project_to_image_edges() {
    // Half footprint at 40 m: 40 m × (960 px × 5.5 µm) / 17 mm = 12.4235 m across,
    // 40 m × (540 × 5.5 µm) / 17 mm = 6.9882 m along.
    let half_across: f64 = 40.0 * (960.0 * 5.5e-3) / 17.0;
    let half_along: f64 = 40.0 * (540.0 * 5.5e-3) / 17.0;
    assert!((2.0 * half_across - 24.847).abs() < 1e-3 && (2.0 * half_along - 13.976).abs() < 1e-3);
    let w = ideal_world();
    let t = w.start_gps_ns + 3_000_000_000;
    let s = w.truth(t);
    let cam = podsim::geodesy::Geodetic::from_ecef(&s.camera.centre_ecef_m);
    let az = 30f64.to_radians(); // the cable (forward) direction
    let fwd = Vector3::new(az.cos(), az.sin(), 0.0);
    let right = Vector3::new(-az.sin(), az.cos(), 0.0);
    let down = Vector3::new(0.0, 0.0, 40.0);
    let at = |ned: Vector3<f64>| cam.to_ecef() + cam.r_ecef_ned() * ned;
    // u grows to the body's right, v grows backwards (nadir view, gimbal azimuth 0).
    let uv = s.camera.project(&w.camera, &at(down + right * half_across)).unwrap();
    assert!((uv.x - 1920.0).abs() < 1e-6 && (uv.y - 540.0).abs() < 1e-6, "{uv:?}");
    let uv = s.camera.project(&w.camera, &at(down - right * half_across)).unwrap();
    assert!(uv.x.abs() < 1e-6, "{uv:?}");
    let uv = s.camera.project(&w.camera, &at(down - fwd * half_along)).unwrap();
    assert!((uv.y - 1080.0).abs() < 1e-6 && (uv.x - 960.0).abs() < 1e-6, "{uv:?}");
    let uv = s.camera.project(&w.camera, &at(down + fwd * half_along)).unwrap();
    assert!(uv.y.abs() < 1e-6, "{uv:?}");
    // Just outside the footprint is off the image.
    let uv = s.camera.project(&w.camera, &at(down + right * (half_across + 0.01))).unwrap();
    assert!(!w.camera.in_image(&uv));
}

#[test]
fn brown_conrady_by_hand() {
    let spec = CameraSpec {
        width_px: 1920,
        height_px: 1080,
        pixel_pitch_um: 5.5,
        focal_length_mm: 17.0,
        principal_offset_px: [2.0, -1.0],
        k1: -0.02,
        k2: 0.005,
        k3: 0.001,
        p1: 1e-4,
        p2: -2e-4,
        fps: 25.0,
        exposure_us: 1000.0,
        observation_sigma_px: 0.5,
        zoom: None,
    };
    let m = CameraModel::from_spec(&spec);
    // Normalised point (0.2, -0.1): r² = 0.05, radial = 1 − 0.001 + 0.0000125 + 0.000000125.
    let radial: f64 = 1.0 - 0.02 * 0.05 + 0.005 * 0.0025 + 0.001 * 0.000125;
    let xd = 0.2 * radial + 2.0 * 1e-4 * 0.2 * -0.1 + -2e-4 * (0.05 + 2.0 * 0.04);
    let yd = -0.1 * radial + 1e-4 * (0.05 + 2.0 * 0.01) + 2.0 * -2e-4 * 0.2 * -0.1;
    let f_px = 17.0 / 5.5e-3;
    let uv = m.project_camera_frame(&Vector3::new(0.2 * 50.0, -0.1 * 50.0, 50.0)).unwrap();
    assert!((uv.x - (962.0 + f_px * xd)).abs() < 1e-9);
    assert!((uv.y - (539.0 + f_px * yd)).abs() < 1e-9);
    assert!(m.project_camera_frame(&Vector3::new(0.0, 0.0, -1.0)).is_none());
}

#[test]
fn helicopter_stare_keeps_the_target_near_the_centre() {
    // Without sweep, the stare point must sit at the principal point up to the boresight.
    let mut s = common::builtin("helicopter-orbit");
    if let podsim::scenario::GimbalProgram::Stare { sweep_amplitude_deg, .. } = &mut s.gimbal {
        *sweep_amplitude_deg = 0.0;
    }
    let site = podsim::geodesy::Geodetic::from_deg(s.site.lat_deg, s.site.lon_deg, s.site.h_m);
    let w = World::new(s);
    for k in 0..10 {
        let tr = w.truth(w.start_gps_ns + k * 5_000_000_000);
        let uv = tr.camera.project(&w.camera, &site.to_ecef()).unwrap();
        // Boresight ≤ 0.04°: at f = 100 mm that is ≤ 0.04° × 18182 px/rad ≈ 12.7 px.
        assert!((uv.x - 960.0).abs() < 13.0 && (uv.y - 540.0).abs() < 13.0, "{uv:?}");
        // Line-of-sight depression below the local horizon between 30° and 60° (the gimbal
        // elevation itself is relative to the banked body).
        let los_ned =
            tr.body.geodetic.r_ecef_ned().transpose() * tr.camera.r_ecef_cam * Vector3::z();
        let dep = los_ned.z.asin().to_degrees();
        assert!(dep > 30.0 && dep < 60.0, "{dep}");
    }
}

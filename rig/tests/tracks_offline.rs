//! `podd_rig::tracks` on a folder in the layout h-ships' `podsim emit` writes: a ship at
//! 7 m/s on course 060° on a sea 40 m above the ellipsoid, seen at ~3 km from a camera 600 m
//! up that points at it, detections with 1 px noise in `detections.jsonl` (frames as the EOs'),
//! the truth in `truth/ships.csv`. One confirmed track; speed, course and position against the
//! truth within the tracker's σ's.
#![allow(clippy::unwrap_used)]

use std::fmt::Write as _;

use georef::camera::{BrownConrady, CameraModel};
use georef::ecef::Geodetic;
use georef::ellipsoid::Ellipsoid;
use georef::local::{LocalFrame, Ned};
use georef::surface::EllipsoidHeight;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use podd_core::track::TrackConfig;

#[test]
fn detections_of_an_emit_folder_become_a_track_scored_against_the_ships_truth() {
    let dir = tempfile::tempdir().unwrap();
    let sea_h = 40.0;
    let origin = LocalFrame::new(Ellipsoid::WGS84, Geodetic::from_degrees(54.3, 10.2, sea_h));
    let camera =
        CameraModel::new(3000.0, 959.5, 539.5, 1920, 1080, BrownConrady::default()).unwrap();
    let c = 60f64.to_radians();
    let (vn, ve) = (7.0 * c.cos(), 7.0 * c.sin());
    let mut eos = Vec::new();
    let (mut dets, mut truth) = (String::new(), String::new());
    truth.push_str("frame,mid_gps_ns,ship_id,lat_deg,lon_deg,h_m,north_m,east_m,vel_n_mps,vel_e_mps,course_deg,speed_mps,in_image,u_px,v_px\n");
    // A deterministic ±1 px-ish noise: a 64-bit LCG's uniforms summed (Irwin–Hall, σ 1).
    let mut state = 12345u64;
    let mut noise = || {
        let mut s = 0.0;
        for _ in 0..12 {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            s += (state >> 11) as f64 / (1u64 << 53) as f64;
        }
        s - 6.0
    };
    for k in 0..400u64 {
        let t = k as f64 * 0.1;
        let gps_ns = 1_400_000_000_000_000_000 + (t * 1e9) as i64;
        let (n, e) = (vn * t, ve * t);
        let ship = origin.ned_to_ecef(&Ned { north_m: n, east_m: e, down_m: 0.0 }).to_vector();
        let cam = origin
            .ned_to_ecef(&Ned { north_m: -2900.0, east_m: -600.0 + 25.0 * t, down_m: -600.0 })
            .to_vector();
        let z = (ship - cam).normalize();
        let (lat, lon, _) = georef::ecef::ecef_to_geodetic(&Ellipsoid::WGS84, &cam);
        let up = georef::local::rotation_ecef_to_enu(lat, lon).row(2).transpose();
        let x = z.cross(&up).normalize();
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[x, z.cross(&x), z]),
        ));
        let mut eo = podd_testkit::fixtures::eo_fixture(5000 + k, gps_ns);
        eo.camera_ecef_m = [cam.x, cam.y, cam.z];
        eo.ecef_from_cam_wxyz = [q.w, q.i, q.j, q.k];
        let [u, v] = camera.cam_point_to_pixel(&(q.inverse() * (ship - cam))).unwrap();
        let (u, v) = (u + noise(), v + noise());
        writeln!(dets, r#"{{"frame":{},"id":1,"u":{u},"v":{v},"sigma_px":1.0}}"#, 5000 + k)
            .unwrap();
        let g = origin.ned_to_geodetic(&Ned { north_m: n, east_m: e, down_m: 0.0 });
        writeln!(
            truth,
            "{},{gps_ns},1,{},{},{},{n},{e},{vn},{ve},60,7,1,{u},{v}",
            5000 + k,
            g.lat_deg(),
            g.lon_deg(),
            g.height_m
        )
        .unwrap();
        eos.push(eo);
    }
    // A false alarm line and a blank line are read too.
    dets.push_str("\n{\"frame\":5100,\"id\":9,\"u\":10,\"v\":10,\"sigma_px\":1.0}\n");
    std::fs::create_dir_all(dir.path().join("truth")).unwrap();
    std::fs::write(dir.path().join("detections.jsonl"), dets).unwrap();
    std::fs::write(dir.path().join("truth/ships.csv"), truth).unwrap();

    let h = podd_rig::tracks::truth_sea_height_m(dir.path()).unwrap().unwrap();
    assert!((h - sea_h).abs() < 0.01, "{h}");
    let sea = EllipsoidHeight { height_m: h, sigma_m: 0.5 };
    let f =
        podd_rig::tracks::evaluate_tracks(dir.path(), &eos, &camera, &sea, &TrackConfig::default())
            .unwrap()
            .unwrap();
    eprintln!("{}", f.line());
    assert_eq!((f.detections, f.located, f.tracks), (401, 401, 1), "{f:?}");
    assert!(f.scored > 300, "{f:?}");
    // No pose error was realised here (the EOs are the truth): the errors are the pixel noise's.
    assert!(f.position_rmse_m < 1.5 * f.position_sigma_m, "{f:?}");
    assert!(f.single_frame_rmse_m < 1.5 * f.single_frame_sigma_m, "{f:?}");
    assert!(f.speed_rmse_mps < 0.5 && f.course_rmse_deg < 5.0, "{f:?}");
    assert!(f.nees_mean < 4.0 * 1.5, "{f:?}");
    // A folder without detections has no track figures.
    std::fs::remove_file(dir.path().join("detections.jsonl")).unwrap();
    let none =
        podd_rig::tracks::evaluate_tracks(dir.path(), &eos, &camera, &sea, &TrackConfig::default());
    assert!(none.unwrap().is_none());
}

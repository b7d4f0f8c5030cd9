//! The NovAtel angle convention checked against NovAtel's own ROS driver: in
//! `testdata/novatel/novatel_oem7_driver_ins2.bag.decoded.jsonl` the driver published, next to
//! each INSPVAX, an orientation quaternion (ROS REP-103: body x forward, y left, z up, in ENU)
//! that it computed from the same roll/pitch/azimuth. podsim's `attitude` module must give the
//! same rotation.
#![allow(clippy::unwrap_used)]

use nalgebra::{Matrix3, Quaternion, UnitQuaternion};
use podd_testkit::testdata;
use podsim::attitude::NovatelAngles;

#[test]
fn attitude_matches_the_novatel_driver_quaternions() {
    let path = testdata().join("novatel/novatel_oem7_driver_ins2.bag.decoded.jsonl");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let rows: Vec<serde_json::Value> =
        text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let imu: Vec<(i64, UnitQuaternion<f64>)> = rows
        .iter()
        .filter(|r| r["topic"] == "/gps/imu")
        .filter_map(|r| {
            let o = &r["msg"]["orientation"];
            let q = Quaternion::new(
                o["w"].as_f64()?,
                o["x"].as_f64()?,
                o["y"].as_f64()?,
                o["z"].as_f64()?,
            );
            (q.norm() > 0.5)
                .then(|| (r["bag_time_ns"].as_i64().unwrap(), UnitQuaternion::from_quaternion(q)))
        })
        .collect();
    assert!(imu.len() > 700);
    // ENU ← NED and FRD ← FLU axis changes.
    let s_enu_ned = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let s_frd_flu = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, -1.0, -1.0));
    let mut n = 0;
    for r in rows.iter().filter(|r| r["topic"] == "/novatel/oem7/inspvax") {
        let m = &r["msg"];
        let a = NovatelAngles {
            roll_deg: m["roll"].as_f64().unwrap(),
            pitch_deg: m["pitch"].as_f64().unwrap(),
            azimuth_deg: m["azimuth"].as_f64().unwrap(),
        };
        let r_enu_flu = s_enu_ned * a.to_r_ned_frd() * s_frd_flu;
        let mine = UnitQuaternion::from_matrix(&r_enu_flu);
        let t = r["bag_time_ns"].as_i64().unwrap();
        let (dt, theirs) = imu.iter().min_by_key(|(ti, _)| (ti - t).abs()).unwrap();
        assert!((dt - t).abs() < 50_000_000, "an orientation within 50 ms");
        let diff_deg = mine.angle_to(theirs).to_degrees();
        eprintln!(
            "roll {:.3} pitch {:.3} azimuth {:.3}: {diff_deg:.5}°",
            a.roll_deg, a.pitch_deg, a.azimuth_deg
        );
        // A wrong sign or order would be off by ≥ 2 × the 0.7–0.9° roll/pitch (or by 180°).
        assert!(diff_deg < 0.01, "podsim vs NovAtel driver: {diff_deg}°");
        n += 1;
    }
    assert_eq!(n, 6);
}

//! podsim truth for the calib tests that fly podsim's rigs: its CSV files, the true poses and
//! gimbal angles at mid-exposure, and its control points.
#![allow(dead_code)]

use std::collections::HashMap;

use calib::io::{CoordinateSystem, load_control_points};
use calib::{ExposureInput, PointRole};
use georef::Ellipsoid;
use georef::chain::{GimbalAngles, PosPose};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// A CSV file: its header (column → index) and rows.
pub(crate) fn csv(path: &std::path::Path) -> (HashMap<String, usize>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head =
        lines.next().unwrap().split(',').enumerate().map(|(i, c)| (c.to_string(), i)).collect();
    (head, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

/// podsim's *true* pose and gimbal angles at mid-exposure (`truth/exposures.csv`), every
/// `step`-th exposure that was not missed, with the given POS σ.
pub(crate) fn truth_exposures(
    truth: &std::path::Path,
    step: usize,
    pos_sigma_m: f64,
    att_sigma_rad: f64,
) -> Vec<ExposureInput> {
    let (h, rows) = csv(&truth.join("exposures.csv"));
    let f = |r: &Vec<String>, c: &str| -> f64 { r[h[c]].parse().unwrap() };
    rows.iter()
        .filter(|r| r[h["missed"]] == "0")
        .step_by(step)
        .map(|r| {
            let q = UnitQuaternion::from_quaternion(Quaternion::new(
                f(r, "q_ned_frd_w"),
                f(r, "q_ned_frd_x"),
                f(r, "q_ned_frd_y"),
                f(r, "q_ned_frd_z"),
            ));
            let p = Vector3::new(f(r, "pos_ecef_x_m"), f(r, "pos_ecef_y_m"), f(r, "pos_ecef_z_m"));
            ExposureInput {
                id: r[h["index"]].parse().unwrap(),
                mid_gps_ns: r[h["mid_gps_ns"]].parse().unwrap(),
                strip: 0,
                pos: PosPose::from_ecef(&Ellipsoid::WGS84, p, q),
                pos_sigma_ned_m: [pos_sigma_m; 3],
                att_sigma_body_rad: [att_sigma_rad; 3],
                gimbal: GimbalAngles {
                    azimuth_rad: f(r, "gimbal_az_deg").to_radians(),
                    elevation_rad: f(r, "gimbal_el_deg").to_radians(),
                },
            }
        })
        .collect()
}

/// podsim's control points (WGS84 geodetic) with survey σ `sigma_m` per axis; every third
/// one is a control point, the others check points.
pub(crate) fn podsim_points(truth: &std::path::Path, sigma_m: f64) -> Vec<calib::GroundPoint> {
    let mut points = load_control_points(
        &truth.join("control_points.csv"),
        &CoordinateSystem::Geodetic { ellipsoid: Ellipsoid::WGS84, to_wgs84: None },
        [sigma_m; 3],
        PointRole::Control,
    )
    .unwrap();
    for (k, p) in points.iter_mut().enumerate() {
        if k % 3 != 0 {
            p.role = PointRole::Check;
        }
    }
    points
}

//! The calibration file round-trips through TOML into georef's config types, and the report
//! carries every parameter, σ₀ and the check-point table.

#![allow(clippy::unwrap_used)]

mod common;

use calib::output::CalibrationFile;
use calib::{CalibOptions, calibrate, report};
use common::{Scene, generate};
use georef::camera::CameraModel;
use georef::chain::KinematicChain;

#[test]
fn calibration_file_and_report() {
    let data = generate(&Scene { seed: 11, exposures_per_strip: 10, ..Scene::default() });
    let cal = calibrate(&data.inputs, &CalibOptions::default()).unwrap();
    let file = CalibrationFile::from_calibration(&cal);
    let text = file.to_toml().unwrap();
    eprintln!("{text}");
    for key in [
        "boresight_rpy_deg",
        "lever_arm_m",
        "azimuth_zero_offset_deg",
        "focal_length_mm",
        "principal_point_offset_px",
        "k1",
    ] {
        assert!(text.contains(key), "missing {key}");
    }
    let back = CalibrationFile::from_toml(&text).unwrap();
    assert_eq!(back, file);
    // The mounting's correlations: the adjustment's, for the parameters it estimated.
    let rho = back.sigma.mounting_correlation.expect("mounting correlations in the file");
    let names = georef::chain::MOUNTING_PARAMETERS;
    for (i, a) in names.iter().enumerate() {
        for (j, b) in names.iter().enumerate() {
            let (ka, kb) = (
                cal.correlation_names.iter().position(|n| n == a),
                cal.correlation_names.iter().position(|n| n == b),
            );
            let expected = match (ka, kb) {
                _ if i == j => 1.0,
                (Some(x), Some(y)) => cal.correlation[x][y],
                _ => 0.0,
            };
            assert!((rho[i][j] - expected).abs() < 1e-12, "{a} × {b}");
        }
    }
    let cov = back.mounting_covariance().unwrap();
    let s = back.sigma.boresight_rpy_deg[1].to_radians();
    assert!((cov[(1, 1)] - s * s).abs() < 1e-18);
    // A matrix that is not a correlation is refused by key.
    let mut broken = back.clone();
    broken.sigma.mounting_correlation.as_mut().unwrap()[0][1] = 1.5;
    let err = CalibrationFile::from_toml(&broken.to_toml().unwrap()).unwrap_err().to_string();
    assert!(err.contains("sigma.mounting_correlation"), "{err}");
    KinematicChain::from_config(&back.chain).unwrap();
    let cam = CameraModel::from_config(&back.camera).unwrap();
    let f = cal.parameters.iter().find(|p| p.name == "focal_length").unwrap().value;
    assert!((cam.focal_length_px - f).abs() < 1e-6);
    assert!(CalibrationFile::from_toml(&text.replace("lever_arm_m", "lever_arm")).is_err());

    let txt = report::to_text(&cal);
    eprintln!("{txt}");
    for p in &cal.parameters {
        assert!(txt.contains(&p.name));
    }
    assert!(txt.contains("a posteriori") && txt.contains("plane") && txt.contains("height"));
    let json: serde_json::Value = serde_json::from_str(&report::to_json(&cal).unwrap()).unwrap();
    let n = cal.parameters.len();
    assert_eq!(json["correlation"].as_array().unwrap().len(), n);
    for i in 0..n {
        assert!((json["correlation"][i][i].as_f64().unwrap() - 1.0).abs() < 1e-9);
    }
}

#[test]
fn tie_points_are_estimated_and_outputs_written() {
    // A third of the points become tie points: coordinates unknown, started 0.5 m off.
    let mut data = generate(&Scene { seed: 12, exposures_per_strip: 10, ..Scene::default() });
    let mut truth = Vec::new();
    for (k, p) in data.inputs.points.iter_mut().enumerate() {
        if p.role == calib::PointRole::Check && k % 2 == 0 {
            truth.push((p.id.clone(), p.ecef_m));
            p.role = calib::PointRole::Tie;
            p.ecef_m += nalgebra::Vector3::new(0.3, -0.4, 0.2);
        }
    }
    let cal = calibrate(&data.inputs, &CalibOptions::default()).unwrap();
    assert!(!truth.is_empty() && cal.blunders.is_empty());
    assert!((cal.sigma0_aposteriori - 1.0).abs() < 0.15);
    let mut worst = 0.0f64;
    for (id, x) in &truth {
        let Some(p) = cal.points.iter().find(|p| &p.id == id) else { continue };
        let d = nalgebra::Vector3::from(p.ecef_m) - x;
        // σ are ENU; compare the 3D error with the 3D σ.
        let s3 = (p.sigma_enu_m.iter().map(|s| s * s).sum::<f64>()).sqrt();
        worst = worst.max(d.norm() / s3);
        assert!(d.norm() < 0.05, "tie point {id} off by {} m", d.norm());
    }
    eprintln!("worst tie-point |error|/σ3d: {worst:.2}");
    assert!(worst > 0.0 && worst < 3.0);
    let dir = tempfile::tempdir().unwrap();
    let files = calib::job::write_outputs(&cal, dir.path()).unwrap();
    // calibration.toml, report.json, report.txt and three plots as SVG and PNG (tests/plots.rs).
    assert_eq!(files.len(), 9);
    let init = calib::job::load_initial(&files[0]).unwrap();
    assert_eq!(init.chain, cal.chain);
}

/// A zoom camera's `[[lens.node]]` table: read from hand-written TOML, written back and read
/// again unchanged, interpolated by georef; a node that breaks the table is refused by its
/// index and its line.
#[test]
fn lens_table_round_trips_and_a_bad_node_is_refused_by_index_and_line() {
    let text = r#"
[chain]
boresight_rpy_deg = [0.0, 0.0, 0.0]
lever_arm_m = [0.0, 0.0, 0.0]

[camera]
image_width_px = 1920
image_height_px = 1080
focal_length_px = 3090.9

[sigma]
boresight_rpy_deg = [0.0, 0.0, 0.0]
lever_arm_m = [0.0, 0.0, 0.0]
zero_offset_deg = [0.0, 0.0]
focal_length_px = 0.0
principal_point_offset_px = [0.0, 0.0]
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]
sigma0 = 1.0

[[lens.node]]
position = 0
focal_length_px = 3090.9
principal_point_offset_px = [0.0, 0.0]
distortion = { k1 = -0.08, k2 = 0.01 }
sigma = { focal_length_px = 1.5, principal_point_px = [0.3, 0.3] }

[[lens.node]]
position = 8192
focal_length_px = 13000.0
principal_point_offset_px = [2.5, -1.2]
distortion = { k1 = -0.03 }

[[lens.node]]
position = 16384
focal_length_px = 61818.2
distortion = { k1 = 0.004 }
"#;
    let file = CalibrationFile::from_toml(text).unwrap();
    let lens = file.zoom_lens().unwrap().expect("a lens table");
    assert_eq!(lens.nodes().len(), 3);
    assert_eq!(lens.image_size_px(), (1920, 1080));
    let (cam, sigma) = lens.interior_at(8192.0).unwrap();
    assert!((cam.focal_length_px - 13000.0).abs() < 1e-9);
    assert_eq!(cam.cx_px, 959.5 + 2.5);
    assert_eq!(sigma.focal_length_px, 0.0, "node 1 has no σ: {sigma:?}");
    let back = CalibrationFile::from_toml(&file.to_toml().unwrap()).unwrap();
    assert_eq!(back, file);

    // Node 2 (0-based) at a position below node 1's: refused naming node 2 and its line (33).
    let bad = text.replace("position = 16384", "position = 4096");
    let e = CalibrationFile::from_toml(&bad).unwrap_err().to_string();
    assert!(e.contains("lens.node[2] (line 33)") && e.contains("node 2"), "{e}");
    // A focal length that stops growing with the zoom: node 2.
    let bad = text.replace("focal_length_px = 61818.2", "focal_length_px = 12000.0");
    let e = CalibrationFile::from_toml(&bad).unwrap_err().to_string();
    assert!(e.contains("lens.node[2] (line 33)") && e.contains("monoton"), "{e}");
    // A non-finite value: node 1 by its key.
    let bad = text.replace("k1 = -0.03", "k1 = nan");
    let e = CalibrationFile::from_toml(&bad).unwrap_err().to_string();
    assert!(e.contains("lens.node[1] (line 27)") && e.contains("k1"), "{e}");
    // An unknown key in a node is refused by name.
    let bad = text.replace("position = 8192", "position = 8192\nzoom_mm = 120.0");
    let e = CalibrationFile::from_toml(&bad).unwrap_err().to_string();
    assert!(e.contains("zoom_mm"), "{e}");
    // One node is not a table.
    let one = &text[..text.find("[[lens.node]]\nposition = 8192").unwrap()];
    let e = CalibrationFile::from_toml(one).unwrap_err().to_string();
    assert!(e.contains("at least 2"), "{e}");
    // No table: no lens.
    let none = &text[..text.find("[[lens.node]]").unwrap()];
    assert!(CalibrationFile::from_toml(none).unwrap().zoom_lens().unwrap().is_none());
}

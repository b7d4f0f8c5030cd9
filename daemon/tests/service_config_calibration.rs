//! The config file's `calibration` key: a calibration file (calib's format, relative to the
//! config file) replaces `[geometry]`, `[camera]` and the boresight σ; a missing or malformed
//! file is an error that names the key and its line.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use podd::service::config::{self, ConfigError};

fn example() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("podd.example.toml"))
        .expect("daemon/podd.example.toml")
}

/// A calibration file written by hand in calib's documented format (independent of the code
/// that reads it).
const CALIBRATION: &str = r#"
[chain]
pos_placement = "base"
mount_rpy_deg = [0.0, 0.0, 180.0]
lever_arm_m = [0.061, -0.012, 0.247]
camera_offset_m = [0.0, 0.0, 0.03]
boresight_rpy_deg = [0.101, -0.249, 0.097]

[chain.gimbal]
azimuth_zero_offset_deg = -0.19
elevation_zero_offset_deg = 0.0

[camera]
image_width_px = 1920
image_height_px = 1080
focal_length_px = 3090.4
principal_point_offset_px = [3.4, -1.9]

[camera.distortion]
k1 = -0.0215
k2 = 0.0051
k3 = 0.0
p1 = 1.0e-5
p2 = -2.1e-5

[sigma]
boresight_rpy_deg = [0.011, 0.025, 0.042]
lever_arm_m = [0.018, 0.019, 0.019]
zero_offset_deg = [0.017, 0.0]
focal_length_px = 0.61
principal_point_offset_px = [2.3, 1.4]
distortion = [0.003, 0.026, 0.0, 0.00016, 0.00024]
sigma0 = 0.92
"#;

#[test]
fn calibration_key_replaces_geometry_camera_and_boresight_sigma() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("cal")).unwrap();
    std::fs::write(dir.path().join("cal").join("calib.toml"), CALIBRATION).unwrap();
    let text = format!("calibration = \"cal/calib.toml\"\n{}", example());
    let path = dir.path().join("podd.toml");
    std::fs::write(&path, &text).unwrap();
    let c = config::load(&path).expect("valid with a calibration");
    assert_eq!(c.geometry.lever_arm_m, [0.061, -0.012, 0.247]);
    assert_eq!(c.geometry.boresight_rpy_deg, [0.101, -0.249, 0.097]);
    assert_eq!(c.geometry.mount_rpy_deg, [0.0, 0.0, 180.0]);
    assert_eq!(c.geometry.gimbal.azimuth_zero_offset_deg, -0.19);
    assert_eq!(c.camera.focal_length_px, Some(3090.4));
    assert_eq!(c.camera.principal_point_offset_px, [3.4, -1.9]);
    assert_eq!(c.camera.distortion.k1, -0.0215);
    assert_eq!(c.engine.boresight_sigma_deg, [0.011, 0.025, 0.042]);
    assert_eq!(c.engine_config().chain, c.geometry);
    // Without the key the example's own geometry stays.
    let plain = config::parse(&example(), "podd.toml").unwrap();
    assert_ne!(plain.geometry, c.geometry);
    assert!(plain.calibration.is_none());
    // What a recording stores: self-contained (parsed from an unrelated folder, without the
    // calibration file) and equal to the loaded configuration.
    let effective = c.to_effective_toml().expect("serialises");
    assert!(!effective.contains("calibration ="), "{effective}");
    let back = config::parse(&effective, "/nonexistent/config.toml").expect("self-contained");
    let mut expected = c.clone();
    expected.calibration = None;
    assert_eq!(back, expected);
    let plain_back = config::parse(&plain.to_effective_toml().unwrap(), "x.toml").unwrap();
    assert_eq!(plain_back, plain);
}

#[test]
fn missing_or_bad_calibration_file_names_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("calibration = \"nope.toml\"\n{}", example());
    let path = dir.path().join("podd.toml");
    std::fs::write(&path, &text).unwrap();
    match config::load(&path) {
        Err(ConfigError::Invalid { key, line, message, .. }) => {
            assert_eq!(key, "calibration");
            assert_eq!(line, 1);
            assert!(message.contains("nope.toml"), "{message}");
        }
        other => panic!("expected an error, got {other:?}"),
    }
    // Unknown key inside the calibration file: the error names it.
    std::fs::write(dir.path().join("nope.toml"), CALIBRATION.replace("sigma0", "sigma_zero"))
        .unwrap();
    match config::load(&path) {
        Err(ConfigError::Invalid { key, message, .. }) => {
            assert_eq!(key, "calibration");
            assert!(message.contains("sigma_zero"), "{message}");
        }
        other => panic!("expected an error, got {other:?}"),
    }
}

/// A zoom lens table, written by hand: three `[[lens.node]]` entries.
const LENS: &str = r#"
[[lens.node]]
position = 0
focal_length_px = 3090.4
principal_point_offset_px = [3.4, -1.9]
distortion = { k1 = -0.0215 }
sigma = { focal_length_px = 0.6 }

[[lens.node]]
position = 8192
focal_length_px = 13000.0
principal_point_offset_px = [4.0, -2.2]

[[lens.node]]
position = 16384
focal_length_px = 61800.0
"#;

/// The lens table from the calibration file reaches the configuration and the pipeline as a
/// zoom camera; written in podd.toml a bad node is refused at its key and line; a reload sees
/// a changed table.
#[test]
fn a_lens_table_becomes_the_zoom_camera_and_a_bad_node_is_located() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("calib.toml"), format!("{CALIBRATION}{LENS}")).unwrap();
    let path = dir.path().join("podd.toml");
    std::fs::write(&path, format!("calibration = \"calib.toml\"\n{}", example())).unwrap();
    let c = config::load(&path).expect("valid with a lens table");
    let table = c.lens.as_ref().expect("the calibration's lens table");
    assert_eq!(table.nodes.len(), 3);
    assert_eq!(table.nodes[1].focal_length_px, 13000.0);
    let p = podd::service::pipeline_config::from_config(&c).unwrap();
    let zoom = p.zoom.as_ref().expect("a zoom camera");
    let (cam, _) = zoom.lens.interior_at(8192.0).unwrap();
    assert!((cam.focal_length_px - 13000.0).abs() < 1e-9);
    assert_eq!(cam.width_px, c.camera.image_width_px);
    // The effective configuration keeps it.
    let back = config::parse(&c.to_effective_toml().unwrap(), "/nonexistent/x.toml").unwrap();
    assert_eq!(back.lens, c.lens);
    // Without a table: no zoom camera.
    let plain = config::parse(&example(), "podd.toml").unwrap();
    assert!(podd::service::pipeline_config::from_config(&plain).unwrap().zoom.is_none());

    // Written in podd.toml itself, node 2 below node 1: the error names lens.node.2 and the
    // line of its `[[lens.node]]` header.
    let text = format!("{}{}", example(), LENS.replace("position = 16384", "position = 4096"));
    let header_line = text
        .lines()
        .enumerate()
        .filter(|(_, l)| l.trim() == "[[lens.node]]")
        .nth(2)
        .map(|(i, _)| i + 1)
        .unwrap();
    match config::parse(&text, "podd.toml") {
        Err(ConfigError::Invalid { key, line, message, .. }) => {
            assert_eq!(key, "lens.node.2");
            assert_eq!(line, header_line, "{message}");
            assert!(message.contains("node 2") && message.contains("increase"), "{message}");
        }
        other => panic!("expected an error, got {other:?}"),
    }
    // A changed table is an engine change on reload.
    let inline = config::parse(&format!("{}{LENS}", example()), "podd.toml").unwrap();
    let mut changed = inline.clone();
    changed.lens.as_mut().unwrap().nodes[1].focal_length_px = 13100.0;
    assert!(config::diff(&inline, &changed).engine);
}

/// A calibration with a consider parameter (the elevation zero offset held fixed with its
/// prior σ 0.25°, `sigma.fixed`, correlated +0.99 with the boresight pitch that absorbed it):
/// podd takes its σ and the mounting correlations as they are, so the fixed value's error
/// enters the EO covariance once, through the mounting as a whole.
#[test]
fn a_consider_parameter_s_sigma_and_correlations_reach_the_engine() {
    let mut rho = [[0.0f64; 8]; 8];
    for (i, row) in rho.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    rho[1][7] = 0.99;
    rho[7][1] = 0.99;
    let rows: Vec<String> = rho
        .iter()
        .map(|r| format!("[{}]", r.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(", ")))
        .collect();
    let cal = CALIBRATION
        .replace("zero_offset_deg = [0.017, 0.0]", "zero_offset_deg = [0.017, 0.25]")
        + &format!(
            "mounting_correlation = [{}]\nfixed = [\"elevation_zero_offset\"]\n",
            rows.join(", ")
        );
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("calib.toml"), &cal).unwrap();
    let path = dir.path().join("podd.toml");
    std::fs::write(&path, format!("calibration = \"calib.toml\"\n{}", example())).unwrap();
    let c = config::load(&path).expect("valid with a consider parameter");
    assert_eq!(c.engine.zero_offset_sigma_deg, [0.017, 0.25]);
    assert_eq!(c.engine.mounting_correlation.unwrap()[1][7], 0.99);
    // A name that is no parameter is refused, naming the key.
    std::fs::write(
        dir.path().join("calib.toml"),
        cal.replace("elevation_zero_offset\"]", "tilt\"]"),
    )
    .unwrap();
    let e = config::load(&path).unwrap_err().to_string();
    assert!(e.contains("sigma.fixed"), "{e}");
}

/// Recalibrating from an earlier calibration (`podctl calibrate --initial FILE`): its σ are
/// the prior σ of what the new adjustment holds fixed.
#[test]
fn an_earlier_calibration_s_sigma_are_the_prior_of_a_recalibration() {
    let file = calib::output::CalibrationFile::from_toml(CALIBRATION).unwrap();
    let p = podd::calibration::prior_sigmas_of_file(&file);
    assert_eq!(p.boresight_rpy_deg, [0.011, 0.025, 0.042]);
    assert_eq!(p.lever_arm_m, [0.018, 0.019, 0.019]);
    assert_eq!(p.zero_offset_deg, [0.017, 0.0]);
    assert_eq!(p.focal_length_px, 0.61);
    assert_eq!(p.principal_point_offset_px, [2.3, 1.4]);
    assert_eq!(p.distortion, [0.003, 0.026, 0.0, 0.00016, 0.00024]);
}

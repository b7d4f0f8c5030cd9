//! `podctl export` checked by independent readers (`export_check.py`: the `mcap` package for the
//! recording, pyproj for positions and projections, numpy for rotations, shapely for polygons,
//! xml.etree for KML) on a recording of a short podsim tower-crane run (steady nadir camera 40 m
//! above flat ground, 25 fps, pod swaying ±0.3° roll / ±0.2° pitch with a 4 s period):
//!
//! * ODM `geo.txt`: the yaw/pitch/roll give back, through ODM's own `compute_opk` matrices and
//!   OpenSfM's `rotation_from_opk`, the recorded camera rotation; the angles are steady;
//! * Applanix: UTM zone, datum and GPS week in the header agree with pyproj's zone parameters
//!   and the recorded GPS times; easting/northing and grid ω/φ/κ agree with pyproj;
//! * Metashape: coordinate system, angle convention and columns named; values agree;
//! * GeoJSON and KML: exposure centres, footprints (corners project back onto the sensor
//!   corners) and located targets with 95 % ellipses consistent with the recorded σ's;
//! * Parquet: `eos.parquet` / `targets.parquet` read with pyarrow and DuckDB (row counts, column
//!   types, values, GeoParquet metadata, WKB points).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use georef::camera::CameraModel;
use podd::record::writer::{Recorder, RecorderConfig};
use podd_core::locate::locate;
use podd_core::pipeline::{EventKind, Output as PipelineOutput, Pipeline, RunItem, Step};
use podd_rig::replay::load_emit_folder;
use podsim::scenario::Scenario;

const DURATION_S: i64 = 6;

/// The daemon configuration recorded in the metadata: the example file with the scenario's
/// camera and the ground (the site's ellipsoidal height, 50 m) as `[target]` surface.
fn config_toml() -> String {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("podd.example.toml");
    let text = std::fs::read_to_string(example).unwrap();
    let start = text.find("[camera]\n").expect("[camera] in the example");
    let end = start + text[start..].find("\n# ----").expect("section after [camera]");
    let camera = "[camera]
image_width_px = 1920
image_height_px = 1080
focal_length_mm = 17.0
pixel_pitch_um = 5.5
principal_point_offset_px = [3.2, -2.1]

[camera.distortion]
k1 = -0.021
k2 = 0.0048
k3 = 0.0
p1 = 1.2e-5
p2 = -2.0e-5
";
    let text = format!("{}{}{}", &text[..start], camera, &text[end..]);
    assert!(text.contains("[target]\nheight_m = 0.0\n"));
    text.replace("[target]\nheight_m = 0.0\n", "[target]\nheight_m = 50.0\n")
}

/// The recording (made once): podsim events through the pipeline into the recorder, as the live
/// path does, with a few `?LOCATE`s answered and recorded on `/target`.
fn recording() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, tempfile::TempDir)> = OnceLock::new();
    let (_, rec) = DIR.get_or_init(|| {
        let emit = tempfile::tempdir().unwrap();
        let s = Scenario::load("tower-crane").expect("built-in scenario");
        podsim::emit::emit(podsim::world::World::new(s), DURATION_S * 1_000_000_000, emit.path())
            .expect("podsim emit");
        let scenario_text = std::fs::read_to_string(emit.path().join("scenario.toml")).unwrap();
        let s = Scenario::from_toml("scenario.toml", &scenario_text).unwrap();
        let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
        let config_text = config_toml();
        let daemon_cfg = podd::service::config::parse(&config_text, "config.toml").unwrap();
        let camera = CameraModel::from_config(&daemon_cfg.camera).unwrap();
        let events = load_emit_folder(emit.path()).unwrap();

        let rec_dir = tempfile::tempdir().unwrap();
        let mut rc = RecorderConfig::new(rec_dir.path());
        rc.max_file_duration_ns = i64::MAX;
        rc.metadata.insert("config.toml".into(), config_text);
        rc.metadata.insert("scenario.toml".into(), scenario_text);
        let mut rec = Recorder::create(rc).unwrap();
        let mut p = Pipeline::new(&cfg).unwrap();
        let mut n_eo = 0usize;
        let (mut n_health, mut next_health_ns) = (0u64, i64::MIN);
        p.run_with(&events, |p, item| match item {
            RunItem::Step(Step::Event(ev)) => {
                let host_ns = ev.host_ns.ns();
                let first = match &ev.kind {
                    EventKind::PosBytes(b) => p.first_byte_estimate_ns(host_ns, b.len()),
                    _ => host_ns,
                };
                rec.write_event(ev, first).unwrap();
                // A HEALTH report once a second, as the daemon records it: the CAN bus down in
                // every third (so the table has both), the devices' rates varying.
                if host_ns >= next_health_ns {
                    next_health_ns = host_ns + 1_000_000_000;
                    n_health += 1;
                    rec.write_health(host_ns, &health_report(n_health, n_eo)).unwrap();
                }
            }
            RunItem::Step(Step::Tick(_)) => {}
            RunItem::Output { host_ns, output: PipelineOutput::Decoded(d) } => {
                rec.write_decoded(host_ns.ns(), &d).unwrap()
            }
            RunItem::Output { host_ns, output: PipelineOutput::Eo(eo) } => {
                rec.write_eo(host_ns.ns(), &eo, p.engine().leap_seconds()).unwrap();
                n_eo += 1;
                // Every 25th exposure: the image centre and a point near a corner.
                if n_eo.is_multiple_of(25) && !eo.flags.degraded {
                    for (u, v) in [(959.5, 539.5), (1800.0, 100.0)] {
                        let surface =
                            podd::service::config::target_surface(&daemon_cfg.target).unwrap();
                        let t =
                            locate(&camera, &*surface, daemon_cfg.target.pixel_sigma_px, &eo, u, v)
                                .unwrap();
                        rec.write_target(host_ns.ns(), &t, None).unwrap();
                    }
                }
            }
        });
        rec.finish().unwrap();
        (emit, rec_dir)
    });
    rec.path()
}

/// The `n`th HEALTH report of the synthetic recording (`eos` so far), in the socket's form.
fn health_report(n: u64, eos: usize) -> podd::service::gpsd_json::Message {
    use podd::service::gpsd_json::{DeviceHealth, Health, Message};
    let dev = |name: &str, ok: bool, rate_hz: f64| DeviceHealth {
        name: name.into(),
        path: None,
        ok,
        rate_hz,
        errors: n / 2,
        reason: (!ok).then(|| "azimuth encoder silent for 1.2 s".to_string()),
        latency: None,
        sync: None,
        camera: None,
    };
    Message::Health(Health {
        status: format!("report {n}"),
        devices: vec![
            dev("pos", true, 200.0 + n as f64),
            dev("gnss", true, 10.0),
            dev("can", !n.is_multiple_of(3), 600.0),
        ],
        eos: eos as u64,
        degraded: 0,
        degraded_reasons: Default::default(),
        clients: 1,
        dropped: 0,
        klv: None,
        recording: None,
    })
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `podctl export --format FORMAT` of the recording into a file; returns the file and the
/// `--json` summary.
fn export(format: &str, dir: &Path) -> (PathBuf, serde_json::Value) {
    let file = dir.join(format!("export.{format}"));
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["--json", "export", "--format", format, s(recording()), "--out", s(&file)])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{format}: {} {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (file, serde_json::from_slice(&o.stdout).unwrap())
}

/// Runs `export_check.py KIND RECORDING FILE ARGS…`; returns its JSON summary.
fn check(kind: &str, file: &Path, args: &[&str]) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/export_check.py");
    let o = Command::new("python3")
        .arg(script)
        .args([kind, s(recording()), s(file)])
        .args(args)
        .output()
        .expect("python3 on PATH (pip install -r requirements-test.txt)");
    assert!(
        o.status.success(),
        "export_check.py {kind} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    eprintln!("{kind}: {v}");
    v
}

#[test]
fn odm_geo_txt_angles_are_odms_and_steady() {
    let d = tempfile::tempdir().unwrap();
    let (file, summary) = export("odm", d.path());
    // Bound on the angle rates: the pod sways ±0.3° roll and ±0.2° pitch with a 4 s period
    // (peak rate 2π·0.3°/4 s = 0.47°/s) and the POS attitude errors are 0.005–0.015° random
    // walks; 2°/s is 4× the physical rate. The DJI convention podd wrote before (pitch −89.8°
    // at nadir) swung yaw and roll by ~3° per 40 ms frame (75°/s).
    let v = check("odm", &file, &["2.0"]);
    assert_eq!(v["rows"], summary["exported"]);
    assert!(v["rows"].as_u64().unwrap() > 100, "{v}");
    // Nadir: pitch and roll within a degree of 0.
    for k in ["pitch_range_deg", "roll_range_deg"] {
        for x in v[k].as_array().unwrap() {
            assert!(x.as_f64().unwrap().abs() < 1.0, "{k}: {v}");
        }
    }
}

#[test]
fn applanix_header_carries_zone_datum_and_gps_week() {
    let d = tempfile::tempdir().unwrap();
    let (file, summary) = export("applanix", d.path());
    let v = check("applanix", &file, &[]);
    assert_eq!(v["rows"], summary["exported"]);
    // Wuhan, 114.36°E 30.53°N: zone 50 north; scenario start 2026-05-10 02:30 UTC = GPS week 2418 (a Sunday: day 0).
    assert_eq!(v["epsg"], 32650);
    assert_eq!(v["gps_week"], 2418);
}

#[test]
fn metashape_reference_names_crs_and_angles() {
    let d = tempfile::tempdir().unwrap();
    let (file, summary) = export("metashape", d.path());
    let v = check("metashape", &file, &[]);
    assert_eq!(v["rows"], summary["exported"]);
}

#[test]
fn geojson_has_exposures_footprints_and_target_ellipses() {
    let d = tempfile::tempdir().unwrap();
    let (file, summary) = export("geojson", d.path());
    assert_eq!(summary["surface"], true);
    let v = check("geojson", &file, &[]);
    assert_eq!(v["exposures"], summary["exported"]);
    assert_eq!(v["targets"], summary["targets"]);
    assert!(v["targets"].as_u64().unwrap() >= 4, "{v}");
}

#[test]
fn kml_is_xml_with_the_same_geometry() {
    let d = tempfile::tempdir().unwrap();
    let (file, summary) = export("kml", d.path());
    let v = check("kml", &file, &[]);
    assert_eq!(v["exposures"], summary["exported"]);
    assert_eq!(v["targets"], summary["targets"]);
}

#[test]
fn parquet_tables_read_back_with_pyarrow_and_duckdb() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("pq");
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["--json", "export", "--format", "parquet", s(recording()), "--out", s(&out)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let v = check("parquet", &out, &[]);
    assert_eq!(v["eo_rows"], summary["exported"]);
    assert_eq!(v["target_rows"], summary["targets"]);
    // HEALTH: a row per device per report; the recording's daemon had pos, gnss and can.
    eprintln!(
        "health: {} rows of {} reports, {}",
        v["health_rows"], v["health_reports"], v["devices"]
    );
    assert!(v["health_reports"].as_u64().unwrap() >= 2, "{v}");
    for dev in ["pos", "gnss", "can"] {
        assert!(v["devices"].as_array().unwrap().iter().any(|d| d == dev), "{dev}: {v}");
    }
    // Without --out there is nowhere to put the tables.
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["export", "--format", "parquet", s(recording())])
        .output()
        .unwrap();
    assert!(!o.status.success());
}

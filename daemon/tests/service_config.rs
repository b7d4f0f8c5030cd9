//! The config file: the annotated example parses, bad files name the key and line, SIGHUP diff.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use podd::service::config::{self, ConfigError, DeviceId};

fn example_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("podd.example.toml")
}

fn example() -> String {
    std::fs::read_to_string(example_path()).expect("daemon/podd.example.toml")
}

/// Replaces the first line starting with `prefix` by `with`; panics if absent (so a test
/// cannot silently stop testing anything when the example changes).
fn edit(text: &str, prefix: &str, with: &str) -> String {
    let mut done = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if !done && l.starts_with(prefix) {
                done = true;
                with.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "no line starts with {prefix:?}");
    out.join("\n") + "\n"
}

/// 1-based line number of the first line starting with `prefix`.
fn line_of(text: &str, prefix: &str) -> usize {
    text.lines().position(|l| l.starts_with(prefix)).expect(prefix) + 1
}

fn invalid(text: &str) -> (String, usize, usize, String, String) {
    invalid_with(config::parse, text)
}

fn invalid_with(
    parse: fn(&str, &str) -> Result<config::Config, ConfigError>,
    text: &str,
) -> (String, usize, usize, String, String) {
    match parse(text, "t.toml") {
        Err(e @ ConfigError::Invalid { .. }) => {
            let shown = e.to_string();
            eprintln!("{shown}");
            let ConfigError::Invalid { key, line, column, message, .. } = e else { unreachable!() };
            (key, line, column, message, shown)
        }
        other => panic!("expected an Invalid error, got {other:?}"),
    }
}

#[test]
fn example_parses_with_its_values() {
    let c = config::load(&example_path()).expect("example must be valid");
    // Values as written in the example file.
    assert_eq!(c.devices.pos.path, Path::new("/dev/ttyUSB0"));
    assert_eq!(c.devices.pos.baud, 230_400);
    assert_eq!(String::from(c.devices.pos.framing), "8N1");
    assert_eq!(c.devices.pos.startup_commands.len(), 6);
    assert_eq!(c.devices.can.as_ref().unwrap().iface.as_deref(), Some("can0"));
    assert_eq!(c.devices.can.as_ref().unwrap().profile.elevation.node, 2);
    assert_eq!(c.devices.pps.len(), 1);
    assert_eq!(c.devices.gpio[0].line, 17);
    assert_eq!(c.geometry.lever_arm_m, [0.12, -0.03, 0.25]);
    assert_eq!(c.camera.image_width_px, 6000);
    assert_eq!(c.clock.leap_seconds, Some(18));
    assert_eq!(c.outputs.tcp_port, 2948);
    assert_eq!(c.outputs.chrony_sock.as_deref(), Some(Path::new("/run/chrony/podd.sock")));
    assert_eq!(c.recording.rotate_s, 3600);
    let e = c.engine_config();
    assert_eq!(e.options.exposure.frame_period_ns, 500_000_000);
    assert_eq!(e.chain, c.geometry);
}

/// The commented `[clock.trigger_pps_reports]` table of the example, uncommented, reaches the
/// engine; without it the source is unused.
/// The same for `[clock.trigger_exposure_reports]`.
#[test]
fn trigger_exposure_reports_table_reaches_the_engine() {
    let c = config::load(&example_path()).unwrap();
    assert_eq!(c.engine_config().trigger_exposure_reports, None);
    let text = example()
        .replace("# [clock.trigger_exposure_reports]", "[clock.trigger_exposure_reports]")
        .replace("# frame_ns = 138000", "frame_ns = 138000")
        .replace(
            "# [clock.trigger_exposure_reports.envelope]",
            "[clock.trigger_exposure_reports.envelope]",
        )
        .replace("# latency_min_ns = 335000", "latency_min_ns = 335000")
        .replace(
            "# latency_sigma_ns = 2000.0\n# bucket_ns = 500000000",
            "latency_sigma_ns = 2000.0\nbucket_ns = 500000000",
        );
    let c = config::parse(&text, "exposure-reports.toml").unwrap();
    let r = c.engine_config().trigger_exposure_reports.expect("the table");
    assert_eq!(
        (r.frame_ns, r.envelope.bucket_ns, r.envelope.latency_min_ns, r.envelope.latency_sigma_ns),
        (138_000, 500_000_000, 335_000, 2e3)
    );
    // Out of range: the key is named.
    let bad = text.replace("latency_min_ns = 335000", "latency_min_ns = -5");
    let e = config::parse(&bad, "exposure-reports.toml").unwrap_err().to_string();
    assert!(e.contains("clock.trigger_exposure_reports.envelope.latency_min_ns"), "{e}");
}

#[test]
fn trigger_pps_reports_table_reaches_the_engine() {
    let c = config::load(&example_path()).unwrap();
    assert_eq!(c.engine_config().trigger_pps_reports, None);
    let text = example()
        .replace("# [clock.trigger_pps_reports]", "[clock.trigger_pps_reports]")
        .replace("# bucket_ns = 2000000000", "bucket_ns = 2000000000")
        .replace("# latency_min_ns = 555000", "latency_min_ns = 555000")
        .replace("# latency_sigma_ns = 110000.0", "latency_sigma_ns = 110000.0");
    let c = config::parse(&text, "reports.toml").unwrap();
    let r = c.engine_config().trigger_pps_reports.expect("the table");
    assert_eq!(
        (r.bucket_ns, r.latency_min_ns, r.latency_sigma_ns),
        (2_000_000_000, 555_000, 110e3)
    );
}

#[test]
fn defaults_fill_optional_tables() {
    // Only required keys: outputs/recording/clock default, no optional devices.
    let text = r#"
[devices.pos]
path = "/dev/ttyUSB0"
baud = 115200
[geometry]
[camera]
image_width_px = 100
image_height_px = 80
focal_length_px = 120.0
[engine]
strobe_source = "trigger_board"
gimbal_present = false
max_extrapolation_ns = 0
max_wait_ns = 1
pos_sigma_max_age_ns = 1
default_position_sigma_m = [1.0, 1.0, 1.0]
default_attitude_sigma_deg = [1.0, 1.0, 1.0]
encoder_sigma_rad = [0.0, 0.0]
boresight_sigma_deg = [0.0, 0.0, 0.0]
[engine.exposure]
frame_period_ns = 40000000
exposure_ns = 0
strobe_edge = "middle"
mark_sigma_ns = 1.0
"#;
    let c = config::parse(text, "min.toml").unwrap();
    // The [engine] table is the engine's own FusionOptions: left-out keys take its defaults.
    let e = c.engine_config();
    assert_eq!(e.options.mark_input, 1);
    assert_eq!(e.options.buffer_samples, 4096);
    assert_eq!(e.options.gimbal_accel_sigma_rps2, 1.0);
    assert_eq!(e.options.exposure.strobe_edge, podd_core::fusion::exposure::StrobeEdge::Middle);
    assert_eq!(c.outputs.tcp_port, 2948);
    assert_eq!(c.outputs.tcp_addr.to_string(), "127.0.0.1");
    assert!(c.devices.can.is_none() && c.devices.gnss.is_none());
    assert_eq!(String::from(c.devices.pos.framing), "8N1");
}

#[test]
fn unknown_key_names_key_and_line() {
    let text = edit(&example(), "framing = \"8N1\"", "framng = \"8N1\"");
    let want = line_of(&text, "framng");
    let (key, line, column, message, shown) = invalid(&text);
    assert_eq!(key, "devices.pos.framng", "{shown}");
    assert_eq!((line, column), (want, 1), "{shown}");
    assert!(message.contains("unknown field"), "{shown}");
    assert!(shown.starts_with(&format!("t.toml:{want}:1: devices.pos.framng:")), "{shown}");
}

#[test]
fn unknown_table_is_an_error() {
    let text = example() + "\n[telemetry]\nrate = 1\n";
    let want = line_of(&text, "[telemetry]");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "telemetry", "{shown}");
    assert_eq!(line, want, "{shown}");
    assert!(message.contains("unknown field"), "{shown}");
}

#[test]
fn wrong_type_names_key_and_line() {
    let text = edit(&example(), "tcp_port = 2948", "tcp_port = \"2948\"");
    let want = line_of(&text, "tcp_port");
    let (key, line, column, _, shown) = invalid(&text);
    assert_eq!(key, "outputs.tcp_port", "{shown}");
    // The span is the value: after `tcp_port = `.
    assert_eq!((line, column), (want, 12), "{shown}");
}

#[test]
fn missing_required_key_names_key() {
    let text = edit(&example(), "baud = 230400", "");
    let want = line_of(&text, "[devices.pos]");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "devices.pos.baud", "{shown}");
    assert!(message.contains("missing field `baud`"), "{shown}");
    // Reported at the table that lacks it.
    assert!(line >= want && line < want + 12, "{shown} (table at {want})");
}

#[test]
fn negative_baud_is_a_bad_value() {
    let text = edit(&example(), "baud = 230400", "baud = -9600");
    let want = line_of(&text, "baud = -9600");
    let (key, line, column, message, shown) = invalid(&text);
    assert_eq!(key, "devices.pos.baud", "{shown}");
    assert_eq!((line, column), (want, 8), "{shown}");
    assert!(message.contains("-9600"), "{shown}");
}

#[test]
fn pos_error_correlation_time_takes_one_or_six_values() {
    let c = config::load(&example_path()).unwrap();
    assert_eq!(
        c.devices.pos.error_correlation_time_s,
        Some(vec![60.0, 60.0, 60.0, 100.0, 100.0, 100.0])
    );
    let text =
        edit(&example(), "error_correlation_time_s", "error_correlation_time_s = [60.0, 100.0]");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "devices.pos.error_correlation_time_s", "{shown}");
    assert_eq!(line, line_of(&text, "error_correlation_time_s"), "{shown}");
    assert!(message.contains("one value or six"), "{shown}");
}

#[test]
fn non_standard_baud_is_rejected_by_validation() {
    let text = edit(&example(), "baud = 9600", "baud = 12345");
    let want = line_of(&text, "baud = 12345");
    let (key, line, column, message, shown) = invalid(&text);
    assert_eq!(key, "devices.gnss.baud", "{shown}");
    assert_eq!((line, column), (want, 8), "{shown}");
    assert!(message.contains("12345 is not a standard baud rate"), "{shown}");
}

#[test]
fn bad_framing_and_enum_values() {
    let text = edit(&example(), "framing = \"8N1\"", "framing = \"9Q1\"");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "devices.pos.framing", "{shown}");
    assert_eq!(line, line_of(&text, "framing = \"9Q1\""));
    assert!(message.contains("9Q1"), "{shown}");

    let text = edit(&example(), "transport = \"socketcan\"", "transport = \"usb\"");
    let (key, line, _, _, shown) = invalid(&text);
    assert_eq!(key, "devices.can.transport", "{shown}");
    assert_eq!(line, line_of(&text, "transport = \"usb\""));
}

#[test]
fn mounting_and_lens_tolerances_must_be_sigmas() {
    let text =
        edit(&example(), "lever_arm_sigma_m = ", "lever_arm_sigma_m = [0.005, -0.01, 0.005]");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "engine.lever_arm_sigma_m", "{shown}");
    assert_eq!(line, line_of(&text, "lever_arm_sigma_m = "));
    assert!(message.contains("-0.01"), "{shown}");
    let text = edit(&example(), "principal_point_px = ", "principal_point_px = [1.0, nan]");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "camera.sigma.principal_point_px", "{shown}");
    assert_eq!(line, line_of(&text, "principal_point_px = "));
    assert!(message.contains("principal_point_px"), "{shown}");
    // The example's tolerances reach the pipeline.
    let c = config::parse(&example(), "t.toml").unwrap();
    assert_eq!(c.engine.lever_arm_sigma_m, [0.005; 3]);
    assert_eq!(c.camera.sigma.principal_point_px, [1.0, 1.0]);
}

#[test]
fn key_in_array_of_tables_is_located() {
    let text = edit(&example(), "line = 17", "line = -1");
    let (key, line, _, _, shown) = invalid(&text);
    assert_eq!(key, "devices.gpio.0.line", "{shown}");
    assert_eq!(line, line_of(&text, "line = -1"));
}

#[test]
fn semantic_checks_locate_their_key() {
    let text = edit(&example(), "iface = \"can0\"", "");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "devices.can.iface", "{shown}");
    // The key is absent: located at its table's header.
    assert_eq!(line, line_of(&text, "[devices.can]"), "{shown}");
    assert!(message.contains("socketcan"), "{shown}");

    let text = edit(&example(), "frame_period_ns = 500000000", "frame_period_ns = 0");
    let (key, line, _, _, shown) = invalid(&text);
    assert_eq!(key, "engine.exposure.frame_period_ns", "{shown}");
    assert_eq!(line, line_of(&text, "frame_period_ns = 0"));
}

#[test]
fn track_and_detection_input_keys_are_checked_by_key_and_line() {
    let text = edit(&example(), "confirm_m = 3", "confirm_m = 9");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "track.confirm_m", "{shown}");
    assert_eq!(line, line_of(&text, "confirm_m = 9"), "{shown}");
    assert!(message.contains("confirm_n"), "{shown}");
    let text = edit(&example(), "gate_chi2 = 13.82", "gate_chi2 = -1.0");
    let (key, line, _, _, shown) = invalid(&text);
    assert_eq!(
        (key.as_str(), line),
        ("track.gate_chi2", line_of(&text, "gate_chi2 = -1.0")),
        "{shown}"
    );
    let text = edit(&example(), "# [inputs.detections]", "[inputs.detections]");
    let text = edit(&text, "# udp = \"127.0.0.1:5600\"", "udp = \"localhost\"");
    let (key, line, _, _, shown) = invalid(&text);
    assert_eq!(key, "inputs.detections.udp", "{shown}");
    assert_eq!(line, line_of(&text, "udp = \"localhost\""), "{shown}");
    let text = edit(&example(), "# udp = \"127.0.0.1:5600\"", "udp = \"127.0.0.1:5600\"");
    let text = edit(&text, "# [inputs.detections]", "[inputs.detections]");
    let c = config::parse(&text, "t.toml").unwrap();
    assert_eq!(c.inputs.detections.unwrap().udp.port(), 5600);
    assert_eq!(c.track, podd_core::track::TrackConfig::default());
}

#[test]
fn syntax_error_has_a_line() {
    let text = edit(&example(), "tcp_port = 2948", "tcp_port = = 2948");
    let (key, line, _, _, shown) = invalid(&text);
    assert_eq!(line, line_of(&text, "tcp_port = = 2948"), "{shown}");
    assert_eq!(key, "outputs.tcp_port", "{shown}");
}

#[test]
fn missing_file_is_an_io_error() {
    let e = config::load(Path::new("/nonexistent/podd.toml")).unwrap_err();
    assert!(matches!(e, ConfigError::Io { .. }));
    assert!(e.to_string().starts_with("/nonexistent/podd.toml: "), "{e}");
}

#[test]
fn diff_reports_only_what_changed() {
    let base = example();
    let a = config::parse(&base, "a").unwrap();
    assert!(config::diff(&a, &a.clone()).is_empty());

    let b = config::parse(&edit(&base, "baud = 9600", "baud = 4800"), "b").unwrap();
    let d = config::diff(&a, &b);
    assert_eq!(d.devices, vec![DeviceId::Gnss]);
    assert!(!d.engine && !d.outputs && !d.recording);

    let c = config::parse(&edit(&base, "line = 17", "line = 18"), "c").unwrap();
    let d = config::diff(&a, &c);
    assert_eq!(
        d.devices,
        vec![
            DeviceId::Gpio("/dev/gpiochip0".into(), 17),
            DeviceId::Gpio("/dev/gpiochip0".into(), 18)
        ]
    );

    let e = config::parse(&edit(&base, "lever_arm_m = ", "lever_arm_m = [0.0, 0.0, 0.0]"), "e")
        .unwrap();
    let d = config::diff(&a, &e);
    assert!(d.devices.is_empty() && d.engine && !d.outputs);

    let f = config::parse(&edit(&base, "tcp_port = 2948", "tcp_port = 2950"), "f").unwrap();
    let d = config::diff(&a, &f);
    assert!(d.devices.is_empty() && !d.engine && d.outputs);
}

#[test]
fn summary_names_what_will_be_opened() {
    let c = config::load(&example_path()).unwrap();
    assert_eq!(
        c.summary(),
        "pos /dev/ttyUSB0 230400 8N1; gnss /dev/ttyS1 9600; can socketcan can0; 1 pps, 1 gpio; \
         tcp 127.0.0.1:2948; unix /run/podd/podd.sock; chrony /run/chrony/podd.sock; \
         recording /var/lib/podd/recordings"
    );
}

#[test]
fn klv_names_must_be_st0601_strings() {
    let c = config::parse(&example(), "t.toml").unwrap();
    assert_eq!(c.outputs.klv.mission_id, "podd");
    assert_eq!(c.outputs.klv.country_coding_method, 14);
    for bad in ["\"\"", "\"Überflug\"", &format!("\"{}\"", "x".repeat(128))] {
        let text = edit(&example(), "mission_id = ", &format!("mission_id = {bad}"));
        let (key, line, _, message, shown) = invalid(&text);
        assert_eq!(key, "outputs.klv.mission_id", "{shown}");
        assert_eq!(line, line_of(&text, "mission_id = "), "{shown}");
        assert!(message.contains("printable ASCII"), "{shown}");
    }
}

/// The example's commented `[clock.sync_grid]` table, uncommented, reaches the engine; with
/// podd as the SYNC producer as well it is refused by key and line, and so is a phase outside
/// the period.
#[test]
fn sync_grid_table_reaches_the_engine_and_conflicts_are_refused() {
    let c = config::load(&example_path()).unwrap();
    assert_eq!(c.engine_config().sync_grid, None);
    let mut text = example();
    for key in [
        "[clock.sync_grid]",
        "period_ns = 5000000",
        "phase_ns = 0",
        "[clock.sync_grid.envelope]",
        "latency_min_ns = 55000",
        "latency_sigma_ns = 2000.0",
        "bucket_ns = 250000000",
        "window_buckets = 40",
        "stale_after_ns = 1000000000",
        "single_message_sigma_ns = 135000.0",
    ] {
        text = edit(&text, &format!("# {key}"), key);
    }
    let c = config::parse(&text, "grid.toml").unwrap();
    let g = c.engine_config().sync_grid.expect("the table");
    assert_eq!((g.period_ns, g.phase_ns), (5_000_000, 0));
    assert_eq!(
        (g.envelope.latency_min_ns, g.envelope.bucket_ns, g.envelope.single_message_sigma_ns),
        (55_000, 250_000_000, 135e3)
    );
    let (key, line, _, message, _) =
        invalid(&edit(&text, "sync_period_ns = 0", "sync_period_ns = 5000000"));
    assert_eq!(key, "clock.sync_grid");
    assert_eq!(line, line_of(&text, "[clock.sync_grid]"));
    assert!(message.contains("podd produces SYNC"), "{message}");
    let (key, line, _, _, _) = invalid(&edit(&text, "phase_ns = 0", "phase_ns = 5000000"));
    assert_eq!((key.as_str(), line), ("clock.sync_grid.phase_ns", line_of(&text, "phase_ns = 0")));
}

/// A GTX grid (PROJ's vertical-grid format) of `rows × cols` 1° nodes from (−1°, −1°), all
/// `value_m`.
fn gtx(rows: i32, cols: i32, value_m: f32) -> Vec<u8> {
    let mut b = Vec::new();
    for x in [-1.0f64, -1.0, 1.0, 1.0] {
        b.extend_from_slice(&x.to_be_bytes());
    }
    b.extend_from_slice(&rows.to_be_bytes());
    b.extend_from_slice(&cols.to_be_bytes());
    for _ in 0..rows * cols {
        b.extend_from_slice(&value_m.to_be_bytes());
    }
    b
}

#[test]
fn sea_level_surface_needs_a_readable_absolute_geoid_grid() {
    use georef::surface::SurfaceKind;
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("g.gtx");
    std::fs::write(&grid, gtx(3, 3, 25.0)).unwrap();
    let sea = |extra: &str| {
        let t = edit(&example(), "surface = \"ellipsoid\"", "surface = \"sea-level\"");
        edit(&t, "# geoid_grid = ", extra)
    };
    // A good grid: parsed, and the surface built from it is sea level on that grid.
    let text = sea(&format!("geoid_grid = {:?}", grid.display().to_string()));
    let text = edit(&text, "tide_m = ", "tide_m = 1.5");
    let c = config::parse_checked(&text, "t.toml").unwrap();
    assert_eq!(c.target.surface, SurfaceKind::SeaLevel);
    let s = config::target_surface(&c.target).unwrap();
    assert_eq!(s.kind(), SurfaceKind::SeaLevel);
    let h = s.height_at(0.0, 0.0).unwrap();
    assert!((h.height_m - 26.5).abs() < 1e-9 && (h.sigma_m - 1.0).abs() < 1e-12, "{h:?}");
    // The effective configuration (what a recording stores) keeps the grid.
    let back = config::parse(&c.to_effective_toml().unwrap(), "effective.toml").unwrap();
    assert_eq!(back.target, c.target);

    // No grid: named at the surface key.
    let text = sea("");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "target.surface", "{shown}");
    assert_eq!(line, line_of(&text, "surface = \"sea-level\""), "{shown}");
    assert!(message.contains("geoid_grid") && message.contains("required"), "{shown}");
    // A relative path; a missing file, a truncated grid (found by the daemon's load, not by
    // the parse a recording's configuration gets): named at the grid key.
    std::fs::write(dir.path().join("short.gtx"), &gtx(3, 3, 1.0)[..60]).unwrap();
    // A header claiming 2³⁰ × 2³⁰ values (4 EiB) in a 44-byte file: refused before reading.
    let mut huge = gtx(1, 1, 1.0);
    huge[16..32].copy_from_slice(&[1e-8f64.to_be_bytes(), 1e-8f64.to_be_bytes()].concat());
    huge[32..40]
        .copy_from_slice(&[(1i32 << 30).to_be_bytes(), (1i32 << 30).to_be_bytes()].concat());
    std::fs::write(dir.path().join("huge.gtx"), &huge).unwrap();
    // TIFFs go to the GeoTIFF reader (georef's geoid_pyproj test reads real ones against PROJ).
    std::fs::write(dir.path().join("bad.tif"), b"II*\0\x08\0\0\0\0\0").unwrap();
    std::fs::write(dir.path().join("big.tif"), b"II+\0\x08\0\0\0").unwrap();
    for (value, want, checked) in [
        ("\"egm96_15.gtx\"".to_string(), "absolute", false),
        (format!("{:?}", dir.path().join("absent.gtx").display().to_string()), "absent.gtx", true),
        (
            format!("{:?}", dir.path().join("short.gtx").display().to_string()),
            "GTX header says",
            true,
        ),
        (
            format!("{:?}", dir.path().join("huge.gtx").display().to_string()),
            "the file has 44",
            true,
        ),
        (format!("{:?}", dir.path().join("bad.tif").display().to_string()), "GeoTIFF: ", true),
        (
            format!("{:?}", dir.path().join("big.tif").display().to_string()),
            "BigTIFF geoid grids are not supported",
            true,
        ),
    ] {
        let text = sea(&format!("geoid_grid = {value}"));
        if checked {
            assert!(config::parse(&text, "t.toml").is_ok(), "{value}");
        }
        let (key, line, _, message, shown) = invalid_with(config::parse_checked, &text);
        assert_eq!(key, "target.geoid_grid", "{shown}");
        assert_eq!(line, line_of(&text, "geoid_grid = "), "{shown}");
        assert!(message.contains(want), "{shown}");
    }
    // An unknown surface, and σ's that are not σ's.
    let text = edit(&example(), "surface = \"ellipsoid\"", "surface = \"geoid\"");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(key, "target.surface", "{shown}");
    assert_eq!(line, line_of(&text, "surface = \"geoid\""), "{shown}");
    assert!(message.contains("sea-level"), "{shown}");
    for k in ["tide_sigma_m", "geoid_sigma_m"] {
        let text = edit(&example(), &format!("{k} = "), &format!("{k} = -0.5"));
        let (key, line, _, _, shown) = invalid(&text);
        assert_eq!(key, format!("target.{k}"), "{shown}");
        assert_eq!(line, line_of(&text, &format!("{k} = -0.5")), "{shown}");
    }
}

/// Issue 17's crashes, refused by `--check` with key and line: a buffer the size of memory, a
/// PPS window of 2⁶⁴−1 edges (capacity overflow), NaN σ, rotate_bytes = 0; and a "file" that
/// never ends is not read to exhaustion.
#[test]
fn values_that_crashed_the_daemon_are_refused_by_key_and_line() {
    let text = example();
    for (prefix, with, key) in [
        ("buffer_samples = ", "buffer_samples = 4294967295", "engine.buffer_samples"),
        ("rotate_bytes = ", "rotate_bytes = 0", "recording.rotate_bytes"),
        // Counted files, so a burst of reloads pruned real recordings away: refused, pointing
        // at keep_bytes / keep_age_s.
        ("keep_bytes = ", "keep_files = 20", "recording.keep_files"),
        ("keep_bytes = ", "keep_bytes = 1000", "recording.keep_bytes"),
        (
            "default_position_sigma_m = ",
            "default_position_sigma_m = [nan, 0.05, 0.08]",
            "engine.default_position_sigma_m",
        ),
    ] {
        let bad = edit(&text, prefix, with);
        let (k, line, _, message, _) = invalid(&bad);
        assert_eq!(k, key, "{message}");
        assert_eq!(line, line_of(&bad, with), "{message}");
    }
    for v in ["18446744073709551615", "100000"] {
        let with = format!("window_edges = {v}");
        let bad = edit(&text, "window_edges = 64", &with);
        let (k, line, _, message, _) = invalid(&bad);
        // 2⁶⁴−1 does not fit the type (serde says so); 100000 is outside the range.
        assert!(k.starts_with("clock.host_pps"), "{k}: {message}");
        assert_eq!(line, line_of(&bad, &with), "{message}");
    }
    match config::load(Path::new("/dev/zero")) {
        Err(ConfigError::Io { message, .. }) => {
            assert!(message.contains("larger than"), "{message}")
        }
        other => panic!("/dev/zero: {other:?}"),
    }
}

/// A PixelIsPoint GeoTIFF DEM of `n × n` nodes 0.01° apart from the north-west node
/// (`north`, `west`), heights `h(row, column)` m.
fn dem_tif(north: f64, west: f64, n: u32, h: impl Fn(u32, u32) -> f32) -> Vec<u8> {
    use tiff::encoder::{TiffEncoder, colortype::Gray32Float};
    use tiff::tags::Tag;
    let mut out = std::io::Cursor::new(Vec::new());
    {
        let mut enc = TiffEncoder::new(&mut out).unwrap();
        let mut img = enc.new_image::<Gray32Float>(n, n).unwrap();
        let e = img.encoder();
        e.write_tag(Tag::GeoKeyDirectoryTag, &[1u16, 1, 1, 2, 1024, 0, 1, 2, 1025, 0, 1, 2][..])
            .unwrap();
        e.write_tag(Tag::ModelPixelScaleTag, &[0.01, 0.01, 0.0][..]).unwrap();
        e.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, west, north, 0.0][..]).unwrap();
        let data: Vec<f32> =
            (0..n).flat_map(|r| (0..n).map(move |c| (r, c))).map(|(r, c)| h(r, c)).collect();
        img.write_data(&data).unwrap();
    }
    out.into_inner()
}

#[test]
fn terrain_surface_needs_a_dem_and_its_vertical_datum() {
    use georef::surface::SurfaceKind;
    let dir = tempfile::tempdir().unwrap();
    // 11 × 11 nodes over 0.1° N…0.0° N, 0.0° E…0.1° E, H = 100 m + 1 m per column eastward.
    let dem = dir.path().join("dem.tif");
    std::fs::write(&dem, dem_tif(0.1, 0.0, 11, |_, c| 100.0 + c as f32)).unwrap();
    let grid = dir.path().join("g.gtx");
    std::fs::write(&grid, gtx(3, 3, 25.0)).unwrap();
    let dem_key = format!("dem = {:?}", dem.display().to_string());
    let terrain = |extra: &[(&str, &str)]| {
        let mut t = edit(&example(), "surface = \"ellipsoid\"", "surface = \"terrain\"");
        for (prefix, with) in extra {
            t = edit(&t, prefix, with);
        }
        t
    };
    // An ellipsoidal DEM: heights as they are, σ = dem_sigma_m.
    let text = terrain(&[
        ("# dem = ", &dem_key),
        ("dem_vertical = ", "dem_vertical = \"ellipsoid\""),
        ("dem_sigma_m = ", "dem_sigma_m = 3.0"),
    ]);
    let c = config::parse_checked(&text, "t.toml").unwrap();
    let s = config::target_surface(&c.target).unwrap();
    assert_eq!(s.kind(), SurfaceKind::Terrain);
    let h = s.height_at(0.05f64.to_radians(), 0.05f64.to_radians()).unwrap();
    assert!((h.height_m - 105.0).abs() < 1e-4 && h.sigma_m == 3.0, "{h:?}");
    let back = config::parse(&c.to_effective_toml().unwrap(), "effective.toml").unwrap();
    assert_eq!(back.target, c.target);
    // Orthometric (EGM96-style) on the geoid grid: H + N, σ = √(σ_dem² + σ_geoid²).
    let grid_key = format!("geoid_grid = {:?}", grid.display().to_string());
    let text = terrain(&[
        ("# dem = ", &dem_key),
        ("# geoid_grid = ", &grid_key),
        ("dem_sigma_m = ", "dem_sigma_m = 3.0"),
        ("geoid_sigma_m = ", "geoid_sigma_m = 4.0"),
    ]);
    let c = config::parse_checked(&text, "t.toml").unwrap();
    let s = config::target_surface(&c.target).unwrap();
    let h = s.height_at(0.05f64.to_radians(), 0.05f64.to_radians()).unwrap();
    assert!((h.height_m - 130.0).abs() < 1e-4 && (h.sigma_m - 5.0).abs() < 1e-12, "{h:?}");

    // No DEM: at the surface key.
    let text = terrain(&[]);
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(
        (key.as_str(), line),
        ("target.surface", line_of(&text, "surface = \"terrain\"")),
        "{shown}"
    );
    assert!(message.contains("target.dem") && message.contains("required"), "{shown}");
    // Orthometric without a geoid grid: at dem_vertical.
    let text = terrain(&[("# dem = ", &dem_key)]);
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(
        (key.as_str(), line),
        ("target.dem_vertical", line_of(&text, "dem_vertical = ")),
        "{shown}"
    );
    assert!(message.contains("geoid_grid"), "{shown}");
    // A relative path, a missing file, a geoid grid that does not cover the DEM: at dem.
    std::fs::write(dir.path().join("far.gtx"), {
        let mut g = gtx(3, 3, 25.0);
        g[0..8].copy_from_slice(&40.0f64.to_be_bytes());
        g
    })
    .unwrap();
    for (dem_value, grid_value, want) in [
        ("\"dem.tif\"".to_string(), grid_key.clone(), "absolute"),
        (
            format!("{:?}", dir.path().join("absent.tif").display().to_string()),
            grid_key.clone(),
            "absent.tif",
        ),
        (
            format!("{:?}", dem.display().to_string()),
            format!("geoid_grid = {:?}", dir.path().join("far.gtx").display().to_string()),
            "does not cover the DEM",
        ),
    ] {
        let dem_line = format!("dem = {dem_value}");
        let text = terrain(&[("# dem = ", &dem_line), ("# geoid_grid = ", &grid_value)]);
        let (key, line, _, message, shown) = invalid_with(config::parse_checked, &text);
        assert_eq!((key.as_str(), line), ("target.dem", line_of(&text, "dem = ")), "{shown}");
        assert!(message.contains(want), "{shown}");
    }
    // σ's and spellings.
    let text = edit(&example(), "dem_sigma_m = ", "dem_sigma_m = -1.0");
    let (key, line, _, _, shown) = invalid(&text);
    assert_eq!(
        (key.as_str(), line),
        ("target.dem_sigma_m", line_of(&text, "dem_sigma_m = ")),
        "{shown}"
    );
    let text = edit(&example(), "dem_vertical = ", "dem_vertical = \"egm2008\"");
    let (key, line, _, message, shown) = invalid(&text);
    assert_eq!(
        (key.as_str(), line),
        ("target.dem_vertical", line_of(&text, "dem_vertical = ")),
        "{shown}"
    );
    assert!(message.contains("geoid") && message.contains("ellipsoid"), "{shown}");
    // The older name "egm96" still means "geoid".
    let text = edit(&example(), "dem_vertical = ", "dem_vertical = \"egm96\"");
    let c = podd::service::config::parse(&text, "podd.toml").expect("egm96 is accepted");
    assert_eq!(c.target.dem_vertical, podd_core::locate::DemVerticalKind::Geoid);
}

/// `[devices.camera]`: a valid camera (with the lens table it needs) parses into its VISCA
/// link and inquiry; each bad value is refused naming its key and line.
#[test]
fn zoom_camera_device_is_validated_by_key_and_line() {
    const LENS: &str = "\n[[lens.node]]\nposition = 0\nfocal_length_px = 3090.9\n\n[[lens.node]]\nposition = 16384\nfocal_length_px = 61818.2\n";
    let camera = |keys: &str| format!("\n[devices.camera]\n{keys}\n");
    let good = example()
        + &camera(
            "path = \"/dev/ttyUSB1\"\nbaud = 38400\nreply_latency_ns = 8000000\nreply_jitter_ns = 2000000",
        )
        + LENS;
    let c = config::parse(&good, "t.toml").unwrap();
    let cam = c.devices.camera.as_ref().unwrap();
    assert_eq!(cam.inquiry(), vec![0x81, 0x09, 0x04, 0x47, 0xFF]);
    let link = cam.link();
    assert_eq!(
        (link.baud, link.reply_latency_ns, link.reply_jitter_ns),
        (38400, 8_000_000, Some(2_000_000))
    );
    assert_eq!(cam.poll_hz, 20.0);
    // VISCA over IP: the line time of the payload is the network's (µs), not a UART's.
    let udp = example() + &camera("udp = \"192.168.0.100:52381\"") + LENS;
    let c = config::parse(&udp, "t.toml").unwrap();
    assert_eq!(c.devices.camera.as_ref().unwrap().link().baud, config::VISCA_IP_BAUD);

    for (keys, lens, want_key, at) in [
        ("path = \"/dev/ttyUSB1\"\npoll_hz = 0.0", LENS, "devices.camera.poll_hz", "poll_hz"),
        ("path = \"/dev/ttyUSB1\"\nudp = \"10.0.0.5:52381\"", LENS, "devices.camera.udp", "udp ="),
        ("udp = \"10.0.0.5\"", LENS, "devices.camera.udp", "udp ="),
        ("path = \"/dev/ttyUSB1\"\naddress = 9", LENS, "devices.camera.address", "address"),
        ("path = \"/dev/ttyUSB1\"\nbaud = 9601", LENS, "devices.camera.baud", "baud = 9601"),
        ("path = \"/dev/ttyUSB1\"", "", "devices.camera", "[devices.camera]"),
    ] {
        let text = example() + &camera(keys) + lens;
        let want = line_of(&text, at);
        let (key, line, _, _, shown) = invalid(&text);
        assert_eq!(key, want_key, "{shown}");
        assert_eq!(line, want, "{shown}");
    }
}

/// `poll_focus` adds the focus inquiry to each poll, and `[[lens.node]] focus` makes focus the
/// lens table's second index; nodes sharing a position without (increasing) focus are refused
/// naming the node and its line.
#[test]
fn focus_polling_and_a_focus_indexed_lens_table_parse() {
    let lens = "\n[[lens.node]]\nposition = 0\nfocal_length_px = 3090.9\n\n[[lens.node]]\nposition = 16384\nfocus = 4096\nfocal_length_px = 61733.9\n\n[[lens.node]]\nposition = 16384\nfocus = 49152\nfocal_length_px = 62661.2\n";
    let text =
        example() + "\n[devices.camera]\npath = \"/dev/ttyUSB1\"\npoll_focus = true\n" + lens;
    let c = config::parse(&text, "t.toml").unwrap();
    let cam = c.devices.camera.as_ref().unwrap();
    assert_eq!(
        cam.inquiries(),
        vec![vec![0x81, 0x09, 0x04, 0x47, 0xFF], vec![0x81, 0x09, 0x04, 0x48, 0xFF]]
    );
    assert_eq!(cam.inquiry().len(), 10);
    let zl = c.lens.as_ref().unwrap().zoom_lens(c.camera.image_width_px, c.camera.image_height_px);
    assert!(zl.unwrap().has_focus());
    // The second tele node without its focus.
    let at = text.rfind("focus = 49152\n").unwrap();
    let bad = format!("{}{}", &text[..at], &text[at + "focus = 49152\n".len()..]);
    let (key, line, _, _, shown) = invalid(&bad);
    assert_eq!(key, "lens.node.2", "{shown}");
    assert!(shown.contains("focus"), "{shown}");
    let (at, _) = bad.match_indices("\n[[lens.node]]").last().unwrap();
    let header = bad[..at].matches('\n').count() + 2;
    assert!((header..=header + 3).contains(&line), "line {line}, node at {header}: {shown}");
}

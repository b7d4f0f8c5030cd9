//! Scenario parsing: built-ins load, unknown keys are rejected by name, values are range-checked,
//! and every example under `scenarios/` parses.
#![allow(clippy::unwrap_used)]

use podsim::scenario::{BUILTIN, Scenario, ScenarioError};

#[test]
fn builtins_parse_and_match_the_paper_rig() {
    assert_eq!(BUILTIN.len(), 4);
    for (name, _) in BUILTIN {
        let s = Scenario::load(name).unwrap();
        assert_eq!(&s.name, name);
    }
    let s = Scenario::load("tower-crane").unwrap();
    assert_eq!((s.camera.width_px, s.camera.height_px), (1920, 1080));
    assert_eq!((s.camera.pixel_pitch_um, s.camera.focal_length_mm), (5.5, 17.0));
    let n = podsim::control_points::generate(&s.site, &s.control_points, s.seed).len();
    assert_eq!(n, 99);
}

#[test]
fn every_scenario_file_in_the_folder_parses() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            Scenario::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 2);
}

fn with(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from}");
    text.replacen(from, to, 1)
}

#[test]
fn unknown_keys_are_rejected_by_name() {
    let base = BUILTIN[0].1;
    for (from, to, key) in [
        ("[site]\n", "[site]\nlatitude = 3.0\n", "latitude"),
        ("fps = 25.0", "fps = 25.0\nfocal = 3", "focal"),
        ("[pos.errors]\n", "[pos.errors]\nrol_deg = { sigma = 1, tau_s = 2 }\n", "rol_deg"),
        ("kind = \"cable_shuttle\"", "kind = \"cable_shuttle\"\nspeed = 3", "speed"),
        ("mode = \"fixed\"", "mode = \"fixed\"\nrate = 3", "rate"),
    ] {
        let err = Scenario::from_toml("t", &with(base, from, to)).unwrap_err();
        assert!(matches!(err, ScenarioError::Parse { .. }), "{err}");
        assert!(err.to_string().contains(key), "{key}: {err}");
    }
    let t =
        format!("{base}\n[[faults]]\nat_s = 1\nkind = \"stall\"\ndevice = \"pos\"\nbogus = 1\n");
    assert!(Scenario::from_toml("t", &t).unwrap_err().to_string().contains("bogus"));
}

#[test]
fn values_are_range_checked() {
    let base = BUILTIN[0].1;
    for (from, to) in [
        ("rate_hz = 1.0\nsentences", "rate_hz = 20.0\nsentences"),
        ("latency_min_ms = 1.0", "latency_min_ms = 5.0"),
        (
            "resolution_bits = 20, zero_offset_deg = 12.5",
            "resolution_bits = 40, zero_offset_deg = 12.5",
        ),
        ("start_utc = \"2026-05-10T02:30:00\"", "start_utc = \"yesterday\""),
        ("sentences = [\"GGA\", \"GSA\"", "sentences = [\"GGA\", \"XYZ\""),
        ("focal_length_mm = 17.0", "focal_length_mm = 0.0"),
        ("cruise_speed_mps = 1.5", "cruise_speed_mps = -1.5"),
        ("north_m = { sigma = 0.02, tau_s = 60.0 }", "north_m = { sigma = 0.02, tau_s = 0.0 }"),
    ] {
        let err = Scenario::from_toml("t", &with(base, from, to)).unwrap_err();
        assert!(matches!(err, ScenarioError::Invalid { .. }), "{from}: {err}");
    }
    // A fault missing the parameter its kind needs.
    let t = format!("{base}\n[[faults]]\nat_s = 1\nkind = \"bit_errors\"\ndevice = \"pos\"\n");
    assert!(Scenario::from_toml("t", &t).unwrap_err().to_string().contains("ber"));
    assert!(Scenario::load("no-such-scenario").is_err());
}

#[test]
fn cli_faults_parse_with_the_same_schema() {
    use podsim::scenario::{FaultKind, FaultSpec, FaultTarget};
    let f = FaultSpec::parse_cli("kind=unplug,at_s=12,duration_s=3,device=pos").unwrap();
    assert_eq!(
        (f.kind, f.at_s, f.duration_s, f.device),
        (FaultKind::Unplug, 12.0, 3.0, Some(FaultTarget::Pos))
    );
    let f =
        FaultSpec::parse_cli("kind=bit_errors,at_s=1,duration_s=2,device=gnss,ber=1e-4").unwrap();
    assert_eq!(f.ber, Some(1e-4));
    assert!(FaultSpec::parse_cli("kind=unplug,at_s=1").unwrap_err().to_string().contains("device"));
    assert!(
        FaultSpec::parse_cli("kind=stall,at_s=1,device=pos,colour=red")
            .unwrap_err()
            .to_string()
            .contains("colour")
    );
    assert!(FaultSpec::parse_cli("kind=melt,at_s=1").is_err());
}

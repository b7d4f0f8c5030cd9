//! `podctl calibrate --zoom` end to end (issue 15, item 5): podsim's `zoom-calibration`
//! scenario (the paper's cable rig with tower-crane-uncalibrated's injected mounting errors,
//! `[nominal]` and sensor errors; the lens held at six steps 17–340 mm) is emitted for 20 s;
//! the built podctl calibrates on podd's own fusion of the raw streams; then `podd --replay
//! … --calibration` loads the `[[lens.node]]` table on a second flight (another seed).
//!
//! Truth is podsim's lens (`ZoomSpec::lens_at`) and its own evaluation in podd's report, never
//! the code under test.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use podsim::scenario::Scenario;
use serde_json::Value;

const SECONDS: i64 = 20;

fn scenario(seed: u64) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../sim-devices/scenarios/zoom-calibration.toml");
    let mut s = Scenario::load(path.to_str().unwrap()).unwrap();
    s.seed = seed;
    s
}

fn emit(seed: u64, dir: &Path) {
    podsim::emit::emit(podsim::world::World::new(scenario(seed)), SECONDS * 1_000_000_000, dir)
        .unwrap();
}

fn podctl_zoom(
    dir: &Path,
    every: &str,
    out: &Path,
    report: &Path,
    extra: &[&str],
) -> std::process::Output {
    let truth = dir.join("truth");
    Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["calibrate", "--zoom", "--every", every, "--check-points", "30"])
        .arg("--data")
        .arg(dir)
        .arg("--control-points")
        .arg(truth.join("control_points.csv"))
        .arg("--observations")
        .arg(truth.join("observations.csv"))
        .args(extra)
        .arg("--out")
        .arg(out)
        .arg("--report")
        .arg(report)
        .output()
        .unwrap()
}

fn podd_replay(dir: &Path, calibration: Option<&Path>, report: &Path) -> Value {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_podd"));
    cmd.arg("--replay").arg(dir).arg("--report").arg(report);
    if let Some(c) = calibration {
        cmd.arg("--calibration").arg(c);
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "podd failed: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(report).unwrap()).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn zoom_calibration_refuses_tele_principal_points_and_its_table_locates_honestly() {
    let tmp = tempfile::tempdir().unwrap();
    let rig: PathBuf = tmp.path().join("rig");
    let flight: PathBuf = tmp.path().join("flight");
    emit(2015, &rig);
    emit(7, &flight);
    // All interior parameters free: with the paper's POS attitude bias (0.015°, τ 100 s, a
    // constant over 20 s) the tele steps' principal points trade with the boresight (a
    // rotation of offset/f): refused, named, no file.
    let out = tmp.path().join("zoom.toml");
    let o = podctl_zoom(&rig, "4", &out, &tmp.path().join("r0"), &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    eprintln!("{stderr}");
    assert!(!o.status.success(), "an undetermined tele principal point must be refused");
    assert!(stderr.contains("principal_point_x0@0x4000"), "{stderr}");
    assert!(!out.exists(), "no calibration file may be written");
    // The principal point held at the nominal value, its stated σ (5 px) a consider parameter.
    let report = tmp.path().join("r1");
    let o = podctl_zoom(&rig, "2", &out, &report, &["--fix", "principal_point"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    eprintln!("{stderr}\n{}", String::from_utf8_lossy(&o.stdout));
    assert!(o.status.success(), "{stderr}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.matches("[[lens.node]]").count(), 6, "{text}");
    let zoom: Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("zoom.json")).unwrap()).unwrap();
    assert!(zoom["left_out"]["moving"].as_u64().unwrap() > 0);
    let spec = scenario(2015).camera.zoom.unwrap();
    let steps = zoom["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 6);
    for st in steps {
        let n = &st["node"];
        let p = n["position"].as_u64().unwrap() as f64;
        let truth = spec.lens_at(p);
        let t_f = truth.f_mm / 5.5e-3;
        let (v, s) = (f(&n["focal_length_px"]), f(&n["sigma"]["focal_length_px"]));
        let (k1, sk1) = (f(&n["distortion"]["k1"]), f(&n["sigma"]["distortion"][0]));
        eprintln!(
            "step {p:>6}: f {v:.2} ± {s:.2} px (truth {t_f:.2}, {:+.2}σ), k1 {k1:.5} ± {sk1:.5} \
             (truth {:.5}, {:+.2}σ)",
            (v - t_f) / s,
            truth.k1,
            (k1 - truth.k1) / sk1
        );
        assert!(((v - t_f) / s).abs() < 3.0, "f at {p}");
        assert!(((k1 - truth.k1) / sk1).abs() < 3.0, "k1 at {p}");
    }
    // podd loads the table and locates another flight's points: never hazardously misleading,
    // σ not overconfident. (With the nominal mounting the same flight's plane RMSE is
    // 0.221 m, `podd --replay DIR` without `--calibration`.)
    let cal = podd_replay(&flight, Some(&out), &tmp.path().join("cal.json"));
    let c = &cal["counts"];
    eprintln!(
        "flight seed 7 with the zoom calibration: plane RMSE {:.4} m (predicted {:.4}), NEES \
         {:.2}, max d² {:.2}, hazardous {}",
        f(&cal["rmse_plane_m"]),
        f(&cal["predicted_rmse_plane_m"]),
        f(&cal["nees_mean"]),
        f(&c["max_mahalanobis2"]),
        c["hazardous"],
    );
    assert_eq!(c["hazardous"].as_u64(), Some(0));
    assert!(f(&c["max_mahalanobis2"]) < 30.0);
    // 2 dof: NEES 2 is honest; the file's interior σ are taken as independent of the mounting
    // (georef's propagation), which makes podd's σ conservative, never overconfident.
    assert!(f(&cal["nees_mean"]) < 2.4, "NEES {}", cal["nees_mean"]);
    // The nominal mounting's error on this flight is 0.22 m: the calibration must beat it by far.
    assert!(f(&cal["rmse_plane_m"]) < 0.1, "plane RMSE {}", cal["rmse_plane_m"]);
}

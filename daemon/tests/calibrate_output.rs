//! `podctl calibrate`'s output streams: the report on stdout (report.txt's text, or with
//! `--json` one `CALIBRATION` object holding report.json's content), progress on stderr; and a
//! closed stdout ends it quietly (exit 141, no panic). On 20 s of podsim's
//! `tower-crane-uncalibrated` (the result's quality is calibrate_cli's business).
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::{Command, Stdio};

use podsim::scenario::Scenario;
use serde_json::Value;

fn calibrate(dir: &Path, out: &Path, report: &Path, extra: &[&str]) -> Command {
    let truth = dir.join("truth");
    let mut c = Command::new(env!("CARGO_BIN_EXE_podctl"));
    c.arg("calibrate")
        .arg("--data")
        .arg(dir)
        .arg("--control-points")
        .arg(truth.join("control_points.csv"))
        .arg("--observations")
        .arg(truth.join("observations.csv"))
        .args(["--check-points", "66"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .arg("--report")
        .arg(report);
    c
}

#[test]
fn the_report_goes_to_stdout_and_progress_to_stderr() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rig");
    let scenario = Scenario::load("tower-crane-uncalibrated").unwrap();
    podsim::emit::emit(podsim::world::World::new(scenario), 20_000_000_000, &dir).unwrap();
    let (out, report) = (tmp.path().join("calib.toml"), tmp.path().join("report"));

    let o = calibrate(&dir, &out, &report, &["--json"]).output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1, "one JSON object on stdout: {stdout}\n{stderr}");
    let v: Value = serde_json::from_str(lines[0]).unwrap();
    assert_eq!(v["class"], "CALIBRATION");
    let on_disk: Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(v["report"], on_disk, "the object holds report.json");
    assert!(stderr.contains("podctl calibrate: ") && stderr.contains("exposures"), "{stderr}");
    assert!(!stderr.contains(&lines[0][..40]), "the report is not on stderr");

    let o = calibrate(&dir, &out, &report, &[]).output().unwrap();
    let text = std::fs::read_to_string(report.join("report.txt")).unwrap();
    assert_eq!(String::from_utf8_lossy(&o.stdout), text, "report.txt on stdout");

    let mut child = calibrate(&dir, &out, &report, &[])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    let code = child.wait().unwrap().code();
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(code, Some(141), "{err}");
}

//! Real clients accept podsim's output: the independent NovAtel CRC scanner of the test data
//! (`tools/novscan.py`), can-utils' `log2asc` on the candump log, and gpsd itself on the GNSS
//! pty with `gpspipe -w` showing 3-D fixes at the scenario's site.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use podd_testkit::{testdata, wait_for};
use podsim::scenario::Scenario;

fn emit(dir: &Path, seconds: f64) -> Scenario {
    let s = Scenario::load("tower-crane").unwrap();
    podsim::emit::emit(podsim::world::World::new(s.clone()), (seconds * 1e9) as i64, dir).unwrap();
    s
}

fn tool(name: &str) -> PathBuf {
    let out = Command::new("sh").arg("-c").arg(format!("command -v {name}")).output().unwrap();
    assert!(out.status.success(), "{name} not installed (see .ci/run)");
    PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
}

#[test]
fn novscan_accepts_every_emitted_frame() {
    let dir = tempfile::tempdir().unwrap();
    emit(dir.path(), 10.0);
    let out = Command::new("python3")
        .arg(testdata().join("tools/novscan.py"))
        .arg(dir.path().join("pos.bin"))
        .output()
        .expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let count =
        |k: &str| v[k].as_object().unwrap().values().map(|n| n.as_u64().unwrap()).sum::<u64>();
    let frames = count("long_header_frames_crc_ok") + count("short_header_frames_crc_ok");
    let times = std::fs::read_to_string(dir.path().join("pos.times.csv")).unwrap();
    let rows = times.lines().skip(1).filter(|l| !l.is_empty()).count() as u64;
    assert_eq!(frames, rows, "novscan frames vs frames podsim wrote");
    assert_eq!(count("long_crc_fail_candidates") + count("short_crc_fail_candidates"), 0);
    assert_eq!(v["bytes_not_in_valid_frames"], 0);
    assert!(v["short_header_frames_crc_ok"]["INSPVAS(508)"].as_u64().unwrap() >= 1990);
}

#[test]
fn log2asc_reads_the_candump_log() {
    let dir = tempfile::tempdir().unwrap();
    emit(dir.path(), 5.0);
    let log = dir.path().join("can.log");
    let lines = std::fs::read_to_string(&log).unwrap().lines().filter(|l| !l.is_empty()).count();
    let out = Command::new(tool("log2asc")).arg("-I").arg(&log).arg("can0").output().unwrap();
    assert!(out.status.success());
    let asc = String::from_utf8(out.stdout).unwrap();
    let frames = asc.lines().filter(|l| l.contains(" Rx ")).count();
    assert!(lines > 1000, "{lines} CAN frames");
    assert_eq!(frames, lines, "log2asc frames vs candump lines");
}

#[test]
fn gpsd_reports_3d_fixes_at_the_site_from_the_gnss_pty() {
    let gpsd = tool("gpsd");
    let gpspipe = tool("gpspipe");
    let dir = tempfile::tempdir().unwrap();
    let mut s = Scenario::load("tower-crane").unwrap();
    s.gnss.rate_hz = 5.0;
    let link = dir.path().join("gnss");
    s.transports.gnss_link = link.to_string_lossy().into_owned();
    s.transports.pos_link = dir.path().join("pos").to_string_lossy().into_owned();
    let (site_lat, site_lon) = (s.site.lat_deg, s.site.lon_deg);
    let opts = podsim::run::RunOptions {
        duration_ns: Some(12_000_000_000),
        rig_file: dir.path().join("rig.json"),
        truth_dir: dir.path().join("truth"),
    };
    let sim = std::thread::spawn(move || {
        let world = podsim::world::World::new(s);
        let mut enc = podsim::protocol_encoders::ProtocolEncoders::new(&world.scenario);
        podsim::run::run(world, &mut enc, None, &opts).map(|_| ()).map_err(|e| e.to_string())
    });
    wait_for("podsim's GNSS pty link", Duration::from_secs(5), || link.exists());
    let port = podd_testkit::free_tcp_port();
    let mut daemon = Command::new(gpsd)
        .args(["-N", "-n", "-b", "-S", &port.to_string()])
        .arg(&link)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let out = Command::new(gpspipe)
        .args(["-w", "-n", "40", &format!("127.0.0.1:{port}")])
        .output()
        .unwrap();
    let _ = daemon.kill();
    let _ = daemon.wait();
    sim.join().unwrap().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let fixes: Vec<serde_json::Value> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["class"] == "TPV" && v["mode"] == 3)
        .collect();
    assert!(fixes.len() >= 3, "gpsd 3-D fixes: {}\n{text}", fixes.len());
    for f in &fixes {
        let (lat, lon) = (f["lat"].as_f64().unwrap(), f["lon"].as_f64().unwrap());
        // The antenna rides the cable up to ±30 m from the site origin.
        assert!(
            (lat - site_lat).abs() < 0.001 && (lon - site_lon).abs() < 0.001,
            "fix {lat} {lon}"
        );
    }
    eprintln!("gpspipe session:\n{}", text.lines().take(12).collect::<Vec<_>>().join("\n"));
}

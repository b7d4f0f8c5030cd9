//! The systemd unit `daemon/podd.service`: `systemd-analyze verify` is clean and
//! `systemd-analyze security --offline=yes` scores an overall exposure ≤ 2.0 (chrony's unit
//! scores 3.7, gpsd's 9.6). Needs `systemd-analyze` (Debian package `systemd`); fails without.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn unit_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("podd.service")
}

fn analyze(args: &[&str]) -> Output {
    Command::new("systemd-analyze").args(args).output().unwrap_or_else(|e| {
        panic!("systemd-analyze not runnable ({e}); install the `systemd` package")
    })
}

/// The overall exposure from `systemd-analyze security` output.
fn overall_exposure(stdout: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.contains("Overall exposure level for"))
        .unwrap_or_else(|| panic!("no overall exposure line in:\n{stdout}"));
    let value = line.rsplit(": ").next().and_then(|v| v.split_whitespace().next());
    value.and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("cannot parse {line:?}"))
}

#[test]
fn exposure_parser_reads_systemd_lines() {
    // Lines as systemd 252 prints them (chrony's Debian unit).
    let s = "✗ UMask=   Files created by service are world-readable by default   0.1\n\n\
             → Overall exposure level for chrony.service: 3.7 OK 🙂\n";
    assert_eq!(overall_exposure(s), 3.7);
}

#[test]
fn security_exposure_is_at_most_2() {
    let unit = unit_path();
    let out = analyze(&["security", "--offline=yes", "--no-pager", unit.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let exposure = overall_exposure(&stdout);
    eprintln!("podd.service exposure: {exposure}");
    assert!(exposure <= 2.0, "exposure {exposure} > 2.0:\n{stdout}");
}

#[test]
fn verify_is_clean() {
    // verify checks that ExecStart exists, so point it at the podd binary cargo built.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(unit_path()).unwrap();
    assert!(text.contains("ExecStart=/usr/bin/podd "), "ExecStart moved; update this test");
    let text = text
        .replace("ExecStart=/usr/bin/podd ", &format!("ExecStart={} ", env!("CARGO_BIN_EXE_podd")));
    let copy = dir.path().join("podd.service");
    std::fs::write(&copy, text).unwrap();
    // The man pages of Documentation= are checked where they are installed (package_deb.rs).
    let out = analyze(&["verify", "--man=no", "--no-pager", copy.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let ours: Vec<&str> = stderr.lines().filter(|l| l.contains("podd")).collect();
    assert!(out.status.success() && ours.is_empty(), "verify: {:?}\n{stderr}", out.status);

    // The check can fail: a misspelt key is reported.
    let bad = dir.path().join("bad.service");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&copy).unwrap().replace("WatchdogSec=", "WatchdogSecs="),
    )
    .unwrap();
    let out = analyze(&["verify", "--man=no", "--no-pager", bad.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("Unknown key 'WatchdogSecs'"));
}

#[test]
fn unit_has_the_service_contract() {
    let text = std::fs::read_to_string(unit_path()).unwrap();
    let has = |l: &str| text.lines().any(|x| x.trim() == l);
    for line in [
        "Type=notify",
        "Restart=on-failure",
        "NotifyAccess=main",
        "DevicePolicy=closed",
        "DeviceAllow=char-ttyUSB rw",
        "DeviceAllow=char-ttyS rw",
        "SupplementaryGroups=dialout",
        "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6 AF_CAN AF_NETLINK",
        "ProtectSystem=strict",
    ] {
        assert!(has(line), "podd.service lacks `{line}`");
    }
    assert!(text.lines().any(|l| l.starts_with("WatchdogSec=")), "no WatchdogSec");
}

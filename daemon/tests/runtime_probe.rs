//! `podd --config FILE --check --probe`: every configured device opened, listened to, and
//! judged by podd's own decoders. On podsim's rig every device is usable (exit 0, counts of
//! frames, sentences, encoder positions per axis and trigger-board reports); on ptys that
//! carry random bytes and a bus with no node, each device is named with what it lacks (exit 3).
//!
//! The probe listens 3 s; podsim's POS logs at 100 Hz, its GNSS at 1–10 Hz and its encoders at
//! 200 Hz, so every count is tens at least even on a loaded machine; the asserts ask for ≥ 1.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::io::Write;
use std::os::fd::AsFd;
use std::process::Command;

use runtime_common::{free_port, start_podsim, write_config};

fn probe(cfg: &std::path::Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_podd"))
        .args(["--config".as_ref(), cfg.as_os_str(), "--check".as_ref(), "--probe".as_ref()])
        .args(["--probe-s", "3"])
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The count after `key ` in `line`.
fn count(line: &str, key: &str) -> u64 {
    let at = line.find(&format!("{key} ")).unwrap_or_else(|| panic!("no {key} in {line}"));
    line[at + key.len() + 1..].split([',', ')']).next().unwrap().trim().parse().unwrap()
}

fn line_of<'a>(out: &'a str, device: &str) -> &'a str {
    out.lines().find(|l| l.starts_with(&format!("{device}: "))).unwrap_or_else(|| panic!("{out}"))
}

#[test]
fn on_podsims_rig_every_device_is_usable() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = write_config(d, free_port(), |t| t);
    let mut sim = start_podsim(d, 8.0);
    // podsim makes its ptys and bus at once; the probe's 3 s fit in its 8 s.
    std::thread::sleep(std::time::Duration::from_millis(500));
    let (code, out, err) = probe(&cfg);
    eprintln!("{out}{err}");
    assert_eq!(code, 0, "{out}{err}");
    let pos = line_of(&out, "pos");
    assert!(pos.starts_with("pos: ok"), "{pos}");
    assert!(count(pos, "novatel_frames") > 0 && count(pos, "crc_failures") == 0, "{pos}");
    let gnss = line_of(&out, "gnss");
    assert!(gnss.starts_with("gnss: ok") && count(gnss, "nmea_sentences") > 0, "{gnss}");
    let can = line_of(&out, "can");
    assert!(can.starts_with("can: ok"), "{can}");
    for k in ["azimuth_positions", "elevation_positions", "trigger_reports"] {
        assert!(count(can, k) > 0, "{k}: {can}");
    }
    assert!(out.ends_with(": ok\n"), "{out}");
    sim.join();
}

#[test]
fn garbage_silence_and_an_empty_bus_are_named_device_by_device() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = write_config(d, free_port(), |t| t);
    // Two ptys in place of the POS and GNSS ports: random bytes on the POS, nothing on the
    // GNSS; the bus folder exists with no node on it.
    let mut masters = Vec::new();
    for name in ["pos", "gnss"] {
        let pty = nix::pty::openpty(None, None).unwrap();
        let slave = nix::unistd::ttyname(pty.slave.as_fd()).unwrap();
        // Non-blocking master: a full pty (before podd opens it, after it exits) drops the
        // writer's bytes instead of blocking it.
        use nix::fcntl::{FcntlArg, OFlag, fcntl};
        fcntl(pty.master.as_fd(), FcntlArg::F_SETFL(OFlag::O_NONBLOCK)).unwrap();
        std::os::unix::fs::symlink(&slave, d.join(name)).unwrap();
        masters.push((std::fs::File::from(pty.master), pty.slave));
    }
    std::fs::create_dir_all(d.join("canbus")).unwrap();
    let mut pos = masters[0].0.try_clone().unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop2 = stop.clone();
    let writer = std::thread::spawn(move || {
        // xorshift noise, 20 kB/s: no NovAtel sync pattern survives its CRC.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            let block: Vec<u8> = (0..200)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            let _ = pos.write_all(&block);
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    });
    let (code, out, err) = probe(&cfg);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    writer.join().unwrap();
    eprintln!("{out}{err}");
    assert_eq!(code, 3, "{out}{err}");
    let pos = line_of(&out, "pos");
    assert!(pos.contains("NOT USABLE: no checksum-valid NovAtel frame"), "{pos}");
    assert!(pos.contains("novatel_frames 0"), "{pos}");
    let received: u64 = pos.split('(').nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!(received > 0, "the random bytes were read: {pos}");
    let gnss = line_of(&out, "gnss");
    assert!(gnss.contains("NOT USABLE: no checksum-valid NMEA sentence"), "{gnss}");
    let can = line_of(&out, "can");
    assert!(can.contains("no azimuth encoder position"), "{can}");
    assert!(err.contains("3 device(s) not usable"), "{err}");
}

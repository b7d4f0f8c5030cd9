//! `podd --config FILE --check`: the shipped examples validate (their syntax), and every device
//! they name is looked up — on this host their serial ports, PPS and GPIO devices and CAN
//! interface do not exist, so each is named MISSING and the exit is 3; the same file pointed
//! at devices that exist (ptys, a bus folder) exits 0. Bad files exit 2 with a message naming
//! the key and its line.
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn check(path: &std::path::Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_podd"))
        .arg("--config")
        .arg(path)
        .arg("--check")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn examples() -> Vec<std::path::PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".example.toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn the_examples_pass_their_syntax_and_name_each_missing_device() {
    let ex = examples();
    assert!(ex.len() >= 2, "{ex:?}");
    for p in ex {
        let (code, out, err) = check(&p);
        assert!(out.contains(": syntax ok: pos "), "{out}");
        let text = std::fs::read_to_string(&p).unwrap();
        // Which of the file's paths exist is decided here, independently of podd.
        let mut missing = 0;
        for l in text.lines().filter(|l| l.starts_with("path = ") || l.starts_with("chip = ")) {
            let path = l.split('"').nth(1).unwrap();
            let exists = std::fs::metadata(path).is_ok();
            let bus = path.ends_with("canbus");
            if !exists && !bus {
                missing += 1;
                assert!(out.contains(&format!("{path}: MISSING")), "{path} not named:\n{out}");
            }
        }
        if text.contains("iface = \"can0\"")
            && !std::path::Path::new("/sys/class/net/can0").exists()
        {
            missing += 1;
            assert!(out.contains("devices.can.iface = can0: MISSING"), "{out}");
        }
        if missing > 0 {
            assert_eq!(code, 3, "{}: {out}\n{err}", p.display());
            assert!(err.contains(&format!("{missing} configured device(s) missing")), "{err}");
        } else {
            assert_eq!(code, 0, "{}: {out}\n{err}", p.display());
        }
    }
}

#[test]
fn a_file_whose_devices_exist_checks_ok() {
    let sim = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("podsim-rig.example.toml");
    let text = std::fs::read_to_string(sim).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (pos, gnss) =
        (nix::pty::openpty(None, None).unwrap(), nix::pty::openpty(None, None).unwrap());
    let name = |p: &nix::pty::OpenptyResult| {
        std::fs::read_link(format!("/proc/self/fd/{}", std::os::fd::AsRawFd::as_raw_fd(&p.slave)))
            .unwrap()
    };
    let bus = dir.path().join("bus");
    let text = text
        .replace("/tmp/podsim/pos", name(&pos).to_str().unwrap())
        .replace("/tmp/podsim/gnss", name(&gnss).to_str().unwrap())
        .replace("/tmp/podsim/canbus", bus.to_str().unwrap());
    let p = dir.path().join("podd.toml");
    std::fs::write(&p, text).unwrap();
    let (code, out, err) = check(&p);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("devices.pos.path = /dev/pts/") && out.contains(": present"), "{out}");
    assert!(out.trim_end().ends_with(": ok"), "{out}");
    // A regular file where a serial port should be is not one.
    let p2 = dir.path().join("podd2.toml");
    std::fs::write(
        &p2,
        std::fs::read_to_string(&p)
            .unwrap()
            .replace(name(&gnss).to_str().unwrap(), p.to_str().unwrap()),
    )
    .unwrap();
    let (code, out, _) = check(&p2);
    assert_eq!(code, 3, "{out}");
    assert!(out.contains("devices.gnss.path") && out.contains("not a character device"), "{out}");
}

#[test]
fn bad_files_exit_2_naming_key_and_line() {
    let sim = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("podsim-rig.example.toml");
    let good = std::fs::read_to_string(sim).unwrap();
    let line_of = |needle: &str| good.lines().position(|l| l.starts_with(needle)).unwrap() + 1;
    let dir = tempfile::tempdir().unwrap();
    // (edit, key, line) — the line is counted in the good file, independently of podd.
    let cases = [
        (
            good.replace("tcp_port = 2948", "tcp_port = 2948\ntcp_prot = 1"),
            "outputs.tcp_prot",
            line_of("tcp_port") + 1,
        ),
        (
            good.replace("baud = 460800", "baud = \"fast\""),
            "devices.pos.baud",
            line_of("baud = 460800"),
        ),
        (
            good.replace("baud = 460800", "baud = 460801"),
            "devices.pos.baud",
            line_of("baud = 460800"),
        ),
        (
            good.replace("height_m = 50.0", "height_m = \"high\""),
            "target.height_m",
            line_of("height_m = 50.0"),
        ),
        (
            good.replace("sync_period_ns = 0", "sync_period_ns = 5"),
            "devices.can.sync_period_ns",
            line_of("sync_period_ns"),
        ),
    ];
    for (i, (text, key, line)) in cases.iter().enumerate() {
        let p = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let (code, _, err) = check(&p);
        assert_eq!(code, 2, "{key}: {err}");
        assert!(err.contains(key), "{key} not named: {err}");
        assert!(err.contains(&format!(":{line}:")), "line {line} not given for {key}: {err}");
    }
}

#[test]
fn check_with_a_closed_stdout_exits_quietly() {
    let ex = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("podd.example.toml");
    // The reader is gone before podd starts, so its first write fails whatever the scheduling
    // (dropping it after the spawn raced a podd that had written everything already: exit 3
    // once under load).
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_podd"));
    cmd.arg("--config").arg(&ex).arg("--check").stdout(writer).stderr(std::process::Stdio::piped());
    let mut child = cmd.spawn().unwrap();
    // The parent's copy of the write end goes with `cmd`; only podd holds it.
    drop(cmd);
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    let code = child.wait().unwrap().code();
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(code, Some(141), "{err}");
}

#[test]
fn a_config_error_at_start_is_printed_once() {
    let sim = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("podsim-rig.example.toml");
    let bad = std::fs::read_to_string(sim).unwrap().replace("baud = 460800", "baud = \"fast\"");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    std::fs::write(&p, bad).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_podd"))
        .arg("--config")
        .arg(&p)
        .env("PODD_LOG", "stderr")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.matches("devices.pos.baud").count(), 1, "{err}");
    // stderr is a pipe here, not a terminal: no ANSI escapes.
    assert!(!err.contains('\u{1b}'), "{err}");
}

//! `podd --config FILE --check`: the shipped examples validate (exit 0, one-line summary);
//! bad files exit 2 with a message naming the key and its line.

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
fn the_examples_pass() {
    let ex = examples();
    assert!(ex.len() >= 2, "{ex:?}");
    for p in ex {
        let (code, out, err) = check(&p);
        assert_eq!(code, 0, "{}: {err}", p.display());
        assert!(out.contains(": ok: pos "), "{out}");
    }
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

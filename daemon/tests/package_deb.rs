//! The Debian package: `packaging/build-deb.sh` (cargo-deb, `--no-build`) packages the podd and
//! podctl binaries this test build already has, with their man pages; the package is read
//! with `dpkg-deb -I`/`-c`, unpacked into a scratch root (`dpkg-deb -x`) and checked there with
//! the real tools: `systemd-sysusers --root` creates the unit's user, `systemd-analyze verify`
//! on the installed unit (its man pages found through MANPATH in the root), `systemd-analyze
//! security --offline=yes --root` at most 2.0 (as `service_unit.rs`), `man --warnings` on every
//! page, and the installed podd validates the installed configuration.
//!
//! Needs cargo-deb (`.ci/run` installs it; skipped with a message without it), dpkg-deb,
//! systemd and man-db. The packaged binaries are the test build's (dev profile, default
//! features); `.ci/run` packages the production daemon (`--no-default-features`).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(cmd: &mut Command) -> Output {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn cargo() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".into())
}

/// The value of `Key=` lines of a unit.
fn unit_values(unit: &str, key: &str) -> Vec<String> {
    unit.lines()
        .filter_map(|l| l.trim().strip_prefix(key)?.strip_prefix('='))
        .flat_map(|v| v.split_whitespace().map(String::from).collect::<Vec<_>>())
        .collect()
}

#[test]
fn debian_package_installs_a_working_service() {
    if Command::new(cargo())
        .args(["deb", "--version"])
        .output()
        .map_or(true, |o| !o.status.success())
    {
        eprintln!(
            "SKIPPED: cargo-deb is not installed (`cargo install cargo-deb --version 3.8.0 --locked`, as .ci/run does)"
        );
        return;
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let podd = Path::new(env!("CARGO_BIN_EXE_podd"));
    let bin_dir = podd.parent().unwrap();
    let profile = match bin_dir.file_name().unwrap().to_str().unwrap() {
        "debug" => "dev",
        other => other,
    };
    let target_dir = bin_dir.parent().unwrap();
    let work = tempfile::tempdir().unwrap();
    run(Command::new(repo.join("packaging/build-deb.sh"))
        .args(["--profile", profile, "--output"])
        .arg(work.path())
        .env("CARGO_TARGET_DIR", target_dir)
        .current_dir(repo));
    let debs: Vec<PathBuf> = std::fs::read_dir(work.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "deb"))
        .collect();
    assert_eq!(debs.len(), 1, "{debs:?}");
    let deb = &debs[0];
    let name = deb.file_name().unwrap().to_str().unwrap();
    assert!(name.starts_with(&format!("podd_{}-1_", env!("CARGO_PKG_VERSION"))), "{name}");

    // Control: the package, its dependencies (dpkg-shlibdeps), the conffile.
    let info = text(&run(Command::new("dpkg-deb").arg("-I").arg(deb)));
    assert!(info.contains(" Package: podd\n"), "{info}");
    assert!(info.contains(" Depends: libc6"), "{info}");
    let conffiles = text(&run(Command::new("dpkg-deb").arg("-I").arg(deb).arg("conffiles")));
    assert_eq!(conffiles.trim(), "/etc/podd/podd.toml");
    for script in ["postinst", "postrm"] {
        let s = text(&run(Command::new("dpkg-deb").arg("-I").arg(deb).arg(script)));
        assert!(s.starts_with("#!/bin/sh"), "{script}: {s}");
    }
    // Contents.
    let list = text(&run(Command::new("dpkg-deb").arg("-c").arg(deb)));
    let has = |path: &str, mode: &str| {
        list.lines().any(|l| l.starts_with(mode) && l.ends_with(&format!(" .{path}")))
    };
    for (path, mode) in [
        ("/usr/bin/podd", "-rwxr-xr-x"),
        ("/usr/bin/podctl", "-rwxr-xr-x"),
        ("/etc/podd/podd.toml", "-rw-r--r--"),
        ("/usr/lib/systemd/system/podd.service", "-rw-r--r--"),
        ("/usr/lib/sysusers.d/podd.conf", "-rw-r--r--"),
        ("/usr/lib/udev/rules.d/60-podd.rules", "-rw-r--r--"),
        ("/usr/share/man/man8/podd.8.gz", "-rw-r--r--"),
        ("/usr/share/man/man1/podctl.1.gz", "-rw-r--r--"),
        ("/usr/share/man/man1/podctl-decode.1.gz", "-rw-r--r--"),
        ("/usr/share/doc/podd/README.md", "-rw-r--r--"),
    ] {
        assert!(has(path, mode), "the package lacks {path} ({mode}):\n{list}");
    }
    assert!(!list.contains("podsim"), "podsim is not in podd's package:\n{list}");

    // Install into a scratch root.
    let root = work.path().join("root");
    run(Command::new("dpkg-deb").arg("-x").arg(deb).arg(&root));
    let installed_unit = root.join("usr/lib/systemd/system/podd.service");
    let unit = std::fs::read_to_string(&installed_unit).unwrap();
    assert_eq!(unit, std::fs::read_to_string(repo.join("daemon/podd.service")).unwrap());
    assert_eq!(
        std::fs::read(root.join("etc/podd/podd.toml")).unwrap(),
        std::fs::read(repo.join("daemon/podd.example.toml")).unwrap()
    );
    // The installed podd runs and accepts the installed configuration.
    let v = text(&run(Command::new(root.join("usr/bin/podd")).arg("--version")));
    assert_eq!(v.trim(), format!("podd {}", env!("CARGO_PKG_VERSION")));
    // Valid syntax; the example's devices (/dev/ttyUSB0, can0, …) do not exist in a scratch
    // root, which `--check` names with exit 3 (2 would be an invalid file).
    let check = Command::new(root.join("usr/bin/podd"))
        .arg("--config")
        .arg(root.join("etc/podd/podd.toml"))
        .arg("--check")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&check.stdout);
    assert_eq!(check.status.code(), Some(3), "{out}{}", String::from_utf8_lossy(&check.stderr));
    assert!(out.contains("syntax ok") && out.contains("MISSING"), "{out}");

    // sysusers.d: the user and group the unit runs as, and dialout for the serial ports.
    run(Command::new("systemd-sysusers").arg(format!("--root={}", root.display())));
    let passwd = std::fs::read_to_string(root.join("etc/passwd")).unwrap();
    let group = std::fs::read_to_string(root.join("etc/group")).unwrap();
    let user = unit_values(&unit, "User");
    assert_eq!(user, ["podd"]);
    assert_eq!(unit_values(&unit, "Group"), ["podd"]);
    assert!(passwd.lines().any(|l| l.starts_with("podd:x:")), "{passwd}");
    assert!(group.lines().any(|l| l.starts_with("podd:x:")), "{group}");
    for g in unit_values(&unit, "SupplementaryGroups") {
        let line = group.lines().find(|l| l.starts_with(&format!("{g}:"))).unwrap_or("");
        assert!(line.rsplit(':').next().unwrap().split(',').any(|m| m == "podd"), "{g}: {group}");
    }

    // Documentation=: every target is installed.
    let man_dir = root.join("usr/share/man");
    let docs = unit_values(&unit, "Documentation");
    assert!(docs.iter().any(|d| d == "man:podd(8)"), "{docs:?}");
    for d in &docs {
        if let Some(page) = d.strip_prefix("man:") {
            let (name, section) = page.trim_end_matches(')').split_once('(').unwrap();
            let f = man_dir.join(format!("man{section}/{name}.{section}.gz"));
            assert!(f.exists(), "{d}: {} not installed", f.display());
        } else if let Some(path) = d.strip_prefix("file://") {
            assert!(root.join(&path[1..]).exists(), "{d} not installed");
        } else {
            panic!("unexpected Documentation= {d}");
        }
    }
    // Every man page renders without a roff warning (undefined macros, escapes, characters,
    // syntax, bad input; not the typographic "cannot adjust line" of a long option name).
    for sec in ["man1", "man8"] {
        for e in std::fs::read_dir(man_dir.join(sec)).unwrap() {
            let p = e.unwrap().path();
            let o =
                run(Command::new("man").args(["--warnings", "-l"]).arg(&p).env("MANWIDTH", "80"));
            let err = String::from_utf8_lossy(&o.stderr);
            let bad: Vec<&str> = err
                .lines()
                .filter(|l| !l.contains("cannot adjust line") && !l.contains("cannot break line"))
                .collect();
            assert!(bad.is_empty(), "{}: {err}", p.display());
            assert!(text(&o).contains("NAME"), "{}", p.display());
        }
    }

    // systemd-analyze verify on the installed unit: ExecStart pointed at the installed binary
    // (verify checks that it exists), man: pages looked up in the root (MANPATH).
    let copy = work.path().join("podd.service");
    assert!(unit.contains("ExecStart=/usr/bin/podd "));
    let exec = format!("ExecStart={} ", root.join("usr/bin/podd").display());
    std::fs::write(&copy, unit.replace("ExecStart=/usr/bin/podd ", &exec)).unwrap();
    let verify = |manpath: Option<&Path>| {
        let mut c = Command::new("systemd-analyze");
        c.args(["verify", "--no-pager"]).arg(&copy);
        match manpath {
            Some(m) => c.env("MANPATH", m),
            None => c.env("MANPATH", work.path().join("no-man-pages")),
        };
        c.output().unwrap()
    };
    let out = verify(Some(&man_dir));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let ours: Vec<&str> = stderr.lines().filter(|l| l.contains("podd")).collect();
    assert!(out.status.success() && ours.is_empty(), "verify: {:?}\n{stderr}", out.status);
    // The man check is live: without the pages, verify says so.
    let out = verify(None);
    assert!(String::from_utf8_lossy(&out.stderr).contains("man podd(8)"), "{out:?}");

    // systemd-analyze security on the installed unit, in the root.
    let o = run(Command::new("systemd-analyze")
        .args(["security", "--offline=yes", "--no-pager"])
        .arg(format!("--root={}", root.display()))
        .arg("podd.service"));
    let line = text(&o)
        .lines()
        .find(|l| l.contains("Overall exposure level for podd.service"))
        .map(String::from)
        .unwrap_or_else(|| panic!("no exposure line:\n{}", text(&o)));
    let exposure: f64 =
        line.rsplit(": ").next().unwrap().split_whitespace().next().unwrap().parse().unwrap();
    eprintln!("installed podd.service exposure: {exposure}");
    assert!(exposure <= 2.0, "{line}");

    // The udev rules give PPS and GPIO to the podd group.
    let rules = std::fs::read_to_string(root.join("usr/lib/udev/rules.d/60-podd.rules")).unwrap();
    for sub in ["pps", "gpio"] {
        assert!(
            rules.lines().any(|l| l.starts_with(&format!("SUBSYSTEM==\"{sub}\""))
                && l.contains("GROUP=\"podd\"")
                && l.contains("MODE=\"0660\"")),
            "{rules}"
        );
    }
    if Command::new("udevadm").args(["verify", "--help"]).output().is_ok_and(|o| o.status.success())
    {
        run(Command::new("udevadm")
            .args(["verify", "--no-style"])
            .arg(format!("--root={}", root.display()))
            .arg(root.join("usr/lib/udev/rules.d/60-podd.rules")));
    } else {
        eprintln!("udevadm verify needs systemd ≥ 254; rules checked by content only");
    }
}

//! Runs a crate's SocketCAN test binary for real; shared by the rig tests of `drivers`
//! (`drivers/tests/socketcan_rig.rs`) and `podsim` (`sim-devices/tests/socketcan_rig.rs`),
//! which include this file with `#[path]`.
//!
//! * Host kernel has AF_CAN: the test binary runs natively as part of `cargo test`; nothing to
//!   do here.
//! * No AF_CAN (`socket(AF_CAN)` → EAFNOSUPPORT): boot Debian's kernel under qemu through
//!   `run-in-vm.sh` and run the same test binary inside; assert it passed every test it lists
//!   and print their names, the pass count and the boot-to-result time.
//! * `PODD_RIG=skip` skips explicitly. Otherwise a missing rig (qemu or the cache that
//!   `prepare.sh` builds) is a failure, never a silent skip.
//!
//! The binary is the one cargo built beside the calling test when it is newer than the
//! sources; otherwise (e.g. `cargo test -p drivers --test socketcan_rig` alone) cargo is asked
//! to build it, so a stale binary is never run. [`GuestTests::bin_env`] overrides.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Which test binary to run in the guest.
pub(crate) struct GuestTests<'a> {
    /// What the tests are, for messages ("SocketCAN", "podsim SocketCAN").
    pub label: &'a str,
    /// The crate's manifest directory (`env!("CARGO_MANIFEST_DIR")` of the caller).
    pub manifest_dir: &'a Path,
    /// The test target's name (`socketcan` → `target/debug/deps/socketcan-<hash>`).
    pub target: &'a str,
    /// Everything the binary is built from (folders are walked), for the freshness check.
    pub sources: Vec<PathBuf>,
    /// Environment variable naming the binary explicitly.
    pub bin_env: &'a str,
    /// The rig folder (`drivers/rig`, holding `run-in-vm.sh`).
    pub rig_dir: PathBuf,
}

fn rig_cache() -> PathBuf {
    std::env::var_os("PODD_RIG_CACHE").map(PathBuf::from).unwrap_or_else(|| {
        Path::new(&std::env::var_os("HOME").expect("HOME")).join(".cache/podd-rig")
    })
}

/// Newest modification time of the files under `dirs`.
fn newest_source(dirs: &[PathBuf]) -> std::time::SystemTime {
    let mut newest = std::time::SystemTime::UNIX_EPOCH;
    let mut stack: Vec<PathBuf> = dirs.to_vec();
    while let Some(d) = stack.pop() {
        if d.is_file() {
            if let Ok(t) = d.metadata().and_then(|m| m.modified()) {
                newest = newest.max(t);
            }
            continue;
        }
        let Ok(rd) = std::fs::read_dir(&d) else { continue };
        for e in rd.flatten() {
            stack.push(e.path());
        }
    }
    newest
}

impl GuestTests<'_> {
    /// The `<target>-<hash>` test executable beside this one, if it is newer than every source
    /// (`cargo test` builds all test targets before running any, so it normally is).
    fn fresh_sibling(&self) -> Option<PathBuf> {
        let me = std::env::current_exe().ok()?;
        let sources = newest_source(&self.sources);
        let prefix = format!("{}-", self.target);
        let mut best: Option<(std::time::SystemTime, PathBuf)> = None;
        for e in std::fs::read_dir(me.parent()?).ok()?.flatten() {
            let p = e.path();
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            let Some(hash) = name.strip_prefix(&prefix) else { continue };
            if !hash.chars().all(|c| c.is_ascii_hexdigit()) {
                continue;
            }
            let Ok(t) = e.metadata().and_then(|m| m.modified()) else { continue };
            if best.as_ref().is_none_or(|(bt, _)| t > *bt) {
                best = Some((t, p));
            }
        }
        best.filter(|(t, _)| *t >= sources).map(|(_, p)| p)
    }

    /// The test executable: a fresh sibling, else built (or found up to date) by cargo itself
    /// (`cargo test --test <target> --no-run --message-format=json`), so it is never stale.
    fn binary(&self) -> PathBuf {
        if let Some(p) = std::env::var_os(self.bin_env) {
            return p.into();
        }
        if let Some(p) = self.fresh_sibling() {
            return p;
        }
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let manifest = self.manifest_dir.join("Cargo.toml");
        let out = Command::new(cargo)
            .args(["test", "--test", self.target, "--no-run", "--message-format=json"])
            .arg("--manifest-path")
            .arg(&manifest)
            .output()
            .expect("run cargo to build the guest tests");
        assert!(
            out.status.success(),
            "building the {} tests failed:\n{}",
            self.label,
            String::from_utf8_lossy(&out.stderr)
        );
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            let Ok(msg) = serde_json::from_str::<serde_json::Value>(line) else { continue };
            if msg["reason"] == "compiler-artifact"
                && msg["target"]["name"] == self.target
                && let Some(exe) = msg["executable"].as_str()
            {
                return exe.into();
            }
        }
        panic!("cargo reported no {} test executable", self.target);
    }

    /// Run the binary in the rig when the host lacks AF_CAN, and check every test passed.
    pub(crate) fn run(&self) {
        let label = self.label;
        if drivers::can::af_can_available() {
            eprintln!("host kernel has AF_CAN: the {label} tests run natively");
            return;
        }
        if std::env::var("PODD_RIG").as_deref() == Ok("skip") {
            eprintln!("PODD_RIG=skip: {label} rig explicitly skipped");
            return;
        }
        let has_qemu = Command::new("sh")
            .args(["-c", "command -v qemu-system-x86_64"])
            .output()
            .is_ok_and(|o| o.status.success());
        assert!(
            has_qemu && rig_cache().join("READY").exists(),
            "host has no AF_CAN and the qemu rig is not prepared (qemu-system-x86_64 {}; cache \
             {}): run drivers/rig/prepare.sh (or set PODD_RIG=skip to skip explicitly)",
            if has_qemu { "found" } else { "missing" },
            rig_cache().display()
        );
        let bin = self.binary();
        eprintln!("running {} in the qemu rig", bin.display());
        let t0 = Instant::now();
        let out = Command::new(self.rig_dir.join("run-in-vm.sh"))
            .arg(&bin)
            .args(["--test-threads=1", "--nocapture"])
            .env("PODD_RIG_ENV", "RUST_BACKTRACE=0")
            .output()
            .expect("run run-in-vm.sh");
        let elapsed = t0.elapsed();
        let text = String::from_utf8_lossy(&out.stdout).into_owned()
            + &String::from_utf8_lossy(&out.stderr);
        let summary =
            text.lines().find(|l| l.starts_with("test result:")).unwrap_or("(no test summary)");
        eprintln!("--- guest output ---\n{text}--- end of guest output ---");
        eprintln!("rig: boot to result {:.1} s; {summary}", elapsed.as_secs_f64());
        let passed: usize = summary
            .split(';')
            .find_map(|p| {
                p.trim().strip_suffix(" passed").and_then(|n| n.rsplit(' ').next()?.parse().ok())
            })
            .unwrap_or(0);
        // every test the binary has must have run: compare with the host's own list
        let list =
            Command::new(&bin).args(["--list", "--format=terse"]).output().expect("list tests");
        let names: Vec<String> = String::from_utf8_lossy(&list.stdout)
            .lines()
            .filter_map(|l| l.strip_suffix(": test").map(str::to_owned))
            .collect();
        // names of failed tests, from the "failures:" list at the end of the guest's output
        let failed: Vec<&String> = names
            .iter()
            .filter(|n| text.lines().any(|l| l.starts_with("    ") && l.trim() == n.as_str()))
            .collect();
        assert!(
            out.status.success(),
            "{label} tests failed in the rig (exit {:?}): {failed:?}",
            out.status.code()
        );
        assert!(summary.starts_with("test result: ok."), "no passing summary from the guest");
        assert!(!names.is_empty(), "the {label} binary lists no tests");
        for n in &names {
            assert!(text.contains(&format!("test {n} ...")), "test {n} did not run in the guest");
        }
        assert_eq!(passed, names.len(), "pass count in the guest");
        // Written to the process's stderr handle directly (not eprintln!, which the test
        // harness captures) so the rig's result shows in a plain `cargo test` run, as CI's log
        // needs.
        let mut err = std::io::stderr().lock();
        let _ = writeln!(
            err,
            "\nrig: {passed} of {} {label} tests passed in the qemu guest ({:.1} s boot to \
             result): {}",
            names.len(),
            elapsed.as_secs_f64(),
            names.join(", ")
        );
    }
}

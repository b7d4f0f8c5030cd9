//! Golden `podctl decode` digests of the real captures, the regression power of gpsd's `.chk`
//! files without copying the captures into the repository.
//!
//! For every file in `../shared/testdata` that `podctl decode` reads (auto-detected format, at
//! least one message decoded) and every file that has a golden digest, `podctl decode <file>`
//! runs and its stdout is reduced to a digest: its SHA-256, its line count, the count per
//! message type (`proto` and `msg`/`type`/`kind`/`set` of each line, counted here from the
//! lines, not taken from podctl's summary), podctl's summary line and the exit status. It must
//! equal `daemon/tests/golden/<capture path>.digest`; a failure lists what changed per capture.
//!
//! - A golden digest whose capture is missing fails naming it (CI has `../shared/testdata`).
//! - A capture podctl reads without a golden digest fails saying how to create it.
//! - `UPDATE_GOLDEN=1 cargo test -p podd --test podctl_golden` (re)writes the digests of every
//!   capture podctl reads; review the diff before committing it.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use podd_testkit::testdata;
use serde_json::Value;
use sha2::{Digest as _, Sha256};

const REGENERATE: &str = "UPDATE_GOLDEN=1 cargo test -p podd --test podctl_golden";

/// Where the golden digests are: `daemon/tests/golden/`.
fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// Every file under `dir`, as paths relative to `root` with `/` separators, sorted.
fn files_under(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for e in entries {
        let p = e.unwrap_or_else(|e| panic!("{}: {e}", dir.display())).path();
        if p.is_dir() {
            files_under(root, &p, out);
        } else {
            let rel = p.strip_prefix(root).expect("under its root");
            out.push(rel.to_str().expect("UTF-8 file name").replace('\\', "/"));
        }
    }
}

/// The captures that have a golden digest (the `.digest` suffix stripped).
fn golden_captures() -> BTreeSet<String> {
    let mut files = Vec::new();
    let dir = golden_dir();
    if dir.is_dir() {
        files_under(&dir, &dir, &mut files);
    }
    files.into_iter().filter_map(|f| f.strip_suffix(".digest").map(str::to_string)).collect()
}

/// The message type of one output line: `proto` and the first of `msg`, `type`, `kind`, `set`
/// it has (`-` for none).
fn message_type(line: &str) -> String {
    let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"));
    let proto = v["proto"].as_str().unwrap_or("-").to_string();
    let sub = ["msg", "type", "kind", "set"]
        .iter()
        .find_map(|k| v.get(*k).and_then(Value::as_str))
        .unwrap_or("-");
    format!("{proto} {sub}")
}

/// What `podctl decode` of one capture printed, reduced to a digest.
struct Decoded {
    /// The digest file's text.
    digest: String,
    /// Whether it decoded at least one message.
    found: bool,
}

fn decode(capture: &str, path: &Path) -> Decoded {
    let out = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .arg("decode")
        .arg(path)
        .output()
        .unwrap_or_else(|e| panic!("run podctl decode {}: {e}", path.display()));
    let stdout = String::from_utf8(out.stdout)
        .unwrap_or_else(|e| panic!("{capture}: podctl decode printed non-UTF-8: {e}"));
    let lines: Vec<&str> = stdout.lines().collect();
    let summary =
        *lines.last().unwrap_or_else(|| panic!("{capture}: podctl decode printed nothing"));
    let s: Value = serde_json::from_str(summary)
        .unwrap_or_else(|e| panic!("{capture}: last line not JSON ({e}): {summary}"));
    assert_eq!(s["proto"], "summary", "{capture}: last line is not the summary: {summary}");
    let mut counts = BTreeMap::<String, u64>::new();
    for l in &lines {
        *counts.entry(message_type(l)).or_default() += 1;
    }
    let code = out.status.code().map_or_else(|| format!("{}", out.status), |c| c.to_string());
    let mut d = String::new();
    let _ = writeln!(d, "# `podctl decode` of ../shared/testdata/{capture} (auto-detected format)");
    let _ = writeln!(d, "# regenerate: {REGENERATE}");
    let _ = writeln!(d, "sha256 {:x}", Sha256::digest(stdout.as_bytes()));
    let _ = writeln!(d, "exit {code}");
    let _ = writeln!(d, "lines {}", lines.len());
    for (t, n) in &counts {
        let _ = writeln!(d, "count {t} {n}");
    }
    let _ = writeln!(d, "summary {summary}");
    Decoded { digest: d, found: s["frames"].as_u64().is_some_and(|n| n > 0) }
}

/// The lines of `expected` and `actual` that differ, `-` expected, `+` actual (the digests are
/// a few dozen lines of `key value`, so a set difference in order is a readable diff).
fn changes(expected: &str, actual: &str) -> String {
    let (e, a): (BTreeSet<&str>, BTreeSet<&str>) =
        (expected.lines().collect(), actual.lines().collect());
    let mut out = String::new();
    for l in expected.lines().filter(|l| !a.contains(l)) {
        let _ = writeln!(out, "    - {l}");
    }
    for l in actual.lines().filter(|l| !e.contains(l)) {
        let _ = writeln!(out, "    + {l}");
    }
    out
}

#[test]
fn podctl_decode_of_every_capture_matches_its_golden_digest() {
    let root = testdata();
    assert!(
        root.is_dir(),
        "the real captures folder {} is missing (set PODD_TESTDATA)",
        root.display()
    );
    let update = std::env::var_os("UPDATE_GOLDEN").is_some_and(|v| v != "0" && !v.is_empty());
    let golden = golden_captures();
    let mut in_testdata = Vec::new();
    files_under(&root, &root, &mut in_testdata);
    let in_testdata: BTreeSet<String> = in_testdata.into_iter().collect();

    let mut failures = Vec::new();
    for missing in golden.difference(&in_testdata) {
        failures.push(format!(
            "{missing}: has a golden digest but the capture is missing from {}",
            root.display()
        ));
    }
    let (mut compared, mut written) = (0, 0);
    for capture in &in_testdata {
        let decoded = decode(capture, &root.join(capture));
        let has_golden = golden.contains(capture);
        if !decoded.found && !has_golden {
            continue; // not a capture podctl decode reads (docs, tools, other dialects)
        }
        let file = golden_dir().join(format!("{capture}.digest"));
        if update {
            std::fs::create_dir_all(file.parent().expect("a parent"))
                .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            std::fs::write(&file, &decoded.digest)
                .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            written += 1;
            continue;
        }
        if !has_golden {
            failures.push(format!(
                "{capture}: podctl decode reads it but it has no golden digest \
                 (create daemon/tests/golden/{capture}.digest with `{REGENERATE}`)"
            ));
            continue;
        }
        let expected =
            std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        compared += 1;
        if expected != decoded.digest {
            failures.push(format!(
                "{capture}: podctl decode output changed\n{}",
                changes(&expected, &decoded.digest)
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of the real captures' decodes differ from daemon/tests/golden/ (if the change is \
         intended, regenerate with `{REGENERATE}` and commit the new digests):\n{}",
        failures.len(),
        failures.join("\n")
    );
    if update {
        eprintln!("wrote {written} golden digests to {}", golden_dir().display());
    } else {
        assert!(compared > 0, "no golden digest compared");
        eprintln!("{compared} captures match their golden digests");
    }
}

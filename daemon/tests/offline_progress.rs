//! `podd --offline` draws its simulate and fuse progress bars (issue 13) on a terminal only:
//! with stderr a pipe, as here, stderr holds podd's plain lines and no terminal control
//! (no escape sequence, no carriage return), exactly as before the bars.
#![allow(clippy::unwrap_used)]

use std::process::Command;

#[test]
fn offline_stderr_on_a_pipe_has_no_bar() {
    let o = Command::new(env!("CARGO_BIN_EXE_podd"))
        .args(["--offline", "--scenario", "tower-crane", "--duration", "3", "--seed", "2"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(!stderr.contains('\x1b') && !stderr.contains('\r'), "terminal control: {stderr:?}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert!(
        lines.iter().any(|l| l.starts_with("podd: simulating tower-crane for 3 s (seed 2)")),
        "{stderr}"
    );
    assert!(lines.contains(&"podd: fusing …"), "{stderr}");
    // Nothing of a bar: no "N/M s" counter.
    assert!(!stderr.contains("/3 s"), "{stderr}");
    // The report went to stdout.
    assert!(!o.stdout.is_empty());
}

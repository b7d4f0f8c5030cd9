//! Test support shared by podd's test suites and benches (a dev-dependency only, never a normal
//! dependency of any crate, `publish = false`).
//!
//! It owns what the suites had copied file by file:
//! - where the real captures are: [`testdata`] (the `PODD_TESTDATA` override, else
//!   `<workspace root>/../shared/testdata`) and [`capture`], which fails naming a missing one;
//! - free loopback ports: [`free_tcp_port`];
//! - a polling hang guard: [`wait_for`];
//! - with feature `fixtures`, hand-built `ExposureEo`s ([`fixtures`]).
//!
//! The binaries are not here: inside their package a test finds them with
//! `env!("CARGO_BIN_EXE_<name>")`, which cargo sets only for that package's own tests (so a
//! helper in this crate could not read it), and the tests outside (`daemon/tests/runtime_common`)
//! run podsim in-process for that reason.
//!
//! Captures are read in place and never copied into the repository: CI has `../shared/testdata`
//! next to the workspace, and `../shared/testdata/MANIFEST.md` lists where each came from.

#[cfg(feature = "fixtures")]
pub mod fixtures;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The environment variable that overrides where the real captures are.
pub const TESTDATA_ENV: &str = "PODD_TESTDATA";

/// The real captures folder: `$PODD_TESTDATA` if set, else `<workspace root>/../shared/testdata`.
///
/// It does not check that the folder exists (a suite that lists it fails on its own read with
/// the path); use [`capture`] for one named capture.
pub fn testdata() -> PathBuf {
    std::env::var_os(TESTDATA_ENV)
        .map(Into::into)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/testdata"))
}

/// The path of the real capture `relative` (e.g. `"novatel/novatel_oem7_driver_ins1.gps"`)
/// under [`testdata`].
///
/// # Panics
/// If it does not exist, naming the capture, the path looked at and how to point at the folder:
/// a missing capture is a failure, never a skipped test.
pub fn capture(relative: impl AsRef<Path>) -> PathBuf {
    let relative = relative.as_ref();
    let path = testdata().join(relative);
    assert!(
        path.exists(),
        "real capture {} is missing: looked at {} (the captures are in ../shared/testdata next to \
         the workspace, see its MANIFEST.md; set {TESTDATA_ENV} to read them elsewhere)",
        relative.display(),
        path.display()
    );
    path
}

/// A loopback TCP port that was free a moment ago (bound to port 0, then released).
///
/// Another process may take it before the caller binds it; the tests use it for a server they
/// start next, or as a port nobody listens on.
///
/// # Panics
/// If the loopback interface cannot bind a socket.
pub fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("bind a loopback TCP socket")
}

/// Polls `done` every 5 ms until it returns `true`.
///
/// `guard` is a hang guard, not a bound: it only turns a test that would hang forever into a
/// failure that names `what`. Make it generous (seconds where the awaited thing takes
/// milliseconds) so a loaded machine never trips it; a test that needs a time bound asserts it
/// separately, from the physics or the protocol.
///
/// # Panics
/// When `guard` has passed and `done` still returns `false`: "hang guard: waited {guard} for
/// {what}".
pub fn wait_for(what: &str, guard: Duration, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(t0.elapsed() < guard, "hang guard: waited {guard:?} for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capture_names_the_missing_one() {
        let err = std::panic::catch_unwind(|| capture("no/such/capture.gps")).unwrap_err();
        let msg = err.downcast_ref::<String>().expect("panic message");
        assert!(msg.contains("no/such/capture.gps") && msg.contains(TESTDATA_ENV), "{msg}");
    }

    #[test]
    fn wait_for_returns_once_done_and_fails_naming_what() {
        let mut n = 0;
        wait_for("three polls", Duration::from_secs(60), || {
            n += 1;
            n == 3
        });
        assert_eq!(n, 3);
        let err = std::panic::catch_unwind(|| wait_for("never", Duration::ZERO, || false));
        let err = err.unwrap_err();
        let msg = err.downcast_ref::<String>().expect("panic message");
        assert!(msg.contains("hang guard") && msg.contains("never"), "{msg}");
    }

    #[test]
    fn free_tcp_port_can_be_bound() {
        let port = free_tcp_port();
        assert_ne!(port, 0);
        std::net::TcpListener::bind(("127.0.0.1", port)).expect("the port is free");
    }
}

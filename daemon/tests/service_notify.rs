//! sd_notify against a fake `NOTIFY_SOCKET`: a datagram socket bound in a temp dir, with the
//! notifying side in a child process (the environment is per process; the test binary re-runs
//! itself with only the child test selected).
#![allow(clippy::unwrap_used)]

use std::os::unix::net::UnixDatagram;
use std::process::Command;
use std::time::{Duration, Instant};

use podd::service::notify::Notifier;

const CHILD_ENV: &str = "PODD_NOTIFY_CHILD";

#[test]
fn notifications_reach_a_fake_notify_socket() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_sends_notifications", "--ignored", "--nocapture"])
        .env(CHILD_ENV, "1")
        .env("NOTIFY_SOCKET", &path)
        .env("WATCHDOG_USEC", "200000")
        .env_remove("WATCHDOG_PID")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "child failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let mut got = Vec::new();
    sock.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 4096];
    while let Ok(n) = sock.recv(&mut buf) {
        got.push(String::from_utf8(buf[..n].to_vec()).unwrap());
    }
    assert_eq!(got[0], "READY=1\nSTATUS=devices open: pos can; fusing\n");
    assert_eq!(got[1], "STATUS=pos ok can ok clock locked\n");
    assert_eq!(got[2], "WATCHDOG=1\n");
    let pings = got[3..].iter().take_while(|m| *m == "WATCHDOG=1\n").count();
    // 350 ms of loop iterations with a 100 ms ping interval: pings at 0, 100, 200, 300 ms
    // (±1 for scheduling), not one per iteration (35).
    assert!((3..=5).contains(&pings), "{pings} paced pings: {got:?}");
    assert!(got[3 + pings].starts_with("RELOADING=1\nMONOTONIC_USEC="), "{got:?}");
    assert_eq!(got[4 + pings], "STOPPING=1\n");
    assert_eq!(got.len(), 5 + pings, "{got:?}");
}

/// The notifying side; runs only as the child of the test above.
#[test]
#[ignore = "child process of notifications_reach_a_fake_notify_socket"]
fn child_sends_notifications() {
    if std::env::var_os(CHILD_ENV).is_none() {
        return;
    }
    let mut n = Notifier::from_env();
    assert_eq!(n.watchdog_timeout(), Some(Duration::from_millis(200)));
    assert_eq!(n.ping_interval(), Some(Duration::from_millis(100)));
    n.ready("devices open: pos can\nfusing").unwrap();
    n.status("pos ok can ok clock locked").unwrap();
    n.watchdog().unwrap();
    // The explicit ping just happened, so the first paced one is due 100 ms later.
    std::thread::sleep(Duration::from_millis(100));
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(350) {
        n.watchdog_due(Instant::now()).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    n.reloading().unwrap();
    n.stopping().unwrap();
}

#[test]
fn without_watchdog_nothing_is_due() {
    // This process has no WATCHDOG_USEC (cargo test is not run by systemd).
    assert!(std::env::var_os("WATCHDOG_USEC").is_none());
    let mut n = Notifier::from_env();
    assert_eq!(n.ping_interval(), None);
    assert!(!n.watchdog_due(Instant::now()).unwrap());
}

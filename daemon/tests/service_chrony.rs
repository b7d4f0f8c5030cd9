//! chrony SOCK refclock: the datagram layout against chrony's C struct (compiled with the
//! system C compiler), and a real `chronyd -x` (never touches the clock) that lists podd's
//! source as reachable in `chronyc sources`. Needs `chrony` and `cc`; fails without them.
#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

mod chronyd_common;

use chronyd_common::{chronyc, chronyd_log, start_chronyd};
use podd::service::chrony::{ChronySock, Leap, SOCK_MAGIC, SOCK_SAMPLE_LEN, SockSample};

#[test]
fn layout_matches_chronys_struct() {
    // struct sock_sample as declared in chrony's refclock_sock.c; the C program fills one and
    // prints its size and bytes, which must equal ours for the same values.
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("s.c");
    std::fs::write(
        &src,
        r#"
#include <stdio.h>
#include <string.h>
#include <sys/time.h>
struct sock_sample { struct timeval tv; double offset; int pulse; int leap; int _pad; int magic; };
int main(void) {
  struct sock_sample s; memset(&s, 0, sizeof s);
  s.tv.tv_sec = 1700000000; s.tv.tv_usec = 123456; s.offset = -0.0123; s.pulse = 1; s.leap = 2;
  s.magic = 0x534f434b;
  const unsigned char *p = (const unsigned char *)&s;
  printf("%zu", sizeof s);
  for (size_t i = 0; i < sizeof s; i++) printf(" %u", p[i]);
  printf("\n");
  return 0;
}
"#,
    )
    .unwrap();
    let exe = dir.path().join("s");
    let st = Command::new("cc").arg(&src).arg("-o").arg(&exe).status().expect("cc (gcc) is needed");
    assert!(st.success());
    let out = String::from_utf8(Command::new(&exe).output().unwrap().stdout).unwrap();
    let nums: Vec<usize> = out.split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert_eq!(nums[0], SOCK_SAMPLE_LEN);
    let c_bytes: Vec<u8> = nums[1..].iter().map(|&b| b as u8).collect();
    let ours = SockSample {
        system_unix_ns: 1_700_000_000_123_456_789,
        offset_s: -0.0123,
        pulse: true,
        leap: Leap::Delete,
    };
    assert_eq!(ours.to_bytes().to_vec(), c_bytes);
    assert_eq!(SOCK_MAGIC, 0x534f434b);
}

#[test]
fn offset_from_gps_time() {
    // 2017-01-01T00:00:00Z = Unix 1 483 228 800 s = GPS 1 167 264 018 s (18 leap seconds).
    let gps_ns = 1_167_264_018_000_000_000;
    let system = 1_483_228_800_000_000_000 - 2_500_000; // host 2.5 ms behind
    let s = SockSample::from_gps(gps_ns, system, 18, Leap::Normal);
    assert!((s.offset_s - 0.0025).abs() < 1e-12, "{}", s.offset_s);
    assert!(!s.pulse);
}

#[test]
fn send_without_chronyd_fails_and_counts() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = ChronySock::new(&dir.path().join("none.sock"));
    let s = SockSample { system_unix_ns: 0, offset_s: 0.0, pulse: false, leap: Leap::Normal };
    assert!(c.send(&s).is_err());
    assert_eq!((c.sent(), c.failed()), (0, 1));
}

fn now_unix_ns() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as i64
}

#[test]
fn real_chronyd_reaches_podd_source() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (_chronyd, refsock, cmd_sock) = start_chronyd(d);

    // True time 12.3 ms ahead of the system clock, ±20 µs of deterministic "noise".
    let mut sender = ChronySock::new(&refsock);
    let start = Instant::now();
    let mut i = 0u32;
    let mut reach = String::new();
    while start.elapsed() < Duration::from_secs(15) {
        let noise = f64::from((i * 7919) % 41) * 1e-6 - 20e-6;
        let s = SockSample {
            system_unix_ns: now_unix_ns(),
            offset_s: 0.0123 + noise,
            pulse: false,
            leap: Leap::Normal,
        };
        sender.send(&s).unwrap();
        i += 1;
        std::thread::sleep(Duration::from_millis(100));
        if i.is_multiple_of(10) && start.elapsed() > Duration::from_secs(4) {
            let csv = chronyc(&cmd_sock, &["-c", "sources"]);
            if let Some(line) = csv.lines().find(|l| l.split(',').nth(2) == Some("PODD")) {
                let fields: Vec<&str> = line.split(',').collect();
                if fields[5] != "0" {
                    reach = line.to_string();
                    break;
                }
            }
        }
    }
    let human = chronyc(&cmd_sock, &["sources"]);
    eprintln!("chronyc sources:\n{human}\nCSV: {reach}\nsent {} samples", sender.sent());
    assert!(!reach.is_empty(), "PODD never reachable:\n{human}\n{}", chronyd_log(d));
    // CSV: mode, state, name, stratum, poll, reach, lastRx, adjusted offset, measured offset, error.
    let fields: Vec<&str> = reach.split(',').collect();
    assert_eq!(fields[0], "#", "a reference clock");
    let reach_reg = u32::from_str_radix(fields[5], 8).unwrap();
    assert!(reach_reg > 0);
    assert_eq!(sender.failed(), 0);
    // chronyd accepted the samples as a usable source: selected, and (with -x, the null clock
    // driver) its correction of the system clock is the offset podd sent: 12.3 ms slow.
    let t0 = Instant::now();
    let mut tracking = String::new();
    while t0.elapsed() < Duration::from_secs(10) {
        let s = SockSample {
            system_unix_ns: now_unix_ns(),
            offset_s: 0.0123,
            pulse: false,
            leap: Leap::Normal,
        };
        sender.send(&s).unwrap();
        std::thread::sleep(Duration::from_millis(100));
        tracking = chronyc(&cmd_sock, &["tracking"]);
        if tracking.contains("(PODD)") {
            break;
        }
    }
    eprintln!("chronyc tracking:\n{tracking}");
    assert!(
        tracking.lines().any(|l| l.starts_with("Reference ID") && l.contains("(PODD)")),
        "{tracking}"
    );
    let sys = tracking.lines().find(|l| l.starts_with("System time")).expect("System time line");
    let value: f64 =
        sys.split(':').nth(1).and_then(|v| v.split_whitespace().next()).unwrap().parse().unwrap();
    assert!(sys.contains("slow of NTP time"), "{sys}");
    assert!((value - 0.0123).abs() < 1e-3, "{sys}");
}

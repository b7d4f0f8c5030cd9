//! `podctl sniff` on live transports fed with real captures from `../shared/testdata/`:
//!
//! * a pty pair: the capture's bytes are written to the master while `podctl sniff` reads the
//!   slave path as a serial port; its closing summary equals `podctl decode`'s for the file
//!   (format detected, bytes, messages per type, CRC errors, bytes skipped, unknown …), and it
//!   printed one line per message and rates lines in between;
//! * a datagram CAN bus folder: the frames of a real candump log are sent on the bus; the
//!   summary's frame, type and unknown counts equal `podctl decode`'s for the log.
#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader, Write};
use std::os::fd::AsFd;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use podd_testkit::testdata;
use serde_json::Value;

fn decode_summary(file: &Path) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .arg("decode")
        .arg(file)
        .output()
        .expect("run podctl decode");
    assert!(out.status.success(), "decode {}", file.display());
    let text = String::from_utf8(out.stdout).unwrap();
    serde_json::from_str(text.lines().last().unwrap()).unwrap()
}

/// A running `podctl --json sniff`: its stdout is read as it comes (a full pipe would stall it).
struct Sniff {
    child: Child,
    stdout: std::thread::JoinHandle<String>,
}

/// Starts `podctl --json sniff …`; returns it and a receiver of its stderr lines.
fn sniff(args: &[&str]) -> (Sniff, mpsc::Receiver<String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .arg("--json")
        .arg("sniff")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run podctl sniff");
    let mut stdout = child.stdout.take().unwrap();
    let stdout = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).unwrap();
        s
    });
    let (tx, rx) = mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for l in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    (Sniff { child, stdout }, rx)
}

fn wait_for(rx: &mpsc::Receiver<String>, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(l) if l.contains(what) => return,
            Ok(l) => eprintln!("sniff: {l}"),
            Err(e) => panic!("sniff never said {what:?}: {e}"),
        }
    }
}

fn finish(mut s: Sniff) -> Vec<Value> {
    let status = s.child.wait().unwrap();
    assert!(status.success(), "sniff exit {status:?}");
    s.stdout
        .join()
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

/// The capture through a pty into `podctl sniff`; returns sniff's lines.
fn sniff_pty(file: &Path) -> Vec<Value> {
    let bytes = std::fs::read(file).expect("testdata capture");
    let pty = nix::pty::openpty(None, None).expect("openpty");
    // Raw mode before any byte goes in: the line discipline must not touch them.
    let mut t = nix::sys::termios::tcgetattr(pty.slave.as_fd()).unwrap();
    nix::sys::termios::cfmakeraw(&mut t);
    nix::sys::termios::tcsetattr(pty.slave.as_fd(), nix::sys::termios::SetArg::TCSANOW, &t)
        .unwrap();
    let slave = nix::unistd::ttyname(pty.slave.as_fd()).expect("pty slave name");
    let (child, rx) = sniff(&[slave.to_str().unwrap(), "--baud", "230400", "--duration", "5"]);
    wait_for(&rx, "reading");
    let mut master = std::fs::File::from(pty.master);
    master.write_all(&bytes).unwrap();
    master.flush().unwrap();
    // Keep both ends open until sniff is done (closing them would hang the line up).
    let lines = finish(child);
    drop(master);
    drop(pty.slave);
    lines
}

fn check_against_decode(file: &Path, lines: &[Value]) -> Value {
    let want = decode_summary(file);
    let got = lines.last().expect("sniff printed nothing").clone();
    assert_eq!(got["proto"], "summary", "{got}");
    assert_eq!(got, want, "{}: sniff over a pty vs decode of the file", file.display());
    let messages =
        lines.iter().filter(|v| !matches!(v["proto"].as_str(), Some("summary" | "rates"))).count();
    let text = want["text_lines"].as_u64().unwrap();
    assert_eq!(messages as u64, want["frames"].as_u64().unwrap() + text, "one line per message");
    let rates: Vec<&Value> = lines.iter().filter(|v| v["proto"] == "rates").collect();
    assert!(rates.len() >= 2, "rates every second over 5 s: {}", rates.len());
    // The rates add up: messages per second × interval summed over the lines = all messages
    // (the last rates line already saw everything: the capture goes in within the first second).
    let last = rates.last().unwrap();
    assert_eq!(last["frames"], want["frames"]);
    assert_eq!(last["crc_errors"], want["crc_errors"]);
    let counted: f64 = rates
        .iter()
        .map(|r| {
            let dt = r["interval_s"].as_f64().unwrap();
            r["msgs_per_s"]
                .as_object()
                .unwrap()
                .values()
                .map(|x| x.as_f64().unwrap() * dt)
                .sum::<f64>()
        })
        .sum();
    let typed: u64 = want["types"]
        .as_object()
        .unwrap()
        .values()
        .flat_map(|m| m.as_object().unwrap().values())
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert!((counted - typed as f64).abs() < 0.5, "rates sum {counted} vs {typed}");
    want
}

#[test]
fn sniff_novatel_binary_on_a_pty_counts_like_decode() {
    let f = testdata().join("novatel/novatel_oem7_driver_ins2.gps");
    let s = check_against_decode(&f, &sniff_pty(&f));
    assert_eq!(s["format"], "novatel");
    assert!(s["frames"].as_u64().unwrap() > 500, "{s}");
}

#[test]
fn sniff_novatel_with_junk_on_a_pty_counts_like_decode() {
    let f = testdata().join("novatel/gavlab_novatel_ParsingData2.GPS");
    let s = check_against_decode(&f, &sniff_pty(&f));
    assert!(s["bytes_skipped"].as_u64().unwrap() > 0 && s["unknown"].as_u64().unwrap() > 0, "{s}");
}

#[test]
fn sniff_nmea_with_checksum_errors_on_a_pty_counts_like_decode() {
    // 104 KiB: auto-detection decides NMEA after 64 KiB without a NovAtel sync, as decode does.
    let f = testdata().join("nmea/gpsd_gpsdf.log");
    let s = check_against_decode(&f, &sniff_pty(&f));
    assert_eq!(s["format"], "nmea");
    assert!(s["crc_errors"].as_u64().unwrap() > 0, "{s}");
}

#[test]
fn sniff_a_datagram_can_bus_counts_like_decode_of_the_candump_log() {
    let log = testdata().join("canopen/CANopenDemo_tutorial_candump_excerpts.txt");
    let text = std::fs::read_to_string(&log).expect("testdata candump log");
    let frames: Vec<_> = text
        .lines()
        .filter_map(|l| protocols::candump::parse_line(l).ok().flatten())
        .map(|r| r.frame)
        .collect();
    assert!(frames.len() >= 10, "{} frames", frames.len());
    let bus = tempfile::tempdir().unwrap();
    let (child, rx) = sniff(&[bus.path().to_str().unwrap(), "--duration", "3"]);
    wait_for(&rx, "listening");
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let ep = drivers::can::datagram::DatagramEndpoint::join(bus.path(), "test-sender")
            .await
            .unwrap();
        for f in &frames {
            ep.send(f).await.unwrap();
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    });
    let lines = finish(child);
    let got = lines.last().unwrap();
    let want = decode_summary(&log);
    assert_eq!(got["proto"], "summary");
    assert_eq!(got["format"], "can");
    for k in ["frames", "unknown", "decode_errors", "crc_errors", "types"] {
        assert_eq!(got[k], want[k], "{k}: sniff {got} vs decode {want}");
    }
    assert_eq!(got["frames"].as_u64().unwrap(), frames.len() as u64);
    assert_eq!(got["lost_frames"], 0);
    // Each frame printed as decode prints it (same id, data and meaning).
    let decoded: Vec<Value> = {
        let out =
            Command::new(env!("CARGO_BIN_EXE_podctl")).arg("decode").arg(&log).output().unwrap();
        String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let sniffed: Vec<&Value> = lines.iter().filter(|v| v["proto"] == "can").collect();
    let decoded: Vec<&Value> = decoded.iter().filter(|v| v["proto"] == "can").collect();
    assert_eq!(sniffed.len(), decoded.len());
    for (s, d) in sniffed.iter().zip(&decoded) {
        let mut s = (*s).clone();
        let mut d = (*d).clone();
        for v in [&mut s, &mut d] {
            let o = v.as_object_mut().unwrap();
            // Interface name and receive time differ by nature (bus folder vs can0 in the log).
            o.remove("iface");
            o.remove("t_ns");
            o.remove("t_s");
        }
        assert_eq!(s, d);
    }
}

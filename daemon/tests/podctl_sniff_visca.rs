//! `podctl sniff --format visca` on a pty tapping a host ↔ podsim VISCA camera link.
//!
//! The test is the host: it sends inquiries and zoom commands to podsim's zoom camera (its
//! real-time pty server, `podsim::zoom_pty`) and reads the replies with `protocols::visca`.
//! Every packet it sends and receives it also writes, in order, to a second pty — a monitor tap
//! as on a Y-cable — where `podctl --json sniff --format visca` reads as from a serial port.
//! Checks: sniff prints one line per packet in the same order with the same bytes, types the
//! requests, types every zoom/focus answer by the inquiry before it with the value the host
//! decoded, reports the camera's error reply to a damaged packet, and its summary counts the
//! packets per type, the skipped junk and the decode error.
#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use drivers::clock::monotonic_ns;
use podsim::pty_link::PtyLink;
use podsim::zoom::{ViscaCamera, ZoomSpec};
use podsim::zoom_pty::{Clock, Image, serve};
use protocols::visca::{
    Address, Answer, Command as Cmd, Event, Framer, Inquiry, Message, Reply, Request, Speed,
};
use serde_json::Value;

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02X}")).collect::<Vec<_>>().join(" ")
}

fn open_port(path: &std::path::Path) -> std::fs::File {
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(nix::libc::O_NOCTTY)
        .open(path)
        .unwrap()
}

#[test]
fn sniff_decodes_a_tapped_host_camera_link() {
    let dir = tempfile::tempdir().unwrap();
    let spec: ZoomSpec = toml::from_str(
        "reply_latency_us = 5000\nreply_jitter_us = 1000\n\
         [[program]]\nat_s = 0.2\nposition = 16384\nspeed_per_s = 8192\n",
    )
    .unwrap();
    let mut cam_link = PtyLink::open(&dir.path().join("camera")).unwrap();
    let mut tap = PtyLink::open(&dir.path().join("tap")).unwrap();
    let tap_path = std::fs::read_link(dir.path().join("tap")).unwrap();
    let mono0 = monotonic_ns();
    let stop = AtomicBool::new(false);
    let truth = dir.path().to_path_buf();
    let cam = ViscaCamera::new(&spec, 0, podsim::devices::rng_for(1, 9));

    let mut sniff = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["--json", "sniff", tap_path.to_str().unwrap(), "--format", "visca"])
        .args(["--baud", "9600", "--duration", "6"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = sniff.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    // A hang guard: sniff says "reading" as soon as the pty is open (milliseconds idle).
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let l = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())).unwrap();
        if l.contains("reading") {
            break;
        }
    }
    let mut stdout = sniff.stdout.take().unwrap();
    let out_thread = std::thread::spawn(move || {
        let mut s = String::new();
        stdout.read_to_string(&mut s).unwrap();
        s
    });

    // What went over the link, in order: (bytes, what the host made of a reply).
    let mut link: Vec<(Vec<u8>, Option<Reply>)> = Vec::new();
    std::thread::scope(|s| {
        let server = s.spawn(|| {
            let clock = Clock { start_gps_ns: 0, mono0, end_gps_ns: Some(3_000_000_000) };
            let img = Image { principal_base_px: [960.0, 540.0] };
            serve(cam, &mut cam_link, img, clock, &stop, &truth).unwrap()
        });
        let mut port = open_port(&dir.path().join("camera"));
        let mut framer = Framer::new();
        let a = Address::ONE;
        let mut exchange = |req: &[u8], replies: usize, link: &mut Vec<_>, tap: &mut PtyLink| {
            port.write_all(req).unwrap();
            link.push((req.to_vec(), None));
            tap.write(req);
            let mut got = 0;
            let mut buf = [0u8; 64];
            while got < replies {
                let n = port.read(&mut buf).unwrap();
                framer.feed(&buf[..n]);
                while let Some(ev) = framer.poll() {
                    let Event::Packet { raw, message: Message::Reply(r) } = ev else {
                        panic!("{ev:?}")
                    };
                    link.push((raw.to_vec(), Some(r)));
                    tap.write(raw);
                    got += 1;
                }
            }
        };
        // Junk on the tap before the traffic (a monitor attached mid-byte).
        tap.write(&[0x13, 0x37, 0x00]);
        for k in 0..12 {
            let q = if k % 3 == 2 { Inquiry::FocusPosition } else { Inquiry::ZoomPosition };
            exchange(Request::inquiry(a, q).encode().as_bytes(), 1, &mut link, &mut tap);
            // Pacing only (≈ a host's 15 Hz poll); no check depends on it.
            std::thread::sleep(Duration::from_millis(60));
        }
        let s3 = Speed::new(3).unwrap();
        exchange(
            Request::command(a, Cmd::ZoomWideAt(s3)).encode().as_bytes(),
            2,
            &mut link,
            &mut tap,
        );
        // ACK now, completion when the motor arrives.
        exchange(
            Request::command(a, Cmd::ZoomDirect(0x1234)).encode().as_bytes(),
            2,
            &mut link,
            &mut tap,
        );
        exchange(Request::inquiry(a, Inquiry::Version).encode().as_bytes(), 1, &mut link, &mut tap);
        // A damaged packet (bad zoom parameter): the camera answers a syntax error, and the
        // tap carries the packet, which sniff rejects.
        exchange(&[0x81, 0x01, 0x04, 0x07, 0x45, 0xFF], 1, &mut link, &mut tap);
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        server.join().unwrap();
    });
    let status = sniff.wait().unwrap();
    assert!(status.success());
    let lines: Vec<Value> =
        out_thread.join().unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let msgs: Vec<&Value> = lines.iter().filter(|v| v["proto"] == "visca").collect();
    assert_eq!(msgs.len(), link.len(), "{lines:#?}");
    let mut last_inquiry = None;
    let mut answers = 0;
    for (m, (bytes, reply)) in msgs.iter().zip(&link) {
        assert_eq!(m["raw"], hex(bytes), "{m}");
        if bytes == &[0x81, 0x01, 0x04, 0x07, 0x45, 0xFF] {
            assert_eq!(m["type"], "rejected");
            assert!(m["error"].as_str().unwrap().contains("CAM_Zoom"), "{m}");
            continue;
        }
        match (protocols::visca::decode(bytes).unwrap(), reply) {
            (Message::Request(r), None) => {
                assert_eq!(m["dir"], "request");
                assert_eq!(m["to"], 1);
                if let protocols::visca::RequestBody::Inquiry(q) = r.body {
                    assert_eq!(m["type"], q.name());
                    last_inquiry = Some(q);
                }
                if let protocols::visca::RequestBody::Command(Cmd::ZoomDirect(z)) = r.body {
                    assert_eq!(m["type"], "ZoomDirect");
                    assert_eq!(m["zoom_position"], z);
                }
                if let protocols::visca::RequestBody::Command(Cmd::ZoomWideAt(s)) = r.body {
                    assert_eq!(m["type"], "ZoomWideVariable");
                    assert_eq!(m["speed"], s.get());
                }
            }
            (Message::Reply(_), Some(r)) => {
                assert_eq!(m["dir"], "reply");
                assert_eq!(m["from"], 1);
                if let Some(q) = last_inquiry.take() {
                    assert_eq!(m["type"], "answer");
                    assert_eq!(m["answer_to"], q.name());
                    match r.answer(q).unwrap() {
                        Answer::ZoomPosition(z) => assert_eq!(m["zoom_position"], z),
                        Answer::FocusPosition(f) => assert_eq!(m["focus_position"], f),
                        Answer::Version(v) => {
                            assert_eq!(m["vendor"], 0x20);
                            assert_eq!(m["model"], 0x46F);
                            assert_eq!(m["max_socket"], v.max_socket);
                        }
                        other => panic!("{other:?}"),
                    }
                    answers += 1;
                } else {
                    assert!(
                        ["ack", "completion", "error"].contains(&m["type"].as_str().unwrap()),
                        "{m}"
                    );
                }
            }
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(answers, 13);
    // The camera's answer to the damaged packet.
    assert_eq!(msgs.last().unwrap()["type"], "error");
    assert_eq!(msgs.last().unwrap()["error"], "syntax");
    let sum = lines.last().unwrap();
    assert_eq!(sum["proto"], "summary");
    assert_eq!(sum["format"], "visca");
    assert_eq!(sum["frames"], link.len() as u64 - 1);
    assert_eq!(sum["decode_errors"], 1);
    // The 3 junk bytes, and the 6 of the rejected packet.
    assert_eq!(sum["bytes_skipped"], 9);
    let types = &sum["types"]["visca"];
    assert_eq!(types["CAM_ZoomPosInq"], 8);
    assert_eq!(types["CAM_FocusPosInq"], 4);
    assert_eq!(types["answer"], 13);
    assert_eq!(types["ack"], 2);
    assert_eq!(types["completion"], 2);
    assert_eq!(types["error"], 1);
}

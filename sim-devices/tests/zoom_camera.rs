//! podsim's VISCA zoom camera driven over a real pty with the `protocols` codec, as a host
//! would: zoom and focus position inquiries at ~20 Hz while the program ramps the zoom.
//!
//! Checks (bounds from the protocol and the motor model, none from the machine's speed):
//! * every reply decodes and answers its inquiry;
//! * the reported zoom position lies on the program's ramp (computed here, independently of
//!   podsim: rest at 0 until 0.5 s, then 4096 counts/s to 0x4000) between the earliest and
//!   the latest instant the camera can have sampled it: the request's write + its line time +
//!   the configured latency, and the reply's read − its line time (±0.5 for the rounding);
//! * the focus answers follow the zoom through the lens's auto-focus curve, within the same
//!   window;
//! * the host never sees a reply before write + request line time + latency + reply line time;
//! * in the truth (`zoom.csv`), every reply was sampled between latency and latency + jitter
//!   after its request arrived, left the camera one reply line time later, and carries the
//!   position it reports.
#![allow(clippy::unwrap_used)]

use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::sync::atomic::AtomicBool;

use drivers::clock::monotonic_ns;
use podsim::pty_link::PtyLink;
use podsim::zoom::{ViscaCamera, ZoomSpec};
use podsim::zoom_pty::{Clock, Image, serve};
use protocols::visca::{Address, Answer, Event, Framer, Inquiry, Message, Request};
use rand::SeedableRng;

const MS: i64 = 1_000_000;
const LATENCY_NS: i64 = 8 * MS;
const JITTER_NS: i64 = 2 * MS;

/// 8N1 at 9600 baud, rounded up (as a UART: never faster).
fn wire_ns(bytes: i64) -> i64 {
    (bytes * 10 * 1_000_000_000 + 9599) / 9600
}

/// The program's ramp, s → counts.
fn ramp(t_ns: i64) -> f64 {
    (4096.0 * (t_ns as f64 * 1e-9 - 0.5)).clamp(0.0, 16384.0)
}

#[test]
fn inquiries_over_a_pty_follow_the_zoom_program_with_the_configured_latency() {
    let spec: ZoomSpec = toml::from_str(
        "reply_latency_us = 8000\nreply_jitter_us = 2000\nbaud = 9600\n\
         [[program]]\nat_s = 0.5\nposition = 16384\nspeed_per_s = 4096\n",
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let link_path = dir.path().join("camera");
    let mut link = PtyLink::open(&link_path).unwrap();
    let start_gps = 0;
    let mono0 = monotonic_ns() + 50 * MS;
    let end_gps = 3_200 * MS;
    let cam = ViscaCamera::new(&spec, start_gps, rand::rngs::StdRng::seed_from_u64(3));
    let stop = AtomicBool::new(false);
    let truth = dir.path().to_path_buf();

    let (host, (_cam, summary)) = std::thread::scope(|s| {
        let server = s.spawn(|| {
            let img = Image { principal_base_px: [960.0, 540.0] };
            let clock = Clock { start_gps_ns: start_gps, mono0, end_gps_ns: Some(end_gps) };
            serve(cam, &mut link, img, clock, &stop, &truth).unwrap()
        });
        let mut port = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(&link_path)
            .unwrap();
        let mut framer = Framer::new();
        let mut rows = Vec::new();
        let gps = |mono: i64| start_gps + (mono - mono0);
        while gps(monotonic_ns()) < 0 {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let mut k = 0;
        while gps(monotonic_ns()) < end_gps - 300 * MS {
            let q = if k % 4 == 3 { Inquiry::FocusPosition } else { Inquiry::ZoomPosition };
            let req = Request::inquiry(Address::ONE, q).encode();
            let t_w = gps(monotonic_ns());
            port.write_all(req.as_bytes()).unwrap();
            let mut buf = [0u8; 64];
            let (answer, t_r) = 'read: loop {
                let n = port.read(&mut buf).unwrap();
                assert!(n > 0, "pty closed");
                let t_r = gps(monotonic_ns());
                framer.feed(&buf[..n]);
                match framer.poll() {
                    Some(Event::Packet { message: Message::Reply(r), .. }) => {
                        assert_eq!(framer.poll(), None, "one reply per inquiry");
                        break 'read (r.answer(q).unwrap(), t_r);
                    }
                    Some(other) => panic!("{other:?}"),
                    None => {} // part of a reply: read on
                }
            };
            rows.push((q, t_w, t_r, answer));
            k += 1;
            std::thread::sleep(std::time::Duration::from_millis(40));
        }
        let out = server.join().unwrap();
        (rows, out)
    });

    assert!(host.len() >= 30, "only {} inquiries", host.len());
    let mut host_latency: Vec<i64> = Vec::new();
    for &(q, t_w, t_r, answer) in &host {
        let earliest = t_w + wire_ns(5) + LATENCY_NS;
        let latest = t_r - wire_ns(7);
        assert!(latest >= earliest, "reply read {} ns after the write", t_r - t_w);
        host_latency.push(t_r - t_w);
        let (lo, hi) = (ramp(earliest) - 0.5, ramp(latest) + 0.5);
        match answer {
            Answer::ZoomPosition(z) => {
                assert!((lo..=hi).contains(&f64::from(z)), "zoom {z} outside [{lo}, {hi}]");
            }
            Answer::FocusPosition(f) => {
                let (flo, fhi) = (spec.lens_at(lo.max(0.0)).focus, spec.lens_at(hi).focus);
                assert!((flo..=fhi).contains(&f), "focus {f:#x} outside [{flo:#x}, {fhi:#x}]");
            }
            other => panic!("{q:?}: {other:?}"),
        }
    }
    // The ramp was crossed (the test saw the lens move, not just rest).
    let zs: Vec<u16> = host
        .iter()
        .filter_map(|r| if let Answer::ZoomPosition(z) = r.3 { Some(z) } else { None })
        .collect();
    assert_eq!(zs[0], 0);
    assert!(*zs.last().unwrap() > 8000, "{zs:?}");

    // The truth: one reply row per inquiry, timed by the model.
    let csv = std::fs::read_to_string(dir.path().join("zoom.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), host.len());
    assert_eq!(summary.replies as usize, host.len());
    let mut jitter = Vec::new();
    for (r, h) in rows.iter().zip(&host) {
        assert_eq!(r[col("kind")], "reply");
        let t: i64 = r[col("t_gps_ns")].parse().unwrap();
        let req: i64 = r[col("request_gps_ns")].parse().unwrap();
        let end: i64 = r[col("end_gps_ns")].parse().unwrap();
        let lat = t - req;
        assert!((LATENCY_NS..=LATENCY_NS + JITTER_NS).contains(&lat), "latency {lat}");
        jitter.push(lat - LATENCY_NS);
        assert_eq!(end - t, wire_ns(7));
        // The request reached the camera after the host wrote it (+ its line time).
        assert!(req >= h.1 + wire_ns(5));
        let z: f64 = r[col("zoom_position")].parse().unwrap();
        if let Answer::ZoomPosition(reported) = h.3 {
            assert_eq!(z.round() as u16, reported);
            assert!((z - ramp(t)).abs() < 1e-3, "truth {z} vs program {}", ramp(t));
        }
        let f_mm: f64 = r[col("f_mm")].parse().unwrap();
        assert!((f_mm - spec.lens_at(z).f_mm).abs() < 1e-6);
    }
    host_latency.sort_unstable();
    let med = host_latency[host_latency.len() / 2];
    let max_j = jitter.iter().max().unwrap();
    let min_j = jitter.iter().min().unwrap();
    println!(
        "{} inquiries; host-measured latency median {:.2} ms (model ≥ {:.2} ms), max {:.2} ms; \
         truth jitter {:.2}..{:.2} ms",
        host.len(),
        med as f64 / 1e6,
        (wire_ns(5) + LATENCY_NS + wire_ns(7)) as f64 / 1e6,
        *host_latency.last().unwrap() as f64 / 1e6,
        *min_j as f64 / 1e6,
        *max_j as f64 / 1e6
    );
}

/// `podsim run` with `[camera.zoom]`: the camera's pty is announced in the ready line and
/// `rig.json`, answers over it, and after the run `zoom.csv` has a row per reply and per
/// exposure, the exposures' zoom on the program's ramp until the host's zoom stop, then held.
#[test]
fn podsim_run_serves_the_camera_and_writes_the_zoom_truth() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let bin = env!("CARGO_BIN_EXE_podsim");
    let show = std::process::Command::new(bin).args(["show", "tower-crane"]).output().unwrap();
    assert!(show.status.success());
    let mut scenario = String::from_utf8(show.stdout).unwrap();
    scenario += "\n[camera.zoom]\nreply_latency_us = 8000\nreply_jitter_us = 2000\n\
                 [[camera.zoom.program]]\nat_s = 0.5\nposition = 16384\nspeed_per_s = 4096\n";
    std::fs::write(p("zoom.toml"), scenario).unwrap();
    let mut child = std::process::Command::new(bin)
        .args(["run", "--scenario", &p("zoom.toml"), "--rig-file", &p("rig.json")])
        .args(["--pos-link", &p("pos"), "--gnss-link", &p("gnss"), "--can-bus-dir", &p("can")])
        .args(["--camera-link", &p("camera"), "--duration", "3"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut ready = String::new();
    std::io::BufRead::read_line(&mut out, &mut ready).unwrap();
    assert!(ready.contains(&format!("VISCA camera {} -> /dev/pts/", p("camera"))), "{ready}");
    let rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("rig.json")).unwrap()).unwrap();
    assert_eq!(rig["camera"], p("camera"));
    let (start_gps, start_host) =
        (rig["start_gps_ns"].as_i64().unwrap(), rig["start_host_ns"].as_i64().unwrap());

    let mut port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY)
        .open(p("camera"))
        .unwrap();
    let mut framer = Framer::new();
    let mut replies = Vec::new();
    let mut ask = |bytes: &[u8], n: usize| {
        port.write_all(bytes).unwrap();
        let mut got = Vec::new();
        let mut buf = [0u8; 64];
        while got.len() < n {
            let k = port.read(&mut buf).unwrap();
            assert!(k > 0);
            framer.feed(&buf[..k]);
            while let Some(ev) = framer.poll() {
                match ev {
                    Event::Packet { message: Message::Reply(r), .. } => got.push(r),
                    other => panic!("{other:?}"),
                }
            }
        }
        got
    };
    let inq = Request::inquiry(Address::ONE, Inquiry::ZoomPosition).encode();
    for _ in 0..10 {
        let r = ask(inq.as_bytes(), 1);
        assert!(matches!(r[0].answer(Inquiry::ZoomPosition), Ok(Answer::ZoomPosition(_))));
        replies.push(r[0]);
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let stop = Request::command(Address::ONE, protocols::visca::Command::ZoomStop).encode();
    let t_stop_host = monotonic_ns();
    let r = ask(stop.as_bytes(), 2);
    use protocols::visca::{ReplyBody, Socket};
    let s1 = Socket::new(1).unwrap();
    assert_eq!(
        r.iter().map(|r| r.body).collect::<Vec<_>>(),
        vec![ReplyBody::Ack(s1), ReplyBody::Completion(s1)]
    );
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
    assert!(child.wait().unwrap().success());
    assert!(rest.contains("VISCA 12 replies to 11 packets (0 rejected)"), "{rest}");

    let csv = std::fs::read_to_string(dir.path().join("truth/zoom.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let n_reply = rows.iter().filter(|r| r[0] == "reply").count();
    assert_eq!(n_reply, 12);
    let exposures = std::fs::read_to_string(dir.path().join("truth/exposures.csv")).unwrap();
    let n_exp = exposures.lines().count() - 1;
    assert!(n_exp > 20, "{n_exp} exposures");
    let exp: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == "exposure").collect();
    assert_eq!(exp.len(), n_exp);
    // The stop took effect when the camera acted on it (its ACK's sample time), which is after
    // the host wrote it + its line time + the latency.
    let ack = rows.iter().find(|r| r[0] == "reply" && r[col("packet")] == "90 41 FF").unwrap();
    let t_stop: i64 = ack[col("t_gps_ns")].parse().unwrap();
    let t_stop_written = start_gps + (t_stop_host - start_host);
    assert!(t_stop >= t_stop_written + wire_ns(6) + LATENCY_NS);
    let held_at = ramp(t_stop - start_gps);
    let mut held = None;
    for r in exp {
        let t: i64 = r[col("t_gps_ns")].parse().unwrap();
        let z: f64 = r[col("zoom_position")].parse().unwrap();
        let f: f64 = r[col("f_mm")].parse().unwrap();
        assert!((17.0..=340.0).contains(&f));
        if t <= t_stop {
            assert!((z - ramp(t - start_gps)).abs() < 1e-3, "{t}: {z}");
        } else {
            assert!((z - held_at).abs() < 1e-3, "the zoom holds after the stop: {z}");
            held = Some(z);
        }
    }
    assert!(held.is_some_and(|h| h > 1000.0 && h < 16384.0), "{held:?}");
}

/// The camera as VISCA over IP on a loopback UDP socket: RESET → control ACK with its number;
/// every reply carries its request's sequence number (a zoom direct's completion, arriving
/// after other exchanges, its own); undecodable datagrams and replies sent to the camera get
/// the control ERROR 0F 02.
#[test]
fn the_camera_over_udp_echoes_sequence_numbers() {
    use protocols::visca::ip::{self, Control, ControlError, Datagram, Payload};
    use protocols::visca::{Command, ReplyBody, Socket};
    let mut spec: ZoomSpec =
        toml::from_str("reply_latency_us = 3000\nreply_jitter_us = 500\n").unwrap();
    spec.baud = podsim::zoom_pty::IP_BAUD;
    let dir = tempfile::tempdir().unwrap();
    let cam_sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let cam_addr = cam_sock.local_addr().unwrap();
    let host = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    host.set_read_timeout(Some(std::time::Duration::from_secs(10))).unwrap();
    let stop = AtomicBool::new(false);
    let cam = ViscaCamera::new(&spec, 0, rand::rngs::StdRng::seed_from_u64(5));
    let truth = dir.path().to_path_buf();
    std::thread::scope(|s| {
        let server = s.spawn(|| {
            let clock = Clock { start_gps_ns: 0, mono0: monotonic_ns(), end_gps_ns: None };
            let img = Image { principal_base_px: [960.0, 540.0] };
            podsim::zoom_pty::serve_udp(cam, cam_sock, img, clock, &stop, &truth).unwrap()
        });
        let recv = || {
            let mut b = [0u8; 64];
            let (n, from) = host.recv_from(&mut b).unwrap();
            assert_eq!(from, cam_addr);
            ip::decode(&b[..n]).unwrap()
        };
        let send = |d: &[u8]| {
            host.send_to(d, cam_addr).unwrap();
        };
        send(Datagram::control(7, Control::Reset).encode().as_bytes());
        assert_eq!(recv(), Datagram::control(7, Control::Ack));
        let a = Address::ONE;
        let reply = |seq, body| {
            Datagram::visca(seq, Message::Reply(protocols::visca::Reply { from: a, body }))
        };
        let s1 = Socket::new(1).unwrap();
        // Zoom direct (seq 0): ACK now; 0x2000 at 4096/s arrives 2 s later.
        let zd = Message::Request(Request::command(a, Command::ZoomDirect(0x2000)));
        send(Datagram::visca(0, zd).encode().as_bytes());
        assert_eq!(recv(), reply(0, ReplyBody::Ack(s1)));
        // Meanwhile an inquiry (seq 1) and a damaged datagram (seq 2) and a reply (seq 3).
        let q = Message::Request(Request::inquiry(a, Inquiry::ZoomPosition));
        send(Datagram::visca(1, q).encode().as_bytes());
        let d = recv();
        assert_eq!(d.sequence, 1);
        let Payload::Visca(Message::Reply(r)) = d.payload else { panic!("{d:?}") };
        let Answer::ZoomPosition(z) = r.answer(Inquiry::ZoomPosition).unwrap() else { panic!() };
        assert!(z > 0 && z < 0x2000, "moving: {z:#x}");
        send(&[0x01, 0x00, 0x00, 0x05, 0x00, 0x00, 0x00, 0x02, 0x81, 0x01, 0x04, 0x07, 0xFF]);
        assert_eq!(recv(), Datagram::control(2, Control::Error(ControlError::Message)));
        send(reply(3, ReplyBody::Ack(s1)).encode().as_bytes());
        assert_eq!(recv(), Datagram::control(3, Control::Error(ControlError::Message)));
        // The completion, with the zoom direct's number.
        assert_eq!(recv(), reply(0, ReplyBody::Completion(s1)));
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        let (_, sum) = server.join().unwrap();
        assert_eq!(sum.replies, 3);
        assert_eq!(sum.received, (2, 2));
    });
    let csv = std::fs::read_to_string(dir.path().join("zoom.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3);
}

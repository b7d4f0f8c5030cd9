//! `run`: real-time output over a pty behind its symlink, at the POS rate, with an unplug/replug.
#![allow(clippy::unwrap_used)]

mod common;

use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;
use std::time::{Duration, Instant};

use podsim::protocol_encoders::ProtocolEncoders;
use podsim::scenario::{FaultKind, FaultSpec, FaultTarget, Scenario};
use podsim::world::World;
use protocols::novatel::framer::{Event, Framer};

#[test]
fn pos_pty_streams_in_real_time_and_replugs() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Scenario::load("tower-crane").unwrap();
    s.transports.pos_link = dir.path().join("pos").to_str().unwrap().into();
    s.transports.gnss_link = dir.path().join("gnss").to_str().unwrap().into();
    s.faults = vec![FaultSpec {
        at_s: 1.5,
        duration_s: 0.5,
        kind: FaultKind::Unplug,
        device: Some(FaultTarget::Pos),
        ber: None,
        probability: None,
        jump_s: None,
        rate_hz: None,
        node_id: None,
    }];
    let pos_link = std::path::PathBuf::from(&s.transports.pos_link);
    let rig_file = dir.path().join("rig.json");
    let opts = podsim::run::RunOptions {
        duration_ns: Some(3_000_000_000),
        rig_file: rig_file.clone(),
        truth_dir: dir.path().join("truth"),
    };
    // A second endpoint on the datagram CAN bus, as podd would join it.
    let bus = dir.path().join("canbus");
    let sink = podsim::can_sink::DatagramSink::join(&bus, "podsim").unwrap();
    let listener = std::thread::spawn({
        let bus = bus.clone();
        move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
            rt.block_on(async {
                let ep =
                    drivers::can::datagram::DatagramEndpoint::join(&bus, "podd").await.unwrap();
                let mut ids = Vec::new();
                let until = Instant::now() + Duration::from_millis(1500);
                while let Ok(Ok(rx)) = tokio::time::timeout_at(until.into(), ep.recv()).await {
                    ids.push((rx.wire.frame.id(), rx.rx_mono_ns));
                }
                ids
            })
        }
    });
    let runner = std::thread::spawn(move || {
        let mut enc = ProtocolEncoders::new(&s);
        podsim::run::run(World::new(s), &mut enc, Some(Box::new(sink)), &opts).unwrap()
    });
    // Wait for the link, then read the first second of POS output.
    let t0 = Instant::now();
    while !pos_link.exists() {
        assert!(t0.elapsed() < Duration::from_secs(5), "link never appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOCTTY)
        .open(&pos_link)
        .unwrap();
    let mut framer = Framer::new();
    let mut buf = [0u8; 4096];
    let read_start = Instant::now();
    let mut inspvas = 0;
    while read_start.elapsed() < Duration::from_millis(1000) {
        let n = f.read(&mut buf).unwrap();
        framer.feed(&buf[..n]);
        while let Some(ev) = framer.poll() {
            if let Event::Frame(fr) = ev
                && fr.header().message_id == 508
            {
                inspvas += 1;
            }
        }
    }
    // 200 Hz for about one second of reading.
    assert!((150..=230).contains(&inspvas), "{inspvas} INSPVAS in ~1 s");
    drop(f);
    let rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rig_file).unwrap()).unwrap();
    assert_eq!(rig["pos"].as_str().unwrap(), pos_link.to_str().unwrap());
    assert!(rig["truth_dir"].is_string());
    assert_eq!(rig["can"]["transport"], "datagram");
    // SYNC at 200 Hz and both encoders' TPDO1 answering reached the other endpoint.
    let ids = listener.join().unwrap();
    let n = |id: u32| ids.iter().filter(|(i, _)| *i == id).count();
    assert!(n(0x080) > 100, "{} SYNCs on the datagram bus", n(0x080));
    assert!(n(0x191) + 2 >= n(0x080) && n(0x192) + 2 >= n(0x080), "encoders answer every SYNC");
    // During the unplug window the symlink is gone; afterwards it points at a new pty.
    let mut saw_gone = false;
    let mut new_pts = None;
    while t0.elapsed() < Duration::from_millis(2900) {
        match std::fs::read_link(&pos_link) {
            Err(_) => saw_gone = true,
            Ok(p) if saw_gone => {
                new_pts = Some(p);
                break;
            }
            Ok(_) => {}
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(saw_gone, "unplug removed the link");
    let sum = runner.join().unwrap();
    assert_eq!(sum.replugs[0], 1);
    assert!(new_pts.is_some(), "replugged");
    assert!(dir.path().join("truth/pose.csv").exists());
    // Without a CAN sink the bus is still simulated and logged (candump -l, monotonic times).
    let can = std::fs::read_to_string(dir.path().join("truth/can.log")).unwrap();
    let syncs = can.lines().filter(|l| l.ends_with(" 080#")).count();
    assert!((550..=601).contains(&syncs), "{syncs} SYNCs in 3 s at 200 Hz");
    // Each frame was written at its last-byte time: start + len × 10 / 460800 baud, never early;
    // the OS scheduler on a shared 2-core machine adds latency, so bound the median (< 2 ms)
    // and the 95th percentile (< 20 ms) rather than every single write.
    let c = common::Csv::read(&dir.path().join("truth/pos.times.csv"));
    assert!(c.rows.len() > 400);
    let mut late: Vec<i64> = c
        .rows
        .iter()
        .map(|row| {
            let due = c.i64(row, "start_host_ns")
                + (c.i64(row, "byte_len") * 10 * 1_000_000_000 + 460_799) / 460_800;
            c.i64(row, "last_byte_host_ns") - due
        })
        .collect();
    assert!(late.iter().all(|l| *l >= 0), "never written before its last-byte time");
    late.sort_unstable();
    let (median, p95) = (late[late.len() / 2], late[late.len() * 95 / 100]);
    eprintln!("write lateness: median {median} ns, p95 {p95} ns, max {} ns", late[late.len() - 1]);
    assert!(median < 2_000_000 && p95 < 20_000_000, "lateness median {median} ns, p95 {p95} ns");
}

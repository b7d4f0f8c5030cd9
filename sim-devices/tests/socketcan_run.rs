//! `podsim run` on SocketCAN: the tower-crane bus on a real kernel's vcan interface.
//!
//! These tests need a kernel with CAN: natively on such a host (as root, to create vcan), or
//! inside the qemu rig, which `tests/socketcan_rig.rs` boots and runs this very binary in. On a
//! host without AF_CAN and outside the rig each test says so and returns — the rig wrapper then
//! runs them for real and fails unless every test here ran and passed in the guest. Inside the
//! rig (`PODD_RIG_GUEST=1`) a missing AF_CAN is a failure.
//!
//! The bus is read with `drivers`' SocketCAN link (kernel receive stamps on
//! `CLOCK_MONOTONIC`), a socket of its own, so it sees podsim's frames through the kernel's
//! loopback as podd would. Expected values come from the tower-crane scenario file (SYNC
//! 200 Hz, encoders 17/18 → TPDO1 0x191/0x192, trigger board 16 → 0x190 exposure / 0x290 PPS,
//! heartbeats 0x700 + node every 1000 ms, camera 25 fps) and CiA 301 (SYNC = COB-ID 0x080;
//! synchronous TPDOs only on SYNC), checked against the scenario before use.
#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use drivers::can::socketcan_link::SocketCanLink;
use drivers::can::{StampSource, af_can_available};
use drivers::clock::{SharedOffset, monotonic_ns};
use podsim::protocol_encoders::ProtocolEncoders;
use podsim::scenario::Scenario;
use podsim::socketcan_sink::SocketCanSink;
use podsim::world::World;
use protocols::can::CanFrame;
use socketcan::Socket;

fn can_here() -> bool {
    if af_can_available() {
        return true;
    }
    assert!(std::env::var_os("PODD_RIG_GUEST").is_none(), "AF_CAN missing inside the rig guest");
    eprintln!(
        "no AF_CAN on this kernel: these tests run inside the qemu rig (tests/socketcan_rig.rs)"
    );
    false
}

fn run_cmd(cmd: &str, args: &[&str]) {
    let out = Command::new(cmd).args(args).output().unwrap_or_else(|e| panic!("run {cmd}: {e}"));
    assert!(out.status.success(), "{cmd} {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// Create (if needed) and bring up a vcan interface of this name.
fn vcan(name: &str) -> String {
    if !std::path::Path::new("/sys/class/net").join(name).exists() {
        run_cmd("ip", &["link", "add", "dev", name, "type", "vcan"]);
    }
    run_cmd("ip", &["link", "set", "up", name]);
    name.to_owned()
}

/// The rig's init mounts no devpts; podsim's serial devices are ptys, so mount one (guest only).
fn ptys() {
    if std::env::var_os("PODD_RIG_GUEST").is_some()
        && !std::path::Path::new("/dev/pts/ptmx").exists()
    {
        std::fs::create_dir_all("/dev/pts").unwrap();
        run_cmd("mount", &["-t", "devpts", "-o", "ptmxmode=0666", "devpts", "/dev/pts"]);
    }
}

fn tower_crane(dir: &std::path::Path, iface: &str) -> Scenario {
    let mut s = Scenario::load("tower-crane").unwrap();
    s.transports.pos_link = dir.join("pos").to_str().unwrap().into();
    s.transports.gnss_link = dir.join("gnss").to_str().unwrap().into();
    s.transports.can_iface = Some(iface.into());
    // The figures this test expects, from the scenario file.
    assert_eq!(s.can.sync_rate_hz, 200.0);
    assert_eq!(s.can.heartbeat_ms, 1000.0);
    assert_eq!(s.can.trigger.node_id, 16);
    assert_eq!(s.mounting.azimuth_encoder.node_id, 17);
    assert_eq!(s.mounting.elevation_encoder.node_id, 18);
    assert_eq!(s.camera.fps, 25.0);
    s
}

/// Everything on `iface` until `stop`, as (frame, kernel rx stamp on CLOCK_MONOTONIC).
fn listen(iface: &str, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<Vec<(CanFrame, i64)>> {
    let iface = iface.to_owned();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let h = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async {
            let link = SocketCanLink::open(&iface, &[], false, SharedOffset::default()).unwrap();
            ready_tx.send(()).unwrap();
            let mut got = Vec::new();
            while !stop.load(Ordering::SeqCst) {
                if let Ok(r) = tokio::time::timeout(Duration::from_millis(50), link.recv()).await {
                    let (r, _) = r.unwrap();
                    assert_eq!(r.stamp, StampSource::Kernel, "kernel receive stamp");
                    got.push((r.frame, r.rx_mono_ns));
                }
            }
            got
        })
    });
    ready_rx.recv_timeout(Duration::from_secs(10)).expect("listener up");
    h
}

fn wait_rig(rig_file: &std::path::Path) -> serde_json::Value {
    // Hang guard: podsim writes rig.json once its links are up, in milliseconds.
    podd_testkit::wait_for("rig.json", Duration::from_secs(20), || rig_file.exists());
    std::thread::sleep(Duration::from_millis(20)); // written in one go; let it land
    serde_json::from_str(&std::fs::read_to_string(rig_file).unwrap()).unwrap()
}

/// Per TPDO id, how many fall in each interval between consecutive SYNCs (and after the last).
fn per_sync(frames: &[(CanFrame, i64)], id: u32) -> Vec<usize> {
    let mut counts = Vec::new();
    for (f, _) in frames {
        if f.id() == 0x080 {
            counts.push(0);
        } else if f.id() == id {
            match counts.last_mut() {
                Some(c) => *c += 1,
                None => panic!("TPDO {id:03X} before any SYNC"),
            }
        }
    }
    counts
}

fn ids(frames: &[(CanFrame, i64)], id: u32) -> Vec<i64> {
    frames.iter().filter(|(f, _)| f.id() == id).map(|(_, t)| *t).collect()
}

fn rate_hz(times: &[i64]) -> f64 {
    (times.len() - 1) as f64 / ((times[times.len() - 1] - times[0]) as f64 * 1e-9)
}

/// The rate of `times` is `nominal_hz` within 5 % (TCG's kernel stamps) plus what podsim's own
/// lateness can do: the first frame on time and the last `max_late_ns` late (or the reverse)
/// stretches or shrinks the span by up to `max_late_ns`.
fn assert_rate(times: &[i64], nominal_hz: f64, max_late_ns: i64, what: &str) {
    let r = rate_hz(times);
    let span_s = (times.len() - 1) as f64 / nominal_hz;
    let tol_hz = nominal_hz * (0.05 + max_late_ns as f64 * 1e-9 / span_s);
    assert!(
        (r - nominal_hz).abs() < tol_hz,
        "{what} rate {r:.2} Hz, nominal {nominal_hz} ± {tol_hz:.2} (podsim at most {:.1} ms late)",
        max_late_ns as f64 * 1e-6
    );
}

/// Runs everywhere: without AF_CAN the error says so, with it a missing interface is named.
#[test]
fn open_errors_name_the_interface() {
    use podsim::socketcan_sink::SocketCanSinkError as E;
    let err = SocketCanSink::open("nosuchcan7").err().expect("no such interface");
    let msg = err.to_string();
    assert!(msg.contains("nosuchcan7"), "{msg}");
    if af_can_available() {
        assert!(matches!(err, E::NoInterface { .. }), "{err:?}");
        assert!(msg.contains("type vcan"), "{msg}");
    } else {
        assert!(matches!(err, E::NoAfCan { .. }), "{err:?}");
        assert!(msg.contains("no SocketCAN"), "{msg}");
    }
}

#[test]
fn podsim_drives_the_tower_crane_bus_on_vcan() {
    if !can_here() {
        return;
    }
    ptys();
    let iface = vcan("vcan0");
    let dir = tempfile::tempdir().unwrap();
    let s = tower_crane(dir.path(), &iface);
    let rig_file = dir.path().join("rig.json");
    let truth_dir = dir.path().join("truth");
    let opts = podsim::run::RunOptions {
        duration_ns: Some(2_500_000_000),
        rig_file: rig_file.clone(),
        truth_dir: truth_dir.clone(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let listener = listen(&iface, stop.clone());
    let sink = SocketCanSink::open(&iface).unwrap();
    let runner = std::thread::spawn(move || {
        let mut enc = ProtocolEncoders::new(&s);
        podsim::run::run(World::new(s), &mut enc, Some(Box::new(sink)), &opts).unwrap()
    });
    let rig = wait_rig(&rig_file);
    assert_eq!(rig["can"], serde_json::json!({"transport": "socketcan", "iface": "vcan0"}));
    let sum = runner.join().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::SeqCst);
    let frames = listener.join().unwrap();

    // Everything podsim logged as sent reached another socket on the interface, in order.
    let log = std::fs::read_to_string(truth_dir.join("can.log")).unwrap();
    let logged: Vec<CanFrame> = log
        .lines()
        .filter_map(|l| protocols::candump::parse_line(l).unwrap())
        .map(|r| r.frame)
        .collect();
    assert_eq!(sum.can_frames as usize, logged.len());
    let seen: Vec<CanFrame> = frames.iter().map(|(f, _)| *f).collect();
    assert_eq!(seen, logged, "frames on vcan0 = podsim's can.log, in order");

    // podsim is the SYNC producer here: SYNC at 200 Hz (kernel stamps; TCG jitter allowed 5 %).
    let syncs = ids(&frames, 0x080);
    assert!(syncs.len() >= 400, "{} SYNCs in 2.5 s", syncs.len());
    assert_rate(&syncs, 200.0, sum.max_late_ns, "SYNC");
    // Both encoders answer every SYNC once, before the next SYNC (the last may be cut off).
    for id in [0x191, 0x192] {
        let c = per_sync(&frames, id);
        let last = c.len() - 1;
        assert!(c[..last].iter().all(|&n| n == 1), "{id:03X} answers per SYNC: {c:?}");
        assert!(c[last] <= 1);
        assert_rate(&ids(&frames, id), 200.0, sum.max_late_ns, &format!("{id:03X}"));
    }
    // Heartbeats of nodes 16, 17, 18 every second: state 0x05 (operational).
    for node in [16u32, 17, 18] {
        let hb: Vec<&CanFrame> =
            frames.iter().map(|(f, _)| f).filter(|f| f.id() == 0x700 + node).collect();
        assert!((2..=3).contains(&hb.len()), "node {node}: {} heartbeats in 2.5 s", hb.len());
        assert!(hb.iter().all(|f| f.data() == [0x05]), "node {node} heartbeat state");
    }
    // The trigger board: an exposure report per frame at 25 fps, PPS reports at 1 Hz.
    let expo = ids(&frames, 0x190);
    assert!((55..=65).contains(&expo.len()), "{} exposure reports in 2.5 s", expo.len());
    assert_rate(&expo, 25.0, sum.max_late_ns, "exposure report");
    let pps = ids(&frames, 0x290);
    assert!((2..=3).contains(&pps.len()), "{} PPS reports in 2.5 s", pps.len());
    eprintln!(
        "vcan0: {} frames, {} SYNC ({:.1} Hz), {} exposure reports, {} PPS reports; \
         latest write {:.2} ms behind schedule",
        frames.len(),
        syncs.len(),
        rate_hz(&syncs),
        expo.len(),
        pps.len(),
        sum.max_late_ns as f64 * 1e-6
    );
}

#[test]
fn encoders_answer_host_sync_on_vcan_and_only_it() {
    if !can_here() {
        return;
    }
    ptys();
    let iface = vcan("vcan1");
    let dir = tempfile::tempdir().unwrap();
    let mut s = tower_crane(dir.path(), &iface);
    s.can.sync_from_host = true;
    let rig_file = dir.path().join("rig.json");
    let opts = podsim::run::RunOptions {
        duration_ns: Some(2_500_000_000),
        rig_file: rig_file.clone(),
        truth_dir: dir.path().join("truth"),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let listener = listen(&iface, stop.clone());
    let sink = SocketCanSink::open(&iface).unwrap();
    let runner = std::thread::spawn(move || {
        let mut enc = ProtocolEncoders::new(&s);
        podsim::run::run(World::new(s), &mut enc, Some(Box::new(sink)), &opts).unwrap()
    });
    let rig = wait_rig(&rig_file);
    assert_eq!(rig["sync_from_host"], true);
    assert_eq!(rig["can"]["transport"], "socketcan");
    let mono0 = rig["start_host_ns"].as_i64().unwrap();

    // The host: a socket of its own sends SYNC at 100 Hz from 0.5 s to 1.5 s, then stops.
    let host = socketcan::CanSocket::open(&iface).unwrap();
    let mut sent = 0u64;
    let mut next = mono0 + 500_000_000;
    let mut counter = drivers::can::driver::SyncCounter::new(Some(240));
    while next < mono0 + 1_500_000_000 {
        while monotonic_ns() < next {
            std::thread::sleep(Duration::from_micros(200));
        }
        let f = drivers::can::driver::sync_frame(Some(counter.advance().unwrap()));
        host.write_frame(&drivers::can::socketcan_link::to_socketcan(&f)).unwrap();
        sent += 1;
        next += 10_000_000;
    }
    let sum = runner.join().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::SeqCst);
    let frames = listener.join().unwrap();

    // podsim took every SYNC and nothing else: its own frames were not echoed back to it.
    assert_eq!(sum.host_sync.host_syncs, sent, "{:?}", sum.host_sync);
    assert_eq!(sum.host_sync.host_frames_ignored, 0, "podsim received its own frames");
    let syncs = ids(&frames, 0x080);
    assert_eq!(syncs.len() as u64, sent, "podsim produced SYNCs of its own");
    let last_sync = *syncs.last().unwrap();
    // Exactly one TPDO per encoder per SYNC, the n-th after the n-th SYNC; none before the
    // first SYNC (per_sync panics) and none once the host stops.
    let mut before_next = 0;
    for id in [0x191, 0x192] {
        let c = per_sync(&frames, id);
        let t = ids(&frames, id);
        assert_eq!(t.len(), syncs.len(), "{id:03X}: {} answers to {} SYNCs", t.len(), sent);
        for (k, (tp, ts)) in t.iter().zip(&syncs).enumerate() {
            assert!(tp > ts, "{id:03X} answer {k} before its SYNC");
        }
        // The reply delay is < 1 ms; a busy VM may hold podsim back by `max_late_ns`.
        let late = sum.host_sync.max_late_ns;
        assert!(
            *t.last().unwrap() < last_sync + 50_000_000 + late,
            "{id:03X} answer {} ms after the last SYNC (podsim at most {} ms late)",
            (t.last().unwrap() - last_sync) / 1_000_000,
            late / 1_000_000
        );
        before_next += c.iter().filter(|&&n| n == 1).count();
    }
    assert!(
        frames.iter().all(|(f, t)| !(0x191..=0x192).contains(&f.id())
            || *t < last_sync + 50_000_000 + sum.host_sync.max_late_ns),
        "TPDOs after the host stopped"
    );
    // Heartbeats went on without SYNC.
    let hb = ids(&frames, 0x700 + 17);
    assert!((2..=3).contains(&hb.len()), "{} heartbeats of node 17", hb.len());
    assert!(hb.iter().any(|t| *t > last_sync + 100_000_000), "a heartbeat after the SYNCs stopped");
    eprintln!(
        "vcan1: {sent} host SYNCs, {} TPDOs; {before_next} of {} answers before the next SYNC",
        ids(&frames, 0x191).len() + ids(&frames, 0x192).len(),
        2 * sent
    );
}

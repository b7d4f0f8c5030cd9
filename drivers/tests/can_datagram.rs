//! The datagram CAN bus (hosts without CAN, podsim): frames both ways, filters, SYNC, rate.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use drivers::can::datagram::{DatagramEndpoint, WIRE_LEN};
use drivers::can::{
    CanConfig, CanEvent, CanFilter, StampSource, SyncConfig, TransportConfig, spawn_can,
};
use drivers::clock::{SharedOffset, monotonic_ns};
use protocols::can::CanFrame;
use tokio::sync::mpsc;
use tokio::time::timeout;

async fn next(rx: &mut mpsc::Receiver<CanEvent>) -> CanEvent {
    timeout(Duration::from_secs(5), rx.recv()).await.expect("event in time").expect("task alive")
}

async fn start(
    dir: &std::path::Path,
    filters: Vec<CanFilter>,
    sync: Option<SyncConfig>,
) -> (drivers::can::CanHandle, mpsc::Receiver<CanEvent>) {
    let mut cfg = CanConfig::new(TransportConfig::Datagram {
        bus_dir: dir.to_path_buf(),
        name: "podd".into(),
    });
    cfg.filters = filters;
    cfg.sync = sync;
    let (tx, mut rx) = mpsc::channel(20_000);
    let h = spawn_can(cfg, SharedOffset::default(), tx);
    assert!(matches!(next(&mut rx).await, CanEvent::Up { .. }));
    (h, rx)
}

async fn next_frame(rx: &mut mpsc::Receiver<CanEvent>) -> drivers::can::Received {
    loop {
        if let CanEvent::Frame(r) = next(rx).await {
            return r;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_both_ways_and_filters() {
    let dir = tempfile::tempdir().unwrap();
    let (h, mut rx) = start(dir.path(), CanFilter::for_nodes(&[3], &[]), None).await;
    let sim = DatagramEndpoint::join(dir.path(), "podsim").await.unwrap();
    tokio::time::sleep(Duration::from_millis(60)).await; // peers rescan
    let before = monotonic_ns();
    for id in [0x184u16, 0x183, 0x703, 0x704] {
        sim.send(&CanFrame::standard(id, &[id as u8]).unwrap()).await.unwrap();
    }
    let a = next_frame(&mut rx).await;
    let b = next_frame(&mut rx).await;
    assert_eq!((a.frame.id(), b.frame.id()), (0x183, 0x703));
    assert_eq!(a.stamp, StampSource::Userspace);
    let sent = a.sender_mono_ns.unwrap();
    assert!(sent >= before && a.rx_mono_ns >= sent && a.rx_mono_ns - sent < 50_000_000);
    assert_eq!(a.lost_before, 0);
    // frames dropped by the filter are not losses: sequence gaps are counted before filtering
    assert_eq!(b.lost_before, 0);
    // driver → simulator
    let cmd = CanFrame::standard(0x603, &[0x40, 0x04, 0x60, 0, 0, 0, 0, 0]).unwrap();
    h.send(cmd).await.unwrap();
    let got = timeout(Duration::from_secs(2), sim.recv()).await.unwrap().unwrap();
    assert_eq!(got.wire.frame, cmd);
    h.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sync_sample_instant_is_the_send_time() {
    let dir = tempfile::tempdir().unwrap();
    let sim = DatagramEndpoint::join(dir.path(), "gimbal").await.unwrap();
    let sync = SyncConfig { period: Duration::from_millis(5), counter_overflow: Some(4) };
    let (h, mut rx) = start(dir.path(), vec![], Some(sync)).await;
    let mut samples = Vec::new();
    while samples.len() < 10 {
        if let CanEvent::SyncSent { counter, sample_mono_ns, .. } = next(&mut rx).await {
            samples.push((counter.unwrap(), sample_mono_ns));
        }
    }
    assert_eq!(samples.iter().map(|s| s.0).collect::<Vec<_>>(), vec![1, 2, 3, 4, 1, 2, 3, 4, 1, 2]);
    // the gimbal side sees the same frames, carrying the same instant as sender time
    let mut seen = 0;
    while seen < 10 {
        let r = timeout(Duration::from_secs(2), sim.recv()).await.unwrap().unwrap();
        if r.wire.frame.id() != 0x080 {
            continue;
        }
        assert!(
            samples.iter().any(|s| s.1 == r.wire.sender_mono_ns && r.wire.frame.data() == [s.0])
        );
        seen += 1;
    }
    // (Stopped only now: a receiver accepts frames from registered endpoints, and a stopped
    // driver's endpoint leaves the bus directory.)
    h.shutdown();
}

/// A bus model that confirms SYNCs (podsim's real-time bus when the host produces SYNC) answers
/// each SYNC with its wire time, here 100 µs after the send as if a frame already on the bus had
/// held it back: the driver's sample instant is that wire time, not its send time — also with
/// acceptance filters that pass no SYNC — and a third endpoint counts no lost frames for the
/// confirmations it never sees.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_confirming_bus_model_gives_the_sync_its_wire_time() {
    const HELD_NS: i64 = 100_000;
    let dir = tempfile::tempdir().unwrap();
    let model = std::sync::Arc::new(DatagramEndpoint::join(dir.path(), "model").await.unwrap());
    model.announce_sync_confirmations().unwrap();
    let other = DatagramEndpoint::join(dir.path(), "listener").await.unwrap();
    let sync = SyncConfig { period: Duration::from_millis(5), counter_overflow: None };
    let (h, mut rx) = start(dir.path(), CanFilter::for_nodes(&[3], &[]), Some(sync)).await;
    // The model confirms every SYNC and sends one encoder frame after each.
    let m = model.clone();
    let answering = tokio::spawn(async move {
        let mut sent = Vec::new();
        while sent.len() < 12 {
            let r = m.recv().await.unwrap();
            if r.wire.frame.id() == 0x080 {
                let wire = r.wire.sender_mono_ns + HELD_NS;
                // wait until that instant has passed (a stamp in the future is clamped)
                while monotonic_ns() < wire {
                    tokio::time::sleep(Duration::from_micros(50)).await;
                }
                m.confirm(&r.wire.frame, wire, r.from).await.unwrap();
                m.send(&CanFrame::standard(0x183, &[1, 0, 0, 0]).unwrap()).await.unwrap();
                sent.push((r.wire.sender_mono_ns, wire));
            }
        }
        sent
    });
    let mut samples = Vec::new();
    while samples.len() < 10 {
        if let CanEvent::SyncSent { sample_mono_ns, .. } = next(&mut rx).await {
            samples.push(sample_mono_ns);
        }
    }
    let sent = answering.await.unwrap();
    // The first SYNCs may go out before the driver has read the model's announcement (peer
    // rescan): those are stamped at their send. Every later one is its confirmed wire time.
    let confirmed: Vec<i64> =
        samples.iter().copied().filter(|t| sent.iter().any(|(_, w)| w == t)).collect();
    assert!(confirmed.len() >= 8, "{samples:?} against {sent:?}");
    assert!(
        samples.iter().all(|t| sent.iter().any(|(s, w)| t == s || t == w)),
        "every sample is a send or a confirmed wire time: {samples:?} {sent:?}"
    );
    // The listener saw the model's frames without a sequence gap.
    let mut frames = 0;
    while frames < 10 {
        let r = timeout(Duration::from_secs(2), other.recv()).await.unwrap().unwrap();
        if r.wire.frame.id() == 0x183 {
            assert_eq!(r.lost_before, 0, "confirmations are outside the numbering");
            assert!(!r.wire.confirm);
            frames += 1;
        }
    }
    h.shutdown();
}

/// The port endpoint `name` announced in the bus directory.
fn announced_port(dir: &std::path::Path, name: &str) -> u16 {
    let text = std::fs::read_to_string(dir.join(format!("{name}.ep"))).unwrap();
    text.split_whitespace().next().unwrap().parse().unwrap()
}

/// Announces a plain UDP socket on the bus, as an endpoint would (`<port> <pid>`).
fn register(dir: &std::path::Path, name: &str, s: &std::net::UdpSocket) {
    let port = s.local_addr().unwrap().port();
    std::fs::write(dir.join(format!("{name}.ep")), format!("{port} {}\n", std::process::id()))
        .unwrap();
}

/// A valid datagram carrying `frame`.
fn wire(frame: CanFrame, sequence: u32) -> [u8; WIRE_LEN] {
    use drivers::can::datagram::{WireFrame, encode};
    encode(&WireFrame { frame, sender_mono_ns: monotonic_ns(), sequence, confirm: false })
}

/// A local process that is no endpoint of the bus sends well-formed frames — an encoder PDO
/// moving the gimbal — from many source ports: none is delivered, each is counted, and the
/// receiver keeps no state for them (the per-sender map held 3.26 M addresses before).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_from_unregistered_ports_are_dropped_and_cost_no_state() {
    let dir = tempfile::tempdir().unwrap();
    let enc = DatagramEndpoint::join(dir.path(), "encoder").await.unwrap();
    let podd = DatagramEndpoint::join(dir.path(), "podd").await.unwrap();
    let port = announced_port(dir.path(), "podd");
    let spoof = CanFrame::standard(0x181, &[0x10, 0x27, 0, 0]).unwrap();
    // (fewer than fill the receiver's default socket buffer, ~256 small datagrams: the test
    // sends them all before it reads)
    const SOURCES: u32 = 100;
    for i in 0..SOURCES {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        s.send_to(&wire(spoof, i), ("127.0.0.1", port)).unwrap();
    }
    // The real encoder's frame comes after all of them (loopback UDP keeps order per socket
    // pair, and the receiver drains its queue in order): the first frame delivered is it.
    tokio::time::sleep(Duration::from_millis(50)).await;
    let real = CanFrame::standard(0x181, &[1, 0, 0, 0]).unwrap();
    enc.send(&real).await.unwrap();
    let got = timeout(Duration::from_secs(5), podd.recv()).await.unwrap().unwrap();
    assert_eq!(got.wire.frame, real);
    assert_eq!(podd.unregistered(), u64::from(SOURCES));
    assert_eq!(podd.tracked_senders(), 1, "state only for the registered encoder");
    // A process that announces itself in the directory (it may write it: mode 0770, the
    // bus's access control) is heard at once, without waiting for a periodic rescan.
    let late = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    register(dir.path(), "late", &late);
    // (Unknown sources re-read the directory at most every UNKNOWN_RESCAN_NS, 1 ms: the spoof
    // burst above was just drained, so wait that out — a peer joining during a flood is heard
    // within 1 ms.)
    tokio::time::sleep(Duration::from_millis(5)).await;
    late.send_to(&wire(real, 0), ("127.0.0.1", port)).unwrap();
    let got = timeout(Duration::from_secs(5), podd.recv()).await.unwrap().unwrap();
    assert_eq!(got.wire.frame, real);
    use std::os::unix::fs::PermissionsExt;
    let sub = dir.path().join("bus2");
    let _e = DatagramEndpoint::join(&sub, "x").await.unwrap();
    assert_eq!(std::fs::metadata(&sub).unwrap().permissions().mode() & 0o777, 0o770);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dead_endpoints_and_garbage_are_skipped() {
    let dir = tempfile::tempdir().unwrap();
    // a file left by a process that no longer exists (pid beyond pid_max)
    std::fs::write(dir.path().join("ghost.ep"), "9 4194305\n").unwrap();
    std::fs::write(dir.path().join("junk.ep"), "not a port\n").unwrap();
    let a = DatagramEndpoint::join(dir.path(), "a").await.unwrap();
    let b = DatagramEndpoint::join(dir.path(), "b").await.unwrap();
    let f = CanFrame::standard(0x123, &[1]).unwrap();
    a.send(&f).await.unwrap();
    assert_eq!(timeout(Duration::from_secs(2), b.recv()).await.unwrap().unwrap().wire.frame, f);
    // garbage from a registered endpoint's port is counted and dropped; the next good frame
    // still arrives
    let port = announced_port(dir.path(), "b");
    let raw = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    register(dir.path(), "raw", &raw);
    raw.send_to(&[0u8; WIRE_LEN], ("127.0.0.1", port)).unwrap();
    raw.send_to(b"hello", ("127.0.0.1", port)).unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    a.send(&f).await.unwrap();
    assert_eq!(timeout(Duration::from_secs(2), b.recv()).await.unwrap().unwrap().wire.frame, f);
    assert_eq!((b.rejected(), b.unregistered()), (2, 0));
    drop(b);
    assert!(!dir.path().join("b.ep").exists(), "endpoint removes its announcement");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sustained_10khz_without_loss() {
    let dir = tempfile::tempdir().unwrap();
    let (h, mut rx) = start(dir.path(), vec![], None).await;
    let path = dir.path().to_path_buf();
    const N: u32 = 10_000;
    let sender = tokio::spawn(async move {
        let sim = DatagramEndpoint::join(&path, "enc").await.unwrap();
        tokio::time::sleep(Duration::from_millis(60)).await;
        let t0 = monotonic_ns();
        for i in 0..N {
            let due = t0 + i64::from(i) * 100_000;
            let wait = due - monotonic_ns();
            if wait > 1_000_000 {
                tokio::time::sleep(Duration::from_nanos(wait as u64)).await;
            }
            sim.send(&CanFrame::standard(0x181, &i.to_le_bytes()).unwrap()).await.unwrap();
        }
        monotonic_ns() - t0
    });
    let mut expect = 0u32;
    let mut lost = 0u32;
    while expect < N {
        let r = next_frame(&mut rx).await;
        lost += r.lost_before;
        let v = u32::from_le_bytes(r.frame.data().try_into().unwrap());
        assert_eq!(v, expect, "frame lost or reordered");
        expect += 1;
    }
    let ns = sender.await.unwrap();
    eprintln!(
        "datagram bus: {N} frames at {:.0} frames/s, {lost} lost",
        f64::from(N) / (ns as f64 / 1e9)
    );
    assert_eq!(lost, 0);
    assert!(ns < 1_500_000_000, "10 000 frames took {ns} ns");
    h.shutdown();
}

//! SocketCAN tests on vcan interfaces. They need a kernel with CAN: natively on such a host
//! (as root, to create vcan), or inside the qemu rig, which `tests/socketcan_rig.rs` boots and
//! runs this very binary in. On a host without AF_CAN and outside the rig, each test notes that
//! it runs in the rig instead and returns; inside the rig (`PODD_RIG_GUEST=1`) a missing AF_CAN
//! is a failure.

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use drivers::can::{
    CanConfig, CanEvent, CanFilter, ControllerState, StampSource, SyncConfig, TransportConfig,
    af_can_available, spawn_can,
};
use drivers::clock::{SharedOffset, monotonic_ns};
use drivers::serial::DisconnectReason;
use protocols::can::CanFrame;
use socketcan::{EmbeddedFrame, Frame, Socket, SocketOptions};
use tokio::sync::mpsc;
use tokio::time::timeout;

fn can_here() -> bool {
    if af_can_available() {
        return true;
    }
    if std::env::var_os("PODD_RIG_GUEST").is_some() {
        panic!("AF_CAN missing inside the rig guest");
    }
    eprintln!(
        "no AF_CAN on this kernel: these tests run inside the qemu rig (tests/socketcan_rig.rs)"
    );
    false
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().expect("run ip");
    assert!(out.status.success(), "ip {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// Create (if needed) and bring up a vcan interface of this name.
fn vcan(name: &str) -> String {
    if !std::path::Path::new("/sys/class/net").join(name).exists() {
        ip(&["link", "add", "dev", name, "type", "vcan"]);
    }
    ip(&["link", "set", "up", name]);
    name.to_owned()
}

fn raw(iface: &str) -> socketcan::CanSocket {
    let s = socketcan::CanSocket::open(iface).expect("open raw socket");
    s.set_read_timeout(Duration::from_secs(2)).unwrap();
    s
}

fn kframe(f: &CanFrame) -> socketcan::CanFrame {
    drivers::can::socketcan_link::to_socketcan(f)
}

async fn next(rx: &mut mpsc::Receiver<CanEvent>) -> CanEvent {
    timeout(Duration::from_secs(5), rx.recv()).await.expect("event in time").expect("task alive")
}

async fn start(
    iface: &str,
    filters: Vec<CanFilter>,
    sync: Option<SyncConfig>,
) -> (drivers::can::CanHandle, mpsc::Receiver<CanEvent>) {
    let mut cfg = CanConfig::new(TransportConfig::SocketCan { interface: iface.into() });
    cfg.filters = filters;
    cfg.sync = sync;
    let (tx, mut rx) = mpsc::channel(4096);
    let h = spawn_can(cfg, SharedOffset::default(), tx);
    match next(&mut rx).await {
        CanEvent::Up { name } => assert_eq!(name, iface),
        e => panic!("expected Up, got {e:?}"),
    }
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
async fn frames_both_ways_with_kernel_stamps() {
    if !can_here() {
        return;
    }
    let iface = vcan("vcan0");
    let (h, mut rx) = start(&iface, vec![], None).await;
    let peer = raw(&iface);
    let f = CanFrame::standard(0x185, &[1, 2, 3, 4]).unwrap();
    peer.write_frame(&kframe(&f)).unwrap();
    let r = next_frame(&mut rx).await;
    assert_eq!(r.frame, f);
    assert_eq!(r.stamp, StampSource::Kernel);
    let ext = CanFrame::new(0x18FF_1234, true, &[9; 8]).unwrap();
    h.send(ext).await.unwrap();
    let got = tokio::task::spawn_blocking(move || peer.read_frame().unwrap()).await.unwrap();
    assert_eq!(got.id_word(), 0x18FF_1234 | libc::CAN_EFF_FLAG);
    assert_eq!(got.data(), &[9; 8]);
    h.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kernel_timestamps_are_monotonic_and_within_1ms_of_send() {
    if !can_here() {
        return;
    }
    let iface = vcan("vcants");
    let (h, mut rx) = start(&iface, vec![], None).await;
    let peer = raw(&iface);
    let mut prev = i64::MIN;
    let mut worst = 0i64;
    for i in 0..200u16 {
        let before = monotonic_ns();
        peer.write_frame(&kframe(&CanFrame::standard(0x100 + (i % 0x100), &[i as u8]).unwrap()))
            .unwrap();
        let after = monotonic_ns();
        let r = next_frame(&mut rx).await;
        assert_eq!(r.stamp, StampSource::Kernel);
        assert!(r.rx_mono_ns > prev, "stamps increase");
        prev = r.rx_mono_ns;
        // vcan delivers inside write(): the stamp lies in [before, after] up to the offset error
        let off = (r.rx_mono_ns - before).min(0).abs().max((r.rx_mono_ns - after).max(0));
        worst = worst.max(off);
        assert!(
            r.rx_mono_ns >= before - 1_000_000 && r.rx_mono_ns <= after + 1_000_000,
            "stamp {} outside [{before}, {after}] ± 1 ms",
            r.rx_mono_ns
        );
    }
    eprintln!("kernel stamp outside the send bracket by at most {} ns", worst);
    h.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn node_filters_in_kernel() {
    if !can_here() {
        return;
    }
    let iface = vcan("vcanflt");
    let (h, mut rx) = start(&iface, CanFilter::for_nodes(&[5], &[0x080]), None).await;
    let peer = raw(&iface);
    for id in [0x186u16, 0x185, 0x706, 0x705, 0x080, 0x7FF, 0x585] {
        peer.write_frame(&kframe(&CanFrame::standard(id, &[0]).unwrap())).unwrap();
    }
    peer.write_frame(&kframe(&CanFrame::new(0x185, true, &[]).unwrap())).unwrap();
    let mut got = Vec::new();
    for _ in 0..4 {
        got.push(next_frame(&mut rx).await.frame.id());
    }
    assert_eq!(got, vec![0x185, 0x705, 0x080, 0x585]);
    assert!(timeout(Duration::from_millis(300), rx.recv()).await.is_err(), "nothing else passes");
    h.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn interface_down_up_recovers_without_restart() {
    if !can_here() {
        return;
    }
    let iface = vcan("vcanud");
    let (h, mut rx) = start(&iface, vec![], None).await;
    ip(&["link", "set", "down", &iface]);
    match next(&mut rx).await {
        CanEvent::Down { reason: DisconnectReason::InterfaceDown { interface }, .. } => {
            assert_eq!(interface, iface)
        }
        e => panic!("expected Down, got {e:?}"),
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    ip(&["link", "set", "up", &iface]);
    match next(&mut rx).await {
        CanEvent::Recovered { outage_ns, outages } => {
            assert_eq!(outages, 1);
            assert!((300_000_000..3_000_000_000).contains(&outage_ns), "outage {outage_ns}");
            eprintln!("recovered after {:.1} ms", outage_ns as f64 / 1e6);
        }
        e => panic!("expected Recovered, got {e:?}"),
    }
    let peer = raw(&iface);
    let f = CanFrame::standard(0x281, &[7]).unwrap();
    peer.write_frame(&kframe(&f)).unwrap();
    assert_eq!(next_frame(&mut rx).await.frame, f);
    h.shutdown();
}

/// A USB CAN adapter unplugged and plugged back: the interface disappears and comes back.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn interface_removed_and_recreated_recovers() {
    if !can_here() {
        return;
    }
    let iface = vcan("vcanusb");
    let (h, mut rx) = start(&iface, vec![], None).await;
    ip(&["link", "del", "dev", &iface]);
    assert!(matches!(next(&mut rx).await, CanEvent::Down { .. }));
    tokio::time::sleep(Duration::from_millis(200)).await;
    vcan(&iface);
    match next(&mut rx).await {
        CanEvent::Recovered { outage_ns, .. } => {
            assert!(outage_ns >= 200_000_000, "outage {outage_ns}")
        }
        e => panic!("expected Recovered, got {e:?}"),
    }
    let peer = raw(&iface);
    let f = CanFrame::standard(0x381, &[3, 1]).unwrap();
    peer.write_frame(&kframe(&f)).unwrap();
    assert_eq!(next_frame(&mut rx).await.frame, f);
    h.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn injected_error_frames_become_bus_error_events() {
    if !can_here() {
        return;
    }
    // vcan has no controller, so no real bus errors: a raw socket sends frames with
    // CAN_ERR_FLAG set, which the kernel routes to sockets' error filters like a controller's.
    let iface = vcan("vcanerr");
    let (h, mut rx) = start(&iface, CanFilter::for_nodes(&[1], &[]), None).await;
    let peer = raw(&iface);
    let cases: [(u32, [u8; 8], Option<ControllerState>); 4] = [
        (0x004 | 0x200, [0, 0x20, 0, 0, 0, 0, 136, 0], Some(ControllerState::Passive)),
        (0x040, [0; 8], Some(ControllerState::BusOff)),
        (0x100, [0; 8], Some(ControllerState::Active)),
        (0x004, [0, 0x08, 0, 0, 0, 0, 0, 0], Some(ControllerState::Warning)),
    ];
    for (class, data, _) in &cases {
        let f = socketcan::CanErrorFrame::new_error(*class, data).unwrap();
        peer.write_frame(&socketcan::CanFrame::Error(f))
            .expect("kernel accepts an error frame from a raw socket");
    }
    for (class, _, state) in &cases {
        match next(&mut rx).await {
            CanEvent::BusError { info, .. } => {
                assert_eq!(info.class_bits, *class);
                assert_eq!(info.state, *state);
                if *class & 0x200 != 0 {
                    assert_eq!(info.tx_errors, Some(136));
                }
            }
            e => panic!("expected BusError, got {e:?}"),
        }
    }
    h.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sync_is_sent_periodically_with_its_kernel_stamp() {
    if !can_here() {
        return;
    }
    let iface = vcan("vcansync");
    let listener = raw(&iface);
    listener.set_recv_timestamp(true).unwrap();
    let sync = SyncConfig { period: Duration::from_millis(10), counter_overflow: Some(240) };
    let (h, mut rx) = start(&iface, vec![], Some(sync)).await;
    let mut samples = Vec::new();
    while samples.len() < 30 {
        if let CanEvent::SyncSent { counter, sample_mono_ns, stamp } = next(&mut rx).await {
            assert_eq!(stamp, StampSource::Kernel);
            assert!(sample_mono_ns <= monotonic_ns());
            samples.push((counter.unwrap(), sample_mono_ns));
        }
    }
    h.shutdown();
    let counters: Vec<u8> = samples.iter().map(|s| s.0).collect();
    assert_eq!(counters, (1..=30).collect::<Vec<u8>>());
    // the period is the host's scheduling (an emulated guest on a loaded host misses ticks now
    // and then), so judge the median interval
    let mut gaps: Vec<i64> = samples.windows(2).map(|w| w[1].1 - w[0].1).collect();
    gaps.sort_unstable();
    let median_ms = gaps[gaps.len() / 2] as f64 / 1e6;
    eprintln!("SYNC median period {median_ms:.3} ms");
    // Natively the period must be right; under TCG on a loaded host the guest's timers fire
    // late (seen: 11.9 ms medians), which says nothing about the driver, so only gross errors fail.
    let allowed = if std::env::var_os("PODD_RIG_GUEST").is_some() { 8.5..20.0 } else { 8.5..11.5 };
    assert!(allowed.contains(&median_ms), "median SYNC period {median_ms} ms");
    // Another socket on the bus sees the same frames with the same kernel stamp.
    let offset = SharedOffset::default();
    let mut matched = 0;
    for _ in 0..30 {
        let (f, ts) = listener.read_frame_with_timestamp().unwrap();
        assert_eq!(f.raw_id(), 0x080);
        let c = f.data()[0];
        let rt = ts.duration_since(std::time::SystemTime::UNIX_EPOCH).unwrap().as_nanos() as i64;
        let (mono, _) = offset.to_monotonic_ns(rt);
        if let Some(&(_, s)) = samples.iter().find(|s| s.0 == c) {
            assert!((mono - s).abs() < 100_000, "listener stamp {mono} vs sample {s}");
            matched += 1;
        }
    }
    assert_eq!(matched, 30);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sustained_10khz_without_loss() {
    if !can_here() {
        return;
    }
    let iface = vcan("vcanrate");
    let (h, mut rx) = start(&iface, vec![], None).await;
    const N: u32 = 10_000;
    let tx_iface = iface.clone();
    let sender = std::thread::spawn(move || {
        let s = raw(&tx_iface);
        let t0 = monotonic_ns();
        for i in 0..N {
            let due = t0 + i64::from(i) * 100_000; // 10 kHz
            while monotonic_ns() < due {
                std::thread::sleep(Duration::from_micros(50));
            }
            let f = kframe(&CanFrame::standard(0x181, &i.to_le_bytes()).unwrap());
            loop {
                match s.write_frame(&f) {
                    Ok(()) => break,
                    Err(e) if e.raw_os_error() == Some(libc::ENOBUFS) => {
                        std::thread::sleep(Duration::from_micros(20))
                    }
                    Err(e) => panic!("send: {e}"),
                }
            }
        }
        monotonic_ns() - t0
    });
    let mut next_expected = 0u32;
    let mut first = None;
    let mut last = 0;
    while next_expected < N {
        let r = next_frame(&mut rx).await;
        let v = u32::from_le_bytes(r.frame.data().try_into().unwrap());
        assert_eq!(v, next_expected, "frame lost or reordered");
        first.get_or_insert(r.rx_mono_ns);
        last = r.rx_mono_ns;
        next_expected += 1;
    }
    let send_ns = sender.join().unwrap();
    let rx_rate = f64::from(N - 1) / ((last - first.unwrap()) as f64 / 1e9);
    let tx_rate = f64::from(N) / (send_ns as f64 / 1e9);
    eprintln!(
        "10 kHz test: {N} frames, none lost; sender achieved {tx_rate:.0} frames/s, receive stamps span {rx_rate:.0} frames/s"
    );
    if std::env::var_os("PODD_RIG_GUEST").is_none() {
        assert!(tx_rate > 9_000.0, "sender rate {tx_rate} frames/s");
    }
    h.shutdown();
}

/// Step CLOCK_REALTIME by +5 s while frames flow: the step is detected (a `ClockStep` event) and
/// kernel stamps taken after it still land on the monotonic clock next to the send. Only in the
/// rig guest: it sets the clock, which must never happen on a developer's or CI host.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_step_is_detected_and_stamps_stay_on_monotonic() {
    if !can_here() {
        return;
    }
    if std::env::var_os("PODD_RIG_GUEST").is_none() {
        eprintln!("not in the rig guest: not stepping this host's clock");
        return;
    }
    let iface = vcan("vcanstep");
    let (h, mut rx) = start(&iface, vec![], None).await;
    let peer = raw(&iface);
    let send = |peer: &socketcan::CanSocket, id: u16| {
        let before = monotonic_ns();
        peer.write_frame(&kframe(&CanFrame::standard(id, &[]).unwrap())).unwrap();
        (before, monotonic_ns())
    };
    let (b0, a0) = send(&peer, 0x101);
    let r = next_frame(&mut rx).await;
    assert!(r.rx_mono_ns >= b0 - 1_000_000 && r.rx_mono_ns <= a0 + 1_000_000);
    let step_ns: i64 = 5_000_000_000;
    let set_realtime = |delta: i64| {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: valid timespec pointers.
        unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
        let t = ts.tv_sec * 1_000_000_000 + ts.tv_nsec + delta;
        let ts = libc::timespec { tv_sec: t / 1_000_000_000, tv_nsec: t % 1_000_000_000 };
        assert_eq!(unsafe { libc::clock_settime(libc::CLOCK_REALTIME, &ts) }, 0, "clock_settime");
    };
    set_realtime(step_ns);
    tokio::time::sleep(Duration::from_millis(50)).await;
    let (b1, a1) = send(&peer, 0x102);
    let mut saw_step = None;
    let r = loop {
        match next(&mut rx).await {
            CanEvent::ClockStep(s) => saw_step = Some(s),
            CanEvent::Frame(r) => break r,
            e => panic!("unexpected {e:?}"),
        }
    };
    set_realtime(-step_ns);
    let step = saw_step.expect("ClockStep reported before the first frame after the step");
    assert!((step.step_ns() - step_ns).abs() < 10_000_000, "step {} ns", step.step_ns());
    assert!(
        r.rx_mono_ns >= b1 - 1_000_000 && r.rx_mono_ns <= a1 + 1_000_000,
        "after the step: stamp {} vs send [{b1}, {a1}]",
        r.rx_mono_ns
    );
    h.shutdown();
}

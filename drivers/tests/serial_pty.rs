//! Serial driver against real ptys: unplug/replug through a stable symlink, start-of-frame
//! estimates from paced writes, and no busy loop while unplugged.

#![allow(clippy::unwrap_used)]

#[path = "util/pty.rs"]
mod pty_util;

use std::io::Write;
use std::time::Duration;

use drivers::clock::monotonic_ns;
use drivers::serial::{Framing, LineTiming, Parity, SerialConfig, SerialEvent, spawn_serial};
use pty_util::{PtyMaster, repoint, thread_cpu_ns};
use tokio::sync::mpsc;
use tokio::time::timeout;

async fn next_event(rx: &mut mpsc::Receiver<SerialEvent>, within: Duration) -> SerialEvent {
    timeout(within, rx.recv()).await.expect("event in time").expect("task alive")
}

/// Collect `n` data bytes, skipping non-data events; returns bytes and the last chunk's stamp.
async fn read_bytes(rx: &mut mpsc::Receiver<SerialEvent>, n: usize) -> Vec<u8> {
    let mut got = Vec::new();
    while got.len() < n {
        if let SerialEvent::Data(c) = next_event(rx, Duration::from_secs(2)).await {
            got.extend_from_slice(&c.bytes);
        }
    }
    got
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unplug_replug_through_symlink_resumes_and_reports_outage() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("pos");
    let mut a = PtyMaster::open();
    repoint(&link, &a.slave);

    let mut cfg = SerialConfig::new(&link, 115_200);
    cfg.init_commands = vec![b"LOG INSPVASB ONTIME 0.01\r\n".to_vec()];
    let (tx, mut rx) = mpsc::channel(256);
    let handle = spawn_serial(cfg, tx);

    match next_event(&mut rx, Duration::from_secs(2)).await {
        SerialEvent::Connected { device } => assert_eq!(device, a.slave),
        e => panic!("expected Connected, got {e:?}"),
    }
    // the start-up command reaches the device (the master side)
    assert!(matches!(
        next_event(&mut rx, Duration::from_secs(2)).await,
        SerialEvent::CommandWritten { len: 26, .. }
    ));
    let mut cmd = [0u8; 26];
    std::io::Read::read_exact(&mut a.master, &mut cmd).unwrap();
    assert_eq!(&cmd, b"LOG INSPVASB ONTIME 0.01\r\n");

    a.master.write_all(b"hello").unwrap();
    assert_eq!(read_bytes(&mut rx, 5).await, b"hello");

    // the emulator's next pty exists already (so it gets a different /dev/pts number)
    let mut b = PtyMaster::open();
    assert_ne!(b.slave, a.slave);
    // unplug: the device disappears
    let unplug_ns = monotonic_ns();
    drop(a);
    let disconnected_at = loop {
        match next_event(&mut rx, Duration::from_secs(2)).await {
            SerialEvent::Disconnected { reason, at_mono_ns } => {
                eprintln!("disconnect reason: {reason}");
                break at_mono_ns;
            }
            SerialEvent::Data(_) => {}
            e => panic!("expected Disconnected, got {e:?}"),
        }
    };
    assert!(disconnected_at - unplug_ns < 1_000_000_000, "unplug noticed within 1 s");

    // the emulator comes back on a new pty, the stable link re-pointed
    tokio::time::sleep(Duration::from_millis(300)).await;
    repoint(&link, &b.slave);
    let replug_ns = monotonic_ns();
    match next_event(&mut rx, Duration::from_secs(2)).await {
        SerialEvent::Reconnected { device, outage_ns, outages } => {
            let resumed_ns = monotonic_ns();
            assert_eq!(device, b.slave, "symlink re-resolved on reopen");
            assert_eq!(outages, 1);
            assert!(resumed_ns - replug_ns < 2_000_000_000, "resumed within 2 s");
            // the outage spans at least the 300 ms the device was gone, and no more than it took
            let max = resumed_ns - disconnected_at;
            assert!(outage_ns >= 300_000_000 && outage_ns <= max, "outage {outage_ns} ns");
            eprintln!(
                "outage reported {:.1} ms, resumed {:.1} ms after re-point",
                outage_ns as f64 / 1e6,
                (resumed_ns - replug_ns) as f64 / 1e6
            );
        }
        e => panic!("expected Reconnected, got {e:?}"),
    }
    // start-up command is repeated on the new connection, then data flows again
    assert!(matches!(
        next_event(&mut rx, Duration::from_secs(2)).await,
        SerialEvent::CommandWritten { len: 26, .. }
    ));
    let mut cmd = [0u8; 26];
    std::io::Read::read_exact(&mut b.master, &mut cmd).unwrap();
    assert_eq!(&cmd, b"LOG INSPVASB ONTIME 0.01\r\n");
    b.master.write_all(b"world").unwrap();
    assert_eq!(read_bytes(&mut rx, 5).await, b"world");

    // the write path for user commands
    handle.write(b"UNLOGALL\r\n".to_vec()).await.unwrap();
    assert!(matches!(
        next_event(&mut rx, Duration::from_secs(2)).await,
        SerialEvent::CommandWritten { len: 10, .. }
    ));
    let mut cmd = [0u8; 10];
    std::io::Read::read_exact(&mut b.master, &mut cmd).unwrap();
    assert_eq!(&cmd, b"UNLOGALL\r\n");
    handle.shutdown();
}

#[tokio::test]
async fn no_busy_loop_while_unplugged() {
    // #[tokio::test] runs a current-thread runtime on this thread, so this thread's CPU time is
    // the driver task's CPU time (plus this test's own waiting).
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("gnss");
    let a = PtyMaster::open();
    repoint(&link, &a.slave);
    let (tx, mut rx) = mpsc::channel(64);
    let handle = spawn_serial(SerialConfig::new(&link, 9_600), tx);
    assert!(matches!(
        next_event(&mut rx, Duration::from_secs(2)).await,
        SerialEvent::Connected { .. }
    ));
    drop(a);
    assert!(matches!(
        next_event(&mut rx, Duration::from_secs(2)).await,
        SerialEvent::Disconnected { .. }
    ));
    std::fs::remove_file(&link).unwrap(); // the device node is gone altogether

    let wall0 = monotonic_ns();
    let cpu0 = thread_cpu_ns();
    // stay unplugged for 1.5 s; nothing must arrive
    let r = timeout(Duration::from_millis(1500), rx.recv()).await;
    assert!(r.is_err(), "no events while unplugged, got {r:?}");
    let cpu = thread_cpu_ns() - cpu0;
    let wall = monotonic_ns() - wall0;
    eprintln!("CPU while unplugged: {:.2} ms over {:.0} ms", cpu as f64 / 1e6, wall as f64 / 1e6);
    // A spinning reopen loop would burn the whole 1.5 s; back-off keeps it to a few opens.
    assert!(cpu < 30_000_000, "CPU {cpu} ns during a {wall} ns outage");
    handle.shutdown();
}

/// Writes frames byte by byte, paced at the line's byte time, recording when each byte went out;
/// the driver's start-of-frame estimate must match the first byte's start, independent of the
/// frame length.
#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn start_of_frame_estimates_follow_configured_baud() {
    const BAUD: u32 = 4_800;
    let framing = Framing { data_bits: 8, parity: Parity::Even, stop_bits: 1 }; // 11 bits
    let byte_ns = 2_291_667; // 11 bits / 4800 baud, by hand
    let timing = LineTiming::new(BAUD, framing);
    assert_eq!(timing.duration_ns(1), byte_ns);

    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("slow");
    let m = PtyMaster::open();
    repoint(&link, &m.slave);
    let mut cfg = SerialConfig::new(&link, BAUD);
    cfg.framing = framing;
    let (tx, mut rx) = mpsc::channel(1024);
    let handle = spawn_serial(cfg.clone(), tx);
    assert!(matches!(
        next_event(&mut rx, Duration::from_secs(2)).await,
        SerialEvent::Connected { .. }
    ));

    const REPEATS: usize = 10;
    let lens = [4usize, 16, 48, 96];
    let frames: Vec<usize> = lens.iter().flat_map(|&l| std::iter::repeat_n(l, REPEATS)).collect();
    let total: usize = frames.iter().sum();
    let mut master = m.master;
    // writer thread: for each frame, byte k is written when its stop bit would end,
    // start + (k+1)·byte time; it reports the true start (first start bit) and how late the last
    // byte went out (a slip mid-frame is caught up and does not move the last byte).
    let to_write = frames.clone();
    let writer = std::thread::spawn(move || {
        let mut truths = Vec::new();
        for &len in &to_write {
            std::thread::sleep(Duration::from_millis(30));
            let start = monotonic_ns();
            let mut last_late = 0i64;
            for k in 0..len {
                let due = start + (k as i64 + 1) * byte_ns;
                while monotonic_ns() < due - 200_000 {
                    std::thread::sleep(Duration::from_micros(100));
                }
                while monotonic_ns() < due {
                    std::hint::spin_loop();
                }
                master.write_all(&[k as u8]).unwrap();
                last_late = monotonic_ns() - due;
            }
            truths.push((start, last_late));
        }
        (truths, master)
    });

    // per received byte: its estimated end time under the right and a wrong framing
    let wrong = LineTiming::new(BAUD, Framing::EIGHT_N_ONE); // ignores the parity bit
    let mut ends = Vec::with_capacity(total);
    while ends.len() < total {
        if let SerialEvent::Data(c) = next_event(&mut rx, Duration::from_secs(5)).await {
            for i in 0..c.bytes.len() {
                ends.push((
                    timing.byte_end_ns(c.rx_mono_ns, c.bytes.len(), i),
                    wrong.byte_end_ns(c.rx_mono_ns, c.bytes.len(), i),
                ));
            }
        }
    }
    let (truths, _master) = writer.join().unwrap();
    let mut last = 0usize;
    let mut good_per_len: std::collections::BTreeMap<usize, Vec<(i64, i64)>> = Default::default();
    for (i, &len) in frames.iter().enumerate() {
        last += len;
        let (start, late) = truths[i];
        let (end, wend) = ends[last - 1];
        let err = timing.frame_start_ns(end, len) - start;
        let werr = wrong.frame_start_ns(wend, len) - start;
        eprintln!(
            "len {len:3}: start error {:+.3} ms (8N1 assumption {:+.3} ms), last byte written {:.3} ms late",
            err as f64 / 1e6,
            werr as f64 / 1e6,
            late as f64 / 1e6
        );
        if late > 500_000 {
            // the writer was preempted at the frame's end: its last byte is not where the line
            // rate puts it, so this frame says nothing about the estimate
            continue;
        }
        good_per_len.entry(len).or_default().push((err, werr));
        // Delivery latency can only make the estimate late; early means the byte time is wrong.
        assert!(err > -500_000, "len {len}: estimate {err} ns before the true start");
    }
    // Delivery latency (the reader's wake-up) only ever adds to the error, and on a loaded host
    // it is the scheduler's, several ms for a whole run of frames (a median of 2.8 ms for the
    // 4-byte frames under `stress-ng --cpu 2`). So compare the earliest of each length's
    // repeats, the one delivered promptly: the error must not depend on the frame length (it
    // would grow by one byte time per byte if the configured framing were not applied) and
    // must be small.
    let mut med = Vec::new();
    for len in lens {
        let v = good_per_len.get(&len).unwrap_or_else(|| panic!("no well-paced {len}-byte frame"));
        let m = v.iter().map(|x| x.0).min().unwrap();
        let wm = v.iter().map(|x| x.1).min().unwrap();
        eprintln!(
            "len {len:3}: earliest start error {:+.3} ms (8N1: {:+.3} ms)",
            m as f64 / 1e6,
            wm as f64 / 1e6
        );
        assert!((-500_000..2_000_000).contains(&m), "len {len}: earliest start error {m} ns");
        med.push((m, wm));
    }
    let growth = med[3].0 - med[0].0;
    assert!(growth.abs() < 1_500_000, "start error grows with length by {growth} ns");
    // the test can tell: ignoring the parity bit puts 96-byte frames ~19 ms later than 4-byte ones
    let wrong_growth = med[3].1 - med[0].1;
    assert!(wrong_growth > 15_000_000, "8N1 assumption growth {wrong_growth} ns");
    handle.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn device_absent_at_start_is_opened_when_it_appears() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("late");
    let (tx, mut rx) = mpsc::channel(64);
    let handle = spawn_serial(SerialConfig::new(&link, 115_200), tx);
    // nothing there: no events, the task keeps retrying quietly
    assert!(timeout(Duration::from_millis(400), rx.recv()).await.is_err());
    let mut m = PtyMaster::open();
    repoint(&link, &m.slave);
    let t0 = monotonic_ns();
    match next_event(&mut rx, Duration::from_secs(2)).await {
        // the first successful open is a connect, not a reconnect after an outage
        SerialEvent::Connected { device } => assert_eq!(device, m.slave),
        e => panic!("expected Connected, got {e:?}"),
    }
    assert!(monotonic_ns() - t0 < 1_000_000_000);
    m.master.write_all(b"$GPZDA").unwrap();
    assert_eq!(read_bytes(&mut rx, 6).await, b"$GPZDA");
    handle.shutdown();
}

/// Bytes the device sent before the port was opened (a pty queues them; a real UART's tty
/// drops input while closed) are discarded at open: read in one burst their arrival time is
/// unknown, and stamped at the read they would look seconds late to the clock models.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bytes_queued_before_open_are_discarded() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("pos");
    let mut a = PtyMaster::open();
    repoint(&link, &a.slave);
    a.master.write_all(&[b's'; 3000]).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let (tx, mut rx) = mpsc::channel(256);
    let handle = spawn_serial(SerialConfig::new(&link, 115_200), tx);
    match next_event(&mut rx, Duration::from_secs(2)).await {
        SerialEvent::Connected { device } => assert_eq!(device, a.slave),
        e => panic!("expected Connected, got {e:?}"),
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    a.master.write_all(b"fresh").unwrap();
    assert_eq!(read_bytes(&mut rx, 5).await, b"fresh");
    handle.shutdown();
}

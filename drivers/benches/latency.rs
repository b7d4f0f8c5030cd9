//! Byte-arrival → frame-delivered latency and CPU cost of the serial (pty) and datagram-CAN
//! paths, through the real driver tasks.
//!
//! Criterion measures the mean round of "write one frame → consumer holds the event". Besides,
//! the bench prints p50/p99 of that latency over 2 000 frames and the driver's CPU time per
//! 10 000 frames (the thread running the tokio runtime: driver task + consumer; the writer runs
//! on another thread and is not counted).

#![allow(clippy::unwrap_used)]

#[path = "../tests/util/pty.rs"]
mod pty_util;

use std::io::Write;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use drivers::can::datagram::DatagramEndpoint;
use drivers::can::{CanConfig, CanEvent, TransportConfig, spawn_can};
use drivers::clock::{SharedOffset, monotonic_ns};
use drivers::serial::{SerialConfig, SerialEvent, spawn_serial};
use protocols::can::CanFrame;
use pty_util::{PtyMaster, repoint, thread_cpu_ns};
use tokio::runtime::Runtime;
use tokio::sync::mpsc;

const FRAME: usize = 64;

fn runtime() -> Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap()
}

struct SerialRig {
    _dir: tempfile::TempDir,
    master: std::fs::File,
    rx: mpsc::Receiver<SerialEvent>,
}

fn serial_rig(rt: &Runtime) -> SerialRig {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("pos");
    let m = PtyMaster::open();
    repoint(&link, &m.slave);
    let (tx, mut rx) = mpsc::channel(1 << 16);
    rt.block_on(async {
        let h = spawn_serial(SerialConfig::new(&link, 460_800), tx);
        std::mem::forget(h);
        assert!(matches!(rx.recv().await, Some(SerialEvent::Connected { .. })));
    });
    SerialRig { _dir: dir, master: m.master, rx }
}

/// Write one frame and wait for its last byte; returns write-start → delivered, ns.
async fn serial_round(rig: &mut SerialRig, frame: &[u8]) -> i64 {
    let t0 = monotonic_ns();
    rig.master.write_all(frame).unwrap();
    let mut got = 0;
    while got < frame.len() {
        if let Some(SerialEvent::Data(c)) = rig.rx.recv().await {
            got += c.bytes.len();
        }
    }
    monotonic_ns() - t0
}

struct CanRig {
    _dir: tempfile::TempDir,
    sim: DatagramEndpoint,
    rx: mpsc::Receiver<CanEvent>,
}

fn can_rig(rt: &Runtime) -> CanRig {
    let dir = tempfile::tempdir().unwrap();
    let (tx, mut rx) = mpsc::channel(1 << 16);
    let sim = rt.block_on(async {
        let cfg = CanConfig::new(TransportConfig::Datagram {
            bus_dir: dir.path().into(),
            name: "podd".into(),
        });
        std::mem::forget(spawn_can(cfg, SharedOffset::default(), tx));
        assert!(matches!(rx.recv().await, Some(CanEvent::Up { .. })));
        let sim = DatagramEndpoint::join(dir.path(), "sim").await.unwrap();
        tokio::time::sleep(Duration::from_millis(60)).await;
        sim
    });
    CanRig { _dir: dir, sim, rx }
}

/// Send one frame and wait for its event; returns sender stamp → delivered, ns.
async fn can_round(rig: &mut CanRig, f: &CanFrame) -> i64 {
    let sent = rig.sim.send(f).await.unwrap();
    loop {
        if let Some(CanEvent::Frame(_)) = rig.rx.recv().await {
            return monotonic_ns() - sent;
        }
    }
}

fn pct(v: &mut [i64], p: f64) -> f64 {
    v.sort_unstable();
    v[((v.len() - 1) as f64 * p).round() as usize] as f64 / 1e3
}

fn report_percentiles() {
    let rt = runtime();
    let frame = [0x5Au8; FRAME];
    let mut rig = serial_rig(&rt);
    let mut lat: Vec<i64> = rt.block_on(async {
        let mut v = Vec::new();
        for _ in 0..2000 {
            v.push(serial_round(&mut rig, &frame).await);
        }
        v
    });
    println!(
        "serial/pty {FRAME}-byte frame: write → delivered p50 {:.1} µs, p99 {:.1} µs",
        pct(&mut lat, 0.5),
        pct(&mut lat, 0.99)
    );
    let mut crig = can_rig(&rt);
    let f = CanFrame::standard(0x181, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
    let mut lat: Vec<i64> = rt.block_on(async {
        let mut v = Vec::new();
        for _ in 0..2000 {
            v.push(can_round(&mut crig, &f).await);
        }
        v
    });
    println!(
        "datagram CAN frame: send → delivered p50 {:.1} µs, p99 {:.1} µs",
        pct(&mut lat, 0.5),
        pct(&mut lat, 0.99)
    );
}

fn report_cpu() {
    const N: usize = 10_000;
    // serial: writer thread paces 64-byte frames at 2 kHz (128 kB/s, a fast POS link)
    let rt = runtime();
    let rig = serial_rig(&rt);
    let SerialRig { _dir, master, mut rx } = rig;
    let mut master = master;
    let writer = std::thread::spawn(move || {
        let t0 = monotonic_ns();
        for i in 0..N {
            let due = t0 + i as i64 * 500_000;
            while monotonic_ns() < due {
                std::thread::sleep(Duration::from_micros(100));
            }
            master.write_all(&[0xA5; FRAME]).unwrap();
        }
        master
    });
    let cpu0 = thread_cpu_ns();
    let w0 = monotonic_ns();
    rt.block_on(async {
        let mut got = 0;
        while got < N * FRAME {
            if let Some(SerialEvent::Data(c)) = rx.recv().await {
                got += c.bytes.len();
            }
        }
    });
    let cpu = thread_cpu_ns() - cpu0;
    let wall = monotonic_ns() - w0;
    let _m = writer.join().unwrap();
    println!(
        "serial/pty: CPU {:.1} ms per 10 000 {FRAME}-byte frames ({:.2} % of one core at 2 kHz)",
        cpu as f64 / 1e6,
        100.0 * cpu as f64 / wall as f64
    );

    // datagram CAN: sender thread with its own runtime at 10 kHz
    let rt = runtime();
    let CanRig { _dir, sim, mut rx } = can_rig(&rt);
    let sender = std::thread::spawn(move || {
        let srt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        srt.block_on(async {
            let t0 = monotonic_ns();
            for i in 0..N {
                let due = t0 + i as i64 * 100_000;
                while monotonic_ns() < due {
                    std::thread::sleep(Duration::from_micros(20));
                }
                sim.send(&CanFrame::standard(0x181, &(i as u32).to_le_bytes()).unwrap())
                    .await
                    .unwrap();
            }
        });
    });
    let cpu0 = thread_cpu_ns();
    let w0 = monotonic_ns();
    rt.block_on(async {
        let mut got = 0;
        while got < N {
            if let Some(CanEvent::Frame(_)) = rx.recv().await {
                got += 1;
            }
        }
    });
    let cpu = thread_cpu_ns() - cpu0;
    let wall = monotonic_ns() - w0;
    sender.join().unwrap();
    println!(
        "datagram CAN: CPU {:.1} ms per 10 000 frames ({:.2} % of one core at 10 kHz)",
        cpu as f64 / 1e6,
        100.0 * cpu as f64 / wall as f64
    );
}

fn benches(c: &mut Criterion) {
    report_percentiles();
    report_cpu();
    let rt = runtime();
    let frame = [0x5Au8; FRAME];
    let mut rig = serial_rig(&rt);
    c.bench_function("serial_pty_64B_write_to_delivered", |b| {
        b.iter_custom(|iters| {
            let mut total = 0i64;
            rt.block_on(async {
                for _ in 0..iters {
                    total += serial_round(&mut rig, &frame).await;
                }
            });
            Duration::from_nanos(total as u64)
        })
    });
    let mut crig = can_rig(&rt);
    let f = CanFrame::standard(0x181, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
    c.bench_function("datagram_can_send_to_delivered", |b| {
        b.iter_custom(|iters| {
            let mut total = 0i64;
            rt.block_on(async {
                for _ in 0..iters {
                    total += can_round(&mut crig, &f).await;
                }
            });
            Duration::from_nanos(total as u64)
        })
    });
}

criterion_group! {
    name = group;
    config = Criterion::default().sample_size(20).measurement_time(Duration::from_secs(3));
    targets = benches
}
criterion_main!(group);

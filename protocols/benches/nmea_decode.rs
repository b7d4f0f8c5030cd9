//! Frame + decode throughput on every gpsd NMEA log in `testdata/nmea`, concatenated and
//! repeated to about 10 MB in memory, fed in 4 KiB reads like a serial driver would.

#![allow(clippy::unwrap_used)]

use criterion::{Criterion, Throughput, criterion_group};
use podd_testkit::testdata;
use protocols::nmea::{Event, Framer};
use std::hint::black_box;
use std::path::PathBuf;

fn corpus() -> Vec<u8> {
    let dir = testdata().join("nmea");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("testdata missing at {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "log"))
        .collect();
    files.sort();
    let mut one = Vec::new();
    for f in files {
        one.extend(std::fs::read(f).unwrap());
    }
    let mut all = Vec::with_capacity(10 << 20);
    while all.len() < 10 << 20 {
        all.extend_from_slice(&one);
    }
    all
}

/// Frames and decodes everything; returns a checksum of the results so nothing is optimised
/// away.
fn run(bytes: &[u8]) -> (u64, f64) {
    let mut f = Framer::new();
    let mut n = 0u64;
    let mut acc = 0.0f64;
    for chunk in bytes.chunks(4096) {
        f.feed(chunk);
        while let Some(ev) = f.poll() {
            if let Event::Sentence { message, .. } = ev {
                n += 1;
                if let protocols::nmea::Body::Gga(g) = message.body {
                    acc += g.lat_deg.unwrap_or(0.0);
                }
            }
        }
    }
    (n, acc)
}

fn bench(c: &mut Criterion) {
    let bytes = corpus();
    let mut g = c.benchmark_group("nmea");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.sample_size(20);
    g.bench_function("frame_decode_gpsd_logs_10MB", |b| {
        b.iter(|| black_box(run(black_box(&bytes))))
    });
    g.finish();
}

/// CPU time this thread has run, from `/proc/thread-self/schedstat` (first field, ns). The
/// build machine is shared, so wall-clock throughput understates what one core does; CPU time
/// counts only the time the thread was actually on a core.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Prints frame+decode throughput per CPU-second over a fixed number of passes.
fn cpu_time_throughput() {
    let bytes = corpus();
    let passes = 30;
    let (Some(t0), wall) = (thread_cpu_ns(), std::time::Instant::now()) else { return };
    for _ in 0..passes {
        black_box(run(black_box(&bytes)));
    }
    let Some(t1) = thread_cpu_ns() else { return };
    let mb = (bytes.len() * passes) as f64 / 1e6;
    println!(
        "nmea frame+decode: {:.0} MB per CPU-second ({:.0} MB/s wall clock), {} passes of {:.1} MB",
        mb / ((t1 - t0) as f64 * 1e-9),
        mb / wall.elapsed().as_secs_f64(),
        passes,
        bytes.len() as f64 / 1e6
    );
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    cpu_time_throughput();
}

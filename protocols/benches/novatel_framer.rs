//! Framing + CRC (+ body decode) throughput of the NovAtel framer on the real SPAN captures
//! (`testdata/novatel/novatel_span_driver_*.tcpstream.gps`, concatenated).

#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use podd_testkit::testdata;
use protocols::novatel::crc::crc32;
use protocols::novatel::framer::{EventRef, Framer};
use protocols::novatel::messages::Message;

fn span_stream() -> Vec<u8> {
    let dir = testdata().join("novatel");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("testdata missing at {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with("novatel_span_driver_") && n.ends_with(".tcpstream.gps")
        })
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no SPAN captures in {}", dir.display());
    files.iter().flat_map(|p| std::fs::read(p).unwrap()).collect()
}

fn bench(c: &mut Criterion) {
    let data = span_stream();
    let mut g = c.benchmark_group("novatel_framer");
    g.throughput(Throughput::Bytes(data.len() as u64));

    g.bench_function("crc32_only_whole_stream", |b| b.iter(|| crc32(black_box(&data))));

    // The whole path: frame, check the CRC and decode every body into its typed message.
    g.bench_function("frame_crc_decode_chunks_4096", |b| {
        b.iter(|| {
            let mut f = Framer::new();
            let mut decoded = 0u64;
            for c in data.chunks(4096) {
                f.feed(c);
                while let Some(e) = f.poll_ref() {
                    if let EventRef::Frame(fr) = e
                        && let Ok(m) = Message::decode(fr.header(), fr.body())
                    {
                        decoded += u64::from(black_box(&m).id() != 0);
                    }
                }
            }
            black_box(decoded)
        })
    });

    for chunk in [4096usize, 65536] {
        g.bench_function(format!("poll_ref_chunks_{chunk}"), |b| {
            b.iter(|| {
                let mut f = Framer::new();
                let mut frames = 0u64;
                for c in data.chunks(chunk) {
                    f.feed(c);
                    while let Some(e) = f.poll_ref() {
                        if let EventRef::Frame(fr) = e {
                            frames += u64::from(fr.header().message_id != 0);
                        }
                    }
                }
                black_box(frames)
            })
        });
        g.bench_function(format!("poll_owned_chunks_{chunk}"), |b| {
            b.iter(|| {
                let mut f = Framer::new();
                let mut n = 0usize;
                for c in data.chunks(chunk) {
                    f.feed(c);
                    while let Some(e) = f.poll() {
                        black_box(&e);
                        n += 1;
                    }
                }
                black_box(n)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! A recording cut off anywhere (as by a crash or power loss) reads back without panicking:
//! what comes back is a prefix of what was written made of whole flushed chunks (a cut chunk
//! cannot pass its CRC and yields nothing), recovery grows with the cut, and a cut file is
//! reported as truncated.
#![allow(clippy::unwrap_used)]

use podd::record::channels::PPS;
use podd::record::reader::read_bytes;
use podd::record::writer::{RecordCompression, Recorder, RecorderConfig};

fn recording(compression: RecordCompression) -> (Vec<u8>, Vec<u64>) {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path());
    cfg.compression = compression;
    cfg.flush_interval_ns = 500_000_000;
    let mut r = Recorder::create(cfg).unwrap();
    let mut times = Vec::new();
    // 4 s of messages every 10 ms: 8 chunks of 50 messages.
    for i in 0..400u64 {
        let t = 1_000_000_000 + i * 10_000_000;
        r.write_raw(PPS, t as i64, format!("{{\"edge_host_ns\":{t}}}").as_bytes()).unwrap();
        times.push(t);
    }
    let stats = r.finish().unwrap();
    assert_eq!(stats.flushes, 7, "chunks end every 0.5 s (the last at finish)");
    (std::fs::read(&stats.files[0]).unwrap(), times)
}

#[test]
fn every_cut_reads_back_a_prefix() {
    for compression in [RecordCompression::Zstd, RecordCompression::Lz4, RecordCompression::None] {
        let (full, times) = recording(compression);
        let whole = read_bytes(&full).unwrap();
        assert!(whole.truncated.is_none(), "{:?}", whole.truncated);
        let all: Vec<u64> = whole.messages.iter().map(|m| m.host_ns as u64).collect();
        assert_eq!(all, times);
        let mut max_recovered_at = vec![0usize; 0];
        let step = (full.len() / 400).max(1);
        let mut cut = 8;
        while cut < full.len() {
            match read_bytes(&full[..cut]) {
                Ok(r) => {
                    let got: Vec<u64> = r.messages.iter().map(|m| m.host_ns as u64).collect();
                    assert_eq!(got[..], all[..got.len()], "cut at {cut}");
                    assert!(r.truncated.is_some(), "cut at {cut} not reported");
                    // Flushed chunks are whole groups of 50 messages.
                    assert_eq!(got.len() % 50, 0, "cut at {cut}: {} messages", got.len());
                    max_recovered_at.push(got.len());
                }
                Err(_) => assert!(cut < 64, "only a cut inside the header may be unreadable"),
            }
            cut += step;
        }
        // Recovery grows with the cut and reaches all but the last chunk before the summary.
        assert!(max_recovered_at.windows(2).all(|w| w[0] <= w[1]));
        assert!(max_recovered_at.last().copied().unwrap_or(0) >= 350, "{compression:?}");
    }
}

#[test]
fn garbage_is_an_error_not_a_panic() {
    for junk in [
        &b""[..],
        b"not an mcap file at all",
        &[0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n', 0xFF],
    ] {
        // Either refused outright or read as an empty, unfinished file.
        if let Ok(r) = read_bytes(junk) {
            assert!(r.messages.is_empty() && r.truncated.is_some());
        }
    }
    // Uncompressed, so the payload of the message at 2.2 s can be found and altered: that
    // chunk (2.0–2.5 s) fails its CRC and reading stops after the two chunks before it.
    let (full, _) = recording(RecordCompression::None);
    let needle = b"\"edge_host_ns\":2200000000";
    let at = full.windows(needle.len()).position(|w| w == needle).expect("payload in file");
    let mut bad = full.clone();
    bad[at + needle.len() - 1] ^= 0x01;
    let good = read_bytes(&full).unwrap();
    let r = read_bytes(&bad).unwrap();
    assert_eq!(r.messages.len(), 100, "chunks 1.0–2.0 s only");
    assert_eq!(r.messages[..], good.messages[..100], "payloads unaltered");
    assert!(
        r.truncated.as_deref().unwrap_or("").to_lowercase().contains("crc"),
        "{:?}",
        r.truncated
    );
}

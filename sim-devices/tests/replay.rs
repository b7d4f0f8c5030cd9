//! Replay of a real capture over a pty, paced at the baud: every byte arrives, in order, and not
//! faster than the line allows.
#![allow(clippy::unwrap_used)]

use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;
use std::time::Instant;

use podd_testkit::testdata;
use podsim::pty_link::PtyLink;
use podsim::replay;

#[test]
fn paced_chunks_follow_the_baud() {
    // 1000 bytes at 9600 baud in 100-byte chunks: chunk k due at (k+1)·100·10/9600 s.
    let c = replay::paced(1000, 9600, 100);
    assert_eq!(c.len(), 10);
    assert_eq!(c[0].at_ns, 104_166_667);
    assert_eq!(c[9].at_ns, 1_041_666_667);
    assert_eq!(
        replay::paced(5, 9600, 100),
        vec![replay::Chunk { offset: 0, len: 5, at_ns: 5_208_334 }]
    );
}

#[test]
fn a_real_novatel_capture_replays_byte_exact_at_line_rate() {
    let path = testdata().join("novatel/novatel_oem7_driver_ins1.gps");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("pos");
    let mut pty = PtyLink::open(&link).unwrap();
    let mut f =
        std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NOCTTY).open(&link).unwrap();
    let n = bytes.len();
    let reader = std::thread::spawn(move || {
        let mut got = vec![0u8; n];
        f.read_exact(&mut got).unwrap();
        (got, Instant::now())
    });
    let baud = 460_800;
    let start = Instant::now();
    let chunks = replay::paced(bytes.len(), baud, 256);
    replay::play(&bytes, &chunks, &mut pty, &|| false).unwrap();
    let (got, done) = reader.join().unwrap();
    assert_eq!(got, bytes, "byte-exact");
    let min = std::time::Duration::from_secs_f64(bytes.len() as f64 * 10.0 / f64::from(baud));
    assert!(done - start >= min, "not faster than {baud} baud: {:?} < {min:?}", done - start);
}

#[test]
fn emit_times_become_replay_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let s = podsim::scenario::Scenario::load("tower-crane").unwrap();
    podsim::emit::emit(podsim::world::World::new(s), 2_000_000_000, dir.path()).unwrap();
    let chunks = replay::from_times_csv(&dir.path().join("pos.times.csv")).unwrap();
    let len = std::fs::metadata(dir.path().join("pos.bin")).unwrap().len() as usize;
    assert_eq!(chunks[0].at_ns, 0);
    let mut off = 0;
    for w in chunks.windows(2) {
        assert!(w[1].at_ns >= w[0].at_ns);
    }
    for c in &chunks {
        assert_eq!(c.offset, off);
        off += c.len;
    }
    assert_eq!(off, len);
    // Two seconds of POS output span just under two seconds.
    let last = chunks.last().unwrap().at_ns;
    assert!((1_990_000_000..2_000_000_000).contains(&last), "{last}");
}

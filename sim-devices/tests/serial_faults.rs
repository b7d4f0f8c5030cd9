//! Serial-link faults in an emitted POS stream, seen through the NovAtel framer: bit errors only
//! inside their window, nothing while unplugged, a stall holds frames until it ends, duplicates.
#![allow(clippy::unwrap_used)]

mod common;

use common::Csv;
use podsim::scenario::{FaultKind, FaultSpec, FaultTarget};
use podsim::world::World;
use protocols::novatel::framer::{Event, Framer};

fn pos_fault(kind: FaultKind, at_s: f64, duration_s: f64) -> FaultSpec {
    FaultSpec {
        at_s,
        duration_s,
        kind,
        device: Some(FaultTarget::Pos),
        ber: None,
        probability: None,
        jump_s: None,
        rate_hz: None,
        node_id: None,
    }
}

#[test]
fn serial_faults_act_only_in_their_windows() {
    let mut s = common::builtin("tower-crane");
    s.faults = vec![
        FaultSpec { ber: Some(2e-4), ..pos_fault(FaultKind::BitErrors, 2.0, 1.0) },
        pos_fault(FaultKind::Unplug, 4.0, 1.0),
        pos_fault(FaultKind::Stall, 6.0, 0.5),
        pos_fault(FaultKind::DuplicateFrames, 7.0, 0.5),
    ];
    let tmp = tempfile::tempdir().unwrap();
    let w = World::new(s);
    let start = w.start_gps_ns;
    podsim::emit::emit(w, 9_000_000_000, tmp.path()).unwrap();
    let sec = |t: i64| (t - start) as f64 * 1e-9;

    let times = Csv::read(&tmp.path().join("pos.times.csv"));
    let mut in_bit_window = 0;
    for row in &times.rows {
        let ready = sec(times.i64(row, "ready_gps_ns"));
        let fault = times.str(row, "fault");
        if fault.contains("bit_errors") {
            assert!((2.0..3.0).contains(&ready));
            in_bit_window += 1;
        }
        assert!(!(4.0..5.0).contains(&ready), "nothing is sent while unplugged");
        if fault.contains("stalled") {
            assert!((ready - 6.5).abs() < 1e-9, "stalled frames are ready when the stall ends");
        }
        if fault.contains("duplicate") {
            assert!((7.0..7.5).contains(&ready));
        }
    }
    // 1 s of ≈ 120 kbit/s at 2e-4: ≈ 25 flipped bits, so some frames are hit.
    assert!(in_bit_window > 5, "{in_bit_window}");

    // Through the framer: CRC failures only from the bit-error window, epochs of the unplug
    // window missing, epochs of the duplicate window twice.
    let bytes = std::fs::read(tmp.path().join("pos.bin")).unwrap();
    let mut f = Framer::new();
    let mut epochs = std::collections::BTreeMap::<i64, u32>::new();
    let mut crc_bad = 0;
    f.feed(&bytes);
    while let Some(ev) = f.poll() {
        match ev {
            Event::Frame(fr) if fr.header().message_id == 508 => {
                *epochs.entry(fr.header().gps_time_ns()).or_default() += 1;
            }
            Event::CrcMismatch { .. } => crc_bad += 1,
            _ => {}
        }
    }
    assert!(crc_bad > 0, "bit errors break CRCs");
    for (t, n) in &epochs {
        let ts = sec(*t);
        // Windows act on the ready time = epoch + 1–3 ms: on the 5 ms grid, epochs 4.000–4.995 s
        // are unplugged and 7.000–7.495 s duplicated.
        assert!(!(4.0..5.0).contains(&ts), "epoch {ts} s sent while unplugged");
        if (7.0..7.4975).contains(&ts) {
            assert_eq!(*n, 2, "epoch {ts} s duplicated");
        } else if !(1.99..3.0).contains(&ts) {
            assert_eq!(*n, 1, "epoch {ts} s once");
        }
    }
}

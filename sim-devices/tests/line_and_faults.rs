//! Serial byte timing and the byte-level fault injector.
#![allow(clippy::unwrap_used)]

use podsim::devices::rng_for;
use podsim::faults::{FaultSchedule, SerialFaultInjector};
use podsim::scenario::{FaultKind, FaultSpec, FaultTarget};
use podsim::serial_line::SerialLine;

#[test]
fn bytes_take_ten_bits_at_the_baud() {
    let mut l = SerialLine::new(115_200);
    // 100 bytes × 10 bits / 115200 bit/s = 8680.555… µs, rounded up.
    assert_eq!(l.duration_ns(100), 8_680_556);
    let a = l.send(0, 100);
    assert_eq!((a.start_ns, a.end_ns), (0, 8_680_556));
    // A frame ready while the line is busy waits: the line is never faster than the baud.
    let b = l.send(1_000, 10);
    assert_eq!(b.start_ns, a.end_ns);
    assert_eq!(b.end_ns - b.start_ns, 868_056);
    // A frame ready after the line is idle starts at once.
    let c = l.send(20_000_000, 1);
    assert_eq!(c.start_ns, 20_000_000);
    // 460800 baud: an INSPVAX frame (28 + 126 + 4 = 158 bytes) takes 3.429 ms.
    assert_eq!(SerialLine::new(460_800).duration_ns(158), 3_428_820);
}

fn spec(kind: FaultKind, at_s: f64, duration_s: f64) -> FaultSpec {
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
fn bit_errors_follow_the_ber() {
    let sched = FaultSchedule::new(
        0,
        &[FaultSpec { ber: Some(1e-3), ..spec(FaultKind::BitErrors, 0.0, 10.0) }],
    );
    let mut inj = SerialFaultInjector::new(FaultTarget::Pos, rng_for(1, 2));
    let frame = vec![0x55u8; 1000];
    let mut flipped = 0u64;
    for i in 0..1000 {
        let out = inj.apply(&sched, i * 1_000_000, &frame);
        assert_eq!(out.len(), 1);
        flipped +=
            out[0].bytes.iter().zip(&frame).map(|(a, b)| (a ^ b).count_ones() as u64).sum::<u64>();
    }
    // 8 000 000 bits × 1e-3 = 8000 expected flips, σ ≈ 89.
    assert!((flipped as f64 - 8000.0).abs() < 450.0, "{flipped}");
    assert_eq!(inj.counts.bits_flipped, flipped);
    // Outside the window nothing changes, and the GNSS link is untouched.
    assert_eq!(inj.apply(&sched, 10_000_000_000, &frame)[0].bytes, frame);
    let mut g = SerialFaultInjector::new(FaultTarget::Gnss, rng_for(1, 3));
    assert_eq!(g.apply(&sched, 0, &frame)[0].bytes, frame);
}

#[test]
fn drop_insert_unplug_stall_duplicate() {
    let frame: Vec<u8> = (0..=255).collect();
    let s = |k, p: Option<f64>| FaultSpec { probability: p, ..spec(k, 1.0, 1.0) };
    let mut inj = SerialFaultInjector::new(FaultTarget::Pos, rng_for(3, 3));
    let at = 1_500_000_000;

    let drop = FaultSchedule::new(0, &[s(FaultKind::DropBytes, Some(0.1))]);
    let mut n = 0;
    for _ in 0..100 {
        n += inj.apply(&drop, at, &frame)[0].bytes.len();
    }
    assert!((n as f64 - 25_600.0 * 0.9).abs() < 300.0, "{n}");

    let ins = FaultSchedule::new(0, &[s(FaultKind::InsertBytes, Some(0.1))]);
    let out = inj.apply(&ins, at, &frame);
    assert!(out[0].bytes.len() > frame.len());

    let unplug = FaultSchedule::new(0, &[s(FaultKind::Unplug, None)]);
    assert!(inj.apply(&unplug, at, &frame).is_empty());
    assert_eq!(inj.apply(&unplug, 2_000_000_000, &frame).len(), 1, "window is [1 s, 2 s)");

    let stall = FaultSchedule::new(0, &[s(FaultKind::Stall, None)]);
    let out = inj.apply(&stall, at, &frame);
    assert_eq!(out[0].ready_gps_ns, 2_000_000_000, "held until the stall ends");
    assert_eq!(out[0].bytes, frame);

    let dup = FaultSchedule::new(0, &[s(FaultKind::DuplicateFrames, None)]);
    let out = inj.apply(&dup, at, &frame);
    assert_eq!(out.len(), 2);
    assert_eq!(out[0].bytes, out[1].bytes);
}

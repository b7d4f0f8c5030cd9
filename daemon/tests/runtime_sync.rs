//! `devices.can.sync_period_ns`: podd produces SYNC on the bus at that period, and each SYNC is
//! pushed into the pipeline (and recorded on `/can/raw`) at its send instant, so encoder TPDOs
//! answering it get that sample time. Checked on a datagram bus with a listener of our own (no
//! POS: the daemon runs without one, its serial port retrying).
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::time::Duration;

use drivers::can::datagram::DatagramEndpoint;
use runtime_common::*;

#[test]
fn podd_produces_sync_at_the_configured_period_and_records_it_at_its_send_time() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    // podd as the SYNC producer: the example's [clock.sync_grid] (podsim's GPS-locked SYNCs)
    // goes, as an integrator would drop it (podd refuses both at once).
    let cfg = write_config(d, port, |t| {
        let grid = t.find("[clock.sync_grid]").expect("the example's [clock.sync_grid]");
        let end = t[grid..].find("[engine]").expect("[engine] after it") + grid;
        let t = format!("{}{}", &t[..grid], &t[end..]);
        t.replace("sync_period_ns = 0", "sync_period_ns = 5000000")
    });
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let ep = rt.block_on(DatagramEndpoint::join(d.join("canbus"), "listener")).unwrap();
    let mut podd = start_podd(d, &cfg, &[]);
    // SYNCs for 2 s (after the first one arrives).
    let mut sent_times = Vec::new();
    rt.block_on(async {
        let first = tokio::time::timeout(Duration::from_secs(15), ep.recv()).await;
        let first = first.expect("no SYNC from podd within 15 s").unwrap();
        assert_eq!(first.wire.frame.id(), 0x080);
        sent_times.push(first.wire.sender_mono_ns);
        let t0 = std::time::Instant::now();
        while t0.elapsed() < Duration::from_secs(2) {
            if let Ok(Ok(rx)) = tokio::time::timeout(Duration::from_millis(200), ep.recv()).await
                && rx.wire.frame.id() == 0x080
            {
                sent_times.push(rx.wire.sender_mono_ns);
            }
        }
    });
    let mut gaps: Vec<i64> = sent_times.windows(2).map(|w| w[1] - w[0]).collect();
    let mean_ms = gaps.iter().sum::<i64>() as f64 / gaps.len() as f64 * 1e-6;
    gaps.sort_unstable();
    let median_ms = gaps[gaps.len() / 2] as f64 * 1e-6;
    eprintln!("{} SYNCs, mean period {mean_ms:.3} ms, median {median_ms:.3} ms", sent_times.len());
    // The producer skips a tick the runtime could not serve in time (no SYNC bursts on the
    // bus), so on a loaded machine the mean gap grows (5.95 ms measured with the test suite,
    // a CI build and stress-ng on 2 cores) while the ticks served stay on the 5 ms grid: the
    // median gap is the period. At least half the ticks of 2 s must be served.
    assert!((4.8..=5.3).contains(&median_ms), "median SYNC gap {median_ms} ms");
    assert!(sent_times.len() >= 200, "{} SYNCs in 2 s at 5 ms", sent_times.len());
    podd.signal("-TERM");
    let status = podd.child.wait().unwrap();
    assert!(status.success(), "{}", podd.log_text());
    // Every SYNC the listener saw is on /can/raw at its send time.
    let rec = d.join("recordings");
    let files: Vec<_> = std::fs::read_dir(&rec).unwrap().map(|e| e.unwrap().path()).collect();
    let r = podd::record::reader::read_file(&files[0]).unwrap();
    let recorded: std::collections::HashSet<i64> = r
        .messages
        .iter()
        .filter(|m| m.topic == "/can/raw" && m.data[..4] == [0x80, 0, 0, 0])
        .map(|m| m.host_ns)
        .collect();
    let missing = sent_times.iter().filter(|t| !recorded.contains(t)).count();
    assert_eq!(
        missing,
        0,
        "{missing} of {} SYNCs not recorded at their send time",
        sent_times.len()
    );
}

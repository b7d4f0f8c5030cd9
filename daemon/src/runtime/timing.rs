//! Online timing monitors of the inputs, for `HEALTH`: how late podd's loop got each device's
//! data after it was on the wire, and how regular the gimbal bus SYNC is.
//!
//! * **Latency** ([`LatencyWindow`]): per device, the delay from the data's own time to the
//!   moment the daemon loop handled it — for a CAN frame its wire stamp (the kernel's on
//!   SocketCAN, the sender's on the datagram bus), for a POS log the POS's own epoch time put on
//!   the host clock. It measures load and the transport: fusion never uses the read time
//!   (samples are timed by their wire stamps, POS logs by their own times), so a late read
//!   costs no accuracy until data arrive after the engine stopped waiting, which the EO flags
//!   as extrapolated or stale. HEALTH shows what the monitor saw in the last report interval.
//! * **SYNC regularity** ([`SyncMonitor`]): the intervals between consecutive SYNC wire
//!   stamps against the nominal period: a gap of k periods is k − 1 missed SYNCs (each is an
//!   encoder sample that never happened, which the engine sees as a gap in the series), and the
//!   remainder is the producer's jitter as this host stamped it.
//!
//! Both are sans-IO: they take explicit times and are unit-tested here.

use crate::service::gpsd_json::{LatencyHealth, SyncHealth};

/// Samples kept per report interval: beyond it only the count and the maximum stay exact (the
/// percentiles come from the first ones). 16 384 covers the busiest stream at 10× its rate
/// over a 1 s report.
const MAX_SAMPLES: usize = 16_384;

/// Latency samples of the current report interval.
#[derive(Debug, Clone, Default)]
pub struct LatencyWindow {
    samples_ns: Vec<i64>,
    count: u64,
    max_ns: i64,
    max_ever_ns: i64,
    last: Option<LatencyHealth>,
}

/// The `q`-quantile (0..=1) of sorted samples, nearest rank.
fn quantile(sorted: &[i64], q: f64) -> i64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

fn us(ns: i64) -> f64 {
    (ns as f64 / 100.0).round() / 10.0
}

impl LatencyWindow {
    /// One sample: the data's own time was `latency_ns` before the loop handled it.
    pub fn add(&mut self, latency_ns: i64) {
        self.count += 1;
        self.max_ns = if self.count == 1 { latency_ns } else { self.max_ns.max(latency_ns) };
        self.max_ever_ns = self.max_ever_ns.max(latency_ns);
        if self.samples_ns.len() < MAX_SAMPLES {
            self.samples_ns.push(latency_ns);
        }
    }

    /// Closes the interval: its figures become [`Self::last`] (none if it had no sample) and
    /// a new interval starts.
    pub fn roll(&mut self) {
        if self.count == 0 {
            self.last = None;
            return;
        }
        self.samples_ns.sort_unstable();
        self.last = Some(LatencyHealth {
            samples: self.count,
            p50_us: us(quantile(&self.samples_ns, 0.5)),
            p99_us: us(quantile(&self.samples_ns, 0.99)),
            max_us: us(self.max_ns),
            max_ever_us: us(self.max_ever_ns),
        });
        self.samples_ns.clear();
        self.count = 0;
        self.max_ns = 0;
    }

    /// The figures of the last closed interval.
    pub fn last(&self) -> Option<LatencyHealth> {
        self.last
    }
}

/// Regularity of the SYNC stream against its nominal period.
#[derive(Debug, Clone)]
pub struct SyncMonitor {
    period_ns: i64,
    last_ns: Option<i64>,
    expected_ns: Option<i64>,
    /// SYNCs the last label counted missing (undone if the next SYNC shows it was late).
    last_missed: u64,
    syncs: u64,
    missed: u64,
    missed_total: u64,
    max_gap_ns: i64,
    jitter_ns: Vec<i64>,
    last: Option<SyncHealth>,
}

/// A silence longer than this many periods is an outage (the bus or the producer was down),
/// counted as one gap, not as thousands of missed SYNCs.
const OUTAGE_PERIODS: i64 = 1000;

impl SyncMonitor {
    /// A monitor for SYNC every `period_ns` (> 0).
    pub fn new(period_ns: i64) -> Self {
        SyncMonitor {
            period_ns: period_ns.max(1),
            last_ns: None,
            expected_ns: None,
            last_missed: 0,
            syncs: 0,
            missed: 0,
            missed_total: 0,
            max_gap_ns: 0,
            jitter_ns: Vec::new(),
            last: None,
        }
    }

    /// The nominal period, ns.
    pub fn period_ns(&self) -> i64 {
        self.period_ns
    }

    /// A SYNC on the wire at host time `wire_ns`.
    ///
    /// Each SYNC is labelled on the producer's grid, not by its interval to the previous one:
    /// the expected instant advances by whole periods and follows the stamps slowly (1/16 of
    /// each residual, so a producer's ppm drift is tracked), and a SYNC is k periods after the
    /// last one when it lies nearest the k-th expected instant. A single late stamp therefore
    /// counts no SYNC missed: under P/2 it is labelled right away; beyond, it first looks like
    /// a gap, and the next SYNC, landing on the same slot, gives it back. Stamps out of order
    /// (a reordered read) are counted but not used.
    pub fn on_sync(&mut self, wire_ns: i64) {
        self.syncs += 1;
        let (Some(prev), Some(expected)) = (self.last_ns, self.expected_ns) else {
            self.last_ns = Some(wire_ns);
            self.expected_ns = Some(wire_ns);
            return;
        };
        if wire_ns <= prev {
            return;
        }
        self.last_ns = Some(wire_ns);
        self.max_gap_ns = self.max_gap_ns.max(wire_ns - prev);
        let slot =
            |expected: i64| (wire_ns - expected + self.period_ns / 2).div_euclid(self.period_ns);
        let mut expected = expected;
        let mut periods = slot(expected);
        if periods > OUTAGE_PERIODS {
            // An outage: start the grid again from this SYNC.
            self.expected_ns = Some(wire_ns);
            self.last_missed = 0;
            return;
        }
        if periods <= 0 && self.last_missed > 0 {
            // This SYNC sits on the slot given to the previous one: that one was late (by more
            // than P/2), not after a gap. Give it back its own slot.
            self.last_missed -= 1;
            self.missed = self.missed.saturating_sub(1);
            self.missed_total = self.missed_total.saturating_sub(1);
            expected -= self.period_ns;
            periods = slot(expected);
        }
        let periods = periods.max(1);
        let missed = (periods - 1) as u64;
        self.last_missed = missed;
        self.missed += missed;
        self.missed_total += missed;
        let residual = wire_ns - (expected + periods * self.period_ns);
        if self.jitter_ns.len() < MAX_SAMPLES {
            self.jitter_ns.push(residual.abs());
        }
        self.expected_ns = Some(expected + periods * self.period_ns + residual / 16);
    }

    /// Closes the report interval.
    pub fn roll(&mut self) {
        self.jitter_ns.sort_unstable();
        self.last = Some(SyncHealth {
            period_us: us(self.period_ns),
            syncs: self.syncs,
            missed: self.missed,
            missed_total: self.missed_total,
            max_gap_us: us(self.max_gap_ns),
            jitter_p99_us: us(quantile(&self.jitter_ns, 0.99)),
        });
        self.syncs = 0;
        self.missed = 0;
        self.max_gap_ns = 0;
        self.jitter_ns.clear();
    }

    /// The figures of the last closed interval.
    pub fn last(&self) -> Option<SyncHealth> {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_percentiles_of_an_interval() {
        let mut w = LatencyWindow::default();
        assert_eq!(w.last(), None);
        // 1..=100 µs: p50 50 µs, p99 99 µs, max 100 µs.
        for i in 1..=100 {
            w.add(i * 1000);
        }
        w.roll();
        let l = w.last().unwrap();
        assert_eq!((l.samples, l.p50_us, l.p99_us, l.max_us), (100, 50.0, 99.0, 100.0));
        // The next interval starts afresh; the maximum since start stays.
        w.add(7_000);
        w.roll();
        let l = w.last().unwrap();
        assert_eq!((l.samples, l.p50_us, l.max_us, l.max_ever_us), (1, 7.0, 7.0, 100.0));
        // An interval without samples has no figures.
        w.roll();
        assert_eq!(w.last(), None);
    }

    #[test]
    fn sync_gaps_count_the_missing_periods_and_the_jitter() {
        let p = 5_000_000; // 200 Hz
        let mut m = SyncMonitor::new(p);
        let mut t = 1_000_000_000;
        m.on_sync(t);
        // 10 regular SYNCs with ±20 µs of jitter, then one gap of 3 periods (2 missing).
        for k in 0..10 {
            t += p + if k % 2 == 0 { 20_000 } else { -20_000 };
            m.on_sync(t);
        }
        t += 3 * p;
        m.on_sync(t);
        m.roll();
        let s = m.last().unwrap();
        assert_eq!(s.syncs, 12);
        assert_eq!(s.missed, 2);
        assert_eq!(s.max_gap_us, 15_000.0);
        assert_eq!(s.jitter_p99_us, 20.0);
        // A bus outage of 10 s is one gap, not 2000 missed SYNCs; the totals carry on.
        t += 10_000_000_000;
        m.on_sync(t);
        t += p;
        m.on_sync(t);
        // A stamp out of order is counted, not used.
        m.on_sync(t - 1);
        m.roll();
        let s = m.last().unwrap();
        assert_eq!((s.syncs, s.missed, s.missed_total), (3, 0, 2));
        assert_eq!(s.max_gap_us, 10_000_000.0);
    }

    #[test]
    fn a_late_stamp_is_jitter_not_a_missed_sync_and_drift_is_followed() {
        let p = 5_000_000;
        let mut m = SyncMonitor::new(p);
        // A producer 50 ppm fast for 20 s (1 ms off the nominal grid by the end), with one
        // SYNC stamped 3 ms late (a loaded sender) in the middle.
        let t0 = 1_000_000_000i64;
        for k in 0..4000i64 {
            let mut t = t0 + k * p - k * p / 20_000;
            if k == 2000 {
                t += 3_000_000;
            }
            m.on_sync(t);
        }
        m.roll();
        let s = m.last().unwrap();
        assert_eq!((s.syncs, s.missed), (4000, 0), "{s:?}");
        // The late one is the 99th percentile's worst; the drift's residual stays ≪ 1 period.
        assert!(s.jitter_p99_us < 100.0, "{s:?}");
        assert!(s.max_gap_us >= 7_999.0, "{s:?}");
    }
}

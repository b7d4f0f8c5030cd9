//! Host → GPS from the lower envelope of message arrival delay, for when there is no PPS.
//!
//! Every POS frame carries the GPS time of its epoch and arrives at the host some latency later:
//! `host_rx = host(epoch) + latency`, `latency ≥ latency_min`. Over a window, the frames that
//! arrived fastest trace `host(epoch) + latency_min`. The model keeps, per time bucket, the frame
//! with the smallest apparent delay, fits a line (offset + drift) through those minima, and maps
//! `host → gps = line(host) + latency_min`. `latency_min` is the device's fixed output latency
//! (configured; byte time is already removed by the drivers' start-of-frame estimate); its
//! uncertainty is part of σ. A POS time jump shows up as minima that leave the line: after
//! `step_after` consecutive buckets off the line the window restarts.

use std::cell::Cell;
use std::collections::VecDeque;

use super::line_fit::LineFit;
use super::{GpsNs, SyncState, TimeEstimate};

/// Shortest span of minima (ns) from which the line's slope (the host's frequency against GPS)
/// is estimated; shorter, the line is offset-only.
pub const MIN_SLOPE_SPAN_NS: i64 = 1_500_000_000;

/// Host frequency error allowed while the slope is not estimated (fractional): a crystal's
/// ±50 ppm.
pub const DRIFT_PRIOR: f64 = 50e-6;

/// Tuning of an [`EnvelopeClock`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvelopeConfig {
    /// Bucket length (ns); one minimum per bucket.
    pub bucket_ns: i64,
    /// Buckets kept in the fit.
    pub window_buckets: usize,
    /// Device's minimum output latency (ns), epoch → first byte on the wire.
    pub latency_min_ns: i64,
    /// 1σ of that latency (ns).
    pub latency_sigma_ns: f64,
    /// A bucket minimum this far off the line (ns) counts toward a step.
    pub step_threshold_ns: f64,
    /// Consecutive off-line buckets that declare a step.
    pub step_after: usize,
    /// No message for this long (ns) → no estimate.
    pub stale_after_ns: i64,
    /// 1σ (ns) added while the model rests on a single message (the run's first): how far
    /// above the latency floor that message was is unknown. With more messages in the first
    /// bucket their delay spread is used instead.
    pub single_message_sigma_ns: f64,
}

impl EnvelopeConfig {
    /// Every setting within its physically sensible range (keys relative to the table).
    pub fn check(&self) -> Result<(), super::RangeError> {
        use super::{check_f64, check_i64, check_usize};
        check_i64("bucket_ns", self.bucket_ns, 1_000_000, 60_000_000_000)?;
        check_usize("window_buckets", self.window_buckets, 1, 10_000)?;
        check_i64("latency_min_ns", self.latency_min_ns, 0, 10_000_000_000)?;
        check_f64("latency_sigma_ns", self.latency_sigma_ns, 0.0, 1e10)?;
        check_f64("step_threshold_ns", self.step_threshold_ns, 1.0, 1e12)?;
        check_usize("step_after", self.step_after, 1, 1_000)?;
        check_i64("stale_after_ns", self.stale_after_ns, 1_000_000, 3_600_000_000_000)?;
        check_f64("single_message_sigma_ns", self.single_message_sigma_ns, 0.0, 1e10)
    }
}

impl Default for EnvelopeConfig {
    fn default() -> Self {
        Self {
            bucket_ns: 1_000_000_000,
            window_buckets: 30,
            latency_min_ns: 0,
            latency_sigma_ns: 200_000.0,
            step_threshold_ns: 5_000_000.0,
            step_after: 3,
            stale_after_ns: 10_000_000_000,
            single_message_sigma_ns: 5_000_000.0,
        }
    }
}

/// Counters of an [`EnvelopeClock`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct EnvelopeStats {
    /// Messages fed.
    pub samples: u64,
    /// Steps detected.
    pub steps: u64,
    /// Messages ignored because their host time went backwards.
    pub rejected: u64,
}

/// Lower-envelope host → GPS model.
#[derive(Debug, Clone)]
pub struct EnvelopeClock {
    cfg: EnvelopeConfig,
    /// Closed buckets' minima (host_rx, gps).
    minima: VecDeque<(i64, i64)>,
    /// The open bucket: id and its best (host_rx, gps) so far.
    open: Option<(i64, (i64, i64))>,
    /// Messages in the open bucket and the largest apparent delay (host − gps) among them.
    open_count: u64,
    open_max_delay_ns: i64,
    off_line: usize,
    last_host_ns: Option<i64>,
    /// Host time of the first message: buckets are counted from it, so the first bucket is a
    /// whole bucket long.
    anchor_host_ns: Option<i64>,
    stats: EnvelopeStats,
    /// The model of the current state, once computed by [`Self::to_gps`] (`Some(None)`: no
    /// model); every message clears it. It is what `to_gps` computes from the state alone, so
    /// keeping it changes no result.
    model: Cell<Option<Option<Model>>>,
}

/// What [`EnvelopeClock::to_gps`] derives from the state alone, whatever the host time asked.
#[derive(Debug, Clone, Copy)]
struct Model {
    /// The line through the minima (and the open bucket's best).
    line: super::line_fit::Fit,
    /// Offset-only model (too short a baseline for a frequency): the host time of the point
    /// it goes through, from which `DRIFT_PRIOR` grows the σ.
    offset_only_at_ns: Option<i64>,
    /// σ of the open bucket's best message above the floor, ns (0 once a bucket closed).
    first_sigma_ns: f64,
}

impl EnvelopeClock {
    /// An empty model.
    pub fn new(cfg: EnvelopeConfig) -> Self {
        Self {
            cfg,
            minima: VecDeque::new(),
            open: None,
            open_count: 0,
            open_max_delay_ns: i64::MIN,
            off_line: 0,
            last_host_ns: None,
            anchor_host_ns: None,
            stats: EnvelopeStats::default(),
            model: Cell::new(None),
        }
    }

    /// Counters.
    pub fn stats(&self) -> EnvelopeStats {
        self.stats
    }

    /// The configuration.
    pub fn config(&self) -> &EnvelopeConfig {
        &self.cfg
    }

    /// Feed one message: host receive time (start-of-frame corrected) and the GPS time it carries.
    pub fn on_message(&mut self, host_rx_ns: i64, gps_ns: i64) {
        self.model.set(None);
        if self.last_host_ns.is_some_and(|l| host_rx_ns < l) {
            self.stats.rejected += 1;
            return;
        }
        self.last_host_ns = Some(host_rx_ns);
        self.stats.samples += 1;
        // Counted from the first message: with buckets on whole multiples of the host clock,
        // the run's first bucket could close a few ms in, holding one or two messages, and the
        // fit would then rest on them with the latency σ alone — the live rig under CPU load
        // timed its first encoder samples 3.7 ms early with σ 0.18 ms (issue 12).
        let anchor = *self.anchor_host_ns.get_or_insert(host_rx_ns);
        let bucket = (host_rx_ns - anchor).div_euclid(self.cfg.bucket_ns);
        if self.open.is_none_or(|(id, _)| id != bucket) {
            self.open_count = 0;
            self.open_max_delay_ns = i64::MIN;
        }
        self.open_count += 1;
        self.open_max_delay_ns = self.open_max_delay_ns.max(host_rx_ns - gps_ns);
        match &mut self.open {
            Some((id, best)) if *id == bucket => {
                // Smaller delay = larger (gps − host).
                if gps_ns - host_rx_ns > best.1 - best.0 {
                    *best = (host_rx_ns, gps_ns);
                }
            }
            _ => {
                if let Some((_, best)) = self.open.take() {
                    self.close_bucket(best);
                }
                self.open = Some((bucket, (host_rx_ns, gps_ns)));
            }
        }
    }

    fn close_bucket(&mut self, best: (i64, i64)) {
        if self.minima.len() >= 3
            && let Some(f) = self.line()
            && f.residual(best.0, best.1).abs() > self.cfg.step_threshold_ns
        {
            self.off_line += 1;
            if self.off_line >= self.cfg.step_after {
                let keep: Vec<_> =
                    self.minima.iter().rev().take(self.off_line - 1).copied().collect();
                self.minima.clear();
                self.minima.extend(keep.into_iter().rev());
                self.stats.steps += 1;
                self.off_line = 0;
            }
            self.minima.push_back(best);
            self.trim();
            return;
        }
        self.off_line = 0;
        self.minima.push_back(best);
        self.trim();
    }

    fn trim(&mut self) {
        while self.minima.len() > self.cfg.window_buckets {
            self.minima.pop_front();
        }
    }

    fn line(&self) -> Option<super::line_fit::Fit> {
        let mut lf = LineFit::new(self.minima.len() + 1, i64::MAX, 1_000.0);
        let skip = self.off_line; // off-line minima do not bend the line until a step is declared
        for &(x, y) in self.minima.iter().take(self.minima.len() - skip.min(self.minima.len())) {
            lf.push(x, y);
        }
        lf.fit()
    }

    /// GPS time of host time `host_ns`.
    pub fn to_gps(&self, host_ns: i64) -> Option<TimeEstimate> {
        let last = self.last_host_ns?;
        if host_ns - last > self.cfg.stale_after_ns {
            return None;
        }
        let m = match self.model.get() {
            Some(m) => m,
            None => {
                let m = self.model_now();
                self.model.set(Some(m));
                m
            }
        }?;
        let drift_sigma_ns =
            m.offset_only_at_ns.map_or(0.0, |x| DRIFT_PRIOR * (host_ns - x).abs() as f64);
        let line_sigma = m.line.sigma_at(host_ns).hypot(drift_sigma_ns);
        let first = m.first_sigma_ns;
        let sigma =
            (line_sigma * line_sigma + self.cfg.latency_sigma_ns.powi(2) + first * first).sqrt();
        Some(TimeEstimate {
            gps_ns: GpsNs(m.line.predict(host_ns) + self.cfg.latency_min_ns),
            sigma_ns: sigma,
            state: SyncState::Coarse,
        })
    }

    /// The model of the current state ([`Model`]), computed afresh.
    fn model_now(&self) -> Option<Model> {
        // Include the open bucket's best point so a fresh model answers after one message.
        let mut lf = LineFit::new(self.minima.len() + 1, i64::MAX, 1_000.0);
        let usable = self.minima.len() - self.off_line.min(self.minima.len());
        for &(x, y) in self.minima.iter().take(usable) {
            lf.push(x, y);
        }
        let mut pts: Vec<(i64, i64)> = self.minima.iter().take(usable).copied().collect();
        if let Some((_, best)) = self.open
            && self.off_line == 0
        {
            lf.push(best.0, best.1);
            pts.push(best);
        }
        let span_ns = match (pts.iter().map(|p| p.0).min(), pts.iter().map(|p| p.0).max()) {
            (Some(a), Some(b)) => b - a,
            _ => 0,
        };
        // A frequency needs a baseline: two minima a few ms apart give a slope of thousands
        // of ppm (helicopter-orbit seed 4: 0.96 mrad of gimbal error at 1.97 s). Below
        // MIN_SLOPE_SPAN_NS the line is offset-only, through the fastest point, and its σ grows
        // with the host's frequency error as allowed by DRIFT_PRIOR.
        let (line, offset_only_at_ns) = if span_ns < MIN_SLOPE_SPAN_NS {
            let fastest = pts.iter().copied().max_by_key(|&(h, g)| g - h)?;
            let mut one = LineFit::new(1, i64::MAX, 1_000.0);
            one.push(fastest.0, fastest.1);
            (one.fit()?, Some(fastest.0))
        } else {
            (lf.fit()?, None)
        };
        // Only the open (first) bucket: its best message sits above the floor by an unknown
        // amount. Of n delays spread over R, the smallest is a sample minimum: for delays
        // spread evenly above the floor it lies above the floor by R/(n − 1) on average with
        // about as much scatter. R of a few messages can be small by chance, so the estimate
        // is 2·R/(n − 1) (never above R), floored by the single-message prior shrunk as a
        // sample minimum's excess shrinks, √2·S₁/(n + 1). By Monte Carlo (uniform delays over
        // 0–8 ms, n = 3…40) the RMS of error/σ is 0.8, 1.06 at worst n; delays bunched near the
        // floor with a long tail make it smaller (cautious).
        let first_sigma_ns = match self.open {
            Some((_, best)) if usable == 0 => {
                let n = self.open_count;
                let prior = self.cfg.single_message_sigma_ns;
                if n <= 1 {
                    prior
                } else {
                    let spread_ns = (self.open_max_delay_ns - (best.0 - best.1)) as f64;
                    let from_data = spread_ns.min(2.0 * spread_ns / (n - 1) as f64);
                    from_data.max(std::f64::consts::SQRT_2 * prior / (n + 1) as f64)
                }
            }
            _ => 0.0,
        };
        Some(Model { line, offset_only_at_ns, first_sigma_ns })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// POS at 100 Hz, fixed 2 ms latency plus 0–8 ms of pseudo-random extra delay; host 20 ppm slow.
    fn frames(n: i64, step_at: Option<(i64, i64)>) -> Vec<(i64, i64)> {
        let mut v = Vec::new();
        let mut r: u64 = 12345;
        for k in 0..n {
            r = r.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let extra = ((r >> 33) % 8_000_000) as i64;
            let gps = 1_300_000_000_000_000_000 + k * 10_000_000;
            let mut host = 50_000_000_000 + (k as f64 * 10_000_000.0 * (1.0 - 20e-6)) as i64;
            host += 2_000_000 + extra;
            if let Some((at, by)) = step_at
                && k >= at
            {
                host += by;
            }
            v.push((host, gps));
        }
        v
    }

    #[test]
    fn envelope_finds_min_latency_line() {
        let cfg = EnvelopeConfig {
            latency_min_ns: 2_000_000,
            latency_sigma_ns: 100_000.0,
            ..Default::default()
        };
        let mut c = EnvelopeClock::new(cfg);
        for (h, g) in frames(3000, None) {
            c.on_message(h, g);
        }
        // Truth at the epoch of frame 2999: host(epoch) = host_rx − latency.
        let k = 2999i64;
        let host_epoch = 50_000_000_000 + (k as f64 * 10_000_000.0 * (1.0 - 20e-6)) as i64;
        let e = c.to_gps(host_epoch).unwrap();
        let truth = 1_300_000_000_000_000_000 + k * 10_000_000;
        let err = (e.gps_ns.ns() - truth).abs();
        // With 100 frames per bucket the fastest of each is within ~0.1 ms of the 2 ms floor.
        assert!(err < 200_000, "err {err} ns");
        assert_eq!(e.state, SyncState::Coarse);
    }

    #[test]
    fn time_jump_restarts_window() {
        let cfg = EnvelopeConfig { latency_min_ns: 2_000_000, ..Default::default() };
        let mut c = EnvelopeClock::new(cfg);
        // Host-side step of +1 s at frame 1500 (e.g. a POS time jump the other way).
        let fr = frames(3000, Some((1500, 1_000_000_000)));
        for (h, g) in &fr {
            c.on_message(*h, *g);
        }
        assert_eq!(c.stats().steps, 1);
        let (h, g) = fr[2999];
        let e = c.to_gps(h - 2_000_000).unwrap();
        assert!((e.gps_ns.ns() - g).abs() < 10_000_000, "err {}", e.gps_ns.ns() - g);
    }

    /// A run that starts 5 ms before a whole second of the host clock: the first bucket still
    /// spans a whole bucket, so the fastest of the first few messages keeps its sample-minimum
    /// allowance (with buckets on whole host seconds, the first closed after one message and σ
    /// fell to the latency σ while the estimate was still 1 ms off).
    #[test]
    fn the_first_bucket_is_whole_wherever_the_run_starts() {
        let cfg = EnvelopeConfig {
            latency_min_ns: 2_000_000,
            latency_sigma_ns: 1.0,
            ..Default::default()
        };
        let mut c = EnvelopeClock::new(cfg);
        let host0 = 77_995_000_000;
        let gps0 = 1_300_000_000_000_000_000;
        for (k, extra_ns) in [3_000_000, 1_000_000, 4_000_000, 2_500_000].into_iter().enumerate() {
            let k = k as i64;
            c.on_message(host0 + k * 10_000_000 + 2_000_000 + extra_ns, gps0 + k * 10_000_000);
        }
        let e = c.to_gps(host0 + 30_000_000).unwrap();
        let err = (e.gps_ns.ns() - (gps0 + 30_000_000)).abs() as f64;
        assert!((900_000.0..=1_100_000.0).contains(&err), "error {err} ns");
        assert!(err <= 3.0 * e.sigma_ns, "error {err} ns, σ {} ns", e.sigma_ns);
    }

    /// The first bucket's σ against Monte Carlo: n messages (n = 3…40) with extra delays above
    /// the 2 ms floor, either uniform over 0–8 ms or exponential (mean 1 ms, a scheduling
    /// tail). Over 4000 runs the RMS of error/σ at the epoch of the last message is ≈ 0.8 for
    /// uniform delays and below that for the tail (cautious there). The whole spread R as σ
    /// (the estimate before) makes σ ≈ (n − 1)/2 times too large for most n: the start-up EOs
    /// of the covariance study's oblique regimes had σ 3–10× their error.
    #[test]
    fn the_first_buckets_sigma_matches_the_fastest_messages_excess() {
        let cfg = EnvelopeConfig {
            latency_min_ns: 2_000_000,
            latency_sigma_ns: 1.0,
            bucket_ns: 1_000_000_000_000,
            ..Default::default()
        };
        let mut r: u64 = 99;
        let mut next = move || {
            r = r.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((r >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        for (name, exponential, lo, hi) in [("uniform", false, 0.6, 1.1), ("tail", true, 0.1, 0.8)]
        {
            let (mut sum2, mut runs) = (0.0, 0);
            for run in 0..4000 {
                let n = 3 + run % 38;
                let mut c = EnvelopeClock::new(cfg);
                let mut last_epoch_host = 0;
                for k in 0..n {
                    let u = next();
                    let extra = if exponential { -1e6 * u.ln() } else { 8e6 * u };
                    let gps = 1_300_000_000_000_000_000 + k * 10_000_000;
                    let host_epoch = 77_000_000_000 + k * 10_000_000;
                    c.on_message(host_epoch + 2_000_000 + extra as i64, gps);
                    last_epoch_host = host_epoch;
                }
                let e = c.to_gps(last_epoch_host).unwrap();
                let truth = 1_300_000_000_000_000_000 + (n - 1) * 10_000_000;
                sum2 += ((e.gps_ns.ns() - truth) as f64 / e.sigma_ns).powi(2);
                runs += 1;
            }
            let rms = (sum2 / f64::from(runs)).sqrt();
            eprintln!("{name}: RMS error/σ {rms:.2}");
            assert!((lo..=hi).contains(&rms), "{name}: RMS error/σ {rms:.2}");
        }
    }
}

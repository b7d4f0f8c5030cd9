//! A clock disciplined by PPS edges.
//!
//! Input: edges as `(x_ns, gps_second_ns)` — `x` is the local clock's reading of the edge (host
//! monotonic, or a device counter in ns) and `gps_second_ns` the GPS second it marks (labelled by
//! the caller, see [`super::label_second`]). Output: `to_gps(x)` with a 1σ and a state.
//!
//! * Fit: least-squares line over a sliding window (offset + frequency).
//! * Outliers: an edge whose residual exceeds `max(k·σ, outlier_floor)` is rejected and counted;
//!   `step_after` consecutive rejected edges that agree with each other mean the clock stepped
//!   (or a label was off): the window restarts from them and the step is counted.
//! * Holdover: with no edge for longer than `lock_timeout`, the state becomes
//!   [`SyncState::Holdover`] and σ grows as `√(σ_fit² + (σ_f·Δt)² + (½·aging·Δt²)²)` where `σ_f`
//!   is the larger of the fitted frequency σ and the configured oscillator wander; after
//!   `holdover_limit` the model reports nothing rather than a silently bad time.
//! * Frequency prior: a clock that restarts on the same oscillator (a device that rebooted)
//!   can be given the frequency its previous model learnt, with a 1σ
//!   ([`PpsClock::with_frequency_prior`]). The fitted frequency and the prior are combined by
//!   their inverse variances, so one edge already gives a time (offset from the edge, frequency
//!   from the prior), and the prior fades as the window's own frequency becomes sharper.

use super::line_fit::{Fit, LineFit};
use super::{GpsNs, SyncState, TimeEstimate};

/// Tuning of a [`PpsClock`]. Defaults suit a host TCXO with a kernel-stamped PPS.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpsConfig {
    /// Edges kept in the fit window.
    pub window_edges: usize,
    /// 1σ of one edge's timestamp (ns): kernel/interrupt jitter, or the device's resolution.
    pub edge_sigma_ns: f64,
    /// Rejection threshold in σ.
    pub outlier_k: f64,
    /// Rejection threshold floor (ns).
    pub outlier_floor_ns: f64,
    /// Consecutive agreeing outliers that declare a step.
    pub step_after: usize,
    /// No edge for this long → holdover (ns).
    pub lock_timeout_ns: i64,
    /// Holdover longer than this → no estimate (ns).
    pub holdover_limit_ns: i64,
    /// Oscillator frequency wander assumed in holdover (fractional, e.g. 1e-7).
    pub holdover_freq_sigma: f64,
    /// Frequency aging in holdover (fractional per second).
    pub holdover_aging_per_s: f64,
}

impl PpsConfig {
    /// Every setting within its physically sensible range (keys relative to the table).
    pub fn check(&self) -> Result<(), super::RangeError> {
        use super::{check_f64, check_i64, check_usize};
        // An hour of 1 Hz edges; the window is allocated up front.
        check_usize("window_edges", self.window_edges, 2, 3_600)?;
        check_f64("edge_sigma_ns", self.edge_sigma_ns, 1e-3, 1e9)?;
        check_f64("outlier_k", self.outlier_k, 1.0, 1e3)?;
        check_f64("outlier_floor_ns", self.outlier_floor_ns, 0.0, 1e9)?;
        check_usize("step_after", self.step_after, 1, 1_000)?;
        check_i64("lock_timeout_ns", self.lock_timeout_ns, 1_000_000, 3_600_000_000_000)?;
        check_i64("holdover_limit_ns", self.holdover_limit_ns, 0, 86_400_000_000_000)?;
        check_f64("holdover_freq_sigma", self.holdover_freq_sigma, 0.0, 1e-3)?;
        check_f64("holdover_aging_per_s", self.holdover_aging_per_s, 0.0, 1e-6)
    }
}

impl Default for PpsConfig {
    fn default() -> Self {
        Self {
            window_edges: 64,
            edge_sigma_ns: 1_000.0,
            outlier_k: 6.0,
            outlier_floor_ns: 20_000.0,
            step_after: 3,
            lock_timeout_ns: 1_500_000_000,
            holdover_limit_ns: 300_000_000_000,
            holdover_freq_sigma: 1e-7,
            holdover_aging_per_s: 1e-9,
        }
    }
}

/// Counters of a [`PpsClock`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PpsStats {
    /// Edges accepted into the fit.
    pub edges: u64,
    /// Edges rejected as outliers.
    pub outliers: u64,
    /// Steps detected (window restarted).
    pub steps: u64,
}

/// A fractional frequency known before any edge, with its 1σ (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrequencyPrior {
    /// Fractional frequency error of the local clock (the [`PpsClock::drift`] convention).
    pub drift: f64,
    /// 1σ of `drift`.
    pub sigma: f64,
}

/// A PPS-disciplined clock.
#[derive(Debug, Clone)]
pub struct PpsClock {
    cfg: PpsConfig,
    fit: LineFit,
    pending_outliers: Vec<(i64, i64)>,
    stats: PpsStats,
    prior: Option<FrequencyPrior>,
}

/// The line a [`PpsClock`] predicts with: the window's fit, its frequency combined with the
/// prior.
#[derive(Debug, Clone, Copy)]
struct Line {
    fit: Fit,
    drift: f64,
    drift_sigma: f64,
    /// Whether a prior changed the fit's frequency (else the fit's own arithmetic is used, so
    /// a clock without a prior predicts exactly as the plain fit does).
    with_prior: bool,
}

impl Line {
    /// `(y, 1σ)` at `x`: the fit's value at its mean x, carried to `x` with the combined
    /// frequency.
    fn at(&self, x_ns: i64) -> (i64, f64) {
        let f = &self.fit;
        if !self.with_prior {
            return (f.predict(x_ns), f.sigma_at(x_ns));
        }
        let dx = (x_ns - f.x_ref_ns) as f64;
        let from_mean = dx - f.x_mean_ns;
        let y_off = f.a_ns + f.drift * f.x_mean_ns + self.drift * from_mean;
        let n = f.n.max(1) as f64;
        let var = f.sigma_ns * f.sigma_ns / n + (self.drift_sigma * from_mean).powi(2);
        (x_ns + f.offset_ref_ns + y_off.round() as i64, var.sqrt())
    }
}

impl PpsClock {
    /// A model with no edges yet.
    pub fn new(cfg: PpsConfig) -> Self {
        Self {
            cfg,
            fit: LineFit::new(cfg.window_edges, i64::MAX, cfg.edge_sigma_ns),
            pending_outliers: Vec::new(),
            stats: PpsStats::default(),
            prior: None,
        }
    }

    /// The same model with a frequency known beforehand (see the module doc).
    pub fn with_frequency_prior(mut self, prior: Option<FrequencyPrior>) -> Self {
        self.prior = prior.filter(|p| p.drift.is_finite() && p.sigma.is_finite() && p.sigma > 0.0);
        self
    }

    /// The frequency this model has learnt, with its 1σ, as a prior for a successor on the same
    /// oscillator: the combined frequency, its σ widened in quadrature by the configured
    /// oscillator wander (`holdover_freq_sigma`: a rebooted device restarts cold).
    pub fn frequency_for_successor(&self) -> Option<FrequencyPrior> {
        let l = self.line()?;
        l.drift_sigma.is_finite().then(|| FrequencyPrior {
            drift: l.drift,
            sigma: l.drift_sigma.hypot(self.cfg.holdover_freq_sigma),
        })
    }

    /// The window's fit with its frequency combined with the prior; `None` without an edge,
    /// or with one edge and no prior.
    fn line(&self) -> Option<Line> {
        let fit = self.fit.fit()?;
        let fitted_sigma = if fit.n >= 2 { fit.drift_sigma() } else { f64::INFINITY };
        // A prior the window contradicts (beyond 5σ of the two together: the device came back
        // on another oscillator, or warmed far from where it was) is dropped, not averaged in.
        let prior = self.prior.filter(|p| {
            !fitted_sigma.is_finite()
                || (fit.drift - p.drift).abs() <= 5.0 * fitted_sigma.hypot(p.sigma)
        });
        let (drift, drift_sigma) = match prior {
            Some(p) if fitted_sigma.is_finite() => {
                let (wf, wp) = (fitted_sigma.powi(-2), p.sigma.powi(-2));
                ((fit.drift * wf + p.drift * wp) / (wf + wp), (wf + wp).sqrt().recip())
            }
            Some(p) => (p.drift, p.sigma),
            None if fit.n >= 2 => (fit.drift, fitted_sigma),
            None => return None,
        };
        Some(Line { fit, drift, drift_sigma, with_prior: prior.is_some() })
    }

    /// The tuning this model was made with.
    pub fn config(&self) -> &PpsConfig {
        &self.cfg
    }

    /// Counters.
    pub fn stats(&self) -> PpsStats {
        self.stats
    }

    /// Local time of the newest accepted edge.
    pub fn last_edge_ns(&self) -> Option<i64> {
        self.fit.last().map(|p| p.0)
    }

    /// Feed one labelled edge. Returns whether it was accepted.
    pub fn on_edge(&mut self, x_ns: i64, gps_ns: i64) -> bool {
        if let Some(last) = self.fit.last()
            && x_ns <= last.0
        {
            self.stats.outliers += 1;
            return false;
        }
        if self.fit.len() >= 3
            && let Some(f) = self.fit.fit()
        {
            let thr = (self.cfg.outlier_k * f.sigma_ns).max(self.cfg.outlier_floor_ns);
            if f.residual(x_ns, gps_ns).abs() > thr {
                self.stats.outliers += 1;
                self.pending_outliers.push((x_ns, gps_ns));
                if self.pending_outliers.len() > self.cfg.step_after {
                    self.pending_outliers.remove(0);
                }
                if self.pending_outliers.len() >= self.cfg.step_after && self.outliers_agree() {
                    self.fit.clear();
                    for (x, y) in self.pending_outliers.drain(..) {
                        self.fit.push(x, y);
                    }
                    self.stats.steps += 1;
                }
                return false;
            }
        }
        self.pending_outliers.clear();
        self.fit.push(x_ns, gps_ns);
        self.stats.edges += 1;
        true
    }

    fn outliers_agree(&self) -> bool {
        let mut lf = LineFit::new(self.pending_outliers.len(), i64::MAX, self.cfg.edge_sigma_ns);
        for &(x, y) in &self.pending_outliers {
            lf.push(x, y);
        }
        let Some(f) = lf.fit() else { return false };
        let thr = (self.cfg.outlier_k * self.cfg.edge_sigma_ns).max(self.cfg.outlier_floor_ns);
        self.pending_outliers.iter().all(|&(x, y)| f.residual(x, y).abs() <= thr)
            && f.drift.abs() < 1e-3
    }

    /// GPS time of local time `x_ns`, if the model has one.
    pub fn to_gps(&self, x_ns: i64) -> Option<TimeEstimate> {
        let line = self.line()?;
        let last = self.fit.last()?.0;
        let since = x_ns - last;
        let (gps_ns, base) = line.at(x_ns);
        let (state, sigma) = if since <= self.cfg.lock_timeout_ns {
            (SyncState::Locked, base)
        } else if since <= self.cfg.holdover_limit_ns {
            let dt = since as f64;
            let dt_s = dt * 1e-9;
            let sf = line.drift_sigma.max(self.cfg.holdover_freq_sigma);
            let aging = 0.5 * self.cfg.holdover_aging_per_s * dt_s * dt;
            (SyncState::Holdover, (base * base + (sf * dt).powi(2) + aging * aging).sqrt())
        } else {
            return None;
        };
        Some(TimeEstimate { gps_ns: GpsNs(gps_ns), sigma_ns: sigma, state })
    }

    /// Fractional frequency of the local clock relative to GPS (e.g. 5e-5 = local 50 ppm slow).
    pub fn drift(&self) -> Option<f64> {
        self.line().map(|l| l.drift)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic Gaussian-ish jitter (sum of uniforms) for tests, no RNG dependency.
    fn jitter(k: i64, sigma_ns: f64) -> i64 {
        let mut s = 0.0;
        let mut v = (k as u64).wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        for _ in 0..12 {
            v = v.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            s += (v >> 11) as f64 / (1u64 << 53) as f64;
        }
        ((s - 6.0) * sigma_ns) as i64
    }

    /// Host clock 30 ppm fast, edges jittered by 2 µs.
    fn edge(k: i64) -> (i64, i64) {
        let gps = 1_400_000_000_000_000_000 + k * 1_000_000_000;
        let host = 7_000_000_000 + k * 1_000_030_000 + jitter(k, 2_000.0);
        (host, gps)
    }

    #[test]
    fn locks_and_predicts_within_sigma() {
        let mut c = PpsClock::new(PpsConfig { edge_sigma_ns: 2_000.0, ..Default::default() });
        for k in 0..40 {
            let (h, g) = edge(k);
            assert!(c.on_edge(h, g));
        }
        // Midway between edges 39 and 40, no jitter on the query itself.
        let h = 7_000_000_000 + 39 * 1_000_030_000 + 500_015_000;
        let truth = 1_400_000_000_000_000_000 + 39 * 1_000_000_000 + 500_000_000;
        let e = c.to_gps(h).unwrap();
        assert_eq!(e.state, SyncState::Locked);
        let err = (e.gps_ns.ns() - truth).abs() as f64;
        assert!(err < 3.0 * e.sigma_ns + 100.0, "err {err} σ {}", e.sigma_ns);
        assert!(e.sigma_ns < 2_000.0);
        let d = c.drift().unwrap();
        assert!((d - (1.0 / 1.00003 - 1.0)).abs() < 1e-6, "drift {d}");
    }

    #[test]
    fn rejects_outlier_and_detects_step() {
        let mut c = PpsClock::new(PpsConfig { edge_sigma_ns: 2_000.0, ..Default::default() });
        for k in 0..10 {
            let (h, g) = edge(k);
            c.on_edge(h, g);
        }
        // A glitch 1 ms late: rejected.
        let (h, g) = edge(10);
        assert!(!c.on_edge(h + 1_000_000, g));
        assert_eq!(c.stats().outliers, 1);
        // Then the host clock steps by +5 ms for good: after 3 edges, a step.
        for k in 11..16 {
            let (h, g) = edge(k);
            c.on_edge(h + 5_000_000, g);
        }
        assert_eq!(c.stats().steps, 1);
        let (h, g) = edge(16);
        let e = c.to_gps(h + 5_000_000).unwrap();
        assert!((e.gps_ns.ns() - g).abs() < 20_000, "after step: {}", e.gps_ns.ns() - g);
    }

    #[test]
    fn holdover_grows_then_expires() {
        let cfg = PpsConfig { edge_sigma_ns: 2_000.0, ..Default::default() };
        let mut c = PpsClock::new(cfg);
        for k in 0..30 {
            let (h, g) = edge(k);
            c.on_edge(h, g);
        }
        let (h29, _) = edge(29);
        let s_lock = c.to_gps(h29 + 500_000_000).unwrap();
        let s10 = c.to_gps(h29 + 10_000_000_000).unwrap();
        let s100 = c.to_gps(h29 + 100_000_000_000).unwrap();
        assert_eq!(s_lock.state, SyncState::Locked);
        assert_eq!(s10.state, SyncState::Holdover);
        assert!(s10.sigma_ns > s_lock.sigma_ns && s100.sigma_ns > 5.0 * s10.sigma_ns);
        assert!(c.to_gps(h29 + cfg.holdover_limit_ns + 1).is_none());
    }

    #[test]
    fn a_successor_with_the_learnt_frequency_times_from_its_first_edge() {
        // A device on a 50 ppm slow oscillator: 30 edges learn its frequency.
        let cfg = PpsConfig { edge_sigma_ns: 1_000.0, ..Default::default() };
        let edge = |k: i64, x0: i64| {
            let gps = 1_400_000_000_000_000_000 + k * 1_000_000_000;
            (x0 + k * 999_950_000 + jitter(k, 1_000.0), gps)
        };
        let mut c = PpsClock::new(cfg);
        for k in 0..30 {
            let (x, g) = edge(k, 0);
            c.on_edge(x, g);
        }
        let prior = c.frequency_for_successor().unwrap();
        assert!((prior.drift - (1.0 / 0.99995 - 1.0)).abs() < 3.0 * prior.sigma);
        assert!(prior.sigma >= cfg.holdover_freq_sigma);
        // The device reboots: its counter starts again from an unrelated origin.
        let mut plain = PpsClock::new(cfg);
        let mut seeded = PpsClock::new(cfg).with_frequency_prior(Some(prior));
        let (x, g) = edge(40, -33_000_000_000);
        plain.on_edge(x, g);
        seeded.on_edge(x, g);
        assert!(plain.to_gps(x).is_none(), "one edge and no prior: no frequency");
        // 0.9 s either side of the one edge (pulses held from before it included).
        for dx_ns in [-900_000_000i64, 900_000_000] {
            let e = seeded.to_gps(x + dx_ns).unwrap();
            let truth = g as f64 + dx_ns as f64 / 0.99995;
            let err = (e.gps_ns.ns() as f64 - truth).abs();
            assert_eq!(e.state, SyncState::Locked);
            assert!(err < 3.0 * e.sigma_ns, "err {err} ns, σ {} ns", e.sigma_ns);
            assert!(e.sigma_ns < 1_100.0, "σ {} ns: the edge's 1 µs and little more", e.sigma_ns);
        }
        // A prior 10 ppm wrong (100σ) is believed only until the window contradicts it: from
        // the second edge (fitted frequency ±1.4 ppm) the fit alone is used.
        let wrong = FrequencyPrior { drift: prior.drift + 1e-5, sigma: 1e-7 };
        let mut w = PpsClock::new(cfg).with_frequency_prior(Some(wrong));
        let mut fit_only = PpsClock::new(cfg);
        for k in 40..42 {
            let (x, g) = edge(k, -33_000_000_000);
            w.on_edge(x, g);
            fit_only.on_edge(x, g);
        }
        assert_eq!(w.drift(), fit_only.drift());
        let (x, _) = edge(42, -33_000_000_000);
        assert_eq!(w.to_gps(x), fit_only.to_gps(x));
    }
}

//! Sliding-window least-squares line through `(x_ns, y_ns)` pairs of two clocks.
//!
//! Both coordinates are absolute `i64` ns; the fit works on `d = (y − x) − (y_r − x_r)` against
//! `x − x_r`, relative to the newest point, so every f64 in the arithmetic is a small number
//! (offset changes and window spans) and the prediction keeps ns resolution at any epoch.
//! The model is `y = x + c + a + b·(x − x_r)` where `c = y_r − x_r`: `a` is the offset correction
//! at the newest point and `b` the fractional frequency error (drift) of `x` relative to `y`.

use std::cell::Cell;
use std::collections::VecDeque;

/// One fitted line and its statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// Reference point (newest sample): x.
    pub x_ref_ns: i64,
    /// Reference point: y − x.
    pub offset_ref_ns: i64,
    /// Offset correction at `x_ref` (ns).
    pub a_ns: f64,
    /// Fractional frequency (dimensionless, e.g. 50e-6 for 50 ppm).
    pub drift: f64,
    /// Mean of `x − x_ref` over the window (ns).
    pub x_mean_ns: f64,
    /// Σ(x − x̄)² over the window (ns²).
    pub sxx_ns2: f64,
    /// Residual standard deviation (ns); measurement σ floor applied.
    pub sigma_ns: f64,
    /// Samples in the fit.
    pub n: usize,
}

impl Fit {
    /// Predicted `y` at `x`, rounded to the ns.
    pub fn predict(&self, x_ns: i64) -> i64 {
        let dx = (x_ns - self.x_ref_ns) as f64;
        x_ns + self.offset_ref_ns + (self.a_ns + self.drift * dx).round() as i64
    }

    /// 1σ of the fitted line at `x` (ns): `σ·√(1/n + (x − x̄)²/Sxx)`.
    pub fn sigma_at(&self, x_ns: i64) -> f64 {
        let dx = (x_ns - self.x_ref_ns) as f64 - self.x_mean_ns;
        let n = self.n.max(1) as f64;
        let lever = if self.sxx_ns2 > 0.0 { dx * dx / self.sxx_ns2 } else { 0.0 };
        self.sigma_ns * (1.0 / n + lever).sqrt()
    }

    /// 1σ of the drift estimate.
    pub fn drift_sigma(&self) -> f64 {
        if self.sxx_ns2 > 0.0 { self.sigma_ns / self.sxx_ns2.sqrt() } else { f64::INFINITY }
    }

    /// Residual of a point against the line (ns).
    pub fn residual(&self, x_ns: i64, y_ns: i64) -> f64 {
        let dx = (x_ns - self.x_ref_ns) as f64;
        ((y_ns - x_ns) - self.offset_ref_ns) as f64 - (self.a_ns + self.drift * dx)
    }
}

/// A window of point pairs and their least-squares line.
///
/// The line is computed once per change of the window and kept ([`Self::fit`] is called for
/// every time conversion, the window changes once per PPS edge or bucket): the same arithmetic
/// on the same points, so the result is bit-identical to a refit.
#[derive(Debug, Clone)]
pub struct LineFit {
    points: VecDeque<(i64, i64)>,
    max_points: usize,
    max_span_ns: i64,
    sigma_floor_ns: f64,
    /// The fit of the current window, once computed (`Some(None)`: no point).
    fitted: Cell<Option<Option<Fit>>>,
}

impl LineFit {
    /// A window holding at most `max_points` pairs spanning at most `max_span_ns` of x, with a
    /// floor on the residual σ (the measurement resolution).
    pub fn new(max_points: usize, max_span_ns: i64, sigma_floor_ns: f64) -> Self {
        Self {
            points: VecDeque::with_capacity(max_points),
            max_points: max_points.max(2),
            max_span_ns,
            sigma_floor_ns,
            fitted: Cell::new(None),
        }
    }

    /// Add a pair; old pairs fall out of the window.
    pub fn push(&mut self, x_ns: i64, y_ns: i64) {
        self.fitted.set(None);
        self.points.push_back((x_ns, y_ns));
        while self.points.len() > self.max_points {
            self.points.pop_front();
        }
        while let (Some(f), Some(b)) = (self.points.front(), self.points.back()) {
            if b.0 - f.0 > self.max_span_ns && self.points.len() > 2 {
                self.points.pop_front();
            } else {
                break;
            }
        }
    }

    /// Forget every pair (after a clock step).
    pub fn clear(&mut self) {
        self.fitted.set(None);
        self.points.clear();
    }

    /// Pairs in the window.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the window is empty.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Newest pair.
    pub fn last(&self) -> Option<(i64, i64)> {
        self.points.back().copied()
    }

    /// The least-squares line, if there is at least one pair (one pair: offset only, drift 0).
    pub fn fit(&self) -> Option<Fit> {
        if let Some(f) = self.fitted.get() {
            return f;
        }
        let f = self.refit();
        self.fitted.set(Some(f));
        f
    }

    fn refit(&self) -> Option<Fit> {
        let &(xr, yr) = self.points.back()?;
        let c = yr - xr;
        let n = self.points.len();
        let mut sx = 0.0;
        let mut sd = 0.0;
        for &(x, y) in &self.points {
            sx += (x - xr) as f64;
            sd += ((y - x) - c) as f64;
        }
        let nf = n as f64;
        let xm = sx / nf;
        let dm = sd / nf;
        let mut sxx = 0.0;
        let mut sxd = 0.0;
        for &(x, y) in &self.points {
            let dx = (x - xr) as f64 - xm;
            let dd = ((y - x) - c) as f64 - dm;
            sxx += dx * dx;
            sxd += dx * dd;
        }
        let drift = if n >= 2 && sxx > 0.0 { sxd / sxx } else { 0.0 };
        let a = dm - drift * xm;
        let mut ss = 0.0;
        for &(x, y) in &self.points {
            let r = ((y - x) - c) as f64 - (a + drift * (x - xr) as f64);
            ss += r * r;
        }
        let dof = n.saturating_sub(2).max(1) as f64;
        let sigma = (ss / dof).sqrt().max(self.sigma_floor_ns);
        Some(Fit {
            x_ref_ns: xr,
            offset_ref_ns: c,
            a_ns: a,
            drift,
            x_mean_ns: xm,
            sxx_ns2: sxx,
            sigma_ns: sigma,
            n,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_offset_and_drift_exactly_without_noise() {
        let mut lf = LineFit::new(100, i64::MAX, 0.0);
        // y runs 40 ppm fast relative to x, offset 1e18 ns (far from zero: checks resolution).
        let x0 = 5_000_000_000_000i64;
        let off = 1_000_000_000_000_000_000i64 - x0;
        for k in 0..30i64 {
            let x = x0 + k * 1_000_000_000;
            let y = x + off + (k as f64 * 1e9 * 40e-6) as i64;
            lf.push(x, y);
        }
        let f = lf.fit().unwrap();
        assert!((f.drift - 40e-6).abs() < 1e-12, "drift {}", f.drift);
        let x = x0 + 45 * 1_000_000_000;
        let expect = x + off + 45 * 40_000;
        assert!((f.predict(x) - expect).abs() <= 1);
    }

    #[test]
    fn the_kept_fit_is_the_refit_of_the_current_window() {
        let mut lf = LineFit::new(8, i64::MAX, 1.0);
        for k in 0..20i64 {
            lf.push(k * 1_000_000, k * 1_000_000 + (k * k) % 7 * 100);
            let kept = lf.fit();
            assert_eq!(kept, lf.fit());
            assert_eq!(kept, lf.refit(), "after push {k}");
        }
        lf.clear();
        assert_eq!(lf.fit(), None);
    }

    #[test]
    fn window_limits() {
        let mut lf = LineFit::new(5, 3_000, 1.0);
        for k in 0..10 {
            lf.push(k * 1000, k * 1000);
        }
        assert_eq!(lf.len(), 4); // span limit 3000 keeps 4 points (6000..9000)
        assert_eq!(lf.fit().unwrap().sigma_ns, 1.0); // floor
    }
}

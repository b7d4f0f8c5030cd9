//! One track's Kalman filter: a constant-velocity target on the horizontal plane of the
//! track's local tangent frame, plus a 2-D bias state for the error the track's detections
//! share (the pose and mounting errors of the EOs, Gauss–Markov in time).
//!
//! State `x = [p_N, p_E, v_N, v_E, b_N, b_E]` (m, m/s, m). A located detection measures
//! `z = p + b + n`: `b` is the common (pose/calibration/surface) error of the located point,
//! `n` its independent (pixel/detection) error. The dynamics are
//! `p' = p + v·dt`, `v' = v + w` (white acceleration of spectral density `q`, m²/s³) and
//! `b' = φ·b + w_b` with `φ = exp(−dt/τ)` and `Var(w_b) = (1 − φ²)·Σc` (a first-order
//! Gauss–Markov process whose stationary covariance is the detection's common covariance `Σc`).

use nalgebra::{Matrix2, SMatrix, Vector2};

/// The 6-vector of a track's state.
pub(crate) type State = SMatrix<f64, 6, 1>;
/// Its covariance.
pub(crate) type Cov = SMatrix<f64, 6, 6>;

/// The filter's state and covariance at time `t_ns`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CvBiasFilter {
    pub(crate) x: State,
    pub(crate) p: Cov,
}

/// Measurement matrix: `z = p + b`.
fn h() -> SMatrix<f64, 2, 6> {
    let mut h = SMatrix::<f64, 2, 6>::zeros();
    h[(0, 0)] = 1.0;
    h[(1, 1)] = 1.0;
    h[(0, 4)] = 1.0;
    h[(1, 5)] = 1.0;
    h
}

impl CvBiasFilter {
    /// The filter started from one measurement `z` (N/E, m) with independent covariance `r`
    /// and common covariance `common` (both m²): `p = z − b − n` with `b ~ N(0, common)`,
    /// `n ~ N(0, r)`, so `P_pp = r + common`, `P_pb = −common`, `P_bb = common`; the velocity
    /// is unknown, zero ± `speed_sigma_mps` per axis.
    pub(crate) fn start(
        z: Vector2<f64>,
        r: &Matrix2<f64>,
        common: &Matrix2<f64>,
        speed_sigma_mps: f64,
    ) -> Self {
        let mut x = State::zeros();
        x[0] = z.x;
        x[1] = z.y;
        let mut p = Cov::zeros();
        p.fixed_view_mut::<2, 2>(0, 0).copy_from(&(r + common));
        p.fixed_view_mut::<2, 2>(0, 4).copy_from(&(-common));
        p.fixed_view_mut::<2, 2>(4, 0).copy_from(&(-common));
        p.fixed_view_mut::<2, 2>(4, 4).copy_from(common);
        let s2 = speed_sigma_mps * speed_sigma_mps;
        p[(2, 2)] = s2;
        p[(3, 3)] = s2;
        Self { x, p }
    }

    /// The state `dt_s` later: constant velocity with white acceleration `q_m2ps3`, the bias
    /// decaying with `tau_s` towards the stationary covariance `common` (m²). `tau_s ≤ 0` or
    /// infinite: a constant bias.
    pub(crate) fn predicted(
        &self,
        dt_s: f64,
        q_m2ps3: f64,
        tau_s: f64,
        common: &Matrix2<f64>,
    ) -> Self {
        if dt_s <= 0.0 {
            return self.clone();
        }
        let phi = if tau_s.is_finite() && tau_s > 0.0 { (-dt_s / tau_s).exp() } else { 1.0 };
        let mut f = Cov::identity();
        f[(0, 2)] = dt_s;
        f[(1, 3)] = dt_s;
        f[(4, 4)] = phi;
        f[(5, 5)] = phi;
        let mut q = Cov::zeros();
        let (q11, q12, q22) =
            (q_m2ps3 * dt_s.powi(3) / 3.0, q_m2ps3 * dt_s * dt_s / 2.0, q_m2ps3 * dt_s);
        for a in 0..2 {
            q[(a, a)] = q11;
            q[(a, a + 2)] = q12;
            q[(a + 2, a)] = q12;
            q[(a + 2, a + 2)] = q22;
        }
        q.fixed_view_mut::<2, 2>(4, 4).copy_from(&(common * (1.0 - phi * phi)));
        let p = f * self.p * f.transpose() + q;
        Self { x: f * self.x, p: (p + p.transpose()) * 0.5 }
    }

    /// Innovation of measurement `z` with independent covariance `r`, its covariance, and the
    /// squared Mahalanobis distance (`None` if the covariance is singular).
    pub(crate) fn innovation(
        &self,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Option<(Vector2<f64>, Matrix2<f64>, f64)> {
        let h = h();
        let y = z - h * self.x;
        let s = h * self.p * h.transpose() + r;
        let s_inv = s.try_inverse()?;
        let d2 = (y.transpose() * s_inv * y)[(0, 0)];
        d2.is_finite().then_some((y, s, d2))
    }

    /// The Kalman update with `z` (covariance `r`, independent), Joseph form.
    pub(crate) fn update(&mut self, z: &Vector2<f64>, r: &Matrix2<f64>) -> bool {
        let Some((y, s, _)) = self.innovation(z, r) else {
            return false;
        };
        let Some(s_inv) = s.try_inverse() else {
            return false;
        };
        let h = h();
        let k = self.p * h.transpose() * s_inv;
        self.x += k * y;
        let i_kh = Cov::identity() - k * h;
        let p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
        self.p = (p + p.transpose()) * 0.5;
        true
    }

    /// Position (N, E), m.
    pub(crate) fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x[0], self.x[1])
    }

    /// Velocity (N, E), m/s.
    pub(crate) fn velocity(&self) -> Vector2<f64> {
        Vector2::new(self.x[2], self.x[3])
    }

    /// Position covariance, m².
    pub(crate) fn position_cov(&self) -> Matrix2<f64> {
        self.p.fixed_view::<2, 2>(0, 0).into_owned()
    }

    /// Velocity covariance, m²/s².
    pub(crate) fn velocity_cov(&self) -> Matrix2<f64> {
        self.p.fixed_view::<2, 2>(2, 2).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_innovation_of_a_fresh_track_is_only_the_independent_part() {
        // p + b is known to r: the common part cancels in H P Hᵀ.
        let r = Matrix2::new(4.0, 1.0, 1.0, 9.0);
        let c = Matrix2::new(100.0, 20.0, 20.0, 50.0);
        let f = CvBiasFilter::start(Vector2::new(10.0, -5.0), &r, &c, 10.0);
        let (_, s, _) = f.innovation(&Vector2::new(10.0, -5.0), &Matrix2::zeros()).unwrap();
        assert!((s - r).norm() < 1e-9, "{s}");
        assert!((f.position_cov() - (r + c)).norm() < 1e-9);
    }

    #[test]
    fn a_stationary_bias_keeps_its_covariance_through_prediction() {
        let c = Matrix2::new(100.0, 20.0, 20.0, 50.0);
        let f = CvBiasFilter::start(Vector2::zeros(), &Matrix2::identity(), &c, 1.0);
        let g = f.predicted(37.0, 0.0, 80.0, &c);
        let pbb = g.p.fixed_view::<2, 2>(4, 4).into_owned();
        assert!((pbb - c).norm() < 1e-9, "{pbb}");
        // The p–b cross term decays with φ.
        let phi = (-37.0_f64 / 80.0).exp();
        assert!((g.p[(0, 4)] + c[(0, 0)] * phi).abs() < 1e-9);
    }
}

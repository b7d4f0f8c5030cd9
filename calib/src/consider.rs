//! Consider parameters: the covariance of an adjustment that holds some parameters fixed at
//! values that are themselves only known to a prior tolerance.
//!
//! A parameter the adjustment cannot determine (the elevation encoder zero offset turns about
//! the same axis as the boresight pitch) or that the user fixes (a lever arm measured with a
//! tape) stays at its starting value `c₀`. Its error `δc = c₀ − c_true` (prior covariance
//! `C_c`, from [`crate::PriorSigmas`]) does not vanish: the free parameters absorb part of it.
//! For the linearised problem with normalised Jacobians `Jₓ` (free) and `J_c` (fixed) and
//! weights `W`, the free estimate is
//!
//! `x̂ − x = (noise) + S·δc`,  `S = −(JₓᵀWJₓ)⁻¹ JₓᵀWJ_c`,
//!
//! so the honest ("consider") covariance of the free and fixed parameters together is
//!
//! `[ Pₓ + S C_c Sᵀ   S C_c ]`
//! `[ C_c Sᵀ          C_c   ]`
//!
//! with `Pₓ` the adjustment's own covariance (white cofactor × σ₀², or the Gauss–Markov
//! sandwich of [`crate::correlated`]): the fixed parameter keeps its prior σ, and its
//! correlation with what absorbed it (near +1 for an elevation zero offset and the boresight
//! pitch, which turn about the same axis) says that their combination is known far better
//! than either. Adding the prior σ to
//! the fixed parameter alone would count its error twice.
//!
//! In the bundle adjustment `x` is every reduced unknown (free globals and point coordinates)
//! and the exposure corrections are eliminated exactly (Schur complement), so
//! `(JₓᵀWJₓ)⁻¹` is the reduced inverse and `JₓᵀWJ_c` the reduced matrix's block between the
//! reduced unknowns and the fixed parameters, with the fixed parameters appended as if free
//! ([`Problem::consider_sensitivity`]). The estimate is unchanged.

use nalgebra::DMatrix;

use crate::adjust::{Problem, State};
use crate::error::CalibError;

/// Sensitivity `S = −N⁻¹ N_xc` of the free estimate to the fixed parameters: `n_xx_inv` is
/// the inverse normal matrix of the free unknowns (n×n), `n_xc` their normal block with the
/// fixed ones (n×k).
pub fn sensitivity(n_xx_inv: &DMatrix<f64>, n_xc: &DMatrix<f64>) -> DMatrix<f64> {
    -(n_xx_inv * n_xc)
}

/// The consider covariance of the free (first n) and fixed (last k) parameters together, from
/// the free parameters' own covariance `p_x` (n×n), the sensitivity `s` (n×k, [`sensitivity`])
/// and the fixed parameters' prior covariance `c_c` (k×k).
pub fn consider_covariance(
    p_x: &DMatrix<f64>,
    s: &DMatrix<f64>,
    c_c: &DMatrix<f64>,
) -> DMatrix<f64> {
    let (n, k) = (p_x.nrows(), c_c.nrows());
    let sc = s * c_c;
    let mut out = DMatrix::<f64>::zeros(n + k, n + k);
    out.view_mut((0, 0), (n, n)).copy_from(&(p_x + &sc * s.transpose()));
    out.view_mut((0, n), (n, k)).copy_from(&sc);
    out.view_mut((n, 0), (k, n)).copy_from(&sc.transpose());
    out.view_mut((n, n), (k, k)).copy_from(c_c);
    out
}

impl Problem {
    /// The sensitivity of every reduced unknown (free globals, then point coordinates: the
    /// layout of `q`) to the fixed parameters `consider` (full-vector indices), at the state
    /// `s`; `q` is the white reduced inverse ([`Problem::reduced_inverse`]). Built by appending
    /// the fixed parameters to the free ones and taking the reduced matrix's cross block.
    pub(crate) fn consider_sensitivity(
        &self,
        s: &State,
        q: &DMatrix<f64>,
        consider: &[usize],
    ) -> Result<DMatrix<f64>, CalibError> {
        let ng = self.n_globals();
        let nc = consider.len();
        let mut p = self.clone();
        for (k, &f) in consider.iter().enumerate() {
            if p.free_of_full.get(f).is_none_or(|g| g.is_some()) {
                return Err(CalibError::Input(format!("consider parameter {f} is free")));
            }
            p.free.push(f);
            p.free_of_full[f] = Some(ng + k);
        }
        let (m, _) = p.reduced_matrix(s)?;
        let ny = q.nrows();
        let y_of = |j: usize| if j < ng { j } else { j + nc };
        let n_yc = DMatrix::from_fn(ny, nc, |i, k| m[(y_of(i), ng + k)]);
        Ok(sensitivity(q, &n_yc))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use rand_distr::{Distribution, StandardNormal};

    fn n01(rng: &mut StdRng) -> f64 {
        StandardNormal.sample(rng)
    }

    /// Brute force: a small linear problem `y = Jₓx + J_c c + e` where `c` is held at `c₀`
    /// while the truth is `c₀ − δc`, `δc ~ N(0, C_c)`. Over many draws the sample covariance of
    /// (x̂ − x, δc) must be the consider covariance, and the plain `Pₓ` must fall short.
    #[test]
    fn consider_covariance_matches_monte_carlo_of_a_linear_problem() {
        let mut rng = StdRng::seed_from_u64(12);
        let (m, n, k) = (14, 4, 2);
        let jx = DMatrix::from_fn(m, n, |_, _| n01(&mut rng));
        // The fixed parameters share directions with the free ones (as an elevation zero
        // offset shares the boresight pitch's): the first column of J_c is nearly Jₓ's first.
        let mut jc = DMatrix::from_fn(m, k, |_, _| 0.3 * n01(&mut rng));
        for r in 0..m {
            jc[(r, 0)] += jx[(r, 0)];
        }
        let sigma_e: Vec<f64> = (0..m).map(|r| 0.5 + 0.1 * r as f64).collect();
        let w = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            m,
            sigma_e.iter().map(|s| 1.0 / (s * s)),
        ));
        let c_c = DMatrix::from_row_slice(k, k, &[0.8, 0.2, 0.2, 0.5]);
        let l_c = c_c.clone().cholesky().unwrap().l();
        let n_inv = (jx.transpose() * &w * &jx).try_inverse().unwrap();
        let s = sensitivity(&n_inv, &(jx.transpose() * &w * &jc));
        let full = consider_covariance(&n_inv, &s, &c_c);
        let x_true = nalgebra::DVector::from_iterator(n, (0..n).map(|i| i as f64 - 1.5));
        let c0 = nalgebra::DVector::from_element(k, 0.7);
        let draws = 40_000;
        let mut acc = DMatrix::<f64>::zeros(n + k, n + k);
        let mut rng = StdRng::seed_from_u64(99);
        for _ in 0..draws {
            let z = nalgebra::DVector::from_fn(k, |_, _| n01(&mut rng));
            let dc = &l_c * z;
            let c_true = &c0 - &dc;
            let e = nalgebra::DVector::from_fn(m, |r, _| sigma_e[r] * n01(&mut rng));
            let y = &jx * &x_true + &jc * &c_true + e;
            // The adjustment with c held at c₀.
            let x_hat = &n_inv * (jx.transpose() * &w * (y - &jc * &c0));
            let err = nalgebra::DVector::from_iterator(
                n + k,
                (&x_hat - &x_true).iter().chain(dc.iter()).copied(),
            );
            acc += &err * err.transpose();
        }
        acc /= f64::from(draws);
        // Sampling error of a covariance entry: √((σᵢ²σⱼ² + σᵢⱼ²)/draws), ≤ 1.5 % of σᵢσⱼ here.
        for i in 0..n + k {
            for j in 0..n + k {
                let scale = (full[(i, i)] * full[(j, j)]).sqrt();
                let d = (acc[(i, j)] - full[(i, j)]) / scale;
                assert!(
                    d.abs() < 0.04,
                    "({i},{j}): MC {} vs consider {}",
                    acc[(i, j)],
                    full[(i, j)]
                );
            }
        }
        // The plain covariance misses the fixed parameter's share: x₀ by far.
        assert!(acc[(0, 0)] > 3.0 * n_inv[(0, 0)], "{} vs {}", acc[(0, 0)], n_inv[(0, 0)]);
    }
}

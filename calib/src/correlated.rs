//! Honest covariance when the POS errors are time-correlated (first-order Gauss–Markov).
//!
//! The adjustment weights the POS pose observations as if their errors, after the drift model,
//! were white (independent per exposure). A real POS error is a Gauss–Markov process with a
//! correlation time τ of about a minute, so neighbouring exposures share most of their error and
//! the white cofactor matrix `Q = N⁻¹` is too optimistic by roughly √(exposures per τ) for the
//! parameters the POS attitude pins down (boresight, focal length).
//!
//! The estimator stays the white-weighted one (consistent, and cheap thanks to the Schur
//! reduction); its *true* covariance is the sandwich
//!
//! `Cov = N⁻¹ Jᵀ W Σ W J N⁻¹`,
//!
//! with `Σ` the covariance of the observation errors. In normalised rows (`Jₙ = W^½ J`) the
//! middle matrix is `Jₙᵀ C Jₙ` with `C` the correlation matrix of the normalised errors:
//! * image and control-point rows: white, `C = I` (as weighted);
//! * POS rows of component `k` (N, E, D, rotation about body x, y, z): the GM correlation
//!   `C_ij = exp(−|tᵢ − tⱼ|/τ_k)` between exposures (all exposures of the flight in time
//!   order, strips included: the process does not restart at a strip), the σ used for the
//!   weights taken as the process's steady-state σ;
//! * the drift-constant priors: error-free. Under the GM model the bias over the flight *is* the
//!   process's slow part, already in the POS rows; the constants' prior is a regulariser (prior
//!   mean 0 = the truth of a pure GM error) and adds no error of its own.
//!
//! Writing `C = I + (C − I)`, the reduced block (globals and points, `y`) is
//!
//! `Cov_yy = Q_yy + Σ_k Σ_{i≠j} C_ij b_i b_jᵀ − Σ_priors b_p b_pᵀ`,  `b_i = (N⁻¹ Jₙ,ᵢᵀ)_y`,
//!
//! where `b_i` for the POS row of exposure `e`, component `k`, is
//! `(1/σ)·(Q_y,δe[:, k] + Q_y,c[:, k] + t_e·Q_y,r[:, k])` with `Q_y,δe = −Q_yy[:, red] B_eᵀ A_e⁻¹`
//! from the Schur blocks. The double sum over exposure pairs is an exponential kernel, so it is
//! accumulated in one pass in time order: `s_i = φ_i (s_{i−1} + b_{i−1})` with
//! `φ_i = exp(−(tᵢ − tᵢ₋₁)/τ)` gives `Σ_{j<i} C_ij b_j`, and `Σ_i (b_i s_iᵀ + s_i b_iᵀ)` is the
//! pair sum — O(exposures · n²) for `n` reduced unknowns, no exposure-pair loop.

use nalgebra::{DMatrix, DVector};

use crate::adjust::{Problem, State};
use crate::error::CalibError;
use crate::params::{N_DRIFT, N_SYSTEM};

impl Problem {
    /// The cofactor matrix of the globals and point unknowns (same layout as
    /// [`Problem::reduced_inverse`]'s `q`) for Gauss–Markov POS errors with the problem's
    /// correlation times; `q` itself when the POS errors are modelled as white.
    pub(crate) fn correlated_cofactor(
        &self,
        s: &State,
        q: &DMatrix<f64>,
    ) -> Result<DMatrix<f64>, CalibError> {
        let Some(tau) = self.pos_tau_s else {
            return Ok(q.clone());
        };
        let nm = self.build(s)?;
        let n = q.nrows();
        let mut order: Vec<usize> = (0..self.exps.len()).collect();
        order.sort_by_key(|&i| self.exps[i].mid_gps_ns);
        let mut cov = q.clone();
        // Σ_{j<i} C_ij b_j per component, and the previous exposure's b and time.
        let mut run: [DVector<f64>; 6] = std::array::from_fn(|_| DVector::zeros(n));
        let mut prev: [DVector<f64>; 6] = std::array::from_fn(|_| DVector::zeros(n));
        let mut prev_t: Option<i64> = None;
        for &i in &order {
            let e = &self.exps[i];
            let (a, b, red, _) = &nm.blocks[i];
            let ainv = a
                .cholesky()
                .ok_or_else(|| CalibError::Singular("an exposure's pose".into()))?
                .inverse();
            let ainv = DMatrix::from_fn(6, 6, |r, c| ainv[(r, c)]);
            let q_red = q.select_columns(red.iter());
            let q_yd = -(q_red * (b.transpose() * ainv)); // n × 6
            let o = N_SYSTEM + N_DRIFT * e.group;
            let has_drift = e.group < self.n_drift_groups;
            let dt_s = prev_t.map(|t| (e.mid_gps_ns - t) as f64 * 1e-9);
            for k in 0..6 {
                let mut bk = q_yd.column(k).into_owned();
                if has_drift {
                    if let Some(g) = self.free_of_full[o + k] {
                        bk += q.column(g);
                    }
                    if let Some(g) = self.free_of_full[o + 6 + k] {
                        bk += q.column(g) * e.t_s;
                    }
                }
                bk *= e.inv_sigma[k];
                if let Some(dt) = dt_s {
                    let phi = if tau[k] > 0.0 { (-dt / tau[k]).exp() } else { 0.0 };
                    run[k] += &prev[k];
                    run[k] *= phi;
                    cov.ger(1.0, &bk, &run[k], 1.0);
                    cov.ger(1.0, &run[k], &bk, 1.0);
                }
                prev[k] = bk;
            }
            prev_t = Some(e.mid_gps_ns);
        }
        for &(g, _, is) in &self.priors {
            let bp = q.column(g) * is;
            cov.ger(-1.0, &bp, &bp, 1.0);
        }
        Ok(cov)
    }
}

impl Problem {
    /// The image observations' share of the cofactor matrix of the globals and point unknowns,
    /// `Σ_img b_i b_iᵀ` with `b_i = (N⁻¹ Jₙ,ᵢᵀ)_y` (same layout as `q`): the part of the
    /// covariance that scales with the pixel σ. Per exposure the image rows' local normal
    /// matrix `M_e` maps through `Q_y,local = [Q_y,δe | Q_y,red] = Q_y,red·T_e` with
    /// `T_e = [−B_eᵀA_e⁻¹ | I]`, so the sum is `q·G·q` with `G = Σ_e T_e M_e T_eᵀ` scattered
    /// onto the exposure's reduced columns — O(l²) per exposure, one n³ product at the end.
    pub(crate) fn image_cofactor(
        &self,
        s: &State,
        q: &DMatrix<f64>,
    ) -> Result<DMatrix<f64>, CalibError> {
        let nm = self.build(s)?;
        let n = q.nrows();
        let mut g = DMatrix::<f64>::zeros(n, n);
        for ((a, b, red, _), rows) in nm.blocks.iter().zip(&nm.rows) {
            if rows.is_empty() {
                continue;
            }
            let l = red.len();
            let mut m = DMatrix::<f64>::zeros(6 + l, 6 + l);
            for (_, cols, map) in rows {
                for (ca, &ma) in cols.iter().zip(map) {
                    for (cb, &mb) in cols.iter().zip(map) {
                        m[(ma, mb)] += ca[0] * cb[0] + ca[1] * cb[1];
                    }
                }
            }
            let ainv = a
                .cholesky()
                .ok_or_else(|| CalibError::Singular("an exposure's pose".into()))?
                .inverse();
            let ainv = DMatrix::from_fn(6, 6, |r, c| ainv[(r, c)]);
            let mut t = DMatrix::<f64>::zeros(l, 6 + l);
            t.columns_mut(0, 6).copy_from(&(-(b.transpose() * ainv)));
            t.columns_mut(6, l).fill_with_identity();
            let ge = &t * m * t.transpose();
            for (i, &ri) in red.iter().enumerate() {
                for (j, &rj) in red.iter().enumerate() {
                    g[(ri, rj)] += ge[(i, j)];
                }
            }
        }
        Ok(q * g * q)
    }
}

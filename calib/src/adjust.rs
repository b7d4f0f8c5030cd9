//! The Schur-reduced Levenberg–Marquardt bundle adjustment.
//!
//! # Unknowns
//! * per exposure `δᵢ` (6): correction of the reported POS pose — position along local NED (m)
//!   and a small rotation about the body axes (rad): `p = p_rep + R_ecef←ned·δp`,
//!   `R_ned←body = R_rep · exp([δθ]×)`;
//! * per control/tie point `dX` (3, ECEF m);
//! * the free global parameters ([`crate::params`]): chain, interior orientation, drift.
//!
//! # Observations (each residual is divided by its σ)
//! * image point: `uv(δᵢ, globals, X) − uv_obs` (σ = the observation's pixel σ);
//! * POS pose: `δᵢ + c_g + r_g·(tᵢ − t_g)` (σ = the POS σ): the reported pose is the truth plus
//!   the drift `c + r·t` plus noise, so the correction undoes both (eqs. 4–9); the noise is
//!   weighted as white (see the covariance below for time-correlated noise);
//! * control point: `R_enu←ecef (X − X_surveyed)` (σ = the survey σ per axis).
//!
//! # Solution
//! The normal matrix is block-arrow shaped; the exposure blocks (6×6) are eliminated exactly
//! (Schur complement) and the reduced system over the points and globals (dense, size
//! `3·points + globals`) is solved by Cholesky. Levenberg–Marquardt damping multiplies the
//! diagonal by `1 + λ`; a step is taken only if it lowers the cost. Before each Cholesky the
//! reduced matrix is Jacobi-scaled to unit diagonal (the parameters span px, m, rad and r⁶
//! coefficients).
//!
//! Jacobians: the chain part (`body_from_cam`, perspective-centre offset, and their derivatives
//! w.r.t. boresight, lever arm and encoder zeros) is evaluated once per distinct gimbal setting
//! by central differences of georef's [`georef::chain::KinematicChain`] — so the adjustment
//! uses exactly the daemon's chain — and composed analytically with the POS pose and `δᵢ`; the
//! projection's Jacobian is analytic ([`crate::project`], checked against finite differences).
//!
//! The covariance of the globals and points is the inverse of the reduced (Schur) matrix at
//! the solution, scaled by σ₀² on request — for white POS errors. With
//! [`crate::CalibOptions::pos_correlation_time_s`] the POS errors are first-order Gauss–Markov
//! and the covariance is the estimator's true (sandwich) one, [`crate::correlated`].

use std::collections::HashMap;

use georef::chain::{ChainConfig, KinematicChain, PosPose};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, SMatrix, UnitQuaternion, Vector3, Vector6};

use crate::error::CalibError;
use crate::params::{self, Intrinsics, N_CHAIN, N_DRIFT, N_SYSTEM};
use crate::project::{project, project_with_jacobian};

/// An exposure as the solver sees it.
#[derive(Debug, Clone)]
pub(crate) struct Exp {
    pub pos: PosPose,
    pub gimbal: georef::chain::GimbalAngles,
    pub inv_sigma: [f64; 6],
    pub group: usize,
    pub t_s: f64,
    /// Mid-exposure GPS time (ns): the POS error correlation's time variable.
    pub mid_gps_ns: i64,
    pub obs: Vec<usize>,
    /// Interior orientation (zoom step) index: 0 = the system's interior (full 8–15), k > 0 =
    /// the k-th extra block ([`Problem::intr_full`]).
    pub step: usize,
}

/// A ground point as the solver sees it.
#[derive(Debug, Clone)]
pub(crate) struct Pt {
    pub x0: Vector3<f64>,
    /// Offset of its 3 unknowns in the reduced vector, `None` when held fixed.
    pub unknown: Option<usize>,
    /// `R_enu←ecef` at the point and 1/σ per ENU axis (control points), `None` for tie points.
    pub prior: Option<(Matrix3<f64>, [f64; 3])>,
}

/// An image observation as the solver sees it.
#[derive(Debug, Clone)]
pub(crate) struct Ob {
    pub exp: usize,
    pub pt: usize,
    pub uv: [f64; 2],
    pub inv_sigma: f64,
    pub active: bool,
    /// Robust weight (1 in the final least-squares solution).
    pub weight: f64,
}

/// The prepared problem.
#[derive(Debug, Clone)]
pub(crate) struct Problem {
    pub chain: ChainConfig,
    pub width_px: u32,
    pub height_px: u32,
    pub exps: Vec<Exp>,
    pub pts: Vec<Pt>,
    pub obs: Vec<Ob>,
    pub free: Vec<usize>,
    pub free_of_full: Vec<Option<usize>>,
    pub n_point_unknowns: usize,
    /// A priori observations of free globals: (free index, value, 1/σ) — the drift constants'
    /// prior (the POS bias σ).
    pub priors: Vec<(usize, f64, f64)>,
    /// Correlation time (s) of the POS errors per component (N, E, D, body x, y, z), `None` =
    /// white; used by [`crate::correlated`] for the covariance.
    pub pos_tau_s: Option<[f64; 6]>,
    /// Number of drift groups (their 12 parameters follow the system parameters).
    pub n_drift_groups: usize,
    /// Zoom position of each interior orientation block (empty: one interior, unnamed by
    /// position); the blocks of steps 1… follow the drift groups.
    pub step_positions: Vec<u16>,
}

/// The estimated state.
#[derive(Debug, Clone)]
pub(crate) struct State {
    pub full: Vec<f64>,
    pub points: Vec<Vector3<f64>>,
    pub delta: Vec<Vector6<f64>>,
}

/// Camera pose of one exposure: centre (ECEF) and `cam_from_ecef`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pose {
    pub c: Vector3<f64>,
    pub cam_from_ecef: Matrix3<f64>,
}

/// Finite-difference steps of the chain parameters (boresight rad, lever arm m, zeros rad).
const CHAIN_STEPS: [f64; N_CHAIN] = [1e-6, 1e-6, 1e-6, 1e-3, 1e-3, 1e-3, 1e-6, 1e-6];

/// The chain in POS body axes for one gimbal setting: `body_from_cam`, the perspective-centre
/// offset (body axes) and their derivatives w.r.t. the chain parameters (rotation as a
/// left-multiplied rotation vector in body axes).
#[derive(Debug, Clone, Copy)]
pub(crate) struct BodyFrame {
    pub body_from_cam: Matrix3<f64>,
    pub offset: Vector3<f64>,
    pub d_rot: [Vector3<f64>; N_CHAIN],
    pub d_offset: [Vector3<f64>; N_CHAIN],
}

type GimbalKey = (u64, u64);

fn gimbal_key(g: &georef::chain::GimbalAngles) -> GimbalKey {
    (g.azimuth_rad.to_bits(), g.elevation_rad.to_bits())
}

impl Problem {
    pub(crate) fn n_globals(&self) -> usize {
        self.free.len()
    }

    /// Full-vector index of interior parameter `k` (0 = f, 1–2 = x0 y0, 3–7 = k1 k2 k3 p1 p2)
    /// of interior block `step`.
    pub(crate) fn intr_full(&self, step: usize, k: usize) -> usize {
        params::interior_index(self.n_drift_groups, step, k)
    }

    /// The intrinsics of interior block `step` from the full vector.
    pub(crate) fn intrinsics(&self, full: &[f64], step: usize) -> Intrinsics {
        let v: [f64; params::N_INTERIOR] = std::array::from_fn(|k| full[self.intr_full(step, k)]);
        Intrinsics::from_interior(&v, self.width_px, self.height_px)
    }

    /// Intrinsics of every interior block.
    pub(crate) fn all_intrinsics(&self, full: &[f64]) -> Vec<Intrinsics> {
        (0..self.step_positions.len().max(1)).map(|st| self.intrinsics(full, st)).collect()
    }

    /// Name and report unit of full parameter `f` (interior names carry `@0xPPPP`, the zoom
    /// position of their block, when there are zoom steps).
    pub(crate) fn name_and_unit(&self, f: usize) -> (String, &'static str) {
        params::name_and_unit_steps(f, self.n_drift_groups, &self.step_positions)
    }

    fn n_reduced(&self) -> usize {
        self.free.len() + self.n_point_unknowns
    }

    fn chain_for(&self, full: &[f64]) -> Result<KinematicChain, CalibError> {
        KinematicChain::from_config(&params::chain_with(&self.chain, full))
            .map_err(CalibError::Chain)
    }

    /// Body-frame chain of every distinct gimbal setting, evaluated through georef's
    /// [`KinematicChain`] at a reference POS pose (identity attitude at lat = lon = 0, origin),
    /// so the adjustment uses exactly the daemon's chain. Derivatives by central differences.
    fn body_frames(
        &self,
        full: &[f64],
        derivatives: bool,
    ) -> Result<HashMap<GimbalKey, BodyFrame>, CalibError> {
        let reference = PosPose {
            position_ecef_m: Vector3::zeros(),
            lat_rad: 0.0,
            lon_rad: 0.0,
            ned_from_body: UnitQuaternion::identity(),
        };
        let m_t = reference.ecef_from_ned().inverse();
        let eval = |chain: &KinematicChain, g| {
            let p = chain.camera_pose(&reference, g);
            (m_t * p.position_ecef_m, m_t * p.ecef_from_cam.to_rotation_matrix())
        };
        let chain = self.chain_for(full)?;
        let perturbed: Vec<(KinematicChain, KinematicChain)> = if derivatives {
            (0..N_CHAIN)
                .map(|k| {
                    let mut a = full.to_vec();
                    let mut b = full.to_vec();
                    a[k] += CHAIN_STEPS[k];
                    b[k] -= CHAIN_STEPS[k];
                    Ok((self.chain_for(&a)?, self.chain_for(&b)?))
                })
                .collect::<Result<_, CalibError>>()?
        } else {
            Vec::new()
        };
        let mut out = HashMap::new();
        for e in &self.exps {
            let key = gimbal_key(&e.gimbal);
            if out.contains_key(&key) {
                continue;
            }
            let (offset, rot) = eval(&chain, &e.gimbal);
            let mut bf = BodyFrame {
                body_from_cam: *rot.matrix(),
                offset,
                d_rot: [Vector3::zeros(); N_CHAIN],
                d_offset: [Vector3::zeros(); N_CHAIN],
            };
            for (k, (a, b)) in perturbed.iter().enumerate() {
                let (oa, ra) = eval(a, &e.gimbal);
                let (ob, rb) = eval(b, &e.gimbal);
                let h2 = 2.0 * CHAIN_STEPS[k];
                bf.d_offset[k] = (oa - ob) / h2;
                bf.d_rot[k] = (ra * rb.inverse()).scaled_axis() / h2;
            }
            out.insert(key, bf);
        }
        Ok(out)
    }

    /// `ecef_from_body` of the corrected POS attitude.
    fn ecef_from_body(e: &Exp, delta: &Vector6<f64>) -> Matrix3<f64> {
        let r = e.pos.ned_from_body
            * UnitQuaternion::from_scaled_axis(Vector3::new(delta[3], delta[4], delta[5]));
        e.pos.ecef_from_ned().matrix() * r.to_rotation_matrix().matrix()
    }

    fn pose_from(e: &Exp, delta: &Vector6<f64>, bf: &BodyFrame) -> (Pose, Matrix3<f64>) {
        let a = Self::ecef_from_body(e, delta);
        let shift = e.pos.ecef_from_ned().matrix() * Vector3::new(delta[0], delta[1], delta[2]);
        let c = e.pos.position_ecef_m + shift + a * bf.offset;
        (Pose { c, cam_from_ecef: (a * bf.body_from_cam).transpose() }, a)
    }

    /// Pose of every exposure at the state.
    pub(crate) fn poses(&self, s: &State) -> Result<Vec<Pose>, CalibError> {
        let frames = self.body_frames(&s.full, false)?;
        Ok(self
            .exps
            .iter()
            .zip(&s.delta)
            .map(|(e, d)| Self::pose_from(e, d, &frames[&gimbal_key(&e.gimbal)]).0)
            .collect())
    }

    /// Pose and its 6×14 Jacobian (dC ECEF, dψ ECEF) w.r.t. (δ, chain parameters). The
    /// attitude columns of δθ use `∂ψ/∂δθ = R_ecef←body` (the right Jacobian of exp at the
    /// small δθ taken as identity, a relative error of |δθ|/2 ≈ 1e-4).
    fn pose_jacobian(
        &self,
        s: &State,
        i: usize,
        frames: &HashMap<GimbalKey, BodyFrame>,
    ) -> (Pose, SMatrix<f64, 6, 14>) {
        let e = &self.exps[i];
        let bf = &frames[&gimbal_key(&e.gimbal)];
        let (pose, a) = Self::pose_from(e, &s.delta[i], bf);
        let en = *e.pos.ecef_from_ned().matrix();
        let o = a * bf.offset;
        let skew_o = Matrix3::new(0.0, -o.z, o.y, o.z, 0.0, -o.x, -o.y, o.x, 0.0);
        let mut j = SMatrix::<f64, 6, 14>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&en);
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew_o * a));
        j.fixed_view_mut::<3, 3>(3, 3).copy_from(&a);
        for k in 0..N_CHAIN {
            j.fixed_view_mut::<3, 1>(0, 6 + k).copy_from(&(a * bf.d_offset[k]));
            j.fixed_view_mut::<3, 1>(3, 6 + k).copy_from(&(a * bf.d_rot[k]));
        }
        (pose, j)
    }

    /// Drift value (6) for exposure `e` from the full vector.
    pub(crate) fn drift(&self, full: &[f64], e: &Exp) -> Vector6<f64> {
        let o = N_SYSTEM + N_DRIFT * e.group;
        if e.group >= self.n_drift_groups {
            return Vector6::zeros();
        }
        Vector6::from_fn(|k, _| full[o + k] + full[o + 6 + k] * e.t_s)
    }

    /// Image residual (model − observation)/σ, unweighted; `None` behind the camera.
    pub(crate) fn image_residual(
        &self,
        s: &State,
        poses: &[Pose],
        k: &[Intrinsics],
        o: &Ob,
    ) -> Option<[f64; 2]> {
        let k = &k[self.exps[o.exp].step];
        let p = &poses[o.exp];
        let uv = project(k, &p.c, &p.cam_from_ecef, &s.points[o.pt])?;
        Some([(uv[0] - o.uv[0]) * o.inv_sigma, (uv[1] - o.uv[1]) * o.inv_sigma])
    }

    /// Weighted cost Σ w·e² over all active observations plus the priors.
    pub(crate) fn cost(&self, s: &State) -> Result<f64, CalibError> {
        let poses = self.poses(s)?;
        let k = self.all_intrinsics(&s.full);
        let mut c = 0.0;
        for o in self.obs.iter().filter(|o| o.active) {
            let Some(e) = self.image_residual(s, &poses, &k, o) else {
                return Ok(f64::INFINITY);
            };
            c += o.weight * (e[0] * e[0] + e[1] * e[1]);
        }
        for (e, d) in self.exps.iter().zip(&s.delta) {
            let r = d + self.drift(&s.full, e);
            for k in 0..6 {
                c += (r[k] * e.inv_sigma[k]).powi(2);
            }
        }
        for (p, x) in self.pts.iter().zip(&s.points) {
            if let Some((r, is)) = &p.prior {
                let d = r * (x - p.x0);
                for k in 0..3 {
                    c += (d[k] * is[k]).powi(2);
                }
            }
        }
        for &(g, x0, is) in &self.priors {
            c += ((s.full[self.free[g]] - x0) * is).powi(2);
        }
        Ok(c)
    }
}

/// One exposure's normal-equation block: A (6×6), B (6×L) with its reduced column indices,
/// g_x (6).
pub(crate) type ExposureBlock = (Matrix6<f64>, DMatrix<f64>, Vec<usize>, Vector6<f64>);

/// One image observation's compact normalised Jacobian: (observation index, columns, map).
type ObsRow = (usize, Vec<[f64; 2]>, Vec<usize>);

/// Normal-equation pieces at one linearisation point (undamped).
pub(crate) struct Normals {
    /// Per exposure blocks.
    pub blocks: Vec<ExposureBlock>,
    /// Per exposure: (observation index, normalised Jacobian columns, local column map) of
    /// every active image observation (local index 0..6 = δᵢ, 6.. = the block's `red`).
    pub rows: Vec<Vec<ObsRow>>,
    /// Reduced block C (n×n) and g_y.
    c: DMatrix<f64>,
    g: DVector<f64>,
}

/// Adds `wᵀw`-style contributions of one residual row set (`rows` × `cols` compact Jacobian `j`
/// with residual `e`) into a dense local system with column map `map`.
fn accumulate<const R: usize>(
    n: &mut DMatrix<f64>,
    g: &mut DVector<f64>,
    j: &[[f64; R]],
    map: &[usize],
    e: &[f64; R],
) {
    for (a, ja) in j.iter().enumerate() {
        let ia = map[a];
        let mut ge = 0.0;
        for r in 0..R {
            ge += ja[r] * e[r];
        }
        g[ia] -= ge;
        for (b, jb) in j.iter().enumerate().skip(a) {
            let ib = map[b];
            let mut v = 0.0;
            for r in 0..R {
                v += ja[r] * jb[r];
            }
            n[(ia, ib)] += v;
            if ia != ib {
                n[(ib, ia)] += v;
            }
        }
    }
}

/// Jacobi scaling `D^{-1/2}·S·D^{-1/2}` (unit diagonal) before Cholesky: the parameters span
/// many orders of magnitude (px, m, rad, r⁶ coefficients).
fn jacobi(s: &mut DMatrix<f64>) -> Option<DVector<f64>> {
    let n = s.nrows();
    let d = DVector::from_iterator(n, (0..n).map(|i| s[(i, i)]));
    if d.iter().any(|&v| v.is_nan() || v <= 0.0 || v.is_infinite()) {
        return None;
    }
    let inv = d.map(|v| 1.0 / v.sqrt());
    for j in 0..n {
        for i in 0..n {
            s[(i, j)] *= inv[i] * inv[j];
        }
    }
    Some(inv)
}

fn scaled_solve(mut s: DMatrix<f64>, rhs: &DVector<f64>) -> Option<DVector<f64>> {
    let inv = jacobi(&mut s)?;
    let x = s.cholesky()?.solve(&rhs.component_mul(&inv));
    Some(x.component_mul(&inv))
}

fn scaled_inverse(mut s: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let inv = jacobi(&mut s)?;
    let mut q = s.cholesky()?.inverse();
    let n = q.nrows();
    for j in 0..n {
        for i in 0..n {
            q[(i, j)] *= inv[i] * inv[j];
        }
    }
    Some(q)
}

impl Problem {
    pub(crate) fn build(&self, s: &State) -> Result<Normals, CalibError> {
        let ng = self.n_globals();
        let n = self.n_reduced();
        let k_all = self.all_intrinsics(&s.full);
        let mut c = DMatrix::<f64>::zeros(n, n);
        let mut gy = DVector::<f64>::zeros(n);
        let mut blocks = Vec::with_capacity(self.exps.len());
        let mut rows_all = Vec::with_capacity(self.exps.len());
        // Free global indices of the chain (full 0..8) and intrinsics (full 8..16).
        let chain_cols: Vec<(usize, usize)> =
            (0..N_CHAIN).filter_map(|f| self.free_of_full[f].map(|g| (f, g))).collect();
        // Per interior block: (interior parameter 0..8, free global index).
        let intr_cols_of: Vec<Vec<(usize, usize)>> = (0..k_all.len())
            .map(|st| {
                (0..params::N_INTERIOR)
                    .filter_map(|k| self.free_of_full[self.intr_full(st, k)].map(|g| (k, g)))
                    .collect()
            })
            .collect();
        let frames = self.body_frames(&s.full, true)?;
        for (i, e) in self.exps.iter().enumerate() {
            let (pose, jp) = self.pose_jacobian(s, i, &frames);
            let k = &k_all[e.step];
            let intr_cols = &intr_cols_of[e.step];
            // Local index space: 0..6 = δᵢ, then the reduced columns touched.
            let mut red: Vec<usize> = (0..ng).collect();
            for &oi in &e.obs {
                let o = &self.obs[oi];
                if let (true, Some(u)) = (o.active, self.pts[o.pt].unknown)
                    && !red.contains(&(ng + u))
                {
                    red.extend([ng + u, ng + u + 1, ng + u + 2]);
                }
            }
            let l = red.len();
            let mut rows: Vec<ObsRow> = Vec::new();
            let mut nl = DMatrix::<f64>::zeros(6 + l, 6 + l);
            let mut gl = DVector::<f64>::zeros(6 + l);
            let local_of = |r: usize| 6 + red.iter().position(|&x| x == r).unwrap_or(0);
            for &oi in &e.obs {
                let o = &self.obs[oi];
                if !o.active {
                    continue;
                }
                let x = &s.points[o.pt];
                let pj =
                    project_with_jacobian(k, &pose.c, &pose.cam_from_ecef, x).ok_or_else(|| {
                        CalibError::Input(format!("point {} behind camera of exposure {i}", o.pt))
                    })?;
                let sw = o.weight.sqrt() * o.inv_sigma;
                let e2 = [(pj.uv[0] - o.uv[0]) * sw, (pj.uv[1] - o.uv[1]) * sw];
                let mut cols: Vec<[f64; 2]> = Vec::with_capacity(32);
                let mut map: Vec<usize> = Vec::with_capacity(32);
                let jd = pj.d_pose * jp.fixed_view::<6, 6>(0, 0);
                for q in 0..6 {
                    cols.push([jd[(0, q)] * sw, jd[(1, q)] * sw]);
                    map.push(q);
                }
                for &(f, g) in &chain_cols {
                    let jc = pj.d_pose * jp.column(6 + f);
                    cols.push([jc[0] * sw, jc[1] * sw]);
                    map.push(6 + g);
                }
                for &(f, g) in intr_cols {
                    cols.push([pj.d_intr[(0, f)] * sw, pj.d_intr[(1, f)] * sw]);
                    map.push(6 + g);
                }
                if let Some(u) = self.pts[o.pt].unknown {
                    let base = local_of(ng + u);
                    for q in 0..3 {
                        cols.push([pj.d_point[(0, q)] * sw, pj.d_point[(1, q)] * sw]);
                        map.push(base + q);
                    }
                }
                accumulate(&mut nl, &mut gl, &cols, &map, &e2);
                rows.push((oi, cols, map));
            }
            // POS prior with drift.
            let r = s.delta[i] + self.drift(&s.full, e);
            for q in 0..6 {
                let is = e.inv_sigma[q];
                let mut cols: Vec<[f64; 1]> = vec![[is]];
                let mut map = vec![q];
                let o = N_SYSTEM + N_DRIFT * e.group;
                if e.group < self.n_drift_groups {
                    if let Some(g) = self.free_of_full[o + q] {
                        cols.push([is]);
                        map.push(6 + g);
                    }
                    if let Some(g) = self.free_of_full[o + 6 + q] {
                        cols.push([is * e.t_s]);
                        map.push(6 + g);
                    }
                }
                accumulate(&mut nl, &mut gl, &cols, &map, &[r[q] * is]);
            }
            let a = nl.fixed_view::<6, 6>(0, 0).into_owned();
            let b = nl.view((0, 6), (6, l)).into_owned();
            let gx = Vector6::from_fn(|q, _| gl[q]);
            for (la, &ra) in red.iter().enumerate() {
                gy[ra] += gl[6 + la];
                for (lb, &rb) in red.iter().enumerate() {
                    c[(ra, rb)] += nl[(6 + la, 6 + lb)];
                }
            }
            blocks.push((a, b, red, gx));
            rows_all.push(rows);
        }
        // Control-point priors.
        for (p, x) in self.pts.iter().zip(&s.points) {
            if let (Some(u), Some((r, is))) = (p.unknown, &p.prior) {
                let d = r * (x - p.x0);
                for q in 0..3 {
                    let row = [r[(q, 0)] * is[q], r[(q, 1)] * is[q], r[(q, 2)] * is[q]];
                    let cols: Vec<[f64; 1]> = row.iter().map(|&v| [v]).collect();
                    let map = [ng + u, ng + u + 1, ng + u + 2];
                    accumulate(&mut c, &mut gy, &cols, &map, &[d[q] * is[q]]);
                }
            }
        }
        // Priors on globals.
        for &(g, x0, is) in &self.priors {
            let e = (s.full[self.free[g]] - x0) * is;
            accumulate(&mut c, &mut gy, &[[is]], &[g], &[e]);
        }
        Ok(Normals { blocks, rows: rows_all, c, g: gy })
    }

    /// Solves the damped system; returns (Δ globals+points reduced vector, Δδ per exposure).
    fn solve_step(&self, nm: &Normals, lambda: f64) -> Option<(DVector<f64>, Vec<Vector6<f64>>)> {
        let mut s = nm.c.clone();
        for d in 0..s.nrows() {
            s[(d, d)] += lambda * nm.c[(d, d)].max(1e-12);
        }
        let mut rhs = nm.g.clone();
        let mut ainv_all = Vec::with_capacity(nm.blocks.len());
        for (a, b, red, gx) in &nm.blocks {
            let mut ad = *a;
            for d in 0..6 {
                ad[(d, d)] += lambda * a[(d, d)];
            }
            let ainv = ad.cholesky()?.inverse();
            let ab = ainv * b; // 6×L
            let bt_ab = b.transpose() * &ab; // L×L
            let bt_ag = ab.transpose() * gx; // L
            for (la, &ra) in red.iter().enumerate() {
                rhs[ra] -= bt_ag[la];
                for (lb, &rb) in red.iter().enumerate() {
                    s[(ra, rb)] -= bt_ab[(la, lb)];
                }
            }
            ainv_all.push(ainv);
        }
        let dy = scaled_solve(s, &rhs)?;
        let dx = nm
            .blocks
            .iter()
            .zip(&ainv_all)
            .map(|((_, b, red, gx), ainv)| {
                let by = DVector::from_iterator(red.len(), red.iter().map(|&r| dy[r]));
                ainv * (gx - b * by)
            })
            .collect();
        Some((dy, dx))
    }

    fn apply(&self, s: &State, dy: &DVector<f64>, dx: &[Vector6<f64>]) -> State {
        let mut n = s.clone();
        for (g, &f) in self.free.iter().enumerate() {
            n.full[f] += dy[g];
        }
        let ng = self.n_globals();
        for (p, x) in self.pts.iter().zip(n.points.iter_mut()) {
            if let Some(u) = p.unknown {
                *x += Vector3::new(dy[ng + u], dy[ng + u + 1], dy[ng + u + 2]);
            }
        }
        for (d, step) in n.delta.iter_mut().zip(dx) {
            *d += step;
        }
        n
    }

    /// Levenberg–Marquardt to convergence from `s`. Returns the iterations used.
    pub(crate) fn solve(&self, s: &mut State, max_iter: usize) -> Result<usize, CalibError> {
        let mut lambda = 1e-4;
        let mut cost = self.cost(s)?;
        for it in 1..=max_iter {
            let nm = self.build(s)?;
            let mut accepted = false;
            for _ in 0..12 {
                if let Some((dy, dx)) = self.solve_step(&nm, lambda) {
                    let cand = self.apply(s, &dy, &dx);
                    let c2 = self.cost(&cand)?;
                    if c2 <= cost {
                        let rel = (cost - c2) / cost.max(1e-300);
                        *s = cand;
                        cost = c2;
                        lambda = (lambda / 4.0).max(1e-9);
                        accepted = true;
                        if rel < 1e-10 {
                            return Ok(it);
                        }
                        break;
                    }
                }
                lambda *= 8.0;
            }
            if !accepted {
                // No step lowers the cost: at the minimum to machine precision.
                return Ok(it);
            }
        }
        Ok(max_iter)
    }

    /// Reduced normal matrix (undamped, Schur complement) inverse: the cofactor matrix of
    /// globals then point unknowns.
    pub(crate) fn reduced_inverse(&self, s: &State) -> Result<DMatrix<f64>, CalibError> {
        let (sm, nm) = self.reduced_matrix(s)?;
        match scaled_inverse(sm.clone()) {
            Some(inv) => Ok(inv),
            None => {
                // Name the worst-determined global: smallest pivot of a diagonal scan.
                let ng = self.n_globals();
                let worst = (0..ng)
                    .min_by(|&a, &b| {
                        (sm[(a, a)] / nm.c[(a, a)].max(1e-300))
                            .total_cmp(&(sm[(b, b)] / nm.c[(b, b)].max(1e-300)))
                    })
                    .map(|g| self.name_and_unit(self.free[g]).0)
                    .unwrap_or_else(|| "points".into());
                Err(CalibError::Singular(worst))
            }
        }
    }

    /// The reduced normal matrix (undamped; the exposure blocks eliminated by the Schur
    /// complement) over the globals then the point unknowns, and the normals it came from.
    pub(crate) fn reduced_matrix(&self, s: &State) -> Result<(DMatrix<f64>, Normals), CalibError> {
        let nm = self.build(s)?;
        let mut sm = nm.c.clone();
        for (a, b, red, _) in &nm.blocks {
            let ainv = a
                .cholesky()
                .ok_or_else(|| CalibError::Singular("an exposure's pose".into()))?
                .inverse();
            let bt_ab = b.transpose() * (ainv * b);
            for (la, &ra) in red.iter().enumerate() {
                for (lb, &rb) in red.iter().enumerate() {
                    sm[(ra, rb)] -= bt_ab[(la, lb)];
                }
            }
        }
        Ok((sm, nm))
    }

    /// Data snooping: for every active image observation, the 2×2 cofactor matrix of its
    /// normalised residuals `Q_vv = I − J Q Jᵀ` (Q: cofactor matrix of all unknowns, from the
    /// exposure blocks and the inverse reduced matrix `q`), and the test value `vᵀ Q_vv⁻¹ v`
    /// (χ² with 2 degrees of freedom times σ₀² under H0). Returns (observation index, test
    /// value, smallest redundancy number of the pair, sum of the pair's redundancy numbers).
    pub(crate) fn snooping(
        &self,
        s: &State,
        q: &DMatrix<f64>,
    ) -> Result<Vec<(usize, f64, f64, f64)>, CalibError> {
        let nm = self.build(s)?;
        let poses = self.poses(s)?;
        let k = self.all_intrinsics(&s.full);
        let mut out = Vec::new();
        for ((a, b, red, _), rows) in nm.blocks.iter().zip(&nm.rows) {
            let ainv = a
                .cholesky()
                .ok_or_else(|| CalibError::Singular("an exposure's pose".into()))?
                .inverse();
            let l = red.len();
            let q_rr = DMatrix::from_fn(l, l, |i, j| q[(red[i], red[j])]);
            let ab = ainv * b; // 6×L
            let q_xr = -(&ab * &q_rr); // 6×L
            let q_xx = DMatrix::from_fn(6, 6, |i, j| ainv[(i, j)]) - &q_xr * ab.transpose();
            // Full local cofactor (6+L)².
            let n = 6 + l;
            let ql = DMatrix::from_fn(n, n, |i, j| match (i < 6, j < 6) {
                (true, true) => q_xx[(i, j)],
                (true, false) => q_xr[(i, j - 6)],
                (false, true) => q_xr[(j, i - 6)],
                (false, false) => q_rr[(i - 6, j - 6)],
            });
            for (oi, cols, map) in rows {
                let mut jq = [[0.0; 2]; 2];
                for (ca, &ma) in cols.iter().zip(map) {
                    for (cb, &mb) in cols.iter().zip(map) {
                        let v = ql[(ma, mb)];
                        for r1 in 0..2 {
                            for r2 in 0..2 {
                                jq[r1][r2] += ca[r1] * v * cb[r2];
                            }
                        }
                    }
                }
                let o = &self.obs[*oi];
                let e = self
                    .image_residual(s, &poses, &k, o)
                    .ok_or_else(|| CalibError::Input("point behind the camera".into()))?;
                let (q00, q01, q11) = (1.0 - jq[0][0], -jq[0][1], 1.0 - jq[1][1]);
                let det = q00 * q11 - q01 * q01;
                let t = if det > 1e-12 {
                    (q11 * e[0] * e[0] - 2.0 * q01 * e[0] * e[1] + q00 * e[1] * e[1]) / det
                } else {
                    0.0 // no redundancy: a blunder there cannot be detected
                };
                out.push((*oi, t, q00.min(q11), q00 + q11));
            }
        }
        Ok(out)
    }

    /// Number of scalar observations and unknowns (for the redundancy).
    pub(crate) fn counts(&self) -> (usize, usize) {
        let n_img = 2 * self.obs.iter().filter(|o| o.active).count();
        let n_pos = 6 * self.exps.len();
        let n_cp = 3 * self.pts.iter().filter(|p| p.unknown.is_some() && p.prior.is_some()).count();
        let u = 6 * self.exps.len() + self.n_point_unknowns + self.free.len();
        (n_img + n_pos + n_cp + self.priors.len(), u)
    }
}

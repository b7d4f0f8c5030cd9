//! [`calibrate`]: prepare the problem, robust phase, blunder exclusion, final least squares,
//! covariance, correlations and check points.

use std::collections::HashMap;

use georef::camera::{CameraConfig, CameraModel};
use georef::chain::ChainConfig;
use georef::local::rotation_ecef_to_enu;
use georef::{Ecef, Ellipsoid};
use nalgebra::{DMatrix, DVector, Vector6};
use serde::{Deserialize, Serialize};

use crate::adjust::{Exp, Ob, Problem, Pt, State};
use crate::check::{CheckTable, DriftCorrection, evaluate_check_points};
use crate::error::CalibError;
use crate::model::{CalibInputs, CalibOptions, DriftGrouping, PointRole};
use crate::params::{self, N_DRIFT, N_SYSTEM};

/// One estimated (or fixed) parameter in report units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamEstimate {
    /// Name.
    pub name: String,
    /// Unit of `initial`, `value`, `sigma`.
    pub unit: String,
    /// Starting value.
    pub initial: f64,
    /// Estimate.
    pub value: f64,
    /// 1σ (a posteriori scaled if the option says so), including the effect of the consider
    /// parameters' prior σ ([`crate::consider`]); for a consider parameter its prior σ.
    pub sigma: f64,
    /// Held fixed at `initial` (= `value`) with its prior σ: a consider parameter, whose error
    /// every other σ here includes.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fixed: bool,
}

/// A flagged correlation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HighCorrelation {
    /// First parameter.
    pub a: String,
    /// Second parameter.
    pub b: String,
    /// Correlation coefficient.
    pub rho: f64,
}

/// An image observation excluded as a blunder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Blunder {
    /// Exposure id.
    pub exposure: u64,
    /// Point id.
    pub point_id: String,
    /// Residual (model − observed) u, v in pixels when it was excluded.
    pub residual_px: [f64; 2],
    /// Test value `(e_u² + e_v²)/σ̂²` (χ² with 2 degrees of freedom under H0).
    pub test_value: f64,
    /// Exclusion round (0 = after the robust phase).
    pub round: usize,
}

/// Residual of one accepted image observation (for tables and plots).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageResidual {
    /// Exposure id.
    pub exposure: u64,
    /// Point id.
    pub point_id: String,
    /// Observed pixel.
    pub uv_px: [f64; 2],
    /// Residual (model − observed), px.
    pub residual_px: [f64; 2],
    /// Data-snooping test value `vᵀ Q_vv⁻¹ v / σ₀²` (χ²(2) under H0, mean 2).
    pub test_value: f64,
    /// Smaller of the two redundancy numbers (share of the error the residual shows, 0–1).
    pub redundancy: f64,
}

/// An adjusted control or tie point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointEstimate {
    /// Point id.
    pub id: String,
    /// Role.
    pub role: PointRole,
    /// Adjusted WGS84 ECEF position (m).
    pub ecef_m: [f64; 3],
    /// 1σ east, north, up (m).
    pub sigma_enu_m: [f64; 3],
}

/// The drift of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftEstimate {
    /// Group (strip number for per-strip grouping, 0 for per-flight).
    pub group: u32,
    /// Reference time `t_g` (GPS ns): drift = constant + rate·(t − t_g).
    pub ref_gps_ns: i64,
    /// Constants: north, east, down (m), rotation about body x, y, z (rad).
    pub constant: [f64; 6],
    /// Rates: per second.
    pub rate: [f64; 6],
}

/// Result of [`calibrate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Calibrated chain (podd config field names).
    pub chain: ChainConfig,
    /// Calibrated camera (podd config field names).
    pub camera: CameraConfig,
    /// All free parameters with σ, then the consider parameters (held fixed, `fixed`, with
    /// their prior σ).
    pub parameters: Vec<ParamEstimate>,
    /// Names of the parameters, in the order of `parameters` and `correlation`.
    pub correlation_names: Vec<String>,
    /// Correlation matrix of the parameters (row-major), the consider parameters included.
    pub correlation: Vec<Vec<f64>>,
    /// Covariance matrix of the parameters (row-major, report units: the product of the two
    /// parameters' units), the consider parameters included ([`crate::consider`]).
    #[serde(default)]
    pub covariance: Vec<Vec<f64>>,
    /// |ρ| above the option's threshold.
    pub high_correlations: Vec<HighCorrelation>,
    /// Free parameters the data did not determine ([`crate::determinable`]); a calibration
    /// with any is not to be used.
    #[serde(default)]
    pub undetermined: Vec<crate::determinable::Undetermined>,
    /// Estimated drift per group.
    pub drift: Vec<DriftEstimate>,
    /// Adjusted control and tie points (fixed points are not listed).
    pub points: Vec<PointEstimate>,
    /// A priori σ₀ (1: the input σ's are taken as given).
    pub sigma0_apriori: f64,
    /// A posteriori σ₀ = √(vᵀPv / r).
    pub sigma0_aposteriori: f64,
    /// A posteriori σ₀ of the image observations alone (their vᵀPv over the sum of their
    /// redundancy numbers): 1 when the pixel σ given is the one in the data.
    #[serde(default)]
    pub sigma0_image: f64,
    /// Redundancy r = observations − unknowns.
    pub redundancy: usize,
    /// Image observations used.
    pub image_observations_used: usize,
    /// Excluded blunders.
    pub blunders: Vec<Blunder>,
    /// RMS of the accepted image residuals (px).
    pub image_rms_px: [f64; 2],
    /// Accepted image residuals.
    pub residuals: Vec<ImageResidual>,
    /// Levenberg–Marquardt iterations (all solves).
    pub iterations: usize,
    /// Check-point table with the calibrated system (if there are check points).
    pub check: Option<CheckTable>,
    /// Check-point table with the initial (uncalibrated) system.
    pub check_before: Option<CheckTable>,
    /// The options the adjustment ran with (free parameters, drift model, POS error model).
    #[serde(default)]
    pub options: Option<CalibOptions>,
}

impl Calibration {
    /// The drift correction per exposure id, for [`evaluate_check_points`].
    pub fn drift_correction(
        &self,
        inputs: &CalibInputs,
        grouping: DriftGrouping,
    ) -> DriftCorrection {
        let mut m = DriftCorrection::new();
        for e in &inputs.exposures {
            let g = match grouping {
                DriftGrouping::PerFlight => 0,
                DriftGrouping::PerStrip => e.strip,
            };
            if let Some(d) = self.drift.iter().find(|d| d.group == g) {
                let t = (e.mid_gps_ns - d.ref_gps_ns) as f64 * 1e-9;
                m.insert(e.id, std::array::from_fn(|k| d.constant[k] + d.rate[k] * t));
            }
        }
        m
    }
}

/// Drift groups: (group number, reference GPS time ns).
type GroupRefs = Vec<(u32, i64)>;

/// Interior orientation per zoom step ([`crate::zoom`]): which step each exposure belongs to,
/// the steps' zoom positions and their starting interior blocks (f px, x0, y0, k1 k2 k3 p1 p2).
#[derive(Debug, Clone)]
pub(crate) struct StepSpec {
    /// Exposure id → step index.
    pub step_of: HashMap<u64, usize>,
    /// Zoom position of each step.
    pub positions: Vec<u16>,
    /// Starting interior of each step.
    pub initial: Vec<[f64; params::N_INTERIOR]>,
}

/// Builds the solver's problem and the starting state.
fn prepare(
    inputs: &CalibInputs,
    options: &CalibOptions,
    steps: Option<&StepSpec>,
) -> Result<(Problem, State, GroupRefs), CalibError> {
    let cam = CameraModel::from_config(&inputs.camera).map_err(CalibError::Camera)?;
    // Drift groups and their reference (mid) times.
    let mut groups: Vec<(u32, i64, i64)> = Vec::new();
    if options.drift.terms != crate::model::DriftTerms::None {
        for e in &inputs.exposures {
            let g = match options.drift.grouping {
                DriftGrouping::PerFlight => 0,
                DriftGrouping::PerStrip => e.strip,
            };
            match groups.iter_mut().find(|x| x.0 == g) {
                Some(x) => {
                    x.1 = x.1.min(e.mid_gps_ns);
                    x.2 = x.2.max(e.mid_gps_ns);
                }
                None => groups.push((g, e.mid_gps_ns, e.mid_gps_ns)),
            }
        }
    }
    let group_refs: Vec<(u32, i64)> =
        groups.iter().map(|&(g, lo, hi)| (g, lo + (hi - lo) / 2)).collect();
    let n_groups = group_refs.len();
    let mut full = params::full_from_configs(&inputs.chain, &inputs.camera, n_groups)?;
    let mut mask = params::free_mask(&options.free, options.drift.terms, n_groups);
    if let Some(st) = steps {
        if st.positions.is_empty() || st.initial.len() != st.positions.len() {
            return Err(CalibError::Input("zoom steps: none, or no start value per step".into()));
        }
        for (step, init) in st.initial.iter().enumerate() {
            if step == 0 {
                full[params::I_FOCAL..N_SYSTEM].copy_from_slice(init);
            } else {
                full.extend_from_slice(init);
                for k in 0..params::N_INTERIOR {
                    mask.push(mask[params::I_FOCAL + k]);
                }
            }
        }
    }
    let free: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
    let mut free_of_full = vec![None; mask.len()];
    for (g, &f) in free.iter().enumerate() {
        free_of_full[f] = Some(g);
    }
    // Points used in the adjustment.
    let mut pt_index: HashMap<&str, usize> = HashMap::new();
    let mut pts = Vec::new();
    let mut n_point_unknowns = 0;
    for p in &inputs.points {
        if p.role == PointRole::Check {
            continue;
        }
        if pt_index.insert(p.id.as_str(), pts.len()).is_some() {
            return Err(CalibError::Input(format!("duplicate point id {}", p.id)));
        }
        let fixed = p.role == PointRole::Control && p.sigma_enu_m.iter().all(|&s| s == 0.0);
        if p.role == PointRole::Control
            && !fixed
            && !p.sigma_enu_m.iter().all(|&s| s.is_finite() && s > 0.0)
        {
            return Err(CalibError::Input(format!(
                "control point {}: σ must be all > 0 or all 0 (fixed)",
                p.id
            )));
        }
        let unknown = if fixed {
            None
        } else {
            n_point_unknowns += 3;
            Some(n_point_unknowns - 3)
        };
        let prior = (p.role == PointRole::Control && !fixed).then(|| {
            let g = Ellipsoid::WGS84.ecef_to_geodetic(&Ecef::from_vector(&p.ecef_m));
            (rotation_ecef_to_enu(g.lat_rad, g.lon_rad), p.sigma_enu_m.map(|s| 1.0 / s))
        });
        pts.push(Pt { x0: p.ecef_m, unknown, prior });
    }
    let mut exp_index: HashMap<u64, usize> = HashMap::new();
    let mut exps = Vec::new();
    for e in &inputs.exposures {
        let s: Vec<f64> = e.pos_sigma_ned_m.iter().chain(&e.att_sigma_body_rad).copied().collect();
        if !s.iter().all(|&x| x.is_finite() && x > 0.0) {
            return Err(CalibError::Input(format!("exposure {}: POS σ must be > 0", e.id)));
        }
        if exp_index.insert(e.id, exps.len()).is_some() {
            return Err(CalibError::Input(format!("duplicate exposure id {}", e.id)));
        }
        let (group, t_s) = match options.drift.grouping {
            _ if group_refs.is_empty() => (0, 0.0),
            DriftGrouping::PerFlight => (0, (e.mid_gps_ns - group_refs[0].1) as f64 * 1e-9),
            DriftGrouping::PerStrip => {
                let gi = group_refs.iter().position(|g| g.0 == e.strip).unwrap_or(0);
                (gi, (e.mid_gps_ns - group_refs[gi].1) as f64 * 1e-9)
            }
        };
        let step = match steps {
            None => 0,
            Some(st) => *st.step_of.get(&e.id).ok_or_else(|| {
                CalibError::Input(format!("exposure {} belongs to no zoom step", e.id))
            })?,
        };
        exps.push(Exp {
            step,
            pos: e.pos,
            gimbal: e.gimbal,
            inv_sigma: std::array::from_fn(|k| 1.0 / s[k]),
            group,
            t_s,
            mid_gps_ns: e.mid_gps_ns,
            obs: Vec::new(),
        });
    }
    let mut obs = Vec::new();
    for o in &inputs.observations {
        let Some(&pt) = pt_index.get(o.point_id.as_str()) else {
            if inputs.points.iter().any(|p| p.id == o.point_id) {
                continue; // a check point: never used
            }
            return Err(CalibError::Input(format!("observation of unknown point {}", o.point_id)));
        };
        let Some(&exp) = exp_index.get(&o.exposure) else {
            return Err(CalibError::Input(format!(
                "observation in unknown exposure {}",
                o.exposure
            )));
        };
        if !(o.sigma_px.is_finite() && o.sigma_px > 0.0 && o.u_px.is_finite() && o.v_px.is_finite())
        {
            return Err(CalibError::Input(format!(
                "observation {}/{}: bad value or σ",
                o.exposure, o.point_id
            )));
        }
        exps[exp].obs.push(obs.len());
        obs.push(Ob {
            exp,
            pt,
            uv: [o.u_px, o.v_px],
            inv_sigma: 1.0 / o.sigma_px,
            active: true,
            weight: 1.0,
        });
    }
    for p in inputs.points.iter().filter(|p| p.role == PointRole::Tie) {
        let k = pt_index[p.id.as_str()];
        let mut seen: Vec<usize> = obs.iter().filter(|o| o.pt == k).map(|o| o.exp).collect();
        seen.sort_unstable();
        seen.dedup();
        if seen.len() < 2 {
            return Err(CalibError::Input(format!(
                "tie point {} is seen in {} exposure(s); it needs at least 2",
                p.id,
                seen.len()
            )));
        }
    }
    if !group_refs.is_empty() {
        for (gi, g) in group_refs.iter().enumerate() {
            if !exps.iter().any(|e| e.group == gi && !e.obs.is_empty()) {
                return Err(CalibError::Input(format!(
                    "drift group {} has no image observations: its drift is not determinable",
                    g.0
                )));
            }
        }
    }
    if obs.len() < free.len() {
        return Err(CalibError::Input(format!(
            "{} image observations for {} free parameters",
            obs.len(),
            free.len()
        )));
    }
    // Priors of the drift constants (internal units: m, rad; report units are deg for the
    // rotations, the σ given here are rad).
    let pos_tau_s = options.pos_correlation_time_s;
    if let Some(tau) = pos_tau_s
        && !tau.iter().all(|t| t.is_finite() && *t >= 0.0)
    {
        return Err(CalibError::Input(format!(
            "POS correlation times must be ≥ 0 s (0 = white), got {tau:?}"
        )));
    }
    let mut priors = Vec::new();
    if let (Some(sig), true) = (options.drift_constant_sigma, options.drift.terms.constant()) {
        for gi in 0..group_refs.len() {
            for (k, &sg) in sig.iter().enumerate() {
                if !(sg.is_finite() && sg > 0.0) {
                    return Err(CalibError::Input(format!(
                        "drift constant σ {k} must be > 0 (got {sg})"
                    )));
                }
                if let Some(g) = free_of_full[N_SYSTEM + N_DRIFT * gi + k] {
                    priors.push((g, 0.0, 1.0 / sg));
                }
            }
        }
    }
    let state = State {
        full,
        points: pts.iter().map(|p| p.x0).collect(),
        delta: vec![Vector6::zeros(); exps.len()],
    };
    let problem = Problem {
        chain: inputs.chain.clone(),
        width_px: cam.width_px,
        height_px: cam.height_px,
        exps,
        pts,
        obs,
        free,
        free_of_full,
        n_point_unknowns,
        priors,
        pos_tau_s,
        n_drift_groups: n_groups,
        step_positions: steps.map(|st| st.positions.clone()).unwrap_or_default(),
    };
    Ok((problem, state, group_refs))
}

/// Unweighted image residuals (model − observed)/σ of the active observations.
fn residuals(p: &Problem, s: &State) -> Result<Vec<(usize, [f64; 2])>, CalibError> {
    let poses = p.poses(s)?;
    let k = p.all_intrinsics(&s.full);
    let mut out = Vec::new();
    for (i, o) in p.obs.iter().enumerate().filter(|(_, o)| o.active) {
        let e = p.image_residual(s, &poses, &k, o).ok_or_else(|| {
            CalibError::Input(format!("observation {i}: point behind the camera"))
        })?;
        out.push((i, e));
    }
    Ok(out)
}

/// Robust σ estimate (MAD) of residual components.
fn robust_scale(res: &[(usize, [f64; 2])]) -> f64 {
    let mut a: Vec<f64> = res.iter().flat_map(|(_, e)| [e[0].abs(), e[1].abs()]).collect();
    if a.is_empty() {
        return 1.0;
    }
    let mid = a.len() / 2;
    let (_, m, _) = a.select_nth_unstable_by(mid, f64::total_cmp);
    (1.4826 * *m).max(1e-12)
}

/// Self-calibrating bundle adjustment (see the crate docs for the model).
pub fn calibrate(inputs: &CalibInputs, options: &CalibOptions) -> Result<Calibration, CalibError> {
    calibrate_steps(inputs, options, None)
}

/// [`calibrate`] with one interior orientation per zoom step (`steps`, [`crate::zoom`]); the
/// check-point tables are left to the caller when there are steps (each step has its own
/// camera).
pub(crate) fn calibrate_steps(
    inputs: &CalibInputs,
    options: &CalibOptions,
    steps: Option<&StepSpec>,
) -> Result<Calibration, CalibError> {
    let (mut prob, mut state, group_refs) = prepare(inputs, options, steps)?;
    let init = state.full.clone();
    let mut iterations = 0;
    let mut blunders = Vec::new();
    let exp_ids: Vec<u64> = inputs.exposures.iter().map(|e| e.id).collect();
    let pt_ids: Vec<String> =
        inputs.points.iter().filter(|p| p.role != PointRole::Check).map(|p| p.id.clone()).collect();
    let exclude = |prob: &mut Problem,
                   res: &[(usize, [f64; 2])],
                   scale: f64,
                   round: usize,
                   blunders: &mut Vec<Blunder>| {
        let mut n = 0;
        for &(i, e) in res {
            let t = (e[0] * e[0] + e[1] * e[1]) / (scale * scale);
            if t > options.robust.chi2_threshold {
                let o = &mut prob.obs[i];
                o.active = false;
                let s = 1.0 / o.inv_sigma;
                blunders.push(Blunder {
                    exposure: exp_ids[o.exp],
                    point_id: pt_ids[o.pt].clone(),
                    residual_px: [e[0] * s, e[1] * s],
                    test_value: t,
                    round,
                });
                n += 1;
            }
        }
        n
    };
    // Robust phase: IRLS with Huber weights on the image points.
    if let Some(k) = options.robust.huber_k {
        for _ in 0..4 {
            iterations += prob.solve(&mut state, options.max_iterations)?;
            let res = residuals(&prob, &state)?;
            let scale = robust_scale(&res);
            for &(i, e) in &res {
                let t = ((e[0] * e[0] + e[1] * e[1]) / 2.0).sqrt() / scale;
                prob.obs[i].weight = if t <= k { 1.0 } else { k / t };
            }
        }
        let res = residuals(&prob, &state)?;
        let scale = robust_scale(&res);
        exclude(&mut prob, &res, scale, 0, &mut blunders);
        for o in &mut prob.obs {
            o.weight = 1.0;
        }
    }
    // Least squares with data snooping rounds: the χ²(2) test on each image point's residual
    // pair with its redundancy (Q_vv), scaled by σ₀²; the worst offenders are excluded.
    let mut sigma0 = 1.0;
    for round in 1..=options.robust.max_rounds.max(1) {
        iterations += prob.solve(&mut state, options.max_iterations)?;
        let (n, u) = prob.counts();
        let r = n.saturating_sub(u).max(1);
        sigma0 = (prob.cost(&state)? / r as f64).sqrt();
        if round == options.robust.max_rounds.max(1) {
            break;
        }
        let q = prob.reduced_inverse(&state)?;
        let tests = prob.snooping(&state, &q)?;
        let res: HashMap<usize, [f64; 2]> = residuals(&prob, &state)?.into_iter().collect();
        let s2 = sigma0 * sigma0;
        let max_t = tests.iter().map(|t| t.1 / s2).fold(0.0, f64::max);
        if max_t <= options.robust.chi2_threshold {
            break;
        }
        // Exclude the points above the threshold that are also within a factor 2 of the worst
        // (a blunder inflates its neighbours' residuals a little; those stay in).
        for &(i, t, _, _) in &tests {
            let t = t / s2;
            if t > options.robust.chi2_threshold && t > max_t / 2.0 {
                let o = &mut prob.obs[i];
                o.active = false;
                let sg = 1.0 / o.inv_sigma;
                let e = res[&i];
                blunders.push(Blunder {
                    exposure: exp_ids[o.exp],
                    point_id: pt_ids[o.pt].clone(),
                    residual_px: [e[0] * sg, e[1] * sg],
                    test_value: t,
                    round,
                });
            }
        }
    }
    let (n, u) = prob.counts();
    let redundancy = n.saturating_sub(u);
    let q_white = prob.reduced_inverse(&state)?;
    // Variance component of the image observations: vᵀPv of the image rows over their share
    // of the redundancy (Σ of their redundancy numbers) — the a posteriori (σ₀)² of the pixel σ
    // alone, meaningful whatever the POS error model.
    let res = residuals(&prob, &state)?;
    let snoop = prob.snooping(&state, &q_white)?;
    let r_image: f64 = snoop.iter().map(|t| t.3).sum();
    let vpv_image: f64 = res.iter().map(|(_, e)| e[0] * e[0] + e[1] * e[1]).sum();
    let sigma0_image = if r_image > 0.0 { (vpv_image / r_image).sqrt() } else { f64::NAN };
    // The covariance reported: the white cofactor scaled by σ₀², or, for Gauss–Markov POS
    // errors, the sandwich with its image part scaled by the image variance component. The
    // global σ₀ is no estimate of anything there: the drift model soaks up most of the slowly
    // varying POS error, so the POS residuals are far below their σ (σ₀ ≈ 0.9 on podsim's
    // tower crane) and scaling by σ₀² would make the honest sandwich overconfident.
    let mut q = prob.correlated_cofactor(&state, &q_white)?;
    let var_scale = match (options.scale_covariance_by_sigma0, options.pos_errors_correlated()) {
        (false, _) => 1.0,
        (true, false) => sigma0 * sigma0,
        (true, true) => {
            if sigma0_image.is_finite() {
                let q_img = prob.image_cofactor(&state, &q_white)?;
                q += q_img * (sigma0_image * sigma0_image - 1.0);
            }
            1.0
        }
    };
    let ng = prob.n_globals();
    let report_scale = |f: usize| {
        if prob.name_and_unit(f).1.starts_with("deg") { 180.0 / std::f64::consts::PI } else { 1.0 }
    };
    // The adjustment's own covariance of the reduced unknowns (globals, then points).
    let p_plain = &q * var_scale;
    let plain_correlation =
        |a: usize, b: usize| p_plain[(a, b)] / (p_plain[(a, a)] * p_plain[(b, b)]).sqrt();
    // Which free parameters the data did not determine is judged on the adjustment's own
    // covariance: a consider parameter's prior makes the σ larger and the correlation with
    // what absorbs it near ±1 by design ([`crate::consider`]).
    // One parameter as reported, from its internal index, variance and whether it is fixed.
    let estimate = |f: usize, variance: f64, fixed: bool| {
        let (name, unit) = prob.name_and_unit(f);
        let sc = report_scale(f);
        ParamEstimate {
            name,
            unit: unit.to_string(),
            initial: init[f] * sc,
            value: state.full[f] * sc,
            sigma: variance.max(0.0).sqrt() * sc,
            fixed,
        }
    };
    let mut names = Vec::with_capacity(ng);
    let mut plain = Vec::with_capacity(ng);
    for (g, &f) in prob.free.iter().enumerate() {
        let e = estimate(f, p_plain[(g, g)], false);
        names.push(e.name.clone());
        plain.push(e);
    }
    let estimates: Vec<crate::determinable::Estimate<'_>> = plain
        .iter()
        .map(|p| crate::determinable::Estimate {
            name: &p.name,
            unit: &p.unit,
            initial: p.initial,
            value: p.value,
            sigma: p.sigma,
        })
        .collect();
    let plain_rho: Vec<Vec<f64>> =
        (0..ng).map(|a| (0..ng).map(|b| plain_correlation(a, b)).collect()).collect();
    let undetermined = crate::determinable::undetermined(&estimates, &names, &plain_rho);
    // Consider parameters: held fixed, with a prior σ > 0 (internal units).
    let consider: Vec<(usize, f64)> = match &options.prior_sigma {
        Some(prior) => {
            let sig = params::prior_internal(prior);
            if let Some((i, s)) =
                sig.iter().enumerate().find(|(_, s)| !(s.is_finite() && **s >= 0.0))
            {
                return Err(CalibError::Input(format!(
                    "prior σ of {} must be ≥ 0 (got {s})",
                    params::name_and_unit(i).0
                )));
            }
            // A fixed interior parameter's prior applies to every zoom step's.
            let n_steps = prob.step_positions.len().max(1);
            (0..N_SYSTEM)
                .flat_map(|f| {
                    let copies: Vec<usize> = if f >= params::I_FOCAL {
                        (0..n_steps).map(|st| prob.intr_full(st, f - params::I_FOCAL)).collect()
                    } else {
                        vec![f]
                    };
                    copies.into_iter().map(move |c| (c, f))
                })
                .filter(|&(c, f)| prob.free_of_full[c].is_none() && sig[f] > 0.0)
                .map(|(c, f)| (c, sig[f]))
                .collect()
        }
        None => Vec::new(),
    };
    let nc = consider.len();
    let ny = p_plain.nrows();
    // Full covariance of (reduced unknowns, consider parameters), internal units.
    let p_full = if nc == 0 {
        p_plain.clone()
    } else {
        let idx: Vec<usize> = consider.iter().map(|c| c.0).collect();
        let sens = prob.consider_sensitivity(&state, &q_white, &idx)?;
        let c_c =
            DMatrix::from_diagonal(&DVector::from_iterator(nc, consider.iter().map(|c| c.1 * c.1)));
        crate::consider::consider_covariance(&p_plain, &sens, &c_c)
    };
    // Reported parameters: the free ones, then the consider ones; rows of `p_full`.
    let rows: Vec<usize> = (0..ng).chain(ny..ny + nc).collect();
    let mut parameters = Vec::with_capacity(ng + nc);
    for (r, &row) in rows.iter().enumerate() {
        let (f, fixed) = if r < ng { (prob.free[r], false) } else { (consider[r - ng].0, true) };
        let e = estimate(f, p_full[(row, row)], fixed);
        if fixed {
            names.push(e.name.clone());
        }
        parameters.push(e);
    }
    let n_rep = rows.len();
    let mut correlation = vec![vec![0.0; n_rep]; n_rep];
    let mut covariance = vec![vec![0.0; n_rep]; n_rep];
    let mut high = Vec::new();
    for (a, &ra) in rows.iter().enumerate() {
        for (b, &rb) in rows.iter().enumerate() {
            let rho = p_full[(ra, rb)] / (p_full[(ra, ra)] * p_full[(rb, rb)]).sqrt();
            correlation[a][b] = rho;
            let fa = if a < ng { prob.free[a] } else { consider[a - ng].0 };
            let fb = if b < ng { prob.free[b] } else { consider[b - ng].0 };
            covariance[a][b] = p_full[(ra, rb)] * report_scale(fa) * report_scale(fb);
            if b > a && rho.abs() > options.high_correlation {
                high.push(HighCorrelation { a: names[a].clone(), b: names[b].clone(), rho });
            }
        }
    }
    let q = p_full;
    let drift = group_refs
        .iter()
        .enumerate()
        .map(|(gi, &(g, t))| {
            let o = N_SYSTEM + N_DRIFT * gi;
            DriftEstimate {
                group: g,
                ref_gps_ns: t,
                constant: std::array::from_fn(|k| state.full[o + k]),
                rate: std::array::from_fn(|k| state.full[o + 6 + k]),
            }
        })
        .collect();
    let adjusted: Vec<&crate::model::GroundPoint> =
        inputs.points.iter().filter(|p| p.role != PointRole::Check).collect();
    let mut points = Vec::new();
    for ((p, pt), x) in adjusted.iter().zip(&prob.pts).zip(&state.points) {
        let Some(u) = pt.unknown else { continue };
        let g = Ellipsoid::WGS84.ecef_to_geodetic(&Ecef::from_vector(x));
        let r = rotation_ecef_to_enu(g.lat_rad, g.lon_rad);
        let cov = q.view((ng + u, ng + u), (3, 3)).into_owned();
        let cov3 = nalgebra::Matrix3::from_fn(|i, j| cov[(i, j)]);
        let enu = r * cov3 * r.transpose();
        points.push(PointEstimate {
            id: p.id.clone(),
            role: p.role,
            ecef_m: [x.x, x.y, x.z],
            sigma_enu_m: std::array::from_fn(|k| enu[(k, k)].max(0.0).sqrt()),
        });
    }
    let tests: HashMap<usize, (f64, f64)> =
        snoop.into_iter().map(|(i, t, r, _)| (i, (t, r))).collect();
    let mut ss = [0.0, 0.0];
    let mut out_res = Vec::with_capacity(res.len());
    for &(i, e) in &res {
        let o = &prob.obs[i];
        let s = 1.0 / o.inv_sigma;
        let r = [e[0] * s, e[1] * s];
        ss[0] += r[0] * r[0];
        ss[1] += r[1] * r[1];
        out_res.push(ImageResidual {
            exposure: exp_ids[o.exp],
            point_id: pt_ids[o.pt].clone(),
            uv_px: o.uv,
            residual_px: r,
            test_value: tests.get(&i).map_or(f64::NAN, |t| t.0 / (sigma0 * sigma0)),
            redundancy: tests.get(&i).map_or(f64::NAN, |t| t.1),
        });
    }
    let nres = res.len().max(1) as f64;
    let chain = params::chain_with(&inputs.chain, &state.full);
    let camera = params::camera_with(&inputs.camera, &state.full);
    let mut cal = Calibration {
        chain,
        camera,
        parameters,
        undetermined,
        correlation_names: names,
        correlation,
        covariance,
        high_correlations: high,
        drift,
        points,
        sigma0_apriori: 1.0,
        sigma0_aposteriori: sigma0,
        sigma0_image,
        redundancy,
        image_observations_used: res.len(),
        blunders,
        image_rms_px: [(ss[0] / nres).sqrt(), (ss[1] / nres).sqrt()],
        residuals: out_res,
        iterations,
        check: None,
        check_before: None,
        options: Some(*options),
    };
    if steps.is_none() && inputs.points.iter().any(|p| p.role == PointRole::Check) {
        let dc =
            (!cal.drift.is_empty()).then(|| cal.drift_correction(inputs, options.drift.grouping));
        cal.check = Some(evaluate_check_points(inputs, &cal.chain, &cal.camera, dc.as_ref())?);
        cal.check_before =
            Some(evaluate_check_points(inputs, &inputs.chain, &inputs.camera, None)?);
    }
    Ok(cal)
}

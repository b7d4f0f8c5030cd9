//! Calibration across the zoom range: one flight (or several) with the lens held at a few zoom
//! positions gives a zoom lens table ([`georef::zoom::LensNode`] per held position, with σ).
//!
//! # Steps
//!
//! Each exposure carries the zoom position of its EO (counts, fractional while the lens moves)
//! and the zoom rate ([`ExposureZoom`]). An exposure is used only while the lens is held: its
//! rate is at most [`ZoomOptions::max_rate_per_s`], and its position lies within
//! [`ZoomOptions::tolerance_counts`] of a *held step* — a cluster of such exposures, at the
//! cluster's median position rounded to a count. A cluster with fewer than
//! [`ZoomOptions::min_exposures`] exposures is no step. The others are left out of the
//! adjustment and counted ([`LeftOut`]): moving, no reading, between steps.
//!
//! # The adjustment
//!
//! The bundle adjustment of [`crate::calibrate`] with one interior orientation (f, principal
//! point, the free distortion terms of [`crate::FreeParams`]) per step: the mounting
//! (boresight, lever arm, encoder zeros) and the drift model are shared by every step, each
//! exposure projects through its step's interior. Parameters of a step are named after its
//! position (`focal_length@0x3000`, `k1@0x3000` …), and the correlations and undetermined
//! parameters ([`crate::determinable`]) are reported per step as for one interior. At a narrow
//! field of view a principal-point offset is a rotation of `offset/f`: across steps the
//! principal points and the boresight pitch/yaw are separated only by the wider steps'
//! perspective, and a tele step's principal point inherits `f·σ(boresight)` — the report's
//! per-step correlations show it.
//!
//! The starting interior of each step is a nominal lens's ([`ZoomLens::interior_at`]): the
//! lens data sheet's table, or a previous calibration.

use std::collections::HashMap;

use georef::camera::{BrownConrady, InteriorSigmas};
use georef::zoom::{LensNode, ZoomLens};
use serde::{Deserialize, Serialize};

use crate::calibrate::{Calibration, HighCorrelation, StepSpec, calibrate_steps};
use crate::check::{CheckTable, evaluate_check_points};
use crate::determinable::Undetermined;
use crate::error::CalibError;
use crate::model::{CalibInputs, CalibOptions, PointRole};
use crate::output::{CalibrationFile, LensTable};
use crate::params::{self, N_INTERIOR};

/// The zoom state of one exposure (from its EO's interior orientation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExposureZoom {
    /// Exposure id.
    pub exposure: u64,
    /// Zoom encoder position at mid-exposure, counts (`None`: no reading).
    pub position: Option<f64>,
    /// Zoom rate at mid-exposure, counts/s (+ towards tele).
    pub rate_per_s: f64,
}

/// How held steps are found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ZoomOptions {
    /// Largest |position − step| of an exposure used at that step, counts.
    pub tolerance_counts: f64,
    /// Largest |zoom rate| of an exposure taken as held, counts/s.
    pub max_rate_per_s: f64,
    /// Fewest exposures a held step needs.
    pub min_exposures: usize,
}

impl Default for ZoomOptions {
    /// 4 counts (half the 8-count grid VISCA cameras step on), 1 count/s, 5 exposures.
    fn default() -> Self {
        Self { tolerance_counts: 4.0, max_rate_per_s: 1.0, min_exposures: 5 }
    }
}

/// Exposures left out of a zoom calibration, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LeftOut {
    /// The lens was moving (|rate| above the option).
    pub moving: usize,
    /// No zoom reading for the exposure.
    pub no_reading: usize,
    /// Held, but not within the tolerance of a held step (or its cluster was too small).
    pub between_steps: usize,
}

/// One held step found in the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldStep {
    /// Zoom position (counts).
    pub position: u16,
    /// Exposure ids.
    pub exposures: Vec<u64>,
}

/// The held steps of `zoom` and what was left out ([module docs](self)), steps in position
/// order.
pub fn held_steps(zoom: &[ExposureZoom], options: &ZoomOptions) -> (Vec<HeldStep>, LeftOut) {
    let mut left = LeftOut::default();
    let mut still: Vec<(f64, u64)> = Vec::new();
    for z in zoom {
        match z.position {
            Some(p) if p.is_finite() => {
                if z.rate_per_s.is_finite() && z.rate_per_s.abs() <= options.max_rate_per_s {
                    still.push((p, z.exposure));
                } else {
                    left.moving += 1;
                }
            }
            _ => left.no_reading += 1,
        }
    }
    still.sort_by(|a, b| a.0.total_cmp(&b.0));
    let tol = options.tolerance_counts.max(0.0);
    let mut steps = Vec::new();
    let mut i = 0;
    while i < still.len() {
        let mut j = i + 1;
        while j < still.len() && still[j].0 - still[j - 1].0 <= tol {
            j += 1;
        }
        let cluster = &still[i..j];
        let median = cluster[cluster.len() / 2].0;
        let position = median.round().clamp(0.0, f64::from(u16::MAX)) as u16;
        let members: Vec<u64> = cluster
            .iter()
            .filter(|(p, _)| (p - f64::from(position)).abs() <= tol)
            .map(|&(_, id)| id)
            .collect();
        if members.len() >= options.min_exposures.max(1) {
            left.between_steps += cluster.len() - members.len();
            steps.push(HeldStep { position, exposures: members });
        } else {
            left.between_steps += cluster.len();
        }
        i = j;
    }
    (steps, left)
}

/// The calibrated interior of one zoom step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZoomStepEstimate {
    /// Zoom position (counts).
    pub position: u16,
    /// Exposures used at this step.
    pub exposures: usize,
    /// Image observations used at this step.
    pub observations: usize,
    /// The lens node: the step's interior with its σ from the covariance (a parameter held
    /// fixed has its prior σ, or 0 if taken as exact).
    pub node: LensNode,
    /// The step's starting interior (the nominal lens at its position).
    pub initial: LensNode,
    /// Flagged correlations (|ρ| above the option's threshold) that involve this step's
    /// parameters.
    pub high_correlations: Vec<HighCorrelation>,
    /// This step's parameters that the data did not determine.
    pub undetermined: Vec<Undetermined>,
    /// Check-point table of the step's exposures with the calibrated system (if there are
    /// check points and their rays from this step intersect well enough).
    pub check: Option<CheckTable>,
    /// Why there is no check-point table for this step (no check points, or the step's rays
    /// are too close to parallel to intersect them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check_skipped: Option<String>,
}

/// Result of [`calibrate_zoom`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZoomCalibration {
    /// The shared adjustment (mounting, drift, every step's parameters, their covariance); its
    /// `camera` is the first step's interior.
    pub calibration: Calibration,
    /// Per held step, in position order.
    pub steps: Vec<ZoomStepEstimate>,
    /// Exposures left out.
    pub left_out: LeftOut,
}

/// A lens node from an interior block (f px, x0, y0, k1 k2 k3 p1 p2) and its σ.
fn node_of(position: u16, v: &[f64; N_INTERIOR], s: &[f64; N_INTERIOR]) -> LensNode {
    LensNode {
        position,
        focus: None,
        focal_length_px: v[0],
        principal_point_offset_px: [v[1], v[2]],
        distortion: BrownConrady { k1: v[3], k2: v[4], k3: v[5], p1: v[6], p2: v[7] },
        sigma: InteriorSigmas {
            focal_length_px: s[0],
            principal_point_px: [s[1], s[2]],
            distortion: [s[3], s[4], s[5], s[6], s[7]],
        },
    }
}

/// The interior block of a node (georef's parameter order is the interior block's).
fn interior_of_node(n: &LensNode) -> [f64; N_INTERIOR] {
    const { assert!(georef::zoom::N_PARAM == N_INTERIOR) };
    georef::zoom::linear_params(n)
}

/// Self-calibrating bundle adjustment across zoom steps ([module docs](self)): `zoom` gives
/// each exposure's zoom state, `nominal` the starting interior at each step (it must cover
/// the held positions). Exposures outside the held steps, and their observations, are left
/// out and counted. At least one held step is needed; one step is the single-interior
/// calibration with its parameters named by position.
pub fn calibrate_zoom(
    inputs: &CalibInputs,
    zoom: &[ExposureZoom],
    nominal: &ZoomLens,
    zoom_options: &ZoomOptions,
    options: &CalibOptions,
) -> Result<ZoomCalibration, CalibError> {
    let known: std::collections::HashSet<u64> = zoom.iter().map(|z| z.exposure).collect();
    let (steps, mut left_out) = held_steps(zoom, zoom_options);
    left_out.no_reading += inputs.exposures.iter().filter(|e| !known.contains(&e.id)).count();
    if steps.is_empty() {
        return Err(CalibError::Input(format!(
            "no held zoom step with ≥ {} exposures (left out: {} moving, {} without a reading, {} between steps)",
            zoom_options.min_exposures,
            left_out.moving,
            left_out.no_reading,
            left_out.between_steps
        )));
    }
    let mut step_of = HashMap::new();
    let mut initial = Vec::with_capacity(steps.len());
    let mut initial_nodes = Vec::with_capacity(steps.len());
    for (k, st) in steps.iter().enumerate() {
        for &id in &st.exposures {
            step_of.insert(id, k);
        }
        let (cam, _) = nominal.interior_at(f64::from(st.position)).map_err(|e| {
            CalibError::Input(format!("zoom step {:#06x}: nominal lens: {e}", st.position))
        })?;
        let node = LensNode {
            position: st.position,
            focus: None,
            focal_length_px: cam.focal_length_px,
            principal_point_offset_px: [
                cam.cx_px - (f64::from(cam.width_px) - 1.0) / 2.0,
                cam.cy_px - (f64::from(cam.height_px) - 1.0) / 2.0,
            ],
            distortion: cam.distortion,
            sigma: InteriorSigmas::default(),
        };
        initial.push(interior_of_node(&node));
        initial_nodes.push(node);
    }
    // Only the exposures of held steps, and their observations.
    let mut used = inputs.clone();
    used.exposures.retain(|e| step_of.contains_key(&e.id));
    used.observations.retain(|o| step_of.contains_key(&o.exposure));
    let spec = StepSpec {
        step_of: step_of.clone(),
        positions: steps.iter().map(|s| s.position).collect(),
        initial,
    };
    let mut cal = calibrate_steps(&used, options, Some(&spec))?;
    let param = |name: &str| cal.parameters.iter().find(|p| p.name == name);
    let mut out_steps = Vec::with_capacity(steps.len());
    for (k, st) in steps.iter().enumerate() {
        let n_groups = cal.drift.len();
        let names: [String; N_INTERIOR] = std::array::from_fn(|i| {
            let f = params::interior_index(n_groups, k, i);
            params::name_and_unit_steps(f, n_groups, &spec.positions).0
        });
        let init = &spec.initial[k];
        let v: [f64; N_INTERIOR] =
            std::array::from_fn(|i| param(&names[i]).map_or(init[i], |p| p.value));
        let s: [f64; N_INTERIOR] =
            std::array::from_fn(|i| param(&names[i]).map_or(0.0, |p| p.sigma));
        let mine = |n: &str| names.iter().any(|x| x == n);
        let high_correlations: Vec<HighCorrelation> =
            cal.high_correlations.iter().filter(|h| mine(&h.a) || mine(&h.b)).cloned().collect();
        let undetermined: Vec<Undetermined> =
            cal.undetermined.iter().filter(|u| mine(&u.name)).cloned().collect();
        let ids: std::collections::HashSet<u64> = st.exposures.iter().copied().collect();
        let observations = cal.residuals.iter().filter(|r| ids.contains(&r.exposure)).count();
        let node = node_of(st.position, &v, &s);
        let (check, check_skipped) = if used.points.iter().any(|p| p.role == PointRole::Check) {
            let mut sub = used.clone();
            sub.exposures.retain(|e| ids.contains(&e.id));
            sub.observations.retain(|o| ids.contains(&o.exposure));
            let camera = params::camera_with(&inputs.camera, &full_interior(&v));
            let dc =
                (!cal.drift.is_empty()).then(|| cal.drift_correction(&sub, options.drift.grouping));
            match evaluate_check_points(&sub, &cal.chain, &camera, dc.as_ref()) {
                Ok(t) => (Some(t), None),
                // The step's rays alone may not intersect (a short hold, one direction).
                Err(CalibError::Input(why)) => (None, Some(why)),
                Err(e) => return Err(e),
            }
        } else {
            (None, Some("no check points".to_string()))
        };
        out_steps.push(ZoomStepEstimate {
            position: st.position,
            exposures: st.exposures.len(),
            observations,
            node,
            initial: initial_nodes[k],
            high_correlations,
            undetermined,
            check,
            check_skipped,
        });
    }
    cal.check = None;
    cal.check_before = None;
    Ok(ZoomCalibration { calibration: cal, steps: out_steps, left_out })
}

/// A full system vector whose interior (8–15) is `v` (for [`params::camera_with`]).
fn full_interior(v: &[f64; N_INTERIOR]) -> Vec<f64> {
    let mut full = vec![0.0; params::N_SYSTEM];
    full[params::I_FOCAL..params::N_SYSTEM].copy_from_slice(v);
    full
}

impl ZoomCalibration {
    /// The lens table of the calibrated steps (needs ≥ 2 steps and f strictly monotone over
    /// them, [`ZoomLens::new`]).
    pub fn lens(&self) -> Result<ZoomLens, CalibError> {
        let (w, h) =
            (self.calibration.camera.image_width_px, self.calibration.camera.image_height_px);
        ZoomLens::new(w, h, self.steps.iter().map(|s| s.node).collect())
            .map_err(|e| CalibError::Output(format!("calibrated lens table: {e}")))
    }

    /// Undetermined parameters of the whole adjustment (mounting and every step).
    pub fn undetermined(&self) -> &[Undetermined] {
        &self.calibration.undetermined
    }

    /// The calibration file: the mounting as for one interior, `[camera]` the first step's
    /// interior and σ, and `[[lens.node]]` one node per step with its σ (written by zoom
    /// position only).
    pub fn to_file(&self) -> CalibrationFile {
        let mut f = CalibrationFile::from_calibration(&self.calibration);
        if let Some(first) = self.steps.first() {
            let s = first.node.sigma;
            f.sigma.focal_length_px = s.focal_length_px;
            f.sigma.principal_point_offset_px = s.principal_point_px;
            f.sigma.distortion = s.distortion;
        }
        let mut fixed: Vec<String> =
            f.sigma.fixed.iter().map(|n| params::base_name(n).to_string()).collect();
        fixed.dedup();
        f.sigma.fixed = fixed;
        f.lens = Some(LensTable { nodes: self.steps.iter().map(|s| s.node).collect() });
        f
    }

    /// A text report: the steps (position, f, principal point, k1 … ± σ, exposures,
    /// observations, correlations, undetermined) and what was left out; the shared
    /// adjustment's report ([`crate::report::to_text`]) follows.
    pub fn to_text(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let l = &self.left_out;
        let _ = writeln!(
            s,
            "Zoom calibration: {} held steps; left out {} exposures while moving, {} without a zoom reading, {} between steps",
            self.steps.len(),
            l.moving,
            l.no_reading,
            l.between_steps
        );
        let _ = writeln!(
            s,
            "{:>8} {:>5} {:>6} {:>22} {:>16} {:>16} {:>20} {:>20}",
            "position", "exp", "obs", "f px", "x0 px", "y0 px", "k1", "k2"
        );
        for st in &self.steps {
            let n = &st.node;
            let g = &n.sigma;
            let _ = writeln!(
                s,
                "{:#8x} {:>5} {:>6} {:>13.3} ± {:<6.3} {:>7.3} ± {:<6.3} {:>7.3} ± {:<6.3} {:>10.6} ± {:<8.6} {:>10.6} ± {:<8.6}",
                n.position,
                st.exposures,
                st.observations,
                n.focal_length_px,
                g.focal_length_px,
                n.principal_point_offset_px[0],
                g.principal_point_px[0],
                n.principal_point_offset_px[1],
                g.principal_point_px[1],
                n.distortion.k1,
                g.distortion[0],
                n.distortion.k2,
                g.distortion[1],
            );
            for h in &st.high_correlations {
                let _ = writeln!(s, "         correlation {} ↔ {}: {:+.4}", h.a, h.b, h.rho);
            }
            for u in &st.undetermined {
                let _ = writeln!(s, "         NOT DETERMINED {}: {}", u.name, u.reason);
            }
            if let Some(c) = &st.check {
                let _ = writeln!(
                    s,
                    "         check points: plane RMSE {:.4} m, height RMSE {:.4} m ({} points)",
                    c.plane.rmse_m,
                    c.height.rmse_m,
                    c.points.len()
                );
            }
            if let Some(why) = &st.check_skipped {
                let _ = writeln!(s, "         check points: none ({why})");
            }
        }
        s.push('\n');
        s.push_str(&crate::report::to_text(&self.calibration));
        s
    }
}

//! The zoom camera's figures of a run, per zoom state: each EO's interior orientation against
//! podsim's lens truth (`truth/zoom.csv` exposure rows) and the located control points against
//! their true positions, grouped by what the lens truly did at mid-exposure — at rest at a
//! zoom step (by its true position) or moving.
//!
//! The grouping comes from the truth (`zoom_rate_per_s`), not from podd's own zoom estimate,
//! so a wrong estimate cannot hide in the wrong group.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;

use georef::intersect::{Ellipsoid, geodetic_to_ecef};
use nalgebra::Vector3;
use podd_core::fusion::engine::ExposureEo;
use podd_core::fusion::integrity::Reasons;

use crate::evaluate::ObservationRow;
use crate::replay::{Csv, ReplayError};

/// The lens truth at one exposure's mid-time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensTruth {
    /// True zoom encoder position (fractional while moving), counts.
    pub zoom_position: f64,
    /// True zoom rate, counts/s (0 at rest).
    pub zoom_rate_per_s: f64,
    /// True focal length, mm.
    pub f_mm: f64,
}

/// `truth/zoom.csv`'s exposure rows by exposure index.
pub fn lens_truth(truth_dir: &Path) -> Result<HashMap<i64, LensTruth>, ReplayError> {
    let z = Csv::load(&truth_dir.join("zoom.csv"))?;
    let (ck, ci, cz, cr, cf) = (
        z.col("kind")?,
        z.col("index")?,
        z.col("zoom_position")?,
        z.col("zoom_rate_per_s")?,
        z.col("f_mm")?,
    );
    let mut out = HashMap::new();
    for r in &z.rows {
        if z.get::<String>(r, ck)? != "exposure" {
            continue;
        }
        out.insert(
            z.get(r, ci)?,
            LensTruth {
                zoom_position: z.get(r, cz)?,
                zoom_rate_per_s: z.get(r, cr)?,
                f_mm: z.get(r, cf)?,
            },
        );
    }
    Ok(out)
}

/// The figures of one zoom state.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ZoomState {
    /// `step 0x1000` (at rest at that true position) or `moving`.
    pub state: String,
    /// EOs in this state (with a truth row).
    pub eos: usize,
    /// Of which degraded (any reason).
    pub degraded: usize,
    /// Of which flagged `zoom_stale`.
    pub zoom_stale: usize,
    /// Of which without an interior orientation.
    pub without_interior: usize,
    /// True focal length (the largest in the state), mm.
    pub f_true_mm: f64,
    /// Largest |f_EO − f_true| / f_true over the EOs with an interior.
    pub max_f_rel_error: f64,
    /// Largest |f_EO − f_true| / σ_f(EO) over the EOs whose σ_f is not 0.
    pub max_f_error_over_sigma: f64,
    /// EOs whose |f_EO − f_true| exceeds 3 σ_f(EO).
    pub f_beyond_3_sigma: usize,
    /// Largest |zoom position (EO) − true position|, counts.
    pub max_zoom_error_counts: f64,
    /// Observations located on good EOs.
    pub observations: usize,
    /// Observations on degraded EOs (not in the figures below).
    pub on_degraded: usize,
    /// Largest 3-D located error, mm.
    pub max_error_mm: f64,
    /// RMS 3-D located error, mm.
    pub rms_error_mm: f64,
    /// Largest located error over its horizontal σ (√(C_nn + C_ee)).
    pub max_error_over_sigma: f64,
}

/// Per zoom state, the EOs' interior against the truth and the located points against the
/// control points (`truth/control_points.csv`). `pixel_pitch_um` turns the EO's f (px) into mm.
pub fn zoom_states(
    truth_dir: &Path,
    eos: &[ExposureEo],
    rows: &[ObservationRow],
    pixel_pitch_um: f64,
) -> Result<Vec<ZoomState>, ReplayError> {
    let truth = lens_truth(truth_dir)?;
    let cps = Csv::load(&truth_dir.join("control_points.csv"))?;
    let (pid, plat, plon, ph) =
        (cps.col("id")?, cps.col("lat_deg")?, cps.col("lon_deg")?, cps.col("h_m")?);
    let ell = Ellipsoid::WGS84;
    let mut points: HashMap<String, Vector3<f64>> = HashMap::new();
    for r in &cps.rows {
        let (la, lo, h): (f64, f64, f64) = (cps.get(r, plat)?, cps.get(r, plon)?, cps.get(r, ph)?);
        points
            .insert(cps.get(r, pid)?, geodetic_to_ecef(&ell, la.to_radians(), lo.to_radians(), h));
    }
    let key = |t: &LensTruth| {
        if t.zoom_rate_per_s == 0.0 {
            format!("step {:#06x}", t.zoom_position.round() as i64)
        } else {
            "moving".to_string()
        }
    };
    let mut states: BTreeMap<String, (ZoomState, f64)> = BTreeMap::new();
    let pitch_mm = pixel_pitch_um * 1e-3;
    for eo in eos {
        let Some(t) = truth.get(&(eo.exposure.frame as i64)) else { continue };
        let (st, _) = states.entry(key(t)).or_default();
        st.eos += 1;
        st.degraded += usize::from(eo.flags.degraded);
        st.zoom_stale += usize::from(eo.flags.reasons.contains(Reasons::ZOOM_STALE));
        st.f_true_mm = st.f_true_mm.max(t.f_mm);
        let Some(i) = eo.interior else {
            st.without_interior += 1;
            continue;
        };
        let f_mm = i.focal_length_px * pitch_mm;
        let err_mm = (f_mm - t.f_mm).abs();
        st.max_f_rel_error = st.max_f_rel_error.max(err_mm / t.f_mm);
        let sigma_mm = i.sigma.focal_length_px * pitch_mm;
        if sigma_mm > 0.0 {
            st.max_f_error_over_sigma = st.max_f_error_over_sigma.max(err_mm / sigma_mm);
        }
        // (1e-9 of f: float rounding where the σ is ~0, on a lens-table node at rest.)
        st.f_beyond_3_sigma += usize::from(err_mm > 3.0 * sigma_mm + 1e-9 * t.f_mm);
        st.max_zoom_error_counts =
            st.max_zoom_error_counts.max((i.zoom_position - t.zoom_position).abs());
    }
    let eo_of: HashMap<i64, &ExposureEo> =
        eos.iter().map(|e| (e.exposure.frame as i64, e)).collect();
    for row in rows {
        let (Some(t), Some(_)) = (truth.get(&row.frame), eo_of.get(&row.frame)) else { continue };
        let Some(p_true) = points.get(&row.point_id) else { continue };
        let (st, ss) = states.entry(key(t)).or_default();
        if row.degraded {
            st.on_degraded += 1;
            continue;
        }
        let p = geodetic_to_ecef(&ell, row.lat_deg.to_radians(), row.lon_deg.to_radians(), row.h_m);
        let e_m = (p - p_true).norm();
        let sigma_m = (row.cov_neu_m2[0][0] + row.cov_neu_m2[1][1]).sqrt();
        st.observations += 1;
        st.max_error_mm = st.max_error_mm.max(e_m * 1e3);
        *ss += (e_m * 1e3).powi(2);
        if sigma_m > 0.0 {
            st.max_error_over_sigma = st.max_error_over_sigma.max(e_m / sigma_m);
        }
    }
    Ok(states
        .into_iter()
        .map(|(k, (mut st, ss))| {
            st.state = k;
            if st.observations > 0 {
                st.rms_error_mm = (ss / st.observations as f64).sqrt();
            }
            st
        })
        .collect())
}

/// The per-zoom-state table, one line a state.
pub fn table(states: &[ZoomState]) -> String {
    let mut t = String::from(
        "zoom state     f true    EOs  degraded (zoom_stale)  max |Δf|/f  max |Δf|/σ  max |Δzoom|  \
         obs   max error   RMS error  max err/σ\n",
    );
    for s in states {
        let _ = writeln!(
            t,
            "{:<13} {:7.2} mm {:5} {:6} ({:5})         {:9.2e}  {:10.2}  {:8.2} ct {:5} {:8.3} mm {:8.3} mm {:8.2}",
            s.state,
            s.f_true_mm,
            s.eos,
            s.degraded,
            s.zoom_stale,
            s.max_f_rel_error,
            s.max_f_error_over_sigma,
            s.max_zoom_error_counts,
            s.observations,
            s.max_error_mm,
            s.rms_error_mm,
            s.max_error_over_sigma,
        );
    }
    t
}

//! The adjustment report: JSON (the whole [`Calibration`]), human-readable text (parameters ± σ,
//! σ₀, flagged correlations, blunders, the Table 1 check-point layout); the residual plots are
//! [`crate::plot`]'s.

use std::fmt::Write as _;

use crate::calibrate::Calibration;
use crate::check::CheckTable;
use crate::error::CalibError;

/// JSON text of the whole result.
pub fn to_json(c: &Calibration) -> Result<String, CalibError> {
    serde_json::to_string_pretty(c).map_err(|e| CalibError::Output(e.to_string()))
}

fn table1(out: &mut String, title: &str, t: &CheckTable) {
    let _ = writeln!(out, "\n{title} ({} check points)", t.points.len());
    let _ = writeln!(out, "{:>10} {:>10} {:>10} {:>10}", "", "RMSE m", "mean m", "max m");
    for (name, s) in
        [("X (east)", t.x), ("Y (north)", t.y), ("plane", t.plane), ("height", t.height)]
    {
        let _ =
            writeln!(out, "{name:>10} {:>10.4} {:>10.4} {:>10.4}", s.rmse_m, s.mean_m, s.max_abs_m);
    }
    let n = t.points.len().max(1) as f64;
    let ms = |k: usize| t.points.iter().map(|p| p.sigma_enu_m[k].powi(2)).sum::<f64>() / n;
    let _ = writeln!(
        out,
        "  (pixel noise through the ray geometry alone: plane RMS {:.4} m, height {:.4} m)",
        (ms(0) + ms(1)).sqrt(),
        ms(2).sqrt()
    );
    if !t.skipped.is_empty() {
        let _ = writeln!(
            out,
            "  skipped, rays less than {} deg apart: {}",
            crate::check::MIN_TRIANGULATION_ANGLE_DEG,
            t.skipped
                .iter()
                .map(|p| format!(
                    "{} ({} rays, {:.2} deg)",
                    p.id, p.rays, p.triangulation_angle_deg
                ))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
}

/// Human-readable report.
pub fn to_text(c: &Calibration) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "Self-calibrating bundle adjustment");
    let _ = writeln!(
        out,
        "sigma0 a priori {:.3}, a posteriori {:.3} (image observations alone {:.3}); \
         redundancy {}; image points used {}; iterations {}",
        c.sigma0_apriori,
        c.sigma0_aposteriori,
        c.sigma0_image,
        c.redundancy,
        c.image_observations_used,
        c.iterations
    );
    let _ = writeln!(
        out,
        "image residual RMS u {:.3} px, v {:.3} px",
        c.image_rms_px[0], c.image_rms_px[1]
    );
    if let Some(o) = &c.options {
        let _ = writeln!(
            out,
            "model: drift {:?} {:?}; POS errors {}; covariance {}",
            o.drift.terms,
            o.drift.grouping,
            match o.pos_correlation_time_s.filter(|_| o.pos_errors_correlated()) {
                Some(t) => format!("Gauss–Markov, τ {t:?} s"),
                None => "white".into(),
            },
            match (o.scale_covariance_by_sigma0, o.pos_errors_correlated()) {
                (false, _) => "a priori",
                (true, false) => "scaled by the a posteriori σ₀²",
                (true, true) => "sandwich, image part scaled by the image σ₀²",
            }
        );
        if o.drift.terms == crate::model::DriftTerms::None && o.pos_errors_correlated() {
            let _ = writeln!(
                out,
                "note: no drift terms — the lever arm, boresight and azimuth zero carry this \
                 flight's POS bias; their σ include it (the POS error model above)"
            );
        }
    }
    let _ = writeln!(
        out,
        "\n{:<26} {:>14} {:>14} {:>12} {:>6}",
        "parameter", "initial", "estimate", "sigma", "unit"
    );
    for p in &c.parameters {
        let _ = writeln!(
            out,
            "{:<26} {:>14.6} {:>14.6} {:>12.6} {:>6}{}",
            p.name,
            p.initial,
            p.value,
            p.sigma,
            p.unit,
            if p.fixed { "  fixed, prior σ (consider)" } else { "" }
        );
    }
    let fixed: Vec<&crate::calibrate::ParamEstimate> =
        c.parameters.iter().filter(|p| p.fixed).collect();
    if !fixed.is_empty() {
        let _ = writeln!(
            out,
            "\nheld fixed at their starting value, with their prior σ (consider parameters): {}",
            fixed
                .iter()
                .map(|p| format!("{} ± {:.6} {}", p.name, p.sigma, p.unit))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(
            out,
            "  their effect is included (consider): every σ above and the correlations carry \
             the error of the fixed values as far as the free parameters absorb it"
        );
    }
    if !c.undetermined.is_empty() {
        let _ = writeln!(out, "\nNOT DETERMINED by this data (do not use this calibration):");
        for u in &c.undetermined {
            let _ = writeln!(out, "  {:<24} {}", u.name, u.reason);
        }
        let names: Vec<&str> = c.undetermined.iter().map(|u| u.name.as_str()).collect();
        let _ = writeln!(out, "  to separate them: {}", crate::determinable::advice(&names));
    }
    if c.high_correlations.is_empty() {
        let _ = writeln!(out, "\nno high correlations");
    } else {
        let _ = writeln!(out, "\nhigh correlations:");
        for h in &c.high_correlations {
            let _ = writeln!(out, "  {:<24} {:<24} {:+.3}", h.a, h.b, h.rho);
        }
    }
    let no_drift = c.options.is_some_and(|o| o.drift.terms == crate::model::DriftTerms::None);
    for d in c.drift.iter().filter(|_| !no_drift) {
        let _ = writeln!(
            out,
            "drift group {} (t_ref {} ns): constant {:?}, rate /s {:?}",
            d.group, d.ref_gps_ns, d.constant, d.rate
        );
    }
    if c.blunders.is_empty() {
        let _ = writeln!(out, "\nno blunders");
    } else {
        let _ = writeln!(out, "\nexcluded blunders ({}):", c.blunders.len());
        for b in &c.blunders {
            let _ = writeln!(
                out,
                "  exposure {} point {}: residual ({:+.2}, {:+.2}) px, test {:.1}, round {}",
                b.exposure, b.point_id, b.residual_px[0], b.residual_px[1], b.test_value, b.round
            );
        }
    }
    if let Some(t) = &c.check_before {
        table1(&mut out, "check points before calibration", t);
    }
    if let Some(t) = &c.check {
        table1(&mut out, "check points after calibration", t);
    }
    out
}

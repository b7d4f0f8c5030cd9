//! The accuracy report: located control points against their surveyed truth, in the layout of
//! the reference paper's Table 1 (RMSE, mean residual, max residual for X, Y, plane, height),
//! with podd's own predicted accuracy and consistency figures beside it.
//!
//! Conventions: residual = located − truth; X = north, Y = east (local NED at each point, or grid
//! northing/easting when the points are given on a grid — [`Report::axes`] says which).
//! `rmse_plane_m` is radial, `√mean(dx² + dy²)`; the paper's "plane" figure is per axis,
//! `√((RMSE_X² + RMSE_Y²)/2)`, reported as `rmse_plane_per_axis_m`.

use serde::Serialize;

/// One located observation of a control point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    /// Located − truth, north (m).
    pub dx_m: f64,
    /// Located − truth, east (m).
    pub dy_m: f64,
    /// Predicted covariance of (north, east), m²: `[[σxx, σxy], [σxy, σyy]]`.
    pub cov_m2: [[f64; 2]; 2],
}

impl Residual {
    /// Normalised estimation error squared, `eᵀ C⁻¹ e` (χ² with 2 dof when C is honest).
    pub fn nees(&self) -> f64 {
        let [[a, b], [_, d]] = self.cov_m2;
        let det = a * d - b * b;
        if det <= 0.0 {
            return f64::INFINITY;
        }
        (d * self.dx_m * self.dx_m - 2.0 * b * self.dx_m * self.dy_m + a * self.dy_m * self.dy_m)
            / det
    }
}

/// Paper's Table 1 (40 m, 99 points): RMSE, mean residual, max residual, per row.
pub const PAPER_TABLE1: [(&str, [f64; 3]); 4] = [
    ("X", [0.078, -0.156, 0.178]),
    ("Y", [0.067, -0.138, -0.157]),
    ("plane", [0.074, 0.211, 0.205]),
    ("height", [0.045, 0.234, 0.254]),
];

/// The report, with the fixed keys of the JSON schema.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Scenario name.
    pub scenario: String,
    /// What X and Y are.
    pub axes: &'static str,
    /// Located observations.
    pub observations: usize,
    /// Distinct control points observed.
    pub points: usize,
    /// RMSE of X (north) residuals.
    pub rmse_x_m: f64,
    /// RMSE of Y (east) residuals.
    pub rmse_y_m: f64,
    /// Radial plane RMSE, √mean(dx²+dy²).
    pub rmse_plane_m: f64,
    /// The paper's plane convention, √((RMSE_X²+RMSE_Y²)/2).
    pub rmse_plane_per_axis_m: f64,
    /// Height RMSE from multi-ray intersection (every ray of a point, weighted by its σ);
    /// `None` when no point was intersected.
    pub rmse_h_m: Option<f64>,
    /// The height RMSE podd's covariances predict for those heights, √mean(σ_h²) (the rays'
    /// pose errors correlated over the POS's correlation time; `None` without heights).
    pub predicted_rmse_h_m: Option<f64>,
    /// Mean X residual.
    pub mean_x_m: f64,
    /// Mean Y residual.
    pub mean_y_m: f64,
    /// Largest radial plane residual.
    pub max_plane_m: f64,
    /// Largest |X| residual, signed.
    pub max_x_m: f64,
    /// Largest |Y| residual, signed.
    pub max_y_m: f64,
    /// Mean height residual (multi-ray), if any.
    pub mean_h_m: Option<f64>,
    /// Largest |height| residual, signed, if any.
    pub max_h_m: Option<f64>,
    /// √mean(trace C): the plane RMSE podd's own covariances predict.
    pub predicted_rmse_plane_m: f64,
    /// Mean NEES (2-D): 2 when covariances are honest.
    pub nees_mean: f64,
    /// RMS of (exposure time used − true exposure time), ns.
    pub alignment_rms_ns: f64,
    /// Largest |exposure time used − true exposure time|, ns.
    pub alignment_max_ns: i64,
    /// Exposures fused.
    pub exposures: usize,
    /// Exposures flagged degraded.
    pub degraded_exposures: usize,
    /// Degraded exposures per reason (`uncalibrated`, `pos_stale`, …), in the reasons' order.
    pub degraded_reasons: Vec<(String, usize)>,
    /// NEES per decile of predicted σ: the observations sorted by √trace C and cut into ten
    /// equal-count bins; honest covariances give 2 in every bin, not only on average.
    pub nees_deciles: Vec<NeesDecile>,
    /// Every other input stream's sample-time alignment ([`crate::alignment`]); empty until
    /// the run's sample times are attached with [`Report::with_alignment`].
    pub sample_alignment: Vec<StreamAlignment>,
    /// Whether the run is on the reference paper's rig (the `tower-crane` scenarios: 40 m,
    /// 99 points), so that its Table 1 is a fair comparison and is printed beside podd's.
    pub paper_rig: bool,
}

/// The scenarios that model the reference paper's rig ([`Report::paper_rig`]).
pub fn is_paper_rig(scenario: &str) -> bool {
    scenario == "tower-crane" || scenario.starts_with("tower-crane-")
}

/// One decile of predicted σ ([`Report::nees_deciles`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NeesDecile {
    /// Smallest predicted σ in the bin, √trace C, m.
    pub sigma_from_m: f64,
    /// Largest, m.
    pub sigma_to_m: f64,
    /// Observations in the bin.
    pub observations: usize,
    /// Mean NEES (2 dof) of the bin.
    pub nees_mean: f64,
    /// RMS radial error over RMS predicted σ in the bin (1 when honest).
    pub rmse_over_predicted: f64,
}

/// [`NeesDecile`]s of `r` (none below 20 observations).
pub fn nees_deciles(r: &[Residual]) -> Vec<NeesDecile> {
    if r.len() < 20 {
        return Vec::new();
    }
    let sigma = |e: &Residual| (e.cov_m2[0][0] + e.cov_m2[1][1]).sqrt();
    let mut v: Vec<&Residual> = r.iter().collect();
    v.sort_by(|a, b| sigma(a).total_cmp(&sigma(b)));
    (0..10)
        .map(|k| {
            let bin = &v[k * v.len() / 10..(k + 1) * v.len() / 10];
            let n = bin.len() as f64;
            let e2: f64 = bin.iter().map(|e| e.dx_m * e.dx_m + e.dy_m * e.dy_m).sum::<f64>() / n;
            let s2: f64 = bin.iter().map(|e| sigma(e).powi(2)).sum::<f64>() / n;
            NeesDecile {
                sigma_from_m: sigma(bin[0]),
                sigma_to_m: sigma(bin[bin.len() - 1]),
                observations: bin.len(),
                nees_mean: bin.iter().map(|e| e.nees()).sum::<f64>() / n,
                rmse_over_predicted: (e2 / s2).sqrt(),
            }
        })
        .collect()
}

/// The NEES-per-decile lines of the report table.
pub fn nees_table(d: &[NeesDecile]) -> String {
    let mut s =
        String::from("NEES per decile of predicted σ (2 = honest): σ from–to m  NEES  RMSE/σ\n");
    for (k, x) in d.iter().enumerate() {
        s += &format!(
            "  {:>2}  {:.4}–{:.4}  {:5.2}  {:5.2}\n",
            k + 1,
            x.sigma_from_m,
            x.sigma_to_m,
            x.nees_mean,
            x.rmse_over_predicted
        );
    }
    s
}

/// Inputs the report is computed from.
#[derive(Debug, Clone, Default)]
pub struct ReportInputs {
    /// Scenario name.
    pub scenario: String,
    /// Plane residuals with their predicted covariance.
    pub residuals: Vec<Residual>,
    /// Distinct point ids behind the residuals.
    pub points: usize,
    /// Height residuals from multi-ray intersections (m).
    pub height_residuals_m: Vec<f64>,
    /// podd's predicted 1σ of those heights (m), same order; may be empty.
    pub height_sigmas_m: Vec<f64>,
    /// Exposure time errors (used − truth), ns.
    pub alignment_errors_ns: Vec<i64>,
    /// Exposures fused.
    pub exposures: usize,
    /// Exposures flagged degraded.
    pub degraded_exposures: usize,
    /// Degraded exposures per reason.
    pub degraded_reasons: Vec<(String, usize)>,
    /// Whether X/Y are grid northing/easting rather than local north/east.
    pub grid: bool,
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 { f64::NAN } else { (s / n as f64).sqrt() }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn max_abs_signed(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, |m: f64, x| if x.abs() > m.abs() { x } else { m })
}

impl Report {
    /// Compute every figure from the inputs.
    pub fn compute(inp: &ReportInputs) -> Report {
        let r = &inp.residuals;
        let rmse_x = rms(r.iter().map(|e| e.dx_m));
        let rmse_y = rms(r.iter().map(|e| e.dy_m));
        let h = &inp.height_residuals_m;
        Report {
            scenario: inp.scenario.clone(),
            axes: if inp.grid { "x=grid northing, y=grid easting" } else { "x=north, y=east" },
            observations: r.len(),
            points: inp.points,
            rmse_x_m: rmse_x,
            rmse_y_m: rmse_y,
            rmse_plane_m: rms(r.iter().map(|e| e.dx_m.hypot(e.dy_m))),
            rmse_plane_per_axis_m: ((rmse_x * rmse_x + rmse_y * rmse_y) / 2.0).sqrt(),
            rmse_h_m: (!h.is_empty()).then(|| rms(h.iter().copied())),
            predicted_rmse_h_m: (!inp.height_sigmas_m.is_empty())
                .then(|| rms(inp.height_sigmas_m.iter().copied())),
            mean_x_m: mean(r.iter().map(|e| e.dx_m)),
            mean_y_m: mean(r.iter().map(|e| e.dy_m)),
            max_plane_m: r.iter().map(|e| e.dx_m.hypot(e.dy_m)).fold(0.0, f64::max),
            max_x_m: max_abs_signed(r.iter().map(|e| e.dx_m)),
            max_y_m: max_abs_signed(r.iter().map(|e| e.dy_m)),
            mean_h_m: (!h.is_empty()).then(|| mean(h.iter().copied())),
            max_h_m: (!h.is_empty()).then(|| max_abs_signed(h.iter().copied())),
            predicted_rmse_plane_m: mean(r.iter().map(|e| e.cov_m2[0][0] + e.cov_m2[1][1])).sqrt(),
            nees_mean: mean(r.iter().map(Residual::nees)),
            alignment_rms_ns: rms(inp.alignment_errors_ns.iter().map(|&e| e as f64)),
            alignment_max_ns: inp.alignment_errors_ns.iter().map(|e| e.abs()).max().unwrap_or(0),
            exposures: inp.exposures,
            degraded_exposures: inp.degraded_exposures,
            degraded_reasons: inp.degraded_reasons.clone(),
            nees_deciles: nees_deciles(r),
            sample_alignment: Vec::new(),
            paper_rig: is_paper_rig(&inp.scenario),
        }
    }

    /// The report with the run's per-stream sample-time alignment.
    pub fn with_alignment(mut self, alignment: Vec<StreamAlignment>) -> Self {
        self.sample_alignment = alignment;
        self
    }

    /// The human-readable table: the paper's Table 1 layout, with the paper's figures beside
    /// podd's on the paper's rig.
    pub fn table(&self) -> String {
        let cm = |v: f64| if v.is_finite() { fixed(v, 8, 4) } else { "       —".into() };
        let opt = |v: Option<f64>| v.map_or("       —".to_string(), cm);
        let mut s = String::new();
        s += &format!(
            "Accuracy statistics — {} ({}), residual = located − surveyed, metres\n",
            self.scenario, self.axes
        );
        if self.paper_rig {
            s +=
                "                 |        podd                   |        paper (Table 1, 40 m)\n";
            s += "                 |    RMSE     mean      max     |    RMSE     mean      max\n";
        } else {
            s += "                 |        podd\n";
            s += "                 |    RMSE     mean      max\n";
        }
        let rows = [
            ("X", cm(self.rmse_x_m), cm(self.mean_x_m), cm(self.max_x_m)),
            ("Y", cm(self.rmse_y_m), cm(self.mean_y_m), cm(self.max_y_m)),
            (
                "plane (per axis)",
                cm(self.rmse_plane_per_axis_m),
                "       —".into(),
                cm(self.max_plane_m),
            ),
            ("height", opt(self.rmse_h_m), opt(self.mean_h_m), opt(self.max_h_m)),
        ];
        for ((name, a, b, c), (_, p)) in rows.iter().zip(PAPER_TABLE1.iter()) {
            if self.paper_rig {
                s += &format!(
                    "{name:<16} | {a} {b} {c}     | {} {} {}\n",
                    fixed(p[0], 8, 3),
                    fixed(p[1], 8, 3),
                    fixed(p[2], 8, 3)
                );
            } else {
                s += &format!("{name:<16} | {a} {b} {c}\n");
            }
        }
        if self.observations == 0 {
            s += "no observation on a non-degraded EO: nothing to score (podd flagged every EO that saw a point as degraded)\n";
        } else {
            s += &format!(
                "plane radial RMSE {} m; predicted by podd's covariances {} m; NEES mean {} (2 = honest)\n",
                fixed(self.rmse_plane_m, 0, 4),
                fixed(self.predicted_rmse_plane_m, 0, 4),
                fixed(self.nees_mean, 0, 2)
            );
        }
        if let Some(line) = nees_verdict(self.nees_mean, self.observations) {
            s += &line;
        }
        if let (Some(h), Some(p)) = (self.rmse_h_m, self.predicted_rmse_h_m) {
            s += &format!(
                "height RMSE {} m (multi-ray: every ray of a point, weighted); predicted by podd's covariances {} m (pose errors correlated over the POS's correlation time)\n",
                fixed(h, 0, 4),
                fixed(p, 0, 4)
            );
        }
        let reasons = if self.degraded_reasons.is_empty() {
            String::new()
        } else {
            let r: Vec<String> =
                self.degraded_reasons.iter().map(|(n, k)| format!("{n} {k}")).collect();
            format!(": {}", r.join(", "))
        };
        s += &format!(
            "{} observations of {} points in {} exposures ({} degraded{reasons}); exposure-time alignment RMS {:.0} ns, max {} ns\n",
            self.observations,
            self.points,
            self.exposures,
            self.degraded_exposures,
            self.alignment_rms_ns,
            self.alignment_max_ns
        );
        s += &nees_table(&self.nees_deciles);
        if !self.sample_alignment.is_empty() {
            s += &alignment_table(&self.sample_alignment);
        }
        s
    }
}

/// `v` with `prec` decimals, right-aligned in `width`; a value that rounds to zero prints
/// without a sign (no `-0.0000`).
pub fn fixed(v: f64, width: usize, prec: usize) -> String {
    let half_ulp = 0.5 * 10f64.powi(-(prec as i32));
    let v = if v.abs() < half_ulp { 0.0 } else { v };
    format!("{v:width$.prec$}")
}

/// One line saying what an off NEES mean means, or `None` when it is within the band an honest
/// covariance gives: the mean of `n` χ²(2) values has standard error 2/√n, but neighbouring
/// observations share an EO's error, so the band is taken as 2 ± max(0.5, 6/√n).
pub fn nees_verdict(nees_mean: f64, n: usize) -> Option<String> {
    if !nees_mean.is_finite() || n == 0 {
        return None;
    }
    let band = (6.0 / (n as f64).sqrt()).max(0.5);
    if (nees_mean - 2.0).abs() <= band {
        return None;
    }
    let scale = (nees_mean / 2.0).sqrt();
    Some(if nees_mean > 2.0 {
        format!(
            "NEES {} is above 2: the errors are about {}× the σ podd predicts — podd is over-confident here; treat its σ as {}× too small\n",
            fixed(nees_mean, 0, 2),
            fixed(scale, 0, 2),
            fixed(scale, 0, 2)
        )
    } else {
        format!(
            "NEES {} is below 2: the errors are about {}× the σ podd predicts — podd is cautious here (its σ are larger than its errors)\n",
            fixed(nees_mean, 0, 2),
            fixed(scale, 0, 2)
        )
    })
}

/// One stream's sample-time alignment figures ([`crate::alignment`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StreamAlignment {
    /// Stream name (see the module table).
    pub stream: &'static str,
    /// Samples matched with a truth instant.
    pub samples: usize,
    /// Samples with no truth instant within half the stream's period.
    pub unmatched: usize,
    /// Mean error (podd − truth), ns.
    pub mean_ns: f64,
    /// RMS error, ns.
    pub rms_ns: f64,
    /// Largest |error|, ns.
    pub max_abs_ns: i64,
    /// RMS error over the samples after the start-up ([`crate::evaluate::START_UP_NS`] after the
    /// run's first POS epoch), ns: before it the clock models rest on the least data.
    pub rms_after_start_up_ns: f64,
    /// Median |error|, ns.
    pub median_abs_ns: i64,
    /// Median of podd's own 1σ for these samples, ns (0 where podd takes the time as exact).
    pub median_sigma_ns: f64,
    /// Samples whose |error| exceeds 3 × podd's σ (+1 µs for the times podd takes as exact):
    /// a time podd was sure of and had wrong. None where podd states no σ (the POS frame
    /// start, which only feeds the envelope's minima).
    pub beyond_3_sigma: Option<usize>,
}

/// The alignment lines of the report table.
fn alignment_table(alignment: &[StreamAlignment]) -> String {
    let mut s = String::from(
        "sample-time alignment, podd − truth, µs:      samples (unmatched)    mean     RMS  RMS>2.5s  median|e|     max  median σ  >3σ\n",
    );
    for a in alignment {
        s += &format!(
            "  {:<26} {:>7} ({:>3}) {:>9.3} {:>7.3} {:>9.3} {:>9.3} {:>9.3} {:>9} {:>4}\n",
            a.stream,
            a.samples,
            a.unmatched,
            a.mean_ns * 1e-3,
            a.rms_ns * 1e-3,
            a.rms_after_start_up_ns * 1e-3,
            a.median_abs_ns as f64 * 1e-3,
            a.max_abs_ns as f64 * 1e-3,
            if a.beyond_3_sigma.is_some() {
                format!("{:.3}", a.median_sigma_ns * 1e-3)
            } else {
                "—".to_string()
            },
            a.beyond_3_sigma.map_or("—".to_string(), |n| n.to_string())
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_by_hand() {
        let c = [[0.01, 0.0], [0.0, 0.04]];
        let inp = ReportInputs {
            scenario: "t".into(),
            residuals: vec![
                Residual { dx_m: 0.3, dy_m: 0.4, cov_m2: c },
                Residual { dx_m: -0.1, dy_m: 0.0, cov_m2: c },
            ],
            points: 2,
            height_residuals_m: vec![0.2, -0.4],
            height_sigmas_m: vec![0.3, 0.4],
            alignment_errors_ns: vec![300, -400],
            exposures: 5,
            degraded_exposures: 1,
            degraded_reasons: vec![("pos_stale".into(), 1)],
            grid: false,
        };
        let r = Report::compute(&ReportInputs { scenario: "tower-crane".into(), ..inp.clone() });
        assert!((r.predicted_rmse_h_m.unwrap() - 0.125f64.sqrt()).abs() < 1e-12);
        assert!((r.rmse_x_m - (0.1f64 / 2.0).sqrt()).abs() < 1e-12); // (0.09+0.01)/2
        assert!((r.rmse_y_m - (0.16f64 / 2.0).sqrt()).abs() < 1e-12);
        assert!((r.rmse_plane_m - (0.26f64 / 2.0).sqrt()).abs() < 1e-12); // (0.25+0.01)/2
        assert!((r.rmse_plane_per_axis_m - (0.13f64 / 2.0).sqrt()).abs() < 1e-12);
        assert!((r.max_plane_m - 0.5).abs() < 1e-12);
        assert!((r.max_x_m - 0.3).abs() < 1e-12);
        assert!((r.rmse_h_m.unwrap() - (0.1f64).sqrt()).abs() < 1e-12); // (0.04+0.16)/2
        assert!((r.predicted_rmse_plane_m - 0.05f64.sqrt()).abs() < 1e-12);
        // NEES: 0.09/0.01 + 0.16/0.04 = 13; 0.01/0.01 = 1 → mean 7.
        assert!((r.nees_mean - 7.0).abs() < 1e-12);
        assert!((r.alignment_rms_ns - 353.553_390_593_273_8).abs() < 1e-9);
        assert_eq!(r.alignment_max_ns, 400);
        assert!(r.table().contains("0.078"));
        // Not the paper's rig ("t"): no paper column.
        assert!(
            !Report::compute(&ReportInputs { scenario: "t".into(), ..inp.clone() })
                .table()
                .contains("0.078")
        );
    }

    #[test]
    fn no_negative_zero_and_an_off_nees_is_explained() {
        assert_eq!(fixed(-0.00004, 8, 4), "  0.0000");
        assert_eq!(fixed(-0.00005, 8, 4), " -0.0001");
        assert_eq!(fixed(0.0, 0, 2), "0.00");
        assert_eq!(nees_verdict(2.2, 500), None);
        let hi = nees_verdict(8.0, 500).unwrap();
        assert!(hi.contains("2.00×") && hi.contains("over-confident"), "{hi}");
        assert!(nees_verdict(0.5, 500).unwrap().contains("cautious"));
        assert_eq!(nees_verdict(f64::NAN, 10), None);
    }

    #[test]
    fn deciles_sort_by_predicted_sigma() {
        // 100 observations; σ² per axis = k+1 (k = 0..99), error (√(k+1), 0): NEES 1 each;
        // the largest-σ tenth made 3× too large in error: NEES 9 there.
        let r: Vec<Residual> = (0..100)
            .rev()
            .map(|k| {
                let v = f64::from(k + 1);
                let scale = if k >= 90 { 3.0 } else { 1.0 };
                Residual { dx_m: scale * v.sqrt(), dy_m: 0.0, cov_m2: [[v, 0.0], [0.0, v]] }
            })
            .collect();
        let d = nees_deciles(&r);
        assert_eq!(d.len(), 10);
        assert!(d.iter().all(|x| x.observations == 10));
        assert!((d[0].sigma_from_m - 2f64.sqrt()).abs() < 1e-12);
        assert!((d[9].sigma_to_m - 200f64.sqrt()).abs() < 1e-12);
        assert!(d[..9].iter().all(|x| (x.nees_mean - 1.0).abs() < 1e-12));
        assert!((d[9].nees_mean - 9.0).abs() < 1e-12);
        assert!(nees_deciles(&r[..19]).is_empty());
    }
}

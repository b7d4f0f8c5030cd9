//! Which free parameters the data did not determine.
//!
//! A bundle adjustment always returns numbers; on a geometry that cannot separate some
//! parameters (a fixed nadir gimbal over flat ground: boresight, encoder zeros and lever arm
//! trade against each other) those numbers are arbitrary and their covariance is numerically
//! broken. A parameter is *undetermined* when
//!
//! * it is correlated with another at |ρ| ≥ [`RHO_LIMIT`] — indistinguishable from ±1 — or the
//!   correlation is not a number or beyond ±1, which only a normal matrix that lost rank
//!   gives (honest data can be highly correlated: the near-perfect-POS tower crane has
//!   boresight yaw ↔ principal point x at +0.9998 and still recovers the truth within its σ),
//!   or
//! * its σ, or its change from the starting value, exceeds what the physics of a mounting
//!   allows ([`Bound`]): a boresight misalignment is a fraction of a degree, not 17 000°.
//!
//! Judged on the adjustment's own covariance, before the consider parameters' priors enter
//! it ([`crate::consider`]: those make a fixed value and what absorbs it correlated near ±1
//! by design).
//!
//! The caller refuses such a result (podctl exits non-zero and writes no calibration file) and
//! says which flight geometry would separate the parameters, or which to `--fix`.

use serde::{Deserialize, Serialize};

/// One estimated parameter as this module judges it (report units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate<'a> {
    /// Name (`boresight_roll`, …).
    pub name: &'a str,
    /// Unit of the values.
    pub unit: &'a str,
    /// Starting value.
    pub initial: f64,
    /// Estimate.
    pub value: f64,
    /// 1σ.
    pub sigma: f64,
}

/// |ρ| at or beyond which two parameters are not separated by the data.
pub const RHO_LIMIT: f64 = 0.99999;

/// Physical bound on one parameter: largest credible σ and change from the start value, in
/// the parameter's report unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// Largest credible 1σ.
    pub sigma: f64,
    /// Largest credible |estimate − start|.
    pub change: f64,
}

/// The bound for parameter `name` whose start value is `initial` (report units), if any.
pub fn bound(name: &str, initial: f64) -> Option<Bound> {
    // A zoom step's interior parameter (`focal_length@0x2000`) is bound as the plain one.
    Some(match crate::params::base_name(name) {
        // A mounting's misalignment: degrees at most; a calibration to ≤ 1° σ.
        "boresight_roll" | "boresight_pitch" | "boresight_yaw" => {
            Bound { sigma: 1.0, change: 10.0 }
        }
        "azimuth_zero_offset" | "elevation_zero_offset" => Bound { sigma: 1.0, change: 10.0 },
        // A lever arm is measured with a tape to centimetres; a metre is a wrong model.
        "lever_arm_x" | "lever_arm_y" | "lever_arm_z" => Bound { sigma: 0.5, change: 1.0 },
        // Focal length: a lens's nominal value is good to a few per cent.
        "focal_length" => Bound { sigma: 0.02 * initial.abs(), change: 0.1 * initial.abs() },
        "principal_point_x0" | "principal_point_y0" => Bound { sigma: 50.0, change: 200.0 },
        _ => return None,
    })
}

/// A parameter the data did not determine, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Undetermined {
    /// Parameter name.
    pub name: String,
    /// Why (correlation with which parameter, or which bound).
    pub reason: String,
}

/// The undetermined parameters among `parameters` given their correlation matrix (same order
/// as `names`).
pub fn undetermined(
    parameters: &[Estimate<'_>],
    names: &[String],
    correlation: &[Vec<f64>],
) -> Vec<Undetermined> {
    let mut out: Vec<Undetermined> = Vec::new();
    let mut push = |name: &str, reason: String| {
        if !out.iter().any(|u| u.name == name) {
            out.push(Undetermined { name: name.to_string(), reason });
        }
    };
    for (a, row) in correlation.iter().enumerate() {
        for (b, &rho) in row.iter().enumerate() {
            if a == b {
                continue;
            }
            if !rho.is_finite() || rho.abs() >= RHO_LIMIT {
                push(&names[a], format!("correlation {rho:+.4} with {}", names[b]));
            }
        }
    }
    for p in parameters {
        if !p.sigma.is_finite() || !p.value.is_finite() {
            push(p.name, format!("σ {} / value {} is not a number", p.sigma, p.value));
            continue;
        }
        if let Some(b) = bound(p.name, p.initial) {
            if p.sigma > b.sigma {
                push(
                    p.name,
                    format!("σ {:.6} {} beyond {:.6} {}", p.sigma, p.unit, b.sigma, p.unit),
                );
            } else if (p.value - p.initial).abs() > b.change {
                push(
                    p.name,
                    format!(
                        "moved {:+.6} {} from {:.6}, beyond ±{:.6} {}",
                        p.value - p.initial,
                        p.unit,
                        p.initial,
                        b.change,
                        p.unit
                    ),
                );
            }
        }
    }
    out
}

/// What flight geometry would separate `names`, in one sentence.
pub fn advice(names: &[&str]) -> String {
    let has = |p: &str| names.iter().any(|n| n.starts_with(p));
    let mut s = Vec::new();
    if has("boresight") || has("azimuth_zero") || has("elevation_zero") {
        s.push(
            "vary the gimbal elevation and azimuth during the flight (boresight and encoder \
             zeros only separate when the camera looks along different gimbal axes)",
        );
    }
    if has("lever_arm") {
        s.push(
            "turn the heading (opposite and crossing strips) and change the height: a lever arm \
             only shows against attitude when it is seen from several directions",
        );
    }
    if has("focal_length") || has("principal_point") {
        s.push("use points at different heights or ranges (focal length trades with range)");
    }
    if names.iter().any(|n| n.starts_with("principal_point") && n.contains('@')) {
        s.push(
            "at a narrow zoom step a principal-point offset is a rotation of offset/f, so it \
             trades with the boresight and the POS attitude bias: hold the principal point \
             (--fix principal_point, its stated σ then enters as a consider parameter) or fly \
             longer than the POS attitude's correlation time",
        );
    }
    s.push("or fix the parameters with --fix and their measured values");
    s.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(name: &str, initial: f64, value: f64, sigma: f64) -> Estimate<'_> {
        Estimate { name, unit: "deg", initial, value, sigma }
    }

    #[test]
    fn the_fixed_nadir_failure_is_named() {
        // What podctl calibrate wrote for a fixed-nadir tower-crane recording.
        let params = vec![
            p("boresight_roll", 0.0, 17183.359463, 3000.0),
            p("azimuth_zero_offset", 0.0, 0.01, 0.005),
            p("lever_arm_z", 0.25, 1.835, 0.2),
            p("focal_length", 3090.9, 2966.8, 10.0),
            p("boresight_pitch", 0.0, 0.02, 0.001),
        ];
        let names: Vec<String> = params.iter().map(|x| x.name.to_string()).collect();
        let mut rho = vec![vec![0.0; 5]; 5];
        for (k, row) in rho.iter_mut().enumerate() {
            row[k] = 1.0;
        }
        rho[0][1] = -1.004;
        rho[1][0] = -1.004;
        let u = undetermined(&params, &names, &rho);
        let got: Vec<&str> = u.iter().map(|x| x.name.as_str()).collect();
        // (−4 % of focal length alone is within what a lens's nominal value allows.)
        assert_eq!(got, ["boresight_roll", "azimuth_zero_offset", "lever_arm_z"]);
        assert!(u[2].reason.contains("moved +1.585"), "{}", u[2].reason);
        assert!(advice(&got).contains("gimbal elevation") && advice(&got).contains("--fix"));
        // A well-determined set passes.
        let ok = vec![p("boresight_roll", 0.0, 0.05, 0.001), p("lever_arm_z", 0.25, 0.27, 0.01)];
        let names: Vec<String> = ok.iter().map(|x| x.name.to_string()).collect();
        assert!(undetermined(&ok, &names, &[vec![1.0, 0.3], vec![0.3, 1.0]]).is_empty());
    }
}

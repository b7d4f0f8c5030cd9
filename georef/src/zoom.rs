//! A zoom lens: the interior orientation as a function of the zoom encoder position.
//!
//! # The table
//!
//! A calibration gives the interior orientation at a few zoom positions, the *nodes*
//! ([`LensNode`]): the zoom encoder position (Sony's scale, 0x0000 wide … 0x4000 optical tele,
//! as VISCA's `CAM_ZoomPosInq` reports it), the focal length (px), the principal point offset
//! from the image centre (px, x right, y down, as [`crate::camera::CameraConfig`]), the
//! Brown–Conrady terms (the normalised convention of [`crate::camera`]) and a 1σ per parameter
//! ([`InteriorSigmas`]).
//!
//! # Focus, the second index
//!
//! A node may carry the focus encoder position it was calibrated at (`focus`, Sony's scale
//! 0x1000 far … 0xC000 near, as `CAM_FocusPosInq` reports it). Nodes at the same zoom position
//! and different focus form a *column*: a lens breathes (its focal length and distortion
//! change slightly with the focus distance), and a column gives the interior orientation
//! along the focus at that zoom. A table in which no node carries `focus` is indexed by zoom
//! only and answers exactly as before focus existed (the same arithmetic, not merely the same
//! values); a column of one node is taken as independent of focus.
//!
//! At a zoom position `z` and focus `φ`, each column near `z` is first evaluated at `φ`:
//! linearly in focus between its two nodes around `φ` (f itself, not ln f, so that a linear
//! breathing is reproduced exactly), clamped to the column's calibrated focus range; then the
//! column values are interpolated along the zoom as below (PCHIP, ln f). The table is refused
//! unless f is strictly monotone along the zoom *at every focus*: the difference of two
//! neighbouring columns is piecewise linear in φ, so it is checked at every focus node of
//! either column. Beyond a column's focus range the clamped value's error is taken as the
//! edge segment's slope times the distance (added to σ); a focus known to `σ_φ` adds
//! `|∂p/∂φ|·σ_φ`. When the focus is **unknown** (no focus reading) and the table has focus
//! dependence, each column answers at the middle of its focus range and its half-spread
//! over the range, as the half-width of a uniform error (`|p(φ_max) − p(φ_min)|/(2√3)`), is
//! added to σ: honest, and as large as the table's breathing.
//!
//! # Between the nodes
//!
//! Every parameter is interpolated over the position by a shape-preserving piecewise cubic
//! Hermite interpolant (PCHIP, Fritsch & Carlson 1980, *SIAM J. Numer. Anal.* 17(2); the slope
//! choice of Fritsch & Butland 1984 with the three-point end slopes as in Moler, *Numerical
//! Computing with MATLAB* §3.6): it passes through every node, is C¹, and on each interval it
//! stays between the two node values and is monotone wherever the data are. The focal length
//! is interpolated as `ln f`, so that it is exactly geometric between equal ratios (a zoom's
//! focal length grows roughly exponentially with the encoder) and, the table being refused
//! unless f is strictly monotone, the interpolated f is strictly monotone too. The node σ are
//! interpolated by PCHIP as well (which keeps them ≥ 0: PCHIP never leaves the node range on
//! an interval).
//!
//! # The interpolation error term
//!
//! Between nodes the interpolated value is not a measurement: it carries the error of the
//! interpolation itself. For a parameter `y(z)` with bounded derivatives, linear interpolation
//! on an interval of width `h` errs by `e_L(z) = ½ y''(ξ)(z − a)(b − z)` (≤ h²/8·max|y''|).
//! PCHIP's slopes (the harmonic mean of the neighbouring secants) are good to
//! `O(h²·y''²/y')`, so where `y'` is not small against `h·y''` its error `e_P` is `O(h³)`,
//! well below `e_L`; where `y'` is small (the wide end of a zoom, where `d ln f/dz → 0`) it
//! degrades towards `e_L`. Their disagreement `|P(z) − L(z)| = |e_L(z) − e_P(z)|` is then an
//! estimate of the larger, linear error, and it is what is added to each parameter's σ (in
//! quadrature): `e(z) = |P(z) − L(z)|` (for the focal length, `f·|P_ln f − L_ln f|`), zero at
//! the nodes, largest mid-interval, large where the table is too coarse for the lens. The test
//! `held_out_focal_length_error_is_below_the_bound_with_nine_nodes` checks against an analytic
//! lens like podsim's that the true error stays below both the linear bound and this term. It
//! is an estimate, not a strict bound: a table whose nodes skip a feature narrower than their
//! spacing is wrong in a way no interpolant can see.
//!
//! Figures for the analytic 17–340 mm lens (`ln f = ln 17 + ln 20·u^1.8`, `u = z/0x4000`,
//! equally spaced nodes), the worst held-out `|Δf|/f`: 9 nodes 4.9e-3 (first interval),
//! 3.3e-3 (second), ≤ 1.2e-3 from u = 1/4 and ≤ 4.8e-4 from u = 1/2; 25 nodes 6.8e-4 overall;
//! 33 nodes 4.0e-4 overall, ≤ 4e-5 from u = 1/8. The wide end needs the densest nodes.
//!
//! # Outside the nodes
//!
//! A position below the first node or above the last is refused
//! ([`ZoomLensError::OutOfRange`]), never extrapolated: a lens calibrated over part of its
//! range says nothing of the rest. A moving lens's position is fractional (an interpolation
//! between two encoder readings), so positions are `f64` counts.

use serde::{Deserialize, Serialize};

use crate::camera::{BrownConrady, CameraError, CameraModel, InteriorSigmas};

/// One calibrated zoom position (`[[lens.node]]` in the calibration file).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LensNode {
    /// Zoom encoder position (0x0000 wide … 0x4000 optical tele).
    pub position: u16,
    /// Focus encoder position this node was calibrated at (0x1000 far … 0xC000 near); absent:
    /// the node holds at any focus (module docs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focus: Option<u16>,
    /// Focal length, px.
    pub focal_length_px: f64,
    /// Principal point minus image centre `(x0, y0)`, px (x right, y down).
    #[serde(default)]
    pub principal_point_offset_px: [f64; 2],
    /// Lens distortion at this position.
    #[serde(default)]
    pub distortion: BrownConrady,
    /// 1σ of the parameters at this node (default: exact).
    #[serde(default, skip_serializing_if = "InteriorSigmas::is_zero")]
    pub sigma: InteriorSigmas,
}

/// Why a lens table is refused or a position cannot be answered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ZoomLensError {
    /// Fewer than two nodes: nothing to interpolate between.
    #[error("lens table: {count} node(s); at least 2 are needed")]
    TooFewNodes {
        /// Nodes given.
        count: usize,
    },
    /// Node positions must strictly increase.
    #[error(
        "lens table: node {index} (position {position:#06x}) is not after node {} (position {previous:#06x}); positions must strictly increase",
        index - 1
    )]
    Unsorted {
        /// Index of the offending node.
        index: usize,
        /// Its position.
        position: u16,
        /// The previous node's position.
        previous: u16,
    },
    /// Nodes at one zoom position must all carry `focus`, strictly increasing.
    #[error(
        "lens table: node {index} (position {position:#06x}) shares its position with node {}: nodes at one position need `focus`, strictly increasing",
        index - 1
    )]
    FocusUnsorted {
        /// Index of the offending node.
        index: usize,
        /// Its position.
        position: u16,
    },
    /// The focal length does not strictly increase (or strictly decrease) along the nodes
    /// (a table with focus: along the zoom at the focus `at_focus`).
    #[error(
        "lens table: node {index} (position {position:#06x}) focal_length_px = {focal_length_px} breaks the strict monotony of f along the nodes{}",
        at_focus.map_or(String::new(), |f| format!(" at focus {f}"))
    )]
    NotMonotone {
        /// Index of the offending node (the first of its column).
        index: usize,
        /// Its position.
        position: u16,
        /// Its focal length (px; at `at_focus` for a table with focus).
        focal_length_px: f64,
        /// The focus at which the monotony breaks (None: a table without focus).
        at_focus: Option<f64>,
    },
    /// A value of a node is invalid (non-finite, f ≤ 0, a negative σ).
    #[error("lens table: node {index} (position {position:#06x}) {field} = {value} is invalid")]
    Invalid {
        /// Index of the node.
        index: usize,
        /// Its position.
        position: u16,
        /// The key.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The image size is empty.
    #[error("lens table: image size {width_px}×{height_px} px is empty")]
    EmptyImage {
        /// Width, px.
        width_px: u32,
        /// Height, px.
        height_px: u32,
    },
    /// A position outside the calibrated nodes (never extrapolated), or not finite.
    #[error("zoom position {position} is outside the calibrated nodes [{first:#06x}, {last:#06x}]")]
    OutOfRange {
        /// The requested position (counts).
        position: f64,
        /// First node.
        first: u16,
        /// Last node.
        last: u16,
    },
    /// The interpolated model is invalid (cannot happen with a validated table; kept so that
    /// no path panics).
    #[error("interpolated camera model: {0}")]
    Camera(#[from] CameraError),
}

/// A shape-preserving piecewise cubic Hermite interpolant (Fritsch–Carlson / PCHIP).
#[derive(Debug, Clone, PartialEq)]
pub struct Pchip {
    x: Vec<f64>,
    y: Vec<f64>,
    /// Slopes at the knots.
    d: Vec<f64>,
}

impl Pchip {
    /// The interpolant through `(x[i], y[i])`; `x` strictly increasing, at least two points,
    /// everything finite (checked by the caller; `None` otherwise).
    pub fn new(x: &[f64], y: &[f64]) -> Option<Self> {
        let n = x.len();
        if n < 2
            || y.len() != n
            || x.iter().chain(y).any(|v| !v.is_finite())
            || x.windows(2).any(|w| w[1] <= w[0])
        {
            return None;
        }
        let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        let del: Vec<f64> = (0..n - 1).map(|k| (y[k + 1] - y[k]) / h[k]).collect();
        let mut d = vec![0.0; n];
        if n == 2 {
            d = vec![del[0]; 2];
        } else {
            // Interior: zero at a local extremum, else the weighted harmonic mean of the
            // neighbouring secants (Fritsch–Butland), which keeps the cubic monotone.
            for k in 1..n - 1 {
                if del[k - 1] * del[k] > 0.0 {
                    let w1 = 2.0 * h[k] + h[k - 1];
                    let w2 = h[k] + 2.0 * h[k - 1];
                    d[k] = (w1 + w2) / (w1 / del[k - 1] + w2 / del[k]);
                }
            }
            d[0] = end_slope(h[0], h[1], del[0], del[1]);
            d[n - 1] = end_slope(h[n - 2], h[n - 3], del[n - 2], del[n - 3]);
        }
        Some(Self { x: x.to_vec(), y: y.to_vec(), d })
    }

    /// The interval `k` with `x[k] ≤ t ≤ x[k+1]` (t inside the knots).
    fn interval(&self, t: f64) -> usize {
        let n = self.x.len();
        self.x.partition_point(|&xk| xk <= t).clamp(1, n - 1) - 1
    }

    /// Value and derivative at `t` (inside the knots; outside, the end cubic's extension).
    pub fn eval_with_slope(&self, t: f64) -> (f64, f64) {
        let k = self.interval(t);
        let h = self.x[k + 1] - self.x[k];
        let s = (t - self.x[k]) / h;
        let (y0, y1, d0, d1) = (self.y[k], self.y[k + 1], self.d[k], self.d[k + 1]);
        let s2 = s * s;
        let s3 = s2 * s;
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        let v = h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1;
        let dh00 = 6.0 * s2 - 6.0 * s;
        let dh10 = 3.0 * s2 - 4.0 * s + 1.0;
        let dh01 = -dh00;
        let dh11 = 3.0 * s2 - 2.0 * s;
        let dv = (dh00 * y0 + dh01 * y1) / h + dh10 * d0 + dh11 * d1;
        (v, dv)
    }

    /// Value at `t`.
    pub fn eval(&self, t: f64) -> f64 {
        self.eval_with_slope(t).0
    }

    /// The piecewise-linear interpolant of the same knots at `t` (for the error term).
    pub fn linear(&self, t: f64) -> f64 {
        let k = self.interval(t);
        let s = (t - self.x[k]) / (self.x[k + 1] - self.x[k]);
        self.y[k] + s * (self.y[k + 1] - self.y[k])
    }
}

/// The shape-preserving three-point end slope (non-centred, clipped to the secant's sign and
/// to three times the secant).
fn end_slope(h0: f64, h1: f64, del0: f64, del1: f64) -> f64 {
    let d = ((2.0 * h0 + h1) * del0 - h0 * del1) / (h0 + h1);
    if d * del0 <= 0.0 {
        0.0
    } else if del0 * del1 < 0.0 && d.abs() > 3.0 * del0.abs() {
        3.0 * del0
    } else {
        d
    }
}

/// Number of interpolated parameters: ln f, cx offset, cy offset, k1, k2, k3, p1, p2.
/// The interior parameters of a node ([`linear_params`]).
pub const N_PARAM: usize = 8;

/// A calibrated zoom lens: interior orientation at any position between its nodes (and, for a
/// table with focus, at any focus: module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ZoomLens {
    width_px: u32,
    height_px: u32,
    nodes: Vec<LensNode>,
    values: Vec<Pchip>,
    sigmas: Vec<Pchip>,
    /// The columns (one per zoom position) of a table with focus dependence; empty otherwise.
    columns: Vec<Column>,
}

/// The parameters of a node in interpolation order (ln f first).
fn params(n: &LensNode) -> [f64; N_PARAM] {
    let mut p = linear_params(n);
    p[0] = p[0].ln();
    p
}

/// The parameters of a node with f itself first: f (px), the principal point offset x, y (px),
/// then k1, k2, k3, p1, p2 — the order a calibration's interior block uses, and what is
/// interpolated along the focus.
pub fn linear_params(n: &LensNode) -> [f64; N_PARAM] {
    let d = n.distortion;
    [
        n.focal_length_px,
        n.principal_point_offset_px[0],
        n.principal_point_offset_px[1],
        d.k1,
        d.k2,
        d.k3,
        d.p1,
        d.p2,
    ]
}

/// The σ of a node in the same order (f's in px).
fn sigma_params(s: &InteriorSigmas) -> [f64; N_PARAM] {
    let d = s.distortion;
    [
        s.focal_length_px,
        s.principal_point_px[0],
        s.principal_point_px[1],
        d[0],
        d[1],
        d[2],
        d[3],
        d[4],
    ]
}

/// The focus at which a table with focus is asked.
#[derive(Debug, Clone, Copy, PartialEq)]
enum FocusQuery {
    /// A focus reading (counts) and its 1σ (counts).
    Known { focus: f64, sigma: f64 },
    /// No focus reading: each column answers over its whole focus range.
    Unknown,
}

/// The nodes at one zoom position, by increasing focus.
#[derive(Debug, Clone, PartialEq)]
struct Column {
    position: u16,
    /// Index of the column's first node in the table.
    first_index: usize,
    /// Focus of each node (counts; 0 for a single node without focus).
    focus: Vec<f64>,
    /// Each node's parameters, f (px, not ln f) first.
    values: Vec<[f64; N_PARAM]>,
    /// Each node's σ.
    sigmas: Vec<[f64; N_PARAM]>,
}

/// A column's answer at one focus.
#[derive(Debug, Clone, Copy)]
struct ColumnAt {
    /// The parameters, f (px) first.
    value: [f64; N_PARAM],
    /// The node σ, interpolated along the focus.
    sigma: [f64; N_PARAM],
    /// The focus terms (σ of the focus, outside the range, or the unknown focus), 1σ.
    focus_term: [f64; N_PARAM],
}

impl Column {
    fn at(&self, q: FocusQuery) -> ColumnAt {
        let n = self.values.len();
        if n == 1 {
            return ColumnAt {
                value: self.values[0],
                sigma: self.sigmas[0],
                focus_term: [0.0; N_PARAM],
            };
        }
        let (lo, hi) = (self.focus[0], self.focus[n - 1]);
        let (focus, focus_sigma) = match q {
            FocusQuery::Known { focus, sigma } if focus.is_finite() => {
                (focus, if sigma.is_finite() { sigma.abs() } else { 0.0 })
            }
            _ => {
                // Unknown: the middle of each parameter's range over the nodes (the range of a
                // piecewise-linear function is its node range) and its half-width, uniform.
                let mut value = [0.0; N_PARAM];
                let mut focus_term = [0.0; N_PARAM];
                for j in 0..N_PARAM {
                    let (mn, mx) =
                        self.values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                            (a.min(v[j]), b.max(v[j]))
                        });
                    value[j] = 0.5 * (mn + mx);
                    focus_term[j] = 0.5 * (mx - mn) / 3f64.sqrt();
                }
                let sigma = self.sigmas.iter().fold([0.0; N_PARAM], |mut acc, s| {
                    for j in 0..N_PARAM {
                        acc[j] = f64::max(acc[j], s[j]);
                    }
                    acc
                });
                return ColumnAt { value, sigma, focus_term };
            }
        };
        let c = focus.clamp(lo, hi);
        let beyond = (focus - c).abs();
        let k = self.focus.partition_point(|&x| x <= c).clamp(1, n - 1) - 1;
        let h = self.focus[k + 1] - self.focus[k];
        let s = (c - self.focus[k]) / h;
        let mut out =
            ColumnAt { value: [0.0; N_PARAM], sigma: [0.0; N_PARAM], focus_term: [0.0; N_PARAM] };
        for j in 0..N_PARAM {
            let (a, b) = (self.values[k][j], self.values[k + 1][j]);
            out.value[j] = a + s * (b - a);
            let (sa, sb) = (self.sigmas[k][j], self.sigmas[k + 1][j]);
            out.sigma[j] = sa + s * (sb - sa);
            let slope = (b - a) / h;
            out.focus_term[j] = slope.abs() * focus_sigma.hypot(beyond);
        }
        out
    }

    /// The focus values at which a neighbour's monotony must be checked.
    fn breakpoints(&self) -> &[f64] {
        if self.values.len() == 1 { &[] } else { &self.focus }
    }
}

/// The interpolated parameters at one (zoom, focus) query before they become a model.
struct Interpolated {
    /// Parameters, ln f first.
    value: [f64; N_PARAM],
    /// ∂parameter/∂position (ln f per count first).
    slope: [f64; N_PARAM],
    /// Interpolation error term (ln f first).
    interp: [f64; N_PARAM],
    /// Node σ interpolated (f in px).
    node_sigma: [f64; N_PARAM],
    /// Focus terms (f in px).
    focus_term: [f64; N_PARAM],
}

impl ZoomLens {
    /// The lens of a camera `width_px × height_px` with these nodes; refuses fewer than two
    /// zoom positions, positions that do not increase (nodes at one position: focus strictly
    /// increasing), a focal length that is not strictly monotone along the zoom (at every
    /// focus), a non-finite value or a negative σ, each naming the node.
    pub fn new(width_px: u32, height_px: u32, nodes: Vec<LensNode>) -> Result<Self, ZoomLensError> {
        if width_px == 0 || height_px == 0 {
            return Err(ZoomLensError::EmptyImage { width_px, height_px });
        }
        if nodes.len() < 2 {
            return Err(ZoomLensError::TooFewNodes { count: nodes.len() });
        }
        for (index, n) in nodes.iter().enumerate() {
            let position = n.position;
            let bad = |field, value| ZoomLensError::Invalid { index, position, field, value };
            if !(n.focal_length_px.is_finite() && n.focal_length_px > 0.0) {
                return Err(bad("focal_length_px", n.focal_length_px));
            }
            let d = n.distortion;
            for (field, value) in [
                ("principal_point_offset_px", n.principal_point_offset_px[0]),
                ("principal_point_offset_px", n.principal_point_offset_px[1]),
                ("distortion.k1", d.k1),
                ("distortion.k2", d.k2),
                ("distortion.k3", d.k3),
                ("distortion.p1", d.p1),
                ("distortion.p2", d.p2),
            ] {
                if !value.is_finite() {
                    return Err(bad(field, value));
                }
            }
            if let Some((field, value)) = n.sigma.invalid() {
                return Err(bad(field, value));
            }
            if index > 0 {
                let prev = &nodes[index - 1];
                let no_focus = prev.focus.is_none() && n.focus.is_none();
                if n.position < prev.position || (n.position == prev.position && no_focus) {
                    return Err(ZoomLensError::Unsorted {
                        index,
                        position,
                        previous: prev.position,
                    });
                }
                if n.position == prev.position {
                    match (prev.focus, n.focus) {
                        (Some(a), Some(b)) if b > a => {}
                        _ => return Err(ZoomLensError::FocusUnsorted { index, position }),
                    }
                }
            }
        }
        let columns = Self::columns(&nodes);
        if columns.len() < 2 {
            return Err(ZoomLensError::TooFewNodes { count: columns.len() });
        }
        let has_focus = columns.iter().any(|c| c.values.len() > 1);
        if has_focus {
            Self::check_monotone_at_every_focus(&columns)?;
        } else {
            for (index, n) in nodes.iter().enumerate().skip(1) {
                let prev = &nodes[index - 1];
                let rising = nodes[1].focal_length_px > nodes[0].focal_length_px;
                let step = n.focal_length_px - prev.focal_length_px;
                if step == 0.0 || (step > 0.0) != rising {
                    return Err(ZoomLensError::NotMonotone {
                        index,
                        position: n.position,
                        focal_length_px: n.focal_length_px,
                        at_focus: None,
                    });
                }
            }
        }
        let (values, sigmas) = if has_focus {
            (Vec::new(), Vec::new())
        } else {
            let x: Vec<f64> = nodes.iter().map(|n| f64::from(n.position)).collect();
            let column = |j: usize, f: &dyn Fn(&LensNode) -> [f64; N_PARAM]| -> Vec<f64> {
                nodes.iter().map(|n| f(n)[j]).collect()
            };
            let build = |f: &dyn Fn(&LensNode) -> [f64; N_PARAM]| -> Vec<Pchip> {
                (0..N_PARAM)
                    .map(|j| Pchip::new(&x, &column(j, f)).expect("validated: sorted, finite, ≥ 2"))
                    .collect()
            };
            (build(&params), build(&|n: &LensNode| sigma_params(&n.sigma)))
        };
        let columns = if has_focus { columns } else { Vec::new() };
        Ok(Self { width_px, height_px, nodes, values, sigmas, columns })
    }

    /// The nodes grouped by zoom position (validated order).
    fn columns(nodes: &[LensNode]) -> Vec<Column> {
        let mut columns: Vec<Column> = Vec::new();
        for (index, n) in nodes.iter().enumerate() {
            let focus = n.focus.map_or(0.0, f64::from);
            match columns.last_mut() {
                Some(c) if c.position == n.position => {
                    c.focus.push(focus);
                    c.values.push(linear_params(n));
                    c.sigmas.push(sigma_params(&n.sigma));
                }
                _ => columns.push(Column {
                    position: n.position,
                    first_index: index,
                    focus: vec![focus],
                    values: vec![linear_params(n)],
                    sigmas: vec![sigma_params(&n.sigma)],
                }),
            }
        }
        columns
    }

    /// f strictly monotone along the zoom at every focus: two neighbouring columns differ by a
    /// piecewise-linear function of the focus, checked at every focus node of either.
    fn check_monotone_at_every_focus(columns: &[Column]) -> Result<(), ZoomLensError> {
        let f_at = |c: &Column, focus: f64| c.at(FocusQuery::Known { focus, sigma: 0.0 }).value[0];
        let mut rising: Option<bool> = None;
        for w in columns.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            let mut points: Vec<f64> =
                a.breakpoints().iter().chain(b.breakpoints()).copied().collect();
            if points.is_empty() {
                points.push(0.0);
            }
            for focus in points {
                let (fa, fb) = (f_at(a, focus), f_at(b, focus));
                let step = fb - fa;
                let up = *rising.get_or_insert(step > 0.0);
                if step == 0.0 || (step > 0.0) != up {
                    return Err(ZoomLensError::NotMonotone {
                        index: b.first_index,
                        position: b.position,
                        focal_length_px: fb,
                        at_focus: Some(focus),
                    });
                }
            }
        }
        Ok(())
    }

    /// The nodes, in position order.
    pub fn nodes(&self) -> &[LensNode] {
        &self.nodes
    }

    /// Whether the table depends on focus (some zoom position has nodes at several focus
    /// positions).
    pub fn has_focus(&self) -> bool {
        !self.columns.is_empty()
    }

    /// Image width and height, px.
    pub fn image_size_px(&self) -> (u32, u32) {
        (self.width_px, self.height_px)
    }

    /// First and last node position.
    pub fn range(&self) -> (u16, u16) {
        (self.nodes[0].position, self.nodes[self.nodes.len() - 1].position)
    }

    fn check_range(&self, position: f64) -> Result<(), ZoomLensError> {
        let (first, last) = self.range();
        if position.is_finite() && position >= f64::from(first) && position <= f64::from(last) {
            Ok(())
        } else {
            Err(ZoomLensError::OutOfRange { position, first, last })
        }
    }

    /// The focal length (px) at `position` and its derivative (px per count); for a table
    /// with focus, at an unknown focus (the middle of the breathing).
    pub fn focal_length_px_at(&self, position: f64) -> Result<(f64, f64), ZoomLensError> {
        self.focal_length_px_at_focus(position, None)
    }

    /// The focal length (px) at `position` and focus `focus` (None: unknown) and its
    /// derivative along the zoom (px per count). A table without focus ignores `focus`.
    pub fn focal_length_px_at_focus(
        &self,
        position: f64,
        focus: Option<f64>,
    ) -> Result<(f64, f64), ZoomLensError> {
        self.check_range(position)?;
        if !self.has_focus() {
            let (ln_f, dln_f) = self.values[0].eval_with_slope(position);
            let f = ln_f.exp();
            return Ok((f, f * dln_f));
        }
        let q = focus.map_or(FocusQuery::Unknown, |focus| FocusQuery::Known { focus, sigma: 0.0 });
        let i = self.interpolate_columns(position, q);
        let f = i.value[0].exp();
        Ok((f, f * i.slope[0]))
    }

    /// The interior orientation at `position` (counts, fractional allowed) and its σ: the
    /// node σ interpolated, with the interpolation error term (module docs) added in
    /// quadrature. The returned model carries that σ as its
    /// [`CameraModel::interior_sigma`] too. A table with focus answers at an unknown focus.
    pub fn interior_at(
        &self,
        position: f64,
    ) -> Result<(CameraModel, InteriorSigmas), ZoomLensError> {
        self.interior_with_position_sigma(position, 0.0)
    }

    /// [`Self::interior_at`] for a position known only to `position_sigma` counts (1σ: a lens
    /// moving between two readings, a reading stamped with a time window): each parameter's
    /// σ grows by `|∂parameter/∂position|·position_sigma` (in quadrature). A table with
    /// focus answers at an unknown focus.
    pub fn interior_with_position_sigma(
        &self,
        position: f64,
        position_sigma: f64,
    ) -> Result<(CameraModel, InteriorSigmas), ZoomLensError> {
        self.interior_at_focus(position, position_sigma, None)
    }

    /// The interior orientation at zoom `position` (1σ `position_sigma` counts) and focus
    /// `focus = (position, 1σ)` in counts (None: no focus reading), with its σ (module docs:
    /// the focus terms). A table without focus ignores `focus` and answers exactly as
    /// [`Self::interior_with_position_sigma`] always has.
    pub fn interior_at_focus(
        &self,
        position: f64,
        position_sigma: f64,
        focus: Option<(f64, f64)>,
    ) -> Result<(CameraModel, InteriorSigmas), ZoomLensError> {
        self.check_range(position)?;
        let position_sigma = if position_sigma.is_finite() { position_sigma.abs() } else { 0.0 };
        let mut value = [0.0; N_PARAM];
        let mut sigma = [0.0; N_PARAM];
        if !self.has_focus() {
            for j in 0..N_PARAM {
                let (v, dv) = self.values[j].eval_with_slope(position);
                let interp = (v - self.values[j].linear(position)).abs();
                let node_sigma = self.sigmas[j].eval(position).max(0.0);
                // f: the ln f terms become px through f (σ_f ≈ f·σ_ln f).
                let scale = if j == 0 { v.exp() } else { 1.0 };
                value[j] = v;
                let moving = dv.abs() * position_sigma * scale;
                let interp = interp * scale;
                sigma[j] = (node_sigma * node_sigma + interp * interp + moving * moving).sqrt();
            }
        } else {
            let q = match focus {
                Some((focus, sigma)) if focus.is_finite() => FocusQuery::Known { focus, sigma },
                _ => FocusQuery::Unknown,
            };
            let i = self.interpolate_columns(position, q);
            for j in 0..N_PARAM {
                let v = i.value[j];
                let scale = if j == 0 { v.exp() } else { 1.0 };
                value[j] = v;
                let moving = i.slope[j].abs() * position_sigma * scale;
                let interp = i.interp[j] * scale;
                let node = i.node_sigma[j];
                let focus_term = i.focus_term[j];
                sigma[j] =
                    (node * node + interp * interp + moving * moving + focus_term * focus_term)
                        .sqrt();
            }
        }
        self.model(value, sigma)
    }

    /// The model of interpolated parameters (ln f first) and their σ (f in px).
    fn model(
        &self,
        value: [f64; N_PARAM],
        sigma: [f64; N_PARAM],
    ) -> Result<(CameraModel, InteriorSigmas), ZoomLensError> {
        let f_px = value[0].exp();
        let cx = (f64::from(self.width_px) - 1.0) / 2.0 + value[1];
        let cy = (f64::from(self.height_px) - 1.0) / 2.0 + value[2];
        let distortion =
            BrownConrady { k1: value[3], k2: value[4], k3: value[5], p1: value[6], p2: value[7] };
        let sigmas = InteriorSigmas {
            focal_length_px: sigma[0],
            principal_point_px: [sigma[1], sigma[2]],
            distortion: [sigma[3], sigma[4], sigma[5], sigma[6], sigma[7]],
        };
        let model = CameraModel::new(f_px, cx, cy, self.width_px, self.height_px, distortion)?
            .with_interior_sigma(sigmas)?;
        Ok((model, sigmas))
    }

    /// A table with focus at `position` (inside the range): each column near it evaluated at
    /// the focus, then PCHIP along the zoom over the window of columns whose slopes PCHIP uses
    /// on that interval (the interval's two columns and one either side: the same slopes as a
    /// PCHIP over all columns).
    fn interpolate_columns(&self, position: f64, q: FocusQuery) -> Interpolated {
        let cols = &self.columns;
        let n = cols.len();
        let k = cols.partition_point(|c| f64::from(c.position) <= position).clamp(1, n - 1) - 1;
        let lo = k.saturating_sub(1);
        let hi = (k + 2).min(n - 1);
        let x: Vec<f64> = cols[lo..=hi].iter().map(|c| f64::from(c.position)).collect();
        let at: Vec<ColumnAt> = cols[lo..=hi].iter().map(|c| c.at(q)).collect();
        let s = (position - x[k - lo]) / (x[k + 1 - lo] - x[k - lo]);
        let mut out = Interpolated {
            value: [0.0; N_PARAM],
            slope: [0.0; N_PARAM],
            interp: [0.0; N_PARAM],
            node_sigma: [0.0; N_PARAM],
            focus_term: [0.0; N_PARAM],
        };
        for j in 0..N_PARAM {
            let y: Vec<f64> =
                at.iter().map(|a| if j == 0 { a.value[0].ln() } else { a.value[j] }).collect();
            let sy: Vec<f64> = at.iter().map(|a| a.sigma[j]).collect();
            let p = Pchip::new(&x, &y).expect("validated: sorted, finite, ≥ 2");
            let ps = Pchip::new(&x, &sy).expect("validated: sorted, finite, ≥ 2");
            let (v, dv) = p.eval_with_slope(position);
            out.value[j] = v;
            out.slope[j] = dv;
            out.interp[j] = (v - p.linear(position)).abs();
            out.node_sigma[j] = ps.eval(position).max(0.0);
            let (ta, tb) = (at[k - lo].focus_term[j], at[k + 1 - lo].focus_term[j]);
            out.focus_term[j] = ta + s * (tb - ta);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TELE: f64 = 16384.0;
    const PITCH_MM: f64 = 5.5e-3;

    /// An analytic lens like podsim's default: f = wide·(tele/wide)^(u^γ), 17–340 mm, γ = 1.8,
    /// a principal point that wanders and k1 from barrel to pincushion.
    fn truth(z: f64) -> LensNode {
        let u = z / TELE;
        let g = u.powf(1.8);
        let pi = std::f64::consts::PI;
        LensNode {
            position: z.round() as u16,
            focus: None,
            focal_length_px: 17.0 * (340.0f64 / 17.0).powf(g) / PITCH_MM,
            principal_point_offset_px: [2.5 * (pi * u).sin(), -1.5 * (1.7 * pi * u).sin()],
            distortion: BrownConrady {
                k1: -0.08 + 0.084 * g,
                k2: 0.01 - 0.01 * g,
                ..Default::default()
            },
            sigma: InteriorSigmas::default(),
        }
    }

    fn lens(n: usize) -> ZoomLens {
        let nodes = (0..n).map(|i| truth((i as f64 * TELE / (n - 1) as f64).round())).collect();
        ZoomLens::new(1920, 1080, nodes).unwrap()
    }

    #[test]
    fn exact_at_the_nodes() {
        let l = lens(9);
        for n in l.nodes().to_vec() {
            let (m, s) = l.interior_at(f64::from(n.position)).unwrap();
            assert!((m.focal_length_px - n.focal_length_px).abs() < 1e-9 * n.focal_length_px);
            assert!((m.cx_px - 959.5 - n.principal_point_offset_px[0]).abs() < 1e-12);
            assert!((m.cy_px - 539.5 - n.principal_point_offset_px[1]).abs() < 1e-12);
            assert!((m.distortion.k1 - n.distortion.k1).abs() < 1e-15);
            // No node σ and no interpolation error at a node.
            assert!(s.focal_length_px < 1e-9 * n.focal_length_px, "{s:?}");
            assert!(s.principal_point_px[0] < 1e-12 && s.distortion[0] < 1e-15, "{s:?}");
        }
    }

    /// Held-out f error of 9 equally spaced nodes over the analytic lens.
    ///
    /// The bound: ln f = ln 17 + ln 20 · u^1.8 (u = z/0x4000, node spacing h = 1/8 in u).
    /// Linear interpolation of ln f on [a, b] errs by at most h²/8 · max|d²ln f/du²| there,
    /// with d²ln f/du² = ln 20 · 1.44 · u^−0.2, largest at the interval's start a; on the first
    /// interval (where that is singular) the linear error of c·u^1.8 on [0, h] is exactly
    /// c·h^1.8·max(s − s^1.8) = ln 20 · 0.2126 · (1/8)^1.8 = 1.52e-2. PCHIP must stay below
    /// the linear bound on every interval (relative f error = ln f error to first order); and
    /// the documented error term must cover the true error everywhere. Measured (module docs):
    /// 4.9e-3 on the first interval, 3.3e-3 on the second, ≤ 4.8e-4 from u = 1/2, asserted
    /// with 5 % margin so a worse interpolant fails.
    #[test]
    fn held_out_focal_length_error_is_below_the_bound_with_nine_nodes() {
        let l = lens(9);
        let h = 1.0 / 8.0;
        let c = 20.0f64.ln();
        let mut worst = [0.0f64; 8];
        for i in 0..=1600 {
            let z = i as f64 * TELE / 1600.0;
            let (m, s) = l.interior_at(z).unwrap();
            let f_true = truth(z).focal_length_px;
            let err = (m.focal_length_px - f_true).abs();
            let k = ((z / TELE / h) as usize).min(7);
            worst[k] = worst[k].max(err / f_true);
            // The error term covers the true error (with a 1e-9 relative floor at the nodes).
            assert!(err <= s.focal_length_px + 1e-9 * f_true, "z {z}: err {err} > σ {s:?}");
        }
        println!(
            "9 nodes: worst held-out |Δf|/f per interval {:?}",
            worst.map(|w| format!("{w:.2e}"))
        );
        for (k, &w) in worst.iter().enumerate() {
            let a = k as f64 * h;
            let linear_bound = if k == 0 {
                c * 0.2126 * h.powf(1.8)
            } else {
                h * h / 8.0 * c * 1.44 * a.powf(-0.2)
            };
            assert!(w < linear_bound, "interval {k}: {w} ≥ linear bound {linear_bound}");
        }
        assert!(worst[0] < 4.9e-3 * 1.05 && worst[1] < 3.3e-3 * 1.05, "{worst:?}");
        assert!(worst[4..].iter().all(|&w| w < 4.8e-4 * 1.05), "{worst:?}");
    }

    #[test]
    fn monotone_in_f_under_adversarial_nodes() {
        // Steps of wildly different size (a flat stretch, then a cliff), uneven positions:
        // an unconstrained cubic spline overshoots here; PCHIP must stay strictly monotone
        // and within each interval's node values.
        let f = [1000.0, 1000.5, 1001.0, 60000.0, 60000.1, 60001.0, 61000.0];
        let z = [0u16, 100, 5000, 5100, 12000, 12010, 16384];
        let nodes = z
            .iter()
            .zip(f)
            .map(|(&position, focal_length_px)| LensNode {
                position,
                focus: None,
                focal_length_px,
                principal_point_offset_px: [0.0; 2],
                distortion: BrownConrady::default(),
                sigma: InteriorSigmas::default(),
            })
            .collect();
        let l = ZoomLens::new(1920, 1080, nodes).unwrap();
        let mut last = 0.0;
        for i in 0..=16384 {
            let (fi, slope) = l.focal_length_px_at(f64::from(i)).unwrap();
            assert!(fi > last, "not increasing at {i}: {fi} after {last}");
            assert!(slope >= 0.0, "negative slope at {i}");
            let k = z.partition_point(|&p| p <= i as u16).clamp(1, z.len() - 1) - 1;
            assert!(fi >= f[k] * (1.0 - 1e-12) && fi <= f[k + 1] * (1.0 + 1e-12), "{i}: {fi}");
            last = fi;
        }
    }

    #[test]
    fn bad_tables_are_refused_naming_the_node() {
        let good = (0..5).map(|i| truth(f64::from(i) * 4096.0)).collect::<Vec<_>>();
        let e = ZoomLens::new(1920, 1080, good[..1].to_vec()).unwrap_err();
        assert_eq!(e, ZoomLensError::TooFewNodes { count: 1 });
        let mut dup = good.clone();
        dup[2].position = dup[1].position;
        let e = ZoomLens::new(1920, 1080, dup).unwrap_err();
        assert!(matches!(e, ZoomLensError::Unsorted { index: 2, .. }), "{e}");
        assert!(e.to_string().contains("node 2") && e.to_string().contains("node 1"), "{e}");
        let mut flat = good.clone();
        flat[3].focal_length_px = flat[2].focal_length_px;
        let e = ZoomLens::new(1920, 1080, flat).unwrap_err();
        assert!(matches!(e, ZoomLensError::NotMonotone { index: 3, .. }), "{e}");
        let mut back = good.clone();
        back[4].focal_length_px = back[2].focal_length_px;
        assert!(matches!(
            ZoomLens::new(1920, 1080, back).unwrap_err(),
            ZoomLensError::NotMonotone { index: 4, .. }
        ));
        let mut nan = good.clone();
        nan[1].distortion.k2 = f64::NAN;
        let e = ZoomLens::new(1920, 1080, nan).unwrap_err();
        assert!(e.to_string().contains("node 1") && e.to_string().contains("k2"), "{e}");
        let mut neg = good.clone();
        neg[0].sigma.focal_length_px = -1.0;
        assert!(matches!(
            ZoomLens::new(1920, 1080, neg).unwrap_err(),
            ZoomLensError::Invalid { index: 0, field: "focal_length_px", .. }
        ));
        assert!(ZoomLens::new(0, 1080, good.clone()).is_err());
        // A falling f (a table indexed the other way) is monotone too.
        let mut falling = good;
        for (i, n) in falling.iter_mut().enumerate() {
            n.focal_length_px = 10_000.0 - i as f64 * 1000.0;
        }
        assert!(ZoomLens::new(1920, 1080, falling).is_ok());
    }

    #[test]
    fn positions_outside_the_nodes_are_refused_not_extrapolated() {
        let nodes = (1..4).map(|i| truth(f64::from(i) * 4096.0)).collect();
        let l = ZoomLens::new(1920, 1080, nodes).unwrap();
        for z in [0.0, 4095.9, 12288.1, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(l.interior_at(z), Err(ZoomLensError::OutOfRange { .. })),
                "{z} answered"
            );
        }
        assert!(l.interior_at(4096.0).is_ok() && l.interior_at(12288.0).is_ok());
    }

    #[test]
    fn node_sigma_is_interpolated_and_a_moving_lens_grows_it_with_the_slope() {
        let mut nodes: Vec<LensNode> = (0..5).map(|i| truth(f64::from(i) * 4096.0)).collect();
        for n in &mut nodes {
            n.sigma = InteriorSigmas {
                focal_length_px: 2.0,
                principal_point_px: [0.5, 0.5],
                ..Default::default()
            };
        }
        let l = ZoomLens::new(1920, 1080, nodes).unwrap();
        let (_, s) = l.interior_at(4096.0).unwrap();
        assert!((s.focal_length_px - 2.0).abs() < 1e-9, "{s:?}");
        let (_, s_mid) = l.interior_at(6144.0).unwrap();
        // Constant node σ interpolates to itself; the interpolation term only adds.
        assert!(s_mid.focal_length_px >= 2.0 && s_mid.principal_point_px[0] >= 0.5);
        let (f, slope) = l.focal_length_px_at(6144.0).unwrap();
        assert!(slope > 0.0 && f > 0.0);
        let (_, s_moving) = l.interior_with_position_sigma(6144.0, 50.0).unwrap();
        let expect = (s_mid.focal_length_px.powi(2) + (slope * 50.0).powi(2)).sqrt();
        assert!((s_moving.focal_length_px - expect).abs() < 1e-9 * expect, "{s_moving:?}");
    }

    #[test]
    fn pchip_reproduces_linear_data_and_its_slope_is_its_derivative() {
        let p = Pchip::new(&[0.0, 1.0, 3.0, 4.0], &[1.0, 3.0, 7.0, 9.0]).unwrap();
        for t in [0.0, 0.3, 1.0, 2.2, 3.9, 4.0] {
            assert!((p.eval(t) - (1.0 + 2.0 * t)).abs() < 1e-12, "{t}");
        }
        let q = Pchip::new(&[0.0, 1.0, 2.5, 4.0], &[0.0, 1.0, 1.5, 5.0]).unwrap();
        for t in [0.2, 1.3, 2.7, 3.8] {
            let h = 1e-6;
            let numeric = (q.eval(t + h) - q.eval(t - h)) / (2.0 * h);
            assert!((q.eval_with_slope(t).1 - numeric).abs() < 1e-6, "{t}");
        }
        assert!(Pchip::new(&[0.0], &[1.0]).is_none());
        assert!(Pchip::new(&[0.0, 0.0], &[1.0, 2.0]).is_none());
    }

    /// The analytic lens breathing with focus: f grows by `b·g(u)` over the focus range
    /// 0x1000 … 0xC000 (1.5 % at tele), k1 by 0.002 over it, linear in focus.
    fn breathing(z: f64, focus: f64) -> LensNode {
        let mut n = truth(z);
        let g = (z / TELE).powf(1.8);
        let x = (focus - 4096.0) / 45056.0;
        n.focal_length_px *= 1.0 + 0.015 * g * x;
        n.distortion.k1 += 0.002 * x;
        n.focus = Some(focus.round() as u16);
        n
    }

    fn focus_lens(n: usize, focus: &[f64]) -> ZoomLens {
        let mut nodes = Vec::new();
        for i in 0..n {
            let z = (i as f64 * TELE / (n - 1) as f64).round();
            nodes.extend(focus.iter().map(|&f| breathing(z, f)));
        }
        ZoomLens::new(1920, 1080, nodes).unwrap()
    }

    #[test]
    fn a_table_with_focus_is_exact_at_its_nodes_and_linear_along_the_focus() {
        let l = focus_lens(9, &[4096.0, 49152.0]);
        assert!(l.has_focus() && !lens(9).has_focus());
        for i in 0..9 {
            let z = (i as f64 * TELE / 8.0).round();
            for focus in [4096.0, 10000.0, 30000.0, 49152.0] {
                let want = breathing(z, focus);
                let (m, s) = l.interior_at_focus(z, 0.0, Some((focus, 0.0))).unwrap();
                let rel = (m.focal_length_px - want.focal_length_px).abs() / want.focal_length_px;
                // f linear in focus: exact up to rounding (ln/exp round trip).
                assert!(rel < 1e-12, "z {z} focus {focus}: {rel}");
                assert!((m.distortion.k1 - want.distortion.k1).abs() < 1e-15);
                assert!(s.focal_length_px < 1e-9 * want.focal_length_px, "{s:?}");
            }
        }
        // Between zoom nodes at a fixed focus, as close as the focus-free table to its truth.
        let free = lens(9);
        for z in [1000.0, 7000.0, 15000.0] {
            let (m, _) = l.interior_at_focus(z, 0.0, Some((8192.0, 0.0))).unwrap();
            let (mf, _) = free.interior_at(z).unwrap();
            let err = (m.focal_length_px / breathing(z, 8192.0).focal_length_px - 1.0).abs();
            let err_free = (mf.focal_length_px / truth(z).focal_length_px - 1.0).abs();
            assert!(err < 2.0 * err_free + 1e-9, "z {z}: {err} vs {err_free}");
        }
    }

    #[test]
    fn an_unknown_focus_widens_sigma_to_cover_the_breathing() {
        let l = focus_lens(9, &[4096.0, 20000.0, 49152.0]);
        let z = TELE;
        let (mu, su) = l.interior_at_focus(z, 0.0, None).unwrap();
        let (lo, hi) = (breathing(z, 4096.0), breathing(z, 49152.0));
        let spread = hi.focal_length_px - lo.focal_length_px;
        // 1.5 % of 61 800 px: the uniform half-width over √3.
        assert!((su.focal_length_px - spread / 2.0 / 3f64.sqrt()).abs() < 1e-6 * spread);
        for focus in [4096.0, 20000.0, 33000.0, 49152.0] {
            let err = (mu.focal_length_px - breathing(z, focus).focal_length_px).abs();
            assert!(err <= 3f64.sqrt() * su.focal_length_px * (1.0 + 1e-9), "{focus}: {err}");
        }
        // A focus outside the calibrated range: clamped, σ grows with the distance.
        let (_, s_in) = l.interior_at_focus(z, 0.0, Some((49152.0, 0.0))).unwrap();
        let (m_out, s_out) = l.interior_at_focus(z, 0.0, Some((53248.0, 0.0))).unwrap();
        assert!(s_out.focal_length_px > s_in.focal_length_px + 1.0, "{s_out:?}");
        let extrapolated = breathing(z, 53248.0).focal_length_px;
        assert!((m_out.focal_length_px - extrapolated).abs() <= s_out.focal_length_px * 1.0001);
        // A focus σ adds |∂f/∂φ|·σ_φ.
        let (_, s_sig) = l.interior_at_focus(z, 0.0, Some((30000.0, 100.0))).unwrap();
        let slope = (hi.focal_length_px - breathing(z, 20000.0).focal_length_px) / 29152.0;
        assert!((s_sig.focal_length_px - slope * 100.0).abs() < 1e-6 * slope * 100.0);
    }

    #[test]
    fn a_table_without_focus_ignores_the_focus_bit_for_bit() {
        let l = lens(9);
        for z in [0.0, 333.3, 5000.0, 16384.0] {
            let a = l.interior_with_position_sigma(z, 3.0).unwrap();
            let b = l.interior_at_focus(z, 3.0, Some((20000.0, 50.0))).unwrap();
            let c = l.interior_at_focus(z, 3.0, None).unwrap();
            assert_eq!(a, b);
            assert_eq!(a, c);
        }
    }

    #[test]
    fn focus_tables_are_refused_naming_the_node() {
        let mut nodes = vec![breathing(0.0, 4096.0), breathing(0.0, 8192.0)];
        nodes.push(breathing(16384.0, 4096.0));
        assert!(ZoomLens::new(1920, 1080, nodes.clone()).is_ok());
        // Same position, focus not increasing, or missing.
        let mut bad = nodes.clone();
        bad[1].focus = Some(4096);
        let e = ZoomLens::new(1920, 1080, bad).unwrap_err();
        assert_eq!(e, ZoomLensError::FocusUnsorted { index: 1, position: 0 });
        assert!(e.to_string().contains("node 1") && e.to_string().contains("node 0"), "{e}");
        let mut bad = nodes.clone();
        bad[1].focus = None;
        assert!(matches!(
            ZoomLens::new(1920, 1080, bad).unwrap_err(),
            ZoomLensError::FocusUnsorted { index: 1, .. }
        ));
        // One position only.
        assert!(matches!(
            ZoomLens::new(1920, 1080, nodes[..2].to_vec()).unwrap_err(),
            ZoomLensError::TooFewNodes { count: 1 }
        ));
        // Monotone at one focus, not at another: the wide column breathes past the tele one.
        let mut cross = nodes;
        cross[1].focal_length_px = cross[2].focal_length_px * 1.01;
        let e = ZoomLens::new(1920, 1080, cross).unwrap_err();
        assert!(
            matches!(e, ZoomLensError::NotMonotone { index: 2, at_focus: Some(f), .. } if f == 8192.0),
            "{e}"
        );
        assert!(e.to_string().contains("at focus 8192"), "{e}");
    }
}

//! The zoom lens at each exposure: zoom samples stamped on the host clock → the zoom
//! position at the exposure's mid-time and its σ → the interior orientation the EO carries
//! ([`super::eo::InteriorUsed`]).
//!
//! # The position at the exposure
//!
//! A [`ZoomSample`] is a zoom encoder reading with the host-time window in which the camera
//! sampled its lens (`crate::ingest::visca`). Its stamp is the window's middle, on GPS time
//! through the host clock (the same model that times the POS and the exposures), with
//! `σ_t² = width²/12 + σ_clock²`. At an exposure's mid-time `t` between the samples
//! `(t0, z0)` and `(t1, z1)` the position is linear, `z = z0 + r·(t − t0)`,
//! `r = (z1 − z0)/(t1 − t0)`, and its σ adds, in quadrature:
//!
//! * **the stamps**: `|r|·√((1 − s)²σ_t0² + s²σ_t1²)`, `s = (t − t0)/(t1 − t0)`;
//! * **the exposure's time and length**: `|r|·σ_exposure` and `|r|·T/√12` (the lens moves
//!   during the exposure `T`; the image is a blend over it, centred on mid-exposure);
//! * **a change of motor speed between the samples**: a zoom motor runs at constant speed
//!   between starts and stops, so the path is piecewise linear. If it ran at the previous
//!   interval's rate `r_prev` and changed once inside `(t0, t1)`, at fraction λ, to the rate
//!   that makes it reach `z1`, its distance from the chord is largest at the change,
//!   `λ(1 − λ)·|a − b|·h` with `|r − a| = (1 − λ)|a − b|` (a = r_prev, b the new rate), i.e. at
//!   most `B = |r − r_prev|·h`. The same with the next interval's rate when it is known. B is
//!   taken as the half-width of a uniform error: `B/√3`. Two changes in one interval that
//!   happen to keep the chord's rate equal to both neighbours' are not seen (at a ≥ 20 Hz poll
//!   that is a start and a stop within 50 ms).
//! * **the encoder's count**: a moving lens's reading is its continuous position rounded,
//!   `1/√12` counts (a lens at rest reads the count the calibration table was indexed by: no
//!   term).
//!
//! Outside the samples the position is extrapolated with the nearest interval's rate up to
//! `max_extrapolation_ns` (with a speed-change term `|r|·beyond`: the lens may have stopped);
//! beyond that, or bracketed across a gap longer than `max_gap_ns`, or with no sample at all,
//! the EO is degraded with [`super::integrity::Reasons::ZOOM_STALE`]. A position outside the
//! lens table's nodes is never extrapolated by the lens (`georef::zoom`): the interior of the
//! nearest node is carried and the EO is degraded with
//! [`super::integrity::Reasons::ZOOM_RANGE`].
//!
//! # Focus
//!
//! When podd polls the focus too, the focus readings ([`FocusSample`]) form a second
//! [`ZoomSeries`], interpolated to the exposure by the same rules; [`apply`] hands the focus
//! at the exposure to the lens table (its second index, `georef::zoom`) and puts it on the
//! EO (`InteriorUsed::focus_position`). A focus that is stale or missing is not used: a table
//! with focus then answers at an unknown focus with the σ of its whole breathing.

use std::collections::VecDeque;

use georef::zoom::ZoomLens;
use serde::{Deserialize, Serialize};

use super::eo::{ExposureEo, InteriorUsed, SampleQuality};
use super::integrity::Reasons;
use crate::clock::TimeEstimate;

/// A focus encoder reading: the same window and position (counts) as a zoom reading, from
/// `CAM_FocusPosInq` (0x1000 far … 0xC000 near); a series of them is a [`ZoomSeries`] too.
pub type FocusSample = ZoomSample;

/// One zoom (or focus: [`FocusSample`]) encoder reading and the host-time window in which the
/// camera sampled its lens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ZoomSample {
    /// Earliest host time the lens can have been sampled, ns.
    pub earliest_host_ns: i64,
    /// Latest host time, ns.
    pub latest_host_ns: i64,
    /// The zoom position the camera reported (counts).
    pub position: u16,
}

impl ZoomSample {
    /// The stamp: the window's middle, host ns.
    pub fn host_ns(&self) -> i64 {
        self.earliest_host_ns + (self.latest_host_ns - self.earliest_host_ns) / 2
    }

    /// 1σ of the stamp (uniform over the window), ns.
    pub fn sigma_ns(&self) -> f64 {
        (self.latest_host_ns - self.earliest_host_ns).max(0) as f64 / 12f64.sqrt()
    }
}

/// How zoom samples are used at the exposures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZoomOptions {
    /// Longest interval between two zoom samples that is still interpolated, ns (a 20 Hz
    /// poll is 50 ms; the default 250 ms tolerates four lost replies).
    #[serde(default = "d_max_gap")]
    pub max_gap_ns: i64,
    /// Furthest an exposure may lie outside the samples and still be answered, ns.
    #[serde(default = "d_max_extrapolation")]
    pub max_extrapolation_ns: i64,
    /// How long an EO waits (host time) for the zoom sample after its mid-time before it is
    /// given out with what there is, ns.
    #[serde(default = "d_wait")]
    pub wait_ns: i64,
}

fn d_max_gap() -> i64 {
    250_000_000
}
fn d_max_extrapolation() -> i64 {
    100_000_000
}
fn d_wait() -> i64 {
    500_000_000
}

impl Default for ZoomOptions {
    fn default() -> Self {
        Self {
            max_gap_ns: d_max_gap(),
            max_extrapolation_ns: d_max_extrapolation(),
            wait_ns: d_wait(),
        }
    }
}

/// The zoom position at an instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoomAt {
    /// Position, counts (fractional).
    pub position: f64,
    /// 1σ, counts.
    pub sigma: f64,
    /// How it was obtained.
    pub quality: SampleQuality,
}

/// A sample on GPS time.
#[derive(Debug, Clone, Copy)]
struct Stamped {
    t_ns: i64,
    sigma_ns: f64,
    z: f64,
}

/// Most samples kept (at 20 Hz, 100 s: far more than an EO ever waits).
const KEEP: usize = 2000;

/// The zoom samples, in arrival order.
#[derive(Debug, Clone, Default)]
pub struct ZoomSeries {
    samples: VecDeque<ZoomSample>,
}

impl ZoomSeries {
    /// An empty series.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a sample (samples arrive in order: a reply comes after the previous one).
    pub fn push(&mut self, s: ZoomSample) {
        if self.samples.len() == KEEP {
            self.samples.pop_front();
        }
        self.samples.push_back(s);
    }

    /// The newest sample.
    pub fn latest(&self) -> Option<&ZoomSample> {
        self.samples.back()
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The position at GPS time `t_ns` of an exposure (σ `exposure_sigma_ns`, length
    /// `exposure_ns`), the sample stamps put on GPS time by `to_gps` (module docs).
    pub fn at(
        &self,
        t_ns: i64,
        exposure_sigma_ns: f64,
        exposure_ns: i64,
        opts: &ZoomOptions,
        to_gps: impl Fn(i64) -> Option<TimeEstimate>,
    ) -> ZoomAt {
        let missing =
            ZoomAt { position: f64::NAN, sigma: f64::NAN, quality: SampleQuality::Missing };
        let stamp = |s: &ZoomSample| {
            to_gps(s.host_ns()).map(|e| Stamped {
                t_ns: e.gps_ns.ns(),
                sigma_ns: s.sigma_ns().hypot(e.sigma_ns),
                z: f64::from(s.position),
            })
        };
        // Newest first until one at or before t: the bracket is (before, after).
        let mut after: [Option<Stamped>; 2] = [None, None]; // nearest after, the one after it
        let mut before: [Option<Stamped>; 2] = [None, None]; // nearest before, the one before
        for s in self.samples.iter().rev() {
            let Some(st) = stamp(s) else { continue };
            if before[0].is_none() {
                if st.t_ns > t_ns {
                    after = [Some(st), after[0]];
                    continue;
                }
                before[0] = Some(st);
            } else {
                before[1] = Some(st);
                break;
            }
        }
        let rate = |a: &Stamped, b: &Stamped| {
            let dt = (b.t_ns - a.t_ns) as f64;
            if dt > 0.0 { (b.z - a.z) / dt } else { 0.0 }
        };
        let exposure_terms = |r: f64| {
            let e = r * exposure_sigma_ns;
            let l = r * exposure_ns as f64 / 12f64.sqrt();
            e * e + l * l
        };
        let quantisation = |moving: bool| if moving { 1.0 / 12.0 } else { 0.0 };
        match (before[0], after[0]) {
            (None, None) => missing,
            (Some(a), Some(b)) => {
                let h = (b.t_ns - a.t_ns) as f64;
                let s = if h > 0.0 { (t_ns - a.t_ns) as f64 / h } else { 0.0 };
                let r = rate(&a, &b);
                let z = a.z + (b.z - a.z) * s;
                let stamps =
                    r * r * ((1.0 - s).powi(2) * a.sigma_ns.powi(2) + s * s * b.sigma_ns.powi(2));
                let mut kink = 0.0f64;
                for nb in [before[1].map(|p| rate(&p, &a)), after[1].map(|n| rate(&b, &n))]
                    .into_iter()
                    .flatten()
                {
                    kink = kink.max((r - nb).abs() * h);
                }
                let moving = r != 0.0 || kink != 0.0;
                let var = stamps + exposure_terms(r) + kink * kink / 3.0 + quantisation(moving);
                let gap = b.t_ns - a.t_ns;
                let quality = if gap > opts.max_gap_ns {
                    SampleQuality::Stale(gap - opts.max_gap_ns)
                } else {
                    SampleQuality::Interpolated
                };
                ZoomAt { position: z, sigma: var.sqrt(), quality }
            }
            (Some(near), None) | (None, Some(near)) => {
                let other = if before[0].is_some() { before[1] } else { after[1] };
                let r = other.map_or(0.0, |o| {
                    if o.t_ns < near.t_ns { rate(&o, &near) } else { rate(&near, &o) }
                });
                let beyond = (t_ns - near.t_ns).abs();
                let dt = (t_ns - near.t_ns) as f64;
                let z = near.z + r * dt;
                let stop = r * beyond as f64;
                let moving = r != 0.0;
                let var = (r * near.sigma_ns).powi(2)
                    + exposure_terms(r)
                    + stop * stop / 3.0
                    + quantisation(moving);
                let quality = if beyond > opts.max_extrapolation_ns {
                    SampleQuality::Stale(beyond - opts.max_extrapolation_ns)
                } else {
                    SampleQuality::Extrapolated(beyond)
                };
                ZoomAt { position: z, sigma: var.sqrt(), quality }
            }
        }
    }
}

/// Puts the interior orientation at `at` into `eo` (and degrades it when the position is
/// stale, missing or outside the lens table). `focus` is the focus position at the exposure
/// when the focus is polled (the same interpolation over the focus samples): a usable one
/// (not stale, not missing) indexes a lens table with focus and is carried on the EO; without
/// one, a table with focus answers at an unknown focus, its σ covering the breathing
/// (`georef::zoom`), and the EO is not degraded for it (its error is bounded).
pub fn apply(eo: &mut ExposureEo, lens: &ZoomLens, at: ZoomAt, focus: Option<ZoomAt>) {
    let mut reasons = Reasons::NONE;
    reasons.add_if(at.quality.is_bad(), Reasons::ZOOM_STALE);
    let focus = focus
        .filter(|f| !f.quality.is_bad() && f.position.is_finite())
        .map(|f| (f.position, if f.sigma.is_finite() { f.sigma } else { 0.0 }));
    if at.position.is_finite() {
        let (first, last) = lens.range();
        let clamped = at.position.clamp(f64::from(first), f64::from(last));
        reasons.add_if(clamped != at.position, Reasons::ZOOM_RANGE);
        eo.interior = lens.interior_at_focus(clamped, at.sigma, focus).ok().map(|(cam, sigma)| {
            InteriorUsed::new(at.position, at.sigma, at.quality, &cam, sigma).with_focus(focus)
        });
    } else {
        eo.interior = None;
    }
    eo.flags.reasons |= reasons;
    eo.flags.degraded = !eo.flags.reasons.is_empty();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::{GpsNs, SyncState};

    /// Host = GPS + 1 s, exact.
    fn clock(host_ns: i64) -> Option<TimeEstimate> {
        Some(TimeEstimate {
            gps_ns: GpsNs(host_ns - 1_000_000_000),
            sigma_ns: 0.0,
            state: SyncState::Locked,
        })
    }

    fn sample(host_ns: i64, position: u16) -> ZoomSample {
        ZoomSample { earliest_host_ns: host_ns, latest_host_ns: host_ns, position }
    }

    const MS: i64 = 1_000_000;

    #[test]
    fn a_still_lens_is_exact_and_a_constant_ramp_is_linear() {
        let opts = ZoomOptions::default();
        let mut s = ZoomSeries::new();
        for k in 0..5 {
            s.push(sample(1_000 * MS + k * 50 * MS, 0x2000));
        }
        let at = s.at(110 * MS, 0.0, 0, &opts, clock);
        assert_eq!((at.position, at.sigma, at.quality), (8192.0, 0.0, SampleQuality::Interpolated));
        // A ramp at 4096 counts/s sampled every 50 ms (204.8 counts a sample).
        let mut s = ZoomSeries::new();
        for k in 0..6 {
            s.push(sample(1_000 * MS + k * 50 * MS, (1000.0 + 204.8 * k as f64) as u16));
        }
        let at = s.at(125 * MS, 0.0, 0, &opts, clock);
        // 1000 + 4096·0.125 = 1512 (the readings are truncated to whole counts: ±1).
        assert!((at.position - 1512.0).abs() < 1.0, "{at:?}");
        // Moving: the count quantisation, and the ≤ 1-count rate changes from truncation.
        assert!(at.sigma > 0.28 && at.sigma < 1.5, "{at:?}");
    }

    #[test]
    fn a_stop_between_samples_grows_the_sigma_to_cover_it() {
        // Ramp at 4 counts/ms, stopping at 10 ms into the interval [100, 150) ms.
        let opts = ZoomOptions::default();
        let truth = |t_ms: f64| if t_ms < 110.0 { 4.0 * t_ms } else { 440.0 };
        let mut s = ZoomSeries::new();
        for k in 0..6 {
            let t = k as f64 * 50.0;
            s.push(sample(1_000 * MS + (t as i64) * MS, truth(t) as u16));
        }
        for t_ms in [105.0, 110.0, 120.0, 140.0] {
            let at = s.at((t_ms * 1e6) as i64, 0.0, 0, &opts, clock);
            let err = (at.position - truth(t_ms)).abs();
            // The error is within 2σ (the bound B = √3σ covers it by construction).
            assert!(err <= 3f64.sqrt() * at.sigma + 1.0, "{t_ms}: err {err} σ {}", at.sigma);
            assert!(at.sigma > 10.0, "{t_ms}: σ {} does not see the stop", at.sigma);
        }
    }

    #[test]
    fn gaps_extrapolation_and_missing_are_flagged() {
        let opts = ZoomOptions::default();
        let s = ZoomSeries::new();
        assert_eq!(s.at(0, 0.0, 0, &opts, clock).quality, SampleQuality::Missing);
        let mut s = ZoomSeries::new();
        s.push(sample(1_000 * MS, 100));
        s.push(sample(1_600 * MS, 100));
        // A 600 ms gap: interpolated but stale.
        assert_eq!(s.at(300 * MS, 0.0, 0, &opts, clock).quality, SampleQuality::Stale(350 * MS));
        // 50 ms past the last: extrapolated; 300 ms: stale.
        assert_eq!(
            s.at(650 * MS, 0.0, 0, &opts, clock).quality,
            SampleQuality::Extrapolated(50 * MS)
        );
        assert!(s.at(900 * MS, 0.0, 0, &opts, clock).quality.is_bad());
        // A clock that cannot answer: missing.
        assert_eq!(s.at(300 * MS, 0.0, 0, &opts, |_| None).quality, SampleQuality::Missing);
    }
}

//! Clock models: every device and host time mapped onto GPS time, with a 1σ and a sync state.
//!
//! Sans-IO: the models are fed times that the drivers measured and never read a clock.
//!
//! * the calendar (GPS ⇄ UTC, leap seconds, week rollover, two-digit years) is
//!   [`protocols::time`], the one owner for every crate.
//! * [`line_fit`] — the sliding-window least-squares line every model is built on.
//! * [`pps`] — a clock disciplined by PPS edges labelled with their GPS second (host monotonic
//!   clock from a PPS/GPIO input, or a device counter such as the trigger board's).
//! * [`envelope`] — host → GPS from the lower envelope of message arrival delay (no PPS).
//! * [`sync_grid`] — host → GPS from a GPS-locked CANopen SYNC producer's wire-stamped frames.
//! * [`host`] — the host clock model: PPS when locked, envelope otherwise, holdover in between.

pub use protocols::time::{BoardNs, GpsNs, HostNs};

pub mod envelope;
pub mod host;
pub mod line_fit;
pub mod pps;
pub mod sync_grid;

/// A clock-model or fusion setting outside its physically sensible range: `key` is the
/// setting's name within its table (`window_edges`, `envelope.bucket_ns`), for the caller to
/// prefix with the table's path. A value outside these ranges is a typo or an attack, never a
/// tuning: the ranges are wide, and they keep every allocation and every timer bounded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct RangeError {
    /// The setting, relative to its table.
    pub key: String,
    /// What is wrong, with the allowed range.
    pub message: String,
}

impl RangeError {
    /// The same error with `prefix.` in front of its key.
    pub fn within(self, prefix: &str) -> Self {
        RangeError { key: format!("{prefix}.{}", self.key), message: self.message }
    }
}

/// `Ok` when `v` is in `lo..=hi` (units in the key's name).
pub fn check_i64(key: &str, v: i64, lo: i64, hi: i64) -> Result<(), RangeError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(RangeError { key: key.into(), message: format!("{v} is outside {lo} … {hi}") })
    }
}

/// `Ok` when `v` is in `lo..=hi`.
pub fn check_usize(key: &str, v: usize, lo: usize, hi: usize) -> Result<(), RangeError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(RangeError { key: key.into(), message: format!("{v} is outside {lo} … {hi}") })
    }
}

/// `Ok` when `v` is a finite number in `lo..=hi` (NaN and infinities are refused).
pub fn check_f64(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), RangeError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(RangeError {
            key: key.into(),
            message: format!("{v} is not a finite number in {lo:e} … {hi:e}"),
        })
    }
}

/// How well a mapped time is synchronised.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum SyncState {
    /// No mapping at all.
    Unsynced,
    /// From message-arrival envelopes only (sub-ms).
    Coarse,
    /// PPS was lost: extrapolating the last PPS fit with a growing σ.
    Holdover,
    /// Disciplined by recent PPS edges (µs or better).
    Locked,
}

/// A time on GPS time with its quality.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TimeEstimate {
    /// GPS time.
    pub gps_ns: GpsNs,
    /// 1σ uncertainty of `gps_ns`, ns.
    pub sigma_ns: f64,
    /// Sync state the estimate came from.
    pub state: SyncState,
}

/// Label a PPS edge with its GPS second from a coarse GPS estimate of the edge (nearest second).
/// `None` when the coarse estimate is too close to half a second for the label to be safe.
pub fn label_second(coarse_gps_ns: GpsNs, coarse_sigma_ns: f64) -> Option<GpsNs> {
    let s = protocols::time::NS_PER_S;
    let nearest = GpsNs((coarse_gps_ns.ns() + s / 2).div_euclid(s) * s);
    let miss = (coarse_gps_ns - nearest).abs() as f64;
    if miss + 3.0 * coarse_sigma_ns < 0.5e9 { Some(nearest) } else { None }
}

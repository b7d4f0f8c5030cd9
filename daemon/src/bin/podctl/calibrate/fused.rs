//! What `podctl calibrate` reads from its `--data`, whichever kind it is (a podsim emit folder,
//! [`super::folder`], or a daemon recording, [`super::recording`]), and the POS error model
//! both share.

use anyhow::{bail, ensure};
use calib::io::PixelOrigin;
use georef::camera::CameraConfig;
use georef::chain::ChainConfig;
use podd_core::fusion::engine::ExposureEo;

/// What `podctl calibrate` takes from its `--data`: the nominal system the adjustment starts
/// from, podd's EOs with the exposure id each has in the observation files, the POS error
/// model and what `--pixel-origin auto` means for this input.
pub(super) struct FusedData {
    /// Nominal chain.
    pub chain: ChainConfig,
    /// Nominal camera.
    pub camera: CameraConfig,
    /// (exposure id, EO), in exposure order.
    pub eos: Vec<(u64, ExposureEo)>,
    /// POS correlation times N, E, D, roll, pitch, heading (s); `None`: white.
    pub pos_correlation_time_s: Option<[f64; 6]>,
    /// The pixel origin of `--pixel-origin auto`.
    pub auto_origin: PixelOrigin,
    /// The nominal configuration's stated tolerances: the prior σ of the parameters the
    /// adjustment holds fixed ([`podd::calibration::prior_sigmas`]).
    pub prior_sigma: calib::PriorSigmas,
    /// The configuration's zoom lens table, for a zoom camera: the starting interior of each
    /// held step of `--zoom` (`None`: no zoom camera configured).
    pub lens: Option<georef::zoom::ZoomLens>,
}

/// The POS correlation times per component (N, E, D, roll, pitch, heading): the flag's one or
/// six values, else `default_s` (a podsim scenario's `[pos.errors]` τ; none: white). `None` when
/// all are 0 (white).
pub(super) fn pos_correlation_times(
    flag: Option<&[f64]>,
    default_s: Option<[f64; 6]>,
) -> anyhow::Result<Option<[f64; 6]>> {
    let tau: [f64; 6] = match flag {
        Some([t]) => [*t; 6],
        Some(v) if v.len() == 6 => std::array::from_fn(|k| v[k]),
        Some(v) => bail!("--pos-correlation-time takes 1 or 6 values, got {}", v.len()),
        None => default_s.unwrap_or([0.0; 6]),
    };
    ensure!(
        tau.iter().all(|t| t.is_finite() && *t >= 0.0),
        "--pos-correlation-time must be ≥ 0 s, got {tau:?}"
    );
    Ok(tau.iter().any(|&t| t > 0.0).then_some(tau))
}

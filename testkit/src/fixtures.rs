//! Hand-built fusion outputs for tests of what consumes them (the client socket, podctl, the
//! exports): one EO whose every field is set, to tweak with struct update syntax or by
//! assignment, e.g. `ExposureEo { gimbal_rad: [0.0; 2], ..eo_fixture(7, t_ns) }`.
//!
//! The values are plausible, not special: a camera over Zürich looking down, a locked trigger
//! clock, every input interpolated. A test that asserts a figure sets the fields it depends on.

use podd_core::clock::SyncState;
use podd_core::fusion::engine::{EoFlags, ExposureEo, PosSample, SampleQuality};
use podd_core::fusion::exposure::Exposure;
use podd_core::fusion::integrity::Reasons;

/// 2017-01-01 00:00:00 UTC on the GPS time scale, ns: GPS second 1 167 264 018 (GPS week 1930,
/// 0 s of week, + 18 leap seconds, the published value since the last leap second).
pub const GPS_2017_NS: i64 = 1_167_264_018 * 1_000_000_000;

/// A usable POS solution at `gps_ns`: 47.3977419° N 8.5455938° E, 488.25 m, NED velocity
/// (3, 4, −1) m/s, roll 1.5°, pitch −2.25°, azimuth 123.5°.
pub fn pos_fixture(gps_ns: i64) -> PosSample {
    PosSample {
        gps_ns: podd_core::clock::GpsNs(gps_ns),
        lat_rad: 47.397_741_9_f64.to_radians(),
        lon_rad: 8.545_593_8_f64.to_radians(),
        height_m: 488.25,
        vel_ned_mps: [3.0, 4.0, -1.0],
        roll_rad: 1.5_f64.to_radians(),
        pitch_rad: (-2.25_f64).to_radians(),
        azimuth_rad: 123.5_f64.to_radians(),
        status_ok: true,
    }
}

/// The 6×6 covariance with `variances` on its diagonal (position NED m², then attitude rad²).
pub fn diagonal_covariance(variances: [f64; 6]) -> [[f64; 6]; 6] {
    let mut cov = [[0.0; 6]; 6];
    for (i, v) in variances.into_iter().enumerate() {
        cov[i][i] = v;
    }
    cov
}

/// Flags of a trustworthy EO: POS and both gimbal axes interpolated, POS status usable, σ fresh,
/// time locked, not degraded.
pub fn good_flags() -> EoFlags {
    EoFlags {
        pos: SampleQuality::Interpolated,
        azimuth: SampleQuality::Interpolated,
        elevation: SampleQuality::Interpolated,
        pos_status_ok: true,
        pos_sigma_fresh: true,
        time_state: SyncState::Locked,
        degraded: false,
        reasons: Reasons::NONE,
    }
}

/// An EO of exposure `frame` at mid-exposure GPS time `mid_gps_ns`: 1 ms exposure timed to
/// σ 1.5 µs on a locked clock, camera at ECEF (4 273 000.123, 642 000.456, 4 670 000.789) m with
/// attitude `[0.5, 0.5, −0.5, 0.5]` (w, x, y, z), σ position NED (0.03, 0.04, 0.05) m and
/// attitude (3, 4, 5)·10⁻⁴ rad, the POS of [`pos_fixture`] at `mid_gps_ns`, gimbal
/// (0.75, −0.5) rad, [`good_flags`], no MARKxPVA check.
pub fn eo_fixture(frame: u64, mid_gps_ns: i64) -> ExposureEo {
    ExposureEo {
        exposure: Exposure {
            frame,
            mid_gps_ns: podd_core::clock::GpsNs(mid_gps_ns),
            sigma_ns: 1500.0,
            state: SyncState::Locked,
            exposure_ns: 1_000_000,
        },
        camera_ecef_m: [4_273_000.123, 642_000.456, 4_670_000.789],
        ecef_from_cam_wxyz: [0.5, 0.5, -0.5, 0.5],
        covariance: diagonal_covariance([
            0.03f64.powi(2),
            0.04f64.powi(2),
            0.05f64.powi(2),
            (1e-4 * 3.0f64).powi(2),
            (1e-4 * 4.0f64).powi(2),
            (1e-4 * 5.0f64).powi(2),
        ]),
        pos: pos_fixture(mid_gps_ns),
        gimbal_rad: [0.75, -0.5],
        flags: good_flags(),
        mark_check: None,
        interior: None,
    }
}

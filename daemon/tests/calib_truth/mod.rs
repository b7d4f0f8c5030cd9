//! Shared by the calibration tests: the errors podsim's `tower-crane-uncalibrated` injects, in
//! calib's parameter names and report units, taken from the scenario file (podsim's
//! `[mounting]`/`[camera]` against the integrator's `[nominal]`), never from the code under test.

#![allow(dead_code)]

use podsim::scenario::Scenario;

/// The injected truth in calib's parameter names and report units, from the scenario file.
pub(crate) fn truth(scenario: &Scenario) -> [(&'static str, f64); 14] {
    // Encoder zero offsets: podsim reads `dir·angle + zero`,
    // podd subtracts `dir·zero_nominal`, so the reported angle is off by
    // `dir·(zero_true − zero_nominal)` — the chain zero offset calib estimates. The elevation
    // zero offset is held fixed (it is a rotation about the same axis as the boresight pitch):
    // the boresight pitch estimates the sum, `pitch − dir·(zero_true − zero_nominal)`.
    let m = &scenario.mounting;
    let c = &scenario.camera;
    let n = scenario.nominal.as_ref().unwrap();
    let az = &m.azimuth_encoder;
    let el = &m.elevation_encoder;
    let az_zero =
        f64::from(az.direction) * (az.zero_offset_deg - n.azimuth_zero_offset_deg.unwrap());
    let el_zero =
        f64::from(el.direction) * (el.zero_offset_deg - n.elevation_zero_offset_deg.unwrap());
    [
        ("boresight_roll", m.boresight_deg[0]),
        ("boresight_pitch", m.boresight_deg[1] - el_zero),
        ("boresight_yaw", m.boresight_deg[2]),
        ("lever_arm_x", m.lever_arm_m[0]),
        ("lever_arm_y", m.lever_arm_m[1]),
        ("lever_arm_z", m.lever_arm_m[2]),
        ("azimuth_zero_offset", az_zero),
        ("focal_length", c.focal_length_mm / (c.pixel_pitch_um * 1e-3)),
        ("principal_point_x0", c.principal_offset_px[0]),
        ("principal_point_y0", c.principal_offset_px[1]),
        ("k1", c.k1),
        ("k2", c.k2),
        ("p1", c.p1),
        ("p2", c.p2),
    ]
}

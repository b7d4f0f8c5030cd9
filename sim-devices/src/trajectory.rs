//! True motion of the POS body: position, velocity and attitude as functions of time.
//!
//! Times here are offsets from the scenario start (`i64` ns); the maths uses f64 seconds of those
//! offsets only (sub-ns over days). The local frame is the site's tangent plane (north, east);
//! heights are set exactly above the ellipsoid height of the site.

use nalgebra::{Matrix3, Vector3};

use crate::attitude::NovatelAngles;
use crate::geodesy::Geodetic;
use crate::scenario::{Site, Trajectory};

/// Standard gravity for the coordinated-turn bank angle, m/s².
const G_MPS2: f64 = 9.806_65;

/// The true state of the POS body at one instant.
#[derive(Debug, Clone, Copy)]
pub struct BodyState {
    /// Position of the POS (body origin).
    pub geodetic: Geodetic,
    /// Same, ECEF m.
    pub ecef_m: Vector3<f64>,
    /// Velocity, local NED, m/s.
    pub vel_ned_mps: Vector3<f64>,
    /// Attitude `R_ned←frd`.
    pub r_ned_frd: Matrix3<f64>,
    /// The same attitude as NovAtel angles.
    pub angles: NovatelAngles,
}

/// A trajectory bound to its site.
#[derive(Debug, Clone)]
pub struct TrajectoryModel {
    site: Geodetic,
    spec: Trajectory,
}

/// Along-track distance and speed of a trapezoidal leg of length `l` at time `tau` into the leg.
fn trapezoid(l: f64, v: f64, a: f64, tau: f64) -> (f64, f64, f64) {
    let da = v * v / (2.0 * a);
    let (vp, ta, tc) = if 2.0 * da >= l {
        let vp = (a * l).sqrt();
        (vp, vp / a, 0.0)
    } else {
        (v, v / a, (l - 2.0 * da) / v)
    };
    let t_leg = 2.0 * ta + tc;
    let tau = tau.clamp(0.0, t_leg);
    let d_acc = 0.5 * a * ta * ta;
    let (s, sp) = if tau < ta {
        (0.5 * a * tau * tau, a * tau)
    } else if tau < ta + tc {
        (d_acc + vp * (tau - ta), vp)
    } else {
        let r = t_leg - tau;
        (l - 0.5 * a * r * r, a * r)
    };
    (s, sp, t_leg)
}

impl TrajectoryModel {
    /// Bind a trajectory to a site.
    pub fn new(site: &Site, spec: &Trajectory) -> Self {
        Self { site: Geodetic::from_deg(site.lat_deg, site.lon_deg, site.h_m), spec: spec.clone() }
    }

    /// Duration of one leg of a cable shuttle (s), for tests.
    pub fn leg_duration_s(&self) -> Option<f64> {
        match self.spec {
            Trajectory::CableShuttle { length_m, cruise_speed_mps, accel_mps2, .. } => {
                Some(trapezoid(length_m, cruise_speed_mps, accel_mps2, 0.0).2)
            }
            Trajectory::Orbit { .. } => None,
        }
    }

    fn place(&self, north_m: f64, east_m: f64, up_m: f64) -> Geodetic {
        let mut g = self.site.offset_ned(&Vector3::new(north_m, east_m, 0.0));
        g.h_m = self.site.h_m + up_m;
        g
    }

    /// State at `t_ns` after the scenario start. The velocity is the time derivative of the
    /// position itself (central difference over ±1 ms) in NED at the POS: the programme's
    /// nominal speed is along the site's tangent plane, but points sit at constant ellipsoidal
    /// height, so the true velocity is that × (1 + h/R) and turned by the site-to-POS angle.
    pub fn state(&self, t_ns: i64) -> BodyState {
        let t = t_ns as f64 * 1e-9;
        let (geodetic, angles) = self.position_and_attitude(t);
        let dt_s = 1e-3;
        let d_ecef = self.position_and_attitude(t + dt_s).0.to_ecef()
            - self.position_and_attitude(t - dt_s).0.to_ecef();
        let vel = geodetic.r_ecef_ned().transpose() * d_ecef / (2.0 * dt_s);
        BodyState {
            geodetic,
            ecef_m: geodetic.to_ecef(),
            vel_ned_mps: vel,
            r_ned_frd: angles.to_r_ned_frd(),
            angles,
        }
    }

    /// Position and attitude at `t` s after the start.
    fn position_and_attitude(&self, t: f64) -> (Geodetic, NovatelAngles) {
        match self.spec {
            Trajectory::CableShuttle {
                azimuth_deg,
                length_m,
                height_m,
                cruise_speed_mps,
                accel_mps2,
                dwell_s,
                start_offset_m,
                sway_roll_deg,
                sway_pitch_deg,
                sway_period_s,
            } => {
                let (_, _, t_leg) = trapezoid(length_m, cruise_speed_mps, accel_mps2, 0.0);
                let cycle = 2.0 * (t_leg + dwell_s);
                let tc = t.rem_euclid(cycle);
                // Distance along the cable (the velocity is the position's derivative: `state`).
                let s = if tc < t_leg {
                    trapezoid(length_m, cruise_speed_mps, accel_mps2, tc).0
                } else if tc < t_leg + dwell_s {
                    length_m
                } else if tc < 2.0 * t_leg + dwell_s {
                    length_m
                        - trapezoid(length_m, cruise_speed_mps, accel_mps2, tc - t_leg - dwell_s).0
                } else {
                    0.0
                };
                let az = azimuth_deg.to_radians();
                let x = start_offset_m + s;
                let g = self.place(x * az.cos(), x * az.sin(), height_m);
                let w = 2.0 * std::f64::consts::PI / sway_period_s;
                let angles = NovatelAngles {
                    roll_deg: sway_roll_deg * (w * t).sin(),
                    pitch_deg: sway_pitch_deg * (w * t).cos(),
                    azimuth_deg: azimuth_deg.rem_euclid(360.0),
                };
                (g, angles)
            }
            Trajectory::Orbit {
                centre_north_m,
                centre_east_m,
                radius_m,
                height_m,
                speed_mps,
                clockwise,
                start_bearing_deg,
            } => {
                let sign = if clockwise { 1.0 } else { -1.0 };
                let th = start_bearing_deg.to_radians() + sign * speed_mps / radius_m * t;
                let g = self.place(
                    centre_north_m + radius_m * th.cos(),
                    centre_east_m + radius_m * th.sin(),
                    height_m,
                );
                // Velocity along the direction of increasing (clockwise) bearing.
                let tangent = Vector3::new(-th.sin(), th.cos(), 0.0) * sign;
                let heading = tangent.y.atan2(tangent.x).to_degrees().rem_euclid(360.0);
                let bank = (speed_mps * speed_mps / (G_MPS2 * radius_m)).atan().to_degrees();
                let angles =
                    NovatelAngles { roll_deg: sign * bank, pitch_deg: 0.0, azimuth_deg: heading };
                (g, angles)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The velocity is the position's derivative in NED at the POS (not the programme's nominal
    /// speed in the site's axes): over 0.1 s the positions advance by it to < 0.1 mm, 2 km from
    /// the site and 1 km up, where the nominal one is ≈ 1.3 mm off (× (1 + h/R): 0.6 mm, turned
    /// by the site-to-POS angle 3·10⁻⁴ rad: 1.2 mm).
    #[test]
    fn velocity_is_the_positions_derivative_in_ned_at_the_pos() {
        let site = crate::scenario::Site {
            lat_deg: 35.95,
            lon_deg: 120.55,
            h_m: 8.0,
            geoid_undulation_m: 8.0,
        };
        let spec = Trajectory::Orbit {
            centre_north_m: 2000.0,
            centre_east_m: 0.0,
            radius_m: 800.0,
            height_m: 1000.0,
            speed_mps: 40.0,
            clockwise: true,
            start_bearing_deg: 180.0,
        };
        let m = TrajectoryModel::new(&site, &spec);
        for k in 0..20 {
            let t_ns = k * 1_000_000_000;
            let (a, b) = (m.state(t_ns - 50_000_000), m.state(t_ns + 50_000_000));
            let s = m.state(t_ns);
            let moved = s.geodetic.r_ecef_ned().transpose() * (b.ecef_m - a.ecef_m);
            let predicted = s.vel_ned_mps * 0.1;
            // (the chord of a 40 m/s, 800 m orbit over 0.1 s differs from the tangent by
            // v³t³/(24 r²) ≈ 0.01 mm)
            assert!((moved - predicted).norm() < 1e-4, "t {k} s: {:?}", moved - predicted);
        }
    }
}

//! Pose and gimbal angles at an instant, from the engine's sample series.
//!
//! POS position by cubic Hermite with velocity in ECEF, attitude by slerp of `ecef_from_body`
//! (so the local frames of the two samples cannot disagree), each encoder angle linearly with
//! unwrapping. Outside the covered span values are extrapolated and their quality says how far
//! ([`SampleQuality`]); the engine decides what that makes of the EO.

use georef::chain::PosPose;
use georef::interpolate::{
    PositionSample, hermite_position, interpolate_angle, slerp_attitude, wrap_pi,
};
use georef::intersect::Ellipsoid;
use nalgebra::{UnitQuaternion, Vector3};

use super::eo::SampleQuality;
use super::input::{AngleSample, PosSample};
use super::series::{Bracket, TimeSeries};
use crate::clock::GpsNs;

/// An encoder angle at an instant, as [`Interpolator::angle_at`] found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct AngleAt {
    pub(super) angle: f64,
    pub(super) rate: f64,
    pub(super) sigma_t_ns: f64,
    pub(super) extra_rad: f64,
    pub(super) quality: SampleQuality,
}

/// The POS pose at an instant with the rates covariance propagation needs.
#[derive(Debug, Clone, Copy)]
pub(super) struct InterpPose {
    pub(super) pose: PosPose,
    pub(super) sample: PosSample,
    pub(super) vel_ned: Vector3<f64>,
    pub(super) body_rate: Vector3<f64>,
}

/// The interpolation of the engine's series, with the limits of its options.
#[derive(Debug, Clone, Copy)]
pub(super) struct Interpolator<'a> {
    /// The ellipsoid of the POS solutions.
    pub(super) ell: &'a Ellipsoid,
    /// Longest extrapolation accepted without flagging it stale, ns.
    pub(super) max_extrapolation_ns: i64,
    /// Angular-acceleration σ of a gimbal axis (rad/s²).
    pub(super) gimbal_accel_sigma_rps2: f64,
}

impl Interpolator<'_> {
    /// POS pose (and rates) at `t`.
    pub(super) fn pos_at(
        &self,
        series: &TimeSeries<PosSample>,
        t: i64,
    ) -> (Option<InterpPose>, SampleQuality, bool) {
        let ell = self.ell;
        let ecef_body = |s: &PosSample| {
            let pose = PosPose::from_geodetic(
                ell,
                s.lat_rad,
                s.lon_rad,
                s.height_m,
                georef::attitude::body_to_local(s.roll_rad, s.pitch_rad, s.azimuth_rad),
            );
            let ecef_from_ned = UnitQuaternion::from_rotation_matrix(&pose.ecef_from_ned());
            let v_ecef = ecef_from_ned * Vector3::from(s.vel_ned_mps);
            (pose, ecef_from_ned * pose.ned_from_body, v_ecef)
        };
        match series.bracket(t) {
            Bracket::Empty => (None, SampleQuality::Missing, false),
            Bracket::Between { before, after } => {
                let (p0, q0, v0) = ecef_body(before);
                let (p1, q1, v1) = ecef_body(after);
                if before.gps_ns == after.gps_ns {
                    let rate = Vector3::zeros();
                    return (
                        Some(InterpPose {
                            pose: p0,
                            sample: *before,
                            vel_ned: Vector3::from(before.vel_ned_mps),
                            body_rate: rate,
                        }),
                        SampleQuality::Interpolated,
                        before.status_ok,
                    );
                }
                let a = PositionSample {
                    t_ns: before.gps_ns.ns(),
                    position_m: p0.position_ecef_m,
                    velocity_mps: v0,
                };
                let b = PositionSample {
                    t_ns: after.gps_ns.ns(),
                    position_m: p1.position_ecef_m,
                    velocity_mps: v1,
                };
                let (pos, _vel) = hermite_position(&a, &b, t).unwrap_or((p0.position_ecef_m, v0));
                let s = (t - before.gps_ns.ns()) as f64
                    / (after.gps_ns.ns() - before.gps_ns.ns()) as f64;
                let q = slerp_attitude(&q0, &q1, s);
                let dt_s = (after.gps_ns - before.gps_ns) as f64 * 1e-9;
                // Body rate (FRD axes): log(q0⁻¹ q1) / dt.
                let rate = (q0.inverse() * q1).scaled_axis() / dt_s;
                let mut pose = PosPose::from_ecef(ell, pos, UnitQuaternion::identity());
                let ned_from_ecef =
                    UnitQuaternion::from_rotation_matrix(&pose.ecef_from_ned()).inverse();
                pose.ned_from_body = ned_from_ecef * q;
                let lerp = |x: f64, y: f64| x + (y - x) * s;
                let (lat, lon, h) = georef::intersect::ecef_to_geodetic(ell, &pos);
                let ang = georef::attitude::body_to_novatel_angles(&pose.ned_from_body);
                let v = [0, 1, 2].map(|i| lerp(before.vel_ned_mps[i], after.vel_ned_mps[i]));
                let sample = PosSample {
                    gps_ns: GpsNs(t),
                    lat_rad: lat,
                    lon_rad: lon,
                    height_m: h,
                    vel_ned_mps: v,
                    roll_rad: ang.roll_rad,
                    pitch_rad: ang.pitch_rad,
                    azimuth_rad: ang.azimuth_rad,
                    status_ok: before.status_ok && after.status_ok,
                };
                (
                    Some(InterpPose { pose, sample, vel_ned: Vector3::from(v), body_rate: rate }),
                    self.across_gap(before.gps_ns.ns(), after.gps_ns.ns(), t),
                    sample.status_ok,
                )
            }
            Bracket::Outside { nearest, gap_ns, newer } => {
                // Constant-velocity, constant-attitude extrapolation from the nearest sample.
                let (p0, q0, v0) = ecef_body(nearest);
                let dt = if newer { gap_ns } else { -gap_ns } as f64 * 1e-9;
                let pos = p0.position_ecef_m + v0 * dt;
                let mut pose = PosPose::from_ecef(ell, pos, UnitQuaternion::identity());
                let ned_from_ecef =
                    UnitQuaternion::from_rotation_matrix(&pose.ecef_from_ned()).inverse();
                pose.ned_from_body = ned_from_ecef * q0;
                let (lat, lon, h) = georef::intersect::ecef_to_geodetic(ell, &pos);
                let sample = PosSample {
                    gps_ns: GpsNs(t),
                    lat_rad: lat,
                    lon_rad: lon,
                    height_m: h,
                    ..*nearest
                };
                let q = if gap_ns <= self.max_extrapolation_ns {
                    SampleQuality::Extrapolated(gap_ns)
                } else {
                    SampleQuality::Stale(gap_ns)
                };
                (
                    Some(InterpPose {
                        pose,
                        sample,
                        vel_ned: Vector3::from(nearest.vel_ned_mps),
                        body_rate: Vector3::zeros(),
                    }),
                    q,
                    nearest.status_ok,
                )
            }
        }
    }

    /// Quality of a value interpolated at `t` between samples at `t0` and `t1`: a bracket across
    /// a gap is only as good as the distance to its nearer sample, judged like an
    /// extrapolation (a 2 s encoder silence must not pass as "interpolated").
    pub(super) fn across_gap(&self, t0: i64, t1: i64, t: i64) -> SampleQuality {
        let nearest = (t - t0).min(t1 - t).max(0);
        if nearest > self.max_extrapolation_ns {
            SampleQuality::Stale(nearest)
        } else {
            SampleQuality::Interpolated
        }
    }

    /// Encoder angle, its rate, its sample-time σ (ns) and an extrapolation σ (rad), at `t`.
    ///
    /// Outside the covered span the angle is extrapolated with the rate of the two nearest
    /// samples; its σ grows as ½·a·gap² with `a` the configured angular-acceleration σ.
    pub(super) fn angle_at(&self, series: &TimeSeries<AngleSample>, t: i64) -> AngleAt {
        match series.bracket(t) {
            Bracket::Empty => AngleAt {
                angle: 0.0,
                rate: 0.0,
                sigma_t_ns: 0.0,
                extra_rad: 0.0,
                quality: SampleQuality::Missing,
            },
            Bracket::Between { before, after } => {
                if before.gps_ns == after.gps_ns {
                    return AngleAt {
                        angle: before.angle_rad,
                        rate: 0.0,
                        sigma_t_ns: before.sigma_t_ns,
                        extra_rad: 0.0,
                        quality: SampleQuality::Interpolated,
                    };
                }
                let s = (t - before.gps_ns) as f64 / (after.gps_ns - before.gps_ns) as f64;
                let angle = interpolate_angle(before.angle_rad, after.angle_rad, s);
                let rate = wrap_pi(after.angle_rad - before.angle_rad)
                    / ((after.gps_ns - before.gps_ns) as f64 * 1e-9);
                let quality = self.across_gap(before.gps_ns, after.gps_ns, t);
                // Across a gap the axis may have accelerated: with |acceleration| ≤ a the path
                // leaves the chord by at most a·(t − t0)(t1 − t)/2.
                let extra_rad = if after.gps_ns - before.gps_ns > self.max_extrapolation_ns {
                    let (d0, d1) =
                        ((t - before.gps_ns) as f64 * 1e-9, (after.gps_ns - t) as f64 * 1e-9);
                    0.5 * self.gimbal_accel_sigma_rps2 * d0 * d1
                } else {
                    0.0
                };
                AngleAt {
                    angle,
                    rate,
                    sigma_t_ns: before.sigma_t_ns.max(after.sigma_t_ns),
                    extra_rad,
                    quality,
                }
            }
            Bracket::Outside { nearest, gap_ns, newer } => {
                let w: Vec<&AngleSample> = series.window(t, 2).collect();
                let pair = if newer {
                    w.len().checked_sub(2).map(|i| (w[i], w[i + 1]))
                } else {
                    (w.len() >= 2).then(|| (w[0], w[1]))
                };
                // With a single sample the rate is unknown: holding the angle would be a
                // guess of a moving gimbal (the first exposures of a run, before the encoder
                // samples have a host→GPS mapping), so only an exact hit is not stale.
                let quality =
                    if gap_ns > self.max_extrapolation_ns || (pair.is_none() && gap_ns > 0) {
                        SampleQuality::Stale(gap_ns)
                    } else {
                        SampleQuality::Extrapolated(gap_ns)
                    };
                let rate = pair.map_or(0.0, |(a, b)| {
                    let dt = (b.gps_ns - a.gps_ns) as f64 * 1e-9;
                    if dt > 0.0 { wrap_pi(b.angle_rad - a.angle_rad) / dt } else { 0.0 }
                });
                let dt_s = (t - nearest.gps_ns) as f64 * 1e-9;
                let gap_s = gap_ns as f64 * 1e-9;
                AngleAt {
                    angle: wrap_pi(nearest.angle_rad + rate * dt_s),
                    rate,
                    sigma_t_ns: nearest.sigma_t_ns,
                    extra_rad: 0.5 * self.gimbal_accel_sigma_rps2 * gap_s * gap_s,
                    quality,
                }
            }
        }
    }
}

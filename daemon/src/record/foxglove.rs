//! JSON forms of the Foxglove schemas podd writes for viewers: `foxglove.PoseInFrame` (camera
//! pose, frame `ecef`) and `foxglove.LocationFix` (camera centre, and located targets, on
//! WGS84 — Foxglove's Map panel draws both).
//!
//! Field names follow Foxglove's published schema documentation (`timestamp {sec, nsec}`,
//! `frame_id`, `pose {position {x,y,z}, orientation {x,y,z,w}}`; `latitude`, `longitude`,
//! `altitude`, `position_covariance` (9, row-major ENU m²), `position_covariance_type`
//! (0 unknown, 1 approximated, 2 diagonal known, 3 known)). Timestamps are Unix time:
//! GPS time − leap seconds + 315 964 800 s (GPS epoch 1980-01-06 in Unix time).

use georef::intersect::{Ellipsoid, ecef_to_geodetic};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use podd_core::fusion::engine::ExposureEo;
use podd_core::locate::Target;

/// `foxglove.Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Seconds since the Unix epoch.
    pub sec: i64,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl Time {
    /// Unix time of GPS time `gps_ns` with `leap_seconds` = GPS − UTC.
    pub fn from_gps_ns(gps_ns: i64, leap_seconds: i32) -> Self {
        let unix_ns = protocols::time::gps_to_unix_ns(gps_ns, leap_seconds);
        Self {
            sec: unix_ns.div_euclid(1_000_000_000),
            nsec: unix_ns.rem_euclid(1_000_000_000) as u32,
        }
    }
}

/// `foxglove.Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Xyz {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position.
    pub position: Xyz,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `foxglove.PoseInFrame`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseInFrame {
    /// Mid-exposure time.
    pub timestamp: Time,
    /// Always `ecef`.
    pub frame_id: &'static str,
    /// Camera optical frame (x right, y down, z line of sight) in ECEF.
    pub pose: Pose,
}

impl PoseInFrame {
    /// The camera pose of an EO.
    pub fn from_eo(timestamp: Time, eo: &ExposureEo) -> Self {
        let [x, y, z] = eo.camera_ecef_m;
        let [qw, qx, qy, qz] = eo.ecef_from_cam_wxyz;
        Self {
            timestamp,
            frame_id: "ecef",
            pose: Pose {
                position: Xyz { x, y, z },
                orientation: Quaternion { x: qx, y: qy, z: qz, w: qw },
            },
        }
    }
}

/// `foxglove.LocationFix`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LocationFix {
    /// Mid-exposure time.
    pub timestamp: Time,
    /// Always `camera`.
    pub frame_id: &'static str,
    /// WGS84 latitude, deg.
    pub latitude: f64,
    /// Longitude, deg.
    pub longitude: f64,
    /// Ellipsoidal height, m.
    pub altitude: f64,
    /// ENU position covariance, row-major, m².
    pub position_covariance: [f64; 9],
    /// 3 = known.
    pub position_covariance_type: u8,
}

impl LocationFix {
    /// The camera centre of an EO with its position covariance (EO's NED → ENU).
    pub fn from_eo(timestamp: Time, eo: &ExposureEo) -> Self {
        let (lat, lon, h) = ecef_to_geodetic(&Ellipsoid::WGS84, &Vector3::from(eo.camera_ecef_m));
        let ned = Matrix3::from_fn(|r, c| eo.covariance[r][c]);
        // ENU = P · NED with P swapping north/east and negating down.
        let p = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
        let enu = p * ned * p.transpose();
        let mut cov = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                cov[3 * r + c] = enu[(r, c)];
            }
        }
        Self {
            timestamp,
            frame_id: "camera",
            latitude: lat.to_degrees(),
            longitude: lon.to_degrees(),
            altitude: h,
            position_covariance: cov,
            position_covariance_type: 3,
        }
    }
}

impl LocationFix {
    /// A located target (`frame_id` `target`), stamped with its frame's mid-exposure time,
    /// with its covariance (north/east/up → ENU).
    pub fn from_target(timestamp: Time, t: &Target) -> Self {
        let [nn, ne, nu, ee, eu, uu] = t.cov_neu_m2;
        Self {
            timestamp,
            frame_id: "target",
            latitude: t.lat,
            longitude: t.lon,
            altitude: t.alt_hae,
            position_covariance: [ee, ne, eu, ne, nn, nu, eu, nu, uu],
            position_covariance_type: 3,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_covariance_goes_from_neu_to_enu() {
        let t = Target {
            frame: 7,
            u: 1.0,
            v: 2.0,
            lat: 47.0,
            lon: 8.0,
            alt_hae: 400.0,
            ecef_m: [0.0; 3],
            gps_ns: 0,
            sigma_neu_m: [1.0, 2.0, 3.0],
            cov_neu_m2: [1.0, 0.5, 0.25, 4.0, 0.75, 9.0],
            range_m: 100.0,
            surface: Default::default(),
            surface_sigma_m: 1.0,
            degraded: false,
            reasons: Default::default(),
        };
        let f = LocationFix::from_target(Time { sec: 0, nsec: 0 }, &t);
        // Row-major ENU: [ee en eu; ne nn nu; ue un uu].
        assert_eq!(f.position_covariance, [4.0, 0.5, 0.75, 0.5, 1.0, 0.25, 0.75, 0.25, 9.0]);
        assert_eq!((f.latitude, f.longitude, f.altitude), (47.0, 8.0, 400.0));
    }

    #[test]
    fn gps_to_unix_time() {
        // GPS week 2400, 0 s = 2026-01-04T00:00:00 GPS; with 18 leap seconds that is
        // 2026-01-03T23:59:42Z = Unix 1767484782 (2026-01-04T00:00:00Z is 1767484800).
        let gps_ns = 2400i64 * 604_800 * 1_000_000_000 + 5;
        let t = Time::from_gps_ns(gps_ns, 18);
        assert_eq!(t, Time { sec: 1_767_484_782, nsec: 5 });
    }
}

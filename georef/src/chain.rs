//! The kinematic chain POS body → mount → gimbal azimuth → gimbal elevation → boresight → camera,
//! and the propagation of its input uncertainties into the camera pose.
//!
//! # Frames and rotations
//!
//! * POS body: FRD (x forward, y right, z down); its attitude is `ned_from_body`, e.g. from
//!   [`crate::attitude::body_to_local`].
//! * Gimbal base frame `B`: `body_from_base = R(mount_rpy_deg)`.
//! * Gimbal axis 1 (azimuth) rotates about base z (down): `base_from_yoke = Rz(θaz)`; + turns the
//!   line of sight to the right (clockwise seen from above).
//! * Gimbal axis 2 (elevation) rotates about the yoke's y (right): `yoke_from_payload = Ry(θel)`;
//!   + raises the line of sight, −90° looks straight down.
//! * Boresight: `payload_from_los = R(boresight_rpy_deg)` (small calibration rotation).
//! * Camera optical frame: x right, y down, z along the line of sight; from the line-of-sight FRD
//!   frame `los_from_cam = [[0,0,1],[1,0,0],[0,1,0]]` (optical x = FRD y, y = FRD z, z = FRD x).
//!
//! `R(rpy)` is [`crate::attitude::rotation_from_rpy_zyx`]: `Rz(yaw)·Ry(pitch)·Rx(roll)`.
//! Gimbal angles: `θ = reported − zero_offset` (the offset is what the encoder reads at the
//! axis's geometric zero). With all angles and offsets zero the camera looks along the POS's
//! forward axis with image "up" = POS up.
//!
//! **POS on the base** ([`PosPlacement::Base`]):
//! `ned_from_cam = ned_from_body · body_from_base · Rz(θaz) · Ry(θel) · payload_from_los ·
//! los_from_cam`; camera centre = POS + `ned_from_body · (lever_arm_m + body_from_base · Rz · Ry ·
//! camera_offset_m)` — `lever_arm_m` goes from the POS reference point to the gimbal rotation
//! centre (POS body axes), `camera_offset_m` from the rotation centre to the perspective centre
//! (payload axes).
//!
//! **POS on the payload** ([`PosPlacement::Payload`], the POS rides after the gimbal):
//! `ned_from_cam = ned_from_body · body_from_payload(mount) · payload_from_los · los_from_cam`;
//! camera centre = POS + `ned_from_body · lever_arm_m`; gimbal angles do not enter.
//!
//! # Covariance
//!
//! [`KinematicChain::pose_covariance`] propagates 12 inputs — POS position (N, E, D), POS
//! attitude (NovAtel roll, pitch, azimuth, i.e. the INSSTDEV quantities), gimbal angles (az, el),
//! exposure time error δt (acting through the platform velocity, the body angular rate and the
//! gimbal rates), and boresight (roll, pitch, yaw) — plus, in closed form, the lever arm (a
//! position error `ned_from_body · δl`) and the encoder zero offsets (added to the gimbal angle
//! σ) — into a 6×6 covariance of the camera pose:
//! position error in local NED (m) then attitude error as a small rotation vector in local NED
//! (rad, left-multiplied: `ned_from_cam' = exp([δθ]×)·ned_from_cam`). The Jacobian is computed by
//! central finite differences of the full chain (steps: 1 cm, 10 µrad, 1 ms), evaluated on
//! the offset from the POS point so no digits cancel against the 6e6 m ECEF coordinates; the chain is smooth
//! and nearly linear over those steps, so truncation errors are < 1e-9 relative.
//!
//! Limitation: the POS attitude σ's are applied to NovAtel's Euler angles, which degenerate at
//! pitch ±90° (roll and azimuth then turn about the same axis, and the third axis gets no σ).
//! That only happens for a POS whose own forward axis points vertically (e.g. a payload POS
//! mounted along a nadir line of sight without a SPAN frame rotation); configure the SPAN frame
//! so its pitch stays away from ±90°.

use nalgebra::{Matrix3, Rotation3, SMatrix, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::attitude::{
    body_to_local, body_to_novatel_angles, ecef_from_ned, rotation_from_rpy_zyx,
};
use crate::ecef::{ecef_to_geodetic, geodetic_to_ecef};
use crate::ellipsoid::Ellipsoid;

/// Where the POS sits relative to the gimbal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PosPlacement {
    /// On the gimbal base (the aircraft side): the gimbal angles enter the chain.
    #[default]
    Base,
    /// On the payload, after the gimbal: the POS attitude is the payload attitude.
    Payload,
}

/// Gimbal encoder zero offsets.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GimbalConfig {
    /// Azimuth reading at the geometric zero (deg).
    #[serde(default)]
    pub azimuth_zero_offset_deg: f64,
    /// Elevation reading at the geometric zero (deg).
    #[serde(default)]
    pub elevation_zero_offset_deg: f64,
}

/// The kinematic chain configuration (see the module docs for every frame).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainConfig {
    /// Where the POS sits.
    #[serde(default)]
    pub pos_placement: PosPlacement,
    /// Mount rotation, roll/pitch/yaw (deg): `body_from_base` (or `body_from_payload`).
    #[serde(default)]
    pub mount_rpy_deg: [f64; 3],
    /// Lever arm in POS body axes (m): POS → gimbal centre (base) or POS → camera (payload).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// Gimbal centre → camera perspective centre in payload axes (m); base placement only.
    #[serde(default)]
    pub camera_offset_m: [f64; 3],
    /// Gimbal encoder zero offsets.
    #[serde(default)]
    pub gimbal: GimbalConfig,
    /// Boresight calibration rotation, roll/pitch/yaw (deg): `payload_from_los`.
    #[serde(default)]
    pub boresight_rpy_deg: [f64; 3],
}

/// Errors in the chain configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChainError {
    /// A value is not finite.
    #[error("chain config: {field} is not finite")]
    NotFinite {
        /// The config key.
        field: &'static str,
    },
    /// A mounting correlation matrix that is not one.
    #[error("mounting correlation: {what}")]
    MountingCorrelation {
        /// What is wrong, naming the parameters.
        what: String,
    },
}

/// The mounting's 8×8 covariance (rad, m), in the order of [`MOUNTING_PARAMETERS`], from its
/// σ (boresight roll/pitch/yaw and the gimbal zero offsets in degrees, the lever arm in metres)
/// and their correlations `rho`.
pub fn mounting_covariance(
    boresight_rpy_sigma_deg: [f64; 3],
    lever_arm_sigma_m: [f64; 3],
    zero_offset_sigma_deg: [f64; 2],
    rho: &[[f64; 8]; 8],
) -> SMatrix<f64, 8, 8> {
    let b = boresight_rpy_sigma_deg.map(f64::to_radians);
    let z = zero_offset_sigma_deg.map(f64::to_radians);
    let l = lever_arm_sigma_m;
    let sd = [b[0], b[1], b[2], l[0], l[1], l[2], z[0], z[1]];
    SMatrix::from_fn(|i, j| sd[i] * sd[j] * rho[i][j])
}

/// Checks a correlation matrix of the [`MOUNTING_PARAMETERS`]: finite, symmetric, |ρ| ≤ 1,
/// ones on the diagonal, positive semi-definite (to rounding). The error names the entry.
pub fn check_mounting_correlation(rho: &[[f64; 8]; 8]) -> Result<(), ChainError> {
    let bad = |what: String| Err(ChainError::MountingCorrelation { what });
    let names = MOUNTING_PARAMETERS;
    for i in 0..8 {
        for j in 0..8 {
            let (v, t) = (rho[i][j], rho[j][i]);
            if !v.is_finite()
                || v.abs() > 1.0 + 1e-9
                || (v - t).abs() > 1e-9
                || (i == j && (v - 1.0).abs() > 1e-9)
            {
                return bad(format!("{v} at {} × {}", names[i], names[j]));
            }
        }
    }
    let min = SMatrix::<f64, 8, 8>::from_fn(|i, j| rho[i][j]).symmetric_eigenvalues().min();
    if min < -1e-6 {
        return bad(format!("not positive semi-definite (eigenvalue {min:.3e})"));
    }
    Ok(())
}

/// The POS solution at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosPose {
    /// Position of the POS reference point (ECEF, m).
    pub position_ecef_m: Vector3<f64>,
    /// Geodetic latitude of that point (rad); defines the local NED frame.
    pub lat_rad: f64,
    /// Longitude (rad).
    pub lon_rad: f64,
    /// Attitude: POS body (FRD) → local NED.
    pub ned_from_body: UnitQuaternion<f64>,
}

impl PosPose {
    /// From geodetic coordinates; `height_m` is *ellipsoidal*. INSPVA/INSPVAS report
    /// ellipsoidal height; INSPVAX reports height above mean sea level plus an undulation field,
    /// so pass `height + undulation` for it.
    pub fn from_geodetic(
        ell: &Ellipsoid,
        lat_rad: f64,
        lon_rad: f64,
        height_m: f64,
        ned_from_body: UnitQuaternion<f64>,
    ) -> Self {
        Self {
            position_ecef_m: geodetic_to_ecef(ell, lat_rad, lon_rad, height_m),
            lat_rad,
            lon_rad,
            ned_from_body,
        }
    }

    /// From an ECEF position (e.g. interpolated); latitude/longitude are computed exactly.
    pub fn from_ecef(
        ell: &Ellipsoid,
        position_ecef_m: Vector3<f64>,
        ned_from_body: UnitQuaternion<f64>,
    ) -> Self {
        let (lat_rad, lon_rad, _) = ecef_to_geodetic(ell, &position_ecef_m);
        Self { position_ecef_m, lat_rad, lon_rad, ned_from_body }
    }

    /// `ecef_from_ned` at the POS.
    pub fn ecef_from_ned(&self) -> Rotation3<f64> {
        ecef_from_ned(self.lat_rad, self.lon_rad)
    }
}

/// Gimbal encoder angles as reported (before zero offsets), radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GimbalAngles {
    /// Axis 1, about the base z (down) axis.
    pub azimuth_rad: f64,
    /// Axis 2, about the yoke y (right) axis.
    pub elevation_rad: f64,
}

/// Camera exterior orientation: perspective centre and attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Perspective centre (ECEF, m).
    pub position_ecef_m: Vector3<f64>,
    /// Camera optical frame (x right, y down, z line of sight) → ECEF.
    pub ecef_from_cam: UnitQuaternion<f64>,
}

/// Rates used to turn an exposure-time error into pose errors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseRates {
    /// Platform velocity in local NED (m/s).
    pub velocity_ned_mps: Vector3<f64>,
    /// Body angular rate in POS body axes (FRD, rad/s).
    pub body_rate_rps: Vector3<f64>,
    /// Gimbal axis rates (azimuth, elevation), rad/s.
    pub gimbal_rate_rps: [f64; 2],
}

/// 1σ uncertainties of the chain inputs (all independent).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChainSigmas {
    /// POS position σ north, east, down (m) — INSSTDEV latitude/longitude/height σ.
    pub position_ned_m: [f64; 3],
    /// POS roll, pitch, azimuth σ (rad) — INSSTDEV.
    pub attitude_rpy_rad: [f64; 3],
    /// Gimbal azimuth, elevation σ (rad) — e.g. quantisation step / √12.
    pub gimbal_rad: [f64; 2],
    /// Exposure time σ (s).
    pub time_s: f64,
    /// Boresight roll, pitch, yaw σ (rad) — from calibration, or the mounting's tolerance.
    pub boresight_rad: [f64; 3],
    /// Lever arm σ in POS body axes (m) — the survey's, a calibration's, or the design
    /// tolerance of an unsurveyed mounting. Enters the camera position only.
    pub lever_arm_m: [f64; 3],
    /// Encoder zero offset σ azimuth, elevation (rad): a constant error of the reported
    /// angles, added to the gimbal angle σ in quadrature.
    pub zero_offset_rad: [f64; 2],
    /// The mounting's full covariance, when known (a calibration's, with its correlations), in
    /// the order of [`MOUNTING_PARAMETERS`]. It replaces `boresight_rad`, `lever_arm_m` and
    /// `zero_offset_rad`, which treat the eight as independent: a calibration determines
    /// combinations (a boresight pitch with the elevation zero offset, a boresight yaw with
    /// the azimuth zero offset at nadir) far better than each alone.
    pub mounting_covariance: Option<SMatrix<f64, 8, 8>>,
}

/// The mounting parameters of [`ChainSigmas::mounting_covariance`], in order: boresight roll,
/// pitch, yaw (rad), lever arm x, y, z (m, POS body axes), encoder zero offset azimuth,
/// elevation (rad). The names are the calibration's.
pub const MOUNTING_PARAMETERS: [&str; 8] = [
    "boresight_roll",
    "boresight_pitch",
    "boresight_yaw",
    "lever_arm_x",
    "lever_arm_y",
    "lever_arm_z",
    "azimuth_zero_offset",
    "elevation_zero_offset",
];

/// A validated kinematic chain with its fixed rotations precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicChain {
    placement: PosPlacement,
    body_from_base: Rotation3<f64>,
    lever_arm_m: Vector3<f64>,
    camera_offset_m: Vector3<f64>,
    az_zero_rad: f64,
    el_zero_rad: f64,
    boresight_rpy_rad: Vector3<f64>,
    los_from_cam: Rotation3<f64>,
}

impl KinematicChain {
    /// Validates the config and precomputes the fixed rotations.
    pub fn from_config(c: &ChainConfig) -> Result<Self, ChainError> {
        let check = |field: &'static str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(ChainError::NotFinite { field })
            }
        };
        check("mount_rpy_deg", &c.mount_rpy_deg)?;
        check("lever_arm_m", &c.lever_arm_m)?;
        check("camera_offset_m", &c.camera_offset_m)?;
        check("boresight_rpy_deg", &c.boresight_rpy_deg)?;
        check("gimbal", &[c.gimbal.azimuth_zero_offset_deg, c.gimbal.elevation_zero_offset_deg])?;
        let m = c.mount_rpy_deg.map(f64::to_radians);
        Ok(Self {
            placement: c.pos_placement,
            body_from_base: rotation_from_rpy_zyx(m[0], m[1], m[2]),
            lever_arm_m: Vector3::from(c.lever_arm_m),
            camera_offset_m: Vector3::from(c.camera_offset_m),
            az_zero_rad: c.gimbal.azimuth_zero_offset_deg.to_radians(),
            el_zero_rad: c.gimbal.elevation_zero_offset_deg.to_radians(),
            boresight_rpy_rad: Vector3::from(c.boresight_rpy_deg.map(f64::to_radians)),
            los_from_cam: Rotation3::from_matrix_unchecked(Matrix3::new(
                0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            )),
        })
    }

    /// Where the POS sits.
    pub fn placement(&self) -> PosPlacement {
        self.placement
    }

    /// Camera attitude `body_from_cam` and perspective-centre offset from the POS in body axes.
    fn body_frame(
        &self,
        g: &GimbalAngles,
        boresight_delta_rad: &Vector3<f64>,
    ) -> (Rotation3<f64>, Vector3<f64>) {
        let b = self.boresight_rpy_rad + boresight_delta_rad;
        let payload_from_cam = rotation_from_rpy_zyx(b.x, b.y, b.z) * self.los_from_cam;
        match self.placement {
            PosPlacement::Base => {
                let base_from_payload = Rotation3::from_axis_angle(
                    &Vector3::z_axis(),
                    g.azimuth_rad - self.az_zero_rad,
                ) * Rotation3::from_axis_angle(
                    &Vector3::y_axis(),
                    g.elevation_rad - self.el_zero_rad,
                );
                let body_from_payload = self.body_from_base * base_from_payload;
                (
                    body_from_payload * payload_from_cam,
                    self.lever_arm_m + body_from_payload * self.camera_offset_m,
                )
            }
            PosPlacement::Payload => (self.body_from_base * payload_from_cam, self.lever_arm_m),
        }
    }

    /// Camera pose from the POS pose and the gimbal angles.
    pub fn camera_pose(&self, pos: &PosPose, gimbal: &GimbalAngles) -> CameraPose {
        self.camera_pose_perturbed(pos, gimbal, &Vector3::zeros())
    }

    fn camera_pose_perturbed(
        &self,
        pos: &PosPose,
        gimbal: &GimbalAngles,
        boresight_delta_rad: &Vector3<f64>,
    ) -> CameraPose {
        let (offset, ecef_from_cam) = self.offset_and_attitude(pos, gimbal, boresight_delta_rad);
        CameraPose { position_ecef_m: pos.position_ecef_m + offset, ecef_from_cam }
    }

    /// Perspective centre relative to the POS point (ECEF axes, m) and `ecef_from_cam`. Kept
    /// separate from the ~6e6 m absolute position so finite differences do not cancel digits.
    fn offset_and_attitude(
        &self,
        pos: &PosPose,
        gimbal: &GimbalAngles,
        boresight_delta_rad: &Vector3<f64>,
    ) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let (body_from_cam, offset_body) = self.body_frame(gimbal, boresight_delta_rad);
        let ecef_from_ned = UnitQuaternion::from_rotation_matrix(&pos.ecef_from_ned());
        let ecef_from_body = ecef_from_ned * pos.ned_from_body;
        (
            ecef_from_body * offset_body,
            ecef_from_body * UnitQuaternion::from_rotation_matrix(&body_from_cam),
        )
    }

    /// Camera attitude relative to local NED at the POS, `ned_from_cam`.
    pub fn ned_from_cam(&self, pos: &PosPose, gimbal: &GimbalAngles) -> UnitQuaternion<f64> {
        let (body_from_cam, _) = self.body_frame(gimbal, &Vector3::zeros());
        pos.ned_from_body * UnitQuaternion::from_rotation_matrix(&body_from_cam)
    }

    /// 6×12 Jacobian of the camera pose (position NED m, attitude rotation vector NED rad) with
    /// respect to the 12 inputs listed in the module docs, by central differences.
    pub fn pose_jacobian(
        &self,
        pos: &PosPose,
        gimbal: &GimbalAngles,
        rates: &PoseRates,
    ) -> SMatrix<f64, 6, 12> {
        let ecef_from_ned = pos.ecef_from_ned();
        let ned_from_ecef = ecef_from_ned.inverse();
        let angles = body_to_novatel_angles(&pos.ned_from_body);
        const STEPS: [f64; 12] =
            [1e-2, 1e-2, 1e-2, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-3, 1e-5, 1e-5, 1e-5];
        // Returns (camera position minus the nominal POS position in ECEF axes, ecef_from_cam).
        let eval = |i: usize, h: f64| -> (Vector3<f64>, UnitQuaternion<f64>) {
            let mut p = *pos;
            let mut g = *gimbal;
            let mut bs = Vector3::zeros();
            // Shift of the POS point (ECEF axes); the NED frame of the nominal POS is kept (the
            // change of the frame with position is second order).
            let mut shift_ned = Vector3::zeros();
            match i {
                0..=2 => shift_ned[i] = h,
                3..=5 => {
                    let mut a = angles;
                    match i {
                        3 => a.roll_rad += h,
                        4 => a.pitch_rad += h,
                        _ => a.azimuth_rad += h,
                    }
                    p.ned_from_body = body_to_local(a.roll_rad, a.pitch_rad, a.azimuth_rad);
                }
                6 => g.azimuth_rad += h,
                7 => g.elevation_rad += h,
                8 => {
                    shift_ned = rates.velocity_ned_mps * h;
                    p.ned_from_body *= UnitQuaternion::from_scaled_axis(rates.body_rate_rps * h);
                    g.azimuth_rad += rates.gimbal_rate_rps[0] * h;
                    g.elevation_rad += rates.gimbal_rate_rps[1] * h;
                }
                _ => bs[i - 9] = h,
            }
            let (offset, att) = self.offset_and_attitude(&p, &g, &bs);
            (ecef_from_ned * shift_ned + offset, att)
        };
        let mut jac = SMatrix::<f64, 6, 12>::zeros();
        for (i, &step) in STEPS.iter().enumerate() {
            let plus = eval(i, step);
            let minus = eval(i, -step);
            let dpos = ned_from_ecef * (plus.0 - minus.0) / (2.0 * step);
            // Rotation-vector difference in NED: log(R+ · R−ᵀ) / 2h, expressed in NED.
            let drot_ecef = (plus.1 * minus.1.inverse()).scaled_axis();
            let drot = ned_from_ecef * drot_ecef / (2.0 * step);
            for r in 0..3 {
                jac[(r, i)] = dpos[r];
                jac[(r + 3, i)] = drot[r];
            }
        }
        jac
    }

    /// 6×6 covariance of the camera pose (position NED m², attitude rotation vector NED rad²)
    /// from independent input σ's (see the module docs), and the mounting's full covariance
    /// when [`ChainSigmas::mounting_covariance`] gives it.
    pub fn pose_covariance(
        &self,
        pos: &PosPose,
        gimbal: &GimbalAngles,
        rates: &PoseRates,
        sigmas: &ChainSigmas,
    ) -> SMatrix<f64, 6, 6> {
        let j = self.pose_jacobian(pos, gimbal, rates);
        let s = sigmas;
        // With the mounting's full covariance the diagonal mounting terms are left out here and
        // the covariance enters below, correlations and all.
        let full = s.mounting_covariance.is_some();
        let (zero, boresight) =
            if full { ([0.0; 2], [0.0; 3]) } else { (s.zero_offset_rad, s.boresight_rad) };
        let sig = [
            s.position_ned_m[0],
            s.position_ned_m[1],
            s.position_ned_m[2],
            s.attitude_rpy_rad[0],
            s.attitude_rpy_rad[1],
            s.attitude_rpy_rad[2],
            s.gimbal_rad[0].hypot(zero[0]),
            s.gimbal_rad[1].hypot(zero[1]),
            s.time_s,
            boresight[0],
            boresight[1],
            boresight[2],
        ];
        let mut cov_in = SMatrix::<f64, 12, 12>::zeros();
        for (i, v) in sig.iter().enumerate() {
            cov_in[(i, i)] = v * v;
        }
        let mut cov = j * cov_in * j.transpose();
        let r = *pos.ned_from_body.to_rotation_matrix().matrix();
        if let Some(m) = &s.mounting_covariance {
            // ∂pose/∂mounting: the boresight columns of the chain's Jacobian; the lever arm moves
            // the position by ned_from_body · δl; a zero offset z enters as (θ − z), so its
            // column is minus the gimbal angle's.
            let mut jm = SMatrix::<f64, 6, 8>::zeros();
            for row in 0..6 {
                for k in 0..3 {
                    jm[(row, k)] = j[(row, 9 + k)];
                }
                jm[(row, 6)] = -j[(row, 6)];
                jm[(row, 7)] = -j[(row, 7)];
            }
            for a in 0..3 {
                for b in 0..3 {
                    jm[(a, 3 + b)] = r[(a, b)];
                }
            }
            cov += jm * m * jm.transpose();
            return cov;
        }
        // Lever arm: camera centre = POS + ned_from_body · lever_arm (both placements), so its
        // error moves the position only, by ned_from_body · δl.
        if s.lever_arm_m != [0.0; 3] {
            let l = Matrix3::from_diagonal(&Vector3::from(s.lever_arm_m.map(|x| x * x)));
            let add = r * l * r.transpose();
            for a in 0..3 {
                for b in 0..3 {
                    cov[(a, b)] += add[(a, b)];
                }
            }
        }
        cov
    }
}

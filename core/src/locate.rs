//! The pure half of `?LOCATE`: a pixel of a frame → its ray from the frame's EO, intersected
//! with the configured target surface (`[target]`: a constant ellipsoidal height, or sea level
//! = geoid + tide, [`georef::surface`]), with the target σ propagated from the EO covariance,
//! the pixel σ and the surface's height σ (`georef::intersect::locate_with_covariance`).
//!
//! The daemon answers requests from an [`EoStore`] of recent EOs; replay rebuilds the same view
//! with [`find_in_prefix`], so it answers exactly as the live daemon did (see the daemon's
//! `runtime::locate` for the recording and threading side).

use std::collections::VecDeque;
use std::path::PathBuf;

use georef::camera::CameraModel;
use georef::chain::CameraPose;
use georef::intersect::{Ellipsoid, ecef_to_geodetic, locate_with_covariance};
use georef::surface::{
    EGM96_SIGMA_M, EllipsoidHeight, SurfaceError, SurfaceHit, SurfaceKind, TargetSurface,
    intersect_surface,
};
use nalgebra::Unit;
use serde::{Deserialize, Serialize};

use crate::fusion::engine::ExposureEo;
use crate::fusion::integrity::Reasons;

/// 1σ of a Copernicus GLO-30 height, m: its specification's absolute vertical accuracy,
/// < 4 m LE90 (90 % linear error), over the 1.6449 of a normal's two-sided 90 % point.
pub const COPERNICUS_GLO30_SIGMA_M: f64 = 4.0 * georef::dem::LE90_TO_SIGMA;

/// What a DEM's heights are above (`[target] dem_vertical`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DemVerticalKind {
    /// Orthometric heights above the geoid of the configured `geoid_grid`: the ellipsoidal
    /// height is H + N of that grid. SRTM is on EGM96 (PROJ's `egm96_15.gtx`), Copernicus GLO-30
    /// on EGM2008 (name an EGM2008 grid then; EGM96 differs from it by up to a few metres).
    /// `"egm96"`, the name before 2026-12-24, is accepted for it.
    #[default]
    #[serde(alias = "egm96")]
    Geoid,
    /// Ellipsoidal (WGS 84) heights.
    Ellipsoid,
}

/// The surface `?LOCATE` intersects pixel rays with, and the σ's of the measurement.
///
/// `surface = "ellipsoid"` (the default) is the constant ellipsoidal height `height_m` ±
/// `height_sigma_m`. `surface = "sea-level"` is the geoid of the grid `geoid_grid` (a PROJ grid,
/// GTX or GeoTIFF, e.g. `/usr/share/proj/egm96_15.gtx` from Debian's `proj-data`) plus `tide_m`, with σ
/// = √(`geoid_sigma_m`² + `tide_sigma_m`²); `height_m`/`height_sigma_m` are not used then.
/// `surface = "terrain"` is the GeoTIFF DEM `dem` (heights above `dem_vertical`: the geoid of
/// `geoid_grid`, or the ellipsoid), σ = √(`dem_sigma_m`² + `geoid_sigma_m`²) (the geoid's only
/// for an orthometric DEM), pixel rays marched along ([`georef::dem`]). The
/// grid is read by the caller (the daemon's `service::config::target_surface`): this crate does
/// no IO.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TargetConfig {
    /// Which surface (`"ellipsoid"`, `"sea-level"` or `"terrain"`).
    pub surface: SurfaceKind,
    /// Ellipsoidal (WGS 84) height of the ground or sea surface, m (`surface = "ellipsoid"`).
    pub height_m: f64,
    /// 1σ of that height, m.
    pub height_sigma_m: f64,
    /// The geoid grid (`surface = "sea-level"`, and `"terrain"` with `dem_vertical = "geoid"`):
    /// an absolute path to a PROJ GTX or GeoTIFF grid.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geoid_grid: Option<PathBuf>,
    /// 1σ of the grid's undulation, m (default [`EGM96_SIGMA_M`], EGM96's global accuracy).
    pub geoid_sigma_m: f64,
    /// Sea surface above the geoid (tide, offset), m (`surface = "sea-level"`).
    pub tide_m: f64,
    /// 1σ of `tide_m`, m.
    pub tide_sigma_m: f64,
    /// The DEM (`surface = "terrain"`): an absolute path to a GeoTIFF of heights on
    /// geographic (WGS 84) coordinates, e.g. an SRTM or Copernicus tile.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dem: Option<PathBuf>,
    /// What the DEM's heights are above: `"geoid"` (orthometric on the geoid of `geoid_grid`:
    /// an EGM96 grid for SRTM, an EGM2008 grid for Copernicus) or `"ellipsoid"`.
    pub dem_vertical: DemVerticalKind,
    /// 1σ of a DEM height, m (default [`COPERNICUS_GLO30_SIGMA_M`]).
    pub dem_sigma_m: f64,
    /// 1σ of a pixel measurement in u and v, px.
    pub pixel_sigma_px: f64,
    /// How many recent exposures' EOs are kept for `?LOCATE` (by frame number).
    pub keep_exposures: usize,
}

impl Default for TargetConfig {
    fn default() -> Self {
        TargetConfig {
            surface: SurfaceKind::Ellipsoid,
            height_m: 0.0,
            height_sigma_m: 1.0,
            geoid_grid: None,
            geoid_sigma_m: EGM96_SIGMA_M,
            tide_m: 0.0,
            tide_sigma_m: 0.0,
            dem: None,
            dem_vertical: DemVerticalKind::Geoid,
            dem_sigma_m: COPERNICUS_GLO30_SIGMA_M,
            pixel_sigma_px: 0.5,
            keep_exposures: 1024,
        }
    }
}

impl TargetConfig {
    /// The constant-height surface of `height_m` ± `height_sigma_m` (`surface = "ellipsoid"`).
    pub fn ellipsoid(&self) -> EllipsoidHeight {
        EllipsoidHeight { height_m: self.height_m, sigma_m: self.height_sigma_m }
    }

    /// The sea-level surface on `grid` with this configuration's tide and σ's.
    pub fn sea_level(
        &self,
        grid: std::sync::Arc<georef::geoid::GeoidGrid>,
    ) -> georef::surface::SeaLevel {
        georef::surface::SeaLevel {
            grid,
            geoid_sigma_m: self.geoid_sigma_m,
            tide_m: self.tide_m,
            tide_sigma_m: self.tide_sigma_m,
        }
    }
}

/// podd `TARGET`: where a pixel of a frame lands on the ground.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// Frame number asked for.
    pub frame: u64,
    /// Pixel column asked for.
    pub u: f64,
    /// Pixel row asked for.
    pub v: f64,
    /// Latitude, deg.
    pub lat: f64,
    /// Longitude, deg.
    pub lon: f64,
    /// Ellipsoidal height, m.
    #[serde(rename = "altHAE")]
    pub alt_hae: f64,
    /// ECEF, m.
    pub ecef_m: [f64; 3],
    /// Mid-exposure GPS time of the frame's EO, ns (0 from a daemon older than this field).
    #[serde(default)]
    pub gps_ns: i64,
    /// 1σ north, east, up, m.
    pub sigma_neu_m: [f64; 3],
    /// Covariance in local north/east/up, m²: `[nn, ne, nu, ee, eu, uu]` (the upper triangle,
    /// as `--residuals` writes it); the north–east block is the horizontal error ellipse.
    #[serde(default)]
    pub cov_neu_m2: [f64; 6],
    /// Slant range camera → target, m.
    pub range_m: f64,
    /// The surface it was located on (`ellipsoid` from a daemon older than this field).
    #[serde(default)]
    pub surface: SurfaceKind,
    /// 1σ of the surface's height there, m (in `sigma_neu_m[2]` with the other errors).
    #[serde(default)]
    pub surface_sigma_m: f64,
    /// The EO it came from was degraded.
    pub degraded: bool,
    /// Why (the EO's reasons; empty when not degraded).
    #[serde(default, skip_serializing_if = "Reasons::is_empty")]
    pub reasons: Reasons,
}

/// The recent EOs, by arrival order.
#[derive(Debug, Clone)]
pub struct EoStore {
    keep: usize,
    eos: VecDeque<ExposureEo>,
    received: u64,
}

impl EoStore {
    /// A store keeping the last `keep` EOs (≥ 1).
    pub fn new(keep: usize) -> Self {
        Self { keep: keep.max(1), eos: VecDeque::new(), received: 0 }
    }

    /// Appends an EO, forgetting the oldest beyond `keep`.
    pub fn push(&mut self, eo: ExposureEo) {
        if self.eos.len() == self.keep {
            self.eos.pop_front();
        }
        self.eos.push_back(eo);
        self.received += 1;
    }

    /// EOs received so far (the `eo_seq` of a request answered now).
    pub fn received(&self) -> u64 {
        self.received
    }

    /// How many EOs it keeps.
    pub fn keep(&self) -> usize {
        self.keep
    }

    /// The frame of the EO received last (`None` before the first).
    pub fn newest_frame(&self) -> Option<u64> {
        self.eos.back().map(|e| e.exposure.frame)
    }

    /// The newest EO of `frame`.
    pub fn find(&self, frame: u64) -> Option<&ExposureEo> {
        self.eos.iter().rev().find(|e| e.exposure.frame == frame)
    }
}

/// The newest EO of `frame` among the last `keep` of `eos[..eo_seq]` — the view an
/// [`EoStore`] fed `eos` in order had after `eo_seq` of them.
pub fn find_in_prefix(
    eos: &[ExposureEo],
    eo_seq: u64,
    keep: usize,
    frame: u64,
) -> Option<&ExposureEo> {
    let end = (eo_seq as usize).min(eos.len());
    let start = end.saturating_sub(keep.max(1));
    eos[start..end].iter().rev().find(|e| e.exposure.frame == frame)
}

/// A `?LOCATE` request as recorded on `/locate` (its log time is the host time it was
/// answered).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LocateRecord {
    /// Frame asked for.
    pub frame: u64,
    /// Pixel column.
    pub u: f64,
    /// Pixel row.
    pub v: f64,
    /// EOs the store had received when it was answered.
    pub eo_seq: u64,
    /// Whether it was answered with a TARGET (else an ERROR).
    pub located: bool,
}

/// Why a pixel could not be located.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocateError {
    /// The ray does not reach the surface (or the pixel cannot be undistorted).
    #[error(transparent)]
    Intersect(#[from] georef::intersect::IntersectError),
    /// The surface has no height where the ray lands, or the intersection did not settle.
    #[error(transparent)]
    Surface(#[from] SurfaceError),
    /// The pixel is not on the sensor (pixel-centre convention: edges at −0.5 and size − 0.5):
    /// the camera model says nothing about rays outside the image, so no target is given.
    #[error("pixel ({u_px}, {v_px}) is outside the {width_px}×{height_px} image")]
    OutsideImage {
        /// Requested column, px.
        u_px: f64,
        /// Requested row, px.
        v_px: f64,
        /// Image width, px.
        width_px: u32,
        /// Image height, px.
        height_px: u32,
    },
}

/// Where the ray of pixel (`u_px`, `v_px`) from the camera at `pose` meets `surface`
/// ([`intersect_surface`]): the point `?LOCATE`, the KLV frame centre and corners and the map
/// footprints all take, so that they agree on every surface. (No check that the pixel is on the
/// sensor: the footprint corners are its outer edges.)
pub fn pixel_on_surface(
    camera: &CameraModel,
    pose: &CameraPose,
    surface: &dyn TargetSurface,
    u_px: f64,
    v_px: f64,
) -> Result<SurfaceHit, LocateError> {
    let ray_cam =
        camera.pixel_to_ray_cam(u_px, v_px).map_err(georef::intersect::IntersectError::from)?;
    let dir = Unit::new_unchecked(pose.ecef_from_cam * ray_cam.into_inner());
    Ok(intersect_surface(&Ellipsoid::WGS84, &pose.position_ecef_m, &dir, surface)?)
}

/// Pixel (`u_px`, `v_px`) on `surface` ([`pixel_on_surface`]) with its covariance from the
/// pose covariance `pose_cov`, the pixel σ and the surface's height σ there. On a constant
/// height or the geoid the Jacobian holds the height of the hit fixed
/// (`georef::intersect::locate_with_covariance`: the geoid's slope, < 2·10⁻⁴, would change it
/// by less than that fraction); on terrain every Jacobian column is a new ray march with the
/// surface shifted by the height step ([`georef::surface::locate_on_surface_with_covariance`]),
/// so a height error on a slope moves the point along the ray, horizontally too.
pub fn pixel_with_covariance(
    camera: &CameraModel,
    pose: &CameraPose,
    pose_cov: &nalgebra::SMatrix<f64, 6, 6>,
    surface: &dyn TargetSurface,
    pixel_sigma_px: f64,
    u_px: f64,
    v_px: f64,
) -> Result<(SurfaceHit, georef::intersect::LocatedPoint), LocateError> {
    let ell = Ellipsoid::WGS84;
    if surface.kind() == SurfaceKind::Terrain {
        return Ok(georef::surface::locate_on_surface_with_covariance(
            &ell,
            camera,
            pose,
            pose_cov,
            u_px,
            v_px,
            pixel_sigma_px,
            surface,
        )?);
    }
    let hit = pixel_on_surface(camera, pose, surface, u_px, v_px)?;
    let p = locate_with_covariance(
        &ell,
        camera,
        pose,
        pose_cov,
        u_px,
        v_px,
        pixel_sigma_px,
        hit.surface.height_m,
        hit.surface.sigma_m,
    )?;
    Ok((hit, p))
}

/// Locates pixel (`u_px`, `v_px`) of the exposure `eo` on `surface` (a pixel σ of
/// `pixel_sigma_px`).
///
/// The ray meets the surface where [`intersect_surface`] settles (one intersection for a
/// constant height, two or three on the geoid, a march on terrain); the covariance is
/// [`pixel_with_covariance`]'s. The interior orientation is the EO's own when it carries one
/// (a zoom camera: [`ExposureEo::interior`]), else `camera`.
pub fn locate(
    camera: &CameraModel,
    surface: &dyn TargetSurface,
    pixel_sigma_px: f64,
    eo: &ExposureEo,
    u_px: f64,
    v_px: f64,
) -> Result<Target, LocateError> {
    let camera = &eo.camera_model(camera);
    if !camera.contains(u_px, v_px) {
        return Err(LocateError::OutsideImage {
            u_px,
            v_px,
            width_px: camera.width_px,
            height_px: camera.height_px,
        });
    }
    let ell = Ellipsoid::WGS84;
    let pose = eo.camera_pose();
    let cov = eo.covariance_matrix();
    let (hit, p) = pixel_with_covariance(camera, &pose, &cov, surface, pixel_sigma_px, u_px, v_px)?;
    let (lat, lon, h) = ecef_to_geodetic(&ell, &p.point_ecef_m);
    let c = p.covariance_ned_m2;
    Ok(Target {
        frame: eo.exposure.frame,
        u: u_px,
        v: v_px,
        lat: lat.to_degrees(),
        lon: lon.to_degrees(),
        alt_hae: h,
        ecef_m: [p.point_ecef_m.x, p.point_ecef_m.y, p.point_ecef_m.z],
        gps_ns: eo.exposure.mid_gps_ns.ns(),
        sigma_neu_m: [
            c[(0, 0)].max(0.0).sqrt(),
            c[(1, 1)].max(0.0).sqrt(),
            c[(2, 2)].max(0.0).sqrt(),
        ],
        // Down → up negates the cross terms with the vertical.
        cov_neu_m2: [c[(0, 0)], c[(0, 1)], -c[(0, 2)], c[(1, 1)], -c[(1, 2)], c[(2, 2)]],
        range_m: (p.point_ecef_m - pose.position_ecef_m).norm(),
        surface: surface.kind(),
        surface_sigma_m: hit.surface.sigma_m,
        degraded: eo.flags.degraded,
        reasons: eo.flags.reasons,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::SyncState;
    use crate::fusion::engine::{EoFlags, PosSample, SampleQuality};
    use crate::fusion::exposure::Exposure;
    use georef::camera::BrownConrady;
    use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

    const A_M: f64 = 6_378_137.0;

    /// A nadir camera 100 m above the ellipsoid at lat 0, lon 0: camera z (line of sight) =
    /// −X ECEF (down), x = +Y (east), y = −Z (south).
    fn eo(frame: u64) -> ExposureEo {
        let m = Matrix3::new(0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        let mut covariance = [[0.0; 6]; 6];
        for (i, row) in covariance.iter_mut().enumerate() {
            row[i] = 1e-4;
        }
        ExposureEo {
            exposure: Exposure {
                frame,
                mid_gps_ns: crate::clock::GpsNs(0),
                sigma_ns: 0.0,
                state: SyncState::Locked,
                exposure_ns: 0,
            },
            camera_ecef_m: [A_M + 100.0, 0.0, 0.0],
            ecef_from_cam_wxyz: [q.w, q.i, q.j, q.k],
            covariance,
            pos: PosSample {
                gps_ns: crate::clock::GpsNs(0),
                lat_rad: 0.0,
                lon_rad: 0.0,
                height_m: 100.0,
                vel_ned_mps: [0.0; 3],
                roll_rad: 0.0,
                pitch_rad: 0.0,
                azimuth_rad: 0.0,
                status_ok: true,
            },
            gimbal_rad: [0.0; 2],
            flags: EoFlags {
                pos: SampleQuality::Interpolated,
                azimuth: SampleQuality::Interpolated,
                elevation: SampleQuality::Interpolated,
                pos_status_ok: true,
                pos_sigma_fresh: true,
                time_state: SyncState::Locked,
                degraded: false,
                reasons: Reasons::NONE,
            },
            mark_check: None,
            interior: None,
        }
    }

    fn target_cfg() -> EllipsoidHeight {
        EllipsoidHeight { height_m: 10.0, sigma_m: 0.1 }
    }

    #[test]
    fn nadir_pixels_land_where_the_pinhole_geometry_says() {
        let cam =
            CameraModel::new(1000.0, 500.0, 400.0, 1000, 800, BrownConrady::default()).unwrap();
        // Principal point: straight down, 90 m to the 10 m surface.
        let t = locate(&cam, &target_cfg(), 0.5, &eo(7), 500.0, 400.0).unwrap();
        assert!(t.lat.abs() < 1e-9 && t.lon.abs() < 1e-9, "{t:?}");
        assert!((t.alt_hae - 10.0).abs() < 1e-4 && (t.range_m - 90.0).abs() < 1e-4, "{t:?}");
        // 100 px right = tan 0.1 → 9 m east (lon = 9 m / a); 50 px down → 4.5 m south.
        let t = locate(&cam, &target_cfg(), 0.5, &eo(7), 600.0, 450.0).unwrap();
        let east_m = t.lon.to_radians() * (A_M + 10.0);
        // Meridian radius of curvature at the equator: a(1 − e²), WGS 84 e² = 0.00669437999014.
        let north_m = t.lat.to_radians() * (A_M * (1.0 - 0.006_694_379_990_14) + 10.0);
        assert!((east_m - 9.0).abs() < 1e-3, "{east_m}");
        assert!((north_m + 4.5).abs() < 1e-3, "{north_m}");
        assert_eq!(t.frame, 7);
        // Vertical σ at nadir: the height σ.
        assert!((t.sigma_neu_m[2] - 0.1).abs() < 1e-3, "{:?}", t.sigma_neu_m);
    }

    #[test]
    fn an_eo_with_a_zoom_interior_is_located_with_it() {
        // The fixed camera says f = 1000 px; the EO's zoom interior says f = 2000 px with the
        // principal point moved 10 px right: 100 px right of that point is tan⁻¹(0.05), 4.5 m
        // east at 90 m, not the fixed camera's 9 m.
        let cam =
            CameraModel::new(1000.0, 500.0, 400.0, 1000, 800, BrownConrady::default()).unwrap();
        let zoomed =
            CameraModel::new(2000.0, 510.0, 400.0, 1000, 800, BrownConrady::default()).unwrap();
        let mut e = eo(7);
        e.interior = Some(crate::fusion::eo::InteriorUsed::new(
            8192.0,
            0.0,
            crate::fusion::eo::SampleQuality::Interpolated,
            &zoomed,
            Default::default(),
        ));
        let t = locate(&cam, &target_cfg(), 0.5, &e, 610.0, 400.0).unwrap();
        let east_m = t.lon.to_radians() * (A_M + 10.0);
        assert!((east_m - 4.5).abs() < 1e-3, "{east_m}");
        // Without it, the fixed camera.
        let t = locate(&cam, &target_cfg(), 0.5, &eo(7), 610.0, 400.0).unwrap();
        let east_m = t.lon.to_radians() * (A_M + 10.0);
        assert!((east_m - 9.9).abs() < 1e-3, "{east_m}");
    }

    #[test]
    fn sea_level_targets_land_on_geoid_plus_tide() {
        // A 3 × 3 grid of 1° around (0°, 0°): N = 20 + 10·row + column m (≈ 1e-4 slope).
        let mut g = Vec::new();
        for x in [-1.0f64, -1.0, 1.0, 1.0] {
            g.extend_from_slice(&x.to_be_bytes());
        }
        g.extend_from_slice(&3i32.to_be_bytes());
        g.extend_from_slice(&3i32.to_be_bytes());
        for row in 0..3 {
            for col in 0..3 {
                g.extend_from_slice(&(20.0f32 + 10.0 * row as f32 + col as f32).to_be_bytes());
            }
        }
        let grid = std::sync::Arc::new(georef::geoid::GeoidGrid::from_gtx_bytes(&g).unwrap());
        let cfg = TargetConfig {
            surface: SurfaceKind::SeaLevel,
            tide_m: 1.25,
            tide_sigma_m: 0.3,
            geoid_sigma_m: 0.4,
            ..TargetConfig::default()
        };
        let sea = cfg.sea_level(grid.clone());
        // Camera 100 m over the ellipsoid; the sea at (0, 0) is at 20 + 10 + 1 + 1.25 m.
        let cam =
            CameraModel::new(1000.0, 500.0, 400.0, 1000, 800, BrownConrady::default()).unwrap();
        for (u, v) in [(500.0, 400.0), (0.0, 0.0), (999.0, 799.0), (900.0, 100.0)] {
            let t = locate(&cam, &sea, 0.5, &eo(7), u, v).unwrap();
            let n = grid.undulation_m(t.lat.to_radians(), t.lon.to_radians()).unwrap();
            assert!((t.alt_hae - (n + 1.25)).abs() < 1e-3, "({u}, {v}): {} vs {}", t.alt_hae, n);
            assert_eq!(t.surface, SurfaceKind::SeaLevel);
            assert!((t.surface_sigma_m - 0.5).abs() < 1e-12);
        }
        // At nadir the vertical σ is the surface's (0.3² + 0.4² = 0.5²) plus the 1 cm position σ.
        let t = locate(&cam, &sea, 0.5, &eo(7), 500.0, 400.0).unwrap();
        assert!((t.sigma_neu_m[2] - 0.5f64.hypot(0.01)).abs() < 1e-3, "{:?}", t.sigma_neu_m);
        assert!((t.alt_hae - 32.25).abs() < 1e-3 && (t.range_m - 67.75).abs() < 1e-3, "{t:?}");
        // Off the grid (a nadir camera at 0° N 90° E): an error, not a guess.
        let mut far = eo(7);
        far.camera_ecef_m = [0.0, A_M + 100.0, 0.0];
        let q = UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::z_axis(),
            std::f64::consts::FRAC_PI_2,
        ) * UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            far.ecef_from_cam_wxyz[0],
            far.ecef_from_cam_wxyz[1],
            far.ecef_from_cam_wxyz[2],
            far.ecef_from_cam_wxyz[3],
        ));
        far.ecef_from_cam_wxyz = [q.w, q.i, q.j, q.k];
        // (The same camera over the ellipsoid does locate: only the grid is missing there.)
        assert!(locate(&cam, &target_cfg(), 0.5, &far, 500.0, 400.0).is_ok());
        assert!(matches!(
            locate(&cam, &sea, 0.5, &far, 500.0, 400.0),
            Err(LocateError::Surface(SurfaceError::Geoid(_)))
        ));
    }

    #[test]
    fn pixels_off_the_sensor_are_refused() {
        let cam =
            CameraModel::new(1000.0, 500.0, 400.0, 1000, 800, BrownConrady::default()).unwrap();
        // The sensor's outer edges (pixel centres 0 … 999, edges −0.5 … 999.5) still locate.
        for (u, v) in [(-0.5, -0.5), (999.5, 799.5), (0.0, 799.0)] {
            assert!(locate(&cam, &target_cfg(), 0.5, &eo(7), u, v).is_ok(), "({u}, {v})");
        }
        for (u, v) in
            [(-1e6, 400.0), (-0.51, 400.0), (999.51, 400.0), (500.0, 800.0), (f64::NAN, 0.0)]
        {
            let e = locate(&cam, &target_cfg(), 0.5, &eo(7), u, v).unwrap_err();
            assert!(matches!(e, LocateError::OutsideImage { .. }), "({u}, {v}): {e}");
        }
    }

    #[test]
    fn the_store_and_the_replay_prefix_agree() {
        let eos: Vec<ExposureEo> = [1, 2, 3, 2, 4, 5].iter().map(|&f| eo(f)).collect();
        let mut store = EoStore::new(3);
        for (i, e) in eos.iter().enumerate() {
            store.push(*e);
            let seq = store.received();
            assert_eq!(seq, i as u64 + 1);
            for frame in 0..7 {
                let a = store.find(frame).map(|e| e.exposure.frame);
                let b = find_in_prefix(&eos, seq, 3, frame).map(|e| e.exposure.frame);
                assert_eq!(a, b, "frame {frame} after {seq}");
            }
        }
        // Frame 1 fell out of the 3 kept; 2 is still there (its second EO).
        assert!(store.find(1).is_none() && store.find(3).is_none() && store.find(2).is_some());
        assert!(find_in_prefix(&eos, 4, 3, 2).is_some() && find_in_prefix(&eos, 4, 3, 1).is_none());
    }
}

//! Target surfaces: what a pixel ray is intersected with, behind one trait.
//!
//! A [`TargetSurface`] gives, at a geodetic latitude/longitude, the surface's ellipsoidal
//! (WGS 84) height and its 1σ. Two surfaces:
//!
//! * [`EllipsoidHeight`] — a constant ellipsoidal height (surveyed ground, or a sea level typed
//!   in by the user), with its σ;
//! * [`SeaLevel`] — the geoid undulation `N` of a [`GeoidGrid`] plus a configured tide/offset:
//!   `h = N(φ, λ) + tide_m`, σ = √(σ_tide² + σ_geoid²). σ_geoid is the grid's stated accuracy,
//!   given by the caller; [`EGM96_SIGMA_M`] is the figure for EGM96.
//!
//! [`intersect_surface`] intersects a ray with a surface whose height depends on where the ray
//! lands by fixed-point iteration on the height (see there).

use std::sync::Arc;

use nalgebra::{Unit, Vector3};
use serde::{Deserialize, Serialize};

use crate::ecef::ecef_to_geodetic;
use crate::ellipsoid::Ellipsoid;
use crate::geoid::{GeoidError, GeoidGrid};
use crate::intersect::{IntersectError, intersect_height};

/// 1σ of the EGM96 geoid undulation, m: the upper end of the "0.5–1 m on a global scale" that
/// ESA states for EGM96 (ESA multimedia, "Earth Gravity Model EGM96", 2001; the NASA/NGA EGM96
/// report, Lemoine et al. 1998, NASA/TP-1998-206861, gives global commission errors of that
/// order). The 15′ grid's bilinear interpolation error is far smaller over the oceans.
pub const EGM96_SIGMA_M: f64 = 1.0;

/// Which surface, as configured (`[target] surface`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SurfaceKind {
    /// A constant ellipsoidal height ([`EllipsoidHeight`]).
    #[default]
    Ellipsoid,
    /// Geoid plus tide ([`SeaLevel`]).
    SeaLevel,
    /// A DEM ([`crate::dem::Terrain`]).
    Terrain,
}

impl SurfaceKind {
    /// The configuration spelling (`"ellipsoid"`, `"sea-level"`, `"terrain"`).
    pub fn name(self) -> &'static str {
        match self {
            SurfaceKind::Ellipsoid => "ellipsoid",
            SurfaceKind::SeaLevel => "sea-level",
            SurfaceKind::Terrain => "terrain",
        }
    }
}

/// A surface's height at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHeight {
    /// Ellipsoidal (WGS 84) height, m.
    pub height_m: f64,
    /// Its 1σ, m.
    pub sigma_m: f64,
}

/// Why a surface gave no height, or a ray no point on it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SurfaceError {
    /// The geoid grid has no value there.
    #[error(transparent)]
    Geoid(#[from] GeoidError),
    /// The ray does not reach the surface's height.
    #[error(transparent)]
    Intersect(#[from] IntersectError),
    /// The DEM has no height where it is needed (a void, or the ray leaves the DEM first).
    #[error("terrain: {0}")]
    Terrain(String),
    /// The height iteration did not settle (a surface too steep for the ray's incidence).
    #[error("surface intersection did not converge in {steps} steps (last change {change_m} m)")]
    NotConverged {
        /// Steps made.
        steps: usize,
        /// Height change of the last step, m.
        change_m: f64,
    },
}

/// A surface pixel rays are intersected with.
pub trait TargetSurface: std::fmt::Debug + Send + Sync {
    /// Which surface this is.
    fn kind(&self) -> SurfaceKind;
    /// The surface's ellipsoidal height and σ at geodetic latitude/longitude (rad).
    fn height_at(&self, lat_rad: f64, lon_rad: f64) -> Result<SurfaceHeight, SurfaceError>;
    /// Where the ray `origin + t·dir` (`t > 0`, `dir` unit, ECEF) first meets the surface
    /// raised by `offset_m` (0 for the surface itself; the covariance propagation
    /// [`locate_on_surface_with_covariance`] shifts it by its height step). The default is the
    /// fixed-point iteration [`intersect_fixed_point`], right for surfaces that are nearly
    /// flat at the ray's scale (a constant height, the geoid); a DEM marches along the ray.
    fn intersect(
        &self,
        ell: &Ellipsoid,
        origin: &Vector3<f64>,
        dir: &Unit<Vector3<f64>>,
        offset_m: f64,
    ) -> Result<SurfaceHit, SurfaceError> {
        intersect_fixed_point(ell, origin, dir, self, offset_m)
    }
}

/// A constant ellipsoidal height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidHeight {
    /// Ellipsoidal height, m.
    pub height_m: f64,
    /// Its 1σ, m.
    pub sigma_m: f64,
}

impl TargetSurface for EllipsoidHeight {
    fn kind(&self) -> SurfaceKind {
        SurfaceKind::Ellipsoid
    }
    fn height_at(&self, _lat_rad: f64, _lon_rad: f64) -> Result<SurfaceHeight, SurfaceError> {
        Ok(SurfaceHeight { height_m: self.height_m, sigma_m: self.sigma_m })
    }
}

/// Sea level: the geoid of a grid plus a tide/offset.
#[derive(Debug, Clone, PartialEq)]
pub struct SeaLevel {
    /// The geoid grid (shared: EGM96 15′ is 4 MB).
    pub grid: Arc<GeoidGrid>,
    /// 1σ of the grid's undulation, m (e.g. [`EGM96_SIGMA_M`]).
    pub geoid_sigma_m: f64,
    /// Sea surface above the geoid (tide, dynamic topography, offset), m.
    pub tide_m: f64,
    /// Its 1σ, m.
    pub tide_sigma_m: f64,
}

impl TargetSurface for SeaLevel {
    fn kind(&self) -> SurfaceKind {
        SurfaceKind::SeaLevel
    }
    fn height_at(&self, lat_rad: f64, lon_rad: f64) -> Result<SurfaceHeight, SurfaceError> {
        let n = self.grid.undulation_m(lat_rad, lon_rad)?;
        Ok(SurfaceHeight {
            height_m: n + self.tide_m,
            sigma_m: self.geoid_sigma_m.hypot(self.tide_sigma_m),
        })
    }
}

/// Where a ray meets a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// The point (ECEF, m).
    pub point_ecef_m: Vector3<f64>,
    /// The surface's height and σ there.
    pub surface: SurfaceHeight,
    /// Intersections computed (1 for a constant height).
    pub steps: usize,
}

/// The height iteration of [`intersect_surface`] stops once a step changes the height by no
/// more than this, m.
pub const SURFACE_TOLERANCE_M: f64 = 1e-4;

/// Most intersections [`intersect_surface`] computes.
pub const MAX_SURFACE_STEPS: usize = 12;

/// Intersects the ray `origin + t·dir` (`t > 0`, `dir` unit, ECEF) with `surface`.
///
/// Fixed point on the height: start from the surface's height below the ray origin (or 0 where
/// the surface has none there, e.g. a regional grid that ends before the camera), intersect
/// the ray with that constant height ([`intersect_height`]), take the surface's height where it
/// landed, and repeat until a step changes the height by ≤ [`SURFACE_TOLERANCE_M`]. The
/// returned point lies on the constant-height surface of the last height, which is within the
/// tolerance of the surface's height there. Each step multiplies the height error by about
/// `|∇h|·cot ε` (surface slope times the cotangent of the ray's depression ε): for the geoid
/// (slopes of 10⁻⁴ to a few 10⁻⁴ over trenches) that is ~10⁻² at 3° depression, so two to four
/// intersections (the last confirms; georef's `geoid_pyproj` test counts them on EGM96); a
/// nadir ray or a constant height takes one. A surface so steep that the factor reaches 1 does not converge:
/// [`SurfaceError::NotConverged`] after [`MAX_SURFACE_STEPS`].
///
/// This is the trait's default [`TargetSurface::intersect`]; [`intersect_surface`] calls the
/// surface's own method (a DEM ray-marches instead).
pub fn intersect_surface(
    ell: &Ellipsoid,
    origin: &Vector3<f64>,
    dir: &Unit<Vector3<f64>>,
    surface: &dyn TargetSurface,
) -> Result<SurfaceHit, SurfaceError> {
    surface.intersect(ell, origin, dir, 0.0)
}

/// The fixed-point iteration of [`intersect_surface`] on `surface` raised by `offset_m`.
pub fn intersect_fixed_point<S: TargetSurface + ?Sized>(
    ell: &Ellipsoid,
    origin: &Vector3<f64>,
    dir: &Unit<Vector3<f64>>,
    surface: &S,
    offset_m: f64,
) -> Result<SurfaceHit, SurfaceError> {
    let raised = |lat: f64, lon: f64| {
        surface.height_at(lat, lon).map(|s| SurfaceHeight { height_m: s.height_m + offset_m, ..s })
    };
    let (lat0, lon0, _) = ecef_to_geodetic(ell, origin);
    // Below the ray origin, or (a regional grid that does not reach under the camera) the
    // ellipsoid, for a first guess: the first step's evaluation at the hit decides.
    let mut s = raised(lat0, lon0).unwrap_or(SurfaceHeight { height_m: offset_m, sigma_m: 0.0 });
    let mut change_m = f64::INFINITY;
    for steps in 1..=MAX_SURFACE_STEPS {
        let p = intersect_height(ell, origin, dir, s.height_m)?;
        let (lat, lon, _) = ecef_to_geodetic(ell, &p);
        let next = raised(lat, lon)?;
        change_m = next.height_m - s.height_m;
        if change_m.abs() <= SURFACE_TOLERANCE_M {
            return Ok(SurfaceHit { point_ecef_m: p, surface: next, steps });
        }
        s = next;
    }
    Err(SurfaceError::NotConverged { steps: MAX_SURFACE_STEPS, change_m })
}

/// Pixel (`u_px`, `v_px`) located on `surface` with its covariance: like
/// `intersect::locate_with_covariance`, but every evaluation of the Jacobian is the surface's
/// own intersection ([`TargetSurface::intersect`]), the height error being a vertical shift of
/// the whole surface by its σ. On a slope that shift moves the point along the ray, so the
/// height σ enters the horizontal covariance through the local surface normal: for a plane of
/// gradient ∇h and a ray of unit direction d, δx = d·δh/(d_up − ∇h·d_horizontal), not just δh
/// up. The pose covariance (6×6, NED position then attitude, of the camera at the ray origin)
/// and the pixel σ are propagated the same way (`intersect::propagate_covariance`, the one
/// owner of that propagation). Returns the hit and the located point with its NED covariance.
#[allow(clippy::too_many_arguments)]
pub fn locate_on_surface_with_covariance(
    ell: &Ellipsoid,
    camera: &crate::camera::CameraModel,
    pose: &crate::chain::CameraPose,
    pose_covariance: &nalgebra::SMatrix<f64, 6, 6>,
    u_px: f64,
    v_px: f64,
    pixel_sigma_px: f64,
    surface: &dyn TargetSurface,
) -> Result<(SurfaceHit, crate::intersect::LocatedPoint), SurfaceError> {
    let ray = |p: &crate::chain::CameraPose, u: f64, v: f64| -> Result<_, SurfaceError> {
        let r = camera.pixel_to_ray_cam(u, v).map_err(IntersectError::from)?;
        Ok(Unit::new_unchecked(p.ecef_from_cam * r.into_inner()))
    };
    let hit = surface.intersect(ell, &pose.position_ecef_m, &ray(pose, u_px, v_px)?, 0.0)?;
    let located = crate::intersect::propagate_covariance(
        ell,
        camera,
        pose,
        pose_covariance,
        (u_px, v_px, pixel_sigma_px),
        hit.point_ecef_m,
        hit.surface.sigma_m,
        |p, u, v, dh| -> Result<_, SurfaceError> {
            Ok(surface.intersect(ell, &p.position_ecef_m, &ray(p, u, v)?, dh)?.point_ecef_m)
        },
    )?;
    Ok((hit, located))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ecef::geodetic_to_ecef;
    use crate::local::rotation_ecef_to_enu;

    /// A plane tilted northward: h = h0 + slope·(R·(φ − φ0)).
    #[derive(Debug)]
    struct Tilted {
        h0_m: f64,
        slope: f64,
        lat0_rad: f64,
    }

    impl TargetSurface for Tilted {
        fn kind(&self) -> SurfaceKind {
            SurfaceKind::SeaLevel
        }
        fn height_at(&self, lat_rad: f64, _lon_rad: f64) -> Result<SurfaceHeight, SurfaceError> {
            let h = self.h0_m + self.slope * 6_371_000.0 * (lat_rad - self.lat0_rad);
            Ok(SurfaceHeight { height_m: h, sigma_m: 0.5 })
        }
    }

    /// A ray from 1000 m over (45°, 10°) looking north, `depression_deg` below the horizon.
    fn ray(depression_deg: f64) -> (Vector3<f64>, Unit<Vector3<f64>>) {
        let ell = Ellipsoid::WGS84;
        let (lat, lon) = (45f64.to_radians(), 10f64.to_radians());
        let o = geodetic_to_ecef(&ell, lat, lon, 1000.0);
        let e = depression_deg.to_radians();
        let enu = Vector3::new(0.0, e.cos(), -e.sin());
        (o, Unit::new_normalize(rotation_ecef_to_enu(lat, lon).transpose() * enu))
    }

    #[test]
    fn constant_height_takes_one_step() {
        let ell = Ellipsoid::WGS84;
        let (o, d) = ray(30.0);
        let s = EllipsoidHeight { height_m: 12.5, sigma_m: 0.3 };
        let hit = intersect_surface(&ell, &o, &d, &s).unwrap();
        assert_eq!(hit.steps, 1);
        assert_eq!(hit.surface, SurfaceHeight { height_m: 12.5, sigma_m: 0.3 });
        assert_eq!(hit.point_ecef_m, intersect_height(&ell, &o, &d, 12.5).unwrap());
    }

    #[test]
    fn a_sloping_surface_converges_onto_itself_at_the_predicted_rate() {
        let ell = Ellipsoid::WGS84;
        let lat0 = 45f64.to_radians();
        for (slope, dep_deg) in [(1e-4, 5.0), (2e-4, 3.0), (1e-2, 30.0), (0.1, 30.0)] {
            let s = Tilted { h0_m: 20.0, slope, lat0_rad: lat0 };
            let (o, d) = ray(dep_deg);
            let hit = intersect_surface(&ell, &o, &d, &s).unwrap();
            let (lat, lon, h) = ecef_to_geodetic(&ell, &hit.point_ecef_m);
            let on = s.height_at(lat, lon).unwrap().height_m;
            // On the surface to the tolerance (the point is on its height to 0.01 mm).
            assert!((h - on).abs() <= SURFACE_TOLERANCE_M + 2e-5, "{slope} {dep_deg}: {h} vs {on}");
            // Linear convergence with factor k = slope·cot ε from an initial error of
            // slope × (ground distance to the hit): steps ≈ log(err0/tol)/log(1/k) (+1 for
            // the step that confirms).
            let k = slope / dep_deg.to_radians().tan();
            let dist = (lat - lat0) * 6_371_000.0;
            let err0 = slope * dist;
            let predicted =
                ((err0 / SURFACE_TOLERANCE_M).ln() / (1.0 / k).ln()).ceil().max(0.0) as usize + 1;
            eprintln!(
                "slope {slope} depression {dep_deg}°: k {k:.2e}, {} steps (predicted {predicted})",
                hit.steps
            );
            assert!(
                hit.steps <= predicted + 1 && hit.steps >= predicted.saturating_sub(1),
                "{}",
                hit.steps
            );
        }
    }

    #[test]
    fn a_surface_too_steep_for_the_ray_is_an_error_not_a_loop() {
        let ell = Ellipsoid::WGS84;
        // Slope 1 at 20° depression: k = cot 20° ≈ 2.7 > 1 — the iteration diverges (or the
        // ray misses a height far above it).
        let s = Tilted { h0_m: 0.0, slope: 1.0, lat0_rad: 45f64.to_radians() };
        let (o, d) = ray(20.0);
        let e = intersect_surface(&ell, &o, &d, &s).unwrap_err();
        assert!(matches!(e, SurfaceError::NotConverged { .. } | SurfaceError::Intersect(_)), "{e}");
    }

    #[test]
    fn a_regional_grid_that_ends_before_the_camera_still_gives_the_hit() {
        // 3 × 3 nodes of 0.01° from (45.01° N, 9.99° E), N = 40 m + 1 m per node northward;
        // the camera at 45° N is south of it, the ray lands ~1.7 km north (45.015° N).
        let mut g = Vec::new();
        for x in [45.01f64, 9.99, 0.01, 0.01] {
            g.extend_from_slice(&x.to_be_bytes());
        }
        g.extend_from_slice(&3i32.to_be_bytes());
        g.extend_from_slice(&3i32.to_be_bytes());
        for row in 0..3 {
            for _ in 0..3 {
                g.extend_from_slice(&(40.0f32 + row as f32).to_be_bytes());
            }
        }
        let grid = Arc::new(GeoidGrid::from_gtx_bytes(&g).unwrap());
        let ell = Ellipsoid::WGS84;
        let s = SeaLevel { grid: grid.clone(), geoid_sigma_m: 1.0, tide_m: 0.0, tide_sigma_m: 0.0 };
        let (o, d) = ray(30.0);
        assert!(s.height_at(45f64.to_radians(), 10f64.to_radians()).is_err());
        let hit = intersect_surface(&ell, &o, &d, &s).unwrap();
        let (lat, lon, h) = ecef_to_geodetic(&ell, &hit.point_ecef_m);
        let n = grid.undulation_m(lat, lon).unwrap();
        assert!(
            (h - n).abs() < 2e-4 && (40.0..42.0).contains(&n),
            "{h} {n} at {}",
            lat.to_degrees()
        );
        // A ray that lands outside the grid altogether: the grid's error.
        let (o, d) = ray(80.0);
        assert!(matches!(intersect_surface(&ell, &o, &d, &s), Err(SurfaceError::Geoid(_))));
    }

    #[test]
    fn sea_level_sigma_combines_geoid_and_tide() {
        let mut g = Vec::new();
        for x in [-90.0f64, -180.0, 180.0, 180.0] {
            g.extend_from_slice(&x.to_be_bytes());
        }
        g.extend_from_slice(&2i32.to_be_bytes());
        g.extend_from_slice(&2i32.to_be_bytes());
        for v in [30.0f32, 30.0, 30.0, 30.0] {
            g.extend_from_slice(&v.to_be_bytes());
        }
        let grid = Arc::new(GeoidGrid::from_gtx_bytes(&g).unwrap());
        let s = SeaLevel { grid, geoid_sigma_m: 0.6, tide_m: 1.5, tide_sigma_m: 0.8 };
        let h = s.height_at(0.3, 1.0).unwrap();
        assert!((h.height_m - 31.5).abs() < 1e-9 && (h.sigma_m - 1.0).abs() < 1e-12, "{h:?}");
        assert_eq!(s.kind().name(), "sea-level");
    }
}

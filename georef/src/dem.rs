//! Terrain from a GeoTIFF DEM (SRTM, Copernicus GLO-30/90 tiles, or any geographic GeoTIFF of
//! heights): the [`Terrain`] [`TargetSurface`].
//!
//! # Reading
//!
//! The DEM is read by the same GeoTIFF reader as PROJ's geoid grids
//! ([`GeoidGrid::from_geotiff_bytes`]: the `tiff` crate, `ModelTransformationTag` or
//! `ModelPixelScaleTag` + `ModelTiepointTag`, PixelIsArea/PixelIsPoint, `GDAL_NODATA`, geographic
//! coordinates only) and interpolated bilinearly between its nodes the same way; a DEM is just
//! a grid of heights instead of undulations. Heights are either orthometric (SRTM: EGM96;
//! Copernicus: EGM2008) — then the ellipsoidal height is `H + N` with `N` from a geoid grid —
//! or already ellipsoidal ([`DemVertical`]).
//!
//! # σ
//!
//! `dem_sigma_m` is a 1σ. DEM specifications state a 90 % linear error: Copernicus GLO-30's
//! "absolute vertical accuracy < 4 m LE90" is σ = 4 m / 1.6449 = 2.43 m ([`LE90_TO_SIGMA`]);
//! SRTM's 16 m LE90 is 9.7 m. Orthometric DEMs add the geoid's σ: σ_h = √(σ_dem² + σ_geoid²).
//! The horizontal effect of a height error on a slope comes from the intersection, not from
//! σ_h: [`crate::surface::locate_on_surface_with_covariance`] shifts the whole surface by the
//! height step and intersects again, so the point slides along the ray over the local surface
//! normal.
//!
//! # Intersection: ray marching plus refinement
//!
//! A DEM is far too steep for the fixed-point iteration of the smooth surfaces (a 30 % slope at
//! 20° depression multiplies the error by 0.8 per step; a cliff diverges). [`Terrain`]
//! marches along the ray instead: from where the ray comes down to the DEM's highest
//! ellipsoidal height (or the camera, when it is lower) to where it goes below the lowest, in
//! steps of at most half the DEM's smallest cell (along the ray, so also horizontally), the
//! ray's height above the terrain `f(t) = h_ray(t) − h_DEM(φ(t), λ(t))` is evaluated; the first
//! step at which `f` turns ≤ 0 brackets the first intersection, refined by bisection to
//! [`REFINE_TOLERANCE_M`] along the ray. First intersection only: a ridge in front hides the
//! valley behind. Points of the ray outside the DEM's extent have no terrain and are passed
//! over; a void (nodata) on the way is an error (it could hide the hit), as is a ray that never
//! gets below the terrain inside the DEM.

use std::sync::Arc;

use nalgebra::{Unit, Vector3};

use crate::ecef::ecef_to_geodetic;
use crate::ellipsoid::Ellipsoid;
use crate::geoid::{GeoidError, GeoidGrid};
use crate::intersect::intersect_height;
use crate::surface::{SurfaceError, SurfaceHeight, SurfaceHit, SurfaceKind, TargetSurface};

/// σ per LE90: the two-sided 90 % point of a normal distribution is 1.6449 σ.
pub const LE90_TO_SIGMA: f64 = 1.0 / 1.644_853_626_951_472_2;

/// The bisection stops once the bracket is this short along the ray, m.
pub const REFINE_TOLERANCE_M: f64 = 1e-6;

/// Most march steps of one ray (a 200 km ray over a 1″ DEM at 15 m steps is 13 000).
pub const MAX_MARCH_STEPS: usize = 200_000;

/// What the DEM's heights are above.
#[derive(Debug, Clone, PartialEq)]
pub enum DemVertical {
    /// Ellipsoidal (WGS 84) heights.
    Ellipsoid,
    /// Orthometric heights above the geoid of this grid (e.g. EGM96 for SRTM), with the
    /// grid's 1σ, m.
    Geoid {
        /// The geoid grid.
        grid: Arc<GeoidGrid>,
        /// 1σ of its undulation, m.
        sigma_m: f64,
    },
}

/// A DEM as a target surface (see the module documentation).
#[derive(Debug, Clone)]
pub struct Terrain {
    dem: Arc<GeoidGrid>,
    vertical: DemVertical,
    dem_sigma_m: f64,
    step_m: f64,
    min_h_m: f64,
    max_h_m: f64,
}

impl Terrain {
    /// The terrain of `dem` (heights, m, above `vertical`), each height with 1σ `dem_sigma_m`.
    /// Fails when the DEM has no valid node, or when the geoid grid does not cover the DEM.
    pub fn new(
        dem: Arc<GeoidGrid>,
        vertical: DemVertical,
        dem_sigma_m: f64,
    ) -> Result<Self, SurfaceError> {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in 0..dem.rows() {
            for c in 0..dem.columns() {
                if let Some(v) = dem.node_m(c, r)
                    && dem.is_valid(v)
                {
                    lo = lo.min(f64::from(v));
                    hi = hi.max(f64::from(v));
                }
            }
        }
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(SurfaceError::Terrain("the DEM has no valid height".into()));
        }
        let ([s, w], [dlat, dlon]) = dem.origin_and_steps_deg();
        let (n, e) = (s + dlat * (dem.rows() - 1) as f64, w + dlon * (dem.columns() - 1) as f64);
        if let DemVertical::Geoid { grid, .. } = &vertical {
            // The undulation's range over the DEM, from a 17 × 17 sample (N varies by metres
            // over a 1° tile), with 5 m to spare.
            let (mut nlo, mut nhi) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in 0..=16 {
                for j in 0..=16 {
                    let lat = s + (n - s) * f64::from(i) / 16.0;
                    let lon = w + (e - w) * f64::from(j) / 16.0;
                    let u = grid.undulation_m(lat.to_radians(), lon.to_radians()).map_err(|e| {
                        SurfaceError::Terrain(format!("the geoid grid does not cover the DEM: {e}"))
                    })?;
                    nlo = nlo.min(u);
                    nhi = nhi.max(u);
                }
            }
            lo += nlo - 5.0;
            hi += nhi + 5.0;
        }
        // Half the smallest cell: the meridian radius of curvature is ≥ 6 335 439 m, a
        // parallel's radius ≥ a·cos φ at the DEM's most poleward row.
        let max_abs_lat = s.abs().max(n.abs()).min(89.9).to_radians();
        let cell_m = (dlat.to_radians() * 6_335_439.0)
            .min(dlon.to_radians() * 6_378_137.0 * max_abs_lat.cos());
        Ok(Self { dem, vertical, dem_sigma_m, step_m: 0.5 * cell_m, min_h_m: lo, max_h_m: hi })
    }

    /// The march step along the ray, m (half the DEM's smallest cell).
    pub fn step_m(&self) -> f64 {
        self.step_m
    }

    /// The lowest and highest ellipsoidal height the surface can have, m.
    pub fn height_range_m(&self) -> (f64, f64) {
        (self.min_h_m, self.max_h_m)
    }

    /// The DEM grid.
    pub fn dem(&self) -> &GeoidGrid {
        &self.dem
    }

    /// The ray's height above the raised terrain at `t`, or `None` outside the DEM.
    fn above(
        &self,
        ell: &Ellipsoid,
        origin: &Vector3<f64>,
        dir: &Unit<Vector3<f64>>,
        offset_m: f64,
        t: f64,
    ) -> Result<Option<f64>, SurfaceError> {
        let p = origin + dir.as_ref() * t;
        let (lat, lon, h) = ecef_to_geodetic(ell, &p);
        match self.height_at(lat, lon) {
            Ok(s) => Ok(Some(h - (s.height_m + offset_m))),
            Err(SurfaceError::Geoid(GeoidError::OutsideGrid { .. })) => Ok(None),
            Err(e) => Err(e),
        }
    }
}

impl TargetSurface for Terrain {
    fn kind(&self) -> SurfaceKind {
        SurfaceKind::Terrain
    }

    fn height_at(&self, lat_rad: f64, lon_rad: f64) -> Result<SurfaceHeight, SurfaceError> {
        let h = self.dem.undulation_m(lat_rad, lon_rad).map_err(|e| match e {
            GeoidError::NoData { .. } => SurfaceError::Terrain(format!("a void in the DEM: {e}")),
            e => SurfaceError::Geoid(e),
        })?;
        Ok(match &self.vertical {
            DemVertical::Ellipsoid => SurfaceHeight { height_m: h, sigma_m: self.dem_sigma_m },
            DemVertical::Geoid { grid, sigma_m } => {
                let n = grid.undulation_m(lat_rad, lon_rad).map_err(|e| {
                    SurfaceError::Terrain(format!("no geoid undulation under the DEM: {e}"))
                })?;
                SurfaceHeight { height_m: h + n, sigma_m: self.dem_sigma_m.hypot(*sigma_m) }
            }
        })
    }

    fn intersect(
        &self,
        ell: &Ellipsoid,
        origin: &Vector3<f64>,
        dir: &Unit<Vector3<f64>>,
        offset_m: f64,
    ) -> Result<SurfaceHit, SurfaceError> {
        let (top, bottom) = (self.max_h_m + offset_m, self.min_h_m + offset_m);
        let (_, _, h0) = ecef_to_geodetic(ell, origin);
        // Where the ray comes down to the highest terrain (or the camera, below it) …
        let t0 =
            if h0 > top { (intersect_height(ell, origin, dir, top)? - origin).norm() } else { 0.0 };
        // … to where it goes below the lowest (a ray that never does ends its march at 200 km).
        let t_end = match intersect_height(ell, origin, dir, bottom) {
            Ok(p) => (p - origin).norm(),
            Err(_) => 200_000.0,
        };
        let mut evals = 0usize;
        let mut f = |t: f64| {
            evals += 1;
            self.above(ell, origin, dir, offset_m, t)
        };
        let mut prev = (t0, f(t0)?);
        if let (0.0, Some(a)) = prev
            && a < 0.0
        {
            return Err(SurfaceError::Terrain(format!(
                "the camera is {:.1} m below the terrain",
                -a
            )));
        }
        let mut k = 0usize;
        loop {
            k += 1;
            if k > MAX_MARCH_STEPS {
                return Err(SurfaceError::Terrain("the ray march took too many steps".into()));
            }
            let t = (t0 + self.step_m * k as f64).min(t_end + self.step_m);
            let cur = f(t)?;
            match (prev.1, cur) {
                (Some(_), Some(b)) if b <= 0.0 => {
                    // Bracketed: f(prev) > 0 ≥ f(t). Bisection.
                    let (mut lo, mut hi) = (prev.0, t);
                    while hi - lo > REFINE_TOLERANCE_M {
                        let mid = 0.5 * (lo + hi);
                        match f(mid)? {
                            Some(m) if m > 0.0 => lo = mid,
                            Some(_) => hi = mid,
                            None => {
                                return Err(SurfaceError::Terrain(
                                    "the ray crosses the DEM's edge at the hit".into(),
                                ));
                            }
                        }
                    }
                    let t_hit = 0.5 * (lo + hi);
                    let p = origin + dir.as_ref() * t_hit;
                    let (lat, lon, _) = ecef_to_geodetic(ell, &p);
                    let s = self.height_at(lat, lon)?;
                    return Ok(SurfaceHit {
                        point_ecef_m: p,
                        surface: SurfaceHeight { height_m: s.height_m + offset_m, ..s },
                        steps: evals,
                    });
                }
                (None, Some(b)) if b <= 0.0 => {
                    return Err(SurfaceError::Terrain(
                        "the ray enters the DEM below the terrain (at its edge)".into(),
                    ));
                }
                _ => {}
            }
            if t > t_end {
                return Err(SurfaceError::Terrain(
                    "the ray does not meet the terrain inside the DEM".into(),
                ));
            }
            prev = (t, cur);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ecef::geodetic_to_ecef;
    use crate::local::rotation_ecef_to_enu;

    /// A GTX "DEM" (the grid reader is the same): `n × n` nodes 0.001° apart from (45°, 10°),
    /// heights `h(column, row)` (row 0 south).
    fn dem(n: i32, h: impl Fn(i32, i32) -> f32) -> Arc<GeoidGrid> {
        let mut g = Vec::new();
        for x in [45.0f64, 10.0, 0.001, 0.001] {
            g.extend_from_slice(&x.to_be_bytes());
        }
        g.extend_from_slice(&n.to_be_bytes());
        g.extend_from_slice(&n.to_be_bytes());
        for r in 0..n {
            for c in 0..n {
                g.extend_from_slice(&h(c, r).to_be_bytes());
            }
        }
        Arc::new(GeoidGrid::from_gtx_bytes(&g).unwrap())
    }

    fn ray(lat: f64, lon: f64, h: f64, az: f64, dep: f64) -> (Vector3<f64>, Unit<Vector3<f64>>) {
        let (la, lo) = (lat.to_radians(), lon.to_radians());
        let o = geodetic_to_ecef(&Ellipsoid::WGS84, la, lo, h);
        let (a, e) = (az.to_radians(), dep.to_radians());
        let enu = Vector3::new(a.sin() * e.cos(), a.cos() * e.cos(), -e.sin());
        (o, Unit::new_normalize(rotation_ecef_to_enu(la, lo).transpose() * enu))
    }

    #[test]
    fn flat_terrain_is_the_constant_height_and_steps_are_half_a_cell() {
        let t = Terrain::new(dem(21, |_, _| 120.0), DemVertical::Ellipsoid, 2.0).unwrap();
        let ell = Ellipsoid::WGS84;
        let (o, d) = ray(45.01, 10.01, 1120.0, 30.0, 45.0);
        let hit = t.intersect(&ell, &o, &d, 0.0).unwrap();
        let flat = intersect_height(&ell, &o, &d, 120.0).unwrap();
        assert!((hit.point_ecef_m - flat).norm() < 1e-5, "{}", (hit.point_ecef_m - flat).norm());
        assert_eq!(hit.surface, SurfaceHeight { height_m: 120.0, sigma_m: 2.0 });
        // Raised by 3 m: the constant height 123 m.
        let up = t.intersect(&ell, &o, &d, 3.0).unwrap();
        let flat = intersect_height(&ell, &o, &d, 123.0).unwrap();
        assert!((up.point_ecef_m - flat).norm() < 1e-5 && up.surface.height_m == 123.0);
        // 0.001° of longitude at 45.02° N is 78.8 m: half is 39.4 m.
        assert!((t.step_m() - 39.4).abs() < 0.1, "{}", t.step_m());
        assert_eq!(t.height_range_m(), (120.0, 120.0));
    }

    #[test]
    fn no_hit_is_an_error_not_a_guess() {
        let ell = Ellipsoid::WGS84;
        // A void (GTX nodata −88.8888) in the middle of the DEM.
        let t = Terrain::new(
            dem(
                21,
                |c, r| if (8..12).contains(&c) && (8..12).contains(&r) { -88.8888 } else { 50.0 },
            ),
            DemVertical::Ellipsoid,
            1.0,
        )
        .unwrap();
        let (o, d) = ray(45.01, 10.01, 500.0, 0.0, 90.0);
        let e = t.intersect(&ell, &o, &d, 0.0).unwrap_err();
        assert!(e.to_string().contains("a void in the DEM"), "{e}");
        // The camera under the terrain.
        let (o, d) = ray(45.005, 10.005, 20.0, 0.0, 45.0);
        let e = t.intersect(&ell, &o, &d, 0.0).unwrap_err();
        assert!(e.to_string().contains("below the terrain"), "{e}");
        // Above the horizon, and leaving the DEM before coming down.
        let (o, d) = ray(45.005, 10.005, 500.0, 0.0, -5.0);
        assert!(t.intersect(&ell, &o, &d, 0.0).is_err());
        let (o, d) = ray(45.005, 10.005, 5000.0, 180.0, 10.0);
        let e = t.intersect(&ell, &o, &d, 0.0).unwrap_err();
        assert!(e.to_string().contains("inside the DEM"), "{e}");
        // A DEM of voids only, and an orthometric DEM the geoid grid does not cover.
        assert!(Terrain::new(dem(3, |_, _| -88.8888), DemVertical::Ellipsoid, 1.0).is_err());
        let far = {
            let mut g = Vec::new();
            for x in [-10.0f64, -10.0, 1.0, 1.0] {
                g.extend_from_slice(&x.to_be_bytes());
            }
            g.extend_from_slice(&3i32.to_be_bytes());
            g.extend_from_slice(&3i32.to_be_bytes());
            for _ in 0..9 {
                g.extend_from_slice(&10.0f32.to_be_bytes());
            }
            Arc::new(GeoidGrid::from_gtx_bytes(&g).unwrap())
        };
        let e =
            Terrain::new(dem(3, |_, _| 1.0), DemVertical::Geoid { grid: far, sigma_m: 1.0 }, 1.0)
                .unwrap_err();
        assert!(e.to_string().contains("does not cover"), "{e}");
    }

    #[test]
    fn a_wall_stops_the_ray_at_its_face() {
        // 200 m wall along the columns ≥ 10 (east of 10.010°); a low ray eastward meets its face
        // between the nodes 10.009° and 10.010° (bilinear: a ramp one cell wide).
        let t = Terrain::new(
            dem(21, |c, _| if c >= 10 { 200.0 } else { 0.0 }),
            DemVertical::Ellipsoid,
            1.0,
        )
        .unwrap();
        let ell = Ellipsoid::WGS84;
        let (o, d) = ray(45.01, 10.002, 50.0, 90.0, 0.5);
        let hit = t.intersect(&ell, &o, &d, 0.0).unwrap();
        let (_, lon, h) = ecef_to_geodetic(&ell, &hit.point_ecef_m);
        let lon = lon.to_degrees();
        assert!((10.009..10.010).contains(&lon) && h > 40.0 && h < 50.0, "{lon} {h}");
    }
}

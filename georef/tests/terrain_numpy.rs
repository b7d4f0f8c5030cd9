//! The terrain surface (`georef::dem::Terrain`) against an independent ray march in Python
//! (`terrain_march.py`: tifffile reads the DEM, pyproj the geodesy and the geoid, numpy marches at
//! an eighth of a cell and bisects), on DEMs written here as GeoTIFF with the `tiff` crate:
//!
//! * `synthetic_dem_hills_ridge_cliff`: ellipsoidal heights — Gaussian hills, an east–west ridge
//!   300 m above a valley behind it, a 150 m cliff — hit by 300 rays of 5°–60° depression; every
//!   hit agrees with Python's to 1 mm; rays aimed into the valley behind the ridge stop on its
//!   front face (the first intersection);
//! * `real_looking_dem_on_egm96`: a fractal, Alpine-looking orthometric DEM (seeded, no network)
//!   over 46° N 7° E, heights above EGM96 (`/usr/share/proj/egm96_15.gtx`, N ≈ 50 m there)
//!   converted by georef's geoid reader and by PROJ's vgridshift;
//! * `height_sigma_on_a_slope_moves_the_point_along_the_ray`: the covariance of a point on a
//!   planar slope from the height σ alone equals the analytic δx = d·δh / (d_up − ∇h·d_h).
//!
//! Needs python3 with numpy, pyproj and tifffile (requirements-test.txt).

#![allow(clippy::unwrap_used)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;

use georef::dem::{DemVertical, Terrain};
use georef::ecef::{ecef_to_geodetic, geodetic_to_ecef};
use georef::ellipsoid::Ellipsoid;
use georef::geoid::GeoidGrid;
use georef::local::rotation_ecef_to_enu;
use georef::surface::{SurfaceKind, TargetSurface, intersect_surface};
use nalgebra::{Unit, Vector3};

const EGM96: &str = "/usr/share/proj/egm96_15.gtx";

/// A DEM grid: `rows × cols` nodes from the north-west node (`north_deg`, `west_deg`), `step_deg`
/// apart, written as a PixelIsArea GeoTIFF (tie point half a cell out, as GDAL writes SRTM).
struct Dem {
    north_deg: f64,
    west_deg: f64,
    step_deg: f64,
    rows: usize,
    cols: usize,
    /// Row-major, north row first.
    h_m: Vec<f32>,
}

impl Dem {
    fn from_fn(north: f64, west: f64, step: f64, n: usize, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut h_m = Vec::with_capacity(n * n);
        for r in 0..n {
            for c in 0..n {
                h_m.push(f(north - step * r as f64, west + step * c as f64) as f32);
            }
        }
        Dem { north_deg: north, west_deg: west, step_deg: step, rows: n, cols: n, h_m }
    }

    fn write(&self, path: &Path) -> Vec<u8> {
        use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype::Gray32Float};
        use tiff::tags::Tag;
        let mut out = std::io::Cursor::new(Vec::new());
        {
            let mut enc = TiffEncoder::new(&mut out)
                .unwrap()
                .with_compression(Compression::Deflate(DeflateLevel::Fast));
            let mut img = enc.new_image::<Gray32Float>(self.cols as u32, self.rows as u32).unwrap();
            let e = img.encoder();
            let keys: [u16; 16] = [1, 1, 1, 3, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326];
            e.write_tag(Tag::GeoKeyDirectoryTag, &keys[..]).unwrap();
            let (s, half) = (self.step_deg, self.step_deg / 2.0);
            e.write_tag(Tag::ModelPixelScaleTag, &[s, s, 0.0][..]).unwrap();
            e.write_tag(
                Tag::ModelTiepointTag,
                &[0.0, 0.0, 0.0, self.west_deg - half, self.north_deg + half, 0.0][..],
            )
            .unwrap();
            img.write_data(&self.h_m).unwrap();
        }
        let bytes = out.into_inner();
        std::fs::write(path, &bytes).unwrap();
        bytes
    }
}

/// A 64-bit xorshift in [0, 1).
struct Rng(u64);
impl Rng {
    fn uni(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
}

/// A ray from (`lat`, `lon`, `h`) (deg, deg, m ellipsoidal) at azimuth/depression (deg).
fn ray(lat: f64, lon: f64, h: f64, az: f64, dep: f64) -> (Vector3<f64>, Unit<Vector3<f64>>) {
    let (la, lo) = (lat.to_radians(), lon.to_radians());
    let o = geodetic_to_ecef(&Ellipsoid::WGS84, la, lo, h);
    let (a, e) = (az.to_radians(), dep.to_radians());
    let enu = Vector3::new(a.sin() * e.cos(), a.cos() * e.cos(), -e.sin());
    (o, Unit::new_normalize(rotation_ecef_to_enu(la, lo).transpose() * enu))
}

/// Python's first intersections of `rays` with the DEM file.
fn python_hits(
    dem: &Path,
    geoid: Option<&str>,
    rays: &[(Vector3<f64>, Unit<Vector3<f64>>)],
) -> Vec<Option<Vector3<f64>>> {
    let job = serde_json::json!({
        "dem": dem, "geoid": geoid, "max_range_m": 30_000.0,
        "rays": rays.iter().map(|(o, d)| [o.x, o.y, o.z, d.x, d.y, d.z]).collect::<Vec<_>>(),
    });
    let job_path = dem.with_extension("json");
    std::fs::write(&job_path, serde_json::to_vec(&job).unwrap()).unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/terrain_march.py");
    let mut child = Command::new("python3")
        .arg(&script)
        .arg(&job_path)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 with numpy, pyproj, tifffile (pip install -r requirements-test.txt)");
    let _ = child.stdin.take().map(|mut s| s.flush());
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "terrain_march.py: {}", String::from_utf8_lossy(&out.stderr));
    let v: Vec<Option<[f64; 6]>> = serde_json::from_slice(&out.stdout).unwrap();
    v.into_iter().map(|p| p.map(|p| Vector3::new(p[0], p[1], p[2]))).collect()
}

/// Every ray's hit by georef and by Python agree to `tol_m`; returns (hits, worst, mean evals).
fn compare(
    terrain: &Terrain,
    file: &Path,
    geoid: Option<&str>,
    rays: &[(Vector3<f64>, Unit<Vector3<f64>>)],
    tol_m: f64,
) -> (Vec<Option<Vector3<f64>>>, f64) {
    let ell = Ellipsoid::WGS84;
    let py = python_hits(file, geoid, rays);
    let mut worst = 0.0f64;
    let mut ours = Vec::new();
    let (mut hits, mut evals) = (0usize, 0usize);
    for (i, ((o, d), p)) in rays.iter().zip(&py).enumerate() {
        let r = intersect_surface(&ell, o, d, terrain);
        match (&r, p) {
            (Ok(h), Some(p)) => {
                let dist = (h.point_ecef_m - p).norm();
                assert!(
                    dist < tol_m,
                    "ray {i}: georef {:?} vs python {p:?}: {dist} m",
                    h.point_ecef_m
                );
                worst = worst.max(dist);
                hits += 1;
                evals += h.steps;
                // On the surface: its height there.
                let (lat, lon, hh) = ecef_to_geodetic(&ell, &h.point_ecef_m);
                let s = terrain.height_at(lat, lon).unwrap();
                assert!((hh - s.height_m).abs() < 1e-3, "ray {i}: {hh} vs {}", s.height_m);
            }
            (Err(_), None) => {}
            _ => panic!("ray {i}: georef {r:?}, python {p:?}"),
        }
        ours.push(r.ok().map(|h| h.point_ecef_m));
    }
    eprintln!(
        "{} rays, {hits} hits: max |georef − python| {worst:.2e} m, {:.0} height evaluations per hit",
        rays.len(),
        evals as f64 / hits.max(1) as f64
    );
    (ours, worst)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("georef-terrain-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Ridge crest latitude of the synthetic DEM.
const RIDGE_LAT: f64 = 46.07;

fn synthetic(lat: f64, lon: f64) -> f64 {
    let g = |la: f64, lo: f64, h: f64, s: f64| {
        let (dn, de) = ((lat - la) * 111_000.0, (lon - lo) * 77_000.0);
        h * (-(dn * dn + de * de) / (2.0 * s * s)).exp()
    };
    let hills = g(46.03, 7.03, 180.0, 400.0) + g(46.05, 7.07, 120.0, 250.0);
    let ridge = 300.0 * (-((lat - RIDGE_LAT) * 111_000.0 / 120.0).powi(2)).exp();
    let cliff = if lon > 7.095 { 150.0 } else { 0.0 };
    400.0 + hills + ridge + cliff
}

#[test]
fn synthetic_dem_hills_ridge_cliff() {
    // 0.0005° nodes (55 m N–S, 39 m E–W) over 46.0–46.12° N, 7.0–7.12° E.
    let dem = Dem::from_fn(46.12, 7.0, 0.0005, 241, synthetic);
    let file = tmp("synthetic.tif");
    let bytes = dem.write(&file);
    let grid = Arc::new(GeoidGrid::from_geotiff_bytes(&bytes).unwrap());
    let terrain = Terrain::new(grid, DemVertical::Ellipsoid, 2.43).unwrap();
    assert_eq!(terrain.kind(), SurfaceKind::Terrain);
    assert!(
        (terrain.step_m()
            - 0.5 * 0.0005f64.to_radians() * 6_378_137.0 * 46.12f64.to_radians().cos())
        .abs()
            < 0.01
    );
    let mut rng = Rng(0x5EED_7E44_A1B2_C3D4);
    let mut rays = Vec::new();
    for _ in 0..300 {
        let lat = 46.005 + 0.05 * rng.uni();
        let lon = 7.005 + 0.08 * rng.uni();
        let h = 1500.0 + 1500.0 * rng.uni();
        rays.push(ray(lat, lon, h, 360.0 * rng.uni(), 5.0 + 55.0 * rng.uni()));
    }
    // Into the valley behind the ridge: from the south at 900 m over 46.04° N, aimed at
    // (46.085° N, 400 m) — the ridge (700 m at 46.07°) is in the way.
    let ell = Ellipsoid::WGS84;
    let mut occluded = Vec::new();
    for k in 0..10 {
        let lon = 7.02 + 0.005 * f64::from(k);
        let o = geodetic_to_ecef(&ell, 46.04f64.to_radians(), lon.to_radians(), 900.0);
        let aim = geodetic_to_ecef(
            &ell,
            46.085f64.to_radians(),
            lon.to_radians(),
            synthetic(46.085, lon),
        );
        occluded.push(rays.len());
        rays.push((o, Unit::new_normalize(aim - o)));
    }
    // At the cliff from the west, low: the face stops them.
    for k in 0..10 {
        let lat = 46.08 + 0.003 * f64::from(k);
        rays.push(ray(lat, 7.085, 480.0, 90.0, 0.5 + 0.25 * f64::from(k)));
    }
    let (ours, worst) = compare(&terrain, &file, None, &rays, 1e-3);
    assert!(ours.iter().filter(|h| h.is_some()).count() >= 200, "too few hits");
    for &i in &occluded {
        let p = ours[i].expect("the ridge is hit");
        let (lat, _, h) = ecef_to_geodetic(&ell, &p);
        // The front face (south of the crest, above the valley floor), not the valley.
        assert!(lat.to_degrees() < RIDGE_LAT + 1e-4 && h > 500.0, "{} {h}", lat.to_degrees());
    }
    let cliff_hits: Vec<f64> = ours[ours.len() - 10..]
        .iter()
        .map(|p| ecef_to_geodetic(&ell, &p.expect("cliff hit")).1.to_degrees())
        .collect();
    // On the face: within a cell of its foot (7.095° between nodes 7.095 and 7.0955).
    assert!(cliff_hits.iter().all(|lon| (7.0945..7.0961).contains(lon)), "{cliff_hits:?}");
    eprintln!("synthetic: worst {worst:.2e} m");
}

#[test]
fn real_looking_dem_on_egm96() {
    if !Path::new(EGM96).exists() {
        assert!(std::env::var_os("CI").is_none(), "{EGM96} missing under CI (.ci/run: proj-data)");
        eprintln!("SKIPPED: {EGM96} is absent (apt-get install proj-data)");
        return;
    }
    // 1″-like fractal relief: octaves of seeded random plane waves, 800–2400 m, over 0.1°.
    let mut rng = Rng(0x00A1_9E50_F1CE);
    let waves: Vec<[f64; 4]> = (0..24)
        .map(|k| {
            let len_m = 6000.0 / 1.6f64.powi(k);
            let th = std::f64::consts::TAU * rng.uni();
            [len_m, th, std::f64::consts::TAU * rng.uni(), 500.0 * (len_m / 6000.0).powf(0.8)]
        })
        .collect();
    let relief = |lat: f64, lon: f64| {
        let (n, e) = ((lat - 46.0) * 111_000.0, (lon - 7.0) * 77_000.0);
        1600.0
            + waves
                .iter()
                .map(|[l, th, ph, a]| {
                    a * ((n * th.cos() + e * th.sin()) / l * std::f64::consts::TAU + ph).sin()
                })
                .sum::<f64>()
    };
    let step = 1.0 / 3600.0 * 3.0; // 3″ (SRTM3-like)
    let dem = Dem::from_fn(46.1, 7.0, step, 121, relief);
    let file = tmp("alps.tif");
    let bytes = dem.write(&file);
    let grid = Arc::new(GeoidGrid::from_geotiff_bytes(&bytes).unwrap());
    let geoid = Arc::new(GeoidGrid::from_bytes(&std::fs::read(EGM96).unwrap()).unwrap());
    let terrain =
        Terrain::new(grid, DemVertical::Geoid { grid: geoid.clone(), sigma_m: 1.0 }, 2.43).unwrap();
    let n = geoid.undulation_m(46.05f64.to_radians(), 7.05f64.to_radians()).unwrap();
    assert!((40.0..60.0).contains(&n), "EGM96 N {n}");
    let s = terrain.height_at(46.05f64.to_radians(), 7.05f64.to_radians()).unwrap();
    assert!((s.sigma_m - 2.43f64.hypot(1.0)).abs() < 1e-12);
    let mut rays = Vec::new();
    for _ in 0..150 {
        let lat = 46.02 + 0.06 * rng.uni();
        let lon = 7.02 + 0.06 * rng.uni();
        rays.push(ray(
            lat,
            lon,
            4000.0 + 1000.0 * rng.uni(),
            360.0 * rng.uni(),
            10.0 + 60.0 * rng.uni(),
        ));
    }
    let (ours, worst) = compare(&terrain, &file, Some(EGM96), &rays, 1e-3);
    assert!(ours.iter().filter(|h| h.is_some()).count() >= 80);
    eprintln!("EGM96 DEM: worst {worst:.2e} m");
}

#[test]
fn height_sigma_on_a_slope_moves_the_point_along_the_ray() {
    use georef::camera::{BrownConrady, CameraModel};
    use georef::chain::CameraPose;
    use georef::surface::locate_on_surface_with_covariance;
    // A plane rising 0.3 m per m eastward (ellipsoidal), nodes 0.001° apart: bilinear is exact.
    let slope = 0.3;
    let m_per_deg_e = 6_378_137.0 * 46.05f64.to_radians().cos() * 1f64.to_radians();
    let dem =
        Dem::from_fn(46.1, 7.0, 0.001, 101, |_, lon| 500.0 + slope * (lon - 7.0) * m_per_deg_e);
    let bytes = dem.write(&tmp("plane.tif"));
    let grid = Arc::new(GeoidGrid::from_geotiff_bytes(&bytes).unwrap());
    let sigma_h = 3.0;
    let terrain = Terrain::new(grid, DemVertical::Ellipsoid, sigma_h).unwrap();
    let cam = CameraModel::new(1000.0, 500.0, 400.0, 1000, 800, BrownConrady::default()).unwrap();
    let ell = Ellipsoid::WGS84;
    for (az, dep) in [(90.0, 30.0), (270.0, 30.0), (0.0, 45.0), (90.0, 60.0)] {
        // The optical axis along (az, dep): camera z = d, x = horizontal right, y = z × x.
        let (lat, lon) = (46.05f64.to_radians(), 7.03f64.to_radians());
        let (o, d) = ray(46.05, 7.03, 1500.0, az, dep);
        let enu_from_ecef = rotation_ecef_to_enu(lat, lon);
        let up = enu_from_ecef.transpose() * Vector3::z();
        let x = d.cross(&up).normalize();
        let y = d.cross(&x);
        let r = nalgebra::Matrix3::from_columns(&[x, y, *d]);
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(
            &nalgebra::Rotation3::from_matrix_unchecked(r),
        );
        let pose = CameraPose { position_ecef_m: o, ecef_from_cam: q };
        let zero = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        let (hit, p) = locate_on_surface_with_covariance(
            &ell, &cam, &pose, &zero, 500.0, 400.0, 0.0, &terrain,
        )
        .unwrap();
        let (hl, hn, _) = ecef_to_geodetic(&ell, &hit.point_ecef_m);
        let l = rotation_ecef_to_enu(hl, hn) * d.into_inner();
        // Plane h = h0 + s·e: a shift δh moves the hit by d·δt with d_u δt = δh + s d_e δt;
        // s in metres of height per metre east at the hit: a parallel's radius is N(φ)·cos φ
        // (N the prime-vertical radius), not a·cos 46.05°.
        let e2 = 0.006_694_379_990_14;
        let nu = 6_378_137.0 / (1.0 - e2 * hl.sin().powi(2)).sqrt();
        let s_e = slope * m_per_deg_e / (nu * hl.cos() * 1f64.to_radians());
        let dt = 1.0 / (l.z - s_e * l.x);
        let (de, dn, du) = (l.x * dt, l.y * dt, l.z * dt);
        let c = p.covariance_ned_m2;
        let want = [dn * dn, de * de, du * du].map(|v| v * sigma_h * sigma_h);
        let got = [c[(0, 0)], c[(1, 1)], c[(2, 2)]];
        eprintln!(
            "az {az}° dep {dep}°: σ_h {sigma_h} m on slope {slope} → σ N/E/U {:.3} {:.3} {:.3} m \
             (analytic {:.3} {:.3} {:.3}; flat-height propagation would give E {:.3})",
            got[0].sqrt(),
            got[1].sqrt(),
            got[2].sqrt(),
            want[0].sqrt(),
            want[1].sqrt(),
            want[2].sqrt(),
            (l.x / l.z).abs() * sigma_h
        );
        for k in 0..3 {
            assert!(
                (got[k].sqrt() - want[k].sqrt()).abs() < 1e-3 * sigma_h + 1e-4,
                "{k}: {got:?} vs {want:?}"
            );
        }
    }
}

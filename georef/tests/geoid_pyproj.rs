//! The EGM96 15′ geoid grid Debian's `proj-data` installs (`/usr/share/proj/egm96_15.gtx`, or
//! the grid named by `PODD_GEOID_GRID`), read by georef's GTX reader, against PROJ through
//! pyproj (an independent reader and interpolator of the same file: `+proj=vgridshift` adds the
//! undulation to a zero height): 2000 random points over the globe, the poles, the antimeridian
//! (±180° and the wrapping cell 179.75°…180°, longitudes beyond ±180°), grid nodes and cell
//! edges. Bound: 1 mm (the grid's f32 values carry ~4 µm at 100 m, the interpolation is the
//! same arithmetic).
//!
//! `geotiff_grids_match_proj`: the same nodes as PROJ GeoTIFF grids (three georeferencings,
//! DEFLATE/LZW/none, a nodata block), georef against PROJ reading the same files.
//!
//! `hostile`: property tests of random GTX headers, bodies and queries and of mutated or cut
//! GeoTIFFs (never a panic, only typed errors or finite values).
//!
//! Needs python3 with pyproj (requirements-test.txt; fails without it). Without the grid file
//! the test prints why and passes, except under CI (`CI` set), where `.ci/run` installs
//! `proj-data` and a missing grid is a failure.

#![allow(clippy::unwrap_used)]

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use georef::geoid::GeoidGrid;
use rand::{Rng, SeedableRng};

fn grid_path() -> Option<PathBuf> {
    let p = std::env::var_os("PODD_GEOID_GRID")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/share/proj/egm96_15.gtx"));
    if p.exists() {
        return Some(p);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} is missing under CI (.ci/run installs proj-data)",
        p.display()
    );
    eprintln!("SKIPPED: {} is absent (apt-get install proj-data)", p.display());
    None
}

/// PROJ's undulation at each (lat, lon) in degrees, through pyproj.
fn pyproj_undulations(grid: &std::path::Path, pts: &[(f64, f64)]) -> Vec<f64> {
    let script = format!(
        r#"
import sys
from pyproj import Transformer
t = Transformer.from_pipeline(
    "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
    "+step +proj=vgridshift +grids={} +multiplier=1")
for line in sys.stdin:
    lat, lon = map(float, line.split())
    _, _, z = t.transform(lon, lat, 0.0)
    print(repr(z))
"#,
        grid.display()
    );
    let mut child = Command::new("python3")
        .args(["-c", &script])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 with pyproj (pip install -r requirements-test.txt)");
    let input: String = pts.iter().map(|(lat, lon)| format!("{lat:.17e} {lon:.17e}\n")).collect();
    child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "pyproj failed: {}", String::from_utf8_lossy(&out.stderr));
    let z: Vec<f64> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(z.len(), pts.len());
    z
}

#[test]
fn egm96_undulation_matches_proj_within_a_millimetre() {
    let Some(path) = grid_path() else { return };
    let grid = GeoidGrid::from_gtx_bytes(&std::fs::read(&path).unwrap()).unwrap();
    eprintln!(
        "{}: {} rows × {} columns, origin/steps {:?}, global {}",
        path.display(),
        grid.rows(),
        grid.columns(),
        grid.origin_and_steps_deg(),
        grid.is_global_in_longitude()
    );
    let mut pts: Vec<(f64, f64, &str)> = Vec::new();
    let mut rng = rand::rngs::StdRng::seed_from_u64(16);
    for _ in 0..2000 {
        // Uniform on the sphere.
        let lat = rng.random_range(-1.0f64..=1.0).asin().to_degrees();
        let lon = rng.random_range(-180.0..180.0);
        pts.push((lat, lon, "random"));
    }
    for lon in [-180.0, -179.9, -90.0, 0.0, 0.1, 45.0, 123.456, 179.99, 180.0] {
        pts.push((90.0, lon, "pole"));
        pts.push((-90.0, lon, "pole"));
        pts.push((89.9, lon, "near pole"));
        pts.push((-89.87, lon, "near pole"));
    }
    for lat in [-60.0, -33.3, -0.1, 0.0, 12.5, 47.11, 71.9] {
        for lon in [
            -180.0,
            180.0,
            179.75,
            179.8,
            179.999_999,
            -179.999_999,
            179.875,
            -179.875,
            190.0,
            -190.0,
            359.0,
            -359.9,
        ] {
            pts.push((lat, lon, "antimeridian"));
        }
    }
    // Nodes, and points on the cell edges (one coordinate on a node line).
    for _ in 0..200 {
        let i = rng.random_range(0..1440) as f64;
        let j = rng.random_range(0..=720) as f64;
        let (lat, lon) = (-90.0 + 0.25 * j, -180.0 + 0.25 * i);
        pts.push((lat, lon, "node"));
        pts.push((lat, rng.random_range(-180.0..180.0), "edge"));
        pts.push(((rng.random_range(-90.0..90.0)), lon, "edge"));
    }
    let latlon: Vec<(f64, f64)> = pts.iter().map(|(a, b, _)| (*a, *b)).collect();
    let proj = pyproj_undulations(&path, &latlon);
    let mut worst = (0.0f64, 0usize);
    let mut per_kind: std::collections::BTreeMap<&str, f64> = Default::default();
    for (k, ((lat, lon, kind), z)) in pts.iter().zip(&proj).enumerate() {
        let ours = grid.undulation_m(lat.to_radians(), lon.to_radians()).unwrap();
        let d = (ours - z).abs();
        let m = per_kind.entry(kind).or_default();
        *m = m.max(d);
        if d > worst.0 || !d.is_finite() {
            worst = (d, k);
        }
        assert!(d < 1e-3, "({lat}, {lon}) {kind}: podd {ours} m, PROJ {z} m");
    }
    let (lat, lon, kind) = pts[worst.1];
    eprintln!(
        "{} points, max |Δ| {:.3e} m at ({lat}, {lon}) ({kind}); per kind {per_kind:?}",
        pts.len(),
        worst.0
    );
    // Anchors of the grid itself: EGM96 at (0°, 0°) is +17.16 m, the Indian Ocean low near
    // (5° N, 78.75° E) about −106 m (NGA's published extremes are −106.99 … +85.39 m).
    assert!((grid.undulation_m(0.0, 0.0).unwrap() - 17.16).abs() < 0.01);
    let low = grid.undulation_m(4.75f64.to_radians(), 78.75f64.to_radians()).unwrap();
    assert!((-107.0..-100.0).contains(&low), "{low}");
}

/// Rays from 1500 m over places where the EGM96 geoid is steep (the Puerto Rico trench, the
/// Tonga–Kermadec trench, the Himalaya's edge), in every direction and down to 3° depression,
/// meet the sea-level surface (geoid + tide) where PROJ's geoid height at the hit, plus the
/// tide, is the hit's height within 1 mm, in ≤ 4 intersections (the fixed point converges by
/// the factor slope·cot ε each step; the last intersection confirms the 0.1 mm tolerance). The
/// histogram of intersections per ray is printed.
#[test]
fn sea_level_rays_converge_on_the_egm96_surface() {
    use georef::ecef::{ecef_to_geodetic, geodetic_to_ecef};
    use georef::local::rotation_ecef_to_enu;
    use georef::surface::{SeaLevel, TargetSurface, intersect_surface};
    use nalgebra::{Unit, Vector3};
    let Some(path) = grid_path() else { return };
    let ell = georef::Ellipsoid::WGS84;
    let sea = SeaLevel {
        grid: std::sync::Arc::new(
            GeoidGrid::from_gtx_bytes(&std::fs::read(&path).unwrap()).unwrap(),
        ),
        geoid_sigma_m: 1.0,
        tide_m: -0.7,
        tide_sigma_m: 0.2,
    };
    let mut hits = Vec::new();
    let mut steps_hist = [0usize; 13];
    for (lat, lon) in [(19.6, -66.4), (-25.0, -175.5), (28.0, 85.0), (0.0, 179.99)] {
        let (la, lo) = (f64::to_radians(lat), f64::to_radians(lon));
        let o = geodetic_to_ecef(&ell, la, lo, 1500.0);
        for az_deg in (0..360).step_by(45) {
            for dep_deg in [3.0f64, 10.0, 30.0, 60.0, 90.0] {
                let (az, e) = (f64::from(az_deg).to_radians(), dep_deg.to_radians());
                let enu = Vector3::new(az.sin() * e.cos(), az.cos() * e.cos(), -e.sin());
                let d = Unit::new_normalize(rotation_ecef_to_enu(la, lo).transpose() * enu);
                let hit = intersect_surface(&ell, &o, &d, &sea).unwrap();
                steps_hist[hit.steps] += 1;
                let (hl, hn, h) = ecef_to_geodetic(&ell, &hit.point_ecef_m);
                let s = sea.height_at(hl, hn).unwrap();
                assert!((s.sigma_m - 1.0f64.hypot(0.2)).abs() < 1e-12);
                hits.push((hl.to_degrees(), hn.to_degrees(), h, hit.steps, dep_deg));
            }
        }
    }
    let pts: Vec<(f64, f64)> = hits.iter().map(|h| (h.0, h.1)).collect();
    let proj = pyproj_undulations(&path, &pts);
    let mut worst = 0.0f64;
    for ((lat, lon, h, steps, dep), n) in hits.iter().zip(&proj) {
        let d = h - (n - 0.7);
        worst = worst.max(d.abs());
        assert!(d.abs() < 1e-3, "({lat}, {lon}) at {dep}°: h {h} vs PROJ {n} − 0.7, {steps} steps");
        assert!(*steps <= 4, "({lat}, {lon}) at {dep}°: {steps} steps");
        if *dep >= 10.0 {
            assert!(*steps <= 3, "({lat}, {lon}) at {dep}°: {steps} steps");
        }
    }
    eprintln!(
        "{} rays: max |h − (N_PROJ + tide)| {worst:.2e} m; intersections per ray {:?}",
        hits.len(),
        steps_hist.iter().enumerate().filter(|(_, n)| **n > 0).collect::<Vec<_>>()
    );
}

mod hostile {
    use georef::geoid::GeoidGrid;
    use proptest::prelude::*;

    /// A GTX header from its fields, then `body` bytes.
    fn file(h: (f64, f64, f64, f64, i32, i32), body: &[u8]) -> Vec<u8> {
        let mut b = Vec::new();
        for x in [h.0, h.1, h.2, h.3] {
            b.extend_from_slice(&x.to_be_bytes());
        }
        b.extend_from_slice(&h.4.to_be_bytes());
        b.extend_from_slice(&h.5.to_be_bytes());
        b.extend_from_slice(body);
        b
    }

    fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            -400.0f64..400.0,
            1e-12f64..1e-3,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(-0.0),
            Just(90.0),
            Just(-90.0),
            Just(180.0),
            any::<f64>(),
        ]
    }

    /// A 4 × 3 GeoTIFF grid over 10°…13° E, 40°…42° N (PixelIsPoint).
    fn small_geotiff(deflate: bool) -> Vec<u8> {
        use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype::Gray32Float};
        use tiff::tags::Tag;
        let mut out = std::io::Cursor::new(Vec::new());
        {
            let c = if deflate {
                Compression::Deflate(DeflateLevel::Fast)
            } else {
                Compression::Uncompressed
            };
            let mut enc = TiffEncoder::new(&mut out).unwrap().with_compression(c);
            let mut img = enc.new_image::<Gray32Float>(4, 3).unwrap();
            let e = img.encoder();
            e.write_tag(
                Tag::GeoKeyDirectoryTag,
                &[1u16, 1, 1, 2, 1024, 0, 1, 2, 1025, 0, 1, 2][..],
            )
            .unwrap();
            e.write_tag(Tag::ModelPixelScaleTag, &[1.0, 1.0, 0.0][..]).unwrap();
            e.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, 10.0, 42.0, 0.0][..]).unwrap();
            e.write_tag(Tag::GdalNodata, "-999").unwrap();
            img.write_data(&[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, -999.0, 8.0, 9.0, 10.0, 11.0, 12.0])
                .unwrap();
        }
        out.into_inner()
    }

    #[test]
    fn the_small_geotiff_reads_back() {
        let g = GeoidGrid::from_bytes(&small_geotiff(true)).unwrap();
        // South-west node (40° N, 10° E) is the image's bottom-left value, 9.
        let n = g.undulation_m(40f64.to_radians(), 10f64.to_radians()).unwrap();
        assert!((n - 9.0).abs() < 1e-9, "{n}");
        // Between the 2 and 3 of the top row, and next to the −999 nodata node (renormalised).
        let n = g.undulation_m(42f64.to_radians(), 11.5f64.to_radians()).unwrap();
        assert!((n - 2.5).abs() < 1e-9, "{n}");
        let n = g.undulation_m(41f64.to_radians(), 12.5f64.to_radians()).unwrap();
        // Halfway between the nodata node (12° E) and the 8 (13° E) on the 41° N row: the
        // valid weights are the 8's ½ and the 42° N row's 0 and 0, renormalised: 8.
        assert!((n - 8.0).abs() < 1e-9, "{n}");
    }

    fn step() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(0.25),
            Just(1.0),
            Just(45.0),
            Just(90.0),
            Just(180.0),
            Just(1e-9),
            Just(0.0),
            Just(-1.0),
            Just(f64::NAN),
            0.01f64..200.0,
        ]
    }

    proptest! {
        /// Headers near and beyond the valid ranges, bodies of the right length or one byte
        /// off, random values (NaN, nodata, huge), queries anywhere (NaN, ±∞, beyond the poles):
        /// an error or a finite value within PROJ's ±1000 m, never a panic.
        #[test]
        fn random_files_and_queries_never_panic(
            origin in (any_f64(), any_f64()),
            steps in (step(), step()),
            shape in (-1i32..6, -1i32..6),
            delta in prop_oneof![Just(0i64), Just(0), Just(0), Just(-1), Just(1)],
            values in proptest::collection::vec(
                prop_oneof![-120.0f32..120.0, Just(-88.8888f32), Just(f32::NAN), any::<f32>()],
                0..40,
            ),
            queries in proptest::collection::vec((any_f64(), any_f64()), 1..20),
        ) {
            let mut body: Vec<u8> = values.iter().cycle().take(64).flat_map(|v| v.to_be_bytes()).collect();
            let want = i64::from(shape.0.max(0)) * i64::from(shape.1.max(0)) * 4 + delta;
            body.truncate(want.clamp(0, body.len() as i64) as usize);
            let h = (origin.0, origin.1, steps.0, steps.1, shape.0, shape.1);
            if let Ok(g) = GeoidGrid::from_gtx_bytes(&file(h, &body)) {
                for (lat, lon) in queries {
                    if let Ok(n) = g.undulation_m(lat.to_radians(), lon.to_radians()) {
                        prop_assert!(n.is_finite() && n.abs() <= 1000.0, "{n}");
                    }
                }
            }
        }

        /// A small valid GeoTIFF grid with bytes overwritten or cut: an error or a grid whose
        /// queries give an error or a finite value, never a panic.
        #[test]
        fn mutated_geotiffs_never_panic(
            edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
            cut in any::<prop::sample::Index>(),
            deflate in any::<bool>(),
            queries in proptest::collection::vec((any_f64(), any_f64()), 1..8),
        ) {
            let mut bytes = small_geotiff(deflate);
            for (i, b) in edits {
                let i = i.index(bytes.len());
                bytes[i] = b;
            }
            bytes.truncate(cut.index(bytes.len() + 1).max(8));
            if let Ok(g) = GeoidGrid::from_bytes(&bytes) {
                for (lat, lon) in queries {
                    if let Ok(n) = g.undulation_m(lat.to_radians(), lon.to_radians()) {
                        prop_assert!(n.is_finite(), "{n}");
                    }
                }
            }
        }

        /// Random bytes (the TIFF magics included) are refused, not panicked on.
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
            let _ = GeoidGrid::from_gtx_bytes(&bytes);
        }
    }
}

/// The same EGM96 nodes as PROJ GeoTIFF grids written here with the `tiff` crate's encoder, in
/// three georeferencings — PixelIsPoint tie point + scale (DEFLATE), PixelIsArea tie point half
/// a cell out with a `GDAL_NODATA` block (LZW), a bottom-up `ModelTransformationTag`
/// (uncompressed) — each read by georef and by PROJ (pyproj: libtiff and PROJ's `GTiffGrid`,
/// not our reader): equal within 1 mm on random points, poles, the antimeridian, and the
/// nodata block's edge (PROJ renormalises over the valid nodes; where all four are nodata PROJ
/// gives no value and georef an error).
#[test]
fn geotiff_grids_match_proj() {
    use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype::Gray32Float};
    use tiff::tags::Tag;
    let Some(path) = grid_path() else { return };
    let gtx = GeoidGrid::from_gtx_bytes(&std::fs::read(&path).unwrap()).unwrap();
    let (cols, rows) = (gtx.columns(), gtx.rows());
    assert_eq!((cols, rows), (1440, 721), "the EGM96 15′ grid");
    let dir = std::env::temp_dir().join(format!("georef-geotiff-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Nodata block: nodes 540..550 × 540..550 (45°…47.25° N, −45°…−42.75° E).
    let in_block = |c: usize, r: usize| (540..550).contains(&c) && (540..550).contains(&r);
    let node = |c: usize, r: usize, nodata: bool| -> f32 {
        if nodata && in_block(c, r) { -32768.0 } else { gtx.node_m(c, r).unwrap() }
    };
    struct Variant {
        name: &'static str,
        compression: Compression,
        bottom_up: bool,
        area: bool,
        nodata: bool,
    }
    let variants = [
        Variant {
            name: "point-deflate",
            compression: Compression::Deflate(DeflateLevel::Balanced),
            bottom_up: false,
            area: false,
            nodata: false,
        },
        Variant {
            name: "area-lzw-nodata",
            compression: Compression::Lzw,
            bottom_up: false,
            area: true,
            nodata: true,
        },
        Variant {
            name: "bottom-up-matrix",
            compression: Compression::Uncompressed,
            bottom_up: true,
            area: false,
            nodata: false,
        },
    ];
    let mut rng = rand::rngs::StdRng::seed_from_u64(1616);
    let mut pts: Vec<(f64, f64)> = (0..600)
        .map(|_| {
            (rng.random_range(-1.0f64..=1.0).asin().to_degrees(), rng.random_range(-180.0..180.0))
        })
        .collect();
    for lon in [-180.0, 179.9, 180.0, 0.0] {
        pts.extend([(90.0, lon), (-90.0, lon), (89.95, lon)]);
    }
    for lat in [-10.0, 33.3] {
        pts.extend([(lat, 179.75), (lat, 179.875), (lat, -179.9), (lat, 190.0)]);
    }
    // Around and in the nodata block (node lines at 45°, 47.25°; −45°, −42.75°).
    for (lat, lon) in [
        (44.9, -45.1),
        (45.1, -44.9),
        (46.0, -44.0),
        (47.3, -42.7),
        (47.2, -42.8),
        (45.0, -45.0),
        (44.95, -44.0),
    ] {
        pts.push((lat, lon));
    }
    for v in &variants {
        let file = dir.join(format!("{}.tif", v.name));
        {
            let mut enc = TiffEncoder::new(std::fs::File::create(&file).unwrap())
                .unwrap()
                .with_compression(v.compression);
            let mut img = enc.new_image::<Gray32Float>(cols as u32, rows as u32).unwrap();
            let raster = |r: usize| if v.bottom_up { r } else { rows - 1 - r };
            let data: Vec<f32> = (0..rows)
                .flat_map(|r| (0..cols).map(move |c| (c, raster(r))))
                .map(|(c, r)| node(c, r, v.nodata))
                .collect();
            let e = img.encoder();
            // GeoTIFF 1.1: GTModelTypeGeoKey = 2 (geographic), GTRasterTypeGeoKey = 1 (area) or
            // 2 (point), GeographicTypeGeoKey = 4326 (WGS 84).
            let raster_type = if v.area { 1 } else { 2 };
            let keys: [u16; 16] =
                [1, 1, 1, 3, 1024, 0, 1, 2, 1025, 0, 1, raster_type, 2048, 0, 1, 4326];
            e.write_tag(Tag::GeoKeyDirectoryTag, &keys[..]).unwrap();
            if v.bottom_up {
                let m: [f64; 16] = [
                    0.25, 0.0, 0.0, -180.0, 0.0, 0.25, 0.0, -90.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    0.0, 1.0,
                ];
                e.write_tag(Tag::ModelTransformationTag, &m[..]).unwrap();
            } else {
                let half = if v.area { 0.125 } else { 0.0 };
                e.write_tag(Tag::ModelPixelScaleTag, &[0.25, 0.25, 0.0][..]).unwrap();
                e.write_tag(
                    Tag::ModelTiepointTag,
                    &[0.0, 0.0, 0.0, -180.0 - half, 90.0 + half, 0.0][..],
                )
                .unwrap();
            }
            if v.nodata {
                e.write_tag(Tag::GdalNodata, "-32768").unwrap();
            }
            img.write_data(&data).unwrap();
        }
        let ours = GeoidGrid::from_bytes(&std::fs::read(&file).unwrap()).unwrap();
        assert_eq!((ours.columns(), ours.rows()), (cols, rows));
        let proj = pyproj_undulations(&file, &pts);
        let (mut worst, mut nodata_pts) = (0.0f64, 0);
        for ((lat, lon), z) in pts.iter().zip(&proj) {
            let r = ours.undulation_m(lat.to_radians(), lon.to_radians());
            if !z.is_finite() {
                assert!(r.is_err(), "{}: ({lat}, {lon}) PROJ has no value, georef {r:?}", v.name);
                nodata_pts += 1;
                continue;
            }
            let n = r.unwrap_or_else(|e| panic!("{}: ({lat}, {lon}): {e}, PROJ {z}", v.name));
            assert!((n - z).abs() < 1e-3, "{}: ({lat}, {lon}) georef {n} PROJ {z}", v.name);
            worst = worst.max((n - z).abs());
            if !v.nodata {
                let g = gtx.undulation_m(lat.to_radians(), lon.to_radians()).unwrap();
                assert!((n - g).abs() < 1e-9, "{}: ({lat}, {lon}) {n} vs GTX {g}", v.name);
            }
        }
        eprintln!(
            "{}: {} points, max |Δ| vs PROJ {worst:.2e} m, {nodata_pts} without data",
            v.name,
            pts.len()
        );
        if v.nodata {
            assert!(nodata_pts >= 1, "no point fell in the nodata block");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

//! Exports of hand-built EOs: ω/φ/κ and yaw/pitch/roll equal hand-computed values, every layout
//! parses back to the exported values, and a recording's `/eo` channel exports the same as the
//! EOs it was written from.
#![allow(clippy::unwrap_used)]

use georef::attitude::ecef_from_enu;
use georef::intersect::{Ellipsoid, geodetic_to_ecef};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use podd::export::formats::{header_lines, image_name, utm_epsg};
use podd::export::pose::utm_for;
use podd::export::{ExportEo, ExportOptions, Format, export};
use podd_core::fusion::engine::{ExposureEo, PosSample};
use podd_core::fusion::integrity::Reasons;
use podd_testkit::fixtures::eo_fixture;

const LAT_DEG: f64 = 30.5283;
const LON_DEG: f64 = 114.3572;
const H_M: f64 = 90.0;
/// GPS week 2418, 3 d 4 h 5 min 6.25 s into it.
const GPS_NS: i64 = 2418 * 604_800_000_000_000 + 273_906_250_000_000;

/// An EO whose optical axes (x right, y down, z line of sight) are the given ENU vectors.
fn eo(frame: u64, x: [f64; 3], y: [f64; 3], z: [f64; 3], degraded: bool) -> ExposureEo {
    let (lat, lon) = (LAT_DEG.to_radians(), LON_DEG.to_radians());
    let enu_from_cam = Matrix3::from_columns(&[x.into(), y.into(), z.into()]);
    let ecef_from_cam = ecef_from_enu(lat, lon).into_inner() * enu_from_cam;
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(ecef_from_cam));
    let p = geodetic_to_ecef(&Ellipsoid::WGS84, lat, lon, H_M);
    let mut cov = [[0.0; 6]; 6];
    cov[0][0] = 0.03f64.powi(2);
    cov[1][1] = 0.04f64.powi(2);
    cov[2][2] = 0.05f64.powi(2);
    let mut e = eo_fixture(frame, GPS_NS + frame as i64 * 40_000_000);
    e.exposure.sigma_ns = 20.0;
    e.exposure.exposure_ns = 2_000_000;
    e.camera_ecef_m = [p.x, p.y, p.z];
    e.ecef_from_cam_wxyz = [q.w, q.i, q.j, q.k];
    e.covariance = cov;
    e.pos = PosSample {
        gps_ns: podd_core::clock::GpsNs(GPS_NS),
        lat_rad: lat,
        lon_rad: lon,
        height_m: H_M,
        vel_ned_mps: [0.0; 3],
        roll_rad: 0.0,
        pitch_rad: 0.0,
        azimuth_rad: 0.0,
        status_ok: true,
    };
    e.gimbal_rad = [0.0, 0.0];
    e.flags.degraded = degraded;
    e.flags.reasons = if degraded { Reasons::POS_STALE } else { Reasons::NONE };
    e
}

fn s10() -> (f64, f64) {
    (10f64.to_radians().sin(), 10f64.to_radians().cos())
}

/// Hand-built cases: (EO, expected ω/φ/κ in ENU deg, expected ODM yaw/pitch/roll deg or None).
fn cases() -> Vec<(ExposureEo, [f64; 3], Option<[f64; 3]>)> {
    let (s, c) = s10();
    vec![
        // Nadir, image top north: right = east, down = south, sight = down.
        (
            eo(1, [1., 0., 0.], [0., -1., 0.], [0., 0., -1.], false),
            [0., 0., 0.],
            Some([0., 0., 0.]),
        ),
        // Nadir, image top east: right = south, down = west.
        (
            eo(2, [0., -1., 0.], [-1., 0., 0.], [0., 0., -1.], false),
            [0., 0., -90.],
            Some([90., 0., 0.]),
        ),
        // 10° forward of nadir toward north, top north: sight (0, s, −c), down = sight × right.
        (eo(3, [1., 0., 0.], [0., -c, -s], [0., s, -c], false), [10., 0., 0.], Some([0., 10., 0.])),
        // 10° east of nadir, top north: sight (s, 0, −c), right (c, 0, s), down = south.
        (
            eo(4, [c, 0., s], [0., -1., 0.], [s, 0., -c], false),
            [0., -10., 0.],
            Some([0., 0., -10.]),
        ),
        // Horizon looking north (top up): right = east, down = −up, sight = north.
        (
            eo(5, [1., 0., 0.], [0., 0., -1.], [0., 1., 0.], false),
            [90., 0., 0.],
            Some([0., 90., 0.]),
        ),
    ]
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    let d = (a - b + 180.0).rem_euclid(360.0) - 180.0;
    d.abs() <= tol
}

#[test]
fn angles_match_hand_computed_values() {
    for (e, opk, ypr) in cases() {
        let x = ExportEo::from(&e);
        let got = x.opk_enu_rad().map(f64::to_degrees);
        for i in 0..3 {
            assert!(
                close(got[i], opk[i], 1e-9),
                "frame {}: opk {got:?} vs {opk:?}",
                e.exposure.frame
            );
        }
        if let Some(ypr) = ypr {
            let got = x.odm_yaw_pitch_roll_rad().map(f64::to_degrees);
            for i in 0..3 {
                assert!(
                    close(got[i], ypr[i], 1e-6),
                    "frame {}: ypr {got:?} vs {ypr:?}",
                    e.exposure.frame
                );
            }
        }
        let (lat, lon, h) = x.geodetic();
        assert!(
            (lat.to_degrees() - LAT_DEG).abs() < 1e-11
                && (lon.to_degrees() - LON_DEG).abs() < 1e-11
        );
        assert!((h - H_M).abs() < 1e-6);
    }
}

#[test]
fn grid_kappa_is_the_meridian_convergence_for_a_true_north_image() {
    // γ ≈ Δλ·sin φ + Δλ³·sin φ·cos²φ/3 (TM series): zone 50, central meridian 117°E.
    let dl = (LON_DEG - 117.0).to_radians();
    let phi = LAT_DEG.to_radians();
    let gamma_deg =
        (dl * phi.sin() + dl.powi(3) * phi.sin() * phi.cos().powi(2) / 3.0).to_degrees();
    let (zone, tm) = utm_for(phi, LON_DEG.to_radians());
    assert_eq!(utm_epsg(&zone), Some(32650));
    let x = ExportEo::from(&cases()[0].0);
    let ([o, p, k], g) = x.opk_grid_rad(&tm).unwrap();
    assert!((g.to_degrees() - gamma_deg).abs() < 1e-4, "{} vs {gamma_deg}", g.to_degrees());
    assert!(o.abs() < 1e-12 && p.abs() < 1e-12);
    assert!((k.to_degrees() - gamma_deg).abs() < 1e-4, "κ {} vs γ {gamma_deg}", k.to_degrees());
}

#[test]
fn image_names_follow_the_pattern() {
    assert_eq!(image_name("frame_{frame:06}.jpg", 42), "frame_000042.jpg");
    assert_eq!(image_name("IMG_{frame}.tif", 7), "IMG_7.tif");
    assert_eq!(image_name("a{frame:03}b{frame}", 5), "a005b5");
    assert_eq!(image_name("fixed.jpg", 5), "fixed.jpg");
    assert_eq!(image_name("bad{frame:x}", 5), "bad{frame:x}");
}

fn eos() -> Vec<ExportEo> {
    let mut v: Vec<ExportEo> = cases().iter().map(|(e, _, _)| ExportEo::from(e)).collect();
    v.push(ExportEo::from(&eo(6, [1., 0., 0.], [0., -1., 0.], [0., 0., -1.], true)));
    v
}

fn rows(text: &str, sep: char, skip: usize) -> Vec<Vec<&str>> {
    text.lines().skip(skip).map(|l| l.split(sep).collect()).collect()
}

fn num(s: &str) -> f64 {
    s.trim().parse().unwrap_or_else(|_| panic!("not a number: {s:?}"))
}

#[test]
fn odm_geo_txt_parses_back() {
    let text = export(Format::Odm, &eos(), &ExportOptions::default()).unwrap();
    assert_eq!(text.lines().next(), Some("EPSG:4326"));
    let r = rows(&text, ' ', 1);
    assert_eq!(r.len(), 5, "degraded EO skipped");
    for (row, (e, _, ypr)) in r.iter().zip(cases()) {
        assert_eq!(row.len(), 9);
        assert_eq!(row[0], format!("frame_{:06}.jpg", e.exposure.frame));
        assert!((num(row[1]) - LON_DEG).abs() < 1e-9 && (num(row[2]) - LAT_DEG).abs() < 1e-9);
        assert!((num(row[3]) - H_M).abs() < 1e-3);
        if let Some(ypr) = ypr {
            for i in 0..3 {
                assert!(close(num(row[4 + i]), ypr[i], 1e-5), "{row:?}");
            }
        }
        // Horizontal σ = sqrt((0.03² + 0.04²)/2) = 0.0354, vertical 0.05.
        assert_eq!((row[7], row[8]), ("0.035", "0.050"));
    }
    let all = export(
        Format::Odm,
        &eos(),
        &ExportOptions { include_degraded: true, image_name: "IMG_{frame}.JPG".into() },
    )
    .unwrap();
    assert_eq!(all.lines().count(), 7);
    assert!(all.lines().last().unwrap().starts_with("IMG_6.JPG "));
}

#[test]
fn pix4d_csv_parses_back() {
    let text = export(Format::Pix4d, &eos(), &ExportOptions::default()).unwrap();
    assert!(text.starts_with('#'));
    let r = rows(&text, ',', 1);
    assert_eq!(r.len(), 5);
    for (row, (e, opk, _)) in r.iter().zip(cases()) {
        assert_eq!(row.len(), 9);
        assert_eq!(row[0], format!("frame_{:06}.jpg", e.exposure.frame));
        // Latitude first (EPSG:4326 axis order).
        assert!((num(row[1]) - LAT_DEG).abs() < 1e-9 && (num(row[2]) - LON_DEG).abs() < 1e-9);
        for i in 0..3 {
            assert!(close(num(row[4 + i]), opk[i], 1e-5), "{row:?}");
        }
    }
}

#[test]
fn metashape_csv_parses_back() {
    let text = export(Format::Metashape, &eos(), &ExportOptions::default()).unwrap();
    let body: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(body.len(), 5);
    for (l, (_, opk, _)) in body.iter().zip(cases()) {
        let row: Vec<&str> = l.split(',').collect();
        assert_eq!(row.len(), 10);
        assert!((num(row[1]) - LON_DEG).abs() < 1e-9 && (num(row[2]) - LAT_DEG).abs() < 1e-9);
        for i in 0..3 {
            assert!(close(num(row[4 + i]), opk[i], 1e-5), "{row:?}");
        }
        // X (east) σ 0.04, Y (north) σ 0.03, Z 0.05.
        assert_eq!((row[7], row[8], row[9]), ("0.040", "0.030", "0.050"));
    }
}

#[test]
fn applanix_eo_parses_back() {
    let text = export(Format::Applanix, &eos(), &ExportOptions::default()).unwrap();
    let n = header_lines(Format::Applanix);
    let head: Vec<&str> = text.lines().take(n).collect();
    assert_eq!(head[n - 2], "(position in Meters, orientation in Degrees, lat, long in Deg)");
    assert!(head[n - 1].starts_with("ID\t# EVENT\tTIME(s)\tEASTING"));
    // Zone 50 north (central meridian 117°E), WGS84, GPS week 2418 (GPS_NS above).
    let has = |s: &str| head.iter().any(|l| l.trim() == s);
    assert!(has("Mapping frame datum: WGS84 ; Mapping frame projection : UTM;"), "{head:#?}");
    assert!(has("central meridian = 117.000000 deg;"), "{head:#?}");
    assert!(has("latitude of the grid origin = 0.000000 deg; grid scale factor = 0.999600:"));
    assert!(has("false easting = 500000.000000 m; false northing = 0.000000 m;"));
    assert!(has("Grid: UTM; Zone: UTM North 50 (114E to 120E); Datum: WGS84; Ellipsoid: WGS 1984"));
    assert!(
        has("GPS week: 2418 (TIME(s) = GPS seconds since the start of this week)"),
        "{head:#?}"
    );
    let r = rows(&text, '\t', n);
    assert_eq!(r.len(), 5);
    let dl = (LON_DEG - 117.0).to_radians();
    let phi = LAT_DEG.to_radians();
    let gamma_deg = (dl * phi.sin()).to_degrees();
    for (row, (e, _, _)) in r.iter().zip(cases()) {
        assert_eq!(row.len(), 11);
        assert_eq!(row[1], e.exposure.frame.to_string());
        // 3 d 4 h 5 min 6.25 s = 273906.25 s of week, + 40 ms per frame.
        let sow = 273_906.25 + e.exposure.frame as f64 * 0.04;
        assert!((num(row[2]) - sow).abs() < 1e-9, "{}", row[2]);
        // Zone 50 easting by the TM series to 3rd order (hand computation ≈ 246 430 m).
        assert!((num(row[3]) - 246_430.0).abs() < 5.0, "easting {}", row[3]);
        assert!(num(row[4]) > 3_370_000.0 && num(row[4]) < 3_390_000.0, "northing {}", row[4]);
        assert!((num(row[5]) - H_M).abs() < 1e-3);
        assert!((num(row[9]) - LAT_DEG).abs() < 1e-9 && (num(row[10]) - LON_DEG).abs() < 1e-9);
    }
    // First image (true-north top): κ in the grid frame ≈ γ.
    assert!((num(r[0][8]) - gamma_deg).abs() < 2e-3, "{}", r[0][8]);
}

#[test]
fn eo_json_round_trips_to_the_same_export_input() {
    for (e, _, _) in cases() {
        let json = serde_json::to_vec(&e).unwrap();
        assert_eq!(ExportEo::from_json(&json).unwrap(), ExportEo::from(&e));
    }
    assert!(ExportEo::from_json(b"{}").is_err());
    assert!(ExportEo::from_json(b"not json").is_err());
    assert!(export(Format::Odm, &[], &ExportOptions::default()).is_err());
}

#[test]
fn a_recording_exports_like_its_eos() {
    use podd::record::writer::{Recorder, RecorderConfig};
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(RecorderConfig::new(dir.path())).unwrap();
    let all: Vec<ExposureEo> = cases().into_iter().map(|c| c.0).collect();
    for (i, e) in all.iter().enumerate() {
        rec.write_eo(1_000_000_000 + i as i64 * 40_000_000, e, Some(18)).unwrap();
    }
    rec.finish().unwrap();
    let from_rec = podd::export::eos_from_recording(dir.path()).unwrap();
    let direct: Vec<ExportEo> = all.iter().map(ExportEo::from).collect();
    assert_eq!(from_rec, direct);
    for f in [Format::Odm, Format::Pix4d, Format::Metashape, Format::Applanix] {
        let o = ExportOptions::default();
        assert_eq!(export(f, &from_rec, &o).unwrap(), export(f, &direct, &o).unwrap());
    }
}

//! `[target] surface = "terrain"` end to end: `podd --config` against podsim's live tower-crane
//! rig with a DEM GeoTIFF written here (ellipsoidal heights over the crane field, 30.53° N
//! 114.36° E: a plane rising 0.1 m per m eastward with 3 m waves northward, on 0.0001° ≈ 11 m
//! nodes), `?LOCATE` on frames across the image. Every TARGET says `surface: "terrain"` with
//! σ = `dem_sigma_m`, its ellipsoidal height is the DEM's function at its own latitude and
//! longitude (bilinear between nodes: ≤ h''·Δ²/8 = 3/40²·11²/8 = 0.03 m off it; 0.05 m is
//! asserted, σ is 2 m), and its 3-D σ is at least the surface's (the covariance through the
//! slope is checked against the analytic one in georef's `terrain_numpy`). The recording replays TARGETs and KLV bit for bit; the exported GeoJSON footprint
//! corners and KLV frame centres lie on the DEM too. (georef's `terrain_numpy` checks the ray
//! march itself against an independent one.)
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::path::Path;
use std::process::Command;

use runtime_common::*;

const DEM_SIGMA_M: f64 = 2.0;
const NORTH: f64 = 30.55;
const WEST: f64 = 114.34;
const STEP: f64 = 0.0001;
const NODES: u32 = 401;

/// The terrain, m ellipsoidal, at (lat, lon) deg.
fn terrain_m(lat: f64, lon: f64) -> f64 {
    let (n, e) = ((lat - 30.53) * 110_850.0, (lon - 114.36) * 95_960.0);
    50.0 + 0.1 * e + 3.0 * (n / 40.0).sin()
}

fn write_dem(path: &Path) {
    write_dem_raised(path, 0.0);
}

/// The DEM with every height raised by `dz_m`.
fn write_dem_raised(path: &Path, dz_m: f64) {
    use tiff::encoder::{TiffEncoder, colortype::Gray32Float};
    use tiff::tags::Tag;
    let mut enc = TiffEncoder::new(std::fs::File::create(path).unwrap()).unwrap();
    let mut img = enc.new_image::<Gray32Float>(NODES, NODES).unwrap();
    let e = img.encoder();
    // Geographic, PixelIsPoint, WGS 84.
    let keys: [u16; 16] = [1, 1, 1, 3, 1024, 0, 1, 2, 1025, 0, 1, 2, 2048, 0, 1, 4326];
    e.write_tag(Tag::GeoKeyDirectoryTag, &keys[..]).unwrap();
    e.write_tag(Tag::ModelPixelScaleTag, &[STEP, STEP, 0.0][..]).unwrap();
    e.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, WEST, NORTH, 0.0][..]).unwrap();
    let data: Vec<f32> = (0..NODES)
        .flat_map(|r| (0..NODES).map(move |c| (r, c)))
        .map(|(r, c)| {
            (terrain_m(NORTH - STEP * f64::from(r), WEST + STEP * f64::from(c)) + dz_m) as f32
        })
        .collect();
    img.write_data(&data).unwrap();
}

#[test]
fn terrain_targets_sit_on_the_dem() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let dem = d.join("dem.tif");
    write_dem(&dem);
    let (podd, targets) = locate_on_rig(
        d,
        &format!(
            "surface = \"terrain\"\ndem = {:?}\ndem_vertical = \"ellipsoid\"\n\
             dem_sigma_m = {DEM_SIGMA_M}\n",
            dem.display().to_string()
        ),
    );
    let mut worst = 0.0f64;
    for t in &targets {
        let (lat, lon, h) =
            (t["lat"].as_f64().unwrap(), t["lon"].as_f64().unwrap(), t["altHAE"].as_f64().unwrap());
        let want = terrain_m(lat, lon);
        let s = &t["sigma_neu_m"];
        eprintln!(
            "TARGET frame {} ({}, {}): lat {lat:.7} lon {lon:.7} h {h:.3} m, DEM {want:.3} m \
             (Δ {:+.3} m), σ surface {} m, σ N/E/U {} {} {} m",
            t["frame"],
            t["u"],
            t["v"],
            h - want,
            t["surface_sigma_m"],
            s[0],
            s[1],
            s[2]
        );
        assert_eq!(t["surface"], "terrain", "{t}");
        assert_eq!(t["surface_sigma_m"].as_f64().unwrap(), DEM_SIGMA_M, "{t}");
        assert!((h - want).abs() < 0.05, "{t}: DEM {want}");
        // The surface σ is in the covariance (along the ray, which on the slope is not only up).
        let s3 = (0..3).map(|i| s[i].as_f64().unwrap().powi(2)).sum::<f64>().sqrt();
        assert!(s3 >= DEM_SIGMA_M * 0.99, "{t}");
        worst = worst.max((h - want).abs());
    }
    eprintln!("{} terrain targets, max |altHAE − DEM| {worst:.3} m", targets.len());

    let mut podd = podd;
    podd.terminate();
    let rec = d.join("recordings");
    let report = podd::record::replay::replay_recording(&rec).unwrap();
    runtime_common::assert_replayed_targets(&report, &targets);
    let klv = report.klv.as_ref().expect("a /klv channel");
    assert!(klv.recorded >= 40 && klv.identical(), "{klv:?}");

    // The recording holds the DEM's digest: a changed DEM (the same grid with every height
    // 1 m higher) is refused by replay, naming the key and the file, not compared as a
    // MISMATCH. `podctl replay` says the same and fails. Restored, the replay runs again.
    let original = std::fs::read(&dem).unwrap();
    write_dem_raised(&dem, 1.0);
    let e = podd::record::replay::replay_recording(&rec).unwrap_err().to_string();
    assert!(e.contains("target.dem") && e.contains("dem.tif") && e.contains("changed"), "{e}");
    let o = Command::new(env!("CARGO_BIN_EXE_podctl")).arg("replay").arg(&rec).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("target.dem"), "podctl replay: {err}");
    eprintln!("changed DEM: {e}");
    std::fs::write(&dem, &original).unwrap();
    podd::record::replay::replay_recording(&rec).expect("the restored DEM replays");

    // The exported footprints lie on the DEM (GeoJSON heights rounded to 1 mm).
    let gj = d.join("map.geojson");
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["export", "--format", "geojson"])
        .arg(&rec)
        .arg("--out")
        .arg(&gj)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&gj).unwrap()).unwrap();
    let mut corners = 0;
    let mut worst = 0.0f64;
    for f in v["features"].as_array().unwrap() {
        if f["properties"]["kind"] != "footprint" {
            continue;
        }
        assert_eq!(f["properties"]["surface"], "terrain");
        assert!(f["properties"]["surface_height_m"].is_null());
        for p in f["geometry"]["coordinates"][0].as_array().unwrap() {
            let (lon, lat, h) =
                (p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap());
            worst = worst.max((h - terrain_m(lat, lon)).abs());
            corners += 1;
        }
    }
    eprintln!("{corners} footprint vertices, max |h − DEM| {worst:.3} m");
    assert!(corners >= 5 * 40 && worst < 0.05, "{corners} {worst}");
}

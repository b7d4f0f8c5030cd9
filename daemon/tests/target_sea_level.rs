//! `[target] surface = "sea-level"` end to end: `podd --config` against podsim's live
//! tower-crane rig with the EGM96 grid of Debian's `proj-data`, `?LOCATE` on frames across the
//! image; every TARGET says `surface: "sea-level"` with σ = √(geoid_sigma_m² + tide_sigma_m²),
//! and its ellipsoidal height equals the geoid height PROJ (pyproj, `+proj=vgridshift` on the
//! same grid — an independent reader and interpolator) gives at the TARGET's own latitude and
//! longitude, plus the configured tide, within 1 mm (the surface iteration stops at 0.1 mm; the
//! σ is 1 m). The recording replays the TARGETs and the KLV bit for bit (replay reloads the
//! grid). The footprints are on the same surface: the exported KLV frame centres (tag 78) and
//! GeoJSON footprint corners sit on PROJ's geoid + tide at their own latitude/longitude.
//!
//! Needs python3 with pyproj (requirements-test.txt). Without the grid the test prints why and
//! passes, except under CI (`CI` set), where `.ci/run` installs `proj-data`.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use runtime_common::*;

const GRID: &str = "/usr/share/proj/egm96_15.gtx";
const TIDE_M: f64 = 0.85;
const TIDE_SIGMA_M: f64 = 0.3;
const GEOID_SIGMA_M: f64 = 1.0;

/// PROJ's undulation at each (lat, lon) in degrees.
fn pyproj_undulations(pts: &[(f64, f64)]) -> Vec<f64> {
    let script = format!(
        "import sys\nfrom pyproj import Transformer\n\
         t = Transformer.from_pipeline('+proj=pipeline +step +proj=unitconvert +xy_in=deg \
         +xy_out=rad +step +proj=vgridshift +grids={GRID} +multiplier=1')\n\
         for line in sys.stdin:\n    lat, lon = map(float, line.split())\n    \
         print(repr(t.transform(lon, lat, 0.0, errcheck=True)[2]))\n"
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
    assert!(out.status.success(), "pyproj: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().lines().map(|l| l.parse().unwrap()).collect()
}

#[test]
fn sea_level_targets_sit_on_proj_geoid_plus_tide() {
    if !Path::new(GRID).exists() {
        assert!(std::env::var_os("CI").is_none(), "{GRID} missing under CI (.ci/run: proj-data)");
        eprintln!("SKIPPED: {GRID} is absent (apt-get install proj-data)");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (podd, targets) = locate_on_rig(
        d,
        &format!(
            "surface = \"sea-level\"\ngeoid_grid = \"{GRID}\"\ngeoid_sigma_m = \
             {GEOID_SIGMA_M}\ntide_m = {TIDE_M}\ntide_sigma_m = {TIDE_SIGMA_M}\n"
        ),
    );
    let pts: Vec<(f64, f64)> =
        targets.iter().map(|t| (t["lat"].as_f64().unwrap(), t["lon"].as_f64().unwrap())).collect();
    let proj = pyproj_undulations(&pts);
    let sigma = GEOID_SIGMA_M.hypot(TIDE_SIGMA_M);
    let mut worst = 0.0f64;
    for (t, n) in targets.iter().zip(&proj) {
        let h = t["altHAE"].as_f64().unwrap();
        let want = n + TIDE_M;
        eprintln!(
            "TARGET frame {} ({}, {}): lat {:.7} lon {:.7} h {h:.4} m, PROJ N + tide {want:.4} m \
             (Δ {:+.2e} m), σ surface {} m, σ U {} m",
            t["frame"],
            t["u"],
            t["v"],
            t["lat"],
            t["lon"],
            h - want,
            t["surface_sigma_m"],
            t["sigma_neu_m"][2]
        );
        assert_eq!(t["surface"], "sea-level", "{t}");
        assert!((t["surface_sigma_m"].as_f64().unwrap() - sigma).abs() < 1e-12, "{t}");
        // Well within σ: the same grid, the same interpolation.
        assert!((h - want).abs() < 1e-3, "{t}: PROJ N {n} m");
        // The vertical σ holds the surface's σ.
        assert!(t["sigma_neu_m"][2].as_f64().unwrap() >= sigma * 0.99, "{t}");
        worst = worst.max((h - want).abs());
    }
    eprintln!("{} sea-level targets, max |altHAE − (N_PROJ + tide)| {worst:.2e} m", targets.len());
    // The tower-crane field (30.53° N, 114.36° E) has EGM96 N ≈ −12 m: far from the 50 m
    // ground of the rig, so a target on the old constant height would fail above.
    assert!(proj.iter().all(|n| (-20.0..-5.0).contains(n)), "{proj:?}");

    let mut podd = podd;
    podd.terminate();
    let report = podd::record::replay::replay_recording(&d.join("recordings")).unwrap();
    eprintln!("replay: target {:?}", report.target);
    runtime_common::assert_replayed_targets(&report, &targets);
    // The recorded KLV (frame centres and corners on the sea) replays bit for bit too.
    let klv = report.klv.as_ref().expect("a /klv channel");
    assert!(klv.recorded >= 40 && klv.identical(), "{klv:?}");
    footprints_on_the_sea(d);
}

/// The KLV frame centres (tag 78, HAE) and the GeoJSON footprint corners of the recording,
/// exported by podctl, sit on PROJ's geoid + tide at their own latitude/longitude. The KLV is
/// parsed here in Python from ST 0601 itself (UL key, BER lengths, BER-OID tags; tags 23/24
/// int32 over ±90°/±180°, tag 78 uint16 over −900..19000 m; the ST 1107 packet after each is
/// skipped by its key), independent of podd's encoder.
/// Tolerances: GeoJSON heights are rounded to 1 mm, positions to 1e-9°, so 2 mm; tag 78 has a
/// step of 19900/65535 = 0.304 m (half: 0.152 m) and tags 23/24 ~5 mm (× the geoid slope,
/// < 1e-4: nothing), so 0.16 m — against σ = 1.04 m. The old constant height (the rig's 50 m)
/// is 60 m away.
fn footprints_on_the_sea(d: &Path) {
    let rec = d.join("recordings");
    let export = |format: &str, out: &Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
            .args(["export", "--format", format])
            .arg(&rec)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "podctl export {format}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    let (gj, kl) = (d.join("map.geojson"), d.join("frames.klv"));
    export("geojson", &gj);
    export("klv", &kl);
    let script = format!(
        "import json, sys\nfrom pyproj import Transformer\n\
         t = Transformer.from_pipeline('+proj=pipeline +step +proj=unitconvert +xy_in=deg \
         +xy_out=rad +step +proj=vgridshift +grids={GRID} +multiplier=1')\n\
         N = lambda lat, lon: t.transform(lon, lat, 0.0, errcheck=True)[2]\n\
         fc = json.load(open(sys.argv[1]))['features']\n\
         corners = [(p[1], p[0], p[2], N(p[1], p[0])) for f in fc \
         if f['properties']['kind'] == 'footprint' \
         and f['properties']['surface'] == 'sea-level' \
         for p in f['geometry']['coordinates'][0][:-1]]\n\
         data = open(sys.argv[2], 'rb').read()\n\
         KEY = bytes.fromhex('060e2b34020b01010e01030101000000')\n\
         def ber(b, i):\n    n = b[i]\n    if n < 128: return n, i + 1\n    \
         k = n & 127\n    return int.from_bytes(b[i + 1:i + 1 + k], 'big'), i + 1 + k\n\
         def oid(b, i):\n    v = 0\n    while True:\n        v = v * 128 + (b[i] & 127)\n        \
         i += 1\n        if b[i - 1] < 128: return v, i\n\
         centres = []\nsensors = []\ni = 0\n\
         while i < len(data):\n    \
         n, j = ber(data, i + 16)\n    end = j + n\n    \
         if data[i:i + 16] != KEY:\n        i = end\n        continue\n    tags = {{}}\n    \
         while j < end:\n        tag, j = oid(data, j)\n        l, j = ber(data, j)\n        \
         tags[tag] = data[j:j + l]\n        j += l\n    i = end\n    \
         alt = lambda t: int.from_bytes(tags[t], 'big') * 19900 / 65535 - 900\n    \
         if 78 in tags:\n        \
         lat = int.from_bytes(tags[23], 'big', signed=True) * 90 / (2**31 - 1)\n        \
         lon = int.from_bytes(tags[24], 'big', signed=True) * 180 / (2**31 - 1)\n        \
         h = alt(78)\n        \
         centres.append((lat, lon, h, N(lat, lon), alt(25) if 25 in tags else None))\n    \
         slat = int.from_bytes(tags[13], 'big', signed=True) * 90 / (2**31 - 1)\n    \
         slon = int.from_bytes(tags[14], 'big', signed=True) * 180 / (2**31 - 1)\n    \
         sensors.append((alt(75), N(slat, slon), alt(15) if 15 in tags else None))\n\
         print(json.dumps({{'corners': corners, 'centres': centres, 'sensors': sensors}}))\n"
    );
    let out = Command::new("python3").args(["-c", &script]).arg(&gj).arg(&kl).output().unwrap();
    assert!(out.status.success(), "python: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let check = |name: &str, tol_m: f64| {
        let pts = v[name].as_array().unwrap();
        let mut worst = 0.0f64;
        for p in pts {
            let (h, n) = (p[2].as_f64().unwrap(), p[3].as_f64().unwrap());
            assert!(
                (h - (n + TIDE_M)).abs() < tol_m,
                "{name} {p}: h {h} vs N + tide {}",
                n + TIDE_M
            );
            assert!((h - 50.0).abs() > 40.0, "{name} {p}: on the old constant height");
            worst = worst.max((h - (n + TIDE_M)).abs());
        }
        eprintln!("{} {name}: max |h − (N_PROJ + tide)| {worst:.2e} m", pts.len());
        pts.len()
    };
    // Every one of the ≥ 40 EOs has a footprint (the crane camera looks down) and a centre.
    assert!(check("corners", 2e-3) >= 4 * 40);
    assert!(check("centres", 0.16) >= 40);
    // The MSL tags from the configured grid (podsim's POS logs no undulation, so before the
    // grid was used they were absent): tag 25, the frame centre's elevation above MSL, is the
    // tide (the centre is on geoid + tide); tag 15, the sensor's true altitude, is its HAE
    // (tag 75) less PROJ's N at tags 13/14. Tags 15, 25 and 75 step 0.304 m: half a step each.
    let mut worst = [0.0f64; 2];
    for c in v["centres"].as_array().unwrap() {
        let msl = c[4].as_f64().unwrap_or_else(|| panic!("no tag 25 in a packet with tag 78: {c}"));
        assert!((msl - TIDE_M).abs() < 0.16, "tag 25 {msl} m vs the tide {TIDE_M} m");
        worst[0] = worst[0].max((msl - TIDE_M).abs());
    }
    let sensors = v["sensors"].as_array().unwrap();
    assert!(sensors.len() >= 40);
    for p in sensors {
        let (hae, n) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        let msl = p[2].as_f64().unwrap_or_else(|| panic!("no tag 15: {p}"));
        assert!((msl - (hae - n)).abs() < 0.31, "tag 15 {msl} vs HAE {hae} − N {n}");
        worst[1] = worst[1].max((msl - (hae - n)).abs());
    }
    eprintln!(
        "KLV MSL tags from the grid: tag 25 − tide max {:.3} m, tag 15 − (tag 75 − N_PROJ) max \
         {:.3} m ({} packets)",
        worst[0],
        worst[1],
        sensors.len()
    );
}

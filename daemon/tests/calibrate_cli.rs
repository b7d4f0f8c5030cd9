//! End to end calibration (issue 7): podsim's `tower-crane-uncalibrated` (true mounting and
//! camera differ from the integrator's `[nominal]` by boresight 0.1°/axis, lever arm 5 cm/axis,
//! encoder zero offsets, focal length −0.3 %, principal point and distortion) is emitted for
//! 60 s; the built `podctl calibrate` runs on the folder (podd's own fusion of the raw streams
//! gives the exposures) with a third of the 99 control points as control and the rest as check
//! points; then `podd --replay … --calibration` is run.
//!
//! Truth comes from the scenario file (podsim's `[mounting]`/`[camera]`), never from the code
//! under test. The error-free reference is the same emitted streams (same seed) with the
//! `[nominal]` table removed, i.e. podd told the true values.
#![allow(clippy::unwrap_used)]

mod calib_truth;

use std::path::{Path, PathBuf};
use std::process::Command;

use calib_truth::truth;
use podsim::scenario::Scenario;
use serde_json::Value;

const SECONDS: i64 = 60;

/// `podctl calibrate` on every exposure (1500 in 60 s). podsim's POS errors are Gauss–Markov
/// (τ 60–100 s); podctl takes the correlation times from the folder's scenario.toml, so calib's
/// covariance is the true one of its estimator under correlated POS errors (with white POS
/// errors assumed, the boresight roll and focal length land at ≈ 4σ on all exposures).
fn podctl_calibrate(dir: &Path, observations: &Path, out: &Path, report: &Path) -> Value {
    podctl_calibrate_with(dir, observations, out, report, &[])
}

fn podctl_calibrate_with(
    dir: &Path,
    observations: &Path,
    out: &Path,
    report: &Path,
    extra: &[&str],
) -> Value {
    let truth = dir.join("truth");
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .arg("calibrate")
        .arg("--data")
        .arg(dir)
        .arg("--control-points")
        .arg(truth.join("control_points.csv"))
        .arg("--observations")
        .arg(observations)
        .args(["--check-points", "66"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .arg("--report")
        .arg(report)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    eprintln!("{stderr}");
    assert!(o.status.success(), "podctl calibrate failed: {stderr}");
    for f in ["calibration.toml", "report.json", "report.txt"].into_iter().chain(calib::plot::FILES)
    {
        let p = report.join(f);
        assert!(std::fs::metadata(&p).is_ok_and(|m| m.len() > 100), "{} missing", p.display());
    }
    assert!(std::fs::read_to_string(out).unwrap().contains("[chain]"));
    serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap()).unwrap()
}

fn podd_replay(dir: &Path, calibration: Option<&Path>, report: &Path) -> Value {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_podd"));
    cmd.arg("--replay").arg(dir).arg("--report").arg(report);
    if let Some(c) = calibration {
        cmd.arg("--calibration").arg(c);
    }
    let o = cmd.output().unwrap();
    eprintln!("{}", String::from_utf8_lossy(&o.stdout));
    assert!(o.status.success(), "podd failed: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(report).unwrap()).unwrap()
}

fn param<'a>(cal: &'a Value, name: &str) -> &'a Value {
    cal["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("no parameter {name}"))
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

/// A copy of the folder (symlinks to the streams) whose scenario.toml has no `[nominal]`.
fn error_free_copy(dir: &Path, scenario: &Scenario, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        if e.file_name() != "scenario.toml" {
            std::os::unix::fs::symlink(e.path(), to.join(e.file_name())).unwrap();
        }
    }
    let mut s = scenario.clone();
    s.nominal = None;
    std::fs::write(to.join("scenario.toml"), toml::to_string(&s).unwrap()).unwrap();
}

#[test]
fn podctl_calibrate_recovers_injected_errors_and_podd_gets_back_its_accuracy() {
    let tmp = tempfile::tempdir().unwrap();
    let rig: PathBuf = tmp.path().join("rig");
    let scenario = Scenario::load("tower-crane-uncalibrated").unwrap();
    assert!(scenario.nominal.is_some());
    podsim::emit::emit(podsim::world::World::new(scenario.clone()), SECONDS * 1_000_000_000, &rig)
        .unwrap();
    let reference = tmp.path().join("error-free");
    error_free_copy(&rig, &scenario, &reference);

    // Calibrate.
    let obs = rig.join("truth").join("observations.csv");
    let calib_toml = tmp.path().join("calib.toml");
    let cal = podctl_calibrate(&rig, &obs, &calib_toml, &tmp.path().join("report"));
    assert!(cal["blunders"].as_array().unwrap().is_empty(), "false blunders {}", cal["blunders"]);

    let truth = truth(&scenario);
    for (name, t) in truth {
        let p = param(&cal, name);
        let (init, v, s) = (f(&p["initial"]), f(&p["value"]), f(&p["sigma"]));
        let z = (v - t) / s;
        eprintln!(
            "{name:22} initial {init:>12.6} estimate {v:>12.6} ± {s:>9.6} truth {t:>12.6} z {z:+.2}"
        );
        assert!(z.abs() < 3.0, "{name}: {v} ± {s} vs truth {t} ({z:+.2}σ)");
        assert!(s > 0.0 && s.is_finite());
    }
    // The injected errors were significant: the nominal values are far outside 3σ.
    for name in ["boresight_roll", "lever_arm_x", "azimuth_zero_offset", "focal_length", "k1"] {
        let p = param(&cal, name);
        let t = truth.iter().find(|x| x.0 == name).unwrap().1;
        assert!((f(&p["initial"]) - t).abs() > 2.0 * f(&p["sigma"]), "{name} not injected");
    }

    // Check points (not in the adjustment), calib's Table 1 by forward intersection.
    let before = f(&cal["check_before"]["plane"]["rmse_m"]);
    let after = f(&cal["check"]["plane"]["rmse_m"]);
    let after_h = f(&cal["check"]["height"]["rmse_m"]);
    let ref_cal = podctl_calibrate(
        &reference,
        &obs,
        &tmp.path().join("ref.toml"),
        &tmp.path().join("ref-report"),
    );
    let ideal = f(&ref_cal["check_before"]["plane"]["rmse_m"]);
    let ideal_h = f(&ref_cal["check_before"]["height"]["rmse_m"]);
    eprintln!(
        "check points plane RMSE: before {before:.4}, after {after:.4}, error-free {ideal:.4}; \
         height after {after_h:.4}, error-free {ideal_h:.4}"
    );
    assert!(before >= 0.07, "before {before}");
    assert!(after <= 1.1 * ideal, "after {after} vs error-free {ideal}");
    // Height by intersection on the calibration flight follows that flight's POS down bias,
    // which the calibrated lever arm / focal length absorb only in part (measured 0.9–1.2× the
    // error-free run's over seeds): a looser bound than the plane's.
    assert!(after_h <= 1.5 * ideal_h, "height after {after_h} vs error-free {ideal_h}");

    // podd with the calibration: the Table 1 radial RMSE of every located observation.
    let uncal = podd_replay(&rig, None, &tmp.path().join("uncal.json"));
    let calibrated = podd_replay(&rig, Some(&calib_toml), &tmp.path().join("cal.json"));
    let error_free = podd_replay(&reference, None, &tmp.path().join("ref.json"));
    let r = |v: &Value| f(&v["rmse_plane_m"]);
    eprintln!(
        "podd plane radial RMSE: uncalibrated {:.4}, calibrated {:.4}, error-free {:.4}",
        r(&uncal),
        r(&calibrated),
        r(&error_free)
    );
    // How honest podd's σ is with the calibration's σ (printed; the mounting's correlations
    // from the calibration enter the EO covariance, see `georef::chain::ChainSigmas`).
    eprintln!(
        "podd with the calibration: predicted plane RMSE {:.4} m, NEES {:.2} (2 = honest)",
        f(&calibrated["predicted_rmse_plane_m"]),
        f(&calibrated["nees_mean"])
    );
    assert!(r(&uncal) >= 0.07, "uncalibrated {}", r(&uncal));
    assert!(r(&calibrated) <= 1.1 * r(&error_free), "calibrated {}", r(&calibrated));
    assert_eq!(calibrated["observations"], error_free["observations"]);

    // A blunder injected into the observations is found, excluded and reported.
    let used =
        &cal["residuals"].as_array().unwrap()[cal["residuals"].as_array().unwrap().len() / 2];
    let (bexp, bpt) = (used["exposure"].as_u64().unwrap(), used["point_id"].as_str().unwrap());
    let text = std::fs::read_to_string(&obs).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let head: Vec<&str> = lines[0].split(',').collect();
    let (ce, cp, cu, cv) = (
        head.iter().position(|h| *h == "exposure").unwrap(),
        head.iter().position(|h| *h == "point_id").unwrap(),
        head.iter().position(|h| *h == "u_obs_px").unwrap(),
        head.iter().position(|h| *h == "v_obs_px").unwrap(),
    );
    let mut hit = 0;
    for l in lines.iter_mut().skip(1) {
        let mut cols: Vec<String> = l.split(',').map(str::to_string).collect();
        if cols[ce] == bexp.to_string() && cols[cp] == bpt {
            cols[cu] = format!("{}", cols[cu].parse::<f64>().unwrap() + 9.0);
            cols[cv] = format!("{}", cols[cv].parse::<f64>().unwrap() - 6.0);
            *l = cols.join(",");
            hit += 1;
        }
    }
    assert_eq!(hit, 1);
    let bad_obs = tmp.path().join("observations-blunder.csv");
    std::fs::write(&bad_obs, lines.join("\n") + "\n").unwrap();
    let with_blunder = podctl_calibrate(
        &rig,
        &bad_obs,
        &tmp.path().join("calib-b.toml"),
        &tmp.path().join("report-b"),
    );
    let blunders = with_blunder["blunders"].as_array().unwrap();
    assert_eq!(blunders.len(), 1, "{blunders:?}");
    assert_eq!(blunders[0]["exposure"].as_u64(), Some(bexp));
    assert_eq!(blunders[0]["point_id"].as_str(), Some(bpt));
    let txt = std::fs::read_to_string(tmp.path().join("report-b").join("report.txt")).unwrap();
    assert!(txt.contains(&format!("exposure {bexp} point {bpt}")), "{txt}");
    // With the blunder excluded the result is the clean one.
    for (name, _) in truth {
        let (a, b) = (param(&cal, name), param(&with_blunder, name));
        assert!(
            (f(&a["value"]) - f(&b["value"])).abs() < 0.2 * f(&a["sigma"]),
            "{name}: {} vs {}",
            a["value"],
            b["value"]
        );
    }
}

/// With the POS errors made negligible (σ 0.0002 m / 0.0002°, so the POS error model cannot
/// matter) every exposure is used and every parameter is recovered within 3σ of the truth with
/// σ of a few thousandths of a degree and about a millimetre: the chain, pixel and encoder
/// conventions through podd's fusion and calib agree with podsim's.
#[test]
fn with_a_near_perfect_pos_every_exposure_recovers_the_truth_within_3_sigma() {
    let tmp = tempfile::tempdir().unwrap();
    let rig: PathBuf = tmp.path().join("rig");
    let mut scenario = Scenario::load("tower-crane-uncalibrated").unwrap();
    let e = &mut scenario.pos.errors;
    for g in [&mut e.north_m, &mut e.east_m, &mut e.down_m] {
        g.sigma = 0.0002;
    }
    for g in [&mut e.roll_deg, &mut e.pitch_deg, &mut e.heading_deg] {
        g.sigma = 0.0002;
    }
    podsim::emit::emit(podsim::world::World::new(scenario.clone()), SECONDS * 1_000_000_000, &rig)
        .unwrap();
    let obs = rig.join("truth").join("observations.csv");
    let cal = podctl_calibrate_with(
        &rig,
        &obs,
        &tmp.path().join("calib.toml"),
        &tmp.path().join("report"),
        &[],
    );
    assert!(f(&cal["image_observations_used"]) > 10_000.0);
    for (name, t) in truth(&scenario) {
        let p = param(&cal, name);
        let (v, s) = (f(&p["value"]), f(&p["sigma"]));
        let z = (v - t) / s;
        eprintln!("{name:22} estimate {v:>12.6} ± {s:>9.6} truth {t:>12.6} z {z:+.2}");
        assert!(z.abs() < 3.0, "{name}: {v} ± {s} vs truth {t} ({z:+.2}σ)");
    }
    for (name, max_sigma) in
        [("boresight_roll", 0.003), ("lever_arm_x", 0.003), ("azimuth_zero_offset", 0.002)]
    {
        let s = f(&param(&cal, name)["sigma"]);
        assert!(s < max_sigma, "{name} σ {s}");
    }
}

/// Normalised errors `(estimate − truth)/σ` of every parameter over `seeds` runs of 60 s
/// (seeds `base`, `base + 1`, …), with podctl's defaults plus `extra`.
/// `CALIB_PODSIM_PERFECT_POS=1` makes the POS errors negligible (σ 0.0002 m / 0.0002°).
/// With `ratios`, also podd's plane RMSE on each flight with its own calibration over the
/// error-free run's (same streams, podd told the true system), and with the previous seed's
/// calibration (a flight with another POS bias) over the same.
fn seeds_z(
    seeds: u64,
    base: u64,
    extra: &[&str],
    mut ratios: Option<&mut (Vec<f64>, Vec<f64>)>,
) -> Vec<(String, f64)> {
    let tmp = tempfile::tempdir().unwrap();
    let mut z = Vec::new();
    for seed in 0..seeds {
        let mut scenario = Scenario::load("tower-crane-uncalibrated").unwrap();
        scenario.seed = base + seed;
        if std::env::var_os("CALIB_PODSIM_PERFECT_POS").is_some() {
            let e = &mut scenario.pos.errors;
            for g in [&mut e.north_m, &mut e.east_m, &mut e.down_m] {
                g.sigma = 0.0002;
            }
            for g in [&mut e.roll_deg, &mut e.pitch_deg, &mut e.heading_deg] {
                g.sigma = 0.0002;
            }
        }
        let rig = tmp.path().join(format!("rig{seed}"));
        podsim::emit::emit(
            podsim::world::World::new(scenario.clone()),
            SECONDS * 1_000_000_000,
            &rig,
        )
        .unwrap();
        let obs = rig.join("truth").join("observations.csv");
        let cal = podctl_calibrate_with(
            &rig,
            &obs,
            &tmp.path().join(format!("c{seed}.toml")),
            &tmp.path().join(format!("r{seed}")),
            extra,
        );
        for (name, t) in truth(&scenario) {
            let p = param(&cal, name);
            z.push((name.to_string(), (f(&p["value"]) - t) / f(&p["sigma"])));
        }
        if let Some(r) = ratios.as_mut() {
            let reference = tmp.path().join(format!("ef{seed}"));
            error_free_copy(&rig, &scenario, &reference);
            let e = f(&podd_replay(&reference, None, &tmp.path().join("e.json"))["rmse_plane_m"]);
            let with = |c: &Path| {
                f(&podd_replay(&rig, Some(c), &tmp.path().join("c.json"))["rmse_plane_m"])
            };
            r.0.push(with(&tmp.path().join(format!("c{seed}.toml"))) / e);
            if seed > 0 {
                // The previous seed's calibration on this flight: another POS bias.
                r.1.push(with(&tmp.path().join(format!("c{}.toml", seed - 1))) / e);
            }
            std::fs::remove_dir_all(&reference).unwrap();
        }
        std::fs::remove_dir_all(&rig).unwrap();
    }
    z
}

/// Mean z² of the parameter `name` (all parameters with `None`).
fn mean_z2(v: &[(String, f64)], name: Option<&str>) -> f64 {
    let s: Vec<f64> =
        v.iter().filter(|(n, _)| name.is_none_or(|x| x == n)).map(|x| x.1 * x.1).collect();
    s.iter().sum::<f64>() / s.len() as f64
}

fn print_z(z: &[(String, f64)]) {
    for (name, _) in truth(&Scenario::load("tower-crane-uncalibrated").unwrap()) {
        let v: Vec<f64> = z.iter().filter(|x| x.0 == name).map(|x| x.1).collect();
        eprintln!(
            "{name:22} mean z² {:.2} (mean z {:+.2}, max |z| {:.2})",
            mean_z2(z, Some(name)),
            v.iter().sum::<f64>() / v.len() as f64,
            v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
        );
    }
}

/// Seeds of the suite's σ-honesty test (the mean of z² over 14 parameters × 16 seeds has a
/// sampling σ of ≈ 0.1 — the parameters are correlated — against the ±0.2 band).
const SUITE_SEEDS: u64 = 16;

/// σ honesty (issue 7: "across many seeds the normalised errors have unit variance (±20 %)"),
/// in the test suite: 16 seeds × 14 parameters with podctl's defaults (Gauss–Markov POS model,
/// image variance component, `--drift auto`). The longer study below runs 24 seeds and the
/// white model too. On every seed podd with the calibration is within 10 % of (or better
/// than) the error-free run on the calibration flight.
#[test]
fn sigma_is_honest_and_accuracy_returns_across_seeds() {
    let mut ratios = (Vec::new(), Vec::new());
    let z = seeds_z(SUITE_SEEDS, 500, &[], Some(&mut ratios));
    print_z(&z);
    let m = mean_z2(&z, None);
    let (own, other) = ratios;
    let mean_other = other.iter().sum::<f64>() / other.len() as f64;
    eprintln!(
        "{SUITE_SEEDS} seeds: mean z² {m:.3}; podd plane RMSE / error-free run's, calibration \
         flight {own:.3?}, another flight {other:.3?} (mean {mean_other:.3})"
    );
    assert!((0.8..1.2).contains(&m), "mean z² {m}");
    assert!(z.iter().all(|x| x.1.abs() < 4.5), "a |z| ≥ 4.5: {z:?}");
    assert!(own.iter().all(|r| *r <= 1.1), "calibrated / error-free {own:?}");
    // On another flight the calibration flight's POS bias (in the mounting) adds to this
    // flight's: the error-free run's RMSE × up to √2 on average, not the uncalibrated 10×.
    assert!(mean_other < 1.6, "another flight: {other:?}");
}

/// Seeds study (issue 7, run on demand: `cargo test --release -p podd --test calibrate_cli --
/// --ignored --nocapture`, `CALIB_PODSIM_SEEDS` seeds, default 24, ≈ 7 min): every
/// parameter's normalised error on all 1500 exposures of a 60 s run, with podctl's default
/// Gauss–Markov POS model and with `--pos-correlation-time 0` (white).
/// `CALIB_PODSIM_SEED_BASE` the first seed (100).
///
/// Measured, mean z² over the 14 parameters (GM model / white), seeds 100–123, `--drift auto`:
/// 0.946 / 3.66 (with `--drift constant-and-linear`: 1.064 / 3.50; before the image variance
/// component replaced the global σ₀ scaling: 1.29). The global a posteriori σ₀ is ≈ 0.9 with
/// the drift terms because they soak up most of the slowly varying POS error; scaling the
/// Gauss–Markov sandwich by σ₀² made it overconfident by ≈ 1.2.
#[test]
#[ignore = "seeds study: minutes"]
fn seeds_study_normalised_errors_gauss_markov_vs_white() {
    let seeds: u64 =
        std::env::var("CALIB_PODSIM_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(24);
    let base: u64 =
        std::env::var("CALIB_PODSIM_SEED_BASE").ok().and_then(|s| s.parse().ok()).unwrap_or(100);
    let extra: Vec<String> = std::env::var("CALIB_PODCTL_ARGS")
        .map(|s| s.split_whitespace().map(str::to_string).collect())
        .unwrap_or_default();
    let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
    let gm = seeds_z(seeds, base, &extra, None);
    eprintln!("Gauss–Markov POS model:");
    print_z(&gm);
    let mut white_args = extra.clone();
    white_args.extend(["--pos-correlation-time", "0"]);
    let white = seeds_z(seeds, base, &white_args, None);
    eprintln!("white POS model:");
    print_z(&white);
    let (g, w) = (mean_z2(&gm, None), mean_z2(&white, None));
    eprintln!("{seeds} seeds: mean z² GM {g:.3}, white {w:.3}");
    assert!((0.8..1.2).contains(&g), "GM model mean z² {g}");
    assert!(w > 2.0 * g, "white {w} vs GM {g}");
}

/// The same survey in UTM grid coordinates (converted by PROJ through pyproj, from
/// requirements-test.txt) with `--cp-system utm:50N` gives the same calibration as in geodetic
/// coordinates (the check-point choice included); bad `--cp-system`, `--fix` values are
/// errors that name the flag.
#[test]
fn control_points_in_a_utm_grid_give_the_same_calibration() {
    let tmp = tempfile::tempdir().unwrap();
    let rig = tmp.path().join("rig");
    let scenario = Scenario::load("tower-crane-uncalibrated").unwrap();
    podsim::emit::emit(podsim::world::World::new(scenario), 20 * 1_000_000_000, &rig).unwrap();
    let truth_dir = rig.join("truth");
    let utm = tmp.path().join("cp_utm.csv");
    let script = "import csv, sys, pyproj\n\
                  t = pyproj.Transformer.from_pipeline('+proj=pipeline +step +proj=utm +zone=50 +ellps=WGS84')\n\
                  out = open(sys.argv[2], 'w')\n\
                  out.write('id,northing_m,easting_m,h_m\\n')\n\
                  for r in csv.DictReader(open(sys.argv[1])):\n\
                  \x20   e, n, h = t.transform(float(r['lon_deg']), float(r['lat_deg']), float(r['h_m']))\n\
                  \x20   out.write(f\"{r['id']},{n:.5f},{e:.5f},{h:.5f}\\n\")\n";
    let o = Command::new("python3")
        .args(["-c", script])
        .arg(truth_dir.join("control_points.csv"))
        .arg(&utm)
        .output()
        .unwrap();
    assert!(o.status.success(), "pyproj: {}", String::from_utf8_lossy(&o.stderr));
    let obs = truth_dir.join("observations.csv");
    let geo = podctl_calibrate(&rig, &obs, &tmp.path().join("g.toml"), &tmp.path().join("g"));
    let run = |extra: &[&str], name: &str| {
        Command::new(env!("CARGO_BIN_EXE_podctl"))
            .arg("calibrate")
            .arg("--data")
            .arg(&rig)
            .arg("--control-points")
            .arg(&utm)
            .arg("--observations")
            .arg(&obs)
            .args(["--check-points", "66"])
            .args(extra)
            .arg("--out")
            .arg(tmp.path().join(format!("{name}.toml")))
            .arg("--report")
            .arg(tmp.path().join(name))
            .output()
            .unwrap()
    };
    let o = run(&["--cp-system", "utm:50N"], "u");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let grid: Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("u/report.json")).unwrap())
            .unwrap();
    for (name, _) in truth(&Scenario::load("tower-crane-uncalibrated").unwrap()) {
        let (a, b) = (param(&geo, name), param(&grid, name));
        let d = (f(&a["value"]) - f(&b["value"])).abs() / f(&a["sigma"]);
        assert!(d < 0.01, "{name}: geodetic {} vs UTM {} ({d} σ)", a["value"], b["value"]);
    }
    for (extra, needle) in [
        (&["--cp-system", "utm:50"][..], "N or S"),
        (&["--cp-system", "utm:50N", "--cp-to-wgs84", "1,2,3"][..], "tx,ty,tz"),
        (&["--cp-system", "utm:50N", "--fix", "k9"][..], "--fix k9"),
    ] {
        let o = run(extra, "bad");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(needle), "{extra:?}: {err}");
    }
}

/// The fixed-nadir tower crane cannot separate boresight, encoder zero and lever arm (the
/// camera always looks straight down along one gimbal axis): with the principal point and
/// one lever-arm axis fixed the normal equations are no longer exactly singular, the
/// adjustment "converges" to correlations beyond ±1, and podctl must refuse: exit non-zero,
/// name the parameters and what would separate them, and write no calibration file anywhere.
/// podd must refuse such a file too.
#[test]
fn an_ill_posed_calibration_is_refused_and_no_file_is_written() {
    let scenario = Scenario::load("tower-crane").unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rig");
    podsim::emit::emit(podsim::world::World::new(scenario), SECONDS * 1_000_000_000, &dir).unwrap();
    let truth = dir.join("truth");
    let (out, report) = (tmp.path().join("calib.toml"), tmp.path().join("report"));
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .arg("calibrate")
        .arg("--data")
        .arg(&dir)
        .arg("--control-points")
        .arg(truth.join("control_points.csv"))
        .arg("--observations")
        .arg(truth.join("observations.csv"))
        .args(["--check-points", "66", "--fix", "principal_point,lever_arm_y"])
        .arg("--out")
        .arg(&out)
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    eprintln!("{stderr}");
    assert!(!o.status.success(), "an ill-posed calibration exited 0");
    assert!(stderr.contains("does not determine"), "{stderr}");
    for name in ["boresight_roll", "azimuth_zero_offset"] {
        assert!(stderr.contains(name), "{name} not named: {stderr}");
    }
    assert!(stderr.contains("vary the gimbal elevation"), "no advice: {stderr}");
    assert!(!out.exists() && !report.join("calibration.toml").exists(), "a calibration file");
    assert!(report.join("report.txt").exists(), "the report is still written");

    // A calibration file with the values such a run produced is refused by podd by key.
    let bad = calib::output::CalibrationFile {
        chain: georef::chain::ChainConfig {
            boresight_rpy_deg: [17_183.359_463, 0.0, 0.0],
            ..Default::default()
        },
        camera: georef::camera::CameraConfig {
            image_width_px: 1920,
            image_height_px: 1080,
            pixel_pitch_um: None,
            focal_length_mm: None,
            focal_length_px: Some(3000.0),
            principal_point_offset_px: [0.0; 2],
            distortion: Default::default(),
            sigma: Default::default(),
        },
        sigma: Default::default(),
        lens: None,
    };
    let path = tmp.path().join("bad.toml");
    std::fs::write(&path, bad.to_toml().unwrap()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_podd"))
        .args(["--replay"])
        .arg(&dir)
        .arg("--calibration")
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "podd used an ill-posed calibration");
    assert!(stderr.contains("boresight_rpy_deg"), "{stderr}");
}

/// The end effect of the consider treatment (issue 12 item 4): the lever arm z is held fixed
/// (`--fix lever_arm_z`, "measured with a tape") at the integrator's nominal 0.20 m while
/// podsim's truth is 0.25 m — 0.8σ of the scenario's stated 0.06 m tolerance. Each seed's
/// calibration is flown on the next seed's flight (another POS bias, the same mis-set lever
/// arm) and podd's located points are compared with podsim's truth: with the consider
/// covariance (the default: the fixed lever arm's prior σ enters the calibration's σ and
/// correlations, and podd's mounting covariance takes them as a whole) the pooled NEES of the
/// located points covers the error. podd takes the interior orientation as independent of
/// the mounting, so the lever arm z's anti-correlation with the focal length (which absorbs
/// most of its error) is lost there and podd's σ are cautious: measured over seeds 800–802,
/// pooled NEES 0.75 (predicted plane RMSE 0.115 m, realised 0.057 m); with the fixed value
/// taken as exact (`--fixed-exact`, the covariance before) NEES 1.58 (0.067 m vs 0.057 m) —
/// on this flight the 5 cm lever arm error is small against the POS's own error, which is why
/// the over-confidence of the plain covariance is tested on the parameters themselves
/// (`calib/tests/consider.rs`).
#[test]
fn a_mis_set_fixed_lever_arm_is_covered_by_podds_sigma_with_the_consider_covariance() {
    let seeds: u64 =
        std::env::var("CALIB_CONSIDER_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(3);
    let tmp = tempfile::tempdir().unwrap();
    let mut rigs = Vec::new();
    for seed in 0..seeds {
        let mut scenario = Scenario::load("tower-crane-uncalibrated").unwrap();
        scenario.seed = 800 + seed;
        let n = scenario.nominal.as_ref().unwrap();
        assert!((n.lever_arm_m.unwrap()[2] - scenario.mounting.lever_arm_m[2]).abs() > 0.04);
        let rig = tmp.path().join(format!("rig{seed}"));
        podsim::emit::emit(
            podsim::world::World::new(scenario.clone()),
            SECONDS * 1_000_000_000,
            &rig,
        )
        .unwrap();
        rigs.push(rig);
    }
    // (NEES, predicted plane RMSE², realised plane RMSE²) per replay, consider / exact.
    let mut consider = Vec::new();
    let mut exact = Vec::new();
    for (k, rig) in rigs.iter().enumerate() {
        let obs = rig.join("truth").join("observations.csv");
        let flight = &rigs[(k + 1) % rigs.len()];
        for (extra, out) in [
            (&["--fix", "lever_arm_z"][..], &mut consider),
            (&["--fix", "lever_arm_z", "--fixed-exact"][..], &mut exact),
        ] {
            let name = format!("{k}{}", extra.len());
            let toml = tmp.path().join(format!("c{name}.toml"));
            let cal = podctl_calibrate_with(
                rig,
                &obs,
                &toml,
                &tmp.path().join(format!("r{name}")),
                extra,
            );
            let text = std::fs::read_to_string(&toml).unwrap();
            if extra.len() == 2 {
                let lz = param(&cal, "lever_arm_z");
                assert_eq!(lz["fixed"], true, "{lz}");
                assert!((f(&lz["sigma"]) - 0.06).abs() < 1e-12, "{lz}");
                assert!(text.contains("fixed = ["), "{text}");
            } else {
                assert!(!text.contains("fixed = ["), "{text}");
            }
            let r = podd_replay(flight, Some(&toml), &tmp.path().join(format!("p{name}.json")));
            let v = (
                f(&r["nees_mean"]),
                f(&r["predicted_rmse_plane_m"]).powi(2),
                f(&r["rmse_plane_m"]).powi(2),
            );
            eprintln!(
                "calibration of seed {k} on flight {}{}: NEES {:.2}, predicted plane RMSE {:.4} \
                 m, realised {:.4} m",
                (k + 1) % rigs.len(),
                if extra.len() == 2 { " (consider)" } else { " (fixed exact)" },
                v.0,
                v.1.sqrt(),
                v.2.sqrt()
            );
            out.push(v);
        }
    }
    let pooled = |v: &[(f64, f64, f64)]| {
        let n = v.len() as f64;
        (
            v.iter().map(|x| x.0).sum::<f64>() / n,
            (v.iter().map(|x| x.1).sum::<f64>() / n).sqrt(),
            (v.iter().map(|x| x.2).sum::<f64>() / n).sqrt(),
        )
    };
    let (nc, pc, rc) = pooled(&consider);
    let (ne, pe, re) = pooled(&exact);
    eprintln!(
        "{seeds} seeds, pooled: consider NEES {nc:.2}, predicted {pc:.4} m vs realised {rc:.4} m; \
         fixed exact NEES {ne:.2}, predicted {pe:.4} m vs realised {re:.4} m (2 dof: NEES 2 = honest)"
    );
    // Covered: the pooled NEES (2 dof) at most 2 + 20 %, the predicted RMSE at least the
    // realised one.
    assert!(nc <= 2.4 && pc >= rc, "consider: NEES {nc}, predicted {pc} vs realised {rc}");
    // The fixed lever arm's prior reaches podd's σ (it is not the σ without it).
    assert!(pc > 1.2 * pe, "consider predicted {pc} vs fixed-exact {pe}");
}

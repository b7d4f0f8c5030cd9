//! `podctl calibrate`: self-calibrating bundle adjustment from a `podsim emit` folder (or any
//! folder in its layout) or a podd daemon recording (see [`recording`]) and
//! control-point observations → a calibration file podd reads and a report (JSON, text with
//! the paper's Table 1 on check points, residual plots as SVG and PNG: see [`calib::plot`]).
//!
//! The exposures are podd's own: the folder's raw streams (POS bytes, CAN log, PPS edges) run
//! through podd's decode → ingest → fusion pipeline with the *nominal* configuration, and every
//! non-degraded EO gives one adjustment exposure (the POS solution interpolated at mid-exposure
//! as reported, its σ from podd's covariance, the gimbal angles podd used).
//!
//! The nominal system (starting chain and camera, and the rest of the rig configuration) comes
//! from the folder's `scenario.toml` through `PipelineConfig::from_scenario` — its `[nominal]` table
//! where present, which is what the integrator believes; `--initial FILE` (a TOML with `[chain]`
//! and `[camera]`, or an earlier calibration file) replaces the chain and camera.
//!
//! Exposure ids: observation files refer to the camera's frame numbers; podd numbers the
//! frames it fuses from the first strobe on, counting gaps of missing strobes (the same numbers
//! as podsim's frame counter for a `podsim emit` folder), and that number is the id. For a
//! recording the id is mapped onto the camera's counter (see [`recording`]);
//! the report folder's `exposures.csv` lists every EO's id and podd frame.
//!
//! Output: the report (report.txt's text, or with `--json` one JSON object) on standard
//! output; progress and the list of files written on standard error.
//!
//! `--zoom`: a zoom camera's flight with the lens held at several zoom positions
//! ([`calib::zoom`]). Each EO's zoom position is the one podd gave it (its `interior`), the
//! zoom rate the change of position to its neighbouring EOs; exposures while the lens moves or
//! away from every held step are left out and counted. The mounting is shared, the interior
//! orientation is per step, starting from the configuration's lens table (`--initial FILE`
//! with a `[lens]` table replaces it). The calibration file gets `[[lens.node]]` per step with
//! its σ; the report folder adds `zoom.txt` and `zoom.json` (per step: interior ± σ,
//! exposures, observations, correlations, undetermined parameters, check points).

use std::collections::HashSet;
use std::path::PathBuf;

use anyhow::{Context, bail, ensure};
use calib::io::{PixelOrigin, load_control_points, load_observations};
use calib::{CalibInputs, CalibOptions, DriftTerms, GroundPoint, PointRole, calibrate};
use clap::{Args, ValueEnum};
use podd::calibration::exposure_input;

#[cfg(feature = "sim-rig")]
mod folder;
mod fused;
mod recording;

use fused::FusedData;

/// Pixel origin of the observation file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Origin {
    /// podsim's convention for a podsim folder (outer corner), else `centre`.
    Auto,
    /// The outer top-left corner is (0, 0) (podsim).
    Corner,
    /// The centre of the top-left pixel is (0, 0) (georef, podd's locate requests).
    Centre,
}

/// Drift model terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Drift {
    /// `none` when the exposures span less time than the shortest POS correlation time,
    /// `constant-and-linear` otherwise (or with white POS errors).
    Auto,
    /// No drift model.
    None,
    /// Constant offsets.
    Constant,
    /// Linear-in-time rates.
    Linear,
    /// Constant and linear.
    ConstantAndLinear,
}

/// Command-line arguments of `podctl calibrate`.
#[derive(Debug, Args)]
pub(crate) struct CalibrateArgs {
    /// A `podsim emit` folder (POS, GNSS, CAN, PPS streams + scenario.toml), or a podd daemon
    /// recording: an `.mcap` file or a folder of them (configuration from its metadata).
    #[arg(long)]
    pub data: PathBuf,
    /// Surveyed control points: CSV `id,lat_deg,lon_deg,h_m[,sigma_e_m,sigma_n_m,sigma_u_m][,role]`
    /// (WGS84 geodetic, ellipsoidal height).
    #[arg(long)]
    pub control_points: PathBuf,
    /// Image observations: CSV `exposure,point_id,u_px|u_obs_px,v_px|v_obs_px[,sigma_px]`.
    #[arg(long)]
    pub observations: PathBuf,
    /// Check points, not used in the adjustment: a number N (the N points farthest from a
    /// well-spread control set are held out) or a file with one point id per line.
    #[arg(long)]
    pub check_points: Option<String>,
    /// Where to write the calibration file.
    #[arg(long)]
    pub out: PathBuf,
    /// Report folder: report.json, report.txt, calibration.toml, exposures.csv and the residual
    /// plots as SVG and PNG: residual_field (mean residual per 16×9 image cell, colour = RMS),
    /// residual_histograms (u and v with the fitted σ), residual_points (per adjusted point,
    /// coloured by its RMS residual).
    #[arg(long)]
    pub report: PathBuf,
    /// Initial chain and camera (TOML `[chain]`, `[camera]`); default: the folder's scenario, or
    /// the recording's `[geometry]` and `[camera]`. An earlier calibration file's `[sigma]`
    /// are then the prior σ of the parameters held fixed (consider, see `--fix`).
    #[arg(long)]
    pub initial: Option<PathBuf>,
    /// Pixel origin of the observations (`auto`: `corner` for a podsim folder, the daemon's
    /// `centre` for a recording).
    #[arg(long, value_enum, default_value = "auto")]
    pub pixel_origin: Origin,
    /// Pixel σ where the observation file has none (px).
    #[arg(long, default_value_t = 0.5)]
    pub pixel_sigma: f64,
    /// Survey σ per axis where the control-point file has none (m); 0 holds points fixed.
    #[arg(long, default_value_t = 0.005)]
    pub control_sigma: f64,
    /// Drift model of the POS (the paper's eqs. 4–9), one set per flight. `auto`: a flight
    /// shorter than the POS correlation time sees one POS bias (plus a slow wander), which
    /// drift constants cannot tell from the lever arm, boresight and azimuth zero; without
    /// them the mounting absorbs this flight's bias and the Gauss–Markov covariance says so.
    /// Measured on tower-crane-uncalibrated (60 s, τ 60–100 s), without / with the drift terms:
    /// σ honest either way (mean z² 1.00 / 1.06 over seeds); podd's plane RMSE on the
    /// calibration flight 0.42–0.75× / 0.51–1.13× the error-free run's (3 seeds), on the other
    /// flights 0.94–1.94× / 1.11–1.75× (the calibration flight's POS bias stays in the mounting).
    #[arg(long, value_enum, default_value = "auto")]
    pub drift: Drift,
    /// Estimate the drift constants without a prior. By default they are a priori 0 ± the
    /// POS's median reported σ (a POS bias over the flight): with a constant heading a free
    /// position constant cannot be told from the lever arm.
    #[arg(long)]
    pub free_drift_constants: bool,
    /// Use every k-th exposure only (1 = all).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Correlation time τ of the POS errors (s, the POS spec sheet's first-order Gauss–Markov
    /// value): one value for all components or six (north, east, down, roll, pitch, heading),
    /// comma separated; 0 = white. Default for a podsim folder: its scenario.toml's
    /// `[pos.errors]` τ per axis; for a recording: white (it holds no POS error model). The σ
    /// of the result is then the estimator's true one under correlated POS errors (with white
    /// errors assumed it is overconfident when many exposures fall within τ).
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    pub pos_correlation_time: Option<Vec<f64>>,
    /// Recordings: exposure id = podd's frame number + N, instead of the trigger board's
    /// frame counter (or podd's frame number when there is no trigger board).
    #[arg(long, allow_negative_numbers = true)]
    pub frame_offset: Option<i64>,
    /// Coordinate system of the control-point file: `geodetic[:ELLIPSOID]` (columns lat_deg,
    /// lon_deg, h_m), `utm:ZONE{N|S}[:ELLIPSOID]` or `gk3|gk6:ZONE[:prefixed][:ELLIPSOID]`
    /// (columns northing_m, easting_m, h_m); ellipsoids WGS84, GRS80, CGCS2000, BEIJING54
    /// (Krassovsky 1940), XIAN80 (IAG 1975). Heights are ellipsoidal.
    #[arg(long, default_value = "geodetic:WGS84")]
    pub cp_system: String,
    /// Datum shift of the control points' system to WGS84: `tx,ty,tz,rx,ry,rz,ds[,pv|cf]`
    /// (m, arc-seconds, ppm; rotation convention position vector, the default, or coordinate
    /// frame).
    #[arg(long)]
    pub cp_to_wgs84: Option<String>,
    /// Parameters to free in addition to the defaults, comma separated (e.g. `k3` or
    /// `elevation_zero_offset`); names as in the report, `principal_point` for x0 and y0.
    #[arg(long, value_delimiter = ',')]
    pub free: Vec<String>,
    /// Parameters to hold at their initial value, comma separated (e.g. `p1,p2` or
    /// `lever_arm_z` for a lever arm measured by survey). A fixed parameter whose tolerance
    /// the configuration states (the mounting's boresight, lever arm and zero offset σ, the
    /// camera's interior σ; a podsim scenario's `[nominal]` σ) is a consider parameter: its
    /// value stays, its prior σ enters every σ of the result and the calibration file
    /// (`sigma.fixed` names it), as far as the free parameters absorb its error.
    #[arg(long, value_delimiter = ',')]
    pub fix: Vec<String>,
    /// Take the fixed parameters as exact (σ 0), ignoring the configuration's tolerances:
    /// the covariance before the consider treatment, over-confident when a fixed value is off.
    #[arg(long)]
    pub fixed_exact: bool,
    /// A new strip (flight line) starts where consecutive exposures are more than this many
    /// seconds apart (the camera stopped between lines); without it the flight is one strip.
    #[arg(long)]
    pub strip_gap: Option<f64>,
    /// One set of drift terms per strip instead of per flight (the paper's per-strip model).
    #[arg(long)]
    pub drift_per_strip: bool,
    /// Calibrate across zoom steps: one interior orientation per held zoom position, the
    /// mounting shared; writes the `[[lens.node]]` table.
    #[arg(long)]
    pub zoom: bool,
    /// `--zoom`: largest distance of an EO's zoom position from its step, counts.
    #[arg(long, default_value_t = 4.0)]
    pub zoom_tolerance: f64,
    /// `--zoom`: largest zoom rate of an EO taken as held, counts/s.
    #[arg(long, default_value_t = 1.0)]
    pub zoom_max_rate: f64,
    /// `--zoom`: fewest EOs (after `--every`) a held step needs.
    #[arg(long, default_value_t = 5)]
    pub zoom_min_exposures: usize,
    /// Print the report as one JSON object (`"class":"CALIBRATION"`: the files written and
    /// report.json's content) instead of report.txt's text.
    #[arg(long)]
    pub json: bool,
}

/// Prints the report on stdout: report.txt's text, or with `--json` one object holding
/// report.json's content, the calibration file (null when none was written) and the report
/// files.
fn print_report(
    a: &CalibrateArgs,
    cal: &calib::Calibration,
    calibration_file: Option<&std::path::Path>,
    written: &[PathBuf],
) -> anyhow::Result<()> {
    if a.json {
        let report: serde_json::Value = serde_json::from_str(&calib::report::to_json(cal)?)?;
        let obj = serde_json::json!({
            "class": "CALIBRATION",
            "calibration_file": calibration_file.map(|p| p.display().to_string()),
            "report_dir": a.report.display().to_string(),
            "files": written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "report": report,
        });
        podd::outln!("{obj}")?;
    } else {
        podd::out!("{}", calib::report::to_text(cal))?;
    }
    Ok(())
}

/// Strip numbers from gaps between consecutive exposures longer than `gap_s`; returns the
/// number of strips.
fn assign_strips(exposures: &mut [calib::ExposureInput], gap_s: Option<f64>) -> u32 {
    exposures.sort_by_key(|e| e.mid_gps_ns);
    let mut strip = 0u32;
    let mut prev: Option<i64> = None;
    for e in exposures.iter_mut() {
        if let (Some(g), Some(p)) = (gap_s, prev)
            && (e.mid_gps_ns - p) as f64 * 1e-9 > g
        {
            strip += 1;
        }
        e.strip = strip;
        prev = Some(e.mid_gps_ns);
    }
    if exposures.is_empty() { 0 } else { strip + 1 }
}

/// The free-parameter switches from `--free` / `--fix` over calib's defaults.
fn free_params(free: &[String], fix: &[String]) -> anyhow::Result<calib::FreeParams> {
    let mut f = calib::FreeParams::default();
    for (names, on) in [(free, true), (fix, false)] {
        for name in names.iter().map(|n| n.trim()).filter(|n| !n.is_empty()) {
            let slot: &mut bool = match name {
                "boresight_roll" => &mut f.boresight[0],
                "boresight_pitch" => &mut f.boresight[1],
                "boresight_yaw" => &mut f.boresight[2],
                "lever_arm_x" => &mut f.lever_arm[0],
                "lever_arm_y" => &mut f.lever_arm[1],
                "lever_arm_z" => &mut f.lever_arm[2],
                "azimuth_zero_offset" => &mut f.encoder_zero[0],
                "elevation_zero_offset" => &mut f.encoder_zero[1],
                "focal_length" => &mut f.focal_length,
                "principal_point" => &mut f.principal_point,
                "k1" => &mut f.distortion[0],
                "k2" => &mut f.distortion[1],
                "k3" => &mut f.distortion[2],
                "p1" => &mut f.distortion[3],
                "p2" => &mut f.distortion[4],
                other => bail!(
                    "--{} {other}: unknown parameter (boresight_roll|pitch|yaw, \
                     lever_arm_x|y|z, azimuth_zero_offset, elevation_zero_offset, focal_length, \
                     principal_point, k1, k2, k3, p1, p2)",
                    if on { "free" } else { "fix" }
                ),
            };
            *slot = on;
        }
    }
    Ok(f)
}

/// `--drift auto`: no drift terms when the exposures span less than the shortest positive
/// POS correlation time, constant and linear terms otherwise.
fn auto_drift_terms(exposures: &[calib::ExposureInput], tau_s: Option<[f64; 6]>) -> DriftTerms {
    let t = exposures.iter().map(|e| e.mid_gps_ns);
    let span_s = match (t.clone().min(), t.max()) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    let tau_min = tau_s.and_then(|t| t.into_iter().filter(|&x| x > 0.0).reduce(f64::min));
    match tau_min {
        Some(tau) if span_s < tau => DriftTerms::None,
        _ => DriftTerms::ConstantAndLinear,
    }
}

/// A podsim emit folder's data ([`folder::load`]).
#[cfg(feature = "sim-rig")]
fn folder_data(a: &CalibrateArgs) -> anyhow::Result<FusedData> {
    folder::load(&a.data, a.frame_offset, a.pos_correlation_time.as_deref())
}

/// Without the simulated rig podctl cannot read a podsim scenario.
#[cfg(not(feature = "sim-rig"))]
fn folder_data(a: &CalibrateArgs) -> anyhow::Result<FusedData> {
    bail!(
        "{}: a podsim emit folder (scenario.toml); this podctl was built without the `sim-rig` \
         feature and reads daemon recordings only",
        a.data.display()
    )
}

/// Picks `n_check` check points: the complement of a control set chosen by farthest-point
/// sampling (well spread over the field), starting from the point nearest the centroid.
fn spread_check_points(points: &[GroundPoint], n_check: usize) -> HashSet<String> {
    let n_control = points.len().saturating_sub(n_check);
    let mut chosen: Vec<usize> = Vec::with_capacity(n_control);
    if n_control > 0 {
        let c =
            points.iter().map(|p| p.ecef_m).sum::<nalgebra::Vector3<f64>>() / points.len() as f64;
        // Distances compared at 1 cm, ties to the earlier point in the file: the choice must
        // not hang on sub-millimetre differences of the same survey in another grid.
        let cm = |d: f64| (d * 100.0).round() as i64;
        let first =
            (0..points.len()).min_by_key(|&a| (cm((points[a].ecef_m - c).norm()), a)).unwrap_or(0);
        chosen.push(first);
        let mut dist: Vec<f64> =
            points.iter().map(|p| (p.ecef_m - points[first].ecef_m).norm()).collect();
        while chosen.len() < n_control {
            let next = (0..points.len())
                .filter(|i| !chosen.contains(i))
                .max_by_key(|&a| (cm(dist[a]), std::cmp::Reverse(a)))
                .unwrap_or(0);
            chosen.push(next);
            for (i, d) in dist.iter_mut().enumerate() {
                *d = d.min((points[i].ecef_m - points[next].ecef_m).norm());
            }
        }
    }
    (0..points.len()).filter(|i| !chosen.contains(i)).map(|i| points[i].id.clone()).collect()
}

/// Runs `podctl calibrate`.
pub(crate) fn run(a: &CalibrateArgs) -> anyhow::Result<()> {
    ensure!(a.every >= 1, "--every must be ≥ 1");
    let free = free_params(&a.free, &a.fix)?;
    let cp_system =
        calib::crs_spec::parse_coordinate_system(&a.cp_system, a.cp_to_wgs84.as_deref())
            .context("--cp-system / --cp-to-wgs84")?;
    let FusedData {
        mut chain,
        mut camera,
        eos,
        pos_correlation_time_s,
        auto_origin,
        mut prior_sigma,
        mut lens,
    } = if recording::is_recording(&a.data) {
        recording::load(&a.data, a.frame_offset, a.pos_correlation_time.as_deref())?
    } else {
        folder_data(a)?
    };
    if let Some(path) = &a.initial {
        let init = calib::job::load_initial(path)?;
        chain = init.chain;
        camera = init.camera;
        // An earlier calibration's σ are the tolerance of the values it starts from; a TOML
        // with `[chain]` and `[camera]` only states none: the configuration's stay.
        if let Ok(file) = std::fs::read_to_string(path)
            .map_err(|e| e.to_string())
            .and_then(|t| calib::output::CalibrationFile::from_toml(&t).map_err(|e| e.to_string()))
        {
            prior_sigma = podd::calibration::prior_sigmas_of_file(&file);
            if let Some(l) = file.zoom_lens()? {
                lens = Some(l);
            }
        }
    }
    let mut exposures = Vec::with_capacity(eos.len());
    let mut skipped = 0usize;
    for (id, eo) in eos.iter().step_by(a.every) {
        match exposure_input(eo, *id, 0) {
            Some(e) => exposures.push(e),
            None => skipped += 1,
        }
    }
    let origin = match a.pixel_origin {
        Origin::Corner => PixelOrigin::Corner,
        Origin::Centre => PixelOrigin::Centre,
        Origin::Auto => auto_origin,
    };
    let mut observations = load_observations(&a.observations, a.pixel_sigma, origin)?;
    let ids: HashSet<u64> = exposures.iter().map(|e| e.id).collect();
    let n_obs = observations.len();
    observations.retain(|o| ids.contains(&o.exposure));
    let mut points = load_control_points(
        &a.control_points,
        &cp_system,
        [a.control_sigma; 3],
        PointRole::Control,
    )?;
    if let Some(spec) = &a.check_points {
        let check: HashSet<String> = match spec.parse::<usize>() {
            Ok(n) => {
                ensure!(n < points.len(), "--check-points {n}: only {} points", points.len());
                spread_check_points(&points, n)
            }
            Err(_) => std::fs::read_to_string(spec)
                .with_context(|| format!("reading check-point list {spec}"))?
                .lines()
                .map(|l| l.split(',').next().unwrap_or("").trim().to_string())
                .filter(|l| !l.is_empty() && !l.starts_with('#') && l != "id")
                .collect(),
        };
        let known: HashSet<&str> = points.iter().map(|p| p.id.as_str()).collect();
        if let Some(bad) = check.iter().find(|c| !known.contains(c.as_str())) {
            bail!("check point {bad} is not in {}", a.control_points.display());
        }
        for p in &mut points {
            if check.contains(&p.id) {
                p.role = PointRole::Check;
            }
        }
    }
    let n_check = points.iter().filter(|p| p.role == PointRole::Check).count();
    podd::errln!(
        "podctl calibrate: {} exposures from podd's fusion ({} degraded skipped), \
         {} of {} observations, {} control + {} check points, POS errors {}",
        exposures.len(),
        skipped,
        observations.len(),
        n_obs,
        points.len() - n_check,
        n_check,
        match pos_correlation_time_s {
            Some(t) => format!("Gauss–Markov τ {t:?} s"),
            None => "white".to_string(),
        }
    );
    let median = |k: usize| {
        let mut v: Vec<f64> = exposures
            .iter()
            .map(|e| if k < 3 { e.pos_sigma_ned_m[k] } else { e.att_sigma_body_rad[k - 3] })
            .collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let drift_constant_sigma: [f64; 6] = std::array::from_fn(median);
    podd::errln!(
        "podctl calibrate: median POS σ N/E/D {:.4} {:.4} {:.4} m, body x/y/z {:.5} {:.5} {:.5} deg",
        drift_constant_sigma[0],
        drift_constant_sigma[1],
        drift_constant_sigma[2],
        drift_constant_sigma[3].to_degrees(),
        drift_constant_sigma[4].to_degrees(),
        drift_constant_sigma[5].to_degrees()
    );
    if let Some(g) = a.strip_gap {
        ensure!(g.is_finite() && g > 0.0, "--strip-gap must be > 0 s, got {g}");
    }
    let strips = assign_strips(&mut exposures, a.strip_gap);
    if a.strip_gap.is_some() || a.drift_per_strip {
        podd::errln!("podctl calibrate: {strips} strip(s)");
    }
    let auto_drift = auto_drift_terms(&exposures, pos_correlation_time_s);
    if a.drift == Drift::Auto {
        podd::errln!("podctl calibrate: --drift auto: {auto_drift:?}");
    }
    let inputs = CalibInputs { chain, camera, exposures, points, observations };
    let options = CalibOptions {
        free,
        drift: calib::DriftModel {
            terms: match a.drift {
                Drift::Auto => auto_drift,
                Drift::None => DriftTerms::None,
                Drift::Constant => DriftTerms::Constant,
                Drift::Linear => DriftTerms::Linear,
                Drift::ConstantAndLinear => DriftTerms::ConstantAndLinear,
            },
            grouping: if a.drift_per_strip {
                calib::DriftGrouping::PerStrip
            } else {
                calib::DriftGrouping::PerFlight
            },
        },
        drift_constant_sigma: (!a.free_drift_constants).then_some(drift_constant_sigma),
        pos_correlation_time_s,
        prior_sigma: (!a.fixed_exact).then_some(prior_sigma),
        ..CalibOptions::default()
    };
    if a.zoom {
        let lens = lens.ok_or_else(|| {
            anyhow::anyhow!(
                "--zoom: no lens table to start from (the data's configuration has no zoom \
                 camera): give one with --initial FILE ([[lens.node]])"
            )
        })?;
        let zoom = zoom_states(&eos, &ids);
        return run_zoom(a, &inputs, &zoom, &lens, &options, &eos, &ids);
    }
    let spinner = crate::progress::spinner("bundle adjustment");
    let cal = calibrate(&inputs, &options);
    spinner.finish_and_clear();
    let cal = cal.map_err(refusal)?;
    let mut written = calib::job::write_outputs(&cal, &a.report)?;
    written.push(recording::write_exposure_ids(&a.report, &eos, &ids)?);
    if !cal.undetermined.is_empty() {
        // Never write a calibration file the data did not determine (podd would trust it).
        print_report(a, &cal, None, &written)?;
        let names: Vec<&str> = cal.undetermined.iter().map(|u| u.name.as_str()).collect();
        bail!(
            "the data does not determine {}: no calibration file written (report in {}). To \
             separate them: {}",
            cal.undetermined
                .iter()
                .map(|u| format!("{} ({})", u.name, u.reason))
                .collect::<Vec<_>>()
                .join(", "),
            a.report.display(),
            calib::determinable::advice(&names)
        );
    }
    let file = calib::output::CalibrationFile::from_calibration(&cal).to_toml()?;
    if let Some(parent) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(&a.out, file).with_context(|| format!("writing {}", a.out.display()))?;
    print_report(a, &cal, Some(&a.out), &written)?;
    podd::errln!(
        "podctl calibrate: wrote {} and {}",
        a.out.display(),
        written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}

/// The zoom state of the EOs with the ids `ids`: podd's zoom position (its `interior`) and
/// the rate, the larger |Δposition/Δt| to the neighbouring EOs in time (0 alone).
fn zoom_states(
    eos: &[(u64, podd_core::fusion::engine::ExposureEo)],
    ids: &HashSet<u64>,
) -> Vec<calib::ExposureZoom> {
    let mut z: Vec<(u64, i64, Option<f64>)> = eos
        .iter()
        .map(|(id, eo)| (*id, eo.exposure.mid_gps_ns.ns(), eo.interior.map(|i| i.zoom_position)))
        .collect();
    z.sort_by_key(|x| x.1);
    let rate = |a: &(u64, i64, Option<f64>), b: &(u64, i64, Option<f64>)| match (a.2, b.2) {
        (Some(p), Some(q)) if b.1 != a.1 => ((q - p) / ((b.1 - a.1) as f64 * 1e-9)).abs(),
        _ => 0.0,
    };
    (0..z.len())
        .filter(|&i| ids.contains(&z[i].0))
        .map(|i| {
            let before = if i > 0 { rate(&z[i - 1], &z[i]) } else { 0.0 };
            let after = if i + 1 < z.len() { rate(&z[i], &z[i + 1]) } else { 0.0 };
            calib::ExposureZoom {
                exposure: z[i].0,
                position: z[i].2,
                rate_per_s: before.max(after),
            }
        })
        .collect()
}

/// `podctl calibrate --zoom`: the adjustment across the held zoom steps, its report and the
/// calibration file with `[[lens.node]]`.
fn run_zoom(
    a: &CalibrateArgs,
    inputs: &CalibInputs,
    zoom: &[calib::ExposureZoom],
    lens: &georef::zoom::ZoomLens,
    options: &CalibOptions,
    eos: &[(u64, podd_core::fusion::engine::ExposureEo)],
    ids: &HashSet<u64>,
) -> anyhow::Result<()> {
    let zoom_options = calib::ZoomOptions {
        tolerance_counts: a.zoom_tolerance,
        max_rate_per_s: a.zoom_max_rate,
        min_exposures: a.zoom_min_exposures,
    };
    let spinner = crate::progress::spinner("bundle adjustment across zoom steps");
    let zc = calib::calibrate_zoom(inputs, zoom, lens, &zoom_options, options);
    spinner.finish_and_clear();
    let zc = zc.map_err(refusal)?;
    let l = zc.left_out;
    podd::errln!(
        "podctl calibrate --zoom: {} held steps ({}); left out {} EOs while moving, {} without a \
         zoom position, {} between steps",
        zc.steps.len(),
        zc.steps.iter().map(|s| format!("{:#06x}", s.position)).collect::<Vec<_>>().join(", "),
        l.moving,
        l.no_reading,
        l.between_steps
    );
    let mut written = calib::job::write_outputs(&zc.calibration, &a.report)?;
    written.push(recording::write_exposure_ids(&a.report, eos, ids)?);
    let text = zc.to_text();
    for (name, body) in
        [("zoom.txt", text.clone()), ("zoom.json", serde_json::to_string_pretty(&zc)?)]
    {
        let p = a.report.join(name);
        std::fs::write(&p, body).with_context(|| format!("writing {}", p.display()))?;
        written.push(p);
    }
    let undetermined = zc.undetermined();
    let report_calibration = a.report.join("calibration.toml");
    if !undetermined.is_empty() {
        let _ = std::fs::remove_file(&report_calibration);
        podd::out!("{text}")?;
        let names: Vec<&str> = undetermined.iter().map(|u| u.name.as_str()).collect();
        bail!(
            "the data does not determine {}: no calibration file written (report in {}). To \
             separate them: {}",
            undetermined
                .iter()
                .map(|u| format!("{} ({})", u.name, u.reason))
                .collect::<Vec<_>>()
                .join(", "),
            a.report.display(),
            calib::determinable::advice(&names)
        );
    }
    let file = zc.to_file();
    // Refuse a table podd could not load (f not monotone over the steps, one step only).
    file.zoom_lens().context("the calibrated lens table")?;
    let toml = file.to_toml()?;
    if let Some(parent) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(&a.out, &toml).with_context(|| format!("writing {}", a.out.display()))?;
    // The report folder's copy is the zoom file too (write_outputs wrote the single-interior one).
    std::fs::write(&report_calibration, &toml)
        .with_context(|| format!("writing {}", report_calibration.display()))?;
    if a.json {
        let obj = serde_json::json!({
            "class": "CALIBRATION",
            "calibration_file": a.out.display().to_string(),
            "report_dir": a.report.display().to_string(),
            "files": written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "zoom": serde_json::to_value(&zc)?,
        });
        podd::outln!("{obj}")?;
    } else {
        podd::out!("{text}")?;
    }
    podd::errln!(
        "podctl calibrate: wrote {} and {}",
        a.out.display(),
        written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}

/// A calibration error for the user: singular normal equations name the parameters the data
/// does not determine and how to separate them (no calibration file is written).
fn refusal(e: calib::CalibError) -> anyhow::Error {
    match e {
        calib::CalibError::Singular(names) => anyhow::anyhow!(
            "normal equations singular: the data does not determine {names}: no calibration file \
             written. To separate them: {}",
            calib::determinable::advice(&names.split(", ").collect::<Vec<_>>())
        ),
        other => other.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use georef::Ellipsoid;
    use georef::chain::{GimbalAngles, PosPose};
    use nalgebra::UnitQuaternion;

    fn exposure(id: u64, mid_gps_ns: i64) -> calib::ExposureInput {
        calib::ExposureInput {
            id,
            mid_gps_ns,
            strip: 9,
            pos: PosPose::from_geodetic(
                &Ellipsoid::WGS84,
                0.5,
                2.0,
                90.0,
                UnitQuaternion::identity(),
            ),
            pos_sigma_ned_m: [0.02; 3],
            att_sigma_body_rad: [1e-4; 3],
            gimbal: GimbalAngles { azimuth_rad: 0.0, elevation_rad: -1.5 },
        }
    }

    #[test]
    fn strips_start_at_gaps_and_drift_auto_follows_the_correlation_time() {
        // Two lines of 10 exposures at 25 Hz, 30 s apart, given out of order.
        let mut e: Vec<_> = (0..20)
            .rev()
            .map(|k| exposure(k, k as i64 * 40_000_000 + if k >= 10 { 30_000_000_000 } else { 0 }))
            .collect();
        assert_eq!(assign_strips(&mut e, Some(5.0)), 2);
        assert!(e.windows(2).all(|w| w[0].mid_gps_ns < w[1].mid_gps_ns));
        assert!(e.iter().all(|x| x.strip == u32::from(x.id >= 10)));
        assert_eq!(assign_strips(&mut e, None), 1);
        assert!(e.iter().all(|x| x.strip == 0));
        // 30.4 s of exposures: shorter than τ 60 s → no drift terms; longer than τ 20 s, or
        // white POS errors → constant and linear.
        let tau = |t: f64| Some([t, t, t, 100.0, 100.0, 100.0]);
        assert_eq!(auto_drift_terms(&e, tau(60.0)), DriftTerms::None);
        assert_eq!(auto_drift_terms(&e, tau(20.0)), DriftTerms::ConstantAndLinear);
        assert_eq!(auto_drift_terms(&e, None), DriftTerms::ConstantAndLinear);
    }

    #[test]
    fn free_and_fix_switch_parameters() {
        let f = free_params(&["k3".into()], &["p1".into(), "lever_arm_z".into()]).unwrap();
        assert!(f.distortion[2] && !f.distortion[3] && f.distortion[4] && !f.lever_arm[2]);
        assert!(free_params(&[], &["nope".into()]).unwrap_err().to_string().contains("--fix nope"));
    }
}

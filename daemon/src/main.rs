//! podd: the pod's integration daemon.
//!
//! `podd --config FILE` runs the daemon. Built with the default feature `sim-rig`, `podd` with
//! no arguments runs its built-in simulated rig (podsim's `tower-crane` scenario), fuses every
//! exposure, locates every control-point observation and prints the accuracy report in the
//! reference paper's Table 1 layout. Built without it (`--no-default-features`), `podd` with no
//! arguments reads [`DEFAULT_CONFIG`] like any daemon.

use std::path::{Path, PathBuf};

use clap::Parser;

/// The configuration file a daemon built without the simulated rig reads when given none.
#[cfg(not(feature = "sim-rig"))]
const DEFAULT_CONFIG: &str = "/etc/podd/podd.toml";

#[derive(Parser)]
#[command(
    name = "podd",
    version,
    about = "Pod integration daemon: POS + gimbal + camera → exposure EO and target location"
)]
struct Cli {
    /// Run as the daemon with this configuration file (without the simulated rig built in, the
    /// default is /etc/podd/podd.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// With --config: validate the file, print what it configures, check that every device it
    /// names exists (serial ports, PPS and GPIO character devices, the SocketCAN interface)
    /// and exit: 0 valid and every device there, 2 invalid, 3 valid but a device missing.
    #[arg(long)]
    check: bool,
    /// With --check: also open every device (listening only: no POS start-up commands, no
    /// SYNC) for --probe-s seconds and say what each delivered, by podd's own decoders
    /// (NovAtel frames, NMEA sentences, encoder positions per axis, trigger-board reports,
    /// edges); exit 3 when one did not open or delivered nothing podd can use.
    #[arg(long, requires = "check")]
    probe: bool,
    /// How long --probe listens, seconds.
    #[arg(long, default_value_t = 3.0, requires = "probe")]
    probe_s: f64,
    #[cfg(feature = "sim-rig")]
    #[command(flatten)]
    rig: RigArgs,
}

/// The simulated rig's options (feature `sim-rig`); refused with `--config`.
#[cfg(feature = "sim-rig")]
#[derive(clap::Args)]
struct RigArgs {
    /// Built-in scenario (tower-crane, helicopter-orbit, tower-crane-uncalibrated, zoom-perfect) or a scenario
    /// TOML file.
    #[arg(long, default_value = "tower-crane")]
    scenario: String,
    /// Simulated duration, s.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Turn every sensor noise off (podd is told so too).
    #[arg(long)]
    perfect_sensors: bool,
    /// Also write the report as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Also write one CSV row per located observation here (`frame,point_id,lat_deg,…,
    /// degraded,reasons`): the located point, its 3×3 covariance in local north/east/up, and
    /// its EO's degraded flag and reasons — to check podd's σ against the survey without
    /// trusting podd's own evaluation.
    #[arg(long)]
    residuals: Option<PathBuf>,
    /// Replay a `podsim emit` folder (as fast as it can) instead of running the live rig.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Generate the rig's streams offline (podsim emit) and replay them as fast as possible,
    /// instead of running the emulators in real time over ptys and CAN.
    #[arg(long)]
    offline: bool,
    /// Keep the generated rig folder here (default: a temporary folder, removed at the end).
    #[arg(long)]
    keep: Option<PathBuf>,
    /// Live rig: podd produces the gimbal bus SYNC (the scenario's `can.sync_from_host`) and
    /// podsim's encoders answer it, instead of podsim being the SYNC producer.
    #[arg(long)]
    sync_from_host: bool,
    /// Calibration file (`podctl calibrate --out`): its chain, camera and boresight σ replace
    /// the scenario's nominal ones.
    #[arg(long)]
    calibration: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // `podd … | head`: the reader went away (see `podd::stdio`).
        Err(e) if e.chain().any(podd::stdio::is_stdout_closed) => {
            std::process::ExitCode::from(podd::stdio::EXIT_STDOUT_CLOSED)
        }
        Err(e) => {
            podd::errln!("Error: {e:?}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> anyhow::Result<()> {
    if let Some(dir) = podd::manpage::requested() {
        // The packaging script's man pages (hidden option): podd(8).
        podd::manpage::write_all(<Cli as clap::CommandFactory>::command(), "8", &dir)?;
        return Ok(());
    }
    let cli = Cli::parse();
    match &cli.config {
        Some(path) => {
            #[cfg(feature = "sim-rig")]
            if let Some(flag) = cli.rig.given() {
                anyhow::bail!(
                    "{flag} is an option of the simulated rig; with --config podd runs the daemon the file describes"
                );
            }
            if cli.check { check(path, cli.probe.then_some(cli.probe_s)) } else { daemon(path) }
        }
        None => {
            #[cfg(feature = "sim-rig")]
            {
                anyhow::ensure!(!cli.check, "--check needs --config FILE");
                rig::run(&cli.rig)
            }
            #[cfg(not(feature = "sim-rig"))]
            if cli.check {
                check(Path::new(DEFAULT_CONFIG), cli.probe.then_some(cli.probe_s))
            } else {
                daemon(Path::new(DEFAULT_CONFIG))
            }
        }
    }
}

/// A bar of scenario seconds done / total on stderr for an offline phase (emit, fuse), drawn
/// only when stderr is a terminal (hidden otherwise: pipes, files and tests see nothing).
/// `progress` below moves it from the phase's `(done_ns, total_ns)` callback; `expected_s` is
/// its length until then (0 when not known, as for `--replay`).
#[cfg(feature = "sim-rig")]
fn seconds_bar(what: &str, expected_s: f64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    let target = match std::io::stderr().is_terminal() {
        true => indicatif::ProgressDrawTarget::stderr(),
        false => indicatif::ProgressDrawTarget::hidden(),
    };
    // The length the phase is expected to have until its first callback says.
    let bar = indicatif::ProgressBar::with_draw_target(Some(expected_s.round() as u64), target);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:<11} {bar:40} {pos}/{len} s  {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(what.to_string());
    bar
}

/// Moves a [`seconds_bar`] to `done_ns` of `total_ns` (whole seconds: the total rounded, done
/// rounded down and below the total until the end, so a bar is full only at the end).
#[cfg(feature = "sim-rig")]
fn progress(bar: &indicatif::ProgressBar, done_ns: i64, total_ns: i64) {
    let total = (total_ns.max(0) as u64 + 500_000_000) / 1_000_000_000;
    bar.set_length(total);
    bar.set_position(match done_ns >= total_ns {
        true => total,
        false => (done_ns.max(0) as u64 / 1_000_000_000).min(total.saturating_sub(1)),
    });
}

/// The built-in simulated rig: `podd [--scenario …] [--offline] [--replay DIR] …`.
#[cfg(feature = "sim-rig")]
mod rig {
    use std::fmt::Write as _;
    use std::path::PathBuf;
    use std::time::Instant;

    use anyhow::Context;
    use podd_rig::config::{is_perfect, make_perfect};
    use podd_rig::{evaluate, live, replay};
    use podsim::scenario::Scenario;

    use super::RigArgs;

    impl RigArgs {
        /// The first rig option given on the command line, if any (they are refused with
        /// `--config`).
        pub(super) fn given(&self) -> Option<&'static str> {
            let d = RigArgs::default_values();
            [
                (self.scenario != d.scenario, "--scenario"),
                (self.duration != d.duration, "--duration"),
                (self.seed.is_some(), "--seed"),
                (self.perfect_sensors, "--perfect-sensors"),
                (self.report.is_some(), "--report"),
                (self.residuals.is_some(), "--residuals"),
                (self.replay.is_some(), "--replay"),
                (self.offline, "--offline"),
                (self.keep.is_some(), "--keep"),
                (self.sync_from_host, "--sync-from-host"),
                (self.calibration.is_some(), "--calibration"),
            ]
            .into_iter()
            .find(|(given, _)| *given)
            .map(|(_, flag)| flag)
        }

        fn default_values() -> RigArgs {
            use clap::Parser;
            #[derive(clap::Parser)]
            struct Only {
                #[command(flatten)]
                rig: RigArgs,
            }
            Only::parse_from(["podd"]).rig
        }
    }

    /// Runs the rig and prints its report.
    pub(super) fn run(cli: &RigArgs) -> anyhow::Result<()> {
        let t0 = Instant::now();
        let tmp;
        let work_dir = |keep: &Option<PathBuf>| -> anyhow::Result<PathBuf> {
            Ok(match keep {
                Some(d) => d.clone(),
                None => tempfile::tempdir()?.keep(),
            })
        };
        let live = cli.replay.is_none() && !cli.offline;
        let (dir, scenario) = match &cli.replay {
            Some(dir) => {
                let s = replay::folder_scenario(dir)
                    .with_context(|| format!("{} is not a podsim emit folder", dir.display()))?;
                (dir.clone(), s)
            }
            None => {
                anyhow::ensure!(cli.duration > 0.0, "--duration must be > 0");
                let mut s = Scenario::load(&cli.scenario)?;
                if let Some(seed) = cli.seed {
                    s.seed = seed;
                }
                if cli.perfect_sensors {
                    make_perfect(&mut s);
                }
                s.can.sync_from_host |= cli.sync_from_host;
                tmp = work_dir(&cli.keep)?;
                if !live {
                    podd::errln!(
                        "podd: simulating {} for {:.0} s (seed {}) …",
                        s.name,
                        cli.duration,
                        s.seed
                    );
                    let world = podsim::world::World::new(s.clone());
                    let bar = super::seconds_bar("simulating", cli.duration);
                    podsim::emit::emit_with_progress(
                        world,
                        (cli.duration * 1e9).round() as i64,
                        &tmp,
                        &mut |done, total| super::progress(&bar, done, total),
                    )
                    .with_context(|| format!("simulating into {}", tmp.display()))?;
                    bar.finish_and_clear();
                }
                (tmp.clone(), s)
            }
        };
        let perfect = cli.perfect_sensors || is_perfect(&scenario);
        let mut cfg = podd_rig::config::from_scenario(&scenario, perfect)?;
        if let Some(path) = &cli.calibration {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading calibration {}", path.display()))?;
            let cal = calib::output::CalibrationFile::from_toml(&text)
                .with_context(|| format!("calibration {}", path.display()))?;
            podd::calibration::apply_calibration(&mut cfg, &cal)?;
        }
        let (eos, truth_dir, engine, pos_stats, can_stats, samples, pos_frames) = if live {
            podd::errln!(
                "podd: live rig {} for {:.0} s (seed {}): POS and GNSS{} on ptys, gimbal bus on the datagram CAN transport, in {}",
                scenario.name,
                cli.duration,
                scenario.seed,
                if scenario.camera.zoom.is_some() { " and the VISCA zoom camera" } else { "" },
                dir.display()
            );
            let bar = indicatif::ProgressBar::new(cli.duration.ceil() as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} s  {msg}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            let live_cfg = podd_rig::config::for_live_rig(cfg.clone());
            let out = live::run_live(scenario.clone(), &live_cfg, cli.duration, &dir, |t, n| {
                bar.set_position(t as u64);
                bar.set_message(format!("{n} exposures fused"));
            })?;
            bar.finish_and_clear();
            let o = out;
            (o.eos, o.truth_dir, o.engine, o.pos_stats, o.can_stats, o.sample_times, o.pos_frames)
        } else {
            podd::errln!("podd: fusing …");
            let bar =
                super::seconds_bar("fusing", if cli.replay.is_none() { cli.duration } else { 0.0 });
            let o = replay::replay_with_progress(&dir, &cfg, &mut |done, total| {
                super::progress(&bar, done, total)
            })?;
            bar.finish_and_clear();
            let truth = dir.join("truth");
            (o.eos, truth, o.engine, o.pos_stats, o.can_stats, o.sample_times, o.pos_frames)
        };
        let evaluate::Evaluation { report, counts, rows } =
            evaluate::evaluate_observations(&scenario.name, &truth_dir, &eos, &cfg)?;
        // `pos.times.csv` and `pps.csv`: beside `truth/` in an emit folder, inside the live
        // rig's truth folder.
        let files = if live { truth_dir.clone() } else { dir.clone() };
        let alignment =
            podd_rig::alignment::sample_alignment(&files, &truth_dir, &cfg, &samples, &pos_frames)?;
        let report = report.with_alignment(alignment);
        // Printed last: the files asked for are written even when stdout is closed.
        let mut text = String::new();
        writeln!(text, "{}", report.table())?;
        writeln!(
            text,
            "POS frames {} (CRC failures {}), CAN: {} encoder samples, {} trigger reports; host clock {:?}",
            pos_stats.frames,
            pos_stats.crc_failures,
            can_stats.positions,
            can_stats.trigger_reports,
            engine.host_clock().state(podd_core::clock::HostNs(drivers::clock::monotonic_ns())),
        )?;
        writeln!(
            text,
            "EO against the true camera pose: position RMS {:.4} m, attitude RMS {:.1} µrad; gimbal az/el RMS {:.1}/{:.1} µrad",
            counts.eo_position_rms_m,
            counts.eo_attitude_rms_urad,
            counts.gimbal_az_rms_urad,
            counts.gimbal_el_rms_urad
        )?;
        writeln!(
            text,
            "integrity: {} hazardous (squared Mahalanobis > {} on a non-degraded EO) after the first {:.1} s, {} in it; max {:.1}; max plane error {:.3} m; {} POS time jumps, {} MARKxPVA disagreements, {} trigger restarts",
            counts.hazardous,
            evaluate::HAZARD_MAHALANOBIS2,
            evaluate::START_UP_NS as f64 * 1e-9,
            counts.hazardous_start_up,
            counts.max_mahalanobis2,
            counts.max_plane_error_m,
            engine.stats().pos_time.jumps,
            engine.stats().mark_disagreements,
            engine.stats().trigger_restarts,
        )?;
        writeln!(
            text,
            "observations without EO {}, on degraded EOs {}, failed {}; EOs numbered off the camera's frame {}; done in {:.1} s",
            counts.observations_without_eo,
            counts.observations_on_degraded,
            counts.observations_failed,
            counts.frames_mismatched,
            t0.elapsed().as_secs_f64()
        )?;
        // Ship tracks, when the folder has a detector's detections (`detections.jsonl`) and the
        // ships' truth: the sea surface is the ships' truth height (the scenario's sea).
        if !live && let Some(h) = podd_rig::tracks::truth_sea_height_m(&dir)? {
            let sea = georef::surface::EllipsoidHeight { height_m: h, sigma_m: 0.5 };
            let track = podd_core::track::TrackConfig::default();
            if let Some(f) =
                podd_rig::tracks::evaluate_tracks(&dir, &eos, &cfg.camera, &sea, &track)?
            {
                writeln!(text, "{}", f.line())?;
            }
        }
        if cfg.zoom.is_some() {
            let states = podd_rig::zoom::zoom_states(
                &truth_dir,
                &eos,
                &rows,
                scenario.camera.pixel_pitch_um,
            )?;
            writeln!(text, "zoom camera, per zoom state (the lens truth at mid-exposure):")?;
            write!(text, "{}", podd_rig::zoom::table(&states))?;
        }
        if cli.keep.is_none() && cli.replay.is_none() {
            let _ = std::fs::remove_dir_all(&dir);
        }
        if let Some(path) = &cli.residuals {
            use std::io::Write as _;
            let mut w = std::io::BufWriter::new(
                std::fs::File::create(path)
                    .with_context(|| format!("writing {}", path.display()))?,
            );
            writeln!(w, "{}", evaluate::RESIDUALS_HEADER)?;
            for r in &rows {
                writeln!(w, "{}", r.csv())?;
            }
            w.flush().with_context(|| format!("writing {}", path.display()))?;
        }
        if let Some(path) = &cli.report {
            let mut v = serde_json::to_value(&report)?;
            v["counts"] = serde_json::to_value(counts)?;
            std::fs::write(path, serde_json::to_string_pretty(&v)?)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        podd::out!("{text}")?;
        Ok(())
    }
}

/// `podd --check`'s exit status for a valid file naming a device that is missing.
const EXIT_DEVICE_MISSING: i32 = 3;

/// `podd --config FILE --check [--probe]`: see [`Cli::check`] and [`Cli::probe`]; `probe_s`
/// is the listening time when probing.
fn check(path: &Path, probe_s: Option<f64>) -> anyhow::Result<()> {
    let c = match podd::service::config::load(path) {
        Ok(c) => c,
        Err(e) => {
            podd::errln!("{e}");
            std::process::exit(2);
        }
    };
    podd::outln!("{}: syntax ok: {}", path.display(), c.summary())?;
    let mut bad = 0;
    for d in c.configured_devices() {
        match d.missing() {
            Some(why) => {
                bad += 1;
                podd::outln!("{} = {}: MISSING: {why}", d.key, d.at)?;
            }
            None => podd::outln!("{} = {}: present", d.key, d.at)?,
        }
    }
    if bad > 0 {
        podd::errln!("{}: {bad} configured device(s) missing", path.display());
        std::process::exit(EXIT_DEVICE_MISSING);
    }
    if let Some(s) = probe_s {
        anyhow::ensure!(s.is_finite() && s > 0.0 && s <= 3600.0, "--probe-s {s}: give 0 … 3600 s");
        podd::outln!("probing every device for {s} s (listening only) …")?;
        let probes = podd::runtime::probe::probe(&c, std::time::Duration::from_secs_f64(s))?;
        let mut unusable = 0;
        for p in &probes {
            podd::outln!("{}", p.line())?;
            unusable += usize::from(!p.ok());
        }
        if unusable > 0 {
            podd::errln!("{}: {unusable} device(s) not usable", path.display());
            std::process::exit(EXIT_DEVICE_MISSING);
        }
    }
    podd::outln!("{}: ok", path.display())?;
    Ok(())
}

/// `podd --config FILE`.
fn daemon(path: &Path) -> anyhow::Result<()> {
    let sink = podd::service::logging::init();
    if let Err(e) = podd::runtime::run(path) {
        // Once: to the journal (which under systemd also takes stderr), or plainly on stderr.
        match sink {
            podd::service::logging::LogSink::Journald => tracing::error!("{e}"),
            podd::service::logging::LogSink::Stderr => podd::errln!("podd: {e}"),
        }
        let code = if matches!(e, podd::runtime::RuntimeError::Config(_)) { 2 } else { 1 };
        std::process::exit(code);
    }
    Ok(())
}

//! `podsim`: run a scenario offline (`emit`) or in real time over ptys (`run`).

mod manpage;

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use podsim::scenario::Scenario;
use podsim::world::World;

#[derive(Parser)]
#[command(name = "podsim", version, about = "Scenario-driven emulators of the pod's devices")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

// Parsed once per process: the size of the `run` variant (its many overrides) costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Cmd {
    /// Write byte streams, their emit times and the truth to a folder, as fast as possible.
    Emit {
        /// Built-in scenario name (tower-crane, helicopter-orbit, tower-crane-uncalibrated, zoom-perfect) or a TOML
        /// file.
        #[arg(long)]
        scenario: String,
        /// Simulated duration, s.
        #[arg(long)]
        duration: f64,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Add a fault, e.g. `kind=unplug,at_s=12,duration_s=3,device=pos` (repeatable).
        #[arg(long = "fault")]
        faults: Vec<String>,
        /// Print the summary as one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Play the devices in real time over ptys until Ctrl-C or the duration.
    Run {
        /// Built-in scenario name (tower-crane, helicopter-orbit, tower-crane-uncalibrated, zoom-perfect) or a TOML
        /// file.
        #[arg(long)]
        scenario: String,
        /// Stop after this many seconds (default: run until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Where to write rig.json (paths of the ptys, CAN endpoint, truth folder).
        #[arg(long)]
        rig_file: PathBuf,
        /// Truth folder (default: `truth/` beside the rig file).
        #[arg(long)]
        truth_dir: Option<PathBuf>,
        /// POS pty symlink (overrides the scenario's transports.pos_link).
        #[arg(long)]
        pos_link: Option<String>,
        /// GNSS pty symlink (overrides the scenario's transports.gnss_link).
        #[arg(long)]
        gnss_link: Option<String>,
        /// VISCA camera pty symlink, with `[camera.zoom]` (overrides transports.camera_link).
        #[arg(long)]
        camera_link: Option<String>,
        /// Serve the VISCA camera over IP on this UDP address instead (e.g. 127.0.0.1:52381;
        /// overrides transports.camera_udp).
        #[arg(long)]
        camera_udp: Option<String>,
        /// Datagram CAN bus directory (overrides the scenario's transports.can_bus_dir).
        #[arg(long)]
        can_bus_dir: Option<String>,
        /// Put the CAN traffic on this SocketCAN interface (e.g. vcan0) instead of the datagram
        /// bus (overrides the scenario's transports.can_iface). Needs a kernel with CAN and the
        /// interface up; rig.json then says {"transport": "socketcan", "iface": …}.
        #[arg(long)]
        can_iface: Option<String>,
        /// Add a fault, e.g. `kind=gnss_outage,at_s=30,duration_s=10` (repeatable).
        #[arg(long = "fault")]
        faults: Vec<String>,
        /// Answer the host's SYNC instead of producing it (sets `can.sync_from_host`).
        #[arg(long)]
        sync_from_host: bool,
        /// Send the detector's detections as UDP datagrams (one JSON object each) to this
        /// HOST:PORT (overrides `[detector] udp`; the scenario needs a `[detector]` table).
        #[arg(long)]
        detector_udp: Option<String>,
        /// Print the ready line and the summary as JSON objects, one a line
        /// (`{"event": "ready", …}`, `{"event": "summary", …}`), instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Play a recorded byte stream over a pty: paced at --baud, or at the times of an emit
    /// folder's `*.times.csv` (--times).
    Replay {
        /// The byte stream (a capture, or `pos.bin` / `gnss.nmea` of an emit folder).
        #[arg(long)]
        file: PathBuf,
        /// Stable symlink to create for the pty.
        #[arg(long)]
        link: PathBuf,
        /// Baud rate for pacing (8N1).
        #[arg(long, default_value_t = 115_200)]
        baud: u32,
        /// Bytes per write when pacing at the baud.
        #[arg(long, default_value_t = 64)]
        chunk: usize,
        /// Play at these recorded times instead (`byte_offset, byte_len, last_byte_host_ns`).
        #[arg(long)]
        times: Option<PathBuf>,
        /// Wait this long after creating the link before playing, s (time to attach a reader).
        #[arg(long, default_value_t = 1.0)]
        wait: f64,
    },
    /// Print a built-in scenario's TOML (a starting point for your own).
    Show {
        /// Built-in scenario name.
        name: String,
    },
}

fn load(name: &str, seed: Option<u64>, faults: &[String]) -> anyhow::Result<World> {
    let mut s = Scenario::load(name)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    for f in faults {
        let spec = podsim::scenario::FaultSpec::parse_cli(f)
            .map_err(|e| anyhow::anyhow!("--fault {f:?}: {e}"))?;
        s.faults.push(spec);
    }
    s.validate(name)?;
    Ok(World::new(s))
}

/// Print `text` and a newline on stdout. A reader that went away (`| head`) is no error: podsim
/// goes on (the emulators have other clients) and says no more.
fn say(text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r,
    }
}

/// `value` (an object) with `"event": event` first.
fn event(event: &str, value: impl serde::Serialize) -> anyhow::Result<String> {
    let mut m = serde_json::Map::new();
    m.insert("event".into(), event.into());
    match serde_json::to_value(value)? {
        serde_json::Value::Object(o) => m.extend(o),
        other => {
            m.insert("value".into(), other);
        }
    }
    Ok(serde_json::Value::Object(m).to_string())
}

/// Seconds with one decimal from ns.
fn secs(ns: i64) -> String {
    format!("{:.1}", ns as f64 / 1e9)
}

/// A path for a person to read.
fn shown(p: &std::path::Path) -> String {
    p.display().to_string()
}

/// The CAN transport of `rig.json`, for a person.
fn can_text(can: &serde_json::Value) -> String {
    match can["transport"].as_str() {
        Some("datagram") => format!(
            "datagram bus {} (podsim's endpoint {})",
            can["bus_dir"].as_str().unwrap_or("?"),
            can["podsim_endpoint"].as_str().unwrap_or("?")
        ),
        Some("socketcan") => format!("SocketCAN {}", can["iface"].as_str().unwrap_or("?")),
        _ => "none (simulated, logged only)".into(),
    }
}

/// The ready line of `podsim run`.
fn ready_text(r: &podsim::run::Ready, duration: Option<f64>) -> String {
    let pty = |p: &Option<PathBuf>| p.as_deref().map(shown).unwrap_or_else(|| "unplugged".into());
    format!(
        "podsim ready: scenario {}; POS {} -> {}; GNSS {} -> {}; {}CAN {}{}; {}truth {}; rig file {}; {}",
        r.scenario,
        shown(&r.pos_link),
        pty(&r.pos_pty),
        shown(&r.gnss_link),
        pty(&r.gnss_pty),
        match (&r.camera_link, &r.camera_udp) {
            (Some(l), _) => format!("VISCA camera {} -> {}; ", shown(l), pty(&r.camera_pty)),
            (None, Some(a)) => format!("VISCA camera udp {a}; "),
            (None, None) => String::new(),
        },
        can_text(&r.can),
        if r.sync_from_host { ", SYNC from the host" } else { "" },
        match &r.detector_udp {
            Some(a) => format!("detections to udp {a}; "),
            None => String::new(),
        },
        shown(&r.truth_dir),
        shown(&r.rig_file),
        match duration {
            Some(d) => format!("stops after {d} s or on Ctrl-C"),
            None => "runs until Ctrl-C".into(),
        }
    )
}

/// The end-of-run summary of `podsim run`, for a person.
fn run_summary_text(s: &podsim::run::RunSummary, r: &podsim::run::Ready) -> String {
    let how = if s.stopped_by_signal { "stopped by a signal" } else { "done" };
    let mut t = format!("podsim run {how}: {} s of scenario {}\n", secs(s.ran_ns), r.scenario);
    for (k, name) in ["POS ", "GNSS"].iter().enumerate() {
        t += &format!(
            "  {name}  {} frames written, {} bytes overrun, {} replugs\n",
            s.frames[k], s.overrun_bytes[k], s.replugs[k]
        );
    }
    t += &format!("  CAN   {} frames sent\n", s.can_frames);
    if r.camera_link.is_some() || r.camera_udp.is_some() {
        let z = &s.zoom;
        t += &format!(
            "  VISCA {} replies to {} packets ({} rejected), {} bytes in\n",
            z.replies,
            z.received.0 + z.received.1,
            z.received.1,
            z.bytes_in
        );
    }
    if r.sync_from_host {
        let h = &s.host_sync;
        t += &format!(
            "  host SYNC: {} taken ({} on the model bus after their stamp), {} other frames ignored, latest CAN frame {} ms late\n",
            h.host_syncs,
            h.host_syncs_late,
            h.host_frames_ignored,
            h.max_late_ns as f64 / 1e6
        );
    }
    if r.detector_udp.is_some() {
        t += &format!(
            "  detector {} datagrams sent, {} refused\n",
            s.detections_sent, s.detection_send_errors
        );
    }
    t += &format!("  latest serial write {:.3} ms behind schedule\n", s.max_late_ns as f64 / 1e6);
    t += &format!("  truth in {}", shown(&r.truth_dir));
    t
}

/// The summary of `podsim emit`, for a person.
fn emit_summary_text(s: &podsim::emit::EmitSummary, scenario: &str, seed: u64, dur: f64) -> String {
    let d = &s.out_dir;
    let mut t =
        format!("podsim emit: {dur} s of scenario {scenario} (seed {seed}) into {}\n", shown(d));
    t += &format!(
        "  POS     {} solutions, {} event marks -> {}\n",
        s.pos_solutions,
        s.pos_marks,
        shown(&d.join("pos.bin"))
    );
    t += &format!(
        "  GNSS    {} fixes, {} PPS edges -> {}\n",
        s.gnss_fixes,
        s.pps_edges,
        shown(&d.join("gnss.nmea"))
    );
    t += &format!("  CAN     {} frames -> {}\n", s.can_frames, shown(&d.join("can.log")));
    t += &format!(
        "  camera  {} exposures, {} control-point observations\n",
        s.exposures, s.observations
    );
    if d.join("detections.jsonl").exists() {
        t += &format!(
            "  detector {} detections -> {}\n",
            s.detections,
            shown(&d.join("detections.jsonl"))
        );
    }
    for (name, f) in [("POS", &s.pos_link_faults), ("GNSS", &s.gnss_link_faults)] {
        if *f != podsim::faults::ByteFaultCounts::default() {
            t += &format!(
                "  {name} link faults: {} bits flipped, {} bytes dropped, {} inserted, {} frames \
                 unplugged, {} duplicated, {} stalled\n",
                f.bits_flipped,
                f.bytes_dropped,
                f.bytes_inserted,
                f.frames_unplugged,
                f.frames_duplicated,
                f.frames_stalled
            );
        }
    }
    t += &format!("  truth in {}", shown(&d.join("truth")));
    t
}

fn main() -> anyhow::Result<()> {
    if let Some(dir) = manpage::requested() {
        use clap::CommandFactory;
        for p in manpage::write_all(Cli::command(), "1", &dir)? {
            say(&p.display().to_string())?;
        }
        return Ok(());
    }
    match Cli::parse().cmd {
        Cmd::Emit { scenario, duration, seed, out, faults, json } => {
            anyhow::ensure!(duration > 0.0, "--duration must be > 0");
            let world = load(&scenario, seed, &faults)?;
            let (name, seed) = (world.scenario.name.clone(), world.scenario.seed);
            let sum = podsim::emit::emit(world, (duration * 1e9).round() as i64, &out)
                .with_context(|| format!("emitting into {}", out.display()))?;
            if json {
                #[derive(serde::Serialize)]
                struct Emitted<'a> {
                    scenario: &'a str,
                    seed: u64,
                    duration_s: f64,
                    truth_dir: PathBuf,
                    #[serde(flatten)]
                    summary: &'a podsim::emit::EmitSummary,
                }
                let truth_dir = sum.out_dir.join("truth");
                let e = Emitted {
                    scenario: &name,
                    seed,
                    duration_s: duration,
                    truth_dir,
                    summary: &sum,
                };
                say(&event("summary", e)?)?;
            } else {
                say(&emit_summary_text(&sum, &name, seed, duration))?;
            }
        }
        Cmd::Run {
            scenario,
            duration,
            seed,
            rig_file,
            truth_dir,
            pos_link,
            gnss_link,
            camera_link,
            camera_udp,
            can_bus_dir,
            can_iface,
            faults,
            sync_from_host,
            detector_udp,
            json,
        } => {
            let mut world = load(&scenario, seed, &faults)?;
            if let Some(u) = detector_udp {
                let Some(d) = world.scenario.detector.as_mut() else {
                    anyhow::bail!("--detector-udp: scenario {scenario} has no [detector] table");
                };
                d.udp = Some(u);
                world.scenario.validate(&scenario)?;
            }
            world.scenario.can.sync_from_host |= sync_from_host;
            if let Some(d) = can_bus_dir {
                world.scenario.transports.can_bus_dir = d;
            }
            if let Some(i) = can_iface {
                world.scenario.transports.can_iface = Some(i);
            }
            if let Some(p) = pos_link {
                world.scenario.transports.pos_link = p;
            }
            if let Some(g) = gnss_link {
                world.scenario.transports.gnss_link = g;
            }
            if let Some(c) = camera_link {
                world.scenario.transports.camera_link = c;
            }
            if let Some(u) = camera_udp {
                world.scenario.transports.camera_udp = Some(u);
            }
            let truth_dir = truth_dir.unwrap_or_else(|| {
                rig_file.parent().unwrap_or(std::path::Path::new(".")).join("truth")
            });
            let mut enc = podsim::protocol_encoders::ProtocolEncoders::new(&world.scenario);
            let opts = podsim::run::RunOptions {
                duration_ns: duration.map(|d| (d * 1e9).round() as i64),
                rig_file,
                truth_dir,
            };
            let sink: Box<dyn podsim::can_sink::CanSink> =
                match &world.scenario.transports.can_iface {
                    Some(iface) => Box::new(podsim::socketcan_sink::SocketCanSink::open(iface)?),
                    None => {
                        let bus_dir =
                            std::path::PathBuf::from(&world.scenario.transports.can_bus_dir);
                        Box::new(
                            podsim::can_sink::DatagramSink::join(&bus_dir, "podsim").with_context(
                                || format!("joining the datagram CAN bus {}", bus_dir.display()),
                            )?,
                        )
                    }
                };
            let mut ready = None;
            let sum = podsim::run::run_with_ready(world, &mut enc, Some(sink), &opts, |r| {
                let line = if json { event("ready", r) } else { Ok(ready_text(r, duration)) };
                // Best effort: a failed print must not stop the emulators.
                if let Err(e) = line.and_then(|l| Ok(say(&l)?)) {
                    eprintln!("podsim: printing the ready line: {e:#}");
                }
                ready = Some(r.clone());
            })?;
            let ready = ready.context("the run ended before its emulators were up")?;
            if json {
                say(&event("summary", &sum)?)?;
            } else {
                say(&run_summary_text(&sum, &ready))?;
            }
        }
        Cmd::Replay { file, link, baud, chunk, times, wait } => {
            let bytes =
                std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
            let chunks = match times {
                Some(t) => podsim::replay::from_times_csv(&t)?,
                None => podsim::replay::paced(bytes.len(), baud, chunk),
            };
            let mut pty = podsim::pty_link::PtyLink::open(&link)?;
            say(&format!(
                "{} -> {}",
                link.display(),
                pty.slave_path().map(|p| p.display().to_string()).unwrap_or_default()
            ))?;
            std::thread::sleep(std::time::Duration::from_secs_f64(wait.max(0.0)));
            let late = podsim::replay::play(&bytes, &chunks, &mut pty, &|| false)?;
            say(&format!(
                "played {} bytes in {} writes; latest write {late} ns late; {} bytes overrun",
                bytes.len(),
                chunks.len(),
                pty.overrun_bytes
            ))?;
        }
        Cmd::Show { name } => {
            let (_, text) = podsim::scenario::BUILTIN
                .iter()
                .find(|(n, _)| *n == name)
                .with_context(|| format!("no built-in scenario {name:?}"))?;
            say(text.trim_end_matches('\n'))?;
        }
    }
    Ok(())
}

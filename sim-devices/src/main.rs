//! `podsim`: run a scenario offline (`emit`) or in real time over ptys (`run`).

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use podsim::scenario::Scenario;
use podsim::world::World;

#[derive(Parser)]
#[command(name = "podsim", about = "Scenario-driven emulators of the pod's devices")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Write byte streams, their emit times and the truth to a folder, as fast as possible.
    Emit {
        /// Built-in scenario name (tower-crane, helicopter-orbit, tower-crane-uncalibrated) or a TOML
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
    },
    /// Play the devices in real time over ptys until Ctrl-C or the duration.
    Run {
        /// Built-in scenario name (tower-crane, helicopter-orbit, tower-crane-uncalibrated) or a TOML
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

fn main() -> anyhow::Result<()> {
    match Cli::parse().cmd {
        Cmd::Emit { scenario, duration, seed, out, faults } => {
            anyhow::ensure!(duration > 0.0, "--duration must be > 0");
            let world = load(&scenario, seed, &faults)?;
            let sum = podsim::emit::emit(world, (duration * 1e9).round() as i64, &out)
                .with_context(|| format!("emitting into {}", out.display()))?;
            println!("{sum:#?}");
        }
        Cmd::Run {
            scenario,
            duration,
            seed,
            rig_file,
            truth_dir,
            pos_link,
            gnss_link,
            can_bus_dir,
            can_iface,
            faults,
            sync_from_host,
        } => {
            let mut world = load(&scenario, seed, &faults)?;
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
            let sum = podsim::run::run(world, &mut enc, Some(sink), &opts)?;
            println!("{sum:#?}");
        }
        Cmd::Replay { file, link, baud, chunk, times, wait } => {
            let bytes =
                std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
            let chunks = match times {
                Some(t) => podsim::replay::from_times_csv(&t)?,
                None => podsim::replay::paced(bytes.len(), baud, chunk),
            };
            let mut pty = podsim::pty_link::PtyLink::open(&link)?;
            println!(
                "{} -> {}",
                link.display(),
                pty.slave_path().map(|p| p.display().to_string()).unwrap_or_default()
            );
            std::thread::sleep(std::time::Duration::from_secs_f64(wait.max(0.0)));
            let late = podsim::replay::play(&bytes, &chunks, &mut pty, &|| false)?;
            println!(
                "played {} bytes in {} writes; latest write {late} ns late; {} bytes overrun",
                bytes.len(),
                chunks.len(),
                pty.overrun_bytes
            );
        }
        Cmd::Show { name } => {
            let (_, text) = podsim::scenario::BUILTIN
                .iter()
                .find(|(n, _)| *n == name)
                .with_context(|| format!("no built-in scenario {name:?}"))?;
            print!("{text}");
        }
    }
    Ok(())
}

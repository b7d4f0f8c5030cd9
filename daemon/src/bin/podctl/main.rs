//! podctl: bench diagnostics for the pod.
//!
//! One module per subcommand; `main` only parses the command line and dispatches. Each
//! subcommand takes only the options it uses: the daemon clients (`status`, `watch`,
//! `locate`) share [`client`] and the flattened [`ClientArgs`] (`--host`, `--port`,
//! `--socket`); `--json` (one JSON object per line) is on the subcommands whose output has a
//! JSON form. Every write to standard output goes through `podd::stdio`, so a closed pipe ends
//! podctl quietly with status 141.

mod calibrate;
mod client;
mod completions;
mod decode;
mod decoders;
mod export;
mod locate;
mod progress;
mod replay;
mod show;
mod sniff;
mod status;
mod watch;

use std::path::PathBuf;
use std::time::Duration;

use crate::decoders::Format;
use clap::{Args, CommandFactory, Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "podctl",
    version,
    about = "Bench diagnostics for the pod: decode and sniff, daemon status, watch, locate, replay, export",
    after_help = "Exit status: 0 success; 1 error; 2 usage error; 141 standard output closed by its \
                  reader (`podctl … | head`); `podctl status` also 3 (daemon degraded) and 4 (no \
                  device up)."
)]
struct Cli {
    /// Deprecated spelling of a subcommand's `--json` (`podctl --json status`), kept for
    /// scripts; refused for a subcommand without JSON output.
    #[arg(long, hide = true)]
    json: bool,
    #[command(subcommand)]
    cmd: Cmd,
}

/// Where the daemon listens (status, watch, locate).
#[derive(Args)]
struct ClientArgs {
    /// Daemon host.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Daemon TCP port.
    #[arg(long, default_value_t = podd::service::config::DEFAULT_TCP_PORT)]
    port: u16,
    /// Daemon Unix socket, instead of TCP.
    #[arg(long, conflicts_with_all = ["host", "port"])]
    socket: Option<PathBuf>,
}

impl ClientArgs {
    fn address(&self) -> client::Address {
        match &self.socket {
            Some(p) => client::Address::Unix(p.clone()),
            None => client::Address::Tcp(self.host.clone(), self.port),
        }
    }
}

/// `--json`, for the subcommands whose output has a JSON form.
#[derive(Args)]
struct JsonArg {
    /// Machine-readable output: one JSON object per line.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Decode a capture: one JSON object per message, then a summary object.
    Decode {
        /// Input format.
        #[arg(long, value_enum, default_value = "auto")]
        format: Format,
        /// Capture file, or `-` for standard input.
        file: PathBuf,
    },
    /// The daemon's devices, rates, error counters and clock sync.
    Status {
        #[command(flatten)]
        client: ClientArgs,
        #[command(flatten)]
        json: JsonArg,
        /// How long to wait for the daemon's HEALTH and CLOCK reports, s.
        #[arg(long, default_value_t = 3.0)]
        timeout: f64,
    },
    /// Stream the daemon's EO and TARGET messages (or other classes) as they come.
    Watch {
        #[command(flatten)]
        client: ClientArgs,
        #[command(flatten)]
        json: JsonArg,
        /// Classes to show, comma-separated (EO, TARGET, TPV, ATT, CLOCK, HEALTH, … or ALL).
        #[arg(long, value_delimiter = ',', default_value = "EO,TARGET")]
        class: Vec<String>,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<u64>,
    },
    /// Where a pixel of a frame lands on the ground (asks the daemon).
    Locate {
        #[command(flatten)]
        client: ClientArgs,
        #[command(flatten)]
        json: JsonArg,
        /// Frame number (as in EO).
        #[arg(long)]
        frame: u64,
        /// Pixel `U,V` (column, row; px).
        #[arg(long, value_parser = locate::parse_pixel, allow_hyphen_values = true)]
        pixel: (f64, f64),
    },
    /// Decode a serial port, pty or CAN bus live, with rates and error counts (no daemon).
    Sniff {
        #[command(flatten)]
        json: JsonArg,
        /// Serial device/pty, datagram CAN bus folder, or SocketCAN interface.
        target: String,
        /// Serial baud rate.
        #[arg(long, default_value_t = 115_200)]
        baud: u32,
        /// Serial stream format.
        #[arg(long, value_enum, default_value = "auto")]
        format: sniff::SerialFormat,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// Only the rates lines and the summary.
        #[arg(long)]
        quiet: bool,
    },
    /// Re-run fusion from a recording and check it reproduces the recorded outputs.
    Replay {
        #[command(flatten)]
        json: JsonArg,
        /// Recording file (.mcap) or folder.
        recording: PathBuf,
        /// podd configuration file to use instead of the recording's.
        #[arg(long, conflicts_with = "scenario")]
        config: Option<PathBuf>,
        /// podsim scenario file to use instead of the recording's.
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
    /// Per-exposure camera positions and orientations for photogrammetry tools, or a GeoJSON/KML
    /// map of exposures, footprints and located targets.
    Export {
        #[command(flatten)]
        json: JsonArg,
        /// Layout.
        #[arg(long, value_enum)]
        format: export::ExportFormat,
        /// Recording file (.mcap) or folder.
        recording: PathBuf,
        /// Output file (default: standard output); for `parquet` the folder to write into.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Image names: `{frame}` is the frame number, `{frame:06}` zero-padded.
        #[arg(long, default_value = "frame_{frame:06}.jpg")]
        image_name: String,
        /// Also export EOs flagged degraded.
        #[arg(long)]
        include_degraded: bool,
    },
    /// Shell completion script.
    Completions {
        /// Shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Self-calibrating bundle adjustment from control-point observations → calibration file
    /// and report.
    Calibrate(Box<calibrate::CalibrateArgs>),
}

fn main() -> std::process::ExitCode {
    if let Some(dir) = podd::manpage::requested() {
        // The packaging script's man pages (hidden option): podctl(1), podctl-SUB(1).
        return match podd::manpage::write_all(Cli::command(), "1", &dir) {
            Ok(_) => std::process::ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("podctl: man pages into {}: {e}", dir.display());
                std::process::ExitCode::FAILURE
            }
        };
    }
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // `podctl … | head`: the reader went away; nothing to say, nobody to say it to.
        Err(e) if e.chain().any(podd::stdio::is_stdout_closed) => {
            std::process::ExitCode::from(podd::stdio::EXIT_STDOUT_CLOSED)
        }
        Err(e) => {
            podd::errln!("podctl: {e:#}");
            match e.downcast_ref::<status::Unhealthy>() {
                Some(u) => std::process::ExitCode::from(u.code),
                None => std::process::ExitCode::FAILURE,
            }
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let old_json = cli.json;
    let json = |j: JsonArg| j.json || old_json;
    match cli.cmd {
        Cmd::Decode { format, file } => {
            anyhow::ensure!(!old_json, "decode always prints JSON lines; it takes no --json");
            decode::run(format, &file)
        }
        Cmd::Status { client, json: j, timeout } => {
            anyhow::ensure!(timeout.is_finite() && timeout > 0.0, "--timeout must be > 0");
            status::run(&client.address(), Duration::from_secs_f64(timeout), json(j))
        }
        Cmd::Watch { client, json: j, class, count } => watch::run(
            &client.address(),
            &watch::WatchArgs { classes: class, count, json: json(j) },
        ),
        Cmd::Locate { client, json: j, frame, pixel } => {
            locate::run(&client.address(), frame, pixel, json(j))
        }
        Cmd::Sniff { json: j, target, baud, format, duration, quiet } => {
            if let Some(d) = duration {
                anyhow::ensure!(d.is_finite() && d > 0.0, "--duration must be > 0");
            }
            sniff::run(&sniff::SniffArgs { target, baud, format, duration, quiet, json: json(j) })
        }
        Cmd::Replay { json: j, recording, config, scenario } => {
            replay::run(&replay::ReplayArgs { recording, config, scenario, json: json(j) })
        }
        Cmd::Export { json: j, format, recording, out, image_name, include_degraded } => {
            export::run(&export::ExportArgs {
                format,
                recording,
                out,
                image_name,
                include_degraded,
                json: json(j),
            })
        }
        Cmd::Completions { shell } => {
            anyhow::ensure!(!old_json, "completions has no JSON output");
            completions::run(shell, &mut Cli::command())
        }
        Cmd::Calibrate(mut args) => {
            args.json |= old_json;
            calibrate::run(&args)
        }
    }
}

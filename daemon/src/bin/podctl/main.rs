//! podctl: bench diagnostics for the pod.
//!
//! One module per subcommand; `main` only parses the command line and dispatches.

mod calibrate;
mod decode;

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use podd::decode::Format;

#[derive(Parser)]
#[command(
    name = "podctl",
    version,
    about = "Bench diagnostics for the pod: decode captures, and more"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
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
    /// Self-calibrating bundle adjustment from control-point observations → calibration file
    /// and report.
    Calibrate(calibrate::CalibrateArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Decode { format, file } => decode::run(format, &file),
        Cmd::Calibrate(args) => calibrate::run(&args),
    }
}

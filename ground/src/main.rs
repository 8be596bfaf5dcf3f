//! `ground`: the ground-side tools of the relative-navigation system.
//!
//! The command line is declared with clap (each subcommand's options beside the module that
//! runs it); this file only dispatches. `ground --help` lists the subcommands and
//! `ground SUBCOMMAND --help` describes each. Exit codes: 0 done, 1 the work failed
//! (message on stderr), 2 the command line was wrong (one line on stderr).

use std::process::ExitCode;

use clap::Parser;
use ground::cli;

mod calibrate_cmd;
mod model_cmd;

const EXAMPLES: &str = "\
Examples:
  ground decode tm.bin --format csv --apid 0x101 --out nav.csv
  ground listen udp://127.0.0.1:5700 --count 100 --timeout-s 30
  ground export --format xtce --out relnav_xtce.xml
  ground command set-mode mode=2 --out tc.bin
  ground model northstar --sensitivity 2 --beacon X,Y,Z
  ground model northstar --sensitivity 2 --inverse X_RAW,Y_RAW
  ground calibrate simulate --out cta.csv --sensitivity 3";

/// ground: decoder and tools for the Northstar relative-navigation system.
#[derive(Debug, Parser)]
#[command(name = "ground", version, after_help = EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, clap::Subcommand)]
enum Cmd {
    /// Evaluate the Northstar sensor model (forward and inverse).
    #[command(subcommand)]
    Model(model_cmd::ModelCmd),
    /// Simulate characterization data, fit and show unit calibration tables.
    #[command(subcommand)]
    Calibrate(calibrate_cmd::CalibrateCmd),
    /// Decode a CCSDS or MAVLink telemetry stream; packets to stdout (or --out), the
    /// summary to stderr.
    Decode(cli::DecodeArgs),
    /// Decode telemetry live from UDP datagrams.
    Listen(cli::ListenArgs),
    /// Export packet definitions (ccsdspy, XTCE, MAVLink XML) from the catalog.
    Export(cli::ExportArgs),
    /// Build telecommand packets to a file, stdout (hexadecimal) or UDP.
    ///
    /// A command the flight side would reject is refused unless --force.
    #[command(subcommand)]
    Command(cli::CommandCmd),
    /// PNG plots of navigation, GLSDC, health and housekeeping telemetry.
    Plot(cli::PlotArgs),
}

impl Cmd {
    fn name(&self) -> &'static str {
        match self {
            Cmd::Model(_) => "model",
            Cmd::Calibrate(_) => "calibrate",
            Cmd::Decode(_) => "decode",
            Cmd::Listen(_) => "listen",
            Cmd::Export(_) => "export",
            Cmd::Command(_) => "command",
            Cmd::Plot(_) => "plot",
        }
    }

    fn run(&self) -> Result<(), String> {
        match self {
            Cmd::Model(m) => model_cmd::run(m),
            Cmd::Calibrate(c) => calibrate_cmd::run(c),
            Cmd::Decode(a) => cli::decode(a),
            Cmd::Listen(a) => cli::listen(a),
            Cmd::Export(a) => cli::export(a),
            Cmd::Command(c) => cli::command(c),
            Cmd::Plot(a) => cli::plot(a),
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::try_parse().unwrap_or_else(|e| ground::args::exit_usage(&e));
    match cli.cmd.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ground {}: {e}", cli.cmd.name());
            ExitCode::FAILURE
        }
    }
}

//! `fsw-app`: the host binary of the relative-navigation flight application.
//!
//! - no arguments: the built-in SIL case study (section VI.B), end to end;
//! - `fsw-app sil ...`: SIL runs and Monte Carlo campaigns;
//! - `fsw-app run ...`: the app in real time against serial devices (bench).
//!
//! The command line is declared with clap. Exit codes: 0 done, 1 the work failed (one line
//! on stderr), 2 the command line was wrong (one line on stderr; `--help` shows the usage).

use std::process::ExitCode;

use clap::Parser;

mod link;
mod run_cmd;
mod serial;
mod sil_cmd;

/// fsw-app: Northstar relative-navigation flight application (host). Without a command it
/// runs the built-in SIL case study (section VI.B).
#[derive(Debug, Parser)]
#[command(name = "fsw-app", version)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Debug, clap::Subcommand)]
enum Cmd {
    /// Software-in-the-loop runs and Monte Carlo campaigns.
    Sil(sil_cmd::SilCmd),
    /// The app in real time against serial devices (UARTs or pseudo-terminals).
    Run(run_cmd::RunCmd),
}

/// Writes `text` to stdout; a closed pipe (`fsw-app ... | head`) ends the process quietly.
pub use cli_support::print;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => return ExitCode::from(cli_support::report(&e, "fsw-app: ")),
    };
    let result = match &cli.cmd {
        None => sil_cmd::run_case_study(),
        Some(Cmd::Sil(s)) => sil_cmd::run(s),
        Some(Cmd::Run(r)) => run_cmd::run(r),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fsw-app: {e}");
            ExitCode::FAILURE
        }
    }
}

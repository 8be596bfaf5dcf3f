//! `fsw-app`: the host binary of the relative-navigation flight application.
//!
//! - no arguments: the built-in SIL case study (section VI.B), end to end;
//! - `fsw-app sil ...`: SIL runs and Monte Carlo campaigns;
//! - `fsw-app run ...`: the app in real time against serial devices (bench).
//!
//! The command line is declared with clap. Exit codes: 0 done, 1 the work failed (one line
//! on stderr), 2 the command line was wrong (one line on stderr; `--help` shows the usage).

use std::io::Write;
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

/// The one-line form of a clap usage error: its message and the usage line.
fn usage_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let first: Vec<&str> = text
        .lines()
        .map(str::trim)
        .skip_while(|l| l.is_empty())
        .take_while(|l| !l.is_empty())
        .collect();
    let first = first.join(" ");
    let message = first.strip_prefix("error: ").unwrap_or(&first);
    match text.lines().find_map(|l| l.trim().strip_prefix("Usage: ")) {
        Some(u) => format!("{message} (usage: {u}; more with --help)"),
        None => message.to_string(),
    }
}

/// Writes `text` to stdout; a closed pipe (`fsw-app ... | head`) ends the process quietly
/// with exit 0, as the reader asked for no more.
pub fn print(text: &str) -> Result<(), String> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
        r => r.map_err(|e| format!("writing output: {e}")),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if e.use_stderr() => {
            eprintln!("fsw-app: error: {}", usage_line(&e));
            return ExitCode::from(2);
        }
        Err(e) => {
            // --help and --version; clap ignores a closed pipe.
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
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

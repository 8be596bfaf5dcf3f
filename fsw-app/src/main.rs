//! `fsw-app`: the host binary of the relative-navigation flight application.
//!
//! - no arguments: the built-in SIL case study (section VI.B), end to end;
//! - `fsw-app sil ...`: SIL runs and Monte Carlo campaigns;
//! - `fsw-app run ...`: the app in real time against serial devices (bench).

use std::process::ExitCode;

mod link;
mod run_cmd;
mod serial;
mod sil_cmd;

fn usage() -> String {
    format!(
        "fsw-app: Northstar relative-navigation flight application (host)\n\n\
         usage:\n  fsw-app                 run the built-in SIL case study\n  {}\n  {}\n",
        sil_cmd::USAGE,
        run_cmd::USAGE
    )
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        None => sil_cmd::run(&[]),
        Some("--help" | "-h" | "help") => {
            print!("{}", usage());
            return ExitCode::SUCCESS;
        }
        Some("sil") => sil_cmd::run(&args[1..]),
        Some("run") => run_cmd::run(&args[1..]),
        Some(other) => Err(format!("unknown command '{other}'\n\n{}", usage())),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fsw-app: {e}");
            ExitCode::FAILURE
        }
    }
}

//! `ground`: the ground-side tools of the relative-navigation system.
//!
//! Each subcommand lives in its own module and parses its own arguments; this file only
//! dispatches. Run `ground --help` for the list and `ground SUBCOMMAND --help` for each.

use std::process::ExitCode;

mod calibrate_cmd;
mod model_cmd;

/// One subcommand: its name, a one-line summary, and its entry point.
struct Subcommand {
    name: &'static str,
    summary: &'static str,
    usage: &'static str,
    run: fn(&[String]) -> Result<(), String>,
}

const SUBCOMMANDS: &[Subcommand] = &[
    Subcommand {
        name: "model",
        summary: "evaluate the Northstar sensor model (forward and inverse)",
        usage: model_cmd::USAGE,
        run: model_cmd::run,
    },
    Subcommand {
        name: "calibrate",
        summary: "simulate characterization data, fit and show unit calibration tables",
        usage: calibrate_cmd::USAGE,
        run: calibrate_cmd::run,
    },
    Subcommand {
        name: "decode",
        summary: "decode a CCSDS or MAVLink telemetry stream, with a loss summary",
        usage: ground::cli::DECODE_USAGE,
        run: ground::cli::decode,
    },
    Subcommand {
        name: "listen",
        summary: "decode telemetry live from UDP",
        usage: ground::cli::LISTEN_USAGE,
        run: ground::cli::listen,
    },
    Subcommand {
        name: "export",
        summary: "export packet definitions (ccsdspy, XTCE, MAVLink XML) from the catalog",
        usage: ground::cli::EXPORT_USAGE,
        run: ground::cli::export,
    },
    Subcommand {
        name: "command",
        summary: "build telecommand packets to a file or UDP",
        usage: ground::cli::COMMAND_USAGE,
        run: ground::cli::command,
    },
    Subcommand {
        name: "plot",
        summary: "PNG plots of navigation, GLSDC, health and housekeeping telemetry",
        usage: ground::cli::PLOT_USAGE,
        run: ground::cli::plot,
    },
];

fn print_help() {
    println!("ground: decoder and tools for the Northstar relative-navigation system\n");
    println!("usage: ground SUBCOMMAND [ARGS...]\n\nsubcommands:");
    for s in SUBCOMMANDS {
        println!("  {:<10} {}", s.name, s.summary);
    }
    println!();
    for s in SUBCOMMANDS {
        println!("{}\n", s.usage);
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(first) = args.first() else {
        print_help();
        return ExitCode::from(2);
    };
    if first == "--help" || first == "-h" || first == "help" {
        print_help();
        return ExitCode::SUCCESS;
    }
    let Some(sub) = SUBCOMMANDS.iter().find(|s| s.name == first) else {
        eprintln!("ground: unknown subcommand '{first}' (try ground --help)");
        return ExitCode::from(2);
    };
    if args[1..].iter().any(|a| a == "--help" || a == "-h") {
        println!("{}", sub.usage);
        return ExitCode::SUCCESS;
    }
    match (sub.run)(&args[1..]) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ground {}: {e}", sub.name);
            ExitCode::FAILURE
        }
    }
}

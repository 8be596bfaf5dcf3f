//! `pil-host`: the host side of processor-in-the-loop (`tests/pil/run.sh`).
//!
//! - `record`: runs a SIL scenario (the real flight core and emulated Northstars over the
//!   real protocol, wired as `crates/sil/src/backend.rs` does) and keeps the app<->sensor
//!   exchange tick by tick as a `pil-replay` recording, with the run's telemetry; refuses a
//!   recording that does not cover boot, handshake, Acquire, Track and a power cycle;
//! - `replay`: runs the host build of `fsw-core` on a recording, as the flight image does
//!   on the target, and writes its telemetry.
//!
//! See `docs/performance.md` (PIL) and `tests/pil/run.sh`.

use pil_host::record;
use pil_host::{replay_recording, ReplayError};
use sil::observe::{EventKind, Observation};
use std::fmt;
use std::process::ExitCode;

const USAGE: &str = "usage:
  pil-host record --scenario FILE --seconds S --out RECORDING --telemetry FILE [--seed N]
  pil-host replay RECORDING --out TELEMETRY";

/// Why a command failed.
#[derive(Debug)]
enum PilError {
    /// Command line.
    Usage(String),
    /// A file could not be read or written.
    File { path: String, error: std::io::Error },
    /// The SIL run failed.
    Sil(sil::SilError),
    /// The recording is unusable (what is missing, or the format error).
    Recording(String),
    /// The host replay did not follow the recording.
    Diverged { port: usize, bytes: u32 },
}

impl fmt::Display for PilError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Usage(m) => write!(f, "{m}\n{USAGE}"),
            Self::File { path, error } => write!(f, "{path}: {error}"),
            Self::Sil(e) => write!(f, "{e}"),
            Self::Recording(m) => write!(f, "{m}"),
            Self::Diverged { port, bytes } => write!(
                f,
                "host replay diverged from the recording on sensor port {port}: {bytes} bytes read or written differently"
            ),
        }
    }
}

fn write_file(path: &str, bytes: &[u8]) -> Result<(), PilError> {
    std::fs::write(path, bytes).map_err(|error| PilError::File {
        path: path.into(),
        error,
    })
}

/// `--name value` pairs after the subcommand.
fn option<'a>(args: &'a [String], name: &str) -> Result<&'a str, PilError> {
    let at = args.iter().position(|a| a == name);
    at.and_then(|i| args.get(i + 1))
        .map(String::as_str)
        .ok_or_else(|| PilError::Usage(format!("missing {name} VALUE")))
}

/// What a recording must cover (issue 16): boot, handshake, Acquire, Track, a power cycle.
fn coverage_gaps(observations: &[Observation]) -> Vec<&'static str> {
    let mut seen = (false, false, false, false);
    for o in observations {
        if let Observation::Event(e) = o {
            match &e.kind {
                EventKind::ModeChange { mode } if mode == "Acquire" => seen.0 = true,
                EventKind::ModeChange { mode } if mode == "Track" => seen.1 = true,
                EventKind::PowerCycleDetected => seen.2 = true,
                EventKind::Other { code } if *code == fsw_core::events::DRIVER_BASE | 1 => {
                    seen.3 = true
                }
                _ => {}
            }
        }
    }
    let mut gaps = Vec::new();
    for (ok, what) in [
        (seen.3, "a sensor configured (handshake)"),
        (seen.0, "Acquire"),
        (seen.1, "Track"),
        (seen.2, "a detected power cycle"),
    ] {
        if !ok {
            gaps.push(what);
        }
    }
    gaps
}

fn record(args: &[String]) -> Result<(), PilError> {
    let path = option(args, "--scenario")?;
    let seconds: f64 = option(args, "--seconds")?
        .parse()
        .map_err(|_| PilError::Usage("--seconds takes a number of seconds".into()))?;
    let mut scenario = sil::Scenario::from_file(path).map_err(|e| PilError::Sil(e.into()))?;
    if !(1.0..=scenario.duration_s).contains(&seconds) {
        return Err(PilError::Usage(format!(
            "--seconds {seconds}: allowed 1..={} (the scenario's duration)",
            scenario.duration_s
        )));
    }
    // The run is cut to `seconds`: faults that would start after the cut go with it.
    scenario.duration_s = seconds;
    scenario.faults.retain(|f| f.start_s() < seconds);
    let seed = match args.iter().position(|a| a == "--seed") {
        Some(_) => option(args, "--seed")?
            .parse()
            .map_err(|_| PilError::Usage("--seed takes an unsigned integer".into()))?,
        None => scenario.seed,
    };
    let (bytes, run) = record::record(&scenario, seed).map_err(PilError::Recording)?;
    let gaps = coverage_gaps(&run.observations);
    if !gaps.is_empty() {
        return Err(PilError::Recording(format!(
            "{path}, {seconds} s, seed {seed}: the run does not cover {}",
            gaps.join(", ")
        )));
    }
    write_file(option(args, "--out")?, &bytes)?;
    write_file(option(args, "--telemetry")?, &run.telemetry)?;
    println!(
        "recorded {} s of {path} (seed {seed}): {} bytes, {} bytes of telemetry",
        seconds,
        bytes.len(),
        run.telemetry.len()
    );
    Ok(())
}

fn replay(args: &[String]) -> Result<(), PilError> {
    let path = args
        .first()
        .ok_or_else(|| PilError::Usage("missing RECORDING".into()))?;
    let bytes = std::fs::read(path).map_err(|error| PilError::File {
        path: path.clone(),
        error,
    })?;
    let (ticks, telemetry) = replay_recording(&bytes).map_err(|e| match e {
        ReplayError::Diverged { port, bytes } => PilError::Diverged { port, bytes },
        other => PilError::Recording(format!("{path}: {other}")),
    })?;
    write_file(option(args, "--out")?, &telemetry)?;
    println!(
        "host replay of {path}: {ticks} ticks, {} bytes of telemetry, no divergence",
        telemetry.len()
    );
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("record") => record(&args[1..]),
        Some("replay") => replay(&args[1..]),
        _ => Err(PilError::Usage("expected record or replay".into())),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pil-host: {e}");
            ExitCode::FAILURE
        }
    }
}

//! `ground calibrate ...`: the calibration workflow of `docs/calibration.md`.
//!
//! - `simulate`: a simulated characterization apparatus (section IV.D) writing the CTA CSV.
//! - `fit`: stage 1 (pin-hole, Table XVI, Fig 48) and stage 2 (detailed model, Table XVII)
//!   fits of a CTA CSV, written as a unit table file (`unit.cal`).
//! - `show`: decode, check and print a unit table file.
//!
//! All the work is in the `calibration-fit` crate; this module parses arguments and does
//! the file I/O.

use std::fs;
use std::io::{BufWriter, Write};

use ground::args::print;

use calibration_fit::apparatus::{perturbed_unit, simulate, Apparatus};
use calibration_fit::csv::{read_points, write_csv};
use calibration_fit::report;
use calibration_fit::table_file::{self, UnitTableFile};
use calibration_fit::unit_fit::{fit_unit, UnitFitOptions};
use nav_types::SensitivityLevel;
use northstar_model::UnitCalibration;

/// `ground calibrate ...`.
#[derive(Debug, clap::Subcommand)]
pub enum CalibrateCmd {
    /// Simulated CTA (section IV.D): 400 LEDs, 18 heights, 100 samples per LED, eq 5.9
    /// shifts per session, written as the CTA CSV.
    ///
    /// Default: all levels, seed 1, Appendix B unit, one mean row per LED (--raw: one row
    /// per sample, 720,000 rows per level).
    Simulate(SimulateArgs),
    /// Stage 1 (pin-hole per height, Table XVI, Fig 48) and stage 2 (detailed model with
    /// per-session offsets, Table XVII) fits of a CTA CSV, written as a unit table file.
    ///
    /// Prints the tables beside the dissertation's and the coefficients beside the
    /// reference (default Appendix B).
    Fit(FitArgs),
    /// Check (magic, version, CRC, ranges) and print a unit table file.
    Show {
        /// The unit table file (.cal).
        table: String,
    },
    /// Rebuild unit table files (.cal) from the CalibrationDump packets of a telemetry
    /// file (the answer to RequestCalDump).
    ///
    /// With one table in the file it is written to --out; with several, choose one with
    /// --unit-id (or --sensor, when the packets carry it).
    FromDump(FromDumpArgs),
}

/// `ground calibrate from-dump`.
#[derive(Debug, clap::Args)]
pub struct FromDumpArgs {
    /// Telemetry file holding CalibrationDump packets.
    input: String,
    /// Unit table file to write (.cal).
    #[arg(long, value_name = "FILE")]
    out: String,
    /// The table of this unit id.
    #[arg(long, value_name = "N")]
    unit_id: Option<u32>,
    /// The table of this sensor index (packets with a sensor field only).
    #[arg(long, value_name = "N")]
    sensor: Option<u64>,
    /// Framing of the input (detected when not given).
    #[arg(long, value_enum)]
    framing: Option<ground::cli::FramingArg>,
}

/// `ground calibrate simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// CTA CSV to write.
    #[arg(long, value_name = "FILE")]
    out: String,
    /// Sensitivity level 1-4, or all.
    #[arg(long, value_name = "1-4|all", value_parser = levels)]
    sensitivity: Option<Levels>,
    /// Seed of the simulated noise and shifts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// One row per sample instead of one mean row per LED.
    #[arg(long)]
    raw: bool,
    /// The simulated unit: appendix-b, perturbed:SEED:SCALE or a .cal file.
    #[arg(long, value_name = "UNIT")]
    unit: Option<String>,
    /// Also write the simulated unit's tables here (.cal).
    #[arg(long, value_name = "FILE")]
    truth_out: Option<String>,
    /// Use every K-th LED.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    led_step: u16,
    /// Use every K-th height.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = step)]
    height_step: usize,
    /// No eq 5.9 power-cycle shifts between sessions.
    #[arg(long)]
    no_power_cycle: bool,
    /// Scale of the measurement noise (0 for none).
    #[arg(long, value_name = "F", default_value_t = 1.0, value_parser = noise_scale)]
    noise_scale: f64,
}

/// `ground calibrate fit`.
#[derive(Debug, clap::Args)]
pub struct FitArgs {
    /// CTA CSV to fit.
    input: String,
    /// Unit table file to write (.cal).
    #[arg(long, value_name = "FILE")]
    out: String,
    /// Unit id written into the table.
    #[arg(long, value_name = "N", default_value_t = 0)]
    unit_id: u32,
    /// Starting point: appendix-b or a .cal file.
    #[arg(long, value_name = "UNIT")]
    start: Option<String>,
    /// Sensitivity level 1-4, or all.
    #[arg(long, value_name = "1-4|all", value_parser = levels)]
    sensitivity: Option<Levels>,
    /// Fit without per-session offsets.
    #[arg(long)]
    no_offsets: bool,
    /// Reference to compare the coefficients with (default Appendix B).
    #[arg(long, value_name = "FILE")]
    reference: Option<String>,
    /// Write the Fig 48 data (H against height) here instead of printing it.
    #[arg(long, value_name = "FILE")]
    h_csv: Option<String>,
}

/// Entry point.
pub fn run(cmd: &CalibrateCmd) -> Result<(), String> {
    match cmd {
        CalibrateCmd::Simulate(a) => simulate_cmd(a),
        CalibrateCmd::Fit(a) => fit_cmd(a),
        CalibrateCmd::Show { table } => show_cmd(table),
        CalibrateCmd::FromDump(a) => from_dump_cmd(a),
    }
}

/// The levels of `--sensitivity` (`None`: all).
#[derive(Clone, Debug)]
pub struct Levels(Option<Vec<SensitivityLevel>>);

fn levels(s: &str) -> Result<Levels, String> {
    if s == "all" {
        return Ok(Levels(None));
    }
    s.parse::<u8>()
        .ok()
        .and_then(SensitivityLevel::from_number)
        .map(|l| Levels(Some(vec![l])))
        .ok_or_else(|| format!("'{s}' is not a sensitivity level: allowed 1-4 or all"))
}

fn step(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(k) if k >= 1 => Ok(k),
        _ => Err(format!(
            "'{s}' is not a step: allowed a whole number of 1 or more"
        )),
    }
}

fn noise_scale(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() && f >= 0.0 => Ok(f),
        _ => Err(format!(
            "'{s}' is not a noise scale: allowed a finite number >= 0"
        )),
    }
}

fn read_table_file(path: &str) -> Result<UnitTableFile, String> {
    let bytes = fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    table_file::decode(&bytes).map_err(|e| format!("{path}: {e}"))
}

fn write_table_file(path: &str, file: &UnitTableFile) -> Result<usize, String> {
    let mut buf = [0u8; table_file::MAX_FILE_LEN];
    let n = table_file::encode(file, &mut buf).map_err(|e| e.to_string())?;
    fs::write(path, &buf[..n]).map_err(|e| format!("{path}: {e}"))?;
    Ok(n)
}

/// `appendix-b`, `perturbed:SEED:SCALE` or a table file.
fn unit_arg(v: Option<&str>) -> Result<UnitCalibration, String> {
    match v {
        None | Some("appendix-b") => Ok(UnitCalibration::appendix_b()),
        Some(s) if s.starts_with("perturbed:") => {
            let parts: Vec<&str> = s.split(':').collect();
            let (Some(seed), Some(scale), 3) = (parts.get(1), parts.get(2), parts.len()) else {
                return Err(format!("'{s}': expected perturbed:SEED:SCALE"));
            };
            let seed: u64 = seed.parse().map_err(|_| format!("'{s}': bad seed"))?;
            let scale: f64 = scale.parse().map_err(|_| format!("'{s}': bad scale"))?;
            if !(0.0..=3.0).contains(&scale) {
                return Err(format!("'{s}': scale must be within 0-3"));
            }
            let u = perturbed_unit(seed, scale);
            u.validate()
                .map_err(|e| format!("'{s}': perturbed unit invalid: {e}"))?;
            Ok(u)
        }
        Some(path) => Ok(read_table_file(path)?.calibration),
    }
}

fn simulate_cmd(a: &SimulateArgs) -> Result<(), String> {
    let out = &a.out;
    let unit = unit_arg(a.unit.as_deref())?;
    let mut app = Apparatus::subsampled(a.led_step, a.height_step);
    if let Some(Levels(Some(levels))) = &a.sensitivity {
        app.levels = levels.clone();
    }
    app.power_cycle_shifts = !a.no_power_cycle;
    app.noise_scale = a.noise_scale;
    let sim = simulate(&unit, &app, a.seed, a.raw);
    let f = fs::File::create(out).map_err(|e| format!("{out}: {e}"))?;
    let mut w = BufWriter::new(f);
    write_csv(&mut w, &sim.rows).map_err(|e| format!("{out}: {e}"))?;
    w.flush().map_err(|e| format!("{out}: {e}"))?;
    print(&format!(
        "wrote {} rows to {out} ({} sessions, {} LED points not recorded: saturated, too dim or outside the i16 range)\n",
        sim.rows.len(),
        sim.shifts.len(),
        sim.skipped
    ))?;
    if let Some(t) = &a.truth_out {
        let file = UnitTableFile::unfitted(0, unit);
        let n = write_table_file(t, &file)?;
        print(&format!(
            "wrote the simulated unit's tables ({n} bytes) to {t}\n"
        ))?;
    }
    Ok(())
}

fn fit_cmd(a: &FitArgs) -> Result<(), String> {
    let (input, out) = (&a.input, &a.out);
    let start = unit_arg(a.start.as_deref())?;
    let text = fs::read_to_string(input).map_err(|e| format!("{input}: {e}"))?;
    let points = read_points(&text).map_err(|e| format!("{input}: {e}"))?;
    let mut opts = UnitFitOptions {
        levels: a.sensitivity.clone().and_then(|l| l.0),
        ..UnitFitOptions::default()
    };
    opts.stage2.estimate_offsets = !a.no_offsets;
    let fit = fit_unit(&points, &start, &opts)?;
    let (reference, ref_name) = match &a.reference {
        Some(p) => (read_table_file(p)?.calibration, "reference"),
        None => (UnitCalibration::appendix_b(), "Appendix B"),
    };
    let mut text = format!(
        "{}\n{}\n",
        report::table_xvi(&fit),
        report::pinhole_per_height(&fit)
    );
    let fig48 = report::h_vs_height(&fit);
    match &a.h_csv {
        Some(p) => {
            let body: String = fig48.lines().skip(1).map(|l| format!("{l}\n")).collect();
            fs::write(p, body).map_err(|e| format!("{p}: {e}"))?;
            text += &format!("Fig 48 data (H against height) written to {p}\n\n");
        }
        None => text += &format!("{fig48}\n"),
    }
    text += &format!(
        "{}\n{}\n",
        report::table_xvii(&fit),
        report::parameters(&fit, &reference, ref_name)
    );
    print(&text)?;
    let file = fit.table_file(a.unit_id);
    let n = write_table_file(out, &file)?;
    print(&format!("wrote {out}: {n} bytes, unit id {}\n", a.unit_id))
}

fn show_cmd(path: &str) -> Result<(), String> {
    let bytes = fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let file = table_file::decode(&bytes).map_err(|e| format!("{path}: {e}"))?;
    print(&report::show_file(&file, bytes.len()))
}

fn from_dump_cmd(a: &FromDumpArgs) -> Result<(), String> {
    let input = &a.input;
    let data = fs::read(input).map_err(|e| format!("{input}: {e}"))?;
    let sample = &data[..data.len().min(ground::decode::DETECT_LEN)];
    let framing = a.framing.map_or_else(
        || ground::decode::detect_framing(sample, None),
        telemetry::Framing::from,
    );
    let dumps = ground::caldump::collect_dumps(framing, &data);
    if dumps.is_empty() {
        return Err(format!("{input}: no CalibrationDump packets"));
    }
    let mut report = String::new();
    let mut tables: Vec<(Option<u64>, Vec<u8>, UnitTableFile)> = Vec::new();
    for d in &dumps {
        let who = d.sensor.map_or(String::new(), |s| format!("sensor {s}, "));
        match d.table() {
            Ok((bytes, file)) => {
                report += &format!(
                    "dump at {:.1} s: {who}unit id {}, {} bytes: complete\n",
                    d.time_s,
                    file.unit_id,
                    bytes.len()
                );
                if !tables.iter().any(|(s, b, _)| *s == d.sensor && *b == bytes) {
                    tables.push((d.sensor, bytes, file));
                }
            }
            Err(e) => report += &format!("dump at {:.1} s: {who}unusable: {e}\n", d.time_s),
        }
    }
    print(&report)?;
    tables.retain(|(s, _, f)| {
        a.unit_id.is_none_or(|u| u == f.unit_id) && a.sensor.is_none_or(|x| Some(x) == *s)
    });
    let ([(_, bytes, file)], out) = (tables.as_slice(), &a.out) else {
        let ids: Vec<String> = tables
            .iter()
            .map(|(_, _, f)| f.unit_id.to_string())
            .collect();
        return Err(match ids.len() {
            0 => "no complete table matches (see the dumps above)".into(),
            _ => format!(
                "{} different tables (unit ids {}): choose one with --unit-id or --sensor",
                ids.len(),
                ids.join(", ")
            ),
        });
    };
    fs::write(out, bytes).map_err(|e| format!("{out}: {e}"))?;
    print(&format!(
        "wrote {out}: {} bytes, unit id {}\n",
        bytes.len(),
        file.unit_id
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, clap::Parser)]
    struct Top {
        #[command(subcommand)]
        cmd: CalibrateCmd,
    }

    /// Parses and runs `ground calibrate ARGS`; usage errors come back as their text.
    fn run_words(v: &[&str]) -> Result<(), String> {
        let top = <Top as clap::Parser>::try_parse_from(std::iter::once(&"calibrate").chain(v))
            .map_err(|e| e.to_string())?;
        run(&top.cmd)
    }

    /// simulate -> fit -> show through files, on a small apparatus (every 4th LED, every
    /// 6th height, one level), and the errors a user meets.
    #[test]
    fn simulate_fit_show_round_trip() {
        let dir = std::env::temp_dir().join(format!("ground-calibrate-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("cta.csv").to_string_lossy().into_owned();
        let cal = dir.join("unit.cal").to_string_lossy().into_owned();
        let truth = dir.join("truth.cal").to_string_lossy().into_owned();
        run_words(&[
            "simulate",
            "--out",
            &csv,
            "--sensitivity",
            "3",
            "--seed",
            "4",
            "--led-step",
            "4",
            "--height-step",
            "6",
            "--unit",
            "perturbed:2:0.5",
            "--truth-out",
            &truth,
        ])
        .unwrap();
        run_words(&[
            "fit",
            &csv,
            "--out",
            &cal,
            "--unit-id",
            "9",
            "--reference",
            &truth,
        ])
        .unwrap();
        run_words(&["show", &cal]).unwrap();
        let file = read_table_file(&cal).unwrap();
        assert_eq!(file.unit_id, 9);
        assert!(file.fits[2].fitted && !file.fits[0].fitted);
        assert!((file.fits[2].reduced_chi2 - 1.0).abs() < 0.3);

        // Errors name what is wrong.
        let e = run_words(&["show", &csv]).unwrap_err();
        assert!(e.contains("bad magic"), "{e}");
        let e = run_words(&["fit", &csv]).unwrap_err();
        assert!(e.contains("--out"), "{e}");
        let e = run_words(&["simulate", "--out", &csv, "--sensitivity", "5"]).unwrap_err();
        assert!(e.contains("1-4"), "{e}");
        let e = run_words(&["simulate", "--out", &csv, "--unit", "perturbed:1"]).unwrap_err();
        assert!(e.contains("perturbed:SEED:SCALE"), "{e}");
        let e = run_words(&["frobnicate"]).unwrap_err();
        assert!(e.contains("unrecognized subcommand"), "{e}");
        fs::remove_dir_all(&dir).ok();
    }
}

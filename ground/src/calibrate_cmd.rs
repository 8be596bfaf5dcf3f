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

use calibration_fit::apparatus::{perturbed_unit, simulate, Apparatus};
use calibration_fit::csv::{read_points, write_csv};
use calibration_fit::report;
use calibration_fit::table_file::{self, UnitTableFile};
use calibration_fit::unit_fit::{fit_unit, UnitFitOptions};
use nav_types::SensitivityLevel;
use northstar_model::UnitCalibration;

/// Usage text shown by `ground --help`.
pub const USAGE: &str = "\
ground calibrate simulate --out cta.csv [--sensitivity 1-4|all] [--seed N] [--raw]
                          [--unit appendix-b|perturbed:SEED:SCALE|FILE.cal] [--truth-out truth.cal]
                          [--led-step K] [--height-step K] [--no-power-cycle] [--noise-scale F]
    Simulated CTA (section IV.D): 400 LEDs, 18 heights, 100 samples per LED, eq 5.9 shifts
    per session. Default: all levels, seed 1, Appendix B unit, one mean row per LED
    (--raw: one row per sample, 720,000 rows per level).
ground calibrate fit cta.csv --out unit.cal [--unit-id N] [--start appendix-b|FILE.cal]
                     [--sensitivity 1-4|all] [--no-offsets] [--reference FILE.cal] [--h-csv FILE]
    Stage 1 (pin-hole per height, Table XVI, Fig 48) and stage 2 (detailed model with
    per-session offsets, Table XVII); prints the tables beside the dissertation's and the
    coefficients beside the reference (default Appendix B).
ground calibrate show unit.cal
    Check (magic, version, CRC, ranges) and print a unit table file.";

/// Entry point.
pub fn run(args: &[String]) -> Result<(), String> {
    match args.first().map(String::as_str) {
        Some("simulate") => simulate_cmd(&args[1..]),
        Some("fit") => fit_cmd(&args[1..]),
        Some("show") => show_cmd(&args[1..]),
        Some(other) => Err(format!("unknown action '{other}'\n{USAGE}")),
        None => Err(format!("missing action\n{USAGE}")),
    }
}

/// Minimal flag parser: `--name value` pairs, `--flag` switches, and positionals.
struct Args {
    positional: Vec<String>,
    options: Vec<(String, Option<String>)>,
}

impl Args {
    fn parse(args: &[String], switches: &[&str], valued: &[&str]) -> Result<Self, String> {
        let mut positional = Vec::new();
        let mut options = Vec::new();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            if let Some(name) = a.strip_prefix("--") {
                if switches.contains(&name) {
                    options.push((name.to_string(), None));
                } else if valued.contains(&name) {
                    let v = it.next().ok_or(format!("--{name} needs a value"))?;
                    options.push((name.to_string(), Some(v.clone())));
                } else {
                    return Err(format!("unknown option --{name}"));
                }
            } else {
                positional.push(a.clone());
            }
        }
        Ok(Self {
            positional,
            options,
        })
    }

    fn get(&self, name: &str) -> Option<&str> {
        self.options
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .and_then(|(_, v)| v.as_deref())
    }

    fn has(&self, name: &str) -> bool {
        self.options.iter().any(|(n, _)| n == name)
    }

    fn parsed<T: std::str::FromStr>(&self, name: &str, default: T) -> Result<T, String> {
        match self.get(name) {
            None => Ok(default),
            Some(v) => v
                .parse()
                .map_err(|_| format!("--{name}: '{v}' is not a valid value")),
        }
    }
}

fn levels_arg(v: Option<&str>) -> Result<Option<Vec<SensitivityLevel>>, String> {
    match v {
        None | Some("all") => Ok(None),
        Some(s) => {
            let n: u8 = s
                .parse()
                .map_err(|_| format!("--sensitivity: '{s}' is not 1-4 or all"))?;
            let l =
                SensitivityLevel::from_number(n).ok_or(format!("--sensitivity: {n} is not 1-4"))?;
            Ok(Some(vec![l]))
        }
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

fn simulate_cmd(args: &[String]) -> Result<(), String> {
    let a = Args::parse(
        args,
        &["raw", "no-power-cycle"],
        &[
            "out",
            "sensitivity",
            "seed",
            "unit",
            "truth-out",
            "led-step",
            "height-step",
            "noise-scale",
        ],
    )?;
    let out = a.get("out").ok_or("simulate needs --out FILE")?;
    let unit = unit_arg(a.get("unit"))?;
    let seed: u64 = a.parsed("seed", 1)?;
    let led_step: u16 = a.parsed("led-step", 1)?;
    let height_step: usize = a.parsed("height-step", 1)?;
    let mut app = Apparatus::subsampled(led_step, height_step);
    if let Some(levels) = levels_arg(a.get("sensitivity"))? {
        app.levels = levels;
    }
    app.power_cycle_shifts = !a.has("no-power-cycle");
    app.noise_scale = a.parsed("noise-scale", 1.0)?;
    if !(app.noise_scale.is_finite() && app.noise_scale >= 0.0) {
        return Err("--noise-scale must be a non-negative number".into());
    }
    let sim = simulate(&unit, &app, seed, a.has("raw"));
    let f = fs::File::create(out).map_err(|e| format!("{out}: {e}"))?;
    let mut w = BufWriter::new(f);
    write_csv(&mut w, &sim.rows).map_err(|e| format!("{out}: {e}"))?;
    w.flush().map_err(|e| format!("{out}: {e}"))?;
    println!(
        "wrote {} rows to {out} ({} sessions, {} LED points not recorded: saturated, too dim or outside the i16 range)",
        sim.rows.len(),
        sim.shifts.len(),
        sim.skipped
    );
    if let Some(t) = a.get("truth-out") {
        let file = UnitTableFile::unfitted(0, unit);
        let n = write_table_file(t, &file)?;
        println!("wrote the simulated unit's tables ({n} bytes) to {t}");
    }
    Ok(())
}

fn fit_cmd(args: &[String]) -> Result<(), String> {
    let a = Args::parse(
        args,
        &["no-offsets"],
        &[
            "out",
            "unit-id",
            "start",
            "sensitivity",
            "reference",
            "h-csv",
        ],
    )?;
    let [input] = a.positional.as_slice() else {
        return Err("fit needs exactly one input CSV".into());
    };
    let out = a.get("out").ok_or("fit needs --out FILE")?;
    let unit_id: u32 = a.parsed("unit-id", 0)?;
    let start = unit_arg(a.get("start"))?;
    let text = fs::read_to_string(input).map_err(|e| format!("{input}: {e}"))?;
    let points = read_points(&text).map_err(|e| format!("{input}: {e}"))?;
    let mut opts = UnitFitOptions {
        levels: levels_arg(a.get("sensitivity"))?,
        ..UnitFitOptions::default()
    };
    opts.stage2.estimate_offsets = !a.has("no-offsets");
    let fit = fit_unit(&points, &start, &opts)?;
    let reference = match a.get("reference") {
        Some(p) => read_table_file(p)?.calibration,
        None => UnitCalibration::appendix_b(),
    };
    let ref_name = if a.get("reference").is_some() {
        "reference"
    } else {
        "Appendix B"
    };
    println!("{}", report::table_xvi(&fit));
    println!("{}", report::pinhole_per_height(&fit));
    let fig48 = report::h_vs_height(&fit);
    match a.get("h-csv") {
        Some(p) => {
            let body: String = fig48.lines().skip(1).map(|l| format!("{l}\n")).collect();
            fs::write(p, body).map_err(|e| format!("{p}: {e}"))?;
            println!("Fig 48 data (H against height) written to {p}\n");
        }
        None => println!("{fig48}"),
    }
    println!("{}", report::table_xvii(&fit));
    println!("{}", report::parameters(&fit, &reference, ref_name));
    let file = fit.table_file(unit_id);
    let n = write_table_file(out, &file)?;
    println!("wrote {out}: {n} bytes, unit id {unit_id}");
    Ok(())
}

fn show_cmd(args: &[String]) -> Result<(), String> {
    let a = Args::parse(args, &[], &[])?;
    let [path] = a.positional.as_slice() else {
        return Err("show needs exactly one table file".into());
    };
    let bytes = fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let file = table_file::decode(&bytes).map_err(|e| format!("{path}: {e}"))?;
    print!("{}", report::show_file(&file, bytes.len()));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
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
        run(&s(&[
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
        ]))
        .unwrap();
        run(&s(&[
            "fit",
            &csv,
            "--out",
            &cal,
            "--unit-id",
            "9",
            "--reference",
            &truth,
        ]))
        .unwrap();
        run(&s(&["show", &cal])).unwrap();
        let file = read_table_file(&cal).unwrap();
        assert_eq!(file.unit_id, 9);
        assert!(file.fits[2].fitted && !file.fits[0].fitted);
        assert!((file.fits[2].reduced_chi2 - 1.0).abs() < 0.3);

        // Errors name what is wrong.
        let e = run(&s(&["show", &csv])).unwrap_err();
        assert!(e.contains("bad magic"), "{e}");
        let e = run(&s(&["fit", &csv])).unwrap_err();
        assert!(e.contains("--out"), "{e}");
        let e = run(&s(&["simulate", "--out", &csv, "--sensitivity", "5"])).unwrap_err();
        assert!(e.contains("1-4"), "{e}");
        let e = run(&s(&["simulate", "--out", &csv, "--unit", "perturbed:1"])).unwrap_err();
        assert!(e.contains("perturbed:SEED:SCALE"), "{e}");
        let e = run(&s(&["frobnicate"])).unwrap_err();
        assert!(e.contains("unknown action"), "{e}");
        fs::remove_dir_all(&dir).ok();
    }
}

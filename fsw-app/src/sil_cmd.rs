//! `fsw-app sil ...`: the software-in-the-loop front door, and the no-argument default
//! (`cargo run --release` runs the built-in case study end to end).

use sil::backend::FswBackend;
use sil::{
    run_campaign, run_scenario_with, shard_seeds, write_run, CampaignReport, Framing, Scenario,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The built-in scenario (section VI.B), so the front door works from any directory.
pub const CASE_STUDY_TOML: &str = include_str!("../../scenarios/case-study.toml");

/// Usage of the subcommand.
pub const USAGE: &str = "\
fsw-app sil SCENARIO.toml [--out DIR] [--seed N] [--framing ccsds|mavlink] [--runs N] [--shard I/N]
    one run writes DIR/telemetry.bin, the decoded CSV, truth.csv, report.json and PNG plots;
    --runs N runs a Monte Carlo campaign over seeds N..N+runs (all cores), --shard I/N runs
    only shard I of N of it (for a batch scheduler) and writes DIR/campaign.json
fsw-app sil merge DIR... [--out DIR]
    merges the campaign.json of shards into one";

struct SilArgs {
    scenario: Option<PathBuf>,
    out: Option<PathBuf>,
    seed: Option<u64>,
    framing: Framing,
    runs: Option<u64>,
    shard: (u64, u64),
}

fn value<'a>(args: &'a [String], i: &mut usize, flag: &str) -> Result<&'a str, String> {
    *i += 1;
    args.get(*i)
        .map(String::as_str)
        .ok_or_else(|| format!("{flag} needs a value"))
}

fn parse(args: &[String]) -> Result<SilArgs, String> {
    let mut a = SilArgs {
        scenario: None,
        out: None,
        seed: None,
        framing: Framing::Ccsds,
        runs: None,
        shard: (0, 1),
    };
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--out" => a.out = Some(PathBuf::from(value(args, &mut i, "--out")?)),
            "--seed" => {
                a.seed = Some(
                    value(args, &mut i, "--seed")?
                        .parse()
                        .map_err(|_| "--seed takes a whole number".to_string())?,
                )
            }
            "--framing" => a.framing = value(args, &mut i, "--framing")?.parse()?,
            "--runs" => {
                let n: u64 = value(args, &mut i, "--runs")?
                    .parse()
                    .map_err(|_| "--runs takes a whole number".to_string())?;
                if n == 0 {
                    return Err("--runs must be at least 1".into());
                }
                a.runs = Some(n);
            }
            "--shard" => {
                let v = value(args, &mut i, "--shard")?;
                let (x, y) = v
                    .split_once('/')
                    .ok_or_else(|| format!("--shard takes I/N, not '{v}'"))?;
                let (x, y): (u64, u64) = (
                    x.parse().map_err(|_| format!("bad shard index '{x}'"))?,
                    y.parse().map_err(|_| format!("bad shard count '{y}'"))?,
                );
                if y == 0 || x >= y {
                    return Err(format!("--shard {v}: need 0 <= I < N"));
                }
                a.shard = (x, y);
            }
            s if s.starts_with("--") => return Err(format!("unknown option {s}")),
            s => {
                if a.scenario.is_some() {
                    return Err(format!("unexpected argument '{s}'"));
                }
                a.scenario = Some(PathBuf::from(s));
            }
        }
        i += 1;
    }
    Ok(a)
}

fn load(path: Option<&Path>) -> Result<Scenario, String> {
    match path {
        Some(p) => Scenario::from_file(p).map_err(|e| format!("{}: {e}", p.display())),
        None => Scenario::from_toml_str(CASE_STUDY_TOML)
            .map_err(|e| format!("built-in case study: {e}")),
    }
}

/// The per-band table of the summary, with a header that says what each column is.
fn print_band_table(r: &sil::report::RunReport) {
    println!("Per range band, after settling; filter figures unless marked glsdc:");
    println!("  pos/vel/att rms: RMS of the error norm (m, m/s, deg);");
    println!("  rng bias mm: mean of |r_est| - |r_true| (negative = short, toward the chaser);");
    println!("  bias/sig: that mean over the standard deviation of the range error;");
    println!("  in 3sig: share of samples with every position component within its own 3 sigma;");
    println!("  NEES pos: mean position NEES (3 dof; about 3 when the covariance is honest).");
    println!(
        "{:>9} {:>9} | {:>10} {:>10} {:>10} | {:>10} {:>10} | {:>8} | {:>11} {:>8} {:>8} | {:>11} {:>8}",
        "range m", "to m", "pos rms m", "vel rms", "att rms d", "glsdc pos", "glsdc att",
        "in 3sig", "rng bias mm", "bias/sig", "NEES pos", "glsdc bias", "bias/sig"
    );
    let rms = |e: &sil::stats::ErrorStats| {
        if e.count > 0 {
            (e.sum_sq / e.count as f64).sqrt()
        } else {
            f64::NAN
        }
    };
    for b in r.bands.iter().chain(std::iter::once(&r.overall)) {
        let cont = if b.position_m.with_sigma > 0 {
            format!("{:.1}%", 100.0 * b.position_m.containment_3sigma())
        } else {
            "-".into()
        };
        println!(
            "{:>9.3} {:>9.3} | {:>10.4} {:>10.4} {:>10.3} | {:>10.4} {:>10.3} | {:>8} | {:>11.2} {:>8.2} {:>8.2} | {:>11.2} {:>8.2}",
            b.range_min_m,
            b.range_max_m,
            rms(&b.position_m),
            rms(&b.velocity_m_s),
            rms(&b.attitude_deg),
            rms(&b.glsdc_position_m),
            rms(&b.glsdc_attitude_deg),
            cont,
            1e3 * b.range_bias_m,
            b.range_bias_sigma,
            b.nees_position.mean(),
            1e3 * b.glsdc_range_bias_m,
            b.glsdc_range_bias_sigma,
        );
    }
}

fn print_summary(out: &sil::RunOutput, wall_s: f64, dir: &Path) {
    let r = &out.report;
    println!(
        "scenario {} (seed {}), {:.0} s simulated in {:.2} s ({:.0}x real time)",
        r.scenario,
        r.seed,
        r.duration_s,
        wall_s,
        r.duration_s / wall_s.max(1e-9)
    );
    println!(
        "GLSDC fixes converged/failed: {}/{}; navigation samples: {}",
        r.glsdc_fixes.0, r.glsdc_fixes.1, r.nav_samples
    );
    println!();
    print_band_table(r);
    println!();
    if let Some(f) = &r.glsdc_first_failure {
        println!(
            "GLSDC first fails at t = {:.1} s, range {:.3} m = {:.1} sensor baselines",
            f.t_s, f.range_m, f.baselines
        );
    } else {
        println!("GLSDC never failed");
    }
    println!(
        "NEES position: {}; NIS: {}",
        r.nees.position.verdict, r.nis.verdict
    );
    let q = &r.requirement;
    println!("requirement (1 cm, 1 cm/s, 1 deg, II.D) over {} samples: {} (max {:.4} m, {:.4} m/s, {:.3} deg)",
        q.samples, if q.pass { "PASS" } else { "FAIL" }, q.max_position_error_m, q.max_velocity_error_m_s, q.max_attitude_error_deg);
    for f in &r.faults {
        println!(
            "fault {} sensor {:?} at {:.1} s: detected after {}",
            f.kind,
            f.sensor,
            f.start_s,
            f.detection_delay_s
                .map_or("never".into(), |d| format!("{d:.2} s"))
        );
    }
    println!("outputs in {}", dir.display());
}

/// Runs the SIL subcommand (`args` after `sil`), or the built-in case study for `[]`.
pub fn run(args: &[String]) -> Result<(), String> {
    if args.first().map(String::as_str) == Some("merge") {
        return merge(&args[1..]);
    }
    let a = parse(args)?;
    let scenario = load(a.scenario.as_deref())?;
    let out_dir = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&scenario.name));
    let backend = FswBackend::default();
    let base_seed = a.seed.unwrap_or(scenario.seed);
    match a.runs {
        None => {
            let t0 = Instant::now();
            let out = run_scenario_with(&backend, &scenario, base_seed, a.framing)
                .map_err(|e| e.to_string())?;
            let wall = t0.elapsed().as_secs_f64();
            write_run(&out_dir, &scenario, &out).map_err(|e| e.to_string())?;
            print_summary(&out, wall, &out_dir);
        }
        Some(runs) => {
            let seeds = shard_seeds(base_seed, runs, a.shard.0, a.shard.1);
            let t0 = Instant::now();
            let total = seeds.len();
            let progress = move |done: usize, total: usize| {
                let width = 40;
                let filled = done * width / total.max(1);
                eprint!(
                    "\r[{}{}] {done}/{total}",
                    "#".repeat(filled),
                    " ".repeat(width - filled)
                );
                if done == total {
                    eprintln!();
                }
            };
            let report = run_campaign(&backend, &scenario, &seeds, a.framing, &progress)
                .map_err(|e| e.to_string())?;
            std::fs::create_dir_all(&out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
            let path = out_dir.join("campaign.json");
            let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
            std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
            println!(
                "{} runs of {} in {:.1} s: {} passed ({:.1} %); {}",
                total,
                scenario.name,
                t0.elapsed().as_secs_f64(),
                report.passed,
                100.0 * report.pass_fraction,
                path.display()
            );
        }
    }
    Ok(())
}

fn merge(args: &[String]) -> Result<(), String> {
    let mut out: Option<PathBuf> = None;
    let mut parts = Vec::new();
    let mut i = 0;
    while i < args.len() {
        if args[i] == "--out" {
            out = Some(PathBuf::from(value(args, &mut i, "--out")?));
        } else {
            let p = Path::new(&args[i]).join("campaign.json");
            let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
            let c: CampaignReport =
                serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
            parts.push(c);
        }
        i += 1;
    }
    if parts.is_empty() {
        return Err("merge needs at least one shard directory".into());
    }
    let m = CampaignReport::merge(&parts).map_err(|e| e.to_string())?;
    let dir = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-merged", m.scenario)));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join("campaign.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&m).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "{} runs merged: {} passed ({:.1} %); {}",
        m.runs.len(),
        m.passed,
        100.0 * m.pass_fraction,
        path.display()
    );
    Ok(())
}

//! `fsw-app sil ...`: the software-in-the-loop front door, and the no-argument default
//! (`cargo run --release` runs the built-in case study end to end).

use sil::backend::FswBackend;
use sil::{run_campaign, shard_seeds, CampaignReport, Framing, Scenario};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The built-in scenario (section VI.B), so the front door works from any directory.
pub const CASE_STUDY_TOML: &str = include_str!("../../scenarios/case-study.toml");

/// `fsw-app sil ...`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SilCmd {
    #[command(subcommand)]
    merge: Option<SilSub>,
    #[command(flatten)]
    run: SilArgs,
}

#[derive(Debug, clap::Subcommand)]
enum SilSub {
    /// Merge the campaign.json of shards into one.
    Merge {
        /// Shard output directories (each holding a campaign.json).
        #[arg(required = true, value_name = "DIR")]
        dirs: Vec<PathBuf>,
        /// Directory for the merged campaign.json (default out/SCENARIO-merged).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
}

/// One run writes DIR/telemetry.bin, the decoded CSV, truth.csv, report.json and PNG
/// plots; --runs N runs a Monte Carlo campaign over seeds N..N+runs (all cores) and writes
/// DIR/campaign.json.
#[derive(Debug, clap::Args)]
struct SilArgs {
    /// Scenario file (the built-in case study when not given).
    #[arg(value_name = "SCENARIO.toml")]
    scenario: Option<PathBuf>,
    /// Output directory (default out/SCENARIO_NAME).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Seed (the scenario's when not given).
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Telemetry framing.
    #[arg(long, value_name = "ccsds|mavlink", default_value = "ccsds", value_parser = framing)]
    framing: Framing,
    /// Run a Monte Carlo campaign of N runs.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    runs: Option<u64>,
    /// Run only shard I of N of the campaign (for a batch scheduler).
    #[arg(long, value_name = "I/N", value_parser = shard, requires = "runs")]
    shard: Option<(u64, u64)>,
    /// The measurement the filter fuses, overriding the scenario's `[filter] fusion`:
    /// GLSDC's pose or the calibrated lines of sight (docs/fsw-core.md, "Fusion mode").
    #[arg(long, value_name = "pose|line-of-sight", value_parser = fusion)]
    fusion: Option<fsw_core::Fusion>,
}

impl Default for SilArgs {
    /// The no-argument run: the built-in case study with its own seed, CCSDS.
    fn default() -> Self {
        Self {
            scenario: None,
            out: None,
            seed: None,
            framing: Framing::Ccsds,
            runs: None,
            shard: None,
            fusion: None,
        }
    }
}

fn framing(s: &str) -> Result<Framing, String> {
    s.parse().map_err(|e| format!("{e}"))
}

fn fusion(s: &str) -> Result<fsw_core::Fusion, String> {
    use fsw_core::Fusion;
    [Fusion::Pose, Fusion::LineOfSight]
        .into_iter()
        .find(|f| f.name() == s)
        .ok_or_else(|| format!("'{s}' is not a fusion mode: pose or line-of-sight"))
}

fn shard(v: &str) -> Result<(u64, u64), String> {
    let (x, y) = v
        .split_once('/')
        .ok_or_else(|| format!("'{v}' is not I/N"))?;
    let (x, y): (u64, u64) = (
        x.parse().map_err(|_| format!("bad shard index '{x}'"))?,
        y.parse().map_err(|_| format!("bad shard count '{y}'"))?,
    );
    if y == 0 || x >= y {
        return Err(format!("{v}: need 0 <= I < N"));
    }
    Ok((x, y))
}

fn load(path: Option<&Path>) -> Result<Scenario, String> {
    match path {
        Some(p) => Scenario::from_file(p).map_err(|e| format!("{}: {e}", p.display())),
        None => Scenario::from_toml_str(CASE_STUDY_TOML)
            .map_err(|e| format!("built-in case study: {e}")),
    }
}

/// The per-band table of the summary, with a header that says what each column is.
fn band_table(s: &mut String, r: &sil::report::RunReport) {
    let _ = writeln!(
        s,
        "Per range band, after settling; filter figures unless marked glsdc:\n  \
         pos/vel/att rms: RMS of the error norm (m, m/s, deg);\n  \
         rng bias mm: mean of |r_est| - |r_true| (negative = short, toward the chaser);\n  \
         bias/sig: that mean over the standard deviation of the range error;\n  \
         in 3sig: share of samples with every position component within its own 3 sigma;\n  \
         NEES pos: mean position NEES (3 dof; about 3 when the covariance is honest);\n  \
         pcrb pos/att: the RMS error the posterior Cramer-Rao bound allows (m, deg), and\n  \
         /pcrb: the filter's RMS over it (1 = efficient; below 1 is possible, see docs/sil.md)."
    );
    let _ = writeln!(
        s,
        "{:>9} {:>9} | {:>10} {:>10} {:>10} | {:>10} {:>10} | {:>8} | {:>11} {:>8} {:>8} | {:>11} {:>8} | {:>10} {:>6} {:>9} {:>6}",
        "range m", "to m", "pos rms m", "vel rms", "att rms d", "glsdc pos", "glsdc att",
        "in 3sig", "rng bias mm", "bias/sig", "NEES pos", "glsdc bias", "bias/sig",
        "pcrb pos", "/pcrb", "pcrb att", "/pcrb"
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
        let _ = writeln!(
            s,
            "{:>9.3} {:>9.3} | {:>10.4} {:>10.4} {:>10.3} | {:>10.4} {:>10.3} | {:>8} | {:>11.2} {:>8.2} {:>8.2} | {:>11.2} {:>8.2} | {:>10.4} {:>6.2} {:>9.3} {:>6.2}",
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
            b.pcrb_position_rms_m,
            b.rms_over_pcrb_position,
            b.pcrb_attitude_rms_deg,
            b.rms_over_pcrb_attitude,
        );
    }
}

fn summary_text(r: &sil::report::RunReport, wall_s: f64, dir: &Path) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "scenario {} (seed {}), {:.0} s simulated in {:.2} s with its outputs ({:.0}x real time)",
        r.scenario,
        r.seed,
        r.duration_s,
        wall_s,
        r.duration_s / wall_s.max(1e-9)
    );
    let _ = writeln!(
        s,
        "GLSDC fixes converged/failed: {}/{}; navigation samples: {}",
        r.glsdc_fixes.0, r.glsdc_fixes.1, r.nav_samples
    );
    s.push('\n');
    band_table(&mut s, r);
    s.push('\n');
    if let Some(f) = &r.glsdc_first_failure {
        let _ = writeln!(
            s,
            "GLSDC first fails at t = {:.1} s, range {:.3} m = {:.1} sensor baselines",
            f.t_s, f.range_m, f.baselines
        );
    } else {
        let _ = writeln!(s, "GLSDC never failed");
    }
    let _ = writeln!(
        s,
        "Cramer-Rao: GLSDC error over its own covariance {:.2} (position) {:.2} (attitude); \
         filter RMS over the posterior bound {:.2} (position) {:.2} (attitude)",
        r.crb.glsdc_position_ratio,
        r.crb.glsdc_attitude_ratio,
        r.overall.rms_over_pcrb_position,
        r.overall.rms_over_pcrb_attitude
    );
    let _ = writeln!(
        s,
        "NEES position: {}; NIS: {}",
        r.nees.position.verdict, r.nis.verdict
    );
    let q = &r.requirement;
    let _ = writeln!(
        s,"requirement (1 cm, 1 cm/s, 1 deg, II.D) over {} samples: {} (max {:.4} m, {:.4} m/s, {:.3} deg)",
        q.samples, if q.pass { "PASS" } else { "FAIL" }, q.max_position_error_m, q.max_velocity_error_m_s, q.max_attitude_error_deg);
    for f in &r.faults {
        let _ = writeln!(
            s,
            "fault {} sensor {:?} at {:.1} s: detected after {}",
            f.kind,
            f.sensor,
            f.start_s,
            f.detection_delay_s
                .map_or("never".into(), |d| format!("{d:.2} s"))
        );
    }
    let _ = writeln!(s, "outputs in {}", dir.display());
    s
}

/// The no-argument default: the built-in case study, one run.
pub fn run_case_study() -> Result<(), String> {
    run_sil(&SilArgs::default())
}

/// Runs `fsw-app sil ...`.
pub fn run(cmd: &SilCmd) -> Result<(), String> {
    match &cmd.merge {
        Some(SilSub::Merge { dirs, out }) => merge(dirs, out.as_deref()),
        None => run_sil(&cmd.run),
    }
}

fn run_sil(a: &SilArgs) -> Result<(), String> {
    let mut scenario = load(a.scenario.as_deref())?;
    if let Some(f) = a.fusion {
        scenario
            .filter
            .get_or_insert(sil::scenario::FilterTuning {
                accel_psd_m2_s3: None,
                angular_accel_psd_rad2_s3: None,
                fusion: f,
                init_window_fixes: None,
            })
            .fusion = f;
    }
    let out_dir = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&scenario.name));
    let backend = FswBackend::default();
    let base_seed = a.seed.unwrap_or(scenario.seed);
    match a.runs {
        None => {
            // Streamed to the directory as the run goes, so memory stays bounded however
            // long the scenario (docs/sil.md); the wall time includes writing the outputs.
            let t0 = Instant::now();
            let (report, _files) =
                sil::output::run_to_dir(&backend, &scenario, base_seed, a.framing, &out_dir)
                    .map_err(|e| e.to_string())?;
            let wall = t0.elapsed().as_secs_f64();
            crate::print(&summary_text(&report, wall, &out_dir))?;
        }
        Some(runs) => {
            let (index, shards) = a.shard.unwrap_or((0, 1));
            let seeds = shard_seeds(base_seed, runs, index, shards);
            let t0 = Instant::now();
            let total = seeds.len();
            // indicatif draws only when stderr is a terminal (no `\r` into a log file).
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template("[{bar:40}] {pos}/{len} runs, {elapsed}")
                    .map_err(|e| e.to_string())?
                    .progress_chars("#>-"),
            );
            let progress = |done: usize, _total: usize| bar.set_position(done as u64);
            let report = run_campaign(&backend, &scenario, &seeds, a.framing, &progress)
                .map_err(|e| e.to_string())?;
            bar.finish_and_clear();
            std::fs::create_dir_all(&out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
            let path = out_dir.join("campaign.json");
            let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
            std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
            crate::print(&format!(
                "{} runs of {} in {:.1} s: {} passed ({:.1} %); {}\n",
                total,
                scenario.name,
                t0.elapsed().as_secs_f64(),
                report.passed,
                100.0 * report.pass_fraction,
                path.display()
            ))?;
        }
    }
    Ok(())
}

fn merge(dirs: &[PathBuf], out: Option<&Path>) -> Result<(), String> {
    let mut parts = Vec::new();
    for d in dirs {
        let p = d.join("campaign.json");
        let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        let c: CampaignReport =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
        parts.push(c);
    }
    if parts.is_empty() {
        return Err("merge needs at least one shard directory".into());
    }
    let m = CampaignReport::merge(&parts).map_err(|e| e.to_string())?;
    let dir = out.map_or_else(
        || PathBuf::from("out").join(format!("{}-merged", m.scenario)),
        Path::to_path_buf,
    );
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join("campaign.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&m).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    crate::print(&format!(
        "{} runs merged: {} passed ({:.1} %); {}\n",
        m.runs.len(),
        m.passed,
        100.0 * m.pass_fraction,
        path.display()
    ))
}

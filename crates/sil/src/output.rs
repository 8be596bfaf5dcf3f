//! Writing a run's outputs (after the run, never inside the loop) and running Monte Carlo
//! campaigns over seeds with rayon.
//!
//! One run directory holds `telemetry.bin` (the framed bytes as emitted), `telemetry.csv`
//! (decoded filter samples), `truth.csv`, `report.json` and PNG plots: position and
//! attitude error against time with the filter's ±3σ bounds (Figs 70-71), the initial
//! transient (Figs 72-73), velocity and rate errors, and errors against range.

use crate::observe::{NavSample, Observation};
use crate::report::{nav_errors, RunReport};
use crate::run::{run_scenario_with, Framing, RunOutput, SilBackend, SilError};
use crate::scenario::Scenario;
use crate::stats::{Chi2Stats, ErrorStats};
use crate::truth::Truth;
use plot::{LineChart, Stroke};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn sigma3(c: &Option<[[f64; 3]; 3]>, k: usize) -> f64 {
    c.as_ref()
        .map_or(f64::NAN, |p| 3.0 * p[k][k].max(0.0).sqrt())
}

/// Writes all outputs of one run into `dir`; returns the files written.
pub fn write_run(
    dir: &Path,
    scenario: &Scenario,
    out: &RunOutput,
) -> Result<Vec<PathBuf>, SilError> {
    std::fs::create_dir_all(dir)?;
    let mut files = Vec::new();
    let mut put = |name: &str, bytes: &[u8]| -> Result<(), SilError> {
        let p = dir.join(name);
        std::fs::write(&p, bytes)?;
        files.push(p);
        Ok(())
    };
    put("telemetry.bin", &out.telemetry)?;
    put("truth.csv", truth_csv(out).as_bytes())?;
    put("telemetry.csv", nav_csv(out).as_bytes())?;
    let json =
        serde_json::to_string_pretty(&out.report).map_err(|e| SilError::Setup(e.to_string()))?;
    put("report.json", json.as_bytes())?;
    files.extend(write_plots(dir, scenario, out)?);
    Ok(files)
}

/// Truth at the navigation rate: `t_s, x_m.., vx_m_s.., mrp.., wx_rad_s.., range_m`.
pub fn truth_csv(out: &RunOutput) -> String {
    let mut s = String::from(
        "t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,mrp1,mrp2,mrp3,wx_rad_s,wy_rad_s,wz_rad_s,range_m\n",
    );
    for t in &out.truth {
        let p = t.position_m;
        let v = t.velocity_m_s;
        let a = t.attitude.0;
        let w = t.rate_rad_s;
        let _ =
            writeln!(
            s,
            "{:.6},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}",
            t.t_s, p.x, p.y, p.z, v.x, v.y, v.z, a.x, a.y, a.z, w.x, w.y, w.z, t.range_m()
        );
    }
    s
}

fn nav_samples(out: &RunOutput) -> impl Iterator<Item = &NavSample> {
    out.observations.iter().filter_map(|o| match o {
        Observation::Nav(n) => Some(n),
        _ => None,
    })
}

/// Decoded filter samples with their 3σ.
pub fn nav_csv(out: &RunOutput) -> String {
    let mut s = String::from(
        "t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,mrp1,mrp2,mrp3,wx_rad_s,wy_rad_s,wz_rad_s,x_3sigma_m,y_3sigma_m,z_3sigma_m,att1_3sigma_rad,att2_3sigma_rad,att3_3sigma_rad\n",
    );
    for n in nav_samples(out) {
        let p = n.position_m;
        let v = n.velocity_m_s;
        let a = n.attitude_mrp;
        let w = n.rate_rad_s;
        let _ = writeln!(
            s,
            "{:.6},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}",
            n.t_us as f64 * 1e-6,
            p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2], w[0], w[1], w[2],
            sigma3(&n.position_cov_m2, 0), sigma3(&n.position_cov_m2, 1), sigma3(&n.position_cov_m2, 2),
            sigma3(&n.attitude_cov_rad2, 0), sigma3(&n.attitude_cov_rad2, 1), sigma3(&n.attitude_cov_rad2, 2),
        );
    }
    s
}

/// Error component series of one state block: `(t or range, error)` per axis and the ±3σ.
struct Block {
    axes: [Vec<(f64, f64)>; 3],
    bands: [Vec<(f64, f64, f64)>; 3],
    norm_vs_range: Vec<(f64, f64)>,
}

fn blocks(scenario: &Scenario, out: &RunOutput) -> Result<[Block; 4], SilError> {
    let truth = Truth::new(scenario, &crate::run::run_randomness(scenario, out.seed).1)?;
    let mk = || Block {
        axes: Default::default(),
        bands: Default::default(),
        norm_vs_range: Vec::new(),
    };
    let mut b = [mk(), mk(), mk(), mk()];
    // Units for plotting: m, m/s, deg, deg/s.
    let scale = [
        1.0,
        1.0,
        180.0 / std::f64::consts::PI,
        180.0 / std::f64::consts::PI,
    ];
    for n in nav_samples(out) {
        let t_s = n.t_us as f64 * 1e-6;
        let st = truth.state(t_s);
        let e = nav_errors(n, &st);
        let covs = [
            &n.position_cov_m2,
            &n.velocity_cov_m2_s2,
            &n.attitude_cov_rad2,
            &n.rate_cov_rad2_s2,
        ];
        for k in 0..4 {
            #[allow(clippy::needless_range_loop)] // three parallel arrays per axis
            for a in 0..3 {
                b[k].axes[a].push((t_s, e[k][a] * scale[k]));
                let s3 = sigma3(covs[k], a) * scale[k];
                if s3.is_finite() {
                    b[k].bands[a].push((t_s, -s3, s3));
                }
            }
            b[k].norm_vs_range
                .push((st.range_m(), e[k].norm() * scale[k]));
        }
    }
    Ok(b)
}

/// Writes the PNG plots; returns their paths.
pub fn write_plots(
    dir: &Path,
    scenario: &Scenario,
    out: &RunOutput,
) -> Result<Vec<PathBuf>, SilError> {
    let b = blocks(scenario, out)?;
    let names = [
        ("position", "position error [m]", "Fig. 70"),
        ("velocity", "velocity error [m/s]", ""),
        ("attitude", "attitude error [deg]", "Fig. 71"),
        ("rate", "rate error [deg/s]", ""),
    ];
    let transient = scenario.report.initial_transient_s;
    let axis = ["x", "y", "z"];
    let mut files = Vec::new();
    let to_err = |e: plot::PlotError| SilError::Setup(e.to_string());
    for (k, (name, ylabel, fig)) in names.iter().enumerate() {
        for (suffix, limit) in [("time", f64::INFINITY), ("transient", transient)] {
            let title = match (suffix, *fig) {
                ("time", "") => format!("{}: {name} error vs time", out.scenario),
                ("time", f) => format!("{}: {name} error vs time (cf. {f})", out.scenario),
                _ => format!("{}: {name} error, first {transient} s", out.scenario),
            };
            let mut c = LineChart::new(title).x_label("time [s]").y_label(*ylabel);
            for (a, name) in axis.iter().enumerate() {
                let pts: Vec<(f64, f64)> = b[k].axes[a]
                    .iter()
                    .copied()
                    .filter(|p| p.0 <= limit)
                    .collect();
                c = c.series(*name, &pts);
            }
            for (a, name) in axis.iter().enumerate() {
                let band: Vec<(f64, f64, f64)> = b[k].bands[a]
                    .iter()
                    .copied()
                    .filter(|p| p.0 <= limit)
                    .collect();
                if !band.is_empty() {
                    c = c.band_lines(format!("±3σ {name}"), &band, Stroke::Dashed);
                }
            }
            let p = dir.join(format!("{name}_{suffix}.png"));
            c.write_png(&p).map_err(to_err)?;
            files.push(p);
        }
        let p = dir.join(format!("{name}_vs_range.png"));
        LineChart::new(format!("{}: |{name} error| vs range", out.scenario))
            .x_label("range [m]")
            .y_label(*ylabel)
            .series(format!("|{name} error|"), &b[k].norm_vs_range)
            .write_png(&p)
            .map_err(to_err)?;
        files.push(p);
    }
    Ok(files)
}

/// One run's line in a campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Seed.
    pub seed: u64,
    /// Requirement met.
    pub pass: bool,
    /// Largest errors judged `[m, m/s, deg]`.
    pub max_errors: [f64; 3],
    /// First GLSDC failure range, m.
    pub glsdc_first_failure_range_m: Option<f64>,
}

/// A campaign (or a shard of one) and its merge.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CampaignReport {
    /// Scenario.
    pub scenario: String,
    /// Runs, sorted by seed.
    pub runs: Vec<RunSummary>,
    /// Passing runs.
    pub passed: u64,
    /// Fraction passing.
    #[serde(with = "crate::stats::nan_null")]
    pub pass_fraction: f64,
    /// All runs' filter position errors in the requirement region.
    pub position_m: ErrorStats,
    /// Velocity.
    pub velocity_m_s: ErrorStats,
    /// Attitude.
    pub attitude_deg: ErrorStats,
    /// Position NEES over all runs.
    pub nees_position: Chi2Stats,
}

impl CampaignReport {
    fn add(&mut self, r: &RunReport) {
        self.scenario = r.scenario.clone();
        let q = &r.requirement;
        self.runs.push(RunSummary {
            seed: r.seed,
            pass: q.pass,
            max_errors: [
                q.max_position_error_m,
                q.max_velocity_error_m_s,
                q.max_attitude_error_deg,
            ],
            glsdc_first_failure_range_m: r.glsdc_first_failure.as_ref().map(|f| f.range_m),
        });
        self.position_m.merge(&r.overall.position_m);
        self.velocity_m_s.merge(&r.overall.velocity_m_s);
        self.attitude_deg.merge(&r.overall.attitude_deg);
        self.nees_position.merge(&r.nees.position.stats);
        self.finish();
    }

    fn finish(&mut self) {
        self.runs.sort_by_key(|r| r.seed);
        self.runs.dedup_by_key(|r| r.seed);
        self.passed = self.runs.iter().filter(|r| r.pass).count() as u64;
        self.pass_fraction = if self.runs.is_empty() {
            f64::NAN
        } else {
            self.passed as f64 / self.runs.len() as f64
        };
    }

    /// Merges shard reports of one scenario (`fsw-app sil merge`).
    pub fn merge(parts: &[CampaignReport]) -> Result<CampaignReport, SilError> {
        let mut m = CampaignReport::default();
        for p in parts {
            if !m.scenario.is_empty() && !p.scenario.is_empty() && m.scenario != p.scenario {
                return Err(SilError::Setup(format!(
                    "cannot merge campaigns of different scenarios ({} and {})",
                    m.scenario, p.scenario
                )));
            }
            if m.scenario.is_empty() {
                m.scenario = p.scenario.clone();
            }
            m.runs.extend(p.runs.iter().cloned());
            m.position_m.merge(&p.position_m);
            m.velocity_m_s.merge(&p.velocity_m_s);
            m.attitude_deg.merge(&p.attitude_deg);
            m.nees_position.merge(&p.nees_position);
        }
        m.finish();
        Ok(m)
    }
}

/// The seeds of shard `index` of `count` for a campaign of `runs` runs from `base_seed`:
/// run `k` (seed `base_seed + k`) belongs to shard `k % count`.
pub fn shard_seeds(base_seed: u64, runs: u64, index: u64, count: u64) -> Vec<u64> {
    if count == 0 || index >= count {
        return Vec::new();
    }
    (0..runs)
        .filter(|k| k % count == index)
        .map(|k| base_seed.wrapping_add(k))
        .collect()
}

/// Runs the given seeds in parallel (rayon) and summarises them; `progress(done, total)`
/// is called after each run (from worker threads).
pub fn run_campaign<B: SilBackend>(
    backend: &B,
    scenario: &Scenario,
    seeds: &[u64],
    framing: Framing,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CampaignReport, SilError> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    let reports: Vec<Result<RunReport, SilError>> = seeds
        .par_iter()
        .map(|seed| {
            let r = run_scenario_with(backend, scenario, *seed, framing).map(|o| o.report);
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(d, seeds.len());
            r
        })
        .collect();
    let mut c = CampaignReport {
        scenario: scenario.name.clone(),
        ..CampaignReport::default()
    };
    for r in reports {
        c.add(&r?);
    }
    Ok(c)
}

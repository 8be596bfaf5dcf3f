//! Writing a run's outputs (after the run, never inside the loop) and running Monte Carlo
//! campaigns over seeds with rayon.
//!
//! One run directory holds `telemetry.bin` (the framed bytes as emitted), `telemetry.csv`
//! (decoded filter samples), `truth.csv`, `report.json` and PNG plots: position and
//! attitude error against time with the filter's ±3σ bounds (Figs 70-71), the initial
//! transient (Figs 72-73), velocity and rate errors, and errors against range.

use crate::observe::{NavSample, Observation};
use crate::report::{build_report_with, nav_errors, RunReport};
use crate::run::{Framing, RunOutput, SilBackend, SilError, Sim, TelemetryDecoder};
use crate::scenario::Scenario;
use crate::stats::{Chi2Stats, ErrorStats};
use crate::truth::{Truth, TruthState};
use plot::{LineChart, Stroke};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::Write as _;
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
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let mut files = Vec::new();
    let mut put = |name: &str, bytes: &[u8]| -> Result<(), SilError> {
        let p = dir.join(name);
        std::fs::write(&p, bytes).map_err(|e| io_error(&p, e))?;
        files.push(p);
        Ok(())
    };
    put("telemetry.bin", &out.telemetry)?;
    put("truth.csv", truth_csv(out).as_bytes())?;
    put("telemetry.csv", nav_csv(out).as_bytes())?;
    put("report.json", report_json(&out.report)?.as_bytes())?;
    files.extend(write_plots(dir, scenario, out)?);
    Ok(files)
}

fn report_json(r: &RunReport) -> Result<String, SilError> {
    serde_json::to_string_pretty(r)
        .map_err(|e| SilError::Setup(format!("report.json could not be written: {e}")))
}

fn io_error(path: &Path, e: std::io::Error) -> SilError {
    SilError::Output {
        path: path.to_path_buf(),
        error: e,
    }
}

const TRUTH_HEADER: &str =
    "t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,mrp1,mrp2,mrp3,wx_rad_s,wy_rad_s,wz_rad_s,range_m\n";
const NAV_HEADER: &str = "t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,mrp1,mrp2,mrp3,wx_rad_s,wy_rad_s,wz_rad_s,x_3sigma_m,y_3sigma_m,z_3sigma_m,att1_3sigma_rad,att2_3sigma_rad,att3_3sigma_rad\n";

/// One `truth.csv` row.
fn write_truth_row(w: &mut (impl std::io::Write + ?Sized), t: &TruthState) -> std::io::Result<()> {
    let p = t.position_m;
    let v = t.velocity_m_s;
    let a = t.attitude.0;
    let r = t.rate_rad_s;
    writeln!(
        w,
        "{:.6},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}",
        t.t_s,
        p.x,
        p.y,
        p.z,
        v.x,
        v.y,
        v.z,
        a.x,
        a.y,
        a.z,
        r.x,
        r.y,
        r.z,
        t.range_m()
    )
}

/// One `telemetry.csv` row.
fn write_nav_row(w: &mut (impl std::io::Write + ?Sized), n: &NavSample) -> std::io::Result<()> {
    let p = n.position_m;
    let v = n.velocity_m_s;
    let a = n.attitude_mrp;
    let r = n.rate_rad_s;
    writeln!(
        w,
        "{:.6},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}",
        n.t_us as f64 * 1e-6,
        p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2], r[0], r[1], r[2],
        sigma3(&n.position_cov_m2, 0), sigma3(&n.position_cov_m2, 1), sigma3(&n.position_cov_m2, 2),
        sigma3(&n.attitude_cov_rad2, 0), sigma3(&n.attitude_cov_rad2, 1), sigma3(&n.attitude_cov_rad2, 2),
    )
}

fn csv_string<T>(header: &str, rows: impl Iterator<Item = T>, row: fn(&mut Vec<u8>, T)) -> String {
    let mut buf = header.as_bytes().to_vec();
    for r in rows {
        row(&mut buf, r);
    }
    // Every row is ASCII from `format!` of numbers.
    String::from_utf8_lossy(&buf).into_owned()
}

/// Truth at the navigation rate: `t_s, x_m.., vx_m_s.., mrp.., wx_rad_s.., range_m`.
pub fn truth_csv(out: &RunOutput) -> String {
    csv_string(TRUTH_HEADER, out.truth.iter(), |b, t| {
        let _ = write_truth_row(b, t);
    })
}

fn nav_samples(out: &RunOutput) -> impl Iterator<Item = &NavSample> {
    out.observations.iter().filter_map(nav_of)
}

fn nav_of(o: &Observation) -> Option<&NavSample> {
    match o {
        Observation::Nav(n) => Some(n),
        _ => None,
    }
}

/// Decoded filter samples with their 3σ.
pub fn nav_csv(out: &RunOutput) -> String {
    csv_string(NAV_HEADER, nav_samples(out), |b, n| {
        let _ = write_nav_row(b, n);
    })
}

/// Most points a plot series keeps: a longer run's samples are thinned to every k-th
/// (the same k for every series), so plotting stays bounded in memory; the shipped
/// scenarios (at most a few thousand samples) are plotted whole.
pub const MAX_PLOT_POINTS: u64 = 20_000;

/// Error component series of one state block: `(t or range, error)` per axis and the ±3σ.
#[derive(Default)]
struct Block {
    axes: [Vec<(f64, f64)>; 3],
    bands: [Vec<(f64, f64, f64)>; 3],
    norm_vs_range: Vec<(f64, f64)>,
}

/// The plotted error series, gathered one navigation sample at a time.
struct PlotSeries {
    blocks: [Block; 4],
    stride: u64,
    seen: u64,
}

impl PlotSeries {
    fn new(scenario: &Scenario) -> Self {
        let expected = (scenario.duration_s * scenario.app.nav_rate_hz).ceil() as u64;
        Self {
            blocks: Default::default(),
            stride: expected.div_ceil(MAX_PLOT_POINTS).max(1),
            seen: 0,
        }
    }

    fn add(&mut self, n: &NavSample, truth: &Truth) {
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(self.stride) {
            return;
        }
        // Units for plotting: m, m/s, deg, deg/s.
        let scale = [
            1.0,
            1.0,
            180.0 / std::f64::consts::PI,
            180.0 / std::f64::consts::PI,
        ];
        let t_s = n.t_us as f64 * 1e-6;
        let st = truth.state(t_s);
        let e = nav_errors(n, &st);
        let covs = [
            &n.position_cov_m2,
            &n.velocity_cov_m2_s2,
            &n.attitude_cov_rad2,
            &n.rate_cov_rad2_s2,
        ];
        for (k, b) in self.blocks.iter_mut().enumerate() {
            #[allow(clippy::needless_range_loop)] // three parallel arrays per axis
            for a in 0..3 {
                b.axes[a].push((t_s, e[k][a] * scale[k]));
                let s3 = sigma3(covs[k], a) * scale[k];
                if s3.is_finite() {
                    b.bands[a].push((t_s, -s3, s3));
                }
            }
            b.norm_vs_range.push((st.range_m(), e[k].norm() * scale[k]));
        }
    }
}

/// Writes the PNG plots; returns their paths.
pub fn write_plots(
    dir: &Path,
    scenario: &Scenario,
    out: &RunOutput,
) -> Result<Vec<PathBuf>, SilError> {
    let truth = Truth::new(scenario, &crate::run::run_randomness(scenario, out.seed).1)?;
    let mut series = PlotSeries::new(scenario);
    for n in nav_samples(out) {
        series.add(n, &truth);
    }
    plot_series(dir, scenario, &series)
}

fn plot_series(
    dir: &Path,
    scenario: &Scenario,
    series: &PlotSeries,
) -> Result<Vec<PathBuf>, SilError> {
    let b = &series.blocks;
    let names = [
        ("position", "position error [m]", "Fig. 70"),
        ("velocity", "velocity error [m/s]", ""),
        ("attitude", "attitude error [deg]", "Fig. 71"),
        ("rate", "rate error [deg/s]", ""),
    ];
    let transient = scenario.report.initial_transient_s;
    let axis = ["x", "y", "z"];
    let name0 = &scenario.name;
    let mut files = Vec::new();
    for (k, (name, ylabel, fig)) in names.iter().enumerate() {
        for (suffix, limit) in [("time", f64::INFINITY), ("transient", transient)] {
            let title = match (suffix, *fig) {
                ("time", "") => format!("{name0}: {name} error vs time"),
                ("time", f) => format!("{name0}: {name} error vs time (cf. {f})"),
                _ => format!("{name0}: {name} error, first {transient} s"),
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
            c.write_png(&p).map_err(|e| plot_error(&p, e))?;
            files.push(p);
        }
        let p = dir.join(format!("{name}_vs_range.png"));
        LineChart::new(format!("{name0}: |{name} error| vs range"))
            .x_label("range [m]")
            .y_label(*ylabel)
            .series(format!("|{name} error|"), &b[k].norm_vs_range)
            .write_png(&p)
            .map_err(|e| plot_error(&p, e))?;
        files.push(p);
    }
    Ok(files)
}

fn plot_error(path: &Path, e: plot::PlotError) -> SilError {
    SilError::Setup(format!("plot {} could not be drawn: {e}", path.display()))
}

/// Runs one scenario with one seed and streams its outputs into `dir` as the run goes
/// (the same files as [`write_run`], byte for byte while a run's samples fit
/// [`MAX_PLOT_POINTS`]): each tick's telemetry is appended to `telemetry.bin` and decoded
/// on the spot, truth and decoded samples go straight to their CSV files, and the report
/// is folded over the decoded samples as they come. Memory stays bounded whatever the
/// duration (docs/sil.md, "Long runs").
pub fn run_to_dir<B: SilBackend>(
    backend: &B,
    scenario: &Scenario,
    seed: u64,
    framing: Framing,
    dir: &Path,
) -> Result<(RunReport, Vec<PathBuf>), SilError> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let mut f = RunFiles {
        telemetry: OutFile::create(dir, "telemetry.bin", "")?,
        truth_csv: OutFile::create(dir, "truth.csv", TRUTH_HEADER)?,
        nav_csv: OutFile::create(dir, "telemetry.csv", NAV_HEADER)?,
        plots: PlotSeries::new(scenario),
    };
    let report = stream_run(backend, scenario, seed, framing, Some(&mut f), true)?;
    let mut written = Vec::new();
    for out in [f.telemetry, f.truth_csv, f.nav_csv] {
        written.push(out.finish()?);
    }
    let p = dir.join("report.json");
    std::fs::write(&p, report_json(&report)?).map_err(|e| io_error(&p, e))?;
    written.push(p);
    written.extend(plot_series(dir, scenario, &f.plots)?);
    Ok((report, written))
}

/// The report of one run, its samples folded as they are decoded and nothing kept
/// (campaigns: memory per worker stays bounded whatever the duration). Campaigns keep no
/// band figures, so this report has no posterior Cramér-Rao bound (its keys are null):
/// [`run_to_dir`] and `run_scenario_with` compute it.
pub fn run_report<B: SilBackend>(
    backend: &B,
    scenario: &Scenario,
    seed: u64,
    framing: Framing,
) -> Result<RunReport, SilError> {
    stream_run(backend, scenario, seed, framing, None, false)
}

fn stream_run<B: SilBackend>(
    backend: &B,
    scenario: &Scenario,
    seed: u64,
    framing: Framing,
    files: Option<&mut RunFiles>,
    with_pcrb: bool,
) -> Result<RunReport, SilError> {
    scenario.validate()?;
    let (sensor_seeds, offsets) = crate::run::run_randomness(scenario, seed);
    let truth = Truth::new(scenario, &offsets)?;
    let sim = Sim::new(backend, scenario, &truth, &sensor_seeds, framing)?;
    let mut stream = Streamed {
        sim,
        decoder: backend.decoder(framing),
        tick: Vec::with_capacity(4096),
        decoded: Vec::new(),
        pending: std::collections::VecDeque::new(),
        files,
        truth: &truth,
        error: None,
    };
    let report = build_report_with(scenario, seed, &truth, &mut stream, with_pcrb);
    match stream.error.take() {
        Some(e) => Err(e),
        None => Ok(report),
    }
}

/// A buffered output file that remembers its path for error messages.
struct OutFile {
    path: PathBuf,
    w: std::io::BufWriter<std::fs::File>,
}

impl OutFile {
    fn create(dir: &Path, name: &str, header: &str) -> Result<Self, SilError> {
        let path = dir.join(name);
        let f = std::fs::File::create(&path).map_err(|e| io_error(&path, e))?;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
        w.write_all(header.as_bytes())
            .map_err(|e| io_error(&path, e))?;
        Ok(Self { path, w })
    }

    fn write(
        &mut self,
        f: impl FnOnce(&mut dyn std::io::Write) -> std::io::Result<()>,
    ) -> Result<(), SilError> {
        f(&mut self.w).map_err(|e| io_error(&self.path, e))
    }

    fn finish(mut self) -> Result<PathBuf, SilError> {
        self.w.flush().map_err(|e| io_error(&self.path, e))?;
        Ok(self.path)
    }
}

/// Where a streaming run's outputs go.
struct RunFiles {
    telemetry: OutFile,
    truth_csv: OutFile,
    nav_csv: OutFile,
    plots: PlotSeries,
}

/// The decoded samples of a streaming run, produced by stepping the simulation as the
/// report asks for them; every tick's outputs are written on the way.
struct Streamed<'t, 'f, B: SilBackend> {
    sim: Sim<'t, B>,
    decoder: B::Decoder,
    tick: Vec<u8>,
    decoded: Vec<Observation>,
    pending: std::collections::VecDeque<Observation>,
    files: Option<&'f mut RunFiles>,
    truth: &'t Truth,
    error: Option<SilError>,
}

impl<B: SilBackend> Streamed<'_, '_, B> {
    /// One tick: its telemetry and truth written, its packets decoded into `pending`.
    /// `false` after the last tick or on the first write error (kept in `error`).
    fn step(&mut self) -> bool {
        if self.error.is_some() {
            return false;
        }
        self.tick.clear();
        let Some(nav) = self.sim.tick(&mut self.tick) else {
            return false;
        };
        if let Some(f) = self.files.as_deref_mut() {
            let tick = &self.tick;
            let wrote = f
                .telemetry
                .write(|w| w.write_all(tick))
                .and_then(|()| match nav {
                    Some(state) => f.truth_csv.write(|w| write_truth_row(w, &state)),
                    None => Ok(()),
                });
            if let Err(e) = wrote {
                self.error = Some(e);
                return false;
            }
        }
        // Each tick's telemetry is whole packets, and a solution's covariance packet
        // follows it in the same tick, so decoding tick by tick pairs them as decoding the
        // whole stream does (tests/run_to_dir.rs compares the two).
        self.decoder.decode(&self.tick, &mut self.decoded);
        self.pending.extend(self.decoded.drain(..));
        true
    }
}

impl<B: SilBackend> Iterator for Streamed<'_, '_, B> {
    type Item = Observation;

    fn next(&mut self) -> Option<Observation> {
        loop {
            if let Some(o) = self.pending.pop_front() {
                if let (Observation::Nav(n), Some(f)) = (&o, self.files.as_deref_mut()) {
                    if let Err(e) = f.nav_csv.write(|w| write_nav_row(w, n)) {
                        self.error = Some(e);
                        return None;
                    }
                    f.plots.add(n, self.truth);
                }
                return Some(o);
            }
            if !self.step() {
                return None;
            }
        }
    }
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
            let r = run_report(backend, scenario, *seed, framing);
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

//! The run report (`report.json`): errors by range band, NEES/NIS with chi-square
//! verdicts, GLSDC error against its own covariance (the Cramér-Rao bound of the fix), the
//! range at which GLSDC first fails, faults with detection and recovery, and pass or fail
//! against the 1 cm / 1 cm/s / 1 deg requirement of section II.D.
//!
//! Truth is a deterministic function of time, so every decoded sample is compared with
//! the truth at its own time stamp.

use crate::observe::{Cov3, EventSample, NavSample, Observation, PoseSample, PoseStatus};
use crate::scenario::{FaultConfig, Scenario};
use crate::stats::{chi2_quantile, mean_chi2_bounds, Chi2Stats, ErrorStats, SignedStats};
use crate::truth::{attitude_error_vector_rad, Truth, TruthState};
use nalgebra::{Matrix3, Vector3};
use nav_types::Mrp;
use serde::{Deserialize, Serialize};

/// Significance of the chi-square verdicts (two-sided 95 %).
pub const ALPHA: f64 = 0.05;
/// Window after a fault ends within which recovery is sought, s.
pub const RECOVERY_WINDOW_S: f64 = 60.0;

/// Statistics of one range band.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BandStats {
    /// Lower edge, m.
    pub range_min_m: f64,
    /// Upper edge, m (`null` in JSON for the open-ended "overall" band).
    #[serde(with = "crate::stats::nan_null_inf")]
    pub range_max_m: f64,
    /// Filter position error, m.
    pub position_m: ErrorStats,
    /// Filter velocity error, m/s.
    pub velocity_m_s: ErrorStats,
    /// Filter attitude error, deg.
    pub attitude_deg: ErrorStats,
    /// Filter rate error, deg/s.
    pub rate_deg_s: ErrorStats,
    /// GLSDC position error, m.
    pub glsdc_position_m: ErrorStats,
    /// GLSDC attitude error, deg.
    pub glsdc_attitude_deg: ErrorStats,
    /// Filter range error `|r̂| − |r|`, m (signed: negative is short, toward the chaser).
    #[serde(default)]
    pub range_error_m: SignedStats,
    /// Filter range bias: the mean of `range_error_m`, m.
    #[serde(default, with = "crate::stats::nan_null")]
    pub range_bias_m: f64,
    /// Filter range bias in standard deviations of the range error about its mean (issue
    /// 17's target is |bias| <= 0.3 sigma).
    #[serde(default, with = "crate::stats::nan_null")]
    pub range_bias_sigma: f64,
    /// GLSDC range error `|X̂_r| − |X_r|`, m.
    #[serde(default)]
    pub glsdc_range_error_m: SignedStats,
    /// GLSDC range bias, m.
    #[serde(default, with = "crate::stats::nan_null")]
    pub glsdc_range_bias_m: f64,
    /// GLSDC range bias in standard deviations of its range error.
    #[serde(default, with = "crate::stats::nan_null")]
    pub glsdc_range_bias_sigma: f64,
    /// Filter position NEES (3 dof) in this band.
    #[serde(default)]
    pub nees_position: Chi2Stats,
    /// Running sums of the posterior Cramér-Rao bound and of the filter's squared errors
    /// at the same samples (`crate::pcrb`; issue 17).
    #[serde(default)]
    pub pcrb: PcrbSums,
    /// RMS position error the PCRB allows: `sqrt(mean tr P_pos)`, m.
    #[serde(default, with = "crate::stats::nan_null")]
    pub pcrb_position_rms_m: f64,
    /// The filter's RMS position error over the PCRB's (target <= 1.5).
    #[serde(default, with = "crate::stats::nan_null")]
    pub rms_over_pcrb_position: f64,
    /// RMS attitude error the PCRB allows, deg.
    #[serde(default, with = "crate::stats::nan_null")]
    pub pcrb_attitude_rms_deg: f64,
    /// The filter's RMS attitude error over the PCRB's.
    #[serde(default, with = "crate::stats::nan_null")]
    pub rms_over_pcrb_attitude: f64,
}

/// Sums over the filter samples at which the posterior Cramér-Rao bound exists (from the
/// first fix on), so bound and error are averaged over the same samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PcrbSums {
    /// Samples.
    pub count: u64,
    /// Sum of the bound's position trace, m².
    pub bound_position_m2: f64,
    /// Sum of the bound's attitude trace, rad².
    pub bound_attitude_rad2: f64,
    /// Sum of the filter's squared position error, m².
    pub error_position_m2: f64,
    /// Sum of the filter's squared attitude error, rad².
    pub error_attitude_rad2: f64,
}

impl PcrbSums {
    /// Adds one sample: the bound's traces and the filter's position and attitude errors.
    pub fn add(&mut self, bound: (f64, f64), e_pos: &Vector3<f64>, e_att: &Vector3<f64>) {
        if bound.0.is_finite() && bound.1.is_finite() {
            self.count += 1;
            self.bound_position_m2 += bound.0;
            self.bound_attitude_rad2 += bound.1;
            self.error_position_m2 += e_pos.norm_squared();
            self.error_attitude_rad2 += e_att.norm_squared();
        }
    }

    /// `(PCRB position RMS m, filter/PCRB, PCRB attitude RMS deg, filter/PCRB)`; NaN
    /// without samples.
    pub fn figures(&self) -> [f64; 4] {
        if self.count == 0 {
            return [f64::NAN; 4];
        }
        let n = self.count as f64;
        let bp = (self.bound_position_m2 / n).sqrt();
        let ba = (self.bound_attitude_rad2 / n).sqrt();
        let ratio = |err: f64, bound: f64| (err / bound).sqrt();
        [
            bp,
            ratio(self.error_position_m2, self.bound_position_m2),
            ba.to_degrees(),
            ratio(self.error_attitude_rad2, self.bound_attitude_rad2),
        ]
    }
}

impl BandStats {
    /// Fills the derived bias figures from the running sums.
    fn finish_bias(&mut self) {
        self.range_bias_m = self.range_error_m.mean();
        self.range_bias_sigma = self.range_error_m.mean_in_sigmas();
        self.glsdc_range_bias_m = self.glsdc_range_error_m.mean();
        self.glsdc_range_bias_sigma = self.glsdc_range_error_m.mean_in_sigmas();
        [
            self.pcrb_position_rms_m,
            self.rms_over_pcrb_position,
            self.pcrb_attitude_rms_deg,
            self.rms_over_pcrb_attitude,
        ] = self.pcrb.figures();
    }
}

/// A chi-square statistic with its verdict.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Chi2Verdict {
    /// Running sums.
    pub stats: Chi2Stats,
    /// Mean.
    #[serde(with = "crate::stats::nan_null")]
    pub mean: f64,
    /// Lower 95 % bound on the mean of `count` independent samples.
    #[serde(with = "crate::stats::nan_null")]
    pub mean_lower: f64,
    /// Upper 95 % bound on the mean.
    #[serde(with = "crate::stats::nan_null")]
    pub mean_upper: f64,
    /// Fraction of samples inside the per-sample 95 % interval (≈ 0.95 if consistent).
    #[serde(with = "crate::stats::nan_null")]
    pub fraction_inside_95: f64,
    /// `consistent`, `optimistic` (covariance too small), `pessimistic`, or `no-data`.
    pub verdict: String,
}

impl Chi2Verdict {
    fn from_stats(stats: Chi2Stats) -> Self {
        if stats.count == 0 {
            return Self {
                stats,
                mean: f64::NAN,
                mean_lower: f64::NAN,
                mean_upper: f64::NAN,
                fraction_inside_95: f64::NAN,
                verdict: "no-data".into(),
            };
        }
        let mean = stats.mean();
        let bounds = mean_chi2_bounds(stats.dof, stats.count as usize, ALPHA);
        let frac = stats.inside_95 as f64 / stats.count as f64;
        // Successive filter samples are correlated, so the bounds on the mean are too
        // tight for one run; the verdict also accepts a per-sample containment near 95 %.
        let verdict = if (mean >= bounds.0 && mean <= bounds.1)
            || (frac >= 0.90 && mean <= 2.0 * stats.dof)
        {
            "consistent"
        } else if mean > bounds.1 {
            "optimistic"
        } else {
            "pessimistic"
        };
        Self {
            stats,
            mean,
            mean_lower: bounds.0,
            mean_upper: bounds.1,
            fraction_inside_95: frac,
            verdict: verdict.into(),
        }
    }
}

/// NEES per state block.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NeesReport {
    /// Position (3 dof).
    pub position: Chi2Verdict,
    /// Velocity (3 dof).
    pub velocity: Chi2Verdict,
    /// Attitude (3 dof).
    pub attitude: Chi2Verdict,
    /// Rate (3 dof).
    pub rate: Chi2Verdict,
}

/// Errors relative to the GLSDC covariance (the Cramér-Rao bound of each fix).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CrbReport {
    /// RMS GLSDC position error / RMS sqrt(trace P_pos).
    #[serde(with = "crate::stats::nan_null")]
    pub glsdc_position_ratio: f64,
    /// RMS GLSDC attitude error / RMS sqrt(trace P_att).
    #[serde(with = "crate::stats::nan_null")]
    pub glsdc_attitude_ratio: f64,
    /// RMS filter position error / the same bound (< 1: the filter beats a single fix).
    #[serde(with = "crate::stats::nan_null")]
    pub filter_position_ratio: f64,
    /// RMS filter attitude error / the same bound.
    #[serde(with = "crate::stats::nan_null")]
    pub filter_attitude_ratio: f64,
    /// Fixes that carried a covariance.
    pub fixes_with_covariance: u64,
}

/// Where an estimator first stops meeting a criterion.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FirstFailure {
    /// Time, s.
    pub t_s: f64,
    /// Truth range, m.
    pub range_m: f64,
    /// Range in sensor baselines.
    #[serde(with = "crate::stats::nan_null")]
    pub baselines: f64,
}

/// One injected fault and what the app made of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultReport {
    /// Kind (as in the scenario file).
    pub kind: String,
    /// Sensor (None: all).
    pub sensor: Option<u8>,
    /// Start, s.
    pub start_s: f64,
    /// End, s (None: to the end of the run).
    pub end_s: Option<f64>,
    /// First matching event at or after the start, s.
    pub detected_at_s: Option<f64>,
    /// Detection delay, s.
    pub detection_delay_s: Option<f64>,
    /// Largest filter position error from start to recovery, m.
    pub max_position_error_m: f64,
    /// Largest filter attitude error from start to recovery, deg.
    pub max_attitude_error_deg: f64,
    /// First time after the end at which the filter meets the requirement again, s.
    pub recovered_at_s: Option<f64>,
}

/// Pass/fail against section II.D.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RequirementReport {
    /// Judged at ranges up to this, m (None: whole run).
    pub max_range_m: Option<f64>,
    /// Samples judged.
    pub samples: u64,
    /// Largest position error, m.
    pub max_position_error_m: f64,
    /// Largest velocity error, m/s.
    pub max_velocity_error_m_s: f64,
    /// Largest attitude error, deg.
    pub max_attitude_error_deg: f64,
    /// Thresholds `[m, m/s, deg]`.
    pub thresholds: [f64; 3],
    /// All within the thresholds (and at least one sample).
    pub pass: bool,
}

/// The whole report of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Sensor baseline, m.
    pub sensor_baseline_m: f64,
    /// Filter samples.
    pub nav_samples: u64,
    /// GLSDC fixes (converged, failed).
    pub glsdc_fixes: (u64, u64),
    /// Per range band.
    pub bands: Vec<BandStats>,
    /// All ranges together.
    pub overall: BandStats,
    /// NEES.
    pub nees: NeesReport,
    /// NIS.
    pub nis: Chi2Verdict,
    /// Cramér-Rao comparison.
    pub crb: CrbReport,
    /// First GLSDC failure after settling.
    pub glsdc_first_failure: Option<FirstFailure>,
    /// Where the filter first exceeds 1 deg or 1 % of range after settling.
    pub filter_first_exceeds_1deg_1pct: Option<FirstFailure>,
    /// Where GLSDC first exceeds 1 deg or 1 % of range after settling.
    pub glsdc_first_exceeds_1deg_1pct: Option<FirstFailure>,
    /// Injected faults.
    pub faults: Vec<FaultReport>,
    /// Events from telemetry.
    pub events: Vec<EventSample>,
    /// Requirement.
    pub requirement: RequirementReport,
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn m3(c: &Cov3) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| c[i][j])
}

/// `eᵀ P⁻¹ e`, NaN if P is not invertible or not finite.
pub fn nees3(e: &Vector3<f64>, p: &Cov3) -> f64 {
    let p = m3(p);
    match p.try_inverse() {
        Some(inv) => (e.transpose() * inv * e)[(0, 0)],
        None => f64::NAN,
    }
}

/// Whether every component of `e` is within 3 sigma of the diagonal of `p`.
pub fn within_3sigma(e: &Vector3<f64>, p: &Cov3) -> bool {
    (0..3).all(|k| e[k].abs() <= 3.0 * p[k][k].max(0.0).sqrt())
}

/// Errors of one filter sample against the truth: position, velocity (m, m/s), attitude
/// vector (rad), rate (rad/s).
pub fn nav_errors(n: &NavSample, t: &TruthState) -> [Vector3<f64>; 4] {
    [
        v3(n.position_m) - t.position_m,
        v3(n.velocity_m_s) - t.velocity_m_s,
        attitude_error_vector_rad(&t.attitude, &Mrp(v3(n.attitude_mrp))),
        v3(n.rate_rad_s) - t.rate_rad_s,
    ]
}

fn band_index(edges: &[f64], r: f64) -> Option<usize> {
    if edges.len() < 2 || r < edges[0] {
        return None;
    }
    let k = edges.partition_point(|e| *e <= r);
    if k >= edges.len() {
        None
    } else {
        Some(k - 1)
    }
}

fn add_nav(b: &mut BandStats, n: &NavSample, e: &[Vector3<f64>; 4]) {
    let w = |c: &Option<Cov3>, e: &Vector3<f64>| c.as_ref().map(|p| within_3sigma(e, p));
    b.position_m.add(e[0].norm(), w(&n.position_cov_m2, &e[0]));
    b.velocity_m_s
        .add(e[1].norm(), w(&n.velocity_cov_m2_s2, &e[1]));
    b.attitude_deg
        .add(e[2].norm().to_degrees(), w(&n.attitude_cov_rad2, &e[2]));
    b.rate_deg_s
        .add(e[3].norm().to_degrees(), w(&n.rate_cov_rad2_s2, &e[3]));
}

/// Range error `|estimate| − |truth|` of a position estimate, m.
fn range_error_m(estimate_m: [f64; 3], truth: &TruthState) -> f64 {
    v3(estimate_m).norm() - truth.range_m()
}

/// The bias and per-band NEES figures of one filter sample (kept apart from `add_nav`,
/// whose statistics the campaign merges).
fn add_nav_bias(
    b: &mut BandStats,
    n: &NavSample,
    t: &TruthState,
    nees_pos: Option<f64>,
    bounds_95: (f64, f64),
) {
    b.range_error_m.add(range_error_m(n.position_m, t));
    if let Some(v) = nees_pos {
        b.nees_position.add(v, bounds_95);
    }
}

fn pose_errors(p: &PoseSample, t: &TruthState) -> (Vector3<f64>, Vector3<f64>) {
    (
        v3(p.position_m) - t.position_m,
        attitude_error_vector_rad(&t.attitude, &Mrp(v3(p.attitude_mrp))),
    )
}

/// Builds the report of one run from its decoded samples in time order (a slice, or a
/// stream of them: `output::run_to_dir` folds it over a long run's samples as they come).
pub fn build_report<O: std::borrow::Borrow<Observation>>(
    s: &Scenario,
    seed: u64,
    truth: &Truth,
    obs: impl IntoIterator<Item = O>,
) -> RunReport {
    build_report_with(s, seed, truth, obs, true)
}

/// [`build_report`], with the posterior Cramér-Rao bound only when `with_pcrb` (campaigns
/// keep no band figures and skip it: it costs about a third of a docking run).
pub fn build_report_with<O: std::borrow::Borrow<Observation>>(
    s: &Scenario,
    seed: u64,
    truth: &Truth,
    obs: impl IntoIterator<Item = O>,
    with_pcrb: bool,
) -> RunReport {
    let cfg = &s.report;
    let edges = &cfg.range_bands_m;
    let baseline = s.sensor_baseline_m();
    let mut bands: Vec<BandStats> = edges
        .windows(2)
        .map(|w| BandStats {
            range_min_m: w[0],
            range_max_m: w[1],
            nees_position: Chi2Stats::new(3.0),
            ..BandStats::default()
        })
        .collect();
    let mut overall = BandStats {
        range_min_m: 0.0,
        range_max_m: f64::INFINITY,
        nees_position: Chi2Stats::new(3.0),
        ..BandStats::default()
    };
    let per_sample_95 = (
        chi2_quantile(0.5 * ALPHA, 3.0),
        chi2_quantile(1.0 - 0.5 * ALPHA, 3.0),
    );
    let mut nees = [Chi2Stats::new(3.0); 4];
    let mut nis = Chi2Stats::new(0.0);
    let mut nis_bounds: Option<(f64, f64)> = None;
    let mut crb_sq = [0.0f64; 4]; // glsdc pos err², glsdc att err², pos bound², att bound²
    let mut crb_n = 0u64;
    let mut nav_in_crb = [0.0f64; 2];
    let mut nav_n = 0u64;
    let mut fixes = (0u64, 0u64);
    let mut glsdc_fail = None;
    let mut filter_exceed = None;
    let mut glsdc_exceed = None;
    let mut req = RequirementReport {
        max_range_m: cfg.requirement_max_range_m,
        thresholds: [
            cfg.position_requirement_m,
            cfg.velocity_requirement_m_s,
            cfg.attitude_requirement_deg,
        ],
        ..RequirementReport::default()
    };
    let first = |t: &TruthState| FirstFailure {
        t_s: t.t_s,
        range_m: t.range_m(),
        baselines: if baseline > 0.0 {
            t.range_m() / baseline
        } else {
            f64::NAN
        },
    };
    let meets_1deg_1pct = |pos: &Vector3<f64>, att: &Vector3<f64>, r: f64| {
        att.norm().to_degrees() <= 1.0 && pos.norm() <= 0.01 * r
    };
    let mut events = Vec::new();
    // No bound (only its keys at null) for a scenario whose fix model cannot be built.
    let mut pcrb = with_pcrb
        .then(|| crate::pcrb::PcrbRecursion::new(s).ok())
        .flatten();
    let mut nav_series: Vec<(f64, f64, f64, bool)> = Vec::new(); // t, pos err, att err deg, meets req

    for o in obs {
        match o.borrow() {
            Observation::Nav(n) => {
                let t = truth.state(n.t_us as f64 * 1e-6);
                let e = nav_errors(n, &t);
                let r = t.range_m();
                let meets = e[0].norm() <= cfg.position_requirement_m
                    && e[1].norm() <= cfg.velocity_requirement_m_s
                    && e[2].norm().to_degrees() <= cfg.attitude_requirement_deg;
                nav_series.push((t.t_s, e[0].norm(), e[2].norm().to_degrees(), meets));
                if t.t_s < cfg.settle_s {
                    continue;
                }
                nav_n += 1;
                let nees_pos = n.position_cov_m2.as_ref().map(|p| nees3(&e[0], p));
                let bound = pcrb.as_mut().and_then(|b| b.sample(truth, t.t_s));
                let band = band_index(edges, r).and_then(|k| bands.get_mut(k));
                for b in band.into_iter().chain(core::iter::once(&mut overall)) {
                    add_nav(b, n, &e);
                    add_nav_bias(b, n, &t, nees_pos, per_sample_95);
                    if let Some(bound) = bound {
                        b.pcrb.add(bound, &e[0], &e[2]);
                    }
                }
                for (k, c) in [
                    &n.position_cov_m2,
                    &n.velocity_cov_m2_s2,
                    &n.attitude_cov_rad2,
                    &n.rate_cov_rad2_s2,
                ]
                .iter()
                .enumerate()
                {
                    if let Some(p) = c {
                        nees[k].add(nees3(&e[k], p), per_sample_95);
                    }
                }
                nav_in_crb[0] += e[0].norm_squared();
                nav_in_crb[1] += e[2].norm_squared();
                if filter_exceed.is_none() && !meets_1deg_1pct(&e[0], &e[2], r) {
                    filter_exceed = Some(first(&t));
                }
                if cfg.requirement_max_range_m.is_none_or(|m| r <= m) {
                    req.samples += 1;
                    req.max_position_error_m = req.max_position_error_m.max(e[0].norm());
                    req.max_velocity_error_m_s = req.max_velocity_error_m_s.max(e[1].norm());
                    req.max_attitude_error_deg =
                        req.max_attitude_error_deg.max(e[2].norm().to_degrees());
                }
            }
            Observation::Pose(p) => {
                let t = truth.state(p.t_us as f64 * 1e-6);
                if p.status == PoseStatus::Failed {
                    fixes.1 += 1;
                    if glsdc_fail.is_none() && t.t_s >= cfg.settle_s {
                        glsdc_fail = Some(first(&t));
                    }
                    continue;
                }
                fixes.0 += 1;
                if let Some(b) = pcrb.as_mut() {
                    b.fix(truth, &t, &p.views);
                }
                if t.t_s < cfg.settle_s {
                    continue;
                }
                let (ep, ea) = pose_errors(p, &t);
                let r = t.range_m();
                let wp = p.position_cov_m2.as_ref().map(|c| within_3sigma(&ep, c));
                let wa = p.attitude_cov_rad2.as_ref().map(|c| within_3sigma(&ea, c));
                let er = range_error_m(p.position_m, &t);
                if let Some(k) = band_index(edges, r) {
                    bands[k].glsdc_position_m.add(ep.norm(), wp);
                    bands[k].glsdc_attitude_deg.add(ea.norm().to_degrees(), wa);
                    bands[k].glsdc_range_error_m.add(er);
                }
                overall.glsdc_range_error_m.add(er);
                overall.glsdc_position_m.add(ep.norm(), wp);
                overall.glsdc_attitude_deg.add(ea.norm().to_degrees(), wa);
                if glsdc_exceed.is_none() && !meets_1deg_1pct(&ep, &ea, r) {
                    glsdc_exceed = Some(first(&t));
                }
                if let (Some(cp), Some(ca)) = (&p.position_cov_m2, &p.attitude_cov_rad2) {
                    crb_n += 1;
                    crb_sq[0] += ep.norm_squared();
                    crb_sq[1] += ea.norm_squared();
                    crb_sq[2] += cp[0][0] + cp[1][1] + cp[2][2];
                    crb_sq[3] += ca[0][0] + ca[1][1] + ca[2][2];
                }
            }
            Observation::Innovation(i) => {
                if i.t_us as f64 * 1e-6 < cfg.settle_s || i.dof == 0 {
                    continue;
                }
                let dof = i.dof as f64;
                if nis.count == 0 {
                    nis = Chi2Stats::new(dof);
                }
                if nis.dof == dof {
                    // One pair of quantiles per run (the dof is fixed), not per sample.
                    let b = *nis_bounds.get_or_insert_with(|| {
                        (
                            chi2_quantile(0.5 * ALPHA, dof),
                            chi2_quantile(1.0 - 0.5 * ALPHA, dof),
                        )
                    });
                    nis.add(i.nis, b);
                }
            }
            Observation::Event(e) => events.push(e.clone()),
        }
    }

    let ratio = |num: f64, den: f64| {
        if den > 0.0 {
            (num / den).sqrt()
        } else {
            f64::NAN
        }
    };
    let crb = CrbReport {
        glsdc_position_ratio: ratio(crb_sq[0], crb_sq[2]),
        glsdc_attitude_ratio: ratio(crb_sq[1], crb_sq[3]),
        filter_position_ratio: if crb_n > 0 && nav_n > 0 {
            ratio(nav_in_crb[0] / nav_n as f64, crb_sq[2] / crb_n as f64)
        } else {
            f64::NAN
        },
        filter_attitude_ratio: if crb_n > 0 && nav_n > 0 {
            ratio(nav_in_crb[1] / nav_n as f64, crb_sq[3] / crb_n as f64)
        } else {
            f64::NAN
        },
        fixes_with_covariance: crb_n,
    };
    let thresholds = req.thresholds;
    req.pass = req.samples > 0
        && req.max_position_error_m <= thresholds[0]
        && req.max_velocity_error_m_s <= thresholds[1]
        && req.max_attitude_error_deg <= thresholds[2];

    for b in bands.iter_mut().chain(core::iter::once(&mut overall)) {
        b.finish_bias();
    }

    let faults = s
        .faults
        .iter()
        .map(|f| fault_report(f, &events, &nav_series))
        .collect();

    RunReport {
        scenario: s.name.clone(),
        seed,
        duration_s: s.duration_s,
        sensor_baseline_m: baseline,
        nav_samples: nav_n,
        glsdc_fixes: fixes,
        bands,
        overall,
        nees: NeesReport {
            position: Chi2Verdict::from_stats(nees[0]),
            velocity: Chi2Verdict::from_stats(nees[1]),
            attitude: Chi2Verdict::from_stats(nees[2]),
            rate: Chi2Verdict::from_stats(nees[3]),
        },
        nis: Chi2Verdict::from_stats(nis),
        crb,
        glsdc_first_failure: glsdc_fail,
        filter_first_exceeds_1deg_1pct: filter_exceed,
        glsdc_first_exceeds_1deg_1pct: glsdc_exceed,
        faults,
        events,
        requirement: req,
    }
}

/// The event kinds that count as detecting a fault kind.
pub fn detecting_kinds(f: &FaultConfig) -> &'static [&'static str] {
    match f {
        FaultConfig::PowerCycle { .. } => &["power-cycle-detected", "sensor-silent"],
        FaultConfig::Silent { .. } => &["sensor-silent"],
        FaultConfig::Stuck { .. } => &["sensor-stuck", "sensor-silent"],
        FaultConfig::Saturation { .. } => &["saturation"],
        FaultConfig::BeaconDropout { .. } => &["beacons-lost"],
        FaultConfig::PacketLoss { .. } | FaultConfig::PacketCorruption { .. } => {
            &["packets-rejected"]
        }
    }
}

fn fault_report(
    f: &FaultConfig,
    events: &[EventSample],
    nav: &[(f64, f64, f64, bool)],
) -> FaultReport {
    let start = f.start_s();
    let end = f.end_s();
    let kinds = detecting_kinds(f);
    let sensor = match f {
        FaultConfig::PowerCycle { sensor, .. }
        | FaultConfig::Silent { sensor, .. }
        | FaultConfig::Stuck { sensor, .. } => Some(*sensor),
        FaultConfig::BeaconDropout { sensor, .. }
        | FaultConfig::PacketLoss { sensor, .. }
        | FaultConfig::PacketCorruption { sensor, .. }
        | FaultConfig::Saturation { sensor, .. } => *sensor,
    };
    let detected = events
        .iter()
        .filter(|e| e.t_us as f64 * 1e-6 >= start)
        .filter(|e| sensor.is_none() || e.sensor.is_none() || e.sensor == sensor)
        .find(|e| kinds.contains(&e.kind.name()))
        .map(|e| e.t_us as f64 * 1e-6);
    let end_search = if end.is_finite() { end } else { f64::INFINITY };
    let recovered = if end.is_finite() {
        nav.iter().find(|s| s.0 >= end && s.3).map(|s| s.0)
    } else {
        None
    };
    let window_end = recovered.unwrap_or(end_search.min(end + RECOVERY_WINDOW_S));
    let (mut max_p, mut max_a) = (0.0f64, 0.0f64);
    for s in nav.iter().filter(|s| s.0 >= start && s.0 <= window_end) {
        max_p = max_p.max(s.1);
        max_a = max_a.max(s.2);
    }
    FaultReport {
        kind: f.kind().into(),
        sensor,
        start_s: start,
        end_s: end.is_finite().then_some(end),
        detected_at_s: detected,
        detection_delay_s: detected.map(|d| d - start),
        max_position_error_m: max_p,
        max_attitude_error_deg: max_a,
        recovered_at_s: recovered,
    }
}

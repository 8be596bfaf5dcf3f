//! Statistics over independent seeds of one scenario: what a single run cannot tell.
//!
//! One run's band mean is a mean of strongly correlated samples (the filter error wanders
//! over tens of seconds, a band lasts one or two minutes), so its standard error is a large
//! fraction of a sigma and a threshold on it fails or passes by the luck of the seed. Runs
//! at different seeds are independent, so across `M` seeds:
//!
//! - a band's range bias and 3-sigma coverage are judged as means with their standard
//!   errors across the seeds (Student's t, `M − 1` degrees of freedom);
//! - the NEES is taken at one instant per band and seed (the band's middle sample in time),
//!   so the `M` values are independent chi-square(3) draws if the filter is consistent and
//!   their sum is chi-square(`3 M`) (Bar-Shalom, Li & Kirubarajan, "Estimation with
//!   Applications to Tracking and Navigation", section 5.4.2);
//! - RMS and the RMS over the posterior Cramér-Rao bound pool the squared errors of all
//!   seeds.

use crate::observe::Observation;
use crate::report::{nav_errors, nees3, BandStats, PcrbSums};
use crate::run::{run_scenario_with, Framing, RunOutput, SilBackend, SilError};
use crate::scenario::Scenario;
use crate::stats::{mean_and_standard_error, mean_chi2_bounds, ErrorStats};
use rayon::prelude::*;

/// Runs `scenario` at every seed on rayon's threads, each with its full report (band
/// figures and the PCRB, unlike a campaign's).
pub fn run_seeds<B: SilBackend>(
    backend: &B,
    scenario: &Scenario,
    seeds: &[u64],
    framing: Framing,
) -> Result<Vec<RunOutput>, SilError> {
    seeds
        .par_iter()
        .map(|seed| run_scenario_with(backend, scenario, *seed, framing))
        .collect()
}

/// Position and attitude NEES (3 dof each) of the middle filter sample, in time, of those
/// after `settle_s` whose true range is in `[lo_m, hi_m)`; `None` without such a sample or
/// without covariances.
pub fn nees_mid_band(out: &RunOutput, settle_s: f64, lo_m: f64, hi_m: f64) -> Option<[f64; 2]> {
    let in_band: Vec<_> = out
        .observations
        .iter()
        .filter_map(|o| match o {
            Observation::Nav(n) => Some(n),
            _ => None,
        })
        .filter_map(|n| {
            let t_s = n.t_us as f64 * 1e-6;
            // The truth is sampled at the navigation rate, in time order.
            let k = out.truth.partition_point(|s| s.t_s < t_s - 1e-9);
            let truth = out.truth.get(k)?;
            let r = truth.range_m();
            (t_s >= settle_s && (lo_m..hi_m).contains(&r)).then_some((n, truth))
        })
        .collect();
    let (n, truth) = in_band.get(in_band.len() / 2)?;
    let e = nav_errors(n, truth);
    let pos = nees3(&e[0], n.position_cov_m2.as_ref()?);
    let att = nees3(&e[2], n.attitude_cov_rad2.as_ref()?);
    (pos.is_finite() && att.is_finite()).then_some([pos, att])
}

/// A mean over seeds with its standard error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeedMean {
    /// Seeds that gave a finite value.
    pub seeds: usize,
    /// Mean over them.
    pub mean: f64,
    /// Standard error of the mean (sample standard deviation over `sqrt(seeds)`).
    pub std_err: f64,
}

impl SeedMean {
    /// From per-seed values (non-finite ones left out).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        let (mean, std_err) = mean_and_standard_error(&v);
        Self {
            seeds: v.len(),
            mean,
            std_err,
        }
    }
}

/// The NEES of one band at its middle instant over the seeds, against the chi-square
/// bounds of their mean.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeesAtInstant {
    /// Seeds with a sample in the band.
    pub seeds: usize,
    /// Mean of the per-seed NEES (3 if consistent).
    pub mean: f64,
    /// Bounds on that mean: `chi-square(3 seeds)` quantiles over `seeds`, two-sided at
    /// the `alpha` it was built with.
    pub bounds: (f64, f64),
}

impl NeesAtInstant {
    fn of(values: &[f64], alpha: f64) -> Self {
        let seeds = values.len();
        let mean = values.iter().sum::<f64>() / seeds.max(1) as f64;
        Self {
            seeds,
            mean,
            bounds: mean_chi2_bounds(3.0, seeds, alpha),
        }
    }

    /// Whether the mean lies within its bounds.
    pub fn consistent(&self) -> bool {
        self.seeds > 0 && (self.bounds.0..=self.bounds.1).contains(&self.mean)
    }
}

/// One range band judged over the seeds.
#[derive(Clone, Debug)]
pub struct EnsembleBand {
    /// Lower edge, m.
    pub range_min_m: f64,
    /// Upper edge, m.
    pub range_max_m: f64,
    /// Filter position error of all seeds pooled (RMS, 3-sigma containment).
    pub position_m: ErrorStats,
    /// Filter attitude error of all seeds pooled, deg.
    pub attitude_deg: ErrorStats,
    /// GLSDC position error of all seeds pooled, m.
    pub glsdc_position_m: ErrorStats,
    /// GLSDC attitude error of all seeds pooled, deg.
    pub glsdc_attitude_deg: ErrorStats,
    /// Range bias, m: per-seed band means.
    pub range_bias_m: SeedMean,
    /// Range bias in sigmas of the range error: per-seed `range_bias_sigma`.
    pub range_bias_sigma: SeedMean,
    /// Share of position errors inside their own 3 sigma: per-seed containment.
    pub coverage_3sigma: SeedMean,
    /// Position NEES at the band's middle instant.
    pub nees_position: NeesAtInstant,
    /// Attitude NEES at the band's middle instant.
    pub nees_attitude: NeesAtInstant,
    /// PCRB sums of all seeds pooled.
    pub pcrb: PcrbSums,
}

impl EnsembleBand {
    /// Filter RMS position error over the PCRB's, all seeds pooled.
    pub fn rms_over_pcrb_position(&self) -> f64 {
        self.pcrb.figures()[1]
    }

    /// Filter RMS attitude error over the PCRB's, all seeds pooled.
    pub fn rms_over_pcrb_attitude(&self) -> f64 {
        self.pcrb.figures()[3]
    }
}

fn pooled(bands: &[&BandStats], f: impl Fn(&BandStats) -> &ErrorStats) -> ErrorStats {
    bands.iter().fold(ErrorStats::default(), |mut acc, b| {
        acc.merge(f(b));
        acc
    })
}

fn pooled_pcrb(bands: &[&BandStats]) -> PcrbSums {
    bands.iter().fold(PcrbSums::default(), |mut acc, b| {
        acc.count += b.pcrb.count;
        acc.bound_position_m2 += b.pcrb.bound_position_m2;
        acc.bound_attitude_rad2 += b.pcrb.bound_attitude_rad2;
        acc.error_position_m2 += b.pcrb.error_position_m2;
        acc.error_attitude_rad2 += b.pcrb.error_attitude_rad2;
        acc
    })
}

/// Band `k` of the runs' reports (`scenario` at different seeds, so the same bands) judged
/// over the seeds; the NEES bounds two-sided at `alpha`. Seeds without samples in the band
/// do not count.
pub fn ensemble_band(
    scenario: &Scenario,
    runs: &[RunOutput],
    k: usize,
    alpha: f64,
) -> Option<EnsembleBand> {
    let bands: Vec<&BandStats> = runs
        .iter()
        .filter_map(|o| o.report.bands.get(k))
        .filter(|b| b.position_m.count > 0)
        .collect();
    let first = bands.first()?;
    let (lo, hi) = (first.range_min_m, first.range_max_m);
    let nees: Vec<[f64; 2]> = runs
        .iter()
        .filter_map(|o| nees_mid_band(o, scenario.report.settle_s, lo, hi))
        .collect();
    let column = |i: usize| nees.iter().map(|v| v[i]).collect::<Vec<_>>();
    Some(EnsembleBand {
        range_min_m: lo,
        range_max_m: hi,
        position_m: pooled(&bands, |b| &b.position_m),
        attitude_deg: pooled(&bands, |b| &b.attitude_deg),
        glsdc_position_m: pooled(&bands, |b| &b.glsdc_position_m),
        glsdc_attitude_deg: pooled(&bands, |b| &b.glsdc_attitude_deg),
        range_bias_m: SeedMean::of(bands.iter().map(|b| b.range_bias_m)),
        range_bias_sigma: SeedMean::of(bands.iter().map(|b| b.range_bias_sigma)),
        coverage_3sigma: SeedMean::of(bands.iter().map(|b| b.position_m.containment_3sigma())),
        nees_position: NeesAtInstant::of(&column(0), alpha),
        nees_attitude: NeesAtInstant::of(&column(1), alpha),
        pcrb: pooled_pcrb(&bands),
    })
}

/// Every band of the runs' reports judged over the seeds (bands without samples left out).
pub fn ensemble_bands(scenario: &Scenario, runs: &[RunOutput], alpha: f64) -> Vec<EnsembleBand> {
    let n = runs.first().map_or(0, |o| o.report.bands.len());
    (0..n)
        .filter_map(|k| ensemble_band(scenario, runs, k, alpha))
        .collect()
}

//! Issue 17's honesty checks of one band over seeds ([`crate::ensemble`]), with the limits
//! as data: the shipped scenarios are held to the issue's targets, the generality
//! scenarios to what they meet today, and each test lists the bands that are known to
//! break a check (`Broken::is_listed`) so that any other break fails it.
//!
//! A mean is beyond its limit only when it is more than `t` standard errors beyond it (the
//! caller's Student-t quantile at its family-wise false-alarm probability, Bonferroni over
//! the checks); the NEES is judged against its chi-square bounds for `3 M` dof.

use crate::backend::FswBackend;
use crate::ensemble::{ensemble_bands, run_seeds, EnsembleBand};
use crate::run::{Framing, SilError};
use crate::scenario::Scenario;
use crate::stats::student_t_quantile;
use core::fmt;

/// What a band must meet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Least mean share of position errors inside their own 3 sigma (per component).
    pub min_coverage_3sigma: f64,
    /// Largest mean share inside 3 sigma: above it the covariance is pessimistic (a
    /// Gaussian error falls inside 3 sigma 99.73 % of the time).
    pub max_coverage_3sigma: f64,
    /// Largest mean |range bias| in sigmas of the range error; a bias within
    /// `max_abs_bias_m` passes too (issue 17: 0.3 sigma, or 1 mm).
    pub max_abs_bias_sigma: f64,
    /// See `max_abs_bias_sigma`.
    pub max_abs_bias_m: f64,
    /// The filter RMS over the posterior Cramér-Rao bound, position, all seeds pooled,
    /// inside this interval (issue 17: at most 1.5; below 1 only by the bound's own error).
    pub pcrb_ratio: (f64, f64),
}

/// Issue 17's targets for every shipped scenario and band.
pub const ISSUE_17_TARGETS: Limits = Limits {
    min_coverage_3sigma: 0.97,
    max_coverage_3sigma: 0.999,
    max_abs_bias_sigma: 0.3,
    max_abs_bias_m: 1e-3,
    pcrb_ratio: (0.5, 1.5),
};

/// The checks of a band.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Check {
    /// RMS over the PCRB outside [`Limits::pcrb_ratio`] (or not finite).
    Pcrb,
    /// 3-sigma coverage below [`Limits::min_coverage_3sigma`] (optimistic) or above
    /// [`Limits::max_coverage_3sigma`] (pessimistic).
    Coverage,
    /// |range bias| above its limit.
    Bias,
    /// Position NEES outside its chi-square bounds.
    NeesPosition,
    /// Attitude NEES outside its chi-square bounds.
    NeesAttitude,
}

/// Checks per band, for the caller's Bonferroni split: coverage, bias and the two NEES (the
/// PCRB ratio is a pooled figure, not a test with a false-alarm rate).
pub const STATISTICAL_CHECKS_PER_BAND: usize = 4;

/// One check one band breaks.
#[derive(Clone, Debug, PartialEq)]
pub struct Broken {
    /// Scenario name.
    pub scenario: String,
    /// Lower edge of the band, metres.
    pub band_min_m: f64,
    /// Which check.
    pub check: Check,
    /// The band and the figure, in words.
    pub detail: String,
}

impl Broken {
    /// Whether this is the break of `check` in the band of `scenario` from `band_min_m`.
    pub fn is(&self, scenario: &str, band_min_m: f64, check: Check) -> bool {
        self.scenario == scenario
            && (self.band_min_m - band_min_m).abs() < 1e-9
            && self.check == check
    }

    /// Whether `(scenario, band lower edge, check)` is in `listed`.
    pub fn is_listed(&self, listed: &[(&str, f64, Check)]) -> bool {
        listed.iter().any(|&(s, lo, c)| self.is(s, lo, c))
    }
}

impl fmt::Display for Broken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.detail)
    }
}

/// One line of a band's figures: RMS and its PCRB ratio, bias, coverage, NEES.
pub fn band_line(b: &EnsembleBand) -> String {
    format!(
        "  {:.3}-{:.3} m: pos rms {:.4} m (x{:.2} PCRB), att rms {:.3} deg (x{:.2} PCRB), \
         bias {:+.2} +- {:.2} mm = {:+.2} +- {:.2} sigma, in 3 sigma {:.1} +- {:.1} %, \
         NEES pos {:.2} att {:.2} (bounds {:.2}-{:.2})",
        b.range_min_m,
        b.range_max_m,
        b.position_m.rms(),
        b.rms_over_pcrb_position(),
        b.attitude_deg.rms(),
        b.rms_over_pcrb_attitude(),
        1e3 * b.range_bias_m.mean,
        1e3 * b.range_bias_m.std_err,
        b.range_bias_sigma.mean,
        b.range_bias_sigma.std_err,
        100.0 * b.coverage_3sigma.mean,
        100.0 * b.coverage_3sigma.std_err,
        b.nees_position.mean,
        b.nees_attitude.mean,
        b.nees_position.bounds.0,
        b.nees_position.bounds.1,
    )
}

/// Every check of `limits` that band `b` of scenario `name` breaks over `seeds` runs, a
/// mean judged beyond its limit only when more than `t` standard errors beyond it.
pub fn check_band(
    name: &str,
    b: &EnsembleBand,
    seeds: usize,
    t: f64,
    limits: &Limits,
) -> Vec<Broken> {
    let mut broken = Vec::new();
    let mut fail = |check: Check, figure: String| {
        broken.push(Broken {
            scenario: name.to_string(),
            band_min_m: b.range_min_m,
            check,
            detail: format!(
                "{name} band {:.3}-{:.3} m: {figure}",
                b.range_min_m, b.range_max_m
            ),
        })
    };
    let ratio = b.rms_over_pcrb_position();
    if !(limits.pcrb_ratio.0..=limits.pcrb_ratio.1).contains(&ratio)
        || !b.rms_over_pcrb_attitude().is_finite()
    {
        fail(Check::Pcrb, format!("RMS/PCRB {ratio:.2}"));
    }
    let cover = &b.coverage_3sigma;
    // A seed without a coverage (no sigma) fails too.
    if cover.seeds < seeds
        || limits.min_coverage_3sigma - cover.mean > t * cover.std_err
        || cover.mean - limits.max_coverage_3sigma > t * cover.std_err
    {
        fail(
            Check::Coverage,
            format!(
                "3-sigma coverage {:.3} ({} of {seeds} seeds with a sigma)",
                cover.mean, cover.seeds
            ),
        );
    }
    let (bias, bias_m) = (&b.range_bias_sigma, &b.range_bias_m);
    let excess_sigma = bias.mean.abs() - limits.max_abs_bias_sigma;
    let excess_m = bias_m.mean.abs() - limits.max_abs_bias_m;
    if excess_sigma > t * bias.std_err && excess_m > t * bias_m.std_err {
        fail(Check::Bias, format!("bias {:+.2} sigma", bias.mean));
    }
    for (check, nees) in [
        (Check::NeesPosition, &b.nees_position),
        (Check::NeesAttitude, &b.nees_attitude),
    ] {
        if !nees.consistent() {
            fail(check, format!("{check:?} {:.2}", nees.mean));
        }
    }
    broken
}

/// What [`judge_over_seeds`] found: the listed breaks still there, the breaks not listed,
/// and the listed ones that no longer break (progress: take them off the list).
#[derive(Clone, Debug, Default)]
pub struct Verdict {
    /// Breaks that are listed.
    pub open: Vec<Broken>,
    /// Breaks that are not listed.
    pub new: Vec<Broken>,
    /// Listed `(scenario, band lower edge, check)` that no longer break.
    pub fixed: Vec<(String, f64, Check)>,
}

impl Verdict {
    /// For tests: panics, in words, on a break that is not listed or on a listed one that
    /// no longer breaks (progress the list must record).
    pub fn expect_only_listed(&self) {
        assert!(
            self.fixed.is_empty(),
            "now met, take off the list: {:?}",
            self.fixed
        );
        let new: Vec<String> = self.new.iter().map(ToString::to_string).collect();
        assert!(new.is_empty(), "not listed: {new:#?}");
    }
}

/// Runs every scenario at `seeds` seeds (its own and the next ones) through the flight
/// software, prints each band's figures ([`band_line`]) and judges them against `limits`
/// at the family-wise false-alarm probability `family_alpha` (Bonferroni over
/// [`STATISTICAL_CHECKS_PER_BAND`] checks of every band), sorting the breaks by `listed`.
pub fn judge_over_seeds(
    scenarios: &[Scenario],
    seeds: u64,
    family_alpha: f64,
    limits: &Limits,
    listed: &[(&str, f64, Check)],
) -> Result<Verdict, SilError> {
    let n_bands: usize = scenarios
        .iter()
        .map(|s| s.report.range_bands_m.len().saturating_sub(1))
        .sum();
    let alpha = family_alpha / (STATISTICAL_CHECKS_PER_BAND * n_bands.max(1)) as f64;
    let t = student_t_quantile(1.0 - alpha, seeds.saturating_sub(1).max(1) as f64);
    let mut broken = Vec::new();
    for s in scenarios {
        let run_seeds_of: Vec<u64> = (0..seeds).map(|k| s.seed + k).collect();
        let runs = run_seeds(&FswBackend::default(), s, &run_seeds_of, Framing::Ccsds)?;
        println!("{} (seeds {}-{}):", s.name, s.seed, s.seed + seeds - 1);
        for b in ensemble_bands(s, &runs, alpha) {
            println!("{}", band_line(&b));
            broken.extend(check_band(&s.name, &b, runs.len(), t, limits));
        }
    }
    let (open, new): (Vec<Broken>, Vec<Broken>) =
        broken.into_iter().partition(|b| b.is_listed(listed));
    let fixed = listed
        .iter()
        .filter(|&&(name, lo, check)| !open.iter().any(|b| b.is(name, lo, check)))
        .map(|(name, lo, check)| (name.to_string(), *lo, *check))
        .collect();
    for b in &open {
        println!("known open (docs/sil.md): {b}");
    }
    Ok(Verdict { open, new, fixed })
}

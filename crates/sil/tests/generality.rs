//! Generality (issue 17): approaches no shipped scenario has, with the default filter tuning
//! (no `[filter]` section), `scenarios/generality/*.toml`: a tumbling target on an off-axis
//! recession, a fast off-axis approach, an approach through power cycles, packet loss and a
//! sensor dropout, and one sensor. Each runs at [`SEEDS`] seeds (its file's and the next
//! ones, in parallel) through the real flight software; the honesty figures per band over
//! the seeds are printed (`--nocapture`) and what holds today is asserted with the margins
//! docs/sil.md records ("Generality"), judged as statistics over the seeds
//! (`sil::ensemble`: band means against their standard errors, NEES at one instant per
//! band and seed against chi-square bounds for `3 M` dof): the other engineer's filter
//! work is expected to tighten them, not this test's author's tuning.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use sil::backend::FswBackend;
use sil::ensemble::{ensemble_bands, run_seeds, EnsembleBand};
use sil::stats::student_t_quantile;
use sil::{Framing, RunOutput, Scenario};
use std::path::PathBuf;

/// Independent seeds per scenario: the file's seed and the next ones.
const SEEDS: u64 = 16;

/// Family-wise false-alarm probability of the statistical checks over all scenarios and
/// bands (Bonferroni: split evenly over them).
const FAMILY_ALPHA: f64 = 0.01;

/// Checks per band: coverage, bias, NEES position, NEES attitude.
const CHECKS_PER_BAND: usize = 4;

/// What every generality scenario meets today, per band with samples, over the seeds.
struct Holds {
    /// Least mean share of position errors inside their own 3 sigma (per component).
    min_coverage_3sigma: f64,
    /// Largest mean |range bias| in sigmas of the range error (issue target: 0.3, or 1 mm).
    max_abs_bias_sigma: f64,
    /// The filter RMS over the PCRB, position, all seeds pooled, inside this interval.
    pcrb_ratio: (f64, f64),
}

const HOLDS: Holds = Holds {
    min_coverage_3sigma: 0.93,
    max_abs_bias_sigma: 2.5,
    pcrb_ratio: (0.5, 1.5),
};

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/generality")
}

fn rms(e: &sil::stats::ErrorStats) -> f64 {
    (e.sum_sq / e.count.max(1) as f64).sqrt()
}

fn print_band(b: &EnsembleBand) {
    println!(
        "  {:.3}-{:.3} m: pos rms {:.4} m (x{:.2} PCRB), att rms {:.3} deg (x{:.2} PCRB), \
         bias {:+.2} +- {:.2} mm = {:+.2} +- {:.2} sigma, in 3 sigma {:.1} +- {:.1} %, \
         NEES pos {:.2} att {:.2} (bounds {:.2}-{:.2})",
        b.range_min_m,
        b.range_max_m,
        rms(&b.position_m),
        b.rms_over_pcrb_position(),
        rms(&b.attitude_deg),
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
    );
}

/// A check of `HOLDS` that one band breaks.
#[derive(Debug)]
struct Broken {
    scenario: String,
    band_min_m: f64,
    check: Check,
    detail: String,
}

/// The checks of a band.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Check {
    Pcrb,
    Coverage,
    Bias,
    NeesPosition,
    NeesAttitude,
}

/// Bands that break a check today over the seeds, with what docs/sil.md ("Generality")
/// records of them: each stays listed until the filter work fixes it; any other break
/// fails the test.
const KNOWN_OPEN: &[(&str, f64, Check)] = &[
    // The far band of the fast approach: the filter lags the 4.3 cm/s approach (range
    // bias +1.45 +- 0.12 sigma, +34 mm), RMS 1.77x the PCRB, NEES position 6.5.
    ("generality-fast-off-axis", 2.0, Check::Pcrb),
    ("generality-fast-off-axis", 2.0, Check::NeesPosition),
    // The tumbling target's attitude covariance is pessimistic there (NEES 1.17 of 3).
    ("generality-tumbling-off-axis", 0.635, Check::NeesAttitude),
];

/// What breaks `HOLDS` in one band of `seeds` runs, judged over the seeds: a mean counts as
/// beyond its limit only when it is more than `t` standard errors beyond it.
fn check_band(name: &str, b: &EnsembleBand, seeds: usize, t: f64) -> Vec<Broken> {
    let mut broken = Vec::new();
    print_band(b);
    let mut fail = |check: Check, detail: String| {
        broken.push(Broken {
            scenario: name.to_string(),
            band_min_m: b.range_min_m,
            check,
            detail: format!(
                "{name} band {:.3}-{:.3} m: {detail}",
                b.range_min_m, b.range_max_m
            ),
        })
    };
    let ratio = b.rms_over_pcrb_position();
    if !(HOLDS.pcrb_ratio.0..=HOLDS.pcrb_ratio.1).contains(&ratio)
        || !b.rms_over_pcrb_attitude().is_finite()
    {
        fail(Check::Pcrb, format!("RMS/PCRB {ratio:.2}"));
    }
    let cover = &b.coverage_3sigma;
    // A seed without a coverage (no sigma) fails too.
    if cover.seeds < seeds || HOLDS.min_coverage_3sigma - cover.mean > t * cover.std_err {
        fail(
            Check::Coverage,
            format!("3-sigma coverage {:.3}", cover.mean),
        );
    }
    let (bias, bias_m) = (&b.range_bias_sigma, &b.range_bias_m);
    let excess_sigma = bias.mean.abs() - HOLDS.max_abs_bias_sigma;
    let excess_m = bias_m.mean.abs() - 1e-3;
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

fn known(b: &Broken) -> bool {
    KNOWN_OPEN
        .iter()
        .any(|(s, lo, c)| *s == b.scenario && (lo - b.band_min_m).abs() < 1e-9 && *c == b.check)
}

fn scenarios() -> Vec<Scenario> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let s = Scenario::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            s.filter.is_none(),
            "{}: generality runs the default tuning",
            s.name
        );
        out.push(s);
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

#[test]
fn default_tuning_stays_honest_on_approaches_no_scenario_ships() {
    let scenarios = scenarios();
    let names: Vec<&str> = scenarios.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "generality-fast-off-axis",
            "generality-faults",
            "generality-one-sensor",
            "generality-tumbling-off-axis"
        ]
    );
    let n_bands: usize = scenarios
        .iter()
        .map(|s| s.report.range_bands_m.len() - 1)
        .sum();
    let alpha = FAMILY_ALPHA / (CHECKS_PER_BAND * n_bands) as f64;
    let t = student_t_quantile(1.0 - alpha, (SEEDS - 1) as f64);
    let mut broken = Vec::new();
    for s in &scenarios {
        let seeds: Vec<u64> = (0..SEEDS).map(|k| s.seed + k).collect();
        let runs: Vec<RunOutput> = run_seeds(&FswBackend::default(), s, &seeds, Framing::Ccsds)
            .unwrap_or_else(|e| panic!("{}: {e}", s.name));
        println!("{} (seeds {}-{}):", s.name, s.seed, s.seed + SEEDS - 1);
        for b in ensemble_bands(s, &runs, alpha) {
            broken.extend(check_band(&s.name, &b, runs.len(), t));
        }
    }
    let (open, new): (Vec<Broken>, Vec<Broken>) = broken.into_iter().partition(known);
    for b in &open {
        println!("known open (docs/sil.md): {}", b.detail);
    }
    let new: Vec<&str> = new.iter().map(|b| b.detail.as_str()).collect();
    assert!(new.is_empty(), "{new:#?}");
}

//! Issue 17, the filter's honesty with the default fusion, judged over several seeds rather
//! than one draw (docs/filter.md, "Angular process noise of a turning target" and "Shared
//! bearing error"; the figures are in docs/sil.md, "Honesty over seeds").
//!
//! One run's NEES samples are strongly correlated in time, so the statistic here is the sum
//! of the NEES at epochs `EPOCH_SPACING_S` apart (longer than the filter's memory at
//! these ranges) over `M` seeds, against the two-sided 99 % chi-square bounds of
//! `3 * samples` degrees of freedom (Bar-Shalom, Li, Kirubarajan 2001, section 5.4.2).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use sil::backend::FswBackend;
use sil::observe::Observation;
use sil::report::{nav_errors, nees3};
use sil::stats::chi2_quantile;
use sil::{run_scenario_with, Framing, RunOutput, Scenario};
use std::path::PathBuf;

/// Spacing of the NEES samples within one run, s.
const EPOCH_SPACING_S: f64 = 10.0;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    Scenario::from_file(&path).unwrap()
}

fn run(s: &Scenario, seed: u64) -> RunOutput {
    run_scenario_with(&FswBackend::default(), s, seed, Framing::Ccsds).unwrap()
}

/// Which block of the 12 error states a NEES is taken of.
#[derive(Clone, Copy)]
enum Block {
    Position,
    Attitude,
}

/// The NEES of `block` at epochs `EPOCH_SPACING_S` apart from `from_s` on, where the range
/// is inside `range_m`.
fn epoch_nees(out: &RunOutput, block: Block, from_s: f64, range_m: (f64, f64)) -> Vec<f64> {
    let mut next = from_s;
    let mut v = Vec::new();
    for o in &out.observations {
        let Observation::Nav(n) = o else { continue };
        let t = n.t_us as f64 * 1e-6;
        if t < next {
            continue;
        }
        let Some(truth) = out.truth.iter().find(|s| (s.t_s - t).abs() < 1e-4) else {
            continue;
        };
        if !(range_m.0..range_m.1).contains(&truth.range_m()) {
            continue;
        }
        let e = nav_errors(n, truth);
        let (err, cov) = match block {
            Block::Position => (e[0], n.position_cov_m2),
            Block::Attitude => (e[2], n.attitude_cov_rad2),
        };
        if let Some(p) = cov {
            v.push(nees3(&err, &p));
            next = t + EPOCH_SPACING_S;
        }
    }
    v
}

/// Sum of the samples, its degrees of freedom and the two-sided 99 % bounds.
fn judge(samples: &[f64]) -> (f64, f64, f64, f64) {
    let dof = 3.0 * samples.len() as f64;
    let sum: f64 = samples.iter().sum();
    (
        sum,
        dof,
        chi2_quantile(0.005, dof),
        chi2_quantile(0.995, dof),
    )
}

/// The tumbling target (torque-free, 2.1 deg/s with nutation) with the default angular
/// process noise: the attitude NEES is consistent over five seeds (it was 12-14 in each
/// run with the constant 1e-8 rad²/s³ before the torque-free term).
#[test]
fn tumbling_attitude_nees_is_consistent_over_seeds() {
    let mut s = scenario("tumbling");
    s.duration_s = 160.0;
    let mut all = Vec::new();
    for seed in 4000..4005 {
        let out = run(&s, seed);
        all.extend(epoch_nees(&out, Block::Attitude, 20.0, (0.0, 10.0)));
    }
    let (sum, dof, lo, hi) = judge(&all);
    println!("tumbling attitude NEES: sum {sum:.1} over {dof} dof, 99 % bounds {lo:.1}-{hi:.1}");
    assert!(all.len() >= 60, "{}", all.len());
    assert!((lo..=hi).contains(&sum), "{sum} outside {lo}-{hi}");
}

/// Table XIV's noise (0.03 deg): with the shared bearing error's consider term in the
/// reported covariance the position NEES beyond 2.5 baselines is consistent over three
/// seeds (it was 20-53 per run, 0-25 % of samples in 3 sigma, before the term).
#[test]
fn table_xiv_position_nees_is_consistent_beyond_ten_inches_over_seeds() {
    let s = scenario("case-study-table-xiv");
    let mut all = Vec::new();
    for seed in 1..4 {
        let out = run(&s, seed);
        let r = &out.report;
        assert_eq!(r.nees.position.verdict, "consistent", "seed {seed}");
        assert_eq!(r.nees.attitude.verdict, "consistent", "seed {seed}");
        all.extend(epoch_nees(&out, Block::Position, 0.0, (0.635, 100.0)));
    }
    let (sum, dof, lo, hi) = judge(&all);
    println!("table XIV position NEES beyond 2.5 baselines: sum {sum:.1} over {dof} dof, 99 % bounds {lo:.1}-{hi:.1}");
    assert!(all.len() >= 150, "{}", all.len());
    assert!((lo..=hi).contains(&sum), "{sum} outside {lo}-{hi}");
}

/// The case study at 0.3 deg, three seeds: the filter's band RMS is within 1 deg and 1 % of
/// range out to 20 baselines (5.08 m) in every seed (1.30 deg at 15-20 baselines at seed 1
/// before the torque-free term lowered the app's angular noise floor), and each band's range
/// bias, averaged over the seeds, is within 3 of its standard errors across the seeds of
/// zero (one run's band bias is a mean of correlated samples: -0.64 to +0.98 sigma per
/// seed in the far bands, docs/sil.md).
#[test]
fn case_study_meets_1_deg_and_1_percent_to_20_baselines_over_seeds() {
    let s = scenario("case-study");
    let baseline = 0.254;
    let rms = |e: &sil::stats::ErrorStats| (e.sum_sq / e.count.max(1) as f64).sqrt();
    let mut biases: Vec<Vec<f64>> = Vec::new();
    for seed in 1..4 {
        let out = run(&s, seed);
        let bands = &out.report.bands;
        biases.resize(bands.len(), Vec::new());
        for (b, acc) in bands.iter().zip(biases.iter_mut()) {
            acc.push(b.range_bias_m);
            if b.range_min_m < 2.5 * baseline - 1e-9 || b.range_max_m > 20.0 * baseline + 1e-9 {
                continue;
            }
            let mid = 0.5 * (b.range_min_m + b.range_max_m);
            let (pos, att) = (rms(&b.position_m), rms(&b.attitude_deg));
            println!(
                "seed {seed}, {}-{} m: {:.1} mm, {att:.2} deg",
                b.range_min_m,
                b.range_max_m,
                1e3 * pos
            );
            assert!(
                att <= 1.0,
                "seed {seed}, band {} m: {att} deg",
                b.range_min_m
            );
            assert!(
                pos <= 0.01 * mid,
                "seed {seed}, band {} m: {pos} m",
                b.range_min_m
            );
        }
    }
    for (k, v) in biases.iter().enumerate() {
        let m = v.len() as f64;
        let mean = v.iter().sum::<f64>() / m;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0)).sqrt();
        println!(
            "band {k}: bias {:+.2} mm, standard error {:.2} mm",
            1e3 * mean,
            1e3 * sd / m.sqrt()
        );
        assert!(
            mean.abs() <= 3.0 * sd / m.sqrt() + 1e-3,
            "band {k}: {mean} m, sd {sd} m"
        );
    }
}

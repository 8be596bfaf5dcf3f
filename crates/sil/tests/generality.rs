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

use sil::honesty::{judge_over_seeds, Check, Limits};
use sil::Scenario;
use std::path::PathBuf;

/// Independent seeds per scenario: the file's seed and the next ones.
const SEEDS: u64 = 16;

/// Family-wise false-alarm probability of the statistical checks over all scenarios and
/// bands (Bonferroni: split evenly over them).
const FAMILY_ALPHA: f64 = 0.01;

/// What every generality scenario meets today, per band with samples, over the seeds:
/// looser than issue 17's targets ([`sil::honesty::ISSUE_17_TARGETS`]), which the shipped
/// scenarios are held to.
const HOLDS: Limits = Limits {
    min_coverage_3sigma: 0.93,
    max_coverage_3sigma: 1.0,
    max_abs_bias_sigma: 2.5,
    max_abs_bias_m: 1e-3,
    pcrb_ratio: (0.5, 1.5),
};

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/generality")
}

/// Bands that break a check today over the seeds, with what docs/sil.md ("Generality")
/// records of them: each stays listed until the filter work fixes it; any other break
/// fails the test.
const KNOWN_OPEN: &[(&str, f64, Check)] = &[
    // The far band of the fast approach: the filter lags the 4.3 cm/s approach (range
    // bias +1.33 +- 0.13 sigma, +31 mm), RMS 1.63x the PCRB (1.77x, NEES position 6.5
    // before the initialisation window; NEES 5.82 of 1.23-5.85 after it).
    ("generality-fast-off-axis", 2.0, Check::Pcrb),
    // The tumbling target's attitude covariance is pessimistic there (NEES 1.17 of 3).
    ("generality-tumbling-off-axis", 0.635, Check::NeesAttitude),
];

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
    let verdict = judge_over_seeds(&scenarios, SEEDS, FAMILY_ALPHA, &HOLDS, KNOWN_OPEN)
        .unwrap_or_else(|e| panic!("{e}"));
    verdict.expect_only_listed();
}

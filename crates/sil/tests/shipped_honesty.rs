//! Issue 17's targets on every shipped scenario (`scenarios/*.toml`, each with its own
//! `[filter]` tuning where it has one), every range band, judged over [`SEEDS`] seeds with
//! `sil::honesty`: |mean range error| <= 0.3 sigma or <= 1 mm, 97-99.9 % of position
//! errors inside their own 3 sigma, NEES position and attitude within their chi-square
//! bounds, filter RMS at most 1.5 times the posterior Cramér-Rao bound. The figures per
//! band are printed (`--nocapture`); the bands that miss a target today are listed in
//! [`KNOWN_OPEN`] with their figures (docs/sil.md, "Shipped scenarios against issue 17's
//! targets"), and any other miss fails the test, so the list can only shrink.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use sil::honesty::{judge_over_seeds, Check, ISSUE_17_TARGETS};
use sil::Scenario;
use std::path::PathBuf;

/// Independent seeds per scenario: the file's seed and the next ones.
const SEEDS: u64 = 16;

/// Family-wise false-alarm probability of the statistical checks over all scenarios and
/// bands (Bonferroni).
const FAMILY_ALPHA: f64 = 0.01;

/// Bands that miss a target today (build of 2026-12-18, 16 seeds), with their figures.
const KNOWN_OPEN: &[(&str, f64, Check)] = &[
    // The Table XIV hold at 10 in: the filter's covariance there is a fifth of a
    // millimetre, and the start of the recession (a 1.27 cm/s velocity step at 200 s) is
    // followed within about 3 s by the manoeuvre response (docs/filter.md, "Manoeuvres"),
    // whose error of a few millimetres over those seconds makes the band's RMS 3.1x the
    // PCRB (0.3 deg: 0.97x).
    ("case-study-table-xiv", 0.0, Check::Pcrb),
    // Docking's far start: beyond 15 baselines GLSDC's fixes themselves are biased short
    // (seeds 1000-1003, first 60 s at 5.4-6.0 m: mean -0.55 to -0.76 m, median -0.9 to
    // -1.3 m, cold or warm), and the filter, taking them as independent, converges onto that
    // bias by 2 m. With the initialisation window (an honest start, docs/filter.md): bias
    // -1.86 and -0.78 sigma, 17 % and 82 % in 3 sigma, RMS 2.7x and 2.4x the PCRB, NEES
    // 26.8 / 24.5 in the 4-8 m band (before it: -1.76, -0.79; 23 %, 82 %; NEES 24.3 / 22.0).
    ("docking", 2.0, Check::Pcrb),
    ("docking", 2.0, Check::Coverage),
    ("docking", 2.0, Check::Bias),
    ("docking", 4.0, Check::Pcrb),
    ("docking", 4.0, Check::Coverage),
    ("docking", 4.0, Check::Bias),
    ("docking", 4.0, Check::NeesPosition),
    ("docking", 4.0, Check::NeesAttitude),
    // The last 0.5 m of docking and the dropouts hold: RMS 0.36x and 0.20x the PCRB, so
    // the bound's measurement model overstates the noise there (sensitivity levels switch
    // near contact); in docking 5 of 16 seeds have no sigma on their samples in the band;
    // the dropouts' position NEES is pessimistic (1.14 of 1.18-5.99).
    ("docking", 0.0, Check::Pcrb),
    ("docking", 0.0, Check::Coverage),
    ("dropouts", 0.0, Check::Pcrb),
    ("dropouts", 0.0, Check::NeesPosition),
    // Power cycles: after the consider term and the joint observability rule (docs/health.md)
    // 92.6 +- 2.5 % in 3 sigma (no longer significantly below 97 %), but the shift common
    // to both sensors at 220 s is never corrected: RMS 4.3x the PCRB. (NEES position 6.58
    // before the initialisation window, 3.93 after it: docs/filter.md, "Initialisation
    // window".)
    ("power-cycles", 0.5, Check::Pcrb),
];

fn scenarios() -> Vec<Scenario> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut out: Vec<Scenario> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .map(|p| Scenario::from_file(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .collect();
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

#[test]
fn shipped_scenarios_meet_issue_17_targets_but_for_the_listed_bands() {
    let scenarios = scenarios();
    assert!(
        scenarios.len() >= 6,
        "{} shipped scenarios",
        scenarios.len()
    );
    let verdict = judge_over_seeds(
        &scenarios,
        SEEDS,
        FAMILY_ALPHA,
        &ISSUE_17_TARGETS,
        KNOWN_OPEN,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    verdict.expect_only_listed();
}

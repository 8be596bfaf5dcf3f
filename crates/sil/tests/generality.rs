//! Generality (issue 17): approaches no shipped scenario has, with the default filter tuning
//! (no `[filter]` section), `scenarios/generality/*.toml`: a tumbling target on an off-axis
//! recession, a fast off-axis approach, an approach through power cycles, packet loss and a
//! sensor dropout, and one sensor. Each runs once at its seed through the real flight
//! software; the honesty figures per band are printed (`--nocapture`) and what holds today
//! is asserted with the margins docs/sil.md records ("Generality"): the other engineer's
//! filter work is expected to tighten them, not this test's author's tuning.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use sil::backend::FswBackend;
use sil::report::{BandStats, RunReport};
use sil::{run_scenario_with, Framing, Scenario};
use std::path::PathBuf;

/// What every generality scenario meets today, per band with samples.
struct Holds {
    /// Least share of position errors inside their own 3 sigma (per component).
    min_coverage_3sigma: f64,
    /// Largest |range bias| in sigmas of the range error (issue target: 0.3, or 1 mm).
    max_abs_bias_sigma: f64,
    /// The filter RMS over the PCRB, position, inside this interval.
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

fn print_band(b: &BandStats) {
    println!(
        "  {:.3}-{:.3} m: pos rms {:.4} m, PCRB {:.4} m (x{:.2}), att rms {:.3} deg, PCRB {:.3} deg (x{:.2}), \
         bias {:+.2} mm = {:+.2} sigma, in 3 sigma {:.1} %, NEES pos {:.2}",
        b.range_min_m,
        b.range_max_m,
        rms(&b.position_m),
        b.pcrb_position_rms_m,
        b.rms_over_pcrb_position,
        rms(&b.attitude_deg),
        b.pcrb_attitude_rms_deg,
        b.rms_over_pcrb_attitude,
        1e3 * b.range_bias_m,
        b.range_bias_sigma,
        100.0 * b.position_m.containment_3sigma(),
        b.nees_position.mean(),
    );
}

fn check(r: &RunReport) -> Vec<String> {
    let mut broken = Vec::new();
    println!(
        "{} (seed {}): NEES position {} ({:.2}), attitude {} ({:.2})",
        r.scenario,
        r.seed,
        r.nees.position.verdict,
        r.nees.position.mean,
        r.nees.attitude.verdict,
        r.nees.attitude.mean
    );
    for verdict in [&r.nees.position.verdict, &r.nees.attitude.verdict] {
        if verdict != "consistent" {
            broken.push(format!("{}: NEES {verdict}", r.scenario));
        }
    }
    for b in r.bands.iter().chain(std::iter::once(&r.overall)) {
        if b.position_m.count == 0 {
            continue;
        }
        print_band(b);
        let at = format!(
            "{} band {:.3}-{:.3} m",
            r.scenario, b.range_min_m, b.range_max_m
        );
        let ratio = b.rms_over_pcrb_position;
        if !(b.pcrb_position_rms_m.is_finite() && b.rms_over_pcrb_attitude.is_finite()) {
            broken.push(format!("{at}: no PCRB"));
        }
        if !(HOLDS.pcrb_ratio.0..=HOLDS.pcrb_ratio.1).contains(&ratio) {
            broken.push(format!("{at}: RMS/PCRB {ratio:.2}"));
        }
        let cover = b.position_m.containment_3sigma();
        // A NaN coverage (no sigma) fails too.
        if cover.is_nan() || cover < HOLDS.min_coverage_3sigma {
            broken.push(format!("{at}: 3-sigma coverage {cover:.3}"));
        }
        let bias_ok =
            b.range_bias_sigma.abs() <= HOLDS.max_abs_bias_sigma || b.range_bias_m.abs() <= 1e-3;
        if !bias_ok {
            broken.push(format!("{at}: bias {:+.2} sigma", b.range_bias_sigma));
        }
    }
    broken
}

#[test]
fn default_tuning_stays_honest_on_approaches_no_scenario_ships() {
    let mut names = Vec::new();
    let mut broken = Vec::new();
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
        let out = run_scenario_with(&FswBackend::default(), &s, s.seed, Framing::Ccsds)
            .unwrap_or_else(|e| panic!("{}: {e}", s.name));
        broken.extend(check(&out.report));
        names.push(s.name);
    }
    names.sort();
    assert_eq!(
        names,
        [
            "generality-fast-off-axis",
            "generality-faults",
            "generality-one-sensor",
            "generality-tumbling-off-axis"
        ]
    );
    assert!(broken.is_empty(), "{broken:#?}");
}

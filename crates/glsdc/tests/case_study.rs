//! The case study of section VI.B (SPEC.md section 4) at both noise levels of SPEC.md
//! section 3: two sensors at ±5 in, the five-beacon cross, intensity 5000 at level 1, 5 Hz,
//! hold at 10 in then recede at 0.5 in/s, GLSDC warm-started from the previous epoch with
//! near-field pose feedback. Reports the accuracy at 10 in and the range at which the
//! solution fails (defined in docs/glsdc.md), against the dissertation's 15 baselines.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::cast_possible_truncation)]

mod common;

use common::*;
use glsdc::{
    solve_with_feedback, FeedbackConfig, LedAxis, Pose, RawObservation, SolveStatus, SolverConfig,
};
use nalgebra::Vector3;
use nav_types::{Mrp, SensitivityLevel};
use northstar_model::noise::{self, NoiseLevel};
use northstar_model::{CalibrationTable, RawXyi};

const LEVEL: SensitivityLevel = SensitivityLevel::L1;
const BASELINE_IN: f64 = 10.0;
const RATE_HZ: f64 = 5.0;

struct Run {
    /// (range in, attitude error deg, relative range error, predicted 1-σ attitude deg,
    /// status)
    epochs: Vec<(f64, f64, f64, f64, SolveStatus)>,
    /// Cold solves from the case-study start every 5 in: (range in, converged to the
    /// truth's basin).
    cold: Vec<(f64, bool)>,
}

fn run(level: NoiseLevel, hold_epochs: usize, end_in: f64, seed: u64) -> Run {
    let table = CalibrationTable::appendix_b(LEVEL);
    let tables = [table, table];
    let g = case_study_geometry(table.head_position_m());
    let led = LedAxis::TargetFrame(-Vector3::z());
    let scale = level.sigma_scale();
    let mut rng = Normal::new(seed);
    let cfg = SolverConfig::default();
    let mut estimate = case_study_start();
    let mut first = true;
    let mut epochs = Vec::new();
    let mut cold = Vec::new();
    let recede = ((end_in - 10.0) / (0.5 / RATE_HZ)) as usize;
    for k in 0..hold_epochs + recede {
        let z_in = 10.0 + 0.5 / RATE_HZ * k.saturating_sub(hold_epochs) as f64;
        let truth = Pose::new(inch3(0.0, 0.0, z_in), Mrp::identity());
        let mut raw = Vec::new();
        for s in 0..2 {
            for b in 0..5 {
                let Some(m) = detailed_raw(&g, &table, &truth, s, b, led) else {
                    continue;
                };
                // Section VI.B: constant intensity reading 5000 for every beacon.
                let mean = RawXyi {
                    x: m.x,
                    y: m.y,
                    i: noise::CASE_STUDY_INTENSITY_RAW,
                };
                let n = [rng.sample(), rng.sample(), rng.sample()];
                let meas = noise::sample_xyi(LEVEL, &mean, scale, n);
                raw.push(RawObservation {
                    sensor: s as u8,
                    beacon: b as u8,
                    xy_raw: [meas.x, meas.y],
                    r_xy_raw: noise::xy_covariance_raw(LEVEL, &mean) * (scale * scale),
                });
            }
        }
        let fb = FeedbackConfig {
            passes: if first { 20 } else { 1 },
            correct_from_initial: !first,
            led,
            ..FeedbackConfig::default()
        };
        let out = solve_with_feedback(&g, &tables, &raw, &estimate, &cfg, &fb);
        if k >= hold_epochs && (k - hold_epochs).is_multiple_of(50) {
            let cold_fb = FeedbackConfig {
                passes: 20,
                led,
                ..FeedbackConfig::default()
            };
            let c = solve_with_feedback(&g, &tables, &raw, &case_study_start(), &cfg, &cold_fb)
                .solution;
            let p = &c.covariance;
            let sig = (p[(3, 3)] + p[(4, 4)] + p[(5, 5)]).max(0.0).sqrt();
            let ok = c.status == SolveStatus::Converged
                && attitude_error_rad(&c.pose, &truth) < 5.0 * sig.max(1e-3)
                && (c.pose.position_m - truth.position_m).norm() < 0.5 * truth.position_m.norm();
            cold.push((z_in, ok));
        }
        let sol = out.solution;
        let att = attitude_error_rad(&sol.pose, &truth).to_degrees();
        let rng_err =
            (sol.pose.position_m.norm() - truth.position_m.norm()).abs() / truth.position_m.norm();
        let p = &sol.covariance;
        let sig_att = (p[(3, 3)] + p[(4, 4)] + p[(5, 5)])
            .max(0.0)
            .sqrt()
            .to_degrees();
        epochs.push((z_in, att, rng_err, sig_att, sol.status));
        if sol.status == SolveStatus::Converged {
            estimate = sol.pose;
            first = false;
        }
    }
    Run { epochs, cold }
}

fn report(name: &str, r: &Run) {
    let mut lo = 10.0;
    while lo < 160.0 {
        let bin: Vec<_> = r
            .epochs
            .iter()
            .filter(|e| e.0 >= lo && e.0 < lo + 10.0)
            .collect();
        if !bin.is_empty() {
            let n = bin.len() as f64;
            let rms_att = (bin.iter().map(|e| e.1 * e.1).sum::<f64>() / n).sqrt();
            let rms_rng = (bin.iter().map(|e| e.2 * e.2).sum::<f64>() / n).sqrt();
            let sig = bin.iter().map(|e| e.3).sum::<f64>() / n;
            let bad = bin.iter().filter(|e| e.4 != SolveStatus::Converged).count();
            println!("{name} {lo:5.0}-{:3.0} in: att rms {rms_att:8.3} deg (pred {sig:8.3}), range rms {:7.3} %, not converged {bad}", lo + 10.0, 100.0 * rms_rng);
        }
        lo += 10.0;
    }
}

/// RMS attitude error (deg), RMS relative range error and mean predicted 1-σ attitude (deg)
/// over the epochs in `[lo, hi)` inches.
fn bin_stats(r: &Run, lo: f64, hi: f64) -> (f64, f64, f64) {
    let bin: Vec<_> = r.epochs.iter().filter(|e| e.0 >= lo && e.0 < hi).collect();
    let n = bin.len() as f64;
    (
        (bin.iter().map(|e| e.1 * e.1).sum::<f64>() / n).sqrt(),
        (bin.iter().map(|e| e.2 * e.2).sum::<f64>() / n).sqrt(),
        bin.iter().map(|e| e.3).sum::<f64>() / n,
    )
}

/// "Fails" (docs/glsdc.md): the start of the first 10 in range bin whose RMS attitude error
/// exceeds 10°, or where a warm-started solve (one after the first converged epoch) does not
/// converge; `None` if never.
fn failure_range_in(r: &Run) -> Option<f64> {
    let acquired = r
        .epochs
        .iter()
        .position(|e| e.4 == SolveStatus::Converged)
        .unwrap_or(r.epochs.len());
    let warm = r.epochs.get(acquired..).unwrap_or(&[]);
    let mut lo = 10.0;
    while lo < 160.0 {
        let not_conv = warm
            .iter()
            .any(|e| e.0 >= lo && e.0 < lo + 10.0 && e.4 != SolveStatus::Converged);
        if not_conv || bin_stats(r, lo, lo + 10.0).0 > 10.0 {
            return Some(lo);
        }
        lo += 10.0;
    }
    None
}

#[test]
fn case_study_both_noise_levels() {
    for (name, level) in [
        ("TableXiv", NoiseLevel::TableXiv),
        ("0.3deg", NoiseLevel::CaseStudy0p3Deg),
    ] {
        let r = run(level, 100, 160.0, 0x5eed);
        report(name, &r);
        // The first epochs are cold solves from the case-study start (20 feedback passes)
        // until one converges: with the Table XIV draw of this seed (rand_distr normals)
        // the very first stops at MaxIterations and the second converges (docs/glsdc.md,
        // item 8; open for the GLSDC work). Acquisition within two epochs; from then on
        // every warm-started epoch of the hold converges.
        for (k, e) in r.epochs.iter().enumerate().take(100) {
            if e.4 != SolveStatus::Converged {
                println!(
                    "{name}: hold epoch {k} {:?}, attitude error {:.2} deg",
                    e.4, e.1
                );
            }
        }
        let acquired = r
            .epochs
            .iter()
            .position(|e| e.4 == SolveStatus::Converged)
            .unwrap();
        assert!(acquired <= 1, "{name}: acquired at epoch {acquired}");
        // Accuracy at 10 in (the 20 s hold, warm-started): RMS error consistent with the
        // predicted 1-σ (99-100 draws: the RMS ratio is within ±25 % with overwhelming
        // probability).
        let hold: Vec<_> = r.epochs.iter().take(100).skip(acquired).collect();
        let n = hold.len() as f64;
        let rms = (hold.iter().map(|e| e.1 * e.1).sum::<f64>() / n).sqrt();
        let pred = hold.iter().map(|e| e.3).sum::<f64>() / n;
        let rng_rms = (hold.iter().map(|e| e.2 * e.2).sum::<f64>() / n).sqrt();
        println!(
            "{name}: at 10 in attitude RMS {rms:.3} deg (predicted {pred:.3}), range RMS {:.3} %",
            100.0 * rng_rms
        );
        assert!(hold.iter().all(|e| e.4 == SolveStatus::Converged));
        assert!(
            rms / pred > 0.75 && rms / pred < 1.25,
            "{name}: {rms} vs {pred}"
        );
        let fail = failure_range_in(&r);
        let cold_fail = r.cold.iter().find(|c| !c.1).map(|c| c.0);
        let (att_end, rng_end, _) = bin_stats(&r, 150.0, 160.0);
        println!("{name}: fails at {fail:?} in ({:?} baselines); cold start from [0.1 0.1 0.1] in first fails at {cold_fail:?} in; 150-160 in: attitude RMS {att_end:.2} deg, range RMS {:.2} %", fail.map(|f| f / BASELINE_IN), 100.0 * rng_end);
        match level {
            NoiseLevel::TableXiv => {
                // Ten times less noise: no failure on the dissertation's trajectory.
                assert_eq!(fail, None);
                assert!(att_end < 2.0);
            }
            NoiseLevel::CaseStudy0p3Deg => {
                // Section VI.C: fails near 15 baselines, ends near 10° and 7 % of range.
                let f = fail.expect("0.3 deg noise must fail before 160 in");
                assert!((100.0..=160.0).contains(&f), "fails at {f} in");
                assert!(att_end > 5.0 && att_end < 20.0, "{att_end}");
                assert!(rng_end > 0.02 && rng_end < 0.15, "{rng_end}");
            }
        }
    }
}

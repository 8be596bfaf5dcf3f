//! Power-cycle shift detection and bias estimation (section V.A.2, eq 5.9).

// Tests and benches may index, unwrap and panic: a failed assertion is how they report.
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]
#![allow(clippy::needless_range_loop)] // per-axis loops index several arrays in parallel

// The deterministic generators and residual builders shared with the health tests.
#[path = "../../health/tests/common/mod.rs"]
mod common;

use common::{residuals, Normal, SIGMA_BEACON_RAW};
use nav_types::FrequencyId;
use power_cycle::detector::chi2_quantile;
use power_cycle::{
    BiasConfig, BiasObservability, BiasState, BiasStepInput, BiasTrigger, PowerCycleDetector,
    Residual,
};

const DT_S: f64 = 0.2; // 5 Hz, section VI.B

/// Runs `cycles` cycles with the app applying the detector's correction each cycle, and a
/// true bias that becomes `shift` at cycle `shift_at`. Returns the cycle of the first
/// detection after the shift and the final detector.
struct Run {
    detected_at: Option<usize>,
    false_alarms: usize,
    det: PowerCycleDetector,
}

fn run(
    cfg: BiasConfig,
    seed: u64,
    cycles: usize,
    shift_at: usize,
    shift: [f64; 2],
    gain: f64,
) -> Run {
    let mut rng = Normal::new(seed);
    let mut det = PowerCycleDetector::new(cfg).unwrap();
    let mut applied = [0.0; 2];
    let mut out = Run {
        detected_at: None,
        false_alarms: 0,
        det,
    };
    for k in 0..cycles {
        let bias = if k >= shift_at { shift } else { [0.0; 2] };
        let r = residuals(&mut rng, bias, applied, gain);
        let step = det.step(&BiasStepInput {
            now_s: k as f64 * DT_S,
            restart: false,
            residuals: &r,
            applied_correction_raw: applied,
            others_pin_pose: true,
        });
        if step.armed == Some(BiasTrigger::Detected) {
            if k >= shift_at && out.detected_at.is_none() {
                out.detected_at = Some(k);
            } else if k < shift_at {
                out.false_alarms += 1;
            }
        }
        applied = step.report.correction_raw;
    }
    out.det = det;
    out
}

fn calibrated() -> BiasConfig {
    BiasConfig {
        arm_at_boot: false,
        ..BiasConfig::default()
    }
}

#[test]
fn one_sigma_shift_is_detected_within_two_cycles_and_estimate_is_inside_3_sigma() {
    // The shift of section V.A.2 at its 1-sigma size, both signs over the trials.
    let mut outside = 0;
    let trials = 200;
    for seed in 0..trials {
        let s = if seed % 2 == 0 { 1.0 } else { -1.0 };
        let shift = [46.5 * s, -50.3 * s];
        let r = run(calibrated(), seed, 150, 100, shift, 1.0);
        let at = r.detected_at.expect("shift not detected");
        assert!(at <= 101, "seed {seed}: detected at {at}");
        assert_eq!(r.false_alarms, 0, "seed {seed}");
        let rep = r.det.report();
        assert_eq!(rep.state, BiasState::Converged);
        for a in 0..2 {
            let err = rep.estimate_raw[a] - shift[a];
            if err.abs() > 3.0 * rep.estimate_sigma_raw[a] {
                outside += 1;
            }
            // And the correction is the estimate.
            assert_eq!(rep.correction_raw[a], rep.estimate_raw[a]);
        }
    }
    eprintln!(
        "1-sigma shift: {outside} of {} axis estimates outside 3 sigma",
        2 * trials
    );
    // 3-sigma: 0.27 % expected of 400 axis checks; allow 4 (1 %).
    assert!(outside <= 4, "{outside} of {} outside 3 sigma", 2 * trials);
}

#[test]
fn small_shift_is_detected_within_cusum_delay() {
    // 12 raw: about 2.9 sigma of the 5-beacon mean (9.35 / sqrt 5 = 4.2 raw). Siegmund's
    // approximation of the CUSUM delay with k = 0.75, h = 8 gives about 4-5 cycles.
    let sigma_mean = SIGMA_BEACON_RAW / 5f64.sqrt();
    let delta = 12.0 / sigma_mean - 0.75;
    let b = 8.0 + 1.166;
    let expected = ((-2.0 * delta * b).exp() + 2.0 * delta * b - 1.0) / (2.0 * delta * delta);
    let mut worst = 0;
    for seed in 0..100 {
        let r = run(calibrated(), 1000 + seed, 200, 100, [12.0, 0.0], 1.0);
        let at = r.detected_at.expect("not detected") - 100 + 1;
        worst = worst.max(at);
    }
    eprintln!("12 raw shift: worst delay {worst} cycles, Siegmund mean {expected:.1}");
    assert!(
        (worst as f64) <= 2.5 * expected + 2.0,
        "worst delay {worst} vs expected {expected:.1}"
    );
}

#[test]
fn no_shift_false_alarm_rate_is_low() {
    // Converged estimator, corrected residuals zero-mean: 20000 cycles (over an hour at 5 Hz).
    let cfg = BiasConfig::default();
    let mut rng = Normal::new(7);
    let bias = [30.0, -20.0];
    let mut det = PowerCycleDetector::new(cfg).unwrap();
    let mut applied = [0.0; 2];
    let mut alarms = 0;
    for k in 0..20_000 {
        let r = residuals(&mut rng, bias, applied, 1.0);
        let step = det.step(&BiasStepInput {
            now_s: k as f64 * DT_S,
            restart: false,
            residuals: &r,
            applied_correction_raw: applied,
            others_pin_pose: true,
        });
        if step.armed == Some(BiasTrigger::Detected) {
            alarms += 1;
        }
        applied = step.report.correction_raw;
    }
    eprintln!("h = 8: {alarms} false alarms in 20000 cycles");
    // Siegmund: about 2e5 cycles between alarms for the four one-sided tests.
    assert!(alarms <= 1, "{alarms} false alarms in 20000 cycles");
    // The estimate is still the bias: the corrections accumulate, not reset.
    let rep = det.report();
    for a in 0..2 {
        assert!((rep.estimate_raw[a] - bias[a]).abs() <= 3.0 * rep.estimate_sigma_raw[a]);
    }
}

#[test]
fn false_alarm_count_follows_cusum_theory_at_a_low_threshold() {
    // With h = 3 the test must fire regularly: checks that the statistic is really normalised
    // (a too-large predicted sigma would give none, a too-small one far too many).
    let cfg = BiasConfig {
        cusum_h: 3.0,
        ..calibrated()
    };
    let r = run(cfg, 11, 20_000, usize::MAX, [0.0; 2], 1.0);
    let (k, b): (f64, f64) = (0.75, 3.0 + 1.166);
    let arl_one_side = ((2.0 * k * b).exp() - 2.0 * k * b - 1.0) / (2.0 * k * k);
    let expected = 20_000.0 * 4.0 / arl_one_side;
    let got = r.false_alarms as f64;
    eprintln!("h = 3: {got} false alarms in 20000 cycles, Siegmund {expected:.0}");
    assert!(
        got > expected / 3.0 && got < expected * 3.0,
        "{got} alarms, Siegmund predicts {expected:.0}"
    );
}

#[test]
fn restart_event_arms_r_bias_then_estimate_converges() {
    let mut rng = Normal::new(3);
    let mut det = PowerCycleDetector::new(calibrated()).unwrap();
    assert_eq!(det.report().state, BiasState::Calibrated);
    assert_eq!(det.report().inflation_raw2, [0.0; 2]);
    let bias = [-61.0, 35.0];
    let mut applied = [0.0; 2];
    let mut converged_at = None;
    for k in 0..40 {
        let r = residuals(&mut rng, bias, applied, 1.0);
        let step = det.step(&BiasStepInput {
            now_s: k as f64 * DT_S,
            restart: k == 5,
            residuals: if k == 5 { &[] } else { &r },
            applied_correction_raw: applied,
            others_pin_pose: true,
        });
        if k == 5 {
            assert_eq!(step.armed, Some(BiasTrigger::Restart));
            // Eq 5.9 inflation, no correction yet.
            assert_eq!(step.report.state, BiasState::Estimating);
            assert_eq!(step.report.inflation_raw2, [46.5 * 46.5, 50.3 * 50.3]);
            assert_eq!(step.report.correction_raw, [0.0; 2]);
            let full = step.report.xyi_inflation(5000.0);
            assert!((full[(2, 2)] - (0.01 * 5000.0f64).powi(2)).abs() < 1e-9);
        }
        if step.converged_now {
            converged_at = Some(k);
        }
        applied = step.report.correction_raw;
    }
    // min_updates = 3 residual updates after the restart (cycles 6, 7, 8).
    assert_eq!(converged_at, Some(8));
    let rep = det.report();
    for a in 0..2 {
        assert!((rep.estimate_raw[a] - bias[a]).abs() <= 3.0 * rep.estimate_sigma_raw[a]);
        assert!(rep.inflation_raw2[a] <= 10.0 * 10.0);
    }
}

#[test]
fn single_sensor_shift_is_unobservable_and_r_bias_stays() {
    let mut rng = Normal::new(5);
    let mut det = PowerCycleDetector::new(calibrated()).unwrap();
    for k in 0..100 {
        // With one sensor the pose absorbs the shift: residuals are zero-mean. Even a
        // non-zero mean must not be used.
        let r = residuals(
            &mut rng,
            [40.0, 40.0],
            [0.0; 2],
            if k < 50 { 0.0 } else { 1.0 },
        );
        let step = det.step(&BiasStepInput {
            now_s: k as f64 * DT_S,
            restart: k == 10,
            residuals: &r,
            applied_correction_raw: [0.0; 2],
            others_pin_pose: false,
        });
        assert_eq!(step.report.observability, BiasObservability::Unobservable);
        assert_ne!(step.armed, Some(BiasTrigger::Detected));
        if k >= 10 {
            assert_eq!(step.report.state, BiasState::Estimating);
            assert_eq!(step.report.inflation_raw2, [46.5 * 46.5, 50.3 * 50.3]);
            assert_eq!(step.report.estimate_raw, [0.0; 2]);
        } else {
            assert_eq!(step.report.state, BiasState::Calibrated);
        }
    }
}

#[test]
fn partial_absorption_gain_still_converges_to_the_shift() {
    // Half of the shift absorbed by the pose (residual_gain 0.5 known from the geometry).
    let cfg = BiasConfig {
        residual_gain: 0.5,
        ..calibrated()
    };
    let shift = [50.0, -40.0];
    let r = run(cfg, 21, 200, 50, shift, 0.5);
    assert!(r.detected_at.unwrap() <= 52);
    let rep = r.det.report();
    assert_eq!(rep.state, BiasState::Converged);
    for a in 0..2 {
        assert!((rep.estimate_raw[a] - shift[a]).abs() <= 3.0 * rep.estimate_sigma_raw[a]);
    }
}

#[test]
fn non_finite_and_bad_sigma_residuals_are_discarded() {
    let mut det = PowerCycleDetector::new(BiasConfig {
        arm_at_boot: true,
        ..BiasConfig::default()
    })
    .unwrap();
    let f = FrequencyId::new(0).unwrap();
    let bad = [
        Residual {
            frequency: f,
            dx_raw: f64::NAN,
            dy_raw: 0.0,
            sigma_x_raw: 9.0,
            sigma_y_raw: 9.0,
        },
        Residual {
            frequency: f,
            dx_raw: 1.0,
            dy_raw: 0.0,
            sigma_x_raw: 0.0,
            sigma_y_raw: 9.0,
        },
        Residual {
            frequency: f,
            dx_raw: 1.0,
            dy_raw: f64::INFINITY,
            sigma_x_raw: 9.0,
            sigma_y_raw: 9.0,
        },
    ];
    let step = det.step(&BiasStepInput {
        now_s: 0.0,
        restart: false,
        residuals: &bad,
        applied_correction_raw: [f64::NAN, 0.0],
        others_pin_pose: true,
    });
    assert!(step.non_finite);
    assert!(step.rejected);
    let rep = step.report;
    for v in rep
        .estimate_raw
        .iter()
        .chain(&rep.inflation_raw2)
        .chain(&rep.correction_raw)
    {
        assert!(v.is_finite());
    }
    assert_eq!(rep.state, BiasState::Estimating);
}

#[test]
fn config_validation_rejects_bad_values() {
    for bad in [
        BiasConfig {
            cusum_h: 0.0,
            ..BiasConfig::default()
        },
        BiasConfig {
            cusum_k: f64::NAN,
            ..BiasConfig::default()
        },
        BiasConfig {
            residual_gain: 1.5,
            ..BiasConfig::default()
        },
        BiasConfig {
            min_residuals: 0,
            ..BiasConfig::default()
        },
        BiasConfig {
            drift_raw_per_sqrt_s: -1.0,
            ..BiasConfig::default()
        },
        BiasConfig {
            consistency_z: 0.0,
            ..BiasConfig::default()
        },
    ] {
        assert!(PowerCycleDetector::new(bad).is_err());
    }
}

/// One step of `det` on five noisy residuals carrying `bias - applied`, beacon `outlier.0`
/// also off by `outlier.1` raw in X and Y (the near-field model residual of one beacon at
/// the edge of the field of view, docs/health.md "Consistency gate").
fn step_with_outlier(
    det: &mut PowerCycleDetector,
    rng: &mut Normal,
    k: usize,
    bias: [f64; 2],
    applied: [f64; 2],
    outlier: (usize, f64),
) -> power_cycle::BiasStep {
    let mut r = residuals(rng, bias, applied, 1.0);
    r[outlier.0].dx_raw += outlier.1;
    r[outlier.0].dy_raw -= outlier.1;
    det.step(&BiasStepInput {
        now_s: k as f64 * DT_S,
        restart: false,
        residuals: &r,
        applied_correction_raw: applied,
        others_pin_pose: true,
    })
}

#[test]
fn wilson_hilferty_quantile_matches_the_chi_square_table() {
    // Exact 99.9 % quantiles for 1-4 degrees of freedom (z = 3.0902).
    for (dof, exact) in [(1u16, 10.828), (2, 13.816), (3, 16.266), (4, 18.467)] {
        let q = chi2_quantile(dof, 3.0902);
        // Wilson-Hilferty is a little above the exact quantile at few degrees of freedom.
        assert!(
            q >= exact && q / exact - 1.0 < 0.035,
            "dof {dof}: {q} vs {exact}"
        );
    }
}

#[test]
fn consistency_gate_passes_noise_at_its_nominal_rate() {
    // Pure whole-field noise: the gate must reject p = 1e-3 per axis, 2e-3 per cycle (the
    // scatter is normalised by the predicted sigmas, so a wrong normalisation shows here).
    let mut rng = Normal::new(17);
    let mut det = PowerCycleDetector::new(calibrated()).unwrap();
    let cycles = 20_000;
    let mut inconsistent = 0usize;
    for k in 0..cycles {
        let s = step_with_outlier(&mut det, &mut rng, k, [0.0; 2], [0.0; 2], (0, 0.0));
        inconsistent += usize::from(s.inconsistent);
    }
    // Binomial(20000, 2e-3): mean 40, sigma 6.3; allow 4 sigma either way.
    eprintln!("consistency gate: {inconsistent} of {cycles} noise cycles rejected (40 expected)");
    assert!((15..=65).contains(&inconsistent), "{inconsistent}");
}

#[test]
fn a_single_beacon_outlier_is_not_a_whole_field_shift() {
    // Docking at contact range (docs/sil.md): one beacon near the edge of the field of view
    // carries a model residual of hundreds to thousands of raw units for seconds while the
    // others are fine. Before the gate its weight in the mean (a fifth here) raised a CUSUM
    // alarm in the first cycle and the estimate converged on a false correction.
    let mut alarms = 0;
    let trials = 100;
    for seed in 0..trials {
        let mut rng = Normal::new(500 + seed);
        let mut det = PowerCycleDetector::new(calibrated()).unwrap();
        let beacon = (seed % 5) as usize;
        for k in 0..200 {
            // 20 s of outlier growing from 100 to 2000 raw (11 to 210 beacon sigmas).
            let size = if (50..150).contains(&k) {
                100.0 + 19.0 * (k - 50) as f64
            } else {
                0.0
            };
            let s = step_with_outlier(&mut det, &mut rng, k, [0.0; 2], [0.0; 2], (beacon, size));
            if s.armed == Some(BiasTrigger::Detected) {
                alarms += 1;
            }
            if size > 0.0 {
                assert!(
                    s.inconsistent,
                    "seed {seed} cycle {k}: outlier passed the gate"
                );
            }
            assert_eq!(s.report.correction_raw, [0.0; 2]);
        }
    }
    eprintln!("single-beacon outlier: {alarms} detections in {trials} trials");
    // 200 noise cycles per trial at h = 8 (2e5 cycles between false alarms): 0 expected.
    assert_eq!(alarms, 0);
}

#[test]
fn an_outlier_does_not_drag_a_converged_estimate() {
    // A real shift is detected and estimated; then one beacon goes bad for 10 s. The
    // estimate must still be the shift (the gate keeps the outlier out of the update).
    let shift = [46.5, -50.3];
    let mut outside = 0;
    for seed in 0..50 {
        let mut rng = Normal::new(900 + seed);
        let mut det = PowerCycleDetector::new(calibrated()).unwrap();
        let mut applied = [0.0; 2];
        for k in 0..200 {
            let bias = if k >= 20 { shift } else { [0.0; 2] };
            let size = if (100..150).contains(&k) { 800.0 } else { 0.0 };
            let s = step_with_outlier(&mut det, &mut rng, k, bias, applied, (2, size));
            applied = s.report.correction_raw;
        }
        let rep = det.report();
        assert_eq!(rep.state, BiasState::Converged, "seed {seed}");
        for a in 0..2 {
            if (rep.estimate_raw[a] - shift[a]).abs() > 3.0 * rep.estimate_sigma_raw[a] {
                outside += 1;
            }
        }
    }
    // 100 axis checks at 3 sigma: 0.27 expected; allow 2.
    assert!(
        outside <= 2,
        "{outside} of 100 axis estimates outside 3 sigma"
    );
}

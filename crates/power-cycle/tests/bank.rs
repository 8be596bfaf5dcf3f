//! Joint observability of the power-cycle shifts of several sensors (section V.A.2, eq 5.9;
//! docs/health.md, "Joint observability").
//!
//! GLSDC solves one pose from every sensor's beacons, so the post-fit residuals of a
//! shifted sensor show its shift only when the other sensors' shifts are known: two sensors
//! shifted at once move the pose by the common part of their shifts, which then shows in
//! neither sensor's residuals. The model of that here: with every sensor in `shifted`
//! carrying `b_s`, the post-fit residuals of sensor `s` are `b_s - c` plus noise, with `c`
//! the mean error over the sensors (the part the pose absorbs, equal weights).

// Tests may index, unwrap and panic: a failed assertion is how they report.
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

#[path = "../../health/tests/common/mod.rs"]
mod common;

use common::{residuals, Normal};
use power_cycle::{BiasBank, BiasConfig, BiasObservability, BiasState, SensorBiasInput};

const DT_US: u64 = 200_000; // 5 Hz, section VI.B

/// Runs two sensors for `cycles` cycles, both at `shift` (zero for a sensor that did not
/// restart), restarted at cycle 0 where `restart` says; the app applies every correction
/// the bank puts in force. Returns the bank, the applied corrections and the states and
/// observabilities of the last cycle.
fn run(
    seed: u64,
    cycles: u64,
    shift: [[f64; 2]; 2],
    restart: [bool; 2],
) -> (BiasBank, [[f64; 2]; 2], [(BiasState, BiasObservability); 2]) {
    let mut rng = Normal::new(seed);
    let mut bank = BiasBank::new(BiasConfig::default()).unwrap();
    let mut applied = [[0.0; 2]; 2];
    let mut last = [(BiasState::Calibrated, BiasObservability::Unobservable); 2];
    for k in 0..cycles {
        // The error each sensor carries after its correction, and the part the pose
        // absorbs: the weighted mean error, a sensor whose shift is being estimated
        // weighing nothing beside one that is not (its beacons carry `n R_bias`), equal
        // weights when both are.
        let err: [[f64; 2]; 2] =
            core::array::from_fn(|s| core::array::from_fn(|a| shift[s][a] - applied[s][a]));
        let w: [f64; 2] = core::array::from_fn(|s| {
            let estimating = (restart[s] && k == 0) || last[s].0 == BiasState::Estimating;
            if estimating && (restart[1 - s] && k == 0 || last[1 - s].0 == BiasState::Estimating) {
                0.5
            } else if estimating {
                0.0
            } else {
                1.0
            }
        });
        let total = w[0] + w[1];
        let common: [f64; 2] =
            core::array::from_fn(|a| (w[0] * err[0][a] + w[1] * err[1][a]) / total);
        let res: [_; 2] = core::array::from_fn(|s| {
            let seen: [f64; 2] = core::array::from_fn(|a| err[s][a] - common[a]);
            residuals(&mut rng, seen, [0.0; 2], 1.0)
        });
        let inputs: [SensorBiasInput<'_>; 2] = core::array::from_fn(|s| SensorBiasInput {
            restart: restart[s] && k == 0,
            level: None,
            residuals: &res[s],
            applied_correction_raw: applied[s],
        });
        let steps = bank.step(k * DT_US, &inputs, true);
        for s in 0..2 {
            let r = steps[s].unwrap().report;
            applied[s] = r.correction_raw;
            last[s] = (r.state, r.observability);
        }
    }
    (bank, applied, last)
}

/// Two sensors power-cycled together (the 220 s event of `scenarios/power-cycles.toml`):
/// neither pins the pose for the other, so neither shift is observable, both stay
/// Estimating at the eq 5.9 prior (inflating by it) and offer no correction. Before the
/// rule both "converged" in a few cycles to sigmas of about 2 raw on the differential part
/// alone, the common part of the shifts (here 40 raw in X) left in every later fix.
#[test]
fn two_sensors_shifted_together_stay_unobservable_at_the_eq_5_9_prior() {
    let prior = northstar_model::noise::power_cycle_bias_covariance_raw(0.0);
    for seed in 0..20 {
        let (bank, applied, last) = run(seed, 100, [[40.0, -30.0], [45.0, 20.0]], [true; 2]);
        for s in 0..2 {
            assert_eq!(
                last[s],
                (BiasState::Estimating, BiasObservability::Unobservable)
            );
            assert_eq!(applied[s], [0.0; 2]);
            let r = bank.report(s).unwrap();
            // The prior plus 20 s of drift (0.2 raw/sqrt(s)): nothing was learned.
            assert!(r.estimate_sigma_raw[0] >= prior.m11.sqrt(), "{r:?}");
            assert!(r.estimate_sigma_raw[1] >= prior.m22.sqrt(), "{r:?}");
        }
    }
}

/// One sensor power-cycled while the other stays calibrated: the calibrated one pins the
/// pose, the shift is observable, estimated inside its 3 sigma and corrected; the
/// calibrated sensor is not tested against a pose the shifted one moves while its shift is
/// unknown (Unobservable during those cycles), and is again afterwards.
#[test]
fn one_sensor_shifted_against_a_calibrated_one_converges_inside_3_sigma() {
    let shift = [[55.0, -40.0], [0.0, 0.0]];
    let mut outside = 0;
    for seed in 0..50 {
        let (bank, applied, last) = run(seed, 50, shift, [true, false]);
        assert_eq!(
            last[0],
            (BiasState::Converged, BiasObservability::Observable)
        );
        assert_eq!(
            last[1],
            (BiasState::Calibrated, BiasObservability::Observable)
        );
        let r = bank.report(0).unwrap();
        for a in 0..2 {
            if (applied[0][a] - shift[0][a]).abs() > 3.0 * r.estimate_sigma_raw[a] {
                outside += 1;
            }
        }
        assert_eq!(applied[1], [0.0; 2]);
    }
    // 100 axis estimates, 0.27 % expected outside 3 sigma.
    assert!(outside <= 2, "{outside} of 100 outside 3 sigma");
}

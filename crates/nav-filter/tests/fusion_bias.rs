//! Where the measurement covariance is evaluated decides whether the filter is biased
//! (docs/filter.md, "Covariance at the prior").
//!
//! A stereo-like fix has a range variance that grows as the fourth power of range
//! (`σ_ρ = ρ² σ_θ / b`, the GLSDC covariance of eqs 6.5-6.9 in the far field). Weighing each
//! fix with the covariance at its own position gives short fixes more weight: to first order
//! the estimate is biased by `σ_ρ² ∂ln w/∂ρ = −4 σ_ρ²/ρ`. Weighing with the covariance at the
//! filter's prediction removes the dependence of the weight on the fix's own error, and the
//! bias with it. Both are measured here on the same synthetic Gaussian fixes: the bias
//! against its standard error over independent runs, the NEES against chi-square bounds.
// Test code: a failed unwrap or index is how a test reports (the flight lint policy is for library code).
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

mod common;

use common::gauss;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use nav_filter::chi2::chi_square_quantile;
use nav_filter::{FilterConfig, NavFilter, PoseFix, UpdateOutcome};
use nav_types::Quaternion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Target range, m, on the chaser z axis.
const RANGE_M: f64 = 5.0;
/// Range sigma over range at `RANGE_M` (the 15-20 baseline band of the case study is 6 %).
const RANGE_FRACTION: f64 = 0.05;
/// Cross-range (bearing) sigma, rad.
const BEARING_SIGMA_RAD: f64 = 2e-3;
/// Independent runs, and fixes per run (5 Hz, 20 s).
const RUNS: usize = 200;
const FIXES: u64 = 100;

/// The stereo-like covariance at a position: range sigma `∝ ρ²`, cross-range `∝ ρ`, 0.5 deg
/// attitude, in axes along and across the line of sight.
fn stereo_covariance(p: &Vector3<f64>) -> Matrix6<f64> {
    let rho = p.norm();
    let u = p / rho;
    let sr = RANGE_FRACTION * rho * rho / RANGE_M;
    let st = BEARING_SIGMA_RAD * rho;
    let pos = Matrix3::identity() * (st * st) + u * u.transpose() * (sr * sr - st * st);
    let mut c = Matrix6::from_diagonal(&Vector6::repeat(0.5f64.to_radians().powi(2)));
    c.fixed_view_mut::<3, 3>(0, 0).copy_from(&pos);
    c
}

/// Final range error and position NEES of one run; `at_prior` picks where the covariance of
/// each fix is evaluated.
fn run(seed: u64, at_prior: bool) -> (f64, f64) {
    let cfg = FilterConfig {
        mean_motion_rad_s: 0.0,
        ..FilterConfig::default()
    };
    let truth = Vector3::new(0.0, 0.0, RANGE_M);
    let l = stereo_covariance(&truth).cholesky().unwrap().l();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f = NavFilter::new(cfg, 0).unwrap();
    let steps_per_fix = 10;
    for k in 0..FIXES {
        let t = k * steps_per_fix * cfg.step_us;
        if k > 0 {
            for _ in 0..steps_per_fix {
                f.propagate(None);
            }
        }
        let e = l * Vector6::from_fn(|_, _| gauss(&mut rng));
        let z = truth + e.fixed_rows::<3>(0);
        let dth: Vector3<f64> = e.fixed_rows::<3>(3).into_owned();
        let prior = f.output();
        let at = if at_prior && k > 0 {
            prior.position_m
        } else {
            z
        };
        let fix = PoseFix {
            time_us: t,
            position_m: z,
            attitude: Quaternion::from_rotation_vector(&dth),
            covariance: stereo_covariance(&at),
        };
        let out = f.update(&fix);
        assert!(
            matches!(
                out,
                UpdateOutcome::Initialised
                    | UpdateOutcome::Accepted { .. }
                    | UpdateOutcome::Rejected(nav_filter::Rejection::Gated { .. })
            ),
            "{out:?}"
        );
    }
    let out = f.output();
    let e = out.position_m - truth;
    let p = f
        .covariance()
        .unwrap()
        .fixed_view::<3, 3>(0, 0)
        .into_owned();
    let nees = (e.transpose() * p.try_inverse().unwrap() * e)[(0, 0)];
    (out.position_m.norm() - RANGE_M, nees)
}

/// Mean and standard error of the final range error, and the summed NEES, over the runs.
fn campaign(at_prior: bool) -> (f64, f64, f64) {
    let (mut s, mut s2, mut nees) = (0.0, 0.0, 0.0);
    for seed in 0..RUNS as u64 {
        let (e, n) = run(1000 + seed, at_prior);
        s += e;
        s2 += e * e;
        nees += n;
    }
    let n = RUNS as f64;
    let mean = s / n;
    let sd = ((s2 - n * mean * mean) / (n - 1.0)).sqrt();
    (mean, sd / n.sqrt(), nees)
}

/// Two-sided 99 % bounds on the sum of `RUNS` independent 3-dof NEES values.
fn nees_bounds() -> (f64, f64) {
    let dof = 3 * RUNS as u32;
    (
        chi_square_quantile(0.005, dof).unwrap(),
        chi_square_quantile(0.995, dof).unwrap(),
    )
}

#[test]
fn covariance_at_the_prior_is_unbiased_and_consistent() {
    let (bias, se, nees) = campaign(true);
    assert!(
        bias.abs() <= 3.0 * se,
        "bias {bias} m, standard error {se} m"
    );
    let (lo, hi) = nees_bounds();
    assert!(
        (lo..=hi).contains(&nees),
        "NEES sum {nees} outside {lo}..{hi}"
    );
}

#[test]
fn covariance_at_the_fix_is_biased_short_as_predicted() {
    let (bias, se, _) = campaign(false);
    let sr = RANGE_FRACTION * RANGE_M;
    let predicted = -4.0 * sr * sr / RANGE_M;
    assert!(bias < -10.0 * se, "bias {bias} m, standard error {se} m");
    // First order in σ_ρ/ρ and for a plain weighted mean: agreement within a factor 1.5.
    let ratio = bias / predicted;
    assert!(
        (0.67..=1.5).contains(&ratio),
        "bias {bias} m, predicted {predicted} m"
    );
}

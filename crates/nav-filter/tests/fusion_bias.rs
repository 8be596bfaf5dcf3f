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
//!
//! The fix parameterisation (docs/filter.md, "Fix parameterisation") decides it too, and which
//! one is unbiased depends on how the fix's range error is distributed: a range that is
//! Gaussian itself is fused without bias as Cartesian `X_r`, while bearing + inverse range
//! pulls it short by `σ_ρ²/ρ` (long fixes weigh less); a range from a Gaussian parallax
//! (inverse range Gaussian, the range skewed long by `σ_ρ²/ρ`) is fused without bias as
//! bearing + inverse range and is biased long as Cartesian.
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
use nav_filter::{FilterConfig, FixRange, NavFilter, PoseFix, UpdateOutcome};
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
fn stereo_covariance(p: &Vector3<f64>, range_fraction: f64) -> Matrix6<f64> {
    let rho = p.norm();
    let u = p / rho;
    let sr = range_fraction * rho * rho / RANGE_M;
    let st = BEARING_SIGMA_RAD * rho;
    let pos = Matrix3::identity() * (st * st) + u * u.transpose() * (sr * sr - st * st);
    let mut c = Matrix6::from_diagonal(&Vector6::repeat(0.5f64.to_radians().powi(2)));
    c.fixed_view_mut::<3, 3>(0, 0).copy_from(&pos);
    c
}

/// One campaign's set-up.
#[derive(Clone, Copy)]
struct Case {
    /// Where the covariance of each fix is evaluated: the prediction, or the fix itself.
    at_prior: bool,
    /// How the filter takes the fix position.
    model: FixRange,
    /// The fix's range error: Gaussian in inverse range (a parallax) instead of in range.
    parallax: bool,
    /// Range sigma over range at `RANGE_M`.
    range_fraction: f64,
}

const CARTESIAN_AT_PRIOR: Case = Case {
    at_prior: true,
    model: FixRange::Cartesian,
    parallax: false,
    range_fraction: RANGE_FRACTION,
};

/// Range sigma over range for the parameterisation cases: the case study's last band (9 %),
/// so that the `σ_ρ²/ρ` they test stands out of the spread of 200 runs.
const WIDE_FRACTION: f64 = 0.1;

/// A parallax-like fix: the range error of `e` (along the true line of sight) taken as an
/// error of inverse range, `1/ρ_m = 1/ρ − e_ρ/ρ²`, so that `1/ρ_m` is Gaussian.
fn parallax_fix(truth: &Vector3<f64>, e: &Vector3<f64>) -> Vector3<f64> {
    let rho = truth.norm();
    let u = truth / rho;
    let along = u.dot(e);
    let across = e - u * along;
    let rho_m = 1.0 / (1.0 / rho - along / (rho * rho));
    (truth + across).normalize() * rho_m
}

/// Mean range error over the second half of one run, and the final position NEES.
fn run(seed: u64, case: Case) -> (f64, f64) {
    let mut late_range_error = 0.0;
    let cfg = FilterConfig {
        mean_motion_rad_s: 0.0,
        fix_range: case.model,
        ..FilterConfig::default()
    };
    let truth = Vector3::new(0.0, 0.0, RANGE_M);
    let l = stereo_covariance(&truth, case.range_fraction)
        .cholesky()
        .unwrap()
        .l();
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
        let e_pos: Vector3<f64> = e.fixed_rows::<3>(0).into_owned();
        let z = if case.parallax {
            parallax_fix(&truth, &e_pos)
        } else {
            truth + e_pos
        };
        let dth: Vector3<f64> = e.fixed_rows::<3>(3).into_owned();
        let prior = f.output();
        let at = if case.at_prior && k > 0 {
            prior.position_m
        } else {
            z
        };
        let fix = PoseFix {
            time_us: t,
            position_m: z,
            attitude: Quaternion::from_rotation_vector(&dth),
            covariance: stereo_covariance(&at, case.range_fraction),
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
        if k >= FIXES / 2 {
            late_range_error += f.output().position_m.norm() - RANGE_M;
        }
    }
    let out = f.output();
    let e = out.position_m - truth;
    let p = f
        .covariance()
        .unwrap()
        .fixed_view::<3, 3>(0, 0)
        .into_owned();
    let nees = (e.transpose() * p.try_inverse().unwrap() * e)[(0, 0)];
    (late_range_error / (FIXES - FIXES / 2) as f64, nees)
}

/// Mean and standard error over the runs of each run's mean range error over its second
/// half (converged: the time mean has a smaller spread than one sample), and the summed
/// final NEES.
fn campaign(case: Case) -> (f64, f64, f64) {
    let (mut s, mut s2, mut nees) = (0.0, 0.0, 0.0);
    for seed in 0..RUNS as u64 {
        let (e, n) = run(1000 + seed, case);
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

/// Asserts a range bias within 3 standard errors of zero and the summed NEES inside its
/// two-sided 99 % bounds.
fn assert_unbiased_and_consistent(case: Case) {
    let (bias, se, nees) = campaign(case);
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
fn covariance_at_the_prior_is_unbiased_and_consistent() {
    assert_unbiased_and_consistent(CARTESIAN_AT_PRIOR);
}

#[test]
fn covariance_at_the_fix_is_biased_short_as_predicted() {
    let (bias, se, _) = campaign(Case {
        at_prior: false,
        ..CARTESIAN_AT_PRIOR
    });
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

/// The bias a parameterisation that does not match the fix's error adds: `±σ_ρ²/ρ`.
fn mismatch_bias() -> f64 {
    let sr = WIDE_FRACTION * RANGE_M;
    sr * sr / RANGE_M
}

/// Asserts a bias of the sign of `sign · σ_ρ²/ρ` beyond 3 standard errors and a size between
/// `low` and 1.5 times that first-order value.
fn assert_mismatch(case: Case, sign: f64, low: f64) {
    let (bias, se, _) = campaign(case);
    let predicted = sign * mismatch_bias();
    assert!(
        bias * sign > 3.0 * se,
        "bias {bias} m, standard error {se} m"
    );
    let ratio = bias / predicted;
    assert!(
        (low..=1.5).contains(&ratio),
        "bias {bias} m, predicted {predicted} m"
    );
}

#[test]
fn inverse_range_is_unbiased_on_parallax_fixes_and_cartesian_is_long() {
    let parallax = Case {
        model: FixRange::InverseRange,
        parallax: true,
        range_fraction: WIDE_FRACTION,
        ..CARTESIAN_AT_PRIOR
    };
    assert_unbiased_and_consistent(parallax);
    assert_mismatch(
        Case {
            model: FixRange::Cartesian,
            ..parallax
        },
        1.0,
        0.67,
    );
}

#[test]
fn inverse_range_pulls_gaussian_range_fixes_short() {
    // Measured at about half the first-order pull (the long fixes' innovations saturate at
    // ρ̂ while the short ones grow without bound and meet the gate first).
    assert_mismatch(
        Case {
            model: FixRange::InverseRange,
            range_fraction: WIDE_FRACTION,
            ..CARTESIAN_AT_PRIOR
        },
        -1.0,
        0.33,
    );
}

//! The filter in single precision (the Cortex-M4F's FPU, issue 16) against the same filter in
//! double precision, fed the same fixes.
//!
//! A case-study-like run: the target recedes at constant velocity from 0.5 m to 6.5 m in
//! 400 s (20,000 steps of 20 ms, 2,000 fixes at 5 Hz) while turning at 0.6 deg/s, its fixes
//! drawn from the sensor-like covariance of `common::fix_covariance` (the f32 filter takes
//! them narrowed). Checked at every step of the f32 run: the covariance is exactly symmetric
//! and positive definite (its Cholesky factor exists); and against the f64 run: position,
//! velocity, attitude and rate within 2 % of the f64 filter's own sigma, the sigmas within
//! 1 %. Over independent runs the f32 filter's final position NEES equals the f64 filter's
//! within 2 % and is below the upper 99.5 % chi-square bound (not optimistic; the truth has
//! no process noise, so both sit below the mean, by design of the tuning).
// Test code: a failed unwrap or index is how a test reports (the flight lint policy is for
// library code).
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

mod common;

use common::{narrow_fix, noisy_fix};
use nalgebra::Vector3;
use nav_filter::chi2::chi_square_quantile;
use nav_filter::{FilterConfig, NavFilter, UpdateOutcome};
use nav_types::{Quaternion, Real};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const STEPS: u64 = 20_000;
const FIX_EVERY: u64 = 10;
/// Largest difference f32 − f64 allowed, in units of the f64 filter's sigma.
const STATE_TOLERANCE_SIGMA: f64 = 0.02;
/// Largest relative difference of a sigma.
const SIGMA_TOLERANCE: f64 = 0.01;

fn config() -> FilterConfig {
    FilterConfig {
        mean_motion_rad_s: 0.0,
        ..FilterConfig::default()
    }
}

fn accepted(out: UpdateOutcome) -> bool {
    matches!(
        out,
        UpdateOutcome::Initialised | UpdateOutcome::Accepted { .. }
    )
}

/// Position NEES of an error against a 3x3 covariance.
fn nees3(e: &Vector3<f64>, p: &nalgebra::Matrix3<f64>) -> f64 {
    (e.transpose() * p.try_inverse().unwrap() * e)[(0, 0)]
}

/// The largest f32 − f64 state difference over the f64 sigma, the largest relative sigma
/// difference, and the final position NEES of the f32 and of the f64 filter.
fn run(seed: u64) -> (f64, f64, [f64; 2]) {
    let cfg = config();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f64f = NavFilter::<f64>::new(cfg, 0).unwrap();
    let mut f32f = NavFilter::<f32>::new(cfg, 0).unwrap();
    let v = Vector3::new(0.002, -0.001, 0.015);
    let w = Vector3::new(0.0, 0.01, 0.005);
    let (mut worst_state, mut worst_sigma, mut nees) = (0.0f64, 0.0f64, [0.0; 2]);
    for k in 0..STEPS {
        if k > 0 {
            f64f.propagate(None);
            f32f.propagate(None);
        }
        let t = k as f64 * cfg.step_s();
        let r = Vector3::new(0.01, 0.0, 0.5) + v * t;
        let q = Quaternion::from_rotation_vector(&(-w * t));
        if k % FIX_EVERY == 0 {
            let fix = noisy_fix(&mut rng, f64f.time_us(), &r, &q);
            let (a, b) = (f64f.update(&fix), f32f.update(&narrow_fix(&fix)));
            assert_eq!(accepted(a), accepted(b), "step {k}: {a:?} against {b:?}");
        }
        let p32 = f32f.covariance().unwrap();
        assert_eq!(*p32, p32.transpose(), "step {k}: f32 covariance asymmetric");
        assert!(p32.cholesky().is_some(), "step {k}: f32 covariance not PD");
        let (o64, o32) = (f64f.output(), f32f.output());
        let d = o64.covariance_diagonal;
        let wide = |x: &Vector3<f32>| x.map(f32::widen);
        let dq = Quaternion::new(o32.attitude.q0.widen(), o32.attitude.qv.map(f32::widen))
            .compose(&o64.attitude.conjugate())
            .rotation_vector();
        let diffs = [
            wide(&o32.position_m) - o64.position_m,
            wide(&o32.velocity_m_s) - o64.velocity_m_s,
            dq,
            wide(&o32.rate_rad_s) - o64.rate_rad_s,
        ];
        for (block, diff) in diffs.iter().enumerate() {
            for i in 0..3 {
                let sigma = d[3 * block + i].sqrt();
                worst_state = worst_state.max(diff[i].abs() / sigma);
                let s32 = o32.covariance_diagonal[3 * block + i].widen().sqrt();
                worst_sigma = worst_sigma.max((s32 / sigma - 1.0).abs());
            }
        }
        if k == STEPS - 1 {
            let e = wide(&o32.position_m) - r;
            let p = p32.fixed_view::<3, 3>(0, 0).map(f32::widen);
            let p64 = f64f
                .covariance()
                .unwrap()
                .fixed_view::<3, 3>(0, 0)
                .into_owned();
            nees = [nees3(&e, &p), nees3(&(o64.position_m - r), &p64)];
        }
    }
    (worst_state, worst_sigma, nees)
}

#[test]
fn single_precision_tracks_double_precision_and_stays_positive_definite() {
    let runs = 20;
    let (mut worst_state, mut worst_sigma, mut nees, mut nees64) = (0.0f64, 0.0f64, 0.0, 0.0);
    for seed in 0..runs {
        let (s, g, [n32, n64]) = run(500 + seed);
        worst_state = worst_state.max(s);
        worst_sigma = worst_sigma.max(g);
        nees += n32;
        nees64 += n64;
    }
    std::println!(
        "f32 - f64: state {worst_state:.2e} sigma, sigmas {worst_sigma:.2e}, \
         NEES sum f32 {nees:.2} f64 {nees64:.2}"
    );
    assert!(
        worst_state <= STATE_TOLERANCE_SIGMA,
        "state differs by {worst_state} sigma"
    );
    assert!(
        worst_sigma <= SIGMA_TOLERANCE,
        "sigma differs by {worst_sigma}"
    );
    assert!(
        (nees / nees64 - 1.0).abs() <= 0.02,
        "NEES sum f32 {nees}, f64 {nees64}"
    );
    let hi = chi_square_quantile(0.995, 3 * runs as u32).unwrap();
    assert!(nees <= hi, "NEES sum {nees} above {hi}: optimistic");
}

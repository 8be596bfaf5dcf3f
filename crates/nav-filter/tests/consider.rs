//! The shared bearing error (docs/filter.md, "Shared bearing error") and the torque-free
//! angular process noise (docs/filter.md, "Angular process noise of a turning target").
//!
//! Shared bearing error: every fix of a run carries the same small rotation `β` of the
//! target's direction, `β ~ N(0, σ_b² I)` drawn once per run, on top of its white noise.
//! The filter, which takes the fixes as independent, averages the white part away; the
//! common part passes through whole, so its own covariance becomes optimistic while the
//! reported covariance (its own plus the consider term) stays honest. Both are measured
//! over independent runs: the summed final position NEES against the two-sided 99 %
//! chi-square bounds of `3 × RUNS` degrees of freedom.
// Test code: a failed unwrap or index is how a test reports (the flight lint policy is for library code).
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

mod common;

use common::{assert_fused_or_gated, gauss};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use nav_filter::chi2::chi_square_quantile;
use nav_filter::propagation::torque_free_angular_psd;
use nav_filter::{FilterConfig, NavFilter, PoseFix, UpdateOutcome};
use nav_types::Quaternion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Target position, m (off the chaser axis, so the cross-range directions are not axes).
const TARGET_M: [f64; 3] = [0.3, -0.2, 3.0];
/// White fix noise: cross-range and range sigma, m; attitude sigma, rad.
const CROSS_SIGMA_M: f64 = 1e-3;
const RANGE_SIGMA_M: f64 = 1e-2;
const ATT_SIGMA_RAD: f64 = 5e-3;
/// The shared bearing error of the runs, rad (the default consider sigma).
const BEARING_SIGMA_RAD: f64 = nav_filter::config::DEFAULT_BEARING_BIAS_SIGMA_RAD;
const RUNS: usize = 200;
/// Fixes per run, 5 Hz (60 s: the filter averages the white noise well below the bias).
const FIXES: u64 = 300;

fn fix_covariance(truth: &Vector3<f64>) -> Matrix6<f64> {
    let u = truth.normalize();
    let pos = Matrix3::identity() * CROSS_SIGMA_M.powi(2)
        + u * u.transpose() * (RANGE_SIGMA_M.powi(2) - CROSS_SIGMA_M.powi(2));
    let mut c = Matrix6::from_diagonal(&Vector6::repeat(ATT_SIGMA_RAD.powi(2)));
    c.fixed_view_mut::<3, 3>(0, 0).copy_from(&pos);
    c
}

/// One run: `(NEES with the filter's own covariance, NEES with the reported one)` of the
/// final position.
fn run(seed: u64) -> (f64, f64) {
    let cfg = FilterConfig {
        mean_motion_rad_s: 0.0,
        accel_psd_m2_s3: 1e-9,
        // target_radius_m = 0: the bearing error is taken as common at every range.
        ..FilterConfig::default()
    };
    let truth = Vector3::from(TARGET_M);
    let r = fix_covariance(&truth);
    let l = r.cholesky().unwrap().l();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let beta = Vector3::from_fn(|_, _| gauss(&mut rng)) * BEARING_SIGMA_RAD;
    let biased = truth + beta.cross(&truth);
    let mut f = NavFilter::new(cfg, 0).unwrap();
    for k in 0..FIXES {
        if k > 0 {
            for _ in 0..10 {
                f.propagate(None);
            }
        }
        let e = l * Vector6::from_fn(|_, _| gauss(&mut rng));
        let fix = PoseFix {
            time_us: f.time_us(),
            position_m: biased + e.fixed_rows::<3>(0),
            attitude: Quaternion::from_rotation_vector(&e.fixed_rows::<3>(3).into_owned()),
            covariance: r,
        };
        let out = f.update(&fix);
        assert_fused_or_gated(&out);
    }
    let e = f.output().position_m - truth;
    let nees = |p: &Matrix3<f64>| (e.transpose() * p.try_inverse().unwrap() * e)[(0, 0)];
    let own: Matrix3<f64> = f
        .covariance()
        .unwrap()
        .fixed_view::<3, 3>(0, 0)
        .into_owned();
    let reported: Matrix3<f64> = f
        .reported_covariance()
        .unwrap()
        .fixed_view::<3, 3>(0, 0)
        .into_owned();
    // The output's diagonal is the reported covariance's.
    let d = f.output().covariance_diagonal;
    for i in 0..3 {
        assert_eq!(d[i], reported[(i, i)]);
    }
    (nees(&own), nees(&reported))
}

#[test]
fn a_bearing_error_shared_by_every_fix_is_in_the_reported_covariance() {
    let (mut own, mut reported) = (0.0, 0.0);
    for seed in 0..RUNS as u64 {
        let (a, b) = run(7000 + seed);
        own += a;
        reported += b;
    }
    let dof = 3 * RUNS as u32;
    let lo = chi_square_quantile(0.005, dof).unwrap();
    let hi = chi_square_quantile(0.995, dof).unwrap();
    println!(
        "summed NEES over {RUNS} runs: own {own:.0}, reported {reported:.0}, 99 % {lo:.0}-{hi:.0}"
    );
    assert!(
        (lo..=hi).contains(&reported),
        "{reported} outside {lo}-{hi}"
    );
    // Without the consider term the same filter is optimistic: the test can fail.
    assert!(own > hi, "{own}");
}

#[test]
fn the_shared_bearing_term_is_across_the_line_of_sight_and_fades_near_a_wide_target() {
    let truth = Vector3::from(TARGET_M);
    let consider = |radius_m: f64| {
        let cfg = FilterConfig {
            target_radius_m: radius_m,
            ..FilterConfig::default()
        };
        let mut f = NavFilter::new(cfg, 0).unwrap();
        let fix = PoseFix {
            time_us: 0,
            position_m: truth,
            attitude: Quaternion::identity(),
            covariance: fix_covariance(&truth),
        };
        assert_eq!(f.update(&fix), UpdateOutcome::Initialised);
        let b = f.reported_covariance().unwrap() - f.covariance().unwrap();
        b.fixed_view::<3, 3>(0, 0).into_owned()
    };
    let b: Matrix3<f64> = consider(0.0);
    let rho2 = truth.norm_squared();
    // B = σ² (ρ² I − d dᵀ): nothing along the line of sight, σ²ρ² across it.
    assert!((b * truth).norm() < 1e-15, "{}", b * truth);
    assert!((b.trace() - 2.0 * BEARING_SIGMA_RAD.powi(2) * rho2).abs() < 1e-15);
    // A target subtending more than α_c (radius 1 m at 3 m: 18 deg against the default 6):
    // f = ρ⁴/(ρ⁴ + (radius/α_c)⁴), and the attitude and velocity blocks carry nothing.
    let alpha_c = nav_filter::config::DEFAULT_BEARING_BIAS_COMMON_BELOW_RAD;
    let onset4 = (1.0 / alpha_c).powi(4);
    let share = rho2 * rho2 / (rho2 * rho2 + onset4);
    let wide = consider(1.0);
    assert!(
        (wide - b * share).norm() < 1e-15 * b.norm().max(1.0),
        "{wide} {share}"
    );
    assert!(share < 0.02);
}

/// Euler's equations of a torque-free rigid body, `I ω̇ = −ω × (I ω)`: for principal moments
/// that satisfy the triangle inequality, `|ω̇ᵢ| ≤ |ωⱼ ωₖ| ≤ |ω|²/2` on every axis; the
/// torque-free process noise takes `a_M = |ω|²`, twice that (docs/filter.md).
#[test]
fn euler_acceleration_is_bounded_by_the_squared_rate() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        // Principal moments of a rigid body: I3 <= I1 + I2 etc., drawn from random masses.
        let a = Vector3::from_fn(|_, _| gauss(&mut rng).abs() + 1e-3);
        let inertia = Vector3::new(a.y + a.z, a.x + a.z, a.x + a.y);
        let w = Vector3::from_fn(|_, _| gauss(&mut rng));
        let iw = inertia.component_mul(&w);
        let wdot = (-w.cross(&iw)).component_div(&inertia);
        worst = worst.max(wdot.amax() / w.norm_squared());
    }
    assert!(worst <= 0.5, "{worst}");
    // The bound is approached (a thin disc turning about a diameter and its axis).
    assert!(worst > 0.3, "{worst}");
}

#[test]
fn torque_free_noise_is_the_floor_at_rest_and_grows_as_the_fourth_power_of_rate() {
    let cfg = FilterConfig::default();
    assert_eq!(
        cfg.angular_accel_psd_at(&Vector3::zeros()),
        cfg.angular_accel_psd_rad2_s3
    );
    let w = Vector3::new(0.01, -0.02, 0.03);
    let q = cfg.angular_accel_psd_at(&w);
    let expect = cfg.angular_accel_psd_rad2_s3
        + cfg.torque_free_noise_scale * w.norm_squared().powi(2) * cfg.step_s();
    assert!((q - expect).abs() <= 1e-20, "{q} {expect}");
    assert_eq!(
        torque_free_angular_psd(1e-9f32, 0.0, &w.map(|x| x as f32), 0.1),
        1e-9
    );
}

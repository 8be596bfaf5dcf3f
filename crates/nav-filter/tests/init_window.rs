//! The initialisation window (docs/filter.md, "Initialisation window"): the filter starts
//! from the mean of `init_window_fixes` fixes that agree within the widest one's covariance,
//! with that covariance, instead of from the first fix with its own.
//!
//! The far-field fix model is the one that made docking's far start optimistic: a range error
//! Gaussian with sigma `0.4 ρ` about the true range (docking's 6 m start, 20 baselines, shows
//! fix ranges of 1.9-16.9 m), and a covariance evaluated at the fix's own range, whose range
//! sigma grows as `ρ²` (eqs 6.5-6.9 in the far field): a fix that falls short claims a small
//! covariance. The initial covariance must cover the truth at the chi-square level: the
//! initial position NEES above `χ²₃(0.99)` no more often than 1 % (within its binomial
//! spread).
// Test code: a failed unwrap or index is how a test reports (the flight lint policy is for library code).
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

mod common;

use common::{gauss, gauss3, narrow_fix};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use nav_filter::chi2::chi_square_quantile;
use nav_filter::{FilterConfig, NavFilter, PoseFix, UpdateOutcome};
use nav_types::Quaternion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// True range, m, on the chaser z axis (docking's start).
const RANGE_M: f64 = 6.0;
/// Range sigma over range at the true range.
const RANGE_FRACTION: f64 = 0.4;
/// Cross-range sigma over range (a bearing sigma), rad.
const BEARING_SIGMA_RAD: f64 = 0.01;
/// Attitude sigma per axis, rad.
const ATTITUDE_SIGMA_RAD: f64 = 0.2;
/// Fix period, µs (10 Hz navigation).
const PERIOD_US: u64 = 100_000;
/// Independent starts.
const RUNS: usize = 2000;

fn truth() -> Vector3<f64> {
    Vector3::new(0.05, 0.02, RANGE_M)
}

/// The covariance a fix claims at its own position `p`: range sigma `∝ ρ²` (equal to
/// `RANGE_FRACTION ρ` at the true range), cross-range `∝ ρ`.
fn own_covariance(p: &Vector3<f64>) -> Matrix6<f64> {
    let rho = p.norm();
    let u = p / rho;
    let sr = RANGE_FRACTION * rho * rho / RANGE_M;
    let st = BEARING_SIGMA_RAD * rho;
    let pos = Matrix3::identity() * (st * st) + u * u.transpose() * (sr * sr - st * st);
    let mut c = Matrix6::from_diagonal(&Vector6::repeat(ATTITUDE_SIGMA_RAD.powi(2)));
    c.fixed_view_mut::<3, 3>(0, 0).copy_from(&pos);
    c
}

/// A far fix: the range error Gaussian with sigma `RANGE_FRACTION ρ` (kept above 1 m), the
/// bearing and attitude errors Gaussian, the covariance evaluated at the fix.
fn far_fix(rng: &mut ChaCha8Rng, time_us: u64) -> PoseFix {
    let r = truth();
    let rho = r.norm();
    let u = r / rho;
    let range = (rho + RANGE_FRACTION * rho * gauss(rng)).max(1.0);
    let cross = gauss3(rng, BEARING_SIGMA_RAD * range);
    let cross = cross - u * u.dot(&cross);
    let position_m = u * range + cross;
    let attitude = Quaternion::from_rotation_vector(&gauss3(rng, ATTITUDE_SIGMA_RAD));
    PoseFix {
        time_us,
        position_m,
        attitude,
        covariance: own_covariance(&position_m),
    }
}

/// A near fix drawn from its own (correct) covariance about the truth at 0.5 m.
fn near_fix(rng: &mut ChaCha8Rng, time_us: u64, cov: &Matrix6<f64>) -> PoseFix {
    let l = cov.cholesky().unwrap().l();
    let z = Vector6::from_fn(|_, _| gauss(rng));
    let e = l * z;
    PoseFix {
        time_us,
        position_m: Vector3::new(0.0, 0.0, 0.5) + e.fixed_rows::<3>(0),
        attitude: Quaternion::from_rotation_vector(&e.fixed_rows::<3>(3).into_owned()),
        covariance: *cov,
    }
}

fn filter(window: u8) -> NavFilter {
    let cfg = FilterConfig {
        init_window_fixes: window,
        ..FilterConfig::default()
    };
    NavFilter::new(cfg, 0).unwrap()
}

/// Offers fixes until the filter initialises (at most `limit`); returns the fixes offered.
fn start(
    f: &mut NavFilter,
    rng: &mut ChaCha8Rng,
    limit: u64,
    mut draw: impl FnMut(&mut ChaCha8Rng, u64) -> PoseFix,
) -> Option<u64> {
    for k in 1..=limit {
        while f.time_us() < k * PERIOD_US {
            f.propagate(None);
        }
        if f.update(&draw(rng, k * PERIOD_US)) == UpdateOutcome::Initialised {
            return Some(k);
        }
    }
    None
}

/// The initial position NEES against the truth (the filter has not moved since).
fn position_nees(f: &NavFilter) -> f64 {
    let p = f
        .covariance()
        .unwrap()
        .fixed_view::<3, 3>(0, 0)
        .into_owned();
    let e = f.output().position_m - truth();
    e.dot(&(p.cholesky().unwrap().solve(&e)))
}

/// Share of `RUNS` far starts whose initial position NEES exceeds `χ²₃(0.99)`.
fn far_start_failure_share(window: u8) -> f64 {
    let bound = chi_square_quantile(0.99, 3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut failures = 0usize;
    for _ in 0..RUNS {
        let mut f = filter(window);
        start(&mut f, &mut rng, 200, far_fix).expect("a far start initialises");
        if position_nees(&f) > bound {
            failures += 1;
        }
    }
    failures as f64 / RUNS as f64
}

/// At most `p` of `RUNS` plus 3 binomial standard deviations.
fn binomial_ceiling(p: f64) -> f64 {
    p + 3.0 * (p * (1.0 - p) / RUNS as f64).sqrt()
}

#[test]
fn scattered_far_fixes_do_not_initialise_optimistically() {
    let first_fix = far_start_failure_share(1);
    let window = far_start_failure_share(3);
    println!("initial NEES beyond chi2_3(0.99): first fix {first_fix:.4}, window of 3 {window:.4}");
    // From the first fix, a short one claims a covariance far too small: the truth is outside
    // its 99 % ellipsoid about one start in eight.
    assert!(first_fix > 0.08, "first fix {first_fix}");
    // From the window, no more often than the 1 % a consistent start allows.
    assert!(window <= binomial_ceiling(0.01), "window {window}");
}

#[test]
fn consistent_near_fixes_initialise_on_the_window_s_last_fix() {
    let cov = Matrix6::from_diagonal(&Vector6::new(1e-6, 1e-6, 4e-6, 3e-5, 3e-5, 3e-5));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut late = 0usize;
    for _ in 0..RUNS {
        let mut f = filter(3);
        let k = start(&mut f, &mut rng, 30, |r, t| near_fix(r, t, &cov)).unwrap();
        if k > 3 {
            late += 1;
            assert_eq!(f.output().counters.init_windows_refused, 1);
        }
    }
    // A window of agreeing fixes is refused with the test's false-alarm probability, 1 - the
    // gate probability (0.1 %).
    let share = late as f64 / RUNS as f64;
    assert!(share <= binomial_ceiling(0.001), "late {share}");
}

#[test]
fn the_window_reports_each_fix_and_starts_at_the_mean_with_the_widest_covariance() {
    let mut f = filter(3);
    let ranges = [5.0, 6.0, 8.0];
    let mut outcomes = Vec::new();
    for (k, range) in ranges.iter().enumerate() {
        let t = (k as u64 + 1) * PERIOD_US;
        while f.time_us() < t {
            f.propagate(None);
        }
        let p = Vector3::new(0.0, 0.0, *range);
        outcomes.push(f.update(&PoseFix {
            time_us: t,
            position_m: p,
            attitude: Quaternion::identity(),
            covariance: own_covariance(&p),
        }));
    }
    assert_eq!(
        outcomes,
        [
            UpdateOutcome::Collected { held: 1 },
            UpdateOutcome::Collected { held: 2 },
            UpdateOutcome::Initialised
        ]
    );
    let out = f.output();
    assert!((out.position_m.z - 19.0 / 3.0).abs() < 1e-12);
    let p = f.covariance().unwrap();
    let widest = own_covariance(&Vector3::new(0.0, 0.0, 8.0));
    assert!((p.fixed_view::<3, 3>(0, 0) - widest.fixed_view::<3, 3>(0, 0)).amax() < 1e-15);
    assert_eq!(out.counters.initialisations, 1);
}

#[test]
fn a_disagreeing_fix_restarts_the_window_and_reset_empties_it() {
    let cov = Matrix6::from_diagonal(&Vector6::repeat(1e-6));
    let fix = |t: u64, z: f64| PoseFix {
        time_us: t,
        position_m: Vector3::new(0.0, 0.0, z),
        attitude: Quaternion::identity(),
        covariance: cov,
    };
    let mut f = filter(3);
    let offer = |f: &mut NavFilter, k: u64, z: f64| {
        while f.time_us() < k * PERIOD_US {
            f.propagate(None);
        }
        f.update(&fix(k * PERIOD_US, z))
    };
    offer(&mut f, 1, 0.5);
    offer(&mut f, 2, 0.5);
    // 5 cm off at a 1 mm sigma (a cold fix with near-field error): refused, the window
    // starts again from it.
    assert_eq!(offer(&mut f, 3, 0.55), UpdateOutcome::Collected { held: 1 });
    assert_eq!(f.output().counters.init_windows_refused, 1);
    assert_eq!(offer(&mut f, 4, 0.55), UpdateOutcome::Collected { held: 2 });
    // Out of order within the window: rejected.
    assert!(matches!(
        f.update(&fix(4 * PERIOD_US, 0.55)),
        UpdateOutcome::Rejected(_)
    ));
    f.reset();
    assert_eq!(offer(&mut f, 5, 0.55), UpdateOutcome::Collected { held: 1 });
    assert_eq!(offer(&mut f, 6, 0.55), UpdateOutcome::Collected { held: 2 });
    assert_eq!(offer(&mut f, 7, 0.55), UpdateOutcome::Initialised);
    assert!((f.output().position_m.z - 0.55).abs() < 1e-12);
}

#[test]
fn a_window_runs_in_single_precision_as_in_double() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let cfg = FilterConfig {
        init_window_fixes: 3,
        ..FilterConfig::default()
    };
    let mut f64_filter = NavFilter::<f64>::new(cfg, 0).unwrap();
    let mut f32_filter = NavFilter::<f32>::new(cfg, 0).unwrap();
    let mut outcomes = (Vec::new(), Vec::new());
    for k in 1..=3u64 {
        let fix = far_fix(&mut rng, k * PERIOD_US);
        while f64_filter.time_us() < k * PERIOD_US {
            f64_filter.propagate(None);
            f32_filter.propagate(None);
        }
        outcomes.0.push(f64_filter.update(&fix));
        outcomes.1.push(f32_filter.update(&narrow_fix(&fix)));
    }
    assert_eq!(outcomes.0, outcomes.1);
    let (a, b) = (f64_filter.output(), f32_filter.output());
    for i in 0..3 {
        let s = a.covariance_diagonal[i].sqrt();
        assert!((f64::from(b.position_m[i]) - a.position_m[i]).abs() < 1e-4 * s);
        assert!(
            (f64::from(b.covariance_diagonal[i]) / a.covariance_diagonal[i] - 1.0).abs() < 1e-5
        );
    }
}

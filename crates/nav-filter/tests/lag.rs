//! The angular process noise a target with a steady angular acceleration needs (issue 17,
//! docs/filter.md "Angular process noise for a tumbling target").
//!
//! The filter models the target rate as constant plus white angular acceleration of density
//! `q` per axis; a torque-free tumble (Euler's equations) has instead a deterministic angular
//! acceleration `a` that turns at the nutation rate, far slower than the filter's bandwidth.
//! Per axis the filter is then the steady-state Kalman-Bucy tracker of a double integrator
//! with fix noise density `r = σ² T` (σ the fix attitude sigma, `T` the fix interval):
//! natural frequency `ω_n = (q/r)^¼`, damping `1/√2`, angle variance `P = √2 q^¼ r^¾`.
//! Its error is a lag `a/ω_n² = a √(r/q)` plus the fix noise it passes, `(1 + 4ζ²)/(4ζ) ω_n r
//! = ¾ P`; so the error's mean square over `P` is `¾ + a² r^¼ / (√2 q^{5/4})`, which is 1 (a
//! consistent covariance) at `q_c = (2√2 a² r^¼)^{4/5}`.
//!
//! Truth here: the target at 1 m, turning about its x axis from rest at a constant angular
//! acceleration of 1.3e-4 rad/s² (the `tumbling` scenario's RMS per axis), isotropic 0.3 deg
//! attitude fixes at 5 Hz (and the same density at 50 Hz, the continuous limit). Checked over
//! 20 runs, 30-60 s: the x-axis lag against `a √(r/q)` (within 5 % at 50 Hz; 5 Hz sampling
//! adds 5-13 %), the x-axis mean square error over the filter's variance against the law
//! above (1 at `q_c`, 6.5 at the app's 1e-8), and the y and z axes (no acceleration) at the
//! ¾ the fix noise alone leaves.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the flight lint
// policy is for library code).
#![allow(
    clippy::cast_possible_truncation,
    clippy::indexing_slicing,
    clippy::unwrap_used
)]

mod common;

use common::gauss;
use nalgebra::{Matrix6, Vector3, Vector6};
use nav_filter::{FilterConfig, NavFilter, PoseFix, Rejection, UpdateOutcome};
use nav_types::Quaternion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const RUNS: u64 = 20;
const DURATION_S: f64 = 60.0;
const FROM_S: f64 = 30.0;
const ACCEL_RAD_S2: f64 = 1.3e-4;

/// The fixes: every `every` 50 Hz steps, attitude sigma `sigma_deg` per axis.
#[derive(Clone, Copy)]
struct Fixes {
    every: u64,
    sigma_deg: f64,
}

/// 0.3 deg at 5 Hz.
const FIVE_HZ: Fixes = Fixes {
    every: 10,
    sigma_deg: 0.3,
};

/// The same noise density at 50 Hz (sigma sqrt(10) times larger): the continuous-time
/// limit the law is derived in.
const FIFTY_HZ: Fixes = Fixes {
    every: 1,
    sigma_deg: 0.948_683,
};
const POSITION_SIGMA_M: f64 = 1e-3;

/// Fix attitude noise density per axis, rad² s: `σ² T`.
fn fix_density(fixes: Fixes) -> f64 {
    fixes.sigma_deg.to_radians().powi(2) * FilterConfig::default().step_s() * fixes.every as f64
}

/// The density whose steady-state covariance covers the lag of `accel` (module docs).
fn consistent_psd(accel_rad_s2: f64, r: f64) -> f64 {
    (2.0 * std::f64::consts::SQRT_2 * accel_rad_s2 * accel_rad_s2 * r.powf(0.25)).powf(0.8)
}

fn fix(
    rng: &mut ChaCha8Rng,
    fixes: Fixes,
    time_us: u64,
    r: &Vector3<f64>,
    q: &Quaternion,
) -> PoseFix {
    let (sp, sa) = (POSITION_SIGMA_M, fixes.sigma_deg.to_radians());
    let d = Vector6::new(sp, sp, sp, sa, sa, sa);
    let e = d.component_mul(&Vector6::from_fn(|_, _| gauss(rng)));
    let dth: Vector3<f64> = e.fixed_rows::<3>(3).into_owned();
    PoseFix {
        time_us,
        position_m: r + e.fixed_rows::<3>(0),
        attitude: Quaternion::from_rotation_vector(&dth).compose(q),
        covariance: Matrix6::from_diagonal(&d.component_mul(&d)),
    }
}

/// Over all runs and steps from `FROM_S`: mean x attitude error, and per axis the mean of
/// error² over the filter's variance.
fn run_all(fixes: Fixes, psd: f64) -> (f64, Vector3<f64>) {
    let cfg = FilterConfig {
        mean_motion_rad_s: 0.0,
        angular_accel_psd_rad2_s3: psd,
        ..FilterConfig::default()
    };
    let (h, steps) = (cfg.step_s(), (DURATION_S / cfg.step_s()).round() as u64);
    let r = Vector3::new(0.0, 0.0, 1.0);
    let (mut lag, mut ratio, mut n) = (0.0, Vector3::zeros(), 0.0);
    for seed in 0..RUNS {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut q, mut w) = (Quaternion::identity(), Vector3::<f64>::zeros());
        let mut f = NavFilter::new(cfg, 0).unwrap();
        assert_eq!(
            f.update(&fix(&mut rng, fixes, 0, &r, &q)),
            UpdateOutcome::Initialised
        );
        for k in 1..=steps {
            // Constant angular acceleration about x: the turn over the step is exact.
            let w_mid = w + Vector3::x() * (0.5 * ACCEL_RAD_S2 * h);
            q = Quaternion::from_rotation_vector(&(w_mid * h))
                .compose(&q)
                .normalized();
            w += Vector3::x() * (ACCEL_RAD_S2 * h);
            f.propagate(None);
            if k % fixes.every == 0 {
                // A gated fix (0.1 % nominal, more when the covariance is optimistic) is
                // the filter's own choice: coast through it.
                let out = f.update(&fix(&mut rng, fixes, k * cfg.step_us, &r, &q));
                assert!(
                    matches!(
                        out,
                        UpdateOutcome::Accepted { .. }
                            | UpdateOutcome::Rejected(Rejection::Gated { .. })
                    ),
                    "{out:?}"
                );
            }
            if (k as f64) * h < FROM_S {
                continue;
            }
            let e = q
                .compose(&f.output().attitude.conjugate())
                .rotation_vector();
            let p = f.covariance().unwrap();
            lag += e.x;
            ratio += Vector3::from_fn(|i, _| e[i] * e[i] / p[(6 + i, 6 + i)]);
            n += 1.0;
        }
    }
    (lag / n, ratio / n)
}

/// The lag of the x axis over `a √(r/q)`, at the app's density and at `q_c`.
fn lag_ratios(fixes: Fixes) -> [f64; 2] {
    let r = fix_density(fixes);
    [1e-8, consistent_psd(ACCEL_RAD_S2, r)].map(|psd| {
        let (lag, _) = run_all(fixes, psd);
        let expect = ACCEL_RAD_S2 * (r / psd).sqrt();
        eprintln!(
            "every {} steps, q {psd:.3e}: lag {lag:.4e} rad, a sqrt(r/q) {expect:.4e}",
            fixes.every
        );
        lag / expect
    })
}

#[test]
fn a_steady_angular_acceleration_lags_by_a_over_wn_squared() {
    // The continuous-time law, near its limit (omega_n T = 0.003-0.008).
    for ratio in lag_ratios(FIFTY_HZ) {
        assert!((ratio - 1.0).abs() < 0.05, "50 Hz: lag {ratio} of the law");
    }
    // At 5 Hz (omega_n T = 0.03-0.08) sampling lengthens the lag (measured +5 % and +13 %).
    for ratio in lag_ratios(FIVE_HZ) {
        assert!((1.0..1.2).contains(&ratio), "5 Hz: lag {ratio} of the law");
    }
}

#[test]
fn the_lag_consistent_density_makes_the_attitude_covariance_honest() {
    let r = fix_density(FIVE_HZ);
    let qc = consistent_psd(ACCEL_RAD_S2, r);
    for (psd, honest) in [(1e-8, false), (qc, true)] {
        let (_, ratio) = run_all(FIVE_HZ, psd);
        let law = 0.75
            + ACCEL_RAD_S2.powi(2) * r.powf(0.25) / (std::f64::consts::SQRT_2 * psd.powf(1.25));
        eprintln!("q {psd:.3e}: mean e^2/P per axis {ratio:.3?}, law for x {law:.3}");
        assert!(
            (ratio.x / law - 1.0).abs() < 0.2,
            "x {} against {law}",
            ratio.x
        );
        // Without acceleration only the fix noise the filter passes is left: 3/4 of P.
        for free in [ratio.y, ratio.z] {
            assert!((free / 0.75 - 1.0).abs() < 0.2, "unaccelerated axis {free}");
        }
        if honest {
            assert!(
                (ratio.x - 1.0).abs() < 0.2,
                "not honest at q_c: {}",
                ratio.x
            );
        } else {
            // The app's default: optimistic by the law's factor (6.5).
            assert!(ratio.x > 3.0, "{}", ratio.x);
        }
    }
}

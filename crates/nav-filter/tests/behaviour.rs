//! Filter behaviour: initialisation, gating, input validation, coasting, reset, MRP
//! covariance mapping.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::unwrap_used)]

mod common;

use common::{exact_fix, fix_covariance, noisy_fix};
use nalgebra::{Matrix6, Vector3};
use nav_filter::{
    FilterConfig, NavFilter, PoseFix, PropagateStatus, Quality, Rejection, UpdateOutcome,
};
use nav_types::{Mrp, Quaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn config() -> FilterConfig {
    FilterConfig {
        mean_motion_rad_s: 0.0,
        ..FilterConfig::default()
    }
}

fn q_target() -> Quaternion {
    Quaternion::from_axis_angle(&Vector3::new(0.1, 1.0, 0.3), 0.2)
}

/// A filter tracking a static target at `r` for `steps` steps with 5 Hz noisy fixes.
fn tracked(r: Vector3<f64>, steps: u64, seed: u64) -> NavFilter {
    let cfg = config();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f = NavFilter::new(cfg, 0).unwrap();
    assert_eq!(
        f.update(&noisy_fix(&mut rng, 0, &r, &q_target())),
        UpdateOutcome::Initialised
    );
    for k in 1..=steps {
        f.propagate(None);
        if k % 10 == 0 {
            let out = f.update(&noisy_fix(&mut rng, k * cfg.step_us, &r, &q_target()));
            assert!(matches!(out, UpdateOutcome::Accepted { .. }), "{out:?}");
        }
    }
    f
}

#[test]
fn initialises_from_first_fix_with_configured_uncertainty() {
    let cfg = config();
    let mut f = NavFilter::new(cfg, 1_000).unwrap();
    assert_eq!(f.output().quality, Quality::Uninitialised);
    assert_eq!(f.output().time_since_fix_us, None);
    let r = Vector3::new(0.1, -0.2, 3.0);
    assert_eq!(
        f.update(&exact_fix(1_000, &r, &q_target())),
        UpdateOutcome::Initialised
    );
    let o = f.output();
    assert_eq!(o.position_m, r);
    assert!((o.attitude.to_dcm() - q_target().to_dcm()).abs().max() < 1e-15);
    let cov = fix_covariance(r.norm());
    for i in 0..3 {
        assert_eq!(o.covariance_diagonal[i], cov[(i, i)]);
        assert_eq!(
            o.covariance_diagonal[3 + i],
            cfg.init_velocity_sigma_m_s.powi(2)
        );
        assert_eq!(o.covariance_diagonal[6 + i], cov[(3 + i, 3 + i)]);
        assert_eq!(
            o.covariance_diagonal[9 + i],
            cfg.init_rate_sigma_rad_s.powi(2)
        );
    }
    // The position/attitude cross-covariance of the fix is kept.
    assert_eq!(f.covariance().unwrap()[(0, 7)], cov[(0, 4)]);
    assert_eq!(o.quality, Quality::Converging);
    assert_eq!(o.counters.initialisations, 1);
}

#[test]
fn converges_to_good_quality() {
    let f = tracked(Vector3::new(0.0, 0.0, 1.0), 1500, 1);
    let o = f.output();
    assert_eq!(o.quality, Quality::Good);
    assert!(o.velocity_m_s.norm() < 3e-3);
    assert_eq!(o.counters.accepted, 150);
    assert_eq!(o.counters.rejected_total(), 0);
}

#[test]
fn gate_rejects_an_outlier_and_counts_it() {
    let r = Vector3::new(0.05, 0.02, 1.0);
    let mut f = tracked(r, 600, 2);
    f.propagate(None);
    let before = f.output();
    // 5 cm off at 1 m range is 50 sigma of the 1 mm sensor noise.
    let mut bad = exact_fix(
        f.time_us(),
        &(r + Vector3::new(0.05, 0.0, 0.0)),
        &q_target(),
    );
    let outcome = f.update(&bad);
    let UpdateOutcome::Rejected(Rejection::Gated { nis }) = outcome else {
        panic!("not gated: {outcome:?}");
    };
    assert!(nis > f.gate_nis());
    // The gate is the 99.9 % point of chi-square(6).
    assert!((f.gate_nis() - 22.4577).abs() < 1e-3);
    let after = f.output();
    assert_eq!(after.position_m, before.position_m);
    assert_eq!(after.covariance_diagonal, before.covariance_diagonal);
    assert_eq!(after.counters.rejected_gate, 1);
    assert_eq!(after.counters.consecutive_rejections, 1);
    assert_eq!(after.last_nis, Some(nis));
    // An attitude outlier (5 deg) is gated too.
    f.propagate(None);
    bad = exact_fix(
        f.time_us(),
        &r,
        &Quaternion::from_axis_angle(&Vector3::x(), 5f64.to_radians()).compose(&q_target()),
    );
    assert!(matches!(
        f.update(&bad),
        UpdateOutcome::Rejected(Rejection::Gated { .. })
    ));
    assert_eq!(f.output().counters.rejected_gate, 2);
    // The next good fix is accepted and clears the consecutive count.
    f.propagate(None);
    let good = exact_fix(f.time_us(), &r, &q_target());
    assert!(matches!(f.update(&good), UpdateOutcome::Accepted { .. }));
    assert_eq!(f.output().counters.consecutive_rejections, 0);
    assert_eq!(f.output().counters.rejected_total(), 2);
}

#[test]
fn invalid_fixes_are_rejected_with_a_reason_and_never_reach_the_state() {
    let r = Vector3::new(0.0, 0.1, 2.0);
    let mut f = tracked(r, 300, 3);
    f.propagate(None);
    let t = f.time_us();
    let before = f.output();
    let good = exact_fix(t, &r, &q_target());

    let mut nan_pos = good;
    nan_pos.position_m.x = f64::NAN;
    let mut inf_cov = good;
    inf_cov.covariance[(2, 2)] = f64::INFINITY;
    let mut nan_q = good;
    nan_q.attitude.q0 = f64::NAN;
    let mut long_q = good;
    long_q.attitude = Quaternion::new(2.0, Vector3::zeros());
    let mut asym = good;
    asym.covariance[(0, 1)] += 1e-7;
    let mut indefinite = good;
    indefinite.covariance[(3, 3)] = -1e-4;
    let mut future = good;
    future.time_us = t + 1;
    let mut stale = good;
    stale.time_us = t - f.config().max_fix_age_us - 1;
    let mut old = good;
    old.time_us = t - 10 * f.config().step_us; // the last accepted fix's time

    let cases = [
        (nan_pos, Rejection::NonFinite),
        (inf_cov, Rejection::NonFinite),
        (nan_q, Rejection::NonFinite),
        (long_q, Rejection::BadQuaternion),
        (asym, Rejection::BadCovariance),
        (indefinite, Rejection::BadCovariance),
        (future, Rejection::FromFuture),
        (stale, Rejection::Stale),
        (old, Rejection::OutOfOrder),
    ];
    for (fix, why) in cases {
        assert_eq!(f.update(&fix), UpdateOutcome::Rejected(why));
    }
    let after = f.output();
    assert_eq!(after.position_m, before.position_m);
    assert_eq!(after.attitude, before.attitude);
    assert_eq!(after.covariance_diagonal, before.covariance_diagonal);
    assert_eq!(after.counters.rejected_invalid, 6);
    assert_eq!(after.counters.rejected_time, 3);
    assert_eq!(after.counters.consecutive_rejections, 9);
    assert!(matches!(f.update(&good), UpdateOutcome::Accepted { .. }));
}

#[test]
fn invalid_first_fix_does_not_initialise() {
    let mut f = NavFilter::new(config(), 0).unwrap();
    let mut fix = exact_fix(0, &Vector3::new(0.0, 0.0, 1.0), &q_target());
    fix.covariance = Matrix6::zeros();
    assert_eq!(
        f.update(&fix),
        UpdateOutcome::Rejected(Rejection::BadCovariance)
    );
    assert_eq!(f.output().quality, Quality::Uninitialised);
}

#[test]
fn bad_gyro_samples_are_rejected_and_counted() {
    let r = Vector3::new(0.0, 0.0, 1.5);
    let mut f = tracked(r, 200, 4);
    let before = f.output();
    assert_eq!(
        f.propagate(Some(Vector3::new(f64::NAN, 0.0, 0.0))),
        PropagateStatus::GyroRejected
    );
    assert_eq!(
        f.propagate(Some(Vector3::new(0.0, 10.0, 0.0))),
        PropagateStatus::GyroRejected
    );
    let o = f.output();
    assert_eq!(o.counters.gyro_rejected, 2);
    assert!(o.position_m.iter().all(|x| x.is_finite()));
    // Treated as "chaser holds attitude": same as two steps without a gyro.
    let mut g = tracked(r, 200, 4);
    g.propagate(None);
    g.propagate(None);
    assert_eq!(g.output().position_m, o.position_m);
    assert_ne!(o.position_m, before.position_m.map(|x| x + 1.0));
}

#[test]
fn coasting_grows_the_covariance_and_recovers_without_reset() {
    // 10 s without fixes on a moving target, then the target is where it was predicted.
    let cfg = config();
    let mut rng = <ChaCha8Rng as SeedableRng>::seed_from_u64(5);
    let mut f = NavFilter::new(cfg, 0).unwrap();
    let v = Vector3::new(0.002, -0.001, -0.02);
    let r0 = Vector3::new(0.05, 0.0, 2.0);
    let pos = |k: u64| r0 + v * (k as f64 * cfg.step_s());
    f.update(&noisy_fix(&mut rng, 0, &pos(0), &q_target()));
    for k in 1..=1500u64 {
        f.propagate(None);
        if k % 10 == 0 {
            f.update(&noisy_fix(&mut rng, k * cfg.step_us, &pos(k), &q_target()));
        }
    }
    assert_eq!(f.output().quality, Quality::Good);
    let mut prev = f.output().covariance_diagonal;
    for k in 1501..=2000u64 {
        f.propagate(None);
        let d = f.output().covariance_diagonal;
        for i in 0..12 {
            assert!(d[i] >= prev[i], "element {i} shrank at step {k}");
        }
        // Position and attitude variances grow strictly while coasting.
        assert!(d[0] > prev[0] && d[6] > prev[6]);
        prev = d;
    }
    let o = f.output();
    assert_eq!(o.quality, Quality::Coasting);
    assert_eq!(o.time_since_fix_us, Some(500 * cfg.step_us));
    // Predicted within its 3 sigma, and the returning fix is accepted (no reset needed).
    for i in 0..3 {
        assert!((o.position_m[i] - pos(2000)[i]).abs() < 3.0 * o.covariance_diagonal[i].sqrt());
    }
    let out = f.update(&noisy_fix(
        &mut rng,
        2000 * cfg.step_us,
        &pos(2000),
        &q_target(),
    ));
    assert!(matches!(out, UpdateOutcome::Accepted { .. }), "{out:?}");
    assert_eq!(f.output().counters.initialisations, 1);
}

#[test]
fn reset_forgets_the_state_but_keeps_time_and_counters() {
    let mut f = tracked(Vector3::new(0.0, 0.0, 1.0), 100, 6);
    let accepted = f.output().counters.accepted;
    let t = f.time_us();
    f.reset();
    let o = f.output();
    assert_eq!(o.quality, Quality::Uninitialised);
    assert_eq!(o.time_us, t);
    assert_eq!(o.counters.accepted, accepted);
    assert_eq!(o.counters.resets, 1);
    f.propagate(None);
    let fix = exact_fix(f.time_us(), &Vector3::new(0.3, 0.0, 2.0), &q_target());
    assert_eq!(f.update(&fix), UpdateOutcome::Initialised);
    assert_eq!(f.output().position_m, fix.position_m);
}

#[test]
fn latency_is_compensated() {
    // A fix 100 ms old of a target moving at 5 cm/s gives no innovation on a converged filter.
    let cfg = config();
    let mut f = NavFilter::new(cfg, 0).unwrap();
    let v = Vector3::new(0.0, 0.0, -0.05);
    let pos = |t_us: u64| Vector3::new(0.0, 0.0, 3.0) + v * (t_us as f64 * 1e-6);
    f.update(&exact_fix(0, &pos(0), &q_target()));
    for k in 1..=2000u64 {
        f.propagate(None);
        if k % 10 == 0 {
            let t_fix = k * cfg.step_us - 100_000;
            f.update(&exact_fix(t_fix, &pos(t_fix), &q_target()));
        }
    }
    let o = f.output();
    assert!((o.velocity_m_s - v).norm() < 1e-5, "{:?}", o.velocity_m_s);
    assert!((o.position_m - pos(o.time_us)).norm() < 1e-5);
}

#[test]
fn mrp_covariance_maps_to_rotation_vector() {
    let sigma = Mrp(Vector3::new(0.2, -0.3, 0.1));
    let j = sigma.rotation_vector_jacobian();
    let ds = Vector3::new(1e-8, 2e-8, -1.5e-8);
    // C(σ + δσ) C(σ)ᵀ = exp(−[δθ×]) with δθ = J δσ.
    let c = Mrp(sigma.0 + ds).to_dcm() * sigma.to_dcm().transpose();
    let dtheta = Vector3::new(c[(1, 2)], c[(2, 0)], c[(0, 1)]);
    // First order: the residual is O(|δσ|²) plus rounding, against |δθ| ~ 1e-7.
    assert!(
        (dtheta - j * ds).norm() < 1e-13,
        "{dtheta:?} vs {:?}",
        j * ds
    );
    // The transpose (a plausible slip) is far off.
    assert!((dtheta - j.transpose() * ds).norm() > 1e-8);
    let mut cov = Matrix6::identity() * 1e-6;
    cov[(3, 3)] = 1e-5;
    let fix = PoseFix::from_mrp(0, Vector3::z(), sigma, cov);
    let att = fix.covariance.fixed_view::<3, 3>(3, 3).into_owned();
    let mut cs = nalgebra::Matrix3::identity() * 1e-6;
    cs[(0, 0)] = 1e-5;
    assert!((att - j * cs * j.transpose()).abs().max() < 1e-18);
    assert!(
        ((fix.attitude.compose(&sigma.to_quaternion().conjugate())).rotation_vector()).norm()
            < 1e-15
    );
}

/// What the filter did after a step: the filter at the end, and the worst of the step's
/// aftermath.
struct AfterStep {
    filter: NavFilter,
    /// Largest position error, m.
    worst_position_m: f64,
    /// Largest attitude error, rad.
    worst_attitude_rad: f64,
    /// Most consecutive gate rejections.
    most_gated: u32,
    /// Largest rate variance (any axis), rad²/s².
    worst_rate_var: f64,
}

impl AfterStep {
    /// The step was taken as a manoeuvre: at most the three gated fixes before it.
    fn assert_taken_as_a_manoeuvre(&self, seed: u64) {
        let o = self.filter.output();
        assert!(o.counters.manoeuvres >= 1, "seed {seed}");
        assert!(
            self.most_gated <= 3,
            "seed {seed}: {} gated in a row",
            self.most_gated
        );
    }
}

/// Tracks a target held at `r0` for 600 s that then starts moving at `v` and turning at
/// `w` (left rotation vector rate, rad/s): a velocity step is the case study's start of
/// recession. Runs `after_s` more seconds of 5 Hz noisy fixes.
fn after_a_step(
    cfg: FilterConfig,
    v: Vector3<f64>,
    w: Vector3<f64>,
    after_s: u64,
    seed: u64,
) -> AfterStep {
    let r0 = Vector3::new(0.0, 0.0, 0.254);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f = NavFilter::new(cfg, 0).unwrap();
    f.update(&noisy_fix(&mut rng, 0, &r0, &q_target()));
    let hold_steps = 600 * 50;
    let mut out = AfterStep {
        filter: f,
        worst_position_m: 0.0,
        worst_attitude_rad: 0.0,
        most_gated: 0,
        worst_rate_var: 0.0,
    };
    let f = &mut out.filter;
    for k in 1..=hold_steps + after_s * 50 {
        f.propagate(None);
        let since_s = ((k * cfg.step_us) as f64 * 1e-6 - 600.0).max(0.0);
        let r = r0 + v * since_s;
        let q = Quaternion::from_rotation_vector(&(w * since_s)).compose(&q_target());
        if k % 10 == 0 {
            f.update(&noisy_fix(&mut rng, k * cfg.step_us, &r, &q));
        }
        if k > hold_steps {
            let o = f.output();
            let att_err = o.attitude.compose(&q.conjugate()).rotation_vector().norm();
            out.worst_position_m = out.worst_position_m.max((o.position_m - r).norm());
            out.worst_attitude_rad = out.worst_attitude_rad.max(att_err);
            out.most_gated = out.most_gated.max(o.counters.consecutive_gated);
            for var in &o.covariance_diagonal[9..12] {
                out.worst_rate_var = out.worst_rate_var.max(*var);
            }
        }
    }
    out
}

/// A velocity step the process noise cannot follow locks the gate: every later fix lies
/// ever farther outside it. With the manoeuvre response the third gated fix is taken with
/// the covariance of an unknown velocity change, the filter follows within a few fixes and
/// its error stays a few millimetres; without it (0) the fixes stay gated.
#[test]
fn a_velocity_step_is_taken_as_a_manoeuvre_after_three_gated_fixes() {
    let v = Vector3::new(0.0, 0.0, 0.0127);
    let with = FilterConfig {
        manoeuvre_after_gated: 3,
        ..config()
    };
    let init_rate_var = with.init_rate_sigma_rad_s.powi(2);
    for seed in 1..=8 {
        let a = after_a_step(with, v, Vector3::zeros(), 20, seed);
        a.assert_taken_as_a_manoeuvre(seed);
        let o = a.filter.output();
        assert!(
            a.worst_position_m < 0.02,
            "seed {seed}: {} m",
            a.worst_position_m
        );
        assert!(
            (o.velocity_m_s - v).norm() < 2e-3,
            "seed {seed}: {:?}",
            o.velocity_m_s
        );
        // The velocity hypothesis explains the step: the rate is not reopened. With the
        // rate hypothesis joined, the rate variance after the first fix is 0.1 of the
        // initial (0.02 rad/s)²; here it stays at the hold's, 3e-5 of it.
        assert!(
            a.worst_rate_var < 0.01 * init_rate_var,
            "seed {seed}: rate variance {:e}",
            a.worst_rate_var
        );
    }
    let without = FilterConfig {
        manoeuvre_after_gated: 0,
        ..config()
    };
    let a = after_a_step(without, v, Vector3::zeros(), 20, 1);
    assert_eq!(a.filter.output().counters.manoeuvres, 0);
    assert!(a.most_gated > 50, "{}", a.most_gated);
    assert!(a.worst_position_m > 0.1, "{} m", a.worst_position_m);
}

/// A target that starts turning (0.5 deg/s about a tilted axis after a 600 s hold): the
/// velocity hypothesis alone cannot explain the attitude innovations, so the rate change
/// joins it and the filter follows within a few fixes, its error at most that of 5 s of the
/// turn; without the response the fixes stay gated and the attitude error grows with it
/// (10 deg in the 20 s).
#[test]
fn a_rate_step_reopens_the_rate_after_the_velocity_hypothesis_fails() {
    let w = Vector3::new(0.3, -0.2, 1.0).normalize() * 0.5f64.to_radians();
    let with = config();
    for seed in 1..=8 {
        let a = after_a_step(with, Vector3::zeros(), w, 20, seed);
        a.assert_taken_as_a_manoeuvre(seed);
        assert!(
            a.worst_attitude_rad < 2.5f64.to_radians(),
            "seed {seed}: {} deg",
            a.worst_attitude_rad.to_degrees()
        );
        assert!(
            // 0.1 of the initial variance after the first fix (see the velocity step).
            a.worst_rate_var > 0.05 * with.init_rate_sigma_rad_s.powi(2),
            "seed {seed}: rate never reopened ({:e})",
            a.worst_rate_var
        );
    }
    let without = FilterConfig {
        manoeuvre_after_gated: 0,
        ..config()
    };
    let a = after_a_step(without, Vector3::zeros(), w, 20, 1);
    assert!(a.most_gated > 50, "{}", a.most_gated);
    assert!(
        a.worst_attitude_rad > 3f64.to_radians(),
        "{} deg",
        a.worst_attitude_rad.to_degrees()
    );
}

/// A consistent filter gates a fix with probability 0.001, three in a row about once in
/// 10^9: over an hour of 5 Hz fixes on a static target no manoeuvre is assumed.
#[test]
fn a_consistent_filter_never_assumes_a_manoeuvre() {
    for seed in 1..=4 {
        let a = after_a_step(config(), Vector3::zeros(), Vector3::zeros(), 3000, seed);
        assert_eq!(a.filter.output().counters.manoeuvres, 0, "seed {seed}");
        assert!(a.most_gated < 3, "seed {seed}: {}", a.most_gated);
    }
}

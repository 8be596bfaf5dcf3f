//! Monte Carlo of a docking approach (SPEC reference scenario 2): 100 runs from 4 m to docking
//! contact (0.25 m between the sensor frame and the target origin) in 100 s of free-drift
//! Clohessy-Wiltshire motion along V-bar, with a slowly turning target.
//!
//! Truth: the CW ODE in chaser axes integrated by RK4 on a 5 ms sub-step with white
//! acceleration (piecewise constant, variance q/h), the target rate a random walk of the
//! configured density; the chaser holds LVLH and its gyro reads `n ĥ` plus white noise.
//! Fixes at 5 Hz, measured 10 ms before the step that delivers them, drawn from the sensor-like
//! covariance of `common::fix_covariance` (1e-3 x range, 0.3 deg, correlated).
//!
//! Checks (Bar-Shalom's consistency tests): the run-averaged NEES (12 dof) and NIS (6 dof)
//! stay inside their two-sided 95 % chi-square intervals for 100 runs at (almost) every
//! epoch after a 10 s warm-up, the 1 cm / 1 cm/s / 1 deg requirement of section II.D holds at
//! 1 m range in every run, the gate fires at about its nominal 0.1 % rate, and the
//! covariance stays symmetric positive definite.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(
    clippy::cast_possible_truncation,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic,
    clippy::unwrap_used
)]

mod common;

use common::{gauss3, noisy_fix};
use nalgebra::{Matrix3, SVector, Vector3};
use nav_filter::chi2::average_chi_square_interval;
use nav_filter::propagation::cw_stm_chaser;
use nav_filter::{FilterConfig, LvlhAxes, NavFilter, SignedAxis, UpdateOutcome};
use nav_types::Quaternion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const RUNS: usize = 100;
const DURATION_S: f64 = 100.0;
const SUBSTEPS: u64 = 4;
const FIX_EVERY: u64 = 10; // 5 Hz at the 50 Hz step
const LATENCY_SUBSTEPS: u64 = 2; // 10 ms
const WARMUP_S: f64 = 10.0;

fn config() -> FilterConfig {
    FilterConfig {
        // Chaser +Z (the sensor boresight) along-track: a V-bar approach.
        lvlh_axes: LvlhAxes {
            radial: SignedAxis::PlusX,
            along_track: SignedAxis::PlusZ,
        },
        ..FilterConfig::default()
    }
}

/// CW acceleration in chaser axes: `Cᵀ f(C r, C v)`.
fn cw_accel(n: f64, c: &Matrix3<f64>, r: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let (rl, vl) = (c * r, c * v);
    let al = Vector3::new(
        3.0 * n * n * rl.x + 2.0 * n * vl.y,
        -2.0 * n * vl.x,
        -n * n * rl.z,
    );
    c.transpose() * al
}

struct Truth {
    r: Vector3<f64>,
    v: Vector3<f64>,
    q: Quaternion,
    w: Vector3<f64>,
}

impl Truth {
    fn substep(&mut self, rng: &mut ChaCha8Rng, cfg: &FilterConfig, c: &Matrix3<f64>, h: f64) {
        let n = cfg.mean_motion_rad_s;
        let a = gauss3(rng, (cfg.accel_psd_m2_s3 / h).sqrt());
        let f = |r: &Vector3<f64>, v: &Vector3<f64>| (*v, cw_accel(n, c, r, v) + a);
        let (k1r, k1v) = f(&self.r, &self.v);
        let (k2r, k2v) = f(&(self.r + k1r * (0.5 * h)), &(self.v + k1v * (0.5 * h)));
        let (k3r, k3v) = f(&(self.r + k2r * (0.5 * h)), &(self.v + k2v * (0.5 * h)));
        let (k4r, k4v) = f(&(self.r + k3r * h), &(self.v + k3v * h));
        self.r += (k1r + k2r * 2.0 + k3r * 2.0 + k4r) * (h / 6.0);
        self.v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
        // Rate random walk; the attitude turns at the mean rate of the sub-step.
        let dw = gauss3(rng, (cfg.angular_accel_psd_rad2_s3 * h).sqrt());
        let w_mid = self.w + dw * 0.5;
        self.w += dw;
        self.q = Quaternion::from_rotation_vector(&(w_mid * h))
            .compose(&self.q)
            .normalized();
    }
}

struct Stats {
    nees_sum: Vec<f64>,
    nis_sum: Vec<f64>,
    nis_count: Vec<u32>,
    fixes: u32,
    gated: u32,
    worst_at_1m: (f64, f64, f64),
}

fn run(seed: u64, stats: &mut Stats) {
    let cfg = config();
    let c = cfg.lvlh_axes.chaser_to_lvlh().unwrap();
    let n = cfg.mean_motion_rad_s;
    let h = cfg.step_s() / SUBSTEPS as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);

    // Initial truth: about 4 m out, aimed by CW targeting at docking contact after 100 s.
    let r0 = Vector3::new(0.3, -0.2, 4.0) + gauss3(&mut rng, 0.05);
    let r_end = Vector3::new(0.0, 0.0, 0.25);
    let phi = cw_stm_chaser(n, DURATION_S, &c);
    let phi_rr = phi.fixed_view::<3, 3>(0, 0).into_owned();
    let phi_rv = phi.fixed_view::<3, 3>(0, 3).into_owned();
    let v0 = phi_rv.try_inverse().unwrap() * (r_end - phi_rr * r0);
    let mut truth = Truth {
        r: r0,
        v: v0,
        q: Quaternion::from_rotation_vector(&gauss3(&mut rng, 0.2)),
        w: Vector3::new(0.3, -0.2, 0.5).map(f64::to_radians)
            + gauss3(&mut rng, 0.1f64.to_radians()),
    };
    let normal_c = c.transpose() * Vector3::z();

    let mut f = NavFilter::new(cfg, 0).unwrap();
    assert_eq!(
        f.update(&noisy_fix(&mut rng, 0, &truth.r, &truth.q)),
        UpdateOutcome::Initialised
    );
    let steps = (DURATION_S / cfg.step_s()).round() as u64;
    let mut measured = None;
    let mut checked_1m = false;
    for k in 1..=steps {
        for s in 1..=SUBSTEPS {
            truth.substep(&mut rng, &cfg, &c, h);
            if k % FIX_EVERY == 0 && s == SUBSTEPS - LATENCY_SUBSTEPS {
                let t_us = k * cfg.step_us - LATENCY_SUBSTEPS * (cfg.step_us / SUBSTEPS);
                measured = Some(noisy_fix(&mut rng, t_us, &truth.r, &truth.q));
            }
        }
        let gyro =
            normal_c * n + gauss3(&mut rng, (cfg.gyro_noise_psd_rad2_s / cfg.step_s()).sqrt());
        f.propagate(Some(gyro));
        let Some(fix) = measured.take() else {
            continue;
        };
        let epoch = (k / FIX_EVERY - 1) as usize;
        stats.fixes += 1;
        match f.update(&fix) {
            UpdateOutcome::Accepted { nis } => {
                stats.nis_sum[epoch] += nis;
                stats.nis_count[epoch] += 1;
            }
            UpdateOutcome::Rejected(nav_filter::Rejection::Gated { .. }) => stats.gated += 1,
            other => panic!("run {seed} step {k}: {other:?}"),
        }
        let o = f.output();
        let p = *f.covariance().unwrap();
        assert_eq!(p, p.transpose(), "covariance not symmetric");
        let chol = p.cholesky().expect("covariance not positive definite");
        let mut e = SVector::<f64, 12>::zeros();
        e.fixed_rows_mut::<3>(0)
            .copy_from(&(truth.r - o.position_m));
        e.fixed_rows_mut::<3>(3)
            .copy_from(&(truth.v - o.velocity_m_s));
        e.fixed_rows_mut::<3>(6)
            .copy_from(&(truth.q.compose(&o.attitude.conjugate())).rotation_vector());
        e.fixed_rows_mut::<3>(9)
            .copy_from(&(truth.w - o.rate_rad_s));
        stats.nees_sum[epoch] += e.dot(&chol.solve(&e));
        if !checked_1m && truth.r.norm() <= 1.0 {
            checked_1m = true;
            let w = &mut stats.worst_at_1m;
            w.0 = w.0.max(e.fixed_rows::<3>(0).norm());
            w.1 = w.1.max(e.fixed_rows::<3>(3).norm());
            w.2 = w.2.max(e.fixed_rows::<3>(6).norm().to_degrees());
        }
    }
    assert!(checked_1m, "run {seed} never reached 1 m");
    // The acceleration noise scatters the end point by about 6 cm (sqrt(q T³/3)).
    assert!(
        truth.r.norm() < 0.6,
        "run {seed} ended at {} m",
        truth.r.norm()
    );
}

#[test]
fn docking_monte_carlo_is_consistent_and_meets_the_requirement() {
    let cfg = config();
    let epochs = (DURATION_S / cfg.step_s()).round() as usize / FIX_EVERY as usize;
    let mut stats = Stats {
        nees_sum: vec![0.0; epochs],
        nis_sum: vec![0.0; epochs],
        nis_count: vec![0; epochs],
        fixes: 0,
        gated: 0,
        worst_at_1m: (0.0, 0.0, 0.0),
    };
    for seed in 0..RUNS as u64 {
        run(seed, &mut stats);
    }

    let (nees_lo, nees_hi) = average_chi_square_interval(0.05, 12, RUNS as u32).unwrap();
    let first = (WARMUP_S / (cfg.step_s() * FIX_EVERY as f64)) as usize;
    let mut nees_in = 0;
    let mut nis_in = 0;
    let mut nis_n = 0;
    let (mut nees_mean, mut nis_mean) = (0.0, 0.0);
    for e in first..epochs {
        let nees = stats.nees_sum[e] / RUNS as f64;
        nees_mean += nees;
        if (nees_lo..=nees_hi).contains(&nees) {
            nees_in += 1;
        }
        // Gated fixes (about 0.1 %) leave a few epochs with 99 runs: use the matching bound.
        let m = stats.nis_count[e];
        let (lo, hi) = average_chi_square_interval(0.05, 6, m).unwrap();
        let nis = stats.nis_sum[e] / m as f64;
        nis_mean += nis;
        nis_n += 1;
        if (lo..=hi).contains(&nis) {
            nis_in += 1;
        }
    }
    let count = (epochs - first) as f64;
    let nees_frac = nees_in as f64 / count;
    let nis_frac = nis_in as f64 / nis_n as f64;
    nees_mean /= count;
    nis_mean /= nis_n as f64;
    eprintln!(
        "NEES: mean {nees_mean:.3} (12 dof), 95% interval [{nees_lo:.3}, {nees_hi:.3}], inside at {:.1} % of epochs",
        100.0 * nees_frac
    );
    eprintln!(
        "NIS: mean {nis_mean:.3} (6 dof), inside at {:.1} % of epochs",
        100.0 * nis_frac
    );
    eprintln!(
        "gated {} of {} fixes ({:.3} %); worst at 1 m: {:.2} mm, {:.3} mm/s, {:.3} deg",
        stats.gated,
        stats.fixes,
        100.0 * stats.gated as f64 / stats.fixes as f64,
        1e3 * stats.worst_at_1m.0,
        1e3 * stats.worst_at_1m.1,
        stats.worst_at_1m.2
    );
    // A consistent filter is inside its 95 % interval at about 95 % of the epochs; epochs are
    // correlated in time, so allow some spread below that.
    assert!(nees_frac >= 0.90, "NEES inside only {nees_frac}");
    assert!(nis_frac >= 0.90, "NIS inside only {nis_frac}");
    // The time averages sit inside the per-epoch interval as well.
    assert!((nees_lo..=nees_hi).contains(&nees_mean));
    let (lo, hi) = average_chi_square_interval(0.05, 6, RUNS as u32).unwrap();
    assert!((lo..=hi).contains(&nis_mean));
    // Section II.D at 1 m.
    assert!(stats.worst_at_1m.0 < 0.01);
    assert!(stats.worst_at_1m.1 < 0.01);
    assert!(stats.worst_at_1m.2 < 1.0);
    // A 99.9 % gate on consistent innovations rejects about 0.1 % (50 of 50 000).
    let rate = stats.gated as f64 / stats.fixes as f64;
    assert!((0.0002..0.003).contains(&rate), "gate rate {rate}");
}

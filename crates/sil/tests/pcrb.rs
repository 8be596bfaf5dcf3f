//! The posterior Cramér-Rao bound of `sil::pcrb` (Tichavsky, Muravchik, Nehorai 1998):
//!
//! - its recursion on a constant-velocity line with constant fix information reaches the
//!   closed-form steady state of the alpha-beta Riccati equation (Kalata 1984);
//! - the filter's own motion model at `n = 0` and zero rate is constant velocity with the
//!   textbook white-acceleration noise;
//! - with a truth drawn from that model, the flight filter's (nav-filter's MEKF) Monte Carlo
//!   mean square position error sits on the bound: never below it beyond 3 standard errors,
//!   and not above it by more than 3 standard errors plus 5 % (a Kalman filter is efficient
//!   on a linear-Gaussian model, so a wrong bound shows either way);
//! - a SIL report carries the bound and the ratios for every band that has samples;
//! - the report's fast recursion (fix covariances extrapolated between evaluations, products
//!   by the nonzeros of `F`, square-root update) stays within 1 % of the straightforward one (a covariance evaluated at every
//!   fix, dense products) on the case study's recede, a tumbling target and the docking
//!   approach, and its products alone agree with the dense ones to 1e-9.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3};
use nav_filter::{FilterConfig, NavFilter, PoseFix, UpdateOutcome};
use nav_types::Quaternion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use sil::observe::SensorView;
use sil::pcrb::{
    add_fix_information, initial_bound, predict, transition, Matrix12, Method, PcrbRecursion,
};
use sil::truth::{InitialOffsets, Truth};
use sil::Scenario;
use std::path::PathBuf;

/// Kalata's steady state of the alpha-beta filter for the discrete white-noise-acceleration
/// model (`Q = σa² [T⁴/4, T³/2; T³/2, T²]`, position measured with `σm`): the tracking
/// index `λ = σa T² / σm`, `r = (4 + λ − sqrt(8λ + λ²)) / 4`, `α = 1 − r²`,
/// `β = 2(2 − α) − 4 sqrt(1 − α)`; posterior `P11 = α σm²`, `P12 = β σm² / T`,
/// `P22 = β (α − β/2) / (1 − α) σm² / T²` (Bar-Shalom, Li, Kirubarajan 2001, section 6.5).
fn kalata(sigma_a: f64, sigma_m: f64, t: f64) -> [f64; 3] {
    let lambda = sigma_a * t * t / sigma_m;
    let r = (4.0 + lambda - (8.0 * lambda + lambda * lambda).sqrt()) / 4.0;
    let alpha = 1.0 - r * r;
    let beta = 2.0 * (2.0 - alpha) - 4.0 * (1.0 - alpha).sqrt();
    let m2 = sigma_m * sigma_m;
    [
        alpha * m2,
        beta * m2 / t,
        beta * (alpha - beta / 2.0) / (1.0 - alpha) * m2 / (t * t),
    ]
}

fn cv_config(accel_psd: f64, angular_psd: f64) -> FilterConfig {
    FilterConfig {
        step_us: 200_000,
        mean_motion_rad_s: 0.0,
        accel_psd_m2_s3: accel_psd,
        angular_accel_psd_rad2_s3: angular_psd,
        ..FilterConfig::default()
    }
}

#[test]
fn constant_velocity_steady_state_is_the_closed_form_riccati_solution() {
    let t = 0.2;
    // Position axes and attitude axes, each its own alpha-beta problem.
    let sigma_a = [2e-3, 5e-3, 1e-3, 4e-3, 2e-3, 8e-3];
    let sigma_m = [1e-3, 3e-3, 2e-2, 5e-3, 5e-3, 1e-2];
    let cfg = cv_config(1e-6, 1e-8);
    let (f, _) = transition(&cfg, &Matrix3::identity(), &Vector3::zeros(), t);
    let mut q = Matrix12::zeros();
    for (k, sa) in sigma_a.iter().enumerate() {
        let (pos, vel) = if k < 3 { (k, k + 3) } else { (k + 3, k + 6) };
        let s2 = sa * sa;
        q[(pos, pos)] = s2 * t.powi(4) / 4.0;
        q[(pos, vel)] = s2 * t.powi(3) / 2.0;
        q[(vel, pos)] = s2 * t.powi(3) / 2.0;
        q[(vel, vel)] = s2 * t * t;
    }
    let r = Matrix6::from_diagonal(&nalgebra::Vector6::from_iterator(
        sigma_m.iter().map(|s| s * s),
    ));
    let mut p = initial_bound(&cfg, &r);
    for _ in 0..2000 {
        p = add_fix_information(&predict(&p, &f, &q), &r).unwrap();
    }
    for k in 0..6 {
        let (pos, vel) = if k < 3 { (k, k + 3) } else { (k + 3, k + 6) };
        let want = kalata(sigma_a[k], sigma_m[k], t);
        let got = [p[(pos, pos)], p[(pos, vel)], p[(vel, vel)]];
        for (g, w) in got.iter().zip(want.iter()) {
            assert!(
                (g - w).abs() <= 1e-9 * w.abs(),
                "axis {k}: bound {got:?}, closed form {want:?}"
            );
        }
    }
}

#[test]
fn the_filter_model_at_zero_mean_motion_is_constant_velocity_with_white_acceleration() {
    let (t, q) = (0.2, 1e-6);
    let cfg = cv_config(q, 1e-8);
    let (f, qd) = transition(&cfg, &Matrix3::identity(), &Vector3::zeros(), t);
    for k in 0..12 {
        let pair = if k % 6 < 3 { Some(k + 3) } else { None };
        for j in 0..12 {
            let want = if j == k || pair == Some(j) {
                if j == k {
                    1.0
                } else {
                    t
                }
            } else {
                0.0
            };
            assert_eq!(f[(k, j)], want, "F[{k},{j}]");
        }
    }
    for (k, psd) in [(0usize, q), (6, 1e-8)] {
        let expect = [t * t * t / 3.0, t * t / 2.0, t];
        let got = [qd[(k, k)], qd[(k, k + 3)], qd[(k + 3, k + 3)]];
        for (g, e) in got.iter().zip(expect.iter()) {
            assert!((g - psd * e).abs() <= 1e-12 * psd * e, "Q at {k}: {got:?}");
        }
    }
}

fn normal3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::from_fn(|_, _| StandardNormal.sample(rng))
}

/// One draw of `N(0, c)` for a 12x12 covariance.
fn draw(rng: &mut ChaCha8Rng, c: &Matrix12) -> SMatrix<f64, 12, 1> {
    let l = c.cholesky().unwrap().l();
    let z = SMatrix::<f64, 12, 1>::from_fn(|_, _| StandardNormal.sample(rng));
    l * z
}

#[test]
fn the_filter_meets_the_bound_on_a_truth_drawn_from_its_model() {
    const RUNS: usize = 800;
    const STEPS: usize = 150;
    let cfg = cv_config(1e-4, 1e-8);
    let t = cfg.step_us as f64 * 1e-6;
    let (f, q) = transition(&cfg, &Matrix3::identity(), &Vector3::zeros(), t);
    // A stereo-like fix: 1 mm across, 5 mm in range, 0.3 deg, position and attitude apart.
    let mut r = Matrix6::zeros();
    for (k, s) in [1e-3, 1e-3, 5e-3]
        .iter()
        .chain([0.3f64.to_radians(); 3].iter())
        .enumerate()
    {
        r[(k, k)] = s * s;
    }
    let r_pos = r.fixed_view::<3, 3>(0, 0).into_owned();
    let l_pos = r_pos.cholesky().unwrap().l();
    let mut bound = vec![0.0; STEPS];
    let mut p = initial_bound(&cfg, &r);
    for b in bound.iter_mut() {
        *b = p.fixed_view::<3, 3>(0, 0).trace();
        p = add_fix_information(&predict(&p, &f, &q), &r).unwrap();
    }
    let mut sq = vec![(0.0f64, 0.0f64); STEPS];
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let (sv, c0) = (cfg.init_velocity_sigma_m_s, Vector3::new(0.05, -0.02, 2.0));
    for _ in 0..RUNS {
        let mut filter = NavFilter::new(cfg, 0).unwrap();
        // The bound's prior: velocity from the filter's initial sigma; the attitude fixed
        // (position is what this test judges).
        let mut x = SMatrix::<f64, 12, 1>::zeros();
        x.fixed_view_mut::<3, 1>(0, 0).copy_from(&c0);
        x.fixed_view_mut::<3, 1>(3, 0)
            .copy_from(&(normal3(&mut rng) * sv));
        for (k, acc) in sq.iter_mut().enumerate() {
            if k > 0 {
                x = f * x + draw(&mut rng, &q);
                filter.propagate(None);
            }
            let pos: Vector3<f64> = x.fixed_view::<3, 1>(0, 0).into_owned();
            let fix = PoseFix {
                time_us: filter.time_us(),
                position_m: pos + l_pos * normal3(&mut rng),
                attitude: Quaternion::identity(),
                covariance: r,
            };
            let outcome = filter.update(&fix);
            assert!(!matches!(outcome, UpdateOutcome::Rejected(_)) || k > 0);
            let e = Vector3::from(filter.output().position_m) - pos;
            acc.0 += e.norm_squared();
            acc.1 += e.norm_squared() * e.norm_squared();
        }
    }
    for k in [1, 5, 20, 60, STEPS - 1] {
        let n = RUNS as f64;
        let mse = sq[k].0 / n;
        let se = ((sq[k].1 / n - mse * mse).max(0.0) / n).sqrt();
        assert!(
            mse >= bound[k] - 3.0 * se && mse <= 1.05 * bound[k] + 3.0 * se,
            "step {k}: filter MSE {mse:.3e} m² (standard error {se:.1e}), PCRB {:.3e} m²",
            bound[k]
        );
    }
}

fn shipped(name: &str) -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(format!("{name}.toml"));
    std::fs::read_to_string(&path).unwrap()
}

/// Every beacon each sensor sees at `t_s`, at level 1, as a converged fix reports them.
fn views_at(truth: &Truth, s: &Scenario, t_s: f64) -> Vec<Option<SensorView>> {
    let state = truth.state(t_s);
    let mut buf = Vec::new();
    (0..s.sensors.len())
        .map(|k| {
            truth.beacons_in_view(k, &state, &mut buf);
            let frequencies = buf.iter().fold(0u64, |m, b| m | 1 << b.frequency.index());
            (frequencies != 0).then_some(SensorView {
                level: 1,
                frequencies,
            })
        })
        .collect()
}

/// The bound's `(position, attitude)` traces at every fix of `rate_hz` over `[0, end_s]`,
/// and the recursion that made them.
fn bound_series(
    s: &Scenario,
    method: Method,
    rate_hz: f64,
    end_s: f64,
) -> (Vec<(f64, f64)>, PcrbRecursion) {
    let truth = Truth::new(s, &InitialOffsets::default()).unwrap();
    let mut pcrb = PcrbRecursion::with_method(s, method).unwrap();
    let mut out = Vec::new();
    let steps = (end_s * rate_hz) as u64;
    for k in 1..=steps {
        // Fix times on the app's microsecond clock, as the report feeds them.
        let t_s = (k * (1e6 / rate_hz) as u64) as f64 * 1e-6;
        let views = views_at(&truth, s, t_s);
        pcrb.fix(&truth, &truth.state(t_s), &views);
        if let Some(b) = pcrb.sample(&truth, t_s) {
            out.push(b);
        }
    }
    (out, pcrb)
}

/// The largest relative difference of `got` from `want`, sample by sample and trace by
/// trace.
fn worst_relative(got: &[(f64, f64)], want: &[(f64, f64)]) -> f64 {
    assert_eq!(got.len(), want.len());
    assert!(!want.is_empty());
    got.iter()
        .zip(want)
        .flat_map(|(g, w)| [(g.0 - w.0).abs() / w.0, (g.1 - w.1).abs() / w.1])
        .fold(0.0, f64::max)
}

/// The case study's profile, its hold shortened to 5 s and its recede to 1 in/s, so 200 s
/// cover 10 to 205 in.
fn short_case_study() -> Scenario {
    let text = shipped("case-study")
        .replace("hold_s = 200.0", "hold_s = 5.0")
        .replace("recede_rate_in_per_s = 0.5", "recede_rate_in_per_s = 1.0");
    Scenario::from_toml_str(&text).unwrap()
}

#[test]
fn the_fast_bound_stays_within_one_percent_of_the_straightforward_recursion() {
    let cases = [
        (
            Scenario::from_toml_str(&shipped("case-study")).unwrap(),
            5.0,
            800.0,
        ),
        (short_case_study(), 5.0, 200.0),
        (
            Scenario::from_toml_str(&shipped("tumbling")).unwrap(),
            10.0,
            150.0,
        ),
        (
            Scenario::from_toml_str(&shipped("docking")).unwrap(),
            5.0,
            150.0,
        ),
    ];
    for (k, (s, rate_hz, end_s)) in cases.iter().enumerate() {
        let (reference, r) = bound_series(s, Method::Reference, *rate_hz, *end_s);
        let (sparse, _) = bound_series(s, Method::EveryFix, *rate_hz, *end_s);
        let (fast, f) = bound_series(s, Method::Fast, *rate_hz, *end_s);
        let exact = worst_relative(&sparse, &reference);
        assert!(
            exact <= 1e-9,
            "{}: sparse products off by {exact:e}",
            s.name
        );
        let approx = worst_relative(&fast, &reference);
        assert!(
            approx <= 0.01,
            "{}: fast bound off by {:.3} % ({} of {} covariances evaluated)",
            s.name,
            approx * 100.0,
            f.evaluations(),
            r.evaluations()
        );
        eprintln!(
            "{}: fast within {:.4} %, {} of {} covariances evaluated",
            s.name,
            approx * 100.0,
            f.evaluations(),
            r.evaluations()
        );
        // The case study's recede is where the speed comes from: nearly every fix reuses.
        if k == 0 {
            assert!(
                f.evaluations() * 20 <= r.evaluations(),
                "{} of {} covariances evaluated",
                f.evaluations(),
                r.evaluations()
            );
        }
    }
}

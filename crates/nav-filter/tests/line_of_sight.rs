//! Line-of-sight fusion (issue 17 item 2) at the filter level: the case study's geometry
//! (section VI.B: two sensors 10 in apart looking along +z, the five-beacon cross), the
//! target at 1 m drifting and turning with the filter's own process noise (white
//! acceleration and angular acceleration, simulated on 5 ms sub-steps), lines of sight at
//! 5 Hz with 0.3 deg noise (the case study's), 10 ms old when fused. The filter starts from
//! one pose fix and then sees only lines of sight.
//!
//! Checked over 20 runs of 60 s, with two beacons seen by both sensors and with all five seen
//! by one sensor: the summed NIS of every line of sight inside its two-sided 99 % chi-square
//! bounds (2 dof each), at most 1 % gated; the final position NEES summed over the runs
//! inside its bounds (3 dof each), and the attitude NEES too where the attitude is observable
//! (not with two beacons); convergence: the final position sigma at most a quarter of the
//! initial fix's; and the same filter in f32, fed the same measurements narrowed, positive
//! definite throughout and within 0.05 of the f64 sigma in position and attitude.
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

use common::{gauss3, narrow_fix, narrow_los};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use nav_filter::chi2::chi_square_quantile;
use nav_filter::{FilterConfig, LineOfSightFix, NavFilter, PoseFix, Rejection, UpdateOutcome};
use nav_types::{Quaternion, Real};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const INCH_M: f64 = 0.0254;
const RUNS: u64 = 20;
const DURATION_S: f64 = 60.0;
const FIX_EVERY: u64 = 10; // 5 Hz at the 50 Hz step
const SUBSTEPS: u64 = 4;
const LATENCY_SUBSTEPS: u64 = 2; // 10 ms
const LOS_SIGMA_RAD: f64 = 0.3 * core::f64::consts::PI / 180.0;

fn config() -> FilterConfig {
    FilterConfig {
        mean_motion_rad_s: 0.0,
        accel_psd_m2_s3: 1e-9,
        angular_accel_psd_rad2_s3: 1e-9,
        ..FilterConfig::default()
    }
}

/// Sensor heads (chaser frame, both looking along +z) and beacons (target frame), m.
fn sensors() -> [Vector3<f64>; 2] {
    [
        Vector3::new(5.0 * INCH_M, 0.0, 0.0),
        Vector3::new(-5.0 * INCH_M, 0.0, 0.0),
    ]
}

fn beacons() -> [Vector3<f64>; 5] {
    [
        Vector3::new(0.0, 0.0, -5.0 * INCH_M),
        Vector3::new(-2.5 * INCH_M, 0.0, 0.0),
        Vector3::new(2.5 * INCH_M, 0.0, 0.0),
        Vector3::new(0.0, 2.5 * INCH_M, 0.0),
        Vector3::new(0.0, -2.5 * INCH_M, 0.0),
    ]
}

/// A line of sight from `head` to the beacon `b` of the true pose, with isotropic tangent
/// noise of `LOS_SIGMA_RAD`.
fn line_of_sight(
    rng: &mut ChaCha8Rng,
    time_us: u64,
    head: &Vector3<f64>,
    b: &Vector3<f64>,
    r: &Vector3<f64>,
    q: &Quaternion,
) -> LineOfSightFix {
    let p = r + q.to_dcm().transpose() * b - head;
    let u = p.normalize();
    let noise = gauss3(rng, LOS_SIGMA_RAD);
    let measured = (u + (noise - u * u.dot(&noise))).normalize();
    let tangent = Matrix3::identity() - measured * measured.transpose();
    LineOfSightFix {
        time_us,
        head_m: *head,
        chaser_to_sensor: Matrix3::identity(),
        beacon_m: *b,
        unit: measured,
        covariance: tangent * (LOS_SIGMA_RAD * LOS_SIGMA_RAD),
    }
}

/// The first pose fix: 5 cm and 3 deg per axis, drawn from that covariance (a coarse
/// acquisition the lines of sight then refine).
fn coarse_fix(rng: &mut ChaCha8Rng, time_us: u64, r: &Vector3<f64>, q: &Quaternion) -> PoseFix {
    let (sp, sa) = (0.05, 3f64.to_radians());
    let e = Vector6::new(sp, sp, sp, sa, sa, sa)
        .component_mul(&Vector6::from_fn(|_, _| common::gauss(rng)));
    let dth: Vector3<f64> = e.fixed_rows::<3>(3).into_owned();
    PoseFix {
        time_us,
        position_m: r + e.fixed_rows::<3>(0),
        attitude: Quaternion::from_rotation_vector(&dth).compose(q),
        covariance: Matrix6::from_diagonal(&Vector6::new(
            sp * sp,
            sp * sp,
            sp * sp,
            sa * sa,
            sa * sa,
            sa * sa,
        )),
    }
}

/// Which (sensor, beacon) pairs are seen.
type Seen = &'static [(usize, usize)];
const TWO_BEACONS_TWO_SENSORS: Seen = &[(0, 1), (0, 2), (1, 1), (1, 2)];
const FIVE_BEACONS_ONE_SENSOR: Seen = &[(0, 0), (0, 1), (0, 2), (0, 3), (0, 4)];

/// Summed NIS and count of the lines of sight, final position NEES, final attitude NEES,
/// and the final over the initial position sigma (largest axis).
struct RunResult {
    nis: f64,
    updates: u32,
    gated: u32,
    nees_position: f64,
    nees_attitude: f64,
    nees_attitude_yz: f64,
    sigma_ratio: f64,
    /// The f32 filter fed the same (narrowed) measurements: its largest position or
    /// attitude difference from the f64 filter over the f64 sigma, after each update.
    f32_worst_sigma: f64,
}

/// The largest position or attitude difference of the f32 filter from the f64 one, in f64
/// sigmas; panics if the f32 covariance is not positive definite.
fn f32_difference(f: &NavFilter, g: &NavFilter<f32>) -> f64 {
    assert!(
        g.covariance().unwrap().cholesky().is_some(),
        "f32 covariance not PD"
    );
    let (a, b) = (f.output(), g.output());
    let dq = Quaternion::new(b.attitude.q0.widen(), b.attitude.qv.map(f32::widen))
        .compose(&a.attitude.conjugate())
        .rotation_vector();
    let dr = b.position_m.map(f32::widen) - a.position_m;
    let d = a.covariance_diagonal;
    (0..3)
        .map(|i| (dr[i].abs() / d[i].sqrt()).max(dq[i].abs() / d[6 + i].sqrt()))
        .fold(0.0, f64::max)
}

fn run(seed: u64, seen: Seen) -> RunResult {
    let cfg = config();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f = NavFilter::new(cfg, 0).unwrap();
    let mut g = NavFilter::<f32>::new(cfg, 0).unwrap();
    let (mut r, mut v) = (
        Vector3::new(0.02, -0.01, 1.0),
        Vector3::new(1e-4, 0.0, -2e-4),
    );
    let (mut q, mut w) = (Quaternion::identity(), Vector3::new(0.0, 2e-3, 1e-3));
    let h = cfg.step_s() / SUBSTEPS as f64;
    let steps = (DURATION_S / cfg.step_s()) as u64;
    let mut out = RunResult {
        nis: 0.0,
        updates: 0,
        gated: 0,
        nees_position: 0.0,
        nees_attitude: 0.0,
        nees_attitude_yz: 0.0,
        sigma_ratio: 0.0,
        f32_worst_sigma: 0.0,
    };
    let mut initial_sigma = 0.0;
    let heads = sensors();
    let targets = beacons();
    for k in 0..steps {
        let fix_step = k % FIX_EVERY == 0;
        let mut measured = None;
        for sub in 0..SUBSTEPS {
            if fix_step && sub == SUBSTEPS - LATENCY_SUBSTEPS {
                measured = Some((r, q));
            }
            v += gauss3(&mut rng, (cfg.accel_psd_m2_s3 / h).sqrt()) * h;
            r += v * h;
            w += gauss3(&mut rng, (cfg.angular_accel_psd_rad2_s3 / h).sqrt()) * h;
            q = Quaternion::from_rotation_vector(&(-w * h))
                .compose(&q)
                .normalized();
        }
        f.propagate(None);
        g.propagate(None);
        let Some((rm, qm)) = measured else { continue };
        let t_meas = f.time_us() - LATENCY_SUBSTEPS * cfg.step_us / SUBSTEPS;
        if k == 0 {
            let fix = coarse_fix(&mut rng, t_meas, &rm, &qm);
            assert_eq!(f.update(&fix), UpdateOutcome::Initialised);
            assert_eq!(g.update(&narrow_fix(&fix)), UpdateOutcome::Initialised);
            initial_sigma = largest_position_sigma(&f);
            continue;
        }
        for &(s, b) in seen {
            let los = line_of_sight(&mut rng, t_meas, &heads[s], &targets[b], &rm, &qm);
            let single = g.update_line_of_sight(&narrow_los(&los));
            let double = f.update_line_of_sight(&los);
            assert_eq!(
                matches!(single, UpdateOutcome::Accepted { .. }),
                matches!(double, UpdateOutcome::Accepted { .. }),
                "step {k}: f32 {single:?}, f64 {double:?}"
            );
            out.f32_worst_sigma = out.f32_worst_sigma.max(f32_difference(&f, &g));
            match double {
                UpdateOutcome::Accepted { nis } => {
                    out.nis += nis;
                    out.updates += 1;
                }
                UpdateOutcome::Rejected(Rejection::Gated { .. }) => out.gated += 1,
                other => panic!("step {k}: {other:?}"),
            }
        }
    }
    let o = f.output();
    let p = f.covariance().unwrap();
    let e = o.position_m - r;
    let pp = p.fixed_view::<3, 3>(0, 0).into_owned();
    out.nees_position = (e.transpose() * pp.try_inverse().unwrap() * e)[(0, 0)];
    let dth = q.compose(&o.attitude.conjugate()).rotation_vector();
    let pa = p.fixed_view::<3, 3>(6, 6).into_owned();
    out.nees_attitude = (dth.transpose() * pa.try_inverse().unwrap() * dth)[(0, 0)];
    // About the target axes normal to x (the axis through beacons 1 and 2).
    let dyz: nalgebra::Vector2<f64> = dth.fixed_rows::<2>(1).into_owned();
    let pyz = p.fixed_view::<2, 2>(7, 7).into_owned();
    out.nees_attitude_yz = (dyz.transpose() * pyz.try_inverse().unwrap() * dyz)[(0, 0)];
    out.sigma_ratio = largest_position_sigma(&f) / initial_sigma;
    out
}

fn largest_position_sigma(f: &NavFilter) -> f64 {
    let d = f.output().covariance_diagonal;
    d[0].max(d[1]).max(d[2]).sqrt()
}

/// Two-sided 99 % bounds of a chi-square sum with `dof` degrees of freedom.
fn bounds(dof: u32) -> (f64, f64) {
    (
        chi_square_quantile(0.005, dof).unwrap(),
        chi_square_quantile(0.995, dof).unwrap(),
    )
}

/// `attitude_checked`: whether the attitude NEES is held to its bounds (not with two
/// beacons: see the test).
fn check(seen: Seen, seed0: u64, attitude_checked: bool) {
    let (mut nis, mut updates, mut gated) = (0.0, 0, 0);
    let (mut nees_p, mut nees_a, mut nees_yz, mut worst_ratio) = (0.0, 0.0, 0.0, 0.0f64);
    let mut f32_worst = 0.0f64;
    for seed in 0..RUNS {
        let r = run(seed0 + seed, seen);
        nis += r.nis;
        updates += r.updates;
        gated += r.gated;
        nees_p += r.nees_position;
        nees_a += r.nees_attitude;
        nees_yz += r.nees_attitude_yz;
        worst_ratio = worst_ratio.max(r.sigma_ratio);
        f32_worst = f32_worst.max(r.f32_worst_sigma);
    }
    std::println!(
        "NIS sum {nis:.0} over {updates} ({gated} gated), NEES position {nees_p:.1}, \
         attitude {nees_a:.1} (y, z {nees_yz:.1}), sigma ratio {worst_ratio:.3}, f32 - f64 {f32_worst:.2e} sigma"
    );
    // The 99.9 % gate: about 0.1 % of consistent lines of sight, never 1 %.
    assert!(gated * 100 < updates, "{gated} of {updates} gated");
    let (lo, hi) = bounds(2 * updates);
    assert!(
        (lo..=hi).contains(&nis),
        "NIS sum {nis} over {updates} outside {lo}..{hi}"
    );
    let (lo, hi) = bounds(3 * RUNS as u32);
    assert!(
        (lo..=hi).contains(&nees_p),
        "position NEES sum {nees_p} outside {lo}..{hi}"
    );
    if attitude_checked {
        assert!(
            (lo..=hi).contains(&nees_a),
            "attitude NEES sum {nees_a} outside {lo}..{hi}"
        );
    }
    assert!(
        worst_ratio <= 0.25,
        "position sigma only fell to {worst_ratio} of the fix's"
    );
    assert!(
        f32_worst <= 0.05,
        "f32 differs from f64 by {f32_worst} sigma"
    );
}

#[test]
fn two_beacons_seen_by_both_sensors_converge_consistently_in_position() {
    // The rotation about the line through the two beacons (target x) moves neither: that
    // attitude is unobservable, and the linearised update, evaluated at the estimate, gains
    // spurious information about it (the EKF inconsistency of Huang, Mourikis & Roumeliotis
    // 2010): the attitude NEES sum is 402 against at most 92 (docs/filter.md). Position,
    // which the two beacons fix, stays consistent.
    check(TWO_BEACONS_TWO_SENSORS, 100, false);
}

#[test]
fn one_sensor_converges_consistently() {
    check(FIVE_BEACONS_ONE_SENSOR, 200, true);
}

#[test]
fn a_line_of_sight_needs_a_state() {
    let mut f = NavFilter::new(config(), 0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let los = line_of_sight(
        &mut rng,
        0,
        &sensors()[0],
        &beacons()[0],
        &Vector3::new(0.0, 0.0, 1.0),
        &Quaternion::identity(),
    );
    assert_eq!(
        f.update_line_of_sight(&los),
        UpdateOutcome::Rejected(nav_filter::Rejection::Uninitialised)
    );
    assert_eq!(f.output().counters.rejected_invalid, 1);
}

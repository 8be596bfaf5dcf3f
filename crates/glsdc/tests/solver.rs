//! Solver behaviour on the case-study geometry with synthetic lines of sight of known noise:
//! noise-free convergence, Cramér-Rao covariance, Monte Carlo NEES, degenerate geometry.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::indexing_slicing)]

mod common;

use common::*;
use glsdc::{solve, Geometry, Observation, Pose, SensorMount, SolveStatus, SolverConfig, Target};
use nalgebra::{Matrix2, Matrix3, Matrix6, Vector3};
use nav_types::{Mrp, Quaternion};

fn truth_at(z_in: f64) -> Pose {
    Pose::new(inch3(0.0, 0.0, z_in), Mrp::identity())
}

fn tilted_truth() -> Pose {
    let q = Quaternion::from_axis_angle(&Vector3::new(0.3, -0.5, 1.0), 0.35);
    Pose::new(inch3(0.4, -0.3, 12.0), Mrp::from_quaternion(&q))
}

fn head() -> Vector3<f64> {
    inch3(0.05, -0.03, 0.56)
}

/// Rotation-vector error for a perfectly known pose: relative position error and angle.
fn relative_errors(est: &Pose, truth: &Pose) -> (f64, f64) {
    let e = pose_error(est, truth);
    let dp = Vector3::new(e[0], e[1], e[2]).norm() / truth.position_m.norm();
    (dp, attitude_error_rad(est, truth))
}

#[test]
fn noise_free_converges_from_case_study_start() {
    let g = case_study_geometry(head());
    let cov = Matrix2::identity() * (0.3f64.to_radians()).powi(2);
    for truth in [truth_at(10.0), tilted_truth(), truth_at(60.0)] {
        let obs = observations(&g, &truth, cov, || [0.0, 0.0]);
        let sol = solve(&g, &obs, &case_study_start(), &SolverConfig::default());
        assert_eq!(sol.status, SolveStatus::Converged, "{truth:?}: {sol:?}");
        let (dp, da) = relative_errors(&sol.pose, &truth);
        assert!(
            dp < 1e-9 && da < 1e-9,
            "{truth:?}: position {dp:e}, attitude {da:e} rad"
        );
        assert!(sol.cost < 1e-18, "cost {}", sol.cost);
        assert_eq!(sol.residuals.len(), obs.len());
        for r in &sol.residuals {
            assert!(r.tangent_rad.norm() < 1e-9);
            let raw = r.raw.expect("beacons are in front of the sensors");
            assert!(raw[0].abs() < 1e-4 && raw[1].abs() < 1e-4);
        }
    }
}

/// `h(x)`: tangent coordinates of the predicted direction at the measured one, with the
/// attitude perturbed multiplicatively: `C = (I − [δθ×]) C_true` (the covariance's convention).
fn tangent_model(g: &Geometry, obs: &[Observation], truth: &Pose, x: &[f64; 6]) -> Vec<f64> {
    let dtheta = Vector3::new(x[3], x[4], x[5]);
    let dq = Quaternion::from_axis_angle(&dtheta, dtheta.norm());
    let q = dq.compose(&truth.attitude.to_quaternion());
    let pose = Pose::new(
        truth.position_m + Vector3::new(x[0], x[1], x[2]),
        Mrp::from_quaternion(&q),
    );
    let mut out = Vec::new();
    for o in obs {
        let u = true_direction(g, &pose, o.sensor as usize, o.beacon as usize);
        let t = o.los.tangent_basis.transpose() * u;
        out.push(t[0]);
        out.push(t[1]);
    }
    out
}

#[test]
fn covariance_is_the_cramer_rao_bound() {
    // An independent H by central differences of the measurement model, in the
    // rotation-vector parameters, at the truth; anisotropic, correlated R per observation.
    let g = case_study_geometry(head());
    let truth = tilted_truth();
    let s = 0.3f64.to_radians();
    let cov = Matrix2::new(
        s * s,
        0.3 * s * s * 0.7,
        0.3 * s * s * 0.7,
        (0.7 * s).powi(2),
    );
    let obs = observations(&g, &truth, cov, || [0.0, 0.0]);
    let w = cov.try_inverse().unwrap();
    let h = 1e-7;
    let n = obs.len() * 2;
    let mut jac = vec![[0.0f64; 6]; n];
    for k in 0..6 {
        let mut xp = [0.0; 6];
        let mut xm = [0.0; 6];
        xp[k] = h;
        xm[k] = -h;
        let fp = tangent_model(&g, &obs, &truth, &xp);
        let fm = tangent_model(&g, &obs, &truth, &xm);
        for i in 0..n {
            jac[i][k] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let mut info = Matrix6::zeros();
    for i in 0..obs.len() {
        let hi = nalgebra::Matrix2x6::from_fn(|r, c| jac[2 * i + r][c]);
        info += hi.transpose() * w * hi;
    }
    let crb = info.try_inverse().unwrap();
    let sol = solve(&g, &obs, &case_study_start(), &SolverConfig::default());
    assert_eq!(sol.status, SolveStatus::Converged);
    for i in 0..6 {
        for j in 0..6 {
            let scale = (crb[(i, i)] * crb[(j, j)]).sqrt();
            let d = (sol.covariance[(i, j)] - crb[(i, j)]).abs() / scale;
            assert!(
                d < 1e-5,
                "({i},{j}): {} vs {}",
                sol.covariance[(i, j)],
                crb[(i, j)]
            );
        }
    }
    // The MRP covariance maps to the same matrix.
    let back = glsdc::mrp_covariance_to_rotation_vector(&sol.pose.attitude, &sol.covariance_mrp);
    assert!((back - sol.covariance).abs().max() < 1e-12 * sol.covariance.abs().max());
}

#[test]
fn monte_carlo_nees_matches_predicted_covariance() {
    // 500 draws at the case-study 0.3° noise, tilted target at 12 in, correlated R.
    let g = case_study_geometry(head());
    let truth = tilted_truth();
    let s = 0.3f64.to_radians();
    let cov = Matrix2::new(
        s * s,
        0.4 * s * s * 0.8,
        0.4 * s * s * 0.8,
        (0.8 * s).powi(2),
    );
    let mut rng = Normal::new(0x6c5d_c0de);
    let draws = 500;
    let mut nees_sum = 0.0;
    let mut norm_sq_sum = 0.0;
    let mut scatter = Matrix6::zeros();
    let mut predicted = Matrix6::zeros();
    for _ in 0..draws {
        let obs = observations(&g, &truth, cov, || rng.pair());
        let sol = solve(&g, &obs, &case_study_start(), &SolverConfig::default());
        assert_eq!(sol.status, SolveStatus::Converged);
        let e = pose_error(&sol.pose, &truth);
        let p_inv = sol.covariance.try_inverse().unwrap();
        nees_sum += (e.transpose() * p_inv * e)[(0, 0)];
        scatter += e * e.transpose();
        predicted += sol.covariance;
        let r: f64 = sol.residuals.iter().map(|r| r.normalized_sq).sum();
        assert!((r - 2.0 * sol.cost).abs() < 1e-9 * (1.0 + r));
        norm_sq_sum += r;
    }
    // Sum of NEES ~ chi-square with 6·N dof: two-sided 95 %.
    let k = 6.0 * draws as f64;
    let (lo, hi) = (chi2_quantile(k, -1.96), chi2_quantile(k, 1.96));
    println!(
        "NEES mean {:.4} (95 % interval {:.4}..{:.4})",
        nees_sum / draws as f64,
        lo / draws as f64,
        hi / draws as f64
    );
    assert!(
        nees_sum > lo && nees_sum < hi,
        "NEES sum {nees_sum} outside [{lo}, {hi}]"
    );
    // Each error variance against the mean predicted variance: chi-square N dof, 99 %.
    for i in 0..6 {
        let ratio = scatter[(i, i)] / predicted[(i, i)];
        let (lo, hi) = (
            chi2_quantile(draws as f64, -2.576),
            chi2_quantile(draws as f64, 2.576),
        );
        println!("component {i}: sample/predicted variance {ratio:.4}");
        assert!(
            ratio * (draws as f64) > lo && ratio * (draws as f64) < hi,
            "component {i}: {ratio}"
        );
    }
    // Post-fit residual chi-square: 2·M − 6 dof per solve.
    let m = 2.0 * (g.sensors.len() * g.target.beacons_m.len()) as f64 - 6.0;
    let kk = m * draws as f64;
    assert!(
        norm_sq_sum > chi2_quantile(kk, -1.96) && norm_sq_sum < chi2_quantile(kk, 1.96),
        "residual chi2 {norm_sq_sum} for {kk} dof"
    );
}

/// The statistical stopping rule (`step_sigma_tolerance`) ends the iteration once the step
/// is a thousandth of a standard deviation: where it stops, the pose is statistically the one
/// the absolute tolerance alone reaches, in fewer iterations (warm-started, as in tracking:
/// about half).
#[test]
fn statistical_stop_matches_the_tight_solution_in_fewer_iterations() {
    let g = case_study_geometry(head());
    let cov = Matrix2::identity() * (0.3f64.to_radians()).powi(2);
    let tight = SolverConfig {
        step_sigma_tolerance: 0.0,
        ..SolverConfig::default()
    };
    let mut rng = Normal::new(0x5709_1e55);
    let (mut iter_default, mut iter_tight) = (0u32, 0u32);
    let mut worst = 0.0f64;
    for z_in in [12.0, 60.0, 150.0] {
        let truth = truth_at(z_in);
        // As in tracking: each epoch warm-starts from the previous epoch's solution.
        let mut start = case_study_start();
        for _ in 0..40 {
            let obs = observations(&g, &truth, cov, || rng.pair());
            let a = solve(&g, &obs, &start, &SolverConfig::default());
            let b = solve(&g, &obs, &start, &tight);
            start = b.pose;
            assert_eq!(a.status, SolveStatus::Converged, "{z_in} in: {a:?}");
            assert_eq!(b.status, SolveStatus::Converged, "{z_in} in: {b:?}");
            assert!(a.iterations <= b.iterations);
            iter_default += u32::from(a.iterations);
            iter_tight += u32::from(b.iterations);
            // Mahalanobis distance between the two, in the solver's own parameters.
            let d = nalgebra::Vector6::from_iterator(
                (b.pose.position_m - a.pose.position_m)
                    .iter()
                    .chain((b.pose.attitude.vector() - a.pose.attitude.vector()).iter())
                    .copied(),
            );
            let p_inv = b
                .covariance_mrp
                .try_inverse()
                .expect("converged covariance");
            worst = worst.max((d.transpose() * p_inv * d)[(0, 0)].sqrt());
        }
    }
    println!("iterations {iter_default} vs {iter_tight}; worst distance {worst:e} sigma");
    assert!(
        worst < 1e-2,
        "stopped {worst} sigma from the tight solution"
    );
    assert!(
        3 * iter_default < 2 * iter_tight,
        "{iter_default} iterations against {iter_tight}"
    );
}

#[test]
fn shadow_set_keeps_sigma_canonical() {
    // A target turned 175° about a tilted axis, started from 150°: the MRP passes |σ| = 1.
    let g = case_study_geometry(head());
    let axis = Vector3::new(0.2, 0.1, 1.0);
    let truth = Pose::new(
        inch3(0.0, 0.0, 15.0),
        Mrp::from_quaternion(&Quaternion::from_axis_angle(&axis, 175f64.to_radians())),
    );
    let start = Pose::new(
        inch3(0.1, 0.1, 14.0),
        Mrp::from_quaternion(&Quaternion::from_axis_angle(&axis, 150f64.to_radians())),
    );
    // Past 180°: the start's shadow set.
    let start_shadow = Pose::new(
        start.position_m,
        Mrp::from_quaternion(&Quaternion::from_axis_angle(&axis, -190f64.to_radians())),
    );
    let cov = Matrix2::identity() * 1e-6;
    let obs = observations(&g, &truth, cov, || [0.0, 0.0]);
    for st in [start, start_shadow] {
        let sol = solve(&g, &obs, &st, &SolverConfig::default());
        assert_eq!(sol.status, SolveStatus::Converged);
        assert!(sol.pose.attitude.vector().norm() <= 1.0);
        let (dp, da) = relative_errors(&sol.pose, &truth);
        assert!(dp < 1e-9 && da < 1e-9, "{dp:e} {da:e}");
    }
}

#[test]
fn degenerate_geometry_returns_a_status() {
    let g = case_study_geometry(head());
    let truth = truth_at(10.0);
    let cov = Matrix2::identity() * (0.3f64.to_radians()).powi(2);
    let all = observations(&g, &truth, cov, || [0.0, 0.0]);
    let cfg = SolverConfig::default();
    let start = case_study_start();

    // Two beacons (seen by both sensors): the rotation about their line is unobservable.
    let two: Vec<_> = all.iter().copied().filter(|o| o.beacon < 2).collect();
    assert_eq!(two.len(), 4);
    let sol = solve(&g, &two, &start, &cfg);
    assert_eq!(sol.status, SolveStatus::TooFewObservations);
    assert_eq!(sol.covariance, Matrix6::zeros());

    // Fewer than three lines of sight.
    assert_eq!(
        solve(&g, &all[..2], &start, &cfg).status,
        SolveStatus::TooFewObservations
    );

    // Collinear beacons R2, R3 and a third on the same line: ill-conditioned.
    let line = Target::new(&[
        inch3(-2.5, 0.0, 0.0),
        inch3(2.5, 0.0, 0.0),
        inch3(0.5, 0.0, 0.0),
    ])
    .unwrap();
    let gl = Geometry::new(&g.sensors, line).unwrap();
    let obs = observations(&gl, &truth, cov, || [0.0, 0.0]);
    let sol = solve(&gl, &obs, &start, &cfg);
    assert_eq!(sol.status, SolveStatus::IllConditioned, "{sol:?}");

    // Bad references and bad numbers.
    let mut bad = all.clone();
    bad[0].beacon = 7;
    assert_eq!(
        solve(&g, &bad, &start, &cfg).status,
        SolveStatus::InvalidInput
    );
    let mut bad = all.clone();
    bad[1].sensor = 3;
    assert_eq!(
        solve(&g, &bad, &start, &cfg).status,
        SolveStatus::InvalidInput
    );
    let mut bad = all.clone();
    bad[2].los.unit_n.x = f64::NAN;
    assert_eq!(solve(&g, &bad, &start, &cfg).status, SolveStatus::NonFinite);
    let mut bad = all.clone();
    bad[3].los.tangent_covariance = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    assert_eq!(
        solve(&g, &bad, &start, &cfg).status,
        SolveStatus::InvalidInput
    );
    let mut bad = all.clone();
    bad[4].los.unit_n *= 2.0;
    assert_eq!(
        solve(&g, &bad, &start, &cfg).status,
        SolveStatus::InvalidInput
    );
    let nan_start = Pose::new(Vector3::new(f64::NAN, 0.0, 0.0), Mrp::identity());
    assert_eq!(
        solve(&g, &all, &nan_start, &cfg).status,
        SolveStatus::NonFinite
    );
    let bad_cfg = SolverConfig {
        tolerance: -1.0,
        ..cfg
    };
    assert_eq!(
        solve(&g, &all, &start, &bad_cfg).status,
        SolveStatus::InvalidInput
    );
    for bad in [-1e-3, 1.0, f64::NAN] {
        let bad_cfg = SolverConfig {
            step_sigma_tolerance: bad,
            ..cfg
        };
        assert_eq!(
            solve(&g, &all, &start, &bad_cfg).status,
            SolveStatus::InvalidInput,
            "step_sigma_tolerance {bad}"
        );
    }
    // The iteration limit is its own status.
    let one = SolverConfig {
        max_iterations: 1,
        ..cfg
    };
    assert_eq!(
        solve(&g, &all, &start, &one).status,
        SolveStatus::MaxIterations
    );
}

#[test]
fn geometry_constructors_reject_bad_input() {
    let flip = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0);
    assert!(SensorMount::new(Vector3::zeros(), flip, Vector3::zeros(), H_LEVEL1).is_err());
    assert!(SensorMount::new(
        Vector3::zeros(),
        Matrix3::identity() * 2.0,
        Vector3::zeros(),
        H_LEVEL1
    )
    .is_err());
    assert!(SensorMount::new(
        Vector3::new(f64::NAN, 0.0, 0.0),
        Matrix3::identity(),
        Vector3::zeros(),
        H_LEVEL1
    )
    .is_err());
    assert!(
        SensorMount::new(Vector3::zeros(), Matrix3::identity(), Vector3::zeros(), 0.0).is_err()
    );
    assert!(Target::new(&[Vector3::zeros(); 6]).is_err());
    assert!(Target::new(&[Vector3::new(f64::INFINITY, 0.0, 0.0)]).is_err());
}

#[test]
fn config_errors_name_the_field_the_value_and_the_range() {
    let c = SolverConfig {
        tolerance: 2.0,
        ..SolverConfig::default()
    };
    let e = c.validate().unwrap_err();
    assert_eq!(
        e,
        glsdc::ConfigError::OutOfRange {
            field: "tolerance",
            value: 2.0,
            allowed: "above 0 and below 1"
        }
    );
    assert_eq!(
        e.to_string(),
        "tolerance is 2, outside the allowed above 0 and below 1"
    );
    // 2 I: A Aᵀ − I = 3 I, det = 8.
    let m = SensorMount::new(
        Vector3::zeros(),
        Matrix3::identity() * 2.0,
        Vector3::zeros(),
        17645.0,
    );
    assert_eq!(
        m,
        Err(glsdc::ConfigError::NotARotation {
            orthogonality_error: 3.0,
            determinant: 8.0
        })
    );
    let too_many = [Vector3::zeros(); glsdc::MAX_BEACONS + 1];
    assert_eq!(
        Target::new(&too_many),
        Err(glsdc::ConfigError::Capacity {
            what: "beacons",
            found: glsdc::MAX_BEACONS + 1,
            max: glsdc::MAX_BEACONS
        })
    );
}

/// `covariance_at` at the solution is the solution's own covariance; at the truth of a
/// farther target it grows like a far-field stereo range: the range variance scales as the
/// fourth power of range (σ_r ∝ r²/baseline), the cross-range variance as the square.
#[test]
fn covariance_at_a_pose_matches_the_solution_and_scales_with_range() {
    let g = case_study_geometry(head());
    let cov = Matrix2::identity() * (0.3f64.to_radians()).powi(2);
    let truth = truth_at(60.0);
    let obs = observations(&g, &truth, cov, || [0.0, 0.0]);
    let cfg = SolverConfig::default();
    let sol = solve(&g, &obs, &case_study_start(), &cfg);
    assert_eq!(sol.status, SolveStatus::Converged);
    let at = glsdc::covariance_at(&g, &obs, &sol.pose, &cfg).unwrap();
    let scale = sol.covariance.abs().max();
    assert!((at - sol.covariance).abs().max() <= 1e-9 * scale);

    let near = glsdc::covariance_at(&g, &obs, &truth_at(60.0), &cfg).unwrap();
    let far = glsdc::covariance_at(&g, &obs, &truth_at(120.0), &cfg).unwrap();
    let range_ratio = far[(2, 2)] / near[(2, 2)];
    let cross_ratio = far[(0, 0)] / near[(0, 0)];
    assert!(
        (range_ratio / 16.0 - 1.0).abs() < 0.2,
        "range variance x{range_ratio}"
    );
    assert!(
        cross_ratio > 2.0 && cross_ratio < 16.0,
        "cross-range variance x{cross_ratio}"
    );
}

/// `max_linearisations` bounds a solve's work whatever its iterations and halvings: a
/// cold solve from the case study's start that needs more ends at the budget as if at
/// `max_iterations` (with the covariance of where it stopped); without a budget (0) it
/// converges, and a budget above what it needs changes nothing, to the bit.
#[test]
fn the_linearisation_budget_bounds_a_solve() {
    let g = case_study_geometry(head());
    let cov = Matrix2::identity() * (0.3f64.to_radians()).powi(2);
    let truth = tilted_truth();
    let obs = observations(&g, &truth, cov, || [0.0, 0.0]);
    let free = solve(&g, &obs, &case_study_start(), &SolverConfig::default());
    assert_eq!(free.status, SolveStatus::Converged);
    let needed = free.linearisations;
    assert!(needed > 4, "{needed} linearisations");
    for budget in [1u16, 2, needed - 1] {
        let cfg = SolverConfig {
            max_linearisations: budget,
            ..SolverConfig::default()
        };
        let cut = solve(&g, &obs, &case_study_start(), &cfg);
        assert_eq!(cut.status, SolveStatus::MaxIterations, "budget {budget}");
        assert!(
            cut.linearisations <= budget,
            "budget {budget}: {}",
            cut.linearisations
        );
        assert!(cut.covariance.iter().all(|v| v.is_finite()));
    }
    let roomy = SolverConfig {
        max_linearisations: needed,
        ..SolverConfig::default()
    };
    assert_eq!(solve(&g, &obs, &case_study_start(), &roomy), free);
}

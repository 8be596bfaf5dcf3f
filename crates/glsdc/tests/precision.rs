//! The solver in single precision (the flight part's FPU) against the same solve in double
//! precision, on the case-study geometry (section VI.B) at 10, 150 and 300 in: the f32 pose
//! must sit within a small fraction of the Cramér-Rao sigma of the f64 pose (issue 16:
//! single precision is enough once the normal matrix is column-scaled).
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(
    clippy::cast_possible_truncation,
    clippy::indexing_slicing,
    clippy::unwrap_used
)]

mod common;

use common::*;
use glsdc::{
    solve, solve_with_feedback, FeedbackConfig, Geometry, LedAxis, Observation, Pose,
    RawObservation, SolveStatus, SolverConfig,
};
use nalgebra::{Matrix2, Vector3};
use nav_types::{Mrp, SensitivityLevel};
use northstar_model::CalibrationTable;

/// Largest f32-vs-f64 pose difference allowed, as a fraction of the f64 solution's own
/// standard deviation per component (position and rotation vector).
const SIGMA_FRACTION: f64 = 0.02;

fn widen(p: &Pose<f32>) -> Pose {
    p.convert()
}

/// The largest `|f32 − f64| / σ` over the six components.
fn worst_sigma_ratio(single: &Pose<f32>, double: &glsdc::Solution) -> f64 {
    let d = pose_error(&widen(single), &double.pose);
    (0..6)
        .map(|i| d[i].abs() / double.covariance[(i, i)].sqrt())
        .fold(0.0, f64::max)
}

#[test]
fn single_precision_solve_matches_double_within_a_fiftieth_of_sigma() {
    let g = case_study_geometry(inch3(0.05, -0.03, 0.56));
    let g32: Geometry<f32> = g.convert();
    let cov = Matrix2::identity() * (0.3f64.to_radians()).powi(2);
    let config = SolverConfig::default();
    for z_in in [10.0, 150.0, 300.0] {
        let truth = Pose::new(inch3(0.3, -0.2, z_in), Mrp(Vector3::new(0.02, -0.01, 0.03)));
        let mut worst = 0.0f64;
        let mut worst_cov = 0.0f64;
        for seed in 1..=12u64 {
            let mut n = Normal::new(seed * 7919 + z_in as u64);
            let obs = observations(&g, &truth, cov, || n.pair());
            let obs32: Vec<Observation<f32>> = obs.iter().map(Observation::convert).collect();
            // Warm start near the truth, as in Track.
            let start = Pose::new(truth.position_m * 1.02, Mrp::identity());
            let double = solve(&g, &obs, &start, &config);
            let single = solve(&g32, &obs32, &start.convert(), &config);
            assert_eq!(double.status, SolveStatus::Converged, "f64 at {z_in} in");
            assert_eq!(single.status, SolveStatus::Converged, "f32 at {z_in} in");
            worst = worst.max(worst_sigma_ratio(&single.pose, &double));
            for i in 0..6 {
                let (a, b) = (
                    f64::from(single.covariance[(i, i)]),
                    double.covariance[(i, i)],
                );
                worst_cov = worst_cov.max((a - b).abs() / b);
            }
        }
        println!("{z_in} in: worst |f32 - f64| = {worst:.2e} sigma, covariance diagonal {worst_cov:.2e} relative");
        assert!(worst < SIGMA_FRACTION, "{z_in} in: {worst} sigma");
        // The covariance (the filter's weight) to 1 % of its size.
        assert!(worst_cov < 1e-2, "{z_in} in: covariance {worst_cov}");
    }
}

/// Raw X, Y of the detailed model at `truth`, every sensor and beacon, with 0.3-deg-class
/// raw noise of the given standard deviation.
fn raw_at(g: &Geometry, table: &CalibrationTable, truth: &Pose, seed: u64) -> Vec<RawObservation> {
    let sigma_raw = 90.0;
    let mut n = Normal::new(seed);
    let mut out = Vec::new();
    for s in 0..g.sensors.len() {
        for b in 0..g.target.beacons_m.len() {
            let xyi = detailed_raw(g, table, truth, s, b, LedAxis::TowardSensor).unwrap();
            let e = n.pair();
            out.push(RawObservation {
                sensor: s as u8,
                beacon: b as u8,
                xy_raw: [xyi.x + sigma_raw * e[0], xyi.y + sigma_raw * e[1]],
                r_xy_raw: Matrix2::identity() * (sigma_raw * sigma_raw),
            });
        }
    }
    out
}

#[test]
fn single_precision_inverse_and_feedback_match_double() {
    let table = CalibrationTable::appendix_b(SensitivityLevel::L1);
    let tables = [table, table];
    let g = case_study_geometry(table.head_position_m());
    let g32: Geometry<f32> = g.convert();
    let config = SolverConfig::default();
    for z_in in [10.0, 150.0, 300.0] {
        let truth = Pose::new(inch3(0.2, 0.1, z_in), Mrp::identity());
        let start = Pose::new(truth.position_m * 0.98, Mrp::identity());
        let mut worst = 0.0f64;
        for seed in 1..=6u64 {
            let raw = raw_at(&g, &table, &truth, seed);
            let raw32: Vec<RawObservation<f32>> = raw.iter().map(RawObservation::convert).collect();
            let fb = FeedbackConfig {
                passes: 2,
                correct_from_initial: true,
                ..FeedbackConfig::default()
            };
            let fb32 = FeedbackConfig::<f32> {
                passes: 2,
                correct_from_initial: true,
                ..FeedbackConfig::default()
            };
            let double = solve_with_feedback(&g, &tables, &raw, &start, &config, &fb);
            let single =
                solve_with_feedback(&g32, &tables, &raw32, &start.convert(), &config, &fb32);
            assert_eq!(
                double.solution.status,
                SolveStatus::Converged,
                "f64 {z_in} in"
            );
            assert_eq!(
                single.solution.status,
                SolveStatus::Converged,
                "f32 {z_in} in"
            );
            assert_eq!(
                (single.solves, single.rejected),
                (double.solves, double.rejected)
            );
            worst = worst.max(worst_sigma_ratio(&single.solution.pose, &double.solution));
        }
        println!("{z_in} in, inverse + feedback: worst |f32 - f64| = {worst:.2e} sigma");
        assert!(worst < SIGMA_FRACTION, "{z_in} in: {worst} sigma");
    }
}

/// One sensor's five lines of sight at 0.5 m, the geometry of a power cycle in Track (the
/// other sensor silent): poorly conditioned, and in single precision the gradient's rounding,
/// amplified by the inverse normal matrix, leaves a step of several thousandths of a sigma
/// that the cost cannot follow (PIL of 2026-12-18: 39 iterations of the same step). The solve
/// must see its precision floor and stop in a few iterations, at the double-precision pose.
#[test]
fn single_precision_one_sensor_solve_stops_at_its_precision_floor() {
    let g = case_study_geometry(inch3(0.05, -0.03, 0.56));
    let one = Geometry::new(&g.sensors[..1], g.target.clone()).unwrap();
    let one32: Geometry<f32> = one.convert();
    let cov = Matrix2::identity() * (0.3f64.to_radians()).powi(2);
    let config = SolverConfig::default();
    let (mut worst, mut most_iterations) = (0.0f64, 0u8);
    for z_in in [15.0, 20.0, 30.0] {
        for seed in 1..=40u64 {
            let truth = Pose::new(
                inch3(0.4, -0.3, z_in),
                Mrp(Vector3::new(0.01, -0.02, 0.015)),
            );
            let mut n = Normal::new(seed * 104_729 + z_in as u64);
            let obs = observations(&one, &truth, cov, || n.pair());
            let obs32: Vec<Observation<f32>> = obs.iter().map(Observation::convert).collect();
            // The warm start of Track: the filter's prediction, a few millimetres off.
            let start = Pose::new(truth.position_m + inch3(0.05, 0.05, -0.1), Mrp::identity());
            let double = solve(&one, &obs, &start, &config);
            let single = solve(&one32, &obs32, &start.convert(), &config);
            assert_eq!(
                double.status,
                SolveStatus::Converged,
                "f64, {z_in} in, seed {seed}"
            );
            assert_eq!(
                single.status,
                SolveStatus::Converged,
                "f32, {z_in} in, seed {seed}"
            );
            worst = worst.max(worst_sigma_ratio(&single.pose, &double));
            most_iterations = most_iterations.max(single.iterations);
        }
    }
    println!("one sensor, f32: worst |f32 - f64| = {worst:.2e} sigma, at most {most_iterations} iterations");
    // Stopping at the floor costs nothing the statistics can see.
    assert!(worst < SIGMA_FRACTION, "{worst} sigma");
    // A warm start converges quadratically: 2-3 iterations, and one more to see the floor.
    assert!(most_iterations <= 6, "{most_iterations} iterations");
}

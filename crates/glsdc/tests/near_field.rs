//! Near-field pose feedback (section V.D, eq 6.15): the far-field inverse leaves degrees of
//! pose error at 5-10 in (Fig 55); feedback from the pose removes it.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(
    clippy::cast_possible_truncation,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::unwrap_used
)]

mod common;

use common::*;
use glsdc::{
    near_field_correction, solve_with_feedback, FeedbackConfig, Geometry, LedAxis, Pose,
    RawObservation, SensorMount, SolveStatus, SolverConfig, Target,
};
use nalgebra::{Matrix2, Matrix3, Vector3};
use nav_types::{Mrp, Quaternion, SensitivityLevel};
use northstar_model::CalibrationTable;

fn table() -> CalibrationTable {
    CalibrationTable::appendix_b(SensitivityLevel::L1)
}

/// One sensor at the chaser origin under a flat cross with a raised centre beacon (the CTA
/// arrangement of section V.C, scaled to the case-study cross).
fn cta_geometry() -> Geometry {
    let t = table();
    let s = SensorMount::from_calibration(Vector3::zeros(), Matrix3::identity(), &t).unwrap();
    let target = Target::new(&[
        inch3(0.0, 0.0, -1.0),
        inch3(-2.0, -2.0, 0.0),
        inch3(2.0, -2.0, 0.0),
        inch3(2.0, 2.0, 0.0),
        inch3(-2.0, 2.0, 0.0),
    ])
    .unwrap();
    Geometry::new(&[s], target).unwrap()
}

fn raw_observations(g: &Geometry, truth: &Pose, led: LedAxis) -> Vec<RawObservation> {
    let t = table();
    let mut out = Vec::new();
    for s in 0..g.sensors.len() {
        for b in 0..g.target.beacons_m.len() {
            let raw = detailed_raw(g, &t, truth, s, b, led).expect("beacon in view");
            out.push(RawObservation {
                sensor: s as u8,
                beacon: b as u8,
                xy_raw: [raw.x, raw.y],
                r_xy_raw: Matrix2::identity() * 100.0,
            });
        }
    }
    out
}

fn errors(est: &Pose, truth: &Pose) -> (f64, f64) {
    let e = pose_error(est, truth);
    (
        Vector3::new(e[0], e[1], e[2]).norm() / truth.position_m.norm(),
        attitude_error_rad(est, truth).to_degrees(),
    )
}

#[test]
fn correction_at_the_truth_maps_to_the_simplified_model() {
    // eq 6.15: at the true pose, X̃ + ΔX equals the simplified model of the true direction.
    let t = table();
    let g = cta_geometry();
    let truth = Pose::new(inch3(0.5, -0.3, 6.0), Mrp::identity());
    let led = LedAxis::TowardSensor;
    for b in 0..5u8 {
        let raw = detailed_raw(&g, &t, &truth, 0, b as usize, led).unwrap();
        let c = near_field_correction(&g, &truth, 0, b, &t, [raw.x, raw.y], led).unwrap();
        let u = true_direction(&g, &truth, 0, b as usize);
        let far = northstar_model::simplified_xy(&t, &u).unwrap();
        assert!(
            (c.corrected_raw[0] - far[0]).abs() < 1e-6
                && (c.corrected_raw[1] - far[1]).abs() < 1e-6
        );
        assert!(
            c.delta_raw[0].abs() > 1.0,
            "a near-field correction is not negligible at 6 in"
        );
    }
    assert!(near_field_correction(&g, &truth, 3, 0, &t, [0.0, 0.0], led).is_err());
    assert!(near_field_correction(&g, &truth, 0, 0, &t, [f64::NAN, 0.0], led).is_err());
}

#[test]
fn feedback_removes_near_field_error_at_5_to_10_in() {
    let tilt = Mrp::from_quaternion(&Quaternion::from_axis_angle(
        &Vector3::new(1.0, 0.4, 0.0),
        4f64.to_radians(),
    ));
    let led = LedAxis::TargetFrame(-Vector3::z());
    let tables = [table(), table()];
    let cases = [
        (cta_geometry(), Pose::new(inch3(0.3, -0.2, 5.0), tilt)),
        (cta_geometry(), Pose::new(inch3(-0.4, 0.3, 7.5), tilt)),
        (cta_geometry(), Pose::new(inch3(0.2, 0.1, 10.0), tilt)),
        (
            case_study_geometry(table().head_position_m()),
            Pose::new(inch3(0.0, 0.0, 10.0), Mrp::identity()),
        ),
    ];
    for (g, truth) in cases {
        let raw = raw_observations(&g, &truth, led);
        let start = Pose::new(truth.position_m * 0.8, Mrp::identity());
        let plain = solve_with_feedback(
            &g,
            &tables,
            &raw,
            &start,
            &SolverConfig::default(),
            &FeedbackConfig {
                passes: 0,
                led,
                ..FeedbackConfig::default()
            },
        );
        let fb = solve_with_feedback(
            &g,
            &tables,
            &raw,
            &start,
            &SolverConfig::default(),
            &FeedbackConfig {
                passes: 30,
                relaxation: 0.6,
                led,
                ..FeedbackConfig::default()
            },
        );
        assert_eq!(plain.solution.status, SolveStatus::Converged);
        assert_eq!(fb.solution.status, SolveStatus::Converged);
        assert_eq!(fb.rejected, 0);
        let (p0, a0) = errors(&plain.solution.pose, &truth);
        let (p1, a1) = errors(&fb.solution.pose, &truth);
        println!("z = {:.1} in: far-field inverse {:.3} deg, {:.3} % range; after feedback {:.2e} deg, {:.2e} %", truth.position_m.z / 0.0254, a0, 100.0 * p0, a1, 100.0 * p1);
        // The far-field inverse leaves a large near-field pose error (Fig 55 / Figs 64-65)...
        assert!(
            a0 > 0.3 && p0 > 0.1,
            "near-field error expected: {a0} deg, {p0}"
        );
        // ...that the feedback removes: the truth is its fixed point.
        assert!(a1 < 1e-6 && p1 < 1e-9, "after feedback: {a1} deg, {p1}");
    }
}

/// A solve's first linearisation is the covariance at the pose it started from, bit for
/// bit what `covariance_at` computes there with the same lines of sight (the filter
/// weighs a warm fix with it, docs/filter.md "Covariance at the prior"), and says nothing
/// of any other pose. After feedback passes it is the last pass's, at that pass's start.
#[test]
fn the_first_linearisation_is_the_covariance_at_the_start() {
    let g = case_study_geometry(table().head_position_m());
    let led = LedAxis::TargetFrame(-Vector3::z());
    let truth = Pose::new(inch3(0.3, -0.2, 20.0), Mrp::identity());
    let raw = raw_observations(&g, &truth, led);
    let start = Pose::new(truth.position_m * 1.01, Mrp::identity());
    let cfg = SolverConfig::default();
    for passes in [0u8, 2] {
        let fb = solve_with_feedback(
            &g,
            &[table(), table()],
            &raw,
            &start,
            &cfg,
            &FeedbackConfig {
                passes,
                led,
                correct_from_initial: true,
                ..FeedbackConfig::default()
            },
        );
        assert_eq!(fb.solution.status, SolveStatus::Converged);
        let lin = fb.initial_linearisation.expect("a linearisation");
        assert_eq!(lin.pose == start, passes == 0, "passes {passes}");
        let direct = glsdc::covariance_at(&g, &fb.observations, &lin.pose, &cfg).unwrap();
        assert_eq!(lin.covariance_at(&lin.pose, &cfg), Some(direct));
        let moved = Pose::new(lin.pose.position_m + Vector3::x() * 1e-6, lin.pose.attitude);
        assert_eq!(lin.covariance_at(&moved, &cfg), None);
    }
}

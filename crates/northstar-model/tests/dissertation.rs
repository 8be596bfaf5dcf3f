//! Model-level checks against the dissertation's numbers (issue 2).
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::panic, clippy::unwrap_used)]

use nalgebra::{Matrix2, Matrix3, Vector3};
use northstar_model::inverse::inverse_frozen_king;
use northstar_model::{
    forward_in, inverse, noise, pinhole, simplified_xy, CalibrationTable, InverseOptions,
    LedEmitter, SensitivityLevel,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// D of section III.C, inches.
const D_IN: f64 = 0.3;

fn dir(theta_deg: f64, az_deg: f64) -> Vector3<f64> {
    let (t, a) = (theta_deg.to_radians(), az_deg.to_radians());
    Vector3::new(t.sin() * a.cos(), t.sin() * a.sin(), t.cos())
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// Table XVI: fit eq 4.1/4.2's H (with the offsets d_1, d_2 free, d_3 = 0.56 in fixed and
/// the alignment taken as ideal) to the forward model on a CTA-like grid at 30 in: 20 x 20
/// LEDs on a 1 in grid centred over the sensor, pointing down (-Z).
#[test]
fn pinhole_h_fitted_to_the_model_at_30_in_is_within_a_few_percent_of_table_xvi() {
    for level in SensitivityLevel::ALL {
        let t = CalibrationTable::appendix_b(level);
        let d = t.head_position_in();
        let height = 30.0;
        // Unknowns [H, H d1, H d2]: X = H x / z - H d1 / z, Y = H y / z - H d2 / z.
        let mut n = Matrix3::zeros();
        let mut rhs = Vector3::zeros();
        for i in 0..20 {
            for j in 0..20 {
                let (x, y) = (d.x + f64::from(i) - 9.5, d.y + f64::from(j) - 9.5);
                let b = Vector3::new(x, y, 0.56 + height);
                let raw = forward_in(&t, &b, &LedEmitter::facing_sensor(1.0)).unwrap();
                for (meas, row) in [
                    (raw.x, Vector3::new(x / height, -1.0 / height, 0.0)),
                    (raw.y, Vector3::new(y / height, 0.0, -1.0 / height)),
                ] {
                    n += row * row.transpose();
                    rhs += row * meas;
                }
            }
        }
        let sol = n.try_inverse().unwrap() * rhs;
        let h = sol.x;
        let rel = h / pinhole::h_for(level) - 1.0;
        println!(
            "level {}: fitted H = {h:.0} ({:+.1} %)",
            level.number(),
            rel * 100.0
        );
        // Levels 1-2 land within 4 %, level 3 7 % low (its larger o of Table XXIV dilutes
        // X more). Level 4 as printed is 32 % low: its beta_3 = -1.209e-5 (Table XXII) makes
        // P_T(60 deg) = 1.26, unlike every other level; -1.309e-5 would give H = 16,532
        // (-6 %). Kept literal and pinned here, see docs/model.md.
        match level {
            SensitivityLevel::L1 | SensitivityLevel::L2 => assert!(rel.abs() < 0.05, "{h}"),
            SensitivityLevel::L3 => assert!(rel < 0.0 && rel.abs() < 0.08, "{h}"),
            SensitivityLevel::L4 => assert!(rel < -0.25 && rel > -0.4, "{h}"),
        }
    }
}

/// Worst direction error of the simplified inverse over theta <= max_theta at `range_d`.
fn worst_round_trip_deg(level: SensitivityLevel, range_d: f64, max_theta: f64) -> f64 {
    let t = CalibrationTable::appendix_b(level);
    let r = Matrix2::identity() * 100.0;
    let mut worst: f64 = 0.0;
    let mut theta = 0.0;
    while theta <= max_theta + 1e-9 {
        for az in (0..360).step_by(45) {
            let u = dir(theta, f64::from(az));
            let b = t.head_position_in() + u * (range_d * D_IN);
            let led = LedEmitter {
                power: 1.0,
                axis_n: -u,
            };
            let raw = forward_in(&t, &b, &led).unwrap();
            let los = inverse(&t, [raw.x, raw.y], &r, &InverseOptions::default())
                .unwrap_or_else(|e| panic!("{level:?} {range_d} D {theta} {az}: {e}"));
            worst = worst.max(angle_deg(&los.unit_n, &u));
        }
        theta += 5.0;
    }
    worst
}

#[test]
fn far_field_round_trip_within_0p01_deg_for_all_levels() {
    // The error decays as 1/range; 0.01 deg over the whole field of view (55 deg) needs
    // about 30,000 D (docs/model.md); at 100,000 D it is about 0.003 deg.
    for level in SensitivityLevel::ALL {
        for range_d in [1.0e5, 1.0e6] {
            let w = worst_round_trip_deg(level, range_d, 55.0);
            assert!(w < 0.01, "{level:?} {range_d} D: {w}");
        }
    }
}

#[test]
fn near_field_error_of_the_simplified_inverse_decays_as_one_over_range() {
    let level = SensitivityLevel::L1;
    let errs: Vec<f64> = [30.0, 100.0, 1000.0, 1.0e4, 1.0e5]
        .iter()
        .map(|&r| worst_round_trip_deg(level, r, 50.0))
        .collect();
    for w in errs.windows(2) {
        assert!(w[1] < w[0], "{errs:?}");
    }
    // 1/range in the far field: ten times the range, a tenth of the error.
    let ratio = errs[3] / errs[4];
    assert!(ratio > 8.0 && ratio < 12.0, "{errs:?}");
    // Section V.B.3 / Fig 55: near-field residuals of degrees at CTA ranges (100 D = 30 in).
    assert!(errs[1] > 0.3, "{errs:?}");
}

#[test]
fn literal_frozen_king_passes_reach_the_same_solution_more_slowly() {
    let t = CalibrationTable::appendix_b(SensitivityLevel::L2);
    let r = Matrix2::identity() * 50.0;
    let slow = InverseOptions {
        max_iterations: 50,
        tolerance_rad: 1e-9,
        king_passes: 200,
    };
    for (theta, az) in [(0.0, 0.0), (20.0, 30.0), (45.0, 200.0)] {
        let xy = simplified_xy(&t, &dir(theta, az)).unwrap();
        let fast = inverse(&t, xy, &r, &InverseOptions::default()).unwrap();
        let frozen =
            inverse_frozen_king(&t, xy, &r, &slow).unwrap_or_else(|e| panic!("{theta} {az}: {e}"));
        assert!(angle_deg(&fast.unit_n, &frozen.unit_n) < 1e-6);
        assert!(fast.iterations <= frozen.iterations, "{theta}");
    }
}

/// The inverse's covariance predicts its scatter: NEES of 2000 Table XIV noise draws has
/// mean 2 within the 3-sigma band of a chi-square with 2 degrees of freedom.
#[test]
fn inverse_covariance_is_consistent_with_table_xiv_noise() {
    let level = SensitivityLevel::L1;
    let t = CalibrationTable::appendix_b(level);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut normal = || rng.sample(StandardNormal);
    for (theta, az, intensity) in [(0.0, 0.0, 5000.0), (35.0, 120.0, 1500.0)] {
        let u = dir(theta, az);
        let xy = simplified_xy(&t, &u).unwrap();
        let mean = northstar_model::RawXyi {
            x: xy[0],
            y: xy[1],
            i: intensity,
        };
        let r = noise::xy_covariance_raw(level, &mean);
        let n = 2000;
        let mut nees = 0.0;
        for _ in 0..n {
            let s = noise::sample_xyi(level, &mean, 1.0, [normal(), normal(), normal()]);
            let los = inverse(&t, [s.x, s.y], &r, &InverseOptions::default()).unwrap();
            let e = los.tangent_basis.transpose() * (u - los.unit_n);
            nees += (e.transpose() * los.tangent_covariance.try_inverse().unwrap() * e).x;
        }
        let mean_nees = nees / f64::from(n);
        let band = 3.0 * 2.0 / f64::from(n).sqrt();
        assert!((mean_nees - 2.0).abs() < band, "{theta}: NEES {mean_nees}");
    }
}

#[test]
fn boresight_is_regular_and_its_covariance_matches_the_pinhole_scale() {
    let level = SensitivityLevel::L1;
    let t = CalibrationTable::appendix_b(level);
    let u = Vector3::z();
    let xy = simplified_xy(&t, &u).unwrap();
    let raw = northstar_model::RawXyi {
        x: xy[0],
        y: xy[1],
        i: 5000.0,
    };
    let r = noise::xy_covariance_raw(level, &raw);
    let los = inverse(&t, xy, &r, &InverseOptions::default()).unwrap();
    assert!(angle_deg(&los.unit_n, &u) < 1e-7);
    // Tangent basis orthonormal and perpendicular to the line of sight.
    let e = los.tangent_basis;
    assert!((e.transpose() * e - Matrix2::identity()).abs().max() < 1e-12);
    assert!((e.transpose() * los.unit_n).norm() < 1e-12);
    // sigma ~ sigma_X / (dX/dtheta): about 9.35 raw / ~16,000 raw/rad, i.e. ~0.03 deg
    // (SPEC.md section 3).
    let sigma_deg = los.tangent_covariance[(0, 0)].sqrt().to_degrees();
    assert!(sigma_deg > 0.02 && sigma_deg < 0.045, "{sigma_deg}");
}

//! Shared test fixtures: the case-study geometry (section VI.B, SPEC.md section 4), synthetic
//! lines of sight with known noise, a seeded normal generator (rand_distr), error metrics.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(
    clippy::cast_possible_truncation,
    clippy::indexing_slicing,
    clippy::unwrap_used
)]
#![allow(dead_code)]

use glsdc::{Geometry, LineOfSight, Observation, Pose, SensorMount, Target};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3, Vector6};
use nav_types::units::inches_to_metres;
use nav_types::Mrp;

/// Pin-hole H of Table XVI, level 1.
pub const H_LEVEL1: f64 = 17645.0;

pub fn inch3(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(
        inches_to_metres(x),
        inches_to_metres(y),
        inches_to_metres(z),
    )
}

/// Beacons of eqs 6.10-6.14.
pub fn case_study_beacons() -> [Vector3<f64>; 5] {
    [
        inch3(0.0, 0.0, -5.0),
        inch3(-2.5, 0.0, 0.0),
        inch3(2.5, 0.0, 0.0),
        inch3(0.0, 2.5, 0.0),
        inch3(0.0, -2.5, 0.0),
    ]
}

/// Two sensors at X_d = [±5 0 0] in, A_d = I (section VI.B), heads at `head_offset_m`.
pub fn case_study_geometry(head_offset_m: Vector3<f64>) -> Geometry {
    let s1 = SensorMount::new(
        inch3(5.0, 0.0, 0.0),
        Matrix3::identity(),
        head_offset_m,
        H_LEVEL1,
    )
    .unwrap();
    let s2 = SensorMount::new(
        inch3(-5.0, 0.0, 0.0),
        Matrix3::identity(),
        head_offset_m,
        H_LEVEL1,
    )
    .unwrap();
    Geometry::new(&[s1, s2], Target::new(&case_study_beacons()).unwrap()).unwrap()
}

/// The case-study GLSDC start: [0.1 0.1 0.1] in, σ = 0.
pub fn case_study_start() -> Pose {
    Pose::new(inch3(0.1, 0.1, 0.1), Mrp::identity())
}

/// An orthonormal tangent basis at the unit vector `u`.
pub fn tangent_basis(u: &Vector3<f64>) -> Matrix3x2<f64> {
    let a = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t1 = a.cross(u).normalize();
    let t2 = u.cross(&t1);
    Matrix3x2::from_columns(&[t1, t2])
}

/// True N-frame direction from sensor `s`'s head to beacon `b` at pose `truth`.
pub fn true_direction(g: &Geometry, truth: &Pose, s: usize, b: usize) -> Vector3<f64> {
    let m = &g.sensors[s];
    let rel = truth.beacon_in_chaser_m(&g.target.beacons_m[b]) - m.head_position_chaser_m();
    m.attitude_chaser_to_sensor * rel.normalize()
}

/// A measured line of sight: the true direction moved by `delta` (tangent coordinates in
/// the basis at the truth, radians) along the great circle; covariance `cov`.
pub fn perturbed_los(u: &Vector3<f64>, delta: [f64; 2], cov: Matrix2<f64>) -> LineOfSight {
    let t = tangent_basis(u);
    let d = t * nalgebra::Vector2::new(delta[0], delta[1]);
    let a = d.norm();
    let m = if a > 0.0 {
        *u * a.cos() + d * (a.sin() / a)
    } else {
        *u
    };
    // Carry the basis over to the measured direction (Gram-Schmidt, an O(angle) rotation).
    let t1 = (t.column(0) - m * m.dot(&t.column(0))).normalize();
    let t2 = m.cross(&t1);
    LineOfSight {
        unit_n: m,
        tangent_basis: Matrix3x2::from_columns(&[t1, t2]),
        tangent_covariance: cov,
        iterations: 0,
    }
}

/// Every sensor sees every beacon, noise from `noise` (standard normals), covariance `cov`.
pub fn observations(
    g: &Geometry,
    truth: &Pose,
    cov: Matrix2<f64>,
    mut noise: impl FnMut() -> [f64; 2],
) -> Vec<Observation> {
    let l = cov.cholesky().unwrap().l();
    let mut out = Vec::new();
    for s in 0..g.sensors.len() {
        for b in 0..g.target.beacons_m.len() {
            let n = noise();
            let d = l * nalgebra::Vector2::new(n[0], n[1]);
            out.push(Observation {
                sensor: s as u8,
                beacon: b as u8,
                los: perturbed_los(&true_direction(g, truth, s, b), [d[0], d[1]], cov),
            });
        }
    }
    out
}

#[path = "../../../../tests/support/normal.rs"]
mod normal;
// Not every test file of the crate draws normals.
#[allow(unused_imports)]
pub use normal::Normal;

/// Estimation error `[X̂ − X; δθ]` with `C_est = exp(−[δθ×]) C_true` (the covariance's
/// convention), exact up to 180°.
pub fn pose_error(est: &Pose, truth: &Pose) -> Vector6<f64> {
    let e = est.attitude.to_dcm() * truth.attitude.to_dcm().transpose();
    // (Eᵀ − E)/2 = sin φ [k×]
    let a = (e.transpose() - e) * 0.5;
    let s = Vector3::new(a[(2, 1)], a[(0, 2)], a[(1, 0)]);
    let phi = attitude_error_rad(est, truth);
    let sn = s.norm();
    let dtheta = if sn > 1e-300 {
        s * (phi / sn)
    } else {
        Vector3::zeros()
    };
    let dp = est.position_m - truth.position_m;
    Vector6::new(dp.x, dp.y, dp.z, dtheta.x, dtheta.y, dtheta.z)
}

/// Angle of the attitude error, radians.
pub fn attitude_error_rad(est: &Pose, truth: &Pose) -> f64 {
    let e = truth.attitude.to_dcm() * est.attitude.to_dcm().transpose();
    let c = ((e.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    c.acos()
}

/// Wilson-Hilferty quantile of chi-square with `k` dof at standard-normal quantile `z`.
pub fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Raw X, Y, I that the detailed model (eq 5.15) predicts for beacon `b` seen by sensor `s`
/// at pose `truth`, LED axis `led` (the same conventions as the feedback).
pub fn detailed_raw(
    g: &Geometry,
    table: &northstar_model::CalibrationTable,
    truth: &Pose,
    s: usize,
    b: usize,
    led: glsdc::LedAxis,
) -> Option<northstar_model::RawXyi> {
    let m = &g.sensors[s];
    let b_n = m.attitude_chaser_to_sensor
        * (truth.beacon_in_chaser_m(&g.target.beacons_m[b]) - m.position_m);
    let from_head = b_n - table.head_position_m();
    let axis_n = match led {
        glsdc::LedAxis::NFrameMinusZ => -Vector3::z(),
        glsdc::LedAxis::TowardSensor => -from_head,
        glsdc::LedAxis::TargetFrame(a) => {
            m.attitude_chaser_to_sensor * (truth.attitude.to_dcm().transpose() * a)
        }
    };
    let led = northstar_model::LedEmitter { power: 1.0, axis_n };
    northstar_model::forward_m(table, &b_n, &led).ok()
}

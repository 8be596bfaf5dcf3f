//! Propagation invariants: CW closed form against numerical integration of the CW ODE,
//! n = 0 constant velocity, closed-form attitude rotation, chaser-rotation kinematics.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use nav_filter::propagation::{
    attitude_error_stm, cw_process_noise, cw_stm, cw_stm_chaser, propagate_attitude,
    propagate_translation, rotation_dcm,
};
use nav_filter::{LvlhAxes, SignedAxis};
use nav_types::{skew, Quaternion};

/// The CW ODE in Hill axes: ẍ = 3n²x + 2nẏ, ÿ = −2nẋ, z̈ = −n²z.
fn cw_rhs(n: f64, x: &Vector6<f64>) -> Vector6<f64> {
    Vector6::new(
        x[3],
        x[4],
        x[5],
        3.0 * n * n * x[0] + 2.0 * n * x[4],
        -2.0 * n * x[3],
        -n * n * x[2],
    )
}

fn rk4(n: f64, x0: &Vector6<f64>, t: f64, steps: usize) -> Vector6<f64> {
    let h = t / steps as f64;
    let mut x = *x0;
    for _ in 0..steps {
        let k1 = cw_rhs(n, &x);
        let k2 = cw_rhs(n, &(x + k1 * (0.5 * h)));
        let k3 = cw_rhs(n, &(x + k2 * (0.5 * h)));
        let k4 = cw_rhs(n, &(x + k3 * h));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    x
}

#[test]
fn cw_closed_form_matches_numerical_integration() {
    // LEO mean motion over a quarter orbit and a short docking step.
    let n = 1.1e-3;
    let x0 = Vector6::new(3.0, -2.0, 1.5, 0.01, -0.02, 0.005);
    for &(t, steps) in &[(0.02, 4), (100.0, 1000), (1428.0, 20_000)] {
        let closed = cw_stm(n, t) * x0;
        let numeric = rk4(n, &x0, t, steps);
        let err = (closed - numeric).abs().max();
        assert!(err < 1e-9, "t = {t}: {err}");
    }
}

#[test]
fn cw_in_chaser_axes_matches_integration_in_lvlh() {
    // Chaser +Z along-track (a V-bar docking axis), +X radial.
    let axes = LvlhAxes {
        radial: SignedAxis::PlusX,
        along_track: SignedAxis::PlusZ,
    };
    let c = axes.chaser_to_lvlh().unwrap();
    let n = 1.1e-3;
    let (r_c, v_c) = (
        Vector3::new(0.2, -0.1, 4.0),
        Vector3::new(0.001, 0.0, -0.04),
    );
    let phi = cw_stm_chaser(n, 100.0, &c);
    let (r1, v1) = propagate_translation(&phi, &r_c, &v_c, &Vector3::zeros(), 100.0);
    let mut x_l = Vector6::zeros();
    x_l.fixed_rows_mut::<3>(0).copy_from(&(c * r_c));
    x_l.fixed_rows_mut::<3>(3).copy_from(&(c * v_c));
    let x_l = rk4(n, &x_l, 100.0, 2000);
    assert!((c.transpose() * x_l.fixed_rows::<3>(0) - r1).norm() < 1e-10);
    assert!((c.transpose() * x_l.fixed_rows::<3>(3) - v1).norm() < 1e-12);
}

#[test]
fn zero_mean_motion_is_exactly_constant_velocity() {
    for t in [0.02, 1.0, 1e4] {
        let phi = cw_stm(0.0, t);
        let mut cv = Matrix6::identity();
        cv.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(Matrix3::identity() * t));
        // Bit-for-bit: n = 0 takes the series branch whose leading terms are exact.
        assert_eq!(phi, cv, "t = {t}");
    }
    // A tiny n is within the expected O(n t) coupling of constant velocity, not singular.
    let d = cw_stm(1e-12, 10.0) - cw_stm(0.0, 10.0);
    assert!(d.abs().max() < 1e-10);
}

#[test]
fn cw_process_noise_at_n_zero_is_the_white_acceleration_model() {
    let (t, q) = (0.02_f64, 1e-8);
    let m = cw_process_noise(0.0, t, q, &Matrix3::identity());
    for i in 0..3 {
        assert!((m[(i, i)] - q * t * t * t / 3.0).abs() < 1e-25);
        assert!((m[(i, i + 3)] - q * t * t / 2.0).abs() < 1e-25);
        assert!((m[(i + 3, i + 3)] - q * t).abs() < 1e-22);
    }
    // With n > 0 it stays symmetric positive definite and close to the n = 0 value.
    let m1 = cw_process_noise(1.1e-3, t, q, &Matrix3::identity());
    assert!((m1 - m1.transpose()).abs().max() == 0.0 || (m1 - m1.transpose()).abs().max() < 1e-30);
    assert!(m1.cholesky().is_some());
    assert!((m1 - m).abs().max() < 1e-3 * q * t);
}

#[test]
fn constant_rate_attitude_matches_closed_form_rotation() {
    let w = Vector3::new(0.3, -0.2, 0.5).map(f64::to_radians);
    let q0 = Quaternion::from_axis_angle(&Vector3::new(1.0, 2.0, -1.0), 0.4);
    let dt = 0.02;
    let steps = 5000;
    let mut q = q0;
    for _ in 0..steps {
        q = propagate_attitude(&q, &w, &Vector3::zeros(), dt);
    }
    let t = dt * steps as f64;
    let closed = Quaternion::from_axis_angle(&w, w.norm() * t).compose(&q0);
    assert!((q.to_dcm() - closed.to_dcm()).abs().max() < 1e-12);
    // And that closed form solves Ċ = −[ω×] C: check against a finite difference.
    let h = 1e-4;
    let c_plus = Quaternion::from_axis_angle(&w, w.norm() * (t + h))
        .compose(&q0)
        .to_dcm();
    let c_minus = Quaternion::from_axis_angle(&w, w.norm() * (t - h))
        .compose(&q0)
        .to_dcm();
    let c_dot = (c_plus - c_minus) / (2.0 * h);
    assert!((c_dot + skew(&w) * closed.to_dcm()).abs().max() < 1e-9);
}

#[test]
fn chaser_rotation_kinematics() {
    // n = 0: the target moves on a straight line in the inertial frame and turns at a constant
    // body rate; the chaser turns at a constant body rate. In chaser axes:
    // r_C(t) = C_CI(t) (r0 + v0 t), C_TC(t) = C_TI(t) C_CI(t)ᵀ.
    let wc = Vector3::new(0.5, -1.0, 2.0).map(f64::to_radians);
    let wt = Vector3::new(-0.3, 0.2, 0.7).map(f64::to_radians);
    let (r0, v0) = (
        Vector3::new(0.1, 0.2, 3.0),
        Vector3::new(0.002, -0.001, -0.03),
    );
    let q0 = Quaternion::from_axis_angle(&Vector3::new(0.0, 1.0, 0.2), 0.3);
    let dt = 0.02;
    let phi = cw_stm(0.0, dt);
    let (mut r, mut v, mut q) = (r0, v0, q0);
    let steps = 3000;
    for _ in 0..steps {
        (r, v) = propagate_translation(&phi, &r, &v, &wc, dt);
        q = propagate_attitude(&q, &wt, &wc, dt);
    }
    let t = dt * steps as f64;
    let c_ci = rotation_dcm(&(wc * t));
    let c_ti = rotation_dcm(&(wt * t));
    assert!((r - c_ci * (r0 + v0 * t)).norm() < 1e-12);
    assert!((v - c_ci * v0).norm() < 1e-14);
    assert!(
        (q.to_dcm() - c_ti * q0.to_dcm() * c_ci.transpose())
            .abs()
            .max()
            < 1e-12
    );
}

#[test]
fn attitude_error_stm_solves_its_ode() {
    // δθ̇ = −[ω×] δθ + δω with constant δω: compare with RK4.
    let w = Vector3::new(0.2, 0.4, -0.1);
    let (d0, dw) = (
        Vector3::new(1e-3, -2e-3, 5e-4),
        Vector3::new(1e-4, 0.0, -3e-4),
    );
    let t = 5.0;
    let (ptt, ptw) = attitude_error_stm(&w, t);
    let closed = ptt * d0 + ptw * dw;
    let f = |d: &Vector3<f64>| -w.cross(d) + dw;
    let (mut d, h) = (d0, t / 5000.0);
    for _ in 0..5000 {
        let k1 = f(&d);
        let k2 = f(&(d + k1 * (0.5 * h)));
        let k3 = f(&(d + k2 * (0.5 * h)));
        let k4 = f(&(d + k3 * h));
        d += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    assert!((closed - d).norm() < 1e-14);
}

#[test]
fn rotation_vector_round_trip() {
    for phi in [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1e-9, -2e-9, 3e-9),
        Vector3::new(0.3, -0.2, 0.9),
        Vector3::new(0.0, 3.0, 0.0),
    ] {
        let back = (Quaternion::from_rotation_vector(&phi)).rotation_vector();
        assert!((back - phi).norm() < 1e-12, "{phi:?} -> {back:?}");
    }
}

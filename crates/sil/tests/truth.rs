//! Truth invariants: CW closed form against numerical integration, beacon geometry round
//! trip, attitude kinematics, visibility rules.

use nalgebra::Vector3;
use nav_types::units::inches_to_metres;
use nav_types::{Mrp, Quaternion, SensitivityLevel};
use sil::scenario::Scenario;
use sil::truth::*;
use std::path::PathBuf;

fn load(name: &str) -> Scenario {
    Scenario::from_file(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml")),
    )
    .unwrap()
}

fn rk4_cw(
    n: f64,
    r: Vector3<f64>,
    v: Vector3<f64>,
    t: f64,
    steps: usize,
) -> (Vector3<f64>, Vector3<f64>) {
    let h = t / steps as f64;
    let (mut r, mut v) = (r, v);
    for _ in 0..steps {
        let a1 = cw_acceleration(n, &r, &v);
        let (r2, v2) = (r + v * (0.5 * h), v + a1 * (0.5 * h));
        let a2 = cw_acceleration(n, &r2, &v2);
        let (r3, v3) = (r + v2 * (0.5 * h), v + a2 * (0.5 * h));
        let a3 = cw_acceleration(n, &r3, &v3);
        let (r4, v4) = (r + v3 * h, v + a3 * h);
        let a4 = cw_acceleration(n, &r4, &v4);
        r += (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
        v += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
    }
    (r, v)
}

#[test]
fn cw_closed_form_matches_integration() {
    let n = 0.0011;
    let r0 = Vector3::new(10.0, -50.0, 3.0);
    let v0 = Vector3::new(0.01, 0.02, -0.005);
    for t in [10.0, 600.0, 3000.0, 6000.0] {
        let (rc, vc) = cw_propagate(n, &r0, &v0, t);
        let (ri, vi) = rk4_cw(n, r0, v0, t, 20_000);
        assert!(
            (rc - ri).norm() < 1e-8 * (1.0 + rc.norm()),
            "t={t}: {rc} vs {ri}"
        );
        assert!((vc - vi).norm() < 1e-10 * (1.0 + vc.norm()), "t={t}");
    }
    // t = 0 is the identity.
    let (r, v) = cw_propagate(n, &r0, &v0, 0.0);
    assert!((r - r0).norm() < 1e-15 && (v - v0).norm() < 1e-15);
}

#[test]
fn cw_targeting_reaches_the_target() {
    let n = 0.0011;
    let r0 = Vector3::new(0.05, 6.0, 0.02);
    let rt = Vector3::new(0.0, 0.3, 0.0);
    let v0 = cw_target_velocity(n, &r0, &rt, 600.0).unwrap();
    let (r, _) = cw_propagate(n, &r0, &v0, 600.0);
    assert!((r - rt).norm() < 1e-10, "{r}");
    assert!(cw_targeting_singular(n, 2.0 * std::f64::consts::PI / n));
    assert!(!cw_targeting_singular(n, 600.0));
}

#[test]
fn docking_scenario_arrives_at_contact_along_the_boresight() {
    let s = load("docking");
    let truth = Truth::new(&s, &InitialOffsets::default()).unwrap();
    let start = truth.state(0.0);
    let end = truth.state(s.duration_s);
    // Hill +Y maps onto chaser +Z (and Hill +Z onto chaser -Y).
    assert!(
        (start.position_m - Vector3::new(0.05, -0.02, 6.0)).norm() < 1e-9,
        "{}",
        start.position_m
    );
    assert!(
        (end.position_m - Vector3::new(0.0, 0.0, 0.30)).norm() < 1e-9,
        "{}",
        end.position_m
    );
    // Approaching: closing speed at contact a few cm/s at most.
    assert!(
        end.velocity_m_s.z < 0.0 && end.velocity_m_s.norm() < 0.05,
        "{}",
        end.velocity_m_s
    );
    // Every beacon is seen by both sensors throughout the last metre.
    let mut view = Vec::new();
    let mut t = 0.0;
    while t <= s.duration_s {
        let st = truth.state(t);
        if st.range_m() <= 1.0 {
            for i in 0..2 {
                truth.beacons_in_view(i, &st, &mut view);
                assert_eq!(view.len(), 5, "sensor {i} at t={t}, range {}", st.range_m());
            }
        }
        t += 1.0;
    }
}

#[test]
fn case_study_profile_holds_then_recedes() {
    let s = load("case-study");
    let truth = Truth::new(&s, &InitialOffsets::default()).unwrap();
    let r_in = |t: f64| nav_types::units::metres_to_inches(truth.state(t).range_m());
    assert!((r_in(0.0) - 10.0).abs() < 1e-9);
    assert!((r_in(200.0) - 10.0).abs() < 1e-9);
    assert!((r_in(500.0) - 160.0).abs() < 1e-9); // 15 baselines + 1 near the dissertation's 500 s end
    assert!((r_in(800.0) - 310.0).abs() < 1e-9);
    assert!((truth.state(300.0).velocity_m_s.z - inches_to_metres(0.5)).abs() < 1e-15);
    assert_eq!(truth.state(100.0).velocity_m_s, Vector3::zeros());
}

#[test]
fn beacon_geometry_round_trips() {
    // X_r recovered from any beacon seen in any sensor's N frame (inverse of eq 6.2 / 6.1).
    let mut s = load("docking");
    s.sensors[0].attitude_mrp = [0.05, -0.1, 0.02];
    let truth = Truth::new(&s, &InitialOffsets::default()).unwrap();
    let mut view = Vec::new();
    for t in [0.0, 200.0, 550.0, 600.0] {
        let st = truth.state(t);
        let c = st.attitude.to_dcm();
        for (i, sensor) in truth.sensors.iter().enumerate() {
            truth.beacons_in_view(i, &st, &mut view);
            assert!(!view.is_empty());
            for b in &view {
                let beacon = truth
                    .beacons
                    .iter()
                    .find(|g| g.frequency == b.frequency)
                    .unwrap();
                let p_chaser = sensor.attitude.transpose() * b.position_n_m + sensor.position_m;
                let x_r = p_chaser - c.transpose() * beacon.position_m;
                assert!((x_r - st.position_m).norm() < 1e-12, "t={t}");
                // The LED axis is a unit vector and rotates with the target.
                assert!((b.led.axis_n.norm() - 1.0).abs() < 1e-12);
                let back = c * sensor.attitude.transpose() * b.led.axis_n;
                assert!((back - beacon.led_axis).norm() < 1e-12);
            }
        }
    }
}

#[test]
fn visibility_respects_fov_and_led_direction() {
    let mut s = load("docking");
    s.target_attitude = sil::scenario::AttitudeMotionConfig::Fixed { mrp: [0.0; 3] };
    let mut truth = Truth::new(&s, &InitialOffsets::default()).unwrap();
    let mut view = Vec::new();
    let mut st = truth.state(s.duration_s);
    truth.beacons_in_view(0, &st, &mut view);
    assert_eq!(view.len(), 5);
    // Target turned 180 deg about Y: every LED faces away.
    st.attitude = Mrp::from_quaternion(&Quaternion::from_axis_angle(
        &Vector3::y(),
        std::f64::consts::PI,
    ));
    st.position_m = Vector3::new(0.0, 0.0, 0.6);
    truth.beacons_in_view(0, &st, &mut view);
    assert!(view.is_empty());
    // Target beside the sensor: beyond 60 deg off boresight.
    st.attitude = Mrp::identity();
    st.position_m = Vector3::new(2.0, 0.0, 0.3);
    truth.beacons_in_view(0, &st, &mut view);
    assert!(view.is_empty(), "{view:?}");
    // Target behind the sensor (LEDs pointing back at it).
    for b in &mut truth.beacons {
        b.led_axis = Vector3::z();
    }
    st.position_m = Vector3::new(0.0, 0.0, -0.5);
    truth.beacons_in_view(0, &st, &mut view);
    assert!(view.is_empty());
}

#[test]
fn held_intensity_power_round_trips() {
    for level in SensitivityLevel::ALL {
        for r in [0.1, 0.254, 2.0] {
            let p = power_for_intensity(5000.0, r, level);
            assert!(p > 0.0);
            assert!((intensity_for_power(p, r, level) - 5000.0).abs() < 1e-6);
        }
    }
    // Far field: intensity falls as 1 / r^2 (eq 5.1), so the held power grows as r^2.
    let (p1, p2) = (
        power_for_intensity(5000.0, 2.0, SensitivityLevel::L1),
        power_for_intensity(5000.0, 4.0, SensitivityLevel::L1),
    );
    assert!((p2 / p1 - 4.0).abs() < 0.01, "{}", p2 / p1);
    // The level's I_scale (eq B.4) sets the ratio between levels: 6.213 / 3.608.
    let (a, b) = (
        intensity_per_unit_power(2.0, SensitivityLevel::L1),
        intensity_per_unit_power(2.0, SensitivityLevel::L4),
    );
    assert!(a > b);
}

#[test]
fn constant_rate_attitude_obeys_kinematics_and_matches_isotropic_tumbling() {
    let q0 = Mrp(Vector3::new(0.1, -0.2, 0.05)).to_quaternion();
    let w = Vector3::new(0.02, -0.01, 0.05);
    let motion = AttitudeMotion::ConstantRate { q0, rate_rad_s: w };
    // Isotropic body: Euler's equations keep ω constant, so RK4 reproduces the closed form.
    let (mut q, mut wi) = (q0, w);
    let dt = 0.02;
    for _ in 0..5000 {
        (q, wi) = tumble_step(&q, &wi, &Vector3::new(2.0, 2.0, 2.0), dt);
    }
    let (qc, _) = motion.state(100.0);
    assert!((q.to_dcm() - qc.to_dcm()).abs().max() < 1e-9);
    assert!((wi - w).norm() < 1e-15);
    // Ċ = −[ω×]C by finite differences.
    let h = 1e-4;
    let c1 = motion.state(10.0 + h).0.to_dcm();
    let c0 = motion.state(10.0 - h).0.to_dcm();
    let c = motion.state(10.0).0.to_dcm();
    let cdot = (c1 - c0) / (2.0 * h);
    assert!((cdot + nav_types::skew(&w) * c).abs().max() < 1e-8);
}

#[test]
fn tumbling_conserves_energy_and_momentum() {
    let j = Vector3::new(1.0, 1.4, 2.0);
    let w0 = Vector3::new(0.4f64, -0.3, 2.0).map(f64::to_radians);
    let (mut q, mut w) = (Quaternion::identity(), w0);
    let energy = |w: &Vector3<f64>| w.component_mul(&j).dot(w);
    // Angular momentum in the chaser (inertial) frame: Cᵀ J ω.
    let momentum = |q: &Quaternion, w: &Vector3<f64>| q.to_dcm().transpose() * j.component_mul(w);
    let (e0, h0) = (energy(&w), momentum(&q, &w));
    for _ in 0..15_000 {
        (q, w) = tumble_step(&q, &w, &j, 0.02);
    }
    assert!((energy(&w) - e0).abs() < 1e-10 * e0);
    assert!((momentum(&q, &w) - h0).norm() < 1e-9 * h0.norm());
    // And it really tumbles: ω moved in the body frame.
    assert!((w - w0).norm() > 1e-3);
}

#[test]
fn attitude_error_is_the_rotation_angle() {
    let t = Mrp(Vector3::new(0.1, 0.2, -0.1));
    let d = Quaternion::from_axis_angle(&Vector3::new(1.0, 1.0, 0.0), 2f64.to_radians());
    let e = Mrp::from_quaternion(&d.compose(&t.to_quaternion()));
    let v = attitude_error_vector_rad(&t, &e);
    assert!((v.norm() - 2f64.to_radians()).abs() < 1e-12);
    assert!((v.normalize() - Vector3::new(1.0, 1.0, 0.0).normalize()).norm() < 1e-9);
}

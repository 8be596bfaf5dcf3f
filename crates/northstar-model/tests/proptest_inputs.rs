//! Random finite and non-finite inputs never panic and never give NaN in an `Ok`.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::unwrap_used)]

use nalgebra::{Matrix2, Vector3};
use northstar_model::{
    forward_in, inverse, noise, simplified_xy, CalibrationTable, InverseOptions, LedEmitter,
    RawXyi, SensitivityLevel,
};
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1.0e5f64..1.0e5,
        2 => -40.0f64..40.0,
        1 => proptest::num::f64::ANY,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(0.0),
    ]
}

fn level() -> impl Strategy<Value = SensitivityLevel> {
    (1u8..=4).prop_map(|n| SensitivityLevel::from_number(n).unwrap())
}

proptest! {
    #[test]
    fn forward_never_panics_or_returns_nan(
        lv in level(), x in any_f64(), y in any_f64(), z in any_f64(),
        p in any_f64(), ax in any_f64(), ay in any_f64(), az in any_f64(),
    ) {
        let t = CalibrationTable::appendix_b(lv);
        let led = LedEmitter { power: p, axis_n: Vector3::new(ax, ay, az) };
        if let Ok(raw) = forward_in(&t, &Vector3::new(x, y, z), &led) {
            prop_assert!(raw.x.is_finite() && raw.y.is_finite() && raw.i.is_finite());
            prop_assert!(raw.i >= 0.0);
        }
        if let Ok(xy) = simplified_xy(&t, &Vector3::new(x, y, z)) {
            prop_assert!(xy[0].is_finite() && xy[1].is_finite());
        }
    }

    #[test]
    fn inverse_never_panics_or_returns_nan(
        lv in level(), x in any_f64(), y in any_f64(),
        r11 in any_f64(), r12 in any_f64(), r22 in any_f64(),
        iters in 0u8..30, passes in 0u8..5, tol in any_f64(),
    ) {
        let t = CalibrationTable::appendix_b(lv);
        let r = Matrix2::new(r11, r12, r12, r22);
        let opts = InverseOptions { max_iterations: iters, king_passes: passes, tolerance_rad: tol };
        for o in [opts, InverseOptions::default()] {
            if let Ok(los) = inverse(&t, [x, y], &r, &o) {
                prop_assert!((los.unit_n.norm() - 1.0).abs() < 1e-9);
                prop_assert!(los.tangent_basis.iter().all(|v| v.is_finite()));
                prop_assert!(los.tangent_covariance.iter().all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn inverse_recovers_random_directions_in_the_fov(
        lv in level(), theta in 0.0f64..55.0, az in 0.0f64..360.0,
    ) {
        let t = CalibrationTable::appendix_b(lv);
        let (th, a) = (theta.to_radians(), az.to_radians());
        let u = Vector3::new(th.sin() * a.cos(), th.sin() * a.sin(), th.cos());
        let xy = simplified_xy(&t, &u).unwrap();
        let los = inverse(&t, xy, &(Matrix2::identity() * 100.0), &InverseOptions::default()).unwrap();
        prop_assert!((los.unit_n - u).norm() < 1e-7);
        let c = los.tangent_covariance;
        prop_assert!(c[(0, 0)] > 0.0 && c.determinant() > 0.0);
    }

    #[test]
    fn noise_functions_are_always_finite(
        lv in level(), x in any_f64(), y in any_f64(), i in any_f64(),
        n0 in any_f64(), n1 in any_f64(), n2 in any_f64(), s in any_f64(),
    ) {
        let raw = RawXyi { x, y, i };
        prop_assert!(noise::xyi_covariance_raw(lv, &raw).iter().all(|v| v.is_finite()));
        prop_assert!(noise::intensity_sigma_raw(lv, i).is_finite());
        prop_assert!(noise::power_cycle_bias_covariance_raw(i).iter().all(|v| v.is_finite()));
        let fin = |v: f64| if v.is_finite() { v.clamp(-3e4, 3e4) } else { 0.0 };
        let mean = RawXyi { x: fin(x), y: fin(y), i: 1000.0 };
        let smp = noise::sample_xyi(lv, &mean, s, [n0, n1, n2]);
        if [n0, n1, n2, s].iter().all(|v| v.is_finite() && v.abs() < 1e6) {
            prop_assert!(smp.x.is_finite() && smp.y.is_finite() && smp.i.is_finite());
        }
    }

    #[test]
    fn validate_never_panics(idx in 0usize..8, v in any_f64()) {
        let mut t = CalibrationTable::appendix_b(SensitivityLevel::L1);
        match idx {
            0 => t.epsilon[1] = v,
            1 => t.s_i[2] = v,
            2 => t.g[3] = v,
            3 => t.phi_rad[0] = v,
            4 => t.beta[4] = v,
            5 => t.cell_position_in[1][2] = v,
            6 => t.o = v,
            _ => t.i_scale = v,
        }
        let _ = t.validate();
    }
}

//! Chapter III optics of the cosine-type coarse sun sensor.
//!
//! - Cosine cells and pairs, eqs 3.1-3.10 ([`cosine_cell_signal`], [`cosine_pair_signals`],
//!   [`cosine_pair_angle_rad`], [`cosine_pair_error_rad`]).
//! - Fresnel transmission for randomly polarised light, eqs 3.11-3.12
//!   ([`fresnel_transmission`]).
//! - King's incidence-angle polynomial, eqs 3.13-3.14, angle in DEGREES
//!   ([`king_polynomial`], [`incidence_angle_deg`]).
//! - The four-cell pyramid, eqs 3.16-3.26 ([`pyramid_normals`], [`pyramid_signals`],
//!   [`pyramid_estimate`]).
//! - The N-cell iterative correction of the incidence-angle effect, eqs 3.27-3.33
//!   ([`iterative_correction_step`]).
//! - The near-field cell model, eqs 3.34-3.39, and the LED radiation profile of eq 3.38
//!   ([`near_field_pair_error_rad`], [`led_relative_power`]).
//!
//! Eqs 3.22-3.23 are garbled in the seed (eq 3.22 mixes up `sin(phi)` and `cos(phi)` and
//! inverts the pair ratio; eq 3.23 divides by `sin(theta)` where the cosine model gives
//! `4 cos(alpha) cos(theta)`). [`pyramid_estimate`] is the exact inversion of the cosine
//! model of eqs 3.16-3.20 instead, which reduces to eq 3.21 for `phi` and, like eq 3.8, has
//! zero error while all four cells are lit.

use nalgebra::Vector3;
use nav_types::Real;

/// Eq 3.2 with eq 3.9: `I = k P0 n.b`, zero when the cell faces away (`n.b <= 0`).
pub fn cosine_cell_signal(k: f64, p0: f64, n: &Vector3<f64>, b_hat: &Vector3<f64>) -> f64 {
    let c = n.dot(b_hat);
    if c > 0.0 {
        k * p0 * c
    } else {
        0.0
    }
}

/// Eq 3.7 with eq 3.9: the two signals of a cosine pair inclined at `+-alpha` from the
/// boresight, light at `theta` off boresight in the pair's plane.
pub fn cosine_pair_signals(alpha_rad: f64, theta_rad: f64, k: [f64; 2], p0: f64) -> [f64; 2] {
    let b = Vector3::new(libm::sin(theta_rad), 0.0, libm::cos(theta_rad));
    let (sa, ca) = (libm::sin(alpha_rad), libm::cos(alpha_rad));
    [
        cosine_cell_signal(k[0], p0, &Vector3::new(-sa, 0.0, ca), &b),
        cosine_cell_signal(k[1], p0, &Vector3::new(sa, 0.0, ca), &b),
    ]
}

/// Eq 3.8: the pair's estimate of `theta` from its two signals (`None` if both are dark or
/// the input is not finite).
pub fn cosine_pair_angle_rad(i: [f64; 2], k: [f64; 2], alpha_rad: f64) -> Option<f64> {
    let den = i[0] * k[0] + i[1] * k[1];
    if !(den.abs() > 0.0) || !den.is_finite() {
        return None;
    }
    let ratio = (i[1] * k[0] - i[0] * k[1]) / den;
    let t = libm::atan(ratio / libm::tan(alpha_rad));
    t.is_finite().then_some(t)
}

/// Eq 3.10: `e = theta_bar - theta` of the ideal pair (unit gains, `P0 = 1`).
pub fn cosine_pair_error_rad(alpha_rad: f64, theta_rad: f64) -> Option<f64> {
    let i = cosine_pair_signals(alpha_rad, theta_rad, [1.0, 1.0], 1.0);
    cosine_pair_angle_rad(i, [1.0, 1.0], alpha_rad).map(|t| t - theta_rad)
}

/// Eqs 3.11-3.12: fraction of randomly polarised light transmitted through an interface
/// from index `n1` to `n2` at incidence `theta_i_rad` (0 for total internal reflection or
/// grazing incidence).
pub fn fresnel_transmission(theta_i_rad: f64, n1: f64, n2: f64) -> f64 {
    let sin_t = libm::sin(theta_i_rad) * n1 / n2; // eq 3.12 (Snell)
    if !(sin_t.abs() < 1.0 && n1 > 0.0 && n2 > 0.0) {
        return 0.0;
    }
    let cos_i = libm::cos(theta_i_rad);
    if cos_i <= 0.0 {
        return 0.0;
    }
    let cos_t = libm::sqrt(1.0 - sin_t * sin_t);
    let rs = (n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t);
    let rp = (n2 * cos_i - n1 * cos_t) / (n1 * cos_t + n2 * cos_i);
    1.0 - 0.5 * (rs * rs + rp * rp) // eq 3.11, random polarisation: 1/2 each
}

/// Eq 3.13: King's incidence-angle modifier `sum beta_n theta^n`, `theta` in DEGREES
/// (Table XXII's `beta_5 ~ 1e-9` only makes sense so).
pub fn king_polynomial<T: Real>(beta: &[T; 6], theta_deg: T) -> T {
    // Horner form.
    beta.iter()
        .rev()
        .fold(T::zero(), |acc, b| acc * theta_deg + *b)
}

/// Derivative of eq 3.13 with respect to `theta_deg` (per degree).
pub fn king_derivative<T: Real>(beta: &[T; 6], theta_deg: T) -> T {
    let t = theta_deg;
    let k = |n: f64| T::of(n);
    beta[1]
        + t * (k(2.0) * beta[2]
            + t * (k(3.0) * beta[3] + t * (k(4.0) * beta[4] + t * k(5.0) * beta[5])))
}

/// Eq 3.14: the incidence angle `acos(n.b)` in degrees (input need not be normalised;
/// `None` for a zero or non-finite vector).
pub fn incidence_angle_deg(n: &Vector3<f64>, b: &Vector3<f64>) -> Option<f64> {
    let den = n.norm() * b.norm();
    if !(den > 0.0) || !den.is_finite() {
        return None;
    }
    Some(libm::acos((n.dot(b) / den).clamp(-1.0, 1.0)).to_degrees())
}

/// Eq 3.38: relative radiant intensity of the Vishay VSML4710 LED at `gamma_deg` off its
/// axis. The quartic turns negative near 79 deg and is meaningless beyond; this returns
/// `max(0, poly)` for `|gamma| < 90` and 0 behind the LED (documented in docs/model.md).
pub fn led_relative_power<T: Real>(gamma_deg: T) -> T {
    let k = |c: f64| T::of(c);
    let g = gamma_deg.abs();
    if !(g < k(90.0)) {
        return T::zero();
    }
    let p = k(1.0) + g * (k(-1.6e-3) + g * (k(5e-5) + g * (k(-4e-6) + g * k(2e-8))));
    if p > T::zero() {
        p
    } else {
        T::zero()
    }
}

/// How a cell's signal departs from the pure cosine law (the `P_T` of eq 3.15/3.29).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Transmission {
    /// The ideal cosine cell, `P_T = 1`.
    Ideal,
    /// Fresnel transmission, eq 3.11, from index `n1` to `n2` (random polarisation).
    Fresnel {
        /// Index of the outer medium (air: 1.0).
        n1: f64,
        /// Index of the cell cover (glass: 1.5).
        n2: f64,
    },
    /// King's empirical polynomial, eq 3.13, angle in degrees.
    King([f64; 6]),
}

impl Transmission {
    /// `P_T` at the incidence whose cosine is `cos_incidence` (eq 3.14).
    pub fn factor(&self, cos_incidence: f64) -> f64 {
        let c = cos_incidence.clamp(-1.0, 1.0);
        match self {
            Self::Ideal => 1.0,
            Self::Fresnel { n1, n2 } => fresnel_transmission(libm::acos(c), *n1, *n2),
            Self::King(beta) => king_polynomial(beta, libm::acos(c).to_degrees()),
        }
    }
}

/// Eqs 3.16-3.19: the unit normals of the four-cell pyramid, cells tilted `alpha` from the
/// boresight toward -X, -Y, +X, +Y.
pub fn pyramid_normals(alpha_rad: f64) -> [Vector3<f64>; 4] {
    let (s, c) = (libm::sin(alpha_rad), libm::cos(alpha_rad));
    [
        Vector3::new(-s, 0.0, c),
        Vector3::new(0.0, -s, c),
        Vector3::new(s, 0.0, c),
        Vector3::new(0.0, s, c),
    ]
}

/// Eq 3.20: the light vector of power `p0` at `theta` off the boresight, azimuth `phi`.
pub fn light_vector(theta_rad: f64, phi_rad: f64, p0: f64) -> Vector3<f64> {
    Vector3::new(
        libm::sin(theta_rad) * libm::cos(phi_rad),
        libm::sin(theta_rad) * libm::sin(phi_rad),
        libm::cos(theta_rad),
    ) * p0
}

/// Eqs 3.15-3.19 with eq 3.9: the signals `I_i = k_i P_T(n_i, b) n_i.b` of the four
/// pyramid cells for the light vector `b` (magnitude `P0`).
pub fn pyramid_signals(
    alpha_rad: f64,
    k: [f64; 4],
    b: &Vector3<f64>,
    transmission: &Transmission,
) -> [f64; 4] {
    let p0 = b.norm();
    if !(p0 > 0.0) || !p0.is_finite() {
        return [0.0; 4];
    }
    let b_hat = b / p0;
    let normals = pyramid_normals(alpha_rad);
    let mut signals = k;
    for (signal, n) in signals.iter_mut().zip(&normals) {
        let c = n.dot(&b_hat);
        *signal = if c > 0.0 {
            *signal * p0 * transmission.factor(c) * c
        } else {
            0.0
        };
    }
    signals
}

/// The pyramid's estimate of the light direction and power (eqs 3.21-3.23).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PyramidEstimate {
    /// Angle off the boresight, radians.
    pub theta_rad: f64,
    /// Azimuth from +X, radians (eq 3.21).
    pub phi_rad: f64,
    /// Light power `P0`.
    pub p0: f64,
}

/// Eqs 3.21-3.23 (see the module doc for the form used): the cosine-model inversion of the
/// four pyramid signals. `None` for non-finite input or no light.
pub fn pyramid_estimate(i: [f64; 4], k: [f64; 4], alpha_rad: f64) -> Option<PyramidEstimate> {
    if !(i.iter().chain(k.iter()).all(|v| v.is_finite()) && k.iter().all(|v| *v != 0.0)) {
        return None;
    }
    let q = [i[0] / k[0], i[1] / k[1], i[2] / k[2], i[3] / k[3]];
    // Cosine model: q3 - q1 = 2 P0 sin(a) sin(t) cos(p), q4 - q2 = 2 P0 sin(a) sin(t) sin(p),
    // q1 + q2 + q3 + q4 = 4 P0 cos(a) cos(t).
    let cx = q[2] - q[0];
    let cy = q[3] - q[1];
    let p0_sin = libm::sqrt(cx * cx + cy * cy) / (2.0 * libm::sin(alpha_rad));
    let p0_cos = (q[0] + q[1] + q[2] + q[3]) / (4.0 * libm::cos(alpha_rad));
    if !(p0_cos > 0.0) {
        return None;
    }
    let est = PyramidEstimate {
        theta_rad: libm::atan2(p0_sin, p0_cos),
        phi_rad: libm::atan2(cy, cx), // eq 3.21
        p0: libm::sqrt(p0_sin * p0_sin + p0_cos * p0_cos),
    };
    (est.theta_rad.is_finite() && est.phi_rad.is_finite() && est.p0.is_finite()).then_some(est)
}

/// One step of eq 3.32: `b_{k+1} = (S F F S^T)^-1 S F I` with `F` evaluated at `b_k`
/// (eq 3.29), or at zero incidence for the first step (`b_k = None`, eq 3.33). `s` holds the
/// columns `s_i = k_i n_i` of `S` (eq 3.30), `i` the signals (eq 3.28). Dark cells
/// (`I_i <= 0`, eq 3.9) carry no information about `b` and are left out of the normal
/// equations. `None` if fewer than three independent cells are lit.
pub fn iterative_correction_step<const N: usize>(
    s: &[Vector3<f64>; N],
    i: &[f64; N],
    transmission: &Transmission,
    b_k: Option<&Vector3<f64>>,
) -> Option<Vector3<f64>> {
    let b_hat = match b_k {
        Some(b) => {
            let n = b.norm();
            if !(n > 0.0) || !n.is_finite() {
                return None;
            }
            Some(b / n)
        }
        None => None,
    };
    let mut normal = nalgebra::Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (s_i, &i_i) in s.iter().zip(i.iter()) {
        if !(i_i > 0.0) || !i_i.is_finite() {
            continue;
        }
        let len = s_i.norm();
        if !(len > 0.0) {
            continue;
        }
        let f = match b_hat {
            Some(bh) => transmission.factor(s_i.dot(&bh) / len),
            None => transmission.factor(1.0), // eq 3.33
        };
        let row = s_i * f; // column i of S F
        normal += row * row.transpose();
        rhs += row * i_i;
    }
    let b = normal.try_inverse()? * rhs;
    b.iter().all(|v| v.is_finite()).then_some(b)
}

/// The near-field effect studied (section III.A.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NearFieldEffect {
    /// Case 1, eq 3.36: unequal incidence angle at the two cells, `I_i = P0 S_i.r_i`.
    UnequalIncidence,
    /// Case 2, eq 3.37: unequal power, `I_i = P0 / r_i^2 S_i.b`.
    UnequalPower,
    /// Case 3, eq 3.39: the LED profile of eq 3.38, `I_i = P0_i S_i.b`, the LED axis
    /// parallel with the sensor normal (pointing back at the board).
    LedProfile,
    /// All of them, eq 3.34: `I_i = P0_i P_T(n_i, r_i) S_i.r_i / r_i^2`.
    Combined(Transmission),
}

/// Eq 3.10 for the cosine pair of Figs 2 and 13 in the near field (eqs 3.34-3.39): the
/// error of eq 3.8's estimate for a light at `theta` off the boresight and `range_d` (in
/// units of the cell spacing D, Fig 13) from the pair's centre. `None` if the light is
/// inside the sensor or both cells are dark.
pub fn near_field_pair_error_rad(
    effect: NearFieldEffect,
    alpha_rad: f64,
    theta_rad: f64,
    range_d: f64,
) -> Option<f64> {
    if !(range_d > 1.0 && range_d.is_finite() && theta_rad.is_finite() && alpha_rad.is_finite()) {
        return None;
    }
    let (sa, ca) = (libm::sin(alpha_rad), libm::cos(alpha_rad));
    let normals = [Vector3::new(-sa, 0.0, ca), Vector3::new(sa, 0.0, ca)];
    // Cell centres at -D/2 and +D/2 along x (Fig 13, D = 1).
    let centres = [Vector3::new(-0.5, 0.0, 0.0), Vector3::new(0.5, 0.0, 0.0)];
    let b_hat = Vector3::new(libm::sin(theta_rad), 0.0, libm::cos(theta_rad));
    let light = b_hat * range_d;
    let led_axis = Vector3::new(0.0, 0.0, -1.0);
    let mut sig = [0.0; 2];
    for ((s, centre), n) in sig.iter_mut().zip(&centres).zip(&normals) {
        let r_vec = light - centre; // eq 3.35
        let r = r_vec.norm();
        let r_hat = r_vec / r;
        let gamma_deg = libm::acos((-r_hat).dot(&led_axis).clamp(-1.0, 1.0)).to_degrees();
        *s = match effect {
            NearFieldEffect::UnequalIncidence => cosine_cell_signal(1.0, 1.0, n, &r_hat),
            // Scale by range_d^2 so the signals stay O(1); eq 3.8 uses only their ratio.
            NearFieldEffect::UnequalPower => {
                cosine_cell_signal(1.0, 1.0, n, &b_hat) * (range_d * range_d) / (r * r)
            }
            NearFieldEffect::LedProfile => {
                cosine_cell_signal(1.0, led_relative_power(gamma_deg), n, &b_hat)
            }
            NearFieldEffect::Combined(t) => {
                let cos_i = n.dot(&r_hat);
                cosine_cell_signal(1.0, led_relative_power(gamma_deg), n, &r_hat)
                    * t.factor(cos_i)
                    * (range_d * range_d)
                    / (r * r)
            }
        };
    }
    cosine_pair_angle_rad(sig, [1.0, 1.0], alpha_rad).map(|t| t - theta_rad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresnel_air_glass_normal_incidence_is_about_96_percent() {
        let t = fresnel_transmission(0.0, 1.0, 1.5);
        assert!((t - 0.96).abs() < 0.001, "{t}");
        // "fairly stable out to about 30 deg", then falls off, zero at grazing.
        assert!((fresnel_transmission(30f64.to_radians(), 1.0, 1.5) - t).abs() < 0.01);
        assert!(fresnel_transmission(80f64.to_radians(), 1.0, 1.5) < 0.7);
        // Total internal reflection from glass to air beyond ~41.8 deg.
        assert_eq!(fresnel_transmission(50f64.to_radians(), 1.5, 1.0), 0.0);
    }

    #[test]
    fn ideal_pair_is_exact_inside_60_deg_and_wrong_beyond() {
        let alpha = 30f64.to_radians();
        for deg in -59..=59 {
            let e = cosine_pair_error_rad(alpha, f64::from(deg).to_radians()).unwrap();
            assert!(e.abs() < 1e-12, "{deg}: {e}");
        }
        for deg in [62, 70, 80, -65, -85] {
            let e = cosine_pair_error_rad(alpha, f64::from(deg).to_radians()).unwrap();
            assert!(e.abs() > 1e-3, "{deg}: {e}");
        }
    }

    #[test]
    fn king_and_led_profiles_have_the_documented_shape() {
        let beta = [1.0, -0.003262, 3.408e-4, -1.317e-5, 2.457e-7, -1.777e-9];
        assert_eq!(king_polynomial(&beta, 0.0), 1.0);
        // Fig 54: close to 1 out to ~60 deg, then falling toward 0 near grazing.
        assert!((king_polynomial(&beta, 30.0_f64) - 1.0).abs() < 0.03);
        assert!(king_polynomial(&beta, 85.0) < 0.1);
        // Eq 3.38: half power near 60 deg.
        assert_eq!(led_relative_power(0.0), 1.0);
        assert!((led_relative_power(60.0_f64) - 0.5).abs() < 0.05);
        assert_eq!(led_relative_power(85.0), 0.0);
        assert_eq!(led_relative_power(f64::NAN), 0.0);
        assert_eq!(led_relative_power(120.0), 0.0);
    }

    const ALPHA: f64 = 30.0 * core::f64::consts::PI / 180.0;
    const AIR_GLASS: Transmission = Transmission::Fresnel { n1: 1.0, n2: 1.5 };

    fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        libm::atan2(a.cross(b).norm(), a.dot(b))
    }

    #[test]
    fn pyramid_is_exact_under_the_cosine_model_and_biased_by_fresnel() {
        let mut worst_fresnel: f64 = 0.0;
        for t_deg in [0.0, 10.0, 25.0, 40.0, 55.0] {
            for p_deg in [0.0, 30.0, 100.0, 200.0, 300.0] {
                let (t, p) = (f64::to_radians(t_deg), f64::to_radians(p_deg));
                let b = light_vector(t, p, 2.5);
                let i = pyramid_signals(ALPHA, [1.0; 4], &b, &Transmission::Ideal);
                let e = pyramid_estimate(i, [1.0; 4], ALPHA).unwrap();
                let back = light_vector(e.theta_rad, e.phi_rad, e.p0);
                assert!((back - b).norm() < 1e-12, "{t_deg} {p_deg}");
                let i = pyramid_signals(ALPHA, [1.0; 4], &b, &AIR_GLASS);
                let e = pyramid_estimate(i, [1.0; 4], ALPHA).unwrap();
                worst_fresnel = worst_fresnel.max(libm::fabs(e.theta_rad - t));
            }
        }
        // Figs 10-11: "these errors are not small" (degrees, not hundredths).
        assert!(
            worst_fresnel.to_degrees() > 1.0,
            "{}",
            worst_fresnel.to_degrees()
        );
    }

    #[test]
    fn eq_3_32_iteration_error_falls_monotonically() {
        let s = pyramid_normals(ALPHA);
        for t_deg in [10.0, 30.0, 50.0] {
            let truth = light_vector(f64::to_radians(t_deg), 0.7, 1.0);
            let i = pyramid_signals(ALPHA, [1.0; 4], &truth, &AIR_GLASS);
            let mut b = iterative_correction_step(&s, &i, &AIR_GLASS, None).unwrap();
            let first = angle(&b, &truth);
            let mut last = first;
            for _ in 0..4 {
                b = iterative_correction_step(&s, &i, &AIR_GLASS, Some(&b)).unwrap();
                let e = angle(&b, &truth);
                assert!(e < last || e < 1e-12, "{t_deg}: {e} !< {last}");
                last = e;
            }
            // Fig 12: a few iterations remove most of the Fresnel error (to < 1e-3 deg at
            // 10-30 deg; at 50 deg each step still halves it).
            assert!(last < 0.1 * first, "{t_deg}: {last} vs {first}");
            if t_deg <= 30.0 {
                assert!(last.to_degrees() < 1e-3, "{t_deg}: {}", last.to_degrees());
            }
        }
    }

    #[test]
    fn near_field_errors_decay_with_range_in_d() {
        let theta = f64::to_radians(30.0);
        for effect in [
            NearFieldEffect::UnequalIncidence,
            NearFieldEffect::UnequalPower,
            NearFieldEffect::LedProfile,
            NearFieldEffect::Combined(Transmission::Ideal),
        ] {
            let e =
                |r: f64| libm::fabs(near_field_pair_error_rad(effect, ALPHA, theta, r).unwrap());
            let ranges = [2.0, 5.0, 10.0, 30.0, 100.0, 1000.0];
            for w in ranges.windows(2) {
                assert!(e(w[1]) < e(w[0]), "{effect:?} {} -> {}", w[0], w[1]);
            }
            // Geometric effects fall off as 1/range (Figs 14-15): x10 range, /10 error.
            if effect != NearFieldEffect::LedProfile {
                let ratio = e(100.0) / e(1000.0);
                assert!(ratio > 8.0 && ratio < 12.0, "{effect:?} {ratio}");
            }
            assert!(e(1000.0).to_degrees() < 0.1, "{effect:?}");
        }
        // Section III.A.2: case 2 is "of comparable magnitude and of the same sign" as case 1.
        let c1 = near_field_pair_error_rad(NearFieldEffect::UnequalIncidence, ALPHA, theta, 10.0);
        let c2 = near_field_pair_error_rad(NearFieldEffect::UnequalPower, ALPHA, theta, 10.0);
        let (c1, c2) = (c1.unwrap(), c2.unwrap());
        assert!(c1 * c2 > 0.0 && c1 / c2 > 0.2 && c1 / c2 < 5.0, "{c1} {c2}");
        // Fig 21: with Fresnel the near-field error decays to the Fresnel far-field error.
        let far =
            near_field_pair_error_rad(NearFieldEffect::Combined(AIR_GLASS), ALPHA, theta, 1e6);
        let fresnel_only = {
            let i = cosine_pair_signals(ALPHA, theta, [1.0, 1.0], 1.0);
            let b = Vector3::new(libm::sin(theta), 0.0, libm::cos(theta));
            let n = pyramid_normals(ALPHA);
            let f = [
                AIR_GLASS.factor(n[0].dot(&b)),
                AIR_GLASS.factor(n[2].dot(&b)),
            ];
            cosine_pair_angle_rad([i[0] * f[0], i[1] * f[1]], [1.0, 1.0], ALPHA).unwrap() - theta
        };
        assert!((far.unwrap() - fresnel_only).abs() < 1e-5);
        assert!(fresnel_only.abs().to_degrees() > 0.1);
    }
}

//! Chapter III optics of the cosine-type coarse sun sensor.
//!
//! - Cosine cells and pairs, eqs 3.1-3.10 ([`cosine_cell_signal`], [`cosine_pair_signals`],
//!   [`cosine_pair_angle_rad`], [`cosine_pair_error_rad`]).
//! - Fresnel transmission for randomly polarised light, eqs 3.11-3.12
//!   ([`fresnel_transmission`]).
//! - King's incidence-angle polynomial, eqs 3.13-3.14, angle in DEGREES
//!   ([`king_polynomial`], [`incidence_angle_deg`]).
//! - The LED radiation profile of eq 3.38 ([`led_relative_power`]).

use nalgebra::Vector3;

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
pub fn king_polynomial(beta: &[f64; 6], theta_deg: f64) -> f64 {
    // Horner form.
    beta.iter().rev().fold(0.0, |acc, b| acc * theta_deg + b)
}

/// Derivative of eq 3.13 with respect to `theta_deg` (per degree).
pub fn king_derivative(beta: &[f64; 6], theta_deg: f64) -> f64 {
    let t = theta_deg;
    beta[1] + t * (2.0 * beta[2] + t * (3.0 * beta[3] + t * (4.0 * beta[4] + t * 5.0 * beta[5])))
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
pub fn led_relative_power(gamma_deg: f64) -> f64 {
    let g = libm::fabs(gamma_deg);
    if !(g < 90.0) {
        return 0.0;
    }
    let p = 1.0 + g * (-1.6e-3 + g * (5e-5 + g * (-4e-6 + g * 2e-8)));
    if p > 0.0 {
        p
    } else {
        0.0
    }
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
        assert!((king_polynomial(&beta, 30.0) - 1.0).abs() < 0.03);
        assert!(king_polynomial(&beta, 85.0) < 0.1);
        // Eq 3.38: half power near 60 deg.
        assert_eq!(led_relative_power(0.0), 1.0);
        assert!((led_relative_power(60.0) - 0.5).abs() < 0.05);
        assert_eq!(led_relative_power(85.0), 0.0);
        assert_eq!(led_relative_power(f64::NAN), 0.0);
        assert_eq!(led_relative_power(120.0), 0.0);
    }
}

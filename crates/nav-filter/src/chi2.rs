//! Chi-square quantiles for the innovation gate and the consistency tests.
//!
//! The dissertation has no filter, so these are textbook statistics:
//!
//! - [`normal_quantile`]: Abramowitz & Stegun 26.2.23 (absolute error below 4.5e-4) as a
//!   start, polished by two Newton steps on `Φ(z) = erfc(−z/√2) / 2`.
//! - [`wilson_hilferty`]: the Wilson-Hilferty cube-root approximation
//!   `χ²_p(k) ≈ k (1 − 2/(9k) + z_p √(2/(9k)))³`, good to about 1 % for k ≥ 6 at 99.9 % and
//!   much better for large k.
//! - [`chi_square_quantile`]: Wilson-Hilferty as the starting point, then Newton iterations on
//!   the exact CDF [`chi_square_cdf`] (the regularized lower incomplete gamma function
//!   `P(k/2, x/2)`, by its power series below `a + 1` and its continued fraction above), so the
//!   result matches printed tables to their last digit.
//!
//! Everything returns `None` for arguments outside the domain instead of panicking, because the
//! gate threshold comes from a configuration upload.

/// Regularized lower incomplete gamma function `P(a, x)` for `a > 0`, `x ≥ 0`.
pub fn gamma_p(a: f64, x: f64) -> Option<f64> {
    if !(a > 0.0 && a.is_finite() && x >= 0.0 && x.is_finite()) {
        return None;
    }
    if x == 0.0 {
        return Some(0.0);
    }
    let log_prefactor = -x + a * libm::log(x) - libm::lgamma(a);
    if x < a + 1.0 {
        // P = e^{-x} x^a / Γ(a) · Σ_n x^n / (a (a+1) ··· (a+n)).
        let mut denom = a;
        let mut term = 1.0 / a;
        let mut sum = term;
        for _ in 0..10_000 {
            denom += 1.0;
            term *= x / denom;
            sum += term;
            if libm::fabs(term) <= libm::fabs(sum) * 1e-17 {
                break;
            }
        }
        Some((sum * libm::exp(log_prefactor)).clamp(0.0, 1.0))
    } else {
        // Q = e^{-x} x^a / Γ(a) · 1/(x+1−a− 1(1−a)/(x+3−a− 2(2−a)/(x+5−a− ...))),
        // evaluated by the modified Lentz method.
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let i = i as f64;
            let an = -i * (i - a);
            b += 2.0;
            d = an * d + b;
            if libm::fabs(d) < TINY {
                d = TINY;
            }
            c = b + an / c;
            if libm::fabs(c) < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if libm::fabs(delta - 1.0) <= 1e-16 {
                break;
            }
        }
        Some((1.0 - libm::exp(log_prefactor) * h).clamp(0.0, 1.0))
    }
}

/// `P(X ≤ x)` for a chi-square variable with `dof` degrees of freedom.
pub fn chi_square_cdf(x: f64, dof: u32) -> Option<f64> {
    if dof == 0 {
        return None;
    }
    if x <= 0.0 {
        return if x.is_nan() { None } else { Some(0.0) };
    }
    gamma_p(0.5 * dof as f64, 0.5 * x)
}

/// Chi-square probability density.
fn chi_square_pdf(x: f64, dof: u32) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let half = 0.5 * dof as f64;
    libm::exp(
        (half - 1.0) * libm::log(x) - 0.5 * x - half * core::f64::consts::LN_2 - libm::lgamma(half),
    )
}

/// Standard normal quantile `z` with `Φ(z) = p`, `0 < p < 1`.
pub fn normal_quantile(p: f64) -> Option<f64> {
    if !(p > 0.0 && p < 1.0) {
        return None;
    }
    // A&S 26.2.23 for the upper tail q = min(p, 1 − p).
    let q = if p < 0.5 { p } else { 1.0 - p };
    let t = libm::sqrt(-2.0 * libm::log(q));
    let num = 2.515517 + t * (0.802853 + t * 0.010328);
    let den = 1.0 + t * (1.432788 + t * (0.189269 + t * 0.001308));
    let mut z = t - num / den;
    if p < 0.5 {
        z = -z;
    }
    // Newton on Φ(z) − p; the start is within 4.5e-4, so two steps reach double precision.
    for _ in 0..2 {
        let cdf = 0.5 * libm::erfc(-z * core::f64::consts::FRAC_1_SQRT_2);
        let pdf = libm::exp(-0.5 * z * z) / libm::sqrt(2.0 * core::f64::consts::PI);
        if pdf > 0.0 {
            z -= (cdf - p) / pdf;
        }
    }
    Some(z)
}

/// The Wilson-Hilferty approximation of the chi-square quantile (see the module doc).
pub fn wilson_hilferty(p: f64, dof: u32) -> Option<f64> {
    if dof == 0 {
        return None;
    }
    let z = normal_quantile(p)?;
    let k = dof as f64;
    let v = 2.0 / (9.0 * k);
    let c = 1.0 - v + z * libm::sqrt(v);
    // For tiny k and small p the cube root argument can go negative; the quantile is then
    // near zero.
    let c = c.max(0.0);
    Some(k * c * c * c)
}

/// Chi-square quantile `x` with `P(X ≤ x) = p` for `dof` degrees of freedom.
pub fn chi_square_quantile(p: f64, dof: u32) -> Option<f64> {
    let mut x = wilson_hilferty(p, dof)?;
    if x <= 0.0 {
        x = 1e-3 * dof as f64;
    }
    for _ in 0..100 {
        let f = chi_square_cdf(x, dof)? - p;
        let pdf = chi_square_pdf(x, dof);
        if pdf.is_nan() || pdf <= 0.0 {
            break;
        }
        let mut next = x - f / pdf;
        if next <= 0.0 {
            next = 0.5 * x;
        }
        let done = libm::fabs(next - x) <= 1e-13 * x;
        x = next;
        if done {
            break;
        }
    }
    if x.is_finite() && x > 0.0 {
        Some(x)
    } else {
        None
    }
}

/// Two-sided `(1 − alpha)` interval of the average of `runs` independent chi-square variables
/// of `dof` degrees of freedom each (`runs · mean ~ χ²(runs · dof)`), as used for the average
/// NEES and NIS over Monte Carlo runs.
pub fn average_chi_square_interval(alpha: f64, dof: u32, runs: u32) -> Option<(f64, f64)> {
    let total = dof.checked_mul(runs)?;
    let lo = chi_square_quantile(0.5 * alpha, total)?;
    let hi = chi_square_quantile(1.0 - 0.5 * alpha, total)?;
    let n = runs as f64;
    Some((lo / n, hi / n))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        libm::fabs(a - b) / libm::fabs(b)
    }

    #[test]
    fn normal_quantile_matches_table() {
        // Standard normal table values.
        for (p, z) in [
            (0.5, 0.0),
            (0.975, 1.959_963_985),
            (0.999, 3.090_232_306),
            (0.025, -1.959_963_985),
            (0.841_344_746, 1.0),
        ] {
            assert!(
                libm::fabs(normal_quantile(p).unwrap() - z) < 1e-8,
                "p = {p}"
            );
        }
        assert_eq!(normal_quantile(0.0), None);
        assert_eq!(normal_quantile(f64::NAN), None);
    }

    #[test]
    fn chi_square_quantile_matches_table() {
        // Printed chi-square table values (6 significant digits).
        let table = [
            (0.95, 1, 3.841_46),
            (0.975, 1, 5.023_89),
            (0.5, 2, 1.386_29),
            (0.95, 6, 12.591_6),
            (0.999, 6, 22.457_7),
            (0.025, 12, 4.403_79),
            (0.975, 12, 23.336_7),
            (0.01, 30, 14.953_5),
            (0.99, 100, 135.807),
        ];
        for (p, k, x) in table {
            let q = chi_square_quantile(p, k).unwrap();
            assert!(rel(q, x) < 5e-6, "p {p} k {k}: {q} vs {x}");
            // Round trip through the CDF.
            assert!(libm::fabs(chi_square_cdf(q, k).unwrap() - p) < 1e-10);
        }
        // 2 ln 2 is the exact median of χ²(2).
        assert!(
            rel(
                chi_square_quantile(0.5, 2).unwrap(),
                2.0 * core::f64::consts::LN_2
            ) < 1e-12
        );
    }

    #[test]
    fn wilson_hilferty_error_is_as_documented() {
        assert!(rel(wilson_hilferty(0.999, 6).unwrap(), 22.457_7) < 0.015);
        // For the Monte Carlo sizes (100 runs x 12 dof) it is already accurate to 1e-4.
        for p in [0.025, 0.975] {
            let exact = chi_square_quantile(p, 1200).unwrap();
            assert!(rel(wilson_hilferty(p, 1200).unwrap(), exact) < 1e-4);
        }
    }

    #[test]
    fn average_interval_brackets_the_mean() {
        let (lo, hi) = average_chi_square_interval(0.05, 12, 100).unwrap();
        assert!(lo < 12.0 && 12.0 < hi);
        // Normal approximation: 12 ± 1.96 √(2·12/100).
        let half = 1.959_964 * libm::sqrt(24.0 / 100.0);
        assert!(libm::fabs(lo - (12.0 - half)) < 0.05 && libm::fabs(hi - (12.0 + half)) < 0.05);
        assert_eq!(chi_square_quantile(0.5, 0), None);
        assert_eq!(chi_square_quantile(1.0, 3), None);
    }
}

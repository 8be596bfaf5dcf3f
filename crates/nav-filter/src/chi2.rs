//! Chi-square quantiles for the innovation gate and the consistency tests.
//!
//! The dissertation has no filter, so these are textbook statistics:
//!
//! - [`normal_quantile`]: Abramowitz & Stegun 26.2.23 (absolute error below 4.5e-4) as a
//!   start, polished by two Newton steps on `Φ(z) = erfc(−z/√2) / 2`.
//! - [`wilson_hilferty`]: the Wilson-Hilferty cube-root approximation
//!   `χ²_p(k) ≈ k (1 − 2/(9k) + z_p √(2/(9k)))³`, good to about 1 % for k ≥ 6 at 99.9 % and
//!   much better for large k.
//! - [`chi_square_quantile`]: Wilson-Hilferty as the starting point (with the unpolished
//!   A&S 26.2.23 `z_p`: its 4.5e-4 is far inside Wilson-Hilferty's own error, and Newton
//!   does not care), then Newton iterations on the exact CDF [`chi_square_cdf`] (the
//!   regularized lower incomplete gamma function `P(k/2, x/2)`, by its power series below
//!   `a + 1` and its continued fraction above), so the result matches printed tables to their
//!   last digit.
//! - [`ln_gamma_half`]: `ln Γ(k/2)`, the only gamma function a chi-square variable with an
//!   integer `k` needs: exact products `Γ(m) = (m−1)!` and `Γ(m + ½) = √π · ½ · (3/2) ···
//!   (m − ½)` below `a = 16`, Stirling's series (A&S 6.1.41, four terms, truncation below
//!   1.2e-14) above. The flight image validates an uploaded gate probability with this, and
//!   a general `lgamma` (and the `erfc` of the polished normal quantile) would be 7 KB of
//!   flash for a boot-time computation (docs/performance.md, 2026-12-18).
//!
//! Everything returns `None` for arguments outside the domain instead of panicking, because the
//! gate threshold comes from a configuration upload.

/// `ln √π`.
const LN_SQRT_PI: f64 = 0.572_364_942_924_700_1;
/// `½ ln 2π`, the constant of Stirling's series.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;
/// Where [`ln_gamma_half`] changes from the exact product to Stirling's series.
const STIRLING_FROM: f64 = 16.0;

/// `ln Γ(n/2)` for `n ≥ 1` (`None` for 0): see the module doc.
pub fn ln_gamma_half(n: u32) -> Option<f64> {
    if n == 0 {
        return None;
    }
    let a = 0.5 * n as f64;
    if a < STIRLING_FROM {
        // Γ(a) = (a − 1)(a − 2) ··· down to Γ(1) = 1 or Γ(½) = √π.
        let mut gamma = 1.0;
        let mut k = a - 1.0;
        while k > 0.0 {
            gamma *= k;
            k -= 1.0;
        }
        let base = if n.is_multiple_of(2) { 0.0 } else { LN_SQRT_PI };
        return Some(libm::log(gamma) + base);
    }
    // A&S 6.1.41: (a − ½) ln a − a + ½ ln 2π + 1/(12a) − 1/(360a³) + 1/(1260a⁵) − 1/(1680a⁷).
    let r = 1.0 / a;
    let r2 = r * r;
    let series = r * (1.0 / 12.0 - r2 * (1.0 / 360.0 - r2 * (1.0 / 1260.0 - r2 / 1680.0)));
    Some((a - 0.5) * libm::log(a) - a + HALF_LN_2PI + series)
}

/// Regularized lower incomplete gamma function `P(a, x)` for `a = n/2 > 0`, `x ≥ 0`, given
/// `ln Γ(a)`.
fn gamma_p(a: f64, ln_gamma_a: f64, x: f64) -> Option<f64> {
    if !(x >= 0.0 && x.is_finite()) {
        return None;
    }
    if x == 0.0 {
        return Some(0.0);
    }
    let log_prefactor = -x + a * libm::log(x) - ln_gamma_a;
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
    chi_square_cdf_with(x, dof, ln_gamma_half(dof)?)
}

/// [`chi_square_cdf`] given `ln Γ(dof/2)`.
fn chi_square_cdf_with(x: f64, dof: u32, ln_gamma_half_dof: f64) -> Option<f64> {
    if x <= 0.0 {
        return if x.is_nan() { None } else { Some(0.0) };
    }
    gamma_p(0.5 * dof as f64, ln_gamma_half_dof, 0.5 * x)
}

/// Chi-square probability density, given `ln Γ(dof/2)`.
fn chi_square_pdf(x: f64, dof: u32, ln_gamma_half_dof: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let half = 0.5 * dof as f64;
    libm::exp(
        (half - 1.0) * libm::log(x) - 0.5 * x - half * core::f64::consts::LN_2 - ln_gamma_half_dof,
    )
}

/// A&S 26.2.23: `z` with `|Φ(z) − p|` small (`|z − z_p| < 4.5e-4`), `0 < p < 1`.
fn normal_quantile_start(p: f64) -> Option<f64> {
    if !(p > 0.0 && p < 1.0) {
        return None;
    }
    // For the upper tail q = min(p, 1 − p).
    let q = if p < 0.5 { p } else { 1.0 - p };
    let t = libm::sqrt(-2.0 * libm::log(q));
    let num = 2.515517 + t * (0.802853 + t * 0.010328);
    let den = 1.0 + t * (1.432788 + t * (0.189269 + t * 0.001308));
    let z = t - num / den;
    Some(if p < 0.5 { -z } else { z })
}

/// Standard normal quantile `z` with `Φ(z) = p`, `0 < p < 1`.
pub fn normal_quantile(p: f64) -> Option<f64> {
    let mut z = normal_quantile_start(p)?;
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
    wilson_hilferty_at(normal_quantile(p)?, dof)
}

/// Wilson-Hilferty at the normal quantile `z`.
fn wilson_hilferty_at(z: f64, dof: u32) -> Option<f64> {
    if dof == 0 {
        return None;
    }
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
    chi_square_quantile_with(p, dof, ln_gamma_half(dof)?)
}

/// [`chi_square_quantile`] given `ln Γ(dof/2)` (the tests give it `libm::lgamma`'s).
fn chi_square_quantile_with(p: f64, dof: u32, ln_gamma_half_dof: f64) -> Option<f64> {
    let mut x = wilson_hilferty_at(normal_quantile_start(p)?, dof)?;
    if x <= 0.0 {
        x = 1e-3 * dof as f64;
    }
    for _ in 0..100 {
        let f = chi_square_cdf_with(x, dof, ln_gamma_half_dof)? - p;
        let pdf = chi_square_pdf(x, dof, ln_gamma_half_dof);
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
    fn ln_gamma_half_is_exact_at_known_values_and_matches_libm_lgamma() {
        // Γ(½) = √π, Γ(1) = Γ(2) = 1, Γ(3) = 2, Γ(5/2) = 3√π/4, Γ(16) = 15!, Γ(33/2) (the
        // first Stirling point) = √π · 31!! / 2^16.
        let sqrt_pi = libm::sqrt(core::f64::consts::PI);
        let double_factorial_31: f64 = (1..=31).step_by(2).map(f64::from).product();
        for (n, gamma) in [
            (1, sqrt_pi),
            (2, 1.0),
            (4, 1.0),
            (6, 2.0),
            (5, 0.75 * sqrt_pi),
            (32, 1_307_674_368_000.0),
            (33, sqrt_pi * double_factorial_31 / 65_536.0),
        ] {
            let ours = ln_gamma_half(n).unwrap();
            assert!(
                libm::fabs(ours - libm::log(gamma)) < 2e-15 * libm::fmax(1.0, ours),
                "n {n}"
            );
        }
        // Against the general lgamma over every shape a chi-square variable can have, up to
        // 10,000 degrees of freedom, on both sides of the change to Stirling's series.
        for n in 1..=20_000 {
            let (ours, theirs) = (ln_gamma_half(n).unwrap(), libm::lgamma(0.5 * n as f64));
            assert!(
                libm::fabs(ours - theirs) <= 1e-14 * libm::fmax(1.0, libm::fabs(theirs)),
                "n {n}: {ours} vs {theirs}"
            );
        }
        assert_eq!(ln_gamma_half(0), None);
    }

    #[test]
    fn quantile_agrees_with_the_libm_lgamma_form() {
        // The form before ln_gamma_half (libm::lgamma, 7 KB of flash on the target) over the
        // gate probabilities a configuration can sensibly hold and the consistency tests' sizes.
        let probabilities = [
            1e-6, 1e-4, 0.005, 0.025, 0.1, 0.3, 0.5, 0.7, 0.9, 0.95, 0.975, 0.995, 0.999, 0.9999,
            0.999_999,
        ];
        let dofs = (1..=40).chain([47, 50, 99, 100, 255, 300, 1200, 3000, 3601, 10_000]);
        for dof in dofs {
            let reference = libm::lgamma(0.5 * dof as f64);
            for p in probabilities {
                let ours = chi_square_quantile(p, dof).unwrap();
                let theirs = chi_square_quantile_with(p, dof, reference).unwrap();
                assert!(
                    rel(ours, theirs) < 1e-9,
                    "p {p} dof {dof}: {ours} vs {theirs}"
                );
                assert!(
                    libm::fabs(chi_square_cdf(ours, dof).unwrap() - p) < 1e-9 * libm::fmax(p, 1e-3),
                    "p {p} dof {dof}"
                );
            }
        }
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

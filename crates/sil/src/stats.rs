//! Statistics helpers for the report: running error statistics, the chi-square
//! distribution (for NEES/NIS consistency verdicts) and the normal draws of Monte Carlo
//! dispersions.
//!
//! The chi-square CDF is the regularized lower incomplete gamma function
//! `P(k/2, x/2)`, computed by its power series below `a + 1` and by the Lentz continued
//! fraction above; the quantile inverts it by bisection-safeguarded Newton steps from the
//! Wilson-Hilferty approximation. Tested against published table values.

use serde::{Deserialize, Serialize};

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, n = 9; about 1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularized lower incomplete gamma `P(a, x)`, `a > 0`, `x >= 0`.
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if a.is_nan() || a <= 0.0 || x.is_nan() {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 0.0;
    }
    if x.is_infinite() {
        return 1.0;
    }
    let ln_prefactor = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        // Series: P = e^{-x} x^a / Γ(a+1) Σ x^n / ((a+1)...(a+n)).
        let mut term = 1.0 / a;
        let mut sum = term;
        let mut ap = a;
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() + ln_prefactor).exp().clamp(0.0, 1.0)
    } else {
        // Continued fraction for Q (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        let q = (ln_prefactor.exp() * h).clamp(0.0, 1.0);
        1.0 - q
    }
}

/// Chi-square CDF with `dof` degrees of freedom.
pub fn chi2_cdf(x: f64, dof: f64) -> f64 {
    gamma_p(0.5 * dof, 0.5 * x)
}

/// Standard normal quantile (Acklam's rational approximation refined by one Halley step;
/// about 1e-15).
pub fn normal_quantile(p: f64) -> f64 {
    if !(p > 0.0 && p < 1.0) {
        return if p == 0.0 {
            f64::NEG_INFINITY
        } else if p == 1.0 {
            f64::INFINITY
        } else {
            f64::NAN
        };
    }
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let pl = 0.024_25;
    let x = if p < pl {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - pl {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    // One Halley refinement with the complementary error function.
    let e = 0.5 * erfc(-x / std::f64::consts::SQRT_2) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * x * x).exp();
    x - u / (1.0 + 0.5 * x * u)
}

/// Complementary error function (via the incomplete gamma function).
pub fn erfc(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 - gamma_p(0.5, x * x)
    } else {
        1.0 + gamma_p(0.5, x * x)
    }
}

/// Chi-square quantile: the `x` with `chi2_cdf(x, dof) = p`.
pub fn chi2_quantile(p: f64, dof: f64) -> f64 {
    if dof.is_nan() || dof <= 0.0 || !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return 0.0;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    // Wilson-Hilferty start.
    let z = normal_quantile(p);
    let h = 2.0 / (9.0 * dof);
    let mut x = (dof * (1.0 - h + z * h.sqrt()).powi(3)).max(1e-8);
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    for _ in 0..200 {
        let f = chi2_cdf(x, dof) - p;
        if f.abs() < 1e-14 {
            break;
        }
        if f < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        // Density of chi-square.
        let k2 = 0.5 * dof;
        let ln_pdf = (k2 - 1.0) * x.ln() - 0.5 * x - k2 * 2f64.ln() - ln_gamma(k2);
        let pdf = ln_pdf.exp();
        let mut next = if pdf > 0.0 && pdf.is_finite() {
            x - f / pdf
        } else {
            f64::NAN
        };
        if !(next > lo && next < hi && next.is_finite()) {
            next = if hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                2.0 * x.max(lo) + 1.0
            };
        }
        if (next - x).abs() <= 1e-14 * x.max(1.0) {
            x = next;
            break;
        }
        x = next;
    }
    x
}

/// Two-sided consistency bounds on the mean of `n` independent chi-square(`dof`) values
/// at confidence `1 − alpha`: `[q(α/2, n·dof)/n, q(1−α/2, n·dof)/n]`.
pub fn mean_chi2_bounds(dof: f64, n: usize, alpha: f64) -> (f64, f64) {
    let nd = dof * n as f64;
    let n = n as f64;
    (
        chi2_quantile(0.5 * alpha, nd) / n,
        chi2_quantile(1.0 - 0.5 * alpha, nd) / n,
    )
}

/// Running scalar error statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Samples.
    pub count: u64,
    /// Sum of squares.
    pub sum_sq: f64,
    /// Largest magnitude.
    pub max: f64,
    /// Samples whose every component was within its 3-sigma bound.
    pub within_3sigma: u64,
    /// Samples that had a sigma to test against.
    pub with_sigma: u64,
}

impl ErrorStats {
    /// Adds one error magnitude; `within_3sigma` is `None` when no covariance came with it.
    pub fn add(&mut self, magnitude: f64, within_3sigma: Option<bool>) {
        if !magnitude.is_finite() {
            return;
        }
        self.count += 1;
        self.sum_sq += magnitude * magnitude;
        self.max = self.max.max(magnitude.abs());
        if let Some(w) = within_3sigma {
            self.with_sigma += 1;
            if w {
                self.within_3sigma += 1;
            }
        }
    }

    /// Root mean square (NaN for no samples).
    pub fn rms(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        }
    }

    /// Fraction of samples within 3 sigma (NaN when none had a sigma).
    pub fn containment_3sigma(&self) -> f64 {
        if self.with_sigma == 0 {
            f64::NAN
        } else {
            self.within_3sigma as f64 / self.with_sigma as f64
        }
    }

    /// Merges another set (campaign shards).
    pub fn merge(&mut self, o: &ErrorStats) {
        self.count += o.count;
        self.sum_sq += o.sum_sq;
        self.max = self.max.max(o.max);
        self.within_3sigma += o.within_3sigma;
        self.with_sigma += o.with_sigma;
    }
}

/// Running chi-square-distributed statistic (NEES or NIS).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Chi2Stats {
    /// Degrees of freedom of each sample.
    pub dof: f64,
    /// Samples.
    pub count: u64,
    /// Sum.
    pub sum: f64,
    /// Samples inside the per-sample 95 % two-sided interval.
    pub inside_95: u64,
}

impl Chi2Stats {
    /// Empty, for samples of `dof` degrees of freedom.
    pub fn new(dof: f64) -> Self {
        Self {
            dof,
            ..Self::default()
        }
    }

    /// Adds a sample (non-finite ones are skipped).
    pub fn add(&mut self, value: f64, bounds_95: (f64, f64)) {
        if !value.is_finite() {
            return;
        }
        self.count += 1;
        self.sum += value;
        if value >= bounds_95.0 && value <= bounds_95.1 {
            self.inside_95 += 1;
        }
    }

    /// Mean.
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            self.sum / self.count as f64
        }
    }

    /// Merges another set with the same dof.
    pub fn merge(&mut self, o: &Chi2Stats) {
        if self.count == 0 {
            self.dof = o.dof;
        }
        self.count += o.count;
        self.sum += o.sum;
        self.inside_95 += o.inside_95;
    }
}

/// Serde helper for `f64` fields that may be NaN ("no data"): JSON has no NaN, so NaN
/// is written as `null` and `null` read back as NaN.
pub mod nan_null {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Serializes NaN as `null`.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        // JSON has neither NaN nor infinities.
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    /// Reads `null` as NaN.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// Like [`nan_null`] for a value that is `+inf` when absent (an open upper bound).
pub mod nan_null_inf {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Serializes non-finite values as `null`.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        super::nan_null::serialize(v, s)
    }

    /// Reads `null` as `+inf`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

/// Box-Muller standard normal pair from two uniforms in (0, 1].
pub fn box_muller(u1: f64, u2: f64) -> (f64, f64) {
    let u1 = u1.max(f64::MIN_POSITIVE);
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
    (r * c, r * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn ln_gamma_matches_factorials() {
        let mut f = 1.0f64;
        for n in 1..20 {
            assert!(
                close(ln_gamma(n as f64), f.ln(), 1e-12)
                    || f == 1.0 && ln_gamma(n as f64).abs() < 1e-13,
                "{n}"
            );
            f *= n as f64;
        }
        assert!(close(
            ln_gamma(0.5),
            std::f64::consts::PI.sqrt().ln(),
            1e-13
        ));
    }

    #[test]
    fn chi2_quantiles_match_tables() {
        // Standard chi-square table values (e.g. NIST/SEMATECH handbook, Table 1.3.6.7.4).
        let table = [
            (0.95, 1.0, 3.841),
            (0.99, 1.0, 6.635),
            (0.025, 3.0, 0.216),
            (0.975, 3.0, 9.348),
            (0.95, 3.0, 7.815),
            (0.05, 6.0, 1.635),
            (0.975, 6.0, 14.449),
            (0.99, 10.0, 23.209),
            (0.01, 10.0, 2.558),
            (0.95, 100.0, 124.342),
            (0.05, 100.0, 77.929),
        ];
        for (p, k, x) in table {
            let q = chi2_quantile(p, k);
            assert!(
                (q - x).abs() < 1.0e-3 * x.max(1.0),
                "q({p}, {k}) = {q}, table {x}"
            );
            assert!((chi2_cdf(q, k) - p).abs() < 1e-10);
        }
    }

    #[test]
    fn chi2_cdf_closed_forms() {
        // dof 2: CDF = 1 - e^{-x/2}.
        for x in [0.1, 1.0, 5.0, 30.0] {
            assert!((chi2_cdf(x, 2.0) - (1.0 - (-0.5 * x).exp())).abs() < 1e-14);
        }
        assert_eq!(chi2_cdf(0.0, 3.0), 0.0);
        assert!(chi2_quantile(1.5, 3.0).is_nan());
    }

    #[test]
    fn normal_quantile_matches_table() {
        for (p, z) in [
            (0.975, 1.959_963_984_540_054),
            (0.5, 0.0),
            (0.001, -3.090_232_306_167_813),
        ] {
            assert!((normal_quantile(p) - z).abs() < 1e-12, "{p}");
        }
    }

    #[test]
    fn mean_bounds_shrink_toward_dof() {
        let (lo, hi) = mean_chi2_bounds(3.0, 1, 0.05);
        assert!((lo - 0.2158).abs() < 1e-3 && (hi - 9.348).abs() < 1e-3);
        let (lo, hi) = mean_chi2_bounds(3.0, 1000, 0.05);
        assert!(lo > 2.8 && lo < 3.0 && hi > 3.0 && hi < 3.2, "{lo} {hi}");
    }

    #[test]
    fn error_stats_rms_max_containment() {
        let mut s = ErrorStats::default();
        for (v, w) in [(3.0, Some(true)), (-4.0, Some(false)), (f64::NAN, None)] {
            s.add(v, w);
        }
        assert_eq!(s.count, 2);
        assert!((s.rms() - (12.5f64).sqrt()).abs() < 1e-15);
        assert_eq!(s.max, 4.0);
        assert_eq!(s.containment_3sigma(), 0.5);
        let mut t = s;
        t.merge(&s);
        assert_eq!(t.count, 4);
        assert!((t.rms() - s.rms()).abs() < 1e-15);
    }

    #[test]
    fn box_muller_moments() {
        // A low-discrepancy grid of uniforms: mean 0, variance 1 within 1 %.
        let n = 200;
        let (mut m, mut v) = (0.0, 0.0);
        for i in 0..n {
            for j in 0..n {
                let (a, b) = box_muller((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64);
                m += a + b;
                v += a * a + b * b;
            }
        }
        let count = (2 * n * n) as f64;
        assert!((m / count).abs() < 1e-2);
        assert!((v / count - 1.0).abs() < 1e-2, "{}", v / count);
    }
}

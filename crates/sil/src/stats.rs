//! Statistics helpers for the report: running error statistics, chi-square bounds for the
//! NEES/NIS consistency verdicts (through the flight filter's `nav_filter::chi2`, tested
//! there against printed tables), and the statistics over independent seeds of
//! `crate::ensemble`: mean and standard error, Student's t and binomial tail.

use serde::{Deserialize, Serialize};

/// Chi-square quantile: the `x` with `P(X <= x) = p` for `dof` degrees of freedom (a whole
/// number). The flight filter's own implementation (`nav_filter::chi2`, the one its gate
/// uses), so the SIL judges consistency with the same statistics; NaN outside the domain.
pub fn chi2_quantile(p: f64, dof: f64) -> f64 {
    if !(dof >= 1.0 && dof.fract() == 0.0 && dof <= f64::from(u32::MAX)) {
        return f64::NAN;
    }
    nav_filter::chi2::chi_square_quantile(p, dof as u32).unwrap_or(f64::NAN)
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

/// Running statistics of a signed error (mean and spread), e.g. the range error whose mean
/// is the range bias.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SignedStats {
    /// Samples.
    pub count: u64,
    /// Sum.
    pub sum: f64,
    /// Sum of squares.
    pub sum_sq: f64,
}

impl SignedStats {
    /// Adds one signed error (non-finite ones are skipped).
    pub fn add(&mut self, value: f64) {
        if value.is_finite() {
            self.count += 1;
            self.sum += value;
            self.sum_sq += value * value;
        }
    }

    /// Mean (NaN for no samples).
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            self.sum / self.count as f64
        }
    }

    /// Sample standard deviation about the mean (NaN for fewer than two samples).
    pub fn std_dev(&self) -> f64 {
        if self.count < 2 {
            return f64::NAN;
        }
        let n = self.count as f64;
        let m = self.sum / n;
        ((self.sum_sq - n * m * m).max(0.0) / (n - 1.0)).sqrt()
    }

    /// The mean in units of the standard deviation (NaN when either is undefined or the
    /// spread is zero).
    pub fn mean_in_sigmas(&self) -> f64 {
        let s = self.std_dev();
        if s > 0.0 {
            self.mean() / s
        } else {
            f64::NAN
        }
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

/// Mean of independent values and its standard error, `s / sqrt(n)` with `s` the sample
/// standard deviation; NaN standard error below two values, NaN mean without any.
pub fn mean_and_standard_error(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, f64::NAN);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Student's t quantile: the `t` with `P(T <= t) = p` for `dof` degrees of freedom, by the
/// Cornish-Fisher expansion about the normal quantile (Abramowitz & Stegun 26.7.5, four
/// terms): within 1 % of printed tables for `dof >= 5` and `0.0005 <= p <= 0.9995`. NaN
/// outside `0 < p < 1` or for `dof < 1`.
pub fn student_t_quantile(p: f64, dof: f64) -> f64 {
    let Some(z) = (dof >= 1.0)
        .then(|| nav_filter::chi2::normal_quantile(p))
        .flatten()
    else {
        return f64::NAN;
    };
    let (z2, n) = (z * z, dof);
    let g1 = z * (z2 + 1.0) / 4.0;
    let g2 = z * ((5.0 * z2 + 16.0) * z2 + 3.0) / 96.0;
    let g3 = z * (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) / 384.0;
    z + g1 / n + g2 / (n * n) + g3 / (n * n * n)
}

/// `P(X >= k)` for `X ~ Binomial(n, p)`: how likely `k` or more failures of `n` runs are
/// when each fails with probability `p` (the sum of the lower terms, each from the one
/// before by the ratio `(n - j) p / ((j + 1)(1 - p))`).
pub fn binomial_upper_tail(n: u64, k: u64, p: f64) -> f64 {
    if k == 0 {
        return 1.0;
    }
    if k > n || !(0.0..1.0).contains(&p) {
        return if k > n { 0.0 } else { f64::NAN };
    }
    let mut term = (1.0 - p).powf(n as f64); // P(X = 0)
    let mut below = 0.0;
    for j in 0..k {
        below += term;
        term *= (n - j) as f64 * p / ((j + 1) as f64 * (1.0 - p));
    }
    (1.0 - below).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signed_stats_mean_and_spread_match_the_textbook_formulas() {
        let mut s = SignedStats::default();
        assert!(s.mean().is_nan() && s.std_dev().is_nan());
        for v in [1.0, 2.0, 3.0, 4.0, f64::NAN] {
            s.add(v);
        }
        assert_eq!(s.count, 4);
        assert!((s.mean() - 2.5).abs() < 1e-15);
        // Sample variance of 1..4 is 5/3.
        assert!((s.std_dev() - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!((s.mean_in_sigmas() - 2.5 / (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn chi2_quantiles_match_tables() {
        // Standard chi-square table values (e.g. NIST/SEMATECH handbook, Table 1.3.6.7.4).
        let table = [
            (0.95, 1.0, 3.841),
            (0.025, 3.0, 0.216),
            (0.975, 3.0, 9.348),
            (0.99, 10.0, 23.209),
            (0.95, 100.0, 124.342),
            (0.05, 100.0, 77.929),
        ];
        for (p, k, x) in table {
            let q = chi2_quantile(p, k);
            assert!(
                (q - x).abs() < 1.0e-3 * x.max(1.0),
                "q({p}, {k}) = {q}, table {x}"
            );
        }
        assert!(chi2_quantile(1.5, 3.0).is_nan());
        assert!(chi2_quantile(0.5, 2.5).is_nan());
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
    fn mean_and_standard_error_of_a_known_sample() {
        let (m, se) = mean_and_standard_error(&[1.0, 2.0, 3.0, 4.0]);
        assert!((m - 2.5).abs() < 1e-15);
        assert!((se - (5.0f64 / 3.0 / 4.0).sqrt()).abs() < 1e-15);
        assert!(mean_and_standard_error(&[]).0.is_nan());
        assert!(mean_and_standard_error(&[1.0]).1.is_nan());
    }

    #[test]
    fn student_t_quantiles_match_tables() {
        // Printed t tables (e.g. NIST/SEMATECH handbook, Table 1.3.6.7.2).
        for (p, dof, t) in [
            (0.975, 7.0, 2.365),
            (0.995, 10.0, 3.169),
            (0.999, 7.0, 4.785),
            (0.9995, 15.0, 4.073),
            (0.95, 30.0, 1.697),
            (0.025, 11.0, -2.201),
        ] {
            let q = student_t_quantile(p, dof);
            assert!(
                (q - t).abs() < 0.01 * t.abs(),
                "t({p}, {dof}) = {q}, table {t}"
            );
        }
        assert!(student_t_quantile(1.0, 5.0).is_nan() && student_t_quantile(0.9, 0.5).is_nan());
    }

    #[test]
    fn binomial_upper_tail_matches_the_sums() {
        // 40 runs failing with 1 %: P(X >= 1) = 1 - 0.99^40, P(X >= 2) below it by P(X = 1).
        let p1 = 1.0 - 0.99f64.powi(40);
        assert!((binomial_upper_tail(40, 1, 0.01) - p1).abs() < 1e-12);
        let p_eq_1 = 40.0 * 0.01 * 0.99f64.powi(39);
        assert!((binomial_upper_tail(40, 2, 0.01) - (p1 - p_eq_1)).abs() < 1e-12);
        assert_eq!(binomial_upper_tail(40, 0, 0.01), 1.0);
        assert_eq!(binomial_upper_tail(4, 5, 0.5), 0.0);
        // A fair coin, 4 throws: P(X >= 3) = 5/16.
        assert!((binomial_upper_tail(4, 3, 0.5) - 5.0 / 16.0).abs() < 1e-15);
    }
}

//! Statistics helpers for the report: running error statistics, chi-square bounds for the
//! NEES/NIS consistency verdicts (through the flight filter's `nav_filter::chi2`, tested
//! there against printed tables) and the normal draws of Monte Carlo dispersions.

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

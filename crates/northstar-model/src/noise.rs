//! Noise and covariance of the raw Northstar outputs (section V.A).
//!
//! - Intensity noise, eq 5.2 with Table XIII: `I_sigma = sqrt(I_sigma0^2 + (k_I I)^2)`.
//! - X/Y noise, eqs 5.6-5.7 with Table XIV, and the full X, Y, I covariance of eq 5.8.
//!   Eq 5.8 as printed has `I_sigma0 s_sigma + (k_I I)^2` in its (3,3) entry, which is not
//!   even dimensionally an intensity variance. The matrix of eq 5.8 is exactly
//!   `diag(sigma_num^2/I^2, sigma_num^2/I^2, (k_I I)^2) + v v^T` with
//!   `v = [X s_sigma / I, Y s_sigma / I, -I_sigma0]` if and only if the (3,3) entry is
//!   `I_sigma0^2 + (k_I I)^2`, which is also eq 5.2's intensity variance. That is the
//!   entry used here; it makes the matrix symmetric positive definite for every `I > 0`.
//! - The power-cycle shift covariance `R_bias` of eq 5.9 (section V.A.2).
//! - Table XV intensity scale factors and the per-level saturation of section V.A.3.
//! - The 0.3 deg case-study noise level of section VI.B versus Table XIV (SPEC.md section 3).
//!
//! Inputs are sanitised rather than rejected, because these functions only shape noise:
//! non-finite X or Y count as 0, |X|, |Y| are clamped to 32768, and `I` is clamped to
//! `[1, 1e7]` (non-finite counts as 1), so the result is always finite.

use crate::RawXyi;
use nalgebra::{Matrix2, Matrix3, Vector3};
use nav_types::{Real, SensitivityLevel};

/// Table XIII `I_sigma0`, raw intensity units, levels 1-4.
pub const I_SIGMA0_RAW: [f64; 4] = [7.238, 10.916, 34.127, 35.895];
/// Table XIII `k_I` (the same at every level).
pub const K_I: f64 = 0.00588;
/// Table XIV `s_sigma`, levels 1-4.
pub const S_SIGMA: [f64; 4] = [8.56, 11.87, 35.51, 37.26];
/// Table XIV `sigma_num`, raw X units times raw intensity units, levels 1-4.
pub const SIGMA_NUM: [f64; 4] = [46769.0, 67112.0, 187910.0, 194790.0];
/// Section V.A.2: standard deviation of the power-cycle shift of X, raw units.
pub const SIGMA_XBIAS_RAW: f64 = 46.5;
/// Section V.A.2: standard deviation of the power-cycle shift of Y, raw units.
pub const SIGMA_YBIAS_RAW: f64 = 50.3;
/// Section V.A.2: relative standard deviation of the power-cycle intensity change (1 %).
pub const K_SIGMA_B: f64 = 0.01;
/// Table XV `NS_sf`, levels 1-4: multiply a level's intensity by it to get level-1 scale.
pub const NS_SF: [f64; 4] = [1.000, 1.285, 1.586, 1.735];
/// Table XV `NS_sf 1-sigma` (level 1 is the reference, "defined", so 0).
pub const NS_SF_SIGMA: [f64; 4] = [0.0, 0.013, 0.018, 0.020];
/// Section V.A.3 (choice): levels 1-2 saturate "before 10,000" on the level-1 intensity
/// scale of Fig 47; this model puts the onset at 9000 on that scale.
pub const SATURATION_LEVEL1_SCALE_RAW: f64 = 9000.0;
/// Section V.A.3 (choice): levels 3-4 did not saturate within the CTA's range, so their
/// only limit is the full scale of the unsigned 16-bit intensity output.
pub const FULL_SCALE_INTENSITY_RAW: f64 = 65535.0;
/// Section VI.B: the case study's intensity.
pub const CASE_STUDY_INTENSITY_RAW: f64 = 5000.0;
/// Section VI.B: the noise the case study says intensity 5000 gives, degrees.
pub const CASE_STUDY_NOISE_DEG: f64 = 0.3;

fn sanitize<T: Real>(raw: &RawXyi<T>) -> (T, T, T) {
    let full_scale = T::of(32768.0);
    let xy = |v: T| {
        if v.is_finite() {
            v.clamp(-full_scale, full_scale)
        } else {
            T::zero()
        }
    };
    let i = if raw.i.is_finite() {
        raw.i.clamp(T::one(), T::of(1e7))
    } else {
        T::one()
    };
    (xy(raw.x), xy(raw.y), i)
}

/// A level's entry of a Table XIII-XV constant, in precision `T`.
#[inline]
fn per_level<T: Real>(level: SensitivityLevel, table: &[f64; 4]) -> T {
    T::of(*level.pick(table))
}

/// Eq 5.2 with Table XIII: standard deviation of the raw intensity at `i_raw`.
pub fn intensity_sigma_raw<T: Real>(level: SensitivityLevel, i_raw: T) -> T {
    let (_, _, i) = sanitize(&RawXyi {
        x: T::zero(),
        y: T::zero(),
        i: i_raw,
    });
    let s0: T = per_level(level, &I_SIGMA0_RAW);
    let ki = T::of(K_I) * i;
    (s0 * s0 + ki * ki).fpu_sqrt()
}

/// Eq 5.8 with Tables XIII-XIV: the X, Y, I covariance in raw units^2 (with the (3,3)
/// entry `I_sigma0^2 + (k_I I)^2`, see the module doc), in the precision of `raw`: the
/// flight scalar on the navigation cycle (the numbers are O(1e9) at most and need no more
/// than single precision), `f64` in the emulators and the ground tools.
pub fn xyi_covariance_raw<T: Real>(level: SensitivityLevel, raw: &RawXyi<T>) -> Matrix3<T> {
    let (x, y, i) = sanitize(raw);
    let (s, num, s0): (T, T, T) = (
        per_level(level, &S_SIGMA),
        per_level(level, &SIGMA_NUM),
        per_level(level, &I_SIGMA0_RAW),
    );
    let v = Vector3::new(x * s / i, y * s / i, -s0);
    let ki = T::of(K_I) * i;
    let diag = Vector3::new(num * num / (i * i), num * num / (i * i), ki * ki);
    Matrix3::from_diagonal(&diag) + v * v.transpose()
}

/// The upper-left 2x2 block of eq 5.8 (eqs 5.6-5.7 on the diagonal).
pub fn xy_covariance_raw<T: Real>(level: SensitivityLevel, raw: &RawXyi<T>) -> Matrix2<T> {
    xyi_covariance_raw(level, raw)
        .fixed_view::<2, 2>(0, 0)
        .into_owned()
}

/// Eq 5.9: the diagonal covariance of the power-cycle shift at intensity `i_raw`.
pub fn power_cycle_bias_covariance_raw(i_raw: f64) -> Matrix3<f64> {
    let (_, _, i) = sanitize(&RawXyi {
        x: 0.0,
        y: 0.0,
        i: i_raw,
    });
    Matrix3::from_diagonal(&Vector3::new(
        SIGMA_XBIAS_RAW * SIGMA_XBIAS_RAW,
        SIGMA_YBIAS_RAW * SIGMA_YBIAS_RAW,
        (K_SIGMA_B * i) * (K_SIGMA_B * i),
    ))
}

/// Table XV `NS_sf` of a level.
pub fn intensity_scale_factor(level: SensitivityLevel) -> f64 {
    *level.pick(&NS_SF)
}

/// Raw intensity (in the level's own scale) at which the level saturates, section V.A.3:
/// levels 1-2 at [`SATURATION_LEVEL1_SCALE_RAW`] on the level-1 scale (so level 2 reports
/// `9000 / 1.285`), levels 3-4 only at the 16-bit full scale.
pub fn saturation_intensity_raw(level: SensitivityLevel) -> f64 {
    saturation_intensity_in(level)
}

/// [`saturation_intensity_raw`] in precision `T` (the sensor manager's test of every
/// beacon, on the navigation cycle).
pub fn saturation_intensity_in<T: Real>(level: SensitivityLevel) -> T {
    match level {
        SensitivityLevel::L1 | SensitivityLevel::L2 => {
            T::of(SATURATION_LEVEL1_SCALE_RAW) / per_level(level, &NS_SF)
        }
        SensitivityLevel::L3 | SensitivityLevel::L4 => T::of(FULL_SCALE_INTENSITY_RAW),
    }
}

/// Which noise level to simulate (SPEC.md section 3): Table XIV literally, or scaled so that
/// intensity 5000 gives the 0.3 deg that section VI.B states for its case study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum NoiseLevel {
    /// Tables XIII-XIV as printed (about 9 raw units, 0.03 deg, of X noise at I = 5000).
    TableXiv,
    /// Section VI.B: all standard deviations scaled so that a boresight beacon at intensity
    /// 5000 at level 1 has 0.3 deg of X noise (a factor of about 9.9).
    CaseStudy0p3Deg,
}

impl NoiseLevel {
    /// The factor on every standard deviation (square it for covariances).
    pub fn sigma_scale(&self) -> f64 {
        match self {
            Self::TableXiv => 1.0,
            Self::CaseStudy0p3Deg => {
                // Boresight X sigma at level 1 is sigma_num / I (eq 5.6, X = 0); 0.3 deg of
                // direction is H tan(0.3 deg) raw units (eq 4.1, H of Table XVI).
                let h = crate::pinhole::h_for(SensitivityLevel::L1);
                let wanted_raw = h * libm::tan(CASE_STUDY_NOISE_DEG.to_radians());
                wanted_raw * CASE_STUDY_INTENSITY_RAW / SIGMA_NUM[0]
            }
        }
    }
}

/// Lower-triangular Cholesky factor of a 3x3 symmetric positive semi-definite matrix
/// (non-positive pivots become 0, so the factor is always finite).
///
/// The Cholesky-Banachiewicz recurrence written out for 3x3, column by column, each
/// subtraction in the order of the textbook loop (`d -= l_jk^2` for k = 0, 1).
fn cholesky3(a: &Matrix3<f64>) -> Matrix3<f64> {
    let pivot = |d: f64| if d > 0.0 { libm::sqrt(d) } else { 0.0 };
    let below = |s: f64, ljj: f64| if ljj > 0.0 { s / ljj } else { 0.0 };
    let l11 = pivot(a.m11);
    let l21 = below(a.m21, l11);
    let l31 = below(a.m31, l11);
    let l22 = pivot(a.m22 - l21 * l21);
    let l32 = below(a.m32 - l31 * l21, l22);
    let l33 = pivot(a.m33 - l31 * l31 - l32 * l32);
    Matrix3::new(l11, 0.0, 0.0, l21, l22, 0.0, l31, l32, l33)
}

/// A correlated X, Y, I sample: `mean + scale * chol(R) n`, `R` of eq 5.8 at the mean and
/// `n` three standard-normal draws from the caller's (seeded) generator. Non-finite
/// draws count as 0; a non-finite or negative `scale` counts as 0.
pub fn sample_xyi(level: SensitivityLevel, mean: &RawXyi, scale: f64, normal: [f64; 3]) -> RawXyi {
    let l = cholesky3(&xyi_covariance_raw(level, mean));
    let n = Vector3::from(normal.map(|v| if v.is_finite() { v } else { 0.0 }));
    let scale = if scale.is_finite() && scale > 0.0 {
        scale
    } else {
        0.0
    };
    let d = l * n * scale;
    RawXyi {
        x: mean.x + d.x,
        y: mean.y + d.y,
        i: mean.i + d.z,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intensity_noise_matches_eq_5_2() {
        let s = intensity_sigma_raw(SensitivityLevel::L1, 5000.0);
        let expect = libm::sqrt(7.238f64.powi(2) + (0.00588f64 * 5000.0).powi(2));
        assert!((s - expect).abs() < 1e-12);
        // Level 1 is the quietest, noise grows toward level 4 (section IV.C).
        let s4 = intensity_sigma_raw(SensitivityLevel::L4, 100.0);
        assert!(s4 > intensity_sigma_raw(SensitivityLevel::L1, 100.0));
    }

    #[test]
    fn boresight_x_noise_at_5000_is_about_9_raw_and_case_study_scales_to_0p3_deg() {
        let raw = RawXyi {
            x: 0.0,
            y: 0.0,
            i: 5000.0,
        };
        let r = xy_covariance_raw(SensitivityLevel::L1, &raw);
        let sx = libm::sqrt(r[(0, 0)]);
        assert!((sx - 9.35).abs() < 0.01, "{sx}"); // SPEC.md section 3
        let scale = NoiseLevel::CaseStudy0p3Deg.sigma_scale();
        assert!((scale - 10.0).abs() < 0.5, "{scale}");
        let deg = libm::atan(sx * scale / crate::pinhole::h_for(SensitivityLevel::L1)).to_degrees();
        assert!((deg - 0.3).abs() < 1e-6, "{deg}");
        assert_eq!(NoiseLevel::TableXiv.sigma_scale(), 1.0);
    }

    #[test]
    fn eq_5_8_is_symmetric_positive_definite_everywhere() {
        for level in SensitivityLevel::ALL {
            for &(x, y, i) in &[
                (0.0, 0.0, 1.0),
                (15000.0, -12000.0, 500.0),
                (-30000.0, 30000.0, 60000.0),
                (f64::NAN, 1.0, f64::INFINITY),
            ] {
                let r = xyi_covariance_raw(level, &RawXyi { x, y, i });
                assert!(r.iter().all(|v| v.is_finite()));
                assert_eq!(r, r.transpose());
                // Leading principal minors positive (Sylvester).
                let m1 = r[(0, 0)];
                let m2 = r.fixed_view::<2, 2>(0, 0).determinant();
                assert!(m1 > 0.0 && m2 > 0.0 && r.determinant() > 0.0, "{r}");
                // The (3,3) entry is eq 5.2's variance.
                let si = intensity_sigma_raw(level, r[(2, 2)].max(0.0) * 0.0 + i.clamp(1.0, 1e7));
                if i.is_finite() {
                    assert!((r[(2, 2)] - si * si).abs() < 1e-9 * si * si);
                }
            }
        }
    }

    #[test]
    fn flight_precision_eq_5_8_agrees_with_double_to_single_resolution() {
        // The sensor manager's noise model runs in f32 on the flight part: every entry
        // within a few single-precision roundings of the double result (relative to the
        // matrix, the off-diagonal entry can be small), over the reported range.
        for level in SensitivityLevel::ALL {
            for &(x, y, i) in &[
                (0.0, 0.0, 1.0),
                (120.0, -40.0, 5000.0),
                (15000.0, -12000.0, 500.0),
                (-30000.0, 30000.0, 60000.0),
            ] {
                let r64 = xy_covariance_raw(level, &RawXyi { x, y, i });
                let narrow = |v: f64| <f32 as Real>::of(v);
                let r32 = xy_covariance_raw(
                    level,
                    &RawXyi {
                        x: narrow(x),
                        y: narrow(y),
                        i: narrow(i),
                    },
                );
                let tol = 8.0 * f64::from(f32::EPSILON) * r64.amax();
                for (a, b) in r64.iter().zip(r32.iter()) {
                    assert!(
                        (a - f64::from(*b)).abs() <= tol,
                        "{level:?} {x} {y} {i}: {a} {b}"
                    );
                }
            }
            let s64 = saturation_intensity_raw(level);
            let s32: f32 = saturation_intensity_in(level);
            assert!((s64 - f64::from(s32)).abs() <= f64::from(f32::EPSILON) * s64);
        }
    }

    #[test]
    fn sample_reproduces_the_covariance_by_construction() {
        let mean = RawXyi {
            x: 8000.0,
            y: -3000.0,
            i: 2000.0,
        };
        let r = xyi_covariance_raw(SensitivityLevel::L2, &mean);
        let l = cholesky3(&r);
        assert!((l * l.transpose() - r).abs().max() < 1e-9 * r.abs().max());
        let s = sample_xyi(SensitivityLevel::L2, &mean, 1.0, [0.0; 3]);
        assert_eq!(s, mean);
        let s = sample_xyi(SensitivityLevel::L2, &mean, 2.0, [1.0, 0.0, 0.0]);
        assert!((s.x - mean.x - 2.0 * l[(0, 0)]).abs() < 1e-9);
        let s = sample_xyi(SensitivityLevel::L2, &mean, f64::NAN, [f64::NAN; 3]);
        assert_eq!(s, mean);
    }

    #[test]
    fn bias_scale_and_saturation_follow_section_v_a() {
        let rb = power_cycle_bias_covariance_raw(4000.0);
        assert_eq!(rb[(0, 0)], 46.5 * 46.5);
        assert_eq!(rb[(1, 1)], 50.3 * 50.3);
        assert!((rb[(2, 2)] - 40.0 * 40.0).abs() < 1e-9);
        assert_eq!(intensity_scale_factor(SensitivityLevel::L4), 1.735);
        // Levels 1-2 saturate before 10,000 on the level-1 scale, levels 3-4 not in range.
        for level in [SensitivityLevel::L1, SensitivityLevel::L2] {
            let on_l1_scale = saturation_intensity_raw(level) * intensity_scale_factor(level);
            assert!(on_l1_scale < 10_000.0);
        }
        for level in [SensitivityLevel::L3, SensitivityLevel::L4] {
            assert!(saturation_intensity_raw(level) * intensity_scale_factor(level) > 30_000.0);
        }
    }
}

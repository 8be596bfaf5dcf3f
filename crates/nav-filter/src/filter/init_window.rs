//! The initialisation window (issue 17, docs/filter.md "Initialisation window"): the filter
//! starts from the agreement of `init_window_fixes` pose fixes instead of from the first one.
//!
//! Why: beyond GLSDC's range (about 15 sensor baselines, section VI.B) a cold fix's range
//! error is of the order of the range itself, and its covariance `(HᵀR⁻¹H)⁻¹` (section V.C),
//! evaluated at its own pose, shrinks as `ρ⁴` in range variance (`σ_ρ ≈ ρ²σ_θ/b`, docs/filter.md
//! "Covariance at the prior"): a fix that falls short claims a small covariance. Docking seed
//! 1000 started 3.06 m short at 6.0 m with a 3-sigma of 1.82 m from one such fix.
//!
//! The window, over fixes `x_i = [r_i; q_i]` (`i = 1..N`), deviations from the first
//! `d_i = [r_i − r_1; φ(q_i ⊗ q_1⁻¹)]` (`φ` the rotation vector, the filter's left error):
//!
//! - the widest fix `w` is the one with the largest position covariance trace; as the
//!   covariance grows steeply with range, it is the covariance of the far end of the spread,
//!   and `R_w ⪰ R_i` in the far field;
//! - the spread `T = Σ (d_i − d̄)ᵀ R_w⁻¹ (d_i − d̄) = tr(R_w⁻¹ (Σ d_i d_iᵀ − N d̄ d̄ᵀ))`. For `N`
//!   independent fixes of covariance `R ⪯ R_w` about one pose, `T` is at most a chi-square of
//!   `6(N − 1)` degrees of freedom (the mean takes 6);
//! - `T` within the `gate_probability` quantile: the filter starts at the mean pose
//!   `[r_1 + d̄_r; q(d̄_φ) ⊗ q_1]` with the widest covariance `R_w`, not `R_w / N`: successive
//!   fixes share their geometry and much of their error, so their mean is not `N` times
//!   better;
//! - `T` beyond it: the fixes disagree (one still carries near-field error, or the range is
//!   not observable), and the window starts again from the newest fix.
//!
//! Only running sums are kept (no fix is stored), in the filter's scalar.

use nalgebra::Matrix6;
use nav_types::{fpu_cholesky, Quaternion, Real};

use super::{PoseFix, Vector6};

/// The fixes gathered so far while the filter has no state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Window<T: Real> {
    /// Fixes in the window (at least 1).
    count: u8,
    /// The first fix's position, m, and attitude: the deviations are taken from them.
    origin_m: nalgebra::Vector3<T>,
    origin_q: Quaternion<T>,
    /// `Σ d_i`.
    sum: Vector6<T>,
    /// `Σ d_i d_iᵀ`.
    scatter: Matrix6<T>,
    /// The covariance of the widest fix (largest position trace).
    widest: Matrix6<T>,
    /// Time of the newest fix, µs.
    pub(super) newest_us: u64,
}

/// The pose the filter starts from: the window's mean with the widest covariance.
pub(super) struct Start<T: Real> {
    pub(super) position_m: nalgebra::Vector3<T>,
    pub(super) attitude: Quaternion<T>,
    pub(super) covariance: Matrix6<T>,
}

fn trace3<T: Real>(c: &Matrix6<T>) -> T {
    c[(0, 0)] + c[(1, 1)] + c[(2, 2)]
}

impl<T: Real> Window<T> {
    /// A window holding one fix (`q` its normalised attitude, `cov` its symmetrised
    /// covariance).
    pub(super) fn first(fix: &PoseFix<T>, q: Quaternion<T>, cov: &Matrix6<T>) -> Self {
        Self {
            count: 1,
            origin_m: fix.position_m,
            origin_q: q,
            sum: Vector6::zeros(),
            scatter: Matrix6::zeros(),
            widest: *cov,
            newest_us: fix.time_us,
        }
    }

    /// Fixes held.
    pub(super) fn count(&self) -> u8 {
        self.count
    }

    /// Adds a fix.
    pub(super) fn add(&mut self, fix: &PoseFix<T>, q: Quaternion<T>, cov: &Matrix6<T>) {
        let mut d = Vector6::zeros();
        d.fixed_rows_mut::<3>(0)
            .copy_from(&(fix.position_m - self.origin_m));
        d.fixed_rows_mut::<3>(3)
            .copy_from(&q.compose(&self.origin_q.conjugate()).rotation_vector());
        self.sum += d;
        self.scatter += d * d.transpose();
        if trace3(cov) > trace3(&self.widest) {
            self.widest = *cov;
        }
        self.count = self.count.saturating_add(1);
        self.newest_us = fix.time_us;
    }

    /// The spread `T = tr(R_w⁻¹ (Σ d dᵀ − N d̄ d̄ᵀ))`; `None` if `R_w` has no Cholesky factor
    /// or `T` is not finite.
    pub(super) fn spread(&self) -> Option<f64> {
        let n = T::of(f64::from(self.count));
        let mean = self.sum / n;
        let centred = self.scatter - mean * mean.transpose() * n;
        let chol = fpu_cholesky(self.widest)?;
        let t = chol.solve(&centred).trace().widen();
        t.is_finite().then_some(t)
    }

    /// The mean pose with the widest covariance.
    pub(super) fn start(&self) -> Start<T> {
        let mean = self.sum / T::of(f64::from(self.count));
        let position_m = self.origin_m + mean.fixed_rows::<3>(0);
        let phi = mean.fixed_rows::<3>(3).into_owned();
        let attitude = Quaternion::from_rotation_vector(&phi)
            .compose(&self.origin_q)
            .normalized();
        Start {
            position_m,
            attitude,
            covariance: self.widest,
        }
    }
}

//! Attitude parameterizations: Modified Rodrigues Parameters and quaternions.
//!
//! Convention (the dissertation's, eq 6.2): `C(σ)` is the direction cosine matrix that
//! maps a vector's chaser-frame components to target-frame components, so a beacon at
//! `R_i` in the target frame sits at `X_r + C(σ)ᵀ R_i` in the chaser frame.
//!
//! The quaternion is scalar-first, `q = [q0, q1, q2, q3]`, with the same passive
//! meaning, and `σ = q_v / (1 + q0)`. The MRP set is singular at a 360° rotation; the
//! shadow set `σˢ = -σ / |σ|²` describes the same attitude, and switching whenever
//! `|σ| > 1` keeps `|σ| ≤ 1` (rotation ≤ 180°).

use crate::real::{fpu_norm, Real};
use nalgebra::{Matrix3, Vector3};

/// The cross-product matrix `[r×]` of eq 6.9: `skew(a) * b == a × b`.
#[inline]
pub fn skew<T: Real>(r: &Vector3<T>) -> Matrix3<T> {
    let z = T::zero();
    Matrix3::new(z, -r.z, r.y, r.z, z, -r.x, -r.y, r.x, z)
}

/// A vector in precision `U`: every component through `f64` (exact widening, one
/// rounding when narrowing).
pub fn convert3<T: Real, U: Real>(v: &Vector3<T>) -> Vector3<U> {
    v.map(|x| U::of(x.widen()))
}

/// Modified Rodrigues Parameters `σ = ê tan(Φ/4)`, in the precision `T` (double unless
/// named).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mrp<T: Real = f64>(pub Vector3<T>);

impl<T: Real> Mrp<T> {
    /// The identity attitude.
    pub fn identity() -> Self {
        Self(Vector3::zeros())
    }

    /// The MRP vector.
    pub fn vector(&self) -> &Vector3<T> {
        &self.0
    }

    /// The same MRP in precision `U` (each component rounded to nearest; exact when `U`
    /// is at least as wide).
    pub fn convert<U: Real>(&self) -> Mrp<U> {
        Mrp(convert3(&self.0))
    }

    /// The shadow set `-σ / σᵀσ`, the same attitude by the other rotation (undefined,
    /// returned unchanged, for the identity).
    pub fn shadow(&self) -> Self {
        let n2 = self.0.norm_squared();
        if n2 > T::zero() {
            Self(-self.0 / n2)
        } else {
            *self
        }
    }

    /// The same attitude with `|σ| ≤ 1`.
    pub fn canonical(&self) -> Self {
        if self.0.norm_squared() > T::one() {
            self.shadow()
        } else {
            *self
        }
    }

    /// `C(σ) = I + (8[σ×]² − 4(1 − σᵀσ)[σ×]) / (1 + σᵀσ)²`, chaser to target.
    pub fn to_dcm(&self) -> Matrix3<T> {
        let one = T::one();
        let s2 = self.0.norm_squared();
        let sx = skew(&self.0);
        let d = (one + s2) * (one + s2);
        Matrix3::identity() + (sx * sx * T::of(8.0) - sx * (T::of(4.0) * (one - s2))) / d
    }

    /// The rotation angle Φ in radians, in [0, π] for a canonical set.
    pub fn angle_rad(&self) -> T {
        T::of(4.0) * fpu_norm(&self.0).portable_atan()
    }

    /// Scalar-first unit quaternion of the same attitude.
    pub fn to_quaternion(&self) -> Quaternion<T> {
        let one = T::one();
        let s2 = self.0.norm_squared();
        let q0 = (one - s2) / (one + s2);
        let qv = self.0 * (T::of(2.0) / (one + s2));
        Quaternion::new(q0, qv)
    }

    /// `B(σ) = (1 − σᵀσ) I + 2[σ×] + 2σσᵀ`: the MRP kinematics `σ̇ = ¼ B(σ) ω` (the
    /// bracket of eq 6.8).
    pub fn kinematics_matrix(&self) -> Matrix3<T> {
        let s = &self.0;
        let two = T::of(2.0);
        Matrix3::identity() * (T::one() - s.norm_squared())
            + skew(s) * two
            + s * s.transpose() * two
    }

    /// `∂δθ/∂δσ = 4 Bᵀ(σ) / (1 + σᵀσ)²`: how an additive MRP error maps to the small-angle
    /// rotation vector `δθ` of `C(σ + δσ) ≈ (I − [δθ×]) C(σ)` (target-frame components).
    /// Turns a solver's `[X_r; σ]` covariance into the filter's `[X_r; δθ]`.
    pub fn rotation_vector_jacobian(&self) -> Matrix3<T> {
        let one = T::one();
        let s2 = self.0.norm_squared();
        self.kinematics_matrix().transpose() * (T::of(4.0) / ((one + s2) * (one + s2)))
    }

    /// The MRP set of a quaternion, choosing the canonical (|σ| ≤ 1) set.
    pub fn from_quaternion(q: &Quaternion<T>) -> Self {
        // q and -q are the same attitude; q0 >= 0 gives |σ| <= 1.
        let (q0, qv) = if q.q0 >= T::zero() {
            (q.q0, q.qv)
        } else {
            (-q.q0, -q.qv)
        };
        Self(qv / (T::one() + q0))
    }
}

/// A scalar-first quaternion `[q0, q_v]` with the passive convention of [`Mrp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quaternion<T: Real = f64> {
    /// Scalar part `cos(Φ/2)`.
    pub q0: T,
    /// Vector part `ê sin(Φ/2)`.
    pub qv: Vector3<T>,
}

impl<T: Real> Quaternion<T> {
    /// Builds a quaternion from its parts (not normalized).
    pub fn new(q0: T, qv: Vector3<T>) -> Self {
        Self { q0, qv }
    }

    /// The identity attitude.
    pub fn identity() -> Self {
        Self::new(T::one(), Vector3::zeros())
    }

    /// The rotation of angle `angle_rad` about the unit axis `axis`.
    pub fn from_axis_angle(axis: &Vector3<T>, angle_rad: T) -> Self {
        let n = fpu_norm(axis);
        if n == T::zero() || !n.is_finite() {
            return Self::identity();
        }
        let half = T::of(0.5) * angle_rad;
        Self::new(half.portable_cos(), axis * (half.portable_sin() / n))
    }

    /// Euclidean norm.
    pub fn norm(&self) -> T {
        (self.q0 * self.q0 + self.qv.norm_squared()).fpu_sqrt()
    }

    /// The unit quaternion in the same direction (identity if the norm is zero or not finite).
    pub fn normalized(&self) -> Self {
        let n = self.norm();
        if n > T::zero() && n.is_finite() {
            Self::new(self.q0 / n, self.qv / n)
        } else {
            Self::identity()
        }
    }

    /// The conjugate (inverse of a unit quaternion).
    pub fn conjugate(&self) -> Self {
        Self::new(self.q0, -self.qv)
    }

    /// Composition `self ⊗ rhs` such that `(a ⊗ b).to_dcm() == a.to_dcm() * b.to_dcm()`:
    /// first rotate by `b`, then by `a` (successive passive rotations).
    pub fn compose(&self, rhs: &Self) -> Self {
        // Shuster's convention: the product order matches DCM multiplication order.
        let q0 = self.q0 * rhs.q0 - self.qv.dot(&rhs.qv);
        let qv = rhs.qv * self.q0 + self.qv * rhs.q0 - self.qv.cross(&rhs.qv);
        Self::new(q0, qv)
    }

    /// The attitude matrix (passive, maps reference components to body components).
    pub fn to_dcm(&self) -> Matrix3<T> {
        let q = self.normalized();
        let (q0, v) = (q.q0, q.qv);
        let sx = skew(&v);
        let two = T::of(2.0);
        Matrix3::identity() * (q0 * q0 - v.norm_squared()) + v * v.transpose() * two
            - sx * (two * q0)
    }

    /// The rotation angle Φ in radians, in [0, π].
    pub fn angle_rad(&self) -> T {
        let q = self.normalized();
        T::of(2.0) * fpu_norm(&q.qv).portable_atan2(q.q0.abs())
    }

    /// The rotation vector `φ` (angle times axis, angle in [0, π]).
    pub fn rotation_vector(&self) -> Vector3<T> {
        let q = self.normalized();
        let (q0, v) = if q.q0 >= T::zero() {
            (q.q0, q.qv)
        } else {
            (-q.q0, -q.qv)
        };
        let s = fpu_norm(&v);
        let two = T::of(2.0);
        // Below this the series limit is exact to the precision (1e-12 in double).
        if s < T::default_epsilon().fpu_sqrt() * T::of(1e-4) {
            // 2 atan2(s, q0) / s -> 2 / q0 as s -> 0.
            v * (two / q0)
        } else {
            v * (two * s.portable_atan2(q0) / s)
        }
    }

    /// The quaternion of the rotation vector `φ`, whose DCM is `exp(−[φ×])`.
    pub fn from_rotation_vector(phi: &Vector3<T>) -> Self {
        Self::from_axis_angle(phi, fpu_norm(phi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: &Matrix3<f64>, b: &Matrix3<f64>, tol: f64) -> bool {
        (a - b).abs().max() < tol
    }

    #[test]
    fn skew_is_cross_product() {
        let a = Vector3::new(1.0, -2.0, 3.0);
        let b = Vector3::new(0.5, 4.0, -1.0);
        assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-15);
    }

    #[test]
    fn rotation_about_z_is_passive() {
        // A frame rotated +90° about z sees the old x axis along its -y axis.
        let q = Quaternion::from_axis_angle(&Vector3::z(), core::f64::consts::FRAC_PI_2);
        let c = q.to_dcm();
        assert!((c * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-15);
        let s = Mrp::from_quaternion(&q);
        assert!(close(&s.to_dcm(), &c, 1e-15));
        assert!((s.angle_rad() - core::f64::consts::FRAC_PI_2).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn single_precision_agrees_with_double_to_its_epsilon(
            x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0
        ) {
            let s64 = Mrp(Vector3::new(x, y, z));
            let s32 = Mrp(s64.0.map(<f32 as Real>::of));
            let (c64, c32) = (s64.to_dcm(), s32.to_dcm().map(f64::from));
            // A handful of operations, each within one rounding of f32's 1.2e-7.
            prop_assert!(close(&c64, &c32, 2e-6));
            let phi64 = s64.to_quaternion().rotation_vector();
            let phi32 = s32.to_quaternion().rotation_vector().map(f64::from);
            prop_assert!((phi64 - phi32).norm() < 4e-6);
            prop_assert!((f64::from(s32.angle_rad()) - s64.angle_rad()).abs() < 4e-6);
        }

        #[test]
        fn mrp_dcm_is_orthonormal_and_matches_quaternion(
            x in -3.0f64..3.0, y in -3.0f64..3.0, z in -3.0f64..3.0
        ) {
            let s = Mrp(Vector3::new(x, y, z));
            let c = s.to_dcm();
            prop_assert!(close(&(c * c.transpose()), &Matrix3::identity(), 1e-12));
            prop_assert!((c.determinant() - 1.0).abs() < 1e-12);
            prop_assert!(close(&s.to_quaternion().to_dcm(), &c, 1e-12));
            // The shadow set is the same attitude, and canonical() keeps |σ| <= 1.
            prop_assert!(close(&s.shadow().to_dcm(), &c, 1e-12));
            prop_assert!(s.canonical().0.norm() <= 1.0 + 1e-15);
            // Round trip through the quaternion lands on the canonical set.
            let back = Mrp::from_quaternion(&s.to_quaternion());
            prop_assert!((back.0 - s.canonical().0).norm() < 1e-9 * (1.0 + s.0.norm()));
        }

        #[test]
        fn rotation_vector_round_trips_and_jacobian_matches_finite_differences(
            x in -0.9f64..0.9, y in -0.9f64..0.9, z in -0.9f64..0.9
        ) {
            let phi = Vector3::new(x, y, z);
            let q = Quaternion::from_rotation_vector(&phi);
            prop_assert!((q.rotation_vector() - phi).norm() < 1e-12);
            // C(σ + δσ) C(σ)ᵀ = I − [δθ×] to first order, δθ = J δσ.
            let s = Mrp(phi * 0.3);
            let j = s.rotation_vector_jacobian();
            let h = 1e-6;
            for k in 0..3 {
                let mut d = Vector3::zeros();
                d[k] = h;
                let dc = Mrp(s.0 + d).to_dcm() * s.to_dcm().transpose();
                let dtheta = Vector3::new(dc[(1, 2)], dc[(2, 0)], dc[(0, 1)]) / h;
                prop_assert!((dtheta - j.column(k)).norm() < 1e-5, "{k}");
            }
        }

        #[test]
        fn quaternion_composition_matches_dcm_product(
            a in proptest::array::uniform4(-1.0f64..1.0),
            b in proptest::array::uniform4(-1.0f64..1.0),
        ) {
            let qa = Quaternion::new(a[0], Vector3::new(a[1], a[2], a[3])).normalized();
            let qb = Quaternion::new(b[0], Vector3::new(b[1], b[2], b[3])).normalized();
            prop_assert!(close(&qa.compose(&qb).to_dcm(), &(qa.to_dcm() * qb.to_dcm()), 1e-12));
            prop_assert!(close(&qa.compose(&qa.conjugate()).to_dcm(), &Matrix3::identity(), 1e-12));
        }
    }
}

//! Stand-in for `northstar_model::LineOfSight` until the model crate lands (same fields,
//! same meaning, see `/work/model-api.md`). Replaced by a re-export as soon as it exists.

use nalgebra::{Matrix2, Matrix3x2, Vector3};

/// A line of sight from the sensor head d_N, N frame, with its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineOfSight {
    /// Unit direction, sensor N frame.
    pub unit_n: Vector3<f64>,
    /// Orthonormal tangent-plane basis (two unit columns, both perpendicular to unit_n).
    pub tangent_basis: Matrix3x2<f64>,
    /// Covariance of the direction error in that tangent basis, rad^2.
    pub tangent_covariance: Matrix2<f64>,
    /// Inverse-model iterations used.
    pub iterations: u8,
}

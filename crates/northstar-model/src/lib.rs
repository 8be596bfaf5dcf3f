//! Northstar II optics and calibration model (no_std, no allocation).
//!
//! - [`optics`]: chapter III physics of cosine-type sensors: cosine cells and pairs
//!   (eqs 3.1-3.10), Fresnel transmission (3.11-3.12), King's polynomial (3.13-3.14), the
//!   four-cell pyramid (3.16-3.26), the N-cell iterative Fresnel correction (3.27-3.33),
//!   the near-field cell model and the LED profile (3.34-3.39).
//! - [`calibration`]: the detailed model's coefficients as typed tables (Appendix B,
//!   Tables XIX-XXIV, eq B.4), replaceable by a unit-specific calibration.
//! - [`forward`]: the detailed model (eqs 5.10-5.18, B.2-B.4) and the simplified far-field
//!   model (eqs 5.27-5.36).
//! - [`pinhole`]: eqs 4.1-4.2 with H of Table XVI (the inverse's start, eq 5.40).
//! - [`inverse`]: raw X, Y to a unit line of sight with covariance (eqs 5.35-5.40).
//! - [`model_table`]: a table's coefficients in the precision the model runs in (the
//!   models and the inverse are generic over the scalar `T: Real`: `f32` in flight).
//! - [`noise`]: eqs 5.2, 5.6-5.9, Tables XIII-XV, saturation (section V.A.3).
//!
//! Units: the model works in the dissertation's inches internally; functions taking or
//! returning lengths carry `_in` or `_m` in their names. Angles are radians unless the
//! name says `_deg`. Choices where the seed is ambiguous are listed in `docs/model.md`.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
// Guards of the form `!(x > 0.0)` are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

// Tests check the errors' messages, which needs `String`.
#[cfg(test)]
extern crate std;

pub mod calibration;
pub mod forward;
pub mod inverse;
pub mod model_table;
pub mod noise;
pub mod optics;
pub mod pinhole;
pub mod table_file;

pub use calibration::{CalibrationError, CalibrationTable, UnitCalibration};
pub use forward::{
    forward_in, forward_in_table, forward_in_with_normals, forward_m, forward_m_table,
    forward_m_with_normals, simplified_xy, simplified_xy_table, simplified_xy_with_normals,
    ModelError, SimplifiedModel,
};
pub use inverse::{
    inverse, inverse_table, inverse_with_normals, InverseError, InverseOptions, LineOfSight,
    RangeCause,
};
pub use model_table::ModelTable;
/// The linear-algebra crate of the public API, for callers that do not depend on it.
pub use nalgebra;
pub use nav_types::SensitivityLevel;

use nalgebra::Vector3;
use nav_types::Real;

/// The beacon LED: power `P0` and its emission axis in the sensor N frame.
///
/// `power` is in model units: a beacon on the LED axis and the sensor boresight at range
/// `r` inches gives `I_model ~ P0 / r_in^2` (eq 5.15; the exact factor is
/// `sum_i s_Ii g_i (P_T n_i.r + o)`, about 1.9 for Appendix B level 1). The radiation
/// profile is eq 3.38 with gamma in degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LedEmitter<T: Real = f64> {
    /// Source power `P0`, model units (>= 0).
    pub power: T,
    /// Emission axis, N frame (normalised by the model; must be non-zero).
    pub axis_n: Vector3<T>,
}

impl<T: Real> LedEmitter<T> {
    /// An LED of power `power` pointing along -Z, i.e. straight down at a sensor looking up
    /// (the CTA geometry of section IV.D).
    pub fn facing_sensor(power: T) -> Self {
        Self {
            power,
            axis_n: Vector3::new(T::zero(), T::zero(), -T::one()),
        }
    }
}

/// Raw Northstar X, Y, I (eqs B.2-B.4) before quantisation and saturation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawXyi<T: Real = f64> {
    /// Raw X, Northstar units.
    pub x: T,
    /// Raw Y, Northstar units.
    pub y: T,
    /// Raw intensity, Northstar units.
    pub i: T,
}

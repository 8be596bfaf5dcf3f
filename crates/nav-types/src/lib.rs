//! Shared vocabulary of the relative-navigation flight software.
//!
//! Every flight crate speaks these types, so none of them has to depend on another
//! just to name a sensor, a beacon, a raw measurement or an attitude:
//!
//! - [`units`]: the inch/metre boundary. Public APIs are SI; the dissertation's sensor
//!   model is in inches and converts at its own boundary.
//! - [`ids`]: [`SensorId`], [`FrequencyId`] (Appendix C, Table XXV) and
//!   [`SensitivityLevel`] (Table XI).
//! - [`measurement`]: [`BeaconMeasurement`], the raw X, Y, I of one beacon as the
//!   driver hands it to the calibration model (section IV.B).
//! - [`attitude`]: Modified Rodrigues Parameters (eqs 6.2, 6.8) with the shadow set,
//!   and the scalar-first quaternion they come from.
//! - [`real`]: [`Real`], the scalar (`f32` on the flight part, `f64` for reference) the
//!   navigation math is generic over, with the FPU's square root.
#![no_std]
// One audited `unsafe` block: the FPU square root in `real` (inline assembly).
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod attitude;
pub mod ids;
pub mod measurement;
pub mod real;
pub mod units;

pub use attitude::{convert3, skew, Mrp, Quaternion};
pub use ids::{FrequencyId, Sensitivity, SensitivityLevel, SensorId, UnknownFrequency};
pub use measurement::BeaconMeasurement;
pub use real::{fpu_cholesky, fpu_norm, fpu_normalize, Real};

//! Multi-sensor GLSDC pose (chapter VI) with Modified Rodrigues Parameters, covariance and
//! near-field pose feedback.
//!
//! - [`solve`]: Gaussian Least Squares Differential Correction of the target pose
//!   `[X_r; σ]` from the lines of sight of any number of Northstar sensors on the chaser
//!   (eqs 6.1-6.9 iterated by eq 5.39), with a tangent-plane residual, step guard, shadow-set
//!   switching, distinct failure statuses, the covariance `(HᵀR⁻¹H)⁻¹` and post-fit residuals.
//! - [`feedback`]: near-field pose feedback (section V.D, eq 6.15): from a pose, each raw
//!   measurement is corrected by `ΔX, ΔY = simplified model − detailed model` at the
//!   predicted beacon position, re-inverted and solved again ([`solve_with_feedback`]).
//! - The solver is `no_std`, allocation-free, panic-free; capacity is fixed at compile time
//!   ([`MAX_SENSORS`] x [`MAX_BEACONS`]).
//!
//! Frames (nav-types, eq 6.2): `C(σ)` maps chaser-frame components to target-frame
//! components, so beacon `R_i` sits at `X_r + C(σ)ᵀ R_i` in the chaser frame; `A_d` maps
//! chaser-frame components to the sensor's N frame (eq 6.1). Public API in metres and radians.
//! Choices where the dissertation is ambiguous are listed in `docs/glsdc.md`.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
// Guards of the form `!(x > 0.0)` are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod feedback;
pub mod solver;
pub mod types;

pub use feedback::{
    near_field_correction, near_field_correction_in, solve_with_feedback, solve_with_feedback_into,
    FeedbackConfig, FeedbackError, FeedbackSolution, LedAxis, NearFieldCorrection, RawObservation,
};
pub use northstar_model::LineOfSight;
pub use solver::{
    covariance_at, mrp_covariance_to_rotation_vector, solve, solve_into, InitialLinearisation,
};
pub use types::{
    ConfigError, Geometry, Observation, Pose, Residual, SensorMount, Solution, SolveStatus,
    SolverConfig, Target,
};

/// Most sensors on the chaser.
pub const MAX_SENSORS: usize = interface::MAX_SENSORS;
/// Most beacons on the target (the Northstar tracks 2-5 beacons, section IV.B).
pub const MAX_BEACONS: usize = interface::MAX_BEACONS;
/// Most observations in one solve: every sensor sees every beacon.
pub const MAX_OBS: usize = MAX_SENSORS * MAX_BEACONS;

//! Relative navigation filter: a multiplicative extended Kalman filter (MEKF) that turns the
//! GLSDC pose fixes of chapter VI (position `X_r`, eq 6.1, and attitude `σ`, eq 6.2, with
//! their 6x6 covariance) into a continuous relative state at the application's fixed step:
//! relative position and velocity, target attitude and target angular rate (12 error states).
//!
//! - [`propagation`]: Clohessy-Wiltshire closed-form transition (n = 0 is constant velocity),
//!   constant-rate attitude error transition, process noise discretised by quadrature.
//! - [`filter`]: the MEKF ([`NavFilter`]): chaser gyro compensation, latency-compensated pose
//!   update with a chi-square gate and the Joseph form, initialisation, quality flag; the
//!   line-of-sight update ([`LineOfSightFix`], issue 17 item 2).
//! - [`chi2`]: chi-square quantiles (Wilson-Hilferty start refined on the exact CDF).
//! - [`config`]: [`FilterConfig`], plain serde data with validation.
//!
//! The target is section II.D's docking requirement: 1 cm, 1 cm/s and 1 deg. Frames,
//! kinematics and the choices the dissertation leaves open are in `docs/filter.md`.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

// Tests check the errors' messages, which needs `String`.
#[cfg(test)]
extern crate std;

pub mod chi2;
pub mod config;
pub mod filter;
pub mod propagation;

pub use config::{ConfigError, FilterConfig, FixRange, LvlhAxes, SignedAxis};
pub use filter::{
    FilterCounters, FilterOutput, LineOfSightFix, Matrix12, NavFilter, PoseFix, PropagateStatus,
    Quality, Rejection, UpdateOutcome,
};

//! Power-cycle (whole-field) shift detection and bias estimation, section V.A.2, eq 5.9
//! (no_std, no heap).
//!
//! After every restart a Northstar's X and Y outputs move by a common offset over its whole
//! field of view (sigma 46.5 and 50.3 raw). The correction this crate estimates feeds the
//! calibration upstream of GLSDC, so it is a stage of the measurement path, not of fault
//! management: the app's sensor manager steps it after each GLSDC solve and subtracts its
//! correction from the next cycle's raw X, Y; the health monitor only reads its outcome
//! (flags and events).
//!
//! - [`config`]: [`BiasConfig`], validated;
//! - [`detector`]: [`PowerCycleDetector`], one sensor's CUSUM detector and Kalman estimator;
//! - [`bank`]: [`BiasBank`], every sensor's detector stepped from one cycle's residuals.
//!
//! The choices where the seed is silent are in `docs/health.md` ("Power-cycle bias").
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod bank;
pub mod config;
pub mod detector;

pub use bank::{BiasBank, SensorBiasInput};
pub use config::BiasConfig;
pub use detector::{
    BiasObservability, BiasReport, BiasState, BiasStep, BiasStepInput, BiasTrigger,
    PowerCycleDetector, Residual,
};

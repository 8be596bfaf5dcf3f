//! The relative-navigation application core (no_std, no heap).
//!
//! - [`executive`]: rate groups and the cycle budget monitor;
//! - [`hal`]: the hardware seams (clock, telemetry sink, telecommand source, gyro, watchdog);
//! - [`config`]: [`AppConfig`], plain data validated at boot;
//! - [`app`]: [`App`], the fixed-rate cycle wiring the components below, generic over the
//!   navigation scalar (single precision, [`FlightReal`], unless named);
//! - [`sensors`]: the sensor manager (drivers, per-sensor state, calibrated observations);
//! - [`navigation`]: the navigation pipeline (GLSDC with near-field feedback, the filter);
//! - [`acquisition`]: the cold GLSDC solve and its feedback passes, spread over cycles;
//! - [`modes`]: the health monitor and the mode in force;
//! - [`downlink`]: framing, message periods and telemetry counters;
//! - [`commanding`]: telecommand counters, calibration upload and dump;
//! - [`events`]: the `Event` telemetry message of app, health and driver events.
//!
//! See `docs/fsw-core.md` for the cycle, the timing and the memory figures.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod acquisition;
pub mod app;
pub mod commanding;
pub mod config;
pub mod downlink;
pub mod events;
pub mod executive;
pub mod hal;
pub mod modes;
pub mod navigation;
pub mod sensors;

pub use app::{App, BootError, Io, LinkCounters, NavSnapshot, SensorPort};
pub use config::{
    AppConfig, AppConfigError, BeaconDivision, BeaconSetup, Fusion, NavTuning, SensorSetup,
    TelemetryPlan, TmFraming,
};

pub use interface::{MAX_BEACONS, MAX_SENSORS};

/// The scalar the navigation numerics (GLSDC, the calibrated inverse, the near-field
/// feedback) run in on the flight part: single precision, which the Cortex-M4F's FPU
/// executes in hardware (double precision is software there, about 40x the instructions;
/// issue 16, docs/port.md). The SIL and the flight image run it; [`App::boot`] names
/// another (`App::<f64>`) for the double-precision reference of the precision test.
pub type FlightReal = f32;

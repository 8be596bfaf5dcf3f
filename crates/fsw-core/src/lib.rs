//! The relative-navigation application core (no_std, no heap).
//!
//! - [`executive`]: rate groups and the cycle budget monitor;
//! - [`hal`]: the hardware seams (clock, telemetry sink, telecommand source, gyro, watchdog);
//! - [`config`]: [`AppConfig`], plain data validated at boot;
//! - [`app`]: [`App`], the fixed-rate cycle wiring driver, calibration, GLSDC, filter,
//!   health and telemetry;
//! - [`events`]: event codes of the `Event` telemetry message.
//!
//! See `docs/fsw-core.md` for the cycle, the timing and the memory figures.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod app;
pub mod config;
pub mod events;
pub mod executive;
pub mod hal;

pub use app::{App, BootError, Io, LinkCounters, NavSnapshot, SensorPort};
pub use config::{
    AppConfig, AppConfigError, BeaconDivision, BeaconSetup, NavTuning, SensorSetup, TelemetryPlan,
    TmFraming,
};

/// Most sensors (the GLSDC capacity).
pub const MAX_SENSORS: usize = glsdc::MAX_SENSORS;
/// Most beacons per target (a Northstar reports at most five, section IV.C).
pub const MAX_BEACONS: usize = glsdc::MAX_BEACONS;

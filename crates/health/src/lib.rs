//! Health monitoring and fault management for the relative-navigation flight software.
//!
//! The power-cycle bias estimate (section V.A.2, eq 5.9) is crate `power-cycle`'s: it is a
//! correction on the measurement path, stepped by the app before this crate's step; this
//! crate reads its outcome (flags and events) from each [`SensorCycle`].
//! - [`sensitivity`]: saturation detection, automatic sensitivity level with hysteresis and
//!   dwell, beacon-power request toward a setpoint, section V.A.3, Table XV.
//! - [`monitor`]: silent / stuck sensors and driver fault counters.
//! - [`mode`]: the navigation mode state machine (Init, Acquire, Track, Coast, Lost, Fault).
//! - [`flags`]: the telemetry flag words and events with stable codes.
//! - [`system`]: [`HealthMonitor::step`], all of the above for all sensors in one call.
//!
//! `#![no_std]`, no allocation, no panics on input: every float that comes in is checked
//! and a non-finite one is discarded and flagged; nothing non-finite is put out.
//! The documentation of the choices (and the mode table) is `docs/health.md`.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod config;
pub mod flags;
pub mod input;
pub mod mode;
mod model_link;
pub mod monitor;
pub mod sensitivity;
pub mod system;

/// Most sensors one chaser carries (the case study uses two, section VI.B).
pub const MAX_SENSORS: usize = interface::MAX_SENSORS;
/// Most beacons one Northstar report carries (section IV.C: 2-5 beacons).
pub const MAX_BEACONS: usize = interface::MAX_BEACONS;

pub use config::ConfigError;
pub use flags::{EventBuffer, HealthEvent, HealthFlags, SensorFlags};
pub use input::{
    CycleInput, DriverEvents, FaultCounters, FilterStatus, FixOutcome, GlsdcStatus, ModeCommand,
    SensorCycle,
};
pub use mode::{FixAttempt, Mode, ModeConfig, ModeInputs, ModeMachine, ModeOutput};
pub use monitor::{MonitorConfig, SensorMonitor};
pub use sensitivity::{
    BeaconPowerConfig, BeaconPowerController, BeaconPowerRequest, PowerReason, SensitivityCommand,
    SensitivityConfig, SensitivityManager, SensitivityMode,
};
pub use system::{HealthConfig, HealthMonitor, HealthOutput, SensorOutput};

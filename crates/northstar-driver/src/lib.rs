//! Northstar II serial driver (flight, `no_std`, no allocation, never panics on input).
//!
//! - [`protocol`]: the project's documented binary protocol (`docs/northstar-protocol.md`):
//!   frame layout, every command of Table XI, responses, measurement reports.
//! - [`parser`]: byte-at-a-time resynchronising parser with fault classification.
//! - [`codec`]: the [`FrameCodec`] seam, so a vendor codec can replace the default
//!   [`NorthstarCodec`].
//! - [`config`]: [`SensorConfig`], validated against Table XI, with timeouts and retries.
//! - [`timing`]: the report timing law (section IV.C: ~6 Hz for 5 beacons at N = 4500)
//!   and the wire time at the configured baud.
//! - [`driver`]: the per-sensor state machine ([`Driver`]): probe, configure with acks,
//!   stream, detect silence and restarts (section V.A.2), count every fault.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod codec;
pub mod config;
pub mod driver;
pub mod parser;
pub mod protocol;
pub mod timing;

pub use codec::{FrameCodec, NorthstarCodec};
pub use config::{ConfigError, LinkTiming, SensorConfig};
pub use driver::{
    Driver, DriverCounters, DriverEvent, DriverOutput, DriverState, FailReason, Report,
    RequestError, RestartCause, Setting,
};
pub use parser::{FrameFault, Parsed, Parser};
pub use protocol::{Command, NackReason, RawBeacon, RawReport, Response, Sensitivity};

//! Ground-side library of the relative-navigation system: command-line plumbing
//! ([`args`]), calibration tables from dumps ([`caldump`]), the telemetry decoding core
//! ([`decode`]), output formats ([`format`], [`columnar`]), packet-definition exports ([`export`], [`xtce`]), plots
//! ([`plots`]) and the telemetry subcommands ([`cli`]) the `ground` binary dispatches to.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod args;
pub mod caldump;
pub mod cli;
pub mod columnar;
pub mod decode;
pub mod export;
pub mod format;
pub mod names;
pub mod plots;
pub mod xtce;

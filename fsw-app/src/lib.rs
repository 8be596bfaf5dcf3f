//! The library of the `fsw-app` binary: the parts that are pure functions of their input,
//! so tests and the fuzz targets (docs/fuzzing.md) call exactly what the binary calls.
//! Today that is the configuration of `fsw-app run` ([`config`]); the binary's commands,
//! devices and links stay in the binary.

pub mod config;

//! The flight image for a Cortex-M4F (QEMU's `mps2-an386`): `fsw-core` on the board's
//! UARTs and timers (no heap, FPU on), and the processor-in-the-loop measurements.
//!
//! - [`board`]: every hardware seam on this board (the one module a port replaces,
//!   docs/port.md);
//! - [`stack`]: stack painting and the high-water mark;
//! - [`figures`]: per-tick instruction counts of the PIL run;
//! - `profile` (feature `profile`): sampled program counters, the instruction mix.
//!
//! Binaries: `flight` (the app on the sensor UARTs, paced by the base tick) and `pil` (the
//! app on a recorded sensor exchange, tests/pil/run.sh).
#![no_std]
#![deny(unsafe_op_in_unsafe_fn)]
#![warn(missing_docs)]

pub mod board;
pub mod figures;
#[cfg(feature = "profile")]
pub mod profile;
pub mod stack;

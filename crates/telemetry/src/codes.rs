//! The codes carried in telemetry fields: the interface vocabulary (crate `interface`),
//! re-exported here so decoders that know only this crate find them where they always were.

pub use interface::codes::*;

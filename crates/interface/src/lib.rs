//! The interface vocabulary of the relative-navigation software (no_std, no heap).
//!
//! One definition of everything more than one crate has to agree on:
//! - [`limits`]: the capacities ([`MAX_SENSORS`], [`MAX_BEACONS`]) every array is sized by;
//! - [`codes`]: the numeric codes carried in telemetry and telecommands (modes, qualities,
//!   sensor states, fix outcomes, severities, events) with their names;
//! - [`field`]: the out-of-range configuration field error every validator returns;
//! - [`wire`]: the narrowing of values to their telemetry fields;
//! - [`Framing`] and [`BeaconDivision`]: the two configuration choices shared by the app,
//!   the SIL and the ground tools.
//!
//! A code that comes off a wire decodes to its enum with [`Unknown`](codes::Mode::Unknown)
//! for a value this build does not know, so a decoder never has to fail or guess; flight
//! code builds only known values. `docs/architecture.md` says which component owns which
//! code.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod codes;
pub mod field;
pub mod limits;
pub mod wire;

pub use codes::{EventCode, FixOutcome, Mode, Quality, SensorState, Severity};
pub use limits::{MAX_BEACONS, MAX_OBSERVATIONS, MAX_SENSORS};

use serde::{Deserialize, Serialize};

/// How telemetry is framed on the downlink. Written in lower case (`"ccsds"`, as command
/// lines and scenario files spell it); the capitalised names older app configurations used
/// are read too.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Framing {
    /// CCSDS Space Packets (the downlink).
    #[serde(alias = "Ccsds")]
    Ccsds,
    /// MAVLink v2 frames (bench serial links).
    #[serde(alias = "Mavlink")]
    Mavlink,
}

/// A framing name that is neither `ccsds` nor `mavlink`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown framing (allowed: ccsds or mavlink)")]
pub struct UnknownFraming;

impl core::str::FromStr for Framing {
    type Err = UnknownFraming;
    fn from_str(s: &str) -> Result<Self, UnknownFraming> {
        if s.eq_ignore_ascii_case("ccsds") {
            Ok(Self::Ccsds)
        } else if s.eq_ignore_ascii_case("mavlink") {
            Ok(Self::Mavlink)
        } else {
            Err(UnknownFraming)
        }
    }
}

impl Framing {
    /// The framing's lower-case name, as command lines and scenario files spell it.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Ccsds => "ccsds",
            Self::Mavlink => "mavlink",
        }
    }
}

impl core::fmt::Display for Framing {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Beacon schedule: one beacon lit at a time, or all at once on their own frequencies.
/// Written in lower case, capitalised names read too (as [`Framing`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BeaconDivision {
    /// Time division (the characterisation's mode, Tables XIII-XIV apply).
    #[serde(alias = "Time")]
    Time,
    /// Frequency division: noisier and correlated (section V.C).
    #[serde(alias = "Frequency")]
    Frequency,
}

impl BeaconDivision {
    /// The wire code (`SetBeaconSchedule::division`).
    pub const fn code(self) -> u8 {
        match self {
            Self::Time => 0,
            Self::Frequency => 1,
        }
    }

    /// The division for a wire code, if it is one.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Time),
            1 => Some(Self::Frequency),
            _ => None,
        }
    }
}

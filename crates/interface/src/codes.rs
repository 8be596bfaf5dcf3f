//! The numeric codes carried in telemetry fields and telecommand arguments, so payloads stay
//! fixed-layout (no enums with data on the wire), with their names for the ground.
//!
//! Each code is an enum with one variant per known value and `Unknown(raw)` for any other:
//! [`Mode::decode`] is total (a decoder keeps what it cannot name), [`Mode::from_code`] gives
//! only known values (for code that must act on the value, such as a telecommand handler),
//! and [`Mode::ALL`] lists the known values in numeric order.

/// Declares a code enum: the known variants with their wire values, `Unknown(repr)`, and
/// `code`, `from_code`, `decode`, `name`, `ALL` and `Display`.
macro_rules! codes {
    ($(#[doc = $doc:literal])* $name:ident : $repr:ty {
        $($(#[doc = $vdoc:literal])* $var:ident = $val:literal,)*
    }) => {
        $(#[doc = $doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
        pub enum $name {
            $($(#[doc = $vdoc])* $var,)*
            /// A value this build does not know (from a newer or corrupted sender).
            Unknown($repr),
        }

        impl $name {
            /// Every known code, in numeric order.
            pub const ALL: &'static [$name] = &[$($name::$var),*];

            /// The wire code.
            pub const fn code(self) -> $repr {
                match self {
                    $($name::$var => $val,)*
                    $name::Unknown(raw) => raw,
                }
            }

            /// The known variant for a wire code, if it is one.
            pub const fn from_code(code: $repr) -> Option<Self> {
                match code {
                    $($val => Some($name::$var),)*
                    _ => None,
                }
            }

            /// The variant for any wire code: a known one, or [`Self::Unknown`].
            pub const fn decode(code: $repr) -> Self {
                match Self::from_code(code) {
                    Some(known) => known,
                    None => $name::Unknown(code),
                }
            }

            /// The variant's name (`"Unknown"` for an unknown code).
            pub const fn name(self) -> &'static str {
                match self {
                    $($name::$var => stringify!($var),)*
                    $name::Unknown(_) => "Unknown",
                }
            }

            /// True for a code this build knows.
            pub const fn is_known(self) -> bool {
                !matches!(self, $name::Unknown(_))
            }
        }

        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                match self {
                    $name::Unknown(raw) => {
                        write!(f, "unknown {} code {}", stringify!($name), raw)
                    }
                    known => f.write_str(known.name()),
                }
            }
        }
    };
}

codes! {
    /// Application / navigation mode (`NavSolution::mode`, `Housekeeping::mode`, `SetMode`).
    /// The mode machine (crate `health`) moves only between the known modes.
    Mode: u8 {
        /// Boot: waiting for the first sensor report.
        Init = 0,
        /// Filter reset; GLSDC runs cold (no warm start) until consecutive good fixes.
        Acquire = 1,
        /// Fixes arrive and pass the filter's gate.
        Track = 2,
        /// No good fix recently: the filter propagates with growing covariance.
        Coast = 3,
        /// Coasted too long: the state is not trusted; re-acquiring.
        Lost = 4,
        /// Non-finite filter state or every sensor failed.
        Fault = 5,
    }
}

codes! {
    /// Quality of a navigation solution (`NavSolution::quality`).
    Quality: u8 {
        /// No valid solution.
        Invalid = 0,
        /// Propagated without recent fixes.
        Coasting = 1,
        /// Fixes fused, covariance above the docking requirement.
        Degraded = 2,
        /// Within the 1 cm / 1 cm/s / 1 deg requirement (section II.D) at 3 sigma.
        Nominal = 3,
    }
}

codes! {
    /// Sensor state (`SensorHealth::state`).
    SensorState: u8 {
        /// Not configured yet.
        Off = 0,
        /// Being configured.
        Configuring = 1,
        /// Delivering frames.
        Running = 2,
        /// No frames within the timeout.
        Silent = 3,
        /// A power cycle was detected; bias being re-estimated (section V.A.2).
        Restarted = 4,
        /// Excluded from the solution.
        Failed = 5,
    }
}

codes! {
    /// What the filter did with a cycle's GLSDC fix (`NavCovariance::fix_outcome`).
    FixOutcome: u8 {
        /// No fix was offered.
        NoFix = 0,
        /// The filter was (re)initialised from the fix (first fix after a reset).
        Initialised = 1,
        /// The fix passed the chi-square gate and was applied.
        Accepted = 2,
        /// The gate rejected the fix.
        Rejected = 3,
    }
}

impl FixOutcome {
    /// True when the filter was offered a fix and judged it (accepted or gated), so the
    /// cycle's NIS is meaningful.
    pub const fn was_gated(self) -> bool {
        matches!(self, Self::Accepted | Self::Rejected)
    }

    /// True when the fix went into the state (initialised it or was accepted).
    pub const fn was_used(self) -> bool {
        matches!(self, Self::Initialised | Self::Accepted)
    }
}

// The macro-built enum cannot carry `#[default]` on one of its variants.
#[allow(clippy::derivable_impls)]
impl Default for FixOutcome {
    fn default() -> Self {
        Self::NoFix
    }
}

codes! {
    /// Event severity (`Event::severity`).
    Severity: u8 {
        /// Informational.
        Info = 0,
        /// Something degraded.
        Warning = 1,
        /// A fault.
        Error = 2,
    }
}

codes! {
    /// Event codes (`Event::code`). Ranges: `0x00xx` application events, `0x01xx` health
    /// events (crate `health`), `0x02xx` sensor-driver events. `arg[0]` is the sensor index
    /// (`0xFF` when the event is not about one sensor); `arg[1]` as each variant says.
    EventCode: u16 {
        /// Mode change (application view): arg[1] `from << 8 | to`.
        ModeChange = 0x0001,
        /// Sensor fault: arg[1] sensor state code.
        SensorFault = 0x0002,
        /// Power cycle detected: arg[1] restart count.
        PowerCycle = 0x0003,
        /// GLSDC did not converge: arg[1] iterations.
        GlsdcDiverged = 0x0004,
        /// Filter reset: arg[1] 0 commanded, 1 automatic.
        FilterReset = 0x0005,
        /// Calibration table applied: arg[0] sensor, arg[1] unit id.
        CalibrationApplied = 0x0006,
        /// Calibration upload failed: arg[1] NackReason code.
        CalibrationRejected = 0x0007,
        /// Cycle overrun: arg[1] cycle time us.
        Overrun = 0x0008,
        /// Line-of-sight fusion (`nav.fusion = "line-of-sight"`) took over from the pose fix
        /// the filter started from: arg[1] the lines of sight accepted that cycle. Sent once
        /// per filter start, never in pose fusion.
        LineOfSightFusion = 0x0009,
        /// Health: the mode machine changed mode, arg[1] `from << 8 | to`.
        ModeChanged = 0x0101,
        /// Health: a restart was seen; the bias estimate is re-armed (section V.A.2).
        RestartArmed = 0x0102,
        /// Health: a whole-field shift was detected without a restart.
        ShiftDetected = 0x0103,
        /// Health: the power-cycle bias estimate converged.
        BiasConverged = 0x0104,
        /// Health: the sensor sent nothing within its timeout.
        SensorSilent = 0x0105,
        /// Health: the sensor speaks again.
        SensorRecovered = 0x0106,
        /// Health: the sensor repeats the same report (stuck).
        SensorStuck = 0x0107,
        /// Health: the driver's fault counters rose too fast.
        FaultCountersHigh = 0x0108,
        /// Health: a beacon saturated the sensor: arg[1] the sensitivity level.
        Saturated = 0x0109,
        /// Health: a sensitivity level was commanded: arg[1] the level.
        SensitivityCommanded = 0x010A,
        /// Health: a beacon power change was requested from the target.
        BeaconPowerRequested = 0x010B,
        /// Health: GLSDC failed repeatedly.
        GlsdcFailed = 0x010C,
        /// Health: the filter gate rejected fixes repeatedly.
        FixRejected = 0x010D,
        /// Health: a non-finite value reached the health monitor.
        NonFinite = 0x010E,
        /// Health: a mode command was refused in the current mode.
        CommandRejected = 0x010F,
        /// Health: an input was refused (out of range, non-finite).
        InputRejected = 0x0110,
        /// Driver: the sensor is configured and streaming.
        DriverConfigured = 0x0201,
        /// Driver: a configuration step failed: arg[1] the setting.
        DriverConfigFailed = 0x0202,
        /// Driver: the sensor restarted: arg[1] the cause.
        DriverRestarted = 0x0203,
        /// Driver: no frames within the timeout.
        DriverSilent = 0x0204,
        /// Driver: frames again after silence.
        DriverRecovered = 0x0205,
        /// Driver: reports were lost: arg[1] how many.
        DriverReportsLost = 0x0206,
        /// Driver: identical reports repeat: arg[1] how many.
        DriverStuckSuspected = 0x0207,
    }
}

impl EventCode {
    /// The event's name qualified by its source, as the ground shows it: `Overrun` (an app
    /// event), `health.SensorSilent`, `driver.Restarted`.
    pub const fn qualified(self) -> QualifiedEvent {
        QualifiedEvent(self)
    }

    /// The component that raises the event: `"app"`, `"health"` or `"driver"`.
    pub const fn source(self) -> &'static str {
        match self.code() >> 8 {
            0 => "app",
            1 => "health",
            2 => "driver",
            _ => "unknown",
        }
    }
}

/// [`EventCode::qualified`]'s display.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QualifiedEvent(EventCode);

impl core::fmt::Display for QualifiedEvent {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let e = self.0;
        match e.source() {
            "app" | "unknown" => write!(f, "{e}"),
            // The driver variants carry their source in the name (`DriverRestarted`) so the
            // enum's names stay unique; qualified, the prefix is the source.
            "driver" => {
                let name = e.name();
                let short = name.strip_prefix("Driver").unwrap_or(name);
                write!(f, "driver.{short}")
            }
            source => write!(f, "{source}.{}", e.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_codes_round_trip_and_others_decode_to_unknown() {
        for m in Mode::ALL {
            assert_eq!(Mode::from_code(m.code()), Some(*m));
            assert_eq!(Mode::decode(m.code()), *m);
        }
        for e in EventCode::ALL {
            assert_eq!(EventCode::decode(e.code()), *e);
        }
        assert_eq!(Mode::from_code(6), None);
        assert_eq!(Mode::decode(6), Mode::Unknown(6));
        assert_eq!(Mode::decode(6).code(), 6);
        assert!(!Mode::decode(6).is_known());
        assert_eq!(EventCode::decode(0), EventCode::Unknown(0));
        assert_eq!(Quality::Nominal.name(), "Nominal");
    }

    #[test]
    fn codes_are_strictly_increasing_so_all_is_in_numeric_order() {
        fn increasing(codes: &[u16]) -> bool {
            codes.windows(2).all(|w| matches!(w, [a, b] if a < b))
        }
        let events: [u16; 32] =
            core::array::from_fn(|i| EventCode::ALL.get(i).map_or(u16::MAX, |e| e.code()));
        assert_eq!(EventCode::ALL.len(), 32);
        assert!(increasing(&events));
        assert_eq!(EventCode::Saturated.source(), "health");
        assert_eq!(EventCode::DriverSilent.source(), "driver");
        assert_eq!(EventCode::Overrun.source(), "app");
    }

    #[test]
    fn qualified_names_say_the_source() {
        extern crate std;
        use std::string::ToString;
        let q = |c: u16| EventCode::decode(c).qualified().to_string();
        assert_eq!(q(0x0008), "Overrun");
        assert_eq!(q(0x0105), "health.SensorSilent");
        assert_eq!(q(0x010B), "health.BeaconPowerRequested");
        assert_eq!(q(0x0201), "driver.Configured");
        assert_eq!(q(0x0203), "driver.Restarted");
        assert_eq!(q(0x0999), "unknown EventCode code 2457");
    }
}

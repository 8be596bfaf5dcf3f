//! The `u8`/`u16` codes carried in telemetry fields, so payloads stay fixed-layout (no
//! enums with data on the wire). The flight app maps its own state machines onto these.

/// Declares a `#[repr(u8/u16)]` code enum with `code()` and `from_code()`.
macro_rules! codes {
    ($(#[doc = $doc:literal])* $name:ident : $repr:ty { $($(#[doc = $vdoc:literal])* $var:ident = $val:literal,)* }) => {
        $(#[doc = $doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        #[repr($repr)]
        pub enum $name {
            $($(#[doc = $vdoc])* $var = $val,)*
        }

        impl $name {
            /// Every code, in numeric order.
            pub const ALL: &'static [$name] = &[$($name::$var),*];

            /// The wire code.
            pub const fn code(self) -> $repr {
                self as $repr
            }

            /// The variant for a wire code, if it is one.
            pub const fn from_code(code: $repr) -> Option<Self> {
                match code {
                    $($val => Some($name::$var),)*
                    _ => None,
                }
            }

            /// The variant's name.
            pub const fn name(self) -> &'static str {
                match self {
                    $($name::$var => stringify!($var),)*
                }
            }
        }
    };
}

codes! {
    /// Application / navigation mode (`NavSolution::mode`, `Housekeeping::mode`, `SetMode`).
    Mode: u8 {
        /// Boot: waiting for the first sensor report.
        Init = 0,
        /// Filter reset; GLSDC runs cold until consecutive good fixes.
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
    /// Event codes (`Event::code`); `arg` meaning per code.
    EventCode: u16 {
        /// Mode change: arg[0] old mode, arg[1] new mode.
        ModeChange = 1,
        /// Sensor fault: arg[0] sensor, arg[1] sensor state code.
        SensorFault = 2,
        /// Power cycle detected: arg[0] sensor, arg[1] restart count.
        PowerCycle = 3,
        /// GLSDC did not converge: arg[0] iterations, arg[1] measurements.
        GlsdcDiverged = 4,
        /// Filter reset: arg[0] 0 commanded, 1 automatic.
        FilterReset = 5,
        /// Calibration table applied: arg[0] table CRC-32, arg[1] length.
        CalibrationApplied = 6,
        /// Calibration upload failed: arg[0] NackReason code.
        CalibrationRejected = 7,
        /// Cycle overrun: arg[0] cycle time us, arg[1] cycle count.
        Overrun = 8,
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
    /// Health-monitor events: the low byte of `Event::code` in `0x0100..0x01FF` (the app
    /// adds the 0x0100 base, docs/fsw-core.md). Mirrors `health::HealthEvent::code()`; the
    /// ground names decoded events from this list.
    HealthEventCode: u8 {
        /// The mode changed (`arg[1]` = from << 8 | to).
        ModeChanged = 1,
        /// A sensor restart armed the bias re-estimation (eq 5.9).
        RestartArmed = 2,
        /// The residual CUSUM detected a whole-field shift (section V.A.2).
        ShiftDetected = 3,
        /// The bias estimate converged.
        BiasConverged = 4,
        /// A sensor went silent.
        SensorSilent = 5,
        /// A sensor reports again.
        SensorRecovered = 6,
        /// Identical reports repeated: sensor stuck.
        SensorStuck = 7,
        /// Driver fault counters over threshold.
        FaultCountersHigh = 8,
        /// Intensity at saturation for the level in force.
        Saturated = 9,
        /// A sensitivity level command was issued.
        SensitivityCommanded = 10,
        /// A beacon-power request was issued.
        BeaconPowerRequested = 11,
        /// GLSDC failed although data were present.
        GlsdcFailed = 12,
        /// The filter gated out a fix.
        FixRejected = 13,
        /// A non-finite value was discarded.
        NonFinite = 14,
        /// A mode command was rejected.
        CommandRejected = 15,
        /// Input named an unknown sensor.
        InputRejected = 16,
    }
}

codes! {
    /// Sensor-driver events: the low byte of `Event::code` in `0x0200..0x02FF` (the app
    /// adds the 0x0200 base, docs/fsw-core.md).
    DriverEventCode: u8 {
        /// The sensor was configured.
        Configured = 1,
        /// A configuration setting failed (`arg[1]` = the setting).
        ConfigFailed = 2,
        /// The sensor restarted (`arg[1]` = the cause).
        Restarted = 3,
        /// No reports within the timeout.
        Silent = 4,
        /// Reports again.
        Recovered = 5,
        /// Reports lost (`arg[1]` = how many).
        ReportsLost = 6,
        /// Identical reports repeated (`arg[1]` = how many).
        StuckSuspected = 7,
    }
}

codes! {
    /// What the filter made of this cycle's GLSDC fix (`NavCovariance::fix_outcome`).
    FixOutcome: u8 {
        /// No fix this cycle.
        NoFix = 0,
        /// The fix initialised the filter.
        Initialised = 1,
        /// The fix passed the gate and was fused.
        Accepted = 2,
        /// The fix was gated out.
        Rejected = 3,
    }
}

/// Base of the health-monitor events in `Event::code` (the app's `events::HEALTH_BASE`).
pub const HEALTH_EVENT_BASE: u16 = 0x0100;
/// Base of the sensor-driver events in `Event::code` (the app's `events::DRIVER_BASE`).
pub const DRIVER_EVENT_BASE: u16 = 0x0200;

/// What an `Event::code` is, by its range: an application event, a health-monitor event
/// or a driver event. `Display` gives its name: `GlsdcDiverged`, `health.SensorSilent`,
/// `driver.Restarted`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventName {
    /// `0x0001..0x00FF`.
    App(EventCode),
    /// `0x0100 | c`.
    Health(HealthEventCode),
    /// `0x0200 | c`.
    Driver(DriverEventCode),
}

impl EventName {
    /// The event of a code, if the code is in one of the lists.
    pub const fn from_code(code: u16) -> Option<Self> {
        let low = (code & 0xFF) as u8;
        match code & 0xFF00 {
            0 => match EventCode::from_code(code) {
                Some(e) => Some(Self::App(e)),
                None => None,
            },
            HEALTH_EVENT_BASE => match HealthEventCode::from_code(low) {
                Some(e) => Some(Self::Health(e)),
                None => None,
            },
            DRIVER_EVENT_BASE => match DriverEventCode::from_code(low) {
                Some(e) => Some(Self::Driver(e)),
                None => None,
            },
            _ => None,
        }
    }

    /// The wire code.
    pub const fn code(self) -> u16 {
        match self {
            Self::App(e) => e.code(),
            Self::Health(e) => HEALTH_EVENT_BASE | e.code() as u16,
            Self::Driver(e) => DRIVER_EVENT_BASE | e.code() as u16,
        }
    }
}

impl core::fmt::Display for EventName {
    fn fmt(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        match self {
            Self::App(e) => f.write_str(e.name()),
            Self::Health(e) => write!(f, "health.{}", e.name()),
            Self::Driver(e) => write!(f, "driver.{}", e.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_reject_unknown() {
        for m in Mode::ALL {
            assert_eq!(Mode::from_code(m.code()), Some(*m));
        }
        for e in EventCode::ALL {
            assert_eq!(EventCode::from_code(e.code()), Some(*e));
        }
        assert_eq!(Mode::from_code(6), None);
        assert_eq!(EventCode::from_code(0), None);
        assert_eq!(Quality::Nominal.name(), "Nominal");
        assert_eq!(
            HealthEventCode::from_code(16),
            Some(HealthEventCode::InputRejected)
        );
        assert_eq!(DriverEventCode::ALL.len(), 7);
        assert_eq!(
            FixOutcome::from_code(3).map(FixOutcome::name),
            Some("Rejected")
        );
    }
}

//! Event codes of the `Event` telemetry message, and the mapping from the health
//! monitor's and the drivers' events onto them.
//!
//! Code ranges (`docs/fsw-core.md` has the table):
//! - `0x0001..0x00FF`: application events ([`telemetry::codes::EventCode`]);
//! - `0x0100 | c`: health event with `health::HealthEvent::code() == c`;
//! - `0x0200 | c`: driver event (see [`driver_event`]).
//!
//! `arg[0]` is the sensor index (`0xFF` when the event is not about one sensor); `arg[1]`
//! carries the event's number (a level, the modes `from << 8 | to`, a count).

use health::HealthEvent;
use northstar_driver::DriverEvent;
use telemetry::codes::{EventCode, Severity};
use telemetry::Event;

/// `arg[0]` of an event not tied to a sensor.
pub const NO_SENSOR: u32 = 0xFF;
/// Base of the health event codes.
pub const HEALTH_BASE: u16 = 0x0100;
/// Base of the driver event codes.
pub const DRIVER_BASE: u16 = 0x0200;

/// An application event.
pub fn app_event(
    time_us: u64,
    code: EventCode,
    sensor: u32,
    arg: u32,
    severity: Severity,
) -> Event {
    Event {
        time_us,
        arg: [sensor, arg],
        code: code.code(),
        severity: severity.code(),
    }
}

/// The telemetry event of a health event.
pub fn health_event(time_us: u64, e: &HealthEvent) -> Event {
    let sensor = e.sensor().map_or(NO_SENSOR, |s| u32::from(s.0));
    let (arg, severity) = match *e {
        HealthEvent::ModeChanged { from, to } => (
            u32::from(from.code()) << 8 | u32::from(to.code()),
            Severity::Info,
        ),
        HealthEvent::Saturated { level, .. } => (u32::from(level.number()), Severity::Warning),
        HealthEvent::SensitivityCommanded { level, .. } => {
            (u32::from(level.number()), Severity::Info)
        }
        HealthEvent::RestartArmed { .. }
        | HealthEvent::ShiftDetected { .. }
        | HealthEvent::SensorSilent { .. }
        | HealthEvent::SensorStuck { .. }
        | HealthEvent::FaultCountersHigh { .. }
        | HealthEvent::GlsdcFailed
        | HealthEvent::FixRejected
        | HealthEvent::InputRejected
        | HealthEvent::CommandRejected { .. } => (0, Severity::Warning),
        HealthEvent::NonFinite { .. } => (0, Severity::Error),
        HealthEvent::BiasConverged { .. }
        | HealthEvent::SensorRecovered { .. }
        | HealthEvent::BeaconPowerRequested => (0, Severity::Info),
    };
    Event {
        time_us,
        arg: [sensor, arg],
        code: HEALTH_BASE | u16::from(e.code()),
        severity: severity.code(),
    }
}

/// The telemetry event of a driver event, if it is one the ground needs (baud switches
/// and firmware answers are routine and only counted).
pub fn driver_event(time_us: u64, sensor: u8, e: &DriverEvent) -> Option<Event> {
    let (c, arg, severity) = match *e {
        DriverEvent::Configured => (1, 0, Severity::Info),
        DriverEvent::ConfigFailed { setting, .. } => (2, setting as u32, Severity::Error),
        DriverEvent::Restarted { cause } => (3, cause as u32, Severity::Warning),
        DriverEvent::Silent => (4, 0, Severity::Warning),
        DriverEvent::Recovered => (5, 0, Severity::Info),
        DriverEvent::ReportsLost { count } => (6, u32::from(count), Severity::Warning),
        DriverEvent::StuckSuspected { repeats } => (7, u32::from(repeats), Severity::Warning),
        DriverEvent::SetPortBaud { .. } | DriverEvent::Firmware { .. } => return None,
    };
    Some(Event {
        time_us,
        arg: [u32::from(sensor), arg],
        code: DRIVER_BASE | c,
        severity: severity.code(),
    })
}

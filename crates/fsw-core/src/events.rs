//! The `Event` telemetry message: the mapping from the health monitor's and the drivers'
//! events onto the vocabulary's [`EventCode`]s (ranges `0x00xx` app, `0x01xx` health,
//! `0x02xx` driver; `docs/fsw-core.md` has the table), and the beacon-power request.
//!
//! `arg[0]` is the sensor index (`0xFF` when the event is not about one sensor); `arg[1]`
//! carries the event's number (a level, the modes `from << 8 | to`, a count).

use crate::config::BeaconSetup;
use health::{BeaconPowerRequest, HealthEvent, PowerReason};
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
    app_event(time_us, e.code(), sensor, arg, severity)
}

/// The telemetry event of a driver event, if it is one the ground needs (baud switches
/// and firmware answers are routine and only counted).
pub fn driver_event(time_us: u64, sensor: u8, e: &DriverEvent) -> Option<Event> {
    let (code, arg, severity) = match *e {
        DriverEvent::Configured => (EventCode::DriverConfigured, 0, Severity::Info),
        DriverEvent::ConfigFailed { setting, .. } => (
            EventCode::DriverConfigFailed,
            setting as u32,
            Severity::Error,
        ),
        DriverEvent::Restarted { cause } => {
            (EventCode::DriverRestarted, cause as u32, Severity::Warning)
        }
        DriverEvent::Silent => (EventCode::DriverSilent, 0, Severity::Warning),
        DriverEvent::Recovered => (EventCode::DriverRecovered, 0, Severity::Info),
        DriverEvent::ReportsLost { count } => (
            EventCode::DriverReportsLost,
            u32::from(count),
            Severity::Warning,
        ),
        DriverEvent::StuckSuspected { repeats } => (
            EventCode::DriverStuckSuspected,
            u32::from(repeats),
            Severity::Warning,
        ),
        DriverEvent::SetPortBaud { .. } | DriverEvent::Firmware { .. } => return None,
    };
    Some(app_event(time_us, code, u32::from(sensor), arg, severity))
}

/// The `BeaconPowerRequest` field `reason` of a health request's reason (the values the
/// catalog documents: 0 operator, 1 saturation, 2 too faint, 3 above the setpoint).
pub fn power_reason_code(reason: PowerReason) -> u8 {
    match reason {
        PowerReason::Saturation => 1,
        PowerReason::TooFaint => 2,
        PowerReason::AboveSetpoint => 3,
    }
}

/// The `BeaconPowerRequest` of a health request: the same power for every configured
/// beacon, and why ([`power_reason_code`]).
pub fn beacon_power_message(
    time_us: u64,
    req: &BeaconPowerRequest,
    beacons: &[BeaconSetup],
) -> telemetry::BeaconPowerRequest {
    let mut msg = telemetry::BeaconPowerRequest {
        time_us,
        frequency_id: [telemetry::tc::UNUSED_SLOT; telemetry::MAX_BEACONS],
        power_pct: [0; telemetry::MAX_BEACONS],
        reason: power_reason_code(req.reason),
    };
    // Saturating by design: a ratio above 2.55 asks for the most the field can say.
    let pct = interface::wire::saturating_u8(f64::from(req.power_ratio) * 100.0);
    let slots = msg.frequency_id.iter_mut().zip(msg.power_pct.iter_mut());
    for (b, (f, p)) in beacons.iter().zip(slots) {
        *f = b.frequency.index();
        *p = pct;
    }
    msg
}

//! The ground's one vocabulary for the codes telemetry carries: event codes, modes, nack
//! reasons, sensor states, fix outcomes, qualities, severities and telecommand codes. The
//! decoder's summary, JSON output, `ground command list` and the XTCE enumerations all
//! take their names from here, and every name comes from the `telemetry` crate's code
//! enums (`telemetry::codes`, `telemetry::tc`), never from a copy.

use telemetry::codes::{EventCode, FixOutcome, Mode, Quality, SensorState, Severity};
use telemetry::tc::{command_def, NackReason};

/// The name of an `Event::code` (`EventCode::qualified`): `GlsdcDiverged`,
/// `health.SensorSilent`, `driver.Restarted`; `None` for a code no list has.
pub fn event_name(code: u16) -> Option<String> {
    EventCode::from_code(code).map(|e| e.qualified().to_string())
}

/// The mode transition an event reports, `(from, to)`, if it is a mode change
/// (`arg[1]` = from << 8 | to, fsw-core `events::health_event`).
pub fn mode_change(code: u16, arg1: u32) -> Option<(u8, u8)> {
    let is_change = matches!(
        EventCode::decode(code),
        EventCode::ModeChange | EventCode::ModeChanged
    );
    is_change.then_some(((arg1 >> 8) as u8, arg1 as u8))
}

/// A nack reason's name (`CommandAck::reason`).
pub fn nack_reason_name(code: u8) -> Option<String> {
    NackReason::from_code(code).map(nack_name)
}

/// The name of a nack reason. `NackReason` has no name function of its own; its variants
/// carry no data, so the derived `Debug` text is exactly the variant name.
fn nack_name(r: NackReason) -> String {
    format!("{r:?}")
}

/// Every (code, name) of a code list, for enumerations (XTCE, MAVLink XML).
pub fn enumeration(list: CodeList) -> Vec<(u32, String)> {
    fn all<T: Copy, N: Into<String>>(items: &[T], f: impl Fn(T) -> (u32, N)) -> Vec<(u32, String)> {
        items
            .iter()
            .map(|&x| {
                let (c, n) = f(x);
                (c, n.into())
            })
            .collect()
    }
    match list {
        CodeList::Mode => all(Mode::ALL, |m| (m.code().into(), m.name())),
        CodeList::Quality => all(Quality::ALL, |m| (m.code().into(), m.name())),
        CodeList::SensorState => all(SensorState::ALL, |m| (m.code().into(), m.name())),
        CodeList::Severity => all(Severity::ALL, |m| (m.code().into(), m.name())),
        CodeList::FixOutcome => all(FixOutcome::ALL, |m| (m.code().into(), m.name())),
        CodeList::NackReason => all(&NackReason::ALL, |r| (r.code().into(), nack_name(r))),
        CodeList::Command => telemetry::tc::COMMANDS
            .iter()
            .map(|c| (u32::from(c.code), c.name.to_string()))
            .collect(),
        CodeList::Event => all(EventCode::ALL, |e| {
            (u32::from(e.code()), e.qualified().to_string())
        }),
    }
}

/// The code lists of the telemetry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CodeList {
    /// `Mode`.
    Mode,
    /// `Quality`.
    Quality,
    /// `SensorState`.
    SensorState,
    /// `Severity`.
    Severity,
    /// `FixOutcome`.
    FixOutcome,
    /// `NackReason`.
    NackReason,
    /// Telecommand codes.
    Command,
    /// `Event::code`.
    Event,
}

/// The code list a field carries, by message and field name.
pub fn field_codes(message: &str, field: &str) -> Option<CodeList> {
    Some(match (message, field) {
        ("NavSolution" | "Housekeeping", "mode") => CodeList::Mode,
        ("SetMode", "mode") => CodeList::Mode,
        ("NavSolution", "quality") => CodeList::Quality,
        ("SensorHealth", "state") => CodeList::SensorState,
        ("Event", "severity") => CodeList::Severity,
        ("Event", "code") => CodeList::Event,
        ("NavCovariance", "fix_outcome") => CodeList::FixOutcome,
        ("CommandAck", "reason") => CodeList::NackReason,
        ("CommandAck", "command") => CodeList::Command,
        _ => return None,
    })
}

/// The name of `value` in the code list of `message.field`, if the field carries codes and
/// the value is one of them.
pub fn code_name(message: &str, field: &str, value: u64) -> Option<String> {
    let list = field_codes(message, field)?;
    let small = u8::try_from(value).ok();
    match list {
        CodeList::Event => event_name(u16::try_from(value).ok()?),
        CodeList::Command => command_def(small?).map(|c| c.name.to_string()),
        CodeList::NackReason => nack_reason_name(small?),
        other => enumeration(other)
            .into_iter()
            .find(|(c, _)| u64::from(*c) == value)
            .map(|(_, n)| n),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_list_round_trips_through_its_names() {
        for list in [
            CodeList::Mode,
            CodeList::Quality,
            CodeList::SensorState,
            CodeList::Severity,
            CodeList::FixOutcome,
            CodeList::NackReason,
            CodeList::Command,
            CodeList::Event,
        ] {
            let e = enumeration(list);
            assert!(!e.is_empty(), "{list:?}");
            let mut names: Vec<&String> = e.iter().map(|(_, n)| n).collect();
            names.sort();
            names.dedup();
            assert_eq!(names.len(), e.len(), "{list:?}: names repeat");
        }
        // Nack names are bare identifiers (no Debug structure leaks through).
        for r in NackReason::ALL {
            let n = nack_name(r);
            assert!(n.chars().all(|c| c.is_ascii_alphanumeric()), "{n}");
        }
    }

    #[test]
    fn event_codes_are_named_by_range() {
        assert_eq!(event_name(4).as_deref(), Some("GlsdcDiverged"));
        assert_eq!(event_name(0x105).as_deref(), Some("health.SensorSilent"));
        assert_eq!(
            event_name(0x10B).as_deref(),
            Some("health.BeaconPowerRequested")
        );
        assert_eq!(event_name(0x201).as_deref(), Some("driver.Configured"));
        assert_eq!(event_name(0x0300), None);
        assert_eq!(event_name(0x1FF), None);
        assert_eq!(mode_change(0x101, 1 << 8 | 2), Some((1, 2)));
        assert_eq!(mode_change(0x105, 1 << 8 | 2), None);
        assert_eq!(
            code_name("NavSolution", "mode", 2).as_deref(),
            Some("Track")
        );
        assert_eq!(
            code_name("CommandAck", "reason", 12).as_deref(),
            Some("TableRejected")
        );
        assert_eq!(
            code_name("CommandAck", "command", 6).as_deref(),
            Some("SetMode")
        );
        assert_eq!(code_name("NavSolution", "mode", 99), None);
        assert_eq!(code_name("NavSolution", "time_us", 2), None);
    }
}

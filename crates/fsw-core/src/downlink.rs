//! The downlink component: framing, per-message periods and the telemetry counters.
//!
//! Every packet the app sends goes through [`Downlink::send`], which frames it in the
//! configured framing (CCSDS Space Packets or MAVLink v2, `docs/telemetry.md`) and counts it
//! as sent or dropped. It owns the `SetTelemetryRate` telecommand.

use crate::config::{Framing, TelemetryPlan};
use crate::hal::TelemetrySink;
use telemetry::catalog::Message as _;
use telemetry::tc::SetTelemetryRate;
use telemetry::{CcsdsFramer, Cuc, MavlinkFramer, NackReason, TmMessage};

enum Framer {
    Ccsds(CcsdsFramer),
    Mavlink(MavlinkFramer),
}

/// A periodic telemetry message, counted in its own group's cycles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Periodic {
    /// `NavSolution` and `NavCovariance`, every N navigation cycles.
    Nav,
    /// `RawMeasurements`, every N navigation cycles.
    Raw,
    /// `GlsdcStatus`, every N navigation cycles that solved.
    Glsdc,
    /// `SensorHealth`, every N housekeeping cycles.
    Health,
    /// `Housekeeping`, every N housekeeping cycles.
    Housekeeping,
}

/// Per-message downlink periods (0: off), changeable by telecommand.
#[derive(Clone, Copy, Debug)]
struct Periods {
    nav: u16,
    raw: u16,
    glsdc: u16,
    health: u16,
    housekeeping: u16,
}

/// Packets sent and dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DownlinkCounters {
    /// Packets handed to the sink.
    pub sent: u32,
    /// Packets the sink refused or that could not be framed.
    pub dropped: u32,
}

/// The downlink component.
pub struct Downlink {
    framer: Framer,
    periods: Periods,
    counters: DownlinkCounters,
}

impl Downlink {
    /// The downlink for a telemetry plan.
    pub fn new(plan: &TelemetryPlan) -> Self {
        let framer = match plan.framing {
            Framing::Ccsds => Framer::Ccsds(CcsdsFramer::new()),
            Framing::Mavlink => Framer::Mavlink(MavlinkFramer::new(
                plan.mavlink_system_id,
                plan.mavlink_component_id,
            )),
        };
        let periods = Periods {
            nav: plan.nav_every,
            raw: plan.raw_every,
            glsdc: plan.glsdc_every,
            health: plan.health_every,
            housekeeping: plan.housekeeping_every,
        };
        Self {
            framer,
            periods,
            counters: DownlinkCounters::default(),
        }
    }

    /// Frames `msg` and hands it to the sink, counting it as sent or dropped (a sink that
    /// refuses it, or a message that does not frame).
    pub fn send(&mut self, msg: &TmMessage, now_us: u64, sink: &mut dyn TelemetrySink) {
        let mut buf = [0u8; telemetry::MAX_PACKET_LEN];
        let framed = match &mut self.framer {
            Framer::Ccsds(f) => f.frame_tm(msg, Cuc::from_us(now_us), &mut buf),
            Framer::Mavlink(f) => f.frame(msg, &mut buf),
        };
        let c = &mut self.counters;
        match framed {
            Ok(n) if sink.send(buf.get(..n).unwrap_or(&[])) => c.sent = c.sent.saturating_add(1),
            _ => c.dropped = c.dropped.saturating_add(1),
        }
    }

    /// True when `message` goes down on its group's `count`-th cycle.
    pub fn due(&self, message: Periodic, count: u64) -> bool {
        let period = match message {
            Periodic::Nav => self.periods.nav,
            Periodic::Raw => self.periods.raw,
            Periodic::Glsdc => self.periods.glsdc,
            Periodic::Health => self.periods.health,
            Periodic::Housekeeping => self.periods.housekeeping,
        };
        due_every(count, period)
    }

    /// `SetTelemetryRate`: a new period for the message with that APID.
    pub fn set_rate(&mut self, c: &SetTelemetryRate) -> Result<(), NackReason> {
        let p = &mut self.periods;
        let target = match c.apid {
            a if a == telemetry::NavSolution::DEF.apid => &mut p.nav,
            a if a == telemetry::RawMeasurements::DEF.apid => &mut p.raw,
            a if a == telemetry::GlsdcStatus::DEF.apid => &mut p.glsdc,
            a if a == telemetry::SensorHealth::DEF.apid => &mut p.health,
            a if a == telemetry::Housekeeping::DEF.apid => &mut p.housekeeping,
            _ => return Err(NackReason::BadArgument),
        };
        *target = c.period_cycles;
        Ok(())
    }

    /// Packets sent and dropped so far.
    pub fn counters(&self) -> DownlinkCounters {
        self.counters
    }
}

/// True on every `period`-th count (never for a period of 0: the message is off).
fn due_every(count: u64, period: u16) -> bool {
    period > 0 && count.is_multiple_of(u64::from(period))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_period_of_n_is_due_on_every_nth_count_and_zero_never() {
        let due: [bool; 7] = core::array::from_fn(|k| due_every(k as u64, 3));
        assert_eq!(due, [true, false, false, true, false, false, true]);
        assert!((0..100).all(|k| !due_every(k, 0)));
    }
}

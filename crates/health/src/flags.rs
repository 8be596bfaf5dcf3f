//! Telemetry vocabulary: named flag bits (a level, true while the condition holds) and
//! events (an edge, emitted once when something happens), each with a stable numeric code.

use crate::mode::Mode;
use interface::EventCode;
use nav_types::{SensitivityLevel, SensorId};
use serde::{Deserialize, Serialize};

macro_rules! bitfield {
    ($(#[$m:meta])* $name:ident($int:ty) { $($(#[$fm:meta])* $flag:ident = $bit:expr;)* }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
        pub struct $name(pub $int);
        impl $name {
            $($(#[$fm])* pub const $flag: Self = Self(1 << $bit);)*
            /// No flag set.
            pub const EMPTY: Self = Self(0);
            /// True when every bit of `other` is set.
            pub const fn contains(self, other: Self) -> bool { self.0 & other.0 == other.0 }
            /// True when any bit of `other` is set.
            pub const fn intersects(self, other: Self) -> bool { self.0 & other.0 != 0 }
            /// Sets or clears the bits of `other`.
            pub fn set(&mut self, other: Self, on: bool) {
                if on { self.0 |= other.0 } else { self.0 &= !other.0 }
            }
            /// The raw telemetry word.
            pub const fn bits(self) -> $int { self.0 }
        }
        impl core::ops::BitOr for $name {
            type Output = Self;
            fn bitor(self, rhs: Self) -> Self { Self(self.0 | rhs.0) }
        }
        impl core::ops::BitOrAssign for $name {
            fn bitor_assign(&mut self, rhs: Self) { self.0 |= rhs.0 }
        }
    };
}

bitfield! {
    /// Per-sensor health word (u16 in telemetry).
    SensorFlags(u16) {
        /// No report for longer than the silence timeout, or the driver says silent.
        SILENT = 0;
        /// The same report repeated `stuck_repeats` times.
        STUCK = 1;
        /// Driver fault counters grew by more than the threshold within one window.
        FAULT_COUNTERS = 2;
        /// A beacon reached the saturation intensity of the level in force (section V.A.3).
        SATURATED = 3;
        /// Power-cycle bias unknown: X/Y covariance inflated by R_bias (eq 5.9).
        BIAS_ESTIMATING = 4;
        /// Bias estimate converged and offered as a correction.
        BIAS_CORRECTED = 5;
        /// The whole-field shift is not observable this cycle (single sensor).
        BIAS_UNOBSERVABLE = 6;
        /// A shift was detected from residuals this cycle.
        SHIFT_DETECTED = 7;
        /// A driver restart was reported this cycle.
        RESTARTED = 8;
        /// A non-finite value from this sensor was discarded this cycle.
        NON_FINITE = 9;
        /// A sensitivity level command is awaiting confirmation.
        LEVEL_PENDING = 10;
        /// Input named a beacon/sensor inconsistently (e.g. residual without measurement).
        INPUT_REJECTED = 11;
    }
}

bitfield! {
    /// System health word (u16 in telemetry).
    HealthFlags(u16) {
        /// GLSDC did not give a pose this cycle although data were there.
        GLSDC_FAILED = 0;
        /// The filter's innovation gate rejected the fix this cycle.
        FIX_REJECTED = 1;
        /// A non-finite value was found in the input and discarded.
        NON_FINITE_INPUT = 2;
        /// Every configured sensor is silent, stuck or faulty.
        ALL_SENSORS_FAILED = 3;
        /// Only one sensor sees the target: power-cycle shifts are unobservable.
        SINGLE_SENSOR = 4;
        /// Some sensor has an unestimated power-cycle bias (R_bias in force).
        BIAS_UNKNOWN = 5;
        /// Some sensor is saturated.
        SATURATION = 6;
        /// Some sensor is silent or stuck.
        SENSOR_DEGRADED = 7;
        /// Mode is Coast: the state is propagated without fixes.
        COASTING = 8;
        /// Mode is Lost.
        LOST = 9;
        /// Mode is Fault.
        FAULT = 10;
        /// Events were dropped this cycle because the buffer was full.
        EVENTS_DROPPED = 11;
        /// The input named a sensor outside the configuration; it was ignored.
        INPUT_REJECTED = 12;
        /// A mode command was rejected.
        COMMAND_REJECTED = 13;
    }
}

/// Why a mode command was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CommandRejection {
    /// Track or Coast requested while the filter holds no fix since its last reset.
    FilterNotInitialised,
    /// Fault cannot be commanded; it is entered only on a fault condition.
    NotCommandable,
}

/// Where a discarded non-finite value came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NonFiniteSource {
    /// A post-fit residual or its sigma.
    Residual,
    /// An applied bias correction echoed by the app.
    AppliedCorrection,
    /// The filter's NIS or state.
    Filter,
}

/// One telemetry event. `code()` is the stable u8 the telemetry catalog carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum HealthEvent {
    /// The mode changed.
    ModeChanged {
        /// Previous mode.
        from: Mode,
        /// New mode.
        to: Mode,
    },
    /// The driver reported a restart: R_bias armed (eq 5.9).
    RestartArmed {
        /// Sensor.
        sensor: SensorId,
    },
    /// The residual CUSUM detected a whole-field shift (section V.A.2).
    ShiftDetected {
        /// Sensor.
        sensor: SensorId,
    },
    /// The bias estimate converged and is offered as a correction.
    BiasConverged {
        /// Sensor.
        sensor: SensorId,
    },
    /// The sensor went silent.
    SensorSilent {
        /// Sensor.
        sensor: SensorId,
    },
    /// The sensor reports again.
    SensorRecovered {
        /// Sensor.
        sensor: SensorId,
    },
    /// Identical reports repeated: sensor stuck.
    SensorStuck {
        /// Sensor.
        sensor: SensorId,
    },
    /// Driver fault counters over threshold.
    FaultCountersHigh {
        /// Sensor.
        sensor: SensorId,
    },
    /// Intensity at saturation for the level in force.
    Saturated {
        /// Sensor.
        sensor: SensorId,
        /// Level in force.
        level: SensitivityLevel,
    },
    /// A sensitivity level command was issued.
    SensitivityCommanded {
        /// Sensor.
        sensor: SensorId,
        /// Requested level.
        level: SensitivityLevel,
    },
    /// A beacon-power request was issued.
    BeaconPowerRequested,
    /// GLSDC failed although data were present.
    GlsdcFailed,
    /// The filter gated out a fix.
    FixRejected,
    /// A non-finite value was discarded.
    NonFinite {
        /// Where.
        source: NonFiniteSource,
    },
    /// A mode command was rejected.
    CommandRejected {
        /// Why.
        reason: CommandRejection,
    },
    /// Input named an unknown sensor.
    InputRejected,
}

impl HealthEvent {
    /// The event's code in the interface vocabulary (`0x01xx`, health events).
    pub const fn code(&self) -> EventCode {
        match self {
            Self::ModeChanged { .. } => EventCode::ModeChanged,
            Self::RestartArmed { .. } => EventCode::RestartArmed,
            Self::ShiftDetected { .. } => EventCode::ShiftDetected,
            Self::BiasConverged { .. } => EventCode::BiasConverged,
            Self::SensorSilent { .. } => EventCode::SensorSilent,
            Self::SensorRecovered { .. } => EventCode::SensorRecovered,
            Self::SensorStuck { .. } => EventCode::SensorStuck,
            Self::FaultCountersHigh { .. } => EventCode::FaultCountersHigh,
            Self::Saturated { .. } => EventCode::Saturated,
            Self::SensitivityCommanded { .. } => EventCode::SensitivityCommanded,
            Self::BeaconPowerRequested => EventCode::BeaconPowerRequested,
            Self::GlsdcFailed => EventCode::GlsdcFailed,
            Self::FixRejected => EventCode::FixRejected,
            Self::NonFinite { .. } => EventCode::NonFinite,
            Self::CommandRejected { .. } => EventCode::CommandRejected,
            Self::InputRejected => EventCode::InputRejected,
        }
    }

    /// The sensor the event is about, if any.
    pub const fn sensor(&self) -> Option<SensorId> {
        match *self {
            Self::RestartArmed { sensor }
            | Self::ShiftDetected { sensor }
            | Self::BiasConverged { sensor }
            | Self::SensorSilent { sensor }
            | Self::SensorRecovered { sensor }
            | Self::SensorStuck { sensor }
            | Self::FaultCountersHigh { sensor }
            | Self::Saturated { sensor, .. }
            | Self::SensitivityCommanded { sensor, .. } => Some(sensor),
            _ => None,
        }
    }
}

/// Capacity of the per-cycle event buffer.
pub const EVENT_CAPACITY: usize = 16;

/// Fixed-capacity event list for one cycle; overflow is counted, never silent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EventBuffer {
    events: [Option<HealthEvent>; EVENT_CAPACITY],
    len: u8,
    dropped: u16,
}

impl Default for EventBuffer {
    fn default() -> Self {
        Self::new()
    }
}

impl EventBuffer {
    /// Empty buffer.
    pub const fn new() -> Self {
        Self {
            events: [None; EVENT_CAPACITY],
            len: 0,
            dropped: 0,
        }
    }

    /// Appends an event, or counts it as dropped when full.
    pub fn push(&mut self, event: HealthEvent) {
        match self.events.get_mut(self.len as usize) {
            Some(slot) => {
                *slot = Some(event);
                self.len += 1;
            }
            None => self.dropped = self.dropped.saturating_add(1),
        }
    }

    /// The events of this cycle, in order.
    pub fn iter(&self) -> impl Iterator<Item = &HealthEvent> {
        self.events.iter().take(self.len as usize).flatten()
    }

    /// Number of events held.
    pub const fn len(&self) -> usize {
        self.len as usize
    }

    /// True when no event is held.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Events that did not fit this cycle.
    pub const fn dropped(&self) -> u16 {
        self.dropped
    }

    /// True if an event equal to `event` is held.
    pub fn contains(&self, event: &HealthEvent) -> bool {
        self.iter().any(|e| e == event)
    }
}

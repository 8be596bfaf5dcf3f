//! The plain per-cycle input the app (fsw-core) maps its driver, GLSDC and filter outputs to.
//!
//! Everything is borrowed from the app's own buffers: the health step allocates nothing.
//! Order inside one app cycle: drivers -> bias correction -> model inverse -> GLSDC ->
//! filter -> bias estimate (crate `power-cycle`) -> health step. The health outputs (corrections, inflations, commands, mode
//! actions) apply from the next cycle on.

use nav_types::{BeaconMeasurement, SensorId};
use serde::{Deserialize, Serialize};

/// Driver fault counter totals since boot (monotonic; a decrease is treated as a driver
/// reset and re-based, never as a huge jump).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultCounters {
    /// Frames with a bad checksum.
    pub checksum_errors: u32,
    /// Frames with bad framing / length / unknown type.
    pub framing_errors: u32,
    /// Expected reports that did not arrive.
    pub missed_reports: u32,
    /// Anything else the driver counts as a fault.
    pub other_errors: u32,
}

impl FaultCounters {
    /// Sum of all counters (wrapping, as the counters themselves wrap).
    pub const fn total(&self) -> u32 {
        self.checksum_errors
            .wrapping_add(self.framing_errors)
            .wrapping_add(self.missed_reports)
            .wrapping_add(self.other_errors)
    }
}

/// What the driver state machine reported for one sensor this cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DriverEvents {
    /// The driver saw the sensor restart (power cycle, boot banner, configuration lost).
    pub restart_detected: bool,
    /// The driver declares the sensor silent.
    pub silent: bool,
    /// The driver declares the sensor recovered from silence.
    pub recovered: bool,
    /// Fault counter totals.
    pub faults: FaultCounters,
}

/// One sensor's share of the cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorCycle<'a> {
    /// Which sensor.
    pub sensor: SensorId,
    /// Driver events and counters.
    pub events: DriverEvents,
    /// True if a new report arrived this cycle (even one with no beacon in view).
    pub report_received: bool,
    /// The beacons of that report (raw X, Y, I and the level in force).
    pub measurements: &'a [BeaconMeasurement],
    /// What the power-cycle bias estimator (crate `power-cycle`) did for this sensor this
    /// cycle, if it ran.
    pub bias: Option<power_cycle::BiasStep>,
}

/// Outcome of the GLSDC pose solve this cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum GlsdcStatus {
    /// No new sensor data: GLSDC did not run (not a failure).
    #[default]
    NotRun,
    /// A pose was found.
    Converged,
    /// Fewer than three beacons in view over all sensors.
    TooFewBeacons,
    /// The iteration hit its limit.
    NotConverged,
    /// The iteration diverged or the normal matrix was singular.
    Diverged,
    /// Non-finite numbers inside the solve.
    NonFinite,
}

impl GlsdcStatus {
    /// True for every failure kind.
    pub const fn is_failure(self) -> bool {
        !matches!(self, Self::NotRun | Self::Converged)
    }
}

pub use interface::FixOutcome;

/// Filter status after this cycle's update.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterStatus {
    /// What happened to the fix.
    pub fix: FixOutcome,
    /// Normalised innovation squared of the fix; checked for finiteness only when a fix
    /// was processed (`fix != NoFix`).
    pub nis: f64,
    /// False if the filter found a non-finite value in its own state or covariance.
    pub state_finite: bool,
}

impl Default for FilterStatus {
    fn default() -> Self {
        Self {
            fix: FixOutcome::NoFix,
            nis: 0.0,
            state_finite: true,
        }
    }
}

/// Commands for the mode machine (from telecommand).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ModeCommand {
    /// Back to Init: filter reset, counters cleared.
    Reset,
    /// Go to a mode (Acquire, Track, Coast, Lost; Fault is not commandable).
    SetMode(crate::mode::Mode),
}

/// Everything the health step sees in one app cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleInput<'a> {
    /// App monotonic time, microseconds.
    pub now_us: u64,
    /// Per-sensor data; sensors missing from the slice simply had nothing this cycle.
    pub sensors: &'a [SensorCycle<'a>],
    /// GLSDC outcome.
    pub glsdc: GlsdcStatus,
    /// Filter outcome.
    pub filter: FilterStatus,
    /// A mode command, if one arrived.
    pub command: Option<ModeCommand>,
}

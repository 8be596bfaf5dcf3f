//! The health and mode component: the health monitor (crate `health`: power-cycle bias,
//! sensitivity, sensor monitor, mode machine) and the mode in force, with the mode
//! telecommands (`ResetFilter`, `SetMode`) it owns.
//!
//! A mode command takes effect at the next health step; its ack goes down then, with
//! `BadState` when the mode machine refused it.

use health::{
    CycleInput, FilterStatus, GlsdcStatus, HealthMonitor, HealthOutput, ModeCommand, ModeOutput,
    SensitivityMode, SensorCycle,
};
use interface::Mode;
use nav_types::SensorId;
use telemetry::{CommandAck, NackReason};

/// A mode command waiting for the next health step, with its telecommand's sequence count
/// and code for the ack.
#[derive(Clone, Copy, Debug)]
struct PendingMode {
    command: ModeCommand,
    seq: u16,
    code: u8,
}

/// The health and mode component.
pub struct ModeManager {
    monitor: HealthMonitor,
    mode: ModeOutput,
    pending: Option<PendingMode>,
}

fn boot_mode() -> ModeOutput {
    ModeOutput {
        mode: Mode::Init,
        previous: Mode::Init,
        reset_filter: false,
        use_warm_start: false,
        feed_filter: true,
        output_valid: false,
        command_rejected: None,
    }
}

impl ModeManager {
    /// The component around a health monitor, in Init.
    pub fn new(monitor: HealthMonitor) -> Self {
        Self {
            monitor,
            mode: boot_mode(),
            pending: None,
        }
    }

    /// The mode in force and what it implies for the cycle.
    pub fn mode_output(&self) -> &ModeOutput {
        &self.mode
    }

    /// The mode in force.
    pub fn mode(&self) -> Mode {
        self.mode.mode
    }

    /// A sensor's sensitivity: fixed, or automatic by the monitor.
    pub fn set_sensitivity_mode(&mut self, sensor: SensorId, mode: SensitivityMode) {
        self.monitor.set_sensitivity_mode(sensor, mode);
    }

    /// `SetMode`: queued for the next health step (the ack follows then).
    pub fn command_mode(&mut self, code: u8, seq: u16, tc_code: u8) -> Result<(), NackReason> {
        let mode = Mode::from_code(code).ok_or(NackReason::BadArgument)?;
        self.queue(ModeCommand::SetMode(mode), seq, tc_code);
        Ok(())
    }

    /// `ResetFilter`: back to Init at the next health step.
    pub fn command_reset(&mut self, seq: u16, tc_code: u8) {
        self.queue(ModeCommand::Reset, seq, tc_code);
    }

    fn queue(&mut self, command: ModeCommand, seq: u16, code: u8) {
        self.pending = Some(PendingMode { command, seq, code });
    }

    /// One health step.
    pub fn step(
        &mut self,
        now_us: u64,
        sensors: &[SensorCycle<'_>],
        glsdc: GlsdcStatus,
        filter: FilterStatus,
    ) -> HealthOutput {
        self.monitor.step(&CycleInput {
            now_us,
            sensors,
            glsdc,
            filter,
            command: self.pending.map(|p| p.command),
        })
    }

    /// The ack of the mode command the last step judged, if one was pending.
    pub fn take_ack(&mut self, now_us: u64, h: &HealthOutput) -> Option<CommandAck> {
        let p = self.pending.take()?;
        Some(match h.mode.command_rejected {
            None => CommandAck::accepted(now_us, p.seq, p.code),
            Some(_) => CommandAck::rejected(now_us, p.seq, p.code, NackReason::BadState),
        })
    }

    /// Puts the step's mode in force.
    pub fn set_mode(&mut self, mode: ModeOutput) {
        self.mode = mode;
    }
}

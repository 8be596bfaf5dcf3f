//! The health step: all components for all sensors in one call per app cycle.

use crate::config::{check_range, ConfigError};
use crate::flags::{EventBuffer, HealthEvent, HealthFlags, NonFiniteSource, SensorFlags};
use crate::input::{CycleInput, FixOutcome, GlsdcStatus, SensorCycle};
use crate::mode::{FixAttempt, Mode, ModeConfig, ModeInputs, ModeMachine, ModeOutput};
use crate::monitor::{MonitorConfig, SensorMonitor};
use crate::sensitivity::{
    BeaconPowerConfig, BeaconPowerController, BeaconPowerRequest, SensitivityCommand,
    SensitivityConfig, SensitivityManager, SensitivityMode,
};
use crate::MAX_SENSORS;
use nav_types::{SensitivityLevel, SensorId};
use power_cycle::{BiasObservability, BiasState, BiasStep, BiasTrigger};
use serde::{Deserialize, Serialize};

/// The whole health configuration (plain serde data; [`HealthMonitor::new`] validates it).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HealthConfig {
    /// Sensors 0..sensor_count are configured (1..=MAX_SENSORS).
    pub sensor_count: u8,
    /// Sensitivity manager (the same for every sensor).
    pub sensitivity: SensitivityConfig,
    /// Beacon-power loop.
    pub power: BeaconPowerConfig,
    /// Silent / stuck / fault-counter monitor.
    pub monitor: MonitorConfig,
    /// Mode machine.
    pub mode: ModeConfig,
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self {
            sensor_count: 2,
            sensitivity: SensitivityConfig::default(),
            power: BeaconPowerConfig::default(),
            monitor: MonitorConfig::default(),
            mode: ModeConfig::default(),
        }
    }
}

impl HealthConfig {
    /// Checks every part.
    pub fn validate(&self) -> Result<(), ConfigError> {
        // MAX_SENSORS is a handful: exact in f64.
        #[allow(clippy::cast_precision_loss)]
        let max = MAX_SENSORS as f64;
        check_range(f64::from(self.sensor_count), 1.0, max, "sensor_count")?;
        self.sensitivity.validate()?;
        self.power.validate()?;
        self.monitor.validate()?;
        self.mode.validate()
    }
}

/// Per-sensor outputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorOutput {
    /// Sensor.
    pub sensor: SensorId,
    /// Health word.
    pub flags: SensorFlags,
    /// Level command to send through the driver, if any.
    pub sensitivity_command: Option<SensitivityCommand>,
    /// Level in force per the latest report: the calibration table to use.
    pub level: Option<SensitivityLevel>,
}

/// Everything the health step decides in one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HealthOutput {
    /// Mode and the actions it asks of the app.
    pub mode: ModeOutput,
    /// System health word.
    pub flags: HealthFlags,
    /// Per-sensor outputs; the first `sensor_count` are meaningful.
    pub sensors: [SensorOutput; MAX_SENSORS],
    /// Number of configured sensors.
    pub sensor_count: u8,
    /// Beacon-power request to relay to the target, if any.
    pub beacon_power: Option<BeaconPowerRequest>,
    /// This cycle's events.
    pub events: EventBuffer,
}

impl HealthOutput {
    /// The outputs of one sensor.
    pub fn sensor(&self, id: SensorId) -> Option<&SensorOutput> {
        self.sensors
            .get(..usize::from(self.sensor_count))
            .and_then(|s| s.get(usize::from(id.0)))
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct SensorHealth {
    sensitivity: SensitivityManager,
    monitor: SensorMonitor,
}

/// The health monitor: one per app.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HealthMonitor {
    cfg: HealthConfig,
    sensors: [SensorHealth; MAX_SENSORS],
    power: BeaconPowerController,
    mode: ModeMachine,
}

impl HealthMonitor {
    /// A monitor, after validating the configuration.
    pub fn new(cfg: HealthConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let one = SensorHealth {
            sensitivity: SensitivityManager::new(cfg.sensitivity)?,
            monitor: SensorMonitor::new(cfg.monitor)?,
        };
        Ok(Self {
            cfg,
            sensors: [one; MAX_SENSORS],
            power: BeaconPowerController::new(cfg.power)?,
            mode: ModeMachine::new(cfg.mode)?,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &HealthConfig {
        &self.cfg
    }

    /// Current mode.
    pub fn mode(&self) -> Mode {
        self.mode.mode()
    }

    /// Sets a sensor's sensitivity mode (telecommand); false for an unknown sensor.
    pub fn set_sensitivity_mode(&mut self, sensor: SensorId, mode: SensitivityMode) -> bool {
        match self
            .sensors
            .get_mut(..usize::from(self.cfg.sensor_count))
            .and_then(|s| s.get_mut(usize::from(sensor.0)))
        {
            Some(s) => {
                s.sensitivity.set_mode(mode);
                true
            }
            None => false,
        }
    }

    /// One app cycle: every sensor (liveness, bias outcome, sensitivity), the beacon
    /// power, GLSDC and the filter, then the mode machine.
    pub fn step(&mut self, input: &CycleInput<'_>) -> HealthOutput {
        // Exact to the microsecond for 285 years of uptime.
        #[allow(clippy::cast_precision_loss)]
        let now_s = input.now_us as f64 * 1.0e-6;
        let mut events = EventBuffer::new();
        let mut flags = HealthFlags::EMPTY;
        let cycles = self.map_inputs(input.sensors, &mut flags, &mut events);
        let sensors_seeing = cycles
            .iter()
            .flatten()
            .filter(|c| c.report_received && !c.measurements.is_empty())
            .count();
        let empty_out = SensorOutput {
            sensor: SensorId(0),
            flags: SensorFlags::EMPTY,
            sensitivity_command: None,
            level: None,
        };
        let mut outs = [empty_out; MAX_SENSORS];
        let mut fleet = Fleet {
            brightest: None,
            any_saturated: false,
            any_healthy: false,
            all_failed: true,
        };
        let n = usize::from(self.cfg.sensor_count);
        let per_sensor = self.sensors.iter_mut().zip(outs.iter_mut()).zip(cycles);
        for (i, ((s, out), cycle)) in per_sensor.take(n).enumerate() {
            let id = SensorId(interface::wire::index_u8(i));
            *out = s.step(id, now_s, cycle, &mut fleet, &mut flags, &mut events);
        }
        let beacon_power = self.power.step(now_s, fleet.brightest, fleet.any_saturated);
        if beacon_power.is_some() {
            events.push(HealthEvent::BeaconPowerRequested);
        }
        let (fix, filter_non_finite) = judge_fix(input, &mut flags, &mut events);
        flags.set(HealthFlags::SINGLE_SENSOR, sensors_seeing == 1);
        flags.set(HealthFlags::ALL_SENSORS_FAILED, fleet.all_failed);
        let mode = self.mode.step(&ModeInputs {
            now_us: input.now_us,
            fix,
            any_sensor_healthy: fleet.any_healthy,
            all_sensors_failed: fleet.all_failed,
            filter_non_finite,
            command: input.command,
        });
        mode_flags(&mode, &mut flags, &mut events);
        flags.set(HealthFlags::EVENTS_DROPPED, events.dropped() > 0);
        HealthOutput {
            mode,
            flags,
            sensors: outs,
            sensor_count: self.cfg.sensor_count,
            beacon_power,
            events,
        }
    }

    /// Maps the input slice onto the configured sensors; unknown or duplicate ids are
    /// rejected (flagged, one event per cycle).
    fn map_inputs<'c, 'a>(
        &self,
        inputs: &'c [SensorCycle<'a>],
        flags: &mut HealthFlags,
        events: &mut EventBuffer,
    ) -> [Option<&'c SensorCycle<'a>>; MAX_SENSORS] {
        let n = usize::from(self.cfg.sensor_count);
        let mut cycles: [Option<&SensorCycle<'_>>; MAX_SENSORS] = [None; MAX_SENSORS];
        for c in inputs {
            let index = usize::from(c.sensor.0);
            match cycles.get_mut(index).filter(|_| index < n) {
                Some(slot @ None) => *slot = Some(c),
                _ => {
                    if !flags.contains(HealthFlags::INPUT_REJECTED) {
                        events.push(HealthEvent::InputRejected);
                    }
                    *flags |= HealthFlags::INPUT_REJECTED;
                }
            }
        }
        cycles
    }
}

/// What the sensors add up to this cycle.
struct Fleet {
    /// The brightest beacon reference of any sensor, raw (for the beacon power request).
    brightest: Option<f64>,
    /// Some sensor saw a beacon saturated this cycle (the reason of a dimming request).
    any_saturated: bool,
    /// Some sensor reported and is not failed.
    any_healthy: bool,
    /// Every sensor that ever reported has failed.
    all_failed: bool,
}

impl SensorHealth {
    /// One sensor's cycle: liveness, the power-cycle bias outcome, sensitivity.
    fn step(
        &mut self,
        id: SensorId,
        now_s: f64,
        cycle: Option<&SensorCycle<'_>>,
        fleet: &mut Fleet,
        flags: &mut HealthFlags,
        events: &mut EventBuffer,
    ) -> SensorOutput {
        let mut sf = SensorFlags::EMPTY;
        let restart = cycle.is_some_and(|c| c.events.restart_detected);

        // Liveness.
        let m = self.monitor.step(now_s, cycle);
        sf.set(SensorFlags::SILENT, m.silent);
        sf.set(SensorFlags::STUCK, m.stuck);
        sf.set(SensorFlags::FAULT_COUNTERS, m.faults_high);
        if m.silent_onset {
            events.push(HealthEvent::SensorSilent { sensor: id });
        }
        if m.recovered {
            events.push(HealthEvent::SensorRecovered { sensor: id });
        }
        if m.stuck_onset {
            events.push(HealthEvent::SensorStuck { sensor: id });
        }
        if m.faults_onset {
            events.push(HealthEvent::FaultCountersHigh { sensor: id });
        }
        let failed = self.monitor.failed();
        // A sensor that never reported is still starting (its driver probes and configures
        // it), not failed: boot is not a Fault.
        fleet.all_failed &= failed && self.monitor.ever_reported();
        fleet.any_healthy |= !failed && self.monitor.ever_reported();

        let bias = cycle.and_then(|c| c.bias);
        if let Some(b) = &bias {
            bias_flags(id, b, &mut sf, events);
        }

        // Sensitivity.
        if restart {
            self.sensitivity.on_restart();
        }
        let meas = match cycle {
            Some(c) if c.report_received => c.measurements,
            _ => &[],
        };
        let st = self.sensitivity.step(now_s, meas);
        sf.set(SensorFlags::SATURATED, st.saturated);
        sf.set(SensorFlags::LEVEL_PENDING, st.pending);
        if st.saturation_onset {
            if let Some(level) = st.level {
                events.push(HealthEvent::Saturated { sensor: id, level });
            }
        }
        if let Some(cmd) = st.command {
            events.push(HealthEvent::SensitivityCommanded {
                sensor: id,
                level: cmd.level,
            });
        }
        if let Some(r) = st.brightest_ref_raw {
            fleet.brightest = Some(fleet.brightest.map_or(r, |b| libm::fmax(b, r)));
        }

        let bias_non_finite = bias.is_some_and(|b| b.non_finite);
        if sf.contains(SensorFlags::BIAS_ESTIMATING) {
            *flags |= HealthFlags::BIAS_UNKNOWN;
        }
        if st.saturated {
            *flags |= HealthFlags::SATURATION;
            fleet.any_saturated = true;
        }
        if m.silent || m.stuck {
            *flags |= HealthFlags::SENSOR_DEGRADED;
        }
        if bias_non_finite {
            *flags |= HealthFlags::NON_FINITE_INPUT;
        }
        SensorOutput {
            sensor: id,
            flags: sf,
            sensitivity_command: st.command,
            level: st.level,
        }
    }
}

/// The flags and events of one sensor's power-cycle bias step.
fn bias_flags(id: SensorId, b: &BiasStep, sf: &mut SensorFlags, events: &mut EventBuffer) {
    match b.armed {
        Some(BiasTrigger::Restart) => {
            *sf |= SensorFlags::RESTARTED;
            events.push(HealthEvent::RestartArmed { sensor: id });
        }
        Some(BiasTrigger::Detected) => {
            *sf |= SensorFlags::SHIFT_DETECTED;
            events.push(HealthEvent::ShiftDetected { sensor: id });
        }
        _ => {}
    }
    if b.converged_now {
        events.push(HealthEvent::BiasConverged { sensor: id });
    }
    if b.non_finite {
        *sf |= SensorFlags::NON_FINITE;
        events.push(HealthEvent::NonFinite {
            source: NonFiniteSource::Residual,
        });
    }
    sf.set(SensorFlags::INPUT_REJECTED, b.rejected);
    sf.set(
        SensorFlags::BIAS_ESTIMATING,
        b.report.state == BiasState::Estimating,
    );
    sf.set(
        SensorFlags::BIAS_CORRECTED,
        b.report.state == BiasState::Converged,
    );
    sf.set(
        SensorFlags::BIAS_UNOBSERVABLE,
        b.report.observability == BiasObservability::Unobservable,
    );
}

/// GLSDC's and the filter's flags and events, and what the cycle was as a fix attempt;
/// also whether the filter reported a non-finite value.
fn judge_fix(
    input: &CycleInput<'_>,
    flags: &mut HealthFlags,
    events: &mut EventBuffer,
) -> (FixAttempt, bool) {
    if input.glsdc.is_failure() {
        *flags |= HealthFlags::GLSDC_FAILED;
        events.push(HealthEvent::GlsdcFailed);
    }
    if input.filter.fix == FixOutcome::Rejected {
        *flags |= HealthFlags::FIX_REJECTED;
        events.push(HealthEvent::FixRejected);
    }
    // The NIS only means something when a fix was processed.
    let nis_used = input.filter.fix != FixOutcome::NoFix;
    let filter_non_finite =
        !input.filter.state_finite || (nis_used && !input.filter.nis.is_finite());
    if filter_non_finite {
        *flags |= HealthFlags::NON_FINITE_INPUT;
        events.push(HealthEvent::NonFinite {
            source: NonFiniteSource::Filter,
        });
    }
    // The filter's verdict on the cycle's measurement comes first: a pose fix reaches the
    // filter only when GLSDC converged, but in line-of-sight fusion (fsw-core `nav.fusion`)
    // the filter also takes the lines of sight of a cycle whose GLSDC failed (fewer than
    // three beacons), and a cycle the filter accepted is a good fix either way.
    let fix = match (input.glsdc, input.filter.fix) {
        (_, FixOutcome::Rejected) => FixAttempt::Gated,
        (_, FixOutcome::Accepted | FixOutcome::Initialised) if !filter_non_finite => {
            FixAttempt::Good
        }
        (GlsdcStatus::Converged, _) if !filter_non_finite => FixAttempt::Good,
        (GlsdcStatus::Converged, _) => FixAttempt::Failed,
        (s, _) if s.is_failure() => FixAttempt::Failed,
        _ => FixAttempt::None,
    };
    (fix, filter_non_finite)
}

/// The mode's flags and events.
fn mode_flags(mode: &ModeOutput, flags: &mut HealthFlags, events: &mut EventBuffer) {
    if mode.mode != mode.previous {
        events.push(HealthEvent::ModeChanged {
            from: mode.previous,
            to: mode.mode,
        });
    }
    if let Some(reason) = mode.command_rejected {
        *flags |= HealthFlags::COMMAND_REJECTED;
        events.push(HealthEvent::CommandRejected { reason });
    }
    flags.set(HealthFlags::COASTING, mode.mode == Mode::Coast);
    flags.set(HealthFlags::LOST, mode.mode == Mode::Lost);
    flags.set(HealthFlags::FAULT, mode.mode == Mode::Fault);
}

//! The health step: all components for all sensors in one call per app cycle.

use crate::bias::{
    BiasConfig, BiasReport, BiasState, BiasStepInput, BiasTrigger, PowerCycleDetector,
};
use crate::config::ConfigError;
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
use serde::{Deserialize, Serialize};

/// The whole health configuration (plain serde data; [`HealthMonitor::new`] validates it).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HealthConfig {
    /// Sensors 0..sensor_count are configured (1..=MAX_SENSORS).
    pub sensor_count: u8,
    /// Power-cycle detector and bias estimator.
    pub bias: BiasConfig,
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
            bias: BiasConfig::default(),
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
        if self.sensor_count == 0 || usize::from(self.sensor_count) > MAX_SENSORS {
            return Err(ConfigError::OutOfRange("sensor_count"));
        }
        self.bias.validate()?;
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
    /// Bias correction and covariance inflation for the next cycle.
    pub bias: BiasReport,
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
    bias: PowerCycleDetector,
    sensitivity: SensitivityManager,
    monitor: SensorMonitor,
    /// Level of the last report, to see level changes.
    level: Option<nav_types::SensitivityLevel>,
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
            bias: PowerCycleDetector::new(cfg.bias)?,
            sensitivity: SensitivityManager::new(cfg.sensitivity)?,
            monitor: SensorMonitor::new(cfg.monitor)?,
            level: None,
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

    /// One app cycle.
    pub fn step(&mut self, input: &CycleInput<'_>) -> HealthOutput {
        let now_s = input.now_us as f64 * 1.0e-6;
        let n = usize::from(self.cfg.sensor_count);
        let mut events = EventBuffer::new();
        let mut flags = HealthFlags::EMPTY;

        // Map the input slice to configured sensors; unknown or duplicate ids are rejected.
        let mut cycles: [Option<&SensorCycle<'_>>; MAX_SENSORS] = [None; MAX_SENSORS];
        for c in input.sensors {
            match cycles
                .get_mut(usize::from(c.sensor.0))
                .filter(|_| usize::from(c.sensor.0) < n)
            {
                Some(slot @ None) => *slot = Some(c),
                _ => {
                    if !flags.contains(HealthFlags::INPUT_REJECTED) {
                        events.push(HealthEvent::InputRejected);
                    }
                    flags |= HealthFlags::INPUT_REJECTED;
                }
            }
        }

        let glsdc_ok = input.glsdc == GlsdcStatus::Converged;
        // Residual counts per sensor (finite ones), for observability.
        let mut counts = [0u16; MAX_SENSORS];
        let mut sensors_seeing = 0u8;
        for (count, c) in counts.iter_mut().zip(cycles.iter()) {
            if let Some(c) = c {
                if glsdc_ok {
                    let finite = c
                        .residuals
                        .iter()
                        .filter(|r| r.dx_raw.is_finite() && r.dy_raw.is_finite())
                        .count();
                    *count = u16::try_from(finite).unwrap_or(u16::MAX);
                }
                if c.report_received && !c.measurements.is_empty() {
                    sensors_seeing += 1;
                }
            }
        }
        let total: u32 = counts.iter().map(|&c| u32::from(c)).sum();

        let empty_out = SensorOutput {
            sensor: SensorId(0),
            flags: SensorFlags::EMPTY,
            bias: self.sensors[0].bias.report(),
            sensitivity_command: None,
            level: None,
        };
        let mut outs = [empty_out; MAX_SENSORS];
        let mut brightest: Option<f64> = None;
        let mut any_healthy = false;
        let mut all_failed = true;

        for (i, ((s, out), (cycle, count))) in self
            .sensors
            .iter_mut()
            .zip(outs.iter_mut())
            .zip(cycles.iter().zip(counts.iter()))
            .take(n)
            .enumerate()
        {
            let id = SensorId(interface::wire::index_u8(i));
            let mut sf = SensorFlags::EMPTY;
            let cycle = *cycle;
            let restart = cycle.is_some_and(|c| c.events.restart_detected);

            // Liveness.
            let m = s.monitor.step(now_s, cycle);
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
            let failed = s.monitor.failed();
            // A sensor that never reported is still starting (its driver probes and
            // configures it), not failed: boot is not a Fault.
            all_failed &= failed && s.monitor.ever_reported();
            any_healthy |= !failed && s.monitor.ever_reported();

            // Power-cycle bias. A level change is not a shift: start the detection afresh.
            let level = cycle
                .and_then(|c| c.measurements.first())
                .map(|m| m.sensitivity);
            if level.is_some() && s.level.is_some() && level != s.level {
                s.bias.restart_detection();
            }
            if level.is_some() {
                s.level = level;
            }
            let residuals = match cycle {
                Some(c) if glsdc_ok => c.residuals,
                _ => &[],
            };
            let b = s.bias.step(&BiasStepInput {
                now_s,
                restart,
                residuals,
                applied_correction_raw: cycle.map_or([0.0; 2], |c| c.applied_correction_raw),
                others_pin_pose: glsdc_ok
                    && total - u32::from(*count) >= u32::from(self.cfg.bias.min_other_beacons),
            });
            match b.armed {
                Some(BiasTrigger::Restart) => {
                    sf |= SensorFlags::RESTARTED;
                    events.push(HealthEvent::RestartArmed { sensor: id });
                }
                Some(BiasTrigger::Detected) => {
                    sf |= SensorFlags::SHIFT_DETECTED;
                    events.push(HealthEvent::ShiftDetected { sensor: id });
                }
                _ => {}
            }
            if b.converged_now {
                events.push(HealthEvent::BiasConverged { sensor: id });
            }
            if b.non_finite {
                sf |= SensorFlags::NON_FINITE;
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
                b.report.observability == crate::bias::BiasObservability::Unobservable,
            );

            // Sensitivity.
            if restart {
                s.sensitivity.on_restart();
            }
            let meas = match cycle {
                Some(c) if c.report_received => c.measurements,
                _ => &[],
            };
            let st = s.sensitivity.step(now_s, meas);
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
                brightest = Some(brightest.map_or(r, |b| libm::fmax(b, r)));
            }

            flags.set(
                HealthFlags::BIAS_UNKNOWN,
                flags.contains(HealthFlags::BIAS_UNKNOWN)
                    || sf.contains(SensorFlags::BIAS_ESTIMATING),
            );
            flags.set(
                HealthFlags::SATURATION,
                flags.contains(HealthFlags::SATURATION) || st.saturated,
            );
            flags.set(
                HealthFlags::SENSOR_DEGRADED,
                flags.contains(HealthFlags::SENSOR_DEGRADED) || m.silent || m.stuck,
            );
            flags.set(
                HealthFlags::NON_FINITE_INPUT,
                flags.contains(HealthFlags::NON_FINITE_INPUT) || b.non_finite,
            );

            *out = SensorOutput {
                sensor: id,
                flags: sf,
                bias: b.report,
                sensitivity_command: st.command,
                level: st.level,
            };
        }

        let beacon_power = self.power.step(now_s, brightest);
        if beacon_power.is_some() {
            events.push(HealthEvent::BeaconPowerRequested);
        }

        // GLSDC and filter.
        if input.glsdc.is_failure() {
            flags |= HealthFlags::GLSDC_FAILED;
            events.push(HealthEvent::GlsdcFailed);
        }
        if input.filter.fix == FixOutcome::Rejected {
            flags |= HealthFlags::FIX_REJECTED;
            events.push(HealthEvent::FixRejected);
        }
        // The NIS only means something when a fix was processed.
        let nis_used = input.filter.fix != FixOutcome::NoFix;
        let filter_non_finite =
            !input.filter.state_finite || (nis_used && !input.filter.nis.is_finite());
        if filter_non_finite {
            flags |= HealthFlags::NON_FINITE_INPUT;
            events.push(HealthEvent::NonFinite {
                source: NonFiniteSource::Filter,
            });
        }
        let fix = match (input.glsdc, input.filter.fix) {
            (GlsdcStatus::Converged, FixOutcome::Rejected) => FixAttempt::Gated,
            (GlsdcStatus::Converged, _) if !filter_non_finite => FixAttempt::Good,
            (GlsdcStatus::Converged, _) => FixAttempt::Failed,
            (s, _) if s.is_failure() => FixAttempt::Failed,
            _ => FixAttempt::None,
        };
        flags.set(HealthFlags::SINGLE_SENSOR, sensors_seeing == 1);
        flags.set(HealthFlags::ALL_SENSORS_FAILED, all_failed);

        let mode = self.mode.step(&ModeInputs {
            now_us: input.now_us,
            fix,
            any_sensor_healthy: any_healthy,
            all_sensors_failed: all_failed,
            filter_non_finite,
            command: input.command,
        });
        if mode.mode != mode.previous {
            events.push(HealthEvent::ModeChanged {
                from: mode.previous,
                to: mode.mode,
            });
        }
        if let Some(reason) = mode.command_rejected {
            flags |= HealthFlags::COMMAND_REJECTED;
            events.push(HealthEvent::CommandRejected { reason });
        }
        flags.set(HealthFlags::COASTING, mode.mode == Mode::Coast);
        flags.set(HealthFlags::LOST, mode.mode == Mode::Lost);
        flags.set(HealthFlags::FAULT, mode.mode == Mode::Fault);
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
}

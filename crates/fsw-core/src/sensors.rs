//! The sensor manager component: one slot per Northstar, holding its driver, its active
//! calibration, its latest report and what the health monitor put in force for it.
//!
//! Each tick it drains every link through its driver (reports, restart and silence events,
//! the driver events the ground needs). Each navigation cycle it turns the fresh reports into
//! GLSDC raw observations: bias-corrected X, Y with the eq 5.8 covariance, scaled, plus the
//! power-cycle shift's consider term `n P` ([`add_shift_consider`]: `P` is R_bias of eq 5.9
//! while a shift is being estimated, the estimate's own variance once converged). After GLSDC it
//! steps the power-cycle bias estimator (crate `power-cycle`, section V.A.2) on the post-fit
//! residuals and puts its correction in force for the next cycle. It owns the
//! `SetSensitivity` and `SetBeaconSchedule` telecommands and applies uploaded tables.

use crate::config::{AppConfig, AppConfigError, BeaconDivision, BootError, NavTuning, SensorSetup};
use crate::downlink::Downlink;
use crate::events;
use crate::hal::TelemetrySink;
use crate::{MAX_BEACONS, MAX_SENSORS};
use glsdc::RawObservation;
use health::{HealthOutput, SensitivityMode, SensorCycle};
use heapless::Vec;
use interface::wire::{index_u8, to_f32};
use nalgebra::Matrix2;
use nav_types::{BeaconMeasurement, FrequencyId, Real, SensitivityLevel, SensorId};
use northstar_driver::{Driver, DriverEvent, DriverOutput, DriverState, Sensitivity};
use northstar_model::noise;
use northstar_model::table_file::UnitTableFile;
use northstar_model::{CalibrationTable, RawXyi, UnitCalibration};
use power_cycle::{BiasBank, BiasStep, Residual, SensorBiasInput};
use telemetry::codes::{EventCode, SensorState, Severity};
use telemetry::tc::{SetBeaconSchedule, SetSensitivity};
use telemetry::{NackReason, TmMessage};

/// Most line-of-sight observations in one cycle.
pub const MAX_OBS: usize = glsdc::MAX_OBS;

/// A serial port to one Northstar sensor.
pub trait SensorPort: embedded_io::Read + embedded_io::ReadReady + embedded_io::Write {
    /// Sets the UART baud rate (the driver asks for it while probing and configuring).
    fn set_baud(&mut self, baud: u32);
}

/// What the bias estimator put in force for one sensor (section V.A.2, eq 5.9).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BiasInForce {
    /// The power-cycle shift subtracted from X, Y, raw units.
    pub correction_raw: [f64; 2],
    /// The shift's variance `P` per axis (R_bias while the shift is estimated, the
    /// estimate's once converged), raw units squared; every beacon of the sensor carries
    /// `n P` ([`add_shift_consider`]).
    pub inflation_raw2: [f64; 2],
    /// The current shift estimate, raw units.
    pub estimate_raw: [f64; 2],
    /// The larger of its two axis standard deviations, raw units.
    pub sigma_raw: f64,
}

/// Per-sensor state beside the driver.
#[derive(Clone, Debug)]
struct SensorSlot {
    driver: Driver,
    unit_id: u32,
    calibration: UnitCalibration,
    latest: Vec<BeaconMeasurement, MAX_BEACONS>,
    latest_arrival_us: u64,
    fresh: bool,
    events: health::DriverEvents,
    level: SensitivityLevel,
    bias: BiasInForce,
    auto_sensitivity: bool,
    saturations: u32,
    restarts: u16,
    last_visible: u8,
    configured_once: bool,
}

/// Observation bookkeeping beside the GLSDC input.
#[derive(Clone, Copy, Debug)]
pub struct ObsMeta {
    /// Sensor index.
    pub sensor: u8,
    /// Beacon index (the configuration's order).
    pub beacon: u8,
    /// Its frequency.
    pub frequency: FrequencyId,
    /// eq 5.8 standard deviations (scaled, without R_bias), raw units.
    pub sigma_raw: [f64; 2],
}

/// One navigation cycle's observations, beside their GLSDC input (which is in the
/// navigation precision: [`SensorManager::observations`]).
pub struct Observations {
    /// Bookkeeping, in the order of the GLSDC input.
    pub meta: Vec<ObsMeta, MAX_OBS>,
    /// Each sensor's calibration table at its level in force.
    pub tables: [CalibrationTable; MAX_SENSORS],
    /// Mean arrival time of the fresh reports, if any.
    pub mean_arrival_us: Option<u64>,
    /// Some sensor delivered a report since the last cycle.
    pub any_fresh: bool,
}

/// The sensor manager component.
pub struct SensorManager {
    slots: Vec<SensorSlot, MAX_SENSORS>,
    division: BeaconDivision,
    bias: BiasBank,
    bias_steps: [Option<BiasStep>; MAX_SENSORS],
}

impl SensorManager {
    /// The manager for the configured sensors, with `calibrations[i]` for sensor `i` (the
    /// Appendix B tables when absent). Automatic sensitivity is the health monitor's
    /// (hysteresis, dwell, matching calibration table), so each sensor itself is always held
    /// at a fixed level; it starts at the most sensitive one, which far targets need.
    pub fn new(cfg: &AppConfig, calibrations: &[UnitCalibration]) -> Result<Self, BootError> {
        let mut slots = Vec::new();
        for (i, s) in cfg.sensors.iter().enumerate() {
            let slot = Self::slot(i, s, calibrations.get(i).copied())?;
            slots.push(slot).map_err(|_| BootError::TooManySensors {
                found: cfg.sensors.len(),
            })?;
        }
        let bias =
            BiasBank::new(cfg.bias).map_err(|e| BootError::Config(AppConfigError::Bias(e)))?;
        Ok(Self {
            slots,
            division: cfg.nav.division,
            bias,
            bias_steps: [None; MAX_SENSORS],
        })
    }

    fn slot(
        i: usize,
        s: &SensorSetup,
        calibration: Option<UnitCalibration>,
    ) -> Result<SensorSlot, BootError> {
        let sensor = index_u8(i);
        let calibration = calibration.unwrap_or_else(UnitCalibration::appendix_b);
        calibration
            .validate()
            .map_err(|error| BootError::Calibration { sensor, error })?;
        let (level, auto_sensitivity) = match s.driver.sensitivity {
            Sensitivity::Fixed(l) => (l, false),
            Sensitivity::Auto => (SensitivityLevel::L1, true),
        };
        let mut driver_cfg = s.driver.clone();
        driver_cfg.sensitivity = Sensitivity::Fixed(level);
        let driver = Driver::new(SensorId(sensor), driver_cfg).map_err(|error| {
            BootError::Config(AppConfigError::Sensor {
                index: sensor,
                error,
            })
        })?;
        Ok(SensorSlot {
            driver,
            unit_id: s.unit_id,
            calibration,
            latest: Vec::new(),
            latest_arrival_us: 0,
            fresh: false,
            events: health::DriverEvents::default(),
            level,
            bias: BiasInForce::default(),
            auto_sensitivity,
            saturations: 0,
            restarts: 0,
            last_visible: 0,
            configured_once: false,
        })
    }

    /// Number of sensors.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// True with no sensor (never after a successful boot).
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Each sensor's calibration table at the level it boots at, in sensor order.
    pub fn boot_tables(&self) -> impl Iterator<Item = &CalibrationTable> {
        self.slots.iter().map(|s| s.calibration.table(s.level))
    }

    /// Each sensor's sensitivity mode at boot, for the health monitor.
    pub fn sensitivity_modes(&self) -> impl Iterator<Item = (SensorId, SensitivityMode)> + '_ {
        self.slots.iter().enumerate().map(|(i, s)| {
            let mode = if s.auto_sensitivity {
                SensitivityMode::Auto
            } else {
                SensitivityMode::Fixed(s.level)
            };
            (SensorId(index_u8(i)), mode)
        })
    }

    /// The beacon schedule in force.
    pub fn division(&self) -> BeaconDivision {
        self.division
    }

    /// Any sensor delivered a report since the last navigation cycle.
    pub fn any_fresh(&self) -> bool {
        self.slots.iter().any(|s| s.fresh)
    }

    /// Drains every link through its driver.
    pub fn drain<P: SensorPort>(
        &mut self,
        now: u64,
        ports: &mut [P],
        downlink: &mut Downlink,
        sink: &mut dyn TelemetrySink,
    ) {
        for (i, (slot, port)) in self.slots.iter_mut().zip(ports.iter_mut()).enumerate() {
            let driver_events = slot.poll(port, now);
            for e in &driver_events {
                if let Some(ev) = events::driver_event(now, index_u8(i), e) {
                    downlink.send(&TmMessage::Event(ev), now, sink);
                }
            }
        }
    }

    /// The GLSDC observations of the fresh reports (see the module docs), written to `raw`
    /// in the navigation precision `T`: the eq 5.8 noise model runs in `T` (single
    /// precision in flight, docs/performance.md).
    pub fn observations<T: Real>(
        &mut self,
        now: u64,
        cfg: &AppConfig,
        raw: &mut Vec<RawObservation<T>, MAX_OBS>,
    ) -> Observations {
        let scale = sigma_scale(&cfg.nav, self.division);
        let scale2 = T::of(scale * scale);
        raw.clear();
        let mut obs = Observations {
            meta: Vec::new(),
            tables: [CalibrationTable::appendix_b(SensitivityLevel::L1); MAX_SENSORS],
            mean_arrival_us: None,
            any_fresh: self.any_fresh(),
        };
        let (mut t_sum, mut t_n) = (0u64, 0u64);
        for (s, (slot, table)) in self.slots.iter_mut().zip(obs.tables.iter_mut()).enumerate() {
            *table = *slot.calibration.table(slot.level);
            slot.last_visible = 0;
            if !slot.fresh || now.saturating_sub(slot.latest_arrival_us) > cfg.nav.max_report_age_us
            {
                continue;
            }
            t_sum += slot.latest_arrival_us;
            t_n += 1;
            slot.observe(index_u8(s), cfg, scale2, raw, &mut obs.meta);
        }
        obs.mean_arrival_us = t_sum.checked_div(t_n);
        obs
    }

    /// Steps the power-cycle bias estimator on this cycle's post-fit residuals and puts its
    /// correction and inflation in force for the next cycle.
    pub fn estimate_bias(
        &mut self,
        now: u64,
        residuals: &[Vec<Residual, MAX_BEACONS>; MAX_SENSORS],
        glsdc_converged: bool,
    ) {
        let inputs: Vec<SensorBiasInput<'_>, MAX_SENSORS> = self
            .slots
            .iter()
            .zip(residuals.iter())
            .map(|(slot, res)| SensorBiasInput {
                restart: slot.events.restart_detected,
                level: slot
                    .latest
                    .first()
                    .filter(|_| slot.fresh)
                    .map(|m| m.sensitivity),
                residuals: res.as_slice(),
                applied_correction_raw: slot.bias.correction_raw,
            })
            .collect();
        self.bias_steps = self.bias.step(now, &inputs, glsdc_converged);
        for (slot, step) in self.slots.iter_mut().zip(self.bias_steps.iter()) {
            if let Some(b) = step {
                let r = &b.report;
                slot.bias = BiasInForce {
                    correction_raw: r.correction_raw,
                    inflation_raw2: r.inflation_raw2,
                    estimate_raw: r.estimate_raw,
                    sigma_raw: r.estimate_sigma_raw[0].max(r.estimate_sigma_raw[1]),
                };
            }
        }
    }

    /// The health monitor's view of each sensor this cycle (with the bias estimator's
    /// outcome of [`Self::estimate_bias`]).
    pub fn health_cycles(&self) -> Vec<SensorCycle<'_>, MAX_SENSORS> {
        self.slots
            .iter()
            .zip(self.bias_steps.iter())
            .enumerate()
            .map(|(i, (slot, bias))| SensorCycle {
                sensor: SensorId(index_u8(i)),
                events: slot.events,
                report_received: slot.fresh,
                measurements: if slot.fresh { &slot.latest } else { &[] },
                bias: *bias,
            })
            .collect()
    }

    /// Puts the health monitor's per-sensor outputs in force: commanded sensitivity levels.
    pub fn apply_health(&mut self, h: &HealthOutput) {
        for (i, slot) in self.slots.iter_mut().enumerate() {
            let Some(o) = h.sensor(SensorId(index_u8(i))) else {
                continue;
            };
            if let Some(cmd) = o.sensitivity_command {
                // A refused request (link busy, not configured) is retried by the manager.
                let _ = slot.driver.set_sensitivity(Sensitivity::Fixed(cmd.level));
            }
            if let Some(level) = o.level {
                slot.level = level;
            }
        }
    }

    /// Ends a navigation cycle: the reports and the driver events are consumed.
    pub fn end_cycle(&mut self) {
        for slot in self.slots.iter_mut() {
            slot.fresh = false;
            slot.events.restart_detected = false;
            slot.events.silent = false;
            slot.events.recovered = false;
        }
    }

    /// `RawMeasurements` of a sensor's fresh report.
    pub fn raw_message(&self, sensor: usize) -> Option<telemetry::RawMeasurements> {
        let slot = self.slots.get(sensor).filter(|s| s.fresh)?;
        let mut msg = telemetry::RawMeasurements {
            time_us: slot.latest_arrival_us,
            x_raw: [0; telemetry::MAX_BEACONS],
            y_raw: [0; telemetry::MAX_BEACONS],
            intensity_raw: [0; telemetry::MAX_BEACONS],
            sensor: index_u8(sensor),
            count: 0,
            sensitivity: slot.level.number(),
            frequency_id: [telemetry::tc::UNUSED_SLOT; telemetry::MAX_BEACONS],
        };
        let slots = msg
            .x_raw
            .iter_mut()
            .zip(msg.y_raw.iter_mut())
            .zip(msg.intensity_raw.iter_mut())
            .zip(msg.frequency_id.iter_mut());
        for (m, (((x, y), i), f)) in slot.latest.iter().zip(slots) {
            (*x, *y, *i, *f) = (m.x_raw, m.y_raw, m.intensity_raw, m.frequency.index());
            msg.count += 1;
        }
        Some(msg)
    }

    /// `SensorHealth` of a sensor.
    pub fn health_message(&self, now: u64, sensor: usize) -> Option<telemetry::SensorHealth> {
        let slot = self.slots.get(sensor)?;
        let c = slot.driver.counters();
        Some(telemetry::SensorHealth {
            time_us: now,
            bias_x_raw: to_f32(slot.bias.estimate_raw[0]),
            bias_y_raw: to_f32(slot.bias.estimate_raw[1]),
            bias_sigma_raw: to_f32(slot.bias.sigma_raw),
            frames_ok: c.frames_ok,
            crc_errors: c.bad_crc,
            timeouts: c.timeouts.saturating_add(c.reports_lost),
            saturations: slot.saturations,
            restart_count: slot.restarts,
            sensor: index_u8(sensor),
            sensitivity: slot.level.number(),
            auto_sensitivity: u8::from(slot.auto_sensitivity),
            state: sensor_state(&slot.driver.state()).code(),
            visible_beacons: slot.last_visible,
        })
    }

    /// `SetSensitivity`: a fixed level, or automatic (`level` 0) by the health monitor.
    pub fn set_sensitivity(&mut self, c: &SetSensitivity) -> Result<SensitivityMode, NackReason> {
        let mode = match c.level {
            0 => SensitivityMode::Auto,
            n => SensitivityMode::Fixed(
                SensitivityLevel::from_number(n).ok_or(NackReason::BadArgument)?,
            ),
        };
        let slot = self
            .slots
            .get_mut(usize::from(c.sensor))
            .ok_or(NackReason::BadArgument)?;
        if let SensitivityMode::Fixed(l) = mode {
            slot.driver
                .set_sensitivity(Sensitivity::Fixed(l))
                .map_err(|_| NackReason::BadState)?;
        }
        slot.auto_sensitivity = mode == SensitivityMode::Auto;
        Ok(mode)
    }

    /// `SetBeaconSchedule`: every sensor's new configuration is validated before any
    /// changes; the beacons must be ones the target carries.
    pub fn set_beacon_schedule(
        &mut self,
        c: &SetBeaconSchedule,
        cfg: &AppConfig,
    ) -> Result<(), NackReason> {
        let division = BeaconDivision::from_code(c.division).ok_or(NackReason::BadArgument)?;
        let count = usize::from(c.count);
        let mut ids: Vec<FrequencyId, MAX_BEACONS> = Vec::new();
        for &f in c.frequency_id.get(..count).ok_or(NackReason::BadArgument)? {
            let id = FrequencyId::new(f).ok_or(NackReason::BadArgument)?;
            if cfg.beacon_index(id).is_none() {
                return Err(NackReason::BadArgument);
            }
            ids.push(id).map_err(|_| NackReason::BadArgument)?;
        }
        northstar_driver::config::validate_beacons(&ids).map_err(|_| NackReason::BadArgument)?;
        let mut new_cfgs: Vec<northstar_driver::SensorConfig, MAX_SENSORS> = Vec::new();
        for slot in &self.slots {
            let mut cfg = slot.driver.config().clone();
            cfg.beacons = ids.clone();
            cfg.validate().map_err(|_| NackReason::BadArgument)?;
            let _ = new_cfgs.push(cfg);
        }
        for (slot, cfg) in self.slots.iter_mut().zip(new_cfgs) {
            let _ = slot.driver.reconfigure(cfg);
        }
        self.division = division;
        Ok(())
    }

    /// Applies an uploaded table to every sensor of its unit id, sending a
    /// `CalibrationApplied` event for each; returns how many took it. State built under the
    /// old table goes: the bias estimate starts again from the eq 5.9 prior (as after a
    /// restart).
    pub fn apply_table(
        &mut self,
        file: &UnitTableFile,
        now: u64,
        downlink: &mut Downlink,
        sink: &mut dyn TelemetrySink,
    ) -> u32 {
        let mut applied = 0u32;
        for (i, slot) in self.slots.iter_mut().enumerate() {
            if slot.unit_id != file.unit_id {
                continue;
            }
            slot.calibration = file.calibration;
            slot.events.restart_detected = true;
            slot.bias.correction_raw = [0.0; 2];
            applied += 1;
            let sensor = u32::from(index_u8(i));
            let ev = events::app_event(
                now,
                EventCode::CalibrationApplied,
                sensor,
                file.unit_id,
                Severity::Info,
            );
            downlink.send(&TmMessage::Event(ev), now, sink);
        }
        applied
    }

    /// A sensor's active table as a table file (for the dump).
    pub fn table_file(&self, sensor: usize) -> Option<UnitTableFile> {
        let slot = self.slots.get(sensor)?;
        Some(UnitTableFile::unfitted(slot.unit_id, slot.calibration))
    }

    /// A sensor's driver state.
    pub fn driver_state(&self, sensor: usize) -> Option<DriverState> {
        self.slots.get(sensor).map(|s| s.driver.state())
    }

    /// A sensor's driver counters.
    pub fn driver_counters(&self, sensor: usize) -> Option<northstar_driver::DriverCounters> {
        self.slots.get(sensor).map(|s| s.driver.counters())
    }

    /// What the health monitor put in force for a sensor.
    pub fn bias(&self, sensor: usize) -> Option<&BiasInForce> {
        self.slots.get(sensor).map(|s| &s.bias)
    }

    /// A sensor's active calibration.
    pub fn calibration(&self, sensor: usize) -> Option<&UnitCalibration> {
        self.slots.get(sensor).map(|s| &s.calibration)
    }
}

impl SensorSlot {
    /// Polls the driver; returns the driver events of this poll after booking them.
    fn poll<P: SensorPort>(&mut self, port: &mut P, now: u64) -> Vec<DriverEvent, 16> {
        let mut driver_events: Vec<DriverEvent, 16> = Vec::new();
        let mut reports = 0u32;
        let (latest, arrival) = (&mut self.latest, &mut self.latest_arrival_us);
        self.driver.poll(port, now, &mut |out| match out {
            DriverOutput::Report(r) => {
                *latest = r.measurements;
                *arrival = now;
                reports += 1;
            }
            DriverOutput::Event(e) => {
                let _ = driver_events.push(e);
            }
        });
        if reports > 0 {
            self.fresh = true;
            if let Some(m) = self.latest.first() {
                self.level = m.sensitivity;
            }
        }
        for e in &driver_events {
            self.book(port, e);
        }
        self.events.faults = fault_counters(&self.driver.counters());
        driver_events
    }

    fn book<P: SensorPort>(&mut self, port: &mut P, e: &DriverEvent) {
        match *e {
            DriverEvent::SetPortBaud { baud } => port.set_baud(baud),
            DriverEvent::Configured => self.configured_once = true,
            // The power-on banner before the first configuration is the boot itself, not a
            // restart; every later one is (section V.A.2).
            DriverEvent::Restarted { .. } if self.configured_once => {
                self.events.restart_detected = true;
                self.restarts = self.restarts.saturating_add(1);
            }
            DriverEvent::Silent => self.events.silent = true,
            DriverEvent::Recovered => self.events.recovered = true,
            _ => {}
        }
    }

    /// Appends this sensor's usable beacons of its latest report.
    fn observe<T: Real>(
        &mut self,
        sensor: u8,
        cfg: &AppConfig,
        scale2: T,
        raw: &mut Vec<RawObservation<T>, MAX_OBS>,
        meta: &mut Vec<ObsMeta, MAX_OBS>,
    ) {
        // What the bias estimator put in force (f64, crate `power-cycle`), narrowed once.
        let c = self.bias.correction_raw.map(T::of);
        let first = raw.len();
        for m in &self.latest {
            if m.intensity_raw == 0 {
                continue;
            }
            self.last_visible += 1;
            let Some(beacon) = cfg.beacon_index(m.frequency) else {
                continue;
            };
            let i = T::of(f64::from(m.intensity_raw));
            if i >= noise::saturation_intensity_in(m.sensitivity) {
                // Saturated X, Y are not trusted (section V.A.3); health switches level.
                self.saturations = self.saturations.saturating_add(1);
                continue;
            }
            let xyi = RawXyi {
                x: T::of(f64::from(m.x_raw)),
                y: T::of(f64::from(m.y_raw)),
                i,
            };
            let r_noise = noise::xy_covariance_raw(m.sensitivity, &xyi) * scale2;
            let ok = raw
                .push(RawObservation {
                    sensor,
                    beacon,
                    xy_raw: [xyi.x - c[0], xyi.y - c[1]],
                    r_xy_raw: r_noise,
                })
                .is_ok();
            if ok {
                let _ = meta.push(ObsMeta {
                    sensor,
                    beacon,
                    frequency: m.frequency,
                    sigma_raw: [
                        r_noise.m11.fpu_sqrt().widen(),
                        r_noise.m22.fpu_sqrt().widen(),
                    ],
                });
            }
        }
        if let Some(pushed) = raw.get_mut(first..) {
            add_shift_consider(pushed, self.bias.inflation_raw2);
        }
    }
}

/// Adds the power-cycle shift's variance `P` (eq 5.9 while estimated, the estimate's own
/// once converged; section V.A.2) to one sensor's observations of a cycle as a consider
/// term. The shift is common to every beacon of the sensor, so its covariance over the
/// sensor's `n` beacons is `1 1ᵀ ⊗ P`; GLSDC takes the beacons as independent (a 2x2 `R`
/// each), and `P` on each would be averaged down by `n` in the sensor's mean line of sight,
/// the component a whole-field shift moves. Each carries `n P` instead: the mean then has
/// exactly its true variance `R/n + P`, the beacon-to-beacon differences (which the shift
/// does not move) are overstated. docs/health.md, "Joint observability and the consider
/// term". Pure.
pub fn add_shift_consider<T: Real>(obs: &mut [RawObservation<T>], p_raw2: [f64; 2]) {
    // At most MAX_BEACONS observations: exact in any float.
    #[allow(clippy::cast_precision_loss)]
    let n = obs.len() as f64;
    let add = Matrix2::new(
        T::of(n * p_raw2[0]),
        T::zero(),
        T::zero(),
        T::of(n * p_raw2[1]),
    );
    for o in obs {
        o.r_xy_raw += add;
    }
}

/// The calibration model's noise factor on the standard deviations in force.
fn sigma_scale(n: &NavTuning, division: BeaconDivision) -> f64 {
    match division {
        BeaconDivision::Time => n.noise_sigma_scale,
        BeaconDivision::Frequency => n.noise_sigma_scale * n.frequency_division_sigma_factor,
    }
}

/// The health monitor's fault counters from the driver's.
fn fault_counters(c: &northstar_driver::DriverCounters) -> health::FaultCounters {
    health::FaultCounters {
        checksum_errors: c.bad_crc,
        framing_errors: c
            .oversize
            .saturating_add(c.unknown_type)
            .saturating_add(c.bad_length),
        missed_reports: c.reports_lost,
        other_errors: c
            .bad_payload
            .saturating_add(c.port_errors)
            .saturating_add(c.timeouts),
    }
}

/// The telemetry sensor state of a driver state.
fn sensor_state(s: &DriverState) -> SensorState {
    match s {
        DriverState::Probing { .. } => SensorState::Off,
        DriverState::Configuring(_) => SensorState::Configuring,
        DriverState::Streaming | DriverState::Ready => SensorState::Running,
        DriverState::Silent => SensorState::Silent,
        DriverState::Failed { .. } => SensorState::Failed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sensor's mean line of sight under GLSDC's per-beacon weights has the variance a
    /// whole-field shift of variance `P` plus independent noise `R` really gives it,
    /// `R/n + P`, for every beacon count (with `P` on each beacon it would be `(R + P)/n`).
    #[test]
    fn the_consider_term_gives_the_mean_line_of_sight_its_true_variance() {
        let (r, p) = ([87.5, 92.0], [2162.0, 25.0]);
        for n in 1..=MAX_BEACONS {
            let mut obs: Vec<RawObservation<f64>, MAX_OBS> = Vec::new();
            for b in 0..n {
                let _ = obs.push(RawObservation {
                    sensor: 0,
                    beacon: u8::try_from(b).unwrap_or(0),
                    xy_raw: [0.0; 2],
                    r_xy_raw: Matrix2::new(r[0], 0.0, 0.0, r[1]),
                });
            }
            add_shift_consider(&mut obs, p);
            for a in 0..2 {
                let info: f64 = obs.iter().map(|o| 1.0 / o.r_xy_raw[(a, a)]).sum();
                #[allow(clippy::cast_precision_loss)] // n <= MAX_BEACONS
                let truth = r[a] / n as f64 + p[a];
                assert!((1.0 / info - truth).abs() < 1e-9 * truth, "n {n} axis {a}");
            }
        }
    }

    #[test]
    fn no_shift_no_consider_term() {
        let mut obs = [RawObservation {
            sensor: 0,
            beacon: 0,
            xy_raw: [1.0, 2.0],
            r_xy_raw: Matrix2::new(4.0, 0.5, 0.5, 9.0),
        }; 3];
        add_shift_consider(&mut obs, [0.0; 2]);
        assert!(obs
            .iter()
            .all(|o| o.r_xy_raw == Matrix2::new(4.0, 0.5, 0.5, 9.0)));
    }
}

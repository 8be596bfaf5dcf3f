//! The application: the components wired into one fixed-rate cycle.
//!
//! Components (each owns its state and its telecommands; `docs/architecture.md` has the
//! diagram and where a change goes):
//! - [`SensorManager`]: drivers, per-sensor state, the calibrated observations;
//! - [`NavPipeline`]: GLSDC with near-field feedback and the filter;
//! - [`ModeManager`]: the health monitor and the mode in force;
//! - [`Downlink`]: framing, periods, telemetry counters;
//! - [`Commanding`]: telecommand counters, calibration upload and dump.
//!
//! One base tick ([`App::tick`]) does, in this fixed order:
//! 1. telecommands: validate, hand to the owning component, ack or nack (at most
//!    [`MAX_TC_PER_TICK`]);
//! 2. drain every sensor link through its driver (reports, restart and silence events);
//! 3. navigation group (every `nav_divisor` ticks, so at most once a tick): propagate the
//!    filter to now (at most [`MAX_CATCHUP_STEPS`] steps); the calibrated observations (bias
//!    correction, noise eq 5.8 scaled, R_bias eq 5.9); GLSDC with near-field feedback
//!    (section V.D; at most [`MAX_SOLVES_PER_CYCLE`] solves, acquisition's spread over
//!    cycles); filter update; health step; navigation telemetry;
//! 4. housekeeping group: sensor health and housekeeping telemetry, CPU load window;
//! 5. one chunk of a calibration dump, if one was requested;
//! 6. the cycle budget: execution time on the handed clock, overrun and slip counting, and
//!    the watchdog, kicked only while the app is not in Fault.
//!
//! Time comes only from the clock, so the same inputs give the same telemetry bytes.

use crate::acquisition::AcquisitionState;
use crate::commanding::Commanding;
pub use crate::config::BootError;
use crate::config::{AppConfig, AppConfigError};
use crate::downlink::{Downlink, Periodic};
use crate::events;
use crate::executive::{CycleStats, RateGroups};
use crate::hal::{ChaserRateSource, MonotonicClock, TelecommandSource, TelemetrySink, Watchdog};
use crate::modes::ModeManager;
use crate::navigation::{NavCycle, NavPipeline};
use crate::sensors::{Observations, SensorManager};
use crate::{FlightReal, MAX_BEACONS};
use glsdc::RawObservation;
use glsdc::{Geometry, SensorMount};
use health::{HealthMonitor, HealthOutput};
use heapless::Vec;
use nalgebra::Vector3;
use nav_types::{convert3, Real};
use northstar_driver::DriverState;
use northstar_model::UnitCalibration;
use telemetry::codes::{EventCode, Severity};
use telemetry::{CommandAck, NackReason, Telecommand, TmMessage};

pub use crate::acquisition::MAX_SOLVES_PER_CYCLE;
pub use crate::commanding::MAX_TABLE_LEN;
pub use crate::navigation::{NavSnapshot, MAX_CATCHUP_STEPS};
pub use crate::sensors::SensorPort;

/// Telecommands handled per base tick at most (the rest wait for the next tick).
pub const MAX_TC_PER_TICK: usize = 4;
/// Software version in housekeeping.
pub const VERSION: [u8; 3] = [0, 1, 0];

/// The hardware one tick talks to, borrowed for that tick.
pub struct Io<'a, P: SensorPort> {
    /// One port per configured sensor, in sensor order.
    pub ports: &'a mut [P],
    /// Telemetry out.
    pub telemetry: &'a mut dyn TelemetrySink,
    /// Telecommands in.
    pub commands: &'a mut dyn TelecommandSource,
    /// Chaser angular rate, if the bus has a gyro.
    pub gyro: &'a mut dyn ChaserRateSource,
    /// Watchdog.
    pub watchdog: &'a mut dyn Watchdog,
}

/// Counters of the telemetry and telecommand paths.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Packets handed to the sink.
    pub tm_sent: u32,
    /// Packets the sink refused or that could not be framed.
    pub tm_dropped: u32,
    /// Telecommands accepted.
    pub tc_accepted: u32,
    /// Telecommands rejected.
    pub tc_rejected: u32,
    /// Calibration tables applied.
    pub tables_applied: u32,
}

/// What a telecommand handler decided: ack now, ack when it takes effect, or nack.
type Verdict = Result<Ack, NackReason>;

/// When a taken telecommand is acked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ack {
    /// Now.
    Now,
    /// When it takes effect (mode commands: at the next health step).
    Deferred,
}

/// The relative-navigation application, its navigation numerics in precision `T`
/// ([`FlightReal`] unless named: the SIL and the flight image run that; the precision test
/// also runs `App<f64>`, booted by [`App::boot`]).
pub struct App<T: Real = FlightReal> {
    cfg: AppConfig,
    groups: RateGroups,
    stats: CycleStats,
    sensors: SensorManager,
    nav: NavPipeline<T>,
    modes: ModeManager,
    downlink: Downlink,
    commanding: Commanding,
    nav_cycles: u64,
    hk_cycles: u64,
    boot_us: Option<u64>,
}

/// The GLSDC geometry of the configured mounts and beacons, each sensor at its boot table.
pub(crate) fn geometry(cfg: &AppConfig, sensors: &SensorManager) -> Result<Geometry, BootError> {
    let mut mounts: Vec<SensorMount, { crate::MAX_SENSORS }> = Vec::new();
    for (s, table) in cfg.sensors.iter().zip(sensors.boot_tables()) {
        let mount = SensorMount::from_calibration(
            Vector3::from(s.position_m),
            s.attitude().to_dcm(),
            table,
        )
        .map_err(BootError::Geometry)?;
        mounts.push(mount).map_err(|_| BootError::TooManySensors {
            found: cfg.sensors.len(),
        })?;
    }
    let beacons: Vec<Vector3<f64>, MAX_BEACONS> = cfg
        .beacons
        .iter()
        .map(|b| Vector3::from(b.position_m))
        .collect();
    let target = glsdc::Target::new(&beacons).map_err(BootError::Geometry)?;
    Geometry::new(&mounts, target).map_err(BootError::Geometry)
}

impl App {
    /// Boots the app in the flight precision: validates the configuration, takes each
    /// sensor's calibration (`calibrations[i]` for sensor `i`; the Appendix B tables when
    /// absent), builds the GLSDC geometry and the drivers. Sensors are configured by their
    /// drivers from the first tick on; the mode machine starts in Init and goes to Acquire
    /// on the first report.
    pub fn new(cfg: AppConfig, calibrations: &[UnitCalibration]) -> Result<Self, BootError> {
        Self::boot(cfg, calibrations)
    }
}

impl<T: Real> App<T> {
    /// [`App::new`] in the precision `T` (`App::<f64>::boot` for the double-precision
    /// reference).
    pub fn boot(cfg: AppConfig, calibrations: &[UnitCalibration]) -> Result<Self, BootError> {
        cfg.validate().map_err(BootError::Config)?;
        let sensors = SensorManager::new(&cfg, calibrations)?;
        let geometry = geometry(&cfg, &sensors)?;
        let groups = RateGroups::new(cfg.rates).map_err(AppConfigError::Rates)?;
        let nav = NavPipeline::new(&cfg, &geometry).map_err(AppConfigError::Filter)?;
        let monitor = HealthMonitor::new(cfg.health).map_err(AppConfigError::Health)?;
        let mut modes = ModeManager::new(monitor);
        for (sensor, mode) in sensors.sensitivity_modes() {
            modes.set_sensitivity_mode(sensor, mode);
        }
        let downlink = Downlink::new(&cfg.telemetry);
        Ok(Self {
            cfg,
            groups,
            stats: CycleStats::default(),
            sensors,
            nav,
            modes,
            downlink,
            commanding: Commanding::new(),
            nav_cycles: 0,
            hk_cycles: 0,
            boot_us: None,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &AppConfig {
        &self.cfg
    }

    /// The navigation mode.
    pub fn mode(&self) -> health::Mode {
        self.modes.mode()
    }

    /// The filter's current output.
    pub fn filter_output(&self) -> nav_filter::FilterOutput<T> {
        self.nav.filter_output()
    }

    /// What the last navigation cycle did.
    pub fn snapshot(&self) -> &NavSnapshot {
        self.nav.snapshot()
    }

    /// Where the acquisition's feedback iteration stands (`Cold` in Track and Coast).
    pub fn acquisition(&self) -> &AcquisitionState<T> {
        self.nav.acquisition()
    }

    /// Cycle statistics.
    pub fn cycle_stats(&self) -> &CycleStats {
        &self.stats
    }

    /// Telemetry and telecommand counters.
    pub fn link_counters(&self) -> LinkCounters {
        let tm = self.downlink.counters();
        let tc = self.commanding.counters();
        LinkCounters {
            tm_sent: tm.sent,
            tm_dropped: tm.dropped,
            tc_accepted: tc.accepted,
            tc_rejected: tc.rejected,
            tables_applied: tc.tables_applied,
        }
    }

    /// A sensor's driver state.
    pub fn sensor_state(&self, sensor: usize) -> Option<DriverState> {
        self.sensors.driver_state(sensor)
    }

    /// A sensor's driver counters.
    pub fn sensor_counters(&self, sensor: usize) -> Option<northstar_driver::DriverCounters> {
        self.sensors.driver_counters(sensor)
    }

    /// A sensor's bias correction in force, raw units.
    pub fn bias_correction_raw(&self, sensor: usize) -> Option<[f64; 2]> {
        self.sensors.bias(sensor).map(|b| b.correction_raw)
    }

    /// A sensor's current power-cycle shift estimate (section V.A.2) and the larger of its
    /// two axis standard deviations, raw units.
    pub fn bias_estimate_raw(&self, sensor: usize) -> Option<([f64; 2], f64)> {
        self.sensors
            .bias(sensor)
            .map(|b| (b.estimate_raw, b.sigma_raw))
    }

    /// A sensor's active calibration.
    pub fn calibration(&self, sensor: usize) -> Option<&UnitCalibration> {
        self.sensors.calibration(sensor)
    }

    /// One base tick. Call it every base period; `clock` is read at the start and the end
    /// of the cycle (the end only for the budget monitor).
    pub fn tick<P: SensorPort>(&mut self, clock: &dyn MonotonicClock, io: &mut Io<'_, P>) {
        let now = clock.now_us();
        if self.boot_us.is_none() {
            self.boot_us = Some(now);
        }
        let due = self.groups.advance();
        self.links(now, io);
        if due.navigation {
            self.navigation(now, io);
        }
        if due.housekeeping {
            self.housekeeping(now, io.telemetry);
        }
        self.dump_step(now, io.telemetry);
        let end = clock.now_us();
        let verdict = self
            .stats
            .record(now, end, self.groups.config().base_period_us());
        if verdict.overrun || verdict.slipped {
            let arg = self.stats.last_us;
            let ev = events::app_event(
                end,
                EventCode::Overrun,
                events::NO_SENSOR,
                arg,
                Severity::Warning,
            );
            self.emit(TmMessage::Event(ev), end, io.telemetry);
        }
        if self.modes.mode() != health::Mode::Fault {
            io.watchdog.kick();
        }
    }

    /// A final housekeeping packet (clean shutdown).
    pub fn shutdown<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        self.send_housekeeping(now, io.telemetry);
    }

    fn emit(&mut self, msg: TmMessage, now: u64, sink: &mut dyn TelemetrySink) {
        self.downlink.send(&msg, now, sink);
    }

    // The tick's steps below are not inlined (`#[inline(never)]`): each one's temporaries
    // then sit on the stack only while it runs, instead of all of them in one frame under
    // the navigation cycle's GLSDC (the flight image's stack budget, docs/performance.md
    // "Stack"). Structure only: the same calls in the same order.

    /// The telecommands and the sensor links of a tick, before its navigation cycle.
    #[inline(never)]
    fn links<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        self.handle_telecommands(now, io);
        self.sensors
            .drain(now, io.ports, &mut self.downlink, io.telemetry);
    }

    /// The table dump's step of a tick, after its navigation and housekeeping.
    #[inline(never)]
    fn dump_step(&mut self, now: u64, sink: &mut dyn TelemetrySink) {
        self.commanding
            .dump_step(now, &self.sensors, &mut self.downlink, sink);
    }

    #[inline(never)]
    fn navigation<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        self.nav_cycles += 1;
        let gyro = io.gyro.rate_radps().map(Vector3::from);
        self.nav
            .propagate_to(&self.cfg, now, gyro.map(|w| convert3(&w)));
        let mut raw = heapless::Vec::new();
        let obs = self.observations(now, &mut raw);
        let cycle = self.nav.cycle(
            &self.cfg,
            now,
            &obs,
            &raw,
            self.modes.mode_output(),
            self.sensors.len(),
        );
        self.health_step(now, &cycle, io.telemetry);
        self.nav.set_snapshot(cycle.snapshot);
        self.navigation_telemetry(now, &cycle, io.telemetry);
        self.sensors.end_cycle();
    }

    /// The cycle's observations (the sensor manager's noise model runs in this frame).
    #[inline(never)]
    fn observations(
        &mut self,
        now: u64,
        raw: &mut heapless::Vec<RawObservation<T>, { crate::sensors::MAX_OBS }>,
    ) -> Observations {
        self.sensors.observations::<T>(now, &self.cfg, raw)
    }

    /// The bias estimate from the cycle's residuals, the health monitor's step and what it
    /// decided.
    #[inline(never)]
    fn health_step(&mut self, now: u64, cycle: &NavCycle, sink: &mut dyn TelemetrySink) {
        let converged = cycle.glsdc == health::GlsdcStatus::Converged;
        self.sensors.estimate_bias(now, &cycle.residuals, converged);
        let cycles = self.sensors.health_cycles();
        let hout = self.modes.step(now, &cycles, cycle.glsdc, cycle.filter);
        drop(cycles);
        self.apply_health(now, &hout, sink);
    }

    #[inline(never)]
    fn navigation_telemetry(&mut self, now: u64, cycle: &NavCycle, sink: &mut dyn TelemetrySink) {
        if let Some(accepted) = cycle.line_of_sight_started {
            let ev = events::app_event(
                now,
                EventCode::LineOfSightFusion,
                events::NO_SENSOR,
                u32::from(accepted),
                Severity::Info,
            );
            self.emit(TmMessage::Event(ev), now, sink);
        }
        if let Some((msg, solves)) = cycle.glsdc_message {
            if self.downlink.due(Periodic::Glsdc, solves) {
                self.emit(TmMessage::GlsdcStatus(msg), now, sink);
            }
        }
        if self.downlink.due(Periodic::Raw, self.nav_cycles) {
            for i in 0..self.sensors.len() {
                if let Some(msg) = self.sensors.raw_message(i) {
                    self.emit(TmMessage::RawMeasurements(msg), now, sink);
                }
            }
        }
        if self.downlink.due(Periodic::Nav, self.nav_cycles) {
            let msg = self.nav.nav_message(now, self.modes.mode());
            self.emit(TmMessage::NavSolution(msg), now, sink);
            let cov = self.nav.covariance_message(now, cycle);
            self.emit(TmMessage::NavCovariance(cov), now, sink);
        }
    }

    fn apply_health(&mut self, now: u64, h: &HealthOutput, sink: &mut dyn TelemetrySink) {
        self.sensors.apply_health(h);
        if h.mode.reset_filter {
            self.nav.reset_filter();
            let ev = events::app_event(
                now,
                EventCode::FilterReset,
                events::NO_SENSOR,
                0,
                Severity::Info,
            );
            self.emit(TmMessage::Event(ev), now, sink);
        }
        if let Some(ack) = self.modes.take_ack(now, h) {
            self.commanding
                .send_ack(&ack, now, &mut self.downlink, sink);
        }
        for e in h.events.iter() {
            let ev = events::health_event(now, e);
            self.emit(TmMessage::Event(ev), now, sink);
        }
        if let Some(req) = h.beacon_power {
            let msg = events::beacon_power_message(now, &req, &self.cfg.beacons);
            self.emit(TmMessage::BeaconPowerRequest(msg), now, sink);
        }
        self.modes.set_mode(h.mode);
    }

    #[inline(never)]
    fn housekeeping(&mut self, now: u64, sink: &mut dyn TelemetrySink) {
        self.hk_cycles += 1;
        self.stats.close_window(now);
        if self.downlink.due(Periodic::Health, self.hk_cycles) {
            for i in 0..self.sensors.len() {
                if let Some(msg) = self.sensors.health_message(now, i) {
                    self.emit(TmMessage::SensorHealth(msg), now, sink);
                }
            }
        }
        if self.downlink.due(Periodic::Housekeeping, self.hk_cycles) {
            self.send_housekeeping(now, sink);
        }
    }

    fn send_housekeeping(&mut self, now: u64, sink: &mut dyn TelemetrySink) {
        let uptime = now.saturating_sub(self.boot_us.unwrap_or(now)) / 1_000_000;
        let s = self.stats;
        let tc = self.commanding.counters();
        let msg = telemetry::Housekeeping {
            time_us: now,
            uptime_s: u32::try_from(uptime).unwrap_or(u32::MAX),
            cycle_count: u32::try_from(s.cycles).unwrap_or(u32::MAX),
            cycle_time_us: s.last_us,
            max_cycle_time_us: s.max_us,
            overruns: s.overruns.saturating_add(s.slips),
            tc_accepted: tc.accepted,
            tc_rejected: tc.rejected.saturating_add(tc.link_rejected),
            cpu_load: f32::from(s.load_permille) / 10.0,
            mode: self.modes.mode().code(),
            version: VERSION,
        };
        self.emit(TmMessage::Housekeeping(msg), now, sink);
    }

    // ----- telecommands -----

    fn handle_telecommands<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        self.commanding
            .set_link_rejected(io.commands.rejected_count());
        let mut buf = [0u8; telemetry::MAX_PACKET_LEN];
        for _ in 0..MAX_TC_PER_TICK {
            let Some(n) = io.commands.poll(&mut buf) else {
                break;
            };
            let bytes = buf.get(..n).unwrap_or(&[]);
            let (seq, code) = telemetry::tc::peek_tc(bytes);
            let verdict = match telemetry::decode_tc(bytes, self.cfg.telemetry.tc_apid) {
                Err(e) => Err(NackReason::from(e)),
                Ok(tc) => self.dispatch(now, seq, code, tc, io.telemetry),
            };
            let ack = match verdict {
                Ok(Ack::Now) => CommandAck::accepted(now, seq, code),
                // Deferred: the ack follows when the command takes effect.
                Ok(Ack::Deferred) => continue,
                Err(reason) => CommandAck::rejected(now, seq, code, reason),
            };
            self.commanding
                .send_ack(&ack, now, &mut self.downlink, io.telemetry);
        }
    }

    /// Hands one valid telecommand to the component that owns it. `Err`: nack, nothing
    /// changed.
    fn dispatch(
        &mut self,
        now: u64,
        seq: u16,
        code: u8,
        tc: Telecommand,
        sink: &mut dyn TelemetrySink,
    ) -> Verdict {
        match tc {
            Telecommand::Noop(_) => Ok(Ack::Now),
            Telecommand::SetSensitivity(c) => {
                let mode = self.sensors.set_sensitivity(&c)?;
                let sensor = nav_types::SensorId(c.sensor);
                self.modes.set_sensitivity_mode(sensor, mode);
                Ok(Ack::Now)
            }
            Telecommand::SetBeaconSchedule(c) => {
                self.sensors.set_beacon_schedule(&c, &self.cfg)?;
                Ok(Ack::Now)
            }
            Telecommand::SetTelemetryRate(c) => {
                self.downlink.set_rate(&c)?;
                Ok(Ack::Now)
            }
            Telecommand::ResetFilter(_) => {
                self.modes.command_reset(seq, code);
                Ok(Ack::Deferred)
            }
            Telecommand::SetMode(c) => {
                self.modes.command_mode(c.mode, seq, code)?;
                Ok(Ack::Deferred)
            }
            Telecommand::CalUploadBegin(b) => {
                self.commanding.upload().begin(&b)?;
                Ok(Ack::Now)
            }
            Telecommand::CalUploadChunk(c) => {
                self.commanding.upload().chunk(&c)?;
                Ok(Ack::Now)
            }
            Telecommand::CalUploadAbort(_) => {
                self.commanding.upload().abort();
                Ok(Ack::Now)
            }
            Telecommand::CalUploadCommit(_) => self.commit_table(now, sink),
            Telecommand::RequestCalDump(_) => {
                self.commanding.request_dump()?;
                Ok(Ack::Now)
            }
        }
    }

    /// `CalUploadCommit`: decodes the uploaded table and applies it to every sensor of its
    /// unit; the filter restarts (its state was built under the old table).
    fn commit_table(&mut self, now: u64, sink: &mut dyn TelemetrySink) -> Verdict {
        let bytes = self.commanding.commit_upload()?;
        let Ok(file) = northstar_model::table_file::decode(bytes) else {
            let ev = events::app_event(
                now,
                EventCode::CalibrationRejected,
                events::NO_SENSOR,
                0,
                Severity::Warning,
            );
            self.emit(TmMessage::Event(ev), now, sink);
            return Err(NackReason::TableRejected);
        };
        let applied = self
            .sensors
            .apply_table(&file, now, &mut self.downlink, sink);
        if applied == 0 {
            return Err(NackReason::UnknownUnit);
        }
        self.commanding.count_tables(applied);
        self.nav.restart();
        Ok(Ack::Now)
    }
}

//! The application: boot, the fixed-rate cycle, and everything it wires together.
//!
//! One base tick ([`App::tick`]) does, in this fixed order:
//! 1. telecommands: validate, apply, ack or nack (at most [`MAX_TC_PER_TICK`]);
//! 2. drain every sensor link through its driver (reports, restart and silence events);
//! 3. navigation group (every `nav_divisor` ticks): propagate the filter to now;
//!    subtract the health monitor's bias correction from each fresh report; calibrate
//!    (noise eq 5.8 scaled, R_bias eq 5.9 while a shift is being estimated); GLSDC with
//!    near-field feedback (section V.D); filter update; health step; navigation telemetry;
//! 4. housekeeping group: sensor health and housekeeping telemetry, CPU load window;
//! 5. one chunk of a calibration dump, if one was requested;
//! 6. the cycle budget: execution time on the handed clock, overrun and slip counting, and
//!    the watchdog, kicked only while the app is not in Fault.
//!
//! Time comes only from the clock, so the same inputs give the same telemetry bytes.

use crate::config::{AppConfig, AppConfigError, BeaconDivision, TmFraming};
use crate::events;
use crate::executive::{CycleStats, RateGroups};
use crate::hal::{ChaserRateSource, MonotonicClock, TelecommandSource, TelemetrySink, Watchdog};
use crate::{MAX_BEACONS, MAX_SENSORS};
use glsdc::{FeedbackConfig, Geometry, LedAxis, Pose, RawObservation, SensorMount, SolveStatus};
use health::{
    CycleInput, FilterStatus, FixOutcome, HealthMonitor, HealthOutput, ModeCommand,
    SensitivityMode, SensorCycle,
};
use heapless::Vec;
use nalgebra::{Matrix2, Vector3};
use nav_filter::{NavFilter, PoseFix, Quality, UpdateOutcome};
use nav_types::{BeaconMeasurement, FrequencyId, Mrp, SensitivityLevel, SensorId};
use northstar_driver::{Driver, DriverEvent, DriverOutput, DriverState, Sensitivity};
use northstar_model::noise;
use northstar_model::{CalibrationTable, RawXyi, UnitCalibration};
use telemetry::catalog::Message as _;
use telemetry::codes::{EventCode, Severity};
use telemetry::{
    CalibrationUpload, CcsdsFramer, CommandAck, Cuc, MavlinkFramer, NackReason, Telecommand,
    TmMessage,
};

/// Telecommands handled per base tick at most (the rest wait for the next tick).
pub const MAX_TC_PER_TICK: usize = 4;
/// Largest calibration table the upload accepts, bytes.
pub const MAX_TABLE_LEN: usize = northstar_model::table_file::MAX_FILE_LEN;
/// Most filter steps one navigation cycle propagates to catch up; beyond that the
/// filter restarts at the current time (the app was stalled for over a second).
pub const MAX_CATCHUP_STEPS: u32 = 50;
/// Software version in housekeeping.
pub const VERSION: [u8; 3] = [0, 1, 0];

const MAX_OBS: usize = glsdc::MAX_OBS;

/// A serial port to one Northstar sensor.
pub trait SensorPort: embedded_io::Read + embedded_io::ReadReady + embedded_io::Write {
    /// Sets the UART baud rate (the driver asks for it while probing and configuring).
    fn set_baud(&mut self, baud: u32);
}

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

/// Why the app did not start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BootError {
    /// The configuration is invalid.
    Config(AppConfigError),
    /// A calibration table for a sensor is invalid.
    Calibration {
        /// Sensor index.
        sensor: u8,
    },
    /// The GLSDC geometry could not be built (a mount or beacon set it refuses).
    Geometry,
}

/// Per-sensor state the app keeps beside the driver.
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
    bias_correction_raw: [f64; 2],
    bias_inflation_raw2: [f64; 2],
    bias_estimate_raw: [f64; 2],
    bias_sigma_raw: f64,
    auto_sensitivity: bool,
    saturations: u32,
    restarts: u16,
    last_visible: u8,
    configured_once: bool,
}

/// Observation bookkeeping beside the GLSDC input.
#[derive(Clone, Copy, Debug)]
struct ObsMeta {
    sensor: u8,
    beacon: u8,
    frequency: FrequencyId,
    sigma_raw: [f64; 2],
}

/// What the last navigation cycle produced (for telemetry and tests).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NavSnapshot {
    /// GLSDC ran this cycle.
    pub solved: bool,
    /// Its status.
    pub glsdc: Option<SolveStatus>,
    /// Its pose, when it converged.
    pub pose: Option<Pose>,
    /// Observations used.
    pub observations: u8,
    /// GLSDC iterations of the last solve.
    pub iterations: u8,
    /// Solves performed (1 + near-field passes).
    pub solves: u8,
    /// GLSDC cost.
    pub cost: f64,
    /// What the filter did with the fix.
    pub fix: FixOutcome,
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

enum Framer {
    Ccsds(CcsdsFramer),
    Mavlink(MavlinkFramer),
}

/// Per-message downlink periods, changeable by telecommand.
#[derive(Clone, Copy, Debug)]
struct TmPeriods {
    nav: u16,
    raw: u16,
    glsdc: u16,
    health: u16,
    housekeeping: u16,
}

/// The relative-navigation application.
pub struct App {
    cfg: AppConfig,
    groups: RateGroups,
    stats: CycleStats,
    sensors: Vec<SensorSlot, MAX_SENSORS>,
    geometry: Geometry,
    filter: NavFilter,
    filter_started: bool,
    health: HealthMonitor,
    mode: health::ModeOutput,
    last_pose: Option<Pose>,
    snapshot: NavSnapshot,
    nav_cycles: u64,
    hk_cycles: u64,
    glsdc_cycles: u64,
    boot_us: Option<u64>,
    framer: Framer,
    periods: TmPeriods,
    links: LinkCounters,
    pending_mode: Option<(ModeCommand, u16, u8)>,
    upload: CalibrationUpload<MAX_TABLE_LEN>,
    dump: Option<(u8, u16)>,
    division: BeaconDivision,
    fixes_used: u8,
    link_rejected: u32,
}

fn default_mode_output() -> health::ModeOutput {
    health::ModeOutput {
        mode: health::Mode::Init,
        previous: health::Mode::Init,
        reset_filter: false,
        use_warm_start: false,
        feed_filter: true,
        output_valid: false,
        command_rejected: None,
    }
}

/// Frames `msg` in the configured framing and hands it to the sink, counting it as sent or
/// dropped (a sink that refuses it, or a message that does not frame).
fn send_tm(
    framer: &mut Framer,
    links: &mut LinkCounters,
    msg: &TmMessage,
    now: u64,
    sink: &mut dyn TelemetrySink,
) {
    let mut buf = [0u8; telemetry::MAX_PACKET_LEN];
    let framed = match framer {
        Framer::Ccsds(f) => f.frame_tm(msg, Cuc::from_us(now), &mut buf),
        Framer::Mavlink(f) => f.frame(msg, &mut buf),
    };
    match framed {
        Ok(n) if sink.send(buf.get(..n).unwrap_or(&[])) => {
            links.tm_sent = links.tm_sent.saturating_add(1)
        }
        _ => links.tm_dropped = links.tm_dropped.saturating_add(1),
    }
}

/// True on every `period`-th count (never for a period of 0: the message is off).
fn due_every(count: u64, period: u16) -> bool {
    period > 0 && count.is_multiple_of(u64::from(period))
}

/// The upper triangle `xx xy xz yy yz zz` of the 3x3 diagonal block of `m` at `at`.
fn upper_triangle<const N: usize>(m: &nalgebra::SMatrix<f64, N, N>, at: usize) -> [f32; 6] {
    let g = |i: usize, j: usize| m.get((at + i, at + j)).copied().unwrap_or(0.0) as f32;
    [g(0, 0), g(0, 1), g(0, 2), g(1, 1), g(1, 2), g(2, 2)]
}

fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl App {
    /// Boots the app: validates the configuration, takes each sensor's calibration
    /// (`calibrations[i]` for sensor `i`; the Appendix B tables when absent), builds the
    /// GLSDC geometry and the drivers. Sensors are configured by their drivers from the
    /// first tick on; the mode machine starts in Init and goes to Acquire on the first
    /// report.
    pub fn new(cfg: AppConfig, calibrations: &[UnitCalibration]) -> Result<Self, BootError> {
        cfg.validate().map_err(BootError::Config)?;
        let mut sensors: Vec<SensorSlot, MAX_SENSORS> = Vec::new();
        let mut mounts: Vec<SensorMount, MAX_SENSORS> = Vec::new();
        for (i, s) in cfg.sensors.iter().enumerate() {
            let calibration = calibrations
                .get(i)
                .copied()
                .unwrap_or_else(UnitCalibration::appendix_b);
            calibration
                .validate()
                .map_err(|_| BootError::Calibration { sensor: i as u8 })?;
            // Automatic sensitivity is the health monitor's (hysteresis, dwell, matching
            // calibration table), so the sensor itself is always held at a fixed level;
            // it starts at the most sensitive one, which far targets need.
            let (level, auto) = match s.driver.sensitivity {
                Sensitivity::Fixed(l) => (l, false),
                Sensitivity::Auto => (SensitivityLevel::L1, true),
            };
            let mut driver_cfg = s.driver.clone();
            driver_cfg.sensitivity = Sensitivity::Fixed(level);
            let driver = Driver::new(SensorId(i as u8), driver_cfg).map_err(|error| {
                BootError::Config(AppConfigError::Sensor {
                    index: i as u8,
                    error,
                })
            })?;
            let table = calibration.table(level);
            let mount = SensorMount::from_calibration(
                Vector3::from(s.position_m),
                s.attitude().to_dcm(),
                table,
            )
            .map_err(|_| BootError::Geometry)?;
            let _ = mounts.push(mount);
            let _ = sensors.push(SensorSlot {
                driver,
                unit_id: s.unit_id,
                calibration,
                latest: Vec::new(),
                latest_arrival_us: 0,
                fresh: false,
                events: health::DriverEvents::default(),
                level,
                bias_correction_raw: [0.0; 2],
                bias_inflation_raw2: [0.0; 2],
                bias_estimate_raw: [0.0; 2],
                bias_sigma_raw: 0.0,
                auto_sensitivity: auto,
                saturations: 0,
                restarts: 0,
                last_visible: 0,
                configured_once: false,
            });
        }
        let beacons: Vec<Vector3<f64>, MAX_BEACONS> = cfg
            .beacons
            .iter()
            .map(|b| Vector3::from(b.position_m))
            .collect();
        let target = glsdc::Target::new(&beacons).map_err(|_| BootError::Geometry)?;
        let geometry = Geometry::new(&mounts, target).map_err(|_| BootError::Geometry)?;
        let groups =
            RateGroups::new(cfg.rates).map_err(|e| BootError::Config(AppConfigError::Rates(e)))?;
        let filter = NavFilter::new(cfg.filter, 0)
            .map_err(|e| BootError::Config(AppConfigError::Filter(e)))?;
        let mut health = HealthMonitor::new(cfg.health)
            .map_err(|e| BootError::Config(AppConfigError::Health(e)))?;
        for (i, s) in sensors.iter().enumerate() {
            let mode = if s.auto_sensitivity {
                SensitivityMode::Auto
            } else {
                SensitivityMode::Fixed(s.level)
            };
            health.set_sensitivity_mode(SensorId(i as u8), mode);
        }
        let t = &cfg.telemetry;
        let framer = match t.framing {
            TmFraming::Ccsds => Framer::Ccsds(CcsdsFramer::new()),
            TmFraming::Mavlink => Framer::Mavlink(MavlinkFramer::new(
                t.mavlink_system_id,
                t.mavlink_component_id,
            )),
        };
        let periods = TmPeriods {
            nav: t.nav_every,
            raw: t.raw_every,
            glsdc: t.glsdc_every,
            health: t.health_every,
            housekeeping: t.housekeeping_every,
        };
        let division = cfg.nav.division;
        Ok(Self {
            cfg,
            groups,
            stats: CycleStats::default(),
            sensors,
            geometry,
            filter,
            filter_started: false,
            health,
            mode: default_mode_output(),
            last_pose: None,
            snapshot: NavSnapshot::default(),
            nav_cycles: 0,
            hk_cycles: 0,
            glsdc_cycles: 0,
            boot_us: None,
            framer,
            periods,
            links: LinkCounters::default(),
            pending_mode: None,
            upload: CalibrationUpload::new(),
            dump: None,
            division,
            fixes_used: 0,
            link_rejected: 0,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &AppConfig {
        &self.cfg
    }

    /// The navigation mode.
    pub fn mode(&self) -> health::Mode {
        self.mode.mode
    }

    /// The filter's current output.
    pub fn filter_output(&self) -> nav_filter::FilterOutput {
        self.filter.output()
    }

    /// What the last navigation cycle did.
    pub fn snapshot(&self) -> &NavSnapshot {
        &self.snapshot
    }

    /// Cycle statistics.
    pub fn cycle_stats(&self) -> &CycleStats {
        &self.stats
    }

    /// Telemetry and telecommand counters.
    pub fn link_counters(&self) -> LinkCounters {
        self.links
    }

    /// A sensor's driver state.
    pub fn sensor_state(&self, sensor: usize) -> Option<DriverState> {
        self.sensors.get(sensor).map(|s| s.driver.state())
    }

    /// A sensor's driver counters.
    pub fn sensor_counters(&self, sensor: usize) -> Option<northstar_driver::DriverCounters> {
        self.sensors.get(sensor).map(|s| s.driver.counters())
    }

    /// A sensor's bias correction in force, raw units.
    pub fn bias_correction_raw(&self, sensor: usize) -> Option<[f64; 2]> {
        self.sensors.get(sensor).map(|s| s.bias_correction_raw)
    }

    /// A sensor's current power-cycle shift estimate (section V.A.2) and the larger of its
    /// two axis standard deviations, raw units.
    pub fn bias_estimate_raw(&self, sensor: usize) -> Option<([f64; 2], f64)> {
        self.sensors
            .get(sensor)
            .map(|s| (s.bias_estimate_raw, s.bias_sigma_raw))
    }

    /// A sensor's active calibration.
    pub fn calibration(&self, sensor: usize) -> Option<&UnitCalibration> {
        self.sensors.get(sensor).map(|s| &s.calibration)
    }

    /// One base tick. Call it every base period; `clock` is read at the start and the end
    /// of the cycle (the end only for the budget monitor).
    pub fn tick<P: SensorPort>(&mut self, clock: &dyn MonotonicClock, io: &mut Io<'_, P>) {
        let now = clock.now_us();
        if self.boot_us.is_none() {
            self.boot_us = Some(now);
        }
        let due = self.groups.advance();
        self.handle_telecommands(now, io);
        self.drain_sensors(now, io);
        if due.navigation {
            self.navigation(now, io);
        }
        if due.housekeeping {
            self.housekeeping(now, io);
        }
        self.dump_step(now, io);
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
        if self.mode.mode != health::Mode::Fault {
            io.watchdog.kick();
        }
    }

    /// A final housekeeping packet (clean shutdown).
    pub fn shutdown<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        self.send_housekeeping(now, io);
    }

    fn emit(&mut self, msg: TmMessage, now: u64, sink: &mut dyn TelemetrySink) {
        send_tm(&mut self.framer, &mut self.links, &msg, now, sink);
    }

    fn drain_sensors<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        for (i, slot) in self.sensors.iter_mut().enumerate() {
            let Some(port) = io.ports.get_mut(i) else {
                continue;
            };
            let mut driver_events: Vec<DriverEvent, 16> = Vec::new();
            let mut reports = 0u32;
            let latest = &mut slot.latest;
            let arrival = &mut slot.latest_arrival_us;
            slot.driver.poll(port, now, &mut |out| match out {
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
                slot.fresh = true;
                if let Some(m) = slot.latest.first() {
                    slot.level = m.sensitivity;
                }
            }
            for e in &driver_events {
                match *e {
                    DriverEvent::SetPortBaud { baud } => port.set_baud(baud),
                    DriverEvent::Configured => slot.configured_once = true,
                    // The power-on banner before the first configuration is the boot
                    // itself, not a restart; every later one is (section V.A.2).
                    DriverEvent::Restarted { .. } if slot.configured_once => {
                        slot.events.restart_detected = true;
                        slot.restarts = slot.restarts.saturating_add(1);
                    }
                    DriverEvent::Silent => slot.events.silent = true,
                    DriverEvent::Recovered => slot.events.recovered = true,
                    _ => {}
                }
            }
            let c = slot.driver.counters();
            slot.events.faults = health::FaultCounters {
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
            };
            for e in &driver_events {
                if let Some(ev) = events::driver_event(now, i as u8, e) {
                    // `self.sensors` is borrowed: the framer and counters are separate fields.
                    let msg = TmMessage::Event(ev);
                    send_tm(&mut self.framer, &mut self.links, &msg, now, io.telemetry);
                }
            }
        }
    }

    /// Brings the filter's clock up to `now` by whole steps.
    fn propagate_to(&mut self, now: u64, gyro: Option<Vector3<f64>>) {
        if !self.filter_started {
            if let Ok(f) = NavFilter::new(self.cfg.filter, now) {
                self.filter = f;
            }
            self.filter_started = true;
            return;
        }
        let step = self.cfg.filter.step_us;
        let mut steps = 0;
        while self.filter.time_us().saturating_add(step) <= now {
            if steps == MAX_CATCHUP_STEPS {
                // Stalled: start the filter again at the present rather than spin.
                if let Ok(f) = NavFilter::new(self.cfg.filter, now) {
                    self.filter = f;
                }
                break;
            }
            self.filter.propagate(gyro);
            steps += 1;
        }
    }

    /// The calibration model's noise factor on the standard deviations in force.
    fn sigma_scale(&self) -> f64 {
        let n = &self.cfg.nav;
        match self.division {
            BeaconDivision::Time => n.noise_sigma_scale,
            BeaconDivision::Frequency => n.noise_sigma_scale * n.frequency_division_sigma_factor,
        }
    }

    /// Collects the fresh reports as GLSDC raw observations: bias-corrected X, Y, with
    /// the eq 5.8 covariance (scaled) plus the health monitor's inflation (eq 5.9).
    fn observations(
        &mut self,
        now: u64,
    ) -> (
        Vec<RawObservation, MAX_OBS>,
        Vec<ObsMeta, MAX_OBS>,
        [CalibrationTable; MAX_SENSORS],
        Option<u64>,
    ) {
        let scale2 = self.sigma_scale() * self.sigma_scale();
        let mut raw: Vec<RawObservation, MAX_OBS> = Vec::new();
        let mut meta: Vec<ObsMeta, MAX_OBS> = Vec::new();
        let mut tables = [CalibrationTable::appendix_b(SensitivityLevel::L1); MAX_SENSORS];
        let (mut t_sum, mut t_n) = (0u64, 0u64);
        for (s, slot) in self.sensors.iter_mut().enumerate() {
            if let Some(t) = tables.get_mut(s) {
                *t = *slot.calibration.table(slot.level);
            }
            slot.last_visible = 0;
            if !slot.fresh
                || now.saturating_sub(slot.latest_arrival_us) > self.cfg.nav.max_report_age_us
            {
                continue;
            }
            t_sum += slot.latest_arrival_us;
            t_n += 1;
            for m in &slot.latest {
                if m.intensity_raw == 0 {
                    continue;
                }
                slot.last_visible += 1;
                let Some(beacon) = self.cfg.beacon_index(m.frequency) else {
                    continue;
                };
                let i = f64::from(m.intensity_raw);
                if i >= noise::saturation_intensity_raw(m.sensitivity) {
                    // Saturated X, Y are not trusted (section V.A.3); health switches level.
                    slot.saturations = slot.saturations.saturating_add(1);
                    continue;
                }
                let xyi = RawXyi {
                    x: f64::from(m.x_raw),
                    y: f64::from(m.y_raw),
                    i,
                };
                let r_noise = noise::xy_covariance_raw(m.sensitivity, &xyi) * scale2;
                let infl = slot.bias_inflation_raw2;
                let r = r_noise + Matrix2::new(infl[0], 0.0, 0.0, infl[1]);
                let c = slot.bias_correction_raw;
                let ok = raw
                    .push(RawObservation {
                        sensor: s as u8,
                        beacon,
                        xy_raw: [xyi.x - c[0], xyi.y - c[1]],
                        r_xy_raw: r,
                    })
                    .is_ok();
                if ok {
                    let _ = meta.push(ObsMeta {
                        sensor: s as u8,
                        beacon,
                        frequency: m.frequency,
                        sigma_raw: [libm::sqrt(r_noise[(0, 0)]), libm::sqrt(r_noise[(1, 1)])],
                    });
                }
            }
        }
        let t_mean = t_sum.checked_div(t_n);
        (raw, meta, tables, t_mean)
    }

    fn initial_pose(&self) -> (Pose, bool) {
        if self.mode.use_warm_start {
            let out = self.filter.output();
            if out.quality != Quality::Uninitialised {
                return (
                    Pose::new(out.position_m, Mrp::from_quaternion(&out.attitude)),
                    true,
                );
            }
            if let Some(p) = self.last_pose {
                return (p, true);
            }
        }
        (
            Pose::new(
                Vector3::from(self.cfg.nav.cold_start_position_m),
                Mrp::identity(),
            ),
            false,
        )
    }

    fn navigation<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        self.nav_cycles += 1;
        let gyro = io.gyro.rate_radps().map(Vector3::from);
        self.propagate_to(now, gyro);
        let (raw, meta, tables, t_mean) = self.observations(now);
        let any_fresh = self.sensors.iter().any(|s| s.fresh);

        let mut snapshot = NavSnapshot::default();
        let mut glsdc_status = health::GlsdcStatus::NotRun;
        let mut filter_status = FilterStatus::default();
        let mut residuals: [Vec<health::Residual, MAX_BEACONS>; MAX_SENSORS] = Default::default();
        let mut glsdc_tm = None;
        let mut glsdc_blocks: Option<[f32; 12]> = None;
        if any_fresh {
            let (initial, warm) = self.initial_pose();
            let n = &self.cfg.nav;
            let fb = FeedbackConfig {
                // Warm: correct from the prediction (the online calibration of section VI.B);
                // cold: iterate the feedback from the first solution.
                passes: if warm {
                    n.warm_feedback_passes
                } else {
                    n.feedback_passes
                },
                correct_from_initial: warm && n.feedback_passes > 0,
                relaxation: n.feedback_relaxation,
                led: n.led_axis_target.map_or(LedAxis::TowardSensor, |a| {
                    LedAxis::TargetFrame(Vector3::from(a))
                }),
                inverse: northstar_model::InverseOptions::default(),
            };
            let ns = self.sensors.len();
            let result = glsdc::solve_with_feedback(
                &self.geometry,
                &tables[..ns],
                &raw,
                &initial,
                &n.solver,
                &fb,
            );
            let sol = &result.solution;
            snapshot.solved = true;
            snapshot.glsdc = Some(sol.status);
            snapshot.observations = raw.len() as u8;
            snapshot.iterations = sol.iterations;
            snapshot.solves = result.solves;
            snapshot.cost = sol.cost;
            self.glsdc_cycles += 1;
            glsdc_status = match sol.status {
                SolveStatus::Converged => health::GlsdcStatus::Converged,
                SolveStatus::TooFewObservations => health::GlsdcStatus::TooFewBeacons,
                SolveStatus::MaxIterations => health::GlsdcStatus::NotConverged,
                SolveStatus::NonFinite => health::GlsdcStatus::NonFinite,
                SolveStatus::Diverged | SolveStatus::IllConditioned | SolveStatus::InvalidInput => {
                    health::GlsdcStatus::Diverged
                }
            };
            // Post-fit residuals in raw units, per sensor, for the bias monitor.
            let mut rms = [0.0f32; MAX_SENSORS];
            let mut counts = [0u32; MAX_SENSORS];
            let mut max_res = 0.0f32;
            for r in &sol.residuals {
                let e = r.tangent_rad.norm() as f32;
                max_res = max_res.max(e);
                let s = usize::from(r.sensor);
                if let (Some(acc), Some(c)) = (rms.get_mut(s), counts.get_mut(s)) {
                    *acc += e * e;
                    *c += 1;
                }
                let (Some(raw_res), Some(m)) = (
                    r.raw,
                    meta.iter()
                        .find(|m| m.sensor == r.sensor && m.beacon == r.beacon),
                ) else {
                    continue;
                };
                if let Some(v) = residuals.get_mut(s) {
                    let _ = v.push(health::Residual {
                        frequency: m.frequency,
                        dx_raw: raw_res[0],
                        dy_raw: raw_res[1],
                        sigma_x_raw: m.sigma_raw[0],
                        sigma_y_raw: m.sigma_raw[1],
                    });
                }
            }
            for (acc, c) in rms.iter_mut().zip(counts.iter()) {
                if *c > 0 {
                    *acc = libm::sqrtf(*acc / *c as f32);
                }
            }
            if sol.status.is_usable() {
                let mut b = [0f32; 12];
                b[..6].copy_from_slice(&upper_triangle(&sol.covariance, 0));
                b[6..].copy_from_slice(&upper_triangle(&sol.covariance, 3));
                glsdc_blocks = Some(b);
                snapshot.pose = Some(sol.pose);
                self.last_pose = Some(sol.pose);
                if self.mode.feed_filter {
                    let fix_time = t_mean.unwrap_or(now).min(self.filter.time_us());
                    let fix = PoseFix {
                        time_us: fix_time,
                        position_m: sol.pose.position_m,
                        attitude: sol.pose.attitude.to_quaternion(),
                        covariance: sol.covariance,
                    };
                    let outcome = self.filter.update(&fix);
                    filter_status.fix = match outcome {
                        UpdateOutcome::Initialised => FixOutcome::Initialised,
                        UpdateOutcome::Accepted { nis } => {
                            filter_status.nis = nis;
                            FixOutcome::Accepted
                        }
                        UpdateOutcome::Rejected(nav_filter::Rejection::Gated { nis }) => {
                            filter_status.nis = nis;
                            FixOutcome::Rejected
                        }
                        UpdateOutcome::Rejected(_) => FixOutcome::Rejected,
                    };
                    if matches!(
                        filter_status.fix,
                        FixOutcome::Initialised | FixOutcome::Accepted
                    ) {
                        self.fixes_used = self.fixes_used.saturating_add(1);
                    }
                }
            }
            snapshot.fix = filter_status.fix;
            if due_every(self.glsdc_cycles, self.periods.glsdc) {
                let p = sol.pose;
                glsdc_tm = Some(telemetry::GlsdcStatus {
                    time_us: now,
                    cost: sol.cost as f32,
                    residual_rms: rms,
                    max_residual: max_res,
                    position_m: f32x3(&p.position_m),
                    mrp: f32x3(p.attitude.vector()),
                    iterations: sol.iterations,
                    converged: u8::from(sol.status.is_usable()),
                    measurements: raw.len() as u8,
                    near_field_passes: result.solves.saturating_sub(1),
                });
            }
        }
        let out = self.filter.output();
        filter_status.state_finite = out.position_m.iter().all(|x| x.is_finite())
            && out.covariance_diagonal.iter().all(|x| x.is_finite());

        // Health step.
        let mut cycles: Vec<SensorCycle<'_>, MAX_SENSORS> = Vec::new();
        for (i, slot) in self.sensors.iter().enumerate() {
            let _ = cycles.push(SensorCycle {
                sensor: SensorId(i as u8),
                events: slot.events,
                report_received: slot.fresh,
                measurements: if slot.fresh { &slot.latest } else { &[] },
                residuals: residuals.get(i).map_or(&[], |v| v.as_slice()),
                applied_correction_raw: slot.bias_correction_raw,
            });
        }
        let command = self.pending_mode.map(|(c, _, _)| c);
        let hout: HealthOutput = self.health.step(&CycleInput {
            now_us: now,
            sensors: &cycles,
            glsdc: glsdc_status,
            filter: filter_status,
            command,
        });
        drop(cycles);
        self.apply_health(now, &hout, io);
        self.snapshot = snapshot;

        // Navigation telemetry.
        if let Some(g) = glsdc_tm {
            self.emit(TmMessage::GlsdcStatus(g), now, io.telemetry);
        }
        if due_every(self.nav_cycles, self.periods.raw) {
            for i in 0..self.sensors.len() {
                if let Some(msg) = self.raw_message(i) {
                    self.emit(TmMessage::RawMeasurements(msg), now, io.telemetry);
                }
            }
        }
        if due_every(self.nav_cycles, self.periods.nav) {
            let msg = self.nav_message(now);
            self.emit(TmMessage::NavSolution(msg), now, io.telemetry);
            let mut filter_blocks = [0f32; 24];
            if let Some(p) = self.filter.covariance() {
                for (k, chunk) in filter_blocks.chunks_mut(6).enumerate() {
                    chunk.copy_from_slice(&upper_triangle(p, 3 * k));
                }
            }
            let cov = telemetry::NavCovariance {
                time_us: now,
                filter_blocks,
                glsdc_blocks: glsdc_blocks.unwrap_or([0.0; 12]),
                nis: filter_status.nis as f32,
                fix_outcome: match filter_status.fix {
                    FixOutcome::NoFix => 0,
                    FixOutcome::Initialised => 1,
                    FixOutcome::Accepted => 2,
                    FixOutcome::Rejected => 3,
                },
                glsdc_valid: u8::from(glsdc_blocks.is_some()),
            };
            self.emit(TmMessage::NavCovariance(cov), now, io.telemetry);
        }
        for slot in self.sensors.iter_mut() {
            slot.fresh = false;
            slot.events.restart_detected = false;
            slot.events.silent = false;
            slot.events.recovered = false;
        }
    }

    fn apply_health<P: SensorPort>(&mut self, now: u64, h: &HealthOutput, io: &mut Io<'_, P>) {
        for (i, slot) in self.sensors.iter_mut().enumerate() {
            let Some(o) = h.sensor(SensorId(i as u8)) else {
                continue;
            };
            slot.bias_correction_raw = o.bias.correction_raw;
            slot.bias_inflation_raw2 = o.bias.inflation_raw2;
            slot.bias_estimate_raw = o.bias.estimate_raw;
            slot.bias_sigma_raw = o.bias.estimate_sigma_raw[0].max(o.bias.estimate_sigma_raw[1]);
            if let Some(cmd) = o.sensitivity_command {
                // A refused request (link busy, not configured) is retried by the manager.
                let _ = slot.driver.set_sensitivity(Sensitivity::Fixed(cmd.level));
            }
            if let Some(level) = o.level {
                slot.level = level;
            }
        }
        if h.mode.reset_filter {
            self.filter.reset();
            self.fixes_used = 0;
            let ev = events::app_event(
                now,
                EventCode::FilterReset,
                events::NO_SENSOR,
                0,
                Severity::Info,
            );
            self.emit(TmMessage::Event(ev), now, io.telemetry);
        }
        if let Some((_, seq, code)) = self.pending_mode.take() {
            let ack = match h.mode.command_rejected {
                None => CommandAck::accepted(now, seq, code),
                Some(_) => CommandAck::rejected(now, seq, code, NackReason::BadState),
            };
            self.count_ack(&ack);
            self.emit(TmMessage::CommandAck(ack), now, io.telemetry);
        }
        for e in h.events.iter() {
            let ev = events::health_event(now, e);
            self.emit(TmMessage::Event(ev), now, io.telemetry);
        }
        if let Some(req) = h.beacon_power {
            let mut msg = telemetry::BeaconPowerRequest {
                time_us: now,
                frequency_id: [telemetry::tc::UNUSED_SLOT; telemetry::MAX_BEACONS],
                power_pct: [0; telemetry::MAX_BEACONS],
                reason: if req.power_ratio < 1.0 { 1 } else { 2 },
            };
            let pct = (f64::from(req.power_ratio) * 100.0).clamp(0.0, 255.0) as u8;
            for (k, b) in self
                .cfg
                .beacons
                .iter()
                .enumerate()
                .take(telemetry::MAX_BEACONS)
            {
                msg.frequency_id[k] = b.frequency.index();
                msg.power_pct[k] = pct;
            }
            self.emit(TmMessage::BeaconPowerRequest(msg), now, io.telemetry);
        }
        self.mode = h.mode;
    }

    fn count_ack(&mut self, ack: &CommandAck) {
        if ack.status == 0 {
            self.links.tc_accepted = self.links.tc_accepted.saturating_add(1);
        } else {
            self.links.tc_rejected = self.links.tc_rejected.saturating_add(1);
        }
    }

    fn raw_message(&self, sensor: usize) -> Option<telemetry::RawMeasurements> {
        let slot = self.sensors.get(sensor)?;
        if !slot.fresh {
            return None;
        }
        let mut msg = telemetry::RawMeasurements {
            time_us: slot.latest_arrival_us,
            x_raw: [0; telemetry::MAX_BEACONS],
            y_raw: [0; telemetry::MAX_BEACONS],
            intensity_raw: [0; telemetry::MAX_BEACONS],
            sensor: sensor as u8,
            count: 0,
            sensitivity: slot.level.number(),
            frequency_id: [telemetry::tc::UNUSED_SLOT; telemetry::MAX_BEACONS],
        };
        for (k, m) in slot.latest.iter().enumerate().take(telemetry::MAX_BEACONS) {
            msg.x_raw[k] = m.x_raw;
            msg.y_raw[k] = m.y_raw;
            msg.intensity_raw[k] = m.intensity_raw;
            msg.frequency_id[k] = m.frequency.index();
            msg.count += 1;
        }
        Some(msg)
    }

    fn nav_message(&self, now: u64) -> telemetry::NavSolution {
        let out = self.filter.output();
        let q = out.attitude;
        let mut cov = [0f32; 12];
        for (c, v) in cov.iter_mut().zip(out.covariance_diagonal.iter()) {
            *c = *v as f32;
        }
        let quality = match out.quality {
            Quality::Uninitialised => telemetry::codes::Quality::Invalid,
            Quality::Coasting => telemetry::codes::Quality::Coasting,
            Quality::Converging => telemetry::codes::Quality::Degraded,
            Quality::Good => telemetry::codes::Quality::Nominal,
        };
        telemetry::NavSolution {
            time_us: now,
            position_m: f32x3(&out.position_m),
            velocity_mps: f32x3(&out.velocity_m_s),
            attitude_q: [q.q0 as f32, q.qv.x as f32, q.qv.y as f32, q.qv.z as f32],
            rate_radps: f32x3(&out.rate_wrt_chaser_rad_s),
            cov_diag: cov,
            time_since_fix_s: out
                .time_since_fix_us
                .map_or(f32::INFINITY, |t| t as f32 * 1e-6)
                .min(f32::MAX),
            mode: self.mode.mode.code(),
            quality: quality.code(),
            fixes_used: self.fixes_used,
        }
    }

    fn housekeeping<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        self.hk_cycles += 1;
        self.stats.close_window(now);
        if due_every(self.hk_cycles, self.periods.health) {
            for i in 0..self.sensors.len() {
                let msg = self.health_message(now, i);
                self.emit(TmMessage::SensorHealth(msg), now, io.telemetry);
            }
        }
        if due_every(self.hk_cycles, self.periods.housekeeping) {
            self.send_housekeeping(now, io);
        }
    }

    fn send_housekeeping<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        let uptime = now.saturating_sub(self.boot_us.unwrap_or(now)) / 1_000_000;
        let s = self.stats;
        let msg = telemetry::Housekeeping {
            time_us: now,
            uptime_s: u32::try_from(uptime).unwrap_or(u32::MAX),
            cycle_count: u32::try_from(s.cycles).unwrap_or(u32::MAX),
            cycle_time_us: s.last_us,
            max_cycle_time_us: s.max_us,
            overruns: s.overruns.saturating_add(s.slips),
            tc_accepted: self.links.tc_accepted,
            tc_rejected: self.links.tc_rejected.saturating_add(self.link_rejected),
            cpu_load: f32::from(s.load_permille) / 10.0,
            mode: self.mode.mode.code(),
            version: VERSION,
        };
        self.emit(TmMessage::Housekeeping(msg), now, io.telemetry);
    }

    fn health_message(&self, now: u64, i: usize) -> telemetry::SensorHealth {
        let slot = &self.sensors[i];
        let c = slot.driver.counters();
        let state = match slot.driver.state() {
            DriverState::Probing { .. } => telemetry::codes::SensorState::Off,
            DriverState::Configuring(_) => telemetry::codes::SensorState::Configuring,
            DriverState::Streaming | DriverState::Ready => telemetry::codes::SensorState::Running,
            DriverState::Silent => telemetry::codes::SensorState::Silent,
            DriverState::Failed { .. } => telemetry::codes::SensorState::Failed,
        };
        telemetry::SensorHealth {
            time_us: now,
            bias_x_raw: slot.bias_estimate_raw[0] as f32,
            bias_y_raw: slot.bias_estimate_raw[1] as f32,
            bias_sigma_raw: slot.bias_sigma_raw as f32,
            frames_ok: c.frames_ok,
            crc_errors: c.bad_crc,
            timeouts: c.timeouts.saturating_add(c.reports_lost),
            saturations: slot.saturations,
            restart_count: slot.restarts,
            sensor: i as u8,
            sensitivity: slot.level.number(),
            auto_sensitivity: u8::from(slot.auto_sensitivity),
            state: state.code(),
            visible_beacons: slot.last_visible,
        }
    }

    // ----- telecommands -----

    fn handle_telecommands<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        self.link_rejected = io.commands.rejected_count();
        let mut buf = [0u8; telemetry::MAX_PACKET_LEN];
        for _ in 0..MAX_TC_PER_TICK {
            let Some(n) = io.commands.poll(&mut buf) else {
                break;
            };
            let bytes = buf.get(..n).unwrap_or(&[]);
            let decoded = telemetry::decode_tc(bytes, self.cfg.telemetry.tc_apid);
            let (seq, code) = telemetry::tc::peek_tc(bytes);
            let verdict = match decoded {
                Err(e) => Err(NackReason::from(e)),
                Ok(tc) => self.apply_telecommand(now, seq, code, tc, io),
            };
            match verdict {
                Ok(true) => {
                    let ack = CommandAck::accepted(now, seq, code);
                    self.count_ack(&ack);
                    self.emit(TmMessage::CommandAck(ack), now, io.telemetry);
                }
                // Deferred: the ack follows when the command takes effect.
                Ok(false) => {}
                Err(reason) => {
                    let ack = CommandAck::rejected(now, seq, code, reason);
                    self.count_ack(&ack);
                    self.emit(TmMessage::CommandAck(ack), now, io.telemetry);
                }
            }
        }
    }

    /// Applies one valid telecommand. `Ok(true)`: ack now; `Ok(false)`: ack later;
    /// `Err`: nack, nothing changed.
    fn apply_telecommand<P: SensorPort>(
        &mut self,
        now: u64,
        seq: u16,
        code: u8,
        tc: Telecommand,
        io: &mut Io<'_, P>,
    ) -> Result<bool, NackReason> {
        match tc {
            Telecommand::Noop(_) => Ok(true),
            Telecommand::SetSensitivity(c) => {
                let mode = match c.level {
                    0 => SensitivityMode::Auto,
                    n => SensitivityMode::Fixed(
                        SensitivityLevel::from_number(n).ok_or(NackReason::BadArgument)?,
                    ),
                };
                let slot = self
                    .sensors
                    .get_mut(usize::from(c.sensor))
                    .ok_or(NackReason::BadArgument)?;
                if let SensitivityMode::Fixed(l) = mode {
                    slot.driver
                        .set_sensitivity(Sensitivity::Fixed(l))
                        .map_err(|_| NackReason::BadState)?;
                }
                slot.auto_sensitivity = mode == SensitivityMode::Auto;
                self.health.set_sensitivity_mode(SensorId(c.sensor), mode);
                Ok(true)
            }
            Telecommand::SetBeaconSchedule(c) => {
                let division = match c.division {
                    0 => BeaconDivision::Time,
                    1 => BeaconDivision::Frequency,
                    _ => return Err(NackReason::BadArgument),
                };
                let count = usize::from(c.count);
                let mut ids: Vec<FrequencyId, MAX_BEACONS> = Vec::new();
                for &f in c.frequency_id.get(..count).ok_or(NackReason::BadArgument)? {
                    let id = FrequencyId::new(f).ok_or(NackReason::BadArgument)?;
                    if self.cfg.beacon_index(id).is_none() {
                        return Err(NackReason::BadArgument);
                    }
                    ids.push(id).map_err(|_| NackReason::BadArgument)?;
                }
                northstar_driver::config::validate_beacons(&ids)
                    .map_err(|_| NackReason::BadArgument)?;
                // Validate every sensor's new configuration before changing any.
                let mut new_cfgs: Vec<northstar_driver::SensorConfig, MAX_SENSORS> = Vec::new();
                for slot in &self.sensors {
                    let mut cfg = slot.driver.config().clone();
                    cfg.beacons = ids.clone();
                    cfg.validate().map_err(|_| NackReason::BadArgument)?;
                    let _ = new_cfgs.push(cfg);
                }
                for (slot, cfg) in self.sensors.iter_mut().zip(new_cfgs) {
                    let _ = slot.driver.reconfigure(cfg);
                }
                self.division = division;
                Ok(true)
            }
            Telecommand::SetTelemetryRate(c) => {
                let period = c.period_cycles;
                let target = match c.apid {
                    a if a == telemetry::NavSolution::DEF.apid => &mut self.periods.nav,
                    a if a == telemetry::RawMeasurements::DEF.apid => &mut self.periods.raw,
                    a if a == telemetry::GlsdcStatus::DEF.apid => &mut self.periods.glsdc,
                    a if a == telemetry::SensorHealth::DEF.apid => &mut self.periods.health,
                    a if a == telemetry::Housekeeping::DEF.apid => &mut self.periods.housekeeping,
                    _ => return Err(NackReason::BadArgument),
                };
                *target = period;
                Ok(true)
            }
            Telecommand::ResetFilter(_) => {
                self.pending_mode = Some((ModeCommand::Reset, seq, code));
                Ok(false)
            }
            Telecommand::SetMode(c) => {
                let mode = mode_from_code(c.mode).ok_or(NackReason::BadArgument)?;
                self.pending_mode = Some((ModeCommand::SetMode(mode), seq, code));
                Ok(false)
            }
            Telecommand::CalUploadBegin(b) => {
                self.upload.begin(&b).map(|_| true).map_err(Into::into)
            }
            Telecommand::CalUploadChunk(c) => {
                self.upload.chunk(&c).map(|_| true).map_err(Into::into)
            }
            Telecommand::CalUploadAbort(_) => {
                self.upload.abort();
                Ok(true)
            }
            Telecommand::CalUploadCommit(_) => {
                let bytes = self.upload.commit().map_err(NackReason::from)?;
                let file = match northstar_model::table_file::decode(bytes) {
                    Ok(f) => f,
                    Err(_) => {
                        let ev = events::app_event(
                            now,
                            EventCode::CalibrationRejected,
                            events::NO_SENSOR,
                            0,
                            Severity::Warning,
                        );
                        self.emit(TmMessage::Event(ev), now, io.telemetry);
                        return Err(NackReason::TableRejected);
                    }
                };
                let mut applied = 0u32;
                for (i, slot) in self.sensors.iter_mut().enumerate() {
                    if slot.unit_id == file.unit_id {
                        slot.calibration = file.calibration;
                        // State built under the old table goes: the bias estimate starts
                        // again from the eq 5.9 prior (as after a restart), the filter below.
                        slot.events.restart_detected = true;
                        slot.bias_correction_raw = [0.0; 2];
                        applied += 1;
                        let ev = events::app_event(
                            now,
                            EventCode::CalibrationApplied,
                            i as u32,
                            file.unit_id,
                            Severity::Info,
                        );
                        let msg = TmMessage::Event(ev);
                        send_tm(&mut self.framer, &mut self.links, &msg, now, io.telemetry);
                    }
                }
                if applied == 0 {
                    return Err(NackReason::TableRejected);
                }
                self.links.tables_applied = self.links.tables_applied.saturating_add(applied);
                self.filter.reset();
                self.fixes_used = 0;
                self.last_pose = None;
                Ok(true)
            }
            Telecommand::RequestCalDump(_) => {
                if self.dump.is_some() {
                    return Err(NackReason::BadState);
                }
                self.dump = Some((0, 0));
                Ok(true)
            }
        }
    }

    /// Sends one chunk of the calibration dump in progress (sensor by sensor).
    fn dump_step<P: SensorPort>(&mut self, now: u64, io: &mut Io<'_, P>) {
        let Some((sensor, chunk)) = self.dump else {
            return;
        };
        let Some(slot) = self.sensors.get(usize::from(sensor)) else {
            self.dump = None;
            return;
        };
        let file =
            northstar_model::table_file::UnitTableFile::unfitted(slot.unit_id, slot.calibration);
        let mut bytes = [0u8; MAX_TABLE_LEN];
        let Ok(len) = northstar_model::table_file::encode(&file, &mut bytes) else {
            self.dump = None;
            return;
        };
        let table = &bytes[..len];
        let mut chunks = telemetry::calibration::dump_chunks(table, now);
        let count = len.div_ceil(telemetry::CAL_CHUNK_LEN) as u16;
        if let Some(msg) = chunks.nth(usize::from(chunk)) {
            self.emit(TmMessage::CalibrationDump(msg), now, io.telemetry);
        }
        self.dump = if chunk + 1 < count {
            Some((sensor, chunk + 1))
        } else if usize::from(sensor) + 1 < self.sensors.len() {
            Some((sensor + 1, 0))
        } else {
            None
        };
    }
}

/// The mode for a telemetry mode code (`health::Mode::code`).
pub fn mode_from_code(code: u8) -> Option<health::Mode> {
    use health::Mode;
    [
        Mode::Init,
        Mode::Acquire,
        Mode::Track,
        Mode::Coast,
        Mode::Lost,
        Mode::Fault,
    ]
    .into_iter()
    .find(|m| m.code() == code)
}

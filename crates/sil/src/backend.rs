//! The real backend of the SIL: the flight core (`fsw-core`), the emulated Northstar
//! (`northstar-emulator`) speaking the real serial protocol, and the ground decoder
//! (`telemetry`), wired into the run loop of [`crate::run`].
//!
//! - [`FswBackend::flight`] turns a scenario's [`FlightSetup`] into the app's
//!   [`fsw_core::AppConfig`] (rates, mounts, beacons, the noise the app assumes, the
//!   filter's mean motion) and boots the app with the Appendix B tables.
//! - [`EmuSensor`] moves bytes between the emulator's own baud-aware pipe and the run
//!   loop's [`SimSerialPort`], draws packet loss and corruption per report from its seed,
//!   and turns scenario faults into emulator faults.
//! - [`TmDecoder`] recovers every verified packet from the telemetry bytes and maps them to
//!   the report's [`Observation`]s.

use crate::observe::{
    Cov3, EventKind, EventSample, InnovationSample, NavSample, Observation, PoseSample, PoseStatus,
    SensorView,
};
use crate::run::{
    FlightSetup, FlightUnderTest, Framing, SensorFault, SensorSetup, SilBackend, SilError,
    SimSerialPort, TelemetryDecoder,
};
use crate::scenario::{Division, NoiseModelName};
use crate::truth::BeaconInView;
use fsw_core::hal::{MonotonicClock, NoChaserRate, NoWatchdog, TelemetrySink};
use fsw_core::{AppConfig, BeaconDivision, BeaconSetup, Io, NavTuning, TelemetryPlan};
use nav_types::{Mrp, Quaternion};
use northstar_driver::SensorConfig;
use northstar_emulator::pipe::PipeEnd;
use northstar_emulator::{Emulator, EmulatorConfig, Fault};
use northstar_model::noise::NoiseLevel;
use northstar_model::UnitCalibration;
use rand::{Rng, SeedableRng};

/// A uniform draw in [0, 1) with 53 bits.
fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}
use fsw_core::FlightReal;
use nav_types::Real;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::marker::PhantomData;

/// The real flight software, emulator and decoder; the app's navigation numerics in
/// precision `T` (the flight precision, [`fsw_core::FlightReal`], unless named: the
/// precision test also runs `FswBackend::<f64>`).
#[derive(Clone, Debug)]
pub struct FswBackend<T: Real = FlightReal> {
    /// The units the emulators simulate (Appendix B when empty; index = sensor).
    pub sensor_units: Vec<UnitCalibration>,
    /// The tables the app boots with (Appendix B when empty; index = sensor).
    pub app_tables: Vec<UnitCalibration>,
    /// Telecommand packets to deliver to the app, at their times (µs).
    pub telecommands: Vec<(u64, Vec<u8>)>,
    /// Changes to the app configuration a scenario implies (studies and tests, e.g. the
    /// near-field feedback off).
    pub tweak: Option<fn(&mut AppConfig)>,
    /// The app's navigation scalar.
    pub scalar: PhantomData<T>,
}

impl<T: Real> FswBackend<T> {
    /// The backend with the Appendix B units, no telecommands and no tweak, its app in
    /// precision `T`.
    pub fn in_precision() -> Self {
        Self {
            sensor_units: Vec::new(),
            app_tables: Vec::new(),
            telecommands: Vec::new(),
            tweak: None,
            scalar: PhantomData,
        }
    }
}

/// The flight precision's backend.
impl Default for FswBackend {
    fn default() -> Self {
        Self::in_precision()
    }
}

/// The noise factor on the eq 5.8 standard deviations for a scenario's noise model.
pub fn noise_sigma_scale(model: NoiseModelName) -> f64 {
    match model {
        NoiseModelName::TableXiv => NoiseLevel::TableXiv.sigma_scale(),
        NoiseModelName::CaseStudy0p3Deg => NoiseLevel::CaseStudy0p3Deg.sigma_scale(),
    }
}

/// The app configuration a scenario's flight setup implies.
pub fn app_config(setup: &FlightSetup, framing: Framing) -> Result<AppConfig, SilError> {
    let bad = |m: String| SilError::Setup(m);
    let r = &setup.rates;
    let base = r.base_rate_hz.round();
    if !(1.0..=1000.0).contains(&base) {
        return Err(bad(format!(
            "rates.base_rate_hz is {base} Hz, allowed 1 to 1000 Hz"
        )));
    }
    let divisor = |rate: f64| (base / rate).round().clamp(1.0, 65535.0) as u16;
    let rates = fsw_core::executive::RateGroupConfig {
        base_rate_hz: base as u16,
        nav_divisor: divisor(r.nav_rate_hz),
        housekeeping_divisor: divisor(r.housekeeping_rate_hz),
    };
    let mut sensors = heapless::Vec::new();
    let mut frequency_division = false;
    for s in &setup.sensors {
        let mut driver = SensorConfig::flight(&s.frequencies)
            .map_err(|e| bad(format!("sensor {}: {e}", s.id)))?;
        driver.baud = s.baud;
        driver.samples_per_measurement = u16::try_from(s.samples_n).unwrap_or(u16::MAX);
        driver.sensitivity = s.sensitivity;
        frequency_division |= s.division == Division::Frequency;
        let q = Mrp(nalgebra::Vector3::from(s.attitude_mrp)).to_quaternion();
        sensors
            .push(fsw_core::SensorSetup {
                unit_id: u32::from(s.id),
                position_m: s.position_m,
                attitude_chaser_to_sensor: [q.q0, q.qv.x, q.qv.y, q.qv.z],
                driver,
            })
            .map_err(|_| bad("more sensors than the app holds".into()))?;
    }
    let mut beacons = heapless::Vec::new();
    for (f, p) in &setup.beacons {
        beacons
            .push(BeaconSetup {
                frequency: *f,
                position_m: *p,
            })
            .map_err(|_| bad("more beacons than the app holds".into()))?;
    }
    let nav = NavTuning {
        noise_sigma_scale: noise_sigma_scale(setup.noise),
        frequency_division_sigma_factor: setup.frequency_division_inflation.max(1.0),
        led_axis_target: setup.led_axis_target,
        division: if frequency_division {
            BeaconDivision::Frequency
        } else {
            BeaconDivision::Time
        },
        ..NavTuning::default()
    };
    let mut filter =
        fsw_core::config::filter_tuning(rates.nav_period_us(), setup.mean_motion_rad_s);
    filter.lvlh_axes = setup.lvlh_axes;
    let mut nav = nav;
    if let Some(t) = setup.filter {
        filter.accel_psd_m2_s3 = t.accel_psd_m2_s3.unwrap_or(filter.accel_psd_m2_s3);
        filter.angular_accel_psd_rad2_s3 = t
            .angular_accel_psd_rad2_s3
            .unwrap_or(filter.angular_accel_psd_rad2_s3);
        nav.fusion = t.fusion;
        filter.init_window_fixes = t.init_window_fixes.unwrap_or(filter.init_window_fixes);
    }
    let health = fsw_core::config::health_tuning(sensors.len() as u8);
    let telemetry = TelemetryPlan {
        framing,
        ..TelemetryPlan::default()
    };
    let cfg = AppConfig {
        rates,
        sensors,
        beacons,
        nav,
        filter,
        health,
        bias: fsw_core::config::bias_tuning(),
        telemetry,
    };
    cfg.validate()
        .map_err(|e| bad(format!("the app configuration the scenario implies: {e}")))?;
    Ok(cfg)
}

/// The simulated clock: the run loop's time, frozen for the whole tick.
struct SimClock(u64);

impl MonotonicClock for SimClock {
    fn now_us(&self) -> u64 {
        self.0
    }
}

/// Appends every packet to the run's telemetry buffer.
struct AppendSink<'a>(&'a mut Vec<u8>);

impl TelemetrySink for AppendSink<'_> {
    fn send(&mut self, packet: &[u8]) -> bool {
        self.0.extend_from_slice(packet);
        true
    }
}

/// Telecommands queued at their delivery times.
struct TimedCommands {
    queue: VecDeque<(u64, Vec<u8>)>,
    now: u64,
}

impl fsw_core::hal::TelecommandSource for TimedCommands {
    fn poll(&mut self, buf: &mut [u8]) -> Option<usize> {
        match self.queue.front() {
            Some((t, bytes)) if *t <= self.now && bytes.len() <= buf.len() => {
                let n = bytes.len();
                buf[..n].copy_from_slice(bytes);
                self.queue.pop_front();
                Some(n)
            }
            _ => None,
        }
    }
}

impl embedded_io::ErrorType for SimSerialPort {
    type Error = core::convert::Infallible;
}

impl embedded_io::Read for SimSerialPort {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        Ok(SimSerialPort::read(self, buf))
    }
}

impl embedded_io::ReadReady for SimSerialPort {
    fn read_ready(&mut self) -> Result<bool, Self::Error> {
        Ok(self.pending_to_app() > 0 && self.has_budget())
    }
}

impl embedded_io::Write for SimSerialPort {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Self::Error> {
        Ok(SimSerialPort::write(self, buf))
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

impl fsw_core::SensorPort for SimSerialPort {
    fn set_baud(&mut self, baud: u32) {
        SimSerialPort::set_baud(self, baud);
    }
}

/// The flight core under test.
pub struct FswFlight<T: Real = FlightReal> {
    app: fsw_core::App<T>,
    commands: TimedCommands,
}

impl<T: Real> FswFlight<T> {
    /// The app inside.
    pub fn app(&self) -> &fsw_core::App<T> {
        &self.app
    }
}

impl<T: Real> FlightUnderTest for FswFlight<T> {
    fn step(&mut self, now_us: u64, ports: &mut [SimSerialPort], telemetry: &mut Vec<u8>) {
        self.commands.now = now_us;
        let mut sink = AppendSink(telemetry);
        let mut io = Io {
            ports,
            telemetry: &mut sink,
            commands: &mut self.commands,
            gyro: &mut NoChaserRate,
            watchdog: &mut NoWatchdog,
        };
        self.app.tick(&SimClock(now_us), &mut io);
    }
}

/// One emulated Northstar behind the run loop's serial link.
pub struct EmuSensor {
    emu: Emulator,
    host: PipeEnd,
    view: Vec<northstar_emulator::BeaconInView>,
    buf: Vec<u8>,
    loss: f64,
    corruption: f64,
    rng: ChaCha8Rng,
    reports_seen: u64,
}

impl crate::run::EmulatedSensor for EmuSensor {
    fn step(&mut self, now_us: u64, beacons: &[BeaconInView], port: &mut SimSerialPort) {
        use embedded_io::{Read, ReadReady, Write};
        if self.host.baud() != port.baud() {
            self.host.set_baud(port.baud());
        }
        // Commands from the app reach the sensor before it steps.
        loop {
            let n = port.sensor_read(&mut self.buf);
            if n == 0 {
                break;
            }
            let _ = self.host.write(&self.buf[..n]);
        }
        self.view.clear();
        self.view
            .extend(beacons.iter().map(|b| northstar_emulator::BeaconInView {
                frequency: b.frequency,
                position_n_m: b.position_n_m,
                led: b.led,
            }));
        self.emu.step(now_us, &self.view);
        // Loss and corruption are drawn once per report the sensor sent, and act on the
        // next one (the emulator's faults are counted in reports).
        let sent = self.emu.stats().reports_sent;
        while self.reports_seen < sent {
            self.reports_seen += 1;
            if self.loss > 0.0 && uniform(&mut self.rng) < self.loss {
                self.emu.inject(Fault::LoseReports { count: 1 }, now_us);
            }
            if self.corruption > 0.0 && uniform(&mut self.rng) < self.corruption {
                self.emu.inject(Fault::CorruptBytes { count: 1 }, now_us);
            }
        }
        while self.host.read_ready().unwrap_or(false) {
            let n = self.host.read(&mut self.buf).unwrap_or(0);
            if n == 0 {
                break;
            }
            port.sensor_write(&self.buf[..n]);
        }
    }

    fn needs_view(&self, now_us: u64) -> bool {
        self.emu.measurement_due(now_us)
    }

    fn inject(&mut self, now_us: u64, fault: SensorFault) {
        match fault {
            SensorFault::PowerCycle { off_us } => {
                self.emu.inject(Fault::PowerCycle { off_us }, now_us)
            }
            SensorFault::PacketLoss(p) => self.loss = p,
            SensorFault::PacketCorruption(p) => self.corruption = p,
            SensorFault::Silent { duration_us } => {
                self.emu.inject(Fault::Silent { duration_us }, now_us)
            }
            SensorFault::Stuck { duration_us } => {
                self.emu.inject(Fault::Stuck { duration_us }, now_us)
            }
        }
    }
}

/// Telemetry bytes to observations, through the ground-side stream scanner.
pub struct TmDecoder {
    framing: telemetry::Framing,
    /// A `LineOfSightFusion` event was seen: the NIS of a cycle is then the sum over its
    /// lines of sight, 2 degrees of freedom each.
    line_of_sight: bool,
}

fn cov3(upper: &[f32]) -> Option<Cov3> {
    let u = |i: usize| f64::from(upper.get(i).copied().unwrap_or(0.0));
    let c = [[u(0), u(1), u(2)], [u(1), u(3), u(4)], [u(2), u(4), u(5)]];
    (u(0) > 0.0 && u(3) > 0.0 && u(5) > 0.0).then_some(c)
}

fn diag3(d: &[f32]) -> Option<Cov3> {
    let g = |i: usize| f64::from(d.get(i).copied().unwrap_or(0.0));
    (g(0) > 0.0).then_some([[g(0), 0.0, 0.0], [0.0, g(1), 0.0], [0.0, 0.0, g(2)]])
}

fn f64x3(v: [f32; 3]) -> [f64; 3] {
    [f64::from(v[0]), f64::from(v[1]), f64::from(v[2])]
}

/// The beacons of one `RawMeasurements` packet the app can take for GLSDC: lit and below
/// the level's saturation (as `fsw_core`'s sensor manager selects them).
fn sensor_view(m: &telemetry::RawMeasurements) -> SensorView {
    let level = nav_types::SensitivityLevel::from_number(m.sensitivity);
    let saturation = level.map_or(0.0, northstar_model::noise::saturation_intensity_raw);
    let mut frequencies = 0u64;
    let slots = m.intensity_raw.iter().zip(m.frequency_id.iter());
    for (i, f) in slots.take(usize::from(m.count)) {
        if *i > 0 && f64::from(*i) < saturation && *f < 64 {
            frequencies |= 1 << f;
        }
    }
    SensorView {
        level: m.sensitivity,
        frequencies,
    }
}

/// The report's event kind for a telemetry event code (the vocabulary's `EventCode`).
pub fn event_kind(code: u16, arg: u32) -> EventKind {
    use interface::{EventCode as E, Mode};
    match E::decode(code) {
        E::ShiftDetected | E::DriverRestarted => EventKind::PowerCycleDetected,
        E::SensorSilent | E::DriverSilent => EventKind::SensorSilent,
        E::SensorRecovered | E::DriverRecovered => EventKind::SensorRecovered,
        E::SensorStuck | E::DriverStuckSuspected => EventKind::SensorStuck,
        E::Saturated => EventKind::Saturation,
        E::GlsdcFailed => EventKind::BeaconsLost,
        E::FaultCountersHigh | E::DriverReportsLost => EventKind::PacketsRejected,
        E::ModeChanged => {
            let to = u8::try_from(arg & 0xFF).unwrap_or(u8::MAX);
            let mode = match Mode::decode(to) {
                Mode::Unknown(raw) => format!("code {raw}"),
                known => known.name().to_string(),
            };
            EventKind::ModeChange { mode }
        }
        E::Overrun => EventKind::CycleSlip,
        _ => EventKind::Other { code },
    }
}

impl TmDecoder {
    /// Degrees of freedom of a cycle's NIS: 6 for a pose fix; in line-of-sight fusion 2 per
    /// line of sight, counted as the cycle's GLSDC measurements (`GlsdcStatus.measurements`
    /// of the same time; a line of sight the inverse could not form would be counted too,
    /// rare enough for the report's mean); 0 (not judged) without that count.
    fn nis_dof(&self, pose: Option<&Observation>, t_us: u64) -> u8 {
        if !self.line_of_sight {
            return 6;
        }
        match pose {
            Some(Observation::Pose(p)) if p.t_us == t_us => p.beacons_used.saturating_mul(2),
            _ => 0,
        }
    }

    fn push(
        &mut self,
        msg: &telemetry::TmMessage,
        out: &mut Vec<Observation>,
        last_nav: &mut Option<usize>,
        last_pose: &mut Option<usize>,
    ) {
        use telemetry::TmMessage as M;
        match msg {
            M::NavSolution(n) => {
                if n.quality == telemetry::codes::Quality::Invalid.code() {
                    return;
                }
                let q = n.attitude_q.map(f64::from);
                let mrp = Mrp::from_quaternion(&Quaternion::new(
                    q[0],
                    nalgebra::Vector3::new(q[1], q[2], q[3]),
                ));
                out.push(Observation::Nav(NavSample {
                    t_us: n.time_us,
                    position_m: f64x3(n.position_m),
                    velocity_m_s: f64x3(n.velocity_mps),
                    attitude_mrp: [mrp.0.x, mrp.0.y, mrp.0.z],
                    rate_rad_s: f64x3(n.rate_radps),
                    position_cov_m2: diag3(&n.cov_diag[0..3]),
                    velocity_cov_m2_s2: diag3(&n.cov_diag[3..6]),
                    attitude_cov_rad2: diag3(&n.cov_diag[6..9]),
                    rate_cov_rad2_s2: diag3(&n.cov_diag[9..12]),
                }));
                *last_nav = Some(out.len() - 1);
            }
            M::GlsdcStatus(g) => {
                out.push(Observation::Pose(PoseSample {
                    t_us: g.time_us,
                    status: if g.converged == 1 {
                        PoseStatus::Converged
                    } else {
                        PoseStatus::Failed
                    },
                    position_m: f64x3(g.position_m),
                    attitude_mrp: f64x3(g.mrp),
                    position_cov_m2: None,
                    attitude_cov_rad2: None,
                    beacons_used: g.measurements,
                    views: [None; crate::observe::MAX_VIEWS],
                }));
                *last_pose = Some(out.len() - 1);
            }
            M::NavCovariance(c) => {
                if let Some(Observation::Nav(n)) = last_nav.and_then(|i| out.get_mut(i)) {
                    if n.t_us == c.time_us {
                        n.position_cov_m2 = cov3(&c.filter_blocks[0..6]);
                        n.velocity_cov_m2_s2 = cov3(&c.filter_blocks[6..12]);
                        n.attitude_cov_rad2 = cov3(&c.filter_blocks[12..18]);
                        n.rate_cov_rad2_s2 = cov3(&c.filter_blocks[18..24]);
                    }
                }
                if c.glsdc_valid == 1 {
                    if let Some(Observation::Pose(p)) = last_pose.and_then(|i| out.get_mut(i)) {
                        if p.t_us == c.time_us {
                            p.position_cov_m2 = cov3(&c.glsdc_blocks[0..6]);
                            p.attitude_cov_rad2 = cov3(&c.glsdc_blocks[6..12]);
                        }
                    }
                }
                // Accepted and gated fixes both went through the innovation test.
                if interface::FixOutcome::decode(c.fix_outcome).was_gated() && c.nis.is_finite() {
                    out.push(Observation::Innovation(InnovationSample {
                        t_us: c.time_us,
                        nis: f64::from(c.nis),
                        dof: self.nis_dof(last_pose.and_then(|i| out.get(i)), c.time_us),
                    }));
                }
            }
            M::RawMeasurements(m) => {
                // The app emits each fresh sensor's report after the cycle's GLSDC status
                // and before its navigation solution: the reports that fix was solved from.
                if let Some(Observation::Pose(p)) = last_pose
                    .filter(|i| last_nav.is_none_or(|n| n < *i))
                    .and_then(|i| out.get_mut(i))
                {
                    if let Some(slot) = p.views.get_mut(usize::from(m.sensor)) {
                        *slot = Some(sensor_view(m));
                    }
                }
            }
            M::Event(e) => {
                if e.code == telemetry::codes::EventCode::LineOfSightFusion.code() {
                    self.line_of_sight = true;
                }
                let sensor = (e.arg[0] != fsw_core::events::NO_SENSOR).then_some(e.arg[0] as u8);
                out.push(Observation::Event(EventSample {
                    t_us: e.time_us,
                    sensor,
                    kind: event_kind(e.code, e.arg[1]),
                }));
            }
            _ => {}
        }
    }
}

impl TelemetryDecoder for TmDecoder {
    fn decode(&mut self, bytes: &[u8], out: &mut Vec<Observation>) {
        let (mut last_nav, mut last_pose) = (None, None);
        let mut i = 0;
        while i < bytes.len() {
            let rest = &bytes[i..];
            let scan = telemetry::scan(self.framing, rest, None, true);
            let Some(len) = scan.packet_len else {
                break;
            };
            let start = scan.skipped;
            let packet = &rest[start..start + len];
            let msg = match self.framing {
                telemetry::Framing::Ccsds => telemetry::parse_tm(packet).ok().map(|p| p.message),
                telemetry::Framing::Mavlink => {
                    telemetry::parse_frame(packet).ok().map(|f| f.message)
                }
            };
            if let Some(m) = msg {
                self.push(&m, out, &mut last_nav, &mut last_pose);
            }
            i += start + len;
        }
    }
}

impl<T: Real> SilBackend for FswBackend<T> {
    type Flight = FswFlight<T>;
    type Sensor = EmuSensor;
    type Decoder = TmDecoder;

    fn flight(&self, setup: &FlightSetup, framing: Framing) -> Result<FswFlight<T>, SilError> {
        let mut cfg = app_config(setup, framing)?;
        if let Some(t) = self.tweak {
            t(&mut cfg);
        }
        let app = fsw_core::App::<T>::boot(cfg, &self.app_tables)
            .map_err(|e| SilError::Setup(format!("the app did not boot: {e}")))?;
        Ok(FswFlight {
            app,
            commands: TimedCommands {
                queue: self.telecommands.iter().cloned().collect(),
                now: 0,
            },
        })
    }

    fn sensor(&self, setup: &SensorSetup, seed: u64) -> Result<EmuSensor, SilError> {
        let mut cfg = EmulatorConfig::appendix_b(seed);
        if let Some(u) = self.sensor_units.get(usize::from(setup.id)) {
            cfg.calibration = *u;
        }
        cfg.noise_scale = noise_sigma_scale(setup.noise);
        cfg.division = match setup.division {
            Division::Time => northstar_emulator::Division::TimeDivision,
            Division::Frequency => northstar_emulator::Division::FrequencyDivision {
                inflation: setup.frequency_division_inflation.max(1.0),
                correlation: 0.5,
            },
        };
        let emu = Emulator::new(cfg)
            .map_err(|e| SilError::Setup(format!("sensor {}'s emulator: {e}", setup.id)))?;
        let host = emu.host_port();
        Ok(EmuSensor {
            emu,
            host,
            view: Vec::with_capacity(8),
            buf: vec![0u8; 1024],
            loss: 0.0,
            corruption: 0.0,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_F00D),
            reports_seen: 0,
        })
    }

    fn decoder(&self, framing: Framing) -> TmDecoder {
        TmDecoder {
            framing: match framing {
                Framing::Ccsds => telemetry::Framing::Ccsds,
                Framing::Mavlink => telemetry::Framing::Mavlink,
            },
            line_of_sight: false,
        }
    }
}

//! The SIL run loop: simulated clock, truth, emulated sensors over in-memory serial links,
//! the flight software under test, telemetry bytes out.
//!
//! The loop is free of wall-clock time and of randomness other than the run's seeded
//! ChaCha stream, so one `(scenario, seed, framing)` gives byte-identical telemetry. The
//! hot loop allocates nothing once its buffers have grown (beacon lists and serial queues
//! are reused). [`run_scenario_with`] appends telemetry to one pre-reserved buffer and
//! decodes it after the last tick; [`crate::output::run_to_dir`] steps the same [`Sim`]
//! and streams each tick's telemetry, truth and decoded samples to files, so a long run's
//! memory stays bounded.
//!
//! The parts that belong to other crates are behind three small traits so the loop can be
//! tested with trivial implementations: [`FlightUnderTest`] (fsw-core),
//! [`EmulatedSensor`] (northstar-emulator) and [`TelemetryDecoder`] (telemetry's ground
//! decoder), bundled by a [`SilBackend`].

use crate::observe::Observation;
use crate::report::{build_report, RunReport};
use crate::scenario::{
    beacon_position_m, sensor_position_m, AppRates, Division, FaultConfig, NoiseModelName,
    Scenario, ScenarioError, SensitivitySetting,
};
use crate::truth::{BeaconInView, InitialOffsets, Truth, TruthState};
use nav_filter::{LvlhAxes, SignedAxis};
use nav_types::FrequencyId;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::collections::VecDeque;
use std::fmt;

pub use interface::Framing;

/// Errors of a run.
#[derive(Debug)]
pub enum SilError {
    /// The scenario is invalid.
    Scenario(ScenarioError),
    /// The flight software or an emulator could not be set up.
    Setup(String),
    /// Writing outputs failed.
    Io(std::io::Error),
    /// Writing one output file failed.
    Output {
        /// The file.
        path: std::path::PathBuf,
        /// What the system said.
        error: std::io::Error,
    },
}

impl fmt::Display for SilError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SilError::Scenario(e) => write!(f, "{e}"),
            SilError::Setup(e) => write!(f, "SIL setup: {e}"),
            SilError::Io(e) => write!(f, "SIL output: {e}"),
            SilError::Output { path, error } => {
                write!(f, "SIL output {}: {error}", path.display())
            }
        }
    }
}

impl std::error::Error for SilError {}

impl From<ScenarioError> for SilError {
    fn from(e: ScenarioError) -> Self {
        SilError::Scenario(e)
    }
}

impl From<std::io::Error> for SilError {
    fn from(e: std::io::Error) -> Self {
        SilError::Io(e)
    }
}

/// An in-memory, full-duplex serial link between one emulated sensor and the app, with
/// the app's reads limited to what the baud rate delivers per tick (10 bits per byte).
#[derive(Clone, Debug)]
pub struct SimSerialPort {
    to_app: VecDeque<u8>,
    to_sensor: VecDeque<u8>,
    bytes_per_tick: f64,
    budget: f64,
    step_us: u64,
    baud: u32,
}

impl SimSerialPort {
    /// A link at `baud` stepped every `step_us`.
    pub fn new(baud: u32, step_us: u64) -> Self {
        let bytes_per_tick = baud as f64 / 10.0 * step_us as f64 * 1e-6;
        Self {
            to_app: VecDeque::with_capacity(4096),
            to_sensor: VecDeque::with_capacity(1024),
            bytes_per_tick,
            budget: bytes_per_tick,
            step_us,
            baud,
        }
    }

    /// The app sets its UART baud (the driver probes at 1200, then configures 115200):
    /// the read budget follows, and the sensor side sees the new rate.
    pub fn set_baud(&mut self, baud: u32) {
        self.baud = baud;
        self.bytes_per_tick = baud as f64 / 10.0 * self.step_us as f64 * 1e-6;
    }

    /// The app side's current baud.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// App side: reads what has arrived (within this tick's baud budget).
    pub fn read(&mut self, buf: &mut [u8]) -> usize {
        let n = buf
            .len()
            .min(self.to_app.len())
            .min(self.budget.max(0.0) as usize);
        for (dst, src) in buf.iter_mut().zip(self.to_app.drain(..n)) {
            *dst = src;
        }
        self.budget -= n as f64;
        n
    }

    /// App side: whether this tick's baud budget allows another byte.
    pub fn has_budget(&self) -> bool {
        self.budget >= 1.0
    }

    /// App side: bytes waiting (including those beyond this tick's budget).
    pub fn pending_to_app(&self) -> usize {
        self.to_app.len()
    }

    /// App side: writes to the sensor (commands).
    pub fn write(&mut self, bytes: &[u8]) -> usize {
        self.to_sensor.extend(bytes.iter().copied());
        bytes.len()
    }

    /// Sensor side: sends bytes to the app.
    pub fn sensor_write(&mut self, bytes: &[u8]) {
        self.to_app.extend(bytes.iter().copied());
    }

    /// Sensor side: takes the app's commands.
    pub fn sensor_read(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.to_sensor.len());
        for (dst, src) in buf.iter_mut().zip(self.to_sensor.drain(..n)) {
            *dst = src;
        }
        n
    }

    /// Ends the app side's tick: the next tick's read budget starts afresh (the run loop
    /// calls it; harnesses that step ports themselves, like the fuzz targets, too).
    pub fn end_tick(&mut self) {
        // Unused budget does not accumulate beyond one tick (the UART FIFO is the queue).
        self.budget = self.bytes_per_tick;
    }
}

/// What the flight software needs to know about one sensor (its configuration table).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorSetup {
    /// Sensor id.
    pub id: u8,
    /// `X_d`, chaser frame, m.
    pub position_m: [f64; 3],
    /// `A_d` as MRP.
    pub attitude_mrp: [f64; 3],
    /// Sensitivity.
    pub sensitivity: SensitivitySetting,
    /// Frequencies demodulated.
    pub frequencies: Vec<FrequencyId>,
    /// Time or frequency division.
    pub division: Division,
    /// Baud.
    pub baud: u32,
    /// Samples per measurement.
    pub samples_n: u32,
    /// Noise model (emulator side).
    pub noise: NoiseModelName,
    /// Frequency-division noise inflation (emulator side).
    pub frequency_division_inflation: f64,
}

/// What the flight software is configured with (the app's configuration, not the truth).
#[derive(Clone, Debug, PartialEq)]
pub struct FlightSetup {
    /// Rates.
    pub rates: AppRates,
    /// Sensors.
    pub sensors: Vec<SensorSetup>,
    /// Beacons: frequency and `R_i` (target frame, m).
    pub beacons: Vec<(FrequencyId, [f64; 3])>,
    /// Clohessy-Wiltshire mean motion the filter propagates with (0: constant velocity).
    pub mean_motion_rad_s: f64,
    /// Which chaser axes the filter's Clohessy-Wiltshire model takes as radial and
    /// along-track: the trajectory's `hill_to_chaser_mrp` (identity for other trajectories).
    pub lvlh_axes: LvlhAxes,
    /// Noise model the app assumes (the same as the emulators').
    pub noise: NoiseModelName,
    /// Frequency-division noise inflation the app assumes.
    pub frequency_division_inflation: f64,
    /// The LEDs' common emission axis in the target frame, when they share one (the
    /// near-field model's radiation profile, eq 3.38).
    pub led_axis_target: Option<[f64; 3]>,
    /// The scenario's filter process noise, if it sets one.
    pub filter: Option<crate::scenario::FilterTuning>,
}

impl FlightSetup {
    /// The app configuration a scenario implies.
    pub fn from_scenario(s: &Scenario) -> Result<Self, ScenarioError> {
        let mut sensors = Vec::with_capacity(s.sensors.len());
        for (i, c) in s.sensors.iter().enumerate() {
            let sensitivity = s.sensitivity(i).ok_or_else(|| ScenarioError {
                path: format!("sensors[{i}].sensitivity"),
                reason: "not \"auto\" or a level 1-4 (Table XI)".into(),
            })?;
            let frequencies = c
                .frequency_ids
                .iter()
                .map(|f| {
                    FrequencyId::new(*f).ok_or_else(|| ScenarioError {
                        path: format!("sensors[{i}].frequency_ids"),
                        reason: format!("{f} is not 0-39"),
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            sensors.push(SensorSetup {
                id: c.id,
                position_m: sensor_position_m(c),
                attitude_mrp: c.attitude_mrp,
                sensitivity,
                frequencies,
                division: c.division,
                baud: c.baud,
                samples_n: c.samples_n,
                noise: s.noise.model,
                frequency_division_inflation: s.noise.frequency_division_inflation,
            });
        }
        let beacons = s
            .beacons
            .iter()
            .filter_map(|b| FrequencyId::new(b.frequency_id).map(|f| (f, beacon_position_m(b))))
            .collect();
        let (mean_motion_rad_s, lvlh_axes) = match s.trajectory {
            crate::scenario::TrajectoryConfig::ClohessyWiltshire {
                mean_motion_rad_s,
                hill_to_chaser_mrp,
                ..
            } => (
                mean_motion_rad_s,
                lvlh_axes_of(hill_to_chaser_mrp).ok_or_else(|| ScenarioError {
                    path: "trajectory.hill_to_chaser_mrp".into(),
                    reason: NOT_AXIS_ALIGNED.into(),
                })?,
            ),
            _ => (0.0, LvlhAxes::IDENTITY),
        };
        let led_axis_target = s
            .beacons
            .first()
            .map(|b| b.led_axis)
            .filter(|a| s.beacons.iter().all(|b| b.led_axis == *a));
        Ok(Self {
            rates: s.app,
            sensors,
            beacons,
            led_axis_target,
            filter: s.filter,
            mean_motion_rad_s,
            lvlh_axes,
            noise: s.noise.model,
            frequency_division_inflation: s.noise.frequency_division_inflation,
        })
    }
}

/// Why a `hill_to_chaser_mrp` is refused.
pub(crate) const NOT_AXIS_ALIGNED: &str = "must map the Hill axes onto chaser axes (a rotation by \
     multiples of 90 deg): the filter's Clohessy-Wiltshire frame is given as signed chaser \
     axes (nav-filter LvlhAxes)";

/// The filter's LVLH axes for a trajectory whose Hill axes reach chaser components through
/// `C(hill_to_chaser_mrp)` (the truth's convention: `r_chaser = C r_hill`), so the radial
/// axis is C's first column and along-track its second; `None` unless both are (within
/// 1e-6) signed chaser axes.
pub fn lvlh_axes_of(hill_to_chaser_mrp: [f64; 3]) -> Option<LvlhAxes> {
    let c = nav_types::Mrp(nalgebra::Vector3::from(hill_to_chaser_mrp)).to_dcm();
    let signed = |v: nalgebra::Vector3<f64>| {
        [
            SignedAxis::PlusX,
            SignedAxis::MinusX,
            SignedAxis::PlusY,
            SignedAxis::MinusY,
            SignedAxis::PlusZ,
            SignedAxis::MinusZ,
        ]
        .into_iter()
        .find(|a| (a.unit() - v).norm() < 1e-6)
    };
    Some(LvlhAxes {
        radial: signed(c.column(0).into_owned())?,
        along_track: signed(c.column(1).into_owned())?,
    })
}

/// A fault delivered to an emulated sensor at its start time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SensorFault {
    /// Power removed for `off_us`, then restored: the emulator restarts with a new
    /// whole-field shift (eq 5.9).
    PowerCycle {
        /// Time without power, µs.
        off_us: u64,
    },
    /// Report loss probability from now on.
    PacketLoss(f64),
    /// Report corruption probability from now on.
    PacketCorruption(f64),
    /// No output for `duration_us`.
    Silent {
        /// Duration, µs (`u64::MAX`: to the end of the run).
        duration_us: u64,
    },
    /// The same report repeated for `duration_us`.
    Stuck {
        /// Duration, µs (`u64::MAX`: to the end of the run).
        duration_us: u64,
    },
}

/// The flight software under test (the lead implements this for fsw-core).
pub trait FlightUnderTest {
    /// One base tick at `now_us`: drain and write the sensor ports (index order of
    /// [`FlightSetup::sensors`]) and append any framed telemetry packets to `telemetry`.
    fn step(&mut self, now_us: u64, ports: &mut [SimSerialPort], telemetry: &mut Vec<u8>);
}

/// An emulated sensor (northstar-emulator behind an adapter).
pub trait EmulatedSensor {
    /// One base tick: the beacons in view now (N frame), the link to write reports to and
    /// read commands from.
    fn step(&mut self, now_us: u64, beacons: &[BeaconInView], port: &mut SimSerialPort);
    /// Whether the next [`Self::step`] at `now_us` may use its beacons: when `false` the run
    /// loop skips the truth's view (the most expensive part of the simulation side, since
    /// an LED intensity servo runs the forward model per beacon) and passes an empty list.
    /// Must be `true` whenever the sensor could look at the beacons. Default: always.
    fn needs_view(&self, _now_us: u64) -> bool {
        true
    }
    /// A fault edge.
    fn inject(&mut self, now_us: u64, fault: SensorFault);
}

/// The ground side: framed telemetry bytes to observations.
pub trait TelemetryDecoder {
    /// Decodes a whole telemetry stream.
    fn decode(&mut self, bytes: &[u8], out: &mut Vec<Observation>);
}

/// Builds the three parts of a run.
pub trait SilBackend: Sync {
    /// The flight software.
    type Flight: FlightUnderTest;
    /// The emulated sensor.
    type Sensor: EmulatedSensor;
    /// The decoder.
    type Decoder: TelemetryDecoder;
    /// The flight software for a setup and framing.
    fn flight(&self, setup: &FlightSetup, framing: Framing) -> Result<Self::Flight, SilError>;
    /// One emulated sensor with its own seed.
    fn sensor(&self, setup: &SensorSetup, seed: u64) -> Result<Self::Sensor, SilError>;
    /// The telemetry decoder for a framing.
    fn decoder(&self, framing: Framing) -> Self::Decoder;
}

/// Everything a run produced.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Framing.
    pub framing: Framing,
    /// Raw telemetry bytes as the app emitted them.
    pub telemetry: Vec<u8>,
    /// Decoded telemetry.
    pub observations: Vec<Observation>,
    /// Truth at the navigation rate.
    pub truth: Vec<TruthState>,
    /// Report.
    pub report: RunReport,
}

/// The per-run randomness: one ChaCha8 stream from the seed gives each sensor's seed and
/// the dispersion draws (rand_distr's `StandardNormal`), in a fixed order.
pub fn run_randomness(s: &Scenario, seed: u64) -> (Vec<u64>, InitialOffsets) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sensor_seeds = s.sensors.iter().map(|_| rng.next_u64()).collect();
    let z: [f64; 12] = std::array::from_fn(|_| rng.sample(StandardNormal));
    (
        sensor_seeds,
        InitialOffsets::from_normals(&s.dispersion, &z),
    )
}

/// Fault edges for the emulators, sorted by time: `(t_us, sensor index, fault)`.
pub fn fault_schedule(s: &Scenario) -> Vec<(u64, usize, SensorFault)> {
    let to_us = |t: f64| (t * 1e6).round() as u64;
    let mut out = Vec::new();
    for f in &s.faults {
        for (i, c) in s.sensors.iter().enumerate() {
            if !f.applies_to(c.id) {
                continue;
            }
            let duration_us = |d: f64| if d.is_finite() { to_us(d) } else { u64::MAX };
            let span = f.end_s() - f.start_s();
            let (on, off) = match f {
                FaultConfig::PowerCycle { off_s, .. } => (
                    SensorFault::PowerCycle {
                        off_us: to_us(*off_s),
                    },
                    None,
                ),
                FaultConfig::PacketLoss { rate, .. } => (
                    SensorFault::PacketLoss(*rate),
                    Some(SensorFault::PacketLoss(0.0)),
                ),
                FaultConfig::PacketCorruption { rate, .. } => (
                    SensorFault::PacketCorruption(*rate),
                    Some(SensorFault::PacketCorruption(0.0)),
                ),
                FaultConfig::Silent { .. } => (
                    SensorFault::Silent {
                        duration_us: duration_us(span),
                    },
                    None,
                ),
                FaultConfig::Stuck { .. } => (
                    SensorFault::Stuck {
                        duration_us: duration_us(span),
                    },
                    None,
                ),
                // Light faults act on the truth, not the emulator.
                FaultConfig::BeaconDropout { .. } | FaultConfig::Saturation { .. } => continue,
            };
            out.push((to_us(f.start_s()), i, on));
            if let Some(off) = off {
                let end = f.end_s();
                if end.is_finite() {
                    out.push((to_us(end), i, off));
                }
            }
        }
    }
    // Stable: equal times keep file order.
    out.sort_by_key(|e| e.0);
    out
}

/// One run's simulation, tick by tick: the truth, the fault schedule, the emulated sensors
/// on their serial links and the flight software. Both the in-memory run
/// ([`run_scenario_with`]) and the streaming one ([`crate::output::run_to_dir`]) step it,
/// so the two emit the same telemetry bytes.
pub(crate) struct Sim<'t, B: SilBackend> {
    truth: &'t Truth,
    flight: B::Flight,
    sensors: Vec<B::Sensor>,
    ports: Vec<SimSerialPort>,
    schedule: Vec<(u64, usize, SensorFault)>,
    next_fault: usize,
    view: Vec<BeaconInView>,
    step_us: u64,
    steps: u64,
    nav_every: u64,
    k: u64,
}

impl<'t, B: SilBackend> Sim<'t, B> {
    /// Sets up a validated scenario's run; `truth` is built from the same seed
    /// ([`run_randomness`]).
    pub(crate) fn new(
        backend: &B,
        scenario: &Scenario,
        truth: &'t Truth,
        sensor_seeds: &[u64],
        framing: Framing,
    ) -> Result<Self, SilError> {
        let setup = FlightSetup::from_scenario(scenario)?;
        let flight = backend.flight(&setup, framing)?;
        let sensors = setup
            .sensors
            .iter()
            .zip(sensor_seeds)
            .map(|(s, seed)| backend.sensor(s, *seed))
            .collect::<Result<Vec<_>, _>>()?;
        let step_us = scenario.step_us();
        let ports = setup
            .sensors
            .iter()
            .map(|s| SimSerialPort::new(s.baud, step_us))
            .collect();
        Ok(Self {
            truth,
            flight,
            sensors,
            ports,
            schedule: fault_schedule(scenario),
            next_fault: 0,
            view: Vec::with_capacity(8),
            step_us,
            steps: scenario.step_count(),
            nav_every: (scenario.app.base_rate_hz / scenario.app.nav_rate_hz)
                .round()
                .max(1.0) as u64,
            k: 0,
        })
    }

    /// Base ticks per navigation tick.
    pub(crate) fn nav_every(&self) -> u64 {
        self.nav_every
    }

    /// Ticks in the run.
    pub(crate) fn steps(&self) -> u64 {
        self.steps
    }

    /// Runs the next base tick, appending the telemetry it emits; returns the truth at
    /// that tick when it is a navigation tick (`Some(None)` otherwise), `None` after the
    /// last tick.
    pub(crate) fn tick(&mut self, telemetry: &mut Vec<u8>) -> Option<Option<TruthState>> {
        if self.k >= self.steps {
            return None;
        }
        let k = self.k;
        self.k += 1;
        let now_us = k * self.step_us;
        let state = self.truth.state(now_us as f64 * 1e-6);
        while let Some(&(t, i, f)) = self.schedule.get(self.next_fault) {
            if t > now_us {
                break;
            }
            if let Some(s) = self.sensors.get_mut(i) {
                s.inject(now_us, f);
            }
            self.next_fault += 1;
        }
        for (i, (sensor, port)) in self
            .sensors
            .iter_mut()
            .zip(self.ports.iter_mut())
            .enumerate()
        {
            if sensor.needs_view(now_us) {
                self.truth.beacons_in_view(i, &state, &mut self.view);
            } else {
                self.view.clear();
            }
            sensor.step(now_us, &self.view, port);
        }
        self.flight.step(now_us, &mut self.ports, telemetry);
        for p in &mut self.ports {
            p.end_tick();
        }
        Some(k.is_multiple_of(self.nav_every).then_some(state))
    }
}

/// Runs one scenario with one seed, holding every output in memory (for a long run, use
/// [`crate::output::run_to_dir`], which streams them to files).
pub fn run_scenario_with<B: SilBackend>(
    backend: &B,
    scenario: &Scenario,
    seed: u64,
    framing: Framing,
) -> Result<RunOutput, SilError> {
    scenario.validate()?;
    let (sensor_seeds, offsets) = run_randomness(scenario, seed);
    let truth = Truth::new(scenario, &offsets)?;
    let mut sim = Sim::new(backend, scenario, &truth, &sensor_seeds, framing)?;
    let nav_ticks = sim.steps() as usize / sim.nav_every() as usize;
    let mut telemetry = Vec::with_capacity((nav_ticks + 16) * 512);
    let mut truth_samples = Vec::with_capacity(nav_ticks + 2);
    while let Some(nav) = sim.tick(&mut telemetry) {
        truth_samples.extend(nav);
    }

    let mut observations = Vec::new();
    backend
        .decoder(framing)
        .decode(&telemetry, &mut observations);
    let report = build_report(scenario, seed, &truth, &observations);
    Ok(RunOutput {
        scenario: scenario.name.clone(),
        seed,
        framing,
        telemetry,
        observations,
        truth: truth_samples,
        report,
    })
}

#[cfg(test)]
mod lvlh_tests {
    use super::*;

    #[test]
    fn the_filter_frame_is_the_trajectorys_hill_frame() {
        assert_eq!(lvlh_axes_of([0.0; 3]), Some(LvlhAxes::IDENTITY));
        // docking.toml: -90 deg about X puts V-bar (Hill +Y) on the boresight, chaser +Z.
        let tan = (-90.0_f64 / 4.0).to_radians().tan();
        let docking = lvlh_axes_of([tan, 0.0, 0.0]).expect("axis aligned");
        assert_eq!(docking.along_track, SignedAxis::PlusZ);
        assert_eq!(docking.radial, SignedAxis::PlusX);
        // And the filter's chaser-to-LVLH matrix undoes the truth's Hill-to-chaser one.
        let c = nav_types::Mrp(nalgebra::Vector3::new(tan, 0.0, 0.0)).to_dcm();
        let back = docking.chaser_to_lvlh().expect("perpendicular") * c;
        assert!((back - nalgebra::Matrix3::identity()).norm() < 1e-12);
        // A frame the signed axes cannot express is refused.
        assert_eq!(lvlh_axes_of([0.1, 0.0, 0.0]), None);
    }
}

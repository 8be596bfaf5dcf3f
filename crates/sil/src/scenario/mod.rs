//! Scenario files: plain serde data (TOML) with a validating constructor.
//!
//! A scenario says what the target looks like (beacons: position, LED, frequency), what
//! the chaser carries (sensors: position, attitude, sensitivity, frequencies, time or
//! frequency division), how the two move (trajectory, target attitude motion), how noisy
//! the sensors are (SPEC.md section 3: Table XIV literally or the case study's 0.3 deg),
//! what goes wrong (faults), how long, at which app rates, and with which seed.
//!
//! Units are in the field names. Lengths are metres (`_m`) except where the dissertation's
//! inches are the natural input (`position_in`, `start_in`, `recede_rate_in_per_s`: the case
//! study of section VI.B is stated in inches); either may be given, never both.
//!
//! [`Scenario::from_toml_str`] parses and validates; every error names the field
//! (`sensors[1].frequency_ids[2]`) and the reason. Unknown fields are rejected so a typo
//! never silently falls back to a default.

use nav_types::units::inches_to_metres;
use nav_types::{FrequencyId, SensitivityLevel};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// Baud rates the Northstar II accepts (section IV.C, Appendix C: 1200-115200).
pub const ALLOWED_BAUD: [u32; 8] = [1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200];
/// Samples per beacon measurement, N (section IV.C: 500-10000).
pub const SAMPLES_N_RANGE: (u32, u32) = (500, 10_000);
/// Beacons one sensor can track at once (section IV.B, Table XII: 2-5).
pub const BEACONS_PER_SENSOR: (usize, usize) = (2, 5);
/// Most sensors a scenario may put on the chaser: what the app's configuration table
/// holds (`fsw_core::MAX_SENSORS`, the GLSDC's sensor limit).
pub const MAX_SENSORS: usize = fsw_core::MAX_SENSORS;
/// Beacons a scenario may put on the target: at least the three a GLSDC pose needs
/// (eqs 6.4-6.9 solve six unknowns from two angles per beacon), at most what the app's
/// beacon table holds (`fsw_core::MAX_BEACONS`).
pub const BEACON_COUNT: (usize, usize) = (3, fsw_core::MAX_BEACONS);
/// Distinct beacons the sensors together must see at the start of the run for the first
/// GLSDC pose (glsdc `solve`: three beacons at least).
pub const MIN_BEACONS_IN_VIEW: usize = 3;
/// Least on-axis raw intensity a beacon must give at the start to count as seen: the
/// sensor reports whole counts, and the app drops a beacon whose intensity reads 0
/// (fsw-core `app.rs`).
pub const MIN_INTENSITY_RAW: f64 = 1.0;
/// Base tick rates the app's executive accepts, Hz (fsw-core `RateGroupConfig`: 1-1000
/// Hz, a whole number of microseconds per tick).
pub const BASE_RATE_HZ: (f64, f64) = (1.0, 1000.0);
/// Fastest base tick the SIL runs, Hz: its serial link model ([`crate::run::SimSerialPort`])
/// delivers whole bytes per tick with no carry-over, and at the sensor's 1200-baud
/// power-on rate (`northstar_driver::config::POWER_ON_BAUD`, 10 bits a byte) a faster
/// tick gets less than one byte, so the driver's probe would never hear an answer.
pub const SIL_MAX_BASE_RATE_HZ: f64 = northstar_driver::config::POWER_ON_BAUD as f64 / 10.0;
/// The driver's acknowledgement timeout, µs (`northstar_driver::config::LinkTiming`'s
/// default; tests/validation_holes.rs checks the two agree).
pub const DRIVER_ACK_TIMEOUT_US: f64 = 300_000.0;
/// Slowest base tick the SIL runs, Hz: a command written on one tick reaches the emulated
/// sensor on the next and its ack is read a tick later, so two ticks must fit in the
/// driver's ack timeout, or every configuration step times out (measured: no fix in
/// 60 s at 5 Hz, first fix at 3.3 s at 8 Hz).
pub const SIL_MIN_BASE_RATE_HZ: f64 = 2.0e6 / DRIVER_ACK_TIMEOUT_US;
/// Slowest navigation rate, Hz: the filter propagates at most one second per step
/// (nav-filter `FilterConfig::validate`).
pub const MIN_NAV_RATE_HZ: f64 = 1.0;
/// Largest rate-group divisor the app holds (a `u16`).
pub const MAX_DIVISOR: f64 = 65_535.0;
/// Shortest run, s: the app configures each sensor over the protocol (probe at 1200
/// baud, configure, start) before the first report; the shipped scenarios' first
/// navigation sample comes at 1.6 s, and a run shorter than this judges next to nothing.
pub const MIN_DURATION_S: f64 = 10.0;
/// Most navigation samples one run may produce: the report is built from every decoded
/// sample, held in memory, so this bounds a run's resident memory (docs/sil.md,
/// "Validation": measured bytes per sample).
pub const MAX_NAV_SAMPLES: f64 = 5.0e5;
/// Longest scenario name (it names the output directory).
pub const MAX_NAME_LEN: usize = 64;

/// A validation or parse error: where and why.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioError {
    /// Field path, e.g. `sensors[0].sensitivity`, or `<file>` for a syntax error.
    pub path: String,
    /// Human-readable reason.
    pub reason: String,
}

impl ScenarioError {
    fn new(path: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            path: path.into(),
            reason: reason.into(),
        }
    }
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "scenario field `{}`: {}", self.path, self.reason)
    }
}

impl std::error::Error for ScenarioError {}

/// A whole scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used for the output directory.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Simulated time, seconds.
    pub duration_s: f64,
    /// Base seed of the run (a campaign uses `seed + run index`). Required: a run that
    /// silently used seed 0 could not be told apart from one that asked for it.
    pub seed: u64,
    /// Application rates.
    pub app: AppRates,
    /// Sensor noise model.
    pub noise: NoiseConfig,
    /// Beacons on the target.
    pub beacons: Vec<BeaconConfig>,
    /// Sensors on the chaser.
    pub sensors: Vec<SensorConfig>,
    /// Relative translational motion of the target.
    pub trajectory: TrajectoryConfig,
    /// Target attitude motion relative to the chaser frame.
    #[serde(default)]
    pub target_attitude: AttitudeMotionConfig,
    /// Faults injected during the run.
    #[serde(default)]
    pub faults: Vec<FaultConfig>,
    /// Monte Carlo dispersion of the initial conditions (zero: every run starts alike).
    #[serde(default)]
    pub dispersion: Dispersion,
    /// Report settings.
    #[serde(default)]
    pub report: ReportConfig,
    /// The flight filter's process noise for this scenario's target dynamics (the app's
    /// `fsw_core::config::filter_tuning` when absent).
    #[serde(default)]
    pub filter: Option<FilterTuning>,
}

/// Rates of the application under test (issue 7: base tick, navigation, housekeeping).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AppRates {
    /// Base tick, Hz (also the SIL's simulation step).
    pub base_rate_hz: f64,
    /// Navigation group, Hz; must divide the base rate.
    pub nav_rate_hz: f64,
    /// Housekeeping group, Hz; must divide the base rate.
    pub housekeeping_rate_hz: f64,
}

/// Which X/Y noise level (SPEC.md section 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseModelName {
    /// Table XIV / eq 5.8 literally (about 0.03 deg at intensity 5000).
    TableXiv,
    /// Scaled so intensity 5000 gives 0.3 deg, as section VI.B states.
    #[serde(rename = "case-study-0.3deg")]
    CaseStudy0p3Deg,
}

/// The noise block.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// Noise level.
    pub model: NoiseModelName,
    /// Standard-deviation inflation for frequency-division operation (section V.C gives
    /// no model; SPEC.md section 3: model it as an inflation). 1 = none.
    #[serde(default = "default_fd_inflation")]
    pub frequency_division_inflation: f64,
}

fn default_fd_inflation() -> f64 {
    2.0
}

/// One beacon on the target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeaconConfig {
    /// Modulation frequency id 0-39 (Appendix C, Table XXV).
    pub frequency_id: u8,
    /// Position in the target frame, inches (section VI.B uses inches).
    #[serde(default)]
    pub position_in: Option<[f64; 3]>,
    /// Position in the target frame, metres.
    #[serde(default)]
    pub position_m: Option<[f64; 3]>,
    /// LED emission axis in the target frame (normalized on use).
    #[serde(default = "default_led_axis")]
    pub led_axis: [f64; 3],
    /// Fixed LED power, model units (northstar-model `LedEmitter::power`: on axis and on
    /// boresight `I_model = P0 / r_in^2`).
    #[serde(default)]
    pub led_power: Option<f64>,
    /// Instead of a fixed power, the target servoes the LED so the on-axis raw intensity
    /// stays at this value (section VI.B: "a constant intensity reading for each beacon of
    /// 5000 ... would require a feedback loop between the chaser and target").
    #[serde(default)]
    pub led_hold_intensity_raw: Option<f64>,
}

fn default_led_axis() -> [f64; 3] {
    // The target faces the chaser along its -Z (the chaser sees it along +Z).
    [0.0, 0.0, -1.0]
}

/// Sensitivity as written in the file: `"auto"` or 1-4.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SensitivityInput {
    /// A level number.
    Level(i64),
    /// A word (only `"auto"` is valid).
    Word(String),
}

/// Validated sensitivity setting (Table XI): nav-types' one definition.
pub use nav_types::Sensitivity as SensitivitySetting;

/// Time or frequency division (section V.C): the interface vocabulary's one definition.
pub use interface::BeaconDivision as Division;

/// One sensor on the chaser.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Sensor id (index used by the app and in telemetry).
    pub id: u8,
    /// Position X_d in the chaser frame, inches.
    #[serde(default)]
    pub position_in: Option<[f64; 3]>,
    /// Position X_d in the chaser frame, metres.
    #[serde(default)]
    pub position_m: Option<[f64; 3]>,
    /// A_d as an MRP (chaser to sensor N frame, eq 6.1); identity by default.
    #[serde(default)]
    pub attitude_mrp: [f64; 3],
    /// `"auto"` or 1-4.
    pub sensitivity: SensitivityInput,
    /// Beacon frequencies this sensor demodulates (2-5, Table XII).
    pub frequency_ids: Vec<u8>,
    /// Time or frequency division.
    #[serde(default = "default_division")]
    pub division: Division,
    /// Half angle of the usable field of view, degrees: beacons further off boresight are
    /// not seen (the pyramid's cells stop sharing light near 60 deg, Figs 8-11).
    #[serde(default = "default_fov")]
    pub fov_half_angle_deg: f64,
    /// Serial baud rate.
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Samples per measurement N (section IV.C).
    #[serde(default = "default_samples")]
    pub samples_n: u32,
}

fn default_division() -> Division {
    Division::Time
}
fn default_fov() -> f64 {
    60.0
}
fn default_baud() -> u32 {
    115_200
}
fn default_samples() -> u32 {
    4500
}

/// Relative translational motion: the target's origin `X_r` in the chaser frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TrajectoryConfig {
    /// Section VI.B: hold at the start, then recede along the line of sight at a rate.
    CaseStudy {
        /// Start, inches.
        #[serde(default)]
        start_in: Option<[f64; 3]>,
        /// Start, metres.
        #[serde(default)]
        start_m: Option<[f64; 3]>,
        /// Hold time, s.
        hold_s: f64,
        /// Recession rate, inches per second (0.5 in section VI.B).
        recede_rate_in_per_s: f64,
        /// Recession time, s; the target then holds again to the end.
        recede_s: f64,
    },
    /// Clohessy-Wiltshire relative motion in the chaser's Hill frame (x radial, y along
    /// track, z orbit normal), the chaser attitude fixed in that frame.
    ClohessyWiltshire {
        /// Orbital mean motion n, rad/s.
        mean_motion_rad_s: f64,
        /// Initial relative position, Hill frame, m.
        initial_position_m: [f64; 3],
        /// Initial relative velocity, Hill frame, m/s (or give `arrive_*`).
        #[serde(default)]
        initial_velocity_m_s: Option<[f64; 3]>,
        /// Position to reach at `arrive_s`, Hill frame, m: the initial velocity is solved
        /// from the CW state transition (a targeted free-drift approach).
        #[serde(default)]
        arrive_position_m: Option<[f64; 3]>,
        /// Arrival time, s.
        #[serde(default)]
        arrive_s: Option<f64>,
        /// Hill to chaser rotation as an MRP (identity by default).
        #[serde(default)]
        hill_to_chaser_mrp: [f64; 3],
    },
    /// Smooth (Catmull-Rom) interpolation through timed points, holding at the ends.
    Waypoints {
        /// The points.
        points: Vec<Waypoint>,
    },
}

/// One timed point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Time, s.
    pub t_s: f64,
    /// Position, metres.
    #[serde(default)]
    pub position_m: Option<[f64; 3]>,
    /// Position, inches.
    #[serde(default)]
    pub position_in: Option<[f64; 3]>,
}

/// Target attitude `C(σ)` (chaser to target, eq 6.2) over time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum AttitudeMotionConfig {
    /// Constant attitude.
    Fixed {
        /// MRP.
        #[serde(default)]
        mrp: [f64; 3],
    },
    /// Constant angular velocity of the target relative to the chaser, target frame.
    ConstantRate {
        /// Initial MRP.
        #[serde(default)]
        initial_mrp: [f64; 3],
        /// Rate, deg/s, target frame.
        rate_deg_s: [f64; 3],
    },
    /// Torque-free rigid body (Euler's equations), the chaser frame taken as inertial.
    Tumbling {
        /// Initial MRP.
        #[serde(default)]
        initial_mrp: [f64; 3],
        /// Initial body rate, deg/s.
        initial_rate_deg_s: [f64; 3],
        /// Principal moments of inertia, kg m^2.
        inertia_kg_m2: [f64; 3],
    },
}

impl Default for AttitudeMotionConfig {
    fn default() -> Self {
        Self::Fixed { mrp: [0.0; 3] }
    }
}

/// A fault. Times are simulation seconds; `duration_s` absent means "to the end".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum FaultConfig {
    /// Sensor power cycle: off for `off_s`, then back with a new field-of-view shift drawn
    /// from eq 5.9 (section V.A.2).
    PowerCycle {
        /// Sensor id.
        sensor: u8,
        /// When power is removed, s.
        at_s: f64,
        /// How long it stays off, s.
        #[serde(default = "default_off_s")]
        off_s: f64,
    },
    /// Beacons not seen (blocked, LED failed).
    BeaconDropout {
        /// Beacon frequency id (absent: all beacons).
        #[serde(default)]
        frequency_id: Option<u8>,
        /// Sensor id (absent: every sensor).
        #[serde(default)]
        sensor: Option<u8>,
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        #[serde(default)]
        duration_s: Option<f64>,
    },
    /// Whole serial packets lost at a rate.
    PacketLoss {
        /// Sensor id (absent: every sensor).
        #[serde(default)]
        sensor: Option<u8>,
        /// Probability per packet, 0-1.
        rate: f64,
        /// Start, s.
        #[serde(default)]
        start_s: f64,
        /// Duration, s.
        #[serde(default)]
        duration_s: Option<f64>,
    },
    /// Serial packets with corrupted bytes at a rate.
    PacketCorruption {
        /// Sensor id (absent: every sensor).
        #[serde(default)]
        sensor: Option<u8>,
        /// Probability per packet, 0-1.
        rate: f64,
        /// Start, s.
        #[serde(default)]
        start_s: f64,
        /// Duration, s.
        #[serde(default)]
        duration_s: Option<f64>,
    },
    /// The sensor sends nothing.
    Silent {
        /// Sensor id.
        sensor: u8,
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        #[serde(default)]
        duration_s: Option<f64>,
    },
    /// The sensor repeats its last report.
    Stuck {
        /// Sensor id.
        sensor: u8,
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        #[serde(default)]
        duration_s: Option<f64>,
    },
    /// LED power multiplied (drives the sensor into saturation, section V.A.3).
    Saturation {
        /// Sensor id (absent: every sensor).
        #[serde(default)]
        sensor: Option<u8>,
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        #[serde(default)]
        duration_s: Option<f64>,
        /// Power multiplier (> 1 to saturate).
        power_scale: f64,
    },
}

fn default_off_s() -> f64 {
    1.0
}

impl FaultConfig {
    /// Start time, s.
    pub fn start_s(&self) -> f64 {
        match self {
            FaultConfig::PowerCycle { at_s, .. } => *at_s,
            FaultConfig::BeaconDropout { start_s, .. }
            | FaultConfig::PacketLoss { start_s, .. }
            | FaultConfig::PacketCorruption { start_s, .. }
            | FaultConfig::Silent { start_s, .. }
            | FaultConfig::Stuck { start_s, .. }
            | FaultConfig::Saturation { start_s, .. } => *start_s,
        }
    }

    /// End time, s (`f64::INFINITY` for "to the end").
    pub fn end_s(&self) -> f64 {
        match self {
            FaultConfig::PowerCycle { at_s, off_s, .. } => at_s + off_s,
            FaultConfig::BeaconDropout {
                start_s,
                duration_s,
                ..
            }
            | FaultConfig::PacketLoss {
                start_s,
                duration_s,
                ..
            }
            | FaultConfig::PacketCorruption {
                start_s,
                duration_s,
                ..
            }
            | FaultConfig::Silent {
                start_s,
                duration_s,
                ..
            }
            | FaultConfig::Stuck {
                start_s,
                duration_s,
                ..
            }
            | FaultConfig::Saturation {
                start_s,
                duration_s,
                ..
            } => duration_s.map_or(f64::INFINITY, |d| start_s + d),
        }
    }

    /// Whether the fault applies to a sensor.
    pub fn applies_to(&self, sensor_id: u8) -> bool {
        match self {
            FaultConfig::PowerCycle { sensor, .. }
            | FaultConfig::Silent { sensor, .. }
            | FaultConfig::Stuck { sensor, .. } => *sensor == sensor_id,
            FaultConfig::BeaconDropout { sensor, .. }
            | FaultConfig::PacketLoss { sensor, .. }
            | FaultConfig::PacketCorruption { sensor, .. }
            | FaultConfig::Saturation { sensor, .. } => sensor.is_none_or(|s| s == sensor_id),
        }
    }

    /// Short kind name (kebab case, as in the file).
    pub fn kind(&self) -> &'static str {
        match self {
            FaultConfig::PowerCycle { .. } => "power-cycle",
            FaultConfig::BeaconDropout { .. } => "beacon-dropout",
            FaultConfig::PacketLoss { .. } => "packet-loss",
            FaultConfig::PacketCorruption { .. } => "packet-corruption",
            FaultConfig::Silent { .. } => "silent",
            FaultConfig::Stuck { .. } => "stuck",
            FaultConfig::Saturation { .. } => "saturation",
        }
    }

    fn sensor_field(&self) -> Option<u8> {
        match self {
            FaultConfig::PowerCycle { sensor, .. }
            | FaultConfig::Silent { sensor, .. }
            | FaultConfig::Stuck { sensor, .. } => Some(*sensor),
            FaultConfig::BeaconDropout { sensor, .. }
            | FaultConfig::PacketLoss { sensor, .. }
            | FaultConfig::PacketCorruption { sensor, .. }
            | FaultConfig::Saturation { sensor, .. } => *sensor,
        }
    }
}

/// The flight filter's settings a scenario may choose: its process noise (how much the
/// target may manoeuvre) and the measurement it fuses. A key left out keeps the app's
/// default (`fsw_core::config::filter_tuning`, GLSDC pose fusion).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterTuning {
    /// White relative acceleration noise density, m^2/s^3.
    #[serde(default)]
    pub accel_psd_m2_s3: Option<f64>,
    /// White angular acceleration noise density, rad^2/s^3.
    #[serde(default)]
    pub angular_accel_psd_rad2_s3: Option<f64>,
    /// `"pose"` (GLSDC's pose, the default) or `"line-of-sight"` (the calibrated lines of
    /// sight; fsw-core `nav.fusion`, docs/fsw-core.md "Fusion mode").
    #[serde(default)]
    pub fusion: fsw_core::Fusion,
    /// Fixes the filter's initialisation window takes (nav-filter
    /// `FilterConfig::init_window_fixes`; the app's `fsw_core::config::INIT_WINDOW_FIXES`
    /// when absent; 1 starts from the first fix).
    #[serde(default)]
    pub init_window_fixes: Option<u8>,
}

/// Gaussian dispersion of the initial conditions between Monte Carlo runs (1 sigma).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dispersion {
    /// Initial position, m, per axis.
    #[serde(default)]
    pub initial_position_sigma_m: f64,
    /// Initial velocity, m/s, per axis.
    #[serde(default)]
    pub initial_velocity_sigma_m_s: f64,
    /// Initial attitude, deg, per axis (small rotation).
    #[serde(default)]
    pub attitude_sigma_deg: f64,
    /// Initial rate, deg/s, per axis.
    #[serde(default)]
    pub rate_sigma_deg_s: f64,
}

/// Report settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportConfig {
    /// Range band edges, m, strictly increasing (statistics per band).
    #[serde(default = "default_bands")]
    pub range_bands_m: Vec<f64>,
    /// The requirement of section II.D is judged only at ranges up to this, m (docking:
    /// the last metre). Absent: the whole run.
    #[serde(default)]
    pub requirement_max_range_m: Option<f64>,
    /// Samples before this time are left out of statistics (filter convergence), s.
    #[serde(default)]
    pub settle_s: f64,
    /// Window of the "initial transient" plots (Figs 72-73), s.
    #[serde(default = "default_transient")]
    pub initial_transient_s: f64,
    /// Requirement: position error, m (section II.D: 1 cm).
    #[serde(default = "default_req_pos")]
    pub position_requirement_m: f64,
    /// Requirement: velocity error, m/s (1 cm/s).
    #[serde(default = "default_req_vel")]
    pub velocity_requirement_m_s: f64,
    /// Requirement: attitude error, deg (1 deg).
    #[serde(default = "default_req_att")]
    pub attitude_requirement_deg: f64,
}

fn default_bands() -> Vec<f64> {
    vec![0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0]
}
fn default_transient() -> f64 {
    60.0
}
fn default_req_pos() -> f64 {
    0.01
}
fn default_req_vel() -> f64 {
    0.01
}
fn default_req_att() -> f64 {
    1.0
}

impl Default for ReportConfig {
    fn default() -> Self {
        Self {
            range_bands_m: default_bands(),
            requirement_max_range_m: None,
            settle_s: 0.0,
            initial_transient_s: default_transient(),
            position_requirement_m: default_req_pos(),
            velocity_requirement_m_s: default_req_vel(),
            attitude_requirement_deg: default_req_att(),
        }
    }
}

mod validate;

impl Scenario {
    /// Parses TOML text and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text)
            .map_err(|e| ScenarioError::new("<toml>", e.to_string().trim_end().to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError::new(path.display().to_string(), e.to_string()))?;
        Self::from_toml_str(&text).map_err(|mut e| {
            if e.path == "<toml>" {
                e.path = path.display().to_string();
            }
            e
        })
    }

    /// The validated sensitivity of a sensor (validation guarantees it parses).
    pub fn sensitivity(&self, sensor_index: usize) -> Option<SensitivitySetting> {
        self.sensors
            .get(sensor_index)
            .and_then(|s| sensitivity_setting(&s.sensitivity).ok())
    }

    /// The base tick in microseconds.
    pub fn step_us(&self) -> u64 {
        (1.0e6 / self.app.base_rate_hz).round() as u64
    }

    /// Number of base ticks in the run (the last tick at or before `duration_s`).
    pub fn step_count(&self) -> u64 {
        (self.duration_s * 1.0e6 / self.step_us() as f64 + 1e-9).floor() as u64 + 1
    }

    /// The sensor baseline, m: the largest distance between two sensors (the unit of the
    /// case study's "15 sensor baselines"); 0 for one sensor.
    pub fn sensor_baseline_m(&self) -> f64 {
        let mut best = 0.0f64;
        for a in &self.sensors {
            for b in &self.sensors {
                let (pa, pb) = (sensor_position_m(a), sensor_position_m(b));
                let d =
                    ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + (pa[2] - pb[2]).powi(2))
                        .sqrt();
                best = best.max(d);
            }
        }
        best
    }
}

/// A sensor's X_d in metres (validated scenarios have exactly one of the two fields).
pub fn sensor_position_m(s: &SensorConfig) -> [f64; 3] {
    either_m(s.position_in, s.position_m)
}

/// A beacon's R_i in metres.
pub fn beacon_position_m(b: &BeaconConfig) -> [f64; 3] {
    either_m(b.position_in, b.position_m)
}

/// A waypoint in metres.
pub fn waypoint_position_m(w: &Waypoint) -> [f64; 3] {
    either_m(w.position_in, w.position_m)
}

/// Inches or metres to metres (metres win if, unvalidated, both are given).
pub fn either_m(inches: Option<[f64; 3]>, metres: Option<[f64; 3]>) -> [f64; 3] {
    match (metres, inches) {
        (Some(m), _) => m,
        (None, Some(i)) => i.map(inches_to_metres),
        (None, None) => [0.0; 3],
    }
}

/// Parses the sensitivity input.
pub fn sensitivity_setting(s: &SensitivityInput) -> Result<SensitivitySetting, String> {
    match s {
        SensitivityInput::Word(w) if w.eq_ignore_ascii_case("auto") => Ok(SensitivitySetting::Auto),
        SensitivityInput::Word(w) => Err(format!("\"{w}\" is not \"auto\" or a level 1-4")),
        SensitivityInput::Level(n) => u8::try_from(*n)
            .ok()
            .and_then(SensitivityLevel::from_number)
            .map(SensitivitySetting::Fixed)
            .ok_or_else(|| format!("level {n} is not 1-4 (Table XI)")),
    }
}

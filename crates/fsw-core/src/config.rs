//! Application configuration: plain serde data, validated once at start-up.
//!
//! Everything the app needs to know about its bus: the rate groups, each sensor's mount
//! and serial configuration, the target's beacons, the navigation tuning, the filter and
//! health configurations, and the telemetry plan. [`AppConfig::validate`] checks it all
//! and names the part that is wrong.

use crate::acquisition::MAX_SOLVES_PER_CYCLE;
use crate::executive::{RateConfigError, RateGroupConfig};
use crate::{MAX_BEACONS, MAX_SENSORS};
use heapless::Vec;
use nav_types::{FrequencyId, Quaternion};
use northstar_driver::SensorConfig;
use serde::{Deserialize, Serialize};

/// One Northstar sensor on the chaser.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorSetup {
    /// Unit id of the sensor (the serial number its calibration table carries).
    pub unit_id: u32,
    /// `X_d`: origin of the sensor's N frame in the chaser frame, metres (eq 6.2).
    pub position_m: [f64; 3],
    /// `A_d` as a scalar-first unit quaternion, chaser frame to sensor N frame (eq 6.1).
    pub attitude_chaser_to_sensor: [f64; 4],
    /// The serial link and sensor settings.
    pub driver: SensorConfig,
}

/// One beacon on the target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeaconSetup {
    /// Its modulation frequency (Table XXV).
    pub frequency: FrequencyId,
    /// `R_i`: position in the target frame, metres (eq 6.2).
    pub position_m: [f64; 3],
}

pub use interface::{BeaconDivision, Framing};

/// The telemetry framing (the interface vocabulary's [`Framing`], under its older name).
pub type TmFraming = Framing;

/// Which messages go down, how often.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TelemetryPlan {
    /// Framing.
    pub framing: TmFraming,
    /// Navigation solution every N navigation cycles (0: off).
    pub nav_every: u16,
    /// Raw measurements of every fresh report, every N navigation cycles (0: off).
    pub raw_every: u16,
    /// GLSDC status every N navigation cycles that solved (0: off).
    pub glsdc_every: u16,
    /// Sensor health every N housekeeping cycles (0: off).
    pub health_every: u16,
    /// Housekeeping every N housekeeping cycles (0: off).
    pub housekeeping_every: u16,
    /// APID telecommands must carry.
    pub tc_apid: u16,
    /// MAVLink system id.
    pub mavlink_system_id: u8,
    /// MAVLink component id.
    pub mavlink_component_id: u8,
}

impl Default for TelemetryPlan {
    fn default() -> Self {
        Self {
            framing: TmFraming::Ccsds,
            nav_every: 1,
            raw_every: 1,
            glsdc_every: 1,
            health_every: 1,
            housekeeping_every: 1,
            tc_apid: telemetry::DEFAULT_TC_APID,
            mavlink_system_id: telemetry::mavlink::DEFAULT_SYSTEM_ID,
            mavlink_component_id: telemetry::mavlink::DEFAULT_COMPONENT_ID,
        }
    }
}

/// Which measurement the navigation filter fuses each cycle (issue 17 item 2;
/// docs/fsw-core.md, "Fusion mode"). Configuration key `nav.fusion`, spelled `"pose"` or
/// `"line-of-sight"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fusion {
    /// GLSDC's pose fix with its covariance at the prediction (the customer's design, the
    /// default).
    #[default]
    Pose,
    /// The cycle's calibrated lines of sight, corrected for the near field at the filter's
    /// prediction, fused one at a time (`NavFilter::update_line_of_sight`): the filter keeps
    /// tracking where GLSDC has no pose (fewer than three beacons) or a poor one. The
    /// filter still starts from a GLSDC pose fix.
    LineOfSight,
}

impl Fusion {
    /// The configuration spelling.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Pose => "pose",
            Self::LineOfSight => "line-of-sight",
        }
    }
}

/// Navigation tuning: calibration, GLSDC and near-field feedback.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavTuning {
    /// Multiplies the standard deviations of eq 5.8 (1: Table XIV literally; about 10: the
    /// case study's 0.3 deg at intensity 5000, see `docs/model.md`).
    pub noise_sigma_scale: f64,
    /// Extra standard-deviation factor in frequency-division mode (section V.C gives no
    /// model; an inflation, see `docs/fsw-core.md`).
    pub frequency_division_sigma_factor: f64,
    /// Beacon schedule in force at boot.
    pub division: BeaconDivision,
    /// A report older than this is not used for a pose, microseconds.
    pub max_report_age_us: u64,
    /// GLSDC solver settings.
    pub solver: glsdc::SolverConfig,
    /// Near-field feedback passes after a cold GLSDC solve (section V.D, eq 6.15) before
    /// its pose is a fix; 0 disables the feedback entirely. They are spread over successive
    /// navigation cycles, at most `MAX_SOLVES_PER_CYCLE` solves a cycle (`acquisition`).
    pub feedback_passes: u8,
    /// Feedback passes after a warm solve, whose first pass is already corrected from the
    /// filter's prediction (the online calibration of section VI.B). The warm solve and
    /// these passes run in one cycle, so at most `MAX_SOLVES_PER_CYCLE - 1`.
    pub warm_feedback_passes: u8,
    /// Iteration limit of a warm GLSDC solve (and of each of its feedback passes), the
    /// smaller of this and `solver.max_iterations`. A warm start at the filter's prediction
    /// converges in 2-5 iterations at short range and in up to 14 beyond 19 baselines (the
    /// case study), where Gauss-Newton converges only linearly; the limit bounds the
    /// navigation tick of Track and Coast whatever the input (docs/performance.md, "Bounded
    /// warm solves"). A solve that runs out reports `MaxIterations`; the filter predicts
    /// through the cycle.
    #[serde(default = "warm_max_iterations")]
    pub warm_max_iterations: u8,
    /// Linearisations of every line of sight (GLSDC's unit of work: one per trial iterate,
    /// step halvings included) in one navigation cycle, shared by its solves, warm or cold
    /// (`NavTuning::cycle_solver`): it states the cycle's worst case instead of leaving it
    /// to the recordings (docs/performance.md, "A stated worst case"). A solve that runs
    /// out ends as at its iteration limit. At least 1.
    #[serde(default = "max_linearisations_per_cycle")]
    pub max_linearisations_per_cycle: u16,
    /// Relaxation of the near-field corrections between epochs, (0, 1].
    pub feedback_relaxation: f64,
    /// The acquisition's feedback ends before `feedback_passes` once a pass changes no
    /// correction by more than this many standard deviations of its measurement (eq 5.8,
    /// as scaled): the corrections have settled, far from the target in one pass. 0 runs
    /// every pass. From 0 to 1.
    #[serde(default = "settle_sigma")]
    pub feedback_settle_sigma: f64,
    /// Cold-start position guess, chaser frame, metres (the case study's [0.1 0.1 0.1] in).
    pub cold_start_position_m: [f64; 3],
    /// Emission axis of the target's LEDs in the target frame, for the near-field model's
    /// radiation profile (eq 3.38); `None` assumes each LED points at the sensor.
    pub led_axis_target: Option<[f64; 3]>,
    /// The measurement the filter fuses: GLSDC's pose (default) or the lines of sight.
    #[serde(default)]
    pub fusion: Fusion,
}

impl Default for NavTuning {
    fn default() -> Self {
        Self {
            noise_sigma_scale: 1.0,
            frequency_division_sigma_factor: 2.0,
            division: BeaconDivision::Time,
            max_report_age_us: 400_000,
            solver: glsdc::SolverConfig::default(),
            feedback_passes: 8,
            warm_feedback_passes: 0,
            warm_max_iterations: warm_max_iterations(),
            max_linearisations_per_cycle: max_linearisations_per_cycle(),
            feedback_relaxation: 0.6,
            feedback_settle_sigma: settle_sigma(),
            cold_start_position_m: [0.00254; 3],
            led_axis_target: None,
            fusion: Fusion::Pose,
        }
    }
}

/// The default `feedback_settle_sigma`: with relaxation `a` a pass that moves a correction
/// by `u` leaves it about `u (1 - a) / a` (0.67 u at 0.6) from its fixed point, so 0.1
/// sigma leaves a bias under 0.07 sigma per measurement, below anything the filter can see
/// against the noise (docs/fsw-core.md, "Bounded worst case").
fn settle_sigma() -> f64 {
    0.1
}

/// The default `warm_max_iterations`: above every warm solve of the case study (at most 14,
/// far range) and within the Cortex-M4F's 1.5 M-instruction tick (docs/performance.md).
fn warm_max_iterations() -> u8 {
    20
}

/// The default `max_linearisations_per_cycle`: above every cycle of the shipped and
/// generality scenarios (a warm solve takes 4-5, at most 83; docking's far-start cold
/// solve up to 72 and its first pass), and with 10 lines of sight within the Cortex-M4F's
/// 1.5 M-instruction tick (about 10 k instructions a linearisation; docs/performance.md).
fn max_linearisations_per_cycle() -> u16 {
    128
}

impl NavTuning {
    /// `solver` for a solve that may use `left` linearisations (at least 1) of the cycle's
    /// `max_linearisations_per_cycle`.
    pub fn cycle_solver(&self, left: u16) -> glsdc::SolverConfig {
        glsdc::SolverConfig {
            max_linearisations: left.max(1),
            ..self.solver
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), interface::field::FieldError> {
        use interface::field::{
            check_at_least, check_between, check_finite, check_finite_positive, check_not_below,
            check_positive,
        };
        check_finite_positive(self.noise_sigma_scale, "noise_sigma_scale")?;
        check_not_below(
            self.frequency_division_sigma_factor,
            1.0,
            "frequency_division_sigma_factor",
        )?;
        check_at_least(self.max_report_age_us, 1, "max_report_age_us")?;
        check_at_least(
            u64::from(self.warm_max_iterations),
            1,
            "warm_max_iterations",
        )?;
        check_at_least(
            u64::from(self.max_linearisations_per_cycle),
            1,
            "max_linearisations_per_cycle",
        )?;
        check_positive(self.feedback_relaxation, 1.0, "feedback_relaxation")?;
        check_between(
            self.feedback_settle_sigma,
            0.0,
            1.0,
            "feedback_settle_sigma",
        )?;
        check_between(
            f64::from(self.warm_feedback_passes),
            0.0,
            f64::from(MAX_SOLVES_PER_CYCLE.saturating_sub(1)),
            "warm_feedback_passes",
        )?;
        if let Some(a) = self.led_axis_target {
            let norm2: f64 = a.iter().map(|x| x * x).sum();
            check_finite_positive(norm2, "led_axis_target (squared norm)")?;
        }
        check_finite(&self.cold_start_position_m, "cold_start_position_m")
    }
}

/// The whole application configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AppConfig {
    /// Rate groups.
    pub rates: RateGroupConfig,
    /// Sensors, in `SensorId` order.
    pub sensors: Vec<SensorSetup, MAX_SENSORS>,
    /// Target beacons.
    pub beacons: Vec<BeaconSetup, MAX_BEACONS>,
    /// Navigation tuning.
    pub nav: NavTuning,
    /// Filter; its `step_us` must equal the navigation period.
    pub filter: nav_filter::FilterConfig,
    /// Health monitor; its `sensor_count` must equal the number of sensors.
    pub health: health::HealthConfig,
    /// Power-cycle bias estimator (section V.A.2, eq 5.9), the sensor manager's.
    #[serde(default = "bias_tuning")]
    pub bias: power_cycle::BiasConfig,
    /// Telemetry plan.
    pub telemetry: TelemetryPlan,
}

/// Which part of the configuration is wrong, and how (field names as the configuration
/// file spells them).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum AppConfigError {
    /// Rate groups.
    #[error(transparent)]
    Rates(#[from] RateConfigError),
    /// No sensor configured.
    #[error("sensors: none configured (allowed 1 to {max})", max = MAX_SENSORS)]
    NoSensors,
    /// A sensor's driver configuration.
    #[error("sensors[{index}].driver: {error}")]
    Sensor {
        /// Index.
        index: u8,
        /// Why.
        #[source]
        error: northstar_driver::ConfigError,
    },
    /// A sensor's mount: non-finite position or a quaternion far from unit norm.
    #[error(
        "sensors[{index}]: position_m is not finite or attitude_chaser_to_sensor is not a unit quaternion (norm squared {norm2}, allowed 1 +- 1e-6)"
    )]
    Mount {
        /// Index.
        index: u8,
        /// The quaternion's squared norm.
        norm2: f64,
    },
    /// A sensor is configured for a frequency no beacon of the target uses.
    #[error(
        "sensors[{sensor}].driver.beacons: frequency id {id} is not one of the target's beacons",
        id = frequency.index()
    )]
    UnknownBeacon {
        /// Sensor index.
        sensor: u8,
        /// The frequency.
        frequency: FrequencyId,
    },
    /// Fewer than three beacons.
    #[error("beacons: {found} configured, allowed 3 to {max} (GLSDC needs three for a pose)", max = MAX_BEACONS)]
    TooFewBeacons {
        /// Beacons configured.
        found: usize,
    },
    /// Two beacons on one frequency.
    #[error("beacons[{index}].frequency: id {id} is used by an earlier beacon too", id = frequency.index())]
    DuplicateBeacon {
        /// The later beacon's index.
        index: u8,
        /// The frequency.
        frequency: FrequencyId,
    },
    /// A beacon position that is not finite.
    #[error("beacons[{index}].position_m: not finite")]
    BeaconPosition {
        /// Index.
        index: u8,
    },
    /// Navigation tuning out of range.
    #[error("nav.{0}")]
    Nav(interface::field::FieldError),
    /// Line-of-sight fusion with warm feedback passes: the filter must take the lines of
    /// sight corrected at its own prediction, which only the first warm solve uses.
    #[error(
        "nav.fusion is \"line-of-sight\", which fuses the lines of sight corrected for the near field at the filter's prediction: nav.warm_feedback_passes must be 0 (found {passes}); use nav.fusion = \"pose\" for warm passes"
    )]
    FusionFeedback {
        /// The warm passes configured.
        passes: u8,
    },
    /// The GLSDC solver configuration.
    #[error("nav.solver: {0}")]
    Solver(#[source] glsdc::ConfigError),
    /// The filter configuration.
    #[error("filter: {0}")]
    Filter(#[source] nav_filter::ConfigError),
    /// The filter step differs from the navigation period.
    #[error(
        "filter.step_us is {found} us, allowed only the navigation period {expected} us (1e6 / rates.base_rate_hz * rates.nav_divisor)"
    )]
    FilterStep {
        /// The step configured.
        found: u64,
        /// The navigation period.
        expected: u64,
    },
    /// The health configuration.
    #[error("health.{0}")]
    Health(#[source] health::ConfigError),
    /// The power-cycle bias configuration.
    #[error("{0}")]
    Bias(#[source] interface::field::FieldError),
    /// Health `sensor_count` differs from the number of sensors.
    #[error("health.sensor_count is {found}, allowed only the number of sensors ({expected})")]
    HealthSensorCount {
        /// The count configured.
        found: u8,
        /// Sensors configured.
        expected: usize,
    },
}

/// Why the app did not start.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum BootError {
    /// The configuration is invalid.
    #[error("configuration: {0}")]
    Config(#[from] AppConfigError),
    /// A calibration table for a sensor is invalid.
    #[error("sensors[{sensor}] calibration table: {error}")]
    Calibration {
        /// Sensor index.
        sensor: u8,
        /// Why.
        #[source]
        error: northstar_model::CalibrationError,
    },
    /// The GLSDC geometry could not be built (a mount or beacon set it refuses).
    #[error("GLSDC geometry: {0}")]
    Geometry(#[source] glsdc::ConfigError),
    /// More sensors than the app holds.
    #[error("sensors: {found} configured, the app holds at most {max}", max = MAX_SENSORS)]
    TooManySensors {
        /// Sensors configured.
        found: usize,
    },
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl SensorSetup {
    /// `A_d` as a quaternion (checked to be near unit norm by validation).
    pub fn attitude(&self) -> Quaternion {
        let q = self.attitude_chaser_to_sensor;
        Quaternion::new(q[0], nalgebra::Vector3::new(q[1], q[2], q[3])).normalized()
    }
}

/// The app's initialisation window (nav-filter `FilterConfig::init_window_fixes`): the
/// filter starts from the mean of three agreeing fixes, with the widest one's covariance
/// (docs/filter.md, "Initialisation window"). Three is the least that gives the spread
/// test 12 degrees of freedom; each fix more delays the first estimate by a fix period.
pub const INIT_WINDOW_FIXES: u8 = 3;

/// The app's filter tuning for a navigation period and a mean motion: the filter crate's
/// defaults with process noise sized for a target that manoeuvres gently (1e-6 m^2/s^3,
/// about 1 mm/s of velocity uncertainty per sqrt(s)), not a perfectly drifting one: the
/// GLSDC errors are correlated in time (near-field residuals), and too little process noise
/// averages them as if they were white (see `docs/fsw-core.md`).
pub fn filter_tuning(step_us: u64, mean_motion_rad_s: f64) -> nav_filter::FilterConfig {
    nav_filter::FilterConfig {
        step_us,
        mean_motion_rad_s,
        accel_psd_m2_s3: 1e-6,
        angular_accel_psd_rad2_s3: 1e-8,
        init_window_fixes: INIT_WINDOW_FIXES,
        ..nav_filter::FilterConfig::default()
    }
}

/// The app's health tuning for `sensor_count` sensors: the health crate's defaults.
pub fn health_tuning(sensor_count: u8) -> health::HealthConfig {
    health::HealthConfig {
        sensor_count,
        ..health::HealthConfig::default()
    }
}

/// The app's power-cycle bias tuning: the crate's defaults with the estimator's random walk
/// at 2 raw/sqrt(s) instead of 0.2. With two or more sensors the
/// GLSDC pose still absorbs part of one sensor's whole-field shift (along the baseline
/// most), so each post-fit residual shows only a fraction of what is left uncorrected; the
/// estimator must keep adapting for its correction to reach the whole shift. Measured through
/// the emulator and the real driver (`tests/app.rs`,
/// `a_power_cycle_mid_track_is_estimated_and_corrected`): with 0.2 the X estimate stopped
/// 15-26 % short of the injected shift at a claimed 1 raw sigma; with 2.0 it lands within
/// 1.2 sigma (sigma about 3 raw) for every seed tried.
pub fn bias_tuning() -> power_cycle::BiasConfig {
    power_cycle::BiasConfig {
        drift_raw_per_sqrt_s: 2.0,
        ..power_cycle::BiasConfig::default()
    }
}

impl AppConfig {
    /// The case-study configuration of section VI.B (eqs 6.10-6.14): two sensors at
    /// `X_d = [+-5 0 0]` in with `A_d = I`, the five-beacon cross on the frequencies of
    /// Table XII, 50 Hz base tick, 5 Hz navigation, 1 Hz housekeeping, Table XIV noise.
    pub fn case_study() -> Self {
        use nav_types::units::inches_to_metres as m;
        let ids: [u8; 5] = [0, 1, 2, 3, 4];
        let freqs: Vec<FrequencyId, MAX_BEACONS> =
            ids.iter().filter_map(|&i| FrequencyId::new(i)).collect();
        let beacon_in = [
            [0.0, 0.0, -5.0],
            [-2.5, 0.0, 0.0],
            [2.5, 0.0, 0.0],
            [0.0, 2.5, 0.0],
            [0.0, -2.5, 0.0],
        ];
        let beacons = freqs
            .iter()
            .zip(beacon_in)
            .map(|(f, p)| BeaconSetup {
                frequency: *f,
                position_m: [m(p[0]), m(p[1]), m(p[2])],
            })
            .collect();
        let mut sensors = Vec::new();
        for (unit_id, x_in) in [(0u32, 5.0), (1, -5.0)] {
            if let Ok(driver) = SensorConfig::flight(&freqs) {
                let _ = sensors.push(SensorSetup {
                    unit_id,
                    position_m: [m(x_in), 0.0, 0.0],
                    attitude_chaser_to_sensor: [1.0, 0.0, 0.0, 0.0],
                    driver,
                });
            }
        }
        let rates = RateGroupConfig::default();
        let rates = RateGroupConfig {
            nav_divisor: 10,
            ..rates
        };
        Self {
            rates,
            sensors,
            beacons,
            nav: NavTuning {
                led_axis_target: Some([0.0, 0.0, -1.0]),
                ..NavTuning::default()
            },
            filter: filter_tuning(rates.nav_period_us(), 0.0),
            health: health_tuning(2),
            bias: bias_tuning(),
            telemetry: TelemetryPlan::default(),
        }
    }

    /// Checks every part; the first problem found is returned.
    pub fn validate(&self) -> Result<(), AppConfigError> {
        self.rates.validate()?;
        if self.sensors.is_empty() {
            return Err(AppConfigError::NoSensors);
        }
        self.validate_beacons()?;
        for (i, s) in self.sensors.iter().enumerate() {
            self.validate_sensor(interface::wire::index_u8(i), s)?;
        }
        self.nav.validate().map_err(AppConfigError::Nav)?;
        if self.nav.fusion == Fusion::LineOfSight && self.nav.warm_feedback_passes > 0 {
            return Err(AppConfigError::FusionFeedback {
                passes: self.nav.warm_feedback_passes,
            });
        }
        self.nav.solver.validate().map_err(AppConfigError::Solver)?;
        self.filter.validate().map_err(AppConfigError::Filter)?;
        let expected = self.rates.nav_period_us();
        if self.filter.step_us != expected {
            return Err(AppConfigError::FilterStep {
                found: self.filter.step_us,
                expected,
            });
        }
        self.health.validate().map_err(AppConfigError::Health)?;
        self.bias.validate().map_err(AppConfigError::Bias)?;
        if usize::from(self.health.sensor_count) != self.sensors.len() {
            return Err(AppConfigError::HealthSensorCount {
                found: self.health.sensor_count,
                expected: self.sensors.len(),
            });
        }
        Ok(())
    }

    fn validate_beacons(&self) -> Result<(), AppConfigError> {
        if self.beacons.len() < 3 {
            return Err(AppConfigError::TooFewBeacons {
                found: self.beacons.len(),
            });
        }
        for (i, b) in self.beacons.iter().enumerate() {
            let index = interface::wire::index_u8(i);
            if !finite3(&b.position_m) {
                return Err(AppConfigError::BeaconPosition { index });
            }
            if self
                .beacons
                .iter()
                .take(i)
                .any(|o| o.frequency == b.frequency)
            {
                return Err(AppConfigError::DuplicateBeacon {
                    index,
                    frequency: b.frequency,
                });
            }
        }
        Ok(())
    }

    fn validate_sensor(&self, index: u8, s: &SensorSetup) -> Result<(), AppConfigError> {
        s.driver
            .validate()
            .map_err(|error| AppConfigError::Sensor { index, error })?;
        let q = s.attitude_chaser_to_sensor;
        let norm2: f64 = q.iter().map(|x| x * x).sum();
        if !finite3(&s.position_m) || !norm2.is_finite() || (norm2 - 1.0).abs() > 1e-6 {
            return Err(AppConfigError::Mount { index, norm2 });
        }
        match s
            .driver
            .beacons
            .iter()
            .find(|f| !self.beacons.iter().any(|b| b.frequency == **f))
        {
            Some(&frequency) => Err(AppConfigError::UnknownBeacon {
                sensor: index,
                frequency,
            }),
            None => Ok(()),
        }
    }

    /// The index of the beacon with frequency `f`.
    pub fn beacon_index(&self, f: FrequencyId) -> Option<u8> {
        self.beacons
            .iter()
            .position(|b| b.frequency == f)
            .map(interface::wire::index_u8)
    }
}

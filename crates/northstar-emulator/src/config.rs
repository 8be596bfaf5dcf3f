//! The emulator's configuration, faults, settings and statistics: plain data.

use nalgebra::Vector3;
use nav_types::{FrequencyId, SensitivityLevel};
use northstar_driver::config::{POWER_ON_BAUD, SAMPLES_DEFAULT};
use northstar_driver::protocol::{Sensitivity, FIRMWARE_REVISION_TABLE_XI};
use northstar_model::{LedEmitter, UnitCalibration};
use serde::{Deserialize, Serialize};

/// A beacon the sensor can see this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeaconInView {
    /// Its modulation frequency.
    pub frequency: FrequencyId,
    /// Position in the sensor N frame, metres.
    pub position_n_m: Vector3<f64>,
    /// Its LED (power and axis, N frame).
    pub led: LedEmitter,
}

/// How the beacons share the sensor (section V.C).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Division {
    /// One beacon lit at a time: Tables XIII-XIV noise, independent between beacons.
    TimeDivision,
    /// All beacons lit at once: noise standard deviations times `inflation` (>= 1), with
    /// a common-mode share `correlation` (0..1) between the beacons of one report.
    FrequencyDivision {
        /// Factor on every standard deviation.
        inflation: f64,
        /// Correlation coefficient of the noise between beacons of one report.
        correlation: f64,
    },
}

/// The whole-field shift in force since the last start (section V.A.2, eq 5.9).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PowerCycleBias {
    /// Added to every raw X.
    pub x_raw: f64,
    /// Added to every raw Y.
    pub y_raw: f64,
    /// Multiplies every raw intensity.
    pub intensity_factor: f64,
}

impl PowerCycleBias {
    /// No shift (the calibration's own start-up).
    pub const ZERO: Self = Self {
        x_raw: 0.0,
        y_raw: 0.0,
        intensity_factor: 1.0,
    };
}

/// A fault the emulator can be made to show.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Fault {
    /// The next `count` reports are measured but never sent (sequence numbers consumed):
    /// the dissertation's intermittent missing packets (section IV.C).
    LoseReports {
        /// How many.
        count: u32,
    },
    /// One bit flipped in each of the next `count` bytes sent.
    CorruptBytes {
        /// How many bytes.
        count: u32,
    },
    /// The next `count` report frames are cut to their first `keep_bytes` bytes.
    TruncateFrames {
        /// How many frames.
        count: u32,
        /// Bytes kept of each.
        keep_bytes: u8,
    },
    /// No output and no answers for `duration_us`, configuration kept.
    Silent {
        /// Duration.
        duration_us: u64,
    },
    /// Power off for `off_us`, then a fresh start: banner at 1200 baud, configuration
    /// lost, sequence from 0, a new power-cycle shift drawn from eq 5.9.
    PowerCycle {
        /// Time off.
        off_us: u64,
    },
    /// A bright IR source: every LED power times `gain` for `duration_us` (drives the
    /// sensor into saturation, section V.A.3).
    Bright {
        /// Power factor.
        gain: f64,
        /// Duration.
        duration_us: u64,
    },
    /// The sensor repeats its last report's values for `duration_us` (sequence numbers
    /// still advance).
    Stuck {
        /// Duration.
        duration_us: u64,
    },
}

/// A fault at a scripted time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScheduledFault {
    /// When, on the simulated clock.
    pub at_us: u64,
    /// What.
    pub fault: Fault,
}

/// Everything that defines one emulated unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmulatorConfig {
    /// The unit's calibration (all four levels).
    pub calibration: UnitCalibration,
    /// Factor on the noise standard deviations (1 = Table XIV; see
    /// `northstar_model::noise::NoiseLevel::sigma_scale` for the case study's 0.3 deg).
    pub noise_scale: f64,
    /// Time or frequency division.
    pub division: Division,
    /// Seed of every random draw.
    pub seed: u64,
    /// Firmware revision reported (Table XI: 205).
    pub firmware_revision: u16,
    /// The shift at the first start (zero: the start-up the calibration was made in).
    pub initial_bias: PowerCycleBias,
    /// Time from power-on to the banner, microseconds.
    pub boot_time_us: u64,
    /// Scripted faults (any order; applied in time order).
    pub faults: Vec<ScheduledFault>,
}

impl EmulatorConfig {
    /// Appendix B calibration, Table XIV noise, time division, no faults.
    pub fn appendix_b(seed: u64) -> Self {
        Self {
            calibration: UnitCalibration::appendix_b(),
            noise_scale: 1.0,
            division: Division::TimeDivision,
            seed,
            firmware_revision: FIRMWARE_REVISION_TABLE_XI,
            initial_bias: PowerCycleBias::ZERO,
            boot_time_us: 50_000,
            faults: Vec::new(),
        }
    }
}

/// Why an emulator configuration was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EmulatorError {
    /// The calibration failed validation.
    #[error("the emulated unit's calibration: {0}")]
    Calibration(#[source] northstar_model::CalibrationError),
    /// Noise scale negative or not finite.
    #[error("noise scale is {0}, allowed finite and at least 0")]
    NoiseScale(f64),
    /// Inflation below 1 or correlation outside 0..1.
    #[error("frequency division: inflation must be at least 1 and correlation from 0 to 1")]
    Division,
    /// A fault with a non-finite or non-positive parameter.
    #[error("the fault scheduled at {} us has a non-finite or non-positive parameter", .0.at_us)]
    Fault(ScheduledFault),
}

/// The sensor's settings (Table XI), as the emulated firmware holds them.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorSettings {
    /// Sensitivity mode.
    pub sensitivity: Sensitivity,
    /// Level in force (auto mode moves it).
    pub level: SensitivityLevel,
    /// Samples per measurement.
    pub samples: u16,
    /// Baud in force.
    pub baud: u32,
    /// Intensity scale divider.
    pub intensity_scale: u16,
    /// Autocalibration.
    pub autocalibration: bool,
    /// Beacon set.
    pub beacons: Vec<FrequencyId>,
    /// Continuous report.
    pub continuous: bool,
}

impl SensorSettings {
    /// Power-on defaults: Table XI (auto, N = 4500, 1200 baud, scale 1, autocalibration
    /// on); beacon set the first two ids and continuous off are choices (the table is
    /// silent), level 1 the choice for auto's starting level.
    pub fn power_on() -> Self {
        Self {
            sensitivity: Sensitivity::Auto,
            level: SensitivityLevel::L1,
            samples: SAMPLES_DEFAULT,
            baud: POWER_ON_BAUD,
            intensity_scale: 1,
            autocalibration: true,
            beacons: [0u8, 1]
                .iter()
                .filter_map(|&i| FrequencyId::new(i))
                .collect(),
            continuous: false,
        }
    }
}

/// Ground-truth counts of what the emulator did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// Measurement cycles completed (sequence numbers used).
    pub cycles: u64,
    /// Report frames put on the wire (whole or truncated).
    pub reports_sent: u64,
    /// Reports dropped because the previous one was still on the wire.
    pub dropped_line_busy: u64,
    /// Reports dropped by [`Fault::LoseReports`].
    pub dropped_fault: u64,
    /// Bytes corrupted by [`Fault::CorruptBytes`].
    pub bytes_corrupted: u64,
    /// Frames truncated by [`Fault::TruncateFrames`].
    pub frames_truncated: u64,
    /// Starts (power-on and every power cycle or reset).
    pub starts: u64,
    /// Commands decoded.
    pub commands: u64,
    /// Commands refused.
    pub nacks: u64,
    /// Level switches made in auto mode.
    pub auto_level_switches: u64,
    /// Beacon readings clipped by saturation.
    pub saturated_readings: u64,
}

//! Sensor configuration: the Table XI settings the driver commands, plus the link's
//! timeouts and retries. Plain serde data; [`SensorConfig::validate`] (called by
//! [`crate::Driver::new`] and [`crate::Driver::reconfigure`]) rejects anything outside
//! Table XI's ranges.

use crate::protocol::{Sensitivity, MAX_BEACONS, MIN_BEACONS};
use heapless::Vec;
use nav_types::{FrequencyId, SensitivityLevel};
use serde::{Deserialize, Serialize};

/// Samples per measurement N, Table XI range.
pub const SAMPLES_MIN: u16 = 500;
/// Samples per measurement N, Table XI range.
pub const SAMPLES_MAX: u16 = 10_000;
/// Samples per measurement N, Table XI default (and Table XII's tested value).
pub const SAMPLES_DEFAULT: u16 = 4500;
/// The baud rates the sensor accepts: the standard UART rates within Table XI's
/// 1200-115200 (a choice: Table XI gives only the range).
pub const SUPPORTED_BAUDS: [u32; 8] = [1200, 2400, 4800, 9600, 19_200, 38_400, 57_600, 115_200];
/// Baud after every power-on (Table XI default).
pub const POWER_ON_BAUD: u32 = 1200;
/// Baud the flight app configures: the only one with ample margin for 5 beacons at
/// 6 Hz (see [`crate::timing`]).
pub const FLIGHT_BAUD: u32 = 115_200;
/// Intensity scale divider used for the calibration (Table XII: 10).
pub const INTENSITY_SCALE_CALIBRATED: u16 = 10;

/// Timeouts and retries of the link state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkTiming {
    /// Wait for an ack (or firmware answer) before resending, microseconds.
    pub ack_timeout_us: u32,
    /// Resends of one command before the setting is declared failed.
    pub max_retries: u8,
    /// No report for this long while streaming: the sensor is silent.
    pub silent_timeout_us: u32,
    /// After a configuration failure, wait this long before starting over.
    pub retry_backoff_us: u32,
    /// Consecutive bit-identical reports before the sensor is suspected stuck (real
    /// reports always carry noise, eqs 5.2-5.8).
    pub stuck_repeats: u16,
    /// Most bytes read in one poll (bounds the cycle time).
    pub max_bytes_per_poll: u16,
}

impl Default for LinkTiming {
    fn default() -> Self {
        Self {
            // A command frame plus its ack is ~20 bytes: 170 ms at 1200 baud. 300 ms
            // covers that and the sensor's latency.
            ack_timeout_us: 300_000,
            max_retries: 3,
            // Six cycles at 6 Hz.
            silent_timeout_us: 1_000_000,
            retry_backoff_us: 2_000_000,
            stuck_repeats: 5,
            max_bytes_per_poll: 1024,
        }
    }
}

/// Everything the driver sets on one sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorConfig {
    /// Sensitivity mode (Table XI: auto, 1-4).
    pub sensitivity: Sensitivity,
    /// Samples per measurement N (Table XI: 500-10000).
    pub samples_per_measurement: u16,
    /// Serial baud after configuration (one of [`SUPPORTED_BAUDS`]).
    pub baud: u32,
    /// Intensity scale divider (Table XI: integer >= 1).
    pub intensity_scale: u16,
    /// Autocalibration (Table XI; the calibration data were taken with it off).
    pub autocalibration: bool,
    /// The beacon set, 2-5 distinct frequency ids, in report order.
    pub beacons: Vec<FrequencyId, MAX_BEACONS>,
    /// Continuous report mode; off means on-demand queries ([`crate::Driver::request_report`]).
    pub continuous: bool,
    /// Timeouts and retries.
    pub timing: LinkTiming,
}

/// Why a configuration was refused (each variant carries the value found).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// N outside 500-10000.
    #[error("samples per measurement {0} is outside Table XI's {SAMPLES_MIN} to {SAMPLES_MAX}")]
    SamplesOutOfRange(u16),
    /// Baud not one of [`SUPPORTED_BAUDS`].
    #[error("baud rate {0} is not one of Table XI's {SUPPORTED_BAUDS:?}")]
    UnsupportedBaud(u32),
    /// Intensity scale divider 0.
    #[error("intensity scale divider is 0; Table XI requires an integer of at least 1")]
    ZeroIntensityScale,
    /// Fewer than 2 or more than 5 beacons.
    #[error(
        "{0} beacons configured; a Northstar II tracks {MIN_BEACONS} to {MAX_BEACONS} (Table XI)"
    )]
    BeaconCount(usize),
    /// A frequency id outside the 40 of Appendix C.
    #[error("frequency id {0} is not one of the 40 of Table XXV (allowed 0-39)")]
    UnknownFrequency(u8),
    /// The same frequency twice.
    #[error(
        "beacon frequency {} Hz (id {}, Table XXV) appears twice in the beacon set",
        .0.hz(),
        .0.index()
    )]
    DuplicateBeacon(FrequencyId),
    /// A zero timeout or poll budget.
    #[error("link timing {field} is 0; it must be at least 1")]
    BadTiming {
        /// The [`LinkTiming`] field that is zero.
        field: &'static str,
    },
}

impl SensorConfig {
    /// The flight configuration for a beacon set: Table XII's tested settings (N = 4500,
    /// intensity scale 10, autocalibration off, which the Appendix B calibration assumes)
    /// at sensitivity level 1, 115200 baud, continuous reports, default timing.
    pub fn flight(beacons: &[FrequencyId]) -> Result<Self, ConfigError> {
        let cfg = Self {
            sensitivity: Sensitivity::Fixed(SensitivityLevel::L1),
            samples_per_measurement: SAMPLES_DEFAULT,
            baud: FLIGHT_BAUD,
            intensity_scale: INTENSITY_SCALE_CALIBRATED,
            autocalibration: false,
            beacons: Vec::from_slice(beacons)
                .map_err(|_| ConfigError::BeaconCount(beacons.len()))?,
            continuous: true,
            timing: LinkTiming::default(),
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every field against Table XI.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let n = self.samples_per_measurement;
        if !(SAMPLES_MIN..=SAMPLES_MAX).contains(&n) {
            return Err(ConfigError::SamplesOutOfRange(n));
        }
        if !SUPPORTED_BAUDS.contains(&self.baud) {
            return Err(ConfigError::UnsupportedBaud(self.baud));
        }
        if self.intensity_scale == 0 {
            return Err(ConfigError::ZeroIntensityScale);
        }
        validate_beacons(&self.beacons)?;
        let t = &self.timing;
        let zero = [
            ("ack_timeout_us", t.ack_timeout_us == 0),
            ("silent_timeout_us", t.silent_timeout_us == 0),
            ("max_bytes_per_poll", t.max_bytes_per_poll == 0),
        ];
        match zero.iter().find(|(_, is_zero)| *is_zero) {
            Some(&(field, _)) => Err(ConfigError::BadTiming { field }),
            None => Ok(()),
        }
    }
}

/// Checks a beacon set: 2-5 distinct ids of Appendix C (ids that came through serde
/// are re-checked against the table).
pub fn validate_beacons(beacons: &[FrequencyId]) -> Result<(), ConfigError> {
    if !(MIN_BEACONS..=MAX_BEACONS).contains(&beacons.len()) {
        return Err(ConfigError::BeaconCount(beacons.len()));
    }
    for (i, f) in beacons.iter().enumerate() {
        if FrequencyId::new(f.index()).is_none() {
            return Err(ConfigError::UnknownFrequency(f.index()));
        }
        if beacons.iter().take(i).any(|g| g == f) {
            return Err(ConfigError::DuplicateBeacon(*f));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids(list: &[u8]) -> std::vec::Vec<FrequencyId> {
        list.iter().map(|&i| FrequencyId::new(i).unwrap()).collect()
    }

    #[test]
    fn flight_config_is_valid_and_table_xii() {
        let c = SensorConfig::flight(&ids(&[0, 1, 2, 3, 4])).unwrap();
        assert_eq!(c.samples_per_measurement, 4500);
        assert_eq!(c.intensity_scale, 10);
        assert_eq!(c.baud, 115_200);
    }

    #[test]
    fn ranges_of_table_xi_are_enforced() {
        let mut c = SensorConfig::flight(&ids(&[0, 1])).unwrap();
        c.samples_per_measurement = 499;
        assert_eq!(c.validate(), Err(ConfigError::SamplesOutOfRange(499)));
        c.samples_per_measurement = 10_000;
        assert!(c.validate().is_ok());
        c.samples_per_measurement = 10_001;
        assert!(c.validate().is_err());
        c.samples_per_measurement = 500;
        c.baud = 1100;
        assert_eq!(c.validate(), Err(ConfigError::UnsupportedBaud(1100)));
        c.baud = 1200;
        c.intensity_scale = 0;
        assert_eq!(c.validate(), Err(ConfigError::ZeroIntensityScale));
        c.intensity_scale = 1;
        assert!(c.validate().is_ok());
        assert_eq!(
            SensorConfig::flight(&ids(&[3])),
            Err(ConfigError::BeaconCount(1))
        );
        assert_eq!(
            SensorConfig::flight(&ids(&[3, 4, 3])),
            Err(ConfigError::DuplicateBeacon(FrequencyId::new(3).unwrap()))
        );
        assert!(SensorConfig::flight(&ids(&[0, 1, 2, 3, 4, 5])).is_err());
        let mut c = SensorConfig::flight(&ids(&[0, 1])).unwrap();
        c.timing.silent_timeout_us = 0;
        assert_eq!(
            c.validate(),
            Err(ConfigError::BadTiming {
                field: "silent_timeout_us"
            })
        );
    }

    #[test]
    fn messages_state_the_value_and_the_allowed_range() {
        let dup = ConfigError::DuplicateBeacon(FrequencyId::new(3).unwrap());
        assert_eq!(
            dup.to_string(),
            "beacon frequency 4170 Hz (id 3, Table XXV) appears twice in the beacon set"
        );
        assert_eq!(
            ConfigError::SamplesOutOfRange(499).to_string(),
            "samples per measurement 499 is outside Table XI's 500 to 10000"
        );
        assert_eq!(
            ConfigError::BeaconCount(1).to_string(),
            "1 beacons configured; a Northstar II tracks 2 to 5 (Table XI)"
        );
    }
}

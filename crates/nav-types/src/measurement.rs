//! The raw measurement of one beacon by one sensor, as the driver delivers it.

use crate::ids::{FrequencyId, SensitivityLevel, SensorId};
use serde::{Deserialize, Serialize};

/// Raw Northstar output for one beacon (section IV.B): non-dimensional signed X and Y
/// ("ceiling position") and unsigned intensity I, all in raw Northstar units, with the
/// sensitivity level that was in force and the time the report arrived.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BeaconMeasurement {
    /// Which sensor produced it.
    pub sensor: SensorId,
    /// Which beacon (by its modulation frequency).
    pub frequency: FrequencyId,
    /// Raw X, Northstar units (eq B.2: 32768 per unit of the model's X).
    pub x_raw: i16,
    /// Raw Y, Northstar units (eq B.3).
    pub y_raw: i16,
    /// Raw intensity, Northstar units (eq B.4).
    pub intensity_raw: u16,
    /// Sensitivity level in force when the sample was taken.
    pub sensitivity: SensitivityLevel,
    /// Arrival time of the report on the app's monotonic clock, microseconds.
    pub arrival_us: u64,
}

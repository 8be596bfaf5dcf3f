//! Deterministic test helpers: a seeded generator of standard normals (rand_distr) and uniforms,
//! and builders for health inputs.
#![allow(dead_code)]

use nav_types::{BeaconMeasurement, FrequencyId, SensitivityLevel, SensorId};
use power_cycle::Residual;

#[path = "../../../../tests/support/normal.rs"]
mod normal;
// Not every test file of the crate draws normals.
#[allow(unused_imports)]
pub use normal::Normal;

/// Table XIV level 1 at intensity 5000 on boresight: sigma_num / I = 46769 / 5000 (eq 5.6).
pub const SIGMA_BEACON_RAW: f64 = 46769.0 / 5000.0;

/// Five residuals of one sensor: `gain * (bias - applied)` plus noise of sigma
/// `SIGMA_BEACON_RAW` per axis.
pub fn residuals(rng: &mut Normal, bias: [f64; 2], applied: [f64; 2], gain: f64) -> [Residual; 5] {
    core::array::from_fn(|j| Residual {
        frequency: FrequencyId::new(j as u8).unwrap(),
        dx_raw: gain * (bias[0] - applied[0]) + SIGMA_BEACON_RAW * rng.sample(),
        dy_raw: gain * (bias[1] - applied[1]) + SIGMA_BEACON_RAW * rng.sample(),
        sigma_x_raw: SIGMA_BEACON_RAW,
        sigma_y_raw: SIGMA_BEACON_RAW,
    })
}

/// Five beacons of one sensor at the given intensity and level, noisy X/Y so reports differ.
pub fn measurements(
    rng: &mut Normal,
    sensor: u8,
    intensity_raw: f64,
    level: SensitivityLevel,
) -> [BeaconMeasurement; 5] {
    core::array::from_fn(|j| BeaconMeasurement {
        sensor: SensorId(sensor),
        frequency: FrequencyId::new(j as u8).unwrap(),
        x_raw: (j as f64 * 1500.0 + 9.0 * rng.sample()) as i16,
        y_raw: (j as f64 * -1200.0 + 9.0 * rng.sample()) as i16,
        intensity_raw: intensity_raw.clamp(0.0, 65535.0) as u16,
        sensitivity: level,
        arrival_us: 0,
    })
}

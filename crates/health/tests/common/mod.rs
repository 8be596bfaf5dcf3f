//! Deterministic test helpers: a SplitMix64 generator with Box-Muller normals (no RNG crate),
//! and builders for health inputs.
#![allow(dead_code)]

use nav_types::{BeaconMeasurement, FrequencyId, SensitivityLevel, SensorId};
use power_cycle::Residual;

/// SplitMix64 with Box-Muller standard normals: same seed, same sequence.
pub struct Normal {
    state: u64,
    spare: Option<f64>,
}

impl Normal {
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            spare: None,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    pub fn sample(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let u1 = self.uniform();
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let t = 2.0 * std::f64::consts::PI * u2;
        self.spare = Some(r * t.sin());
        r * t.cos()
    }
}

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

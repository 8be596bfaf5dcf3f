//! The few `northstar-model` noise items this crate uses, in one place.
//!
//! Until the model crate's `noise` module lands (contract: `/work/model-api.md`), these are
//! stand-ins with the contract's exact names and signatures, so switching to the real crate
//! is a one-line change here (`pub use northstar_model::noise::{...}`) and nothing else.

use nalgebra::Matrix3;
use nav_types::SensitivityLevel;

/// Section V.A.2: standard deviation of the raw X shift at a power cycle.
pub const SIGMA_XBIAS_RAW: f64 = 46.5;
/// Section V.A.2: standard deviation of the raw Y shift at a power cycle.
pub const SIGMA_YBIAS_RAW: f64 = 50.3;
/// Section V.A.2: relative standard deviation of the intensity change at a power cycle.
pub const K_SIGMA_B: f64 = 0.01;

/// Eq 5.9: R_bias = diag(sigma_xbias^2, sigma_ybias^2, (k_sigma_b I)^2).
pub fn power_cycle_bias_covariance_raw(i_raw: f64) -> Matrix3<f64> {
    let ki = K_SIGMA_B * i_raw;
    Matrix3::from_diagonal(&nalgebra::Vector3::new(
        SIGMA_XBIAS_RAW * SIGMA_XBIAS_RAW,
        SIGMA_YBIAS_RAW * SIGMA_YBIAS_RAW,
        ki * ki,
    ))
}

/// Table XV NS_sf: multiplies a level's raw intensity onto the level-1 scale.
pub fn intensity_scale_factor(level: SensitivityLevel) -> f64 {
    [1.000, 1.285, 1.586, 1.735][level.index()]
}

/// Section V.A.3: raw intensity (at the level's own scale) where the sensor saturates.
/// Levels 1-2 saturate before 10,000 on the level-1 scale of Fig 47; levels 3-4 showed no
/// saturation, so the 16-bit limit stands in.
pub fn saturation_intensity_raw(level: SensitivityLevel) -> f64 {
    match level {
        SensitivityLevel::L1 | SensitivityLevel::L2 => 10_000.0 / intensity_scale_factor(level),
        SensitivityLevel::L3 | SensitivityLevel::L4 => 65_535.0,
    }
}

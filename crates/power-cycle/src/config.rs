//! Tuning of the power-cycle detector and bias estimator.

use interface::field::{check_at_least, check_between, check_positive, FieldError};
use serde::{Deserialize, Serialize};

/// Tuning of the power-cycle detector and bias estimator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BiasConfig {
    /// CUSUM reference value k, in sigmas of the normalised innovation (half the smallest
    /// shift worth detecting quickly). Default 0.75.
    pub cusum_k: f64,
    /// CUSUM decision threshold h, in sigmas. Default 8 (mean time between false alarms
    /// over the four one-sided tests about 2e5 cycles by Siegmund's approximation).
    pub cusum_h: f64,
    /// Fraction of a shift that survives in the post-fit residuals, (0, 1]. Default 1.
    pub residual_gain: f64,
    /// The estimate counts as converged when both axis sigmas are at most this. Default 10.
    pub converged_sigma_raw: f64,
    /// And at least this many residual updates were made since arming. Default 3.
    pub min_updates: u16,
    /// Random-walk drift of the bias, raw units per sqrt(second). Default 0.2.
    pub drift_raw_per_sqrt_s: f64,
    /// Residuals of this sensor needed for an update. Default 2.
    pub min_residuals: u8,
    /// Residuals of the OTHER sensors needed for the shift to be observable. Default 3.
    pub min_other_beacons: u8,
    /// Whole-field consistency gate (section V.A.2: a power-cycle shift moves every beacon
    /// of the sensor alike): a cycle whose residuals scatter about their weighted mean more
    /// than the chi-square quantile of this standard-normal level allows (n - 1 degrees of
    /// freedom, Wilson-Hilferty) carries a beacon-specific error, not a shift, and is used
    /// neither for detection nor for estimation. Default 3.09 (p = 1e-3 per axis).
    #[serde(default = "default_consistency_z")]
    pub consistency_z: f64,
    /// Treat boot as a restart (the startup offset of section V.A.2 is unknown). Default
    /// false: the calibration table's own start-up is the reference (see `docs/health.md`).
    pub arm_at_boot: bool,
}

/// The consistency gate's default level: p = 1e-3 per axis (see `docs/health.md`).
fn default_consistency_z() -> f64 {
    3.09
}

impl Default for BiasConfig {
    fn default() -> Self {
        Self {
            cusum_k: 0.75,
            cusum_h: 8.0,
            residual_gain: 1.0,
            converged_sigma_raw: 10.0,
            min_updates: 3,
            drift_raw_per_sqrt_s: 0.2,
            min_residuals: 2,
            min_other_beacons: 3,
            consistency_z: default_consistency_z(),
            arm_at_boot: false,
        }
    }
}

impl BiasConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), FieldError> {
        check_between(self.cusum_k, 0.0, 10.0, "bias.cusum_k")?;
        check_positive(self.cusum_h, 100.0, "bias.cusum_h")?;
        check_positive(self.residual_gain, 1.0, "bias.residual_gain")?;
        check_positive(self.consistency_z, 100.0, "bias.consistency_z")?;
        check_positive(self.converged_sigma_raw, 1.0e4, "bias.converged_sigma_raw")?;
        check_between(
            self.drift_raw_per_sqrt_s,
            0.0,
            1.0e3,
            "bias.drift_raw_per_sqrt_s",
        )?;
        check_at_least(u64::from(self.min_residuals), 1, "bias.min_residuals")?;
        check_at_least(
            u64::from(self.min_other_beacons),
            1,
            "bias.min_other_beacons",
        )
    }
}

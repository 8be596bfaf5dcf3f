//! Every sensor's detector, stepped once per navigation cycle from that cycle's GLSDC
//! residuals.
//!
//! Whether a sensor's shift is observable depends on the others: it is only when the other
//! sensors' residuals (at least `min_other_beacons`) pin the pose, so that the pose cannot
//! absorb the shift, and only the sensors whose own shift is known pin it (two sensors
//! shifted at once move the pose by the common part of their shifts). A sensitivity level
//! change swaps the calibration table, and with it the near-field residual, so it restarts
//! that sensor's detection (not its estimate).

use crate::config::BiasConfig;
use crate::detector::{BiasState, BiasStep, BiasStepInput, PowerCycleDetector, Residual};
use interface::field::FieldError;
use interface::MAX_SENSORS;
use nav_types::SensitivityLevel;

/// One sensor's share of a cycle.
#[derive(Clone, Copy, Debug)]
pub struct SensorBiasInput<'a> {
    /// The driver reported a restart since the last cycle.
    pub restart: bool,
    /// The sensitivity level of the report that arrived this cycle, if one did.
    pub level: Option<SensitivityLevel>,
    /// This sensor's post-fit residuals.
    pub residuals: &'a [Residual],
    /// The correction the app subtracted from this sensor's raw X, Y this cycle.
    pub applied_correction_raw: [f64; 2],
}

/// Every sensor's detector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BiasBank {
    cfg: BiasConfig,
    detectors: [PowerCycleDetector; MAX_SENSORS],
    levels: [Option<SensitivityLevel>; MAX_SENSORS],
}

impl BiasBank {
    /// One detector per sensor slot.
    pub fn new(cfg: BiasConfig) -> Result<Self, FieldError> {
        let one = PowerCycleDetector::new(cfg)?;
        Ok(Self {
            cfg,
            detectors: [one; MAX_SENSORS],
            levels: [None; MAX_SENSORS],
        })
    }

    /// The current report of a sensor slot's estimator.
    pub fn report(&self, sensor: usize) -> Option<crate::detector::BiasReport> {
        self.detectors.get(sensor).map(PowerCycleDetector::report)
    }

    /// The residual counts of the sensors that can pin the pose for the others: those
    /// whose own shift is believed known (not `Estimating`, and not armed by a restart
    /// this cycle). Section V.A.2: a power cycle moves a sensor's whole field, and two
    /// sensors shifted at once move the pose GLSDC solves by the common part of their
    /// shifts, which their post-fit residuals then no longer show (docs/health.md, "Joint
    /// observability and the consider term"). No side effects.
    fn pinning_counts(
        &self,
        inputs: &[SensorBiasInput<'_>],
        counts: &[u32; MAX_SENSORS],
    ) -> [u32; MAX_SENSORS] {
        core::array::from_fn(|i| {
            let estimating = self.detectors.get(i).map(PowerCycleDetector::state)
                == Some(BiasState::Estimating)
                || inputs.get(i).is_some_and(|s| s.restart);
            if estimating {
                0
            } else {
                counts.get(i).copied().unwrap_or(0)
            }
        })
    }

    /// One cycle for the sensors of `inputs` (in sensor order): `glsdc_converged` says
    /// whether the residuals belong to a converged pose (otherwise none are used).
    pub fn step(
        &mut self,
        now_us: u64,
        inputs: &[SensorBiasInput<'_>],
        glsdc_converged: bool,
    ) -> [Option<BiasStep>; MAX_SENSORS] {
        // Exact to the microsecond for 285 years of uptime.
        #[allow(clippy::cast_precision_loss)]
        let now_s = now_us as f64 * 1.0e-6;
        let counts: [u32; MAX_SENSORS] = core::array::from_fn(|i| match inputs.get(i) {
            Some(s) if glsdc_converged => finite_residuals(s.residuals),
            _ => 0,
        });
        let pins = self.pinning_counts(inputs, &counts);
        let total: u32 = pins.iter().sum();
        let min_others = u32::from(self.cfg.min_other_beacons);
        let mut out = [None; MAX_SENSORS];
        let sensors = self
            .detectors
            .iter_mut()
            .zip(self.levels.iter_mut())
            .zip(inputs.iter().zip(pins.iter()));
        for (slot, ((det, last_level), (s, count))) in out.iter_mut().zip(sensors) {
            if s.level.is_some() && last_level.is_some() && s.level != *last_level {
                det.restart_detection();
            }
            if s.level.is_some() {
                *last_level = s.level;
            }
            *slot = Some(det.step(&BiasStepInput {
                now_s,
                restart: s.restart,
                residuals: if glsdc_converged { s.residuals } else { &[] },
                applied_correction_raw: s.applied_correction_raw,
                others_pin_pose: glsdc_converged && total - count >= min_others,
            }));
        }
        out
    }
}

/// Residuals whose X and Y are finite.
fn finite_residuals(residuals: &[Residual]) -> u32 {
    let n = residuals
        .iter()
        .filter(|r| r.dx_raw.is_finite() && r.dy_raw.is_finite())
        .count();
    u32::try_from(n).unwrap_or(u32::MAX)
}

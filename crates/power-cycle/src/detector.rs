//! One sensor's power-cycle (whole-field) shift detector and bias estimator, section
//! V.A.2, eq 5.9.
//!
//! After every restart a Northstar's X and Y outputs move by a common offset over its whole
//! field of view (sigma 46.5 and 50.3 raw, `SIGMA_XBIAS_RAW`/`SIGMA_YBIAS_RAW`). Every
//! beacon of that sensor therefore carries the same (b_x, b_y). This module, per sensor:
//!
//! - forms the inverse-variance weighted mean of the GLSDC post-fit residuals of the
//!   sensor's beacons, per axis, and the measurement `z = applied_correction + mean / g`
//!   of the absolute bias (`g` = `residual_gain`, the fraction of a shift that survives
//!   in the post-fit residuals rather than being absorbed by the pose; 1 when the other
//!   sensors pin the pose). Measuring `applied + residual` means the estimator keeps its
//!   estimate when a correction makes the residuals zero-mean again;
//! - runs a scalar Kalman filter per axis on `z` for a random-walk bias (prior eq 5.9 after
//!   a restart, `drift_raw_per_sqrt_s` process noise);
//! - tests that the cycle's residuals are consistent with a whole-field shift (section
//!   V.A.2: the shift "affected the whole field of view", every beacon alike): their
//!   weighted scatter about the mean, `sum w (r - m)^2`, against the chi-square quantile
//!   of `n - 1` degrees of freedom ([`chi2_quantile`]). A cycle that fails carries a
//!   beacon-specific error (a near-field model residual at the edge of the field of view,
//!   where one beacon can be off by thousands of raw units), which a common offset cannot
//!   explain: it is used neither for the CUSUM nor for the estimate;
//! - runs a two-sided CUSUM per axis on the normalised innovation
//!   `(z - b_hat) / sqrt(P + R)` to detect a shift that the driver did not report;
//! - reports the state: `Calibrated` (no shift believed), `Estimating` (inflate the X/Y
//!   covariance by R_bias of eq 5.9, no correction yet) and `Converged` (subtract the
//!   estimate; inflate by its own variance).
//!
//! With one sensor in view the shift is indistinguishable from a small pose change (the
//! pose absorbs it and the residuals stay zero-mean), so the estimator neither updates nor
//! tests: it relies on restart events and R_bias and reports
//! [`BiasObservability::Unobservable`].
//!
//! Choices where the seed is silent (see `docs/health.md`): a detection is treated like an
//! undetected restart (prior reset to eq 5.9, since the dissertation ties the shift to power
//! cycles); with `arm_at_boot` the sensor is also treated as freshly started at boot (off by
//! default: see `docs/health.md`, "Arming at boot").

use crate::config::BiasConfig;
use interface::field::FieldError;
use nalgebra::{Matrix2, Matrix3};
use nav_types::FrequencyId;
use northstar_model::noise::power_cycle_bias_covariance_raw;
use serde::{Deserialize, Serialize};

/// Post-fit GLSDC residual of one beacon in raw Northstar units (measured minus
/// predicted, after the bias correction was subtracted), with the predicted standard
/// deviations of the measurement noise (eq 5.8 diagonal, without R_bias).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    /// Which beacon.
    pub frequency: FrequencyId,
    /// X residual, raw units.
    pub dx_raw: f64,
    /// Y residual, raw units.
    pub dy_raw: f64,
    /// Predicted X standard deviation, raw units.
    pub sigma_x_raw: f64,
    /// Predicted Y standard deviation, raw units.
    pub sigma_y_raw: f64,
}

/// What the estimator believes about the sensor's power-cycle offset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BiasState {
    /// No shift since calibration is believed: no correction, no inflation.
    Calibrated,
    /// A restart or shift happened and the offset is not yet known: inflate by R_bias.
    Estimating,
    /// The offset is estimated: subtract it, inflate by its variance.
    Converged,
}

impl BiasState {
    /// Telemetry code.
    pub const fn code(self) -> u8 {
        match self {
            Self::Calibrated => 0,
            Self::Estimating => 1,
            Self::Converged => 2,
        }
    }
}

/// Whether the whole-field shift can be told apart from a pose change this cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BiasObservability {
    /// Other sensors pin the pose: residuals show the shift.
    Observable,
    /// Only this sensor sees the target (or GLSDC gave no residuals): shift unobservable.
    Unobservable,
}

/// What armed the estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BiasTrigger {
    /// Power-on.
    Boot,
    /// The driver reported a restart.
    Restart,
    /// The residual CUSUM fired.
    Detected,
}

/// The per-sensor bias outputs the app acts on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BiasReport {
    /// Estimator state.
    pub state: BiasState,
    /// Observability this cycle.
    pub observability: BiasObservability,
    /// Subtract from the sensor's raw X, Y before calibration (zero unless Converged).
    pub correction_raw: [f64; 2],
    /// Add to the X/Y variances of every beacon of the sensor (eq 5.9 diagonal while
    /// Estimating, the estimate variance when Converged, zero when Calibrated), raw^2.
    pub inflation_raw2: [f64; 2],
    /// Current estimate of the absolute offset, raw units.
    pub estimate_raw: [f64; 2],
    /// Its standard deviation, raw units.
    pub estimate_sigma_raw: [f64; 2],
    /// Largest CUSUM statistic over the four sides, in sigmas (telemetry).
    pub cusum_max: f64,
}

impl BiasReport {
    /// The 2x2 X/Y covariance inflation, raw^2.
    pub fn xy_inflation(&self) -> Matrix2<f64> {
        Matrix2::new(self.inflation_raw2[0], 0.0, 0.0, self.inflation_raw2[1])
    }

    /// The 3x3 X/Y/I inflation for a beacon of intensity `i_raw`: eq 5.9 in full while
    /// Estimating (the intensity term `(k_sigma_b I)^2` included).
    pub fn xyi_inflation(&self, i_raw: f64) -> Matrix3<f64> {
        match self.state {
            BiasState::Estimating => power_cycle_bias_covariance_raw(i_raw),
            _ => Matrix3::new(
                self.inflation_raw2[0],
                0.0,
                0.0,
                0.0,
                self.inflation_raw2[1],
                0.0,
                0.0,
                0.0,
                0.0,
            ),
        }
    }
}

/// The inputs of one estimator step.
#[derive(Clone, Copy, Debug)]
pub struct BiasStepInput<'a> {
    /// App time, seconds.
    pub now_s: f64,
    /// The driver reported a restart this cycle.
    pub restart: bool,
    /// This sensor's post-fit residuals (empty when GLSDC did not converge).
    pub residuals: &'a [Residual],
    /// The correction the app subtracted this cycle.
    pub applied_correction_raw: [f64; 2],
    /// Other sensors pin the pose (decided by the caller from beacon counts).
    pub others_pin_pose: bool,
}

/// What happened in one estimator step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BiasStep {
    /// The outputs.
    pub report: BiasReport,
    /// Armed this cycle, and by what.
    pub armed: Option<BiasTrigger>,
    /// Turned Converged this cycle.
    pub converged_now: bool,
    /// A non-finite residual, sigma or applied correction was discarded.
    pub non_finite: bool,
    /// A residual with a non-positive sigma was discarded.
    pub rejected: bool,
    /// The residuals were observable but scattered too much about their mean for a
    /// whole-field shift (the consistency gate): neither tested nor used this cycle.
    pub inconsistent: bool,
}

/// Weighted mean of one axis: (mean, variance of the mean). Pure.
fn weighted_mean(sum_w: f64, sum_wr: f64) -> Option<(f64, f64)> {
    if sum_w > 0.0 && sum_w.is_finite() && sum_wr.is_finite() {
        Some((sum_wr / sum_w, 1.0 / sum_w))
    } else {
        None
    }
}

/// Upper quantile of the chi-square distribution with `dof` degrees of freedom at the
/// standard-normal level `z` (Wilson-Hilferty: `dof (1 - a + z sqrt(a))^3`, `a = 2 / (9
/// dof)`; at the 99.9 % level 1.3-3.0 % above the exact quantile for 4-1 degrees of
/// freedom, so the gate errs toward keeping a cycle). Pure.
pub fn chi2_quantile(dof: u16, z: f64) -> f64 {
    let k = f64::from(dof.max(1));
    let a = 2.0 / (9.0 * k);
    let c = 1.0 - a + z * libm::sqrt(a);
    k * c * c * c
}

/// One side-pair CUSUM update (Page's test), returns the new (pos, neg). Pure.
pub fn cusum_update(pos: f64, neg: f64, nu: f64, k: f64) -> (f64, f64) {
    (libm::fmax(0.0, pos + nu - k), libm::fmax(0.0, neg - nu - k))
}

/// Scalar Kalman update of a constant: returns (estimate, variance, normalised innovation).
/// Pure.
pub fn scalar_update(x: f64, p: f64, z: f64, r: f64) -> (f64, f64, f64) {
    let s = p + r;
    let k = p / s;
    (x + k * (z - x), (1.0 - k) * p, (z - x) / libm::sqrt(s))
}

/// Per-sensor power-cycle shift detector and bias estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerCycleDetector {
    cfg: BiasConfig,
    state: BiasState,
    estimate: [f64; 2],
    variance: [f64; 2],
    cusum_pos: [f64; 2],
    cusum_neg: [f64; 2],
    updates: u16,
    last_s: Option<f64>,
    observability: BiasObservability,
}

/// Full span of a raw X or Y (i16), raw units: larger residuals or corrections are invalid.
const RAW_RANGE: f64 = 65_536.0;

/// eq 5.9 X/Y variances.
fn r_bias_xy() -> [f64; 2] {
    let r = power_cycle_bias_covariance_raw(0.0);
    [r.m11, r.m22]
}

impl PowerCycleDetector {
    /// A detector; armed at boot if the configuration says so.
    pub fn new(cfg: BiasConfig) -> Result<Self, FieldError> {
        cfg.validate()?;
        let mut d = Self {
            cfg,
            state: BiasState::Calibrated,
            estimate: [0.0; 2],
            variance: [0.0; 2],
            cusum_pos: [0.0; 2],
            cusum_neg: [0.0; 2],
            updates: 0,
            last_s: None,
            observability: BiasObservability::Unobservable,
        };
        if cfg.arm_at_boot {
            d.arm();
        }
        Ok(d)
    }

    /// The configuration in force.
    pub fn config(&self) -> &BiasConfig {
        &self.cfg
    }

    /// Current state.
    pub fn state(&self) -> BiasState {
        self.state
    }

    /// Clears the CUSUM statistics without touching the estimate: the residuals' mean may
    /// step for a reason other than a power cycle (a sensitivity level change swaps the
    /// calibration table, and with it the near-field residual), so the evidence gathered
    /// before it is not evidence of a shift.
    pub fn restart_detection(&mut self) {
        self.cusum_pos = [0.0; 2];
        self.cusum_neg = [0.0; 2];
    }

    /// Resets the offset belief to the eq 5.9 prior: a new startup offset, independent of
    /// the old one.
    fn arm(&mut self) {
        self.state = BiasState::Estimating;
        self.estimate = [0.0; 2];
        self.variance = r_bias_xy();
        self.cusum_pos = [0.0; 2];
        self.cusum_neg = [0.0; 2];
        self.updates = 0;
    }

    /// The report for the current belief.
    pub fn report(&self) -> BiasReport {
        let (correction_raw, inflation_raw2) = match self.state {
            BiasState::Calibrated => ([0.0; 2], [0.0; 2]),
            BiasState::Estimating => ([0.0; 2], r_bias_xy()),
            BiasState::Converged => (self.estimate, self.variance),
        };
        let mut cusum_max = 0.0;
        for v in self.cusum_pos.iter().chain(self.cusum_neg.iter()) {
            cusum_max = libm::fmax(cusum_max, *v);
        }
        BiasReport {
            state: self.state,
            observability: self.observability,
            correction_raw,
            inflation_raw2,
            estimate_raw: self.estimate,
            estimate_sigma_raw: [libm::sqrt(self.variance[0]), libm::sqrt(self.variance[1])],
            cusum_max,
        }
    }

    /// One cycle: restart arming, drift, residual update, CUSUM test, convergence.
    pub fn step(&mut self, input: &BiasStepInput<'_>) -> BiasStep {
        let mut out = BiasStep {
            report: self.report(),
            armed: None,
            converged_now: false,
            non_finite: false,
            rejected: false,
            inconsistent: false,
        };
        if input.restart {
            self.arm();
            out.armed = Some(BiasTrigger::Restart);
        }
        out.non_finite |= !self.drift(input.now_s);
        let means = weighted_means(input.residuals);
        out.non_finite |= means.non_finite;
        out.rejected |= means.rejected;
        let applied = input.applied_correction_raw;
        let applied_ok = applied
            .iter()
            .all(|v| v.is_finite() && libm::fabs(*v) <= RAW_RANGE);
        if !applied.iter().all(|v| v.is_finite()) {
            out.non_finite = true;
        } else if !applied_ok {
            out.rejected = true;
        }
        let enough = means.count >= u16::from(self.cfg.min_residuals);
        self.observability = if input.others_pin_pose && enough {
            BiasObservability::Observable
        } else {
            BiasObservability::Unobservable
        };
        let consistent = means.consistent(self.cfg.consistency_z);
        out.inconsistent = self.observability == BiasObservability::Observable && !consistent;
        if let (BiasObservability::Observable, [Some(mx), Some(my)], true, true) =
            (self.observability, means.axes, applied_ok, consistent)
        {
            let g = self.cfg.residual_gain;
            let z = [applied[0] + mx.0 / g, applied[1] + my.0 / g];
            let r = [mx.1 / (g * g), my.1 / (g * g)];
            if self.state != BiasState::Estimating && self.cusum_alarm(&z, &r) {
                // Tested against the belief before the update, as a shift must be.
                self.arm();
                out.armed = Some(BiasTrigger::Detected);
            }
            out.converged_now = self.update(&z, &r);
        }
        // Belt and braces: a belief that is not finite is replaced by the eq 5.9 prior.
        let finite = self
            .estimate
            .iter()
            .chain(&self.variance)
            .all(|v| v.is_finite());
        if !finite {
            self.arm();
            out.non_finite = true;
        }
        out.report = self.report();
        out
    }

    /// Random-walk drift since the last step (time going backwards adds nothing); false
    /// for a non-finite time.
    fn drift(&mut self, now_s: f64) -> bool {
        if !now_s.is_finite() {
            return false;
        }
        if let Some(last) = self.last_s {
            let dt = libm::fmax(0.0, now_s - last);
            let q = self.cfg.drift_raw_per_sqrt_s * self.cfg.drift_raw_per_sqrt_s * dt;
            if self.state != BiasState::Calibrated {
                for v in &mut self.variance {
                    *v += q;
                }
            }
        }
        self.last_s = Some(now_s);
        true
    }

    /// The two-sided CUSUM per axis on the normalised innovation; true on an alarm.
    fn cusum_alarm(&mut self, z: &[f64; 2], r: &[f64; 2]) -> bool {
        let mut alarm = false;
        let axes = z
            .iter()
            .zip(r)
            .zip(self.estimate.iter().zip(&self.variance))
            .zip(self.cusum_pos.iter_mut().zip(self.cusum_neg.iter_mut()));
        for (((z, r), (x, var)), (pos, neg)) in axes {
            let nu = (z - x) / libm::sqrt(var + r);
            (*pos, *neg) = cusum_update(*pos, *neg, nu, self.cfg.cusum_k);
            alarm |= *pos > self.cfg.cusum_h || *neg > self.cfg.cusum_h;
        }
        alarm
    }

    /// The scalar Kalman update per axis (not while Calibrated); true when the estimate
    /// turned Converged.
    fn update(&mut self, z: &[f64; 2], r: &[f64; 2]) -> bool {
        if self.state != BiasState::Calibrated {
            let axes = self.estimate.iter_mut().zip(self.variance.iter_mut());
            for ((x, var), (z, r)) in axes.zip(z.iter().zip(r)) {
                let (xn, pn, _) = scalar_update(*x, *var, *z, *r);
                (*x, *var) = (xn, pn);
            }
            self.updates = self.updates.saturating_add(1);
        }
        let c = self.cfg.converged_sigma_raw * self.cfg.converged_sigma_raw;
        let converged = self.state == BiasState::Estimating
            && self.updates >= self.cfg.min_updates
            && self.variance.iter().all(|v| *v <= c);
        if converged {
            self.state = BiasState::Converged;
        }
        converged
    }
}

/// One cycle's inverse-variance weighted mean residual per axis.
struct Means {
    /// (mean, variance of the mean) per axis, when there is a weight.
    axes: [Option<(f64, f64)>; 2],
    /// Weighted scatter about the mean per axis, `sum w (r - m)^2` (chi-square with
    /// `count - 1` degrees of freedom when every beacon carries the same shift).
    scatter: [f64; 2],
    /// Residuals used.
    count: u16,
    /// A non-finite residual or sigma was discarded.
    non_finite: bool,
    /// A residual with a non-positive or out-of-range sigma was discarded.
    rejected: bool,
}

impl Means {
    /// The whole-field consistency gate: every axis's scatter within the chi-square
    /// quantile at level `z` (a single residual has no scatter and passes).
    fn consistent(&self, z: f64) -> bool {
        let limit = chi2_quantile(self.count.saturating_sub(1), z);
        self.count < 2 || self.scatter.iter().all(|s| *s <= limit)
    }
}

/// Why a residual cannot be used.
enum Unusable {
    /// A non-finite residual or sigma.
    NonFinite,
    /// A non-positive sigma, or a value beyond the raw range.
    Rejected,
}

/// A usable residual's values and weights per axis: `([dx, dy], [1/sx^2, 1/sy^2])`. Pure.
fn usable(r: &Residual) -> Result<([f64; 2], [f64; 2]), Unusable> {
    let vals = [r.dx_raw, r.dy_raw, r.sigma_x_raw, r.sigma_y_raw];
    if vals.iter().any(|v| !v.is_finite()) {
        return Err(Unusable::NonFinite);
    }
    // Raw X, Y are i16: a residual or sigma beyond the full range is not a measurement.
    let out_of_range = vals.iter().any(|v| libm::fabs(*v) > RAW_RANGE);
    if r.sigma_x_raw <= 0.0 || r.sigma_y_raw <= 0.0 || out_of_range {
        return Err(Unusable::Rejected);
    }
    let w = [
        1.0 / (r.sigma_x_raw * r.sigma_x_raw),
        1.0 / (r.sigma_y_raw * r.sigma_y_raw),
    ];
    Ok(([r.dx_raw, r.dy_raw], w))
}

fn weighted_means(residuals: &[Residual]) -> Means {
    let mut sw = [0.0; 2];
    let mut swr = [0.0; 2];
    let mut m = Means {
        axes: [None; 2],
        scatter: [0.0; 2],
        count: 0,
        non_finite: false,
        rejected: false,
    };
    for r in residuals {
        match usable(r) {
            Ok((v, w)) => {
                for ((sw, swr), (v, w)) in sw.iter_mut().zip(&mut swr).zip(v.iter().zip(&w)) {
                    *sw += w;
                    *swr += w * v;
                }
                m.count = m.count.saturating_add(1);
            }
            Err(Unusable::NonFinite) => m.non_finite = true,
            Err(Unusable::Rejected) => m.rejected = true,
        }
    }
    m.axes = [weighted_mean(sw[0], swr[0]), weighted_mean(sw[1], swr[1])];
    // Second pass about the mean (not sum w r^2 - m^2 sum w, which cancels badly when one
    // residual is thousands of raw units).
    let mean = [
        m.axes[0].map_or(0.0, |a| a.0),
        m.axes[1].map_or(0.0, |a| a.0),
    ];
    for (v, w) in residuals.iter().filter_map(|r| usable(r).ok()) {
        for ((s, mean), (v, w)) in m.scatter.iter_mut().zip(&mean).zip(v.iter().zip(&w)) {
            let d = v - mean;
            *s += w * d * d;
        }
    }
    m
}

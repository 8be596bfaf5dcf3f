//! Near-field pose feedback, section V.D and eq 6.15.
//!
//! The inverse (eqs 5.27-5.40) assumes the far field: one head `d_N`, equal range and power
//! at all four cells. Close to the sensor that leaves several degrees of error (Fig 55).
//! Given a pose, the beacon's position in the sensor N frame is known, so the detailed model
//! (eq 5.15, per-cell `d_i`, `1/r_i²`, LED profile) predicts what the sensor should report,
//! and the simplified model predicts what the inverse assumes it reports for the same
//! direction from `d_N`. Their difference
//!
//! `ΔX, ΔY = simplified_xy(r̂ from d_N) − forward_m(beacon in N)`
//!
//! added to the measurement (eq 6.15: `X̃ + ΔX`, `Ỹ + ΔY`) gives a far-field-equivalent
//! measurement, which is inverted again and solved again. At the true pose a noise-free
//! measurement is corrected exactly into the simplified model's output, so the truth is a
//! fixed point of the feedback. Eq 6.15 itself writes the corrected line of sight with the
//! pin-hole model `[X Y H]`; here the corrected raw values go through the same calibrated
//! inverse as the uncorrected ones (the pin-hole form is its first iterate, eq 5.40), which
//! keeps the Fresnel and cross-coupling calibration in the loop (see `docs/glsdc.md`).
//!
//! Generic over the scalar `T: Real` like the solver: the models run on a
//! [`ModelTable<T>`] per sensor, narrowed from the `f64` calibration table once per solve.

use crate::solver::{solve_keeping_initial_into, InitialLinearisation};
use crate::types::{Geometry, Observation, Pose, Solution, SolveStatus, SolverConfig};
use crate::{MAX_OBS, MAX_SENSORS};
use heapless::Vec;
use nalgebra::{Matrix2, Vector3};
use nav_types::Real;
use northstar_model::{
    forward_m_table, inverse_table, simplified_xy_table, CalibrationTable, InverseError,
    InverseOptions, LedEmitter, ModelError, ModelTable,
};

/// Where a beacon's LED points, for the detailed model's radiation profile (eq 3.38).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LedAxis<T: Real = f64> {
    /// Along the sensor's −Z (the CTA geometry: LEDs face straight down onto the sensor
    /// board, `LedEmitter::facing_sensor`).
    NFrameMinusZ,
    /// Straight at the sensor head (the beacon's axis points along the line of sight).
    TowardSensor,
    /// A fixed emission axis in the target frame (rotated with the pose), e.g. the
    /// target's −Z face normal.
    TargetFrame(Vector3<T>),
}

/// Why a correction could not be computed.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum FeedbackError {
    /// Sensor or beacon index out of range, or a missing calibration table.
    #[error("sensor {sensor} or beacon {beacon} is not in the geometry, or the sensor has no calibration table")]
    InvalidIndex {
        /// The sensor index.
        sensor: u8,
        /// The beacon index.
        beacon: u8,
    },
    /// Non-finite pose or measurement.
    #[error("pose or measurement is not finite")]
    NonFinite,
    /// The detailed or simplified model has no output at the predicted position.
    #[error("the sensor model has no output at the predicted beacon position: {0}")]
    Model(#[source] ModelError),
}

/// The near-field correction of one measurement (eq 6.15).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NearFieldCorrection<T: Real = f64> {
    /// `ΔX, ΔY`, raw units.
    pub delta_raw: [T; 2],
    /// `X̃ + ΔX, Ỹ + ΔY`, raw units: the far-field-equivalent measurement to invert.
    pub corrected_raw: [T; 2],
}

/// The predicted beacon position in sensor `sensor`'s N frame, metres (eqs 6.1-6.2 measured
/// from the N-frame origin `X_d`, not from the head).
fn beacon_in_sensor_m<T: Real>(
    geometry: &Geometry<T>,
    pose: &Pose<T>,
    sensor: u8,
    beacon: u8,
) -> Result<Vector3<T>, FeedbackError> {
    let mount = geometry
        .sensors
        .get(sensor as usize)
        .ok_or(FeedbackError::InvalidIndex { sensor, beacon })?;
    let r = geometry
        .target
        .beacons_m
        .get(beacon as usize)
        .ok_or(FeedbackError::InvalidIndex { sensor, beacon })?;
    let b = mount.attitude_chaser_to_sensor * (pose.beacon_in_chaser_m(r) - mount.position_m);
    if b.iter().all(|v| v.is_finite()) {
        Ok(b)
    } else {
        Err(FeedbackError::NonFinite)
    }
}

/// `ΔX, ΔY` and the corrected measurement for one observation at `pose` (section V.D,
/// eq 6.15). `table` is the calibration of the sensor at the level in force; its head
/// `d_N` is the start of the simplified model's direction.
pub fn near_field_correction<T: Real>(
    geometry: &Geometry<T>,
    pose: &Pose<T>,
    sensor: u8,
    beacon: u8,
    table: &CalibrationTable,
    xy_raw: [T; 2],
    led: LedAxis<T>,
) -> Result<NearFieldCorrection<T>, FeedbackError> {
    let model = ModelTable::new(table);
    near_field_correction_in(geometry, pose, sensor, beacon, &model, xy_raw, led)
}

/// [`near_field_correction`] with the sensor's table already in precision `T`: a caller
/// correcting many observations builds each sensor's [`ModelTable`] once, not once per
/// observation.
pub fn near_field_correction_in<T: Real>(
    geometry: &Geometry<T>,
    pose: &Pose<T>,
    sensor: u8,
    beacon: u8,
    table: &ModelTable<T>,
    xy_raw: [T; 2],
    led: LedAxis<T>,
) -> Result<NearFieldCorrection<T>, FeedbackError> {
    if !(xy_raw[0].is_finite() && xy_raw[1].is_finite()) {
        return Err(FeedbackError::NonFinite);
    }
    let b_n = beacon_in_sensor_m(geometry, pose, sensor, beacon)?;
    let from_head = b_n - table.head_position_m;
    let axis_n = match led {
        LedAxis::NFrameMinusZ => Vector3::new(T::zero(), T::zero(), -T::one()),
        LedAxis::TowardSensor => -from_head,
        LedAxis::TargetFrame(a_t) => {
            let mount = geometry
                .sensors
                .get(sensor as usize)
                .ok_or(FeedbackError::InvalidIndex { sensor, beacon })?;
            mount.attitude_chaser_to_sensor * (pose.attitude.to_dcm().transpose() * a_t)
        }
    };
    // X and Y are ratios of cell signals, independent of the LED power (eqs 5.10-5.11).
    let emitter = LedEmitter {
        power: T::one(),
        axis_n,
    };
    let detailed = forward_m_table(table, &b_n, &emitter).map_err(FeedbackError::Model)?;
    let far = simplified_xy_table(table, &from_head).map_err(FeedbackError::Model)?;
    let delta_raw = [far[0] - detailed.x, far[1] - detailed.y];
    Ok(NearFieldCorrection {
        delta_raw,
        corrected_raw: [xy_raw[0] + delta_raw[0], xy_raw[1] + delta_raw[1]],
    })
}

/// One raw measurement with its X/Y covariance (raw units², e.g. eq 5.8's upper-left
/// block, possibly inflated by eq 5.9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawObservation<T: Real = f64> {
    /// Index into [`Geometry::sensors`].
    pub sensor: u8,
    /// Index into the target's beacons.
    pub beacon: u8,
    /// Raw X, Y.
    pub xy_raw: [T; 2],
    /// 2x2 covariance of X, Y, raw units².
    pub r_xy_raw: Matrix2<T>,
}

impl<T: Real> RawObservation<T> {
    /// The same observation in precision `U`.
    pub fn convert<U: Real>(&self) -> RawObservation<U> {
        RawObservation {
            sensor: self.sensor,
            beacon: self.beacon,
            xy_raw: self.xy_raw.map(|x| U::of(x.widen())),
            r_xy_raw: self.r_xy_raw.map(|x| U::of(x.widen())),
        }
    }
}

/// Settings of [`solve_with_feedback`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeedbackConfig<T: Real = f64> {
    /// Feedback passes after the first solve (0: no feedback).
    pub passes: u8,
    /// Also correct the first solve's measurements from the initial pose (online use: the
    /// initial pose is the previous epoch's solution, as in section VI.B).
    pub correct_from_initial: bool,
    /// Relaxation of the corrections between passes, (0, 1]: `Δ ← Δ + a (Δ_new − Δ)`.
    /// Below 1 the feedback converges from poses with a 10 % range error that full
    /// corrections (a = 1) throw onto a wrong fixed point (see `docs/glsdc.md`).
    pub relaxation: T,
    /// LED axis model for the detailed forward model.
    pub led: LedAxis<T>,
    /// Options of the calibrated inverse.
    pub inverse: InverseOptions,
}

impl<T: Real> Default for FeedbackConfig<T> {
    fn default() -> Self {
        Self {
            passes: 20,
            correct_from_initial: false,
            relaxation: T::of(0.6),
            led: LedAxis::TowardSensor,
            inverse: InverseOptions::default(),
        }
    }
}

/// The result of [`solve_with_feedback`].
#[derive(Clone, Debug, PartialEq)]
pub struct FeedbackSolution<T: Real = f64> {
    /// The last solve.
    pub solution: Solution<T>,
    /// Solves performed (1 + feedback passes actually run).
    pub solves: u8,
    /// Linearisations of every line of sight over all those solves (each solve's
    /// `Solution::linearisations`), at most `SolverConfig::max_linearisations` when set.
    pub linearisations: u16,
    /// Measurements dropped in the last solve because the inverse or the correction failed.
    pub rejected: u8,
    /// The last `ΔX, ΔY` applied per raw observation (zeros where none), raw units.
    pub corrections_raw: Vec<[T; 2], MAX_OBS>,
    /// The lines of sight of the last solve (for [`crate::covariance_at`]).
    pub observations: Vec<Observation<T>, MAX_OBS>,
    /// The last solve's first linearisation, of `observations` at the pose it started from
    /// (`initial`, or a feedback pass's start): the covariance at that pose without
    /// linearising every beacon again.
    pub initial_linearisation: Option<InitialLinearisation<T>>,
}

impl<T: Real> FeedbackSolution<T> {
    /// Nothing solved yet ([`Solution::empty`], no solves): the buffer
    /// [`solve_with_feedback_into`] writes.
    pub fn empty() -> Self {
        Self {
            solution: Solution::empty(),
            solves: 0,
            linearisations: 0,
            rejected: 0,
            corrections_raw: Vec::new(),
            observations: Vec::new(),
            initial_linearisation: None,
        }
    }
}

/// Inverts the (corrected) raw observations into `out` (cleared first); failed ones are
/// dropped and counted.
fn lines_of_sight<T: Real>(
    models: &[ModelTable<T>],
    raw: &[RawObservation<T>],
    corrections: &[[T; 2]],
    opts: &InverseOptions,
    out: &mut Vec<Observation<T>, MAX_OBS>,
) -> u8 {
    out.clear();
    let mut rejected = 0u8;
    for (k, r) in raw.iter().enumerate() {
        let d = corrections.get(k).copied().unwrap_or([T::zero(); 2]);
        let Some(m) = models.get(r.sensor as usize) else {
            rejected = rejected.saturating_add(1);
            continue;
        };
        let xy = [r.xy_raw[0] + d[0], r.xy_raw[1] + d[1]];
        let los: Result<_, InverseError> = inverse_table(m, xy, &r.r_xy_raw, opts);
        match los {
            Ok(los) => {
                let obs = Observation {
                    sensor: r.sensor,
                    beacon: r.beacon,
                    los,
                };
                if out.push(obs).is_err() {
                    rejected = rejected.saturating_add(1);
                }
            }
            Err(_) => rejected = rejected.saturating_add(1),
        }
    }
    rejected
}

/// Moves `corrections` toward the corrections at `pose` by the relaxation `a` (a missing
/// old correction counts as zero): `Δ ← Δ + a (Δ_new − Δ)`.
fn relax_corrections_at<T: Real>(
    geometry: &Geometry<T>,
    models: &[ModelTable<T>],
    raw: &[RawObservation<T>],
    pose: &Pose<T>,
    feedback: &FeedbackConfig<T>,
    corrections: &mut Vec<[T; 2], MAX_OBS>,
) {
    let one = T::one();
    let a = if feedback.relaxation > T::zero() && feedback.relaxation <= one {
        feedback.relaxation
    } else {
        one
    };
    for (k, r) in raw.iter().take(MAX_OBS).enumerate() {
        let n = models
            .get(r.sensor as usize)
            .ok_or(FeedbackError::InvalidIndex {
                sensor: r.sensor,
                beacon: r.beacon,
            })
            .and_then(|m| {
                near_field_correction_in(
                    geometry,
                    pose,
                    r.sensor,
                    r.beacon,
                    m,
                    r.xy_raw,
                    feedback.led,
                )
            })
            .map(|c| c.delta_raw)
            .unwrap_or([T::zero(); 2]);
        if k >= corrections.len() {
            let _ = corrections.push([T::zero(); 2]);
        }
        if let Some(old) = corrections.get_mut(k) {
            *old = [old[0] + a * (n[0] - old[0]), old[1] + a * (n[1] - old[1])];
        }
    }
}

/// The raw observations with the corrections in force (`out.corrections_raw`) inverted
/// into `out.observations`, and one solve from `from` into `out.solution`.
fn invert_and_solve<T: Real>(
    geometry: &Geometry<T>,
    models: &[ModelTable<T>],
    raw: &[RawObservation<T>],
    from: &Pose<T>,
    config: &SolverConfig,
    inverse: &InverseOptions,
    out: &mut FeedbackSolution<T>,
) {
    out.rejected = lines_of_sight(
        models,
        raw,
        &out.corrections_raw,
        inverse,
        &mut out.observations,
    );
    solve_keeping_initial_into(
        geometry,
        &out.observations,
        from,
        config,
        &mut out.solution,
        &mut out.initial_linearisation,
    );
}

/// Inverse, GLSDC, then `passes` rounds of near-field feedback (section V.D): corrections
/// from the latest pose, re-inversion, a warm-started solve. `tables[s]` is sensor `s`'s
/// calibration at the level in force. A pass that does not converge ends the loop and its
/// result is returned (its status says why). Returns by value; the flight form is
/// [`solve_with_feedback_into`].
pub fn solve_with_feedback<T: Real>(
    geometry: &Geometry<T>,
    tables: &[CalibrationTable],
    raw: &[RawObservation<T>],
    initial: &Pose<T>,
    config: &SolverConfig,
    feedback: &FeedbackConfig<T>,
) -> FeedbackSolution<T> {
    let mut out = FeedbackSolution::empty();
    solve_with_feedback_into(geometry, tables, raw, initial, config, feedback, &mut out);
    out
}

/// [`solve_with_feedback`] writing into `out`, every field of which it sets. The
/// corrections are relaxed in place in `out.corrections_raw` and the lines of sight
/// inverted into `out.observations`, and each solve writes `out.solution`: no second
/// solution or buffer on the stack (docs/performance.md, "Stack"). A
/// `config.max_linearisations` bounds all its solves together: the passes stop once it
/// is used up.
pub fn solve_with_feedback_into<T: Real>(
    geometry: &Geometry<T>,
    tables: &[CalibrationTable],
    raw: &[RawObservation<T>],
    initial: &Pose<T>,
    config: &SolverConfig,
    feedback: &FeedbackConfig<T>,
    out: &mut FeedbackSolution<T>,
) {
    let models: Vec<ModelTable<T>, MAX_SENSORS> = tables
        .iter()
        .take(MAX_SENSORS)
        .map(ModelTable::new)
        .collect();
    out.corrections_raw.clear();
    if feedback.correct_from_initial {
        // From zero with relaxation 1: the corrections at the initial pose themselves.
        let full = FeedbackConfig {
            relaxation: T::one(),
            ..*feedback
        };
        relax_corrections_at(
            geometry,
            &models,
            raw,
            initial,
            &full,
            &mut out.corrections_raw,
        );
    }
    let inverse = &feedback.inverse;
    invert_and_solve(geometry, &models, raw, initial, config, inverse, out);
    if raw.len() > MAX_OBS {
        out.solution.status = SolveStatus::InvalidInput;
    }
    out.solves = 1;
    out.linearisations = out.solution.linearisations;
    // `max_linearisations` bounds the whole call: each pass gets what the solves before it
    // left (a budget of 0 is no budget).
    let mut budget = *config;
    for _ in 0..feedback.passes {
        if out.solution.status != SolveStatus::Converged {
            break;
        }
        if config.max_linearisations > 0 {
            let left = config.max_linearisations.saturating_sub(out.linearisations);
            if left == 0 {
                break;
            }
            budget.max_linearisations = left;
        }
        let pose = out.solution.pose;
        relax_corrections_at(
            geometry,
            &models,
            raw,
            &pose,
            feedback,
            &mut out.corrections_raw,
        );
        invert_and_solve(geometry, &models, raw, &pose, &budget, inverse, out);
        out.solves = out.solves.saturating_add(1);
        out.linearisations = out
            .linearisations
            .saturating_add(out.solution.linearisations);
    }
    // One correction per raw observation (zeros where none was computed).
    while out.corrections_raw.len() < raw.len().min(MAX_OBS) {
        let _ = out.corrections_raw.push([T::zero(); 2]);
    }
}

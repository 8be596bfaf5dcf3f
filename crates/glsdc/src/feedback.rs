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

use crate::solver::solve;
use crate::types::{Geometry, Observation, Pose, Solution, SolveStatus, SolverConfig};
use crate::{MAX_OBS, MAX_SENSORS};
use heapless::Vec;
use nalgebra::{Matrix2, Vector3};
use northstar_model::{
    forward_m_with_normals, inverse_with_normals, simplified_xy_with_normals, CalibrationTable,
    InverseError, InverseOptions, LedEmitter, ModelError,
};

/// A sensor's calibration with its cell normals (eq 5.18) worked out once per solve: the
/// model evaluates them on every call otherwise, 30 times per navigation cycle.
#[derive(Clone, Copy)]
struct SensorModel<'a> {
    table: &'a CalibrationTable,
    normals: [Vector3<f64>; 4],
}

impl<'a> SensorModel<'a> {
    fn new(table: &'a CalibrationTable) -> Self {
        Self {
            table,
            normals: table.cell_normals(),
        }
    }
}

/// Where a beacon's LED points, for the detailed model's radiation profile (eq 3.38).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LedAxis {
    /// Along the sensor's −Z (the CTA geometry: LEDs face straight down onto the sensor
    /// board, `LedEmitter::facing_sensor`).
    NFrameMinusZ,
    /// Straight at the sensor head (the beacon's axis points along the line of sight).
    TowardSensor,
    /// A fixed emission axis in the target frame (rotated with the pose), e.g. the
    /// target's −Z face normal.
    TargetFrame(Vector3<f64>),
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
pub struct NearFieldCorrection {
    /// `ΔX, ΔY`, raw units.
    pub delta_raw: [f64; 2],
    /// `X̃ + ΔX, Ỹ + ΔY`, raw units: the far-field-equivalent measurement to invert.
    pub corrected_raw: [f64; 2],
}

/// The predicted beacon position in sensor `sensor`'s N frame, metres (eqs 6.1-6.2 measured
/// from the N-frame origin `X_d`, not from the head).
fn beacon_in_sensor_m(
    geometry: &Geometry,
    pose: &Pose,
    sensor: u8,
    beacon: u8,
) -> Result<Vector3<f64>, FeedbackError> {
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
pub fn near_field_correction(
    geometry: &Geometry,
    pose: &Pose,
    sensor: u8,
    beacon: u8,
    table: &CalibrationTable,
    xy_raw: [f64; 2],
    led: LedAxis,
) -> Result<NearFieldCorrection, FeedbackError> {
    correction_with(
        geometry,
        pose,
        sensor,
        beacon,
        &SensorModel::new(table),
        xy_raw,
        led,
    )
}

fn correction_with(
    geometry: &Geometry,
    pose: &Pose,
    sensor: u8,
    beacon: u8,
    model: &SensorModel<'_>,
    xy_raw: [f64; 2],
    led: LedAxis,
) -> Result<NearFieldCorrection, FeedbackError> {
    let (table, normals) = (model.table, &model.normals);
    if !(xy_raw[0].is_finite() && xy_raw[1].is_finite()) {
        return Err(FeedbackError::NonFinite);
    }
    let b_n = beacon_in_sensor_m(geometry, pose, sensor, beacon)?;
    let from_head = b_n - table.head_position_m();
    let axis_n = match led {
        LedAxis::NFrameMinusZ => Vector3::new(0.0, 0.0, -1.0),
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
    let emitter = LedEmitter { power: 1.0, axis_n };
    let detailed =
        forward_m_with_normals(table, normals, &b_n, &emitter).map_err(FeedbackError::Model)?;
    let far =
        simplified_xy_with_normals(table, normals, &from_head).map_err(FeedbackError::Model)?;
    let delta_raw = [far[0] - detailed.x, far[1] - detailed.y];
    Ok(NearFieldCorrection {
        delta_raw,
        corrected_raw: [xy_raw[0] + delta_raw[0], xy_raw[1] + delta_raw[1]],
    })
}

/// One raw measurement with its X/Y covariance (raw units², e.g. eq 5.8's upper-left
/// block, possibly inflated by eq 5.9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawObservation {
    /// Index into [`Geometry::sensors`].
    pub sensor: u8,
    /// Index into the target's beacons.
    pub beacon: u8,
    /// Raw X, Y.
    pub xy_raw: [f64; 2],
    /// 2x2 covariance of X, Y, raw units².
    pub r_xy_raw: Matrix2<f64>,
}

/// Settings of [`solve_with_feedback`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeedbackConfig {
    /// Feedback passes after the first solve (0: no feedback).
    pub passes: u8,
    /// Also correct the first solve's measurements from the initial pose (online use: the
    /// initial pose is the previous epoch's solution, as in section VI.B).
    pub correct_from_initial: bool,
    /// Relaxation of the corrections between passes, (0, 1]: `Δ ← Δ + a (Δ_new − Δ)`.
    /// Below 1 the feedback converges from poses with a 10 % range error that full
    /// corrections (a = 1) throw onto a wrong fixed point (see `docs/glsdc.md`).
    pub relaxation: f64,
    /// LED axis model for the detailed forward model.
    pub led: LedAxis,
    /// Options of the calibrated inverse.
    pub inverse: InverseOptions,
}

impl Default for FeedbackConfig {
    fn default() -> Self {
        Self {
            passes: 20,
            correct_from_initial: false,
            relaxation: 0.6,
            led: LedAxis::TowardSensor,
            inverse: InverseOptions::default(),
        }
    }
}

/// The result of [`solve_with_feedback`].
#[derive(Clone, Debug, PartialEq)]
pub struct FeedbackSolution {
    /// The last solve.
    pub solution: Solution,
    /// Solves performed (1 + feedback passes actually run).
    pub solves: u8,
    /// Measurements dropped in the last solve because the inverse or the correction failed.
    pub rejected: u8,
    /// The last `ΔX, ΔY` applied per raw observation (zeros where none), raw units.
    pub corrections_raw: Vec<[f64; 2], MAX_OBS>,
    /// The lines of sight of the last solve (for [`crate::covariance_at`]).
    pub observations: Vec<Observation, MAX_OBS>,
}

/// Inverts the (corrected) raw observations; failed ones are dropped and counted.
fn lines_of_sight(
    models: &[SensorModel<'_>],
    raw: &[RawObservation],
    corrections: &[[f64; 2]],
    opts: &InverseOptions,
) -> (Vec<Observation, MAX_OBS>, u8) {
    let mut out = Vec::new();
    let mut rejected = 0u8;
    for (k, r) in raw.iter().enumerate() {
        let d = corrections.get(k).copied().unwrap_or([0.0; 2]);
        let Some(m) = models.get(r.sensor as usize) else {
            rejected = rejected.saturating_add(1);
            continue;
        };
        let xy = [r.xy_raw[0] + d[0], r.xy_raw[1] + d[1]];
        let los: Result<_, InverseError> =
            inverse_with_normals(m.table, &m.normals, xy, &r.r_xy_raw, opts);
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
    (out, rejected)
}

fn corrections_at(
    geometry: &Geometry,
    models: &[SensorModel<'_>],
    raw: &[RawObservation],
    pose: &Pose,
    led: LedAxis,
) -> Vec<[f64; 2], MAX_OBS> {
    let mut out = Vec::new();
    for r in raw.iter().take(MAX_OBS) {
        let d = models
            .get(r.sensor as usize)
            .ok_or(FeedbackError::InvalidIndex {
                sensor: r.sensor,
                beacon: r.beacon,
            })
            .and_then(|m| correction_with(geometry, pose, r.sensor, r.beacon, m, r.xy_raw, led))
            .map(|c| c.delta_raw)
            .unwrap_or([0.0; 2]);
        let _ = out.push(d);
    }
    out
}

/// Inverse, GLSDC, then `passes` rounds of near-field feedback (section V.D): corrections
/// from the latest pose, re-inversion, a warm-started solve. `tables[s]` is sensor `s`'s
/// calibration at the level in force. A pass that does not converge ends the loop and its
/// result is returned (its status says why).
pub fn solve_with_feedback(
    geometry: &Geometry,
    tables: &[CalibrationTable],
    raw: &[RawObservation],
    initial: &Pose,
    config: &SolverConfig,
    feedback: &FeedbackConfig,
) -> FeedbackSolution {
    let models: Vec<SensorModel<'_>, MAX_SENSORS> = tables
        .iter()
        .take(MAX_SENSORS)
        .map(SensorModel::new)
        .collect();
    let tables = models.as_slice();
    let mut corrections = if feedback.correct_from_initial {
        corrections_at(geometry, tables, raw, initial, feedback.led)
    } else {
        Vec::new()
    };
    let (mut obs, mut rejected) = lines_of_sight(tables, raw, &corrections, &feedback.inverse);
    let mut solution = solve(geometry, &obs, initial, config);
    if raw.len() > MAX_OBS {
        solution.status = SolveStatus::InvalidInput;
    }
    let mut solves = 1u8;
    for _ in 0..feedback.passes {
        if solution.status != SolveStatus::Converged {
            break;
        }
        let new = corrections_at(geometry, tables, raw, &solution.pose, feedback.led);
        let a = if feedback.relaxation > 0.0 && feedback.relaxation <= 1.0 {
            feedback.relaxation
        } else {
            1.0
        };
        let mut relaxed: Vec<[f64; 2], MAX_OBS> = Vec::new();
        for (k, n) in new.iter().enumerate() {
            let old = corrections.get(k).copied().unwrap_or([0.0; 2]);
            let _ = relaxed.push([old[0] + a * (n[0] - old[0]), old[1] + a * (n[1] - old[1])]);
        }
        corrections = relaxed;
        let (next, rej) = lines_of_sight(tables, raw, &corrections, &feedback.inverse);
        obs = next;
        rejected = rej;
        solution = solve(geometry, &obs, &solution.pose, config);
        solves = solves.saturating_add(1);
    }
    let mut corrections_raw = Vec::new();
    for k in 0..raw.len().min(MAX_OBS) {
        let _ = corrections_raw.push(corrections.get(k).copied().unwrap_or([0.0; 2]));
    }
    FeedbackSolution {
        solution,
        solves,
        rejected,
        corrections_raw,
        observations: obs,
    }
}

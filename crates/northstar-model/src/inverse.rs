//! The inverse model, eqs 5.27-5.40: raw X, Y to a unit line of sight from the sensor head
//! `d_N` with its covariance.
//!
//! Measurement equations: the simplified far-field model (eqs 5.27-5.36),
//! `X = 32768 (T r + B)_1 / (T r + B)_3`, `Y = 32768 (T r + B)_2 / (T r + B)_3`, with
//! `T = L G F S^T` (eq 5.34) and `B = L G o` (eq 5.33).
//!
//! Unknowns: eq 5.37 parameterises `r` by an elevation `theta` and azimuth `phi`, which is
//! singular on the boresight (`theta = 90 deg`, where `phi` is undefined and the Jacobian
//! of eq 5.38 loses rank). This implementation uses the gnomonic coordinates
//! `u = r_x / r_z`, `v = r_y / r_z`, `r = [u v 1] / |[u v 1]|`, which are regular over the
//! whole field of view (everything in front of the board, `r_z > 0`); the measurement
//! equations and the weighting are those of eqs 5.35-5.39.
//!
//! Solution: start from the pin-hole model (eq 5.40, H of Table XVI), freeze the King
//! factors `F` (and the set of lit cells, eq 3.9) at the current direction, iterate
//! Gauss-Newton weighted by the caller's 2x2 covariance (eq 5.39) to convergence, then
//! re-evaluate `F` and repeat (the successive re-evaluation of eq 3.32) until a pass no
//! longer moves the solution. The returned covariance is `(J^T R^-1 J)^-1` mapped from
//! `(u, v)` to an orthonormal tangent basis of the unit sphere at the solution.

use crate::calibration::CalibrationTable;
use crate::forward::{incidence_deg, lg_column, SimplifiedModel, XY_RAW_PER_MODEL};
use crate::optics::{king_derivative, king_polynomial};
use crate::pinhole;
use nalgebra::{Matrix2, Matrix3x2, Vector2, Vector3};

/// Largest angle off the boresight the inverse accepts, degrees: `90 deg - alpha` with the
/// cells tilted `alpha ~ 30 deg` (eq 3.8-3.9); beyond it a cell goes dark and the output
/// of the sensor jumps (Appendix B normals put that edge at 59.3-60.3 deg).
pub const FOV_LIMIT_DEG: f64 = 60.0;

/// Largest |X| or |Y| the sensor can report (signed 16-bit output, section IV.B).
pub const XY_LIMIT_RAW: f64 = 32768.0;

/// Largest residual (raw units) accepted at convergence. The model has two equations in two
/// unknowns, so a measurement the field of view can produce is fitted exactly; a larger
/// residual means no direction produces it.
pub const MAX_RESIDUAL_RAW: f64 = 0.5;

/// Which limit an out-of-range measurement broke.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum RangeCause {
    /// |X| or |Y| beyond the sensor's signed 16-bit output.
    #[error("X {x_raw} or Y {y_raw} raw is beyond the sensor's output of ±{XY_LIMIT_RAW} raw")]
    BeyondOutput {
        /// X, raw.
        x_raw: f64,
        /// Y, raw.
        y_raw: f64,
    },
    /// The Gauss-Newton step has no finite solution (past the fold at the edge of the field
    /// of view).
    #[error("the Gauss-Newton step has no finite solution (past the edge of the field of view)")]
    NoStep,
    /// No direction fits the measurement: the residual at convergence is too large.
    #[error("no direction fits it: residual {residual_raw} raw at convergence, at most {MAX_RESIDUAL_RAW} raw allowed")]
    Residual {
        /// The residual at convergence, raw.
        residual_raw: f64,
    },
    /// The solution lies outside the field of view.
    #[error(
        "the solution is {off_axis_deg} degrees off the boresight, at most {FOV_LIMIT_DEG} allowed"
    )]
    OutsideFieldOfView {
        /// The solution's angle from the boresight, degrees.
        off_axis_deg: f64,
    },
}

/// Why a measurement could not be inverted.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum InverseError {
    /// X, Y or the covariance contain NaN or infinity.
    #[error("measurement X, Y or its covariance is not finite")]
    NonFinite,
    /// |X| or |Y| beyond what the field of view can produce, or a solution outside
    /// [`FOV_LIMIT_DEG`].
    #[error("measurement outside the field of view: {cause}")]
    OutOfRange {
        /// The limit it broke.
        cause: RangeCause,
    },
    /// Gauss-Newton or the King re-evaluation did not converge in the allowed iterations.
    #[error("inverse did not converge in the allowed iterations and King passes")]
    NoConvergence,
    /// The covariance is not symmetric positive definite.
    #[error("measurement covariance is not symmetric positive definite")]
    SingularCovariance,
    /// The options are unusable (zero iterations, non-positive tolerance).
    #[error("inverse options unusable: iterations and King passes must be at least 1, the tolerance positive")]
    InvalidOptions,
}

/// Iteration limits of [`inverse`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseOptions {
    /// Gauss-Newton iterations per King pass.
    pub max_iterations: u8,
    /// Convergence threshold on the step, radians on the unit sphere.
    pub tolerance_rad: f64,
    /// Maximum number of King re-evaluations (passes) of the frozen scheme
    /// ([`inverse_frozen_king`]); must be at least 1. The default scheme re-evaluates the
    /// King factors at every iterate and needs one pass.
    pub king_passes: u8,
}

impl Default for InverseOptions {
    fn default() -> Self {
        Self {
            max_iterations: 12,
            tolerance_rad: 1e-9,
            king_passes: 3,
        }
    }
}

/// A line of sight from the sensor head `d_N`, N frame, with its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineOfSight {
    /// Unit vector from `d_N` toward the beacon, N frame.
    pub unit_n: Vector3<f64>,
    /// Orthonormal tangent-plane basis (two unit columns, both perpendicular to `unit_n`).
    pub tangent_basis: Matrix3x2<f64>,
    /// Covariance of the direction error in that tangent basis, rad^2.
    pub tangent_covariance: Matrix2<f64>,
    /// Gauss-Newton iterations used, summed over all passes.
    pub iterations: u8,
}

impl LineOfSight {
    /// The covariance of `unit_n` as a 3x3 matrix (rank 2), `E P E^T`.
    pub fn covariance_3x3(&self) -> nalgebra::Matrix3<f64> {
        self.tangent_basis * self.tangent_covariance * self.tangent_basis.transpose()
    }
}

/// The unit direction of gnomonic coordinates `p = (u, v)`, and `|[u v 1]|`.
#[inline]
fn direction_of(p: &Vector2<f64>) -> (Vector3<f64>, f64) {
    let w = Vector3::new(p.x, p.y, 1.0);
    let n = w.norm();
    (w / n, n)
}

/// Angle between two unit vectors, radians (accurate for small angles).
#[inline]
fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    libm::atan2(a.cross(b).norm(), a.dot(b))
}

/// Checks and inverts the caller's 2x2 covariance.
fn weight_matrix(r: &Matrix2<f64>) -> Result<Matrix2<f64>, InverseError> {
    if !r.iter().all(|v| v.is_finite()) {
        return Err(InverseError::NonFinite);
    }
    let (a, b, c, d) = (r[(0, 0)], r[(0, 1)], r[(1, 0)], r[(1, 1)]);
    let scale = libm::fabs(b) + libm::fabs(c);
    if libm::fabs(b - c) > 1e-9 * scale || !(a > 0.0 && d > 0.0) {
        return Err(InverseError::SingularCovariance);
    }
    let det = a * d - b * c;
    if !(det > 1e-12 * a * d) {
        return Err(InverseError::SingularCovariance);
    }
    let w = Matrix2::new(d, -b, -c, a) / det;
    if w.iter().all(|v| v.is_finite()) {
        Ok(w)
    } else {
        Err(InverseError::SingularCovariance)
    }
}

/// Everything about the table the iteration needs, evaluated once per call.
struct Cells {
    normals: [Vector3<f64>; 4],
    /// Columns of `L G` (eqs 5.31-5.32).
    columns: [Vector3<f64>; 4],
}

impl Cells {
    fn new(table: &CalibrationTable, normals: &[Vector3<f64>; 4]) -> Self {
        let normals = *normals;
        let columns = core::array::from_fn(|i| lg_column(table, i));
        Self { normals, columns }
    }
}

/// Predicted raw X, Y at `p` and their Jacobian with respect to `(u, v)` of the full
/// simplified model (eqs 5.30-5.36), the King factors `F` evaluated at `p` itself and their
/// derivative included (eq 3.13 differentiated; `theta_i` in degrees).
fn predict_king_aware(
    table: &CalibrationTable,
    cells: &Cells,
    p: &Vector2<f64>,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let (r, n) = direction_of(p);
    let dr_du = (Vector3::x() - r * r.x) / n;
    let dr_dv = (Vector3::y() - r * r.y) / n;
    let mut b = Vector3::zeros();
    let mut db_du = Vector3::zeros();
    let mut db_dv = Vector3::zeros();
    for (normal, col) in cells.normals.iter().zip(cells.columns.iter()) {
        let c = normal.dot(&r);
        if !(c > 0.0) {
            continue; // eq 3.9
        }
        let theta_deg = incidence_deg(c);
        let f = king_polynomial(&table.beta, theta_deg);
        // d theta_deg / d c = -(180 / pi) / sin(theta); zero at the cusp theta = 0, where
        // the derivative's direction is undefined but its size stays bounded.
        let sin_t = libm::sqrt((1.0 - c * c).max(0.0));
        let dtheta_dc = if sin_t > 1e-12 {
            -(180.0 / core::f64::consts::PI) / sin_t
        } else {
            0.0
        };
        let dfc_dc = f + c * king_derivative(&table.beta, theta_deg) * dtheta_dc;
        b += col * (f * c + table.o);
        db_du += col * (dfc_dc * normal.dot(&dr_du));
        db_dv += col * (dfc_dc * normal.dot(&dr_dv));
    }
    ratios(&b, &db_du, &db_dv)
}

/// Predicted raw X, Y at `p` and the Jacobian with respect to `(u, v)` with `F` frozen in
/// `model` (the literal scheme of section V.B.3, eqs 5.35-5.38).
fn predict_frozen(
    model: &SimplifiedModel,
    p: &Vector2<f64>,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let (r, n) = direction_of(p);
    let dr_du = (Vector3::x() - r * r.x) / n;
    let dr_dv = (Vector3::y() - r * r.y) / n;
    ratios(&model.b_ns(&r), &(model.t * dr_du), &(model.t * dr_dv))
}

/// Eqs 5.35-5.36 and their partials (eq 5.38) from `b^NS` and its derivatives.
fn ratios(
    b: &Vector3<f64>,
    db_du: &Vector3<f64>,
    db_dv: &Vector3<f64>,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    if !(b.z > 0.0) {
        return None;
    }
    let c = XY_RAW_PER_MODEL;
    let pred = Vector2::new(c * b.x / b.z, c * b.y / b.z);
    let q = |num: f64, dnum: f64, dden: f64| c * (dnum * b.z - num * dden) / (b.z * b.z);
    let jac = Matrix2::new(
        q(b.x, db_du.x, db_du.z),
        q(b.x, db_dv.x, db_dv.z),
        q(b.y, db_du.y, db_du.z),
        q(b.y, db_dv.y, db_dv.z),
    );
    (pred.iter().chain(jac.iter()).all(|v| v.is_finite())).then_some((pred, jac))
}

/// How the King factors enter the iteration.
#[derive(Clone, Copy, PartialEq)]
enum KingScheme {
    /// `F` and its derivative evaluated at every iterate (quadratic convergence).
    Aware,
    /// `F` frozen during a pass and re-evaluated between passes (section V.B.3 literally).
    Frozen,
}

/// Inverse, eqs 5.35-5.40: raw X, Y to a unit line of sight from `d_N` (N frame) with its
/// tangent-plane covariance; `r_xy_raw` is the measurement covariance in raw units^2 (e.g.
/// the upper-left block of eq 5.8, possibly plus `R_bias` of eq 5.9). Never panics and
/// never returns NaN: every failure is an [`InverseError`].
///
/// The King factors are re-evaluated at every Gauss-Newton iterate and their derivative is
/// part of the Jacobian, so the iteration solves the same equations as the dissertation's
/// frozen-`F` passes ([`inverse_frozen_king`]) but converges quadratically in one pass,
/// which ends when a step is below `tolerance_rad` (`king_passes` bounds the frozen
/// scheme's passes only); the residual at the solution must then be below
/// [`MAX_RESIDUAL_RAW`].
pub fn inverse(
    table: &CalibrationTable,
    xy_raw: [f64; 2],
    r_xy_raw: &Matrix2<f64>,
    opts: &InverseOptions,
) -> Result<LineOfSight, InverseError> {
    inverse_with_normals(table, &table.cell_normals(), xy_raw, r_xy_raw, opts)
}

/// [`inverse`] with the cell normals of eq 5.18 already evaluated (`table.cell_normals()`):
/// for callers that invert many measurements with one table (the normals cost about a
/// tenth of an inversion). Same result, bit for bit, as [`inverse`] when
/// `normals == table.cell_normals()`.
pub fn inverse_with_normals(
    table: &CalibrationTable,
    normals: &[Vector3<f64>; 4],
    xy_raw: [f64; 2],
    r_xy_raw: &Matrix2<f64>,
    opts: &InverseOptions,
) -> Result<LineOfSight, InverseError> {
    solve(table, normals, xy_raw, r_xy_raw, opts, KingScheme::Aware)
}

/// The inverse exactly as section V.B.3 describes it: `F` frozen during each Gauss-Newton
/// pass and re-evaluated between passes. It converges to the same solution as [`inverse`]
/// but only linearly (each pass shrinks the error by a factor of roughly 0.5 off-axis), so
/// it needs far more passes; kept as the reference the fast scheme is tested against.
pub fn inverse_frozen_king(
    table: &CalibrationTable,
    xy_raw: [f64; 2],
    r_xy_raw: &Matrix2<f64>,
    opts: &InverseOptions,
) -> Result<LineOfSight, InverseError> {
    solve(
        table,
        &table.cell_normals(),
        xy_raw,
        r_xy_raw,
        opts,
        KingScheme::Frozen,
    )
}

/// Predicted raw X, Y at a gnomonic point `(u, v)` and their Jacobian with respect to it.
type Prediction = (Vector2<f64>, Matrix2<f64>);

/// The weighted least-squares objective of eq 5.39: the measurement and its weight.
struct Objective {
    meas: Vector2<f64>,
    w: Matrix2<f64>,
}

impl Objective {
    /// `(z - h)^T W (z - h)` for the prediction `h`.
    fn cost(&self, pred: &Vector2<f64>) -> f64 {
        let dy = self.meas - pred;
        (dy.transpose() * self.w * dy).x
    }
}

/// The measurement as a vector once it is finite, within the sensor's output range and
/// the options are usable.
fn checked_measurement(
    xy_raw: [f64; 2],
    opts: &InverseOptions,
) -> Result<Vector2<f64>, InverseError> {
    let [x, y] = xy_raw;
    if !(x.is_finite() && y.is_finite()) {
        return Err(InverseError::NonFinite);
    }
    if libm::fabs(x) > XY_LIMIT_RAW || libm::fabs(y) > XY_LIMIT_RAW {
        return Err(InverseError::OutOfRange {
            cause: RangeCause::BeyondOutput { x_raw: x, y_raw: y },
        });
    }
    if opts.max_iterations == 0 || opts.king_passes == 0 || !(opts.tolerance_rad > 0.0) {
        return Err(InverseError::InvalidOptions);
    }
    Ok(Vector2::new(x, y))
}

fn solve(
    table: &CalibrationTable,
    normals: &[Vector3<f64>; 4],
    xy_raw: [f64; 2],
    r_xy_raw: &Matrix2<f64>,
    opts: &InverseOptions,
    scheme: KingScheme,
) -> Result<LineOfSight, InverseError> {
    let meas = checked_measurement(xy_raw, opts)?;
    let objective = Objective {
        meas,
        w: weight_matrix(r_xy_raw)?,
    };
    // Eq 5.40 in gnomonic form: r0 ~ [X Y H], so (u, v) = (X, Y) / H.
    let h = pinhole::h_for(table.level);
    let mut p = meas / h;
    let max_tan = libm::tan(FOV_LIMIT_DEG.to_radians() + 0.2);
    let cells = Cells::new(table, normals);
    let mut iterations: u32 = 0;
    let mut converged = false;
    // With the King-aware scheme, the prediction and Jacobian at the current `p` (a pure
    // function of `p`): carried into the next pass and to the final check instead of being
    // evaluated again at the same point (same bits, two model evaluations fewer per call).
    let mut aware_at_p: Option<Prediction> = None;
    for _pass in 0..opts.king_passes {
        let (pass_start, _) = direction_of(&p);
        // Only the frozen scheme uses the frozen model.
        let frozen = (scheme == KingScheme::Frozen)
            .then(|| SimplifiedModel::at_with_normals(table, &cells.normals, &pass_start));
        let predict = |q: &Vector2<f64>| match &frozen {
            Some(model) => predict_frozen(model, q),
            None => predict_king_aware(table, &cells, q),
        };
        let at_p = match aware_at_p {
            Some(at_p) => at_p,
            None => predict(&p).ok_or(InverseError::NoConvergence)?,
        };
        let search = LineSearch {
            objective: &objective,
            predict: &predict,
            max_tan,
        };
        let at_end;
        (p, at_end) = search.gauss_newton_pass(p, at_p, opts, &mut iterations)?;
        if scheme == KingScheme::Aware {
            // at_end is predict(p) here: every accepted step moved both together.
            aware_at_p = Some(at_end);
            // F was evaluated at every iterate, so it is current at p: a further pass would
            // take one more step of about the square of the last (quadratic convergence),
            // far below the tolerance, and confirm nothing the residual check below does
            // not. One model evaluation fewer per call.
            converged = true;
            break;
        }
        let (pass_end, _) = direction_of(&p);
        // The pass started where F was last evaluated; if it did not move, F is current.
        if angle_between(&pass_start, &pass_end) < opts.tolerance_rad {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(InverseError::NoConvergence);
    }
    // Final residual and Jacobian with F at the solution: an unreachable measurement
    // leaves a residual.
    let (pred, jac) = match aware_at_p {
        Some(at_p) => at_p,
        None => predict_king_aware(table, &cells, &p).ok_or(InverseError::NoConvergence)?,
    };
    line_of_sight(&objective, &p, &pred, &jac, iterations)
}

/// One pass of Gauss-Newton with a backtracking line search on a fixed prediction model.
struct LineSearch<'a, P> {
    objective: &'a Objective,
    predict: &'a P,
    /// Largest `|(u, v)|` a trial point may have (the field of view plus a margin).
    max_tan: f64,
}

impl<P: Fn(&Vector2<f64>) -> Option<Prediction>> LineSearch<'_, P> {
    /// Gauss-Newton steps (eq 5.39) from `p`, whose prediction is `at_p`, until a step
    /// turns the line of sight by less than the tolerance or the search stalls at a minimum
    /// of the residual. Returns the last point and its prediction; counts the iterations.
    fn gauss_newton_pass(
        &self,
        mut p: Vector2<f64>,
        at_p: Prediction,
        opts: &InverseOptions,
        iterations: &mut u32,
    ) -> Result<(Vector2<f64>, Prediction), InverseError> {
        let (mut pred, mut jac) = at_p;
        let mut cost = self.objective.cost(&pred);
        for _ in 0..opts.max_iterations {
            *iterations += 1;
            let jt_w = jac.transpose() * self.objective.w;
            let step = (jt_w * jac)
                .try_inverse()
                .map(|n_inv| n_inv * (jt_w * (self.objective.meas - pred)))
                .filter(|s| s.iter().all(|v| v.is_finite()))
                .ok_or(InverseError::OutOfRange {
                    cause: RangeCause::NoStep,
                })?;
            // Trust region: never jump more than one unit of gnomonic coordinate at once.
            let len = step.norm();
            let step = if len > 1.0 { step / len } else { step };
            let Some((q, (pr, jc), c)) = self.backtrack(&p, &step, cost) else {
                return Ok((p, (pred, jac))); // stalled at a minimum of the residual
            };
            let (before, _) = direction_of(&p);
            let (after, _) = direction_of(&q);
            (p, pred, jac, cost) = (q, pr, jc, c);
            if angle_between(&before, &after) < opts.tolerance_rad {
                return Ok((p, (pred, jac)));
            }
        }
        Err(InverseError::NoConvergence)
    }

    /// Backtracking line search (eq 5.39 steps, halved until the weighted residual does
    /// not grow). Past the fold at the edge of the field of view (the "backtracking" of
    /// section V.B.2) no step helps: the search stalls there (`None`) and the residual test
    /// at the end reports the measurement as out of range.
    fn backtrack(
        &self,
        p: &Vector2<f64>,
        step: &Vector2<f64>,
        cost: f64,
    ) -> Option<(Vector2<f64>, Prediction, f64)> {
        let mut scale = 1.0;
        for _ in 0..12 {
            let q = p + step * scale;
            if q.norm() <= self.max_tan {
                if let Some((pr, jc)) = (self.predict)(&q) {
                    let c = self.objective.cost(&pr);
                    if c <= cost {
                        return Some((q, (pr, jc), c));
                    }
                }
            }
            scale *= 0.5;
        }
        None
    }
}

/// The converged point `p` as a line of sight: its residual and field-of-view checks, and
/// the covariance `(J^T W J)^-1` in `(u, v)` mapped to the tangent plane by `d r / d(u, v)`.
fn line_of_sight(
    objective: &Objective,
    p: &Vector2<f64>,
    pred: &Vector2<f64>,
    jac: &Matrix2<f64>,
    iterations: u32,
) -> Result<LineOfSight, InverseError> {
    let (r, n) = direction_of(p);
    let residual_raw = (objective.meas - pred).norm();
    if residual_raw > MAX_RESIDUAL_RAW {
        return Err(InverseError::OutOfRange {
            cause: RangeCause::Residual { residual_raw },
        });
    }
    let off_axis = angle_between(&r, &Vector3::z());
    if off_axis > FOV_LIMIT_DEG.to_radians() {
        return Err(InverseError::OutOfRange {
            cause: RangeCause::OutsideFieldOfView {
                off_axis_deg: off_axis.to_degrees(),
            },
        });
    }
    let p_uv = (jac.transpose() * objective.w * jac)
        .try_inverse()
        .ok_or(InverseError::NoConvergence)?;
    let dr_du = (Vector3::x() - r * r.x) / n;
    let dr_dv = (Vector3::y() - r * r.y) / n;
    let e1 = dr_du.normalize();
    let e2 = r.cross(&e1);
    let basis = Matrix3x2::from_columns(&[e1, e2]);
    let dr_dp = Matrix3x2::from_columns(&[dr_du, dr_dv]);
    let m: Matrix2<f64> = basis.transpose() * dr_dp;
    let cov = m * p_uv * m.transpose();
    let cov = (cov + cov.transpose()) * 0.5;
    let ok = r
        .iter()
        .chain(basis.iter())
        .chain(cov.iter())
        .all(|v| v.is_finite());
    if !ok {
        return Err(InverseError::NoConvergence);
    }
    Ok(LineOfSight {
        unit_n: r,
        tangent_basis: basis,
        tangent_covariance: cov,
        // More than 255 iterations reports as 255: the field counts effort, not identity.
        iterations: u8::try_from(iterations).unwrap_or(u8::MAX),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{forward_in, simplified_xy, LedEmitter};
    use nav_types::SensitivityLevel;
    use std::string::ToString;

    #[test]
    fn inverse_with_precomputed_normals_is_bit_identical() {
        let r = Matrix2::new(40.0, 3.0, 3.0, 55.0);
        let opts = InverseOptions::default();
        let mut solved = 0;
        for level in SensitivityLevel::ALL {
            let t = CalibrationTable::appendix_b(level);
            let normals = t.cell_normals();
            for k in 0..60 {
                let a = k as f64 * 0.11;
                let xy = [9000.0 * libm::sin(a), 7000.0 * libm::cos(1.7 * a)];
                let want = inverse(&t, xy, &r, &opts);
                let got = inverse_with_normals(&t, &normals, xy, &r, &opts);
                // No NaN is ever returned, so equality of every f64 is equality of bits
                // (up to the sign of zero).
                assert_eq!(want, got, "level {level:?} xy {xy:?}");
                solved += usize::from(want.is_ok());
            }
        }
        assert!(solved > 200, "{solved}");
    }

    fn dir(theta_deg: f64, az_deg: f64) -> Vector3<f64> {
        let (t, a) = (theta_deg.to_radians(), az_deg.to_radians());
        Vector3::new(
            libm::sin(t) * libm::cos(a),
            libm::sin(t) * libm::sin(a),
            libm::cos(t),
        )
    }

    fn r_unit() -> Matrix2<f64> {
        Matrix2::identity() * 100.0
    }

    #[test]
    fn simplified_round_trip_is_exact_over_the_fov_including_boresight() {
        for level in SensitivityLevel::ALL {
            let t = CalibrationTable::appendix_b(level);
            for theta in [0.0, 0.001, 1.0, 10.0, 25.0, 40.0, 50.0, 55.0] {
                for az in (0..360).step_by(30) {
                    let u = dir(theta, f64::from(az));
                    let xy = simplified_xy(&t, &u).unwrap();
                    let los = inverse(&t, xy, &r_unit(), &InverseOptions::default())
                        .unwrap_or_else(|e| panic!("{level:?} {theta} {az}: {e}"));
                    let err_deg = angle_between(&los.unit_n, &u).to_degrees();
                    assert!(err_deg < 1e-6, "{level:?} {theta} {az}: {err_deg}");
                }
            }
        }
    }

    #[test]
    fn far_field_detailed_round_trip_within_0p01_deg() {
        // The near-field error of the simplified inverse decays as 1/range (docs/model.md):
        // about 270 deg / (range in D) at the edge of the field of view, so 0.01 deg needs
        // about 30,000 D. Test at 100,000 D (D = 0.3 in, section III.C).
        let range_in = 1.0e5 * 0.3;
        for level in SensitivityLevel::ALL {
            let t = CalibrationTable::appendix_b(level);
            let mut worst: f64 = 0.0;
            for theta in [0.0, 5.0, 15.0, 30.0, 45.0, 55.0] {
                for az in (0..360).step_by(45) {
                    let u = dir(theta, f64::from(az));
                    let b = t.head_position_in() + u * range_in;
                    let raw = forward_in(&t, &b, &LedEmitter::facing_sensor(1.0)).unwrap();
                    let los =
                        inverse(&t, [raw.x, raw.y], &r_unit(), &InverseOptions::default()).unwrap();
                    worst = worst.max(angle_between(&los.unit_n, &u).to_degrees());
                }
            }
            assert!(worst < 0.01, "{level:?}: {worst}");
        }
    }

    #[test]
    fn bad_measurements_are_errors_not_nan() {
        let t = CalibrationTable::appendix_b(SensitivityLevel::L1);
        let o = InverseOptions::default();
        assert_eq!(
            inverse(&t, [f64::NAN, 0.0], &r_unit(), &o),
            Err(InverseError::NonFinite)
        );
        let e = inverse(&t, [40000.0, 0.0], &r_unit(), &o).unwrap_err();
        assert_eq!(
            e,
            InverseError::OutOfRange {
                cause: RangeCause::BeyondOutput {
                    x_raw: 40000.0,
                    y_raw: 0.0
                }
            }
        );
        assert_eq!(
            e.to_string(),
            "measurement outside the field of view: X 40000 or Y 0 raw is beyond the sensor's output of ±32768 raw"
        );
        assert_eq!(
            inverse(&t, [0.0, 0.0], &Matrix2::zeros(), &o),
            Err(InverseError::SingularCovariance)
        );
        assert_eq!(
            inverse(&t, [0.0, 0.0], &Matrix2::new(1.0, 2.0, 2.0, 1.0), &o),
            Err(InverseError::SingularCovariance)
        );
        // Beyond what the field of view produces (~21,500 at 60 deg).
        assert!(matches!(
            inverse(&t, [30000.0, 30000.0], &r_unit(), &o),
            Err(InverseError::OutOfRange { .. })
        ));
        let few = InverseOptions {
            max_iterations: 1,
            king_passes: 1,
            ..o
        };
        assert_eq!(
            inverse(&t, [15000.0, 3000.0], &r_unit(), &few),
            Err(InverseError::NoConvergence)
        );
    }
}

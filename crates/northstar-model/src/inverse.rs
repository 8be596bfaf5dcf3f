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
//!
//! Written once over the scalar `T: Real` ([`inverse_table`], from a [`ModelTable<T>`]):
//! the flight cycle runs it in single precision. The step tolerance is floored at a few
//! units of the precision's resolution, below which a step cannot be told from rounding
//! (for `f64` the floor is far under the default tolerance, so nothing changes there).

use crate::calibration::CalibrationTable;
use crate::forward::{incidence_deg, lg_column, SimplifiedModel, XY_RAW_PER_MODEL};
use crate::model_table::ModelTable;
use crate::optics::{king_derivative, king_polynomial};
use nalgebra::{Matrix2, Matrix3x2, Vector2, Vector3};
use nav_types::{fpu_norm, fpu_normalize, Real};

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

/// Units of a precision's resolution (`T::default_epsilon()`) below which a step of the
/// iteration is rounding, not progress: the floor of the step tolerance. A unit vector's
/// components carry about one unit each, so the angle between two successive iterates
/// cannot resolve less than a few.
const RESOLUTION_STEPS: f64 = 8.0;

/// The step tolerance in precision `T`: the configured one, floored at the precision's
/// resolution (1.8e-15 rad for `f64`, 9.5e-7 rad for `f32`: 0.2 arcsec, 1/5000 of the
/// case study's 0.3 deg noise).
fn step_tolerance<T: Real>(opts: &InverseOptions) -> T {
    T::of(opts.tolerance_rad).max(T::default_epsilon() * T::of(RESOLUTION_STEPS))
}

/// A line of sight from the sensor head `d_N`, N frame, with its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineOfSight<T: Real = f64> {
    /// Unit vector from `d_N` toward the beacon, N frame.
    pub unit_n: Vector3<T>,
    /// Orthonormal tangent-plane basis (two unit columns, both perpendicular to `unit_n`).
    pub tangent_basis: Matrix3x2<T>,
    /// Covariance of the direction error in that tangent basis, rad^2.
    pub tangent_covariance: Matrix2<T>,
    /// Gauss-Newton iterations used, summed over all passes.
    pub iterations: u8,
}

impl<T: Real> LineOfSight<T> {
    /// The covariance of `unit_n` as a 3x3 matrix (rank 2), `E P E^T`.
    pub fn covariance_3x3(&self) -> nalgebra::Matrix3<T> {
        self.tangent_basis * self.tangent_covariance * self.tangent_basis.transpose()
    }

    /// The same line of sight in precision `U` (each number rounded to nearest).
    pub fn convert<U: Real>(&self) -> LineOfSight<U> {
        let c = |x: &T| U::of(x.widen());
        LineOfSight {
            unit_n: self.unit_n.map(|x| c(&x)),
            tangent_basis: self.tangent_basis.map(|x| c(&x)),
            tangent_covariance: self.tangent_covariance.map(|x| c(&x)),
            iterations: self.iterations,
        }
    }
}

/// The unit direction of gnomonic coordinates `p = (u, v)`, and `|[u v 1]|`.
#[inline]
fn direction_of<T: Real>(p: &Vector2<T>) -> (Vector3<T>, T) {
    fpu_normalize(&Vector3::new(p.x, p.y, T::one()))
}

/// Angle between two unit vectors, radians (accurate for small angles).
#[inline]
fn angle_between<T: Real>(a: &Vector3<T>, b: &Vector3<T>) -> T {
    fpu_norm(&a.cross(b)).portable_atan2(a.dot(b))
}

/// Checks and inverts the caller's 2x2 covariance.
fn weight_matrix<T: Real>(r: &Matrix2<T>) -> Result<Matrix2<T>, InverseError> {
    if !r.iter().all(|v| v.is_finite()) {
        return Err(InverseError::NonFinite);
    }
    let zero = T::zero();
    let (a, b, c, d) = (r[(0, 0)], r[(0, 1)], r[(1, 0)], r[(1, 1)]);
    let scale = b.abs() + c.abs();
    if (b - c).abs() > T::of(1e-9) * scale || !(a > zero && d > zero) {
        return Err(InverseError::SingularCovariance);
    }
    let det = a * d - b * c;
    if !(det > T::of(1e-12) * a * d) {
        return Err(InverseError::SingularCovariance);
    }
    let w = Matrix2::new(d, -b, -c, a) / det;
    if w.iter().all(|v| v.is_finite()) {
        Ok(w)
    } else {
        Err(InverseError::SingularCovariance)
    }
}

/// The columns of `L G` (eqs 5.31-5.32), evaluated once per call.
struct Cells<T: Real> {
    columns: [Vector3<T>; 4],
}

impl<T: Real> Cells<T> {
    fn new(table: &ModelTable<T>) -> Self {
        Self {
            columns: core::array::from_fn(|i| lg_column(table, i)),
        }
    }
}

/// `d r / du` and `d r / dv` of the gnomonic direction `r` of norm factor `n`.
#[inline]
fn direction_partials<T: Real>(r: &Vector3<T>, n: T) -> (Vector3<T>, Vector3<T>) {
    ((Vector3::x() - r * r.x) / n, (Vector3::y() - r * r.y) / n)
}

/// Predicted raw X, Y at `p` and their Jacobian with respect to `(u, v)` of the full
/// simplified model (eqs 5.30-5.36), the King factors `F` evaluated at `p` itself and their
/// derivative included (eq 3.13 differentiated; `theta_i` in degrees).
fn predict_king_aware<T: Real>(
    table: &ModelTable<T>,
    cells: &Cells<T>,
    p: &Vector2<T>,
) -> Option<Prediction<T>> {
    let (r, n) = direction_of(p);
    let (dr_du, dr_dv) = direction_partials(&r, n);
    let zero = T::zero();
    let mut b = Vector3::zeros();
    let mut db_du = Vector3::zeros();
    let mut db_dv = Vector3::zeros();
    // d theta_deg / d c = -(180 / pi) / sin(theta).
    let deg_per_rad = T::of(180.0 / core::f64::consts::PI);
    for (normal, col) in table.normals.iter().zip(cells.columns.iter()) {
        let c = normal.dot(&r);
        if !(c > zero) {
            continue; // eq 3.9
        }
        let theta_deg = incidence_deg(c);
        let f = king_polynomial(&table.beta, theta_deg);
        // Zero at the cusp theta = 0, where the derivative's direction is undefined but its
        // size stays bounded.
        let sin_t = (T::one() - c * c).max(zero).fpu_sqrt();
        let dtheta_dc = if sin_t > T::of(1e-12) {
            -deg_per_rad / sin_t
        } else {
            zero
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
fn predict_frozen<T: Real>(model: &SimplifiedModel<T>, p: &Vector2<T>) -> Option<Prediction<T>> {
    let (r, n) = direction_of(p);
    let (dr_du, dr_dv) = direction_partials(&r, n);
    ratios(&model.b_ns(&r), &(model.t * dr_du), &(model.t * dr_dv))
}

/// Eqs 5.35-5.36 and their partials (eq 5.38) from `b^NS` and its derivatives.
fn ratios<T: Real>(
    b: &Vector3<T>,
    db_du: &Vector3<T>,
    db_dv: &Vector3<T>,
) -> Option<Prediction<T>> {
    if !(b.z > T::zero()) {
        return None;
    }
    let c = T::of(XY_RAW_PER_MODEL);
    let pred = Vector2::new(c * b.x / b.z, c * b.y / b.z);
    let q = |num: T, dnum: T, dden: T| c * (dnum * b.z - num * dden) / (b.z * b.z);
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
    inverse_table(
        &ModelTable::with_normals(table, normals),
        xy_raw,
        r_xy_raw,
        opts,
    )
}

/// [`inverse`] in precision `T`, from a [`ModelTable`] (the flight cycle's entry: one
/// table per sensor per solve, every measurement inverted with it).
pub fn inverse_table<T: Real>(
    table: &ModelTable<T>,
    xy_raw: [T; 2],
    r_xy_raw: &Matrix2<T>,
    opts: &InverseOptions,
) -> Result<LineOfSight<T>, InverseError> {
    solve(table, xy_raw, r_xy_raw, opts, KingScheme::Aware)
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
        &ModelTable::new(table),
        xy_raw,
        r_xy_raw,
        opts,
        KingScheme::Frozen,
    )
}

/// Predicted raw X, Y at a gnomonic point `(u, v)` and their Jacobian with respect to it.
type Prediction<T> = (Vector2<T>, Matrix2<T>);

/// The weighted least-squares objective of eq 5.39: the measurement and its weight.
struct Objective<T: Real> {
    meas: Vector2<T>,
    w: Matrix2<T>,
}

impl<T: Real> Objective<T> {
    /// `(z - h)^T W (z - h)` for the prediction `h`.
    fn cost(&self, pred: &Vector2<T>) -> T {
        let dy = self.meas - pred;
        (dy.transpose() * self.w * dy).x
    }
}

/// The measurement as a vector once it is finite, within the sensor's output range and
/// the options are usable.
fn checked_measurement<T: Real>(
    xy_raw: [T; 2],
    opts: &InverseOptions,
) -> Result<Vector2<T>, InverseError> {
    let [x, y] = xy_raw;
    if !(x.is_finite() && y.is_finite()) {
        return Err(InverseError::NonFinite);
    }
    let limit = T::of(XY_LIMIT_RAW);
    if x.abs() > limit || y.abs() > limit {
        return Err(InverseError::OutOfRange {
            cause: RangeCause::BeyondOutput {
                x_raw: x.widen(),
                y_raw: y.widen(),
            },
        });
    }
    if opts.max_iterations == 0 || opts.king_passes == 0 || !(opts.tolerance_rad > 0.0) {
        return Err(InverseError::InvalidOptions);
    }
    Ok(Vector2::new(x, y))
}

fn solve<T: Real>(
    table: &ModelTable<T>,
    xy_raw: [T; 2],
    r_xy_raw: &Matrix2<T>,
    opts: &InverseOptions,
    scheme: KingScheme,
) -> Result<LineOfSight<T>, InverseError> {
    let meas = checked_measurement(xy_raw, opts)?;
    let objective = Objective {
        meas,
        w: weight_matrix(r_xy_raw)?,
    };
    let tolerance = step_tolerance::<T>(opts);
    // Eq 5.40 in gnomonic form: r0 ~ [X Y H], so (u, v) = (X, Y) / H.
    let mut p = meas / table.pinhole_h;
    let max_tan = (T::of(FOV_LIMIT_DEG).to_rad() + T::of(0.2)).portable_tan();
    let cells = Cells::new(table);
    let mut iterations: u32 = 0;
    let mut converged = false;
    // With the King-aware scheme, the prediction and Jacobian at the current `p` (a pure
    // function of `p`): carried into the next pass and to the final check instead of being
    // evaluated again at the same point (same bits, two model evaluations fewer per call).
    let mut aware_at_p: Option<Prediction<T>> = None;
    for _pass in 0..opts.king_passes {
        let (pass_start, _) = direction_of(&p);
        // Only the frozen scheme uses the frozen model.
        let frozen =
            (scheme == KingScheme::Frozen).then(|| SimplifiedModel::at_table(table, &pass_start));
        let predict = |q: &Vector2<T>| match &frozen {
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
            tolerance,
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
        if angle_between(&pass_start, &pass_end) < tolerance {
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
struct LineSearch<'a, T: Real, P> {
    objective: &'a Objective<T>,
    predict: &'a P,
    /// Largest `|(u, v)|` a trial point may have (the field of view plus a margin).
    max_tan: T,
    /// The step tolerance ([`step_tolerance`]).
    tolerance: T,
}

impl<T: Real, P: Fn(&Vector2<T>) -> Option<Prediction<T>>> LineSearch<'_, T, P> {
    /// Gauss-Newton steps (eq 5.39) from `p`, whose prediction is `at_p`, until a step
    /// turns the line of sight by less than the tolerance or the search stalls at a minimum
    /// of the residual. Returns the last point and its prediction; counts the iterations.
    fn gauss_newton_pass(
        &self,
        mut p: Vector2<T>,
        at_p: Prediction<T>,
        opts: &InverseOptions,
        iterations: &mut u32,
    ) -> Result<(Vector2<T>, Prediction<T>), InverseError> {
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
            let len = fpu_norm(&step);
            let step = if len > T::one() { step / len } else { step };
            let Some((q, (pr, jc), c)) = self.backtrack(&p, &step, cost) else {
                return Ok((p, (pred, jac))); // stalled at a minimum of the residual
            };
            let (before, _) = direction_of(&p);
            let (after, _) = direction_of(&q);
            (p, pred, jac, cost) = (q, pr, jc, c);
            if angle_between(&before, &after) < self.tolerance {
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
        p: &Vector2<T>,
        step: &Vector2<T>,
        cost: T,
    ) -> Option<(Vector2<T>, Prediction<T>, T)> {
        let mut scale = T::one();
        let half = T::of(0.5);
        for _ in 0..12 {
            let q = p + step * scale;
            if fpu_norm(&q) <= self.max_tan {
                if let Some((pr, jc)) = (self.predict)(&q) {
                    let c = self.objective.cost(&pr);
                    if c <= cost {
                        return Some((q, (pr, jc), c));
                    }
                }
            }
            scale *= half;
        }
        None
    }
}

/// The converged point `p` as a line of sight: its residual and field-of-view checks, and
/// the covariance `(J^T W J)^-1` in `(u, v)` mapped to the tangent plane by `d r / d(u, v)`.
fn line_of_sight<T: Real>(
    objective: &Objective<T>,
    p: &Vector2<T>,
    pred: &Vector2<T>,
    jac: &Matrix2<T>,
    iterations: u32,
) -> Result<LineOfSight<T>, InverseError> {
    let (r, n) = direction_of(p);
    let residual_raw = fpu_norm(&(objective.meas - pred));
    if residual_raw > T::of(MAX_RESIDUAL_RAW) {
        return Err(InverseError::OutOfRange {
            cause: RangeCause::Residual {
                residual_raw: residual_raw.widen(),
            },
        });
    }
    let off_axis = angle_between(&r, &Vector3::z());
    if off_axis > T::of(FOV_LIMIT_DEG).to_rad() {
        return Err(InverseError::OutOfRange {
            cause: RangeCause::OutsideFieldOfView {
                off_axis_deg: off_axis.to_deg().widen(),
            },
        });
    }
    let p_uv = (jac.transpose() * objective.w * jac)
        .try_inverse()
        .ok_or(InverseError::NoConvergence)?;
    let (dr_du, dr_dv) = direction_partials(&r, n);
    let (e1, _) = fpu_normalize(&dr_du);
    let e2 = r.cross(&e1);
    let basis = Matrix3x2::from_columns(&[e1, e2]);
    let dr_dp = Matrix3x2::from_columns(&[dr_du, dr_dv]);
    let m: Matrix2<T> = basis.transpose() * dr_dp;
    let cov = m * p_uv * m.transpose();
    let cov = (cov + cov.transpose()) * T::of(0.5);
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

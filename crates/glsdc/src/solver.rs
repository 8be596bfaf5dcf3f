//! The GLSDC iteration of chapter VI: measurement model eqs 6.1-6.3, partials eqs 6.5-6.9,
//! weighted Gauss-Newton step eq 5.39, cost eq 6.4, covariance `(HᵀR⁻¹H)⁻¹` (section V.C).
//!
//! Residual: each line of sight contributes a 2-D tangent-plane residual
//! `e = −(θ / sin θ) Tᵀ b̂`, with `T` the observation's orthonormal tangent basis at the
//! measured `b̃` and `θ` the angle between `b̃` and the prediction `b̂`. This is the
//! logarithmic map of `b̂` onto the tangent plane at `b̃`: `|e| = θ` exactly, so the cost is
//! monotonic in the angular error up to 180° (no false minimum at the antipode, which a plain
//! projection `Tᵀ(b̃ − b̂)` would have), and to first order `e = Tᵀ(b̃ − b̂)`, the dissertation's
//! `e_i = b̃_i − b̂_i` (eq 6.4) without its singular radial component. The weight is the inverse
//! of the 2x2 tangent covariance (eq 5.8 mapped to the unit sphere by the inverse model).
//!
//! Precision: written once over `T: Real` (`f32` in flight). The normal matrix is
//! accumulated in `T` and factored after Jacobi scaling (its condition number is 362 at
//! 10 in and 2.5e5 at 300 in for the case study, 2.6-4.7 once scaled, issue 16), by a
//! Cholesky of our own whose square roots are the FPU's ([`Real::fpu_sqrt`]).
//! Tolerances that would sit below the precision's resolution are floored at a few units
//! of it ([`floored`]); for `f64` every floor is below the configured value, so nothing
//! changes there.

use crate::types::{Geometry, Observation, Pose, Residual, Solution, SolveStatus, SolverConfig};
use crate::{MAX_BEACONS, MAX_OBS};
use core::cell::Cell;
use heapless::Vec;
use nalgebra::{Matrix2, Matrix2x3, Matrix2x6, Matrix3, Matrix6, Vector2, Vector3, Vector6};
use nav_types::{fpu_norm, skew, Mrp, Real};
use northstar_model::pinhole;

/// Smallest beacon-to-head distance the model accepts, metres (a beacon on the head has no
/// direction).
const MIN_DISTANCE_M: f64 = 1e-9;
/// Tolerance on the unit norm and orthonormality of an input line of sight.
const UNIT_TOLERANCE: f64 = 1e-6;
/// A relative step below which a cost that no longer decreases counts as converged.
const STAGNATION_STEP: f64 = 1e-7;
/// A relative cost decrease below which a near-zero step has stalled.
const STALL_COST: f64 = 1e-14;
/// The relative rounding of the cost (eq 6.4, a sum of 2 x 10 squares each carrying a few
/// roundings), in units of the precision's resolution.
const COST_RESOLUTION_UNITS: f64 = 16.0;
/// A step at most this many standard deviations long (in the metric of the solution's
/// own covariance) that delivers under [`ROUNDING_DELIVERY`] of the cost decrease its
/// quadratic model promises is rounding, not progress (docs/glsdc.md, "Precision floor").
const PRECISION_FLOOR_STEP_SIGMA: f64 = 0.05;
/// See [`PRECISION_FLOOR_STEP_SIGMA`]: the fraction of the promised decrease below which a
/// step is taken for rounding.
const ROUNDING_DELIVERY: f64 = 0.1;

/// `x` in precision `T`.
#[inline]
fn k<T: Real>(x: f64) -> T {
    T::of(x)
}

/// A relative tolerance in precision `T`, at least `units` times its resolution: a test
/// finer than rounding could never pass.
#[inline]
pub(crate) fn floored<T: Real>(tolerance: f64, units: f64) -> T {
    k::<T>(tolerance).max(T::default_epsilon() * k(units))
}

/// One observation reduced to what the iteration needs.
#[derive(Clone, Copy, Debug)]
struct Prepared<T: Real> {
    beacon: usize,
    /// Head position in the chaser frame.
    head_m: Vector3<T>,
    /// `Tᵀ A_d`: chaser-frame vector to tangent coordinates.
    m: Matrix2x3<T>,
    /// Measured direction in the chaser frame, `A_dᵀ b̃`.
    b_chaser: Vector3<T>,
    /// Whitening: upper-triangular `L` with `LᵀL = R⁻¹`, so the weighted residual and
    /// Jacobian are `L e` and `L H` (eq 5.39 becomes plain least squares).
    l: Matrix2<T>,
}

/// Gauss-Newton quantities at one iterate.
#[derive(Clone, Copy, Debug)]
struct Linearization<T: Real> {
    normal: Matrix6<T>,
    gradient: Vector6<T>,
    cost: T,
}

/// `∂(C(σ)ᵀR)/∂σ` (eq 6.8 with the sign that matches `C(σ)` chaser → target of nav-types:
/// to first order `C(σ)ᵀ R = R − 4 R × σ`). `B(σ) = (1 − σᵀσ) I + 2[σ×] + 2σσᵀ`.
pub fn rotated_beacon_partial<T: Real>(sigma: &Mrp<T>, ct_r: &Vector3<T>) -> Matrix3<T> {
    skew(ct_r) * beacon_partial_factor(sigma)
}

/// The beacon-independent factor of eq 6.8, `−4 B(σ) / (1 + σᵀσ)²`: evaluated once per
/// iterate, not once per beacon.
fn beacon_partial_factor<T: Real>(sigma: &Mrp<T>) -> Matrix3<T> {
    let s = sigma.vector();
    let s2 = s.norm_squared();
    let d = (T::one() + s2) * (T::one() + s2);
    Mrp(*s).kinematics_matrix() * (k::<T>(-4.0) / d)
}

/// Converts a `[X_r; σ]` covariance to `[X_r; δθ]` (see [`Solution::covariance`]).
pub fn mrp_covariance_to_rotation_vector<T: Real>(
    sigma: &Mrp<T>,
    p_mrp: &Matrix6<T>,
) -> Matrix6<T> {
    let mut j = Matrix6::identity();
    j.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&sigma.rotation_vector_jacobian());
    j * p_mrp * j.transpose()
}

fn finite3<T: Real>(v: &Vector3<T>) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Whether a line of sight's tangent basis is orthonormal and perpendicular to its
/// direction, and its covariance symmetric positive definite.
fn valid_line_of_sight<T: Real>(los: &northstar_model::LineOfSight<T>) -> bool {
    let t = &los.tangent_basis;
    let p = &los.tangent_covariance;
    let unit = floored::<T>(UNIT_TOLERANCE, 64.0);
    let basis_ok = (fpu_norm(&los.unit_n) - T::one()).abs() < unit
        && (t.transpose() * t - Matrix2::identity()).amax() < unit
        && (t.transpose() * los.unit_n).amax() < unit;
    let sym = (p + p.transpose()) * k::<T>(0.5);
    let det = sym.determinant();
    basis_ok
        && sym.m11 > T::zero()
        && det > T::zero()
        && (p - p.transpose()).amax() <= k::<T>(1e-9) * sym.amax()
}

/// Checks and reduces the observations into `out` (cleared first; built in the caller's
/// frame, not returned by value). Errors are the status to report.
fn prepare<T: Real>(
    geometry: &Geometry<T>,
    obs: &[Observation<T>],
    out: &mut Vec<Prepared<T>, MAX_OBS>,
) -> Result<(), SolveStatus> {
    out.clear();
    if obs.len() > MAX_OBS {
        return Err(SolveStatus::InvalidInput);
    }
    let mut beacon_mask: u32 = 0;
    for o in obs {
        let sensor = geometry
            .sensors
            .get(o.sensor as usize)
            .ok_or(SolveStatus::InvalidInput)?;
        let beacon = o.beacon as usize;
        if beacon >= geometry.target.beacons_m.len() {
            return Err(SolveStatus::InvalidInput);
        }
        let los = &o.los;
        if !finite3(&los.unit_n)
            || !los.tangent_basis.iter().all(|x| x.is_finite())
            || !los.tangent_covariance.iter().all(|x| x.is_finite())
        {
            return Err(SolveStatus::NonFinite);
        }
        if !valid_line_of_sight(los) {
            return Err(SolveStatus::InvalidInput);
        }
        let p = &los.tangent_covariance;
        let sym = (p + p.transpose()) * k::<T>(0.5);
        let w = sym.try_inverse().ok_or(SolveStatus::InvalidInput)?;
        let l = whitening(&w).ok_or(SolveStatus::NonFinite)?;
        let a = &sensor.attitude_chaser_to_sensor;
        let prepared = Prepared {
            beacon,
            head_m: sensor.head_position_chaser_m(),
            m: los.tangent_basis.transpose() * a,
            b_chaser: a.transpose() * los.unit_n,
            l,
        };
        if !finite3(&prepared.head_m) || !prepared.m.iter().all(|x| x.is_finite()) {
            return Err(SolveStatus::NonFinite);
        }
        beacon_mask |= 1 << beacon.min(31);
        // Capacity was checked above; push cannot fail.
        out.push(prepared).map_err(|_| SolveStatus::InvalidInput)?;
    }
    // Two equations per line of sight, six unknowns; and a pose needs three non-collinear
    // points: two beacons leave the rotation about their line unobservable.
    if out.len() < 3 || beacon_mask.count_ones() < 3 {
        return Err(SolveStatus::TooFewObservations);
    }
    Ok(())
}

/// The upper-triangular `L` with `LᵀL = w` for a symmetric positive definite 2x2 `w`:
/// `[√a  b/√a; 0  √(c − b²/a)]` for `w = [a b; b c]`.
fn whitening<T: Real>(w: &Matrix2<T>) -> Option<Matrix2<T>> {
    let (a, b, c) = (w[(0, 0)], w[(0, 1)], w[(1, 1)]);
    let zero = T::zero();
    if !(a > zero) {
        return None;
    }
    let sa = a.fpu_sqrt();
    let schur = c - b * b / a;
    if !(schur > zero) {
        return None;
    }
    let l = Matrix2::new(sa, b / sa, zero, schur.fpu_sqrt());
    l.iter().all(|x| x.is_finite()).then_some(l)
}

/// Adds `JᵀJ` to the lower triangle of `n` (21 of the 36 entries; the upper triangle is
/// filled from it once per linearisation).
fn add_gram_lower<T: Real>(n: &mut Matrix6<T>, j: &Matrix2x6<T>) {
    for c in 0..6 {
        for r in c..6 {
            n[(r, c)] += j[(0, r)] * j[(0, c)] + j[(1, r)] * j[(1, c)];
        }
    }
}

/// `C(σ)ᵀ R_i` and its σ-partial for every beacon.
fn rotated_beacons<T: Real>(
    geometry: &Geometry<T>,
    pose: &Pose<T>,
) -> ([Vector3<T>; MAX_BEACONS], [Matrix3<T>; MAX_BEACONS]) {
    let r = rotated_beacon_positions(geometry, pose);
    let factor = beacon_partial_factor(&pose.attitude);
    let mut d = [Matrix3::zeros(); MAX_BEACONS];
    for (di, ri) in d
        .iter_mut()
        .zip(r.iter())
        .take(geometry.target.beacons_m.len())
    {
        *di = skew(ri) * factor;
    }
    (r, d)
}

/// `C(σ)ᵀ R_i` for every beacon (eq 6.2).
fn rotated_beacon_positions<T: Real>(
    geometry: &Geometry<T>,
    pose: &Pose<T>,
) -> [Vector3<T>; MAX_BEACONS] {
    let ct = pose.attitude.to_dcm().transpose();
    let mut r = [Vector3::zeros(); MAX_BEACONS];
    for (ri, b) in r.iter_mut().zip(geometry.target.beacons_m.iter()) {
        *ri = ct * b;
    }
    r
}

/// Per-observation prediction, whitened by `L` (`LᵀL = R⁻¹`): the residual `L e` (log map,
/// see the module doc) and the tangent Jacobian `L ∂h/∂[X_r; σ]` (2x6).
struct Predicted<T: Real> {
    e_w: Vector2<T>,
    jac_w: Matrix2x6<T>,
}

/// The predicted direction of one observation and its log map at the measurement.
struct LogMap<T: Real> {
    /// Distance from the head, metres (eq 6.3).
    r: T,
    /// Predicted chaser-frame direction `b̂`.
    r_hat: Vector3<T>,
    /// `Tᵀb̂`, the projection on the tangent plane.
    p_t: Vector2<T>,
    /// `|Tᵀb̂| = sin θ` and `b̃·b̂ = cos θ`.
    sin_t: T,
    cos_t: T,
    /// The angle between measurement and prediction.
    theta: T,
}

/// Below this `sin θ` the residual falls back to first order (θ = 0, or π where the
/// direction of the error is undefined).
const SMALL_SIN: f64 = 1e-12;

impl<T: Real> LogMap<T> {
    fn at(p: &Prepared<T>, position_m: &Vector3<T>, ct_r: &Vector3<T>) -> Option<Self> {
        let rel = position_m + ct_r - p.head_m; // eq 6.2 numerator, from the head
        let r = fpu_norm(&rel); // eq 6.3
        if !(r > k(MIN_DISTANCE_M)) || !r.is_finite() {
            return None;
        }
        let r_hat = rel / r;
        let p_t = p.m * r_hat;
        let sin_t = fpu_norm(&p_t);
        let cos_t = p.b_chaser.dot(&r_hat);
        Some(Self {
            r,
            r_hat,
            p_t,
            sin_t,
            cos_t,
            theta: sin_t.portable_atan2(cos_t),
        })
    }

    /// `u = Tᵀb̂/|Tᵀb̂|`, the direction of the error on the tangent plane; `None` where
    /// `sin θ` is too small to give one.
    fn error_direction(&self) -> Option<Vector2<T>> {
        (self.sin_t > k(SMALL_SIN)).then(|| self.p_t / self.sin_t)
    }

    /// The residual `e = −θ u` (module doc), to first order `−Tᵀb̂` without a direction.
    fn residual(&self) -> Vector2<T> {
        match self.error_direction() {
            Some(u) => -u * self.theta,
            None => -self.p_t,
        }
    }
}

fn predict<T: Real>(
    p: &Prepared<T>,
    position_m: &Vector3<T>,
    ct_r: &Vector3<T>,
    d: &Matrix3<T>,
) -> Option<Predicted<T>> {
    let lm = LogMap::at(p, position_m, ct_r)?;
    let (r, r_hat, sin_t, cos_t, theta) = (lm.r, lm.r_hat, lm.sin_t, lm.cos_t, lm.theta);
    // The exact derivative of the log map with respect to r̂ (|Tᵀb̂|² + (b̃·b̂)² = 1):
    // dθ = cos θ uᵀ dp − sin θ b̃ᵀ dr̂, du = (I − uuᵀ) dp / sin θ, dp = Tᵀ A_d dr̂.
    let e = lm.residual();
    let q = match lm.error_direction() {
        Some(u) => {
            let ut_m = u.transpose() * p.m;
            u * (ut_m * cos_t - p.b_chaser.transpose() * sin_t) + (p.m - u * ut_m) * (theta / sin_t)
        }
        None => p.m,
    };
    // eq 6.5: ∂r̂/∂X_r = (I − r̂r̂ᵀ)/r; eq 6.7: chain with eq 6.8.
    let g = p.l * ((q - (q * r_hat) * r_hat.transpose()) / r);
    let mut jac_w = Matrix2x6::zeros();
    jac_w.fixed_view_mut::<2, 3>(0, 0).copy_from(&g);
    jac_w.fixed_view_mut::<2, 3>(0, 3).copy_from(&(g * d));
    Some(Predicted {
        e_w: p.l * e,
        jac_w,
    })
}

fn linearize<T: Real>(
    geometry: &Geometry<T>,
    prepared: &[Prepared<T>],
    pose: &Pose<T>,
) -> Option<Linearization<T>> {
    let (ct_r, d) = rotated_beacons(geometry, pose);
    let mut normal = Matrix6::zeros();
    let mut gradient = Vector6::zeros();
    let mut cost = T::zero();
    let half = k::<T>(0.5);
    for p in prepared {
        let pr = predict(p, &pose.position_m, ct_r.get(p.beacon)?, d.get(p.beacon)?)?;
        add_gram_lower(&mut normal, &pr.jac_w);
        gradient += pr.jac_w.transpose() * pr.e_w;
        cost += half * pr.e_w.norm_squared(); // eq 6.4
    }
    normal.fill_upper_triangle_with_lower_triangle();
    if !cost.is_finite() || !normal.iter().all(|x| x.is_finite()) {
        return None;
    }
    Some(Linearization {
        normal,
        gradient,
        cost,
    })
}

/// The Cholesky factor `L` (`L Lᵀ = A`, lower triangle, in place of `a`'s) of a symmetric
/// positive definite 6x6 matrix, column by column with the FPU's square root; `None` when
/// a pivot is not positive. The operations are in the order of nalgebra's `Cholesky`.
fn cholesky_in_place<T: Real>(a: &mut Matrix6<T>) -> Option<()> {
    for j in 0..6 {
        for c in 0..j {
            let f = a[(j, c)];
            for r in j..6 {
                let x = f * a[(r, c)];
                a[(r, j)] -= x;
            }
        }
        let d = a[(j, j)];
        if !(d > T::zero()) {
            return None;
        }
        let root = d.fpu_sqrt();
        a[(j, j)] = root;
        for r in (j + 1)..6 {
            a[(r, j)] /= root;
        }
    }
    Some(())
}

/// Solves `L Lᵀ x = b` in place of `b`, with `L` the lower triangle of `l`: forward then
/// back substitution.
fn cholesky_solve_in_place<T: Real>(l: &Matrix6<T>, b: &mut Vector6<T>) {
    for i in 0..6 {
        let coeff = b[i] / l[(i, i)];
        b[i] = coeff;
        for r in (i + 1)..6 {
            b[r] -= coeff * l[(r, i)];
        }
    }
    for i in (0..6).rev() {
        let mut dot = T::zero();
        for r in (i + 1)..6 {
            dot += l[(r, i)] * b[r];
        }
        b[i] = (b[i] - dot) / l[(i, i)];
    }
}

/// Jacobi-scaled Cholesky factor of a normal matrix: `N = S⁻¹ (L Lᵀ) S⁻¹`,
/// `S = diag(1/√N_jj)`.
struct Factor<T: Real> {
    /// `L` in the lower triangle.
    l: Matrix6<T>,
    /// The scaling `S`.
    s: Vector6<T>,
    /// The reciprocal condition estimate `(min L_jj / max L_jj)²` of the scaled matrix.
    rcond: T,
}

impl<T: Real> Factor<T> {
    fn of(normal: &Matrix6<T>) -> Option<Self> {
        let mut s = Vector6::zeros();
        for (j, sj) in s.iter_mut().enumerate() {
            let njj = normal[(j, j)];
            if !(njj > T::zero()) || !njj.is_finite() {
                return None;
            }
            *sj = T::one() / njj.fpu_sqrt();
        }
        let mut l = scale_both_sides(normal, &s);
        cholesky_in_place(&mut l)?;
        let mut lo = T::max_value()?;
        let mut hi = T::zero();
        for v in l.diagonal().iter() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        let rcond = if hi > T::zero() {
            (lo / hi) * (lo / hi)
        } else {
            T::zero()
        };
        Some(Self { l, s, rcond })
    }

    /// `N⁻¹ g`, solved in the scaled variables: `S (L Lᵀ)⁻¹ S g`.
    fn solve(&self, g: &Vector6<T>) -> Vector6<T> {
        let mut x = g.component_mul(&self.s);
        cholesky_solve_in_place(&self.l, &mut x);
        x.component_mul(&self.s)
    }

    /// `N⁻¹ = S (L Lᵀ)⁻¹ S`, column by column.
    fn inverse(&self) -> Matrix6<T> {
        let mut inv = Matrix6::identity();
        for mut column in inv.column_iter_mut() {
            let mut x: Vector6<T> = column.clone_owned();
            cholesky_solve_in_place(&self.l, &mut x);
            column.copy_from(&x);
        }
        scale_both_sides(&inv, &self.s)
    }
}

/// `S M S` for the diagonal `S = diag(s)`: entry `(i, j)` is `m_ij s_i s_j`, multiplied in
/// that order.
fn scale_both_sides<T: Real>(m: &Matrix6<T>, s: &Vector6<T>) -> Matrix6<T> {
    let mut out = *m;
    for (mut column, sj) in out.column_iter_mut().zip(s.iter()) {
        for (x, si) in column.iter_mut().zip(s.iter()) {
            *x = *x * *si * *sj;
        }
    }
    out
}

/// The position and MRP parts of a `[X_r; σ]` step.
fn split_step<T: Real>(dx: &Vector6<T>) -> (Vector3<T>, Vector3<T>) {
    (
        dx.fixed_rows::<3>(0).into_owned(),
        dx.fixed_rows::<3>(3).into_owned(),
    )
}

fn apply_step<T: Real>(pose: &Pose<T>, dx: &Vector6<T>, alpha: T) -> Pose<T> {
    let (dp, ds) = split_step(dx);
    let dp = dp * alpha;
    let ds = ds * alpha;
    // Shadow-set switch: keep |σ| ≤ 1 so the MRP stays far from its 360° singularity.
    Pose::new(
        pose.position_m + dp,
        Mrp(pose.attitude.vector() + ds).canonical(),
    )
}

/// One observation's residual in raw units through the pin-hole model.
fn raw_residual<T: Real>(
    measured_n: &Vector3<T>,
    predicted_n: &Vector3<T>,
    h: T,
) -> Option<[T; 2]> {
    match (
        pinhole::project(measured_n, h),
        pinhole::project(predicted_n, h),
    ) {
        (Some(m), Some(p)) => Some([m[0] - p[0], m[1] - p[1]]),
        _ => None,
    }
}

/// The post-fit residuals at `pose` into `out` (cleared first), in the order of the
/// observations.
fn residuals_into<T: Real>(
    geometry: &Geometry<T>,
    obs: &[Observation<T>],
    prepared: &[Prepared<T>],
    pose: &Pose<T>,
    out: &mut Vec<Residual<T>, MAX_OBS>,
) {
    let ct_r = rotated_beacon_positions(geometry, pose);
    out.clear();
    for (o, p) in obs.iter().zip(prepared.iter()) {
        let (Some(c), Some(sensor)) = (ct_r.get(p.beacon), geometry.sensors.get(o.sensor as usize))
        else {
            continue;
        };
        let Some(lm) = LogMap::at(p, &pose.position_m, c) else {
            continue;
        };
        let e = lm.residual();
        let b_hat_n = sensor.attitude_chaser_to_sensor * lm.r_hat;
        let _ = out.push(Residual {
            sensor: o.sensor,
            beacon: o.beacon,
            tangent_rad: e,
            raw: raw_residual(&o.los.unit_n, &b_hat_n, sensor.pinhole_h_raw),
            normalized_sq: (p.l * e).norm_squared(),
        });
    }
}

/// A failed solve written into `out`: the pose to report, zero covariance, no residuals.
fn fail_into<T: Real>(
    out: &mut Solution<T>,
    pose: Pose<T>,
    status: SolveStatus,
    iterations: u8,
    linearisations: u16,
    cost: T,
) {
    out.linearisations = linearisations;
    out.pose = pose;
    out.covariance = Matrix6::zeros();
    out.covariance_mrp = Matrix6::zeros();
    out.status = status;
    out.iterations = iterations;
    out.cost = cost;
    out.rcond = T::zero();
    out.residuals.clear();
}

/// The covariance `(HᵀR⁻¹H)⁻¹` of a normal matrix at `pose`, in `[X_r; σ]` and in
/// `[X_r; δθ]`, with the reciprocal condition estimate; `None` when it is below the
/// configured limit (or the matrix is not positive definite).
fn covariances<T: Real>(
    normal: &Matrix6<T>,
    pose: &Pose<T>,
    config: &SolverConfig,
) -> Option<(Matrix6<T>, Matrix6<T>, T)> {
    let f = Factor::of(normal)?;
    if !(f.rcond >= k(config.min_rcond)) {
        return None;
    }
    let covariance_mrp = f.inverse();
    let covariance = mrp_covariance_to_rotation_vector(&pose.attitude, &covariance_mrp);
    // `J P Jᵀ` is symmetric only to rounding, a few 1e-7 in single precision: consumers
    // (the filter's fix check) require a symmetric matrix, so make it exactly so.
    let covariance = (covariance + covariance.transpose()) * k::<T>(0.5);
    Some((covariance_mrp, covariance, f.rcond))
}

fn finite_pose<T: Real>(pose: &Pose<T>) -> bool {
    finite3(&pose.position_m) && finite3(pose.attitude.vector())
}

/// The GLSDC covariance `(HᵀR⁻¹H)⁻¹` (section V.C; `H` of eqs 6.5-6.9) of `observations`
/// linearised at `pose` rather than at their own solution, in `[X_r; δθ]` like
/// [`Solution::covariance`]. The filter evaluates it at its prediction: the covariance
/// shrinks steeply with range, so evaluated at the fix it weighs fixes that fall short more
/// than fixes that fall long, a bias toward the chaser (docs/filter.md).
///
/// Errors are the status [`solve`] would report for the same input: bad observations, a
/// non-finite linearisation, or an ill-conditioned normal matrix.
pub fn covariance_at<T: Real>(
    geometry: &Geometry<T>,
    observations: &[Observation<T>],
    pose: &Pose<T>,
    config: &SolverConfig,
) -> Result<Matrix6<T>, SolveStatus> {
    let pose = Pose::new(pose.position_m, pose.attitude.canonical());
    if !finite_pose(&pose) {
        return Err(SolveStatus::NonFinite);
    }
    let mut prepared = Vec::new();
    prepare(geometry, observations, &mut prepared)?;
    let lin = linearize(geometry, &prepared, &pose).ok_or(SolveStatus::NonFinite)?;
    covariances(&lin.normal, &pose, config)
        .map(|(_, covariance, _)| covariance)
        .ok_or(SolveStatus::IllConditioned)
}

/// Solves the pose by GLSDC (chapter VI): iterates eq 5.39 from `initial` with a step guard
/// (MRP and position step limits, then halving until the cost eq 6.4 does not increase).
///
/// Never panics; every failure is a [`SolveStatus`]. On failure the pose is the last valid
/// iterate (or `initial`) and the covariance is zero. Returns the solution by value: in
/// flight, where the stack is counted, [`solve_into`] writes into the caller's.
pub fn solve<T: Real>(
    geometry: &Geometry<T>,
    observations: &[Observation<T>],
    initial: &Pose<T>,
    config: &SolverConfig,
) -> Solution<T> {
    let mut out = Solution::empty();
    solve_into(geometry, observations, initial, config, &mut out);
    out
}

/// [`solve`] writing into `out`, every field of which it sets: the flight form. The
/// solution (about 0.9 kB in `f32`) is not built on this frame and then copied out
/// (docs/performance.md, "Stack").
pub fn solve_into<T: Real>(
    geometry: &Geometry<T>,
    observations: &[Observation<T>],
    initial: &Pose<T>,
    config: &SolverConfig,
    out: &mut Solution<T>,
) {
    solve_keeping_initial_into(geometry, observations, initial, config, out, &mut None);
}

/// The normal matrix `HᵀR⁻¹H` of a solve's first linearisation and the (canonical) pose
/// it was taken at: the covariance at that pose without linearising every beacon again
/// ([`InitialLinearisation::covariance_at`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitialLinearisation<T: Real = f64> {
    /// The initial pose, attitude canonical.
    pub pose: Pose<T>,
    /// `HᵀR⁻¹H` there, in the solver's `[X_r; σ]`.
    pub normal: Matrix6<T>,
}

impl<T: Real> InitialLinearisation<T> {
    /// [`covariance_at`] of the same observations at `pose`, bit for bit, when `pose` is the
    /// one linearised; `None` for any other pose or an ill-conditioned normal matrix.
    pub fn covariance_at(&self, pose: &Pose<T>, config: &SolverConfig) -> Option<Matrix6<T>> {
        let pose = Pose::new(pose.position_m, pose.attitude.canonical());
        if pose != self.pose {
            return None;
        }
        covariances(&self.normal, &pose, config).map(|(_, covariance, _)| covariance)
    }
}

/// [`solve_into`], also writing the first linearisation to `initial_out` (`None` when the
/// solve fails before it).
pub(crate) fn solve_keeping_initial_into<T: Real>(
    geometry: &Geometry<T>,
    observations: &[Observation<T>],
    initial: &Pose<T>,
    config: &SolverConfig,
    out: &mut Solution<T>,
    initial_out: &mut Option<InitialLinearisation<T>>,
) {
    *initial_out = None;
    let start = Pose::new(initial.position_m, initial.attitude.canonical());
    let infinite = T::max_value().map_or(T::zero(), |m| m + m);
    if config.validate().is_err() {
        return fail_into(out, start, SolveStatus::InvalidInput, 0, 0, infinite);
    }
    if !finite_pose(&start) {
        return fail_into(out, start, SolveStatus::NonFinite, 0, 0, infinite);
    }
    let mut prepared = Vec::new();
    if let Err(status) = prepare(geometry, observations, &mut prepared) {
        return fail_into(out, start, status, 0, 0, infinite);
    }
    let Some(mut lin) = linearize(geometry, &prepared, &start) else {
        return fail_into(out, start, SolveStatus::NonFinite, 0, 1, infinite);
    };
    *initial_out = Some(InitialLinearisation {
        pose: start,
        normal: lin.normal,
    });
    let problem = Problem {
        geometry,
        prepared: &prepared,
        config,
        limits: Limits::of(config),
        linearisations: Cell::new(1),
    };
    let mut pose = start;
    let mut status = SolveStatus::MaxIterations;
    let mut iterations = 0u8;
    while iterations < config.max_iterations && !problem.out_of_linearisations() {
        iterations += 1;
        match problem.step(&mut pose, &mut lin) {
            Ok(false) => {}
            Ok(true) => {
                status = SolveStatus::Converged;
                break;
            }
            Err(failure) => {
                let linearisations = problem.linearisations.get();
                return fail_into(out, pose, failure, iterations, linearisations, lin.cost);
            }
        }
    }
    let linearisations = problem.linearisations.get();
    // Covariance (HᵀR⁻¹H)⁻¹ at the final iterate (section V.C).
    let Some((covariance_mrp, covariance, rcond)) = covariances(&lin.normal, &pose, config) else {
        let status = SolveStatus::IllConditioned;
        return fail_into(out, pose, status, iterations, linearisations, lin.cost);
    };
    residuals_into(geometry, observations, &prepared, &pose, &mut out.residuals);
    out.pose = pose;
    out.covariance = covariance;
    out.covariance_mrp = covariance_mrp;
    out.status = status;
    out.iterations = iterations;
    out.linearisations = linearisations;
    out.cost = lin.cost;
    out.rcond = rcond;
}

/// The solver configuration's numbers in precision `T`, narrowed once per solve.
struct Limits<T: Real> {
    tolerance: T,
    step_sigma_sq: T,
    max_mrp_step: T,
    max_position_step_ratio: T,
    max_range_m: T,
    min_rcond: T,
    stagnation_step: T,
    stall_cost: T,
    cost_resolution: T,
    precision_floor_sigma_sq: T,
}

impl<T: Real> Limits<T> {
    fn of(c: &SolverConfig) -> Self {
        let sigma = k::<T>(c.step_sigma_tolerance);
        Self {
            tolerance: floored(c.tolerance, 64.0),
            step_sigma_sq: sigma * sigma,
            max_mrp_step: k(c.max_mrp_step),
            max_position_step_ratio: k(c.max_position_step_ratio),
            max_range_m: k(c.max_range_m),
            min_rcond: k(c.min_rcond),
            stagnation_step: floored(STAGNATION_STEP, 8.0),
            stall_cost: floored(STALL_COST, 8.0),
            cost_resolution: T::default_epsilon() * k(COST_RESOLUTION_UNITS),
            precision_floor_sigma_sq: k::<T>(PRECISION_FLOOR_STEP_SIGMA)
                * k(PRECISION_FLOOR_STEP_SIGMA),
        }
    }
}

/// What the iteration holds fixed: the geometry, the reduced observations, the limits;
/// and the linearisations done so far (`SolverConfig::max_linearisations`).
struct Problem<'a, T: Real> {
    geometry: &'a Geometry<T>,
    prepared: &'a [Prepared<T>],
    config: &'a SolverConfig,
    limits: Limits<T>,
    linearisations: Cell<u16>,
}

impl<T: Real> Problem<'_, T> {
    /// Whether the solve has used its `max_linearisations` (never, when that is 0).
    fn out_of_linearisations(&self) -> bool {
        let budget = self.config.max_linearisations;
        budget > 0 && self.linearisations.get() >= budget
    }

    /// The linearisation at `pose`, counted; `None` when it is not finite or the budget is
    /// used up (test [`Self::out_of_linearisations`] to tell which).
    fn linearize_counted(&self, pose: &Pose<T>) -> Option<Linearization<T>> {
        if self.out_of_linearisations() {
            return None;
        }
        self.linearisations
            .set(self.linearisations.get().saturating_add(1));
        linearize(self.geometry, self.prepared, pose)
    }

    /// One guarded Gauss-Newton step (eq 5.39) from `pose`, whose linearisation is `lin`;
    /// both move to the accepted iterate. `Ok(true)` when the solve has converged, `Err`
    /// with the status to report when it cannot go on (`pose` and `lin` are then the
    /// iterate to report with it).
    fn step(&self, pose: &mut Pose<T>, lin: &mut Linearization<T>) -> Result<bool, SolveStatus> {
        let lim = &self.limits;
        let f = Factor::of(&lin.normal).ok_or(SolveStatus::IllConditioned)?;
        if !(f.rcond >= lim.min_rcond) {
            return Err(SolveStatus::IllConditioned);
        }
        // eq 5.39: Δx = (HᵀR⁻¹H)⁻¹ HᵀR⁻¹ Δy, solved in the scaled variables.
        let dx = f.solve(&lin.gradient);
        if !dx.iter().all(|x| x.is_finite()) {
            return Err(SolveStatus::NonFinite);
        }
        let (dp, ds) = split_step(&dx);
        let (dp, ds) = (fpu_norm(&dp), fpu_norm(&ds));
        let range = fpu_norm(&pose.position_m);
        let range_floor = range.max(k(1e-3));
        // Δxᵀ N Δx = Δxᵀ g (Δx = N⁻¹ g): the squared step length in standard deviations of
        // the solution's own covariance (section V.C).
        let step_sigma_sq = lin.gradient.dot(&dx);
        // The full step would lower the cost by ½ Δxᵀ N Δx; when that is below the
        // rounding of the cost itself, no line search can tell a better iterate from
        // noise (single precision: a step of about 6e-3 sigma at the case study's cost,
        // docs/glsdc.md), so the step is as converged as the precision allows.
        let unresolvable = k::<T>(0.5) * step_sigma_sq <= lim.cost_resolution * lin.cost;
        let converged = (ds <= lim.tolerance && dp <= lim.tolerance * range_floor)
            || step_sigma_sq <= lim.step_sigma_sq
            || unresolvable;
        // At the floor of floating-point resolution the cost stops falling before the step
        // meets a tight tolerance; a step this small is then accepted as converged.
        let near = ds <= lim.stagnation_step && dp <= lim.stagnation_step * range_floor;
        let alpha = self.step_limit(dp, ds, range);
        if converged {
            // The last step, a thousandth of a sigma or below the precision's resolution,
            // is taken without a line search: the cost it can lower is at the rounding, so
            // in single precision the search mostly halved it, two to three linearisations
            // of every beacon for nothing (docs/glsdc.md, "The converged step"). One
            // linearisation at the new pose keeps cost and covariance those of the pose.
            let trial = apply_step(pose, &dx, alpha);
            if let Some(l) = self.linearize_counted(&trial) {
                *pose = trial;
                *lin = l;
            }
            return Ok(true);
        }
        let stagnated = match self.halve_until_descent(pose, lin, &dx, alpha) {
            Some((trial, l, accepted)) => {
                // A step the precision cannot represent (the accepted iterate is the
                // current one) has nowhere further to go.
                let delivered = lin.cost - l.cost;
                let stalled = (near && delivered <= lim.stall_cost * lin.cost)
                    || trial == *pose
                    || self.at_precision_floor(step_sigma_sq, accepted, delivered);
                *pose = trial;
                *lin = l;
                stalled
            }
            None if near => return Ok(true),
            // The budget ran out during the search: the solve ends where it is.
            None if self.out_of_linearisations() => return Ok(false),
            None => return Err(SolveStatus::Diverged),
        };
        if !(fpu_norm(&pose.position_m) <= lim.max_range_m) {
            return Err(SolveStatus::Diverged);
        }
        Ok(stagnated)
    }

    /// Whether a step of squared length `step_sigma_sq` (in standard deviations), of which
    /// the fraction `accepted` was taken, is the precision's noise: already a small fraction
    /// of a sigma, it lowered the cost by under a tenth of what the quadratic model of the
    /// cost (eq 5.39's linearisation) promises, `(α - α²/2) Δxᵀ N Δx`. In single precision
    /// a poorly conditioned solve (one sensor, five beacons, 0.5 m) otherwise repeats the
    /// same 7e-3-sigma step, each lowering the cost by an ulp, until `max_iterations`
    /// (docs/glsdc.md, "Precision floor").
    fn at_precision_floor(&self, step_sigma_sq: T, accepted: T, delivered: T) -> bool {
        let lim = &self.limits;
        let promised = (accepted - k::<T>(0.5) * accepted * accepted) * step_sigma_sq;
        step_sigma_sq <= lim.precision_floor_sigma_sq
            && delivered < k::<T>(ROUNDING_DELIVERY) * promised
    }

    /// Step guard, part 1: the fraction of the step that keeps the MRP step and the
    /// position step (relative to the range) within their limits.
    fn step_limit(&self, dp: T, ds: T, range: T) -> T {
        let lim = &self.limits;
        let mut alpha = T::one();
        if ds > lim.max_mrp_step {
            alpha = alpha.min(lim.max_mrp_step / ds);
        }
        let max_dp = lim.max_position_step_ratio * range.max(k(1e-2));
        if dp > max_dp {
            alpha = alpha.min(max_dp / dp);
        }
        alpha
    }

    /// Step guard, part 2: halve the step from `alpha` until the cost does not increase;
    /// the accepted iterate, its linearisation and the fraction of the step taken, or `None`
    /// after `max_halvings`.
    fn halve_until_descent(
        &self,
        pose: &Pose<T>,
        lin: &Linearization<T>,
        dx: &Vector6<T>,
        mut alpha: T,
    ) -> Option<(Pose<T>, Linearization<T>, T)> {
        let half = k::<T>(0.5);
        for _ in 0..=self.config.max_halvings {
            let trial = apply_step(pose, dx, alpha);
            if let Some(l) = self.linearize_counted(&trial) {
                if l.cost <= lin.cost {
                    return Some((trial, l, alpha));
                }
            } else if self.out_of_linearisations() {
                return None;
            }
            alpha *= half;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beacon_partial_matches_finite_difference() {
        let sigma = Mrp(Vector3::new(0.2, -0.3, 0.15));
        let r = Vector3::new(0.05, -0.02, 0.1);
        let f = |s: &Vector3<f64>| Mrp(*s).to_dcm().transpose() * r;
        let analytic = rotated_beacon_partial(&sigma, &f(sigma.vector()));
        let h = 1e-6;
        for k in 0..3 {
            let mut sp = *sigma.vector();
            let mut sm = sp;
            sp[k] += h;
            sm[k] -= h;
            let col = (f(&sp) - f(&sm)) / (2.0 * h);
            assert!((col - analytic.column(k)).norm() < 1e-9, "column {k}");
        }
    }

    #[test]
    fn whitening_factors_the_weight() {
        for (a, b, c) in [(4.0, 1.0, 3.0), (1e8, -3e7, 2e7), (2.5, 0.0, 1e-3)] {
            let w = Matrix2::new(a, b, b, c);
            let l = whitening(&w).expect("positive definite");
            assert_eq!(l[(1, 0)], 0.0);
            assert!((l.transpose() * l - w).abs().max() <= 1e-14 * w.abs().max());
        }
        // Not positive definite: no factor.
        for (a, b, c) in [
            (1.0, 2.0, 1.0),
            (0.0, 0.0, 1.0),
            (-1.0, 0.0, 1.0),
            (f64::NAN, 0.0, 1.0),
        ] {
            assert!(
                whitening(&Matrix2::new(a, b, b, c)).is_none(),
                "{a} {b} {c}"
            );
        }
    }

    #[test]
    fn gram_lower_plus_fill_is_the_full_product() {
        let j = Matrix2x6::from_fn(|r, c| (r as f64 + 1.0) * (c as f64 - 2.5) + 0.1 * c as f64);
        let mut n = Matrix6::identity();
        add_gram_lower(&mut n, &j);
        n.fill_upper_triangle_with_lower_triangle();
        let full = Matrix6::identity() + j.transpose() * j;
        assert!((n - full).abs().max() < 1e-12);
    }

    #[test]
    fn rotation_vector_jacobian_matches_dcm_perturbation() {
        let sigma = Mrp(Vector3::new(-0.4, 0.1, 0.3));
        let ds = Vector3::new(1e-7, -2e-7, 1.5e-7);
        let c0 = sigma.to_dcm();
        let c1 = Mrp(sigma.vector() + ds).to_dcm();
        // C1 C0ᵀ ≈ I − [δθ×]
        let e = c1 * c0.transpose();
        let dtheta = Vector3::new(
            e[(1, 2)] - e[(2, 1)],
            e[(2, 0)] - e[(0, 2)],
            e[(0, 1)] - e[(1, 0)],
        ) * 0.5;
        let predicted = sigma.rotation_vector_jacobian() * ds;
        assert!(
            (dtheta - predicted).norm() < 1e-12,
            "{dtheta} vs {predicted}"
        );
    }
}

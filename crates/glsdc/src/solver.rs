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

use crate::types::{Geometry, Observation, Pose, Residual, Solution, SolveStatus, SolverConfig};
use crate::{MAX_BEACONS, MAX_OBS};
use heapless::Vec;
use nalgebra::{
    Cholesky, Matrix2, Matrix2x3, Matrix2x6, Matrix3, Matrix6, Vector2, Vector3, Vector6,
};
use nav_types::{skew, Mrp};
use northstar_model::pinhole;

/// Smallest beacon-to-head distance the model accepts, metres (a beacon on the head has no
/// direction).
const MIN_DISTANCE_M: f64 = 1e-9;
/// Tolerance on the unit norm and orthonormality of an input line of sight.
const UNIT_TOLERANCE: f64 = 1e-6;
/// A relative step below which a cost that no longer decreases counts as converged.
const STAGNATION_STEP: f64 = 1e-7;

/// One observation reduced to what the iteration needs.
#[derive(Clone, Copy, Debug)]
struct Prepared {
    beacon: usize,
    /// Head position in the chaser frame.
    head_m: Vector3<f64>,
    /// `Tᵀ A_d`: chaser-frame vector to tangent coordinates.
    m: Matrix2x3<f64>,
    /// Measured direction in the chaser frame, `A_dᵀ b̃`.
    b_chaser: Vector3<f64>,
    /// Whitening: upper-triangular `L` with `LᵀL = R⁻¹`, so the weighted residual and
    /// Jacobian are `L e` and `L H` (eq 5.39 becomes plain least squares).
    l: Matrix2<f64>,
}

/// Gauss-Newton quantities at one iterate.
#[derive(Clone, Copy, Debug)]
struct Linearization {
    normal: Matrix6<f64>,
    gradient: Vector6<f64>,
    cost: f64,
}

/// `∂(C(σ)ᵀR)/∂σ` (eq 6.8 with the sign that matches `C(σ)` chaser → target of nav-types:
/// to first order `C(σ)ᵀ R = R − 4 R × σ`). `B(σ) = (1 − σᵀσ) I + 2[σ×] + 2σσᵀ`.
pub fn rotated_beacon_partial(sigma: &Mrp, ct_r: &Vector3<f64>) -> Matrix3<f64> {
    skew(ct_r) * beacon_partial_factor(sigma)
}

/// The beacon-independent factor of eq 6.8, `−4 B(σ) / (1 + σᵀσ)²`: evaluated once per
/// iterate, not once per beacon.
fn beacon_partial_factor(sigma: &Mrp) -> Matrix3<f64> {
    let s = sigma.vector();
    let s2 = s.norm_squared();
    let d = (1.0 + s2) * (1.0 + s2);
    Mrp(*s).kinematics_matrix() * (-4.0 / d)
}

/// Converts a `[X_r; σ]` covariance to `[X_r; δθ]` (see [`Solution::covariance`]).
pub fn mrp_covariance_to_rotation_vector(sigma: &Mrp, p_mrp: &Matrix6<f64>) -> Matrix6<f64> {
    let mut j = Matrix6::identity();
    j.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&sigma.rotation_vector_jacobian());
    j * p_mrp * j.transpose()
}

fn finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Checks and reduces the observations. Errors are the status to report.
fn prepare(
    geometry: &Geometry,
    obs: &[Observation],
) -> Result<Vec<Prepared, MAX_OBS>, SolveStatus> {
    if obs.len() > MAX_OBS {
        return Err(SolveStatus::InvalidInput);
    }
    let mut out: Vec<Prepared, MAX_OBS> = Vec::new();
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
        let t = &los.tangent_basis;
        let p = &los.tangent_covariance;
        if !finite3(&los.unit_n)
            || !t.iter().all(|x| x.is_finite())
            || !p.iter().all(|x| x.is_finite())
        {
            return Err(SolveStatus::NonFinite);
        }
        // The tangent basis must be orthonormal and perpendicular to the direction.
        let basis_ok = (los.unit_n.norm() - 1.0).abs() < UNIT_TOLERANCE
            && (t.transpose() * t - Matrix2::identity()).abs().max() < UNIT_TOLERANCE
            && (t.transpose() * los.unit_n).abs().max() < UNIT_TOLERANCE;
        if !basis_ok {
            return Err(SolveStatus::InvalidInput);
        }
        // Symmetric positive definite covariance.
        let sym = 0.5 * (p + p.transpose());
        let det = sym.determinant();
        if !(sym.m11 > 0.0 && det > 0.0) || (p - p.transpose()).abs().max() > 1e-9 * sym.abs().max()
        {
            return Err(SolveStatus::InvalidInput);
        }
        let w = sym.try_inverse().ok_or(SolveStatus::InvalidInput)?;
        let l = whitening(&w).ok_or(SolveStatus::NonFinite)?;
        let a = &sensor.attitude_chaser_to_sensor;
        let prepared = Prepared {
            beacon,
            head_m: sensor.head_position_chaser_m(),
            m: t.transpose() * a,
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
    Ok(out)
}

/// The upper-triangular `L` with `LᵀL = w` for a symmetric positive definite 2x2 `w`:
/// `[√a  b/√a; 0  √(c − b²/a)]` for `w = [a b; b c]`.
fn whitening(w: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let (a, b, c) = (w[(0, 0)], w[(0, 1)], w[(1, 1)]);
    if !(a > 0.0) {
        return None;
    }
    let sa = libm::sqrt(a);
    let schur = c - b * b / a;
    if !(schur > 0.0) {
        return None;
    }
    let l = Matrix2::new(sa, b / sa, 0.0, libm::sqrt(schur));
    l.iter().all(|x| x.is_finite()).then_some(l)
}

/// Adds `JᵀJ` to the lower triangle of `n` (21 of the 36 entries; the upper triangle is
/// filled from it once per linearisation).
fn add_gram_lower(n: &mut Matrix6<f64>, j: &Matrix2x6<f64>) {
    for c in 0..6 {
        for r in c..6 {
            n[(r, c)] += j[(0, r)] * j[(0, c)] + j[(1, r)] * j[(1, c)];
        }
    }
}

/// `C(σ)ᵀ R_i` and its σ-partial for every beacon.
fn rotated_beacons(
    geometry: &Geometry,
    pose: &Pose,
) -> ([Vector3<f64>; MAX_BEACONS], [Matrix3<f64>; MAX_BEACONS]) {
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
fn rotated_beacon_positions(geometry: &Geometry, pose: &Pose) -> [Vector3<f64>; MAX_BEACONS] {
    let ct = pose.attitude.to_dcm().transpose();
    let mut r = [Vector3::zeros(); MAX_BEACONS];
    for (ri, b) in r.iter_mut().zip(geometry.target.beacons_m.iter()) {
        *ri = ct * b;
    }
    r
}

/// Per-observation prediction, whitened by `L` (`LᵀL = R⁻¹`): the residual `L e` (log map,
/// see the module doc) and the tangent Jacobian `L ∂h/∂[X_r; σ]` (2x6).
struct Predicted {
    e_w: Vector2<f64>,
    jac_w: Matrix2x6<f64>,
}

/// The predicted direction of one observation and its log map at the measurement.
struct LogMap {
    /// Distance from the head, metres (eq 6.3).
    r: f64,
    /// Predicted chaser-frame direction `b̂`.
    r_hat: Vector3<f64>,
    /// `Tᵀb̂`, the projection on the tangent plane.
    p_t: Vector2<f64>,
    /// `|Tᵀb̂| = sin θ` and `b̃·b̂ = cos θ`.
    sin_t: f64,
    cos_t: f64,
    /// The angle between measurement and prediction.
    theta: f64,
}

/// Below this `sin θ` the residual falls back to first order (θ = 0, or π where the
/// direction of the error is undefined).
const SMALL_SIN: f64 = 1e-12;

impl LogMap {
    fn at(p: &Prepared, position_m: &Vector3<f64>, ct_r: &Vector3<f64>) -> Option<Self> {
        let rel = position_m + ct_r - p.head_m; // eq 6.2 numerator, from the head
        let r = rel.norm(); // eq 6.3
        if !(r > MIN_DISTANCE_M) || !r.is_finite() {
            return None;
        }
        let r_hat = rel / r;
        let p_t = p.m * r_hat;
        let sin_t = p_t.norm();
        let cos_t = p.b_chaser.dot(&r_hat);
        Some(Self {
            r,
            r_hat,
            p_t,
            sin_t,
            cos_t,
            theta: libm::atan2(sin_t, cos_t),
        })
    }

    /// `u = Tᵀb̂/|Tᵀb̂|`, the direction of the error on the tangent plane; `None` where
    /// `sin θ` is too small to give one.
    fn error_direction(&self) -> Option<Vector2<f64>> {
        (self.sin_t > SMALL_SIN).then(|| self.p_t / self.sin_t)
    }

    /// The residual `e = −θ u` (module doc), to first order `−Tᵀb̂` without a direction.
    fn residual(&self) -> Vector2<f64> {
        match self.error_direction() {
            Some(u) => -u * self.theta,
            None => -self.p_t,
        }
    }
}

fn predict(
    p: &Prepared,
    position_m: &Vector3<f64>,
    ct_r: &Vector3<f64>,
    d: &Matrix3<f64>,
) -> Option<Predicted> {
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

fn linearize(geometry: &Geometry, prepared: &[Prepared], pose: &Pose) -> Option<Linearization> {
    let (ct_r, d) = rotated_beacons(geometry, pose);
    let mut normal = Matrix6::zeros();
    let mut gradient = Vector6::zeros();
    let mut cost = 0.0;
    for p in prepared {
        let pr = predict(p, &pose.position_m, ct_r.get(p.beacon)?, d.get(p.beacon)?)?;
        add_gram_lower(&mut normal, &pr.jac_w);
        gradient += pr.jac_w.transpose() * pr.e_w;
        cost += 0.5 * pr.e_w.norm_squared(); // eq 6.4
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

/// Jacobi-scaled Cholesky of the normal matrix: `N = S⁻¹ (L Lᵀ) S⁻¹`, `S = diag(1/√N_jj)`.
/// Returns the factor, the scaling and the reciprocal condition estimate
/// `(min L_jj / max L_jj)²` of the scaled matrix.
fn factor(normal: &Matrix6<f64>) -> Option<(Cholesky<f64, nalgebra::Const<6>>, Vector6<f64>, f64)> {
    let mut s = Vector6::zeros();
    for (j, sj) in s.iter_mut().enumerate() {
        let njj = normal[(j, j)];
        if !(njj > 0.0) || !njj.is_finite() {
            return None;
        }
        *sj = 1.0 / libm::sqrt(njj);
    }
    let scaled = scale_both_sides(normal, &s);
    let chol = Cholesky::new(scaled)?;
    let l = chol.l_dirty();
    let mut lo = f64::INFINITY;
    let mut hi = 0.0f64;
    for j in 0..6 {
        let v = l[(j, j)];
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let rcond = if hi > 0.0 { (lo / hi) * (lo / hi) } else { 0.0 };
    Some((chol, s, rcond))
}

/// `S M S` for the diagonal `S = diag(s)`: entry `(i, j)` is `m_ij s_i s_j`, multiplied in
/// that order.
fn scale_both_sides(m: &Matrix6<f64>, s: &Vector6<f64>) -> Matrix6<f64> {
    let mut out = *m;
    for (mut column, sj) in out.column_iter_mut().zip(s.iter()) {
        for (x, si) in column.iter_mut().zip(s.iter()) {
            *x = *x * si * sj;
        }
    }
    out
}

fn covariance_from(chol: &Cholesky<f64, nalgebra::Const<6>>, s: &Vector6<f64>) -> Matrix6<f64> {
    scale_both_sides(&chol.inverse(), s)
}

/// The position and MRP parts of a `[X_r; σ]` step.
fn split_step(dx: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let [p0, p1, p2, s0, s1, s2]: [f64; 6] = (*dx).into();
    (Vector3::new(p0, p1, p2), Vector3::new(s0, s1, s2))
}

fn apply_step(pose: &Pose, dx: &Vector6<f64>, alpha: f64) -> Pose {
    let (dp, ds) = split_step(dx);
    let dp = dp * alpha;
    let ds = ds * alpha;
    // Shadow-set switch: keep |σ| ≤ 1 so the MRP stays far from its 360° singularity.
    Pose::new(
        pose.position_m + dp,
        Mrp(pose.attitude.vector() + ds).canonical(),
    )
}

fn residuals(
    geometry: &Geometry,
    obs: &[Observation],
    prepared: &[Prepared],
    pose: &Pose,
) -> Vec<Residual, MAX_OBS> {
    let ct_r = rotated_beacon_positions(geometry, pose);
    let mut out = Vec::new();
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
        let raw = match (
            pinhole::project(&o.los.unit_n, sensor.pinhole_h_raw),
            pinhole::project(&b_hat_n, sensor.pinhole_h_raw),
        ) {
            (Some(m), Some(h)) => Some([m[0] - h[0], m[1] - h[1]]),
            _ => None,
        };
        let _ = out.push(Residual {
            sensor: o.sensor,
            beacon: o.beacon,
            tangent_rad: e,
            raw,
            normalized_sq: (p.l * e).norm_squared(),
        });
    }
    out
}

fn failed(pose: Pose, status: SolveStatus, iterations: u8, cost: f64) -> Solution {
    Solution {
        pose,
        covariance: Matrix6::zeros(),
        covariance_mrp: Matrix6::zeros(),
        status,
        iterations,
        cost,
        rcond: 0.0,
        residuals: Vec::new(),
    }
}

/// The covariance `(HᵀR⁻¹H)⁻¹` of a normal matrix at `pose`, in `[X_r; σ]` and in
/// `[X_r; δθ]`, with the reciprocal condition estimate; `None` when it is below the
/// configured limit (or the matrix is not positive definite).
fn covariances(
    normal: &Matrix6<f64>,
    pose: &Pose,
    config: &SolverConfig,
) -> Option<(Matrix6<f64>, Matrix6<f64>, f64)> {
    let (chol, s, rcond) = factor(normal)?;
    if !(rcond >= config.min_rcond) {
        return None;
    }
    let covariance_mrp = covariance_from(&chol, &s);
    let covariance = mrp_covariance_to_rotation_vector(&pose.attitude, &covariance_mrp);
    Some((covariance_mrp, covariance, rcond))
}

/// The GLSDC covariance `(HᵀR⁻¹H)⁻¹` (section V.C; `H` of eqs 6.5-6.9) of `observations`
/// linearised at `pose` rather than at their own solution, in `[X_r; δθ]` like
/// [`Solution::covariance`]. The filter evaluates it at its prediction: the covariance
/// shrinks steeply with range, so evaluated at the fix it weighs fixes that fall short more
/// than fixes that fall long, a bias toward the chaser (docs/filter.md).
///
/// Errors are the status [`solve`] would report for the same input: bad observations, a
/// non-finite linearisation, or an ill-conditioned normal matrix.
pub fn covariance_at(
    geometry: &Geometry,
    observations: &[Observation],
    pose: &Pose,
    config: &SolverConfig,
) -> Result<Matrix6<f64>, SolveStatus> {
    let pose = Pose::new(pose.position_m, pose.attitude.canonical());
    if !finite3(&pose.position_m) || !finite3(pose.attitude.vector()) {
        return Err(SolveStatus::NonFinite);
    }
    let prepared = prepare(geometry, observations)?;
    let lin = linearize(geometry, &prepared, &pose).ok_or(SolveStatus::NonFinite)?;
    covariances(&lin.normal, &pose, config)
        .map(|(_, covariance, _)| covariance)
        .ok_or(SolveStatus::IllConditioned)
}

/// Solves the pose by GLSDC (chapter VI): iterates eq 5.39 from `initial` with a step guard
/// (MRP and position step limits, then halving until the cost eq 6.4 does not increase).
///
/// Never panics; every failure is a [`SolveStatus`]. On failure the pose is the last valid
/// iterate (or `initial`) and the covariance is zero.
pub fn solve(
    geometry: &Geometry,
    observations: &[Observation],
    initial: &Pose,
    config: &SolverConfig,
) -> Solution {
    let start = Pose::new(initial.position_m, initial.attitude.canonical());
    if config.validate().is_err() {
        return failed(start, SolveStatus::InvalidInput, 0, f64::INFINITY);
    }
    if !finite3(&start.position_m) || !finite3(start.attitude.vector()) {
        return failed(start, SolveStatus::NonFinite, 0, f64::INFINITY);
    }
    let prepared = match prepare(geometry, observations) {
        Ok(p) => p,
        Err(status) => return failed(start, status, 0, f64::INFINITY),
    };
    let Some(mut lin) = linearize(geometry, &prepared, &start) else {
        return failed(start, SolveStatus::NonFinite, 0, f64::INFINITY);
    };
    let problem = Problem {
        geometry,
        prepared: &prepared,
        config,
    };
    let mut pose = start;
    let mut status = SolveStatus::MaxIterations;
    let mut iterations = 0u8;
    while iterations < config.max_iterations {
        iterations += 1;
        match problem.step(&mut pose, &mut lin) {
            Ok(false) => {}
            Ok(true) => {
                status = SolveStatus::Converged;
                break;
            }
            Err(failure) => return failed(pose, failure, iterations, lin.cost),
        }
    }
    // Covariance (HᵀR⁻¹H)⁻¹ at the final iterate (section V.C).
    let Some((covariance_mrp, covariance, rcond)) = covariances(&lin.normal, &pose, config) else {
        return failed(pose, SolveStatus::IllConditioned, iterations, lin.cost);
    };
    let residuals = residuals(geometry, observations, &prepared, &pose);
    Solution {
        pose,
        covariance,
        covariance_mrp,
        status,
        iterations,
        cost: lin.cost,
        rcond,
        residuals,
    }
}

/// What the iteration holds fixed: the geometry, the reduced observations, the limits.
struct Problem<'a> {
    geometry: &'a Geometry,
    prepared: &'a [Prepared],
    config: &'a SolverConfig,
}

impl Problem<'_> {
    /// One guarded Gauss-Newton step (eq 5.39) from `pose`, whose linearisation is `lin`;
    /// both move to the accepted iterate. `Ok(true)` when the solve has converged, `Err`
    /// with the status to report when it cannot go on (`pose` and `lin` are then the
    /// iterate to report with it).
    fn step(&self, pose: &mut Pose, lin: &mut Linearization) -> Result<bool, SolveStatus> {
        let config = self.config;
        let (chol, s, rcond) = factor(&lin.normal).ok_or(SolveStatus::IllConditioned)?;
        if !(rcond >= config.min_rcond) {
            return Err(SolveStatus::IllConditioned);
        }
        // eq 5.39: Δx = (HᵀR⁻¹H)⁻¹ HᵀR⁻¹ Δy, solved in the scaled variables.
        let scaled_g = lin.gradient.component_mul(&s);
        let dx = chol.solve(&scaled_g).component_mul(&s);
        if !dx.iter().all(|x| x.is_finite()) {
            return Err(SolveStatus::NonFinite);
        }
        let (dp, ds) = split_step(&dx);
        let (dp, ds) = (dp.norm(), ds.norm());
        let range = pose.position_m.norm();
        // Δxᵀ N Δx = Δxᵀ g (Δx = N⁻¹ g): the squared step length in standard deviations of
        // the solution's own covariance (section V.C).
        let step_sigma_sq = lin.gradient.dot(&dx);
        let converged = (ds <= config.tolerance && dp <= config.tolerance * range.max(1e-3))
            || step_sigma_sq <= config.step_sigma_tolerance * config.step_sigma_tolerance;
        // At the floor of floating-point resolution the cost stops falling before the step
        // meets a tight tolerance; a step this small is then accepted as converged.
        let near = ds <= STAGNATION_STEP && dp <= STAGNATION_STEP * range.max(1e-3);
        let alpha = self.step_limit(dp, ds, range);
        let stagnated = match self.halve_until_descent(pose, lin, &dx, alpha) {
            Some((trial, l)) => {
                let stalled = near && lin.cost - l.cost <= 1e-14 * lin.cost;
                *pose = trial;
                *lin = l;
                stalled
            }
            None if converged || near => return Ok(true),
            None => return Err(SolveStatus::Diverged),
        };
        if !(pose.position_m.norm() <= config.max_range_m) {
            return Err(SolveStatus::Diverged);
        }
        Ok(converged || stagnated)
    }

    /// Step guard, part 1: the fraction of the step that keeps the MRP step and the
    /// position step (relative to the range) within their limits.
    fn step_limit(&self, dp: f64, ds: f64, range: f64) -> f64 {
        let config = self.config;
        let mut alpha = 1.0f64;
        if ds > config.max_mrp_step {
            alpha = alpha.min(config.max_mrp_step / ds);
        }
        let max_dp = config.max_position_step_ratio * range.max(1e-2);
        if dp > max_dp {
            alpha = alpha.min(max_dp / dp);
        }
        alpha
    }

    /// Step guard, part 2: halve the step from `alpha` until the cost does not increase;
    /// the accepted iterate and its linearisation, or `None` after `max_halvings`.
    fn halve_until_descent(
        &self,
        pose: &Pose,
        lin: &Linearization,
        dx: &Vector6<f64>,
        mut alpha: f64,
    ) -> Option<(Pose, Linearization)> {
        for _ in 0..=self.config.max_halvings {
            let trial = apply_step(pose, dx, alpha);
            if let Some(l) = linearize(self.geometry, self.prepared, &trial) {
                if l.cost <= lin.cost {
                    return Some((trial, l));
                }
            }
            alpha *= 0.5;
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

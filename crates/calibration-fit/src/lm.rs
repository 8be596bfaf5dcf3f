//! A dense Levenberg-Marquardt solver for the weighted least-squares costs of the pin-hole
//! fit (eq 4.2) and the detailed-model fit (eqs 5.25-5.26).
//!
//! The problem supplies whitened residuals `r(p)` (so the cost is `J = r^T r`, eq 5.25 with
//! the measurement weights folded in) and their Jacobian. The step solves
//! `(A + mu diag(A)) dp = -J^T r` with `A = J^T J` (Marquardt's scaling, which makes the
//! iteration insensitive to the very different magnitudes of, e.g., the King coefficients
//! beta_1..beta_5 of Table XXII). The parameter covariance at the solution is
//! `s^2 A^-1` with `s^2 = cost / (m - n)`, the usual estimate that stays honest when the
//! model does not reach the noise floor (Table XVII's real-sensor residuals).

use nalgebra::{DMatrix, DVector};

/// A least-squares problem in whitened residuals.
pub trait Problem {
    /// Number of parameters.
    fn parameters(&self) -> usize;
    /// Number of residuals.
    fn residuals(&self) -> usize;
    /// Fills `out` (length [`Problem::residuals`]) with the whitened residuals at `p`.
    fn residual(&self, p: &DVector<f64>, out: &mut DVector<f64>) -> Result<(), String>;
    /// Fills `jac` (residuals x parameters) with d residual / d p at `p`.
    fn jacobian(&self, p: &DVector<f64>, jac: &mut DMatrix<f64>) -> Result<(), String>;
}

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmOptions {
    /// Iteration cap (accepted plus rejected steps).
    pub max_iterations: usize,
    /// Stop when the relative cost decrease of an accepted step is below this.
    pub cost_tolerance: f64,
    /// Stop when every scaled step component is below this.
    pub step_tolerance: f64,
    /// Initial damping.
    pub initial_damping: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            cost_tolerance: 1e-10,
            step_tolerance: 1e-9,
            initial_damping: 1e-3,
        }
    }
}

/// The result of a fit.
#[derive(Clone, Debug, PartialEq)]
pub struct LmSolution {
    /// Parameters at the minimum.
    pub parameters: DVector<f64>,
    /// Cost `r^T r` (chi-square when the residuals are whitened by the true noise).
    pub cost: f64,
    /// Cost at the start.
    pub initial_cost: f64,
    /// Residuals at the minimum.
    pub residuals: DVector<f64>,
    /// `(J^T J)^-1`, unscaled (the covariance if the weights are the true noise).
    pub inverse_normal: DMatrix<f64>,
    /// `J^T J` at the minimum (the information matrix if the weights are the true noise).
    pub normal: DMatrix<f64>,
    /// Degrees of freedom `m - n`.
    pub dof: usize,
    /// Jacobian evaluations (accepted steps).
    pub iterations: usize,
    /// Whether a tolerance, not the cap, stopped the iteration.
    pub converged: bool,
}

impl LmSolution {
    /// `cost / dof`: about 1 at the noise floor.
    pub fn reduced_chi2(&self) -> f64 {
        if self.dof == 0 {
            f64::NAN
        } else {
            self.cost / self.dof as f64
        }
    }

    /// Parameter covariance `s^2 (J^T J)^-1`, `s^2 = max(cost/dof, 1)`: the formal
    /// covariance at the noise floor, inflated by the misfit otherwise.
    pub fn covariance(&self) -> DMatrix<f64> {
        let s2 = self.reduced_chi2();
        let s2 = if s2.is_finite() { s2.max(1.0) } else { 1.0 };
        &self.inverse_normal * s2
    }

    /// 1-sigma of each parameter from [`LmSolution::covariance`].
    pub fn sigmas(&self) -> DVector<f64> {
        let c = self.covariance();
        DVector::from_iterator(c.nrows(), (0..c.nrows()).map(|i| c[(i, i)].max(0.0).sqrt()))
    }
}

/// Runs Levenberg-Marquardt from `start`.
pub fn solve<P: Problem>(
    problem: &P,
    start: DVector<f64>,
    opts: &LmOptions,
) -> Result<LmSolution, String> {
    let n = problem.parameters();
    let m = problem.residuals();
    if start.len() != n {
        return Err(format!(
            "start has {} parameters, expected {n}",
            start.len()
        ));
    }
    if m < n {
        return Err(format!("{m} residuals cannot determine {n} parameters"));
    }
    let mut p = start;
    let mut r = DVector::zeros(m);
    problem.residual(&p, &mut r)?;
    let mut cost = r.norm_squared();
    if !cost.is_finite() {
        return Err("non-finite cost at the start".into());
    }
    let initial_cost = cost;
    let mut jac = DMatrix::zeros(m, n);
    let mut trial_r = DVector::zeros(m);
    let mut mu = opts.initial_damping;
    let mut iterations = 0;
    let mut converged = false;
    let mut need_jacobian = true;
    let mut a = DMatrix::zeros(n, n);
    let mut grad = DVector::zeros(n);
    let mut evaluations = 0;
    while evaluations < opts.max_iterations {
        evaluations += 1;
        if need_jacobian {
            problem.jacobian(&p, &mut jac)?;
            a = jac.tr_mul(&jac);
            grad = jac.tr_mul(&r);
            iterations += 1;
            need_jacobian = false;
        }
        let mut damped = a.clone();
        for i in 0..n {
            damped[(i, i)] += mu * a[(i, i)].max(1e-300);
        }
        let Some(chol) = damped.cholesky() else {
            mu *= 10.0;
            continue;
        };
        let step = chol.solve(&(-&grad));
        let trial = &p + &step;
        let ok = problem.residual(&trial, &mut trial_r).is_ok();
        let trial_cost = if ok {
            trial_r.norm_squared()
        } else {
            f64::INFINITY
        };
        if trial_cost.is_finite() && trial_cost < cost {
            let rel = (cost - trial_cost) / cost.max(1e-300);
            let small_step = (0..n).all(|i| {
                step[i].abs() * a[(i, i)].sqrt() <= opts.step_tolerance * (1.0 + cost.sqrt())
            });
            p = trial;
            std::mem::swap(&mut r, &mut trial_r);
            cost = trial_cost;
            mu = (mu / 10.0).max(1e-12);
            need_jacobian = true;
            if rel < opts.cost_tolerance || small_step {
                converged = true;
                break;
            }
        } else {
            mu *= 10.0;
            if mu > 1e12 {
                // No descent direction left: at the minimum to machine precision.
                converged = true;
                break;
            }
        }
    }
    problem.jacobian(&p, &mut jac)?;
    let a = jac.tr_mul(&jac);
    let inverse_normal = scaled_inverse(&a).ok_or("normal matrix is singular")?;
    Ok(LmSolution {
        parameters: p,
        cost,
        initial_cost,
        residuals: r,
        inverse_normal,
        normal: a,
        dof: m - n,
        iterations,
        converged,
    })
}

/// Inverse of a symmetric positive-definite matrix after scaling it to unit diagonal
/// (Jacobi scaling), which keeps the Cholesky factor accurate when the parameters differ
/// by many orders of magnitude.
pub fn scaled_inverse(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let d: Vec<f64> = (0..n)
        .map(|i| {
            let v = a[(i, i)];
            if v > 0.0 && v.is_finite() {
                1.0 / v.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let scaled = DMatrix::from_fn(n, n, |r, c| a[(r, c)] * d[r] * d[c]);
    let inv = scaled.cholesky()?.inverse();
    Some(DMatrix::from_fn(n, n, |r, c| inv[(r, c)] * d[r] * d[c]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y = a exp(b t) + c with known Gaussian-like deterministic noise.
    struct Exp {
        t: Vec<f64>,
        y: Vec<f64>,
        sigma: f64,
    }

    impl Problem for Exp {
        fn parameters(&self) -> usize {
            3
        }
        fn residuals(&self) -> usize {
            self.t.len()
        }
        fn residual(&self, p: &DVector<f64>, out: &mut DVector<f64>) -> Result<(), String> {
            for (i, (&t, &y)) in self.t.iter().zip(&self.y).enumerate() {
                out[i] = (y - (p[0] * (p[1] * t).exp() + p[2])) / self.sigma;
            }
            Ok(())
        }
        fn jacobian(&self, p: &DVector<f64>, j: &mut DMatrix<f64>) -> Result<(), String> {
            for (i, &t) in self.t.iter().enumerate() {
                let e = (p[1] * t).exp();
                j[(i, 0)] = -e / self.sigma;
                j[(i, 1)] = -p[0] * t * e / self.sigma;
                j[(i, 2)] = -1.0 / self.sigma;
            }
            Ok(())
        }
    }

    #[test]
    fn recovers_exponential_within_three_sigma() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let truth = [2.0, -1.3, 0.5];
        let sigma = 0.01;
        let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.02).collect();
        let y = t
            .iter()
            .map(|&t| {
                let n: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
                truth[0] * (truth[1] * t).exp() + truth[2] + sigma * n
            })
            .collect();
        let prob = Exp { t, y, sigma };
        let sol = solve(
            &prob,
            DVector::from_vec(vec![1.0, -0.5, 0.0]),
            &LmOptions::default(),
        )
        .unwrap();
        assert!(sol.converged);
        let s = sol.sigmas();
        for k in 0..3 {
            assert!(
                (sol.parameters[k] - truth[k]).abs() < 3.0 * s[k],
                "param {k}: {} vs {} (sigma {})",
                sol.parameters[k],
                truth[k],
                s[k]
            );
        }
        // Noise floor: chi-square per degree of freedom within 3 sigma of 1.
        let dof = sol.dof as f64;
        assert!((sol.reduced_chi2() - 1.0).abs() < 3.0 * (2.0 / dof).sqrt());
    }

    #[test]
    fn rejects_underdetermined() {
        let prob = Exp {
            t: vec![0.0, 1.0],
            y: vec![1.0, 2.0],
            sigma: 1.0,
        };
        assert!(solve(&prob, DVector::zeros(3), &LmOptions::default()).is_err());
    }
}

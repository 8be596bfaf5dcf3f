//! Stage 2: the detailed-model fit of one sensitivity level (section V.B.2).
//!
//! Unknowns (eqs 5.19-5.23, `d` known from Table XXIII or a measurement, eq 5.24):
//! `l = [eps_1..4, s_I1..4]` (eq 5.20), `g = [g22 g33 g44]` (eq 5.21, g11 = 1), `lambda =
//! [phi_1..4, rho_1..4]` (eq 5.22), `beta_1..5` (eq 5.23, beta_0 = 1) and `o` (Table XXIV):
//! 25 parameters. The model values `X^, Y^` are the crate's detailed forward model (eqs
//! 5.10-5.18 with B.2-B.3), evaluated from a [`CalibrationTable`] built from the parameter
//! vector; the cost is eqs 5.25-5.26 weighted by the covariance of each 100-sample mean
//! (see [`crate::points`]), minimised by Levenberg-Marquardt ([`crate::lm`]) with a
//! central-difference Jacobian.
//!
//! Power-cycle sessions: each session `s` adds an X/Y offset `(a_s, b_s)` to every point it
//! recorded (the whole-field shift of section V.A.2), estimated jointly with the model. A
//! common offset of all sessions is nearly degenerate with `eps` (it shifts the whole
//! field), so the offsets carry the prior of eq 5.9, `a_s ~ N(0, 46.5^2)`, `b_s ~ N(0,
//! 50.3^2)`, as pseudo-measurements. The intensity factor of each session (k_sigma_b) is
//! removed when `I_scale` (eq B.4) is estimated after the X/Y fit: per session the
//! least-squares ratio of measured to modelled intensity, `I_scale` their mean.

use nalgebra::{DMatrix, DVector, Vector2};
use northstar_model::{forward_in, noise, pinhole, CalibrationTable};

use crate::lm::{self, LmOptions, Problem};
use crate::points::FitPoint;

/// Number of fitted model parameters.
pub const MODEL_PARAMETERS: usize = 25;

/// Parameter names in vector order (Tables XIX-XXII, XXIV).
pub const PARAMETER_NAMES: [&str; MODEL_PARAMETERS] = [
    "eps_1", "eps_2", "eps_3", "eps_4", "s_I1", "s_I2", "s_I3", "s_I4", "g_22", "g_33", "g_44",
    "phi_11", "phi_12", "phi_13", "phi_14", "rho_11", "rho_12", "rho_13", "rho_14", "beta_1",
    "beta_2", "beta_3", "beta_4", "beta_5", "o",
];

/// King's polynomial is in degrees (eq 3.13); the fit works on `beta_k * 60^k`, which are
/// all of order one, so finite-difference steps and damping treat them alike.
const BETA_SCALE_DEG: f64 = 60.0;

fn beta_scale(k: usize) -> f64 {
    BETA_SCALE_DEG.powi(k as i32)
}

/// The table's 25 fitted values in vector order, physical units (beta unscaled).
pub fn table_parameters(t: &CalibrationTable) -> [f64; MODEL_PARAMETERS] {
    let mut p = [0.0; MODEL_PARAMETERS];
    p[0..4].copy_from_slice(&t.epsilon);
    p[4..8].copy_from_slice(&t.s_i);
    p[8..11].copy_from_slice(&t.g[1..4]);
    p[11..15].copy_from_slice(&t.phi_rad);
    p[15..19].copy_from_slice(&t.rho_rad);
    p[19..24].copy_from_slice(&t.beta[1..6]);
    p[24] = t.o;
    p
}

/// Internal (scaled) vector of a table.
fn pack(t: &CalibrationTable) -> [f64; MODEL_PARAMETERS] {
    let mut p = table_parameters(t);
    for k in 1..6 {
        p[18 + k] *= beta_scale(k);
    }
    p
}

/// A table from an internal vector; level, `d`, `g11`, `beta_0` and `I_scale` from `base`.
fn unpack(base: &CalibrationTable, p: &[f64]) -> CalibrationTable {
    let mut t = *base;
    t.epsilon.copy_from_slice(&p[0..4]);
    t.s_i.copy_from_slice(&p[4..8]);
    t.g[1..4].copy_from_slice(&p[8..11]);
    t.phi_rad.copy_from_slice(&p[11..15]);
    t.rho_rad.copy_from_slice(&p[15..19]);
    for k in 1..6 {
        t.beta[k] = p[18 + k] / beta_scale(k);
    }
    t.o = p[24];
    t
}

/// Prior 1-sigma of the session offsets, eq 5.9.
const OFFSET_PRIOR_RAW: [f64; 2] = [noise::SIGMA_XBIAS_RAW, noise::SIGMA_YBIAS_RAW];

struct DetailedProblem<'a> {
    base: CalibrationTable,
    points: &'a [FitPoint],
    sessions: usize,
    estimate_offsets: bool,
}

impl DetailedProblem<'_> {
    fn offsets_len(&self) -> usize {
        if self.estimate_offsets {
            2 * self.sessions
        } else {
            0
        }
    }

    fn offset(&self, p: &DVector<f64>, fp: &FitPoint) -> Vector2<f64> {
        if self.estimate_offsets {
            let j = MODEL_PARAMETERS + 2 * fp.session_index;
            Vector2::new(p[j], p[j + 1])
        } else {
            Vector2::zeros()
        }
    }
}

fn model_xy(t: &CalibrationTable, fp: &FitPoint) -> Result<Vector2<f64>, String> {
    forward_in(t, &fp.led_n_in, &fp.led)
        .map(|m| Vector2::new(m.x, m.y))
        .map_err(|e| format!("forward model at LED {} h={}: {e}", fp.led_id, fp.height_in))
}

impl Problem for DetailedProblem<'_> {
    fn parameters(&self) -> usize {
        MODEL_PARAMETERS + self.offsets_len()
    }

    fn residuals(&self) -> usize {
        2 * self.points.len() + self.offsets_len()
    }

    fn residual(&self, p: &DVector<f64>, out: &mut DVector<f64>) -> Result<(), String> {
        let t = unpack(&self.base, &p.as_slice()[..MODEL_PARAMETERS]);
        for (k, fp) in self.points.iter().enumerate() {
            let e = fp.xy_raw - model_xy(&t, fp)? - self.offset(p, fp);
            let w = fp.whiten * e;
            out[2 * k] = w.x;
            out[2 * k + 1] = w.y;
        }
        let base = 2 * self.points.len();
        for j in 0..self.offsets_len() {
            out[base + j] = p[MODEL_PARAMETERS + j] / OFFSET_PRIOR_RAW[j % 2];
        }
        Ok(())
    }

    fn jacobian(&self, p: &DVector<f64>, jac: &mut DMatrix<f64>) -> Result<(), String> {
        jac.fill(0.0);
        let model = &p.as_slice()[..MODEL_PARAMETERS];
        let mut plus = [0.0; MODEL_PARAMETERS];
        let mut minus = [0.0; MODEL_PARAMETERS];
        for j in 0..MODEL_PARAMETERS {
            let h = 1e-6 * model[j].abs().max(0.05);
            plus.copy_from_slice(model);
            minus.copy_from_slice(model);
            plus[j] += h;
            minus[j] -= h;
            let tp = unpack(&self.base, &plus);
            let tm = unpack(&self.base, &minus);
            for (k, fp) in self.points.iter().enumerate() {
                let d = (model_xy(&tp, fp)? - model_xy(&tm, fp)?) / (2.0 * h);
                let w = -(fp.whiten * d);
                jac[(2 * k, j)] = w.x;
                jac[(2 * k + 1, j)] = w.y;
            }
        }
        if self.estimate_offsets {
            for (k, fp) in self.points.iter().enumerate() {
                let j = MODEL_PARAMETERS + 2 * fp.session_index;
                for c in 0..2 {
                    jac[(2 * k, j + c)] = -fp.whiten[(0, c)];
                    jac[(2 * k + 1, j + c)] = -fp.whiten[(1, c)];
                }
            }
            let base = 2 * self.points.len();
            for j in 0..self.offsets_len() {
                jac[(base + j, MODEL_PARAMETERS + j)] = 1.0 / OFFSET_PRIOR_RAW[j % 2];
            }
        }
        Ok(())
    }
}

/// Stage-2 settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stage2Options {
    /// Estimate per-session X/Y offsets (section V.A.2). Default true.
    pub estimate_offsets: bool,
    /// Solver settings.
    pub lm: LmOptions,
}

impl Default for Stage2Options {
    fn default() -> Self {
        Self {
            estimate_offsets: true,
            lm: LmOptions::default(),
        }
    }
}

/// The power-cycle shift of one session as estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SessionOffset {
    /// Session id from the file.
    pub session: u32,
    /// X, Y offset, raw units.
    pub offset_raw: [f64; 2],
    /// 1-sigma of the offset.
    pub sigma_raw: [f64; 2],
    /// Measured / modelled intensity of the session relative to the fitted `I_scale`.
    pub i_factor: f64,
}

/// Table XVII row set for one level, plus the noise floor for comparison.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResidualSummary {
    /// Points in the fit.
    pub points: u32,
    /// X residual RMS, raw.
    pub x_rms_raw: f64,
    /// Y residual RMS, raw.
    pub y_rms_raw: f64,
    /// RMS angle between the pin-hole directions (eq 4.1, H of Table XVI) of measured and
    /// modelled X, Y, degrees.
    pub angle_rms_deg: f64,
    /// RMS of the 1-sigma noise of the X means (what a perfect model would leave).
    pub x_noise_floor_raw: f64,
    /// Same for Y.
    pub y_noise_floor_raw: f64,
    /// Weighted cost per degree of freedom (1 at the noise floor).
    pub reduced_chi2: f64,
}

/// Result of a stage-2 fit.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage2Fit {
    /// The fitted table (d and the level from the start table, I_scale estimated).
    pub table: CalibrationTable,
    /// The 25 parameters in [`PARAMETER_NAMES`] order (physical units).
    pub parameters: [f64; MODEL_PARAMETERS],
    /// Their 1-sigma (physical units).
    pub sigmas: [f64; MODEL_PARAMETERS],
    /// Covariance of the 25 parameters (physical units).
    pub covariance: DMatrix<f64>,
    /// Information matrix of the 25 parameters in the fit's internal units (beta_k scaled
    /// by 60^k), with the session offsets marginalised (Schur complement) and the misfit
    /// scale applied: the inverse of the internal covariance, computed without inverting
    /// it (it is ill-conditioned: the King coefficients are strongly correlated).
    pub information_internal: DMatrix<f64>,
    /// 1-sigma of I_scale (spread of the session factors over sqrt(sessions)).
    pub i_scale_sigma: f64,
    /// Session offsets (empty if not estimated).
    pub sessions: Vec<SessionOffset>,
    /// Table XVII residuals.
    pub residuals: ResidualSummary,
    /// X, Y residual of each point after the fit (raw), in point order.
    pub point_residuals_raw: Vec<[f64; 2]>,
    /// LM iterations.
    pub iterations: usize,
    /// Whether LM converged.
    pub converged: bool,
    /// Cost at the start (weighted).
    pub initial_cost: f64,
}

/// Fits one level. `start` supplies the initial guess and the known `d`; `points` must be
/// of that level (see [`crate::points::fit_points`]), `session_ids` their dense session
/// numbering.
pub fn fit_level(
    start: &CalibrationTable,
    points: &[FitPoint],
    session_ids: &[u32],
    opts: &Stage2Options,
) -> Result<Stage2Fit, String> {
    if points.len() < MODEL_PARAMETERS {
        return Err(format!(
            "level {}: {} points cannot determine {MODEL_PARAMETERS} parameters",
            start.level.number(),
            points.len()
        ));
    }
    let problem = DetailedProblem {
        base: *start,
        points,
        sessions: session_ids.len(),
        estimate_offsets: opts.estimate_offsets,
    };
    let mut p0 = DVector::zeros(problem.parameters());
    p0.as_mut_slice()[..MODEL_PARAMETERS].copy_from_slice(&pack(start));
    let sol = lm::solve(&problem, p0, &opts.lm)?;
    let mut table = unpack(start, &sol.parameters.as_slice()[..MODEL_PARAMETERS]);

    // Covariance back to physical units (beta rescaled).
    let cov_all = sol.covariance();
    let mut covariance = cov_all
        .view((0, 0), (MODEL_PARAMETERS, MODEL_PARAMETERS))
        .into_owned();
    let unit: Vec<f64> = (0..MODEL_PARAMETERS)
        .map(|j| {
            if (19..24).contains(&j) {
                1.0 / beta_scale(j - 18)
            } else {
                1.0
            }
        })
        .collect();
    for r in 0..MODEL_PARAMETERS {
        for c in 0..MODEL_PARAMETERS {
            covariance[(r, c)] *= unit[r] * unit[c];
        }
    }
    let sigmas = core::array::from_fn(|j| covariance[(j, j)].max(0.0).sqrt());
    let information_internal = marginal_information(&sol.normal, MODEL_PARAMETERS)
        .ok_or("offset block of the normal matrix is singular")?
        / sol.reduced_chi2().max(1.0);

    // Residuals in raw units, offsets removed.
    let offsets: Vec<Vector2<f64>> = points
        .iter()
        .map(|fp| problem.offset(&sol.parameters, fp))
        .collect();
    let mut point_residuals_raw = Vec::with_capacity(points.len());
    let h = pinhole::h_for(start.level);
    let (mut sx, mut sy, mut sa, mut nx, mut ny) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (fp, off) in points.iter().zip(&offsets) {
        let m = model_xy(&table, fp)?;
        let meas = fp.xy_raw - off;
        let e = meas - m;
        point_residuals_raw.push([e.x, e.y]);
        sx += e.x * e.x;
        sy += e.y * e.y;
        nx += fp.cov_mean_xy[(0, 0)];
        ny += fp.cov_mean_xy[(1, 1)];
        if let (Some(a), Some(b)) = (
            pinhole::direction(meas.x, meas.y, h),
            pinhole::direction(m.x, m.y, h),
        ) {
            let ang = a.cross(&b).norm().atan2(a.dot(&b));
            sa += ang * ang;
        }
    }
    let n = points.len() as f64;

    // I_scale (eq B.4) with the session intensity factors removed.
    let mut unit_scale = table;
    unit_scale.i_scale = 1.0;
    let mut num = vec![0.0; session_ids.len().max(1)];
    let mut den = vec![0.0; session_ids.len().max(1)];
    for fp in points {
        let m = forward_in(&unit_scale, &fp.led_n_in, &fp.led).map_err(|e| e.to_string())?;
        num[fp.session_index] += fp.i_raw * m.i;
        den[fp.session_index] += m.i * m.i;
    }
    let ratios: Vec<f64> = num
        .iter()
        .zip(&den)
        .filter(|(_, d)| **d > 0.0)
        .map(|(a, d)| a / d)
        .collect();
    let k = ratios.len().max(1) as f64;
    let i_scale = ratios.iter().sum::<f64>() / k;
    let i_scale_sigma = if ratios.len() > 1 {
        (ratios.iter().map(|r| (r - i_scale).powi(2)).sum::<f64>() / (k - 1.0)).sqrt() / k.sqrt()
    } else {
        0.0
    };
    if i_scale.is_finite() && i_scale > 0.0 {
        table.i_scale = i_scale;
    }

    let sig_all = sol.sigmas();
    let sessions = if opts.estimate_offsets {
        session_ids
            .iter()
            .enumerate()
            .map(|(s, &id)| {
                let j = MODEL_PARAMETERS + 2 * s;
                let f = if den[s] > 0.0 {
                    num[s] / den[s] / table.i_scale
                } else {
                    1.0
                };
                SessionOffset {
                    session: id,
                    offset_raw: [sol.parameters[j], sol.parameters[j + 1]],
                    sigma_raw: [sig_all[j], sig_all[j + 1]],
                    i_factor: f,
                }
            })
            .collect()
    } else {
        Vec::new()
    };

    Ok(Stage2Fit {
        table,
        parameters: table_parameters(&table),
        sigmas,
        covariance,
        information_internal,
        i_scale_sigma,
        sessions,
        residuals: ResidualSummary {
            points: points.len() as u32,
            x_rms_raw: (sx / n).sqrt(),
            y_rms_raw: (sy / n).sqrt(),
            angle_rms_deg: (sa / n).sqrt().to_degrees(),
            x_noise_floor_raw: (nx / n).sqrt(),
            y_noise_floor_raw: (ny / n).sqrt(),
            reduced_chi2: sol.reduced_chi2(),
        },
        point_residuals_raw,
        iterations: sol.iterations,
        converged: sol.converged,
        initial_cost: sol.initial_cost,
    })
}

/// Subtracts the fitted session offsets from the points (for the stage-1 pin-hole fit).
pub fn remove_offsets(points: &[FitPoint], sessions: &[SessionOffset]) -> Vec<FitPoint> {
    points
        .iter()
        .map(|fp| {
            let mut q = *fp;
            if let Some(s) = sessions.get(fp.session_index) {
                q.xy_raw -= Vector2::new(s.offset_raw[0], s.offset_raw[1]);
            }
            q
        })
        .collect()
}

/// Information of the first `k` parameters with the others marginalised:
/// `A_kk - A_ko A_oo^-1 A_ok`.
fn marginal_information(a: &DMatrix<f64>, k: usize) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let a_kk = a.view((0, 0), (k, k)).into_owned();
    if n == k {
        return Some(a_kk);
    }
    let a_ko = a.view((0, k), (k, n - k)).into_owned();
    let a_oo = a.view((k, k), (n - k, n - k)).into_owned();
    let chol = a_oo.cholesky()?;
    let x = chol.solve(&a_ko.transpose());
    Some(a_kk - a_ko * x)
}

/// Normalised estimation error squared of the 25 parameters against a truth table:
/// `e^T C^-1 e`, chi-square with 25 degrees of freedom if the covariance is right.
/// Computed with the information matrix, so the strong correlations of the King
/// coefficients do not need an inversion.
pub fn parameter_nees(fit: &Stage2Fit, truth: &CalibrationTable) -> f64 {
    let fitted = pack(&fit.table);
    let t = pack(truth);
    let e = DVector::from_iterator(
        MODEL_PARAMETERS,
        (0..MODEL_PARAMETERS).map(|j| fitted[j] - t[j]),
    );
    e.dot(&(&fit.information_internal * &e))
}

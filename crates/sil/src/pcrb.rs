//! The posterior Cramér-Rao bound (PCRB) of the navigation filter along a run's truth: the
//! smallest mean square error any estimator of the filter's state could reach with the
//! filter's own motion model and the pose fixes the run actually had (issue 17, item 3).
//!
//! Tichavsky, Muravchik and Nehorai 1998 ("Posterior Cramér-Rao bounds for discrete-time
//! nonlinear filtering", IEEE TSP 46(5)), eq 21: the information matrix of the state obeys
//! `J_{k+1} = D22 − D21 (J_k + D11)⁻¹ D12`. For a motion `x_{k+1} = f(x_k) + w_k` with
//! Gaussian `w_k ~ N(0, Q_k)` and a measurement of information `E[Hᵀ R⁻¹ H]`, their
//! section IV.B gives `D11 = E[Fᵀ Q⁻¹ F]`, `D12 = −E[Fᵀ] Q⁻¹`, `D22 = Q⁻¹ + E[Hᵀ R⁻¹ H]`,
//! and the matrix inversion lemma turns the recursion into
//!
//! ```text
//! J_{k+1} = (Q_k + F_k J_k⁻¹ F_kᵀ)⁻¹ + E[H_{k+1}ᵀ R_{k+1}⁻¹ H_{k+1}]
//! ```
//!
//! ([`predict`], then [`add_fix_information`]). The expectations are over the truth; a SIL
//! truth is one deterministic trajectory, so they are evaluated on it (`F` at the true
//! target rate, the fix information at the true pose).
//!
//! - Motion: the filter's (`nav_filter::propagation`): the Clohessy-Wiltshire transition
//!   (constant velocity at `n = 0`) with its white-acceleration noise, the attitude error
//!   transition `δθ̇ = −[ω×]δθ + δω` with its white angular acceleration noise, the densities
//!   of the filter configuration the scenario runs ([`filter_config`]).
//! - Measurement: the GLSDC fix's Fisher information `Hᵀ R⁻¹ H` of eqs 6.5-6.9, i.e. the
//!   inverse of `glsdc::covariance_at` at the true pose, built from noise-free lines of sight
//!   ([`FixModel`]), only at cycles where a fix converged, with the beacons each sensor
//!   actually reported that cycle (`PoseSample::views`).
//! - Start: at the first fix, the filter's initialisation (the fix's covariance for position
//!   and attitude, `init_velocity_sigma_m_s` and `init_rate_sigma_rad_s` for the rest).
//! - Cost: the report runs [`Method::Fast`]: GLSDC's covariance is evaluated only at knots
//!   along the truth and extrapolated between them ([`FIX_EXTRAPOLATION_RANGE_FRACTION`]),
//!   `F J⁻¹ Fᵀ` skips the zeros of `F` ([`predict_sparse`]) and the fix is added in
//!   square-root form ([`add_fix_information_sqrt`]); tests hold it within 1 % of
//!   [`Method::Reference`] (docs/performance.md, "SIL speed after issue 17").
//!
//! The truth follows its trajectory exactly, without the random accelerations the filter's
//! model (and so this bound) assumes; a filter can therefore come below the bound on one
//! deterministic trajectory (docs/filter.md, "Posterior Cramér-Rao bound").

use crate::backend::{app_config, noise_sigma_scale};
use crate::observe::SensorView;
use crate::run::{FlightSetup, Framing, SilError};
use crate::scenario::{Division, Scenario};
use crate::truth::{BeaconInView, Truth, TruthState};
use glsdc::{Geometry, Observation, Pose, SensorMount, SolverConfig, Target};
use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3};
use nav_filter::propagation::{
    attitude_error_stm, attitude_process_noise, cw_process_noise, cw_stm_chaser,
};
use nav_filter::FilterConfig;
use nav_types::FrequencyId;
use nav_types::{Mrp, SensitivityLevel};
use northstar_model::{CalibrationTable, InverseOptions, UnitCalibration};

/// The filter's 12 error states `[δr, δv, δθ, δω]` (nav-filter's order).
pub type Matrix12 = SMatrix<f64, 12, 12>;

/// First index of the attitude error block in [`Matrix12`].
const ATT: usize = 6;

/// The filter configuration a scenario runs (rates, mean motion, `[filter]` or the app's
/// default process noise), as `backend::app_config` builds it for the app.
pub fn filter_config(s: &Scenario) -> Result<FilterConfig, SilError> {
    let setup = FlightSetup::from_scenario(s)?;
    Ok(app_config(&setup, Framing::Ccsds)?.filter)
}

/// Tichavsky eq 21 for additive Gaussian motion noise, as a covariance:
/// `J⁻¹ ← F J⁻¹ Fᵀ + Q`.
pub fn predict(p: &Matrix12, f: &Matrix12, q: &Matrix12) -> Matrix12 {
    let p = f * p * f.transpose() + q;
    (p + p.transpose()) * 0.5
}

/// Adds a pose fix's information `Hᵀ R⁻¹ H` (`H` picks `[δr; δθ]`) to the bound:
/// `J ← J + Hᵀ R⁻¹ H`, returned as `J⁻¹`; `None` if a matrix is not positive definite.
/// Evaluated in covariance form, `J⁻¹ − J⁻¹Hᵀ (H J⁻¹ Hᵀ + R)⁻¹ H J⁻¹` (the matrix
/// inversion lemma: the same matrix, one 6x6 factorisation instead of two 12x12 inverses).
pub fn add_fix_information(p: &Matrix12, fix_cov: &Matrix6<f64>) -> Option<Matrix12> {
    let mut pht = SMatrix::<f64, 12, 6>::zeros();
    pht.fixed_columns_mut::<3>(0)
        .copy_from(&p.fixed_columns::<3>(0));
    pht.fixed_columns_mut::<3>(3)
        .copy_from(&p.fixed_columns::<3>(ATT));
    let mut s = *fix_cov;
    for (a, ka) in [(0usize, 0usize), (ATT, 3)] {
        let rows = pht.fixed_rows::<3>(a).into_owned();
        let mut block = s.fixed_rows_mut::<3>(ka);
        block += rows;
    }
    let gain_t = s.cholesky()?.solve(&pht.transpose());
    let p = p - pht * gain_t;
    Some((p + p.transpose()) * 0.5)
}

/// [`add_fix_information`] in square-root form: with `HJ⁻¹Hᵀ + R = LLᵀ` and
/// `G = L⁻¹ H J⁻¹`, the bound is `J⁻¹ − GᵀG`: one 6x6 factorisation, one triangular solve
/// for 12 right-hand sides and one product, with no gain and no symmetrising pass. The
/// same matrix as [`add_fix_information`]'s to rounding (a test holds them to 1e-9).
pub fn add_fix_information_sqrt(p: &Matrix12, fix_cov: &Matrix6<f64>) -> Option<Matrix12> {
    let mut hp = SMatrix::<f64, 6, 12>::zeros();
    hp.fixed_rows_mut::<3>(0).copy_from(&p.fixed_rows::<3>(0));
    hp.fixed_rows_mut::<3>(3).copy_from(&p.fixed_rows::<3>(ATT));
    let mut s = *fix_cov;
    for (a, ka) in [(0usize, 0usize), (ATT, 3)] {
        let mut block = s.fixed_columns_mut::<3>(ka);
        block += hp.fixed_columns::<3>(a);
    }
    let l = s.cholesky()?.unpack();
    let g = l.solve_lower_triangular(&hp)?;
    // Entry (i, j) of GᵀG is the dot product of columns i and j of G, the same terms in the
    // same order as (j, i): the result is exactly as symmetric as `p`.
    Some(p - g.tr_mul(&g))
}

/// The transition `F` by its nonzero entries. The filter's `F` is block diagonal
/// (translation, attitude), `[I dt·I; 0 I]` at `n = 0` and `[Θ Ψ; 0 I]` for the attitude
/// error, so most of its 144 entries are zero (108 in the case study, `n = 1.1e-3`).
#[derive(Clone, Debug, PartialEq)]
pub struct SparseTransition {
    /// `(row, column, value)`, the exact nonzeros of `F`.
    terms: heapless::Vec<(usize, usize, f64), 144>,
}

impl SparseTransition {
    /// The nonzeros of `f`.
    pub fn new(f: &Matrix12) -> Self {
        let mut terms = heapless::Vec::new();
        for r in 0..12 {
            for c in 0..12 {
                let v = f[(r, c)];
                if v != 0.0 {
                    // 144 places for at most 144 entries: the push cannot fail.
                    let _ = terms.push((r, c, v));
                }
            }
        }
        Self { terms }
    }

    /// `M Fᵀ`: column `r` of the product is `Σ_c F[r, c] · M[:, c]`, one 12-element axpy
    /// on contiguous columns (nalgebra is column-major) per nonzero of `F`.
    fn mul_transpose(&self, m: &Matrix12) -> Matrix12 {
        let mut out = Matrix12::zeros();
        for &(r, c, v) in &self.terms {
            let from = m.column(c);
            let mut to = out.column_mut(r);
            to.axpy(v, &from, 1.0);
        }
        out
    }
}

/// [`predict`] with a sparse `F`: `F J⁻¹ Fᵀ + Q` as `(J⁻¹Fᵀ)ᵀ Fᵀ` (`J⁻¹` symmetric), the
/// zeros of `F` skipped. The same matrix as [`predict`]'s to rounding (a test holds them to
/// 1e-12).
pub fn predict_sparse(p: &Matrix12, f: &SparseTransition, q: &Matrix12) -> Matrix12 {
    let pft = f.mul_transpose(p);
    let p = f.mul_transpose(&pft.transpose()) + q;
    (p + p.transpose()) * 0.5
}

/// The filter's transition `F` and process noise `Q` over `dt_s` at the target rate
/// `rate_rad_s` (target axes), the chaser holding its reference attitude (no gyro).
pub fn transition(
    cfg: &FilterConfig,
    chaser_to_lvlh: &Matrix3<f64>,
    rate_rad_s: &Vector3<f64>,
    dt_s: f64,
) -> (Matrix12, Matrix12) {
    let n = cfg.mean_motion_rad_s;
    let mut f = Matrix12::identity();
    let mut q = Matrix12::zeros();
    f.fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&cw_stm_chaser(n, dt_s, chaser_to_lvlh));
    let (tt, tw) = attitude_error_stm(rate_rad_s, dt_s);
    f.fixed_view_mut::<3, 3>(ATT, ATT).copy_from(&tt);
    f.fixed_view_mut::<3, 3>(ATT, ATT + 3).copy_from(&tw);
    q.fixed_view_mut::<6, 6>(0, 0).copy_from(&cw_process_noise(
        n,
        dt_s,
        cfg.accel_psd_m2_s3,
        chaser_to_lvlh,
    ));
    q.fixed_view_mut::<6, 6>(ATT, ATT)
        .copy_from(&attitude_process_noise(
            rate_rad_s,
            dt_s,
            cfg.angular_accel_psd_rad2_s3,
        ));
    (f, q)
}

/// The bound at the filter's initialisation on a fix of covariance `fix_cov`
/// (`[δr; δθ]`): the fix for position and attitude, the configured sigmas for velocity and
/// rate (nav-filter's initialisation, docs/filter.md).
pub fn initial_bound(cfg: &FilterConfig, fix_cov: &Matrix6<f64>) -> Matrix12 {
    let mut p = Matrix12::zeros();
    for (a, ka) in [(0usize, 0usize), (ATT, 3)] {
        for (b, kb) in [(0usize, 0usize), (ATT, 3)] {
            p.fixed_view_mut::<3, 3>(a, b)
                .copy_from(&fix_cov.fixed_view::<3, 3>(ka, kb));
        }
    }
    let (sv, sw) = (cfg.init_velocity_sigma_m_s, cfg.init_rate_sigma_rad_s);
    for k in 0..3 {
        p[(3 + k, 3 + k)] = sv * sv;
        p[(ATT + 3 + k, ATT + 3 + k)] = sw * sw;
    }
    p
}

/// One sensor as the fix model needs it.
#[derive(Clone, Debug)]
struct FixSensor {
    position_m: Vector3<f64>,
    chaser_to_sensor: Matrix3<f64>,
    /// The emulator's noise factor on the eq 5.8 sigmas (with the frequency-division
    /// inflation when the sensor divides by frequency).
    noise_scale: f64,
}

/// The Fisher information of a GLSDC fix at the true pose: noise-free measurements of the
/// beacons a fix used, their eq 5.8 covariance at the emulator's noise, each inverted to a
/// line of sight with its covariance (eqs 5.27-5.40), and GLSDC's `(HᵀR⁻¹H)⁻¹` at the truth.
#[derive(Clone, Debug)]
pub struct FixModel {
    sensors: Vec<FixSensor>,
    beacon_index: Vec<(FrequencyId, u8)>,
    target: Target,
    calibration: UnitCalibration,
    normals: [[Vector3<f64>; 4]; 4],
    solver: SolverConfig,
}

impl FixModel {
    /// The model of a scenario's sensors and beacons (Appendix B units, as the emulators
    /// simulate by default).
    pub fn new(s: &Scenario) -> Result<Self, SilError> {
        let setup = FlightSetup::from_scenario(s)?;
        let cfg = app_config(&setup, Framing::Ccsds)?;
        let sensors = setup
            .sensors
            .iter()
            .map(|c| FixSensor {
                position_m: Vector3::from(c.position_m),
                chaser_to_sensor: Mrp(Vector3::from(c.attitude_mrp)).to_dcm(),
                noise_scale: noise_sigma_scale(c.noise)
                    * match c.division {
                        Division::Time => 1.0,
                        Division::Frequency => c.frequency_division_inflation.max(1.0),
                    },
            })
            .collect();
        let positions: Vec<Vector3<f64>> = setup
            .beacons
            .iter()
            .map(|(_, p)| Vector3::from(*p))
            .collect();
        let target = Target::new(&positions)
            .map_err(|e| SilError::Setup(format!("PCRB target beacons: {e}")))?;
        let beacon_index = setup
            .beacons
            .iter()
            .enumerate()
            .filter_map(|(i, (f, _))| u8::try_from(i).ok().map(|i| (*f, i)))
            .collect();
        let calibration = UnitCalibration::appendix_b();
        let normals = SensitivityLevel::ALL.map(|l| calibration.table(l).cell_normals());
        Ok(Self {
            sensors,
            beacon_index,
            target,
            calibration,
            normals,
            solver: cfg.nav.solver,
        })
    }

    /// GLSDC's covariance `[δr; δθ]` at the truth `state` for the beacons of `views`
    /// (sensor `k` in slot `k`); `None` when no well-conditioned fix can be formed.
    /// `buf` is scratch for the beacons in view.
    pub fn covariance(
        &self,
        truth: &Truth,
        state: &TruthState,
        views: &[Option<SensorView>],
        buf: &mut Vec<BeaconInView>,
    ) -> Option<Matrix6<f64>> {
        let mut mounts: heapless::Vec<SensorMount, { glsdc::MAX_SENSORS }> = heapless::Vec::new();
        let mut obs: heapless::Vec<Observation, { glsdc::MAX_OBS }> = heapless::Vec::new();
        for (k, sensor) in self.sensors.iter().enumerate() {
            let view = views.get(k).copied().flatten();
            let level = view.and_then(|v| SensitivityLevel::from_number(v.level));
            let table = self
                .calibration
                .table(level.unwrap_or(SensitivityLevel::L1));
            let mount =
                SensorMount::from_calibration(sensor.position_m, sensor.chaser_to_sensor, table)
                    .ok()?;
            mounts.push(mount).ok()?;
            let (Some(view), Some(level)) = (view, level) else {
                continue;
            };
            truth.beacons_in_view(k, state, buf);
            for b in buf.iter() {
                let id = b.frequency.index();
                let used = id < 64 && view.frequencies & (1 << id) != 0;
                let beacon = self.beacon_index.iter().find(|(f, _)| *f == b.frequency);
                let (true, Some((_, beacon))) = (used, beacon) else {
                    continue;
                };
                let Some(los) = self.line_of_sight(table, level, sensor.noise_scale, b) else {
                    continue;
                };
                let sensor_u8 = u8::try_from(k).ok()?;
                let _ = obs.push(Observation {
                    sensor: sensor_u8,
                    beacon: *beacon,
                    los,
                });
            }
        }
        let geometry = Geometry::new(&mounts, self.target.clone()).ok()?;
        let pose = Pose::new(state.position_m, state.attitude);
        glsdc::covariance_at(&geometry, &obs, &pose, &self.solver).ok()
    }

    /// The noise-free line of sight of one beacon with the covariance its measurement
    /// noise gives: eq 5.8 at the detailed model's mean reading (eqs 5.10-5.18, the light
    /// the sensor sees), the direction measured as the near-field feedback of eq 6.15 leaves
    /// it at the true pose (the simplified model's X, Y of the true direction), inverted by
    /// eqs 5.27-5.40. `None` for a beacon the inverse cannot take (the edge of the field).
    fn line_of_sight(
        &self,
        table: &CalibrationTable,
        level: SensitivityLevel,
        noise_scale: f64,
        b: &BeaconInView,
    ) -> Option<glsdc::LineOfSight> {
        let normals = self.normals.get(level.index())?;
        let mean = northstar_model::forward_m_with_normals(table, normals, &b.position_n_m, &b.led)
            .ok()?;
        let from_head = b.position_n_m - table.head_position_m();
        let xy = northstar_model::forward::simplified_xy_with_normals(table, normals, &from_head)
            .ok()?;
        let r =
            northstar_model::noise::xy_covariance_raw(level, &mean) * (noise_scale * noise_scale);
        northstar_model::inverse::inverse_with_normals(
            table,
            normals,
            xy,
            &r,
            &InverseOptions::default(),
        )
        .ok()
    }
}

/// Without a slope (at the first fix, after the beacons in view, the levels or the attitude
/// changed), a fix covariance is reused while the truth is within this fraction of its range
/// of where it was evaluated (and within [`FIX_REUSE_TURN_RAD`] of its attitude). GLSDC's
/// covariance scales at most with the fourth power of the range (docs/glsdc.md), so the
/// reused one is within 0.8 %.
pub const FIX_REUSE_RANGE_FRACTION: f64 = 2e-3;
/// See [`FIX_REUSE_RANGE_FRACTION`]: the attitude change, rad (0.1 deg).
pub const FIX_REUSE_TURN_RAD: f64 = 1.75e-3;
/// With evaluations (knots) on the truth's path that share views and attitude, a fix
/// covariance is extrapolated along the line through the last two (quadratically through
/// the last three when the third is on that line), up to a horizon past the last
/// knot, the truth off the line by at most [`FIX_REUSE_RANGE_FRACTION`] of its range: at
/// most this fraction of the range. For a covariance scaling as `rᵖ`, `p ≤ 4`, quadratic
/// extrapolation over `h` from knots `h` apart is off by
/// `p(p−1)(p−2)/6 · h·2h·3h = 24 h³`, 0.15 % at 4 % (holding the knot that far: `p h`,
/// 16 %).
pub const FIX_EXTRAPOLATION_RANGE_FRACTION: f64 = 4e-2;
/// The step control of the horizon: at every new knot the extrapolation to it is compared
/// with the evaluated covariance ([`variance_distance`]); the horizon halves (down to
/// [`FIX_REUSE_RANGE_FRACTION`], where it starts) when they differ by more than half of
/// this, and doubles (up to [`FIX_EXTRAPOLATION_RANGE_FRACTION`]) when by less than an
/// eighth. Why variances suffice in practice: the recursion is monotone in `(J⁻¹, Q, R)` and
/// homogeneous of degree one, so fix covariances within a factor `1 ± ε` in the Loewner
/// order give a bound within `1 ± ε`; the check is on the variances, not that order, so the
/// report's bound is held within 1 % of the recursion that evaluates every fix by test
/// (tests/pcrb.rs; docs/performance.md has the figures).
pub const FIX_EXTRAPOLATION_TOLERANCE: f64 = 1e-2;

/// How [`PcrbRecursion`] evaluates the bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Fix covariances reused and extrapolated ([`FIX_EXTRAPOLATION_RANGE_FRACTION`]),
    /// products by the nonzeros of `F` ([`predict_sparse`], [`add_fix_information_sqrt`]):
    /// what the report runs.
    Fast,
    /// The fix covariance evaluated at every fix, the same products as [`Method::Fast`]:
    /// the reference's bound to rounding.
    EveryFix,
    /// The fix covariance at every fix, dense [`predict`] and [`add_fix_information`]: the
    /// straightforward recursion the others are tested against.
    Reference,
}

/// Whether attitude `b` is within [`FIX_REUSE_TURN_RAD`] of `a` (DCMs).
fn within_turn(a: &Matrix3<f64>, b: &Matrix3<f64>) -> bool {
    // trace C = 1 + 2 cos(turn): compared without a transcendental (cos by its series), so
    // the decision is the same on every host.
    let t2 = FIX_REUSE_TURN_RAD * FIX_REUSE_TURN_RAD;
    let min_trace = 1.0 + 2.0 * (1.0 - t2 / 2.0 + t2 * t2 / 24.0);
    (b * a.transpose()).trace() >= min_trace
}

/// The largest relative difference of the variances (diagonals) of `e` and `c`
/// ([`FIX_EXTRAPOLATION_TOLERANCE`]); infinite for a variance that is not positive.
pub fn variance_distance(e: &Matrix6<f64>, c: &Matrix6<f64>) -> f64 {
    e.diagonal()
        .iter()
        .zip(c.diagonal().iter())
        .map(|(e, c)| {
            if *c > 0.0 {
                ((e - c) / c).abs()
            } else {
                f64::INFINITY
            }
        })
        .fold(0.0, f64::max)
}

/// A fix covariance evaluated at a truth state.
#[derive(Clone, Debug)]
struct Knot {
    position_m: Vector3<f64>,
    attitude: Matrix3<f64>,
    views: heapless::Vec<Option<SensorView>, { glsdc::MAX_SENSORS }>,
    covariance: Option<Matrix6<f64>>,
}

/// The fix covariance along the line through the last knots: Newton's divided differences
/// in the distance `s` along `direction` from the last knot (`s = 0`), through the knot
/// before it (`s = s_before < 0`) and, when on the same line, the one before that (the
/// quadratic term; zero otherwise).
#[derive(Clone, Copy, Debug)]
struct Slope {
    direction: Vector3<f64>,
    s_before: f64,
    first: Matrix6<f64>,
    second: Matrix6<f64>,
}

impl Slope {
    /// Through `(x0, c0)` (optional), `(x1, c1)` and `(x2, c2)`, the last; `None` when the
    /// last two coincide. `x0` counts when within `off_line_m` of the line.
    fn through(
        first: Option<(Vector3<f64>, Matrix6<f64>)>,
        (x1, c1): (Vector3<f64>, Matrix6<f64>),
        (x2, c2): (Vector3<f64>, Matrix6<f64>),
        off_line_m: f64,
    ) -> Option<Self> {
        let step = x2 - x1;
        let len = step.norm();
        if len <= 0.0 {
            return None;
        }
        let direction = step / len;
        let d1 = (c2 - c1) / len;
        let second = first
            .and_then(|(x0, c0)| {
                let r0 = x0 - x2;
                let s0 = r0.dot(&direction);
                let on_line = (r0 - direction * s0).norm() <= off_line_m && s0 < -len;
                // D0 = (c1 − c0) / (s1 − s0) with s1 = −len; D2 = (D1 − D0) / (0 − s0).
                on_line.then(|| (d1 - (c1 - c0) / (-len - s0)) / -s0)
            })
            .unwrap_or_else(Matrix6::zeros);
        Some(Self {
            direction,
            s_before: -len,
            first: d1,
            second,
        })
    }

    /// The covariance `s` along the line from the last knot's `c`.
    fn at(&self, c: &Matrix6<f64>, s: f64) -> Matrix6<f64> {
        c + self.first * s + self.second * (s * (s - self.s_before))
    }
}

/// The fix covariances evaluated so far that the next fixes reuse.
#[derive(Clone, Debug)]
struct FixCache {
    last: Option<Knot>,
    /// The knot before `last` (same views and attitude), for the quadratic term.
    before: Option<(Vector3<f64>, Matrix6<f64>)>,
    slope: Option<Slope>,
    horizon: f64,
}

impl FixCache {
    fn new() -> Self {
        Self {
            last: None,
            before: None,
            slope: None,
            horizon: FIX_REUSE_RANGE_FRACTION,
        }
    }

    /// The covariance at `state` from the knots (outer `None`: evaluate it).
    #[allow(clippy::option_option)]
    fn lookup(
        &self,
        state: &TruthState,
        attitude: &Matrix3<f64>,
        views: &[Option<SensorView>],
    ) -> Option<Option<Matrix6<f64>>> {
        let last = self.last.as_ref()?;
        if last.views.as_slice() != views || !within_turn(&last.attitude, attitude) {
            return None;
        }
        let dx = state.position_m - last.position_m;
        let range = state.position_m.norm();
        let hold = FIX_REUSE_RANGE_FRACTION * range;
        match (&self.slope, last.covariance) {
            (Some(sl), Some(c)) => {
                let s = dx.dot(&sl.direction);
                let off_line = (dx - sl.direction * s).norm();
                (off_line <= hold && s >= 0.0 && s <= self.horizon * range)
                    .then(|| Some(sl.at(&c, s)))
            }
            _ => (dx.norm() <= hold).then_some(last.covariance),
        }
    }

    /// A covariance evaluated at `state`: the new last knot, the slope through the knots
    /// before it that share its views and attitude, and the check of the old slope.
    fn insert(
        &mut self,
        state: &TruthState,
        attitude: Matrix3<f64>,
        views: &[Option<SensorView>],
        covariance: Option<Matrix6<f64>>,
    ) {
        let Ok(views) = heapless::Vec::from_slice(views) else {
            (self.last, self.before, self.slope) = (None, None, None);
            return;
        };
        let previous = self
            .last
            .as_ref()
            .filter(|l| l.views == views && within_turn(&l.attitude, &attitude))
            .and_then(|l| Some((l.position_m, l.covariance?)));
        let hold = FIX_REUSE_RANGE_FRACTION * state.position_m.norm();
        let slope = match (previous, covariance) {
            (Some((x1, c1)), Some(c2)) => {
                if let Some(sl) = self.slope {
                    let s = (state.position_m - x1).dot(&sl.direction);
                    self.check(&sl.at(&c1, s), &c2);
                }
                Slope::through(self.before, (x1, c1), (state.position_m, c2), hold)
            }
            _ => None,
        };
        if slope.is_none() {
            self.horizon = FIX_REUSE_RANGE_FRACTION;
        }
        self.before = previous;
        self.slope = slope;
        self.last = Some(Knot {
            position_m: state.position_m,
            attitude,
            views,
            covariance,
        });
    }

    /// [`FIX_EXTRAPOLATION_TOLERANCE`]: the extrapolation `e` against the evaluated `c`.
    fn check(&mut self, e: &Matrix6<f64>, c: &Matrix6<f64>) {
        let eps = variance_distance(e, c);
        // NaN (a variance not positive) counts as over.
        if eps.is_nan() || eps > 0.5 * FIX_EXTRAPOLATION_TOLERANCE {
            self.horizon = (0.5 * self.horizon).max(FIX_REUSE_RANGE_FRACTION);
        } else if eps < FIX_EXTRAPOLATION_TOLERANCE / 8.0 {
            self.horizon = (2.0 * self.horizon).min(FIX_EXTRAPOLATION_RANGE_FRACTION);
        }
    }
}

/// The filter's step transition at one target rate, kept while the rate is unchanged.
#[derive(Clone, Debug)]
struct LastTransition {
    rate_rad_s: Vector3<f64>,
    dt_s: f64,
    f: Matrix12,
    sparse: SparseTransition,
    q: Matrix12,
}

/// [`transition`] over `dt_s` at `rate_rad_s` from `last`, computed again only when either
/// changed (exactly the same matrices: the bound does not depend on the reuse).
fn transition_at<'a>(
    last: &'a mut Option<LastTransition>,
    cfg: &FilterConfig,
    chaser_to_lvlh: &Matrix3<f64>,
    rate_rad_s: &Vector3<f64>,
    dt_s: f64,
) -> &'a LastTransition {
    let compute = || {
        let (f, q) = transition(cfg, chaser_to_lvlh, rate_rad_s, dt_s);
        LastTransition {
            rate_rad_s: *rate_rad_s,
            dt_s,
            f,
            sparse: SparseTransition::new(&f),
            q,
        }
    };
    let fresh = last
        .as_ref()
        .is_some_and(|t| t.rate_rad_s == *rate_rad_s && t.dt_s == dt_s);
    if !fresh {
        *last = Some(compute());
    }
    last.get_or_insert_with(compute)
}

/// The bound's recursion along one run: fixes and filter samples fed in time order.
#[derive(Clone, Debug)]
pub struct PcrbRecursion {
    method: Method,
    cfg: FilterConfig,
    chaser_to_lvlh: Matrix3<f64>,
    fixes: FixModel,
    p: Option<Matrix12>,
    /// The bound's time, whole µs (the app's clock), so equal steps are equal `dt`.
    t_us: f64,
    buf: Vec<BeaconInView>,
    cache: FixCache,
    evaluations: u64,
    last_transition: Option<LastTransition>,
}

impl PcrbRecursion {
    /// The recursion of a scenario, not started (it starts at the first fix).
    pub fn new(s: &Scenario) -> Result<Self, SilError> {
        Self::with_method(s, Method::Fast)
    }

    /// [`PcrbRecursion::new`] evaluated by `method`.
    pub fn with_method(s: &Scenario, method: Method) -> Result<Self, SilError> {
        let cfg = filter_config(s)?;
        let chaser_to_lvlh = cfg.lvlh_axes.chaser_to_lvlh().ok_or_else(|| {
            SilError::Setup("the filter's LVLH axes are not perpendicular".into())
        })?;
        Ok(Self {
            method,
            cfg,
            chaser_to_lvlh,
            fixes: FixModel::new(s)?,
            p: None,
            t_us: 0.0,
            buf: Vec::with_capacity(8),
            cache: FixCache::new(),
            evaluations: 0,
            last_transition: None,
        })
    }

    /// Fix covariances evaluated so far (GLSDC at the truth).
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Moves the bound to `t_s` along the truth, in steps of at most the filter's step
    /// (the target rate, hence `F`, may change along a tumbling truth).
    fn propagate_to(&mut self, truth: &Truth, t_s: f64) {
        let target_us = (t_s * 1e6).round();
        let step_us = (self.cfg.step_us as f64).max(1e3);
        let dense = self.method == Method::Reference;
        while self.p.is_some() && target_us > self.t_us {
            let dt_us = (target_us - self.t_us).min(step_us);
            let rate = truth.state(self.t_us * 1e-6).rate_rad_s;
            let t = transition_at(
                &mut self.last_transition,
                &self.cfg,
                &self.chaser_to_lvlh,
                &rate,
                dt_us * 1e-6,
            );
            if let Some(p) = self.p.as_mut() {
                *p = if dense {
                    predict(p, &t.f, &t.q)
                } else {
                    predict_sparse(p, &t.sparse, &t.q)
                };
            }
            self.t_us += dt_us;
        }
    }

    /// GLSDC's covariance at `state`: from the knots while they hold there
    /// ([`FIX_EXTRAPOLATION_RANGE_FRACTION`]) in [`Method::Fast`], evaluated otherwise.
    fn fix_covariance(
        &mut self,
        truth: &Truth,
        state: &TruthState,
        views: &[Option<SensorView>],
    ) -> Option<Matrix6<f64>> {
        let attitude = state.attitude.to_dcm();
        if self.method == Method::Fast {
            if let Some(c) = self.cache.lookup(state, &attitude, views) {
                return c;
            }
        }
        let covariance = self.fixes.covariance(truth, state, views, &mut self.buf);
        self.evaluations += 1;
        if self.method == Method::Fast {
            self.cache.insert(state, attitude, views, covariance);
        }
        covariance
    }

    /// A converged fix at the truth `state` with the beacons of `views`.
    pub fn fix(&mut self, truth: &Truth, state: &TruthState, views: &[Option<SensorView>]) {
        let Some(cov) = self.fix_covariance(truth, state, views) else {
            return;
        };
        if self.p.is_none() {
            self.p = Some(initial_bound(&self.cfg, &cov));
            self.t_us = (state.t_s * 1e6).round();
            return;
        }
        self.propagate_to(truth, state.t_s);
        let reference = self.method == Method::Reference;
        if let Some(p) = self.p.as_mut() {
            let updated = if reference {
                add_fix_information(p, &cov)
            } else {
                add_fix_information_sqrt(p, &cov)
            };
            if let Some(u) = updated {
                *p = u;
            }
        }
    }

    /// The bound at a filter sample at `t_s`: `(trace of the position block, m²; trace of
    /// the attitude block, rad²)`; `None` before the first fix.
    pub fn sample(&mut self, truth: &Truth, t_s: f64) -> Option<(f64, f64)> {
        self.propagate_to(truth, t_s);
        let p = self.p.as_ref()?;
        let tr = |a: usize| p[(a, a)] + p[(a + 1, a + 1)] + p[(a + 2, a + 2)];
        Some((tr(0), tr(ATT)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A symmetric positive definite matrix from a deterministic, well-spread fill.
    fn spd<const N: usize>(seed: f64, scale: f64) -> SMatrix<f64, N, N> {
        let a = SMatrix::<f64, N, N>::from_fn(|i, j| {
            ((i * 7 + j * 13) as f64 * 0.37 + seed).sin() * scale
        });
        a * a.transpose() + SMatrix::<f64, N, N>::identity() * (scale * scale * 0.1)
    }

    /// The covariance form equals the information form `(J + Hᵀ R⁻¹ H)⁻¹` it replaced.
    #[test]
    fn fix_information_in_covariance_form_matches_the_information_form() {
        for k in 0..20 {
            let p: Matrix12 = spd(k as f64, 0.1);
            let r: Matrix6<f64> = spd(k as f64 + 0.5, 0.01);
            let mut j = p.cholesky().unwrap().inverse();
            let r_inv = r.cholesky().unwrap().inverse();
            for (a, ka) in [(0usize, 0usize), (ATT, 3)] {
                for (b, kb) in [(0usize, 0usize), (ATT, 3)] {
                    let block = j.fixed_view::<3, 3>(a, b) + r_inv.fixed_view::<3, 3>(ka, kb);
                    j.fixed_view_mut::<3, 3>(a, b).copy_from(&block);
                }
            }
            let want = j.cholesky().unwrap().inverse();
            let got = add_fix_information(&p, &r).unwrap();
            let err = (got - want).abs().max() / want.abs().max();
            assert!(err < 1e-9, "case {k}: relative difference {err:e}");
        }
    }
    fn relative(got: &Matrix12, want: &Matrix12) -> f64 {
        (got - want).abs().max() / want.abs().max()
    }

    /// The sparse products equal the dense ones, for the filter's `F` in orbit (`n > 0`,
    /// full 3x3 CW blocks) and tumbling (a full attitude block), and for a dense `F`.
    #[test]
    fn sparse_prediction_matches_the_dense_product() {
        let axes = Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        let rates = [Vector3::zeros(), Vector3::new(0.01, -0.03, 0.05)];
        for (k, n) in [0.0, 1.1e-3].iter().enumerate() {
            let cfg = FilterConfig {
                mean_motion_rad_s: *n,
                ..FilterConfig::default()
            };
            for rate in &rates {
                let (f, q) = transition(&cfg, &axes, rate, 0.2);
                let p: Matrix12 = spd(k as f64 + rate.x, 0.1);
                let got = predict_sparse(&p, &SparseTransition::new(&f), &q);
                let err = relative(&got, &predict(&p, &f, &q));
                assert!(err < 1e-12, "n {n}, rate {rate:?}: {err:e}");
                assert_eq!(got, got.transpose());
            }
        }
        let f: Matrix12 = spd(3.0, 0.3);
        let (p, q): (Matrix12, Matrix12) = (spd(4.0, 0.1), spd(5.0, 0.01));
        let err = relative(
            &predict_sparse(&p, &SparseTransition::new(&f), &q),
            &predict(&p, &f, &q),
        );
        assert!(err < 1e-12, "dense F: {err:e}");
    }

    /// The square-root update equals the covariance form.
    #[test]
    fn square_root_fix_information_matches_the_covariance_form() {
        for k in 0..20 {
            let p: Matrix12 = spd(k as f64, 0.1);
            let r: Matrix6<f64> = spd(k as f64 + 0.5, 0.01);
            let got = add_fix_information_sqrt(&p, &r).unwrap();
            let err = relative(&got, &add_fix_information(&p, &r).unwrap());
            assert!(err < 1e-9, "case {k}: {err:e}");
            assert_eq!(got, got.transpose());
        }
        let not_pd = -Matrix6::<f64>::identity();
        assert!(add_fix_information_sqrt(&Matrix12::zeros(), &not_pd).is_none());
    }
    /// Through three knots on a line the extrapolation is the quadratic through them: exact
    /// for a covariance quadratic in the position, and linear through two.
    #[test]
    fn slope_extrapolates_a_quadratic_exactly() {
        let (a, b, c): (Matrix6<f64>, Matrix6<f64>, Matrix6<f64>) =
            (spd(1.0, 0.1), spd(2.0, 0.01), spd(3.0, 0.001));
        let dir = Vector3::new(1.0, 2.0, -2.0) / 3.0;
        let cov = |s: f64| a + b * s + c * (s * s);
        let at = |s: f64| Vector3::new(0.1, 0.0, 0.3) + dir * s;
        let (s0, s1, s2) = (0.5, 0.8, 1.0);
        let quad = Slope::through(
            Some((at(s0), cov(s0))),
            (at(s1), cov(s1)),
            (at(s2), cov(s2)),
            1e-9,
        )
        .unwrap();
        let lin = Slope::through(None, (at(s1), cov(s1)), (at(s2), cov(s2)), 1e-9).unwrap();
        for s in [0.0, 0.1, 0.4] {
            let want = cov(s2 + s);
            let err = (quad.at(&cov(s2), s) - want).abs().max() / want.abs().max();
            assert!(err < 1e-12, "quadratic at {s}: {err:e}");
            let chord = cov(s2) + (cov(s2) - cov(s1)) * (s / (s2 - s1));
            assert!((lin.at(&cov(s2), s) - chord).abs().max() < 1e-12 * want.abs().max());
        }
        // A first knot off the line does not bend it.
        let off = at(s0) + Vector3::new(0.0, 1e-3, 1e-3);
        let bent = Slope::through(
            Some((off, cov(s0))),
            (at(s1), cov(s1)),
            (at(s2), cov(s2)),
            1e-6,
        )
        .unwrap();
        assert_eq!(bent.second, Matrix6::zeros());
    }
}

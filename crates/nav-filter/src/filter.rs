//! The relative-state MEKF: 12 error states `[δr, δv, δθ, δω]`.
//!
//! See `docs/filter.md` for the frames and the derivations; in short:
//!
//! - `r`: position of the target origin relative to the chaser, chaser components (the GLSDC
//!   `X_r` of eq 6.1), metres.
//! - `v`: velocity of the target relative to the *reference frame* (inertial when n = 0, the
//!   chaser's LVLH frame when n > 0), chaser components, m/s. With the chaser holding the
//!   reference attitude (no gyro) this is simply `ṙ`; in general `ṙ = v − ω_cr × r`.
//! - `q`: target attitude, scalar-first, passive chaser → target (the `C(σ)` of eq 6.2).
//!   True attitude `C = (I − [δθ×]) Ĉ`: `δθ` is a small rotation in target axes (left error).
//! - `ω`: angular velocity of the target relative to the reference frame, target components,
//!   rad/s, modelled constant plus white angular acceleration. Without a gyro it equals the
//!   rate relative to the chaser; with one, the relative rate is `ω − C ω_cr` (reported too).
//!
//! `ω_cr` is the chaser's rate relative to the reference frame: `gyro − n ĥ` (ĥ the orbit
//! normal in chaser axes), or zero without a gyro sample.

use nalgebra::{Cholesky, Const, Matrix3, Matrix6, SMatrix, SVector, Vector3};
use nav_types::{fpu_cholesky, fpu_norm, skew, Mrp, Quaternion, Real};

use crate::chi2::chi_square_quantile;
use crate::config::{ConfigError, FilterConfig, FixRange};
use crate::propagation::{
    attitude_error_stm, attitude_process_noise, cw_process_noise, cw_stm_chaser,
    propagate_attitude, propagate_translation, rotation_dcm,
};

mod init_window;
mod line_of_sight;
use init_window::Window;
pub use line_of_sight::LineOfSightFix;

/// 12x12 error-state covariance.
pub type Matrix12<T = f64> = SMatrix<T, 12, 12>;
type Matrix12x6<T> = SMatrix<T, 12, 6>;
type Vector6<T> = SVector<T, 6>;
type Vector12<T> = SVector<T, 12>;

/// One pose fix from the GLSDC solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseFix<T: Real = f64> {
    /// Measurement time on the filter's time base, microseconds.
    pub time_us: u64,
    /// Target position `X_r` in the chaser frame, metres.
    pub position_m: Vector3<T>,
    /// Target attitude, passive chaser → target (unit quaternion).
    pub attitude: Quaternion<T>,
    /// Covariance of `[position (m), attitude error (rad)]`, where the attitude error is the
    /// left rotation vector `δθ` with `C_meas = (I − [δθ×]) C_true` (target axes).
    pub covariance: Matrix6<T>,
}

impl<T: Real> PoseFix<T> {
    /// Builds a fix from an MRP attitude whose covariance is on additive MRP errors `δσ`
    /// (as a Gauss-Newton solver on `[X_r, σ]` produces it): the attitude block is mapped to
    /// the rotation vector with `δθ = 4 Bᵀ(σ) δσ / (1 + σᵀσ)²`, the inverse of the MRP
    /// kinematics `σ̇ = B(σ) ω / 4`, `B = (1 − σᵀσ) I + 2[σ×] + 2σσᵀ`.
    pub fn from_mrp(
        time_us: u64,
        position_m: Vector3<T>,
        attitude: Mrp<T>,
        covariance_mrp: Matrix6<T>,
    ) -> Self {
        let j = attitude.rotation_vector_jacobian();
        let mut big = Matrix6::identity();
        big.fixed_view_mut::<3, 3>(3, 3).copy_from(&j);
        Self {
            time_us,
            position_m,
            attitude: attitude.to_quaternion(),
            covariance: big * covariance_mrp * big.transpose(),
        }
    }
}

/// Why a pose fix was rejected. Every rejection is counted in [`FilterCounters`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rejection {
    /// A position, attitude or covariance element is NaN or infinite.
    NonFinite,
    /// The attitude quaternion norm is further than 1e-3 from one.
    BadQuaternion,
    /// The covariance is not symmetric or not positive definite.
    BadCovariance,
    /// The fix is time-stamped after the filter time.
    FromFuture,
    /// The fix is older than `max_fix_age_us`.
    Stale,
    /// The fix is not newer than the last accepted fix.
    OutOfOrder,
    /// The normalized innovation squared exceeded the chi-square gate.
    Gated {
        /// The NIS of the rejected fix.
        nis: f64,
    },
    /// The innovation covariance or the updated state was numerically unusable.
    Numerical,
    /// A line of sight reached a filter with no state (a pose fix initialises it); counted
    /// with the invalid fixes.
    Uninitialised,
}

/// What happened to one pose fix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UpdateOutcome {
    /// The filter was (re)initialised from this fix (with the fixes of its initialisation
    /// window, [`FilterConfig::init_window_fixes`]).
    Initialised,
    /// The filter has no state yet and holds this fix in its initialisation window
    /// (docs/filter.md, "Initialisation window"); the state is unchanged.
    Collected {
        /// Fixes in the window now, this one included.
        held: u8,
    },
    /// The fix was fused.
    Accepted {
        /// Normalized innovation squared (χ² with 6 dof when consistent).
        nis: f64,
    },
    /// The fix was refused; the state is unchanged.
    Rejected(Rejection),
}

/// Which part of the state a manoeuvre hypothesis reopens (`NavFilter::add_manoeuvre`):
/// the velocity (a translational manoeuvre) or the rate (a rotational one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ManoeuvrePart {
    /// An unknown velocity change `Δv`.
    Velocity,
    /// An unknown rate change `Δω`.
    Rate,
}

/// What happened to one propagation step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PropagateStatus {
    /// Propagated (or, before initialisation, only the clock advanced).
    Ok,
    /// The gyro sample was non-finite or above `max_gyro_rate_rad_s`; the step assumed the
    /// chaser holds the reference attitude.
    GyroRejected,
    /// The propagated state became non-finite; the filter reset itself to `Uninitialised`.
    NumericalReset,
}

/// Filter quality flag (the health monitor owns the mission mode; this is the filter's view).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// No fix accepted since start or reset: no state.
    Uninitialised,
    /// Tracking, but some sigma is above its `good_*` threshold.
    Converging,
    /// Tracking with position, velocity and attitude sigmas below their thresholds.
    Good,
    /// No fix accepted for longer than `coast_after_us`: pure propagation.
    Coasting,
}

/// Cumulative counters (saturating), kept across [`NavFilter::reset`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FilterCounters {
    /// Fixes fused.
    pub accepted: u32,
    /// Fixes used to initialise the filter.
    pub initialisations: u32,
    /// Initialisation windows refused because their fixes disagreed (the window started
    /// again from the newest fix).
    pub init_windows_refused: u32,
    /// Fixes rejected as non-finite, bad quaternion or bad covariance.
    pub rejected_invalid: u32,
    /// Fixes rejected for their time stamp (future, stale, out of order).
    pub rejected_time: u32,
    /// Fixes rejected by the chi-square gate.
    pub rejected_gate: u32,
    /// Fixes rejected for a numerical failure.
    pub rejected_numerical: u32,
    /// Rejections since the last accepted fix.
    pub consecutive_rejections: u32,
    /// Gate rejections since the last accepted fix.
    pub consecutive_gated: u32,
    /// Fixes accepted after a manoeuvre was assumed
    /// ([`FilterConfig::manoeuvre_after_gated`]).
    pub manoeuvres: u32,
    /// Gyro samples rejected.
    pub gyro_rejected: u32,
    /// Resets requested through [`NavFilter::reset`].
    pub resets: u32,
    /// Resets forced by a non-finite propagated state.
    pub numerical_resets: u32,
}

impl FilterCounters {
    /// All rejected fixes.
    pub fn rejected_total(&self) -> u32 {
        self.rejected_invalid
            .saturating_add(self.rejected_time)
            .saturating_add(self.rejected_gate)
            .saturating_add(self.rejected_numerical)
    }
}

/// The filter output of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterOutput<T: Real = f64> {
    /// Filter time, microseconds.
    pub time_us: u64,
    /// Quality flag.
    pub quality: Quality,
    /// Target position in the chaser frame, m (zero when uninitialised).
    pub position_m: Vector3<T>,
    /// Target velocity relative to the reference frame, chaser components, m/s.
    pub velocity_m_s: Vector3<T>,
    /// Target attitude, passive chaser → target.
    pub attitude: Quaternion<T>,
    /// Target angular rate relative to the reference frame, target components, rad/s.
    pub rate_rad_s: Vector3<T>,
    /// Target angular rate relative to the chaser, target components, rad/s.
    pub rate_wrt_chaser_rad_s: Vector3<T>,
    /// Error-state covariance diagonal `[δr (m²), δv (m²/s²), δθ (rad²), δω (rad²/s²)]`.
    pub covariance_diagonal: [T; 12],
    /// Time since the last accepted fix's time stamp, microseconds (`None` before any).
    pub time_since_fix_us: Option<u64>,
    /// NIS of the last fix that reached the gate (accepted or gated).
    pub last_nis: Option<f64>,
    /// Counters.
    pub counters: FilterCounters,
}

/// Estimated state and covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Estimate<T: Real> {
    r: Vector3<T>,
    v: Vector3<T>,
    q: Quaternion<T>,
    w: Vector3<T>,
    p: Matrix12<T>,
}

impl<T: Real> Estimate<T> {
    fn is_finite(&self) -> bool {
        self.r.iter().all(|x| x.is_finite())
            && self.v.iter().all(|x| x.is_finite())
            && self.q.q0.is_finite()
            && self.q.qv.iter().all(|x| x.is_finite())
            && self.w.iter().all(|x| x.is_finite())
            && self.p.iter().all(|x| x.is_finite())
            && self.p.diagonal().iter().all(|&d| d > T::zero())
    }
}

/// `X Hᵀ` for the pose measurement matrix `H = [I, −τI, 0, 0; 0, 0, I, −τI]`.
fn times_ht<T: Real>(x: &Matrix12<T>, tau: T) -> Matrix12x6<T> {
    let mut out = Matrix12x6::zeros();
    out.fixed_view_mut::<12, 3>(0, 0)
        .copy_from(&(x.fixed_view::<12, 3>(0, 0) - x.fixed_view::<12, 3>(0, 3) * tau));
    out.fixed_view_mut::<12, 3>(0, 3)
        .copy_from(&(x.fixed_view::<12, 3>(0, 6) - x.fixed_view::<12, 3>(0, 9) * tau));
    out
}

/// `H X` for the same `H`, `X` 12x6.
fn h_times<T: Real>(x: &Matrix12x6<T>, tau: T) -> Matrix6<T> {
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 6>(0, 0)
        .copy_from(&(x.fixed_view::<3, 6>(0, 0) - x.fixed_view::<3, 6>(3, 0) * tau));
    out.fixed_view_mut::<3, 6>(3, 0)
        .copy_from(&(x.fixed_view::<3, 6>(6, 0) - x.fixed_view::<3, 6>(9, 0) * tau));
    out
}

/// `blkdiag(ΔC, ΔC) X` for a 6x6 `X`.
fn rotate_rows<T: Real>(x: &Matrix6<T>, dc: &Matrix3<T>) -> Matrix6<T> {
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 6>(0, 0)
        .copy_from(&(dc * x.fixed_view::<3, 6>(0, 0)));
    out.fixed_view_mut::<3, 6>(3, 0)
        .copy_from(&(dc * x.fixed_view::<3, 6>(3, 0)));
    out
}

/// `X F_attᵀ` for `F_att = [Φθθ Φθω; 0 I]`: `[X₁ Φθθᵀ + X₂ Φθωᵀ, X₂]`.
fn times_attitude_ft<T: Real>(
    x: &Matrix6<T>,
    phi_tt: &Matrix3<T>,
    phi_tw: &Matrix3<T>,
) -> Matrix6<T> {
    let mut out = *x;
    out.fixed_view_mut::<6, 3>(0, 0).copy_from(
        &(x.fixed_view::<6, 3>(0, 0) * phi_tt.transpose()
            + x.fixed_view::<6, 3>(0, 3) * phi_tw.transpose()),
    );
    out
}

/// The position innovation of a fix, written as the equivalent Cartesian vector
/// `G⁻¹ (g(r_m) − g(r̂))`, `g` the fix parameterisation and `G = ∂g/∂r` at the prediction
/// `r̂` (docs/filter.md, "Fix parameterisation"). With the Cartesian covariance `R` of the
/// fix, updating with `g` and `G R Gᵀ` is then exactly the Cartesian update on this vector
/// (the gain, NIS and Joseph covariance are invariant under the invertible `G`).
///
/// With `d = r − o`, `ρ = |d|`, `u = d/ρ` about the origin `o`: the bearing is the gnomonic
/// projection `Eᵀu_m/(ûᵀu_m)` on the plane normal to `û` (`G_b = Eᵀ/ρ̂`), which maps back
/// to `ρ̂ (u_m/(ûᵀu_m) − û)`; the inverse range `1/ρ` (`G_ρ = −ûᵀ/ρ̂²`) maps back to
/// `û ρ̂ (ρ_m − ρ̂)/ρ_m`. `None` when a
/// range is zero or the two lines of sight are more than 60 deg apart (no linearisation
/// holds there; the fix is rejected as numerical).
fn position_innovation<T: Real>(
    model: FixRange,
    origin: &Vector3<T>,
    measured: &Vector3<T>,
    predicted: &Vector3<T>,
) -> Option<Vector3<T>> {
    if model == FixRange::Cartesian {
        return Some(measured - predicted);
    }
    let (dm, dp) = (measured - origin, predicted - origin);
    let (rho_m, rho_p) = (fpu_norm(&dm), fpu_norm(&dp));
    // The inputs are finite (checked), so the ranges are not NaN.
    if rho_m <= T::zero() || rho_p <= T::zero() {
        return None;
    }
    let (u_m, u_p) = (dm / rho_m, dp / rho_p);
    let cos = u_p.dot(&u_m);
    if !cos.is_finite() || cos <= T::of(0.5) {
        return None;
    }
    let bearing = (u_m / cos - u_p) * rho_p;
    let range = rho_p * (rho_m - rho_p) / rho_m;
    Some(bearing + u_p * range)
}

/// Relative asymmetry a fix covariance may have: 1e-9 in double precision, a few roundings
/// of the scalar where that is coarser (single precision).
fn symmetry_tolerance<T: Real>() -> T {
    T::of(1e-9).max(T::default_epsilon() * T::of(8.0))
}

/// Keeps a covariance exactly symmetric.
fn symmetrize<T: Real>(p: &mut Matrix12<T>) {
    *p = (*p + p.transpose()) * T::of(0.5);
}

/// The navigation filter (fixed size, no allocation).
///
/// Generic over the scalar `T` (f64 by default, f32 for the single-precision flight part):
/// the configuration stays `f64` data and is narrowed once, here, into [`Tuning`]; the
/// statistics (NIS, the gate) are reported in `f64`.
#[derive(Clone, Debug)]
pub struct NavFilter<T: Real = f64> {
    cfg: FilterConfig,
    tuning: Tuning<T>,
    gate_nis: f64,
    /// The spread an initialisation window may show: chi-square with `6 (N − 1)` degrees of
    /// freedom at `gate_probability` (0 when `N = 1`).
    init_window_chi2: f64,
    /// The initialisation window while there is no state.
    window: InitWindow<T>,
    /// The chi-square gate of a line of sight (2 dof at `gate_probability`).
    los_gate_nis: f64,
    /// One-step CW transition and noise in chaser axes (constant: n and the step are fixed),
    /// computed in f64 and narrowed once.
    phi_translation: Matrix6<T>,
    q_translation: Matrix6<T>,
    /// Reference-frame rate in chaser axes: `n ĥ` (zero for n = 0).
    reference_rate_rad_s: Vector3<T>,
    time_us: u64,
    estimate: Option<Estimate<T>>,
    last_fix_time_us: Option<u64>,
    last_nis: Option<f64>,
    /// Chaser rate relative to the reference frame used in the last step.
    chaser_rate_rad_s: Vector3<T>,
    counters: FilterCounters,
}

/// Where the initialisation stands while the filter has no state.
#[derive(Clone, Copy, Debug, PartialEq)]
enum InitWindow<T: Real> {
    /// No fix held.
    Empty,
    /// Fixes held, fewer than `init_window_fixes`.
    Holding(Window<T>),
}

/// The configuration's numbers the cycle uses, narrowed once to the filter's scalar.
#[derive(Clone, Copy, Debug)]
struct Tuning<T: Real> {
    step_s: T,
    angular_accel_psd: T,
    gyro_noise_psd: T,
    max_gyro_rate: T,
    init_velocity_sigma: T,
    init_rate_sigma: T,
    good_position_sigma: T,
    good_velocity_sigma: T,
    good_attitude_sigma: T,
    fix_range: FixRange,
    fix_origin: Vector3<T>,
}

impl<T: Real> Tuning<T> {
    fn of(cfg: &FilterConfig) -> Self {
        Self {
            step_s: T::of(cfg.step_s()),
            angular_accel_psd: T::of(cfg.angular_accel_psd_rad2_s3),
            gyro_noise_psd: T::of(cfg.gyro_noise_psd_rad2_s),
            max_gyro_rate: T::of(cfg.max_gyro_rate_rad_s),
            init_velocity_sigma: T::of(cfg.init_velocity_sigma_m_s),
            init_rate_sigma: T::of(cfg.init_rate_sigma_rad_s),
            good_position_sigma: T::of(cfg.good_position_sigma_m),
            good_velocity_sigma: T::of(cfg.good_velocity_sigma_m_s),
            good_attitude_sigma: T::of(cfg.good_attitude_sigma_rad),
            fix_range: cfg.fix_range,
            fix_origin: Vector3::from(cfg.fix_origin_m).map(T::of),
        }
    }
}

impl<T: Real> NavFilter<T> {
    /// Builds a filter from a validated configuration, its clock starting at `start_time_us`.
    ///
    /// Never inlined: the app builds its filter at boot and again when it starts or restarts
    /// it (`NavPipeline::propagate_to`), and each inlined copy (the configuration checks, two
    /// chi-square quantiles, the CW transition and its noise quadrature) was about 10 KB of
    /// flash on the target (docs/performance.md, 2026-12-18).
    #[inline(never)]
    pub fn new(cfg: FilterConfig, start_time_us: u64) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let c_lc = cfg
            .lvlh_axes
            .chaser_to_lvlh()
            .ok_or(ConfigError::LvlhAxes {
                radial: cfg.lvlh_axes.radial,
                along_track: cfg.lvlh_axes.along_track,
            })?;
        let gate_nis =
            chi_square_quantile(cfg.gate_probability, 6).ok_or(ConfigError::GateProbability {
                value: cfg.gate_probability,
            })?;
        let los_gate_nis =
            chi_square_quantile(cfg.gate_probability, 2).ok_or(ConfigError::GateProbability {
                value: cfg.gate_probability,
            })?;
        let window_dof = 6 * (u32::from(cfg.init_window_fixes).saturating_sub(1));
        let init_window_chi2 = match window_dof {
            0 => 0.0,
            dof => chi_square_quantile(cfg.gate_probability, dof).ok_or(
                ConfigError::GateProbability {
                    value: cfg.gate_probability,
                },
            )?,
        };
        let step_s = cfg.step_s();
        let n = cfg.mean_motion_rad_s;
        // The LVLH frame turns at +n about the orbit normal (row 3 of C_LC in chaser axes).
        let normal_c = c_lc.transpose() * Vector3::z();
        Ok(Self {
            cfg,
            tuning: Tuning::of(&cfg),
            gate_nis,
            init_window_chi2,
            window: InitWindow::Empty,
            los_gate_nis,
            phi_translation: cw_stm_chaser(n, step_s, &c_lc).map(T::of),
            q_translation: cw_process_noise(n, step_s, cfg.accel_psd_m2_s3, &c_lc).map(T::of),
            reference_rate_rad_s: (normal_c * n).map(T::of),
            time_us: start_time_us,
            estimate: None,
            last_fix_time_us: None,
            last_nis: None,
            chaser_rate_rad_s: Vector3::zeros(),
            counters: FilterCounters::default(),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The chi-square gate on the NIS (6 dof at `gate_probability`).
    pub fn gate_nis(&self) -> f64 {
        self.gate_nis
    }

    /// Filter time, microseconds.
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// The full 12x12 error covariance, if initialised.
    pub fn covariance(&self) -> Option<&Matrix12<T>> {
        self.estimate.as_ref().map(|e| &e.p)
    }

    /// Forgets the state (back to `Uninitialised`); the clock and counters are kept.
    pub fn reset(&mut self) {
        self.estimate = None;
        self.window = InitWindow::Empty;
        self.last_fix_time_us = None;
        self.last_nis = None;
        self.counters.resets = self.counters.resets.saturating_add(1);
        self.counters.consecutive_rejections = 0;
    }

    /// Advances one fixed step. `gyro_rad_s` is the chaser's inertial angular rate in chaser
    /// axes, if the bus provides it.
    pub fn propagate(&mut self, gyro_rad_s: Option<Vector3<T>>) -> PropagateStatus {
        let mut status = PropagateStatus::Ok;
        let chaser_rate = match gyro_rad_s {
            None => Vector3::zeros(),
            Some(g)
                if g.iter().all(|x| x.is_finite()) && fpu_norm(&g) <= self.tuning.max_gyro_rate =>
            {
                g - self.reference_rate_rad_s
            }
            Some(_) => {
                self.counters.gyro_rejected = self.counters.gyro_rejected.saturating_add(1);
                status = PropagateStatus::GyroRejected;
                Vector3::zeros()
            }
        };
        self.chaser_rate_rad_s = chaser_rate;
        self.time_us = self.time_us.saturating_add(self.cfg.step_us);
        let Some(est) = self.estimate.as_mut() else {
            return status;
        };
        let dt = self.tuning.step_s;
        let gyro_used = gyro_rad_s.is_some() && status == PropagateStatus::Ok;

        // Chaser frame turn over the step: new components = ΔC · old components.
        let dc = rotation_dcm(&(chaser_rate * dt));
        let (r_new, v_new) =
            propagate_translation(&self.phi_translation, &est.r, &est.v, &chaser_rate, dt);
        let q_new = propagate_attitude(&est.q, &est.w, &chaser_rate, dt);

        // Covariance, block by block, F = blkdiag(T Φ_cw, [Φθθ Φθω; 0 I]) with
        // T = blkdiag(ΔC, ΔC); the sparsity of T and of the attitude block is used explicitly.
        let (phi_tt, phi_tw) = attitude_error_stm(&est.w, dt);
        let phi = &self.phi_translation;
        let p_tt: Matrix6<T> = est.p.fixed_view::<6, 6>(0, 0).into_owned();
        let p_ta: Matrix6<T> = est.p.fixed_view::<6, 6>(0, 6).into_owned();
        // Translation: T (Φ P Φᵀ + Q) Tᵀ.
        let x = phi * p_tt * phi.transpose() + self.q_translation;
        let new_tt = rotate_rows(&rotate_rows(&x, &dc).transpose(), &dc);
        // Cross block: T Φ P_ta F_attᵀ.
        let y = rotate_rows(&(phi * p_ta), &dc);
        let new_ta = times_attitude_ft(&y, &phi_tt, &phi_tw);
        // Attitude: F_att P_aa F_attᵀ + Q_att.
        let p_aa: Matrix6<T> = est.p.fixed_view::<6, 6>(6, 6).into_owned();
        let fp = times_attitude_ft(&p_aa, &phi_tt, &phi_tw).transpose();
        let new_aa = times_attitude_ft(&fp, &phi_tt, &phi_tw)
            + attitude_process_noise(&est.w, dt, self.tuning.angular_accel_psd);
        let mut p = Matrix12::zeros();
        p.fixed_view_mut::<6, 6>(0, 0).copy_from(&new_tt);
        p.fixed_view_mut::<6, 6>(0, 6).copy_from(&new_ta);
        p.fixed_view_mut::<6, 6>(6, 0)
            .copy_from(&new_ta.transpose());
        p.fixed_view_mut::<6, 6>(6, 6).copy_from(&new_aa);
        if gyro_used && self.cfg.gyro_noise_psd_rad2_s > 0.0 {
            // Gyro white noise ν (true rate = measured − ν) drives
            // δṙ = −[r×]ν, δv̇ = −[v×]ν, δθ̇ = Ĉν (the rate error is not driven).
            let mut g = Matrix9x3::zeros();
            g.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(&r_new)));
            g.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-skew(&v_new)));
            g.fixed_view_mut::<3, 3>(6, 0).copy_from(&q_new.to_dcm());
            let gq = g * (self.tuning.gyro_noise_psd * dt);
            let mut top = p.fixed_view_mut::<9, 9>(0, 0);
            top += gq * g.transpose();
        }
        symmetrize(&mut p);

        let next = Estimate {
            r: r_new,
            v: v_new,
            q: q_new,
            w: est.w,
            p,
        };
        if next.is_finite() {
            *est = next;
            status
        } else {
            self.estimate = None;
            self.last_fix_time_us = None;
            self.counters.numerical_resets = self.counters.numerical_resets.saturating_add(1);
            PropagateStatus::NumericalReset
        }
    }

    fn reject(&mut self, why: Rejection) -> UpdateOutcome {
        let c = &mut self.counters;
        let slot = match why {
            Rejection::NonFinite
            | Rejection::BadQuaternion
            | Rejection::BadCovariance
            | Rejection::Uninitialised => &mut c.rejected_invalid,
            Rejection::FromFuture | Rejection::Stale | Rejection::OutOfOrder => {
                &mut c.rejected_time
            }
            Rejection::Gated { .. } => {
                c.consecutive_gated = c.consecutive_gated.saturating_add(1);
                &mut c.rejected_gate
            }
            Rejection::Numerical => &mut c.rejected_numerical,
        };
        *slot = slot.saturating_add(1);
        c.consecutive_rejections = c.consecutive_rejections.saturating_add(1);
        UpdateOutcome::Rejected(why)
    }

    /// Checks a fix's values and time stamp; returns the normalized quaternion and the age.
    fn check_fix(&self, fix: &PoseFix<T>) -> Result<(Quaternion<T>, T), Rejection> {
        let finite = fix.position_m.iter().all(|x| x.is_finite())
            && fix.attitude.q0.is_finite()
            && fix.attitude.qv.iter().all(|x| x.is_finite())
            && fix.covariance.iter().all(|x| x.is_finite());
        if !finite {
            return Err(Rejection::NonFinite);
        }
        if (fix.attitude.norm() - T::one()).abs() > T::of(1e-3) {
            return Err(Rejection::BadQuaternion);
        }
        let r = &fix.covariance;
        let asym = (r - r.transpose()).amax();
        if asym > symmetry_tolerance::<T>() * r.amax() || fpu_cholesky(*r).is_none() {
            return Err(Rejection::BadCovariance);
        }
        let age_s = self.check_time(fix.time_us, false)?;
        Ok((fix.attitude.normalized(), age_s))
    }

    /// Checks a measurement time stamp: not in the future, at most `max_fix_age_us` old, and
    /// newer than the last accepted one (or as new, with `same_time_ok`); returns the age, s.
    fn check_time(&self, time_us: u64, same_time_ok: bool) -> Result<T, Rejection> {
        if time_us > self.time_us {
            return Err(Rejection::FromFuture);
        }
        let age_us = self.time_us - time_us;
        if age_us > self.cfg.max_fix_age_us {
            return Err(Rejection::Stale);
        }
        let stale_order = |t: u64| time_us < t || (time_us == t && !same_time_ok);
        if self.last_fix_time_us.is_some_and(stale_order) {
            return Err(Rejection::OutOfOrder);
        }
        Ok(T::of(age_us as f64 * 1e-6))
    }

    /// Factors the innovation covariance `s` (symmetrised), computes the NIS of `y` and
    /// gates it at `gate`; a rejection is counted and returned as the outcome.
    fn judge<const D: usize>(
        &mut self,
        s: &SMatrix<T, D, D>,
        y: &SVector<T, D>,
        gate: f64,
    ) -> Result<(Cholesky<T, Const<D>>, f64), UpdateOutcome> {
        self.innovation_test(s, y, gate)
            .map_err(|why| self.reject(why))
    }

    /// [`Self::judge`] without counting a rejection (the NIS is recorded).
    fn innovation_test<const D: usize>(
        &mut self,
        s: &SMatrix<T, D, D>,
        y: &SVector<T, D>,
        gate: f64,
    ) -> Result<(Cholesky<T, Const<D>>, f64), Rejection> {
        let s = (s + s.transpose()) * T::of(0.5);
        let chol = fpu_cholesky(s).ok_or(Rejection::Numerical)?;
        let nis = y.dot(&chol.solve(y)).widen();
        if !nis.is_finite() {
            return Err(Rejection::Numerical);
        }
        self.last_nis = Some(nis);
        if nis > gate {
            return Err(Rejection::Gated { nis });
        }
        Ok((chol, nis))
    }

    /// Whether a gated pose fix now is the one after `manoeuvre_after_gated` gated in a row.
    fn manoeuvre_due(&self) -> bool {
        let after = u32::from(self.cfg.manoeuvre_after_gated);
        after > 0 && self.counters.consecutive_gated >= after
    }

    /// The pose-fix test at prior covariance `p` (H of age `τ`): `P Hᵀ`, and the factor and
    /// NIS of `S = H P Hᵀ + R`, or why the fix fails it.
    #[allow(clippy::type_complexity)] // the three products of one test, used together
    fn pose_test(
        &mut self,
        p: &Matrix12<T>,
        tau: T,
        r_cov: &Matrix6<T>,
        y: &Vector6<T>,
    ) -> Result<(Matrix12x6<T>, Cholesky<T, Const<6>>, f64), Rejection> {
        let pht = times_ht(p, tau);
        let s = h_times(&pht, tau) + r_cov;
        let (chol, nis) = self.innovation_test(&s, y, self.gate_nis)?;
        Ok((pht, chol, nis))
    }

    /// Fuses one pose fix (or initialises from it). The state changes only on
    /// `Initialised`/`Accepted`; every rejection is counted.
    pub fn update(&mut self, fix: &PoseFix<T>) -> UpdateOutcome {
        let (q_meas, age_s) = match self.check_fix(fix) {
            Ok(x) => x,
            Err(why) => return self.reject(why),
        };
        let r_cov = (fix.covariance + fix.covariance.transpose()) * T::of(0.5);
        let Some(mut est) = self.estimate else {
            return self.collect(fix, q_meas, &r_cov);
        };

        let tau = age_s;
        let (r_pred, q_pred) = self.predict_back(&est, tau);
        let t = &self.tuning;
        let Some(y_pos) = position_innovation(t.fix_range, &t.fix_origin, &fix.position_m, &r_pred)
        else {
            return self.reject(Rejection::Numerical);
        };
        let mut y: Vector6<T> = Vector6::zeros();
        y.fixed_rows_mut::<3>(0).copy_from(&y_pos);
        // C_meas Ĉᵀ = exp(−[δθ×]): the left error of the fix relative to the prediction.
        y.fixed_rows_mut::<3>(3)
            .copy_from(&q_meas.compose(&q_pred.conjugate()).rotation_vector());

        // H = [I, −τI, 0, 0; 0, 0, I, −τI] (first order in τ), applied through its sparsity.
        let mut test = self.pose_test(&est.p, tau, &r_cov, &y);
        if matches!(test, Err(Rejection::Gated { .. })) && self.manoeuvre_due() {
            // The smaller hypothesis first, a velocity change alone (a burn; the case
            // study's start of recession); a rate change joins it only when that one fails
            // too, so a translational manoeuvre does not reopen the rate. Cumulative and in
            // place on the local copy: one 12x12 on the stack, not two (PIL stack).
            for part in [ManoeuvrePart::Velocity, ManoeuvrePart::Rate] {
                self.add_manoeuvre(&mut est.p, part);
                test = self.pose_test(&est.p, tau, &r_cov, &y);
                if test.is_ok() {
                    self.counters.manoeuvres = self.counters.manoeuvres.saturating_add(1);
                    break;
                }
            }
        }
        let (pht, chol, nis) = match test {
            Ok(x) => x,
            Err(why) => return self.reject(why),
        };
        // K = P Hᵀ S⁻¹, through the Cholesky factor: Kᵀ = S⁻¹ (P Hᵀ)ᵀ.
        let k: Matrix12x6<T> = chol.solve(&pht.transpose()).transpose();
        let dx: Vector12<T> = k * y;

        // Joseph form P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ, evaluated as
        // M = P − K (P Hᵀ)ᵀ = (I − KH) P, then M (I − KH)ᵀ + K R Kᵀ = M + (K R − M Hᵀ) Kᵀ.
        let m: Matrix12<T> = est.p - k * pht.transpose();
        let mut p = m + (k * r_cov - times_ht(&m, tau)) * k.transpose();
        symmetrize(&mut p);
        self.accept(&est, &dx, p, fix.time_us, nis)
    }

    /// Adds to `p` the covariance of an unknown velocity change `Δv` or rate change `Δω`
    /// (zero mean, per axis the initial sigma `σ_v` or `σ_ω`) at the last accepted fix,
    /// `Δt` ago: to first order `δr = Δv Δt`, `δv = Δv` (or `δθ = Δω Δt`, `δω = Δω`, since
    /// `δθ̇ = δω + O(ω)`), so each axis gains `σ² [Δt² Δt; Δt 1]` (docs/filter.md,
    /// "Manoeuvres"). The state order is `[r, v, θ, ω]`.
    fn add_manoeuvre(&self, p: &mut Matrix12<T>, part: ManoeuvrePart) {
        let since_us = self
            .last_fix_time_us
            .map_or(0, |t| self.time_us.saturating_sub(t));
        let dt = T::of(since_us as f64 * 1e-6);
        let t = &self.tuning;
        let (at, sigma) = match part {
            ManoeuvrePart::Velocity => (0usize, t.init_velocity_sigma),
            ManoeuvrePart::Rate => (6, t.init_rate_sigma),
        };
        let var = sigma * sigma;
        let rate = at + 3;
        for (row, col, add) in [
            (at, at, var * dt * dt),
            (at, rate, var * dt),
            (rate, at, var * dt),
            (rate, rate, var),
        ] {
            let mut block = p.fixed_view_mut::<3, 3>(row, col);
            block += Matrix3::identity() * add;
        }
    }

    /// The state predicted back to a measurement of age `τ`, first order in `τ` (at most a
    /// few steps): `r(t−τ) ≈ r − τ(v − ω_cr × r)`, `C(t−τ) = exp(+[ωτ×]) C exp(−[ω_cr τ×])ᵀ`.
    fn predict_back(&self, est: &Estimate<T>, tau: T) -> (Vector3<T>, Quaternion<T>) {
        let wc = self.chaser_rate_rad_s;
        let r_pred = est.r - (est.v - wc.cross(&est.r)) * tau;
        let q_pred = Quaternion::from_rotation_vector(&(-est.w * tau))
            .compose(&est.q)
            .compose(&Quaternion::from_rotation_vector(&(-wc * tau)).conjugate());
        (r_pred, q_pred)
    }

    /// Applies an accepted correction `dx` with its updated covariance `p` (attitude reset
    /// `q̂ ← q(δθ̂) ⊗ q̂`); a non-finite result is rejected as `Numerical`.
    fn accept(
        &mut self,
        est: &Estimate<T>,
        dx: &Vector12<T>,
        p: Matrix12<T>,
        time_us: u64,
        nis: f64,
    ) -> UpdateOutcome {
        let dtheta: Vector3<T> = dx.fixed_rows::<3>(6).into_owned();
        let next = Estimate {
            r: est.r + dx.fixed_rows::<3>(0),
            v: est.v + dx.fixed_rows::<3>(3),
            q: Quaternion::from_rotation_vector(&dtheta)
                .compose(&est.q)
                .normalized(),
            w: est.w + dx.fixed_rows::<3>(9),
            p,
        };
        if !next.is_finite() {
            return self.reject(Rejection::Numerical);
        }
        self.estimate = Some(next);
        self.last_fix_time_us = Some(time_us);
        self.counters.accepted = self.counters.accepted.saturating_add(1);
        self.counters.consecutive_rejections = 0;
        self.counters.consecutive_gated = 0;
        UpdateOutcome::Accepted { nis }
    }

    /// A fix while there is no state: initialise from it (`init_window_fixes` 1), or hold it
    /// in the window and initialise from the window's mean once it holds
    /// `init_window_fixes` fixes that agree (docs/filter.md, "Initialisation window"). A
    /// fix more than `coast_after_us` after the window's newest starts a new window.
    fn collect(&mut self, fix: &PoseFix<T>, q: Quaternion<T>, r_cov: &Matrix6<T>) -> UpdateOutcome {
        let wanted = self.cfg.init_window_fixes;
        if wanted <= 1 {
            return self.initialise(&fix.position_m, q, r_cov, fix.time_us);
        }
        let window = match self.window {
            InitWindow::Holding(w) if fix.time_us <= w.newest_us => {
                return self.reject(Rejection::OutOfOrder);
            }
            InitWindow::Holding(mut w) if fix.time_us - w.newest_us <= self.cfg.coast_after_us => {
                w.add(fix, q, r_cov);
                w
            }
            _ => Window::first(fix, q, r_cov),
        };
        if window.count() < wanted {
            self.window = InitWindow::Holding(window);
            return UpdateOutcome::Collected {
                held: window.count(),
            };
        }
        match window.spread() {
            Some(t) if t <= self.init_window_chi2 => {
                self.window = InitWindow::Empty;
                let start = window.start();
                self.initialise(
                    &start.position_m,
                    start.attitude,
                    &start.covariance,
                    fix.time_us,
                )
            }
            _ => {
                let c = &mut self.counters;
                c.init_windows_refused = c.init_windows_refused.saturating_add(1);
                self.window = InitWindow::Holding(Window::first(fix, q, r_cov));
                UpdateOutcome::Collected { held: 1 }
            }
        }
    }

    /// The state from a pose (`r_cov` its 6x6 covariance), at a fix of time `time_us`.
    fn initialise(
        &mut self,
        position_m: &Vector3<T>,
        q: Quaternion<T>,
        r_cov: &Matrix6<T>,
        time_us: u64,
    ) -> UpdateOutcome {
        // Velocity and rate are unobservable from one fix: zero mean, configured sigma.
        let mut p = Matrix12::zeros();
        p.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&r_cov.fixed_view::<3, 3>(0, 0));
        p.fixed_view_mut::<3, 3>(0, 6)
            .copy_from(&r_cov.fixed_view::<3, 3>(0, 3));
        p.fixed_view_mut::<3, 3>(6, 0)
            .copy_from(&r_cov.fixed_view::<3, 3>(3, 0));
        p.fixed_view_mut::<3, 3>(6, 6)
            .copy_from(&r_cov.fixed_view::<3, 3>(3, 3));
        let sv = self.tuning.init_velocity_sigma;
        let sw = self.tuning.init_rate_sigma;
        p.fixed_view_mut::<3, 3>(3, 3)
            .set_diagonal(&Vector3::repeat(sv * sv));
        p.fixed_view_mut::<3, 3>(9, 9)
            .set_diagonal(&Vector3::repeat(sw * sw));
        let est = Estimate {
            r: *position_m,
            v: Vector3::zeros(),
            q,
            w: Vector3::zeros(),
            p,
        };
        if !est.is_finite() {
            return self.reject(Rejection::Numerical);
        }
        self.estimate = Some(est);
        self.last_fix_time_us = Some(time_us);
        self.last_nis = None;
        self.counters.initialisations = self.counters.initialisations.saturating_add(1);
        self.counters.consecutive_rejections = 0;
        self.counters.consecutive_gated = 0;
        UpdateOutcome::Initialised
    }

    /// The quality flag now.
    pub fn quality(&self) -> Quality {
        let Some(est) = &self.estimate else {
            return Quality::Uninitialised;
        };
        let since = self
            .last_fix_time_us
            .map_or(u64::MAX, |t| self.time_us.saturating_sub(t));
        if since > self.cfg.coast_after_us {
            return Quality::Coasting;
        }
        let diagonal = est.p.diagonal();
        let below = |start: usize, limit: T| {
            diagonal
                .iter()
                .skip(start)
                .take(3)
                .all(|&d| d <= limit * limit)
        };
        let t = &self.tuning;
        if below(0, t.good_position_sigma)
            && below(3, t.good_velocity_sigma)
            && below(6, t.good_attitude_sigma)
        {
            Quality::Good
        } else {
            Quality::Converging
        }
    }

    /// The output of the current step.
    pub fn output(&self) -> FilterOutput<T> {
        let (position_m, velocity_m_s, attitude, rate_rad_s, rate_wrt_chaser_rad_s, diag) =
            match &self.estimate {
                Some(e) => {
                    let d: [T; 12] = e.p.diagonal().into();
                    let rel = e.w - e.q.to_dcm() * self.chaser_rate_rad_s;
                    (e.r, e.v, e.q, e.w, rel, d)
                }
                None => (
                    Vector3::zeros(),
                    Vector3::zeros(),
                    Quaternion::identity(),
                    Vector3::zeros(),
                    Vector3::zeros(),
                    [T::zero(); 12],
                ),
            };
        FilterOutput {
            time_us: self.time_us,
            quality: self.quality(),
            position_m,
            velocity_m_s,
            attitude,
            rate_rad_s,
            rate_wrt_chaser_rad_s,
            covariance_diagonal: diag,
            time_since_fix_us: self
                .last_fix_time_us
                .map(|t| self.time_us.saturating_sub(t)),
            last_nis: self.last_nis,
            counters: self.counters,
        }
    }
}

type Matrix9x3<T> = SMatrix<T, 9, 3>;

#[cfg(test)]
mod tests {
    use super::*;

    fn spd12() -> Matrix12 {
        let a = Matrix12::from_fn(|i, j| libm::sin((3 * i + 7 * j) as f64) * 0.1);
        a * a.transpose() + Matrix12::identity() * 0.01
    }

    fn dense_h(tau: f64) -> SMatrix<f64, 6, 12> {
        let mut h = SMatrix::<f64, 6, 12>::zeros();
        for i in 0..3 {
            h[(i, i)] = 1.0;
            h[(i, 3 + i)] = -tau;
            h[(3 + i, 6 + i)] = 1.0;
            h[(3 + i, 9 + i)] = -tau;
        }
        h
    }

    #[test]
    fn sparse_products_match_dense_h() {
        let (p, tau) = (spd12(), 0.013);
        let h = dense_h(tau);
        assert!((times_ht(&p, tau) - p * h.transpose()).abs().max() < 1e-15);
        let x = p * h.transpose();
        assert!((h_times(&x, tau) - h * x).abs().max() < 1e-15);
    }

    #[test]
    fn factored_joseph_matches_textbook_joseph_for_any_gain() {
        let (p, tau) = (spd12(), 0.01);
        let h = dense_h(tau);
        let r = Matrix6::from_fn(|i, j| if i == j { 1e-3 } else { 1e-5 });
        // A deliberately suboptimal gain: Joseph must still hold exactly.
        let k = Matrix12x6::from_fn(|i, j| libm::cos((i * 5 + j) as f64) * 0.2);
        let a = Matrix12::identity() - k * h;
        let textbook = a * p * a.transpose() + k * r * k.transpose();
        let pht = times_ht(&p, tau);
        let m = p - k * pht.transpose();
        let factored = m + (k * r - times_ht(&m, tau)) * k.transpose();
        assert!((factored - textbook).abs().max() < 1e-14);
    }

    #[test]
    fn block_propagation_matches_dense_f() {
        let p = spd12();
        let dc = rotation_dcm(&Vector3::new(0.01, -0.02, 0.005));
        let phi = cw_stm_chaser(1.1e-3, 0.02, &Matrix3::identity());
        let (ptt, ptw) = attitude_error_stm(&Vector3::new(0.1, 0.2, -0.3), 0.02);
        let mut f = Matrix12::zeros();
        let mut t = Matrix6::zeros();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&dc);
        t.fixed_view_mut::<3, 3>(3, 3).copy_from(&dc);
        f.fixed_view_mut::<6, 6>(0, 0).copy_from(&(t * phi));
        let mut fa = Matrix6::identity();
        fa.fixed_view_mut::<3, 3>(0, 0).copy_from(&ptt);
        fa.fixed_view_mut::<3, 3>(0, 3).copy_from(&ptw);
        f.fixed_view_mut::<6, 6>(6, 6).copy_from(&fa);
        let dense = f * p * f.transpose();
        let p_tt: Matrix6<f64> = p.fixed_view::<6, 6>(0, 0).into_owned();
        let p_ta: Matrix6<f64> = p.fixed_view::<6, 6>(0, 6).into_owned();
        let p_aa: Matrix6<f64> = p.fixed_view::<6, 6>(6, 6).into_owned();
        let tt = rotate_rows(
            &rotate_rows(&(phi * p_tt * phi.transpose()), &dc).transpose(),
            &dc,
        );
        let ta = times_attitude_ft(&rotate_rows(&(phi * p_ta), &dc), &ptt, &ptw);
        let fp = times_attitude_ft(&p_aa, &ptt, &ptw).transpose();
        let aa = times_attitude_ft(&fp, &ptt, &ptw);
        assert!((tt - dense.fixed_view::<6, 6>(0, 0)).abs().max() < 1e-14);
        assert!((ta - dense.fixed_view::<6, 6>(0, 6)).abs().max() < 1e-14);
        assert!((aa - dense.fixed_view::<6, 6>(6, 6)).abs().max() < 1e-14);
    }
}

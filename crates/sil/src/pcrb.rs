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

/// A fix covariance is evaluated again only when the truth has moved by more than this
/// fraction of its range since the last evaluation (or turned by more than
/// [`FIX_REUSE_TURN_RAD`], or the beacons in view or the levels changed). GLSDC's
/// covariance scales at most with the fourth power of the range (docs/glsdc.md), so reuse
/// moves it by under 0.8 %; it cut the case study's SIL time by 3x (docs/performance.md).
pub const FIX_REUSE_RANGE_FRACTION: f64 = 2e-3;
/// See [`FIX_REUSE_RANGE_FRACTION`]: the attitude change, rad (0.1 deg).
pub const FIX_REUSE_TURN_RAD: f64 = 1.75e-3;

/// The last fix covariance evaluated, and where.
#[derive(Clone, Debug)]
struct LastFix {
    position_m: Vector3<f64>,
    attitude: nav_types::Mrp,
    views: heapless::Vec<Option<SensorView>, { glsdc::MAX_SENSORS }>,
    covariance: Option<Matrix6<f64>>,
}

impl LastFix {
    /// Whether the covariance evaluated here still holds at `state` with `views`.
    fn holds_at(&self, state: &TruthState, views: &[Option<SensorView>]) -> bool {
        let moved = (state.position_m - self.position_m).norm();
        // trace C = 1 + 2 cos(turn): compared without a transcendental (cos by its series),
        // so the decision is the same on every host.
        let turned = state.attitude.to_dcm() * self.attitude.to_dcm().transpose();
        let t2 = FIX_REUSE_TURN_RAD * FIX_REUSE_TURN_RAD;
        let min_trace = 1.0 + 2.0 * (1.0 - t2 / 2.0 + t2 * t2 / 24.0);
        self.views.as_slice() == views
            && moved <= FIX_REUSE_RANGE_FRACTION * state.position_m.norm()
            && turned.trace() >= min_trace
    }
}

/// The filter's step transition at one target rate, kept while the rate is unchanged.
#[derive(Clone, Copy, Debug)]
struct LastTransition {
    rate_rad_s: Vector3<f64>,
    dt_s: f64,
    f: Matrix12,
    q: Matrix12,
}

/// The bound's recursion along one run: fixes and filter samples fed in time order.
#[derive(Clone, Debug)]
pub struct PcrbRecursion {
    cfg: FilterConfig,
    chaser_to_lvlh: Matrix3<f64>,
    fixes: FixModel,
    p: Option<Matrix12>,
    t_s: f64,
    buf: Vec<BeaconInView>,
    last_fix: Option<LastFix>,
    last_transition: Option<LastTransition>,
}

impl PcrbRecursion {
    /// The recursion of a scenario, not started (it starts at the first fix).
    pub fn new(s: &Scenario) -> Result<Self, SilError> {
        let cfg = filter_config(s)?;
        let chaser_to_lvlh = cfg.lvlh_axes.chaser_to_lvlh().ok_or_else(|| {
            SilError::Setup("the filter's LVLH axes are not perpendicular".into())
        })?;
        Ok(Self {
            cfg,
            chaser_to_lvlh,
            fixes: FixModel::new(s)?,
            p: None,
            t_s: 0.0,
            buf: Vec::with_capacity(8),
            last_fix: None,
            last_transition: None,
        })
    }

    /// Moves the bound to `t_s` along the truth, in steps of at most the filter's step
    /// (the target rate, hence `F`, may change along a tumbling truth).
    fn propagate_to(&mut self, truth: &Truth, t_s: f64) {
        let Some(mut p) = self.p else {
            return;
        };
        let step_s = (self.cfg.step_us as f64 * 1e-6).max(1e-3);
        while t_s - self.t_s > 1e-9 {
            let dt = (t_s - self.t_s).min(step_s);
            let rate = truth.state(self.t_s).rate_rad_s;
            let (f, q) = self.transition_at(&rate, dt);
            p = predict(&p, &f, &q);
            self.t_s += dt;
        }
        self.p = Some(p);
    }

    /// [`transition`] over `dt_s` at `rate_rad_s`, computed again only when either changed
    /// (exactly the same matrices: the bound does not depend on the reuse).
    fn transition_at(&mut self, rate_rad_s: &Vector3<f64>, dt_s: f64) -> (Matrix12, Matrix12) {
        if let Some(t) = self
            .last_transition
            .filter(|t| t.rate_rad_s == *rate_rad_s && t.dt_s == dt_s)
        {
            return (t.f, t.q);
        }
        let (f, q) = transition(&self.cfg, &self.chaser_to_lvlh, rate_rad_s, dt_s);
        self.last_transition = Some(LastTransition {
            rate_rad_s: *rate_rad_s,
            dt_s,
            f,
            q,
        });
        (f, q)
    }

    /// GLSDC's covariance at `state`, or the last one evaluated while it still holds there
    /// ([`FIX_REUSE_RANGE_FRACTION`]).
    fn fix_covariance(
        &mut self,
        truth: &Truth,
        state: &TruthState,
        views: &[Option<SensorView>],
    ) -> Option<Matrix6<f64>> {
        if let Some(last) = self.last_fix.as_ref().filter(|l| l.holds_at(state, views)) {
            return last.covariance;
        }
        let covariance = self.fixes.covariance(truth, state, views, &mut self.buf);
        self.last_fix = heapless::Vec::from_slice(views).ok().map(|views| LastFix {
            position_m: state.position_m,
            attitude: state.attitude,
            views,
            covariance,
        });
        covariance
    }

    /// A converged fix at the truth `state` with the beacons of `views`.
    pub fn fix(&mut self, truth: &Truth, state: &TruthState, views: &[Option<SensorView>]) {
        let Some(cov) = self.fix_covariance(truth, state, views) else {
            return;
        };
        if self.p.is_none() {
            self.p = Some(initial_bound(&self.cfg, &cov));
            self.t_s = state.t_s;
            return;
        }
        self.propagate_to(truth, state.t_s);
        if let Some(p) = self.p.as_ref().and_then(|p| add_fix_information(p, &cov)) {
            self.p = Some(p);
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
}

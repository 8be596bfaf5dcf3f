//! Truth generation: deterministic relative trajectory and target attitude, and the beacons
//! each sensor sees at each step.
//!
//! Conventions (crates/nav-types/src/attitude.rs, eqs 6.1-6.3): `C(σ)` maps chaser-frame
//! components to target-frame components, so beacon `R_i` sits at `X_r + C(σ)ᵀ R_i` in
//! the chaser frame, and at `A_d (p − X_d)` in the N frame of a sensor at `X_d` with
//! attitude `A_d`. The target's angular velocity `ω` (relative to the chaser frame) is in
//! target-frame components, so `Ċ = −[ω×] C`.
//!
//! Trajectories:
//! - case study (section VI.B): hold at the start, recede along the start direction at a
//!   constant rate, hold again;
//! - Clohessy-Wiltshire: the closed-form solution of `ẍ = 3n²x + 2nẏ`, `ÿ = −2nẋ`,
//!   `z̈ = −n²z` (x radial, y along track, z orbit normal) in the chaser's Hill frame, the
//!   chaser attitude fixed in that frame (so the target rates of this module are relative
//!   to an LVLH-pointing chaser); a targeted variant solves the initial velocity that
//!   reaches a given point at a given time;
//! - waypoints: C¹ Catmull-Rom interpolation, holding at the ends.
//!
//! Attitude: fixed; constant rate (closed form, `C(t) = exp(−[ω×]t) C₀`); tumbling
//! (torque-free Euler equations with the chaser frame taken as inertial, RK4 at the base
//! tick, pre-computed once so the run loop only looks samples up).
//!
//! Visibility: a beacon is seen when it is in front of the sensor (`z_N > 0`), within the
//! field-of-view half angle (60 deg by default) and its LED faces the sensor (`cos γ > 0`,
//! the eq 3.38 profile is zero behind the LED). No other body occlusion is modelled.
//!
//! The per-step list handed to each emulator is `northstar_emulator::BeaconInView`.

use crate::scenario::{
    beacon_position_m, sensor_position_m, waypoint_position_m, AttitudeMotionConfig, Dispersion,
    FaultConfig, Scenario, ScenarioError, SensitivitySetting, TrajectoryConfig,
};
use nalgebra::{Matrix3, Vector3};
use nav_types::units::inches_to_metres;
use northstar_model::{forward_m_with_normals, CalibrationTable, LedEmitter};

use nav_types::{FrequencyId, Mrp, Quaternion, SensitivityLevel};
pub use northstar_emulator::BeaconInView;

/// The truth at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthState {
    /// Time, s.
    pub t_s: f64,
    /// Target origin in the chaser frame, `X_r`, m.
    pub position_m: Vector3<f64>,
    /// Its rate of change in the chaser frame, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// Target attitude `C(σ)` (chaser to target), canonical MRP.
    pub attitude: Mrp,
    /// Target angular velocity relative to the chaser, target frame, rad/s.
    pub rate_rad_s: Vector3<f64>,
}

impl TruthState {
    /// Range `|X_r|`, m.
    pub fn range_m(&self) -> f64 {
        self.position_m.norm()
    }
}

/// Resolved translational motion.
#[derive(Clone, Debug, PartialEq)]
pub enum Trajectory {
    /// Hold / recede / hold (section VI.B).
    CaseStudy {
        /// Start position, m.
        start_m: Vector3<f64>,
        /// Unit recession direction.
        direction: Vector3<f64>,
        /// Hold, s.
        hold_s: f64,
        /// Recession speed, m/s.
        rate_m_s: f64,
        /// Recession time, s.
        recede_s: f64,
    },
    /// Clohessy-Wiltshire.
    ClohessyWiltshire {
        /// Mean motion, rad/s.
        n_rad_s: f64,
        /// Initial Hill position, m.
        r0_m: Vector3<f64>,
        /// Initial Hill velocity, m/s.
        v0_m_s: Vector3<f64>,
        /// Hill to chaser DCM.
        hill_to_chaser: Matrix3<f64>,
    },
    /// Timed points `(t_s, position_m)`.
    Waypoints(Vec<(f64, Vector3<f64>)>),
}

impl Trajectory {
    /// Position and velocity in the chaser frame at `t_s`.
    pub fn state(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Trajectory::CaseStudy {
                start_m,
                direction,
                hold_s,
                rate_m_s,
                recede_s,
            } => {
                let moving = t_s > *hold_s && t_s < hold_s + recede_s;
                let travelled = (t_s - hold_s).clamp(0.0, *recede_s) * rate_m_s;
                let vel = if moving {
                    direction * *rate_m_s
                } else {
                    Vector3::zeros()
                };
                (start_m + direction * travelled, vel)
            }
            Trajectory::ClohessyWiltshire {
                n_rad_s,
                r0_m,
                v0_m_s,
                hill_to_chaser,
            } => {
                let (r, v) = cw_propagate(*n_rad_s, r0_m, v0_m_s, t_s);
                (hill_to_chaser * r, hill_to_chaser * v)
            }
            Trajectory::Waypoints(points) => catmull_rom(points, t_s),
        }
    }
}

/// CW state transition blocks `(Φrr, Φrv, Φvr, Φvv)` for time `t`, mean motion `n`.
pub fn cw_transition(n: f64, t: f64) -> (Matrix3<f64>, Matrix3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (s, c) = (n * t).sin_cos();
    let nt = n * t;
    #[rustfmt::skip]
    let rr = Matrix3::new(
        4.0 - 3.0 * c, 0.0, 0.0,
        6.0 * (s - nt), 1.0, 0.0,
        0.0, 0.0, c,
    );
    #[rustfmt::skip]
    let rv = Matrix3::new(
        s / n, 2.0 * (1.0 - c) / n, 0.0,
        -2.0 * (1.0 - c) / n, (4.0 * s - 3.0 * nt) / n, 0.0,
        0.0, 0.0, s / n,
    );
    #[rustfmt::skip]
    let vr = Matrix3::new(
        3.0 * n * s, 0.0, 0.0,
        -6.0 * n * (1.0 - c), 0.0, 0.0,
        0.0, 0.0, -n * s,
    );
    #[rustfmt::skip]
    let vv = Matrix3::new(
        c, 2.0 * s, 0.0,
        -2.0 * s, 4.0 * c - 3.0, 0.0,
        0.0, 0.0, c,
    );
    (rr, rv, vr, vv)
}

/// CW closed form: Hill position and velocity at `t` from `(r0, v0)`.
pub fn cw_propagate(
    n: f64,
    r0: &Vector3<f64>,
    v0: &Vector3<f64>,
    t: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let (rr, rv, vr, vv) = cw_transition(n, t);
    (rr * r0 + rv * v0, vr * r0 + vv * v0)
}

/// The CW right-hand side `[v, a]` (for integration checks).
pub fn cw_acceleration(n: f64, r: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        3.0 * n * n * r.x + 2.0 * n * v.y,
        -2.0 * n * v.x,
        -n * n * r.z,
    )
}

/// True when the CW transfer of duration `t` cannot be targeted (Φrv near singular).
pub fn cw_targeting_singular(n: f64, t: f64) -> bool {
    let (_, rv, _, _) = cw_transition(n, t);
    // For small n t, Φrv ≈ t I: compare with t³.
    let det = rv.determinant();
    !det.is_finite() || det.abs() < 1e-6 * t * t * t
}

/// Initial velocity that takes `r0` to `r_t` in time `t` (two-impulse CW targeting).
pub fn cw_target_velocity(
    n: f64,
    r0: &Vector3<f64>,
    r_t: &Vector3<f64>,
    t: f64,
) -> Option<Vector3<f64>> {
    let (rr, rv, _, _) = cw_transition(n, t);
    rv.try_inverse().map(|inv| inv * (r_t - rr * r0))
}

fn catmull_rom(points: &[(f64, Vector3<f64>)], t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let n = points.len();
    if n == 0 {
        return (Vector3::zeros(), Vector3::zeros());
    }
    if n == 1 || t <= points[0].0 {
        return (points[0].1, Vector3::zeros());
    }
    if t >= points[n - 1].0 {
        return (points[n - 1].1, Vector3::zeros());
    }
    let k = points
        .partition_point(|p| p.0 <= t)
        .saturating_sub(1)
        .min(n - 2);
    let (t0, p0) = points[k];
    let (t1, p1) = points[k + 1];
    // Tangents (per unit time): zero at the end points (hold), central differences inside.
    let tangent = |i: usize| -> Vector3<f64> {
        if i == 0 || i == n - 1 {
            Vector3::zeros()
        } else {
            (points[i + 1].1 - points[i - 1].1) / (points[i + 1].0 - points[i - 1].0)
        }
    };
    let (m0, m1) = (tangent(k), tangent(k + 1));
    let h = t1 - t0;
    let u = (t - t0) / h;
    let (u2, u3) = (u * u, u * u * u);
    let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
    let h10 = u3 - 2.0 * u2 + u;
    let h01 = -2.0 * u3 + 3.0 * u2;
    let h11 = u3 - u2;
    let pos = p0 * h00 + m0 * (h10 * h) + p1 * h01 + m1 * (h11 * h);
    let d00 = (6.0 * u2 - 6.0 * u) / h;
    let d10 = 3.0 * u2 - 4.0 * u + 1.0;
    let d01 = (-6.0 * u2 + 6.0 * u) / h;
    let d11 = 3.0 * u2 - 2.0 * u;
    let vel = p0 * d00 + m0 * d10 + p1 * d01 + m1 * d11;
    (pos, vel)
}

/// Resolved attitude motion.
#[derive(Clone, Debug, PartialEq)]
pub enum AttitudeMotion {
    /// Constant.
    Fixed(Quaternion),
    /// Constant rate from an initial attitude.
    ConstantRate {
        /// Initial attitude.
        q0: Quaternion,
        /// Rate, rad/s, target frame.
        rate_rad_s: Vector3<f64>,
    },
    /// Pre-integrated samples at the base tick, `(q, ω)` per step.
    Sampled {
        /// Step, s.
        step_s: f64,
        /// Samples.
        samples: Vec<(Quaternion, Vector3<f64>)>,
    },
}

impl AttitudeMotion {
    /// Attitude quaternion and rate at `t_s`.
    pub fn state(&self, t_s: f64) -> (Quaternion, Vector3<f64>) {
        match self {
            AttitudeMotion::Fixed(q) => (*q, Vector3::zeros()),
            AttitudeMotion::ConstantRate { q0, rate_rad_s } => {
                let w = rate_rad_s.norm();
                // Passive rotation about ω by |ω| t, applied after C₀ (Ċ = −[ω×]C).
                let dq = Quaternion::from_axis_angle(rate_rad_s, w * t_s);
                (dq.compose(q0).normalized(), *rate_rad_s)
            }
            AttitudeMotion::Sampled { step_s, samples } => {
                let k =
                    ((t_s / step_s).round().max(0.0) as usize).min(samples.len().saturating_sub(1));
                samples
                    .get(k)
                    .copied()
                    .unwrap_or((Quaternion::identity(), Vector3::zeros()))
            }
        }
    }
}

/// Quaternion kinematics for the passive convention: `q̇ = ½ Ξ(q) ω` with
/// `q0̇ = −½ q_v·ω`, `q̇_v = ½ (q0 ω + q_v × ω)` (consistent with `Ċ = −[ω×]C`).
pub fn quaternion_rate(q: &Quaternion, w: &Vector3<f64>) -> Quaternion {
    Quaternion::new(-0.5 * q.qv.dot(w), (w * q.q0 + q.qv.cross(w)) * 0.5)
}

/// Euler's torque-free equations, principal axes: `J ω̇ = −ω × J ω`.
pub fn euler_rate(j: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
    let h = j.component_mul(w);
    (-w.cross(&h)).component_div(j)
}

/// One RK4 step of the coupled attitude / rate equations.
pub fn tumble_step(
    q: &Quaternion,
    w: &Vector3<f64>,
    j: &Vector3<f64>,
    dt: f64,
) -> (Quaternion, Vector3<f64>) {
    let add =
        |a: &Quaternion, b: &Quaternion, s: f64| Quaternion::new(a.q0 + b.q0 * s, a.qv + b.qv * s);
    let (k1q, k1w) = (quaternion_rate(q, w), euler_rate(j, w));
    let (q2, w2) = (add(q, &k1q, 0.5 * dt), w + k1w * (0.5 * dt));
    let (k2q, k2w) = (quaternion_rate(&q2, &w2), euler_rate(j, &w2));
    let (q3, w3) = (add(q, &k2q, 0.5 * dt), w + k2w * (0.5 * dt));
    let (k3q, k3w) = (quaternion_rate(&q3, &w3), euler_rate(j, &w3));
    let (q4, w4) = (add(q, &k3q, dt), w + k3w * dt);
    let (k4q, k4w) = (quaternion_rate(&q4, &w4), euler_rate(j, &w4));
    let dq = Quaternion::new(
        k1q.q0 + 2.0 * k2q.q0 + 2.0 * k3q.q0 + k4q.q0,
        k1q.qv + k2q.qv * 2.0 + k3q.qv * 2.0 + k4q.qv,
    );
    let qn = add(q, &dq, dt / 6.0).normalized();
    let wn = w + (k1w + k2w * 2.0 + k3w * 2.0 + k4w) * (dt / 6.0);
    (qn, wn)
}

/// Gaussian draws applied to the initial conditions of one Monte Carlo run (1-sigma
/// scaled by [`Dispersion`]); all zeros for the nominal run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InitialOffsets {
    /// Position offset, m.
    pub position_m: Vector3<f64>,
    /// Velocity offset, m/s (CW only: other trajectories are kinematic).
    pub velocity_m_s: Vector3<f64>,
    /// Small attitude rotation, rad (applied after the initial attitude).
    pub attitude_rad: Vector3<f64>,
    /// Rate offset, rad/s (constant rate and tumbling).
    pub rate_rad_s: Vector3<f64>,
}

impl InitialOffsets {
    /// Scales twelve standard normal draws by the dispersion.
    pub fn from_normals(d: &Dispersion, z: &[f64; 12]) -> Self {
        let v = |k: usize, s: f64| Vector3::new(z[k], z[k + 1], z[k + 2]) * s;
        Self {
            position_m: v(0, d.initial_position_sigma_m),
            velocity_m_s: v(3, d.initial_velocity_sigma_m_s),
            attitude_rad: v(6, d.attitude_sigma_deg.to_radians()),
            rate_rad_s: v(9, d.rate_sigma_deg_s.to_radians()),
        }
    }
}

/// Resolved sensor geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorGeometry {
    /// Sensor id.
    pub id: u8,
    /// `X_d`, chaser frame, m.
    pub position_m: Vector3<f64>,
    /// `A_d`, chaser to N frame.
    pub attitude: Matrix3<f64>,
    /// `cos` of the field-of-view half angle.
    pub cos_fov: f64,
    /// Indices into [`Truth::beacons`] of the beacons this sensor demodulates.
    pub beacon_indices: Vec<usize>,
    /// Level used to convert a held intensity into LED power.
    pub level_for_power: SensitivityLevel,
}

/// Resolved beacon.
#[derive(Clone, Debug, PartialEq)]
pub struct BeaconGeometry {
    /// Frequency.
    pub frequency: FrequencyId,
    /// `R_i`, target frame, m.
    pub position_m: Vector3<f64>,
    /// LED axis, target frame, unit.
    pub led_axis: Vector3<f64>,
    /// Power mode.
    pub power: LedPower,
}

/// How an LED's power is set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LedPower {
    /// Fixed model-unit power.
    Fixed(f64),
    /// Servoed so the on-axis, on-boresight raw intensity is this value.
    HoldIntensityRaw(f64),
}

/// Raw intensity per unit LED power for a beacon on the LED axis and on the boresight of
/// a sensor at level `level`, at range `r_m`: the detailed forward model (eqs 5.10-5.18,
/// B.4) with `P0 = 1`. The model is linear in `P0`, so this scales any power.
pub fn intensity_per_unit_power(r_m: f64, level: SensitivityLevel) -> f64 {
    UnitPowerModel::new().intensity_per_unit_power(r_m, level)
}

/// The Appendix B tables of the four levels with their cell normals (eq 5.18) evaluated
/// once: the intensity servo of [`LedPower::HoldIntensityRaw`] evaluates the forward model
/// for every beacon at every tick, and the normals cost more than the rest of the model.
/// Gives the same bits as [`intensity_per_unit_power`].
#[derive(Clone, Debug, PartialEq)]
pub struct UnitPowerModel {
    levels: [(CalibrationTable, [Vector3<f64>; 4], Vector3<f64>); 4],
}

impl Default for UnitPowerModel {
    fn default() -> Self {
        Self::new()
    }
}

impl UnitPowerModel {
    /// Evaluates the tables, normals and head positions of the four levels.
    pub fn new() -> Self {
        Self {
            levels: SensitivityLevel::ALL.map(|level| {
                let table = CalibrationTable::appendix_b(level);
                let normals = table.cell_normals();
                let head = table.head_position_m();
                (table, normals, head)
            }),
        }
    }

    /// [`intensity_per_unit_power`].
    pub fn intensity_per_unit_power(&self, r_m: f64, level: SensitivityLevel) -> f64 {
        let Some((table, normals, head)) = self.levels.get(level.index()) else {
            return f64::NAN;
        };
        let at = head + Vector3::new(0.0, 0.0, r_m);
        forward_m_with_normals(table, normals, &at, &LedEmitter::facing_sensor(1.0))
            .map_or(f64::NAN, |raw| raw.i)
    }

    /// [`power_for_intensity`].
    pub fn power_for_intensity(&self, i_raw: f64, r_m: f64, level: SensitivityLevel) -> f64 {
        power_from_unit(i_raw, self.intensity_per_unit_power(r_m, level))
    }
}

fn power_from_unit(i_raw: f64, unit: f64) -> f64 {
    if unit.is_finite() && unit > 0.0 {
        i_raw / unit
    } else {
        0.0
    }
}

/// LED power (model units) that gives raw intensity `i_raw` at range `r_m` on axis and on
/// boresight (the target's intensity servo of section VI.B).
pub fn power_for_intensity(i_raw: f64, r_m: f64, level: SensitivityLevel) -> f64 {
    power_from_unit(i_raw, intensity_per_unit_power(r_m, level))
}

/// Raw intensity for power `p0` at range `r_m` (inverse of [`power_for_intensity`]).
pub fn intensity_for_power(p0: f64, r_m: f64, level: SensitivityLevel) -> f64 {
    p0 * intensity_per_unit_power(r_m, level)
}

/// The whole truth model of a scenario run.
#[derive(Clone, Debug)]
pub struct Truth {
    /// Translational motion.
    pub trajectory: Trajectory,
    /// Target attitude motion.
    pub attitude: AttitudeMotion,
    /// Beacons.
    pub beacons: Vec<BeaconGeometry>,
    /// Sensors.
    pub sensors: Vec<SensorGeometry>,
    /// Beacon dropout / saturation windows: `(start_s, end_s, sensor, frequency, scale)`;
    /// scale 0 removes the beacon.
    pub light_faults: Vec<LightFault>,
    /// Position offset added to kinematic trajectories (dispersion).
    pub position_offset_m: Vector3<f64>,
    /// The forward model of the intensity servo, evaluated once.
    unit_power: UnitPowerModel,
}

/// A fault acting on the light a sensor receives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightFault {
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// Sensor (None: all).
    pub sensor: Option<u8>,
    /// Beacon (None: all).
    pub frequency: Option<FrequencyId>,
    /// Power multiplier (0: dropout).
    pub power_scale: f64,
}

impl Truth {
    /// Builds the truth for a validated scenario and one run's initial offsets.
    pub fn new(s: &Scenario, offsets: &InitialOffsets) -> Result<Self, ScenarioError> {
        let trajectory = match &s.trajectory {
            TrajectoryConfig::CaseStudy {
                start_in,
                start_m,
                hold_s,
                recede_rate_in_per_s,
                recede_s,
            } => {
                let start = v3(crate::scenario::either_m(*start_in, *start_m));
                let direction = start.try_normalize(0.0).unwrap_or_else(Vector3::z);
                Trajectory::CaseStudy {
                    start_m: start,
                    direction,
                    hold_s: *hold_s,
                    rate_m_s: inches_to_metres(*recede_rate_in_per_s),
                    recede_s: *recede_s,
                }
            }
            TrajectoryConfig::ClohessyWiltshire {
                mean_motion_rad_s,
                initial_position_m,
                initial_velocity_m_s,
                arrive_position_m,
                arrive_s,
                hill_to_chaser_mrp,
            } => {
                let hill_to_chaser = Mrp(v3(*hill_to_chaser_mrp)).to_dcm();
                let n = *mean_motion_rad_s;
                let r0 = v3(*initial_position_m);
                let v0 = match (initial_velocity_m_s, arrive_position_m, arrive_s) {
                    (Some(v), _, _) => v3(*v),
                    (None, Some(r), Some(t)) => {
                        cw_target_velocity(n, &r0, &v3(*r), *t).unwrap_or_default()
                    }
                    _ => Vector3::zeros(),
                };
                // Dispersions are given in the chaser frame; map them into Hill.
                let to_hill = hill_to_chaser.transpose();
                Trajectory::ClohessyWiltshire {
                    n_rad_s: n,
                    r0_m: r0 + to_hill * offsets.position_m,
                    v0_m_s: v0 + to_hill * offsets.velocity_m_s,
                    hill_to_chaser,
                }
            }
            TrajectoryConfig::Waypoints { points } => Trajectory::Waypoints(
                points
                    .iter()
                    .map(|w| (w.t_s, v3(waypoint_position_m(w))))
                    .collect(),
            ),
        };
        let position_offset_m = if matches!(trajectory, Trajectory::ClohessyWiltshire { .. }) {
            Vector3::zeros()
        } else {
            offsets.position_m
        };

        let tilt = Quaternion::from_axis_angle(&offsets.attitude_rad, offsets.attitude_rad.norm());
        let quat = |m: [f64; 3]| tilt.compose(&Mrp(v3(m)).to_quaternion()).normalized();
        let step_s = s.step_us() as f64 * 1e-6;
        let attitude = match &s.target_attitude {
            AttitudeMotionConfig::Fixed { mrp } => AttitudeMotion::Fixed(quat(*mrp)),
            AttitudeMotionConfig::ConstantRate {
                initial_mrp,
                rate_deg_s,
            } => AttitudeMotion::ConstantRate {
                q0: quat(*initial_mrp),
                rate_rad_s: v3(*rate_deg_s).map(f64::to_radians) + offsets.rate_rad_s,
            },
            AttitudeMotionConfig::Tumbling {
                initial_mrp,
                initial_rate_deg_s,
                inertia_kg_m2,
            } => {
                let j = v3(*inertia_kg_m2);
                let mut q = quat(*initial_mrp);
                let mut w = v3(*initial_rate_deg_s).map(f64::to_radians) + offsets.rate_rad_s;
                let n = s.step_count() as usize;
                let mut samples = Vec::with_capacity(n);
                for _ in 0..n {
                    samples.push((q, w));
                    (q, w) = tumble_step(&q, &w, &j, step_s);
                }
                AttitudeMotion::Sampled { step_s, samples }
            }
        };

        let mut beacons: Vec<BeaconGeometry> = Vec::with_capacity(s.beacons.len());
        for (i, b) in s.beacons.iter().enumerate() {
            let frequency = FrequencyId::new(b.frequency_id).ok_or_else(|| ScenarioError {
                path: format!("beacons[{i}].frequency_id"),
                reason: "not one of the 40 ids 0-39 (Table XXV)".into(),
            })?;
            beacons.push(BeaconGeometry {
                frequency,
                position_m: v3(beacon_position_m(b)),
                led_axis: v3(b.led_axis)
                    .try_normalize(0.0)
                    .unwrap_or_else(|| -Vector3::z()),
                power: match (b.led_power, b.led_hold_intensity_raw) {
                    (Some(p), _) => LedPower::Fixed(p),
                    (None, Some(i)) => LedPower::HoldIntensityRaw(i),
                    (None, None) => LedPower::Fixed(0.0),
                },
            });
        }

        let sensors = s
            .sensors
            .iter()
            .enumerate()
            .map(|(k, c)| SensorGeometry {
                id: c.id,
                position_m: v3(sensor_position_m(c)),
                attitude: Mrp(v3(c.attitude_mrp)).to_dcm(),
                cos_fov: c.fov_half_angle_deg.to_radians().cos(),
                beacon_indices: c
                    .frequency_ids
                    .iter()
                    .filter_map(|f| beacons.iter().position(|b| b.frequency.index() == *f))
                    .collect(),
                level_for_power: match s.sensitivity(k) {
                    Some(SensitivitySetting::Fixed(l)) => l,
                    // Auto: hold the reading on the most sensitive level's scale.
                    _ => SensitivityLevel::L1,
                },
            })
            .collect();

        let light_faults = s
            .faults
            .iter()
            .filter_map(|f| match f {
                FaultConfig::BeaconDropout {
                    frequency_id,
                    sensor,
                    ..
                } => Some(LightFault {
                    start_s: f.start_s(),
                    end_s: f.end_s(),
                    sensor: *sensor,
                    frequency: frequency_id.and_then(FrequencyId::new),
                    power_scale: 0.0,
                }),
                FaultConfig::Saturation {
                    sensor,
                    power_scale,
                    ..
                } => Some(LightFault {
                    start_s: f.start_s(),
                    end_s: f.end_s(),
                    sensor: *sensor,
                    frequency: None,
                    power_scale: *power_scale,
                }),
                _ => None,
            })
            .collect();

        Ok(Self {
            trajectory,
            attitude,
            beacons,
            sensors,
            light_faults,
            position_offset_m,
            unit_power: UnitPowerModel::new(),
        })
    }

    /// The truth at `t_s`.
    pub fn state(&self, t_s: f64) -> TruthState {
        let (p, v) = self.trajectory.state(t_s);
        let (q, w) = self.attitude.state(t_s);
        TruthState {
            t_s,
            position_m: p + self.position_offset_m,
            velocity_m_s: v,
            attitude: Mrp::from_quaternion(&q),
            rate_rad_s: w,
        }
    }

    /// Fills `out` with the beacons sensor `sensor_index` sees at `state` (cleared first;
    /// no allocation once `out` has grown to the sensor's beacon count).
    pub fn beacons_in_view(
        &self,
        sensor_index: usize,
        state: &TruthState,
        out: &mut Vec<BeaconInView>,
    ) {
        out.clear();
        let Some(sensor) = self.sensors.get(sensor_index) else {
            return;
        };
        let c_t = state.attitude.to_dcm().transpose();
        for &bi in &sensor.beacon_indices {
            let Some(b) = self.beacons.get(bi) else {
                continue;
            };
            let scale = self.light_scale(sensor.id, b.frequency, state.t_s);
            if scale <= 0.0 {
                continue;
            }
            // eq 6.2: beacon in the chaser frame, then the sensor N frame (eq 6.1).
            let p_chaser = state.position_m + c_t * b.position_m;
            let p_n = sensor.attitude * (p_chaser - sensor.position_m);
            let r = p_n.norm();
            if r.is_nan() || r <= 0.0 || p_n.z <= 0.0 || p_n.z < sensor.cos_fov * r {
                continue;
            }
            let axis_n = sensor.attitude * (c_t * b.led_axis);
            // LED to sensor direction is −p_n / r; no light from behind the LED.
            if axis_n.dot(&(-p_n)) <= 0.0 {
                continue;
            }
            let power = match b.power {
                LedPower::Fixed(p) => p,
                LedPower::HoldIntensityRaw(i) => {
                    self.unit_power
                        .power_for_intensity(i, r, sensor.level_for_power)
                }
            } * scale;
            out.push(BeaconInView {
                frequency: b.frequency,
                position_n_m: p_n,
                led: LedEmitter { power, axis_n },
            });
        }
    }

    fn light_scale(&self, sensor_id: u8, f: FrequencyId, t_s: f64) -> f64 {
        let mut scale = 1.0;
        for lf in &self.light_faults {
            if t_s >= lf.start_s
                && t_s < lf.end_s
                && lf.sensor.is_none_or(|s| s == sensor_id)
                && lf.frequency.is_none_or(|g| g == f)
            {
                scale *= lf.power_scale;
            }
        }
        scale
    }
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// Attitude error angle between two attitudes, rad (the rotation `C_est C_trueᵀ`).
pub fn attitude_error_rad(truth: &Mrp, estimate: &Mrp) -> f64 {
    attitude_error_vector_rad(truth, estimate).norm()
}

/// Small-angle attitude error vector `δθ` with `C_est = exp(−[δθ×]) C_true`, rad.
pub fn attitude_error_vector_rad(truth: &Mrp, estimate: &Mrp) -> Vector3<f64> {
    let dq = estimate
        .to_quaternion()
        .compose(&truth.to_quaternion().conjugate())
        .normalized();
    let (q0, qv) = if dq.q0 < 0.0 {
        (-dq.q0, -dq.qv)
    } else {
        (dq.q0, dq.qv)
    };
    let s = qv.norm();
    if s < 1e-12 {
        return qv * 2.0;
    }
    qv * (2.0 * s.atan2(q0) / s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use northstar_model::forward_m;

    #[test]
    fn precomputed_servo_model_gives_the_bits_of_the_direct_forward_model() {
        let model = UnitPowerModel::new();
        for level in SensitivityLevel::ALL {
            let table = CalibrationTable::appendix_b(level);
            for k in 0..400 {
                let r_m = 0.05 + 0.02 * k as f64;
                let at = table.head_position_m() + Vector3::new(0.0, 0.0, r_m);
                let direct = forward_m(&table, &at, &LedEmitter::facing_sensor(1.0))
                    .map_or(f64::NAN, |raw| raw.i);
                let fast = model.intensity_per_unit_power(r_m, level);
                assert_eq!(direct.to_bits(), fast.to_bits(), "level {level:?} r {r_m}");
                assert!(direct > 0.0);
                assert_eq!(
                    power_for_intensity(5000.0, r_m, level).to_bits(),
                    model.power_for_intensity(5000.0, r_m, level).to_bits()
                );
            }
        }
    }
}

//! Inputs and outputs of the solver: geometry, observations, configuration, solution.
//!
//! Everything the solver computes with is generic over the scalar `T: Real` (`f32` in
//! flight, `f64` the default and the reference). The configuration ([`SolverConfig`]) is
//! plain `f64` data; the geometry is validated in `f64` ([`Geometry::new`]) and narrowed
//! once to the flight precision ([`Geometry::convert`]).

use crate::{LineOfSight, MAX_BEACONS, MAX_OBS, MAX_SENSORS};
use heapless::Vec;
use nalgebra::{Matrix3, Matrix6, Vector2, Vector3};
use nav_types::{convert3, Mrp, Real};
use serde::{Deserialize, Serialize};

/// Largest departure of a sensor attitude from a proper rotation: `|A Aᵀ − I|` per entry
/// and `|det A − 1|`.
pub const ROTATION_TOLERANCE: f64 = 1e-9;

/// Why a geometry or configuration was rejected.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A number is NaN or infinite.
    #[error("{field} is not finite")]
    NonFinite {
        /// The field (or group of fields) holding the number.
        field: &'static str,
    },
    /// A sensor attitude matrix is not a proper rotation (orthonormal, det +1, to 1e-9).
    #[error(
        "sensor attitude is not a proper rotation: |A Aᵀ − I| reaches {orthogonality_error:e} and det A is {determinant}, allowed {ROTATION_TOLERANCE:e} from the identity and from 1"
    )]
    NotARotation {
        /// Largest entry of `|A Aᵀ − I|`.
        orthogonality_error: f64,
        /// `det A`.
        determinant: f64,
    },
    /// More sensors or beacons than the compile-time capacity.
    #[error("{found} {what} where at most {max} fit")]
    Capacity {
        /// "sensors" or "beacons".
        what: &'static str,
        /// How many were given.
        found: usize,
        /// The compile-time capacity.
        max: usize,
    },
    /// A configuration value is outside its allowed range (named).
    #[error("{field} is {value}, outside the allowed {allowed}")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
}

/// One Northstar sensor on the chaser.
///
/// `position_m` is `X_d`, the origin of the sensor's N frame in chaser-frame components
/// (eq 6.2); `attitude_chaser_to_sensor` is `A_d`, mapping chaser-frame components to N-frame
/// components (eq 6.1); `head_offset_m` is the optical head `d_N` in the N frame (eq 5.27,
/// `CalibrationTable::head_position_m`), so every line of sight starts at
/// [`SensorMount::head_position_chaser_m`] `= X_d + A_dᵀ d_N`. `pinhole_h_raw` is the
/// pin-hole constant H (Table XVI) used only to express post-fit residuals in raw units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorMount<T: Real = f64> {
    /// `X_d`, chaser frame, metres.
    pub position_m: Vector3<T>,
    /// `A_d`, chaser-frame to sensor N-frame components.
    pub attitude_chaser_to_sensor: Matrix3<T>,
    /// `d_N`, sensor N frame, metres.
    pub head_offset_m: Vector3<T>,
    /// Pin-hole H of Table XVI, raw units per unit of tan(angle).
    pub pinhole_h_raw: T,
}

impl<T: Real> SensorMount<T> {
    /// Chaser-frame position of the optical head, `X_d + A_dᵀ d_N` (eq 5.27 moved to the
    /// chaser frame): where the measured lines of sight start.
    pub fn head_position_chaser_m(&self) -> Vector3<T> {
        self.position_m + self.attitude_chaser_to_sensor.transpose() * self.head_offset_m
    }

    /// The same mount in precision `U` (validated in `f64` before).
    pub fn convert<U: Real>(&self) -> SensorMount<U> {
        SensorMount {
            position_m: convert3(&self.position_m),
            attitude_chaser_to_sensor: self.attitude_chaser_to_sensor.map(|x| U::of(x.widen())),
            head_offset_m: convert3(&self.head_offset_m),
            pinhole_h_raw: U::of(self.pinhole_h_raw.widen()),
        }
    }
}

impl SensorMount {
    /// A validated mount: finite numbers, `A_d` a proper rotation, `H > 0`.
    pub fn new(
        position_m: Vector3<f64>,
        attitude_chaser_to_sensor: Matrix3<f64>,
        head_offset_m: Vector3<f64>,
        pinhole_h_raw: f64,
    ) -> Result<Self, ConfigError> {
        let m = Self {
            position_m,
            attitude_chaser_to_sensor,
            head_offset_m,
            pinhole_h_raw,
        };
        m.validate()?;
        Ok(m)
    }

    /// A mount whose head offset and pin-hole H come from the sensor's calibration table
    /// (`d_N` of eq 5.27, H of Table XVI for the table's sensitivity level).
    pub fn from_calibration(
        position_m: Vector3<f64>,
        attitude_chaser_to_sensor: Matrix3<f64>,
        table: &northstar_model::CalibrationTable,
    ) -> Result<Self, ConfigError> {
        Self::new(
            position_m,
            attitude_chaser_to_sensor,
            table.head_position_m(),
            northstar_model::pinhole::h_for(table.level),
        )
    }

    /// Checks the invariants of [`SensorMount::new`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let a = &self.attitude_chaser_to_sensor;
        let finite = self.position_m.iter().all(|v| v.is_finite())
            && a.iter().all(|v| v.is_finite())
            && self.head_offset_m.iter().all(|v| v.is_finite())
            && self.pinhole_h_raw.is_finite();
        if !finite {
            return Err(ConfigError::NonFinite {
                field: "sensor mount (position, attitude, head offset or pin-hole H)",
            });
        }
        let orthogonality_error = (a * a.transpose() - Matrix3::identity()).abs().max();
        let determinant = a.determinant();
        if orthogonality_error > ROTATION_TOLERANCE
            || (determinant - 1.0).abs() > ROTATION_TOLERANCE
        {
            return Err(ConfigError::NotARotation {
                orthogonality_error,
                determinant,
            });
        }
        if self.pinhole_h_raw <= 0.0 {
            return Err(ConfigError::OutOfRange {
                field: "pinhole_h_raw",
                value: self.pinhole_h_raw,
                allowed: "above 0 raw units",
            });
        }
        Ok(())
    }
}

/// The target's beacons `R_i` in the target frame, metres (eqs 6.10-6.14 for the case study).
#[derive(Clone, Debug, PartialEq)]
pub struct Target<T: Real = f64> {
    /// Beacon positions; the index is the beacon index used by [`Observation::beacon`].
    pub beacons_m: Vec<Vector3<T>, MAX_BEACONS>,
}

impl<T: Real> Target<T> {
    /// The same target in precision `U`.
    pub fn convert<U: Real>(&self) -> Target<U> {
        Target {
            beacons_m: self.beacons_m.iter().map(convert3).collect(),
        }
    }
}

impl Target {
    /// A validated target (finite positions, at most [`MAX_BEACONS`]).
    pub fn new(beacons_m: &[Vector3<f64>]) -> Result<Self, ConfigError> {
        let mut v = Vec::new();
        for b in beacons_m {
            if !b.iter().all(|x| x.is_finite()) {
                return Err(ConfigError::NonFinite {
                    field: "beacon position",
                });
            }
            v.push(*b).map_err(|_| ConfigError::Capacity {
                what: "beacons",
                found: beacons_m.len(),
                max: MAX_BEACONS,
            })?;
        }
        Ok(Self { beacons_m: v })
    }
}

/// Everything known and fixed: the sensors on the chaser and the beacons on the target.
#[derive(Clone, Debug, PartialEq)]
pub struct Geometry<T: Real = f64> {
    /// Sensors; the index is [`Observation::sensor`].
    pub sensors: Vec<SensorMount<T>, MAX_SENSORS>,
    /// The target's beacons.
    pub target: Target<T>,
}

impl<T: Real> Geometry<T> {
    /// The same geometry in precision `U`: validate in `f64` with [`Geometry::new`], then
    /// narrow once to the precision the solver runs in.
    pub fn convert<U: Real>(&self) -> Geometry<U> {
        Geometry {
            sensors: self.sensors.iter().map(SensorMount::convert).collect(),
            target: self.target.convert(),
        }
    }
}

impl Geometry {
    /// A validated geometry.
    pub fn new(sensors: &[SensorMount], target: Target) -> Result<Self, ConfigError> {
        let mut v = Vec::new();
        for s in sensors {
            s.validate()?;
            v.push(*s).map_err(|_| ConfigError::Capacity {
                what: "sensors",
                found: sensors.len(),
                max: MAX_SENSORS,
            })?;
        }
        Ok(Self { sensors: v, target })
    }
}

/// One measured line of sight: sensor `sensor` saw beacon `beacon` along `los`
/// (N-frame unit vector from the head, with its tangent-plane covariance).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation<T: Real = f64> {
    /// Index into [`Geometry::sensors`].
    pub sensor: u8,
    /// Index into [`Target::beacons_m`].
    pub beacon: u8,
    /// The calibrated line of sight (the output of `northstar_model::inverse`).
    pub los: LineOfSight<T>,
}

impl<T: Real> Observation<T> {
    /// The same observation in precision `U`.
    pub fn convert<U: Real>(&self) -> Observation<U> {
        Observation {
            sensor: self.sensor,
            beacon: self.beacon,
            los: self.los.convert(),
        }
    }
}

/// Target pose relative to the chaser: `X_r` (chaser frame, metres) and `σ` with
/// `C(σ)` chaser → target (eqs 6.2-6.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose<T: Real = f64> {
    /// `X_r`, target-frame origin in chaser-frame components, metres.
    pub position_m: Vector3<T>,
    /// `σ`, chaser → target.
    pub attitude: Mrp<T>,
}

impl<T: Real> Pose<T> {
    /// Builds a pose.
    pub fn new(position_m: Vector3<T>, attitude: Mrp<T>) -> Self {
        Self {
            position_m,
            attitude,
        }
    }

    /// Chaser-frame position of beacon `r_target_m` (target frame): `X_r + C(σ)ᵀ R_i` (eq 6.2).
    pub fn beacon_in_chaser_m(&self, r_target_m: &Vector3<T>) -> Vector3<T> {
        self.position_m + self.attitude.to_dcm().transpose() * r_target_m
    }

    /// The same pose in precision `U`.
    pub fn convert<U: Real>(&self) -> Pose<U> {
        Pose::new(convert3(&self.position_m), self.attitude.convert())
    }
}

/// Solver tuning. Plain data; check with [`SolverConfig::validate`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverConfig {
    /// Iteration limit of eq 5.39.
    pub max_iterations: u8,
    /// Convergence: stop when `|Δσ| ≤ tol` and `|ΔX_r| ≤ tol · max(|X_r|, 1 mm)`.
    pub tolerance: f64,
    /// Convergence, statistical: also stop when the step is at most this many standard
    /// deviations long in the metric of the solution's own covariance,
    /// `√(Δxᵀ HᵀR⁻¹H Δx) ≤ step_sigma_tolerance` (0 disables it). With noisy lines of sight
    /// Gauss-Newton converges only linearly, and the absolute `tolerance` then costs several
    /// iterations that move the pose by less than a thousandth of its own uncertainty
    /// (see `docs/glsdc.md`).
    #[serde(default = "default_step_sigma_tolerance")]
    pub step_sigma_tolerance: f64,
    /// Step guard: the largest MRP change accepted in one iteration (the whole step is scaled).
    pub max_mrp_step: f64,
    /// Step guard: the largest position change in one iteration, as a multiple of
    /// `max(|X_r|, 1 cm)`.
    pub max_position_step_ratio: f64,
    /// Step guard: halvings of a step that does not lower the cost before giving up.
    pub max_halvings: u8,
    /// Work bound: linearisations of every line of sight (the solve's unit of work, one per
    /// trial iterate) in one solve, the first included; 0 leaves only `max_iterations` and
    /// `max_halvings`, up to `1 + max_iterations (1 + max_halvings)`. A solve that reaches
    /// it ends as if at `max_iterations` (`SolveStatus::MaxIterations`, with the covariance
    /// at its last iterate), so a flight cycle's worst case is stated, not only measured.
    #[serde(default)]
    pub max_linearisations: u16,
    /// Divergence: an iterate farther than this from the chaser, metres.
    pub max_range_m: f64,
    /// Ill-conditioning: smallest accepted reciprocal condition estimate of the
    /// Jacobi-scaled normal matrix `HᵀR⁻¹H` (see `docs/glsdc.md`).
    pub min_rcond: f64,
}

/// Default of [`SolverConfig::step_sigma_tolerance`]: a step of 1e-3 sigma.
fn default_step_sigma_tolerance() -> f64 {
    1e-3
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            tolerance: 1e-8,
            step_sigma_tolerance: default_step_sigma_tolerance(),
            max_mrp_step: 0.5,
            max_position_step_ratio: 10.0,
            max_halvings: 20,
            max_linearisations: 0,
            max_range_m: 100.0,
            min_rcond: 1e-13,
        }
    }
}

impl SolverConfig {
    /// Checks every field is finite and in range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let f = [
            self.tolerance,
            self.step_sigma_tolerance,
            self.max_mrp_step,
            self.max_position_step_ratio,
            self.max_range_m,
            self.min_rcond,
        ];
        if !f.iter().all(|v| v.is_finite()) {
            return Err(ConfigError::NonFinite {
                field: "solver tolerance, step limit, range or rcond",
            });
        }
        let out = |field, value, allowed| {
            Err(ConfigError::OutOfRange {
                field,
                value,
                allowed,
            })
        };
        if self.max_iterations == 0 {
            return out("max_iterations", 0.0, "at least 1");
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return out("tolerance", self.tolerance, "above 0 and below 1");
        }
        if !(self.step_sigma_tolerance >= 0.0 && self.step_sigma_tolerance < 1.0) {
            let v = self.step_sigma_tolerance;
            return out("step_sigma_tolerance", v, "0 or above and below 1");
        }
        if self.max_mrp_step <= 0.0 {
            return out("max_mrp_step", self.max_mrp_step, "above 0");
        }
        if self.max_position_step_ratio <= 0.0 {
            let v = self.max_position_step_ratio;
            return out("max_position_step_ratio", v, "above 0");
        }
        if self.max_range_m <= 0.0 {
            return out("max_range_m", self.max_range_m, "above 0 m");
        }
        if !(self.min_rcond > 0.0 && self.min_rcond < 1.0) {
            return out("min_rcond", self.min_rcond, "above 0 and below 1");
        }
        Ok(())
    }
}

/// How a solve ended. Only [`SolveStatus::Converged`] (and, with care,
/// [`SolveStatus::MaxIterations`]) carry a usable pose and covariance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolveStatus {
    /// The step met the tolerance.
    Converged,
    /// The iteration limit was reached first; pose and covariance are the last iterate's.
    MaxIterations,
    /// The iterate left the valid domain (beyond `max_range_m`, a beacon on a sensor head)
    /// or no fraction of the Gauss-Newton step lowered the cost.
    Diverged,
    /// The normal matrix `HᵀR⁻¹H` is singular or nearly so (degenerate geometry, e.g.
    /// collinear beacons): the pose is not observable.
    IllConditioned,
    /// Fewer than three observations or fewer than three distinct beacons.
    TooFewObservations,
    /// A non-finite number in the inputs or during the iteration.
    NonFinite,
    /// Bad input: an observation references a missing sensor or beacon, a covariance is
    /// not positive definite, a line of sight is not a unit vector, more than
    /// [`MAX_OBS`] observations, or an invalid configuration.
    InvalidInput,
}

impl SolveStatus {
    /// True when the pose and covariance may be used by the filter.
    pub fn is_usable(&self) -> bool {
        matches!(self, SolveStatus::Converged)
    }
}

/// Post-fit residual of one observation, for the health monitor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Residual<T: Real = f64> {
    /// Sensor index.
    pub sensor: u8,
    /// Beacon index.
    pub beacon: u8,
    /// Measured minus predicted direction in the observation's tangent basis, radians.
    pub tangent_rad: Vector2<T>,
    /// The same residual in raw Northstar X, Y units through the pin-hole model
    /// (eq 4.1 with H of Table XVI): `H·(b̃x/b̃z − b̂x/b̂z, b̃y/b̃z − b̂y/b̂z)`;
    /// `None` when either direction is not in front of the sensor.
    pub raw: Option<[T; 2]>,
    /// Squared Mahalanobis norm `eᵀ R⁻¹ e` (chi-square with 2 dof for a correct model).
    pub normalized_sq: T,
}

/// The result of [`crate::solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct Solution<T: Real = f64> {
    /// The final iterate (σ canonical, `|σ| ≤ 1`).
    pub pose: Pose<T>,
    /// 6x6 covariance `(HᵀR⁻¹H)⁻¹` of the error `[X̂_r − X_r (m); δθ (rad)]`, where `δθ` is
    /// the small-angle rotation vector in target-frame components with
    /// `C(σ̂) ≈ (I − [δθ×]) C_true`. Equivalently, the covariance of the MEKF error state
    /// `[X_r − X̂_r; δθ']` with `C_true ≈ (I − [δθ'×]) C(σ̂)` (both signs flip together).
    /// Zero when the status has no covariance (not invertible).
    pub covariance: Matrix6<T>,
    /// The same covariance in the solved parameters `[X_r; σ]` (MRP).
    pub covariance_mrp: Matrix6<T>,
    /// How the solve ended.
    pub status: SolveStatus,
    /// Iterations of eq 5.39 performed.
    pub iterations: u8,
    /// Linearisations of every line of sight performed, the first included (at most
    /// `SolverConfig::max_linearisations` when that is set).
    pub linearisations: u16,
    /// Final cost `J = ½ Σ eᵀ R⁻¹ e` (eq 6.4).
    pub cost: T,
    /// Reciprocal condition estimate of the last scaled normal matrix.
    pub rcond: T,
    /// Post-fit residuals, in the order of the observations.
    pub residuals: Vec<Residual<T>, MAX_OBS>,
}

impl<T: Real> Solution<T> {
    /// A solution not solved yet (status [`SolveStatus::InvalidInput`], the identity pose at
    /// the origin, zero covariance, no residuals): the buffer [`crate::solve_into`] writes.
    pub fn empty() -> Self {
        Self {
            pose: Pose::new(Vector3::zeros(), Mrp::identity()),
            covariance: Matrix6::zeros(),
            covariance_mrp: Matrix6::zeros(),
            status: SolveStatus::InvalidInput,
            iterations: 0,
            linearisations: 0,
            cost: T::zero(),
            rcond: T::zero(),
            residuals: Vec::new(),
        }
    }
}

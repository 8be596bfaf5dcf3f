//! Filter configuration: plain serde data checked by [`FilterConfig::validate`].
//!
//! Every field carries its unit in its name. [`FilterConfig::default`] is a docking
//! configuration (50 Hz step, LEO mean motion, small process noise, a 99.9 % gate) that the
//! Monte Carlo tests use; missions override it from their configuration file.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// A signed chaser body axis, used to say which chaser axis points along an LVLH axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SignedAxis {
    /// Chaser +X.
    PlusX,
    /// Chaser −X.
    MinusX,
    /// Chaser +Y.
    PlusY,
    /// Chaser −Y.
    MinusY,
    /// Chaser +Z.
    PlusZ,
    /// Chaser −Z.
    MinusZ,
}

impl SignedAxis {
    /// The axis as a unit vector in chaser components.
    pub fn unit(self) -> Vector3<f64> {
        match self {
            Self::PlusX => Vector3::x(),
            Self::MinusX => -Vector3::x(),
            Self::PlusY => Vector3::y(),
            Self::MinusY => -Vector3::y(),
            Self::PlusZ => Vector3::z(),
            Self::MinusZ => -Vector3::z(),
        }
    }
}

/// How the chaser body axes sit in the chaser's LVLH (Hill) frame while it holds its nominal
/// docking attitude. The orbit normal is `radial × along_track`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LvlhAxes {
    /// Chaser axis along the radial direction (away from the Earth).
    pub radial: SignedAxis,
    /// Chaser axis along the orbital velocity direction.
    pub along_track: SignedAxis,
}

impl LvlhAxes {
    /// The chaser axes equal the Hill axes (x radial, y along-track, z orbit normal).
    pub const IDENTITY: Self = Self {
        radial: SignedAxis::PlusX,
        along_track: SignedAxis::PlusY,
    };

    /// `C_LC`: maps chaser components to LVLH (Hill) components; `None` if the two axes are
    /// not perpendicular.
    pub fn chaser_to_lvlh(&self) -> Option<Matrix3<f64>> {
        let r = self.radial.unit();
        let a = self.along_track.unit();
        if r.dot(&a) != 0.0 {
            return None;
        }
        let h = r.cross(&a);
        // Rows are the LVLH axes written in chaser components.
        Some(Matrix3::from_rows(&[
            r.transpose(),
            a.transpose(),
            h.transpose(),
        ]))
    }
}

/// How a pose fix's position is compared with the prediction in the update (docs/filter.md,
/// "Fix parameterisation"). The covariance handed with the fix is always Cartesian; the
/// filter maps it through the parameterisation's Jacobian at the prediction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FixRange {
    /// The position `X_r` itself (eq 6.1).
    #[default]
    Cartesian,
    /// Bearing (gnomonic, about the predicted line of sight) and inverse range from
    /// `fix_origin_m`: Gaussian when the range comes from a parallax angle.
    InverseRange,
}

/// Navigation filter configuration (plain data; check with [`FilterConfig::validate`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterConfig {
    /// The application's fixed step, microseconds.
    pub step_us: u64,
    /// Clohessy-Wiltshire mean motion n of the chaser orbit, rad/s; 0 gives constant velocity.
    pub mean_motion_rad_s: f64,
    /// Chaser axes in the LVLH frame (only matters when `mean_motion_rad_s > 0`).
    pub lvlh_axes: LvlhAxes,
    /// Power spectral density of the white relative acceleration noise, per axis, m²/s³.
    pub accel_psd_m2_s3: f64,
    /// Power spectral density of the white target angular acceleration noise, per axis, rad²/s³.
    pub angular_accel_psd_rad2_s3: f64,
    /// Probability of the chi-square innovation gate (6 degrees of freedom), e.g. 0.999.
    pub gate_probability: f64,
    /// Initial 1-sigma of each velocity component at initialisation, m/s.
    pub init_velocity_sigma_m_s: f64,
    /// Initial 1-sigma of each target rate component at initialisation, rad/s.
    pub init_rate_sigma_rad_s: f64,
    /// Power spectral density of the chaser gyro white noise (angle random walk squared),
    /// per axis, rad²/s; used only on steps that take a gyro sample.
    pub gyro_noise_psd_rad2_s: f64,
    /// Oldest accepted fix relative to the filter time, microseconds.
    pub max_fix_age_us: u64,
    /// Largest plausible chaser gyro rate magnitude, rad/s; larger samples are rejected.
    pub max_gyro_rate_rad_s: f64,
    /// With no accepted fix for this long the quality flag becomes `Coasting`, microseconds.
    pub coast_after_us: u64,
    /// `Good` quality needs every position sigma at or below this, m.
    pub good_position_sigma_m: f64,
    /// `Good` quality needs every velocity sigma at or below this, m/s.
    pub good_velocity_sigma_m_s: f64,
    /// `Good` quality needs every attitude sigma at or below this, rad.
    pub good_attitude_sigma_rad: f64,
    /// How the fix position enters the update (added with a default: older configuration
    /// files keep working).
    #[serde(default)]
    pub fix_range: FixRange,
    /// Origin of the fix's bearing and range, chaser axes, m: the midpoint of the sensor
    /// heads (zero in every shipped geometry, whose heads sit symmetric about the origin).
    #[serde(default)]
    pub fix_origin_m: [f64; 3],
    /// Manoeuvre response: after this many pose fixes in a row rejected by the gate, the
    /// next gated fix is judged again with the covariance of an unknown velocity and rate
    /// change since the last accepted fix, of the initial sigmas' size
    /// (`init_velocity_sigma_m_s`, `init_rate_sigma_rad_s`: docs/filter.md, "Manoeuvres").
    /// 0 never assumes a manoeuvre. A consistent filter gates three fixes in a row once in
    /// 10^9 at `gate_probability` 0.999.
    #[serde(default = "default_manoeuvre_after_gated")]
    pub manoeuvre_after_gated: u8,
    /// Initialisation window: the filter starts from the mean of this many pose fixes that
    /// agree within the covariance of the widest of them (a chi-square test of their spread
    /// at `gate_probability`), with that widest covariance (docs/filter.md, "Initialisation
    /// window"); 1 starts from the first fix. 1 to [`MAX_INIT_WINDOW_FIXES`].
    #[serde(default = "default_init_window_fixes")]
    pub init_window_fixes: u8,
}

/// The largest [`FilterConfig::init_window_fixes`]: the window waits this many fix periods
/// before the filter has a state.
pub const MAX_INIT_WINDOW_FIXES: u8 = 16;

/// The default [`FilterConfig::init_window_fixes`]: the first fix (the filter crate's
/// behaviour before the window; the application chooses its own, fsw-core
/// `config::filter_tuning`).
fn default_init_window_fixes() -> u8 {
    1
}

/// The default [`FilterConfig::manoeuvre_after_gated`].
fn default_manoeuvre_after_gated() -> u8 {
    3
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            step_us: 20_000,
            // A 400 km circular orbit: sqrt(mu / a^3) with a = 6778 km.
            mean_motion_rad_s: 1.1e-3,
            lvlh_axes: LvlhAxes::IDENTITY,
            accel_psd_m2_s3: 1e-8,
            angular_accel_psd_rad2_s3: 1e-9,
            gate_probability: 0.999,
            gyro_noise_psd_rad2_s: 1e-10,
            init_velocity_sigma_m_s: 0.1,
            init_rate_sigma_rad_s: 0.02,
            max_fix_age_us: 250_000,
            max_gyro_rate_rad_s: 0.5,
            coast_after_us: 1_000_000,
            // Section II.D: 1 cm, 1 cm/s, 1 deg at docking; `Good` asks for a third of that.
            good_position_sigma_m: 0.01 / 3.0,
            good_velocity_sigma_m_s: 0.01 / 3.0,
            good_attitude_sigma_rad: (1.0f64 / 3.0).to_radians(),
            fix_range: FixRange::default(),
            fix_origin_m: [0.0; 3],
            manoeuvre_after_gated: default_manoeuvre_after_gated(),
            init_window_fixes: default_init_window_fixes(),
        }
    }
}

/// Why a configuration was refused: the field, the value found and (in the message) the
/// range allowed.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// `step_us` is zero or above one second.
    #[error("filter step_us is {step_us} us, outside 1 to 1000000 us")]
    Step {
        /// The step found.
        step_us: u64,
    },
    /// The mean motion is negative, not finite, or above 0.01 rad/s (below a 10 min orbit).
    #[error("mean_motion_rad_s is {rad_s} rad/s, outside 0 to 0.01 rad/s")]
    MeanMotion {
        /// The mean motion found.
        rad_s: f64,
    },
    /// The two LVLH axes are not perpendicular.
    #[error(
        "LVLH radial axis {radial:?} and along-track axis {along_track:?} are not perpendicular"
    )]
    LvlhAxes {
        /// The radial axis found.
        radial: SignedAxis,
        /// The along-track axis found.
        along_track: SignedAxis,
    },
    /// A process noise density is negative or not finite.
    #[error("process noise {field} is {value}; it must be finite and 0 or above")]
    ProcessNoise {
        /// The field.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// The gate probability is not inside (0, 1).
    #[error("gate_probability is {value}, outside the open interval 0 to 1")]
    GateProbability {
        /// The value found.
        value: f64,
    },
    /// An initial sigma is not positive and finite.
    #[error("initial sigma {field} is {value}; it must be finite and above 0")]
    InitialSigma {
        /// The field.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// `max_fix_age_us` is zero.
    #[error("max_fix_age_us is 0; it must be at least 1 us")]
    FixAge,
    /// The gyro limit is not positive and finite.
    #[error("max_gyro_rate_rad_s is {value} rad/s; it must be finite and above 0")]
    GyroLimit {
        /// The value found.
        value: f64,
    },
    /// The fix origin has a non-finite component.
    #[error("fix_origin_m component {axis} is {value} m; it must be finite")]
    FixOrigin {
        /// The component (0, 1, 2).
        axis: usize,
        /// The value found.
        value: f64,
    },
    /// `init_window_fixes` is 0 or above [`MAX_INIT_WINDOW_FIXES`].
    #[error("init_window_fixes is {fixes}, outside 1 to 16")]
    InitWindow {
        /// The value found.
        fixes: u8,
    },
    /// A quality threshold is not positive and finite, or `coast_after_us` is zero.
    #[error("quality threshold {field} is {value}; it must be finite and above 0")]
    Quality {
        /// The field.
        field: &'static str,
        /// The value found (`coast_after_us` in microseconds).
        value: f64,
    },
}

/// The first of `fields` whose value fails `ok`: its name and value.
fn first_failing(
    fields: &[(&'static str, f64)],
    ok: fn(f64) -> bool,
) -> Option<(&'static str, f64)> {
    fields.iter().copied().find(|&(_, v)| !ok(v))
}

fn positive_finite(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

fn non_negative_finite(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

impl FilterConfig {
    /// The step in seconds.
    pub fn step_s(&self) -> f64 {
        self.step_us as f64 * 1e-6
    }

    /// Checks every field; the filter is only built from a configuration that passes.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.step_us == 0 || self.step_us > 1_000_000 {
            return Err(ConfigError::Step {
                step_us: self.step_us,
            });
        }
        if !non_negative_finite(self.mean_motion_rad_s) || self.mean_motion_rad_s > 0.01 {
            return Err(ConfigError::MeanMotion {
                rad_s: self.mean_motion_rad_s,
            });
        }
        if self.lvlh_axes.chaser_to_lvlh().is_none() {
            return Err(ConfigError::LvlhAxes {
                radial: self.lvlh_axes.radial,
                along_track: self.lvlh_axes.along_track,
            });
        }
        let noise = [
            ("accel_psd_m2_s3", self.accel_psd_m2_s3),
            ("angular_accel_psd_rad2_s3", self.angular_accel_psd_rad2_s3),
            ("gyro_noise_psd_rad2_s", self.gyro_noise_psd_rad2_s),
        ];
        if let Some((field, value)) = first_failing(&noise, non_negative_finite) {
            return Err(ConfigError::ProcessNoise { field, value });
        }
        // Also refuses NaN.
        if !(self.gate_probability > 0.0 && self.gate_probability < 1.0) {
            return Err(ConfigError::GateProbability {
                value: self.gate_probability,
            });
        }
        let sigmas = [
            ("init_velocity_sigma_m_s", self.init_velocity_sigma_m_s),
            ("init_rate_sigma_rad_s", self.init_rate_sigma_rad_s),
        ];
        if let Some((field, value)) = first_failing(&sigmas, positive_finite) {
            return Err(ConfigError::InitialSigma { field, value });
        }
        if self.max_fix_age_us == 0 {
            return Err(ConfigError::FixAge);
        }
        if !(1..=MAX_INIT_WINDOW_FIXES).contains(&self.init_window_fixes) {
            return Err(ConfigError::InitWindow {
                fixes: self.init_window_fixes,
            });
        }
        if !positive_finite(self.max_gyro_rate_rad_s) {
            return Err(ConfigError::GyroLimit {
                value: self.max_gyro_rate_rad_s,
            });
        }
        if self.coast_after_us == 0 {
            return Err(ConfigError::Quality {
                field: "coast_after_us",
                value: 0.0,
            });
        }
        let quality = [
            ("good_position_sigma_m", self.good_position_sigma_m),
            ("good_velocity_sigma_m_s", self.good_velocity_sigma_m_s),
            ("good_attitude_sigma_rad", self.good_attitude_sigma_rad),
        ];
        if let Some((field, value)) = first_failing(&quality, positive_finite) {
            return Err(ConfigError::Quality { field, value });
        }
        if let Some((axis, &value)) = self
            .fix_origin_m
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(ConfigError::FixOrigin { axis, value });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::ToString;

    #[test]
    fn default_is_valid() {
        assert_eq!(FilterConfig::default().validate(), Ok(()));
    }

    #[test]
    fn each_bad_field_is_refused() {
        let good = FilterConfig::default();
        let cases: [(FilterConfig, ConfigError); 12] = [
            (
                FilterConfig {
                    init_window_fixes: 0,
                    ..good
                },
                ConfigError::InitWindow { fixes: 0 },
            ),
            (
                FilterConfig {
                    init_window_fixes: MAX_INIT_WINDOW_FIXES + 1,
                    ..good
                },
                ConfigError::InitWindow { fixes: 17 },
            ),
            (
                FilterConfig {
                    fix_origin_m: [0.0, f64::INFINITY, 0.0],
                    ..good
                },
                ConfigError::FixOrigin {
                    axis: 1,
                    value: f64::INFINITY,
                },
            ),
            (
                FilterConfig { step_us: 0, ..good },
                ConfigError::Step { step_us: 0 },
            ),
            (
                FilterConfig {
                    mean_motion_rad_s: -1e-3,
                    ..good
                },
                ConfigError::MeanMotion { rad_s: -1e-3 },
            ),
            (
                FilterConfig {
                    lvlh_axes: LvlhAxes {
                        radial: SignedAxis::PlusX,
                        along_track: SignedAxis::MinusX,
                    },
                    ..good
                },
                ConfigError::LvlhAxes {
                    radial: SignedAxis::PlusX,
                    along_track: SignedAxis::MinusX,
                },
            ),
            (
                FilterConfig {
                    angular_accel_psd_rad2_s3: f64::INFINITY,
                    ..good
                },
                ConfigError::ProcessNoise {
                    field: "angular_accel_psd_rad2_s3",
                    value: f64::INFINITY,
                },
            ),
            (
                FilterConfig {
                    gate_probability: 1.0,
                    ..good
                },
                ConfigError::GateProbability { value: 1.0 },
            ),
            (
                FilterConfig {
                    init_rate_sigma_rad_s: 0.0,
                    ..good
                },
                ConfigError::InitialSigma {
                    field: "init_rate_sigma_rad_s",
                    value: 0.0,
                },
            ),
            (
                FilterConfig {
                    max_fix_age_us: 0,
                    ..good
                },
                ConfigError::FixAge,
            ),
            (
                FilterConfig {
                    coast_after_us: 0,
                    ..good
                },
                ConfigError::Quality {
                    field: "coast_after_us",
                    value: 0.0,
                },
            ),
            (
                FilterConfig {
                    good_position_sigma_m: -1.0,
                    ..good
                },
                ConfigError::Quality {
                    field: "good_position_sigma_m",
                    value: -1.0,
                },
            ),
        ];
        for (cfg, err) in cases {
            assert_eq!(cfg.validate(), Err(err));
        }
    }

    #[test]
    fn nan_fields_are_refused_and_messages_state_the_range() {
        let good = FilterConfig::default();
        // Compared by kind: NaN is not equal to itself.
        let nan_motion = FilterConfig {
            mean_motion_rad_s: f64::NAN,
            ..good
        };
        assert!(matches!(
            nan_motion.validate(),
            Err(ConfigError::MeanMotion { rad_s }) if rad_s.is_nan()
        ));
        let nan_gyro = FilterConfig {
            max_gyro_rate_rad_s: f64::NAN,
            ..good
        };
        assert!(matches!(
            nan_gyro.validate(),
            Err(ConfigError::GyroLimit { value }) if value.is_nan()
        ));
        assert_eq!(
            ConfigError::Step { step_us: 0 }.to_string(),
            "filter step_us is 0 us, outside 1 to 1000000 us"
        );
    }

    #[test]
    fn lvlh_axes_build_a_rotation() {
        let axes = LvlhAxes {
            radial: SignedAxis::MinusZ,
            along_track: SignedAxis::PlusX,
        };
        let c = axes.chaser_to_lvlh().unwrap();
        assert!((c * c.transpose() - Matrix3::identity()).norm() < 1e-15);
        assert!((c.determinant() - 1.0).abs() < 1e-15);
        // The chaser -Z axis is the radial (LVLH x) direction.
        assert!((c * -Vector3::z() - Vector3::x()).norm() < 1e-15);
    }
}

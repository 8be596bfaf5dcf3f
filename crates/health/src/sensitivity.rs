//! Saturation detection, automatic sensitivity-level selection and the beacon-power
//! request (section V.A.3, Table XV).
//!
//! Intensities of different levels are compared on the level-1 scale of Fig 47:
//! `I_ref = I_raw * NS_sf(level)` (Table XV; the I_scale ratios of eq B.4 agree). A level is
//! saturated when a beacon reaches `saturation_intensity_raw(level)`.
//!
//! Auto mode: the most sensitive level is the least noisy (Tables XIII-XIV), so the manager
//! goes one level less sensitive when the brightest beacon reaches `high_fraction` of the
//! level's saturation for `dwell_up_cycles` reports, and one level more sensitive only when
//! the brightest beacon, predicted at the more sensitive level, stays below `low_fraction`
//! of that level's saturation for `dwell_down_cycles` reports. Because both tests act on
//! the same level-1-scale intensity and `low_fraction < high_fraction`, a switch can never
//! immediately undo itself; `min_switch_interval_s` bounds the command rate on top.
//!
//! The beacon-power loop (the dissertation's proposed future work) asks the target to scale
//! its LED power so the brightest beacon sits at `setpoint_raw` (5000, section VI.B) on the
//! level-1 scale: intensity is proportional to LED power (eq 5.1), so the ideal ratio is
//! `setpoint / I_ref`; it is applied with a log-domain gain, a deadband and a per-request
//! ratio limit, at most once per `min_interval_s`.

use crate::config::{check_at_least, check_below, check_positive, check_range, ConfigError};
use crate::model_link::{intensity_scale_factor, saturation_intensity_raw};
use nav_types::{BeaconMeasurement, SensitivityLevel};
use serde::{Deserialize, Serialize};

/// Who chooses the level: automatic (this manager, with hysteresis and dwell) or held at a
/// fixed level; the nav-types `Sensitivity` every crate shares.
pub use nav_types::Sensitivity as SensitivityMode;

/// Tuning of the sensitivity manager.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensitivityConfig {
    /// Initial mode. Default Auto.
    pub mode: SensitivityMode,
    /// Go less sensitive at this fraction of the saturation intensity. Default 0.9.
    pub high_fraction: f64,
    /// Go more sensitive below this fraction (predicted at that level). Default 0.6.
    pub low_fraction: f64,
    /// Consecutive reports over `high_fraction` before switching. Default 2.
    pub dwell_up_cycles: u8,
    /// Consecutive reports under `low_fraction` before switching. Default 10.
    pub dwell_down_cycles: u8,
    /// Minimum time between two commands. Default 1 s.
    pub min_switch_interval_s: f64,
    /// Re-issue a command not confirmed by the reports after this long. Default 2 s.
    pub command_timeout_s: f64,
}

impl Default for SensitivityConfig {
    fn default() -> Self {
        Self {
            mode: SensitivityMode::Auto,
            high_fraction: 0.9,
            low_fraction: 0.6,
            dwell_up_cycles: 2,
            dwell_down_cycles: 10,
            min_switch_interval_s: 1.0,
            command_timeout_s: 2.0,
        }
    }
}

impl SensitivityConfig {
    /// Checks ranges, and that the hysteresis band is not empty.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive(self.high_fraction, 1.0, "sensitivity.high_fraction")?;
        check_positive(self.low_fraction, 1.0, "sensitivity.low_fraction")?;
        check_below(
            self.low_fraction,
            self.high_fraction,
            "sensitivity.low_fraction",
        )?;
        check_at_least(
            self.dwell_up_cycles.into(),
            1,
            "sensitivity.dwell_up_cycles",
        )?;
        check_at_least(
            self.dwell_down_cycles.into(),
            1,
            "sensitivity.dwell_down_cycles",
        )?;
        check_range(
            self.min_switch_interval_s,
            0.0,
            3600.0,
            "sensitivity.min_switch_interval_s",
        )?;
        check_positive(
            self.command_timeout_s,
            3600.0,
            "sensitivity.command_timeout_s",
        )?;
        Ok(())
    }
}

/// Saturation intensity of a level (section V.A.3, from the model), clamped to the u16
/// range the sensor reports.
pub fn saturation_limit_raw(level: SensitivityLevel) -> f64 {
    let s = saturation_intensity_raw(level);
    if s.is_finite() && s > 0.0 {
        libm::fmin(s, f64::from(u16::MAX))
    } else {
        f64::from(u16::MAX)
    }
}

/// Raw intensity at level `to` of a beacon read as `i_raw` at level `from` (Table XV). Pure.
pub fn rescale_intensity(i_raw: f64, from: SensitivityLevel, to: SensitivityLevel) -> f64 {
    i_raw * intensity_scale_factor(from) / intensity_scale_factor(to)
}

/// A level change for the app to send through the driver (and to switch the matching
/// calibration table once the reports carry the new level).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensitivityCommand {
    /// The level to set.
    pub level: SensitivityLevel,
}

/// Result of one sensitivity step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensitivityStep {
    /// Level in force per the latest report (None before any report).
    pub level: Option<SensitivityLevel>,
    /// The brightest beacon reached saturation this cycle.
    pub saturated: bool,
    /// Saturation started this cycle (edge for the event).
    pub saturation_onset: bool,
    /// A command to send, if any.
    pub command: Option<SensitivityCommand>,
    /// A command is outstanding.
    pub pending: bool,
    /// Brightest beacon on the level-1 scale, if any beacon was measured.
    pub brightest_ref_raw: Option<f64>,
}

/// Per-sensor sensitivity manager.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensitivityManager {
    cfg: SensitivityConfig,
    mode: SensitivityMode,
    level: Option<SensitivityLevel>,
    over_count: u8,
    under_count: u8,
    saturated: bool,
    pending: Option<(SensitivityLevel, f64)>,
    last_command_s: Option<f64>,
}

impl SensitivityManager {
    /// A manager in the configured mode.
    pub fn new(cfg: SensitivityConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            mode: cfg.mode,
            level: None,
            over_count: 0,
            under_count: 0,
            saturated: false,
            pending: None,
            last_command_s: None,
        })
    }

    /// Changes the mode (telecommand).
    pub fn set_mode(&mut self, mode: SensitivityMode) {
        self.mode = mode;
        self.over_count = 0;
        self.under_count = 0;
    }

    /// Current mode.
    pub fn mode(&self) -> SensitivityMode {
        self.mode
    }

    /// A restart loses the sensor's configuration: forget the outstanding command.
    pub fn on_restart(&mut self) {
        self.pending = None;
        self.over_count = 0;
        self.under_count = 0;
    }

    fn may_command(&self, now_s: f64) -> bool {
        let spaced = self
            .last_command_s
            .is_none_or(|t| now_s - t >= self.cfg.min_switch_interval_s || now_s < t);
        let free = self
            .pending
            .is_none_or(|(_, t)| now_s - t >= self.cfg.command_timeout_s || now_s < t);
        spaced && free
    }

    /// One report's worth of measurements (empty when no report arrived).
    pub fn step(&mut self, now_s: f64, measurements: &[BeaconMeasurement]) -> SensitivityStep {
        let mut brightest: Option<(u16, SensitivityLevel)> = None;
        for m in measurements {
            if brightest.is_none_or(|(i, _)| m.intensity_raw > i) {
                brightest = Some((m.intensity_raw, m.sensitivity));
            }
        }
        let mut command = None;
        let was_saturated = self.saturated;
        let mut brightest_ref_raw = None;

        if let Some((i_raw, level)) = brightest {
            self.level = Some(level);
            if self.pending.is_some_and(|(l, _)| l == level) {
                self.pending = None;
            }
            let i = f64::from(i_raw);
            brightest_ref_raw = Some(i * intensity_scale_factor(level));
            self.saturated = i >= saturation_limit_raw(level);

            let wanted = match self.mode {
                SensitivityMode::Fixed(target) => (target != level).then_some(target),
                SensitivityMode::Auto => self.auto_choice(i, level),
            };
            if let Some(target) = wanted {
                if self.may_command(now_s) {
                    command = Some(SensitivityCommand { level: target });
                    self.pending = Some((target, now_s));
                    self.last_command_s = Some(now_s);
                    self.over_count = 0;
                    self.under_count = 0;
                }
            }
        }

        SensitivityStep {
            level: self.level,
            saturated: self.saturated,
            saturation_onset: self.saturated && !was_saturated,
            command,
            pending: self.pending.is_some(),
            brightest_ref_raw,
        }
    }

    /// Auto-mode decision with dwell counting; Some(level) once the dwell is met.
    fn auto_choice(&mut self, i_raw: f64, level: SensitivityLevel) -> Option<SensitivityLevel> {
        if self.pending.is_some() {
            return None;
        }
        let over = i_raw >= self.cfg.high_fraction * saturation_limit_raw(level);
        let under = level.more_sensitive().filter(|more| {
            rescale_intensity(i_raw, level, *more)
                < self.cfg.low_fraction * saturation_limit_raw(*more)
        });
        if over && level.less_sensitive().is_some() {
            self.under_count = 0;
            self.over_count = self.over_count.saturating_add(1);
            if self.over_count >= self.cfg.dwell_up_cycles {
                return level.less_sensitive();
            }
        } else if let Some(more) = under {
            self.over_count = 0;
            self.under_count = self.under_count.saturating_add(1);
            if self.under_count >= self.cfg.dwell_down_cycles {
                return Some(more);
            }
        } else {
            self.over_count = 0;
            self.under_count = 0;
        }
        None
    }
}

/// Tuning of the beacon-power request loop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeaconPowerConfig {
    /// Request power changes at all. Default true.
    pub enabled: bool,
    /// Intensity to hold the brightest beacon at, level-1 scale. Default 5000 (section VI.B).
    pub setpoint_raw: f64,
    /// No request while |I/setpoint - 1| is within this. Default 0.15.
    pub deadband_fraction: f64,
    /// Largest ratio (and smallest 1/ratio) one request may ask for. Default 1.5.
    pub max_ratio_per_request: f64,
    /// Log-domain proportional gain in (0, 1]. Default 0.8.
    pub gain: f64,
    /// Minimum time between requests (lets the crosslink and the LEDs act). Default 1 s.
    pub min_interval_s: f64,
}

impl Default for BeaconPowerConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            setpoint_raw: 5000.0,
            deadband_fraction: 0.15,
            max_ratio_per_request: 1.5,
            gain: 0.8,
            min_interval_s: 1.0,
        }
    }
}

impl BeaconPowerConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive(self.setpoint_raw, f64::from(u16::MAX), "power.setpoint_raw")?;
        check_range(self.deadband_fraction, 0.0, 0.9, "power.deadband_fraction")?;
        check_range(
            self.max_ratio_per_request,
            1.0 + 1e-6,
            100.0,
            "power.max_ratio_per_request",
        )?;
        check_positive(self.gain, 1.0, "power.gain")?;
        check_range(self.min_interval_s, 0.0, 3600.0, "power.min_interval_s")?;
        Ok(())
    }
}

/// Why the beacon power is to change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PowerReason {
    /// A beacon is saturated this cycle (it reached its level's saturation intensity):
    /// dimmer.
    Saturation,
    /// The brightest beacon is fainter than the setpoint band: brighter.
    TooFaint,
    /// The brightest beacon is brighter than the setpoint band but none is saturated:
    /// dimming toward the setpoint.
    AboveSetpoint,
}

impl PowerReason {
    /// The reason of a request for `power_ratio` when `saturated` says whether a beacon is
    /// saturated this cycle.
    pub fn of(power_ratio: f64, saturated: bool) -> Self {
        if power_ratio >= 1.0 {
            Self::TooFaint
        } else if saturated {
            Self::Saturation
        } else {
            Self::AboveSetpoint
        }
    }
}

/// A request to the target, relayed over the crosslink: multiply every beacon's LED power
/// by `power_ratio`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeaconPowerRequest {
    /// Increments with every request, so the target can drop duplicates.
    pub sequence: u16,
    /// Multiply the LED power by this.
    pub power_ratio: f32,
    /// The brightest beacon intensity that prompted it, level-1 scale.
    pub measured_ref_raw: f32,
    /// Why.
    pub reason: PowerReason,
}

/// The ratio to request for a measured intensity, or None inside the deadband. Pure.
pub fn power_ratio(cfg: &BeaconPowerConfig, measured_ref_raw: f64) -> Option<f64> {
    if !(measured_ref_raw.is_finite() && measured_ref_raw > 0.0) {
        return None;
    }
    let e = cfg.setpoint_raw / measured_ref_raw;
    if libm::fabs(e - 1.0) <= cfg.deadband_fraction
        && libm::fabs(1.0 / e - 1.0) <= cfg.deadband_fraction
    {
        return None;
    }
    let r = libm::exp(cfg.gain * libm::log(e));
    Some(r.clamp(1.0 / cfg.max_ratio_per_request, cfg.max_ratio_per_request))
}

/// The beacon-power loop (one for the target).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeaconPowerController {
    cfg: BeaconPowerConfig,
    sequence: u16,
    last_request_s: Option<f64>,
}

impl BeaconPowerController {
    /// A controller.
    pub fn new(cfg: BeaconPowerConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            sequence: 0,
            last_request_s: None,
        })
    }

    /// One cycle with the brightest beacon over all sensors (level-1 scale), if any, and
    /// whether any sensor saw a beacon saturated this cycle.
    pub fn step(
        &mut self,
        now_s: f64,
        brightest_ref_raw: Option<f64>,
        saturated: bool,
    ) -> Option<BeaconPowerRequest> {
        if !self.cfg.enabled {
            return None;
        }
        let measured = brightest_ref_raw?;
        let ready = self
            .last_request_s
            .is_none_or(|t| now_s - t >= self.cfg.min_interval_s || now_s < t);
        if !ready {
            return None;
        }
        let ratio = power_ratio(&self.cfg, measured)?;
        self.sequence = self.sequence.wrapping_add(1);
        self.last_request_s = Some(now_s);
        Some(BeaconPowerRequest {
            sequence: self.sequence,
            power_ratio: interface::wire::to_f32(ratio),
            measured_ref_raw: interface::wire::to_f32(measured),
            reason: PowerReason::of(ratio, saturated),
        })
    }
}

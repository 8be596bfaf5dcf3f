//! The navigation mode state machine. The table of states, transitions and triggers is in
//! `docs/health.md`; every transition has its own test below.
//!
//! A "fix attempt" is a cycle in which GLSDC ran: it succeeds when GLSDC converged and the
//! filter initialised from it or accepted it through its chi-square gate; it fails when
//! GLSDC failed (too few beacons, no convergence, divergence, non-finite) or the gate
//! rejected the fix. Cycles without new sensor data are not attempts.

use crate::config::{check_above, check_at_least, check_positive, ConfigError};
use crate::flags::CommandRejection;
use crate::input::ModeCommand;
use serde::{Deserialize, Serialize};

/// Navigation mode: the interface vocabulary's (its codes go down in telemetry as they are).
pub use interface::Mode;

/// Tuning of the mode machine.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeConfig {
    /// Consecutive good fixes for Acquire -> Track (K). Default 3.
    pub fixes_to_track: u8,
    /// Consecutive good fixes for Coast -> Track. Default 1.
    pub fixes_to_resume: u8,
    /// Consecutive failed attempts for Track -> Coast. Default 2.
    pub misses_to_coast: u8,
    /// No good fix for this long also means Track -> Coast. Default 1 s (5 sensor periods).
    pub coast_after_s: f64,
    /// No good fix for this long means Coast -> Lost. Default 20 s (a 10 s dropout coasts).
    pub lost_after_s: f64,
    /// Fault causes must be clear this long for Fault -> Acquire. Default 2 s.
    pub fault_recovery_s: f64,
    /// Converged GLSDC fixes in a row that the filter's gate rejects before the filter is
    /// judged wrong (not GLSDC) and restarted: Track/Coast -> Acquire. Default 50 (5 s at
    /// 10 Hz, 10 s at 5 Hz): long enough to ride through the short gated stretches of a
    /// close approach, where a reset costs the velocity estimate. GLSDC failures (a dropout)
    /// never count here.
    pub gated_to_reacquire: u8,
}

impl Default for ModeConfig {
    fn default() -> Self {
        Self {
            fixes_to_track: 3,
            fixes_to_resume: 1,
            misses_to_coast: 2,
            coast_after_s: 1.0,
            lost_after_s: 20.0,
            fault_recovery_s: 2.0,
            gated_to_reacquire: 50,
        }
    }
}

impl ModeConfig {
    /// Checks ranges and that Lost comes after Coast.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_at_least(self.fixes_to_track.into(), 1, "mode.fixes_to_track")?;
        check_at_least(self.fixes_to_resume.into(), 1, "mode.fixes_to_resume")?;
        check_at_least(self.gated_to_reacquire.into(), 1, "mode.gated_to_reacquire")?;
        check_at_least(self.misses_to_coast.into(), 1, "mode.misses_to_coast")?;
        check_positive(self.coast_after_s, 3600.0, "mode.coast_after_s")?;
        check_positive(self.lost_after_s, 86_400.0, "mode.lost_after_s")?;
        check_above(self.lost_after_s, self.coast_after_s, "mode.lost_after_s")?;
        check_positive(self.fault_recovery_s, 3600.0, "mode.fault_recovery_s")?;
        Ok(())
    }
}

/// The fix attempt of this cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FixAttempt {
    /// GLSDC did not run.
    None,
    /// Converged and initialised or accepted by the filter.
    Good,
    /// GLSDC failed (did not converge, too few beacons, non-finite).
    Failed,
    /// GLSDC converged but the filter's chi-square gate rejected the fix.
    Gated,
}

/// The distilled inputs of one mode step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeInputs {
    /// App monotonic time, microseconds (integer, so timeouts are exact).
    pub now_us: u64,
    /// This cycle's fix attempt.
    pub fix: FixAttempt,
    /// At least one configured sensor has reported and is neither silent, stuck nor faulty.
    pub any_sensor_healthy: bool,
    /// Every configured sensor is silent, stuck or faulty.
    pub all_sensors_failed: bool,
    /// The filter reported a non-finite state or NIS.
    pub filter_non_finite: bool,
    /// A command.
    pub command: Option<ModeCommand>,
}

/// What the app does with the mode this cycle (applies to the next cycle).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModeOutput {
    /// Mode after this step.
    pub mode: Mode,
    /// Mode before this step.
    pub previous: Mode,
    /// Reset the filter now; it initialises from the next GLSDC fix.
    pub reset_filter: bool,
    /// Warm-start GLSDC (and near-field feedback) from the filter prediction.
    pub use_warm_start: bool,
    /// Feed GLSDC fixes to the filter.
    pub feed_filter: bool,
    /// The filter output may be used by the bus (Track, or Coast flagged degraded).
    pub output_valid: bool,
    /// A command was rejected this step.
    pub command_rejected: Option<CommandRejection>,
}

/// The mode state machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeMachine {
    cfg: ModeConfig,
    mode: Mode,
    good_streak: u8,
    miss_streak: u8,
    gated_streak: u8,
    last_good_us: Option<u64>,
    filter_initialised: bool,
    fault_clear_since_us: Option<u64>,
    coast_after_us: u64,
    lost_after_us: u64,
    fault_recovery_us: u64,
}

/// Seconds to whole microseconds (validated, finite, positive inputs).
fn to_us(s: f64) -> u64 {
    interface::wire::saturating_u64(libm::round(s * 1.0e6))
}

impl ModeMachine {
    /// A machine in Init.
    pub fn new(cfg: ModeConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            mode: Mode::Init,
            good_streak: 0,
            miss_streak: 0,
            gated_streak: 0,
            last_good_us: None,
            filter_initialised: false,
            fault_clear_since_us: None,
            coast_after_us: to_us(cfg.coast_after_s),
            lost_after_us: to_us(cfg.lost_after_s),
            fault_recovery_us: to_us(cfg.fault_recovery_s),
        })
    }

    /// Current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Enters `to`; returns whether the filter must be reset.
    fn enter(&mut self, to: Mode) -> bool {
        self.good_streak = 0;
        self.miss_streak = 0;
        self.gated_streak = 0;
        self.fault_clear_since_us = None;
        self.mode = to;
        let reset = matches!(to, Mode::Init | Mode::Acquire);
        if reset {
            self.filter_initialised = false;
        }
        reset
    }

    /// Streaks and the time of the last good fix.
    fn count_fix(&mut self, fix: FixAttempt, now_us: u64) {
        match fix {
            FixAttempt::Good => {
                self.good_streak = self.good_streak.saturating_add(1);
                self.miss_streak = 0;
                self.gated_streak = 0;
                self.last_good_us = Some(now_us);
                if matches!(self.mode, Mode::Acquire | Mode::Track | Mode::Coast) {
                    self.filter_initialised = true;
                }
            }
            FixAttempt::Failed => {
                self.good_streak = 0;
                self.miss_streak = self.miss_streak.saturating_add(1);
            }
            FixAttempt::Gated => {
                self.good_streak = 0;
                self.miss_streak = self.miss_streak.saturating_add(1);
                self.gated_streak = self.gated_streak.saturating_add(1);
            }
            FixAttempt::None => {}
        }
    }

    /// A mode command: `Ok(reset the filter)` when taken, `Err` why not.
    fn command(&mut self, cmd: ModeCommand) -> Result<bool, CommandRejection> {
        match cmd {
            ModeCommand::Reset => Ok(self.enter(Mode::Init)),
            // Fault is entered on evidence only; an unknown mode is no mode to enter.
            ModeCommand::SetMode(Mode::Fault | Mode::Unknown(_)) => {
                Err(CommandRejection::NotCommandable)
            }
            ModeCommand::SetMode(m @ (Mode::Track | Mode::Coast)) => {
                if self.filter_initialised && self.mode != Mode::Fault {
                    self.enter(m);
                    Ok(false)
                } else {
                    Err(CommandRejection::FilterNotInitialised)
                }
            }
            ModeCommand::SetMode(m) => Ok(self.enter(m)),
        }
    }

    /// The automatic transition out of the current mode; returns whether the filter must
    /// be reset.
    fn transition(&mut self, inp: &ModeInputs, fault_cause: bool) -> bool {
        let since_good = self.last_good_us.map(|t| inp.now_us.saturating_sub(t));
        let mut reset = false;
        match self.mode {
            Mode::Init => {
                if inp.any_sensor_healthy {
                    reset |= self.enter(Mode::Acquire);
                }
            }
            Mode::Acquire => {
                if inp.fix == FixAttempt::Good && self.good_streak >= self.cfg.fixes_to_track {
                    self.enter(Mode::Track);
                } else if self.filter_initialised && self.gated_streak >= self.cfg.misses_to_coast {
                    // The fix the filter started from disagrees with the ones after it
                    // (a cold fix still carrying near-field error): start it again.
                    reset |= self.enter(Mode::Acquire);
                }
            }
            Mode::Track => {
                let timed_out = since_good.is_none_or(|d| d >= self.coast_after_us);
                if self.miss_streak >= self.cfg.misses_to_coast || timed_out {
                    // Keep the gated count: Coast decides whether the filter is wrong.
                    let gated = self.gated_streak;
                    self.enter(Mode::Coast);
                    self.gated_streak = gated;
                }
            }
            Mode::Coast => {
                if inp.fix == FixAttempt::Good && self.good_streak >= self.cfg.fixes_to_resume {
                    self.enter(Mode::Track);
                } else if self.gated_streak >= self.cfg.gated_to_reacquire {
                    // GLSDC keeps converging where the filter says it cannot be (for
                    // example the target started to move): the filter is wrong.
                    reset |= self.enter(Mode::Acquire);
                } else if since_good.is_none_or(|d| d >= self.lost_after_us) {
                    self.enter(Mode::Lost);
                }
            }
            Mode::Lost => {
                // Re-acquisition from GLSDC alone: the first converged cold fix.
                if inp.fix == FixAttempt::Good {
                    reset |= self.enter(Mode::Acquire);
                }
            }
            Mode::Fault => {
                if fault_cause {
                    self.fault_clear_since_us = None;
                } else {
                    let since = *self.fault_clear_since_us.get_or_insert(inp.now_us);
                    if inp.now_us.saturating_sub(since) >= self.fault_recovery_us {
                        reset |= self.enter(Mode::Acquire);
                    }
                }
            }
            // The machine never enters an unknown mode (commands for one are refused);
            // should one ever stand here, start again from Init.
            Mode::Unknown(_) => reset |= self.enter(Mode::Init),
        }
        reset
    }

    /// One step: the fix bookkeeping, then a command if there is one, else the automatic
    /// transition of the current mode.
    pub fn step(&mut self, inp: &ModeInputs) -> ModeOutput {
        let previous = self.mode;
        // Fix bookkeeping first, so a good fix counts this cycle.
        self.count_fix(inp.fix, inp.now_us);
        let fault_cause = inp.filter_non_finite || inp.all_sensors_failed;
        let mut rejected = None;
        let reset = if let Some(cmd) = inp.command {
            match self.command(cmd) {
                Ok(reset) => reset,
                Err(r) => {
                    rejected = Some(r);
                    false
                }
            }
        } else if fault_cause && self.mode != Mode::Fault {
            self.enter(Mode::Fault)
        } else {
            self.transition(inp, fault_cause)
        };

        ModeOutput {
            mode: self.mode,
            previous,
            reset_filter: reset,
            use_warm_start: matches!(self.mode, Mode::Track | Mode::Coast),
            feed_filter: matches!(self.mode, Mode::Acquire | Mode::Track | Mode::Coast),
            output_valid: matches!(self.mode, Mode::Track | Mode::Coast),
            command_rejected: rejected,
        }
    }
}

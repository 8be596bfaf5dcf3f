//! The cyclic executive: a base tick driving rate groups, and the cycle budget monitor.
//!
//! In the manner of F Prime's rate groups: the host calls the app once per base tick
//! (for example 50 Hz); every `divisor`-th tick a group is due (navigation, for example
//! every 5th tick = 10 Hz; housekeeping every 50th = 1 Hz). The order of work inside a
//! tick is fixed by the app, so a run is a pure function of its inputs and its clock.
//!
//! The budget monitor measures each cycle's execution time on the clock the app is
//! handed, keeps the maximum, and counts two kinds of slip: a cycle that ran longer than
//! the base period (overrun), and a tick that started more than one period late (the
//! scheduler skipped ticks).

use serde::{Deserialize, Serialize};

/// Rate group configuration, plain data; validate with [`RateGroupConfig::validate`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RateGroupConfig {
    /// Base tick rate, Hz (1-1000).
    pub base_rate_hz: u16,
    /// Navigation group runs every `nav_divisor` ticks.
    pub nav_divisor: u16,
    /// Housekeeping group runs every `housekeeping_divisor` ticks.
    pub housekeeping_divisor: u16,
}

impl Default for RateGroupConfig {
    /// 50 Hz base, 10 Hz navigation, 1 Hz housekeeping.
    fn default() -> Self {
        Self {
            base_rate_hz: 50,
            nav_divisor: 5,
            housekeeping_divisor: 50,
        }
    }
}

/// Why a rate configuration was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RateConfigError {
    /// Base rate outside 1-1000 Hz.
    #[error("rates.base_rate_hz is {found} Hz, allowed 1 to 1000 Hz")]
    BaseRateOutOfRange {
        /// The rate configured.
        found: u16,
    },
    /// A divisor of zero.
    #[error("rates.{field} is 0, allowed at least 1")]
    ZeroDivisor {
        /// `nav_divisor` or `housekeeping_divisor`.
        field: &'static str,
    },
    /// Housekeeping must not run faster than navigation.
    #[error(
        "rates.housekeeping_divisor is {housekeeping}, allowed at least rates.nav_divisor ({navigation}): housekeeping must not run faster than navigation"
    )]
    HousekeepingFasterThanNavigation {
        /// The housekeeping divisor.
        housekeeping: u16,
        /// The navigation divisor.
        navigation: u16,
    },
    /// The base period is not a whole number of microseconds.
    #[error(
        "rates.base_rate_hz is {base_rate_hz} Hz, whose period is not a whole number of microseconds (allowed: a divisor of 1000000)"
    )]
    PeriodNotWholeMicroseconds {
        /// The rate configured.
        base_rate_hz: u16,
    },
}

impl RateGroupConfig {
    /// Checks the configuration.
    pub fn validate(&self) -> Result<(), RateConfigError> {
        if !(1..=1000).contains(&self.base_rate_hz) {
            return Err(RateConfigError::BaseRateOutOfRange {
                found: self.base_rate_hz,
            });
        }
        for (field, divisor) in [
            ("nav_divisor", self.nav_divisor),
            ("housekeeping_divisor", self.housekeeping_divisor),
        ] {
            if divisor == 0 {
                return Err(RateConfigError::ZeroDivisor { field });
            }
        }
        if self.housekeeping_divisor < self.nav_divisor {
            return Err(RateConfigError::HousekeepingFasterThanNavigation {
                housekeeping: self.housekeeping_divisor,
                navigation: self.nav_divisor,
            });
        }
        if 1_000_000 % u32::from(self.base_rate_hz) != 0 {
            return Err(RateConfigError::PeriodNotWholeMicroseconds {
                base_rate_hz: self.base_rate_hz,
            });
        }
        Ok(())
    }

    /// Base period in microseconds.
    pub fn base_period_us(&self) -> u64 {
        1_000_000 / u64::from(self.base_rate_hz.max(1))
    }

    /// Navigation period in microseconds.
    pub fn nav_period_us(&self) -> u64 {
        self.base_period_us() * u64::from(self.nav_divisor)
    }
}

/// Which groups are due on this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct GroupsDue {
    /// The navigation group.
    pub navigation: bool,
    /// The housekeeping group.
    pub housekeeping: bool,
}

/// Tick counter and group scheduling.
#[derive(Clone, Debug)]
pub struct RateGroups {
    config: RateGroupConfig,
    tick: u64,
}

impl RateGroups {
    /// A scheduler for a validated configuration.
    pub fn new(config: RateGroupConfig) -> Result<Self, RateConfigError> {
        config.validate()?;
        Ok(Self { config, tick: 0 })
    }

    /// The configuration in force.
    pub fn config(&self) -> &RateGroupConfig {
        &self.config
    }

    /// Ticks so far.
    pub fn tick_count(&self) -> u64 {
        self.tick
    }

    /// Advances one base tick and says which groups run. Tick 0 runs every group, so the
    /// first navigation and housekeeping cycles happen at start-up.
    pub fn advance(&mut self) -> GroupsDue {
        let t = self.tick;
        self.tick = self.tick.wrapping_add(1);
        GroupsDue {
            navigation: t.is_multiple_of(u64::from(self.config.nav_divisor)),
            housekeeping: t.is_multiple_of(u64::from(self.config.housekeeping_divisor)),
        }
    }
}

/// Execution-time statistics of the base cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CycleStats {
    /// Cycles measured.
    pub cycles: u64,
    /// Execution time of the last cycle, microseconds.
    pub last_us: u32,
    /// Largest execution time seen, microseconds.
    pub max_us: u32,
    /// Cycles that ran longer than the base period.
    pub overruns: u32,
    /// Ticks that started more than one base period late (skipped ticks).
    pub slips: u32,
    busy_us_window: u64,
    window_start_us: u64,
    /// CPU load over the last completed housekeeping window, per mille.
    pub load_permille: u16,
    last_start_us: Option<u64>,
}

/// What the budget monitor concluded about one cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct CycleVerdict {
    /// The cycle ran longer than the base period.
    pub overrun: bool,
    /// The cycle started more than one base period after the previous one.
    pub slipped: bool,
}

impl CycleStats {
    /// Records one cycle that started at `start_us` and ended at `end_us`.
    pub fn record(&mut self, start_us: u64, end_us: u64, period_us: u64) -> CycleVerdict {
        let exec = end_us.saturating_sub(start_us);
        let exec32 = u32::try_from(exec).unwrap_or(u32::MAX);
        self.cycles = self.cycles.wrapping_add(1);
        self.last_us = exec32;
        self.max_us = self.max_us.max(exec32);
        self.busy_us_window = self.busy_us_window.saturating_add(exec);
        let mut verdict = CycleVerdict::default();
        if exec > period_us {
            self.overruns = self.overruns.saturating_add(1);
            verdict.overrun = true;
        }
        if let Some(prev) = self.last_start_us {
            if start_us.saturating_sub(prev) > 2 * period_us {
                self.slips = self.slips.saturating_add(1);
                verdict.slipped = true;
            }
        } else {
            self.window_start_us = start_us;
        }
        self.last_start_us = Some(start_us);
        verdict
    }

    /// Closes a load-measurement window at `now_us` (called by housekeeping).
    pub fn close_window(&mut self, now_us: u64) {
        let span = now_us.saturating_sub(self.window_start_us);
        if let Some(permille) = self.busy_us_window.saturating_mul(1000).checked_div(span) {
            self.load_permille = u16::try_from(permille.min(1000)).unwrap_or(1000);
        }
        self.busy_us_window = 0;
        self.window_start_us = now_us;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_rates_are_50_10_1_hz() {
        let mut g = RateGroups::new(RateGroupConfig::default()).unwrap();
        let (mut nav, mut hk) = (0, 0);
        for _ in 0..500 {
            let due = g.advance();
            nav += due.navigation as u32;
            hk += due.housekeeping as u32;
        }
        // 500 ticks at 50 Hz = 10 s: 100 navigation cycles, 10 housekeeping cycles.
        assert_eq!((nav, hk), (100, 10));
        assert_eq!(g.config().nav_period_us(), 100_000);
    }

    #[test]
    fn invalid_rates_are_refused() {
        let base = RateGroupConfig::default();
        let bad = [
            (
                RateGroupConfig {
                    base_rate_hz: 0,
                    ..base
                },
                RateConfigError::BaseRateOutOfRange { found: 0 },
            ),
            (
                RateGroupConfig {
                    base_rate_hz: 1001,
                    ..base
                },
                RateConfigError::BaseRateOutOfRange { found: 1001 },
            ),
            (
                RateGroupConfig {
                    nav_divisor: 0,
                    ..base
                },
                RateConfigError::ZeroDivisor {
                    field: "nav_divisor",
                },
            ),
            (
                RateGroupConfig {
                    housekeeping_divisor: 2,
                    ..base
                },
                RateConfigError::HousekeepingFasterThanNavigation {
                    housekeeping: 2,
                    navigation: 5,
                },
            ),
            (
                RateGroupConfig {
                    base_rate_hz: 3,
                    ..base
                },
                RateConfigError::PeriodNotWholeMicroseconds { base_rate_hz: 3 },
            ),
        ];
        for (cfg, err) in bad {
            assert_eq!(RateGroups::new(cfg).err(), Some(err), "{cfg:?}");
        }
        extern crate std;
        use std::string::ToString;
        let words = RateConfigError::HousekeepingFasterThanNavigation {
            housekeeping: 2,
            navigation: 5,
        };
        assert!(words.to_string().starts_with(
            "rates.housekeeping_divisor is 2, allowed at least rates.nav_divisor (5)"
        ));
    }

    #[test]
    fn budget_monitor_counts_overruns_and_slips() {
        let mut s = CycleStats::default();
        let p = 20_000;
        assert_eq!(s.record(0, 5_000, p), CycleVerdict::default());
        assert_eq!(
            s.record(20_000, 45_000, p),
            CycleVerdict {
                overrun: true,
                slipped: false
            }
        );
        // Next start 100 ms later: four ticks skipped.
        assert_eq!(
            s.record(120_000, 121_000, p),
            CycleVerdict {
                overrun: false,
                slipped: true
            }
        );
        assert_eq!(
            (s.overruns, s.slips, s.max_us, s.last_us),
            (1, 1, 25_000, 1_000)
        );
        s.close_window(200_000);
        // 31 ms busy over 200 ms.
        assert_eq!(s.load_permille, 155);
    }
}

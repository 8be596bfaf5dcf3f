//! Per-sensor liveness and sanity: silent, stuck, driver fault counters.
//!
//! - Silent: the driver says so, or no report for `silent_timeout_s` (the sensor reports
//!   at about 5-6 Hz, section IV.C). Cleared by the next report or a driver "recovered".
//!   A sensor that never reported is starting, not silent: its driver probes the bauds and
//!   configures it first, so the first report is only awaited `boot_allowance_s` after the
//!   monitor's first cycle (docs/health.md).
//! - Stuck: `stuck_repeats` consecutive reports identical in every beacon's frequency, X, Y
//!   and I. Real reports carry several raw units of noise (eq 5.8, Table XIV), so exact
//!   repeats of a whole report do not happen by chance.
//! - Fault counters: the growth of the driver's fault totals since the start of the current
//!   `fault_window_s` window exceeds `fault_threshold`. The flag holds until a window ends
//!   under threshold. A decrease of the totals (driver reset) re-bases the window.
//!
//! Non-finite values are checked where floats enter (residuals, filter status); the raw
//! measurements are integers.

use crate::config::{check_at_least, check_positive, ConfigError};
use crate::input::SensorCycle;
use crate::MAX_BEACONS;
use nav_types::BeaconMeasurement;
use serde::{Deserialize, Serialize};

/// Tuning of the sensor monitor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MonitorConfig {
    /// No report for this long means silent. Default 1 s.
    pub silent_timeout_s: f64,
    /// This many identical consecutive reports mean stuck. Default 5.
    pub stuck_repeats: u8,
    /// Length of the fault-counter window. Default 10 s.
    pub fault_window_s: f64,
    /// Faults allowed within one window. Default 20.
    pub fault_threshold: u32,
    /// A sensor that never reported is silent only after this long from the monitor's
    /// first cycle. Default 15 s: the driver's worst case to a first report with every
    /// retry spent, a firmware query at each of the 8 bauds (2.4 s) and 9 settings of
    /// 4 tries (10.8 s) at the 0.3 s ack timeout (`northstar_driver::LinkTiming`).
    #[serde(default = "default_boot_allowance_s")]
    pub boot_allowance_s: f64,
}

fn default_boot_allowance_s() -> f64 {
    15.0
}

impl Default for MonitorConfig {
    fn default() -> Self {
        Self {
            silent_timeout_s: 1.0,
            stuck_repeats: 5,
            fault_window_s: 10.0,
            fault_threshold: 20,
            boot_allowance_s: default_boot_allowance_s(),
        }
    }
}

impl MonitorConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive(self.silent_timeout_s, 3600.0, "monitor.silent_timeout_s")?;
        check_positive(self.fault_window_s, 86_400.0, "monitor.fault_window_s")?;
        check_positive(self.boot_allowance_s, 3600.0, "monitor.boot_allowance_s")?;
        check_at_least(self.stuck_repeats.into(), 2, "monitor.stuck_repeats")
    }
}

/// Compact copy of one report for the stuck test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct ReportKey {
    len: u8,
    beacons: [(u8, i16, i16, u16); MAX_BEACONS],
}

impl ReportKey {
    fn of(measurements: &[BeaconMeasurement]) -> Self {
        let mut k = Self {
            len: 0,
            beacons: [(0, 0, 0, 0); MAX_BEACONS],
        };
        for (slot, m) in k.beacons.iter_mut().zip(measurements) {
            *slot = (m.frequency.index(), m.x_raw, m.y_raw, m.intensity_raw);
            k.len += 1;
        }
        // More beacons than fit: fold the count in so longer reports still compare.
        if measurements.len() > MAX_BEACONS {
            k.len = u8::MAX;
        }
        k
    }
}

/// Edges and levels of one monitor step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MonitorStep {
    /// Silent now.
    pub silent: bool,
    /// Became silent this cycle.
    pub silent_onset: bool,
    /// Recovered from silence this cycle.
    pub recovered: bool,
    /// Stuck now.
    pub stuck: bool,
    /// Became stuck this cycle.
    pub stuck_onset: bool,
    /// Fault counters over threshold now.
    pub faults_high: bool,
    /// Went over threshold this cycle.
    pub faults_onset: bool,
}

/// Per-sensor liveness monitor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorMonitor {
    cfg: MonitorConfig,
    last_report_s: Option<f64>,
    start_s: Option<f64>,
    silent: bool,
    last_key: Option<ReportKey>,
    repeats: u8,
    stuck: bool,
    window_start_s: Option<f64>,
    window_base: u32,
    faults_high: bool,
    ever_reported: bool,
}

impl SensorMonitor {
    /// A monitor.
    pub fn new(cfg: MonitorConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            last_report_s: None,
            start_s: None,
            silent: false,
            last_key: None,
            repeats: 0,
            stuck: false,
            window_start_s: None,
            window_base: 0,
            faults_high: false,
            ever_reported: false,
        })
    }

    /// True once any report arrived.
    pub fn ever_reported(&self) -> bool {
        self.ever_reported
    }

    /// Silent, stuck or faulty.
    pub fn failed(&self) -> bool {
        self.silent || self.stuck || self.faults_high
    }

    /// One cycle. `cycle` is None when the input had nothing for this sensor.
    pub fn step(&mut self, now_s: f64, cycle: Option<&SensorCycle<'_>>) -> MonitorStep {
        let mut out = MonitorStep::default();
        let start = *self.start_s.get_or_insert(now_s);
        let was_silent = self.silent;
        let was_stuck = self.stuck;
        let was_high = self.faults_high;

        let reported = cycle.is_some_and(|c| c.report_received);
        if reported {
            self.last_report_s = Some(now_s);
            self.ever_reported = true;
        }
        // Before a first report the sensor is starting: the allowance covers its boot.
        let (since, limit) = match self.last_report_s {
            Some(t) => (now_s - t, self.cfg.silent_timeout_s),
            None => (now_s - start, self.cfg.boot_allowance_s),
        };
        let driver_silent = cycle.is_some_and(|c| c.events.silent);
        let driver_recovered = cycle.is_some_and(|c| c.events.recovered);
        if driver_silent || since > limit {
            self.silent = true;
        }
        if reported || driver_recovered {
            // A report this cycle outranks a stale silence; a driver "silent" in the same
            // cycle as a report keeps the flag.
            self.silent = driver_silent && !reported;
        }

        if let Some(c) = cycle {
            if c.events.restart_detected {
                self.last_key = None;
                self.repeats = 0;
                self.stuck = false;
            }
            if c.report_received && !c.measurements.is_empty() {
                let key = ReportKey::of(c.measurements);
                if self.last_key == Some(key) {
                    self.repeats = self.repeats.saturating_add(1);
                } else {
                    self.repeats = 1;
                    self.last_key = Some(key);
                }
                self.stuck = self.repeats >= self.cfg.stuck_repeats;
            }

            let total = c.events.faults.total();
            match self.window_start_s {
                None => {
                    self.window_start_s = Some(now_s);
                    self.window_base = total;
                }
                Some(ws) => {
                    if total < self.window_base {
                        self.window_base = total;
                    }
                    let grown = total - self.window_base;
                    if grown > self.cfg.fault_threshold {
                        self.faults_high = true;
                    }
                    if now_s - ws >= self.cfg.fault_window_s || now_s < ws {
                        self.faults_high = grown > self.cfg.fault_threshold;
                        self.window_start_s = Some(now_s);
                        self.window_base = total;
                    }
                }
            }
        }

        out.silent = self.silent;
        out.silent_onset = self.silent && !was_silent;
        out.recovered = was_silent && !self.silent;
        out.stuck = self.stuck;
        out.stuck_onset = self.stuck && !was_stuck;
        out.faults_high = self.faults_high;
        out.faults_onset = self.faults_high && !was_high;
        out
    }
}

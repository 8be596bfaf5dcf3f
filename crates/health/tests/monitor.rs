//! Silent, stuck and fault-counter detection.

// Tests and benches may index, unwrap and panic: a failed assertion is how they report.
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

mod common;

use common::{measurements, Normal};
use health::{DriverEvents, FaultCounters, MonitorConfig, SensorCycle, SensorMonitor};
use nav_types::{BeaconMeasurement, SensitivityLevel, SensorId};

const DT_S: f64 = 0.2;

fn cycle<'a>(report: bool, m: &'a [BeaconMeasurement], events: DriverEvents) -> SensorCycle<'a> {
    SensorCycle {
        sensor: SensorId(0),
        events,
        report_received: report,
        measurements: m,
        bias: None,
    }
}

#[test]
fn silent_after_the_timeout_and_recovered_on_the_next_report() {
    let cfg = MonitorConfig::default();
    let mut mon = SensorMonitor::new(cfg).unwrap();
    let mut rng = Normal::new(1);
    let m = measurements(&mut rng, 0, 5000.0, SensitivityLevel::L1);
    let s = mon.step(0.0, Some(&cycle(true, &m, DriverEvents::default())));
    assert!(!s.silent);
    // Reports stop: silent once more than silent_timeout_s = 1 s passed.
    let mut onset = None;
    for k in 1..20 {
        let s = mon.step(k as f64 * DT_S, None);
        if s.silent_onset {
            onset = Some(k);
        }
        assert_eq!(s.silent, k as f64 * DT_S > cfg.silent_timeout_s);
    }
    assert_eq!(onset, Some(6));
    assert!(mon.failed());
    let s = mon.step(4.0, Some(&cycle(true, &m, DriverEvents::default())));
    assert!(s.recovered && !s.silent);
}

#[test]
fn silent_from_the_driver_event_immediately() {
    let mut mon = SensorMonitor::new(MonitorConfig::default()).unwrap();
    let ev = DriverEvents {
        silent: true,
        ..DriverEvents::default()
    };
    let s = mon.step(0.0, Some(&cycle(false, &[], ev)));
    assert!(s.silent && s.silent_onset);
    let ev = DriverEvents {
        recovered: true,
        ..DriverEvents::default()
    };
    let s = mon.step(0.2, Some(&cycle(false, &[], ev)));
    assert!(!s.silent && s.recovered);
}

#[test]
fn stuck_after_n_identical_reports_only() {
    let cfg = MonitorConfig::default();
    let mut mon = SensorMonitor::new(cfg).unwrap();
    let mut rng = Normal::new(2);
    // Live, noisy reports: never stuck over 500 reports.
    for k in 0..500 {
        let m = measurements(&mut rng, 0, 5000.0, SensitivityLevel::L1);
        let s = mon.step(
            k as f64 * DT_S,
            Some(&cycle(true, &m, DriverEvents::default())),
        );
        assert!(!s.stuck);
    }
    // The same report over and over: stuck on the stuck_repeats-th.
    let m = measurements(&mut rng, 0, 5000.0, SensitivityLevel::L1);
    for n in 1..=10u8 {
        let s = mon.step(
            100.0 + f64::from(n) * DT_S,
            Some(&cycle(true, &m, DriverEvents::default())),
        );
        assert_eq!(s.stuck, n >= cfg.stuck_repeats, "repeat {n}");
        assert_eq!(s.stuck_onset, n == cfg.stuck_repeats);
    }
    // Cycles without a report do not count as repeats, and a new report clears it.
    let m2 = measurements(&mut rng, 0, 5000.0, SensitivityLevel::L1);
    let s = mon.step(103.0, Some(&cycle(true, &m2, DriverEvents::default())));
    assert!(!s.stuck);
}

#[test]
fn fault_counters_over_threshold_within_a_window() {
    let cfg = MonitorConfig::default(); // 20 per 10 s
    let mut mon = SensorMonitor::new(cfg).unwrap();
    let mut total = 0u32;
    let mut flagged_at = None;
    let mut step = |t: f64, total: u32| {
        let ev = DriverEvents {
            faults: FaultCounters {
                checksum_errors: total,
                ..FaultCounters::default()
            },
            ..DriverEvents::default()
        };
        mon.step(t, Some(&cycle(false, &[], ev)))
    };
    // 1 fault per second: 10 per window, never flagged.
    for k in 0..100 {
        if k % 5 == 0 {
            total += 1;
        }
        assert!(!step(k as f64 * DT_S, total).faults_high);
    }
    // A burst: 3 per cycle, flagged once the window's growth passes 20.
    for k in 100..150 {
        total += 3;
        let s = step(k as f64 * DT_S, total);
        if s.faults_onset {
            flagged_at.get_or_insert(k);
        }
    }
    let at = flagged_at.expect("not flagged");
    assert!(at <= 108, "{at}");
    // Quiet again: cleared after a full window under threshold.
    let mut cleared = false;
    for k in 150..300 {
        cleared |= !step(k as f64 * DT_S, total).faults_high;
    }
    assert!(cleared);
    // A counter reset (decrease) is re-based, not a flood.
    assert!(!step(300.0, 0).faults_high);
    assert!(!step(300.2, 2).faults_high);
}

/// A sensor that has not yet reported is starting: no silence before the boot allowance,
/// silence once it has passed; after a first report the ordinary timeout applies again.
#[test]
fn never_reported_is_starting_until_the_boot_allowance() {
    let cfg = MonitorConfig::default();
    let mut mon = SensorMonitor::new(cfg).unwrap();
    let mut onset_s = None;
    for k in 0..100 {
        let t = k as f64 * DT_S;
        let s = mon.step(t, None);
        assert_eq!(s.silent, t > cfg.boot_allowance_s, "t = {t}");
        if s.silent_onset {
            onset_s = Some(t);
        }
    }
    // The first cycle past the allowance, to the step.
    let onset_s = onset_s.unwrap();
    assert!(
        onset_s > cfg.boot_allowance_s && onset_s <= cfg.boot_allowance_s + DT_S + 1e-9,
        "onset at {onset_s} s"
    );

    // A sensor whose first report comes inside the allowance, then stops: silent after
    // silent_timeout_s, not after the allowance.
    let mut mon = SensorMonitor::new(cfg).unwrap();
    let mut rng = Normal::new(2);
    let m = measurements(&mut rng, 0, 5000.0, SensitivityLevel::L1);
    assert!(!mon.step(0.0, None).silent);
    assert!(!mon.step(3.0, None).silent);
    assert!(
        !mon.step(3.2, Some(&cycle(true, &m, DriverEvents::default())))
            .silent
    );
    assert!(!mon.step(4.2, None).silent);
    assert!(mon.step(4.4, None).silent_onset);
}

#[test]
fn config_validation() {
    let bad = MonitorConfig {
        boot_allowance_s: 0.0,
        ..MonitorConfig::default()
    };
    assert!(SensorMonitor::new(bad).is_err());
    let bad = MonitorConfig {
        silent_timeout_s: 0.0,
        ..MonitorConfig::default()
    };
    assert!(SensorMonitor::new(bad).is_err());
    let bad = MonitorConfig {
        stuck_repeats: 1,
        ..MonitorConfig::default()
    };
    assert!(SensorMonitor::new(bad).is_err());
}

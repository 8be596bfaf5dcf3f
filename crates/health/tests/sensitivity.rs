//! Saturation, sensitivity level switching with hysteresis, beacon-power loop (section
//! V.A.3, Table XV).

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
use health::sensitivity::{power_ratio, rescale_intensity, saturation_limit_raw};
use health::{
    BeaconPowerConfig, BeaconPowerController, PowerReason, SensitivityConfig, SensitivityManager,
    SensitivityMode,
};
use nav_types::SensitivityLevel::{self, L1, L2, L3, L4};

const DT_S: f64 = 0.2;

/// A sensor seeing a light of `ref_intensity` on the level-1 scale reports
/// `ref / NS_sf(level)` (Table XV), clipped at the saturation of its level.
fn reported(ref_intensity: f64, level: SensitivityLevel) -> f64 {
    rescale_intensity(ref_intensity, L1, level)
}

#[test]
fn table_xv_rescaling_round_trips() {
    for from in SensitivityLevel::ALL {
        for to in SensitivityLevel::ALL {
            let i = 4321.0;
            let back = rescale_intensity(rescale_intensity(i, from, to), to, from);
            assert!((back - i).abs() < 1e-9);
        }
    }
    assert!((rescale_intensity(1735.0, L4, L1) - 1735.0 * 1.735).abs() < 1e-9);
}

/// Switch directions: +1 toward less sensitive, -1 toward more sensitive.
fn direction(from: SensitivityLevel, to: SensitivityLevel) -> i32 {
    i32::from(to.number()) - i32::from(from.number())
}

#[test]
fn saturation_triggers_a_switch_and_hysteresis_prevents_chatter() {
    let mut rng = Normal::new(1);
    let cfg = SensitivityConfig::default();
    let mut mgr = SensitivityManager::new(cfg).unwrap();
    let mut level = L1;
    let mut switches = Vec::new();
    let l1_switch_light = cfg.high_fraction * saturation_limit_raw(L1);
    let mut first_over = None;
    // Light ramps from 5000 to 9800 (level-1 scale), wobbles +-800 around 9000 for 400
    // reports, then falls to 3000.
    for k in 0..700 {
        let light = if k < 100 {
            5000.0 + 48.0 * k as f64
        } else if k < 500 {
            9000.0 + 800.0 * ((k as f64) * 0.37).sin()
        } else {
            3000.0
        };
        if light >= l1_switch_light && first_over.is_none() {
            first_over = Some(k);
        }
        let read = reported(light, level).min(saturation_limit_raw(level));
        let m = measurements(&mut rng, 0, read, level);
        let step = mgr.step(k as f64 * DT_S, &m);
        if let Some(cmd) = step.command {
            // One level at a time.
            assert_eq!(direction(level, cmd.level).abs(), 1);
            switches.push((k, level, cmd.level));
            level = cmd.level; // the driver applies it before the next report
        }
    }
    // The first switch is to level 2, dwell_up_cycles reports after the light first
    // reached 0.9 x saturation.
    let first_over = first_over.unwrap();
    assert_eq!(switches[0].2, L2);
    assert_eq!(
        switches[0].0,
        first_over + usize::from(cfg.dwell_up_cycles) - 1
    );
    // No chatter: while the light wobbles across the switch point the level only ever moves
    // toward less sensitive (no reversal), so at most three switches before the drop.
    let before_drop: Vec<_> = switches.iter().filter(|s| s.0 < 500).collect();
    assert!(before_drop.len() <= 3, "{switches:?}");
    assert!(
        before_drop.iter().all(|s| direction(s.1, s.2) == 1),
        "{switches:?}"
    );
    // After the drop to 3000 it walks back to level 1, each step after the 10-report dwell
    // (and the 1 s minimum spacing).
    let after: Vec<_> = switches.iter().filter(|s| s.0 >= 500).collect();
    assert!(
        after.iter().all(|s| direction(s.1, s.2) == -1),
        "{switches:?}"
    );
    assert_eq!(
        after.first().unwrap().0,
        500 + usize::from(cfg.dwell_down_cycles) - 1
    );
    assert_eq!(level, L1);
}

#[test]
fn saturated_flag_at_the_level_saturation_intensity() {
    let mut rng = Normal::new(2);
    let cfg = SensitivityConfig {
        mode: SensitivityMode::Fixed(L1),
        ..SensitivityConfig::default()
    };
    let mut mgr = SensitivityManager::new(cfg).unwrap();
    // Section V.A.3: levels 1-2 saturate before 10,000 (level-1 scale).
    let sat = saturation_limit_raw(L1);
    assert!(sat <= 10_000.0);
    let s = mgr.step(0.0, &measurements(&mut rng, 0, sat - 1.0, L1));
    assert!(!s.saturated);
    let s = mgr.step(0.2, &measurements(&mut rng, 0, sat, L1));
    assert!(s.saturated && s.saturation_onset);
    // Fixed mode never switches on its own.
    assert_eq!(s.command, None);
    let s = mgr.step(0.4, &measurements(&mut rng, 0, sat + 2000.0, L1));
    assert!(s.saturated && !s.saturation_onset);
}

#[test]
fn climbs_several_levels_under_very_bright_light() {
    let mut rng = Normal::new(3);
    let mut mgr = SensitivityManager::new(SensitivityConfig::default()).unwrap();
    let mut level = L1;
    let cfg = SensitivityConfig::default();
    let light = 30_000.0; // level-1 scale: far beyond the 10,000 of levels 1-2 (Fig 47)
                          // The most sensitive level whose reading stays under the switch threshold.
    let expected = SensitivityLevel::ALL
        .into_iter()
        .find(|l| reported(light, *l) < cfg.high_fraction * saturation_limit_raw(*l))
        .unwrap_or(L4);
    assert!(expected >= L3);
    for k in 0..100 {
        let read = reported(light, level).min(saturation_limit_raw(level));
        let m = measurements(&mut rng, 0, read, level);
        if let Some(cmd) = mgr.step(k as f64 * DT_S, &m).command {
            level = cmd.level;
        }
    }
    assert_eq!(level, expected);
}

#[test]
fn unconfirmed_command_is_reissued_after_the_timeout_only() {
    let mut rng = Normal::new(4);
    let cfg = SensitivityConfig {
        mode: SensitivityMode::Fixed(L4),
        ..SensitivityConfig::default()
    };
    let mut mgr = SensitivityManager::new(cfg).unwrap();
    let mut commands = Vec::new();
    // The sensor ignores the command and keeps reporting level 1, for 5 s.
    for k in 0..25 {
        let t = k as f64 * DT_S;
        if mgr
            .step(t, &measurements(&mut rng, 0, 5000.0, L1))
            .command
            .is_some()
        {
            commands.push(k);
        }
    }
    // Issued at 0, re-issued every command_timeout_s = 2 s (10 reports).
    assert_eq!(commands, vec![0, 10, 20]);
    // Once the level is in force, nothing more.
    let s = mgr.step(5.2, &measurements(&mut rng, 0, 2000.0, L4));
    assert_eq!(s.command, None);
    assert!(!s.pending);
}

#[test]
fn beacon_power_loop_converges_to_the_setpoint_rate_limited() {
    let cfg = BeaconPowerConfig::default();
    let mut ctl = BeaconPowerController::new(cfg).unwrap();
    // Plant: intensity proportional to LED power (eq 5.1); starts at 4x the setpoint.
    let plant_gain = 20_000.0;
    let mut power = 1.0;
    let mut requests = 0;
    let mut last_request_t = f64::NEG_INFINITY;
    for k in 0..200 {
        let t = k as f64 * DT_S;
        let measured = plant_gain * power;
        if let Some(req) = ctl.step(t, Some(measured), false) {
            let r = f64::from(req.power_ratio);
            // Brighter than the setpoint, nothing saturated: dimming, not saturation.
            assert_eq!(req.reason, PowerReason::AboveSetpoint);
            assert!(
                r <= cfg.max_ratio_per_request + 1e-6
                    && r >= 1.0 / cfg.max_ratio_per_request - 1e-6
            );
            assert!(t - last_request_t >= cfg.min_interval_s - 1e-9);
            assert_eq!(req.sequence, requests + 1);
            last_request_t = t;
            requests += 1;
            power *= r;
        }
    }
    let final_i = plant_gain * power;
    assert!(
        (final_i / cfg.setpoint_raw - 1.0).abs() <= cfg.deadband_fraction,
        "ended at {final_i}"
    );
    // ln 4 / ln 1.5 = 3.4 rate-limited requests, then the proportional tail.
    assert!((4..=8).contains(&requests), "{requests} requests");
    // Inside the deadband: silence.
    assert_eq!(power_ratio(&cfg, cfg.setpoint_raw * 1.1), None);
    assert_eq!(ctl.step(100.0, None, false), None);
}

#[test]
fn beacon_power_loop_raises_a_dim_target() {
    let cfg = BeaconPowerConfig::default();
    let mut ctl = BeaconPowerController::new(cfg).unwrap();
    let mut power = 0.1;
    for k in 0..200 {
        let measured = 5000.0 * power;
        if let Some(req) = ctl.step(k as f64 * DT_S, Some(measured), false) {
            assert_eq!(req.reason, PowerReason::TooFaint);
            power *= f64::from(req.power_ratio);
        }
    }
    assert!((power - 1.0).abs() <= cfg.deadband_fraction);
}

/// The reason a request gives: saturation only when a beacon is saturated that cycle.
#[test]
fn beacon_power_reason_says_saturation_only_when_saturated() {
    let cfg = BeaconPowerConfig::default();
    let bright = Some(3.0 * cfg.setpoint_raw);
    let mut ctl = BeaconPowerController::new(cfg).unwrap();
    let req = ctl.step(0.0, bright, true).unwrap();
    assert_eq!(req.reason, PowerReason::Saturation);
    let req = ctl.step(10.0, bright, false).unwrap();
    assert_eq!(req.reason, PowerReason::AboveSetpoint);
    // A saturated beacon elsewhere while the brightest reference is too faint cannot ask
    // for less light: the request is for more, and says so.
    let req = ctl.step(20.0, Some(0.2 * cfg.setpoint_raw), true).unwrap();
    assert!(req.power_ratio > 1.0);
    assert_eq!(req.reason, PowerReason::TooFaint);
}

#[test]
fn config_validation() {
    let bad = SensitivityConfig {
        low_fraction: 0.95,
        ..SensitivityConfig::default()
    };
    assert!(SensitivityManager::new(bad).is_err());
    let bad = BeaconPowerConfig {
        setpoint_raw: f64::NAN,
        ..BeaconPowerConfig::default()
    };
    assert!(BeaconPowerController::new(bad).is_err());
    let bad = BeaconPowerConfig {
        max_ratio_per_request: 1.0,
        ..BeaconPowerConfig::default()
    };
    assert!(BeaconPowerController::new(bad).is_err());
    let _ = L2;
}

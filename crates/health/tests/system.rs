//! The whole health step with two sensors x five beacons, as fsw-core drives it: the
//! power-cycle bias estimator (crate `power-cycle`) on the residuals, then the health step.

// Tests and benches may index, unwrap and panic: a failed assertion is how they report.
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]
#![allow(clippy::needless_range_loop)] // per-axis loops index several arrays in parallel

mod common;

use common::{measurements, residuals, Normal};
use health::{
    CycleInput, DriverEvents, FilterStatus, FixOutcome, GlsdcStatus, HealthConfig, HealthEvent,
    HealthFlags, HealthMonitor, HealthOutput, Mode, ModeCommand, SensorCycle, SensorFlags,
};
use interface::MAX_SENSORS;
use nav_types::{BeaconMeasurement, FrequencyId, SensitivityLevel, SensorId};
use power_cycle::{BiasBank, BiasConfig, BiasReport, BiasState, BiasStep, Residual};

/// One sensor's share of a cycle, as the app hands it to the estimator and to health.
struct Share<'a> {
    id: u8,
    events: DriverEvents,
    report_received: bool,
    measurements: &'a [BeaconMeasurement],
    residuals: &'a [Residual],
    applied: [f64; 2],
}

/// The app's order: the bias estimator on the residuals (sensors in slot order; a slot with
/// no share gets none), then the health step with each share's estimator outcome.
struct Rig {
    monitor: HealthMonitor,
    bank: BiasBank,
}

impl Rig {
    fn new() -> Self {
        Self::with(armed_at_boot())
    }

    fn with(bias: BiasConfig) -> Self {
        Self {
            monitor: HealthMonitor::new(HealthConfig::default()).unwrap(),
            bank: BiasBank::new(bias).unwrap(),
        }
    }

    fn step(
        &mut self,
        now_us: u64,
        shares: &[Share<'_>],
        glsdc: GlsdcStatus,
        filter: FilterStatus,
        command: Option<ModeCommand>,
    ) -> (HealthOutput, [Option<BiasStep>; MAX_SENSORS]) {
        let n = usize::from(self.monitor.config().sensor_count);
        let inputs: Vec<power_cycle::SensorBiasInput<'_>> = (0..n)
            .map(|i| match shares.iter().find(|s| usize::from(s.id) == i) {
                Some(s) => power_cycle::SensorBiasInput {
                    restart: s.events.restart_detected,
                    level: s.measurements.first().map(|m| m.sensitivity),
                    residuals: s.residuals,
                    applied_correction_raw: s.applied,
                },
                None => power_cycle::SensorBiasInput {
                    restart: false,
                    level: None,
                    residuals: &[],
                    applied_correction_raw: [0.0; 2],
                },
            })
            .collect();
        let steps = self
            .bank
            .step(now_us, &inputs, glsdc == GlsdcStatus::Converged);
        let cycles: Vec<SensorCycle<'_>> = shares
            .iter()
            .map(|s| SensorCycle {
                sensor: SensorId(s.id),
                events: s.events,
                report_received: s.report_received,
                measurements: s.measurements,
                bias: steps.get(usize::from(s.id)).copied().flatten(),
            })
            .collect();
        let out = self.monitor.step(&CycleInput {
            now_us,
            sensors: &cycles,
            glsdc,
            filter,
            command,
        });
        (out, steps)
    }
}

const DT_US: u64 = 200_000;

/// A scripted world: per-sensor true bias, light level, which sensors see the target,
/// restart events; the app applies the previous cycle's corrections.
struct World {
    rng: Normal,
    rig: Rig,
    /// The estimator's reports of the last step.
    reports: [BiasReport; 2],
    bias: [[f64; 2]; 2],
    applied: [[f64; 2]; 2],
    light: [f64; 2],
    level: [SensitivityLevel; 2],
    visible: [bool; 2],
    restart: [bool; 2],
    glsdc: GlsdcStatus,
    fix: FixOutcome,
    k: u64,
}

impl World {
    fn new(seed: u64) -> Self {
        Self::with(seed, armed_at_boot())
    }

    /// Sensors calibrated at boot (the default `arm_at_boot = false`).
    fn calibrated(seed: u64) -> Self {
        Self::with(seed, BiasConfig::default())
    }

    fn with(seed: u64, bias: BiasConfig) -> Self {
        Self {
            rng: Normal::new(seed),
            rig: Rig::with(bias),
            reports: [BiasBank::new(bias).unwrap().report(0).unwrap(); 2],
            bias: [[0.0; 2]; 2],
            applied: [[0.0; 2]; 2],
            light: [5000.0; 2],
            level: [SensitivityLevel::L1; 2],
            visible: [true; 2],
            restart: [false; 2],
            glsdc: GlsdcStatus::Converged,
            fix: FixOutcome::Accepted,
            k: 0,
        }
    }

    fn step(&mut self) -> HealthOutput {
        self.k += 1;
        let m = [
            measurements(&mut self.rng, 0, self.light[0], self.level[0]),
            measurements(&mut self.rng, 1, self.light[1], self.level[1]),
        ];
        let r = [
            residuals(&mut self.rng, self.bias[0], self.applied[0], 1.0),
            residuals(&mut self.rng, self.bias[1], self.applied[1], 1.0),
        ];
        let ok = self.glsdc == GlsdcStatus::Converged;
        let shares: Vec<Share<'_>> = (0..2)
            .filter(|&s| self.visible[s])
            .map(|s| Share {
                id: s as u8,
                events: DriverEvents {
                    restart_detected: self.restart[s],
                    ..DriverEvents::default()
                },
                report_received: true,
                measurements: &m[s],
                residuals: if ok { &r[s] } else { &[] },
                applied: self.applied[s],
            })
            .collect();
        let filter = FilterStatus {
            fix: if ok { self.fix } else { FixOutcome::NoFix },
            nis: 4.0,
            state_finite: true,
        };
        let (out, steps) = self
            .rig
            .step(self.k * DT_US, &shares, self.glsdc, filter, None);
        for s in 0..2 {
            let o = out.sensor(SensorId(s as u8)).unwrap();
            self.reports[s] = steps[s].unwrap().report;
            self.applied[s] = self.reports[s].correction_raw;
            if let Some(cmd) = o.sensitivity_command {
                self.level[s] = cmd.level;
            }
        }
        self.restart = [false; 2];
        out
    }
}

/// Armed at boot, every sensor's offset is unknown and none pins the pose for the others:
/// the common part of their offsets is a pose change (joint observability, docs/health.md),
/// so all stay Estimating at the eq 5.9 prior, flagged, while the mode reaches Track.
#[test]
fn boot_armed_reaches_track_with_every_offset_unknown() {
    let mut w = World::new(1);
    let mut last = w.step();
    assert_eq!(last.mode.mode, Mode::Acquire);
    assert!(last.mode.reset_filter);
    for _ in 0..20 {
        last = w.step();
    }
    assert_eq!(last.mode.mode, Mode::Track);
    for s in 0..2 {
        let o = last.sensor(SensorId(s)).unwrap();
        assert_eq!(w.reports[usize::from(s)].state, BiasState::Estimating);
        assert!(o.flags.contains(SensorFlags::BIAS_ESTIMATING));
        assert!(!o.flags.contains(SensorFlags::BIAS_CORRECTED));
    }
    assert!(last.flags.contains(HealthFlags::BIAS_UNKNOWN));
    assert!(!last.flags.contains(HealthFlags::SINGLE_SENSOR));
}

/// Calibrated at boot (the default), then one sensor restarts: the other pins the pose, the
/// restarted one converges and is corrected, and nothing is left unknown.
#[test]
fn a_restart_against_a_calibrated_sensor_converges_and_is_corrected() {
    let mut w = World::calibrated(1);
    for _ in 0..20 {
        w.step();
    }
    w.restart[0] = true;
    w.bias[0] = [40.0, -35.0];
    let mut last = w.step();
    for _ in 0..10 {
        last = w.step();
    }
    assert_eq!(last.mode.mode, Mode::Track);
    assert_eq!(w.reports[0].state, BiasState::Converged);
    assert!(last
        .sensor(SensorId(0))
        .unwrap()
        .flags
        .contains(SensorFlags::BIAS_CORRECTED));
    assert_eq!(w.reports[1].state, BiasState::Calibrated);
    assert!(!last
        .flags
        .intersects(HealthFlags::BIAS_UNKNOWN | HealthFlags::SINGLE_SENSOR));
}

#[test]
fn power_cycle_mid_track_is_detected_and_estimated() {
    let mut trials_outside = 0;
    for seed in 0..50 {
        let mut w = World::calibrated(100 + seed);
        for _ in 0..100 {
            w.step();
        }
        // Sensor 0 power-cycles without the driver noticing: a shift from eq 5.9.
        let shift = [46.5 * w.rng.sample(), 50.3 * w.rng.sample()];
        w.bias[0] = shift;
        let mut detected = None;
        for k in 0..50 {
            let out = w.step();
            let ev = HealthEvent::ShiftDetected {
                sensor: SensorId(0),
            };
            if out.events.contains(&ev) && detected.is_none() {
                detected = Some(k);
                assert!(out
                    .sensor(SensorId(0))
                    .unwrap()
                    .flags
                    .contains(SensorFlags::SHIFT_DETECTED));
            }
            assert!(!out.events.contains(&HealthEvent::ShiftDetected {
                sensor: SensorId(1)
            }));
            assert_eq!(out.mode.mode, Mode::Track);
        }
        // Shifts well under the per-cycle noise may pass unnoticed: only require detection
        // of those above 3 sigma of the 5-beacon mean (about 12.5 raw).
        let big = shift[0].abs().max(shift[1].abs()) > 12.5;
        if big {
            assert!(
                detected.unwrap() <= 5,
                "seed {seed}: {detected:?} for {shift:?}"
            );
        }
        w.step();
        let b = w.reports[0];
        if big {
            assert_eq!(b.state, BiasState::Converged);
        }
        for a in 0..2 {
            if (b.estimate_raw[a] - shift[a]).abs() > 3.0 * b.estimate_sigma_raw[a] {
                trials_outside += 1;
            }
        }
    }
    assert!(
        trials_outside <= 2,
        "{trials_outside} of 100 outside 3 sigma"
    );
}

#[test]
fn restart_event_arms_r_bias_for_that_sensor() {
    let mut w = World::calibrated(2);
    for _ in 0..30 {
        w.step();
    }
    w.restart[1] = true;
    w.bias[1] = [-70.0, 20.0];
    let out = w.step();
    assert!(out.events.contains(&HealthEvent::RestartArmed {
        sensor: SensorId(1)
    }));
    let s1 = out.sensor(SensorId(1)).unwrap();
    assert!(s1.flags.contains(SensorFlags::RESTARTED));
    // The residuals of the restart cycle already update the estimate, so the state may
    // still be Estimating with R_bias (eq 5.9) in force.
    assert_eq!(w.reports[1].state, BiasState::Estimating);
    assert_eq!(w.reports[1].inflation_raw2, [46.5 * 46.5, 50.3 * 50.3]);
    assert!(out.flags.contains(HealthFlags::BIAS_UNKNOWN));
    assert_eq!(w.reports[0].state, BiasState::Calibrated);
    let mut converged = false;
    for _ in 0..10 {
        converged |= w.step().events.contains(&HealthEvent::BiasConverged {
            sensor: SensorId(1),
        });
    }
    assert!(converged);
}

#[test]
fn single_sensor_in_view_flags_unobservable_bias() {
    let mut w = World::new(3);
    w.visible = [false, true];
    let mut out = w.step();
    for _ in 0..20 {
        out = w.step();
    }
    assert!(out.flags.contains(HealthFlags::SINGLE_SENSOR));
    let s1 = out.sensor(SensorId(1)).unwrap();
    assert!(s1.flags.contains(SensorFlags::BIAS_UNOBSERVABLE));
    assert_eq!(
        w.reports[1].observability,
        power_cycle::BiasObservability::Unobservable
    );
    // Armed at boot and never estimable alone: R_bias stays (eq 5.9).
    assert_eq!(w.reports[1].state, BiasState::Estimating);
    assert!(out.flags.contains(HealthFlags::BIAS_UNKNOWN));
}

#[test]
fn non_finite_residual_is_flagged_and_never_put_out() {
    let mut rig = Rig::new();
    let bad = [Residual {
        frequency: FrequencyId::new(0).unwrap(),
        dx_raw: f64::NAN,
        dy_raw: 1.0,
        sigma_x_raw: 9.0,
        sigma_y_raw: 9.0,
    }];
    let shares = [Share {
        id: 0,
        events: DriverEvents::default(),
        report_received: true,
        measurements: &[],
        residuals: &bad,
        applied: [f64::INFINITY, 0.0],
    }];
    let (out, steps) = rig.step(
        0,
        &shares,
        GlsdcStatus::Converged,
        FilterStatus::default(),
        None,
    );
    assert!(out.flags.contains(HealthFlags::NON_FINITE_INPUT));
    assert!(out
        .sensor(SensorId(0))
        .unwrap()
        .flags
        .contains(SensorFlags::NON_FINITE));
    assert!(out
        .events
        .iter()
        .any(|e| e.code() == interface::EventCode::NonFinite));
    for b in steps.iter().flatten().map(|s| &s.report) {
        for v in b
            .correction_raw
            .iter()
            .chain(&b.inflation_raw2)
            .chain(&b.estimate_raw)
        {
            assert!(v.is_finite());
        }
    }
    let mon = &mut rig.monitor;
    // A NaN NIS without a fix is ignored; with a fix it is a fault.
    let mut filter = FilterStatus {
        fix: FixOutcome::NoFix,
        nis: f64::NAN,
        state_finite: true,
    };
    let input = |now_us, filter| CycleInput {
        now_us,
        sensors: &[],
        glsdc: GlsdcStatus::NotRun,
        filter,
        command: None,
    };
    let out = mon.step(&input(200_000, filter));
    assert_ne!(out.mode.mode, Mode::Fault);
    filter.fix = FixOutcome::Accepted;
    let out = mon.step(&input(400_000, filter));
    assert_eq!(out.mode.mode, Mode::Fault);
}

#[test]
fn unknown_and_duplicate_sensor_ids_are_rejected() {
    let mut mon = HealthMonitor::new(HealthConfig::default()).unwrap();
    let c = |id| SensorCycle {
        sensor: SensorId(id),
        events: DriverEvents::default(),
        report_received: true,
        measurements: &[],
        bias: None,
    };
    for cycles in [vec![c(7)], vec![c(0), c(0)]] {
        let out = mon.step(&CycleInput {
            now_us: 0,
            sensors: &cycles,
            glsdc: GlsdcStatus::NotRun,
            filter: FilterStatus::default(),
            command: None,
        });
        assert!(out.flags.contains(HealthFlags::INPUT_REJECTED));
        assert!(out.events.contains(&HealthEvent::InputRejected));
        assert!(out.sensor(SensorId(7)).is_none());
    }
}

#[test]
fn glsdc_failures_coast_and_flag() {
    let mut w = World::new(4);
    for _ in 0..10 {
        w.step();
    }
    w.glsdc = GlsdcStatus::TooFewBeacons;
    let out = w.step();
    assert!(out.flags.contains(HealthFlags::GLSDC_FAILED));
    assert!(out.events.contains(&HealthEvent::GlsdcFailed));
    let out = w.step();
    assert_eq!(out.mode.mode, Mode::Coast);
    assert!(out.flags.contains(HealthFlags::COASTING));
    w.glsdc = GlsdcStatus::Converged;
    w.fix = FixOutcome::Rejected;
    let out = w.step();
    assert!(out.flags.contains(HealthFlags::FIX_REJECTED));
    assert_eq!(out.mode.mode, Mode::Coast);
    w.fix = FixOutcome::Accepted;
    let out = w.step();
    assert_eq!(out.mode.mode, Mode::Track);
    assert!(!out.mode.reset_filter);
}

#[test]
fn saturation_is_flagged_commanded_and_power_reduced() {
    let mut w = World::new(5);
    w.light = [12_000.0, 5000.0];
    let mut saturated_event = false;
    let mut commanded = false;
    let mut power = false;
    for _ in 0..5 {
        let out = w.step();
        saturated_event |= out.events.contains(&HealthEvent::Saturated {
            sensor: SensorId(0),
            level: SensitivityLevel::L1,
        });
        commanded |= out
            .sensor(SensorId(0))
            .unwrap()
            .sensitivity_command
            .is_some();
        if let Some(req) = out.beacon_power {
            // The brightest beacon over both sensors is far above 5000 and saturated: reduce,
            // because of saturation.
            assert!(req.power_ratio < 1.0);
            assert_eq!(req.reason, health::PowerReason::Saturation);
            power = true;
        }
    }
    assert!(saturated_event && commanded && power);
    assert_eq!(w.level[0], SensitivityLevel::L2);
}

#[test]
fn all_sensors_silent_is_a_fault() {
    let mut w = World::new(6);
    for _ in 0..10 {
        w.step();
    }
    w.visible = [false, false];
    w.glsdc = GlsdcStatus::NotRun;
    let mut out = w.step();
    for _ in 0..10 {
        out = w.step();
    }
    assert!(out.flags.contains(HealthFlags::ALL_SENSORS_FAILED));
    assert_eq!(out.mode.mode, Mode::Fault);
}

#[test]
fn same_inputs_give_identical_outputs() {
    let mut a = World::new(9);
    let mut b = World::new(9);
    a.bias[0] = [30.0, -30.0];
    b.bias[0] = [30.0, -30.0];
    for _ in 0..200 {
        assert_eq!(a.step(), b.step());
    }
}

#[test]
fn config_validation() {
    let bad = HealthConfig {
        sensor_count: 0,
        ..HealthConfig::default()
    };
    assert!(HealthMonitor::new(bad).is_err());
    let bad = HealthConfig {
        sensor_count: 5,
        ..HealthConfig::default()
    };
    assert!(HealthMonitor::new(bad).is_err());
}

#[test]
fn garbage_input_never_panics_and_never_puts_out_non_finite() {
    let mut rng = Normal::new(77);
    let mut rig = Rig::new();
    let pick = |rng: &mut Normal| -> f64 {
        match (rng.uniform() * 8.0) as u32 {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => 1.0e300 * rng.sample(),
            4 => 0.0,
            5 => -1.0,
            _ => 100.0 * rng.sample(),
        }
    };
    let statuses = [
        GlsdcStatus::NotRun,
        GlsdcStatus::Converged,
        GlsdcStatus::TooFewBeacons,
        GlsdcStatus::NotConverged,
        GlsdcStatus::Diverged,
        GlsdcStatus::NonFinite,
    ];
    let fixes = [
        FixOutcome::NoFix,
        FixOutcome::Initialised,
        FixOutcome::Accepted,
        FixOutcome::Rejected,
    ];
    let modes = [
        Mode::Init,
        Mode::Acquire,
        Mode::Track,
        Mode::Coast,
        Mode::Lost,
        Mode::Fault,
    ];
    let mut now_us = 0u64;
    for _ in 0..5000 {
        // Time mostly forward, sometimes backward or jumping.
        now_us = match (rng.uniform() * 10.0) as u32 {
            0 => now_us.saturating_sub(1_000_000),
            1 => now_us.saturating_add(1 << 40),
            _ => now_us + 200_000,
        };
        let level = SensitivityLevel::ALL[(rng.uniform() * 4.0) as usize % 4];
        let light = (rng.uniform() * 70_000.0).min(65_535.0);
        let m0 = measurements(&mut rng, 0, light, level);
        let res: Vec<Residual> = (0..(rng.uniform() * 7.0) as usize)
            .map(|j| Residual {
                frequency: FrequencyId::new(j as u8).unwrap(),
                dx_raw: pick(&mut rng),
                dy_raw: pick(&mut rng),
                sigma_x_raw: pick(&mut rng),
                sigma_y_raw: pick(&mut rng),
            })
            .collect();
        let n_meas = (rng.uniform() * 6.0) as usize;
        let shares: Vec<Share<'_>> = (0..(rng.uniform() * 4.0) as usize)
            .map(|_| Share {
                id: (rng.uniform() * 4.0) as u8,
                events: DriverEvents {
                    restart_detected: rng.uniform() < 0.05,
                    silent: rng.uniform() < 0.05,
                    recovered: rng.uniform() < 0.05,
                    faults: health::FaultCounters {
                        checksum_errors: (rng.uniform() * 4.0e9) as u32,
                        ..health::FaultCounters::default()
                    },
                },
                report_received: rng.uniform() < 0.8,
                measurements: &m0[..n_meas.min(5)],
                residuals: &res,
                applied: [pick(&mut rng), pick(&mut rng)],
            })
            .collect();
        let command = if rng.uniform() < 0.03 {
            Some(if rng.uniform() < 0.3 {
                health::ModeCommand::Reset
            } else {
                health::ModeCommand::SetMode(modes[(rng.uniform() * 6.0) as usize % 6])
            })
        } else {
            None
        };
        let glsdc = statuses[(rng.uniform() * 6.0) as usize % 6];
        let filter = FilterStatus {
            fix: fixes[(rng.uniform() * 4.0) as usize % 4],
            nis: pick(&mut rng),
            state_finite: rng.uniform() < 0.95,
        };
        let (out, steps) = rig.step(now_us, &shares, glsdc, filter, command);
        for b in steps.iter().flatten().map(|s| &s.report) {
            for v in b
                .correction_raw
                .iter()
                .chain(&b.inflation_raw2)
                .chain(&b.estimate_raw)
                .chain(&b.estimate_sigma_raw)
                .chain(core::iter::once(&b.cusum_max))
            {
                assert!(v.is_finite(), "{out:?}");
            }
        }
        if let Some(p) = out.beacon_power {
            assert!(p.power_ratio.is_finite() && p.power_ratio > 0.0);
            assert!(p.measured_ref_raw.is_finite());
        }
    }
}

/// The bias estimator armed at boot (the start-up shift unknown), which these
/// scripted-residual tests exercise.
fn armed_at_boot() -> BiasConfig {
    BiasConfig {
        arm_at_boot: true,
        ..BiasConfig::default()
    }
}

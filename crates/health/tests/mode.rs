//! Every transition of the mode machine, one by one (table in docs/health.md).

// Tests and benches may index, unwrap and panic: a failed assertion is how they report.
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

use health::flags::CommandRejection;
use health::{FixAttempt, Mode, ModeCommand, ModeConfig, ModeInputs, ModeMachine, ModeOutput};

const DT_US: u64 = 200_000;

struct Harness {
    m: ModeMachine,
    t: u64,
}

impl Harness {
    fn new() -> Self {
        Self {
            m: ModeMachine::new(ModeConfig::default()).unwrap(),
            t: 0,
        }
    }

    fn step_with(
        &mut self,
        fix: FixAttempt,
        healthy: bool,
        all_failed: bool,
        nonfinite: bool,
        command: Option<ModeCommand>,
    ) -> ModeOutput {
        self.t += DT_US;
        self.m.step(&ModeInputs {
            now_us: self.t,
            fix,
            any_sensor_healthy: healthy,
            all_sensors_failed: all_failed,
            filter_non_finite: nonfinite,
            command,
        })
    }

    fn step(&mut self, fix: FixAttempt) -> ModeOutput {
        self.step_with(fix, true, false, false, None)
    }

    fn command(&mut self, c: ModeCommand) -> ModeOutput {
        self.step_with(FixAttempt::None, true, false, false, Some(c))
    }

    /// Init -> Acquire -> Track with the default K = 3.
    fn to_track() -> Self {
        let mut h = Self::new();
        h.step(FixAttempt::None);
        for _ in 0..3 {
            h.step(FixAttempt::Good);
        }
        assert_eq!(h.m.mode(), Mode::Track);
        h
    }

    fn to_coast() -> Self {
        let mut h = Self::to_track();
        h.step(FixAttempt::Failed);
        h.step(FixAttempt::Failed);
        assert_eq!(h.m.mode(), Mode::Coast);
        h
    }

    fn to_lost() -> Self {
        let mut h = Self::to_coast();
        for _ in 0..200 {
            h.step(FixAttempt::None);
        }
        assert_eq!(h.m.mode(), Mode::Lost);
        h
    }
}

#[test]
fn init_stays_until_a_sensor_is_healthy() {
    let mut h = Harness::new();
    for _ in 0..10 {
        let o = h.step_with(FixAttempt::None, false, false, false, None);
        assert_eq!(o.mode, Mode::Init);
        assert!(!o.output_valid && !o.feed_filter);
    }
}

#[test]
fn init_to_acquire_resets_the_filter() {
    let mut h = Harness::new();
    let o = h.step(FixAttempt::None);
    assert_eq!((o.previous, o.mode), (Mode::Init, Mode::Acquire));
    assert!(o.reset_filter && o.feed_filter && !o.use_warm_start && !o.output_valid);
}

#[test]
fn acquire_restarts_the_filter_when_its_first_fix_is_gated_out_after() {
    let mut h = Harness::new();
    h.step(FixAttempt::None);
    // The filter starts from a fix, then the next two are gated out: it started badly.
    assert!(!h.step(FixAttempt::Good).reset_filter);
    assert!(!h.step(FixAttempt::Gated).reset_filter);
    let o = h.step(FixAttempt::Gated);
    assert_eq!((o.previous, o.mode), (Mode::Acquire, Mode::Acquire));
    assert!(o.reset_filter);
    // GLSDC failures, or gating before any fix initialised the filter, reset nothing.
    let mut h = Harness::new();
    h.step(FixAttempt::None);
    for _ in 0..4 {
        assert!(!h.step(FixAttempt::Gated).reset_filter);
    }
    h.step(FixAttempt::Good);
    for _ in 0..4 {
        assert!(!h.step(FixAttempt::Failed).reset_filter);
    }
}

#[test]
fn coast_reacquires_when_glsdc_keeps_converging_outside_the_gate() {
    let mut h = Harness::to_track();
    let mut resets = 0;
    let mut modes = Vec::new();
    for _ in 0..ModeConfig::default().gated_to_reacquire {
        let o = h.step(FixAttempt::Gated);
        resets += o.reset_filter as u32;
        modes.push(o.mode);
    }
    assert_eq!(modes[1], Mode::Coast);
    assert_eq!(*modes.last().unwrap(), Mode::Acquire);
    assert_eq!(resets, 1);
    // A dropout (GLSDC fails, nothing gated) coasts without a reset.
    let mut h = Harness::to_track();
    for k in 0..50 {
        let o = h.step(FixAttempt::Failed);
        assert!(!o.reset_filter);
        assert_eq!(o.mode, if k == 0 { Mode::Track } else { Mode::Coast });
    }
    assert_eq!(h.step(FixAttempt::Good).mode, Mode::Track);
}

#[test]
fn acquire_to_track_after_k_consecutive_good_fixes() {
    let mut h = Harness::new();
    h.step(FixAttempt::None);
    assert_eq!(h.step(FixAttempt::Good).mode, Mode::Acquire);
    assert_eq!(h.step(FixAttempt::Good).mode, Mode::Acquire);
    // A failure restarts the count.
    assert_eq!(h.step(FixAttempt::Failed).mode, Mode::Acquire);
    assert_eq!(h.step(FixAttempt::Good).mode, Mode::Acquire);
    assert_eq!(h.step(FixAttempt::None).mode, Mode::Acquire);
    assert_eq!(h.step(FixAttempt::Good).mode, Mode::Acquire);
    let o = h.step(FixAttempt::Good);
    assert_eq!((o.previous, o.mode), (Mode::Acquire, Mode::Track));
    assert!(!o.reset_filter && o.use_warm_start && o.output_valid);
}

#[test]
fn track_to_coast_after_consecutive_failed_fixes() {
    let mut h = Harness::to_track();
    assert_eq!(h.step(FixAttempt::Failed).mode, Mode::Track);
    let o = h.step(FixAttempt::Failed);
    assert_eq!((o.previous, o.mode), (Mode::Track, Mode::Coast));
    assert!(!o.reset_filter && o.use_warm_start && o.output_valid);
}

#[test]
fn track_to_coast_when_fixes_stop_arriving() {
    let mut h = Harness::to_track();
    // coast_after_s = 1 s: five silent 0.2 s cycles after the last good fix.
    for _ in 0..4 {
        assert_eq!(h.step(FixAttempt::None).mode, Mode::Track);
    }
    assert_eq!(h.step(FixAttempt::None).mode, Mode::Coast);
}

#[test]
fn coast_to_track_when_a_fix_passes_the_gate_without_reset() {
    let mut h = Harness::to_coast();
    assert_eq!(h.step(FixAttempt::Failed).mode, Mode::Coast);
    let o = h.step(FixAttempt::Good);
    assert_eq!((o.previous, o.mode), (Mode::Coast, Mode::Track));
    assert!(!o.reset_filter);
}

#[test]
fn ten_second_dropout_coasts_and_recovers_without_reset() {
    let mut h = Harness::to_track();
    let mut resets = 0;
    for _ in 0..50 {
        let o = h.step(FixAttempt::None); // 10 s without data
        resets += usize::from(o.reset_filter);
        assert_ne!(o.mode, Mode::Lost);
    }
    assert_eq!(h.m.mode(), Mode::Coast);
    let o = h.step(FixAttempt::Good);
    assert_eq!(o.mode, Mode::Track);
    assert_eq!(resets, 0);
}

#[test]
fn coast_to_lost_after_the_configured_time() {
    let mut h = Harness::to_track();
    // The last good fix was at h.t; lost_after_s = 20 s.
    let last_good = h.t;
    let mut lost_at = None;
    for _ in 0..200 {
        let o = h.step(FixAttempt::Failed);
        if o.mode == Mode::Lost && lost_at.is_none() {
            lost_at = Some(h.t);
            assert_eq!(o.previous, Mode::Coast);
            assert!(!o.output_valid && !o.feed_filter && !o.use_warm_start);
        }
    }
    // The first cycle at or after 20 s since the last good fix.
    assert_eq!(lost_at.unwrap() - last_good, 20_000_000);
}

#[test]
fn lost_to_acquire_on_a_cold_glsdc_fix_with_filter_reset() {
    let mut h = Harness::to_lost();
    assert_eq!(h.step(FixAttempt::Failed).mode, Mode::Lost);
    let o = h.step(FixAttempt::Good);
    assert_eq!((o.previous, o.mode), (Mode::Lost, Mode::Acquire));
    assert!(o.reset_filter && !o.use_warm_start);
}

#[test]
fn any_mode_to_fault_on_non_finite_filter_and_recovery_to_acquire() {
    for start in [
        Mode::Init,
        Mode::Acquire,
        Mode::Track,
        Mode::Coast,
        Mode::Lost,
    ] {
        let mut h = match start {
            Mode::Init => Harness::new(),
            Mode::Acquire => {
                let mut h = Harness::new();
                h.step(FixAttempt::None);
                h
            }
            Mode::Track => Harness::to_track(),
            Mode::Coast => Harness::to_coast(),
            _ => Harness::to_lost(),
        };
        assert_eq!(h.m.mode(), start);
        let o = h.step_with(FixAttempt::Good, true, false, true, None);
        assert_eq!((o.previous, o.mode), (start, Mode::Fault), "from {start:?}");
        assert!(!o.output_valid && !o.feed_filter);
        // Stays while the cause holds, then needs fault_recovery_s = 2 s of clear data.
        assert_eq!(
            h.step_with(FixAttempt::None, true, false, true, None).mode,
            Mode::Fault
        );
        let mut cycles = 0;
        let o = loop {
            cycles += 1;
            let o = h.step(FixAttempt::None);
            if o.mode != Mode::Fault {
                break o;
            }
        };
        assert_eq!(o.mode, Mode::Acquire);
        assert!(o.reset_filter);
        assert_eq!(cycles, 11); // first clear cycle starts the clock; 2 s = 10 cycles later
    }
}

#[test]
fn all_sensors_failed_is_a_fault() {
    let mut h = Harness::to_track();
    let o = h.step_with(FixAttempt::None, false, true, false, None);
    assert_eq!(o.mode, Mode::Fault);
    // Init too (every sensor silent since boot).
    let mut h = Harness::new();
    assert_eq!(
        h.step_with(FixAttempt::None, false, true, false, None).mode,
        Mode::Fault
    );
}

#[test]
fn command_reset_goes_to_init_from_any_mode() {
    for mut h in [Harness::to_track(), Harness::to_coast(), Harness::to_lost()] {
        let o = h.command(ModeCommand::Reset);
        assert_eq!(o.mode, Mode::Init);
        assert!(o.reset_filter);
    }
    let mut h = Harness::to_track();
    h.step_with(FixAttempt::None, true, false, true, None);
    assert_eq!(h.m.mode(), Mode::Fault);
    assert_eq!(h.command(ModeCommand::Reset).mode, Mode::Init);
}

#[test]
fn command_set_mode_acquire_and_lost_are_accepted() {
    let mut h = Harness::to_track();
    let o = h.command(ModeCommand::SetMode(Mode::Acquire));
    assert_eq!(o.mode, Mode::Acquire);
    assert!(o.reset_filter);
    let mut h = Harness::to_track();
    let o = h.command(ModeCommand::SetMode(Mode::Lost));
    assert_eq!(o.mode, Mode::Lost);
    assert!(!o.reset_filter);
}

#[test]
fn command_set_mode_track_or_coast_needs_an_initialised_filter() {
    let mut h = Harness::new();
    h.step(FixAttempt::None); // Acquire, filter just reset
    let o = h.command(ModeCommand::SetMode(Mode::Track));
    assert_eq!(o.mode, Mode::Acquire);
    assert_eq!(
        o.command_rejected,
        Some(CommandRejection::FilterNotInitialised)
    );
    h.step(FixAttempt::Good);
    let o = h.command(ModeCommand::SetMode(Mode::Track));
    assert_eq!(o.mode, Mode::Track);
    assert_eq!(o.command_rejected, None);
    let o = h.command(ModeCommand::SetMode(Mode::Coast));
    assert_eq!(o.mode, Mode::Coast);
    assert!(!o.reset_filter);
}

#[test]
fn command_set_mode_fault_is_rejected() {
    let mut h = Harness::to_track();
    let o = h.command(ModeCommand::SetMode(Mode::Fault));
    assert_eq!(o.mode, Mode::Track);
    assert_eq!(o.command_rejected, Some(CommandRejection::NotCommandable));
}

#[test]
fn mode_codes_are_distinct() {
    let all = [
        Mode::Init,
        Mode::Acquire,
        Mode::Track,
        Mode::Coast,
        Mode::Lost,
        Mode::Fault,
    ];
    for (i, a) in all.iter().enumerate() {
        for b in &all[i + 1..] {
            assert_ne!(a.code(), b.code());
        }
    }
}

#[test]
fn config_validation() {
    let bad = ModeConfig {
        lost_after_s: 0.5,
        ..ModeConfig::default()
    };
    assert!(ModeMachine::new(bad).is_err());
    let bad = ModeConfig {
        fixes_to_track: 0,
        ..ModeConfig::default()
    };
    assert!(ModeMachine::new(bad).is_err());
}

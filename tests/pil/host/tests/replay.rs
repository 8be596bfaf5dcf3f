//! A recorded SIL run replayed on the host build reproduces the run's telemetry byte for
//! byte; a recording whose input was changed does not.

use pil_host::{record, replay_recording, ReplayError};

fn short_case_study() -> sil::Scenario {
    let mut s = sil::Scenario::from_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../scenarios/case-study.toml"
    ))
    .unwrap();
    s.duration_s = 12.0;
    s.faults.retain(|f| f.start_s() < s.duration_s);
    s
}

#[test]
fn the_host_replay_reproduces_the_recorded_run_bit_for_bit() {
    let scenario = short_case_study();
    let (file, run) = record::record(&scenario, scenario.seed).unwrap();
    let (ticks, telemetry) = replay_recording(&file).unwrap();
    assert_eq!(u64::from(ticks), scenario.step_count());
    assert!(telemetry.len() > 10_000, "{} bytes", telemetry.len());
    assert!(telemetry == run.telemetry, "replayed telemetry differs");
}

#[test]
fn a_changed_input_byte_changes_the_run() {
    let scenario = short_case_study();
    let (mut file, run) = record::record(&scenario, scenario.seed).unwrap();
    // The last byte is the last sensor chunk's: a report's CRC or payload byte.
    let last = file.len() - 1;
    file[last] ^= 0x5A;
    match replay_recording(&file) {
        Ok((_, telemetry)) => assert!(telemetry != run.telemetry),
        Err(e) => assert!(matches!(e, ReplayError::Diverged { .. }), "{e}"),
    }
}

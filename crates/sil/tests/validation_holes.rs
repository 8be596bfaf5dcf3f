//! Scenarios the SIL or the app under test cannot run are refused by the validator, each
//! with the field, the value found and what is allowed (issue 14, item 5): before, each of
//! these validated and then ran to a meaningless report or failed at setup.

use sil::scenario::{Scenario, MAX_NAV_SAMPLES, MAX_SENSORS};
use std::path::PathBuf;

fn case_study_text() -> String {
    std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/case-study.toml"),
    )
    .unwrap()
}

/// Replaces `from` (once) in the case study and expects a refusal at `path` whose reason
/// holds every one of `words`.
fn refused(from: &str, to: &str, path: &str, words: &[&str]) {
    let text = case_study_text();
    assert!(text.contains(from), "fixture text `{from}` not found");
    let e = Scenario::from_toml_str(&text.replacen(from, to, 1)).expect_err(to);
    assert_eq!(e.path, path, "{e}");
    for w in words {
        assert!(e.reason.contains(w), "`{w}` missing from: {e}");
    }
    assert!(
        !e.to_string().contains("ScenarioError"),
        "a Debug dump: {e}"
    );
}

#[test]
fn durations_too_short_or_too_long_for_memory() {
    refused(
        "duration_s = 800.0",
        "duration_s = 1e-9",
        "duration_s",
        &["too short", "allowed above 10 s", "0.000000001 s"],
    );
    // 5 Hz navigation: the limit is MAX_NAV_SAMPLES / 5 s.
    let limit = MAX_NAV_SAMPLES / 5.0;
    refused(
        "duration_s = 800.0",
        &format!("duration_s = {}", limit * 1.01),
        "duration_s",
        &["allowed up to 100000 s", "5 Hz"],
    );
    let mut ok = Scenario::from_toml_str(&case_study_text()).unwrap();
    ok.duration_s = limit;
    ok.validate().unwrap();
    // Shorter than the report's settle time: nothing would be judged.
    refused(
        "settle_s = 5.0",
        "settle_s = 900.0",
        "duration_s",
        &["report.settle_s = 900 s"],
    );
}

#[test]
fn base_rates_the_app_refuses() {
    for bad in ["10000.0", "0.001", "0.5", "7.0", "1000.5"] {
        refused(
            "base_rate_hz = 50.0",
            &format!("base_rate_hz = {bad}"),
            "app.base_rate_hz",
            &["1-1000", "divides 1000000"],
        );
    }
    // The app runs up to 1 kHz, but the SIL's serial links deliver nothing at 1200 baud
    // above 120 Hz (the driver's probe never heard an answer: no pose in 13 s at 125 Hz).
    for bad in ["125.0", "1000.0"] {
        refused(
            "base_rate_hz = 50.0",
            &format!("base_rate_hz = {bad}"),
            "app.base_rate_hz",
            &["at most 120 Hz", "1200-baud"],
        );
    }
    let text = case_study_text().replacen("base_rate_hz = 50.0", "base_rate_hz = 100.0", 1);
    Scenario::from_toml_str(&text).unwrap();
    // Too slow for the driver's ack timeout (no fix in 60 s at 5 Hz).
    let mut s = Scenario::from_toml_str(&case_study_text()).unwrap();
    s.app = sil::scenario::AppRates {
        base_rate_hz: 5.0,
        nav_rate_hz: 5.0,
        housekeeping_rate_hz: 1.0,
    };
    let e = s.validate().unwrap_err();
    assert_eq!(e.path, "app.base_rate_hz");
    assert!(e.reason.contains("at least 6.67 Hz"), "{e}");
    assert_eq!(
        northstar_driver::config::LinkTiming::default().ack_timeout_us as f64,
        sil::scenario::DRIVER_ACK_TIMEOUT_US
    );
    refused(
        "nav_rate_hz = 5.0",
        "nav_rate_hz = 0.5",
        "app.nav_rate_hz",
        &["0.5 Hz: allowed from 1 Hz"],
    );
    refused(
        "housekeeping_rate_hz = 1.0",
        "housekeeping_rate_hz = 10.0",
        "app.housekeeping_rate_hz",
        &["faster than app.nav_rate_hz"],
    );
}

#[test]
fn more_sensors_than_the_app_holds() {
    let mut text = case_study_text();
    let sensor = "\n[[sensors]]\nid = ID\nposition_in = [0.0, ID.0, 0.0]\nsensitivity = 1\nfrequency_ids = [0, 1, 2]\n";
    for id in 2..MAX_SENSORS {
        text = text.replacen(
            "[trajectory]",
            &(sensor.replace("ID", &id.to_string()) + "\n[trajectory]"),
            1,
        );
    }
    // Exactly MAX_SENSORS: accepted.
    Scenario::from_toml_str(&text).unwrap();
    let text = text.replacen(
        "[trajectory]",
        &(sensor.replace("ID", "9") + "\n[trajectory]"),
        1,
    );
    let e = Scenario::from_toml_str(&text).unwrap_err();
    assert_eq!(e.path, "sensors");
    assert!(
        e.reason.contains(&format!(
            "{} given; allowed 1-{MAX_SENSORS}",
            MAX_SENSORS + 1
        )),
        "{e}"
    );
}

#[test]
fn too_few_beacons_for_a_pose() {
    let mut s = Scenario::from_toml_str(&case_study_text()).unwrap();
    s.beacons.truncate(2);
    for c in &mut s.sensors {
        c.frequency_ids.truncate(2);
    }
    let e = s.validate().unwrap_err();
    assert_eq!(e.path, "beacons");
    assert!(e.reason.contains("2 given; allowed 3-5"), "{e}");
}

#[test]
fn a_target_behind_the_sensors() {
    refused(
        "start_in = [0.0, 0.0, 10.0]",
        "start_in = [0.0, 0.0, -10.0]",
        "trajectory",
        &["sensors see 0 distinct beacon", "behind"],
    );
    // Off to the side, beyond a narrowed field of view.
    refused(
        "start_in = [0.0, 0.0, 10.0]",
        "start_in = [40.0, 0.0, 10.0]",
        "trajectory",
        &["needs at least 3"],
    );
}

#[test]
fn a_missing_seed_is_refused() {
    let e = Scenario::from_toml_str(&case_study_text().replacen("seed = 1\n", "", 1)).unwrap_err();
    assert_eq!(e.path, "<toml>");
    assert!(e.reason.contains("missing field `seed`"), "{e}");
}

#[test]
fn names_too_long_for_a_directory() {
    refused(
        "name = \"case-study\"",
        &format!("name = \"{}\"", "x".repeat(65)),
        "name",
        &["65 characters; at most 64"],
    );
}

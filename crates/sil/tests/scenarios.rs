//! Every shipped scenario parses and validates; bad files name the field and the reason.

use sil::scenario::{Scenario, SensitivitySetting};
use std::path::PathBuf;

fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

fn case_study_text() -> String {
    std::fs::read_to_string(scenarios_dir().join("case-study.toml")).unwrap()
}

#[test]
fn every_shipped_scenario_parses() {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(scenarios_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let s = Scenario::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(
            path.file_stem().unwrap().to_str().unwrap(),
            s.name,
            "file name and scenario name differ"
        );
        names.push(s.name);
    }
    names.sort();
    for required in [
        "case-study",
        "docking",
        "dropouts",
        "power-cycles",
        "tumbling",
    ] {
        assert!(names.iter().any(|n| n == required), "missing {required}");
    }
}

#[test]
fn case_study_matches_section_vi_b() {
    let s = Scenario::from_toml_str(&case_study_text()).unwrap();
    assert_eq!(s.duration_s, 800.0);
    assert_eq!(s.app.nav_rate_hz, 5.0);
    assert_eq!(s.beacons.len(), 5);
    assert_eq!(s.beacons[0].position_in, Some([0.0, 0.0, -5.0]));
    // Baseline 10 in.
    assert!((s.sensor_baseline_m() - 0.254).abs() < 1e-12);
    assert_eq!(
        s.sensitivity(0),
        Some(SensitivitySetting::Fixed(nav_types::SensitivityLevel::L1))
    );
    // 800 s at 50 Hz, both ends included.
    assert_eq!(s.step_us(), 20_000);
    assert_eq!(s.step_count(), 40_001);
}

/// Replaces the first occurrence of `from` in the case study and expects an error at `path`.
fn expect_error(from: &str, to: &str, path: &str, reason_part: &str) {
    let text = case_study_text();
    assert!(text.contains(from), "fixture text `{from}` not found");
    let bad = text.replacen(from, to, 1);
    let e = Scenario::from_toml_str(&bad).expect_err("should fail");
    assert_eq!(e.path, path, "{e}");
    assert!(e.reason.contains(reason_part), "{e}");
    assert!(e.to_string().contains(path));
}

#[test]
fn bad_values_name_the_field() {
    expect_error(
        "duration_s = 800.0",
        "duration_s = -1.0",
        "duration_s",
        "> 0",
    );
    expect_error(
        "nav_rate_hz = 5.0",
        "nav_rate_hz = 7.0",
        "app.nav_rate_hz",
        "divide",
    );
    expect_error(
        "sensitivity = 1",
        "sensitivity = 7",
        "sensors[0].sensitivity",
        "1-4",
    );
    expect_error(
        "sensitivity = 1",
        "sensitivity = \"high\"",
        "sensors[0].sensitivity",
        "auto",
    );
    expect_error(
        "frequency_ids = [0, 1, 2, 3, 4]",
        "frequency_ids = [0, 1, 2, 3, 9]",
        "sensors[0].frequency_ids[4]",
        "no beacon",
    );
    expect_error(
        "frequency_ids = [0, 1, 2, 3, 4]",
        "frequency_ids = [0]",
        "sensors[0].frequency_ids",
        "2-5",
    );
    expect_error(
        "frequency_id = 1\n",
        "frequency_id = 0\n",
        "beacons[1].frequency_id",
        "already used",
    );
    expect_error(
        "frequency_id = 0\n",
        "frequency_id = 40\n",
        "beacons[0].frequency_id",
        "0-39",
    );
    expect_error(
        "position_in = [5.0, 0.0, 0.0]",
        "position_in = [5.0, 0.0, 0.0]\nposition_m = [0.1, 0.0, 0.0]",
        "sensors[0].position_m",
        "not both",
    );
    expect_error(
        "led_hold_intensity_raw = 5000.0\n",
        "led_hold_intensity_raw = 5000.0\nled_power = 1.0\n",
        "beacons[0].led_power",
        "not both",
    );
    expect_error(
        "division = \"time\"\n",
        "division = \"time\"\nbaud = 1234\n",
        "sensors[0].baud",
        "1234",
    );
    expect_error(
        "hold_s = 200.0",
        "hold_s = -3.0",
        "trajectory.hold_s",
        ">= 0",
    );
    expect_error(
        "range_bands_m = [0.0, 0.635",
        "range_bands_m = [0.0, 0.0",
        "report.range_bands_m[1]",
        "increase",
    );
}

#[test]
fn bad_faults_name_the_field() {
    let base = case_study_text();
    let with = |fault: &str| format!("{base}\n[[faults]]\n{fault}\n");
    let e = Scenario::from_toml_str(&with("type = \"power-cycle\"\nsensor = 5\nat_s = 10.0"))
        .unwrap_err();
    assert_eq!(e.path, "faults[0].sensor");
    let e = Scenario::from_toml_str(&with("type = \"packet-loss\"\nrate = 1.5")).unwrap_err();
    assert_eq!(e.path, "faults[0].rate");
    let e = Scenario::from_toml_str(&with("type = \"silent\"\nsensor = 0\nstart_s = 900.0"))
        .unwrap_err();
    assert_eq!(e.path, "faults[0].start_s");
    assert!(e.reason.contains("after the end"));
}

#[test]
fn syntax_errors_and_unknown_fields_are_reported() {
    let e = Scenario::from_toml_str(&case_study_text().replacen("seed = 1", "sede = 1", 1))
        .unwrap_err();
    assert_eq!(e.path, "<toml>");
    assert!(e.reason.contains("sede"), "{e}");
    let e = Scenario::from_toml_str(&case_study_text().replacen(
        "type = \"case-study\"",
        "type = \"spiral\"",
        1,
    ))
    .unwrap_err();
    assert!(e.reason.contains("spiral"), "{e}");
    let e = Scenario::from_toml_str("name = ").unwrap_err();
    assert_eq!(e.path, "<toml>");
}

#[test]
fn cw_targeting_rejects_singular_transfers() {
    let text = std::fs::read_to_string(scenarios_dir().join("docking.toml")).unwrap();
    // n T = 2 pi: the in-plane transfer cannot be targeted.
    let t = 2.0 * std::f64::consts::PI / 0.0011;
    let bad = text.replacen("arrive_s = 600.0", &format!("arrive_s = {t}"), 1);
    let bad = bad.replacen(
        "duration_s = 600.0",
        &format!("duration_s = {}", t.ceil()),
        1,
    );
    let e = Scenario::from_toml_str(&bad).unwrap_err();
    assert_eq!(e.path, "trajectory.arrive_s", "{e}");
}

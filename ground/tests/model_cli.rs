//! The `ground model northstar` CLI contract of issue 2, checked against the library.

use northstar_model::nalgebra::{Matrix2, Vector3};
use northstar_model::{
    forward_in, inverse, noise, CalibrationTable, InverseOptions, LedEmitter, RawXyi,
    SensitivityLevel,
};
use std::process::Command;

fn ground(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ground"))
        .args(args)
        .output()
        .expect("run ground");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

fn numbers(line: &str) -> Vec<f64> {
    line.split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect()
}

#[test]
fn forward_prints_the_library_values() {
    for (level, b) in [(1u8, [0.6, 0.1, 10.0]), (3, [4.0, -2.5, 20.0])] {
        let beacon = format!("{},{},{}", b[0], b[1], b[2]);
        let (ok, out) = ground(&[
            "model",
            "northstar",
            "--sensitivity",
            &level.to_string(),
            "--beacon",
            &beacon,
        ]);
        assert!(ok, "{out}");
        assert_eq!(out.lines().count(), 1);
        let v = numbers(&out);
        let table = CalibrationTable::appendix_b(SensitivityLevel::from_number(level).unwrap());
        let lib = forward_in(
            &table,
            &Vector3::new(b[0], b[1], b[2]),
            &LedEmitter::facing_sensor(1.0),
        )
        .unwrap();
        assert_eq!(v.len(), 3);
        assert!((v[0] - lib.x).abs() < 1e-3 && (v[1] - lib.y).abs() < 1e-3);
        assert!((v[2] - lib.i).abs() < 1e-3);
    }
}

#[test]
fn inverse_prints_the_library_unit_vector() {
    let (ok, out) = ground(&[
        "model",
        "northstar",
        "--sensitivity",
        "2",
        "--inverse",
        "5000,-3000",
    ]);
    assert!(ok, "{out}");
    let v = numbers(&out);
    let level = SensitivityLevel::L2;
    let table = CalibrationTable::appendix_b(level);
    let r: Matrix2<f64> = noise::xy_covariance_raw(
        level,
        &RawXyi {
            x: 5000.0,
            y: -3000.0,
            i: 5000.0,
        },
    );
    let los = inverse(&table, [5000.0, -3000.0], &r, &InverseOptions::default()).unwrap();
    assert_eq!(v.len(), 3);
    let u = Vector3::new(v[0], v[1], v[2]);
    assert!((u - los.unit_n).norm() < 1e-8);
    assert!((u.norm() - 1.0).abs() < 1e-8);
}

#[test]
fn bad_arguments_fail_with_a_message() {
    let (ok, _) = ground(&[
        "model",
        "northstar",
        "--sensitivity",
        "9",
        "--beacon",
        "0,0,1",
    ]);
    assert!(!ok);
    let (ok, help) = ground(&["--help"]);
    assert!(ok && help.contains("--beacon X,Y,Z") && help.contains("--inverse X_RAW,Y_RAW"));
}

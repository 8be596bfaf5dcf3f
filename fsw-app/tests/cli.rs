//! The conventions of the `fsw-app` command line: `--help` on every command, `--version`,
//! usage errors as one line with exit code 2 (start-up failures stay exit code 1, see
//! `bench_link.rs`).

use std::process::{Command, Output};

fn app(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fsw-app"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn help_and_version() {
    let v = app(&["--version"]);
    assert!(v.status.success());
    assert!(String::from_utf8_lossy(&v.stdout).starts_with("fsw-app "));
    for path in [
        &["--help"][..],
        &["sil", "--help"],
        &["sil", "merge", "--help"],
        &["run", "--help"],
        &["help", "run"],
    ] {
        let o = app(path);
        assert_eq!(o.status.code(), Some(0), "{path:?}");
        assert!(String::from_utf8_lossy(&o.stdout).contains("Usage: fsw-app"));
    }
    let run = String::from_utf8(app(&["run", "--help"]).stdout).unwrap();
    for flag in [
        "--sensor",
        "--telemetry",
        "--allow-commands-from",
        "--print-config",
    ] {
        assert!(run.contains(flag), "{flag}: {run}");
    }
}

#[test]
fn usage_errors_are_one_line_and_exit_2() {
    for (args, needle) in [
        (&["bogus"][..], "bogus"),
        (&["sil", "--runs", "0"], "--runs"),
        (&["sil", "--shard", "3/2", "--runs", "4"], "0 <= I < N"),
        (&["sil", "--framing", "xml"], "xml"),
        (&["sil", "--seed", "-4"], "-4"),
        (&["sil", "merge"], "<DIR>"),
        (&["run", "--sensor", "/dev/x"], "--telemetry"),
        (
            &[
                "run",
                "--sensor",
                "/dev/x",
                "--telemetry",
                "t.bin",
                "--duration-s",
                "nan",
            ],
            "nan",
        ),
        (
            &["run", "--print-config", "--sensor", "/dev/x"],
            "cannot be used with",
        ),
        (&["run", "--sensors", "3"], "--print-config"),
    ] {
        let o = app(args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: {e}");
    }
}

#[test]
fn print_config_writes_the_default_for_n_sensors() {
    let o = app(&["run", "--print-config", "--sensors", "3"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text.matches("[[sensors]]").count(), 3, "{text}");
    let o = app(&["run", "--print-config", "--sensors", "0"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("1 to"));
}

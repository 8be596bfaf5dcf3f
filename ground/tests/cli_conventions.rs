//! The conventions of the `ground` command line: `--help` on every command and subcommand,
//! `--version`, usage errors as one line with exit code 2, no panic on odd input, and a
//! closed stdout pipe ending quietly.

use std::io::Read;
use std::process::{Command, Output, Stdio};

fn ground(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ground"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit 2 and exactly one line on stderr, containing `needle`.
fn usage_error(args: &[&str], needle: &str) {
    let o = ground(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "{args:?}: {e}");
    assert!(e.contains(needle), "{args:?}: {e}");
}

#[test]
fn every_command_has_help_and_the_binary_a_version() {
    let v = ground(&["--version"]);
    assert!(v.status.success());
    assert!(String::from_utf8_lossy(&v.stdout).starts_with("ground "));
    for path in [
        &["--help"][..],
        &["decode", "--help"],
        &["listen", "--help"],
        &["export", "--help"],
        &["plot", "--help"],
        &["command", "--help"],
        &["command", "list", "--help"],
        &["command", "cal-upload", "--help"],
        &["command", "set-mode", "--help"],
        &["command", "set-beacon-schedule", "--help"],
        &["model", "--help"],
        &["model", "northstar", "--help"],
        &["calibrate", "--help"],
        &["calibrate", "simulate", "--help"],
        &["calibrate", "fit", "--help"],
        &["calibrate", "show", "--help"],
    ] {
        let o = ground(path);
        assert_eq!(o.status.code(), Some(0), "{path:?}: {}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("Usage: ground"), "{path:?}: {text}");
    }
    // A telecommand's help lists its fields.
    let o = ground(&["command", "set-beacon-schedule", "--help"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("frequency_id=uint8_t[5]") && text.contains("slot_us="),
        "{text}"
    );
}

#[test]
fn usage_errors_are_one_line_and_exit_2() {
    usage_error(&["frobnicate"], "unrecognized subcommand");
    usage_error(&["decode"], "<INPUT>");
    usage_error(&["decode", "x.bin", "--bogus"], "--bogus");
    usage_error(&["decode", "x.bin", "--framing", "xml"], "xml");
    usage_error(&["decode", "x.bin", "--apid", "0x800"], "0 to 2047");
    for t in ["-1", "nan", "inf", "1e300", "0", "soon"] {
        usage_error(
            &["listen", "udp://127.0.0.1:5700", "--timeout-s", t],
            "--timeout-s",
        );
    }
    usage_error(&["listen", "127.0.0.1:5700"], "udp://ADDR:PORT");
    usage_error(&["export", "--format", "nope"], "nope");
    usage_error(&["command", "frob"], "unknown telecommand 'frob'");
    usage_error(&["command", "noop", "--apid", "0x800"], "APID 0x800");
    usage_error(&["command", "noop", "--seq", "16384"], "16384");
    usage_error(&["command", "noop", "--append"], "--out");
    usage_error(
        &[
            "command",
            "noop",
            "--out",
            "x.bin",
            "--udp",
            "udp://127.0.0.1:9",
        ],
        "cannot be used with",
    );
    usage_error(&["command", "set-mode", "mode=300"], "mode");
    usage_error(&["command", "set-mode", "colour=2"], "no field colour");
    usage_error(
        &[
            "model",
            "northstar",
            "--sensitivity",
            "5",
            "--beacon",
            "0,0,1",
        ],
        "1-4",
    );
}

#[test]
fn the_largest_apid_and_sequence_count_are_encoded_exactly() {
    let o = ground(&["command", "noop", "--apid", "0x7FF", "--seq", "16383"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let hex = String::from_utf8(o.stdout).unwrap();
    let bytes: Vec<u8> = (0..hex.trim().len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    let h = telemetry::ccsds::PrimaryHeader::parse(&bytes).unwrap();
    assert_eq!((h.apid, h.seq_count), (0x7FF, 16383));
}

#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    // Far more output than a pipe buffers, so the writer meets the closed pipe.
    let mut f = telemetry::CcsdsFramer::new();
    let mut data = Vec::new();
    let mut b = [0u8; telemetry::MAX_PACKET_LEN];
    for i in 0..5000u64 {
        let m: telemetry::TmMessage = telemetry::NavSolution {
            time_us: i,
            ..Default::default()
        }
        .into();
        let n = f.frame_tm(&m, telemetry::Cuc::from_us(i), &mut b).unwrap();
        data.extend_from_slice(&b[..n]);
    }
    let path = std::env::temp_dir().join(format!("ground-pipe-{}.bin", std::process::id()));
    std::fs::write(&path, &data).unwrap();
    for args in [
        vec!["decode", path.to_str().unwrap(), "--format", "csv"],
        vec!["export", "--format", "xtce"],
        vec!["--help"],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ground"))
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut first = [0u8; 16];
        let mut out = child.stdout.take().unwrap();
        let _ = out.read(&mut first);
        drop(out);
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?}: {}", stderr(&o));
    }
    std::fs::remove_file(&path).ok();
}

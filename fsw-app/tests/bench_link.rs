//! The bench's telecommand path and start-up errors, over a pseudo-terminal with no sensor
//! behind it (the app still ticks, and housekeeping flows at 1 Hz).
//!
//! A telecommand that would stop housekeeping (`SetTelemetryRate`, period 0) is sent from
//! a source that is not allowed, with a bad CRC, and with a wrong APID: housekeeping goes
//! on, none of them is counted as accepted, the bad-CRC and wrong-APID ones are nacked and
//! counted in `tc_rejected`, and the foreign datagram is counted by the link (exit
//! summary) and added to housekeeping's `tc_rejected` too. The same command, valid and from the allowed source, is acked and does stop
//! housekeeping; the final housekeeping packet at SIGINT still comes (and carries the
//! counts). Framing is MAVLink here (the CCSDS path is the other test's).

mod common;

use common::{drain, open_pty, AppProcess, Ground, Tm};
use std::net::UdpSocket;
use std::time::Duration;
use telemetry::catalog::Message as _;
use telemetry::tc::SetTelemetryRate;
use telemetry::{encode_tc, Telecommand, TmMessage, DEFAULT_TC_APID, MAX_PACKET_LEN};

fn tc(apid: u16, seq: u16) -> Vec<u8> {
    let cmd: Telecommand = SetTelemetryRate {
        apid: telemetry::Housekeeping::DEF.apid,
        period_cycles: 0,
    }
    .into();
    let mut buf = [0u8; MAX_PACKET_LEN];
    let n = encode_tc(&cmd, apid, seq, &mut buf).unwrap();
    buf[..n].to_vec()
}

fn housekeeping(p: &[Tm]) -> Vec<telemetry::Housekeeping> {
    p.iter()
        .filter_map(|t| match t.message {
            TmMessage::Housekeeping(h) => Some(h),
            _ => None,
        })
        .collect()
}

fn acks(p: &[Tm]) -> Vec<telemetry::CommandAck> {
    p.iter()
        .filter_map(|t| match t.message {
            TmMessage::CommandAck(a) => Some(a),
            _ => None,
        })
        .collect()
}

#[test]
fn foreign_or_corrupt_telecommands_change_nothing_and_are_counted() {
    let mut pty = open_pty();
    let mut ground = Ground::bind(telemetry::Framing::Mavlink);
    let url = ground.url();
    let path = pty.path.clone();
    let mut app = AppProcess::spawn(&[
        "--sensor",
        &path,
        "--telemetry",
        &url,
        "--framing",
        "mavlink",
        "--commands",
        "udp://127.0.0.1:0",
    ]);
    let line = app
        .wait_stderr("telecommands on udp://", Duration::from_secs(10))
        .unwrap_or_else(|| panic!("no command port; stderr {:?}", app.stderr()));
    let addr: std::net::SocketAddr = line
        .split("udp://")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .and_then(|s| s.parse().ok())
        .expect("command address");
    let mut wait = |ground: &mut Ground, f: &mut dyn FnMut(&[Tm]) -> bool| {
        let ok = ground.wait_until(Duration::from_secs(10), |p| f(p));
        drain(&mut pty.master);
        ok
    };
    assert!(wait(&mut ground, &mut |p| !housekeeping(p).is_empty()));

    // A foreign source: dropped before the app, which sees nothing.
    let foreign = UdpSocket::bind("127.0.0.2:0").expect("127.0.0.2 is loopback on Linux");
    foreign.send_to(&tc(DEFAULT_TC_APID, 1), addr).unwrap();
    // From the allowed source, corrupt CRC and wrong APID: nacked.
    let local = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut bad_crc = tc(DEFAULT_TC_APID, 2);
    *bad_crc.last_mut().unwrap() ^= 0x01;
    local.send_to(&bad_crc, addr).unwrap();
    local.send_to(&tc(DEFAULT_TC_APID + 1, 3), addr).unwrap();

    let mark = ground.packets.len();
    let counted = wait(&mut ground, &mut |p| {
        housekeeping(&p[mark..]).iter().any(|h| h.tc_rejected == 3)
    });
    assert!(
        counted,
        "rejections not counted: {:?}",
        housekeeping(&ground.packets)
    );
    // Housekeeping goes on (nothing applied) and two more arrive with the same counts.
    let after = ground.packets.len();
    assert!(wait(&mut ground, &mut |p| housekeeping(&p[after..]).len() >= 2));
    for h in housekeeping(&ground.packets[mark..]) {
        assert_eq!(h.tc_accepted, 0, "{h:?}");
        assert!(h.tc_rejected <= 3, "{h:?}");
    }
    let nacks = acks(&ground.packets);
    assert_eq!(nacks.len(), 2, "{nacks:?}");
    assert!(nacks.iter().all(|a| a.status == 1), "{nacks:?}");
    assert_eq!(
        nacks.iter().map(|a| a.tc_seq).collect::<Vec<_>>(),
        vec![2, 3]
    );

    // The valid command from the allowed source: acked, and housekeeping stops. Waiting
    // for ten navigation solutions (2 s of the app's 5 Hz navigation) would have seen two
    // housekeeping packets at 1 Hz.
    local.send_to(&tc(DEFAULT_TC_APID, 4), addr).unwrap();
    assert!(wait(&mut ground, &mut |p| acks(p)
        .iter()
        .any(|a| a.tc_seq == 4)));
    let acked = ground.packets.len();
    assert_eq!(acks(&ground.packets).last().unwrap().status, 0);
    assert!(wait(&mut ground, &mut |p| {
        p[acked..]
            .iter()
            .filter(|t| matches!(t.message, TmMessage::NavSolution(_)))
            .count()
            >= 10
    }));
    assert!(
        housekeeping(&ground.packets[acked..]).is_empty(),
        "housekeeping did not stop"
    );

    // SIGINT: the final housekeeping packet still comes, with the counts.
    app.interrupt();
    let status = app.wait(Duration::from_secs(10)).expect("exit");
    assert_eq!(status.code(), Some(0), "{:?}", app.stderr());
    assert!(wait(&mut ground, &mut |p| !housekeeping(&p[acked..]).is_empty()));
    let last = housekeeping(&ground.packets[acked..]);
    assert_eq!(last.len(), 1);
    assert_eq!((last[0].tc_accepted, last[0].tc_rejected), (1, 3));
    let summary = app
        .stderr()
        .into_iter()
        .find(|l| l.contains("stopped after"))
        .expect("summary line");
    assert!(
        summary.contains("datagrams from other sources 1"),
        "{summary}"
    );
    assert!(
        app.stderr().iter().any(|l| l.contains("from 127.0.0.2")),
        "{:?}",
        app.stderr()
    );
}

fn run_fails(args: &[&str]) -> String {
    let mut app = AppProcess::spawn(args);
    let status = app.wait(Duration::from_secs(20)).expect("exits");
    assert_eq!(status.code(), Some(1), "{args:?}: {:?}", app.stderr());
    let lines = app.stderr();
    assert_eq!(lines.len(), 1, "one line: {lines:?}");
    lines[0].clone()
}

#[test]
fn startup_errors_are_one_line_and_exit_code_1() {
    let pty = open_pty();
    let dir = std::env::temp_dir().join(format!("fsw-app-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    let e = run_fails(&[
        "--sensor",
        "/dev/no-such-northstar",
        "--telemetry",
        "udp://127.0.0.1:9",
    ]);
    assert!(
        e.contains("cannot open serial device /dev/no-such-northstar"),
        "{e}"
    );

    let e = run_fails(&["--sensor", &pty.path, "--telemetry", "udp://127.0.0.1"]);
    assert!(e.contains("bad telemetry address"), "{e}");
    let e = run_fails(&["--sensor", &pty.path, "--telemetry", "udp://127.0.0.1:0"]);
    assert!(e.contains("bad telemetry address"), "{e}");
    let tm = dir.join("missing").join("tm.bin");
    let e = run_fails(&["--sensor", &pty.path, "--telemetry", tm.to_str().unwrap()]);
    assert!(e.contains("cannot create telemetry file"), "{e}");

    // A bad configuration: the path of the field and its line.
    let example = include_str!("../config/bench-2-sensors.toml");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        example.replacen(
            "samples_per_measurement = 4500",
            "samples_per_measurement = -3",
            1,
        ),
    )
    .unwrap();
    let e = run_fails(&[
        "--sensor",
        &pty.path,
        "--sensor",
        &pty.path,
        "--telemetry",
        "udp://127.0.0.1:9",
        "--config",
        bad.to_str().unwrap(),
    ]);
    assert!(
        e.contains("bad.toml: sensors[0].driver.samples_per_measurement"),
        "{e}"
    );
    // Valid file, wrong number of devices.
    let good = dir.join("good.toml");
    std::fs::write(&good, example).unwrap();
    let e = run_fails(&[
        "--sensor",
        &pty.path,
        "--telemetry",
        "udp://127.0.0.1:9",
        "--config",
        good.to_str().unwrap(),
    ]);
    assert!(e.contains("configures 2 sensor(s) but 1"), "{e}");
    // A value that parses but the app refuses.
    std::fs::write(
        &bad,
        example.replacen("base_rate_hz = 50", "base_rate_hz = 5000", 1),
    )
    .unwrap();
    let e = run_fails(&[
        "--sensor",
        &pty.path,
        "--sensor",
        &pty.path,
        "--telemetry",
        "udp://127.0.0.1:9",
        "--config",
        bad.to_str().unwrap(),
    ]);
    assert!(
        e.contains("rates.base_rate_hz is 5000 Hz, allowed 1 to 1000 Hz"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

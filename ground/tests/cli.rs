//! End-to-end runs of the `ground` binary: command -> file -> decode, corruption summary,
//! UDP listen, plots.

use std::path::PathBuf;
use std::process::{Command, Stdio};

use telemetry::{
    CcsdsFramer, Cuc, MavlinkFramer, NavSolution, SensorHealth, TmMessage, MAX_PACKET_LEN,
};

fn ground() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ground"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ground-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn nav_stream(n: u64, corrupt: Option<u64>) -> Vec<u8> {
    let mut f = CcsdsFramer::new();
    let mut s = Vec::new();
    let mut b = [0u8; MAX_PACKET_LEN];
    for i in 0..n {
        let t = i * 200_000;
        let m: TmMessage = NavSolution {
            time_us: t,
            position_m: [0.1 * i as f32, 0.0, 0.254 - 0.001 * i as f32],
            cov_diag: [1e-4; 12],
            ..Default::default()
        }
        .into();
        let len = f.frame_tm(&m, Cuc::from_us(t), &mut b).unwrap();
        if corrupt == Some(i) {
            b[30] ^= 4;
        }
        s.extend_from_slice(&b[..len]);
        let h: TmMessage = SensorHealth {
            time_us: t,
            bias_x_raw: 40.0,
            sensor: 1,
            ..Default::default()
        }
        .into();
        let len = f.frame_tm(&h, Cuc::from_us(t), &mut b).unwrap();
        s.extend_from_slice(&b[..len]);
    }
    s
}

#[test]
fn decode_reports_corruption_and_recovers_the_rest() {
    let path = tmp("corrupt.bin");
    std::fs::write(&path, nav_stream(10, Some(4))).unwrap();
    let out = ground()
        .args(["decode", path.to_str().unwrap(), "--format", "jsonl"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 19);
    assert_eq!(
        stdout
            .lines()
            .filter(|l| l.contains("\"NavSolution\""))
            .count(),
        9
    );
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(stderr.contains("bad CRC: 1"), "{stderr}");
    assert!(stderr.contains("expected 4, got 5 (1 missing)"), "{stderr}");
    // --strict turns loss into failure.
    let out = ground()
        .args(["decode", path.to_str().unwrap(), "--strict"])
        .output()
        .unwrap();
    assert!(!out.status.success());
}

#[test]
fn csv_with_apid_is_one_row_per_packet() {
    let path = tmp("clean.bin");
    std::fs::write(&path, nav_stream(5, None)).unwrap();
    let out = ground()
        .args([
            "decode",
            path.to_str().unwrap(),
            "--format",
            "csv",
            "--apid",
            "0x101",
            "--strict",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = s.lines().collect();
    assert_eq!(lines.len(), 6);
    assert!(lines[0].starts_with("offset,seq,time_s,time_us,position_m[0],position_m[1]"));
    let cols: Vec<&str> = lines[3].split(',').collect();
    assert_eq!(cols[1], "2");
    assert_eq!(cols[3], "400000");
    assert_eq!(cols[4].parse::<f32>().unwrap(), 0.2);
}

#[test]
fn mavlink_stream_decodes() {
    let mut f = MavlinkFramer::default();
    let mut s = b"noise".to_vec();
    let mut b = [0u8; MAX_PACKET_LEN];
    for i in 0..4u64 {
        let m: TmMessage = NavSolution {
            time_us: i,
            ..Default::default()
        }
        .into();
        let n = f.frame(&m, &mut b).unwrap();
        s.extend_from_slice(&b[..n]);
    }
    let mut child = ground()
        .args(["decode", "-", "--framing", "mavlink"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child.stdin.take().unwrap().write_all(&s).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8(out.stdout).unwrap().lines().count(), 4);
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .contains("bytes skipped: 5"));
}

#[test]
fn commands_build_decode_and_bad_ones_are_refused() {
    let path = tmp("tc.bin");
    let p = path.to_str().unwrap();
    let ok = ground()
        .args([
            "command",
            "set-beacon-schedule",
            "slot_us=200000",
            "division=0",
            "count=3",
        ])
        .args(["frequency_id=0,1,2,255,255", "--seq", "9", "--out", p])
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let ok = ground()
        .args(["command", "noop", "--out", p, "--append"])
        .output()
        .unwrap();
    assert!(ok.status.success());
    let bytes = std::fs::read(&path).unwrap();
    let first_len = telemetry::tc::TC_OVERHEAD + telemetry::tc::SetBeaconSchedule::WIRE_LEN;
    let cmd = telemetry::decode_tc(&bytes[..first_len], telemetry::DEFAULT_TC_APID).unwrap();
    assert_eq!(
        cmd,
        telemetry::tc::SetBeaconSchedule {
            slot_us: 200_000,
            division: 0,
            count: 3,
            frequency_id: [0, 1, 2, 255, 255]
        }
        .into()
    );
    let out = ground().args(["decode", p]).output().unwrap();
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(
        s.contains("\"command\":\"SetBeaconSchedule\"") && s.contains("\"seq\":9"),
        "{s}"
    );
    assert!(s.contains("\"command\":\"Noop\""), "{s}");
    // Duplicate frequency ids: the flight side would reject it, so the tool refuses.
    let bad = ground()
        .args([
            "command",
            "set-beacon-schedule",
            "slot_us=1",
            "division=0",
            "count=2",
            "frequency_id=3,3,255,255,255",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("BadArgument"));
    let missing = ground().args(["command", "set-mode"]).output().unwrap();
    assert!(String::from_utf8_lossy(&missing.stderr).contains("missing mode"));
}

/// A valid unit table file (Appendix B tables) for unit `id`.
fn table_file(id: u32) -> Vec<u8> {
    use calibration_fit::table_file;
    let file =
        table_file::UnitTableFile::unfitted(id, northstar_model::UnitCalibration::appendix_b());
    let mut buf = [0u8; table_file::MAX_FILE_LEN];
    let n = table_file::encode(&file, &mut buf).unwrap();
    buf[..n].to_vec()
}

#[test]
fn calibration_upload_packets_reassemble() {
    let table = table_file(1);
    let tpath = tmp("table.cal");
    std::fs::write(&tpath, &table).unwrap();
    let out = tmp("upload.bin");
    let r = ground()
        .args([
            "command",
            "cal-upload",
            tpath.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let bytes = std::fs::read(&out).unwrap();
    let mut up =
        telemetry::CalibrationUpload::<{ calibration_fit::table_file::MAX_FILE_LEN }>::new();
    let mut i = 0;
    let mut committed = None;
    while i < bytes.len() {
        let h = telemetry::ccsds::PrimaryHeader::parse(&bytes[i..]).unwrap();
        let p = &bytes[i..i + h.packet_len()];
        match telemetry::decode_tc(p, telemetry::DEFAULT_TC_APID).unwrap() {
            telemetry::Telecommand::CalUploadBegin(b) => up.begin(&b).unwrap(),
            telemetry::Telecommand::CalUploadChunk(c) => up.chunk(&c).unwrap(),
            telemetry::Telecommand::CalUploadCommit(_) => {
                committed = Some(up.commit().unwrap().to_vec())
            }
            other => panic!("{other:?}"),
        }
        i += p.len();
    }
    assert_eq!(committed.as_deref(), Some(&table[..]));
}

#[test]
fn uploads_the_flight_side_would_reject_are_refused() {
    let good = table_file(7);
    let random: Vec<u8> = (0..650u32).map(|i| (i * 31 % 251) as u8).collect();
    let mut bad_crc = good.clone();
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 1;
    let mut version = good.clone();
    version[4] = 9;
    let cases: [(&str, Vec<u8>, &str); 7] = [
        ("random.bin", random.clone(), "magic"),
        ("cta.csv", b"led,height,x,y\n1,2,3,4\n".to_vec(), "magic"),
        (
            "truncated.cal",
            good[..good.len() / 2].to_vec(),
            "not a unit table",
        ),
        ("crc.cal", bad_crc, "CRC"),
        ("version.cal", version, "version"),
        ("huge.cal", vec![0u8; 100_000], "upload buffer takes 1 to"),
        ("empty.cal", Vec::new(), "upload buffer"),
    ];
    for (name, bytes, needle) in &cases {
        let p = tmp(name);
        std::fs::write(&p, bytes).unwrap();
        let r = ground()
            .args(["command", "cal-upload", p.to_str().unwrap()])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{name}: {e}");
        assert!(
            e.to_lowercase().contains(&needle.to_lowercase()),
            "{name}: {e}"
        );
        assert!(r.stdout.is_empty(), "{name}");
    }
    // --force sends a table that decodes badly, but never one that cannot be encoded.
    let p = tmp("random.bin");
    let r = ground()
        .args(["command", "cal-upload", p.to_str().unwrap(), "--force"])
        .output()
        .unwrap();
    assert!(r.status.success());
    let p = tmp("huge.cal");
    std::fs::write(&p, vec![0u8; 70_000 * telemetry::CAL_CHUNK_LEN]).unwrap();
    let r = ground()
        .args(["command", "cal-upload", p.to_str().unwrap(), "--force"])
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(1));

    // Against a configuration: unit 7 matches no sensor of the bench example (0 and 1).
    let cfg = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../fsw-app/config/bench-2-sensors.toml"
    );
    let t7 = tmp("unit7.cal");
    std::fs::write(&t7, &good).unwrap();
    let r = ground()
        .args([
            "command",
            "cal-upload",
            t7.to_str().unwrap(),
            "--config",
            cfg,
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{e}");
    assert!(
        e.contains("unit id 7 matches no sensor") && e.contains("[0, 1]"),
        "{e}"
    );
    let t1 = tmp("unit1.cal");
    std::fs::write(&t1, table_file(1)).unwrap();
    let r = ground()
        .args([
            "command",
            "cal-upload",
            t1.to_str().unwrap(),
            "--config",
            cfg,
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
}

#[test]
fn set_mode_fault_needs_force() {
    let r = ground()
        .args(["command", "set-mode", "mode=5"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{e}");
    assert!(e.contains("Fault cannot be commanded"), "{e}");
    let r = ground()
        .args(["command", "set-mode", "mode=5", "--force"])
        .output()
        .unwrap();
    assert!(r.status.success());
    let r = ground()
        .args(["command", "set-mode", "mode=2"])
        .output()
        .unwrap();
    assert!(r.status.success());
}

#[test]
fn listen_stops_after_n_packets() {
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = sock.local_addr().unwrap().port();
    drop(sock);
    let url = format!("udp://127.0.0.1:{port}");
    let mut child = ground()
        .args(["listen", &url, "--count", "3", "--timeout-s", "20"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let data = nav_stream(2, None);
    let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    // Split across two datagrams; resend until the listener has bound and stopped (bounded).
    let (first, second) = data.split_at(data.len() / 2);
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none()
        && start.elapsed() < std::time::Duration::from_secs(15)
    {
        let _ = tx.send_to(first, ("127.0.0.1", port));
        let _ = tx.send_to(second, ("127.0.0.1", port));
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = String::from_utf8(out.stdout).unwrap().lines().count();
    assert!(lines >= 3, "{lines}");
}

#[test]
fn export_prints_each_format() {
    for f in ["ccsdspy", "xtce", "mavlink-xml"] {
        let out = ground().args(["export", "--format", f]).output().unwrap();
        assert!(out.status.success());
        assert!(out.stdout.len() > 1000);
    }
    assert!(!ground()
        .args(["export", "--format", "nope"])
        .output()
        .unwrap()
        .status
        .success());
}

#[test]
fn plot_writes_pngs() {
    let path = tmp("plot.bin");
    std::fs::write(&path, nav_stream(20, None)).unwrap();
    let dir = tmp("plots");
    let out = ground()
        .args([
            "plot",
            path.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["nav_position.png", "nav_sigma.png", "health_bias.png"] {
        let bytes = std::fs::read(dir.join(f)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f}");
    }
}

#[test]
fn from_dump_rebuilds_the_table_of_a_unit() {
    let mut f = CcsdsFramer::new();
    let mut s = Vec::new();
    let mut b = [0u8; MAX_PACKET_LEN];
    let (t0, t1) = (table_file(0), table_file(1));
    for (k, t) in [&t0, &t1].into_iter().enumerate() {
        for c in telemetry::calibration::dump_chunks(t, k as u8, k as u64 * 1_000_000) {
            let n = f
                .frame_tm(&TmMessage::from(c), Cuc::from_us(0), &mut b)
                .unwrap();
            s.extend_from_slice(&b[..n]);
        }
    }
    let tm = tmp("dump.bin");
    std::fs::write(&tm, &s).unwrap();
    let out = tmp("rebuilt.cal");
    let (tm, out_s) = (tm.to_str().unwrap(), out.to_str().unwrap());
    let r = ground()
        .args(["calibrate", "from-dump", tm, "--out", out_s])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{e}");
    assert!(e.contains("unit ids 0, 1"), "{e}");
    let r = ground()
        .args([
            "calibrate",
            "from-dump",
            tm,
            "--out",
            out_s,
            "--unit-id",
            "1",
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(std::fs::read(&out).unwrap(), t1);
}

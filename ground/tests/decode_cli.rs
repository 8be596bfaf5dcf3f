//! `ground decode` / `listen` as a user meets them: framing detected when not given, a file
//! that decodes to nothing is a failure, an `--apid` no packet can have is refused, and
//! `listen --record` keeps the raw bytes.

use std::process::{Command, Stdio};

use telemetry::{CcsdsFramer, Cuc, MavlinkFramer, NavSolution, TmMessage, MAX_PACKET_LEN};

fn ground() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ground"))
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ground-decode-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn nav(i: u64) -> TmMessage {
    NavSolution {
        time_us: i * 200_000,
        ..Default::default()
    }
    .into()
}

fn mavlink(n: u64) -> Vec<u8> {
    let mut f = MavlinkFramer::default();
    let mut b = [0u8; MAX_PACKET_LEN];
    let mut s = Vec::new();
    for i in 0..n {
        let k = f.frame(&nav(i), &mut b).unwrap();
        s.extend_from_slice(&b[..k]);
    }
    s
}

fn ccsds(n: u64) -> Vec<u8> {
    let mut f = CcsdsFramer::new();
    let mut b = [0u8; MAX_PACKET_LEN];
    let mut s = Vec::new();
    for i in 0..n {
        let k = f
            .frame_tm(&nav(i), Cuc::from_us(i * 200_000), &mut b)
            .unwrap();
        s.extend_from_slice(&b[..k]);
    }
    s
}

#[test]
fn mavlink_is_detected_without_framing() {
    let p = tmp("mav.bin");
    std::fs::write(&p, mavlink(6)).unwrap();
    let o = ground()
        .args(["decode", p.to_str().unwrap()])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    assert!(e.contains("framing: MAVLink (detected"), "{e}");
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 6);
}

#[test]
fn nothing_decoded_is_a_failure_that_says_so() {
    let p = tmp("junk.bin");
    std::fs::write(&p, b"this is not telemetry at all, only text\n".repeat(50)).unwrap();
    for framing in ["ccsds", "mavlink"] {
        let o = ground()
            .args(["decode", p.to_str().unwrap(), "--framing", framing])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(e.contains("no packets decoded from 2000 bytes"), "{e}");
    }
    // An empty input too.
    let empty = tmp("empty.bin");
    std::fs::write(&empty, b"").unwrap();
    let o = ground()
        .args(["decode", empty.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn an_apid_filter_must_be_able_to_match() {
    let p = tmp("nav.bin");
    std::fs::write(&p, ccsds(4)).unwrap();
    // Not in the catalog: a usage error naming the catalog's APIDs.
    let o = ground()
        .args(["decode", p.to_str().unwrap(), "--apid", "0x1FF"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("0x101 NavSolution"), "{e}");
    // In the catalog but absent from the file: a failure.
    let o = ground()
        .args(["decode", p.to_str().unwrap(), "--apid", "0x103"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("none of the 4 packets has APID 0x103"), "{e}");
}

#[test]
fn a_concatenated_file_reports_a_reset_not_a_loss() {
    let mut s = ccsds(30);
    s.extend(ccsds(30));
    let p = tmp("two-runs.bin");
    std::fs::write(&p, &s).unwrap();
    let o = ground()
        .args(["decode", p.to_str().unwrap(), "--strict"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    assert!(e.contains("gaps: 0 (0 packets missing)"), "{e}");
    assert!(e.contains("counter resets: 1"), "{e}");
    assert!(e.contains("restarted from 29 at 0"), "{e}");
}

#[test]
fn listen_records_the_raw_datagrams() {
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = sock.local_addr().unwrap().port();
    drop(sock);
    let rec = tmp("record.bin");
    let url = format!("udp://127.0.0.1:{port}");
    let mut child = ground()
        .args(["listen", &url, "--count", "4", "--timeout-s", "20"])
        .args(["--record", rec.to_str().unwrap(), "--out", "/dev/null"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let data = mavlink(4);
    let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    // Resend until the listener has bound and stopped (bounded); garbage datagrams too.
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none()
        && start.elapsed() < std::time::Duration::from_secs(15)
    {
        let _ = tx.send_to(b"noise", ("127.0.0.1", port));
        let _ = tx.send_to(&data, ("127.0.0.1", port));
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{e}");
    assert!(e.contains("MAVLink (detected"), "{e}");
    let bytes = std::fs::read(&rec).unwrap();
    // Whole datagrams, as received: noise and frames alternate.
    assert!(bytes.len() >= 5 + data.len(), "{}", bytes.len());
    let at = bytes
        .windows(data.len())
        .position(|w| w == data)
        .expect("frames kept");
    assert!(at == 5 || bytes[..at].ends_with(b"noise"), "{at}");
}

#[test]
fn codes_are_named_in_json_csv_and_the_command_list() {
    let mut f = CcsdsFramer::new();
    let mut b = [0u8; MAX_PACKET_LEN];
    let ev: TmMessage = telemetry::Event {
        time_us: 1,
        arg: [0, 0],
        code: 0x105,
        severity: 1,
    }
    .into();
    let n = f.frame_tm(&ev, Cuc::from_us(1), &mut b).unwrap();
    let p = tmp("event.bin");
    std::fs::write(&p, &b[..n]).unwrap();
    let o = ground()
        .args(["decode", p.to_str().unwrap()])
        .output()
        .unwrap();
    let line = String::from_utf8(o.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    assert_eq!(v["fields"]["code"], 0x105);
    assert_eq!(v["names"]["code"], "health.SensorSilent");
    assert_eq!(v["names"]["severity"], "Warning");
    let o = ground()
        .args([
            "decode",
            p.to_str().unwrap(),
            "--format",
            "csv",
            "--apid",
            "0x106",
        ])
        .output()
        .unwrap();
    let csv = String::from_utf8(o.stdout).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert!(
        rows[0].ends_with("code,severity,code_name,severity_name"),
        "{csv}"
    );
    assert!(
        rows[1].ends_with("261,1,health.SensorSilent,Warning"),
        "{csv}"
    );
    let list =
        String::from_utf8(ground().args(["command", "list"]).output().unwrap().stdout).unwrap();
    assert!(
        list.contains("mode=Init|Acquire|Track|Coast|Lost|Fault"),
        "{list}"
    );
    assert!(!list.contains("crate::codes"), "{list}");
    // A mode by name encodes as its code.
    let by_name = ground()
        .args(["command", "set-mode", "mode=Track"])
        .output()
        .unwrap();
    let by_code = ground()
        .args(["command", "set-mode", "mode=2"])
        .output()
        .unwrap();
    assert!(by_name.status.success());
    assert_eq!(by_name.stdout, by_code.stdout);
}

#[test]
fn parquet_files_read_back_row_for_row() {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::RowAccessor;
    let mut s = ccsds(70_000);
    // A telecommand in the stream goes to its own table.
    let mut b = [0u8; MAX_PACKET_LEN];
    let tc: telemetry::Telecommand = telemetry::tc::Noop {}.into();
    let n = telemetry::encode_tc(&tc, telemetry::DEFAULT_TC_APID, 3, &mut b).unwrap();
    s.extend_from_slice(&b[..n]);
    let input = tmp("pq.bin");
    std::fs::write(&input, &s).unwrap();
    let dir = tmp("pq");
    let o = ground()
        .args([
            "decode",
            input.to_str().unwrap(),
            "--format",
            "parquet",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r =
        SerializedFileReader::new(std::fs::File::open(dir.join("NavSolution.parquet")).unwrap())
            .unwrap();
    let meta = r.metadata();
    assert_eq!(meta.file_metadata().num_rows(), 70_000);
    // More rows than one row group.
    assert!(meta.num_row_groups() >= 2);
    let schema = meta.file_metadata().schema_descr();
    let names: Vec<&str> = schema.columns().iter().map(|c| c.name()).collect();
    assert_eq!(
        &names[..5],
        ["offset", "seq", "time_s", "time_us", "position_m[0]"]
    );
    for (i, row) in r.get_row_iter(None).unwrap().enumerate().step_by(9_999) {
        let row = row.unwrap();
        let i = i as u64;
        assert_eq!(
            row.get_long(0).unwrap() as u64,
            i * (s.len() as u64 - n as u64) / 70_000
        );
        assert_eq!(u64::from(row.get_ushort(1).unwrap()), i % 16384);
        assert_eq!(row.get_ulong(3).unwrap(), i * 200_000);
        assert!((row.get_double(2).unwrap() - i as f64 * 0.2).abs() < 1e-4);
    }
    let t =
        SerializedFileReader::new(std::fs::File::open(dir.join("Telecommand.parquet")).unwrap())
            .unwrap();
    let row = t.get_row_iter(None).unwrap().next().unwrap().unwrap();
    assert_eq!(row.get_ushort(1).unwrap(), 3);
    assert_eq!(row.get_string(3).unwrap(), "Noop");
    assert_eq!(row.get_string(4).unwrap(), "accepted");
    // Without --out the format is refused as a usage error.
    let o = ground()
        .args(["decode", input.to_str().unwrap(), "--format", "parquet"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

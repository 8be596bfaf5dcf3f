//! The run loop with trivial stand-ins for the flight software, the emulator and the
//! decoder: determinism, geometry end to end, fault edges and detection, outputs,
//! campaigns and shards.

use sil::observe::*;
use sil::run::*;
use sil::scenario::Scenario;
use sil::truth::BeaconInView;
use std::path::PathBuf;

fn load(name: &str) -> Scenario {
    Scenario::from_file(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml")),
    )
    .unwrap()
}

/// Sends every beacon's N-frame position each tick: `0xAA, n, (freq, x, y, z as f64 LE)*`.
struct EchoSensor {
    off: bool,
    silent: bool,
    frame: Vec<u8>,
}

impl EmulatedSensor for EchoSensor {
    fn step(&mut self, _now_us: u64, beacons: &[BeaconInView], port: &mut SimSerialPort) {
        if self.off || self.silent {
            return;
        }
        self.frame.clear();
        self.frame.push(0xAA);
        self.frame.push(beacons.len() as u8);
        for b in beacons {
            self.frame.push(b.frequency.index());
            for k in 0..3 {
                self.frame
                    .extend_from_slice(&b.position_n_m[k].to_le_bytes());
            }
        }
        port.sensor_write(&self.frame);
    }
    fn inject(&mut self, _now_us: u64, fault: SensorFault) {
        // The stand-in keeps a fault on for good (the tests look at detection only).
        match fault {
            SensorFault::PowerCycle { .. } => self.off = true,
            SensorFault::Silent { .. } => self.silent = true,
            _ => {}
        }
    }
}

/// Averages beacon positions back into X_r (exact for a non-rotating target), raises a
/// silent event after 0.5 s without bytes. Telemetry: `b'N', t_us, pos[3], vel[3]` and
/// `b'E', t_us, sensor`.
struct MeanFlight {
    setup: FlightSetup,
    nav_every_us: u64,
    last_bytes_us: Vec<u64>,
    silent_flagged: Vec<bool>,
    buf: Vec<u8>,
    last: Option<(u64, [f64; 3])>,
}

impl FlightUnderTest for MeanFlight {
    fn step(&mut self, now_us: u64, ports: &mut [SimSerialPort], tm: &mut Vec<u8>) {
        let mut sum = [0.0; 3];
        let mut count = 0.0;
        for (i, port) in ports.iter_mut().enumerate() {
            let mut chunk = [0u8; 512];
            loop {
                let n = port.read(&mut chunk);
                if n == 0 {
                    break;
                }
                self.buf.extend_from_slice(&chunk[..n]);
            }
            if !self.buf.is_empty() {
                self.last_bytes_us[i] = now_us;
                self.silent_flagged[i] = false;
            } else if now_us - self.last_bytes_us[i] > 500_000 && !self.silent_flagged[i] {
                self.silent_flagged[i] = true;
                tm.push(b'E');
                tm.extend_from_slice(&now_us.to_le_bytes());
                tm.push(self.setup.sensors[i].id);
            }
            let s = &self.setup.sensors[i];
            let mut k = 0;
            while k + 2 <= self.buf.len() {
                let n = self.buf[k + 1] as usize;
                for b in 0..n {
                    let o = k + 2 + b * 25;
                    let f = self.buf[o];
                    let p: Vec<f64> = (0..3)
                        .map(|j| {
                            f64::from_le_bytes(
                                self.buf[o + 1 + 8 * j..o + 9 + 8 * j].try_into().unwrap(),
                            )
                        })
                        .collect();
                    let r = self
                        .setup
                        .beacons
                        .iter()
                        .find(|b| b.0.index() == f)
                        .unwrap()
                        .1;
                    // A_d = identity in these scenarios.
                    for j in 0..3 {
                        sum[j] += p[j] + s.position_m[j] - r[j];
                    }
                    count += 1.0;
                }
                k += 2 + n * 25;
            }
            self.buf.clear();
        }
        if now_us.is_multiple_of(self.nav_every_us) && count > 0.0 {
            let pos = sum.map(|v| v / count);
            let vel = match self.last {
                Some((t0, p0)) => {
                    [0, 1, 2].map(|j| (pos[j] - p0[j]) / ((now_us - t0) as f64 * 1e-6))
                }
                None => [0.0; 3],
            };
            self.last = Some((now_us, pos));
            tm.push(b'N');
            tm.extend_from_slice(&now_us.to_le_bytes());
            for v in pos.iter().chain(vel.iter()) {
                tm.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
}

struct TestDecoder;

impl TelemetryDecoder for TestDecoder {
    fn decode(&mut self, bytes: &[u8], out: &mut Vec<Observation>) {
        let f = |b: &[u8]| f64::from_le_bytes(b.try_into().unwrap());
        let mut k = 0;
        while k < bytes.len() {
            let t_us = u64::from_le_bytes(bytes[k + 1..k + 9].try_into().unwrap());
            match bytes[k] {
                b'N' => {
                    let v: Vec<f64> = (0..6)
                        .map(|j| f(&bytes[k + 9 + 8 * j..k + 17 + 8 * j]))
                        .collect();
                    let cov = Some([[1e-6, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]]);
                    out.push(Observation::Nav(NavSample {
                        t_us,
                        position_m: [v[0], v[1], v[2]],
                        velocity_m_s: [v[3], v[4], v[5]],
                        attitude_mrp: [0.0; 3],
                        rate_rad_s: [0.0; 3],
                        position_cov_m2: cov,
                        velocity_cov_m2_s2: None,
                        attitude_cov_rad2: None,
                        rate_cov_rad2_s2: None,
                    }));
                    k += 9 + 48;
                }
                _ => {
                    out.push(Observation::Event(EventSample {
                        t_us,
                        sensor: Some(bytes[k + 9]),
                        kind: EventKind::SensorSilent,
                    }));
                    k += 10;
                }
            }
        }
    }
}

struct TestBackend;

impl SilBackend for TestBackend {
    type Flight = MeanFlight;
    type Sensor = EchoSensor;
    type Decoder = TestDecoder;
    fn flight(&self, setup: &FlightSetup, _framing: Framing) -> Result<MeanFlight, SilError> {
        Ok(MeanFlight {
            setup: setup.clone(),
            nav_every_us: (1e6 / setup.rates.nav_rate_hz) as u64,
            last_bytes_us: vec![0; setup.sensors.len()],
            silent_flagged: vec![false; setup.sensors.len()],
            buf: Vec::new(),
            last: None,
        })
    }
    fn sensor(&self, _setup: &SensorSetup, _seed: u64) -> Result<EchoSensor, SilError> {
        Ok(EchoSensor {
            off: false,
            silent: false,
            frame: Vec::new(),
        })
    }
    fn decoder(&self, _framing: Framing) -> TestDecoder {
        TestDecoder
    }
}

fn short(mut s: Scenario, duration_s: f64) -> Scenario {
    s.duration_s = duration_s;
    s.faults.retain(|f| f.start_s() <= duration_s);
    s
}

#[test]
fn perfect_flight_has_zero_position_error_and_passes() {
    let s = short(load("case-study"), 300.0);
    let out = run_scenario_with(&TestBackend, &s, 1, Framing::Ccsds).unwrap();
    let r = &out.report;
    // 5 Hz for 300 s minus the 5 s settle; the first sample has no velocity yet.
    assert!(
        r.nav_samples >= 1470 && r.nav_samples <= 1476,
        "{}",
        r.nav_samples
    );
    assert!(
        r.overall.position_m.max < 1e-12,
        "{}",
        r.overall.position_m.max
    );
    // The finite-difference velocity is exact on the linear recession.
    assert!(
        r.overall.velocity_m_s.max < 1e-9,
        "{}",
        r.overall.velocity_m_s.max
    );
    assert_eq!(r.overall.position_m.containment_3sigma(), 1.0);
    assert!(r.requirement.pass);
    // Truth is sampled at the nav rate.
    assert_eq!(out.truth.len(), 1501);
    // All samples fall in the first bands (up to 60 in).
    let counted: u64 = r.bands.iter().map(|b| b.position_m.count).sum();
    assert_eq!(counted, r.nav_samples);
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let s = short(load("docking"), 30.0);
    let a = run_scenario_with(&TestBackend, &s, 7, Framing::Ccsds).unwrap();
    let b = run_scenario_with(&TestBackend, &s, 7, Framing::Ccsds).unwrap();
    let c = run_scenario_with(&TestBackend, &s, 8, Framing::Ccsds).unwrap();
    assert!(!a.telemetry.is_empty());
    assert_eq!(a.telemetry, b.telemetry);
    // NaN fields (no data) compare unequal; the JSON form is what must match.
    assert_eq!(
        serde_json::to_string(&a.report).unwrap(),
        serde_json::to_string(&b.report).unwrap()
    );
    // The docking scenario disperses the initial position per seed.
    assert_ne!(a.telemetry, c.telemetry);
}

#[test]
fn silent_sensor_is_detected_and_reported() {
    let s = short(load("dropouts"), 240.0);
    let out = run_scenario_with(&TestBackend, &s, 3, Framing::Mavlink).unwrap();
    let silent = out
        .report
        .faults
        .iter()
        .find(|f| f.kind == "silent")
        .unwrap();
    assert_eq!(silent.start_s, 180.0);
    assert_eq!(silent.end_s, Some(210.0));
    let d = silent.detection_delay_s.unwrap();
    // The stand-in flags silence after 0.5 s without bytes, checked every 20 ms tick.
    assert!((0.48..=0.54).contains(&d), "{d}");
    // The beacon dropout of sensor 1 (90-105 s) empties its frames but it still talks.
    assert!(out.report.events.iter().all(|e| e.sensor == Some(0)));
    // Dropping sensor 1's beacons leaves the mean of sensor 0's: still exact.
    assert!(out.report.overall.position_m.max < 1e-12);
}

#[test]
fn serial_link_delivers_at_the_baud_rate() {
    // 9600 baud, 20 ms ticks: 19.2 bytes per tick.
    let mut p = SimSerialPort::new(9600, 20_000);
    p.sensor_write(&[7u8; 100]);
    let mut buf = [0u8; 100];
    assert_eq!(p.read(&mut buf), 19);
    assert_eq!(p.read(&mut buf), 0);
    assert_eq!(p.pending_to_app(), 81);
    p.write(b"cfg");
    let mut cmd = [0u8; 8];
    assert_eq!(p.sensor_read(&mut cmd), 3);
    assert_eq!(&cmd[..3], b"cfg");
}

#[test]
fn fault_schedule_is_sorted_and_carries_durations() {
    let s = load("power-cycles");
    let sched = fault_schedule(&s);
    assert!(sched.windows(2).all(|w| w[0].0 <= w[1].0));
    assert_eq!(
        sched[0],
        (60_000_000, 0, SensorFault::PowerCycle { off_us: 1_000_000 })
    );
}

#[test]
fn outputs_are_written_and_report_round_trips() {
    let s = short(load("case-study"), 20.0);
    let out = run_scenario_with(&TestBackend, &s, 1, Framing::Ccsds).unwrap();
    let dir = std::env::temp_dir().join(format!("sil-out-{}", std::process::id()));
    let files = sil::write_run(&dir, &s, &out).unwrap();
    for name in [
        "telemetry.bin",
        "truth.csv",
        "telemetry.csv",
        "report.json",
        "position_time.png",
        "attitude_transient.png",
    ] {
        assert!(files.iter().any(|f| f.ends_with(name)), "{name}");
    }
    let png = std::fs::read(dir.join("position_time.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let json = std::fs::read_to_string(dir.join("report.json")).unwrap();
    let back: sil::RunReport = serde_json::from_str(&json).unwrap();
    assert_eq!(back.nav_samples, out.report.nav_samples);
    let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    assert_eq!(truth.lines().count(), 1 + 101);
}

#[test]
fn shards_merge_to_the_whole_campaign() {
    let s = short(load("docking"), 12.0);
    let all: Vec<u64> = sil::shard_seeds(100, 6, 0, 1);
    assert_eq!(all, vec![100, 101, 102, 103, 104, 105]);
    let whole = sil::run_campaign(&TestBackend, &s, &all, Framing::Ccsds, &|_, _| {}).unwrap();
    let parts: Vec<_> = (0..3)
        .map(|i| {
            let seeds = sil::shard_seeds(100, 6, i, 3);
            assert_eq!(seeds.len(), 2);
            sil::run_campaign(&TestBackend, &s, &seeds, Framing::Ccsds, &|_, _| {}).unwrap()
        })
        .collect();
    let merged = sil::CampaignReport::merge(&parts).unwrap();
    assert_eq!(merged.runs, whole.runs);
    assert_eq!(merged.runs.len(), 6);
    assert_eq!(merged.position_m.count, whole.position_m.count);
    // Merging is independent of order.
    let rev: Vec<_> = parts.iter().rev().cloned().collect();
    assert_eq!(sil::CampaignReport::merge(&rev).unwrap().runs, merged.runs);
}

//! The Northstar driver against the emulated sensor, in memory and over a real
//! pseudo-terminal pair: configure, stream, lose packets, power-cycle, recover.

use nalgebra::Vector3;
use nav_types::{FrequencyId, SensitivityLevel, SensorId};
use northstar_driver::config::SensorConfig;
use northstar_driver::protocol::Sensitivity;
use northstar_driver::{
    timing, Driver, DriverEvent, DriverOutput, DriverState, Report, RestartCause,
};
use northstar_emulator::pipe::PipeEnd;
use northstar_emulator::{
    BeaconInView, Emulator, EmulatorConfig, Fault, PowerCycleBias, ScheduledFault,
};
use northstar_model::{forward_m, noise, LedEmitter, RawXyi, UnitCalibration};

const STEP_US: u64 = 5_000; // the SIL's 200 Hz step

fn ids(n: u8) -> Vec<FrequencyId> {
    (0..n).map(|i| FrequencyId::new(i).unwrap()).collect()
}

/// Five beacons 0.3 m above the sensor on a cross, LED powers set so each reads about
/// `intensity` at level 1 (the case study's constant 5000, section VI.B).
fn scene(intensity: f64) -> Vec<BeaconInView> {
    let cal = UnitCalibration::appendix_b();
    let t = cal.table(SensitivityLevel::L1);
    let offsets = [
        (0.0, 0.0),
        (-0.06, 0.0),
        (0.06, 0.0),
        (0.0, 0.06),
        (0.0, -0.06),
    ];
    offsets
        .iter()
        .enumerate()
        .map(|(k, &(x, y))| {
            let p = Vector3::new(x, y, 0.3);
            let unit = forward_m(t, &p, &LedEmitter::facing_sensor(1.0)).unwrap();
            BeaconInView {
                frequency: FrequencyId::new(k as u8).unwrap(),
                position_n_m: p,
                led: LedEmitter::facing_sensor(intensity / unit.i),
            }
        })
        .collect()
}

struct Rig {
    emu: Emulator,
    port: PipeEnd,
    driver: Driver,
    now_us: u64,
    reports: Vec<Report>,
    events: Vec<(u64, DriverEvent)>,
}

impl Rig {
    fn new(cfg: SensorConfig, emu_cfg: EmulatorConfig) -> Self {
        let emu = Emulator::new(emu_cfg).unwrap();
        let port = emu.host_port();
        Self {
            emu,
            port,
            driver: Driver::new(SensorId(1), cfg).unwrap(),
            now_us: 0,
            reports: Vec::new(),
            events: Vec::new(),
        }
    }

    fn run_until(&mut self, t_us: u64, beacons: &[BeaconInView]) {
        while self.now_us < t_us {
            self.now_us += STEP_US;
            self.emu.step(self.now_us, beacons);
            let mut outs = Vec::new();
            self.driver
                .poll(&mut self.port, self.now_us, &mut |o| outs.push(o));
            for o in outs {
                match o {
                    DriverOutput::Report(r) => self.reports.push(r),
                    DriverOutput::Event(e) => {
                        if let DriverEvent::SetPortBaud { baud } = e {
                            self.port.set_baud(baud);
                        }
                        self.events.push((self.now_us, e));
                    }
                }
            }
        }
    }

    fn has(&self, e: DriverEvent) -> bool {
        self.events.iter().any(|(_, x)| *x == e)
    }

    fn first(&self, e: DriverEvent) -> Option<u64> {
        self.events.iter().find(|(_, x)| *x == e).map(|(t, _)| *t)
    }
}

fn flight_cfg() -> SensorConfig {
    SensorConfig::flight(&ids(5)).unwrap()
}

/// Mean of X, Y, I of beacon `k` over reports.
fn mean_xyi(reports: &[&Report], k: usize) -> [f64; 3] {
    let n = reports.len() as f64;
    let mut m = [0.0; 3];
    for r in reports {
        let b = &r.measurements[k];
        m[0] += b.x_raw as f64 / n;
        m[1] += b.y_raw as f64 / n;
        m[2] += b.intensity_raw as f64 / n;
    }
    m
}

#[test]
fn configures_from_power_on_and_streams_at_the_timing_law_rate() {
    let beacons = scene(5000.0);
    let mut rig = Rig::new(flight_cfg(), EmulatorConfig::appendix_b(7));
    rig.run_until(3_000_000, &beacons);
    let configured = rig.first(DriverEvent::Configured).expect("configured");
    assert_eq!(rig.driver.state(), DriverState::Streaming);
    // Every Table XI setting arrived and was verified.
    let s = rig.emu.settings();
    assert_eq!(s.baud, 115_200);
    assert_eq!(s.sensitivity, Sensitivity::Fixed(SensitivityLevel::L1));
    assert_eq!(s.samples, 4500);
    assert_eq!(s.intensity_scale, 10);
    assert!(!s.autocalibration && s.continuous);
    assert_eq!(s.beacons, ids(5));
    assert_eq!(rig.port.baud(), 115_200);
    assert!(rig.has(DriverEvent::Firmware { revision: 205 }));
    // The first probe at 115200 fails (the sensor powers on at 1200): one timeout.
    assert!(rig.driver.counters().timeouts >= 1);

    // 10 s of streaming: 6.0 Hz (section IV.C) within one report.
    let before = rig.reports.len();
    assert!(configured < 3_000_000);
    rig.run_until(13_000_000, &beacons);
    let n = rig.reports.len() - before;
    let want = 10_000_000.0 / timing::cycle_period_us(5, 4500) as f64;
    assert!((n as f64 - want).abs() <= 1.5, "{n} reports vs {want}");
    let c = rig.driver.counters();
    assert_eq!(c.reports_lost, 0);
    assert_eq!(c.bad_crc, 0);

    // Each beacon's mean matches the forward model within 4 sigma of the sample mean
    // (noise of eq 5.8 at the mean).
    let cal = UnitCalibration::appendix_b();
    let t = cal.table(SensitivityLevel::L1);
    let recent: Vec<&Report> = rig.reports.iter().skip(5).collect();
    for (k, b) in beacons.iter().enumerate() {
        let truth = forward_m(t, &b.position_n_m, &b.led).unwrap();
        let m = mean_xyi(&recent, k);
        let r = noise::xyi_covariance_raw(SensitivityLevel::L1, &truth);
        let sn = (recent.len() as f64).sqrt();
        for (j, (got, want)) in m.iter().zip([truth.x, truth.y, truth.i]).enumerate() {
            let sigma = r[(j, j)].sqrt() / sn + 0.5; // + quantisation
            assert!(
                (got - want).abs() < 4.0 * sigma,
                "beacon {k} axis {j}: {got} vs {want}"
            );
        }
        for rep in &recent {
            assert_eq!(rep.measurements[k].sensitivity, SensitivityLevel::L1);
            assert_eq!(rep.measurements[k].sensor, SensorId(1));
        }
    }
    // Arrival times follow the cycle.
    let dt = recent[10].measurements[0].arrival_us - recent[9].measurements[0].arrival_us;
    assert!(
        dt.abs_diff(timing::cycle_period_us(5, 4500)) <= STEP_US,
        "{dt}"
    );
}

#[test]
fn lost_and_corrupted_reports_are_counted_exactly() {
    let beacons = scene(5000.0);
    let mut emu_cfg = EmulatorConfig::appendix_b(11);
    emu_cfg.faults = vec![
        ScheduledFault {
            at_us: 4_000_000,
            fault: Fault::LoseReports { count: 3 },
        },
        ScheduledFault {
            at_us: 6_000_000,
            fault: Fault::CorruptBytes { count: 2 },
        },
        ScheduledFault {
            at_us: 8_000_000,
            fault: Fault::TruncateFrames {
                count: 1,
                keep_bytes: 20,
            },
        },
    ];
    let mut rig = Rig::new(flight_cfg(), emu_cfg);
    rig.run_until(11_000_000, &beacons);
    let c = rig.driver.counters();
    let st = rig.emu.stats();
    assert_eq!(st.dropped_fault, 3);
    assert!(rig.has(DriverEvent::ReportsLost { count: 3 }));
    // Two corrupted bytes break at most two frames and at least one; a truncated frame
    // one more. Every report the emulator measured is either delivered or counted lost.
    assert!(
        c.bad_crc + c.bad_length + c.unknown_type + c.oversize >= 1,
        "{c:?}"
    );
    assert!(c.bytes_skipped > 0);
    let first_seq = rig.reports[0].seq as u64;
    let last_seq = rig.reports.last().unwrap().seq as u64;
    assert_eq!(
        c.reports as u64 + c.reports_lost as u64,
        last_seq - first_seq + 1
    );
    // Ground truth: lost = dropped by the fault + frames broken on the wire (one report
    // may still be in flight at the end).
    let undelivered = st.dropped_fault + st.reports_sent - c.reports as u64;
    assert!(undelivered >= c.reports_lost as u64 && undelivered <= c.reports_lost as u64 + 1);
    // Three reports dropped by the fault, one corrupted and one truncated on the wire.
    const INJECTED_LOSSES: u32 = 3 + 1 + 1;
    assert!(c.reports_lost >= INJECTED_LOSSES, "{c:?}");
}

#[test]
fn power_cycle_is_detected_reconfigured_and_the_shift_is_ground_truth() {
    let beacons = scene(5000.0);
    let mut emu_cfg = EmulatorConfig::appendix_b(23);
    emu_cfg.faults = vec![ScheduledFault {
        at_us: 8_000_000,
        fault: Fault::PowerCycle { off_us: 400_000 },
    }];
    let mut rig = Rig::new(flight_cfg(), emu_cfg);
    rig.run_until(7_900_000, &beacons);
    assert_eq!(rig.emu.current_bias(), PowerCycleBias::ZERO);
    let before: Vec<Report> = rig.reports.clone();
    rig.run_until(20_000_000, &beacons);
    // The driver at 115200 sees only junk from the 1200 baud banner: silence, then the
    // sensor answers only at 1200 (configuration lost), then it is configured again.
    let silent = rig.first(DriverEvent::Silent).expect("silent");
    let restarted = rig
        .first(DriverEvent::Restarted {
            cause: RestartCause::ConfigLost,
        })
        .expect("restart");
    assert!(silent > 8_000_000 && restarted > silent);
    let configured: Vec<u64> = rig
        .events
        .iter()
        .filter(|(_, e)| *e == DriverEvent::Configured)
        .map(|(t, _)| *t)
        .collect();
    assert_eq!(configured.len(), 2);
    assert!(configured[1] > restarted);
    assert_eq!(rig.driver.state(), DriverState::Streaming);
    assert_eq!(rig.emu.settings().baud, 115_200);
    assert_eq!(rig.driver.counters().restarts, 1);
    // The sequence restarted at 0 after the restart, not counted as lost.
    let after: Vec<&Report> = rig
        .reports
        .iter()
        .filter(|r| r.measurements[0].arrival_us > configured[1])
        .collect();
    assert!(after.len() > 40);
    assert!(after[0].seq < 3);
    // The whole field shifted by the (ground-truth) bias drawn from eq 5.9.
    let bias = rig.emu.current_bias();
    assert_ne!(bias, PowerCycleBias::ZERO);
    let pre: Vec<&Report> = before.iter().skip(5).collect();
    for k in 0..5 {
        let a = mean_xyi(&pre, k);
        let b = mean_xyi(&after, k);
        let r = noise::xyi_covariance_raw(
            SensitivityLevel::L1,
            &RawXyi {
                x: a[0],
                y: a[1],
                i: a[2],
            },
        );
        let sd = (r[(0, 0)] / pre.len() as f64 + r[(0, 0)] / after.len() as f64).sqrt() + 0.5;
        assert!(((b[0] - a[0]) - bias.x_raw).abs() < 4.0 * sd, "x shift {k}");
        let sd = (r[(1, 1)] / pre.len() as f64 + r[(1, 1)] / after.len() as f64).sqrt() + 0.5;
        assert!(((b[1] - a[1]) - bias.y_raw).abs() < 4.0 * sd, "y shift {k}");
    }
}

#[test]
fn slow_link_cannot_carry_six_hz_and_banner_reveals_restart() {
    let beacons = scene(5000.0);
    let mut cfg = flight_cfg();
    cfg.baud = 1200;
    let mut emu_cfg = EmulatorConfig::appendix_b(5);
    emu_cfg.faults = vec![ScheduledFault {
        at_us: 15_000_000,
        fault: Fault::PowerCycle { off_us: 200_000 },
    }];
    let mut rig = Rig::new(cfg, emu_cfg);
    rig.run_until(14_000_000, &beacons);
    let t0 = rig.first(DriverEvent::Configured).unwrap();
    let n = rig
        .reports
        .iter()
        .filter(|r| r.measurements[0].arrival_us > t0 + 1_000_000)
        .count();
    // 49 bytes at 1200 baud = 408 ms > 167 ms cycle: every third report gets out.
    let interval = timing::delivered_report_interval_us(5, 4500, 1200) as f64;
    let secs = (14_000_000 - t0 - 1_000_000) as f64;
    assert!((n as f64 - secs / interval).abs() <= 1.5, "{n}");
    assert!(rig.emu.stats().dropped_line_busy > 0);
    assert!(rig.has(DriverEvent::ReportsLost { count: 2 }));
    rig.run_until(25_000_000, &beacons);
    // At 1200 baud the banner arrives intact.
    assert!(rig.has(DriverEvent::Restarted {
        cause: RestartCause::Banner
    }));
    assert_eq!(rig.driver.state(), DriverState::Streaming);
}

#[test]
fn silence_then_recovery_without_restart() {
    let beacons = scene(5000.0);
    let mut emu_cfg = EmulatorConfig::appendix_b(3);
    emu_cfg.faults = vec![ScheduledFault {
        at_us: 5_000_000,
        fault: Fault::Silent {
            duration_us: 2_000_000,
        },
    }];
    let mut rig = Rig::new(flight_cfg(), emu_cfg);
    rig.run_until(12_000_000, &beacons);
    let s = rig.first(DriverEvent::Silent).unwrap();
    let r = rig.first(DriverEvent::Recovered).unwrap();
    assert!(s > 5_000_000 && s < 6_500_000 && r > 7_000_000, "{s} {r}");
    assert_eq!(rig.driver.counters().restarts, 0);
    assert_eq!(rig.driver.state(), DriverState::Streaming);
}

#[test]
fn auto_mode_leaves_saturation_and_runtime_sensitivity_is_obeyed() {
    let beacons = scene(5000.0);
    let mut cfg = flight_cfg();
    cfg.sensitivity = Sensitivity::Auto;
    let mut emu_cfg = EmulatorConfig::appendix_b(9);
    emu_cfg.faults = vec![ScheduledFault {
        at_us: 5_000_000,
        fault: Fault::Bright {
            gain: 4.0,
            duration_us: 4_000_000,
        },
    }];
    let mut rig = Rig::new(cfg, emu_cfg);
    rig.run_until(8_500_000, &beacons);
    // 4 x 5000 = 20000 saturates levels 1-2 (section V.A.3): auto moves to level 3+.
    let last = rig.reports.last().unwrap();
    assert!(
        last.measurements[0].sensitivity >= SensitivityLevel::L3,
        "{last:?}"
    );
    assert!(rig.emu.stats().saturated_readings > 0);
    // Dimmer beacons afterwards: auto climbs back to the most sensitive level (its rule
    // keeps the brightest beacon under half of the level's saturation).
    let dim = scene(2000.0);
    rig.run_until(14_000_000, &dim);
    assert_eq!(
        rig.reports.last().unwrap().measurements[0].sensitivity,
        SensitivityLevel::L1
    );
    assert!(rig.emu.stats().auto_level_switches >= 4);
    // The health monitor commands a fixed level at runtime.
    rig.driver
        .set_sensitivity(Sensitivity::Fixed(SensitivityLevel::L2))
        .unwrap();
    rig.run_until(16_000_000, &beacons);
    assert_eq!(
        rig.emu.settings().sensitivity,
        Sensitivity::Fixed(SensitivityLevel::L2)
    );
    assert_eq!(
        rig.reports.last().unwrap().measurements[0].sensitivity,
        SensitivityLevel::L2
    );
    assert_eq!(rig.driver.state(), DriverState::Streaming);
}

#[test]
fn stuck_sensor_is_suspected() {
    let beacons = scene(5000.0);
    let mut emu_cfg = EmulatorConfig::appendix_b(13);
    emu_cfg.faults = vec![ScheduledFault {
        at_us: 5_000_000,
        fault: Fault::Stuck {
            duration_us: 3_000_000,
        },
    }];
    let mut rig = Rig::new(flight_cfg(), emu_cfg);
    rig.run_until(9_000_000, &beacons);
    let t = rig
        .first(DriverEvent::StuckSuspected { repeats: 5 })
        .unwrap();
    assert!(t > 5_000_000 && t < 7_000_000);
}

#[test]
fn same_seed_same_bytes() {
    let beacons = scene(5000.0);
    let run = |seed| {
        let mut e = EmulatorConfig::appendix_b(seed);
        e.faults = vec![ScheduledFault {
            at_us: 3_000_000,
            fault: Fault::PowerCycle { off_us: 100_000 },
        }];
        let mut rig = Rig::new(flight_cfg(), e);
        rig.run_until(8_000_000, &beacons);
        (rig.reports, rig.events, rig.emu.current_bias())
    };
    let a = run(42);
    assert_eq!(a, run(42));
    assert_ne!(a.0, run(43).0);
}

mod pty {
    //! The same driver over a real pseudo-terminal: the driver owns the slave side (as
    //! it would a UART), the emulator's line is bridged to the master side.
    use super::*;
    use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
    use nix::pty::openpty;
    use nix::sys::termios::{cfmakeraw, cfsetspeed, tcgetattr, tcsetattr, BaudRate, SetArg};
    use std::os::fd::{AsFd, OwnedFd};

    #[derive(Debug)]
    struct Io(std::io::Error);
    impl core::fmt::Display for Io {
        fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
            write!(f, "{}", self.0)
        }
    }
    impl core::error::Error for Io {}
    impl embedded_io::Error for Io {
        fn kind(&self) -> embedded_io::ErrorKind {
            embedded_io::ErrorKind::Other
        }
    }

    /// A tty fd behind the embedded-io traits.
    struct Tty(OwnedFd);
    impl embedded_io::ErrorType for Tty {
        type Error = Io;
    }
    impl embedded_io::ReadReady for Tty {
        fn read_ready(&mut self) -> Result<bool, Io> {
            let mut fds = [PollFd::new(self.0.as_fd(), PollFlags::POLLIN)];
            let n = poll(&mut fds, PollTimeout::ZERO).map_err(|e| Io(e.into()))?;
            Ok(n > 0)
        }
    }
    impl embedded_io::Read for Tty {
        fn read(&mut self, buf: &mut [u8]) -> Result<usize, Io> {
            nix::unistd::read(&self.0, buf).map_err(|e| Io(e.into()))
        }
    }
    impl embedded_io::Write for Tty {
        fn write(&mut self, buf: &[u8]) -> Result<usize, Io> {
            nix::unistd::write(&self.0, buf).map_err(|e| Io(e.into()))
        }
        fn flush(&mut self) -> Result<(), Io> {
            Ok(())
        }
    }

    fn baud_rate(b: u32) -> BaudRate {
        match b {
            1200 => BaudRate::B1200,
            2400 => BaudRate::B2400,
            4800 => BaudRate::B4800,
            9600 => BaudRate::B9600,
            19_200 => BaudRate::B19200,
            38_400 => BaudRate::B38400,
            57_600 => BaudRate::B57600,
            _ => BaudRate::B115200,
        }
    }

    fn set_baud(fd: &OwnedFd, b: u32) {
        let mut t = tcgetattr(fd).unwrap();
        cfmakeraw(&mut t);
        cfsetspeed(&mut t, baud_rate(b)).unwrap();
        tcsetattr(fd, SetArg::TCSANOW, &t).unwrap();
    }

    fn drain_master(master: &OwnedFd) -> Vec<u8> {
        let mut out = Vec::new();
        let mut buf = [0u8; 256];
        loop {
            let mut fds = [PollFd::new(master.as_fd(), PollFlags::POLLIN)];
            if poll(&mut fds, PollTimeout::ZERO).unwrap() == 0 {
                return out;
            }
            match nix::unistd::read(master, &mut buf) {
                Ok(0) | Err(_) => return out,
                Ok(n) => out.extend_from_slice(&buf[..n]),
            }
        }
    }

    #[test]
    fn driver_over_a_pseudo_terminal_configures_streams_and_survives_a_power_cycle() {
        let beacons = scene(5000.0);
        let pair = openpty(None, None).unwrap();
        set_baud(&pair.slave, 1200);
        set_baud(&pair.master, 1200);
        let master = pair.master;
        let mut tty = Tty(pair.slave.try_clone().unwrap());
        let slave = pair.slave;

        let mut e = EmulatorConfig::appendix_b(77);
        e.faults = vec![
            ScheduledFault {
                at_us: 6_000_000,
                fault: Fault::LoseReports { count: 2 },
            },
            ScheduledFault {
                at_us: 8_000_000,
                fault: Fault::PowerCycle { off_us: 300_000 },
            },
        ];
        let mut emu = Emulator::new(e).unwrap();
        let mut line = emu.host_port();
        let mut driver = Driver::new(SensorId(0), flight_cfg()).unwrap();
        let mut reports = 0usize;
        let mut events = Vec::new();
        let mut now = 0u64;
        while now < 16_000_000 {
            now += STEP_US;
            emu.step(now, &beacons);
            // Sensor -> pty master -> (kernel) -> slave, and back.
            let bytes = line.drain();
            if !bytes.is_empty() {
                embedded_io::Write::write_all(&mut WriteFd(&master), &bytes).unwrap();
            }
            let mut outs = Vec::new();
            driver.poll(&mut tty, now, &mut |o| outs.push(o));
            for o in outs {
                match o {
                    DriverOutput::Report(_) => reports += 1,
                    DriverOutput::Event(ev) => {
                        if let DriverEvent::SetPortBaud { baud } = ev {
                            // The termios baud of the tty, mirrored on the emulator's line.
                            set_baud(&slave, baud);
                            line.set_baud(baud);
                        }
                        events.push(ev);
                    }
                }
            }
            let up = drain_master(&master);
            if !up.is_empty() {
                embedded_io::Write::write_all(&mut line, &up).unwrap();
            }
        }
        let speed = nix::sys::termios::cfgetospeed(&tcgetattr(&slave).unwrap());
        assert_eq!(speed, BaudRate::B115200);
        assert_eq!(
            events
                .iter()
                .filter(|e| **e == DriverEvent::Configured)
                .count(),
            2,
            "{events:?}"
        );
        assert!(events.contains(&DriverEvent::ReportsLost { count: 2 }));
        assert!(events.contains(&DriverEvent::Restarted {
            cause: RestartCause::ConfigLost
        }));
        assert_eq!(driver.state(), DriverState::Streaming);
        assert!(reports > 60, "{reports}");
    }

    struct WriteFd<'a>(&'a OwnedFd);
    impl embedded_io::ErrorType for WriteFd<'_> {
        type Error = Io;
    }
    impl embedded_io::Write for WriteFd<'_> {
        fn write(&mut self, buf: &[u8]) -> Result<usize, Io> {
            nix::unistd::write(self.0, buf).map_err(|e| Io(e.into()))
        }
        fn flush(&mut self) -> Result<(), Io> {
            Ok(())
        }
    }
}

//! End to end over pseudo-terminals: two emulated Northstar sensors on the master sides,
//! `fsw-app run` on the slave sides in real time, telemetry over UDP on loopback decoded
//! with the ground library. Case-study geometry (section VI.B, SPEC.md 4.1): beacons
//! R1..R5, sensors at X_d = [+-5 0 0] in, the target held at [0 0 10] in, LED power for
//! an intensity near 5000, Table XIV noise in both the emulators and the app.
//!
//! Checked, in order: both sensors configured (driver `Configured` events, emulator
//! ground truth at the Table XI/XII settings and 115200 baud, SensorHealth `Running`);
//! navigation in Track with the position within 5 mm and the attitude within 1 deg of the
//! truth; a power cycle of sensor 0 shows as a restart event and the sensor is configured
//! again; reports lost by sensor 1 are counted in its SensorHealth; SIGINT gives a final
//! housekeeping packet and exit code 0.

mod common;

use common::{beacon_views, open_pty, AppProcess, EmuBridge, Ground, Tm};
use fsw_core::events::DRIVER_BASE;
use nalgebra::Vector3;
use northstar_emulator::Fault;
use std::time::{Duration, Instant};
use telemetry::codes::SensorState;
use telemetry::TmMessage;

const CONFIGURED: u16 = DRIVER_BASE | 1;
const RESTARTED: u16 = DRIVER_BASE | 3;

fn health_of(p: &[Tm], sensor: u8) -> Option<telemetry::SensorHealth> {
    p.iter().rev().find_map(|t| match t.message {
        TmMessage::SensorHealth(h) if h.sensor == sensor => Some(h),
        _ => None,
    })
}

fn events(p: &[Tm], code: u16, sensor: u32) -> usize {
    p.iter()
        .filter(
            |t| matches!(t.message, TmMessage::Event(e) if e.code == code && e.arg[0] == sensor),
        )
        .count()
}

fn is_track(n: &telemetry::NavSolution) -> bool {
    health::Mode::from_code(n.mode) == Some(health::Mode::Track)
}

#[test]
fn bench_over_ptys_configures_tracks_and_survives_faults() {
    let t0 = Instant::now();
    let cfg = fsw_core::AppConfig::case_study();
    let truth_m = Vector3::new(0.0, 0.0, nav_types::units::inches_to_metres(10.0));
    let ptys = [open_pty(), open_pty()];
    let paths: Vec<String> = ptys.iter().map(|p| p.path.clone()).collect();
    let masters = ptys.iter().map(|p| p.master.try_clone().unwrap()).collect();
    let bridge = EmuBridge::start(masters, beacon_views(&cfg, truth_m, 5000.0), 11);
    let mut ground = Ground::bind(telemetry::Framing::Ccsds);
    let url = ground.url();
    let mut app = AppProcess::spawn(&[
        "--sensor",
        &paths[0],
        "--sensor",
        &paths[1],
        "--telemetry",
        &url,
        "--framing",
        "ccsds",
    ]);

    // 1. Both sensors configured: events, the emulators' own settings, and health.
    let configured = ground.wait_until(Duration::from_secs(15), |p| {
        (0..2u8).all(|s| {
            events(p, CONFIGURED, u32::from(s)) >= 1
                && health_of(p, s).is_some_and(|h| h.state == SensorState::Running.code())
        })
    });
    assert!(
        configured,
        "sensors not configured; stderr: {:?}",
        app.stderr()
    );
    for k in 0..2 {
        let t = bridge.truth(k);
        let d = &cfg.sensors[k].driver;
        assert_eq!(t.settings.baud, d.baud, "sensor {k}");
        assert_eq!(t.settings.samples, d.samples_per_measurement, "sensor {k}");
        assert_eq!(t.settings.intensity_scale, d.intensity_scale, "sensor {k}");
        assert_eq!(t.settings.beacons, d.beacons.to_vec(), "sensor {k}");
        assert!(t.settings.continuous, "sensor {k}");
    }

    // 2. Track, within a few mm of the truth.
    let mut fix: Option<telemetry::NavSolution> = None;
    let tracking = ground.wait_until(Duration::from_secs(15), |p| {
        fix = p.iter().rev().find_map(|t| match t.message {
            TmMessage::NavSolution(n) if is_track(&n) => Some(n),
            _ => None,
        });
        // A few solutions into Track, so the filter has settled on several fixes.
        p.iter()
            .filter(|t| matches!(t.message, TmMessage::NavSolution(n) if is_track(&n)))
            .count()
            >= 5
    });
    assert!(tracking, "no Track; stderr: {:?}", app.stderr());
    assert!((0..2).all(|k| bridge.truth(k).reports_sent > 0));
    let n = fix.unwrap();
    let pos = Vector3::new(
        f64::from(n.position_m[0]),
        f64::from(n.position_m[1]),
        f64::from(n.position_m[2]),
    );
    let err_m = (pos - truth_m).norm();
    eprintln!(
        "Track after {:.1} s: position error {:.2} mm",
        t0.elapsed().as_secs_f64(),
        err_m * 1e3
    );
    assert!(
        err_m < 0.005,
        "position {pos:?} vs truth {truth_m:?}: {err_m} m"
    );
    // Attitude: the target is not rotated, so q is +-identity.
    let q0 = f64::from(n.attitude_q[0]).abs().min(1.0);
    let angle_deg = 2.0 * q0.acos().to_degrees();
    assert!(angle_deg < 1.0, "attitude error {angle_deg} deg");

    // 3. Faults: sensor 1 loses reports, sensor 0 is power cycled.
    let lost_before = health_of(&ground.packets, 1).unwrap().timeouts;
    let mark = ground.packets.len();
    bridge.inject(1, Fault::LoseReports { count: 3 });
    bridge.inject(0, Fault::PowerCycle { off_us: 200_000 });
    let recovered = ground.wait_until(Duration::from_secs(15), |p| {
        let after = &p[mark..];
        let restart_at = after.iter().position(
            |t| matches!(t.message, TmMessage::Event(e) if e.code == RESTARTED && e.arg[0] == 0),
        );
        let reconfigured = restart_at.is_some_and(|i| {
            events(&after[i..], CONFIGURED, 0) >= 1
                && health_of(&after[i..], 0)
                    .is_some_and(|h| h.restart_count >= 1 && h.state == SensorState::Running.code())
        });
        let lost = health_of(after, 1).is_some_and(|h| h.timeouts >= lost_before + 3);
        reconfigured && lost
    });
    assert!(
        recovered,
        "restart/loss not seen: health0 {:?} health1 {:?} (before {lost_before}); stderr {:?}",
        health_of(&ground.packets[mark..], 0),
        health_of(&ground.packets[mark..], 1),
        app.stderr()
    );
    let t = bridge.truth(0);
    assert!(t.on);
    assert_eq!(t.settings.baud, cfg.sensors[0].driver.baud);
    assert!(t.settings.continuous);
    // Navigation goes on after the restart.
    let solutions = ground.packets.len();
    assert!(ground.wait_until(Duration::from_secs(5), |p| {
        p[solutions..]
            .iter()
            .any(|t| matches!(t.message, TmMessage::NavSolution(n) if n.fixes_used > 0))
    }));

    // 4. SIGINT: a final housekeeping packet, exit code 0.
    let mark = ground.packets.len();
    app.interrupt();
    let status = app
        .wait(Duration::from_secs(10))
        .expect("exit after SIGINT");
    assert_eq!(status.code(), Some(0), "stderr: {:?}", app.stderr());
    ground.wait_until(Duration::from_millis(500), |p| {
        p[mark..]
            .iter()
            .any(|t| matches!(t.message, TmMessage::Housekeeping(_)))
    });
    let last = ground.packets.last().expect("telemetry");
    let TmMessage::Housekeeping(hk) = last.message else {
        panic!("last packet is not housekeeping: {:?}", last.message);
    };
    // Overruns and slips depend on the machine's load: reported, not asserted.
    eprintln!(
        "final housekeeping: {} cycles, max cycle {} us, overruns+slips {}",
        hk.cycle_count, hk.max_cycle_time_us, hk.overruns
    );
    assert!(
        app.stderr().iter().any(|l| l.contains("stopped after")),
        "{:?}",
        app.stderr()
    );
    assert_eq!(ground.summary().bad_crc, 0);
    eprintln!("bench e2e wall time {:.1} s", t0.elapsed().as_secs_f64());
}

//! The application core against its contract: configuration validation, telecommands
//! (every one acked or nacked, a rejected one changes nothing, the calibration upload is
//! atomic), a cycle with no input only propagates, and determinism with emulated sensors.

// Tests and benches may index, unwrap and panic: a failed assertion is how they report.
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

use fsw_core::acquisition::AcquisitionState;
use fsw_core::app::SensorPort;
use fsw_core::app::MAX_SOLVES_PER_CYCLE;
use fsw_core::hal::{MonotonicClock, NoChaserRate, NoWatchdog, TelecommandSource, TelemetrySink};
use fsw_core::{App, AppConfig, AppConfigError, Io};
use health::Mode;
use nav_types::FrequencyId;
use northstar_emulator::pipe::PipeEnd;
use northstar_emulator::{BeaconInView, Emulator, EmulatorConfig};
use northstar_model::{table_file, LedEmitter, UnitCalibration};
use std::collections::VecDeque;
use telemetry::{encode_tc, Telecommand, TmMessage};

struct Clock(u64);
impl MonotonicClock for Clock {
    fn now_us(&self) -> u64 {
        self.0
    }
}

#[derive(Default)]
struct Capture(Vec<Vec<u8>>);
impl TelemetrySink for Capture {
    fn send(&mut self, p: &[u8]) -> bool {
        self.0.push(p.to_vec());
        true
    }
}

#[derive(Default)]
struct Commands(VecDeque<Vec<u8>>);
impl TelecommandSource for Commands {
    fn poll(&mut self, buf: &mut [u8]) -> Option<usize> {
        let p = self.0.pop_front()?;
        buf[..p.len()].copy_from_slice(&p);
        Some(p.len())
    }
}

/// A link with nothing on the other end.
struct DeadPort;
impl embedded_io::ErrorType for DeadPort {
    type Error = core::convert::Infallible;
}
impl embedded_io::Read for DeadPort {
    fn read(&mut self, _: &mut [u8]) -> Result<usize, Self::Error> {
        Ok(0)
    }
}
impl embedded_io::ReadReady for DeadPort {
    fn read_ready(&mut self) -> Result<bool, Self::Error> {
        Ok(false)
    }
}
impl embedded_io::Write for DeadPort {
    fn write(&mut self, b: &[u8]) -> Result<usize, Self::Error> {
        Ok(b.len())
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}
impl SensorPort for DeadPort {
    fn set_baud(&mut self, _: u32) {}
}

/// The app's end of an emulator's pipe.
struct EmuPort(PipeEnd);
impl embedded_io::ErrorType for EmuPort {
    type Error = core::convert::Infallible;
}
impl embedded_io::Read for EmuPort {
    fn read(&mut self, b: &mut [u8]) -> Result<usize, Self::Error> {
        self.0.read(b)
    }
}
impl embedded_io::ReadReady for EmuPort {
    fn read_ready(&mut self) -> Result<bool, Self::Error> {
        self.0.read_ready()
    }
}
impl embedded_io::Write for EmuPort {
    fn write(&mut self, b: &[u8]) -> Result<usize, Self::Error> {
        self.0.write(b)
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}
impl SensorPort for EmuPort {
    fn set_baud(&mut self, baud: u32) {
        self.0.set_baud(baud);
    }
}

fn messages(packets: &[Vec<u8>]) -> Vec<TmMessage> {
    packets
        .iter()
        .map(|p| {
            telemetry::parse_tm(p)
                .expect("every packet the app sends verifies")
                .message
        })
        .collect()
}

fn acks(msgs: &[TmMessage]) -> Vec<(u8, u8, u8)> {
    msgs.iter()
        .filter_map(|m| match m {
            TmMessage::CommandAck(a) => Some((a.command, a.status, a.reason)),
            _ => None,
        })
        .collect()
}

fn tc(cmd: &Telecommand, seq: u16) -> Vec<u8> {
    let mut buf = [0u8; telemetry::MAX_PACKET_LEN];
    let n = encode_tc(cmd, telemetry::DEFAULT_TC_APID, seq, &mut buf).unwrap();
    buf[..n].to_vec()
}

/// Ticks a dead-link app at 50 Hz from `t0`, delivering `cmds` one per tick.
fn run_dead(app: &mut App, t0: u64, ticks: u64, cmds: Vec<Vec<u8>>) -> Vec<TmMessage> {
    let mut ports = [DeadPort, DeadPort];
    let mut sink = Capture::default();
    let mut commands = Commands::default();
    for k in 0..ticks {
        if let Some(c) = cmds.get(k as usize) {
            commands.0.push_back(c.clone());
        }
        let mut io = Io {
            ports: &mut ports,
            telemetry: &mut sink,
            commands: &mut commands,
            gyro: &mut NoChaserRate,
            watchdog: &mut NoWatchdog,
        };
        app.tick(&Clock(t0 + k * 20_000), &mut io);
    }
    messages(&sink.0)
}

#[test]
fn case_study_configuration_is_valid_and_bad_parts_are_named() {
    let good = AppConfig::case_study();
    assert_eq!(good.validate(), Ok(()));
    let mut c = good.clone();
    c.filter.step_us = 123;
    assert_eq!(
        c.validate(),
        Err(AppConfigError::FilterStep {
            found: 123,
            expected: 200_000
        })
    );
    let mut c = good.clone();
    c.sensors[0].attitude_chaser_to_sensor = [2.0, 0.0, 0.0, 0.0];
    assert_eq!(
        c.validate(),
        Err(AppConfigError::Mount {
            index: 0,
            norm2: 4.0
        })
    );
    let mut c = good.clone();
    c.beacons[1].frequency = c.beacons[0].frequency;
    let dup = c.validate().unwrap_err();
    assert!(matches!(
        dup,
        AppConfigError::DuplicateBeacon { index: 1, .. }
    ));
    assert_eq!(
        dup.to_string(),
        "beacons[1].frequency: id 0 is used by an earlier beacon too"
    );
    let mut c = good.clone();
    c.nav.noise_sigma_scale = f64::NAN;
    let nav = c.validate().unwrap_err();
    assert!(matches!(nav, AppConfigError::Nav(f) if f.field == "noise_sigma_scale"));
    assert_eq!(
        nav.to_string(),
        "nav.noise_sigma_scale is NaN, allowed finite and above 0"
    );
    let mut c = good.clone();
    c.health.sensor_count = 1;
    assert_eq!(
        c.validate(),
        Err(AppConfigError::HealthSensorCount {
            found: 1,
            expected: 2
        })
    );
    let mut c = good.clone();
    c.sensors[1].driver.beacons[0] = FrequencyId::new(30).unwrap();
    assert!(matches!(
        c.validate(),
        Err(AppConfigError::UnknownBeacon { sensor: 1, .. })
    ));
    let mut c = good;
    c.rates.nav_divisor = 0;
    assert!(matches!(c.validate(), Err(AppConfigError::Rates(_))));
}

#[test]
fn mode_codes_on_the_wire_match_the_mode_machine() {
    for code in 0..=5u8 {
        let mode = Mode::from_code(code).unwrap();
        assert_eq!(mode.code(), code);
        let wire = telemetry::codes::Mode::from_code(code).unwrap();
        assert_eq!(format!("{mode:?}"), wire.name());
    }
    assert_eq!(Mode::from_code(6), None);
}

#[test]
fn a_cycle_with_no_input_only_propagates() {
    let mut app = App::new(AppConfig::case_study(), &[]).unwrap();
    let msgs = run_dead(&mut app, 1_000_000, 150, vec![]);
    // 3 s: no report, so no GLSDC, no raw measurements, no fix; the filter stays
    // uninitialised; navigation solutions (flagged invalid) and housekeeping still go down.
    assert!(msgs
        .iter()
        .all(|m| !matches!(m, TmMessage::GlsdcStatus(_) | TmMessage::RawMeasurements(_))));
    let navs: Vec<_> = msgs
        .iter()
        .filter_map(|m| {
            if let TmMessage::NavSolution(n) = m {
                Some(*n)
            } else {
                None
            }
        })
        .collect();
    assert_eq!(navs.len(), 15, "5 Hz for 3 s");
    assert!(navs
        .iter()
        .all(|n| n.quality == telemetry::codes::Quality::Invalid.code()));
    assert_eq!(app.filter_output().counters.accepted, 0);
    assert_eq!(
        msgs.iter()
            .filter(|m| matches!(m, TmMessage::Housekeeping(_)))
            .count(),
        3
    );
    assert!(!app.snapshot().solved);
}

#[test]
fn every_telecommand_is_acked_and_rejected_ones_change_nothing() {
    use telemetry::tc::*;
    let mut app = App::new(AppConfig::case_study(), &[]).unwrap();
    let mut bad_crc = tc(&Telecommand::Noop(Noop {}), 2);
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 0x01;
    let mut wrong_apid_buf = [0u8; telemetry::MAX_PACKET_LEN];
    let n = encode_tc(&Telecommand::Noop(Noop {}), 0x081, 3, &mut wrong_apid_buf).unwrap();
    let before = app.config().telemetry;
    let cmds = vec![
        tc(&Telecommand::Noop(Noop {}), 1),
        bad_crc,
        wrong_apid_buf[..n].to_vec(),
        tc(
            &Telecommand::SetSensitivity(SetSensitivity {
                sensor: 3,
                level: 2,
            }),
            4,
        ),
        tc(
            &Telecommand::SetTelemetryRate(SetTelemetryRate {
                apid: 0x1FF,
                period_cycles: 2,
            }),
            5,
        ),
        tc(&Telecommand::CalUploadCommit(CalUploadCommit {}), 6),
        tc(&Telecommand::SetMode(SetMode { mode: 9 }), 7),
    ];
    let msgs = run_dead(&mut app, 0, 20, cmds);
    let a = acks(&msgs);
    let nack = |r: NackReason| r.code();
    assert_eq!(
        a,
        vec![
            (0x01, 0, 0),
            (0x01, 1, nack(NackReason::BadCrc)),
            (0x01, 1, nack(NackReason::WrongApid)),
            (0x02, 1, nack(NackReason::BadArgument)),
            (0x04, 1, nack(NackReason::BadArgument)),
            (0x09, 1, nack(NackReason::BadState)),
            (0x06, 1, nack(NackReason::BadArgument)),
        ]
    );
    assert_eq!(app.config().telemetry, before);
    let l = app.link_counters();
    assert_eq!((l.tc_accepted, l.tc_rejected), (1, 6));
}

fn upload(table: &[u8], corrupt_chunk: Option<usize>, seq0: u16) -> Vec<Vec<u8>> {
    let (begin, chunks) = telemetry::calibration::upload_chunks(table);
    let mut out = vec![tc(&Telecommand::CalUploadBegin(begin), seq0)];
    for (i, mut c) in chunks.enumerate() {
        if corrupt_chunk == Some(i) {
            c.data[3] ^= 0x40;
        }
        out.push(tc(&Telecommand::CalUploadChunk(c), seq0 + 1 + i as u16));
    }
    out.push(tc(
        &Telecommand::CalUploadCommit(telemetry::tc::CalUploadCommit {}),
        seq0 + 100,
    ));
    out
}

#[test]
fn calibration_upload_is_atomic() {
    let mut app = App::new(AppConfig::case_study(), &[]).unwrap();
    let mut unit = UnitCalibration::appendix_b();
    unit.tables[0].o = 0.95;
    let mut buf = [0u8; table_file::MAX_FILE_LEN];
    let n = table_file::encode(&table_file::UnitTableFile::unfitted(1, unit), &mut buf).unwrap();
    let file = buf[..n].to_vec();

    // A chunk corrupted in transit: the whole-table CRC fails at commit; nothing changes.
    let msgs = run_dead(&mut app, 0, 20, upload(&file, Some(1), 10));
    let a = acks(&msgs);
    assert_eq!(
        a.last(),
        Some(&(0x09, 1, telemetry::NackReason::TableCrc.code()))
    );
    assert_eq!(app.calibration(1), Some(&UnitCalibration::appendix_b()));

    // A valid table for another unit id: parsed, but applied to no sensor, and the nack
    // says so (not "could not parse").
    let mut other = [0u8; table_file::MAX_FILE_LEN];
    let m = table_file::encode(&table_file::UnitTableFile::unfitted(77, unit), &mut other).unwrap();
    let msgs = run_dead(&mut app, 1_000_000, 20, upload(&other[..m], None, 200));
    assert_eq!(
        acks(&msgs).last(),
        Some(&(0x09, 1, telemetry::NackReason::UnknownUnit.code()))
    );
    // The two tables' identifiers tell them apart and are their files' own stored CRCs
    // (the CRC-32 over a whole file is the same residue for every valid file).
    let id = |t: &[u8]| telemetry::calibration::table_identifier(t);
    let stored = |t: &[u8]| u32::from_le_bytes(t[t.len() - 4..].try_into().unwrap());
    assert_ne!(id(&file), id(&other[..m]));
    assert_eq!(id(&file), stored(&file));
    assert_eq!(id(&other[..m]), stored(&other[..m]));
    assert_eq!(
        telemetry::TABLE_CRC32.checksum(&file),
        telemetry::TABLE_CRC32.checksum(&other[..m])
    );
    assert_eq!(app.calibration(1), Some(&UnitCalibration::appendix_b()));

    // The good upload replaces sensor 1's table only, and says so.
    let msgs = run_dead(&mut app, 2_000_000, 20, upload(&file, None, 300));
    let a = acks(&msgs);
    assert!(a.iter().all(|x| x.1 == 0), "{a:?}");
    assert_eq!(app.calibration(1), Some(&unit));
    assert_eq!(app.calibration(0), Some(&UnitCalibration::appendix_b()));
    assert!(msgs.iter().any(|m| matches!(m, TmMessage::Event(e)
        if e.code == telemetry::codes::EventCode::CalibrationApplied.code() && e.arg == [1, 1])));
    assert_eq!(app.link_counters().tables_applied, 1);
}

/// Two sensors on emulators at the case-study geometry (target at 10 in), run for `s`.
fn run_emulated(seconds: u64, seed: u64) -> (Vec<u8>, App) {
    let (bytes, app, _) = run_emulated_with(seconds, seed, None, &mut |_| {});
    (bytes, app)
}

/// The same, with an optional power cycle of sensor 0 at a time (s) and a look at the app
/// after every tick; also returns the emulators (their injected shift is the truth for the
/// bias estimate).
fn run_emulated_with(
    seconds: u64,
    seed: u64,
    power_cycle_at_s: Option<u64>,
    after_tick: &mut dyn FnMut(&App),
) -> (Vec<u8>, App, Vec<Emulator>) {
    run_configured(
        AppConfig::case_study(),
        seconds,
        seed,
        power_cycle_at_s,
        after_tick,
    )
}

/// [`run_emulated_with`] with a configuration of the test's own (the case study's geometry).
fn run_configured(
    cfg: AppConfig,
    seconds: u64,
    seed: u64,
    power_cycle_at_s: Option<u64>,
    after_tick: &mut dyn FnMut(&App),
) -> (Vec<u8>, App, Vec<Emulator>) {
    let mut app = App::new(cfg.clone(), &[]).unwrap();
    let mut emus: Vec<Emulator> = (0..2)
        .map(|i| Emulator::new(EmulatorConfig::appendix_b(seed + i)).unwrap())
        .collect();
    let mut ports: Vec<EmuPort> = emus.iter().map(|e| EmuPort(e.host_port())).collect();
    let target_m = nalgebra::Vector3::new(0.0, 0.0, 0.254);
    let views: Vec<Vec<BeaconInView>> = cfg
        .sensors
        .iter()
        .map(|s| {
            cfg.beacons
                .iter()
                .map(|b| BeaconInView {
                    frequency: b.frequency,
                    position_n_m: target_m + nalgebra::Vector3::from(b.position_m)
                        - nalgebra::Vector3::from(s.position_m),
                    led: LedEmitter::facing_sensor(0.7),
                })
                .collect()
        })
        .collect();
    let mut sink = Capture::default();
    for k in 0..seconds * 50 {
        let now = k * 20_000;
        if power_cycle_at_s.is_some_and(|t| now == t * 1_000_000) {
            emus[0].inject(
                northstar_emulator::Fault::PowerCycle { off_us: 1_000_000 },
                now,
            );
        }
        for (e, v) in emus.iter_mut().zip(&views) {
            e.step(now, v);
        }
        let mut io = Io {
            ports: &mut ports,
            telemetry: &mut sink,
            commands: &mut Commands::default(),
            gyro: &mut NoChaserRate,
            watchdog: &mut NoWatchdog,
        };
        app.tick(&Clock(now), &mut io);
        after_tick(&app);
    }
    (sink.0.concat(), app, emus)
}

/// Section V.A.2 end to end, through the emulator and the real driver: a power cycle in the
/// middle of a track is seen, the pose stays within its 3-sigma, and the estimated whole-field
/// shift converges to the injected one within its predicted uncertainty.
#[test]
fn a_power_cycle_mid_track_is_estimated_and_corrected() {
    let (bytes, app, emus) = run_emulated_with(60, 11, Some(20), &mut |_| {});
    let truth = emus[0].current_bias();
    let (estimate, sigma) = app.bias_estimate_raw(0).unwrap();
    println!(
        "injected ({:.1}, {:.1}) raw, estimated ({:.1}, {:.1}) +- {sigma:.1}",
        truth.x_raw, truth.y_raw, estimate[0], estimate[1]
    );
    assert!(
        truth.x_raw.abs() + truth.y_raw.abs() > 1.0,
        "a shift was drawn"
    );
    assert!(sigma > 0.0 && sigma < 10.0, "converged: {sigma}");
    assert!((estimate[0] - truth.x_raw).abs() < 3.0 * sigma);
    assert!((estimate[1] - truth.y_raw).abs() < 3.0 * sigma);
    // Sensor 1 never restarted: no shift estimated there.
    assert_eq!(app.bias_estimate_raw(1).unwrap().0, [0.0, 0.0]);
    // The restart was reported, and the pose is right and inside its 3-sigma.
    let msgs: Vec<TmMessage> = {
        let mut v = Vec::new();
        let mut i = 0;
        while i < bytes.len() {
            let s = telemetry::scan(telemetry::Framing::Ccsds, &bytes[i..], None, true);
            let Some(n) = s.packet_len else { break };
            let p = &bytes[i + s.skipped..i + s.skipped + n];
            v.push(telemetry::parse_tm(p).unwrap().message);
            i += s.skipped + n;
        }
        v
    };
    assert!(msgs.iter().any(|m| matches!(m, TmMessage::Event(e)
        if e.code == fsw_core::events::DRIVER_BASE | 3 && e.arg[0] == 0)));
    let out = app.filter_output();
    let err = out.position_m - nalgebra::Vector3::new(0.0, 0.0, 0.254);
    for k in 0..3 {
        assert!(
            err[k].abs() < 3.0 * out.covariance_diagonal[k].sqrt() + 1e-5,
            "{k}: {err:?}"
        );
    }
    assert_eq!(app.mode(), health::Mode::Track);
}

#[test]
fn same_inputs_give_identical_telemetry_and_the_pose_is_right() {
    let (a, app) = run_emulated(12, 7);
    let (b, _) = run_emulated(12, 7);
    assert!(!a.is_empty());
    assert_eq!(a, b, "same scenario and seed, same bytes");
    let (c, _) = run_emulated(12, 8);
    assert_ne!(a, c, "another seed draws other noise");
    // The sensors were configured, the mode reached Track and the pose is right.
    assert_eq!(app.mode(), health::Mode::Track);
    let out = app.filter_output();
    let err = (out.position_m - nalgebra::Vector3::new(0.0, 0.0, 0.254)).norm();
    assert!(err < 1e-3, "position error {err} m");
    assert!(out.counters.accepted > 20);
}

/// The bounded worst case: acquisition's cold solve and its eight feedback passes are
/// spread over navigation cycles, no cycle solving more than `MAX_SOLVES_PER_CYCLE` times,
/// and the fix they give takes the app to Track with the pose right.
#[test]
fn acquisition_spreads_its_feedback_passes_and_reaches_track() {
    let (mut most, mut refining, mut first_fix, mut track) = (0u8, 0u32, None, None);
    let nav_divisor = u64::from(AppConfig::case_study().rates.nav_divisor);
    let (mut tick, mut cycle) = (0u64, 0u32);
    let (_, app, _) = run_emulated_with(12, 7, None, &mut |app| {
        // The snapshot is the last navigation cycle's: read it on navigation ticks.
        let nav_tick = tick.is_multiple_of(nav_divisor);
        tick += 1;
        let s = app.snapshot();
        if !(nav_tick && s.solved) {
            return;
        }
        cycle += 1;
        most = most.max(s.solves);
        refining += u32::from(matches!(app.acquisition(), AcquisitionState::Refining(_)));
        if s.pose.is_some() && first_fix.is_none() {
            first_fix = Some(cycle);
        }
        if app.mode() == Mode::Track && track.is_none() {
            track = Some(cycle);
        }
    });
    assert_eq!(most, MAX_SOLVES_PER_CYCLE, "the budget, and no more");
    // At 10 in with Table XIV noise the corrections do not settle early: every pass runs,
    // ceil(9 / budget) cycles to the first fix, the first ones refining.
    let cycles = u32::from(9u8.div_ceil(MAX_SOLVES_PER_CYCLE));
    assert_eq!(first_fix, Some(cycles));
    assert_eq!(refining, cycles - 1);
    // Three good fixes to Track (`fixes_to_track`).
    assert_eq!(track, Some(cycles + 2));
    assert_eq!(app.mode(), Mode::Track);
    assert_eq!(
        *app.acquisition(),
        AcquisitionState::Cold,
        "Track warm-starts"
    );
    let out = app.filter_output();
    let err = (out.position_m - nalgebra::Vector3::new(0.0, 0.0, 0.254)).norm();
    assert!(err < 1e-3, "position error {err} m");
}

/// `nav.max_linearisations_per_cycle` bounds every cycle's GLSDC work, cold or warm: no
/// cycle of a run from boot to Track linearises more; with the default (128) the same run
/// reaches Track as before, its cycles far inside it; with a budget a cold solve from the
/// guess cannot meet (6), the cycles stop at it and never give a fix.
#[test]
fn every_cycle_stays_within_its_linearisation_budget() {
    let nav_divisor = u64::from(AppConfig::case_study().rates.nav_divisor);
    let most_per_cycle = |budget: u16| {
        let mut cfg = AppConfig::case_study();
        cfg.nav.max_linearisations_per_cycle = budget;
        let (mut tick, mut most, mut fixes) = (0u64, 0u16, 0u32);
        let (_, app, _) = run_configured(cfg, 20, 11, Some(12), &mut |app| {
            let nav_tick = tick.is_multiple_of(nav_divisor);
            tick += 1;
            let s = app.snapshot();
            if nav_tick && s.solved {
                most = most.max(s.linearisations);
                fixes += u32::from(s.pose.is_some());
            }
        });
        (most, fixes, app.mode())
    };
    let (most, fixes, mode) = most_per_cycle(128);
    assert!((4..=128).contains(&most), "{most}");
    assert!(fixes > 10 && mode == Mode::Track, "{fixes} fixes, {mode:?}");
    let (most, fixes, mode) = most_per_cycle(6);
    assert!(most <= 6, "{most}");
    assert_eq!((fixes, mode == Mode::Track), (0, false));
}

/// The warm solve's iteration limit bounds Track's navigation tick: with a limit of 1 no
/// warm cycle iterates more (and, not converged in one Gauss-Newton step, the cycle is a
/// GLSDC failure the mode machine coasts through), with the default the same run
/// tracks with every warm solve converged well inside it.
#[test]
fn warm_solves_stop_at_their_iteration_limit() {
    let nav_divisor = u64::from(AppConfig::case_study().rates.nav_divisor);
    let warm_iterations = |limit: u8| {
        let mut cfg = AppConfig::case_study();
        cfg.nav.warm_max_iterations = limit;
        let (mut tick, mut most, mut warm, mut failed) = (0u64, 0u8, 0u32, 0u32);
        // The mode the navigation cycle ran in: the one the previous tick left.
        let mut mode_before = Mode::Init;
        let (_, app, _) = run_configured(cfg, 20, 11, Some(12), &mut |app| {
            let nav_tick = tick.is_multiple_of(nav_divisor);
            tick += 1;
            let s = app.snapshot();
            let ran_in = core::mem::replace(&mut mode_before, app.mode());
            if nav_tick && s.solved && matches!(ran_in, Mode::Track | Mode::Coast) {
                warm += 1;
                most = most.max(s.iterations);
                failed += u32::from(s.glsdc != Some(glsdc::SolveStatus::Converged));
            }
        });
        (most, warm, failed, app.mode())
    };
    let (most, warm, failed, mode) = warm_iterations(1);
    assert!(warm > 0);
    assert_eq!(most, 1, "{warm} warm cycles");
    assert!(failed > 0, "one iteration never converges at 0.3 deg");
    let default_limit = fsw_core::config::NavTuning::default().warm_max_iterations;
    let (most_d, warm_d, failed_d, mode_d) = warm_iterations(default_limit);
    println!("limit 1: {warm} warm cycles, {failed} failed, at most {most}, ends in {mode:?}; limit {default_limit}: {warm_d} warm, {failed_d} failed, at most {most_d}");
    assert!(
        warm_d > 50 && failed_d == 0,
        "{warm_d} warm cycles, {failed_d} failed"
    );
    assert!((2..=6).contains(&most_d), "{most_d} iterations");
    assert_eq!(mode_d, Mode::Track);
}

/// A clock for ticks every 20 ms that each take `exec_us`: the start of tick k reads
/// k x 20 ms, its end that plus `exec_us`.
struct SlowClock {
    reads: std::cell::Cell<u64>,
    exec_us: u64,
}
impl MonotonicClock for SlowClock {
    fn now_us(&self) -> u64 {
        let r = self.reads.get();
        self.reads.set(r + 1);
        (r / 2) * 20_000 + (r % 2) * self.exec_us
    }
}

/// The cycle monitor on a clock that is too slow for the base period: every tick is an
/// overrun, counted, reported as an `Overrun` event with its cycle time, and in housekeeping.
#[test]
fn a_slow_clock_makes_the_cycle_monitor_count_overruns() {
    let mut app = App::new(AppConfig::case_study(), &[]).unwrap();
    let run = |app: &mut App, exec_us: u64, ticks: u64| {
        let clock = SlowClock {
            reads: std::cell::Cell::new(app.cycle_stats().cycles * 2),
            exec_us,
        };
        let mut sink = Capture::default();
        for _ in 0..ticks {
            let mut io = Io {
                ports: &mut [DeadPort, DeadPort],
                telemetry: &mut sink,
                commands: &mut Commands::default(),
                gyro: &mut NoChaserRate,
                watchdog: &mut NoWatchdog,
            };
            app.tick(&clock, &mut io);
        }
        messages(&sink.0)
    };
    let fine = run(&mut app, 15_000, 20);
    assert_eq!(app.cycle_stats().overruns, 0);
    assert!(!fine.iter().any(|m| matches!(m, TmMessage::Event(e)
        if e.code == telemetry::codes::EventCode::Overrun.code())));
    // 25 ms of work in a 20 ms period: every one of the next 60 ticks overruns (none slips:
    // each still starts 20 ms after the last).
    let slow = run(&mut app, 25_000, 60);
    let stats = *app.cycle_stats();
    assert_eq!((stats.overruns, stats.slips), (60, 0));
    assert_eq!(stats.max_us, 25_000);
    let overruns: Vec<_> = slow
        .iter()
        .filter_map(|m| match m {
            TmMessage::Event(e) if e.code == telemetry::codes::EventCode::Overrun.code() => {
                Some(e.arg)
            }
            _ => None,
        })
        .collect();
    assert_eq!(overruns.len(), 60);
    assert!(
        overruns.iter().all(|a| a[1] == 25_000),
        "cycle time in us: {overruns:?}"
    );
    let hk = slow.iter().rev().find_map(|m| match m {
        TmMessage::Housekeeping(h) => Some(h.overruns),
        _ => None,
    });
    assert!(
        hk.is_some_and(|n| n > 0),
        "housekeeping counts them: {hk:?}"
    );
}

#[test]
fn calibration_dump_downlinks_every_sensor_table_identified_and_tagged() {
    let mut app = App::new(AppConfig::case_study(), &[]).unwrap();
    let dump = tc(
        &Telecommand::RequestCalDump(telemetry::tc::RequestCalDump {}),
        1,
    );
    let msgs = run_dead(&mut app, 0, 40, vec![dump.clone(), dump]);
    // The second request while the first is under way is refused; nothing else is.
    let a = acks(&msgs);
    assert_eq!(a.len(), 2);
    assert_eq!(a[0].1, 0);
    assert_eq!(a[1].2, telemetry::NackReason::BadState.code());
    for sensor in 0..2u8 {
        let chunks: Vec<_> = msgs
            .iter()
            .filter_map(|m| match m {
                TmMessage::CalibrationDump(d) if d.sensor == sensor => Some(*d),
                _ => None,
            })
            .collect();
        let first = chunks.first().expect("each sensor's table is dumped");
        assert_eq!(chunks.len(), usize::from(first.chunk_count));
        let mut table = Vec::new();
        for (k, c) in chunks.iter().enumerate() {
            assert_eq!(usize::from(c.chunk_index), k);
            table.extend_from_slice(&c.data[..usize::from(c.chunk_len)]);
        }
        assert_eq!(table.len(), first.table_len as usize);
        let file = table_file::decode(&table).unwrap();
        assert_eq!(
            file.unit_id,
            app.config().sensors[usize::from(sensor)].unit_id
        );
        assert_eq!(
            &file.calibration,
            app.calibration(usize::from(sensor)).unwrap()
        );
        let stored = u32::from_le_bytes(table[table.len() - 4..].try_into().unwrap());
        assert_eq!(first.table_crc32, stored);
    }
}

/// Issue 17's true health telemetry, through the emulators and the real drivers: a boot
/// raises no silence warning before a sensor could have spoken, and every beacon-power
/// request gives its reason truly: "saturation" (1) only in a cycle that also reports a
/// saturation onset has been reported, otherwise "above the setpoint" (3) when asking for
/// less light.
#[test]
fn boot_is_not_silence_and_power_requests_say_why() {
    let (bytes, _) = run_emulated(12, 7);
    // Split the CCSDS stream by its primary headers (length field = data length − 1).
    let mut packets = Vec::new();
    let mut rest = bytes.as_slice();
    while rest.len() >= 6 {
        let n = 7 + usize::from(u16::from_be_bytes([rest[4], rest[5]]));
        let (p, tail) = rest.split_at(n.min(rest.len()));
        packets.push(p.to_vec());
        rest = tail;
    }
    let msgs = messages(&packets);
    let code = |c: telemetry::codes::EventCode| c.code();
    let events: Vec<&telemetry::Event> = msgs
        .iter()
        .filter_map(|m| match m {
            TmMessage::Event(e) => Some(e),
            _ => None,
        })
        .collect();
    assert!(!events
        .iter()
        .any(|e| e.code == code(telemetry::codes::EventCode::SensorSilent)));
    let saturated_at: Vec<u64> = events
        .iter()
        .filter(|e| e.code == code(telemetry::codes::EventCode::Saturated))
        .map(|e| e.time_us)
        .collect();
    let requests: Vec<&telemetry::BeaconPowerRequest> = msgs
        .iter()
        .filter_map(|m| match m {
            TmMessage::BeaconPowerRequest(r) => Some(r),
            _ => None,
        })
        .collect();
    assert!(
        !requests.is_empty(),
        "the 10 in hold is brighter than the setpoint"
    );
    for r in requests {
        let pct = r.power_pct[0];
        match r.reason {
            1 => assert!(
                saturated_at.iter().any(|t| *t <= r.time_us) && pct < 100,
                "{r:?}"
            ),
            3 => assert!(pct < 100, "{r:?}"),
            2 => assert!(pct > 100, "{r:?}"),
            other => panic!("reason {other}: {r:?}"),
        }
    }
}

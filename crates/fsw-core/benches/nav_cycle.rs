//! One navigation cycle of the application (issue 7, "Benchmarks"): the case-study
//! configuration (two sensors 10 in apart, five beacons, 50 Hz base tick, 5 Hz navigation),
//! the target held 10 in ahead, 0.3 deg noise (section VI.B).
//!
//! Set-up (not timed): the app boots and configures both sensors through their drivers'
//! handshake with two emulated Northstars over the emulator's serial pipe, and runs until
//! the mode machine is in Track. Then the emulators run on alone to record a few dozen
//! fresh reports per sensor, and the app's ports switch to in-memory buffers. Each
//! measured cycle gets one new report per sensor, re-encoded with the next sequence number
//! by the driver's own `protocol::encode_frame` and put in the port before the navigation
//! tick (the base ticks in between run untimed, with nothing to read).
//!
//! Timed: the navigation tick alone, so it includes everything the app does in it: parse
//! the serial bytes of two reports, calibrate ten beacons (eq 5.8 noise), GLSDC with
//! near-field feedback, filter propagate and update, health, and the telemetry encoding;
//! one in five also runs the 1 Hz housekeeping group, as in flight.
//!
//! - `nav_cycle/2x5_beacons`: a cycle with a fresh report from each sensor;
//! - `nav_cycle/no_input`: a navigation tick with nothing received (propagation only),
//!   between two fed cycles;
//! - `base_tick/idle`: a base tick that is neither a navigation nor a housekeeping tick.
//!
//! Outside criterion, the same binary:
//! - `--profile N [--line-of-sight]` runs N timed cycles (in line-of-sight fusion with the
//!   flag) without criterion, each inside the never-inlined
//!   `measured_nav_tick`, for `valgrind --tool=callgrind --toggle-collect='*measured_nav_tick*'`
//!   (instructions per cycle = collected Ir / N; see `docs/performance.md`);
//! - `--sizes` prints `size_of` of the app and its big parts (host layout).

// Tests and benches may index, unwrap and panic: a failed assertion is how they report.
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

use criterion::{criterion_group, Criterion};
use fsw_core::app::SensorPort;
use fsw_core::hal::{MonotonicClock, NoChaserRate, NoTelecommands, NoWatchdog, TelemetrySink};
use fsw_core::{App, AppConfig, Io};
use nalgebra::Vector3;
use northstar_driver::protocol::{encode_frame, Response, MAX_FRAME};
use northstar_driver::{Parsed, Parser, RawReport};
use northstar_emulator::pipe::PipeEnd;
use northstar_emulator::{BeaconInView, Emulator, EmulatorConfig};
use northstar_model::noise::NoiseLevel;
use northstar_model::{forward_m, CalibrationTable, LedEmitter, SensitivityLevel};
use std::hint::black_box;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The base period of the case-study configuration, µs (50 Hz).
const BASE_US: u64 = 20_000;
/// Where the target origin is held, chaser frame, m (section VI.B: 10 in ahead).
const TARGET_M: [f64; 3] = [0.0, 0.0, 0.254];
/// The raw intensity the target's LED servo holds (section VI.B).
const HOLD_INTENSITY_RAW: f64 = 5000.0;
/// Reports recorded per sensor for the measured cycles (fed round robin).
const RECORDED_REPORTS: usize = 48;

struct Clock(u64);

impl MonotonicClock for Clock {
    fn now_us(&self) -> u64 {
        self.0
    }
}

/// Takes every packet (as a radio would), counting them.
#[derive(Default)]
struct CountingSink {
    packets: u64,
    bytes: u64,
}

impl TelemetrySink for CountingSink {
    fn send(&mut self, packet: &[u8]) -> bool {
        self.packets += 1;
        self.bytes += packet.len() as u64;
        black_box(packet);
        true
    }
}

/// The app's end of a sensor link: the emulator's pipe while the drivers configure the
/// sensors, then an in-memory buffer holding the bytes of the next report.
enum BenchPort {
    Emulator(PipeEnd),
    Memory { rx: Vec<u8>, pos: usize },
}

impl embedded_io::ErrorType for BenchPort {
    type Error = core::convert::Infallible;
}

impl embedded_io::Read for BenchPort {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        match self {
            BenchPort::Emulator(p) => p.read(buf),
            BenchPort::Memory { rx, pos } => {
                let rest = rx.get(*pos..).unwrap_or(&[]);
                let n = rest.len().min(buf.len());
                buf[..n].copy_from_slice(&rest[..n]);
                *pos += n;
                Ok(n)
            }
        }
    }
}

impl embedded_io::ReadReady for BenchPort {
    fn read_ready(&mut self) -> Result<bool, Self::Error> {
        match self {
            BenchPort::Emulator(p) => p.read_ready(),
            BenchPort::Memory { rx, pos } => Ok(*pos < rx.len()),
        }
    }
}

impl embedded_io::Write for BenchPort {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Self::Error> {
        match self {
            BenchPort::Emulator(p) => p.write(buf),
            // Commands after the handshake go nowhere (the sensors stream continuously).
            BenchPort::Memory { .. } => Ok(buf.len()),
        }
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

impl SensorPort for BenchPort {
    fn set_baud(&mut self, baud: u32) {
        if let BenchPort::Emulator(p) = self {
            p.set_baud(baud);
        }
    }
}

/// The beacons each sensor sees with the target held at [`TARGET_M`], attitude identity,
/// LEDs along the target's -Z and servoed to [`HOLD_INTENSITY_RAW`] on boresight.
fn views(cfg: &AppConfig) -> Vec<Vec<BeaconInView>> {
    let table = CalibrationTable::appendix_b(SensitivityLevel::L1);
    let unit_intensity = |r_m: f64| {
        let at = table.head_position_m() + Vector3::new(0.0, 0.0, r_m);
        forward_m(&table, &at, &LedEmitter::facing_sensor(1.0)).map_or(f64::NAN, |x| x.i)
    };
    cfg.sensors
        .iter()
        .map(|s| {
            let a_d = s.attitude().to_dcm();
            let x_d = Vector3::from(s.position_m);
            cfg.beacons
                .iter()
                .map(|b| {
                    let p_n = a_d * (Vector3::from(TARGET_M) + Vector3::from(b.position_m) - x_d);
                    BeaconInView {
                        frequency: b.frequency,
                        position_n_m: p_n,
                        led: LedEmitter {
                            power: HOLD_INTENSITY_RAW / unit_intensity(p_n.norm()),
                            axis_n: a_d * Vector3::new(0.0, 0.0, -1.0),
                        },
                    }
                })
                .collect()
        })
        .collect()
}

/// The app in Track with its ports on memory, and the reports to feed it.
struct Workload {
    app: App,
    ports: Vec<BenchPort>,
    sink: CountingSink,
    /// Base ticks run so far (the next tick's index; navigation when a multiple of the
    /// divisor, as in `RateGroups::advance`).
    ticks: u64,
    nav_divisor: u64,
    reports: Vec<Vec<RawReport>>,
    next_seq: Vec<u16>,
    fed: usize,
}

impl Workload {
    fn new(fusion: fsw_core::Fusion) -> Self {
        let mut cfg = AppConfig::case_study();
        cfg.nav.fusion = fusion;
        let noise_scale = NoiseLevel::CaseStudy0p3Deg.sigma_scale();
        cfg.nav.noise_sigma_scale = noise_scale;
        let nav_divisor = u64::from(cfg.rates.nav_divisor);
        let views = views(&cfg);
        let mut app = App::new(cfg.clone(), &[]).expect("case-study configuration boots");
        let mut emulators: Vec<Emulator> = (0..cfg.sensors.len())
            .map(|i| {
                let mut e = EmulatorConfig::appendix_b(0xBE7C_0000 + i as u64);
                e.noise_scale = noise_scale;
                Emulator::new(e).expect("emulator")
            })
            .collect();
        let mut ports: Vec<BenchPort> = emulators
            .iter()
            .map(|e| BenchPort::Emulator(e.host_port()))
            .collect();
        let mut sink = CountingSink::default();
        // Boot, handshake, Acquire, Track (on the simulated clock; a few seconds).
        let mut ticks = 0u64;
        let mut track_ticks = 0;
        while track_ticks < 5 * nav_divisor {
            assert!(ticks < 3000, "no Track after 60 s: {:?}", app.mode());
            let now = ticks * BASE_US;
            for (e, v) in emulators.iter_mut().zip(&views) {
                e.step(now, v);
            }
            tick(&mut app, &mut ports, &mut sink, now);
            ticks += 1;
            if app.mode() == health::Mode::Track {
                track_ticks += 1;
            } else {
                track_ticks = 0;
            }
        }
        // The emulators go on alone: fresh reports, with the sequence numbers that follow.
        let mut reports: Vec<Vec<RawReport>> = vec![Vec::new(); emulators.len()];
        let mut t = ticks;
        while reports.iter().any(|r| r.len() < RECORDED_REPORTS) {
            let now = t * BASE_US;
            for (e, v) in emulators.iter_mut().zip(&views) {
                e.step(now, v);
            }
            for (port, out) in ports.iter_mut().zip(&mut reports) {
                if let BenchPort::Emulator(p) = port {
                    let mut parser = Parser::<Response>::new();
                    parser.feed(&p.drain(), |m| {
                        if let Parsed::Frame(Response::Report(r)) = m {
                            out.push(r);
                        }
                    });
                }
            }
            t += 1;
            assert!(t < ticks + 3000, "the emulators stopped reporting");
        }
        let next_seq = reports.iter().map(|r| r[0].seq).collect();
        for p in &mut ports {
            *p = BenchPort::Memory {
                rx: Vec::with_capacity(2 * MAX_FRAME),
                pos: 0,
            };
        }
        Self {
            app,
            ports,
            sink,
            ticks,
            nav_divisor,
            reports,
            next_seq,
            fed: 0,
        }
    }

    fn now_us(&self) -> u64 {
        self.ticks * BASE_US
    }

    fn is_nav_tick(&self) -> bool {
        self.ticks.is_multiple_of(self.nav_divisor)
    }

    /// Runs base ticks (nothing to read) until the next tick is a navigation tick.
    fn skip_to_nav_tick(&mut self) {
        while !self.is_nav_tick() {
            let now = self.now_us();
            tick(&mut self.app, &mut self.ports, &mut self.sink, now);
            self.ticks += 1;
        }
    }

    /// Puts one new report per sensor in the ports (the next recorded one, next sequence
    /// number).
    fn feed(&mut self) {
        let k = self.fed % RECORDED_REPORTS;
        self.fed += 1;
        for ((port, recorded), seq) in self
            .ports
            .iter_mut()
            .zip(&self.reports)
            .zip(&mut self.next_seq)
        {
            let mut report = recorded[k].clone();
            report.seq = *seq;
            *seq = seq.wrapping_add(1);
            let mut buf = [0u8; MAX_FRAME];
            let n = encode_frame(&Response::Report(report), &mut buf).expect("report encodes");
            if let BenchPort::Memory { rx, pos } = port {
                rx.clear();
                rx.extend_from_slice(&buf[..n]);
                *pos = 0;
            }
        }
    }

    /// The navigation tick, timed.
    fn timed_nav_tick(&mut self) -> Duration {
        debug_assert!(self.is_nav_tick());
        let now = self.now_us();
        let t0 = Instant::now();
        measured_nav_tick(&mut self.app, &mut self.ports, &mut self.sink, now);
        let dt = t0.elapsed();
        self.ticks += 1;
        dt
    }

    /// One fed navigation cycle: untimed base ticks, a report per sensor, the timed tick.
    fn fed_cycle(&mut self) -> Duration {
        self.skip_to_nav_tick();
        self.feed();
        self.timed_nav_tick()
    }

    /// [`Self::fed_cycle`], not timed and not in `measured_nav_tick`.
    fn untimed_fed_cycle(&mut self) {
        self.skip_to_nav_tick();
        self.feed();
        let now = self.now_us();
        tick(&mut self.app, &mut self.ports, &mut self.sink, now);
        self.ticks += 1;
    }

    /// A navigation tick with nothing received, after an untimed fed one (so the app
    /// stays in Track).
    fn idle_cycle(&mut self) -> Duration {
        self.untimed_fed_cycle();
        self.skip_to_nav_tick();
        self.timed_nav_tick()
    }

    /// A base tick that runs neither the navigation nor the housekeeping group.
    fn base_tick(&mut self) -> Duration {
        if self.is_nav_tick() {
            self.untimed_fed_cycle();
        }
        let now = self.now_us();
        let t0 = Instant::now();
        tick(&mut self.app, &mut self.ports, &mut self.sink, now);
        let dt = t0.elapsed();
        self.ticks += 1;
        dt
    }

    fn assert_tracking(&self) {
        assert_eq!(self.app.mode(), health::Mode::Track, "the app left Track");
    }
}

#[inline(always)]
fn tick(app: &mut App, ports: &mut [BenchPort], sink: &mut CountingSink, now_us: u64) {
    let mut io = Io {
        ports,
        telemetry: sink,
        commands: &mut NoTelecommands,
        gyro: &mut NoChaserRate,
        watchdog: &mut NoWatchdog,
    };
    app.tick(&Clock(now_us), &mut io);
}

/// Calls of [`measured_nav_tick`] (also keeps its body distinct from [`tick`], which
/// the compiler would otherwise merge with it, and callgrind would then collect every tick).
static MEASURED_TICKS: AtomicU64 = AtomicU64::new(0);

/// The measured tick, kept out of line so callgrind can collect exactly it.
#[inline(never)]
fn measured_nav_tick(app: &mut App, ports: &mut [BenchPort], sink: &mut CountingSink, now: u64) {
    tick(black_box(app), ports, sink, now);
    // After the tick, so the tick is not a tail call (callgrind would miss the exit).
    MEASURED_TICKS.fetch_add(1, Ordering::Relaxed);
}

fn bench_cycles(c: &mut Criterion) {
    let mut w = Workload::new(fsw_core::Fusion::Pose);
    c.bench_function("nav_cycle/2x5_beacons", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| w.fed_cycle()).sum())
    });
    w.assert_tracking();
    c.bench_function("nav_cycle/no_input", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| w.idle_cycle()).sum())
    });
    w.assert_tracking();
    c.bench_function("base_tick/idle", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| w.base_tick()).sum())
    });
    w.assert_tracking();
}

criterion_group!(benches, bench_cycles);

/// `--profile N`: N fed cycles outside criterion (for callgrind), then the no-input ones.
fn profile(n: usize, idle: bool, fusion: fsw_core::Fusion) {
    let mut w = Workload::new(fusion);
    let mut total = Duration::ZERO;
    for _ in 0..n {
        total += if idle { w.idle_cycle() } else { w.fed_cycle() };
    }
    w.assert_tracking();
    let s = w.app.snapshot();
    println!(
        "{n} {} cycles ({} measured ticks), {:.1} us mean (wall; meaningless under valgrind); \
         last GLSDC {:?} with {} observations, {} solves; {} packets, {} bytes sent",
        if idle { "no-input" } else { "fed" },
        MEASURED_TICKS.load(Ordering::Relaxed),
        total.as_secs_f64() * 1e6 / n.max(1) as f64,
        s.glsdc,
        s.observations,
        s.solves,
        w.sink.packets,
        w.sink.bytes
    );
}

/// `--sizes`: the app's static footprint and its big parts, this target's layout.
fn sizes() {
    use core::mem::size_of;
    let rows: [(&str, usize); 12] = [
        ("fsw_core::App", size_of::<App>()),
        ("fsw_core::AppConfig", size_of::<AppConfig>()),
        (
            "northstar_driver::Driver",
            size_of::<northstar_driver::Driver>(),
        ),
        (
            "northstar_model::UnitCalibration",
            size_of::<northstar_model::UnitCalibration>(),
        ),
        (
            "northstar_model::CalibrationTable",
            size_of::<CalibrationTable>(),
        ),
        ("glsdc::Geometry", size_of::<glsdc::Geometry>()),
        ("nav_filter::NavFilter", size_of::<nav_filter::NavFilter>()),
        ("health::HealthMonitor", size_of::<health::HealthMonitor>()),
        (
            "telemetry::CalibrationUpload<MAX_TABLE_LEN>",
            size_of::<telemetry::CalibrationUpload<{ fsw_core::app::MAX_TABLE_LEN }>>(),
        ),
        (
            "telemetry::CcsdsFramer",
            size_of::<telemetry::CcsdsFramer>(),
        ),
        (
            "telemetry::MavlinkFramer",
            size_of::<telemetry::MavlinkFramer>(),
        ),
        ("telemetry::TmMessage", size_of::<telemetry::TmMessage>()),
    ];
    println!("size_of on {}:", std::env::consts::ARCH);
    for (name, bytes) in rows {
        println!("  {name:<46} {bytes:>7} B");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--profile") {
        let n = args.get(i + 1).and_then(|v| v.parse().ok()).unwrap_or(200);
        // `--line-of-sight`: the same cycles with `nav.fusion = "line-of-sight"`.
        let fusion = if args.iter().any(|a| a == "--line-of-sight") {
            fsw_core::Fusion::LineOfSight
        } else {
            fsw_core::Fusion::Pose
        };
        profile(n, args.iter().any(|a| a == "--idle"), fusion);
        return;
    }
    if args.iter().any(|a| a == "--sizes") {
        sizes();
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}

//! Processor-in-the-loop: the app on the sensor exchange recorded from a SIL run
//! (`pil-host record`, embedded at build time from `PIL_RECORDING`), replayed at its
//! recorded ticks with the recorded clock; telemetry out of UART0, the figures (instruction
//! counts, stack) on the console (UART4), the exit status by semihosting. Run by
//! tests/pil/run.sh under `qemu-system-arm -machine mps2-an386 -icount shift=0`.
#![no_std]
#![no_main]

use core::fmt::Write as _;
use cortex_m_rt::entry;
use fsw_core::{App, BootError, MAX_SENSORS};
use fsw_mps2_an386::board::{self, Board};
use fsw_mps2_an386::figures::{Figures, TickKind};
use fsw_mps2_an386::stack;
use pil_replay::{Recording, ReplayPort, Replayer};

const RECORDING_LEN: usize = include_bytes!(concat!(env!("OUT_DIR"), "/recording.bin")).len();

/// The recording, in its own section (memory.x) so the flight figure leaves it out.
#[link_section = ".pil_input"]
static RECORDING: [u8; RECORDING_LEN] = *include_bytes!(concat!(env!("OUT_DIR"), "/recording.bin"));

/// Reports on the console and stops with a failure status.
fn fail(b: &mut Board, what: &dyn core::fmt::Display) -> ! {
    let _ = writeln!(b.console, "pil: {what}");
    board::exit(false)
}

/// A boot failure in words, without the numbers the error's own `Display` prints: those
/// are `f64`, and formatting one would link core's float formatting (about 20 KB of flash)
/// into an image that prints no float otherwise. The host replay of the same recording
/// (`pil-host replay`, which tests/pil/run.sh runs first) boots the same configuration
/// and prints the whole error.
struct BootFailureOnTarget(BootError);

impl core::fmt::Display for BootFailureOnTarget {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "the recorded configuration does not boot: ")?;
        match &self.0 {
            BootError::Config(_) => write!(f, "the configuration is invalid")?,
            BootError::Calibration { sensor, .. } => {
                write!(f, "sensors[{sensor}] calibration table is invalid")?
            }
            BootError::Geometry(_) => write!(f, "the GLSDC geometry is refused")?,
            BootError::TooManySensors { found } => {
                write!(f, "{found} sensors configured, more than the app holds")?
            }
        }
        write!(f, " (`pil-host replay` of the recording says why)")
    }
}

/// Boots the app into its static. Not inlined: the `App` (15 KB) is built on the stack and
/// moved, and that frame must be gone before the cycle's stack is measured.
#[inline(never)]
fn boot(b: &mut Board, rec: &Recording<'_>) -> &'static mut App {
    let cfg = match rec.config() {
        Ok(c) => c,
        Err(e) => fail(b, &e),
    };
    let app = match App::new(cfg, &[]) {
        Ok(a) => cortex_m::singleton!(: App = a),
        Err(e) => fail(b, &BootFailureOnTarget(e)),
    };
    match app {
        Some(app) => app,
        None => fail(b, &"the app was already booted"),
    }
}

#[entry]
fn main() -> ! {
    let Some(mut b) = Board::take() else {
        board::exit(false)
    };
    if RECORDING_LEN == 0 {
        fail(
            &mut b,
            &"no recording embedded: build with PIL_RECORDING=<file from pil-host record>",
        );
    }
    let rec = match Recording::parse(&RECORDING) {
        Ok(r) => r,
        Err(e) => fail(&mut b, &e),
    };
    let app = boot(&mut b, &rec);
    let mut figures = Figures::default();
    figures.boot_stack_bytes = stack::high_water_bytes();
    figures.fpu = board::fpu_enabled();
    stack::repaint();
    let _ = writeln!(
        b.console,
        "pil: {} ticks of {} us, {} sensor ports, {} input bytes",
        rec.ticks,
        rec.period_us,
        rec.ports,
        rec.input_bytes()
    );
    let mut ports = [ReplayPort::new(); MAX_SENSORS];
    let ports = &mut ports[..usize::from(rec.ports)];
    if let Err(e) = b.base_tick.start(app.config().rates.base_rate_hz) {
        fail(&mut b, &e);
    }
    #[cfg(feature = "profile")]
    fsw_mps2_an386::profile::start();
    run(&mut b, app, Replayer::new(rec), ports, &mut figures);
    figures.tick_stack_bytes = stack::high_water_bytes();
    figures.divergence = ports.iter().map(|p| p.divergence()).sum();
    #[cfg(feature = "profile")]
    fsw_mps2_an386::profile::dump(&mut b.console);
    let _ = writeln!(b.console, "{figures}");
    board::exit(figures.divergence == 0)
}

/// Every recorded tick, each when the base tick fires (at once after an overrun), timed
/// on the board clock around `App::tick` alone.
fn run<'a>(
    b: &mut Board,
    app: &mut App,
    mut replayer: Replayer<'a>,
    ports: &mut [ReplayPort<'a>],
    figures: &mut Figures,
) {
    while let Some((tick, clock)) = replayer.next_tick(ports) {
        b.base_tick.wait();
        // Sorted by the mode the tick starts in: a warm solve is one begun in Track.
        let mode = app.mode();
        #[cfg(feature = "profile")]
        fsw_mps2_an386::profile::set_sampling(true);
        let start = b.clock.ticks();
        pil_replay::replay_tick(app, &clock, ports, &mut b.telemetry, &mut b.watchdog);
        let counts = b.clock.ticks() - start;
        #[cfg(feature = "profile")]
        fsw_mps2_an386::profile::set_sampling(false);
        let kind = match (
            pil_replay::is_nav_tick(app.config(), tick),
            app.snapshot().solved,
        ) {
            (true, true) if mode == health::Mode::Track => TickKind::TrackNav,
            (true, true) => TickKind::OtherNav,
            _ => TickKind::Other,
        };
        figures.add(tick, kind, mode.code(), counts);
    }
}

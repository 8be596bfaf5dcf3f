//! The flight application on the board: the sensors on UART1-3, telemetry and
//! telecommands on UART0, the rate groups paced by the base tick, time from the board
//! clock. Its configuration is the case study's (`AppConfig::case_study`: two sensors, five
//! beacons) with the Appendix B tables; a mission puts its own here.
#![no_std]
#![no_main]

use core::fmt::Write as _;
use cortex_m_rt::entry;
use fsw_core::hal::NoChaserRate;
use fsw_core::{App, AppConfig, Io};
use fsw_mps2_an386::board::{self, Board, SENSOR_PORTS};

#[entry]
fn main() -> ! {
    let Some(mut b) = Board::take() else {
        board::exit(false)
    };
    let cfg = AppConfig::case_study();
    let sensors = cfg.sensors.len();
    let base_rate_hz = cfg.rates.base_rate_hz;
    if sensors > SENSOR_PORTS {
        let _ = writeln!(
            b.console,
            "flight: {sensors} sensors configured, this board has {SENSOR_PORTS} sensor UARTs"
        );
        board::exit(false);
    }
    let app = match App::new(cfg, &[]) {
        Ok(a) => cortex_m::singleton!(: App = a),
        Err(e) => {
            let _ = writeln!(b.console, "flight: {}", pil_replay::BootFailure(e));
            board::exit(false)
        }
    };
    let Some(app) = app else { board::exit(false) };
    let _ = writeln!(
        b.console,
        "flight: {sensors} sensors, base tick {base_rate_hz} Hz, fpu {}",
        if board::fpu_enabled() { "on" } else { "off" }
    );
    if let Err(e) = b.base_tick.start(base_rate_hz) {
        let _ = writeln!(b.console, "flight: {e}");
        board::exit(false);
    }
    loop {
        b.base_tick.wait();
        let mut io = Io {
            ports: &mut b.sensors[..sensors],
            telemetry: &mut b.telemetry,
            commands: &mut b.commands,
            gyro: &mut NoChaserRate,
            watchdog: &mut b.watchdog,
        };
        app.tick(&b.clock, &mut io);
    }
}

//! `fsw-app run ...`: the flight application in real time against serial devices (the
//! bench), on the same core, drivers and telemetry as the SIL.
//!
//! - Sensors: one POSIX terminal per `--sensor` (a USB-UART adapter or a pseudo-terminal),
//!   raw and non-blocking ([`crate::serial::TtyPort`]); the driver's baud switches reach
//!   the terminal through `SensorPort::set_baud`.
//! - Time: a monotonic clock (`Instant` since start, microseconds), the only time the app
//!   sees. The loop sleeps to absolute deadlines `start + k * base_period`, so ticks do
//!   not drift; a tick that comes late runs at once, and deadlines already missed are
//!   skipped (not run in a burst), which the app's budget monitor counts as a slip.
//! - Telemetry: one UDP datagram per packet to `udp://IP:PORT`, or the packets back to
//!   back in a file; CCSDS (default) or MAVLink framing.
//! - Telecommands: CCSDS TC datagrams on `--commands udp://IP:PORT`, accepted only from
//!   `--allow-commands-from` (the loopback address by default); the app then checks the
//!   APID and CRC and acks or nacks every packet (rejections are counted in housekeeping
//!   `tc_rejected`). Datagrams from any other source never reach the app; they are
//!   counted by the link and reported in the exit summary.
//! - Configuration: `--config FILE` is a TOML [`fsw_core::AppConfig`] laid over the
//!   default (keys it leaves out keep their default values), checked field by field (an
//!   error names the path of the bad field, and unknown keys are refused) and then by
//!   [`fsw_core::AppConfig::validate`] ([`fsw_app::config::load`], in the library so the
//!   fuzz target calls it too). Without it the default is the case study of section VI.B
//!   (SPEC.md 4.1) for the number of sensors given ([`fsw_app::config::default_config`]).
//! - Stop: SIGINT (or `--duration-s`) ends the loop; the app sends a final housekeeping
//!   packet ([`fsw_core::App::shutdown`]) and a one-line summary goes to stderr; exit 0.
//!   Any start-up problem is one line on stderr and exit code 1.

use crate::link::{TelemetryOut, UdpCommands};
use crate::serial::TtyPort;
use fsw_app::config;
use fsw_core::hal::{MonotonicClock, NoChaserRate, NoTelecommands, NoWatchdog, TelecommandSource};
use fsw_core::{App, AppConfig, Io, TmFraming};
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// `fsw-app run`: runs the app in real time against serial devices (UARTs or
/// pseudo-terminals); SIGINT stops it with a final housekeeping packet.
#[derive(Clone, Debug, PartialEq, clap::Args)]
pub struct RunCmd {
    /// Print the default configuration for --sensors N sensors as TOML (a start for
    /// --config) and exit.
    #[arg(long, conflicts_with_all = ["sensor", "telemetry", "framing", "commands", "config", "duration_s"])]
    pub print_config: bool,
    /// Number of sensors of --print-config.
    #[arg(
        long = "sensors",
        id = "sensor_count",
        value_name = "N",
        default_value_t = 2,
        requires = "print_config"
    )]
    pub sensor_count: usize,
    #[command(flatten)]
    pub args: RunArgs,
}

/// The command line of a bench run.
#[derive(Clone, Debug, PartialEq, clap::Args)]
pub struct RunArgs {
    /// Serial device of a sensor, in sensor order (repeat for each sensor).
    #[arg(
        long = "sensor",
        id = "sensor",
        value_name = "PATH",
        required_unless_present = "print_config"
    )]
    pub sensors: Vec<String>,
    /// Where telemetry goes: udp://IP:PORT (one datagram per packet) or a file.
    #[arg(
        long,
        value_name = "udp://IP:PORT|FILE",
        required_unless_present = "print_config"
    )]
    pub telemetry: Option<String>,
    /// Framing override (the configuration's otherwise).
    #[arg(long, value_enum)]
    pub framing: Option<FramingArg>,
    /// Telecommand address to bind, udp://IP:PORT.
    #[arg(long, value_name = "udp://IP:PORT")]
    pub commands: Option<String>,
    /// The one source address allowed to command (the loopback address by default).
    #[arg(long, value_name = "IP", requires = "commands")]
    pub allow_commands_from: Option<IpAddr>,
    /// Configuration file (TOML, laid over the default).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Stop after this many seconds (otherwise at SIGINT).
    #[arg(long, value_name = "S", value_parser = positive_seconds, allow_hyphen_values = true)]
    pub duration_s: Option<f64>,
}

/// Telemetry framing on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FramingArg {
    /// CCSDS Space Packets.
    Ccsds,
    /// MAVLink 2.
    Mavlink,
}

impl From<FramingArg> for TmFraming {
    fn from(f: FramingArg) -> Self {
        match f {
            FramingArg::Ccsds => TmFraming::Ccsds,
            FramingArg::Mavlink => TmFraming::Mavlink,
        }
    }
}

fn positive_seconds(v: &str) -> Result<f64, String> {
    v.parse()
        .ok()
        .filter(|d: &f64| d.is_finite() && *d > 0.0)
        .ok_or_else(|| format!("'{v}' is not a duration: allowed a finite number of seconds > 0"))
}

/// The configuration of a run: the `--config` file laid over the default for the devices
/// given, or that default; then the `--framing` override.
fn load_config(args: &RunArgs) -> Result<AppConfig, String> {
    let mut cfg = match &args.config {
        Some(path) => {
            let origin = path.display().to_string();
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read configuration {origin}: {e}"))?;
            config::load(&text, &origin, args.sensors.len()).map_err(|e| e.to_string())?
        }
        None => config::default_config(args.sensors.len(), TmFraming::Ccsds)
            .map_err(|e| e.to_string())?,
    };
    if let Some(f) = args.framing.map(TmFraming::from) {
        cfg.telemetry.framing = f;
    }
    Ok(cfg)
}

/// The monotonic clock of the host: microseconds since the run started.
#[derive(Clone, Copy, Debug)]
pub struct StdClock {
    start: Instant,
}

impl StdClock {
    /// A clock starting now.
    pub fn new() -> Self {
        Self {
            start: Instant::now(),
        }
    }

    /// The instant of `us` on this clock.
    pub fn instant_at(&self, us: u64) -> Instant {
        self.start + Duration::from_micros(us)
    }
}

impl Default for StdClock {
    fn default() -> Self {
        Self::new()
    }
}

impl MonotonicClock for StdClock {
    fn now_us(&self) -> u64 {
        u64::try_from(self.start.elapsed().as_micros()).unwrap_or(u64::MAX)
    }
}

/// The next absolute deadline after a tick that was due at `due_us` and ended at `now_us`:
/// the next grid point `k * period` that is still ahead (missed ones are skipped, never
/// run back to back; the app counts the gap as a slip).
pub fn next_deadline_us(due_us: u64, now_us: u64, period_us: u64) -> u64 {
    let next = due_us.saturating_add(period_us);
    if next > now_us || period_us == 0 {
        next
    } else {
        // First grid point strictly after now.
        (now_us / period_us + 1) * period_us
    }
}

/// The commands link, or none.
enum Commands {
    Udp(UdpCommands),
    None(NoTelecommands),
}

impl Commands {
    fn source(&mut self) -> &mut dyn TelecommandSource {
        match self {
            Commands::Udp(u) => u,
            Commands::None(n) => n,
        }
    }

    fn rejected_source(&self) -> u64 {
        match self {
            Commands::Udp(u) => u.rejected_source,
            Commands::None(_) => 0,
        }
    }
}

/// The telecommand link of `--commands`, if asked, accepting only the allowed source (the
/// loopback address of the URL's family by default).
fn open_commands(args: &RunArgs) -> Result<Commands, String> {
    let Some(url) = &args.commands else {
        return Ok(Commands::None(NoTelecommands));
    };
    let allowed = args.allow_commands_from.unwrap_or_else(|| {
        if crate::link::parse_udp_url(url).is_some_and(|a| a.is_ipv6()) {
            IpAddr::from(std::net::Ipv6Addr::LOCALHOST)
        } else {
            IpAddr::from(std::net::Ipv4Addr::LOCALHOST)
        }
    });
    let c = UdpCommands::bind(url, allowed)?;
    if let Some(a) = c.local_addr() {
        eprintln!("fsw-app: telecommands on udp://{a}, accepted from {allowed}");
    }
    Ok(Commands::Udp(c))
}

/// Everything a running bench app talks to.
struct Bench {
    ports: Vec<TtyPort>,
    telemetry: TelemetryOut,
    commands: Commands,
    gyro: NoChaserRate,
    watchdog: NoWatchdog,
}

impl Bench {
    /// Opens the devices and links before the app boots, so a bad device or address is
    /// reported before anything runs.
    fn open(args: &RunArgs, tm_url: &str, cfg: &AppConfig) -> Result<Self, String> {
        let mut ports = Vec::with_capacity(args.sensors.len());
        for (path, s) in args.sensors.iter().zip(cfg.sensors.iter()) {
            ports.push(TtyPort::open(path, s.driver.baud)?);
        }
        Ok(Self {
            ports,
            telemetry: TelemetryOut::open(tm_url)?,
            commands: open_commands(args)?,
            gyro: NoChaserRate,
            watchdog: NoWatchdog,
        })
    }

    fn io(&mut self) -> Io<'_, TtyPort> {
        Io {
            ports: &mut self.ports,
            telemetry: &mut self.telemetry,
            commands: self.commands.source(),
            gyro: &mut self.gyro,
            watchdog: &mut self.watchdog,
        }
    }

    /// Ticks `app` on the absolute grid of `period_us` until `stop` is set or the clock
    /// reaches `end_us`; returns the ticks run.
    fn run_until(
        &mut self,
        app: &mut App,
        clock: &StdClock,
        period_us: u64,
        end_us: Option<u64>,
        stop: &AtomicBool,
    ) -> u64 {
        let mut due_us = 0u64;
        let mut ticks = 0u64;
        while !stop.load(Ordering::SeqCst) && end_us.is_none_or(|e| due_us < e) {
            let now = clock.now_us();
            if now < due_us {
                std::thread::sleep(clock.instant_at(due_us) - clock.instant_at(now));
                continue;
            }
            app.tick(clock, &mut self.io());
            ticks += 1;
            due_us = next_deadline_us(due_us, clock.now_us(), period_us);
        }
        ticks
    }

    /// The one-line exit summary.
    fn summary(&self, app: &App, ticks: u64) -> String {
        let l = app.link_counters();
        let s = app.cycle_stats();
        let lines: Vec<String> = self
            .ports
            .iter()
            .map(|p| {
                let baud = p.speed().map_or("?".to_string(), |b| b.to_string());
                match p.baud_errors() {
                    0 => format!("{} at {baud} baud", p.path()),
                    n => format!("{} at {baud} baud ({n} refused baud changes)", p.path()),
                }
            })
            .collect();
        format!(
            "fsw-app: stopped after {ticks} ticks: mode {:?}, tm sent {} dropped {}, tc accepted {} rejected {}, \
             datagrams from other sources {}, max cycle {} us, overruns {}, slips {}; {}",
            app.mode(),
            l.tm_sent,
            l.tm_dropped,
            l.tc_accepted,
            l.tc_rejected,
            self.commands.rejected_source(),
            s.max_us,
            s.overruns,
            s.slips,
            lines.join(", ")
        )
    }
}

/// `fsw-app run`.
pub fn run(cmd: &RunCmd) -> Result<(), String> {
    if cmd.print_config {
        let cfg = config::default_config(cmd.sensor_count, TmFraming::Ccsds)
            .map_err(|e| e.to_string())?;
        return crate::print(&config::config_to_toml(&cfg).map_err(|e| e.to_string())?);
    }
    let args = &cmd.args;
    // clap makes --telemetry required unless --print-config.
    let tm_url = args.telemetry.as_deref().ok_or("--telemetry is needed")?;
    let cfg = load_config(args)?;
    let mut bench = Bench::open(args, tm_url, &cfg)?;
    let period_us = cfg.rates.base_period_us();
    let mut app = App::new(cfg, &[]).map_err(|e| e.to_string())?;

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))
            .map_err(|e| format!("cannot install the SIGINT handler: {e}"))?;
    }
    let clock = StdClock::new();
    let end_us = args
        .duration_s
        .map(|s| (s * 1e6).min(u64::MAX as f64) as u64);
    eprintln!(
        "fsw-app: running {} sensor(s), base tick {period_us} us, telemetry to {}",
        bench.ports.len(),
        tm_url
    );
    let ticks = bench.run_until(&mut app, &clock, period_us, end_us, &stop);
    app.shutdown(clock.now_us(), &mut bench.io());
    bench.telemetry.flush()?;
    eprintln!("{}", bench.summary(&app, ticks));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, clap::Parser)]
    struct Top {
        #[command(flatten)]
        run: RunCmd,
    }

    fn parse_args(s: &str) -> Result<RunArgs, clap::Error> {
        let words = std::iter::once("run").chain(s.split_whitespace());
        Ok(<Top as clap::Parser>::try_parse_from(words)?.run.args)
    }

    #[test]
    fn arguments_parse_and_bad_ones_are_refused() {
        let a = parse_args(
            "--sensor /dev/a --sensor /dev/b --telemetry udp://127.0.0.1:5000 --framing mavlink \
             --commands udp://127.0.0.1:5001 --allow-commands-from 127.0.0.2 --duration-s 2.5",
        )
        .unwrap();
        assert_eq!(a.sensors, vec!["/dev/a", "/dev/b"]);
        assert_eq!(a.framing, Some(FramingArg::Mavlink));
        assert_eq!(a.allow_commands_from, Some("127.0.0.2".parse().unwrap()));
        assert_eq!(a.duration_s, Some(2.5));
        for bad in [
            "--telemetry x",
            "--sensor /dev/a",
            "--sensor /dev/a --telemetry x --framing xml",
            "--sensor /dev/a --telemetry x --duration-s -1",
            "--sensor /dev/a --telemetry x --allow-commands-from 127.0.0.1",
            "--sensor /dev/a --telemetry x --allow-commands-from nobody --commands udp://127.0.0.1:1",
            "--sensor /dev/a --telemetry x --bogus",
        ] {
            assert!(parse_args(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn deadlines_stay_on_the_grid_and_skip_missed_ticks() {
        assert_eq!(next_deadline_us(0, 300, 20_000), 20_000);
        assert_eq!(next_deadline_us(20_000, 39_999, 20_000), 40_000);
        // Late by more than a period: the missed grid points are skipped.
        assert_eq!(next_deadline_us(20_000, 95_000, 20_000), 100_000);
        assert_eq!(next_deadline_us(20_000, 100_000, 20_000), 120_000);
    }
}

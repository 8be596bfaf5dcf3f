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
//!   [`fsw_core::AppConfig::validate`]. Without it the default is the case study of
//!   section VI.B (SPEC.md 4.1) for the number of sensors given (see [`default_config`]).
//! - Stop: SIGINT (or `--duration-s`) ends the loop; the app sends a final housekeeping
//!   packet ([`fsw_core::App::shutdown`]) and a one-line summary goes to stderr; exit 0.
//!   Any start-up problem is one line on stderr and exit code 1.

use crate::link::{TelemetryOut, UdpCommands};
use crate::serial::TtyPort;
use fsw_core::hal::{MonotonicClock, NoChaserRate, NoTelecommands, NoWatchdog, TelecommandSource};
use fsw_core::{App, AppConfig, Io, SensorSetup, TmFraming};
use nav_types::units::inches_to_metres;
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The case study's sensor baseline (X_d = [+-5 0 0] in), inches.
pub const CASE_STUDY_BASELINE_IN: f64 = 10.0;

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

/// The default configuration for `sensors` sensors: [`AppConfig::case_study`] (section
/// VI.B, SPEC.md 4.1, in metres: beacons R1..R5 of eqs 6.10-6.14 on the Table XII ids,
/// Table XI/XII driver settings at 115200 baud, 50 Hz base tick, 5 Hz navigation, 1 Hz
/// housekeeping, Table XIV noise), with the sensors on the chaser's X axis 10 in apart,
/// centred on the origin, `A_d` = identity, unit ids 0, 1, ... (two sensors: exactly the
/// case study's X_d = [+5 0 0] and [-5 0 0] in; one: at the origin), and the framing asked.
pub fn default_config(sensors: usize, framing: TmFraming) -> Result<AppConfig, String> {
    if sensors == 0 || sensors > fsw_core::MAX_SENSORS {
        return Err(format!(
            "the app takes 1 to {} sensors, not {sensors}",
            fsw_core::MAX_SENSORS
        ));
    }
    let mut cfg = AppConfig::case_study();
    let template = cfg
        .sensors
        .first()
        .cloned()
        .ok_or("the case-study configuration has no sensor")?;
    cfg.sensors.clear();
    let centre = (sensors as f64 - 1.0) / 2.0;
    for k in 0..sensors {
        let x_in = (centre - k as f64) * CASE_STUDY_BASELINE_IN;
        let _ = cfg.sensors.push(SensorSetup {
            unit_id: k as u32,
            position_m: [inches_to_metres(x_in), 0.0, 0.0],
            ..template.clone()
        });
    }
    cfg.health.sensor_count = sensors as u8;
    cfg.telemetry.framing = framing;
    cfg.validate().map_err(|e| e.to_string())?;
    Ok(cfg)
}

/// Keys present in `input` that deserialising into the configuration ignored (typos),
/// found by comparing the input's tables with the parsed configuration written back out.
fn unknown_keys(input: &toml::Value, parsed: &toml::Value, path: &str, out: &mut Vec<String>) {
    match (input, parsed) {
        (toml::Value::Table(a), toml::Value::Table(b)) => {
            for (k, v) in a {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match b.get(k) {
                    Some(w) => unknown_keys(v, w, &p, out),
                    None => out.push(p),
                }
            }
        }
        (toml::Value::Array(a), toml::Value::Array(b)) => {
            for (i, (v, w)) in a.iter().zip(b).enumerate() {
                unknown_keys(v, w, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// Lays `over` onto `base`: tables key by key, arrays of tables element by element (an
/// element beyond the base's takes the base's last one as its defaults; the array takes
/// the length of `over`), anything else replaced.
fn merge_onto(base: &mut toml::Value, over: toml::Value) {
    use toml::Value;
    match (base, over) {
        (Value::Table(b), Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(bv) => merge_onto(bv, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (Value::Array(b), Value::Array(o))
            if !b.is_empty() && b.iter().chain(o.iter()).all(Value::is_table) =>
        {
            let template = b.last().cloned().unwrap_or(Value::Boolean(false));
            let merged = o
                .into_iter()
                .enumerate()
                .map(|(i, v)| {
                    let mut e = b.get(i).cloned().unwrap_or_else(|| template.clone());
                    merge_onto(&mut e, v);
                    e
                })
                .collect();
            *b = merged;
        }
        (b, o) => *b = o,
    }
}

/// Parses a TOML [`AppConfig`] laid over `base` (keys the file leaves out keep the base's
/// values, so a bench file holds only what differs, typically the mounts and the target)
/// and validates it. `origin` names the file in errors, which are one line and name the
/// path of the bad field.
pub fn parse_config(text: &str, origin: &str, base: &AppConfig) -> Result<AppConfig, String> {
    let line_of = |offset: usize| text[..offset.min(text.len())].matches('\n').count() + 1;
    let input: toml::Value = toml::from_str(text).map_err(|e| {
        let at = e
            .span()
            .map_or(String::new(), |s| format!(":{}", line_of(s.start)));
        format!("{origin}{at}: {}", e.message().trim())
    })?;
    let mut merged = toml::Value::try_from(base).map_err(|e| format!("{origin}: {e}"))?;
    merge_onto(&mut merged, input.clone());
    let cfg: AppConfig = serde_path_to_error::deserialize(merged).map_err(|e| {
        let path = e.path().to_string();
        format!("{origin}: {path}: {}", e.into_inner().message().trim())
    })?;
    let back = toml::Value::try_from(&cfg).map_err(|e| format!("{origin}: {e}"))?;
    let mut unknown = Vec::new();
    unknown_keys(&input, &back, "", &mut unknown);
    if !unknown.is_empty() {
        return Err(format!("{origin}: unknown key(s) {}", unknown.join(", ")));
    }
    cfg.validate().map_err(|e| format!("{origin}: {e}"))?;
    // Frequency ids are checked against Table XXV as they are deserialised (nav-types).
    Ok(cfg)
}

/// The configuration as TOML (what `--print-config` writes).
pub fn config_to_toml(cfg: &AppConfig) -> Result<String, String> {
    toml::to_string(cfg).map_err(|e| format!("cannot write the configuration as TOML: {e}"))
}

fn load_config(args: &RunArgs) -> Result<AppConfig, String> {
    let mut cfg = match &args.config {
        Some(path) => {
            let origin = path.display().to_string();
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read configuration {origin}: {e}"))?;
            let base = default_config(args.sensors.len(), TmFraming::Ccsds)?;
            let cfg = parse_config(&text, &origin, &base)?;
            if cfg.sensors.len() != args.sensors.len() {
                return Err(format!(
                    "{origin}: configures {} sensor(s) but {} --sensor device(s) were given",
                    cfg.sensors.len(),
                    args.sensors.len()
                ));
            }
            cfg
        }
        None => default_config(args.sensors.len(), TmFraming::Ccsds)?,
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

/// `fsw-app run`.
pub fn run(cmd: &RunCmd) -> Result<(), String> {
    if cmd.print_config {
        let toml = config_to_toml(&default_config(cmd.sensor_count, TmFraming::Ccsds)?)?;
        return crate::print(&toml);
    }
    let args = &cmd.args;
    // clap makes --telemetry required unless --print-config.
    let tm_url = args.telemetry.as_deref().ok_or("--telemetry is needed")?;
    let cfg = load_config(args)?;

    // Everything outside is opened before the app boots, so a bad device or address is
    // reported before anything runs.
    let mut ports = Vec::with_capacity(args.sensors.len());
    for (path, s) in args.sensors.iter().zip(cfg.sensors.iter()) {
        ports.push(TtyPort::open(path, s.driver.baud)?);
    }
    let mut telemetry = TelemetryOut::open(tm_url)?;
    let mut commands = match &args.commands {
        Some(url) => {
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
            Commands::Udp(c)
        }
        None => Commands::None(NoTelecommands),
    };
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
        ports.len(),
        tm_url
    );

    let mut due_us = 0u64;
    let mut ticks = 0u64;
    while !stop.load(Ordering::SeqCst) && end_us.is_none_or(|e| due_us < e) {
        let now = clock.now_us();
        if now < due_us {
            std::thread::sleep(clock.instant_at(due_us) - clock.instant_at(now));
            continue;
        }
        let mut io = Io {
            ports: &mut ports,
            telemetry: &mut telemetry,
            commands: commands.source(),
            gyro: &mut NoChaserRate,
            watchdog: &mut NoWatchdog,
        };
        app.tick(&clock, &mut io);
        ticks += 1;
        due_us = next_deadline_us(due_us, clock.now_us(), period_us);
    }

    let mut io = Io {
        ports: &mut ports,
        telemetry: &mut telemetry,
        commands: commands.source(),
        gyro: &mut NoChaserRate,
        watchdog: &mut NoWatchdog,
    };
    app.shutdown(clock.now_us(), &mut io);
    telemetry.flush()?;
    let l = app.link_counters();
    let s = app.cycle_stats();
    let lines: Vec<String> = ports
        .iter()
        .map(|p| {
            let baud = p.speed().map_or("?".to_string(), |b| b.to_string());
            match p.baud_errors() {
                0 => format!("{} at {baud} baud", p.path()),
                n => format!("{} at {baud} baud ({n} refused baud changes)", p.path()),
            }
        })
        .collect();
    eprintln!(
        "fsw-app: stopped after {ticks} ticks: mode {:?}, tm sent {} dropped {}, tc accepted {} rejected {}, \
         datagrams from other sources {}, max cycle {} us, overruns {}, slips {}; {}",
        app.mode(),
        l.tm_sent,
        l.tm_dropped,
        l.tc_accepted,
        l.tc_rejected,
        commands.rejected_source(),
        s.max_us,
        s.overruns,
        s.slips,
        lines.join(", ")
    );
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
    fn default_config_is_the_case_study_in_metres() {
        let c = default_config(2, TmFraming::Ccsds).unwrap();
        assert_eq!(c, AppConfig::case_study());
        assert_eq!(c.sensors[0].position_m, [0.127, 0.0, 0.0]);
        assert_eq!(c.sensors[1].position_m, [-0.127, 0.0, 0.0]);
        assert_eq!(c.beacons[0].position_m, [0.0, 0.0, -0.127]);
        assert_eq!(c.beacons[1].position_m, [-0.0635, 0.0, 0.0]);
        assert_eq!(c.beacons.len(), 5);
        assert_eq!(c.rates.nav_period_us(), 200_000);
        assert_eq!(c.sensors[0].driver.baud, 115_200);
        let one = default_config(1, TmFraming::Mavlink).unwrap();
        assert_eq!(one.sensors[0].position_m, [0.0; 3]);
        assert_eq!(one.health.sensor_count, 1);
        let three = default_config(3, TmFraming::Ccsds).unwrap();
        assert_eq!(three.sensors[2].position_m, [-0.254, 0.0, 0.0]);
        assert_eq!(three.sensors[2].unit_id, 2);
        assert_eq!(one.telemetry.framing, TmFraming::Mavlink);
        assert!(default_config(0, TmFraming::Ccsds).is_err());
        assert!(default_config(fsw_core::MAX_SENSORS + 1, TmFraming::Ccsds).is_err());
    }

    #[test]
    fn config_round_trips_through_toml() {
        let c = default_config(2, TmFraming::Ccsds).unwrap();
        let text = config_to_toml(&c).unwrap();
        assert_eq!(parse_config(&text, "x.toml", &c).unwrap(), c);
    }

    #[test]
    fn example_config_file_is_the_default_for_two_sensors() {
        let text = include_str!("../config/bench-2-sensors.toml");
        let d = default_config(2, TmFraming::Ccsds).unwrap();
        // Laid over the one-sensor default it must still give the two-sensor case study:
        // the file carries the whole geometry.
        let one = default_config(1, TmFraming::Ccsds).unwrap();
        let mut c = parse_config(text, "bench-2-sensors.toml", &one).unwrap();
        c.health.sensor_count = 2;
        assert_eq!(c, d);
    }

    #[test]
    fn a_partial_file_keeps_the_defaults_it_leaves_out() {
        let base = default_config(2, TmFraming::Ccsds).unwrap();
        let text = "[[sensors]]\nposition_m = [0.2, 0.0, 0.0]\n[[sensors]]\nunit_id = 7\n\
                    [sensors.driver]\nbaud = 57600\n[telemetry]\nframing = \"Mavlink\"\n";
        let c = parse_config(text, "p.toml", &base).unwrap();
        assert_eq!(c.sensors[0].position_m, [0.2, 0.0, 0.0]);
        assert_eq!(c.sensors[0].unit_id, 0);
        assert_eq!(c.sensors[1].unit_id, 7);
        assert_eq!(c.sensors[1].driver.baud, 57_600);
        assert_eq!(c.sensors[1].driver.beacons, base.sensors[1].driver.beacons);
        assert_eq!(c.sensors[1].position_m, base.sensors[1].position_m);
        assert_eq!(c.telemetry.framing, TmFraming::Mavlink);
        assert_eq!(c.filter, base.filter);
        // One sensor in the file: one sensor configured (and health must say so).
        let e = parse_config("[[sensors]]\nunit_id = 3\n", "p.toml", &base).unwrap_err();
        assert!(e.contains("health.sensor_count"), "{e}");
        let typo = parse_config(
            "[[sensors]]\nposition = [0.0, 0.0, 0.0]\n[[sensors]]\n",
            "p.toml",
            &base,
        );
        assert!(typo
            .unwrap_err()
            .contains("unknown key(s) sensors[0].position"));
    }

    #[test]
    fn config_errors_name_the_bad_field() {
        let c = default_config(2, TmFraming::Ccsds).unwrap();
        let text = config_to_toml(&c).unwrap();
        let bad_type = text.replacen("base_rate_hz = 50", "base_rate_hz = \"fast\"", 1);
        let e = parse_config(&bad_type, "x.toml", &c).unwrap_err();
        assert!(e.contains("x.toml: rates.base_rate_hz"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        let typo = text.replacen("nav_divisor", "nav_divisr", 1);
        let e = parse_config(&typo, "x.toml", &c).unwrap_err();
        assert!(e.contains("nav_divis"), "{e}");
        let bad_baud = text.replacen("baud = 115200", "baud = 300", 1);
        let e = parse_config(&bad_baud, "x.toml", &c).unwrap_err();
        assert!(
            e.contains("sensors[0].driver: baud rate 300 is not one of Table XI"),
            "{e}"
        );
        let extra = format!("{text}\n[surprise]\nx = 1\n");
        let e = parse_config(&extra, "x.toml", &c).unwrap_err();
        assert!(e.contains("unknown key(s) surprise"), "{e}");
        let bad_id = text
            .replace("beacons = [0, 1, 2, 3, 4]", "beacons = [0, 1, 2, 3]")
            .replacen("frequency = 4", "frequency = 200", 1);
        let e = parse_config(&bad_id, "x.toml", &c).unwrap_err();
        assert!(e.contains("beacons[4].frequency: frequency id 200"), "{e}");
        let e = parse_config("rates = [", "x.toml", &c).unwrap_err();
        assert!(e.starts_with("x.toml:1:"), "{e}");
        assert!(!e.contains('\n'), "{e}");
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

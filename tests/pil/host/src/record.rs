//! Recording: a SIL run (real flight core, emulated Northstars over the real protocol)
//! with each sensor port tapped, so every byte the app read or wrote is kept with the tick
//! at which it moved (the `pil-replay` format).

use crate::AppendSink;
use fsw_core::hal::{NoChaserRate, NoTelecommands, NoWatchdog};
use fsw_core::{App, AppConfig, Io};
use pil_replay::{chunk_header, header_bytes, Direction, TickClock};
use sil::backend::{EmuSensor, FswBackend, TmDecoder};
use sil::{
    FlightSetup, FlightUnderTest, Framing, SensorSetup, SilBackend, SilError, SimSerialPort,
};
use std::sync::{Arc, Mutex};

/// What a recorded run kept: the exchange, and whatever made it unusable.
#[derive(Debug, Default)]
pub struct Log {
    /// Chunks in the `pil-replay` layout, in (tick, direction, port) order.
    pub chunks: Vec<u8>,
    /// The app configuration, postcard-encoded.
    pub config: Vec<u8>,
    /// Base period, µs.
    pub period_us: u64,
    /// Ticks recorded.
    pub ticks: u32,
    /// Sensor ports.
    pub ports: u8,
    /// The first reason the run cannot be replayed, if any.
    pub problem: Option<String>,
}

impl Log {
    /// The whole recording file.
    pub fn file_bytes(&self) -> Result<Vec<u8>, String> {
        if let Some(p) = &self.problem {
            return Err(p.clone());
        }
        let period = u32::try_from(self.period_us)
            .map_err(|_| format!("base period {} µs does not fit the format", self.period_us))?;
        let mut out =
            Vec::with_capacity(pil_replay::HEADER_LEN + self.config.len() + self.chunks.len());
        out.extend_from_slice(&header_bytes(
            self.ports,
            period,
            self.ticks,
            self.config.len() as u32,
        ));
        out.extend_from_slice(&self.config);
        out.extend_from_slice(&self.chunks);
        Ok(out)
    }

    fn push_chunk(&mut self, tick: u32, direction: Direction, port: u8, bytes: &[u8]) {
        if bytes.is_empty() {
            return;
        }
        let Ok(len) = u16::try_from(bytes.len()) else {
            self.problem.get_or_insert(format!(
                "tick {tick}: {} bytes on port {port} in one tick, the format holds at most 65535",
                bytes.len()
            ));
            return;
        };
        self.chunks
            .extend_from_slice(&chunk_header(tick, direction, port, len));
        self.chunks.extend_from_slice(bytes);
    }
}

/// The real backend with the flight core's ports tapped.
pub struct RecordingBackend {
    /// The SIL's backend (emulators, decoder, the app's tables).
    pub inner: FswBackend,
    /// Where the exchange goes (shared with the flight under test the run loop owns).
    pub log: Arc<Mutex<Log>>,
}

/// The flight core, its ports tapped.
pub struct RecordingFlight {
    app: App,
    log: Arc<Mutex<Log>>,
    read: Vec<Vec<u8>>,
    written: Vec<Vec<u8>>,
}

/// A SIL port that keeps a copy of every byte moved through it.
struct TapPort<'a> {
    port: &'a mut SimSerialPort,
    read: &'a mut Vec<u8>,
    written: &'a mut Vec<u8>,
}

impl embedded_io::ErrorType for TapPort<'_> {
    type Error = core::convert::Infallible;
}

impl embedded_io::Read for TapPort<'_> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        let n = self.port.read(buf);
        self.read.extend_from_slice(&buf[..n]);
        Ok(n)
    }
}

impl embedded_io::ReadReady for TapPort<'_> {
    fn read_ready(&mut self) -> Result<bool, Self::Error> {
        embedded_io::ReadReady::read_ready(self.port)
    }
}

impl embedded_io::Write for TapPort<'_> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Self::Error> {
        let n = self.port.write(buf);
        self.written.extend_from_slice(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

impl fsw_core::SensorPort for TapPort<'_> {
    fn set_baud(&mut self, baud: u32) {
        self.port.set_baud(baud);
    }
}

impl FlightUnderTest for RecordingFlight {
    fn step(&mut self, now_us: u64, ports: &mut [SimSerialPort], telemetry: &mut Vec<u8>) {
        let mut log = lock(&self.log);
        let tick = log.ticks;
        if now_us != u64::from(tick) * log.period_us {
            let period = log.period_us;
            log.problem.get_or_insert(format!(
                "tick {tick} at {now_us} µs, not at tick x {period} µs: the replay clock would differ"
            ));
        }
        let mut taps: Vec<TapPort<'_>> = ports
            .iter_mut()
            .zip(self.read.iter_mut().zip(self.written.iter_mut()))
            .map(|(port, (read, written))| TapPort {
                port,
                read,
                written,
            })
            .collect();
        let mut io = Io {
            ports: &mut taps,
            telemetry: &mut AppendSink(telemetry),
            commands: &mut NoTelecommands,
            gyro: &mut NoChaserRate,
            watchdog: &mut NoWatchdog,
        };
        self.app.tick(&TickClock(now_us), &mut io);
        for (dir, bufs) in [
            (Direction::FromSensor, &mut self.read),
            (Direction::ToSensor, &mut self.written),
        ] {
            for (port, bytes) in bufs.iter_mut().enumerate() {
                log.push_chunk(tick, dir, port as u8, bytes);
                bytes.clear();
            }
        }
        log.ticks += 1;
    }
}

fn encode_config(cfg: &AppConfig) -> Result<Vec<u8>, SilError> {
    let mut buf = vec![0u8; 1 << 16];
    let n = postcard::to_slice(cfg, &mut buf)
        .map_err(|e| SilError::Setup(format!("app configuration does not encode: {e}")))?
        .len();
    buf.truncate(n);
    Ok(buf)
}

impl SilBackend for RecordingBackend {
    type Flight = RecordingFlight;
    type Sensor = EmuSensor;
    type Decoder = TmDecoder;

    fn flight(&self, setup: &FlightSetup, framing: Framing) -> Result<RecordingFlight, SilError> {
        if !self.inner.telecommands.is_empty() {
            return Err(SilError::Setup(
                "a PIL recording carries no telecommands".into(),
            ));
        }
        let mut cfg = sil::backend::app_config(setup, framing)?;
        if let Some(t) = self.inner.tweak {
            t(&mut cfg);
        }
        let ports = cfg.sensors.len();
        {
            let mut log = lock(&self.log);
            *log = Log {
                config: encode_config(&cfg)?,
                period_us: cfg.rates.base_period_us(),
                ports: ports as u8,
                ..Log::default()
            };
        }
        let app = App::new(cfg, &self.inner.app_tables)
            .map_err(|e| SilError::Setup(format!("app boot: {e:?}")))?;
        Ok(RecordingFlight {
            app,
            log: Arc::clone(&self.log),
            read: vec![Vec::with_capacity(512); ports],
            written: vec![Vec::with_capacity(64); ports],
        })
    }

    fn sensor(&self, setup: &SensorSetup, seed: u64) -> Result<EmuSensor, SilError> {
        self.inner.sensor(setup, seed)
    }

    fn decoder(&self, framing: Framing) -> TmDecoder {
        self.inner.decoder(framing)
    }
}

/// The log, even if a panicking thread poisoned it (the run is single-threaded).
pub fn lock(log: &Mutex<Log>) -> std::sync::MutexGuard<'_, Log> {
    log.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Runs `scenario` with `seed` on the SIL with the app's ports tapped: the recording file
/// and the run (its telemetry is what a faithful replay reproduces).
pub fn record(scenario: &sil::Scenario, seed: u64) -> Result<(Vec<u8>, sil::RunOutput), String> {
    let log = Arc::new(Mutex::new(Log::default()));
    let backend = RecordingBackend {
        inner: FswBackend::default(),
        log: Arc::clone(&log),
    };
    let run = sil::run_scenario_with(&backend, scenario, seed, Framing::Ccsds)
        .map_err(|e| e.to_string())?;
    let bytes = lock(&log).file_bytes()?;
    Ok((bytes, run))
}

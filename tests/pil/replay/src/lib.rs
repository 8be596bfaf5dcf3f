//! Processor-in-the-loop input: the app<->sensor exchange of a SIL run, recorded tick by
//! tick, and replayed into `fsw-core` so that the host build and the flight image see the
//! same bytes at the same ticks with the same clock readings (no_std, no heap).
//!
//! The app is deterministic given its inputs per tick, so replaying, at tick `k`, exactly
//! the bytes each sensor port let the app read at tick `k` of the recorded run reproduces
//! the run. The app also writes configuration commands to the sensors; a pure replay cannot
//! answer them, so the recording keeps what the app wrote at each tick and the replay port
//! compares it byte for byte: any divergence is counted ([`ReplayPort::divergence`]), and a
//! replay with divergence is not the recorded run.
//!
//! The format (little-endian), written by `tests/pil/host` and embedded in the image:
//! - header ([`HEADER_LEN`] bytes): magic [`MAGIC`], version `u16` ([`VERSION`]), ports `u8`,
//!   reserved `u8`, base period `u32` µs, ticks `u32`, configuration length `u32`;
//! - the app configuration, postcard-encoded [`fsw_core::AppConfig`];
//! - chunks, each [`CHUNK_HEADER_LEN`] bytes of tick `u32`, [`Direction`] `u8`, port `u8`,
//!   length `u16`, then the bytes; in strictly increasing (tick, direction, port) order, so at
//!   most one chunk per tick, direction and port.
//!
//! Tick `k` runs at `k` x base period µs (the SIL's clock: frozen for the whole tick).
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use core::convert::Infallible;
use core::fmt;
use fsw_core::hal::{MonotonicClock, NoChaserRate, NoTelecommands, TelemetrySink, Watchdog};
use fsw_core::{App, AppConfig, Io, MAX_SENSORS};

/// First bytes of a recording.
pub const MAGIC: [u8; 8] = *b"NSPILREC";
/// The format version this crate reads and writes.
pub const VERSION: u16 = 1;
/// Bytes of the header before the configuration.
pub const HEADER_LEN: usize = 24;
/// Bytes of a chunk header.
pub const CHUNK_HEADER_LEN: usize = 8;

/// Which way a chunk's bytes went.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Direction {
    /// Sensor to app: what the app read from the port in that tick.
    FromSensor = 0,
    /// App to sensor: what the app wrote to the port in that tick.
    ToSensor = 1,
}

impl Direction {
    fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::FromSensor),
            1 => Some(Self::ToSensor),
            _ => None,
        }
    }
}

/// Why a recording was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatError {
    /// The bytes end inside a field.
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its byte offset.
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Bytes left.
        available: usize,
    },
    /// Not a recording.
    Magic {
        /// The first eight bytes found.
        found: [u8; 8],
    },
    /// A version this build does not read.
    Version {
        /// Version found.
        found: u16,
    },
    /// A header field out of its range.
    Header {
        /// The field.
        field: &'static str,
        /// Value found.
        found: u32,
        /// Smallest allowed.
        min: u32,
        /// Largest allowed.
        max: u32,
    },
    /// The configuration does not decode as an `AppConfig`.
    Config {
        /// Its length, bytes.
        len: usize,
    },
    /// A chunk field out of its range.
    Chunk {
        /// Byte offset of the chunk.
        offset: usize,
        /// The field.
        field: &'static str,
        /// Value found.
        found: u32,
        /// Largest allowed.
        max: u32,
    },
    /// A chunk not after the one before it in (tick, direction, port) order.
    Order {
        /// Byte offset of the chunk.
        offset: usize,
        /// Its tick.
        tick: u32,
        /// The previous chunk's tick.
        previous_tick: u32,
    },
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Truncated {
                field,
                offset,
                needed,
                available,
            } => write!(
                f,
                "recording truncated: {field} at byte {offset} needs {needed} bytes, {available} left"
            ),
            Self::Magic { found } => write!(
                f,
                "not a PIL recording: first bytes {found:02x?}, expected {MAGIC:02x?} (\"NSPILREC\")"
            ),
            Self::Version { found } => write!(
                f,
                "recording version {found}, this build reads version {VERSION}"
            ),
            Self::Header {
                field,
                found,
                min,
                max,
            } => write!(
                f,
                "recording header: {field} is {found}, allowed {min}..={max}"
            ),
            Self::Config { len } => write!(
                f,
                "recording configuration ({len} bytes at byte {HEADER_LEN}) is not a postcard AppConfig of this build"
            ),
            Self::Chunk {
                offset,
                field,
                found,
                max,
            } => write!(
                f,
                "recording chunk at byte {offset}: {field} is {found}, allowed 0..={max}"
            ),
            Self::Order {
                offset,
                tick,
                previous_tick,
            } => write!(
                f,
                "recording chunk at byte {offset} (tick {tick}) is not after the previous one (tick {previous_tick}) in (tick, direction, port) order"
            ),
        }
    }
}

fn field<const N: usize>(
    bytes: &[u8],
    offset: usize,
    name: &'static str,
) -> Result<[u8; N], FormatError> {
    bytes
        .get(offset..offset.saturating_add(N))
        .and_then(|s| s.try_into().ok())
        .ok_or(FormatError::Truncated {
            field: name,
            offset,
            needed: N,
            available: bytes.len().saturating_sub(offset),
        })
}

/// `e` with its chunk offset made absolute (chunk offsets are relative to the first chunk).
fn shift(e: FormatError, base: usize) -> FormatError {
    match e {
        FormatError::Truncated {
            field,
            offset,
            needed,
            available,
        } => FormatError::Truncated {
            field,
            offset: base + offset,
            needed,
            available,
        },
        FormatError::Chunk {
            offset,
            field,
            found,
            max,
        } => FormatError::Chunk {
            offset: base + offset,
            field,
            found,
            max,
        },
        other => other,
    }
}

/// The header bytes of a recording with these fields.
pub fn header_bytes(ports: u8, period_us: u32, ticks: u32, config_len: u32) -> [u8; HEADER_LEN] {
    let mut h = [0u8; HEADER_LEN];
    h[..8].copy_from_slice(&MAGIC);
    h[8..10].copy_from_slice(&VERSION.to_le_bytes());
    h[10] = ports;
    h[12..16].copy_from_slice(&period_us.to_le_bytes());
    h[16..20].copy_from_slice(&ticks.to_le_bytes());
    h[20..24].copy_from_slice(&config_len.to_le_bytes());
    h
}

/// The header bytes of one chunk.
pub fn chunk_header(tick: u32, direction: Direction, port: u8, len: u16) -> [u8; CHUNK_HEADER_LEN] {
    let mut h = [0u8; CHUNK_HEADER_LEN];
    h[..4].copy_from_slice(&tick.to_le_bytes());
    h[4] = direction as u8;
    h[5] = port;
    h[6..8].copy_from_slice(&len.to_le_bytes());
    h
}

/// One chunk of a checked recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Chunk<'a> {
    /// Tick at which the bytes moved.
    pub tick: u32,
    /// Which way.
    pub direction: Direction,
    /// Sensor port index.
    pub port: u8,
    /// The bytes.
    pub bytes: &'a [u8],
}

/// A checked recording (every field and chunk validated by [`Recording::parse`]).
#[derive(Clone, Copy, Debug)]
pub struct Recording<'a> {
    /// Sensor ports.
    pub ports: u8,
    /// Base period, µs.
    pub period_us: u32,
    /// Ticks recorded.
    pub ticks: u32,
    config: &'a [u8],
    chunks: &'a [u8],
}

impl<'a> Recording<'a> {
    /// Checks a whole recording: header, configuration bounds and every chunk.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, FormatError> {
        let magic: [u8; 8] = field(bytes, 0, "magic")?;
        if magic != MAGIC {
            return Err(FormatError::Magic { found: magic });
        }
        let version = u16::from_le_bytes(field(bytes, 8, "version")?);
        if version != VERSION {
            return Err(FormatError::Version { found: version });
        }
        let [ports] = field(bytes, 10, "ports")?;
        if ports == 0 || usize::from(ports) > MAX_SENSORS {
            return Err(FormatError::Header {
                field: "ports",
                found: u32::from(ports),
                min: 1,
                max: MAX_SENSORS as u32,
            });
        }
        let period_us = u32::from_le_bytes(field(bytes, 12, "base period")?);
        if !(1_000..=1_000_000).contains(&period_us) {
            return Err(FormatError::Header {
                field: "base period (µs)",
                found: period_us,
                min: 1_000,
                max: 1_000_000,
            });
        }
        let ticks = u32::from_le_bytes(field(bytes, 16, "ticks")?);
        let config_len = u32::from_le_bytes(field(bytes, 20, "configuration length")?) as usize;
        let config_end = HEADER_LEN.saturating_add(config_len);
        let config = bytes
            .get(HEADER_LEN..config_end)
            .ok_or(FormatError::Truncated {
                field: "configuration",
                offset: HEADER_LEN,
                needed: config_len,
                available: bytes.len().saturating_sub(HEADER_LEN),
            })?;
        let rec = Self {
            ports,
            period_us,
            ticks,
            config,
            chunks: bytes.get(config_end..).unwrap_or(&[]),
        };
        rec.check_chunks(config_end)?;
        Ok(rec)
    }

    /// Walks every chunk once: fields in range, order strict.
    fn check_chunks(&self, base: usize) -> Result<(), FormatError> {
        let mut at = 0usize;
        let mut previous: Option<(u32, u8, u8)> = None;
        while at < self.chunks.len() {
            let offset = base + at;
            let (chunk, next) = self.read_chunk(at).map_err(|e| shift(e, base))?;
            let range = |field, found: u32, max: u32| FormatError::Chunk {
                offset,
                field,
                found,
                max,
            };
            if chunk.tick >= self.ticks {
                return Err(range("tick", chunk.tick, self.ticks.saturating_sub(1)));
            }
            if chunk.port >= self.ports {
                return Err(range(
                    "port",
                    u32::from(chunk.port),
                    u32::from(self.ports) - 1,
                ));
            }
            let key = (chunk.tick, chunk.direction as u8, chunk.port);
            if let Some(p) = previous.filter(|p| *p >= key) {
                return Err(FormatError::Order {
                    offset,
                    tick: chunk.tick,
                    previous_tick: p.0,
                });
            }
            previous = Some(key);
            at = next;
        }
        Ok(())
    }

    /// The chunk at `at` (relative to the first chunk) and where the next one starts.
    fn read_chunk(&self, at: usize) -> Result<(Chunk<'a>, usize), FormatError> {
        let h: [u8; CHUNK_HEADER_LEN] = field(self.chunks, at, "chunk header")?;
        let tick = u32::from_le_bytes([h[0], h[1], h[2], h[3]]);
        let direction = Direction::from_code(h[4]).ok_or(FormatError::Chunk {
            offset: at,
            field: "direction",
            found: u32::from(h[4]),
            max: Direction::ToSensor as u32,
        })?;
        let len = usize::from(u16::from_le_bytes([h[6], h[7]]));
        let start = at + CHUNK_HEADER_LEN;
        let bytes = self
            .chunks
            .get(start..start + len)
            .ok_or(FormatError::Truncated {
                field: "chunk bytes",
                offset: start,
                needed: len,
                available: self.chunks.len().saturating_sub(start),
            })?;
        let chunk = Chunk {
            tick,
            direction,
            port: h[5],
            bytes,
        };
        Ok((chunk, start + len))
    }

    /// The app configuration the recorded run booted with.
    pub fn config(&self) -> Result<AppConfig, FormatError> {
        postcard::from_bytes(self.config).map_err(|_| FormatError::Config {
            len: self.config.len(),
        })
    }

    /// Sensor-to-app bytes in the whole recording.
    pub fn input_bytes(&self) -> usize {
        self.iter()
            .filter(|c| c.direction == Direction::FromSensor)
            .map(|c| c.bytes.len())
            .sum()
    }

    fn iter(&self) -> impl Iterator<Item = Chunk<'a>> + '_ {
        let mut at = 0;
        core::iter::from_fn(move || {
            let (chunk, next) = self.read_chunk(at).ok()?;
            at = next;
            Some(chunk)
        })
    }
}

/// A sensor port replaying one sensor's side of the recorded exchange.
#[derive(Clone, Copy, Debug, Default)]
pub struct ReplayPort<'a> {
    input: &'a [u8],
    expected: &'a [u8],
    written: usize,
    divergence: u32,
    baud: u32,
}

impl<'a> ReplayPort<'a> {
    /// An idle port.
    pub const fn new() -> Self {
        Self {
            input: &[],
            expected: &[],
            written: 0,
            divergence: 0,
            baud: 0,
        }
    }

    /// Bytes by which the app's traffic differed from the recording so far: recorded input
    /// the app left unread at the end of its tick, written bytes that differ from, exceed or
    /// fall short of what the recorded app wrote in that tick.
    pub fn divergence(&self) -> u32 {
        self.divergence
    }

    /// The baud the app last set (0 before it set one).
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Closes the tick: what the app did not read, and what it did not write, diverged.
    fn end_tick(&mut self) {
        let missing = self.expected.len().saturating_sub(self.written);
        let unread = self.input.len();
        self.divergence = self
            .divergence
            .saturating_add((missing + unread).min(u32::MAX as usize) as u32);
        self.input = &[];
        self.expected = &[];
        self.written = 0;
    }
}

impl embedded_io::ErrorType for ReplayPort<'_> {
    type Error = Infallible;
}

impl embedded_io::Read for ReplayPort<'_> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        let n = buf.len().min(self.input.len());
        let (now, rest) = self.input.split_at(n);
        buf[..n].copy_from_slice(now);
        self.input = rest;
        Ok(n)
    }
}

impl embedded_io::ReadReady for ReplayPort<'_> {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(!self.input.is_empty())
    }
}

impl embedded_io::Write for ReplayPort<'_> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        let expected = self.expected.get(self.written..).unwrap_or(&[]);
        let same = buf.iter().zip(expected).filter(|(a, b)| a == b).count();
        let differing = buf.len() - same;
        self.divergence = self
            .divergence
            .saturating_add(differing.min(u32::MAX as usize) as u32);
        self.written = self.written.saturating_add(buf.len());
        Ok(buf.len())
    }

    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

impl fsw_core::SensorPort for ReplayPort<'_> {
    fn set_baud(&mut self, baud: u32) {
        self.baud = baud;
    }
}

/// The clock of a replayed tick: the recorded run's time, frozen for the whole tick (as the
/// SIL's clock is), so the app's cycle monitor sees the same readings on every build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TickClock(pub u64);

impl MonotonicClock for TickClock {
    fn now_us(&self) -> u64 {
        self.0
    }
}

/// Steps through a recording tick by tick, loading each port with its tick's bytes.
#[derive(Clone, Debug)]
pub struct Replayer<'a> {
    rec: Recording<'a>,
    at: usize,
    tick: u32,
}

impl<'a> Replayer<'a> {
    /// At tick 0 of `rec`.
    pub fn new(rec: Recording<'a>) -> Self {
        Self {
            rec,
            at: 0,
            tick: 0,
        }
    }

    /// The recording.
    pub fn recording(&self) -> &Recording<'a> {
        &self.rec
    }

    /// Closes the previous tick on `ports` and loads the next one's bytes; its number and
    /// time, or `None` after the last tick.
    pub fn next_tick(&mut self, ports: &mut [ReplayPort<'a>]) -> Option<(u32, TickClock)> {
        for p in ports.iter_mut() {
            p.end_tick();
        }
        let tick = self.tick;
        if tick >= self.rec.ticks {
            return None;
        }
        while let Ok((chunk, next)) = self.rec.read_chunk(self.at) {
            if chunk.tick != tick {
                break;
            }
            if let Some(p) = ports.get_mut(usize::from(chunk.port)) {
                match chunk.direction {
                    Direction::FromSensor => p.input = chunk.bytes,
                    Direction::ToSensor => p.expected = chunk.bytes,
                }
            }
            self.at = next;
        }
        self.tick += 1;
        let now = u64::from(tick) * u64::from(self.rec.period_us);
        Some((tick, TickClock(now)))
    }
}

/// One replayed tick of `app`: the recorded sensor bytes in, no telecommands, no gyro.
pub fn replay_tick(
    app: &mut App,
    clock: &TickClock,
    ports: &mut [ReplayPort<'_>],
    telemetry: &mut dyn TelemetrySink,
    watchdog: &mut dyn Watchdog,
) {
    let mut io = Io {
        ports,
        telemetry,
        commands: &mut NoTelecommands,
        gyro: &mut NoChaserRate,
        watchdog,
    };
    app.tick(clock, &mut io);
}

/// Whether tick `tick` runs the navigation group (`fsw_core::executive::RateGroups`: tick 0
/// and every `nav_divisor`-th after it).
pub fn is_nav_tick(cfg: &AppConfig, tick: u32) -> bool {
    tick.is_multiple_of(u32::from(cfg.rates.nav_divisor.max(1)))
}

/// Why the recorded configuration did not boot.
#[derive(Clone, Copy, Debug)]
pub struct BootFailure(pub fsw_core::BootError);

impl fmt::Display for BootFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "the recorded configuration does not boot: {}", self.0)
    }
}

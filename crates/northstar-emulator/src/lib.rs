//! Emulated Northstar II sensor (std; for the SIL and the tests).
//!
//! It speaks the project's protocol (`northstar_driver::protocol`) over an in-memory
//! duplex line ([`pipe`]), obeys every command (baud and sensitivity included; in auto
//! mode it switches levels like the real sensor to stay out of saturation), and produces
//! measurement reports from the beacons the SIL hands it each step:
//!
//! 1. mean raw X, Y, I from the detailed forward model, eqs 5.10-5.18 and B.2-B.4
//!    (`northstar_model::forward_m`, with the cell normals of each level evaluated once)
//!    with the level's calibration table;
//! 2. the power-cycle shift in force (section V.A.2, eq 5.9: X, Y offsets of the whole
//!    field, sigma 46.5 / 50.3 raw, intensity scaled by 1 + 1 % N(0,1)), drawn at every
//!    restart and exposed as ground truth by [`Emulator::current_bias`];
//! 3. correlated X, Y, I noise of eqs 5.2 and 5.6-5.8 (`noise::sample_xyi`) from a seeded
//!    ChaCha generator, scaled by `noise_scale` and, in frequency division (several
//!    beacons on at once, section V.C), inflated by `inflation` with a common-mode
//!    component of correlation `correlation` between the beacons of one report (the
//!    dissertation gives no model: SPEC.md section 3 asks for an inflation);
//! 4. saturation (section V.A.3): above `noise::saturation_intensity_raw(level)` the
//!    intensity clips and X, Y shrink toward the centre by the same ratio (the cells
//!    clip, the normalised difference collapses; a documented choice);
//! 5. the intensity scale divider (Table XI) relative to the calibration's 10 (Table
//!    XII), then quantisation and saturation to i16 / u16.
//!
//! Timing follows `northstar_driver::timing`: a cycle every `beacons * N / 150 kHz +
//! 16.7 ms`, each byte 10 bit times at the baud in force; a report that finds the
//! previous one still on the wire is dropped (its sequence number consumed). All
//! randomness comes from ChaCha streams seeded by `seed`: same inputs, same bytes.

pub mod pipe;

use embedded_io::Write as _;
use nalgebra::Vector3;
use nav_types::{FrequencyId, SensitivityLevel};
use northstar_driver::config::{
    INTENSITY_SCALE_CALIBRATED, POWER_ON_BAUD, SAMPLES_DEFAULT, SAMPLES_MAX, SAMPLES_MIN,
    SUPPORTED_BAUDS,
};
use northstar_driver::protocol::{
    encode_frame, Command, Message, NackReason, RawBeacon, RawReport, Response, Sensitivity,
    FIRMWARE_REVISION_TABLE_XI, MAX_FRAME, MIN_BEACONS,
};
use northstar_driver::{timing, Parsed, Parser};
use northstar_model::noise;
use northstar_model::{forward_m_with_normals, LedEmitter, RawXyi, UnitCalibration};
use pipe::PipeEnd;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

pub use pipe::duplex;

/// A beacon the sensor can see this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeaconInView {
    /// Its modulation frequency.
    pub frequency: FrequencyId,
    /// Position in the sensor N frame, metres.
    pub position_n_m: Vector3<f64>,
    /// Its LED (power and axis, N frame).
    pub led: LedEmitter,
}

/// How the beacons share the sensor (section V.C).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Division {
    /// One beacon lit at a time: Tables XIII-XIV noise, independent between beacons.
    TimeDivision,
    /// All beacons lit at once: noise standard deviations times `inflation` (>= 1), with
    /// a common-mode share `correlation` (0..1) between the beacons of one report.
    FrequencyDivision {
        /// Factor on every standard deviation.
        inflation: f64,
        /// Correlation coefficient of the noise between beacons of one report.
        correlation: f64,
    },
}

/// The whole-field shift in force since the last start (section V.A.2, eq 5.9).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PowerCycleBias {
    /// Added to every raw X.
    pub x_raw: f64,
    /// Added to every raw Y.
    pub y_raw: f64,
    /// Multiplies every raw intensity.
    pub intensity_factor: f64,
}

impl PowerCycleBias {
    /// No shift (the calibration's own start-up).
    pub const ZERO: Self = Self {
        x_raw: 0.0,
        y_raw: 0.0,
        intensity_factor: 1.0,
    };
}

/// A fault the emulator can be made to show.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Fault {
    /// The next `count` reports are measured but never sent (sequence numbers consumed):
    /// the dissertation's intermittent missing packets (section IV.C).
    LoseReports {
        /// How many.
        count: u32,
    },
    /// One bit flipped in each of the next `count` bytes sent.
    CorruptBytes {
        /// How many bytes.
        count: u32,
    },
    /// The next `count` report frames are cut to their first `keep_bytes` bytes.
    TruncateFrames {
        /// How many frames.
        count: u32,
        /// Bytes kept of each.
        keep_bytes: u8,
    },
    /// No output and no answers for `duration_us`, configuration kept.
    Silent {
        /// Duration.
        duration_us: u64,
    },
    /// Power off for `off_us`, then a fresh start: banner at 1200 baud, configuration
    /// lost, sequence from 0, a new power-cycle shift drawn from eq 5.9.
    PowerCycle {
        /// Time off.
        off_us: u64,
    },
    /// A bright IR source: every LED power times `gain` for `duration_us` (drives the
    /// sensor into saturation, section V.A.3).
    Bright {
        /// Power factor.
        gain: f64,
        /// Duration.
        duration_us: u64,
    },
    /// The sensor repeats its last report's values for `duration_us` (sequence numbers
    /// still advance).
    Stuck {
        /// Duration.
        duration_us: u64,
    },
}

/// A fault at a scripted time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScheduledFault {
    /// When, on the simulated clock.
    pub at_us: u64,
    /// What.
    pub fault: Fault,
}

/// Everything that defines one emulated unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmulatorConfig {
    /// The unit's calibration (all four levels).
    pub calibration: UnitCalibration,
    /// Factor on the noise standard deviations (1 = Table XIV; see
    /// `northstar_model::noise::NoiseLevel::sigma_scale` for the case study's 0.3 deg).
    pub noise_scale: f64,
    /// Time or frequency division.
    pub division: Division,
    /// Seed of every random draw.
    pub seed: u64,
    /// Firmware revision reported (Table XI: 205).
    pub firmware_revision: u16,
    /// The shift at the first start (zero: the start-up the calibration was made in).
    pub initial_bias: PowerCycleBias,
    /// Time from power-on to the banner, microseconds.
    pub boot_time_us: u64,
    /// Scripted faults (any order; applied in time order).
    pub faults: Vec<ScheduledFault>,
}

impl EmulatorConfig {
    /// Appendix B calibration, Table XIV noise, time division, no faults.
    pub fn appendix_b(seed: u64) -> Self {
        Self {
            calibration: UnitCalibration::appendix_b(),
            noise_scale: 1.0,
            division: Division::TimeDivision,
            seed,
            firmware_revision: FIRMWARE_REVISION_TABLE_XI,
            initial_bias: PowerCycleBias::ZERO,
            boot_time_us: 50_000,
            faults: Vec::new(),
        }
    }
}

/// Why an emulator configuration was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EmulatorError {
    /// The calibration failed validation.
    #[error("the emulated unit's calibration: {0}")]
    Calibration(#[source] northstar_model::CalibrationError),
    /// Noise scale negative or not finite.
    #[error("noise scale is {0}, allowed finite and at least 0")]
    NoiseScale(f64),
    /// Inflation below 1 or correlation outside 0..1.
    #[error("frequency division: inflation must be at least 1 and correlation from 0 to 1")]
    Division,
    /// A fault with a non-finite or non-positive parameter.
    #[error("the fault scheduled at {} us has a non-finite or non-positive parameter", .0.at_us)]
    Fault(ScheduledFault),
}

/// The sensor's settings (Table XI), as the emulated firmware holds them.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorSettings {
    /// Sensitivity mode.
    pub sensitivity: Sensitivity,
    /// Level in force (auto mode moves it).
    pub level: SensitivityLevel,
    /// Samples per measurement.
    pub samples: u16,
    /// Baud in force.
    pub baud: u32,
    /// Intensity scale divider.
    pub intensity_scale: u16,
    /// Autocalibration.
    pub autocalibration: bool,
    /// Beacon set.
    pub beacons: Vec<FrequencyId>,
    /// Continuous report.
    pub continuous: bool,
}

impl SensorSettings {
    /// Power-on defaults: Table XI (auto, N = 4500, 1200 baud, scale 1, autocalibration
    /// on); beacon set the first two ids and continuous off are choices (the table is
    /// silent), level 1 the choice for auto's starting level.
    pub fn power_on() -> Self {
        Self {
            sensitivity: Sensitivity::Auto,
            level: SensitivityLevel::L1,
            samples: SAMPLES_DEFAULT,
            baud: POWER_ON_BAUD,
            intensity_scale: 1,
            autocalibration: true,
            beacons: [0u8, 1]
                .iter()
                .filter_map(|&i| FrequencyId::new(i))
                .collect(),
            continuous: false,
        }
    }
}

/// Ground-truth counts of what the emulator did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// Measurement cycles completed (sequence numbers used).
    pub cycles: u64,
    /// Report frames put on the wire (whole or truncated).
    pub reports_sent: u64,
    /// Reports dropped because the previous one was still on the wire.
    pub dropped_line_busy: u64,
    /// Reports dropped by [`Fault::LoseReports`].
    pub dropped_fault: u64,
    /// Bytes corrupted by [`Fault::CorruptBytes`].
    pub bytes_corrupted: u64,
    /// Frames truncated by [`Fault::TruncateFrames`].
    pub frames_truncated: u64,
    /// Starts (power-on and every power cycle or reset).
    pub starts: u64,
    /// Commands decoded.
    pub commands: u64,
    /// Commands refused.
    pub nacks: u64,
    /// Level switches made in auto mode.
    pub auto_level_switches: u64,
    /// Beacon readings clipped by saturation.
    pub saturated_readings: u64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Power {
    Off { until_us: u64 },
    Booting { banner_at_us: u64 },
    On,
}

#[derive(Clone, Debug)]
struct TxFrame {
    bytes: Vec<u8>,
    baud: u32,
    is_report: bool,
    ready_us: u64,
}

#[derive(Clone, Debug)]
struct OnWire {
    frame: TxFrame,
    start_us: u64,
    sent: usize,
}

/// One emulated Northstar II.
#[derive(Debug)]
pub struct Emulator {
    cfg: EmulatorConfig,
    /// The cell normals (eq 5.18) of each level's table, evaluated once (index = level).
    normals: [[Vector3<f64>; 4]; 4],
    port: PipeEnd,
    host: PipeEnd,
    parser: Parser<Command>,
    settings: SensorSettings,
    power: Power,
    bias: PowerCycleBias,
    noise_rng: ChaCha20Rng,
    fault_rng: ChaCha20Rng,
    faults: VecDeque<ScheduledFault>,
    seq: u16,
    next_cycle_end_us: Option<u64>,
    query_pending: bool,
    tx: VecDeque<TxFrame>,
    wire: Option<OnWire>,
    line_free_us: u64,
    lose_reports: u32,
    corrupt_bytes: u32,
    truncate: (u32, u8),
    silent_until_us: u64,
    bright: (f64, u64),
    stuck_until_us: u64,
    last_beacons: Option<heapless::Vec<RawBeacon, 5>>,
    stats: EmulatorStats,
}

/// Standard normal draw by Box-Muller (one of the pair; determinism over speed).
fn normal(rng: &mut ChaCha20Rng) -> f64 {
    // u1 in (0, 1] so the log is finite.
    let u1 = ((rng.random::<u64>() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64);
    let u2 = (rng.random::<u64>() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn quantise_i16(v: f64) -> i16 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
    }
}

fn quantise_u16(v: f64) -> u16 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(0.0, u16::MAX as f64) as u16
    }
}

/// Saturation of section V.A.3 at `sat`: intensity clips, X and Y shrink by the same
/// ratio. Returns the reading and whether it clipped.
pub fn saturate(raw: RawXyi, sat: f64) -> (RawXyi, bool) {
    if raw.i > sat && raw.i > 0.0 {
        let k = sat / raw.i;
        (
            RawXyi {
                x: raw.x * k,
                y: raw.y * k,
                i: sat,
            },
            true,
        )
    } else {
        (raw, false)
    }
}

/// Auto-mode level choice after a cycle whose brightest beacon read `max_i_raw` at
/// `level`: one level less sensitive at 90 % of the level's saturation, one more
/// sensitive when the brightest would read under half of that level's saturation
/// (Table XV scale factors convert between levels; the gap is the hysteresis).
pub fn auto_level(level: SensitivityLevel, max_i_raw: f64) -> SensitivityLevel {
    if max_i_raw >= 0.9 * noise::saturation_intensity_raw(level) {
        if let Some(l) = level.less_sensitive() {
            return l;
        }
    }
    if let Some(m) = level.more_sensitive() {
        let predicted =
            max_i_raw * noise::intensity_scale_factor(level) / noise::intensity_scale_factor(m);
        if predicted < 0.5 * noise::saturation_intensity_raw(m) {
            return m;
        }
    }
    level
}

impl Emulator {
    /// A powered-off unit that starts (banner after `boot_time_us`) at the first step.
    pub fn new(cfg: EmulatorConfig) -> Result<Self, EmulatorError> {
        cfg.calibration
            .validate()
            .map_err(EmulatorError::Calibration)?;
        if !(cfg.noise_scale.is_finite() && cfg.noise_scale >= 0.0) {
            return Err(EmulatorError::NoiseScale(cfg.noise_scale));
        }
        if let Division::FrequencyDivision {
            inflation,
            correlation,
        } = cfg.division
        {
            if !(inflation.is_finite() && inflation >= 1.0 && (0.0..=1.0).contains(&correlation)) {
                return Err(EmulatorError::Division);
            }
        }
        for f in &cfg.faults {
            if let Fault::Bright { gain, .. } = f.fault {
                if !(gain.is_finite() && gain > 0.0) {
                    return Err(EmulatorError::Fault(*f));
                }
            }
        }
        let mut faults: Vec<ScheduledFault> = cfg.faults.clone();
        faults.sort_by_key(|f| f.at_us); // stable: same-time faults keep script order
        let (host, port) = duplex(POWER_ON_BAUD);
        Ok(Self {
            noise_rng: ChaCha20Rng::seed_from_u64(cfg.seed),
            fault_rng: ChaCha20Rng::seed_from_u64(cfg.seed ^ 0x9E37_79B9_7F4A_7C15),
            bias: cfg.initial_bias,
            faults: faults.into(),
            normals: cfg.calibration.tables.each_ref().map(|t| t.cell_normals()),
            cfg,
            port,
            host,
            parser: Parser::new(),
            settings: SensorSettings::power_on(),
            power: Power::Off { until_us: 0 },
            seq: 0,
            next_cycle_end_us: None,
            query_pending: false,
            tx: VecDeque::new(),
            wire: None,
            line_free_us: 0,
            lose_reports: 0,
            corrupt_bytes: 0,
            truncate: (0, 0),
            silent_until_us: 0,
            bright: (1.0, 0),
            stuck_until_us: 0,
            last_beacons: None,
            stats: EmulatorStats::default(),
        })
    }

    /// The host's end of the serial line (clone it freely; it starts at 1200 baud).
    pub fn host_port(&self) -> PipeEnd {
        self.host.clone()
    }

    /// Ground truth: the power-cycle shift in force.
    pub fn current_bias(&self) -> PowerCycleBias {
        self.bias
    }

    /// Ground truth: the sensor's settings.
    pub fn settings(&self) -> &SensorSettings {
        &self.settings
    }

    /// Ground truth: what the emulator did.
    pub fn stats(&self) -> EmulatorStats {
        self.stats
    }

    /// Whether the unit is powered and running.
    pub fn is_on(&self) -> bool {
        self.power == Power::On
    }

    /// Whether [`Self::step`] at `now_us` may look at the beacons it is handed: only a
    /// measurement cycle that ends by `now_us` reads them, and a cycle is always scheduled
    /// at least one cycle period (> 16.7 ms) ahead, so one that ends within a step was
    /// already pending before it. Faults and commands in the step can only cancel it, so
    /// `false` is exact and `true` conservative. A caller whose beacons are expensive to
    /// compute (the SIL truth) may pass an empty list when this is `false`: the bytes the
    /// emulator produces are the same.
    pub fn measurement_due(&self, now_us: u64) -> bool {
        self.next_cycle_end_us.is_some_and(|end| end <= now_us)
    }

    /// Applies a fault now (as if scripted at `now_us`).
    pub fn inject(&mut self, fault: Fault, now_us: u64) {
        match fault {
            Fault::LoseReports { count } => self.lose_reports += count,
            Fault::CorruptBytes { count } => self.corrupt_bytes += count,
            Fault::TruncateFrames { count, keep_bytes } => self.truncate = (count, keep_bytes),
            Fault::Silent { duration_us } => {
                self.silent_until_us = now_us.saturating_add(duration_us)
            }
            Fault::PowerCycle { off_us } => self.power_off(now_us, off_us),
            Fault::Bright { gain, duration_us } => {
                if gain.is_finite() && gain > 0.0 {
                    self.bright = (gain, now_us.saturating_add(duration_us));
                }
            }
            Fault::Stuck { duration_us } => {
                self.stuck_until_us = now_us.saturating_add(duration_us)
            }
        }
    }

    fn power_off(&mut self, now_us: u64, off_us: u64) {
        self.power = Power::Off {
            until_us: now_us.saturating_add(off_us),
        };
        self.tx.clear();
        self.wire = None;
        self.next_cycle_end_us = None;
        self.query_pending = false;
        self.parser = Parser::new();
        // Eq 5.9: the next start shifts the whole field.
        self.bias = PowerCycleBias {
            x_raw: noise::SIGMA_XBIAS_RAW * normal(&mut self.fault_rng),
            y_raw: noise::SIGMA_YBIAS_RAW * normal(&mut self.fault_rng),
            intensity_factor: 1.0 + noise::K_SIGMA_B * normal(&mut self.fault_rng),
        };
    }

    /// Advances the unit to `now_us` with `beacons` in view: applies due faults, boots,
    /// reads and obeys commands, completes measurement cycles, and puts due bytes on the
    /// line. Call it at the SIL's rate; bytes are timed exactly regardless of the rate.
    pub fn step(&mut self, now_us: u64, beacons: &[BeaconInView]) {
        while self.faults.front().is_some_and(|f| f.at_us <= now_us) {
            if let Some(f) = self.faults.pop_front() {
                self.inject(f.fault, f.at_us);
            }
        }
        match self.power {
            Power::Off { until_us } => {
                // Whatever the host sends to a dead sensor is lost.
                let _ = self.port.drain();
                if now_us < until_us {
                    return;
                }
                self.power = Power::Booting {
                    banner_at_us: until_us.saturating_add(self.cfg.boot_time_us),
                };
                self.settings = SensorSettings::power_on();
                self.seq = 0;
                self.last_beacons = None;
                self.stats.starts += 1;
                self.line_free_us = until_us;
                self.step(now_us, beacons);
                return;
            }
            Power::Booting { banner_at_us } => {
                let _ = self.port.drain();
                if now_us < banner_at_us {
                    return;
                }
                self.power = Power::On;
                self.queue(
                    &Response::Banner {
                        revision: self.cfg.firmware_revision,
                    },
                    banner_at_us,
                    false,
                );
            }
            Power::On => {}
        }
        if now_us < self.silent_until_us {
            let _ = self.port.drain();
            return;
        }
        self.read_commands(now_us);
        self.run_cycles(now_us, beacons);
        self.transmit(now_us);
    }

    fn queue<M: Message>(&mut self, msg: &M, ready_us: u64, is_report: bool) {
        let mut buf = [0u8; MAX_FRAME];
        if let Some(n) = encode_frame(msg, &mut buf) {
            self.tx.push_back(TxFrame {
                bytes: buf[..n].to_vec(),
                baud: self.settings.baud,
                is_report,
                ready_us,
            });
        }
    }

    fn read_commands(&mut self, now_us: u64) {
        self.port.set_baud(self.settings.baud);
        let bytes = self.port.drain();
        let mut cmds = Vec::new();
        self.parser.feed(&bytes, |p| cmds.push(p));
        for p in cmds {
            match p {
                Parsed::Frame(c) => self.obey(c, now_us),
                Parsed::Fault(northstar_driver::FrameFault::BadPayload { frame_type }) => {
                    self.nack(frame_type, NackReason::Malformed, now_us)
                }
                Parsed::Fault(_) => {}
            }
        }
    }

    fn ack(&mut self, command: u8, now_us: u64) {
        self.queue(&Response::Ack { command }, now_us, false);
    }

    fn nack(&mut self, command: u8, reason: NackReason, now_us: u64) {
        self.stats.nacks += 1;
        self.queue(&Response::Nack { command, reason }, now_us, false);
    }

    fn obey(&mut self, c: Command, now_us: u64) {
        self.stats.commands += 1;
        let t = c.frame_type();
        match c {
            Command::SetSensitivity(m) => {
                self.settings.sensitivity = m;
                if let Sensitivity::Fixed(l) = m {
                    self.settings.level = l;
                }
                self.ack(t, now_us);
            }
            Command::SetSamples(n) if (SAMPLES_MIN..=SAMPLES_MAX).contains(&n) => {
                self.settings.samples = n;
                self.ack(t, now_us);
            }
            Command::SetBaud(b) if SUPPORTED_BAUDS.contains(&b) => {
                // Ack at the old rate, then switch (frames queued later use the new one).
                self.ack(t, now_us);
                self.settings.baud = b;
            }
            Command::SetIntensityScale(d) if d >= 1 => {
                self.settings.intensity_scale = d;
                self.ack(t, now_us);
            }
            Command::SetAutocalibration(on) => {
                self.settings.autocalibration = on;
                self.ack(t, now_us);
            }
            Command::SetBeacons(ids) => {
                let parsed: Option<Vec<FrequencyId>> =
                    ids.iter().map(|&i| FrequencyId::new(i)).collect();
                let ok = parsed.filter(|p| {
                    p.len() >= MIN_BEACONS && p.iter().enumerate().all(|(i, f)| !p[..i].contains(f))
                });
                match ok {
                    Some(p) => {
                        self.settings.beacons = p;
                        self.ack(t, now_us);
                    }
                    None => self.nack(t, NackReason::OutOfRange, now_us),
                }
            }
            Command::SetContinuous(on) => {
                self.settings.continuous = on;
                if on && self.next_cycle_end_us.is_none() {
                    self.next_cycle_end_us = Some(now_us + self.cycle_us());
                }
                self.ack(t, now_us);
            }
            Command::Query => {
                if self.next_cycle_end_us.is_none() {
                    self.next_cycle_end_us = Some(now_us + self.cycle_us());
                }
                self.query_pending = true;
            }
            Command::GetFirmware => {
                let revision = self.cfg.firmware_revision;
                self.queue(&Response::Firmware { revision }, now_us, false);
            }
            Command::Reset => {
                self.ack(t, now_us);
                // Let the ack out, then restart as from power-on.
                self.transmit(now_us + 100_000);
                self.power_off(now_us, 0);
            }
            _ => self.nack(t, NackReason::OutOfRange, now_us),
        }
    }

    fn cycle_us(&self) -> u64 {
        timing::cycle_period_us(self.settings.beacons.len(), self.settings.samples)
    }

    fn run_cycles(&mut self, now_us: u64, beacons: &[BeaconInView]) {
        let mut guard = 0;
        while let Some(end) = self.next_cycle_end_us {
            if end > now_us || guard > 64 {
                break;
            }
            guard += 1;
            let report = self.measure(end, beacons);
            self.stats.cycles += 1;
            self.seq = self.seq.wrapping_add(1);
            self.deliver(report, end);
            self.query_pending = false;
            self.next_cycle_end_us = if self.settings.continuous {
                Some(end + self.cycle_us())
            } else {
                None
            };
        }
    }

    fn deliver(&mut self, report: RawReport, at_us: u64) {
        if self.lose_reports > 0 {
            self.lose_reports -= 1;
            self.stats.dropped_fault += 1;
            return;
        }
        let busy = self.tx.iter().any(|f| f.is_report)
            || self.wire.as_ref().is_some_and(|w| {
                w.frame.is_report
                    && w.start_us + timing::wire_time_us(w.frame.bytes.len(), w.frame.baud) > at_us
            });
        if busy {
            self.stats.dropped_line_busy += 1;
            return;
        }
        self.queue(&Response::Report(report), at_us, true);
        if self.truncate.0 > 0 {
            self.truncate.0 -= 1;
            let keep = self.truncate.1 as usize;
            if let Some(f) = self.tx.back_mut() {
                f.bytes.truncate(keep);
            }
            self.stats.frames_truncated += 1;
        }
        self.stats.reports_sent += 1;
    }

    fn measure(&mut self, at_us: u64, beacons: &[BeaconInView]) -> RawReport {
        let level = self.settings.level;
        let stuck = at_us < self.stuck_until_us;
        if let (true, Some(last)) = (stuck, self.last_beacons.clone()) {
            return RawReport {
                seq: self.seq,
                beacons: last,
            };
        }
        let table = *self.cfg.calibration.table(level);
        // index() is 0..=3 by construction (as in `UnitCalibration::table`).
        let normals = self.normals[level.index()];
        let gain = if at_us < self.bright.1 {
            self.bright.0
        } else {
            1.0
        };
        let (scale, rho) = match self.cfg.division {
            Division::TimeDivision => (self.cfg.noise_scale, 0.0),
            Division::FrequencyDivision {
                inflation,
                correlation,
            } => (self.cfg.noise_scale * inflation, correlation),
        };
        let common = [
            normal(&mut self.noise_rng),
            normal(&mut self.noise_rng),
            normal(&mut self.noise_rng),
        ];
        let sat = noise::saturation_intensity_raw(level);
        let divider_ratio =
            INTENSITY_SCALE_CALIBRATED as f64 / self.settings.intensity_scale as f64;
        let mut out = heapless::Vec::new();
        let mut max_i = 0.0f64;
        for &f in &self.settings.beacons.clone() {
            let own = [
                normal(&mut self.noise_rng),
                normal(&mut self.noise_rng),
                normal(&mut self.noise_rng),
            ];
            let mut beacon = RawBeacon {
                frequency: f,
                level,
                x_raw: 0,
                y_raw: 0,
                intensity_raw: 0,
            };
            let seen = beacons.iter().find(|b| b.frequency == f).and_then(|b| {
                let led = LedEmitter {
                    power: b.led.power * gain,
                    axis_n: b.led.axis_n,
                };
                forward_m_with_normals(&table, &normals, &b.position_n_m, &led).ok()
            });
            if let Some(mean) = seen.filter(|m| m.i > 0.0) {
                let mean = RawXyi {
                    x: mean.x + self.bias.x_raw,
                    y: mean.y + self.bias.y_raw,
                    i: mean.i * self.bias.intensity_factor,
                };
                let n = [0, 1, 2].map(|k| (1.0 - rho).sqrt() * own[k] + rho.sqrt() * common[k]);
                let noisy = noise::sample_xyi(level, &mean, scale, n);
                let (r, clipped) = saturate(noisy, sat);
                if clipped {
                    self.stats.saturated_readings += 1;
                }
                max_i = max_i.max(r.i);
                beacon.x_raw = quantise_i16(r.x);
                beacon.y_raw = quantise_i16(r.y);
                beacon.intensity_raw = quantise_u16(r.i.max(0.0) * divider_ratio);
            }
            let _ = out.push(beacon);
        }
        if self.settings.sensitivity == Sensitivity::Auto {
            let next = auto_level(level, max_i);
            if next != level {
                self.stats.auto_level_switches += 1;
                self.settings.level = next;
            }
        }
        self.last_beacons = Some(out.clone());
        RawReport {
            seq: self.seq,
            beacons: out,
        }
    }

    fn transmit(&mut self, now_us: u64) {
        loop {
            if self.wire.is_none() {
                let Some(f) = self.tx.pop_front() else { break };
                let start_us = f.ready_us.max(self.line_free_us);
                self.wire = Some(OnWire {
                    frame: f,
                    start_us,
                    sent: 0,
                });
            }
            let Some(w) = self.wire.as_mut() else { break };
            let due = if now_us < w.start_us {
                0
            } else {
                (((now_us - w.start_us) * w.frame.baud as u64)
                    / (timing::BITS_PER_BYTE * 1_000_000)) as usize
            };
            let due = due.min(w.frame.bytes.len());
            if due > w.sent {
                let mut chunk = w.frame.bytes[w.sent..due].to_vec();
                for b in chunk.iter_mut() {
                    if self.corrupt_bytes > 0 {
                        self.corrupt_bytes -= 1;
                        self.stats.bytes_corrupted += 1;
                        *b ^= 1 << self.fault_rng.random_range(0..8u32);
                    }
                }
                self.port.set_baud(w.frame.baud);
                let _ = self.port.write_all(&chunk);
                w.sent = due;
            }
            if w.sent < w.frame.bytes.len() {
                break;
            }
            self.line_free_us =
                w.start_us + timing::wire_time_us(w.frame.bytes.len(), w.frame.baud);
            self.wire = None;
        }
        self.port.set_baud(self.settings.baud);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn send(port: &mut PipeEnd, cmd: Command) {
        let mut buf = [0u8; MAX_FRAME];
        if let Some(n) = encode_frame(&cmd, &mut buf) {
            let _ = port.write_all(&buf[..n]);
        }
    }

    /// Runs a unit for 3 s (continuous reports from 0.3 s, one power cycle at 1.7 s),
    /// handing it the beacons at every step, or only when it says a measurement is due.
    fn run(only_when_due: bool) -> (Vec<u8>, u64, EmulatorStats) {
        let mut emu = Emulator::new(EmulatorConfig::appendix_b(7)).unwrap();
        let mut port = emu.host_port();
        let beacons: Vec<BeaconInView> = (0..2u8)
            .map(|k| BeaconInView {
                frequency: FrequencyId::new(k).unwrap(),
                position_n_m: Vector3::new(0.03 * f64::from(k), 0.01, 0.3),
                led: LedEmitter::facing_sensor(0.6),
            })
            .collect();
        let (mut bytes, mut due_steps) = (Vec::new(), 0);
        for k in 1..=1500u64 {
            let now = k * 2000;
            if now == 300_000 {
                send(&mut port, Command::SetContinuous(true));
            }
            if now == 1_700_000 {
                emu.inject(Fault::PowerCycle { off_us: 100_000 }, now);
            }
            if now == 2_000_000 {
                send(&mut port, Command::Query);
            }
            let due = emu.measurement_due(now);
            due_steps += u64::from(due);
            let view: &[BeaconInView] = if due || !only_when_due { &beacons } else { &[] };
            emu.step(now, view);
            bytes.extend(port.drain());
        }
        (bytes, due_steps, emu.stats())
    }

    #[test]
    fn beacons_are_only_read_when_a_measurement_is_due() {
        let (always, due_steps, stats) = run(false);
        let (when_due, _, stats_when_due) = run(true);
        assert_eq!(always, when_due);
        assert_eq!(stats, stats_when_due);
        // Cycles ran and reports went out (at 1200 baud most are dropped, line busy), and
        // far fewer steps than all needed the beacons.
        assert!(stats.cycles > 10 && stats.reports_sent > 3, "{stats:?}");
        assert_eq!(stats.starts, 2);
        assert!(due_steps >= stats.cycles && due_steps < 200, "{due_steps}");
    }
}

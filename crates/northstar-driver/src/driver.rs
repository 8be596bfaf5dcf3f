//! The per-sensor state machine: probe, configure (each setting verified by its ack, with
//! timeouts and retries), stream, and watch for silence and restarts.
//!
//! Non-blocking: [`Driver::poll`] reads what the port has (bounded by
//! [`LinkTiming::max_bytes_per_poll`]), advances timers from the caller's `now_us` (the
//! driver has no clock of its own) and writes any pending command. Outputs go to a
//! callback, in order: complete reports and events for the app and the health monitor.
//!
//! Baud changes: the driver cannot touch the UART itself, so it emits
//! [`DriverEvent::SetPortBaud`] and the app must apply it before the next poll (the
//! driver writes nothing in the poll that emitted it). It does so
//! (a) for each probe baud (the configured rate, then the 1200 baud power-on default of
//! Table XI), and (b) after the sensor acks a `SetBaud` (the sensor acks at the old rate,
//! then switches; the driver verifies the new rate with a firmware query).
//!
//! Restarts (section V.A.2: every power cycle shifts the whole field, eq 5.9) are detected
//! three ways and reported as [`DriverEvent::Restarted`]: the power-on banner, a sensor
//! that answers only at the power-on baud after having been configured faster (config
//! lost), and a report sequence that starts again at 0. All three trigger a full
//! reconfiguration.

use crate::codec::{FrameCodec, NorthstarCodec, TX_CAPACITY};
use crate::config::{ConfigError, SensorConfig, POWER_ON_BAUD};
use crate::parser::{FrameFault, Parsed};
use crate::protocol::{
    frame_type, Command, NackReason, RawBeacon, RawReport, Response, Sensitivity, MAX_BEACONS,
};
use crate::timing;
use heapless::Vec;
use nav_types::{BeaconMeasurement, SensorId};

/// One step of bringing a sensor up, in the order they are performed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Setting {
    /// Finding the sensor (firmware query at each candidate baud).
    Probe = 0,
    /// Continuous report off while configuring.
    ContinuousOff = 1,
    /// Sensitivity mode.
    Sensitivity = 2,
    /// Samples per measurement.
    Samples = 3,
    /// Intensity scale divider.
    IntensityScale = 4,
    /// Autocalibration.
    Autocalibration = 5,
    /// Beacon set.
    Beacons = 6,
    /// Baud change.
    Baud = 7,
    /// Firmware query at the new baud.
    VerifyLink = 8,
    /// Continuous report on.
    ContinuousOn = 9,
}

const STEPS: [Setting; 9] = [
    Setting::ContinuousOff,
    Setting::Sensitivity,
    Setting::Samples,
    Setting::IntensityScale,
    Setting::Autocalibration,
    Setting::Beacons,
    Setting::Baud,
    Setting::VerifyLink,
    Setting::ContinuousOn,
];

const fn bit(s: Setting) -> u16 {
    1 << (s as u16)
}

/// Why a setting failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FailReason {
    /// No answer after all retries.
    Timeout,
    /// The sensor refused it.
    Nacked(NackReason),
}

/// What revealed a sensor restart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RestartCause {
    /// The power-on banner frame.
    Banner,
    /// The sensor answers only at the power-on baud after having been configured.
    ConfigLost,
    /// The report sequence number started again at 0.
    SequenceReset,
}

/// The driver's state, as the app and telemetry see it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriverState {
    /// Looking for the sensor.
    Probing {
        /// Baud being tried.
        baud: u32,
    },
    /// Applying a setting.
    Configuring(Setting),
    /// Configured, continuous reports flowing.
    Streaming,
    /// Configured for on-demand queries.
    Ready,
    /// Streaming stopped: no report within the silent timeout; probing again.
    Silent,
    /// A setting failed; waiting out the backoff before starting over.
    Failed {
        /// The setting that failed.
        setting: Setting,
        /// Why.
        reason: FailReason,
    },
}

/// Something the app or the health monitor must know.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriverEvent {
    /// Every setting is applied and verified.
    Configured,
    /// A setting failed (the driver retries after the backoff).
    ConfigFailed {
        /// Which setting.
        setting: Setting,
        /// Why.
        reason: FailReason,
    },
    /// The sensor restarted: configuration lost, sequence reset, and a new power-cycle
    /// shift (section V.A.2, eq 5.9) in force from now on.
    Restarted {
        /// What revealed it.
        cause: RestartCause,
    },
    /// No report within the silent timeout.
    Silent,
    /// Reports flow again after [`DriverEvent::Silent`].
    Recovered,
    /// Reports lost, counted from a sequence gap.
    ReportsLost {
        /// How many.
        count: u16,
    },
    /// This many consecutive bit-identical reports: the sensor may be stuck.
    StuckSuspected {
        /// Consecutive repeats.
        repeats: u16,
    },
    /// Action for the app: set the UART to this baud now.
    SetPortBaud {
        /// Baud.
        baud: u32,
    },
    /// The sensor answered a firmware query.
    Firmware {
        /// Revision (Table XI: 205).
        revision: u16,
    },
}

/// One sensor cycle: every configured beacon, measured together.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Report {
    /// Report sequence number.
    pub seq: u16,
    /// The beacons, in the sensor's order; intensity 0 means not detected.
    pub measurements: Vec<BeaconMeasurement, MAX_BEACONS>,
}

/// What [`Driver::poll`] hands out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DriverOutput {
    /// A measurement report.
    Report(Report),
    /// An event.
    Event(DriverEvent),
}

/// Fault and activity counters (saturating).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriverCounters {
    /// Frames accepted (any type).
    pub frames_ok: u32,
    /// Bytes discarded while hunting for sync.
    pub bytes_skipped: u32,
    /// Frames with a bad CRC.
    pub bad_crc: u32,
    /// Length byte beyond the largest payload.
    pub oversize: u32,
    /// Unknown frame type.
    pub unknown_type: u32,
    /// Impossible length for the type.
    pub bad_length: u32,
    /// CRC-valid frames with invalid values.
    pub bad_payload: u32,
    /// Reports delivered.
    pub reports: u32,
    /// Reports lost, from sequence gaps.
    pub reports_lost: u32,
    /// Reports with the previous report's sequence number (dropped).
    pub duplicate_reports: u32,
    /// Reports bit-identical to the previous one (delivered, counted).
    pub identical_reports: u32,
    /// Sequence number went backwards (not to 0).
    pub sequence_errors: u32,
    /// Commands resent.
    pub retries: u32,
    /// Ack, probe or query timeouts.
    pub timeouts: u32,
    /// Commands refused.
    pub nacks: u32,
    /// Acks, nacks or firmware answers nobody was waiting for.
    pub unexpected_frames: u32,
    /// Sensor restarts detected.
    pub restarts: u32,
    /// Silent periods.
    pub silences: u32,
    /// Configuration failures.
    pub config_failures: u32,
    /// Port read/write errors.
    pub port_errors: u32,
    /// Commands that did not fit the transmit buffer.
    pub tx_overflows: u32,
}

/// Why a runtime request was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    /// Not configured yet (probing, configuring or failed).
    #[error("sensor not configured yet (probing, configuring or failed)")]
    NotReady,
    /// The transmit buffer is full; try next cycle.
    #[error("transmit buffer full; try again next cycle")]
    Busy,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Probe {
        candidate: u8,
        attempts: u8,
        deadline_us: Option<u64>,
    },
    Config {
        step: Setting,
        attempt: u8,
        deadline_us: Option<u64>,
    },
    Run,
    Failed {
        setting: Setting,
        reason: FailReason,
        until_us: u64,
    },
}

/// Everything but the codec (split so the codec's sink can borrow it).
#[derive(Clone, Debug)]
struct Core {
    sensor: SensorId,
    config: SensorConfig,
    phase: Phase,
    plan: u16,
    started: bool,
    silent: bool,
    ever_configured: bool,
    port_baud: u32,
    link_baud: Option<u32>,
    reset_codec: bool,
    hold_tx: bool,
    last_seq: Option<u16>,
    last_report_us: u64,
    last_beacons: Vec<RawBeacon, MAX_BEACONS>,
    identical_run: u16,
    query_deadline_us: Option<u64>,
    tx: Vec<u8, { 2 * TX_CAPACITY }>,
    counters: DriverCounters,
}

/// Driver of one Northstar sensor, generic over the frame codec.
#[derive(Clone, Debug)]
pub struct Driver<C: FrameCodec = NorthstarCodec> {
    codec: C,
    core: Core,
}

impl Driver<NorthstarCodec> {
    /// A driver for `sensor` speaking the project's protocol; nothing is sent until the
    /// first [`Driver::poll`].
    pub fn new(sensor: SensorId, config: SensorConfig) -> Result<Self, ConfigError> {
        Self::with_codec(sensor, config, NorthstarCodec::new())
    }
}

impl<C: FrameCodec> Driver<C> {
    /// A driver with another codec (e.g. the vendor's).
    pub fn with_codec(
        sensor: SensorId,
        config: SensorConfig,
        codec: C,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        let port_baud = config.baud;
        Ok(Self {
            codec,
            core: Core {
                sensor,
                config,
                phase: Phase::Probe {
                    candidate: 0,
                    attempts: 0,
                    deadline_us: None,
                },
                plan: 0,
                started: false,
                silent: false,
                ever_configured: false,
                port_baud,
                link_baud: None,
                reset_codec: false,
                hold_tx: false,
                last_seq: None,
                last_report_us: 0,
                last_beacons: Vec::new(),
                identical_run: 0,
                query_deadline_us: None,
                tx: Vec::new(),
                counters: DriverCounters::default(),
            },
        })
    }

    /// The sensor this driver serves.
    pub fn sensor(&self) -> SensorId {
        self.core.sensor
    }

    /// The configuration in force.
    pub fn config(&self) -> &SensorConfig {
        &self.core.config
    }

    /// The baud the app's UART should be at.
    pub fn port_baud(&self) -> u32 {
        self.core.port_baud
    }

    /// Fault and activity counters.
    pub fn counters(&self) -> DriverCounters {
        let mut c = self.core.counters;
        c.bytes_skipped = self.codec.bytes_skipped();
        c
    }

    /// The current state.
    pub fn state(&self) -> DriverState {
        let c = &self.core;
        match c.phase {
            Phase::Probe { .. } if c.silent => DriverState::Silent,
            Phase::Probe { candidate, .. } => DriverState::Probing {
                baud: c.candidate_baud(candidate),
            },
            Phase::Config { step, .. } => DriverState::Configuring(step),
            Phase::Run if c.config.continuous => DriverState::Streaming,
            Phase::Run => DriverState::Ready,
            Phase::Failed {
                setting, reason, ..
            } => DriverState::Failed { setting, reason },
        }
    }

    /// Reads, decodes, advances timers and writes; outputs go to `out` in order.
    pub fn poll<P, F>(&mut self, port: &mut P, now_us: u64, out: &mut F)
    where
        P: embedded_io::Read + embedded_io::ReadReady + embedded_io::Write,
        F: FnMut(DriverOutput),
    {
        if !self.core.started {
            self.core.started = true;
            let baud = self.core.candidate_baud(0);
            self.core.switch_port_baud(baud, out);
        }
        let mut budget = self.core.config.timing.max_bytes_per_poll as usize;
        let mut buf = [0u8; 64];
        while budget > 0 {
            match port.read_ready() {
                Ok(true) => {}
                Ok(false) => break,
                Err(_) => {
                    self.core.counters.port_errors += 1;
                    break;
                }
            }
            let want = budget.min(buf.len());
            let Some(chunk) = buf.get_mut(..want) else {
                break;
            };
            match port.read(chunk) {
                Ok(0) => break,
                Ok(n) => {
                    budget = budget.saturating_sub(n);
                    let core = &mut self.core;
                    self.codec.decode(chunk.get(..n).unwrap_or(&[]), |p| {
                        core.on_parsed(p, now_us, out)
                    });
                }
                Err(_) => {
                    self.core.counters.port_errors += 1;
                    break;
                }
            }
            if self.core.reset_codec {
                self.core.reset_codec = false;
                self.codec.reset();
            }
        }
        self.core.tick(&self.codec, now_us, out);
        if self.core.reset_codec {
            self.core.reset_codec = false;
            self.codec.reset();
        }
        if self.core.hold_tx {
            self.core.hold_tx = false;
        } else {
            self.flush_tx(port);
        }
    }

    fn flush_tx<P: embedded_io::Write>(&mut self, port: &mut P) {
        let c = &mut self.core;
        let mut sent = 0usize;
        while sent < c.tx.len() {
            match port.write(c.tx.get(sent..).unwrap_or(&[])) {
                Ok(0) => break,
                Ok(n) => sent += n,
                Err(_) => {
                    c.counters.port_errors += 1;
                    break;
                }
            }
        }
        let _ = port.flush();
        // Keep what the port did not take for the next poll.
        let rest_len = c.tx.len().saturating_sub(sent);
        let mut rest: Vec<u8, { 2 * TX_CAPACITY }> = Vec::new();
        let _ = rest.extend_from_slice(c.tx.get(sent..).unwrap_or(&[]));
        debug_assert_eq!(rest.len(), rest_len);
        c.tx = rest;
    }

    /// Commands a new sensitivity mode at runtime (the health monitor switches levels in
    /// auto mode); applied and verified by its ack like any setting.
    pub fn set_sensitivity(&mut self, sensitivity: Sensitivity) -> Result<(), RequestError> {
        self.core.config.sensitivity = sensitivity;
        self.core.request_plan(bit(Setting::Sensitivity))
    }

    /// Replaces the whole configuration and re-applies it.
    pub fn reconfigure(&mut self, config: SensorConfig) -> Result<(), ConfigError> {
        config.validate()?;
        self.core.config = config;
        let plan = self.core.full_plan();
        // Before the first configuration the probe will apply everything anyway.
        let _ = self.core.request_plan(plan);
        Ok(())
    }

    /// Asks for one on-demand report (continuous off).
    pub fn request_report(&mut self, now_us: u64) -> Result<(), RequestError> {
        if self.core.phase != Phase::Run {
            return Err(RequestError::NotReady);
        }
        if !self.codec_send(&Command::Query) {
            return Err(RequestError::Busy);
        }
        let cfg = &self.core.config;
        let n = cfg.beacons.len();
        let wait = timing::cycle_period_us(n, cfg.samples_per_measurement)
            + timing::wire_time_us(timing::report_frame_bytes(n), self.core.port_baud)
            + cfg.timing.ack_timeout_us as u64;
        self.core.query_deadline_us = Some(now_us + wait);
        Ok(())
    }

    /// Commands a sensor reset (it acks, restarts, and the driver reconfigures it).
    pub fn reset_sensor(&mut self) -> Result<(), RequestError> {
        if self.codec_send(&Command::Reset) {
            Ok(())
        } else {
            Err(RequestError::Busy)
        }
    }

    fn codec_send(&mut self, cmd: &Command) -> bool {
        let mut frame = [0u8; TX_CAPACITY];
        match self.codec.encode_command(cmd, &mut frame) {
            Some(n) => self.core.queue_tx(frame.get(..n).unwrap_or(&[])),
            None => {
                self.core.counters.tx_overflows += 1;
                false
            }
        }
    }
}

impl Core {
    fn candidate_baud(&self, candidate: u8) -> u32 {
        if candidate.is_multiple_of(2) {
            self.config.baud
        } else {
            POWER_ON_BAUD
        }
    }

    fn switch_port_baud<F: FnMut(DriverOutput)>(&mut self, baud: u32, out: &mut F) {
        out(DriverOutput::Event(DriverEvent::SetPortBaud { baud }));
        self.port_baud = baud;
        self.reset_codec = true;
        // The app applies the baud after this poll returns: send nothing until then.
        self.hold_tx = true;
    }

    fn full_plan(&self) -> u16 {
        let mut plan = bit(Setting::ContinuousOff)
            | bit(Setting::Sensitivity)
            | bit(Setting::Samples)
            | bit(Setting::IntensityScale)
            | bit(Setting::Autocalibration)
            | bit(Setting::Beacons);
        if self.link_baud != Some(self.config.baud) {
            plan |= bit(Setting::Baud) | bit(Setting::VerifyLink);
        }
        if self.config.continuous {
            plan |= bit(Setting::ContinuousOn);
        }
        plan
    }

    fn request_plan(&mut self, extra: u16) -> Result<(), RequestError> {
        match self.phase {
            Phase::Run => {
                self.plan = extra;
                self.next_step();
                Ok(())
            }
            Phase::Config { .. } => {
                self.plan |= extra;
                Ok(())
            }
            _ => Err(RequestError::NotReady),
        }
    }

    fn start_full_config(&mut self) {
        self.plan = self.full_plan();
        self.next_step();
    }

    /// Moves to the first setting left in the plan, or to Run when none is left.
    fn next_step(&mut self) {
        match STEPS.iter().find(|s| self.plan & bit(**s) != 0) {
            Some(&step) => {
                self.phase = Phase::Config {
                    step,
                    attempt: 0,
                    deadline_us: None,
                }
            }
            None => self.phase = Phase::Run,
        }
    }

    fn command_for(&self, step: Setting) -> Command {
        let c = &self.config;
        match step {
            Setting::Probe | Setting::VerifyLink => Command::GetFirmware,
            Setting::ContinuousOff => Command::SetContinuous(false),
            Setting::Sensitivity => Command::SetSensitivity(c.sensitivity),
            Setting::Samples => Command::SetSamples(c.samples_per_measurement),
            Setting::IntensityScale => Command::SetIntensityScale(c.intensity_scale),
            Setting::Autocalibration => Command::SetAutocalibration(c.autocalibration),
            Setting::Beacons => {
                let mut ids = Vec::new();
                for f in &c.beacons {
                    let _ = ids.push(f.index());
                }
                Command::SetBeacons(ids)
            }
            Setting::Baud => Command::SetBaud(c.baud),
            Setting::ContinuousOn => Command::SetContinuous(true),
        }
    }

    fn queue_tx(&mut self, frame: &[u8]) -> bool {
        if self.tx.extend_from_slice(frame).is_ok() {
            true
        } else {
            self.counters.tx_overflows += 1;
            false
        }
    }

    fn send<C: FrameCodec>(&mut self, codec: &C, cmd: &Command) {
        let mut frame = [0u8; TX_CAPACITY];
        if let Some(n) = codec.encode_command(cmd, &mut frame) {
            self.queue_tx(frame.get(..n).unwrap_or(&[]));
        } else {
            self.counters.tx_overflows += 1;
        }
    }

    fn fail<F: FnMut(DriverOutput)>(
        &mut self,
        setting: Setting,
        reason: FailReason,
        now_us: u64,
        out: &mut F,
    ) {
        self.counters.config_failures += 1;
        out(DriverOutput::Event(DriverEvent::ConfigFailed {
            setting,
            reason,
        }));
        self.phase = Phase::Failed {
            setting,
            reason,
            until_us: now_us.saturating_add(self.config.timing.retry_backoff_us as u64),
        };
    }

    fn restarted<F: FnMut(DriverOutput)>(&mut self, cause: RestartCause, out: &mut F) {
        self.counters.restarts += 1;
        out(DriverOutput::Event(DriverEvent::Restarted { cause }));
        self.last_seq = None;
        self.identical_run = 0;
    }

    fn tick<C: FrameCodec, F: FnMut(DriverOutput)>(&mut self, codec: &C, now_us: u64, out: &mut F) {
        let t = self.config.timing;
        match self.phase {
            Phase::Probe {
                candidate,
                attempts,
                deadline_us,
            } => match deadline_us {
                None => {
                    self.send(codec, &Command::GetFirmware);
                    self.phase = Phase::Probe {
                        candidate,
                        attempts,
                        deadline_us: Some(now_us + t.ack_timeout_us as u64),
                    };
                }
                Some(d) if now_us >= d => {
                    self.counters.timeouts += 1;
                    let attempts = attempts.saturating_add(1);
                    // Each retry covers both candidate bauds.
                    if attempts > t.max_retries.saturating_add(1).saturating_mul(2) {
                        self.fail(Setting::Probe, FailReason::Timeout, now_us, out);
                        return;
                    }
                    let next = candidate.wrapping_add(1);
                    let (old, new) = (self.candidate_baud(candidate), self.candidate_baud(next));
                    if old != new {
                        self.switch_port_baud(new, out);
                    }
                    self.counters.retries += 1;
                    self.send(codec, &Command::GetFirmware);
                    self.phase = Phase::Probe {
                        candidate: next,
                        attempts,
                        deadline_us: Some(now_us + t.ack_timeout_us as u64),
                    };
                }
                Some(_) => {}
            },
            Phase::Config {
                step,
                attempt,
                deadline_us,
            } => match deadline_us {
                None => {
                    let cmd = self.command_for(step);
                    self.send(codec, &cmd);
                    self.phase = Phase::Config {
                        step,
                        attempt,
                        deadline_us: Some(now_us + t.ack_timeout_us as u64),
                    };
                }
                Some(d) if now_us >= d => {
                    self.counters.timeouts += 1;
                    if attempt >= t.max_retries {
                        self.fail(step, FailReason::Timeout, now_us, out);
                        return;
                    }
                    self.counters.retries += 1;
                    let cmd = self.command_for(step);
                    self.send(codec, &cmd);
                    self.phase = Phase::Config {
                        step,
                        attempt: attempt + 1,
                        deadline_us: Some(now_us + t.ack_timeout_us as u64),
                    };
                }
                Some(_) => {}
            },
            Phase::Run => {
                if let Some(d) = self.query_deadline_us {
                    if now_us >= d {
                        self.query_deadline_us = None;
                        self.counters.timeouts += 1;
                    }
                }
                if self.config.continuous
                    && !self.silent
                    && now_us.saturating_sub(self.last_report_us) > t.silent_timeout_us as u64
                {
                    self.counters.silences += 1;
                    self.silent = true;
                    out(DriverOutput::Event(DriverEvent::Silent));
                    self.start_probe(out);
                }
            }
            Phase::Failed { until_us, .. } => {
                if now_us >= until_us {
                    self.start_probe(out);
                }
            }
        }
    }

    fn start_probe<F: FnMut(DriverOutput)>(&mut self, out: &mut F) {
        self.link_baud = None;
        self.phase = Phase::Probe {
            candidate: 0,
            attempts: 0,
            deadline_us: None,
        };
        let b = self.candidate_baud(0);
        if b != self.port_baud {
            self.switch_port_baud(b, out);
        }
    }

    fn on_parsed<F: FnMut(DriverOutput)>(&mut self, p: Parsed<Response>, now_us: u64, out: &mut F) {
        let c = &mut self.counters;
        match p {
            Parsed::Fault(f) => match f {
                FrameFault::BadCrc { .. } => c.bad_crc += 1,
                FrameFault::Oversize { .. } => c.oversize += 1,
                FrameFault::UnknownType { .. } => c.unknown_type += 1,
                FrameFault::BadLength { .. } => c.bad_length += 1,
                FrameFault::BadPayload { .. } => c.bad_payload += 1,
            },
            Parsed::Frame(r) => {
                c.frames_ok += 1;
                self.on_response(r, now_us, out);
            }
        }
    }

    fn on_response<F: FnMut(DriverOutput)>(&mut self, r: Response, now_us: u64, out: &mut F) {
        match r {
            Response::Report(rep) => self.on_report(rep, now_us, out),
            Response::Banner { revision } => {
                out(DriverOutput::Event(DriverEvent::Firmware { revision }));
                self.restarted(RestartCause::Banner, out);
                self.link_baud = Some(POWER_ON_BAUD);
                if self.port_baud != POWER_ON_BAUD {
                    self.switch_port_baud(POWER_ON_BAUD, out);
                }
                self.silent = false;
                self.start_full_config();
            }
            Response::Firmware { revision } => match self.phase {
                Phase::Probe { .. } => {
                    out(DriverOutput::Event(DriverEvent::Firmware { revision }));
                    if self.ever_configured
                        && self.port_baud == POWER_ON_BAUD
                        && self.config.baud != POWER_ON_BAUD
                    {
                        self.restarted(RestartCause::ConfigLost, out);
                    }
                    self.link_baud = Some(self.port_baud);
                    self.start_full_config();
                }
                Phase::Config {
                    step: Setting::VerifyLink,
                    ..
                } => {
                    self.link_baud = Some(self.port_baud);
                    self.advance(now_us, out);
                }
                _ => self.counters.unexpected_frames += 1,
            },
            Response::Ack { command } => match self.phase {
                Phase::Config { step, .. } if self.command_for(step).frame_type() == command => {
                    if step == Setting::Baud {
                        let b = self.config.baud;
                        self.switch_port_baud(b, out);
                    }
                    self.advance(now_us, out);
                }
                _ => {
                    if command != frame_type::RESET {
                        self.counters.unexpected_frames += 1;
                    }
                }
            },
            Response::Nack { command, reason } => {
                self.counters.nacks += 1;
                match self.phase {
                    Phase::Config { step, .. }
                        if self.command_for(step).frame_type() == command =>
                    {
                        self.fail(step, FailReason::Nacked(reason), now_us, out);
                    }
                    _ => self.counters.unexpected_frames += 1,
                }
            }
        }
    }

    /// Marks the current setting done and moves on; announces completion.
    fn advance<F: FnMut(DriverOutput)>(&mut self, now_us: u64, out: &mut F) {
        if let Phase::Config { step, .. } = self.phase {
            self.plan &= !bit(step);
        }
        self.next_step();
        if self.phase == Phase::Run {
            self.ever_configured = true;
            // The silence timer starts when streaming is commanded.
            self.last_report_us = now_us;
            out(DriverOutput::Event(DriverEvent::Configured));
        }
    }

    fn on_report<F: FnMut(DriverOutput)>(&mut self, rep: RawReport, now_us: u64, out: &mut F) {
        if let Some(last) = self.last_seq {
            if rep.seq == last {
                self.counters.duplicate_reports += 1;
                return;
            }
            let gap = rep.seq.wrapping_sub(last).wrapping_sub(1);
            if rep.seq == 0 {
                // A sequence that starts again at 0 (not a wrap from 65535): restart.
                self.restarted(RestartCause::SequenceReset, out);
                self.start_full_config();
            } else if gap < 0x8000 {
                if gap > 0 {
                    self.counters.reports_lost =
                        self.counters.reports_lost.saturating_add(gap as u32);
                    out(DriverOutput::Event(DriverEvent::ReportsLost { count: gap }));
                }
            } else {
                self.counters.sequence_errors += 1;
            }
        }
        self.last_seq = Some(rep.seq);
        self.query_deadline_us = None;

        if rep.beacons == self.last_beacons {
            self.counters.identical_reports += 1;
            self.identical_run = self.identical_run.saturating_add(1);
            if self.identical_run == self.config.timing.stuck_repeats {
                out(DriverOutput::Event(DriverEvent::StuckSuspected {
                    repeats: self.identical_run,
                }));
            }
        } else {
            self.identical_run = 0;
            self.last_beacons = rep.beacons.clone();
        }

        self.last_report_us = now_us;
        if self.silent {
            self.silent = false;
            out(DriverOutput::Event(DriverEvent::Recovered));
            // Reports flow again: the sensor kept its configuration.
            if matches!(self.phase, Phase::Probe { .. }) {
                self.link_baud = Some(self.port_baud);
                self.phase = Phase::Run;
            }
        }
        self.counters.reports += 1;
        let mut measurements = Vec::new();
        for b in &rep.beacons {
            let _ = measurements.push(BeaconMeasurement {
                sensor: self.sensor,
                frequency: b.frequency,
                x_raw: b.x_raw,
                y_raw: b.y_raw,
                intensity_raw: b.intensity_raw,
                sensitivity: b.level,
                arrival_us: now_us,
            });
        }
        out(DriverOutput::Report(Report {
            seq: rep.seq,
            measurements,
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nav_types::FrequencyId;

    #[test]
    fn driver_state_fits_one_kib_per_sensor() {
        // Issue 3 budget: driver state <= 1 KiB per sensor.
        let size = core::mem::size_of::<Driver>();
        assert!(size <= 1024, "{size}");
    }

    #[test]
    fn config_failure_is_an_explicit_state() {
        let ids = [FrequencyId::new(0).unwrap(), FrequencyId::new(1).unwrap()];
        let d = Driver::new(SensorId(3), SensorConfig::flight(&ids).unwrap()).unwrap();
        assert_eq!(d.state(), DriverState::Probing { baud: 115_200 });
        assert_eq!(d.sensor(), SensorId(3));
        let mut bad = SensorConfig::flight(&ids).unwrap();
        bad.baud = 300;
        assert_eq!(
            Driver::new(SensorId(0), bad).err(),
            Some(ConfigError::UnsupportedBaud(300))
        );
    }
}

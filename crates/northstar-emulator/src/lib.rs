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

mod commands;
mod config;
mod measure;

use nalgebra::Vector3;
use northstar_driver::config::POWER_ON_BAUD;
use northstar_driver::protocol::{Command, RawBeacon, Response};
use northstar_driver::Parser;
use northstar_model::noise;
use pipe::PipeEnd;
use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use std::collections::VecDeque;

pub use config::{
    BeaconInView, Division, EmulatorConfig, EmulatorError, EmulatorStats, Fault, PowerCycleBias,
    ScheduledFault, SensorSettings,
};
use measure::normal;
pub use measure::{auto_level, saturate};
pub use pipe::duplex;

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
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_io::Write as _;
    use nav_types::FrequencyId;
    use northstar_driver::protocol::{encode_frame, MAX_FRAME};
    use northstar_model::LedEmitter;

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

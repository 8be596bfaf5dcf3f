//! The whole flight app (fsw-core `App`) against two emulated Northstars (the SIL's real
//! backend) in the case-study geometry, with the fuzzer in control of the links (bytes
//! corrupted, dropped, inserted), the clock (jitter, skipped ticks, a clock that stands
//! still) and the telecommands. Every tick is checked: telemetry packets re-encode byte
//! for byte with every field finite, the app's counters only grow and add up with what
//! came out, telecommands are answered at most `MAX_TC_PER_TICK` a tick, mode changes
//! name valid modes, and a tick's output is bounded.

use crate::port::{assert_grew, driver_counters};
use crate::tm;
use arbitrary::Arbitrary;
use fsw_core::app::{LinkCounters, MAX_TC_PER_TICK};
use fsw_core::events::HEALTH_BASE;
use sil::backend::{EmuSensor, FswBackend, FswFlight};
use sil::run::{EmulatedSensor, FlightSetup, FlightUnderTest, Framing, SilBackend, SimSerialPort};
use sil::truth::{BeaconInView, InitialOffsets, Truth};
use sil::Scenario;
use std::sync::OnceLock;
use telemetry::{scan, TmMessage};

/// The case study (section VI.B), held at 10 in: both sensors see all five beacons.
pub const CASE_STUDY: &str = include_str!("../../scenarios/case-study.toml");
/// Base tick of the case study, µs (50 Hz).
pub const TICK_US: u64 = 20_000;
/// Most telemetry packets one tick may emit (a calibration dump is 11 chunks, plus the
/// navigation, housekeeping and event packets of a tick).
pub const MAX_PACKETS_PER_TICK: usize = 64;

/// What the fuzzer does at one tick.
#[derive(Arbitrary, Debug, Clone)]
pub enum Action {
    /// Nothing unusual.
    Tick,
    /// The clock jitters by up to ±8 ms around the period.
    Jitter(i16),
    /// The clock stands still for this tick.
    Stall,
    /// The executive misses ticks.
    Skip(u8),
    /// Sensor-to-app bytes damaged this tick.
    CorruptLink {
        /// Which sensor (modulo 2).
        sensor: u8,
        /// Byte position (modulo the tick's bytes).
        at: u16,
        /// XOR mask.
        xor: u8,
    },
    /// Sensor-to-app bytes of this tick lost.
    DropLink(u8),
    /// Bytes injected into a sensor-to-app link.
    Inject(u8, Vec<u8>),
    /// App-to-sensor bytes of this tick lost.
    DropCommands(u8),
    /// A telecommand arrives.
    Telecommand(Box<crate::tc::TcSpec>),
    /// A whole calibration upload arrives (begin, chunks, commit): the Appendix B table
    /// for the sensor with this unit id (modulo 2).
    Upload(u8),
}

/// A whole run: the ticks after a clean start of `warmup` ticks.
#[derive(Arbitrary, Debug, Clone)]
pub struct Script {
    /// Clean ticks first (the sensors configure and the filter starts: about 100).
    pub warmup: u8,
    /// Then one action per tick.
    pub actions: Vec<Action>,
    /// Emulator seeds.
    pub seed: u64,
    /// MAVLink instead of CCSDS.
    pub mavlink: bool,
}

struct Fixture {
    scenario: Scenario,
    setup: FlightSetup,
    views: Vec<Vec<BeaconInView>>,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let scenario = Scenario::from_toml_str(CASE_STUDY).expect("the case study validates");
        let setup = FlightSetup::from_scenario(&scenario).expect("setup");
        let truth = Truth::new(&scenario, &InitialOffsets::default()).expect("truth");
        let state = truth.state(0.0);
        let views = (0..setup.sensors.len())
            .map(|i| {
                let mut v = Vec::new();
                truth.beacons_in_view(i, &state, &mut v);
                v
            })
            .collect();
        Fixture {
            scenario,
            setup,
            views,
        }
    })
}

/// The packets of a whole upload of the Appendix B table for `unit_id`.
pub fn upload_packets(unit_id: u32) -> impl Iterator<Item = Vec<u8>> {
    use northstar_model::table_file::{encode, UnitTableFile, MAX_FILE_LEN};
    use telemetry::tc::{CalUploadCommit, Telecommand};
    let file = UnitTableFile::unfitted(unit_id, northstar_model::UnitCalibration::appendix_b());
    let mut bytes = [0u8; MAX_FILE_LEN];
    let n = encode(&file, &mut bytes).expect("the Appendix B file fits");
    let (begin, chunks) = telemetry::calibration::upload_chunks(&bytes[..n]);
    let cmds: Vec<Telecommand> = core::iter::once(Telecommand::CalUploadBegin(begin))
        .chain(chunks.map(Telecommand::CalUploadChunk))
        .chain(core::iter::once(Telecommand::CalUploadCommit(
            CalUploadCommit {},
        )))
        .collect();
    cmds.into_iter().enumerate().map(|(seq, c)| {
        let mut buf = [0u8; telemetry::MAX_PACKET_LEN];
        let n = telemetry::encode_tc(&c, telemetry::DEFAULT_TC_APID, seq as u16, &mut buf)
            .expect("encodes");
        buf[..n].to_vec()
    })
}

/// What each case-study sensor sees at the start (N frame), as the emulator takes it.
pub fn case_study_views() -> Vec<Vec<northstar_emulator::BeaconInView>> {
    fixture()
        .views
        .iter()
        .map(|v| {
            v.iter()
                .map(|b| northstar_emulator::BeaconInView {
                    frequency: b.frequency,
                    position_n_m: b.position_n_m,
                    led: b.led,
                })
                .collect()
        })
        .collect()
}

/// What a run reached, for milestones and the seed generator.
#[derive(Debug, Default, Clone)]
pub struct Outcome {
    /// Telecommands accepted.
    pub tc_accepted: u32,
    /// Calibration tables applied.
    pub tables_applied: u32,
    /// Whether the app reached Track.
    pub tracked: bool,
    /// Bytes each sensor sent the app (undamaged), for the driver/parser seeds.
    pub sensor_bytes: Vec<Vec<u8>>,
    /// Bytes the app sent each sensor.
    pub command_bytes: Vec<Vec<u8>>,
    /// Telemetry as emitted.
    pub telemetry: Vec<u8>,
}

struct Run {
    flight: FswFlight,
    sensors: Vec<EmuSensor>,
    ports: Vec<SimSerialPort>,
    mids: Vec<SimSerialPort>,
    now_us: u64,
    buf: Vec<u8>,
    out: Outcome,
    last: LinkCounters,
    last_sensors: Vec<[u32; 21]>,
    last_cycles: u64,
    tcs_due: usize,
    framing: telemetry::Framing,
}

/// Runs a script; panics on a broken invariant.
pub fn run(script: &Script, keep_streams: bool) -> Outcome {
    let fx = fixture();
    let framing = if script.mavlink {
        Framing::Mavlink
    } else {
        Framing::Ccsds
    };
    let mut plan = Vec::new();
    let mut t = 0u64;
    for a in script
        .actions
        .iter()
        .take(usize::from(script.warmup).saturating_add(400))
    {
        t += TICK_US;
        let at = u64::from(script.warmup) * TICK_US + t;
        match a {
            Action::Telecommand(tc) => plan.push((at, tc.packet.clone())),
            Action::Upload(unit) => {
                plan.extend(upload_packets(u32::from(*unit % 2)).map(|p| (at, p)))
            }
            _ => {}
        }
    }
    let backend = FswBackend {
        telecommands: plan.clone(),
        ..FswBackend::default()
    };
    let flight = backend
        .flight(&fx.setup, framing)
        .expect("the case study boots");
    let sensors = fx
        .setup
        .sensors
        .iter()
        .enumerate()
        .map(|(i, s)| backend.sensor(s, script.seed ^ i as u64).expect("emulator"))
        .collect();
    let step_us = fx.scenario.step_us();
    let mk = |baud| SimSerialPort::new(baud, step_us);
    let n = fx.setup.sensors.len();
    let mut r = Run {
        flight,
        sensors,
        ports: fx.setup.sensors.iter().map(|s| mk(s.baud)).collect(),
        // The emulators' side: a budget no tick exhausts, so every byte they send is seen.
        mids: fx
            .setup
            .sensors
            .iter()
            .map(|s| SimSerialPort::new(s.baud, 1_000_000_000))
            .collect(),
        now_us: 0,
        buf: vec![0u8; 8192],
        out: Outcome {
            sensor_bytes: vec![Vec::new(); if keep_streams { n } else { 0 }],
            command_bytes: vec![Vec::new(); if keep_streams { n } else { 0 }],
            ..Outcome::default()
        },
        last: LinkCounters::default(),
        last_sensors: vec![[0; 21]; n],
        last_cycles: 0,
        tcs_due: 0,
        framing: if script.mavlink {
            telemetry::Framing::Mavlink
        } else {
            telemetry::Framing::Ccsds
        },
    };
    for _ in 0..script.warmup {
        r.tick(&Action::Tick, fx, &plan);
    }
    for a in script.actions.iter().take(400) {
        r.tick(a, fx, &plan);
    }
    r.out
}

impl Run {
    fn tick(&mut self, a: &Action, fx: &Fixture, plan: &[(u64, Vec<u8>)]) {
        self.now_us += match a {
            Action::Jitter(j) => (TICK_US as i64 + i64::from(*j) % 8000) as u64,
            Action::Stall => 0,
            Action::Skip(k) => TICK_US * (1 + u64::from(*k % 50)),
            _ => TICK_US,
        };
        let now = self.now_us;
        for i in 0..self.sensors.len() {
            self.exchange(i, a, now, &fx.views[i]);
        }
        let start = self.out.telemetry.len();
        self.flight
            .step(now, &mut self.ports, &mut self.out.telemetry);
        for p in &mut self.ports {
            p.end_tick();
        }
        for m in &mut self.mids {
            m.end_tick();
        }
        self.tcs_due = plan.iter().filter(|(t, _)| *t <= now).count();
        self.check_tick(start);
    }

    /// One sensor's link for one tick: the app's commands to the emulator, the emulator's
    /// step, its bytes to the app, with the action's damage on the way.
    fn exchange(&mut self, i: usize, a: &Action, now: u64, view: &[BeaconInView]) {
        let (port, mid) = (&mut self.ports[i], &mut self.mids[i]);
        let n = port.sensor_read(&mut self.buf);
        if let Some(c) = self.out.command_bytes.get_mut(i) {
            c.extend_from_slice(&self.buf[..n]);
        }
        let keep = !matches!(a, Action::DropCommands(s) if usize::from(*s % 2) == i);
        if keep {
            mid.write(&self.buf[..n]);
        }
        mid.set_baud(port.baud());
        self.sensors[i].step(now, view, mid);
        let n = mid.read(&mut self.buf);
        let bytes = &mut self.buf[..n];
        if let Some(s) = self.out.sensor_bytes.get_mut(i) {
            s.extend_from_slice(bytes);
        }
        match a {
            Action::CorruptLink { sensor, at, xor } if usize::from(*sensor % 2) == i && n > 0 => {
                bytes[usize::from(*at) % n] ^= xor | 1;
                port.sensor_write(bytes);
            }
            Action::DropLink(s) if usize::from(*s % 2) == i => {}
            Action::Inject(s, extra) if usize::from(*s % 2) == i => {
                port.sensor_write(bytes);
                port.sensor_write(&extra[..extra.len().min(256)]);
            }
            _ => port.sensor_write(bytes),
        }
    }

    fn check_tick(&mut self, start: usize) {
        let app = self.flight.app();
        let c = app.link_counters();
        let l = self.last;
        for (name, now, before) in [
            ("tm_sent", c.tm_sent, l.tm_sent),
            ("tm_dropped", c.tm_dropped, l.tm_dropped),
            ("tc_accepted", c.tc_accepted, l.tc_accepted),
            ("tc_rejected", c.tc_rejected, l.tc_rejected),
            ("tables_applied", c.tables_applied, l.tables_applied),
        ] {
            assert!(now >= before, "{name} went down: {before} -> {now}");
        }
        let answered = (c.tc_accepted + c.tc_rejected) - (l.tc_accepted + l.tc_rejected);
        assert!(
            answered as usize <= MAX_TC_PER_TICK,
            "{answered} TCs in one tick"
        );
        let total = (c.tc_accepted + c.tc_rejected) as usize;
        assert!(
            total <= self.tcs_due,
            "{total} TCs answered, {} delivered",
            self.tcs_due
        );
        let packets = self.check_packets(start);
        assert_eq!(
            packets as u32,
            c.tm_sent - l.tm_sent,
            "packets emitted and tm_sent disagree"
        );
        assert!(
            packets <= MAX_PACKETS_PER_TICK,
            "{packets} packets in one tick"
        );
        for (i, before) in self.last_sensors.iter_mut().enumerate() {
            let now = app
                .sensor_counters(i)
                .map(|c| driver_counters(&c))
                .expect("a sensor");
            assert_grew(before, &now, "sensor driver");
            *before = now;
        }
        let cycles = app.cycle_stats().cycles;
        assert!(cycles >= self.last_cycles, "cycle count went down");
        self.last_cycles = cycles;
        self.out.tc_accepted = c.tc_accepted;
        self.out.tables_applied = c.tables_applied;
        self.out.tracked |= app.mode() == health::Mode::Track;
        self.last = c;
    }

    /// Every packet of this tick's telemetry: whole, re-encodable, finite; mode changes
    /// to valid modes. Returns the packet count.
    fn check_packets(&self, start: usize) -> usize {
        let bytes = &self.out.telemetry[start..];
        let framing = self.framing;
        let mut i = 0;
        let mut count = 0;
        while i < bytes.len() {
            let s = scan(framing, &bytes[i..], None, true);
            assert_eq!(s.skipped, 0, "garbage between packets at byte {i}");
            let len = s.packet_len.expect("a tick emits whole packets");
            let m = tm::check(framing, &bytes[i..i + len]);
            tm::assert_finite(&m, "app telemetry");
            if let TmMessage::Event(e) = &m {
                if e.code == HEALTH_BASE | 1 {
                    let to = (e.arg[1] & 0xFF) as u8;
                    assert!(
                        health::Mode::from_code(to).is_some(),
                        "mode change to code {to}"
                    );
                }
            }
            i += len;
            count += 1;
        }
        count
    }
}

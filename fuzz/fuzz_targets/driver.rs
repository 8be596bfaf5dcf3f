//! The sensor driver against an emulated Northstar (the real protocol, case-study view),
//! the fuzzer damaging the link both ways (bytes flipped, lost, injected) and the timing
//! (irregular polls, stalls, reads in odd chunk sizes). The driver never panics, its
//! counters only grow, reports carry at most the configured beacons, and a run whose link
//! was left clean for its last 4 s ends Streaming (the whole configuration sequence done).
#![no_main]

use arbitrary::Arbitrary;
use embedded_io::{Read, ReadReady, Write};
use libfuzzer_sys::fuzz_target;
use nav_types::{FrequencyId, SensorId};
use northstar_driver::{Driver, DriverOutput, DriverState, SensorConfig};
use northstar_emulator::{Emulator, EmulatorConfig};
use relnav_fuzz::port::{assert_grew, driver_counters, MemPort};
use std::sync::atomic::AtomicBool;

static STREAMING: AtomicBool = AtomicBool::new(false);
static CONFIGURING: AtomicBool = AtomicBool::new(false);

#[derive(Arbitrary, Debug)]
enum Step {
    Clean,
    Wait(u16),
    FlipToDriver { at: u8, xor: u8 },
    FlipToSensor { at: u8, xor: u8 },
    LoseToDriver,
    LoseToSensor,
    InjectToDriver(Vec<u8>),
}

#[derive(Arbitrary, Debug)]
struct Input {
    seed: u64,
    read_chunk: u8,
    steps: Vec<Step>,
}

const POLL_US: u64 = 20_000;
const CLEAN_TAIL: usize = 200;

fuzz_target!(|input: Input| {
    relnav_fuzz::exec();
    let ids: Vec<FrequencyId> = (0..5).filter_map(FrequencyId::new).collect();
    let mut d = Driver::new(
        SensorId(0),
        SensorConfig::flight(&ids).expect("flight config"),
    )
    .expect("driver");
    let mut emu = Emulator::new(EmulatorConfig::appendix_b(input.seed)).expect("emulator");
    let mut h = emu.host_port();
    let view = &relnav_fuzz::harness::case_study_views()[0];
    let mut port = MemPort::new(usize::from(input.read_chunk).max(1));
    let mut before = driver_counters(&d.counters());
    let mut now = 0u64;
    let steps = input
        .steps
        .iter()
        .take(400)
        .chain(std::iter::repeat_n(&Step::Clean, CLEAN_TAIL));
    let mut buf = [0u8; 4096];
    for s in steps {
        now += match s {
            Step::Wait(us) => u64::from(*us) * 16,
            _ => POLL_US,
        };
        let mut reports_ok = true;
        d.poll(&mut port, now, &mut |o| {
            if let DriverOutput::Report(r) = o {
                reports_ok &= r.measurements.len() <= ids.len();
            }
        });
        assert!(reports_ok, "a report with more beacons than configured");
        let mut to_sensor = std::mem::take(&mut port.tx);
        match s {
            Step::FlipToSensor { at, xor } if !to_sensor.is_empty() => {
                let i = usize::from(*at) % to_sensor.len();
                to_sensor[i] ^= xor | 1;
            }
            Step::LoseToSensor => to_sensor.clear(),
            _ => {}
        }
        let _ = h.write(&to_sensor);
        h.set_baud(d.port_baud());
        emu.step(now, view);
        let mut from_sensor = Vec::new();
        while h.read_ready().unwrap_or(false) {
            let n = h.read(&mut buf).unwrap_or(0);
            if n == 0 {
                break;
            }
            from_sensor.extend_from_slice(&buf[..n]);
        }
        match s {
            Step::FlipToDriver { at, xor } if !from_sensor.is_empty() => {
                let i = usize::from(*at) % from_sensor.len();
                from_sensor[i] ^= xor | 1;
            }
            Step::LoseToDriver => from_sensor.clear(),
            Step::InjectToDriver(extra) => {
                from_sensor.extend_from_slice(&extra[..extra.len().min(64)])
            }
            _ => {}
        }
        port.rx.extend(from_sensor);
        let after = driver_counters(&d.counters());
        assert_grew(&before, &after, "driver");
        before = after;
        if matches!(d.state(), DriverState::Configuring(_)) {
            relnav_fuzz::milestone("driver configuring", &CONFIGURING);
        }
    }
    // Clean for the last 4 s: a failed configuration waits out a 2 s backoff, then the
    // sequence (probe, settings, start) takes about 1.5 s.
    assert_eq!(
        d.state(),
        DriverState::Streaming,
        "not streaming after 4 s of clean link"
    );
    relnav_fuzz::milestone("driver streaming", &STREAMING);
});

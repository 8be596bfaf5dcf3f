//! The whole flight app (fsw-core `App`, two emulated sensors over the real protocol,
//! case-study geometry) with the fuzzer on the links, the clock and the telecommands:
//! see `relnav_fuzz::harness` for the checks made every tick (no panic, telemetry packets
//! whole, byte-for-byte re-encodable and finite, counters that only grow and add up with
//! the packets emitted, at most `MAX_TC_PER_TICK` commands answered a tick, mode changes
//! to valid modes, a bounded output per tick).
#![no_main]

use libfuzzer_sys::fuzz_target;
use relnav_fuzz::harness::{run, Script};
use std::sync::atomic::AtomicBool;

static TRACK: AtomicBool = AtomicBool::new(false);
static ACCEPTED: AtomicBool = AtomicBool::new(false);
static APPLIED: AtomicBool = AtomicBool::new(false);

fuzz_target!(|script: Script| {
    relnav_fuzz::exec();
    let out = run(&script, false);
    if out.tracked {
        relnav_fuzz::milestone("app in Track", &TRACK);
    }
    if out.tc_accepted > 0 {
        relnav_fuzz::milestone("app accepted a telecommand", &ACCEPTED);
    }
    if out.tables_applied > 0 {
        relnav_fuzz::milestone("app applied an uploaded table", &APPLIED);
    }
});

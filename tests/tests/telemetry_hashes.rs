//! The SIL telemetry bytes of every shipped scenario, pinned by hash.
//!
//! A behaviour-preserving change (a restructuring, a lint sweep, a faster implementation of
//! the same arithmetic) must leave these hashes exactly as they are. A change that is meant
//! to alter the telemetry (a new filter, a new packet field) updates the table in the same
//! commit and says why in its message. The hash is CRC-64/XZ of the whole telemetry stream
//! of one run of the scenario at its own seed.

use crc::{Crc, CRC_64_XZ};
use sil::backend::FswBackend;
use sil::{run_scenario_with, Framing, Scenario};
use std::path::PathBuf;

const HASH: Crc<u64> = Crc::<u64>::new(&CRC_64_XZ);

/// (scenario file stem, framing, telemetry length in bytes, CRC-64/XZ of the telemetry).
const PINNED: &[(&str, Framing, usize, u64)] = &[
    ("case-study", Framing::Ccsds, 2139151, 0xd0ce9d37a5f456e5),
    ("case-study", Framing::Mavlink, 2086164, 0x437e13834c857311),
    (
        "case-study-table-xiv",
        Framing::Ccsds,
        2121199,
        0xad1d9acf460edd7c,
    ),
    (
        "case-study-table-xiv",
        Framing::Mavlink,
        2065921,
        0xab23197f9d0b5fc4,
    ),
    ("docking", Framing::Ccsds, 2648794, 0xe6207f7f9ffce6e9),
    ("docking", Framing::Mavlink, 2457273, 0x8a1f43ebfc665300),
    ("dropouts", Framing::Ccsds, 1107557, 0x4ce63e6610662b44),
    ("dropouts", Framing::Mavlink, 1074351, 0x484e550c41920f4c),
    ("power-cycles", Framing::Ccsds, 791674, 0x26896cf2c65c089f),
    ("power-cycles", Framing::Mavlink, 769725, 0xaf4fd809a2f2c3e8),
    ("tumbling", Framing::Ccsds, 1322950, 0x8257e59ce0995ff8),
    ("tumbling", Framing::Mavlink, 1226479, 0xb48bcb2ae6c862cc),
];

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    Scenario::from_file(&path).unwrap()
}

fn shipped_scenarios() -> Vec<String> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "toml").then(|| p.file_stem()?.to_str().map(String::from))?
        })
        .collect();
    names.sort();
    names
}

#[test]
fn every_shipped_scenario_is_pinned() {
    for name in shipped_scenarios() {
        assert!(
            PINNED
                .iter()
                .any(|(n, f, _, _)| *n == name && *f == Framing::Ccsds),
            "scenarios/{name}.toml has no pinned CCSDS telemetry hash"
        );
    }
}

#[test]
fn shipped_scenarios_telemetry_is_bit_identical_to_the_pinned_hashes() {
    let mut failures = Vec::new();
    for &(name, framing, len, crc) in PINNED {
        let s = scenario(name);
        let out = run_scenario_with(&FswBackend::default(), &s, s.seed, framing).unwrap();
        let got = (out.telemetry.len(), HASH.checksum(&out.telemetry));
        if got != (len, crc) {
            failures.push(format!(
                "(\"{name}\", Framing::{framing:?}, {}, 0x{:016x}),",
                got.0, got.1
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "telemetry changed; if that is intended, pin:\n{}",
        failures.join("\n")
    );
}

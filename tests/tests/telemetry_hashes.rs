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
    ("case-study", Framing::Ccsds, 2141395, 0xde8f2cd5bbb83721),
    ("case-study", Framing::Mavlink, 2088108, 0x79dd48c5da433e88),
    (
        "case-study-table-xiv",
        Framing::Ccsds,
        2120803,
        0x0c1272658fe17f4e,
    ),
    (
        "case-study-table-xiv",
        Framing::Mavlink,
        2068054,
        0xd9e918956cf90a86,
    ),
    ("docking", Framing::Ccsds, 2647837, 0xe68cce99cd29e6a0),
    ("docking", Framing::Mavlink, 2456589, 0xbd3c924b9956dd4c),
    ("dropouts", Framing::Ccsds, 1105841, 0xad6a58003b1a7f3b),
    ("dropouts", Framing::Mavlink, 1075074, 0xa9154518d680e001),
    ("power-cycles", Framing::Ccsds, 791047, 0xd2166b904b402e26),
    ("power-cycles", Framing::Mavlink, 770110, 0x2025022a924f9422),
    ("tumbling", Framing::Ccsds, 1323016, 0x55df3a04a67a5c2c),
    ("tumbling", Framing::Mavlink, 1226433, 0x6985f23f006e74ed),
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

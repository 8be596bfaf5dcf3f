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
    ("case-study", Framing::Ccsds, 2141395, 0x936acb1503e23547),
    ("case-study", Framing::Mavlink, 2088108, 0xb03f63d58730f69f),
    (
        "case-study-table-xiv",
        Framing::Ccsds,
        2120968,
        0xbc27a3f1ec407c04,
    ),
    (
        "case-study-table-xiv",
        Framing::Mavlink,
        2068099,
        0x3d5f2b207660f53f,
    ),
    ("docking", Framing::Ccsds, 2647837, 0x08f5165f79d2a478),
    ("docking", Framing::Mavlink, 2456589, 0xb5ff592b451dd0d3),
    ("dropouts", Framing::Ccsds, 1105841, 0x4b7a9b80b743be2b),
    ("dropouts", Framing::Mavlink, 1075176, 0x8c171ad5ab683a98),
    ("power-cycles", Framing::Ccsds, 790981, 0xd2650ff5a0eff4b4),
    ("power-cycles", Framing::Mavlink, 770156, 0x63be8667e56dea8b),
    ("tumbling", Framing::Ccsds, 1323082, 0x229acfbd28a731b7),
    ("tumbling", Framing::Mavlink, 1226493, 0x8462f13b4b26554f),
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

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
    ("case-study", Framing::Ccsds, 2140009, 0x871c277e0eb44686),
    ("case-study", Framing::Mavlink, 2087116, 0xf376dc3b6099a65d),
    (
        "case-study-table-xiv",
        Framing::Ccsds,
        2117998,
        0xc3f7dbef0a2395da,
    ),
    (
        "case-study-table-xiv",
        Framing::Mavlink,
        2066610,
        0x2d83506f56f01128,
    ),
    ("docking", Framing::Ccsds, 2653975, 0x7df08ffc8cccd411),
    ("docking", Framing::Mavlink, 2454535, 0x0db9c0e3dc223bf2),
    ("dropouts", Framing::Ccsds, 1105775, 0x7a25f687091fb35c),
    ("dropouts", Framing::Mavlink, 1075222, 0x19417b510f9da1f5),
    ("power-cycles", Framing::Ccsds, 790915, 0xaebc6609a6cfb72b),
    ("power-cycles", Framing::Mavlink, 770096, 0xa5a06e5631a4e691),
    ("tumbling", Framing::Ccsds, 1322950, 0xf01b2df7fc589bef),
    ("tumbling", Framing::Mavlink, 1226479, 0xe4b3f0fcd2dc2264),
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

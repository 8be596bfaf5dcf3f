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
    ("case-study", Framing::Ccsds, 2139151, 0xf44d3dad5af88ccd),
    ("case-study", Framing::Mavlink, 2086056, 0x3be3fe3b2b1bf89d),
    (
        "case-study-table-xiv",
        Framing::Ccsds,
        2119318,
        0xe716b8d5a7ad8985,
    ),
    (
        "case-study-table-xiv",
        Framing::Mavlink,
        2067126,
        0xb5a445824d610bd1,
    ),
    ("docking", Framing::Ccsds, 2648827, 0x354171cb8b169cf3),
    ("docking", Framing::Mavlink, 2457304, 0x7171be5fddcba3d1),
    ("dropouts", Framing::Ccsds, 1105940, 0xe9bba8ee4268c594),
    ("dropouts", Framing::Mavlink, 1075372, 0xf1bcaec9a72582a1),
    ("power-cycles", Framing::Ccsds, 790948, 0xa90a5d5874a4ccc1),
    ("power-cycles", Framing::Mavlink, 770125, 0xb9ae57a99d4dcf61),
    ("tumbling", Framing::Ccsds, 1322950, 0x4f813ba8a54bf1dd),
    ("tumbling", Framing::Mavlink, 1226425, 0xebe4e5816e8e230c),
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

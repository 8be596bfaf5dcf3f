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
    ("case-study", Framing::Ccsds, 2140009, 0x009f192f7d4c2e97),
    ("case-study", Framing::Mavlink, 2087112, 0x15068dd32a1bb2d0),
    (
        "case-study-table-xiv",
        Framing::Ccsds,
        2117998,
        0x9d9da8314dfccd80,
    ),
    (
        "case-study-table-xiv",
        Framing::Mavlink,
        2066606,
        0x9c704342369fd89d,
    ),
    ("docking", Framing::Ccsds, 2653282, 0x03e288ed628ad6bf),
    ("docking", Framing::Mavlink, 2454324, 0x92c5aa45bf0ab02d),
    ("dropouts", Framing::Ccsds, 1105775, 0xf6894de07ce1fff4),
    ("dropouts", Framing::Mavlink, 1075218, 0x61b9f7d7c0259e83),
    ("power-cycles", Framing::Ccsds, 790915, 0xc5e5fa425ad29c45),
    ("power-cycles", Framing::Mavlink, 770088, 0x7ce10c5a30b7fe92),
    ("tumbling", Framing::Ccsds, 1322950, 0xbff424c21ce70c00),
    ("tumbling", Framing::Mavlink, 1226162, 0x4d716a59bf0436fe),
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

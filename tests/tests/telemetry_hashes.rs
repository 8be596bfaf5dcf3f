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
    ("case-study", Framing::Ccsds, 2139151, 0x77fad5e9cee951c4),
    ("case-study", Framing::Mavlink, 2086675, 0x20c404a0963df8ad),
    (
        "case-study-table-xiv",
        Framing::Ccsds,
        2119186,
        0xeafb32f1a3624c8e,
    ),
    (
        "case-study-table-xiv",
        Framing::Mavlink,
        2068351,
        0x8f520c20ca98e104,
    ),
    ("docking", Framing::Ccsds, 2654206, 0xdb35f6c182237f1a),
    ("docking", Framing::Mavlink, 2458956, 0x93ce2115962e29b1),
    ("dropouts", Framing::Ccsds, 1105973, 0x465b46349b5e7f16),
    ("dropouts", Framing::Mavlink, 1076030, 0xd8f2780e9f99cd70),
    ("power-cycles", Framing::Ccsds, 791080, 0x0026f2a15357ce10),
    ("power-cycles", Framing::Mavlink, 770822, 0xfc14bd43829828d0),
    ("tumbling", Framing::Ccsds, 1323082, 0x5212186890201261),
    ("tumbling", Framing::Mavlink, 1227430, 0x6084d27e08d370d2),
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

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
        2119582,
        0x5785592e1e32addd,
    ),
    (
        "case-study-table-xiv",
        Framing::Mavlink,
        2067371,
        0xafe675bc1e9c20d9,
    ),
    ("docking", Framing::Ccsds, 2648794, 0x724097309e51f9be),
    ("docking", Framing::Mavlink, 2457273, 0xbd0b040f9e8450c5),
    ("dropouts", Framing::Ccsds, 1106006, 0xce4fa8fd20e88ad7),
    ("dropouts", Framing::Mavlink, 1075432, 0x17cd1f440ac234c6),
    ("power-cycles", Framing::Ccsds, 790948, 0x338cdf8b491bfe42),
    ("power-cycles", Framing::Mavlink, 770125, 0x2c37d06ae2910bdb),
    ("tumbling", Framing::Ccsds, 1322983, 0x8ca04d1ba0a2c4d3),
    ("tumbling", Framing::Mavlink, 1226456, 0x5db3d63fab14a3d9),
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

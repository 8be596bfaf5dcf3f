//! The streaming run writes the same files as the in-memory run plus `write_run`, byte
//! for byte (telemetry, both CSV files, report.json and the plots), so streaming changes
//! nothing but the memory a run needs.

use sil::backend::FswBackend;
use sil::output::run_to_dir;
use sil::{run_scenario_with, write_run, Framing, Scenario};
use std::path::{Path, PathBuf};

fn load(name: &str) -> Scenario {
    Scenario::from_file(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml")),
    )
    .unwrap()
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sil-run-to-dir-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn same_files(a: &Path, b: &Path, names: &[&str]) {
    for n in names {
        let (x, y) = (
            std::fs::read(a.join(n)).unwrap(),
            std::fs::read(b.join(n)).unwrap(),
        );
        assert!(!x.is_empty(), "{n} is empty");
        assert!(x == y, "{n} differs ({} and {} bytes)", x.len(), y.len());
    }
}

#[test]
fn streaming_writes_what_the_in_memory_run_writes() {
    let b = FswBackend::default();
    // Power cycles exercise fault edges and events; MAVLink the other framing.
    for (name, duration_s, framing) in [
        ("power-cycles", 70.0, Framing::Ccsds),
        ("dropouts", 60.0, Framing::Mavlink),
    ] {
        let mut s = load(name);
        s.duration_s = duration_s;
        s.faults.retain(|f| f.start_s() < duration_s);
        let (mem, streamed) = (
            scratch(&format!("{name}-mem")),
            scratch(&format!("{name}-stream")),
        );
        let out = run_scenario_with(&b, &s, s.seed, framing).unwrap();
        write_run(&mem, &s, &out).unwrap();
        let (report, files) = run_to_dir(&b, &s, s.seed, framing, &streamed).unwrap();
        // Compared through Debug, which prints every f64 exactly: an empty band's bias is
        // NaN on both sides, and NaN != NaN.
        assert_eq!(format!("{report:?}"), format!("{:?}", out.report));
        assert!(report.nav_samples > 100, "{}", report.nav_samples);
        assert_eq!(files.len(), 4 + 12);
        same_files(
            &mem,
            &streamed,
            &[
                "telemetry.bin",
                "truth.csv",
                "telemetry.csv",
                "report.json",
                "position_time.png",
                "attitude_vs_range.png",
            ],
        );
        let _ = std::fs::remove_dir_all(&mem);
        let _ = std::fs::remove_dir_all(&streamed);
    }
}

/// A 10^5 s run in a hold: run it on a release build and measure its resident memory
/// (docs/sil.md, "Long runs"):
/// `cargo test --release -p sil --test run_to_dir -- --ignored long_run`
/// under `/usr/bin/time -v`.
#[test]
#[ignore = "a 10^5 s run: a memory measurement, not a unit test"]
fn long_run_streams_to_disk() {
    let mut s = load("case-study");
    s.duration_s = 1.0e5;
    if let sil::scenario::TrajectoryConfig::CaseStudy { hold_s, .. } = &mut s.trajectory {
        *hold_s = 2.0e5;
    }
    s.validate().unwrap();
    let dir = scratch("long");
    let (report, _) = run_to_dir(&FswBackend::default(), &s, s.seed, Framing::Ccsds, &dir).unwrap();
    // 5 Hz for 10^5 s, less the first 5 s of settling.
    assert!(report.nav_samples > 499_000, "{}", report.nav_samples);
    let csv = std::fs::metadata(dir.join("telemetry.csv")).unwrap().len();
    assert!(csv > 100_000_000, "{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}

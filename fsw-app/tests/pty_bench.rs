//! A manual bench on pseudo-terminals: two emulated Northstar sensors (case-study geometry,
//! the target held at [0 0 10] in) served on pty pairs for `BENCH_SECONDS` (default 120),
//! so `fsw-app run` can be started by hand on the printed slave devices (docs/bench.md).
//!
//! `cargo test -p fsw-app --test pty_bench -- --ignored --nocapture`
//!
//! It only serves the sensors; the scripted faults are the end-to-end test's.

mod common;

use common::{beacon_views, open_pty, EmuBridge};
use std::time::Duration;

#[test]
#[ignore = "manual bench: serves emulated sensors on ptys for BENCH_SECONDS"]
fn serve_emulated_sensors_on_ptys() {
    let seconds: u64 = std::env::var("BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(120);
    let cfg = fsw_core::AppConfig::case_study();
    let truth_m = nalgebra::Vector3::new(0.0, 0.0, nav_types::units::inches_to_metres(10.0));
    let ptys = [open_pty(), open_pty()];
    let masters = ptys.iter().map(|p| p.master.try_clone().unwrap()).collect();
    let _bridge = EmuBridge::start(masters, beacon_views(&cfg, truth_m, 5000.0), 11);
    eprintln!(
        "emulated sensors on {} and {} for {seconds} s; run for example\n  \
         fsw-app run --sensor {} --sensor {} --telemetry udp://127.0.0.1:5600 --commands udp://127.0.0.1:5601",
        ptys[0].path, ptys[1].path, ptys[0].path, ptys[1].path
    );
    std::thread::sleep(Duration::from_secs(seconds));
}

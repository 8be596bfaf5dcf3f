//! Shared pieces of the fuzz targets (docs/fuzzing.md): telecommand builders that compute
//! headers and CRCs themselves, telemetry invariants (every field finite, packets
//! re-encode byte for byte), an in-memory serial port, and the whole-app harness the
//! `app` target and the seed generator both drive.
//!
//! The builders take their choices from `arbitrary::Unstructured`, so the fuzzer's bytes
//! pick *which* valid packet to build (and how to damage it) instead of having to guess a
//! CRC: accepted telecommands and complete uploads come in the first executions.

pub mod harness;
pub mod port;
pub mod tc;
pub mod tm;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

static EXECS: AtomicU64 = AtomicU64::new(0);

/// Counts one execution (call first in every target), for [`milestone`].
pub fn exec() {
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now);
    EXECS.fetch_add(1, Ordering::Relaxed);
}

/// Prints, once per process, that a deep state was reached, with the executions and the
/// seconds it took (docs/fuzzing.md reads these lines: "time to the deep state").
pub fn milestone(name: &str, seen: &AtomicBool) {
    if !seen.swap(true, Ordering::Relaxed) {
        let execs = EXECS.load(Ordering::Relaxed);
        eprintln!("MILESTONE {name}: execution {execs}");
    }
}

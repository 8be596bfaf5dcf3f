//! The CTA calibration CSV reader (`ground calibrate fit`'s input; seeded with files the
//! writer made): parsing never panics, a refusal names its line (and column), and what
//! parses writes back and re-reads to the same rows exactly (the writer uses shortest
//! round-trip numbers), then pools without panicking.
#![no_main]

use calibration_fit::csv::{parse_csv, pool_rows, write_csv};
use libfuzzer_sys::fuzz_target;
use std::sync::atomic::AtomicBool;

static PARSED: AtomicBool = AtomicBool::new(false);

fuzz_target!(|data: &[u8]| {
    relnav_fuzz::exec();
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match parse_csv(text) {
        Ok(rows) => {
            if !rows.is_empty() {
                relnav_fuzz::milestone("CSV rows parsed", &PARSED);
            }
            let mut out = Vec::new();
            write_csv(&mut out, &rows).expect("writes to memory");
            let again = parse_csv(std::str::from_utf8(&out).expect("the writer writes UTF-8"))
                .unwrap_or_else(|e| panic!("the writer's own output is refused: {e}"));
            // NaN fields compare unequal: compare the written bytes instead.
            let mut out2 = Vec::new();
            write_csv(&mut out2, &again).expect("writes to memory");
            assert_eq!(out, out2, "write, read, write differs");
            let _ = pool_rows(&rows, None);
        }
        Err(e) => {
            assert!(e.line >= 1, "{e}");
            assert!(!e.message.is_empty());
        }
    }
});

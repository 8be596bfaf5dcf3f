//! Scenario files (seeded with the shipped ones, a dictionary of their keys): parsing and
//! validation never panic, a refusal names a field in words (no Debug dump), and nothing
//! the validator accepts is refused by what comes after it: the flight setup, the app
//! configuration (`sil::backend::app_config`), the app's boot and the truth model; an
//! accepted scenario also survives a TOML round trip unchanged.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sil::run::{FlightSetup, Framing};
use sil::Scenario;
use std::sync::atomic::AtomicBool;

static ACCEPTED: AtomicBool = AtomicBool::new(false);

fuzz_target!(|data: &[u8]| {
    relnav_fuzz::exec();
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let s = match Scenario::from_toml_str(text) {
        Ok(s) => s,
        Err(e) => {
            assert!(!e.path.is_empty() && !e.reason.is_empty(), "{e}");
            for dump in ["ScenarioError", "Some(", "{ "] {
                assert!(
                    !e.reason.contains(dump) || e.path == "<toml>",
                    "Debug dump in: {e}"
                );
            }
            return;
        }
    };
    relnav_fuzz::milestone("scenario accepted", &ACCEPTED);
    let setup = FlightSetup::from_scenario(&s).expect("a validated scenario has a flight setup");
    let cfg = sil::backend::app_config(&setup, Framing::Ccsds)
        .unwrap_or_else(|e| panic!("accepted, but the app configuration is refused: {e}"));
    fsw_core::App::new(cfg, &[])
        .unwrap_or_else(|e| panic!("accepted, but the app does not boot: {e:?}"));
    let truth = sil::truth::Truth::new(&s, &Default::default()).expect("truth");
    let st = truth.state(s.duration_s);
    assert!(
        st.position_m.iter().all(|v| v.is_finite()),
        "truth at the end: {st:?}"
    );
    let again = toml::to_string(&s).expect("serialises");
    assert_eq!(
        Scenario::from_toml_str(&again).as_ref(),
        Ok(&s),
        "TOML round trip"
    );
});

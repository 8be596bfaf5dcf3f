//! Arbitrary bytes into both parsers: no panic, and the byte accounting holds.
#![no_main]
use libfuzzer_sys::fuzz_target;
use northstar_driver::protocol::{encode_frame, Command, Response, MAX_FRAME};
use northstar_driver::{Parsed, Parser};

fuzz_target!(|data: &[u8]| {
    let mut p = Parser::<Response>::new();
    let mut consumed = 0usize;
    let mut bad_payload = false;
    p.feed(data, |x| match x {
        Parsed::Frame(r) => {
            let mut buf = [0u8; MAX_FRAME];
            consumed += encode_frame(&r, &mut buf).expect("re-encodes");
        }
        Parsed::Fault(northstar_driver::FrameFault::BadPayload { .. }) => bad_payload = true,
        Parsed::Fault(_) => {}
    });
    if !bad_payload {
        assert_eq!(consumed + p.bytes_skipped() as usize + p.buffered(), data.len());
    }
    let mut c = Parser::<Command>::new();
    c.feed(data, |_| {});
});

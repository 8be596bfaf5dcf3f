//! The sensor-link frame parser, byte by byte, in both directions. After every byte the
//! accounting holds: bytes in frames + bytes skipped + bytes buffered = bytes fed (a
//! CRC-valid candidate whose payload does not decode is replayed like any rejected one);
//! every decoded frame re-encodes to bytes that occur, in that order, in the input.
#![no_main]

use libfuzzer_sys::fuzz_target;
use northstar_driver::protocol::{encode_frame, Command, Message, Response, MAX_FRAME};
use northstar_driver::{FrameFault, Parsed, Parser};
use std::sync::atomic::AtomicBool;

static FRAME: AtomicBool = AtomicBool::new(false);
static BAD_PAYLOAD: AtomicBool = AtomicBool::new(false);

fn check<M: Message + core::fmt::Debug>(data: &[u8]) {
    let mut p = Parser::<M>::new();
    let mut in_frames = 0usize;
    let mut search_from = 0usize;
    for (i, &b) in data.iter().enumerate() {
        let mut events = Vec::new();
        p.feed_byte(b, &mut |x| events.push(x));
        let fed = i + 1;
        for e in events {
            match e {
                Parsed::Frame(m) => {
                    let mut buf = [0u8; MAX_FRAME];
                    let n = encode_frame(&m, &mut buf).expect("a decoded frame re-encodes");
                    in_frames += n;
                    let at = data[search_from..fed]
                        .windows(n)
                        .position(|w| w == &buf[..n])
                        .unwrap_or_else(|| panic!("{m:?} re-encodes to bytes not in the input"));
                    search_from += at + n;
                    relnav_fuzz::milestone("frame decoded", &FRAME);
                }
                Parsed::Fault(FrameFault::BadPayload { .. }) => {
                    relnav_fuzz::milestone("CRC-valid payload refused", &BAD_PAYLOAD);
                }
                Parsed::Fault(_) => {}
            }
        }
        assert_eq!(
            in_frames + p.bytes_skipped() as usize + p.buffered(),
            fed,
            "byte accounting after byte {i}"
        );
    }
}

fuzz_target!(|data: &[u8]| {
    relnav_fuzz::exec();
    check::<Response>(data);
    check::<Command>(data);
});

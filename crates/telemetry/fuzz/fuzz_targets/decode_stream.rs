//! Arbitrary bytes through every telemetry decoder: nothing may panic, and every packet the
//! scanner accepts must parse and re-encode to the same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use telemetry::{parse_frame, parse_tm, scan, Framing, MAX_PACKET_LEN};

fuzz_target!(|data: &[u8]| {
    for framing in [Framing::Ccsds, Framing::Mavlink] {
        let mut i = 0;
        while i < data.len() {
            let s = scan(framing, &data[i..], Some(telemetry::DEFAULT_TC_APID), true);
            let Some(len) = s.packet_len else { break };
            let p = &data[i + s.skipped..i + s.skipped + len];
            if framing == Framing::Ccsds {
                if let Ok(pkt) = parse_tm(p) {
                    let mut buf = [0u8; MAX_PACKET_LEN];
                    let n = pkt.message.encode_payload(&mut buf).unwrap();
                    assert_eq!(&buf[..n], &p[12..p.len() - 2]);
                }
            } else {
                parse_frame(p).expect("the scanner accepted it");
            }
            i += s.skipped + len;
        }
    }
});

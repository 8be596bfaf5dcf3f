//! Telemetry bytes (seeded with real SIL streams) through the flight-side scanner and the
//! ground `Decoder`, in both framings. Every packet the scanner accepts parses and
//! re-encodes byte for byte (a TM) or passes the telecommand length and CRC checks; the
//! bytes add up (skipped + packets = input); and the ground decoder fed in fuzzer-chosen
//! chunks (`push`, then `finish`) finds exactly the packets, at the same offsets, as one
//! pass over the whole input, with its summary agreeing.
#![no_main]

use ground::decode::Decoder;
use libfuzzer_sys::fuzz_target;
use std::sync::atomic::AtomicBool;
use telemetry::{decode_tc, scan, Framing, TcError, DEFAULT_TC_APID};

static TM: AtomicBool = AtomicBool::new(false);

/// (offset, length) of each packet one pass over the whole input finds.
fn whole(framing: Framing, data: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let (mut i, mut skipped) = (0usize, 0usize);
    loop {
        let s = scan(framing, &data[i..], Some(DEFAULT_TC_APID), true);
        skipped += s.skipped;
        i += s.skipped;
        let Some(len) = s.packet_len else { break };
        let p = &data[i..i + len];
        let is_tc = framing == Framing::Ccsds && p[0] & 0x10 != 0;
        if is_tc {
            // The scanner checked the length and the CRC; the rest is the decoder's call.
            let r = decode_tc(p, DEFAULT_TC_APID);
            assert!(
                !matches!(r, Err(TcError::BadCrc { .. } | TcError::BadLength { .. })),
                "{r:?}"
            );
        } else {
            // Fields may be anything here (a forged packet with a NaN is valid on the
            // wire); finiteness is checked on what the app emits (the `app` target).
            relnav_fuzz::tm::check(framing, p);
            relnav_fuzz::milestone("telemetry packet", &TM);
        }
        out.push((i, len));
        i += len;
    }
    let in_packets: usize = out.iter().map(|p| p.1).sum();
    assert_eq!(
        i,
        data.len(),
        "an end-of-stream scan leaves nothing undecided"
    );
    assert_eq!(skipped + in_packets, data.len(), "byte accounting");
    out
}

fuzz_target!(|data: &[u8]| {
    relnav_fuzz::exec();
    let (cuts, data) = data.split_at(data.len().min(4));
    for framing in [Framing::Ccsds, Framing::Mavlink] {
        let expected = whole(framing, data);
        let mut d = Decoder::new(framing, Some(DEFAULT_TC_APID));
        let mut got = Vec::new();
        let mut rest = data;
        for &c in cuts {
            let (a, b) = rest.split_at(rest.len().min(usize::from(c)));
            d.push(a, &mut |x| got.push(x.offset as usize));
            rest = b;
        }
        d.push(rest, &mut |x| got.push(x.offset as usize));
        let summary = d.finish(&mut |x| got.push(x.offset as usize));
        assert_eq!(
            summary.bytes as usize,
            data.len(),
            "ground decoder byte count"
        );
        let expected_offsets: Vec<usize> = expected.iter().map(|e| e.0).collect();
        assert_eq!(got, expected_offsets, "streamed and whole decodes differ");
        assert_eq!(summary.total_packets() as usize, expected.len());
        let in_packets: usize = expected.iter().map(|e| e.1).sum();
        assert_eq!(
            summary.bytes_skipped as usize + in_packets,
            data.len(),
            "ground summary"
        );
    }
});

//! Property tests: arbitrary input never panics; valid packets interleaved with garbage are
//! all recovered; any flipped bit is caught.

mod common;

use proptest::prelude::*;
use telemetry::*;

fn framing() -> impl Strategy<Value = Framing> {
    prop_oneof![Just(Framing::Ccsds), Just(Framing::Mavlink)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600), apid in 0u16..0x800) {
        let _ = parse_tm(&bytes);
        let _ = parse_frame(&bytes);
        let _ = decode_tc(&bytes, apid);
        let _ = tc::peek_tc(&bytes);
        for f in [Framing::Ccsds, Framing::Mavlink] {
            for eof in [false, true] {
                let s = scan(f, &bytes, Some(apid), eof);
                prop_assert!(s.skipped + s.packet_len.unwrap_or(0) <= bytes.len());
            }
            let _ = common::recover(f, &bytes);
        }
    }

    #[test]
    fn packets_between_garbage_are_all_recovered(
        framing in framing(),
        parts in proptest::collection::vec(
            (0usize..CATALOG.len(), any::<u64>(), proptest::collection::vec(any::<u8>(), 0..80)),
            1..12,
        ),
    ) {
        let mut ccsds = CcsdsFramer::new();
        let mut mav = MavlinkFramer::default();
        let mut stream = Vec::new();
        let mut sent = Vec::new();
        for (which, seed, garbage) in &parts {
            stream.extend_from_slice(garbage);
            let m = common::sample(&CATALOG[*which], *seed);
            stream.extend_from_slice(&common::frame(framing, &mut ccsds, &mut mav, &m));
            sent.push(m);
        }
        stream.extend_from_slice(&parts[0].2);
        let (got, _) = common::recover(framing, &stream);
        prop_assert_eq!(common::keys(&got), common::keys(&sent));
    }

    #[test]
    fn a_flipped_bit_is_always_caught(framing in framing(), which in 0usize..CATALOG.len(), seed in any::<u64>(), bit in any::<prop::sample::Index>()) {
        let mut ccsds = CcsdsFramer::new();
        let mut mav = MavlinkFramer::default();
        let m = common::sample(&CATALOG[which], seed);
        let mut p = common::frame(framing, &mut ccsds, &mut mav, &m);
        let b = bit.index(p.len() * 8);
        p[b / 8] ^= 1 << (b % 8);
        match framing {
            Framing::Ccsds => prop_assert!(parse_tm(&p).is_err()),
            Framing::Mavlink => prop_assert!(parse_frame(&p).is_err()),
        }
        // In a stream between two good packets, only the damaged one is lost.
        let good = common::frame(framing, &mut ccsds, &mut mav, &m);
        let mut stream = good.clone();
        stream.extend_from_slice(&p);
        stream.extend_from_slice(&good);
        let (got, _) = common::recover(framing, &stream);
        prop_assert_eq!(common::keys(&got), common::keys(&[m, m]));
    }

    #[test]
    fn telecommand_bit_flips_are_rejected(bit in any::<prop::sample::Index>(), mode in 0u8..5) {
        let mut buf = [0u8; MAX_PACKET_LEN];
        let n = encode_tc(&tc::SetMode { mode }.into(), DEFAULT_TC_APID, 3, &mut buf).unwrap();
        let b = bit.index(n * 8);
        buf[b / 8] ^= 1 << (b % 8);
        prop_assert!(decode_tc(&buf[..n], DEFAULT_TC_APID).is_err());
    }
}

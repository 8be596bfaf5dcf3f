//! Golden bytes of every frame type (the same arrays are in docs/northstar-protocol.md,
//! computed there independently of this crate's CRC), round trips, and the parser's
//! recovery and fault accounting under proptest.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::indexing_slicing, clippy::unwrap_used)]

use heapless::Vec as HVec;
use nav_types::{FrequencyId, SensitivityLevel};
use northstar_driver::parser::{FrameFault, Parsed, Parser};
use northstar_driver::protocol::{
    encode_frame, Command, LengthCheck, Message, NackReason, RawBeacon, RawReport, Response,
    Sensitivity, CRC16, CRC_LEN, HEADER_LEN, MAX_FRAME, SYNC0, SYNC1,
};
use proptest::prelude::*;

fn commands() -> Vec<(Command, &'static [u8])> {
    vec![
        (
            Command::SetSensitivity(Sensitivity::Fixed(SensitivityLevel::L1)),
            &[0xA5, 0x5A, 0x01, 0x01, 0x01, 0xBC, 0xD8],
        ),
        (
            Command::SetSensitivity(Sensitivity::Auto),
            &[0xA5, 0x5A, 0x01, 0x01, 0x00, 0x9D, 0xC8],
        ),
        (
            Command::SetSamples(4500),
            &[0xA5, 0x5A, 0x02, 0x02, 0x94, 0x11, 0xF7, 0xD1],
        ),
        (
            Command::SetBaud(115_200),
            &[0xA5, 0x5A, 0x03, 0x04, 0x00, 0xC2, 0x01, 0x00, 0x50, 0x32],
        ),
        (
            Command::SetIntensityScale(10),
            &[0xA5, 0x5A, 0x04, 0x02, 0x0A, 0x00, 0x9A, 0xCF],
        ),
        (
            Command::SetAutocalibration(false),
            &[0xA5, 0x5A, 0x05, 0x01, 0x00, 0x5D, 0x14],
        ),
        (
            Command::SetBeacons(HVec::from_slice(&[0, 1, 2, 3, 4]).unwrap()),
            &[
                0xA5, 0x5A, 0x06, 0x06, 0x05, 0x00, 0x01, 0x02, 0x03, 0x04, 0xD2, 0x5E,
            ],
        ),
        (
            Command::SetContinuous(true),
            &[0xA5, 0x5A, 0x07, 0x01, 0x01, 0x1C, 0x6A],
        ),
        (Command::Query, &[0xA5, 0x5A, 0x08, 0x00, 0xA6, 0x94]),
        (Command::GetFirmware, &[0xA5, 0x5A, 0x09, 0x00, 0x97, 0xA7]),
        (Command::Reset, &[0xA5, 0x5A, 0x0A, 0x00, 0xC4, 0xF2]),
    ]
}

fn responses() -> Vec<(Response, &'static [u8])> {
    let f = |i| FrequencyId::new(i).unwrap();
    let report = RawReport {
        seq: 0x0102,
        beacons: HVec::from_slice(&[
            RawBeacon {
                frequency: f(0),
                level: SensitivityLevel::L1,
                x_raw: -1234,
                y_raw: 567,
                intensity_raw: 5000,
            },
            RawBeacon {
                frequency: f(4),
                level: SensitivityLevel::L1,
                x_raw: i16::MAX,
                y_raw: i16::MIN,
                intensity_raw: u16::MAX,
            },
        ])
        .unwrap(),
    };
    vec![
        (
            Response::Ack { command: 0x02 },
            &[0xA5, 0x5A, 0x81, 0x01, 0x02, 0x85, 0xD3],
        ),
        (
            Response::Nack {
                command: 0x02,
                reason: NackReason::OutOfRange,
            },
            &[0xA5, 0x5A, 0x82, 0x02, 0x02, 0x01, 0xB3, 0xAC],
        ),
        (
            Response::Firmware { revision: 205 },
            &[0xA5, 0x5A, 0x83, 0x02, 0xCD, 0x00, 0x4C, 0xCC],
        ),
        (
            Response::Banner { revision: 205 },
            &[0xA5, 0x5A, 0x84, 0x02, 0xCD, 0x00, 0x61, 0x9D],
        ),
        (
            Response::Report(report),
            &[
                0xA5, 0x5A, 0x90, 0x13, 0x02, 0x01, 0x02, 0x00, 0x01, 0x2E, 0xFB, 0x37, 0x02, 0x88,
                0x13, 0x04, 0x01, 0xFF, 0x7F, 0x00, 0x80, 0xFF, 0xFF, 0xAC, 0x98,
            ],
        ),
    ]
}

fn encode<M: Message>(m: &M) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME];
    let n = encode_frame(m, &mut buf).unwrap();
    buf[..n].to_vec()
}

fn parse_all<M: Message + Clone>(bytes: &[u8]) -> (Vec<M>, Vec<FrameFault>, Parser<M>) {
    let mut p = Parser::<M>::new();
    let mut frames = Vec::new();
    let mut faults = Vec::new();
    p.feed(bytes, |x| match x {
        Parsed::Frame(m) => frames.push(m),
        Parsed::Fault(f) => faults.push(f),
    });
    (frames, faults, p)
}

#[test]
fn every_command_matches_its_golden_bytes_and_round_trips() {
    let all = commands();
    // Every command type of the protocol is covered.
    assert_eq!(
        all.iter()
            .map(|(c, _)| c.frame_type())
            .collect::<std::collections::BTreeSet<_>>()
            .len(),
        10
    );
    for (cmd, golden) in all {
        assert_eq!(encode(&cmd), golden, "{cmd:?}");
        let (frames, faults, p) = parse_all::<Command>(golden);
        assert_eq!(frames, vec![cmd]);
        assert!(faults.is_empty());
        assert_eq!(p.bytes_skipped(), 0);
    }
}

#[test]
fn every_response_matches_its_golden_bytes_and_round_trips() {
    for (resp, golden) in responses() {
        assert_eq!(encode(&resp), golden, "{resp:?}");
        let (frames, faults, _) = parse_all::<Response>(golden);
        assert_eq!(frames, vec![resp]);
        assert!(faults.is_empty());
    }
}

#[test]
fn each_fault_kind_is_classified() {
    let golden = responses()[2].1.to_vec(); // firmware
    let mut bad_crc = golden.clone();
    *bad_crc.last_mut().unwrap() ^= 0x40;
    let n = golden.len();
    let computed = u16::from_le_bytes([golden[n - 2], golden[n - 1]]);
    let found = computed ^ 0x4000;
    let cases: Vec<(Vec<u8>, FrameFault)> = vec![
        (
            bad_crc,
            FrameFault::BadCrc {
                frame_type: 0x83,
                found,
                computed,
            },
        ),
        (vec![0xA5, 0x5A, 0x90, 49], FrameFault::Oversize { len: 49 }),
        (
            vec![0xA5, 0x5A, 0x42],
            FrameFault::UnknownType { frame_type: 0x42 },
        ),
        (
            vec![0xA5, 0x5A, 0x90, 12],
            FrameFault::BadLength {
                frame_type: 0x90,
                len: 12,
            },
        ),
    ];
    for (bytes, want) in cases {
        let (frames, faults, p) = parse_all::<Response>(&bytes);
        assert!(frames.is_empty());
        assert_eq!(faults, vec![want]);
        assert_eq!(p.bytes_skipped() as usize, bytes.len());
    }
    // CRC valid but a frequency id of 40 and a level of 5: one bad-payload fault, and
    // its bytes replayed (no frame inside them), so all of them end up skipped.
    let mut body = vec![0x90, 11, 0, 0, 1, 40, 1, 0, 0, 0, 0, 0, 0];
    let crc = northstar_driver::protocol::CRC16.checksum(&body);
    body.extend_from_slice(&crc.to_le_bytes());
    let mut frame = vec![0xA5, 0x5A];
    frame.extend_from_slice(&body);
    let (frames, faults, p) = parse_all::<Response>(&frame);
    assert!(frames.is_empty());
    assert_eq!(faults, vec![FrameFault::BadPayload { frame_type: 0x90 }]);
    assert_eq!(p.bytes_skipped() as usize, frame.len());
}

/// The case proptest found (CI, 2026-12-18): a report cut after 7 bytes, an ack, then 19
/// bytes of garbage whose last two happen to be the CRC of the 31 bytes before them. The
/// false candidate passes its CRC and does not decode; the ack inside it must come out.
#[test]
fn crc_valid_false_candidate_that_does_not_decode_gives_back_the_frame_inside() {
    let zero = RawBeacon {
        frequency: FrequencyId::new(0).unwrap(),
        level: SensitivityLevel::L1,
        x_raw: 0,
        y_raw: 0,
        intensity_raw: 0,
    };
    let cut = encode(&Response::Report(RawReport {
        seq: 29779,
        beacons: HVec::from_slice(&[zero, zero, zero]).unwrap(),
    }));
    let ack3 = encode(&Response::Ack { command: 3 });
    let garbage = [
        215u8, 209, 195, 67, 174, 177, 156, 47, 54, 248, 70, 150, 231, 245, 131, 29, 60, 136, 18,
    ];
    let mut stream = cut[..7].to_vec();
    stream.extend_from_slice(&ack3);
    stream.extend_from_slice(&garbage);
    // The premise: those 33 bytes are a CRC-valid 0x90 frame of length 27.
    let candidate = &stream[..cut.len()];
    let crc = northstar_driver::protocol::CRC16.checksum(&candidate[2..candidate.len() - 2]);
    assert_eq!(crc.to_le_bytes(), candidate[candidate.len() - 2..]);
    let (frames, faults, p) = parse_all::<Response>(&stream);
    assert_eq!(frames, vec![Response::Ack { command: 3 }]);
    assert_eq!(faults, vec![FrameFault::BadPayload { frame_type: 0x90 }]);
    assert_eq!(p.bytes_skipped() as usize + ack3.len(), stream.len());
}

/// True when some candidate in `stream` that is not one of the frames sent (their starts
/// are `sent_at`) passes its CRC and decodes: the one-in-65,536 coincidence a 16-bit CRC
/// cannot catch, in which a false frame is indistinguishable from a real one.
fn decodable_false_candidate(stream: &[u8], sent_at: &[usize]) -> bool {
    (0..stream.len().saturating_sub(HEADER_LEN))
        .filter(|at| !sent_at.contains(at))
        .any(|at| {
            let (ft, len) = (stream[at + 2], usize::from(stream[at + 3]));
            let total = HEADER_LEN + len + CRC_LEN;
            stream[at] == SYNC0
                && stream[at + 1] == SYNC1
                && Response::check_length(ft, len) == LengthCheck::Ok
                && at + total <= stream.len()
                && {
                    let frame = &stream[at..at + total];
                    let crc = CRC16.checksum(&frame[2..total - CRC_LEN]);
                    crc.to_le_bytes() == frame[total - CRC_LEN..]
                        && Response::decode(ft, &frame[HEADER_LEN..total - CRC_LEN]).is_some()
                }
        })
}

#[test]
fn frame_hidden_inside_a_false_candidate_is_recovered() {
    // A false header claiming a 43-byte report swallows a real frame; replay finds it.
    let real = responses()[2].1;
    let mut bytes = vec![0xA5, 0x5A, 0x90, 43];
    bytes.extend_from_slice(real);
    bytes.extend(std::iter::repeat_n(0x11, 40));
    let (frames, faults, _) = parse_all::<Response>(&bytes);
    assert_eq!(frames, vec![Response::Firmware { revision: 205 }]);
    assert!(
        matches!(faults.as_slice(), [FrameFault::BadCrc { frame_type: 0x90, found, computed }] if found != computed),
        "{faults:?}"
    );
}

fn beacon() -> impl Strategy<Value = RawBeacon> {
    (0u8..40, 1u8..=4, any::<i16>(), any::<i16>(), any::<u16>()).prop_map(|(f, l, x, y, i)| {
        RawBeacon {
            frequency: FrequencyId::new(f).unwrap(),
            level: SensitivityLevel::from_number(l).unwrap(),
            x_raw: x,
            y_raw: y,
            intensity_raw: i,
        }
    })
}

fn response() -> impl Strategy<Value = Response> {
    prop_oneof![
        (1u8..=10).prop_map(|c| Response::Ack { command: c }),
        (1u8..=10, 1u8..=3).prop_map(|(c, r)| Response::Nack {
            command: c,
            reason: NackReason::from_code(r)
        }),
        any::<u16>().prop_map(|r| Response::Firmware { revision: r }),
        any::<u16>().prop_map(|r| Response::Banner { revision: r }),
        (any::<u16>(), proptest::collection::vec(beacon(), 1..=5)).prop_map(|(seq, b)| {
            Response::Report(RawReport {
                seq,
                beacons: HVec::from_slice(&b).unwrap(),
            })
        }),
    ]
}

/// A deliberately bad piece of stream and the fault it must produce.
#[derive(Clone, Debug)]
enum Injected {
    Garbage(Vec<u8>),
    BadCrc(Response, u8),
    Oversize(u8),
    UnknownType(u8),
    BadLength(u8),
}

fn injected() -> impl Strategy<Value = Injected> {
    prop_oneof![
        proptest::collection::vec(any::<u8>().prop_filter("no sync", |b| *b != SYNC0), 0..40)
            .prop_map(Injected::Garbage),
        (response(), 1u8..=255).prop_map(|(r, x)| Injected::BadCrc(r, x)),
        (49u8..=255).prop_map(Injected::Oversize),
        (0u8..=255)
            .prop_filter("unknown", |t| ![0x81, 0x82, 0x83, 0x84, 0x90].contains(t))
            .prop_map(Injected::UnknownType),
        (0u8..=48)
            .prop_filter("bad", |l| *l != 1)
            .prop_map(Injected::BadLength),
    ]
}

fn has_inner_sync(frame: &[u8]) -> bool {
    frame[1..].contains(&SYNC0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic_and_are_accounted(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        // Every byte is in a frame, skipped, or buffered, in both directions (a CRC-valid
        // candidate that does not decode is replayed, not consumed).
        let (frames, _, p) = parse_all::<Response>(&bytes);
        let frame_bytes: usize = frames.iter().map(|f| encode(f).len()).sum();
        prop_assert_eq!(frame_bytes + p.bytes_skipped() as usize + p.buffered(), bytes.len());
        let (cframes, _, cp) = parse_all::<Command>(&bytes);
        let cframe_bytes: usize = cframes.iter().map(|f| encode(f).len()).sum();
        prop_assert_eq!(cframe_bytes + cp.bytes_skipped() as usize + cp.buffered(), bytes.len());
    }

    #[test]
    fn frames_among_faults_are_all_recovered_in_order_and_every_fault_counted(
        items in proptest::collection::vec((injected(), response()), 1..30)
    ) {
        let mut stream = Vec::new();
        let mut sent = Vec::new();
        let mut want = [0usize; 4]; // bad crc, oversize, unknown, bad length
        let mut want_skipped = 0usize;
        for (bad, good) in &items {
            let good_bytes = encode(good);
            // Exact accounting needs frames with no sync byte inside (else a replay
            // could legitimately find extra false candidates); others are skipped.
            if has_inner_sync(&good_bytes) { continue; }
            let bad_bytes = match bad {
                Injected::Garbage(g) => g.clone(),
                Injected::BadCrc(r, x) => {
                    let mut b = encode(r);
                    if has_inner_sync(&b) { continue; }
                    *b.last_mut().unwrap() ^= x;
                    want[0] += 1;
                    b
                }
                Injected::Oversize(l) => { want[1] += 1; vec![0xA5, 0x5A, 0x90, *l] }
                Injected::UnknownType(t) => { want[2] += 1; vec![0xA5, 0x5A, *t] }
                Injected::BadLength(l) => { want[3] += 1; vec![0xA5, 0x5A, 0x81, *l] }
            };
            want_skipped += bad_bytes.len();
            stream.extend_from_slice(&bad_bytes);
            stream.extend_from_slice(&good_bytes);
            sent.push(good.clone());
        }
        let (frames, faults, p) = parse_all::<Response>(&stream);
        prop_assert_eq!(&frames, &sent);
        let count = |k: fn(&FrameFault) -> bool| faults.iter().filter(|f| k(f)).count();
        prop_assert_eq!(count(|f| matches!(f, FrameFault::BadCrc { .. })), want[0]);
        prop_assert_eq!(count(|f| matches!(f, FrameFault::Oversize { .. })), want[1]);
        prop_assert_eq!(count(|f| matches!(f, FrameFault::UnknownType { .. })), want[2]);
        prop_assert_eq!(count(|f| matches!(f, FrameFault::BadLength { .. })), want[3]);
        prop_assert_eq!(faults.len(), want.iter().sum::<usize>());
        prop_assert_eq!(p.bytes_skipped() as usize, want_skipped);
        prop_assert_eq!(p.buffered(), 0);
    }

    #[test]
    fn frames_survive_arbitrary_garbage_and_truncated_frames(
        items in proptest::collection::vec(
            (proptest::collection::vec(any::<u8>(), 0..60), response(), response(), 0usize..48),
            1..20)
    ) {
        // Garbage may contain sync bytes and truncated frames (a frame cut short, the
        // emulator's "truncated frame" fault); every complete frame still comes out.
        let mut stream = Vec::new();
        let mut sent = Vec::new();
        let mut sent_at = Vec::new();
        for (garbage, cut, good, keep) in &items {
            let c = encode(cut);
            let g = encode(good);
            let keep = (*keep).min(c.len() - 1);
            // Skip the (1 in 2^16) coincidence where the good frame's first bytes are
            // exactly the bytes cut off: then the "truncated" frame is complete.
            if g.starts_with(&c[keep..]) { continue; }
            stream.extend_from_slice(garbage);
            stream.extend_from_slice(&c[..keep]);
            sent_at.push(stream.len());
            stream.extend_from_slice(&g);
            sent.push(good.clone());
        }
        // A truncated frame's candidate may still be waiting for bytes at the end of the
        // stream (on a live link the next frame completes it); one frame of idle filler
        // settles it.
        stream.extend(std::iter::repeat_n(0u8, MAX_FRAME));
        // A false candidate that passes the CRC and decodes is a frame to any parser;
        // such a stream (about one in 65,536 false candidates) proves nothing here.
        prop_assume!(!decodable_false_candidate(&stream, &sent_at));
        let (frames, _, _) = parse_all::<Response>(&stream);
        prop_assert_eq!(frames, sent);
    }
}

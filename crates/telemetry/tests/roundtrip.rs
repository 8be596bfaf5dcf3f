//! Round trips of every message in both framings, the layout invariants, and golden bytes
//! checked against independent bit-by-bit CRC implementations.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::cast_possible_truncation)]

mod common;

use telemetry::ccsds::{PrimaryHeader, TM_OVERHEAD};
use telemetry::mavlink::{HEADER_LEN, STX_V2};
use telemetry::wire::{read_element, Value};
use telemetry::*;

#[test]
fn payload_layout_is_a_bijection_of_the_declared_fields() {
    for def in CATALOG {
        assert_eq!(
            def.wire_len,
            def.fields.iter().map(|f| f.size()).sum::<usize>()
        );
        assert!(def.wire_len <= MAX_PAYLOAD_LEN);
        const { assert!(MAX_PAYLOAD_LEN <= 255) };
        assert_eq!(def.fields[0].name, "time_us", "{}", def.name);
        for seed in 0..20 {
            let m = common::sample(def, seed);
            let mut a = [0u8; 255];
            let n = m.encode_payload(&mut a).unwrap();
            assert_eq!(n, def.wire_len);
            // Re-decoding and re-encoding gives the very same bytes: nothing is a varint.
            let back = TmMessage::decode_payload(def.apid, &a[..n]).unwrap();
            let mut b = [0u8; 255];
            back.encode_payload(&mut b).unwrap();
            assert_eq!(a[..n], b[..n], "{}", def.name);
            assert_eq!(back.def(), def);
            assert_eq!(
                back.time_us(),
                u64::from_le_bytes(a[..8].try_into().unwrap())
            );
        }
        // Wrong lengths are refused.
        let zeros = [0u8; 256];
        assert_eq!(
            TmMessage::decode_payload(def.apid, &zeros[..def.wire_len + 1]),
            Err(PayloadError::BadLength {
                expected: def.wire_len,
                found: def.wire_len + 1
            })
        );
        assert_eq!(
            TmMessage::decode_payload(def.apid, &zeros[..def.wire_len - 1]),
            Err(PayloadError::BadLength {
                expected: def.wire_len,
                found: def.wire_len - 1
            })
        );
        let mut small = [0u8; 8];
        assert_eq!(
            common::sample(def, 1).encode_payload(&mut small),
            Err(PayloadError::BufferTooSmall {
                needed: def.wire_len,
                available: 8
            })
        );
    }
    // APIDs and MAVLink ids are unique.
    for (i, a) in CATALOG.iter().enumerate() {
        for b in &CATALOG[i + 1..] {
            assert!(a.apid != b.apid && a.msg_id != b.msg_id && a.mavlink_name != b.mavlink_name);
        }
    }
}

#[test]
fn field_descriptors_locate_the_struct_fields() {
    let nav = NavSolution {
        time_us: 123_456_789,
        position_m: [1.0, -2.0, 3.5],
        velocity_mps: [0.1, 0.2, 0.3],
        attitude_q: [1.0, 0.0, 0.0, 0.0],
        rate_radps: [0.01, 0.02, 0.03],
        cov_diag: [1e-4; 12],
        time_since_fix_s: 0.2,
        mode: codes::Mode::Track.code(),
        quality: codes::Quality::Nominal.code(),
        fixes_used: 42,
    };
    let mut p = [0u8; 255];
    let n = nav.encode_payload(&mut p).unwrap();
    let f = NavSolution::FIELDS;
    let idx = |name: &str| f.iter().position(|x| x.name == name).unwrap();
    assert_eq!(
        read_element(f, &p[..n], idx("time_us"), 0),
        Some(Value::U(123_456_789))
    );
    assert_eq!(
        read_element(f, &p[..n], idx("position_m"), 2),
        Some(Value::F32(3.5))
    );
    assert_eq!(
        read_element(f, &p[..n], idx("cov_diag"), 11),
        Some(Value::F32(1e-4))
    );
    assert_eq!(
        read_element(f, &p[..n], idx("fixes_used"), 0),
        Some(Value::U(42))
    );
    let raw = RawMeasurements {
        x_raw: [-32768, -1, 0, 1, 32767],
        intensity_raw: [65535, 0, 1, 2, 3],
        ..Default::default()
    };
    let n = raw.encode_payload(&mut p).unwrap();
    let f = RawMeasurements::FIELDS;
    assert_eq!(read_element(f, &p[..n], 1, 0), Some(Value::I(-32768)));
    assert_eq!(read_element(f, &p[..n], 1, 4), Some(Value::I(32767)));
    assert_eq!(read_element(f, &p[..n], 3, 0), Some(Value::U(65535)));
}

#[test]
fn every_message_round_trips_in_both_framings() {
    let mut ccsds = CcsdsFramer::new();
    let mut mav = MavlinkFramer::default();
    for round in 0..3u16 {
        for m in common::samples(u64::from(round)) {
            let def = m.def();
            let p = common::frame(Framing::Ccsds, &mut ccsds, &mut mav, &m);
            assert_eq!(p.len(), TM_OVERHEAD + def.wire_len);
            let pkt = parse_tm(&p).unwrap();
            assert_eq!(common::key(&pkt.message), common::key(&m));
            assert_eq!(pkt.header.apid, def.apid);
            assert_eq!(pkt.header.seq_count, round, "per-APID counters");
            assert_eq!(pkt.time, Cuc::from_us(m.time_us() % 4_000_000_000_000_000));

            let f = common::frame(Framing::Mavlink, &mut ccsds, &mut mav, &m);
            let fr = parse_frame(&f).unwrap();
            assert_eq!(common::key(&fr.message), common::key(&m));
            assert!(fr.payload_len as usize <= def.wire_len);
        }
    }
    assert_eq!(ccsds.next_seq(0x101), Some(3));
}

#[test]
fn ccsds_sequence_counts_wrap_at_14_bits() {
    let mut ccsds = CcsdsFramer::new();
    let m: TmMessage = Event::default().into();
    let mut buf = [0u8; MAX_PACKET_LEN];
    for _ in 0..0x4000 {
        ccsds.frame_tm(&m, Cuc::default(), &mut buf).unwrap();
    }
    let n = ccsds.frame_tm(&m, Cuc::default(), &mut buf).unwrap();
    assert_eq!(parse_tm(&buf[..n]).unwrap().header.seq_count, 0);
    let mut small = [0u8; 10];
    assert_eq!(
        ccsds.frame_tm(&m, Cuc::default(), &mut small),
        Err(FrameError::BufferTooSmall {
            needed: TM_OVERHEAD + m.def().wire_len,
            available: 10
        })
    );
    assert_eq!(
        ccsds.next_seq(0x106),
        Some(1),
        "a failed frame does not consume a count"
    );
}

#[test]
fn mavlink_truncates_trailing_zeros_but_keeps_one_byte() {
    let mut mav = MavlinkFramer::new(7, 9);
    let mut buf = [0u8; MAX_PACKET_LEN];
    let n = mav
        .frame(&TmMessage::from(CommandAck::default()), &mut buf)
        .unwrap();
    assert_eq!(n, HEADER_LEN + 1 + 2);
    assert_eq!(buf[1], 1);
    let fr = parse_frame(&buf[..n]).unwrap();
    assert_eq!((fr.seq, fr.system_id, fr.component_id), (0, 7, 9));
    assert_eq!(fr.message, CommandAck::default().into());
    let dump = CalibrationDump {
        chunk_len: 3,
        data: {
            let mut d = [0u8; CAL_CHUNK_LEN];
            d[..3].copy_from_slice(&[1, 2, 3]);
            d
        },
        ..Default::default()
    };
    let n = mav.frame(&dump.into(), &mut buf).unwrap();
    // time, len, crc, index, count (20 bytes), chunk_len, 3 data bytes.
    assert_eq!(buf[1], 24);
    assert_eq!(parse_frame(&buf[..n]).unwrap().message, dump.into());
    assert_eq!(parse_frame(&buf[..n]).unwrap().seq, 1);
}

/// CRC-16/CCITT-FALSE bit by bit (poly 0x1021, init 0xFFFF, not reflected).
fn crc_ccitt_false(data: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in data {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// MAVLink's X.25 accumulate (reflected 0x1021 = 0x8408), as the MAVLink C library writes it.
fn x25(data: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in data {
        let mut tmp = b ^ (crc & 0xFF) as u8;
        tmp ^= tmp << 4;
        crc = (crc >> 8) ^ (u16::from(tmp) << 8) ^ (u16::from(tmp) << 3) ^ (u16::from(tmp) >> 4);
    }
    crc
}

fn golden_ack() -> CommandAck {
    CommandAck {
        time_us: 0x0102_0304_0506_0708,
        tc_seq: 0x0A0B,
        command: 6,
        status: 1,
        reason: NackReason::BadArgument.code(),
    }
}

const GOLDEN_ACK_PAYLOAD: [u8; 13] = [
    0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, // time_us u64 LE
    0x0B, 0x0A, // tc_seq u16 LE
    0x06, 0x01, 0x05, // command, status, reason
];

#[test]
fn golden_ccsds_command_ack() {
    let mut f = CcsdsFramer::new();
    let mut buf = [0u8; MAX_PACKET_LEN];
    let n = f
        .frame_tm(
            &golden_ack().into(),
            Cuc {
                coarse_s: 0x11223344,
                fine: 0x8000,
            },
            &mut buf,
        )
        .unwrap();
    let mut expected = vec![
        0x09, 0x07, // version 0, TM, secondary header, APID 0x107
        0xC0, 0x00, // unsegmented, sequence 0
        0x00, 0x14, // 6 + 13 + 2 = 21 bytes after the primary header, minus one
        0x11, 0x22, 0x33, 0x44, 0x80, 0x00, // CUC
    ];
    expected.extend_from_slice(&GOLDEN_ACK_PAYLOAD);
    let crc = crc_ccitt_false(&expected);
    expected.extend_from_slice(&crc.to_be_bytes());
    assert_eq!(&buf[..n], &expected[..]);
    assert_eq!(PrimaryHeader::parse(&buf).unwrap().apid, 0x107);
}

#[test]
fn golden_mavlink_command_ack() {
    let mut f = MavlinkFramer::new(1, 191);
    let mut buf = [0u8; MAX_PACKET_LEN];
    let n = f.frame(&golden_ack().into(), &mut buf).unwrap();
    let id = CommandAck::DEF.msg_id.to_le_bytes();
    let mut expected = vec![STX_V2, 13, 0, 0, 0, 1, 191, id[0], id[1], id[2]];
    expected.extend_from_slice(&GOLDEN_ACK_PAYLOAD);
    // CRC_EXTRA from the signature string written out by hand.
    let sig = b"RELNAV_COMMAND_ACK uint64_t time_us uint16_t tc_seq uint8_t command uint8_t status uint8_t reason ";
    let c = x25(sig);
    let extra = ((c & 0xFF) ^ (c >> 8)) as u8;
    assert_eq!(CommandAck::DEF.crc_extra, extra);
    let mut crc_input = expected[1..].to_vec();
    crc_input.push(extra);
    expected.extend_from_slice(&x25(&crc_input).to_le_bytes());
    assert_eq!(&buf[..n], &expected[..]);
    assert_eq!(id[2], 0, "ids fit 16 bits here, the third byte is zero");
}

#[test]
fn crc_extra_of_array_messages_matches_the_signature() {
    // NavSolution has arrays: the length byte follows the name.
    let mut sig = b"RELNAV_NAV_SOLUTION ".to_vec();
    for f in NavSolution::FIELDS {
        sig.extend_from_slice(f.ty.mavlink_name().as_bytes());
        sig.push(b' ');
        sig.extend_from_slice(f.name.as_bytes());
        sig.push(b' ');
        if f.is_array {
            sig.push(f.count as u8);
        }
    }
    let c = x25(&sig);
    assert_eq!(NavSolution::DEF.crc_extra, ((c & 0xFF) ^ (c >> 8)) as u8);
}

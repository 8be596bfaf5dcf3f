//! Helpers shared by the integration tests.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(
    clippy::cast_possible_truncation,
    clippy::indexing_slicing,
    clippy::unwrap_used
)]
#![allow(dead_code)]

use telemetry::{Framing, MessageDef, TmMessage, CATALOG, MAX_PACKET_LEN};

/// A message of `def` whose payload bytes are a deterministic function of `seed`
/// (every bit pattern is a valid payload: the layouts are fixed).
pub fn sample(def: &MessageDef, seed: u64) -> TmMessage {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut bytes = [0u8; 255];
    for b in bytes.iter_mut() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        *b = (s >> 24) as u8;
    }
    TmMessage::decode_payload(def.apid, &bytes[..def.wire_len]).unwrap()
}

/// One sample of every message.
pub fn samples(seed: u64) -> Vec<TmMessage> {
    CATALOG
        .iter()
        .map(|d| sample(d, seed + u64::from(d.apid)))
        .collect()
}

/// Frames `msg` in `framing`.
pub fn frame(
    framing: Framing,
    ccsds: &mut telemetry::CcsdsFramer,
    mav: &mut telemetry::MavlinkFramer,
    msg: &TmMessage,
) -> Vec<u8> {
    let mut buf = [0u8; MAX_PACKET_LEN];
    let n = match framing {
        Framing::Ccsds => ccsds
            .frame_tm(
                msg,
                telemetry::Cuc::from_us(msg.time_us() % 4_000_000_000_000_000),
                &mut buf,
            )
            .unwrap(),
        Framing::Mavlink => mav.frame(msg, &mut buf).unwrap(),
    };
    buf[..n].to_vec()
}

/// Every verified message in `stream`, in order, and the bad-CRC count.
pub fn recover(framing: Framing, stream: &[u8]) -> (Vec<TmMessage>, u32) {
    let mut out = Vec::new();
    let mut bad = 0;
    let mut i = 0;
    while i < stream.len() {
        let s = telemetry::scan(framing, &stream[i..], None, true);
        bad += s.bad_crc;
        let Some(len) = s.packet_len else { break };
        let p = &stream[i + s.skipped..i + s.skipped + len];
        out.push(match framing {
            Framing::Ccsds => telemetry::parse_tm(p).unwrap().message,
            Framing::Mavlink => telemetry::parse_frame(p).unwrap().message,
        });
        i += s.skipped + len;
    }
    (out, bad)
}

/// A message's identity for comparisons: APID and payload bytes (bitwise, so NaN payloads
/// compare equal to themselves).
pub fn key(m: &TmMessage) -> (u16, Vec<u8>) {
    let mut b = [0u8; 255];
    let n = m.encode_payload(&mut b).unwrap();
    (m.apid(), b[..n].to_vec())
}

/// Keys of a list of messages.
pub fn keys(ms: &[TmMessage]) -> Vec<(u16, Vec<u8>)> {
    ms.iter().map(key).collect()
}

//! Writes a deterministic CCSDS telemetry file with every catalog message (payload bytes from a
//! seeded xorshift, so every bit pattern, NaNs included, is exercised). Used by the ccsdspy
//! cross-check (`tests/python/run.sh`): `cargo run -p ground --example sample_telemetry -- OUT [ROUNDS]`.

use telemetry::{CcsdsFramer, Cuc, TmMessage, CATALOG, MAX_PACKET_LEN};

fn main() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let out = args.next().ok_or("usage: sample_telemetry OUT [ROUNDS]")?;
    let rounds: u32 = args
        .next()
        .map_or(Ok(20), |s| s.parse().map_err(|_| "bad ROUNDS"))?;
    let mut framer = CcsdsFramer::new();
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut bytes = Vec::new();
    let mut buf = [0u8; MAX_PACKET_LEN];
    for round in 0..rounds {
        for def in CATALOG {
            let mut payload = [0u8; 255];
            for b in payload.iter_mut() {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                *b = (s >> 32) as u8;
            }
            let m = TmMessage::decode_payload(def.apid, &payload[..def.wire_len])
                .map_err(|e| format!("{e:?}"))?;
            let t = Cuc::from_us(u64::from(round) * 200_000 + u64::from(def.apid));
            let n = framer
                .frame_tm(&m, t, &mut buf)
                .map_err(|e| format!("{e:?}"))?;
            bytes.extend_from_slice(&buf[..n]);
        }
    }
    std::fs::write(&out, bytes).map_err(|e| format!("{out}: {e}"))
}

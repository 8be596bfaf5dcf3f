//! Telemetry invariants shared by the targets: a packet the flight side framed or the
//! scanner accepted parses, every numeric field is finite, and re-encoding gives the same
//! bytes (CCSDS: header, time code, payload and CRC; MAVLink: the frame with its sequence
//! byte, when it was sent with canonical zero truncation).

use telemetry::ccsds::{Cuc, PrimaryHeader, CRC16, PRIMARY_HEADER_LEN, TM_SECONDARY_HEADER_LEN};
use telemetry::mavlink::{frame_checksum, MavlinkFramer};
use telemetry::wire::read_element;
use telemetry::{parse_frame, parse_tm, Framing, TmMessage, MAX_PACKET_LEN};

/// Panics (a fuzz finding) if a field of `m` is NaN or infinite; `what` names the source.
pub fn assert_finite(m: &TmMessage, what: &str) {
    let def = m.def();
    let mut payload = [0u8; MAX_PACKET_LEN];
    let n = m
        .encode_payload(&mut payload)
        .unwrap_or_else(|e| panic!("{what}: {} does not encode: {e:?}", def.name));
    for (i, f) in def.fields.iter().enumerate() {
        for e in 0..f.count {
            let v = read_element(def.fields, &payload[..n], i, e)
                .unwrap_or_else(|| panic!("{what}: {}.{} out of the payload", def.name, f.name));
            assert!(
                v.as_f64().is_finite(),
                "{what}: {}.{}[{e}] = {v}",
                def.name,
                f.name
            );
        }
    }
}

/// Checks one TM packet byte for byte and returns its message.
pub fn check_ccsds(p: &[u8]) -> TmMessage {
    let pkt = parse_tm(p).unwrap_or_else(|e| panic!("TM packet refused: {e:?}"));
    let h = PrimaryHeader::parse(p).expect("parsed above");
    assert_eq!(h.to_bytes(), p[..PRIMARY_HEADER_LEN], "primary header");
    let cuc_at = PRIMARY_HEADER_LEN..PRIMARY_HEADER_LEN + TM_SECONDARY_HEADER_LEN;
    assert_eq!(pkt.time.to_bytes()[..], p[cuc_at.clone()], "time code");
    let mut cuc = [0u8; 6];
    cuc.copy_from_slice(&p[cuc_at.clone()]);
    assert_eq!(Cuc::from_bytes(cuc), pkt.time);
    let mut buf = [0u8; MAX_PACKET_LEN];
    let n = pkt.message.encode_payload(&mut buf).expect("re-encodes");
    assert_eq!(&buf[..n], &p[cuc_at.end..p.len() - 2], "payload");
    let crc = CRC16.checksum(&p[..p.len() - 2]).to_be_bytes();
    assert_eq!(crc, p[p.len() - 2..], "CRC");
    pkt.message
}

/// Checks one MAVLink frame and returns its message.
pub fn check_mavlink(p: &[u8]) -> TmMessage {
    let f = parse_frame(p).unwrap_or_else(|e| panic!("MAVLink frame refused: {e:?}"));
    let mut framer = MavlinkFramer::new(f.system_id, f.component_id);
    let mut buf = [0u8; MAX_PACKET_LEN];
    let n = framer.frame(&f.message, &mut buf).expect("re-frames");
    // The framer numbers from 0: put the frame's sequence byte back and re-seal.
    buf[4] = f.seq;
    let crc = frame_checksum(&buf[1..n - 2], f.message.def().crc_extra);
    buf[n - 2..n].copy_from_slice(&crc.to_le_bytes());
    let canonical = p.len() == n;
    if canonical {
        assert_eq!(&buf[..n], p, "MAVLink re-encode");
    } else {
        // Sent with trailing zeros left in (valid, not what the flight framer writes).
        assert!(p.len() > n, "re-encode longer than the frame");
    }
    f.message
}

/// Checks a packet of either framing.
pub fn check(framing: Framing, p: &[u8]) -> TmMessage {
    match framing {
        Framing::Ccsds => check_ccsds(p),
        Framing::Mavlink => check_mavlink(p),
    }
}

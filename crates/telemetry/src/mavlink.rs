//! MAVLink v2 frames for bench serial links.
//!
//! | bytes | field |
//! | --- | --- |
//! | 0 | magic 0xFD |
//! | 1 | payload length (after truncation) |
//! | 2 | incompat flags (0: this link never signs) |
//! | 3 | compat flags (0) |
//! | 4 | sequence (one counter per sending component, wraps at 256) |
//! | 5 | system id |
//! | 6 | component id |
//! | 7-9 | message id, 24-bit little-endian |
//! | 10.. | payload: the catalog layout with trailing zero bytes removed (at least one kept) |
//! | last 2 | CRC-16/MCRF4XX over bytes 1.. of header and payload, then the CRC_EXTRA byte; little-endian |

use crate::catalog::{def_by_msg_id, MessageDef, TmMessage, MAX_PAYLOAD_LEN};
use crate::ccsds::{FrameError, PacketError};

/// Start-of-frame marker of MAVLink v2.
pub const STX_V2: u8 = 0xFD;
/// Header length including the magic byte.
pub const HEADER_LEN: usize = 10;
/// Checksum length.
pub const CHECKSUM_LEN: usize = 2;
/// Longest frame this crate sends (no signature).
pub const MAX_FRAME_LEN: usize = HEADER_LEN + MAX_PAYLOAD_LEN + CHECKSUM_LEN;
/// Default system id of the chaser.
pub const DEFAULT_SYSTEM_ID: u8 = 1;
/// Default component id (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const DEFAULT_COMPONENT_ID: u8 = 191;

/// MAVLink's checksum: CRC-16/MCRF4XX (X.25 polynomial, init 0xFFFF, reflected, no xorout).
pub static CRC_MCRF4XX: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_MCRF4XX);

/// The checksum of a frame from its bytes after the magic up to the end of the payload.
pub fn frame_checksum(header_and_payload: &[u8], crc_extra: u8) -> u16 {
    let mut d = CRC_MCRF4XX.digest();
    d.update(header_and_payload);
    d.update(&[crc_extra]);
    d.finalize()
}

/// Frames telemetry as MAVLink v2 messages.
#[derive(Clone, Debug)]
pub struct MavlinkFramer {
    seq: u8,
    /// System id written in every frame.
    pub system_id: u8,
    /// Component id written in every frame.
    pub component_id: u8,
}

impl Default for MavlinkFramer {
    fn default() -> Self {
        Self::new(DEFAULT_SYSTEM_ID, DEFAULT_COMPONENT_ID)
    }
}

impl MavlinkFramer {
    /// A framer with sequence 0.
    pub const fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            seq: 0,
            system_id,
            component_id,
        }
    }

    /// Writes `msg` as one frame into `buf`, returning its length. The sequence advances
    /// only when the frame was written.
    pub fn frame(&mut self, msg: &TmMessage, buf: &mut [u8]) -> Result<usize, FrameError> {
        let def = msg.def();
        let full = HEADER_LEN + def.wire_len + CHECKSUM_LEN;
        let too_small = FrameError::BufferTooSmall {
            needed: full,
            available: buf.len(),
        };
        let out = buf.get_mut(..full).ok_or(too_small)?;
        let (header, rest) = out.split_first_chunk_mut::<HEADER_LEN>().ok_or(too_small)?;
        let (payload, rest) = rest.split_at_mut_checked(def.wire_len).ok_or(too_small)?;
        msg.encode_payload(payload)?;
        // MAVLink v2 truncates trailing zeros but always sends at least one byte.
        let plen = payload.iter().rposition(|&b| b != 0).map_or(1, |i| i + 1);
        let plen_byte = u8::try_from(plen).map_err(|_| FrameError::TooLong {
            len: plen,
            max: usize::from(u8::MAX),
        })?;
        let [id0, id1, id2, _] = def.msg_id.to_le_bytes();
        *header = [
            STX_V2,
            plen_byte,
            0,
            0,
            self.seq,
            self.system_id,
            self.component_id,
            id0,
            id1,
            id2,
        ];
        // The checksum covers the header after the magic byte and the sent payload; it
        // goes right after the sent payload, over the truncated zeros.
        let [_, header_after_magic @ ..] = &*header;
        let (sent, zeros) = payload.split_at_mut_checked(plen).ok_or(too_small)?;
        let mut d = CRC_MCRF4XX.digest();
        d.update(header_after_magic);
        d.update(sent);
        d.update(&[def.crc_extra]);
        let crc = d.finalize().to_le_bytes();
        for (dst, src) in zeros.iter_mut().chain(rest.iter_mut()).zip(crc) {
            *dst = src;
        }
        self.seq = self.seq.wrapping_add(1);
        Ok(HEADER_LEN + plen + CHECKSUM_LEN)
    }
}

/// A decoded MAVLink frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MavFrame {
    /// Sequence byte.
    pub seq: u8,
    /// System id.
    pub system_id: u8,
    /// Component id.
    pub component_id: u8,
    /// Payload length on the wire (after truncation).
    pub payload_len: u8,
    /// The message.
    pub message: TmMessage,
}

/// The catalog entry and total length of the frame at the start of `bytes`, from its header
/// alone; `Err(TooShort)` when fewer than ten bytes are there.
pub fn frame_layout(bytes: &[u8]) -> Result<(&'static MessageDef, usize), PacketError> {
    let &[magic, plen, incompat, _, _, _, _, id0, id1, id2] = bytes
        .first_chunk::<HEADER_LEN>()
        .ok_or(PacketError::TooShort {
            needed: HEADER_LEN,
            available: bytes.len(),
        })?;
    if magic != STX_V2 {
        return Err(PacketError::BadHeader {
            field: "magic",
            found: magic.into(),
            expected: STX_V2.into(),
        });
    }
    if incompat != 0 {
        return Err(PacketError::BadHeader {
            field: "incompat flags",
            found: incompat.into(),
            expected: 0,
        });
    }
    let id = u32::from_le_bytes([id0, id1, id2, 0]);
    let def = def_by_msg_id(id).ok_or(PacketError::UnknownMessage {
        kind: "MAVLink id",
        id,
    })?;
    let plen = usize::from(plen);
    if plen == 0 || plen > def.wire_len {
        return Err(PacketError::BadLength {
            expected: def.wire_len,
            found: plen,
        });
    }
    Ok((def, HEADER_LEN + plen + CHECKSUM_LEN))
}

/// Checks the checksum at the end of the whole frame `frame` of message `def`.
pub(crate) fn check_checksum(frame: &[u8], def: &MessageDef) -> Result<(), PacketError> {
    let too_short = PacketError::TooShort {
        needed: HEADER_LEN + CHECKSUM_LEN,
        available: frame.len(),
    };
    let (signed, crc) = frame.split_last_chunk::<CHECKSUM_LEN>().ok_or(too_short)?;
    let (_, after_magic) = signed.split_first().ok_or(too_short)?;
    let found = u16::from_le_bytes(*crc);
    let computed = frame_checksum(after_magic, def.crc_extra);
    if found == computed {
        Ok(())
    } else {
        Err(PacketError::BadCrc { found, computed })
    }
}

/// Checks and decodes one whole frame (exactly the frame's bytes).
pub fn parse_frame(frame: &[u8]) -> Result<MavFrame, PacketError> {
    let (def, len) = frame_layout(frame)?;
    if frame.len() != len {
        return Err(if frame.len() < len {
            PacketError::TooShort {
                needed: len,
                available: frame.len(),
            }
        } else {
            PacketError::BadLength {
                expected: len,
                found: frame.len(),
            }
        });
    }
    check_checksum(frame, def)?;
    let too_short = PacketError::TooShort {
        needed: len,
        available: frame.len(),
    };
    let (&[_, plen, _, _, seq, system_id, component_id, ..], rest) =
        frame.split_first_chunk::<HEADER_LEN>().ok_or(too_short)?;
    // Restore the truncated zeros before decoding the fixed layout.
    let mut payload = [0u8; MAX_PAYLOAD_LEN];
    let sent = rest.get(..usize::from(plen)).ok_or(too_short)?;
    for (dst, src) in payload.iter_mut().zip(sent) {
        *dst = *src;
    }
    let layout = payload.get(..def.wire_len).ok_or(too_short)?;
    let message = TmMessage::decode_payload(def.apid, layout).map_err(PacketError::Payload)?;
    Ok(MavFrame {
        seq,
        system_id,
        component_id,
        payload_len: plen,
        message,
    })
}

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
        let out = buf.get_mut(..full).ok_or(FrameError::BufferTooSmall)?;
        msg.encode_payload(&mut out[HEADER_LEN..HEADER_LEN + def.wire_len])?;
        let payload = &out[HEADER_LEN..HEADER_LEN + def.wire_len];
        // MAVLink v2 truncates trailing zeros but always sends at least one byte.
        let plen = payload.iter().rposition(|&b| b != 0).map_or(1, |i| i + 1);
        let id = def.msg_id.to_le_bytes();
        out[..HEADER_LEN].copy_from_slice(&[
            STX_V2,
            plen as u8,
            0,
            0,
            self.seq,
            self.system_id,
            self.component_id,
            id[0],
            id[1],
            id[2],
        ]);
        let end = HEADER_LEN + plen;
        let crc = frame_checksum(&out[1..end], def.crc_extra);
        out[end..end + CHECKSUM_LEN].copy_from_slice(&crc.to_le_bytes());
        self.seq = self.seq.wrapping_add(1);
        Ok(end + CHECKSUM_LEN)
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
    let h = bytes.get(..HEADER_LEN).ok_or(PacketError::TooShort)?;
    if h[0] != STX_V2 || h[2] != 0 {
        return Err(PacketError::BadHeader);
    }
    let def = def_by_msg_id(u32::from_le_bytes([h[7], h[8], h[9], 0]))
        .ok_or(PacketError::UnknownMessage)?;
    let plen = h[1] as usize;
    if plen == 0 || plen > def.wire_len {
        return Err(PacketError::BadLength);
    }
    Ok((def, HEADER_LEN + plen + CHECKSUM_LEN))
}

/// Checks and decodes one whole frame (exactly the frame's bytes).
pub fn parse_frame(frame: &[u8]) -> Result<MavFrame, PacketError> {
    let (def, len) = frame_layout(frame)?;
    if frame.len() != len {
        return Err(if frame.len() < len {
            PacketError::TooShort
        } else {
            PacketError::BadLength
        });
    }
    let end = len - CHECKSUM_LEN;
    let crc = frame_checksum(&frame[1..end], def.crc_extra);
    if crc.to_le_bytes() != frame[end..] {
        return Err(PacketError::BadCrc);
    }
    // Restore the truncated zeros before decoding the fixed layout.
    let mut payload = [0u8; MAX_PAYLOAD_LEN];
    let plen = end - HEADER_LEN;
    payload[..plen].copy_from_slice(&frame[HEADER_LEN..end]);
    let message = TmMessage::decode_payload(def.apid, &payload[..def.wire_len])
        .map_err(|_| PacketError::BadLength)?;
    Ok(MavFrame {
        seq: frame[4],
        system_id: frame[5],
        component_id: frame[6],
        payload_len: plen as u8,
        message,
    })
}

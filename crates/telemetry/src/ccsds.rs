//! CCSDS Space Packets (CCSDS 133.0-B-2) for telemetry, with a CUC time secondary header
//! and the ECSS packet error control field.
//!
//! TM packet layout (all header fields big-endian, payload little-endian postcard):
//!
//! | bytes | field |
//! | --- | --- |
//! | 0-1 | version (3 bits, 0), type (1 bit, 0 = TM), secondary header flag (1), APID (11) |
//! | 2-3 | sequence flags (2 bits, `11` unsegmented), sequence count (14 bits, per APID) |
//! | 4-5 | packet data length = bytes after the primary header - 1 |
//! | 6-9 | CUC coarse time, seconds (u32) |
//! | 10-11 | CUC fine time, 1/65536 s (u16), as cFS does |
//! | 12.. | payload (the message's fixed layout) |
//! | last 2 | CRC-16/CCITT-FALSE (`CRC_16_IBM_3740`) over every preceding byte |
//!
//! The 6-byte header is written here rather than with the `spacepackets` crate: it is a few
//! shifts, while that crate brings nine mandatory dependencies (four of them proc macros) and
//! a CUC type with a P-field that cFS-style 4+2 time codes do not carry.

use crate::catalog::{
    catalog_index_of_apid, def_by_apid, PayloadError, TmMessage, CATALOG, MAX_PAYLOAD_LEN,
};

/// Primary header length.
pub const PRIMARY_HEADER_LEN: usize = 6;
/// TM secondary header (CUC 4 + 2) length.
pub const TM_SECONDARY_HEADER_LEN: usize = 6;
/// Packet error control length.
pub const CRC_LEN: usize = 2;
/// Bytes a TM packet adds around its payload.
pub const TM_OVERHEAD: usize = PRIMARY_HEADER_LEN + TM_SECONDARY_HEADER_LEN + CRC_LEN;
/// Longest TM packet of the catalog.
pub const MAX_TM_PACKET_LEN: usize = TM_OVERHEAD + MAX_PAYLOAD_LEN;
/// Largest 14-bit sequence count.
pub const SEQ_COUNT_MASK: u16 = 0x3FFF;
/// Sequence flags of an unsegmented packet.
pub const SEQ_FLAGS_UNSEGMENTED: u8 = 0b11;

/// The packet error control CRC: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF).
///
/// Slice-by-16 tables (8 KiB of read-only data): every packet is checked once by the
/// framer and twice on the ground (stream scan, then parse), and the byte-at-a-time table
/// made the CRC 4 % of a case-study SIL run. A `static`, not a `const`: a `const` would be
/// materialised, tables and all, at every use.
pub static CRC16: crc::Crc<u16, crc::Table<16>> =
    crc::Crc::<u16, crc::Table<16>>::new(&crc::CRC_16_IBM_3740);

/// Telemetry or telecommand.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PacketType {
    /// Telemetry (type bit 0).
    Tm,
    /// Telecommand (type bit 1).
    Tc,
}

/// The 6-byte primary header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PrimaryHeader {
    /// Packet version number (always 0 for CCSDS 133.0-B-2).
    pub version: u8,
    /// TM or TC.
    pub packet_type: PacketType,
    /// Secondary header present.
    pub secondary_header: bool,
    /// Application process id (11 bits).
    pub apid: u16,
    /// Sequence flags (2 bits).
    pub seq_flags: u8,
    /// Sequence count (14 bits).
    pub seq_count: u16,
    /// Packet data length field: data bytes after the primary header minus one.
    pub data_len: u16,
}

impl PrimaryHeader {
    /// Writes the header big-endian.
    pub fn to_bytes(&self) -> [u8; PRIMARY_HEADER_LEN] {
        let t = match self.packet_type {
            PacketType::Tm => 0u16,
            PacketType::Tc => 1,
        };
        let w0 = (u16::from(self.version & 0x7) << 13)
            | (t << 12)
            | (u16::from(self.secondary_header) << 11)
            | (self.apid & 0x7FF);
        let w1 = (u16::from(self.seq_flags & 0x3) << 14) | (self.seq_count & SEQ_COUNT_MASK);
        let [a, b] = w0.to_be_bytes();
        let [c, d] = w1.to_be_bytes();
        let [e, f] = self.data_len.to_be_bytes();
        [a, b, c, d, e, f]
    }

    /// Reads a header from the first six bytes, if there are six.
    pub fn parse(bytes: &[u8]) -> Option<Self> {
        let h = bytes.get(..PRIMARY_HEADER_LEN)?;
        let w0 = u16::from_be_bytes([h[0], h[1]]);
        let w1 = u16::from_be_bytes([h[2], h[3]]);
        Some(Self {
            version: (w0 >> 13) as u8,
            packet_type: if w0 & 0x1000 != 0 {
                PacketType::Tc
            } else {
                PacketType::Tm
            },
            secondary_header: w0 & 0x0800 != 0,
            apid: w0 & 0x7FF,
            seq_flags: (w1 >> 14) as u8,
            seq_count: w1 & SEQ_COUNT_MASK,
            data_len: u16::from_be_bytes([h[4], h[5]]),
        })
    }

    /// Total packet length the header announces.
    pub fn packet_len(&self) -> usize {
        PRIMARY_HEADER_LEN + self.data_len as usize + 1
    }
}

/// CCSDS Unsegmented time Code, 4 bytes of seconds and 2 of binary fraction (cFS layout,
/// no P-field; the epoch is the app clock's zero).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Cuc {
    /// Whole seconds.
    pub coarse_s: u32,
    /// Fraction of a second in units of 2^-16 s.
    pub fine: u16,
}

impl Cuc {
    /// From microseconds on the app clock (seconds wrap at 2^32, about 136 years).
    pub fn from_us(us: u64) -> Self {
        let sub_us = us % 1_000_000;
        Self {
            coarse_s: (us / 1_000_000) as u32,
            // Truncating: the fine count never rounds up into the next second.
            fine: ((sub_us << 16) / 1_000_000) as u16,
        }
    }

    /// Back to microseconds (to within one fine tick, 15.3 us).
    pub fn to_us(self) -> u64 {
        u64::from(self.coarse_s) * 1_000_000 + ((u64::from(self.fine) * 1_000_000) >> 16)
    }

    /// Seconds as a float.
    pub fn seconds(self) -> f64 {
        f64::from(self.coarse_s) + f64::from(self.fine) / 65536.0
    }

    /// Big-endian bytes.
    pub fn to_bytes(self) -> [u8; 6] {
        let [a, b, c, d] = self.coarse_s.to_be_bytes();
        let [e, f] = self.fine.to_be_bytes();
        [a, b, c, d, e, f]
    }

    /// From six big-endian bytes.
    pub fn from_bytes(b: [u8; 6]) -> Self {
        Self {
            coarse_s: u32::from_be_bytes([b[0], b[1], b[2], b[3]]),
            fine: u16::from_be_bytes([b[4], b[5]]),
        }
    }
}

/// Errors building a packet or frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// The output buffer cannot hold the packet.
    BufferTooSmall,
    /// The payload could not be encoded.
    Payload(PayloadError),
}

impl From<PayloadError> for FrameError {
    fn from(e: PayloadError) -> Self {
        match e {
            PayloadError::BufferTooSmall => FrameError::BufferTooSmall,
            other => FrameError::Payload(other),
        }
    }
}

/// Why a received packet was not accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PacketError {
    /// Fewer bytes than the header announces or than any packet needs.
    TooShort,
    /// Version, type, flags or MAVLink incompat flags are not what this link sends.
    BadHeader,
    /// The APID / message id is not in the catalog.
    UnknownMessage,
    /// The length does not match the message's fixed length.
    BadLength,
    /// The CRC does not match.
    BadCrc,
}

/// Writes the CRC of `buf[..len - 2]` into the last two bytes of `buf[..len]`.
pub(crate) fn seal(buf: &mut [u8], len: usize) {
    let crc = CRC16.checksum(&buf[..len - CRC_LEN]);
    buf[len - CRC_LEN..len].copy_from_slice(&crc.to_be_bytes());
}

/// Whether the last two bytes of `packet` are the CRC of the rest.
pub fn crc_ok(packet: &[u8]) -> bool {
    match packet.len().checked_sub(CRC_LEN) {
        Some(n) => CRC16.checksum(&packet[..n]).to_be_bytes() == packet[n..],
        None => false,
    }
}

/// Frames telemetry as Space Packets, keeping a 14-bit sequence count per APID.
#[derive(Clone, Debug, Default)]
pub struct CcsdsFramer {
    seq: [u16; CATALOG.len()],
}

impl CcsdsFramer {
    /// All counters at zero.
    pub const fn new() -> Self {
        Self {
            seq: [0; CATALOG.len()],
        }
    }

    /// The sequence count the next packet of `apid` will carry.
    pub fn next_seq(&self, apid: u16) -> Option<u16> {
        catalog_index_of_apid(apid).map(|i| self.seq[i])
    }

    /// Writes `msg` as one TM packet stamped `time` into `buf`, returning its length.
    /// The APID's counter advances only when the packet was written.
    pub fn frame_tm(
        &mut self,
        msg: &TmMessage,
        time: Cuc,
        buf: &mut [u8],
    ) -> Result<usize, FrameError> {
        let def = msg.def();
        let len = TM_OVERHEAD + def.wire_len;
        let out = buf.get_mut(..len).ok_or(FrameError::BufferTooSmall)?;
        let idx = catalog_index_of_apid(def.apid)
            .ok_or(FrameError::Payload(PayloadError::UnknownMessage))?;
        let header = PrimaryHeader {
            version: 0,
            packet_type: PacketType::Tm,
            secondary_header: true,
            apid: def.apid,
            seq_flags: SEQ_FLAGS_UNSEGMENTED,
            seq_count: self.seq[idx],
            data_len: (len - PRIMARY_HEADER_LEN - 1) as u16,
        };
        out[..PRIMARY_HEADER_LEN].copy_from_slice(&header.to_bytes());
        out[PRIMARY_HEADER_LEN..PRIMARY_HEADER_LEN + 6].copy_from_slice(&time.to_bytes());
        let start = PRIMARY_HEADER_LEN + TM_SECONDARY_HEADER_LEN;
        msg.encode_payload(&mut out[start..len - CRC_LEN])?;
        seal(out, len);
        self.seq[idx] = (self.seq[idx] + 1) & SEQ_COUNT_MASK;
        Ok(len)
    }
}

/// A decoded TM packet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TmPacket {
    /// Its primary header.
    pub header: PrimaryHeader,
    /// Its time stamp.
    pub time: Cuc,
    /// Its message.
    pub message: TmMessage,
}

/// Checks and decodes one whole TM packet (exactly the packet's bytes).
pub fn parse_tm(packet: &[u8]) -> Result<TmPacket, PacketError> {
    let header = PrimaryHeader::parse(packet).ok_or(PacketError::TooShort)?;
    if header.version != 0
        || header.packet_type != PacketType::Tm
        || !header.secondary_header
        || header.seq_flags != SEQ_FLAGS_UNSEGMENTED
    {
        return Err(PacketError::BadHeader);
    }
    let def = def_by_apid(header.apid).ok_or(PacketError::UnknownMessage)?;
    let len = TM_OVERHEAD + def.wire_len;
    if header.packet_len() != len || packet.len() != len {
        return Err(if packet.len() < header.packet_len() {
            PacketError::TooShort
        } else {
            PacketError::BadLength
        });
    }
    if !crc_ok(packet) {
        return Err(PacketError::BadCrc);
    }
    let mut t = [0u8; 6];
    t.copy_from_slice(&packet[PRIMARY_HEADER_LEN..PRIMARY_HEADER_LEN + 6]);
    let start = PRIMARY_HEADER_LEN + TM_SECONDARY_HEADER_LEN;
    let message = TmMessage::decode_payload(header.apid, &packet[start..len - CRC_LEN])
        .map_err(|_| PacketError::BadLength)?;
    Ok(TmPacket {
        header,
        time: Cuc::from_bytes(t),
        message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_round_trips_and_has_the_standard_bit_positions() {
        let h = PrimaryHeader {
            version: 0,
            packet_type: PacketType::Tc,
            secondary_header: true,
            apid: 0x123,
            seq_flags: 3,
            seq_count: 0x2ABC,
            data_len: 0x0102,
        };
        let b = h.to_bytes();
        // 000 1 1 001 0010 0011 | 11 10 1010 1011 1100 | length
        assert_eq!(b, [0x19, 0x23, 0xEA, 0xBC, 0x01, 0x02]);
        assert_eq!(PrimaryHeader::parse(&b), Some(h));
        assert_eq!(h.packet_len(), 6 + 0x0102 + 1);
        assert_eq!(PrimaryHeader::parse(&b[..5]), None);
    }

    #[test]
    fn crc_is_ccitt_false() {
        // The standard check value of CRC-16/CCITT-FALSE over "123456789".
        assert_eq!(CRC16.checksum(b"123456789"), 0x29B1);
    }

    #[test]
    fn cuc_round_trips_within_one_fine_tick() {
        for us in [
            0u64,
            1,
            15,
            999_999,
            1_000_000,
            123_456_789,
            4_000_000_000_123_456,
        ] {
            let c = Cuc::from_us(us);
            let back = c.to_us();
            assert!(back <= us && us - back < 16, "{us} {back}");
            assert_eq!(Cuc::from_bytes(c.to_bytes()), c);
        }
        assert_eq!(
            Cuc::from_us(1_500_000),
            Cuc {
                coarse_s: 1,
                fine: 0x8000
            }
        );
    }
}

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
/// On a host, slice-by-16 tables (8 KiB of read-only data): every packet is checked once by
/// the framer and twice on the ground (stream scan, then parse), and the byte-at-a-time table
/// made the CRC 4 % of a case-study SIL run. On a bare-metal target the byte-at-a-time table
/// (512 B): there a packet is framed once, and the 7.7 KB are flash the image's 256 KiB
/// budget needs (docs/performance.md "Stack and flash"). Same CRC either way (tests below).
/// A `static`, not a `const`: a `const` would be materialised, tables and all, at every use.
pub static CRC16: crc::Crc<u16, CrcTable> = crc::Crc::<u16, CrcTable>::new(&crc::CRC_16_IBM_3740);

/// The CRC's table layout: slice-by-16 on a host, one table on a bare-metal target.
#[cfg(not(target_os = "none"))]
pub type CrcTable = crc::Table<16>;
/// The CRC's table layout: slice-by-16 on a host, one table on a bare-metal target.
#[cfg(target_os = "none")]
pub type CrcTable = crc::Table<1>;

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
        let &[a, b, c, d, e, f] = bytes.first_chunk::<PRIMARY_HEADER_LEN>()?;
        let w0 = u16::from_be_bytes([a, b]);
        let w1 = u16::from_be_bytes([c, d]);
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
            data_len: u16::from_be_bytes([e, f]),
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
        // The low 32 bits of the seconds: the documented wrap at 2^32 s.
        let [.., s3, s2, s1, s0] = (us / 1_000_000).to_be_bytes();
        // Below 2^16 because sub_us < 10^6; truncating division: the fine count never
        // rounds up into the next second.
        let [.., f1, f0] = ((sub_us << 16) / 1_000_000).to_be_bytes();
        Self {
            coarse_s: u32::from_be_bytes([s3, s2, s1, s0]),
            fine: u16::from_be_bytes([f1, f0]),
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The output buffer cannot hold the packet.
    #[error("a {available}-byte buffer cannot hold the {needed}-byte packet")]
    BufferTooSmall {
        /// Bytes the packet needs.
        needed: usize,
        /// Bytes in the buffer.
        available: usize,
    },
    /// The payload could not be encoded.
    #[error("payload not encoded: {0}")]
    Payload(#[source] PayloadError),
    /// The packet is longer than its length field can announce.
    #[error("a {len}-byte packet is longer than the {max} bytes its length field can announce")]
    TooLong {
        /// The packet's (or payload's) length, bytes.
        len: usize,
        /// The most the length field can announce, bytes.
        max: usize,
    },
    /// The message code or APID is not in the catalog.
    #[error("no catalog message or command has code {code}")]
    UnknownMessage {
        /// The APID or command code.
        code: u16,
    },
}

impl From<PayloadError> for FrameError {
    fn from(e: PayloadError) -> Self {
        match e {
            PayloadError::BufferTooSmall { needed, available } => {
                FrameError::BufferTooSmall { needed, available }
            }
            other => FrameError::Payload(other),
        }
    }
}

/// Why a received packet was not accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// Fewer bytes than the header announces or than any packet needs.
    #[error("{available} bytes where the packet needs {needed}")]
    TooShort {
        /// Bytes needed (the header's, or the whole packet's once the header is read).
        needed: usize,
        /// Bytes there are.
        available: usize,
    },
    /// Version, type, flags or MAVLink incompat flags are not what this link sends.
    #[error("header {field} is {found:#x}, this link sends {expected:#x}")]
    BadHeader {
        /// The header field.
        field: &'static str,
        /// Its value.
        found: u16,
        /// The value this link sends.
        expected: u16,
    },
    /// The APID / message id is not in the catalog.
    #[error("no catalog message has {kind} {id}")]
    UnknownMessage {
        /// "APID" or "MAVLink id".
        kind: &'static str,
        /// The id.
        id: u32,
    },
    /// The length does not match the message's fixed length.
    #[error("length {found} bytes where the message's fixed layout gives {expected}")]
    BadLength {
        /// The length the message's fixed layout gives (its largest, for MAVLink).
        expected: usize,
        /// The length announced or received.
        found: usize,
    },
    /// The CRC does not match.
    #[error("CRC in the packet {found:#06x}, bytes give {computed:#06x}")]
    BadCrc {
        /// The CRC the packet carries.
        found: u16,
        /// The CRC of its bytes.
        computed: u16,
    },
    /// CRC and length are right but the payload is not a value of the message's layout.
    #[error("payload does not decode: {0}")]
    Payload(#[source] PayloadError),
}

/// Writes the CRC of `buf[..len - 2]` into the last two bytes of `buf[..len]` (nothing if
/// `buf` is shorter than `len` or `len` than the CRC).
pub(crate) fn seal(buf: &mut [u8], len: usize) {
    let packet = buf.get_mut(..len).unwrap_or_default();
    if let Some((body, crc)) = packet.split_last_chunk_mut::<CRC_LEN>() {
        *crc = CRC16.checksum(body).to_be_bytes();
    }
}

/// Checks the last two bytes of `packet` against the CRC of the rest.
pub fn check_crc(packet: &[u8]) -> Result<(), PacketError> {
    let (body, crc) = packet
        .split_last_chunk::<CRC_LEN>()
        .ok_or(PacketError::TooShort {
            needed: CRC_LEN,
            available: packet.len(),
        })?;
    let found = u16::from_be_bytes(*crc);
    let computed = CRC16.checksum(body);
    if found == computed {
        Ok(())
    } else {
        Err(PacketError::BadCrc { found, computed })
    }
}

/// Whether the last two bytes of `packet` are the CRC of the rest.
pub fn crc_ok(packet: &[u8]) -> bool {
    check_crc(packet).is_ok()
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
        catalog_index_of_apid(apid).and_then(|i| self.seq.get(i).copied())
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
        let too_small = FrameError::BufferTooSmall {
            needed: len,
            available: buf.len(),
        };
        let out = buf.get_mut(..len).ok_or(too_small)?;
        let unknown = FrameError::UnknownMessage { code: def.apid };
        let seq = catalog_index_of_apid(def.apid)
            .and_then(|idx| self.seq.get_mut(idx))
            .ok_or(unknown)?;
        let header = PrimaryHeader {
            version: 0,
            packet_type: PacketType::Tm,
            secondary_header: true,
            apid: def.apid,
            seq_flags: SEQ_FLAGS_UNSEGMENTED,
            seq_count: *seq,
            data_len: data_len_field(len)?,
        };
        let payload =
            write_headers(out, &header, time.to_bytes(), def.wire_len).ok_or(too_small)?;
        msg.encode_payload(payload)?;
        seal(out, len);
        *seq = (*seq + 1) & SEQ_COUNT_MASK;
        Ok(len)
    }
}

/// Writes the primary header and an `N`-byte secondary header at the front of `packet`,
/// returning the `data_len` bytes after them for the payload (`None` if `packet` is shorter).
pub(crate) fn write_headers<'a, const N: usize>(
    packet: &'a mut [u8],
    header: &PrimaryHeader,
    secondary: [u8; N],
    data_len: usize,
) -> Option<&'a mut [u8]> {
    let (head, rest) = packet.split_first_chunk_mut::<PRIMARY_HEADER_LEN>()?;
    let (second, rest) = rest.split_first_chunk_mut::<N>()?;
    let data = rest.get_mut(..data_len)?;
    *head = header.to_bytes();
    *second = secondary;
    Some(data)
}

/// The packet data length field for a packet of `len` bytes (bytes after the primary
/// header, minus one). Every catalog packet fits its 16 bits; a longer one is refused.
pub(crate) fn data_len_field(len: usize) -> Result<u16, FrameError> {
    let data_len = len.saturating_sub(PRIMARY_HEADER_LEN + 1);
    u16::try_from(data_len).map_err(|_| FrameError::TooLong {
        len,
        max: PRIMARY_HEADER_LEN + 1 + usize::from(u16::MAX),
    })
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
    let available = packet.len();
    let header = PrimaryHeader::parse(packet).ok_or(PacketError::TooShort {
        needed: PRIMARY_HEADER_LEN,
        available,
    })?;
    if let Some((field, found, expected)) = header_mismatch(&header, PacketType::Tm) {
        return Err(PacketError::BadHeader {
            field,
            found,
            expected,
        });
    }
    let def = def_by_apid(header.apid).ok_or(PacketError::UnknownMessage {
        kind: "APID",
        id: u32::from(header.apid),
    })?;
    let len = TM_OVERHEAD + def.wire_len;
    let announced = header.packet_len();
    if announced != len || available != len {
        return Err(if available < announced {
            PacketError::TooShort {
                needed: announced,
                available,
            }
        } else {
            PacketError::BadLength {
                expected: len,
                found: if announced != len {
                    announced
                } else {
                    available
                },
            }
        });
    }
    check_crc(packet)?;
    let too_short = PacketError::TooShort {
        needed: len,
        available,
    };
    let (_, rest) = packet
        .split_first_chunk::<PRIMARY_HEADER_LEN>()
        .ok_or(too_short)?;
    let (t, rest) = rest
        .split_first_chunk::<TM_SECONDARY_HEADER_LEN>()
        .ok_or(too_short)?;
    let payload = rest.get(..def.wire_len).ok_or(too_short)?;
    let message = TmMessage::decode_payload(header.apid, payload).map_err(PacketError::Payload)?;
    Ok(TmPacket {
        header,
        time: Cuc::from_bytes(*t),
        message,
    })
}

/// The first primary-header field that is not what this link sends for a packet of
/// `packet_type` (version 0, that type, secondary header, unsegmented): its name, the value
/// found and the value expected.
pub(crate) fn header_mismatch(
    h: &PrimaryHeader,
    packet_type: PacketType,
) -> Option<(&'static str, u16, u16)> {
    let type_bit = |t: PacketType| match t {
        PacketType::Tm => 0,
        PacketType::Tc => 1,
    };
    if h.version != 0 {
        Some(("version", h.version.into(), 0))
    } else if h.packet_type != packet_type {
        Some((
            "packet type",
            type_bit(h.packet_type),
            type_bit(packet_type),
        ))
    } else if !h.secondary_header {
        Some(("secondary header flag", 0, 1))
    } else if h.seq_flags != SEQ_FLAGS_UNSEGMENTED {
        Some((
            "sequence flags",
            h.seq_flags.into(),
            SEQ_FLAGS_UNSEGMENTED.into(),
        ))
    } else {
        None
    }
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
    fn bare_metal_table_gives_the_host_crc() {
        // The flight image's one-table CRC against the host's slice-by-16, over lengths that
        // end inside and across the 16-byte slices.
        let one = crc::Crc::<u16, crc::Table<1>>::new(&crc::CRC_16_IBM_3740);
        let data: [u8; 300] =
            core::array::from_fn(|i| u8::try_from((i * 197 + 31) % 256).unwrap_or(0));
        for len in [0, 1, 15, 16, 17, 63, 255, 300] {
            assert_eq!(
                one.checksum(&data[..len]),
                CRC16.checksum(&data[..len]),
                "{len}"
            );
        }
        assert_eq!(one.checksum(b"123456789"), 0x29B1);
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

//! Finding packets in a byte stream that may hold garbage, truncations and bit errors.
//!
//! A candidate is accepted only when its header is one this system sends (CCSDS: version 0,
//! unsegmented, secondary header, a catalog APID whose fixed length the length field matches,
//! or a TC to the given APID whose code fixes its length; MAVLink: magic, no incompat flags, a
//! catalog id, a length within the message's) and its CRC matches. Otherwise the scan moves
//! on by one byte, so a packet right after a corrupted one is still found, and a
//! random run of bytes is accepted only if it passes both the header checks and a 16-bit CRC.

use crate::catalog::def_by_apid;
use crate::ccsds::{
    self, PacketType, PrimaryHeader, PRIMARY_HEADER_LEN, SEQ_FLAGS_UNSEGMENTED, TM_OVERHEAD,
};
use crate::mavlink::{self, STX_V2};
use crate::tc::{command_def, TC_OVERHEAD};

pub use interface::Framing;

/// What a scan found: `skipped` bytes that belong to no packet, then either a verified
/// packet of `packet_len` bytes, or (`None`) nothing yet: the rest of the buffer (empty at end
/// of input) may be the start of a packet and needs more bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Scan {
    /// Bytes before the packet (or before the undecided tail) that belong to no packet.
    pub skipped: usize,
    /// Length of the verified packet at `skipped`, if one was found.
    pub packet_len: Option<usize>,
    /// Candidates with a plausible header and their full length that failed the CRC.
    pub bad_crc: u32,
}

enum Candidate {
    Valid(usize),
    Partial,
    BadCrc,
    Invalid,
}

fn ccsds_candidate(b: &[u8], tc_apid: Option<u16>) -> Candidate {
    // Reject on the first byte where possible: version 0 and the secondary header flag.
    if b.first().is_some_and(|&x| x & 0xE8 != 0x08) {
        return Candidate::Invalid;
    }
    let Some(h) = PrimaryHeader::parse(b) else {
        return Candidate::Partial;
    };
    if h.version != 0 || !h.secondary_header || h.seq_flags != SEQ_FLAGS_UNSEGMENTED {
        return Candidate::Invalid;
    }
    let len = h.packet_len();
    match h.packet_type {
        PacketType::Tm => match def_by_apid(h.apid) {
            Some(d) if len == TM_OVERHEAD + d.wire_len => {}
            _ => return Candidate::Invalid,
        },
        PacketType::Tc => {
            if tc_apid != Some(h.apid) {
                return Candidate::Invalid;
            }
            let Some(&code) = b.get(PRIMARY_HEADER_LEN) else {
                return Candidate::Partial;
            };
            match command_def(code) {
                Some(d) if len == TC_OVERHEAD + d.wire_len => {}
                _ => return Candidate::Invalid,
            }
        }
    }
    match b.get(..len) {
        None => Candidate::Partial,
        Some(p) if ccsds::crc_ok(p) => Candidate::Valid(len),
        Some(_) => Candidate::BadCrc,
    }
}

fn mavlink_candidate(b: &[u8]) -> Candidate {
    match mavlink::frame_layout(b) {
        Err(ccsds::PacketError::TooShort { .. }) => Candidate::Partial,
        Err(_) => Candidate::Invalid,
        Ok((def, len)) => match b.get(..len) {
            None => Candidate::Partial,
            Some(f) => match mavlink::check_checksum(f, def) {
                Ok(()) => Candidate::Valid(len),
                Err(_) => Candidate::BadCrc,
            },
        },
    }
}

/// Finds the first verified packet in `buf`. `tc_apid` also accepts telecommands to that
/// APID (CCSDS only). With `at_eof`, a candidate cut off by the end of `buf` is not waited
/// for, and the scan goes on past it.
pub fn scan(framing: Framing, buf: &[u8], tc_apid: Option<u16>, at_eof: bool) -> Scan {
    let mut i = 0;
    let mut bad_crc = 0;
    while i < buf.len() {
        if framing == Framing::Mavlink {
            // Jump straight to the next magic byte.
            match buf
                .get(i..)
                .and_then(|rest| rest.iter().position(|&x| x == STX_V2))
            {
                Some(p) => i += p,
                None => break,
            }
        }
        let Some(rest) = buf.get(i..) else {
            break;
        };
        let c = match framing {
            Framing::Ccsds => ccsds_candidate(rest, tc_apid),
            Framing::Mavlink => mavlink_candidate(rest),
        };
        match c {
            Candidate::Valid(len) => {
                return Scan {
                    skipped: i,
                    packet_len: Some(len),
                    bad_crc,
                }
            }
            Candidate::Partial if !at_eof => {
                return Scan {
                    skipped: i,
                    packet_len: None,
                    bad_crc,
                }
            }
            Candidate::BadCrc => bad_crc += 1,
            Candidate::Partial | Candidate::Invalid => {}
        }
        i += 1;
    }
    Scan {
        skipped: buf.len(),
        packet_len: None,
        bad_crc,
    }
}

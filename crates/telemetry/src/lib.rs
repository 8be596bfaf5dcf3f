//! Telemetry and telecommands of the relative-navigation flight software: one message
//! catalog defined once in Rust, framed as CCSDS Space Packets or MAVLink v2.
//!
//! - [`catalog`]: the telemetry messages ([`TmMessage`], [`CATALOG`]), fixed little-endian
//!   layouts through postcard with fixed-width integers, largest field type first.
//! - [`ccsds`]: CCSDS 133.0-B-2 Space Packets with a CUC time secondary header and a
//!   CRC-16/CCITT-FALSE packet error control field ([`CcsdsFramer`], [`parse_tm`]).
//! - [`mavlink`]: MAVLink v2 frames with CRC_EXTRA computed from the catalog ([`MavlinkFramer`]).
//! - [`tc`]: telecommands ([`Telecommand`], [`encode_tc`], [`decode_tc`]) and ack reasons.
//! - [`calibration`]: the chunked calibration upload ([`CalibrationUpload`]) and dump.
//! - [`stream`]: finding verified packets in a corrupted byte stream ([`scan`]).
//! - [`codes`]: the `u8`/`u16` codes fields carry.
//!
//! No heap: every buffer is the caller's, sized by [`MAX_PACKET_LEN`]. See `docs/telemetry.md`.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod calibration;
pub mod catalog;
pub mod ccsds;
pub mod codes;
pub mod mavlink;
pub mod stream;
pub mod tc;
pub mod wire;

pub use calibration::{CalError, CalibrationUpload, UploadState, TABLE_CRC32};
pub use catalog::*;
pub use ccsds::{parse_tm, CcsdsFramer, Cuc, FrameError, PacketError, TmPacket};
pub use mavlink::{parse_frame, MavFrame, MavlinkFramer};
pub use stream::{scan, Framing, Scan};
pub use tc::{decode_tc, encode_tc, NackReason, TcError, Telecommand, DEFAULT_TC_APID};

/// Longest packet or frame this crate writes or reads, in either framing: size every
/// buffer with it.
pub const MAX_PACKET_LEN: usize = {
    let a = ccsds::MAX_TM_PACKET_LEN;
    let b = mavlink::MAX_FRAME_LEN;
    let c = tc::MAX_TC_PACKET_LEN;
    let m = if a > b { a } else { b };
    if m > c {
        m
    } else {
        c
    }
};

//! The project's Northstar II serial protocol: frame layout, frame types and payloads.
//!
//! The vendor protocol is proprietary (SPEC.md section 3), so this crate defines its own,
//! documented byte for byte in `docs/northstar-protocol.md`. Every frame is
//!
//! ```text
//! offset  size  field
//! 0       1     SYNC0 = 0xA5
//! 1       1     SYNC1 = 0x5A
//! 2       1     frame type (commands 0x01..0x0A host -> sensor, responses 0x81.. sensor -> host)
//! 3       1     payload length L (0..=MAX_PAYLOAD)
//! 4       L     payload, little-endian fixed layout per type
//! 4+L     2     CRC-16/IBM-3740 (poly 0x1021, init 0xFFFF) over bytes 2..4+L, little-endian
//! ```
//!
//! The commands cover every setting of Table XI (sensitivity auto/1-4, samples per
//! measurement N 500-10000, baud 1200-115200, intensity scale, autocalibration, the beacon
//! set of 2-5 of the 40 Appendix C frequencies, continuous report on/off), plus a single
//! on-demand query, a firmware-revision query and a reset. The responses are ack/nack
//! with a reason, the firmware revision (205 in Table XI), the power-on banner and the
//! measurement report (per beacon: frequency id, sensitivity level, X i16, Y i16, I u16,
//! section IV.B; per report a sequence number so lost reports are counted).

use heapless::Vec;
use nav_types::{FrequencyId, SensitivityLevel};

/// First sync byte.
pub const SYNC0: u8 = 0xA5;
/// Second sync byte.
pub const SYNC1: u8 = 0x5A;
/// Bytes before the payload: sync (2), type, length.
pub const HEADER_LEN: usize = 4;
/// Bytes after the payload: the CRC.
pub const CRC_LEN: usize = 2;
/// Largest payload of any defined frame (a 5-beacon report is 43 bytes); anything longer
/// is rejected as oversize before it is buffered.
pub const MAX_PAYLOAD: usize = 48;
/// Largest frame on the wire.
pub const MAX_FRAME: usize = HEADER_LEN + MAX_PAYLOAD + CRC_LEN;
/// Most beacons a Northstar II demodulates at once (section IV.C).
pub const MAX_BEACONS: usize = 5;
/// Fewest beacons in a configured set (Table XI: 2-5 simultaneous signals).
pub const MIN_BEACONS: usize = 2;
/// Bytes per beacon in a report payload.
pub const REPORT_BEACON_LEN: usize = 8;
/// Bytes of a report payload before the beacons: sequence (u16) and count (u8).
pub const REPORT_HEADER_LEN: usize = 3;
/// Firmware revision of the characterised unit (Table XI).
pub const FIRMWARE_REVISION_TABLE_XI: u16 = 205;

/// CRC of every frame: CRC-16/IBM-3740 ("CCITT-FALSE"), table driven.
pub static CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// Frame type codes (byte 2 of every frame).
pub mod frame_type {
    /// Command: sensitivity mode (u8: 0 = auto, 1-4 = level).
    pub const SET_SENSITIVITY: u8 = 0x01;
    /// Command: samples per measurement N (u16).
    pub const SET_SAMPLES: u8 = 0x02;
    /// Command: baud rate (u32); the sensor acks at the old rate, then switches.
    pub const SET_BAUD: u8 = 0x03;
    /// Command: intensity scale divider (u16, >= 1).
    pub const SET_INTENSITY_SCALE: u8 = 0x04;
    /// Command: autocalibration (u8 0/1).
    pub const SET_AUTOCALIBRATION: u8 = 0x05;
    /// Command: beacon set (u8 count 2-5, then count frequency ids).
    pub const SET_BEACONS: u8 = 0x06;
    /// Command: continuous report (u8 0/1).
    pub const SET_CONTINUOUS: u8 = 0x07;
    /// Command: one on-demand measurement report.
    pub const QUERY: u8 = 0x08;
    /// Command: report the firmware revision.
    pub const GET_FIRMWARE: u8 = 0x09;
    /// Command: reset (the sensor acks, then restarts as from power-on).
    pub const RESET: u8 = 0x0A;
    /// Response: ack (u8 command type).
    pub const ACK: u8 = 0x81;
    /// Response: nack (u8 command type, u8 reason).
    pub const NACK: u8 = 0x82;
    /// Response: firmware revision (u16).
    pub const FIRMWARE: u8 = 0x83;
    /// Response: power-on banner (u16 firmware revision), sent unprompted at every start.
    pub const BANNER: u8 = 0x84;
    /// Response: measurement report.
    pub const REPORT: u8 = 0x90;
}

/// What a length byte means for a frame type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LengthCheck {
    /// The length is valid for the type.
    Ok,
    /// The type is not defined in this direction.
    UnknownType,
    /// The type is known but cannot have this length.
    BadLength,
}

pub use nav_types::Sensitivity;

/// Why the sensor refused a command (nack reason byte).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NackReason {
    /// 1: a value outside Table XI's range (or a duplicate beacon).
    OutOfRange,
    /// 2: a CRC-valid frame whose payload could not be decoded.
    Malformed,
    /// 3: the sensor cannot do it now.
    Busy,
    /// Any other code (kept so nothing received is lost).
    Other(u8),
}

impl NackReason {
    /// Wire code.
    pub const fn code(self) -> u8 {
        match self {
            Self::OutOfRange => 1,
            Self::Malformed => 2,
            Self::Busy => 3,
            Self::Other(c) => c,
        }
    }

    /// From the wire code.
    pub const fn from_code(code: u8) -> Self {
        match code {
            1 => Self::OutOfRange,
            2 => Self::Malformed,
            3 => Self::Busy,
            c => Self::Other(c),
        }
    }
}

/// A host-to-sensor command.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Command {
    /// Sensitivity auto or 1-4.
    SetSensitivity(Sensitivity),
    /// Samples per measurement N (Table XI: 500-10000; the sensor checks).
    SetSamples(u16),
    /// Serial baud (Table XI: 1200-115200).
    SetBaud(u32),
    /// Intensity scale divider (Table XI: integer, default 1).
    SetIntensityScale(u16),
    /// Autocalibration on/off.
    SetAutocalibration(bool),
    /// The beacon set, 2-5 frequency ids (the wire carries any u8; the sensor checks).
    SetBeacons(Vec<u8, MAX_BEACONS>),
    /// Continuous report on/off.
    SetContinuous(bool),
    /// One measurement report on demand.
    Query,
    /// Firmware revision query.
    GetFirmware,
    /// Reset the sensor.
    Reset,
}

impl Command {
    /// The frame type code.
    pub fn frame_type(&self) -> u8 {
        use frame_type::*;
        match self {
            Self::SetSensitivity(_) => SET_SENSITIVITY,
            Self::SetSamples(_) => SET_SAMPLES,
            Self::SetBaud(_) => SET_BAUD,
            Self::SetIntensityScale(_) => SET_INTENSITY_SCALE,
            Self::SetAutocalibration(_) => SET_AUTOCALIBRATION,
            Self::SetBeacons(_) => SET_BEACONS,
            Self::SetContinuous(_) => SET_CONTINUOUS,
            Self::Query => QUERY,
            Self::GetFirmware => GET_FIRMWARE,
            Self::Reset => RESET,
        }
    }
}

/// One beacon of a report, as on the wire (section IV.B).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RawBeacon {
    /// Beacon modulation frequency id (Appendix C).
    pub frequency: FrequencyId,
    /// Sensitivity level in force.
    pub level: SensitivityLevel,
    /// Raw X (eq B.2).
    pub x_raw: i16,
    /// Raw Y (eq B.3).
    pub y_raw: i16,
    /// Raw intensity (eq B.4, divided by the intensity scale); 0 = not detected.
    pub intensity_raw: u16,
}

/// One measurement report: one sensor cycle, all configured beacons.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawReport {
    /// Report sequence number, +1 per measurement cycle, 0 after every start.
    pub seq: u16,
    /// The beacons, in configured order.
    pub beacons: Vec<RawBeacon, MAX_BEACONS>,
}

/// A sensor-to-host response.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Response {
    /// The command of this type was accepted and applied.
    Ack {
        /// Type code of the acknowledged command.
        command: u8,
    },
    /// The command of this type was refused.
    Nack {
        /// Type code of the refused command.
        command: u8,
        /// Why.
        reason: NackReason,
    },
    /// Answer to a firmware query.
    Firmware {
        /// Firmware revision.
        revision: u16,
    },
    /// Sent unprompted at every start: configuration has been lost.
    Banner {
        /// Firmware revision.
        revision: u16,
    },
    /// A measurement report.
    Report(RawReport),
}

impl Response {
    /// The frame type code.
    pub fn frame_type(&self) -> u8 {
        use frame_type::*;
        match self {
            Self::Ack { .. } => ACK,
            Self::Nack { .. } => NACK,
            Self::Firmware { .. } => FIRMWARE,
            Self::Banner { .. } => BANNER,
            Self::Report(_) => REPORT,
        }
    }
}

/// A message of one direction: how its lengths are checked and its payloads decoded
/// and encoded. Implemented by [`Command`] and [`Response`].
pub trait Message: Sized {
    /// Whether `len` is a valid payload length for `frame_type` in this direction.
    fn check_length(frame_type: u8, len: usize) -> LengthCheck;
    /// Decodes a CRC-checked payload; `None` if the values are not valid.
    fn decode(frame_type: u8, payload: &[u8]) -> Option<Self>;
    /// Frame type code.
    fn type_code(&self) -> u8;
    /// Writes the payload into `out`, returning its length (`None` if it does not fit).
    fn encode_payload(&self, out: &mut [u8]) -> Option<usize>;
}

fn le_u16(p: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes([*p.get(at)?, *p.get(at + 1)?]))
}

fn le_u32(p: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes([
        *p.get(at)?,
        *p.get(at + 1)?,
        *p.get(at + 2)?,
        *p.get(at + 3)?,
    ]))
}

fn bool_byte(p: &[u8]) -> Option<bool> {
    match p.first()? {
        0 => Some(false),
        1 => Some(true),
        _ => None,
    }
}

/// Copies `src` into the front of `out`, if it fits.
fn put(out: &mut [u8], src: &[u8]) -> Option<usize> {
    out.get_mut(..src.len())?.copy_from_slice(src);
    Some(src.len())
}

impl Message for Command {
    fn check_length(frame_type: u8, len: usize) -> LengthCheck {
        use frame_type::*;
        let ok = match frame_type {
            SET_SENSITIVITY | SET_AUTOCALIBRATION | SET_CONTINUOUS => len == 1,
            SET_SAMPLES | SET_INTENSITY_SCALE => len == 2,
            SET_BAUD => len == 4,
            SET_BEACONS => (1 + MIN_BEACONS..=1 + MAX_BEACONS).contains(&len),
            QUERY | GET_FIRMWARE | RESET => len == 0,
            _ => return LengthCheck::UnknownType,
        };
        if ok {
            LengthCheck::Ok
        } else {
            LengthCheck::BadLength
        }
    }

    fn decode(frame_type: u8, p: &[u8]) -> Option<Self> {
        use frame_type::*;
        Some(match frame_type {
            SET_SENSITIVITY => Self::SetSensitivity(Sensitivity::from_code(*p.first()?)?),
            SET_SAMPLES => Self::SetSamples(le_u16(p, 0)?),
            SET_BAUD => Self::SetBaud(le_u32(p, 0)?),
            SET_INTENSITY_SCALE => Self::SetIntensityScale(le_u16(p, 0)?),
            SET_AUTOCALIBRATION => Self::SetAutocalibration(bool_byte(p)?),
            SET_BEACONS => {
                let count = *p.first()? as usize;
                let ids = p.get(1..)?;
                if ids.len() != count {
                    return None;
                }
                Self::SetBeacons(Vec::from_slice(ids).ok()?)
            }
            SET_CONTINUOUS => Self::SetContinuous(bool_byte(p)?),
            QUERY => Self::Query,
            GET_FIRMWARE => Self::GetFirmware,
            RESET => Self::Reset,
            _ => return None,
        })
    }

    fn type_code(&self) -> u8 {
        self.frame_type()
    }

    fn encode_payload(&self, out: &mut [u8]) -> Option<usize> {
        match self {
            Self::SetSensitivity(s) => put(out, &[s.code()]),
            Self::SetSamples(n) => put(out, &n.to_le_bytes()),
            Self::SetBaud(b) => put(out, &b.to_le_bytes()),
            Self::SetIntensityScale(d) => put(out, &d.to_le_bytes()),
            Self::SetAutocalibration(on) | Self::SetContinuous(on) => put(out, &[u8::from(*on)]),
            Self::SetBeacons(ids) => {
                *out.first_mut()? = u8::try_from(ids.len()).ok()?;
                let n = put(out.get_mut(1..)?, ids)?;
                Some(1 + n)
            }
            Self::Query | Self::GetFirmware | Self::Reset => Some(0),
        }
    }
}

impl Message for Response {
    fn check_length(frame_type: u8, len: usize) -> LengthCheck {
        use frame_type::*;
        let ok = match frame_type {
            ACK => len == 1,
            NACK | FIRMWARE | BANNER => len == 2,
            REPORT => {
                let beacons = len.saturating_sub(REPORT_HEADER_LEN);
                len > REPORT_HEADER_LEN
                    && beacons <= MAX_BEACONS * REPORT_BEACON_LEN
                    && beacons.is_multiple_of(REPORT_BEACON_LEN)
            }
            _ => return LengthCheck::UnknownType,
        };
        if ok {
            LengthCheck::Ok
        } else {
            LengthCheck::BadLength
        }
    }

    fn decode(frame_type: u8, p: &[u8]) -> Option<Self> {
        use frame_type::*;
        Some(match frame_type {
            ACK => Self::Ack {
                command: *p.first()?,
            },
            NACK => Self::Nack {
                command: *p.first()?,
                reason: NackReason::from_code(*p.get(1)?),
            },
            FIRMWARE => Self::Firmware {
                revision: le_u16(p, 0)?,
            },
            BANNER => Self::Banner {
                revision: le_u16(p, 0)?,
            },
            REPORT => Self::Report(decode_report(p)?),
            _ => return None,
        })
    }

    fn type_code(&self) -> u8 {
        self.frame_type()
    }

    fn encode_payload(&self, out: &mut [u8]) -> Option<usize> {
        match self {
            Self::Ack { command } => put(out, &[*command]),
            Self::Nack { command, reason } => put(out, &[*command, reason.code()]),
            Self::Firmware { revision } | Self::Banner { revision } => {
                put(out, &revision.to_le_bytes())
            }
            Self::Report(r) => encode_report(r, out),
        }
    }
}

fn decode_report(p: &[u8]) -> Option<RawReport> {
    let seq = le_u16(p, 0)?;
    let count = *p.get(2)? as usize;
    let body = p.get(REPORT_HEADER_LEN..)?;
    if count == 0 || count > MAX_BEACONS || body.len() != count * REPORT_BEACON_LEN {
        return None;
    }
    let mut beacons = Vec::new();
    for b in body.chunks_exact(REPORT_BEACON_LEN) {
        let beacon = RawBeacon {
            frequency: FrequencyId::new(*b.first()?)?,
            level: SensitivityLevel::from_number(*b.get(1)?)?,
            x_raw: le_u16(b, 2)? as i16,
            y_raw: le_u16(b, 4)? as i16,
            intensity_raw: le_u16(b, 6)?,
        };
        beacons.push(beacon).ok()?;
    }
    Some(RawReport { seq, beacons })
}

fn encode_report(r: &RawReport, out: &mut [u8]) -> Option<usize> {
    let s = r.seq.to_le_bytes();
    let count = u8::try_from(r.beacons.len()).ok()?;
    let mut n = put(out, &[s[0], s[1], count])?;
    for b in &r.beacons {
        let x = b.x_raw.to_le_bytes();
        let y = b.y_raw.to_le_bytes();
        let i = b.intensity_raw.to_le_bytes();
        let rec = [
            b.frequency.index(),
            b.level.number(),
            x[0],
            x[1],
            y[0],
            y[1],
            i[0],
            i[1],
        ];
        n += put(out.get_mut(n..)?, &rec)?;
    }
    Some(n)
}

/// Builds a complete frame (sync, type, length, payload, CRC) for any message into
/// `out`; returns the frame length, or `None` if `out` is too small.
pub fn encode_frame<M: Message>(msg: &M, out: &mut [u8]) -> Option<usize> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let len = msg.encode_payload(&mut payload)?;
    let payload = payload.get(..len)?;
    let frame_type = msg.type_code();
    let len_byte = u8::try_from(len).ok()?;
    let (header, rest) = out.split_first_chunk_mut::<HEADER_LEN>()?;
    let (body, rest) = rest.split_at_mut_checked(len)?;
    let crc_slot = rest.first_chunk_mut::<CRC_LEN>()?;
    *header = [SYNC0, SYNC1, frame_type, len_byte];
    body.copy_from_slice(payload);
    // The CRC covers type, length and payload (everything after the sync bytes).
    let mut crc = CRC16.digest();
    crc.update(&[frame_type, len_byte]);
    crc.update(body);
    *crc_slot = crc.finalize().to_le_bytes();
    Some(HEADER_LEN + len + CRC_LEN)
}

//! Telecommands: CCSDS TC Space Packets with a 2-byte command secondary header.
//!
//! | bytes | field |
//! | --- | --- |
//! | 0-5 | primary header: type 1 (TC), secondary header flag 1, the app's APID, sequence flags `11`, the ground's sequence count |
//! | 6 | command code (see [`Telecommand`]) |
//! | 7 | reserved, 0 |
//! | 8.. | arguments: the command's fixed little-endian layout |
//! | last 2 | CRC-16/CCITT-FALSE over every preceding byte, big-endian |
//!
//! [`decode_tc`] checks, in order: length, CRC, header fields, APID, command code, argument
//! length, argument values; the first failure is the [`TcError`] and the command is not
//! executed. Every verdict goes down as a [`CommandAck`](crate::catalog::CommandAck).

use crate::catalog::{def_by_apid, CommandAck, CAL_CHUNK_LEN, MAX_BEACONS, MAX_SENSORS};
use crate::ccsds::{
    self, FrameError, PacketError, PacketType, PrimaryHeader, CRC_LEN, PRIMARY_HEADER_LEN,
    SEQ_FLAGS_UNSEGMENTED,
};
use crate::codes::Mode;
use crate::wire::{self, Field, FixedWire};
use nav_types::FrequencyId;
use serde::{Deserialize, Serialize};

/// The APID the app listens on unless the bus configures another.
pub const DEFAULT_TC_APID: u16 = 0x080;
/// Command secondary header: code and a reserved byte.
pub const TC_SECONDARY_HEADER_LEN: usize = 2;
/// Bytes a TC packet adds around its arguments.
pub const TC_OVERHEAD: usize = PRIMARY_HEADER_LEN + TC_SECONDARY_HEADER_LEN + CRC_LEN;
/// Frequency id slot value meaning "unused".
pub const UNUSED_SLOT: u8 = 0xFF;

/// Why a telecommand was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TcError {
    /// Shorter than a TC can be, or not the length its header or command code implies.
    #[error("telecommand of {found} bytes where {expected} are expected")]
    BadLength {
        /// The length expected, bytes (the header's, the command's, or the least a TC has).
        expected: usize,
        /// The length found, bytes.
        found: usize,
    },
    /// The CRC does not match.
    #[error("telecommand CRC {found:#06x}, bytes give {computed:#06x}")]
    BadCrc {
        /// The CRC the packet carries.
        found: u16,
        /// The CRC of its bytes.
        computed: u16,
    },
    /// Not a version-0, TC-type, unsegmented packet with a secondary header and a zero reserved byte.
    #[error("telecommand header {field} is {found:#x}, expected {expected:#x}")]
    BadHeader {
        /// The header field.
        field: &'static str,
        /// Its value.
        found: u16,
        /// The value a telecommand carries.
        expected: u16,
    },
    /// Addressed to another APID.
    #[error("telecommand addressed to APID {found:#05x}, this app listens on {expected:#05x}")]
    WrongApid {
        /// The packet's APID.
        found: u16,
        /// The app's APID.
        expected: u16,
    },
    /// The command code is not known.
    #[error("telecommand code {code:#04x} is not in the command catalog")]
    UnknownCode {
        /// The code.
        code: u8,
    },
    /// An argument is out of range.
    #[error("an argument of {command} is out of range (see the command catalog)")]
    BadArgument {
        /// The command's name.
        command: &'static str,
    },
}

macro_rules! commands {
    ($(
        $(#[doc = $doc:literal])*
        $name:ident [$code:literal] {
            $( $fname:ident : $fty:ty, $unit:literal, $fdoc:literal; )*
        }
    )*) => {
        $(
            $(#[doc = $doc])*
            #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
            pub struct $name {
                $(
                    #[doc = $fdoc]
                    #[serde(with = "crate::wire::fixed")]
                    pub $fname: $fty,
                )*
            }

            impl Default for $name {
                fn default() -> Self {
                    Self { $($fname: <$fty as FixedWire>::ZERO),* }
                }
            }

            impl $name {
                /// Command code.
                pub const CODE: u8 = $code;
                /// Argument descriptors in wire order.
                pub const FIELDS: &'static [Field] = &[$(
                    Field {
                        name: stringify!($fname),
                        ty: <$fty as FixedWire>::TYPE,
                        count: <$fty as FixedWire>::COUNT,
                        is_array: <$fty as FixedWire>::IS_ARRAY,
                        unit: $unit,
                        description: $fdoc,
                    }
                ),*];
                /// Argument length.
                pub const WIRE_LEN: usize = wire::wire_len(Self::FIELDS);
            }

            impl From<$name> for Telecommand {
                fn from(c: $name) -> Telecommand {
                    Telecommand::$name(c)
                }
            }
        )*

        /// Every telecommand the app accepts.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        #[allow(clippy::large_enum_variant)] // fixed-size, stack-only by design
        pub enum Telecommand {
            $(
                #[doc = concat!("[`", stringify!($name), "`]")]
                $name($name),
            )*
        }

        /// Definition of one command, for exports and the ground command builder.
        #[derive(Clone, Copy, Debug)]
        pub struct CommandDef {
            /// Name.
            pub name: &'static str,
            /// Code.
            pub code: u8,
            /// Description.
            pub description: &'static str,
            /// Arguments in wire order.
            pub fields: &'static [Field],
            /// Argument length.
            pub wire_len: usize,
        }

        /// All commands, in code order.
        pub const COMMANDS: &[CommandDef] = &[$(
            CommandDef {
                name: stringify!($name),
                code: $code,
                description: concat!($($doc),*),
                fields: $name::FIELDS,
                wire_len: $name::WIRE_LEN,
            }
        ),*];

        impl Telecommand {
            /// The command code.
            pub fn code(&self) -> u8 {
                match self {
                    $(Telecommand::$name(_) => $code,)*
                }
            }

            /// The command's name.
            pub fn name(&self) -> &'static str {
                match self {
                    $(Telecommand::$name(_) => stringify!($name),)*
                }
            }

            fn encode_args(&self, out: &mut [u8]) -> Result<usize, FrameError> {
                let n = match self {
                    $(Telecommand::$name(c) => {
                        let available = out.len();
                        postcard::to_slice(c, out)
                            .map_err(|_| FrameError::BufferTooSmall {
                                needed: $name::WIRE_LEN,
                                available,
                            })?
                            .len()
                    })*
                };
                Ok(n)
            }

            /// Decodes the argument block of command `code` (length checked, values not:
            /// see [`Telecommand::validate`]).
            pub fn from_args(code: u8, args: &[u8]) -> Result<Telecommand, TcError> {
                match code {
                    $($code => {
                        let bad_length = TcError::BadLength {
                            expected: $name::WIRE_LEN,
                            found: args.len(),
                        };
                        if args.len() != $name::WIRE_LEN {
                            return Err(bad_length);
                        }
                        postcard::from_bytes::<$name>(args)
                            .map(Telecommand::$name)
                            .map_err(|_| bad_length)
                    })*
                    _ => Err(TcError::UnknownCode { code }),
                }
            }
        }
    };
}

commands! {
    /// No-op / ping: acknowledged, changes nothing.
    Noop [0x01] {}

    /// Set a sensor's sensitivity level or automatic sensitivity (Table XI).
    SetSensitivity [0x02] {
        sensor: u8, "", "Sensor index";
        level: u8, "", "0 automatic, 1-4 fixed level";
    }

    /// Set the beacon schedule: time division (one beacon per slot) or frequency division
    /// (all at once), and the frequency ids of 2-5 beacons (section IV.B, Table XXV).
    SetBeaconSchedule [0x03] {
        slot_us: u32, "us", "Time-division slot length; 0 for frequency division";
        division: u8, "", "0 time division, 1 frequency division";
        count: u8, "", "Beacons in the schedule, 2-5";
        frequency_id: [u8; MAX_BEACONS], "", "Frequency ids, distinct; 255 in unused slots";
    }

    /// Set the rate of one telemetry message.
    SetTelemetryRate [0x04] {
        apid: u16, "", "Telemetry APID";
        period_cycles: u16, "cycles", "Send every N-th cycle; 0 stops the message";
    }

    /// Reset the navigation filter.
    ResetFilter [0x05] {}

    /// Command a mode (crate::codes::Mode).
    SetMode [0x06] {
        mode: u8, "", "Mode code";
    }

    /// Start a calibration table upload.
    CalUploadBegin [0x07] {
        table_len: u32, "B", "Length of the whole table";
        table_crc32: u32, "", "Table identifier: CRC-32/ISO-HDLC of the table without its last 4 bytes";
        chunk_count: u16, "", "Chunks that will follow: ceil(table_len / 200)";
    }

    /// One chunk of the calibration table being uploaded.
    CalUploadChunk [0x08] {
        chunk_index: u16, "", "Chunk index, 0-based";
        chunk_len: u8, "B", "Bytes used: 200 except for the last chunk";
        data: [u8; CAL_CHUNK_LEN], "", "Table bytes; zero after chunk_len";
    }

    /// Validate the uploaded table (all chunks, whole-table CRC) and apply it atomically.
    CalUploadCommit [0x09] {}

    /// Discard an upload in progress.
    CalUploadAbort [0x0A] {}

    /// Downlink the active calibration table as CalibrationDump packets.
    RequestCalDump [0x0B] {}
}

/// Largest argument block of any command.
pub const MAX_TC_ARGS_LEN: usize = {
    let mut m = 0;
    let mut rest = COMMANDS;
    while let [def, tail @ ..] = rest {
        if def.wire_len > m {
            m = def.wire_len;
        }
        rest = tail;
    }
    m
};
/// Longest TC packet.
pub const MAX_TC_PACKET_LEN: usize = TC_OVERHEAD + MAX_TC_ARGS_LEN;

/// The definition of a command code.
pub fn command_def(code: u8) -> Option<&'static CommandDef> {
    COMMANDS.iter().find(|c| c.code == code)
}

impl Telecommand {
    /// Checks argument values (stateless). Sensor indices are checked against
    /// [`MAX_SENSORS`]; the app checks against the sensors it actually has.
    pub fn validate(&self) -> Result<(), TcError> {
        let ok = match self {
            Telecommand::SetSensitivity(c) => usize::from(c.sensor) < MAX_SENSORS && c.level <= 4,
            Telecommand::SetBeaconSchedule(c) => beacon_schedule_ok(c),
            Telecommand::SetTelemetryRate(c) => def_by_apid(c.apid).is_some(),
            Telecommand::SetMode(c) => Mode::from_code(c.mode).is_some(),
            Telecommand::CalUploadBegin(c) => {
                c.table_len > 0
                    && u64::from(c.chunk_count)
                        == u64::from(c.table_len).div_ceil(crate::calibration::CAL_CHUNK_LEN_U64)
            }
            Telecommand::CalUploadChunk(c) => {
                let n = usize::from(c.chunk_len);
                (1..=CAL_CHUNK_LEN).contains(&n)
                    && c.data
                        .get(n..)
                        .is_some_and(|tail| tail.iter().all(|&b| b == 0))
            }
            Telecommand::Noop(_)
            | Telecommand::ResetFilter(_)
            | Telecommand::CalUploadCommit(_)
            | Telecommand::CalUploadAbort(_)
            | Telecommand::RequestCalDump(_) => true,
        };
        if ok {
            Ok(())
        } else {
            Err(TcError::BadArgument {
                command: self.name(),
            })
        }
    }
}

fn beacon_schedule_ok(c: &SetBeaconSchedule) -> bool {
    let n = usize::from(c.count);
    if !(2..=MAX_BEACONS).contains(&n) {
        return false;
    }
    let timing_ok = match c.division {
        0 => c.slot_us > 0,
        1 => c.slot_us == 0,
        _ => false,
    };
    let Some((used, unused)) = c.frequency_id.split_at_checked(n) else {
        return false;
    };
    let valid = used.iter().all(|&f| FrequencyId::new(f).is_some());
    let distinct = used
        .iter()
        .enumerate()
        .all(|(i, f)| !used.iter().take(i).any(|g| g == f));
    timing_ok && valid && distinct && unused.iter().all(|&f| f == UNUSED_SLOT)
}

/// Writes `cmd` as a TC packet for `apid` with sequence count `seq_count` into `buf`.
pub fn encode_tc(
    cmd: &Telecommand,
    apid: u16,
    seq_count: u16,
    buf: &mut [u8],
) -> Result<usize, FrameError> {
    let def = command_def(cmd.code()).ok_or(FrameError::UnknownMessage {
        code: cmd.code().into(),
    })?;
    let len = TC_OVERHEAD + def.wire_len;
    let too_small = FrameError::BufferTooSmall {
        needed: len,
        available: buf.len(),
    };
    let out = buf.get_mut(..len).ok_or(too_small)?;
    let header = PrimaryHeader {
        version: 0,
        packet_type: PacketType::Tc,
        secondary_header: true,
        apid,
        seq_flags: SEQ_FLAGS_UNSEGMENTED,
        seq_count,
        data_len: ccsds::data_len_field(len)?,
    };
    let secondary: [u8; TC_SECONDARY_HEADER_LEN] = [cmd.code(), 0];
    let args = ccsds::write_headers(out, &header, secondary, def.wire_len).ok_or(too_small)?;
    cmd.encode_args(args)?;
    ccsds::seal(out, len);
    Ok(len)
}

/// Checks and decodes one whole TC packet addressed to `expected_apid`.
pub fn decode_tc(bytes: &[u8], expected_apid: u16) -> Result<Telecommand, TcError> {
    let short = TcError::BadLength {
        expected: TC_OVERHEAD,
        found: bytes.len(),
    };
    let header = PrimaryHeader::parse(bytes).ok_or(short)?;
    if bytes.len() < TC_OVERHEAD {
        return Err(short);
    }
    if header.packet_len() != bytes.len() {
        return Err(TcError::BadLength {
            expected: header.packet_len(),
            found: bytes.len(),
        });
    }
    match ccsds::check_crc(bytes) {
        Ok(()) => {}
        Err(PacketError::BadCrc { found, computed }) => {
            return Err(TcError::BadCrc { found, computed })
        }
        Err(_) => return Err(short),
    }
    let (_, rest) = bytes
        .split_first_chunk::<PRIMARY_HEADER_LEN>()
        .ok_or(short)?;
    let (&[code, reserved], rest) = rest
        .split_first_chunk::<TC_SECONDARY_HEADER_LEN>()
        .ok_or(short)?;
    let mismatch = ccsds::header_mismatch(&header, PacketType::Tc).or((reserved != 0).then_some((
        "reserved byte",
        reserved.into(),
        0,
    )));
    if let Some((field, found, expected)) = mismatch {
        return Err(TcError::BadHeader {
            field,
            found,
            expected,
        });
    }
    if header.apid != expected_apid {
        return Err(TcError::WrongApid {
            found: header.apid,
            expected: expected_apid,
        });
    }
    let (args, _crc) = rest.split_last_chunk::<CRC_LEN>().ok_or(short)?;
    let cmd = Telecommand::from_args(code, args)?;
    cmd.validate()?;
    Ok(cmd)
}

/// Sequence count and command code of a (possibly rejected) TC, for its ack; zeros where the
/// bytes are too short to say.
pub fn peek_tc(bytes: &[u8]) -> (u16, u8) {
    let seq = PrimaryHeader::parse(bytes).map_or(0, |h| h.seq_count);
    (seq, bytes.get(PRIMARY_HEADER_LEN).copied().unwrap_or(0))
}

/// Rejection reasons carried in `CommandAck::reason`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum NackReason {
    /// Accepted (no reason).
    None = 0,
    /// [`TcError::BadCrc`].
    BadCrc = 1,
    /// [`TcError::WrongApid`].
    WrongApid = 2,
    /// [`TcError::BadLength`].
    BadLength = 3,
    /// [`TcError::UnknownCode`].
    UnknownCode = 4,
    /// [`TcError::BadArgument`].
    BadArgument = 5,
    /// [`TcError::BadHeader`].
    BadHeader = 6,
    /// Not possible in the current state (a chunk with no upload open, a begin while one is).
    BadState = 7,
    /// The whole-table CRC-32 does not match.
    TableCrc = 8,
    /// Commit before every chunk arrived.
    Incomplete = 9,
    /// The table is longer than the app can hold.
    TooLarge = 10,
    /// A chunk index, length or count that does not fit the announced table, or a resent
    /// chunk that differs from the one already accepted.
    BadChunk = 11,
    /// The app could not use the table (it did not parse as a calibration table).
    TableRejected = 12,
    /// A valid table for a unit id that no configured sensor has.
    UnknownUnit = 13,
}

impl NackReason {
    /// Every reason, in code order.
    pub const ALL: [NackReason; 14] = [
        Self::None,
        Self::BadCrc,
        Self::WrongApid,
        Self::BadLength,
        Self::UnknownCode,
        Self::BadArgument,
        Self::BadHeader,
        Self::BadState,
        Self::TableCrc,
        Self::Incomplete,
        Self::TooLarge,
        Self::BadChunk,
        Self::TableRejected,
        Self::UnknownUnit,
    ];

    /// Wire code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The reason for a code.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }
}

impl From<TcError> for NackReason {
    fn from(e: TcError) -> Self {
        match e {
            TcError::BadLength { .. } => NackReason::BadLength,
            TcError::BadCrc { .. } => NackReason::BadCrc,
            TcError::BadHeader { .. } => NackReason::BadHeader,
            TcError::WrongApid { .. } => NackReason::WrongApid,
            TcError::UnknownCode { .. } => NackReason::UnknownCode,
            TcError::BadArgument { .. } => NackReason::BadArgument,
        }
    }
}

impl CommandAck {
    /// Ack of an accepted command.
    pub fn accepted(time_us: u64, tc_seq: u16, command: u8) -> Self {
        Self {
            time_us,
            tc_seq,
            command,
            status: 0,
            reason: NackReason::None.code(),
        }
    }

    /// Nack of a rejected command.
    pub fn rejected(time_us: u64, tc_seq: u16, command: u8, reason: NackReason) -> Self {
        Self {
            time_us,
            tc_seq,
            command,
            status: 1,
            reason: reason.code(),
        }
    }

    /// The ack or nack for the raw TC `bytes` and the result of decoding them.
    pub fn for_decode(time_us: u64, bytes: &[u8], result: &Result<Telecommand, TcError>) -> Self {
        let (seq, code) = peek_tc(bytes);
        match result {
            Ok(_) => Self::accepted(time_us, seq, code),
            Err(e) => Self::rejected(time_us, seq, code, (*e).into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schedule() -> SetBeaconSchedule {
        SetBeaconSchedule {
            slot_us: 200_000,
            division: 0,
            count: 3,
            frequency_id: [0, 1, 2, UNUSED_SLOT, UNUSED_SLOT],
        }
    }

    fn packet(cmd: Telecommand) -> ([u8; MAX_TC_PACKET_LEN], usize) {
        let mut b = [0u8; MAX_TC_PACKET_LEN];
        let n = encode_tc(&cmd, DEFAULT_TC_APID, 7, &mut b).unwrap();
        (b, n)
    }

    #[test]
    fn every_command_round_trips() {
        let mut data = [0u8; CAL_CHUNK_LEN];
        data[..3].copy_from_slice(&[1, 2, 3]);
        let cmds: [Telecommand; 11] = [
            Noop {}.into(),
            SetSensitivity {
                sensor: 1,
                level: 0,
            }
            .into(),
            schedule().into(),
            SetTelemetryRate {
                apid: 0x101,
                period_cycles: 5,
            }
            .into(),
            ResetFilter {}.into(),
            SetMode {
                mode: Mode::Track.code(),
            }
            .into(),
            CalUploadBegin {
                table_len: 401,
                table_crc32: 0xDEADBEEF,
                chunk_count: 3,
            }
            .into(),
            CalUploadChunk {
                chunk_index: 2,
                chunk_len: 3,
                data,
            }
            .into(),
            CalUploadCommit {}.into(),
            CalUploadAbort {}.into(),
            RequestCalDump {}.into(),
        ];
        assert_eq!(cmds.len(), COMMANDS.len());
        for cmd in cmds {
            let (b, n) = packet(cmd);
            assert_eq!(n, TC_OVERHEAD + command_def(cmd.code()).unwrap().wire_len);
            assert_eq!(
                decode_tc(&b[..n], DEFAULT_TC_APID),
                Ok(cmd),
                "{}",
                cmd.name()
            );
            assert_eq!(peek_tc(&b[..n]), (7, cmd.code()));
        }
    }

    #[test]
    fn golden_set_mode_packet() {
        let (b, n) = packet(SetMode { mode: 2 }.into());
        // 0x1880: version 0, TC, secondary header, APID 0x080; 0xC007: unsegmented, seq 7;
        // after the header come code, reserved, mode and the CRC (5 bytes), so data_len is 4.
        assert_eq!(
            &b[..9],
            &[0x18, 0x80, 0xC0, 0x07, 0x00, 0x04, 0x06, 0x00, 0x02]
        );
        let crc = ccsds::CRC16.checksum(&b[..9]);
        assert_eq!(&b[9..n], &crc.to_be_bytes());
    }

    #[test]
    fn each_rejection_reason_is_distinct() {
        let (b, n) = packet(SetMode { mode: 2 }.into());
        let ok = &b[..n];
        assert_eq!(
            decode_tc(&ok[..n - 1], DEFAULT_TC_APID),
            Err(TcError::BadLength {
                expected: n,
                found: n - 1
            })
        );
        assert_eq!(
            decode_tc(&ok[..3], DEFAULT_TC_APID),
            Err(TcError::BadLength {
                expected: TC_OVERHEAD,
                found: 3
            })
        );
        let mut bad = [0u8; 16];
        bad[..n].copy_from_slice(ok);
        bad[8] ^= 0x01;
        let stored = u16::from_be_bytes([ok[n - 2], ok[n - 1]]);
        assert_eq!(
            decode_tc(&bad[..n], DEFAULT_TC_APID),
            Err(TcError::BadCrc {
                found: stored,
                computed: ccsds::CRC16.checksum(&bad[..n - 2])
            })
        );
        assert_eq!(
            decode_tc(ok, 0x081),
            Err(TcError::WrongApid {
                found: 0x080,
                expected: 0x081
            })
        );
        // Unknown code, bad argument, wrong type: re-sealed so only that one thing is wrong.
        let reseal = |f: &dyn Fn(&mut [u8])| {
            let mut p = [0u8; 16];
            p[..n].copy_from_slice(ok);
            f(&mut p[..n]);
            ccsds::seal(&mut p, n);
            decode_tc(&p[..n], DEFAULT_TC_APID)
        };
        assert_eq!(
            reseal(&|p| p[6] = 0x7F),
            Err(TcError::UnknownCode { code: 0x7F })
        );
        assert_eq!(
            reseal(&|p| p[8] = 9),
            Err(TcError::BadArgument { command: "SetMode" })
        );
        assert_eq!(
            reseal(&|p| p[0] &= !0x10),
            Err(TcError::BadHeader {
                field: "packet type",
                found: 0,
                expected: 1
            })
        );
        assert_eq!(
            reseal(&|p| p[7] = 1),
            Err(TcError::BadHeader {
                field: "reserved byte",
                found: 1,
                expected: 0
            })
        );
        // A known code with the wrong argument length.
        assert_eq!(
            reseal(&|p| p[6] = Noop::CODE),
            Err(TcError::BadLength {
                expected: 0,
                found: 1
            })
        );
    }

    #[test]
    fn argument_validation() {
        let bad = |c: Telecommand| c.validate() == Err(TcError::BadArgument { command: c.name() });
        assert!(bad(SetSensitivity {
            sensor: u8::try_from(MAX_SENSORS).unwrap(),
            level: 1
        }
        .into()));
        assert!(bad(SetSensitivity {
            sensor: 0,
            level: 5
        }
        .into()));
        let mut s = schedule();
        s.frequency_id[1] = 0; // duplicate
        assert!(bad(s.into()));
        let mut s = schedule();
        s.frequency_id[3] = 4; // used slot beyond count
        assert!(bad(s.into()));
        let mut s = schedule();
        s.frequency_id[0] = 40; // not in Table XXV
        assert!(bad(s.into()));
        let mut s = schedule();
        s.count = 1;
        assert!(bad(s.into()));
        let mut s = schedule();
        s.division = 1; // frequency division needs slot 0
        assert!(bad(s.into()));
        s.slot_us = 0;
        assert_eq!(Telecommand::from(s).validate(), Ok(()));
        assert!(bad(SetTelemetryRate {
            apid: 0x7FF,
            period_cycles: 1
        }
        .into()));
        assert!(bad(SetMode { mode: 200 }.into()));
        assert!(bad(CalUploadBegin {
            table_len: 401,
            table_crc32: 0,
            chunk_count: 2
        }
        .into()));
        assert!(bad(CalUploadBegin {
            table_len: 0,
            table_crc32: 0,
            chunk_count: 0
        }
        .into()));
        let mut data = [0u8; CAL_CHUNK_LEN];
        data[10] = 1;
        assert!(bad(CalUploadChunk {
            chunk_index: 0,
            chunk_len: 10,
            data
        }
        .into()));
        assert!(bad(CalUploadChunk {
            chunk_index: 0,
            chunk_len: 0,
            data: [0; CAL_CHUNK_LEN]
        }
        .into()));
    }

    #[test]
    fn acks_carry_the_reason() {
        let (b, n) = packet(SetMode { mode: 2 }.into());
        let r = decode_tc(&b[..n], 0x081);
        let ack = CommandAck::for_decode(5, &b[..n], &r);
        assert_eq!(
            (ack.tc_seq, ack.command, ack.status, ack.reason),
            (7, 6, 1, NackReason::WrongApid.code())
        );
        let r = decode_tc(&b[..n], DEFAULT_TC_APID);
        let ack = CommandAck::for_decode(5, &b[..n], &r);
        assert_eq!((ack.status, ack.reason), (0, 0));
        for (i, r) in NackReason::ALL.iter().enumerate() {
            assert_eq!(NackReason::from_code(u8::try_from(i).unwrap()), Some(*r));
        }
        assert_eq!(NackReason::from_code(14), None);
    }
}

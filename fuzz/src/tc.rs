//! Telecommands built from fuzzer choices: valid commands of every kind (values inside
//! the ranges `Telecommand::validate` accepts), raw argument blocks, and packets damaged
//! after framing, with the CRC recomputed or not.

use arbitrary::{Arbitrary, Result, Unstructured};
use telemetry::catalog::{CAL_CHUNK_LEN, CATALOG, MAX_BEACONS, MAX_SENSORS};
use telemetry::ccsds::{
    PacketType, PrimaryHeader, CRC16, PRIMARY_HEADER_LEN, SEQ_FLAGS_UNSEGMENTED,
};
use telemetry::codes::Mode;
use telemetry::tc::{self, Telecommand, COMMANDS, TC_OVERHEAD, UNUSED_SLOT};
use telemetry::{encode_tc, DEFAULT_TC_APID};

/// A valid command of a fuzzer-chosen kind.
pub fn valid_command(u: &mut Unstructured) -> Result<Telecommand> {
    Ok(match u.choose_index(11)? {
        0 => Telecommand::Noop(tc::Noop {}),
        1 => Telecommand::SetSensitivity(tc::SetSensitivity {
            sensor: u.int_in_range(0..=MAX_SENSORS as u8 - 1)?,
            level: u.int_in_range(0..=4)?,
        }),
        2 => Telecommand::SetBeaconSchedule(schedule(u)?),
        3 => Telecommand::SetTelemetryRate(tc::SetTelemetryRate {
            apid: u.choose(CATALOG)?.apid,
            period_cycles: u.arbitrary()?,
        }),
        4 => Telecommand::ResetFilter(tc::ResetFilter {}),
        5 => {
            let modes: Vec<u8> = (0..=u8::MAX)
                .filter(|c| Mode::from_code(*c).is_some())
                .collect();
            Telecommand::SetMode(tc::SetMode {
                mode: *u.choose(&modes)?,
            })
        }
        6 => {
            let table_len: u32 = u.int_in_range(1..=4000)?;
            Telecommand::CalUploadBegin(tc::CalUploadBegin {
                table_len,
                table_crc32: u.arbitrary()?,
                chunk_count: table_len.div_ceil(CAL_CHUNK_LEN as u32) as u16,
            })
        }
        7 => {
            let chunk_len: u8 = u.int_in_range(1..=CAL_CHUNK_LEN as u8)?;
            let mut data = [0u8; CAL_CHUNK_LEN];
            u.fill_buffer(&mut data[..usize::from(chunk_len)])?;
            Telecommand::CalUploadChunk(tc::CalUploadChunk {
                chunk_index: u.int_in_range(0..=20)?,
                chunk_len,
                data,
            })
        }
        8 => Telecommand::CalUploadCommit(tc::CalUploadCommit {}),
        9 => Telecommand::CalUploadAbort(tc::CalUploadAbort {}),
        _ => Telecommand::RequestCalDump(tc::RequestCalDump {}),
    })
}

fn schedule(u: &mut Unstructured) -> Result<tc::SetBeaconSchedule> {
    let count: u8 = u.int_in_range(2..=MAX_BEACONS as u8)?;
    let mut frequency_id = [UNUSED_SLOT; MAX_BEACONS];
    let mut next = u.int_in_range(0..=39u8)?;
    for slot in frequency_id.iter_mut().take(usize::from(count)) {
        *slot = next % 40;
        next = next.wrapping_add(u.int_in_range(1..=7)?);
    }
    let division = u.int_in_range(0..=1)?;
    Ok(tc::SetBeaconSchedule {
        slot_us: if division == 0 {
            u.int_in_range(1..=1_000_000)?
        } else {
            0
        },
        division,
        count,
        frequency_id,
    })
}

/// How a framed packet is damaged before it is sent.
#[derive(Arbitrary, Debug, Clone, Copy)]
pub enum Damage {
    /// Sent as built.
    None,
    /// One byte changed, the CRC left stale (the CRC check must catch it).
    Flip {
        /// Byte position (modulo the length).
        at: u16,
        /// XOR mask (made non-zero).
        xor: u8,
    },
    /// One byte changed and the CRC recomputed, so the header, APID, length and argument
    /// checks behind the CRC are exercised.
    FlipResealed {
        /// Byte position (modulo the length less the CRC).
        at: u16,
        /// XOR mask (made non-zero).
        xor: u8,
    },
    /// The last bytes cut off.
    Truncate {
        /// Bytes removed (at least one).
        by: u8,
    },
}

/// A telecommand packet to send: a valid command, or a raw argument block for any code.
#[derive(Debug, Clone)]
pub struct TcSpec {
    /// The bytes on the wire.
    pub packet: Vec<u8>,
    /// The command it was built from when that command was valid and the packet undamaged:
    /// then the flight decoder must accept it and re-encode it to the same bytes.
    pub intact: Option<Telecommand>,
}

impl<'a> Arbitrary<'a> for TcSpec {
    fn arbitrary(u: &mut Unstructured<'a>) -> Result<Self> {
        let seq = u.int_in_range(0..=0x3FFF)?;
        let apid = if u.ratio(1, 16)? {
            u.int_in_range(0..=0x7FF)?
        } else {
            DEFAULT_TC_APID
        };
        let (mut packet, cmd) = if u.ratio(3, 4)? {
            let cmd = valid_command(u)?;
            let mut buf = [0u8; tc::MAX_TC_PACKET_LEN];
            let n = encode_tc(&cmd, apid, seq, &mut buf)
                .map_err(|_| arbitrary::Error::IncorrectFormat)?;
            (buf[..n].to_vec(), Some(cmd))
        } else {
            let def = u.choose(COMMANDS)?;
            let mut args = vec![0u8; def.wire_len];
            u.fill_buffer(&mut args)?;
            (raw_packet(def.code, &args, apid, seq), None)
        };
        let damage: Damage = u.arbitrary()?;
        let damaged = apply(&mut packet, damage);
        let intact = cmd.filter(|_| !damaged && apid == DEFAULT_TC_APID);
        Ok(Self { packet, intact })
    }
}

/// A TC packet with any code and argument bytes, header and CRC computed here.
pub fn raw_packet(code: u8, args: &[u8], apid: u16, seq: u16) -> Vec<u8> {
    let len = TC_OVERHEAD + args.len();
    let header = PrimaryHeader {
        version: 0,
        packet_type: PacketType::Tc,
        secondary_header: true,
        apid,
        seq_flags: SEQ_FLAGS_UNSEGMENTED,
        seq_count: seq,
        data_len: (len - PRIMARY_HEADER_LEN - 1) as u16,
    };
    let mut p = header.to_bytes().to_vec();
    p.extend_from_slice(&[code, 0]);
    p.extend_from_slice(args);
    reseal(&mut p);
    p
}

/// Rewrites the CRC-16 in the last two bytes.
pub fn reseal(p: &mut [u8]) {
    if let Some(n) = p.len().checked_sub(2) {
        let crc = CRC16.checksum(&p[..n]).to_be_bytes();
        p[n..].copy_from_slice(&crc);
    }
}

/// Damages a packet; returns whether it changed.
pub fn apply(p: &mut Vec<u8>, d: Damage) -> bool {
    match d {
        Damage::None => false,
        Damage::Flip { at, xor } => {
            let i = usize::from(at) % p.len().max(1);
            if let Some(b) = p.get_mut(i) {
                *b ^= xor | 1;
            }
            true
        }
        Damage::FlipResealed { at, xor } => {
            let i = usize::from(at) % p.len().saturating_sub(2).max(1);
            if let Some(b) = p.get_mut(i) {
                *b ^= xor | 1;
            }
            reseal(p);
            true
        }
        Damage::Truncate { by } => {
            let n = p.len().saturating_sub(usize::from(by).max(1));
            p.truncate(n);
            true
        }
    }
}

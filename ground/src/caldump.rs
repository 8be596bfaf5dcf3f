//! Calibration tables rebuilt from `CalibrationDump` telemetry (`ground calibrate
//! from-dump`): the chunks of each dump are put back together and checked, so the table a
//! unit flies with can be compared with, or re-uploaded as, a `.cal` file.
//!
//! Fields are read by name through the catalog's descriptors, not the message struct, so
//! the code reads both today's packets and packets with a `sensor` field (which flight is
//! to add at the end of the payload): with it, dumps are told apart by sensor; without it,
//! by the unit id inside each table.

use std::collections::BTreeMap;

use calibration_fit::table_file::{self, UnitTableFile};
use telemetry::wire::{read_element, Value};
use telemetry::{Framing, MessageDef};

use crate::decode::{decode_all, Item};

/// One dump: the table bytes as far as they arrived.
#[derive(Clone, Debug, PartialEq)]
pub struct Dump {
    /// The sensor the dump is of, when the packets say.
    pub sensor: Option<u64>,
    /// Time of the first chunk, s.
    pub time_s: f64,
    /// Announced table length.
    pub table_len: usize,
    /// Announced CRC-32.
    pub table_crc32: u32,
    /// Chunks in the dump.
    pub chunk_count: usize,
    /// The chunks received, by index.
    chunks: BTreeMap<usize, Vec<u8>>,
}

/// Why a dump cannot be turned into a table.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DumpError {
    /// Chunks are missing.
    #[error("{missing} of {count} chunks missing")]
    Incomplete {
        /// Chunks missing.
        missing: usize,
        /// Chunks announced.
        count: usize,
    },
    /// The bytes do not add up to the announced length.
    #[error("{got} bytes where the dump announced {announced}")]
    Length {
        /// Bytes reassembled.
        got: usize,
        /// Bytes announced.
        announced: usize,
    },
    /// The CRC-32 does not match.
    #[error("CRC-32 0x{computed:08X} where the dump announced 0x{announced:08X}")]
    Crc {
        /// Of the bytes.
        computed: u32,
        /// In the packets.
        announced: u32,
    },
    /// The bytes are not a unit table file.
    #[error("not a unit table: {0}")]
    Table(String),
}

impl Dump {
    /// The table: every chunk present, the length and CRC-32 as announced, and a valid unit
    /// table file. The announced CRC may be either that of the whole table (what flight
    /// sends today: for a valid file that is the constant CRC-32 residue) or that of the
    /// table without its trailing CRC (the file's own CRC, which identifies the table).
    pub fn table(&self) -> Result<(Vec<u8>, UnitTableFile), DumpError> {
        let missing = (0..self.chunk_count)
            .filter(|i| !self.chunks.contains_key(i))
            .count();
        if missing > 0 {
            return Err(DumpError::Incomplete {
                missing,
                count: self.chunk_count,
            });
        }
        let bytes: Vec<u8> = self.chunks.values().flatten().copied().collect();
        if bytes.len() != self.table_len {
            return Err(DumpError::Length {
                got: bytes.len(),
                announced: self.table_len,
            });
        }
        // The identifier the flight side sends (the CRC-32 without the table's own CRC), or
        // the whole-table CRC-32 that builds before it sent.
        let whole = table_file::CRC32.checksum(&bytes);
        let identifier = telemetry::calibration::table_identifier(&bytes);
        if whole != self.table_crc32 && identifier != self.table_crc32 {
            return Err(DumpError::Crc {
                computed: whole,
                announced: self.table_crc32,
            });
        }
        let file = table_file::decode(&bytes).map_err(|e| DumpError::Table(e.to_string()))?;
        Ok((bytes, file))
    }
}

/// A named unsigned field of a packet.
fn field(def: &MessageDef, payload: &[u8], name: &str, elem: usize) -> Option<u64> {
    let i = def.fields.iter().position(|f| f.name == name)?;
    match read_element(def.fields, payload, i, elem)? {
        Value::U(v) => Some(v),
        _ => None,
    }
}

/// One chunk as read from a packet.
struct Chunk {
    sensor: Option<u64>,
    table_len: usize,
    table_crc32: u32,
    index: usize,
    count: usize,
    data: Vec<u8>,
}

fn chunk(def: &MessageDef, payload: &[u8]) -> Option<Chunk> {
    let len = field(def, payload, "chunk_len", 0)? as usize;
    let data = (0..len)
        .map(|e| field(def, payload, "data", e).map(|b| b as u8))
        .collect::<Option<Vec<u8>>>()?;
    Some(Chunk {
        sensor: field(def, payload, "sensor", 0),
        table_len: usize::try_from(field(def, payload, "table_len", 0)?).ok()?,
        table_crc32: u32::try_from(field(def, payload, "table_crc32", 0)?).ok()?,
        index: field(def, payload, "chunk_index", 0)? as usize,
        count: field(def, payload, "chunk_count", 0)? as usize,
        data,
    })
}

/// The dumps in a telemetry stream, in order. A dump starts at chunk 0, or wherever the
/// sensor, length, CRC or chunk count changes; a chunk index seen already in the open dump
/// also starts a new one (the next dump of the same table).
pub fn collect_dumps(framing: Framing, data: &[u8]) -> Vec<Dump> {
    let mut dumps: Vec<Dump> = Vec::new();
    decode_all(framing, None, data, &mut |d| {
        let Item::Tm {
            def,
            time_s,
            payload,
            ..
        } = d.item
        else {
            return;
        };
        if def.name != "CalibrationDump" {
            return;
        }
        let Some(c) = chunk(def, payload) else { return };
        let continues = dumps.last().is_some_and(|last| {
            c.index != 0
                && last.sensor == c.sensor
                && last.table_len == c.table_len
                && last.table_crc32 == c.table_crc32
                && last.chunk_count == c.count
                && !last.chunks.contains_key(&c.index)
        });
        if !continues {
            dumps.push(Dump {
                sensor: c.sensor,
                time_s,
                table_len: c.table_len,
                table_crc32: c.table_crc32,
                chunk_count: c.count,
                chunks: BTreeMap::new(),
            });
        }
        if let Some(last) = dumps.last_mut() {
            last.chunks.insert(c.index, c.data);
        }
    });
    dumps
}

#[cfg(test)]
mod tests {
    use super::*;
    use telemetry::{CcsdsFramer, Cuc, TmMessage, MAX_PACKET_LEN};

    fn table(id: u32) -> Vec<u8> {
        let f = UnitTableFile::unfitted(id, northstar_model::UnitCalibration::appendix_b());
        let mut buf = [0u8; table_file::MAX_FILE_LEN];
        let n = table_file::encode(&f, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    fn stream(tables: &[Vec<u8>], skip: Option<(usize, usize)>) -> Vec<u8> {
        let mut f = CcsdsFramer::new();
        let mut s = Vec::new();
        let mut b = [0u8; MAX_PACKET_LEN];
        for (k, t) in tables.iter().enumerate() {
            for (i, c) in telemetry::calibration::dump_chunks(t, k as u8, k as u64).enumerate() {
                if skip == Some((k, i)) {
                    continue;
                }
                let n = f
                    .frame_tm(&TmMessage::from(c), Cuc::from_us(k as u64), &mut b)
                    .unwrap();
                s.extend_from_slice(&b[..n]);
            }
        }
        s
    }

    #[test]
    fn dumps_of_two_units_rebuild_both_tables_exactly() {
        let (t0, t1) = (table(0), table(1));
        let dumps = collect_dumps(Framing::Ccsds, &stream(&[t0.clone(), t1.clone()], None));
        assert_eq!(dumps.len(), 2);
        let (b0, f0) = dumps[0].table().unwrap();
        let (b1, f1) = dumps[1].table().unwrap();
        assert_eq!((b0, f0.unit_id), (t0, 0));
        assert_eq!((b1, f1.unit_id), (t1, 1));
        // The flight side tags each dump with its sensor.
        assert_eq!((dumps[0].sensor, dumps[1].sensor), (Some(0), Some(1)));
    }

    #[test]
    fn a_missing_chunk_or_a_wrong_crc_is_reported() {
        let t = table(3);
        let dumps = collect_dumps(
            Framing::Ccsds,
            &stream(std::slice::from_ref(&t), Some((0, 2))),
        );
        assert!(matches!(
            dumps[0].table(),
            Err(DumpError::Incomplete { missing: 1, .. })
        ));
        let mut d =
            collect_dumps(Framing::Ccsds, &stream(std::slice::from_ref(&t), None)).remove(0);
        d.table_crc32 ^= 1;
        assert!(matches!(d.table(), Err(DumpError::Crc { .. })));
        // The CRC of the table without its own CRC (what identifies a table) is accepted.
        d.table_crc32 = table_file::CRC32.checksum(&t[..t.len() - table_file::CRC_LEN]);
        assert_eq!(d.table().unwrap().0, t);
    }
}

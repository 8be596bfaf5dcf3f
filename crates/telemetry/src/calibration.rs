//! Calibration table transfer: the chunked upload state machine and the dump chunker.
//!
//! The table is opaque bytes here (the consumer decides whether they parse as a table). An
//! upload is `CalUploadBegin` (length, CRC-32/ISO-HDLC of the whole table, chunk count),
//! chunks in any order (each protected by its packet's CRC-16; a resent chunk must be
//! identical), then `CalUploadCommit`, which hands the bytes on only when every chunk is there
//! and the whole-table CRC matches. Nothing is applied before that, so a bad upload changes
//! nothing: the active table lives with the consumer, and this buffer is only staging.

use crate::catalog::{CalibrationDump, CAL_CHUNK_LEN};
use crate::tc::{CalUploadBegin, CalUploadChunk, NackReason};

/// The whole-table check: CRC-32/ISO-HDLC (the zlib/Ethernet CRC-32).
pub static TABLE_CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Bytes of a table's trailing CRC, left out of its identifier.
const TRAILER_LEN: usize = 4;

/// The identifier of a table (`table_crc32` of an upload and a dump): the CRC-32/ISO-HDLC of
/// the table without its last 4 bytes. A unit table file ends in the CRC-32 of what precedes
/// it, so this is the file's own stored CRC and tells tables apart; the CRC-32 over the whole
/// file would be the same constant residue for every valid file. A corrupted trailer is not
/// caught here but by the table file's own CRC check at commit (`TableRejected`).
pub fn table_identifier(table: &[u8]) -> u32 {
    let table = table.get(..MAX_TABLE_LEN).unwrap_or(table);
    let body = table
        .len()
        .checked_sub(TRAILER_LEN)
        .and_then(|n| table.get(..n))
        .unwrap_or(table);
    TABLE_CRC32.checksum(body)
}

/// Chunks the received-set bitmap can track.
pub const MAX_CHUNKS: usize = 64 * BITMAP_WORDS;
const BITMAP_WORDS: usize = 8;

/// Why an upload step was refused. Each refusal leaves the upload as it was, except that a
/// commit whose CRC fails ends the upload (its bytes are known bad).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CalError {
    /// A chunk or commit with no upload open, or a begin while one is open.
    #[error("calibration upload {step} refused: {}", if *.open { "an upload is already open" } else { "no upload is open" })]
    BadState {
        /// The step refused: "begin", "chunk" or "commit".
        step: &'static str,
        /// Whether an upload was open.
        open: bool,
    },
    /// The announced table is longer than this buffer.
    #[error("announced calibration table of {len} bytes is longer than the {max} bytes the upload buffer holds")]
    TooLarge {
        /// The announced length, bytes.
        len: u32,
        /// The buffer's length, bytes.
        max: usize,
    },
    /// The begin's chunk count does not match its table length (or the length is zero).
    #[error("calibration upload of {table_len} bytes announces {chunk_count} chunks; {CAL_CHUNK_LEN}-byte chunks need {expected}")]
    BadChunkCount {
        /// The announced length, bytes.
        table_len: u32,
        /// The announced chunk count.
        chunk_count: u16,
        /// The chunk count the length needs (0 refuses an empty table).
        expected: u64,
    },
    /// Chunk index out of range, wrong chunk length, or a resend that differs.
    #[error("calibration chunk {index} refused: {problem}")]
    BadChunk {
        /// The chunk's index.
        index: u16,
        /// What is wrong with it.
        problem: ChunkProblem,
    },
    /// Commit before every chunk arrived.
    #[error("calibration commit with {received} of {expected} chunks received")]
    Incomplete {
        /// Distinct chunks received.
        received: u16,
        /// Chunks announced.
        expected: u16,
    },
    /// Commit with every chunk, but the whole-table CRC does not match.
    #[error("calibration table CRC-32 {computed:#010x}, the upload announced {announced:#010x}")]
    TableCrc {
        /// The CRC-32 of the bytes received.
        computed: u32,
        /// The CRC-32 the begin announced.
        announced: u32,
    },
}

/// What is wrong with a refused chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ChunkProblem {
    /// The index is at or beyond the announced chunk count.
    #[error("index beyond the {chunk_count} chunks announced")]
    IndexOutOfRange {
        /// Chunks announced.
        chunk_count: u16,
    },
    /// The chunk's length is not the one its index implies.
    #[error("{found} bytes where this chunk has {expected}")]
    Length {
        /// Bytes the chunk claims.
        found: u8,
        /// Bytes the chunk has at its index.
        expected: usize,
    },
    /// A resend that differs from the chunk already received.
    #[error("a resend that differs from the chunk already received")]
    ResendDiffers,
}

impl From<CalError> for NackReason {
    fn from(e: CalError) -> Self {
        match e {
            CalError::BadState { .. } => NackReason::BadState,
            CalError::TooLarge { .. } => NackReason::TooLarge,
            CalError::BadChunkCount { .. } | CalError::BadChunk { .. } => NackReason::BadChunk,
            CalError::Incomplete { .. } => NackReason::Incomplete,
            CalError::TableCrc { .. } => NackReason::TableCrc,
        }
    }
}

/// Where an upload stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UploadState {
    /// No upload open.
    Idle,
    /// Chunks being received.
    Receiving {
        /// Announced table length.
        table_len: u32,
        /// Announced CRC-32.
        table_crc32: u32,
        /// Announced chunk count.
        chunk_count: u16,
        /// Distinct chunks received so far.
        received: u16,
    },
}

/// Staging buffer for a table of at most `MAX_LEN` bytes (bounded at compile time).
#[derive(Clone, Debug)]
pub struct CalibrationUpload<const MAX_LEN: usize> {
    buf: [u8; MAX_LEN],
    have: [u64; BITMAP_WORDS],
    state: UploadState,
}

impl<const MAX_LEN: usize> Default for CalibrationUpload<MAX_LEN> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const MAX_LEN: usize> CalibrationUpload<MAX_LEN> {
    /// An idle upload.
    pub const fn new() -> Self {
        const {
            assert!(
                MAX_LEN > 0 && MAX_LEN <= MAX_CHUNKS * CAL_CHUNK_LEN,
                "table bound out of range"
            )
        };
        Self {
            buf: [0; MAX_LEN],
            have: [0; BITMAP_WORDS],
            state: UploadState::Idle,
        }
    }

    /// Where the upload stands.
    pub fn state(&self) -> UploadState {
        self.state
    }

    /// Opens an upload. The arguments were already range-checked by `decode_tc`.
    pub fn begin(&mut self, b: &CalUploadBegin) -> Result<(), CalError> {
        if self.state != UploadState::Idle {
            return Err(CalError::BadState {
                step: "begin",
                open: true,
            });
        }
        if usize::try_from(b.table_len).map_or(true, |len| len > MAX_LEN) {
            return Err(CalError::TooLarge {
                len: b.table_len,
                max: MAX_LEN,
            });
        }
        let expected = u64::from(b.table_len).div_ceil(CAL_CHUNK_LEN_U64);
        if b.table_len == 0 || u64::from(b.chunk_count) != expected {
            return Err(CalError::BadChunkCount {
                table_len: b.table_len,
                chunk_count: b.chunk_count,
                expected,
            });
        }
        self.have = [0; BITMAP_WORDS];
        self.buf = [0; MAX_LEN];
        self.state = UploadState::Receiving {
            table_len: b.table_len,
            table_crc32: b.table_crc32,
            chunk_count: b.chunk_count,
            received: 0,
        };
        Ok(())
    }

    /// Stores one chunk.
    pub fn chunk(&mut self, c: &CalUploadChunk) -> Result<(), CalError> {
        let UploadState::Receiving {
            table_len,
            chunk_count,
            ref mut received,
            ..
        } = self.state
        else {
            return Err(CalError::BadState {
                step: "chunk",
                open: false,
            });
        };
        let bad = |problem| CalError::BadChunk {
            index: c.chunk_index,
            problem,
        };
        let i = usize::from(c.chunk_index);
        if i >= usize::from(chunk_count) {
            return Err(bad(ChunkProblem::IndexOutOfRange { chunk_count }));
        }
        let start = i * CAL_CHUNK_LEN;
        let expected = usize::try_from(table_len)
            .unwrap_or(usize::MAX)
            .saturating_sub(start)
            .min(CAL_CHUNK_LEN);
        let n = usize::from(c.chunk_len);
        let wrong_length = bad(ChunkProblem::Length {
            found: c.chunk_len,
            expected,
        });
        let data = c.data.get(..n).ok_or(wrong_length)?;
        let slot = self.buf.get_mut(start..start + n).ok_or(wrong_length)?;
        if n != expected {
            return Err(wrong_length);
        }
        // i < chunk_count <= MAX_CHUNKS (begin bounds the table), so the word is there.
        let (word, bit) = (i / 64, 1u64 << (i % 64));
        let have = self
            .have
            .get_mut(word)
            .ok_or(bad(ChunkProblem::IndexOutOfRange { chunk_count }))?;
        if *have & bit != 0 {
            return if slot == data {
                Ok(())
            } else {
                Err(bad(ChunkProblem::ResendDiffers))
            };
        }
        slot.copy_from_slice(data);
        *have |= bit;
        *received += 1;
        Ok(())
    }

    /// Validates the upload; on success the upload closes and the whole table is returned for
    /// the consumer to parse and swap in atomically.
    pub fn commit(&mut self) -> Result<&[u8], CalError> {
        let UploadState::Receiving {
            table_len,
            table_crc32,
            chunk_count,
            received,
        } = self.state
        else {
            return Err(CalError::BadState {
                step: "commit",
                open: false,
            });
        };
        if received != chunk_count {
            return Err(CalError::Incomplete {
                received,
                expected: chunk_count,
            });
        }
        self.state = UploadState::Idle;
        // begin refused any length beyond the buffer, so the whole prefix is there.
        let len = usize::try_from(table_len).unwrap_or(MAX_LEN).min(MAX_LEN);
        let table = self.buf.get(..len).unwrap_or(&self.buf);
        let computed = table_identifier(table);
        if computed != table_crc32 {
            return Err(CalError::TableCrc {
                computed,
                announced: table_crc32,
            });
        }
        Ok(table)
    }

    /// Discards an upload in progress.
    pub fn abort(&mut self) {
        self.state = UploadState::Idle;
    }
}

/// Longest table the transfer carries: [`MAX_CHUNKS`] chunks, the most a receiver tracks.
/// [`dump_chunks`] and [`upload_chunks`] send a longer table's first `MAX_TABLE_LEN` bytes
/// only (no flight or ground table comes near it: a table file is at most about 2 kB).
pub const MAX_TABLE_LEN: usize = MAX_CHUNKS * CAL_CHUNK_LEN;

/// [`CAL_CHUNK_LEN`] for the upload-size arithmetic (a widening cast: 200 fits any width).
pub(crate) const CAL_CHUNK_LEN_U64: u64 = CAL_CHUNK_LEN as u64;

/// One chunk's wire fields: its index, its length and its bytes zero-padded to
/// [`CAL_CHUNK_LEN`].
struct WireChunk {
    index: u16,
    len: u8,
    data: [u8; CAL_CHUNK_LEN],
}

/// The table's length, chunk count and chunks with their wire fields, the table cut to
/// [`MAX_TABLE_LEN`]. Every count then fits its field (12 800 bytes, 64 chunks, 200 bytes
/// per chunk), so the saturating conversions below never saturate.
fn wire_chunks(table: &[u8]) -> (u32, u16, impl Iterator<Item = WireChunk> + '_) {
    let table = table.get(..MAX_TABLE_LEN).unwrap_or(table);
    let len = u32::try_from(table.len()).unwrap_or(u32::MAX);
    let count = u16::try_from(table.len().div_ceil(CAL_CHUNK_LEN)).unwrap_or(u16::MAX);
    let chunks = (0..=u16::MAX)
        .zip(table.chunks(CAL_CHUNK_LEN))
        .map(|(index, c)| {
            let mut data = [0u8; CAL_CHUNK_LEN];
            for (dst, src) in data.iter_mut().zip(c) {
                *dst = *src;
            }
            WireChunk {
                index,
                len: u8::try_from(c.len()).unwrap_or(u8::MAX),
                data,
            }
        });
    (len, count, chunks)
}

/// The chunks of `sensor`'s table dump, as `CalibrationDump` messages stamped `time_us`.
pub fn dump_chunks(
    table: &[u8],
    sensor: u8,
    time_us: u64,
) -> impl Iterator<Item = CalibrationDump> + '_ {
    let crc = table_identifier(table);
    let (table_len, count, chunks) = wire_chunks(table);
    chunks.map(move |c| CalibrationDump {
        time_us,
        table_len,
        table_crc32: crc,
        chunk_index: c.index,
        chunk_count: count,
        chunk_len: c.len,
        data: c.data,
        sensor,
    })
}

/// The chunks of an upload of `table`: the begin command and each chunk command.
pub fn upload_chunks(table: &[u8]) -> (CalUploadBegin, impl Iterator<Item = CalUploadChunk> + '_) {
    let (table_len, chunk_count, chunks) = wire_chunks(table);
    let begin = CalUploadBegin {
        table_len,
        table_crc32: table_identifier(table),
        chunk_count,
    };
    let chunks = chunks.map(|c| CalUploadChunk {
        chunk_index: c.index,
        chunk_len: c.len,
        data: c.data,
    });
    (begin, chunks)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(n: usize) -> [u8; 1000] {
        let mut t = [0u8; 1000];
        for (i, b) in t.iter_mut().enumerate().take(n) {
            *b = u8::try_from((i * 7 + 3) % 256).unwrap();
        }
        t
    }

    #[test]
    fn out_of_order_upload_with_resends_commits_the_exact_table() {
        let t = table(450);
        let t = &t[..450];
        let mut up = CalibrationUpload::<1000>::new();
        let (begin, chunks) = upload_chunks(t);
        assert_eq!(begin.chunk_count, 3);
        let chunks: [CalUploadChunk; 3] = {
            let mut it = chunks;
            [it.next().unwrap(), it.next().unwrap(), it.next().unwrap()]
        };
        up.begin(&begin).unwrap();
        assert_eq!(
            up.commit(),
            Err(CalError::Incomplete {
                received: 0,
                expected: 3
            })
        );
        up.chunk(&chunks[2]).unwrap();
        up.chunk(&chunks[0]).unwrap();
        up.chunk(&chunks[0]).unwrap(); // identical resend is fine
        assert_eq!(
            up.commit(),
            Err(CalError::Incomplete {
                received: 2,
                expected: 3
            })
        );
        up.chunk(&chunks[1]).unwrap();
        assert_eq!(up.commit(), Ok(t));
        assert_eq!(up.state(), UploadState::Idle);
    }

    #[test]
    fn bad_uploads_never_commit() {
        let t = table(450);
        let t = &t[..450];
        let (mut begin, chunks) = upload_chunks(t);
        let chunks: [CalUploadChunk; 3] = {
            let mut it = chunks;
            [it.next().unwrap(), it.next().unwrap(), it.next().unwrap()]
        };
        let mut up = CalibrationUpload::<1000>::new();
        assert_eq!(
            up.chunk(&chunks[0]),
            Err(CalError::BadState {
                step: "chunk",
                open: false
            })
        );
        assert_eq!(
            up.commit(),
            Err(CalError::BadState {
                step: "commit",
                open: false
            })
        );
        // Too large for the buffer.
        let mut small = CalibrationUpload::<400>::new();
        assert_eq!(
            small.begin(&begin),
            Err(CalError::TooLarge { len: 450, max: 400 })
        );
        // A wrong CRC is caught at commit and the upload ends.
        begin.table_crc32 ^= 1;
        up.begin(&begin).unwrap();
        assert_eq!(
            up.begin(&begin),
            Err(CalError::BadState {
                step: "begin",
                open: true
            })
        );
        for c in &chunks {
            up.chunk(c).unwrap();
        }
        assert_eq!(
            up.commit(),
            Err(CalError::TableCrc {
                computed: begin.table_crc32 ^ 1,
                announced: begin.table_crc32
            })
        );
        assert_eq!(up.state(), UploadState::Idle);
        // A conflicting resend, a short middle chunk, an index past the end.
        begin.table_crc32 ^= 1;
        up.begin(&begin).unwrap();
        up.chunk(&chunks[0]).unwrap();
        let mut other = chunks[0];
        other.data[5] ^= 0xFF;
        assert_eq!(
            up.chunk(&other),
            Err(CalError::BadChunk {
                index: 0,
                problem: ChunkProblem::ResendDiffers
            })
        );
        let mut short = chunks[1];
        short.chunk_len = 10;
        assert_eq!(
            up.chunk(&short),
            Err(CalError::BadChunk {
                index: 1,
                problem: ChunkProblem::Length {
                    found: 10,
                    expected: 200
                }
            })
        );
        let mut past = chunks[2];
        past.chunk_index = 3;
        assert_eq!(
            up.chunk(&past),
            Err(CalError::BadChunk {
                index: 3,
                problem: ChunkProblem::IndexOutOfRange { chunk_count: 3 }
            })
        );
        up.abort();
        assert_eq!(up.state(), UploadState::Idle);
    }

    #[test]
    fn dump_chunks_reassemble_and_carry_the_crc() {
        let t = table(401);
        let t = &t[..401];
        let mut out = [0u8; 401];
        let mut n = 0;
        for d in dump_chunks(t, 1, 9) {
            assert_eq!((d.table_len, d.chunk_count, d.sensor), (401, 3, 1));
            assert_eq!(d.table_crc32, TABLE_CRC32.checksum(&t[..397]));
            let s = d.chunk_index as usize * CAL_CHUNK_LEN;
            out[s..s + d.chunk_len as usize].copy_from_slice(&d.data[..d.chunk_len as usize]);
            n += 1;
        }
        assert_eq!(n, 3);
        assert_eq!(&out[..], t);
        // The standard CRC-32 check value.
        assert_eq!(TABLE_CRC32.checksum(b"123456789"), 0xCBF43926);
    }
}

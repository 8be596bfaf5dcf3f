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

/// Chunks the received-set bitmap can track.
pub const MAX_CHUNKS: usize = 64 * BITMAP_WORDS;
const BITMAP_WORDS: usize = 8;

/// Why an upload step was refused. Each refusal leaves the upload as it was, except that a
/// commit whose CRC fails ends the upload (its bytes are known bad).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CalError {
    /// A chunk or commit with no upload open, or a begin while one is open.
    BadState,
    /// The announced table is longer than this buffer.
    TooLarge,
    /// Chunk index out of range, wrong chunk length, or a resend that differs.
    BadChunk,
    /// Commit before every chunk arrived.
    Incomplete,
    /// Commit with every chunk, but the whole-table CRC does not match.
    TableCrc,
}

impl From<CalError> for NackReason {
    fn from(e: CalError) -> Self {
        match e {
            CalError::BadState => NackReason::BadState,
            CalError::TooLarge => NackReason::TooLarge,
            CalError::BadChunk => NackReason::BadChunk,
            CalError::Incomplete => NackReason::Incomplete,
            CalError::TableCrc => NackReason::TableCrc,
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
            return Err(CalError::BadState);
        }
        if b.table_len as usize > MAX_LEN {
            return Err(CalError::TooLarge);
        }
        if b.table_len == 0
            || u32::from(b.chunk_count) != b.table_len.div_ceil(CAL_CHUNK_LEN as u32)
        {
            return Err(CalError::BadChunk);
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
            return Err(CalError::BadState);
        };
        let i = c.chunk_index as usize;
        if i >= chunk_count as usize {
            return Err(CalError::BadChunk);
        }
        let start = i * CAL_CHUNK_LEN;
        let expected = (table_len as usize)
            .saturating_sub(start)
            .min(CAL_CHUNK_LEN);
        let n = c.chunk_len as usize;
        let data = c.data.get(..n).ok_or(CalError::BadChunk)?;
        let slot = self
            .buf
            .get_mut(start..start + n)
            .ok_or(CalError::BadChunk)?;
        if n != expected {
            return Err(CalError::BadChunk);
        }
        let (word, bit) = (i / 64, 1u64 << (i % 64));
        if self.have[word] & bit != 0 {
            return if slot == data {
                Ok(())
            } else {
                Err(CalError::BadChunk)
            };
        }
        slot.copy_from_slice(data);
        self.have[word] |= bit;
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
            return Err(CalError::BadState);
        };
        if received != chunk_count {
            return Err(CalError::Incomplete);
        }
        self.state = UploadState::Idle;
        let table = &self.buf[..table_len as usize];
        if TABLE_CRC32.checksum(table) != table_crc32 {
            return Err(CalError::TableCrc);
        }
        Ok(table)
    }

    /// Discards an upload in progress.
    pub fn abort(&mut self) {
        self.state = UploadState::Idle;
    }
}

/// The chunks of a table dump, as `CalibrationDump` messages stamped `time_us`.
pub fn dump_chunks(table: &[u8], time_us: u64) -> impl Iterator<Item = CalibrationDump> + '_ {
    let crc = TABLE_CRC32.checksum(table);
    let count = table.len().div_ceil(CAL_CHUNK_LEN);
    table.chunks(CAL_CHUNK_LEN).enumerate().map(move |(i, c)| {
        let mut data = [0u8; CAL_CHUNK_LEN];
        data[..c.len()].copy_from_slice(c);
        CalibrationDump {
            time_us,
            table_len: table.len() as u32,
            table_crc32: crc,
            chunk_index: i as u16,
            chunk_count: count as u16,
            chunk_len: c.len() as u8,
            data,
        }
    })
}

/// The chunks of an upload of `table`: the begin command and each chunk command.
pub fn upload_chunks(table: &[u8]) -> (CalUploadBegin, impl Iterator<Item = CalUploadChunk> + '_) {
    let begin = CalUploadBegin {
        table_len: table.len() as u32,
        table_crc32: TABLE_CRC32.checksum(table),
        chunk_count: table.len().div_ceil(CAL_CHUNK_LEN) as u16,
    };
    let chunks = table.chunks(CAL_CHUNK_LEN).enumerate().map(|(i, c)| {
        let mut data = [0u8; CAL_CHUNK_LEN];
        data[..c.len()].copy_from_slice(c);
        CalUploadChunk {
            chunk_index: i as u16,
            chunk_len: c.len() as u8,
            data,
        }
    });
    (begin, chunks)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(n: usize) -> [u8; 1000] {
        let mut t = [0u8; 1000];
        for (i, b) in t.iter_mut().enumerate().take(n) {
            *b = (i * 7 + 3) as u8;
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
        assert_eq!(up.commit(), Err(CalError::Incomplete));
        up.chunk(&chunks[2]).unwrap();
        up.chunk(&chunks[0]).unwrap();
        up.chunk(&chunks[0]).unwrap(); // identical resend is fine
        assert_eq!(up.commit(), Err(CalError::Incomplete));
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
        assert_eq!(up.chunk(&chunks[0]), Err(CalError::BadState));
        assert_eq!(up.commit(), Err(CalError::BadState));
        // Too large for the buffer.
        let mut small = CalibrationUpload::<400>::new();
        assert_eq!(small.begin(&begin), Err(CalError::TooLarge));
        // A wrong CRC is caught at commit and the upload ends.
        begin.table_crc32 ^= 1;
        up.begin(&begin).unwrap();
        assert_eq!(up.begin(&begin), Err(CalError::BadState));
        for c in &chunks {
            up.chunk(c).unwrap();
        }
        assert_eq!(up.commit(), Err(CalError::TableCrc));
        assert_eq!(up.state(), UploadState::Idle);
        // A conflicting resend, a short middle chunk, an index past the end.
        begin.table_crc32 ^= 1;
        up.begin(&begin).unwrap();
        up.chunk(&chunks[0]).unwrap();
        let mut other = chunks[0];
        other.data[5] ^= 0xFF;
        assert_eq!(up.chunk(&other), Err(CalError::BadChunk));
        let mut short = chunks[1];
        short.chunk_len = 10;
        assert_eq!(up.chunk(&short), Err(CalError::BadChunk));
        let mut past = chunks[2];
        past.chunk_index = 3;
        assert_eq!(up.chunk(&past), Err(CalError::BadChunk));
        up.abort();
        assert_eq!(up.state(), UploadState::Idle);
    }

    #[test]
    fn dump_chunks_reassemble_and_carry_the_crc() {
        let t = table(401);
        let t = &t[..401];
        let mut out = [0u8; 401];
        let mut n = 0;
        for d in dump_chunks(t, 9) {
            assert_eq!((d.table_len, d.chunk_count), (401, 3));
            assert_eq!(d.table_crc32, TABLE_CRC32.checksum(t));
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

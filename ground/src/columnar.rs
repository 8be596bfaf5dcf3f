//! Analysis-ready decode output: one file per message type, a row per packet, a column per
//! field element (`ground decode FILE --format parquet|wide-csv --out DIR`).
//!
//! - Parquet (`DIR/NavSolution.parquet`, ...): columns `offset` (stream byte offset),
//!   `seq`, `time_s` (packet time: the CUC for CCSDS, `time_us` for MAVLink), then every
//!   element in wire order under its CSV name (`position_m[0]`). Integers keep their width
//!   and signedness as Parquet INTEGER logical types (u32 and u64 are INT64, marked
//!   unsigned for u64), floats are FLOAT/DOUBLE. Row groups of [`ROW_GROUP`] rows,
//!   uncompressed, without dictionaries or statistics (the bytes are mostly distinct
//!   floats; compressing is the reader's choice, and every one of these costs more CPU
//!   than the rest of the decode: docs/telemetry.md). Telecommands go to
//!   `Telecommand.parquet` with their code, command name and verdict only (each command
//!   has its own layout).
//! - Wide CSV (`DIR/NavSolution.csv`, ...): the same rows through [`crate::format`].
//!
//! The decoding thread only collects each row group (the header columns, and the payload
//! bytes back to back); a second thread turns full row groups into columns and writes
//! them, so on two cores decoding and writing overlap. At most [`IN_FLIGHT`] row groups
//! wait between the two, which bounds the memory however long the input.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

use parquet::basic::{LogicalType, Repetition, Type as Physical};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, FloatType, Int32Type, Int64Type};
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterVersion};
use parquet::file::writer::{SerializedColumnWriter, SerializedFileWriter};
use parquet::schema::types::Type;
use telemetry::wire::WireType;
use telemetry::MessageDef;

use crate::decode::{Decoded, Item};
use crate::format::{elements, Element, OutFormat, PacketWriter};

/// Rows per Parquet row group.
pub const ROW_GROUP: usize = 64 * 1024;

/// Full row groups waiting for the writing thread, at most.
pub const IN_FLIGHT: usize = 4;

/// Rows of payload bytes spread into columns at a time (at most 60 KB for the longest
/// message: they stay in cache while each column takes its element from them).
const TILE: usize = 256;

/// One column's values: the columns every row has (offset, sequence count, time,
/// telecommand fields) and one per payload element.
enum Column {
    I32(Vec<i32>),
    I64(Vec<i64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
    Text(Vec<ByteArray>),
}

impl Column {
    /// The column of an element of type `ty` (Parquet has no 8- or 16-bit physical type).
    fn for_type(ty: WireType) -> Self {
        match ty {
            WireType::U8 | WireType::I8 | WireType::U16 | WireType::I16 | WireType::I32 => {
                Column::I32(Vec::new())
            }
            WireType::U32 | WireType::U64 | WireType::I64 => Column::I64(Vec::new()),
            WireType::F32 => Column::F32(Vec::new()),
            WireType::F64 => Column::F64(Vec::new()),
        }
    }

    /// Appends an offset, sequence count or code (each fits its column: offsets are
    /// INT64, counts and codes INT32).
    fn push_int(&mut self, x: u64) {
        match self {
            Column::I32(c) => c.push(x as i32),
            Column::I64(c) => c.push(x as i64),
            Column::F32(c) => c.push(x as f32),
            Column::F64(c) => c.push(x as f64),
            Column::Text(c) => c.push(ByteArray::from(x.to_string().as_str())),
        }
    }

    /// Writes the values as the column `w` and empties the buffer.
    fn write(&mut self, w: &mut SerializedColumnWriter<'_>) -> parquet::errors::Result<()> {
        match self {
            Column::I32(v) => w.typed::<Int32Type>().write_batch(v, None, None),
            Column::I64(v) => w.typed::<Int64Type>().write_batch(v, None, None),
            Column::F32(v) => w.typed::<FloatType>().write_batch(v, None, None),
            Column::F64(v) => w.typed::<DoubleType>().write_batch(v, None, None),
            Column::Text(v) => w.typed::<ByteArrayType>().write_batch(v, None, None),
        }?;
        match self {
            Column::I32(v) => v.clear(),
            Column::I64(v) => v.clear(),
            Column::F32(v) => v.clear(),
            Column::F64(v) => v.clear(),
            Column::Text(v) => v.clear(),
        }
        Ok(())
    }

    fn len(&self) -> usize {
        match self {
            Column::I32(c) => c.len(),
            Column::I64(c) => c.len(),
            Column::F32(c) => c.len(),
            Column::F64(c) => c.len(),
            Column::Text(c) => c.len(),
        }
    }
}

fn field_type(name: &str, ty: WireType) -> parquet::errors::Result<Type> {
    let (physical, logical) = match ty {
        WireType::U8 => (Physical::INT32, Some(LogicalType::integer(8, false))),
        WireType::I8 => (Physical::INT32, Some(LogicalType::integer(8, true))),
        WireType::U16 => (Physical::INT32, Some(LogicalType::integer(16, false))),
        WireType::I16 => (Physical::INT32, Some(LogicalType::integer(16, true))),
        WireType::I32 => (Physical::INT32, None),
        WireType::U32 | WireType::I64 => (Physical::INT64, None),
        WireType::U64 => (Physical::INT64, Some(LogicalType::integer(64, false))),
        WireType::F32 => (Physical::FLOAT, None),
        WireType::F64 => (Physical::DOUBLE, None),
    };
    Type::primitive_type_builder(name, physical)
        .with_repetition(Repetition::REQUIRED)
        .with_logical_type(logical)
        .build()
}

fn text_type(name: &str) -> parquet::errors::Result<Type> {
    Type::primitive_type_builder(name, Physical::BYTE_ARRAY)
        .with_repetition(Repetition::REQUIRED)
        .with_logical_type(Some(LogicalType::String))
        .build()
}

fn parquet_error(e: parquet::errors::ParquetError) -> io::Error {
    io::Error::other(e.to_string())
}

/// Appends the `N` bytes at `offset` of every row of `rows` (`stride` bytes each, a
/// multiple of `stride` in all), converted.
fn gather<T, const N: usize>(
    rows: &[u8],
    stride: usize,
    offset: usize,
    out: &mut Vec<T>,
    convert: impl Fn([u8; N]) -> T,
) {
    out.extend(rows.chunks_exact(stride.max(1)).map(|row| {
        let mut a = [0u8; N];
        if let Some(b) = row.get(offset..offset + N) {
            a.copy_from_slice(b);
        }
        convert(a)
    }));
}

/// Appends element `e` of every row of `rows` to its column `col`.
fn spread(col: &mut Column, e: &Element, rows: &[u8], stride: usize) {
    let o = e.offset;
    // Wrapping casts: u64 values above i64::MAX keep their bits (the column is marked
    // unsigned); every other type fits its column exactly.
    match (col, e.ty) {
        (Column::I32(c), WireType::U8) => gather(rows, stride, o, c, |[b]| i32::from(b)),
        (Column::I32(c), WireType::I8) => {
            gather(rows, stride, o, c, |b| i32::from(i8::from_le_bytes(b)))
        }
        (Column::I32(c), WireType::U16) => {
            gather(rows, stride, o, c, |b| i32::from(u16::from_le_bytes(b)))
        }
        (Column::I32(c), WireType::I16) => {
            gather(rows, stride, o, c, |b| i32::from(i16::from_le_bytes(b)))
        }
        (Column::I32(c), _) => gather(rows, stride, o, c, i32::from_le_bytes),
        (Column::I64(c), WireType::U32) => {
            gather(rows, stride, o, c, |b| i64::from(u32::from_le_bytes(b)))
        }
        (Column::I64(c), _) => gather(rows, stride, o, c, i64::from_le_bytes),
        (Column::F32(c), _) => gather(rows, stride, o, c, f32::from_le_bytes),
        (Column::F64(c), _) => gather(rows, stride, o, c, f64::from_le_bytes),
        // Element columns are made by `Column::for_type`, never text.
        (Column::Text(_), _) => {}
    }
}

/// The rows of one row group as the decoding thread collects them.
struct Rows {
    /// `offset`, `seq`, `time_s` (telemetry) or `offset`, `seq`, `code`, `command`,
    /// `verdict` (telecommands).
    head: Vec<Column>,
    /// Payload bytes per row (the message's wire length; 0 for telecommands).
    stride: usize,
    tc: bool,
    /// The payloads, `stride` bytes each.
    payloads: Vec<u8>,
}

impl Rows {
    fn new(stride: usize, tc: bool) -> Self {
        let mut head = vec![Column::I64(Vec::new()), Column::I32(Vec::new())];
        if tc {
            head.push(Column::I32(Vec::new()));
            head.push(Column::Text(Vec::new()));
            head.push(Column::Text(Vec::new()));
        } else {
            head.push(Column::F64(Vec::new()));
        }
        Self {
            head,
            stride,
            tc,
            payloads: Vec::with_capacity(stride * ROW_GROUP),
        }
    }

    fn len(&self) -> usize {
        self.head.first().map_or(0, Column::len)
    }

    fn push_tm(&mut self, offset: u64, seq: u16, time_s: f64, payload: &[u8]) {
        self.head[0].push_int(offset);
        self.head[1].push_int(u64::from(seq));
        if let Column::F64(c) = &mut self.head[2] {
            c.push(time_s);
        }
        // Exactly `stride` bytes a row: a short payload is padded with zeros.
        let take = payload.len().min(self.stride);
        self.payloads.extend_from_slice(&payload[..take]);
        self.payloads
            .resize(self.payloads.len() + self.stride - take, 0);
    }

    fn push_tc(&mut self, offset: u64, seq: u16, code: u8, command: &str, verdict: &str) {
        self.head[0].push_int(offset);
        self.head[1].push_int(u64::from(seq));
        self.head[2].push_int(u64::from(code));
        for (i, text) in [(3, command), (4, verdict)] {
            if let Column::Text(c) = &mut self.head[i] {
                c.push(ByteArray::from(text));
            }
        }
    }
}

/// The Parquet file of one message type, on the writing thread.
struct Table {
    writer: SerializedFileWriter<File>,
    elements: Vec<Element>,
    /// One per element, reused from row group to row group.
    columns: Vec<Column>,
}

impl Table {
    /// `offset`, `seq`, `time_s`, then the elements (telemetry); `offset`, `seq`, `code`,
    /// `command`, `verdict` (telecommands, `elements` empty).
    fn create(path: &Path, name: &str, elements: Vec<Element>, tc: bool) -> io::Result<Self> {
        // u32 is a plain INT64, which is what a byte offset wants.
        let mut fields = vec![
            field_type("offset", WireType::U32),
            field_type("seq", WireType::U16),
        ];
        if tc {
            fields.push(field_type("code", WireType::U8));
            fields.push(text_type("command"));
            fields.push(text_type("verdict"));
        } else {
            fields.push(field_type("time_s", WireType::F64));
        }
        fields.extend(elements.iter().map(|e| field_type(&e.column, e.ty)));
        let fields = fields
            .into_iter()
            .map(|f| f.map(Arc::new))
            .collect::<parquet::errors::Result<Vec<_>>>()
            .map_err(parquet_error)?;
        let schema = Type::group_type_builder(name)
            .with_fields(fields)
            .build()
            .map_err(parquet_error)?;
        let props = WriterProperties::builder()
            .set_writer_version(WriterVersion::PARQUET_1_0)
            .set_dictionary_enabled(false)
            // Page and chunk min/max cost more than the encoding itself here (measured:
            // docs/telemetry.md); readers do not need them to load the columns.
            .set_statistics_enabled(EnabledStatistics::None)
            .build();
        // No BufWriter of our own: the Parquet writer buffers its small writes itself and
        // hands over whole pages, which a second buffer would only copy once more.
        let file = File::create(path)?;
        let writer = SerializedFileWriter::new(file, Arc::new(schema), Arc::new(props))
            .map_err(parquet_error)?;
        let columns = elements.iter().map(|e| Column::for_type(e.ty)).collect();
        Ok(Self {
            writer,
            elements,
            columns,
        })
    }

    /// Writes `rows` as one row group, leaving it empty.
    fn write_group(&mut self, rows: &mut Rows) -> io::Result<()> {
        if rows.len() == 0 {
            return Ok(());
        }
        let tile = (TILE * rows.stride).max(1);
        for chunk in rows.payloads.chunks(tile) {
            for (col, e) in self.columns.iter_mut().zip(&self.elements) {
                spread(col, e, chunk, rows.stride);
            }
        }
        let mut group = self.writer.next_row_group().map_err(parquet_error)?;
        for col in rows.head.iter_mut().chain(&mut self.columns) {
            let Some(mut w) = group.next_column().map_err(parquet_error)? else {
                break;
            };
            col.write(&mut w).map_err(parquet_error)?;
            w.close().map_err(parquet_error)?;
        }
        group.close().map_err(parquet_error)?;
        rows.payloads.clear();
        Ok(())
    }

    fn close(self) -> io::Result<()> {
        self.writer.close().map_err(parquet_error)?;
        Ok(())
    }
}

/// Which file a row belongs to: the telemetry APID, or `None` for telecommands (a number,
/// not the name: this is looked up for every packet).
type Key = Option<u16>;

/// What the decoding thread hands the writing thread.
enum Job {
    /// A new message type's file.
    Open(Key, Box<Table>),
    /// A row group of a file opened before.
    Rows(Key, Rows),
}

/// The writing thread: writes each row group as it comes, hands the emptied buffers back
/// through `spare`, closes every file at the end.
fn write_tables(jobs: Receiver<Job>, spare: Sender<(Key, Rows)>) -> io::Result<()> {
    let mut tables: BTreeMap<Key, Box<Table>> = BTreeMap::new();
    for job in jobs {
        match job {
            Job::Open(key, table) => {
                tables.insert(key, table);
            }
            Job::Rows(key, mut rows) => {
                let Some(t) = tables.get_mut(&key) else {
                    return Err(io::Error::other("Parquet rows sent before their file"));
                };
                t.write_group(&mut rows)?;
                // The decoding thread may have finished already: nobody to reuse them.
                let _ = spare.send((key, rows));
            }
        }
    }
    tables.into_values().try_for_each(|t| t.close())
}

/// The row group one message type is collecting, and what it is called.
struct Open {
    name: &'static str,
    rows: Rows,
    /// Emptied row groups of this type, back from the writing thread.
    spare: Vec<Rows>,
}

/// The Parquet files of a decode: the row group each message type is collecting, and the
/// thread writing the full ones.
struct ParquetFiles {
    open: BTreeMap<Key, Open>,
    jobs: Option<SyncSender<Job>>,
    returned: Receiver<(Key, Rows)>,
    thread: Option<JoinHandle<io::Result<()>>>,
}

impl ParquetFiles {
    fn new() -> io::Result<Self> {
        let (jobs, queue) = sync_channel(IN_FLIGHT);
        let (spare, returned) = channel();
        let thread = std::thread::Builder::new()
            .name("parquet-writer".into())
            .spawn(move || write_tables(queue, spare))?;
        Ok(Self {
            open: BTreeMap::new(),
            jobs: Some(jobs),
            returned,
            thread: Some(thread),
        })
    }

    /// Hands `job` to the writing thread; if that thread has stopped, its error.
    fn send(&mut self, job: Job) -> io::Result<()> {
        let sent = self.jobs.as_ref().map(|j| j.send(job));
        match sent {
            Some(Ok(())) => Ok(()),
            _ => Err(self
                .join()
                .err()
                .unwrap_or_else(|| io::Error::other("the Parquet writer stopped"))),
        }
    }

    /// Lets the writing thread finish; its result.
    fn join(&mut self) -> io::Result<()> {
        self.jobs = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(io::Error::other("the Parquet writer thread panicked")),
            None => Err(io::Error::other("the Parquet writer stopped")),
        }
    }

    /// The row group `key` is collecting, its file created on first use.
    fn rows(
        &mut self,
        dir: &Path,
        key: Key,
        name: &'static str,
        def: Option<&'static MessageDef>,
    ) -> io::Result<&mut Rows> {
        if !self.open.contains_key(&key) {
            let path = dir.join(format!("{name}.parquet"));
            let els = def.map(|d| elements(d.fields)).unwrap_or_default();
            let table = Table::create(&path, name, els, def.is_none())?;
            self.send(Job::Open(key, Box::new(table)))?;
            let stride = def.map_or(0, |d| d.wire_len);
            let rows = Rows::new(stride, def.is_none());
            let spare = Vec::new();
            self.open.insert(key, Open { name, rows, spare });
        }
        self.open
            .get_mut(&key)
            .map(|o| &mut o.rows)
            .ok_or_else(|| io::Error::other("row group just created"))
    }

    /// Sends the row group of `key` if it is full, going on in an emptied one (so the
    /// buffers are allocated once, not for every row group).
    fn maybe_send(&mut self, key: Key) -> io::Result<()> {
        if self.open.get(&key).is_none_or(|o| o.rows.len() < ROW_GROUP) {
            return Ok(());
        }
        while let Ok((k, rows)) = self.returned.try_recv() {
            if let Some(o) = self.open.get_mut(&k) {
                o.spare.push(rows);
            }
        }
        let Some(o) = self.open.get_mut(&key) else {
            return Ok(());
        };
        let next = o
            .spare
            .pop()
            .unwrap_or_else(|| Rows::new(o.rows.stride, o.rows.tc));
        let full = std::mem::replace(&mut o.rows, next);
        self.send(Job::Rows(key, full))
    }

    fn write(&mut self, dir: &Path, d: &Decoded) -> io::Result<()> {
        let key = match d.item {
            Item::Tm {
                def,
                seq,
                time_s,
                payload,
                ..
            } => {
                let key = Some(def.apid);
                self.rows(dir, key, def.name, Some(def))?
                    .push_tm(d.offset, seq, time_s, payload);
                key
            }
            Item::Tc {
                seq, code, result, ..
            } => {
                let command = telemetry::tc::command_def(code).map_or("?", |c| c.name);
                let verdict = crate::format::verdict(result);
                self.rows(dir, None, "Telecommand", None)?
                    .push_tc(d.offset, seq, code, command, &verdict);
                None
            }
        };
        self.maybe_send(key)
    }

    /// Sends the last row groups, waits for every file to be closed; the message types,
    /// by name.
    fn close(mut self) -> io::Result<Vec<&'static str>> {
        let mut names = Vec::new();
        for (key, o) in std::mem::take(&mut self.open) {
            names.push(o.name);
            self.send(Job::Rows(key, o.rows))?;
        }
        self.join()?;
        names.sort_unstable();
        Ok(names)
    }
}

/// Writes each message type to its own file in a directory.
pub struct SplitWriter {
    dir: PathBuf,
    parquet: Option<ParquetFiles>,
    csv: BTreeMap<&'static str, PacketWriter<BufWriter<File>>>,
}

impl SplitWriter {
    /// A writer into `dir` (created if missing); `format` is Parquet or wide CSV.
    pub fn new(dir: &Path, format: OutFormat) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let parquet = match format {
            OutFormat::Parquet => Some(ParquetFiles::new()?),
            _ => None,
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            parquet,
            csv: BTreeMap::new(),
        })
    }

    /// Writes one packet.
    pub fn write(&mut self, d: &Decoded) -> io::Result<()> {
        if let Some(p) = &mut self.parquet {
            return p.write(&self.dir, d);
        }
        // Each command has its own columns: the wide CSV keeps telemetry only.
        let Item::Tm { def, .. } = d.item else {
            return Ok(());
        };
        if !self.csv.contains_key(def.name) {
            let path = self.dir.join(format!("{}.csv", def.name));
            let file = BufWriter::with_capacity(1 << 20, File::create(path)?);
            self.csv
                .insert(def.name, PacketWriter::new(file, OutFormat::Csv, true));
        }
        match self.csv.get_mut(def.name) {
            Some(w) => w.write(d),
            None => Ok(()),
        }
    }

    /// Finishes every file; returns their paths.
    pub fn close(self) -> io::Result<Vec<PathBuf>> {
        let (names, ext) = match self.parquet {
            Some(p) => (p.close()?, "parquet"),
            None => {
                let mut names = Vec::new();
                for (name, mut w) in self.csv {
                    w.flush()?;
                    names.push(name);
                }
                (names, "csv")
            }
        };
        Ok(names
            .into_iter()
            .map(|n| self.dir.join(format!("{n}.{ext}")))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::RowAccessor;
    use telemetry::{Event, Message, TmMessage};

    /// More than three row groups of one message type, so the writing thread's emptied
    /// buffers come back and are filled again: every value of every row must survive that,
    /// in order, with nothing left over from the previous row group.
    #[test]
    fn recycled_row_groups_keep_every_row_in_order() {
        let dir = std::env::temp_dir().join(format!("ground-columnar-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let n = 3 * ROW_GROUP + 123;
        let mut w = SplitWriter::new(&dir, OutFormat::Parquet).unwrap();
        let mut payload = [0u8; Event::WIRE_LEN];
        for i in 0..n as u64 {
            let e = Event {
                time_us: i * 10,
                arg: [i as u32, (i as u32).wrapping_mul(7)],
                code: (i % 65_521) as u16,
                severity: (i % 3) as u8,
            };
            let len = e.encode_payload(&mut payload).unwrap();
            let d = Decoded {
                offset: i * 33,
                item: Item::Tm {
                    def: &Event::DEF,
                    seq: (i % 16_384) as u16,
                    time_s: i as f64 * 1e-5,
                    message: Some(TmMessage::Event(e)),
                    payload: &payload[..len],
                },
            };
            w.write(&d).unwrap();
        }
        let paths = w.close().unwrap();
        assert_eq!(paths, vec![dir.join("Event.parquet")]);
        let r = SerializedFileReader::new(File::open(&paths[0]).unwrap()).unwrap();
        assert_eq!(r.metadata().num_row_groups(), 4);
        let names: Vec<String> = r
            .metadata()
            .file_metadata()
            .schema_descr()
            .columns()
            .iter()
            .map(|c| c.name().to_string())
            .collect();
        assert_eq!(
            names,
            ["offset", "seq", "time_s", "time_us", "arg[0]", "arg[1]", "code", "severity"]
        );
        let mut rows = 0u64;
        for (i, row) in r.get_row_iter(None).unwrap().enumerate() {
            let (row, i) = (row.unwrap(), i as u64);
            assert_eq!(row.get_long(0).unwrap() as u64, i * 33, "row {i}");
            assert_eq!(u64::from(row.get_ushort(1).unwrap()), i % 16_384);
            assert_eq!(row.get_double(2).unwrap(), i as f64 * 1e-5);
            assert_eq!(row.get_ulong(3).unwrap(), i * 10);
            assert_eq!(row.get_long(4).unwrap() as u64, i & 0xFFFF_FFFF);
            assert_eq!(row.get_long(5).unwrap() as u32, (i as u32).wrapping_mul(7));
            assert_eq!(u64::from(row.get_ushort(6).unwrap()), i % 65_521);
            assert_eq!(u64::from(row.get_ubyte(7).unwrap()), i % 3);
            rows += 1;
        }
        assert_eq!(rows, n as u64);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! Analysis-ready decode output: one file per message type, a row per packet, a column per
//! field element (`ground decode FILE --format parquet|wide-csv --out DIR`).
//!
//! - Parquet (`DIR/NavSolution.parquet`, ...): columns `offset` (stream byte offset),
//!   `seq`, `time_s` (packet time: the CUC for CCSDS, `time_us` for MAVLink), then every
//!   element in wire order under its CSV name (`position_m[0]`). Integers keep their width
//!   and signedness as Parquet INTEGER logical types (u32 and u64 are INT64, marked
//!   unsigned for u64), floats are FLOAT/DOUBLE. Rows are buffered per message in column
//!   vectors and written as row groups of [`ROW_GROUP`] rows, uncompressed and without
//!   dictionaries (the bytes are mostly distinct floats; compressing is the reader's
//!   choice). Telecommands go to `Telecommand.parquet` with their code, verdict and raw
//!   argument length only (each command has its own layout).
//! - Wide CSV (`DIR/NavSolution.csv`, ...): the same rows through [`crate::format`].

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{LogicalType, Repetition, Type as Physical};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, FloatType, Int32Type, Int64Type};
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterVersion};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use telemetry::wire::{Value, WireType};
use telemetry::MessageDef;

use crate::decode::{Decoded, Item};
use crate::format::{elements, Element, OutFormat, PacketWriter};

/// Rows per Parquet row group.
pub const ROW_GROUP: usize = 64 * 1024;

/// One column's values.
enum Column {
    I32(Vec<i32>),
    I64(Vec<i64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
    Text(Vec<ByteArray>),
}

impl Column {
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

    fn push(&mut self, v: Option<Value>) {
        // Wrapping casts: u64 values above i64::MAX keep their bits (the column is marked
        // unsigned); every other type fits its column exactly.
        match (self, v.unwrap_or(Value::U(0))) {
            (Column::I32(c), Value::U(x)) => c.push(x as i32),
            (Column::I32(c), Value::I(x)) => c.push(x as i32),
            (Column::I64(c), Value::U(x)) => c.push(x as i64),
            (Column::I64(c), Value::I(x)) => c.push(x),
            (Column::F32(c), Value::F32(x)) => c.push(x),
            (Column::F64(c), Value::F64(x)) => c.push(x),
            (c, other) => c.push_lossy(other.as_f64()),
        }
    }

    /// Appends an element straight from its little-endian bytes (the hot path: no
    /// intermediate `Value`). Bytes missing from a short payload count as zero.
    fn push_le(&mut self, ty: WireType, b: &[u8]) {
        let mut a = [0u8; 8];
        let n = b.len().min(8);
        a[..n].copy_from_slice(&b[..n]);
        let u = u64::from_le_bytes(a);
        match (self, ty) {
            (Column::F32(c), WireType::F32) => c.push(f32::from_bits(u as u32)),
            (Column::F64(c), WireType::F64) => c.push(f64::from_bits(u)),
            (Column::I32(c), WireType::U8 | WireType::U16) => c.push(u as i32),
            (Column::I32(c), WireType::I8) => c.push(i32::from(u as u8 as i8)),
            (Column::I32(c), WireType::I16) => c.push(i32::from(u as u16 as i16)),
            (Column::I32(c), WireType::I32) => c.push(u as u32 as i32),
            (Column::I64(c), WireType::U32) => c.push(u as u32 as i64),
            (Column::I64(c), _) => c.push(u as i64),
            (c, ty) => c.push(Some(Value::from_le(ty, b))),
        }
    }

    fn push_lossy(&mut self, x: f64) {
        match self {
            Column::I32(c) => c.push(x as i32),
            Column::I64(c) => c.push(x as i64),
            Column::F32(c) => c.push(x as f32),
            Column::F64(c) => c.push(x),
            Column::Text(c) => c.push(ByteArray::from(x.to_string().as_str())),
        }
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

/// The Parquet file of one message type.
struct Table {
    writer: SerializedFileWriter<BufWriter<File>>,
    elements: Vec<Element>,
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
        let mut columns = vec![Column::I64(Vec::new()), Column::I32(Vec::new())];
        if tc {
            fields.push(field_type("code", WireType::U8));
            fields.push(text_type("command"));
            fields.push(text_type("verdict"));
            columns.push(Column::I32(Vec::new()));
            columns.push(Column::Text(Vec::new()));
            columns.push(Column::Text(Vec::new()));
        } else {
            fields.push(field_type("time_s", WireType::F64));
            columns.push(Column::F64(Vec::new()));
        }
        for e in &elements {
            fields.push(field_type(&e.column, e.ty));
            columns.push(Column::for_type(e.ty));
        }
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
        let file = BufWriter::with_capacity(1 << 20, File::create(path)?);
        let writer = SerializedFileWriter::new(file, Arc::new(schema), Arc::new(props))
            .map_err(parquet_error)?;
        Ok(Self {
            writer,
            elements,
            columns,
        })
    }

    fn rows(&self) -> usize {
        self.columns.first().map_or(0, Column::len)
    }

    fn flush_group(&mut self) -> io::Result<()> {
        if self.rows() == 0 {
            return Ok(());
        }
        let mut group = self.writer.next_row_group().map_err(parquet_error)?;
        for col in &mut self.columns {
            let Some(mut w) = group.next_column().map_err(parquet_error)? else {
                break;
            };
            let written = match col {
                Column::I32(v) => w.typed::<Int32Type>().write_batch(v, None, None),
                Column::I64(v) => w.typed::<Int64Type>().write_batch(v, None, None),
                Column::F32(v) => w.typed::<FloatType>().write_batch(v, None, None),
                Column::F64(v) => w.typed::<DoubleType>().write_batch(v, None, None),
                Column::Text(v) => w.typed::<ByteArrayType>().write_batch(v, None, None),
            };
            written.map_err(parquet_error)?;
            w.close().map_err(parquet_error)?;
            match col {
                Column::I32(v) => v.clear(),
                Column::I64(v) => v.clear(),
                Column::F32(v) => v.clear(),
                Column::F64(v) => v.clear(),
                Column::Text(v) => v.clear(),
            }
        }
        group.close().map_err(parquet_error)?;
        Ok(())
    }

    fn push_tm(&mut self, offset: u64, seq: u16, time_s: f64, payload: &[u8]) -> io::Result<()> {
        let (head, rest) = self.columns.split_at_mut(3);
        head[0].push(Some(Value::U(offset)));
        head[1].push(Some(Value::U(u64::from(seq))));
        head[2].push(Some(Value::F64(time_s)));
        for (col, e) in rest.iter_mut().zip(&self.elements) {
            let end = (e.offset + e.ty.size()).min(payload.len());
            col.push_le(e.ty, payload.get(e.offset..end).unwrap_or(&[]));
        }
        self.maybe_flush()
    }

    fn push_tc(
        &mut self,
        offset: u64,
        seq: u16,
        code: u8,
        command: &str,
        verdict: &str,
    ) -> io::Result<()> {
        self.columns[0].push(Some(Value::U(offset)));
        self.columns[1].push(Some(Value::U(u64::from(seq))));
        self.columns[2].push(Some(Value::U(u64::from(code))));
        for (i, text) in [(3, command), (4, verdict)] {
            if let Column::Text(c) = &mut self.columns[i] {
                c.push(ByteArray::from(text));
            }
        }
        self.maybe_flush()
    }

    fn maybe_flush(&mut self) -> io::Result<()> {
        if self.rows() >= ROW_GROUP {
            self.flush_group()?;
        }
        Ok(())
    }

    fn close(mut self) -> io::Result<()> {
        self.flush_group()?;
        self.writer.close().map_err(parquet_error)?;
        Ok(())
    }
}

/// One output per message type.
enum Output {
    Parquet(Box<Table>),
    Csv(Box<PacketWriter<BufWriter<File>>>),
}

/// Writes each message type to its own file in a directory.
pub struct SplitWriter {
    dir: PathBuf,
    format: OutFormat,
    outputs: BTreeMap<&'static str, Output>,
}

impl SplitWriter {
    /// A writer into `dir` (created if missing); `format` is Parquet or wide CSV.
    pub fn new(dir: &Path, format: OutFormat) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            format,
            outputs: BTreeMap::new(),
        })
    }

    fn output(
        &mut self,
        name: &'static str,
        def: Option<&'static MessageDef>,
    ) -> io::Result<&mut Output> {
        if !self.outputs.contains_key(name) {
            let out = match self.format {
                OutFormat::Parquet => {
                    let path = self.dir.join(format!("{name}.parquet"));
                    let els = def.map(|d| elements(d.fields)).unwrap_or_default();
                    Output::Parquet(Box::new(Table::create(&path, name, els, def.is_none())?))
                }
                _ => {
                    let path = self.dir.join(format!("{name}.csv"));
                    let file = BufWriter::with_capacity(1 << 20, File::create(path)?);
                    Output::Csv(Box::new(PacketWriter::new(file, OutFormat::Csv, true)))
                }
            };
            self.outputs.insert(name, out);
        }
        self.outputs
            .get_mut(name)
            .ok_or_else(|| io::Error::other("output just created"))
    }

    /// Writes one packet.
    pub fn write(&mut self, d: &Decoded) -> io::Result<()> {
        match d.item {
            Item::Tm {
                def,
                seq,
                time_s,
                payload,
                ..
            } => match self.output(def.name, Some(def))? {
                Output::Parquet(t) => t.push_tm(d.offset, seq, time_s, payload),
                Output::Csv(w) => w.write(d),
            },
            Item::Tc {
                seq, code, result, ..
            } => {
                let command = telemetry::tc::command_def(code).map_or("?", |c| c.name);
                let verdict = crate::format::verdict(result);
                match self.output("Telecommand", None)? {
                    Output::Parquet(t) => t.push_tc(d.offset, seq, code, command, &verdict),
                    // Each command has its own columns: the wide CSV keeps telemetry only.
                    Output::Csv(_) => Ok(()),
                }
            }
        }
    }

    /// Finishes every file; returns their paths.
    pub fn close(self) -> io::Result<Vec<PathBuf>> {
        let ext = match self.format {
            OutFormat::Parquet => "parquet",
            _ => "csv",
        };
        let mut paths = Vec::new();
        for (name, out) in self.outputs {
            match out {
                Output::Parquet(t) => t.close()?,
                Output::Csv(mut w) => w.flush()?,
            }
            paths.push(self.dir.join(format!("{name}.{ext}")));
        }
        Ok(paths)
    }
}

//! Writing decoded packets as JSON lines or CSV, table-driven from the catalog's field
//! descriptors (the same ones every export is generated from). JSON goes through
//! serde_json and CSV through the csv crate, so quoting and number syntax are theirs.
//!
//! - JSON lines: one object per packet, `fields` in wire order, arrays as JSON arrays,
//!   non-finite floats as `null`; `names` (only when the packet has any) gives the name of
//!   each code field (`"mode":"Track"`, `"code":"health.SensorSilent"`, `"reason":"BadCrc"`).
//! - CSV with `--apid`: one row per packet, one column per field element (`position_m[0]`),
//!   then one `FIELD_name` column per code field.
//! - CSV without `--apid` (mixed messages): long form, one row per field element:
//!   `offset,apid,name,seq,time_s,field,value,value_name`.

use std::io::{self, Write};
use std::rc::Rc;

use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use telemetry::tc::command_def;
use telemetry::wire::{Field, Value, WireType};

use crate::decode::{Decoded, Item};
use crate::names::{code_name, field_codes};

/// Output format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OutFormat {
    /// Comma-separated values (one row per packet with --apid, else the long form).
    Csv,
    /// One JSON object per line.
    Jsonl,
    /// One Parquet file per message type in the --out directory.
    Parquet,
    /// One wide CSV file (a row per packet) per message type in the --out directory.
    WideCsv,
}

impl OutFormat {
    /// Whether the format writes a directory of per-message files.
    pub fn is_split(self) -> bool {
        matches!(self, Self::Parquet | Self::WideCsv)
    }
}

/// One field element: where it is in the payload and what its column is called.
#[derive(Clone, Debug)]
pub struct Element {
    /// Index of the field.
    pub field: usize,
    /// Byte offset in the payload.
    pub offset: usize,
    /// Wire type.
    pub ty: WireType,
    /// Column name: `name` or `name[i]`.
    pub column: String,
}

/// The elements of a field list, in wire order (offsets computed once, not per packet).
pub fn elements(fields: &[Field]) -> Vec<Element> {
    let mut out = Vec::new();
    let mut offset = 0;
    for (i, f) in fields.iter().enumerate() {
        for e in 0..f.count {
            out.push(Element {
                field: i,
                offset,
                ty: f.ty,
                column: if f.is_array {
                    format!("{}[{e}]", f.name)
                } else {
                    f.name.to_string()
                },
            });
            offset += f.ty.size();
        }
    }
    out
}

/// The value of element `e` of `payload`.
pub fn value(e: &Element, payload: &[u8]) -> Option<Value> {
    payload
        .get(e.offset..e.offset + e.ty.size())
        .map(|b| Value::from_le(e.ty, b))
}

/// A value as JSON: integers as integers, non-finite floats as `null`.
struct JsonValue(Option<Value>);

impl Serialize for JsonValue {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Some(Value::U(v)) => s.serialize_u64(v),
            Some(Value::I(v)) => s.serialize_i64(v),
            Some(Value::F32(v)) if v.is_finite() => s.serialize_f32(v),
            Some(Value::F64(v)) if v.is_finite() => s.serialize_f64(v),
            _ => s.serialize_none(),
        }
    }
}

/// The `fields` object of a packet.
struct JsonFields<'a> {
    fields: &'a [Field],
    elements: &'a [Element],
    payload: &'a [u8],
}

impl Serialize for JsonFields<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.fields.len()))?;
        let mut at = 0;
        for f in self.fields {
            let els = &self.elements[at..at + f.count];
            at += f.count;
            if f.is_array {
                map.serialize_entry(f.name, &JsonArray(els, self.payload))?;
            } else {
                map.serialize_entry(f.name, &JsonValue(value(&els[0], self.payload)))?;
            }
        }
        map.end()
    }
}

struct JsonArray<'a>(&'a [Element], &'a [u8]);

impl Serialize for JsonArray<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for e in self.0 {
            seq.serialize_element(&JsonValue(value(e, self.1)))?;
        }
        seq.end()
    }
}

/// Every code field of a packet with the name of its value (`None` for a value the code
/// list lacks), `(field, name)`.
type CodeNames = Vec<(&'static str, Option<String>)>;

fn code_names(message: &str, fields: &[Field], elements: &[Element], payload: &[u8]) -> CodeNames {
    elements
        .iter()
        .filter(|e| {
            !fields[e.field].is_array && field_codes(message, fields[e.field].name).is_some()
        })
        .map(|e| {
            let name = fields[e.field].name;
            let label = match value(e, payload) {
                Some(Value::U(v)) => code_name(message, name, v),
                _ => None,
            };
            (name, label)
        })
        .collect()
}

struct JsonNames<'a>(&'a [(&'static str, Option<String>)]);

impl Serialize for JsonNames<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(None)?;
        for (k, v) in self.0 {
            if let Some(v) = v {
                map.serialize_entry(k, v)?;
            }
        }
        map.end()
    }
}

fn is_empty(n: &JsonNames) -> bool {
    n.0.iter().all(|(_, v)| v.is_none())
}

#[derive(Serialize)]
struct TmLine<'a> {
    offset: u64,
    apid: u16,
    name: &'a str,
    seq: u16,
    time_s: f64,
    fields: JsonFields<'a>,
    #[serde(skip_serializing_if = "is_empty")]
    names: JsonNames<'a>,
}

#[derive(Serialize)]
struct TcLine<'a> {
    offset: u64,
    apid: u16,
    name: &'a str,
    seq: u16,
    code: u8,
    command: &'a str,
    verdict: String,
    args: Option<JsonFields<'a>>,
    #[serde(skip_serializing_if = "is_empty")]
    names: JsonNames<'a>,
}

/// Writes decoded packets.
pub struct PacketWriter<W: Write> {
    json: Option<W>,
    csv: Option<csv::Writer<W>>,
    wide: bool,
    header_done: bool,
    /// Element layouts by field list (a handful of messages and commands).
    layouts: Vec<(usize, Rc<[Element]>)>,
}

impl<W: Write> PacketWriter<W> {
    /// A writer; `single_apid` selects the wide CSV form.
    pub fn new(out: W, format: OutFormat, single_apid: bool) -> Self {
        let (json, csv) = match format {
            OutFormat::Jsonl => (Some(out), None),
            // The split formats write CSV per message through this writer too.
            OutFormat::Csv | OutFormat::Parquet | OutFormat::WideCsv => (
                None,
                Some(csv::WriterBuilder::new().flexible(true).from_writer(out)),
            ),
        };
        Self {
            json,
            csv,
            wide: single_apid,
            header_done: false,
            layouts: Vec::new(),
        }
    }

    fn layout(&mut self, fields: &'static [Field]) -> Rc<[Element]> {
        let key = fields.as_ptr() as usize;
        if let Some((_, l)) = self.layouts.iter().find(|(k, _)| *k == key) {
            return l.clone();
        }
        let l: Rc<[Element]> = elements(fields).into();
        self.layouts.push((key, l.clone()));
        l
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
            } => {
                let els = self.layout(def.fields);
                let names = code_names(def.name, def.fields, &els, payload);
                if let Some(out) = &mut self.json {
                    let line = TmLine {
                        offset: d.offset,
                        apid: def.apid,
                        name: def.name,
                        seq,
                        time_s,
                        fields: JsonFields {
                            fields: def.fields,
                            elements: &els,
                            payload,
                        },
                        names: JsonNames(&names),
                    };
                    serde_json::to_writer(&mut *out, &line)?;
                    return out.write_all(b"\n");
                }
                let row = CsvPacket {
                    offset: d.offset,
                    apid: def.apid,
                    name: def.name,
                    seq,
                    time_s: Some(time_s),
                    fields: def.fields,
                    elements: &els,
                    payload,
                    names: &names,
                };
                self.csv_row(&row)
            }
            Item::Tc {
                apid,
                seq,
                code,
                result,
                args,
            } => self.write_tc(d.offset, apid, seq, code, result, args),
        }
    }

    fn write_tc(
        &mut self,
        offset: u64,
        apid: u16,
        seq: u16,
        code: u8,
        result: Result<telemetry::Telecommand, telemetry::TcError>,
        args: &[u8],
    ) -> io::Result<()> {
        let def = command_def(code);
        let els: Rc<[Element]> =
            def.map_or_else(|| Rc::from(Vec::new()), |c| self.layout(c.fields));
        let cname = def.map_or("?", |c| c.name);
        let names = def.map_or(Vec::new(), |c| code_names(c.name, c.fields, &els, args));
        if let Some(out) = &mut self.json {
            let line = TcLine {
                offset,
                apid,
                name: "Telecommand",
                seq,
                code,
                command: cname,
                verdict: verdict(result),
                args: def.map(|c| JsonFields {
                    fields: c.fields,
                    elements: &els,
                    payload: args,
                }),
                names: JsonNames(&names),
            };
            serde_json::to_writer(&mut *out, &line)?;
            return out.write_all(b"\n");
        }
        let Some(c) = def else { return Ok(()) };
        let row = CsvPacket {
            offset,
            apid,
            name: c.name,
            seq,
            time_s: None,
            fields: c.fields,
            elements: &els,
            payload: args,
            names: &names,
        };
        if !self.wide {
            self.long_header()?;
            let w = self
                .csv
                .as_mut()
                .ok_or_else(|| io::Error::other("no CSV writer"))?;
            let (o, a, s, k) = (
                offset.to_string(),
                apid.to_string(),
                seq.to_string(),
                code.to_string(),
            );
            w.write_record([&o, &a, c.name, &s, "", "command", &k, c.name])
                .map_err(io_error)?;
        }
        self.csv_row(&row)
    }

    fn long_header(&mut self) -> io::Result<()> {
        if !self.header_done {
            if let Some(w) = &mut self.csv {
                w.write_record([
                    "offset",
                    "apid",
                    "name",
                    "seq",
                    "time_s",
                    "field",
                    "value",
                    "value_name",
                ])
                .map_err(io_error)?;
            }
            self.header_done = true;
        }
        Ok(())
    }

    fn csv_row(&mut self, p: &CsvPacket) -> io::Result<()> {
        if !self.wide {
            self.long_header()?;
        }
        let Some(w) = &mut self.csv else {
            return Ok(());
        };
        let text = |v: Option<Value>| v.map_or(String::new(), |v| v.to_string());
        let time = p.time_s.map_or(String::new(), |t| format!("{t:?}"));
        if self.wide {
            if !self.header_done {
                let mut h = vec!["offset".to_string(), "seq".into(), "time_s".into()];
                h.extend(p.elements.iter().map(|e| e.column.clone()));
                h.extend(p.names.iter().map(|(f, _)| format!("{f}_name")));
                w.write_record(&h).map_err(io_error)?;
                self.header_done = true;
            }
            let mut r = vec![p.offset.to_string(), p.seq.to_string(), time];
            r.extend(p.elements.iter().map(|e| text(value(e, p.payload))));
            r.extend(p.names.iter().map(|(_, n)| n.clone().unwrap_or_default()));
            return w.write_record(&r).map_err(io_error);
        }
        let (o, a, s) = (p.offset.to_string(), p.apid.to_string(), p.seq.to_string());
        for e in p.elements {
            let f = &p.fields[e.field];
            let named = p.names.iter().find(|(n, _)| *n == f.name && !f.is_array);
            let label = named.and_then(|(_, n)| n.as_deref()).unwrap_or("");
            let v = text(value(e, p.payload));
            w.write_record([&o, &a, p.name, &s, &time, &e.column, &v, label])
                .map_err(io_error)?;
        }
        Ok(())
    }

    /// Flushes the output.
    pub fn flush(&mut self) -> io::Result<()> {
        if let Some(w) = &mut self.csv {
            w.flush()?;
        }
        if let Some(w) = &mut self.json {
            w.flush()?;
        }
        Ok(())
    }
}

/// A CSV error as the I/O error it wraps, so a closed pipe stays a closed pipe.
fn io_error(e: csv::Error) -> io::Error {
    let text = e.to_string();
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        _ => io::Error::other(text),
    }
}

/// What the flight side makes of a telecommand: `accepted` or the rejection in words
/// (`TcError`'s Display, with the values that made it fail; not its Debug form).
pub fn verdict(result: Result<telemetry::Telecommand, telemetry::TcError>) -> String {
    result.map_or_else(|e| e.to_string(), |_| "accepted".into())
}

/// One packet as the CSV writer sees it.
struct CsvPacket<'a> {
    offset: u64,
    apid: u16,
    name: &'a str,
    seq: u16,
    time_s: Option<f64>,
    fields: &'a [Field],
    elements: &'a [Element],
    payload: &'a [u8],
    names: &'a [(&'static str, Option<String>)],
}

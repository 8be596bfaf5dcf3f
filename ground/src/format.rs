//! Writing decoded packets as JSON lines or CSV, table-driven from the catalog's field
//! descriptors (the same ones every export is generated from).
//!
//! - JSON lines: one object per packet, `fields` in wire order, arrays as JSON arrays,
//!   non-finite floats as `null`.
//! - CSV with `--apid`: one row per packet, one column per field element (`position_m[0]`).
//! - CSV without `--apid` (mixed messages): long form, one row per field element:
//!   `offset,apid,name,seq,time_s,field,value`.

use std::io::{self, Write};

use telemetry::tc::command_def;
use telemetry::wire::{read_element, Field, Value};

use crate::decode::{Decoded, Item};

/// Output format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OutFormat {
    /// Comma-separated values.
    Csv,
    /// One JSON object per line.
    Jsonl,
}

fn json_value(v: Value) -> String {
    match v {
        Value::F32(x) if !x.is_finite() => "null".into(),
        Value::F64(x) if !x.is_finite() => "null".into(),
        v => v.to_string(),
    }
}

fn json_fields(fields: &[Field], payload: &[u8]) -> String {
    let mut s = String::from("{");
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push('"');
        s.push_str(f.name);
        s.push_str("\":");
        if f.is_array {
            s.push('[');
            for e in 0..f.count {
                if e > 0 {
                    s.push(',');
                }
                s.push_str(&read_element(fields, payload, i, e).map_or("null".into(), json_value));
            }
            s.push(']');
        } else {
            s.push_str(&read_element(fields, payload, i, 0).map_or("null".into(), json_value));
        }
    }
    s.push('}');
    s
}

fn elements(fields: &[Field]) -> impl Iterator<Item = (usize, usize, String)> + '_ {
    fields.iter().enumerate().flat_map(|(i, f)| {
        (0..f.count).map(move |e| {
            let name = if f.is_array {
                format!("{}[{e}]", f.name)
            } else {
                f.name.to_string()
            };
            (i, e, name)
        })
    })
}

/// Writes decoded packets.
pub struct PacketWriter<W: Write> {
    out: W,
    format: OutFormat,
    wide: bool,
    header_done: bool,
}

impl<W: Write> PacketWriter<W> {
    /// A writer; `single_apid` selects the wide CSV form.
    pub fn new(out: W, format: OutFormat, single_apid: bool) -> Self {
        Self {
            out,
            format,
            wide: single_apid,
            header_done: false,
        }
    }

    /// Writes one packet.
    pub fn write(&mut self, d: &Decoded) -> io::Result<()> {
        match (self.format, d.item) {
            (OutFormat::Jsonl, Item::Tm { def, seq, time_s, payload, .. }) => writeln!(
                self.out,
                "{{\"offset\":{},\"apid\":{},\"name\":\"{}\",\"seq\":{seq},\"time_s\":{time_s:?},\"fields\":{}}}",
                d.offset,
                def.apid,
                def.name,
                json_fields(def.fields, payload)
            ),
            (OutFormat::Jsonl, Item::Tc { apid, seq, code, result, args }) => {
                let def = command_def(code);
                let verdict = match result {
                    Ok(_) => "accepted".to_string(),
                    Err(e) => format!("{e:?}"),
                };
                let args = def.map_or("{}".into(), |c| json_fields(c.fields, args));
                writeln!(
                    self.out,
                    "{{\"offset\":{},\"apid\":{apid},\"name\":\"Telecommand\",\"seq\":{seq},\"code\":{code},\"command\":\"{}\",\"verdict\":\"{verdict}\",\"args\":{args}}}",
                    d.offset,
                    def.map_or("?", |c| c.name)
                )
            }
            (OutFormat::Csv, Item::Tm { def, seq, time_s, payload, .. }) if self.wide => {
                if !self.header_done {
                    let names: Vec<String> = elements(def.fields).map(|(_, _, n)| n).collect();
                    writeln!(self.out, "offset,seq,time_s,{}", names.join(","))?;
                    self.header_done = true;
                }
                let vals: Vec<String> = elements(def.fields)
                    .map(|(i, e, _)| read_element(def.fields, payload, i, e).map_or(String::new(), |v| v.to_string()))
                    .collect();
                writeln!(self.out, "{},{seq},{time_s:?},{}", d.offset, vals.join(","))
            }
            (OutFormat::Csv, item) => {
                if !self.header_done {
                    writeln!(self.out, "offset,apid,name,seq,time_s,field,value")?;
                    self.header_done = true;
                }
                match item {
                    Item::Tm { def, seq, time_s, payload, .. } => {
                        for (i, e, n) in elements(def.fields) {
                            let v = read_element(def.fields, payload, i, e).map_or(String::new(), |v| v.to_string());
                            writeln!(self.out, "{},{},{},{seq},{time_s:?},{n},{v}", d.offset, def.apid, def.name)?;
                        }
                        Ok(())
                    }
                    Item::Tc { apid, seq, code, args, .. } => {
                        let Some(c) = command_def(code) else { return Ok(()) };
                        writeln!(self.out, "{},{apid},{},{seq},,command,{code}", d.offset, c.name)?;
                        for (i, e, n) in elements(c.fields) {
                            let v = read_element(c.fields, args, i, e).map_or(String::new(), |v| v.to_string());
                            writeln!(self.out, "{},{apid},{},{seq},,{n},{v}", d.offset, c.name)?;
                        }
                        Ok(())
                    }
                }
            }
        }
    }

    /// Flushes the output.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

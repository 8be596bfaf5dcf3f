//! The telemetry subcommands of `ground`: decode, listen, export, command, plot.

use std::fs::File;
use std::io::{self, BufWriter, Read, Write};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use telemetry::tc::COMMANDS;
use telemetry::wire::WireType;
use telemetry::{encode_tc, Framing, Telecommand, TmMessage, DEFAULT_TC_APID, MAX_PACKET_LEN};

use crate::decode::{Decoded, Decoder, Item, Summary};
use crate::export::Format;
use crate::format::{OutFormat, PacketWriter};

/// Usage of `ground decode`.
pub const DECODE_USAGE: &str = "ground decode FILE|- [--framing ccsds|mavlink] [--format csv|jsonl] [--apid N] [--tc-apid N] [--out FILE] [--strict]
    Decodes a byte stream; writes packets to stdout (or --out) and the summary to stderr.
    --strict fails when anything was lost (bad CRC, skipped bytes, sequence gaps).";
/// Usage of `ground listen`.
pub const LISTEN_USAGE: &str = "ground listen udp://ADDR:PORT [--framing ccsds|mavlink] [--format csv|jsonl] [--apid N] [--count N] [--timeout-s S]
    Decodes datagrams live; stops after --count packets or --timeout-s seconds (else runs until killed).";
/// Usage of `ground export`.
pub const EXPORT_USAGE: &str = "ground export --format ccsdspy|xtce|mavlink-xml [--out FILE]
    Packet definitions generated from the telemetry catalog.";
/// Usage of `ground command`.
pub const COMMAND_USAGE: &str = "ground command NAME [FIELD=VALUE ...] [--apid N] [--seq N] [--out FILE [--append] | --udp udp://ADDR:PORT] [--force]
ground command cal-upload TABLE_FILE [--apid N] [--seq N] [--out FILE | --udp ...]
    Builds telecommand packets. Arrays are comma-separated (frequency_id=0,1,2,255,255).
    A command the flight side would reject is refused unless --force. `ground command list` lists commands.";
/// Usage of `ground plot`.
pub const PLOT_USAGE: &str = "ground plot FILE --out DIR [--framing ccsds|mavlink]
    PNG plots of the navigation solution, GLSDC, sensor health and housekeeping over time.";

/// Parsed `--key value` options and positional arguments.
struct Args {
    positional: Vec<String>,
    options: Vec<(String, Option<String>)>,
}

const FLAGS: &[&str] = &["--strict", "--append", "--force"];

fn parse_args(args: &[String]) -> Result<Args, String> {
    let mut positional = Vec::new();
    let mut options = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a.starts_with("--") {
            if FLAGS.contains(&a.as_str()) {
                options.push((a.clone(), None));
            } else {
                let v = it.next().ok_or(format!("{a} needs a value"))?;
                options.push((a.clone(), Some(v.clone())));
            }
        } else {
            positional.push(a.clone());
        }
    }
    Ok(Args {
        positional,
        options,
    })
}

impl Args {
    fn get(&self, key: &str) -> Option<&str> {
        self.options
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.as_deref())
    }
    fn flag(&self, key: &str) -> bool {
        self.options.iter().any(|(k, _)| k == key)
    }
    fn check(&self, allowed: &[&str]) -> Result<(), String> {
        match self
            .options
            .iter()
            .find(|(k, _)| !allowed.contains(&k.as_str()))
        {
            Some((k, _)) => Err(format!("unknown option {k}")),
            None => Ok(()),
        }
    }
}

/// Parses a decimal or `0x` hexadecimal number.
pub fn parse_number(s: &str) -> Result<u64, String> {
    let r = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u64::from_str_radix(h, 16),
        None => s.parse(),
    };
    r.map_err(|_| format!("not a number: {s}"))
}

fn parse_u16(s: &str, what: &str) -> Result<u16, String> {
    u16::try_from(parse_number(s)?).map_err(|_| format!("{what} out of range: {s}"))
}

fn framing(a: &Args) -> Result<Framing, String> {
    match a.get("--framing").unwrap_or("ccsds") {
        "ccsds" => Ok(Framing::Ccsds),
        "mavlink" => Ok(Framing::Mavlink),
        f => Err(format!("unknown framing {f}")),
    }
}

fn udp_addr(url: &str) -> Result<&str, String> {
    url.strip_prefix("udp://")
        .ok_or(format!("expected udp://ADDR:PORT, got {url}"))
}

struct Sink {
    writer: PacketWriter<Box<dyn Write>>,
    apid: Option<u16>,
    error: Option<io::Error>,
    written: u64,
}

impl Sink {
    fn new(a: &Args) -> Result<Self, String> {
        let format = OutFormat::parse(a.get("--format").unwrap_or("jsonl"))
            .ok_or("unknown --format (csv|jsonl)")?;
        let apid = a.get("--apid").map(|s| parse_u16(s, "APID")).transpose()?;
        let out: Box<dyn Write> = match a.get("--out") {
            Some(p) => Box::new(BufWriter::new(
                File::create(p).map_err(|e| format!("{p}: {e}"))?,
            )),
            None => Box::new(BufWriter::new(io::stdout())),
        };
        Ok(Self {
            writer: PacketWriter::new(out, format, apid.is_some()),
            apid,
            error: None,
            written: 0,
        })
    }

    fn accept(&mut self, d: &Decoded) {
        let apid = match d.item {
            Item::Tm { def, .. } => def.apid,
            Item::Tc { apid, .. } => apid,
        };
        if self.error.is_some() || self.apid.is_some_and(|a| a != apid) {
            return;
        }
        match self.writer.write(d) {
            Ok(()) => self.written += 1,
            Err(e) => self.error = Some(e),
        }
    }

    fn close(mut self) -> Result<(), String> {
        if let Some(e) = self.error.take() {
            return Err(format!("writing output: {e}"));
        }
        self.writer
            .flush()
            .map_err(|e| format!("writing output: {e}"))
    }
}

/// `ground decode`.
pub fn decode(args: &[String]) -> Result<(), String> {
    let a = parse_args(args)?;
    a.check(&[
        "--framing",
        "--format",
        "--apid",
        "--tc-apid",
        "--out",
        "--strict",
    ])?;
    let [input] = a.positional.as_slice() else {
        return Err(format!("expected one input\n{DECODE_USAGE}"));
    };
    let mut sink = Sink::new(&a)?;
    let tc = a
        .get("--tc-apid")
        .map(|s| parse_u16(s, "APID"))
        .transpose()?
        .unwrap_or(DEFAULT_TC_APID);
    let mut dec = Decoder::new(framing(&a)?, Some(tc));
    let mut reader: Box<dyn Read> = if input == "-" {
        Box::new(io::stdin().lock())
    } else {
        Box::new(File::open(input).map_err(|e| format!("{input}: {e}"))?)
    };
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = reader.read(&mut buf).map_err(|e| format!("{input}: {e}"))?;
        if n == 0 {
            break;
        }
        dec.push(&buf[..n], &mut |d| sink.accept(d));
    }
    let summary = dec.finish(&mut |d| sink.accept(d)).clone();
    sink.close()?;
    eprint!("{summary}");
    strict_check(&a, &summary)
}

fn strict_check(a: &Args, s: &Summary) -> Result<(), String> {
    if a.flag("--strict") && (s.bad_crc > 0 || s.bytes_skipped > 0 || !s.gaps.is_empty()) {
        return Err("data lost (see summary)".into());
    }
    Ok(())
}

/// `ground listen`.
pub fn listen(args: &[String]) -> Result<(), String> {
    let a = parse_args(args)?;
    a.check(&[
        "--framing",
        "--format",
        "--apid",
        "--tc-apid",
        "--out",
        "--count",
        "--timeout-s",
        "--strict",
    ])?;
    let [url] = a.positional.as_slice() else {
        return Err(format!("expected udp://ADDR:PORT\n{LISTEN_USAGE}"));
    };
    let sock = UdpSocket::bind(udp_addr(url)?).map_err(|e| format!("bind {url}: {e}"))?;
    let count = a.get("--count").map(parse_number).transpose()?;
    let timeout = a
        .get("--timeout-s")
        .map(|s| s.parse::<f64>().map_err(|_| format!("bad --timeout-s {s}")))
        .transpose()?
        .map(Duration::from_secs_f64);
    let mut sink = Sink::new(&a)?;
    let tc = a
        .get("--tc-apid")
        .map(|s| parse_u16(s, "APID"))
        .transpose()?
        .unwrap_or(DEFAULT_TC_APID);
    let mut dec = Decoder::new(framing(&a)?, Some(tc));
    eprintln!("listening on {url}");
    let start = Instant::now();
    let mut buf = vec![0u8; 65536];
    loop {
        if count.is_some_and(|c| dec.summary.total_packets() >= c) {
            break;
        }
        let wait = match timeout {
            Some(t) => match t.checked_sub(start.elapsed()) {
                Some(left) if !left.is_zero() => left.min(Duration::from_millis(200)),
                _ => break,
            },
            None => Duration::from_millis(200),
        };
        sock.set_read_timeout(Some(wait))
            .map_err(|e| e.to_string())?;
        match sock.recv(&mut buf) {
            Ok(n) => dec.push(&buf[..n], &mut |d| sink.accept(d)),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(format!("recv: {e}")),
        }
    }
    let summary = dec.finish(&mut |d| sink.accept(d)).clone();
    sink.close()?;
    eprint!("{summary}");
    strict_check(&a, &summary)
}

/// `ground export`.
pub fn export(args: &[String]) -> Result<(), String> {
    let a = parse_args(args)?;
    a.check(&["--format", "--out"])?;
    let f = a.get("--format").and_then(Format::parse).ok_or(format!(
        "--format ccsdspy|xtce|mavlink-xml needed\n{EXPORT_USAGE}"
    ))?;
    let text = f.generate();
    match a.get("--out") {
        Some(p) => std::fs::write(p, text).map_err(|e| format!("{p}: {e}")),
        None => io::stdout()
            .write_all(text.as_bytes())
            .map_err(|e| e.to_string()),
    }
}

/// Builds the command `name` from `FIELD=VALUE` arguments.
pub fn build_command(name: &str, assignments: &[String]) -> Result<Telecommand, String> {
    let def = COMMANDS
        .iter()
        .find(|c| c.name.eq_ignore_ascii_case(name) || kebab(c.name) == name)
        .ok_or(format!(
            "unknown command {name} (try `ground command list`)"
        ))?;
    let mut args = vec![0u8; def.wire_len];
    let mut seen = vec![false; def.fields.len()];
    for asg in assignments {
        let (k, v) = asg
            .split_once('=')
            .ok_or(format!("expected FIELD=VALUE, got {asg}"))?;
        let i = def
            .fields
            .iter()
            .position(|f| f.name == k)
            .ok_or(format!("{} has no field {k}", def.name))?;
        let f = &def.fields[i];
        let vals: Vec<&str> = v.split(',').collect();
        if vals.len() != f.count {
            return Err(format!(
                "{k} takes {} value(s), got {}",
                f.count,
                vals.len()
            ));
        }
        let offset: usize = def.fields[..i].iter().map(|f| f.size()).sum();
        for (e, s) in vals.iter().enumerate() {
            let bytes = encode_value(f.ty, s).ok_or(format!("{k}: bad value {s}"))?;
            let at = offset + e * f.ty.size();
            args[at..at + bytes.len()].copy_from_slice(&bytes);
        }
        seen[i] = true;
    }
    if let Some(i) = seen.iter().position(|s| !s) {
        return Err(format!("missing {}=...", def.fields[i].name));
    }
    Telecommand::from_args(def.code, &args).map_err(|e| format!("{e:?}"))
}

fn kebab(name: &str) -> String {
    let mut s = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            s.push('-');
        }
        s.push(c.to_ascii_lowercase());
    }
    s
}

fn encode_value(ty: WireType, s: &str) -> Option<Vec<u8>> {
    let int = || -> Option<i128> {
        match s.strip_prefix("0x") {
            Some(h) => i128::from_str_radix(h, 16).ok(),
            None => s.parse().ok(),
        }
    };
    Some(match ty {
        WireType::U8 => u8::try_from(int()?).ok()?.to_le_bytes().to_vec(),
        WireType::I8 => i8::try_from(int()?).ok()?.to_le_bytes().to_vec(),
        WireType::U16 => u16::try_from(int()?).ok()?.to_le_bytes().to_vec(),
        WireType::I16 => i16::try_from(int()?).ok()?.to_le_bytes().to_vec(),
        WireType::U32 => u32::try_from(int()?).ok()?.to_le_bytes().to_vec(),
        WireType::I32 => i32::try_from(int()?).ok()?.to_le_bytes().to_vec(),
        WireType::U64 => u64::try_from(int()?).ok()?.to_le_bytes().to_vec(),
        WireType::I64 => i64::try_from(int()?).ok()?.to_le_bytes().to_vec(),
        WireType::F32 => s.parse::<f32>().ok()?.to_le_bytes().to_vec(),
        WireType::F64 => s.parse::<f64>().ok()?.to_le_bytes().to_vec(),
    })
}

/// `ground command`.
pub fn command(args: &[String]) -> Result<(), String> {
    let a = parse_args(args)?;
    a.check(&["--apid", "--seq", "--out", "--append", "--udp", "--force"])?;
    let Some((name, rest)) = a.positional.split_first() else {
        return Err(format!("expected a command name\n{COMMAND_USAGE}"));
    };
    if name == "list" {
        for c in COMMANDS {
            let fields: Vec<String> = c
                .fields
                .iter()
                .map(|f| {
                    if f.is_array {
                        format!("{}=v,..x{}", f.name, f.count)
                    } else {
                        format!("{}=V", f.name)
                    }
                })
                .collect();
            println!(
                "{:<18} 0x{:02X}  {}  {}",
                kebab(c.name),
                c.code,
                fields.join(" "),
                c.description.trim()
            );
        }
        return Ok(());
    }
    let apid = a
        .get("--apid")
        .map_or(Ok(DEFAULT_TC_APID), |s| parse_u16(s, "APID"))?;
    let seq0 = a
        .get("--seq")
        .map_or(Ok(0), |s| parse_u16(s, "sequence count"))?;
    let cmds: Vec<Telecommand> = if name == "cal-upload" {
        let [path] = rest else {
            return Err("cal-upload takes one TABLE_FILE".into());
        };
        let table = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
        if table.is_empty() || table.len() > u16::MAX as usize * telemetry::CAL_CHUNK_LEN {
            return Err(format!(
                "{path}: table of {} bytes cannot be uploaded",
                table.len()
            ));
        }
        let (begin, chunks) = telemetry::calibration::upload_chunks(&table);
        let mut v = vec![Telecommand::from(begin)];
        v.extend(chunks.map(Telecommand::from));
        v.push(telemetry::tc::CalUploadCommit {}.into());
        v
    } else {
        vec![build_command(name, rest)?]
    };
    let mut bytes = Vec::new();
    for (i, c) in cmds.iter().enumerate() {
        if let Err(e) = c.validate() {
            if !a.flag("--force") {
                return Err(format!(
                    "the flight side would reject {}: {e:?} (use --force to send anyway)",
                    c.name()
                ));
            }
        }
        let mut buf = [0u8; MAX_PACKET_LEN];
        let seq = (seq0 as usize + i) as u16 & telemetry::ccsds::SEQ_COUNT_MASK;
        let n = encode_tc(c, apid, seq, &mut buf).map_err(|e| format!("{e:?}"))?;
        bytes.push(buf[..n].to_vec());
    }
    if let Some(url) = a.get("--udp") {
        let sock = UdpSocket::bind("0.0.0.0:0").map_err(|e| e.to_string())?;
        for p in &bytes {
            sock.send_to(p, udp_addr(url)?)
                .map_err(|e| format!("send {url}: {e}"))?;
        }
    } else if let Some(path) = a.get("--out") {
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .append(a.flag("--append"))
            .truncate(!a.flag("--append"))
            .open(path)
            .map_err(|e| format!("{path}: {e}"))?;
        for p in &bytes {
            f.write_all(p).map_err(|e| format!("{path}: {e}"))?;
        }
    } else {
        for p in &bytes {
            let hex: Vec<String> = p.iter().map(|b| format!("{b:02x}")).collect();
            println!("{}", hex.join(""));
        }
    }
    eprintln!("{} telecommand packet(s) built", bytes.len());
    Ok(())
}

/// `ground plot`.
pub fn plot(args: &[String]) -> Result<(), String> {
    let a = parse_args(args)?;
    a.check(&["--out", "--framing"])?;
    let [input] = a.positional.as_slice() else {
        return Err(format!("expected one input file\n{PLOT_USAGE}"));
    };
    let out = PathBuf::from(a.get("--out").ok_or("--out DIR needed")?);
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let data = std::fs::read(input).map_err(|e| format!("{input}: {e}"))?;
    let mut msgs: Vec<TmMessage> = Vec::new();
    let summary = crate::decode::decode_all(framing(&a)?, None, &data, &mut |d| {
        if let Item::Tm { message, .. } = d.item {
            msgs.push(message)
        }
    });
    eprint!("{summary}");
    let written = crate::plots::write_all(&msgs, &out)?;
    for p in &written {
        println!("{}", p.display());
    }
    if written.is_empty() {
        return Err(
            "nothing to plot (no navigation, GLSDC, health or housekeeping packets)".into(),
        );
    }
    Ok(())
}

//! The telemetry subcommands of `ground`: decode, listen, export, command, plot.

use std::fs::File;
use std::io::{self, BufWriter, Read, Write};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::{Args as _, FromArgMatches as _};
use telemetry::tc::{CommandDef, COMMANDS};
use telemetry::wire::WireType;
use telemetry::{
    def_by_apid, encode_tc, Framing, Telecommand, TmMessage, DEFAULT_TC_APID, MAX_PACKET_LEN,
};

use crate::columnar::SplitWriter;
use crate::decode::{decode_all, detect_framing, Decoded, Decoder, Item, Summary, DETECT_LEN};
use crate::export::Format;
use crate::format::{OutFormat, PacketWriter};
use crate::{args, names};

/// Framing of a stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FramingArg {
    /// CCSDS Space Packets.
    Ccsds,
    /// MAVLink 2 frames.
    Mavlink,
}

impl From<FramingArg> for Framing {
    fn from(f: FramingArg) -> Self {
        match f {
            FramingArg::Ccsds => Framing::Ccsds,
            FramingArg::Mavlink => Framing::Mavlink,
        }
    }
}

/// Options of every command that decodes a stream.
#[derive(Clone, Debug, clap::Args)]
pub struct StreamOpts {
    /// Framing of the input (detected from the first packets when not given).
    #[arg(long, value_enum)]
    pub framing: Option<FramingArg>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = OutFormat::Jsonl)]
    pub format: OutFormat,
    /// Only packets of this APID (CSV: one row per packet, a column per field).
    #[arg(long, value_name = "N", value_parser = args::apid)]
    pub apid: Option<u16>,
    /// Also decode telecommands sent to this APID.
    #[arg(long, value_name = "N", value_parser = args::apid, default_value_t = DEFAULT_TC_APID)]
    pub tc_apid: u16,
    /// Write packets here instead of stdout (a directory for parquet and wide-csv).
    #[arg(long, value_name = "FILE|DIR")]
    pub out: Option<PathBuf>,
    /// Fail (exit 1) when anything was lost: bad CRC, skipped bytes, sequence gaps.
    #[arg(long)]
    pub strict: bool,
}

/// `ground decode`.
#[derive(Clone, Debug, clap::Args)]
pub struct DecodeArgs {
    /// Telemetry file, or - for stdin.
    pub input: String,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub stream: StreamOpts,
}

/// `ground listen`.
#[derive(Clone, Debug, clap::Args)]
pub struct ListenArgs {
    /// Address to listen on, udp://ADDR:PORT.
    #[arg(value_name = "udp://ADDR:PORT", value_parser = args::udp_url)]
    pub url: String,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub stream: StreamOpts,
    /// Stop after this many packets.
    #[arg(long, value_name = "N", value_parser = args::count)]
    pub count: Option<u64>,
    /// Stop after this many seconds (else runs until killed).
    #[arg(long, value_name = "S", value_parser = args::timeout_s, allow_hyphen_values = true)]
    pub timeout_s: Option<f64>,
    /// Also write every datagram's raw bytes, as received, to this file.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
}

/// `ground export`.
#[derive(Clone, Debug, clap::Args)]
pub struct ExportArgs {
    /// Which definitions.
    #[arg(long, value_enum)]
    pub format: Format,
    /// Write here instead of stdout.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// `ground plot`.
#[derive(Clone, Debug, clap::Args)]
pub struct PlotArgs {
    /// Telemetry file.
    pub input: String,
    /// Directory for the PNG files.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Framing of the input (detected when not given).
    #[arg(long, value_enum)]
    pub framing: Option<FramingArg>,
}

/// `ground command ...`.
#[derive(Clone, Debug, clap::Subcommand)]
pub enum CommandCmd {
    /// List the telecommands, their arguments and codes.
    List,
    /// Upload a unit calibration table (.cal) as CalUploadBegin, chunks and CalUploadCommit.
    ///
    /// The table is checked first as the flight side will check it (magic, version, length,
    /// CRC, contents, the app's upload buffer) and, with --config, that a sensor of that
    /// configuration has the table's unit id; --force skips those checks.
    CalUpload {
        /// The unit table file.
        table: PathBuf,
        /// The app configuration (TOML, as for `fsw-app run --config`) whose sensors'
        /// unit ids the table must match.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        #[command(flatten)]
        #[allow(missing_docs)]
        opts: TcOpts,
    },
    /// Any telecommand by name: ground command NAME [FIELD=VALUE ...] [OPTIONS]
    /// (`ground command NAME --help` describes its fields).
    #[command(external_subcommand)]
    Named(Vec<String>),
}

/// Where and how telecommand packets go.
#[derive(Clone, Debug, clap::Args)]
pub struct TcOpts {
    /// APID of the packets.
    #[arg(long, value_name = "N", value_parser = args::apid, default_value_t = DEFAULT_TC_APID)]
    pub apid: u16,
    /// Sequence count of the first packet (the next ones count up, modulo 2^14).
    #[arg(long, value_name = "N", value_parser = args::seq_count, default_value_t = 0)]
    pub seq: u16,
    /// Write the packets to this file (else hexadecimal, one packet a line, on stdout).
    #[arg(long, value_name = "FILE", conflicts_with = "udp")]
    pub out: Option<PathBuf>,
    /// Append to --out instead of replacing it.
    #[arg(long, requires = "out")]
    pub append: bool,
    /// Send the packets as datagrams to udp://ADDR:PORT.
    #[arg(long, value_name = "udp://ADDR:PORT", value_parser = args::udp_url)]
    pub udp: Option<String>,
    /// Build a command the flight side would reject.
    #[arg(long)]
    pub force: bool,
}

/// Where decoded packets go: one stream (stdout or --out FILE), or one file per message
/// type in the --out directory (Parquet, wide CSV).
enum Target {
    Stream(Box<PacketWriter<Box<dyn Write>>>),
    Split(SplitWriter),
}

struct Sink {
    target: Target,
    apid: Option<u16>,
    error: Option<io::Error>,
    written: u64,
}

impl Sink {
    fn new(o: &StreamOpts) -> Result<Self, String> {
        let target = if o.format.is_split() {
            let Some(dir) = &o.out else {
                args::exit_message(
                    "--format parquet and wide-csv write a directory: give --out DIR",
                );
            };
            Target::Split(
                SplitWriter::new(dir, o.format).map_err(|e| format!("{}: {e}", dir.display()))?,
            )
        } else {
            let out: Box<dyn Write> = match &o.out {
                Some(p) => Box::new(BufWriter::with_capacity(
                    1 << 20,
                    File::create(p).map_err(|e| format!("{}: {e}", p.display()))?,
                )),
                None => Box::new(BufWriter::with_capacity(1 << 20, io::stdout())),
            };
            Target::Stream(Box::new(PacketWriter::new(out, o.format, o.apid.is_some())))
        };
        Ok(Self {
            target,
            apid: o.apid,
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
        let r = match &mut self.target {
            Target::Stream(w) => w.write(d),
            Target::Split(w) => w.write(d),
        };
        match r {
            Ok(()) => self.written += 1,
            Err(e) => self.error = Some(e),
        }
    }

    fn close(mut self) -> Result<(), String> {
        if let Some(e) = self.error.take() {
            return Err(args::output_error(e));
        }
        match self.target {
            Target::Stream(mut w) => w.flush().map_err(args::output_error),
            Target::Split(w) => {
                for p in w.close().map_err(args::output_error)? {
                    eprintln!("wrote {}", p.display());
                }
                Ok(())
            }
        }
    }
}

fn framing_name(f: Framing) -> &'static str {
    match f {
        Framing::Ccsds => "CCSDS",
        Framing::Mavlink => "MAVLink",
    }
}

/// The framing asked for, or the one that fits `sample` (said on stderr).
fn choose_framing(o: &StreamOpts, sample: &[u8]) -> Framing {
    o.framing.map_or_else(
        || {
            let f = detect_framing(sample, Some(o.tc_apid));
            eprintln!("framing: {} (detected; --framing sets it)", framing_name(f));
            f
        },
        Framing::from,
    )
}

/// Refuses an `--apid` no packet can have (exit 2).
fn check_apid_filter(o: &StreamOpts) {
    if let Some(a) = o.apid {
        if def_by_apid(a).is_none() && a != o.tc_apid {
            let known: Vec<String> = telemetry::CATALOG
                .iter()
                .map(|d| format!("0x{:03X} {}", d.apid, d.name))
                .collect();
            args::exit_message(&format!(
                "--apid 0x{a:03X} is neither a telemetry APID ({}) nor the --tc-apid 0x{:03X}",
                known.join(", "),
                o.tc_apid
            ));
        }
    }
}

/// The end of a decode: the summary on stderr, and failure when nothing was decoded, the
/// `--apid` filter kept nothing, or (`--strict`) something was lost.
fn conclude(o: &StreamOpts, framing: Framing, sink: Sink, summary: &Summary) -> Result<(), String> {
    let written = sink.written;
    sink.close()?;
    eprint!("{summary}");
    if summary.is_empty() {
        return Err(format!(
            "no packets decoded from {} bytes with {} framing (is it telemetry? try --framing {})",
            summary.bytes,
            framing_name(framing),
            match framing {
                Framing::Ccsds => "mavlink",
                Framing::Mavlink => "ccsds",
            }
        ));
    }
    if let (Some(a), 0) = (o.apid, written) {
        return Err(format!(
            "none of the {} packets has APID 0x{a:03X}",
            summary.total_packets()
        ));
    }
    if o.strict && (summary.bad_crc > 0 || summary.bytes_skipped > 0 || !summary.gaps.is_empty()) {
        return Err("data lost (see summary)".into());
    }
    Ok(())
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_up_to(reader: &mut dyn Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match reader.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// `ground decode`.
pub fn decode(a: &DecodeArgs) -> Result<(), String> {
    let input = &a.input;
    check_apid_filter(&a.stream);
    let mut reader: Box<dyn Read> = if input == "-" {
        Box::new(io::stdin().lock())
    } else {
        Box::new(File::open(input).map_err(|e| format!("{input}: {e}"))?)
    };
    let mut buf = vec![0u8; 1 << 20];
    let first =
        read_up_to(&mut reader, &mut buf[..DETECT_LEN]).map_err(|e| format!("{input}: {e}"))?;
    let framing = choose_framing(&a.stream, &buf[..first]);
    let mut sink = Sink::new(&a.stream)?;
    let mut dec = Decoder::new(framing, Some(a.stream.tc_apid)).payloads_only();
    dec.push(&buf[..first], &mut |d| sink.accept(d));
    loop {
        let n = reader.read(&mut buf).map_err(|e| format!("{input}: {e}"))?;
        if n == 0 {
            break;
        }
        dec.push(&buf[..n], &mut |d| sink.accept(d));
    }
    let summary = dec.finish(&mut |d| sink.accept(d)).clone();
    conclude(&a.stream, framing, sink, &summary)
}

/// The decoder of a live stream: without `--framing`, datagrams are held until the first
/// packet shows which framing they use (or [`DETECT_LEN`] bytes came without one).
struct LiveDecoder {
    decoder: Option<Decoder>,
    held: Vec<u8>,
}

impl LiveDecoder {
    fn push(&mut self, o: &StreamOpts, data: &[u8], sink: &mut Sink) {
        if self.decoder.is_none() {
            self.held.extend_from_slice(data);
            let tc = Some(o.tc_apid);
            let found = |f| decode_all(f, tc, &self.held, &mut |_| {}).total_packets() > 0;
            let decided = o.framing.is_some()
                || found(Framing::Ccsds)
                || found(Framing::Mavlink)
                || self.held.len() >= DETECT_LEN;
            if !decided {
                return;
            }
            let framing = choose_framing(o, &self.held);
            let mut d = Decoder::new(framing, tc);
            d.push(&std::mem::take(&mut self.held), &mut |p| sink.accept(p));
            self.decoder = Some(d);
        } else if let Some(d) = &mut self.decoder {
            d.push(data, &mut |p| sink.accept(p));
        }
    }

    fn packets(&self) -> u64 {
        self.decoder
            .as_ref()
            .map_or(0, |d| d.summary.total_packets())
    }

    fn finish(self, o: &StreamOpts, sink: &mut Sink) -> (Framing, Summary) {
        let framing = self
            .decoder
            .as_ref()
            .map_or_else(|| choose_framing(o, &self.held), Decoder::framing);
        let mut d = self
            .decoder
            .unwrap_or_else(|| Decoder::new(framing, Some(o.tc_apid)));
        d.push(&self.held, &mut |p| sink.accept(p));
        let summary = d.finish(&mut |p| sink.accept(p)).clone();
        (framing, summary)
    }
}

/// `ground listen`.
pub fn listen(a: &ListenArgs) -> Result<(), String> {
    let url = &a.url;
    check_apid_filter(&a.stream);
    let sock = UdpSocket::bind(url).map_err(|e| format!("bind udp://{url}: {e}"))?;
    let timeout = a.timeout_s.map(Duration::from_secs_f64);
    let mut record = match &a.record {
        Some(p) => Some(BufWriter::new(
            File::create(p).map_err(|e| format!("{}: {e}", p.display()))?,
        )),
        None => None,
    };
    let mut sink = Sink::new(&a.stream)?;
    let mut live = LiveDecoder {
        decoder: None,
        held: Vec::new(),
    };
    eprintln!("listening on udp://{url}");
    let start = Instant::now();
    let mut buf = vec![0u8; 65536];
    loop {
        if a.count.is_some_and(|c| live.packets() >= c) {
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
            Ok(n) => {
                if let Some(r) = &mut record {
                    r.write_all(&buf[..n])
                        .map_err(|e| format!("--record: {e}"))?;
                }
                live.push(&a.stream, &buf[..n], &mut sink);
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(format!("recv: {e}")),
        }
    }
    if let Some(mut r) = record {
        r.flush().map_err(|e| format!("--record: {e}"))?;
    }
    let (framing, summary) = live.finish(&a.stream, &mut sink);
    conclude(&a.stream, framing, sink, &summary)
}

/// `ground export`.
pub fn export(a: &ExportArgs) -> Result<(), String> {
    let text = a.format.generate();
    match &a.out {
        Some(p) => std::fs::write(p, text).map_err(|e| format!("{}: {e}", p.display())),
        None => args::print(&text),
    }
}

/// Builds the command `name` from `FIELD=VALUE` arguments.
pub fn build_command(name: &str, assignments: &[String]) -> Result<Telecommand, String> {
    let def = find_command(name)?;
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
            // A code field also takes the code's name (`mode=Track`).
            let code = names::field_codes(def.name, f.name).and_then(|l| {
                names::enumeration(l)
                    .into_iter()
                    .find(|(_, n)| n.eq_ignore_ascii_case(s))
                    .map(|(c, _)| c.to_string())
            });
            let text = code.as_deref().unwrap_or(s);
            let bytes = encode_value(f.ty, text).ok_or(format!(
                "{k}: '{s}' is not a {} value{}",
                f.ty.mavlink_name(),
                code_choices(def.name, f.name)
            ))?;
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

/// ` (one of Init=0, Acquire=1, ...)` for a code field, else nothing.
fn code_choices(command: &str, field: &str) -> String {
    names::field_codes(command, field).map_or(String::new(), |l| {
        let list: Vec<String> = names::enumeration(l)
            .into_iter()
            .map(|(c, n)| format!("{n}={c}"))
            .collect();
        format!(" (one of {})", list.join(", "))
    })
}

fn find_command(name: &str) -> Result<&'static CommandDef, String> {
    COMMANDS
        .iter()
        .find(|c| c.name.eq_ignore_ascii_case(name) || kebab(c.name) == name)
        .ok_or(format!(
            "unknown telecommand '{name}' (`ground command list` lists them)"
        ))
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

/// The command line of one telecommand (`ground command NAME ...`), built from its catalog
/// entry so its `--help` lists the fields.
fn telecommand_cli(def: &CommandDef) -> clap::Command {
    let name = kebab(def.name);
    let mut fields = String::from("Fields (arrays comma-separated):\n");
    for f in def.fields {
        let ty = if f.is_array {
            format!("{}[{}]", f.ty.mavlink_name(), f.count)
        } else {
            f.ty.mavlink_name().to_string()
        };
        let unit = if f.unit.is_empty() {
            String::new()
        } else {
            format!(" [{}]", f.unit)
        };
        fields += &format!(
            "  {}={ty}{unit}  {}{}\n",
            f.name,
            f.description,
            code_choices(def.name, f.name)
        );
    }
    if def.fields.is_empty() {
        fields = "No fields.\n".into();
    }
    let cmd = TcOpts::augment_args(clap::Command::new(name.clone()));
    // After the options, so the command's own text replaces TcOpts' doc comment.
    cmd.bin_name(format!("ground command {name}"))
        .about(format!(
            "{} (code 0x{:02X})",
            def.description.trim(),
            def.code
        ))
        .arg(
            clap::Arg::new("fields")
                .value_name("FIELD=VALUE")
                .num_args(0..)
                .help("The command's fields"),
        )
        .after_help(fields)
}

/// `ground command`.
pub fn command(cmd: &CommandCmd) -> Result<(), String> {
    match cmd {
        CommandCmd::List => list_commands(),
        CommandCmd::CalUpload {
            table,
            config,
            opts,
        } => {
            let path = table.display();
            let table = std::fs::read(table).map_err(|e| format!("{path}: {e}"))?;
            if let Err(e) = check_table(&table, config.as_deref()) {
                if !opts.force || table.is_empty() || table.len() > MAX_ENCODABLE_TABLE {
                    return Err(format!("{path}: {e}"));
                }
                eprintln!("{path}: {e} (sent anyway: --force)");
            }
            let (begin, chunks) = telemetry::calibration::upload_chunks(&table);
            let mut v = vec![Telecommand::from(begin)];
            v.extend(chunks.map(Telecommand::from));
            v.push(telemetry::tc::CalUploadCommit {}.into());
            send(&v, opts)
        }
        CommandCmd::Named(words) => {
            let Some(name) = words.first() else {
                return Err("expected a telecommand name".into());
            };
            // A name or field the catalog does not know is a usage error (exit 2).
            let def = find_command(name).unwrap_or_else(|e| args::exit_message(&e));
            let m = telecommand_cli(def)
                .try_get_matches_from(words)
                .unwrap_or_else(|e| args::exit_usage(&e));
            let opts = TcOpts::from_arg_matches(&m).unwrap_or_else(|e| args::exit_usage(&e));
            let fields: Vec<String> = m
                .get_many::<String>("fields")
                .map(|v| v.cloned().collect())
                .unwrap_or_default();
            let tc = build_command(def.name, &fields).unwrap_or_else(|e| {
                args::exit_message(&format!(
                    "{e} (`ground command {name} --help` lists its fields)"
                ))
            });
            send(&[tc], &opts)
        }
    }
}

fn list_commands() -> Result<(), String> {
    let mut text = String::new();
    for c in COMMANDS {
        let fields: Vec<String> = c
            .fields
            .iter()
            .map(|f| {
                if f.is_array {
                    format!("{}=v,..x{}", f.name, f.count)
                } else if let Some(l) = names::field_codes(c.name, f.name) {
                    let list: Vec<String> =
                        names::enumeration(l).into_iter().map(|(_, n)| n).collect();
                    format!("{}={}", f.name, list.join("|"))
                } else {
                    format!("{}=V", f.name)
                }
            })
            .collect();
        // The catalog's descriptions point at the code enum; here the names say it.
        let description = c.description.trim().replace(" (crate::codes::Mode)", "");
        text += &format!(
            "{:<20} 0x{:02X}  {}  {}\n",
            kebab(c.name),
            c.code,
            fields.join(" "),
            description
        );
    }
    args::print(&text)
}

/// The largest table the upload commands can describe at all (16-bit chunk count).
const MAX_ENCODABLE_TABLE: usize = u16::MAX as usize * telemetry::CAL_CHUNK_LEN;

/// Checks a table as the flight side will: it fits the app's upload buffer, decodes as a
/// unit table file (magic, version, length, CRC-32, contents in range), and, given an app
/// configuration, a sensor there has its unit id (else the app nacks the commit).
pub fn check_table(table: &[u8], config: Option<&std::path::Path>) -> Result<(), String> {
    use calibration_fit::table_file;
    // The app's upload buffer holds one table file (fsw-core `MAX_TABLE_LEN`).
    let cap = table_file::MAX_FILE_LEN;
    if table.is_empty() || table.len() > cap {
        return Err(format!(
            "a table of {} bytes cannot be uploaded: the app's upload buffer takes 1 to {cap} bytes",
            table.len()
        ));
    }
    let file = table_file::decode(table)
        .map_err(|e| format!("not a unit table the app would accept: {e}"))?;
    let Some(path) = config else {
        return Ok(());
    };
    let ids = config_unit_ids(path)?;
    if !ids.contains(&i64::from(file.unit_id)) {
        return Err(format!(
            "unit id {} matches no sensor of {} (unit ids {ids:?}): the app would nack the commit",
            file.unit_id,
            path.display()
        ));
    }
    Ok(())
}

/// The `sensors[].unit_id` of an app configuration file.
fn config_unit_ids(path: &std::path::Path) -> Result<Vec<i64>, String> {
    let p = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{p}: {e}"))?;
    let v: toml::Table = toml::from_str(&text).map_err(|e| format!("{p}: {e}"))?;
    let sensors = v
        .get("sensors")
        .and_then(toml::Value::as_array)
        .ok_or_else(|| format!("{p}: no [[sensors]] with a unit_id"))?;
    sensors
        .iter()
        .enumerate()
        .map(|(i, s)| {
            s.get("unit_id")
                .and_then(toml::Value::as_integer)
                .ok_or_else(|| format!("{p}: sensors[{i}].unit_id: missing or not a whole number"))
        })
        .collect()
}

/// Why the flight side would reject `c`, beyond the argument checks both sides share.
fn flight_rejects(c: &Telecommand) -> Option<String> {
    if let Err(e) = c.validate() {
        return Some(format!("{e:?}"));
    }
    match c {
        Telecommand::SetMode(m) if m.mode == telemetry::codes::Mode::Fault.code() => {
            Some("Fault cannot be commanded: the app enters it only on a fault condition".into())
        }
        _ => None,
    }
}

/// Encodes `cmds` with consecutive sequence counts and sends them where `o` says.
fn send(cmds: &[Telecommand], o: &TcOpts) -> Result<(), String> {
    let mut bytes = Vec::new();
    for (i, c) in cmds.iter().enumerate() {
        if let Some(why) = flight_rejects(c) {
            if !o.force {
                return Err(format!(
                    "the flight side would reject {}: {why} (use --force to send anyway)",
                    c.name()
                ));
            }
        }
        let mut buf = [0u8; MAX_PACKET_LEN];
        let seq = (o.seq as usize + i) as u16 & telemetry::ccsds::SEQ_COUNT_MASK;
        let n = encode_tc(c, o.apid, seq, &mut buf).map_err(|e| format!("{e:?}"))?;
        bytes.push(buf[..n].to_vec());
    }
    if let Some(addr) = &o.udp {
        let sock = UdpSocket::bind("0.0.0.0:0").map_err(|e| e.to_string())?;
        for p in &bytes {
            sock.send_to(p, addr)
                .map_err(|e| format!("send udp://{addr}: {e}"))?;
        }
    } else if let Some(path) = &o.out {
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .append(o.append)
            .truncate(!o.append)
            .open(path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        for p in &bytes {
            f.write_all(p)
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
    } else {
        let text: String = bytes
            .iter()
            .map(|p| p.iter().map(|b| format!("{b:02x}")).collect::<String>() + "\n")
            .collect();
        args::print(&text)?;
    }
    eprintln!("{} telecommand packet(s) built", bytes.len());
    Ok(())
}

/// `ground plot`.
pub fn plot(a: &PlotArgs) -> Result<(), String> {
    let (input, out) = (&a.input, &a.out);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let data = std::fs::read(input).map_err(|e| format!("{input}: {e}"))?;
    let mut msgs: Vec<TmMessage> = Vec::new();
    let sample = &data[..data.len().min(DETECT_LEN)];
    let framing = a
        .framing
        .map_or_else(|| detect_framing(sample, None), Framing::from);
    let summary = decode_all(framing, None, &data, &mut |d| {
        if let Item::Tm {
            message: Some(message),
            ..
        } = d.item
        {
            msgs.push(message)
        }
    });
    eprint!("{summary}");
    let written = crate::plots::write_all(&msgs, out)?;
    let list: String = written
        .iter()
        .map(|p| format!("{}\n", p.display()))
        .collect();
    args::print(&list)?;
    if written.is_empty() {
        return Err(
            "nothing to plot (no navigation, GLSDC, health or housekeeping packets)".into(),
        );
    }
    Ok(())
}

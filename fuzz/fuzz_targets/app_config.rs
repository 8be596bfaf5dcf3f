//! `fsw-app run --config`: the configuration file laid over the default for a number of
//! `--sensor` devices (`fsw_app::config::load`, exactly what the bench run calls).
//!
//! Two kinds of input. A first byte of 0xFF: the rest are `arbitrary` choices that build a
//! file from the configuration's real field names (taken from the four-sensor default
//! written as TOML): start empty or from the whole default, set any field or table to a
//! value of any type (the default's own value nudged, edge integers, floats with NaN and
//! infinities, strings, arrays), remove fields, grow or shrink the arrays of tables, or
//! misspell a key, for 0 to 5 devices. Anything else: the bytes are the file's text
//! (seeds: `fsw-app/config/*.toml`, the default printed for 1 to 4 sensors), for two
//! devices.
//!
//! Checks: a refusal's message is one line, names the file (or, for a device count the
//! app cannot hold, says so), and is words, not a Debug dump. An accepted configuration passes `AppConfig::validate`, has one sensor per
//! device, survives a TOML round trip unchanged, boots an `App` (a configuration that
//! validates but cannot boot is a hole in the validator, not a worded boot error: the
//! bench run reports it only after opening every device), and runs two seconds of ticks
//! (at most 500) with silent sensors whose every telemetry packet re-encodes with finite fields.
#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use fsw_app::config::{self, ConfigError};
use fsw_core::hal::{MonotonicClock, NoChaserRate, NoTelecommands, NoWatchdog, TelemetrySink};
use fsw_core::{App, AppConfig, Io};
use libfuzzer_sys::fuzz_target;
use relnav_fuzz::port::MemPort;
use std::cell::Cell;
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;
use toml::Value;

static ACCEPTED: AtomicBool = AtomicBool::new(false);
static ACCEPTED_BUILT: AtomicBool = AtomicBool::new(false);
static ACCEPTED_NOT_DEFAULT: AtomicBool = AtomicBool::new(false);

/// Where a field is: keys and array indices.
#[derive(Clone, Debug)]
enum Seg {
    Key(String),
    Index(usize),
}

/// The default for the most sensors as TOML, and the path of every table, array and
/// value in it.
fn fields() -> &'static (Value, Vec<Vec<Seg>>) {
    static FIELDS: OnceLock<(Value, Vec<Vec<Seg>>)> = OnceLock::new();
    FIELDS.get_or_init(|| {
        let cfg = config::default_config(fsw_core::MAX_SENSORS, fsw_core::TmFraming::Ccsds)
            .expect("the default for the most sensors");
        let doc = Value::try_from(&cfg).expect("the default as TOML");
        let mut paths = Vec::new();
        collect(&doc, &mut Vec::new(), &mut paths);
        (doc, paths)
    })
}

fn collect(v: &Value, at: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    if !at.is_empty() {
        out.push(at.clone());
    }
    let children: Vec<(Seg, &Value)> = match v {
        Value::Table(t) => t.iter().map(|(k, v)| (Seg::Key(k.clone()), v)).collect(),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, v)| (Seg::Index(i), v))
            .collect(),
        _ => Vec::new(),
    };
    for (seg, child) in children {
        at.push(seg);
        collect(child, at, out);
        at.pop();
    }
}

/// A value of any type.
#[derive(Arbitrary, Debug)]
enum NewValue {
    /// The default's value here, nudged (numbers by a step, booleans flipped).
    Nudged(i8),
    /// An integer at or near an edge.
    Edge(u8, i8),
    Int(i64),
    Float(f64),
    Bool(bool),
    Str(String),
    Ints(Vec<i64>),
    Floats(Vec<f64>),
    /// An empty table (or an array of this many empty tables).
    Tables(u8),
    /// The field removed.
    Remove,
}

const EDGES: [i64; 12] = [
    0,
    1,
    -1,
    255,
    256,
    65_535,
    65_536,
    u32::MAX as i64,
    1 << 32,
    i64::MAX,
    i64::MIN,
    115_200,
];

#[derive(Arbitrary, Debug)]
struct Edit {
    /// Which field (modulo the paths).
    field: u16,
    value: NewValue,
    /// Misspell the last key instead of setting it.
    typo: bool,
}

#[derive(Arbitrary, Debug)]
struct Built {
    /// `--sensor` devices (modulo MAX_SENSORS + 2: none and one too many included).
    devices: u8,
    /// Start from the whole default instead of an empty file.
    full: bool,
    edits: Vec<Edit>,
}

fn nudge(old: Option<&Value>, step: i8) -> Value {
    match old {
        Some(Value::Integer(i)) => Value::Integer(i.saturating_add(i64::from(step))),
        Some(Value::Float(f)) => Value::Float(f + f64::from(step) * 0.1 * f.abs().max(1e-3)),
        Some(Value::Boolean(b)) => Value::Boolean(!b),
        Some(Value::Array(a)) => {
            let n = usize::from(step.unsigned_abs()) % (a.len() + 2);
            Value::Array(a.iter().cycle().take(n).cloned().collect())
        }
        Some(other) => other.clone(),
        None => Value::Integer(i64::from(step)),
    }
}

fn new_value(v: NewValue, old: Option<&Value>) -> Option<Value> {
    Some(match v {
        NewValue::Nudged(step) => nudge(old, step),
        NewValue::Edge(i, d) => {
            Value::Integer(EDGES[usize::from(i) % EDGES.len()].saturating_add(i64::from(d)))
        }
        NewValue::Int(i) => Value::Integer(i),
        NewValue::Float(f) => Value::Float(f),
        NewValue::Bool(b) => Value::Boolean(b),
        NewValue::Str(s) => Value::String(s),
        NewValue::Ints(a) => Value::Array(a.into_iter().map(Value::Integer).collect()),
        NewValue::Floats(a) => Value::Array(a.into_iter().map(Value::Float).collect()),
        NewValue::Tables(0) => Value::Table(Default::default()),
        NewValue::Tables(n) => Value::Array(
            (0..n % 8)
                .map(|_| Value::Table(Default::default()))
                .collect(),
        ),
        NewValue::Remove => return None,
    })
}

/// The slot of `seg` in `v`, made a table or an array (of empty tables, long enough) if
/// it is not one.
fn child<'a>(v: &'a mut Value, seg: &Seg) -> &'a mut Value {
    match seg {
        Seg::Key(k) => {
            if !v.is_table() {
                *v = Value::Table(Default::default());
            }
            v.as_table_mut()
                .expect("made a table above")
                .entry(k.clone())
                .or_insert(Value::Table(Default::default()))
        }
        Seg::Index(i) => {
            if !v.is_array() {
                *v = Value::Array(Vec::new());
            }
            let a = v.as_array_mut().expect("made an array above");
            while a.len() <= *i {
                a.push(Value::Table(Default::default()));
            }
            &mut a[*i]
        }
    }
}

fn apply(doc: &mut Value, edit: Edit) {
    let (default, paths) = fields();
    let path = &paths[usize::from(edit.field) % paths.len()];
    let (last, parents) = path.split_last().expect("paths are not empty");
    let old = path.iter().try_fold(default, |v, s| match s {
        Seg::Key(k) => v.get(k.as_str()),
        Seg::Index(i) => v.get(*i),
    });
    let value = new_value(edit.value, old);
    let parent = parents.iter().fold(doc, |v, s| child(v, s));
    match (last, value) {
        (Seg::Key(k), _) if edit.typo => {
            if let Some(t) = parent.as_table_mut() {
                let v = t.remove(k).unwrap_or(Value::Integer(1));
                t.insert(format!("{k}_"), v);
            }
        }
        (Seg::Key(k), None) => {
            if let Some(t) = parent.as_table_mut() {
                t.remove(k);
            }
        }
        (Seg::Index(i), None) => {
            if let Some(a) = parent.as_array_mut() {
                a.truncate(*i);
            }
        }
        (seg, Some(v)) => *child(parent, seg) = v,
    }
}

/// The file text and the device count an input stands for.
fn input(data: &[u8]) -> Option<(String, usize)> {
    match data.split_first() {
        Some((0xFF, rest)) => {
            let b = Built::arbitrary(&mut Unstructured::new(rest)).ok()?;
            let mut doc = if b.full {
                fields().0.clone()
            } else {
                Value::Table(Default::default())
            };
            for e in b.edits {
                apply(&mut doc, e);
            }
            let devices = usize::from(b.devices) % (fsw_core::MAX_SENSORS + 2);
            // A document TOML cannot write (say a key no TOML spelling holds) is no file.
            Some((toml::to_string(&doc).ok()?, devices))
        }
        // `run` reads the file with read_to_string: a file that is not UTF-8 never
        // reaches the parser.
        _ => Some((String::from_utf8(data.to_vec()).ok()?, 2)),
    }
}

fn check_refusal(e: &ConfigError, devices: usize) {
    let m = e.to_string();
    // A device count the app cannot hold is refused before the file is read, in words
    // about the devices; every other refusal is about the file and names it.
    let holdable = (1..=fsw_core::MAX_SENSORS).contains(&devices);
    assert_eq!(
        matches!(e, ConfigError::SensorCount { found } if *found == devices),
        !holdable,
        "{m}"
    );
    assert!(
        !holdable || m.starts_with("fuzz.toml"),
        "names no file: {m}"
    );
    assert!(!m.contains('\n'), "more than one line: {m}");
    assert!(m.len() > "fuzz.toml: ".len(), "no reason: {m}");
    for dump in ["Error {", "Error(", "Some(", "None", "{ ", "\\\""] {
        assert!(!m.contains(dump), "Debug dump ({dump}) in: {m}");
    }
}

/// Telemetry of the app: every packet checked as it is sent.
struct Checked(fsw_core::TmFraming);

impl TelemetrySink for Checked {
    fn send(&mut self, packet: &[u8]) -> bool {
        relnav_fuzz::tm::check(self.0, packet);
        true
    }
}

struct StepClock(Cell<u64>);

impl MonotonicClock for StepClock {
    fn now_us(&self) -> u64 {
        self.0.get()
    }
}

/// Boots the app on `cfg` and runs two seconds of ticks (at most 500) with sensors that
/// never answer.
fn boot_and_tick(cfg: &AppConfig) {
    let framing = cfg.telemetry.framing;
    let period = cfg.rates.base_period_us();
    // At most 500 ticks, so a 1000 Hz configuration costs no more than a 250 Hz one.
    let ticks = (2_000_000 / period.max(1)).min(500);
    let mut ports: Vec<MemPort> = (0..cfg.sensors.len()).map(|_| MemPort::new(64)).collect();
    let mut app = App::new(cfg.clone(), &[])
        .unwrap_or_else(|e| panic!("validated, but the app does not boot: {e}"));
    let clock = StepClock(Cell::new(0));
    let mut sink = Checked(framing);
    for k in 0..ticks {
        clock.0.set(k * period);
        let mut io = Io {
            ports: &mut ports,
            telemetry: &mut sink,
            commands: &mut NoTelecommands,
            gyro: &mut NoChaserRate,
            watchdog: &mut NoWatchdog,
        };
        app.tick(&clock, &mut io);
    }
}

fuzz_target!(|data: &[u8]| {
    relnav_fuzz::exec();
    let Some((text, devices)) = input(data) else {
        return;
    };
    let cfg = match config::load(&text, "fuzz.toml", devices) {
        Ok(c) => c,
        Err(e) => return check_refusal(&e, devices),
    };
    relnav_fuzz::milestone("configuration accepted", &ACCEPTED);
    if data.first() == Some(&0xFF) {
        relnav_fuzz::milestone("built configuration accepted", &ACCEPTED_BUILT);
    }
    if config::default_config(devices, cfg.telemetry.framing).as_ref() != Ok(&cfg) {
        relnav_fuzz::milestone(
            "configuration other than the default accepted",
            &ACCEPTED_NOT_DEFAULT,
        );
    }
    assert_eq!(cfg.validate(), Ok(()), "accepted but invalid");
    assert_eq!(cfg.sensors.len(), devices, "one sensor per device");
    let again = config::config_to_toml(&cfg).expect("an accepted configuration writes");
    assert_eq!(
        config::load(&again, "again.toml", devices).as_ref(),
        Ok(&cfg),
        "TOML round trip"
    );
    boot_and_tick(&cfg);
});

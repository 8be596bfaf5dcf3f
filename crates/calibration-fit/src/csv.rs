//! The characterization-apparatus (CTA) data file: a documented CSV format, its writer, a
//! validating reader that names the line and column of every error, and the reduction of
//! raw samples to the 100-sample means the fit consumes (section IV.D.2, eq 5.26).
//!
//! Format (full description in `docs/calibration.md`): lines starting with `#` are
//! comments, the first other line is the header, which must list exactly [`COLUMNS`] in
//! that order. Each data row is either one raw sample (`count` = 1, the `*_std_raw` and
//! `xy_corr` fields empty) or the mean of `count` samples with their sample standard
//! deviations and X/Y correlation (empty standard deviations are allowed: the fit then
//! falls back to the noise model of eq 5.8). Rows with the same key (session, level,
//! height, LED, power, frequency, autocalibration) are pooled, so raw and mean rows may be
//! mixed and a long scan may be split.

use std::collections::BTreeMap;
use std::fmt;
use std::io::{self, Write};

use nav_types::{FrequencyId, SensitivityLevel};

/// The header, in order.
pub const COLUMNS: [&str; 19] = [
    "session",
    "sensitivity",
    "height_in",
    "led_id",
    "led_x_in",
    "led_y_in",
    "led_z_in",
    "led_power",
    "led_p0",
    "frequency_hz",
    "autocal",
    "count",
    "x_raw",
    "y_raw",
    "i_raw",
    "x_std_raw",
    "y_std_raw",
    "i_std_raw",
    "xy_corr",
];

/// First comment line written by [`write_csv`]; identifies the format version.
pub const FORMAT_LINE: &str = "# northstar-cta-csv v1";

/// The CTA's two LED drive resistors (section IV.D.1: 360 ohm high, 1000 ohm low).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum LedPower {
    /// 360 ohm resistor.
    High,
    /// 1000 ohm resistor.
    Low,
}

impl LedPower {
    /// The CSV token.
    pub fn token(self) -> &'static str {
        match self {
            Self::High => "high",
            Self::Low => "low",
        }
    }
}

/// One CSV data row: one raw sample or the statistics of `count` samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CtaRow {
    /// Power-cycle session: every power cycle of the sensor starts a new one (eq 5.9).
    pub session: u32,
    /// Sensitivity level in force.
    pub level: SensitivityLevel,
    /// Apparatus (LED plate) height, inches.
    pub height_in: f64,
    /// LED index on the array (0-399 for the 4 x 100 CTA; any u16 for other rigs).
    pub led_id: u16,
    /// LED position in the N frame, inches.
    pub led_n_in: [f64; 3],
    /// Drive setting.
    pub power: LedPower,
    /// LED power P0 in model units (on axis and boresight, I_model = P0 / r_in^2).
    pub led_p0: f64,
    /// Modulation frequency, Table XXV.
    pub frequency: FrequencyId,
    /// Autocalibration flag of the sensor (Table XII).
    pub autocal: bool,
    /// Number of samples this row summarises (1 = a raw sample).
    pub count: u32,
    /// Raw X, Y, I (mean if `count` > 1).
    pub xyi_raw: [f64; 3],
    /// Sample standard deviations of X, Y, I, if given.
    pub std_raw: Option<[f64; 3]>,
    /// Sample correlation of X and Y, if given.
    pub xy_corr: Option<f64>,
}

/// A CSV error with its place: 1-based line and column (column 0 = the whole line).
#[derive(Clone, Debug, PartialEq)]
pub struct CsvError {
    /// 1-based line number in the file.
    pub line: usize,
    /// 1-based column number, 0 when the error concerns the whole line.
    pub column: usize,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for CsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.column == 0 {
            write!(f, "line {}: {}", self.line, self.message)
        } else {
            let name = COLUMNS.get(self.column - 1).copied().unwrap_or("?");
            write!(
                f,
                "line {}, column {} ({}): {}",
                self.line, self.column, name, self.message
            )
        }
    }
}

impl std::error::Error for CsvError {}

/// Writes the header and rows. Numbers use Rust's shortest round-trip formatting, so a
/// write/read round trip is exact and the output is byte-deterministic.
pub fn write_csv<W: Write>(out: &mut W, rows: &[CtaRow]) -> io::Result<()> {
    // The format line is a comment, outside the CSV grammar; the csv crate writes the rest.
    writeln!(out, "{FORMAT_LINE}")?;
    let mut w = csv::WriterBuilder::new().from_writer(out);
    w.write_record(COLUMNS).map_err(io_error)?;
    for r in rows {
        w.write_record(row_fields(r)).map_err(io_error)?;
    }
    w.flush()
}

/// A csv error as the I/O error it wraps (writing plain fields can fail no other way).
fn io_error(e: csv::Error) -> io::Error {
    let text = e.to_string();
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        _ => io::Error::other(text),
    }
}

/// The 19 fields of a row, in [`COLUMNS`] order; absent statistics are empty fields.
fn row_fields(r: &CtaRow) -> [String; 19] {
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    let sd = r.std_raw;
    [
        r.session.to_string(),
        r.level.number().to_string(),
        r.height_in.to_string(),
        r.led_id.to_string(),
        r.led_n_in[0].to_string(),
        r.led_n_in[1].to_string(),
        r.led_n_in[2].to_string(),
        r.power.token().to_string(),
        r.led_p0.to_string(),
        r.frequency.hz().to_string(),
        u8::from(r.autocal).to_string(),
        r.count.to_string(),
        r.xyi_raw[0].to_string(),
        r.xyi_raw[1].to_string(),
        r.xyi_raw[2].to_string(),
        opt(sd.map(|s| s[0])),
        opt(sd.map(|s| s[1])),
        opt(sd.map(|s| s[2])),
        opt(r.xy_corr),
    ]
}

/// Parses a whole CTA CSV file, validating every field.
pub fn parse_csv(text: &str) -> Result<Vec<CtaRow>, CsvError> {
    let mut rows = Vec::new();
    let mut header_seen = false;
    for (idx, raw_line) in text.lines().enumerate() {
        let line_no = idx + 1;
        let line = raw_line.trim_end_matches('\r');
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        if !header_seen {
            check_header(line, line_no)?;
            header_seen = true;
            continue;
        }
        rows.push(parse_row(line, line_no)?);
    }
    if !header_seen {
        return Err(CsvError {
            line: 1,
            column: 0,
            message: "no header line (expected the columns of the CTA CSV format)".into(),
        });
    }
    Ok(rows)
}

fn check_header(line: &str, line_no: usize) -> Result<(), CsvError> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    for (i, want) in COLUMNS.iter().enumerate() {
        match fields.get(i) {
            Some(got) if got == want => {}
            Some(got) => {
                return Err(CsvError {
                    line: line_no,
                    column: i + 1,
                    message: format!("header: expected '{want}', found '{got}'"),
                })
            }
            None => {
                return Err(CsvError {
                    line: line_no,
                    column: i + 1,
                    message: format!("header: missing column '{want}'"),
                })
            }
        }
    }
    if fields.len() > COLUMNS.len() {
        return Err(CsvError {
            line: line_no,
            column: COLUMNS.len() + 1,
            message: format!(
                "header: unexpected extra column '{}'",
                fields[COLUMNS.len()]
            ),
        });
    }
    Ok(())
}

/// Field accessor that knows where it is.
struct Fields<'a> {
    fields: Vec<&'a str>,
    line: usize,
}

impl<'a> Fields<'a> {
    fn err(&self, col: usize, message: impl Into<String>) -> CsvError {
        CsvError {
            line: self.line,
            column: col + 1,
            message: message.into(),
        }
    }

    fn get(&self, col: usize) -> &'a str {
        self.fields.get(col).copied().unwrap_or("")
    }

    fn u64_in(&self, col: usize, max: u64) -> Result<u64, CsvError> {
        let s = self.get(col);
        let v: u64 = s
            .parse()
            .map_err(|_| self.err(col, format!("'{s}' is not a non-negative integer")))?;
        if v > max {
            return Err(self.err(col, format!("{v} exceeds the maximum {max}")));
        }
        Ok(v)
    }

    fn f64_finite(&self, col: usize) -> Result<f64, CsvError> {
        let s = self.get(col);
        let v: f64 = s
            .parse()
            .map_err(|_| self.err(col, format!("'{s}' is not a number")))?;
        if !v.is_finite() {
            return Err(self.err(col, format!("'{s}' is not finite")));
        }
        Ok(v)
    }

    fn f64_range(&self, col: usize, lo: f64, hi: f64) -> Result<f64, CsvError> {
        let v = self.f64_finite(col)?;
        if v < lo || v > hi {
            return Err(self.err(col, format!("{v} is outside [{lo}, {hi}]")));
        }
        Ok(v)
    }

    fn opt_f64_range(&self, col: usize, lo: f64, hi: f64) -> Result<Option<f64>, CsvError> {
        if self.get(col).is_empty() {
            Ok(None)
        } else {
            self.f64_range(col, lo, hi).map(Some)
        }
    }
}

/// Raw output ranges: X, Y are i16, I is u16 (section IV.B).
const XY_RAW_MIN: f64 = -32768.0;
const XY_RAW_MAX: f64 = 32767.0;
const I_RAW_MAX: f64 = 65535.0;

fn parse_row(line: &str, line_no: usize) -> Result<CtaRow, CsvError> {
    let f = Fields {
        fields: line.split(',').map(str::trim).collect(),
        line: line_no,
    };
    if f.fields.len() != COLUMNS.len() {
        return Err(CsvError {
            line: line_no,
            column: 0,
            message: format!(
                "expected {} fields, found {}",
                COLUMNS.len(),
                f.fields.len()
            ),
        });
    }
    let session = f.u64_in(0, u64::from(u32::MAX))? as u32;
    let level_n = f.u64_in(1, 255)? as u8;
    let level = SensitivityLevel::from_number(level_n)
        .ok_or_else(|| f.err(1, format!("sensitivity {level_n} is not 1-4")))?;
    let height_in = f.f64_range(2, 0.0, 1.0e3)?;
    if height_in <= 0.0 {
        return Err(f.err(2, "height must be positive"));
    }
    let led_id = f.u64_in(3, u64::from(u16::MAX))? as u16;
    let led_n_in = [
        f.f64_range(4, -1.0e3, 1.0e3)?,
        f.f64_range(5, -1.0e3, 1.0e3)?,
        f.f64_range(6, -1.0e3, 1.0e3)?,
    ];
    if led_n_in[2] <= 0.0 {
        return Err(f.err(6, "the LED must be above the sensor board (z > 0)"));
    }
    let power = match f.get(7) {
        "high" => LedPower::High,
        "low" => LedPower::Low,
        other => return Err(f.err(7, format!("'{other}' is not 'high' or 'low'"))),
    };
    let led_p0 = f.f64_range(8, 0.0, 1.0e9)?;
    if led_p0 <= 0.0 {
        return Err(f.err(8, "LED power P0 must be positive"));
    }
    let hz = f.u64_in(9, u64::from(u16::MAX))? as u16;
    let frequency = FrequencyId::from_hz(hz)
        .ok_or_else(|| f.err(9, format!("{hz} Hz is not a Table XXV frequency")))?;
    let autocal = match f.get(10) {
        "0" => false,
        "1" => true,
        other => return Err(f.err(10, format!("'{other}' is not 0 or 1"))),
    };
    let count = f.u64_in(11, u64::from(u32::MAX))? as u32;
    if count == 0 {
        return Err(f.err(11, "count must be at least 1"));
    }
    let xyi_raw = [
        f.f64_range(12, XY_RAW_MIN, XY_RAW_MAX)?,
        f.f64_range(13, XY_RAW_MIN, XY_RAW_MAX)?,
        f.f64_range(14, 0.0, I_RAW_MAX)?,
    ];
    let sds = [
        f.opt_f64_range(15, 0.0, 1.0e6)?,
        f.opt_f64_range(16, 0.0, 1.0e6)?,
        f.opt_f64_range(17, 0.0, 1.0e6)?,
    ];
    let std_raw = match sds {
        [Some(a), Some(b), Some(c)] => Some([a, b, c]),
        [None, None, None] => None,
        _ => {
            let col = sds.iter().position(Option::is_none).unwrap_or(0) + 15;
            return Err(f.err(col, "give all three standard deviations or none"));
        }
    };
    let xy_corr = f.opt_f64_range(18, -1.0, 1.0)?;
    if count == 1 && (std_raw.is_some() || xy_corr.is_some()) {
        let col = if std_raw.is_some() { 15 } else { 18 };
        return Err(f.err(col, "a raw sample (count 1) has no standard deviation"));
    }
    if xy_corr.is_some() && std_raw.is_none() {
        return Err(f.err(18, "xy_corr needs the standard deviations"));
    }
    Ok(CtaRow {
        session,
        level,
        height_in,
        led_id,
        led_n_in,
        power,
        led_p0,
        frequency,
        autocal,
        count,
        xyi_raw,
        std_raw,
        xy_corr,
    })
}

/// The key that identifies one LED observation (one point of eq 5.26).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct PointKey {
    /// Sensitivity level.
    pub level: SensitivityLevel,
    /// Power-cycle session.
    pub session: u32,
    /// Height, as f64 bits (exact equality; heights are written, not computed).
    height_bits: u64,
    /// Drive setting.
    pub power: LedPower,
    /// LED index.
    pub led_id: u16,
    /// Modulation frequency.
    pub frequency: FrequencyId,
    /// Autocalibration flag.
    pub autocal: bool,
}

impl PointKey {
    /// Height in inches.
    pub fn height_in(&self) -> f64 {
        f64::from_bits(self.height_bits)
    }
}

/// One observation after pooling: the sample mean and covariance of X, Y, I.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanPoint {
    /// Identity.
    pub key: PointKey,
    /// LED position in the N frame, inches.
    pub led_n_in: [f64; 3],
    /// LED power P0, model units.
    pub led_p0: f64,
    /// Number of samples pooled.
    pub count: u32,
    /// Sample means of X, Y, I (raw units).
    pub mean_raw: [f64; 3],
    /// Sample (co)variances of single samples: [var X, var Y, var I, cov XY], if known
    /// (None when a pooled row carried no standard deviations or count < 2).
    pub sample_cov_raw: Option<[f64; 4]>,
}

/// Running pooled moments (Chan et al. parallel update).
#[derive(Clone, Copy)]
struct Pool {
    first_line: usize,
    led_n_in: [f64; 3],
    led_p0: f64,
    n: f64,
    mean: [f64; 3],
    m2: [f64; 3],
    cxy: f64,
    moments_known: bool,
}

fn row_moments(r: &CtaRow) -> ([f64; 3], f64, bool) {
    let n1 = f64::from(r.count) - 1.0;
    match r.std_raw {
        Some(sd) => {
            let m2 = [sd[0] * sd[0] * n1, sd[1] * sd[1] * n1, sd[2] * sd[2] * n1];
            let cxy = r.xy_corr.unwrap_or(0.0) * sd[0] * sd[1] * n1;
            (m2, cxy, true)
        }
        None => ([0.0; 3], 0.0, r.count == 1),
    }
}

/// Pools rows into per-LED means, in key order (deterministic). Rows with one key must
/// agree on LED position and power P0; a mismatch is reported at the later line.
/// `lines` gives each row's line number for errors (pass `None` for generated rows).
pub fn pool_rows(rows: &[CtaRow], lines: Option<&[usize]>) -> Result<Vec<MeanPoint>, CsvError> {
    let mut map: BTreeMap<PointKey, Pool> = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        let line = lines.and_then(|l| l.get(i).copied()).unwrap_or(i + 1);
        let key = PointKey {
            level: r.level,
            session: r.session,
            height_bits: r.height_in.to_bits(),
            power: r.power,
            led_id: r.led_id,
            frequency: r.frequency,
            autocal: r.autocal,
        };
        let (m2, cxy, known) = row_moments(r);
        let nb = f64::from(r.count);
        match map.get_mut(&key) {
            None => {
                map.insert(
                    key,
                    Pool {
                        first_line: line,
                        led_n_in: r.led_n_in,
                        led_p0: r.led_p0,
                        n: nb,
                        mean: r.xyi_raw,
                        m2,
                        cxy,
                        moments_known: known,
                    },
                );
            }
            Some(p) => {
                if p.led_n_in != r.led_n_in {
                    return Err(CsvError {
                        line,
                        column: 5,
                        message: format!(
                            "LED {} position differs from line {} for the same key",
                            r.led_id, p.first_line
                        ),
                    });
                }
                if p.led_p0 != r.led_p0 {
                    return Err(CsvError {
                        line,
                        column: 9,
                        message: format!("led_p0 differs from line {}", p.first_line),
                    });
                }
                let na = p.n;
                let n = na + nb;
                let d = [
                    r.xyi_raw[0] - p.mean[0],
                    r.xyi_raw[1] - p.mean[1],
                    r.xyi_raw[2] - p.mean[2],
                ];
                for k in 0..3 {
                    p.m2[k] += m2[k] + d[k] * d[k] * na * nb / n;
                    p.mean[k] += d[k] * nb / n;
                }
                p.cxy += cxy + d[0] * d[1] * na * nb / n;
                p.n = n;
                p.moments_known &= known;
            }
        }
    }
    Ok(map
        .into_iter()
        .map(|(key, p)| {
            let cov = (p.moments_known && p.n >= 2.0).then(|| {
                let k = 1.0 / (p.n - 1.0);
                [p.m2[0] * k, p.m2[1] * k, p.m2[2] * k, p.cxy * k]
            });
            MeanPoint {
                key,
                led_n_in: p.led_n_in,
                led_p0: p.led_p0,
                count: p.n as u32,
                mean_raw: p.mean,
                sample_cov_raw: cov,
            }
        })
        .collect())
}

/// Parses and pools in one step, with line numbers in pooling errors.
pub fn read_points(text: &str) -> Result<Vec<MeanPoint>, CsvError> {
    let rows = parse_csv(text)?;
    let lines = data_line_numbers(text);
    pool_rows(&rows, Some(&lines))
}

fn data_line_numbers(text: &str) -> Vec<usize> {
    let mut out = Vec::new();
    let mut header_seen = false;
    for (idx, line) in text.lines().enumerate() {
        let line = line.trim_end_matches('\r');
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        if !header_seen {
            header_seen = true;
            continue;
        }
        out.push(idx + 1);
    }
    out
}

/// Converts pooled points back into mean rows (for `simulate --means`).
pub fn mean_rows(points: &[MeanPoint]) -> Vec<CtaRow> {
    points
        .iter()
        .map(|p| {
            let (std_raw, xy_corr) = match p.sample_cov_raw {
                Some(c) if p.count >= 2 => {
                    let sd = [c[0].sqrt(), c[1].sqrt(), c[2].sqrt()];
                    let corr = if sd[0] > 0.0 && sd[1] > 0.0 {
                        (c[3] / (sd[0] * sd[1])).clamp(-1.0, 1.0)
                    } else {
                        0.0
                    };
                    (Some(sd), Some(corr))
                }
                _ => (None, None),
            };
            CtaRow {
                session: p.key.session,
                level: p.key.level,
                height_in: p.key.height_in(),
                led_id: p.key.led_id,
                led_n_in: p.led_n_in,
                power: p.key.power,
                led_p0: p.led_p0,
                frequency: p.key.frequency,
                autocal: p.key.autocal,
                count: p.count,
                xyi_raw: p.mean_raw,
                std_raw,
                xy_corr,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> String {
        format!("{FORMAT_LINE}\n{}\n", COLUMNS.join(","))
    }

    const GOOD: &str = "3,1,10.5,17,-2.5,1.5,10.5,high,2.7,2070,0,1,-4100,2500.5,9000,,,,";

    #[test]
    fn good_row_parses() {
        let rows = parse_csv(&(header() + GOOD + "\n")).unwrap();
        assert_eq!(rows.len(), 1);
        let r = rows[0];
        assert_eq!(r.session, 3);
        assert_eq!(r.level, SensitivityLevel::L1);
        assert_eq!(r.led_n_in, [-2.5, 1.5, 10.5]);
        assert_eq!(r.frequency.hz(), 2070);
        assert_eq!(r.xyi_raw, [-4100.0, 2500.5, 9000.0]);
        assert_eq!(r.std_raw, None);
    }

    /// Each bad field is reported at its own line and column.
    #[test]
    fn errors_name_line_and_column() {
        let cases: [(usize, &str); 9] = [
            (
                2,
                "3,5,10.5,17,-2.5,1.5,10.5,high,2.7,2070,0,1,-4100,2500.5,9000,,,,",
            ),
            (
                3,
                "3,1,-1,17,-2.5,1.5,10.5,high,2.7,2070,0,1,-4100,2500.5,9000,,,,",
            ),
            (
                5,
                "3,1,10.5,17,nan,1.5,10.5,high,2.7,2070,0,1,-4100,2500.5,9000,,,,",
            ),
            (
                8,
                "3,1,10.5,17,-2.5,1.5,10.5,medium,2.7,2070,0,1,-4100,2500.5,9000,,,,",
            ),
            (
                10,
                "3,1,10.5,17,-2.5,1.5,10.5,high,2.7,2071,0,1,-4100,2500.5,9000,,,,",
            ),
            (
                12,
                "3,1,10.5,17,-2.5,1.5,10.5,high,2.7,2070,0,0,-4100,2500.5,9000,,,,",
            ),
            (
                13,
                "3,1,10.5,17,-2.5,1.5,10.5,high,2.7,2070,0,1,-40000,2500.5,9000,,,,",
            ),
            (
                17,
                "3,1,10.5,17,-2.5,1.5,10.5,high,2.7,2070,0,1,-4100,2500.5,9000,1,,,",
            ),
            (
                19,
                "3,1,10.5,17,-2.5,1.5,10.5,high,2.7,2070,0,100,-4100,2500.5,9000,1,1,1,1.5",
            ),
        ];
        for (col, row) in cases {
            let text = header() + GOOD + "\n" + row + "\n";
            let e = parse_csv(&text).unwrap_err();
            assert_eq!((e.line, e.column), (4, col), "{row}: {e}");
            assert!(e.to_string().contains("line 4, column"), "{e}");
        }
        let e = parse_csv(&(header() + "1,2,3\n")).unwrap_err();
        assert_eq!((e.line, e.column), (3, 0));
        let e = parse_csv("session,level\n").unwrap_err();
        assert_eq!((e.line, e.column), (1, 2));
        assert!(parse_csv("# only a comment\n").is_err());
    }

    /// Raw rows and the mean row that summarises them give the same pooled point.
    #[test]
    fn pooling_raw_equals_pooling_means() {
        let base = parse_csv(&(header() + GOOD + "\n")).unwrap()[0];
        let samples = [
            [1.0, 2.0, 100.0],
            [3.0, -1.0, 104.0],
            [2.0, 5.0, 96.0],
            [-4.0, 0.5, 101.0],
        ];
        let raw: Vec<CtaRow> = samples
            .iter()
            .map(|s| CtaRow {
                xyi_raw: *s,
                ..base
            })
            .collect();
        let pooled = pool_rows(&raw, None).unwrap();
        assert_eq!(pooled.len(), 1);
        let p = pooled[0];
        assert_eq!(p.count, 4);
        let mx = samples.iter().map(|s| s[0]).sum::<f64>() / 4.0;
        let my = samples.iter().map(|s| s[1]).sum::<f64>() / 4.0;
        let vx = samples.iter().map(|s| (s[0] - mx).powi(2)).sum::<f64>() / 3.0;
        let cxy = samples
            .iter()
            .map(|s| (s[0] - mx) * (s[1] - my))
            .sum::<f64>()
            / 3.0;
        assert!((p.mean_raw[0] - mx).abs() < 1e-12);
        let cov = p.sample_cov_raw.unwrap();
        assert!((cov[0] - vx).abs() < 1e-12);
        assert!((cov[3] - cxy).abs() < 1e-12);

        // Split the four samples into two mean rows, pool again, and write/read through text.
        let halves = [
            pool_rows(&raw[..2], None).unwrap(),
            pool_rows(&raw[2..], None).unwrap(),
        ];
        let mut rows = mean_rows(&halves[0]);
        rows.extend(mean_rows(&halves[1]));
        let mut buf = Vec::new();
        write_csv(&mut buf, &rows).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let again = read_points(&text).unwrap();
        assert_eq!(again.len(), 1);
        assert!((again[0].mean_raw[1] - my).abs() < 1e-12);
        let c2 = again[0].sample_cov_raw.unwrap();
        assert!((c2[0] - vx).abs() < 1e-9 && (c2[3] - cxy).abs() < 1e-9);
    }

    #[test]
    fn inconsistent_position_is_rejected_with_line() {
        let moved = GOOD.replace("-2.5,1.5", "-2.0,1.5");
        let text = header() + GOOD + "\n" + &moved + "\n";
        let e = read_points(&text).unwrap_err();
        assert_eq!((e.line, e.column), (4, 5), "{e}");
    }
}

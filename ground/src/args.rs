//! Command-line plumbing shared by every `ground` subcommand: value parsers that refuse
//! what cannot be encoded (in words: the flag, the value found, the range allowed), the
//! one-line form of a usage error, and stdout writing that ends quietly on a closed pipe.

use std::io::{self, Write};

/// Largest CCSDS APID (11 bits, CCSDS 133.0-B-2 section 4.1.3.3.4).
pub const APID_MAX: u16 = 0x7FF;
/// Largest CCSDS sequence count (14 bits).
pub const SEQ_MAX: u16 = telemetry::ccsds::SEQ_COUNT_MASK;
/// Longest `--timeout-s` accepted: a year, far beyond any pass, and well inside what a
/// `Duration` holds.
pub const TIMEOUT_MAX_S: f64 = 365.0 * 86_400.0;

/// Parses a decimal or `0x` hexadecimal whole number.
pub fn parse_number(s: &str) -> Result<u64, String> {
    let r = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u64::from_str_radix(h, 16),
        None => s.parse(),
    };
    r.map_err(|_| format!("'{s}' is not a whole number (decimal or 0x hexadecimal)"))
}

fn bounded(s: &str, max: u16, what: &str) -> Result<u16, String> {
    let v = parse_number(s)?;
    u16::try_from(v)
        .ok()
        .filter(|v| *v <= max)
        .ok_or_else(|| format!("{what} {s} is out of range: allowed 0 to {max} (0x{max:X})"))
}

/// An APID: 11 bits.
pub fn apid(s: &str) -> Result<u16, String> {
    bounded(s, APID_MAX, "APID")
}

/// A CCSDS sequence count: 14 bits.
pub fn seq_count(s: &str) -> Result<u16, String> {
    bounded(s, SEQ_MAX, "sequence count")
}

/// A packet count: a whole number of at least 1.
pub fn count(s: &str) -> Result<u64, String> {
    match parse_number(s)? {
        0 => Err("count 0: allowed 1 or more".into()),
        n => Ok(n),
    }
}

/// A timeout in seconds: finite, positive and at most [`TIMEOUT_MAX_S`].
pub fn timeout_s(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a number of seconds"))?;
    if v.is_finite() && v > 0.0 && v <= TIMEOUT_MAX_S {
        Ok(v)
    } else {
        Err(format!(
            "{s} s is out of range: allowed more than 0 and at most {TIMEOUT_MAX_S} s"
        ))
    }
}

/// The address of `udp://ADDR:PORT`.
pub fn udp_url(s: &str) -> Result<String, String> {
    s.strip_prefix("udp://")
        .filter(|a| !a.is_empty())
        .map(str::to_string)
        .ok_or_else(|| format!("expected udp://ADDR:PORT, got '{s}'"))
}

/// `N` comma-separated finite numbers (`1,2,10`).
pub fn finite_list<const N: usize>(text: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() != N {
        return Err(format!("needs {N} comma-separated numbers, got '{text}'"));
    }
    let mut out = [0.0; N];
    for (slot, part) in out.iter_mut().zip(parts) {
        let v: f64 = part
            .trim()
            .parse()
            .map_err(|_| format!("'{part}' is not a number"))?;
        if !v.is_finite() {
            return Err(format!("'{part}' is not finite"));
        }
        *slot = v;
    }
    Ok(out)
}

/// The one-line form of a clap usage error: its message and the usage of the command it
/// was about, e.g. `unexpected argument '--x' found (usage: ground decode [OPTIONS] <INPUT>)`.
pub fn usage_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    // The message is the first paragraph (a list of missing arguments follows on its own
    // lines), the usage line comes later; tips are left out.
    let first: Vec<&str> = text
        .lines()
        .map(str::trim)
        .skip_while(|l| l.is_empty())
        .take_while(|l| !l.is_empty())
        .collect();
    let first = first.join(" ");
    let message = first.strip_prefix("error: ").unwrap_or(&first);
    match text.lines().find_map(|l| l.trim().strip_prefix("Usage: ")) {
        Some(u) => format!("{message} (usage: {u}; more with --help)"),
        None => message.to_string(),
    }
}

/// Ends the process on a clap error: `--help` and `--version` print and exit 0; a usage
/// error is one line on stderr and exit 2.
pub fn exit_usage(e: &clap::Error) -> ! {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            // clap ignores a closed pipe here.
            let _ = e.print();
            std::process::exit(
                if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                    2
                } else {
                    0
                },
            );
        }
        _ => exit_message(&usage_line(e)),
    }
}

/// Ends the process on a usage error found after parsing: one line on stderr, exit 2.
pub fn exit_message(message: &str) -> ! {
    eprintln!("error: {message}");
    std::process::exit(2);
}

/// An output error in words; a closed pipe (`ground ... | head`) ends the process quietly
/// with exit 0, as the reader asked for no more.
pub fn output_error(e: io::Error) -> String {
    if e.kind() == io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    format!("writing output: {e}")
}

/// Writes `text` to stdout (see [`output_error`] for a closed pipe).
pub fn print(text: &str) -> Result<(), String> {
    let mut out = io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(output_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_the_wire_widths() {
        assert_eq!(apid("0x7FF"), Ok(0x7FF));
        assert_eq!(apid("2047"), Ok(2047));
        assert!(apid("0x800").unwrap_err().contains("0 to 2047"));
        assert_eq!(seq_count("16383"), Ok(16383));
        assert!(seq_count("16384").unwrap_err().contains("16384"));
        assert!(seq_count("-1").is_err());
        assert!(count("0").is_err());
        assert_eq!(count("0x10"), Ok(16));
    }

    #[test]
    fn timeouts_must_be_finite_positive_and_bounded() {
        assert_eq!(timeout_s("2.5"), Ok(2.5));
        for bad in ["-1", "0", "nan", "inf", "-inf", "1e300", "x", ""] {
            let e = timeout_s(bad).unwrap_err();
            assert!(!e.is_empty(), "{bad}");
        }
        assert_eq!(timeout_s(&TIMEOUT_MAX_S.to_string()), Ok(TIMEOUT_MAX_S));
    }

    #[test]
    fn lists_need_exactly_n_finite_numbers() {
        assert_eq!(finite_list::<3>("1, 2,10"), Ok([1.0, 2.0, 10.0]));
        assert!(finite_list::<3>("1,2").is_err());
        assert!(finite_list::<2>("1,nan").is_err());
        assert_eq!(udp_url("udp://127.0.0.1:5"), Ok("127.0.0.1:5".into()));
        assert!(udp_url("tcp://x:1").is_err());
    }
}

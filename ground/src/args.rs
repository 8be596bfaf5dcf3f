//! Command-line plumbing shared by every `ground` subcommand: value parsers that refuse
//! what cannot be encoded (in words: the flag, the value found, the range allowed), and
//! the exits on a usage error. The one-line usage error and the stdout writing that ends
//! quietly on a closed pipe are `cli_support`'s, shared with `fsw-app`.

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

/// Ends the process on a clap error the way every host binary does
/// ([`cli_support::report`]): help and version exit 0, a usage error is one line and exit 2.
pub fn exit_usage(e: &clap::Error) -> ! {
    std::process::exit(i32::from(cli_support::report(e, "")));
}

/// Ends the process on a usage error found after parsing: one line on stderr, exit 2.
pub fn exit_message(message: &str) -> ! {
    eprintln!("error: {message}");
    std::process::exit(i32::from(cli_support::USAGE_EXIT));
}

pub use cli_support::{output_error, print};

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

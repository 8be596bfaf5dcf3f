//! Command-line conventions shared by the host binaries (`fsw-app`, `ground`), kept in one
//! place so both behave alike:
//!
//! - a usage error is one line on stderr, `error: MESSAGE (usage: USAGE; more with --help)`,
//!   and exit code [`USAGE_EXIT`] (2);
//! - `--help` and `--version` print on stdout and exit 0; a command given without the
//!   subcommand it needs prints its help on stderr and exits 2;
//! - a closed stdout pipe (`... | head`) ends the process quietly with exit 0, as the
//!   reader asked for no more.
//!
//! std only, for host binaries: no flight crate depends on it.

use std::io::{self, Write};

use clap::error::ErrorKind;

/// The exit code of a command line that was wrong.
pub const USAGE_EXIT: u8 = 2;

/// The one-line form of a clap usage error: its message and the usage of the command it
/// was about, e.g. `unexpected argument '--x' found (usage: ground decode [OPTIONS] <INPUT>;
/// more with --help)`.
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

/// Shows a clap error the conventional way and returns the exit code for it: help and
/// version 0, anything else [`USAGE_EXIT`]. A usage error is one line on stderr,
/// `{prefix}error: ...` (`prefix` names the program where its other messages do, e.g.
/// `"fsw-app: "`).
pub fn report(e: &clap::Error, prefix: &str) -> u8 {
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            // clap ignores a closed pipe here.
            let _ = e.print();
            0
        }
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            USAGE_EXIT
        }
        _ => {
            eprintln!("{prefix}error: {}", usage_line(e));
            USAGE_EXIT
        }
    }
}

/// An output error in words; a closed pipe ends the process quietly with exit 0.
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
    use clap::{Arg, Command};

    fn demo() -> Command {
        Command::new("demo")
            .arg(Arg::new("count").long("count").required(true))
            .subcommand(Command::new("sub").arg(Arg::new("file").required(true)))
    }

    #[test]
    fn usage_errors_are_one_line_with_the_message_and_the_usage() {
        let e = demo().try_get_matches_from(["demo"]).unwrap_err();
        let line = usage_line(&e);
        assert!(!line.contains('\n'), "{line}");
        assert!(line.contains("--count <count>"), "{line}");
        assert!(
            line.starts_with("the following required arguments"),
            "{line}"
        );
        assert!(line.ends_with("; more with --help)"), "{line}");
        let e = demo()
            .try_get_matches_from(["demo", "--bogus"])
            .unwrap_err();
        let line = usage_line(&e);
        assert!(
            line.contains("'--bogus'") && line.contains("(usage: demo "),
            "{line}"
        );
        assert_eq!(report(&e, "demo: "), USAGE_EXIT);
    }

    #[test]
    fn help_and_version_exit_zero() {
        let cmd = || demo().version("1.2.3");
        for args in [&["demo", "--help"][..], &["demo", "--version"]] {
            let e = cmd().try_get_matches_from(args).unwrap_err();
            assert_eq!(report(&e, ""), 0, "{args:?}");
        }
    }
}

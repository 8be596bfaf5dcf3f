//! `ground calibrate ...`: the calibration workflow (simulate, fit, show).

/// Usage text shown by `ground --help`.
pub const USAGE: &str = "ground calibrate simulate|fit|show ...";

/// Entry point.
pub fn run(_args: &[String]) -> Result<(), String> {
    Err("not implemented yet".into())
}

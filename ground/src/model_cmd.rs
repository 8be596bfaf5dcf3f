//! `ground model northstar ...`: evaluate the sensor model from the command line.

/// Usage text shown by `ground --help`.
pub const USAGE: &str = "ground model northstar --sensitivity S --beacon X,Y,Z | --inverse X_RAW,Y_RAW";

/// Entry point.
pub fn run(_args: &[String]) -> Result<(), String> {
    Err("not implemented yet".into())
}

//! Ground tools: telemetry decoder, packet-definition export, telecommand builder, plots, model and calibration commands.

fn main() {}

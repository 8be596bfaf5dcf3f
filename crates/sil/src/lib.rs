//! Software-in-the-loop harness: scenarios, truth, emulated sensors over the real protocol,
//! Monte Carlo and reports (std).
//!
//! - [`scenario`]: the TOML scenario schema and its validation;
//! - [`truth`]: trajectories (case study, Clohessy-Wiltshire, waypoints), target attitude
//!   motion, and the beacons each sensor sees in its N frame (eqs 6.1-6.3);
//! - [`run`]: the deterministic run loop and the seams to the flight software, the
//!   emulated sensors and the telemetry decoder;
//! - [`backend`]: the real flight core, emulator and decoder behind the run loop's seams;
//! - [`observe`]: the decoded telemetry the report is computed from;
//! - [`output`]: run directories (telemetry, CSV, report.json, PNG plots) and rayon
//!   campaigns with shards;
//! - [`report`] and [`stats`]: error statistics, NEES/NIS chi-square verdicts, CRB ratio,
//!   faults and the section II.D requirement;
//! - [`pcrb`]: the posterior Cramér-Rao bound of the filter along the truth (Tichavsky et
//!   al. 1998), per range band in the report.
//!
//! See `docs/sil.md`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod backend;
pub mod ensemble;
pub mod honesty;
pub mod observe;
pub mod output;
pub mod pcrb;
pub mod report;
pub mod run;
pub mod scenario;
pub mod stats;
pub mod truth;

pub use output::{run_campaign, shard_seeds, write_run, CampaignReport};
pub use report::RunReport;
pub use run::{
    run_scenario_with, EmulatedSensor, FlightSetup, FlightUnderTest, Framing, RunOutput,
    SensorFault, SensorSetup, SilBackend, SilError, SimSerialPort, TelemetryDecoder,
};
pub use scenario::{Scenario, ScenarioError};

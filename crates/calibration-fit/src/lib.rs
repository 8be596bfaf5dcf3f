//! Calibration workflow for a Northstar II unit (chapters IV-V, Appendix B), std.
//!
//! Characterization data from the CTA (section IV.D) in a documented CSV format
//! ([`csv`]), a simulated CTA for the Appendix B unit or a perturbed one ([`apparatus`]),
//! stage 1, the pin-hole fit per height (eq 4.2, Table XVI, Fig 48: [`stage1`]), stage 2,
//! the detailed-model fit per level with per-session power-cycle offsets (eqs 5.10-5.26,
//! Table XVII: [`stage2`]), both on a Levenberg-Marquardt solver ([`lm`]), the whole unit
//! ([`unit_fit`]) and reports in the dissertation's layouts ([`report`]). The versioned,
//! CRC-protected, postcard-encoded table file the flight app loads is
//! `northstar_model::table_file` (no_std, so fsw-core decodes uploads with the same code),
//! re-exported here as [`table_file`].
//!
//! The forward model is `northstar_model::forward_in`; this crate never re-implements it,
//! it builds tables from parameter vectors and evaluates the model crate. Formats and
//! choices are documented in `docs/calibration.md`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod apparatus;
pub mod csv;
pub mod lm;
pub mod points;
pub mod report;
pub mod stage1;
pub mod stage2;
pub mod unit_fit;

pub use northstar_model::table_file;

pub use apparatus::{perturbed_unit, simulate, Apparatus, Simulation};
pub use csv::{parse_csv, read_points, write_csv, CsvError, CtaRow, MeanPoint};
pub use stage2::{fit_level, Stage2Fit, Stage2Options};
pub use table_file::{decode, encode, UnitTableFile};
pub use unit_fit::{fit_unit, UnitFit, UnitFitOptions};

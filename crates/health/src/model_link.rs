//! The `northstar-model` items this crate uses, in one place: the Table XV scale factors
//! and the section V.A.3 saturation intensity (sensitivity management).

pub use northstar_model::noise::{intensity_scale_factor, saturation_intensity_raw};

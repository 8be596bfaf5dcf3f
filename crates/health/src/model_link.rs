//! The few `northstar-model` noise items this crate uses, in one place: eq 5.9 R_bias
//! (section V.A.2), the Table XV scale factors and the section V.A.3 saturation intensity.

pub use northstar_model::noise::{
    intensity_scale_factor, power_cycle_bias_covariance_raw, saturation_intensity_raw,
};

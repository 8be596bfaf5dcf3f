//! Configuration errors shared by every component's validated constructor.

/// A configuration field is out of its valid range (the field's name says which).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// The named field is non-finite or outside its documented range.
    OutOfRange(&'static str),
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::OutOfRange(field) => {
                write!(f, "health configuration field `{field}` out of range")
            }
        }
    }
}

/// `Ok` if `v` is finite and `lo <= v <= hi`.
pub(crate) fn check_range(
    v: f64,
    lo: f64,
    hi: f64,
    field: &'static str,
) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange(field))
    }
}

/// `Ok` if `v` is finite and strictly positive and at most `hi`.
pub(crate) fn check_positive(v: f64, hi: f64, field: &'static str) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange(field))
    }
}

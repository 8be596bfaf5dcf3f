//! The error of a configuration field out of its range, with the check functions every
//! validated constructor uses: one wording for every crate's configuration errors.
//!
//! The checks are never inlined: they run when a configuration is validated (boot, an
//! uploaded table), never in the cycle, and inlined with their error at every one of their
//! call sites they were 5 KB of the flight image (docs/performance.md, 2026-12-18).

/// The range a field must lie in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Allowed {
    /// `min <= value <= max`.
    Between {
        /// Smallest allowed.
        min: f64,
        /// Largest allowed.
        max: f64,
    },
    /// `0 < value <= max`.
    PositiveUpTo {
        /// Largest allowed.
        max: f64,
    },
    /// `value >= min`.
    AtLeast {
        /// Smallest allowed.
        min: f64,
    },
    /// Finite and `value > 0`, no upper bound (a scale, a vector's norm).
    Positive,
    /// Finite (every component of a vector).
    Finite,
    /// `value > min` (another field's value, for an ordering between two fields).
    Above {
        /// The bound, not allowed itself.
        min: f64,
    },
    /// `value < max` (another field's value, for an ordering between two fields).
    Below {
        /// The bound, not allowed itself.
        max: f64,
    },
}

impl core::fmt::Display for Allowed {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Between { min, max } => write!(f, "from {min} to {max}"),
            Self::PositiveUpTo { max } => write!(f, "above 0 and at most {max}"),
            Self::AtLeast { min } => write!(f, "at least {min}"),
            Self::Positive => f.write_str("finite and above 0"),
            Self::Finite => f.write_str("finite"),
            Self::Above { min } => write!(f, "above {min}"),
            Self::Below { max } => write!(f, "below {max}"),
        }
    }
}

/// A configuration field outside its range (or not finite).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{field} is {found}, allowed {allowed}")]
pub struct FieldError {
    /// The field, as the configuration file spells it (`bias.cusum_k`).
    pub field: &'static str,
    /// The value found.
    pub found: f64,
    /// What it may be.
    pub allowed: Allowed,
}

/// `Ok` if `v` is finite and `min <= v <= max`.
#[inline(never)]
pub fn check_between(v: f64, min: f64, max: f64, field: &'static str) -> Result<(), FieldError> {
    if v.is_finite() && v >= min && v <= max {
        Ok(())
    } else {
        Err(FieldError {
            field,
            found: v,
            allowed: Allowed::Between { min, max },
        })
    }
}

/// `Ok` if `v` is finite, strictly positive and at most `max`.
#[inline(never)]
pub fn check_positive(v: f64, max: f64, field: &'static str) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(FieldError {
            field,
            found: v,
            allowed: Allowed::PositiveUpTo { max },
        })
    }
}

/// `Ok` if the count `v` is at least `min`.
#[inline(never)]
pub fn check_at_least(v: u64, min: u64, field: &'static str) -> Result<(), FieldError> {
    if v >= min {
        Ok(())
    } else {
        // Counts in configurations are small: exact in f64.
        #[allow(clippy::cast_precision_loss)]
        let (found, min) = (v as f64, min as f64);
        Err(FieldError {
            field,
            found,
            allowed: Allowed::AtLeast { min },
        })
    }
}

/// `Ok` if `v` is finite and at least `min`.
#[inline(never)]
pub fn check_not_below(v: f64, min: f64, field: &'static str) -> Result<(), FieldError> {
    if v.is_finite() && v >= min {
        Ok(())
    } else {
        Err(FieldError {
            field,
            found: v,
            allowed: Allowed::AtLeast { min },
        })
    }
}

/// `Ok` if `v` is finite and strictly positive.
#[inline(never)]
pub fn check_finite_positive(v: f64, field: &'static str) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(FieldError {
            field,
            found: v,
            allowed: Allowed::Positive,
        })
    }
}

/// `Ok` if every component of `v` is finite; the error carries the first that is not.
#[inline(never)]
pub fn check_finite(v: &[f64], field: &'static str) -> Result<(), FieldError> {
    match v.iter().find(|x| !x.is_finite()) {
        None => Ok(()),
        Some(&found) => Err(FieldError {
            field,
            found,
            allowed: Allowed::Finite,
        }),
    }
}

/// `Ok` if `v > min` (`min` another field's value).
#[inline(never)]
pub fn check_above(v: f64, min: f64, field: &'static str) -> Result<(), FieldError> {
    if v > min {
        Ok(())
    } else {
        Err(FieldError {
            field,
            found: v,
            allowed: Allowed::Above { min },
        })
    }
}

/// `Ok` if `v < max` (`max` another field's value).
#[inline(never)]
pub fn check_below(v: f64, max: f64, field: &'static str) -> Result<(), FieldError> {
    if v < max {
        Ok(())
    } else {
        Err(FieldError {
            field,
            found: v,
            allowed: Allowed::Below { max },
        })
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::string::ToString;

    #[test]
    fn errors_name_the_field_the_value_and_the_range() {
        let e = check_between(12.0, 0.0, 10.0, "bias.cusum_k").unwrap_err();
        assert_eq!(e.to_string(), "bias.cusum_k is 12, allowed from 0 to 10");
        let e = check_positive(f64::NAN, 1.0, "bias.residual_gain").unwrap_err();
        assert_eq!(
            e.to_string(),
            "bias.residual_gain is NaN, allowed above 0 and at most 1"
        );
        let e = check_at_least(0, 1, "bias.min_residuals").unwrap_err();
        assert_eq!(e.to_string(), "bias.min_residuals is 0, allowed at least 1");
        assert!(check_between(10.0, 0.0, 10.0, "x").is_ok());
        assert!(check_positive(0.0, 1.0, "x").is_err());
        assert!(check_at_least(3, 3, "x").is_ok());
        let e = check_above(10.0, 30.0, "mode.lost_after_s").unwrap_err();
        assert_eq!(e.to_string(), "mode.lost_after_s is 10, allowed above 30");
        assert!(check_below(0.4, 0.5, "x").is_ok() && check_below(0.5, 0.5, "x").is_err());
        let e = check_finite(&[0.0, f64::INFINITY], "cold_start_position_m").unwrap_err();
        assert_eq!(
            e.to_string(),
            "cold_start_position_m is inf, allowed finite"
        );
        assert!(check_finite_positive(1e300, "x").is_ok());
        assert!(check_finite_positive(f64::INFINITY, "x").is_err());
    }
}

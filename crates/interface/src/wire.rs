//! How values take their wire form: the two narrowing conversions every telemetry producer
//! needs, defined once so each narrowing is audited in one place.

/// A value at telemetry precision: `f64` to the nearest `f32` (IEEE 754 round to nearest);
/// a magnitude beyond `f32::MAX` becomes an infinity of its sign and NaN stays NaN, so the
/// ground sees an out-of-range value rather than a wrapped one.
#[allow(clippy::cast_possible_truncation)] // the rounding above is the intent
pub const fn to_f32(x: f64) -> f32 {
    x as f32
}

/// An index (sensor, beacon, observation count) as its `u8` telemetry field, saturating at
/// 255. Every such index is below [`crate::MAX_OBSERVATIONS`], which fits (see `limits`).
pub fn index_u8(i: usize) -> u8 {
    u8::try_from(i).unwrap_or(u8::MAX)
}

/// A float to `u8` the way Rust's `as` does it, named: toward zero, saturating at 0 and
/// 255, NaN to 0 (a percentage, a count from a ratio).
#[allow(clippy::cast_possible_truncation)] // saturating truncation is the intent
pub const fn saturating_u8(x: f64) -> u8 {
    x as u8
}

/// A float to `u64` the way Rust's `as` does it, named: toward zero, saturating at 0 and
/// `u64::MAX`, NaN to 0 (a duration in whole microseconds).
#[allow(clippy::cast_possible_truncation)] // saturating truncation is the intent
pub const fn saturating_u64(x: f64) -> u64 {
    x as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn narrowing_rounds_and_saturates_instead_of_wrapping() {
        assert_eq!(to_f32(0.1), 0.1f32);
        assert_eq!(to_f32(1e300), f32::INFINITY);
        assert_eq!(to_f32(-1e300), f32::NEG_INFINITY);
        assert!(to_f32(f64::NAN).is_nan());
        assert_eq!(index_u8(3), 3);
        assert_eq!(index_u8(256), 255);
        assert_eq!(index_u8(crate::MAX_OBSERVATIONS), 20);
        assert_eq!(saturating_u8(254.9), 254);
        assert_eq!(saturating_u8(300.0), 255);
        assert_eq!(saturating_u8(f64::NAN), 0);
        assert_eq!(saturating_u64(-1.0), 0);
        assert_eq!(saturating_u64(1.5e6), 1_500_000);
    }
}

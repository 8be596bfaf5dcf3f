//! Units at the boundary between the SI public APIs and the dissertation's inches.
//!
//! Chapters V and VI work in inches (Table XXIII cell positions, section VI.B geometry);
//! the flight software's public interfaces are in metres and radians. Conversions happen
//! only through these functions so the unit is always visible at the call site.

use crate::Real;

/// Metres in one inch (exact, by definition of the international inch).
pub const METRES_PER_INCH: f64 = 0.0254;

/// Converts a length in inches to metres (in either precision: the factor is rounded once
/// to it).
#[inline]
pub fn inches_to_metres<T: Real>(inches: T) -> T {
    inches * T::of(METRES_PER_INCH)
}

/// Converts a length in metres to inches.
#[inline]
pub fn metres_to_inches<T: Real>(metres: T) -> T {
    metres / T::of(METRES_PER_INCH)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_identity() {
        for x in [-30.5_f64, 0.0, 0.56, 5.5, 1.0e4] {
            assert!((metres_to_inches(inches_to_metres(x)) - x).abs() < 1e-12 * (1.0 + x.abs()));
        }
        assert_eq!(inches_to_metres(100.0_f64), 2.54);
    }
}

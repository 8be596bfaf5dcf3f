//! The pin-hole ("ceiling height") model, eq 4.1, with the H values of Table XVI, used as
//! the inverse's starting guess (eq 5.40).
//!
//! `b = [X Y H] / |[X Y H]|`: the sensor's X, Y are the intersection of the light ray
//! with a ceiling at height H. Eq 4.2's offset `d` and misalignment `C` are left to the
//! caller; the inverse needs only the direction.

use nalgebra::Vector3;
use nav_types::{Real, SensitivityLevel};

/// Table XVI, "H value at 30" or 100D", levels 1-4.
pub const H_TABLE_XVI: [f64; 4] = [17645.0, 17645.0, 17557.0, 17561.0];

/// H of Table XVI for a level.
pub fn h_for(level: SensitivityLevel) -> f64 {
    *level.pick(&H_TABLE_XVI)
}

/// Eq 4.1 / eq 5.40: the unit vector for raw X, Y and ceiling height `h` (`None` for
/// non-finite input or a non-positive `h`).
pub fn direction(x_raw: f64, y_raw: f64, h: f64) -> Option<Vector3<f64>> {
    if !(x_raw.is_finite() && y_raw.is_finite() && h.is_finite() && h > 0.0) {
        return None;
    }
    let v = Vector3::new(x_raw, y_raw, h);
    let n = v.norm();
    (n.is_finite() && n > 0.0).then(|| v / n)
}

/// The inverse of eq 4.1: raw X, Y of a direction (`None` unless the direction is finite
/// and in front of the sensor, `z > 0`).
pub fn project<T: Real>(unit_n: &Vector3<T>, h: T) -> Option<[T; 2]> {
    let zero = T::zero();
    if !(unit_n.iter().all(|v| v.is_finite()) && h.is_finite() && h > zero && unit_n.z > zero) {
        return None;
    }
    let xy = [h * unit_n.x / unit_n.z, h * unit_n.y / unit_n.z];
    (xy[0].is_finite() && xy[1].is_finite()).then_some(xy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_inverts_direction() {
        for (x, y) in [(0.0, 0.0), (1200.0, -800.0), (-20000.0, 15000.0)] {
            let u = direction(x, y, 17645.0).unwrap();
            assert!((u.norm() - 1.0).abs() < 1e-12);
            let p = project(&u, 17645.0).unwrap();
            assert!((p[0] - x).abs() < 1e-6 && (p[1] - y).abs() < 1e-6);
        }
        assert_eq!(direction(f64::NAN, 0.0, 1.0), None);
        assert_eq!(direction(0.0, 0.0, 0.0), None);
        assert_eq!(project(&Vector3::new(1.0, 0.0, 0.0), 17645.0), None);
        assert_eq!(h_for(SensitivityLevel::L3), 17557.0);
    }
}

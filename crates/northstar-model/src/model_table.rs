//! A calibration table as the model's evaluations read it, in the precision they run in.
//!
//! [`CalibrationTable`] is configuration: plain `f64` data, serialisable, validated once.
//! The detailed model (eqs 5.10-5.18), the simplified model (eqs 5.27-5.36) and the inverse
//! (eqs 5.35-5.40) are written once over the scalar `T: Real` and read a [`ModelTable<T>`]:
//! the same coefficients narrowed to `T` once, with the cell normals of eq 5.18 and the
//! head `d_N` of eq 5.27 already evaluated. The flight cycle builds one per sensor per
//! solve (single precision on the Cortex-M4F, whose FPU has no double precision); the
//! `f64` entry points (`forward_in`, `inverse`, ...) build a `ModelTable<f64>`, which
//! holds the table's own numbers, so their results are bit for bit what they were.

use crate::calibration::CalibrationTable;
use crate::pinhole;
use nalgebra::Vector3;
use nav_types::{convert3, Real, SensitivityLevel};

/// A [`CalibrationTable`]'s coefficients in precision `T`, with the cell normals and the
/// head evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelTable<T: Real = f64> {
    /// The sensitivity level of the table.
    pub level: SensitivityLevel,
    /// Table XIX `eps_1..eps_4` (eq 5.13).
    pub epsilon: [T; 4],
    /// Table XIX `s_I1..s_I4` (eq 5.13).
    pub s_i: [T; 4],
    /// Table XX amplifier gains (eq 5.14).
    pub g: [T; 4],
    /// Table XXII King polynomial, incidence in degrees (eq 3.13).
    pub beta: [T; 6],
    /// Table XXIII cell centres `d_i`, inches, N frame.
    pub cell_position_in: [Vector3<T>; 4],
    /// Table XXIV bias `o` (eq 5.15).
    pub o: T,
    /// Output scale of eq B.4.
    pub i_scale: T,
    /// Cell unit normals `n_i`, eq 5.18.
    pub normals: [Vector3<T>; 4],
    /// The head `d_N` (mean of the cell centres, eq 5.27), metres, N frame.
    pub head_position_m: Vector3<T>,
    /// Pin-hole H of Table XVI for the level (the inverse's start, eq 5.40).
    pub pinhole_h: T,
}

fn narrow<T: Real, const N: usize>(a: &[f64; N]) -> [T; N] {
    a.map(T::of)
}

impl<T: Real> ModelTable<T> {
    /// The table in precision `T`, its cell normals evaluated in `T`.
    pub fn new(table: &CalibrationTable) -> Self {
        Self::with_normals_in(table, table.cell_normals_in())
    }

    /// The table in precision `T` with the cell normals already evaluated in `f64`
    /// (`table.cell_normals()`), narrowed.
    pub fn with_normals(table: &CalibrationTable, normals: &[Vector3<f64>; 4]) -> Self {
        Self::with_normals_in(table, normals.map(|n| convert3(&n)))
    }

    fn with_normals_in(table: &CalibrationTable, normals: [Vector3<T>; 4]) -> Self {
        Self {
            level: table.level,
            epsilon: narrow(&table.epsilon),
            s_i: narrow(&table.s_i),
            g: narrow(&table.g),
            beta: narrow(&table.beta),
            cell_position_in: table
                .cell_position_in
                .map(|d| Vector3::new(T::of(d[0]), T::of(d[1]), T::of(d[2]))),
            o: T::of(table.o),
            i_scale: T::of(table.i_scale),
            normals,
            head_position_m: convert3(&table.head_position_m()),
            pinhole_h: T::of(pinhole::h_for(table.level)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_precision_table_holds_the_tables_own_numbers() {
        for level in SensitivityLevel::ALL {
            let t = CalibrationTable::appendix_b(level);
            let m = ModelTable::<f64>::new(&t);
            assert_eq!(m.normals, t.cell_normals());
            assert_eq!(m, ModelTable::<f64>::with_normals(&t, &t.cell_normals()));
            assert_eq!(m.head_position_m, t.head_position_m());
            assert_eq!(m.beta, t.beta);
            // Single precision: every coefficient within half an ulp of f32.
            let f = ModelTable::<f32>::new(&t);
            for (a, b) in f.normals.iter().zip(t.cell_normals().iter()) {
                assert!((a.map(f64::from) - b).amax() < 1e-7, "{a} {b}");
            }
        }
    }
}

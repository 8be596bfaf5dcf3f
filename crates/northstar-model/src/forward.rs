//! The Northstar II detailed forward model (eqs 5.10-5.18) and its simplified far-field form
//! (eqs 5.27-5.36) that the inverse solves.
//!
//! Detailed model, per cell `i` (eq 5.15, with eq 5.16 for `r_i`):
//! `I_i = P0_i (P_T(theta_i) n_i.r_i + o) / r_i^2`, `theta_i = acos(n_i.r_i)` in degrees
//! (King, eq 3.13-3.14), `P0_i = P0 * led(gamma_i)` (eq 3.38, `gamma_i` the angle between the
//! LED axis and the LED-to-cell direction), and `I_i = 0` when `n_i.r_i <= 0` (eq 3.9: the
//! cell sees nothing, so the `o` term goes too). Then `I*_i = g_i I_i` (eq 5.14 linearised),
//! `b = L I*` (eq 5.13), `X = b1/b3`, `Y = b2/b3`, `I = b3` (eqs 5.10-5.12), scaled to raw
//! units by eqs B.2-B.4. Lengths are inches inside the model.
//!
//! Each model is written once over the scalar `T: Real` and reads a [`ModelTable<T>`]
//! (`forward_in_table`, `simplified_xy_table`); the `f64` functions taking a
//! [`CalibrationTable`] are those with `T = f64`, bit for bit as before.

use crate::calibration::CalibrationTable;
use crate::model_table::ModelTable;
use crate::optics::{king_polynomial, led_relative_power};
use crate::{LedEmitter, RawXyi};
use nalgebra::{Matrix3, Vector3};
use nav_types::units::metres_to_inches;
use nav_types::{fpu_norm, Real};

/// Raw X and Y units per unit of the model's X, Y (eqs B.2-B.3).
pub const XY_RAW_PER_MODEL: f64 = 32768.0;
/// Raw intensity per unit of `I_model * I_scale` (eq B.4).
pub const I_RAW_PER_MODEL: f64 = 65536.0;
/// Closest a beacon may come to a cell centre, inches (well inside the sensor housing; the
/// model is meaningless there and `1/r^2` would overflow).
pub const MIN_RANGE_IN: f64 = 0.05;

/// Why the forward model could not produce an output.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A position, direction, power or axis was NaN or infinite.
    #[error("beacon position, LED power or LED axis is not finite")]
    NonFinite,
    /// The beacon is closer than [`MIN_RANGE_IN`] to a cell.
    #[error("beacon {range_in} inches from cell {cell}, closer than the {MIN_RANGE_IN} inches the model allows")]
    TooClose {
        /// The cell (0-3).
        cell: usize,
        /// The beacon's distance from that cell's centre, inches.
        range_in: f64,
    },
    /// The LED power is negative or its axis has zero length.
    #[error("LED power is negative or its axis has zero length")]
    InvalidEmitter,
    /// No cell is illuminated (beacon behind the sensor, or out of the LED's beam), so the
    /// sensor reports nothing: `b3 <= 0` (eq 5.12).
    #[error("no cell illuminated: the beacon is behind the sensor or outside the LED's beam (eq 5.12, b3 <= 0)")]
    NoSignal,
}

fn finite3<T: Real>(v: &Vector3<T>) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The map `L` of eq 5.13 / 5.31 applied to the four amplified cell signals `I*`.
pub(crate) fn apply_l<T: Real>(table: &ModelTable<T>, i_star: &[T; 4]) -> Vector3<T> {
    let e = &table.epsilon;
    let s = &table.s_i;
    Vector3::new(
        -i_star[0] + e[0] * i_star[1] + i_star[2] + e[1] * i_star[3],
        e[2] * i_star[0] - i_star[1] + e[3] * i_star[2] + i_star[3],
        s[0] * i_star[0] + s[1] * i_star[1] + s[2] * i_star[2] + s[3] * i_star[3],
    )
}

/// Column `cell` of `L G` (eqs 5.13-5.14, 5.31-5.32): `L` applied to the amplified signal of
/// that one cell at unit strength. A `cell` beyond the fourth gives the zero column.
pub(crate) fn lg_column<T: Real>(table: &ModelTable<T>, cell: usize) -> Vector3<T> {
    let mut unit = table.g;
    for (k, u) in unit.iter_mut().enumerate() {
        if k != cell {
            *u = T::zero();
        }
    }
    apply_l(table, &unit)
}

/// `b^NS` (eq 5.13) to raw X, Y, I (eqs 5.10-5.12 with B.2-B.4).
fn to_raw<T: Real>(table: &ModelTable<T>, b: &Vector3<T>) -> Result<RawXyi<T>, ModelError> {
    if !(b.z > T::zero()) {
        return Err(ModelError::NoSignal);
    }
    let xy = T::of(XY_RAW_PER_MODEL);
    let raw = RawXyi {
        x: xy * b.x / b.z,
        y: xy * b.y / b.z,
        i: b.z * table.i_scale * T::of(I_RAW_PER_MODEL),
    };
    if raw.x.is_finite() && raw.y.is_finite() && raw.i.is_finite() {
        Ok(raw)
    } else {
        Err(ModelError::NoSignal)
    }
}

/// `x` clamped to [-1, 1] (NaN stays NaN, as `f64::clamp`).
#[inline]
fn clamp_unit<T: Real>(x: T) -> T {
    let one = T::one();
    if x < -one {
        -one
    } else if x > one {
        one
    } else {
        x
    }
}

/// Incidence angle in degrees from the cosine `n.r` (eq 3.14), clamped against rounding.
#[inline]
pub(crate) fn incidence_deg<T: Real>(cos_incidence: T) -> T {
    clamp_unit(cos_incidence).portable_acos().to_deg()
}

/// Detailed forward model, eqs 5.10-5.18: a beacon at `beacon_n_in` (inches, N frame) with
/// emitter `led` to raw X, Y, I (before quantisation and saturation).
pub fn forward_in(
    table: &CalibrationTable,
    beacon_n_in: &Vector3<f64>,
    led: &LedEmitter,
) -> Result<RawXyi, ModelError> {
    forward_in_with_normals(table, &table.cell_normals(), beacon_n_in, led)
}

/// [`forward_in`] with the cell normals of eq 5.18 already evaluated
/// (`table.cell_normals()`, which costs more than the rest of the model): for callers that
/// evaluate one table many times (the emulator, the SIL truth). Same result, bit for bit,
/// as [`forward_in`] when `normals == table.cell_normals()`.
pub fn forward_in_with_normals(
    table: &CalibrationTable,
    normals: &[Vector3<f64>; 4],
    beacon_n_in: &Vector3<f64>,
    led: &LedEmitter,
) -> Result<RawXyi, ModelError> {
    forward_in_table(&ModelTable::with_normals(table, normals), beacon_n_in, led)
}

/// [`forward_in`] in precision `T`, from a [`ModelTable`].
pub fn forward_in_table<T: Real>(
    table: &ModelTable<T>,
    beacon_n_in: &Vector3<T>,
    led: &LedEmitter<T>,
) -> Result<RawXyi<T>, ModelError> {
    if !finite3(beacon_n_in) || !led.power.is_finite() || !finite3(&led.axis_n) {
        return Err(ModelError::NonFinite);
    }
    let zero = T::zero();
    let axis_len = fpu_norm(&led.axis_n);
    if !(led.power >= zero) || !(axis_len > zero) || !axis_len.is_finite() {
        return Err(ModelError::InvalidEmitter);
    }
    let axis = led.axis_n / axis_len;
    let mut i_star = [zero; 4];
    let cells = i_star.iter_mut().zip(table.normals.iter().zip(&table.g));
    for (cell, (out, (normal, gain))) in cells.enumerate() {
        let d = table
            .cell_position_in
            .get(cell)
            .copied()
            .unwrap_or_default();
        let r_vec = beacon_n_in - d; // eq 5.16
        let r = fpu_norm(&r_vec);
        if !(r >= T::of(MIN_RANGE_IN)) {
            return Err(if r.is_finite() {
                ModelError::TooClose {
                    cell,
                    range_in: r.widen(),
                }
            } else {
                ModelError::NonFinite
            });
        }
        let r_hat = r_vec / r;
        let cos_inc = normal.dot(&r_hat);
        if cos_inc <= zero {
            continue; // eq 3.9: a cell facing away contributes nothing, o included
        }
        let p_t = king_polynomial(&table.beta, incidence_deg(cos_inc)); // eqs 3.13-3.14
                                                                        // eq 3.38: gamma between the LED axis and the LED-to-cell direction (-r_hat).
        let gamma_deg = incidence_deg(-axis.dot(&r_hat));
        let p0_i = led.power * led_relative_power(gamma_deg);
        let signal = p0_i * (p_t * cos_inc + table.o) / (r * r); // eq 5.15
        *out = *gain * signal; // eq 5.14, linear term
    }
    to_raw(table, &apply_l(table, &i_star))
}

/// [`forward_in`] with the beacon position in metres (N frame). The LED power keeps its
/// model units (see [`LedEmitter`]).
pub fn forward_m(
    table: &CalibrationTable,
    beacon_n_m: &Vector3<f64>,
    led: &LedEmitter,
) -> Result<RawXyi, ModelError> {
    forward_in(table, &beacon_n_m.map(metres_to_inches), led)
}

/// [`forward_m`] with the cell normals already evaluated (see [`forward_in_with_normals`]).
pub fn forward_m_with_normals(
    table: &CalibrationTable,
    normals: &[Vector3<f64>; 4],
    beacon_n_m: &Vector3<f64>,
    led: &LedEmitter,
) -> Result<RawXyi, ModelError> {
    forward_in_with_normals(table, normals, &beacon_n_m.map(metres_to_inches), led)
}

/// [`forward_m`] in precision `T`, from a [`ModelTable`].
pub fn forward_m_table<T: Real>(
    table: &ModelTable<T>,
    beacon_n_m: &Vector3<T>,
    led: &LedEmitter<T>,
) -> Result<RawXyi<T>, ModelError> {
    forward_in_table(table, &beacon_n_m.map(metres_to_inches), led)
}

/// The simplified (far-field, eqs 5.27-5.29) model linearised around a direction: the
/// matrices `T = L G F S^T` (eq 5.34) and `B = L G o` (eq 5.33) with the King factors `F`
/// (eq 3.29) and the set of lit cells (eq 3.9) frozen at that direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimplifiedModel<T: Real = f64> {
    /// `T = L G F S^T`, eq 5.34.
    pub t: Matrix3<T>,
    /// `B = L G o`, eq 5.33 (lit cells only).
    pub b: Vector3<T>,
}

impl SimplifiedModel {
    /// Freezes `F` and the lit-cell mask at the unit direction `unit_n` (from `d_N`).
    pub fn at(table: &CalibrationTable, unit_n: &Vector3<f64>) -> Self {
        Self::at_with_normals(table, &table.cell_normals(), unit_n)
    }

    /// [`Self::at`] with the cell normals (eq 5.18) already evaluated.
    pub fn at_with_normals(
        table: &CalibrationTable,
        normals: &[Vector3<f64>; 4],
        unit_n: &Vector3<f64>,
    ) -> Self {
        Self::at_table(&ModelTable::with_normals(table, normals), unit_n)
    }
}

impl<T: Real> SimplifiedModel<T> {
    /// [`SimplifiedModel::at`] in precision `T`, from a [`ModelTable`].
    pub fn at_table(table: &ModelTable<T>, unit_n: &Vector3<T>) -> Self {
        let mut t = Matrix3::zeros();
        let mut b = Vector3::zeros();
        for (cell, n) in table.normals.iter().enumerate() {
            let cos_inc = n.dot(unit_n);
            if !(cos_inc > T::zero()) {
                continue; // eq 3.9
            }
            let f = king_polynomial(&table.beta, incidence_deg(cos_inc));
            let l_col = lg_column(table, cell);
            t += l_col * (n.transpose() * f);
            b += l_col * table.o;
        }
        Self { t, b }
    }

    /// `b^NS` up to the common factor `P0/r^2` (eq 5.30).
    #[inline]
    pub fn b_ns(&self, unit_n: &Vector3<T>) -> Vector3<T> {
        self.t * unit_n + self.b
    }
}

/// Simplified far-field model of eqs 5.27-5.36: raw X, Y for a direction from `d_N`
/// (normalised here; any non-zero finite vector is accepted).
pub fn simplified_xy(
    table: &CalibrationTable,
    unit_n: &Vector3<f64>,
) -> Result<[f64; 2], ModelError> {
    simplified_xy_with_normals(table, &table.cell_normals(), unit_n)
}

/// [`simplified_xy`] with the cell normals already evaluated (see
/// [`forward_in_with_normals`]). Same bits as [`simplified_xy`].
pub fn simplified_xy_with_normals(
    table: &CalibrationTable,
    normals: &[Vector3<f64>; 4],
    unit_n: &Vector3<f64>,
) -> Result<[f64; 2], ModelError> {
    simplified_xy_table(&ModelTable::with_normals(table, normals), unit_n)
}

/// [`simplified_xy`] in precision `T`, from a [`ModelTable`].
pub fn simplified_xy_table<T: Real>(
    table: &ModelTable<T>,
    unit_n: &Vector3<T>,
) -> Result<[T; 2], ModelError> {
    if !finite3(unit_n) {
        return Err(ModelError::NonFinite);
    }
    let len = fpu_norm(unit_n);
    if !(len > T::zero()) || !len.is_finite() {
        return Err(ModelError::NonFinite);
    }
    let u = unit_n / len;
    let b = SimplifiedModel::at_table(table, &u).b_ns(&u);
    let raw = to_raw(table, &b)?;
    Ok([raw.x, raw.y])
}

#[cfg(test)]
mod tests {
    use super::*;
    use nav_types::SensitivityLevel;

    #[test]
    fn forward_with_precomputed_normals_is_bit_identical() {
        for level in SensitivityLevel::ALL {
            let t = CalibrationTable::appendix_b(level);
            let normals = t.cell_normals();
            for k in 0..200 {
                let a = k as f64 * 0.037;
                let b_in = t.head_position_in()
                    + Vector3::new(
                        8.0 * libm::sin(a),
                        6.0 * libm::cos(1.3 * a),
                        3.0 + k as f64 * 0.1,
                    );
                let led = LedEmitter {
                    power: 1.0 + a,
                    axis_n: Vector3::new(0.1 * libm::cos(a), 0.2, -1.0),
                };
                let want = forward_in(&t, &b_in, &led);
                let got = forward_in_with_normals(&t, &normals, &b_in, &led);
                match (want, got) {
                    (Ok(w), Ok(g)) => {
                        assert_eq!(
                            [w.x, w.y, w.i].map(f64::to_bits),
                            [g.x, g.y, g.i].map(f64::to_bits)
                        );
                    }
                    (w, g) => assert_eq!(w, g),
                }
                let u = b_in - t.head_position_in();
                assert_eq!(
                    simplified_xy(&t, &u).map(|v| v.map(f64::to_bits)),
                    simplified_xy_with_normals(&t, &normals, &u).map(|v| v.map(f64::to_bits))
                );
                let b_m = b_in.map(nav_types::units::inches_to_metres);
                assert_eq!(
                    forward_m(&t, &b_m, &led),
                    forward_m_with_normals(&t, &normals, &b_m, &led)
                );
            }
        }
    }

    fn boresight(table: &CalibrationTable, range_in: f64) -> RawXyi {
        let b = table.head_position_in() + Vector3::new(0.0, 0.0, range_in);
        forward_in(table, &b, &LedEmitter::facing_sensor(1.0)).unwrap()
    }

    #[test]
    fn boresight_intensity_follows_inverse_square_in_fig_35_37_range() {
        let t = CalibrationTable::appendix_b(SensitivityLevel::L1);
        let (i5, i10, i30) = (
            boresight(&t, 5.0).i,
            boresight(&t, 10.0).i,
            boresight(&t, 30.0).i,
        );
        // Figs 35/37: intensities of roughly 500-25,000 over the CTA's 5-30 in.
        assert!(i30 > 500.0 && i30 < 1500.0, "{i30}");
        assert!(i5 > 15_000.0 && i5 < 40_000.0, "{i5}");
        // Eq 5.1: I ~ k0 / r^2 (to within the near-field and LED-profile effects).
        assert!((i10 / i30 / 9.0 - 1.0).abs() < 0.03, "{}", i10 / i30);
        assert!((i5 / i10 / 4.0 - 1.0).abs() < 0.03, "{}", i5 / i10);
    }

    #[test]
    fn cells_facing_away_contribute_nothing() {
        let t = CalibrationTable::appendix_b(SensitivityLevel::L1);
        // Behind the board: no cell is lit.
        let led = LedEmitter::facing_sensor(1.0);
        assert_eq!(
            forward_in(&t, &Vector3::new(0.6, 0.07, -10.0), &led),
            Err(ModelError::NoSignal)
        );
        // Far toward +X, 70 deg off boresight: cell 1 (facing -X) is dark, so X jumps
        // up compared with 55 deg where all four are lit (eq 3.9).
        let d = t.head_position_in();
        let dir = |deg: f64| {
            let a = deg.to_radians();
            Vector3::new(libm::sin(a), 0.0, libm::cos(a))
        };
        let led_to = |u: &Vector3<f64>| LedEmitter {
            power: 1.0,
            axis_n: -u,
        };
        let x55 = forward_in(&t, &(d + dir(55.0) * 1e4), &led_to(&dir(55.0)))
            .unwrap()
            .x;
        let x70 = forward_in(&t, &(d + dir(70.0) * 1e4), &led_to(&dir(70.0)))
            .unwrap()
            .x;
        assert!(x70 > 1.5 * x55, "{x55} {x70}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let t = CalibrationTable::appendix_b(SensitivityLevel::L1);
        let led = LedEmitter::facing_sensor(1.0);
        assert_eq!(
            forward_in(&t, &Vector3::new(f64::NAN, 0.0, 1.0), &led),
            Err(ModelError::NonFinite)
        );
        assert_eq!(
            forward_in(&t, &t.cell_position_vec_in(0), &led),
            Err(ModelError::TooClose {
                cell: 0,
                range_in: 0.0
            })
        );
        let dark = LedEmitter {
            power: -1.0,
            axis_n: Vector3::z(),
        };
        assert_eq!(
            forward_in(&t, &Vector3::new(0.0, 0.0, 10.0), &dark),
            Err(ModelError::InvalidEmitter)
        );
        assert_eq!(
            simplified_xy(&t, &Vector3::zeros()),
            Err(ModelError::NonFinite)
        );
    }

    #[test]
    fn metres_and_inches_agree() {
        let t = CalibrationTable::appendix_b(SensitivityLevel::L2);
        let b_in = Vector3::new(3.0, -2.0, 12.0);
        let led = LedEmitter::facing_sensor(1.0);
        let a = forward_in(&t, &b_in, &led).unwrap();
        let b = forward_m(&t, &(b_in * 0.0254), &led).unwrap();
        assert!((a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9);
        assert!((a.i / b.i - 1.0).abs() < 1e-12);
    }

    #[test]
    fn far_field_detailed_model_tends_to_simplified_model() {
        for level in SensitivityLevel::ALL {
            let t = CalibrationTable::appendix_b(level);
            let u = Vector3::new(0.3, -0.2, 0.9).normalize();
            let led = LedEmitter {
                power: 1.0,
                axis_n: -u,
            };
            let far = forward_in(&t, &(t.head_position_in() + u * 1e5), &led).unwrap();
            let s = simplified_xy(&t, &u).unwrap();
            assert!((far.x - s[0]).abs() < 0.1 && (far.y - s[1]).abs() < 0.1);
        }
    }
}

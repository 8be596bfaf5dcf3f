//! Calibration tables of the detailed model (eqs 5.13-5.24): one [`CalibrationTable`] per
//! sensitivity level, four of them in a [`UnitCalibration`].
//!
//! [`CalibrationTable::appendix_b`] holds the coefficients the dissertation fitted for its
//! test unit (Appendix B, Tables XIX-XXIV, plus the `I_scale` of eq B.4). A unit-specific
//! calibration (the calibration-fit crate) produces a table of the same type; every table
//! that enters the model from outside goes through [`CalibrationTable::validate`].

use nalgebra::Vector3;
use nav_types::units::METRES_PER_INCH;
use nav_types::{Real, SensitivityLevel};
use serde::{Deserialize, Serialize};

/// Why a calibration table was rejected: which level's table, which coefficient (its
/// field, the dissertation table it comes from and its index in the field), what was found
/// and what is allowed.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A coefficient is NaN or infinite.
    #[error(
        "level {} calibration: {field}[{index}] ({source_table}) is {value}, not a finite number",
        .level.number()
    )]
    NonFinite {
        /// The level of the rejected table.
        level: SensitivityLevel,
        /// The [`CalibrationTable`] field.
        field: &'static str,
        /// Where the coefficient comes from in the dissertation.
        source_table: &'static str,
        /// Index of the coefficient within the field (row-major for `cell_position_in`).
        index: usize,
        /// The value found.
        value: f64,
    },
    /// A coefficient is finite but outside the plausible range.
    #[error(
        "level {} calibration: {field}[{index}] ({source_table}) is {value}, outside the plausible {min} to {max}",
        .level.number()
    )]
    OutOfRange {
        /// The level of the rejected table.
        level: SensitivityLevel,
        /// The [`CalibrationTable`] field.
        field: &'static str,
        /// Where the coefficient comes from in the dissertation.
        source_table: &'static str,
        /// Index of the coefficient within the field (row-major for `cell_position_in`).
        index: usize,
        /// The value found.
        value: f64,
        /// Smallest value allowed.
        min: f64,
        /// Largest value allowed.
        max: f64,
    },
    /// The King polynomial (eq 3.13, Table XXII) is not positive at a cell's boresight
    /// incidence, so that cell would read nothing or flip sign on the boresight.
    #[error(
        "level {} calibration: King polynomial (Table XXII beta) is {value}, not positive, at cell {cell}'s boresight incidence of {incidence_deg} degrees",
        .level.number()
    )]
    KingNotPositive {
        /// The level of the rejected table.
        level: SensitivityLevel,
        /// The cell (0-3).
        cell: usize,
        /// The incidence angle of the boresight on that cell, degrees.
        incidence_deg: f64,
        /// The polynomial's value there.
        value: f64,
    },
    /// A table of a [`UnitCalibration`] sits in the wrong slot (its level does not match).
    #[error(
        "the slot of sensitivity level {} holds the table of level {}",
        .slot.number(),
        .found.number()
    )]
    LevelMismatch {
        /// The level of the slot.
        slot: SensitivityLevel,
        /// The level the table in it says it describes.
        found: SensitivityLevel,
    },
}

/// One sensitivity level's calibration of one unit: Tables XIX-XXIV plus `I_scale` (eq B.4).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationTable {
    /// The sensitivity level this table describes.
    pub level: SensitivityLevel,
    /// Table XIX `eps_1..eps_4`: cross-coupling entries of the map `L` (eq 5.13).
    pub epsilon: [f64; 4],
    /// Table XIX `s_I1..s_I4`: the intensity row of `L` (eq 5.13).
    pub s_i: [f64; 4],
    /// Table XX amplifier gains, `g[0] = 1` (eq 5.14 linearised, eq 5.21 normalised to PV_1).
    pub g: [f64; 4],
    /// Table XXI `phi_1i`, cell normal elevation above the board plane, radians (eq 5.18).
    pub phi_rad: [f64; 4],
    /// Table XXI `rho_1i`, cell normal azimuth from +X, radians (eq 5.18).
    pub rho_rad: [f64; 4],
    /// Table XXII King polynomial `beta_0..beta_5`, incidence angle in DEGREES (eq 3.13).
    pub beta: [f64; 6],
    /// Table XXIII cell centres `d_i`, inches, N frame.
    pub cell_position_in: [[f64; 3]; 4],
    /// Table XXIV bias `o` (one value per level although eq 5.15 writes `o_i`).
    pub o: f64,
    /// Output scale of eq B.4 (`I_NS = I_model * I_scale * 65536`).
    pub i_scale: f64,
}

/// Table XXIII: cell centres, inches, the same for all four levels.
const D_TABLE_XXIII_IN: [[f64; 3]; 4] = [
    [0.443, 0.077, 0.560],
    [0.593, -0.073, 0.560],
    [0.743, 0.077, 0.560],
    [0.593, 0.220, 0.560],
];

impl CalibrationTable {
    /// The Appendix B coefficients of the dissertation's test unit for `level`.
    pub fn appendix_b(level: SensitivityLevel) -> Self {
        // Columns of Tables XIX-XXIV and the I_scale list under eq B.4, by level.
        let (epsilon, s_i, g, phi_rad, rho_rad, beta, o, i_scale) = match level {
            SensitivityLevel::L1 => (
                [-0.0263, -0.0427, 0.0297, 0.0114],
                [0.1702, 0.3483, 0.1611, 0.3382],
                [1.0, 1.0744, 1.0672, 1.0349],
                [1.0428, 1.0547, 1.0541, 1.0569],
                [3.1635, -1.5570, 0.0075, 1.5385],
                [1.0, -0.003262, 3.408e-4, -1.317e-5, 2.457e-7, -1.777e-9],
                0.9034,
                6.213,
            ),
            SensitivityLevel::L2 => (
                [-0.0583, -0.0657, 0.0227, -0.0039],
                [0.1506, 0.3670, 0.1158, 0.3472],
                [1.0, 1.0938, 1.1224, 1.0777],
                [1.0292, 1.0467, 1.0466, 1.0534],
                [3.1495, -1.5547, 0.0114, 1.5270],
                [1.0, -0.003298, 3.435e-4, -1.310e-5, 2.437e-7, -1.752e-9],
                0.9063,
                4.906,
            ),
            SensitivityLevel::L3 => (
                [-0.0761, -0.0799, -0.0013, -0.0250],
                [0.1580, 0.3066, 0.1145, 0.2819],
                [1.0, 1.0911, 1.1625, 1.1227],
                [1.0436, 1.0586, 1.0645, 1.0756],
                [3.1509, -1.5491, 0.0090, 1.5214],
                [1.0, -0.003279, 3.416e-4, -1.315e-5, 2.471e-7, -1.7e-9],
                1.1392,
                3.921,
            ),
            SensitivityLevel::L4 => (
                [-0.0675, -0.0734, -0.0034, -0.0273],
                [0.1298, 0.3293, 0.0889, 0.3026],
                [1.0, 1.0752, 1.1433, 1.1104],
                [1.0405, 1.0528, 1.0600, 1.0712],
                [3.1481, -1.5479, 0.0146, 1.5196],
                [1.0, -0.0031325, 3.4038e-4, -1.209e-5, 2.484e-7, -1.777e-9],
                1.1703,
                3.608,
            ),
        };
        Self {
            level,
            epsilon,
            s_i,
            g,
            phi_rad,
            rho_rad,
            beta,
            cell_position_in: D_TABLE_XXIII_IN,
            o,
            i_scale,
        }
    }

    /// Checks that every coefficient is finite and physically plausible, so that the model
    /// evaluated with this table can never divide by zero on the boresight or flip a cell.
    ///
    /// Plausible ranges (wide enough for any real unit, narrow enough to catch a corrupt
    /// upload): `|eps| <= 0.5`, `s_I in (0, 2]`, `g[0] == 1`, `g in (0.5, 2)`,
    /// `phi in [0.6, 1.4]` rad (cells tilted 10-55 deg from boresight), `|rho| <= 2 pi`,
    /// `beta_0 in [0.5, 1.5]`, `|d| <= 5 in`, `o in [0, 5]`, `I_scale in (0, 100]`, and the
    /// King factor positive at the boresight incidence of every cell.
    pub fn validate(&self) -> Result<(), CalibrationError> {
        self.check_finite()?;
        self.check_ranges()?;
        for (cell, phi) in self.phi_rad.iter().enumerate() {
            let incidence_deg = 90.0 - phi.to_degrees();
            let value = crate::optics::king_polynomial(&self.beta, incidence_deg);
            if value <= 0.0 {
                return Err(CalibrationError::KingNotPositive {
                    level: self.level,
                    cell,
                    incidence_deg,
                    value,
                });
            }
        }
        Ok(())
    }

    /// Every coefficient is a finite number.
    fn check_finite(&self) -> Result<(), CalibrationError> {
        let finite = |field, source_table, v: &[f64]| match first_non_finite(v) {
            None => Ok(()),
            Some((index, value)) => Err(CalibrationError::NonFinite {
                level: self.level,
                field,
                source_table,
                index,
                value,
            }),
        };
        finite("epsilon", "Table XIX", &self.epsilon)?;
        finite("s_i", "Table XIX", &self.s_i)?;
        finite("g", "Table XX", &self.g)?;
        finite("phi_rad", "Table XXI", &self.phi_rad)?;
        finite("rho_rad", "Table XXI", &self.rho_rad)?;
        finite("beta", "Table XXII", &self.beta)?;
        let cells = self.cell_position_in.as_flattened();
        finite("cell_position_in", "Table XXIII", cells)?;
        finite("o", "Table XXIV", &[self.o])?;
        finite("i_scale", "eq B.4", &[self.i_scale])
    }

    /// Every coefficient within its plausible range (see [`Self::validate`]).
    fn check_ranges(&self) -> Result<(), CalibrationError> {
        let within =
            |field, source_table, v: &[f64], min: f64, max: f64| match first_outside(v, min, max) {
                None => Ok(()),
                Some((index, value)) => Err(CalibrationError::OutOfRange {
                    level: self.level,
                    field,
                    source_table,
                    index,
                    value,
                    min,
                    max,
                }),
            };
        let [g0, ..] = self.g;
        let [beta0, ..] = self.beta;
        within("epsilon", "Table XIX", &self.epsilon, -0.5, 0.5)?;
        within("s_i", "Table XIX", &self.s_i, 1e-6, 2.0)?;
        // g is normalised to the first cell (eq 5.21), so g[0] is exactly 1.
        within("g", "Table XX", &[g0], 1.0, 1.0)?;
        within("g", "Table XX", &self.g, 0.5, 2.0)?;
        within("phi_rad", "Table XXI", &self.phi_rad, 0.6, 1.4)?;
        let rho_max = 2.0 * core::f64::consts::PI;
        within("rho_rad", "Table XXI", &self.rho_rad, -rho_max, rho_max)?;
        within("beta", "Table XXII", &[beta0], 0.5, 1.5)?;
        let cells = self.cell_position_in.as_flattened();
        within("cell_position_in", "Table XXIII", cells, -5.0, 5.0)?;
        within("o", "Table XXIV", &[self.o], 0.0, 5.0)?;
        within("i_scale", "eq B.4", &[self.i_scale], 1e-6, 100.0)
    }

    /// The nominal sensor head location `d_N`, the mean of the four cell centres (eq 5.27),
    /// inches, N frame.
    pub fn head_position_in(&self) -> Vector3<f64> {
        let mut sum = Vector3::zeros();
        for d in &self.cell_position_in {
            sum += Vector3::new(d[0], d[1], d[2]);
        }
        sum / 4.0
    }

    /// [`Self::head_position_in`] in metres.
    pub fn head_position_m(&self) -> Vector3<f64> {
        self.head_position_in() * METRES_PER_INCH
    }

    /// The cell unit normals `n_i` of eq 5.18, N frame (the columns of `S`, eq 5.17).
    ///
    /// Each angle goes through one `sincos` (one argument reduction instead of two, and
    /// `cos phi` once instead of twice): the same bits as separate `sin` and `cos`, at about
    /// half the cost (this runs in every forward-model and inverse call). Callers that
    /// evaluate the model many times with one table keep the result and use
    /// [`crate::forward::forward_in_with_normals`].
    pub fn cell_normals(&self) -> [Vector3<f64>; 4] {
        self.cell_normals_in()
    }

    /// [`Self::cell_normals`] evaluated in precision `T` (the angles narrowed first; the
    /// same bits as `cell_normals` for `f64`).
    pub fn cell_normals_in<T: Real>(&self) -> [Vector3<T>; 4] {
        let mut normals = [Vector3::zeros(); 4];
        let angles = self.phi_rad.iter().zip(&self.rho_rad);
        for (n, (phi, rho)) in normals.iter_mut().zip(angles) {
            let (sin_phi, cos_phi) = T::of(*phi).portable_sin_cos();
            let (sin_rho, cos_rho) = T::of(*rho).portable_sin_cos();
            *n = Vector3::new(cos_phi * cos_rho, cos_phi * sin_rho, sin_phi);
        }
        normals
    }

    /// The cell centre `d_i` as a vector, inches, N frame (Table XXIII).
    pub fn cell_position_vec_in(&self, cell: usize) -> Vector3<f64> {
        let d = self.cell_position_in.get(cell).copied().unwrap_or([0.0; 3]);
        Vector3::new(d[0], d[1], d[2])
    }
}

/// All four levels of one sensor unit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitCalibration {
    /// Tables for levels 1-4, in order (`tables[level.index()]`).
    pub tables: [CalibrationTable; 4],
}

impl UnitCalibration {
    /// The Appendix B unit (the dissertation's test sensor).
    pub fn appendix_b() -> Self {
        Self {
            tables: SensitivityLevel::ALL.map(CalibrationTable::appendix_b),
        }
    }

    /// The table of one level.
    pub fn table(&self, level: SensitivityLevel) -> &CalibrationTable {
        level.pick(&self.tables)
    }

    /// Validates every table and that each sits in its own level's slot.
    pub fn validate(&self) -> Result<(), CalibrationError> {
        for (slot, table) in SensitivityLevel::ALL.iter().zip(self.tables.iter()) {
            if table.level != *slot {
                return Err(CalibrationError::LevelMismatch {
                    slot: *slot,
                    found: table.level,
                });
            }
            table.validate()?;
        }
        Ok(())
    }
}

/// The first coefficient of `v` that is not a finite number, with its index. Out of line,
/// as is [`first_outside`]: inlined at each of the table checks' twenty call sites, with
/// the loops unrolled over the fixed-size tables, they were 5.5 KB of the flight image
/// (docs/performance.md, 2026-12-18).
#[inline(never)]
fn first_non_finite(v: &[f64]) -> Option<(usize, f64)> {
    v.iter().copied().enumerate().find(|(_, x)| !x.is_finite())
}

/// The first coefficient of `v` outside `[min, max]` (or NaN), with its index.
#[inline(never)]
fn first_outside(v: &[f64], min: f64, max: f64) -> Option<(usize, f64)> {
    v.iter()
        .copied()
        .enumerate()
        .find(|(_, x)| !(*x >= min && *x <= max))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::ToString;

    /// Eq 5.18 with separate `sin` and `cos` calls (the reference for the `sincos` form).
    fn normal_reference(phi: f64, rho: f64) -> [f64; 3] {
        [
            libm::cos(phi) * libm::cos(rho),
            libm::cos(phi) * libm::sin(rho),
            libm::sin(phi),
        ]
    }

    #[test]
    fn cell_normals_are_bit_identical_to_separate_sin_and_cos() {
        for t in &UnitCalibration::appendix_b().tables {
            let got = t.cell_normals();
            for (i, n) in got.iter().enumerate() {
                let want = normal_reference(t.phi_rad[i], t.rho_rad[i]);
                for k in 0..3 {
                    assert_eq!(
                        n[k].to_bits(),
                        want[k].to_bits(),
                        "level {:?} cell {i}",
                        t.level
                    );
                }
            }
        }
        // Any angle a fitted table may carry, including zero, tiny and multiples of pi/2.
        let mut t = CalibrationTable::appendix_b(SensitivityLevel::L1);
        let specials = [
            0.0,
            1e-9,
            -1e-9,
            2e-8,
            core::f64::consts::FRAC_PI_2,
            -3.0,
            3.2,
        ];
        let sweep = (0..4000).map(|k| -7.0 + 14.0 * k as f64 / 3999.0);
        let angles = specials.iter().copied().chain(sweep);
        for (k, phi) in angles.enumerate() {
            let rho = specials[k % specials.len()] + 0.5 * phi;
            t.phi_rad[0] = phi;
            t.rho_rad[0] = rho;
            let got = t.cell_normals()[0];
            let want = normal_reference(phi, rho);
            for k in 0..3 {
                assert_eq!(got[k].to_bits(), want[k].to_bits(), "phi {phi} rho {rho}");
            }
        }
    }

    #[test]
    fn appendix_b_tables_validate_and_carry_eq_b4_scales() {
        let unit = UnitCalibration::appendix_b();
        assert_eq!(unit.validate(), Ok(()));
        let scales: [f64; 4] = SensitivityLevel::ALL.map(|l| unit.table(l).i_scale);
        assert_eq!(scales, [6.213, 4.906, 3.921, 3.608]);
        // Table XXIV.
        assert_eq!(unit.table(SensitivityLevel::L3).o, 1.1392);
    }

    #[test]
    fn cell_normals_face_the_four_directions_30_deg_off_boresight() {
        let t = CalibrationTable::appendix_b(SensitivityLevel::L1);
        let n = t.cell_normals();
        // Cell 1 faces -X, 2 -Y, 3 +X, 4 +Y (rho ~ pi, -pi/2, 0, +pi/2), all ~30 deg tilted.
        let expect = [
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
        ];
        for (ni, e) in n.iter().zip(expect.iter()) {
            assert!((ni.norm() - 1.0).abs() < 1e-12);
            assert!(ni.dot(e) > 0.48 && ni.dot(e) < 0.52, "{ni:?}");
            let tilt_deg = libm::acos(ni.z).to_degrees();
            assert!((tilt_deg - 30.0).abs() < 1.5, "{tilt_deg}");
        }
    }

    #[test]
    fn head_position_is_mean_of_table_xxiii() {
        let t = CalibrationTable::appendix_b(SensitivityLevel::L2);
        let d = t.head_position_in();
        assert!((d - Vector3::new(0.593, 0.07525, 0.56)).norm() < 1e-12);
        assert!((t.head_position_m() - d * 0.0254).norm() < 1e-15);
        // D (section III.C): the distance between opposing cells is 0.3 in.
        let d13 = (t.cell_position_vec_in(2) - t.cell_position_vec_in(0)).norm();
        assert!((d13 - 0.3).abs() < 1e-12);
    }

    #[test]
    fn corrupt_tables_are_rejected() {
        let good = CalibrationTable::appendix_b(SensitivityLevel::L1);
        let mut t = good;
        t.beta[3] = f64::NAN;
        let e = t.validate().unwrap_err();
        assert!(
            matches!(
                e,
                CalibrationError::NonFinite {
                    level: SensitivityLevel::L1,
                    field: "beta",
                    index: 3,
                    value,
                    ..
                } if value.is_nan()
            ),
            "{e:?}"
        );
        let mut t = good;
        t.g[0] = 1.1;
        let e = t.validate().unwrap_err();
        assert_eq!(
            e,
            CalibrationError::OutOfRange {
                level: SensitivityLevel::L1,
                field: "g",
                source_table: "Table XX",
                index: 0,
                value: 1.1,
                min: 1.0,
                max: 1.0,
            }
        );
        assert_eq!(
            e.to_string(),
            "level 1 calibration: g[0] (Table XX) is 1.1, outside the plausible 1 to 1"
        );
        let mut t = CalibrationTable::appendix_b(SensitivityLevel::L3);
        t.phi_rad[1] = 0.0;
        assert!(matches!(
            t.validate(),
            Err(CalibrationError::OutOfRange {
                level: SensitivityLevel::L3,
                field: "phi_rad",
                index: 1,
                min: 0.6,
                max: 1.4,
                ..
            })
        ));
        let mut t = good;
        t.cell_position_in[2][1] = 6.0;
        assert!(matches!(
            t.validate(),
            Err(CalibrationError::OutOfRange {
                field: "cell_position_in",
                index: 7,
                value: 6.0,
                ..
            })
        ));
        let mut t = good;
        t.i_scale = -1.0;
        assert!(matches!(
            t.validate(),
            Err(CalibrationError::OutOfRange {
                field: "i_scale",
                value: -1.0,
                ..
            })
        ));
        // A King polynomial that vanishes at the cells' incidence (about 30 degrees).
        let mut t = good;
        t.beta[1] = -0.04;
        assert!(matches!(
            t.validate(),
            Err(CalibrationError::KingNotPositive { cell: 0, value, .. }) if value <= 0.0
        ));
        let mut unit = UnitCalibration::appendix_b();
        unit.tables.swap(0, 1);
        let e = unit.validate().unwrap_err();
        assert_eq!(
            e,
            CalibrationError::LevelMismatch {
                slot: SensitivityLevel::L1,
                found: SensitivityLevel::L2
            }
        );
        assert_eq!(
            e.to_string(),
            "the slot of sensitivity level 1 holds the table of level 2"
        );
    }
}

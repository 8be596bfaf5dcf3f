//! Stage 1: the pin-hole model fit per plate height (section V.B.1, Table XVI, Fig 48).
//!
//! Model (eq 4.2): `[X Y H]^T = H / b_3O * C_N^O (b - d) / |b - d|`, i.e. the LED direction
//! from the ideal sensor head `d`, rotated into the O frame by the 3-2-1 Euler sequence
//! (yaw psi about z, pitch theta about y, roll phi about x: `C = R1(phi) R2(theta)
//! R3(psi)`), projected on the "ceiling" at height H by the model crate's
//! `pinhole::project` (inverse of eq 4.1). Unknowns `[H d_1 d_2 yaw pitch roll]`; `d_3` is
//! held at 0.56 in as in the dissertation ([62]: H and d_3 cannot be separated).
//!
//! Fitted per height with the same weights as stage 2 and the session offsets of stage 2
//! removed. Uncertainties are the formal 1-sigma scaled by the misfit (the pin-hole model
//! does not reach the noise floor; section V.B.1). The Table XVI summary gives, per level,
//! the mean +- standard deviation over heights of d_1, d_2 and the angles (our reading of
//! the table's "+-": the parameters "were varying with height") and H at the top height.

use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};
use nav_types::SensitivityLevel;
use northstar_model::pinhole;

use crate::lm::{self, LmOptions, Problem};
use crate::points::FitPoint;

/// d_3 of Table XVI, held fixed (inches).
pub const D3_FIXED_IN: f64 = 0.56;

/// Table XVI as printed: per level `[value, +-]` for d_1, d_2 (in), yaw, pitch, roll (deg),
/// and H at 30 in.
pub const TABLE_XVI: [[[f64; 2]; 5]; 4] = [
    [
        [0.57, 0.15],
        [0.17, 0.20],
        [0.65, 0.32],
        [0.13, 0.60],
        [0.17, 0.25],
    ],
    [
        [0.73, 0.20],
        [0.08, 0.23],
        [0.50, 0.41],
        [0.03, 0.60],
        [0.18, 0.25],
    ],
    [
        [0.79, 0.23],
        [0.04, 0.09],
        [0.47, 0.20],
        [-0.27, 0.50],
        [0.20, 0.24],
    ],
    [
        [0.83, 0.25],
        [0.03, 0.09],
        [0.43, 0.22],
        [-0.29, 0.47],
        [0.22, 0.22],
    ],
];

/// 3-2-1 Euler DCM `C_N^O = R1(roll) R2(pitch) R3(yaw)` (passive rotations).
pub fn dcm_321(yaw_rad: f64, pitch_rad: f64, roll_rad: f64) -> Matrix3<f64> {
    let (s3, c3) = yaw_rad.sin_cos();
    let (s2, c2) = pitch_rad.sin_cos();
    let (s1, c1) = roll_rad.sin_cos();
    let r3 = Matrix3::new(c3, s3, 0.0, -s3, c3, 0.0, 0.0, 0.0, 1.0);
    let r2 = Matrix3::new(c2, 0.0, -s2, 0.0, 1.0, 0.0, s2, 0.0, c2);
    let r1 = Matrix3::new(1.0, 0.0, 0.0, 0.0, c1, s1, 0.0, -s1, c1);
    r1 * r2 * r3
}

/// Pin-hole parameters of one height.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeParameters {
    /// Ceiling height H (raw units).
    pub h: f64,
    /// Head position d_1, d_2 (inches); d_3 = [`D3_FIXED_IN`].
    pub d_in: [f64; 2],
    /// Yaw, pitch, roll of N to O (3-2-1), radians.
    pub ypr_rad: [f64; 3],
}

impl PinholeParameters {
    /// Predicted raw X, Y for an LED at `b_n_in` (eq 4.2).
    pub fn predict(&self, b_n_in: &Vector3<f64>) -> Option<[f64; 2]> {
        let v = b_n_in - Vector3::new(self.d_in[0], self.d_in[1], D3_FIXED_IN);
        let u = v.try_normalize(1e-12)?;
        let c = dcm_321(self.ypr_rad[0], self.ypr_rad[1], self.ypr_rad[2]);
        pinhole::project(&(c * u), self.h)
    }

    fn to_vector(self) -> DVector<f64> {
        DVector::from_vec(vec![
            self.h / H_SCALE,
            self.d_in[0],
            self.d_in[1],
            self.ypr_rad[0],
            self.ypr_rad[1],
            self.ypr_rad[2],
        ])
    }

    fn from_vector(p: &DVector<f64>) -> Self {
        Self {
            h: p[0] * H_SCALE,
            d_in: [p[1], p[2]],
            ypr_rad: [p[3], p[4], p[5]],
        }
    }
}

/// The fit works on H / 10^4 so all six unknowns are of order one.
const H_SCALE: f64 = 1.0e4;

struct PinholeProblem<'a> {
    points: &'a [&'a FitPoint],
}

impl Problem for PinholeProblem<'_> {
    fn parameters(&self) -> usize {
        6
    }
    fn residuals(&self) -> usize {
        2 * self.points.len()
    }
    fn residual(&self, p: &DVector<f64>, out: &mut DVector<f64>) -> Result<(), String> {
        let pp = PinholeParameters::from_vector(p);
        for (k, fp) in self.points.iter().enumerate() {
            let m = pp
                .predict(&fp.led_n_in)
                .ok_or("LED behind the pin-hole ceiling")?;
            let w = fp.whiten * (fp.xy_raw - Vector2::new(m[0], m[1]));
            out[2 * k] = w.x;
            out[2 * k + 1] = w.y;
        }
        Ok(())
    }
    fn jacobian(&self, p: &DVector<f64>, jac: &mut DMatrix<f64>) -> Result<(), String> {
        let m = self.residuals();
        let mut rp = DVector::zeros(m);
        let mut rm = DVector::zeros(m);
        for j in 0..6 {
            let h = 1e-6 * p[j].abs().max(0.1);
            let mut q = p.clone();
            q[j] += h;
            self.residual(&q, &mut rp)?;
            q[j] -= 2.0 * h;
            self.residual(&q, &mut rm)?;
            jac.set_column(j, &((&rp - &rm) / (2.0 * h)));
        }
        Ok(())
    }
}

/// The pin-hole fit at one height.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeFit {
    /// Plate height, inches.
    pub height_in: f64,
    /// Points used.
    pub points: usize,
    /// Fitted parameters.
    pub params: PinholeParameters,
    /// 1-sigma of [H, d_1, d_2, yaw, pitch, roll] (raw, in, in, rad, rad, rad).
    pub sigmas: [f64; 6],
    /// RMS X, Y residual (raw).
    pub rms_raw: [f64; 2],
}

/// Fits eq 4.2 to the points of each height (points of one level, offsets removed).
pub fn fit_heights(
    level: SensitivityLevel,
    start_head_in: [f64; 2],
    points: &[FitPoint],
) -> Vec<Result<PinholeFit, String>> {
    let mut heights: Vec<f64> = points.iter().map(|p| p.height_in).collect();
    heights.sort_by(f64::total_cmp);
    heights.dedup();
    heights
        .into_iter()
        .map(|h| {
            let at: Vec<&FitPoint> = points.iter().filter(|p| p.height_in == h).collect();
            fit_one(level, start_head_in, h, &at)
        })
        .collect()
}

fn fit_one(
    level: SensitivityLevel,
    start_head_in: [f64; 2],
    height_in: f64,
    at: &[&FitPoint],
) -> Result<PinholeFit, String> {
    if at.len() < 6 {
        return Err(format!("height {height_in} in: only {} points", at.len()));
    }
    let start = PinholeParameters {
        h: pinhole::h_for(level),
        d_in: start_head_in,
        ypr_rad: [0.0; 3],
    };
    let problem = PinholeProblem { points: at };
    let sol = lm::solve(&problem, start.to_vector(), &LmOptions::default())?;
    let params = PinholeParameters::from_vector(&sol.parameters);
    let s = sol.sigmas();
    let mut ss = [0.0; 2];
    for fp in at {
        if let Some(m) = params.predict(&fp.led_n_in) {
            ss[0] += (fp.xy_raw.x - m[0]).powi(2);
            ss[1] += (fp.xy_raw.y - m[1]).powi(2);
        }
    }
    let n = at.len() as f64;
    Ok(PinholeFit {
        height_in,
        points: at.len(),
        params,
        sigmas: [s[0] * H_SCALE, s[1], s[2], s[3], s[4], s[5]],
        rms_raw: [(ss[0] / n).sqrt(), (ss[1] / n).sqrt()],
    })
}

/// Table XVI summary of one level: mean and standard deviation over heights of
/// `[d_1, d_2, yaw_deg, pitch_deg, roll_deg]`, and H at the top height.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeSummary {
    /// `[mean, std]` per quantity.
    pub stats: [[f64; 2]; 5],
    /// H at the highest fitted height.
    pub h_top: f64,
    /// That height, inches.
    pub top_height_in: f64,
}

/// Summarises per-height fits into the Table XVI layout.
pub fn summarise(fits: &[PinholeFit]) -> Option<PinholeSummary> {
    let top = fits
        .iter()
        .max_by(|a, b| a.height_in.total_cmp(&b.height_in))?;
    let vals = |f: &PinholeFit| {
        [
            f.params.d_in[0],
            f.params.d_in[1],
            f.params.ypr_rad[0].to_degrees(),
            f.params.ypr_rad[1].to_degrees(),
            f.params.ypr_rad[2].to_degrees(),
        ]
    };
    let n = fits.len() as f64;
    let mut stats = [[0.0; 2]; 5];
    for (q, st) in stats.iter_mut().enumerate() {
        let mean = fits.iter().map(|f| vals(f)[q]).sum::<f64>() / n;
        let var = if fits.len() > 1 {
            fits.iter()
                .map(|f| (vals(f)[q] - mean).powi(2))
                .sum::<f64>()
                / (n - 1.0)
        } else {
            0.0
        };
        *st = [mean, var.sqrt()];
    }
    Some(PinholeSummary {
        stats,
        h_top: top.params.h,
        top_height_in: top.height_in,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dcm_321_is_a_rotation_and_composes_in_order() {
        let c = dcm_321(0.3, -0.2, 0.1);
        assert!((c * c.transpose() - Matrix3::identity()).norm() < 1e-12);
        assert!((c.determinant() - 1.0).abs() < 1e-12);
        // Pure yaw: the N x axis seen in O is rotated by -yaw about z (passive).
        let y = dcm_321(0.5, 0.0, 0.0) * Vector3::x();
        assert!((y - Vector3::new(0.5f64.cos(), -(0.5f64.sin()), 0.0)).norm() < 1e-12);
    }

    /// Data generated by the pin-hole model itself are fitted exactly.
    #[test]
    fn recovers_pinhole_parameters_from_pinhole_data() {
        let truth = PinholeParameters {
            h: 17600.0,
            d_in: [0.6, 0.1],
            ypr_rad: [0.01, -0.005, 0.003],
        };
        let mut pts = Vec::new();
        for ix in -5..=5 {
            for iy in -5..=5 {
                let b = Vector3::new(ix as f64 * 1.5, iy as f64 * 1.5, 10.5);
                let m = truth.predict(&b).unwrap();
                pts.push(FitPoint {
                    session: 0,
                    session_index: 0,
                    height_in: 10.5,
                    led_id: 0,
                    led_n_in: b,
                    led: northstar_model::LedEmitter::facing_sensor(1.0),
                    xy_raw: Vector2::new(m[0], m[1]),
                    i_raw: 1000.0,
                    cov_mean_xy: nalgebra::Matrix2::identity(),
                    whiten: nalgebra::Matrix2::identity(),
                });
            }
        }
        let fits = fit_heights(SensitivityLevel::L1, [0.5, 0.0], &pts);
        let f = fits[0].as_ref().unwrap();
        assert!((f.params.h - truth.h).abs() < 1e-3, "{}", f.params.h);
        assert!((f.params.d_in[0] - 0.6).abs() < 1e-6);
        assert!((f.params.ypr_rad[1] + 0.005).abs() < 1e-8);
        assert!(f.rms_raw[0] < 1e-4);
    }
}

//! From pooled CSV points to fit points: selection (one level, the vertical-scan frequency
//! and autocalibration setting), rejection of unusable points (counted), and the weight of
//! each point, the inverse Cholesky factor of the covariance of its sample mean.
//!
//! Weight choice (documented in `docs/calibration.md`): eq 5.25 is the unweighted cost, but
//! the X, Y noise varies thirty-fold over the CTA (eqs 5.6-5.7: sigma ~ 1/I), so we
//! minimise `e^T W e` with `W = Sigma_mean^-1`, `Sigma_mean` = the sample X/Y covariance
//! of the point divided by its count (or, when the file carries no spread, the upper-left
//! block of eq 5.8 divided by the count). With equal noise this is eq 5.25 up to a factor.

use nalgebra::{Matrix2, Vector2, Vector3};
use nav_types::FrequencyId;
use northstar_model::{noise, CalibrationTable, LedEmitter, RawXyi};

use crate::csv::MeanPoint;

/// Which points a fit uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Selection {
    /// Only this modulation frequency (None: all). Default 2070 Hz (section IV.D.2).
    pub frequency: Option<FrequencyId>,
    /// Only this autocalibration setting (None: both). Default off (section IV.D.2).
    pub autocal: Option<bool>,
    /// Reject points with fewer samples than this.
    pub min_count: u32,
    /// Reject points where a cell sees the LED within this cosine of grazing incidence,
    /// `|n_i . r_i| < margin` (default 0.05, about 3 deg), for the start table.
    pub horizon_margin: f64,
}

impl Default for Selection {
    fn default() -> Self {
        Self {
            frequency: Some(crate::apparatus::F_2070),
            autocal: Some(false),
            min_count: 1,
            horizon_margin: 0.05,
        }
    }
}

/// Counts of points not used, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rejections {
    /// Another level, frequency or autocalibration setting, or too few samples.
    pub not_selected: usize,
    /// Mean intensity above the level's saturation intensity (section V.A.3).
    pub saturated: usize,
    /// X or Y at the end of the i16 range (clipped).
    pub clipped: usize,
    /// Degenerate covariance (zero spread and no usable noise model).
    pub degenerate: usize,
    /// A cell near grazing incidence: the forward model drops a cell that faces away
    /// (eq 3.9), `o` included, so its output jumps by `o P0 / r^2` there and the fit's
    /// derivatives are meaningless within a few degrees of it.
    pub near_horizon: usize,
}

/// Whether some cell of `table` sees `led_n_in` within `margin` of grazing incidence.
pub fn near_cell_horizon(table: &CalibrationTable, led_n_in: &Vector3<f64>, margin: f64) -> bool {
    let normals = table.cell_normals();
    (0..4).any(|c| {
        let r = led_n_in - table.cell_position_vec_in(c);
        let cos = normals[c].dot(&r) / r.norm().max(1e-12);
        cos.abs() < margin
    })
}

/// One observation ready for a fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitPoint {
    /// Power-cycle session id from the file.
    pub session: u32,
    /// Dense index of the session within the fit (0..sessions).
    pub session_index: usize,
    /// Plate height, inches.
    pub height_in: f64,
    /// LED id.
    pub led_id: u16,
    /// LED position, N frame, inches.
    pub led_n_in: Vector3<f64>,
    /// The LED as the forward model sees it (facing the sensor, -Z).
    pub led: LedEmitter,
    /// Measured mean X, Y (raw).
    pub xy_raw: Vector2<f64>,
    /// Measured mean intensity (raw).
    pub i_raw: f64,
    /// Covariance of the mean X, Y, raw^2.
    pub cov_mean_xy: Matrix2<f64>,
    /// `L^-1` with `L L^T = cov_mean_xy`: whitened residual = `whiten * e`.
    pub whiten: Matrix2<f64>,
}

/// Selects the points of `start.level` and prepares their weights; `start` (the fit's
/// initial table) decides which points are near a cell's horizon. Sessions are numbered
/// densely in ascending id order, so results do not depend on the file's row order.
pub fn fit_points(
    all: &[MeanPoint],
    start: &CalibrationTable,
    sel: &Selection,
) -> (Vec<FitPoint>, Vec<u32>, Rejections) {
    let level = start.level;
    let mut rej = Rejections::default();
    let sat = noise::saturation_intensity_raw(level);
    let mut out = Vec::new();
    for p in all {
        let k = &p.key;
        if k.level != level
            || sel.frequency.is_some_and(|f| f != k.frequency)
            || sel.autocal.is_some_and(|a| a != k.autocal)
            || p.count < sel.min_count
        {
            rej.not_selected += 1;
            continue;
        }
        let [x, y, i] = p.mean_raw;
        if i > sat {
            rej.saturated += 1;
            continue;
        }
        if x.abs() >= 32767.0 || y.abs() >= 32767.0 {
            rej.clipped += 1;
            continue;
        }
        let led_n_in = Vector3::new(p.led_n_in[0], p.led_n_in[1], p.led_n_in[2]);
        if near_cell_horizon(start, &led_n_in, sel.horizon_margin) {
            rej.near_horizon += 1;
            continue;
        }
        let n = f64::from(p.count.max(1));
        // Quantisation (1/12 raw^2 per sample) floors the variance of integer outputs.
        let q = 1.0 / 12.0;
        let cov = match p.sample_cov_raw {
            Some(c) => Matrix2::new(c[0].max(q), c[3], c[3], c[1].max(q)),
            None => {
                let m = noise::xy_covariance_raw(level, &RawXyi { x, y, i });
                Matrix2::new(m[(0, 0)].max(q), m[(0, 1)], m[(1, 0)], m[(1, 1)].max(q))
            }
        } / n;
        let Some(whiten) = inverse_cholesky_2x2(&cov) else {
            rej.degenerate += 1;
            continue;
        };
        out.push(FitPoint {
            session: k.session,
            session_index: 0,
            height_in: k.height_in(),
            led_id: k.led_id,
            led_n_in,
            led: LedEmitter::facing_sensor(p.led_p0),
            xy_raw: Vector2::new(x, y),
            i_raw: i,
            cov_mean_xy: cov,
            whiten,
        });
    }
    let mut sessions: Vec<u32> = out.iter().map(|p| p.session).collect();
    sessions.sort_unstable();
    sessions.dedup();
    for p in &mut out {
        p.session_index = sessions.binary_search(&p.session).unwrap_or(0);
    }
    (out, sessions, rej)
}

/// `L^-1` for the lower Cholesky factor `L` of a 2x2 covariance, if positive definite.
pub fn inverse_cholesky_2x2(c: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let a = c[(0, 0)];
    if a.is_nan() || a <= 0.0 || !a.is_finite() {
        return None;
    }
    let l11 = a.sqrt();
    let l21 = c[(1, 0)] / l11;
    let d = c[(1, 1)] - l21 * l21;
    if d.is_nan() || d <= 1e-12 * c[(1, 1)].abs() || !d.is_finite() {
        return None;
    }
    let l22 = d.sqrt();
    Some(Matrix2::new(1.0 / l11, 0.0, -l21 / (l11 * l22), 1.0 / l22))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_cholesky_whitens() {
        let c = Matrix2::new(4.0, 1.2, 1.2, 2.0);
        let w = inverse_cholesky_2x2(&c).unwrap();
        let white = w * c * w.transpose();
        assert!((white - Matrix2::identity()).norm() < 1e-12);
        assert!(inverse_cholesky_2x2(&Matrix2::new(1.0, 1.0, 1.0, 1.0)).is_none());
        assert!(inverse_cholesky_2x2(&Matrix2::new(-1.0, 0.0, 0.0, 1.0)).is_none());
    }
}

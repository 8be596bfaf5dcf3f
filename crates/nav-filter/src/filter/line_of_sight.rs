//! Line-of-sight fusion (issue 17 item 2): the filter updated directly with one calibrated
//! line of sight, the measurement GLSDC itself takes (eqs 6.1-6.4: the unit vector from a
//! sensor head to a beacon, in the sensor's N frame, with its tangent-plane covariance).
//!
//! Unlike a pose fix, a single line of sight constrains two of the twelve error states, so the
//! filter keeps tracking with fewer than three beacons, with one sensor, and where the
//! snapshot GLSDC pose degrades; it needs a state to start from (a first pose fix).
//!
//! Model (chaser frame; `C` the passive chaser → target attitude, `b` the beacon in target
//! axes, `h` the sensor head `X_d + A_dᵀ d_N`, `A` = `A_d` chaser → N):
//! `p = r + Cᵀ b − h`, `u = A p / |p|` (eqs 6.1-6.2). With the left attitude error
//! `C = (I − [δθ×]) Ĉ`, `Cᵀ b = Ĉᵀ b − Ĉᵀ [b×] δθ`. The residual is the gnomonic tangent
//! coordinates of the measured unit vector about the predicted one, `y = Eᵀ u_m / (ûᵀ u_m)`
//! (`E` two unit vectors normal to `û`), whose Jacobian is `J = Eᵀ A / |p̂|` (the radial part
//! `Eᵀ A p̂ = 0` drops), so `H = [J, −τJ, −J Ĉᵀ[b×], τ J Ĉᵀ[b×]]` with the latency `τ` as for a
//! pose fix. `R = Eᵀ R_u E` (2x2), the NIS is chi-square with 2 degrees of freedom, and the
//! covariance takes the Joseph form. Several lines of sight of one report are fused one after
//! the other (independent measurements: the sequential updates equal the batch one, Bierman
//! 1977, ch. II), which is why equal time stamps are accepted here.

use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use nav_types::{fpu_norm, fpu_normalize, skew, Real};

use super::{symmetrize, Matrix12, NavFilter, Rejection, UpdateOutcome};

type Matrix2x12<T> = SMatrix<T, 2, 12>;
type Matrix3x2<T> = SMatrix<T, 3, 2>;

/// One calibrated line of sight to a beacon.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineOfSightFix<T: Real = f64> {
    /// Measurement time on the filter's time base, microseconds.
    pub time_us: u64,
    /// The sensor head `X_d + A_dᵀ d_N`, chaser frame, metres.
    pub head_m: Vector3<T>,
    /// `A_d`: chaser-frame to sensor N-frame components.
    pub chaser_to_sensor: Matrix3<T>,
    /// The beacon, target frame, metres.
    pub beacon_m: Vector3<T>,
    /// Measured unit vector from the head toward the beacon, N frame.
    pub unit: Vector3<T>,
    /// Covariance of `unit` (rank 2, in its tangent plane), N frame, rad².
    pub covariance: Matrix3<T>,
}

/// Two unit vectors completing `u` (unit) to an orthonormal basis.
fn tangent_basis<T: Real>(u: &Vector3<T>) -> Matrix3x2<T> {
    // Cross with the axis least aligned with `u`: never near-parallel.
    let (ax, ay, az) = (u.x.abs(), u.y.abs(), u.z.abs());
    let axis = if ax <= ay && ax <= az {
        Vector3::x()
    } else if ay <= az {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let (e1, _) = fpu_normalize(&u.cross(&axis));
    let e2 = u.cross(&e1);
    Matrix3x2::from_columns(&[e1, e2])
}

impl<T: Real> NavFilter<T> {
    /// Checks a line of sight's values and time stamp; returns its age, seconds.
    fn check_line_of_sight(&self, los: &LineOfSightFix<T>) -> Result<T, Rejection> {
        let finite = los.head_m.iter().all(|x| x.is_finite())
            && los.chaser_to_sensor.iter().all(|x| x.is_finite())
            && los.beacon_m.iter().all(|x| x.is_finite())
            && los.unit.iter().all(|x| x.is_finite())
            && los.covariance.iter().all(|x| x.is_finite());
        if !finite {
            return Err(Rejection::NonFinite);
        }
        if (fpu_norm(&los.unit) - T::one()).abs() > T::of(1e-3) {
            return Err(Rejection::BadQuaternion);
        }
        let asym = (los.covariance - los.covariance.transpose()).amax();
        if asym > super::symmetry_tolerance::<T>() * los.covariance.amax() {
            return Err(Rejection::BadCovariance);
        }
        // Lines of sight of one report share its time stamp.
        self.check_time(los.time_us, true)
    }

    /// Fuses one calibrated line of sight (module docs). The filter must have been
    /// initialised by a pose fix (`Rejection::Uninitialised` otherwise); the state changes
    /// only on `Accepted`, and every rejection is counted as for a pose fix.
    pub fn update_line_of_sight(&mut self, los: &LineOfSightFix<T>) -> UpdateOutcome {
        let tau = match self.check_line_of_sight(los) {
            Ok(x) => x,
            Err(why) => return self.reject(why),
        };
        let Some(est) = self.estimate else {
            return self.reject(Rejection::Uninitialised);
        };
        let (r_pred, q_pred) = self.predict_back(&est, tau);
        let c_t = q_pred.to_dcm().transpose();
        let p = r_pred + c_t * los.beacon_m - los.head_m;
        let range = fpu_norm(&p);
        let u_pred = los.chaser_to_sensor * p / range;
        let cos = u_pred.dot(&los.unit);
        // Beyond 60 deg from the prediction no linearisation holds (and 0 m is no sight).
        if !range.is_finite() || range <= T::zero() || !cos.is_finite() || cos <= T::of(0.5) {
            return self.reject(Rejection::Numerical);
        }
        let e = tangent_basis(&u_pred);
        let y: Vector2<T> = e.transpose() * los.unit / cos;
        let j = e.transpose() * los.chaser_to_sensor / range;
        let j_att = -(j * c_t * skew(&los.beacon_m));
        let mut h = Matrix2x12::zeros();
        h.fixed_view_mut::<2, 3>(0, 0).copy_from(&j);
        h.fixed_view_mut::<2, 3>(0, 3).copy_from(&(j * -tau));
        h.fixed_view_mut::<2, 3>(0, 6).copy_from(&j_att);
        h.fixed_view_mut::<2, 3>(0, 9).copy_from(&(j_att * -tau));
        let r: Matrix2<T> = e.transpose() * los.covariance * e;
        let r = (r + r.transpose()) * T::of(0.5);
        let pht = est.p * h.transpose();
        let s = h * pht + r;
        let (chol, nis) = match self.judge(&s, &y, self.los_gate_nis) {
            Ok(x) => x,
            Err(outcome) => return outcome,
        };
        let k = chol.solve(&pht.transpose()).transpose();
        // Joseph form (I − KH) P (I − KH)ᵀ + K R Kᵀ, factored as for a pose fix:
        // M = P − K (P Hᵀ)ᵀ = (I − KH) P, then M + (K R − M Hᵀ) Kᵀ. The same matrix for any
        // gain, with 12x2 products only (about a fifth of the dense form's multiplications;
        // docs/filter.md, "Line-of-sight fusion").
        let m: Matrix12<T> = est.p - k * pht.transpose();
        let mut p_new = m + (k * r - m * h.transpose()) * k.transpose();
        symmetrize(&mut p_new);
        self.accept(&est, &(k * y), p_new, los.time_us, nis)
    }
}

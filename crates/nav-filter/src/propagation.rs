//! Closed-form propagation pieces: the Clohessy-Wiltshire state transition matrix, the attitude
//! error transition for a constant rate, and process noise discretised by quadrature.
//!
//! The dissertation stops at the pose solution (chapter VI); the relative-motion model is the
//! textbook Clohessy-Wiltshire (Hill) one, needed for the docking scenario of section II.D. In
//! the Hill frame (x radial, y along-track, z orbit normal, mean motion n):
//!
//! ```text
//! ẍ = 3n²x + 2nẏ,   ÿ = −2nẋ,   z̈ = −n²z
//! ```
//!
//! whose closed-form solution over a step t is [`cw_stm`]. At `n = 0` every coefficient is
//! written so that it reduces to the constant-velocity matrix exactly (`nt` below 1e-3 uses
//! Taylor series, `n = 0` lands on their leading terms), so the two models are one code path.
//!
//! Process noise: white acceleration of density `q` per axis enters the velocity, so over a
//! step `Q = ∫₀ᵗ Φ(u) G q Gᵀ Φ(u)ᵀ du` with `G = [0 I]ᵀ`. The integrand is made of sines and
//! cosines of `nu` (polynomials at n = 0), so Gauss-Legendre quadrature on the closed-form
//! `Φ(u)` is exact to rounding at these step sizes; no small-step approximation is made.
//!
//! Every function is generic over the scalar `T: Real` (one implementation for the f32 flight
//! build and the f64 reference); constants are narrowed with `T::of`, exact in f64.

use nalgebra::{Matrix3, Matrix6, Vector3};
use nav_types::{fpu_norm, skew, Quaternion, Real};

/// `sin(θ)/θ`, `(1 − cos θ)/θ²` and `(θ − sin θ)/θ³` without cancellation near θ = 0.
fn trig_ratios<T: Real>(theta: T) -> (T, T, T) {
    let k = T::of;
    if theta.abs() < k(1e-3) {
        let t2 = theta * theta;
        (
            T::one() - t2 / k(6.0) + t2 * t2 / k(120.0),
            k(0.5) - t2 / k(24.0) + t2 * t2 / k(720.0),
            k(1.0 / 6.0) - t2 / k(120.0) + t2 * t2 / k(5040.0),
        )
    } else {
        let (s, c) = (theta.portable_sin(), theta.portable_cos());
        (
            s / theta,
            (T::one() - c) / (theta * theta),
            (theta - s) / (theta * theta * theta),
        )
    }
}

/// Clohessy-Wiltshire state transition over `t_s` for the Hill-frame state `[r; v]`.
pub fn cw_stm<T: Real>(n_rad_s: T, t_s: T) -> Matrix6<T> {
    let k = T::of;
    let th = n_rad_s * t_s;
    let (sinc, vers, rest) = trig_ratios(th);
    // s = sin(nt), c = cos(nt), all divisions by n folded into the ratios.
    let s = th * sinc;
    let one_minus_c = th * th * vers;
    let c = T::one() - one_minus_c;
    let s_over_n = t_s * sinc; // sin(nt)/n
    let omc_over_n = t_s * th * vers; // (1 − cos nt)/n
    let s_minus_nt = -th * th * th * rest; // sin(nt) − nt
                                           // (4 sin nt − 3nt)/n = t (1 − 4 (nt − sin nt)/(nt)) written with the ratio `rest`.
    let four_s_minus_3nt_over_n = t_s * (T::one() - k(4.0) * th * th * rest);
    let n = n_rad_s;
    let z = T::zero();
    let one = T::one();
    #[rustfmt::skip]
    let phi = Matrix6::new(
        k(4.0) - k(3.0) * c,         z,   z,      s_over_n,             k(2.0) * omc_over_n,      z,
        k(6.0) * s_minus_nt,         one, z,     -k(2.0) * omc_over_n,  four_s_minus_3nt_over_n,  z,
        z,                           z,   c,      z,                    z,                        s_over_n,
        k(3.0) * n * s,              z,   z,      c,                    k(2.0) * s,               z,
        -k(6.0) * n * one_minus_c,   z,   z,     -k(2.0) * s,           k(4.0) * c - k(3.0),      z,
        z,                           z,  -n * s,  z,                    z,                        c,
    );
    phi
}

/// The Hill-frame STM written in chaser axes: `blkdiag(Cᵀ, Cᵀ) Φ blkdiag(C, C)` with
/// `C = C_LC` (chaser to LVLH).
pub fn cw_stm_chaser<T: Real>(n_rad_s: T, t_s: T, chaser_to_lvlh: &Matrix3<T>) -> Matrix6<T> {
    let phi = cw_stm(n_rad_s, t_s);
    let mut out = Matrix6::zeros();
    let c = chaser_to_lvlh;
    for i in 0..2 {
        for j in 0..2 {
            let block: Matrix3<T> = phi.fixed_view::<3, 3>(3 * i, 3 * j).into_owned();
            out.fixed_view_mut::<3, 3>(3 * i, 3 * j)
                .copy_from(&(c.transpose() * block * c));
        }
    }
    out
}

/// Gauss-Legendre nodes and weights on [−1, 1] (5 points, exact for degree 9).
const GL5: [(f64, f64); 5] = [
    (0.0, 128.0 / 225.0),
    (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
    (0.906_179_845_938_664, 0.236_926_885_056_189_1),
];

/// Gauss-Legendre nodes and weights on [−1, 1] (3 points, exact for degree 5).
const GL3: [(f64, f64); 3] = [
    (0.0, 8.0 / 9.0),
    (-0.774_596_669_241_483_4, 5.0 / 9.0),
    (0.774_596_669_241_483_4, 5.0 / 9.0),
];

/// `∫₀ᵗ [A(u); B(u)] q [A(u); B(u)]ᵀ du` by Gauss-Legendre quadrature, returned as the
/// blocks `(∫AAᵀ, ∫ABᵀ, ∫BBᵀ)` times `q`.
fn noise_integral<T: Real, F>(
    nodes: &[(f64, f64)],
    t_s: T,
    q: T,
    f: F,
) -> (Matrix3<T>, Matrix3<T>, Matrix3<T>)
where
    F: Fn(T) -> (Matrix3<T>, Matrix3<T>),
{
    let (mut aa, mut ab, mut bb) = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
    let half = T::of(0.5);
    for &(x, w) in nodes {
        let u = half * t_s * (T::of(x) + T::one());
        let (a, b) = f(u);
        let wq = half * t_s * T::of(w) * q;
        aa += a * a.transpose() * wq;
        ab += a * b.transpose() * wq;
        bb += b * b.transpose() * wq;
    }
    (aa, ab, bb)
}

/// Assembles a symmetric 6x6 from its three distinct 3x3 blocks.
fn blocks_to_matrix6<T: Real>(aa: &Matrix3<T>, ab: &Matrix3<T>, bb: &Matrix3<T>) -> Matrix6<T> {
    let mut q = Matrix6::zeros();
    q.fixed_view_mut::<3, 3>(0, 0).copy_from(aa);
    q.fixed_view_mut::<3, 3>(0, 3).copy_from(ab);
    q.fixed_view_mut::<3, 3>(3, 0).copy_from(&ab.transpose());
    q.fixed_view_mut::<3, 3>(3, 3).copy_from(bb);
    q
}

/// Discrete translational process noise over `t_s` for white acceleration of density
/// `accel_psd_m2_s3` per axis, in chaser axes.
pub fn cw_process_noise<T: Real>(
    n_rad_s: T,
    t_s: T,
    accel_psd_m2_s3: T,
    chaser_to_lvlh: &Matrix3<T>,
) -> Matrix6<T> {
    let (aa, ab, bb) = noise_integral(&GL5, t_s, accel_psd_m2_s3, |u| {
        let phi = cw_stm_chaser(n_rad_s, u, chaser_to_lvlh);
        (
            phi.fixed_view::<3, 3>(0, 3).into_owned(),
            phi.fixed_view::<3, 3>(3, 3).into_owned(),
        )
    });
    blocks_to_matrix6(&aa, &ab, &bb)
}

/// `exp(−[φ×])`: the passive DCM of a rotation by the vector `φ` (Rodrigues' formula).
pub fn rotation_dcm<T: Real>(phi_rad: &Vector3<T>) -> Matrix3<T> {
    let th = fpu_norm(phi_rad);
    let (sinc, vers, _) = trig_ratios(th);
    let k = skew(phi_rad);
    Matrix3::identity() - k * sinc + k * k * vers
}

/// Attitude error transition for a constant target rate `ω` over `t_s`:
/// `δθ̇ = −[ω×] δθ + δω` gives `Φθθ = exp(−[ω×]t)` and
/// `Φθω = ∫₀ᵗ exp(−[ω×]u) du = t I − t²(1 − cos wt)/(wt)² [ω×] + t³(wt − sin wt)/(wt)³ [ω×]²`.
pub fn attitude_error_stm<T: Real>(rate_rad_s: &Vector3<T>, t_s: T) -> (Matrix3<T>, Matrix3<T>) {
    let phi = rate_rad_s * t_s;
    let th = fpu_norm(&phi);
    let (sinc, vers, rest) = trig_ratios(th);
    let k = skew(rate_rad_s);
    let k2 = k * k;
    let theta_theta = Matrix3::identity() - k * (t_s * sinc) + k2 * (t_s * t_s * vers);
    let theta_omega =
        Matrix3::identity() * t_s - k * (t_s * t_s * vers) + k2 * (t_s * t_s * t_s * rest);
    (theta_theta, theta_omega)
}

/// Discrete attitude/rate process noise over `t_s` for white angular acceleration of density
/// `psd_rad2_s3` per axis, blocks `[δθ; δω]`.
pub fn attitude_process_noise<T: Real>(
    rate_rad_s: &Vector3<T>,
    t_s: T,
    psd_rad2_s3: T,
) -> Matrix6<T> {
    let (aa, ab, bb) = noise_integral(&GL3, t_s, psd_rad2_s3, |u| {
        (attitude_error_stm(rate_rad_s, u).1, Matrix3::identity())
    });
    blocks_to_matrix6(&aa, &ab, &bb)
}

/// Nominal translation over one step: CW transition `phi` (chaser axes, the chaser frame
/// taken aligned with the reference frame at the start of the step), then the chaser frame's
/// own turn by `ω_cr dt`: `[r; v]⁺ = blkdiag(ΔC, ΔC) Φ [r; v]`, `ΔC = exp(−[ω_cr dt×])`.
/// Exact for n = 0 and a constant chaser rate (the relative motion is then a straight line in
/// the inertial frame seen from a turning frame).
pub fn propagate_translation<T: Real>(
    phi: &Matrix6<T>,
    r_m: &Vector3<T>,
    v_m_s: &Vector3<T>,
    chaser_rate_rad_s: &Vector3<T>,
    dt_s: T,
) -> (Vector3<T>, Vector3<T>) {
    let dc = rotation_dcm(&(chaser_rate_rad_s * dt_s));
    let p = phi.fixed_view::<3, 3>(0, 0) * r_m + phi.fixed_view::<3, 3>(0, 3) * v_m_s;
    let v = phi.fixed_view::<3, 3>(3, 0) * r_m + phi.fixed_view::<3, 3>(3, 3) * v_m_s;
    (dc * p, dc * v)
}

/// Nominal attitude over one step, exact for constant body rates of both craft:
/// `C_TC⁺ = exp(−[ω dt×]) C_TC exp(−[ω_cr dt×])ᵀ`, `ω` the target rate (target axes) and
/// `ω_cr` the chaser rate (chaser axes), both relative to the reference frame.
pub fn propagate_attitude<T: Real>(
    q: &Quaternion<T>,
    target_rate_rad_s: &Vector3<T>,
    chaser_rate_rad_s: &Vector3<T>,
    dt_s: T,
) -> Quaternion<T> {
    let q_target =
        Quaternion::from_axis_angle(target_rate_rad_s, fpu_norm(target_rate_rad_s) * dt_s);
    let q_chaser =
        Quaternion::from_axis_angle(chaser_rate_rad_s, fpu_norm(chaser_rate_rad_s) * dt_s);
    q_target
        .compose(q)
        .compose(&q_chaser.conjugate())
        .normalized()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stm_at_zero_time_is_identity() {
        assert!((cw_stm(1.1e-3, 0.0) - Matrix6::identity()).norm() < 1e-15);
    }

    #[test]
    fn stm_composes() {
        // Φ(a + b) = Φ(a) Φ(b) for a time-invariant system.
        let n = 1.1e-3;
        let d = cw_stm(n, 300.0) * cw_stm(n, 200.0) - cw_stm(n, 500.0);
        assert!(d.abs().max() < 1e-9);
    }

    #[test]
    fn series_branch_is_continuous() {
        // Just below and above the series switch at nt = 1e-3 the two branches agree.
        let a = cw_stm(1e-3, 0.999_999);
        let b = cw_stm(1e-3, 1.000_001);
        assert!((a - b).abs().max() < 1e-5);
    }

    #[test]
    fn rotation_dcm_matches_quaternion() {
        let phi = Vector3::new(0.3, -0.2, 0.9);
        let q = nav_types::Quaternion::from_axis_angle(&phi, phi.norm());
        assert!((rotation_dcm(&phi) - q.to_dcm()).abs().max() < 1e-14);
    }

    #[test]
    fn zero_rate_noise_is_the_textbook_white_acceleration_model() {
        // ω = 0: Q = q [t³/3 I, t²/2 I; t²/2 I, t I].
        let (t, q) = (0.02, 1e-9);
        let m = attitude_process_noise(&Vector3::zeros(), t, q);
        let i = Matrix3::<f64>::identity();
        let expect = blocks_to_matrix6(
            &(i * q * t * t * t / 3.0),
            &(i * q * t * t / 2.0),
            &(i * q * t),
        );
        assert!((m - expect).abs().max() < 1e-24);
    }
}

//! Shared test helpers: seeded Gaussian sampling and synthetic pose fixes.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::expect_used, clippy::indexing_slicing)]
#![allow(dead_code)]

use nalgebra::{Matrix6, Vector3, Vector6};
use nav_filter::{LineOfSightFix, PoseFix};
use nav_types::{Quaternion, Real};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// One standard normal draw (Box-Muller; deterministic for a seeded RNG).
pub fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

pub fn gauss3(rng: &mut ChaCha8Rng, sigma: f64) -> Vector3<f64> {
    Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * sigma
}

/// The sensor-like fix covariance: position sigma 1e-3 x range (at least 0.5 mm), attitude
/// sigma 0.3 deg, with position/attitude cross-correlation like a pose solver's (a lateral
/// offset and a tilt are partly confused), coefficient 0.5.
pub fn fix_covariance(range_m: f64) -> Matrix6<f64> {
    let sp = (1e-3 * range_m).max(5e-4);
    let sa = 0.3f64.to_radians();
    let mut corr = Matrix6::identity();
    // x position with y tilt, y position with x tilt (opposite signs).
    corr[(0, 4)] = 0.5;
    corr[(4, 0)] = 0.5;
    corr[(1, 3)] = -0.5;
    corr[(3, 1)] = -0.5;
    let d = Matrix6::from_diagonal(&Vector6::new(sp, sp, sp, sa, sa, sa));
    d * corr * d
}

/// A fix drawn from the truth with the covariance above (attitude error applied on the left,
/// the convention of `PoseFix::covariance`).
pub fn noisy_fix(
    rng: &mut ChaCha8Rng,
    time_us: u64,
    r_true: &Vector3<f64>,
    q_true: &Quaternion,
) -> PoseFix {
    let cov = fix_covariance(r_true.norm());
    let l = cov
        .cholesky()
        .expect("test covariance is positive definite")
        .l();
    let e = l * Vector6::from_fn(|_, _| gauss(rng));
    let dp: Vector3<f64> = e.fixed_rows::<3>(0).into_owned();
    let dth: Vector3<f64> = e.fixed_rows::<3>(3).into_owned();
    PoseFix {
        time_us,
        position_m: r_true + dp,
        attitude: Quaternion::from_rotation_vector(&dth).compose(q_true),
        covariance: cov,
    }
}

/// A noise-free fix with the sensor covariance.
pub fn exact_fix(time_us: u64, r_true: &Vector3<f64>, q_true: &Quaternion) -> PoseFix {
    PoseFix {
        time_us,
        position_m: *r_true,
        attitude: *q_true,
        covariance: fix_covariance(r_true.norm()),
    }
}

/// A fix narrowed to single precision (what an f32 flight build would be handed).
pub fn narrow_fix(fix: &PoseFix) -> PoseFix<f32> {
    PoseFix {
        time_us: fix.time_us,
        position_m: fix.position_m.map(f32::of),
        attitude: Quaternion::new(f32::of(fix.attitude.q0), fix.attitude.qv.map(f32::of)),
        covariance: fix.covariance.map(f32::of),
    }
}

/// A line of sight narrowed to single precision.
pub fn narrow_los(los: &LineOfSightFix) -> LineOfSightFix<f32> {
    LineOfSightFix {
        time_us: los.time_us,
        head_m: los.head_m.map(f32::of),
        chaser_to_sensor: los.chaser_to_sensor.map(f32::of),
        beacon_m: los.beacon_m.map(f32::of),
        unit: los.unit.map(f32::of),
        covariance: los.covariance.map(f32::of),
    }
}

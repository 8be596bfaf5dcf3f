//! One GLSDC solve for the case study (2 sensors x 5 beacons at 10 in, 0.3° lines of sight):
//! warm-started from the previous pose (target <= 10 us) and cold from the case-study start
//! [0.1 0.1 0.1] in (target <= 50 us).
// Bench code runs on the host only: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::cast_possible_truncation, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use glsdc::{solve, Geometry, LineOfSight, Observation, Pose, SensorMount, SolverConfig, Target};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use nav_types::Mrp;
use std::hint::black_box;

fn inch3(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z) * 0.0254
}

fn setup() -> (Geometry, Vec<Observation>, Pose) {
    let head = inch3(0.0, 0.0, 0.56);
    let s = [
        SensorMount::new(inch3(5.0, 0.0, 0.0), Matrix3::identity(), head, 17645.0).unwrap(),
        SensorMount::new(inch3(-5.0, 0.0, 0.0), Matrix3::identity(), head, 17645.0).unwrap(),
    ];
    let beacons = [
        inch3(0.0, 0.0, -5.0),
        inch3(-2.5, 0.0, 0.0),
        inch3(2.5, 0.0, 0.0),
        inch3(0.0, 2.5, 0.0),
        inch3(0.0, -2.5, 0.0),
    ];
    let g = Geometry::new(&s, Target::new(&beacons).unwrap()).unwrap();
    let truth = Pose::new(inch3(0.0, 0.0, 10.0), Mrp::identity());
    let cov = Matrix2::identity() * 0.3f64.to_radians().powi(2);
    let mut obs = Vec::new();
    for (si, m) in g.sensors.iter().enumerate() {
        for (bi, b) in g.target.beacons_m.iter().enumerate() {
            // A fixed small deterministic offset stands in for noise.
            let u = (truth.beacon_in_chaser_m(b) - m.head_position_chaser_m()
                + Vector3::new(1e-4 * si as f64, -1e-4 * bi as f64, 0.0))
            .normalize();
            let a = if u.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let t1 = a.cross(&u).normalize();
            let t2 = u.cross(&t1);
            obs.push(Observation {
                sensor: si as u8,
                beacon: bi as u8,
                los: LineOfSight {
                    unit_n: u,
                    tangent_basis: Matrix3x2::from_columns(&[t1, t2]),
                    tangent_covariance: cov,
                    iterations: 0,
                },
            });
        }
    }
    (g, obs, truth)
}

fn bench(c: &mut Criterion) {
    let (g, obs, truth) = setup();
    let cfg = SolverConfig::default();
    let warm = solve(
        &g,
        &obs,
        &Pose::new(
            truth.position_m + inch3(0.02, -0.01, 0.05),
            Mrp(Vector3::new(1e-3, -1e-3, 5e-4)),
        ),
        &cfg,
    )
    .pose;
    let previous = Pose::new(warm.position_m + inch3(0.01, 0.01, 0.02), warm.attitude);
    let cold = Pose::new(inch3(0.1, 0.1, 0.1), Mrp::identity());
    c.bench_function("solve_2x5_warm", |b| {
        b.iter(|| solve(black_box(&g), black_box(&obs), black_box(&previous), &cfg))
    });
    c.bench_function("solve_2x5_cold", |b| {
        b.iter(|| solve(black_box(&g), black_box(&obs), black_box(&cold), &cfg))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

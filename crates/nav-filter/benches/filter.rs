//! One propagate plus one update of the nav filter (issue target: at most 5 µs on one core).
// Bench code runs on the host only: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::expect_used, clippy::indexing_slicing)]

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix6, Vector3};
use nav_filter::{FilterConfig, NavFilter, PoseFix};
use nav_types::Quaternion;
use std::hint::black_box;

fn fix_at(time_us: u64, z_m: f64) -> PoseFix {
    let mut cov = Matrix6::zeros();
    for i in 0..3 {
        cov[(i, i)] = 1e-6;
        cov[(3 + i, 3 + i)] = (0.3f64.to_radians()).powi(2);
    }
    PoseFix {
        time_us,
        position_m: Vector3::new(0.01, -0.02, z_m),
        attitude: Quaternion::from_axis_angle(&Vector3::new(0.2, 1.0, 0.1), 0.05),
        covariance: cov,
    }
}

fn bench_step(c: &mut Criterion) {
    let cfg = FilterConfig::default();
    let mut filter = NavFilter::new(cfg, 0).expect("default configuration is valid");
    filter.update(&fix_at(0, 2.0));
    // Settle the filter so the update is accepted in the loop.
    for k in 1..200u64 {
        filter.propagate(Some(Vector3::new(0.0, 0.0, 1.1e-3)));
        filter.update(&fix_at(k * cfg.step_us, 2.0));
    }
    // Each iteration starts from the same settled filter, so the fix is always one step new.
    let next_fix = fix_at(200 * cfg.step_us, 2.0);
    c.bench_function("propagate + update", |b| {
        b.iter(|| {
            let mut f = filter.clone();
            f.propagate(black_box(Some(Vector3::new(1e-4, -2e-4, 1.1e-3))));
            black_box(f.update(black_box(&next_fix)));
            black_box(f.output())
        })
    });
    c.bench_function("propagate only", |b| {
        b.iter(|| {
            let mut f = filter.clone();
            black_box(f.propagate(black_box(Some(Vector3::new(1e-4, -2e-4, 1.1e-3)))));
            black_box(f.output())
        })
    });
}

criterion_group!(benches, bench_step);
criterion_main!(benches);

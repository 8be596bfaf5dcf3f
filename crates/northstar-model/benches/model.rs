//! Speed targets of issue 2: forward model <= 1 us, inverse <= 5 us per measurement.
// Bench code runs on the host only: an unwrap is how it reports a broken setup.
#![allow(clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix2, Vector3};
use northstar_model::{
    forward_in, inverse, noise, CalibrationTable, InverseOptions, LedEmitter, SensitivityLevel,
};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let table = CalibrationTable::appendix_b(SensitivityLevel::L1);
    let led = LedEmitter::facing_sensor(1.0);
    let beacon = Vector3::new(4.0, -3.0, 12.0);
    c.bench_function("forward_in", |b| {
        b.iter(|| forward_in(black_box(&table), black_box(&beacon), black_box(&led)))
    });
    let raw = forward_in(&table, &beacon, &led).unwrap();
    let r = noise::xy_covariance_raw(SensitivityLevel::L1, &raw);
    let opts = InverseOptions::default();
    c.bench_function("inverse", |b| {
        b.iter(|| {
            inverse(
                black_box(&table),
                black_box([raw.x, raw.y]),
                black_box(&r),
                &opts,
            )
        })
    });
    // The edge of the field of view (55 deg), the slowest case for the iteration.
    let u = Vector3::new(libm_sin(55.0), 0.0, libm_cos(55.0));
    let edge = northstar_model::simplified_xy(&table, &u).unwrap();
    let r_edge = Matrix2::identity() * 100.0;
    c.bench_function("inverse_fov_edge", |b| {
        b.iter(|| {
            inverse(
                black_box(&table),
                black_box(edge),
                black_box(&r_edge),
                &opts,
            )
        })
    });
}

fn libm_sin(deg: f64) -> f64 {
    deg.to_radians().sin()
}

fn libm_cos(deg: f64) -> f64 {
    deg.to_radians().cos()
}

criterion_group!(model, benches);
criterion_main!(model);

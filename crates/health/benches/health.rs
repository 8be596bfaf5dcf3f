//! One health step for 2 sensors x 5 beacons with the power-cycle bias estimator before it,
//! as the app runs them (target <= 2 us, issue 5).

// Tests and benches may index, unwrap and panic: a failed assertion is how they report.
#![allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::cast_possible_truncation
)]

use criterion::{criterion_group, criterion_main, Criterion};
use health::{
    CycleInput, DriverEvents, FilterStatus, FixOutcome, GlsdcStatus, HealthConfig, HealthMonitor,
    SensorCycle,
};
use nav_types::{BeaconMeasurement, FrequencyId, SensitivityLevel, SensorId};
use power_cycle::{BiasBank, BiasConfig, Residual, SensorBiasInput};
use std::hint::black_box;

fn measurements(sensor: u8, k: u64) -> [BeaconMeasurement; 5] {
    core::array::from_fn(|j| BeaconMeasurement {
        sensor: SensorId(sensor),
        frequency: FrequencyId::new(j as u8).unwrap(),
        // Vary the reports so the stuck test sees live data.
        x_raw: (j as i16) * 1000 + (k % 7) as i16,
        y_raw: -(j as i16) * 900 + (k % 5) as i16,
        intensity_raw: 5000 + (k % 11) as u16,
        sensitivity: SensitivityLevel::L1,
        arrival_us: k * 200_000,
    })
}

fn residuals(k: u64) -> [Residual; 5] {
    core::array::from_fn(|j| Residual {
        frequency: FrequencyId::new(j as u8).unwrap(),
        dx_raw: ((k as f64 + j as f64) * 0.7).sin() * 9.0,
        dy_raw: ((k as f64 - j as f64) * 1.3).cos() * 9.0,
        sigma_x_raw: 9.35,
        sigma_y_raw: 9.35,
    })
}

/// Inputs are prepared outside the timed loop (64 distinct cycles, replayed with
/// increasing time) so only the health step is measured.
const PREPARED: usize = 64;

fn bench(c: &mut Criterion) {
    let mut monitor = HealthMonitor::new(HealthConfig::default()).unwrap();
    let mut bank = BiasBank::new(BiasConfig::default()).unwrap();
    let data: Vec<_> = (0..PREPARED as u64)
        .map(|k| {
            (
                measurements(0, k),
                measurements(1, k),
                residuals(k),
                residuals(k + 3),
            )
        })
        .collect();
    let mut k: u64 = 0;
    c.bench_function("health_step_2x5", |b| {
        b.iter(|| {
            k += 1;
            let (m0, m1, r0, r1) = &data[k as usize % PREPARED];
            let bias_input = |residuals| SensorBiasInput {
                restart: false,
                level: Some(SensitivityLevel::L1),
                residuals,
                applied_correction_raw: [0.0; 2],
            };
            let inputs = [bias_input(r0.as_slice()), bias_input(r1.as_slice())];
            let bias = bank.step(k * 200_000, black_box(&inputs), true);
            let cycle = |sensor: u8, measurements| SensorCycle {
                sensor: SensorId(sensor),
                events: DriverEvents::default(),
                report_received: true,
                measurements,
                bias: bias[usize::from(sensor)],
            };
            let sensors = [cycle(0, m0.as_slice()), cycle(1, m1.as_slice())];
            let input = CycleInput {
                now_us: k * 200_000,
                sensors: &sensors,
                glsdc: GlsdcStatus::Converged,
                filter: FilterStatus {
                    fix: FixOutcome::Accepted,
                    nis: 5.0,
                    state_finite: true,
                },
                command: None,
            };
            black_box(monitor.step(black_box(&input)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

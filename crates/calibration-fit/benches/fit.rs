//! Benchmark: a full stage-2 fit of one sensitivity level on the full CTA (400 LEDs x 18
//! heights, plus the low-power scans up to 15.5 in; section IV.D.2), from a perturbed
//! start. Target (issue 9): under 30 s on one core.

use calibration_fit::apparatus::{perturbed_unit, simulate, Apparatus};
use calibration_fit::csv::pool_rows;
use calibration_fit::points::{fit_points, Selection};
use calibration_fit::stage2::{fit_level, Stage2Options};
use criterion::{criterion_group, criterion_main, Criterion};
use nav_types::SensitivityLevel;
use northstar_model::UnitCalibration;

fn stage2_full_level(c: &mut Criterion) {
    let level = SensitivityLevel::L3;
    let mut app = Apparatus::cta();
    app.levels = vec![level];
    let truth = UnitCalibration::appendix_b();
    let sim = simulate(&truth, &app, 1, false);
    let points = pool_rows(&sim.rows, None).expect("simulated rows pool");
    let start = *perturbed_unit(5, 0.5).table(level);
    let (pts, sessions, _) = fit_points(&points, &start, &Selection::default());
    let mut group = c.benchmark_group("calibration");
    group.sample_size(10);
    group.bench_function("stage2_full_cta_one_level", |b| {
        b.iter(|| {
            let fit = fit_level(&start, &pts, &sessions, &Stage2Options::default())
                .expect("fit converges");
            assert!(fit.converged);
            fit.residuals.reduced_chi2
        })
    });
    group.finish();
}

criterion_group!(benches, stage2_full_level);
criterion_main!(benches);

//! Acceptance (issue 9): on simulated CTA data from known parameters, the fit from a
//! perturbed start recovers them within their estimated uncertainty, the residual is at
//! the noise floor, and per-session power-cycle offsets are estimated and removed.
//!
//! For test speed these use a subsampled apparatus: every other LED along both grid axes
//! (100 of 400) and every third height (7 of 18, keeping 5.5 and 30.5 in), high and low
//! power as in section IV.D.2, 100 samples per LED. The full-size fit is the benchmark
//! (`benches/fit.rs`).

use calibration_fit::apparatus::{simulate, Apparatus};
use calibration_fit::csv::{pool_rows, read_points, write_csv};
use calibration_fit::perturbed_unit;
use calibration_fit::points::{fit_points, Selection};
use calibration_fit::report;
use calibration_fit::stage2::{self, fit_level, parameter_nees, Stage2Options};
use calibration_fit::table_file;
use calibration_fit::unit_fit::{fit_unit, UnitFitOptions};
use nav_types::SensitivityLevel;
use northstar_model::UnitCalibration;

/// Chi-square with 25 dof: the 0.1 % and 99.9 % points.
const CHI2_25_LO: f64 = 8.65;
const CHI2_25_HI: f64 = 52.62;

fn test_apparatus(levels: &[SensitivityLevel]) -> Apparatus {
    let mut app = Apparatus::subsampled(2, 3);
    app.levels = levels.to_vec();
    app
}

#[test]
fn appendix_b_recovered_from_perturbed_start_at_noise_floor() {
    let levels = [SensitivityLevel::L1, SensitivityLevel::L3];
    let truth = UnitCalibration::appendix_b();
    let sim = simulate(&truth, &test_apparatus(&levels), 2011, false);
    // Through the CSV text, as the ground tool does.
    let mut buf = Vec::new();
    write_csv(&mut buf, &sim.rows).unwrap();
    let points = read_points(std::str::from_utf8(&buf).unwrap()).unwrap();
    let start = perturbed_unit(17, 1.0);
    let fit = fit_unit(&points, &start, &UnitFitOptions::default()).unwrap();

    println!("{}", report::table_xvi(&fit));
    println!("{}", report::h_vs_height(&fit));
    println!("{}", report::table_xvii(&fit));
    println!("{}", report::parameters(&fit, &truth, "truth(B)"));

    for r in &fit.levels {
        let f = &r.stage2;
        assert!(f.converged, "level {} did not converge", r.level.number());
        // Started far away: the perturbed start costs orders of magnitude more.
        assert!(f.initial_cost > 100.0 * f.residuals.reduced_chi2 * f.residuals.points as f64);
        // Every parameter within 4 sigma (25 parameters: 3 sigma would fail ~7 % of seeds).
        let t = stage2::table_parameters(truth.table(r.level));
        for (j, tj) in t.iter().enumerate() {
            let z = (f.parameters[j] - tj) / f.sigmas[j];
            assert!(
                z.abs() < 4.0,
                "level {} {}: z = {z}",
                r.level.number(),
                stage2::PARAMETER_NAMES[j]
            );
        }
        // Jointly: NEES of the 25 parameters is chi-square(25).
        let nees = parameter_nees(f, truth.table(r.level));
        println!(
            "level {}: parameter NEES {nees:.1} (chi-square, 25 dof)",
            r.level.number()
        );
        assert!(
            (CHI2_25_LO..CHI2_25_HI).contains(&nees),
            "level {}: NEES {nees}",
            r.level.number()
        );
        // Noise floor: weighted chi-square per dof within 3 sigma of 1 (plus the ~2 %
        // inflation from weighting by 100-sample estimated variances) and the raw RMS
        // residual equal to the RMS noise of the means.
        let res = &f.residuals;
        let dof = (2 * res.points) as f64;
        assert!(
            (res.reduced_chi2 - 1.02).abs() < 3.0 * (2.0 / dof).sqrt() + 0.02,
            "chi2/dof {}",
            res.reduced_chi2
        );
        assert!((res.x_rms_raw / res.x_noise_floor_raw - 1.0).abs() < 0.15);
        assert!((res.y_rms_raw / res.y_noise_floor_raw - 1.0).abs() < 0.15);
        // I_scale (eq B.4) within 3 sigma of the truth after removing the session factors.
        let di = f.table.i_scale - truth.table(r.level).i_scale;
        assert!(
            di.abs() < 3.0 * f.i_scale_sigma.max(1e-4),
            "I_scale off by {di}"
        );
        // Session offsets recovered: each within 4 sigma of the simulated shift.
        for o in &f.sessions {
            let s = sim.shifts[o.session as usize];
            assert!((o.offset_raw[0] - s.dx_raw).abs() < 4.0 * o.sigma_raw[0]);
            assert!((o.offset_raw[1] - s.dy_raw).abs() < 4.0 * o.sigma_raw[1]);
        }
        // Stage 1: pin-hole H at the top height near Table XVI's (within 2 %), and the
        // per-height H varies (Fig 48).
        // Stage 1: the pin-hole H at the top height is within 10 % of Table XVI's (the
        // Appendix B model gives 3-7 % less than the real sensor's H; see the report), and
        // H falls with height beyond the nearest heights (Fig 48: the near field bends it).
        let p = r.pinhole_summary.unwrap();
        let h_diss = northstar_model::pinhole::h_for(r.level);
        assert!(
            (p.h_top / h_diss - 1.0).abs() < 0.10,
            "H {} vs {h_diss}",
            p.h_top
        );
        let hs: Vec<f64> = r
            .pinhole
            .iter()
            .map(|f| f.as_ref().unwrap().params.h)
            .collect();
        assert!(
            hs.windows(2).skip(1).all(|w| w[1] < w[0]),
            "H by height {hs:?}"
        );
    }

    // The fitted unit writes and reads back through the table file.
    let file = fit.table_file(42);
    let mut bytes = [0u8; table_file::MAX_FILE_LEN];
    let n = table_file::encode(&file, &mut bytes).unwrap();
    let back = table_file::decode(&bytes[..n]).unwrap();
    assert_eq!(back, file);
    assert!(back.fits[0].fitted && !back.fits[1].fitted);
    println!("{}", report::show_file(&back, n));
}

/// Without the session offsets the power-cycle shifts bias the table and leave a residual
/// far above the noise floor; with them the same data fit at the floor.
#[test]
fn power_cycle_offsets_must_be_estimated() {
    let level = SensitivityLevel::L4;
    let truth = UnitCalibration::appendix_b();
    let sim = simulate(&truth, &test_apparatus(&[level]), 7, false);
    let points = pool_rows(&sim.rows, None).unwrap();
    let start = truth.table(level);
    let (pts, sessions, _) = fit_points(&points, start, &Selection::default());
    let with = fit_level(start, &pts, &sessions, &Stage2Options::default()).unwrap();
    let without = fit_level(
        start,
        &pts,
        &sessions,
        &Stage2Options {
            estimate_offsets: false,
            ..Stage2Options::default()
        },
    )
    .unwrap();
    println!(
        "chi2/dof with offsets {:.3}, without {:.3}; X rms {:.2} vs {:.2}",
        with.residuals.reduced_chi2,
        without.residuals.reduced_chi2,
        with.residuals.x_rms_raw,
        without.residuals.x_rms_raw
    );
    assert!(with.residuals.reduced_chi2 < 1.2);
    assert!(without.residuals.reduced_chi2 > 5.0);
    let t = stage2::table_parameters(truth.table(level));
    for (j, tj) in t.iter().enumerate() {
        let z = (with.parameters[j] - tj) / with.sigmas[j];
        assert!(z.abs() < 4.0, "{}: z = {z}", stage2::PARAMETER_NAMES[j]);
    }
    let nees_with = parameter_nees(&with, truth.table(level));
    assert!(nees_with < CHI2_25_HI, "{nees_with}");
}

/// Same inputs and seed give byte-identical CSV; raw rows pool to the same means.
#[test]
fn simulation_is_deterministic_and_raw_pools_to_means() {
    let mut app = Apparatus::subsampled(5, 9);
    app.levels = vec![SensitivityLevel::L2];
    let unit = perturbed_unit(1, 1.0);
    let a = simulate(&unit, &app, 99, false);
    let b = simulate(&unit, &app, 99, false);
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    write_csv(&mut ta, &a.rows).unwrap();
    write_csv(&mut tb, &b.rows).unwrap();
    assert_eq!(ta, tb);
    let raw = simulate(&unit, &app, 99, true);
    assert_eq!(raw.rows.len(), a.rows.len() * 100);
    let pooled = pool_rows(&raw.rows, None).unwrap();
    let means = pool_rows(&a.rows, None).unwrap();
    assert_eq!(pooled.len(), means.len());
    for (p, m) in pooled.iter().zip(&means) {
        for k in 0..3 {
            assert!((p.mean_raw[k] - m.mean_raw[k]).abs() < 1e-9 * (1.0 + m.mean_raw[k].abs()));
        }
    }
}

/// The end-to-end item's model-level part: for a unit whose parameters differ from
/// Appendix B, the table fitted from its (simulated) CTA data, started from Appendix B,
/// predicts its outputs over the whole CTA volume (noiseless, 400 LEDs x 18 heights) far
/// better than Appendix B does, and as well as the data allow.
///
/// "As well as the data allow" is not "below the noise floor of the means": every session
/// carries its own power-cycle shift (section V.A.2, sigma 46.5 / 50.3 raw), and the common
/// part of them, their mean over the session count, cannot be told apart from the unit's
/// own offset (eq 5.9's session offsets are relative). The fitted table therefore predicts
/// the unit's outputs shifted by that mean, a random vector with sigma ~14 / 15 raw per axis
/// for the 11 sessions here, as large as the noise floor of the means (about 18 raw): a
/// bound on the plain RMS holds for about half the seeds. So, for several units and data
/// sets, the mean prediction error must be that mean shift, and the error around it must
/// be a small fraction of the noise floor. Points where the fitted model leaves the
/// sensor's +-30,000 raw range while the truth is inside (next to the pole of the ratio
/// model, about 1 point in 7,000) are outside anything the sensor reports; they are
/// counted, not averaged.
#[test]
fn fitted_table_beats_appendix_b_for_a_perturbed_unit() {
    use calibration_fit::apparatus::{led_position_in, CTA_HEIGHTS_IN, CTA_LEDS};
    use northstar_model::{forward_in, LedEmitter};
    const RANGE_RAW: f64 = 30000.0;
    let level = SensitivityLevel::L2;
    let appendix_b = UnitCalibration::appendix_b();
    let led = LedEmitter::facing_sensor(1.0);
    for seed in 1..=6u64 {
        let truth = perturbed_unit(seed, 1.0);
        let sim = simulate(&truth, &test_apparatus(&[level]), seed, false);
        let points = pool_rows(&sim.rows, None).unwrap();
        let fit = fit_unit(&points, &appendix_b, &UnitFitOptions::default()).unwrap();
        let fitted = fit.calibration.table(level);
        // (Appendix B error^2, fitted error x, y) at every point both models can report.
        let (mut errors, mut outside) = (Vec::new(), 0);
        for &h in &CTA_HEIGHTS_IN {
            for id in 0..CTA_LEDS {
                let p = led_position_in(id, h).unwrap();
                let b = nalgebra::Vector3::new(p[0], p[1], p[2]);
                let (Ok(t), Ok(a), Ok(f)) = (
                    forward_in(truth.table(level), &b, &led),
                    forward_in(appendix_b.table(level), &b, &led),
                    forward_in(fitted, &b, &led),
                ) else {
                    continue;
                };
                if t.x.abs() > RANGE_RAW || t.y.abs() > RANGE_RAW {
                    continue;
                }
                if f.x.abs() > RANGE_RAW || f.y.abs() > RANGE_RAW {
                    outside += 1;
                    continue;
                }
                let before = (a.x - t.x).powi(2) + (a.y - t.y).powi(2);
                errors.push((before, f.x - t.x, f.y - t.y));
            }
        }
        let n = errors.len() as f64;
        let before = (errors.iter().map(|e| e.0).sum::<f64>() / n).sqrt();
        let (ex, ey) = (
            errors.iter().map(|e| e.1).sum::<f64>() / n,
            errors.iter().map(|e| e.2).sum::<f64>() / n,
        );
        let around = (errors
            .iter()
            .map(|e| (e.1 - ex).powi(2) + (e.2 - ey).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let k = sim.shifts.len() as f64;
        let sx = sim.shifts.iter().map(|s| s.dx_raw).sum::<f64>() / k;
        let sy = sim.shifts.iter().map(|s| s.dy_raw).sum::<f64>() / k;
        let floor = fit.levels[0].stage2.residuals.x_noise_floor_raw;
        println!(
            "seed {seed}: X/Y prediction error over the CTA: Appendix B {before:.1} raw RMS; \
             fitted: mean ({ex:.2}, {ey:.2}) raw (mean session shift ({sx:.2}, {sy:.2})), \
             {around:.2} raw RMS around it; noise floor of the means {floor:.2}; \
             {outside} of {} points outside the range",
            errors.len() + outside
        );
        assert!(
            outside * 1000 <= errors.len(),
            "seed {seed}: {outside} outside"
        );
        let off = ((ex - sx).powi(2) + (ey - sy).powi(2)).sqrt();
        assert!(
            off < floor / 4.0,
            "seed {seed}: mean error {off} from the mean shift"
        );
        assert!(
            around < floor / 4.0,
            "seed {seed}: {around} vs floor {floor}"
        );
        assert!(around < before / 100.0, "seed {seed}: {around} vs {before}");
    }
}

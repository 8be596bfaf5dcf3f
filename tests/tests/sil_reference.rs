//! The SIL reference scenarios of SPEC.md section 4, run end to end through the real
//! flight core, the emulated sensors (real serial protocol) and the ground decoder, and
//! judged against the dissertation and the section II.D requirement.
//!
//! The case study's statistical checks run over [`CASE_STUDY_SEEDS`] independent seeds (the
//! file's seed and the next ones, in parallel on rayon's threads, once for the tests that
//! share them) and judge what one run cannot: band means against their standard errors
//! across the seeds, NEES at one instant per band and seed against chi-square bounds for
//! `3 M` degrees of freedom (`sil::ensemble`), failure counts against a binomial bound.

use sil::backend::FswBackend;
use sil::ensemble::{ensemble_bands, run_seeds, EnsembleBand};
use sil::observe::{EventKind, Observation};
use sil::stats::{binomial_upper_tail, student_t_quantile, ErrorStats};
use sil::{run_campaign, run_scenario_with, Framing, RunOutput, Scenario};
use std::path::PathBuf;
use std::sync::OnceLock;

/// Independent seeds of the case study (800 s each).
const CASE_STUDY_SEEDS: u64 = 16;

/// How many of the case-study seeds may see one GLSDC non-convergence at the hold (inside
/// 2 baselines). With the first rand_distr build it was one cold solve (seed 12, the first
/// solve stopping at its iteration limit, the next epoch converging); after the merge of
/// 2026-12-18 it was one warm solve in Track in 5 of 16 seeds: single-precision solves
/// repeating a rounding-sized step until their iteration limit, fixed by GLSDC's precision
/// floor (docs/glsdc.md, "Precision floor"), after which none of the 16 seeds fails at the
/// hold. One is allowed, the rate the cold start showed before.
const EARLY_GLSDC_FAILURES_ALLOWED: usize = 1;

/// Family-wise false-alarm probability of each test's statistical checks (split evenly
/// over them, Bonferroni): a consistent, unbiased filter fails a test this rarely.
const FAMILY_ALPHA: f64 = 0.01;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    Scenario::from_file(&path).unwrap()
}

fn run(name: &str) -> RunOutput {
    let s = scenario(name);
    run_scenario_with(&FswBackend::default(), &s, s.seed, Framing::Ccsds).unwrap()
}

/// The case study at its seed and the next `CASE_STUDY_SEEDS - 1`, run once per test binary.
fn case_study_runs() -> &'static (Scenario, Vec<RunOutput>) {
    static RUNS: OnceLock<(Scenario, Vec<RunOutput>)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let s = scenario("case-study");
        let seeds: Vec<u64> = (0..CASE_STUDY_SEEDS).map(|k| s.seed + k).collect();
        let runs = run_seeds(&FswBackend::default(), &s, &seeds, Framing::Ccsds).unwrap();
        (s, runs)
    })
}

fn rms(e: &ErrorStats) -> f64 {
    (e.sum_sq / e.count.max(1) as f64).sqrt()
}

/// The band that contains `range_m`.
fn band(bands: &[EnsembleBand], range_m: f64) -> &EnsembleBand {
    bands
        .iter()
        .find(|b| b.range_min_m <= range_m && range_m < b.range_max_m)
        .unwrap()
}

/// The farthest range, in sensor baselines, up to which every range band from 2.5 baselines
/// out has an RMS error (all seeds pooled) within 1 deg and 1 % of its mid range. The bands
/// inside 2.5 baselines hold the start of the recession (a step in velocity the filter must
/// absorb) and are judged separately.
fn meets_1deg_1pct_to_baselines(bands: &[EnsembleBand], baseline_m: f64, glsdc: bool) -> f64 {
    let mut reach = 2.5;
    for b in bands
        .iter()
        .filter(|b| b.range_min_m >= 2.5 * baseline_m - 1e-9)
    {
        let (pos, att) = if glsdc {
            (&b.glsdc_position_m, &b.glsdc_attitude_deg)
        } else {
            (&b.position_m, &b.attitude_deg)
        };
        if pos.count == 0 {
            continue;
        }
        let mid = 0.5 * (b.range_min_m + b.range_max_m);
        if rms(pos) > 0.01 * mid || rms(att) > 1.0 {
            break;
        }
        reach = b.range_max_m / baseline_m;
    }
    reach
}

/// RMS filter position error over `t0..t1` seconds, against the truth of the run.
fn filter_position_rms_m(out: &RunOutput, t0: f64, t1: f64) -> f64 {
    let errors = filter_position_errors_m(out, t0, t1);
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt()
}

/// The filter's position error norms over `t0..t1` seconds, against the truth of the run.
fn filter_position_errors_m(out: &RunOutput, t0: f64, t1: f64) -> Vec<f64> {
    let mut errors = Vec::new();
    for o in &out.observations {
        let Observation::Nav(nav) = o else { continue };
        let t = nav.t_us as f64 * 1e-6;
        if !(t0..t1).contains(&t) {
            continue;
        }
        let truth = out
            .truth
            .iter()
            .min_by(|a, b| (a.t_s - t).abs().total_cmp(&(b.t_s - t).abs()))
            .unwrap();
        let e = nalgebra::Vector3::from(nav.position_m) - truth.position_m;
        errors.push(e.norm());
    }
    errors
}

fn print_bands(bands: &[EnsembleBand]) {
    for b in bands {
        println!(
            "{:.3}-{:.3} m: filter {:.4} m {:.3} deg | GLSDC {:.4} m {:.3} deg",
            b.range_min_m,
            b.range_max_m,
            rms(&b.position_m),
            rms(&b.attitude_deg),
            rms(&b.glsdc_position_m),
            rms(&b.glsdc_attitude_deg)
        );
    }
}

/// Section VI.B at the dissertation's 0.3 deg: GLSDC degrades around 15 sensor baselines to
/// about 10 deg and 7 % of range; the filter does better over the same run. Band RMS over
/// all seeds of the ensemble pooled (each seed's band RMS scatters by the luck of its
/// noise; the pooled one estimates the RMS of the scenario).
#[test]
fn case_study_reproduces_section_vi_b_at_0p3_deg() {
    let (s, runs) = case_study_runs();
    let bands = ensemble_bands(s, runs, FAMILY_ALPHA);
    print_bands(&bands);
    let baseline = runs[0].report.sensor_baseline_m;
    assert!((baseline - 0.254).abs() < 1e-9);
    // The hold at 10 in: GLSDC near its noise level (Figs 72-73).
    let hold = band(&bands, 0.254);
    let glsdc_hold_deg = rms(&hold.glsdc_attitude_deg);
    assert!((0.5..3.0).contains(&glsdc_hold_deg), "{glsdc_hold_deg}");
    // Around 15 baselines (3.81 m): GLSDC attitude ~10 deg, range error ~7 % (Figs 70-71).
    let far = band(&bands, 15.0 * baseline);
    let (att15, pos15) = (rms(&far.glsdc_attitude_deg), rms(&far.glsdc_position_m));
    println!(
        "GLSDC at 15-20 baselines: {att15:.1} deg, {:.1} % of range",
        100.0 * pos15 / (17.5 * baseline)
    );
    assert!((5.0..25.0).contains(&att15), "{att15}");
    assert!(
        (0.02..0.15).contains(&(pos15 / (17.5 * baseline))),
        "{pos15}"
    );
    // GLSDC stops converging beyond the dissertation's ~15 baselines, not far from it, if
    // at all within the run (in the flight precision, single, most seeds converge over the
    // whole run): no seed's first non-convergence comes before 12 baselines, but for the
    // open cold-solve case at the hold (bounded in count, EARLY_GLSDC_FAILURES_ALLOWED).
    let mut at_hold = 0;
    for out in runs {
        if let Some(fail) = out.report.glsdc_first_failure.as_ref() {
            println!(
                "seed {}: GLSDC first non-convergence at {:.1} baselines, {:.1} s",
                out.seed, fail.baselines, fail.t_s
            );
            let hold = fail.baselines < 2.0;
            at_hold += usize::from(hold);
            assert!(
                at_hold <= EARLY_GLSDC_FAILURES_ALLOWED,
                "{at_hold} seeds fail GLSDC at the hold"
            );
            assert!(
                hold || (12.0..32.0).contains(&fail.baselines),
                "seed {}: {}",
                out.seed,
                fail.baselines
            );
        }
    }
    // The filter does better than GLSDC alone over the same runs.
    let overall = |f: fn(&sil::report::BandStats) -> &ErrorStats| {
        runs.iter().fold(ErrorStats::default(), |mut acc, o| {
            acc.merge(f(&o.report.overall));
            acc
        })
    };
    let (f_pos, g_pos) = (
        rms(&overall(|b| &b.position_m)),
        rms(&overall(|b| &b.glsdc_position_m)),
    );
    let (f_att, g_att) = (
        rms(&overall(|b| &b.attitude_deg)),
        rms(&overall(|b| &b.glsdc_attitude_deg)),
    );
    println!("overall: filter {f_pos:.3} m {f_att:.2} deg, GLSDC {g_pos:.3} m {g_att:.2} deg");
    assert!(f_pos < 0.7 * g_pos && f_att < 0.2 * g_att);
    let (g, f) = (
        meets_1deg_1pct_to_baselines(&bands, baseline, true),
        meets_1deg_1pct_to_baselines(&bands, baseline, false),
    );
    println!("1 deg and 1 % of range (band RMS): GLSDC to {g:.1} baselines, filter to {f:.1}");
    // Issue 17: 1 % of range and 1 deg out to 20 baselines (5.08 m).
    assert!(f >= 20.0 && f > g, "{f} {g}");
}

/// The same case study with Table XIV taken literally (about 0.03 deg at I = 5000): GLSDC
/// converges over the whole run and stays within a few degrees (SPEC.md section 3).
#[test]
fn case_study_with_table_xiv_noise_literally() {
    let s = scenario("case-study-table-xiv");
    let out = run_scenario_with(&FswBackend::default(), &s, s.seed, Framing::Ccsds).unwrap();
    let bands = ensemble_bands(&s, std::slice::from_ref(&out), FAMILY_ALPHA);
    print_bands(&bands);
    let end = band(&bands, 7.0);
    assert!(
        rms(&end.glsdc_attitude_deg) < 5.0,
        "{}",
        rms(&end.glsdc_attitude_deg)
    );
    let hold = band(&bands, 0.254);
    assert!(rms(&hold.glsdc_attitude_deg) < 0.5);
    let hold_rms = filter_position_rms_m(&out, 20.0, 199.0);
    println!(
        "filter during the hold at 10 in: {:.3} mm RMS",
        1e3 * hold_rms
    );
    assert!(hold_rms < 0.5e-3, "{hold_rms}");
    // The start of the recession at 200 s (a 1.27 cm/s step): taken as a manoeuvre after
    // three gated fixes, and followed from then on. Before a gated fix's warm solve was
    // corrected again at its own solution (docs/filter.md, "Manoeuvres"), the near-field
    // corrections at the lagging prediction pulled each fix toward it and the filter rang
    // for 3 s at 3-5 mm.
    let after = filter_position_errors_m(&out, 201.3, 210.0);
    let worst = after.iter().copied().fold(0.0, f64::max);
    println!(
        "filter after the start of the recession: {:.3} mm at worst",
        1e3 * worst
    );
    assert!(after.len() > 40 && worst < 1.5e-3, "{worst} m");
    let f = meets_1deg_1pct_to_baselines(&bands, out.report.sensor_baseline_m, false);
    println!("filter meets 1 deg and 1 % of range (band RMS) to {f:.1} baselines");
    assert!(f > 15.0, "{f}");
}

/// Docking: 1 cm, 1 cm/s and 1 deg over the last metre in at least 99 % of Monte Carlo runs
/// (the 200-run campaign is `fsw-app sil scenarios/docking.toml --runs 200`; here 40 runs).
#[test]
fn docking_meets_the_requirement_over_the_last_metre() {
    let s = scenario("docking");
    let seeds: Vec<u64> = (0..40).map(|k| s.seed + k).collect();
    let c = run_campaign(
        &FswBackend::default(),
        &s,
        &seeds,
        Framing::Ccsds,
        &|_, _| {},
    )
    .unwrap();
    let worst = c.runs.iter().fold([0.0f64; 3], |m, r| {
        [
            m[0].max(r.max_errors[0]),
            m[1].max(r.max_errors[1]),
            m[2].max(r.max_errors[2]),
        ]
    });
    println!(
        "{} of {} runs pass; worst {:?} (m, m/s, deg)",
        c.passed,
        c.runs.len(),
        worst
    );
    // Judged as a binomial count: with the requirement's 1 % failure rate, more failures
    // than 40 runs show with probability FAMILY_ALPHA (that is, 3 or more: P(X >= 3) =
    // 0.0075 of Binomial(40, 0.01)) say the rate is worse.
    let failed = (c.runs.len() - c.passed as usize) as u64;
    let p = binomial_upper_tail(c.runs.len() as u64, failed, 0.01);
    println!(
        "P(>= {failed} failures of {} | 1 % rate) = {p:.4}",
        c.runs.len()
    );
    assert!(p >= FAMILY_ALPHA, "{} of {}", c.passed, c.runs.len());
}

fn events(out: &RunOutput) -> Vec<(f64, Option<u8>, EventKind)> {
    out.observations
        .iter()
        .filter_map(|o| match o {
            Observation::Event(e) => Some((e.t_us as f64 * 1e-6, e.sensor, e.kind.clone())),
            _ => None,
        })
        .collect()
}

/// Docking has no power cycle, so the power-cycle detector should report no shift over the
/// approach, contact range included (where beacons reach the edge of the field of view and
/// the sensors have just changed level). The seeds are eight of the 1000-run campaign that
/// failed by false `ShiftDetected`s before the consistency gate (docs/health.md): 4-14 each,
/// 69 in all. With the gate, gross single-beacon outliers no longer reach the CUSUM; what
/// is left is a slow climb from beacon errors of a few sigmas (3 detections over the eight
/// seeds, measured 2026-12-18: 1 in each of three seeds, or 1 and 2 after GLSDC's precision
/// floor moved the poses by thousandths of a sigma; 1 in all, seed 1221, after the
/// power-cycle joint observability and consider term of docs/health.md), which no longer
/// converges on a false correction: every run must meet the requirement, and the count must
/// stay at that level, a twentieth of the 69 before the gate.
#[test]
fn docking_without_power_cycles_keeps_false_shift_detections_rare() {
    let s = scenario("docking");
    let seeds = [1130u64, 1221, 1324, 1365, 1489, 1572, 1966, 1994];
    let runs: Vec<(usize, bool)> = seeds
        .iter()
        .map(|&seed| {
            let out = run_scenario_with(&FswBackend::default(), &s, seed, Framing::Ccsds).unwrap();
            let n = events(&out)
                .iter()
                .filter(|e| e.2 == EventKind::PowerCycleDetected)
                .count();
            (n, out.report.requirement.pass)
        })
        .collect();
    println!("shift detections, requirement per seed {seeds:?}: {runs:?}");
    let total: usize = runs.iter().map(|r| r.0).sum();
    assert!(runs.iter().all(|r| r.1 && r.0 <= 2), "{runs:?}");
    assert!(
        total <= 3,
        "{total} false detections over {} seeds",
        seeds.len()
    );
}

/// Power cycles (shift drawn from eq 5.9): each restart is seen within 2 s, the pose stays
/// within the requirement through it.
#[test]
fn power_cycles_are_detected_and_ridden_through() {
    let out = run("power-cycles");
    let r = &out.report;
    for f in &r.faults {
        let d = f.detection_delay_s.expect("every power cycle is detected");
        println!(
            "{} sensor {:?} at {} s: detected after {d:.2} s, max error {:.4} m {:.3} deg",
            f.kind, f.sensor, f.start_s, f.max_position_error_m, f.max_attitude_error_deg
        );
        assert!(d < 2.0);
        assert!(f.max_position_error_m < 0.01 && f.max_attitude_error_deg < 1.0);
    }
    assert_eq!(r.faults.len(), 4);
    assert!(r.requirement.pass, "{:?}", r.requirement);
}

/// Dropouts, too few beacons, silent, stuck, lossy and corrupt links, saturation: each is
/// seen, and a 10 s loss of the pose coasts and comes back without a filter reset.
#[test]
fn faults_are_detected_and_the_filter_coasts_through_a_10_s_dropout() {
    let out = run("dropouts");
    let r = &out.report;
    let ev = events(&out);
    // Fewer than three beacons from 130 s to 140 s: Coast, then Track, no reset.
    let modes: Vec<_> = ev
        .iter()
        .filter(|e| (125.0..150.0).contains(&e.0))
        .filter_map(|e| match &e.2 {
            EventKind::ModeChange { mode } => Some(mode.clone()),
            _ => None,
        })
        .collect();
    println!("modes 125-150 s: {modes:?}");
    assert_eq!(modes.first().map(String::as_str), Some("Coast"));
    assert_eq!(modes.last().map(String::as_str), Some("Track"));
    let resets = ev
        .iter()
        .filter(|e| (125.0..150.0).contains(&e.0))
        .filter(|e| {
            e.2 == EventKind::Other {
                code: telemetry::codes::EventCode::FilterReset.code(),
            }
        })
        .count();
    assert_eq!(resets, 0, "the filter coasts, it is not reset");
    for kind in ["silent", "stuck", "packet-loss", "saturation"] {
        let f = r.faults.iter().find(|f| f.kind == kind).unwrap();
        println!("{kind}: detected after {:?} s", f.detection_delay_s);
        assert!(f.detection_delay_s.is_some_and(|d| d < 2.0), "{kind}");
    }
    // Saturation switches the level (section V.A.3) and the pose stays continuous.
    assert!(ev.iter().any(|e| (360.0..380.0).contains(&e.0)
        && e.2
            == EventKind::Other {
                code: fsw_core::events::HEALTH_BASE | 10
            }));
    assert!(r.requirement.pass, "{:?}", r.requirement);
}

/// Same scenario and seed give byte-identical telemetry; MAVLink framing carries the same
/// navigation solution as CCSDS.
#[test]
fn runs_are_deterministic_in_both_framings() {
    let mut s = scenario("power-cycles");
    s.duration_s = 70.0;
    s.faults.retain(|f| f.start_s() < 70.0);
    let b = FswBackend::default();
    let a = run_scenario_with(&b, &s, 5, Framing::Ccsds).unwrap();
    let again = run_scenario_with(&b, &s, 5, Framing::Ccsds).unwrap();
    assert_eq!(a.telemetry, again.telemetry);
    let other = run_scenario_with(&b, &s, 6, Framing::Ccsds).unwrap();
    assert_ne!(a.telemetry, other.telemetry);
    let m = run_scenario_with(&b, &s, 5, Framing::Mavlink).unwrap();
    let nav = |o: &RunOutput| -> Vec<[f64; 3]> {
        o.observations
            .iter()
            .filter_map(|x| match x {
                Observation::Nav(n) => Some(n.position_m),
                _ => None,
            })
            .collect()
    };
    assert!(!nav(&a).is_empty());
    assert_eq!(nav(&a), nav(&m));
}

/// Issue 17: the case study's filter is unbiased and its covariance honest in every range
/// band, with the GLSDC covariance evaluated at the filter's prediction (docs/filter.md,
/// "Covariance at the prior"; docs/sil.md has the band table). Over the seeds of the
/// ensemble, per band: the range bias (in sigmas of the range error) is not significantly
/// above 0.3 sigma (or 1 mm), the 3-sigma coverage not significantly below 97 % (one-sided
/// t tests on the per-seed values), and the position and attitude NEES at the band's middle
/// instant within the chi-square bounds of their mean over the seeds.
#[test]
fn case_study_filter_is_unbiased_and_honest_in_every_band() {
    let (s, runs) = case_study_runs();
    let n_bands = s.report.range_bands_m.len() - 1;
    // Four checks per band share the family's false-alarm probability.
    let alpha = FAMILY_ALPHA / (4 * n_bands) as f64;
    let bands = ensemble_bands(s, runs, alpha);
    assert_eq!(bands.len(), n_bands, "every band has samples");
    let t = student_t_quantile(1.0 - alpha, (runs.len() - 1) as f64);
    let mut broken = Vec::new();
    for b in &bands {
        let at = format!("band {:.3}-{:.3} m", b.range_min_m, b.range_max_m);
        let (bias, bias_m, cover) = (&b.range_bias_sigma, &b.range_bias_m, &b.coverage_3sigma);
        println!(
            "{at}: bias {:+.3} +- {:.3} sigma ({:+.2} +- {:.2} mm), in 3 sigma {:.1} +- {:.1} %, \
             NEES pos {:.2} att {:.2} (bounds {:.2}-{:.2}, {} seeds)",
            bias.mean,
            bias.std_err,
            1e3 * bias_m.mean,
            1e3 * bias_m.std_err,
            100.0 * cover.mean,
            100.0 * cover.std_err,
            b.nees_position.mean,
            b.nees_attitude.mean,
            b.nees_position.bounds.0,
            b.nees_position.bounds.1,
            b.nees_position.seeds,
        );
        assert_eq!(bias.seeds, runs.len(), "{at}: every seed has samples");
        assert_eq!(cover.seeds, runs.len(), "{at}: every seed has a covariance");
        // |bias| <= 0.3 sigma of the range error, or <= 1 mm, unless significantly above.
        let excess_sigma = bias.mean.abs() - 0.3;
        let excess_m = bias_m.mean.abs() - 1e-3;
        if excess_sigma > t * bias.std_err && excess_m > t * bias_m.std_err {
            broken.push(format!("{at}: bias {:+.3} sigma", bias.mean));
        }
        if 0.97 - cover.mean > t * cover.std_err {
            broken.push(format!("{at}: {:.3} in 3 sigma", cover.mean));
        }
        for (what, nees) in [
            ("position", &b.nees_position),
            ("attitude", &b.nees_attitude),
        ] {
            if !nees.consistent() {
                broken.push(format!("{at}: NEES {what} {:.2}", nees.mean));
            }
        }
        // Filter band RMS (all seeds pooled) within 1 % of the band's mid range from 2.5
        // baselines out to issue 17's 20 baselines (5.08 m); beyond (its "aim for 30")
        // printed only: 25-31.5 baselines is 1.2 % over 16 seeds (docs/sil.md).
        let mid = 0.5 * (b.range_min_m + b.range_max_m);
        let baselines = |m: f64| m / runs[0].report.sensor_baseline_m;
        let judged =
            baselines(b.range_min_m) >= 2.5 - 1e-9 && baselines(b.range_max_m) <= 20.0 + 1e-9;
        println!(
            "{at}: RMS {:.1} % of mid range",
            100.0 * rms(&b.position_m) / mid
        );
        if judged && rms(&b.position_m) > 0.01 * mid {
            broken.push(format!("{at}: RMS {:.4} m", rms(&b.position_m)));
        }
    }
    assert!(broken.is_empty(), "{broken:#?}");
}

/// Issue 17: no silence warning before a sensor could have spoken (the boot allowance of
/// `health::MonitorConfig`), in a run without faults.
#[test]
fn case_study_boot_raises_no_silence() {
    for out in &case_study_runs().1 {
        let silent = out
            .report
            .events
            .iter()
            .filter(|e| matches!(e.kind, EventKind::SensorSilent))
            .count();
        assert_eq!(silent, 0, "seed {}", out.seed);
    }
}

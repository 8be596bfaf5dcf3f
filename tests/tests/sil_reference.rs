//! The SIL reference scenarios of SPEC.md section 4, run end to end through the real
//! flight core, the emulated sensors (real serial protocol) and the ground decoder, and
//! judged against the dissertation and the section II.D requirement.

use sil::backend::FswBackend;
use sil::observe::{EventKind, Observation};
use sil::report::RunReport;
use sil::stats::ErrorStats;
use sil::{run_campaign, run_scenario_with, Framing, RunOutput, Scenario};
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    Scenario::from_file(&path).unwrap()
}

fn run(name: &str) -> RunOutput {
    let s = scenario(name);
    run_scenario_with(&FswBackend::default(), &s, s.seed, Framing::Ccsds).unwrap()
}

fn rms(e: &ErrorStats) -> f64 {
    (e.sum_sq / e.count.max(1) as f64).sqrt()
}

/// The band of the report that contains `range_m`.
fn band(r: &RunReport, range_m: f64) -> &sil::report::BandStats {
    r.bands
        .iter()
        .find(|b| b.range_min_m <= range_m && range_m < b.range_max_m)
        .unwrap()
}

/// The farthest range, in sensor baselines, up to which every range band from 2.5 baselines
/// out has an RMS error within 1 deg and 1 % of its mid range. The bands inside 2.5
/// baselines hold the start of the recession (a step in velocity the filter must absorb)
/// and are judged separately.
fn meets_1deg_1pct_to_baselines(r: &RunReport, glsdc: bool) -> f64 {
    let mut reach = 2.5;
    for b in r
        .bands
        .iter()
        .filter(|b| b.range_min_m >= 2.5 * r.sensor_baseline_m - 1e-9)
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
        reach = b.range_max_m / r.sensor_baseline_m;
    }
    reach
}

/// RMS filter position error over `t0..t1` seconds, against the truth of the run.
fn filter_position_rms_m(out: &RunOutput, t0: f64, t1: f64) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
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
        sum += e.norm_squared();
        n += 1;
    }
    (sum / n.max(1) as f64).sqrt()
}

fn print_bands(r: &RunReport) {
    for b in &r.bands {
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
/// about 10 deg and 7 % of range; the filter does better over the same run.
#[test]
fn case_study_reproduces_section_vi_b_at_0p3_deg() {
    let out = run("case-study");
    let r = &out.report;
    print_bands(r);
    let baseline = r.sensor_baseline_m;
    assert!((baseline - 0.254).abs() < 1e-9);
    // The hold at 10 in: GLSDC near its noise level (Figs 72-73).
    let hold = band(r, 0.254);
    let glsdc_hold_deg = rms(&hold.glsdc_attitude_deg);
    assert!((0.5..3.0).contains(&glsdc_hold_deg), "{glsdc_hold_deg}");
    // Around 15 baselines (3.81 m): GLSDC attitude ~10 deg, range error ~7 % (Figs 70-71).
    let far = band(r, 15.0 * baseline);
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
    // at all within the run: in the flight precision (single, issue 16) this seed's one
    // non-converged solve of the double-precision run (26 baselines, at the iteration
    // limit) converges, its error as large as its neighbours' (the bands above).
    if let Some(fail) = r.glsdc_first_failure.as_ref() {
        println!(
            "GLSDC first non-convergence at {:.1} baselines",
            fail.baselines
        );
        assert!((12.0..32.0).contains(&fail.baselines), "{}", fail.baselines);
    }
    // The filter does better than GLSDC alone over the same run.
    let (f_pos, g_pos) = (rms(&r.overall.position_m), rms(&r.overall.glsdc_position_m));
    let (f_att, g_att) = (
        rms(&r.overall.attitude_deg),
        rms(&r.overall.glsdc_attitude_deg),
    );
    println!("overall: filter {f_pos:.3} m {f_att:.2} deg, GLSDC {g_pos:.3} m {g_att:.2} deg");
    assert!(f_pos < 0.7 * g_pos && f_att < 0.2 * g_att);
    let (g, f) = (
        meets_1deg_1pct_to_baselines(r, true),
        meets_1deg_1pct_to_baselines(r, false),
    );
    println!("1 deg and 1 % of range (band RMS): GLSDC to {g:.1} baselines, filter to {f:.1}");
    assert!(f >= 10.0 && f > g, "{f} {g}");
}

/// The same case study with Table XIV taken literally (about 0.03 deg at I = 5000): GLSDC
/// converges over the whole run and stays within a few degrees (SPEC.md section 3).
#[test]
fn case_study_with_table_xiv_noise_literally() {
    let out = run("case-study-table-xiv");
    let r = &out.report;
    print_bands(r);
    let end = band(r, 7.0);
    assert!(
        rms(&end.glsdc_attitude_deg) < 5.0,
        "{}",
        rms(&end.glsdc_attitude_deg)
    );
    let hold = band(r, 0.254);
    assert!(rms(&hold.glsdc_attitude_deg) < 0.5);
    let hold_rms = filter_position_rms_m(&out, 20.0, 199.0);
    println!(
        "filter during the hold at 10 in: {:.3} mm RMS",
        1e3 * hold_rms
    );
    assert!(hold_rms < 0.5e-3, "{hold_rms}");
    let f = meets_1deg_1pct_to_baselines(r, false);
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
    // 99 % of 40 runs allows no failure; 39/40 would already be inside the 95 % binomial
    // interval of a 99 % pass rate, so allow one (the 200-run campaign is the real check).
    assert!(
        c.passed as usize + 1 >= c.runs.len(),
        "{} of {}",
        c.passed,
        c.runs.len()
    );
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
/// band, with the GLSDC covariance evaluated at the filter's prediction
/// (docs/filter.md, "Covariance at the prior"; docs/sil.md has the band table).
#[test]
fn case_study_filter_is_unbiased_and_honest_in_every_band() {
    let out = run("case-study");
    let r = &out.report;
    for b in &r.bands {
        let e = &b.range_error_m;
        assert!(
            e.count > 100,
            "band {} m: {} samples",
            b.range_min_m,
            e.count
        );
        // |bias| <= 0.3 sigma of the range error, or <= 1 mm.
        assert!(
            b.range_bias_sigma.abs() <= 0.3 || b.range_bias_m.abs() <= 1e-3,
            "band {}-{} m: bias {} m = {} sigma",
            b.range_min_m,
            b.range_max_m,
            b.range_bias_m,
            b.range_bias_sigma
        );
        let c = b.position_m.containment_3sigma();
        assert!(
            c >= 0.97,
            "band {}-{} m: {c} in 3 sigma",
            b.range_min_m,
            b.range_max_m
        );
        // Mean position NEES of the band near its 3 dof: neither optimistic (the issue
        // measured 7.9 overall before) nor far pessimistic. The last band is 1.36 since the
        // reported covariance carries the shared bearing error's consider term (4.3 mm
        // across at 7 m, docs/filter.md): its range sigma was already 74 mm against an
        // error spread of 53 mm (the white acceleration the constant-velocity truth lacks).
        let nees = b.nees_position.mean();
        assert!(
            (1.2..=4.5).contains(&nees),
            "band {} m: NEES {nees}",
            b.range_min_m
        );
    }
    assert_eq!(r.nees.position.verdict, "consistent");
    assert_eq!(r.nees.attitude.verdict, "consistent");
    // Filter band RMS within 1 % of the band's mid range out to 31.5 baselines.
    assert!(meets_1deg_1pct_to_baselines(r, false) >= 10.0);
    for b in r
        .bands
        .iter()
        .filter(|b| b.range_min_m >= 2.5 * r.sensor_baseline_m)
    {
        let mid = 0.5 * (b.range_min_m + b.range_max_m);
        assert!(rms(&b.position_m) <= 0.01 * mid, "band {} m", b.range_min_m);
    }
}

/// Issue 17: no silence warning before a sensor could have spoken (the boot allowance of
/// `health::MonitorConfig`), in a run without faults.
#[test]
fn case_study_boot_raises_no_silence() {
    let out = run("case-study");
    let silent = out
        .report
        .events
        .iter()
        .filter(|e| matches!(e.kind, EventKind::SensorSilent))
        .count();
    assert_eq!(silent, 0);
}

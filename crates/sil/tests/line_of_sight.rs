//! Line-of-sight fusion (issue 17 item 2) through the real flight software: the app's
//! `nav.fusion = "line-of-sight"` (a scenario's `[filter] fusion`), against the default pose
//! fusion on the same runs.
//!
//! - Two beacons (`scenarios/line-of-sight/two-beacons.toml`): GLSDC has no pose for 60 s,
//!   so pose fusion coasts and is lost; line-of-sight fusion stays in Track with the
//!   position inside its own covariance.
//! - One sensor (`scenarios/generality/one-sensor.toml`): NEES consistent in both blocks.
//! - A shipped scenario over several seeds (the case study): NEES position and attitude
//!   consistent in every run.
//!
//! `side_by_side` (ignored; `-- --ignored --nocapture`) prints docs/sil.md's table.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use fsw_core::Fusion;
use sil::backend::FswBackend;
use sil::observe::{EventKind, Observation};
use sil::report::{BandStats, RunReport};
use sil::scenario::FilterTuning;
use sil::{run_scenario_with, Framing, RunOutput, Scenario};
use std::path::PathBuf;

fn scenarios() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

fn load(rel: &str) -> Scenario {
    let p = scenarios().join(rel);
    Scenario::from_file(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `s` with the filter fusing `fusion` (the rest of its `[filter]` kept).
fn with_fusion(mut s: Scenario, fusion: Fusion) -> Scenario {
    s.filter
        .get_or_insert(FilterTuning {
            accel_psd_m2_s3: None,
            angular_accel_psd_rad2_s3: None,
            fusion,
            init_window_fixes: None,
        })
        .fusion = fusion;
    s
}

fn run(s: &Scenario, seed: u64) -> RunOutput {
    run_scenario_with(&FswBackend::default(), s, seed, Framing::Ccsds)
        .unwrap_or_else(|e| panic!("{}: {e}", s.name))
}

/// The modes entered between `from_s` and `to_s`.
fn modes_entered(out: &RunOutput, from_s: f64, to_s: f64) -> Vec<String> {
    out.observations
        .iter()
        .filter_map(|o| match o {
            Observation::Event(e) => match &e.kind {
                EventKind::ModeChange { mode } => {
                    let t = e.t_us as f64 * 1e-6;
                    (t >= from_s && t <= to_s).then(|| mode.clone())
                }
                _ => None,
            },
            _ => None,
        })
        .collect()
}

fn line_of_sight_events(out: &RunOutput) -> usize {
    out.observations
        .iter()
        .filter(|o| {
            matches!(o, Observation::Event(e)
                if matches!(e.kind, EventKind::Other { code }
                    if code == interface::EventCode::LineOfSightFusion.code()))
        })
        .count()
}

/// Position errors inside the two-beacon window: (samples, share within 3 sigma per
/// component, largest error norm m).
fn window_errors(out: &RunOutput, from_s: f64, to_s: f64) -> (usize, f64, f64) {
    let truth = &out.truth;
    let (mut n, mut inside, mut max_e) = (0usize, 0usize, 0.0f64);
    for o in &out.observations {
        let Observation::Nav(s) = o else { continue };
        let t = s.t_us as f64 * 1e-6;
        if t < from_s || t > to_s {
            continue;
        }
        let Some(cov) = s.position_cov_m2 else {
            continue;
        };
        // The nearest truth sample (truth is sampled at the navigation rate).
        let Some(tr) = truth
            .iter()
            .min_by(|a, b| (a.t_s - t).abs().total_cmp(&(b.t_s - t).abs()))
        else {
            continue;
        };
        let e: Vec<f64> = (0..3).map(|k| s.position_m[k] - tr.position_m[k]).collect();
        n += 1;
        if (0..3).all(|k| e[k].abs() <= 3.0 * cov[k][k].sqrt()) {
            inside += 1;
        }
        max_e = max_e.max(e.iter().map(|x| x * x).sum::<f64>().sqrt());
    }
    (n, inside as f64 / n.max(1) as f64, max_e)
}

#[test]
fn two_beacons_keep_track_in_line_of_sight_fusion_where_pose_fusion_is_lost() {
    let s = load("line-of-sight/two-beacons.toml");
    // The window of the dropout, after the mode machine's 1 s to Coast.
    let (from, to) = (31.0, 90.0);

    let pose = run(&with_fusion(s.clone(), Fusion::Pose), s.seed);
    let entered = modes_entered(&pose, 30.0, to);
    assert!(entered.iter().any(|m| m == "Coast"), "pose: {entered:?}");
    assert!(entered.iter().any(|m| m == "Lost"), "pose: {entered:?}");
    assert_eq!(
        line_of_sight_events(&pose),
        0,
        "pose fusion never says otherwise"
    );

    let los = run(&with_fusion(s.clone(), Fusion::LineOfSight), s.seed);
    let entered = modes_entered(&los, 30.0, to);
    assert!(entered.is_empty(), "line of sight left Track: {entered:?}");
    assert_eq!(
        line_of_sight_events(&los),
        1,
        "one filter start, one switch"
    );
    let (n, cover, max_e) = window_errors(&los, from, to);
    println!(
        "two beacons, line of sight: {n} samples, {:.1} % in 3 sigma, max {:.2} mm",
        100.0 * cover,
        1e3 * max_e
    );
    // 59 s at 5 Hz with a solution every cycle.
    assert!(n >= 290, "{n} samples");
    assert!(cover >= 0.95, "{cover}");
    // Table XIV noise at 15 in: the five-beacon run holds ~0.2 mm; two beacons leave the
    // rotation about their line unobservable, not the position.
    assert!(max_e < 5e-3, "{max_e}");
    assert!(los.report.requirement.pass, "{:?}", los.report.requirement);
}

fn nees_consistent(r: &RunReport) -> Vec<String> {
    let mut broken = Vec::new();
    println!(
        "{} seed {}: NEES position {} ({:.2}), attitude {} ({:.2}), NIS {} ({:.2})",
        r.scenario,
        r.seed,
        r.nees.position.verdict,
        r.nees.position.mean,
        r.nees.attitude.verdict,
        r.nees.attitude.mean,
        r.nis.verdict,
        r.nis.mean
    );
    for (what, v) in [
        ("position", &r.nees.position.verdict),
        ("attitude", &r.nees.attitude.verdict),
    ] {
        if v != "consistent" {
            broken.push(format!("{} seed {}: NEES {what} {v}", r.scenario, r.seed));
        }
    }
    broken
}

#[test]
fn one_sensor_line_of_sight_fusion_is_consistent() {
    let s = with_fusion(load("generality/one-sensor.toml"), Fusion::LineOfSight);
    let out = run(&s, s.seed);
    assert_eq!(line_of_sight_events(&out), 1);
    let broken = nees_consistent(&out.report);
    assert!(broken.is_empty(), "{broken:#?}");
    assert!(modes_entered(&out, 5.0, s.duration_s)
        .iter()
        .all(|m| m == "Track"));
}

/// With the app's angular process noise (1e-8 rad²/s³): the case study's own 3e-11, derived
/// for pose fusion of its fixed target, leaves line-of-sight fusion's attitude covariance
/// pessimistic (whole-run NEES 1.53-2.69 of 3 on these seeds; docs/sil.md, "Line-of-sight
/// fusion").
#[test]
fn line_of_sight_fusion_is_consistent_on_the_case_study_over_seeds() {
    let mut s = with_fusion(load("case-study.toml"), Fusion::LineOfSight);
    if let Some(f) = s.filter.as_mut() {
        let app = fsw_core::config::filter_tuning(20_000, 0.0);
        f.angular_accel_psd_rad2_s3 = Some(app.angular_accel_psd_rad2_s3);
    }
    let mut broken = Vec::new();
    for seed in 1..=4 {
        let out = run(&s, seed);
        assert_eq!(line_of_sight_events(&out), 1, "seed {seed}");
        broken.extend(nees_consistent(&out.report));
    }
    assert!(broken.is_empty(), "{broken:#?}");
}

fn rms(e: &sil::stats::ErrorStats) -> f64 {
    (e.sum_sq / e.count.max(1) as f64).sqrt()
}

fn band_row(fusion: &str, b: &BandStats) -> String {
    format!(
        "| {fusion} | {:.3}-{:.3} | {:.2} mm | {:.3} deg | {:+.2} | {:.1} % | {:.2} | {:.2} / {:.2} |",
        b.range_min_m,
        b.range_max_m,
        1e3 * rms(&b.position_m),
        rms(&b.attitude_deg),
        b.range_bias_sigma,
        100.0 * b.position_m.containment_3sigma(),
        b.nees_position.mean(),
        b.rms_over_pcrb_position,
        b.rms_over_pcrb_attitude,
    )
}

/// docs/sil.md "Pose and line-of-sight fusion side by side": every shipped scenario and the
/// generality ones at their seeds, both fusions, per band.
#[test]
#[ignore = "prints the docs/sil.md table (about a minute in release)"]
fn side_by_side() {
    let mut files = Vec::new();
    for dir in ["", "generality", "line-of-sight"] {
        let mut v: Vec<_> = std::fs::read_dir(scenarios().join(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
            .collect();
        v.sort();
        files.extend(v);
    }
    println!("| fusion | band (m) | pos RMS | att RMS | bias (sigma) | in 3 sigma | NEES pos | RMS/PCRB pos / att |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for path in files {
        let s = Scenario::from_file(&path).unwrap();
        println!("| **{}** | | | | | | | |", s.name);
        for fusion in [Fusion::Pose, Fusion::LineOfSight] {
            let out = run(&with_fusion(s.clone(), fusion), s.seed);
            let r = &out.report;
            for b in r.bands.iter().filter(|b| b.position_m.count > 0) {
                println!("{}", band_row(fusion.name(), b));
            }
            println!(
                "| {} overall | NEES pos {} {:.2}, att {} {:.2}; NIS {} {:.2}; requirement {} | | | | | | |",
                fusion.name(),
                r.nees.position.verdict,
                r.nees.position.mean,
                r.nees.attitude.verdict,
                r.nees.attitude.mean,
                r.nis.verdict,
                r.nis.mean,
                if r.requirement.pass { "PASS" } else { "FAIL" }
            );
        }
    }
}

/// Diagnosis for docs/sil.md: the Table XIV case study in line-of-sight fusion with the
/// whole navigation in `f64` instead of the flight `f32`.
#[test]
#[ignore = "diagnosis for docs/sil.md (a few seconds in release)"]
fn table_xiv_line_of_sight_in_double_precision() {
    let s = with_fusion(load("case-study-table-xiv.toml"), Fusion::LineOfSight);
    let out = run(&s, s.seed);
    for t_s in [
        150.0, 199.0, 201.0, 205.0, 210.0, 220.0, 240.0, 300.0, 400.0,
    ] {
        let (n, cover, max_e) = window_errors(&out, t_s, t_s + 1.0);
        let nis: Vec<String> = out
            .observations
            .iter()
            .filter_map(|o| match o {
                Observation::Innovation(i) if (i.t_us as f64 * 1e-6 - t_s).abs() < 0.5 => {
                    Some(format!("{:.1}/{}", i.nis, i.dof))
                }
                _ => None,
            })
            .collect();
        let sig: Vec<String> = out
            .observations
            .iter()
            .filter_map(|o| match o {
                Observation::Nav(s) if (s.t_us as f64 * 1e-6 - t_s).abs() < 0.1 => {
                    s.position_cov_m2.map(|c| {
                        format!(
                            "{:.3} {:.3} {:.3} mm",
                            1e3 * c[0][0].sqrt(),
                            1e3 * c[1][1].sqrt(),
                            1e3 * c[2][2].sqrt()
                        )
                    })
                }
                _ => None,
            })
            .collect();
        println!("t {t_s}: {n} samples, in 3 sigma {cover:.2}, max err {:.2} mm, sigma {sig:?}, nis {nis:?}", 1e3 * max_e);
    }
    let modes = modes_entered(&out, 0.0, 800.0);
    println!("modes {modes:?}");
    for (name, r) in [
        (
            "f32",
            run_scenario_with(
                &FswBackend::<f32>::in_precision(),
                &s,
                s.seed,
                Framing::Ccsds,
            )
            .unwrap()
            .report,
        ),
        (
            "f64",
            run_scenario_with(
                &FswBackend::<f64>::in_precision(),
                &s,
                s.seed,
                Framing::Ccsds,
            )
            .unwrap()
            .report,
        ),
    ] {
        println!("{name}:");
        for b in r.bands.iter().filter(|b| b.position_m.count > 0) {
            println!("{}", band_row(name, b));
        }
        nees_consistent(&r);
    }
}

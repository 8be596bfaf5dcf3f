//! Issue 9, last acceptance item: a calibration table fitted by `calibration-fit` for a
//! Northstar unit whose parameters differ from Appendix B, uploaded by telecommand into the
//! running flight app inside the SIL, improves the pose accuracy; a corrupted upload is
//! refused at commit and changes nothing.
//!
//! The chain, end to end: `perturbed_unit` (the unit's truth) -> the simulated
//! characterization apparatus (section IV.D, subsampled: 100 of 400 LEDs, 7 of 18 heights)
//! -> `fit_unit` (stage 2, eqs 5.13-5.26, from Appendix B) -> the table file
//! (`northstar_model::table_file`) -> `CalUploadBegin` / `CalUploadChunk` x n /
//! `CalUploadCommit` CCSDS telecommands, one per 20 ms base tick, delivered to the app in
//! the SIL -> the app's GLSDC and filter on the emulated sensor that simulates the unit.
//!
//! The SIL scenario is the case study of section VI.B (`scenarios/case-study.toml`: two
//! sensors 10 in apart, five beacons, 0.3 deg noise) cut to 90 s of its hold at 10 in.
//! Errors are the report's (RMS of the error magnitude against truth) over t >= 20 s, well
//! after the upload at 5 s. Before/after figures are printed and recorded in
//! `docs/calibration.md` ("End-to-end: uploading a fitted table").

use calibration_fit::apparatus::{perturbed_unit, simulate, Apparatus};
use calibration_fit::csv::pool_rows;
use calibration_fit::unit_fit::{fit_unit, UnitFitOptions};
use nav_types::SensitivityLevel;
use northstar_model::table_file::{self, MAX_FILE_LEN};
use northstar_model::UnitCalibration;
use sil::backend::FswBackend;
use sil::observe::Observation;
use sil::scenario::TrajectoryConfig;
use sil::{Framing, RunOutput, Scenario};
use telemetry::calibration::upload_chunks;
use telemetry::codes::EventCode;
use telemetry::tc::{peek_tc, CalUploadChunk, CalUploadCommit, ResetFilter, MAX_TC_PACKET_LEN};
use telemetry::{encode_tc, CommandAck, NackReason, Telecommand, TmMessage, DEFAULT_TC_APID};

/// The case study's sensors run at sensitivity level 1 (Table XI), the level we fit.
const LEVEL: SensitivityLevel = SensitivityLevel::L1;
/// The perturbed unit on sensor 0: seed and scale of `perturbed_unit`. At scale 0.75
/// Appendix B is wrong for this unit by a pose bias of about 15 mm and 2 deg at 10 in
/// (several times the per-fix noise), and GLSDC still converges on every fix.
const UNIT_SEED: u64 = 2;
const UNIT_SCALE: f64 = 0.75;
/// Seed of the simulated characterization run.
const CTA_SEED: u64 = 2011;
/// SIL seed.
const SIL_SEED: u64 = 1;
/// Simulated time, s (all of it in the hold at 10 in).
const DURATION_S: f64 = 90.0;
/// Errors are compared over t >= this, s.
const WINDOW_START_S: f64 = 20.0;
/// The upload starts here, µs.
const UPLOAD_AT_US: u64 = 5_000_000;
/// One telecommand per base tick (the app takes at most 4 per tick).
const TC_SPACING_US: u64 = 20_000;

/// The case-study hold, shortened; the report's statistics start at the window.
fn case_study_hold() -> Scenario {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/case-study.toml");
    let mut s = Scenario::from_file(path).expect("scenarios/case-study.toml");
    // The whole run is in the hold at 10 in (200 s in the file).
    assert!(matches!(
        s.trajectory,
        TrajectoryConfig::CaseStudy { hold_s, .. } if hold_s >= DURATION_S
    ));
    s.duration_s = DURATION_S;
    s.report.settle_s = WINDOW_START_S;
    s
}

/// Characterizes `unit` on the simulated apparatus, fits level 1 from Appendix B, and
/// returns the encoded table file for `unit_id`. The fit must converge at the noise floor.
fn fitted_table_file(unit: &UnitCalibration, unit_id: u32, cta_seed: u64) -> Vec<u8> {
    let mut app = Apparatus::subsampled(2, 3);
    app.levels = vec![LEVEL];
    let sim = simulate(unit, &app, cta_seed, false);
    let points = pool_rows(&sim.rows, None).expect("simulated CTA rows pool");
    let opts = UnitFitOptions {
        levels: Some(vec![LEVEL]),
        skip_pinhole: true,
        ..UnitFitOptions::default()
    };
    let fit = fit_unit(&points, &UnitCalibration::appendix_b(), &opts).expect("fit");
    let r = &fit.levels[0].stage2;
    assert!(r.converged, "stage 2 did not converge");
    // At the noise floor: chi^2/dof near 1 (the recovery tests bound it tightly).
    assert!(
        r.residuals.reduced_chi2 < 1.2,
        "chi2/dof {}",
        r.residuals.reduced_chi2
    );
    let mut buf = [0u8; MAX_FILE_LEN];
    let n = table_file::encode(&fit.table_file(unit_id), &mut buf).expect("table file encodes");
    let bytes = buf[..n].to_vec();
    // What goes up is what the app will decode.
    let back = table_file::decode(&bytes).expect("table file decodes");
    assert_eq!(back.unit_id, unit_id);
    assert_eq!(back.calibration, fit.calibration);
    bytes
}

/// One CCSDS TC packet.
fn tc_packet(cmd: &Telecommand, seq: u16) -> Vec<u8> {
    let mut buf = [0u8; MAX_TC_PACKET_LEN];
    let n = encode_tc(cmd, DEFAULT_TC_APID, seq, &mut buf).expect("telecommand encodes");
    buf[..n].to_vec()
}

/// Begin, every chunk, commit for `table`, with `corrupt` applied to the chunks first.
fn upload_commands(table: &[u8], corrupt: impl Fn(&mut CalUploadChunk)) -> Vec<Telecommand> {
    let (begin, chunks) = upload_chunks(table);
    std::iter::once(Telecommand::CalUploadBegin(begin))
        .chain(chunks.map(|mut c| {
            corrupt(&mut c);
            Telecommand::CalUploadChunk(c)
        }))
        .chain(std::iter::once(Telecommand::CalUploadCommit(
            CalUploadCommit {},
        )))
        .collect()
}

/// The telecommand schedule: one packet per base tick from `start_us`, sequence counts
/// from `first_seq`.
fn schedule(cmds: &[Telecommand], start_us: u64, first_seq: u16) -> Vec<(u64, Vec<u8>)> {
    cmds.iter()
        .enumerate()
        .map(|(k, c)| {
            (
                start_us + TC_SPACING_US * k as u64,
                tc_packet(c, first_seq + k as u16),
            )
        })
        .collect()
}

/// Every verified telemetry message of a run, in order.
fn tm_messages(tm: &[u8]) -> Vec<TmMessage> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < tm.len() {
        let rest = &tm[i..];
        let scan = telemetry::scan(telemetry::Framing::Ccsds, rest, None, true);
        let Some(len) = scan.packet_len else {
            break;
        };
        if let Ok(p) = telemetry::parse_tm(&rest[scan.skipped..scan.skipped + len]) {
            out.push(p.message);
        }
        i += scan.skipped + len;
    }
    out
}

/// The ack of each sent packet (matched by sequence count and command code); exactly one.
fn acks_for(run: &RunOutput, sent: &[(u64, Vec<u8>)]) -> Vec<CommandAck> {
    let acks: Vec<CommandAck> = tm_messages(&run.telemetry)
        .into_iter()
        .filter_map(|m| match m {
            TmMessage::CommandAck(a) => Some(a),
            _ => None,
        })
        .collect();
    sent.iter()
        .map(|(t, bytes)| {
            let (seq, code) = peek_tc(bytes);
            let mine: Vec<&CommandAck> = acks
                .iter()
                .filter(|a| a.tc_seq == seq && a.command == code)
                .collect();
            assert_eq!(mine.len(), 1, "acks of TC seq {seq} code {code}: {mine:?}");
            assert!(mine[0].time_us >= *t, "ack before delivery");
            *mine[0]
        })
        .collect()
}

fn assert_all_accepted(run: &RunOutput, sent: &[(u64, Vec<u8>)]) {
    for (a, (_, bytes)) in acks_for(run, sent).iter().zip(sent) {
        assert_eq!(
            (a.status, a.reason),
            (0, NackReason::None.code()),
            "TC code {} (seq {}) not accepted",
            bytes[6],
            a.tc_seq
        );
    }
}

/// `CalibrationApplied` events: (time, sensor, unit id).
fn applied_events(run: &RunOutput) -> Vec<(u64, u32, u32)> {
    tm_messages(&run.telemetry)
        .into_iter()
        .filter_map(|m| match m {
            TmMessage::Event(e) if e.code == EventCode::CalibrationApplied.code() => {
                Some((e.time_us, e.arg[0], e.arg[1]))
            }
            _ => None,
        })
        .collect()
}

/// RMS errors over the window: GLSDC position (m) and attitude (deg), filter position (m)
/// and attitude (deg).
#[derive(Clone, Copy, Debug, PartialEq)]
struct PoseErrors {
    glsdc_pos_m: f64,
    glsdc_att_deg: f64,
    filter_pos_m: f64,
    filter_att_deg: f64,
}

fn pose_errors(run: &RunOutput) -> PoseErrors {
    let o = &run.report.overall;
    assert!(o.glsdc_position_m.count > 300 && o.position_m.count > 300);
    PoseErrors {
        glsdc_pos_m: o.glsdc_position_m.rms(),
        glsdc_att_deg: o.glsdc_attitude_deg.rms(),
        filter_pos_m: o.position_m.rms(),
        filter_att_deg: o.attitude_deg.rms(),
    }
}

fn print_row(label: &str, e: &PoseErrors, failed_fixes: u64) {
    println!(
        "{label:<34} GLSDC {:7.2} mm {:5.2} deg | filter {:7.2} mm {:5.2} deg | failed fixes {failed_fixes}",
        e.glsdc_pos_m * 1e3,
        e.glsdc_att_deg,
        e.filter_pos_m * 1e3,
        e.filter_att_deg
    );
}

fn run(backend: &FswBackend) -> RunOutput {
    sil::run_scenario_with(backend, &case_study_hold(), SIL_SEED, Framing::Ccsds).expect("SIL run")
}

/// The Nav and Pose samples of a run (what the pose accuracy is computed from).
fn nav_and_pose(run: &RunOutput) -> Vec<&Observation> {
    run.observations
        .iter()
        .filter(|o| matches!(o, Observation::Nav(_) | Observation::Pose(_)))
        .collect()
}

/// How much larger Appendix B's GLSDC attitude RMS must be than the fitted table's: four
/// relative standard errors of an RMS over ~350 noise-dominated fixes (see the first test).
const GLSDC_ATT_BETTER: f64 = 1.15;

/// A: the emulator on sensor 0 simulates the perturbed unit, the app keeps Appendix B.
/// B: the same, with the fitted table uploaded at 5 s. C (reference): the app booted with
/// the unit's true table, the best any table can do.
#[test]
fn fitted_table_uploaded_by_telecommand_improves_the_pose() {
    let unit = perturbed_unit(UNIT_SEED, UNIT_SCALE);
    let table = fitted_table_file(&unit, 0, CTA_SEED);
    let sent = schedule(&upload_commands(&table, |_| {}), UPLOAD_AT_US, 0);
    let commit_us = sent.last().map(|s| s.0).unwrap_or_default();

    let a = FswBackend {
        sensor_units: vec![unit],
        ..FswBackend::default()
    };
    let b = FswBackend {
        telecommands: sent.clone(),
        ..a.clone()
    };
    let c = FswBackend {
        app_tables: vec![unit],
        ..a.clone()
    };
    let (ra, rb, rc) = (run(&a), run(&b), run(&c));

    // Every upload command acked as accepted; the table applied to sensor 0 (unit 0)
    // once, on the commit's tick.
    assert_all_accepted(&rb, &sent);
    assert_eq!(applied_events(&rb), vec![(commit_us, 0, 0)]);
    assert!(applied_events(&ra).is_empty());

    let (ea, eb, ec) = (pose_errors(&ra), pose_errors(&rb), pose_errors(&rc));
    println!(
        "unit perturbed_unit({UNIT_SEED}, {UNIT_SCALE}) on sensor 0, {} B table in {} TCs; \
         RMS errors over t >= {WINDOW_START_S} s of the 10 in hold:",
        table.len(),
        sent.len()
    );
    print_row("A  Appendix B (no upload)", &ea, ra.report.glsdc_fixes.1);
    print_row(
        "B  fitted table uploaded at 5 s",
        &eb,
        rb.report.glsdc_fixes.1,
    );
    print_row(
        "C  reference: app booted with truth",
        &ec,
        rc.report.glsdc_fixes.1,
    );
    let ratio = |x: f64, y: f64| x / y;
    println!(
        "A/B ratio: GLSDC position {:.1}, attitude {:.2}; filter position {:.1}, attitude {:.1}",
        ratio(ea.glsdc_pos_m, eb.glsdc_pos_m),
        ratio(ea.glsdc_att_deg, eb.glsdc_att_deg),
        ratio(ea.filter_pos_m, eb.filter_pos_m),
        ratio(ea.filter_att_deg, eb.filter_att_deg)
    );

    // GLSDC converges on every fix with either table (Appendix B is wrong, not useless).
    assert_eq!(ra.report.glsdc_fixes.1, 0, "GLSDC failures with Appendix B");
    assert_eq!(
        rb.report.glsdc_fixes.1, 0,
        "GLSDC failures after the upload"
    );
    // Clearly better after the upload. A single GLSDC fix is noise-dominated at 0.3 deg per
    // line of sight (about 2 mm and 1.5 deg here), so the bias shows most in position and
    // in the filter, which averages the noise away. The RMS of the ~350 noise-dominated
    // GLSDC attitudes has a relative standard error of 1/sqrt(2 x 350) = 3.8 %: 1.15 is
    // four of them, "better" beyond chance whatever the seeded unit.
    assert!(ea.glsdc_pos_m > 3.0 * eb.glsdc_pos_m, "{ea:?} vs {eb:?}");
    assert!(
        ea.glsdc_att_deg > GLSDC_ATT_BETTER * eb.glsdc_att_deg,
        "{ea:?} vs {eb:?}"
    );
    assert!(ea.filter_pos_m > 5.0 * eb.filter_pos_m, "{ea:?} vs {eb:?}");
    assert!(
        ea.filter_att_deg > 3.0 * eb.filter_att_deg,
        "{ea:?} vs {eb:?}"
    );
    // And close to knowing the unit's true parameters. Not equal: the app's state built
    // under Appendix B (the power-cycle bias estimate absorbed part of its error, and the
    // filter) settles after the switch with up to about 1 mm of residual bias in some
    // runs, where booting with the same fitted table matches C (docs/calibration.md).
    assert!(eb.glsdc_pos_m < 1.3 * ec.glsdc_pos_m, "{eb:?} vs {ec:?}");
    assert!(
        eb.glsdc_att_deg < 1.1 * ec.glsdc_att_deg,
        "{eb:?} vs {ec:?}"
    );
}

/// One flipped byte in one chunk, with that chunk's packet framed correctly (its CRC-16
/// matches): every chunk is accepted, the commit is nacked on the whole-table CRC-32, no
/// table is applied, and the navigation is bit-for-bit that of run A. A clean retry
/// afterwards is accepted and applied.
#[test]
fn corrupted_upload_is_rejected_at_commit_and_changes_nothing() {
    let unit = perturbed_unit(UNIT_SEED, UNIT_SCALE);
    let table = fitted_table_file(&unit, 0, CTA_SEED);
    let flip = |c: &mut CalUploadChunk| {
        if c.chunk_index == 2 {
            c.data[17] ^= 0x04;
        }
    };
    let bad = schedule(&upload_commands(&table, flip), UPLOAD_AT_US, 0);
    let a = FswBackend {
        sensor_units: vec![unit],
        ..FswBackend::default()
    };
    let corrupted = FswBackend {
        telecommands: bad.clone(),
        ..a.clone()
    };
    let (ra, rx) = (run(&a), run(&corrupted));

    let acks = acks_for(&rx, &bad);
    let (commit, rest) = acks.split_last().expect("acks");
    for k in rest {
        assert_eq!((k.status, k.reason), (0, 0), "begin/chunk ack {k:?}");
    }
    assert_eq!(commit.status, 1, "commit must be rejected");
    assert_eq!(commit.reason, NackReason::TableCrc.code());
    assert!(
        applied_events(&rx).is_empty(),
        "a corrupted table was applied"
    );
    // The app kept its previous table: the pose is exactly run A's.
    assert_eq!(nav_and_pose(&rx), nav_and_pose(&ra));
    let (ea, ex) = (pose_errors(&ra), pose_errors(&rx));
    assert_eq!(ea, ex);
    print_row("A  Appendix B (no upload)", &ea, ra.report.glsdc_fixes.1);
    print_row("X  corrupted upload (nacked)", &ex, rx.report.glsdc_fixes.1);

    // The app keeps working: the clean upload right after is accepted and applied.
    let retry_at = bad.last().map(|s| s.0).unwrap_or_default() + TC_SPACING_US;
    let good = schedule(&upload_commands(&table, |_| {}), retry_at, 100);
    let mut both = bad.clone();
    both.extend(good.iter().cloned());
    let retried = FswBackend {
        telecommands: both,
        ..a.clone()
    };
    let rr = run(&retried);
    assert_all_accepted(&rr, &good);
    let commit_us = good.last().map(|s| s.0).unwrap_or_default();
    assert_eq!(applied_events(&rr), vec![(commit_us, 0, 0)]);
    let er = pose_errors(&rr);
    print_row(
        "X+ corrupted, then clean retry",
        &er,
        rr.report.glsdc_fixes.1,
    );
    assert!(ea.glsdc_pos_m > 3.0 * er.glsdc_pos_m, "{ea:?} vs {er:?}");
    assert!(ea.filter_pos_m > 5.0 * er.filter_pos_m, "{ea:?} vs {er:?}");
}

/// Both sensors are units that differ from Appendix B: each gets its own fitted table
/// (unit ids 0 and 1), uploaded one after the other, then a `ResetFilter`. The reset is
/// part of the procedure: with a large table change the first post-upload fixes fail the
/// filter's chi-square gate against the state it built on the old tables, and the filter
/// (whose prediction also seeds GLSDC's near-field correction) can stay on the old bias;
/// the figures without the reset are printed for comparison.
#[test]
fn every_unit_uploaded_then_filter_reset() {
    let units = [perturbed_unit(4, 1.0), perturbed_unit(104, 1.0)];
    let mut sent = Vec::new();
    let mut at = UPLOAD_AT_US;
    for (id, u) in units.iter().enumerate() {
        let table = fitted_table_file(u, id as u32, CTA_SEED + id as u64);
        let s = schedule(&upload_commands(&table, |_| {}), at, sent.len() as u16);
        at = s.last().map(|x| x.0).unwrap_or(at) + TC_SPACING_US;
        sent.extend(s);
    }
    let mut with_reset = sent.clone();
    with_reset.push((
        at,
        tc_packet(
            &Telecommand::ResetFilter(ResetFilter {}),
            with_reset.len() as u16,
        ),
    ));
    let a = FswBackend {
        sensor_units: units.to_vec(),
        ..FswBackend::default()
    };
    let b = FswBackend {
        telecommands: with_reset.clone(),
        ..a.clone()
    };
    let no_reset = FswBackend {
        telecommands: sent,
        ..a.clone()
    };
    let c = FswBackend {
        app_tables: units.to_vec(),
        ..a.clone()
    };
    let (ra, rb, rn, rc) = (run(&a), run(&b), run(&no_reset), run(&c));
    assert_all_accepted(&rb, &with_reset);
    let applied: Vec<(u32, u32)> = applied_events(&rb).iter().map(|e| (e.1, e.2)).collect();
    assert_eq!(applied, vec![(0, 0), (1, 1)]);

    let (ea, eb, en) = (pose_errors(&ra), pose_errors(&rb), pose_errors(&rn));
    let ec = pose_errors(&rc);
    println!("units perturbed_unit(4, 1.0) and perturbed_unit(104, 1.0) on sensors 0 and 1:");
    print_row("A  Appendix B (no upload)", &ea, ra.report.glsdc_fixes.1);
    print_row("B  both tables + ResetFilter", &eb, rb.report.glsdc_fixes.1);
    print_row("   both tables, no reset", &en, rn.report.glsdc_fixes.1);
    print_row(
        "C  reference: booted with truth",
        &ec,
        rc.report.glsdc_fixes.1,
    );
    assert_eq!(ra.report.glsdc_fixes.1, 0);
    assert_eq!(rb.report.glsdc_fixes.1, 0);
    // Clearly better than Appendix B, by the margins of the single-unit test: how much
    // better depends on how far the seeded units happen to lie from Appendix B, and a
    // GLSDC fix's attitude is noise-dominated (about 1.5 deg here) whatever the table.
    assert!(ea.glsdc_pos_m > 3.0 * eb.glsdc_pos_m, "{ea:?} vs {eb:?}");
    assert!(
        ea.glsdc_att_deg > GLSDC_ATT_BETTER * eb.glsdc_att_deg,
        "{ea:?} vs {eb:?}"
    );
    assert!(ea.filter_pos_m > 5.0 * eb.filter_pos_m, "{ea:?} vs {eb:?}");
    assert!(
        ea.filter_att_deg > 3.0 * eb.filter_att_deg,
        "{ea:?} vs {eb:?}"
    );
    // And close to knowing both units' true parameters.
    assert!(eb.glsdc_pos_m < 1.3 * ec.glsdc_pos_m, "{eb:?} vs {ec:?}");
    assert!(
        eb.glsdc_att_deg < 1.1 * ec.glsdc_att_deg,
        "{eb:?} vs {ec:?}"
    );
}

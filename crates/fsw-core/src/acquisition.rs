//! The acquisition solve: GLSDC from a cold start with its near-field feedback (section
//! V.D, eq 6.15) spread over successive navigation cycles, so that no cycle does more than
//! [`MAX_SOLVES_PER_CYCLE`] GLSDC solves.
//!
//! Why spread: a cold solve and its `feedback_passes` (8) feedback passes in one cycle were
//! the flight image's worst tick, 53 M instructions on the Cortex-M4F against a 1.5 M
//! budget (docs/performance.md, "Bounded worst case"). The feedback is a fixed-point
//! iteration on the pose: corrections `ΔX, ΔY` evaluated at the latest pose, relaxed
//! (`Δ ← Δ + a (Δ_new − Δ)`, `FeedbackConfig::relaxation`), added to the measurements,
//! solved again from the latest pose. The corrections depend only on the pose, not on the
//! measured values, and the target moves little in one navigation period (0.1-0.2 s), so
//! the iteration converges to the same fixed point when each pass takes the measurements of
//! its own cycle: each cycle evaluates the corrections at the previous cycle's pose.
//!
//! The states ([`AcquisitionState`]): `Cold` (no pose to start from: solve from the
//! configured guess, uncorrected), `Refining` (the iteration has run fewer passes than
//! configured: its pose still carries near-field error and is not a fix), `Refined` (every
//! configured pass has run: each cycle's pose is a fix, and each cycle adds one pass, the
//! online form of section VI.B). Every cycle's first solve starts at the configured guess;
//! only the corrections and the pose they are evaluated at carry over. A pose older than
//! `max_report_age_us`, a new calibration table or a warm mode (Track, Coast) sends the
//! iteration back to `Cold`.

use crate::config::NavTuning;
use crate::navigation::feedback_config;
use crate::{MAX_BEACONS, MAX_SENSORS};
use glsdc::{FeedbackSolution, Geometry, Pose, RawObservation, SolveStatus};
use heapless::Vec;
use interface::wire::to_f32;
use nalgebra::Vector3;
use nav_types::{convert3, Mrp, Real};
use northstar_model::{CalibrationTable, ModelTable};

/// Most GLSDC solves (each an inversion of every observation and one Gauss-Newton solve,
/// `glsdc::solve_with_feedback` without passes) one navigation cycle does, in any mode. The
/// bound of the cycle's work: docs/fsw-core.md, "Bounded worst case". Acquisition's cold
/// solve and feedback passes are spread over cycles by it; Track's warm solve and its
/// `warm_feedback_passes` must fit in it (checked by `NavTuning::validate`).
pub const MAX_SOLVES_PER_CYCLE: u8 = 2;

/// Where the acquisition's feedback iteration stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AcquisitionState<T: Real = crate::FlightReal> {
    /// No pose to continue from: the next solve starts at the configured cold guess with
    /// no correction (the iteration's pass 0).
    Cold,
    /// Fewer feedback passes than configured have run: the pose is not yet a fix.
    Refining(Iterate<T>),
    /// Every configured pass has run: the pose is a fix, and each cycle continues with one
    /// more pass from it.
    Refined(Iterate<T>),
}

/// The iteration's latest pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iterate<T: Real = crate::FlightReal> {
    /// The pose of the latest converged solve.
    pub pose: Pose<T>,
    /// Feedback passes behind it (saturating).
    pub passes: u8,
    /// A pass has changed no correction by more than `feedback_settle_sigma` standard
    /// deviations of its measurement: the corrections have settled.
    pub settled: bool,
    /// When it was solved, app microseconds.
    pub at_us: u64,
}

/// One cycle of the acquisition solve.
pub struct AcquisitionStep<T: Real = crate::FlightReal> {
    /// The cycle's last solve.
    pub result: FeedbackSolution<T>,
    /// Solves this cycle did (1 to [`MAX_SOLVES_PER_CYCLE`]).
    pub solves: u8,
    /// Linearisations of every line of sight this cycle's solves did, at most
    /// `nav.max_linearisations_per_cycle`.
    pub linearisations: u16,
    /// Feedback passes behind the pose (saturating).
    pub passes: u8,
    /// The iteration has run its configured passes and converged: the pose is a fix.
    pub is_fix: bool,
}

/// The acquisition solve's state: the iteration's position and its relaxed corrections.
pub struct Acquisition<T: Real = crate::FlightReal> {
    state: AcquisitionState<T>,
    /// `ΔX, ΔY` in force per sensor and beacon, raw units. Single precision keeps the app's
    /// static RAM within its 16 KiB (160 B instead of 320 B); a correction is a few raw
    /// units, far above `f32`'s resolution.
    corrections: [[[f32; 2]; MAX_BEACONS]; MAX_SENSORS],
}

impl<T: Real> AcquisitionStep<T> {
    /// Nothing solved yet: the buffer [`Acquisition::step`] and the warm solve write into,
    /// in the caller's frame.
    pub fn empty() -> Self {
        Self {
            result: FeedbackSolution::empty(),
            solves: 0,
            linearisations: 0,
            passes: 0,
            is_fix: false,
        }
    }
}

impl<T: Real> Default for Acquisition<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// Where the cycle's next solve stands.
struct Next<T: Real> {
    /// The pose its corrections are evaluated at; `None`: the cold solve, uncorrected.
    at: Option<Pose<T>>,
    /// The pose it starts from.
    start: Pose<T>,
    /// Feedback passes behind the pose it will give.
    passes: u8,
    /// A pass so far has settled the corrections.
    settled: bool,
    /// Linearisations the cycle's solves may still use (`max_linearisations_per_cycle`).
    linearisations_left: u16,
}

impl<T: Real> Next<T> {
    /// The iteration has run `target` passes or its corrections have settled.
    fn refined(&self, target: u8) -> bool {
        self.passes >= target || self.settled
    }
}

/// The solves of one cycle: whether the first is cold, and how many there are in all.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Plan {
    cold: bool,
    solves: u8,
}

/// This cycle's solves, from where the iteration stands (`None`: cold, or the pose is too
/// old) and the configured passes `target`: a cold solve and as many passes as the budget
/// leaves; in `Refining` the remaining passes up to the budget; in `Refined` one pass.
/// `target` 0 (feedback off): one cold solve, always.
fn plan(resumed: Option<u8>, target: u8) -> Plan {
    let budget = MAX_SOLVES_PER_CYCLE;
    match resumed {
        _ if target == 0 => Plan {
            cold: true,
            solves: 1,
        },
        None => Plan {
            cold: true,
            solves: target.saturating_add(1).min(budget),
        },
        Some(done) => Plan {
            cold: false,
            solves: target.saturating_sub(done).clamp(1, budget),
        },
    }
}

impl<T: Real> Acquisition<T> {
    /// At `Cold`, no corrections.
    pub const fn new() -> Self {
        Self {
            state: AcquisitionState::Cold,
            corrections: [[[0.0; 2]; MAX_BEACONS]; MAX_SENSORS],
        }
    }

    /// Where the iteration stands.
    pub fn state(&self) -> &AcquisitionState<T> {
        &self.state
    }

    /// Back to `Cold` (a new calibration table, a warm mode).
    pub fn reset(&mut self) {
        self.state = AcquisitionState::Cold;
    }

    /// The iteration's latest pose, unless it is cold or older than `max_age_us` (the
    /// target may have moved since).
    fn resume(&self, now: u64, max_age_us: u64) -> Option<Iterate<T>> {
        match self.state {
            AcquisitionState::Cold => None,
            AcquisitionState::Refining(it) | AcquisitionState::Refined(it) => {
                (now.saturating_sub(it.at_us) <= max_age_us).then_some(it)
            }
        }
    }

    /// One navigation cycle of the acquisition solve on `raw` (`tables[s]` sensor `s`'s
    /// calibration at the level in force), into `out`: at most [`MAX_SOLVES_PER_CYCLE`]
    /// solves, ending early at one that does not converge or once the iteration is refined.
    /// Not inlined, so its frame (the scratch of a pass) shows apart in the image's frame
    /// sizes; the solution is the caller's.
    #[inline(never)]
    pub fn step(
        &mut self,
        geometry: &Geometry<T>,
        tables: &[CalibrationTable],
        raw: &[RawObservation<T>],
        n: &NavTuning,
        now: u64,
        out: &mut AcquisitionStep<T>,
    ) {
        let resumed = self.resume(now, n.max_report_age_us);
        let done = resumed.map(|it| if it.settled { u8::MAX } else { it.passes });
        let plan = plan(done, n.feedback_passes);
        // Every cycle's first solve starts at the cold guess, as a cold solve always did:
        // only the corrections carry over, so one noisy pose (at long range) does not
        // become the next cycle's starting point.
        let cold = Pose::new(
            convert3(&Vector3::from(n.cold_start_position_m)),
            Mrp::identity(),
        );
        let mut next = match resumed.filter(|_| !plan.cold) {
            Some(it) => Next {
                at: Some(it.pose),
                start: cold,
                passes: it.passes,
                settled: it.settled,
                linearisations_left: n.max_linearisations_per_cycle,
            },
            None => {
                self.corrections = [[[0.0; 2]; MAX_BEACONS]; MAX_SENSORS];
                Next {
                    at: None,
                    start: cold,
                    passes: 0,
                    settled: false,
                    linearisations_left: n.max_linearisations_per_cycle,
                }
            }
        };
        // One solution, the caller's: each pass writes over the last one's (glsdc's
        // `solve_with_feedback_into`), so no second copy sits on the tick's stack.
        out.solves = 1;
        self.solve(geometry, tables, raw, &mut next, n, &mut out.result);
        while out.solves < plan.solves
            && out.result.solution.status == SolveStatus::Converged
            && !next.refined(n.feedback_passes)
            && next.linearisations_left > 0
        {
            let pose = out.result.solution.pose;
            next.at = Some(pose);
            next.start = pose;
            self.solve(geometry, tables, raw, &mut next, n, &mut out.result);
            out.solves += 1;
        }
        out.linearisations = n
            .max_linearisations_per_cycle
            .saturating_sub(next.linearisations_left);
        let refined = next.refined(n.feedback_passes);
        let usable = out.result.solution.status.is_usable();
        if usable {
            self.finish(&out.result.solution.pose, &next, n.feedback_passes, now);
        }
        out.passes = next.passes;
        out.is_fix = usable && refined;
    }

    /// The state after a cycle whose last solve converged at `pose`. A cycle that converged
    /// nowhere keeps the iteration where it was: its corrections are still those of a
    /// converged pose, and every cycle starts at the cold guess anyway; only a pose older
    /// than `max_report_age_us` makes it cold again. Feedback off: always cold.
    fn finish(&mut self, pose: &Pose<T>, next: &Next<T>, target: u8, now: u64) {
        let it = Iterate {
            pose: *pose,
            passes: next.passes,
            settled: next.settled,
            at_us: now,
        };
        self.state = match target {
            0 => AcquisitionState::Cold,
            _ if next.refined(target) => AcquisitionState::Refined(it),
            _ => AcquisitionState::Refining(it),
        };
    }

    /// The next solve of the cycle, the cold one or a pass, into `out`.
    fn solve(
        &mut self,
        geometry: &Geometry<T>,
        tables: &[CalibrationTable],
        raw: &[RawObservation<T>],
        next: &mut Next<T>,
        n: &NavTuning,
        out: &mut FeedbackSolution<T>,
    ) {
        let budget = next.linearisations_left;
        match next.at {
            None => solve_once(geometry, tables, raw, &next.start, n, budget, out),
            Some(at) => {
                next.passes = next.passes.saturating_add(1);
                next.settled |= self.relax(geometry, tables, raw, &at, n);
                self.pass(geometry, tables, raw, next, n, out);
            }
        }
        next.linearisations_left = budget.saturating_sub(out.linearisations);
    }

    /// The first half of a feedback pass (the loop body of `glsdc::solve_with_feedback`,
    /// carried across cycles): the corrections at `at` relaxed into those in force, for each
    /// observed beacon. True when none moved by more than `feedback_settle_sigma` standard
    /// deviations of its measurement. Not inlined: its model tables are off the stack by
    /// the time the pass solves.
    #[inline(never)]
    fn relax(
        &mut self,
        geometry: &Geometry<T>,
        tables: &[CalibrationTable],
        raw: &[RawObservation<T>],
        at: &Pose<T>,
        n: &NavTuning,
    ) -> bool {
        let led = feedback_config::<T>(n, 0, false).led;
        let a = n.feedback_relaxation;
        // Each sensor's table in precision `T` once per pass, not once per observation.
        let models: Vec<ModelTable<T>, MAX_SENSORS> = tables
            .iter()
            .take(MAX_SENSORS)
            .map(ModelTable::new)
            .collect();
        let mut largest = 0.0f64;
        for r in raw {
            let slot = self
                .corrections
                .get_mut(usize::from(r.sensor))
                .and_then(|s| s.get_mut(usize::from(r.beacon)));
            let (Some(slot), Some(model)) = (slot, models.get(usize::from(r.sensor))) else {
                continue;
            };
            // Where the model has no output at the pose the new correction is zero, as in
            // glsdc's own loop.
            let fresh = glsdc::near_field_correction_in(
                geometry, at, r.sensor, r.beacon, model, r.xy_raw, led,
            )
            .map_or([T::zero(); 2], |c| c.delta_raw);
            let variances = r.r_xy_raw.diagonal();
            for ((s, d), var) in slot.iter_mut().zip(fresh).zip(variances.iter()) {
                // The relaxation in double: the stored correction is single precision.
                let old = f64::from(*s);
                let step = a * (d.widen() - old);
                *s = to_f32(old + step);
                let ratio = libm::fabs(step) / libm::sqrt(var.widen());
                // A non-finite step or variance never counts as settled.
                largest = largest.max(if ratio.is_finite() {
                    ratio
                } else {
                    f64::INFINITY
                });
            }
        }
        n.feedback_settle_sigma > 0.0 && largest <= n.feedback_settle_sigma
    }

    /// The second half of a feedback pass: the corrections in force added to this cycle's
    /// measurements, and a solve started at `next.start` within `next.linearisations_left`,
    /// into `out`.
    fn pass(
        &self,
        geometry: &Geometry<T>,
        tables: &[CalibrationTable],
        raw: &[RawObservation<T>],
        next: &Next<T>,
        n: &NavTuning,
        out: &mut FeedbackSolution<T>,
    ) {
        let mut corrected: Vec<RawObservation<T>, { glsdc::MAX_OBS }> = Vec::new();
        for r in raw {
            let d = self
                .corrections
                .get(usize::from(r.sensor))
                .and_then(|s| s.get(usize::from(r.beacon)))
                .copied()
                .unwrap_or([0.0; 2]);
            let xy_raw = [
                r.xy_raw[0] + T::of(f64::from(d[0])),
                r.xy_raw[1] + T::of(f64::from(d[1])),
            ];
            let _ = corrected.push(RawObservation { xy_raw, ..*r });
        }
        let (start, budget) = (&next.start, next.linearisations_left);
        solve_once(geometry, tables, &corrected, start, n, budget, out);
    }
}

/// One inversion of `raw` and one GLSDC solve from `from`, no feedback, into `out`.
fn solve_once<T: Real>(
    geometry: &Geometry<T>,
    tables: &[CalibrationTable],
    raw: &[RawObservation<T>],
    from: &Pose<T>,
    n: &NavTuning,
    linearisations: u16,
    out: &mut FeedbackSolution<T>,
) {
    glsdc::solve_with_feedback_into(
        geometry,
        tables,
        raw,
        from,
        &n.cycle_solver(linearisations),
        &feedback_config(n, 0, false),
        out,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cycle_never_plans_more_than_the_budget_and_spreads_the_passes() {
        let cold = |solves| Plan { cold: true, solves };
        let warm = |solves| Plan {
            cold: false,
            solves,
        };
        // (passes so far, configured passes) -> the cycle's solves.
        let cases = [
            (None, 0, cold(1)),
            (None, 1, cold(2)),
            (None, 8, cold(MAX_SOLVES_PER_CYCLE)),
            (Some(1), 8, warm(MAX_SOLVES_PER_CYCLE)),
            (Some(7), 8, warm(1)),
            (Some(8), 8, warm(1)),
            (Some(u8::MAX), 8, warm(1)),
            (Some(0), u8::MAX, warm(MAX_SOLVES_PER_CYCLE)),
        ];
        for (done, target, want) in cases {
            assert_eq!(plan(done, target), want, "{done:?} of {target}");
        }
        for target in 0..=u8::MAX {
            for done in [None, Some(0), Some(target / 2), Some(target)] {
                let p = plan(done, target);
                assert!((1..=MAX_SOLVES_PER_CYCLE).contains(&p.solves));
            }
        }
        // The 8 passes of a cold fix take ceil(9 / budget) cycles: 5 at 2 solves a cycle.
        let (mut done, mut cycles) = (None, 0);
        while done.is_none_or(|d| d < 8) {
            let p = plan(done, 8);
            done = Some(done.map_or(p.solves - 1, |d| d + p.solves));
            cycles += 1;
        }
        assert_eq!(cycles, 9u8.div_ceil(MAX_SOLVES_PER_CYCLE));
    }
}

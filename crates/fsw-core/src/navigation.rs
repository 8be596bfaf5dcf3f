//! The navigation pipeline component: from one cycle's observations to its pose fix and
//! filter update.
//!
//! GLSDC with near-field feedback (chapter VI, section V.D, eq 6.15) runs on the cycle's
//! bias-corrected observations, warm-started from the filter's prediction in Track and Coast
//! (the online calibration of section VI.B) and cold from the configured guess otherwise; a
//! usable fix goes to the MEKF (`nav-filter`) when the mode feeds it. The post-fit residuals
//! go back, per sensor and in raw units, to the health monitor's bias estimator (section
//! V.A.2). The component owns the filter, the geometry and the last pose.
//!
//! Precision: the pipeline is generic over the scalar `T` GLSDC, the calibrated inverse
//! and the near-field feedback run in ([`crate::FlightReal`], single precision, in
//! flight; `f64` for the reference run of the precision test, docs/port.md). The
//! observations arrive in `T` (the sensor manager's eq 5.8 noise model runs in `T` too),
//! and the filter runs in `T`.
//!
//! Fusion mode (`nav.fusion`, issue 17 item 2, docs/fsw-core.md "Fusion mode"): with
//! [`Fusion::Pose`] (the default) a usable GLSDC fix is the filter's measurement; with
//! [`Fusion::LineOfSight`] a warm cycle's calibrated lines of sight (the inputs of the
//! cycle's GLSDC solve, eq 5.8 covariance through the inverse, corrected for the near field
//! at the filter's prediction, eq 6.15) update the filter one at a time
//! (`NavFilter::update_line_of_sight`, eqs 6.1-6.2), whether or not GLSDC found a pose. The
//! filter still starts from a GLSDC pose fix: bearings alone give it no state.

use crate::acquisition::{Acquisition, AcquisitionState, AcquisitionStep};
use crate::config::{AppConfig, Fusion, NavTuning};
use crate::sensors::{ObsMeta, Observations};
use crate::{FlightReal, MAX_BEACONS, MAX_SENSORS};
use glsdc::{
    FeedbackConfig, FeedbackSolution, Geometry, LedAxis, Observation, Pose, RawObservation,
    Solution, SolveStatus, SolverConfig,
};
use health::{FilterStatus, FixOutcome, GlsdcStatus};
use heapless::Vec;
use interface::wire::{index_u8, to_f32};
use nalgebra::{Matrix6, SMatrix, Vector3};
use nav_filter::{
    FilterOutput, LineOfSightFix, NavFilter, PoseFix, Quality, Rejection, UpdateOutcome,
};
use nav_types::{convert3, Mrp, Real};
use northstar_model::CalibrationTable;

/// Most filter steps one navigation cycle propagates (one in the nominal cycle, more to
/// catch up after late ticks); a filter further behind restarts at the current time
/// without propagating (the app was stalled: 1.6 s at 5 Hz navigation). Part of the
/// cycle's bound of work: docs/fsw-core.md, "Bounded worst case".
pub const MAX_CATCHUP_STEPS: u32 = 8;

/// What the last navigation cycle produced (for telemetry and tests).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NavSnapshot {
    /// GLSDC ran this cycle.
    pub solved: bool,
    /// Its status.
    pub glsdc: Option<SolveStatus>,
    /// Its pose, when it converged.
    pub pose: Option<Pose>,
    /// Observations used.
    pub observations: u8,
    /// GLSDC iterations of the last solve.
    pub iterations: u8,
    /// Solves performed (1 + near-field passes).
    pub solves: u8,
    /// Linearisations of every line of sight over those solves (at most
    /// `nav.max_linearisations_per_cycle`).
    pub linearisations: u16,
    /// GLSDC cost.
    pub cost: f64,
    /// What the filter did with the fix.
    pub fix: FixOutcome,
}

/// Post-fit residuals per sensor, for the bias monitor.
pub type SensorResiduals = [Vec<power_cycle::Residual, MAX_BEACONS>; MAX_SENSORS];

/// One navigation cycle's result.
pub struct NavCycle {
    /// What GLSDC and the filter did.
    pub snapshot: NavSnapshot,
    /// GLSDC's status for the health monitor.
    pub glsdc: GlsdcStatus,
    /// The filter's status for the health monitor.
    pub filter: FilterStatus,
    /// Post-fit residuals per sensor, raw units.
    pub residuals: SensorResiduals,
    /// The `GlsdcStatus` message and the solve count it belongs to, when GLSDC ran.
    pub glsdc_message: Option<(telemetry::GlsdcStatus, u64)>,
    /// The 3x3 position and attitude blocks of the GLSDC covariance of a usable fix.
    pub glsdc_blocks: Option<[f32; 12]>,
    /// Line-of-sight fusion took over from the pose fix this cycle (the first cycle of
    /// lines of sight since the filter started from a fix): the lines of sight accepted.
    /// The app reports it as the `LineOfSightFusion` event; never set in pose fusion.
    pub line_of_sight_started: Option<u8>,
}

/// What the filter made of one cycle's lines of sight.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct LineOfSightTally {
    accepted: u8,
    rejected: u8,
    /// Sum of the NIS of the lines of sight the gate judged (accepted or gated): chi-square
    /// with 2 degrees of freedom per line of sight when consistent.
    nis: f64,
}

impl LineOfSightTally {
    fn count(&mut self, outcome: UpdateOutcome) {
        match outcome {
            UpdateOutcome::Accepted { nis } => {
                self.accepted = self.accepted.saturating_add(1);
                self.nis += nis;
            }
            UpdateOutcome::Rejected(Rejection::Gated { nis }) => {
                self.rejected = self.rejected.saturating_add(1);
                self.nis += nis;
            }
            UpdateOutcome::Rejected(_)
            | UpdateOutcome::Initialised
            | UpdateOutcome::Collected { .. } => {
                self.rejected = self.rejected.saturating_add(1);
            }
        }
    }

    /// The cycle as one fix for the health monitor and telemetry: accepted when any line
    /// of sight was, rejected when some were offered and none was, and the summed NIS.
    fn outcome(&self) -> (FixOutcome, f64) {
        if self.accepted > 0 {
            (FixOutcome::Accepted, self.nis)
        } else if self.rejected > 0 {
            (FixOutcome::Rejected, self.nis)
        } else {
            (FixOutcome::NoFix, 0.0)
        }
    }
}

/// One observation of the cycle as the filter takes it: the calibrated unit vector from the
/// sensor head `X_d + A_dᵀ d_N` toward beacon `R_i` (eqs 6.1-6.2) with its rank-2
/// covariance, the eq 5.8 noise through the calibrated inverse. `None` for an index the
/// geometry does not hold (GLSDC refuses it too).
fn line_of_sight_fix<T: Real>(
    geometry: &Geometry<T>,
    time_us: u64,
    obs: &Observation<T>,
) -> Option<LineOfSightFix<T>> {
    let mount = geometry.sensors.get(usize::from(obs.sensor))?;
    let beacon = geometry.target.beacons_m.get(usize::from(obs.beacon))?;
    Some(LineOfSightFix {
        time_us,
        head_m: mount.head_position_chaser_m(),
        chaser_to_sensor: mount.attitude_chaser_to_sensor,
        beacon_m: *beacon,
        unit: obs.los.unit_n,
        covariance: obs.los.covariance_3x3(),
    })
}

/// The navigation pipeline component, its GLSDC in precision `T`.
pub struct NavPipeline<T: Real = FlightReal> {
    geometry: Geometry<T>,
    filter: NavFilter<T>,
    filter_started: bool,
    last_pose: Option<Pose<T>>,
    solves: u64,
    fixes_used: u8,
    snapshot: NavSnapshot,
    acquisition: Acquisition<T>,
    /// Lines of sight have updated the filter since it last started from a fix.
    fusing_lines_of_sight: bool,
}

// GLSDC and the filter run in the same precision `T`: the fix and the prediction pass
// between them without conversion.

/// The fix the filter is given: GLSDC's pose and the covariance it is weighed with.
fn fix_for_filter<T: Real>(time_us: u64, pose: &Pose<T>, covariance: &Matrix6<T>) -> PoseFix<T> {
    PoseFix {
        time_us,
        position_m: pose.position_m,
        attitude: pose.attitude.to_quaternion(),
        covariance: *covariance,
    }
}

/// The filter's predicted pose (GLSDC's warm start, and where the fix's covariance is
/// evaluated).
fn pose_from_filter<T: Real>(out: &FilterOutput<T>) -> Pose<T> {
    Pose::new(out.position_m, Mrp::from_quaternion(&out.attitude))
}

/// The upper triangle `xx xy xz yy yz zz` of the 3x3 diagonal block of `m` at `at`.
fn upper_triangle<T: Real, const N: usize>(m: &SMatrix<T, N, N>, at: usize) -> [f32; 6] {
    let g = |i: usize, j: usize| to_f32(m.get((at + i, at + j)).map_or(0.0, |x| x.widen()));
    [g(0, 0), g(0, 1), g(0, 2), g(1, 1), g(1, 2), g(2, 2)]
}

fn f32x3<T: Real>(v: &Vector3<T>) -> [f32; 3] {
    [
        to_f32(v.x.widen()),
        to_f32(v.y.widen()),
        to_f32(v.z.widen()),
    ]
}

/// The health monitor's view of a GLSDC status.
fn glsdc_status(s: SolveStatus) -> GlsdcStatus {
    match s {
        SolveStatus::Converged => GlsdcStatus::Converged,
        SolveStatus::TooFewObservations => GlsdcStatus::TooFewBeacons,
        SolveStatus::MaxIterations => GlsdcStatus::NotConverged,
        SolveStatus::NonFinite => GlsdcStatus::NonFinite,
        SolveStatus::Diverged | SolveStatus::IllConditioned | SolveStatus::InvalidInput => {
            GlsdcStatus::Diverged
        }
    }
}

/// The feedback configuration of `passes` passes in one `glsdc::solve_with_feedback`, the
/// first solve corrected from the initial pose when `correct_from_initial` (the online
/// calibration of section VI.B).
pub(crate) fn feedback_config<T: Real>(
    n: &NavTuning,
    passes: u8,
    correct_from_initial: bool,
) -> FeedbackConfig<T> {
    FeedbackConfig {
        passes,
        correct_from_initial,
        relaxation: T::of(n.feedback_relaxation),
        led: n.led_axis_target.map_or(LedAxis::TowardSensor, |a| {
            LedAxis::TargetFrame(convert3(&Vector3::from(a)))
        }),
        inverse: northstar_model::InverseOptions::default(),
    }
}

/// Post-fit residuals in raw units per sensor into `out` (cleared first), and their RMS
/// tangent error per sensor and the largest one, rad.
fn residuals<T: Real>(
    sol: &Solution<T>,
    meta: &[ObsMeta],
    out: &mut SensorResiduals,
) -> ([f32; MAX_SENSORS], f32) {
    out.iter_mut().for_each(Vec::clear);
    let mut rms = [0.0f32; MAX_SENSORS];
    let mut counts = [0u32; MAX_SENSORS];
    let mut max_res = 0.0f32;
    for r in &sol.residuals {
        let e = to_f32(nav_types::fpu_norm(&r.tangent_rad).widen());
        max_res = max_res.max(e);
        let s = usize::from(r.sensor);
        if let (Some(acc), Some(c)) = (rms.get_mut(s), counts.get_mut(s)) {
            *acc += e * e;
            *c += 1;
        }
        let (Some(raw_res), Some(m)) = (
            r.raw,
            meta.iter()
                .find(|m| m.sensor == r.sensor && m.beacon == r.beacon),
        ) else {
            continue;
        };
        if let Some(v) = out.get_mut(s) {
            let _ = v.push(power_cycle::Residual {
                frequency: m.frequency,
                dx_raw: raw_res[0].widen(),
                dy_raw: raw_res[1].widen(),
                sigma_x_raw: m.sigma_raw[0],
                sigma_y_raw: m.sigma_raw[1],
            });
        }
    }
    for (acc, c) in rms.iter_mut().zip(counts.iter()) {
        if *c > 0 {
            *acc = (*acc / *c as f32).fpu_sqrt();
        }
    }
    (rms, max_res)
}

/// What the filter did with a fix, and its NIS when it judged it.
fn fix_outcome(outcome: UpdateOutcome) -> (FixOutcome, f64) {
    match outcome {
        UpdateOutcome::Initialised => (FixOutcome::Initialised, 0.0),
        // Held in the initialisation window: GLSDC's fix, not yet the filter's (the health
        // monitor counts a converged GLSDC fix the filter did not judge as good).
        UpdateOutcome::Collected { .. } => (FixOutcome::NoFix, 0.0),
        UpdateOutcome::Accepted { nis } => (FixOutcome::Accepted, nis),
        UpdateOutcome::Rejected(nav_filter::Rejection::Gated { nis }) => {
            (FixOutcome::Rejected, nis)
        }
        UpdateOutcome::Rejected(_) => (FixOutcome::Rejected, 0.0),
    }
}

impl<T: Real> NavPipeline<T> {
    /// The pipeline for a geometry (validated in `f64`, narrowed here once to `T`); the
    /// filter starts on the first navigation cycle.
    pub fn new(cfg: &AppConfig, geometry: &Geometry) -> Result<Self, nav_filter::ConfigError> {
        Ok(Self {
            geometry: geometry.convert(),
            filter: NavFilter::new(cfg.filter, 0)?,
            filter_started: false,
            last_pose: None,
            solves: 0,
            fixes_used: 0,
            snapshot: NavSnapshot::default(),
            acquisition: Acquisition::new(),
            fusing_lines_of_sight: false,
        })
    }

    /// Brings the filter's clock up to `now` by whole steps: at most [`MAX_CATCHUP_STEPS`]
    /// of them; a filter further behind starts again at `now`.
    ///
    /// Never inlined: the propagation's temporaries (4.5 KB on the target) stay out of
    /// `App::navigation`'s frame, which is on the tick's deepest stack path (LLVM kept it
    /// out of line by itself while it inlined `NavFilter::new`).
    #[inline(never)]
    pub fn propagate_to(&mut self, cfg: &AppConfig, now: u64, gyro: Option<Vector3<T>>) {
        let step = cfg.filter.step_us.max(1);
        let behind = now.saturating_sub(self.filter.time_us()) / step;
        if !self.filter_started || behind > u64::from(MAX_CATCHUP_STEPS) {
            // Not started, or stalled: start the filter at the present rather than spin.
            if let Ok(f) = NavFilter::new(cfg.filter, now) {
                self.filter = f;
            }
            self.filter_started = true;
            return;
        }
        for _ in 0..behind {
            self.filter.propagate(gyro);
        }
    }

    /// The pose a warm-starting mode starts GLSDC from: the filter's prediction, or the
    /// last fix while the filter has none; `None` means a cold start (the acquisition).
    fn warm_pose(&self, warm_start: bool) -> Option<Pose<T>> {
        if !warm_start {
            return None;
        }
        let out = self.filter.output();
        if out.quality != Quality::Uninitialised {
            return Some(pose_from_filter(&out));
        }
        self.last_pose
    }

    /// One cycle: GLSDC on the observations (when a report is fresh), the filter update
    /// (when the mode feeds it).
    pub fn cycle(
        &mut self,
        cfg: &AppConfig,
        now: u64,
        obs: &Observations,
        raw: &[RawObservation<T>],
        mode: &health::ModeOutput,
        sensors: usize,
    ) -> NavCycle {
        let mut out = NavCycle {
            snapshot: NavSnapshot::default(),
            glsdc: GlsdcStatus::NotRun,
            filter: FilterStatus::default(),
            residuals: Default::default(),
            glsdc_message: None,
            glsdc_blocks: None,
            line_of_sight_started: None,
        };
        if obs.any_fresh {
            self.solve_and_fuse(cfg, now, obs, raw, mode, sensors, &mut out);
        }
        let f = self.filter.output();
        out.filter.state_finite = f.position_m.iter().all(|x| x.is_finite())
            && f.covariance_diagonal.iter().all(|x| x.is_finite());
        out
    }

    /// The cycle's GLSDC into `out`: warm from the prediction in Track and Coast (one solve,
    /// corrected from the prediction, and `warm_feedback_passes`, each at most
    /// `warm_max_iterations`), else the acquisition's
    /// cycle. Not inlined, so the solve's frames stack on the tick's apart
    /// (docs/performance.md).
    #[inline(never)]
    fn solve(
        &mut self,
        n: &NavTuning,
        tables: &[CalibrationTable],
        raw: &[RawObservation<T>],
        warm_start: bool,
        now: u64,
        out: &mut AcquisitionStep<T>,
    ) {
        let Some(initial) = self.warm_pose(warm_start) else {
            return self
                .acquisition
                .step(&self.geometry, tables, raw, n, now, out);
        };
        self.acquisition.reset();
        let solver = glsdc::SolverConfig {
            max_iterations: n.warm_max_iterations.min(n.solver.max_iterations),
            ..n.cycle_solver(n.max_linearisations_per_cycle)
        };
        // Into the caller's: the solution is the one copy in the cycle.
        glsdc::solve_with_feedback_into(
            &self.geometry,
            tables,
            raw,
            &initial,
            &solver,
            &feedback_config(n, n.warm_feedback_passes, n.feedback_passes > 0),
            &mut out.result,
        );
        out.solves = out.result.solves;
        out.linearisations = out.result.linearisations;
        out.passes = out.result.solves.saturating_sub(1);
        out.is_fix = out.result.solution.status.is_usable();
    }

    /// Not inlined: the cycle's solution lives in this frame, not in the app's navigation
    /// frame under everything else it calls.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)] // the cycle's inputs, each borrowed
    fn solve_and_fuse(
        &mut self,
        cfg: &AppConfig,
        now: u64,
        obs: &Observations,
        raw: &[RawObservation<T>],
        mode: &health::ModeOutput,
        sensors: usize,
        out: &mut NavCycle,
    ) {
        let tables = obs.tables.get(..sensors).unwrap_or(&[]);
        let mut step = AcquisitionStep::empty();
        self.solve(&cfg.nav, tables, raw, mode.use_warm_start, now, &mut step);
        let result = &step.result;
        let sol = &result.solution;
        let observations = index_u8(raw.len());
        out.snapshot = NavSnapshot {
            solved: true,
            glsdc: Some(sol.status),
            pose: None,
            observations,
            iterations: sol.iterations,
            solves: step.solves,
            linearisations: step.linearisations,
            cost: sol.cost.widen(),
            fix: FixOutcome::NoFix,
        };
        self.solves += 1;
        // A converged pose the acquisition has not refined yet is no fix attempt: the
        // health monitor sees GLSDC as not run (a failure is a failure at any pass).
        let refining = sol.status.is_usable() && !step.is_fix;
        out.glsdc = if refining {
            GlsdcStatus::NotRun
        } else {
            glsdc_status(sol.status)
        };
        let (rms, max_res) = residuals(sol, &obs.meta, &mut out.residuals);
        if step.is_fix {
            self.record_fix(sol, out);
        }
        if mode.feed_filter {
            let fix_time = obs
                .mean_arrival_us
                .unwrap_or(now)
                .min(self.filter.time_us());
            if self.fuses_lines_of_sight(cfg.nav.fusion, mode) {
                self.fuse_lines_of_sight(fix_time, &result.observations, out);
            } else if step.is_fix {
                self.fuse(fix_time, result, &cfg.nav.solver, out);
            }
        }
        out.snapshot.fix = out.filter.fix;
        let p = sol.pose;
        let msg = telemetry::GlsdcStatus {
            time_us: now,
            cost: to_f32(sol.cost.widen()),
            residual_rms: rms,
            max_residual: max_res,
            position_m: f32x3(&p.position_m),
            mrp: f32x3(p.attitude.vector()),
            iterations: sol.iterations,
            converged: u8::from(sol.status.is_usable()),
            measurements: observations,
            near_field_passes: step.passes,
        };
        out.glsdc_message = Some((msg, self.solves));
    }

    /// The covariance the filter weighs a fix with: GLSDC's `(HᵀR⁻¹H)⁻¹` evaluated at the
    /// filter's prediction once it has one (docs/filter.md, "Covariance at the prior"),
    /// the fix's own before that or when the prediction gives no usable linearisation.
    /// Not inlined: its linearisation is off the stack when the filter updates.
    #[inline(never)]
    fn fusion_covariance(&self, result: &FeedbackSolution<T>, solver: &SolverConfig) -> Matrix6<T> {
        let own = result.solution.covariance;
        let prior = self.filter.output();
        if prior.quality == Quality::Uninitialised {
            return own;
        }
        let at = pose_from_filter(&prior);
        // A warm solve started at this very prediction: its first linearisation is the
        // one `covariance_at` would compute (same observations, same pose, same bits).
        let reused = result
            .initial_linearisation
            .and_then(|lin| lin.covariance_at(&at, solver));
        reused
            .or_else(|| {
                glsdc::covariance_at(&self.geometry, &result.observations, &at, solver).ok()
            })
            .unwrap_or(own)
    }

    /// A usable fix: its covariance blocks for telemetry, and the last pose.
    fn record_fix(&mut self, sol: &Solution<T>, out: &mut NavCycle) {
        let mut b = [0f32; 12];
        let (pos, att) = b.split_at_mut(6);
        pos.copy_from_slice(&upper_triangle(&sol.covariance, 0));
        att.copy_from_slice(&upper_triangle(&sol.covariance, 3));
        out.glsdc_blocks = Some(b);
        out.snapshot.pose = Some(sol.pose.convert());
        self.last_pose = Some(sol.pose);
    }

    /// Whether this cycle's measurement is its lines of sight: in line-of-sight fusion, in
    /// a warm mode (the lines of sight were corrected at the prediction) with a filter that
    /// has a state. Otherwise a usable GLSDC fix is the measurement, and it initialises the
    /// filter (the cold acquisition, or a reset filter in Track).
    fn fuses_lines_of_sight(&self, fusion: Fusion, mode: &health::ModeOutput) -> bool {
        fusion == Fusion::LineOfSight
            && mode.use_warm_start
            && self.filter.output().quality != Quality::Uninitialised
    }

    /// The cycle's lines of sight, one after the other (independent measurements:
    /// sequential updates equal the batch update, Bierman 1977 ch. II), each behind the
    /// filter's 2-dof gate: at most `MAX_OBS` updates of 2x12 (docs/fsw-core.md "Bounded
    /// worst case"). Not inlined, like [`Self::fuse`]: its matrices are on the stack only
    /// while it runs.
    #[inline(never)]
    fn fuse_lines_of_sight(
        &mut self,
        time_us: u64,
        observations: &[Observation<T>],
        out: &mut NavCycle,
    ) {
        let mut tally = LineOfSightTally::default();
        for o in observations {
            if let Some(los) = line_of_sight_fix(&self.geometry, time_us, o) {
                tally.count(self.filter.update_line_of_sight(&los));
            }
        }
        let (fix, nis) = tally.outcome();
        out.filter.fix = fix;
        if fix.was_gated() {
            out.filter.nis = nis;
        }
        if fix.was_used() {
            self.fixes_used = self.fixes_used.saturating_add(1);
            if !self.fusing_lines_of_sight {
                out.line_of_sight_started = Some(tally.accepted);
            }
            self.fusing_lines_of_sight = true;
        }
    }

    /// The filter update with a usable fix. Not inlined: the filter update's matrices and
    /// `covariance_at`'s linearisation are on the stack only while it runs, not during the
    /// solve.
    #[inline(never)]
    fn fuse(
        &mut self,
        fix_time: u64,
        result: &FeedbackSolution<T>,
        solver: &SolverConfig,
        out: &mut NavCycle,
    ) {
        let sol = &result.solution;
        let fix = fix_for_filter(fix_time, &sol.pose, &self.fusion_covariance(result, solver));
        let (fix, nis) = self.update_filter(&fix);
        out.filter.fix = fix;
        if fix == FixOutcome::Initialised {
            self.fusing_lines_of_sight = false;
        }
        if fix.was_gated() {
            out.filter.nis = nis;
        }
        if fix.was_used() {
            self.fixes_used = self.fixes_used.saturating_add(1);
        }
    }

    /// The filter update with a fix, and what it did. Not inlined: the update's matrices
    /// are on the stack only while it runs, apart from `fusion_covariance`'s linearisation.
    #[inline(never)]
    fn update_filter(&mut self, fix: &PoseFix<T>) -> (FixOutcome, f64) {
        fix_outcome(self.filter.update(fix))
    }

    /// Records the cycle's snapshot (after the health step, as the tests read it).
    pub fn set_snapshot(&mut self, snapshot: NavSnapshot) {
        self.snapshot = snapshot;
    }

    /// What the last navigation cycle did.
    pub fn snapshot(&self) -> &NavSnapshot {
        &self.snapshot
    }

    /// Resets the filter (it initialises from the next fix).
    pub fn reset_filter(&mut self) {
        self.filter.reset();
        self.fixes_used = 0;
    }

    /// Resets the filter and forgets the last pose (a new calibration table).
    pub fn restart(&mut self) {
        self.reset_filter();
        self.last_pose = None;
        // The corrections were of the old table.
        self.acquisition.reset();
    }

    /// Where the acquisition's feedback iteration stands.
    pub fn acquisition(&self) -> &AcquisitionState<T> {
        self.acquisition.state()
    }

    /// The filter's current output.
    pub fn filter_output(&self) -> nav_filter::FilterOutput<T> {
        self.filter.output()
    }

    /// `NavSolution`.
    pub fn nav_message(&self, now: u64, mode: interface::Mode) -> telemetry::NavSolution {
        let out = self.filter.output();
        let q = out.attitude;
        let mut cov = [0f32; 12];
        for (c, v) in cov.iter_mut().zip(out.covariance_diagonal.iter()) {
            *c = to_f32(v.widen());
        }
        let quality = match out.quality {
            Quality::Uninitialised => interface::Quality::Invalid,
            Quality::Coasting => interface::Quality::Coasting,
            Quality::Converging => interface::Quality::Degraded,
            Quality::Good => interface::Quality::Nominal,
        };
        telemetry::NavSolution {
            time_us: now,
            position_m: f32x3(&out.position_m),
            velocity_mps: f32x3(&out.velocity_m_s),
            attitude_q: [
                to_f32(q.q0.widen()),
                to_f32(q.qv.x.widen()),
                to_f32(q.qv.y.widen()),
                to_f32(q.qv.z.widen()),
            ],
            rate_radps: f32x3(&out.rate_wrt_chaser_rad_s),
            cov_diag: cov,
            time_since_fix_s: out
                .time_since_fix_us
                .map_or(f32::INFINITY, |t| t as f32 * 1e-6)
                .min(f32::MAX),
            mode: mode.code(),
            quality: quality.code(),
            fixes_used: self.fixes_used,
        }
    }

    /// `NavCovariance` of this cycle.
    pub fn covariance_message(&self, now: u64, cycle: &NavCycle) -> telemetry::NavCovariance {
        let mut filter_blocks = [0f32; 24];
        if let Some(p) = self.filter.covariance() {
            for (k, chunk) in filter_blocks.chunks_mut(6).enumerate() {
                chunk.copy_from_slice(&upper_triangle(p, 3 * k));
            }
        }
        telemetry::NavCovariance {
            time_us: now,
            filter_blocks,
            glsdc_blocks: cycle.glsdc_blocks.unwrap_or([0.0; 12]),
            nis: to_f32(cycle.filter.nis),
            fix_outcome: cycle.filter.fix.code(),
            glsdc_valid: u8::from(cycle.glsdc_blocks.is_some()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::SensorManager;
    use nav_types::Quaternion;

    #[test]
    fn catch_up_is_bounded_and_a_longer_stall_restarts_the_filter() {
        let mut cfg = AppConfig::case_study();
        // One fix starts the filter here (no initialisation window).
        cfg.filter.init_window_fixes = 1;
        let sensors = SensorManager::new(&cfg, &[]).unwrap();
        let geometry = crate::app::geometry(&cfg, &sensors).unwrap();
        let mut nav = NavPipeline::<f64>::new(&cfg, &geometry).unwrap();
        let step = cfg.filter.step_us;
        nav.propagate_to(&cfg, 0, None);
        let fix = PoseFix {
            time_us: 0,
            position_m: Vector3::new(0.0, 0.0, 0.254),
            attitude: Quaternion::identity(),
            covariance: Matrix6::identity() * 1e-4,
        };
        assert_eq!(nav.filter.update(&fix), UpdateOutcome::Initialised);
        // Behind by the most steps one cycle propagates: caught up, the state kept.
        let t1 = u64::from(MAX_CATCHUP_STEPS) * step;
        nav.propagate_to(&cfg, t1, None);
        let out = nav.filter_output();
        assert_eq!(out.time_us, t1);
        assert_ne!(out.quality, Quality::Uninitialised);
        // One step more: stalled, the filter starts again at the present.
        let t2 = t1 + (u64::from(MAX_CATCHUP_STEPS) + 1) * step;
        nav.propagate_to(&cfg, t2, None);
        let out = nav.filter_output();
        assert_eq!(out.time_us, t2);
        assert_eq!(out.quality, Quality::Uninitialised);
    }
}

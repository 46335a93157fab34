//! Predictive redundancy resolution for tracking: look ahead along the extrapolated target path
//! and move the arm along its self-motion, in time, to where the feasible set continues.
//!
//! A 7-DoF arm following a hand pose has a one-dimensional self-motion (the elbow swivel), and
//! with joint limits the feasible part of it is a set of arcs that move, split and vanish as the
//! hand moves. A tracker that only looks at the present sits somewhere on its arc and learns
//! that the arc is vanishing when it is gone; the nearest exact solution is then often a radian
//! or more away, which takes many steps at the jump limit. [`Lookahead`] extrapolates the target
//! from its recent samples, simulates the tracker along the predicted path ("shadow" run), and
//! when that run dies it walks the current arc in both directions, simulates from each point,
//! and pulls the arm (in the null space, within the jump limit, never flipping) towards the
//! nearest point from which the shadow run survives longest.
//!
//! Pure: no clock (the stopwatch is injected, shadow runs are bounded by iteration caps), no
//! allocation after construction.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::{NullSpace, Posture, StepLimits, TrackingSolver};
use crate::ik::model::{Jacobian, JointVector};
use crate::ik::solver::{
    Budget, Candidates, Descent, DescentEnd, IkError, NoClock, SolveReport, Stage, Stopwatch,
    Target, check_target, ones,
};

/// Longest look-ahead horizon, in samples.
pub const MAX_HORIZON: usize = 128;

/// Samples kept to extrapolate the target (the fit uses the newest, the one `SPAN / 2` back and
/// the one `SPAN` back).
const SPAN: usize = 10;

/// A pause between samples longer than this (seconds) restarts the history.
const MAX_GAP_S: f64 = 0.25;

/// Configuration of [`Lookahead`].
#[derive(Debug, Clone, PartialEq)]
pub struct LookaheadConfig {
    /// Samples simulated ahead (at the recent sample interval); default 40, at most
    /// [`MAX_HORIZON`]; 0 disables the look-ahead.
    pub horizon_steps: usize,
    /// A shadow run every this many samples; default 5.
    pub check_every: u32,
    /// Spacing of the candidate points along the self-motion (max-norm, radians); default 0.1.
    pub arc_step: f64,
    /// Candidate points walked in each direction of the self-motion; default 10.
    pub arc_candidates: usize,
    /// Weight of the pull towards the chosen candidate while moving there; default 10.
    pub detour_weight: f64,
    /// Largest null-space motion per sample while moving there; default 0.08.
    pub detour_step: f64,
    /// Iteration cap of each simulated step; default 40.
    pub shadow_iterations: u32,
    /// Fraction of the solver's time budget the look-ahead may use per sample; default 0.8.
    pub budget_fraction: f64,
}

impl Default for LookaheadConfig {
    fn default() -> Self {
        LookaheadConfig {
            horizon_steps: 40,
            check_every: 5,
            arc_step: 0.1,
            arc_candidates: 10,
            detour_weight: 10.0,
            detour_step: 0.08,
            shadow_iterations: 40,
            budget_fraction: 0.8,
        }
    }
}

impl LookaheadConfig {
    fn validate(&self) -> Result<(), IkError> {
        if self.horizon_steps > MAX_HORIZON {
            return Err(IkError::InvalidConfig("horizon_steps exceeds MAX_HORIZON"));
        }
        let positive = |value: f64| value.is_finite() && value > 0.0;
        if !(positive(self.arc_step)
            && positive(self.detour_weight)
            && positive(self.detour_step)
            && positive(self.budget_fraction))
            || self.check_every == 0
            || self.shadow_iterations == 0
        {
            return Err(IkError::InvalidConfig(
                "look-ahead steps, weights, budget and intervals must be positive",
            ));
        }
        Ok(())
    }
}

/// What the look-ahead has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LookaheadStats {
    /// Shadow runs from the current state.
    pub checks: u64,
    /// Checks whose shadow run died, so the self-motion was explored.
    pub explorations: u64,
    /// Explorations that found a better point and started a move there.
    pub detours: u64,
}

/// Stateful look-ahead tracker around a [`TrackingSolver`]: one per arm, fed every target.
#[derive(Debug, Clone)]
pub struct Lookahead {
    config: LookaheadConfig,
    history: [(Isometry3<f64>, f64); SPAN + 1],
    len: usize,
    newest: usize,
    since_check: u32,
    detour: Option<JointVector>,
    detour_weights: JointVector,
    predicted: [Isometry3<f64>; MAX_HORIZON],
    stats: LookaheadStats,
}

impl Lookahead {
    /// A look-ahead tracker for chains of `dof` joints.
    pub fn new(dof: usize, config: LookaheadConfig) -> Result<Lookahead, IkError> {
        config.validate()?;
        let mut detour_weights = JointVector::zeros();
        for joint_idx in 0..dof.min(detour_weights.len()) {
            detour_weights[joint_idx] = config.detour_weight;
        }
        Ok(Lookahead {
            config,
            history: [(Isometry3::identity(), 0.0); SPAN + 1],
            len: 0,
            newest: 0,
            since_check: 0,
            detour: None,
            detour_weights,
            predicted: [Isometry3::identity(); MAX_HORIZON],
            stats: LookaheadStats::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LookaheadConfig {
        &self.config
    }

    /// What it has done so far.
    pub fn stats(&self) -> LookaheadStats {
        self.stats
    }

    /// Forgets the target history and any move in progress (after a pause or a reset).
    pub fn reset(&mut self) {
        self.len = 0;
        self.since_check = 0;
        self.detour = None;
    }

    /// One tracking step: like [`TrackingSolver::solve`] for `target` sampled at `time_s`
    /// (seconds, any origin, increasing), with the posture steered by the look-ahead along the
    /// target path extrapolated from the recent samples.
    pub fn track(
        &mut self,
        solver: &mut TrackingSolver,
        target: &Isometry3<f64>,
        time_s: f64,
        current: &[f64],
        out: &mut [f64],
        stopwatch: &dyn Stopwatch,
    ) -> Result<SolveReport, IkError> {
        self.track_inner(solver, target, time_s, None, current, out, stopwatch)
    }

    /// Like [`Lookahead::track`] when the coming targets are known (replaying a recording,
    /// following a planned path): `preview` holds the next targets, one per sample, and
    /// replaces the extrapolation (at most [`LookaheadConfig::horizon_steps`] are used).
    #[expect(
        clippy::too_many_arguments,
        reason = "track's arguments plus the preview"
    )]
    pub fn track_with_preview(
        &mut self,
        solver: &mut TrackingSolver,
        target: &Isometry3<f64>,
        time_s: f64,
        preview: &[Isometry3<f64>],
        current: &[f64],
        out: &mut [f64],
        stopwatch: &dyn Stopwatch,
    ) -> Result<SolveReport, IkError> {
        for pose in preview {
            check_target(pose)?;
        }
        self.track_inner(
            solver,
            target,
            time_s,
            Some(preview),
            current,
            out,
            stopwatch,
        )
    }

    #[expect(clippy::too_many_arguments, reason = "the union of both entry points")]
    fn track_inner(
        &mut self,
        solver: &mut TrackingSolver,
        target: &Isometry3<f64>,
        time_s: f64,
        preview: Option<&[Isometry3<f64>]>,
        current: &[f64],
        out: &mut [f64],
        stopwatch: &dyn Stopwatch,
    ) -> Result<SolveReport, IkError> {
        check_target(target)?;
        let start_us = stopwatch.elapsed_us();
        self.remember(target, time_s);
        if solver.point_goal().is_some() {
            // The operator's elbow steers the self-motion: no detours against it (measured:
            // with the true elbow, detours cost 0.1–0.3 % of the steps).
            self.detour = None;
        }
        let detour_posture = self.detour.as_ref().map(|goal| Posture {
            preferred: goal,
            weights: &self.detour_weights,
            max_step: self.config.detour_step,
            point_goal: None,
        });
        let (result, report) =
            solver.solve_with(target, current, out, detour_posture.as_ref(), stopwatch)?;
        if report.stage != Stage::Tight {
            // Lost exact tracking: the recovery inside the step is in charge.
            self.detour = None;
            self.since_check = 0;
        } else {
            self.since_check += 1;
            if let Some(goal) = &self.detour {
                let remaining = (0..solver.chain().dof())
                    .map(|joint_idx| (goal[joint_idx] - result[joint_idx]).abs())
                    .fold(0.0, f64::max);
                if remaining < 0.5 * self.config.arc_step {
                    self.detour = None;
                }
            }
            if self.since_check >= self.config.check_every && solver.point_goal().is_none() {
                self.since_check = 0;
                let deadline_us =
                    start_us + self.config.budget_fraction * solver.config().solver.budget_us;
                self.plan(solver, target, &result, stopwatch, deadline_us, preview);
            }
        }
        Ok(report)
    }

    fn remember(&mut self, target: &Isometry3<f64>, time_s: f64) {
        let newest_time = self.history[self.newest].1;
        let resume = self.len > 0 && !(time_s > newest_time && time_s - newest_time <= MAX_GAP_S);
        if !time_s.is_finite() || resume {
            // A gap, a reset clock or a new operator: the old samples say nothing.
            self.len = 0;
            self.detour = None;
        }
        self.newest = (self.newest + 1) % self.history.len();
        self.history[self.newest] = (*target, time_s);
        self.len = (self.len + 1).min(self.history.len());
    }

    fn back(&self, samples: usize) -> &(Isometry3<f64>, f64) {
        let len = self.history.len();
        &self.history[(self.newest + len - samples) % len]
    }

    /// Extrapolates the target `horizon` samples ahead (a quadratic through three samples,
    /// `SPAN / 2` apart, for position and for the rotation vector). False without enough history.
    fn predict(&mut self, horizon: usize) -> bool {
        if self.len < SPAN + 1 {
            return false;
        }
        let (pose2, t2) = *self.back(0);
        let (pose1, t1) = *self.back(SPAN / 2);
        let (pose0, t0) = *self.back(SPAN);
        let sample_dt = (t2 - t0) / SPAN as f64;
        if !(sample_dt.is_finite() && sample_dt > 0.0 && t1 > t0 && t2 > t1) {
            return false;
        }
        let p0 = pose0.translation.vector;
        let p1 = pose1.translation.vector;
        let p2 = pose2.translation.vector;
        let velocity = (p2 - p1) / (t2 - t1);
        let curvature = (velocity - (p1 - p0) / (t1 - t0)) / (t2 - t0);
        let r0 = pose0.rotation;
        let r1 = pose1.rotation;
        let r2 = pose2.rotation;
        let angular = (r2 * r1.inverse()).scaled_axis() / (t2 - t1);
        let angular_curvature =
            (angular - (r1 * r0.inverse()).scaled_axis() / (t1 - t0)) / (t2 - t0);
        for (step_idx, predicted) in self.predicted[..horizon].iter_mut().enumerate() {
            let tau = (step_idx + 1) as f64 * sample_dt;
            let quadratic = tau * (tau + t2 - t1);
            let position: Vector3<f64> = p2 + velocity * tau + curvature * quadratic;
            let rotation_vector = angular * tau + angular_curvature * quadratic;
            *predicted = Isometry3::from_parts(
                Translation3::from(position),
                UnitQuaternion::from_scaled_axis(rotation_vector) * r2,
            );
            if check_target(predicted).is_err() {
                // Degenerate sample times: no prediction rather than a wild one.
                return false;
            }
        }
        true
    }

    /// Samples for which the plain tracker, started at `start`, stays exact along the
    /// prediction; None when the deadline passed first (the answer would be a guess).
    fn survival(
        &self,
        solver: &TrackingSolver,
        start: &JointVector,
        horizon: usize,
        stopwatch: &dyn Stopwatch,
        deadline_us: f64,
    ) -> Option<usize> {
        let limits = StepLimits {
            max_iterations: self.config.shadow_iterations,
            local_restarts: 0,
            recovery_attempts: 0,
            best_effort: false,
        };
        let posture = solver.default_posture();
        let mut q = *start;
        for (step_idx, predicted) in self.predicted[..horizon].iter().enumerate() {
            if stopwatch.elapsed_us() >= deadline_us {
                return None;
            }
            let (next, report, _) = solver.step(predicted, &q, &posture, &limits, None, &NoClock);
            if report.stage != Stage::Tight {
                return Some(step_idx);
            }
            q = next;
        }
        Some(horizon)
    }

    fn plan(
        &mut self,
        solver: &TrackingSolver,
        target: &Isometry3<f64>,
        current: &JointVector,
        stopwatch: &dyn Stopwatch,
        deadline_us: f64,
        preview: Option<&[Isometry3<f64>]>,
    ) {
        if solver.chain().dof() <= 6 {
            return; // no self-motion to steer
        }
        let horizon = self.config.horizon_steps;
        let horizon = match preview {
            Some(poses) => {
                let known = poses.len().min(horizon);
                self.predicted[..known].copy_from_slice(&poses[..known]);
                known
            }
            None if self.predict(horizon) => horizon,
            None => 0,
        };
        if horizon == 0 {
            return;
        }
        self.stats.checks += 1;
        let Some(here) = self.survival(solver, current, horizon, stopwatch, deadline_us) else {
            return;
        };
        if here == horizon {
            self.detour = None;
            return;
        }
        self.stats.explorations += 1;
        let target = Target::new(target);
        let mut best: Option<JointVector> = None;
        let mut best_survival = here;
        // Nearest first: alternate directions, one arc step further each round.
        let mut walkers = [(*current, None::<JointVector>, true); 2];
        for _ in 0..self.config.arc_candidates {
            for (direction_idx, walker) in walkers.iter_mut().enumerate() {
                if !walker.2 || stopwatch.elapsed_us() >= deadline_us {
                    walker.2 = false;
                    continue;
                }
                let sign = if direction_idx == 0 { 1.0 } else { -1.0 };
                match self.walk(solver, &target, &walker.0, walker.1.as_ref(), sign) {
                    Some((next, direction)) => {
                        walker.0 = next;
                        walker.1 = Some(direction);
                        let Some(survived) =
                            self.survival(solver, &next, horizon, stopwatch, deadline_us)
                        else {
                            walker.2 = false;
                            continue;
                        };
                        if survived > best_survival {
                            best_survival = survived;
                            best = Some(next);
                        }
                    }
                    None => walker.2 = false,
                }
            }
            if best_survival == horizon {
                break;
            }
        }
        match best {
            Some(goal) => {
                self.stats.detours += 1;
                self.detour = Some(goal);
            }
            None => self.detour = None,
        }
    }

    /// One step of `arc_step` along the self-motion from the exact solution `q`, continuing
    /// `previous` (or in the direction `sign` when starting), corrected back onto the target.
    fn walk(
        &self,
        solver: &TrackingSolver,
        target: &Target,
        q: &JointVector,
        previous: Option<&JointVector>,
        sign: f64,
    ) -> Option<(JointVector, JointVector)> {
        let chain = solver.chain();
        let n_joints = chain.dof();
        let mut jacobian = Jacobian::zeros();
        chain.fk_jacobian_frame(q, &mut jacobian);
        let null_space = NullSpace::new(&jacobian, |columns| *columns)?;
        let project = |vector: &JointVector| null_space.project(vector);
        let direction = match previous {
            Some(previous) => project(previous),
            None => {
                // The null-space image of the unit vector it keeps most of.
                let mut best = JointVector::zeros();
                for joint_idx in 0..n_joints {
                    let mut unit = JointVector::zeros();
                    unit[joint_idx] = 1.0;
                    let image = project(&unit);
                    if image.norm() > best.norm() {
                        best = image;
                    }
                }
                best * sign
            }
        };
        let largest = direction.amax();
        if !(largest.is_finite() && largest > 1e-9) {
            return None;
        }
        let direction = direction / largest;
        let next = *q + direction * self.config.arc_step;
        let inside = (0..n_joints).all(|joint_idx| {
            chain.limits()[joint_idx].lower <= next[joint_idx]
                && next[joint_idx] <= chain.limits()[joint_idx].upper
        });
        if !inside {
            return None;
        }
        exact_near(
            solver,
            target,
            &next,
            self.config.arc_step,
            self.config.shadow_iterations,
        )
        .map(|next| (next, direction))
    }
}

/// The exact (tight) solution of `target` found by a descent from `q` inside
/// `limits ∩ [q − radius, q + radius]`, if there is one.
fn exact_near(
    solver: &TrackingSolver,
    target: &Target,
    q: &JointVector,
    radius: f64,
    max_iterations: u32,
) -> Option<JointVector> {
    let chain = solver.chain();
    let n_joints = chain.dof();
    let mut lower = JointVector::zeros();
    let mut upper = JointVector::zeros();
    let mut next = *q;
    for joint_idx in 0..n_joints {
        lower[joint_idx] = chain.lower()[joint_idx].max(q[joint_idx] - radius);
        upper[joint_idx] = chain.upper()[joint_idx].min(q[joint_idx] + radius);
        next[joint_idx] = next[joint_idx].max(lower[joint_idx]).min(upper[joint_idx]);
    }
    let descent = Descent {
        chain,
        target,
        lower: &lower,
        upper: &upper,
        tight: solver.config().solver.tight.as_vector(),
        loose: solver.config().solver.loose.as_vector(),
        patience: 6,
        max_local_iterations: max_iterations,
        weights: ones(n_joints),
    };
    let mut budget = Budget {
        stopwatch: &NoClock,
        start_us: 0.0,
        budget_us: f64::INFINITY,
        iterations: 0,
        max_iterations,
        min_iterations: 0,
        timed_out: false,
    };
    let error = target.error(&chain.fk_frame(&next));
    let mut candidates = Candidates {
        loose: None,
        best: (next, error),
    };
    match descent.run(&mut next, &mut budget, &mut candidates) {
        DescentEnd::Converged => Some(next),
        DescentEnd::Stalled | DescentEnd::OutOfBudget => None,
    }
}

#[cfg(test)]
mod tests;

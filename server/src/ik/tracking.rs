//! Tracking IK for teleoperation: seeded with the current joint state, every joint kept within a
//! per-step jump limit, redundancy resolved by null-space posture control, and never a flip.
//!
//! Each solve works inside the box `limits ∩ [current − jump, current + jump]`, so no returned
//! value can jump further than the limit, whatever happens. Before the Levenberg–Marquardt
//! descent, one null-space step moves the arm along its self-motion towards a preferred posture
//! and away from the joint limits (a barrier potential), which keeps the 7th DoF in the middle
//! of its feasible range instead of drifting into a wrist limit. When the target is not reachable
//! within the box, the best configuration inside it is returned and flagged.

use nalgebra::{Isometry3, Matrix6, Vector3};

use super::collision::ArmCollision;
use super::model::{Chain, Jacobian, JointVector};
use super::solver::{
    Budget, Candidates, Descent, DescentEnd, IkError, PoseError, Rng, SolveReport, SolverConfig,
    Stage, Stopwatch, Target, check_target, prepare_seed,
};

/// Configuration of the tracking solver.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingConfig {
    /// Tolerances, budget, iteration cap and restart seed (as for the one-shot solver).
    pub solver: SolverConfig,
    /// Largest change of any joint in one solve (radians or metres); default 0.1.
    pub max_jump: f64,
    /// Gain of the null-space posture step; default 0.5.
    pub posture_gain: f64,
    /// Largest null-space posture motion of any joint per solve; default 0.05.
    pub max_posture_step: f64,
    /// Weight of the joint-limit barrier `Σ 1/(1−u²) − 1`, with `u` the position in the range
    /// mapped to [−1, 1]; default 1.
    pub limit_weight: f64,
    /// Per-joint weights of the pull towards the preferred posture (range-normalised squared
    /// distance); `None` means 0.1 for every joint.
    pub posture_weights: Option<Vec<f64>>,
    /// The preferred ("comfortable") posture; `None` means the middle of the limits.
    /// The runtime may replace it per step with [`TrackingSolver::set_preferred_posture`], for
    /// example from the operator's elbow.
    pub preferred_posture: Option<Vec<f64>>,
    /// Random restarts inside the jump box before giving up on a step; default 2.
    pub local_restarts: u32,
    /// Weighted-least-norm slowdown of joints moving towards a nearby limit: such a joint's
    /// step weight is `1 / (1 + limit_slowdown · |∂barrier/∂u|)`; default 1.
    pub limit_slowdown: f64,
    /// Recovery: when the target is out of reach inside the jump box, search globally (this many
    /// descents) for the solution nearest the current state and step towards it at the jump
    /// limit, so the arm regains exact tracking after the feasible self-motion set it was in has
    /// vanished; 0 disables it (then the output is the best configuration inside the box).
    pub recovery_attempts: u32,
    /// Recovery ranks the solutions it finds by max-norm distance from the current state minus
    /// this weight times their normalised limit margin (0 on a limit, 1 mid-range), so it
    /// prefers a solution with room to the limits to one that is marginally nearer; default 0.5.
    pub recovery_margin_weight: f64,
    /// When no exact solution is within reach of the step (typically a hand orientation beyond
    /// the wrist's range), the best effort minimises `‖Δp‖² + (w·‖Δθ‖)²` with this `w` in metres
    /// per radian, so the hand goes where the operator's hand is and the orientation gives way:
    /// default 0.05 (a 10° orientation error weighs like 9 mm). 1 is the plain pose error.
    pub best_effort_orientation_m_per_rad: f64,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        TrackingConfig {
            solver: SolverConfig::default(),
            max_jump: 0.1,
            posture_gain: 0.5,
            max_posture_step: 0.05,
            limit_weight: 1.0,
            posture_weights: None,
            preferred_posture: None,
            local_restarts: 2,
            limit_slowdown: 1.0,
            recovery_attempts: 24,
            recovery_margin_weight: 0.5,
            best_effort_orientation_m_per_rad: 0.05,
        }
    }
}

/// The posture objective of a step: pull towards `preferred` with per-joint `weights`, plus the
/// limit barrier, moving at most `max_step` per joint along the self-motion.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Posture<'a> {
    pub(crate) preferred: &'a JointVector,
    pub(crate) weights: &'a JointVector,
    pub(crate) max_step: f64,
    /// Replaces the pull towards `preferred` when set (the barrier stays).
    pub(crate) point_goal: Option<&'a PointGoal>,
}

/// A point of the arm that the self-motion should bring close to a goal, in the chain's base
/// frame: for a 7-DoF arm, the operator's elbow for the robot's elbow joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointGoal {
    /// The movable joint (chain index) whose origin is the point, for example the elbow joint.
    pub joint: usize,
    /// Where that point should be (metres, base frame).
    pub point: Vector3<f64>,
}

/// `values` on the first `n_joints` entries and 1 on the padding (safe to divide by).
fn padded(values: &JointVector, n_joints: usize) -> JointVector {
    let mut out = super::solver::ones(super::model::MAX_DOF);
    out.rows_mut(0, n_joints)
        .copy_from(&values.rows(0, n_joints));
    out
}

/// Posture-cost Hessians (joint space, padded).
type PostureMatrix = nalgebra::SMatrix<f64, { super::model::MAX_DOF }, { super::model::MAX_DOF }>;

/// Iteration cap of the position-first best effort.
const BEST_EFFORT_ITERATIONS: u32 = 30;

/// A remembered migration goal is continued when one descent to the new target moves it at most
/// this far (max-norm, radians): the hand moves about a centimetre per sample, its solution a
/// few hundredths of a radian.
const MIGRATION_MAX_SHIFT: f64 = 0.25;
/// Descents (near the current state and uniform, alternately) that look for a solution nearer
/// than the continued goal, instead of [`TrackingConfig::recovery_attempts`].
const MIGRATION_ATTEMPTS: u32 = 4;

/// The exact solution a recovery is migrating to, kept between steps so that the next step
/// continues it with one descent instead of a new global search.
#[derive(Debug, Clone, Copy)]
struct Migration {
    /// The solution found for the previous target.
    goal: JointVector,
    /// The previous step's output: the goal is used only by a step that starts within the jump
    /// limit of it (the next sample of the same motion).
    from: JointVector,
}

/// Smallest curvature a joint gets in the posture metric.
const CURVATURE_FLOOR: f64 = 0.01;
/// Weight of the point goal's cost `w · ‖goal − p‖² / s²` ...
const POINT_GOAL_WEIGHT: f64 = 1.0;
/// ... and its length scale `s` (m): the goal outweighs the limit barrier (whose curvature is
/// about 1 mid-range, more for the narrow wrist ranges) until a joint nears its limit.
const POINT_GOAL_SCALE_M: f64 = 0.01;

/// Projection onto the null space of a task Jacobian in a metric `M`:
/// `v ↦ v − M Jᵀ (J M Jᵀ)⁻¹ J v` (no allocation).
pub(crate) struct NullSpace<'a> {
    jacobian: &'a Jacobian,
    metric_jt: nalgebra::SMatrix<f64, { super::model::MAX_DOF }, 6>,
    normal: nalgebra::Cholesky<f64, nalgebra::Const<6>>,
}

impl<'a> NullSpace<'a> {
    /// `metric` applies `M` to the columns of `Jᵀ`; None if `J M Jᵀ` is singular.
    pub(crate) fn new(
        jacobian: &'a Jacobian,
        metric: impl Fn(
            &nalgebra::SMatrix<f64, { super::model::MAX_DOF }, 6>,
        ) -> nalgebra::SMatrix<f64, { super::model::MAX_DOF }, 6>,
    ) -> Option<NullSpace<'a>> {
        let metric_jt = metric(&jacobian.transpose());
        let normal = jacobian * metric_jt + Matrix6::<f64>::identity() * 1e-9;
        Some(NullSpace {
            jacobian,
            metric_jt,
            normal: normal.cholesky()?,
        })
    }

    /// The projection of `vector`.
    pub(crate) fn project(&self, vector: &JointVector) -> JointVector {
        vector - self.metric_jt * self.normal.solve(&(self.jacobian * vector))
    }
}

/// How hard one step may try.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepLimits {
    pub(crate) max_iterations: u32,
    pub(crate) local_restarts: u32,
    pub(crate) recovery_attempts: u32,
    /// Run the position-first best effort when no exact solution is found (off in the
    /// look-ahead's shadow runs, which only ask whether the tight stage holds).
    pub(crate) best_effort: bool,
}

impl StepLimits {
    fn of(config: &TrackingConfig) -> StepLimits {
        StepLimits {
            max_iterations: config.solver.max_iterations,
            local_restarts: config.local_restarts,
            recovery_attempts: config.recovery_attempts,
            best_effort: true,
        }
    }
}

/// The jump-limited tracking solver for one chain.
#[derive(Debug, Clone)]
pub struct TrackingSolver {
    chain: Chain,
    config: TrackingConfig,
    weights: JointVector,
    preferred: JointVector,
    point_goal: Option<PointGoal>,
    collision: Option<ArmCollision>,
    migration: Option<Migration>,
}

fn per_joint(
    chain: &Chain,
    values: &Option<Vec<f64>>,
    default: JointVector,
) -> Result<JointVector, IkError> {
    match values {
        None => Ok(default),
        Some(values) => chain.joint_vector(values).map_err(IkError::Seed),
    }
}

impl TrackingSolver {
    /// A tracking solver for `chain`.
    pub fn new(chain: Chain, config: TrackingConfig) -> Result<TrackingSolver, IkError> {
        config.solver.validate()?;
        let positive = |value: f64| value.is_finite() && value > 0.0;
        let non_negative = |value: f64| value.is_finite() && value >= 0.0;
        if !positive(config.max_jump) {
            return Err(IkError::InvalidConfig(
                "max_jump must be finite and positive",
            ));
        }
        let gains = [
            config.posture_gain,
            config.max_posture_step,
            config.limit_weight,
            config.limit_slowdown,
            config.recovery_margin_weight,
        ];
        if !gains.iter().all(|gain| non_negative(*gain)) {
            return Err(IkError::InvalidConfig(
                "posture gains must be finite and non-negative",
            ));
        }
        if !non_negative(config.best_effort_orientation_m_per_rad) {
            return Err(IkError::InvalidConfig(
                "best_effort_orientation_m_per_rad must be finite and non-negative",
            ));
        }
        let mut default_weights = JointVector::zeros();
        for joint_idx in 0..chain.dof() {
            default_weights[joint_idx] = 0.1;
        }
        let weights = per_joint(&chain, &config.posture_weights, default_weights)?;
        if weights.iter().any(|weight| *weight < 0.0) {
            return Err(IkError::InvalidConfig(
                "posture weights must be non-negative",
            ));
        }
        let preferred = per_joint(&chain, &config.preferred_posture, chain.mid_limits())?;
        Ok(TrackingSolver {
            chain,
            config,
            weights,
            preferred,
            point_goal: None,
            collision: None,
            migration: None,
        })
    }

    /// The chain being solved.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The configuration.
    pub fn config(&self) -> &TrackingConfig {
        &self.config
    }

    /// Replaces the preferred posture (no allocation; for operator-derived elbow postures).
    pub fn set_preferred_posture(&mut self, posture: &[f64]) -> Result<(), IkError> {
        self.preferred = self.chain.joint_vector(posture).map_err(IkError::Seed)?;
        Ok(())
    }

    /// Gradient and curvature (the diagonal Hessian) of the separable posture cost: the limit
    /// barrier plus the pull towards the preferred posture, joint by joint.
    fn posture_derivatives(
        &self,
        q: &JointVector,
        posture: &Posture,
    ) -> (JointVector, JointVector) {
        let mut gradient = JointVector::zeros();
        let mut curvature = JointVector::zeros();
        for (joint_idx, limits) in self.chain.limits().iter().enumerate() {
            let weight = posture.weights[joint_idx];
            let offset = q[joint_idx] - posture.preferred[joint_idx];
            if !limits.is_bounded() {
                gradient[joint_idx] = 2.0 * weight * offset;
                curvature[joint_idx] = 2.0 * weight;
                continue;
            }
            let half_range = 0.5 * (limits.upper - limits.lower);
            if half_range <= 0.0 {
                continue;
            }
            let mid = 0.5 * (limits.upper + limits.lower);
            let u = ((q[joint_idx] - mid) / half_range).clamp(-0.999, 0.999);
            let room = 1.0 - u * u;
            let limit_weight = self.config.limit_weight;
            gradient[joint_idx] = (limit_weight * 2.0 * u / (room * room) * half_range
                + 2.0 * weight * offset)
                / (half_range * half_range);
            curvature[joint_idx] = (limit_weight * (2.0 + 6.0 * u * u) / (room * room * room)
                + 2.0 * weight)
                / (half_range * half_range);
        }
        (gradient, curvature)
    }

    /// Weighted-least-norm weights at `q`: joints whose plain step `step` heads towards a
    /// nearby limit are slowed down, so the other joints take over the motion.
    fn step_weights(&self, q: &JointVector, step: &JointVector) -> JointVector {
        let mut weights = super::solver::ones(self.chain.dof());
        for (joint_idx, limits) in self.chain.limits().iter().enumerate() {
            if !limits.is_bounded() {
                continue;
            }
            let half_range = 0.5 * (limits.upper - limits.lower);
            if half_range <= 0.0 {
                continue;
            }
            let u = ((q[joint_idx] - 0.5 * (limits.upper + limits.lower)) / half_range)
                .clamp(-0.999, 0.999);
            if u * step[joint_idx] > 0.0 {
                let slope = 2.0 * u.abs() / ((1.0 - u * u) * (1.0 - u * u));
                weights[joint_idx] = 1.0 / (1.0 + self.config.limit_slowdown * slope);
            }
        }
        weights
    }

    /// One null-space posture step from `q`, clamped into the box.
    fn posture_step(
        &self,
        q: &JointVector,
        lower: &JointVector,
        upper: &JointVector,
        posture: &Posture,
    ) -> JointVector {
        let n_joints = self.chain.dof();
        let mut jacobian = Jacobian::zeros();
        self.chain.fk_jacobian_frame(q, &mut jacobian);
        let (mut gradient, mut curvature) = self.posture_derivatives(q, posture);
        for joint_idx in 0..n_joints {
            // Floored, so a joint the cost does not care about still takes part.
            curvature[joint_idx] = curvature[joint_idx].max(CURVATURE_FLOOR);
        }
        // The Newton step of the posture cost restricted to motions that leave the hand where
        // it is: step = d − H⁻¹Jᵀ(J H⁻¹ Jᵀ)⁻¹ J d with d = −H⁻¹∇c. Without a point goal the
        // Hessian is diagonal; with one it gains the goal's Gauss–Newton term.
        let mut point_jacobian = Jacobian::zeros();
        let goal_point = posture.point_goal.and_then(|goal| {
            let point = self
                .chain
                .joint_point_jacobian(q, goal.joint, &mut point_jacobian)?;
            Some((goal.point, point))
        });
        // The collision barrier adds its gradient and Gauss–Newton Hessian (not diagonal).
        let mut collision_gradient = JointVector::zeros();
        let mut collision_hessian = PostureMatrix::zeros();
        let collision_active = self.collision.as_ref().is_some_and(|collision| {
            collision
                .barrier(
                    &self.chain,
                    q,
                    &mut collision_gradient,
                    &mut collision_hessian,
                )
                .0
        });
        let mut step = match (goal_point, collision_active) {
            (None, false) => {
                let newton = -gradient.component_div(&padded(&curvature, n_joints));
                let inverse = padded(&curvature, n_joints).map(|value| 1.0 / value);
                let Some(null_space) = NullSpace::new(&jacobian, |columns| {
                    let mut scaled = *columns;
                    for (row_idx, mut row) in scaled.row_iter_mut().enumerate() {
                        row *= inverse[row_idx];
                    }
                    scaled
                }) else {
                    return *q;
                };
                null_space.project(&newton)
            }
            (goal_point, _) => {
                let mut hessian = PostureMatrix::identity();
                for joint_idx in 0..n_joints {
                    hessian[(joint_idx, joint_idx)] = curvature[joint_idx];
                }
                if let Some((goal, point)) = goal_point {
                    let rows = point_jacobian.fixed_rows::<3>(0);
                    let scale = 2.0 * POINT_GOAL_WEIGHT / (POINT_GOAL_SCALE_M * POINT_GOAL_SCALE_M);
                    hessian += rows.transpose() * rows * scale;
                    gradient -= rows.transpose() * (goal - point) * scale;
                }
                hessian += collision_hessian;
                gradient += collision_gradient;
                let Some(hessian) = hessian.cholesky() else {
                    return *q;
                };
                let newton = -hessian.solve(&gradient);
                let Some(null_space) = NullSpace::new(&jacobian, |columns| hessian.solve(columns))
                else {
                    return *q;
                };
                null_space.project(&newton)
            }
        } * self.config.posture_gain;
        let largest = step.amax();
        if largest > posture.max_step && largest > 0.0 {
            step *= posture.max_step / largest;
        }
        let mut next = *q + step;
        for joint_idx in 0..n_joints {
            next[joint_idx] = next[joint_idx].max(lower[joint_idx]).min(upper[joint_idx]);
        }
        next
    }

    /// Weights for this solve, from the direction of a plain damped step at the seed.
    fn initial_weights(
        &self,
        target: &Target,
        q: &JointVector,
        lower: &JointVector,
        upper: &JointVector,
    ) -> JointVector {
        let n_joints = self.chain.dof();
        let ones = super::solver::ones(n_joints);
        if self.config.limit_slowdown == 0.0 {
            return ones;
        }
        let mut jacobian = Jacobian::zeros();
        let frame = self.chain.fk_jacobian_frame(q, &mut jacobian);
        let error = target.error(&frame);
        let mut free = [true; super::model::MAX_DOF];
        match super::solver::constrained_step(
            &jacobian,
            &error.base_frame,
            error.cost + 1e-9,
            q,
            lower,
            upper,
            n_joints,
            &ones,
            &mut free,
        ) {
            Some(step) => self.step_weights(q, &step),
            None => ones,
        }
    }

    /// Solves for `target` starting from the current joint state `current`, writing the result
    /// to `out`. Every output value is within the joint limits and within
    /// [`TrackingConfig::max_jump`] of `current` (after `current` is clamped into the limits).
    ///
    /// While the arm migrates to an exact solution outside the jump limit, the solver keeps that
    /// solution, and the next solve that starts within the jump limit of this one's output
    /// continues it (one descent and a few more instead of the full recovery search).
    pub fn solve(
        &mut self,
        target: &Isometry3<f64>,
        current: &[f64],
        out: &mut [f64],
        stopwatch: &dyn Stopwatch,
    ) -> Result<SolveReport, IkError> {
        self.solve_with(target, current, out, None, stopwatch)
            .map(|(_, report)| report)
    }

    /// The remembered migration, when a step from `seed_q` continues the motion whose last
    /// output it was (the seed is within the jump limit of that output).
    fn continued_migration(&self, seed_q: &JointVector) -> Option<Migration> {
        self.migration.filter(|migration| {
            (seed_q - migration.from).amax() <= self.config.max_jump * (1.0 + 1e-9)
        })
    }

    /// [`TrackingSolver::solve`] with a given posture objective (`None`: the solver's own);
    /// also returns the solution as a padded vector.
    pub(crate) fn solve_with(
        &mut self,
        target: &Isometry3<f64>,
        current: &[f64],
        out: &mut [f64],
        posture: Option<&Posture>,
        stopwatch: &dyn Stopwatch,
    ) -> Result<(JointVector, SolveReport), IkError> {
        check_target(target)?;
        let (seed_q, seed_clamped) = prepare_seed(&self.chain, current, out.len())?;
        let migration = self.continued_migration(&seed_q);
        let own_posture;
        let posture = match posture {
            Some(posture) => posture,
            None => {
                own_posture = self.default_posture();
                &own_posture
            }
        };
        let (result, mut report, goal) = self.step(
            target,
            &seed_q,
            posture,
            &StepLimits::of(&self.config),
            migration.as_ref().map(|migration| &migration.goal),
            stopwatch,
        );
        self.migration = goal.map(|goal| Migration { goal, from: result });
        report.seed_clamped = seed_clamped;
        out.copy_from_slice(&result.as_slice()[..self.chain.dof()]);
        Ok((result, report))
    }

    /// Sets or clears the point goal of the self-motion (for example the robot's elbow towards
    /// the operator's elbow). While it is set it replaces the pull towards the preferred
    /// posture; the limit barrier stays, and the hand target always comes first.
    pub fn set_point_goal(&mut self, goal: Option<PointGoal>) -> Result<(), IkError> {
        if let Some(goal) = &goal {
            if goal.joint >= self.chain.dof() {
                return Err(IkError::UnknownJoint {
                    index: goal.joint,
                    dof: self.chain.dof(),
                });
            }
            if !goal.point.iter().all(|value| value.is_finite()) {
                return Err(IkError::InvalidConfig("point goal is not finite"));
            }
        }
        self.point_goal = goal;
        Ok(())
    }

    /// The point goal in use, if any.
    pub fn point_goal(&self) -> Option<&PointGoal> {
        self.point_goal.as_ref()
    }

    /// Sets or clears the arm's collision view: while set, the null-space step keeps every
    /// checked pair away from the activation distance (a barrier), and no solve returns a
    /// configuration with a pair closer than the margin (it stops short of it, or holds).
    pub fn set_collision(&mut self, collision: Option<ArmCollision>) {
        self.collision = collision;
    }

    /// The collision view, if any.
    pub fn collision(&self) -> Option<&ArmCollision> {
        self.collision.as_ref()
    }

    /// The collision view, for updating the other arms' poses.
    pub fn collision_mut(&mut self) -> Option<&mut ArmCollision> {
        self.collision.as_mut()
    }

    /// The final check: when `result` brings a checked pair closer than the margin, the output
    /// moves from the seed towards it only as far as the margin allows (bisection on the
    /// segment, which lies inside the jump box); from a seed already closer than the margin
    /// only a move that increases the closest distance is taken, otherwise the arm holds.
    fn guard(
        &self,
        collision: &ArmCollision,
        target: &Target,
        seed_q: &JointVector,
        result: JointVector,
        mut report: SolveReport,
    ) -> (JointVector, SolveReport) {
        let margin = collision.margin_m();
        let distance = |q: &JointVector| {
            collision
                .closest(&self.chain, q)
                .map_or(f64::INFINITY, |pair| pair.distance_m)
        };
        let closest = collision.closest(&self.chain, &result);
        report.closest = closest;
        if closest.is_none_or(|pair| pair.distance_m >= margin) {
            return (result, report);
        }
        report.collision_limited = true;
        let seed_distance = distance(seed_q);
        let output = if seed_distance >= margin {
            let (mut low, mut high) = (0.0, 1.0);
            for _ in 0..8 {
                let middle = 0.5 * (low + high);
                if distance(&(seed_q + (result - seed_q) * middle)) >= margin {
                    low = middle;
                } else {
                    high = middle;
                }
            }
            seed_q + (result - seed_q) * low
        } else if closest.is_some_and(|pair| pair.distance_m > seed_distance) {
            result
        } else {
            *seed_q
        };
        let error = target.error(&self.chain.fk_frame(&output));
        let tight = self.config.solver.tight.as_vector();
        let loose = self.config.solver.loose.as_vector();
        report.stage = if error.within(&tight) {
            Stage::Tight
        } else if error.within(&loose) {
            Stage::Loose
        } else {
            Stage::None
        };
        report.position_error_m = error.position_norm();
        report.orientation_error_rad = error.orientation_norm();
        report.closest = collision.closest(&self.chain, &output);
        (output, report)
    }

    /// The configured posture objective.
    pub(crate) fn default_posture(&self) -> Posture<'_> {
        const NO_PULL: JointVector = JointVector::from_array_storage(nalgebra::ArrayStorage(
            [[0.0; super::model::MAX_DOF]; 1],
        ));
        Posture {
            preferred: &self.preferred,
            weights: if self.point_goal.is_some() {
                &NO_PULL
            } else {
                &self.weights
            },
            max_step: self.config.max_posture_step,
            point_goal: self.point_goal.as_ref(),
        }
    }

    /// One tracking step from `seed_q` (inside the limits) towards a checked `target`: a local
    /// descent with restarts inside the jump box, then (below the tight stage) the search for
    /// the nearest exact solution, then (with none anywhere) the position-first best effort.
    /// `migrating_to` is the previous step's migration goal, if any; the third value returned
    /// is this step's (the exact solution it is moving to, when that is outside the jump box).
    pub(crate) fn step(
        &self,
        target: &Isometry3<f64>,
        seed_q: &JointVector,
        posture: &Posture,
        limits: &StepLimits,
        migrating_to: Option<&JointVector>,
        stopwatch: &dyn Stopwatch,
    ) -> (JointVector, SolveReport, Option<JointVector>) {
        let seed_q = *seed_q;
        let (lower, upper) = self.jump_box(&seed_q);
        let target = Target::new(target);
        let solver_config = &self.config.solver;
        let weights = self.initial_weights(&target, &seed_q, &lower, &upper);
        let descent = Descent {
            chain: &self.chain,
            target: &target,
            lower: &lower,
            upper: &upper,
            tight: solver_config.tight.as_vector(),
            loose: solver_config.loose.as_vector(),
            patience: 6,
            max_local_iterations: 60,
            weights,
        };
        let mut budget = Budget {
            stopwatch,
            start_us: stopwatch.elapsed_us(),
            budget_us: solver_config.budget_us,
            iterations: 0,
            max_iterations: limits.max_iterations,
            min_iterations: solver_config.min_iterations,
            timed_out: false,
        };
        let seed_error = target.error(&self.chain.fk_frame(&seed_q));
        let mut candidates = Candidates {
            loose: None,
            best: (seed_q, seed_error),
        };
        let mut rng = Rng::new(solver_config.rng_seed);
        let start_q = self.posture_step(&seed_q, &lower, &upper, posture);
        let local = LocalRun {
            descent: &descent,
            seed_q: &seed_q,
            max_restarts: limits.local_restarts,
        };
        let (converged, q, restarts) = local.run(start_q, &mut budget, &mut candidates, &mut rng);
        let (mut stage, mut result, mut error) = if converged {
            (Stage::Tight, q, target.error(&self.chain.fk_frame(&q)))
        } else if let Some((loose_q, loose_error)) = candidates.loose {
            (Stage::Loose, loose_q, loose_error)
        } else {
            (Stage::None, candidates.best.0, candidates.best.1)
        };
        let mut exact_elsewhere = false;
        let mut goal = None;
        if stage != Stage::Tight && limits.recovery_attempts > 0 {
            let recovered = self.recover(
                &descent,
                &seed_q,
                limits.recovery_attempts,
                stage,
                migrating_to,
                &mut budget,
                &mut rng,
            );
            if let Some((recovered, solution)) = recovered {
                exact_elsewhere = true;
                (stage, result, error) = recovered;
                goal = (stage != Stage::Tight).then_some(solution);
            }
        }
        // Only when there is no exact solution to migrate to (the recovery's step stands).
        if stage == Stage::None && !exact_elsewhere && limits.best_effort {
            result = self.best_effort(&descent, &seed_q, &result, &mut budget);
            error = target.error(&self.chain.fk_frame(&result));
        }
        let report = SolveReport {
            stage,
            position_error_m: error.position_norm(),
            orientation_error_rad: error.orientation_norm(),
            iterations: budget.iterations,
            restarts,
            jump_limited: stage != Stage::Tight && self.on_jump_box(&result, &lower, &upper),
            seed_clamped: false,
            timed_out: budget.timed_out && !converged,
            collision_limited: false,
            closest: None,
        };
        let (result, report) = match &self.collision {
            Some(collision) => self.guard(collision, &target, &seed_q, result, report),
            None => (result, report),
        };
        (result, report, goal)
    }

    /// The joint limits intersected with `max_jump` around `seed_q`.
    fn jump_box(&self, seed_q: &JointVector) -> (JointVector, JointVector) {
        let mut lower = JointVector::zeros();
        let mut upper = JointVector::zeros();
        for joint_idx in 0..self.chain.dof() {
            lower[joint_idx] =
                self.chain.lower()[joint_idx].max(seed_q[joint_idx] - self.config.max_jump);
            upper[joint_idx] =
                self.chain.upper()[joint_idx].min(seed_q[joint_idx] + self.config.max_jump);
        }
        (lower, upper)
    }

    /// Whether `result` sits on a face of the jump box that is not a joint limit.
    fn on_jump_box(&self, result: &JointVector, lower: &JointVector, upper: &JointVector) -> bool {
        (0..self.chain.dof()).any(|joint_idx| {
            let on_lower = result[joint_idx] <= lower[joint_idx]
                && lower[joint_idx] > self.chain.lower()[joint_idx];
            let on_upper = result[joint_idx] >= upper[joint_idx]
                && upper[joint_idx] < self.chain.upper()[joint_idx];
            on_lower || on_upper
        })
    }

    /// Searches the nearest exact solution anywhere (continuing `migrating_to` when it is
    /// still one) and moves towards it inside the jump box. Returns the new stage, joints and
    /// error, and the solution, when one was found.
    #[expect(
        clippy::too_many_arguments,
        reason = "the step's search state, passed as the step holds it"
    )]
    fn recover(
        &self,
        descent: &Descent<'_>,
        seed_q: &JointVector,
        attempts: u32,
        stage: Stage,
        migrating_to: Option<&JointVector>,
        budget: &mut Budget<'_>,
        rng: &mut Rng,
    ) -> Option<((Stage, JointVector, PoseError), JointVector)> {
        let solver_config = &self.config.solver;
        let search = super::solver::NearestSearch {
            attempts,
            local_radius: 0.25,
            margin_weight: self.config.recovery_margin_weight,
            warm: migrating_to.map(|start| super::solver::WarmStart {
                start: *start,
                max_shift: MIGRATION_MAX_SHIFT,
                attempts: MIGRATION_ATTEMPTS.min(attempts),
            }),
        };
        let solution = super::solver::nearest_solution(
            &self.chain,
            descent.target,
            seed_q,
            &solver_config.tight,
            budget,
            rng,
            &search,
        )?;
        let mut result = JointVector::zeros();
        let mut inside = true;
        for joint_idx in 0..self.chain.dof() {
            let clamped = solution[joint_idx]
                .max(descent.lower[joint_idx])
                .min(descent.upper[joint_idx]);
            inside &= clamped == solution[joint_idx];
            result[joint_idx] = clamped;
        }
        let error = descent.target.error(&self.chain.fk_frame(&result));
        let stage = if inside && error.within(&solver_config.tight.as_vector()) {
            Stage::Tight
        } else if stage == Stage::Loose {
            // Migrating towards the exact solution leaves the loose tolerance.
            if error.within(&solver_config.loose.as_vector()) {
                Stage::Loose
            } else {
                Stage::None
            }
        } else {
            stage
        };
        Some(((stage, result, error), solution))
    }

    /// The position-first best effort: the same descent on the orientation-weighted error,
    /// from the better of the seed and `result`. Its best point is never worse than where it
    /// started, so at a fixed unreachable pose the arm comes to rest.
    fn best_effort(
        &self,
        descent: &Descent<'_>,
        seed_q: &JointVector,
        result: &JointVector,
        budget: &mut Budget<'_>,
    ) -> JointVector {
        let weighted = descent
            .target
            .with_orientation_weight(self.config.best_effort_orientation_m_per_rad);
        let seed_weighted = weighted.error(&self.chain.fk_frame(seed_q));
        let result_weighted = weighted.error(&self.chain.fk_frame(result));
        let start = if seed_weighted.cost <= result_weighted.cost {
            (*seed_q, seed_weighted)
        } else {
            (*result, result_weighted)
        };
        let mut best = Candidates {
            loose: None,
            best: start,
        };
        let mut q = start.0;
        Descent {
            target: &weighted,
            max_local_iterations: BEST_EFFORT_ITERATIONS,
            ..*descent
        }
        .run(&mut q, budget, &mut best);
        best.best.0
    }
}

/// The local phase of a tracking step: descents from the posture-stepped seed, then restarts
/// (the seed itself first, then uniform points of the jump box).
struct LocalRun<'a> {
    descent: &'a Descent<'a>,
    seed_q: &'a JointVector,
    max_restarts: u32,
}

impl LocalRun<'_> {
    /// Returns whether it converged, the last joints and the restarts used.
    fn run(
        &self,
        start_q: JointVector,
        budget: &mut Budget<'_>,
        candidates: &mut Candidates,
        rng: &mut Rng,
    ) -> (bool, JointVector, u32) {
        let mut q = start_q;
        let mut restarts = 0;
        loop {
            match self.descent.run(&mut q, budget, candidates) {
                DescentEnd::Converged => return (true, q, restarts),
                DescentEnd::OutOfBudget => return (false, q, restarts),
                DescentEnd::Stalled => {
                    if restarts >= self.max_restarts {
                        return (false, q, restarts);
                    }
                    restarts += 1;
                    if restarts == 1 {
                        q = *self.seed_q;
                    } else {
                        for joint_idx in 0..self.descent.chain.dof() {
                            q[joint_idx] = rng.uniform(
                                self.descent.lower[joint_idx],
                                self.descent.upper[joint_idx],
                            );
                        }
                    }
                }
            }
        }
    }
}

mod lookahead;

pub use lookahead::{Lookahead, LookaheadConfig, LookaheadStats, MAX_HORIZON};

#[cfg(test)]
mod tests;

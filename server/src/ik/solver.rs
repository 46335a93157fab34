//! The seeded two-stage IK solver (one-shot mode) and the numerical core shared with tracking.
//!
//! Algorithm: box-constrained Levenberg–Marquardt on the 6-D pose error with error-dependent
//! damping, an active set on the joint limits (a joint resting on a bound whose step points
//! outward is frozen and the step is re-solved, instead of blind clamping), stall detection and
//! deterministic restarts from a solver-owned xorshift generator reseeded at every solve.
//! Stage 1 is reached when every axis of the error is within the loose tolerance, stage 2 within
//! the tight one; both are measured as TRAC-IK does, per axis in the target frame
//! (`diffRelative`). When the tight stage is not met within the budget, the stage-1 solution is
//! returned and the report says so.
//!
//! The solver never reads a clock: the time budget is enforced through an injected
//! [`Stopwatch`], and an iteration cap keeps runs deterministic. A solve does not allocate.

use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3, Vector6};

use super::model::{Chain, Frame, Jacobian, JointVector, ModelError};

/// Elapsed time source injected into the solvers (the pure module never reads a clock).
pub trait Stopwatch {
    /// Microseconds elapsed since some fixed start; only differences are used.
    fn elapsed_us(&self) -> f64;
}

/// A stopwatch that never advances: the iteration cap alone bounds the solve (deterministic).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoClock;

impl Stopwatch for NoClock {
    fn elapsed_us(&self) -> f64 {
        0.0
    }
}

/// Per-axis tolerance on the pose error, expressed in the target frame as TRAC-IK does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Bounds on |x|, |y|, |z| of the position error (metres).
    pub position_m: [f64; 3],
    /// Bounds on the three rotation-vector components of the orientation error (radians).
    pub orientation_rad: [f64; 3],
}

impl Tolerance {
    /// The same bound on every axis (TRAC-IK's `eps`).
    pub fn uniform(eps: f64) -> Tolerance {
        Tolerance::new(eps, eps)
    }

    /// One bound for the position axes and one for the orientation axes.
    pub fn new(position_m: f64, orientation_rad: f64) -> Tolerance {
        Tolerance {
            position_m: [position_m; 3],
            orientation_rad: [orientation_rad; 3],
        }
    }

    pub(crate) fn as_vector(&self) -> Vector6<f64> {
        let [x, y, z] = self.position_m;
        let [rx, ry, rz] = self.orientation_rad;
        Vector6::new(x, y, z, rx, ry, rz)
    }

    fn is_valid(&self) -> bool {
        self.position_m
            .iter()
            .chain(self.orientation_rad.iter())
            .all(|bound| bound.is_finite() && *bound > 0.0)
    }
}

/// Configuration of the one-shot solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverConfig {
    /// Stage-1 (loose) tolerance; default 1 mm / 0.01 rad per axis.
    pub loose: Tolerance,
    /// Stage-2 (tight) tolerance; default 1e-5 per axis (TRAC-IK's default eps).
    pub tight: Tolerance,
    /// Time budget per solve in microseconds; default 5000.
    pub budget_us: f64,
    /// Cap on Levenberg–Marquardt iterations per solve, over all restarts; default 20 000.
    pub max_iterations: u32,
    /// Iterations always granted before the time budget is looked at (default 64), so a solve
    /// whose thread was preempted by the OS still gets its first descent; this bounds the
    /// overrun to about 64 iterations of CPU time.
    pub min_iterations: u32,
    /// Seed of the restart generator (reset at every solve, so solves are deterministic).
    pub rng_seed: u64,
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            loose: Tolerance::new(1e-3, 1e-2),
            tight: Tolerance::uniform(1e-5),
            budget_us: 5000.0,
            max_iterations: 20_000,
            min_iterations: 64,
            rng_seed: 0x5eed_a5a4_1c00_ffee,
        }
    }
}

impl SolverConfig {
    pub(crate) fn validate(&self) -> Result<(), IkError> {
        if !self.loose.is_valid() || !self.tight.is_valid() {
            return Err(IkError::InvalidConfig(
                "tolerances must be finite and positive",
            ));
        }
        if !(self.budget_us.is_finite() && self.budget_us > 0.0) {
            return Err(IkError::InvalidConfig(
                "budget_us must be finite and positive",
            ));
        }
        if self.max_iterations == 0 {
            return Err(IkError::InvalidConfig("max_iterations must be positive"));
        }
        Ok(())
    }
}

/// How far a solve got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[non_exhaustive]
pub enum Stage {
    /// Neither tolerance was met; the output is the best configuration found (within limits).
    None = 0,
    /// Only the loose tolerance was met (the tight stage failed); the output is usable for
    /// smooth motion but not exact.
    Loose = 1,
    /// The tight tolerance was met.
    Tight = 2,
}

impl Stage {
    /// 0, 1 or 2.
    pub fn as_u8(self) -> u8 {
        self as u8
    }
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// Stage reached; the output holds the corresponding configuration.
    pub stage: Stage,
    /// Norm of the position error of the output (metres).
    pub position_error_m: f64,
    /// Norm of the orientation error of the output (radians).
    pub orientation_error_rad: f64,
    /// Levenberg–Marquardt iterations used.
    pub iterations: u32,
    /// Restarts used.
    pub restarts: u32,
    /// Tracking only: the step was cut by the per-step jump limit (some joint sits on its jump
    /// bound and the target was not met exactly).
    pub jump_limited: bool,
    /// The seed was outside the joint limits and was clamped into them first.
    pub seed_clamped: bool,
    /// The time budget ran out before the tight stage was met.
    pub timed_out: bool,
    /// Tracking with a collision model only: the solution would have brought a checked pair
    /// closer than the margin, so the output stops short of it (or holds).
    pub collision_limited: bool,
    /// Tracking with a collision model only: the closest checked pair at the output, when it
    /// is within the barrier's activation distance.
    pub closest: Option<super::collision::ClosestPair>,
}

/// Errors from the solvers: bad inputs or configuration, never a numerical failure (those are
/// reported through [`SolveReport::stage`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IkError {
    /// The target position or rotation contains NaN or infinity.
    #[error("target pose is not finite")]
    NonFiniteTarget,
    /// The target rotation is not a unit quaternion.
    #[error("target quaternion is not unit length (norm {norm})")]
    NonUnitQuaternion {
        /// Norm of the quaternion given.
        norm: f64,
    },
    /// Seed or output of the wrong length, or a non-finite seed value.
    #[error("invalid seed: {0}")]
    Seed(#[source] ModelError),
    /// Output slice of the wrong length.
    #[error("output has {got} values, the chain has {expected} joints")]
    OutputLength {
        /// The chain's DoF.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// An invalid configuration value.
    #[error("invalid solver configuration: {0}")]
    InvalidConfig(&'static str),
    /// A joint index beyond the chain's movable joints.
    #[error("joint index {index} is not below the chain's {dof} movable joints")]
    UnknownJoint {
        /// Index given.
        index: usize,
        /// The chain's DoF.
        dof: usize,
    },
}

/// Checks a target pose: finite, and a rotation quaternion of unit norm (within 1e-6).
pub fn check_target(target: &Isometry3<f64>) -> Result<(), IkError> {
    let coords = target.rotation.as_ref().coords;
    if !target
        .translation
        .vector
        .iter()
        .chain(coords.iter())
        .all(|value| value.is_finite())
    {
        return Err(IkError::NonFiniteTarget);
    }
    let norm = coords.norm();
    if (norm - 1.0).abs() > 1e-6 {
        return Err(IkError::NonUnitQuaternion { norm });
    }
    Ok(())
}

/// Builds a target from a position and a quaternion `(x, y, z, w)`, rejecting non-finite
/// values and quaternions whose norm differs from 1 by more than 1e-6 (then renormalising).
pub fn target_from_parts(
    position: [f64; 3],
    quaternion_xyzw: [f64; 4],
) -> Result<Isometry3<f64>, IkError> {
    let [qx, qy, qz, qw] = quaternion_xyzw;
    if !position
        .iter()
        .chain(quaternion_xyzw.iter())
        .all(|value| value.is_finite())
    {
        return Err(IkError::NonFiniteTarget);
    }
    let quaternion = nalgebra::Quaternion::new(qw, qx, qy, qz);
    let norm = quaternion.norm();
    if (norm - 1.0).abs() > 1e-6 {
        return Err(IkError::NonUnitQuaternion { norm });
    }
    Ok(Isometry3::from_parts(
        nalgebra::Translation3::new(position[0], position[1], position[2]),
        nalgebra::UnitQuaternion::new_normalize(quaternion),
    ))
}

/// Small deterministic generator (xorshift64*).
#[derive(Debug, Clone)]
pub(crate) struct Rng(u64);

impl Rng {
    pub(crate) fn new(seed: u64) -> Rng {
        // SplitMix64 scramble so that nearby seeds give unrelated streams; never zero.
        let mut z = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        Rng((z ^ (z >> 31)) | 1)
    }

    /// Uniform in [0, 1).
    pub(crate) fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let bits = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
        bits as f64 * (1.0 / (1u64 << 53) as f64)
    }

    pub(crate) fn uniform(&mut self, lower: f64, upper: f64) -> f64 {
        lower + (upper - lower) * self.next_f64()
    }
}

/// Pose error of the current tip frame against the target.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PoseError {
    /// Error in the target frame (position, rotation vector), as TRAC-IK's `diffRelative`.
    pub(crate) target_frame: Vector6<f64>,
    /// The correction to apply in the base frame (target minus current), for the LM step
    /// (orientation weighted as the target says).
    pub(crate) base_frame: Vector6<f64>,
    /// Squared norm, orientation weighted as the target says.
    pub(crate) cost: f64,
}

impl PoseError {
    pub(crate) fn position_norm(&self) -> f64 {
        self.target_frame.fixed_rows::<3>(0).norm()
    }

    pub(crate) fn orientation_norm(&self) -> f64 {
        self.target_frame.fixed_rows::<3>(3).norm()
    }

    pub(crate) fn within(&self, tolerance: &Vector6<f64>) -> bool {
        self.target_frame
            .iter()
            .zip(tolerance.iter())
            .all(|(error, bound)| error.abs() <= *bound)
    }
}

/// Rotation vector (log map) of a rotation matrix, robust near π.
fn rotation_log(rotation: &Matrix3<f64>) -> Vector3<f64> {
    let quaternion = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(*rotation),
    );
    let mut coords = quaternion.as_ref().coords;
    if coords.w < 0.0 {
        coords = -coords;
    }
    let imaginary = Vector3::new(coords.x, coords.y, coords.z);
    let sin_half = imaginary.norm();
    if sin_half < 1e-12 {
        return imaginary * 2.0;
    }
    let angle = 2.0 * sin_half.atan2(coords.w);
    imaginary * (angle / sin_half)
}

/// The target as a frame, plus the problem data shared by all iterations of one solve.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Target {
    pub(crate) frame: Frame,
    /// Metres per radian that orientation error weighs in the cost and the descent's steps
    /// (1: the plain pose error); tolerances always see the unweighted error.
    orientation_weight: f64,
}

impl Target {
    pub(crate) fn new(target: &Isometry3<f64>) -> Target {
        Target {
            frame: Frame::from_isometry(target),
            orientation_weight: 1.0,
        }
    }

    /// The same target with orientation error weighted by `weight` (m/rad).
    pub(crate) fn with_orientation_weight(self, weight: f64) -> Target {
        Target {
            orientation_weight: weight,
            ..self
        }
    }

    /// Scales a Jacobian's orientation rows like the error's (a no-op at weight 1).
    fn weigh(&self, jacobian: &mut Jacobian) {
        if self.orientation_weight != 1.0 {
            for row in 3..6 {
                jacobian.row_mut(row).scale_mut(self.orientation_weight);
            }
        }
    }

    pub(crate) fn error(&self, current: &Frame) -> PoseError {
        let target_rotation_t = self.frame.rotation.transpose();
        let position = target_rotation_t * (current.translation - self.frame.translation);
        let orientation = rotation_log(&(target_rotation_t * current.rotation));
        let target_frame = Vector6::new(
            position.x,
            position.y,
            position.z,
            orientation.x,
            orientation.y,
            orientation.z,
        );
        let base_position = -(self.frame.rotation * position);
        let base_orientation = -(self.frame.rotation * orientation) * self.orientation_weight;
        let cost = if self.orientation_weight == 1.0 {
            target_frame.norm_squared()
        } else {
            position.norm_squared() + (orientation * self.orientation_weight).norm_squared()
        };
        PoseError {
            target_frame,
            base_frame: Vector6::new(
                base_position.x,
                base_position.y,
                base_position.z,
                base_orientation.x,
                base_orientation.y,
                base_orientation.z,
            ),
            cost,
        }
    }
}

/// Weighted damped least-squares step restricted to the free joints:
/// `dq = W Jᵀ (J W Jᵀ + λ I)⁻¹ e` with `W = diag(weights)`, and an active set on the box
/// `[lower, upper]` (a joint on a bound whose step points outward is frozen and the step
/// re-solved). `None` when the normal matrix cannot be factored.
// The hot-path kernel takes its inputs by reference on purpose (no struct to build per call).
#[allow(clippy::too_many_arguments)]
pub(crate) fn constrained_step(
    jacobian: &Jacobian,
    error: &Vector6<f64>,
    damping: f64,
    q: &JointVector,
    lower: &JointVector,
    upper: &JointVector,
    n_joints: usize,
    weights: &JointVector,
    free: &mut [bool; super::model::MAX_DOF],
) -> Option<JointVector> {
    for joint_idx in 0..n_joints {
        free[joint_idx] = lower[joint_idx] < upper[joint_idx];
    }
    let mut step = JointVector::zeros();
    for _round in 0..4 {
        let mut normal = Matrix6::<f64>::identity() * damping;
        for joint_idx in 0..n_joints {
            if free[joint_idx] {
                let column = jacobian.fixed_view::<6, 1>(0, joint_idx);
                normal.ger(weights[joint_idx], &column, &column, 1.0);
            }
        }
        let cholesky = normal.cholesky()?;
        let multipliers = cholesky.solve(error);
        let mut changed = false;
        step.fill(0.0);
        for joint_idx in 0..n_joints {
            if !free[joint_idx] {
                continue;
            }
            let delta =
                weights[joint_idx] * jacobian.fixed_view::<6, 1>(0, joint_idx).dot(&multipliers);
            let at_lower = q[joint_idx] <= lower[joint_idx] && delta < 0.0;
            let at_upper = q[joint_idx] >= upper[joint_idx] && delta > 0.0;
            if at_lower || at_upper {
                free[joint_idx] = false;
                changed = true;
            }
            step[joint_idx] = delta;
        }
        if !changed {
            return Some(step);
        }
    }
    for joint_idx in 0..n_joints {
        if !free[joint_idx] {
            step[joint_idx] = 0.0;
        }
    }
    Some(step)
}

/// Outcome of one local descent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DescentEnd {
    /// Tight tolerance met.
    Converged,
    /// No more progress (local minimum, limit, singularity): restart.
    Stalled,
    /// Iteration cap or time budget exhausted.
    OutOfBudget,
}

/// Budget bookkeeping shared by all descents of one solve.
pub(crate) struct Budget<'a> {
    pub(crate) stopwatch: &'a dyn Stopwatch,
    pub(crate) start_us: f64,
    pub(crate) budget_us: f64,
    pub(crate) iterations: u32,
    pub(crate) max_iterations: u32,
    pub(crate) min_iterations: u32,
    pub(crate) timed_out: bool,
}

impl Budget<'_> {
    fn exhausted(&mut self) -> bool {
        if self.iterations >= self.max_iterations {
            return true;
        }
        if self.iterations >= self.min_iterations
            && self.iterations.is_multiple_of(4)
            && self.stopwatch.elapsed_us() - self.start_us >= self.budget_us
        {
            self.timed_out = true;
            return true;
        }
        false
    }
}

/// Best configurations seen during one solve.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Candidates {
    pub(crate) loose: Option<(JointVector, PoseError)>,
    pub(crate) best: (JointVector, PoseError),
}

impl Candidates {
    pub(crate) fn offer(&mut self, q: &JointVector, error: &PoseError, loose: &Vector6<f64>) {
        if error.cost < self.best.1.cost {
            self.best = (*q, *error);
        }
        if error.within(loose) {
            match &self.loose {
                Some((_, held)) if held.cost <= error.cost => {}
                _ => self.loose = Some((*q, *error)),
            }
        }
    }
}

/// Parameters of one local Levenberg–Marquardt descent.
pub(crate) struct Descent<'a> {
    pub(crate) chain: &'a Chain,
    pub(crate) target: &'a Target,
    pub(crate) lower: &'a JointVector,
    pub(crate) upper: &'a JointVector,
    pub(crate) tight: Vector6<f64>,
    pub(crate) loose: Vector6<f64>,
    /// Iterations without 0.1 % progress before declaring a stall.
    pub(crate) patience: u32,
    /// Iteration cap for this descent.
    pub(crate) max_local_iterations: u32,
    /// Joint-space weights of the step (weighted least norm); ones for a plain LM step.
    pub(crate) weights: JointVector,
}

impl Descent<'_> {
    /// Runs from `q` (already inside the box); on return `q` holds the last accepted point.
    pub(crate) fn run(
        &self,
        q: &mut JointVector,
        budget: &mut Budget<'_>,
        candidates: &mut Candidates,
    ) -> DescentEnd {
        let n_joints = self.chain.dof();
        let mut jacobian = Jacobian::zeros();
        let mut trial_jacobian = Jacobian::zeros();
        let mut free = [true; super::model::MAX_DOF];
        let frame = self.chain.fk_jacobian_frame(q, &mut jacobian);
        self.target.weigh(&mut jacobian);
        let mut error = self.target.error(&frame);
        candidates.offer(q, &error, &self.loose);
        let mut scale = 1.0;
        let mut idle = 0;
        let mut local_iterations = 0;
        loop {
            if error.within(&self.tight) {
                return DescentEnd::Converged;
            }
            if budget.exhausted() {
                return DescentEnd::OutOfBudget;
            }
            if local_iterations >= self.max_local_iterations || idle >= self.patience || scale > 1e7
            {
                return DescentEnd::Stalled;
            }
            budget.iterations += 1;
            local_iterations += 1;
            let damping = scale * (error.cost + 1e-9);
            let Some(step) = constrained_step(
                &jacobian,
                &error.base_frame,
                damping,
                q,
                self.lower,
                self.upper,
                n_joints,
                &self.weights,
                &mut free,
            ) else {
                scale *= 10.0;
                idle += 1;
                continue;
            };
            let mut trial = *q + step;
            for joint_idx in 0..n_joints {
                trial[joint_idx] = trial[joint_idx]
                    .max(self.lower[joint_idx])
                    .min(self.upper[joint_idx]);
            }
            let trial_frame = self.chain.fk_jacobian_frame(&trial, &mut trial_jacobian);
            self.target.weigh(&mut trial_jacobian);
            let trial_error = self.target.error(&trial_frame);
            if trial_error.cost < error.cost {
                if trial_error.cost > 0.999 * error.cost {
                    idle += 1;
                } else {
                    idle = 0;
                }
                *q = trial;
                error = trial_error;
                std::mem::swap(&mut jacobian, &mut trial_jacobian);
                candidates.offer(q, &error, &self.loose);
                scale = (scale * 0.3).max(1e-4);
            } else {
                idle += 1;
                scale *= 8.0;
            }
        }
    }
}

/// Smallest normalised distance of any bounded joint of `q` to its nearer limit: 1 at the middle
/// of every range, 0 on a limit (unbounded joints do not count).
pub(crate) fn limit_margin(chain: &Chain, q: &JointVector) -> f64 {
    let mut margin: f64 = 1.0;
    for (joint_idx, limits) in chain.limits().iter().enumerate() {
        if !limits.is_bounded() || limits.upper <= limits.lower {
            continue;
        }
        let half_range = 0.5 * (limits.upper - limits.lower);
        let u = (q[joint_idx] - 0.5 * (limits.upper + limits.lower)) / half_range;
        margin = margin.min(1.0 - u.abs());
    }
    margin
}

/// How [`nearest_solution`] searches and ranks.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NearestSearch {
    /// Descents in all.
    pub(crate) attempts: u32,
    /// Every other descent starts from `seed_q` plus a uniform offset of this radius times
    /// (1 + attempt / 2) per joint (clamped into the limits), so nearby solutions are found
    /// first; the others start uniformly within the limits.
    pub(crate) local_radius: f64,
    /// A solution's rank is its max-norm distance from `seed_q` minus this weight times its
    /// [`limit_margin`]: a solution deeper inside the limits is worth a slightly longer way.
    pub(crate) margin_weight: f64,
    /// A solution for a nearby target (the previous step's migration goal) to continue first.
    pub(crate) warm: Option<WarmStart>,
}

/// The continuation of an earlier solution in [`nearest_solution`]: one descent from `start`;
/// when it converges within `max_shift` (max-norm) of `start`, that solution is the one to
/// beat, and only `attempts` more descents (instead of [`NearestSearch::attempts`]) look for a
/// nearer one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct WarmStart {
    pub(crate) start: JointVector,
    pub(crate) max_shift: f64,
    pub(crate) attempts: u32,
}

/// Global search for the tight solution nearest (max-norm) to `seed_q`, preferring solutions
/// with room to the joint limits (see [`NearestSearch`]).
pub(crate) fn nearest_solution(
    chain: &Chain,
    target: &Target,
    seed_q: &JointVector,
    tight: &Tolerance,
    budget: &mut Budget<'_>,
    rng: &mut Rng,
    search: &NearestSearch,
) -> Option<JointVector> {
    let n_joints = chain.dof();
    let descent = Descent {
        chain,
        target,
        lower: chain.lower(),
        upper: chain.upper(),
        tight: tight.as_vector(),
        loose: tight.as_vector(),
        patience: 6,
        max_local_iterations: 100,
        weights: ones(n_joints),
    };
    let mut candidates = Candidates {
        loose: None,
        best: (*seed_q, target.error(&chain.fk_frame(seed_q))),
    };
    let rank =
        |q: &JointVector| (q - seed_q).amax() - search.margin_weight * limit_margin(chain, q);
    let mut nearest: Option<(JointVector, f64)> = None;
    let mut attempts = search.attempts;
    if let Some(warm) = &search.warm {
        let mut q = warm.start;
        let converged = descent.run(&mut q, budget, &mut candidates) == DescentEnd::Converged;
        if converged && (q - warm.start).amax() <= warm.max_shift {
            nearest = Some((q, rank(&q)));
            attempts = warm.attempts;
        }
    }
    for attempt in 0..attempts {
        let mut q = JointVector::zeros();
        let radius = search.local_radius * f64::from(1 + attempt / 2);
        for joint_idx in 0..n_joints {
            let limits = chain.limits()[joint_idx];
            let (lower, upper) = if limits.is_bounded() {
                (limits.lower, limits.upper)
            } else {
                (
                    seed_q[joint_idx] - std::f64::consts::PI,
                    seed_q[joint_idx] + std::f64::consts::PI,
                )
            };
            q[joint_idx] = if attempt % 2 == 0 && search.local_radius > 0.0 {
                (seed_q[joint_idx] + rng.uniform(-radius, radius))
                    .max(lower)
                    .min(upper)
            } else {
                rng.uniform(lower, upper)
            };
        }
        match descent.run(&mut q, budget, &mut candidates) {
            DescentEnd::Converged => {
                let rank = rank(&q);
                if nearest.is_none_or(|(_, best)| rank < best) {
                    nearest = Some((q, rank));
                }
            }
            DescentEnd::OutOfBudget => break,
            DescentEnd::Stalled => {}
        }
    }
    nearest.map(|(q, _)| q)
}

/// A weight vector of ones on the first `n_joints` entries.
pub(crate) fn ones(n_joints: usize) -> JointVector {
    let mut weights = JointVector::zeros();
    for joint_idx in 0..n_joints {
        weights[joint_idx] = 1.0;
    }
    weights
}

/// The one-shot seeded two-stage IK solver for one chain.
#[derive(Debug, Clone)]
pub struct Solver {
    chain: Chain,
    config: SolverConfig,
}

/// Validates a seed and clamps it into `[lower, upper]`; returns whether it was clamped.
pub(crate) fn prepare_seed(
    chain: &Chain,
    seed: &[f64],
    out_len: usize,
) -> Result<(JointVector, bool), IkError> {
    let mut q = chain.joint_vector(seed).map_err(IkError::Seed)?;
    if out_len != chain.dof() {
        return Err(IkError::OutputLength {
            expected: chain.dof(),
            got: out_len,
        });
    }
    let mut clamped = false;
    for joint_idx in 0..chain.dof() {
        let value = q[joint_idx]
            .max(chain.lower()[joint_idx])
            .min(chain.upper()[joint_idx]);
        if value != q[joint_idx] {
            clamped = true;
            q[joint_idx] = value;
        }
    }
    Ok((q, clamped))
}

impl Solver {
    /// A solver for `chain` (the chain is owned; build one solver per arm, once).
    pub fn new(chain: Chain, config: SolverConfig) -> Result<Solver, IkError> {
        config.validate()?;
        Ok(Solver { chain, config })
    }

    /// The chain being solved.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The configuration.
    pub fn config(&self) -> &SolverConfig {
        &self.config
    }

    /// Solves for `target` (tip pose in the base frame) from `seed`, writing the joint values to
    /// `out` (both of length [`Chain::dof`], in [`Chain::joint_names`] order).
    ///
    /// The output is always within the joint limits. On [`Stage::Tight`] it meets the tight
    /// tolerance; on [`Stage::Loose`] only the loose one; on [`Stage::None`] it is the best
    /// configuration found. The budget is measured on `stopwatch` from the moment of the call.
    pub fn solve(
        &self,
        target: &Isometry3<f64>,
        seed: &[f64],
        out: &mut [f64],
        stopwatch: &dyn Stopwatch,
    ) -> Result<SolveReport, IkError> {
        check_target(target)?;
        let (seed_q, seed_clamped) = prepare_seed(&self.chain, seed, out.len())?;
        let n_joints = self.chain.dof();
        let target = Target::new(target);
        let descent = Descent {
            chain: &self.chain,
            target: &target,
            lower: self.chain.lower(),
            upper: self.chain.upper(),
            tight: self.config.tight.as_vector(),
            loose: self.config.loose.as_vector(),
            patience: 6,
            max_local_iterations: 100,
            weights: ones(n_joints),
        };
        let mut budget = Budget {
            stopwatch,
            start_us: stopwatch.elapsed_us(),
            budget_us: self.config.budget_us,
            iterations: 0,
            max_iterations: self.config.max_iterations,
            min_iterations: self.config.min_iterations,
            timed_out: false,
        };
        let seed_error = target.error(&self.chain.fk_frame(&seed_q));
        let mut candidates = Candidates {
            loose: None,
            best: (seed_q, seed_error),
        };
        let mut rng = Rng::new(self.config.rng_seed);
        let mut q = seed_q;
        let mut restarts = 0;
        let converged = loop {
            match descent.run(&mut q, &mut budget, &mut candidates) {
                DescentEnd::Converged => break true,
                DescentEnd::OutOfBudget => break false,
                DescentEnd::Stalled => {
                    restarts += 1;
                    for joint_idx in 0..n_joints {
                        let limits = self.chain.limits()[joint_idx];
                        let (lower, upper) = if limits.is_bounded() {
                            (limits.lower, limits.upper)
                        } else {
                            (
                                seed_q[joint_idx] - std::f64::consts::PI,
                                seed_q[joint_idx] + std::f64::consts::PI,
                            )
                        };
                        q[joint_idx] = rng.uniform(lower, upper);
                    }
                }
            }
        };
        let (stage, result, error) = if converged {
            (Stage::Tight, q, target.error(&self.chain.fk_frame(&q)))
        } else if let Some((loose_q, loose_error)) = candidates.loose {
            (Stage::Loose, loose_q, loose_error)
        } else {
            (Stage::None, candidates.best.0, candidates.best.1)
        };
        out.copy_from_slice(&result.as_slice()[..n_joints]);
        Ok(SolveReport {
            stage,
            position_error_m: error.position_norm(),
            orientation_error_rad: error.orientation_norm(),
            iterations: budget.iterations,
            restarts,
            jump_limited: false,
            seed_clamped,
            timed_out: budget.timed_out && !converged,
            collision_limited: false,
            closest: None,
        })
    }
}

#[cfg(test)]
mod tests;

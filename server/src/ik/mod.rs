//! Inverse kinematics: robot model from URDF, forward kinematics, the seeded two-stage solver,
//! the jump-limited tracking solver for teleoperation, and operator-to-robot retargeting.
//!
//! This module is pure: no I/O, no clock (time budgets come through an injected [`Stopwatch`]),
//! and no heap allocation inside a solve. See `docs/ik.md` for the algorithm and the measured
//! numbers.
//!
//! For the Open Arms right arm the runtime should use the chain from `R_clavicle_link` to
//! `R_hand_palm_link` (7 DoF: shoulder pitch, roll, yaw, elbow pitch, wrist yaw, roll, pitch);
//! the shoulder-girdle joints (elevation, protraction) are linear actuators and stay outside it.

mod collision;
mod model;
mod retarget;
mod solver;
mod tracking;

pub use collision::{
    ArmCollision, Capsule, Closest, ClosestPair, CollisionConfig, CollisionError, CollisionModel,
    Cuboid, MAX_ARM_SHAPES, Shape, capsule_capsule, capsule_cuboid, capsule_shape, segment_segment,
};
pub use model::{
    Chain, Jacobian, JointKind, JointLimits, JointVector, LinkTransform, MAX_CHAIN_JOINTS, MAX_DOF,
    MimicRelation, ModelError, RobotModel,
};
pub use retarget::{
    Calibration, NeutralPose, RetargetError, RetargetOutput, Retargeter, Workspace,
};
pub use solver::{
    IkError, NoClock, SolveReport, Solver, SolverConfig, Stage, Stopwatch, Tolerance, check_target,
    target_from_parts,
};
pub use tracking::{
    Lookahead, LookaheadConfig, LookaheadStats, MAX_HORIZON, PointGoal, TrackingConfig,
    TrackingSolver,
};

pub(crate) use solver::Rng;

/// Per-axis pose error of `actual` against `target` in the target frame, as TRAC-IK measures it:
/// `[x, y, z, rx, ry, rz]` (metres, radians).
pub fn pose_error_target_frame(
    target: &nalgebra::Isometry3<f64>,
    actual: &nalgebra::Isometry3<f64>,
) -> [f64; 6] {
    let error = solver::Target::new(target).error(&model::Frame::from_isometry(actual));
    let mut components = [0.0; 6];
    components.copy_from_slice(error.target_frame.as_slice());
    components
}

/// The Open Arms collision config, for tests elsewhere in the crate.
#[cfg(test)]
pub(crate) fn collision_tests_config() -> &'static str {
    collision::tests::COLLISION
}

//! One arm's teleoperation pipeline: operator wrist → retargeted hand target → tracking IK.
//!
//! Pure: it takes poses and joint values and returns joint targets; the solver's time budget is
//! enforced through the injected [`Stopwatch`].

use asha_protocol::operator_to_robot::Calibration as WireCalibration;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::settings::{ArmSettings, IkSettings, RetargetSettings};
use crate::control::law::Side;
use crate::ik::{
    ArmCollision, Calibration, Capsule, Chain, IkError, Lookahead, LookaheadConfig, NeutralPose,
    PointGoal, RetargetError, Retargeter, SolveReport, Stopwatch, TrackingConfig, TrackingSolver,
    Workspace,
};

/// Why an arm could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmError {
    /// The chain could not be built.
    #[error("arm chain: {0}")]
    Model(#[from] crate::ik::ModelError),
    /// The solver refused its configuration.
    #[error("arm solver: {0}")]
    Ik(#[from] IkError),
    /// The calibration is unusable.
    #[error("arm calibration: {0}")]
    Retarget(#[from] RetargetError),
    /// The configured elbow joint is not in the chain.
    #[error("elbow joint `{0}` is not a movable joint of the arm chain")]
    UnknownElbow(String),
    /// The neutral posture does not fit the chain (value count or joint limits).
    #[error(
        "robot_neutral_deg is not a posture of the arm chain (one value per joint, within its limits)"
    )]
    NeutralPosture,
}

/// The result of one arm step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmStep {
    /// The solver's report.
    pub report: SolveReport,
    /// The target was clamped onto the workspace.
    pub clamped: bool,
    /// The target in the torso frame.
    pub target_in_torso: Isometry3<f64>,
    /// Where this step's elbow goal came from.
    pub elbow_source: ElbowSource,
}

/// Where an arm step's elbow point goal came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElbowSource {
    /// No elbow goal: elbow following is off, or no tracker is fresh and the estimate is off.
    None,
    /// A fresh elbow tracker ([`ArmController::observe_elbow_tracker`]).
    Tracker,
    /// The estimate from the wrist tracker ([`ArmController::operator_elbow`]).
    Estimate,
}

/// Retargeting and IK of one arm.
#[derive(Debug, Clone)]
pub struct ArmController {
    side: Side,
    solver: TrackingSolver,
    lookahead: Lookahead,
    retargeter: Retargeter,
    torso_to_base: Isometry3<f64>,
    robot_shoulder: Vector3<f64>,
    robot_hand_neutral: Isometry3<f64>,
    robot_arm_length_m: f64,
    settings: RetargetSettings,
    elbow: Option<ElbowFollow>,
    /// The latest elbow tracker sample: its position in the chest tracker's frame and the
    /// operator-clock time (s) of the frame that carried it.
    elbow_tracker: Option<(Vector3<f64>, f64)>,
}

/// How the robot's elbow follows the operator's.
#[derive(Debug, Clone, Copy)]
struct ElbowFollow {
    /// Chain index of the elbow joint.
    joint: usize,
    /// Robot shoulder centre to elbow joint (m).
    upper_arm_m: f64,
    /// The forearm direction (elbow to wrist) in the wrist tracker's frame, from the neutral
    /// pose.
    forearm_in_tracker: Vector3<f64>,
    /// Fall back to the wrist-based estimate (`follow_operator_elbow`) when no elbow tracker
    /// is fresh.
    estimate: bool,
}

fn quaternion(xyzw: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(xyzw[3], xyzw[0], xyzw[1], xyzw[2]))
}

/// A wire pose as an isometry.
pub fn isometry(position: [f64; 3], orientation_xyzw: [f64; 4]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        quaternion(orientation_xyzw),
    )
}

impl ArmController {
    /// Builds the arm from the URDF and settings, with the default (uncalibrated) retargeting.
    pub fn new(
        urdf: &str,
        arm: &ArmSettings,
        ik: &IkSettings,
        retarget: &RetargetSettings,
    ) -> Result<Self, ArmError> {
        let chain = Chain::from_urdf_str(urdf, &arm.base, &arm.tip)?;
        let torso_to_base = Chain::from_urdf_str(urdf, &arm.torso, &arm.base)?;
        let zeros = vec![0.0; torso_to_base.dof()];
        let torso_to_base = torso_to_base.fk(&zeros)?;
        let torso_to_shoulder = Chain::from_urdf_str(urdf, &arm.torso, &arm.shoulder)?;
        let robot_shoulder = torso_to_shoulder
            .fk(&vec![0.0; torso_to_shoulder.dof()])?
            .translation
            .vector;
        let stretched = torso_to_base * chain.fk(&vec![0.0; chain.dof()])?;
        let robot_arm_length_m = (stretched.translation.vector - robot_shoulder).norm();
        let neutral_q: Vec<f64> = retarget
            .robot_neutral_deg
            .iter()
            .map(|deg| deg.to_radians())
            .collect();
        let neutral_fits = neutral_q.len() == chain.dof()
            && neutral_q
                .iter()
                .zip(chain.limits())
                .all(|(value, limits)| limits.contains(*value));
        if !neutral_fits {
            return Err(ArmError::NeutralPosture);
        }
        let robot_hand_neutral = torso_to_base * chain.fk(&neutral_q)?;
        let mut config = TrackingConfig {
            max_jump: ik.max_jump_rad,
            local_restarts: ik.local_restarts,
            recovery_attempts: ik.recovery_attempts,
            best_effort_orientation_m_per_rad: ik.best_effort_orientation_m_per_rad,
            ..TrackingConfig::default()
        };
        config.solver.budget_us = ik.budget_us;
        config.solver.tight = crate::ik::Tolerance::uniform(ik.eps);
        let lookahead = Lookahead::new(
            chain.dof(),
            LookaheadConfig {
                horizon_steps: ik.lookahead_steps,
                budget_fraction: (ik.lookahead_budget_us / ik.budget_us).min(1.0),
                ..LookaheadConfig::default()
            },
        )?;
        let follows = retarget.follow_operator_elbow || retarget.elbow_tracker_max_age_ms > 0.0;
        let elbow = match (&arm.elbow, follows) {
            (Some(name), true) => {
                let joint = chain
                    .joint_names()
                    .iter()
                    .position(|joint| joint == name)
                    .ok_or_else(|| ArmError::UnknownElbow(name.clone()))?;
                let point =
                    torso_to_base * nalgebra::Point3::from(chain.joint_point(&neutral_q, joint)?);
                Some(ElbowFollow {
                    joint,
                    upper_arm_m: (point.coords - robot_shoulder).norm(),
                    forearm_in_tracker: Vector3::x(),
                    estimate: retarget.follow_operator_elbow,
                })
            }
            _ => None,
        };
        let solver = TrackingSolver::new(chain, config)?;
        let mut controller = ArmController {
            side: arm.side,
            solver,
            lookahead,
            retargeter: Retargeter::new(Calibration {
                operator_shoulder: Vector3::zeros(),
                robot_shoulder,
                chest_to_torso: UnitQuaternion::identity(),
                scale: 1.0,
                position_offset: Vector3::zeros(),
                wrist_to_hand: UnitQuaternion::identity(),
                workspace: Workspace {
                    max_reach_m: robot_arm_length_m,
                    min_reach_m: 0.0,
                    bounds: None,
                },
            })?,
            torso_to_base,
            robot_shoulder,
            robot_hand_neutral,
            robot_arm_length_m,
            settings: *retarget,
            elbow,
            elbow_tracker: None,
        };
        controller.calibrate_default()?;
        Ok(controller)
    }

    /// Which arm.
    pub fn side(&self) -> Side {
        self.side
    }

    /// The chain's movable joints, in IK order.
    pub fn joint_names(&self) -> &[String] {
        self.solver.chain().joint_names()
    }

    /// Number of IK joints.
    pub fn dof(&self) -> usize {
        self.solver.chain().dof()
    }

    /// The retargeting in use.
    pub fn retargeter(&self) -> &Retargeter {
        &self.retargeter
    }

    fn mirror(&self, left: [f64; 3]) -> Vector3<f64> {
        match self.side {
            Side::Left => Vector3::new(left[0], left[1], left[2]),
            Side::Right => Vector3::new(left[0], -left[1], left[2]),
        }
    }

    fn neutral(
        &self,
        operator_shoulder: Vector3<f64>,
        arm_length_m: f64,
        wrist_neutral: UnitQuaternion<f64>,
    ) -> NeutralPose {
        // Neutral: elbows bent, forearms forward; the operator's wrist there maps onto the robot
        // hand in its neutral posture, and motion away from it maps scaled by the arm lengths.
        let operator_wrist = Isometry3::from_parts(
            Translation3::from(self.mirror(self.settings.operator_left_wrist_neutral_in_chest_m)),
            wrist_neutral,
        );
        NeutralPose {
            operator_wrist,
            operator_shoulder,
            operator_arm_length_m: arm_length_m,
            robot_hand: self.robot_hand_neutral,
            robot_shoulder: self.robot_shoulder,
            robot_arm_length_m: self.robot_arm_length_m,
            chest_to_torso: UnitQuaternion::identity(),
            workspace: Workspace {
                max_reach_m: self.robot_arm_length_m * self.settings.max_reach_fraction,
                min_reach_m: self.settings.min_reach_m,
                bounds: None,
            },
        }
    }

    /// Retargeting from the configured operator dimensions, tracker orientation identity at neutral
    /// (the neutral wrist position comes from `[retarget]`).
    pub fn calibrate_default(&mut self) -> Result<(), ArmError> {
        let shoulder = self.mirror(self.settings.operator_left_shoulder_in_chest_m);
        let neutral = self.neutral(
            shoulder,
            self.settings.operator_arm_length_m,
            UnitQuaternion::identity(),
        );
        self.retargeter = Retargeter::new(Calibration::from_neutral(&neutral)?)?;
        self.calibrate_forearm(&UnitQuaternion::identity());
        // The target mapping jumps: samples from before say nothing about the path ahead.
        self.lookahead.reset();
        Ok(())
    }

    /// Retargeting from an operator station's calibration: its shoulders, arm lengths and neutral
    /// wrist orientations (the neutral wrist position stays the configured one).
    pub fn calibrate(&mut self, calibration: &WireCalibration) -> Result<(), ArmError> {
        let (shoulder, length, neutral) = match self.side {
            Side::Left => (
                calibration.left_shoulder_in_chest,
                calibration.left_arm_length_m,
                calibration.left_wrist_neutral,
            ),
            Side::Right => (
                calibration.right_shoulder_in_chest,
                calibration.right_arm_length_m,
                calibration.right_wrist_neutral,
            ),
        };
        let shoulder = Vector3::new(shoulder[0], shoulder[1], shoulder[2]);
        let wrist_neutral = quaternion(neutral);
        let neutral = self.neutral(shoulder, length, wrist_neutral);
        self.retargeter = Retargeter::new(Calibration::from_neutral(&neutral)?)?;
        self.calibrate_forearm(&wrist_neutral);
        self.lookahead.reset();
        Ok(())
    }

    /// In the neutral pose the forearms point forward (+x of the chest tracker).
    fn calibrate_forearm(&mut self, wrist_neutral: &UnitQuaternion<f64>) {
        if let Some(elbow) = &mut self.elbow {
            elbow.forearm_in_tracker = wrist_neutral.inverse() * Vector3::x();
        }
    }

    /// The operator's elbow in the chest tracker's frame, estimated from the wrist tracker:
    /// the wrist position minus the forearm length along the calibrated forearm axis. None
    /// when elbow following is off.
    pub fn operator_elbow(&self, wrist_in_chest: &Isometry3<f64>) -> Option<Vector3<f64>> {
        let elbow = self.elbow.as_ref().filter(|elbow| elbow.estimate)?;
        let forearm = wrist_in_chest.rotation * elbow.forearm_in_tracker;
        Some(wrist_in_chest.translation.vector - forearm * self.settings.operator_forearm_length_m)
    }

    /// Where the robot's elbow joint should be (in the torso frame) for the operator's wrist:
    /// at the robot's upper-arm length from its shoulder, in the direction of the operator's
    /// elbow from the operator's shoulder (mapped into torso axes). None when elbow following
    /// is off or the estimate is degenerate.
    pub fn robot_elbow_goal(&self, wrist_in_chest: &Isometry3<f64>) -> Option<Vector3<f64>> {
        self.robot_elbow_goal_for(self.operator_elbow(wrist_in_chest)?)
    }

    /// Records an elbow tracker sample: the operator's elbow in the chest tracker's frame, from
    /// the tracker frame stamped `time_s` (operator clock, s). It is the elbow goal of the steps
    /// up to `[retarget] elbow_tracker_max_age_ms` later (by their frames' stamps).
    pub fn observe_elbow_tracker(&mut self, elbow_in_chest: Vector3<f64>, time_s: f64) {
        if elbow_in_chest.iter().all(|value| value.is_finite()) && time_s.is_finite() {
            self.elbow_tracker = Some((elbow_in_chest, time_s));
        }
    }

    /// The elbow tracker sample if it is fresh at `time_s`: not older than the configured
    /// maximum age and not from the future (a station clock that jumped back).
    fn fresh_elbow_tracker(&self, time_s: f64) -> Option<Vector3<f64>> {
        let (elbow, sampled_s) = self.elbow_tracker?;
        let age_ms = (time_s - sampled_s) * 1e3;
        let max_age_ms = self.settings.elbow_tracker_max_age_ms;
        (max_age_ms > 0.0 && (-1e-6..=max_age_ms + 1e-6).contains(&age_ms)).then_some(elbow)
    }

    /// The robot elbow goal (torso frame) for the operator's elbow at `operator_elbow` (chest
    /// tracker frame): the robot's upper-arm length from its shoulder, in the direction of the
    /// operator's upper arm. None when elbow following is off or the upper arm is degenerate.
    pub fn robot_elbow_goal_for(&self, operator_elbow: Vector3<f64>) -> Option<Vector3<f64>> {
        let elbow = self.elbow.as_ref()?;
        let calibration = self.retargeter.calibration();
        let upper_arm = operator_elbow - calibration.operator_shoulder;
        let length = upper_arm.norm();
        if !(length.is_finite() && length > 0.01) {
            return None;
        }
        let direction = calibration.chest_to_torso * (upper_arm / length);
        Some(calibration.robot_shoulder + direction * elbow.upper_arm_m)
    }

    /// Maps the operator wrist (in the chest tracker's frame), sampled at `time_s` (seconds on the
    /// operator's clock), to a target, then solves IK seeded with `current` (the measured joint
    /// positions), writing the solution into `out`. The look-ahead extrapolates the hand path
    /// from the recent samples to keep the elbow away from dead ends.
    pub fn step(
        &mut self,
        wrist_in_chest: &Isometry3<f64>,
        time_s: f64,
        current: &[f64],
        out: &mut [f64],
        stopwatch: &dyn Stopwatch,
    ) -> Result<ArmStep, ArmError> {
        let retargeted = self.retargeter.retarget(wrist_in_chest)?;
        let target_in_base = self.torso_to_base.inv_mul(&retargeted.target);
        let mut elbow_source = ElbowSource::None;
        if let Some(elbow) = &self.elbow {
            let tracked = self
                .fresh_elbow_tracker(time_s)
                .and_then(|operator_elbow| self.robot_elbow_goal_for(operator_elbow));
            let goal = match tracked {
                Some(point) => {
                    elbow_source = ElbowSource::Tracker;
                    Some(point)
                }
                None => {
                    let estimated = self.robot_elbow_goal(wrist_in_chest);
                    if estimated.is_some() {
                        elbow_source = ElbowSource::Estimate;
                    }
                    estimated
                }
            };
            let goal = goal.map(|point| PointGoal {
                joint: elbow.joint,
                point: self
                    .torso_to_base
                    .inverse_transform_point(&point.into())
                    .coords,
            });
            self.solver.set_point_goal(goal)?;
        }
        let report = self.lookahead.track(
            &mut self.solver,
            &target_in_base,
            time_s,
            current,
            out,
            stopwatch,
        )?;
        Ok(ArmStep {
            report,
            clamped: retargeted.clamped,
            target_in_torso: retargeted.target,
            elbow_source,
        })
    }

    /// The operator wrist pose (in the chest tracker's frame) that retargets onto `hand_in_torso`:
    /// the retargeting inverted, ignoring workspace clamping. Used to script operators that
    /// reach known robot poses, and by the tests.
    pub fn operator_wrist_for(&self, hand_in_torso: &Isometry3<f64>) -> Isometry3<f64> {
        let calibration = self.retargeter.calibration();
        let to_chest = calibration.chest_to_torso.inverse();
        let rotation = to_chest * hand_in_torso.rotation * calibration.wrist_to_hand.inverse();
        let position = calibration.operator_shoulder
            + to_chest
                * (hand_in_torso.translation.vector
                    - calibration.robot_shoulder
                    - calibration.position_offset)
                / calibration.scale;
        Isometry3::from_parts(Translation3::from(position), rotation)
    }

    /// Gives the arm its collision view (None: no avoidance); see `ik::CollisionModel::arm`.
    pub fn set_collision(&mut self, collision: Option<ArmCollision>) {
        self.solver.set_collision(collision);
    }

    /// This arm's collision shapes at `q`, in the torso frame, written to `out` (no
    /// allocation); nothing without a collision view.
    pub fn collision_shapes(&self, q: &[f64], out: &mut [Capsule]) {
        if let Some(collision) = self.solver.collision() {
            collision.posed_in_root(self.solver.chain(), q, out);
        }
    }

    /// The other arm's shapes (torso frame), as [`ArmController::collision_shapes`] gives them.
    pub fn set_other_arm(&mut self, shapes: &[Capsule]) {
        if let Some(collision) = self.solver.collision_mut() {
            collision.set_other_arms(shapes);
        }
    }

    /// Forward kinematics of the hand in the torso frame.
    pub fn hand_in_torso(&self, q: &[f64]) -> Result<Isometry3<f64>, ArmError> {
        Ok(self.torso_to_base * self.solver.chain().fk(q)?)
    }
}

#[cfg(test)]
mod tests;

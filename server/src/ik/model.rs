//! Serial kinematic chains read from URDF: chain extraction, joint limits, mimic joints,
//! forward kinematics and the analytic geometric Jacobian.
//!
//! A [`Chain`] is built once (this allocates) and is then evaluated without allocation.
//! Fixed joints are folded into the origin of the next movable joint (or into the tip offset),
//! so an evaluation touches only the movable joints.
//! Mimic joints inside the chain are not independent variables: each one follows its master
//! (`value = multiplier * master + offset`), and its Jacobian column is added, scaled by the
//! multiplier, to its master's column.

use std::collections::HashMap;

use nalgebra::{
    Isometry3, Matrix3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
};

/// The largest number of independent joint variables a chain may have.
///
/// Enough for a 7-DoF arm plus the two shoulder-girdle joints and one finger.
pub const MAX_DOF: usize = 10;

/// The largest number of movable joints (independent and mimic) in one chain.
pub const MAX_CHAIN_JOINTS: usize = 24;

/// A joint-space vector padded to [`MAX_DOF`]; entries past the chain's DoF are zero.
pub type JointVector = SVector<f64, MAX_DOF>;

/// A geometric Jacobian in the base frame (rows: linear x, y, z, angular x, y, z) padded to
/// [`MAX_DOF`] columns; columns past the chain's DoF are zero.
pub type Jacobian = SMatrix<f64, 6, MAX_DOF>;

/// Errors from reading a URDF or building and evaluating a chain.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The URDF text could not be parsed.
    #[error("cannot parse urdf: {0}")]
    Parse(String),
    /// A link name is not in the URDF.
    #[error("unknown link `{0}`")]
    UnknownLink(String),
    /// The tip is not a descendant of the base.
    #[error("link `{tip}` is not below link `{base}` in the kinematic tree")]
    NotConnected {
        /// Requested base link.
        base: String,
        /// Requested tip link.
        tip: String,
    },
    /// The chain has no movable joint.
    #[error("chain from `{base}` to `{tip}` has no movable joint")]
    NoMovableJoints {
        /// Requested base link.
        base: String,
        /// Requested tip link.
        tip: String,
    },
    /// The chain has more joints than the fixed-size solver supports.
    #[error("chain has {got} {what}, at most {max} are supported")]
    TooManyJoints {
        /// Which count overflowed.
        what: &'static str,
        /// The count found.
        got: usize,
        /// The supported maximum.
        max: usize,
    },
    /// A joint type the serial-chain model cannot represent (floating, planar, spherical).
    #[error("joint `{joint}` has unsupported type {kind}")]
    UnsupportedJointType {
        /// Joint name.
        joint: String,
        /// The URDF type.
        kind: String,
    },
    /// A joint axis of zero length or with non-finite components.
    #[error("joint `{0}` has an invalid axis")]
    InvalidAxis(String),
    /// Lower limit above upper limit, or a non-finite bound on a revolute/prismatic joint.
    #[error("joint `{joint}` has invalid limits [{lower}, {upper}]")]
    InvalidLimits {
        /// Joint name.
        joint: String,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A mimic joint in the chain whose master joint is not an independent joint of the chain.
    #[error("mimic joint `{joint}` follows `{master}`, which is not a movable joint of this chain")]
    MimicMasterOutsideChain {
        /// The mimic joint.
        joint: String,
        /// Its master.
        master: String,
    },
    /// Mimic joints that refer to each other in a loop, or a non-finite multiplier/offset.
    #[error("mimic relation of joint `{0}` is invalid")]
    InvalidMimic(String),
    /// Joint vector of the wrong length.
    #[error("expected {expected} joint values, got {got}")]
    WrongJointCount {
        /// The chain's DoF.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A NaN or infinite joint value.
    #[error("joint value {index} is not finite")]
    NonFiniteJoint {
        /// Index of the offending value.
        index: usize,
    },
    /// A joint index beyond the chain's movable joints.
    #[error("joint index {index} is not below the chain's {dof} movable joints")]
    JointIndex {
        /// Index given.
        index: usize,
        /// The chain's DoF.
        dof: usize,
    },
}

/// What kind of motion a movable joint makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum JointKind {
    /// Rotation about the axis, within limits.
    Revolute,
    /// Rotation about the axis without limits.
    Continuous,
    /// Translation along the axis, within limits.
    Prismatic,
}

/// Position limits of one joint variable (radians or metres).
/// Continuous joints have infinite bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

impl JointLimits {
    /// Whether `value` lies within the limits (inclusive).
    pub fn contains(&self, value: f64) -> bool {
        value >= self.lower && value <= self.upper
    }

    /// `value` moved into the limits.
    pub fn clamp(&self, value: f64) -> f64 {
        value.max(self.lower).min(self.upper)
    }

    /// Whether both bounds are finite.
    pub fn is_bounded(&self) -> bool {
        self.lower.is_finite() && self.upper.is_finite()
    }

    /// The bounds used for sampling: the limits when finite, else ±π around zero.
    pub fn sampling_range(&self) -> (f64, f64) {
        if self.is_bounded() {
            (self.lower, self.upper)
        } else {
            (
                self.lower.max(-std::f64::consts::PI),
                self.upper.min(std::f64::consts::PI),
            )
        }
    }
}

/// A mimic joint: `joint = multiplier * master + offset`.
#[derive(Debug, Clone, PartialEq)]
pub struct MimicRelation {
    /// The following joint.
    pub joint: String,
    /// The joint it follows.
    pub master: String,
    /// Gain on the master's value.
    pub multiplier: f64,
    /// Offset added (radians or metres).
    pub offset: f64,
}

impl MimicRelation {
    /// The mimic joint's value for the given master value.
    pub fn value(&self, master_value: f64) -> f64 {
        self.multiplier * master_value + self.offset
    }
}

/// A rigid transform as a rotation matrix and a translation (faster to compose than quaternions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Frame {
    pub(crate) rotation: Matrix3<f64>,
    pub(crate) translation: Vector3<f64>,
}

impl Frame {
    pub(crate) fn identity() -> Self {
        Frame {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    pub(crate) fn compose(&self, other: &Frame) -> Frame {
        Frame {
            rotation: self.rotation * other.rotation,
            translation: self.translation + self.rotation * other.translation,
        }
    }

    pub(crate) fn inverse(&self) -> Frame {
        Frame {
            rotation: self.rotation.transpose(),
            translation: -self.rotation.tr_mul(&self.translation),
        }
    }

    pub(crate) fn from_isometry(isometry: &Isometry3<f64>) -> Frame {
        Frame {
            rotation: *isometry.rotation.to_rotation_matrix().matrix(),
            translation: isometry.translation.vector,
        }
    }

    pub(crate) fn to_isometry(self) -> Isometry3<f64> {
        let rotation =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation));
        Isometry3::from_parts(Translation3::from(self.translation), rotation)
    }

    fn from_urdf_pose(pose: &urdf_rs::Pose) -> Frame {
        let [x, y, z] = pose.xyz.0;
        let [roll, pitch, yaw] = pose.rpy.0;
        Frame {
            rotation: *Rotation3::from_euler_angles(roll, pitch, yaw).matrix(),
            translation: Vector3::new(x, y, z),
        }
    }
}

/// One movable joint of a chain (independent or mimic).
#[derive(Debug, Clone)]
struct ChainJoint {
    /// Transform from the previous movable joint's moving frame (or the base) to this joint's frame.
    origin: Frame,
    /// Unit axis in this joint's frame.
    axis: Vector3<f64>,
    prismatic: bool,
    /// Index of the independent variable driving this joint.
    variable: usize,
    /// `joint value = multiplier * q[variable] + offset` (1 and 0 for an independent joint).
    multiplier: f64,
    offset: f64,
}

/// One joint's transform from its parent link to its child link ([`RobotModel::link_transforms`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkTransform {
    /// The parent link.
    pub parent: String,
    /// The child link.
    pub child: String,
    /// Child frame expressed in the parent frame.
    pub transform: Isometry3<f64>,
}

/// A parsed URDF, from which several chains and the mimic relations can be taken.
#[derive(Debug, Clone)]
pub struct RobotModel {
    robot: urdf_rs::Robot,
}

impl RobotModel {
    /// Parses URDF text.
    pub fn from_urdf_str(urdf: &str) -> Result<RobotModel, ModelError> {
        let robot = urdf_rs::read_from_string(urdf)
            .map_err(|error| ModelError::Parse(error.to_string()))?;
        Ok(RobotModel { robot })
    }

    /// Every mimic relation in the robot (for example all finger couplings of both hands).
    pub fn mimic_relations(&self) -> Vec<MimicRelation> {
        self.robot
            .joints
            .iter()
            .filter_map(|joint| {
                joint.mimic.as_ref().map(|mimic| MimicRelation {
                    joint: joint.name.clone(),
                    master: mimic.joint.clone(),
                    multiplier: mimic.multiplier.unwrap_or(1.0),
                    offset: mimic.offset.unwrap_or(0.0),
                })
            })
            .collect()
    }

    /// The parsed URDF.
    pub(crate) fn robot(&self) -> &urdf_rs::Robot {
        &self.robot
    }

    /// Names of all links.
    pub fn link_names(&self) -> Vec<String> {
        self.robot
            .links
            .iter()
            .map(|link| link.name.clone())
            .collect()
    }

    /// Every joint's transform from its parent link to its child link, with the joint positions
    /// `position(joint name)` (metres for prismatic joints; a joint without a position sits at 0,
    /// a mimic joint follows its master). For the whole robot's link tree (e.g. recordings).
    pub fn link_transforms(&self, position: impl Fn(&str) -> Option<f64>) -> Vec<LinkTransform> {
        let value = |joint: &urdf_rs::Joint| match &joint.mimic {
            Some(mimic) => {
                position(&mimic.joint).unwrap_or(0.0) * mimic.multiplier.unwrap_or(1.0)
                    + mimic.offset.unwrap_or(0.0)
            }
            None => position(&joint.name).unwrap_or(0.0),
        };
        self.robot
            .joints
            .iter()
            .map(|joint| {
                let origin = Frame::from_urdf_pose(&joint.origin);
                let [x, y, z] = joint.axis.xyz.0;
                let axis = Vector3::new(x, y, z);
                let axis = axis.try_normalize(1e-12).unwrap_or_else(Vector3::x);
                let q = value(joint);
                let q = if q.is_finite() { q } else { 0.0 };
                let motion = match joint.joint_type {
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Frame {
                        rotation: axis_rotation(&axis, q),
                        translation: Vector3::zeros(),
                    },
                    urdf_rs::JointType::Prismatic => Frame {
                        rotation: Matrix3::identity(),
                        translation: axis * q,
                    },
                    _ => Frame::identity(),
                };
                LinkTransform {
                    parent: joint.parent.link.clone(),
                    child: joint.child.link.clone(),
                    transform: origin.compose(&motion).to_isometry(),
                }
            })
            .collect()
    }

    /// The serial chain from link `base` to link `tip`.
    pub fn chain(&self, base: &str, tip: &str) -> Result<Chain, ModelError> {
        let has_link = |name: &str| {
            self.robot.links.iter().any(|link| link.name == name)
                || self
                    .robot
                    .joints
                    .iter()
                    .any(|joint| joint.parent.link == name || joint.child.link == name)
        };
        for name in [base, tip] {
            if !has_link(name) {
                return Err(ModelError::UnknownLink(name.to_owned()));
            }
        }
        let by_child: HashMap<&str, &urdf_rs::Joint> = self
            .robot
            .joints
            .iter()
            .map(|joint| (joint.child.link.as_str(), joint))
            .collect();

        // Walk from the tip up to the base.
        let mut path: Vec<&urdf_rs::Joint> = Vec::new();
        let mut link = tip;
        while link != base {
            let Some(joint) = by_child.get(link) else {
                return Err(ModelError::NotConnected {
                    base: base.to_owned(),
                    tip: tip.to_owned(),
                });
            };
            if path.len() > self.robot.joints.len() {
                return Err(ModelError::NotConnected {
                    base: base.to_owned(),
                    tip: tip.to_owned(),
                });
            }
            path.push(joint);
            link = joint.parent.link.as_str();
        }
        path.reverse();
        Chain::from_path(&self.robot, &path, base, tip)
    }
}

/// Derivative of a point by every joint variable (metres per unit).
pub(crate) type PointJacobian = SMatrix<f64, 3, MAX_DOF>;

/// Per movable joint of a chain: moving frame, axis and origin in the base frame
/// ([`Chain::poses`]).
#[derive(Debug, Clone)]
pub(crate) struct ChainPoses {
    pub(crate) frames: [Frame; MAX_CHAIN_JOINTS],
    pub(crate) axes: [Vector3<f64>; MAX_CHAIN_JOINTS],
    pub(crate) points: [Vector3<f64>; MAX_CHAIN_JOINTS],
}

impl ChainPoses {
    pub(crate) fn new() -> ChainPoses {
        ChainPoses {
            frames: [Frame::identity(); MAX_CHAIN_JOINTS],
            axes: [Vector3::zeros(); MAX_CHAIN_JOINTS],
            points: [Vector3::zeros(); MAX_CHAIN_JOINTS],
        }
    }
}

/// A serial kinematic chain between a base link and a tip link.
#[derive(Debug, Clone)]
pub struct Chain {
    base: String,
    tip: String,
    joints: Vec<ChainJoint>,
    tip_offset: Frame,
    joint_names: Vec<String>,
    kinds: Vec<JointKind>,
    limits: Vec<JointLimits>,
    mimics: Vec<MimicRelation>,
    lower: JointVector,
    upper: JointVector,
}

fn urdf_limits(joint: &urdf_rs::Joint) -> Result<JointLimits, ModelError> {
    let mut lower = joint.limit.lower;
    let mut upper = joint.limit.upper;
    if let Some(safety) = &joint.safety_controller {
        // As TRAC-IK does: the soft limits, where present, narrow the hard ones.
        lower = lower.max(safety.soft_lower_limit);
        upper = upper.min(safety.soft_upper_limit);
    }
    if lower.is_nan()
        || upper.is_nan()
        || lower > upper
        || lower == f64::INFINITY
        || upper == f64::NEG_INFINITY
    {
        return Err(ModelError::InvalidLimits {
            joint: joint.name.clone(),
            lower,
            upper,
        });
    }
    Ok(JointLimits { lower, upper })
}

impl Chain {
    /// Parses `urdf` and extracts the chain from link `base` to link `tip`.
    pub fn from_urdf_str(urdf: &str, base: &str, tip: &str) -> Result<Chain, ModelError> {
        RobotModel::from_urdf_str(urdf)?.chain(base, tip)
    }

    fn from_path(
        robot: &urdf_rs::Robot,
        path: &[&urdf_rs::Joint],
        base: &str,
        tip: &str,
    ) -> Result<Chain, ModelError> {
        use urdf_rs::JointType;
        let mut joints = Vec::new();
        let mut joint_names: Vec<String> = Vec::new();
        let mut kinds = Vec::new();
        let mut limits = Vec::new();
        let mut mimics = Vec::new();
        // Mimic joints in the chain, resolved after all independent joints are known.
        let mut pending_mimic: Vec<(usize, &urdf_rs::Joint)> = Vec::new();
        let mut accumulated = Frame::identity();
        for joint in path {
            let origin = accumulated.compose(&Frame::from_urdf_pose(&joint.origin));
            let kind = match joint.joint_type {
                JointType::Fixed => {
                    accumulated = origin;
                    continue;
                }
                JointType::Revolute => JointKind::Revolute,
                JointType::Continuous => JointKind::Continuous,
                JointType::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(ModelError::UnsupportedJointType {
                        joint: joint.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            accumulated = Frame::identity();
            let axis = Vector3::from(joint.axis.xyz.0);
            let norm = axis.norm();
            if !norm.is_finite() || norm < 1e-9 {
                return Err(ModelError::InvalidAxis(joint.name.clone()));
            }
            let joint_limits = match kind {
                JointKind::Continuous => JointLimits {
                    lower: f64::NEG_INFINITY,
                    upper: f64::INFINITY,
                },
                _ => urdf_limits(joint)?,
            };
            let chain_joint = ChainJoint {
                origin,
                axis: axis / norm,
                prismatic: kind == JointKind::Prismatic,
                variable: 0,
                multiplier: 1.0,
                offset: 0.0,
            };
            if joint.mimic.is_some() {
                pending_mimic.push((joints.len(), joint));
            } else {
                let mut chain_joint = chain_joint.clone();
                chain_joint.variable = joint_names.len();
                joint_names.push(joint.name.clone());
                kinds.push(kind);
                limits.push(joint_limits);
                joints.push(chain_joint);
                continue;
            }
            joints.push(chain_joint);
        }
        for (joint_idx, joint) in pending_mimic {
            let (master, multiplier, offset) = resolve_mimic(robot, joint)?;
            let Some(variable) = joint_names.iter().position(|name| *name == master) else {
                return Err(ModelError::MimicMasterOutsideChain {
                    joint: joint.name.clone(),
                    master,
                });
            };
            // The follower's own limits narrow the master's range.
            if joint.joint_type != urdf_rs::JointType::Continuous && multiplier != 0.0 {
                let follower = urdf_limits(joint)?;
                let a = (follower.lower - offset) / multiplier;
                let b = (follower.upper - offset) / multiplier;
                let master_limits = &mut limits[variable];
                master_limits.lower = master_limits.lower.max(a.min(b));
                master_limits.upper = master_limits.upper.min(a.max(b));
                if master_limits.lower > master_limits.upper {
                    return Err(ModelError::InvalidLimits {
                        joint: joint.name.clone(),
                        lower: master_limits.lower,
                        upper: master_limits.upper,
                    });
                }
            }
            let chain_joint = &mut joints[joint_idx];
            chain_joint.variable = variable;
            chain_joint.multiplier = multiplier;
            chain_joint.offset = offset;
            mimics.push(MimicRelation {
                joint: joint.name.clone(),
                master,
                multiplier,
                offset,
            });
        }
        if joint_names.is_empty() {
            return Err(ModelError::NoMovableJoints {
                base: base.to_owned(),
                tip: tip.to_owned(),
            });
        }
        if joint_names.len() > MAX_DOF {
            return Err(ModelError::TooManyJoints {
                what: "independent joints",
                got: joint_names.len(),
                max: MAX_DOF,
            });
        }
        if joints.len() > MAX_CHAIN_JOINTS {
            return Err(ModelError::TooManyJoints {
                what: "movable joints",
                got: joints.len(),
                max: MAX_CHAIN_JOINTS,
            });
        }
        let mut lower = JointVector::zeros();
        let mut upper = JointVector::zeros();
        for (joint_idx, joint_limits) in limits.iter().enumerate() {
            lower[joint_idx] = joint_limits.lower;
            upper[joint_idx] = joint_limits.upper;
        }
        Ok(Chain {
            base: base.to_owned(),
            tip: tip.to_owned(),
            joints,
            tip_offset: accumulated,
            joint_names,
            kinds,
            limits,
            mimics,
            lower,
            upper,
        })
    }

    /// Name of the base link.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Name of the tip link.
    pub fn tip(&self) -> &str {
        &self.tip
    }

    /// Number of independent joint variables.
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }

    /// Names of the independent joints, in chain order (base to tip). This is the order of every
    /// joint vector the chain and the solvers take and return.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// Kinds of the independent joints, in chain order.
    pub fn joint_kinds(&self) -> &[JointKind] {
        &self.kinds
    }

    /// Limits of the independent joints, in chain order (soft limits where the URDF has them,
    /// narrowed by the limits of any mimic follower in the chain).
    pub fn limits(&self) -> &[JointLimits] {
        &self.limits
    }

    /// The mimic joints inside this chain and whom they follow.
    pub fn mimic_relations(&self) -> &[MimicRelation] {
        &self.mimics
    }

    /// Middle of the limits (zero for continuous joints).
    pub fn mid_limits(&self) -> JointVector {
        let mut mid = JointVector::zeros();
        for (joint_idx, joint_limits) in self.limits.iter().enumerate() {
            mid[joint_idx] = if joint_limits.is_bounded() {
                0.5 * (joint_limits.lower + joint_limits.upper)
            } else {
                0.0
            };
        }
        mid
    }

    pub(crate) fn lower(&self) -> &JointVector {
        &self.lower
    }

    pub(crate) fn upper(&self) -> &JointVector {
        &self.upper
    }

    /// Checks the length and finiteness of `q` and copies it into a padded vector.
    pub fn joint_vector(&self, q: &[f64]) -> Result<JointVector, ModelError> {
        if q.len() != self.dof() {
            return Err(ModelError::WrongJointCount {
                expected: self.dof(),
                got: q.len(),
            });
        }
        let mut vector = JointVector::zeros();
        for (index, value) in q.iter().enumerate() {
            if !value.is_finite() {
                return Err(ModelError::NonFiniteJoint { index });
            }
            vector[index] = *value;
        }
        Ok(vector)
    }

    /// Pose of the tip link in the base frame.
    pub fn fk(&self, q: &[f64]) -> Result<Isometry3<f64>, ModelError> {
        let vector = self.joint_vector(q)?;
        Ok(self.fk_frame(&vector).to_isometry())
    }

    /// Pose of the tip in the base frame and the geometric Jacobian (base frame, reference
    /// point at the tip origin).
    pub fn fk_with_jacobian(
        &self,
        q: &[f64],
        jacobian: &mut Jacobian,
    ) -> Result<Isometry3<f64>, ModelError> {
        let vector = self.joint_vector(q)?;
        Ok(self.fk_jacobian_frame(&vector, jacobian).to_isometry())
    }

    #[inline]
    fn joint_motion(joint: &ChainJoint, value: f64) -> Frame {
        if joint.prismatic {
            Frame {
                rotation: Matrix3::identity(),
                translation: joint.axis * value,
            }
        } else {
            Frame {
                rotation: axis_rotation(&joint.axis, value),
                translation: Vector3::zeros(),
            }
        }
    }

    /// Forward kinematics on a padded vector (no checks, no allocation).
    pub(crate) fn fk_frame(&self, q: &JointVector) -> Frame {
        let mut frame = Frame::identity();
        for joint in &self.joints {
            let value = joint.multiplier * q[joint.variable] + joint.offset;
            frame = frame
                .compose(&joint.origin)
                .compose(&Self::joint_motion(joint, value));
        }
        frame.compose(&self.tip_offset)
    }

    /// The origin of movable joint `variable` (a point on its axis, for example the elbow) in
    /// the base frame.
    pub fn joint_point(&self, q: &[f64], variable: usize) -> Result<Vector3<f64>, ModelError> {
        let vector = self.joint_vector(q)?;
        let mut jacobian = Jacobian::zeros();
        self.joint_point_jacobian(&vector, variable, &mut jacobian)
            .ok_or(ModelError::JointIndex {
                index: variable,
                dof: self.dof(),
            })
    }

    /// The origin of movable joint `variable` in the base frame and, in the first three rows of
    /// `jacobian`, its derivative by every joint (no allocation). None if `variable` is not a
    /// joint of the chain.
    pub(crate) fn joint_point_jacobian(
        &self,
        q: &JointVector,
        variable: usize,
        jacobian: &mut Jacobian,
    ) -> Option<Vector3<f64>> {
        let mut axes = [Vector3::zeros(); MAX_CHAIN_JOINTS];
        let mut points = [Vector3::zeros(); MAX_CHAIN_JOINTS];
        let mut frame = Frame::identity();
        let mut point = None;
        let mut before = 0;
        for (joint_idx, joint) in self.joints.iter().enumerate() {
            frame = frame.compose(&joint.origin);
            if joint.variable == variable {
                point = Some(frame.translation);
                before = joint_idx;
                break;
            }
            axes[joint_idx] = frame.rotation * joint.axis;
            points[joint_idx] = frame.translation;
            let value = joint.multiplier * q[joint.variable] + joint.offset;
            frame = frame.compose(&Self::joint_motion(joint, value));
        }
        let point = point?;
        jacobian.fill(0.0);
        for (joint_idx, joint) in self.joints[..before].iter().enumerate() {
            let axis = axes[joint_idx];
            let linear = if joint.prismatic {
                axis
            } else {
                axis.cross(&(point - points[joint_idx]))
            };
            let mut column = jacobian.column_mut(joint.variable);
            for row in 0..3 {
                column[row] += joint.multiplier * linear[row];
            }
        }
        Some(point)
    }

    /// Every movable joint's moving frame (after its motion), axis and origin in the base frame
    /// at `q` (no checks, no allocation); for the collision model's link poses and point
    /// Jacobians.
    pub(crate) fn poses(&self, q: &JointVector, poses: &mut ChainPoses) {
        let mut frame = Frame::identity();
        for (joint_idx, joint) in self.joints.iter().enumerate() {
            frame = frame.compose(&joint.origin);
            poses.axes[joint_idx] = frame.rotation * joint.axis;
            poses.points[joint_idx] = frame.translation;
            let value = joint.multiplier * q[joint.variable] + joint.offset;
            frame = frame.compose(&Self::joint_motion(joint, value));
            poses.frames[joint_idx] = frame;
        }
    }

    /// The [`Chain::poses`] index of the last movable joint driven by `variable`.
    pub(crate) fn moving_index_of_variable(&self, variable: usize) -> usize {
        self.joints
            .iter()
            .rposition(|joint| joint.variable == variable)
            .unwrap_or(0)
    }

    /// The derivative by every variable of `point` (base frame) carried rigidly by the moving
    /// frame of joint `last` (an index of [`Chain::poses`]); `poses` at the same `q`.
    pub(crate) fn attached_point_jacobian(
        &self,
        poses: &ChainPoses,
        last: usize,
        point: &Vector3<f64>,
    ) -> PointJacobian {
        let mut jacobian = PointJacobian::zeros();
        for (joint_idx, joint) in self.joints[..=last].iter().enumerate() {
            let axis = poses.axes[joint_idx];
            let linear = if joint.prismatic {
                axis
            } else {
                axis.cross(&(point - poses.points[joint_idx]))
            };
            let mut column = jacobian.column_mut(joint.variable);
            column += linear * joint.multiplier;
        }
        jacobian
    }

    /// Forward kinematics and Jacobian on a padded vector (no checks, no allocation).
    pub(crate) fn fk_jacobian_frame(&self, q: &JointVector, jacobian: &mut Jacobian) -> Frame {
        let mut axes = [Vector3::zeros(); MAX_CHAIN_JOINTS];
        let mut points = [Vector3::zeros(); MAX_CHAIN_JOINTS];
        let mut frame = Frame::identity();
        for (joint_idx, joint) in self.joints.iter().enumerate() {
            frame = frame.compose(&joint.origin);
            axes[joint_idx] = frame.rotation * joint.axis;
            points[joint_idx] = frame.translation;
            let value = joint.multiplier * q[joint.variable] + joint.offset;
            frame = frame.compose(&Self::joint_motion(joint, value));
        }
        let tip = frame.compose(&self.tip_offset);
        jacobian.fill(0.0);
        for (joint_idx, joint) in self.joints.iter().enumerate() {
            let axis = axes[joint_idx];
            let (linear, angular) = if joint.prismatic {
                (axis, Vector3::zeros())
            } else {
                (axis.cross(&(tip.translation - points[joint_idx])), axis)
            };
            let mut column = jacobian.column_mut(joint.variable);
            for row in 0..3 {
                column[row] += joint.multiplier * linear[row];
                column[row + 3] += joint.multiplier * angular[row];
            }
        }
        tip
    }
}

/// Follows a chain of mimic relations to an independent joint.
fn resolve_mimic(
    robot: &urdf_rs::Robot,
    joint: &urdf_rs::Joint,
) -> Result<(String, f64, f64), ModelError> {
    let mut multiplier = 1.0;
    let mut offset = 0.0;
    let mut current = joint;
    for _ in 0..=robot.joints.len() {
        let Some(mimic) = &current.mimic else {
            return Ok((current.name.clone(), multiplier, offset));
        };
        let step_multiplier = mimic.multiplier.unwrap_or(1.0);
        let step_offset = mimic.offset.unwrap_or(0.0);
        if !step_multiplier.is_finite() || !step_offset.is_finite() {
            return Err(ModelError::InvalidMimic(joint.name.clone()));
        }
        // current = m * master + o, and the accumulated value = multiplier * current + offset.
        offset += multiplier * step_offset;
        multiplier *= step_multiplier;
        let Some(master) = robot
            .joints
            .iter()
            .find(|candidate| candidate.name == mimic.joint)
        else {
            return Err(ModelError::MimicMasterOutsideChain {
                joint: joint.name.clone(),
                master: mimic.joint.clone(),
            });
        };
        current = master;
    }
    Err(ModelError::InvalidMimic(joint.name.clone()))
}

/// Rotation by `angle` about the unit `axis` (Rodrigues' formula).
#[inline]
pub(crate) fn axis_rotation(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (sin, cos) = angle.sin_cos();
    let versine = 1.0 - cos;
    let (x, y, z) = (axis.x, axis.y, axis.z);
    Matrix3::new(
        cos + x * x * versine,
        x * y * versine - z * sin,
        x * z * versine + y * sin,
        y * x * versine + z * sin,
        cos + y * y * versine,
        y * z * versine - x * sin,
        z * x * versine - y * sin,
        z * y * versine + x * sin,
        cos + z * z * versine,
    )
}

#[cfg(test)]
pub(crate) mod tests;

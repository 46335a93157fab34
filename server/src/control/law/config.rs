//! The control law's configuration: the flat joint list and every safety threshold.
//!
//! [`LawSettings`] holds plain values (the lead's `server::config` fills it from
//! `config/robot.toml`); [`LawConfig::new`] validates it once at startup, so a step never
//! meets a bad limit.
//! Defaults are the values written in `docs/safety.md`.

#[cfg(test)]
mod tests;

use std::collections::HashSet;

use super::face::FaceTerm;
use super::hands::{HandCalibration, HandChannel};
use super::head::NeckAxis;
use super::health::DerateConfig;
use super::pedals::BaseMapping;
use super::watchdog::WatchdogConfig;

/// Largest number of joints one arm's IK solution may carry.
pub const MAX_IK_JOINTS: usize = 16;

/// The face weight names the protocol sends, in a suggested index order.
pub const DEFAULT_FACE_WEIGHT_NAMES: [&str; 10] = [
    "jaw_open",
    "lip_corner_left",
    "lip_corner_right",
    "lip_pucker",
    "blink_left",
    "blink_right",
    "brow_left",
    "brow_right",
    "gaze_yaw",
    "gaze_pitch",
];

/// Left or right.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// Left.
    Left,
    /// Right.
    Right,
}

impl Side {
    /// Both sides in index order.
    pub const ALL: [Side; 2] = [Side::Left, Side::Right];

    /// 0 for left, 1 for right.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// An operator input stream with its own watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// Body trackers (drive the arms through IK).
    Trackers,
    /// Headset orientation (drives the neck).
    Hmd,
    /// Gloves (drive the hands).
    Gloves,
    /// Foot pedals (drive the base).
    Pedals,
    /// Face tracking (drives the face motors).
    Face,
}

impl Stream {
    /// Number of streams.
    pub const COUNT: usize = 5;
    /// All streams in index order.
    pub const ALL: [Stream; Self::COUNT] = [
        Self::Trackers,
        Self::Hmd,
        Self::Gloves,
        Self::Pedals,
        Self::Face,
    ];

    /// Index into per-stream arrays.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// The body part a joint belongs to (for status and hardware mapping).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointGroup {
    /// Left arm.
    LeftArm,
    /// Right arm.
    RightArm,
    /// Left hand.
    LeftHand,
    /// Right hand.
    RightHand,
    /// Neck.
    Head,
    /// Face and lips.
    Face,
    /// Shoulder girdle.
    Girdle,
}

/// Where a joint's desired position comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum JointSource {
    /// Entry `index` of one arm's IK solution (stream: trackers).
    Ik {
        /// Which arm.
        side: Side,
        /// Index into `IkTarget::positions_rad`.
        index: usize,
    },
    /// One glove channel (stream: gloves).
    Hand {
        /// Which hand.
        side: Side,
        /// Which glove channel.
        channel: HandChannel,
        /// Target at normalized flexion 0 (rad).
        open_rad: f64,
        /// Target at normalized flexion 1 (rad).
        closed_rad: f64,
    },
    /// One neck axis: `gain · angle + offset_rad` (stream: hmd).
    Neck {
        /// Which axis.
        axis: NeckAxis,
        /// Gain (negative flips the direction).
        gain: f64,
        /// Offset (rad).
        offset_rad: f64,
    },
    /// A face motor: `offset_rad + Σ gain_rad · weight` (stream: face).
    Face {
        /// The terms of the linear combination.
        terms: Vec<FaceTerm>,
        /// Offset (rad).
        offset_rad: f64,
    },
    /// Not driven by the operator: goes to and stays at the rest pose (no stream).
    Fixed,
}

impl JointSource {
    /// The stream that drives this source, if any.
    pub fn stream(&self) -> Option<Stream> {
        match self {
            Self::Ik { .. } => Some(Stream::Trackers),
            Self::Hand { .. } => Some(Stream::Gloves),
            Self::Neck { .. } => Some(Stream::Hmd),
            Self::Face { .. } => Some(Stream::Face),
            Self::Fixed => None,
        }
    }
}

/// One joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointConfig {
    /// Unique name (the hardware config's name).
    pub name: String,
    /// Body part.
    pub group: JointGroup,
    /// Where the desired position comes from.
    pub source: JointSource,
    /// Lower position limit (rad).
    pub lower_rad: f64,
    /// Upper position limit (rad).
    pub upper_rad: f64,
    /// Velocity limit (rad/s).
    pub max_velocity_rad_s: f64,
    /// Acceleration limit (rad/s²).
    pub max_acceleration_rad_s2: f64,
    /// Rest (park) pose (rad), inside the limits.
    pub rest_rad: f64,
    /// The servo reports its position; without it (PWM servos) the last command stands in.
    pub has_feedback: bool,
}

/// What an actuator does in a stop state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TorquePolicy {
    /// Torque stays on and the joint holds its position.
    Hold,
    /// Torque off (limp); the command tracks the measured position.
    Off,
}

/// Torque policy per stop state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TorquePolicies {
    /// Before the first operator (mode `Idle`).
    pub idle: TorquePolicy,
    /// While the e-stop is latched.
    pub estop: TorquePolicy,
    /// Once parked at the rest pose.
    pub parked: TorquePolicy,
    /// A joint disabled by over-temperature, overload or a driver fault.
    pub disabled_joint: TorquePolicy,
}

impl Default for TorquePolicies {
    fn default() -> Self {
        Self {
            idle: TorquePolicy::Hold,
            estop: TorquePolicy::Hold,
            parked: TorquePolicy::Hold,
            disabled_joint: TorquePolicy::Off,
        }
    }
}

/// The soft-start ramp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftStartConfig {
    /// Ramp duration (µs); mode `SoftStart` lasts this long.
    pub duration_us: u64,
    /// Velocity scale at the start of the ramp, in (0, 1]; it rises linearly to 1.
    pub initial_velocity_scale: f64,
}

impl Default for SoftStartConfig {
    fn default() -> Self {
        Self {
            duration_us: 2_000_000,
            initial_velocity_scale: 0.1,
        }
    }
}

/// Parking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParkConfig {
    /// Velocity scale while parking, in (0, 1].
    pub velocity_scale: f64,
    /// A joint is at rest when its command is this close to the rest pose and stopped (rad).
    pub tolerance_rad: f64,
}

impl Default for ParkConfig {
    fn default() -> Self {
        Self {
            velocity_scale: 0.25,
            tolerance_rad: 0.01,
        }
    }
}

/// Everything the control law is configured with (unvalidated).
#[derive(Debug, Clone, PartialEq)]
pub struct LawSettings {
    /// The flat joint list; output index = position in this list.
    pub joints: Vec<JointConfig>,
    /// Face weight names; `StepInputs::face_weights` follows this order.
    pub face_weight_names: Vec<String>,
    /// Glove calibration per hand, indexed by [`Side::index`].
    pub hands: [HandCalibration; 2],
    /// Watchdog thresholds per stream, indexed by [`Stream::index`].
    pub watchdogs: [WatchdogConfig; Stream::COUNT],
    /// Soft start.
    pub soft_start: SoftStartConfig,
    /// Parking.
    pub park: ParkConfig,
    /// Derating.
    pub derate: DerateConfig,
    /// Torque policies.
    pub torque: TorquePolicies,
    /// Pedal mapping and base limits.
    pub base: BaseMapping,
    /// Steps longer than this integrate only this much motion (µs).
    pub max_step_dt_us: u64,
}

impl LawSettings {
    /// Settings with the given joints and face weights and every other value at its default.
    pub fn with_joints(joints: Vec<JointConfig>, face_weight_names: Vec<String>) -> Self {
        Self {
            joints,
            face_weight_names,
            hands: Default::default(),
            watchdogs: [WatchdogConfig::default(); Stream::COUNT],
            soft_start: SoftStartConfig::default(),
            park: ParkConfig::default(),
            derate: DerateConfig::default(),
            torque: TorquePolicies::default(),
            base: BaseMapping::default(),
            max_step_dt_us: 50_000,
        }
    }
}

/// A configuration error, found once at startup.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LawConfigError {
    /// The joint list is empty.
    #[error("no joints configured")]
    NoJoints,
    /// A joint has an empty name.
    #[error("joint {joint_idx} has an empty name")]
    EmptyJointName {
        /// Position in the joint list.
        joint_idx: usize,
    },
    /// Two joints share a name.
    #[error("duplicate joint name {name:?}")]
    DuplicateJointName {
        /// The name.
        name: String,
    },
    /// A joint's numeric field is out of range.
    #[error("joint {joint:?}: {field} = {value} is invalid: {reason}")]
    InvalidJointValue {
        /// Joint name.
        joint: String,
        /// Field name.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// An IK source index is too large.
    #[error("joint {joint:?}: ik index {index} is out of range (max {max})")]
    IkIndexOutOfRange {
        /// Joint name.
        joint: String,
        /// The index.
        index: usize,
        /// The largest allowed index.
        max: usize,
    },
    /// A face term names a weight index that does not exist.
    #[error("joint {joint:?}: face weight index {index} is out of range ({n_weights} weights)")]
    FaceWeightOutOfRange {
        /// Joint name.
        joint: String,
        /// The index.
        index: usize,
        /// Number of configured weights.
        n_weights: usize,
    },
    /// Two face weights share a name, or one is empty.
    #[error("face weight name {name:?} is empty or duplicated")]
    BadFaceWeightName {
        /// The name.
        name: String,
    },
    /// A glove calibration curve is malformed.
    #[error("{side:?} hand, {channel:?} curve: {reason}")]
    InvalidCurve {
        /// Which hand.
        side: Side,
        /// Which channel.
        channel: HandChannel,
        /// What is wrong.
        reason: &'static str,
    },
    /// A global numeric setting is out of range.
    #[error("{field} = {value} is invalid: {reason}")]
    InvalidValue {
        /// Field name.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
}

/// Validated settings; the only form [`super::step`] accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct LawConfig {
    settings: LawSettings,
    ik_len: [usize; 2],
}

impl LawConfig {
    /// Validates `settings`.
    pub fn new(settings: LawSettings) -> Result<Self, LawConfigError> {
        validate(&settings)?;
        let mut ik_len = [0; 2];
        for joint in &settings.joints {
            if let JointSource::Ik { side, index } = joint.source {
                ik_len[side.index()] = ik_len[side.index()].max(index + 1);
            }
        }
        Ok(Self { settings, ik_len })
    }

    /// How many leading entries of one arm's IK solution the joints use.
    pub fn ik_len(&self, side: Side) -> usize {
        self.ik_len[side.index()]
    }

    /// The validated settings.
    pub fn settings(&self) -> &LawSettings {
        &self.settings
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.settings.joints.len()
    }

    /// The joints.
    pub fn joints(&self) -> &[JointConfig] {
        &self.settings.joints
    }

    /// Index of the joint called `name`.
    pub fn joint_idx(&self, name: &str) -> Option<usize> {
        self.settings
            .joints
            .iter()
            .position(|joint| joint.name == name)
    }

    /// Index of the face weight called `name`.
    pub fn face_weight_idx(&self, name: &str) -> Option<usize> {
        self.settings
            .face_weight_names
            .iter()
            .position(|weight| weight == name)
    }
}

fn check(
    ok: bool,
    field: &'static str,
    value: f64,
    reason: &'static str,
) -> Result<(), LawConfigError> {
    if ok {
        Ok(())
    } else {
        Err(LawConfigError::InvalidValue {
            field,
            value,
            reason,
        })
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), LawConfigError> {
    check(
        value.is_finite() && value > 0.0,
        field,
        value,
        "must be finite and > 0",
    )
}

fn unit_scale(field: &'static str, value: f64) -> Result<(), LawConfigError> {
    check(
        value.is_finite() && value > 0.0 && value <= 1.0,
        field,
        value,
        "must be in (0, 1]",
    )
}

fn validate(settings: &LawSettings) -> Result<(), LawConfigError> {
    if settings.joints.is_empty() {
        return Err(LawConfigError::NoJoints);
    }
    let mut weight_names = HashSet::new();
    for name in &settings.face_weight_names {
        if name.is_empty() || !weight_names.insert(name.as_str()) {
            return Err(LawConfigError::BadFaceWeightName { name: name.clone() });
        }
    }
    let mut joint_names = HashSet::new();
    for (joint_idx, joint) in settings.joints.iter().enumerate() {
        if joint.name.is_empty() {
            return Err(LawConfigError::EmptyJointName { joint_idx });
        }
        if !joint_names.insert(joint.name.as_str()) {
            return Err(LawConfigError::DuplicateJointName {
                name: joint.name.clone(),
            });
        }
        validate_joint(joint, settings.face_weight_names.len())?;
    }
    for side in Side::ALL {
        for channel in HandChannel::ALL {
            validate_curve(&settings.hands[side.index()].curves[channel.index()].points).map_err(
                |reason| LawConfigError::InvalidCurve {
                    side,
                    channel,
                    reason,
                },
            )?;
        }
    }
    for watchdog in &settings.watchdogs {
        check(
            watchdog.hold_after_us > 0,
            "watchdog.hold_after_us",
            watchdog.hold_after_us as f64,
            "must be > 0",
        )?;
        check(
            watchdog.park_after_us > watchdog.hold_after_us,
            "watchdog.park_after_us",
            watchdog.park_after_us as f64,
            "must be > hold_after_us",
        )?;
    }
    unit_scale(
        "soft_start.initial_velocity_scale",
        settings.soft_start.initial_velocity_scale,
    )?;
    unit_scale("park.velocity_scale", settings.park.velocity_scale)?;
    positive("park.tolerance_rad", settings.park.tolerance_rad)?;
    validate_derate(&settings.derate)?;
    validate_base(&settings.base)?;
    check(
        settings.max_step_dt_us > 0,
        "max_step_dt_us",
        settings.max_step_dt_us as f64,
        "must be > 0",
    )
}

fn validate_joint(joint: &JointConfig, n_weights: usize) -> Result<(), LawConfigError> {
    let invalid =
        |field: &'static str, value: f64, reason: &'static str| LawConfigError::InvalidJointValue {
            joint: joint.name.clone(),
            field,
            value,
            reason,
        };
    for (field, value) in [
        ("lower_rad", joint.lower_rad),
        ("upper_rad", joint.upper_rad),
    ] {
        if !value.is_finite() {
            return Err(invalid(field, value, "must be finite"));
        }
    }
    if joint.lower_rad >= joint.upper_rad {
        return Err(invalid("upper_rad", joint.upper_rad, "must be > lower_rad"));
    }
    for (field, value) in [
        ("max_velocity_rad_s", joint.max_velocity_rad_s),
        ("max_acceleration_rad_s2", joint.max_acceleration_rad_s2),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(invalid(field, value, "must be finite and > 0"));
        }
    }
    if !(joint.rest_rad >= joint.lower_rad && joint.rest_rad <= joint.upper_rad) {
        return Err(invalid(
            "rest_rad",
            joint.rest_rad,
            "must be within the limits",
        ));
    }
    match &joint.source {
        JointSource::Ik { index, .. } => {
            if *index >= MAX_IK_JOINTS {
                return Err(LawConfigError::IkIndexOutOfRange {
                    joint: joint.name.clone(),
                    index: *index,
                    max: MAX_IK_JOINTS - 1,
                });
            }
        }
        JointSource::Hand {
            open_rad,
            closed_rad,
            ..
        } => {
            for (field, value) in [("open_rad", *open_rad), ("closed_rad", *closed_rad)] {
                if !value.is_finite() {
                    return Err(invalid(field, value, "must be finite"));
                }
            }
        }
        JointSource::Neck {
            gain, offset_rad, ..
        } => {
            for (field, value) in [("gain", *gain), ("offset_rad", *offset_rad)] {
                if !value.is_finite() {
                    return Err(invalid(field, value, "must be finite"));
                }
            }
        }
        JointSource::Face { terms, offset_rad } => {
            if !offset_rad.is_finite() {
                return Err(invalid("offset_rad", *offset_rad, "must be finite"));
            }
            for term in terms {
                if term.weight_idx >= n_weights {
                    return Err(LawConfigError::FaceWeightOutOfRange {
                        joint: joint.name.clone(),
                        index: term.weight_idx,
                        n_weights,
                    });
                }
                if !term.gain_rad.is_finite() {
                    return Err(invalid("gain_rad", term.gain_rad, "must be finite"));
                }
            }
        }
        JointSource::Fixed => {}
    }
    Ok(())
}

fn validate_curve(points: &[(f64, f64)]) -> Result<(), &'static str> {
    if points.len() < 2 {
        return Err("needs at least two points");
    }
    if points
        .iter()
        .any(|&(raw, normalized)| !raw.is_finite() || !(0.0..=1.0).contains(&normalized))
    {
        return Err("raw values must be finite and normalized values in [0, 1]");
    }
    if points.windows(2).any(|pair| pair[0].0 >= pair[1].0) {
        return Err("raw values must be strictly increasing");
    }
    Ok(())
}

fn validate_derate(derate: &DerateConfig) -> Result<(), LawConfigError> {
    check(
        derate.temp_warn_c.is_finite(),
        "derate.temp_warn_c",
        derate.temp_warn_c,
        "must be finite",
    )?;
    check(
        derate.temp_critical_c.is_finite() && derate.temp_critical_c > derate.temp_warn_c,
        "derate.temp_critical_c",
        derate.temp_critical_c,
        "must be > temp_warn_c",
    )?;
    check(
        derate.temp_hysteresis_c.is_finite() && derate.temp_hysteresis_c >= 0.0,
        "derate.temp_hysteresis_c",
        derate.temp_hysteresis_c,
        "must be >= 0",
    )?;
    unit_scale(
        "derate.reduced_velocity_scale",
        derate.reduced_velocity_scale,
    )?;
    positive("derate.load_warn", derate.load_warn)?;
    check(
        derate.load_critical.is_finite() && derate.load_critical > derate.load_warn,
        "derate.load_critical",
        derate.load_critical,
        "must be > load_warn",
    )?;
    check(
        derate.load_hysteresis.is_finite()
            && derate.load_hysteresis >= 0.0
            && derate.load_hysteresis < derate.load_warn,
        "derate.load_hysteresis",
        derate.load_hysteresis,
        "must be in [0, load_warn)",
    )
}

fn validate_base(base: &BaseMapping) -> Result<(), LawConfigError> {
    for axis in &base.axes {
        check(
            (0.0..1.0).contains(&axis.deadband),
            "base.axes.deadband",
            axis.deadband,
            "must be in [0, 1)",
        )?;
        check(
            axis.linear_m_s.is_finite(),
            "base.axes.linear_m_s",
            axis.linear_m_s,
            "must be finite",
        )?;
        check(
            axis.angular_rad_s.is_finite(),
            "base.axes.angular_rad_s",
            axis.angular_rad_s,
            "must be finite",
        )?;
    }
    positive("base.max_linear_m_s", base.max_linear_m_s)?;
    positive("base.max_angular_rad_s", base.max_angular_rad_s)?;
    positive("base.max_linear_acc_m_s2", base.max_linear_acc_m_s2)?;
    positive("base.max_angular_acc_rad_s2", base.max_angular_acc_rad_s2)
}

//! Messages the operator station sends to the robot.
//!
//! Streams: trackers, HMD pose, gloves, pedals, face, audio (binary, see [`crate::media`]),
//! hello/heartbeat, calibration and command requests.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::geometry::{Pose, check_position, check_quaternion};
use crate::header::Header;
use crate::validate::{ValidationError, check_identifier, check_len, check_range};

/// One tracked point: pose in the operator's tracking space and whether the tracker sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct TrackerPose {
    /// Position `[x, y, z]` in metres in the tracking space.
    pub position: [f64; 3],
    /// Orientation as a unit quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// False when the tracking system has lost this tracker; its pose is then ignored.
    pub valid: bool,
}

impl TrackerPose {
    /// The tracked pose.
    pub fn pose(&self) -> Pose {
        Pose {
            position: self.position,
            orientation: self.orientation,
        }
    }

    fn validate(
        &self,
        position: &'static str,
        orientation: &'static str,
    ) -> Result<(), ValidationError> {
        check_position(position, &self.position)?;
        check_quaternion(orientation, &self.orientation)
    }
}

/// The body trackers (chest, left wrist, right wrist and, since 1.2, optional elbows), sampled
/// together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct TrackerFrame {
    /// Common header.
    pub header: Header,
    /// Chest tracker: the reference frame of both wrists.
    pub chest: TrackerPose,
    /// Tracker on the back of the left wrist.
    pub left_wrist: TrackerPose,
    /// Tracker on the back of the right wrist.
    pub right_wrist: TrackerPose,
    /// Since 1.2: tracker on the left elbow (on the outside of the joint), when the station has
    /// one; absent on the wire otherwise, so a 1.1 receiver ignores it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left_elbow: Option<TrackerPose>,
    /// Since 1.2: tracker on the right elbow; as `left_elbow`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub right_elbow: Option<TrackerPose>,
}

/// The head-mounted display's pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct HmdPose {
    /// Common header.
    pub header: Header,
    /// Pose of the headset in the tracking space.
    pub pose: Pose,
    /// False when the runtime has lost head tracking.
    pub valid: bool,
}

/// Flex and abduction of one hand, each normalised to `0..=1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct HandFlex {
    /// Thumb flexion, 0 = straight, 1 = fully curled.
    pub thumb: f64,
    /// Index flexion.
    pub index: f64,
    /// Middle flexion.
    pub middle: f64,
    /// Ring flexion.
    pub ring: f64,
    /// Pinky flexion.
    pub pinky: f64,
    /// Thumb roll towards opposition, 0 = beside the index, 1 = fully opposed.
    pub thumb_roll: f64,
    /// Finger spread, 0 = together, 1 = fully spread.
    pub spread: f64,
    /// False when the glove is not worn or not reporting.
    pub valid: bool,
}

impl HandFlex {
    /// The seven values in the order thumb, index, middle, ring, pinky, thumb roll, spread.
    pub fn values(&self) -> [f64; 7] {
        [
            self.thumb,
            self.index,
            self.middle,
            self.ring,
            self.pinky,
            self.thumb_roll,
            self.spread,
        ]
    }

    fn validate(&self, side: &'static str) -> Result<(), ValidationError> {
        for value in self.values() {
            check_range(side, value, 0.0, 1.0)?;
        }
        Ok(())
    }
}

/// Both haptic gloves' flex sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct GloveFrame {
    /// Common header.
    pub header: Header,
    /// Left glove.
    pub left: HandFlex,
    /// Right glove.
    pub right: HandFlex,
}

/// The foot pedals (Logitech G27-style: three axes) and the buttons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct PedalFrame {
    /// Common header.
    pub header: Header,
    /// The three pedal axes, each `0..=1` (0 = released): `[left, middle, right]`.
    /// The robot's config maps them to forward, reverse and turn.
    pub axes: [f64; 3],
    /// Deadman: the base moves only while this is true.
    pub deadman: bool,
    /// Other buttons as a bit mask; bit meanings are configured on the robot.
    pub buttons: u32,
}

/// A face-tracking channel; all are `0..=1` except the gaze angles, which are `-1..=1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum FaceChannel {
    /// Jaw opening.
    JawOpen,
    /// Left lip corner pulled up (smile).
    LipCornerLeft,
    /// Right lip corner pulled up (smile).
    LipCornerRight,
    /// Lips pushed forward.
    LipPucker,
    /// Upper lip raised.
    UpperLipRaise,
    /// Lower lip lowered.
    LowerLipDepress,
    /// Left eye closed.
    BlinkLeft,
    /// Right eye closed.
    BlinkRight,
    /// Left brow raised.
    BrowLeft,
    /// Right brow raised.
    BrowRight,
    /// Brows lowered together (frown).
    BrowFrown,
    /// Gaze left (−1) to right (+1).
    GazeYaw,
    /// Gaze down (−1) to up (+1).
    GazePitch,
    /// A channel this side does not know (sent by a newer minor version): the robot ignores it;
    /// never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

impl FaceChannel {
    /// Every channel, in wire order.
    pub const ALL: [FaceChannel; 13] = [
        FaceChannel::JawOpen,
        FaceChannel::LipCornerLeft,
        FaceChannel::LipCornerRight,
        FaceChannel::LipPucker,
        FaceChannel::UpperLipRaise,
        FaceChannel::LowerLipDepress,
        FaceChannel::BlinkLeft,
        FaceChannel::BlinkRight,
        FaceChannel::BrowLeft,
        FaceChannel::BrowRight,
        FaceChannel::BrowFrown,
        FaceChannel::GazeYaw,
        FaceChannel::GazePitch,
    ];

    /// The accepted range of this channel's weight (an unknown channel: the widest, [-1, 1]).
    pub fn range(self) -> (f64, f64) {
        match self {
            FaceChannel::GazeYaw | FaceChannel::GazePitch | FaceChannel::Unknown => (-1.0, 1.0),
            _ => (0.0, 1.0),
        }
    }
}

/// Facial expression weights from the headset's face tracker.
/// Channels left out keep their previous value on the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct FaceFrame {
    /// Common header.
    pub header: Header,
    /// Weight per channel.
    pub weights: BTreeMap<FaceChannel, f64>,
}

/// What a connecting client intends to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Role {
    /// Drives the robot (one at a time holds control).
    Pilot,
    /// Watches only: status, video, audio.
    Observer,
    /// A value this side does not know (sent by a newer minor version); never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// Sent once when a client connects (and again after a reconnect).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct OperatorHello {
    /// Common header; its version is the one the client speaks.
    pub header: Header,
    /// The client's identifier, also used in its liveliness token.
    pub client_id: String,
    /// What the client intends to do.
    pub role: Role,
    /// Free-form software name and version, at most 128 characters.
    pub software: String,
}

/// Periodic presence and clock-offset probe; the robot echoes the latest one per client in its status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Heartbeat {
    /// Common header; `stamp_us` is the client's send time.
    pub header: Header,
    /// The client's identifier.
    pub client_id: String,
}

/// Operator body measurements and tracker offsets, from a neutral/T-pose capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Calibration {
    /// Common header.
    pub header: Header,
    /// The client that captured it.
    pub client_id: String,
    /// Operator shoulder-to-wrist length, left arm, metres.
    pub left_arm_length_m: f64,
    /// Operator shoulder-to-wrist length, right arm, metres.
    pub right_arm_length_m: f64,
    /// Left shoulder position in the chest tracker's frame, metres.
    pub left_shoulder_in_chest: [f64; 3],
    /// Right shoulder position in the chest tracker's frame, metres.
    pub right_shoulder_in_chest: [f64; 3],
    /// Pose of the left wrist joint centre in the left wrist tracker's frame.
    pub left_tracker_to_wrist: Pose,
    /// Pose of the right wrist joint centre in the right wrist tracker's frame.
    pub right_tracker_to_wrist: Pose,
    /// Orientation of the chest tracker in the neutral pose, to be treated as "upright, facing forward".
    pub chest_neutral: [f64; 4],
    /// Orientation of the left wrist tracker (relative to the chest) in the neutral pose.
    pub left_wrist_neutral: [f64; 4],
    /// Orientation of the right wrist tracker (relative to the chest) in the neutral pose.
    pub right_wrist_neutral: [f64; 4],
}

/// Robot operating mode an operator may request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum RequestedMode {
    /// Follow the operator.
    Teleop,
    /// Hold the current pose and ignore operator motion.
    Hold,
    /// Move slowly to the rest pose.
    Park,
    /// A value this side does not know (sent by a newer minor version); never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// A command an operator asks the robot to carry out.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(tag = "type", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Command {
    /// Emergency stop: every actuator holds until `release`. Accepted from any client.
    EStop,
    /// Release a latched e-stop; the robot soft-starts from its measured pose.
    Release,
    /// Enable servo torque.
    TorqueOn,
    /// Disable servo torque (the arms go limp: only when safe).
    TorqueOff,
    /// Change the operating mode.
    SetMode {
        /// The mode wanted.
        mode: RequestedMode,
    },
    /// Apply the latest calibration and re-capture the neutral orientation offsets.
    Calibrate,
    /// Start recording a session.
    StartRecording {
        /// Optional recording name: at most [`MAX_RECORDING_NAME_LEN`] bytes here; the robot
        /// accepts an identifier with an optional `.mcap` and answers `invalid` otherwise.
        name: Option<String>,
    },
    /// Stop the current recording.
    StopRecording,
    /// Become the controlling pilot.
    TakeControl,
    /// Give up control.
    ReleaseControl,
    /// Ask camera `camera` for a keyframe (H.264 IDR with SPS/PPS) on its next frame (since
    /// 1.1). Accepted from any client: it moves nothing. Answered by the media side:
    /// `invalid` for a camera this robot does not have.
    RequestKeyframe {
        /// The camera (an identifier, as in `robot/video/<camera>`).
        camera: String,
    },
    /// A command type this side does not know (sent by a newer minor version): the robot
    /// replies `unsupported`; never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// A command request; answered by a [`crate::robot_to_operator::CommandReply`] with the same `request_id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CommandRequest {
    /// Common header.
    pub header: Header,
    /// The requesting client.
    pub client_id: String,
    /// Chosen by the client; echoed in the reply.
    pub request_id: u64,
    /// What to do.
    pub command: Command,
}

/// Longest accepted `software` string.
pub const MAX_SOFTWARE_LEN: usize = 128;

/// Longest `start_recording` name the decoder accepts, bytes.
pub const MAX_RECORDING_NAME_LEN: usize = 128;

impl TrackerFrame {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        self.chest.validate("chest.position", "chest.orientation")?;
        self.left_wrist
            .validate("left_wrist.position", "left_wrist.orientation")?;
        self.right_wrist
            .validate("right_wrist.position", "right_wrist.orientation")?;
        if let Some(elbow) = &self.left_elbow {
            elbow.validate("left_elbow.position", "left_elbow.orientation")?;
        }
        if let Some(elbow) = &self.right_elbow {
            elbow.validate("right_elbow.position", "right_elbow.orientation")?;
        }
        Ok(())
    }
}

impl HmdPose {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        self.pose.validate("pose.position", "pose.orientation")
    }
}

impl GloveFrame {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        self.left.validate("left")?;
        self.right.validate("right")
    }
}

impl PedalFrame {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        for value in self.axes {
            check_range("axes", value, 0.0, 1.0)?;
        }
        Ok(())
    }
}

impl FaceFrame {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        for (channel, weight) in &self.weights {
            let (min, max) = channel.range();
            check_range("weights", *weight, min, max)?;
        }
        Ok(())
    }
}

impl OperatorHello {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_identifier("client_id", &self.client_id)?;
        check_len("software", self.software.len(), MAX_SOFTWARE_LEN)
    }
}

impl Heartbeat {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_identifier("client_id", &self.client_id)
    }
}

impl Calibration {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_identifier("client_id", &self.client_id)?;
        check_range("left_arm_length_m", self.left_arm_length_m, 0.2, 1.2)?;
        check_range("right_arm_length_m", self.right_arm_length_m, 0.2, 1.2)?;
        for value in self
            .left_shoulder_in_chest
            .iter()
            .chain(&self.right_shoulder_in_chest)
        {
            check_range("shoulder_in_chest", *value, -1.0, 1.0)?;
        }
        self.left_tracker_to_wrist.validate(
            "left_tracker_to_wrist.position",
            "left_tracker_to_wrist.orientation",
        )?;
        self.right_tracker_to_wrist.validate(
            "right_tracker_to_wrist.position",
            "right_tracker_to_wrist.orientation",
        )?;
        for value in self
            .left_tracker_to_wrist
            .position
            .iter()
            .chain(&self.right_tracker_to_wrist.position)
        {
            check_range("tracker_to_wrist.position", *value, -0.3, 0.3)?;
        }
        check_quaternion("chest_neutral", &self.chest_neutral)?;
        check_quaternion("left_wrist_neutral", &self.left_wrist_neutral)?;
        check_quaternion("right_wrist_neutral", &self.right_wrist_neutral)
    }
}

impl CommandRequest {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_identifier("client_id", &self.client_id)?;
        if let Command::StartRecording { name: Some(name) } = &self.command {
            // Only bounded here: the robot checks the name itself and answers `invalid` with a
            // reason, which a decode error could not.
            check_len("command.name", name.len(), MAX_RECORDING_NAME_LEN)?;
        }
        if let Command::RequestKeyframe { camera } = &self.command {
            check_identifier("command.camera", camera)?;
        }
        Ok(())
    }
}

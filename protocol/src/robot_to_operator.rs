//! Messages the robot sends to the operator station and to observers.
//!
//! Streams: joint state, fingertip pressure, IK status, base state and base command, status/health,
//! events, command replies; video and audio are binary (see [`crate::media`]).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::header::Header;
use crate::validate::{ValidationError, check_finite, check_identifier, check_len, check_range};

/// Largest number of joints in one joint-state message.
pub const MAX_JOINTS: usize = 128;
/// Largest number of entries in any status list (faults, watchdogs, buses, stages, echoes).
pub const MAX_STATUS_ENTRIES: usize = 256;
/// Longest free-text field (joint names, messages).
pub const MAX_TEXT_LEN: usize = 512;
/// Largest number of fields in one event.
pub const MAX_EVENT_FIELDS: usize = 16;

/// A joint's health condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum HealthFlag {
    /// The last read timed out.
    Timeout,
    /// Replies failed their checksum.
    ChecksumErrors,
    /// The servo reports overheating, or the temperature is above the warning threshold.
    Overheat,
    /// The servo reports overload, or the load is above the warning threshold.
    Overload,
    /// Input voltage out of range.
    Voltage,
    /// The joint is derated (reduced speed) by the safety filter.
    Derated,
    /// The joint is disabled by the safety filter.
    Disabled,
    /// The state is older than a few control cycles.
    Stale,
    /// Torque is off.
    TorqueOff,
    /// A value this side does not know (sent by a newer minor version); never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// One joint's measured and commanded state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct JointSample {
    /// Joint name as in the robot description (e.g. `R_elbow_pitch_joint`).
    pub name: String,
    /// Measured position, radians (metres for prismatic joints).
    pub position: f64,
    /// Measured velocity, rad/s.
    pub velocity: f64,
    /// Load as a signed fraction of the servo's maximum torque, `-1..=1`.
    pub effort: f64,
    /// Servo temperature, °C.
    pub temperature_c: f64,
    /// Health conditions; empty when healthy.
    pub health: Vec<HealthFlag>,
    /// The position the safety filter last commanded, radians.
    pub commanded: f64,
}

/// Every joint's state, sampled in one control step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct JointState {
    /// Common header.
    pub header: Header,
    /// Joints in configuration order.
    pub joints: Vec<JointSample>,
}

/// One fingertip pressure pad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct PressurePad {
    /// Calibrated force, grams (0..=5000).
    pub grams: f64,
    /// Raw Maestro reading, 0..=1023.
    pub raw: u16,
}

/// The ten fingertip pads, per hand in the order thumb, index, middle, ring, pinky.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct FingertipPressure {
    /// Common header.
    pub header: Header,
    /// Left hand pads.
    pub left: [PressurePad; 5],
    /// Right hand pads.
    pub right: [PressurePad; 5],
}

/// What the IK solver achieved for one arm in one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct IkArmStatus {
    /// 0 = no solution within tolerance (the arm follows the solver's bounded step: a move
    /// towards a far solution, flagged `limited`, or the position-first best effort),
    /// 1 = loose tolerance only, 2 = tight tolerance met.
    pub stage: u8,
    /// Remaining position error, metres.
    pub position_error_m: f64,
    /// Remaining orientation error, radians.
    pub orientation_error_rad: f64,
    /// Solve time, microseconds.
    pub solve_time_us: f64,
    /// The step was shortened by the per-step joint jump limit.
    pub limited: bool,
    /// The target was outside the workspace and clamped onto it.
    pub clamped: bool,
    /// False when the arm had no valid target this step.
    pub active: bool,
    /// The solution stopped short of a self-collision: it would have brought two links closer
    /// than the margin (optional: absent when false and from older senders).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub collision_limited: bool,
    /// The closest pair of links the collision check found within its activation distance
    /// (this arm's link first; optional: absent when none is that close or without a collision
    /// model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closest_pair: Option<[String; 2]>,
    /// Their surface distance, metres (negative when they overlap; optional, present with
    /// `closest_pair`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closest_distance_m: Option<f64>,
    /// Since 1.2: the elbow goal came from a fresh elbow tracker rather than the estimate from
    /// the wrist tracker (optional: absent when false and from older senders).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub elbow_tracked: bool,
}

/// IK status of both arms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct IkStatus {
    /// Common header.
    pub header: Header,
    /// Left arm.
    pub left: IkArmStatus,
    /// Right arm.
    pub right: IkArmStatus,
}

/// Mobile base state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum BaseMode {
    /// Not moving; commands are zero.
    Stopped,
    /// Following the pedals.
    Driving,
    /// Stopping because the pedals went stale or the deadman was released.
    Braking,
    /// A value this side does not know (sent by a newer minor version); never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// Differential-drive base odometry and velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct BaseState {
    /// Common header.
    pub header: Header,
    /// Odometry x, metres.
    pub x_m: f64,
    /// Odometry y, metres.
    pub y_m: f64,
    /// Odometry heading, radians.
    pub theta_rad: f64,
    /// Linear velocity, m/s.
    pub linear_mps: f64,
    /// Angular velocity, rad/s.
    pub angular_radps: f64,
    /// Mode.
    pub mode: BaseMode,
}

/// The velocity command the robot sends to its base controller (for an external base, e.g. a
/// ROS 2 base behind a Zenoh bridge).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct BaseCommand {
    /// Common header.
    pub header: Header,
    /// Linear velocity, m/s (forward positive).
    pub linear_mps: f64,
    /// Angular velocity, rad/s (counter-clockwise positive).
    pub angular_radps: f64,
    /// False means stop now.
    pub enabled: bool,
}

/// Robot operating mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum RobotMode {
    /// No operator has driven the robot since it started: holding.
    Idle,
    /// Ramping from the measured pose to the commanded one.
    SoftStart,
    /// Following the pilot.
    Teleop,
    /// Holding the current pose: no fresh stream, no pilot, or `set_mode` `hold` requested.
    Hold,
    /// Moving slowly to the rest pose.
    Parking,
    /// At rest.
    Parked,
    /// Emergency stop latched.
    EStop,
    /// Torque off.
    TorqueOff,
    /// A value this side does not know (sent by a newer minor version); never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// Freshness of one input stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum WatchdogState {
    /// Never received.
    Waiting,
    /// Recent.
    Fresh,
    /// Older than the hold threshold.
    Stale,
    /// Older than the park threshold.
    Lost,
    /// A value this side does not know (sent by a newer minor version); never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// One input stream's watchdog entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct StreamHealth {
    /// Stream name (`trackers`, `hmd`, `gloves`, `pedals`, `face`, …).
    pub stream: String,
    /// Watchdog state.
    pub state: WatchdogState,
    /// Age of the latest accepted sample, milliseconds (absent if never received).
    pub age_ms: Option<f64>,
    /// Samples accepted.
    pub accepted: u64,
    /// Samples rejected (decode or validation errors).
    pub rejected: u64,
    /// Samples dropped because their sender is not the pilot (since 1.1; absent from 1.0 senders).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub not_pilot: Option<u64>,
    /// Latest accepted rate, samples per second.
    pub rate_hz: f64,
}

/// An active fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Fault {
    /// Stable machine-readable code (e.g. `overheat`, `bus_timeout`).
    pub code: String,
    /// The joint or device concerned, if any.
    pub source: Option<String>,
    /// Human-readable description.
    pub message: String,
}

/// One servo bus's counters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct BusStatistics {
    /// Bus name from the hardware config.
    pub name: String,
    /// Transactions attempted.
    pub transactions: u64,
    /// Timeouts.
    pub timeouts: u64,
    /// Checksum or framing errors.
    pub checksum_errors: u64,
    /// Retries made.
    pub retries: u64,
    /// Bus cycles per second achieved.
    pub cycle_hz: f64,
}

/// Latency percentiles of one pipeline stage, microseconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct StageLatency {
    /// Stage name (`ik`, `bus_write`, `bus_read`, `step`, `input_to_write`, …).
    pub stage: String,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Maximum.
    pub max_us: f64,
}

/// The robot's echo of one client's latest heartbeat, for round-trip and clock-offset estimates
/// (NTP style: offset ≈ ((robot_rx − client_tx) + (robot_tx − client_rx)) / 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct HeartbeatEcho {
    /// The client.
    pub client_id: String,
    /// The heartbeat's sequence number.
    pub client_seq: u64,
    /// The heartbeat's `stamp_us` (client clock).
    pub client_stamp_us: u64,
    /// When the robot received it (robot clock), µs since the epoch.
    pub robot_rx_us: u64,
}

/// Status and health, published at ≥ 10 Hz and served by the status queryable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Status {
    /// Common header.
    pub header: Header,
    /// Robot identifier.
    pub robot_id: String,
    /// Operating mode.
    pub mode: RobotMode,
    /// Client currently in control, if any.
    pub pilot: Option<String>,
    /// Per input stream watchdog.
    pub watchdogs: Vec<StreamHealth>,
    /// Active faults.
    pub faults: Vec<Fault>,
    /// Per-bus counters.
    pub buses: Vec<BusStatistics>,
    /// Per-stage latency.
    pub latency: Vec<StageLatency>,
    /// Latest heartbeat per client.
    pub echoes: Vec<HeartbeatEcho>,
    /// Whether a recording is running.
    pub recording: bool,
    /// Per camera: what its capture and encoder threads did (since 1.1; absent when the robot
    /// serves no camera).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<CameraStatus>,
    /// The robot's own session recorder (since 1.1; absent when the robot has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recorder: Option<RecorderStatus>,
    /// Who is connected in which role, and the refused and unauthenticated attempts the robot
    /// saw (absent from older robots, and when all zero: it decodes as all zero).
    #[serde(default, skip_serializing_if = "SecurityStatus::is_zero")]
    pub security: SecurityStatus,
    /// The control loop's step counter and rate (since 1.1; absent from older robots).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control: Option<ControlStatus>,
    /// The robot's audio path: `robot/audio` sent, the pilot's `operator/audio` received,
    /// buffered, decoded and played (since 1.1; absent when the robot serves no audio).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub audio: Option<AudioStatus>,
}

/// The robot's session recorder (`start_recording` / `stop_recording`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct RecorderStatus {
    /// The file being written (its name in the recordings folder), while recording.
    #[serde(default)]
    pub file: Option<String>,
    /// Samples offered to the current (or last) recording.
    #[serde(default)]
    pub received: u64,
    /// Samples of the current (or last) recording dropped because its queue was full.
    #[serde(default)]
    pub dropped: u64,
    /// `start_recording` / `stop_recording` requests refused since the robot started (bad
    /// name, already recording, not recording, the folder or file could not be created).
    #[serde(default)]
    pub refused: u64,
    /// Recordings finished since the robot started.
    #[serde(default)]
    pub finished: u64,
}

impl SecurityStatus {
    /// Everything false or zero (left out of the encoding).
    pub fn is_zero(&self) -> bool {
        self == &Self::default()
    }
}

/// The robot's view of its Zenoh connections and of the command attempts it refused for want of
/// authority (docs/security.md). Attempts Zenoh's access control drops never reach the robot and
/// are not counted here.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct SecurityStatus {
    /// Zenoh access control is on: roles come from authenticated identities.
    #[serde(default)]
    pub access_control: bool,
    /// Open connections authenticated as `operator`.
    #[serde(default)]
    pub operators: u64,
    /// Open connections authenticated as `supervisor`.
    #[serde(default)]
    pub supervisors: u64,
    /// Open connections authenticated as `viewer`.
    #[serde(default)]
    pub viewers: u64,
    /// Open connections with no role (no client certificate, or access control off).
    #[serde(default)]
    pub unidentified: u64,
    /// Connections whose certificate common name is in no role (since start; access control
    /// gives them nothing).
    #[serde(default)]
    pub unknown_identities: u64,
    /// Commands refused because the sender did not prove who it is: no or another client id in
    /// the attachment than in the request, or no live liveliness token for it (since start).
    #[serde(default)]
    pub unauthenticated_commands: u64,
    /// Commands refused because the sender's role may not send them (since start).
    #[serde(default)]
    pub forbidden_commands: u64,
}

/// The control loop's own counters, as the telemetry thread sees its frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ControlStatus {
    /// Control steps since the robot started.
    pub steps: u64,
    /// Steps per second over the last status period.
    pub rate_hz: f64,
    /// Telemetry frames dropped because the publisher was behind (the loop never waits).
    pub telemetry_dropped: u64,
}

/// The robot's audio counters: its microphone's `robot/audio` and the pilot's `operator/audio`
/// through the jitter buffer and the Opus decoder. Every counter counts since the robot started.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(default)]
pub struct AudioStatus {
    /// Packets encoded and published on `robot/audio`.
    pub sent: u64,
    /// `operator/audio` packets accepted into the jitter buffer.
    pub received: u64,
    /// 20 ms frames handed to the speaker (decoded, rebuilt or concealed).
    pub played: u64,
    /// Frames whose packet had not arrived when it was due.
    pub lost: u64,
    /// Lost frames rebuilt from the next packet's in-band FEC.
    pub fec: u64,
    /// Lost frames concealed (packet-loss concealment).
    pub concealed: u64,
    /// Packets that arrived after their frame was played or concealed, and duplicates.
    pub late: u64,
    /// Packets dropped because the jitter buffer or the playback queue was full, or trimmed to
    /// shorten the buffer's delay after a lasting surplus.
    pub dropped: u64,
    /// Packets refused before decoding (bad header, not one 20 ms mono Opus frame).
    pub rejected: u64,
    /// Packets the Opus decoder could not decode.
    pub decode_errors: u64,
    /// Times the jitter buffer ran dry and pre-buffered again.
    pub underruns: u64,
    /// Packets in the jitter buffer now.
    pub buffer_depth: u64,
}

/// One camera's media counters, as the robot's capture and encoder threads count them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CameraStatus {
    /// Camera name (as in `robot/video/<camera>`).
    pub name: String,
    /// Whether frames are flowing (false: the device failed; see `error`).
    pub running: bool,
    /// Frames captured.
    pub captured: u64,
    /// Frames encoded and published on `robot/video/<camera>`.
    pub published: u64,
    /// Keyframes among them.
    pub keyframes: u64,
    /// Captured frames dropped because the encoder was still busy (the hand-off keeps the newest).
    pub dropped: u64,
    /// Capture, encode or publish errors, and bad input frames refused.
    pub errors: u64,
    /// Published frames per second over the last status period.
    pub fps: f64,
    /// Median encode time over the last status period, milliseconds.
    pub encode_ms: f64,
    /// Depth frames published on `robot/depth/<camera>`.
    pub depth_published: u64,
    /// JPEG previews published on `robot/preview/<camera>`.
    pub preview_published: u64,
    /// The latest device or encoder error, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Severity of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum EventLevel {
    /// Informational.
    Info,
    /// Something degraded.
    Warn,
    /// Something failed.
    Error,
    /// A value this side does not know (sent by a newer minor version); never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// A log-worthy event (mode change, fault raised or cleared, operator joined).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Event {
    /// Common header.
    pub header: Header,
    /// Severity.
    pub level: EventLevel,
    /// Subsystem (`safety`, `bus`, `transport`, …).
    pub source: String,
    /// Description, for people.
    pub message: String,
    /// What happened, for parsers: a stable `snake_case` code such as `mode_changed` (since 1.1;
    /// absent from 1.0 senders).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<String>,
    /// The event's documented fields, name → `snake_case` value (since 1.1; may be empty).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub fields: BTreeMap<String, String>,
}

/// The outcome of a command.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(tag = "status", rename_all = "snake_case")]
#[non_exhaustive]
pub enum CommandOutcome {
    /// Done.
    Accepted,
    /// Refused, with a machine-readable code and a reason.
    Rejected {
        /// Stable code: `not_pilot`, `not_alive`, `version_mismatch`, `invalid`, `busy`,
        /// `unsupported`, `estop_latched`.
        code: String,
        /// Human-readable reason.
        reason: String,
    },
    /// A value this side does not know (sent by a newer minor version); never encoded.
    #[serde(other, skip_serializing)]
    Unknown,
}

/// Reply to a [`crate::operator_to_robot::CommandRequest`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CommandReply {
    /// Common header.
    pub header: Header,
    /// The requesting client.
    pub client_id: String,
    /// The request's `request_id`.
    pub request_id: u64,
    /// Outcome.
    pub outcome: CommandOutcome,
}

fn check_text(field: &'static str, text: &str) -> Result<(), ValidationError> {
    check_len(field, text.len(), MAX_TEXT_LEN)
}

impl JointState {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_len("joints", self.joints.len(), MAX_JOINTS)?;
        for joint in &self.joints {
            check_text("joints.name", &joint.name)?;
            check_finite("joints.position", joint.position)?;
            check_finite("joints.velocity", joint.velocity)?;
            check_range("joints.effort", joint.effort, -1.0, 1.0)?;
            check_range("joints.temperature_c", joint.temperature_c, -40.0, 200.0)?;
            check_len("joints.health", joint.health.len(), 16)?;
            check_finite("joints.commanded", joint.commanded)?;
        }
        Ok(())
    }
}

impl FingertipPressure {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        for pad in self.left.iter().chain(&self.right) {
            check_range("pads.grams", pad.grams, 0.0, 5000.0)?;
            check_range("pads.raw", f64::from(pad.raw), 0.0, 1023.0)?;
        }
        Ok(())
    }
}

impl IkArmStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        check_range("stage", f64::from(self.stage), 0.0, 2.0)?;
        check_range("position_error_m", self.position_error_m, 0.0, 100.0)?;
        check_range(
            "orientation_error_rad",
            self.orientation_error_rad,
            0.0,
            10.0,
        )?;
        if let Some(distance) = self.closest_distance_m {
            check_range("closest_distance_m", distance, -10.0, 10.0)?;
        }
        check_range("solve_time_us", self.solve_time_us, 0.0, 1e9)
    }
}

impl IkStatus {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        self.left.validate()?;
        self.right.validate()
    }
}

impl BaseState {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_range("x_m", self.x_m, -1e6, 1e6)?;
        check_range("y_m", self.y_m, -1e6, 1e6)?;
        check_range("theta_rad", self.theta_rad, -10.0, 10.0)?;
        check_range("linear_mps", self.linear_mps, -10.0, 10.0)?;
        check_range("angular_radps", self.angular_radps, -20.0, 20.0)
    }
}

impl BaseCommand {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_range("linear_mps", self.linear_mps, -10.0, 10.0)?;
        check_range("angular_radps", self.angular_radps, -20.0, 20.0)
    }
}

impl Status {
    /// The watchdog entry of input `stream` (the last segment of its key, e.g. `"trackers"`).
    pub fn watchdog(&self, stream: &str) -> Option<&StreamHealth> {
        self.watchdogs.iter().find(|health| health.stream == stream)
    }

    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_identifier("robot_id", &self.robot_id)?;
        if let Some(pilot) = &self.pilot {
            check_identifier("pilot", pilot)?;
        }
        check_len("watchdogs", self.watchdogs.len(), MAX_STATUS_ENTRIES)?;
        check_len("faults", self.faults.len(), MAX_STATUS_ENTRIES)?;
        check_len("buses", self.buses.len(), MAX_STATUS_ENTRIES)?;
        check_len("latency", self.latency.len(), MAX_STATUS_ENTRIES)?;
        check_len("echoes", self.echoes.len(), MAX_STATUS_ENTRIES)?;
        if let Some(file) = self
            .recorder
            .as_ref()
            .and_then(|recorder| recorder.file.as_ref())
        {
            check_text("recorder.file", file)?;
        }
        for watchdog in &self.watchdogs {
            check_text("watchdogs.stream", &watchdog.stream)?;
            if let Some(age_ms) = watchdog.age_ms {
                check_range("watchdogs.age_ms", age_ms, 0.0, 1e12)?;
            }
            check_range("watchdogs.rate_hz", watchdog.rate_hz, 0.0, 1e6)?;
        }
        for fault in &self.faults {
            check_text("faults.code", &fault.code)?;
            check_text("faults.message", &fault.message)?;
            if let Some(source) = &fault.source {
                check_text("faults.source", source)?;
            }
        }
        for bus in &self.buses {
            check_text("buses.name", &bus.name)?;
            check_range("buses.cycle_hz", bus.cycle_hz, 0.0, 1e6)?;
        }
        for stage in &self.latency {
            check_text("latency.stage", &stage.stage)?;
            for value in [stage.p50_us, stage.p99_us, stage.max_us] {
                check_range("latency", value, 0.0, 1e12)?;
            }
        }
        for echo in &self.echoes {
            check_identifier("echoes.client_id", &echo.client_id)?;
        }
        if let Some(control) = &self.control {
            check_range("control.rate_hz", control.rate_hz, 0.0, 1e6)?;
        }
        Ok(())
    }
}

impl Event {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_text("source", &self.source)?;
        check_text("message", &self.message)?;
        if let Some(code) = &self.code {
            check_text("code", code)?;
        }
        check_len("fields", self.fields.len(), MAX_EVENT_FIELDS)?;
        for (name, value) in &self.fields {
            check_identifier("fields.name", name)?;
            check_text("fields.value", value)?;
        }
        Ok(())
    }
}

impl CommandReply {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_identifier("client_id", &self.client_id)?;
        if let CommandOutcome::Rejected { code, reason } = &self.outcome {
            check_text("outcome.code", code)?;
            check_text("outcome.reason", reason)?;
        }
        Ok(())
    }
}

/// Largest number of grasps in one [`GraspDetections`].
pub const MAX_GRASPS: usize = 32;
/// Largest image side a grasp message may refer to, pixels.
pub const MAX_IMAGE_SIDE: u32 = 16_384;

/// The grasps the robot detected in one depth frame of one camera (`robot/grasp`), best first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct GraspDetections {
    /// Common header.
    pub header: Header,
    /// The camera whose depth was used (identifier).
    pub camera: String,
    /// The depth frame's capture time, µs since the Unix epoch (its `robot/depth` stamp).
    pub frame_stamp_us: u64,
    /// The depth frame's sequence number on `robot/depth/<camera>`.
    pub frame_seq: u64,
    /// The depth image the pixel coordinates refer to.
    pub image: ImageSize,
    /// The grasps, best first.
    pub grasps: Vec<GraspDetection>,
    /// What detected them.
    pub detector: GraspDetectorInfo,
}

/// An image size, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ImageSize {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

/// One grasp rectangle in image pixels (x right, y down), with its 3D poses when known.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct GraspDetection {
    /// The four corners in Cornell order; the first edge (p0 → p1) is the closing direction.
    pub corners: [[f64; 2]; 4],
    /// The centre.
    pub center: [f64; 2],
    /// Closing direction, counter-clockwise on screen, in [−π/2, π/2).
    pub angle_rad: f64,
    /// Jaw size, pixels.
    pub width_px: f64,
    /// Opening along the closing direction, pixels.
    pub length_px: f64,
    /// Grasp quality, 0–1.
    pub quality: f64,
    /// The grasp in the camera's optical frame; null when the depth under the centre is missing.
    pub grasp_3d: Option<Grasp3d>,
    /// The grasp in the robot frame; null when the camera frame's pose or the head joints are
    /// unknown.
    pub grasp_robot: Option<Grasp3d>,
}

/// A 3D grasp: a point, the closing and approach directions, and the opening.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Grasp3d {
    /// The frame (`camera` for the optical frame, else a URDF link name).
    pub frame: String,
    /// The grasp centre on the surface, metres.
    pub position_m: [f64; 3],
    /// Unit closing direction.
    pub closing_axis: [f64; 3],
    /// Unit approach direction (along the camera ray towards the surface).
    pub approach_axis: [f64; 3],
    /// Gripper opening, metres.
    pub opening_m: f64,
}

/// The detector behind a [`GraspDetections`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct GraspDetectorInfo {
    /// The weights file's name (no directories).
    pub weights: String,
    /// Pre-processing, network and post-processing time of this frame, ms.
    pub inference_ms: f64,
}

impl GraspDetections {
    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        check_identifier("camera", &self.camera)?;
        crate::validate::check_stamp(self.frame_stamp_us)?;
        check_range(
            "image.width",
            f64::from(self.image.width),
            1.0,
            f64::from(MAX_IMAGE_SIDE),
        )?;
        check_range(
            "image.height",
            f64::from(self.image.height),
            1.0,
            f64::from(MAX_IMAGE_SIDE),
        )?;
        check_len("grasps", self.grasps.len(), MAX_GRASPS)?;
        check_text("detector.weights", &self.detector.weights)?;
        check_range(
            "detector.inference_ms",
            self.detector.inference_ms,
            0.0,
            1e7,
        )?;
        let side = f64::from(MAX_IMAGE_SIDE);
        for grasp in &self.grasps {
            for corner in &grasp.corners {
                for value in corner {
                    check_range("grasps.corners", *value, -side, 2.0 * side)?;
                }
            }
            for value in &grasp.center {
                check_range("grasps.center", *value, -side, 2.0 * side)?;
            }
            check_range(
                "grasps.angle_rad",
                grasp.angle_rad,
                -std::f64::consts::FRAC_PI_2 - 1e-6,
                std::f64::consts::FRAC_PI_2 + 1e-6,
            )?;
            check_range("grasps.width_px", grasp.width_px, 0.0, side)?;
            check_range("grasps.length_px", grasp.length_px, 0.0, side)?;
            check_range("grasps.quality", grasp.quality, -0.5, 1.5)?;
            for pose in [&grasp.grasp_3d, &grasp.grasp_robot].into_iter().flatten() {
                pose.validate()?;
            }
        }
        Ok(())
    }
}

impl Grasp3d {
    fn validate(&self) -> Result<(), ValidationError> {
        check_identifier("grasps.frame", &self.frame)?;
        for value in &self.position_m {
            check_range("grasps.position_m", *value, -100.0, 100.0)?;
        }
        for (field, axis) in [
            ("grasps.closing_axis", &self.closing_axis),
            ("grasps.approach_axis", &self.approach_axis),
        ] {
            for value in axis {
                check_finite(field, *value)?;
            }
            let norm = axis.iter().map(|v| v * v).sum::<f64>().sqrt();
            check_range(field, norm, 0.99, 1.01)?;
        }
        check_range("grasps.opening_m", self.opening_m, 0.0, 10.0)
    }
}

//! Key expressions: one typed builder and parser per stream, all under `asha/<robot>/`.
//!
//! ```text
//! asha/<robot>/operator/<stream>     operator → robot samples
//! asha/<robot>/robot/<stream>        robot → operator samples
//! asha/<robot>/robot/video/<camera>  video per camera (H.264)
//! asha/<robot>/robot/depth/<camera>  depth per camera (16-bit millimetres, lossless)
//! asha/<robot>/robot/preview/<camera> JPEG preview per camera
//! asha/<robot>/query/<name>          queryables (status, config, command, supervisor_command)
//! asha/<robot>/alive/server          the server's liveliness token
//! asha/<robot>/alive/operator/<id>   each client's liveliness token
//! ```

use crate::validate::is_identifier;

/// The prefix of every key.
pub const ROOT: &str = "asha";

/// Why a key or identifier was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum KeyError {
    /// Not 1–64 characters of `A-Z a-z 0-9 _ -`.
    #[error("{what} {value:?} is not an identifier (1-64 characters of A-Z a-z 0-9 _ -)")]
    BadIdentifier {
        /// `robot id`, `client id` or `camera`.
        what: &'static str,
        /// The text given (truncated to 80 characters).
        value: String,
    },
    /// The key is not one of the protocol's.
    #[error("key {key:?} is not an asha key")]
    Unknown {
        /// The key (truncated to 200 characters).
        key: String,
    },
}

fn identifier(what: &'static str, value: &str) -> Result<String, KeyError> {
    if is_identifier(value) {
        Ok(value.to_owned())
    } else {
        Err(KeyError::BadIdentifier {
            what,
            value: value.chars().take(80).collect(),
        })
    }
}

/// A robot identifier: 1–64 characters of `A-Z a-z 0-9 _ -`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RobotId(String);

impl RobotId {
    /// Checks and wraps a robot identifier.
    pub fn new(value: &str) -> Result<Self, KeyError> {
        identifier("robot id", value).map(Self)
    }
    /// The identifier.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// A client identifier: 1–64 characters of `A-Z a-z 0-9 _ -`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ClientId(String);

impl ClientId {
    /// Checks and wraps a client identifier.
    pub fn new(value: &str) -> Result<Self, KeyError> {
        identifier("client id", value).map(Self)
    }
    /// The identifier.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// Every stream of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[non_exhaustive]
pub enum Stream {
    /// Operator trackers ([`crate::operator_to_robot::TrackerFrame`]).
    Trackers,
    /// Operator headset ([`crate::operator_to_robot::HmdPose`]).
    Hmd,
    /// Operator gloves ([`crate::operator_to_robot::GloveFrame`]).
    Gloves,
    /// Operator pedals ([`crate::operator_to_robot::PedalFrame`]).
    Pedals,
    /// Operator face ([`crate::operator_to_robot::FaceFrame`]).
    Face,
    /// Operator microphone (binary [`crate::media`] audio).
    OperatorAudio,
    /// Client hello ([`crate::operator_to_robot::OperatorHello`]).
    Hello,
    /// Client heartbeat ([`crate::operator_to_robot::Heartbeat`]).
    Heartbeat,
    /// Operator calibration ([`crate::operator_to_robot::Calibration`]).
    Calibration,
    /// Command requests published as samples ([`crate::operator_to_robot::CommandRequest`]).
    Command,
    /// Joint state ([`crate::robot_to_operator::JointState`]).
    JointState,
    /// Fingertip pressure ([`crate::robot_to_operator::FingertipPressure`]).
    Pressure,
    /// IK status ([`crate::robot_to_operator::IkStatus`]).
    Ik,
    /// Base state ([`crate::robot_to_operator::BaseState`]).
    Base,
    /// Base velocity command for an external base controller ([`crate::robot_to_operator::BaseCommand`]).
    BaseCommand,
    /// Robot video (binary [`crate::media`] video), one key per camera.
    Video,
    /// Robot depth (binary [`crate::media`] video, codec raw 16-bit depth), one key per camera.
    Depth,
    /// Reduced-size JPEG preview (binary [`crate::media`] video, codec JPEG), one key per camera.
    Preview,
    /// Robot microphone (binary [`crate::media`] audio).
    RobotAudio,
    /// Status and health ([`crate::robot_to_operator::Status`]).
    Status,
    /// Events and log ([`crate::robot_to_operator::Event`]).
    Events,
    /// Replies to command samples ([`crate::robot_to_operator::CommandReply`]).
    CommandReply,
    /// Grasps detected in the depth stream ([`crate::robot_to_operator::GraspDetections`]).
    Grasp,
}

impl Stream {
    /// Every stream.
    pub const ALL: [Stream; 23] = [
        Stream::Trackers,
        Stream::Hmd,
        Stream::Gloves,
        Stream::Pedals,
        Stream::Face,
        Stream::OperatorAudio,
        Stream::Hello,
        Stream::Heartbeat,
        Stream::Calibration,
        Stream::Command,
        Stream::JointState,
        Stream::Pressure,
        Stream::Ik,
        Stream::Base,
        Stream::BaseCommand,
        Stream::Video,
        Stream::Depth,
        Stream::Preview,
        Stream::RobotAudio,
        Stream::Status,
        Stream::Events,
        Stream::CommandReply,
        Stream::Grasp,
    ];

    /// The key suffix after `asha/<robot>/` (for per-camera streams, before `/<camera>`).
    pub fn suffix(self) -> &'static str {
        match self {
            Stream::Trackers => "operator/trackers",
            Stream::Hmd => "operator/hmd",
            Stream::Gloves => "operator/gloves",
            Stream::Pedals => "operator/pedals",
            Stream::Face => "operator/face",
            Stream::OperatorAudio => "operator/audio",
            Stream::Hello => "operator/hello",
            Stream::Heartbeat => "operator/heartbeat",
            Stream::Calibration => "operator/calibration",
            Stream::Command => "operator/command",
            Stream::JointState => "robot/joint_state",
            Stream::Pressure => "robot/pressure",
            Stream::Ik => "robot/ik",
            Stream::Base => "robot/base",
            Stream::BaseCommand => "robot/base_cmd",
            Stream::Video => "robot/video",
            Stream::Depth => "robot/depth",
            Stream::Preview => "robot/preview",
            Stream::RobotAudio => "robot/audio",
            Stream::Status => "robot/status",
            Stream::Events => "robot/events",
            Stream::CommandReply => "robot/command_reply",
            Stream::Grasp => "robot/grasp",
        }
    }

    /// Whether the stream has one key per camera (`<suffix>/<camera>`): video, depth, preview.
    pub fn per_camera(self) -> bool {
        matches!(self, Stream::Video | Stream::Depth | Stream::Preview)
    }

    /// Whether the operator publishes this stream (otherwise the robot does).
    pub fn from_operator(self) -> bool {
        self.suffix().starts_with("operator/")
    }

    fn from_suffix(suffix: &str) -> Option<Stream> {
        Stream::ALL
            .into_iter()
            .find(|stream| stream.suffix() == suffix)
    }
}

impl std::fmt::Display for Stream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.suffix())
    }
}

/// A queryable the robot serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Query {
    /// Replies with the current [`crate::robot_to_operator::Status`].
    Status,
    /// Replies with the robot's resolved configuration (JSON, read-only).
    Config,
    /// Takes a [`crate::operator_to_robot::CommandRequest`] as the query payload and replies with a
    /// [`crate::robot_to_operator::CommandReply`].
    Command,
    /// The supervisor role's command queryable (same request and reply as [`Query::Command`]):
    /// with access control on, only supervisors may query it, so the robot knows the role from
    /// the key (docs/security.md).
    SupervisorCommand,
}

impl Query {
    fn suffix(self) -> &'static str {
        match self {
            Query::Status => "query/status",
            Query::Config => "query/config",
            Query::Command => "query/command",
            Query::SupervisorCommand => "query/supervisor_command",
        }
    }
}

/// What a parsed key names.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum KeyKind {
    /// A data stream (`camera` is set for the per-camera streams: video, depth, preview).
    Stream {
        /// The stream.
        stream: Stream,
        /// The camera, for video keys.
        camera: Option<String>,
    },
    /// A queryable.
    Query(Query),
    /// The server's liveliness token.
    ServerAlive,
    /// A client's liveliness token.
    OperatorAlive(ClientId),
}

/// Builds and parses every key of one robot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeySpace {
    robot: RobotId,
    prefix: String,
}

impl KeySpace {
    /// The key space of robot `robot`.
    pub fn new(robot: RobotId) -> Self {
        let prefix = format!("{ROOT}/{}", robot.as_str());
        Self { robot, prefix }
    }

    /// The robot.
    pub fn robot(&self) -> &RobotId {
        &self.robot
    }

    /// `asha/<robot>/<stream suffix>`; for per-camera streams use [`KeySpace::camera`].
    pub fn stream(&self, stream: Stream) -> String {
        format!("{}/{}", self.prefix, stream.suffix())
    }

    /// `asha/<robot>/robot/video/<camera>`.
    pub fn video(&self, camera: &str) -> Result<String, KeyError> {
        self.camera(Stream::Video, camera)
    }

    /// `asha/<robot>/<suffix>/<camera>` of a per-camera stream (video, depth, preview); other
    /// streams get their plain key.
    pub fn camera(&self, stream: Stream, camera: &str) -> Result<String, KeyError> {
        let camera = identifier("camera", camera)?;
        if stream.per_camera() {
            Ok(format!("{}/{}/{camera}", self.prefix, stream.suffix()))
        } else {
            Ok(self.stream(stream))
        }
    }

    /// `asha/<robot>/robot/video/*`: every camera.
    pub fn all_video(&self) -> String {
        format!("{}/{}/*", self.prefix, Stream::Video.suffix())
    }

    /// `asha/<robot>/query/<name>`.
    pub fn query(&self, query: Query) -> String {
        format!("{}/{}", self.prefix, query.suffix())
    }

    /// `asha/<robot>/alive/server`.
    pub fn server_alive(&self) -> String {
        format!("{}/alive/server", self.prefix)
    }

    /// `asha/<robot>/alive/operator/<client>`.
    pub fn operator_alive(&self, client: &ClientId) -> String {
        format!("{}/alive/operator/{}", self.prefix, client.as_str())
    }

    /// `asha/<robot>/alive/operator/*`: every client's token.
    pub fn all_operators_alive(&self) -> String {
        format!("{}/alive/operator/*", self.prefix)
    }

    /// `asha/<robot>/operator/*`: every operator stream.
    pub fn all_operator_streams(&self) -> String {
        format!("{}/operator/*", self.prefix)
    }

    /// Parses a concrete key of this robot.
    pub fn parse(&self, key: &str) -> Result<KeyKind, KeyError> {
        let unknown = || KeyError::Unknown {
            key: key.chars().take(200).collect(),
        };
        let rest = key
            .strip_prefix(self.prefix.as_str())
            .and_then(|rest| rest.strip_prefix('/'))
            .ok_or_else(unknown)?;
        if let Some(stream) = Stream::from_suffix(rest).filter(|stream| !stream.per_camera()) {
            return Ok(KeyKind::Stream {
                stream,
                camera: None,
            });
        }
        for stream in [Stream::Video, Stream::Depth, Stream::Preview] {
            if let Some(camera) = rest
                .strip_prefix(stream.suffix())
                .and_then(|rest| rest.strip_prefix('/'))
            {
                let camera = identifier("camera", camera)?;
                return Ok(KeyKind::Stream {
                    stream,
                    camera: Some(camera),
                });
            }
        }
        for query in [
            Query::Status,
            Query::Config,
            Query::Command,
            Query::SupervisorCommand,
        ] {
            if rest == query.suffix() {
                return Ok(KeyKind::Query(query));
            }
        }
        if rest == "alive/server" {
            return Ok(KeyKind::ServerAlive);
        }
        if let Some(client) = rest.strip_prefix("alive/operator/") {
            return Ok(KeyKind::OperatorAlive(ClientId::new(client)?));
        }
        Err(unknown())
    }
}

#[cfg(test)]
mod tests;

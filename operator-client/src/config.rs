//! The operator client's configuration: `config/operator.toml` plus command-line overrides.
//!
//! Loading has two stages, as everywhere in asha.
//! [`RawConfig`] is the file as written (unknown keys are refused); [`RawConfig::resolve`] checks
//! every value without touching the network or any device and returns the typed [`OperatorConfig`]
//! that the rest of the client receives explicitly.
//! Every error names the key and the file.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use asha_audio::jitter::JitterSettings;
use asha_protocol::operator_to_robot::Role;
use asha_protocol::{ClientId, RobotId};
use serde::Deserialize;

use crate::haptics::{HapticCurve, HapticMapper};
use crate::script::ScriptKind;

/// The default configuration, as checked in at `config/operator.toml`.
pub const DEFAULT_TOML: &str = include_str!("../../config/operator.toml");

/// Environment variable that overrides the Zenoh password.
pub const PASSWORD_ENV: &str = "ASHA_ZENOH_PASSWORD";

/// Why the configuration was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema (the message names the key and line).
    #[error("config file {path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser error.
        source: Box<toml::de::Error>,
    },
    /// A command-line flag's value is malformed (the message names the flag as typed).
    #[error("{flag} {value:?}: {reason}")]
    Flag {
        /// The flag, e.g. `--robot`.
        flag: &'static str,
        /// The value as typed.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// A value is out of range or malformed.
    #[error("config file {path}: key {key}: {reason}")]
    Invalid {
        /// The file (or `<flags>` for command-line values).
        path: PathBuf,
        /// Dotted key.
        key: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Where one operator stream comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum SourceKind {
    /// A built-in scripted motion ([`crate::script`]).
    Scripted,
    /// The UDP JSON bridge ([`crate::bridge`]).
    Bridge,
    /// Joysticks and pedals through gilrs (pedals only).
    Gamepad,
    /// A JSON-lines recording of bridge input ([`crate::replay`]).
    Replay,
    /// Not sent.
    Off,
}

impl SourceKind {
    /// Parses a command-line or config name.
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "scripted" => SourceKind::Scripted,
            "bridge" => SourceKind::Bridge,
            "gamepad" => SourceKind::Gamepad,
            "replay" => SourceKind::Replay,
            "off" => SourceKind::Off,
            _ => return None,
        })
    }
}

/// The source of each operator stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sources {
    /// Chest and wrist trackers.
    pub trackers: SourceKind,
    /// Headset pose.
    pub hmd: SourceKind,
    /// Glove flex.
    pub gloves: SourceKind,
    /// Pedals.
    pub pedals: SourceKind,
    /// Face weights.
    pub face: SourceKind,
}

impl Sources {
    /// Every stream from `kind`; for [`SourceKind::Gamepad`], which only has pedals, the pedals
    /// from the gamepad and every other stream off.
    pub fn all(kind: SourceKind) -> Self {
        let others = if kind == SourceKind::Gamepad {
            SourceKind::Off
        } else {
            kind
        };
        Self {
            trackers: others,
            hmd: others,
            gloves: others,
            pedals: kind,
            face: others,
        }
    }

    /// Sets the source of the stream named `name` (`trackers`, `hmd`, `gloves`, `pedals`, `face`);
    /// false if there is no such stream.
    pub fn set(&mut self, name: &str, kind: SourceKind) -> bool {
        let slot = match name {
            "trackers" => &mut self.trackers,
            "hmd" => &mut self.hmd,
            "gloves" => &mut self.gloves,
            "pedals" => &mut self.pedals,
            "face" => &mut self.face,
            _ => return false,
        };
        *slot = kind;
        true
    }

    /// `(stream name, source)` for each stream.
    pub fn entries(&self) -> [(&'static str, SourceKind); 5] {
        [
            ("trackers", self.trackers),
            ("hmd", self.hmd),
            ("gloves", self.gloves),
            ("pedals", self.pedals),
            ("face", self.face),
        ]
    }

    /// Whether any stream comes from `kind`.
    pub fn uses(&self, kind: SourceKind) -> bool {
        self.entries().iter().any(|(_, source)| *source == kind)
    }
}

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ZenohMode {
    /// Peer (default): connects to the robot directly, retries in the background.
    Peer,
    /// Client: connects through a router or to the robot's peer; fails at once when unreachable.
    Client,
}

/// Coordinate convention of bridge poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum BridgeFrame {
    /// REP-103: x forward, y left, z up (the protocol's own frame).
    Rep103,
    /// OpenXR / SteamVR / WebXR: x right, y up, z backward.
    Openxr,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    id: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawClient {
    id: String,
    role: Role,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawZenoh {
    mode: ZenohMode,
    connect: Vec<String>,
    #[serde(default)]
    listen: Vec<String>,
    #[serde(default)]
    user: String,
    #[serde(default)]
    password_file: String,
    #[serde(default)]
    tls: Option<RawTls>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTls {
    root_ca_certificate: String,
    #[serde(default)]
    certificate: String,
    #[serde(default)]
    private_key: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    connect_timeout_ms: u64,
    lost_after_ms: u64,
    heartbeat_hz: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScript {
    kind: String,
    #[serde(default)]
    elbows: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBridge {
    listen: String,
    #[serde(default)]
    haptics_to: String,
    frame: BridgeFrame,
    max_stamp_skew_ms: u64,
    #[serde(default)]
    record: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHaptics {
    deadband_g: f64,
    saturation_g: f64,
    gamma: f64,
    stale_ms: f64,
    rate_hz: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPedalAxis {
    axis: String,
    released: f64,
    pressed: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGamepad {
    #[serde(default)]
    device: String,
    deadman: String,
    left: RawPedalAxis,
    middle: RawPedalAxis,
    right: RawPedalAxis,
    rate_hz: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReplay {
    #[serde(default)]
    file: String,
    #[serde(default, rename = "loop")]
    repeat: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCalibration {
    #[serde(default)]
    file: String,
    tracker_thickness_m: f64,
    capture_s: f64,
    countdown_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTui {
    enabled: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawVideo {
    cameras: Vec<String>,
    forward: String,
    /// `off`, `side_by_side` or `left` (feature `window`).
    window: String,
}

impl Default for RawVideo {
    fn default() -> Self {
        Self {
            cameras: vec!["head_stereo".to_owned()],
            forward: String::new(),
            window: "off".to_owned(),
        }
    }
}

/// `[video]`: which cameras to decode, and the hand-off to the VR app.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VideoSettings {
    /// Cameras to subscribe to and decode (`robot/video/<camera>`).
    pub cameras: Vec<String>,
    /// Where the VR app connects for the encoded frames (TCP), if anywhere.
    pub forward: Option<std::net::SocketAddr>,
    /// Show the first camera in a desktop window (feature `window`), and how.
    pub window: Option<WindowView>,
}

/// Which part of a stereo frame the window shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindowView {
    /// The whole frame (both eyes of a side-by-side pair).
    SideBySide,
    /// The left eye (the left half of a side-by-side frame).
    LeftEye,
}

impl std::str::FromStr for WindowView {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text {
            "side_by_side" => Ok(WindowView::SideBySide),
            "left" => Ok(WindowView::LeftEye),
            other => Err(format!(
                "{other:?} is not a window view (side_by_side or left)"
            )),
        }
    }
}

/// `[audio]`: how the station buffers the robot's audio before playing it (the microphone and
/// the speaker are chosen with `--audio-in` and `--audio-out`). Read as written, then checked
/// in `resolve`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AudioSettings {
    /// 20 ms packets of `robot/audio` buffered before playout starts and after every underrun,
    /// 1..=25: each one adds 20 ms of latency and rides out 20 ms more network jitter.
    pub jitter_depth_packets: usize,
    /// Packets held at most (older ones are dropped), `jitter_depth_packets`..=50.
    pub jitter_max_packets: usize,
    /// Trim 20 ms of surplus delay after this many packets in a row found more than
    /// `jitter_depth_packets` buffered: 0 (never) or 5..=3000; default 100 (2 s).
    pub jitter_trim_window_packets: usize,
}

impl Default for AudioSettings {
    fn default() -> Self {
        // The robot's defaults (robot.toml `[audio]`): one packet of pre-buffer, six at most,
        // a surplus trimmed after 2 s.
        let jitter = JitterSettings::default();
        Self {
            jitter_depth_packets: jitter.depth_packets,
            jitter_max_packets: jitter.max_packets,
            jitter_trim_window_packets: jitter.trim_window_packets,
        }
    }
}

impl AudioSettings {
    /// The playback jitter buffer's settings.
    pub fn jitter(&self) -> JitterSettings {
        JitterSettings {
            depth_packets: self.jitter_depth_packets,
            max_packets: self.jitter_max_packets,
            trim_window_packets: self.jitter_trim_window_packets,
        }
    }
}

/// The configuration file as written, before any value is checked.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    robot: RawRobot,
    client: RawClient,
    zenoh: RawZenoh,
    link: RawLink,
    sources: Sources,
    script: RawScript,
    bridge: RawBridge,
    haptics: RawHaptics,
    gamepad: RawGamepad,
    replay: RawReplay,
    calibration: RawCalibration,
    tui: RawTui,
    #[serde(default)]
    video: RawVideo,
    #[serde(default)]
    audio: AudioSettings,
}

/// Command-line values that replace the file's.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// `--robot`.
    pub robot: Option<String>,
    /// `--connect` (replaces `zenoh.connect` when not empty).
    pub connect: Vec<String>,
    /// `--source-all`.
    pub source_all: Option<SourceKind>,
    /// `--source STREAM=KIND`, applied after `--source-all`.
    pub source: Vec<(String, SourceKind)>,
    /// `--script`.
    pub script: Option<ScriptKind>,
    /// `--bridge-listen`.
    pub bridge_listen: Option<String>,
    /// `--haptics-to`.
    pub haptics_to: Option<String>,
    /// `--replay FILE`.
    pub replay: Option<PathBuf>,
    /// `--record-bridge FILE`.
    pub record_bridge: Option<PathBuf>,
    /// `--client-id`.
    pub client_id: Option<String>,
    /// `--no-tui`.
    pub no_tui: bool,
    /// `--no-video`: decode no camera.
    pub no_video: bool,
    /// `--window`: `off`, `side_by_side` or `left` (overrides `[video] window`).
    pub window: Option<String>,
    /// `--audio-in`: the microphone (`none`, `silence`, `tone:<Hz>`, `wav:<file>`, a `.wav`
    /// path, `device[:<name>]`).
    pub audio_in: Option<String>,
    /// `--audio-out`: where robot audio goes (`none`, `wav:<file>`, a `.wav` path,
    /// `device[:<name>]`).
    pub audio_out: Option<String>,
}

/// Zenoh session settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ZenohSettings {
    /// Peer or client.
    pub mode: ZenohMode,
    /// Endpoints to connect to (`tcp/host:port`, …).
    pub connect: Vec<String>,
    /// Endpoints to listen on (usually none).
    pub listen: Vec<String>,
    /// usrpwd credentials, when configured.
    pub credentials: Option<Credentials>,
    /// TLS for `tls/` endpoints, when configured (`[zenoh.tls]`).
    pub tls: Option<TlsSettings>,
}

/// TLS settings: the CA that signed the robot's certificate, and this station's client
/// certificate for mTLS (docs/security.md).
#[derive(Debug, Clone, PartialEq)]
pub struct TlsSettings {
    /// CA certificate (PEM) that verifies the robot.
    pub root_ca_certificate: PathBuf,
    /// Client certificate and private key (PEM), sent when the robot requires mTLS.
    pub client: Option<(PathBuf, PathBuf)>,
}

/// usrpwd credentials.
#[derive(Clone, PartialEq)]
pub struct Credentials {
    /// User name.
    pub user: String,
    /// Password.
    pub password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials")
            .field("user", &self.user)
            .field("password", &"<redacted>")
            .finish()
    }
}

/// Link timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSettings {
    /// How long to look for the robot before giving up.
    pub connect_timeout: Duration,
    /// The link counts as lost when no status arrived for this long.
    pub lost_after: Duration,
    /// Heartbeat period.
    pub heartbeat_period: Duration,
}

/// UDP bridge settings.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeSettings {
    /// Where bridge datagrams arrive.
    pub listen: SocketAddr,
    /// Where haptic datagrams go; `None`: to the sender of the latest bridge datagram.
    pub haptics_to: Option<SocketAddr>,
    /// Pose convention of incoming poses.
    pub frame: BridgeFrame,
    /// Largest accepted difference between a datagram's `stamp_us` and the station clock.
    pub max_stamp_skew_us: u64,
    /// Append every accepted datagram to this JSON-lines file.
    pub record: Option<PathBuf>,
}

/// One pedal's axis mapping.
#[derive(Debug, Clone, PartialEq)]
pub struct PedalAxis {
    /// gilrs axis name (`LeftZ`, `RightZ`, `LeftStickY`, …) or `code:N` for a raw axis code.
    pub axis: String,
    /// Raw value (−1..=1) when the pedal is released.
    pub released: f64,
    /// Raw value when the pedal is fully pressed.
    pub pressed: f64,
}

/// Gamepad and pedal settings.
#[derive(Debug, Clone, PartialEq)]
pub struct GamepadSettings {
    /// Substring of the device name; empty: the first device.
    pub device: String,
    /// `always`, or a gilrs button name (`South`, `LeftTrigger`, …) or `code:N` held as deadman.
    pub deadman: String,
    /// `[left, middle, right]` pedals.
    pub pedals: [PedalAxis; 3],
    /// Publish rate of pedal frames.
    pub rate_hz: f64,
}

/// Replay settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySettings {
    /// The JSON-lines file.
    pub file: PathBuf,
    /// Start again at the end.
    pub repeat: bool,
}

/// Calibration settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSettings {
    /// A saved calibration to send after each connect.
    pub file: Option<PathBuf>,
    /// Distance from the wrist tracker's origin to the wrist joint centre, metres.
    pub tracker_thickness_m: f64,
    /// How long each pose is captured.
    pub capture: Duration,
    /// Countdown before each capture.
    pub countdown: Duration,
}

/// The resolved, checked configuration.
#[derive(Debug, Clone)]
pub struct OperatorConfig {
    /// The robot.
    pub robot: RobotId,
    /// This station's client id.
    pub client: ClientId,
    /// Pilot or observer.
    pub role: Role,
    /// Zenoh session.
    pub zenoh: ZenohSettings,
    /// Link timing.
    pub link: LinkSettings,
    /// Source per stream.
    pub sources: Sources,
    /// Script for scripted streams.
    pub script: ScriptKind,
    /// `[script] elbows`: the scripted tracker frames carry elbow trackers (protocol 1.2).
    pub script_elbows: bool,
    /// UDP bridge.
    pub bridge: BridgeSettings,
    /// Haptic mapping.
    pub haptics: HapticMapper,
    /// Haptic output rate.
    pub haptics_rate_hz: f64,
    /// Gamepad and pedals.
    pub gamepad: GamepadSettings,
    /// Replay, when configured.
    pub replay: Option<ReplaySettings>,
    /// Calibration.
    pub calibration: CalibrationSettings,
    /// Whether the terminal view is shown.
    pub tui: bool,
    /// Video.
    pub video: VideoSettings,
    /// The station's microphone (`none`: no `operator/audio`).
    pub audio_in: String,
    /// Where robot audio is played (`none`: not subscribed).
    pub audio_out: String,
    /// `[audio]`: the playback buffer of robot audio.
    pub audio: AudioSettings,
}

/// A `.wav` path on its own means `wav:<path>`.
fn audio_endpoint(text: &str) -> String {
    if text.ends_with(".wav") && !text.starts_with("wav:") {
        format!("wav:{text}")
    } else {
        text.to_owned()
    }
}

impl RawConfig {
    fn video(&self, path: &Path, overrides: &Overrides) -> Result<VideoSettings, ConfigError> {
        for camera in &self.video.cameras {
            if !asha_protocol::validate::is_identifier(camera) {
                return Err(ConfigError::Invalid {
                    path: path.to_owned(),
                    key: "video.cameras",
                    reason: format!(
                        "{camera:?} is not an identifier (1-64 characters of A-Z a-z 0-9 _ -)"
                    ),
                });
            }
        }
        let forward = match self.video.forward.as_str() {
            "" => None,
            text => Some(text.parse().map_err(|_| ConfigError::Invalid {
                path: path.to_owned(),
                key: "video.forward",
                reason: format!("{text:?} is not an address like 127.0.0.1:7720"),
            })?),
        };
        let (window_key, window_text) = match &overrides.window {
            Some(text) => ("--window", text.as_str()),
            None => ("video.window", self.video.window.as_str()),
        };
        let window = match window_text {
            "off" | "" => None,
            text => Some(text.parse().map_err(|reason| ConfigError::Invalid {
                path: path.to_owned(),
                key: window_key,
                reason,
            })?),
        };
        if window.is_some() && !cfg!(all(feature = "window", feature = "media")) {
            return Err(ConfigError::Invalid {
                path: path.to_owned(),
                key: window_key,
                reason: "this asha-operator was built without the `window` feature (cargo build --features window; docs/operator-bridge.md)".to_owned(),
            });
        }
        Ok(VideoSettings {
            cameras: if overrides.no_video {
                Vec::new()
            } else {
                self.video.cameras.clone()
            },
            forward,
            window,
        })
    }

    /// Parses TOML text; `path` is only used in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: path.to_owned(),
            source: Box::new(source),
        })
    }

    /// Checks every value, applies `overrides` and resolves relative paths against the config
    /// file's directory; `password_env` is the value of [`PASSWORD_ENV`], if set.
    pub fn resolve(
        self,
        path: &Path,
        overrides: &Overrides,
        password_env: Option<String>,
    ) -> Result<OperatorConfig, ConfigError> {
        let video = self.video(path, overrides)?;
        let invalid = |key: &'static str, reason: String| ConfigError::Invalid {
            path: path.to_owned(),
            key,
            reason,
        };
        let base = path.parent().unwrap_or(Path::new("."));
        let relative = |file: &str| -> PathBuf {
            let file = Path::new(file);
            if file.is_absolute() {
                file.to_owned()
            } else {
                base.join(file)
            }
        };
        let flag = |flag: &'static str, value: &str, reason: String| ConfigError::Flag {
            flag,
            value: value.to_owned(),
            reason,
        };
        let robot = match overrides.robot.as_deref() {
            Some(robot_id) => RobotId::new(robot_id)
                .map_err(|error| flag("--robot", robot_id, error.to_string()))?,
            None => RobotId::new(&self.robot.id)
                .map_err(|error| invalid("robot.id", error.to_string()))?,
        };
        let client = match overrides.client_id.as_deref() {
            Some(client_id) => ClientId::new(client_id)
                .map_err(|error| flag("--client-id", client_id, error.to_string()))?,
            None => ClientId::new(&self.client.id)
                .map_err(|error| invalid("client.id", error.to_string()))?,
        };

        let connect = if overrides.connect.is_empty() {
            self.zenoh.connect.clone()
        } else {
            for endpoint in &overrides.connect {
                check_endpoint(endpoint).map_err(|reason| flag("--connect", endpoint, reason))?;
            }
            overrides.connect.clone()
        };
        if connect.is_empty() {
            return Err(invalid(
                "zenoh.connect",
                "at least one endpoint is needed".into(),
            ));
        }
        for endpoint in &connect {
            check_endpoint(endpoint).map_err(|reason| invalid("zenoh.connect", reason))?;
        }
        for endpoint in &self.zenoh.listen {
            check_endpoint(endpoint).map_err(|reason| invalid("zenoh.listen", reason))?;
        }
        let password = match (password_env, self.zenoh.password_file.as_str()) {
            (Some(password), _) => Some(password),
            (None, "") => None,
            (None, file) => {
                let file = relative(file);
                let text = std::fs::read_to_string(&file).map_err(|error| {
                    invalid(
                        "zenoh.password_file",
                        format!("cannot read {}: {error}", file.display()),
                    )
                })?;
                Some(text.trim_end_matches(['\r', '\n']).to_owned())
            }
        };
        let credentials = match (self.zenoh.user.as_str(), password) {
            ("", None) => None,
            ("", Some(_)) => {
                return Err(invalid(
                    "zenoh.user",
                    "a password is set but no user".into(),
                ));
            }
            (_, None) => {
                return Err(invalid(
                    "zenoh.password_file",
                    format!(
                        "user is set but no password (set zenoh.password_file or {PASSWORD_ENV})"
                    ),
                ));
            }
            (user, Some(password)) => Some(Credentials {
                user: user.to_owned(),
                password,
            }),
        };

        let tls = match &self.zenoh.tls {
            None => None,
            Some(tls) => {
                let client = match (tls.certificate.as_str(), tls.private_key.as_str()) {
                    ("", "") => None,
                    ("", _) | (_, "") => {
                        return Err(invalid(
                            "zenoh.tls",
                            "certificate and private_key go together (mTLS)".into(),
                        ));
                    }
                    (cert, key) => Some((relative(cert), relative(key))),
                };
                if tls.root_ca_certificate.is_empty() {
                    return Err(invalid(
                        "zenoh.tls.root_ca_certificate",
                        "the CA certificate that verifies the robot is needed".into(),
                    ));
                }
                Some(TlsSettings {
                    root_ca_certificate: relative(&tls.root_ca_certificate),
                    client,
                })
            }
        };
        if tls.is_none()
            && let Some(endpoint) = connect
                .iter()
                .find(|endpoint| endpoint.starts_with("tls/") || endpoint.starts_with("quic/"))
        {
            return Err(invalid(
                "zenoh.tls",
                format!("{endpoint} needs [zenoh.tls] root_ca_certificate"),
            ));
        }

        let link = LinkSettings {
            connect_timeout: millis(
                "link.connect_timeout_ms",
                self.link.connect_timeout_ms,
                100,
                60_000,
            )
            .map_err(|reason| invalid("link.connect_timeout_ms", reason))?,
            lost_after: millis("link.lost_after_ms", self.link.lost_after_ms, 150, 60_000)
                .map_err(|reason| invalid("link.lost_after_ms", reason))?,
            heartbeat_period: rate_period(self.link.heartbeat_hz, 1.0, 100.0)
                .map_err(|reason| invalid("link.heartbeat_hz", reason))?,
        };

        let mut sources = overrides
            .source_all
            .map(Sources::all)
            .unwrap_or(self.sources);
        for (name, kind) in &overrides.source {
            if !sources.set(name, *kind) {
                return Err(invalid(
                    "sources",
                    format!(
                        "--source names no stream {name:?} (trackers, hmd, gloves, pedals, face)"
                    ),
                ));
            }
        }
        for (name, kind) in sources.entries() {
            if kind == SourceKind::Gamepad && name != "pedals" {
                return Err(invalid(
                    "sources",
                    format!("stream {name} cannot come from a gamepad (only pedals can)"),
                ));
            }
        }
        let script = match overrides.script {
            Some(kind) => kind,
            None => self
                .script
                .kind
                .parse()
                .map_err(|error: crate::script::UnknownScript| {
                    invalid("script.kind", error.to_string())
                })?,
        };

        let listen: SocketAddr = match overrides.bridge_listen.as_deref() {
            Some(listen) => listen
                .parse()
                .map_err(|error| flag("--bridge-listen", listen, format!("{error}")))?,
            None => {
                let listen = &self.bridge.listen;
                listen
                    .parse()
                    .map_err(|error| invalid("bridge.listen", format!("{listen:?}: {error}")))?
            }
        };
        let haptics_to =
            match overrides.haptics_to.as_deref() {
                Some("") => None,
                Some(text) => Some(
                    text.parse::<SocketAddr>()
                        .map_err(|error| flag("--haptics-to", text, format!("{error}")))?,
                ),
                None => match self.bridge.haptics_to.as_str() {
                    "" => None,
                    text => Some(text.parse::<SocketAddr>().map_err(|error| {
                        invalid("bridge.haptics_to", format!("{text:?}: {error}"))
                    })?),
                },
            };
        if !(1..=600_000).contains(&self.bridge.max_stamp_skew_ms) {
            return Err(invalid(
                "bridge.max_stamp_skew_ms",
                "must be 1..=600000".into(),
            ));
        }
        let record = match (&overrides.record_bridge, self.bridge.record.as_str()) {
            (Some(file), _) => Some(file.clone()),
            (None, "") => None,
            (None, file) => Some(relative(file)),
        };
        let bridge = BridgeSettings {
            listen,
            haptics_to,
            frame: self.bridge.frame,
            max_stamp_skew_us: self.bridge.max_stamp_skew_ms * 1000,
            record,
        };

        let curve = HapticCurve::new(
            self.haptics.deadband_g,
            self.haptics.saturation_g,
            self.haptics.gamma,
        )
        .map_err(|error| invalid("haptics", error.to_string()))?;
        if !(1.0..=10_000.0).contains(&self.haptics.stale_ms) {
            return Err(invalid("haptics.stale_ms", "must be 1..=10000".into()));
        }
        rate_period(self.haptics.rate_hz, 1.0, 1000.0)
            .map_err(|reason| invalid("haptics.rate_hz", reason))?;

        let pedals = [
            ("gamepad.left", &self.gamepad.left),
            ("gamepad.middle", &self.gamepad.middle),
            ("gamepad.right", &self.gamepad.right),
        ]
        .map(|(key, raw)| {
            (
                key,
                PedalAxis {
                    axis: raw.axis.clone(),
                    released: raw.released,
                    pressed: raw.pressed,
                },
            )
        });
        for (key, pedal) in &pedals {
            let ends_ok = [pedal.released, pedal.pressed]
                .iter()
                .all(|value| (-1.0..=1.0).contains(value));
            if !ends_ok || (pedal.released - pedal.pressed).abs() < 0.05 {
                return Err(invalid(
                    key,
                    "released and pressed must be in [-1, 1] and at least 0.05 apart".into(),
                ));
            }
            if pedal.axis.is_empty() {
                return Err(invalid(key, "axis must name a gilrs axis or code:N".into()));
            }
        }
        rate_period(self.gamepad.rate_hz, 1.0, 1000.0)
            .map_err(|reason| invalid("gamepad.rate_hz", reason))?;
        let gamepad = GamepadSettings {
            device: self.gamepad.device,
            deadman: self.gamepad.deadman,
            pedals: pedals.map(|(_, pedal)| pedal),
            rate_hz: self.gamepad.rate_hz,
        };

        let replay_file = match (&overrides.replay, self.replay.file.as_str()) {
            (Some(file), _) => Some(file.clone()),
            (None, "") => None,
            (None, file) => Some(relative(file)),
        };
        let replay = replay_file.map(|file| ReplaySettings {
            file,
            repeat: self.replay.repeat,
        });
        if sources.uses(SourceKind::Replay) && replay.is_none() {
            return Err(invalid(
                "replay.file",
                "a stream comes from replay but no file is set".into(),
            ));
        }

        let calibration = CalibrationSettings {
            file: match self.calibration.file.as_str() {
                "" => None,
                file => Some(relative(file)),
            },
            tracker_thickness_m: check_range(self.calibration.tracker_thickness_m, 0.0, 0.1)
                .map_err(|reason| invalid("calibration.tracker_thickness_m", reason))?,
            capture: seconds(self.calibration.capture_s, 0.2, 30.0)
                .map_err(|reason| invalid("calibration.capture_s", reason))?,
            countdown: seconds(self.calibration.countdown_s, 0.0, 30.0)
                .map_err(|reason| invalid("calibration.countdown_s", reason))?,
        };

        let audio_in = overrides
            .audio_in
            .as_deref()
            .map_or_else(|| "none".to_owned(), audio_endpoint);
        let audio_out = overrides
            .audio_out
            .as_deref()
            .map_or_else(|| "none".to_owned(), audio_endpoint);
        let audio = self.audio;
        audio
            .jitter()
            .check()
            .map_err(|error| invalid(error.key(), error.to_string()))?;
        #[cfg(feature = "media")]
        for (key, text) in [("--audio-in", &audio_in), ("--audio-out", &audio_out)] {
            text.parse::<crate::media::audio::source::Endpoint>()
                .map_err(|error| invalid(key, error.to_string()))?;
        }

        Ok(OperatorConfig {
            robot,
            client,
            role: self.client.role,
            zenoh: ZenohSettings {
                mode: self.zenoh.mode,
                connect,
                listen: self.zenoh.listen,
                credentials,
                tls,
            },
            link,
            sources,
            script,
            script_elbows: self.script.elbows,
            bridge,
            haptics: HapticMapper {
                curve,
                stale_ms: self.haptics.stale_ms,
            },
            haptics_rate_hz: self.haptics.rate_hz,
            gamepad,
            replay,
            calibration,
            tui: self.tui.enabled && !overrides.no_tui,
            video,
            audio_in,
            audio_out,
            audio,
        })
    }
}

/// How errors name the built-in configuration ([`DEFAULT_TOML`]); its relative paths (none by
/// default) resolve against the working directory.
pub const BUILTIN_PATH: &str = "<built-in operator.toml>";

/// Reads, parses and resolves the config file at `path`.
pub fn load(path: &Path, overrides: &Overrides) -> Result<OperatorConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_owned(),
        source,
    })?;
    RawConfig::parse(&text, path)?.resolve(path, overrides, std::env::var(PASSWORD_ENV).ok())
}

/// Resolves the built-in default configuration ([`DEFAULT_TOML`], the checked-in
/// `config/operator.toml`) with `overrides`: what `asha-operator` uses without `--config`.
pub fn load_builtin(overrides: &Overrides) -> Result<OperatorConfig, ConfigError> {
    let path = Path::new(BUILTIN_PATH);
    RawConfig::parse(DEFAULT_TOML, path)?.resolve(path, overrides, std::env::var(PASSWORD_ENV).ok())
}

/// Checks an endpoint's shape: `<protocol>/<address>` with a transport this build supports.
fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let (protocol, address) = endpoint
        .split_once('/')
        .ok_or_else(|| format!("endpoint {endpoint:?} is not <protocol>/<address>"))?;
    if !["tcp", "udp", "tls", "quic", "unixsock-stream"].contains(&protocol) {
        return Err(format!(
            "endpoint {endpoint:?}: protocol {protocol:?} is not one of tcp, udp, tls, quic, unixsock-stream"
        ));
    }
    if address.is_empty() {
        return Err(format!("endpoint {endpoint:?} has no address"));
    }
    endpoint
        .parse::<zenoh::config::EndPoint>()
        .map(|_| ())
        .map_err(|error| format!("endpoint {endpoint:?}: {error}"))
}

fn millis(_key: &str, value: u64, min: u64, max: u64) -> Result<Duration, String> {
    if (min..=max).contains(&value) {
        Ok(Duration::from_millis(value))
    } else {
        Err(format!("{value} is outside [{min}, {max}]"))
    }
}

fn check_range(value: f64, min: f64, max: f64) -> Result<f64, String> {
    if value.is_finite() && (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(format!("{value} is outside [{min}, {max}]"))
    }
}

fn seconds(value: f64, min: f64, max: f64) -> Result<Duration, String> {
    check_range(value, min, max).map(Duration::from_secs_f64)
}

fn rate_period(rate_hz: f64, min: f64, max: f64) -> Result<Duration, String> {
    check_range(rate_hz, min, max).map(|rate_hz| Duration::from_secs_f64(1.0 / rate_hz))
}

#[cfg(test)]
mod tests;

//! `config/robot.toml`: the robot server's own settings, and their resolution against the
//! hardware description and the URDF into the control law's joint list.
//!
//! The joint list is derived, not repeated: every actuated joint of `hardware.toml` becomes a law
//! joint; joints on an IK chain take their target from that arm's IK, finger joints from the
//! glove channel their name names, girdle joints stay at rest.
//! Neck and face joints come from the `[[neck]]` and `[[face]]` tables.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::hardware::HardwareConfig;
use super::{ConfigError, ZenohSettings, invalid, parse_toml};
use crate::control::law::{
    self, FaceTerm, HandChannel, JointConfig, JointGroup, JointSource, LawSettings, NeckAxis, Side,
    TorquePolicy,
};
pub use crate::control::settings::{
    ArmSettings, ControlSettings, ControllerSettings, IkSettings, RetargetSettings,
};
use crate::dashboard::settings::{DashboardSettings, Role, TokenHash};
use crate::foxglove::FoxgloveSettings;
use crate::media::audio::settings::AudioSettings;
use crate::media::settings::{CameraSettings, CameraSource, MediaSettings};

/// The default robot configuration, compiled in for `asha-server demo`.
pub const DEFAULT_ROBOT_TOML: &str = include_str!("../../../config/robot.toml");
/// The default hardware description, compiled in for `asha-server demo`.
pub const DEFAULT_HARDWARE_TOML: &str = include_str!("../../../config/hardware.toml");
/// The compiled-in collision config of `open_arms.urdf`.
pub const DEFAULT_COLLISION_TOML: &str = include_str!("../../../config/open_arms_collision.toml");
/// The Open Arms robot description, compiled in for `asha-server demo`.
pub const DEFAULT_URDF: &str = include_str!("../../../config/open_arms.urdf");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    robot_id: String,
    urdf: PathBuf,
    hardware: PathBuf,
    #[serde(default)]
    calibration: Option<PathBuf>,
    #[serde(default)]
    zenoh: ZenohSettings,
    #[serde(default)]
    control: ControlSettings,
    #[serde(default)]
    telemetry: TelemetrySettings,
    ik: RawIk,
    #[serde(default)]
    retarget: RetargetSettings,
    #[serde(default)]
    safety: RawSafety,
    #[serde(default)]
    hands: HandSettings,
    #[serde(default)]
    base: BaseSettings,
    #[serde(default)]
    neck: Vec<RawNeck>,
    #[serde(default)]
    face: Vec<RawFace>,
    #[serde(default)]
    joint: Vec<RawJointOverride>,
    #[serde(default)]
    camera: Vec<RawCamera>,
    #[serde(default)]
    media: RawMedia,
    dashboard: Option<RawDashboard>,
    audio: AudioSettings,
    foxglove: Option<RawFoxglove>,
    #[serde(default)]
    record: RawRecord,
    grasp: Option<RawGrasp>,
}

/// `[grasp]`: live grasp detection on a camera's depth (docs/grasp.md §8).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGrasp {
    #[serde(default = "enabled_by_default")]
    enabled: bool,
    weights: PathBuf,
    camera: String,
    #[serde(default = "default_grasp_rate_hz")]
    rate_hz: f64,
    #[serde(default = "default_max_grasps")]
    max_grasps: usize,
    #[serde(default = "default_min_quality")]
    min_quality: f64,
    #[serde(default = "default_robot_frame")]
    robot_frame: String,
    #[serde(default = "default_camera_link")]
    camera_link: String,
}

fn enabled_by_default() -> bool {
    true
}
fn default_grasp_rate_hz() -> f64 {
    2.0
}
fn default_max_grasps() -> usize {
    5
}
fn default_min_quality() -> f64 {
    0.2
}
fn default_robot_frame() -> String {
    "base_link".to_owned()
}
fn default_camera_link() -> String {
    "camera_optical_frame".to_owned()
}

/// `[grasp]` resolved: the camera must have depth, the weights file must be readable, the links
/// must be in the URDF.
fn resolve_grasp(
    file: &Path,
    raw: Option<&RawGrasp>,
    media: &MediaSettings,
    model: &crate::ik::RobotModel,
) -> Result<Option<crate::grasp::settings::GraspSettings>, ConfigError> {
    let Some(raw) = raw.filter(|raw| raw.enabled) else {
        return Ok(None);
    };
    if !media
        .cameras
        .iter()
        .any(|camera| camera.name == raw.camera && camera.depth_hz > 0.0)
    {
        return Err(invalid(
            file,
            "grasp.camera",
            format!(
                "{:?} is not a [[camera]] with depth_hz > 0 (only the pattern source has depth)",
                raw.camera
            ),
        ));
    }
    let rate_hz = positive(file, "grasp.rate_hz", raw.rate_hz)?;
    if rate_hz > 30.0 {
        return Err(invalid(file, "grasp.rate_hz", "at most 30 Hz"));
    }
    let max = asha_protocol::robot_to_operator::MAX_GRASPS;
    if !(1..=max).contains(&raw.max_grasps) {
        return Err(invalid(
            file,
            "grasp.max_grasps",
            format!("between 1 and {max}"),
        ));
    }
    if !(raw.min_quality.is_finite() && (0.0..=1.0).contains(&raw.min_quality)) {
        return Err(invalid(file, "grasp.min_quality", "between 0 and 1"));
    }
    model
        .chain(&raw.robot_frame, &raw.camera_link)
        .map_err(|error| {
            invalid(
                file,
                "grasp.camera_link",
                format!(
                    "no URDF chain {} → {}: {error}",
                    raw.robot_frame, raw.camera_link
                ),
            )
        })?;
    let weights = file.parent().unwrap_or(Path::new(".")).join(&raw.weights);
    std::fs::File::open(&weights).map_err(|error| {
        invalid(
            file,
            "grasp.weights",
            format!("cannot read {}: {error}", weights.display()),
        )
    })?;
    Ok(Some(crate::grasp::settings::GraspSettings {
        weights: crate::grasp::settings::GraspWeights::File(weights),
        camera: raw.camera.clone(),
        rate_hz,
        max_grasps: raw.max_grasps,
        min_quality: raw.min_quality,
        robot_frame: raw.robot_frame.clone(),
        camera_link: raw.camera_link.clone(),
    }))
}

/// `[record]`: the robot's own recordings (docs/recording.md); read whatever the build, used
/// with the `record` feature.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRecord {
    // Read by the recorder's settings, which only the `record` feature builds.
    #[cfg_attr(not(feature = "record"), allow(dead_code))]
    #[serde(default)]
    dir: Option<PathBuf>,
    #[serde(default)]
    split_size_mb: Option<f64>,
    #[serde(default)]
    split_duration_s: Option<f64>,
}

#[cfg(feature = "record")]
fn resolve_record(
    file: &Path,
    raw: &RawRecord,
) -> Result<crate::record::settings::RecordSettings, ConfigError> {
    let mut settings = crate::record::settings::RecordSettings::default();
    if let Some(dir) = &raw.dir {
        if dir.as_os_str().is_empty() {
            return Err(invalid(file, "record.dir", "must not be empty"));
        }
        settings.dir = dir.clone();
    }
    if let Some(mb) = raw.split_size_mb {
        settings.writer.split_bytes =
            Some((positive(file, "record.split_size_mb", mb)? * 1e6) as u64);
    }
    if let Some(seconds) = raw.split_duration_s {
        settings.writer.split_duration_ns =
            Some((positive(file, "record.split_duration_s", seconds)? * 1e9) as u64);
    }
    Ok(settings)
}

#[cfg(not(feature = "record"))]
fn resolve_record(file: &Path, raw: &RawRecord) -> Result<(), ConfigError> {
    for (key, value) in [
        ("record.split_size_mb", raw.split_size_mb),
        ("record.split_duration_s", raw.split_duration_s),
    ] {
        if let Some(value) = value {
            positive(file, key, value)?;
        }
    }
    Ok(())
}

/// `[media]`: what all cameras share.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMedia {
    /// Cores the camera threads run on (empty: any).
    #[serde(default)]
    cpus: Vec<usize>,
}

/// `[[camera]]`: one camera (docs/media.md).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    name: String,
    /// `pattern` or `v4l2`.
    source: String,
    #[serde(default)]
    device: Option<PathBuf>,
    width: u16,
    height: u16,
    #[serde(default = "default_fps")]
    fps: f64,
    /// `mono`, `side_by_side` or `top_bottom`.
    #[serde(default = "default_stereo")]
    stereo: String,
    #[serde(default = "default_bitrate")]
    bitrate_kbps: u32,
    #[serde(default = "default_keyframe_interval")]
    keyframe_interval_s: f64,
    #[serde(default = "default_encoder_threads")]
    encoder_threads: u16,
    #[serde(default = "default_slice_max_bytes")]
    slice_max_bytes: u32,
    #[serde(default)]
    depth_hz: f64,
    #[serde(default = "default_preview_hz")]
    preview_hz: f64,
    #[serde(default = "default_preview_quality")]
    preview_quality: u8,
}

fn default_fps() -> f64 {
    30.0
}
fn default_stereo() -> String {
    "mono".to_owned()
}
fn default_bitrate() -> u32 {
    6000
}
fn default_keyframe_interval() -> f64 {
    2.0
}
fn default_encoder_threads() -> u16 {
    2
}
fn default_slice_max_bytes() -> u32 {
    20_000
}
fn default_preview_hz() -> f64 {
    5.0
}
fn default_preview_quality() -> u8 {
    70
}

fn resolve_cameras(file: &Path, raw: &[RawCamera]) -> Result<MediaSettings, ConfigError> {
    use asha_protocol::media::StereoLayout;
    let mut cameras: Vec<CameraSettings> = Vec::new();
    for (idx, camera) in raw.iter().enumerate() {
        let key = |field: &str| format!("camera[{idx}].{field}");
        if !asha_protocol::validate::is_identifier(&camera.name) {
            return Err(invalid(
                file,
                key("name"),
                format!(
                    "{:?} is not an identifier (1-64 characters of A-Z a-z 0-9 _ -)",
                    camera.name
                ),
            ));
        }
        if cameras.iter().any(|other| other.name == camera.name) {
            return Err(invalid(
                file,
                key("name"),
                format!("camera {:?} is defined twice", camera.name),
            ));
        }
        let source = match (camera.source.as_str(), &camera.device) {
            ("pattern", None) => CameraSource::Pattern,
            ("pattern", Some(_)) => {
                return Err(invalid(
                    file,
                    key("device"),
                    "a pattern camera has no device",
                ));
            }
            ("v4l2", Some(device)) => CameraSource::V4l2 {
                device: device.clone(),
            },
            ("v4l2", None) => {
                return Err(invalid(
                    file,
                    key("device"),
                    "a v4l2 camera needs `device`, e.g. \"/dev/video0\"",
                ));
            }
            (other, _) => {
                return Err(invalid(
                    file,
                    key("source"),
                    format!("{other:?} is not a camera source (pattern or v4l2)"),
                ));
            }
        };
        let layout = match camera.stereo.as_str() {
            "mono" => StereoLayout::Mono,
            "side_by_side" => StereoLayout::SideBySide,
            "top_bottom" => StereoLayout::TopBottom,
            other => {
                return Err(invalid(
                    file,
                    key("stereo"),
                    format!("{other:?} is not a stereo layout (mono, side_by_side or top_bottom)"),
                ));
            }
        };
        for (field, value) in [("width", camera.width), ("height", camera.height)] {
            if !(64..=4096).contains(&value) || value % 16 != 0 {
                return Err(invalid(
                    file,
                    key(field),
                    format!("{value} must be a multiple of 16 between 64 and 4096"),
                ));
            }
        }
        if !(camera.fps.is_finite() && (1.0..=120.0).contains(&camera.fps)) {
            return Err(invalid(
                file,
                key("fps"),
                format!("{} must be 1 to 120", camera.fps),
            ));
        }
        if !(100..=100_000).contains(&camera.bitrate_kbps) {
            return Err(invalid(
                file,
                key("bitrate_kbps"),
                format!("{} must be 100 to 100000", camera.bitrate_kbps),
            ));
        }
        if !(camera.keyframe_interval_s.is_finite()
            && (0.1..=60.0).contains(&camera.keyframe_interval_s))
        {
            return Err(invalid(
                file,
                key("keyframe_interval_s"),
                format!("{} must be 0.1 to 60 seconds", camera.keyframe_interval_s),
            ));
        }
        if !(1..=4).contains(&camera.encoder_threads) {
            return Err(invalid(
                file,
                key("encoder_threads"),
                format!("{} must be 1 to 4", camera.encoder_threads),
            ));
        }
        if !(camera.slice_max_bytes == 0 || (1000..=1_000_000).contains(&camera.slice_max_bytes)) {
            return Err(invalid(
                file,
                key("slice_max_bytes"),
                format!(
                    "{} must be 0 (one slice) or 1000 to 1000000",
                    camera.slice_max_bytes
                ),
            ));
        }
        for (field, value) in [
            ("depth_hz", camera.depth_hz),
            ("preview_hz", camera.preview_hz),
        ] {
            if !(value.is_finite() && (0.0..=30.0).contains(&value)) {
                return Err(invalid(
                    file,
                    key(field),
                    format!("{value} must be 0 to 30"),
                ));
            }
        }
        if !(1..=100).contains(&camera.preview_quality) {
            return Err(invalid(
                file,
                key("preview_quality"),
                format!("{} must be 1 to 100", camera.preview_quality),
            ));
        }
        cameras.push(CameraSettings {
            name: camera.name.clone(),
            source,
            width: camera.width,
            height: camera.height,
            fps: camera.fps,
            layout,
            bitrate_bps: camera.bitrate_kbps * 1000,
            keyframe_interval_s: camera.keyframe_interval_s,
            encoder_threads: camera.encoder_threads,
            slice_max_bytes: camera.slice_max_bytes,
            depth_hz: camera.depth_hz,
            preview_hz: camera.preview_hz,
            preview_quality: camera.preview_quality,
        });
    }
    Ok(MediaSettings {
        cameras,
        cpus: Vec::new(),
    })
}

/// `[dashboard]` (docs/dashboard.md).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDashboard {
    #[serde(default = "yes")]
    enabled: bool,
    listen: String,
    #[serde(default)]
    rate_hz: Option<f64>,
    #[serde(default)]
    client_queue: Option<usize>,
    #[serde(default)]
    max_body_bytes: Option<usize>,
    #[serde(default)]
    max_failed_logins: Option<u32>,
    #[serde(default)]
    lockout_window_s: Option<f64>,
    #[serde(default)]
    viewer_tokens: Vec<String>,
    #[serde(default)]
    supervisor_tokens: Vec<String>,
}

fn yes() -> bool {
    true
}

/// `[foxglove]` (docs/recording.md "Live in Foxglove").
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFoxglove {
    #[serde(default)]
    enabled: bool,
    #[serde(default)]
    listen: Option<String>,
    #[serde(default)]
    client_backlog: Option<usize>,
}

fn resolve_foxglove(
    file: &Path,
    raw: Option<&RawFoxglove>,
) -> Result<Option<FoxgloveSettings>, ConfigError> {
    let Some(raw) = raw else {
        return Ok(None);
    };
    let mut settings = FoxgloveSettings::default();
    if let Some(listen) = &raw.listen {
        settings.listen = listen.parse().map_err(|_| {
            invalid(
                file,
                "foxglove.listen",
                format!("{listen:?} is not an address:port such as 127.0.0.1:8765"),
            )
        })?;
    }
    if let Some(backlog) = raw.client_backlog {
        if !(1..=65_536).contains(&backlog) {
            return Err(invalid(
                file,
                "foxglove.client_backlog",
                "between 1 and 65536 messages",
            ));
        }
        settings.client_backlog = backlog;
    }
    Ok(raw.enabled.then_some(settings))
}

fn resolve_dashboard(
    file: &Path,
    raw: Option<&RawDashboard>,
) -> Result<Option<DashboardSettings>, ConfigError> {
    let Some(raw) = raw.filter(|raw| raw.enabled) else {
        return Ok(None);
    };
    let listen: std::net::SocketAddr = raw.listen.parse().map_err(|_| {
        invalid(
            file,
            "dashboard.listen",
            format!(
                "{:?} is not an address:port such as 127.0.0.1:8080",
                raw.listen
            ),
        )
    })?;
    let mut settings = DashboardSettings::new(listen);
    if let Some(rate_hz) = raw.rate_hz {
        settings.rate_hz = positive(file, "dashboard.rate_hz", rate_hz)?;
        if rate_hz > 100.0 {
            return Err(invalid(file, "dashboard.rate_hz", "at most 100 Hz"));
        }
    }
    if let Some(queue) = raw.client_queue {
        if !(1..=1024).contains(&queue) {
            return Err(invalid(
                file,
                "dashboard.client_queue",
                "between 1 and 1024 frames",
            ));
        }
        settings.client_queue = queue;
    }
    if let Some(bytes) = raw.max_body_bytes {
        if !(256..=16 * 1024 * 1024).contains(&bytes) {
            return Err(invalid(
                file,
                "dashboard.max_body_bytes",
                "between 256 B and 16 MiB",
            ));
        }
        settings.max_body_bytes = bytes;
    }
    if let Some(count) = raw.max_failed_logins {
        if count == 0 {
            return Err(invalid(file, "dashboard.max_failed_logins", "at least 1"));
        }
        settings.max_failed_logins = count;
    }
    if let Some(window_s) = raw.lockout_window_s {
        settings.lockout_window_s = positive(file, "dashboard.lockout_window_s", window_s)?;
    }
    for (key, role, tokens) in [
        ("dashboard.viewer_tokens", Role::Viewer, &raw.viewer_tokens),
        (
            "dashboard.supervisor_tokens",
            Role::Supervisor,
            &raw.supervisor_tokens,
        ),
    ] {
        for (idx, text) in tokens.iter().enumerate() {
            let hash = TokenHash::parse(text)
                .map_err(|error| invalid(file, format!("{key}[{idx}]"), error.to_string()))?;
            settings.tokens.push((role, hash));
        }
    }
    Ok(Some(settings))
}

/// `[telemetry]`: publish rates (Hz).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetrySettings {
    /// Joint state; default 100.
    pub joint_state_hz: f64,
    /// Fingertip pressure; default 100.
    pub pressure_hz: f64,
    /// IK status; default 100.
    pub ik_hz: f64,
    /// Base state (odometry); default 50.
    pub base_hz: f64,
    /// Base command for an external base controller (`robot/base_cmd`); default 100.
    pub base_command_hz: f64,
    /// Status; default 10.
    pub status_hz: f64,
}

impl Default for TelemetrySettings {
    fn default() -> Self {
        Self {
            joint_state_hz: 100.0,
            pressure_hz: 100.0,
            ik_hz: 100.0,
            base_hz: 50.0,
            base_command_hz: 100.0,
            status_hz: 10.0,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawIk {
    #[serde(default = "default_budget_us")]
    budget_us: f64,
    #[serde(default = "default_eps")]
    eps: f64,
    #[serde(default = "default_max_jump")]
    max_jump_rad: f64,
    #[serde(default = "default_local_restarts")]
    local_restarts: u32,
    #[serde(default = "default_recovery_attempts")]
    recovery_attempts: u32,
    #[serde(default = "default_lookahead_steps")]
    lookahead_steps: usize,
    #[serde(default = "default_lookahead_budget_us")]
    lookahead_budget_us: f64,
    #[serde(default = "default_best_effort_orientation")]
    best_effort_orientation_m_per_rad: f64,
    /// The collision config file (allowed pairs, shape overrides, margins), relative to this
    /// file; absent: no self-collision avoidance.
    #[serde(default)]
    collision: Option<PathBuf>,
    arm: Vec<RawArm>,
}

fn default_budget_us() -> f64 {
    1000.0
}
fn default_eps() -> f64 {
    1e-5
}
fn default_max_jump() -> f64 {
    0.1
}
fn default_local_restarts() -> u32 {
    2
}
fn default_recovery_attempts() -> u32 {
    4
}
fn default_lookahead_budget_us() -> f64 {
    300.0
}
fn default_best_effort_orientation() -> f64 {
    crate::ik::TrackingConfig::default().best_effort_orientation_m_per_rad
}
fn default_lookahead_steps() -> usize {
    crate::ik::LookaheadConfig::default().horizon_steps
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawArm {
    side: RawSide,
    torso: String,
    base: String,
    tip: String,
    shoulder: String,
    #[serde(default)]
    elbow: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawSafety {
    hold_after_ms: f64,
    park_after_ms: f64,
    soft_start_ms: f64,
    soft_start_initial_velocity_scale: f64,
    park_velocity_scale: f64,
    max_velocity_deg_s: f64,
    max_acceleration_deg_s2: f64,
    torque_idle: RawTorquePolicy,
    torque_estop: RawTorquePolicy,
    torque_parked: RawTorquePolicy,
    torque_disabled_joint: RawTorquePolicy,
    temperature_warn_c: f64,
    temperature_critical_c: f64,
    load_warn: f64,
    load_critical: f64,
}

impl Default for RawSafety {
    fn default() -> Self {
        Self {
            hold_after_ms: 100.0,
            park_after_ms: 2000.0,
            soft_start_ms: 2000.0,
            soft_start_initial_velocity_scale: 0.1,
            park_velocity_scale: 0.25,
            max_velocity_deg_s: 120.0,
            max_acceleration_deg_s2: 600.0,
            torque_idle: RawTorquePolicy::Hold,
            torque_estop: RawTorquePolicy::Hold,
            torque_parked: RawTorquePolicy::Hold,
            torque_disabled_joint: RawTorquePolicy::Off,
            temperature_warn_c: 60.0,
            temperature_critical_c: 70.0,
            load_warn: 0.7,
            load_critical: 0.95,
        }
    }
}

/// `[hands]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandSettings {
    /// Fingertip pad full scale (g) at raw 1023; default 500.
    pub pad_full_scale_g: f64,
    /// Raw reading of an unloaded fingertip pad (0..1022); default 8, what the pads (and the
    /// emulator's) read at rest.
    pub pad_rest_raw: u16,
}

impl Default for HandSettings {
    fn default() -> Self {
        Self {
            pad_full_scale_g: 500.0,
            pad_rest_raw: 8,
        }
    }
}

impl HandSettings {
    /// The pads' raw-to-grams calibration.
    pub fn pad_calibration(&self) -> crate::devices::robot::map::PadCalibration {
        crate::devices::robot::map::PadCalibration {
            rest_raw: self.pad_rest_raw,
            full_scale_g: self.pad_full_scale_g,
        }
    }
}

/// `[base]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseSettings {
    /// `sim` (simulated odometry) or `external` (only publish `robot/base_cmd`).
    pub driver: BaseDriverKind,
    /// Wheel track (m).
    pub track_width_m: f64,
    /// Wheel speed limit (m/s).
    pub max_wheel_speed_m_s: f64,
    /// Forward speed at full forward pedal (m/s).
    pub forward_m_s: f64,
    /// Reverse speed at full reverse pedal (m/s, positive).
    pub reverse_m_s: f64,
    /// Turn rate at full turn pedal (rad/s).
    pub turn_rad_s: f64,
    /// Pedal deadband (0..1).
    pub deadband: f64,
    /// Pedal axis (0, 1, 2 = left, middle, right) that drives forward; default 2 (G27 throttle).
    pub forward_axis: usize,
    /// Pedal axis that drives in reverse; default 1 (brake).
    pub reverse_axis: usize,
    /// Pedal axis that turns (counter-clockwise); default 0 (clutch).
    pub turn_axis: usize,
    /// Linear acceleration limit (m/s²).
    pub max_linear_acc_m_s2: f64,
    /// Angular acceleration limit (rad/s²).
    pub max_angular_acc_rad_s2: f64,
}

impl Default for BaseSettings {
    fn default() -> Self {
        Self {
            driver: BaseDriverKind::Sim,
            track_width_m: 0.4,
            max_wheel_speed_m_s: 0.8,
            forward_m_s: 0.5,
            reverse_m_s: 0.25,
            turn_rad_s: 0.8,
            deadband: 0.05,
            forward_axis: 2,
            reverse_axis: 1,
            turn_axis: 0,
            max_linear_acc_m_s2: 0.5,
            max_angular_acc_rad_s2: 1.5,
        }
    }
}

/// `[base] driver`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseDriverKind {
    /// Simulated differential-drive odometry.
    Sim,
    /// An external base controller: only `robot/base_cmd` is published.
    External,
}

/// `[[ik.arm]] side`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum RawSide {
    Left,
    Right,
}

impl From<RawSide> for Side {
    fn from(side: RawSide) -> Side {
        match side {
            RawSide::Left => Side::Left,
            RawSide::Right => Side::Right,
        }
    }
}

/// `[safety] torque_*`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum RawTorquePolicy {
    Hold,
    Off,
}

impl From<RawTorquePolicy> for TorquePolicy {
    fn from(policy: RawTorquePolicy) -> TorquePolicy {
        match policy {
            RawTorquePolicy::Hold => TorquePolicy::Hold,
            RawTorquePolicy::Off => TorquePolicy::Off,
        }
    }
}

/// `[[neck]] axis`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum RawNeckAxis {
    Yaw,
    Pitch,
    Roll,
}

impl From<RawNeckAxis> for NeckAxis {
    fn from(axis: RawNeckAxis) -> NeckAxis {
        match axis {
            RawNeckAxis::Yaw => NeckAxis::Yaw,
            RawNeckAxis::Pitch => NeckAxis::Pitch,
            RawNeckAxis::Roll => NeckAxis::Roll,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNeck {
    name: String,
    axis: RawNeckAxis,
    #[serde(default = "one")]
    gain: f64,
    #[serde(default)]
    offset_deg: f64,
    limits_deg: [f64; 2],
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFace {
    name: String,
    limits_deg: [f64; 2],
    #[serde(default)]
    offset_deg: f64,
    /// Weight name → gain (degrees at weight 1).
    terms: std::collections::BTreeMap<String, f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJointOverride {
    name: String,
    #[serde(default)]
    max_velocity_deg_s: Option<f64>,
    #[serde(default)]
    max_acceleration_deg_s2: Option<f64>,
    #[serde(default)]
    rest_deg: Option<f64>,
}

/// The resolved robot configuration.
#[derive(Debug, Clone)]
pub struct RobotConfig {
    /// The robot file.
    pub file: PathBuf,
    /// Robot identifier (key prefix `asha/<robot_id>`).
    pub robot_id: asha_protocol::RobotId,
    /// URDF text.
    pub urdf: String,
    /// Hardware description.
    pub hardware: HardwareConfig,
    /// Zenoh session.
    pub zenoh: ZenohSettings,
    /// Control thread.
    pub control: ControlSettings,
    /// Publish rates.
    pub telemetry: TelemetrySettings,
    /// IK.
    pub ik: IkSettings,
    /// Default retargeting.
    pub retarget: RetargetSettings,
    /// Hands.
    pub hands: HandSettings,
    /// Base.
    pub base: BaseSettings,
    /// The control law's settings (joint list included).
    pub law: LawSettings,
    /// Cameras (`[[camera]]`).
    pub media: MediaSettings,
    /// The dashboard (`[dashboard]`; none when the table is absent or `enabled = false`).
    pub dashboard: Option<DashboardSettings>,
    /// Audio and lip sync.
    pub audio: AudioSettings,
    /// The live Foxglove view (`[foxglove]`; none when absent or `enabled = false`).
    pub foxglove: Option<FoxgloveSettings>,
    /// The robot's own recordings (`[record]`).
    #[cfg(feature = "record")]
    pub record: crate::record::settings::RecordSettings,
    /// Live grasp detection (`[grasp]`; none when absent or `enabled = false`).
    pub grasp: Option<crate::grasp::settings::GraspSettings>,
    /// The calibration file `calibration` names (resolved against the robot file's folder),
    /// whether or not it exists yet.
    pub calibration_file: Option<PathBuf>,
    /// What the configuration could resolve but the operator should know (logged at start):
    /// for example a calibration file that does not exist yet.
    pub warnings: Vec<String>,
}

fn hand_channel(joint: &str) -> Option<HandChannel> {
    let bare = joint.get(2..)?;
    [
        ("index_proximal", HandChannel::Index),
        ("middle_proximal", HandChannel::Middle),
        ("ring_proximal", HandChannel::Ring),
        ("pinky_proximal", HandChannel::Pinky),
        ("thumb_proximal", HandChannel::Thumb),
        ("thumb_roll", HandChannel::ThumbRoll),
        ("index_base", HandChannel::Spread),
    ]
    .into_iter()
    .find(|(prefix, _)| bare.starts_with(prefix))
    .map(|(_, channel)| channel)
}

fn side_of(joint: &str) -> Option<Side> {
    if joint.starts_with("L_") {
        Some(Side::Left)
    } else if joint.starts_with("R_") {
        Some(Side::Right)
    } else {
        None
    }
}

/// `retarget.robot_neutral_deg` is a posture of `chain`: one value per movable joint, each
/// inside that joint's limits.
fn check_neutral(
    path: &Path,
    chain: &crate::ik::Chain,
    neutral_deg: &[f64],
) -> Result<(), ConfigError> {
    const KEY: &str = "retarget.robot_neutral_deg";
    if neutral_deg.len() != chain.dof() {
        return Err(invalid(
            path,
            KEY,
            format!(
                "has {} values, the arm chain has {} movable joints",
                neutral_deg.len(),
                chain.dof()
            ),
        ));
    }
    for ((deg, limits), name) in neutral_deg
        .iter()
        .zip(chain.limits())
        .zip(chain.joint_names())
    {
        if !(deg.is_finite() && limits.contains(deg.to_radians())) {
            return Err(invalid(
                path,
                KEY,
                format!(
                    "{deg}° is outside the limits of {name} ({:.1}° to {:.1}°)",
                    limits.lower.to_degrees(),
                    limits.upper.to_degrees()
                ),
            ));
        }
    }
    Ok(())
}

fn positive(path: &Path, key: &str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(invalid(
            path,
            key,
            format!("{value} must be a positive number"),
        ))
    }
}

impl RobotConfig {
    /// What the control thread needs.
    pub fn controller_settings(&self) -> ControllerSettings {
        ControllerSettings {
            control: self.control,
            law: self.law.clone(),
            ik: self.ik.clone(),
            retarget: self.retarget,
            urdf: self.urdf.clone(),
        }
    }

    /// Loads `file` and the files it names (relative to its folder).
    pub fn load(file: &Path) -> Result<RobotConfig, ConfigError> {
        let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
            path: file.to_owned(),
            source,
        })?;
        let folder = file.parent().unwrap_or(Path::new("."));
        Self::from_parts(file, &text, |name| {
            let path = folder.join(name);
            std::fs::read_to_string(&path).map_err(|source| ConfigError::Read { path, source })
        })
    }

    /// The compiled-in Open Arms configuration with every device emulated (`asha-server demo`).
    pub fn builtin_demo() -> Result<RobotConfig, ConfigError> {
        let mut config = Self::from_parts(
            Path::new("<builtin>/robot.toml"),
            DEFAULT_ROBOT_TOML,
            |name| match name.to_str() {
                Some("hardware.toml") => Ok(DEFAULT_HARDWARE_TOML.to_owned()),
                Some("open_arms.urdf") => Ok(DEFAULT_URDF.to_owned()),
                Some("open_arms_collision.toml") => Ok(DEFAULT_COLLISION_TOML.to_owned()),
                // The emulated servos rest at their nominal zeros: the demo's calibration is
                // empty (no warning about a missing file, which a real robot would get).
                Some("calibration.toml") => Ok(String::new()),
                _ => Err(ConfigError::Read {
                    path: name.to_owned(),
                    source: std::io::Error::new(std::io::ErrorKind::NotFound, "not compiled in"),
                }),
            },
        )?;
        config.hardware = config.hardware.with_all_emulated();
        // The demo and the benchmarks start their own dashboard (with tokens of their own).
        config.dashboard = None;
        // The demo detects grasps on its pattern camera's depth with the committed weights.
        #[cfg(feature = "grasp")]
        if let Some(camera) = config
            .media
            .cameras
            .iter()
            .find(|camera| camera.depth_hz > 0.0)
        {
            config.grasp = Some(crate::grasp::settings::GraspSettings {
                weights: crate::grasp::settings::GraspWeights::Builtin {
                    name: "ggrcnn-small-synth.safetensors",
                    bytes: asha_grasp::COMMITTED_WEIGHTS,
                },
                camera: camera.name.clone(),
                rate_hz: 2.0,
                max_grasps: 5,
                min_quality: 0.2,
                robot_frame: "base_link".to_owned(),
                camera_link: "camera_optical_frame".to_owned(),
            });
        }
        Ok(config)
    }

    /// Parses and resolves a robot file whose referenced files are read by `read`.
    pub fn from_parts(
        file: &Path,
        text: &str,
        read: impl Fn(&Path) -> Result<String, ConfigError>,
    ) -> Result<RobotConfig, ConfigError> {
        let raw: RawRobot = parse_toml(file, text)?;
        let robot_id = asha_protocol::RobotId::new(&raw.robot_id)
            .map_err(|error| invalid(file, "robot_id", error.to_string()))?;
        super::validate_zenoh(&raw.zenoh, file)?;
        check_scalars(file, &raw)?;
        raw.audio
            .validate()
            .map_err(|(key, message)| invalid(file, key, message))?;
        let hardware_path = file.parent().unwrap_or(Path::new(".")).join(&raw.hardware);
        let hardware = read(&raw.hardware)
            .and_then(|text| HardwareConfig::parse(&text, &hardware_path))
            .map_err(|error| error.referenced_by(file, "hardware"))?;
        let mut warnings = Vec::new();
        let hardware = match &raw.calibration {
            Some(calibration) => {
                apply_calibration_file(file, hardware, calibration, &read, &mut warnings)?
            }
            None => hardware,
        };
        let urdf = read(&raw.urdf).map_err(|error| error.referenced_by(file, "urdf"))?;
        // Parsed once here: every chain and the collision model below come from this model.
        let model = crate::ik::RobotModel::from_urdf_str(&urdf)
            .map_err(|error| invalid(file, "urdf", error.to_string()))?;
        let (mut ik, chains) = resolve_ik(file, &raw, &model)?;
        if let Some(name) = &raw.ik.collision {
            let path = file.parent().unwrap_or(Path::new(".")).join(name);
            let config = read(name)
                .and_then(|text| super::collision::parse(&path, &text))
                .map_err(|error| error.referenced_by(file, "ik.collision"))?;
            let arms: Vec<(&str, &str)> = ik
                .arms
                .iter()
                .map(|arm| (arm.base.as_str(), arm.tip.as_str()))
                .collect();
            let root = ik
                .arms
                .first()
                .map_or("torso_link", |arm| arm.torso.as_str());
            crate::ik::CollisionModel::of_model(&model, root, &arms, config.clone())
                .map_err(|error| invalid(file, "ik.collision", error.to_string()))?;
            ik.collision = Some(config);
        }
        let safety = &raw.safety;
        let max_velocity =
            positive(file, "safety.max_velocity_deg_s", safety.max_velocity_deg_s)?.to_radians();
        let max_acceleration = positive(
            file,
            "safety.max_acceleration_deg_s2",
            safety.max_acceleration_deg_s2,
        )?
        .to_radians();
        let limits = RateLimits {
            max_velocity,
            max_acceleration,
        };
        let mut joints = actuated_joints(file, &hardware, &chains, limits)?;
        joints.extend(neck_joints(file, &raw.neck, limits)?);
        let face_weight_names: Vec<String> = law::DEFAULT_FACE_WEIGHT_NAMES
            .iter()
            .map(|name| (*name).to_owned())
            .collect();
        joints.extend(face_joints(file, &raw.face, &face_weight_names, limits)?);
        apply_overrides(file, &raw.joint, &mut joints)?;
        check_pwm_outputs(file, &hardware, &joints)?;
        let law = law_settings(file, &raw, joints, face_weight_names)?;
        let mut media = resolve_cameras(file, &raw.camera)?;
        media.cpus = raw.media.cpus.clone();
        let dashboard = resolve_dashboard(file, raw.dashboard.as_ref())?;
        let foxglove = resolve_foxglove(file, raw.foxglove.as_ref())?;
        let grasp = resolve_grasp(file, raw.grasp.as_ref(), &media, &model)?;
        #[cfg(feature = "record")]
        let record = resolve_record(file, &raw.record)?;
        #[cfg(not(feature = "record"))]
        resolve_record(file, &raw.record)?;
        Ok(RobotConfig {
            file: file.to_owned(),
            robot_id,
            urdf,
            hardware,
            zenoh: super::resolve_zenoh_paths(raw.zenoh, file.parent().unwrap_or(Path::new("."))),
            control: raw.control,
            telemetry: raw.telemetry,
            ik,
            retarget: raw.retarget,
            hands: raw.hands,
            base: raw.base,
            law,
            media,
            dashboard,
            audio: raw.audio,
            foxglove,
            #[cfg(feature = "record")]
            record,
            grasp,
            calibration_file: raw
                .calibration
                .as_ref()
                .map(|name| file.parent().unwrap_or(Path::new(".")).join(name)),
            warnings,
        })
    }
}

/// A joint's velocity and acceleration limits (rad/s, rad/s²).
#[derive(Debug, Clone, Copy)]
struct RateLimits {
    max_velocity: f64,
    max_acceleration: f64,
}

/// The scalar keys: rates, IK and retargeting numbers, pads, base driver.
fn check_scalars(file: &Path, raw: &RawRobot) -> Result<(), ConfigError> {
    positive(file, "control.rate_hz", raw.control.rate_hz)?;
    let park_s = raw.control.shutdown_park_s;
    if !(park_s.is_finite() && (0.0..=60.0).contains(&park_s)) {
        return Err(invalid(
            file,
            "control.shutdown_park_s",
            format!("{park_s} is not between 0 and 60 seconds"),
        ));
    }
    if raw.control.rate_hz > 2000.0 {
        return Err(invalid(file, "control.rate_hz", "at most 2000 Hz"));
    }
    if raw.control.realtime_priority > 99 {
        return Err(invalid(
            file,
            "control.realtime_priority",
            format!("{} is not 0 (off) to 99", raw.control.realtime_priority),
        ));
    }
    let cpus = raw.control.cpu.iter().chain(&raw.media.cpus);
    for (idx, cpu) in cpus.enumerate() {
        if *cpu >= 1024 {
            let key = if idx == 0 && raw.control.cpu.is_some() {
                "control.cpu"
            } else {
                "media.cpus"
            };
            return Err(invalid(file, key, format!("core {cpu} is not 0 to 1023")));
        }
    }
    for (key, value) in [
        ("telemetry.joint_state_hz", raw.telemetry.joint_state_hz),
        ("telemetry.pressure_hz", raw.telemetry.pressure_hz),
        ("telemetry.ik_hz", raw.telemetry.ik_hz),
        ("telemetry.base_hz", raw.telemetry.base_hz),
        ("telemetry.base_command_hz", raw.telemetry.base_command_hz),
        ("telemetry.status_hz", raw.telemetry.status_hz),
    ] {
        positive(file, key, value)?;
    }
    positive(file, "ik.budget_us", raw.ik.budget_us)?;
    positive(file, "ik.eps", raw.ik.eps)?;
    positive(file, "ik.max_jump_rad", raw.ik.max_jump_rad)?;
    positive(file, "ik.lookahead_budget_us", raw.ik.lookahead_budget_us)?;
    if raw.ik.lookahead_budget_us > raw.ik.budget_us {
        return Err(invalid(
            file,
            "ik.lookahead_budget_us",
            "must not exceed ik.budget_us",
        ));
    }
    let weight = raw.ik.best_effort_orientation_m_per_rad;
    if !(weight.is_finite() && weight >= 0.0) {
        return Err(invalid(
            file,
            "ik.best_effort_orientation_m_per_rad",
            format!("must be a non-negative number, got {weight}"),
        ));
    }
    if raw.ik.lookahead_steps > crate::ik::MAX_HORIZON {
        return Err(invalid(
            file,
            "ik.lookahead_steps",
            format!("at most {} samples", crate::ik::MAX_HORIZON),
        ));
    }
    positive(
        file,
        "retarget.operator_arm_length_m",
        raw.retarget.operator_arm_length_m,
    )?;
    positive(
        file,
        "retarget.operator_forearm_length_m",
        raw.retarget.operator_forearm_length_m,
    )?;
    let max_age_ms = raw.retarget.elbow_tracker_max_age_ms;
    if !(max_age_ms.is_finite() && (0.0..=10_000.0).contains(&max_age_ms)) {
        return Err(invalid(
            file,
            "retarget.elbow_tracker_max_age_ms",
            format!("must be between 0 and 10000 ms, got {max_age_ms}"),
        ));
    }
    positive(file, "hands.pad_full_scale_g", raw.hands.pad_full_scale_g)?;
    if raw.hands.pad_rest_raw > 1022 {
        return Err(invalid(
            file,
            "hands.pad_rest_raw",
            format!(
                "{} is not a rest reading below full scale (0..=1022)",
                raw.hands.pad_rest_raw
            ),
        ));
    }
    Ok(())
}

/// Applies the zero offsets of the calibration file named by `calibration`. A file that is not
/// there yet (before the first `calibrate-zero`) is a warning: the robot runs on the nominal
/// zeros of the hardware file. A file that is there but cannot be read or parsed is an error.
fn apply_calibration_file(
    file: &Path,
    hardware: HardwareConfig,
    calibration: &Path,
    read: &impl Fn(&Path) -> Result<String, ConfigError>,
    warnings: &mut Vec<String>,
) -> Result<HardwareConfig, ConfigError> {
    match read(calibration) {
        Ok(text) => super::hardware::apply_calibration_text(&hardware, &text, calibration)
            .map_err(|error| error.referenced_by(file, "calibration")),
        Err(ConfigError::Read { path, source })
            if source.kind() == std::io::ErrorKind::NotFound =>
        {
            warnings.push(format!(
                "{}: key `calibration`: {} does not exist: the servos run on the nominal zero offsets of the hardware file (record them with `asha-server calibrate-zero`)",
                file.display(),
                path.display()
            ));
            Ok(hardware)
        }
        Err(error) => Err(error.referenced_by(file, "calibration")),
    }
}

/// The arms' IK settings and chains (`[ik]`, `[[ik.arm]]`, checked against `[retarget]`).
fn resolve_ik(
    file: &Path,
    raw: &RawRobot,
    model: &crate::ik::RobotModel,
) -> Result<(IkSettings, Vec<(Side, crate::ik::Chain)>), ConfigError> {
    let mut arms = Vec::new();
    let mut chains = Vec::new();
    for (arm_idx, arm) in raw.ik.arm.iter().enumerate() {
        let key = format!("ik.arm[{arm_idx}]");
        let side = Side::from(arm.side);
        let chain = model
            .chain(&arm.base, &arm.tip)
            .map_err(|error| invalid(file, &key, error.to_string()))?;
        model
            .chain(&arm.torso, &arm.shoulder)
            .map_err(|error| invalid(file, format!("{key}.shoulder"), error.to_string()))?;
        if raw.retarget.follow_operator_elbow && arm.elbow.is_none() {
            return Err(invalid(
                file,
                format!("{key}.elbow"),
                "retarget.follow_operator_elbow needs the arm's elbow joint",
            ));
        }
        if let Some(elbow) = &arm.elbow
            && !chain.joint_names().iter().any(|name| name == elbow)
        {
            return Err(invalid(
                file,
                format!("{key}.elbow"),
                format!(
                    "`{elbow}` is not a movable joint of {} -> {}",
                    arm.base, arm.tip
                ),
            ));
        }
        check_neutral(file, &chain, &raw.retarget.robot_neutral_deg)?;
        chains.push((side, chain));
        arms.push(ArmSettings {
            side,
            torso: arm.torso.clone(),
            base: arm.base.clone(),
            tip: arm.tip.clone(),
            shoulder: arm.shoulder.clone(),
            elbow: arm.elbow.clone(),
        });
    }

    let ik = IkSettings {
        budget_us: raw.ik.budget_us,
        eps: raw.ik.eps,
        max_jump_rad: raw.ik.max_jump_rad,
        local_restarts: raw.ik.local_restarts,
        recovery_attempts: raw.ik.recovery_attempts,
        lookahead_steps: raw.ik.lookahead_steps,
        lookahead_budget_us: raw.ik.lookahead_budget_us,
        best_effort_orientation_m_per_rad: raw.ik.best_effort_orientation_m_per_rad,
        arms,
        collision: None,
    };
    Ok((ik, chains))
}

/// Every actuated joint of the hardware file (in hardware order) as a law joint: IK joints
/// from their arm, finger joints from their glove channel, girdle joints fixed.
fn actuated_joints(
    file: &Path,
    hardware: &HardwareConfig,
    chains: &[(Side, crate::ik::Chain)],
    limits: RateLimits,
) -> Result<Vec<JointConfig>, ConfigError> {
    let RateLimits {
        max_velocity,
        max_acceleration,
    } = limits;
    // The actuated joints, in hardware order, with their limits.
    let mut actuated: Vec<(String, f64, f64)> = Vec::new();
    for joint in &hardware.joints {
        let limits = joint.transmission.limits;
        actuated.push((joint.name.clone(), limits.lower_rad, limits.upper_rad));
    }
    for wrist in &hardware.wrists {
        let roll = wrist.transmission.roll_limits;
        let pitch = wrist.transmission.pitch_limits;
        actuated.push((wrist.roll_joint.clone(), roll.lower_rad, roll.upper_rad));
        actuated.push((wrist.pitch_joint.clone(), pitch.lower_rad, pitch.upper_rad));
    }
    for girdle in &hardware.girdles {
        let limits = girdle.transmission.limits;
        actuated.push((girdle.joint.clone(), limits.lower_rad, limits.upper_rad));
    }

    let mut joints = Vec::new();
    for (name, lower, upper) in actuated {
        let ik = chains.iter().find_map(|(side, chain)| {
            chain
                .joint_names()
                .iter()
                .position(|joint| *joint == name)
                .map(|index| (*side, index))
        });
        let (group, source) = if let Some((side, index)) = ik {
            let group = if side == Side::Left {
                JointGroup::LeftArm
            } else {
                JointGroup::RightArm
            };
            (group, JointSource::Ik { side, index })
        } else if let (Some(channel), Some(side)) = (hand_channel(&name), side_of(&name)) {
            let group = if side == Side::Left {
                JointGroup::LeftHand
            } else {
                JointGroup::RightHand
            };
            (
                group,
                JointSource::Hand {
                    side,
                    channel,
                    open_rad: lower.max(0.0).min(upper),
                    closed_rad: upper,
                },
            )
        } else if name.contains("shoulder_elevation") || name.contains("shoulder_protraction") {
            (JointGroup::Girdle, JointSource::Fixed)
        } else {
            return Err(invalid(
                file,
                "hardware",
                format!("joint {name} is neither on an IK chain, a finger, nor a girdle joint"),
            ));
        };
        joints.push(JointConfig {
            rest_rad: 0.0_f64.clamp(lower, upper),
            name,
            group,
            source,
            lower_rad: lower,
            upper_rad: upper,
            max_velocity_rad_s: max_velocity,
            max_acceleration_rad_s2: max_acceleration,
            has_feedback: true,
        });
    }
    // IK joints without an actuator cannot be driven: refuse rather than silently ignore.
    for (side, chain) in chains {
        for name in chain.joint_names() {
            if !joints.iter().any(|joint| &joint.name == name) {
                return Err(invalid(
                    file,
                    "ik.arm",
                    format!("{side:?} chain joint {name} has no actuator in the hardware file"),
                ));
            }
        }
    }
    Ok(joints)
}

/// The `[[neck]]` joints.
/// `limits_deg` of a neck or face joint as radians: both finite, lower below upper.
fn joint_limits(file: &Path, key: &str, limits_deg: [f64; 2]) -> Result<(f64, f64), ConfigError> {
    let [lower, upper] = limits_deg;
    if !(lower.is_finite() && upper.is_finite() && lower < upper) {
        return Err(invalid(
            file,
            format!("{key}.limits_deg"),
            format!("[{lower}, {upper}] must be finite with the lower limit below the upper"),
        ));
    }
    Ok((lower.to_radians(), upper.to_radians()))
}

/// `value` when it is finite.
fn finite(file: &Path, key: String, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(invalid(
            file,
            key,
            format!("{value} is not a finite number"),
        ))
    }
}

fn neck_joints(
    file: &Path,
    necks: &[RawNeck],
    limits: RateLimits,
) -> Result<Vec<JointConfig>, ConfigError> {
    let RateLimits {
        max_velocity,
        max_acceleration,
    } = limits;
    let mut joints = Vec::new();
    for (neck_idx, neck) in necks.iter().enumerate() {
        let key = format!("neck[{neck_idx}]");
        let axis = NeckAxis::from(neck.axis);
        let (lower, upper) = joint_limits(file, &key, neck.limits_deg)?;
        joints.push(JointConfig {
            name: neck.name.clone(),
            group: JointGroup::Head,
            source: JointSource::Neck {
                axis,
                gain: finite(file, format!("{key}.gain"), neck.gain)?,
                offset_rad: finite(file, format!("{key}.offset_deg"), neck.offset_deg)?
                    .to_radians(),
            },
            lower_rad: lower,
            upper_rad: upper,
            max_velocity_rad_s: max_velocity,
            max_acceleration_rad_s2: max_acceleration,
            rest_rad: 0.0_f64.clamp(lower, upper),
            has_feedback: false,
        });
    }
    Ok(joints)
}

/// The `[[face]]` joints, their terms resolved against the face weight names.
fn face_joints(
    file: &Path,
    faces: &[RawFace],
    face_weight_names: &[String],
    limits: RateLimits,
) -> Result<Vec<JointConfig>, ConfigError> {
    let RateLimits {
        max_velocity,
        max_acceleration,
    } = limits;
    let mut joints = Vec::new();
    for (face_idx, face) in faces.iter().enumerate() {
        let key = format!("face[{face_idx}]");
        let mut terms = Vec::new();
        for (weight, gain_deg) in &face.terms {
            let weight_idx = face_weight_names
                .iter()
                .position(|name| name == weight)
                .ok_or_else(|| {
                    invalid(file, format!("{key}.terms.{weight}"), "unknown face weight")
                })?;
            terms.push(FaceTerm {
                weight_idx,
                gain_rad: finite(file, format!("{key}.terms.{weight}"), *gain_deg)?.to_radians(),
            });
        }
        let (lower, upper) = joint_limits(file, &key, face.limits_deg)?;
        let offset_rad = finite(file, format!("{key}.offset_deg"), face.offset_deg)?.to_radians();
        joints.push(JointConfig {
            name: face.name.clone(),
            group: JointGroup::Face,
            source: JointSource::Face { terms, offset_rad },
            lower_rad: lower,
            upper_rad: upper,
            max_velocity_rad_s: 4.0 * max_velocity,
            max_acceleration_rad_s2: 4.0 * max_acceleration,
            rest_rad: offset_rad.clamp(lower, upper),
            has_feedback: false,
        });
    }
    Ok(joints)
}

/// The `[[joint]]` overrides of single joints' limits and rest.
fn apply_overrides(
    file: &Path,
    overrides: &[RawJointOverride],
    joints: &mut [JointConfig],
) -> Result<(), ConfigError> {
    for (override_idx, entry) in overrides.iter().enumerate() {
        let key = format!("joint[{override_idx}]");
        let joint = joints
            .iter_mut()
            .find(|joint| joint.name == entry.name)
            .ok_or_else(|| {
                invalid(
                    file,
                    format!("{key}.name"),
                    format!("no joint named {}", entry.name),
                )
            })?;
        if let Some(value) = entry.max_velocity_deg_s {
            joint.max_velocity_rad_s =
                positive(file, &format!("{key}.max_velocity_deg_s"), value)?.to_radians();
        }
        if let Some(value) = entry.max_acceleration_deg_s2 {
            joint.max_acceleration_rad_s2 =
                positive(file, &format!("{key}.max_acceleration_deg_s2"), value)?.to_radians();
        }
        if let Some(value) = entry.rest_deg {
            let rest = value.to_radians();
            if !(joint.lower_rad..=joint.upper_rad).contains(&rest) {
                return Err(invalid(
                    file,
                    format!("{key}.rest_deg"),
                    "outside the joint limits",
                ));
            }
            joint.rest_rad = rest;
        }
    }

    Ok(())
}

/// Every PWM output drives a neck or face joint of this file.
fn check_pwm_outputs(
    file: &Path,
    hardware: &HardwareConfig,
    joints: &[JointConfig],
) -> Result<(), ConfigError> {
    for pwm in &hardware.pwms {
        let joint = joints.iter().find(|joint| joint.name == pwm.joint);
        if !joint.is_some_and(|joint| matches!(joint.group, JointGroup::Head | JointGroup::Face)) {
            return Err(invalid(
                file,
                "hardware",
                format!(
                    "pwm output {} is not a [[neck]] or [[face]] joint of this file",
                    pwm.joint
                ),
            ));
        }
    }
    Ok(())
}

/// The law's settings: the joints, `[safety]` (watchdogs, soft start, torque policies,
/// derating) and the pedal mapping of `[base]`.
fn law_settings(
    file: &Path,
    raw: &RawRobot,
    joints: Vec<JointConfig>,
    face_weight_names: Vec<String>,
) -> Result<LawSettings, ConfigError> {
    let safety = &raw.safety;
    let mut law = LawSettings::with_joints(joints, face_weight_names);
    for watchdog in &mut law.watchdogs {
        watchdog.hold_after_us =
            (positive(file, "safety.hold_after_ms", safety.hold_after_ms)? * 1000.0) as u64;
        watchdog.park_after_us =
            (positive(file, "safety.park_after_ms", safety.park_after_ms)? * 1000.0) as u64;
    }
    law.soft_start.duration_us =
        (positive(file, "safety.soft_start_ms", safety.soft_start_ms)? * 1000.0) as u64;
    law.soft_start.initial_velocity_scale = safety.soft_start_initial_velocity_scale;
    law.park.velocity_scale = safety.park_velocity_scale;
    law.torque.idle = safety.torque_idle.into();
    law.torque.estop = safety.torque_estop.into();
    law.torque.parked = safety.torque_parked.into();
    law.torque.disabled_joint = safety.torque_disabled_joint.into();
    law.derate.temp_warn_c = safety.temperature_warn_c;
    law.derate.temp_critical_c = safety.temperature_critical_c;
    law.derate.load_warn = safety.load_warn;
    law.derate.load_critical = safety.load_critical;
    let base = &raw.base;
    let axes = [base.forward_axis, base.reverse_axis, base.turn_axis];
    if axes.iter().any(|axis| *axis >= law.base.axes.len())
        || axes[0] == axes[1]
        || axes[0] == axes[2]
        || axes[1] == axes[2]
    {
        return Err(invalid(
            file,
            "base.forward_axis",
            "forward, reverse and turn need three different axes 0..=2",
        ));
    }
    for axis in &mut law.base.axes {
        axis.linear_m_s = 0.0;
        axis.angular_rad_s = 0.0;
        axis.deadband = base.deadband;
    }
    law.base.axes[base.forward_axis].linear_m_s = base.forward_m_s;
    law.base.axes[base.reverse_axis].linear_m_s = -base.reverse_m_s.abs();
    law.base.axes[base.turn_axis].angular_rad_s = base.turn_rad_s;
    law.base.max_linear_acc_m_s2 =
        positive(file, "base.max_linear_acc_m_s2", base.max_linear_acc_m_s2)?;
    law.base.max_angular_acc_rad_s2 = positive(
        file,
        "base.max_angular_acc_rad_s2",
        base.max_angular_acc_rad_s2,
    )?;
    // The control law validates the whole set (limits, rests, sources) once more.
    law::LawConfig::new(law.clone()).map_err(|error| invalid(file, "safety", error.to_string()))?;

    Ok(law)
}

#[cfg(test)]
mod tests;

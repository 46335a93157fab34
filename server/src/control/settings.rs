//! The control module's own settings: the control thread's rate, the arms' IK chains and
//! solver settings, and the default retargeting. [`crate::config`] reads them from
//! `robot.toml` (`[control]`, `[ik]`, `[[ik.arm]]`, `[retarget]`) and builds
//! [`ControllerSettings`]; nothing here reads a file.

use serde::Deserialize;

use super::law::{LawSettings, Side};

/// Everything the control thread needs, built by the configuration.
#[derive(Debug, Clone)]
pub struct ControllerSettings {
    /// The control thread's timing.
    pub control: ControlSettings,
    /// The safety law (joint list included).
    pub law: LawSettings,
    /// Tracking IK of both arms.
    pub ik: IkSettings,
    /// Default retargeting (until the operator calibrates).
    pub retarget: RetargetSettings,
    /// The robot description (URDF text) the arms' chains come from.
    pub urdf: String,
}

/// `[control]`: the control thread.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlSettings {
    /// Fixed step rate (Hz); default 200.
    pub rate_hz: f64,
    /// Also step as soon as a fresh operator sample arrives; default true.
    pub wake_on_input: bool,
    /// Shortest time between two steps (µs), so that wake-ups never outrun what the bus can
    /// carry; default 500.
    pub min_step_interval_us: u64,
    /// On shutdown, the arms park for at most this long before torque goes off (s); 0 turns
    /// torque off at once. Default 5.
    pub shutdown_park_s: f64,
    /// Pin the control thread to this core (absent: not pinned).
    pub cpu: Option<usize>,
    /// Run the control thread under `SCHED_FIFO` at this priority, 1–99, when the system
    /// permits (0: ordinary scheduling). Default 0.
    pub realtime_priority: u8,
}

impl ControlSettings {
    /// Where the control thread runs.
    pub fn placement(&self) -> crate::placement::Placement {
        crate::placement::Placement {
            cpus: self.cpu.into_iter().collect(),
            realtime_priority: self.realtime_priority,
        }
    }
}

impl Default for ControlSettings {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            wake_on_input: true,
            min_step_interval_us: 500,
            shutdown_park_s: 5.0,
            cpu: None,
            realtime_priority: 0,
        }
    }
}

/// One arm's IK chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSettings {
    /// Which arm.
    pub side: Side,
    /// The torso link the operator's chest maps to.
    pub torso: String,
    /// First link of the IK chain (after the shoulder girdle).
    pub base: String,
    /// The hand link whose pose IK controls.
    pub tip: String,
    /// The link at the shoulder centre (reach is measured from it).
    pub shoulder: String,
    /// The chain's elbow joint, whose origin follows the operator's elbow in the null space
    /// (optional).
    pub elbow: Option<String>,
}

/// IK settings.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSettings {
    /// Time budget per solve in the control loop (µs).
    pub budget_us: f64,
    /// Tight tolerance (per axis).
    pub eps: f64,
    /// Largest joint change per step (rad).
    pub max_jump_rad: f64,
    /// Random restarts inside the jump box before a step gives up.
    pub local_restarts: u32,
    /// Global descents searched when the target is out of reach of the current branch.
    pub recovery_attempts: u32,
    /// Tracker samples the look-ahead simulates ahead along the extrapolated hand path
    /// (0 = off); see `ik::Lookahead`.
    pub lookahead_steps: usize,
    /// Deadline of the look-ahead per arm and sample, counted from the start of the solve (µs,
    /// at most `budget_us`); it stops within one simulated step of it.
    pub lookahead_budget_us: f64,
    /// When a hand pose has no exact solution (an orientation beyond the wrist's range), the
    /// best effort weighs orientation error by this many metres per radian against position
    /// error: small keeps the hand where the operator's hand is (see `ik::TrackingConfig`).
    pub best_effort_orientation_m_per_rad: f64,
    /// Both arms.
    pub arms: Vec<ArmSettings>,
    /// Self-collision avoidance (`[ik] collision`, the collision config file); None: off.
    pub collision: Option<crate::ik::CollisionConfig>,
}

impl IkSettings {
    /// The settings of the `side` arm, if configured.
    pub fn arm(&self, side: Side) -> Option<&ArmSettings> {
        self.arms.iter().find(|arm| arm.side == side)
    }
}

/// `[retarget]`: operator-to-robot mapping used until the operator sends a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RetargetSettings {
    /// Operator shoulder-to-wrist length (m); default 0.55.
    pub operator_arm_length_m: f64,
    /// Left shoulder in the chest tracker's frame (m); the right one is its mirror.
    pub operator_left_shoulder_in_chest_m: [f64; 3],
    /// The operator's left wrist in the chest tracker's frame in the neutral teleoperation pose
    /// (elbows bent, forearms forward), metres; the right one is its mirror.
    pub operator_left_wrist_neutral_in_chest_m: [f64; 3],
    /// The robot arm's posture that the operator's neutral pose maps to, degrees, in IK chain
    /// order (shoulder pitch, roll, yaw, elbow, wrist yaw, roll, pitch); default elbow at 90°.
    pub robot_neutral_deg: [f64; 7],
    /// Reach limit as a fraction of the robot's arm length; default 0.98.
    pub max_reach_fraction: f64,
    /// Smallest reach (m); default 0.08.
    pub min_reach_m: f64,
    /// Operator forearm length, elbow to wrist tracker (m); default 0.26.
    pub operator_forearm_length_m: f64,
    /// The robot's elbow follows the operator's, estimated from the wrist tracker's
    /// orientation (its forearm axis is calibrated in the neutral pose, forearms forward);
    /// default false (not yet validated with a human operator). Needs `elbow` on the
    /// `[[ik.arm]]`.
    pub follow_operator_elbow: bool,
    /// An elbow tracker sample (protocol 1.2, `TrackerFrame.left_elbow`/`right_elbow`) is the
    /// elbow goal for this long after the tracker frame that carried it, judged by the frames'
    /// own timestamps (ms); older, and the arm falls back to the estimate above (when
    /// `follow_operator_elbow`) or to no elbow goal. 0 ignores elbow trackers. Default 50.
    /// Needs `elbow` on the `[[ik.arm]]`.
    pub elbow_tracker_max_age_ms: f64,
}

impl Default for RetargetSettings {
    fn default() -> Self {
        Self {
            operator_arm_length_m: 0.55,
            operator_left_shoulder_in_chest_m: [0.0, 0.18, 0.0],
            operator_left_wrist_neutral_in_chest_m: [0.26, 0.15, -0.14],
            robot_neutral_deg: [0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0],
            max_reach_fraction: 0.98,
            min_reach_m: 0.08,
            operator_forearm_length_m: 0.26,
            follow_operator_elbow: false,
            elbow_tracker_max_age_ms: 30.0,
        }
    }
}

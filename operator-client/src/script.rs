//! Scripted operator motions: wave, reach, grasp, drive and a combined demo, as pure functions of time.
//!
//! Nothing here reads a clock: the caller passes the script time `t_s`, the sequence number and the
//! source timestamp, so the same module drives the operator client's scripted source, the server's
//! `demo` command and the tests, and two calls with the same arguments give the same frames.
//!
//! The tracking space follows REP-103 (x forward, y left, z up, metres, origin on the floor under the
//! operator).
//! The scripted operator stands upright facing +x with the chest tracker at [`CHEST_HEIGHT_M`];
//! every wrist target is placed by a direction and a reach length from its shoulder, and both are
//! interpolated separately, so the wrist always stays between [`MIN_REACH_M`] and [`MAX_REACH_M`]
//! from the shoulder and in front of the body, as a real arm would.
//! Every motion starts and ends in the neutral pose (elbows bent, forearms forward), so the loop and
//! the switches between the parts of the demo are continuous.

use std::collections::BTreeMap;

use asha_protocol::Header;
use asha_protocol::geometry::Pose;
use asha_protocol::operator_to_robot::{
    FaceChannel, FaceFrame, GloveFrame, HandFlex, HmdPose, PedalFrame, TrackerFrame, TrackerPose,
};
use nalgebra::{UnitQuaternion, Vector3};

use crate::calibration::CapturePose;

/// Height of the chest tracker above the floor, metres.
pub const CHEST_HEIGHT_M: f64 = 1.30;
/// Left shoulder in the chest tracker's frame, metres (the right one mirrors it in y).
pub const LEFT_SHOULDER_IN_CHEST: [f64; 3] = [-0.04, 0.18, 0.12];
/// Headset position in the chest tracker's frame, metres.
pub const HMD_IN_CHEST: [f64; 3] = [0.02, 0.0, 0.33];
/// Shortest shoulder-to-wrist distance any script produces, metres.
pub const MIN_REACH_M: f64 = 0.25;
/// Longest shoulder-to-wrist distance any script produces, metres.
pub const MAX_REACH_M: f64 = 0.55;
/// The scripted operator's straight-arm length (shoulder to wrist centre), metres: what a
/// calibration from [`calibration_trackers`] measures.
pub const ARM_LENGTH_M: f64 = 0.55;
/// The scripted operator's upper arm (shoulder to elbow centre), metres; the forearm is the rest
/// of [`ARM_LENGTH_M`].
pub const UPPER_ARM_M: f64 = 0.30;
/// The scripted operator's forearm (elbow centre to wrist centre), metres.
pub const FOREARM_M: f64 = ARM_LENGTH_M - UPPER_ARM_M;

const WAVE_S: f64 = 6.0;
const REACH_S: f64 = 6.0;
const GRASP_S: f64 = 6.0;
const DRIVE_S: f64 = 8.0;
const RAMP_S: f64 = 1.0;

/// One of the built-in motions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ScriptKind {
    /// The right hand rises beside the head and waves; the face smiles.
    Wave,
    /// Both arms reach forward and come back.
    Reach,
    /// The right hand reaches forward and down, closes the glove, holds, opens and returns.
    Grasp,
    /// Arms at rest, the pedals drive forward, brake, then turn, with the deadman held.
    Drive,
    /// Wave, reach, grasp and drive one after the other.
    Demo,
}

impl ScriptKind {
    /// Every script.
    pub const ALL: [ScriptKind; 5] = [
        ScriptKind::Wave,
        ScriptKind::Reach,
        ScriptKind::Grasp,
        ScriptKind::Drive,
        ScriptKind::Demo,
    ];

    /// The name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ScriptKind::Wave => "wave",
            ScriptKind::Reach => "reach",
            ScriptKind::Grasp => "grasp",
            ScriptKind::Drive => "drive",
            ScriptKind::Demo => "demo",
        }
    }

    /// Length of one cycle, seconds; the script repeats after it.
    pub fn period_s(self) -> f64 {
        match self {
            ScriptKind::Wave => WAVE_S,
            ScriptKind::Reach => REACH_S,
            ScriptKind::Grasp => GRASP_S,
            ScriptKind::Drive => DRIVE_S,
            ScriptKind::Demo => WAVE_S + REACH_S + GRASP_S + DRIVE_S,
        }
    }
}

impl std::fmt::Display for ScriptKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A script name that is not one of [`ScriptKind::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown script {name:?} (expected wave, reach, grasp, drive or demo)")]
pub struct UnknownScript {
    /// The name given (truncated to 40 characters).
    pub name: String,
}

impl std::str::FromStr for ScriptKind {
    type Err = UnknownScript;
    fn from_str(name: &str) -> Result<Self, Self::Err> {
        ScriptKind::ALL
            .into_iter()
            .find(|kind| kind.name() == name)
            .ok_or_else(|| UnknownScript {
                name: name.chars().take(40).collect(),
            })
    }
}

/// Every operator stream at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorFrames {
    /// Chest and wrist trackers.
    pub trackers: TrackerFrame,
    /// Headset.
    pub hmd: HmdPose,
    /// Glove flex.
    pub gloves: GloveFrame,
    /// Pedals and deadman.
    pub pedals: PedalFrame,
    /// Face weights (every channel).
    pub face: FaceFrame,
}

/// A built-in motion, evaluated at any time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Script {
    kind: ScriptKind,
    elbows: bool,
}

/// Which part of a script is active at a time, and the time inside that part.
#[derive(Debug, Clone, Copy)]
struct Phase {
    kind: ScriptKind,
    t_s: f64,
}

/// The body pose of one instant, before it becomes protocol messages.
struct Body {
    chest_position: Vector3<f64>,
    chest_orientation: UnitQuaternion<f64>,
    left_wrist: Vector3<f64>,
    right_wrist: Vector3<f64>,
    left_wrist_orientation: UnitQuaternion<f64>,
    right_wrist_orientation: UnitQuaternion<f64>,
    left_elbow: Vector3<f64>,
    right_elbow: Vector3<f64>,
    head_orientation: UnitQuaternion<f64>,
}

impl Script {
    /// The script `kind`, without elbow trackers.
    pub fn new(kind: ScriptKind) -> Self {
        Self {
            kind,
            elbows: false,
        }
    }

    /// The same script with (`true`) or without elbow trackers in its tracker frames (protocol
    /// 1.2): each elbow is where the scripted arm's own two-link model (upper arm
    /// [`UPPER_ARM_M`], forearm [`FOREARM_M`]) puts it for that wrist, hanging down and out.
    pub fn with_elbows(self, elbows: bool) -> Self {
        Self { elbows, ..self }
    }

    /// Whether the tracker frames carry elbow trackers.
    pub fn elbows(&self) -> bool {
        self.elbows
    }

    /// Which script this is.
    pub fn kind(&self) -> ScriptKind {
        self.kind
    }

    /// Every stream at script time `t_s` (seconds; wraps at the period; NaN counts as 0), with
    /// `seq` and `stamp_us` in every header.
    pub fn frames_at(&self, t_s: f64, seq: u64, stamp_us: u64) -> OperatorFrames {
        let header = Header::new(seq, stamp_us);
        OperatorFrames {
            trackers: self.trackers_at(t_s, header),
            hmd: self.hmd_at(t_s, header),
            gloves: self.gloves_at(t_s, header),
            pedals: self.pedals_at(t_s, header),
            face: self.face_at(t_s, header),
        }
    }

    /// The trackers at `t_s`.
    pub fn trackers_at(&self, t_s: f64, header: Header) -> TrackerFrame {
        let body = body(self.phase(t_s));
        TrackerFrame {
            header,
            chest: tracker(body.chest_position, body.chest_orientation),
            left_wrist: tracker(body.left_wrist, body.left_wrist_orientation),
            right_wrist: tracker(body.right_wrist, body.right_wrist_orientation),
            left_elbow: self
                .elbows
                .then(|| tracker(body.left_elbow, body.chest_orientation)),
            right_elbow: self
                .elbows
                .then(|| tracker(body.right_elbow, body.chest_orientation)),
        }
    }

    /// The headset at `t_s`.
    pub fn hmd_at(&self, t_s: f64, header: Header) -> HmdPose {
        let body = body(self.phase(t_s));
        let position = body.chest_position + body.chest_orientation * Vector3::from(HMD_IN_CHEST);
        HmdPose {
            header,
            pose: Pose {
                position: position.into(),
                orientation: quaternion(body.chest_orientation * body.head_orientation),
            },
            valid: true,
        }
    }

    /// The gloves at `t_s`.
    pub fn gloves_at(&self, t_s: f64, header: Header) -> GloveFrame {
        let phase = self.phase(t_s);
        let relaxed = hand(0.15, 0.2, 0.2);
        let (left, right) = match phase.kind {
            ScriptKind::Wave => {
                let open = envelope(phase.t_s, WAVE_S);
                (relaxed, blend_hand(relaxed, hand(0.0, 0.1, 0.7), open))
            }
            ScriptKind::Grasp => (
                relaxed,
                blend_hand(relaxed, hand(0.85, 0.8, 0.1), grip(phase.t_s)),
            ),
            _ => (relaxed, relaxed),
        };
        GloveFrame {
            header,
            left,
            right,
        }
    }

    /// The pedals at `t_s`: `[left, middle, right]`; drive uses right (throttle), then middle (brake),
    /// then left, with the deadman held for the whole drive.
    pub fn pedals_at(&self, t_s: f64, header: Header) -> PedalFrame {
        let phase = self.phase(t_s);
        let (axes, deadman) = match phase.kind {
            ScriptKind::Drive => {
                let t = phase.t_s;
                let throttle = 0.5 * pulse(t, 0.5, 4.5);
                let brake = 0.8 * pulse(t, 4.5, 5.5);
                let left = 0.4 * pulse(t, 5.5, 7.5);
                ([left, brake, throttle], (0.25..DRIVE_S - 0.25).contains(&t))
            }
            _ => ([0.0; 3], false),
        };
        PedalFrame {
            header,
            axes: axes.map(|value| value.clamp(0.0, 1.0)),
            deadman,
            buttons: 0,
        }
    }

    /// The face weights at `t_s` (every channel).
    pub fn face_at(&self, t_s: f64, header: Header) -> FaceFrame {
        let phase = self.phase(t_s);
        let t = phase.t_s;
        let (smile, look_yaw, look_pitch) = match phase.kind {
            ScriptKind::Wave => (0.7 * envelope(t, WAVE_S), 0.4 * envelope(t, WAVE_S), 0.1),
            ScriptKind::Grasp => (0.1, 0.0, -0.4 * envelope(t, GRASP_S)),
            _ => (0.1, 0.0, 0.0),
        };
        let blink = if t.rem_euclid(4.0) < 0.15 { 1.0 } else { 0.0 };
        let talk = 0.1 * (1.0 + (std::f64::consts::TAU * 3.0 * t).sin());
        let mut weights = BTreeMap::new();
        for channel in FaceChannel::ALL {
            let value = match channel {
                FaceChannel::JawOpen => talk,
                FaceChannel::LipCornerLeft | FaceChannel::LipCornerRight => smile,
                FaceChannel::BlinkLeft | FaceChannel::BlinkRight => blink,
                FaceChannel::BrowLeft | FaceChannel::BrowRight => 0.3 * smile,
                FaceChannel::GazeYaw => look_yaw,
                FaceChannel::GazePitch => look_pitch,
                _ => 0.0,
            };
            let (min, max) = channel.range();
            weights.insert(channel, value.clamp(min, max));
        }
        FaceFrame { header, weights }
    }

    /// Both shoulders' positions in the tracking space at `t_s`, `[left, right]`; the scripted wrists
    /// stay within [`MIN_REACH_M`]..=[`MAX_REACH_M`] of them.
    pub fn shoulders_at(&self, t_s: f64) -> [[f64; 3]; 2] {
        let body = body(self.phase(t_s));
        [Side::Left, Side::Right].map(|side| {
            (body.chest_position + body.chest_orientation * side.shoulder_in_chest()).into()
        })
    }

    fn phase(&self, t_s: f64) -> Phase {
        let t_s = if t_s.is_finite() { t_s } else { 0.0 };
        let t_s = t_s.rem_euclid(self.kind.period_s());
        match self.kind {
            ScriptKind::Demo => {
                let mut start = 0.0;
                for kind in [ScriptKind::Wave, ScriptKind::Reach, ScriptKind::Grasp] {
                    if t_s < start + kind.period_s() {
                        return Phase {
                            kind,
                            t_s: t_s - start,
                        };
                    }
                    start += kind.period_s();
                }
                Phase {
                    kind: ScriptKind::Drive,
                    t_s: (t_s - start).clamp(0.0, DRIVE_S),
                }
            }
            kind => Phase { kind, t_s },
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Side {
    Left,
    Right,
}

impl Side {
    /// +1 for the left side, −1 for the right.
    fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }

    fn shoulder_in_chest(self) -> Vector3<f64> {
        let [x, y, z] = LEFT_SHOULDER_IN_CHEST;
        Vector3::new(x, self.sign() * y, z)
    }

    /// Neutral wrist offset from the shoulder in the chest frame: elbow bent, forearm forward.
    fn neutral_wrist(self) -> Vector3<f64> {
        Vector3::new(0.30, -self.sign() * 0.03, -0.26)
    }
}

/// The elbow of a two-link arm (upper arm [`UPPER_ARM_M`], forearm [`FOREARM_M`]) whose wrist is
/// at `wrist` from the shoulder (chest axes): on the circle of elbow points, the one closest to
/// hanging down and slightly out to `side`, as a relaxed person's elbow.
fn elbow_for(side: Side, wrist: Vector3<f64>) -> Vector3<f64> {
    let reach = wrist
        .norm()
        .clamp((UPPER_ARM_M - FOREARM_M).abs() + 1e-6, ARM_LENGTH_M - 1e-6);
    let axis = wrist.try_normalize(1e-9).unwrap_or_else(Vector3::x);
    // Distance of the circle's centre from the shoulder along the axis, and its radius.
    let along = (UPPER_ARM_M * UPPER_ARM_M - FOREARM_M * FOREARM_M + reach * reach) / (2.0 * reach);
    let radius = (UPPER_ARM_M * UPPER_ARM_M - along * along).max(0.0).sqrt();
    let preferred = Vector3::new(0.0, 0.35 * side.sign(), -1.0);
    let swivel = (preferred - axis * axis.dot(&preferred))
        .try_normalize(1e-9)
        .unwrap_or_else(|| Vector3::new(0.0, side.sign(), 0.0));
    axis * along + swivel * radius
}

/// A wrist target relative to the shoulder, reached with weight `weight` (0 = neutral, 1 = target):
/// the direction and the length are interpolated separately, so the reach stays between the two.
fn reach_towards(side: Side, target: Vector3<f64>, weight: f64) -> Vector3<f64> {
    let neutral = side.neutral_wrist();
    let weight = weight.clamp(0.0, 1.0);
    let length = neutral.norm() + (target.norm() - neutral.norm()) * weight;
    let direction = neutral.normalize().lerp(&target.normalize(), weight);
    let direction = direction
        .try_normalize(1e-9)
        .unwrap_or_else(|| neutral.normalize());
    direction * length
}

fn body(phase: Phase) -> Body {
    let t = phase.t_s;
    let tau = std::f64::consts::TAU;
    let breathing = 0.003 * (tau * 0.25 * t).sin();
    let chest_position = Vector3::new(0.0, 0.0, CHEST_HEIGHT_M + breathing);
    let chest_orientation =
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.03 * (tau * 0.1 * t).sin());
    let mut left = Side::Left.neutral_wrist();
    let mut right = Side::Right.neutral_wrist();
    let mut left_rotation = UnitQuaternion::identity();
    let mut right_rotation = UnitQuaternion::identity();
    let mut head = UnitQuaternion::identity();
    match phase.kind {
        ScriptKind::Wave => {
            let weight = envelope(t, WAVE_S);
            let sway = (tau * 1.5 * t).sin();
            let target = Vector3::new(0.18, -0.18 + 0.08 * sway, 0.30);
            right = reach_towards(Side::Right, target, weight);
            // The raised forearm tilts the wrist tracker up by about 70°, as a person's does; a
            // hand that high but tilted only 34° is beyond the robot's ±22.5° wrist pitch
            // (issue 19: the right arm missed the tight IK stage in 80 % of the wave).
            right_rotation =
                UnitQuaternion::from_euler_angles(0.5 * sway * weight, -1.2 * weight, 0.0);
            head = UnitQuaternion::from_euler_angles(0.0, -0.1 * weight, -0.3 * weight);
        }
        ScriptKind::Reach => {
            let weight = envelope(t, REACH_S);
            let sway = 0.04 * (tau * 0.5 * t).sin();
            left = reach_towards(Side::Left, Vector3::new(0.48, -0.02, -0.08 + sway), weight);
            right = reach_towards(Side::Right, Vector3::new(0.48, 0.02, -0.08 - sway), weight);
            let pitch = UnitQuaternion::from_euler_angles(0.0, -0.2 * weight, 0.0);
            left_rotation = pitch;
            right_rotation = pitch;
        }
        ScriptKind::Grasp => {
            let weight = envelope(t, GRASP_S);
            right = reach_towards(Side::Right, Vector3::new(0.40, 0.04, -0.20), weight);
            right_rotation = UnitQuaternion::from_euler_angles(0.0, 0.3 * weight, 0.2 * weight);
            head = UnitQuaternion::from_euler_angles(0.0, 0.35 * weight, 0.0);
        }
        ScriptKind::Drive | ScriptKind::Demo => {
            let steer = 0.02 * (tau * 0.25 * t).sin();
            left += Vector3::new(0.0, 0.0, steer);
            right -= Vector3::new(0.0, 0.0, steer);
        }
    }
    let shoulder = |side: Side| chest_position + chest_orientation * side.shoulder_in_chest();
    Body {
        chest_position,
        chest_orientation,
        left_wrist: shoulder(Side::Left) + chest_orientation * left,
        right_wrist: shoulder(Side::Right) + chest_orientation * right,
        left_wrist_orientation: chest_orientation * left_rotation,
        right_wrist_orientation: chest_orientation * right_rotation,
        left_elbow: shoulder(Side::Left) + chest_orientation * elbow_for(Side::Left, left),
        right_elbow: shoulder(Side::Right) + chest_orientation * elbow_for(Side::Right, right),
        head_orientation: head,
    }
}

/// The scripted operator holding a calibration pose (see [`crate::calibration`]): standing
/// upright facing +x, arms straight down with the palms against the thighs (neutral) or straight
/// out to the sides, palms down (T-pose); the wrist trackers sit `tracker_thickness_m` out from the
/// wrist centres on the back of the wrists.
/// `index` moves every tracker by a deterministic sub-millimetre wobble, as a person holding
/// still would.
pub fn calibration_trackers(
    pose: CapturePose,
    tracker_thickness_m: f64,
    index: u64,
    header: Header,
) -> TrackerFrame {
    let chest_position = Vector3::new(0.0, 0.0, CHEST_HEIGHT_M);
    let phase = index as f64;
    let wobble = Vector3::new(phase.sin(), (1.7 * phase).cos(), 0.0) * 0.0005;
    let wrist = |side: Side| {
        let (direction, rotation) = match pose {
            CapturePose::Neutral => (-Vector3::z(), UnitQuaternion::identity()),
            // The arm abducts 90° about +x (left) or −x (right).
            _ => (
                Vector3::y() * side.sign(),
                UnitQuaternion::from_euler_angles(
                    side.sign() * std::f64::consts::FRAC_PI_2,
                    0.0,
                    0.0,
                ),
            ),
        };
        let centre = side.shoulder_in_chest() + direction * ARM_LENGTH_M;
        let outward = rotation * Vector3::new(0.0, side.sign() * tracker_thickness_m, 0.0);
        tracker(chest_position + centre + outward + wobble, rotation)
    };
    TrackerFrame {
        header,
        chest: tracker(chest_position + wobble, UnitQuaternion::identity()),
        left_wrist: wrist(Side::Left),
        right_wrist: wrist(Side::Right),
        left_elbow: None,
        right_elbow: None,
    }
}

/// `0..1` smooth step.
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// 0 at both ends of a motion of `duration_s`, rising to 1 over [`RAMP_S`] and falling back.
fn envelope(t_s: f64, duration_s: f64) -> f64 {
    smoothstep(t_s / RAMP_S).min(smoothstep((duration_s - t_s) / RAMP_S))
}

/// 0 outside `start..end`, ramping up to 1 and back down over 0.5 s at each end.
fn pulse(t_s: f64, start_s: f64, end_s: f64) -> f64 {
    smoothstep((t_s - start_s) / 0.5).min(smoothstep((end_s - t_s) / 0.5))
}

/// Grasp closure over the grasp motion: closed from 2.5 s to 4 s.
fn grip(t_s: f64) -> f64 {
    pulse(t_s, 2.0, 4.5)
}

fn hand(flex: f64, thumb_roll: f64, spread: f64) -> HandFlex {
    HandFlex {
        thumb: flex * 0.8,
        index: flex,
        middle: flex,
        ring: flex,
        pinky: flex,
        thumb_roll,
        spread,
        valid: true,
    }
}

fn blend_hand(from: HandFlex, to: HandFlex, weight: f64) -> HandFlex {
    let mix = |a: f64, b: f64| (a + (b - a) * weight.clamp(0.0, 1.0)).clamp(0.0, 1.0);
    HandFlex {
        thumb: mix(from.thumb, to.thumb),
        index: mix(from.index, to.index),
        middle: mix(from.middle, to.middle),
        ring: mix(from.ring, to.ring),
        pinky: mix(from.pinky, to.pinky),
        thumb_roll: mix(from.thumb_roll, to.thumb_roll),
        spread: mix(from.spread, to.spread),
        valid: true,
    }
}

fn quaternion(rotation: UnitQuaternion<f64>) -> [f64; 4] {
    let coords = rotation.into_inner().coords;
    [coords.x, coords.y, coords.z, coords.w]
}

fn tracker(position: Vector3<f64>, orientation: UnitQuaternion<f64>) -> TrackerPose {
    TrackerPose {
        position: position.into(),
        orientation: quaternion(orientation),
        valid: true,
    }
}

#[cfg(test)]
mod tests;

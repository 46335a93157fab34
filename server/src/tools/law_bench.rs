//! `asha-server law-bench`: times [`law::step`] on an Open-Arms-sized joint set.
//!
//! This is a measuring tool, not part of the control path, so it may read the clock.
//! [`demo_settings`] is a plausible full-robot joint list (both arms with the shoulder
//! girdle, both hands, the neck and ten face motors) with spans from the Open Arms paper;
//! it is an example for tests and demos, not calibrated hardware limits.

#[cfg(test)]
mod tests;

use std::fmt;
use std::time::{Duration, Instant};

use crate::control::law::{
    self, DEFAULT_FACE_WEIGHT_NAMES, FaceTerm, HandChannel, JointConfig, JointGroup, JointSource,
    LawConfig, LawSettings, LawState, NeckAxis, Side, StepInputs, StepOutputs, Stream,
};

const ARM_JOINTS: [(&str, f64, f64); 9] = [
    ("shoulder_elevation", -5.0, 17.0),
    ("shoulder_protraction", -11.5, 11.5),
    ("shoulder_pitch", -45.0, 135.0),
    ("shoulder_roll", -10.0, 170.0),
    ("shoulder_yaw", -55.0, 65.0),
    ("elbow_pitch", 0.0, 127.0),
    ("wrist_yaw", -90.0, 90.0),
    ("wrist_roll", -20.0, 20.0),
    ("wrist_pitch", -22.5, 22.5),
];

const HAND_JOINTS: [(&str, HandChannel, f64); 6] = [
    ("index_proximal", HandChannel::Index, 1.3),
    ("middle_proximal", HandChannel::Middle, 1.3),
    ("ring_proximal", HandChannel::Ring, 1.3),
    ("pinky_proximal", HandChannel::Pinky, 1.3),
    ("thumb_proximal", HandChannel::Thumb, 0.9),
    ("thumb_roll", HandChannel::ThumbRoll, 1.31),
];

fn joint(
    name: String,
    group: JointGroup,
    source: JointSource,
    span_rad: (f64, f64),
) -> JointConfig {
    JointConfig {
        name,
        group,
        source,
        lower_rad: span_rad.0,
        upper_rad: span_rad.1,
        max_velocity_rad_s: 2.0,
        max_acceleration_rad_s2: 10.0,
        rest_rad: 0.0_f64.clamp(span_rad.0, span_rad.1),
        has_feedback: true,
    }
}

/// A 43-joint example: 2 × 9 arm/girdle, 2 × 6 hand, 3 neck, 10 face (PWM, no feedback),
/// in the URDF's `R_`/`L_` naming.
pub fn demo_settings() -> LawSettings {
    let mut joints = Vec::new();
    for (side, prefix, arm, hand) in [
        (
            Side::Right,
            "R",
            JointGroup::RightArm,
            JointGroup::RightHand,
        ),
        (Side::Left, "L", JointGroup::LeftArm, JointGroup::LeftHand),
    ] {
        for (index, (name, lower_deg, upper_deg)) in ARM_JOINTS.iter().enumerate() {
            let group = if index < 2 { JointGroup::Girdle } else { arm };
            joints.push(joint(
                format!("{prefix}_{name}_joint"),
                group,
                JointSource::Ik { side, index },
                (lower_deg.to_radians(), upper_deg.to_radians()),
            ));
        }
        for (name, channel, closed_rad) in HAND_JOINTS {
            let mut hand_joint = joint(
                format!("{prefix}_{name}_joint"),
                hand,
                JointSource::Hand {
                    side,
                    channel,
                    open_rad: 0.0,
                    closed_rad,
                },
                (0.0, closed_rad),
            );
            hand_joint.max_velocity_rad_s = 4.0;
            hand_joint.max_acceleration_rad_s2 = 40.0;
            joints.push(hand_joint);
        }
    }
    for (axis, name, limit_rad) in [
        (NeckAxis::Yaw, "neck_yaw", 0.78),
        (NeckAxis::Pitch, "neck_pitch", 0.5),
        (NeckAxis::Roll, "neck_roll", 0.3),
    ] {
        let mut neck_joint = joint(
            format!("{name}_joint"),
            JointGroup::Head,
            JointSource::Neck {
                axis,
                gain: 1.0,
                offset_rad: 0.0,
            },
            (-limit_rad, limit_rad),
        );
        neck_joint.max_velocity_rad_s = 1.5;
        neck_joint.max_acceleration_rad_s2 = 8.0;
        joints.push(neck_joint);
    }
    for (weight_idx, weight) in DEFAULT_FACE_WEIGHT_NAMES.iter().enumerate() {
        let mut face_joint = joint(
            format!("face_{weight}"),
            JointGroup::Face,
            JointSource::Face {
                terms: vec![FaceTerm {
                    weight_idx,
                    gain_rad: 0.5,
                }],
                offset_rad: 0.0,
            },
            (-0.5, 0.5),
        );
        face_joint.max_velocity_rad_s = 6.0;
        face_joint.max_acceleration_rad_s2 = 120.0;
        face_joint.has_feedback = false;
        joints.push(face_joint);
    }
    LawSettings::with_joints(
        joints,
        DEFAULT_FACE_WEIGHT_NAMES
            .iter()
            .map(|s| s.to_string())
            .collect(),
    )
}

/// Timing of `law::step`.
#[derive(Debug, Clone, PartialEq)]
pub struct LawBenchReport {
    /// Number of joints.
    pub n_joints: usize,
    /// Number of timed steps.
    pub n_steps: u64,
    /// Mean step time.
    pub mean: Duration,
    /// 99th-percentile step time.
    pub p99: Duration,
    /// Slowest step.
    pub max: Duration,
}

impl fmt::Display for LawBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "law::step, {} joints, {} steps: mean {:.2} µs, p99 {:.2} µs, max {:.2} µs",
            self.n_joints,
            self.n_steps,
            self.mean.as_secs_f64() * 1e6,
            self.p99.as_secs_f64() * 1e6,
            self.max.as_secs_f64() * 1e6,
        )
    }
}

/// Errors of the bench.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LawBenchError {
    /// The step count must be positive.
    #[error("step count must be > 0")]
    NoSteps,
    /// The demo settings failed validation (a bug).
    #[error("demo settings are invalid")]
    Config(#[from] law::LawConfigError),
}

/// Runs `n_steps` teleop steps at a simulated 200 Hz with moving targets and times each.
pub fn run_law_bench(n_steps: u64) -> Result<LawBenchReport, LawBenchError> {
    if n_steps == 0 {
        return Err(LawBenchError::NoSteps);
    }
    let config = LawConfig::new(demo_settings())?;
    let mut state = LawState::new(&config);
    let mut inputs = StepInputs::new(&config);
    let mut out = StepOutputs::new(&config);
    inputs.operator_present = true;
    inputs.pedals.deadman = true;
    for target in &mut inputs.ik {
        target.valid = true;
    }
    let mut step_times = Vec::with_capacity(usize::try_from(n_steps).unwrap_or(0));
    for tick in 0..n_steps {
        let now_us = 1_000_000 + tick * 5_000;
        let phase = tick as f64 * 0.005;
        for stream in Stream::ALL {
            inputs.sample_us[stream.index()] = Some(now_us);
        }
        for target in &mut inputs.ik {
            for (index, q) in target.positions_rad.iter_mut().enumerate() {
                *q = 0.3 * (phase + index as f64).sin();
            }
        }
        for glove in &mut inputs.gloves {
            glove.raw.fill(0.5 + 0.5 * phase.sin());
        }
        inputs.hmd.orientation_wxyz = [1.0, 0.0, 0.1 * phase.cos(), 0.2 * phase.sin()];
        inputs.face_weights.fill(phase.sin().abs());
        inputs.pedals.axes = [phase.sin().abs(), 0.0, phase.cos()];
        for (feedback, command) in inputs.feedback.iter_mut().zip(&out.joints) {
            feedback.position_rad = Some(command.position_rad);
            feedback.temperature_c = Some(45.0);
            feedback.load = Some(0.2);
        }
        let started = Instant::now();
        law::step(&mut state, &inputs, &config, now_us, &mut out);
        step_times.push(started.elapsed());
    }
    let total: Duration = step_times.iter().sum();
    step_times.sort_unstable();
    let p99_idx = (step_times.len() * 99 / 100).min(step_times.len() - 1);
    Ok(LawBenchReport {
        n_joints: config.n_joints(),
        n_steps,
        mean: total / u32::try_from(n_steps).unwrap_or(u32::MAX),
        p99: step_times[p99_idx],
        max: step_times[step_times.len() - 1],
    })
}

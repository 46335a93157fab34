//! Tests of the arm pipeline: retargeting round trip and IK onto the target.

use nalgebra::{Isometry3, UnitQuaternion};

use super::*;
use crate::config::robot::RobotConfig;
use crate::ik::NoClock;

fn right_arm() -> ArmController {
    let config = RobotConfig::builtin_demo().unwrap();
    let arm = config
        .ik
        .arms
        .iter()
        .find(|arm| arm.side == Side::Right)
        .unwrap()
        .clone();
    ArmController::new(&config.urdf, &arm, &config.ik, &config.retarget).unwrap()
}

/// The operator wrist whose retargeted target is the robot hand at `q`.
fn wrist_for(arm: &ArmController, q: &[f64]) -> (Isometry3<f64>, Isometry3<f64>) {
    let target = arm.hand_in_torso(q).unwrap();
    (arm.operator_wrist_for(&target), target)
}

#[test]
fn a_straight_arm_target_is_clamped_inside_the_reach() {
    // The zero pose is the arm fully stretched: beyond the 98 % reach limit, so it is clamped.
    let mut arm = right_arm();
    let (wrist, target) = wrist_for(&arm, &[0.0; 7]);
    let mut out = [0.0; 7];
    let step = arm
        .step(&wrist, 0.0, &[0.0; 7], &mut out, &NoClock)
        .unwrap();
    assert!(step.clamped);
    let shoulder = arm.retargeter().calibration().robot_shoulder;
    let full = (target.translation.vector - shoulder).norm();
    let clamped = (step.target_in_torso.translation.vector - shoulder).norm();
    assert!((clamped / full - 0.98).abs() < 1e-6, "{clamped} of {full}");
}

#[test]
fn tracking_from_rest_converges_onto_a_reachable_target() {
    let mut arm = right_arm();
    let q_target = [0.6, 0.2, 0.1, 1.0, 0.2, 0.05, -0.05];
    let (wrist, target) = wrist_for(&arm, &q_target);
    let mut q = [0.0; 7];
    let mut out = [0.0; 7];
    let mut last = None;
    for step_idx in 0..100 {
        let step = arm
            .step(&wrist, step_idx as f64 * 0.01, &q, &mut out, &NoClock)
            .unwrap();
        for (a, b) in q.iter().zip(&out) {
            assert!((a - b).abs() <= 0.1 + 1e-9, "jump {a} -> {b}");
        }
        q = out;
        last = Some(step);
    }
    let hand = arm.hand_in_torso(&q).unwrap();
    assert!(
        (hand.translation.vector - target.translation.vector).norm() < 1e-4,
        "q = {q:?}, last = {last:?}"
    );
    assert!(hand.rotation.angle_to(&target.rotation) < 1e-3);
    let _ = UnitQuaternion::<f64>::identity();
}

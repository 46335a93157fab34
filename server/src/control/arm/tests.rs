//! Tests of the arm pipeline: retargeting round trip and IK onto the target.

use nalgebra::{Isometry3, UnitQuaternion};

use super::*;
use crate::config::robot::RobotConfig;
use crate::ik::NoClock;

fn right_arm() -> ArmController {
    arm_with(false)
}

fn arm_with(follow_operator_elbow: bool) -> ArmController {
    let mut config = RobotConfig::builtin_demo().unwrap();
    config.retarget.follow_operator_elbow = follow_operator_elbow;
    let arm = config.ik.arm(Side::Right).unwrap();
    ArmController::new(&config.urdf, arm, &config.ik, &config.retarget).unwrap()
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

#[test]
fn the_operator_elbow_comes_from_the_wrist_trackers_forearm_axis() {
    assert!(
        right_arm().operator_elbow(&Isometry3::identity()).is_none(),
        "off by default"
    );
    let arm = arm_with(true);
    let settings = RetargetSettings::default();
    let neutral = Vector3::new(0.26, -0.15, -0.14);
    // Neutral pose: forearm forward, so the elbow is 0.26 m behind the wrist.
    let wrist = Isometry3::from_parts(neutral.into(), UnitQuaternion::identity());
    let elbow = arm.operator_elbow(&wrist).unwrap();
    assert!((elbow - (neutral - Vector3::x() * settings.operator_forearm_length_m)).norm() < 1e-12);
    // The forearm turned 90° inwards about the vertical: the elbow swings out to the side.
    let turned = Isometry3::from_parts(
        neutral.into(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
    );
    let elbow = arm.operator_elbow(&turned).unwrap();
    assert!(
        (elbow - (neutral - Vector3::y() * 0.26)).norm() < 1e-12,
        "{elbow}"
    );
    // The robot's elbow goal lies at its upper-arm length from its shoulder, in the direction
    // of the operator's upper arm.
    let calibration = arm.retargeter().calibration();
    let operator_upper =
        (neutral - Vector3::x() * 0.26 - calibration.operator_shoulder).normalize();
    let goal = arm.robot_elbow_goal(&wrist).unwrap();
    let robot_upper = goal - calibration.robot_shoulder;
    assert!((robot_upper.normalize() - operator_upper).norm() < 1e-9);
    let upper_arm = arm.elbow.unwrap().upper_arm_m;
    assert!((robot_upper.norm() - upper_arm).abs() < 1e-12);
    assert!(upper_arm > 0.1 && upper_arm < 0.5, "{upper_arm} m");
}

#[test]
fn the_robot_elbow_swivels_towards_the_operators() {
    // Same hand target, operator elbow out to the side or tucked in: the robot's elbow ends on
    // the matching side, and the hand is on target either way.
    let mut sides = Vec::new();
    for inwards in [0.5, -0.5] {
        let mut arm = arm_with(true);
        let q0 = [0.6, 0.3, 0.1, 1.2, 0.0, 0.0, 0.0];
        let (wrist, target) = wrist_for(&arm, &q0);
        // Keep the wrist pose (so the hand target stays) and turn only the calibrated forearm
        // axis about the vertical: the estimated operator elbow moves out or in.
        let mut q = q0;
        let mut out = [0.0; 7];
        let elbow_axis = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), inwards);
        arm.elbow.as_mut().unwrap().forearm_in_tracker =
            wrist.rotation.inverse() * (elbow_axis * (wrist.rotation * Vector3::x()));
        for step_idx in 0..300 {
            arm.step(&wrist, step_idx as f64 * 0.01, &q, &mut out, &NoClock)
                .unwrap();
            q = out;
        }
        let hand = arm.hand_in_torso(&q).unwrap();
        assert!((hand.translation.vector - target.translation.vector).norm() < 1e-4);
        let torso_elbow = arm.torso_to_base
            * nalgebra::Point3::from(
                arm.solver
                    .chain()
                    .joint_point(&q, arm.elbow.unwrap().joint)
                    .unwrap(),
            );
        sides.push(torso_elbow.y);
    }
    // Turning the forearm inwards (+z) puts the elbow further out (−y for the right arm).
    assert!(sides[0] < sides[1] - 0.01, "elbow y: {sides:?}");
}

/// Tight share per arm `[left, right]` of the scripted `kind` played at 120 Hz through the arm
/// pipeline, with ideal servos (each solution is the next step's measured posture), and the
/// shares per part of the demo `(part, [left, right])`.
fn scripted_tight_shares(
    kind: asha_operator::script::ScriptKind,
) -> ([f64; 2], Vec<(&'static str, [f64; 2])>) {
    use asha_operator::script::{Script, ScriptKind};
    let config = RobotConfig::builtin_demo().unwrap();
    let script = Script::new(kind);
    let rate_hz = 120.0;
    let n_steps = (kind.period_s() * rate_hz) as usize;
    let parts: Vec<(&'static str, f64)> = match kind {
        ScriptKind::Demo => [
            ScriptKind::Wave,
            ScriptKind::Reach,
            ScriptKind::Grasp,
            ScriptKind::Drive,
        ]
        .iter()
        .map(|part| (part.name(), part.period_s()))
        .collect(),
        _ => vec![(kind.name(), kind.period_s())],
    };
    let mut tight = [0usize; 2];
    let mut per_part = vec![[0usize; 2]; parts.len()];
    let mut per_part_steps = vec![0usize; parts.len()];
    for (side_idx, side) in [Side::Left, Side::Right].into_iter().enumerate() {
        let arm_settings = config.ik.arm(side).unwrap();
        let mut arm =
            ArmController::new(&config.urdf, arm_settings, &config.ik, &config.retarget).unwrap();
        let mut current: Vec<f64> = config
            .retarget
            .robot_neutral_deg
            .iter()
            .map(|deg| deg.to_radians())
            .collect();
        let mut out = vec![0.0; current.len()];
        for step_idx in 0..n_steps {
            let t_s = step_idx as f64 / rate_hz;
            let frame = script.trackers_at(t_s, asha_protocol::Header::new(0, 0));
            let chest = isometry(frame.chest.position, frame.chest.orientation);
            let wrist = match side {
                Side::Left => frame.left_wrist,
                Side::Right => frame.right_wrist,
            };
            let wrist_in_chest = chest.inverse() * isometry(wrist.position, wrist.orientation);
            let step = arm
                .step(&wrist_in_chest, t_s, &current, &mut out, &NoClock)
                .unwrap();
            let is_tight = usize::from(step.report.stage == crate::ik::Stage::Tight);
            tight[side_idx] += is_tight;
            let mut start_s = 0.0;
            for (part_idx, (_, period_s)) in parts.iter().enumerate() {
                if t_s < start_s + period_s || part_idx + 1 == parts.len() {
                    per_part[part_idx][side_idx] += is_tight;
                    if side_idx == 0 {
                        per_part_steps[part_idx] += 1;
                    }
                    break;
                }
                start_s += period_s;
            }
            current.copy_from_slice(&out);
        }
    }
    let share = |count: usize, of: usize| count as f64 / of.max(1) as f64;
    (
        tight.map(|count| share(count, n_steps)),
        parts
            .iter()
            .zip(per_part.iter().zip(&per_part_steps))
            .map(|((name, _), (counts, steps))| (*name, counts.map(|count| share(count, *steps))))
            .collect(),
    )
}

/// Issue 19 (https://github.com/asha-robotics/asha/issues/19): the demo's scripted operator
/// asks for poses this robot reaches, so the demo shows the arms following.
#[test]
fn the_scripted_demo_operator_asks_for_reachable_poses() {
    let (shares, parts) = scripted_tight_shares(asha_operator::script::ScriptKind::Demo);
    eprintln!("tight shares [left, right]: {shares:?}; per part: {parts:?}");
    assert!(
        shares[0] >= 0.99 && shares[1] >= 0.99,
        "{shares:?} {parts:?}"
    );
}

fn arm_with_tracker_age(follow_operator_elbow: bool, max_age_ms: f64) -> ArmController {
    let mut config = RobotConfig::builtin_demo().unwrap();
    config.retarget.follow_operator_elbow = follow_operator_elbow;
    config.retarget.elbow_tracker_max_age_ms = max_age_ms;
    let arm = config.ik.arm(Side::Right).unwrap();
    ArmController::new(&config.urdf, arm, &config.ik, &config.retarget).unwrap()
}

/// The robot elbow joint's position in the torso frame at `q`.
fn robot_elbow(arm: &ArmController, q: &[f64]) -> Vector3<f64> {
    let joint = arm.elbow.unwrap().joint;
    (arm.torso_to_base * nalgebra::Point3::from(arm.solver.chain().joint_point(q, joint).unwrap()))
        .coords
}

/// Runs 300 steps at 100 Hz towards the hand at `q0`, with an elbow tracker at
/// `operator_elbow` (chest frame) observed with every frame; returns the final posture and the
/// elbow sources seen.
fn follow_tracker(
    arm: &mut ArmController,
    q0: &[f64; 7],
    operator_elbow: Vector3<f64>,
) -> ([f64; 7], Vec<ElbowSource>) {
    let (wrist, target) = wrist_for(arm, q0);
    let mut q = *q0;
    let mut out = [0.0; 7];
    let mut sources = Vec::new();
    for step_idx in 0..300 {
        let time_s = step_idx as f64 * 0.01;
        arm.observe_elbow_tracker(operator_elbow, time_s);
        let step = arm.step(&wrist, time_s, &q, &mut out, &NoClock).unwrap();
        for (a, b) in q.iter().zip(&out) {
            assert!((a - b).abs() <= 0.1 + 1e-9, "jump {a} -> {b}");
        }
        sources.push(step.elbow_source);
        q = out;
    }
    let hand = arm.hand_in_torso(&q).unwrap();
    assert!((hand.translation.vector - target.translation.vector).norm() < 1e-4);
    (q, sources)
}

#[test]
fn the_robot_elbow_follows_a_fresh_elbow_tracker() {
    // Elbow trackers are used without the wrist-based estimate (`follow_operator_elbow` off):
    // the same hand target with the operator's elbow out to the side or tucked in ends with the
    // robot's elbow on the matching side.
    let q0 = [0.6, 0.3, 0.1, 1.2, 0.0, 0.0, 0.0];
    let mut elbow_y = Vec::new();
    for out_m in [0.15, -0.10] {
        let mut arm = arm_with_tracker_age(false, 50.0);
        let shoulder = arm.retargeter().calibration().operator_shoulder;
        // Right arm: out to the side is −y; the elbow hangs 0.2 m below the shoulder.
        let operator_elbow = shoulder + Vector3::new(0.05, -out_m, -0.2);
        let (q, sources) = follow_tracker(&mut arm, &q0, operator_elbow);
        assert!(sources.iter().all(|source| *source == ElbowSource::Tracker));
        let goal = arm.robot_elbow_goal_for(operator_elbow).unwrap();
        let reached = robot_elbow(&arm, &q);
        elbow_y.push(reached.y);
        assert!(
            (reached - goal).norm() < (robot_elbow(&arm, &q0) - goal).norm(),
            "the elbow moved towards the tracker's goal: {reached} vs {goal}"
        );
    }
    assert!(elbow_y[0] < elbow_y[1] - 0.01, "elbow y: {elbow_y:?}");
}

#[test]
fn a_stale_elbow_tracker_falls_back_to_the_estimate_or_to_none() {
    let q0 = [0.6, 0.3, 0.1, 1.2, 0.0, 0.0, 0.0];
    let elbow = Vector3::new(0.05, -0.3, -0.2);
    for (follow, fallback) in [(true, ElbowSource::Estimate), (false, ElbowSource::None)] {
        let mut arm = arm_with_tracker_age(follow, 50.0);
        let (wrist, _) = wrist_for(&arm, &q0);
        let mut out = [0.0; 7];
        arm.observe_elbow_tracker(elbow, 1.0);
        let source_at = |arm: &mut ArmController, time_s: f64, out: &mut [f64; 7]| {
            arm.step(&wrist, time_s, &q0, out, &NoClock)
                .unwrap()
                .elbow_source
        };
        assert_eq!(source_at(&mut arm, 1.0, &mut out), ElbowSource::Tracker);
        assert_eq!(source_at(&mut arm, 1.049, &mut out), ElbowSource::Tracker);
        assert_eq!(source_at(&mut arm, 1.051, &mut out), fallback, "stale");
        // A frame stamped before the sample (the station clock stepped back) is not fresh.
        assert_eq!(source_at(&mut arm, 0.9, &mut out), fallback, "future");
    }
    // 0 ignores elbow trackers; without `follow_operator_elbow` there is then no elbow goal.
    let mut arm = arm_with_tracker_age(false, 0.0);
    assert!(arm.elbow.is_none());
    let (wrist, _) = wrist_for(&arm, &q0);
    arm.observe_elbow_tracker(elbow, 1.0);
    let mut out = [0.0; 7];
    let step = arm.step(&wrist, 1.0, &q0, &mut out, &NoClock).unwrap();
    assert_eq!(step.elbow_source, ElbowSource::None);
}

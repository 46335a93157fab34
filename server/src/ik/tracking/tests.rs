//! Tests of `ik::tracking`: the jump limit is never exceeded (property test), outputs stay in
//! the limits, smooth paths are tracked exactly, unreachable steps are flagged, bad inputs.

use super::*;
use crate::ik::model::tests::OPEN_ARMS;
use crate::ik::solver::NoClock;
use expect_test::expect;
use proptest::prelude::{ProptestConfig, prop_assert, proptest};

fn right_arm() -> Chain {
    Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap()
}

fn unit_to_q(chain: &Chain, unit: &[f64]) -> Vec<f64> {
    unit.iter()
        .zip(chain.limits())
        .map(|(u, l)| l.lower + u * (l.upper - l.lower))
        .collect()
}

fn max_jump(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn never_jumps_beyond_the_limit(
        current in proptest::collection::vec(0.0f64..1.0, 7),
        goal in proptest::collection::vec(0.0f64..1.0, 7),
        max_jump_rad in 0.01f64..0.3,
    ) {
        let chain = right_arm();
        let config = TrackingConfig { max_jump: max_jump_rad, ..TrackingConfig::default() };
        let mut solver = TrackingSolver::new(chain.clone(), config).unwrap();
        let current = unit_to_q(&chain, &current);
        let target = chain.fk(&unit_to_q(&chain, &goal)).unwrap();
        let mut out = vec![0.0; 7];
        let report = solver.solve(&target, &current, &mut out, &NoClock).unwrap();
        prop_assert!(max_jump(&out, &current) <= max_jump_rad + 1e-12);
        for (value, limits) in out.iter().zip(chain.limits()) {
            prop_assert!(limits.contains(*value));
        }
        if report.stage == Stage::Tight {
            let error = crate::ik::pose_error_target_frame(&target, &chain.fk(&out).unwrap());
            prop_assert!(error.iter().all(|component| component.abs() <= 1e-5));
        }
    }
}

#[test]
fn tracks_a_smooth_path_exactly_and_without_jumps() {
    let chain = right_arm();
    let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
    let mid = chain.mid_limits();
    let mut current: Vec<f64> = (0..7).map(|joint_idx| mid[joint_idx]).collect();
    let mut out = vec![0.0; 7];
    for step in 0..300 {
        let t = step as f64 * 0.01;
        let truth: Vec<f64> = chain
            .limits()
            .iter()
            .enumerate()
            .map(|(joint_idx, l)| {
                let phase = 0.3 * joint_idx as f64 * t;
                0.5 * (l.lower + l.upper) + 0.2 * (l.upper - l.lower) * phase.sin()
            })
            .collect();
        let target = chain.fk(&truth).unwrap();
        let report = solver.solve(&target, &current, &mut out, &NoClock).unwrap();
        assert_eq!(report.stage, Stage::Tight, "step {step}");
        assert!(max_jump(&out, &current) <= 0.1);
        current.copy_from_slice(&out);
    }
}

#[test]
fn unreachable_step_is_flagged_and_limited() {
    let chain = right_arm();
    let mid = chain.mid_limits();
    let current: Vec<f64> = (0..7).map(|joint_idx| mid[joint_idx]).collect();
    // Without recovery the output is the best configuration inside the jump box.
    let config = TrackingConfig {
        recovery_attempts: 0,
        ..TrackingConfig::default()
    };
    let mut solver = TrackingSolver::new(chain.clone(), config).unwrap();
    // A reachable pose far from the current one: not reachable within one 0.1 rad step.
    let far = unit_to_q(&chain, &[0.9, 0.1, 0.9, 0.1, 0.9, 0.1, 0.9]);
    let target = chain.fk(&far).unwrap();
    let mut out = vec![0.0; 7];
    let report = solver.solve(&target, &current, &mut out, &NoClock).unwrap();
    assert_ne!(report.stage, Stage::Tight);
    assert!(report.jump_limited);
    assert!(max_jump(&out, &current) <= 0.1 + 1e-12);
    // The step made progress towards the target.
    let before = chain.fk(&current).unwrap().translation.vector - target.translation.vector;
    assert!(report.position_error_m < before.norm());
}

#[test]
fn recovery_steps_towards_a_solution_at_the_jump_limit() {
    let chain = right_arm();
    let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
    let mid = chain.mid_limits();
    let mut current: Vec<f64> = (0..7).map(|joint_idx| mid[joint_idx]).collect();
    let far = unit_to_q(&chain, &[0.9, 0.1, 0.9, 0.1, 0.9, 0.1, 0.9]);
    let target = chain.fk(&far).unwrap();
    let mut out = vec![0.0; 7];
    // Held target: the arm gets there in bounded steps, never jumping more than the limit.
    let mut reached = None;
    for step in 0..100 {
        let report = solver.solve(&target, &current, &mut out, &NoClock).unwrap();
        assert!(max_jump(&out, &current) <= 0.1 + 1e-12);
        current.copy_from_slice(&out);
        if report.stage == Stage::Tight {
            reached = Some(step);
            break;
        }
    }
    assert!(reached.is_some_and(|step| step > 0));
}

#[test]
fn bad_inputs_give_clear_errors() {
    let chain = right_arm();
    let bad = TrackingConfig {
        max_jump: 0.0,
        ..TrackingConfig::default()
    };
    expect!["invalid solver configuration: max_jump must be finite and positive"].assert_eq(
        &TrackingSolver::new(chain.clone(), bad)
            .unwrap_err()
            .to_string(),
    );
    let short = TrackingConfig {
        posture_weights: Some(vec![1.0; 3]),
        ..TrackingConfig::default()
    };
    expect!["invalid seed: expected 7 joint values, got 3"].assert_eq(
        &TrackingSolver::new(chain.clone(), short)
            .unwrap_err()
            .to_string(),
    );
    let mut solver = TrackingSolver::new(chain, TrackingConfig::default()).unwrap();
    assert!(solver.set_preferred_posture(&[0.0; 7]).is_ok());
    assert!(solver.set_preferred_posture(&[0.0; 8]).is_err());
    let mut out = vec![0.0; 7];
    expect!["target pose is not finite"].assert_eq(
        &solver
            .solve(
                &Isometry3::translation(0.0, f64::INFINITY, 0.0),
                &[0.0; 7],
                &mut out,
                &NoClock,
            )
            .unwrap_err()
            .to_string(),
    );
}

/// The point goal moves the elbow along its swivel towards the goal, while the hand stays
/// exactly on its target and no step jumps beyond the limit.
#[test]
fn a_point_goal_swivels_the_elbow_towards_it() {
    let chain = right_arm();
    let q0 = [0.4, 0.6, 0.2, 1.1, 0.1, 0.05, -0.1];
    let target = chain.fk(&q0).unwrap();
    let shoulder = chain.joint_point(&q0, 0).unwrap();
    let elbow = chain.joint_point(&q0, 3).unwrap();
    let wrist = chain.joint_point(&q0, 4).unwrap();
    // Two points of the elbow's swivel circle about the shoulder–wrist line, ±0.15 rad away
    // (further, the wrist nears its ±20° limits and the barrier holds the elbow back).
    let axis = nalgebra::Unit::new_normalize(wrist - shoulder);
    let centre = shoulder + axis.into_inner() * (elbow - shoulder).dot(&axis);
    let swivel =
        |angle: f64| centre + nalgebra::Rotation3::from_axis_angle(&axis, angle) * (elbow - centre);
    let goals = [swivel(0.15), swivel(-0.15)];
    let mut finals = Vec::new();
    for goal in goals {
        let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
        solver
            .set_point_goal(Some(PointGoal {
                joint: 3,
                point: goal,
            }))
            .unwrap();
        let mut current = q0.to_vec();
        let mut out = vec![0.0; 7];
        for step in 0..200 {
            let report = solver.solve(&target, &current, &mut out, &NoClock).unwrap();
            assert_eq!(report.stage, Stage::Tight, "step {step}");
            assert!(max_jump(&out, &current) <= 0.1 + 1e-12);
            current.copy_from_slice(&out);
        }
        finals.push(chain.joint_point(&current, 3).unwrap());
    }
    for (goal_idx, goal) in goals.iter().enumerate() {
        let start = (elbow - goal).norm();
        let own = (finals[goal_idx] - goal).norm();
        let other = (finals[1 - goal_idx] - goal).norm();
        // The limit barrier of the narrow wrist holds part of the way back.
        assert!(
            own < 0.4 * start,
            "goal {goal_idx}: {own} m left of {start} m"
        );
        assert!(own < other, "goal {goal_idx}: {own} vs {other}");
    }
    let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
    let bad_joint = solver.set_point_goal(Some(PointGoal {
        joint: 7,
        point: elbow,
    }));
    assert!(matches!(
        bad_joint,
        Err(IkError::UnknownJoint { index: 7, dof: 7 })
    ));
    let bad_point = solver.set_point_goal(Some(PointGoal {
        joint: 3,
        point: Vector3::new(f64::NAN, 0.0, 0.0),
    }));
    assert!(matches!(bad_point, Err(IkError::InvalidConfig(_))));
}

/// Tracks a hand pose turned 60° about the palm's z axis (no exact solution: the one-shot
/// solver finds none either) for `steps` samples and returns the final position and
/// orientation errors.
fn track_unreachable_orientation(weight: f64, steps: usize) -> (f64, f64) {
    let chain = right_arm();
    let config = TrackingConfig {
        best_effort_orientation_m_per_rad: weight,
        ..TrackingConfig::default()
    };
    let mut solver = TrackingSolver::new(chain.clone(), config).unwrap();
    let start = unit_to_q(&chain, &[0.4, 0.5, 0.5, 0.6, 0.5, 0.5, 0.5]);
    let reachable = chain.fk(&start).unwrap();
    let twist = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 60f64.to_radians());
    let target = Isometry3::from_parts(reachable.translation, reachable.rotation * twist);
    let mut current = start;
    let mut out = vec![0.0; 7];
    let mut report = None;
    for _ in 0..steps {
        report = Some(solver.solve(&target, &current, &mut out, &NoClock).unwrap());
        assert!(max_jump(&out, &current) <= 0.1 + 1e-12);
        current.copy_from_slice(&out);
    }
    let report = report.unwrap();
    assert_ne!(report.stage, Stage::Tight);
    // At rest on a fixed unreachable pose: no chatter from sample to sample.
    for _ in 0..5 {
        solver.solve(&target, &current, &mut out, &NoClock).unwrap();
        assert!(max_jump(&out, &current) < 1e-3, "{:?} -> {out:?}", current);
        current.copy_from_slice(&out);
    }
    (report.position_error_m, report.orientation_error_rad)
}

#[test]
fn an_unreachable_orientation_gives_way_to_the_hand_position() {
    let (position_first, orientation_given_up) = track_unreachable_orientation(0.05, 30);
    let (position_plain, orientation_plain) = track_unreachable_orientation(1.0, 30);
    // Position first: the hand is where it was asked to be, within a centimetre, and the
    // orientation error is what the wrist cannot make up.
    assert!(
        position_first < 0.01,
        "{position_first} m vs {position_plain} m"
    );
    assert!(
        position_first < position_plain / 3.0,
        "{position_first} vs {position_plain} m"
    );
    assert!(orientation_given_up >= orientation_plain);
    assert!(orientation_given_up < 60f64.to_radians());
}

/// A target far from the current state (an exact solution outside the jump box): the first
/// step finds the solution and keeps it, the following steps of the same motion continue that
/// same solution (up to the nearer ones its few extra descents find), the arm arrives there
/// without a jump beyond the limit, and the memory ends with the migration. A step from a state
/// further than the jump limit from the last output ignores it.
#[test]
fn a_migration_continues_its_goal_until_it_arrives() {
    let chain = right_arm();
    let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
    let start = unit_to_q(&chain, &[0.3, 0.4, 0.5, 0.3, 0.5, 0.5, 0.5]);
    let far = unit_to_q(&chain, &[0.7, 0.6, 0.5, 0.8, 0.5, 0.5, 0.5]);
    let target = chain.fk(&far).unwrap();
    let mut current = start.clone();
    let mut out = vec![0.0; 7];
    let first = solver.solve(&target, &current, &mut out, &NoClock).unwrap();
    assert_ne!(first.stage, Stage::Tight);
    assert!(first.jump_limited);
    let goal = solver
        .migration
        .expect("the first step keeps its goal")
        .goal;
    let solution: Vec<f64> = goal.as_slice()[..7].to_vec();
    let error = crate::ik::pose_error_target_frame(&target, &chain.fk(&solution).unwrap());
    assert!(error.iter().all(|component| component.abs() <= 1e-5));
    assert!(max_jump(&out, &current) <= 0.1 + 1e-12);
    current.copy_from_slice(&out);

    // A seed the last output does not lead to (the arm was moved meanwhile): no memory.
    let elsewhere: Vec<f64> = start.iter().map(|value| value - 0.05).collect();
    let (elsewhere_q, _) = prepare_seed(&chain, &elsewhere, 7).unwrap();
    assert!(solver.continued_migration(&elsewhere_q).is_none());
    let (current_q, _) = prepare_seed(&chain, &current, 7).unwrap();
    assert!(solver.continued_migration(&current_q).is_some());

    let mut steps = 1;
    loop {
        let report = solver.solve(&target, &current, &mut out, &NoClock).unwrap();
        assert!(max_jump(&out, &current) <= 0.1 + 1e-12, "step {steps}");
        current.copy_from_slice(&out);
        steps += 1;
        if report.stage == Stage::Tight {
            break;
        }
        let kept = solver.migration.expect("a migration keeps its goal").goal;
        // The same solution, at most slid along its self-motion to a nearer one found by the
        // few extra descents.
        assert!((kept - goal).amax() < 0.05, "step {steps}: the goal moved");
        assert!(steps < 40, "the migration does not arrive");
    }
    assert!(solver.migration.is_none());
    assert!(
        max_jump(&current, &solution) < 0.05,
        "{current:?} vs {solution:?}"
    );
}

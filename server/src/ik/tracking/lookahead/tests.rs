//! Tests of the look-ahead: the extrapolation, the history rules, the configuration checks.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::*;
use crate::ik::{Chain, NoClock, TrackingConfig};

const OPEN_ARMS: &str = include_str!("../../../../../config/open_arms.urdf");

fn right_arm() -> Chain {
    Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap()
}

/// Constant acceleration along a line and a constant rotation rate about a fixed axis.
fn pose_at(time_s: f64) -> Isometry3<f64> {
    let position = Vector3::new(0.3, -0.1, 0.2)
        + Vector3::new(0.2, 0.05, -0.1) * time_s
        + Vector3::new(-0.4, 0.3, 0.1) * (0.5 * time_s * time_s);
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.6) * time_s);
    Isometry3::from_parts(Translation3::from(position), rotation)
}

#[test]
fn extrapolation_is_exact_for_constant_acceleration_and_rotation_rate() {
    let mut lookahead = Lookahead::new(7, LookaheadConfig::default()).unwrap();
    let dt = 0.01;
    for sample in 0..=SPAN {
        lookahead.remember(&pose_at(sample as f64 * dt), sample as f64 * dt);
    }
    assert!(lookahead.predict(40));
    for (step_idx, predicted) in lookahead.predicted[..40].iter().enumerate() {
        let truth = pose_at((SPAN + step_idx + 1) as f64 * dt);
        let position_error = (predicted.translation.vector - truth.translation.vector).norm();
        let angle_error = predicted.rotation.angle_to(&truth.rotation);
        assert!(position_error < 1e-9, "step {step_idx}: {position_error}");
        assert!(angle_error < 1e-9, "step {step_idx}: {angle_error}");
    }
}

#[test]
fn a_pause_or_a_clock_going_back_restarts_the_history() {
    let mut lookahead = Lookahead::new(7, LookaheadConfig::default()).unwrap();
    for sample in 0..=SPAN {
        lookahead.remember(&pose_at(0.0), sample as f64 * 0.01);
    }
    assert!(lookahead.predict(10));
    lookahead.remember(&pose_at(0.0), 1.0);
    assert!(!lookahead.predict(10), "a 0.9 s pause");
    for sample in 1..=SPAN {
        lookahead.remember(&pose_at(0.0), 1.0 + sample as f64 * 0.01);
    }
    assert!(lookahead.predict(10));
    lookahead.remember(&pose_at(0.0), 0.5);
    assert!(!lookahead.predict(10), "the clock went back");
    lookahead.remember(&pose_at(0.0), f64::NAN);
    assert!(!lookahead.predict(10), "no time");
}

#[test]
fn without_history_it_tracks_like_the_plain_solver() {
    let chain = right_arm();
    let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
    let mut lookahead = Lookahead::new(chain.dof(), LookaheadConfig::default()).unwrap();
    let q = [0.4, 0.6, 0.2, 1.1, 0.1, 0.05, -0.1];
    let target = chain.fk(&q).unwrap();
    let seed = [0.45, 0.55, 0.25, 1.05, 0.12, 0.02, -0.05];
    let mut plain = [0.0; 7];
    let mut ahead = [0.0; 7];
    let plain_report = solver.solve(&target, &seed, &mut plain, &NoClock).unwrap();
    let ahead_report = lookahead
        .track(&mut solver, &target, 0.0, &seed, &mut ahead, &NoClock)
        .unwrap();
    assert_eq!(plain_report, ahead_report);
    assert_eq!(plain, ahead);
    assert_eq!(lookahead.stats(), LookaheadStats::default());
}

#[test]
fn bad_inputs_and_configurations_give_clear_errors() {
    let chain = right_arm();
    let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
    let mut lookahead = Lookahead::new(chain.dof(), LookaheadConfig::default()).unwrap();
    let target = chain.fk(&[0.0; 7]).unwrap();
    let mut out = [0.0; 7];
    let mut bad = target;
    bad.translation.vector.x = f64::NAN;
    let error = lookahead
        .track_with_preview(
            &mut solver,
            &target,
            0.0,
            &[bad],
            &[0.0; 7],
            &mut out,
            &NoClock,
        )
        .unwrap_err();
    assert_eq!(error.to_string(), "target pose is not finite");
    let error = lookahead
        .track(&mut solver, &target, 0.0, &[0.0; 6], &mut out, &NoClock)
        .unwrap_err();
    assert!(error.to_string().starts_with("invalid seed"), "{error}");
    for config in [
        LookaheadConfig {
            horizon_steps: MAX_HORIZON + 1,
            ..LookaheadConfig::default()
        },
        LookaheadConfig {
            arc_step: f64::NAN,
            ..LookaheadConfig::default()
        },
        LookaheadConfig {
            check_every: 0,
            ..LookaheadConfig::default()
        },
    ] {
        assert!(matches!(
            Lookahead::new(7, config),
            Err(IkError::InvalidConfig(_))
        ));
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// Whatever the look-ahead plans, every output stays within the joint limits and within the
    /// jump limit of the previous one.
    #[test]
    fn lookahead_never_leaves_the_limits_or_the_jump_box(
        start in proptest::collection::vec(0.0f64..1.0, 7),
        end in proptest::collection::vec(0.0f64..1.0, 7),
    ) {
        let chain = right_arm();
        let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
        let mut lookahead = Lookahead::new(chain.dof(), LookaheadConfig {
            check_every: 1,
            ..LookaheadConfig::default()
        }).unwrap();
        let unit = |u: &[f64], k: usize| -> Vec<f64> {
            u.iter().zip(chain.limits()).enumerate().map(|(joint_idx, (u, limits))| {
                let from = start[joint_idx];
                let s = from + (u - from) * k as f64 / 30.0;
                limits.lower + s * (limits.upper - limits.lower)
            }).collect()
        };
        let mut current = unit(&start, 0);
        let mut out = vec![0.0; 7];
        for step_idx in 0..30 {
            let target = chain.fk(&unit(&end, step_idx + 1)).unwrap();
            lookahead
                .track(&mut solver, &target, step_idx as f64 * 0.01, &current, &mut out, &NoClock)
                .unwrap();
            for (joint_idx, limits) in chain.limits().iter().enumerate() {
                proptest::prop_assert!(limits.contains(out[joint_idx]));
                proptest::prop_assert!((out[joint_idx] - current[joint_idx]).abs() <= 0.1 + 1e-12);
            }
            current.copy_from_slice(&out);
        }
    }
}

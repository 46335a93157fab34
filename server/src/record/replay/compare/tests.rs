//! Tests of the trajectory comparison: identical, shifted and offset trajectories.

use super::*;

fn trajectory(shift_s: f64, offset_rad: f64) -> Trajectory {
    Trajectory {
        joints: vec!["a".to_owned(), "b".to_owned()],
        samples: (0..400)
            .map(|index| {
                let t_s = index as f64 * 0.01;
                let phase = t_s - shift_s;
                Sample {
                    t_s,
                    positions: vec![phase.sin() + offset_rad, (2.0 * phase).cos()],
                }
            })
            .collect(),
    }
}

#[test]
fn identical_trajectories_have_no_error() {
    let comparison = compare(
        &trajectory(0.0, 0.0),
        &trajectory(0.0, 0.0),
        (0.5, 3.5),
        0.3,
        0.01,
    )
    .unwrap();
    assert!(comparison.rms_rad < 1e-9, "{comparison:?}");
    assert!(comparison.lag_s.abs() < 1e-9);
    assert_eq!(comparison.joints.len(), 2);
    assert!(comparison.compared_samples > 250);
}

#[test]
fn a_lagging_reproduction_is_aligned_before_the_error_is_taken() {
    let comparison = compare(
        &trajectory(0.0, 0.0),
        &trajectory(0.12, 0.0),
        (0.5, 3.5),
        0.3,
        0.01,
    )
    .unwrap();
    assert!((comparison.lag_s - 0.12).abs() < 0.011, "{comparison:?}");
    assert!(comparison.rms_rad < 0.01, "{comparison:?}");
}

#[test]
fn an_offset_joint_shows_in_its_own_error() {
    let comparison = compare(
        &trajectory(0.0, 0.0),
        &trajectory(0.0, 0.1),
        (0.5, 3.5),
        0.0,
        0.01,
    )
    .unwrap();
    assert!((comparison.joints[0].max_rad - 0.1).abs() < 1e-9);
    assert!(comparison.joints[1].max_rad < 1e-9);
    assert!((comparison.max_rad - 0.1).abs() < 1e-9);
}

#[test]
fn disjoint_joints_or_times_give_nothing() {
    let mut other = trajectory(0.0, 0.0);
    other.joints = vec!["x".to_owned(), "y".to_owned()];
    assert!(compare(&trajectory(0.0, 0.0), &other, (0.5, 3.5), 0.1, 0.01).is_none());
    assert!(
        compare(
            &trajectory(0.0, 0.0),
            &trajectory(0.0, 0.0),
            (10.0, 20.0),
            0.1,
            0.01
        )
        .is_none()
    );
}

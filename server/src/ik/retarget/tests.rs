//! Tests of `ik::retarget`: the neutral pose maps exactly, scaling and orientation offsets,
//! workspace clamping, bad inputs.

use super::*;
use expect_test::expect;
use nalgebra::Quaternion;

fn neutral() -> NeutralPose {
    NeutralPose {
        operator_wrist: Isometry3::from_parts(
            Translation3::new(0.0, -0.2, -0.55),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
        ),
        operator_shoulder: Vector3::new(0.0, -0.2, 0.0),
        operator_arm_length_m: 0.55,
        robot_hand: Isometry3::from_parts(
            Translation3::new(0.0168, -0.1655, 0.7277 - 1.2914),
            UnitQuaternion::from_euler_angles(
                0.0,
                std::f64::consts::FRAC_PI_2,
                -std::f64::consts::FRAC_PI_2,
            ),
        ),
        robot_shoulder: Vector3::new(0.0, -0.1728, 0.0),
        robot_arm_length_m: 0.485,
        chest_to_torso: UnitQuaternion::identity(),
        workspace: Workspace {
            max_reach_m: 0.6,
            min_reach_m: 0.1,
            bounds: None,
        },
    }
}

fn retargeter(neutral: &NeutralPose) -> Retargeter {
    Retargeter::new(Calibration::from_neutral(neutral).unwrap()).unwrap()
}

#[test]
fn neutral_wrist_maps_onto_neutral_hand() {
    let neutral = neutral();
    let output = retargeter(&neutral)
        .retarget(&neutral.operator_wrist)
        .unwrap();
    assert!(!output.clamped);
    assert!(
        (output.target.translation.vector - neutral.robot_hand.translation.vector).norm() < 1e-12
    );
    assert!(
        output
            .target
            .rotation
            .angle_to(&neutral.robot_hand.rotation)
            < 1e-9
    );
}

#[test]
fn motion_is_scaled_and_rotated_into_torso_axes() {
    let mut neutral = neutral();
    // The chest tracker is yawed 90° relative to the torso.
    neutral.chest_to_torso =
        UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let retargeter = retargeter(&neutral);
    let scale = 0.485 / 0.55;
    let mut moved = neutral.operator_wrist;
    moved.translation.vector.x += 0.1;
    let output = retargeter.retarget(&moved).unwrap();
    let base = retargeter.retarget(&neutral.operator_wrist).unwrap();
    let delta = output.target.translation.vector - base.target.translation.vector;
    assert!(
        (delta - Vector3::new(0.0, 0.1 * scale, 0.0)).norm() < 1e-12,
        "{delta:?}"
    );
    // A wrist rotation about the chest x axis becomes a hand rotation about the torso y axis.
    let turn = UnitQuaternion::from_euler_angles(0.2, 0.0, 0.0);
    let mut turned = neutral.operator_wrist;
    turned.rotation = turn * turned.rotation;
    let output = retargeter.retarget(&turned).unwrap();
    let relative = output.target.rotation * base.target.rotation.inverse();
    let expected = UnitQuaternion::from_euler_angles(0.0, 0.2, 0.0);
    assert!(relative.angle_to(&expected) < 1e-9);
}

fn check_clamp(
    offset: Vector3<f64>,
    bounds: Option<(Vector3<f64>, Vector3<f64>)>,
    expected_distance: Option<f64>,
) {
    let mut neutral = neutral();
    neutral.workspace.bounds = bounds;
    let retargeter = retargeter(&neutral);
    let mut wrist = neutral.operator_wrist;
    wrist.translation.vector += offset;
    let output = retargeter.retarget(&wrist).unwrap();
    let distance = (output.target.translation.vector - neutral.robot_shoulder).norm();
    match expected_distance {
        Some(expected) => {
            assert!(output.clamped);
            assert!((distance - expected).abs() < 1e-12, "{distance}");
        }
        None => assert!(!output.clamped),
    }
}

#[test]
fn unreachable_targets_are_clamped_and_flagged() {
    check_clamp(Vector3::new(0.0, 0.0, -1.0), None, Some(0.6));
    check_clamp(Vector3::new(0.5, 0.0, 0.0), None, Some(0.6));
    check_clamp(Vector3::new(0.0, 0.0, 0.6), None, Some(0.1));
    check_clamp(Vector3::new(0.05, 0.0, 0.1), None, None);
}

#[test]
fn workspace_box_clamps_each_axis() {
    let bounds = (Vector3::new(0.0, -1.0, -1.0), Vector3::new(1.0, 1.0, 1.0));
    let mut neutral = neutral();
    neutral.workspace.bounds = Some(bounds);
    let retargeter = retargeter(&neutral);
    let mut wrist = neutral.operator_wrist;
    wrist.translation.vector.x -= 0.2;
    let output = retargeter.retarget(&wrist).unwrap();
    assert!(output.clamped);
    assert_eq!(output.target.translation.vector.x, 0.0);
}

#[test]
fn bad_inputs_give_clear_errors() {
    let neutral = neutral();
    let retargeter = retargeter(&neutral);
    let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
    expect!["operator wrist pose is not finite"]
        .assert_eq(&retargeter.retarget(&nan).unwrap_err().to_string());
    let stretched = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::new_unchecked(Quaternion::new(0.5, 0.0, 0.0, 0.0)),
    );
    expect!["operator wrist quaternion is not unit length (norm 0.5)"]
        .assert_eq(&retargeter.retarget(&stretched).unwrap_err().to_string());
    let mut bad = neutral;
    bad.operator_arm_length_m = 0.0;
    expect!["invalid calibration: arm lengths must be finite and positive"]
        .assert_eq(&Calibration::from_neutral(&bad).unwrap_err().to_string());
    let mut bad = neutral;
    bad.workspace.min_reach_m = 0.7;
    expect!["invalid calibration: workspace needs 0 <= min_reach_m < max_reach_m, both finite"]
        .assert_eq(&Calibration::from_neutral(&bad).unwrap_err().to_string());
    let mut calibration = Calibration::from_neutral(&neutral).unwrap();
    calibration.scale = f64::NAN;
    expect!["invalid calibration: scale must be finite and positive"]
        .assert_eq(&Retargeter::new(calibration).unwrap_err().to_string());
}

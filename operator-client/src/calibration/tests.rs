//! Tests of the calibration math on synthetic captures of a known body.

use proptest::prelude::*;

use super::*;

const STAMP_US: u64 = 1_700_000_000_000_000;

/// A synthetic operator: where the body is, how long the arms are, how the straps sit.
#[derive(Debug, Clone, Copy)]
struct Body {
    chest_position: Vector3<f64>,
    yaw_rad: f64,
    shoulder: [Vector3<f64>; 2],
    arm_length_m: [f64; 2],
    /// Rotation of each wrist tracker relative to the wrist frame.
    strap: [UnitQuaternion<f64>; 2],
    thickness_m: f64,
}

impl Body {
    fn typical() -> Body {
        Body {
            chest_position: Vector3::new(0.4, -0.2, 1.32),
            yaw_rad: 0.5,
            shoulder: [
                Vector3::new(-0.05, 0.19, 0.11),
                Vector3::new(-0.05, -0.19, 0.11),
            ],
            arm_length_m: [0.58, 0.60],
            strap: [
                UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1),
                UnitQuaternion::from_euler_angles(-0.1, 0.25, -0.3),
            ],
            thickness_m: 0.03,
        }
    }

    /// One tracker frame of `pose`, with a deterministic wobble of `wobble_m`.
    fn frame(&self, pose: CapturePose, index: usize, wobble_m: f64) -> TrackerFrame {
        let chest = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw_rad);
        let wobble = Vector3::new((index as f64).sin(), (index as f64 * 1.7).cos(), 0.0) * wobble_m;
        let wrist = |arm: usize| {
            let side = if arm == 0 { 1.0 } else { -1.0 };
            let (direction, wrist_rotation) = match pose {
                CapturePose::Neutral => (Vector3::new(0.0, 0.0, -1.0), UnitQuaternion::identity()),
                // Abduction: rotate about +x (left arm) or −x (right arm) by 90°.
                CapturePose::TPose => (
                    Vector3::new(0.0, side, 0.0),
                    UnitQuaternion::from_euler_angles(side * std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                ),
            };
            let centre = self.shoulder[arm] + direction * self.arm_length_m[arm];
            // The tracker's orientation relative to the chest; the wrist frame is the chest frame
            // in the neutral pose.
            let tracker_relative = wrist_rotation * self.strap[arm];
            // The tracker sits laterally from the wrist centre in the neutral pose (back of the wrist).
            let outward_in_wrist = Vector3::new(0.0, side, 0.0) * self.thickness_m;
            let tracker_in_chest = centre + wrist_rotation * outward_in_wrist;
            TrackerPose {
                position: (self.chest_position + chest * tracker_in_chest + wobble).into(),
                orientation: to_array(chest * tracker_relative),
                valid: true,
            }
        };
        TrackerFrame {
            header: Header::new(index as u64, STAMP_US),
            chest: TrackerPose {
                position: (self.chest_position + wobble).into(),
                orientation: to_array(chest),
                valid: true,
            },
            left_wrist: wrist(0),
            right_wrist: wrist(1),
            left_elbow: None,
            right_elbow: None,
        }
    }

    fn capture(&self, pose: CapturePose, wobble_m: f64) -> Vec<TrackerFrame> {
        (0..30)
            .map(|index| self.frame(pose, index, wobble_m))
            .collect()
    }

    fn calibrate(&self) -> Result<Calibration, CalibrationError> {
        compute(
            &self.capture(CapturePose::Neutral, 0.002),
            &self.capture(CapturePose::TPose, 0.002),
            self.thickness_m,
            Header::new(0, STAMP_US),
            "station-1",
        )
    }
}

fn close(a: [f64; 3], b: Vector3<f64>, tolerance: f64) -> bool {
    (Vector3::from(a) - b).norm() < tolerance
}

fn check_body(body: Body) {
    let calibration = body.calibrate().unwrap();
    assert!((calibration.left_arm_length_m - body.arm_length_m[0]).abs() < 0.005);
    assert!((calibration.right_arm_length_m - body.arm_length_m[1]).abs() < 0.005);
    assert!(
        close(calibration.left_shoulder_in_chest, body.shoulder[0], 0.005),
        "{calibration:?}"
    );
    assert!(close(
        calibration.right_shoulder_in_chest,
        body.shoulder[1],
        0.005
    ));
    // The tracker-to-wrist offset points from the tracker to the wrist centre in the tracker frame.
    for arm in 0..2 {
        let side = if arm == 0 { 1.0 } else { -1.0 };
        let expected = body.strap[arm].inverse() * Vector3::new(0.0, -side, 0.0) * body.thickness_m;
        let got = [
            calibration.left_tracker_to_wrist,
            calibration.right_tracker_to_wrist,
        ][arm];
        assert!(
            close(got.position, expected, 0.002),
            "arm {arm}: {got:?} vs {expected:?}"
        );
        // In the neutral pose, tracker orientation × tracker-to-wrist rotation is the chest frame.
        let neutral = unit(
            [
                calibration.left_wrist_neutral,
                calibration.right_wrist_neutral,
            ][arm],
        );
        let aligned = neutral * unit(got.orientation);
        assert!(aligned.angle() < 1e-6);
    }
    assert!(
        unit(calibration.chest_neutral).angle_to(&UnitQuaternion::from_euler_angles(
            0.0,
            0.0,
            body.yaw_rad
        )) < 1e-6
    );
}

#[test]
fn recovers_a_typical_body() {
    check_body(Body::typical());
}

#[test]
fn works_with_straight_straps_and_no_yaw() {
    check_body(Body {
        yaw_rad: 0.0,
        strap: [UnitQuaternion::identity(); 2],
        ..Body::typical()
    });
}

proptest! {
    #[test]
    fn recovers_random_bodies(
        yaw in -3.0f64..3.0, left in 0.45f64..0.75, right in 0.45f64..0.75,
        width in 0.14f64..0.24, roll in -0.5f64..0.5, pitch in -0.5f64..0.5,
    ) {
        let body = Body {
            yaw_rad: yaw,
            arm_length_m: [left, right],
            shoulder: [Vector3::new(-0.05, width, 0.12), Vector3::new(-0.05, -width, 0.12)],
            strap: [UnitQuaternion::from_euler_angles(roll, pitch, 0.0), UnitQuaternion::from_euler_angles(pitch, roll, 0.2)],
            ..Body::typical()
        };
        check_body(body);
    }
}

#[test]
fn moving_operator_is_refused() {
    let body = Body::typical();
    let error = compute(
        &body.capture(CapturePose::Neutral, 0.05),
        &body.capture(CapturePose::TPose, 0.0),
        0.03,
        Header::new(0, STAMP_US),
        "station-1",
    )
    .unwrap_err();
    assert!(
        matches!(
            error,
            CalibrationError::Unsteady {
                pose: CapturePose::Neutral,
                tracker: "chest",
                ..
            }
        ),
        "{error}"
    );
}

#[test]
fn lost_trackers_leave_too_few_samples() {
    let body = Body::typical();
    let mut neutral = body.capture(CapturePose::Neutral, 0.0);
    for frame in neutral.iter_mut().skip(5) {
        frame.left_wrist.valid = false;
    }
    let error = compute(
        &neutral,
        &body.capture(CapturePose::TPose, 0.0),
        0.03,
        Header::new(0, STAMP_US),
        "station-1",
    )
    .unwrap_err();
    expect_test::expect![
        "neutral pose: only 5 samples with all trackers tracked, at least 10 are needed"
    ]
    .assert_eq(&error.to_string());
}

#[test]
fn swapped_poses_are_refused() {
    let body = Body::typical();
    let error = compute(
        &body.capture(CapturePose::TPose, 0.0),
        &body.capture(CapturePose::Neutral, 0.0),
        0.03,
        Header::new(0, STAMP_US),
        "station-1",
    )
    .unwrap_err();
    assert!(
        matches!(
            error,
            CalibrationError::StrapMismatch { .. } | CalibrationError::LengthMismatch { .. }
        ),
        "{error}"
    );
}

#[test]
fn arms_raised_only_halfway_are_refused() {
    let body = Body::typical();
    let mut tpose = body.capture(CapturePose::TPose, 0.0);
    for frame in &mut tpose {
        frame.left_wrist.position[2] -= 0.25;
    }
    let error = compute(
        &body.capture(CapturePose::Neutral, 0.0),
        &tpose,
        0.03,
        Header::new(0, STAMP_US),
        "station-1",
    )
    .unwrap_err();
    assert!(
        matches!(error, CalibrationError::LengthMismatch { arm: "left", .. }),
        "{error}"
    );
}

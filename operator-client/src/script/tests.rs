//! Tests of the scripted motions: valid frames, a reachable and natural arm motion, continuity.

use asha_protocol::encode;
use proptest::prelude::*;

use super::*;

const STAMP_US: u64 = 1_700_000_000_000_000;

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

fn frames(kind: ScriptKind, t_s: f64) -> OperatorFrames {
    Script::new(kind).frames_at(t_s, 7, STAMP_US)
}

/// Checks the anatomy of one instant: chest height, reach and in front of the body.
fn check_reachable(kind: ScriptKind, t_s: f64) {
    let frames = frames(kind, t_s);
    let [left_shoulder, right_shoulder] = Script::new(kind).shoulders_at(t_s);
    let chest = frames.trackers.chest.position;
    assert!(
        (chest[2] - CHEST_HEIGHT_M).abs() < 0.01,
        "chest at {chest:?}"
    );
    for (wrist, shoulder) in [
        (frames.trackers.left_wrist.position, left_shoulder),
        (frames.trackers.right_wrist.position, right_shoulder),
    ] {
        let reach = distance(wrist, shoulder);
        assert!(
            (MIN_REACH_M..=MAX_REACH_M).contains(&reach),
            "{kind} at {t_s} s: reach {reach} m"
        );
        assert!(
            wrist[0] > chest[0] + 0.05,
            "{kind} at {t_s} s: wrist {wrist:?} not in front"
        );
    }
}

fn any_kind() -> impl Strategy<Value = ScriptKind> {
    prop::sample::select(ScriptKind::ALL.to_vec())
}

proptest! {
    #[test]
    fn every_frame_passes_protocol_validation(kind in any_kind(), t_s in -100.0f64..100.0) {
        let frames = frames(kind, t_s);
        prop_assert!(encode(&frames.trackers).is_ok());
        prop_assert!(encode(&frames.hmd).is_ok());
        prop_assert!(encode(&frames.gloves).is_ok());
        prop_assert!(encode(&frames.pedals).is_ok());
        prop_assert!(encode(&frames.face).is_ok());
    }

    #[test]
    fn wrists_stay_reachable_and_in_front(kind in any_kind(), t_s in -50.0f64..50.0) {
        check_reachable(kind, t_s);
    }

    #[test]
    fn motion_is_continuous_at_tracker_rate(kind in any_kind(), t_s in 0.0f64..60.0) {
        let dt = 1.0 / 120.0;
        let now = frames(kind, t_s).trackers;
        let next = frames(kind, t_s + dt).trackers;
        for (a, b) in [(now.left_wrist, next.left_wrist), (now.right_wrist, next.right_wrist)] {
            // 2 m/s is a brisk but human hand speed.
            prop_assert!(distance(a.position, b.position) < 2.0 * dt, "jump at {} s", t_s);
        }
    }
}

#[test]
fn reach_holds_on_a_fine_grid_over_a_whole_demo() {
    let period = ScriptKind::Demo.period_s();
    let mut t_s = 0.0;
    while t_s <= period {
        check_reachable(ScriptKind::Demo, t_s);
        t_s += 0.01;
    }
}

#[test]
fn frames_are_deterministic_and_carry_the_given_header() {
    let a = frames(ScriptKind::Demo, 3.25);
    assert_eq!(a, frames(ScriptKind::Demo, 3.25));
    assert_eq!(a.trackers.header.seq, 7);
    assert_eq!(a.face.header.stamp_us, STAMP_US);
}

#[test]
fn scripts_repeat_after_their_period() {
    for kind in ScriptKind::ALL {
        let a = frames(kind, 1.3).trackers;
        let b = frames(kind, 1.3 + kind.period_s()).trackers;
        assert!(
            distance(a.right_wrist.position, b.right_wrist.position) < 1e-9,
            "{kind}"
        );
    }
}

#[test]
fn non_finite_time_counts_as_zero() {
    assert_eq!(
        frames(ScriptKind::Wave, f64::NAN),
        frames(ScriptKind::Wave, 0.0)
    );
    assert_eq!(
        frames(ScriptKind::Wave, f64::INFINITY),
        frames(ScriptKind::Wave, 0.0)
    );
}

#[test]
fn every_script_starts_in_the_neutral_pose() {
    let neutral = frames(ScriptKind::Drive, 0.0).trackers;
    for kind in ScriptKind::ALL {
        let start = frames(kind, 0.0).trackers;
        assert!(
            distance(start.right_wrist.position, neutral.right_wrist.position) < 0.03,
            "{kind}"
        );
    }
}

#[test]
fn wave_raises_the_right_hand_above_the_shoulder() {
    let script = Script::new(ScriptKind::Wave);
    let wrist = script
        .trackers_at(3.0, Header::new(0, STAMP_US))
        .right_wrist
        .position;
    let shoulder = script.shoulders_at(3.0)[1];
    assert!(
        wrist[2] > shoulder[2] + 0.2,
        "wrist {wrist:?}, shoulder {shoulder:?}"
    );
    let face = script.face_at(3.0, Header::new(0, STAMP_US));
    assert!(face.weights[&FaceChannel::LipCornerLeft] > 0.6);
}

#[test]
fn reach_extends_both_arms() {
    let script = Script::new(ScriptKind::Reach);
    let [left_shoulder, right_shoulder] = script.shoulders_at(3.0);
    let trackers = script.trackers_at(3.0, Header::new(0, STAMP_US));
    assert!(distance(trackers.left_wrist.position, left_shoulder) > 0.47);
    assert!(distance(trackers.right_wrist.position, right_shoulder) > 0.47);
}

#[test]
fn grasp_closes_then_opens_the_right_glove() {
    let script = Script::new(ScriptKind::Grasp);
    let flex = |t_s| script.gloves_at(t_s, Header::new(0, STAMP_US)).right.index;
    assert!(flex(0.5) < 0.2);
    assert!(flex(3.0) > 0.8);
    assert!(flex(5.5) < 0.2);
    assert!(script.gloves_at(3.0, Header::new(0, STAMP_US)).left.index < 0.2);
}

#[test]
fn drive_presses_pedals_with_the_deadman_held() {
    let script = Script::new(ScriptKind::Drive);
    let pedals = |t_s| script.pedals_at(t_s, Header::new(0, STAMP_US));
    assert!(pedals(2.0).deadman);
    assert!((pedals(2.0).axes[2] - 0.5).abs() < 1e-9);
    assert!(pedals(5.0).axes[1] > 0.7);
    assert!(pedals(6.5).axes[0] > 0.3);
    assert!(!pedals(0.0).deadman);
    for kind in [ScriptKind::Wave, ScriptKind::Reach, ScriptKind::Grasp] {
        let pedals = Script::new(kind).pedals_at(2.0, Header::new(0, STAMP_US));
        assert_eq!((pedals.axes, pedals.deadman), ([0.0; 3], false), "{kind}");
    }
}

#[test]
fn demo_runs_the_four_motions_in_order() {
    let demo = Script::new(ScriptKind::Demo);
    let header = Header::new(0, STAMP_US);
    assert_eq!(
        demo.trackers_at(3.0, header),
        Script::new(ScriptKind::Wave).trackers_at(3.0, header)
    );
    assert_eq!(
        demo.trackers_at(9.0, header),
        Script::new(ScriptKind::Reach).trackers_at(3.0, header)
    );
    assert_eq!(
        demo.gloves_at(15.0, header),
        Script::new(ScriptKind::Grasp).gloves_at(3.0, header)
    );
    assert_eq!(
        demo.pedals_at(20.0, header),
        Script::new(ScriptKind::Drive).pedals_at(2.0, header)
    );
}

#[test]
fn names_round_trip_and_unknown_names_are_refused() {
    for kind in ScriptKind::ALL {
        assert_eq!(kind.name().parse::<ScriptKind>(), Ok(kind));
    }
    let error = "dance".parse::<ScriptKind>().unwrap_err();
    expect_test::expect![[
        r#"unknown script "dance" (expected wave, reach, grasp, drive or demo)"#
    ]]
    .assert_eq(&error.to_string());
}

#[test]
fn neutral_pose_snapshot() {
    let trackers = frames(ScriptKind::Drive, 0.0).trackers;
    let round = |p: [f64; 3]| p.map(|v| (v * 1000.0).round() / 1000.0);
    let text = format!(
        "chest {:?}\nleft {:?}\nright {:?}",
        round(trackers.chest.position),
        round(trackers.left_wrist.position),
        round(trackers.right_wrist.position)
    );
    expect_test::expect![[r#"
        chest [0.0, 0.0, 1.3]
        left [0.26, 0.15, 1.16]
        right [0.26, -0.15, 1.16]"#]]
    .assert_eq(&text);
}

#[test]
fn calibration_from_the_scripted_poses_measures_the_scripted_operator() {
    let capture = |pose| {
        (0..30)
            .map(|index| calibration_trackers(pose, 0.03, index, Header::new(index, STAMP_US)))
            .collect::<Vec<_>>()
    };
    let calibration = crate::calibration::compute(
        &capture(CapturePose::Neutral),
        &capture(CapturePose::TPose),
        0.03,
        Header::new(0, STAMP_US),
        "station-1",
    )
    .unwrap();
    assert!((calibration.left_arm_length_m - ARM_LENGTH_M).abs() < 0.005);
    assert!((calibration.right_arm_length_m - ARM_LENGTH_M).abs() < 0.005);
    for (measured, scripted) in calibration
        .left_shoulder_in_chest
        .iter()
        .zip(LEFT_SHOULDER_IN_CHEST)
    {
        assert!((measured - scripted).abs() < 0.005, "{calibration:?}");
    }
}

#[test]
fn elbows_are_sent_only_when_asked() {
    let header = Header::new(0, STAMP_US);
    let plain = Script::new(ScriptKind::Demo);
    assert!(!plain.elbows());
    let frame = plain.trackers_at(3.0, header);
    assert_eq!((frame.left_elbow, frame.right_elbow), (None, None));
    let with = plain.with_elbows(true).trackers_at(3.0, header);
    assert!(with.left_elbow.is_some() && with.right_elbow.is_some());
    // The wrists do not change with the elbows.
    assert_eq!(
        (with.left_wrist, with.right_wrist),
        (frame.left_wrist, frame.right_wrist)
    );
}

proptest! {
    /// The scripted elbows follow the scripted arm: upper arm from the shoulder, forearm to the
    /// wrist, below the shoulder–wrist line and continuous at the tracker rate.
    #[test]
    fn elbows_sit_on_the_scripted_arm(kind in any_kind(), t_s in 0.0f64..60.0) {
        let script = Script::new(kind).with_elbows(true);
        let header = Header::new(0, STAMP_US);
        let frame = script.trackers_at(t_s, header);
        let next = script.trackers_at(t_s + 1.0 / 120.0, header);
        prop_assert!(encode(&frame).is_ok());
        let shoulders = script.shoulders_at(t_s);
        for (index, (elbow, wrist, next_elbow)) in [
            (frame.left_elbow, frame.left_wrist, next.left_elbow),
            (frame.right_elbow, frame.right_wrist, next.right_elbow),
        ]
        .into_iter()
        .enumerate()
        {
            let elbow = elbow.expect("elbows asked for").position;
            let shoulder = shoulders[index];
            prop_assert!((distance(elbow, shoulder) - UPPER_ARM_M).abs() < 1e-6);
            prop_assert!((distance(elbow, wrist.position) - FOREARM_M).abs() < 1e-6);
            let midpoint_z = 0.5 * (shoulder[2] + wrist.position[2]);
            prop_assert!(elbow[2] < midpoint_z, "{kind} at {t_s} s: elbow above the arm line");
            prop_assert!(distance(elbow, next_elbow.unwrap().position) < 2.0 / 120.0);
        }
    }
}

//! Tests of the bridge schema: every accepted form, every rejection reason, no panics on any bytes.

use proptest::prelude::*;

use super::*;

const NOW_US: u64 = 1_700_000_000_000_000;

fn context() -> ParseContext {
    ParseContext {
        frame: BridgeFrame::Rep103,
        now_us: NOW_US,
        max_skew_us: 1_000_000,
    }
}

fn parse(text: &str) -> Result<OperatorSample, Rejection> {
    parse_datagram(text.as_bytes(), &context())
}

fn check_rejected(text: &str, expected: expect_test::Expect) {
    let rejection = parse(text).unwrap_err();
    expected.assert_eq(&format!("{}: {rejection}", rejection.code()));
}

const TRACKERS: &str = r#"{"type":"trackers","stamp_us":1700000000000100,
  "chest":{"position":[0,0,1.3],"orientation":[0,0,0,1]},
  "left_wrist":{"position":[0.3,0.15,1.15],"orientation":[0,0,0,1],"valid":true},
  "right_wrist":{"position":[0.3,-0.15,1.15],"orientation":[0,0,0,1],"valid":false}}"#;

#[test]
fn trackers_are_accepted_with_their_stamp() {
    let OperatorSample::Trackers(frame) = parse(TRACKERS).unwrap() else {
        panic!("not trackers")
    };
    assert_eq!(frame.header.stamp_us, 1_700_000_000_000_100);
    assert_eq!(frame.chest.position, [0.0, 0.0, 1.3]);
    assert!(frame.chest.valid && !frame.right_wrist.valid);
}

#[test]
fn trackers_without_elbows_have_none_and_elbows_are_converted_when_sent() {
    let OperatorSample::Trackers(frame) = parse(TRACKERS).unwrap() else {
        panic!("not trackers")
    };
    assert_eq!((frame.left_elbow, frame.right_elbow), (None, None));
    let with_elbows = TRACKERS.replacen(
        r#""chest""#,
        r#""left_elbow":{"position":[0.0,0.2,1.0],"orientation":[0,0,0,1]},"right_elbow":{"position":[0.0,-0.2,1.0],"orientation":[0,0,0,1],"valid":false},"chest""#,
        1,
    );
    let OperatorSample::Trackers(frame) = parse(&with_elbows).unwrap() else {
        panic!("not trackers")
    };
    let left = frame.left_elbow.expect("left elbow sent");
    assert_eq!((left.position, left.valid), ([0.0, 0.2, 1.0], true));
    assert!(!frame.right_elbow.expect("right elbow sent").valid);
    let openxr = ParseContext {
        frame: BridgeFrame::Openxr,
        ..context()
    };
    let Ok(OperatorSample::Trackers(frame)) = parse_datagram(with_elbows.as_bytes(), &openxr)
    else {
        panic!("not trackers")
    };
    // OpenXR [x, y, z] = [0, 0.2, 1] is REP-103 [−z, −x, y] = [−1, 0, 0.2].
    assert_eq!(frame.left_elbow.unwrap().position, [-1.0, -0.0, 0.2]);
    let bad = with_elbows.replacen(
        "[0.0,0.2,1.0],\"orientation\":[0,0,0,1]",
        "[0.0,0.2,1.0],\"orientation\":[0,0,0,3]",
        1,
    );
    assert_ne!(bad, with_elbows);
    check_rejected(
        &bad,
        expect_test::expect![
            "out_of_range: invalid trackers message: field left_elbow.orientation is not a unit quaternion (norm 3)"
        ],
    );
}

#[test]
fn missing_stamp_uses_the_station_clock() {
    let sample = parse(r#"{"type":"pedals","axes":[0,0.5,1],"deadman":true}"#).unwrap();
    let OperatorSample::Pedals(frame) = sample else {
        panic!("not pedals")
    };
    assert_eq!(frame.header.stamp_us, NOW_US);
    assert_eq!(
        (frame.axes, frame.deadman, frame.buttons),
        ([0.0, 0.5, 1.0], true, 0)
    );
}

#[test]
fn hmd_gloves_and_face_are_accepted() {
    assert!(matches!(
        parse(r#"{"type":"hmd","position":[0,0,1.6],"orientation":[0,0,0,1]}"#),
        Ok(OperatorSample::Hmd(_))
    ));
    let hand = r#"{"thumb":0.1,"index":0.2,"middle":0.3,"ring":0.4,"pinky":0.5}"#;
    let gloves = format!(r#"{{"type":"gloves","left":{hand},"right":{hand}}}"#);
    let Ok(OperatorSample::Gloves(frame)) = parse(&gloves) else {
        panic!("not gloves")
    };
    assert_eq!(
        (frame.right.pinky, frame.right.spread, frame.right.valid),
        (0.5, 0.0, true)
    );
    let Ok(OperatorSample::Face(frame)) =
        parse(r#"{"type":"face","weights":{"jaw_open":0.5,"gaze_yaw":-0.5}}"#)
    else {
        panic!("not face")
    };
    assert_eq!(frame.weights[&FaceChannel::GazeYaw], -0.5);
}

#[test]
fn openxr_poses_are_converted_to_rep103() {
    let context = ParseContext {
        frame: BridgeFrame::Openxr,
        ..context()
    };
    // OpenXR: 1.6 m up, 0.2 m forward (−z), 0.1 m right (+x); a 90° yaw to the left about +y.
    let half = std::f64::consts::FRAC_1_SQRT_2;
    let text =
        format!(r#"{{"type":"hmd","position":[0.1,1.6,-0.2],"orientation":[0,{half},0,{half}]}}"#);
    let Ok(OperatorSample::Hmd(frame)) = parse_datagram(text.as_bytes(), &context) else {
        panic!("not hmd")
    };
    assert_eq!(frame.pose.position, [0.2, -0.1, 1.6]);
    // A yaw about OpenXR +y is a yaw about REP-103 +z.
    assert_eq!(frame.pose.orientation, [-0.0, -0.0, half, half]);
}

#[test]
fn oversized_is_rejected() {
    let text = format!(
        r#"{{"type":"face","pad":"{}"}}"#,
        "x".repeat(MAX_DATAGRAM_BYTES)
    );
    check_rejected(
        &text,
        expect_test::expect!["oversized: datagram of 8216 bytes exceeds 8192 bytes"],
    );
}
#[test]
fn not_json_is_rejected() {
    check_rejected(
        "{not json",
        expect_test::expect![
            "not_json: not a JSON object: key must be a string at line 1 column 2"
        ],
    );
    check_rejected(
        "[1,2]",
        expect_test::expect!["not_json: not a JSON object: expected an object"],
    );
}
#[test]
fn missing_type_is_rejected() {
    check_rejected(
        r#"{"axes":[0,0,0]}"#,
        expect_test::expect![[r#"missing_type: missing string field "type""#]],
    );
}
#[test]
fn unknown_type_is_rejected() {
    check_rejected(
        r#"{"type":"jetpack"}"#,
        expect_test::expect![[r#"unknown_type: unknown message type "jetpack""#]],
    );
}
#[test]
fn missing_field_is_rejected() {
    check_rejected(
        r#"{"type":"pedals","axes":[0,0,0]}"#,
        expect_test::expect!["bad_field: bad pedals message: missing field `deadman`"],
    );
}
#[test]
fn unknown_field_is_rejected() {
    check_rejected(
        r#"{"type":"pedals","axes":[0,0,0],"deadman":false,"turbo":true}"#,
        expect_test::expect![
            "bad_field: bad pedals message: unknown field `turbo`, expected one of `type`, `stamp_us`, `axes`, `deadman`, `buttons`"
        ],
    );
}
#[test]
fn unknown_face_channel_is_rejected() {
    check_rejected(
        r#"{"type":"face","weights":{"ear_wiggle":1}}"#,
        expect_test::expect![
            "bad_field: bad face message: unknown variant `ear_wiggle`, expected one of `jaw_open`, `lip_corner_left`, `lip_corner_right`, `lip_pucker`, `upper_lip_raise`, `lower_lip_depress`, `blink_left`, `blink_right`, `brow_left`, `brow_right`, `brow_frown`, `gaze_yaw`, `gaze_pitch`"
        ],
    );
}
#[test]
fn pedal_above_one_is_rejected() {
    check_rejected(
        r#"{"type":"pedals","axes":[0,0,1.5],"deadman":true}"#,
        expect_test::expect![
            "out_of_range: invalid pedals message: field axes = 1.5 is outside [0, 1]"
        ],
    );
}
#[test]
fn non_unit_quaternion_is_rejected() {
    check_rejected(
        r#"{"type":"hmd","position":[0,0,1.6],"orientation":[0,0,0,2]}"#,
        expect_test::expect![
            "out_of_range: invalid hmd message: field pose.orientation is not a unit quaternion (norm 2)"
        ],
    );
}
#[test]
fn far_position_is_rejected() {
    let text = TRACKERS.replace("[0,0,1.3]", "[0,0,130]");
    check_rejected(
        &text,
        expect_test::expect![
            "out_of_range: invalid trackers message: field chest.position = 130 is outside [-100, 100]"
        ],
    );
}
#[test]
fn stale_stamp_is_rejected() {
    check_rejected(
        r#"{"type":"pedals","stamp_us":1699999990000000,"axes":[0,0,0],"deadman":false}"#,
        expect_test::expect![
            "stamp_skew: stamp_us 1699999990000000 is 10000 ms away from the station clock"
        ],
    );
}

#[test]
fn counters_count_per_reason_and_stream() {
    let mut counters = BridgeCounters::default();
    counters.accept(Stream::Trackers);
    counters.accept(Stream::Trackers);
    let rejection = parse(r#"{"type":"jetpack"}"#).unwrap_err();
    assert_eq!(counters.reject(&rejection), 1);
    assert_eq!(counters.reject(&rejection), 2);
    assert_eq!(counters.accepted["trackers"], 2);
    assert_eq!(
        (counters.total_accepted(), counters.total_rejected()),
        (2, 2)
    );
}

#[test]
fn haptics_datagram_snapshot() {
    let frame = HapticFrame {
        left: [0.0, 0.25, 0.5, 0.75, 1.0],
        right: [0.12345; 5],
        fresh: true,
    };
    let text = String::from_utf8(haptics_datagram(&frame, 3, NOW_US)).unwrap();
    expect_test::expect![[r#"{"fresh":true,"left":[0.0,0.25,0.5,0.75,1.0],"right":[0.123,0.123,0.123,0.123,0.123],"seq":3,"stamp_us":1700000000000000,"type":"haptics"}"#]]
        .assert_eq(&text);
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = parse_datagram(&bytes, &context());
    }

    #[test]
    fn accepted_samples_always_validate(
        axes in prop::array::uniform3(-2.0f64..2.0), deadman in any::<bool>(),
    ) {
        let text = format!(r#"{{"type":"pedals","axes":[{},{},{}],"deadman":{deadman}}}"#, axes[0], axes[1], axes[2]);
        let in_range = axes.iter().all(|axis| (0.0..=1.0).contains(axis));
        match parse(&text) {
            Ok(OperatorSample::Pedals(frame)) => {
                prop_assert!(in_range);
                prop_assert!(asha_protocol::encode(&frame).is_ok());
            }
            Ok(_) => prop_assert!(false, "wrong stream"),
            Err(rejection) => prop_assert!(!in_range, "{rejection}"),
        }
    }
}

#[test]
fn the_bridge_knows_every_protocol_face_channel() {
    let names: Vec<String> = FaceChannel::ALL
        .iter()
        .map(|channel| {
            serde_json::to_value(channel)
                .unwrap()
                .as_str()
                .unwrap()
                .to_owned()
        })
        .collect();
    assert_eq!(names, FACE_CHANNEL_NAMES);
}

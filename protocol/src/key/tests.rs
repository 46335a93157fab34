//! Key builder and parser tests.

use super::*;

fn keys() -> KeySpace {
    KeySpace::new(RobotId::new("asha-1").unwrap())
}

fn check(key: &str, expected: KeyKind) {
    assert_eq!(keys().parse(key).unwrap(), expected);
}

#[test]
fn every_stream_key_round_trips() {
    for stream in Stream::ALL
        .into_iter()
        .filter(|stream| !stream.per_camera())
    {
        check(
            &keys().stream(stream),
            KeyKind::Stream {
                stream,
                camera: None,
            },
        );
    }
}

#[test]
fn stream_keys_are_stable() {
    let keys = keys();
    let all: Vec<String> = Stream::ALL
        .into_iter()
        .map(|stream| keys.stream(stream))
        .collect();
    expect_test::expect![[r#"
        asha/asha-1/operator/trackers
        asha/asha-1/operator/hmd
        asha/asha-1/operator/gloves
        asha/asha-1/operator/pedals
        asha/asha-1/operator/face
        asha/asha-1/operator/audio
        asha/asha-1/operator/hello
        asha/asha-1/operator/heartbeat
        asha/asha-1/operator/calibration
        asha/asha-1/operator/command
        asha/asha-1/robot/joint_state
        asha/asha-1/robot/pressure
        asha/asha-1/robot/ik
        asha/asha-1/robot/base
        asha/asha-1/robot/base_cmd
        asha/asha-1/robot/video
        asha/asha-1/robot/depth
        asha/asha-1/robot/preview
        asha/asha-1/robot/audio
        asha/asha-1/robot/status
        asha/asha-1/robot/events
        asha/asha-1/robot/command_reply
        asha/asha-1/robot/grasp"#]]
    .assert_eq(&all.join("\n"));
}

#[test]
fn video_keys_carry_the_camera() {
    let key = keys().video("head_stereo").unwrap();
    assert_eq!(key, "asha/asha-1/robot/video/head_stereo");
    check(
        &key,
        KeyKind::Stream {
            stream: Stream::Video,
            camera: Some("head_stereo".into()),
        },
    );
}

#[test]
fn queries_and_liveliness_parse() {
    check("asha/asha-1/query/status", KeyKind::Query(Query::Status));
    check("asha/asha-1/query/config", KeyKind::Query(Query::Config));
    check("asha/asha-1/query/command", KeyKind::Query(Query::Command));
    check("asha/asha-1/alive/server", KeyKind::ServerAlive);
    let client = ClientId::new("station-1").unwrap();
    assert_eq!(
        keys().operator_alive(&client),
        "asha/asha-1/alive/operator/station-1"
    );
    check(
        "asha/asha-1/alive/operator/station-1",
        KeyKind::OperatorAlive(client),
    );
}

#[test]
fn parse_rejects_other_robots_and_unknown_keys() {
    for key in [
        "asha/asha-2/robot/status",
        "asha/asha-1/robot/nope",
        "asha/asha-1",
        "",
        "asha/asha-1/robot/video/",
        "asha/asha-1/robot/depth/",
        "asha/asha-1/robot/preview/a/b",
    ] {
        assert!(keys().parse(key).is_err(), "{key}");
    }
}

#[test]
fn identifiers_reject_wildcards_and_separators() {
    for bad in [
        "",
        "a/b",
        "*",
        "**",
        "a$b",
        "a?b",
        "a#b",
        "é",
        &"x".repeat(65),
    ] {
        assert!(RobotId::new(bad).is_err(), "{bad}");
        assert!(ClientId::new(bad).is_err(), "{bad}");
    }
    assert!(keys().video("cam/../x").is_err());
}

#[test]
fn operator_streams_are_marked_by_direction() {
    assert!(Stream::Trackers.from_operator());
    assert!(!Stream::JointState.from_operator());
    assert!(crate::qos::qos(Stream::Command).express);
}

proptest::proptest! {
    #[test]
    fn parse_never_panics(key in ".{0,120}") {
        let _ = keys().parse(&key);
    }
}

#[test]
fn depth_and_preview_keys_carry_the_camera() {
    for (stream, key) in [
        (Stream::Depth, "asha/asha-1/robot/depth/head_stereo"),
        (Stream::Preview, "asha/asha-1/robot/preview/head_stereo"),
    ] {
        assert_eq!(keys().camera(stream, "head_stereo").unwrap(), key);
        check(
            key,
            KeyKind::Stream {
                stream,
                camera: Some("head_stereo".into()),
            },
        );
    }
    assert!(keys().camera(Stream::Preview, "a/b").is_err());
}

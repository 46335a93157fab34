//! Tests of the pure parts of the link: QoS mapping, config building, robot sample decoding.

use asha_protocol::robot_to_operator::RobotMode;

use super::*;
use crate::config::Credentials;

#[test]
fn trackers_are_real_time_droppable_express() {
    let (congestion, priority, express) = zenoh_qos(Stream::Trackers);
    assert_eq!(congestion, CongestionControl::Drop);
    assert_eq!(priority, zenoh::qos::Priority::RealTime);
    assert!(express);
}

#[test]
fn commands_block() {
    let (congestion, _, _) = zenoh_qos(Stream::Command);
    assert_eq!(congestion, CongestionControl::Block);
}

#[test]
fn zenoh_config_accepts_credentials_and_endpoints() {
    let settings = ZenohSettings {
        mode: ZenohMode::Client,
        connect: vec!["tcp/127.0.0.1:7447".into()],
        listen: vec![],
        credentials: Some(Credentials {
            user: "op\"x".into(),
            password: "p\\w".into(),
        }),
        tls: None,
    };
    let config = zenoh_config(&settings).unwrap();
    let text = format!("{config}");
    assert!(text.contains("tcp/127.0.0.1:7447"), "{text}");
}

fn status_bytes(major: u16) -> Vec<u8> {
    let mut status = Status {
        header: Header::new(1, 1_700_000_000_000_000),
        robot_id: "asha".into(),
        mode: RobotMode::Idle,
        pilot: None,
        watchdogs: vec![],
        faults: vec![],
        buses: vec![],
        latency: vec![],
        echoes: vec![],
        recording: false,
        cameras: Vec::new(),
        recorder: None,
        security: Default::default(),
        control: None,
        audio: None,
    };
    status.header.version.major = major;
    serde_json::to_vec(&status).unwrap()
}

#[test]
fn robot_status_decodes() {
    assert!(matches!(
        decode_robot(Stream::Status, &status_bytes(VERSION.major), 5),
        RobotInput::Status(_, 5)
    ));
}

#[test]
fn garbage_from_the_robot_is_reported_not_fatal() {
    assert!(matches!(
        decode_robot(Stream::Pressure, b"\xff\x00", 5),
        RobotInput::Undecodable {
            stream: Stream::Pressure,
            ..
        }
    ));
}

#[test]
fn other_major_version_is_a_version_mismatch() {
    let error = decode::<Status>(&status_bytes(VERSION.major + 1)).unwrap_err();
    let error = version_or_bad("asha", "asha/asha/query/status", error);
    expect_test::expect!["robot asha speaks protocol 2.2, this client speaks 1.2"]
        .assert_eq(&error.to_string());
}

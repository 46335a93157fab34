//! Golden vectors and property tests for every structured message.
//!
//! A failing golden vector means the wire format changed: bump `VERSION`, do not edit the vector.

use std::collections::BTreeMap;

use expect_test::{Expect, expect};
use proptest::prelude::*;

use super::*;
use crate::geometry::Pose;
use crate::operator_to_robot::*;
use crate::robot_to_operator::*;

const STAMP: u64 = 1_765_000_000_000_000;

fn header(seq: u64) -> Header {
    Header::new(seq, STAMP)
}

fn tracker(position: [f64; 3]) -> TrackerPose {
    TrackerPose {
        position,
        orientation: [0.0, 0.0, 0.0, 1.0],
        valid: true,
    }
}

fn hand(flex: f64) -> HandFlex {
    HandFlex {
        thumb: flex,
        index: flex,
        middle: flex,
        ring: flex,
        pinky: flex,
        thumb_roll: 0.5,
        spread: 0.25,
        valid: true,
    }
}

fn tracker_frame() -> TrackerFrame {
    TrackerFrame {
        header: header(1),
        chest: tracker([0.0, 0.0, 1.3]),
        left_wrist: tracker([0.3, 0.25, 1.0]),
        right_wrist: tracker([0.3, -0.25, 1.0]),
        left_elbow: None,
        right_elbow: None,
    }
}

fn calibration() -> Calibration {
    Calibration {
        header: header(4),
        client_id: "station-1".into(),
        left_arm_length_m: 0.55,
        right_arm_length_m: 0.56,
        left_shoulder_in_chest: [0.0, 0.18, 0.1],
        right_shoulder_in_chest: [0.0, -0.18, 0.1],
        left_tracker_to_wrist: Pose {
            position: [0.0, 0.0, -0.03],
            orientation: [0.0, 0.0, 0.0, 1.0],
        },
        right_tracker_to_wrist: Pose {
            position: [0.0, 0.0, -0.03],
            orientation: [0.0, 0.0, 0.0, 1.0],
        },
        chest_neutral: [0.0, 0.0, 0.0, 1.0],
        left_wrist_neutral: [0.0, 0.0, 0.0, 1.0],
        right_wrist_neutral: [0.0, 0.0, 0.0, 1.0],
    }
}

fn ik_arm() -> IkArmStatus {
    IkArmStatus {
        stage: 2,
        position_error_m: 1e-6,
        orientation_error_rad: 2e-6,
        solve_time_us: 8.5,
        limited: false,
        clamped: false,
        active: true,
        collision_limited: false,
        closest_pair: None,
        closest_distance_m: None,
        elbow_tracked: false,
    }
}

fn status() -> Status {
    Status {
        header: header(9),
        robot_id: "asha-1".into(),
        mode: RobotMode::Teleop,
        pilot: Some("station-1".into()),
        watchdogs: vec![StreamHealth {
            stream: "trackers".into(),
            state: WatchdogState::Fresh,
            age_ms: Some(4.0),
            accepted: 1200,
            rejected: 2,
            not_pilot: Some(5),
            rate_hz: 120.0,
        }],
        faults: vec![Fault {
            code: "overheat".into(),
            source: Some("R_elbow_pitch_joint".into()),
            message: "71 C, derated to 50% speed".into(),
        }],
        buses: vec![BusStatistics {
            name: "right_arm".into(),
            transactions: 1000,
            timeouts: 3,
            checksum_errors: 1,
            retries: 4,
            cycle_hz: 200.0,
        }],
        latency: vec![StageLatency {
            stage: "ik".into(),
            p50_us: 9.0,
            p99_us: 30.0,
            max_us: 80.0,
        }],
        echoes: vec![HeartbeatEcho {
            client_id: "station-1".into(),
            client_seq: 7,
            client_stamp_us: STAMP,
            robot_rx_us: STAMP + 150,
        }],
        recording: false,
        cameras: Vec::new(),
        recorder: None,
        security: Default::default(),
        control: None,
        audio: None,
    }
}

fn check<M: Message + PartialEq + std::fmt::Debug>(message: &M, golden: Expect) {
    let bytes = encode(message).expect("sample messages are valid");
    golden.assert_eq(std::str::from_utf8(&bytes).expect("json is utf-8"));
    let back: M = decode(&bytes).expect("golden vectors decode");
    assert_eq!(&back, message);
}

fn decode_err<M: Message + std::fmt::Debug>(json: &str) -> DecodeError {
    decode::<M>(json.as_bytes()).expect_err("must be rejected")
}

#[test]
fn golden_tracker_frame() {
    check(
        &tracker_frame(),
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":1,"stamp_us":1765000000000000},"chest":{"position":[0.0,0.0,1.3],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"left_wrist":{"position":[0.3,0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"right_wrist":{"position":[0.3,-0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true}}"#
        ]],
    );
}

#[test]
fn golden_tracker_frame_with_elbows() {
    let frame = TrackerFrame {
        left_elbow: Some(tracker([0.05, 0.22, 0.95])),
        right_elbow: Some(TrackerPose {
            valid: false,
            ..tracker([0.05, -0.22, 0.95])
        }),
        ..tracker_frame()
    };
    check(
        &frame,
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":1,"stamp_us":1765000000000000},"chest":{"position":[0.0,0.0,1.3],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"left_wrist":{"position":[0.3,0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"right_wrist":{"position":[0.3,-0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"left_elbow":{"position":[0.05,0.22,0.95],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"right_elbow":{"position":[0.05,-0.22,0.95],"orientation":[0.0,0.0,0.0,1.0],"valid":false}}"#
        ]],
    );
}

#[test]
fn golden_tracker_frame_with_one_elbow() {
    let frame = TrackerFrame {
        right_elbow: Some(tracker([0.05, -0.22, 0.95])),
        ..tracker_frame()
    };
    check(
        &frame,
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":1,"stamp_us":1765000000000000},"chest":{"position":[0.0,0.0,1.3],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"left_wrist":{"position":[0.3,0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"right_wrist":{"position":[0.3,-0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"right_elbow":{"position":[0.05,-0.22,0.95],"orientation":[0.0,0.0,0.0,1.0],"valid":true}}"#
        ]],
    );
}

/// A 1.1 tracker frame (no elbow fields) still decodes, its elbows absent.
#[test]
fn protocol_1_1_tracker_frame_decodes_without_elbows() {
    let frame: TrackerFrame = decode(
        br#"{"header":{"version":{"major":1,"minor":1},"seq":1,"stamp_us":1765000000000000},"chest":{"position":[0.0,0.0,1.3],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"left_wrist":{"position":[0.3,0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"right_wrist":{"position":[0.3,-0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true}}"#,
    )
    .expect("1.1 frames are compatible");
    assert_eq!(frame.left_elbow, None);
    assert_eq!(frame.right_elbow, None);
    assert_eq!(frame.left_wrist, tracker_frame().left_wrist);
}

#[test]
fn decode_rejects_a_bad_elbow_like_a_bad_wrist() {
    let good = TrackerFrame {
        left_elbow: Some(tracker([0.05, 0.22, 0.95])),
        ..tracker_frame()
    };
    let json = String::from_utf8(encode(&good).unwrap()).unwrap();
    let bad_quaternion = json.replacen(
        r#""left_elbow":{"position":[0.05,0.22,0.95],"orientation":[0.0,0.0,0.0,1.0]"#,
        r#""left_elbow":{"position":[0.05,0.22,0.95],"orientation":[0.0,0.0,0.5,1.0]"#,
        1,
    );
    assert_ne!(bad_quaternion, json);
    let error = decode_err::<TrackerFrame>(&bad_quaternion);
    assert!(
        error.to_string().contains("left_elbow.orientation"),
        "{error}"
    );
    let far = json.replacen("[0.05,0.22,0.95]", "[0.05,0.22,950.0]", 1);
    let error = decode_err::<TrackerFrame>(&far);
    assert!(error.to_string().contains("left_elbow.position"), "{error}");
    let not_a_pose = json.replacen(
        r#""left_elbow":{"position":[0.05,0.22,0.95],"orientation":[0.0,0.0,0.0,1.0],"valid":true}"#,
        r#""left_elbow":{"valid":true}"#,
        1,
    );
    decode_err::<TrackerFrame>(&not_a_pose);
    let bad = TrackerFrame {
        right_elbow: Some(TrackerPose {
            orientation: [0.0, 0.0, 0.0, 2.0],
            ..tracker([0.05, -0.22, 0.95])
        }),
        ..tracker_frame()
    };
    assert!(
        encode(&bad).is_err(),
        "encoders refuse what decoders reject"
    );
}

#[test]
fn golden_hmd_pose() {
    check(
        &HmdPose {
            header: header(2),
            pose: Pose {
                position: [0.0, 0.0, 1.6],
                orientation: [0.0, 0.0, 0.0, 1.0],
            },
            valid: true,
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":2,"stamp_us":1765000000000000},"pose":{"position":[0.0,0.0,1.6],"orientation":[0.0,0.0,0.0,1.0]},"valid":true}"#
        ]],
    );
}

#[test]
fn golden_glove_frame() {
    check(
        &GloveFrame {
            header: header(3),
            left: hand(0.0),
            right: hand(0.75),
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":3,"stamp_us":1765000000000000},"left":{"thumb":0.0,"index":0.0,"middle":0.0,"ring":0.0,"pinky":0.0,"thumb_roll":0.5,"spread":0.25,"valid":true},"right":{"thumb":0.75,"index":0.75,"middle":0.75,"ring":0.75,"pinky":0.75,"thumb_roll":0.5,"spread":0.25,"valid":true}}"#
        ]],
    );
}

#[test]
fn golden_pedal_frame() {
    check(
        &PedalFrame {
            header: header(5),
            axes: [0.5, 0.0, 0.25],
            deadman: true,
            buttons: 0b101,
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":5,"stamp_us":1765000000000000},"axes":[0.5,0.0,0.25],"deadman":true,"buttons":5}"#
        ]],
    );
}

#[test]
fn golden_face_frame() {
    let weights = BTreeMap::from([
        (FaceChannel::JawOpen, 0.4),
        (FaceChannel::BlinkLeft, 1.0),
        (FaceChannel::GazeYaw, -0.2),
    ]);
    check(
        &FaceFrame {
            header: header(6),
            weights,
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":6,"stamp_us":1765000000000000},"weights":{"jaw_open":0.4,"blink_left":1.0,"gaze_yaw":-0.2}}"#
        ]],
    );
}

#[test]
fn golden_hello() {
    check(
        &OperatorHello {
            header: header(0),
            client_id: "station-1".into(),
            role: Role::Pilot,
            software: "asha-operator 0.0.0".into(),
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":0,"stamp_us":1765000000000000},"client_id":"station-1","role":"pilot","software":"asha-operator 0.0.0"}"#
        ]],
    );
}

#[test]
fn golden_heartbeat() {
    check(
        &Heartbeat {
            header: header(7),
            client_id: "station-1".into(),
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":7,"stamp_us":1765000000000000},"client_id":"station-1"}"#
        ]],
    );
}

#[test]
fn golden_calibration() {
    check(
        &calibration(),
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":4,"stamp_us":1765000000000000},"client_id":"station-1","left_arm_length_m":0.55,"right_arm_length_m":0.56,"left_shoulder_in_chest":[0.0,0.18,0.1],"right_shoulder_in_chest":[0.0,-0.18,0.1],"left_tracker_to_wrist":{"position":[0.0,0.0,-0.03],"orientation":[0.0,0.0,0.0,1.0]},"right_tracker_to_wrist":{"position":[0.0,0.0,-0.03],"orientation":[0.0,0.0,0.0,1.0]},"chest_neutral":[0.0,0.0,0.0,1.0],"left_wrist_neutral":[0.0,0.0,0.0,1.0],"right_wrist_neutral":[0.0,0.0,0.0,1.0]}"#
        ]],
    );
}

#[test]
fn golden_command_requests() {
    let commands = [
        Command::EStop,
        Command::Release,
        Command::TorqueOn,
        Command::TorqueOff,
        Command::SetMode {
            mode: RequestedMode::Park,
        },
        Command::Calibrate,
        Command::StartRecording {
            name: Some("session-1".into()),
        },
        Command::StopRecording,
        Command::TakeControl,
        Command::ReleaseControl,
    ];
    let lines: Vec<String> = commands
        .into_iter()
        .enumerate()
        .map(|(request_id, command)| {
            let request = CommandRequest {
                header: header(request_id as u64),
                client_id: "station-1".into(),
                request_id: request_id as u64,
                command,
            };
            let bytes = encode(&request).expect("valid");
            let back: CommandRequest = decode(&bytes).expect("decodes");
            assert_eq!(back, request);
            String::from_utf8(bytes).expect("utf-8")
        })
        .collect();
    expect![[r#"
        {"header":{"version":{"major":1,"minor":2},"seq":0,"stamp_us":1765000000000000},"client_id":"station-1","request_id":0,"command":{"type":"e_stop"}}
        {"header":{"version":{"major":1,"minor":2},"seq":1,"stamp_us":1765000000000000},"client_id":"station-1","request_id":1,"command":{"type":"release"}}
        {"header":{"version":{"major":1,"minor":2},"seq":2,"stamp_us":1765000000000000},"client_id":"station-1","request_id":2,"command":{"type":"torque_on"}}
        {"header":{"version":{"major":1,"minor":2},"seq":3,"stamp_us":1765000000000000},"client_id":"station-1","request_id":3,"command":{"type":"torque_off"}}
        {"header":{"version":{"major":1,"minor":2},"seq":4,"stamp_us":1765000000000000},"client_id":"station-1","request_id":4,"command":{"type":"set_mode","mode":"park"}}
        {"header":{"version":{"major":1,"minor":2},"seq":5,"stamp_us":1765000000000000},"client_id":"station-1","request_id":5,"command":{"type":"calibrate"}}
        {"header":{"version":{"major":1,"minor":2},"seq":6,"stamp_us":1765000000000000},"client_id":"station-1","request_id":6,"command":{"type":"start_recording","name":"session-1"}}
        {"header":{"version":{"major":1,"minor":2},"seq":7,"stamp_us":1765000000000000},"client_id":"station-1","request_id":7,"command":{"type":"stop_recording"}}
        {"header":{"version":{"major":1,"minor":2},"seq":8,"stamp_us":1765000000000000},"client_id":"station-1","request_id":8,"command":{"type":"take_control"}}
        {"header":{"version":{"major":1,"minor":2},"seq":9,"stamp_us":1765000000000000},"client_id":"station-1","request_id":9,"command":{"type":"release_control"}}"#]].assert_eq(&lines.join("\n"));
}

#[test]
fn golden_joint_state() {
    check(
        &JointState {
            header: header(10),
            joints: vec![JointSample {
                name: "R_elbow_pitch_joint".into(),
                position: 0.5,
                velocity: -0.1,
                effort: 0.2,
                temperature_c: 41.0,
                health: vec![HealthFlag::Derated],
                commanded: 0.52,
            }],
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":10,"stamp_us":1765000000000000},"joints":[{"name":"R_elbow_pitch_joint","position":0.5,"velocity":-0.1,"effort":0.2,"temperature_c":41.0,"health":["derated"],"commanded":0.52}]}"#
        ]],
    );
}

#[test]
fn golden_fingertip_pressure() {
    let pad = PressurePad {
        grams: 120.5,
        raw: 310,
    };
    let zero = PressurePad { grams: 0.0, raw: 0 };
    check(
        &FingertipPressure {
            header: header(11),
            left: [zero; 5],
            right: [pad, zero, zero, zero, zero],
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":11,"stamp_us":1765000000000000},"left":[{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0}],"right":[{"grams":120.5,"raw":310},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0}]}"#
        ]],
    );
}

#[test]
fn golden_ik_status() {
    check(
        &IkStatus {
            header: header(12),
            left: ik_arm(),
            right: ik_arm(),
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":12,"stamp_us":1765000000000000},"left":{"stage":2,"position_error_m":1e-6,"orientation_error_rad":2e-6,"solve_time_us":8.5,"limited":false,"clamped":false,"active":true},"right":{"stage":2,"position_error_m":1e-6,"orientation_error_rad":2e-6,"solve_time_us":8.5,"limited":false,"clamped":false,"active":true}}"#
        ]],
    );
}

#[test]
fn golden_ik_status_with_a_tracked_elbow() {
    check(
        &IkStatus {
            header: header(12),
            left: ik_arm(),
            right: IkArmStatus {
                elbow_tracked: true,
                ..ik_arm()
            },
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":12,"stamp_us":1765000000000000},"left":{"stage":2,"position_error_m":1e-6,"orientation_error_rad":2e-6,"solve_time_us":8.5,"limited":false,"clamped":false,"active":true},"right":{"stage":2,"position_error_m":1e-6,"orientation_error_rad":2e-6,"solve_time_us":8.5,"limited":false,"clamped":false,"active":true,"elbow_tracked":true}}"#
        ]],
    );
}

#[test]
fn golden_base_state() {
    check(
        &BaseState {
            header: header(13),
            x_m: 1.0,
            y_m: -0.5,
            theta_rad: 0.25,
            linear_mps: 0.3,
            angular_radps: 0.1,
            mode: BaseMode::Driving,
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":13,"stamp_us":1765000000000000},"x_m":1.0,"y_m":-0.5,"theta_rad":0.25,"linear_mps":0.3,"angular_radps":0.1,"mode":"driving"}"#
        ]],
    );
}

#[test]
fn golden_base_command() {
    check(
        &BaseCommand {
            header: header(14),
            linear_mps: 0.3,
            angular_radps: -0.2,
            enabled: true,
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":14,"stamp_us":1765000000000000},"linear_mps":0.3,"angular_radps":-0.2,"enabled":true}"#
        ]],
    );
}

#[test]
fn golden_status() {
    check(
        &status(),
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":9,"stamp_us":1765000000000000},"robot_id":"asha-1","mode":"teleop","pilot":"station-1","watchdogs":[{"stream":"trackers","state":"fresh","age_ms":4.0,"accepted":1200,"rejected":2,"not_pilot":5,"rate_hz":120.0}],"faults":[{"code":"overheat","source":"R_elbow_pitch_joint","message":"71 C, derated to 50% speed"}],"buses":[{"name":"right_arm","transactions":1000,"timeouts":3,"checksum_errors":1,"retries":4,"cycle_hz":200.0}],"latency":[{"stage":"ik","p50_us":9.0,"p99_us":30.0,"max_us":80.0}],"echoes":[{"client_id":"station-1","client_seq":7,"client_stamp_us":1765000000000000,"robot_rx_us":1765000000000150}],"recording":false}"#
        ]],
    );
}

#[test]
fn golden_event() {
    check(
        &Event {
            header: header(15),
            level: EventLevel::Warn,
            source: "safety".into(),
            message: "trackers stale: holding".into(),
            code: None,
            fields: BTreeMap::new(),
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":15,"stamp_us":1765000000000000},"level":"warn","source":"safety","message":"trackers stale: holding"}"#
        ]],
    );
}

#[test]
fn golden_command_reply() {
    check(
        &CommandReply {
            header: header(16),
            client_id: "station-1".into(),
            request_id: 3,
            outcome: CommandOutcome::Rejected {
                code: "not_pilot".into(),
                reason: "station-2 holds control".into(),
            },
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":16,"stamp_us":1765000000000000},"client_id":"station-1","request_id":3,"outcome":{"status":"rejected","code":"not_pilot","reason":"station-2 holds control"}}"#
        ]],
    );
}

#[test]
fn decode_rejects_unknown_major_version() {
    let json = String::from_utf8(encode(&tracker_frame()).unwrap())
        .unwrap()
        .replace(r#""major":1"#, r#""major":2"#);
    assert!(matches!(
        decode_err::<TrackerFrame>(&json),
        DecodeError::UnsupportedVersion {
            got: ProtocolVersion { major: 2, minor }
        } if minor == VERSION.minor
    ));
}

#[test]
fn decode_reports_version_before_shape() {
    let json = r#"{"header":{"version":{"major":2,"minor":0},"seq":1,"stamp_us":1},"totally":"different"}"#;
    assert!(matches!(
        decode_err::<TrackerFrame>(json),
        DecodeError::UnsupportedVersion { .. }
    ));
}

#[test]
fn decode_accepts_newer_minor_version_with_unknown_fields() {
    let json = String::from_utf8(encode(&tracker_frame()).unwrap())
        .unwrap()
        .replace(&format!(r#""minor":{}"#, VERSION.minor), r#""minor":7"#)
        .replacen('{', r#"{"future_field":[1,2],"#, 1);
    let frame: TrackerFrame = decode(json.as_bytes()).expect("minor versions are compatible");
    assert_eq!(frame.header.version.minor, 7);
}

#[test]
fn decode_rejects_oversized_payload() {
    let json = vec![b' '; PedalFrame::MAX_BYTES + 1];
    assert!(matches!(
        decode::<PedalFrame>(&json),
        Err(DecodeError::Oversized { .. })
    ));
}

#[test]
fn decode_rejects_non_unit_quaternion() {
    let json = String::from_utf8(encode(&tracker_frame()).unwrap())
        .unwrap()
        .replacen("[0.0,0.0,0.0,1.0]", "[0.0,0.0,0.0,1.1]", 1);
    let error = decode_err::<TrackerFrame>(&json);
    assert!(
        matches!(
            error,
            DecodeError::Invalid {
                source: ValidationError::NonUnitQuaternion {
                    field: "chest.orientation",
                    ..
                },
                ..
            }
        ),
        "{error}"
    );
}

#[test]
fn decode_rejects_overflowing_number() {
    let json = String::from_utf8(encode(&tracker_frame()).unwrap())
        .unwrap()
        .replacen("1.3", "1e999", 1);
    assert!(matches!(
        decode_err::<TrackerFrame>(&json),
        DecodeError::Malformed { .. }
    ));
}

#[test]
fn decode_rejects_far_position() {
    let json = String::from_utf8(encode(&tracker_frame()).unwrap())
        .unwrap()
        .replacen("1.3", "1000.0", 1);
    assert!(matches!(
        decode_err::<TrackerFrame>(&json),
        DecodeError::Invalid {
            source: ValidationError::OutOfRange {
                field: "chest.position",
                ..
            },
            ..
        }
    ));
}

#[test]
fn decode_rejects_absurd_timestamp() {
    let json = String::from_utf8(encode(&tracker_frame()).unwrap())
        .unwrap()
        .replace("1765000000000000", "5");
    assert!(matches!(
        decode_err::<TrackerFrame>(&json),
        DecodeError::Invalid {
            source: ValidationError::AbsurdTimestamp { stamp_us: 5 },
            ..
        }
    ));
}

#[test]
fn decode_rejects_flex_out_of_range() {
    let mut frame = GloveFrame {
        header: header(3),
        left: hand(0.0),
        right: hand(0.5),
    };
    let json = String::from_utf8(encode(&frame).unwrap())
        .unwrap()
        .replace("0.5,", "1.5,");
    assert!(matches!(
        decode_err::<GloveFrame>(&json),
        DecodeError::Invalid { .. }
    ));
    frame.right.index = f64::NAN;
    assert!(matches!(encode(&frame), Err(EncodeError::Invalid { .. })));
}

#[test]
fn decode_keeps_an_unknown_face_channel_as_unknown_and_the_known_ones() {
    let json = format!(
        r#"{{"header":{{"version":{{"major":1,"minor":2}},"seq":1,"stamp_us":{STAMP}}},"weights":{{"nose_wiggle":0.5,"jaw_open":0.25}}}}"#
    );
    let frame = decode::<FaceFrame>(json.as_bytes()).expect("unknown channels are tolerated");
    assert_eq!(frame.weights.get(&FaceChannel::JawOpen), Some(&0.25));
    assert_eq!(frame.weights.get(&FaceChannel::Unknown), Some(&0.5));
}

#[test]
fn decode_still_rejects_an_unknown_face_channel_out_of_every_range() {
    let json = format!(
        r#"{{"header":{{"version":{{"major":1,"minor":2}},"seq":1,"stamp_us":{STAMP}}},"weights":{{"nose_wiggle":5.0}}}}"#
    );
    assert!(matches!(
        decode_err::<FaceFrame>(&json),
        DecodeError::Invalid { .. }
    ));
}

fn future(body: &str) -> String {
    format!(
        r#"{{"header":{{"version":{{"major":1,"minor":9}},"seq":1,"stamp_us":{STAMP}}},{body}}}"#
    )
}

#[test]
fn unknown_enumeration_values_decode_to_unknown() {
    let request = |command: &str| {
        decode::<CommandRequest>(
            future(&format!(
                r#""client_id":"s-1","request_id":4,"command":{command}"#
            ))
            .as_bytes(),
        )
        .expect("an unknown command type still decodes")
        .command
    };
    assert_eq!(request(r#"{"type":"dance","tempo":3}"#), Command::Unknown);
    assert_eq!(
        request(r#"{"type":"set_mode","mode":"dance"}"#),
        Command::SetMode {
            mode: RequestedMode::Unknown
        }
    );
    let hello = decode::<OperatorHello>(
        future(r#""client_id":"s-1","role":"director","software":"x""#).as_bytes(),
    )
    .unwrap();
    assert_eq!(hello.role, Role::Unknown);
    let state = decode::<JointState>(
        future(r#""joints":[{"name":"j","position":0.0,"velocity":0.0,"effort":0.0,"temperature_c":20.0,"health":["humid","derated"],"commanded":0.0}]"#).as_bytes(),
    )
    .unwrap();
    assert_eq!(
        state.joints[0].health,
        vec![HealthFlag::Unknown, HealthFlag::Derated]
    );
    let base = decode::<BaseState>(
        future(r#""x_m":0.0,"y_m":0.0,"theta_rad":0.0,"linear_mps":0.0,"angular_radps":0.0,"mode":"drifting""#).as_bytes(),
    )
    .unwrap();
    assert_eq!(base.mode, BaseMode::Unknown);
    let event = decode::<Event>(future(r#""level":"fatal","source":"s","message":"m""#).as_bytes())
        .unwrap();
    assert_eq!(event.level, EventLevel::Unknown);
    let reply = decode::<CommandReply>(
        future(r#""client_id":"s-1","request_id":4,"outcome":{"status":"deferred","until":3}"#)
            .as_bytes(),
    )
    .unwrap();
    assert_eq!(reply.outcome, CommandOutcome::Unknown);
    let status = String::from_utf8(encode(&status()).unwrap())
        .unwrap()
        .replace(r#""mode":"teleop""#, r#""mode":"dancing""#)
        .replace(r#""state":"fresh""#, r#""state":"frozen""#);
    let status = decode::<Status>(status.as_bytes()).unwrap();
    assert_eq!(status.mode, RobotMode::Unknown);
    assert_eq!(status.watchdogs[0].state, WatchdogState::Unknown);
}

#[test]
fn encode_refuses_unknown_values() {
    let mut reply = CommandReply {
        header: header(1),
        client_id: "s-1".into(),
        request_id: 1,
        outcome: CommandOutcome::Unknown,
    };
    assert!(matches!(encode(&reply), Err(EncodeError::Serialize { .. })));
    reply.outcome = CommandOutcome::Accepted;
    assert!(encode(&reply).is_ok());
    let request = CommandRequest {
        header: header(1),
        client_id: "s-1".into(),
        request_id: 1,
        command: Command::SetMode {
            mode: RequestedMode::Unknown,
        },
    };
    assert!(encode(&request).is_err());
    let face = FaceFrame {
        header: header(1),
        weights: [(FaceChannel::Unknown, 0.5)].into_iter().collect(),
    };
    assert!(encode(&face).is_err());
}

#[test]
fn peek_request_reads_who_asked_across_major_versions() {
    let json = r#"{"header":{"version":{"major":2,"minor":0},"seq":1,"stamp_us":1},"client_id":"station-9","request_id":77,"command":{"kind":"new-shape"}}"#;
    assert_eq!(
        peek_request(json.as_bytes()),
        Some(RequestIdentity {
            version: ProtocolVersion { major: 2, minor: 0 },
            client_id: "station-9".into(),
            request_id: 77,
        })
    );
    assert!(matches!(
        decode_err::<CommandRequest>(json),
        DecodeError::UnsupportedVersion { .. }
    ));
    let bad_id = json.replace("station-9", "a/b");
    assert_eq!(peek_request(bad_id.as_bytes()), None);
    assert_eq!(peek_request(b"garbage"), None);
}

#[test]
fn golden_event_with_code_and_fields() {
    check(
        &Event {
            header: header(18),
            level: EventLevel::Info,
            source: "safety".into(),
            message: "mode teleop -> hold".into(),
            code: Some("mode_changed".into()),
            fields: [("from", "teleop"), ("to", "hold")]
                .into_iter()
                .map(|(name, value)| (name.to_owned(), value.to_owned()))
                .collect(),
        },
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":18,"stamp_us":1765000000000000},"level":"info","source":"safety","message":"mode teleop -> hold","code":"mode_changed","fields":{"from":"teleop","to":"hold"}}"#
        ]],
    );
}

#[test]
fn decode_rejects_bad_client_id() {
    let json = String::from_utf8(
        encode(&Heartbeat {
            header: header(1),
            client_id: "ok".into(),
        })
        .unwrap(),
    )
    .unwrap()
    .replace(r#""ok""#, r#""a/b*""#);
    assert!(matches!(
        decode_err::<Heartbeat>(&json),
        DecodeError::Invalid {
            source: ValidationError::BadIdentifier { field: "client_id" },
            ..
        }
    ));
}

#[test]
fn decode_rejects_missing_field() {
    assert!(matches!(
        decode_err::<PedalFrame>(r#"{"header":{}}"#),
        DecodeError::Malformed { .. }
    ));
}

#[test]
fn encode_rejects_too_many_joints() {
    let sample = JointSample {
        name: "j".into(),
        position: 0.0,
        velocity: 0.0,
        effort: 0.0,
        temperature_c: 20.0,
        health: vec![],
        commanded: 0.0,
    };
    let state = JointState {
        header: header(1),
        joints: vec![sample; MAX_JOINTS + 1],
    };
    assert!(matches!(encode(&state), Err(EncodeError::Invalid { .. })));
}

fn finite() -> impl Strategy<Value = f64> {
    -1.0e3..1.0e3
}

prop_compose! {
    fn arb_tracker()(position in [-5.0..5.0f64, -5.0..5.0, -5.0..5.0],
                     q in [-1.0..1.0f64, -1.0..1.0, -1.0..1.0, 0.1..1.0], valid: bool) -> TrackerPose {
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        TrackerPose { position, orientation: [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm], valid }
    }
}

prop_compose! {
    fn arb_hand()(v in [0.0..=1.0f64, 0.0..=1.0, 0.0..=1.0, 0.0..=1.0, 0.0..=1.0, 0.0..=1.0, 0.0..=1.0],
                  valid: bool) -> HandFlex {
        HandFlex { thumb: v[0], index: v[1], middle: v[2], ring: v[3], pinky: v[4], thumb_roll: v[5], spread: v[6], valid }
    }
}

fn arb_stamp() -> impl Strategy<Value = u64> {
    crate::validate::MIN_STAMP_US..=crate::validate::MAX_STAMP_US
}

proptest! {
    #[test]
    fn tracker_frames_round_trip(seq: u64, stamp_us in arb_stamp(), chest in arb_tracker(),
                                 left in arb_tracker(), right in arb_tracker(),
                                 left_elbow in proptest::option::of(arb_tracker()),
                                 right_elbow in proptest::option::of(arb_tracker())) {
        let frame = TrackerFrame { header: Header::new(seq, stamp_us), chest, left_wrist: left, right_wrist: right, left_elbow, right_elbow };
        let back: TrackerFrame = decode(&encode(&frame).unwrap()).unwrap();
        prop_assert_eq!(back, frame);
    }

    #[test]
    fn glove_frames_round_trip(seq: u64, stamp_us in arb_stamp(), left in arb_hand(), right in arb_hand()) {
        let frame = GloveFrame { header: Header::new(seq, stamp_us), left, right };
        let back: GloveFrame = decode(&encode(&frame).unwrap()).unwrap();
        prop_assert_eq!(back, frame);
    }

    #[test]
    fn pedal_frames_round_trip(seq: u64, stamp_us in arb_stamp(), axes in [0.0..=1.0f64, 0.0..=1.0, 0.0..=1.0],
                               deadman: bool, buttons: u32) {
        let frame = PedalFrame { header: Header::new(seq, stamp_us), axes, deadman, buttons };
        let back: PedalFrame = decode(&encode(&frame).unwrap()).unwrap();
        prop_assert_eq!(back, frame);
    }

    #[test]
    fn joint_states_round_trip(positions in proptest::collection::vec(finite(), 0..40), stamp_us in arb_stamp()) {
        let joints = positions.iter().map(|position| JointSample {
            name: "joint".into(), position: *position, velocity: -position, effort: 0.5,
            temperature_c: 30.0, health: vec![HealthFlag::Stale], commanded: *position,
        }).collect();
        let state = JointState { header: Header::new(1, stamp_us), joints };
        let back: JointState = decode(&encode(&state).unwrap()).unwrap();
        prop_assert_eq!(back, state);
    }

    #[test]
    fn pedal_axes_out_of_range_are_rejected(bad in prop_oneof![-1e6..-1e-9f64, 1.0 + 1e-9..1e6]) {
        let frame = PedalFrame { header: header(1), axes: [0.0, bad, 0.0], deadman: false, buttons: 0 };
        prop_assert!(encode(&frame).is_err());
        let json = String::from_utf8(encode(&PedalFrame { axes: [0.0; 3], ..frame }).unwrap()).unwrap()
            .replacen("0.0,0.0,0.0", &format!("0.0,{bad:?},0.0"), 1);
        let rejected = matches!(decode::<PedalFrame>(json.as_bytes()), Err(DecodeError::Invalid { .. }));
        prop_assert!(rejected);
    }

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = decode::<TrackerFrame>(&bytes);
        let _ = decode::<GloveFrame>(&bytes);
        let _ = decode::<FaceFrame>(&bytes);
        let _ = decode::<CommandRequest>(&bytes);
        let _ = decode::<Status>(&bytes);
        let _ = decode::<Calibration>(&bytes);
    }

    #[test]
    fn mutated_golden_bytes_never_panic(flips in proptest::collection::vec((0usize..400, any::<u8>()), 1..8)) {
        let mut bytes = encode(&tracker_frame()).unwrap();
        for (at, value) in flips {
            let len = bytes.len();
            bytes[at % len] = value;
        }
        let _ = decode::<TrackerFrame>(&bytes);
    }
}

/// The golden vectors of protocol 1.0, byte for byte: a 1.1 receiver still reads every one.
#[test]
fn protocol_1_0_golden_vectors_still_decode() {
    fn reads<M: Message>(json: &str) {
        if let Err(error) = decode::<M>(json.as_bytes()) {
            panic!("1.0 vector rejected: {error}: {json}");
        }
    }
    reads::<TrackerFrame>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":1,"stamp_us":1765000000000000},"chest":{"position":[0.0,0.0,1.3],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"left_wrist":{"position":[0.3,0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true},"right_wrist":{"position":[0.3,-0.25,1.0],"orientation":[0.0,0.0,0.0,1.0],"valid":true}}"#,
    );
    reads::<HmdPose>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":2,"stamp_us":1765000000000000},"pose":{"position":[0.0,0.0,1.6],"orientation":[0.0,0.0,0.0,1.0]},"valid":true}"#,
    );
    reads::<GloveFrame>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":3,"stamp_us":1765000000000000},"left":{"thumb":0.0,"index":0.0,"middle":0.0,"ring":0.0,"pinky":0.0,"thumb_roll":0.5,"spread":0.25,"valid":true},"right":{"thumb":0.75,"index":0.75,"middle":0.75,"ring":0.75,"pinky":0.75,"thumb_roll":0.5,"spread":0.25,"valid":true}}"#,
    );
    reads::<PedalFrame>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":5,"stamp_us":1765000000000000},"axes":[0.5,0.0,0.25],"deadman":true,"buttons":5}"#,
    );
    reads::<FaceFrame>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":6,"stamp_us":1765000000000000},"weights":{"jaw_open":0.4,"blink_left":1.0,"gaze_yaw":-0.2}}"#,
    );
    reads::<OperatorHello>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":0,"stamp_us":1765000000000000},"client_id":"station-1","role":"pilot","software":"asha-operator 0.0.0"}"#,
    );
    reads::<Heartbeat>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":7,"stamp_us":1765000000000000},"client_id":"station-1"}"#,
    );
    reads::<Calibration>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":4,"stamp_us":1765000000000000},"client_id":"station-1","left_arm_length_m":0.55,"right_arm_length_m":0.56,"left_shoulder_in_chest":[0.0,0.18,0.1],"right_shoulder_in_chest":[0.0,-0.18,0.1],"left_tracker_to_wrist":{"position":[0.0,0.0,-0.03],"orientation":[0.0,0.0,0.0,1.0]},"right_tracker_to_wrist":{"position":[0.0,0.0,-0.03],"orientation":[0.0,0.0,0.0,1.0]},"chest_neutral":[0.0,0.0,0.0,1.0],"left_wrist_neutral":[0.0,0.0,0.0,1.0],"right_wrist_neutral":[0.0,0.0,0.0,1.0]}"#,
    );
    reads::<JointState>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":10,"stamp_us":1765000000000000},"joints":[{"name":"R_elbow_pitch_joint","position":0.5,"velocity":-0.1,"effort":0.2,"temperature_c":41.0,"health":["derated"],"commanded":0.52}]}"#,
    );
    reads::<FingertipPressure>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":11,"stamp_us":1765000000000000},"left":[{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0}],"right":[{"grams":120.5,"raw":310},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0},{"grams":0.0,"raw":0}]}"#,
    );
    reads::<IkStatus>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":12,"stamp_us":1765000000000000},"left":{"stage":2,"position_error_m":1e-6,"orientation_error_rad":2e-6,"solve_time_us":8.5,"limited":false,"clamped":false,"active":true},"right":{"stage":2,"position_error_m":1e-6,"orientation_error_rad":2e-6,"solve_time_us":8.5,"limited":false,"clamped":false,"active":true}}"#,
    );
    reads::<BaseState>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":13,"stamp_us":1765000000000000},"x_m":1.0,"y_m":-0.5,"theta_rad":0.25,"linear_mps":0.3,"angular_radps":0.1,"mode":"driving"}"#,
    );
    reads::<BaseCommand>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":14,"stamp_us":1765000000000000},"linear_mps":0.3,"angular_radps":-0.2,"enabled":true}"#,
    );
    reads::<Status>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":9,"stamp_us":1765000000000000},"robot_id":"asha-1","mode":"teleop","pilot":"station-1","watchdogs":[{"stream":"trackers","state":"fresh","age_ms":4.0,"accepted":1200,"rejected":2,"rate_hz":120.0}],"faults":[{"code":"overheat","source":"R_elbow_pitch_joint","message":"71 C, derated to 50% speed"}],"buses":[{"name":"right_arm","transactions":1000,"timeouts":3,"checksum_errors":1,"retries":4,"cycle_hz":200.0}],"latency":[{"stage":"ik","p50_us":9.0,"p99_us":30.0,"max_us":80.0}],"echoes":[{"client_id":"station-1","client_seq":7,"client_stamp_us":1765000000000000,"robot_rx_us":1765000000000150}],"recording":false}"#,
    );
    reads::<Event>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":15,"stamp_us":1765000000000000},"level":"warn","source":"safety","message":"trackers stale: holding"}"#,
    );
    reads::<CommandReply>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":16,"stamp_us":1765000000000000},"client_id":"station-1","request_id":3,"outcome":{"status":"rejected","code":"not_pilot","reason":"station-2 holds control"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":0,"stamp_us":1765000000000000},"client_id":"station-1","request_id":0,"command":{"type":"e_stop"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":1,"stamp_us":1765000000000000},"client_id":"station-1","request_id":1,"command":{"type":"release"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":2,"stamp_us":1765000000000000},"client_id":"station-1","request_id":2,"command":{"type":"torque_on"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":3,"stamp_us":1765000000000000},"client_id":"station-1","request_id":3,"command":{"type":"torque_off"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":4,"stamp_us":1765000000000000},"client_id":"station-1","request_id":4,"command":{"type":"set_mode","mode":"park"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":5,"stamp_us":1765000000000000},"client_id":"station-1","request_id":5,"command":{"type":"calibrate"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":6,"stamp_us":1765000000000000},"client_id":"station-1","request_id":6,"command":{"type":"start_recording","name":"session-1"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":7,"stamp_us":1765000000000000},"client_id":"station-1","request_id":7,"command":{"type":"stop_recording"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":8,"stamp_us":1765000000000000},"client_id":"station-1","request_id":8,"command":{"type":"take_control"}}"#,
    );
    reads::<CommandRequest>(
        r#"{"header":{"version":{"major":1,"minor":0},"seq":9,"stamp_us":1765000000000000},"client_id":"station-1","request_id":9,"command":{"type":"release_control"}}"#,
    );
}

fn grasp_detections() -> GraspDetections {
    let pose = |frame: &str| Grasp3d {
        frame: frame.into(),
        position_m: [0.01, 0.05, 0.6],
        closing_axis: [1.0, 0.0, 0.0],
        approach_axis: [0.0, 0.0, 1.0],
        opening_m: 0.06,
    };
    GraspDetections {
        header: header(17),
        camera: "head".into(),
        frame_stamp_us: STAMP - 40_000,
        frame_seq: 9,
        image: ImageSize {
            width: 320,
            height: 240,
        },
        grasps: vec![GraspDetection {
            corners: [
                [140.0, 110.0],
                [180.0, 110.0],
                [180.0, 130.0],
                [140.0, 130.0],
            ],
            center: [160.0, 120.0],
            angle_rad: 0.0,
            width_px: 20.0,
            length_px: 40.0,
            quality: 0.9,
            grasp_3d: Some(pose("camera")),
            grasp_robot: Some(pose("base_link")),
        }],
        detector: GraspDetectorInfo {
            weights: "ggrcnn-small-synth.safetensors".into(),
            inference_ms: 21.5,
        },
    }
}

#[test]
fn golden_grasp_detections() {
    check(
        &grasp_detections(),
        expect![[
            r#"{"header":{"version":{"major":1,"minor":2},"seq":17,"stamp_us":1765000000000000},"camera":"head","frame_stamp_us":1764999999960000,"frame_seq":9,"image":{"width":320,"height":240},"grasps":[{"corners":[[140.0,110.0],[180.0,110.0],[180.0,130.0],[140.0,130.0]],"center":[160.0,120.0],"angle_rad":0.0,"width_px":20.0,"length_px":40.0,"quality":0.9,"grasp_3d":{"frame":"camera","position_m":[0.01,0.05,0.6],"closing_axis":[1.0,0.0,0.0],"approach_axis":[0.0,0.0,1.0],"opening_m":0.06},"grasp_robot":{"frame":"base_link","position_m":[0.01,0.05,0.6],"closing_axis":[1.0,0.0,0.0],"approach_axis":[0.0,0.0,1.0],"opening_m":0.06}}],"detector":{"weights":"ggrcnn-small-synth.safetensors","inference_ms":21.5}}"#
        ]],
    );
}

#[test]
fn grasp_detections_out_of_range_are_refused_by_the_encoder_and_the_decoder() {
    let good = grasp_detections();
    let json = String::from_utf8(encode(&good).unwrap()).unwrap();
    let mut bad_quality = good.clone();
    bad_quality.grasps[0].quality = f64::NAN;
    let mut bad_axis = good.clone();
    bad_axis.grasps[0].grasp_3d.as_mut().unwrap().closing_axis = [2.0, 0.0, 0.0];
    let mut too_many = good.clone();
    too_many.grasps = vec![good.grasps[0].clone(); MAX_GRASPS + 1];
    let mut bad_camera = good.clone();
    bad_camera.camera = "head cam".into();
    let mut no_image = good.clone();
    no_image.image.width = 0;
    for bad in [bad_quality, bad_axis, too_many, bad_camera, no_image] {
        assert!(
            matches!(encode(&bad), Err(EncodeError::Invalid { .. })),
            "{bad:?}"
        );
    }
    let far = json.replace(
        "\"position_m\":[0.01,0.05,0.6]",
        "\"position_m\":[0.01,0.05,600.0]",
    );
    assert_ne!(far, json);
    assert!(matches!(
        decode_err::<GraspDetections>(&far),
        DecodeError::Invalid { .. }
    ));
    let missing_depth = json.replacen("\"grasp_3d\":{", "\"grasp_3d\":null,\"x\":{", 1);
    let back: GraspDetections = decode(missing_depth.as_bytes()).unwrap();
    assert_eq!(back.grasps[0].grasp_3d, None);
}

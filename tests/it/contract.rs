//! Issue 12 ("[contract]"): the robot does what docs/protocol.md and docs/safety.md say, checked
//! end to end against `asha-server demo --no-operator` by a client written from the documents.

use std::time::{Duration, Instant};

use asha_protocol::Stream;
use asha_protocol::key::Query;
use asha_protocol::operator_to_robot::{Command, Heartbeat, PedalFrame, RequestedMode};
use asha_protocol::robot_to_operator::{
    BaseCommand, CommandOutcome, CommandReply, Event, IkStatus, JointState, RobotMode, Status,
};
use asha_tests::{Client, TrackerStreamer};
use zenoh::Wait as _;

use crate::runtime::{commanded, pilot, right_arm, wrist_for};

const WAIT: Duration = Duration::from_secs(20);

fn code_of(reply: &CommandReply) -> &str {
    match &reply.outcome {
        CommandOutcome::Rejected { code, .. } => code,
        CommandOutcome::Accepted => "accepted",
        _ => "unknown",
    }
}

fn max_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// Item 1: `set_mode hold` is answered by the control thread and really holds against a moved
/// target; `set_mode teleop` resumes with a soft start.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn set_mode_hold_holds_against_a_moved_target_until_teleop() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(120);
    let mut client = pilot(&endpoint, "e2e-holder").await;
    let statuses = client.subscribe::<Status>().await.unwrap();
    let joints = client.subscribe::<JointState>().await.unwrap();
    let arm = right_arm();
    let (near, _) = wrist_for(&arm, &[0.4, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let (far, _) = wrist_for(&arm, &[1.0, 0.3, 0.2, 1.4, 0.0, 0.0, 0.0]);
    let streamer = TrackerStreamer::start(&client);
    streamer.set(Some(near));
    let teleop = statuses.wait_for(WAIT, |status| status.mode == RobotMode::Teleop);
    assert!(teleop.is_some(), "no teleop");

    let reply = client
        .command(Command::SetMode {
            mode: RequestedMode::Hold,
        })
        .await
        .unwrap();
    assert_eq!(code_of(&reply), "accepted", "{reply:?}");
    let hold = statuses.wait_for(Duration::from_secs(2), |status| {
        status.mode == RobotMode::Hold
    });
    assert!(hold.is_some(), "set_mode hold did not hold");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let held = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    streamer.set(Some(far));
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let still = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    assert!(
        max_difference(&held, &still) < 0.01,
        "the held arm followed the moved target: {held:?} -> {still:?}"
    );
    assert_eq!(statuses.latest(WAIT).unwrap().mode, RobotMode::Hold);

    let reply = client
        .command(Command::SetMode {
            mode: RequestedMode::Teleop,
        })
        .await
        .unwrap();
    assert_eq!(code_of(&reply), "accepted", "{reply:?}");
    let resumed = statuses.wait_for(Duration::from_secs(2), |status| {
        matches!(status.mode, RobotMode::SoftStart | RobotMode::Teleop)
    });
    assert!(resumed.is_some(), "set_mode teleop did not resume");
    tokio::time::sleep(Duration::from_secs(2)).await;
    let moving = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    assert!(
        max_difference(&still, &moving) > 0.1,
        "the arm does not follow after teleop: {still:?} -> {moving:?}"
    );
}

/// Item 2: while the e-stop is latched, `torque_on` and `set_mode teleop` are refused with
/// `estop_latched`, and the latch holds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn motion_commands_are_refused_estop_latched_while_the_estop_is_latched() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(60);
    let mut client = pilot(&endpoint, "e2e-latch").await;
    let statuses = client.subscribe::<Status>().await.unwrap();
    let reply = client.command(Command::EStop).await.unwrap();
    assert_eq!(code_of(&reply), "accepted");
    let reply = client.command(Command::TorqueOn).await.unwrap();
    assert_eq!(code_of(&reply), "estop_latched", "{reply:?}");
    let reply = client
        .command(Command::SetMode {
            mode: RequestedMode::Teleop,
        })
        .await
        .unwrap();
    assert_eq!(code_of(&reply), "estop_latched", "{reply:?}");
    let status = statuses.wait_for(WAIT, |status| status.mode == RobotMode::EStop);
    assert!(status.is_some(), "the e-stop did not latch");
    // torque_off is always allowed; release lifts the latch, then torque_on is accepted.
    assert_eq!(
        code_of(&client.command(Command::TorqueOff).await.unwrap()),
        "accepted"
    );
    assert_eq!(
        code_of(&client.command(Command::Release).await.unwrap()),
        "accepted"
    );
    assert_eq!(
        code_of(&client.command(Command::TorqueOn).await.unwrap()),
        "accepted"
    );
}

fn major_2_request(request_id: u64) -> Vec<u8> {
    format!(
        r#"{{"header":{{"version":{{"major":2,"minor":0}},"seq":1,"stamp_us":1765000000000000}},"client_id":"e2e-future","request_id":{request_id},"command":{{"type":"e_stop"}}}}"#
    )
    .into_bytes()
}

/// Item 3: a major-2 request with a readable `client_id` and `request_id` is answered
/// `version_mismatch` on `query/command` and on `operator/command`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn major_2_requests_are_answered_version_mismatch_on_both_paths() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(60);
    let client = pilot(&endpoint, "e2e-future").await;
    let bytes = client
        .query_raw(Query::Command, major_2_request(41))
        .await
        .unwrap()
        .expect("a reply, not a Zenoh error");
    let reply: CommandReply = asha_protocol::decode(&bytes).unwrap();
    assert_eq!(
        (reply.client_id.as_str(), reply.request_id),
        ("e2e-future", 41)
    );
    assert_eq!(code_of(&reply), "version_mismatch");

    let replies = client.subscribe::<CommandReply>().await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    client
        .session
        .put(client.keys.stream(Stream::Command), major_2_request(42))
        .wait()
        .unwrap();
    let reply = replies
        .wait_for(Duration::from_secs(5), |reply| reply.request_id == 42)
        .expect("a reply on robot/command_reply");
    assert_eq!(code_of(&reply), "version_mismatch");
    // Garbage still gets a Zenoh error reply on the query path.
    let error = client
        .query_raw(Query::Command, b"garbage".to_vec())
        .await
        .unwrap();
    assert!(error.is_err(), "{error:?}");
}

fn rate_hz<M>(subscription: &asha_tests::Subscription<M>, window: Duration) -> f64 {
    subscription.latest(WAIT).expect("a first sample");
    let start = Instant::now();
    let mut count = 0u32;
    while start.elapsed() < window {
        if subscription.wait_for(window, |_| true).is_some() {
            count += 1;
        }
    }
    f64::from(count) / start.elapsed().as_secs_f64()
}

/// Item 4: `robot/ik` and `robot/base_cmd` are published at 100 Hz (§3.2, §14).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ik_and_base_cmd_are_published_at_100_hz() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(60);
    let client = Client::connect(&endpoint, "e2e-rates").await.unwrap();
    let ik = client.subscribe::<IkStatus>().await.unwrap();
    let ik_hz = rate_hz(&ik, Duration::from_secs(3));
    drop(ik);
    let base_cmd = client.subscribe::<BaseCommand>().await.unwrap();
    let base_cmd_hz = rate_hz(&base_cmd, Duration::from_secs(3));
    eprintln!("measured robot/ik {ik_hz:.1} Hz, robot/base_cmd {base_cmd_hz:.1} Hz");
    assert!((85.0..=115.0).contains(&ik_hz), "robot/ik at {ik_hz} Hz");
    assert!(
        (85.0..=115.0).contains(&base_cmd_hz),
        "robot/base_cmd at {base_cmd_hz} Hz"
    );
}

/// Items 5 and 8: every joint of `joint_state` is a joint of `config/open_arms.urdf` (§7.1), and
/// `query/config` shows the pedal mapping safety.md §6 documents.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn joint_names_are_urdf_joints_and_query_config_shows_the_pedal_mapping() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(60);
    let client = Client::connect(&endpoint, "e2e-describe").await.unwrap();
    let joints = client.subscribe::<JointState>().await.unwrap();
    let state = joints.latest(WAIT).expect("joint state");
    let urdf = include_str!("../../config/open_arms.urdf");
    let missing: Vec<&str> = state
        .joints
        .iter()
        .map(|joint| joint.name.as_str())
        .filter(|name| !urdf.contains(&format!("<joint name=\"{name}\"")))
        .collect();
    assert!(
        missing.is_empty(),
        "joints not in the URDF: {missing:?} (of {})",
        state.joints.len()
    );
    assert!(
        state
            .joints
            .iter()
            .any(|joint| joint.name == "eyes_pitch_joint")
    );

    let bytes = client
        .query_raw(Query::Config, Vec::new())
        .await
        .unwrap()
        .unwrap();
    let config: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    let axes = &config["base"]["pedal_axes"];
    let axis = |index: usize, key: &str| axes[index][key].as_f64().unwrap();
    // safety.md §6: axis 2 forward 0.5 m/s, axis 1 reverse -0.25 m/s, axis 0 turn 0.8 rad/s,
    // deadband 0.05 each.
    assert_eq!(axis(2, "linear_m_s"), 0.5, "{axes}");
    assert_eq!(axis(1, "linear_m_s"), -0.25, "{axes}");
    assert_eq!(axis(0, "angular_rad_s"), 0.8, "{axes}");
    for index in 0..3 {
        assert_eq!(axis(index, "deadband"), 0.05, "{axes}");
    }
    assert_eq!(config["telemetry"]["ik_hz"].as_f64(), Some(100.0));
    assert_eq!(config["telemetry"]["base_command_hz"].as_f64(), Some(100.0));
}

/// Items 6 and 10: `take_control` without a liveliness token is `not_alive`; `status.watchdogs`
/// lists heartbeat, command and audio, and not-pilot drops are counted in `not_pilot`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn watchdogs_count_not_pilot_drops_and_a_client_without_token_cannot_pilot() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(60);
    let mut ghost = Client::connect(&endpoint, "e2e-ghost").await.unwrap();
    let statuses = ghost.subscribe::<Status>().await.unwrap();
    assert!(statuses.latest(WAIT).is_some());
    ghost.leave();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let reply = ghost.command(Command::TakeControl).await.unwrap();
    assert_eq!(code_of(&reply), "not_alive", "{reply:?}");

    let mut pilot_client = pilot(&endpoint, "e2e-owner").await;
    for _ in 0..20 {
        let pedals = PedalFrame {
            header: ghost.header(),
            axes: [0.0, 0.0, 0.5],
            deadman: true,
            buttons: 0,
        };
        ghost.put(&pedals);
        let heartbeat = Heartbeat {
            header: pilot_client.header(),
            client_id: pilot_client.client_id.clone(),
        };
        pilot_client.put(&heartbeat);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Hellos and calibrations that cannot be read are counted in their own entries.
    let hello = asha_protocol::operator_to_robot::OperatorHello {
        header: pilot_client.header(),
        client_id: pilot_client.client_id.clone(),
        role: asha_protocol::operator_to_robot::Role::Pilot,
        software: "asha-tests".to_owned(),
    };
    pilot_client.put(&hello);
    for _ in 0..3 {
        ghost.put_raw(Stream::Hello, b"{not a hello".to_vec());
        ghost.put_raw(Stream::Calibration, b"[]".to_vec());
    }
    let status = statuses
        .wait_for(WAIT, |status| {
            status
                .watchdog("pedals")
                .is_some_and(|pedals| pedals.not_pilot >= Some(20))
                && status
                    .watchdog("heartbeat")
                    .is_some_and(|heartbeat| heartbeat.accepted >= 20)
                && status
                    .watchdog("hello")
                    .is_some_and(|hello| hello.rejected >= 3 && hello.accepted >= 1)
                && status
                    .watchdog("calibration")
                    .is_some_and(|calibration| calibration.rejected >= 3)
        })
        .expect("not-pilot drops and bad hellos and calibrations counted in status");
    let pedals = status.watchdog("pedals").unwrap();
    assert_eq!((pedals.accepted, pedals.rejected), (0, 0), "{pedals:?}");
    for stream in ["heartbeat", "command", "audio", "hello", "calibration"] {
        assert!(status.watchdog(stream).is_some(), "no {stream} entry");
    }
    // take_control (twice: not_alive, then accepted) and nothing else so far.
    assert!(status.watchdog("command").unwrap().accepted >= 2);
}

/// Items 7 and 9: without a pilot the robot holds (`hold`, not `idle`), lost trackers park the
/// arm while the headset keeps the mode in teleop, and events carry snake_case machine fields.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lost_trackers_park_the_arm_no_pilot_holds_and_events_are_machine_readable() {
    use asha_protocol::geometry::Pose;
    use asha_protocol::operator_to_robot::HmdPose;
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(120);
    let observer = Client::connect(&endpoint, "e2e-watcher").await.unwrap();
    let events = observer.subscribe::<Event>().await.unwrap();
    let statuses = observer.subscribe::<Status>().await.unwrap();
    let joints = observer.subscribe::<JointState>().await.unwrap();
    let mut client = pilot(&endpoint, "e2e-lost").await;
    let arm = right_arm();
    let (wrist, _) = wrist_for(&arm, &[0.6, 0.2, 0.1, 1.2, 0.0, 0.0, 0.0]);
    let streamer = TrackerStreamer::start(&client);
    streamer.set(Some(wrist));
    let hmd = |client: &mut Client| HmdPose {
        header: client.header(),
        pose: Pose {
            position: [0.0, 0.0, 0.3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        },
        valid: true,
    };
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(5) {
        let sample = hmd(&mut client);
        client.put(&sample);
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(statuses.latest(WAIT).unwrap().mode, RobotMode::Teleop);
    let following = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());

    // The trackers stop, the headset goes on: after the park threshold the arm parks by itself
    // and the mode stays teleop (safety.md §3, protocol.md §11).
    streamer.set(None);
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(6) {
        let sample = hmd(&mut client);
        client.put(&sample);
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let status = statuses.latest(WAIT).unwrap();
    assert_eq!(status.mode, RobotMode::Teleop, "{status:?}");
    assert_eq!(
        status.watchdog("trackers").unwrap().state,
        asha_protocol::robot_to_operator::WatchdogState::Lost
    );
    let config = asha_server::config::robot::RobotConfig::builtin_demo().unwrap();
    let law = asha_server::control::law::LawConfig::new(config.law.clone()).unwrap();
    let rest: Vec<f64> = arm
        .joint_names()
        .iter()
        .map(|name| law.joints()[law.joint_idx(name).unwrap()].rest_rad)
        .collect();
    let parked = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    assert!(
        max_difference(&parked, &rest) < max_difference(&following, &rest),
        "the arm did not move towards rest: {following:?} -> {parked:?} (rest {rest:?})"
    );

    // Release control: nobody is the pilot, the robot holds (`hold`, not `idle`).
    assert_eq!(
        code_of(&client.command(Command::ReleaseControl).await.unwrap()),
        "accepted"
    );
    let held = statuses.wait_for(Duration::from_secs(3), |status| {
        status.pilot.is_none() && status.mode != RobotMode::Teleop
    });
    assert_eq!(held.map(|status| status.mode), Some(RobotMode::Hold));

    // Every mode change so far was an event with snake_case fields.
    let mut modes = Vec::new();
    while let Some(event) = events.wait_for(Duration::from_millis(200), |_| true) {
        assert!(!event.message.contains("Some("), "{event:?}");
        if event.code.as_deref() == Some("mode_changed") {
            let to = event.fields.get("to").cloned().unwrap_or_default();
            assert!(
                to.chars().all(|c| c.is_ascii_lowercase() || c == '_'),
                "{event:?}"
            );
            modes.push(to);
        }
    }
    assert!(
        modes.iter().any(|mode| mode == "teleop") && modes.iter().any(|mode| mode == "hold"),
        "{modes:?}"
    );
}

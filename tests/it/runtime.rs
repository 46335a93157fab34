//! The robot server end to end: `asha-server demo --no-operator` driven by a Zenoh client.

use std::time::{Duration, Instant};

use asha_protocol::operator_to_robot::{Command, TrackerFrame, TrackerPose};
use asha_protocol::robot_to_operator::{
    CommandOutcome, IkStatus, JointSample, JointState, RobotMode, Status,
};
use asha_server::config::robot::RobotConfig;
use asha_server::control::arm::ArmController;
use asha_server::control::law::Side;
use asha_tests::{Client, Proc, TrackerStreamer};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

const WAIT: Duration = Duration::from_secs(20);

fn start_robot() -> (Proc, String) {
    asha_tests::start_demo_robot(120)
}

pub(crate) async fn pilot(endpoint: &str, client_id: &str) -> Client {
    let deadline = Instant::now() + WAIT;
    loop {
        if let Ok(mut client) = Client::connect(endpoint, client_id).await
            && client.take_control(Duration::from_secs(3)).await.is_ok()
        {
            return client;
        }
        assert!(
            Instant::now() < deadline,
            "robot did not come up at {endpoint}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

pub(crate) fn right_arm() -> ArmController {
    let config = RobotConfig::builtin_demo().unwrap();
    let arm = config.ik.arm(Side::Right).unwrap();
    ArmController::new(&config.urdf, arm, &config.ik, &config.retarget).unwrap()
}

fn pose(position: Vector3<f64>, rotation: UnitQuaternion<f64>) -> TrackerPose {
    let q = rotation.quaternion();
    TrackerPose {
        position: [position.x, position.y, position.z],
        orientation: [q.i, q.j, q.k, q.w],
        valid: true,
    }
}

/// An operator wrist pose (chest at the origin, identity) whose retargeted hand target is the
/// robot's hand at joint values `q`.
pub(crate) fn wrist_for(arm: &ArmController, q: &[f64]) -> (TrackerPose, Isometry3<f64>) {
    let target = arm.hand_in_torso(q).unwrap();
    let wrist = arm.operator_wrist_for(&target);
    (pose(wrist.translation.vector, wrist.rotation), target)
}

fn field(state: &JointState, names: &[String], pick: fn(&JointSample) -> f64) -> Vec<f64> {
    names
        .iter()
        .map(|name| {
            state
                .joints
                .iter()
                .find(|joint| &joint.name == name)
                .map(pick)
                .unwrap()
        })
        .collect()
}

fn joint_values(state: &JointState, names: &[String]) -> Vec<f64> {
    field(state, names, |joint| joint.position)
}

pub(crate) fn commanded(state: &JointState, names: &[String]) -> Vec<f64> {
    field(state, names, |joint| joint.commanded)
}

fn mode_of(status: &Status) -> RobotMode {
    status.mode
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tracker_poses_drive_the_arm_onto_the_retargeted_target_then_loss_holds_and_parks() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = start_robot();
    let mut client = pilot(&endpoint, "e2e-pilot").await;
    let joints = client.subscribe::<JointState>().await.unwrap();
    let statuses = client.subscribe::<Status>().await.unwrap();
    let ik = client.subscribe::<IkStatus>().await.unwrap();
    let arm = right_arm();
    // Hand forward and up, elbow bent: well inside the workspace and the joint limits.
    let q_target = [0.6, 0.2, 0.1, 1.0, 0.2, 0.05, -0.05];
    let (wrist, target) = wrist_for(&arm, &q_target);

    let streamer = TrackerStreamer::start(&client);
    streamer.set(Some(wrist));
    std::thread::sleep(Duration::from_secs(6));
    let status = statuses.latest(WAIT).expect("status");
    assert_eq!(mode_of(&status), RobotMode::Teleop, "{status:?}");
    // The measured joints' forward kinematics converge onto the target (the servos lag the
    // commands and the redundant elbow may still settle through the null space).
    let error_of = |state: &JointState| {
        let q = joint_values(state, arm.joint_names());
        let hand = arm.hand_in_torso(&q).unwrap();
        (
            (hand.translation.vector - target.translation.vector).norm(),
            hand.rotation.angle_to(&target.rotation),
        )
    };
    let converged = joints.wait_for(Duration::from_secs(15), |state| {
        let (position, orientation) = error_of(state);
        position < 0.005 && orientation < 0.05
    });
    let ik_status = ik.latest(WAIT);
    assert!(
        converged.is_some(),
        "the hand never came within 5 mm / 0.05 rad of the target; last {:?}; ik {ik_status:?}",
        joints.latest(WAIT).map(|state| error_of(&state))
    );

    // The pilot vanishes (its token goes, no more samples): the arm holds at once...
    streamer.set(None);
    client.leave();
    let left_at = Instant::now();
    let hold = statuses
        .wait_for(Duration::from_secs(2), |status| {
            status.mode != RobotMode::Teleop
        })
        .expect("a mode change after the pilot left");
    assert!(
        matches!(hold.mode, RobotMode::Hold | RobotMode::Idle),
        "{hold:?}"
    );
    // The law holds 100 ms after the streams go stale; status is published at 10 Hz. The bound
    // here only separates "held first" from "went straight to park" (2 s): under CPU load a
    // tighter bound measured the machine, not the robot (the release benchmark measures timing).
    assert!(
        left_at.elapsed() < Duration::from_millis(1500),
        "hold took {:?}",
        left_at.elapsed()
    );
    let held = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    tokio::time::sleep(Duration::from_millis(500)).await;
    let later = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    for (a, b) in held.iter().zip(&later) {
        assert!(
            (a - b).abs() < 0.02,
            "holding arm moved: {held:?} -> {later:?}"
        );
    }
    // ... and parks after the park threshold (2 s by default).
    let parked = statuses
        .wait_for(Duration::from_secs(15), |status| {
            matches!(status.mode, RobotMode::Parking | RobotMode::Parked)
        })
        .expect("park after a long loss");
    assert!(
        left_at.elapsed() >= Duration::from_millis(1900),
        "parked after only {:?}",
        left_at.elapsed()
    );
    let _ = parked;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invalid_input_is_rejected_counted_and_moves_nothing() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = start_robot();
    let mut client = pilot(&endpoint, "e2e-fuzzer").await;
    let joints = client.subscribe::<JointState>().await.unwrap();
    let statuses = client.subscribe::<Status>().await.unwrap();
    let before = joints.latest(WAIT).expect("joint state");
    let identity = TrackerPose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        valid: true,
    };
    let valid = TrackerFrame {
        header: client.header(),
        chest: identity,
        left_wrist: identity,
        right_wrist: TrackerPose {
            position: [0.3, -0.2, -0.2],
            ..identity
        },
        left_elbow: None,
        right_elbow: None,
    };
    let json = String::from_utf8(asha_protocol::encode(&valid).unwrap()).unwrap();
    let bad = [
        json.replacen("0.3", "NaN", 1),
        json.replacen("0.3", "1e999", 1),
        json.replacen("0.3", "500.0", 1),
        json.replacen("[0.0,0.0,0.0,1.0]", "[0.0,0.0,0.0,3.0]", 1),
        "garbage".to_owned(),
    ];
    for _ in 0..20 {
        for payload in &bad {
            client.put_raw(
                asha_protocol::Stream::Trackers,
                payload.clone().into_bytes(),
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = statuses
        .wait_for(WAIT, |status| {
            status
                .watchdog("trackers")
                .is_some_and(|w| w.rejected >= 100)
        })
        .expect("rejections counted in status");
    let trackers_health = status.watchdog("trackers").unwrap();
    assert_eq!(trackers_health.accepted, 0);
    let after = joints.latest(WAIT).unwrap();
    for (a, b) in before.joints.iter().zip(&after.joints) {
        assert!(
            (a.commanded - b.commanded).abs() < 1e-6,
            "{} moved: {} -> {}",
            a.name,
            a.commanded,
            b.commanded
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estop_latches_and_release_ramps_back_without_a_restart() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = start_robot();
    let mut client = pilot(&endpoint, "e2e-safety").await;
    let statuses = client.subscribe::<Status>().await.unwrap();
    let joints = client.subscribe::<JointState>().await.unwrap();
    let arm = right_arm();
    let (wrist, _) = wrist_for(&arm, &[0.5, 0.2, 0.0, 0.9, 0.0, 0.0, 0.0]);
    let streamer = TrackerStreamer::start(&client);
    streamer.set(Some(wrist));
    std::thread::sleep(Duration::from_secs(4));
    assert_eq!(statuses.latest(WAIT).unwrap().mode, RobotMode::Teleop);

    // E-stop from another client (anyone may stop the robot), while the pilot keeps streaming
    // a far-away target.
    let mut bystander = asha_tests::Client::connect(&endpoint, "e2e-bystander")
        .await
        .unwrap();
    let reply = bystander.command(Command::EStop).await.unwrap();
    assert_eq!(reply.outcome, CommandOutcome::Accepted);
    let (wrist_far, _) = wrist_for(&arm, &[1.2, 0.4, 0.3, 1.5, 0.0, 0.0, 0.0]);
    streamer.set(Some(wrist_far));
    assert!(
        statuses
            .wait_for(Duration::from_secs(2), |status| status.mode
                == RobotMode::EStop)
            .is_some(),
        "no e-stop"
    );
    let frozen = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    std::thread::sleep(Duration::from_millis(500));
    let still = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    for (a, b) in frozen.iter().zip(&still) {
        assert!(
            (a - b).abs() < 1e-3,
            "moved during e-stop: {frozen:?} -> {still:?}"
        );
    }
    assert_eq!(
        statuses.latest(WAIT).unwrap().mode,
        RobotMode::EStop,
        "the e-stop must latch"
    );

    // Only the pilot may release; then the robot soft-starts from where it stopped and follows.
    let reply = bystander.command(Command::Release).await.unwrap();
    assert!(matches!(reply.outcome, CommandOutcome::Rejected { .. }));
    let reply = client.command(Command::Release).await.unwrap();
    assert_eq!(reply.outcome, CommandOutcome::Accepted);
    assert!(
        statuses
            .wait_for(Duration::from_secs(3), |status| status.mode
                == RobotMode::SoftStart)
            .is_some(),
        "no soft start after release"
    );
    let first = commanded(&joints.latest(WAIT).unwrap(), arm.joint_names());
    for (a, b) in frozen.iter().zip(&first) {
        assert!(
            (a - b).abs() < 0.1,
            "jump after release: {frozen:?} -> {first:?}"
        );
    }
    assert!(
        statuses
            .wait_for(Duration::from_secs(8), |status| status.mode
                == RobotMode::Teleop)
            .is_some(),
        "no teleop after the ramp"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn headset_face_and_pedals_drive_the_neck_the_face_motors_and_the_base() {
    use asha_protocol::geometry::Pose;
    use asha_protocol::operator_to_robot::{FaceChannel, FaceFrame, HmdPose, PedalFrame};
    use asha_protocol::robot_to_operator::BaseState;
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = start_robot();
    let mut client = pilot(&endpoint, "e2e-head").await;
    let joints = client.subscribe::<JointState>().await.unwrap();
    let bases = client.subscribe::<BaseState>().await.unwrap();
    let streamer = TrackerStreamer::start(&client);
    let arm = right_arm();
    let (wrist, _) = wrist_for(&arm, &[0.3, 0.1, 0.0, 1.4, 0.0, 0.0, 0.0]);
    streamer.set(Some(wrist));
    // Head turned 30° to the left, mouth open, throttle pedal half down with the deadman held.
    let yaw = 30f64.to_radians();
    let hmd_orientation = [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()];
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(5) {
        let hmd = HmdPose {
            header: client.header(),
            pose: Pose {
                position: [0.0, 0.0, 0.3],
                orientation: hmd_orientation,
            },
            valid: true,
        };
        client.put(&hmd);
        let face = FaceFrame {
            header: client.header(),
            weights: [(FaceChannel::JawOpen, 1.0), (FaceChannel::BlinkLeft, 0.5)]
                .into_iter()
                .collect(),
        };
        client.put(&face);
        let pedals = PedalFrame {
            header: client.header(),
            axes: [0.0, 0.0, 0.5],
            deadman: true,
            buttons: 0,
        };
        client.put(&pedals);
        std::thread::sleep(Duration::from_millis(10));
    }
    let state = joints.latest(WAIT).unwrap();
    let commanded = |name: &str| {
        state
            .joints
            .iter()
            .find(|joint| joint.name == name)
            .map(|joint| joint.commanded)
            .unwrap()
    };
    assert!(
        (commanded("neck_yaw_joint") - yaw).abs() < 0.02,
        "neck yaw {}",
        commanded("neck_yaw_joint")
    );
    assert!(commanded("neck_pitch_joint").abs() < 0.02);
    assert!(
        (commanded("jaw_joint") - 25f64.to_radians()).abs() < 0.02,
        "jaw {}",
        commanded("jaw_joint")
    );
    assert!((commanded("eyelid_left_joint") - 20f64.to_radians()).abs() < 0.02);
    let base = bases.latest(WAIT).unwrap();
    assert!(base.linear_mps > 0.1 && base.x_m > 0.1, "base {base:?}");

    // Releasing the deadman stops the base at once, whatever the pedals say.
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(500) {
        let pedals = PedalFrame {
            header: client.header(),
            axes: [0.0, 0.0, 0.5],
            deadman: false,
            buttons: 0,
        };
        client.put(&pedals);
        std::thread::sleep(Duration::from_millis(10));
    }
    let stopped = bases.wait_for(Duration::from_secs(2), |base| base.linear_mps.abs() < 1e-6);
    assert!(
        stopped.is_some(),
        "the base did not stop on deadman release"
    );
}

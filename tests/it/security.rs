//! Issue 16 ("[security]"): authority comes from the connection, not from the request body;
//! `demo --secure` runs TLS (mTLS), usrpwd and access control by role; control hand-over.
//! Everything against the real `asha-server` (and `asha-operator`) on 127.0.0.1.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use asha_protocol::Stream;
use asha_protocol::key::Query;
use asha_protocol::operator_to_robot::{Command, RequestedMode, TrackerFrame};
use asha_protocol::robot_to_operator::{CommandOutcome, CommandReply, Event, RobotMode, Status};
use asha_tests::{Client, ClientSecurity, Proc, TrackerStreamer};

use crate::runtime::{pilot, right_arm, wrist_for};

const WAIT: Duration = Duration::from_secs(20);

fn code_of(reply: &CommandReply) -> &str {
    match &reply.outcome {
        CommandOutcome::Rejected { code, .. } => code,
        CommandOutcome::Accepted => "accepted",
        _ => "unknown",
    }
}

pub(crate) fn secrets_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("asha-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

pub(crate) fn tls_endpoint() -> String {
    asha_tests::free_endpoint().replacen("tcp/", "tls/", 1)
}

/// The `quic/` twin a secure demo also listens on (same address, UDP): the link for clients that
/// both send and receive a steady stream (docs/security.md §1.3).
pub(crate) fn quic_twin(tls: &str) -> String {
    tls.replacen("tls/", "quic/", 1)
}

/// `asha-server demo --secure` writing into `dir`, up and listening.
pub(crate) fn start_secure_robot(dir: &Path, endpoint: &str, extra: &[&str]) -> Proc {
    let dir_text = dir.to_string_lossy().into_owned();
    let mut args = vec![
        "demo",
        "--secure",
        "--secrets-dir",
        &dir_text,
        "--listen",
        endpoint,
        "--duration-s",
        "120",
        "--no-media",
    ];
    args.extend_from_slice(extra);
    let robot = Proc::spawn("asha-server", &args);
    assert!(
        robot
            .wait_for_line("asha demo: running", Duration::from_secs(60))
            .is_some(),
        "the secure demo did not start:\n{}",
        robot.output()
    );
    robot
}

/// Connects as `role` with the secrets in `dir` (retrying while the robot starts).
async fn connect_as(
    endpoint: &str,
    dir: &Path,
    role: &str,
    client_id: &str,
    token: bool,
) -> Client {
    let security = ClientSecurity::from_secrets(dir, role).unwrap();
    let deadline = Instant::now() + WAIT;
    loop {
        match Client::connect_with(endpoint, client_id, Some(&security), token).await {
            Ok(client) => return client,
            Err(error) => assert!(
                Instant::now() < deadline,
                "{role} cannot connect to {endpoint}: {error}"
            ),
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// Takes control, retrying while the token spreads.
async fn take_control(client: &mut Client) {
    client
        .take_control(WAIT)
        .await
        .expect("take_control accepted");
}

fn tracker_frame(client: &mut Client) -> TrackerFrame {
    let arm = right_arm();
    let (wrist, _) = wrist_for(&arm, &[1.0, 0.3, 0.2, 1.4, 0.0, 0.0, 0.0]);
    TrackerFrame {
        header: client.header(),
        chest: asha_protocol::operator_to_robot::TrackerPose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            valid: true,
        },
        left_wrist: asha_protocol::operator_to_robot::TrackerPose {
            valid: false,
            ..wrist
        },
        right_wrist: wrist,
        left_elbow: None,
        right_elbow: None,
    }
}

/// Without security the attachment is matched against a live liveliness token: a second client
/// naming the pilot only in the request body (or sending no attachment) is refused, counted in
/// status and raised as an event.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_client_cannot_act_for_the_pilot_by_naming_it_in_the_body() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(90);
    let pilot_client = pilot(&endpoint, "e2e-pilot").await;
    let statuses = pilot_client.subscribe::<Status>().await.unwrap();
    let events = pilot_client.subscribe::<Event>().await.unwrap();
    let mut intruder = Client::connect(&endpoint, "e2e-intruder").await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    for command in [
        Command::Release,
        Command::TorqueOff,
        Command::ReleaseControl,
    ] {
        let reply = intruder
            .command_as(
                Query::Command,
                Some("e2e-intruder"),
                "e2e-pilot",
                command.clone(),
            )
            .await
            .unwrap();
        assert_eq!(code_of(&reply), "unauthenticated", "{command:?}: {reply:?}");
        let reply = intruder
            .command_as(Query::Command, None, "e2e-pilot", command.clone())
            .await
            .unwrap();
        assert_eq!(code_of(&reply), "unauthenticated", "{command:?}: {reply:?}");
    }
    // The same request from the pilot's own session is accepted: the robot did not refuse the
    // command, it refused the sender.
    let status = statuses
        .wait_for(WAIT, |status| status.security.unauthenticated_commands >= 6)
        .expect("status counts the unauthenticated commands");
    assert_eq!(status.pilot.as_deref(), Some("e2e-pilot"));
    assert!(!status.security.access_control);
    let event = events.wait_for(WAIT, |event| {
        event.code.as_deref() == Some("command_unauthenticated")
    });
    assert!(event.is_some(), "no command_unauthenticated event");
    // A second operator's take_control is told who holds control.
    let reply = intruder.command(Command::TakeControl).await.unwrap();
    assert!(
        matches!(&reply.outcome, CommandOutcome::Rejected { code, reason } if code == "busy" && reason.contains("e2e-pilot")),
        "{reply:?}"
    );
    // Anyone may stop the robot.
    let reply = intruder.command(Command::EStop).await.unwrap();
    assert_eq!(code_of(&reply), "accepted", "{reply:?}");
}

/// `demo --secure`: roles from mTLS certificates and usrpwd, access control, spoofing refused,
/// control hand-over through the supervisor, and a reconnecting pilot soft-starts.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn secure_demo_enforces_roles_and_hands_over_control() {
    let _serial = asha_tests::serial().await;
    let dir = secrets_dir("secure-roles");
    let endpoint = tls_endpoint();
    let _robot = start_secure_robot(&dir, &endpoint, &["--no-operator"]);
    for file in [
        "ca.pem",
        "operator.pem",
        "operator-key.pem",
        "supervisor.pem",
        "supervisor-key.pem",
        "viewer.pem",
        "viewer-key.pem",
        "credentials.json",
    ] {
        assert!(dir.join(file).exists(), "{file} not written");
    }

    // A viewer subscribes to robot/** and queries status.
    let viewer = connect_as(&endpoint, &dir, "viewer", "e2e-viewer", false).await;
    let statuses = viewer.subscribe::<Status>().await.unwrap();
    let events = viewer.subscribe::<Event>().await.unwrap();
    assert!(statuses.latest(WAIT).is_some(), "the viewer gets status");
    let status = viewer.query_raw(Query::Status, Vec::new()).await.unwrap();
    let status: Status = asha_protocol::decode(&status.expect("status reply")).unwrap();
    assert!(status.security.access_control);

    // The operator takes control and drives, on the `quic/` twin: its two-way traffic over
    // Zenoh's `tls/` link sometimes dropped the link right after teleop began (the pilot then
    // has to take control again), as it did for stations (docs/security.md §1.3). The viewer and
    // the supervisor stay on `tls/`.
    let operator_endpoint = quic_twin(&endpoint);
    let mut operator = connect_as(&operator_endpoint, &dir, "operator", "e2e-pilot", true).await;
    take_control(&mut operator).await;
    let streamer = TrackerStreamer::start(&operator);
    let arm = right_arm();
    let (near, _) = wrist_for(&arm, &[0.4, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0]);
    streamer.set(Some(near));
    let teleop = statuses.wait_for(WAIT, |status| status.mode == RobotMode::Teleop);
    let teleop = teleop.expect("the authenticated operator drives the robot");
    assert_eq!(teleop.pilot.as_deref(), Some("e2e-pilot"));
    assert!(
        teleop.security.operators >= 1 && teleop.security.viewers >= 1,
        "{:?}",
        teleop.security
    );
    streamer.set(None);
    let held = statuses
        .wait_for(WAIT, |status| status.mode != RobotMode::Teleop)
        .expect("the robot holds when the pilot stops streaming");
    let accepted = held.watchdog("trackers").unwrap().accepted;

    // The viewer copies the pilot's attachment: its samples and commands never reach the robot.
    let mut viewer = viewer;
    for _ in 0..50 {
        let frame = tracker_frame(&mut viewer);
        let bytes = asha_protocol::encode(&frame).unwrap();
        let _ = viewer
            .session
            .put(viewer.keys.stream(Stream::Trackers), bytes)
            .attachment(b"e2e-pilot".to_vec())
            .await;
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let reply = viewer
        .command_as(
            Query::Command,
            Some("e2e-pilot"),
            "e2e-pilot",
            Command::TorqueOff,
        )
        .await;
    assert!(reply.is_err(), "a viewer's command got a reply: {reply:?}");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let after = statuses.latest(WAIT).unwrap();
    assert_eq!(
        after.watchdog("trackers").unwrap().accepted,
        accepted,
        "a viewer's tracker samples reached the robot"
    );
    assert_ne!(after.mode, RobotMode::Teleop);
    assert_eq!(after.pilot.as_deref(), Some("e2e-pilot"));

    // A second operator station (same role): told who holds control; body spoofing refused.
    let mut second = connect_as(&operator_endpoint, &dir, "operator", "e2e-second", true).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let reply = second.command(Command::TakeControl).await.unwrap();
    assert!(
        matches!(&reply.outcome, CommandOutcome::Rejected { code, reason } if code == "busy" && reason.contains("e2e-pilot")),
        "{reply:?}"
    );
    for command in [
        Command::ReleaseControl,
        Command::TorqueOff,
        Command::Release,
    ] {
        let reply = second
            .command_as(
                Query::Command,
                Some("e2e-second"),
                "e2e-pilot",
                command.clone(),
            )
            .await
            .unwrap();
        assert_eq!(code_of(&reply), "unauthenticated", "{command:?}: {reply:?}");
    }

    // The supervisor: the operator's command key is closed to it, even with a copied
    // attachment; on its own key it may stop and release the pilot, never move the robot.
    let mut supervisor = connect_as(&endpoint, &dir, "supervisor", "e2e-supervisor", false).await;
    let reply = supervisor
        .command_as(
            Query::Command,
            Some("e2e-pilot"),
            "e2e-pilot",
            Command::ReleaseControl,
        )
        .await;
    assert!(
        reply.is_err(),
        "the supervisor reached query/command: {reply:?}"
    );
    for command in [
        Command::TakeControl,
        Command::SetMode {
            mode: RequestedMode::Teleop,
        },
    ] {
        let reply = supervisor
            .command_as(
                Query::SupervisorCommand,
                Some("e2e-supervisor"),
                "e2e-supervisor",
                command.clone(),
            )
            .await
            .unwrap();
        assert_eq!(code_of(&reply), "forbidden", "{command:?}: {reply:?}");
    }
    // E-stop from a non-pilot operator at any time, and from the supervisor.
    let reply = second.command(Command::EStop).await.unwrap();
    assert_eq!(code_of(&reply), "accepted", "{reply:?}");
    let reply = supervisor
        .command_as(
            Query::SupervisorCommand,
            None,
            "e2e-supervisor",
            Command::EStop,
        )
        .await
        .unwrap();
    assert_eq!(code_of(&reply), "accepted", "{reply:?}");
    assert!(
        statuses
            .wait_for(WAIT, |status| status.mode == RobotMode::EStop)
            .is_some(),
        "no e-stop"
    );
    // The supervisor releases the e-stop and the pilot's control.
    for command in [Command::Release, Command::ReleaseControl] {
        let reply = supervisor
            .command_as(
                Query::SupervisorCommand,
                None,
                "e2e-supervisor",
                command.clone(),
            )
            .await
            .unwrap();
        assert_eq!(code_of(&reply), "accepted", "{command:?}: {reply:?}");
    }
    assert!(
        statuses
            .wait_for(WAIT, |status| status.pilot.is_none())
            .is_some(),
        "the supervisor did not release the pilot"
    );

    // Hand-over: the second station takes control; the first is no pilot any more.
    take_control(&mut second).await;
    let reply = operator.command(Command::TorqueOff).await.unwrap();
    assert_eq!(code_of(&reply), "not_pilot", "{reply:?}");
    drop(streamer);

    // The new pilot drops off and reconnects: it must take control again, and the robot
    // resumes only through a soft start.
    second.leave();
    let _ = second.session.close().await;
    assert!(
        statuses
            .wait_for(WAIT, |status| status.pilot.is_none())
            .is_some(),
        "the pilot's control outlived its liveliness token"
    );
    let mut second = connect_as(&operator_endpoint, &dir, "operator", "e2e-second", true).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(statuses.latest(WAIT).unwrap().pilot, None);
    take_control(&mut second).await;
    let streamer = TrackerStreamer::start(&second);
    streamer.set(Some(near));
    assert!(
        statuses
            .wait_for(WAIT, |status| status.mode == RobotMode::SoftStart)
            .is_some(),
        "the reconnected pilot did not resume through a soft start"
    );
    assert!(
        statuses
            .wait_for(WAIT, |status| status.mode == RobotMode::Teleop)
            .is_some(),
        "no teleop after the soft start"
    );
    drop(streamer);

    let status = statuses
        .wait_for(WAIT, |status| {
            status.security.unauthenticated_commands >= 3 && status.security.forbidden_commands >= 2
        })
        .expect("the refused attempts are counted");
    assert!(status.security.supervisors >= 1, "{:?}", status.security);
    let event = events.wait_for(WAIT, |event| {
        event.code.as_deref() == Some("command_forbidden")
    });
    assert!(event.is_some(), "no command_forbidden event");

    // Without the right password, or without a client certificate, nobody connects.
    let mut wrong = ClientSecurity::from_secrets(&dir, "operator").unwrap();
    wrong.login = wrong
        .login
        .map(|(user, _)| (user, "not-the-password".to_owned()));
    assert!(
        Client::connect_with(&endpoint, "e2e-wrong", Some(&wrong), false)
            .await
            .is_err(),
        "connected with a wrong password"
    );
    let mut no_cert = ClientSecurity::from_secrets(&dir, "operator").unwrap();
    no_cert.cert = None;
    assert!(
        Client::connect_with(&endpoint, "e2e-nocert", Some(&no_cert), false)
            .await
            .is_err(),
        "connected without a client certificate"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `demo --secure` with an `asha-operator` station configured from the written secrets
/// (TLS, client certificate, usrpwd): it takes control and its samples are accepted, as a Zenoh
/// peer of the robot (the shipped `mode`) and as a Zenoh client.
/// It connects on the robot's `quic/` twin: over `tls/` the station's link failed every few
/// seconds (zenoh's TLS link, docs/security.md §1.3).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_station_with_the_written_secrets_drives_the_secure_demo() {
    let _serial = asha_tests::serial().await;
    let dir = secrets_dir("secure-station");
    let endpoint = tls_endpoint();
    let _robot = start_secure_robot(&dir, &endpoint, &["--no-operator"]);
    let endpoint = quic_twin(&endpoint);
    let viewer = connect_as(&endpoint, &dir, "viewer", "e2e-viewer", false).await;
    let statuses = viewer.subscribe::<Status>().await.unwrap();

    let credentials: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("credentials.json")).unwrap())
            .unwrap();
    let password = credentials["operator"]["password"].as_str().unwrap();
    let user = credentials["operator"]["user"].as_str().unwrap();
    std::fs::write(dir.join("operator-password"), password).unwrap();
    let defaults = std::fs::read_to_string(format!(
        "{}/../config/operator.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let config = defaults
        .replacen("user = \"\"", &format!("user = \"{user}\""), 1)
        .replacen(
            "password_file = \"\"\n",
            "password_file = \"operator-password\"\n[zenoh.tls]\nroot_ca_certificate = \"ca.pem\"\ncertificate = \"operator.pem\"\nprivate_key = \"operator-key.pem\"\n",
            1,
        );
    // The station as shipped (a peer), then as a Zenoh client of the robot: both must drive it.
    for mode in ["peer", "client"] {
        let config = config.replacen("mode = \"peer\"", &format!("mode = \"{mode}\""), 1);
        assert!(config.contains(&format!("mode = \"{mode}\"")));
        let config_path = dir.join(format!("operator-{mode}.toml"));
        std::fs::write(&config_path, config).unwrap();
        let config_text = config_path.to_string_lossy().into_owned();
        let client_id = format!("e2e-secure-{mode}");
        let mut station = Proc::spawn(
            "asha-operator",
            &[
                "run",
                "--config",
                &config_text,
                "--connect",
                &endpoint,
                "--robot",
                asha_tests::DEMO_ROBOT,
                "--client-id",
                &client_id,
                "--no-tui",
                "--source-all",
                "scripted",
                "--script",
                "reach",
                "--duration-s",
                "8",
            ],
        );
        // Authenticated, in control, and its samples (declared publishers) accepted.
        let teleop = statuses.wait_for(WAIT, |status| {
            status.pilot.as_deref() == Some(client_id.as_str())
                && status.mode == RobotMode::Teleop
                && status
                    .watchdog("trackers")
                    .is_some_and(|trackers| trackers.accepted > 0)
                && status.echoes.iter().any(|echo| echo.client_id == client_id)
        });
        assert!(
            teleop.is_some(),
            "the {mode} station with the written secrets did not drive the robot: {:?}\n{}",
            statuses.latest(WAIT),
            station.output()
        );
        let exit = station.wait_exit(WAIT).expect("the station exits");
        assert!(
            exit.success(),
            "{mode} station exit {exit:?}:\n{}",
            station.output()
        );
        // The robot sees the pilot leave before the next one takes control.
        assert!(
            statuses
                .wait_for(WAIT, |status| status.pilot.is_none())
                .is_some(),
            "the {mode} station's control was not released"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `demo --secure` as a user runs it: the built-in scripted station connects with the operator's
/// certificate and login and drives the robot; the banner names the tls/ endpoint and the
/// secrets directory.
/// The station connects on the `quic/` twin, which the banner names too.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn secure_demo_with_its_builtin_station() {
    let _serial = asha_tests::serial().await;
    let dir = secrets_dir("secure-builtin");
    let endpoint = tls_endpoint();
    let robot = start_secure_robot(&dir, &endpoint, &[]);
    let output = robot.output();
    assert!(output.contains(&endpoint), "{output}");
    let endpoint = quic_twin(&endpoint);
    assert!(output.contains(&endpoint), "{output}");
    assert!(
        output.contains(&dir.to_string_lossy().into_owned()),
        "{output}"
    );
    let viewer = connect_as(&endpoint, &dir, "viewer", "e2e-viewer", false).await;
    let statuses = viewer.subscribe::<Status>().await.unwrap();
    let teleop = statuses.wait_for(WAIT, |status| {
        status.mode == RobotMode::Teleop && status.pilot.as_deref() == Some("demo-operator")
    });
    assert!(
        teleop.is_some(),
        "the built-in station did not drive the secure robot:\n{}",
        robot.output()
    );

    // `asha-server record` with the viewer's secrets records the robot's streams (a viewer may
    // not see operator/**, and an `asha/<robot>/**` subscription would be denied whole).
    let out = dir.join("viewer.mcap");
    let dir_text = dir.to_string_lossy().into_owned();
    let out_text = out.to_string_lossy().into_owned();
    let record = std::process::Command::new(asha_tests::binary("asha-server"))
        .args([
            "record",
            "--connect",
            &endpoint,
            "--robot",
            asha_tests::DEMO_ROBOT,
            "--out",
            &out_text,
            "--duration-s",
            "4",
            "--secrets",
            &dir_text,
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&record.stderr);
    assert!(record.status.success(), "{stderr}");
    let inspection = asha_server::record::inspect::inspect(&out).unwrap();
    let count = |topic: &str| {
        inspection
            .channels
            .iter()
            .find(|channel| channel.topic == topic)
            .map_or(0, |channel| channel.count)
    };
    assert!(count("robot/joint_state") > 100, "{inspection:?}");
    assert!(count("robot/status") > 5, "{inspection:?}");
    assert!(
        inspection
            .channels
            .iter()
            .all(|channel| !channel.topic.starts_with("operator/")),
        "a viewer recorded operator streams: {inspection:?}"
    );
    // A role the directory has no login for is one clear line.
    let bad = std::process::Command::new(asha_tests::binary("asha-server"))
        .args([
            "record",
            "--connect",
            &endpoint,
            "--robot",
            "asha-1",
            "--out",
            &out_text,
            "--secrets",
            &dir_text,
            "--role",
            "admin",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success());
    assert!(
        stderr.contains("not one of operator, supervisor, viewer"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

//! Link handshake against the fake robot: found, absent, other version, refused.

use std::time::Duration;

use asha_operator::config::Overrides;
use asha_operator::link::{Link, LinkError, LinkOptions};
use asha_operator::station::software;
use asha_protocol::operator_to_robot::Command;

use crate::fake_robot::{Behaviour, FakeRobot, free_port, operator_config, operator_toml};

fn options(robot: &str, port: u16) -> LinkOptions {
    let config = operator_config(&operator_toml(robot, port), &Overrides::default());
    LinkOptions {
        robot: config.robot,
        client: config.client,
        role: config.role,
        zenoh: config.zenoh,
        timing: config.link,
        software: software(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connect_announces_itself_and_takes_control() {
    let port = free_port();
    let robot = FakeRobot::start("link-ok", port, Behaviour::default()).await;
    let link = Link::connect(options("link-ok", port)).await.unwrap();
    assert!(
        robot
            .wait_for(Duration::from_secs(3), |seen| {
                seen.operators_alive.get("station-1") == Some(&true)
                    && !seen.hellos.is_empty()
                    && seen.pilot.as_deref() == Some("station-1")
            })
            .await,
        "{:?}",
        robot.seen(|seen| format!("{seen:?}"))
    );
    robot.seen(|seen| {
        assert_eq!(seen.hellos[0].header.version, asha_protocol::VERSION);
        assert!(seen.hellos[0].software.starts_with("asha-operator"));
        assert_eq!(seen.commands, [Command::TakeControl]);
    });
    link.close().await;
    assert!(
        robot
            .wait_for(Duration::from_secs(3), |seen| seen
                .operators_alive
                .get("station-1")
                == Some(&false))
            .await
    );
    robot.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn absent_robot_is_reported_with_its_endpoints() {
    let port = free_port();
    let started = std::time::Instant::now();
    let error = Link::connect(options("nobody", port)).await.unwrap_err();
    assert!(started.elapsed() < Duration::from_secs(5));
    assert!(matches!(error, LinkError::RobotNotFound { .. }), "{error}");
    assert_eq!(
        error.to_string(),
        format!("robot nobody not found at tcp/127.0.0.1:{port} within 2000 ms")
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robot_of_another_major_version_is_refused() {
    let port = free_port();
    let robot = FakeRobot::start(
        "link-v2",
        port,
        Behaviour {
            major: 2,
            ..Behaviour::default()
        },
    )
    .await;
    let error = Link::connect(options("link-v2", port)).await.unwrap_err();
    let minor = asha_protocol::VERSION.minor;
    assert_eq!(
        error.to_string(),
        format!("robot link-v2 speaks protocol 2.{minor}, this client speaks 1.{minor}")
    );
    // A robot we cannot speak to never sees our token or hello.
    robot.seen(|seen| assert!(seen.hellos.is_empty()));
    robot.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_control_is_reported_with_the_reason() {
    let port = free_port();
    let behaviour = Behaviour {
        refuse_control: Some(("busy".into(), "station-9 is piloting".into())),
        ..Behaviour::default()
    };
    let robot = FakeRobot::start("link-busy", port, behaviour).await;
    let error = Link::connect(options("link-busy", port)).await.unwrap_err();
    assert!(
        matches!(&error, LinkError::Refused { code, .. } if code == "busy"),
        "{error}"
    );
    assert_eq!(
        error.to_string(),
        "robot link-busy refused take_control: station-9 is piloting (busy)"
    );
    robot.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_mode_fails_fast_when_nothing_listens() {
    let port = free_port();
    let text = operator_toml("nobody", port).replacen(r#"mode = "peer""#, r#"mode = "client""#, 1);
    let config = operator_config(&text, &Overrides::default());
    let options = LinkOptions {
        robot: config.robot,
        client: config.client,
        role: config.role,
        zenoh: config.zenoh,
        timing: config.link,
        software: software(),
    };
    let error = Link::connect(options).await.unwrap_err();
    assert!(
        error
            .to_string()
            .starts_with(&format!("robot nobody not found at tcp/127.0.0.1:{port}")),
        "{error}"
    );
}

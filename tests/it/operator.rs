//! The operator station end to end against the real robot server.

use std::net::UdpSocket;
use std::time::Duration;

use asha_protocol::robot_to_operator::{RobotMode, Status};
use asha_tests::{Client, Proc, Subscription};

const WAIT: Duration = Duration::from_secs(20);

/// Spawns `asha-operator run` with the default config, connected to `endpoint` as `client_id`,
/// without the TUI, plus `args` (sources, duration).
fn spawn_station(endpoint: &str, client_id: &str, args: &[&str]) -> Proc {
    let config = format!("{}/../config/operator.toml", env!("CARGO_MANIFEST_DIR"));
    let mut all = vec![
        "run",
        "--config",
        &config,
        "--connect",
        endpoint,
        "--robot",
        asha_tests::DEMO_ROBOT,
        "--client-id",
        client_id,
        "--no-tui",
    ];
    all.extend_from_slice(args);
    Proc::spawn("asha-operator", &all)
}

fn free_udp() -> String {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.local_addr().unwrap().to_string()
}

/// An emulated robot without operator, and an observer watching its status.
async fn robot_with_observer(observer_id: &str) -> (Proc, String, Client, Subscription<Status>) {
    let (robot, endpoint) = asha_tests::start_demo_robot(60);
    let observer = Client::connect(&endpoint, observer_id).await.unwrap();
    let statuses = observer.subscribe::<Status>().await.unwrap();
    assert!(statuses.latest(WAIT).is_some(), "robot status");
    (robot, endpoint, observer, statuses)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scripted_station_drives_the_robot() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint, _observer, statuses) = robot_with_observer("e2e-observer").await;
    let mut station = spawn_station(
        &endpoint,
        "e2e-station",
        &[
            "--source-all",
            "scripted",
            "--script",
            "reach",
            "--duration-s",
            "8",
        ],
    );
    let teleop = statuses.wait_for(WAIT, |status| {
        status.mode == RobotMode::Teleop && status.pilot.as_deref() == Some("e2e-station")
    });
    let teleop = teleop.expect("the scripted station takes control and the robot follows");
    let trackers = teleop.watchdog("trackers").unwrap();
    assert!(
        trackers.accepted > 0 && trackers.rate_hz > 50.0,
        "{trackers:?}"
    );
    let exit = station
        .wait_exit(WAIT)
        .expect("station exits after its duration");
    assert!(exit.success(), "station exit {exit:?}");
    let released = statuses.wait_for(Duration::from_secs(5), |status| status.pilot.is_none());
    assert!(
        released.is_some(),
        "control released when the station leaves"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bridge_input_reaches_the_robot_and_bad_input_does_not() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint, _observer, statuses) = robot_with_observer("e2e-observer2").await;
    let bridge = free_udp();
    let haptics = UdpSocket::bind("127.0.0.1:0").unwrap();
    haptics
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let haptics_to = haptics.local_addr().unwrap().to_string();
    let _station = spawn_station(
        &endpoint,
        "e2e-bridge",
        &[
            "--source-all",
            "bridge",
            "--bridge-listen",
            &bridge,
            "--haptics-to",
            &haptics_to,
            "--duration-s",
            "30",
        ],
    );
    let vr = UdpSocket::bind("127.0.0.1:0").unwrap();
    let good = r#"{"type":"pedals","axes":[0.0,0.0,0.5],"deadman":true,"buttons":0}"#;
    let bad = [
        r#"{"type":"pedals","axes":[0.0,0.0,7.5],"deadman":true,"buttons":0}"#,
        r#"{"type":"pedals","axes":[0.0,0.0],"deadman":true}"#,
        r#"{"type":"warp_drive"}"#,
        "not json",
    ];
    // Bad input first: none of it may reach the robot.
    for _ in 0..10 {
        for datagram in bad {
            vr.send_to(datagram.as_bytes(), &bridge).unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = statuses
        .wait_for(WAIT, |status| status.pilot.as_deref() == Some("e2e-bridge"))
        .expect("bridge station takes control");
    let pedals = status.watchdog("pedals").unwrap();
    assert_eq!(
        pedals.accepted, 0,
        "bad bridge input was forwarded: {pedals:?}"
    );
    for _ in 0..100 {
        vr.send_to(good.as_bytes(), &bridge).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = statuses
        .wait_for(WAIT, |status| {
            status.watchdog("pedals").is_some_and(|w| w.accepted > 10)
        })
        .expect("good bridge pedals reach the robot");
    assert_eq!(status.watchdog("pedals").unwrap().rejected, 0);
    let mut buffer = [0u8; 2048];
    let (len, _) = haptics
        .recv_from(&mut buffer)
        .expect("haptics come back to the gloves");
    let haptic: serde_json::Value = serde_json::from_slice(&buffer[..len]).unwrap();
    assert_eq!(haptic["type"], "haptics");
}

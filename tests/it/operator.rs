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

/// An MCAP recording like `asha-server record` writes, holding only operator streams: the
/// `reach` script's trackers (100 Hz) and gloves (50 Hz) for `seconds`, timed by log time.
fn operator_recording(path: &std::path::Path, seconds: f64) {
    use asha_operator::script::{Script, ScriptKind};
    use asha_protocol::Header;
    let script = Script::new(ScriptKind::Reach);
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer = mcap::WriteOptions::new().create(file).unwrap();
    let trackers = writer
        .add_channel(0, "operator/trackers", "json", &Default::default())
        .unwrap();
    let gloves = writer
        .add_channel(0, "operator/gloves", "json", &Default::default())
        .unwrap();
    let t0_us = 1_700_000_000_000_000u64;
    let steps = (seconds * 100.0) as u64;
    for step in 0..steps {
        let t_s = step as f64 / 100.0;
        let stamp_us = t0_us + step * 10_000;
        let header = mcap::records::MessageHeader {
            channel_id: trackers,
            sequence: step as u32,
            log_time: stamp_us * 1000,
            publish_time: stamp_us * 1000,
        };
        let frame = script.trackers_at(t_s, Header::new(step, stamp_us));
        writer
            .write_to_known_channel(&header, &asha_protocol::encode(&frame).unwrap())
            .unwrap();
        if step % 2 == 0 {
            let frame = script.gloves_at(t_s, Header::new(step / 2, stamp_us));
            let header = mcap::records::MessageHeader {
                channel_id: gloves,
                ..header
            };
            writer
                .write_to_known_channel(&header, &asha_protocol::encode(&frame).unwrap())
                .unwrap();
        }
    }
    writer.finish().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_mcap_recording_replays_through_the_station() {
    use asha_protocol::robot_to_operator::JointState;
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint, observer, statuses) = robot_with_observer("e2e-observer3").await;
    let joints = observer.subscribe::<JointState>().await.unwrap();
    let before = joints.latest(WAIT).expect("joint state");
    let dir = std::env::temp_dir().join(format!("asha-it-mcap-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("operator.mcap");
    operator_recording(&file, 8.0);
    let file_arg = file.display().to_string();
    let mut station = spawn_station(
        &endpoint,
        "e2e-mcap",
        &[
            "--source-all",
            "replay",
            "--replay",
            &file_arg,
            "--duration-s",
            "10",
        ],
    );
    let teleop = statuses.wait_for(WAIT, |status| {
        status.mode == RobotMode::Teleop
            && status.pilot.as_deref() == Some("e2e-mcap")
            && status
                .watchdog("trackers")
                .is_some_and(|w| w.accepted > 200)
    });
    let teleop = teleop.unwrap_or_else(|| {
        panic!(
            "the replayed trackers drive the robot: {}",
            station.output()
        )
    });
    let trackers = teleop.watchdog("trackers").unwrap();
    assert!(trackers.rate_hz > 50.0, "recorded 100 Hz: {trackers:?}");
    assert_eq!(trackers.rejected, 0, "{trackers:?}");
    assert!(
        teleop.watchdog("gloves").is_some_and(|w| w.accepted > 0),
        "{teleop:?}"
    );
    // The arms follow the replayed reach.
    let moved = joints.wait_for(WAIT, |state| {
        state.joints.iter().zip(&before.joints).any(|(now, then)| {
            now.name.contains("shoulder") && (now.position - then.position).abs() > 0.05
        })
    });
    assert!(moved.is_some(), "no shoulder moved by 0.05 rad");
    let exit = station
        .wait_exit(WAIT)
        .expect("the station stops after its duration");
    assert!(exit.success(), "{}", station.output());
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_replay_file_stops_the_station_with_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("asha-it-bad-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.mcap");
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.extend_from_slice(&[0xab; 100]);
    std::fs::write(&file, bytes).unwrap();
    let file_arg = file.display().to_string();
    let mut station = spawn_station(
        "tcp/127.0.0.1:1",
        "e2e-bad",
        &["--source-all", "replay", "--replay", &file_arg],
    );
    let exit = station.wait_exit(WAIT).expect("the station exits");
    assert!(!exit.success());
    assert!(
        station.output().contains("MCAP recording unreadable"),
        "{}",
        station.output()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

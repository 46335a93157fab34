//! The whole station against the fake robot: scripted streaming, bridge round trip with haptics,
//! rejection of bad bridge input, link loss and recovery.

use std::net::UdpSocket;
use std::time::Duration;

use asha_operator::config::{Overrides, SourceKind};
use asha_operator::script::ScriptKind;
use asha_operator::station::{RunOptions, RunSummary, run};
use asha_protocol::operator_to_robot::Command;

use crate::fake_robot::{
    Behaviour, FakeRobot, free_port, free_udp_port, operator_config, operator_toml,
};

fn start_station(
    text: &str,
    overrides: Overrides,
    duration: Duration,
) -> tokio::task::JoinHandle<RunSummary> {
    let config = operator_config(text, &overrides);
    tokio::spawn(async move {
        run(
            config,
            RunOptions {
                duration: Some(duration),
                ..RunOptions::default()
            },
        )
        .await
        .unwrap()
    })
}

async fn finish(station: tokio::task::JoinHandle<RunSummary>) -> RunSummary {
    tokio::time::timeout(Duration::from_secs(15), station)
        .await
        .expect("station did not stop")
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scripted_source_drives_the_robot() {
    let port = free_port();
    let robot = FakeRobot::start("st-script", port, Behaviour::default()).await;
    let overrides = Overrides {
        script: Some(ScriptKind::Reach),
        ..Overrides::default()
    };
    let station = start_station(
        &operator_toml("st-script", port),
        overrides,
        Duration::from_secs(3),
    );
    let summary = finish(station).await;
    robot.seen(|seen| {
        // 120 Hz for about 3 s; a loaded debug build on 2 cores gets well over half of it.
        assert!(
            seen.trackers.len() > 150,
            "{} tracker frames",
            seen.trackers.len()
        );
        for name in ["hmd", "gloves", "pedals", "face", "heartbeat"] {
            assert!(
                seen.samples.get(name).copied().unwrap_or(0) > 10,
                "{name}: {:?}",
                seen.samples
            );
        }
        assert_eq!(seen.undecodable, 0);
        let seqs: Vec<u64> = seen.trackers.iter().map(|frame| frame.header.seq).collect();
        assert!(
            seqs.windows(2).all(|pair| pair[1] > pair[0]),
            "sequence numbers must increase"
        );
        assert_eq!(seen.commands.first(), Some(&Command::TakeControl));
        assert_eq!(seen.commands.last(), Some(&Command::ReleaseControl));
    });
    assert!(summary.statuses >= 15, "{summary:?}");
    assert!(summary.pressures >= 100, "{summary:?}");
    assert!(summary.rtt_ms.is_some_and(|rtt| rtt < 200.0), "{summary:?}");
    assert_eq!(summary.losses, 0);
    robot.stop().await;
}

fn bridge_setup(robot: &str, port: u16) -> (String, UdpSocket, u16) {
    let bridge_port = free_udp_port();
    let gloves = UdpSocket::bind("127.0.0.1:0").unwrap();
    gloves
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let text = operator_toml(robot, port)
        .replacen("127.0.0.1:9870", &format!("127.0.0.1:{bridge_port}"), 1)
        .replacen(
            r#"haptics_to = """#,
            &format!(r#"haptics_to = "{}""#, gloves.local_addr().unwrap()),
            1,
        );
    (text, gloves, bridge_port)
}

const TRACKERS: &str = r#"{"type":"trackers",
  "chest":{"position":[0.0,0.0,1.3],"orientation":[0,0,0,1]},
  "left_wrist":{"position":[0.25,0.2,1.1],"orientation":[0,0,0,1]},
  "right_wrist":{"position":[0.31,-0.2,1.1],"orientation":[0,0,0,1]}}"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bridge_input_round_trips_and_haptics_come_back() {
    let port = free_port();
    let robot = FakeRobot::start(
        "st-bridge",
        port,
        Behaviour {
            left_grams: 800.0,
            ..Behaviour::default()
        },
    )
    .await;
    let (text, gloves, bridge_port) = bridge_setup("st-bridge", port);
    let overrides = Overrides {
        source_all: Some(SourceKind::Bridge),
        ..Overrides::default()
    };
    let station = start_station(&text, overrides, Duration::from_secs(4));
    let sender = UdpSocket::bind("127.0.0.1:0").unwrap();
    // Send at 100 Hz until the robot has seen some frames (the station connects first).
    let deadline = std::time::Instant::now() + Duration::from_secs(3);
    while std::time::Instant::now() < deadline && robot.seen(|seen| seen.trackers.len()) < 20 {
        sender
            .send_to(TRACKERS.as_bytes(), ("127.0.0.1", bridge_port))
            .unwrap();
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    robot.seen(|seen| {
        assert!(seen.trackers.len() >= 20, "{}", seen.trackers.len());
        let frame = &seen.trackers[0];
        assert_eq!(frame.right_wrist.position, [0.31, -0.2, 1.1]);
        assert!(
            !seen.samples.contains_key("hmd"),
            "only what the bridge sent is forwarded"
        );
    });
    // Haptics: 800 g on every left pad saturates the curve.
    let mut buffer = [0u8; 2048];
    let mut haptics = None;
    for _ in 0..20 {
        if let Ok(len) = gloves.recv(&mut buffer) {
            let value: serde_json::Value = serde_json::from_slice(&buffer[..len]).unwrap();
            if value["fresh"] == true {
                haptics = Some(value);
                break;
            }
        }
    }
    let haptics = haptics.expect("no fresh haptics datagram");
    assert_eq!(haptics["type"], "haptics");
    assert_eq!(
        haptics["left"],
        serde_json::json!([1.0, 1.0, 1.0, 1.0, 1.0])
    );
    assert_eq!(
        haptics["right"],
        serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.0])
    );
    let summary = finish(station).await;
    assert!(
        summary
            .bridge
            .is_some_and(|(accepted, rejected)| accepted >= 20 && rejected == 0),
        "{summary:?}"
    );
    robot.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_bridge_input_is_rejected_and_never_forwarded() {
    let port = free_port();
    let robot = FakeRobot::start("st-bad", port, Behaviour::default()).await;
    let (text, _gloves, bridge_port) = bridge_setup("st-bad", port);
    let text = text.replacen(r#"trackers = "scripted""#, r#"trackers = "bridge""#, 1);
    let overrides = Overrides {
        ..Overrides::default()
    };
    // Only trackers from the bridge: pedals sent over the bridge are refused as not_from_bridge.
    let text = text
        .replacen(r#"hmd = "scripted""#, r#"hmd = "off""#, 1)
        .replacen(r#"gloves = "scripted""#, r#"gloves = "off""#, 1)
        .replacen(r#"pedals = "scripted""#, r#"pedals = "off""#, 1)
        .replacen(r#"face = "scripted""#, r#"face = "off""#, 1);
    let station = start_station(&text, overrides, Duration::from_secs(3));
    let sender = UdpSocket::bind("127.0.0.1:0").unwrap();
    let bad = [
        "{not json".to_owned(),
        r#"{"type":"jetpack"}"#.to_owned(),
        TRACKERS.replace("[0.31,-0.2,1.1]", "[0.31,-0.2,500]"),
        TRACKERS.replace(
            r#""orientation":[0,0,0,1]}}"#,
            r#""orientation":[0,0,0,3]}}"#,
        ),
        TRACKERS.replacen(
            r#"{"type":"trackers","#,
            r#"{"type":"trackers","extra":1,"#,
            1,
        ),
        r#"{"type":"pedals","axes":[0,0,0],"deadman":true}"#.to_owned(),
    ];
    // Wait for the station to be connected (the robot sees its hello), then send the bad input.
    assert!(
        robot
            .wait_for(Duration::from_secs(5), |seen| !seen.hellos.is_empty())
            .await
    );
    for datagram in &bad {
        sender
            .send_to(datagram.as_bytes(), ("127.0.0.1", bridge_port))
            .unwrap();
    }
    let summary = finish(station).await;
    assert_eq!(summary.bridge, Some((0, bad.len() as u64)), "{summary:?}");
    robot.seen(|seen| {
        assert!(seen.trackers.is_empty(), "bad trackers were forwarded");
        assert!(!seen.samples.contains_key("pedals"));
    });
    robot.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lost_robot_shows_at_once_and_the_link_recovers() {
    let port = free_port();
    let robot = FakeRobot::start("st-lost", port, Behaviour::default()).await;
    let overrides = Overrides {
        script: Some(ScriptKind::Wave),
        ..Overrides::default()
    };
    let station = start_station(
        &operator_toml("st-lost", port),
        overrides,
        Duration::from_secs(9),
    );
    assert!(
        robot
            .wait_for(Duration::from_secs(5), |seen| seen.trackers.len() > 50)
            .await
    );
    robot.stop().await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let robot = FakeRobot::start("st-lost", port, Behaviour::default()).await;
    // The station reconnects, says hello again, takes control again and streams again.
    assert!(
        robot
            .wait_for(Duration::from_secs(6), |seen| {
                !seen.hellos.is_empty()
                    && seen.pilot.as_deref() == Some("station-1")
                    && seen.trackers.len() > 50
            })
            .await,
        "{:?}",
        robot.seen(|seen| (seen.hellos.len(), seen.pilot.clone(), seen.trackers.len()))
    );
    let summary = finish(station).await;
    assert!(summary.losses >= 1, "{summary:?}");
    assert!(summary.rejoins >= 1, "{summary:?}");
    robot.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recorded_bridge_input_replays_to_the_robot() {
    let port = free_port();
    let robot = FakeRobot::start("st-rec", port, Behaviour::default()).await;
    let (text, _gloves, bridge_port) = bridge_setup("st-rec", port);
    let record =
        std::env::temp_dir().join(format!("asha-operator-record-{}.jsonl", std::process::id()));
    let _ = std::fs::remove_file(&record);
    let overrides = Overrides {
        source_all: Some(SourceKind::Bridge),
        record_bridge: Some(record.clone()),
        ..Overrides::default()
    };
    // Long enough that the 50 datagrams below arrive before the station stops, even when the
    // hello takes seconds on a loaded machine.
    let station = start_station(&text, overrides, Duration::from_secs(8));
    assert!(
        robot
            .wait_for(Duration::from_secs(5), |seen| !seen.hellos.is_empty())
            .await
    );
    let sender = UdpSocket::bind("127.0.0.1:0").unwrap();
    for step in 0..50 {
        let datagram = format!(
            r#"{{"type":"pedals","axes":[0,0,{}],"deadman":true}}"#,
            f64::from(step) / 100.0
        );
        sender
            .send_to(datagram.as_bytes(), ("127.0.0.1", bridge_port))
            .unwrap();
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // Let the station's bridge task drain the last datagrams before it is stopped.
    tokio::time::sleep(Duration::from_millis(300)).await;
    finish(station).await;
    robot.stop().await;
    let lines = std::fs::read_to_string(&record).unwrap().lines().count();
    assert_eq!(lines, 50);

    let robot = FakeRobot::start("st-rec", port, Behaviour::default()).await;
    let overrides = Overrides {
        source_all: Some(SourceKind::Replay),
        replay: Some(record.clone()),
        ..Overrides::default()
    };
    let station = start_station(
        &operator_toml("st-rec", port),
        overrides,
        Duration::from_secs(2),
    );
    assert!(
        robot
            .wait_for(Duration::from_secs(5), |seen| seen
                .samples
                .get("pedals")
                .copied()
                .unwrap_or(0)
                == 50)
            .await,
        "{:?}",
        robot.seen(|seen| seen.samples.clone())
    );
    finish(station).await;
    robot.stop().await;
    let _ = std::fs::remove_file(&record);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn observer_watches_without_streaming_or_taking_control() {
    let port = free_port();
    let robot = FakeRobot::start("st-obs", port, Behaviour::default()).await;
    let text =
        operator_toml("st-obs", port).replacen(r#"role = "pilot""#, r#"role = "observer""#, 1);
    let station = start_station(&text, Overrides::default(), Duration::from_secs(2));
    let summary = finish(station).await;
    assert!(summary.statuses >= 10, "{summary:?}");
    robot.seen(|seen| {
        assert_eq!(seen.hellos.len(), 1);
        assert!(seen.commands.is_empty(), "{:?}", seen.commands);
        assert!(seen.trackers.is_empty());
        assert!(
            seen.samples.get("heartbeat").copied().unwrap_or(0) >= 10,
            "observers still send heartbeats"
        );
    });
    robot.stop().await;
}

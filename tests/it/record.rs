//! Recording end to end: the real `asha-server demo` (robot and scripted operator) on a free
//! loopback port, recorded by the real `asha-server record`, read back with the reader, with
//! `asha-server inspect` and with the mcap crate's streaming reader.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use asha_server::record::inspect::{self, Inspection};
use asha_tests::{DEMO_ROBOT, Proc, binary, free_endpoint};

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("asha-it-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The demo with its scripted operator, so operator streams are recorded too; returns once it
/// accepts connections.
fn start_demo(endpoint: &str) -> Proc {
    let demo = Proc::spawn(
        "asha-server",
        &["demo", "--listen", endpoint, "--duration-s", "60"],
    );
    let address = endpoint.trim_start_matches("tcp/");
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while std::net::TcpStream::connect(address).is_err() {
        assert!(
            std::time::Instant::now() < deadline,
            "the demo did not listen on {endpoint}: {}",
            demo.output()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    demo
}

fn now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |elapsed| elapsed.as_micros() as u64)
}

async fn client_station(endpoint: &str) -> zenoh::Session {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"client\"").unwrap();
    config
        .insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    zenoh::open(config).await.unwrap()
}

fn start_record(endpoint: &str, out: &Path, extra: &[&str]) -> Proc {
    let out = out.display().to_string();
    let mut args = vec![
        "record",
        "--connect",
        endpoint,
        "--robot",
        DEMO_ROBOT,
        "--out",
        out.as_str(),
    ];
    args.extend_from_slice(extra);
    Proc::spawn("asha-server", &args)
}

fn inspect_cli(file: &Path, json: bool) -> (bool, String, String) {
    let mut command = Command::new(binary("asha-server"));
    command.arg("inspect").arg(file);
    if json {
        command.arg("--json");
    }
    let output = command.output().unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn counts(inspection: &Inspection) -> BTreeMap<String, u64> {
    inspection
        .channels
        .iter()
        .map(|channel| (channel.topic.clone(), channel.count))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_demo_run_is_recorded_with_schemas_and_plausible_counts() {
    let _serial = asha_tests::serial().await;
    let endpoint = free_endpoint();
    let _demo = start_demo(&endpoint);
    let dir = out_dir("clean");
    let file = dir.join("demo.mcap");
    let mut recorder = start_record(&endpoint, &file, &["--duration-s", "6"]);
    // Operator samples reach a remote recorder only when the network routes them to it. Here the
    // recorder may subscribe before the demo's station (a peer of the robot) has connected, and
    // then it did not get the station's samples (docs/recording.md); a station in client mode
    // publishes through the robot, which forwards to its clients.
    let station = client_station(&endpoint).await;
    let heartbeats = tokio::spawn(async move {
        for seq in 1..=40u64 {
            let heartbeat = asha_protocol::operator_to_robot::Heartbeat {
                header: asha_protocol::Header::new(seq, now_us()),
                client_id: "rec-station".to_owned(),
            };
            let bytes = asha_protocol::encode(&heartbeat).unwrap();
            let key = format!("asha/{DEMO_ROBOT}/operator/heartbeat");
            let _ = station.put(key, bytes).await;
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        station
    });
    let status = recorder.wait_exit(Duration::from_secs(40));
    assert!(
        status.is_some_and(|status| status.success()),
        "record failed: {}",
        recorder.output()
    );
    drop(heartbeats.await);
    let inspection = inspect::inspect(&file).unwrap();
    assert!(inspection.complete, "{inspection:?}");
    let counts = counts(&inspection);
    for topic in [
        "robot/joint_state",
        "robot/status",
        "robot/ik",
        "robot/pressure",
        "robot/base",
        "operator/heartbeat",
        "derived/tf",
    ] {
        assert!(
            counts.get(topic).copied().unwrap_or(0) > 0,
            "no {topic} in {counts:?}\n{}",
            recorder.output()
        );
    }
    for channel in &inspection.channels {
        if channel.topic == "derived/tf" {
            assert_eq!(channel.schema.as_deref(), Some("foxglove.FrameTransforms"));
            assert_eq!(channel.message_encoding, "protobuf");
        } else if channel.message_encoding == "json" {
            // Every structured stream of the protocol has its type's schema.
            assert!(
                channel
                    .schema
                    .as_deref()
                    .is_some_and(|name| name.starts_with("asha.")),
                "{channel:?}"
            );
            assert_eq!(channel.schema_encoding.as_deref(), Some("jsonschema"));
        } else if channel.message_encoding == "protobuf" {
            // Media (once the demo has cameras and microphones): Foxglove's types.
            assert!(
                channel
                    .schema
                    .as_deref()
                    .is_some_and(|name| name.starts_with("foxglove.")),
                "{channel:?}"
            );
        } else {
            assert_eq!(channel.message_encoding, "asha.media", "{channel:?}");
        }
    }
    // Joint state at about its nominal 100 Hz over a ~6 s recording, and one tf per state.
    let joint_state = counts["robot/joint_state"];
    assert!(joint_state > 150, "{joint_state} joint states");
    assert_eq!(counts["derived/tf"], joint_state);
    let status = counts["robot/status"];
    assert!(status > 15, "{status} status messages");
    let metadata = &inspection.metadata["asha"];
    assert_eq!(metadata["robot_id"], DEMO_ROBOT);
    assert_eq!(
        metadata["protocol_version"],
        asha_protocol::VERSION.to_string()
    );
    assert!(
        metadata["config_hash"].starts_with("fnv1a64:"),
        "{metadata:?}"
    );
    assert_eq!(metadata["server_version"], env!("CARGO_PKG_VERSION"));

    // The mcap crate's own readers agree: the summary, and the streaming reader.
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let stats = summary.stats.unwrap();
    assert_eq!(stats.message_count, inspection.messages);
    let streamed = mcap::MessageStream::new(&bytes).unwrap().count() as u64;
    assert_eq!(streamed, inspection.messages);

    let (ok, stdout, stderr) = inspect_cli(&file, false);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("robot/joint_state"), "{stdout}");
    assert!(stdout.contains("asha.JointState"), "{stdout}");
    let (ok, stdout, _) = inspect_cli(&file, true);
    assert!(ok);
    let json: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(json["complete"], true);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_mid_recording_leaves_a_readable_file() {
    let _serial = asha_tests::serial().await;
    let endpoint = free_endpoint();
    let _demo = start_demo(&endpoint);
    let dir = out_dir("killed");
    let file = dir.join("killed.mcap");
    let mut recorder = start_record(&endpoint, &file, &[]);
    assert!(
        recorder
            .wait_for_line("recording robot", Duration::from_secs(30))
            .is_some(),
        "{}",
        recorder.output()
    );
    tokio::time::sleep(Duration::from_secs(4)).await;
    recorder.kill();

    let inspection = inspect::inspect(&file).unwrap();
    assert!(!inspection.complete);
    let counts = counts(&inspection);
    let joint_state = counts.get("robot/joint_state").copied().unwrap_or(0);
    // About 4 s at 100 Hz were received; at most the last flush period (plus the queue) is lost.
    assert!(
        joint_state > 150,
        "{joint_state} joint states after kill -9: {counts:?}"
    );

    let (ok, stdout, stderr) = inspect_cli(&file, false);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("robot/joint_state"), "{stdout}");
    assert!(stderr.contains("incomplete recording"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");

    // The mcap crate's streaming reader reads the same messages, then reports the open chunk.
    let bytes = std::fs::read(&file).unwrap();
    let mut streamed = 0u64;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        match message {
            Ok(_) => streamed += 1,
            Err(_) => break,
        }
    }
    assert_eq!(streamed, inspection.messages);

    // Python's mcap package, only where it is installed already.
    let python = Command::new("python3")
        .args(["-c", "import mcap"])
        .output()
        .is_ok_and(|output| output.status.success());
    if python {
        let script = "import sys\nfrom mcap.stream_reader import StreamReader\nfrom mcap.records import Message\nn=0\ntry:\n    for r in StreamReader(open(sys.argv[1],'rb')).records:\n        n+=isinstance(r,Message)\nexcept Exception:\n    pass\nprint(n)\n";
        let output = Command::new("python3")
            .args(["-c", script])
            .arg(&file)
            .output()
            .unwrap();
        let n: u64 = String::from_utf8_lossy(&output.stdout)
            .trim()
            .parse()
            .unwrap();
        assert_eq!(n, inspection.messages);
    }
}

#[test]
fn inspect_refuses_bad_files_with_one_clear_line() {
    let dir = out_dir("bad");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let text = dir.join("text.mcap");
    std::fs::write(&text, b"this is not a recording\n").unwrap();
    let corrupt = dir.join("corrupt.mcap");
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.extend_from_slice(&[0xee; 100]);
    std::fs::write(&corrupt, &bytes).unwrap();
    let missing = dir.join("missing.mcap");
    for (file, says) in [
        (&empty, "empty file"),
        (&text, "not an MCAP file"),
        (&corrupt, "corrupt MCAP file"),
        (&missing, "cannot read"),
    ] {
        let (ok, stdout, stderr) = inspect_cli(file, false);
        assert!(!ok, "{file:?}: {stdout}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains(&file.display().to_string()), "{stderr}");
        assert!(stderr.contains(says), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_stops_cleanly_and_splits_by_size() {
    let _serial = asha_tests::serial().await;
    let endpoint = free_endpoint();
    let _demo = start_demo(&endpoint);
    let dir = out_dir("sigterm");
    let file = dir.join("split.mcap");
    let mut recorder = start_record(&endpoint, &file, &["--split-size-mb", "0.1"]);
    assert!(
        recorder
            .wait_for_line("recording robot", Duration::from_secs(30))
            .is_some(),
        "{}",
        recorder.output()
    );
    tokio::time::sleep(Duration::from_secs(4)).await;
    let status = recorder.terminate(Duration::from_secs(20));
    assert!(
        status.is_some_and(|status| status.success()),
        "{}",
        recorder.output()
    );
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 2, "no split: {files:?}");
    assert!(files.contains(&file), "{files:?}");
    for part in &files {
        let inspection = inspect::inspect(part).unwrap();
        assert!(inspection.complete, "{part:?} has no summary after SIGTERM");
        assert!(inspection.metadata.contains_key("asha"), "{part:?}");
    }
}

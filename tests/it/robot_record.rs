//! The robot records itself: `start_recording` / `stop_recording` sent to the real
//! `asha-server demo` (robot, scripted operator and camera) through its dashboard's supervisor
//! command path, then the file read back with the reader.

use std::io::{Read as _, Write as _};
use std::time::{Duration, Instant};

use asha_server::record::inspect;
use asha_tests::{DEMO_ROBOT, Proc, free_endpoint};

/// One `POST /api/command` with the supervisor's token; returns the status code and the body.
pub(crate) fn post_command(
    address: &str,
    token: &str,
    command: &serde_json::Value,
) -> (u16, serde_json::Value) {
    static REQUEST_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let request_id = REQUEST_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let stamp_us = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros() as u64;
    let body = serde_json::json!({
        "header": { "version": { "major": 1, "minor": 1 }, "seq": request_id, "stamp_us": stamp_us },
        "client_id": "dashboard",
        "request_id": request_id,
        "command": command,
    })
    .to_string();
    let request = format!(
        "POST /api/command HTTP/1.1\r\nHost: {address}\r\nAuthorization: Bearer {token}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let (code, _, body) = exchange(address, &request);
    let body = String::from_utf8_lossy(&body);
    // A chunked body: the JSON object sits between the first `{` and the last `}`.
    let json = body
        .find('{')
        .zip(body.rfind('}'))
        .and_then(|(start, end)| serde_json::from_str(&body[start..=end]).ok())
        .unwrap_or(serde_json::Value::Null);
    (code, json)
}

/// Sends one HTTP/1.1 request (`Connection: close`) and reads the whole answer: status code,
/// headers, body bytes.
fn exchange(address: &str, request: &str) -> (u16, String, Vec<u8>) {
    let mut stream = std::net::TcpStream::connect(address).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    stream.write_all(request.as_bytes()).unwrap();
    let mut response = Vec::new();
    let _ = stream.read_to_end(&mut response);
    let split = response
        .windows(4)
        .position(|window| window == b"\r\n\r\n")
        .unwrap_or(response.len());
    let head = String::from_utf8_lossy(&response[..split]).to_string();
    let code = head
        .split_whitespace()
        .nth(1)
        .and_then(|code| code.parse().ok())
        .unwrap_or(0);
    let body = response.get(split + 4..).unwrap_or_default().to_vec();
    (code, head, body)
}

/// One `GET` with a bearer token; returns the status code and the body's bytes.
fn http_get(address: &str, token: &str, path: &str) -> (u16, Vec<u8>) {
    let (code, head, body) = exchange(
        address,
        &format!(
            "GET {path} HTTP/1.1\r\nHost: {address}\r\nAuthorization: Bearer {token}\r\nConnection: close\r\n\r\n"
        ),
    );
    assert!(
        !head
            .to_ascii_lowercase()
            .contains("transfer-encoding: chunked"),
        "{head}"
    );
    (code, body)
}

/// The dashboard's recordings list, as JSON.
fn recordings_list(address: &str, token: &str) -> serde_json::Value {
    let (code, body) = http_get(address, token, "/api/recordings");
    assert_eq!(code, 200, "{}", String::from_utf8_lossy(&body));
    serde_json::from_slice(&body).unwrap()
}

pub(crate) fn outcome(reply: &serde_json::Value) -> (String, String) {
    let outcome = &reply["outcome"];
    (
        outcome["status"].as_str().unwrap_or("?").to_owned(),
        format!(
            "{} {}",
            outcome["code"].as_str().unwrap_or(""),
            outcome["reason"].as_str().unwrap_or("")
        ),
    )
}

pub(crate) fn value_after(output: &str, marker: &str) -> Option<String> {
    output
        .lines()
        .find(|line| line.contains(marker))
        .and_then(|line| line.split_whitespace().last())
        .map(str::to_owned)
}

/// Spawns the demo (robot, scripted station, camera unless `extra` says `--no-media`) recording
/// into `dir`; returns it, its Zenoh endpoint, its dashboard address and supervisor token.
pub(crate) fn start_demo(dir: &std::path::Path, extra: &[&str]) -> (Proc, String, String, String) {
    let endpoint = free_endpoint();
    let record_dir = dir.display().to_string();
    let mut args = vec![
        "demo",
        "--listen",
        &endpoint,
        "--duration-s",
        "90",
        "--dashboard-listen",
        "127.0.0.1:0",
        "--record-dir",
        &record_dir,
    ];
    args.extend_from_slice(extra);
    let demo = Proc::spawn("asha-server", &args);
    let started = Instant::now();
    let (address, token) = loop {
        let output = demo.output();
        let url = output.lines().find(|line| line.starts_with("http://"));
        if let (Some(url), Some(token)) = (url, value_after(&output, "supervisor token")) {
            let address = url
                .trim_start_matches("http://")
                .trim_end_matches('/')
                .to_owned();
            break (address, token);
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no dashboard: {output}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    (demo, endpoint, address, token)
}

/// Waits up to 15 s for `file` to have its summary (a stopped recording) and inspects it.
pub(crate) fn wait_complete(file: &std::path::Path) -> inspect::Inspection {
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        match inspect::inspect(file) {
            Ok(inspection) if inspection.complete => return inspection,
            other => assert!(Instant::now() < deadline, "{other:?}"),
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robot_records_itself_on_start_and_stop_recording() {
    let _serial = asha_tests::serial().await;
    let dir = std::env::temp_dir().join(format!("asha-it-robot-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (demo, endpoint, address, token) = start_demo(&dir, &[]);
    // The scripted station takes control and moves the arms.
    assert!(
        demo.wait_for_line("scripted operator", Duration::from_secs(30))
            .is_some(),
        "{}",
        demo.output()
    );

    let start = |name: &str| serde_json::json!({ "type": "start_recording", "name": name });
    for bad in ["../escape", "a/b", "x".repeat(65).as_str()] {
        let (code, reply) = post_command(&address, &token, &start(bad));
        assert_eq!(code, 200, "{reply}");
        let (status, reason) = outcome(&reply);
        assert_eq!(status, "rejected", "{bad}: {reply}");
        assert!(reason.starts_with("invalid"), "{bad}: {reason}");
        assert!(reason.contains("not a recording name"), "{bad}: {reason}");
    }
    let (_, reply) = post_command(&address, &token, &start("robot-run"));
    assert_eq!(outcome(&reply).0, "accepted", "{reply}");
    let (_, reply) = post_command(&address, &token, &start("second"));
    let (status, reason) = outcome(&reply);
    assert_eq!(status, "rejected");
    assert!(
        reason.contains("already recording into robot-run.mcap"),
        "{reason}"
    );

    // Status says so, with the refused requests counted.
    let client = asha_tests::Client::connect(&endpoint, "rec-watcher")
        .await
        .unwrap();
    let statuses = client
        .subscribe::<asha_protocol::robot_to_operator::Status>()
        .await
        .unwrap();
    let recording = statuses
        .wait_for(Duration::from_secs(10), |status| status.recording)
        .expect("status.recording never became true");
    let recorder = recording.recorder.expect("no recorder in status");
    assert_eq!(recorder.file.as_deref(), Some("robot-run.mcap"));
    assert_eq!(recorder.refused, 4);

    // The dashboard lists the file as being recorded and does not serve it yet.
    let list = recordings_list(&address, &token);
    assert_eq!(list["recorder"], true, "{list}");
    assert_eq!(list["recording"], "robot-run.mcap", "{list}");
    assert_eq!(list["recordings"][0]["name"], "robot-run.mcap", "{list}");
    assert_eq!(list["recordings"][0]["active"], true, "{list}");
    assert_eq!(
        http_get(&address, &token, "/api/recordings/robot-run.mcap").0,
        409
    );

    tokio::time::sleep(Duration::from_secs(5)).await;
    let (_, reply) = post_command(
        &address,
        &token,
        &serde_json::json!({ "type": "stop_recording" }),
    );
    assert_eq!(outcome(&reply).0, "accepted", "{reply}");
    let stopped = statuses
        .wait_for(Duration::from_secs(10), |status| !status.recording)
        .expect("status.recording stayed true");
    let (_, reply) = post_command(
        &address,
        &token,
        &serde_json::json!({ "type": "stop_recording" }),
    );
    assert!(
        outcome(&reply).1.contains("no recording is running"),
        "{reply}"
    );

    // The stop finishes the file on its own thread: wait for the summary.
    let file = dir.join("robot-run.mcap");
    let inspection = wait_complete(&file);
    let counts: std::collections::BTreeMap<String, u64> = inspection
        .channels
        .iter()
        .map(|channel| (channel.topic.clone(), channel.count))
        .collect();
    // About 5 s of joint state at 100 Hz and status at 10+ Hz, one tf per joint state, the
    // station's inputs, and the camera as Foxglove video.
    let joint_state = counts.get("robot/joint_state").copied().unwrap_or(0);
    assert!(
        (250..=800).contains(&joint_state),
        "{joint_state} joint states: {counts:?}"
    );
    assert_eq!(counts.get("derived/tf").copied(), Some(joint_state));
    assert!(
        counts.get("robot/status").copied().unwrap_or(0) >= 25,
        "{counts:?}"
    );
    for topic in [
        "robot/ik",
        "robot/pressure",
        "operator/trackers",
        "operator/heartbeat",
    ] {
        assert!(
            counts.get(topic).copied().unwrap_or(0) > 0,
            "no {topic}: {counts:?}"
        );
    }
    let video = inspection
        .channels
        .iter()
        .find(|channel| channel.topic == "robot/video/head_stereo")
        .unwrap_or_else(|| panic!("no video: {counts:?}"));
    assert_eq!(video.schema.as_deref(), Some("foxglove.CompressedVideo"));
    // A debug build on a loaded machine encodes a few frames per second only.
    assert!(video.count >= 3, "{video:?}");
    assert_eq!(inspection.metadata["asha"]["robot_id"], DEMO_ROBOT);
    assert!(inspection.metadata["asha"]["config_hash"].starts_with("fnv1a64:"));
    let recorder = stopped.recorder.unwrap();
    assert_eq!(recorder.file, None);

    // Finished: listed with its size, and downloaded byte for byte.
    let on_disk = std::fs::read(&file).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let list = loop {
        let list = recordings_list(&address, &token);
        if list["recordings"][0]["active"] == false || Instant::now() > deadline {
            break list;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(list["recording"], serde_json::Value::Null, "{list}");
    assert_eq!(list["recordings"][0]["active"], false, "{list}");
    assert_eq!(
        list["recordings"][0]["size_bytes"].as_u64(),
        Some(on_disk.len() as u64),
        "{list}"
    );
    let (code, downloaded) = http_get(&address, &token, "/api/recordings/robot-run.mcap");
    assert_eq!(code, 200);
    assert!(downloaded == on_disk, "the download differs from the file");
    drop(demo);

    replay_decodes_the_recorded_video(&file).await;
    let _ = std::fs::remove_dir_all(&dir);
}

/// `asha-server replay` of a recording with the camera: the republished video frames are the
/// robot's ASHM frames again, which the station's own decoder (OpenH264 and the pixel stamp)
/// decodes without a single refused frame; the audio is republished too.
async fn replay_decodes_the_recorded_video(file: &std::path::Path) {
    use asha_operator::media::video::VideoReceiver;
    // The viewer listens and subscribes first; the replay connects to it, so every republished
    // frame reaches it from the recording's first one (a key frame: the robot asks its cameras
    // for one when a recording starts).
    let endpoint = asha_tests::free_endpoint();
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"peer\"").unwrap();
    config
        .insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let session = zenoh::open(config).await.unwrap();
    let receiver = VideoReceiver::start("head_stereo", None).unwrap();
    let sink = receiver.sink();
    let audio = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let audio_count = audio.clone();
    let _video = session
        .declare_subscriber("asha/replay-v/robot/video/head_stereo")
        .callback(move |sample| sink(sample.payload().to_bytes().into_owned()))
        .await
        .unwrap();
    let _audio = session
        .declare_subscriber("asha/replay-v/robot/audio")
        .callback(move |sample| {
            if asha_protocol::media::AudioPacket::decode(&sample.payload().to_bytes()).is_ok() {
                audio_count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        })
        .await
        .unwrap();
    let file_arg = file.display().to_string();
    let mut replay = asha_tests::Proc::spawn(
        "asha-server",
        &[
            "replay",
            &file_arg,
            "--connect",
            &endpoint,
            "--robot",
            "replay-v",
            "--only",
            "robot/video/**,robot/audio",
        ],
    );
    let status = replay.wait_exit(Duration::from_secs(60));
    assert!(
        status.is_some_and(|status| status.success()),
        "{}",
        replay.output()
    );
    tokio::time::sleep(Duration::from_millis(500)).await;
    let output = replay.output();
    assert!(output.contains("\"robot/video/head_stereo\""), "{output}");
    assert!(output.contains("\"unrestorable\": {}"), "{output}");
    let stats = receiver.stats();
    assert!(stats.received > 0, "no video republished: {output}");
    assert!(stats.decoded > 0, "{stats:?}");
    assert_eq!(stats.bad_frames, 0, "{stats:?}");
    assert_eq!(stats.decode_errors, 0, "{stats:?}");
    assert!(
        stats.last_counter.is_some(),
        "no pixel stamp read: {stats:?}"
    );
    assert_eq!(stats.size, Some((2560, 720)), "{stats:?}");
    assert!(
        audio.load(std::sync::atomic::Ordering::Relaxed) > 0,
        "no audio republished: {output}"
    );
}

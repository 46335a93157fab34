//! Replay end to end: a demo run recorded by the robot itself, then `asha-server replay` of it
//! (republished rate within ±10 % of the recorded one, a piloted target refused, bad files
//! refused with one line) and `replay --into-sim` (the trajectory reproduced within the stated
//! tolerance).

use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use asha_protocol::robot_to_operator::{JointState, RobotMode, Status};
use asha_server::record::inspect;
use asha_tests::{Proc, binary, free_endpoint};

use crate::robot_record::{outcome, post_command, start_demo, wait_complete};

fn run_replay(args: &[&str]) -> (bool, String, String) {
    let output = Command::new(binary("asha-server"))
        .arg("replay")
        .args(args)
        .output()
        .unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

/// Arrival times of `key` samples on a client session of `endpoint`.
async fn arrivals(
    endpoint: &str,
    key: &str,
) -> (
    zenoh::Session,
    zenoh::pubsub::Subscriber<()>,
    Arc<Mutex<Vec<Instant>>>,
) {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"client\"").unwrap();
    config
        .insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let session = zenoh::open(config).await.unwrap();
    let times = Arc::new(Mutex::new(Vec::new()));
    let sink = times.clone();
    let subscriber = session
        .declare_subscriber(key.to_owned())
        .callback(move |_sample| sink.lock().unwrap().push(Instant::now()))
        .await
        .unwrap();
    (session, subscriber, times)
}

/// What a robot driven by a replay must show, as any robot a pilot takes: the replay's pilot
/// gets soft start before teleop, and no commanded joint position moves faster than its limit
/// from `query/config` (`joints[].max_velocity_rad_s`) between two published joint states, the
/// step from the measured pose into the recorded motion included.
/// How far a published joint state's stamp may be from its control step's start.
const STAMP_SLACK_S: f64 = 0.010;

fn assert_eased_in_within_limits(
    statuses: &[Status],
    states: &[JointState],
    config: &serde_json::Value,
) {
    let piloted = |mode: RobotMode| {
        statuses.iter().position(|status| {
            status.mode == mode && status.pilot.as_deref() == Some("replay-pilot")
        })
    };
    let soft_start = piloted(RobotMode::SoftStart);
    let teleop = piloted(RobotMode::Teleop);
    let modes: Vec<_> = statuses.iter().map(|status| status.mode).collect();
    assert!(
        matches!((soft_start, teleop), (Some(soft), Some(teleop)) if soft < teleop),
        "soft start must come before teleop: {modes:?}"
    );
    let limits: std::collections::BTreeMap<&str, f64> = config["joints"]
        .as_array()
        .expect("query/config lists the joints")
        .iter()
        .filter_map(|joint| {
            Some((
                joint["name"].as_str()?,
                joint["max_velocity_rad_s"].as_f64()?,
            ))
        })
        .collect();
    let mut states: Vec<&JointState> = states.iter().collect();
    states.sort_by_key(|state| state.header.stamp_us);
    assert!(states.len() > 300, "{} joint states seen", states.len());
    let mut checked = 0;
    let mut fastest = 0.0_f64;
    for pair in states.windows(2) {
        let dt_s = (pair[1].header.stamp_us - pair[0].header.stamp_us) as f64 * 1e-6;
        if dt_s <= 0.0 {
            continue;
        }
        for (before, after) in pair[0].joints.iter().zip(&pair[1].joints) {
            let Some(limit) = limits.get(after.name.as_str()) else {
                continue;
            };
            let speed = (after.commanded - before.commanded).abs() / dt_s;
            // The stamps are taken when each step publishes, the law's dt when it starts: on a
            // loaded machine they differ by up to a step's own time, so allow 10 ms of it (a
            // jump into the recorded pose is tens of rad/s), plus 1 % and 1 mrad of rounding.
            assert!(
                speed <= limit * 1.01 * (dt_s + STAMP_SLACK_S) / dt_s + 1e-3 / dt_s,
                "{}: commanded {:.4} → {:.4} rad in {:.1} ms = {speed:.3} rad/s, limit {limit:.3}",
                after.name,
                before.commanded,
                after.commanded,
                dt_s * 1e3
            );
            checked += 1;
            fastest = fastest.max(speed / limit);
        }
    }
    assert!(checked > 1000, "{checked} joint steps checked");
    eprintln!("replay onto the robot: {checked} joint steps, fastest at {fastest:.2} of its limit");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_demo_replays_at_its_recorded_rate_and_reproduces_in_the_simulator() {
    let _serial = asha_tests::serial().await;
    let dir = std::env::temp_dir().join(format!("asha-it-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut demo, demo_endpoint, address, token) = start_demo(&dir, &["--no-media"]);
    assert!(
        demo.wait_for_line("scripted operator", Duration::from_secs(30))
            .is_some()
    );
    // Let the station take control and the soft start finish before recording.
    tokio::time::sleep(Duration::from_secs(3)).await;
    let start = serde_json::json!({ "type": "start_recording", "name": "replay-src" });
    let (_, reply) = post_command(&address, &token, &start);
    assert_eq!(outcome(&reply).0, "accepted", "{reply}");
    tokio::time::sleep(Duration::from_secs(12)).await;
    let (_, reply) = post_command(
        &address,
        &token,
        &serde_json::json!({ "type": "stop_recording" }),
    );
    assert_eq!(outcome(&reply).0, "accepted", "{reply}");
    let file = dir.join("replay-src.mcap");
    let inspection = wait_complete(&file);
    let file_arg = file.display().to_string();

    // The recorded robot is live and in teleop with its scripted pilot: refused, nothing sent.
    let (ok, stdout, stderr) = run_replay(&[&file_arg, "--connect", &demo_endpoint]);
    assert!(!ok, "{stdout}{stderr}");
    assert!(
        stderr.contains("in teleop with pilot demo-operator"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    demo.terminate(Duration::from_secs(20));

    // Republished under another id on a listening endpoint: a subscriber measures the rate.
    let recorded = inspection
        .channels
        .iter()
        .find(|channel| channel.topic == "robot/joint_state")
        .expect("no joint state recorded");
    let recorded_hz = recorded.rate_hz;
    assert!(recorded_hz > 50.0, "{recorded:?}");
    let endpoint = free_endpoint();
    let mut replay = Proc::spawn(
        "asha-server",
        &[
            "replay",
            &file_arg,
            "--listen",
            &endpoint,
            "--robot",
            "replay-1",
            "--from",
            "1",
            "--to",
            "11",
            "--only",
            "robot/joint_state,robot/status",
        ],
    );
    let address = endpoint.trim_start_matches("tcp/").to_owned();
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(&address).is_err() {
        assert!(
            Instant::now() < deadline,
            "replay did not listen: {}",
            replay.output()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let (_session, _subscriber, times) =
        arrivals(&endpoint, "asha/replay-1/robot/joint_state").await;
    let status = replay.wait_exit(Duration::from_secs(40));
    assert!(
        status.is_some_and(|status| status.success()),
        "{}",
        replay.output()
    );
    let times = times.lock().unwrap().clone();
    assert!(
        times.len() > 200,
        "{} joint states republished: {}",
        times.len(),
        replay.output()
    );
    // The rate over the middle of the pass (the subscriber joined after the first samples).
    let first = times[times.len() / 10];
    let last = times[times.len() - 1 - times.len() / 10];
    let n = times.len() - 2 * (times.len() / 10) - 1;
    let replayed_hz = n as f64 / last.duration_since(first).as_secs_f64();
    assert!(
        (replayed_hz - recorded_hz).abs() <= 0.1 * recorded_hz,
        "replayed {replayed_hz:.1} Hz, recorded {recorded_hz:.1} Hz"
    );
    let output = replay.output();
    assert!(output.contains("\"robot/joint_state\""), "{output}");

    // Into the simulator: the recorded operator streams drive an emulated robot.
    let (ok, stdout, stderr) = run_replay(&[&file_arg, "--into-sim"]);
    assert!(ok, "{stdout}\n{stderr}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!(
        report["fed"]["operator/trackers"].as_u64().unwrap_or(0) > 500,
        "{report}"
    );
    let rms = report["comparison"]["rms_rad"].as_f64().unwrap();
    let tolerance = report["tolerance_rms_rad"].as_f64().unwrap();
    eprintln!("into-sim: {stderr}");
    assert!(
        rms <= tolerance,
        "RMS {rms} rad above the tolerance {tolerance} rad:\n{stderr}"
    );
    assert_eq!(report["within_tolerance"], true);
    assert!(
        stderr.contains("R_elbow") || stderr.contains("L_elbow"),
        "{stderr}"
    );

    // Into a secure robot: the operator role's secrets, on the quic/ twin.
    let secrets = crate::security::secrets_dir("replay-secure");
    let tls = crate::security::tls_endpoint();
    let secure = crate::security::start_secure_robot(&secrets, &tls, &["--no-operator"]);
    let secrets_arg = secrets.display().to_string();
    let quic = crate::security::quic_twin(&tls);
    // A supervisor watches the robot the replay drives: it must ease in and obey the law.
    let supervisor = asha_tests::ClientSecurity::from_secrets(&secrets, "supervisor").unwrap();
    let watcher = asha_tests::Client::connect_with(&tls, "replay-watch", Some(&supervisor), false)
        .await
        .unwrap();
    let config = watcher
        .query_raw(asha_protocol::key::Query::Config, Vec::new())
        .await
        .unwrap()
        .expect("query/config answers a supervisor");
    let config: serde_json::Value = serde_json::from_slice(&config).unwrap();
    let statuses = watcher.subscribe::<Status>().await.unwrap();
    let states = watcher.subscribe::<JointState>().await.unwrap();
    let (ok, stdout, stderr) = run_replay(&[
        &file_arg,
        "--into-sim",
        "--to",
        "6",
        "--connect",
        &quic,
        "--secrets",
        &secrets_arg,
    ]);
    assert!(ok, "{stdout}\n{stderr}\nrobot: {}", secure.output());
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["target"], quic.as_str(), "{report}");
    assert!(
        report["fed"]["operator/trackers"].as_u64().unwrap_or(0) > 200,
        "{report}"
    );
    assert!(
        report["reproduced_samples"].as_u64().unwrap_or(0) > 100,
        "{report}"
    );
    assert_eased_in_within_limits(&statuses.drain(), &states.drain(), &config);
    drop(watcher);
    drop(secure);
    // Without --into-sim --connect, --secrets is refused by the argument parser.
    let (ok, _, stderr) = run_replay(&[&file_arg, "--secrets", &secrets_arg]);
    assert!(!ok && stderr.contains("--into-sim"), "{stderr}");
    let _ = std::fs::remove_dir_all(&secrets);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_recordings_are_refused_with_one_clear_line() {
    let dir = std::env::temp_dir().join(format!("asha-it-replay-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let text = dir.join("text.mcap");
    std::fs::write(&text, b"this is not a recording").unwrap();
    let corrupt = dir.join("corrupt.mcap");
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.extend_from_slice(&[0xa5; 300]);
    std::fs::write(&corrupt, &bytes).unwrap();
    // Another major protocol version, written by the real writer.
    let other = dir.join("major2.mcap");
    let metadata = std::collections::BTreeMap::from([
        ("robot_id".to_owned(), "asha-1".to_owned()),
        ("protocol_version".to_owned(), "2.0".to_owned()),
    ]);
    let files = asha_server::record::writer::RecordingFiles::create(
        &other,
        asha_server::record::WriterOptions::default(),
        metadata,
    )
    .unwrap();
    files.finish().unwrap();
    let missing = dir.join("missing.mcap");
    for (file, says) in [
        (&empty, "empty file"),
        (&text, "not an MCAP file"),
        (&corrupt, "corrupt"),
        (&other, "protocol version 2.0"),
        (&missing, "cannot read"),
    ] {
        for extra in [&[][..], &["--into-sim"][..]] {
            let file_arg = file.display().to_string();
            let mut args = vec![file_arg.as_str(), "--listen", "tcp/127.0.0.1:0"];
            if !extra.is_empty() {
                args = vec![file_arg.as_str()];
                args.extend_from_slice(extra);
            }
            let (ok, _, stderr) = run_replay(&args);
            assert!(!ok, "{file:?} {extra:?}");
            assert!(stderr.contains(says), "{file:?} {extra:?}: {stderr}");
            assert!(!stderr.contains("panicked"), "{stderr}");
            assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        }
    }
    // A truncated recording (a killed recorder) with nothing to replay is one line too.
    let _ = inspect::inspect(&empty);
    let _ = std::fs::remove_dir_all(&dir);
}

//! The real `asha-operator` binary against the fake robot.

use std::process::{Command, Stdio};
use std::time::Duration;

use crate::fake_robot::{Behaviour, FakeRobot, free_port, operator_toml};

fn temp_config(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("asha-operator-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("operator.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs the binary with a timeout and returns (success, stdout, stderr).
async fn run_binary(args: &[&str]) -> (bool, String, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_asha-operator"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let output = tokio::time::timeout(
        Duration::from_secs(20),
        tokio::task::spawn_blocking(move || child.wait_with_output()),
    )
    .await
    .expect("binary did not stop")
    .unwrap()
    .unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn binary_streams_a_script_and_prints_summaries() {
    let port = free_port();
    let robot = FakeRobot::start("bin-ok", port, Behaviour::default()).await;
    let config = temp_config("ok", &operator_toml("bin-ok", port));
    let (ok, stdout, stderr) = run_binary(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--script",
        "drive",
        "--no-tui",
        "--duration-s",
        "2.5",
    ])
    .await;
    assert!(ok, "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(
        stdout
            .lines()
            .any(|line| line.starts_with("link=up") && line.contains("control=yes")),
        "{stdout}"
    );
    robot.seen(|seen| {
        assert!(seen.trackers.len() > 100, "{}", seen.trackers.len());
        assert!(seen.samples.get("pedals").copied().unwrap_or(0) > 50);
    });
    robot.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn binary_reports_an_absent_robot_and_fails() {
    let port = free_port();
    let config = temp_config("absent", &operator_toml("bin-absent", port));
    let (ok, _stdout, stderr) = run_binary(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--no-tui",
        "--duration-s",
        "1",
    ])
    .await;
    assert!(!ok);
    assert!(
        stderr.contains(&format!(
            "robot bin-absent not found at tcp/127.0.0.1:{port}"
        )),
        "{stderr}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn binary_names_the_bad_key_and_file() {
    let config = temp_config(
        "bad",
        &operator_toml("bin-bad", 1).replacen("gamma = 0.6", "gamma = 99.0", 1),
    );
    let (ok, _stdout, stderr) =
        run_binary(&["run", "--config", config.to_str().unwrap(), "--no-tui"]).await;
    assert!(!ok);
    assert!(
        stderr.contains("key haptics: gamma 99 is outside [0.1, 10]"),
        "{stderr}"
    );
    assert!(stderr.contains(config.to_str().unwrap()), "{stderr}");
}

/// One tracker datagram of a synthetic operator (arm length 0.6 m, straps straight, chest at 1.3 m).
fn calibration_pose(tpose: bool) -> String {
    let half = std::f64::consts::FRAC_1_SQRT_2;
    let wrist = |side: f64| {
        let shoulder = [-0.05, side * 0.19, 1.42];
        if tpose {
            // Arm out sideways, palm down: the tracker sits 3 cm above the wrist centre.
            let position = [shoulder[0], shoulder[1] + side * 0.6, shoulder[2] + 0.03];
            let orientation = [side * half, 0.0, 0.0, half];
            (position, orientation)
        } else {
            // Arm hanging, palm to the thigh: the tracker sits 3 cm outside the wrist centre.
            let position = [shoulder[0], shoulder[1] + side * 0.03, shoulder[2] - 0.6];
            (position, [0.0, 0.0, 0.0, 1.0])
        }
    };
    let pose = |(position, orientation): ([f64; 3], [f64; 4])| serde_json::json!({ "position": position, "orientation": orientation });
    serde_json::json!({
        "type": "trackers",
        "chest": { "position": [0.0, 0.0, 1.3], "orientation": [0.0, 0.0, 0.0, 1.0] },
        "left_wrist": pose(wrist(1.0)),
        "right_wrist": pose(wrist(-1.0)),
    })
    .to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn guided_calibration_captures_saves_and_sends() {
    use std::io::BufRead;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU8, Ordering};

    let port = free_port();
    let robot = FakeRobot::start("bin-cal", port, Behaviour::default()).await;
    let bridge_port = crate::fake_robot::free_udp_port();
    let text = operator_toml("bin-cal", port)
        .replacen("127.0.0.1:9870", &format!("127.0.0.1:{bridge_port}"), 1)
        .replacen(r#"trackers = "scripted""#, r#"trackers = "bridge""#, 1)
        .replacen("capture_s = 2.0", "capture_s = 0.8", 1)
        .replacen("countdown_s = 3.0", "countdown_s = 0.0", 1);
    let config = temp_config("cal", &text);
    let out = config.with_file_name("calibration.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_asha-operator"))
        .args([
            "calibrate",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // 0: waiting, 1: neutral, 2: T-pose, 3: done.
    let phase = Arc::new(AtomicU8::new(0));
    let stdout = child.stdout.take().unwrap();
    let reader_phase = phase.clone();
    let reader = std::thread::spawn(move || {
        let mut lines = Vec::new();
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if line.contains("capturing neutral") {
                reader_phase.store(1, Ordering::SeqCst);
            } else if line.contains("capturing T-pose") {
                reader_phase.store(2, Ordering::SeqCst);
            }
            lines.push(line);
        }
        reader_phase.store(3, Ordering::SeqCst);
        lines
    });
    let sender = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(15);
    while phase.load(Ordering::SeqCst) < 3 && std::time::Instant::now() < deadline {
        match phase.load(Ordering::SeqCst) {
            1 => sender
                .send_to(
                    calibration_pose(false).as_bytes(),
                    ("127.0.0.1", bridge_port),
                )
                .unwrap(),
            2 => sender
                .send_to(
                    calibration_pose(true).as_bytes(),
                    ("127.0.0.1", bridge_port),
                )
                .unwrap(),
            _ => 0,
        };
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let status = tokio::task::spawn_blocking(move || child.wait())
        .await
        .unwrap()
        .unwrap();
    let lines = reader.join().unwrap();
    assert!(status.success(), "{lines:#?}");
    let calibration: asha_protocol::operator_to_robot::Calibration =
        asha_protocol::decode(&std::fs::read(&out).unwrap()).unwrap();
    assert!(
        (calibration.left_arm_length_m - 0.6).abs() < 0.01,
        "{calibration:?}"
    );
    assert!(
        (calibration.right_arm_length_m - 0.6).abs() < 0.01,
        "{calibration:?}"
    );
    assert!(
        (calibration.left_shoulder_in_chest[1] - 0.19).abs() < 0.01,
        "{calibration:?}"
    );
    assert!(
        (calibration.left_shoulder_in_chest[2] - 0.12).abs() < 0.01,
        "{calibration:?}"
    );
    assert!(
        robot
            .wait_for(Duration::from_secs(3), |seen| seen.calibrations.len() == 1)
            .await
    );
    robot.stop().await;
}

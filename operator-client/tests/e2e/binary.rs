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

//! The dashboard in a real browser: `asha-server demo` spawned on 127.0.0.1, headless Chromium
//! driven by `tests/browser/dashboard.mjs` (Node, the DevTools protocol over a pipe): the page
//! goes live, joint values change, the 3D canvas is not blank, the grasp detector's rectangles
//! are drawn over the camera preview, a viewer's e-stop click is
//! refused and a supervisor's puts the robot in e-stop. `.ci/run` installs chromium and node
//! (scripts/setup.sh).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use asha_tests::{Proc, binary, free_endpoint};

fn value_after<'a>(stdout: &'a str, marker: &str) -> Option<&'a str> {
    stdout
        .lines()
        .find(|line| line.contains(marker))
        .and_then(|line| line.split_whitespace().last())
}

#[test]
fn the_dashboard_goes_live_in_a_browser_and_only_a_supervisor_can_e_stop() {
    let _serial = asha_tests::serial_blocking();
    let dir = std::env::temp_dir().join(format!("asha-it-dashboard-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (stdout_path, stderr_path) = (dir.join("stdout.txt"), dir.join("stderr.txt"));
    let child = Command::new(binary("asha-server"))
        .args(["demo", "--listen", &free_endpoint(), "--duration-s", "150"])
        .args(["--dashboard-listen", "127.0.0.1:0"])
        .env("RUST_LOG", "info,zenoh=warn")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&stdout_path).unwrap())
        .stderr(std::fs::File::create(&stderr_path).unwrap())
        .spawn()
        .expect("spawning asha-server demo");
    let _demo = Proc {
        child,
        log: stderr_path.clone(),
    };
    let started = Instant::now();
    let (url, viewer, supervisor) = loop {
        let stdout =
            String::from_utf8_lossy(&std::fs::read(&stdout_path).unwrap_or_default()).into_owned();
        let url = stdout.lines().find(|line| line.starts_with("http://"));
        let viewer = value_after(&stdout, "viewer token");
        let supervisor = value_after(&stdout, "supervisor token");
        if let (Some(url), Some(viewer), Some(supervisor)) = (url, viewer, supervisor) {
            break (url.to_owned(), viewer.to_owned(), supervisor.to_owned());
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the demo printed no dashboard URL and tokens:\n{stdout}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("browser/dashboard.mjs");
    let output = Command::new("node")
        .arg(&script)
        .args([&url, &viewer, &supervisor])
        .arg(dir.join("dashboard.png"))
        .output()
        .expect("running node (scripts/setup.sh installs nodejs and chromium for the tests)");
    let printed = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success() && printed.contains("10 passed, 0 failed"),
        "{printed}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

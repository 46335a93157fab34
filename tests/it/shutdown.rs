//! The end of a demo as the user sees it: the arms park, then every bus reports torque off
//! (read back from the servos) and every Maestro its pulses off, on the demo's standard output.

use std::process::{Command, Stdio};
use std::time::Duration;

use asha_tests::{Proc, binary, free_endpoint};

#[test]
fn the_demo_parks_the_arms_then_reports_torque_off_per_bus_when_it_ends() {
    let _serial = asha_tests::serial_blocking();
    let dir = std::env::temp_dir().join(format!("asha-it-shutdown-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (stdout_path, stderr_path) = (dir.join("stdout.txt"), dir.join("stderr.txt"));
    let endpoint = free_endpoint();
    let child = Command::new(binary("asha-server"))
        .args(["demo", "--listen", &endpoint, "--duration-s", "8"])
        .env("RUST_LOG", "info,zenoh=warn")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&stdout_path).unwrap())
        .stderr(std::fs::File::create(&stderr_path).unwrap())
        .spawn()
        .expect("spawning asha-server demo");
    let mut demo = Proc {
        child,
        log: stderr_path.clone(),
    };
    // 8 s of demo, at most 5 s of parking, then the workers stop.
    let status = demo
        .wait_exit(Duration::from_secs(60))
        .expect("the demo ends by itself");
    let stdout = std::fs::read_to_string(&stdout_path).unwrap();
    let stderr = std::fs::read_to_string(&stderr_path).unwrap();
    assert!(status.success(), "{stdout}\n{stderr}");
    let torque_off = stdout
        .lines()
        .filter(|line| line.contains(": torque off on all") && line.ends_with("servos (read back)"))
        .count();
    let pulses_off = stdout
        .lines()
        .filter(|line| line.contains(": pulses off on"))
        .count();
    assert_eq!(torque_off, 4, "one line per Feetech bus:\n{stdout}");
    assert_eq!(pulses_off, 5, "one line per Maestro board:\n{stdout}");
    assert!(
        stdout.contains("asha demo: stopped; every device confirmed torque off or pulses off"),
        "{stdout}"
    );
    assert!(
        stderr.contains("shutdown: the arms are parked"),
        "the arms park before torque goes off:\n{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

//! The assembled server with its in-process emulators: faults injected on the bus reach the
//! safety law and the status stream.

use std::time::{Duration, Instant};

use asha_protocol::robot_to_operator::Status;

use super::*;

fn free_endpoint() -> String {
    crate::transport::free_loopback_endpoint().unwrap()
}

fn status(server: &RobotServer) -> Option<Status> {
    asha_protocol::decode(&server.replies_status()).ok()
}

fn wait_status(server: &RobotServer, what: &str, check: impl Fn(&Status) -> bool) -> Status {
    let deadline = Instant::now() + Duration::from_secs(15);
    while Instant::now() < deadline {
        if let Some(status) = status(server).filter(|status| check(status)) {
            return status;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!(
        "timed out waiting for {what}: last status {:?}",
        status(server)
    );
}

fn set_temperature(server: &RobotServer, bus: &str, id: u8, celsius: f64) {
    let (_, emulator) = server
        .emulation
        .as_ref()
        .unwrap()
        .feetech()
        .iter()
        .find(|(name, _)| name == bus)
        .unwrap();
    emulator
        .lock()
        .unwrap()
        .servo_mut(id)
        .unwrap()
        .set_temperature(celsius);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_overheating_servo_disables_its_joint_and_is_reported_until_it_cools() {
    let mut config = RobotConfig::builtin_demo().unwrap();
    config.zenoh.listen = vec![free_endpoint()];
    let server = RobotServer::start(config, crate::app::shutdown::Shutdown::new())
        .await
        .unwrap();
    wait_status(&server, "a first status", |_| true);
    // R_elbow_pitch_joint is servo 4 on R_rs485; the critical temperature is 70 °C.
    set_temperature(&server, "R_rs485", 4, 78.0);
    let hot = wait_status(&server, "an elbow fault", |status| {
        status
            .faults
            .iter()
            .any(|fault| fault.source.as_deref() == Some("R_elbow_pitch_joint"))
    });
    let fault = hot
        .faults
        .iter()
        .find(|fault| fault.source.as_deref() == Some("R_elbow_pitch_joint"))
        .unwrap();
    assert!(
        ["overheat", "driver_fault"].contains(&fault.code.as_str()),
        "{fault:?}"
    );
    // The other joints are not affected.
    assert!(
        hot.faults
            .iter()
            .all(|fault| fault.source.as_deref() == Some("R_elbow_pitch_joint")),
        "{:?}",
        hot.faults
    );
    // It stays reported while the servo stays hot.
    std::thread::sleep(Duration::from_millis(500));
    let still = status(&server).unwrap();
    assert!(
        still
            .faults
            .iter()
            .any(|fault| fault.source.as_deref() == Some("R_elbow_pitch_joint")),
        "{:?}",
        still.faults
    );
    set_temperature(&server, "R_rs485", 4, 35.0);
    // Recovery needs the temperature below the threshold minus hysteresis, then a cooldown.
    wait_status(&server, "the fault to clear", |status| {
        status.faults.is_empty()
    });
    server.shutdown();
}

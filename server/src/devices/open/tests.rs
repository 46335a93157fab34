//! Tests of the `hardware` module.

use std::sync::atomic::AtomicBool;

use super::*;
use crate::devices::servo::driver::DriverOptions;
use crate::devices::servo::{ServoId, ServoTicks};
use crate::devices::transmission::JointTransmission;
use crate::sim::clock::{ManualClock, RealClock};
use crate::sim::pty::{PtyLink, serve_feetech};

fn shipped() -> HardwareConfig {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/hardware.toml");
    HardwareConfig::load(&file).unwrap().with_all_emulated()
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("asha-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn emulated_buses_start_and_report_joint_angles_at_zero() {
    let hardware = shipped();
    let clock: Arc<dyn SimClock> = Arc::new(ManualClock::new());
    for bus in &hardware.buses {
        let mut opened = open_bus(&hardware, bus, clock.clone()).unwrap();
        let report = opened.driver.start().unwrap();
        assert!(report.offline.is_empty(), "{}: {report:?}", bus.name);
        opened.driver.read_states().unwrap();
        for joint in hardware
            .joints
            .iter()
            .filter(|joint| joint.servo.bus == bus.name)
        {
            let state = opened.driver.state(joint.servo.spec.id).unwrap();
            assert!(
                joint.transmission.to_angle(state.position).abs() < 1e-9,
                "{}",
                joint.name
            );
        }
    }
}

#[test]
fn calibrate_zero_records_offsets_from_the_emulator() {
    let dir = temp_dir("calibrate");
    let hardware_file = dir.join("hardware.toml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/hardware.toml"),
    )
    .unwrap()
    .lines()
    .map(|line| {
        if line.starts_with("path = ") {
            "path = \"emulated\""
        } else {
            line
        }
    })
    .collect::<Vec<_>>()
    .join("\n");
    std::fs::write(&hardware_file, text).unwrap();
    let out = dir.join("calibration.toml");
    let offsets = calibrate_zero(&hardware_file, &out, Arc::new(ManualClock::new())).unwrap();
    // 13 servos per arm: 4 arm joints + wrist yaw + 2 wrist motors + 6 fingers.
    assert_eq!(offsets.len(), 26);
    let hardware = HardwareConfig::load(&hardware_file).unwrap();
    let calibrated = crate::config::hardware::apply_calibration(&hardware, &out).unwrap();
    assert_eq!(calibrated, hardware);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn maestro_pressure_rises_when_a_finger_closes_on_the_virtual_object() {
    let hardware = shipped();
    let world = World::new();
    let clock: Arc<dyn SimClock> = Arc::new(ManualClock::new());
    let bus_config = hardware
        .buses
        .iter()
        .find(|bus| bus.name == "R_ttl")
        .unwrap();
    let mut bus = open_bus(&hardware, bus_config, clock.clone()).unwrap();
    bus.driver.start().unwrap();
    let board_config = hardware
        .maestros
        .iter()
        .find(|board| board.name == "R_a")
        .unwrap();
    let mut board = open_maestro(&hardware, board_config, &world, clock.clone()).unwrap();
    let index = hardware
        .joints
        .iter()
        .find(|joint| joint.name == "R_index_proximal_joint")
        .unwrap();
    let transmission: JointTransmission = index.transmission;
    let pad = crate::devices::maestro::Channel::analog(0).unwrap();
    let pot = crate::devices::maestro::Channel::analog(5).unwrap();
    let mut readings = Vec::new();
    for target_deg in [0.0f64, 30.0, 50.0, 70.0] {
        let goal = transmission.to_ticks(target_deg.to_radians()).unwrap();
        for _ in 0..300 {
            bus.driver.step(&[(index.servo.spec.id, goal)]).unwrap();
            clock.sleep_until(clock.now() + std::time::Duration::from_millis(2));
            let state = bus.driver.state(index.servo.spec.id).unwrap();
            world.set_joint_angle(&index.name, transmission.to_angle(state.position));
        }
        let mut values = [0u16; 2];
        board.driver.read_analog(&[pad, pot], &mut values).unwrap();
        readings.push(values);
    }
    let pressures: Vec<u16> = readings.iter().map(|values| values[0]).collect();
    let pots: Vec<u16> = readings.iter().map(|values| values[1]).collect();
    assert_eq!(pressures[0], crate::sim::world::PAD_REST_RAW);
    assert_eq!(pressures[1], crate::sim::world::PAD_REST_RAW);
    assert!(
        pressures[2] > pressures[1] && pressures[3] > pressures[2],
        "{pressures:?}"
    );
    assert!(pots.windows(2).all(|pair| pair[1] > pair[0]), "{pots:?}");
    assert_eq!(pots[0], 100);
}

#[test]
fn real_driver_runs_against_the_emulator_over_a_pty() {
    let dir = temp_dir("pty-driver");
    let link = dir.join("ttyFEETECH");
    let ids: Vec<ServoId> = (1..=6).map(|raw| ServoId::new(raw).unwrap()).collect();
    let emulator = Arc::new(Mutex::new(FeetechBusEmulator::with_servos(
        1_000_000,
        crate::devices::servo::Series::Sts,
        ids.iter().copied(),
    )));
    let mut pty = PtyLink::create(&link).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let emulator = emulator.clone();
        let stop = stop.clone();
        std::thread::spawn(move || serve_feetech(&mut pty, &emulator, &RealClock::new(), &stop))
    };
    let specs: Vec<ServoSpec> = ids
        .iter()
        .map(|&id| ServoSpec {
            id,
            series: crate::devices::servo::Series::Sts,
        })
        .collect();
    let options = DriverOptions {
        timeout_margin: std::time::Duration::from_millis(20),
        ..DriverOptions::default()
    };
    let mut driver = FeetechBus::open(link.to_str().unwrap(), 1_000_000, &specs, options).unwrap();
    let report = driver.start().unwrap();
    assert_eq!(report.online.len(), 6);
    let goals: Vec<(ServoId, ServoTicks)> = ids
        .iter()
        .map(|&id| (id, ServoTicks::new(2500).unwrap()))
        .collect();
    let started = std::time::Instant::now();
    let n_cycles = 100;
    for _ in 0..n_cycles {
        driver.step(&goals).unwrap();
    }
    let per_cycle = started.elapsed() / n_cycles;
    // Wire model: 8+6·3 = 26 B write + 14 B request + 6·17 B replies = 142 B = 1.42 ms.
    assert!(
        per_cycle >= std::time::Duration::from_micros(1400),
        "{per_cycle:?}"
    );
    assert!(driver.states().iter().all(|state| state.fresh));
    std::thread::sleep(std::time::Duration::from_millis(300));
    driver.read_states().unwrap();
    for state in driver.states() {
        assert!((state.position.get() - 2500).abs() <= 2, "{state:?}");
    }
    driver.stop().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    server.join().unwrap().unwrap();
    assert!(
        emulator
            .lock()
            .unwrap()
            .servos()
            .iter()
            .all(|servo| !servo.torque_enabled())
    );
    assert!(std::fs::symlink_metadata(&link).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

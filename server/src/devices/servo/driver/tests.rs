//! Tests of the `driver` module.

use std::sync::{Arc, Mutex};

use super::*;
use crate::sim::clock::{ManualClock, SimClock};
use crate::sim::feetech::{EmulatedLink, Faults, FeetechBusEmulator, SharedFeetechBus};

fn id(raw: u8) -> ServoId {
    ServoId::new(raw).unwrap()
}

struct Rig {
    bus: FeetechBus,
    emulator: SharedFeetechBus,
    clock: Arc<ManualClock>,
}

fn rig(servos: &[(u8, Series)]) -> Rig {
    let mut emulator = FeetechBusEmulator::new(DEFAULT_BAUD);
    for &(raw, series) in servos {
        emulator.add_servo(id(raw), series);
    }
    let emulator = Arc::new(Mutex::new(emulator));
    let clock = Arc::new(ManualClock::new());
    let link = EmulatedLink::new(emulator.clone(), clock.clone());
    let specs: Vec<ServoSpec> = servos
        .iter()
        .map(|&(raw, series)| ServoSpec {
            id: id(raw),
            series,
        })
        .collect();
    let bus = FeetechBus::with_link(Box::new(link), &specs, DriverOptions::default()).unwrap();
    Rig {
        bus,
        emulator,
        clock,
    }
}

fn sts_arm(n: u8) -> Vec<(u8, Series)> {
    (1..=n).map(|raw| (raw, Series::Sts)).collect()
}

#[test]
fn start_enables_torque_and_holds_present_position() {
    let mut rig = rig(&[(1, Series::Sts), (2, Series::Smcl), (3, Series::Scs)]);
    rig.emulator
        .lock()
        .unwrap()
        .servo_mut(1)
        .unwrap()
        .set_position(1234.0);
    let report = rig.bus.start().unwrap();
    assert_eq!(report.online, vec![id(1), id(2), id(3)]);
    let emulator = rig.emulator.lock().unwrap();
    let servo = emulator.servo(1).unwrap();
    assert!(servo.torque_enabled());
    assert_eq!(servo.goal_position(), 1234);
    assert_eq!(rig.bus.state(id(1)).unwrap().position.get(), 1234);
}

#[test]
fn start_reports_missing_servos_offline() {
    let mut rig = rig(&[(1, Series::Sts), (2, Series::Sts)]);
    rig.emulator.lock().unwrap().servo_mut(2).unwrap().dead = true;
    let report = rig.bus.start().unwrap();
    assert_eq!((report.online, report.offline), (vec![id(1)], vec![id(2)]));
    assert!(!rig.bus.health(id(2)).unwrap().online);
}

#[test]
fn goals_move_mixed_series_servos() {
    let mut rig = rig(&[(1, Series::Sts), (2, Series::Smcl), (3, Series::Scs)]);
    rig.bus.start().unwrap();
    let goals = [
        (id(1), ServoTicks::new(3000).unwrap()),
        (id(2), ServoTicks::new(1000).unwrap()),
        (id(3), ServoTicks::new(700).unwrap()),
    ];
    for _ in 0..400 {
        rig.bus.step(&goals).unwrap();
        rig.clock.advance(Duration::from_millis(2));
    }
    for (servo_id, goal) in goals {
        let state = rig.bus.state(servo_id).unwrap();
        assert!(state.fresh);
        assert!((state.position.get() - goal.get()).abs() <= 1, "{state:?}");
        assert!(!state.moving);
    }
    // SCS has no SYNC_READ: one sync read plus one READ per cycle.
    let stats = rig.bus.stats();
    assert_eq!(stats.retries, 0);
}

#[test]
fn goals_are_clamped_to_angle_limits() {
    let mut rig = rig(&[(1, Series::Sts)]);
    rig.emulator
        .lock()
        .unwrap()
        .servo_mut(1)
        .unwrap()
        .set_angle_limits(1000, 3000);
    rig.bus.start().unwrap();
    rig.bus
        .write_goals(&[(id(1), ServoTicks::new(3500).unwrap())])
        .unwrap();
    assert_eq!(
        rig.emulator
            .lock()
            .unwrap()
            .servo(1)
            .unwrap()
            .goal_position(),
        3000
    );
}

#[test]
fn goal_speed_is_written_with_position() {
    let mut rig = rig(&[(1, Series::Sts)]);
    rig.bus.start().unwrap();
    rig.bus
        .write_goals_with_speed(&[(id(1), ServoTicks::new(3000).unwrap(), 500)])
        .unwrap();
    let emulator = rig.emulator.lock().unwrap();
    let regs = emulator.servo(1).unwrap().registers();
    assert_eq!(&regs[42..48], &[0xB8, 0x0B, 0, 0, 0xF4, 0x01]);
}

#[test]
fn state_fields_are_decoded() {
    let mut rig = rig(&[(1, Series::Sts)]);
    {
        let mut emulator = rig.emulator.lock().unwrap();
        let servo = emulator.servo_mut(1).unwrap();
        servo.set_supply_voltage(12.1);
        servo.set_temperature(35.0);
    }
    rig.bus.read_states().unwrap();
    let state = rig.bus.state(id(1)).unwrap();
    assert_eq!((state.voltage_v, state.temperature_c), (12.1, 35));
    assert_eq!(state.position.get(), 2048);
}

#[test]
fn one_percent_dropped_replies_keep_every_joint_fresh() {
    let mut rig = rig(&sts_arm(14));
    rig.bus.start().unwrap();
    rig.emulator.lock().unwrap().set_faults(Faults {
        drop_reply: 0.01,
        ..Faults::default()
    });
    let mut worst_age = 0;
    for _ in 0..2000 {
        rig.bus.read_states().unwrap();
        for state in rig.bus.states() {
            worst_age = worst_age.max(state.age_cycles);
        }
    }
    assert!(worst_age <= 1, "worst age {worst_age} cycles");
    assert!(rig.bus.stats().retries > 50);
    assert!(rig.emulator.lock().unwrap().stats().dropped > 200);
    assert!(
        rig.bus
            .servos()
            .all(|spec| rig.bus.health(spec.id).unwrap().online)
    );
}

#[test]
fn corrupted_replies_are_counted_and_retried() {
    let mut rig = rig(&sts_arm(6));
    rig.bus.start().unwrap();
    rig.emulator.lock().unwrap().set_faults(Faults {
        corrupt_reply: 0.05,
        ..Faults::default()
    });
    let mut worst_age = 0;
    for _ in 0..500 {
        rig.bus.read_states().unwrap();
        for state in rig.bus.states() {
            worst_age = worst_age.max(state.age_cycles);
        }
    }
    assert!(worst_age <= 1);
    assert!(
        rig.bus.stats().checksum_errors > 20,
        "{:?}",
        rig.bus.stats()
    );
}

#[test]
fn dead_servo_is_flagged_and_does_not_stall_the_others() {
    let mut rig = rig(&sts_arm(14));
    rig.bus.start().unwrap();
    let clock = rig.clock.clone();
    let cycle_time = |rig: &mut Rig| {
        let before = clock.now();
        rig.bus.step(&[]).unwrap();
        clock.now() - before
    };
    let healthy = cycle_time(&mut rig);
    rig.emulator.lock().unwrap().servo_mut(5).unwrap().dead = true;
    for _ in 0..3 {
        cycle_time(&mut rig);
    }
    let health = *rig.bus.health(id(5)).unwrap();
    assert!(!health.online);
    assert!(health.timeouts >= 3);
    let mut worst = Duration::ZERO;
    for _ in 0..40 {
        worst = worst.max(cycle_time(&mut rig));
        for state in rig.bus.states() {
            assert_eq!(state.fresh, state.id != id(5));
        }
    }
    // Once offline, the dead servo costs nothing per cycle (only a probe every 50 cycles).
    assert!(
        worst <= healthy + Duration::from_micros(50),
        "{worst:?} vs {healthy:?}"
    );
    // It comes back when it answers again.
    rig.emulator.lock().unwrap().servo_mut(5).unwrap().dead = false;
    for _ in 0..50 {
        rig.bus.read_states().unwrap();
    }
    assert!(rig.bus.health(id(5)).unwrap().online);
    assert!(rig.bus.state(id(5)).unwrap().fresh);
}

#[test]
fn dead_scs_servo_is_flagged_too() {
    let mut rig = rig(&[(1, Series::Sts), (2, Series::Scs)]);
    rig.bus.start().unwrap();
    rig.emulator.lock().unwrap().servo_mut(2).unwrap().dead = true;
    for _ in 0..3 {
        rig.bus.read_states().unwrap();
    }
    assert!(!rig.bus.health(id(2)).unwrap().online);
    assert!(rig.bus.state(id(1)).unwrap().fresh);
}

#[test]
fn overheating_servo_is_flagged() {
    let mut rig = rig(&sts_arm(3));
    rig.bus.start().unwrap();
    rig.emulator
        .lock()
        .unwrap()
        .servo_mut(2)
        .unwrap()
        .set_temperature(78.0);
    rig.bus.read_states().unwrap();
    let health = rig.bus.health(id(2)).unwrap();
    assert!(health.overheated);
    assert!(health.last_error.contains(ErrorFlags::OVERHEAT));
    assert_eq!(health.temperature_c, Some(78));
    assert!(!rig.bus.health(id(1)).unwrap().overheated);
    // The error byte is data: the servo stays online and fresh.
    assert!(health.online);
    assert!(rig.bus.state(id(2)).unwrap().fresh);
}

#[test]
fn injected_error_bits_are_reported() {
    let mut rig = rig(&sts_arm(2));
    rig.emulator
        .lock()
        .unwrap()
        .servo_mut(1)
        .unwrap()
        .forced_error = ErrorFlags::OVERCURRENT;
    rig.bus.read_states().unwrap();
    let health = rig.bus.health(id(1)).unwrap();
    assert!(health.last_error.contains(ErrorFlags::OVERCURRENT));
    assert_eq!(health.error_replies, 1);
}

#[test]
fn stop_switches_torque_off_even_after_errors() {
    let mut rig = rig(&sts_arm(4));
    rig.bus.start().unwrap();
    rig.emulator.lock().unwrap().servo_mut(3).unwrap().dead = true;
    for _ in 0..5 {
        rig.bus.read_states().unwrap();
    }
    assert!(matches!(
        rig.bus.ping(id(3)),
        Err(DriverError::Timeout { .. })
    ));
    rig.bus.stop().unwrap();
    let emulator = rig.emulator.lock().unwrap();
    for raw in [1, 2, 4] {
        assert!(!emulator.servo(raw).unwrap().torque_enabled());
    }
}

#[test]
fn unknown_and_duplicate_servos_are_rejected() {
    let mut rig = rig(&sts_arm(1));
    assert!(matches!(
        rig.bus.write_goals(&[(id(9), ServoTicks::new(1).unwrap())]),
        Err(DriverError::UnknownServo(_))
    ));
    let clock: Arc<dyn SimClock> = Arc::new(ManualClock::new());
    let link = EmulatedLink::new(rig.emulator.clone(), clock);
    let spec = ServoSpec {
        id: id(1),
        series: Series::Sts,
    };
    assert!(matches!(
        FeetechBus::with_link(Box::new(link), &[spec, spec], DriverOptions::default()),
        Err(DriverError::DuplicateServo(_))
    ));
}

#[test]
fn fourteen_servo_cycle_matches_wire_time_model() {
    let mut rig = rig(&sts_arm(14));
    rig.bus.start().unwrap();
    let goals: Vec<(ServoId, ServoTicks)> = (1..=14)
        .map(|raw| (id(raw), ServoTicks::new(2048).unwrap()))
        .collect();
    let before = rig.clock.now();
    rig.bus.step(&goals).unwrap();
    let cycle = rig.clock.now() - before;
    // 50 B sync write + 22 B sync read + 14 × 17 B replies = 310 B = 3.10 ms at 1 Mbps.
    assert_eq!(cycle, Duration::from_micros(3100));
}

//! Tests of the `feetech` module.

use super::*;
use crate::devices::servo::packet::tests::hex;

fn id(raw: u8) -> ServoId {
    ServoId::new(raw).unwrap()
}

fn bus(series: Series, ids: &[u8]) -> FeetechBusEmulator {
    FeetechBusEmulator::with_servos(1_000_000, series, ids.iter().map(|&raw| id(raw)))
}

/// Sends `request` at t = 0 and returns the concatenated reply bytes.
fn exchange(bus: &mut FeetechBusEmulator, request: &str) -> Vec<u8> {
    let mut replies = Vec::new();
    let end = bus.time() + wire_time(hex(request).len(), bus.baud());
    bus.receive(&hex(request), end, &mut replies);
    replies.into_iter().flat_map(|reply| reply.bytes).collect()
}

fn check(bus: &mut FeetechBusEmulator, request: &str, expected_reply: &str) {
    assert_eq!(
        exchange(bus, request),
        hex(expected_reply),
        "reply to {request}"
    );
}

#[test]
fn e1_ping_gets_e2_reply() {
    check(
        &mut bus(Series::Sts, &[1]),
        "FF FF 01 02 01 FB",
        "FF FF 01 02 00 FC",
    );
}

#[test]
fn e4_read_position_gets_e4r() {
    let mut bus = bus(Series::Sts, &[1]);
    bus.servo_mut(1).unwrap().set_position(2048.0);
    check(
        &mut bus,
        "FF FF 01 04 02 38 02 BE",
        "FF FF 01 04 00 00 08 F2",
    );
}

#[test]
fn e4e_error_bits_appear_in_the_status_byte() {
    let mut bus = bus(Series::Sts, &[1]);
    bus.servo_mut(1).unwrap().set_position(2048.0);
    bus.servo_mut(1).unwrap().forced_error = ErrorFlags::from_bits(0x24);
    check(
        &mut bus,
        "FF FF 01 04 02 38 02 BE",
        "FF FF 01 04 24 00 08 CE",
    );
}

#[test]
fn e9_scs_replies_big_endian() {
    let mut bus = bus(Series::Scs, &[3]);
    bus.servo_mut(3).unwrap().set_position(512.0);
    check(
        &mut bus,
        "FF FF 03 04 02 38 02 BC",
        "FF FF 03 04 00 02 00 F6",
    );
}

#[test]
fn e21_sync_read_replies_in_list_order() {
    let mut bus = bus(Series::Sts, &[2, 1]);
    bus.servo_mut(1).unwrap().set_position(2048.0);
    bus.servo_mut(2).unwrap().set_position(1000.0);
    check(
        &mut bus,
        "FF FF FE 06 82 38 04 01 02 3A",
        "FF FF 01 06 00 00 08 00 00 F0 FF FF 02 06 00 E8 03 00 00 0C",
    );
}

#[test]
fn sync_read_skips_absent_and_dead_servos() {
    let mut bus = bus(Series::Sts, &[1, 2]);
    bus.servo_mut(1).unwrap().set_position(2048.0);
    bus.servo_mut(2).unwrap().dead = true;
    check(
        &mut bus,
        "FF FF FE 07 82 38 04 01 02 07 32",
        "FF FF 01 06 00 00 08 00 00 F0",
    );
}

#[test]
fn scs_ignores_sync_read() {
    check(
        &mut bus(Series::Scs, &[1, 2]),
        "FF FF FE 06 82 38 04 01 02 3A",
        "",
    );
}

#[test]
fn e10_write_torque_gets_e10r_and_enables_torque() {
    let mut bus = bus(Series::Sts, &[1]);
    check(&mut bus, "FF FF 01 04 03 28 01 CE", "FF FF 01 02 00 FC");
    assert!(bus.servo(1).unwrap().torque_enabled());
}

#[test]
fn broadcast_write_and_action_send_no_reply() {
    let mut bus = bus(Series::Sts, &[1, 2]);
    check(&mut bus, "FF FF FE 04 03 28 01 D1", "");
    assert!(bus.servos().iter().all(VirtualServo::torque_enabled));
    check(&mut bus, "FF FF FE 02 05 FA", "");
}

#[test]
fn status_level_zero_answers_only_ping_and_read() {
    let mut bus = bus(Series::Sts, &[1]);
    check(&mut bus, "FF FF 01 04 03 08 00 EF", "");
    check(&mut bus, "FF FF 01 04 03 28 01 CE", "");
    check(&mut bus, "FF FF 01 02 01 FB", "FF FF 01 02 00 FC");
}

#[test]
fn e5_e6_reg_write_applies_on_action() {
    let mut bus = bus(Series::Sts, &[1]);
    check(
        &mut bus,
        "FF FF 01 09 04 2A 00 08 00 00 E8 03 D4",
        "FF FF 01 02 00 FC",
    );
    assert_eq!(bus.servo(1).unwrap().registers()[64], 1);
    assert_ne!(bus.servo(1).unwrap().goal_position(), 2048 + 1);
    check(&mut bus, "FF FF FE 02 05 FA", "");
    assert_eq!(bus.servo(1).unwrap().goal_position(), 2048);
    assert_eq!(bus.servo(1).unwrap().registers()[64], 0);
}

#[test]
fn e7_sync_write_sets_each_servos_goal() {
    let mut bus = bus(Series::Sts, &[1, 2, 3, 4]);
    check(
        &mut bus,
        "FF FF FE 20 83 2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 E8 03 03 00 08 00 00 E8 03 04 00 08 00 00 E8 03 58",
        "",
    );
    for raw in 1..=4 {
        assert_eq!(bus.servo(raw).unwrap().goal_position(), 2048);
    }
}

#[test]
fn e22_reset_replies_from_id_1() {
    let mut bus = bus(Series::Sts, &[0]);
    check(&mut bus, "FF FF 00 02 06 F7", "FF FF 01 02 00 FC");
    assert!(bus.servo(1).is_some());
}

#[test]
fn e26_id_change_takes_effect() {
    let mut bus = bus(Series::Sts, &[1]);
    check(&mut bus, "FF FF 01 04 03 05 02 F0", "FF FF 02 02 00 FB");
    assert!(bus.servo(1).is_none());
    check(&mut bus, "FF FF 02 02 01 FA", "FF FF 02 02 00 FB");
}

#[test]
fn e30_middle_calibration_makes_present_2048() {
    let mut bus = bus(Series::Sts, &[1]);
    bus.servo_mut(1).unwrap().set_position(3000.0);
    check(&mut bus, "FF FF 01 04 03 28 80 4F", "FF FF 01 02 00 FC");
    check(
        &mut bus,
        "FF FF 01 04 02 38 02 BE",
        "FF FF 01 04 00 00 08 F2",
    );
}

#[test]
fn wrong_baud_servo_is_deaf() {
    let mut bus = bus(Series::Sts, &[1]);
    check(&mut bus, "FF FF 01 04 03 06 04 ED", "FF FF 01 02 00 FC");
    check(&mut bus, "FF FF 01 02 01 FB", "");
}

#[test]
fn duplicate_ids_garble_the_reply() {
    let mut bus = bus(Series::Sts, &[1, 1]);
    let reply = exchange(&mut bus, "FF FF 01 02 01 FB");
    assert_ne!(reply, hex("FF FF 01 02 00 FC"));
}

#[test]
fn corrupt_frames_are_ignored() {
    check(&mut bus(Series::Sts, &[1]), "FF FF 01 02 01 FA", "");
}

#[test]
fn reply_waits_for_return_delay() {
    let mut bus = bus(Series::Sts, &[1]);
    bus.servo_mut(1).unwrap().set_return_delay(250);
    let mut replies = Vec::new();
    bus.receive(
        &hex("FF FF 01 02 01 FB"),
        Duration::from_micros(60),
        &mut replies,
    );
    assert_eq!(replies[0].start, Duration::from_micros(560));
    assert_eq!(replies[0].end(1_000_000), Duration::from_micros(620));
}

#[test]
fn servo_moves_to_goal_within_speed_limit() {
    let mut bus = bus(Series::Sts, &[1]);
    bus.servo_mut(1).unwrap().set_position(1000.0);
    // Torque on, then goal 3000 at speed 1000 steps/s.
    exchange(&mut bus, "FF FF 01 04 03 28 01 CE");
    let mut request = Vec::new();
    Instruction::Write {
        id: 1,
        addr: reg::GOAL_POSITION,
        data: &[0xB8, 0x0B, 0, 0, 0xE8, 0x03],
    }
    .encode_into(&mut request)
    .unwrap();
    let mut replies = Vec::new();
    bus.receive(&request, Duration::ZERO, &mut replies);
    bus.advance_to(Duration::from_millis(1000));
    let servo = bus.servo(1).unwrap();
    assert!(
        (servo.position() - 2000.0).abs() < 40.0,
        "{}",
        servo.position()
    );
    assert_eq!(servo.registers()[usize::from(reg::MOVING)], 1);
    bus.advance_to(Duration::from_millis(2500));
    let servo = bus.servo(1).unwrap();
    assert!((servo.position() - 3000.0).abs() < 1.0);
    assert_eq!(servo.registers()[usize::from(reg::MOVING)], 0);
}

#[test]
fn goal_is_clamped_to_angle_limits_unless_multi_turn() {
    let mut bus = bus(Series::Sts, &[1, 2]);
    bus.servo_mut(2).unwrap().set_angle_limits(0, 0);
    exchange(&mut bus, "FF FF FE 04 03 28 01 D1");
    let mut request = Vec::new();
    let mut builder =
        crate::devices::servo::packet::SyncWriteBuilder::new(&mut request, reg::GOAL_POSITION, 2);
    builder.push(1, &reg::STS_MAP.position_bytes(5000)).unwrap();
    builder.push(2, &reg::STS_MAP.position_bytes(5000)).unwrap();
    builder.finish();
    let mut replies = Vec::new();
    bus.receive(&request, Duration::ZERO, &mut replies);
    bus.advance_to(Duration::from_secs(5));
    assert!((bus.servo(1).unwrap().position() - 4095.0).abs() < 1.0);
    assert!((bus.servo(2).unwrap().position() - 5000.0).abs() < 1.0);
}

#[test]
fn overheat_sets_error_bit_and_unloads() {
    let mut bus = bus(Series::Sts, &[1]);
    exchange(&mut bus, "FF FF 01 04 03 28 01 CE");
    bus.servo_mut(1).unwrap().set_temperature(85.0);
    bus.advance_to(Duration::from_millis(10));
    let servo = bus.servo(1).unwrap();
    assert!(servo.error().contains(ErrorFlags::OVERHEAT));
    assert!(!servo.torque_enabled());
}

#[test]
fn fault_injection_drops_and_corrupts() {
    let mut bus = bus(Series::Sts, &[1]);
    bus.set_faults(Faults {
        drop_reply: 0.5,
        corrupt_reply: 0.5,
        ..Faults::default()
    });
    let mut n_ok = 0;
    for _ in 0..200 {
        if exchange(&mut bus, "FF FF 01 02 01 FB") == hex("FF FF 01 02 00 FC") {
            n_ok += 1;
        }
    }
    let stats = bus.stats();
    assert!(stats.dropped > 60 && stats.corrupted > 30, "{stats:?}");
    assert!(n_ok > 20 && n_ok < 100, "{n_ok}");
}

#[test]
fn emulated_link_paces_wire_time_on_manual_clock() {
    let clock = Arc::new(crate::sim::clock::ManualClock::new());
    let bus = Arc::new(Mutex::new(bus(Series::Sts, &[1])));
    let mut link = EmulatedLink::new(bus, clock.clone());
    let mut rx = [0u8; 16];
    let n = link
        .transact(
            &hex("FF FF 01 02 01 FB"),
            &mut rx,
            6,
            Duration::from_millis(5),
        )
        .unwrap();
    assert_eq!(&rx[..n], &hex("FF FF 01 02 00 FC")[..]);
    assert_eq!(clock.now(), Duration::from_micros(120));
    // A missing reply costs exactly the timeout.
    let n = link
        .transact(
            &hex("FF FF 07 02 01 F5"),
            &mut rx,
            6,
            Duration::from_millis(5),
        )
        .unwrap();
    assert_eq!(n, 0);
    assert_eq!(clock.now(), Duration::from_micros(5120));
}

#[test]
fn per_byte_corruption_flips_about_the_configured_share_of_reply_bytes() {
    let mut bus = bus(Series::Sts, &[1]);
    bus.set_faults(Faults {
        corrupt_byte: 0.01,
        ..Faults::default()
    });
    let clean = {
        let mut quiet = self::bus(Series::Sts, &[1]);
        exchange(&mut quiet, "FF FF 01 04 02 38 04 BC")
    };
    let mut differing = 0;
    let n_requests = 2000;
    for _ in 0..n_requests {
        let reply = exchange(&mut bus, "FF FF 01 04 02 38 04 BC");
        assert_eq!(reply.len(), clean.len(), "corruption keeps the length");
        differing += reply.iter().zip(&clean).filter(|(a, b)| a != b).count();
    }
    let stats = bus.stats();
    assert_eq!(stats.corrupted_bytes, differing as u64);
    let n_bytes = (n_requests * clean.len()) as f64;
    let share = differing as f64 / n_bytes;
    assert!((0.005..0.02).contains(&share), "share {share}");
}

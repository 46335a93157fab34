//! Tests of the `maestro` module.

use super::*;
use crate::devices::servo::packet::tests::hex;
use crate::sim::world::FixedInputs;

fn board() -> (MaestroEmulator, Arc<FixedInputs>) {
    let inputs = Arc::new(FixedInputs::uniform(0));
    (MaestroEmulator::new(&[12, 13], inputs.clone()), inputs)
}

fn exchange(board: &mut MaestroEmulator, request: &str) -> Vec<u8> {
    let mut out = Vec::new();
    let now = board.time;
    board.receive(&hex(request), now, &mut out);
    out
}

#[test]
fn get_position_reads_analog_inputs() {
    let (mut board, inputs) = board();
    inputs.set(5, 511);
    assert_eq!(exchange(&mut board, "90 05"), hex("FF 01"));
}

#[test]
fn digital_channels_read_0_or_1023() {
    let (mut board, inputs) = board();
    inputs.set(14, 700);
    inputs.set(15, 100);
    assert_eq!(exchange(&mut board, "90 0E 90 0F"), hex("FF 03 00 00"));
}

#[test]
fn pipelined_get_positions_answer_in_order() {
    let (mut board, inputs) = board();
    for channel in 0..12 {
        inputs.set(channel, u16::from(channel) * 10);
    }
    let reply = exchange(&mut board, "90 00 90 01 90 02 90 0B");
    assert_eq!(reply, hex("00 00 0A 00 14 00 6E 00"));
}

#[test]
fn set_target_drives_servo_channel_and_clamps() {
    let (mut board, _) = board();
    exchange(&mut board, "84 0C 20 1F");
    assert_eq!(
        exchange(&mut board, "90 0C"),
        4000u16.to_le_bytes().to_vec()
    );
    exchange(&mut board, "84 0C 7F 7F");
    assert_eq!(board.channel(12).unwrap().target(), 8000);
    // Input channels ignore targets.
    exchange(&mut board, "84 01 20 1F");
    assert_eq!(exchange(&mut board, "90 01"), hex("00 00"));
}

#[test]
fn speed_limit_ramps_output() {
    let (mut board, _) = board();
    exchange(&mut board, "84 0C 20 1F");
    // 140 × 0.25 µs / 10 ms = 3.5 µs/ms = 14000 quarter-µs/s.
    exchange(&mut board, "87 0C 0C 01");
    exchange(&mut board, "84 0C 40 3E");
    board.advance_to(Duration::from_millis(100));
    let position = board.channel(12).unwrap().position();
    assert!((position - 5400.0).abs() < 20.0, "{position}");
    assert_eq!(exchange(&mut board, "93"), hex("01"));
    board.advance_to(Duration::from_millis(400));
    assert_eq!(board.channel(12).unwrap().position(), 8000.0);
    assert_eq!(exchange(&mut board, "93"), hex("00"));
}

#[test]
fn errors_are_reported_once_then_cleared() {
    let (mut board, _) = board();
    exchange(&mut board, "05");
    assert_eq!(exchange(&mut board, "A1"), hex("10 00"));
    assert_eq!(exchange(&mut board, "A1"), hex("00 00"));
}

#[test]
fn go_home_switches_outputs_to_home() {
    let (mut board, _) = board();
    exchange(&mut board, "84 0C 20 1F");
    exchange(&mut board, "A2");
    assert_eq!(board.channel(12).unwrap().target(), 0);
}

#[test]
fn set_multiple_targets_sets_contiguous_channels() {
    let (mut board, _) = board();
    exchange(&mut board, "9F 02 0C 20 1F 40 3E");
    assert_eq!(board.channel(12).unwrap().target(), 4000);
    assert_eq!(board.channel(13).unwrap().target(), 8000);
}

//! Tests of the `driver` module.

use std::sync::{Arc, Mutex};

use super::*;
use crate::sim::clock::ManualClock;
use crate::sim::maestro::{MaestroEmulator, MaestroLink, SharedMaestro};
use crate::sim::world::FixedInputs;

fn rig() -> (MaestroBoard, SharedMaestro, Arc<FixedInputs>) {
    let inputs = Arc::new(FixedInputs::uniform(0));
    let emulator = Arc::new(Mutex::new(MaestroEmulator::new(&[12, 13], inputs.clone())));
    let link = MaestroLink::new(emulator.clone(), Arc::new(ManualClock::new()));
    let outputs = [Channel::new(12).unwrap(), Channel::new(13).unwrap()];
    (
        MaestroBoard::with_link(Box::new(link), &outputs),
        emulator,
        inputs,
    )
}

#[test]
fn reads_analog_channels_in_one_batch() {
    let (mut board, _, inputs) = rig();
    inputs.set(0, 100);
    inputs.set(11, 900);
    let channels = [Channel::analog(0).unwrap(), Channel::analog(11).unwrap()];
    let mut values = [0u16; 2];
    board.read_analog(&channels, &mut values).unwrap();
    assert_eq!(values, [100, 900]);
    assert_eq!(board.stats().transactions, 1);
}

#[test]
fn analog_channel_rejects_digital_channels() {
    assert!(Channel::analog(12).is_err());
    assert!(Channel::new(24).is_err());
}

#[test]
fn drives_actuator_and_stop_switches_it_off() {
    let (mut board, emulator, _) = rig();
    let channel = Channel::new(12).unwrap();
    board
        .set_target(channel, QuarterMicros::from_micros(2000.0))
        .unwrap();
    assert_eq!(board.get_position(channel).unwrap(), 8000);
    board.stop().unwrap();
    assert_eq!(emulator.lock().unwrap().channel(12).unwrap().target(), 0);
}

#[test]
fn start_clears_errors() {
    let (mut board, emulator, _) = rig();
    emulator
        .lock()
        .unwrap()
        .receive(&[0x05], Duration::ZERO, &mut Vec::new());
    assert_eq!(board.start().unwrap(), 0x10);
    assert_eq!(board.get_errors().unwrap(), 0);
}

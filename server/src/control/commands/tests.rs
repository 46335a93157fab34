//! Tests of command admission: the e-stop latch, same-step ordering, unknown commands.

use asha_protocol::operator_to_robot::{Command, RequestedMode};

use super::*;

const FREE: EStopState = EStopState {
    latched: false,
    asserted: false,
};
const LATCHED: EStopState = EStopState {
    latched: true,
    asserted: false,
};

fn set_mode(mode: RequestedMode) -> Command {
    Command::SetMode { mode }
}

/// Admits `batch` in order; returns each refusal's code (or "ok") and the resulting commands.
fn check(estop: EStopState, batch: &[Command], expected: &[&str]) -> Commands {
    let mut commands = Commands::default();
    let codes: Vec<&str> = batch
        .iter()
        .map(|command| match admit(command, estop, &mut commands) {
            Ok(()) => "ok",
            Err(refusal) => refusal.code(),
        })
        .collect();
    assert_eq!(codes, expected, "{batch:?}");
    commands
}

#[test]
fn set_mode_maps_onto_the_law() {
    let commands = check(FREE, &[set_mode(RequestedMode::Hold)], &["ok"]);
    assert!(commands.hold);
    assert!(check(FREE, &[set_mode(RequestedMode::Park)], &["ok"]).park);
    assert!(check(FREE, &[set_mode(RequestedMode::Teleop)], &["ok"]).resume);
}

#[test]
fn motion_commands_are_refused_while_the_estop_is_latched() {
    let batch = [
        Command::TorqueOn,
        set_mode(RequestedMode::Teleop),
        set_mode(RequestedMode::Hold),
        set_mode(RequestedMode::Park),
    ];
    let commands = check(LATCHED, &batch, &["estop_latched"; 4]);
    assert_eq!(commands, Commands::default());
}

#[test]
fn torque_off_and_estop_are_accepted_while_latched() {
    let commands = check(
        LATCHED,
        &[Command::TorqueOff, Command::EStop],
        &["ok", "ok"],
    );
    assert!(commands.estop);
    assert_eq!(commands.torque, Some(TorqueRequest::Off));
}

#[test]
fn a_release_earlier_in_the_step_lets_torque_on_through() {
    let commands = check(
        LATCHED,
        &[Command::Release, Command::TorqueOn],
        &["ok", "ok"],
    );
    assert!(commands.release);
    assert_eq!(commands.torque, Some(TorqueRequest::On));
}

#[test]
fn an_estop_earlier_in_the_step_refuses_release_and_torque_on() {
    check(
        FREE,
        &[Command::EStop, Command::Release, Command::TorqueOn],
        &["ok", "estop_latched", "estop_latched"],
    );
}

#[test]
fn release_is_refused_while_an_estop_input_is_asserted() {
    let asserted = EStopState {
        latched: true,
        asserted: true,
    };
    check(asserted, &[Command::Release], &["estop_latched"]);
}

#[test]
fn unknown_commands_and_modes_are_unsupported() {
    check(
        FREE,
        &[Command::Unknown, set_mode(RequestedMode::Unknown)],
        &["unsupported", "unsupported"],
    );
}

//! Tests of the input hub: pilot gating, ordering, counters, commands.

use asha_protocol::Header;
use asha_protocol::operator_to_robot::{Command, PedalFrame};

use super::*;

const STAMP: u64 = 1_765_000_000_000_000;

fn pedals(seq: u64) -> Vec<u8> {
    let frame = PedalFrame {
        header: Header::new(seq, STAMP),
        axes: [0.5, 0.0, 0.0],
        deadman: true,
        buttons: 0,
    };
    asha_protocol::encode(&frame).unwrap()
}

fn hub_with_pilot(pilot: &str) -> InputHub {
    let hub = InputHub::new();
    hub.operator_liveliness(pilot, true);
    hub.take_control(pilot).unwrap();
    hub
}

#[test]
fn pilot_samples_are_accepted() {
    let hub = hub_with_pilot("station-1");
    hub.ingest(&hub.pedals, &pedals(1), Some("station-1"), 10)
        .unwrap();
    let latest = hub.pedals.latest().unwrap();
    assert_eq!(latest.value.axes[0], 0.5);
    assert_eq!(latest.rx_us, 10);
    assert_eq!(hub.pedals.counters.accepted.load(Ordering::Relaxed), 1);
}

#[test]
fn samples_from_others_are_counted_and_dropped() {
    let hub = hub_with_pilot("station-1");
    assert!(matches!(
        hub.ingest(&hub.pedals, &pedals(1), Some("intruder"), 0),
        Err(IngestError::NotPilot { .. })
    ));
    assert!(matches!(
        hub.ingest(&hub.pedals, &pedals(1), None, 0),
        Err(IngestError::NotPilot { .. })
    ));
    assert!(hub.pedals.latest().is_none());
    assert_eq!(hub.pedals.counters.not_pilot.load(Ordering::Relaxed), 2);
}

#[test]
fn malformed_samples_are_counted_as_rejected() {
    let hub = hub_with_pilot("station-1");
    assert!(matches!(
        hub.ingest(&hub.pedals, b"{nope", Some("station-1"), 0),
        Err(IngestError::Decode(_))
    ));
    let bad = String::from_utf8(pedals(1)).unwrap().replace("0.5", "7.0");
    assert!(
        hub.ingest(&hub.pedals, bad.as_bytes(), Some("station-1"), 0)
            .is_err()
    );
    assert_eq!(hub.pedals.counters.rejected.load(Ordering::Relaxed), 2);
    assert!(hub.pedals.latest().is_none());
}

#[test]
fn older_samples_are_dropped_but_a_restart_is_accepted() {
    let hub = hub_with_pilot("station-1");
    hub.ingest(&hub.pedals, &pedals(5_000), Some("station-1"), 0)
        .unwrap();
    assert!(matches!(
        hub.ingest(&hub.pedals, &pedals(4_999), Some("station-1"), 1),
        Err(IngestError::OutOfOrder {
            seq: 4_999,
            latest: 5_000
        })
    ));
    hub.ingest(&hub.pedals, &pedals(0), Some("station-1"), 2)
        .unwrap();
    assert_eq!(hub.pedals.latest().unwrap().value.header.seq, 0);
}

#[test]
fn control_is_exclusive_while_the_pilot_is_alive() {
    let hub = hub_with_pilot("station-1");
    hub.operator_liveliness("station-2", true);
    assert_eq!(
        hub.take_control("station-2"),
        Err(ControlRefusal::Busy {
            pilot: "station-1".to_owned()
        })
    );
    assert!(!hub.release_control("station-2"));
    hub.operator_liveliness("station-1", false);
    assert_eq!(hub.pilot(), None);
    hub.take_control("station-2").unwrap();
    assert_eq!(hub.pilot().as_deref(), Some("station-2"));
}

/// Issue 12, item 10: a pilot must be a live client, or losing its token could never release
/// control.
#[test]
fn take_control_without_a_liveliness_token_is_refused() {
    let hub = InputHub::new();
    assert_eq!(
        hub.take_control("ghost"),
        Err(ControlRefusal::NotAlive {
            client: "ghost".to_owned()
        })
    );
    assert_eq!(hub.pilot(), None);
    hub.operator_liveliness("ghost", true);
    hub.operator_liveliness("ghost", false);
    assert!(hub.take_control("ghost").is_err(), "a token that went away");
    hub.operator_liveliness("ghost", true);
    hub.take_control("ghost").unwrap();
}

#[test]
fn queued_commands_carry_their_reply() {
    let hub = InputHub::new();
    let request = CommandRequest {
        header: Header::new(0, STAMP),
        client_id: "station-1".into(),
        request_id: 3,
        command: Command::EStop,
    };
    let mut outcome = hub.queue_command(request, 0).unwrap();
    let queued = hub.take_command_receiver().unwrap().try_recv().unwrap();
    queued.answer(CommandOutcome::Accepted);
    assert_eq!(outcome.try_recv().unwrap(), CommandOutcome::Accepted);
}

#[test]
fn losing_the_pilot_clears_its_setpoints() {
    let hub = hub_with_pilot("station-1");
    hub.ingest(&hub.pedals, &pedals(1), Some("station-1"), 0)
        .unwrap();
    let generation = hub.pilot_generation();
    hub.operator_liveliness("station-1", false);
    assert!(hub.pedals.latest().is_none());
    assert!(hub.pilot_generation() > generation);
    assert!(!hub.pilot_alive());
}

#[test]
fn command_queue_is_bounded() {
    let hub = InputHub::new();
    let request = CommandRequest {
        header: Header::new(0, STAMP),
        client_id: "station-1".into(),
        request_id: 0,
        command: Command::EStop,
    };
    for _ in 0..COMMAND_QUEUE {
        hub.queue_command(request.clone(), 0).unwrap();
    }
    assert!(hub.queue_command(request, 0).is_err());
    let receiver = hub.take_command_receiver().unwrap();
    assert_eq!(receiver.try_iter().count(), COMMAND_QUEUE);
    assert!(hub.take_command_receiver().is_none());
}

#[test]
fn a_new_pilot_does_not_inherit_the_previous_pilots_calibration() {
    use asha_protocol::geometry::Pose;
    use asha_protocol::operator_to_robot::Calibration;
    let hub = hub_with_pilot("station-1");
    let wrist = Pose {
        position: [0.0, 0.0, -0.03],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let calibration = Calibration {
        header: Header::new(4, STAMP),
        client_id: "station-1".into(),
        left_arm_length_m: 0.55,
        right_arm_length_m: 0.56,
        left_shoulder_in_chest: [0.0, 0.18, 0.1],
        right_shoulder_in_chest: [0.0, -0.18, 0.1],
        left_tracker_to_wrist: wrist,
        right_tracker_to_wrist: wrist,
        chest_neutral: [0.0, 0.0, 0.0, 1.0],
        left_wrist_neutral: [0.0, 0.0, 0.0, 1.0],
        right_wrist_neutral: [0.0, 0.0, 0.0, 1.0],
    };
    let bytes = asha_protocol::encode(&calibration).unwrap();
    hub.ingest(&hub.calibration, &bytes, Some("station-1"), 10)
        .unwrap();
    assert!(hub.calibration.latest().is_some());
    // The same pilot taking control again keeps it; a different one starts without.
    hub.take_control("station-1").unwrap();
    assert!(hub.calibration.latest().is_some());
    hub.operator_liveliness("station-1", false);
    hub.operator_liveliness("station-2", true);
    hub.take_control("station-2").unwrap();
    assert!(hub.calibration.latest().is_none());
}

//! Tests of the joint map on the Open Arms description: commands become ticks and pulses, ticks
//! come back as the same angles, and nothing unusable reaches a device.

use super::*;
use crate::config::robot::RobotConfig;

/// The servo ids of each bus, in the order its driver reports states.
fn bus_ids(hardware: &crate::config::hardware::HardwareConfig) -> Vec<Vec<ServoId>> {
    hardware
        .buses
        .iter()
        .map(|bus| {
            hardware
                .servos_on(&bus.name)
                .iter()
                .map(|servo| servo.spec.id)
                .collect()
        })
        .collect()
}

struct Rig {
    map: JointMap,
    names: Vec<String>,
    goals: DeviceGoals,
}

fn rig() -> Rig {
    let config = RobotConfig::builtin_demo().unwrap();
    let hardware = &config.hardware;
    let names: Vec<String> = config
        .law
        .joints
        .iter()
        .map(|joint| joint.name.clone())
        .collect();
    let bus_ids = bus_ids(hardware);
    let map = JointMap::new(hardware, &names, bus_ids, config.hands.pad_calibration()).unwrap();
    let goals = map.goal_buffers();
    Rig { map, names, goals }
}

impl Rig {
    fn idx(&self, name: &str) -> usize {
        self.names.iter().position(|joint| joint == name).unwrap()
    }

    /// The servo states a bus would report after reaching `self.goals`.
    fn states_at_goals(&self) -> Vec<Vec<Option<ServoState>>> {
        self.map
            .bus_ids()
            .iter()
            .zip(&self.goals.servo_goals)
            .map(|(ids, goals)| {
                ids.iter()
                    .map(|id| {
                        goals
                            .iter()
                            .find(|(goal_id, _)| goal_id == id)
                            .map(|(_, ticks)| ServoState {
                                id: *id,
                                position: *ticks,
                                speed_ticks_per_s: 0,
                                load_permille: 100,
                                voltage_v: 12.0,
                                temperature_c: 35,
                                moving: false,
                                error: ErrorFlags::NONE,
                                fresh: true,
                                age_cycles: 0,
                            })
                    })
                    .collect()
            })
            .collect()
    }
}

const ARM_JOINTS: [&str; 4] = [
    "L_shoulder_pitch_joint",
    "L_elbow_pitch_joint",
    "R_shoulder_roll_joint",
    "R_wrist_pitch_joint",
];

#[test]
fn commanded_angles_come_back_as_the_same_angles() {
    let mut rig = rig();
    let n = rig.map.n_joints();
    let mut positions = vec![0.0; n];
    for (offset, name) in ARM_JOINTS.iter().enumerate() {
        positions[rig.idx(name)] = 0.1 + 0.05 * offset as f64;
    }
    let torque = vec![true; n];
    let mut goals = rig.map.goal_buffers();
    rig.map.goals(&positions, &torque, &mut goals);
    rig.goals = goals;
    assert!(rig.goals.torque_off.iter().all(Vec::is_empty));
    let states = rig.states_at_goals();
    let mut readings = vec![JointReading::default(); n];
    rig.map.readings(&states, &positions, &mut readings);
    for name in ARM_JOINTS {
        let idx = rig.idx(name);
        let reading = readings[idx];
        assert!(
            !reading.open_loop && !reading.fault && !reading.stale,
            "{name}: {reading:?}"
        );
        let angle = reading.position_rad.unwrap();
        // One tick of a 4096-step servo through the transmission is well under 5 mrad.
        assert!(
            (angle - positions[idx]).abs() < 5e-3,
            "{name}: {angle} vs {}",
            positions[idx]
        );
        assert_eq!(reading.temperature_c, Some(35.0));
        assert_eq!(reading.load, Some(0.1));
    }
}

#[test]
fn every_servo_joint_has_feedback_and_every_joint_an_actuator_or_none() {
    let rig = rig();
    for name in ARM_JOINTS {
        assert!(rig.map.has_feedback(rig.idx(name)), "{name}");
        assert!(rig.map.has_actuator(rig.idx(name)), "{name}");
    }
    assert!(!rig.map.has_feedback(rig.map.n_joints()));
}

#[test]
fn a_joint_without_torque_gets_torque_off_and_no_goal() {
    let mut rig = rig();
    let n = rig.map.n_joints();
    let mut torque = vec![true; n];
    torque[rig.idx("L_elbow_pitch_joint")] = false;
    rig.map.goals(&vec![0.0; n], &torque, &mut rig.goals);
    let off: Vec<(usize, ServoId)> = rig
        .goals
        .torque_off
        .iter()
        .enumerate()
        .flat_map(|(bus, ids)| ids.iter().map(move |id| (bus, *id)))
        .collect();
    assert_eq!(off.len(), 1, "{off:?}");
    let (bus, id) = off[0];
    assert!(
        rig.goals.servo_goals[bus]
            .iter()
            .all(|(goal_id, _)| *goal_id != id)
    );
}

#[test]
fn a_non_finite_command_never_reaches_a_device() {
    let mut rig = rig();
    let n = rig.map.n_joints();
    let torque = vec![true; n];
    rig.map.goals(&vec![0.0; n], &torque, &mut rig.goals);
    let all_goals = rig.goals.servo_goals.iter().flatten().count();
    let all_pulses = rig.goals.pulses.iter().flatten().count();
    let mut positions = vec![0.0; n];
    positions[rig.idx("L_elbow_pitch_joint")] = f64::NAN;
    positions[rig.idx("R_wrist_pitch_joint")] = f64::INFINITY;
    rig.map.goals(&positions, &torque, &mut rig.goals);
    // The elbow loses its goal; the coupled wrist loses both of its servos' goals.
    assert_eq!(
        rig.goals.servo_goals.iter().flatten().count(),
        all_goals - 3
    );
    assert_eq!(rig.goals.pulses.iter().flatten().count(), all_pulses);
    assert!(rig.goals.torque_off.iter().all(Vec::is_empty));
}

#[test]
fn a_servo_that_never_answered_reads_offline() {
    let rig = rig();
    let n = rig.map.n_joints();
    let states: Vec<Vec<Option<ServoState>>> = rig
        .map
        .bus_ids()
        .iter()
        .map(|ids| vec![None; ids.len()])
        .collect();
    let mut readings = vec![JointReading::default(); n];
    rig.map.readings(&states, &vec![0.0; n], &mut readings);
    let elbow = readings[rig.idx("L_elbow_pitch_joint")];
    assert!(elbow.offline && elbow.fault && elbow.position_rad.is_none());
}

#[test]
fn open_loop_joints_read_back_their_finite_command() {
    let rig = rig();
    let n = rig.map.n_joints();
    let open_loop: Vec<usize> = (0..n).filter(|idx| !rig.map.has_feedback(*idx)).collect();
    assert!(
        !open_loop.is_empty(),
        "the girdles and the face are open loop"
    );
    let mut commanded = vec![0.0; n];
    commanded[open_loop[0]] = 0.3;
    commanded[open_loop[1]] = f64::NAN;
    let states: Vec<Vec<Option<ServoState>>> = rig
        .map
        .bus_ids()
        .iter()
        .map(|ids| vec![None; ids.len()])
        .collect();
    let mut readings = vec![JointReading::default(); n];
    rig.map.readings(&states, &commanded, &mut readings);
    assert!(readings[open_loop[0]].open_loop);
    assert_eq!(readings[open_loop[0]].position_rad, Some(0.3));
    assert_eq!(readings[open_loop[1]].position_rad, None);
}

#[test]
fn pads_convert_from_the_configured_rest_to_full_scale() {
    let check = |raw: u16, grams: f64| {
        let calibration = PadCalibration {
            rest_raw: 23,
            full_scale_g: 500.0,
        };
        let reading = calibration.reading(raw);
        assert!((reading.grams - grams).abs() < 1e-9, "{raw}: {reading:?}");
    };
    check(0, 0.0);
    check(23, 0.0);
    check(523, 250.0);
    check(1023, 500.0);
    check(4000, 500.0);
}

#[test]
fn pads_follow_their_analog_channel() {
    let rig = rig();
    let mut analog: Vec<Vec<u16>> = rig
        .map
        .analog_channels()
        .iter()
        .map(|channels| vec![8; channels.len()])
        .collect();
    let board = analog.iter().position(|values| !values.is_empty()).unwrap();
    analog[board][0] = 1023;
    let mut pads = [PadReading::default(); 10];
    rig.map.pads(&analog, &mut pads);
    assert_eq!(pads.iter().filter(|pad| pad.grams == 500.0).count(), 1);
    assert_eq!(
        pads.iter()
            .filter(|pad| pad.raw == 8 && pad.grams == 0.0)
            .count(),
        9
    );
}

#[test]
fn an_actuator_for_an_uncontrolled_joint_is_refused() {
    let config = RobotConfig::builtin_demo().unwrap();
    let names: Vec<String> = config
        .law
        .joints
        .iter()
        .map(|joint| joint.name.clone())
        .filter(|name| name != "L_elbow_pitch_joint")
        .collect();
    let bus_ids = bus_ids(&config.hardware);
    let error = JointMap::new(
        &config.hardware,
        &names,
        bus_ids,
        config.hands.pad_calibration(),
    )
    .unwrap_err();
    assert_eq!(error.joint, "L_elbow_pitch_joint");
}

#[test]
fn pad_indices_follow_the_protocol_order() {
    assert_eq!(pad_index("L_thumb_flex"), Some(0));
    assert_eq!(pad_index("L_pinky"), Some(4));
    assert_eq!(pad_index("R_index_1"), Some(6));
    assert_eq!(pad_index("R_pinky"), Some(9));
    assert_eq!(pad_index("X_thumb"), None);
    assert_eq!(pad_index("L_"), None);
}

//! Tests of the `world` module.

use super::*;

fn pad() -> AnalogModel {
    AnalogModel::Pressure {
        finger_joint: "R_index_proximal_joint".into(),
    }
}

#[test]
fn pressure_rises_only_past_contact() {
    let world = World::new();
    let pad = pad();
    world.set_joint_angle("R_index_proximal_joint", 0.3);
    assert_eq!(sample(&pad, &world), PAD_REST_RAW);
    world.set_joint_angle("R_index_proximal_joint", 0.8);
    let half = sample(&pad, &world);
    assert!(half > 400 && half < 600, "{half}");
    world.set_joint_angle("R_index_proximal_joint", 1.2);
    assert_eq!(sample(&pad, &world), 1023);
    world.set_object(None);
    assert_eq!(sample(&pad, &world), PAD_REST_RAW);
}

#[test]
fn potentiometer_is_linear_between_calibration_points() {
    let world = World::new();
    let pot = AnalogModel::Potentiometer {
        joint: "R_wrist_roll_joint".into(),
        angle_a_rad: -0.5,
        raw_at_a: 200,
        angle_b_rad: 0.5,
        raw_at_b: 800,
    };
    assert_eq!(sample(&pot, &world), 500);
    world.set_joint_angle("R_wrist_roll_joint", 0.25);
    assert_eq!(sample(&pot, &world), 650);
    world.set_joint_angle("R_wrist_roll_joint", 9.0);
    assert_eq!(sample(&pot, &world), 1023);
}

#[test]
fn world_analog_maps_channels() {
    let world = World::new();
    let inputs = WorldAnalog::new(world.clone(), vec![(3, pad())]);
    world.set_joint_angle("R_index_proximal_joint", 1.5);
    assert_eq!(inputs.sample(3), 1023);
    assert_eq!(inputs.sample(4), 0);
    assert_eq!(inputs.sample(200), 0);
}

//! Tests of the `transmission` module.

use super::*;
use proptest::prelude::*;
use std::f64::consts::PI;

fn mount(zero_ticks: i32, direction: f64) -> ServoMount {
    ServoMount {
        direction,
        zero_ticks,
        ticks_per_rad: 4096.0 / (2.0 * PI),
        tick_range: (0, 4095),
    }
}

fn limits(lower_deg: f64, upper_deg: f64) -> JointLimits {
    JointLimits {
        lower_rad: lower_deg.to_radians(),
        upper_rad: upper_deg.to_radians(),
    }
}

fn check(transmission: &JointTransmission, angle_deg: f64, ticks: i32) {
    assert_eq!(
        transmission.to_ticks(angle_deg.to_radians()).unwrap().get(),
        ticks,
        "{angle_deg}°"
    );
}

#[test]
fn belt_2_to_1_doubles_the_motor_angle() {
    let joint = JointTransmission {
        ratio: 2.0,
        mount: mount(2048, 1.0),
        limits: limits(-90.0, 90.0),
    };
    check(&joint, 0.0, 2048);
    check(&joint, 45.0, 3072);
    check(&joint, -45.0, 1024);
    // Clamped to the joint limits, then to the servo range.
    check(&joint, 120.0, 4095);
}

#[test]
fn direction_reverses_and_yaw_gear_ratio_applies() {
    let joint = JointTransmission {
        ratio: 2.917,
        mount: mount(2048, -1.0),
        limits: limits(-60.0, 60.0),
    };
    check(
        &joint,
        10.0,
        2048 - (2.917f64 * 10.0 / 360.0 * 4096.0).round() as i32,
    );
}

#[test]
fn tendon_ratio_is_moment_arm_over_pulley_radius() {
    let finger = JointTransmission::tendon(6.0, 9.0, mount(1000, 1.0), limits(0.0, 75.0));
    assert!((finger.ratio - 1.5).abs() < 1e-12);
    check(
        &finger,
        60.0,
        1000 + (1.5f64 * 60.0 / 360.0 * 4096.0).round() as i32,
    );
    check(&finger, -10.0, 1000);
}

#[test]
fn non_finite_angles_are_rejected() {
    let joint = JointTransmission {
        ratio: 1.0,
        mount: mount(2048, 1.0),
        limits: limits(-90.0, 90.0),
    };
    assert_eq!(joint.to_ticks(f64::NAN), Err(TransmissionError::NonFinite));
}

fn wrist() -> CoupledWrist {
    CoupledWrist {
        ratio: 1.0,
        a: mount(2048, 1.0),
        b: mount(2048, -1.0),
        roll_limits: limits(-20.0, 20.0),
        pitch_limits: limits(-22.5, 22.5),
    }
}

#[test]
fn wrist_pure_pitch_moves_both_motors_together() {
    let (a, b) = wrist().to_ticks(0.0, 10f64.to_radians()).unwrap();
    let step = (10.0 / 360.0 * 4096.0f64).round() as i32;
    assert_eq!((a.get(), b.get()), (2048 + step, 2048 - step));
}

#[test]
fn wrist_pure_roll_moves_motors_oppositely() {
    let (a, b) = wrist().to_ticks(10f64.to_radians(), 0.0).unwrap();
    let step = (10.0 / 360.0 * 4096.0f64).round() as i32;
    assert_eq!((a.get(), b.get()), (2048 + step, 2048 + step));
}

#[test]
fn girdle_stroke_and_pulse() {
    let girdle = GirdleTransmission {
        lever_mm: 78.6,
        neutral_stroke_mm: 15.0,
        direction: 1.0,
        stroke_mm: L12_STROKE_MM,
        limits: limits(-11.0, 11.0),
    };
    assert_eq!(girdle.to_pulse(0.0).unwrap().get(), 6000);
    assert_eq!(girdle.stroke_to_pulse(0.0).get(), 4000);
    assert_eq!(girdle.stroke_to_pulse(30.0).get(), 8000);
    let stroke = girdle.to_stroke_mm(11f64.to_radians()).unwrap();
    assert!((stroke - 30.0).abs() < 0.05, "{stroke}");
    assert!((girdle.to_angle(stroke).unwrap() - 11f64.to_radians()).abs() < 1e-9);
    assert!(girdle.to_angle(200.0).is_err());
    assert!((girdle.pulse_to_stroke(QuarterMicros::new(6000).unwrap()) - 15.0).abs() < 1e-9);
}

proptest! {
    #[test]
    fn joint_round_trips_within_one_tick(angle_deg in -90.0f64..90.0, ratio in 0.5f64..3.0, direction in prop::sample::select(vec![1.0, -1.0])) {
        let joint = JointTransmission {
            ratio,
            mount: ServoMount { tick_range: (-32767, 32767), ..mount(2048, direction) },
            limits: limits(-90.0, 90.0),
        };
        let ticks = joint.to_ticks(angle_deg.to_radians()).unwrap();
        let back = joint.to_angle(ticks);
        let tick_rad = 1.0 / (joint.mount.ticks_per_rad * ratio);
        prop_assert!((back - angle_deg.to_radians()).abs() <= tick_rad);
    }

    #[test]
    fn wrist_round_trips(roll_deg in -20.0f64..20.0, pitch_deg in -22.5f64..22.5) {
        let wrist = wrist();
        let (a, b) = wrist.to_ticks(roll_deg.to_radians(), pitch_deg.to_radians()).unwrap();
        let (roll, pitch) = wrist.to_angles(a, b);
        let tick_rad = 1.0 / wrist.a.ticks_per_rad;
        prop_assert!((roll - roll_deg.to_radians()).abs() <= tick_rad);
        prop_assert!((pitch - pitch_deg.to_radians()).abs() <= tick_rad);
    }

    #[test]
    fn outputs_respect_limits(angle in -10.0f64..10.0) {
        let joint = JointTransmission { ratio: 2.0, mount: mount(2048, 1.0), limits: limits(-45.0, 45.0) };
        let ticks = joint.to_ticks(angle).unwrap().get();
        prop_assert!((1024..=3072).contains(&ticks));
    }
}

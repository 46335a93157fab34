//! Tests for the pedal mapping and the base slew limiter.

use super::*;

fn check_deadband(axis: f64, deadband: f64, expected: f64) {
    let got = apply_deadband(axis, deadband);
    assert!((got - expected).abs() < 1e-12, "axis {axis}: got {got}");
}

#[test]
fn deadband_inside_is_zero() {
    check_deadband(0.04, 0.05, 0.0);
}

#[test]
fn deadband_full_scale_is_one() {
    check_deadband(1.0, 0.05, 1.0);
}

#[test]
fn deadband_is_continuous_and_rescaled() {
    check_deadband(-0.55, 0.1, -0.5);
}

#[test]
fn deadband_clamps_overrange() {
    check_deadband(3.0, 0.2, 1.0);
}

fn check_velocity(axes: [f64; 3], linear: f64, angular: f64) {
    let pedals = PedalInput {
        axes,
        deadman: true,
    };
    let got = pedal_velocity(&pedals, &BaseMapping::default());
    assert!((got.linear_m_s - linear).abs() < 1e-12, "{got:?}");
    assert!((got.angular_rad_s - angular).abs() < 1e-12, "{got:?}");
}

#[test]
fn forward_pedal_drives_forward() {
    check_velocity([1.0, 0.0, 0.0], 0.5, 0.0);
}

#[test]
fn reverse_pedal_drives_back() {
    check_velocity([0.0, 1.0, 0.0], -0.25, 0.0);
}

#[test]
fn rudder_turns() {
    check_velocity([0.0, 0.0, -1.0], 0.0, -0.8);
}

#[test]
fn pedals_at_rest_are_still() {
    check_velocity([0.02, 0.03, 0.05], 0.0, 0.0);
}

#[test]
fn limiter_ramps_at_acceleration_limit() {
    let mapping = BaseMapping::default();
    let mut limiter = BaseLimiter::default();
    let desired = BaseVelocity {
        linear_m_s: 0.5,
        angular_rad_s: -0.8,
    };
    let first = limiter.step(desired, &mapping, 0.1);
    assert!((first.linear_m_s - 0.05).abs() < 1e-12);
    assert!((first.angular_rad_s + 0.15).abs() < 1e-12);
    for _ in 0..20 {
        limiter.step(desired, &mapping, 0.1);
    }
    assert_eq!(limiter.step(desired, &mapping, 0.1), desired);
}

#[test]
fn stop_is_immediate() {
    let mapping = BaseMapping::default();
    let mut limiter = BaseLimiter::default();
    for _ in 0..50 {
        limiter.step(
            BaseVelocity {
                linear_m_s: 0.5,
                angular_rad_s: 0.0,
            },
            &mapping,
            0.1,
        );
    }
    assert_eq!(limiter.stop(), BaseVelocity::default());
}

//! Tests for the HMD quaternion → neck angle decomposition.

use std::f64::consts::FRAC_PI_4;

use super::*;

/// The quaternion for intrinsic yaw, then pitch, then roll.
fn from_ypr(yaw: f64, pitch: f64, roll: f64) -> [f64; 4] {
    let (cy, sy) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
    let (cp, sp) = ((pitch / 2.0).cos(), (pitch / 2.0).sin());
    let (cr, sr) = ((roll / 2.0).cos(), (roll / 2.0).sin());
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

fn check(orientation_wxyz: [f64; 4], expected: Option<(f64, f64, f64)>) {
    let got = HmdInput { orientation_wxyz }.neck_angles();
    match (got, expected) {
        (Some(g), Some((yaw, pitch, roll))) => {
            assert!((g.yaw_rad - yaw).abs() < 1e-9, "{g:?}");
            assert!((g.pitch_rad - pitch).abs() < 1e-9, "{g:?}");
            assert!((g.roll_rad - roll).abs() < 1e-9, "{g:?}");
        }
        (None, None) => {}
        _ => panic!("got {got:?}, expected {expected:?}"),
    }
}

#[test]
fn identity_is_zero() {
    check([1.0, 0.0, 0.0, 0.0], Some((0.0, 0.0, 0.0)));
}

#[test]
fn pure_yaw_left() {
    check(
        [(FRAC_PI_4 / 2.0).cos(), 0.0, 0.0, (FRAC_PI_4 / 2.0).sin()],
        Some((FRAC_PI_4, 0.0, 0.0)),
    );
}

#[test]
fn combined_angles_round_trip() {
    check(from_ypr(0.6, -0.4, 0.2), Some((0.6, -0.4, 0.2)));
}

#[test]
fn negated_quaternion_is_the_same_rotation() {
    let q = from_ypr(-0.3, 0.5, -0.1).map(|c| -c);
    check(q, Some((-0.3, 0.5, -0.1)));
}

#[test]
fn unnormalized_quaternion_is_normalized() {
    let q = from_ypr(0.2, 0.1, 0.0).map(|c| c * 3.0);
    check(q, Some((0.2, 0.1, 0.0)));
}

#[test]
fn zero_quaternion_is_rejected() {
    check([0.0; 4], None);
}

#[test]
fn nan_quaternion_is_rejected() {
    check([f64::NAN, 0.0, 0.0, 0.0], None);
}

#[test]
fn positive_pitch_looks_down() {
    // Rotating x (forward) about +y by +θ tips it towards -z.
    let pitch = 0.3_f64;
    let q = [(pitch / 2.0).cos(), 0.0, (pitch / 2.0).sin(), 0.0];
    let angles = HmdInput {
        orientation_wxyz: q,
    }
    .neck_angles()
    .unwrap();
    assert!((angles.pitch_rad - pitch).abs() < 1e-12);
    assert_eq!(angles.axis(NeckAxis::Pitch), angles.pitch_rad);
}

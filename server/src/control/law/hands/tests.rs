//! Tests for glove calibration curves and hand targets.

use super::*;

fn curve(points: &[(f64, f64)]) -> CalibrationCurve {
    CalibrationCurve {
        points: points.to_vec(),
    }
}

fn check(points: &[(f64, f64)], raw: f64, expected: Option<f64>) {
    let got = curve(points).evaluate(raw);
    match (got, expected) {
        (Some(g), Some(e)) => assert!((g - e).abs() < 1e-12, "raw {raw}: got {g}, expected {e}"),
        _ => assert_eq!(got, expected, "raw {raw}"),
    }
}

const SENSOR: [(f64, f64); 3] = [(200.0, 0.0), (600.0, 0.8), (800.0, 1.0)];

#[test]
fn interpolates_first_segment() {
    check(&SENSOR, 400.0, Some(0.4));
}

#[test]
fn interpolates_second_segment() {
    check(&SENSOR, 700.0, Some(0.9));
}

#[test]
fn hits_breakpoint() {
    check(&SENSOR, 600.0, Some(0.8));
}

#[test]
fn saturates_below() {
    check(&SENSOR, -5.0, Some(0.0));
}

#[test]
fn saturates_above() {
    check(&SENSOR, 5_000.0, Some(1.0));
}

#[test]
fn inverted_sensor() {
    check(&[(0.0, 1.0), (1.0, 0.0)], 0.25, Some(0.75));
}

#[test]
fn nan_reading_gives_none() {
    check(&SENSOR, f64::NAN, None);
}

#[test]
fn empty_curve_gives_none() {
    check(&[], 0.5, None);
}

#[test]
fn hand_target_maps_onto_joint_span() {
    let mut calibration = HandCalibration::default();
    calibration.curves[HandChannel::Index.index()] = curve(&SENSOR);
    let mut glove = GloveInput::default();
    glove.raw[HandChannel::Index.index()] = 400.0;
    let target = hand_target(&glove, &calibration, HandChannel::Index, 0.0, 1.3).unwrap();
    assert!((target - 0.52).abs() < 1e-12);
    // The thumb roll channel with its identity default, mapped onto a reversed span.
    glove.raw[HandChannel::ThumbRoll.index()] = 0.25;
    let target = hand_target(&glove, &calibration, HandChannel::ThumbRoll, 1.31, 0.0).unwrap();
    assert!((target - 0.9825).abs() < 1e-12);
}

#[test]
fn glove_validity() {
    let mut glove = GloveInput::default();
    assert!(glove.is_valid());
    glove.raw[HandChannel::Spread.index()] = f64::INFINITY;
    assert!(!glove.is_valid());
}

//! Tests of the haptic curve and the stale cut-off.

use asha_protocol::Header;
use asha_protocol::robot_to_operator::PressurePad;
use proptest::prelude::*;

use super::*;

fn check(grams: f64, expected: f64) {
    let curve = HapticCurve::new(20.0, 820.0, 1.0).unwrap();
    let got = curve.intensity(grams);
    assert!(
        (got - expected).abs() < 1e-9,
        "{grams} g: got {got}, expected {expected}"
    );
}

#[test]
fn below_deadband_is_zero() {
    check(0.0, 0.0);
    check(20.0, 0.0);
}
#[test]
fn linear_between() {
    check(420.0, 0.5);
}
#[test]
fn saturates_at_one() {
    check(820.0, 1.0);
    check(5000.0, 1.0);
}
#[test]
fn nan_is_zero() {
    check(f64::NAN, 0.0);
}

#[test]
fn gamma_below_one_lifts_light_touches() {
    let curve = HapticCurve::new(0.0, 100.0, 0.5).unwrap();
    assert!((curve.intensity(25.0) - 0.5).abs() < 1e-9);
}

#[test]
fn bad_parameters_are_refused() {
    assert!(matches!(
        HapticCurve::new(100.0, 50.0, 1.0),
        Err(CurveError::BadRange { .. })
    ));
    assert!(matches!(
        HapticCurve::new(-1.0, 50.0, 1.0),
        Err(CurveError::BadRange { .. })
    ));
    assert!(matches!(
        HapticCurve::new(0.0, f64::NAN, 1.0),
        Err(CurveError::BadRange { .. })
    ));
    assert!(matches!(
        HapticCurve::new(0.0, 50.0, 0.0),
        Err(CurveError::BadGamma { .. })
    ));
    assert!(matches!(
        HapticCurve::new(0.0, 50.0, f64::NAN),
        Err(CurveError::BadGamma { .. })
    ));
}

fn pressure(grams: f64) -> FingertipPressure {
    let pad = PressurePad { grams, raw: 0 };
    FingertipPressure {
        header: Header::new(0, 1_700_000_000_000_000),
        left: [pad; 5],
        right: [PressurePad { grams: 0.0, raw: 0 }; 5],
    }
}

#[test]
fn fresh_pressure_maps_per_finger() {
    let mapper = HapticMapper {
        curve: HapticCurve::default(),
        stale_ms: 200.0,
    };
    let frame = mapper.map(Some(&pressure(800.0)), 10.0);
    assert!(frame.fresh);
    assert_eq!(frame.left, [1.0; 5]);
    assert_eq!(frame.right, [0.0; 5]);
}

#[test]
fn stale_or_missing_pressure_turns_every_finger_off() {
    let mapper = HapticMapper {
        curve: HapticCurve::default(),
        stale_ms: 200.0,
    };
    assert_eq!(mapper.map(Some(&pressure(800.0)), 201.0), HapticFrame::OFF);
    assert_eq!(
        mapper.map(Some(&pressure(800.0)), f64::NAN),
        HapticFrame::OFF
    );
    assert_eq!(mapper.map(None, 0.0), HapticFrame::OFF);
}

proptest! {
    #[test]
    fn intensity_is_monotonic_and_bounded(
        deadband in 0.0f64..1000.0, span in 1.0f64..3000.0, gamma in 0.1f64..10.0,
        a in -10.0f64..6000.0, b in -10.0f64..6000.0,
    ) {
        let curve = HapticCurve::new(deadband, (deadband + span).min(5000.0), gamma).unwrap();
        let (low, high) = if a <= b { (a, b) } else { (b, a) };
        let (i_low, i_high) = (curve.intensity(low), curve.intensity(high));
        prop_assert!((0.0..=1.0).contains(&i_low) && (0.0..=1.0).contains(&i_high));
        prop_assert!(i_low <= i_high);
    }
}

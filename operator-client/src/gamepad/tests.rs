//! Tests of the pedal mapping.

use super::*;

fn pedal(released: f64, pressed: f64) -> PedalAxis {
    PedalAxis {
        axis: "LeftZ".into(),
        released,
        pressed,
    }
}

fn check(released: f64, pressed: f64, raw: f64, expected: f64) {
    let got = pedal_travel(&pedal(released, pressed), raw);
    assert!(
        (got - expected).abs() < 1e-9,
        "{raw}: got {got}, expected {expected}"
    );
}

#[test]
fn g27_style_inverted_axis() {
    check(1.0, -1.0, 1.0, 0.0);
    check(1.0, -1.0, 0.0, 0.5);
    check(1.0, -1.0, -1.0, 1.0);
}
#[test]
fn normal_axis() {
    check(-1.0, 1.0, 0.5, 0.75);
}
#[test]
fn half_range_axis_clamps() {
    check(0.0, 1.0, -0.3, 0.0);
    check(0.0, 1.0, 1.0, 1.0);
}
#[test]
fn nan_is_released() {
    check(1.0, -1.0, f64::NAN, 0.0);
}

#[test]
fn frame_maps_each_pedal_and_validates() {
    let pedals = [pedal(1.0, -1.0), pedal(1.0, -1.0), pedal(-1.0, 1.0)];
    let frame = pedal_frame(
        &pedals,
        [1.0, 0.0, 1.0],
        true,
        0b101,
        Header::new(1, 1_700_000_000_000_000),
    );
    assert_eq!(frame.axes, [0.0, 0.5, 1.0]);
    assert!(asha_protocol::encode(&frame).is_ok());
}

#[test]
fn axis_and_button_names_parse() {
    assert_eq!(AxisRef::parse("RightZ", false), Ok(AxisRef::Named(5)));
    assert_eq!(
        AxisRef::parse("code:196610", false),
        Ok(AxisRef::Code(196_610))
    );
    assert_eq!(AxisRef::parse("South", true), Ok(AxisRef::Named(0)));
    let error = AxisRef::parse("Throttle", false).unwrap_err();
    assert!(
        error.to_string().starts_with("unknown axis \"Throttle\""),
        "{error}"
    );
}

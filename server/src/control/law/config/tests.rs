//! Tests for config validation.

use super::*;

fn joint(name: &str) -> JointConfig {
    JointConfig {
        name: name.to_owned(),
        group: JointGroup::RightArm,
        source: JointSource::Ik {
            side: Side::Right,
            index: 0,
        },
        lower_rad: -1.0,
        upper_rad: 1.0,
        max_velocity_rad_s: 2.0,
        max_acceleration_rad_s2: 10.0,
        rest_rad: 0.0,
        has_feedback: true,
    }
}

fn settings() -> LawSettings {
    LawSettings::with_joints(
        vec![joint("a"), joint("b")],
        DEFAULT_FACE_WEIGHT_NAMES
            .iter()
            .map(|s| s.to_string())
            .collect(),
    )
}

/// Applies `edit` to valid settings and checks the error message.
fn check(edit: impl FnOnce(&mut LawSettings), expected: &str) {
    let mut s = settings();
    edit(&mut s);
    let got = LawConfig::new(s).map(|_| ()).map_err(|e| e.to_string());
    assert_eq!(got, Err(expected.to_owned()));
}

#[test]
fn defaults_are_valid() {
    let config = LawConfig::new(settings()).unwrap();
    assert_eq!(config.n_joints(), 2);
    assert_eq!(config.joint_idx("b"), Some(1));
    assert_eq!(config.face_weight_idx("gaze_pitch"), Some(9));
    assert_eq!(config.ik_len(Side::Right), 1);
    assert_eq!(config.ik_len(Side::Left), 0);
}

#[test]
fn rejects_no_joints() {
    check(|s| s.joints.clear(), "no joints configured");
}

#[test]
fn rejects_duplicate_names() {
    check(
        |s| s.joints[1].name = "a".into(),
        "duplicate joint name \"a\"",
    );
}

#[test]
fn rejects_empty_name() {
    check(|s| s.joints[0].name.clear(), "joint 0 has an empty name");
}

#[test]
fn rejects_inverted_limits() {
    check(
        |s| s.joints[0].upper_rad = -2.0,
        "joint \"a\": upper_rad = -2 is invalid: must be > lower_rad",
    );
}

#[test]
fn rejects_nan_limit() {
    check(
        |s| s.joints[0].lower_rad = f64::NAN,
        "joint \"a\": lower_rad = NaN is invalid: must be finite",
    );
}

#[test]
fn rejects_zero_velocity() {
    check(
        |s| s.joints[1].max_velocity_rad_s = 0.0,
        "joint \"b\": max_velocity_rad_s = 0 is invalid: must be finite and > 0",
    );
}

#[test]
fn rejects_rest_outside_limits() {
    check(
        |s| s.joints[0].rest_rad = 1.5,
        "joint \"a\": rest_rad = 1.5 is invalid: must be within the limits",
    );
}

#[test]
fn rejects_ik_index_too_large() {
    check(
        |s| {
            s.joints[0].source = JointSource::Ik {
                side: Side::Left,
                index: 16,
            }
        },
        "joint \"a\": ik index 16 is out of range (max 15)",
    );
}

#[test]
fn rejects_unknown_face_weight() {
    check(
        |s| {
            s.joints[0].source = JointSource::Face {
                terms: vec![FaceTerm {
                    weight_idx: 10,
                    gain_rad: 1.0,
                }],
                offset_rad: 0.0,
            }
        },
        "joint \"a\": face weight index 10 is out of range (10 weights)",
    );
}

#[test]
fn rejects_duplicate_face_weight() {
    check(
        |s| s.face_weight_names.push("jaw_open".into()),
        "face weight name \"jaw_open\" is empty or duplicated",
    );
}

#[test]
fn rejects_non_monotonic_curve() {
    check(
        |s| {
            s.hands[1].curves[2].points = vec![(0.0, 0.0), (0.0, 1.0)];
        },
        "Right hand, Middle curve: raw values must be strictly increasing",
    );
}

#[test]
fn rejects_short_curve() {
    check(
        |s| s.hands[0].curves[0].points = vec![(0.0, 0.0)],
        "Left hand, Thumb curve: needs at least two points",
    );
}

#[test]
fn rejects_park_before_hold() {
    check(
        |s| s.watchdogs[3].park_after_us = 100_000,
        "watchdog.park_after_us = 100000 is invalid: must be > hold_after_us",
    );
}

#[test]
fn rejects_soft_start_scale_above_one() {
    check(
        |s| s.soft_start.initial_velocity_scale = 1.5,
        "soft_start.initial_velocity_scale = 1.5 is invalid: must be in (0, 1]",
    );
}

#[test]
fn rejects_critical_below_warning() {
    check(
        |s| s.derate.temp_critical_c = 50.0,
        "derate.temp_critical_c = 50 is invalid: must be > temp_warn_c",
    );
}

#[test]
fn rejects_full_deadband() {
    check(
        |s| s.base.axes[2].deadband = 1.0,
        "base.axes.deadband = 1 is invalid: must be in [0, 1)",
    );
}

#[test]
fn rejects_zero_base_acceleration() {
    check(
        |s| s.base.max_linear_acc_m_s2 = 0.0,
        "base.max_linear_acc_m_s2 = 0 is invalid: must be finite and > 0",
    );
}

//! Tests of `config::robot`: the IK keys of this file are checked at load, with key and file.

use super::*;

/// Loads the shipped robot.toml with `from` replaced by `to` (once).
fn load_with(from: &str, to: &str) -> Result<RobotConfig, ConfigError> {
    assert!(
        DEFAULT_ROBOT_TOML.contains(from),
        "`{from}` is not in robot.toml"
    );
    load_text(&DEFAULT_ROBOT_TOML.replacen(from, to, 1))
}

/// Loads `text` as robot.toml beside the shipped hardware.toml and URDF.
fn load_text(text: &str) -> Result<RobotConfig, ConfigError> {
    load_text_with(text, |_| None)
}

/// [`load_text`], with the files `replace` returns text for read as that text instead.
fn load_text_with(
    text: &str,
    replace: impl Fn(&str) -> Option<String>,
) -> Result<RobotConfig, ConfigError> {
    RobotConfig::from_parts(Path::new("robot.toml"), text, |name| {
        let name_text = name.to_str().unwrap_or_default();
        if let Some(text) = replace(name_text) {
            return Ok(text);
        }
        match name_text {
            "hardware.toml" => Ok(DEFAULT_HARDWARE_TOML.to_owned()),
            "open_arms.urdf" => Ok(DEFAULT_URDF.to_owned()),
            "open_arms_collision.toml" => Ok(DEFAULT_COLLISION_TOML.to_owned()),
            _ => Err(ConfigError::Read {
                path: name.to_owned(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "not in this test"),
            }),
        }
    })
}

fn error_of(from: &str, to: &str) -> String {
    load_with(from, to).unwrap_err().to_string()
}

#[test]
fn the_shipped_config_loads_with_the_look_ahead_on_and_elbow_following_off() {
    let config = load_with("lookahead_steps = 40", "lookahead_steps = 40").unwrap();
    assert_eq!(config.ik.lookahead_steps, 40);
    assert_eq!(config.ik.lookahead_budget_us, 300.0);
    assert!(!config.retarget.follow_operator_elbow);
    assert!(config.ik.arms.iter().all(|arm| arm.elbow.is_some()));
}

#[test]
fn bad_look_ahead_and_elbow_keys_name_the_key_and_file() {
    assert_eq!(
        error_of("lookahead_steps = 40", "lookahead_steps = 200"),
        "robot.toml: key `ik.lookahead_steps`: at most 128 samples"
    );
    assert_eq!(
        error_of(
            "lookahead_budget_us = 300.0",
            "lookahead_budget_us = 2000.0"
        ),
        "robot.toml: key `ik.lookahead_budget_us`: must not exceed ik.budget_us"
    );
    assert_eq!(
        error_of(
            "elbow = \"R_elbow_pitch_joint\"",
            "elbow = \"R_wrist_nope\""
        ),
        "robot.toml: key `ik.arm[0].elbow`: `R_wrist_nope` is not a movable joint of \
         R_clavicle_link -> R_hand_palm_link"
    );
    let without_elbow = DEFAULT_ROBOT_TOML
        .replacen("elbow = \"R_elbow_pitch_joint\"\n", "", 1)
        .replacen(
            "follow_operator_elbow = false",
            "follow_operator_elbow = true",
            1,
        );
    let error = load_text(&without_elbow).unwrap_err();
    assert_eq!(
        error.to_string(),
        "robot.toml: key `ik.arm[0].elbow`: retarget.follow_operator_elbow needs the arm's \
         elbow joint"
    );
}

#[test]
fn a_neutral_posture_outside_the_limits_is_refused_at_load() {
    assert_eq!(
        error_of(
            "robot_neutral_deg = [0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0]",
            "robot_neutral_deg = [0.0, 0.0, 0.0, 150.0, 0.0, 0.0, 0.0]"
        ),
        "robot.toml: key `retarget.robot_neutral_deg`: 150° is outside the limits of \
         R_elbow_pitch_joint (0.0° to 127.0°)"
    );
    let short = error_of(
        "robot_neutral_deg = [0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0]",
        "robot_neutral_deg = [0.0, 0.0, 0.0, 90.0, 0.0, 0.0]",
    );
    assert!(
        short.contains("robot_neutral_deg")
            && short.contains("invalid length 6, expected an array of length 7"),
        "{short}"
    );
}

/// Loads the shipped robot.toml with the calibration file read as `calibration`.
fn load_with_calibration(
    calibration: Result<&str, std::io::ErrorKind>,
) -> Result<RobotConfig, ConfigError> {
    RobotConfig::from_parts(
        Path::new("robot.toml"),
        DEFAULT_ROBOT_TOML,
        |name| match name.to_str() {
            Some("hardware.toml") => Ok(DEFAULT_HARDWARE_TOML.to_owned()),
            Some("open_arms.urdf") => Ok(DEFAULT_URDF.to_owned()),
            Some("open_arms_collision.toml") => Ok(DEFAULT_COLLISION_TOML.to_owned()),
            Some("calibration.toml") => {
                calibration
                    .map(str::to_owned)
                    .map_err(|kind| ConfigError::Read {
                        path: name.to_owned(),
                        source: std::io::Error::new(kind, "test"),
                    })
            }
            _ => panic!("unexpected file {name:?}"),
        },
    )
}

#[test]
fn an_absent_calibration_file_is_a_warning_naming_it() {
    let config = load_with_calibration(Err(std::io::ErrorKind::NotFound)).unwrap();
    assert_eq!(config.warnings.len(), 1, "{:?}", config.warnings);
    assert!(
        config.warnings[0].contains("calibration.toml does not exist"),
        "{}",
        config.warnings[0]
    );
}

#[test]
fn an_unreadable_calibration_file_stops_the_load_naming_it() {
    let error = load_with_calibration(Err(std::io::ErrorKind::PermissionDenied)).unwrap_err();
    let chain = format!("{:#}", anyhow::Error::from(error));
    assert!(
        chain.starts_with("robot.toml: key `calibration`: cannot read calibration.toml: test"),
        "{chain}"
    );
}

#[test]
fn a_calibration_file_that_does_not_parse_stops_the_load_naming_it() {
    let error = load_with_calibration(Ok("this is = not [toml")).unwrap_err();
    let text = format!("{:#}", anyhow::Error::from(error));
    assert!(
        text.starts_with("robot.toml: key `calibration`: calibration.toml:"),
        "{text}"
    );
}

#[test]
fn an_error_in_the_hardware_file_is_nested_under_its_key() {
    let error =
        RobotConfig::from_parts(
            Path::new("robot.toml"),
            DEFAULT_ROBOT_TOML,
            |name| match name.to_str() {
                Some("hardware.toml") => {
                    Ok(DEFAULT_HARDWARE_TOML.replacen("baud = ", "baud = -", 1))
                }
                _ => Ok(DEFAULT_URDF.to_owned()),
            },
        )
        .unwrap_err();
    assert!(matches!(error, ConfigError::Referenced { ref key, .. } if key == "hardware"));
    let text = format!("{:#}", anyhow::Error::from(error));
    assert!(
        text.starts_with("robot.toml: key `hardware`: hardware.toml:"),
        "{text}"
    );
}

#[test]
fn the_built_in_demo_has_no_warnings() {
    let config = RobotConfig::builtin_demo().unwrap();
    assert!(config.warnings.is_empty(), "{:?}", config.warnings);
}

#[test]
fn the_shipped_config_has_the_head_stereo_pattern_camera() {
    let config = load_text(DEFAULT_ROBOT_TOML).unwrap();
    let camera = &config.media.cameras[0];
    assert_eq!(camera.name, "head_stereo");
    assert_eq!(camera.source, crate::media::CameraSource::Pattern);
    assert_eq!((camera.width, camera.height, camera.fps), (2560, 720, 30.0));
    assert_eq!(camera.left_view(), (1280, 720));
    assert_eq!(camera.bitrate_bps, 6_000_000);
    assert_eq!(
        (camera.encoder_threads, camera.slice_max_bytes),
        (2, 20_000)
    );
}

#[test]
fn bad_camera_values_name_the_key_and_file() {
    for (from, to, key) in [
        (
            "stereo = \"side_by_side\"",
            "stereo = \"diagonal\"",
            "camera[0].stereo",
        ),
        (
            "source = \"pattern\"",
            "source = \"webcam\"",
            "camera[0].source",
        ),
        (
            "source = \"pattern\"",
            "source = \"v4l2\"",
            "camera[0].device",
        ),
        ("width = 2560 ", "width = 2561 ", "camera[0].width"),
        ("fps = 30\n", "fps = 0\n", "camera[0].fps"),
        (
            "encoder_threads = 2 ",
            "encoder_threads = 5 ",
            "camera[0].encoder_threads",
        ),
        (
            "slice_max_bytes = 20000 ",
            "slice_max_bytes = 999 ",
            "camera[0].slice_max_bytes",
        ),
        (
            "name = \"head_stereo\"",
            "name = \"head/stereo\"",
            "camera[0].name",
        ),
    ] {
        let error = error_of(from, to);
        assert!(error.contains(key), "{to}: {error}");
        assert!(error.contains("robot.toml"), "{error}");
    }
}

#[test]
fn a_urdf_that_does_not_parse_is_an_error_naming_the_urdf_key() {
    let error = load_text_with(DEFAULT_ROBOT_TOML, |name| {
        (name == "open_arms.urdf").then(|| DEFAULT_URDF[..DEFAULT_URDF.len() / 2].to_owned())
    })
    .unwrap_err()
    .to_string();
    assert!(
        error.contains("robot.toml") && error.contains("urdf"),
        "{error}"
    );
}

/// Found by fuzzing `robot_config` (session 10): a `[[neck]]` whose lower limit lies above its
/// upper one panicked in `f64::clamp` while the rest pose was computed. Now each neck and face
/// joint's limits must be finite and ordered, and their gains and offsets finite.
#[test]
fn neck_and_face_limits_out_of_order_or_not_finite_are_errors_not_panics() {
    expect_test::expect![[r#"robot.toml: key `neck[0].limits_deg`: [620, 20] must be finite with the lower limit below the upper"#]]
        .assert_eq(&error_of(
            "limits_deg = [-60.0, 60.0]",
            "limits_deg = [620.0, 20.0]",
        ));
    expect_test::expect![[r#"robot.toml: key `face[0].limits_deg`: [25, 25] must be finite with the lower limit below the upper"#]]
        .assert_eq(&error_of("limits_deg = [0.0, 25.0]", "limits_deg = [25.0, 25.0]"));
    assert!(
        error_of("limits_deg = [-30.0, 30.0]", "limits_deg = [-30.0, nan]")
            .contains("neck[1].limits_deg")
    );
    assert!(
        error_of("terms = { jaw_open = 25.0 }", "terms = { jaw_open = inf }")
            .contains("face[0].terms.jaw_open")
    );
    assert!(error_of("axis = \"yaw\"", "axis = \"yaw\"\ngain = nan").contains("neck[0].gain"));
}

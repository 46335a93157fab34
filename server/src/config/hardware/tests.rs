//! Tests of the `hardware` module.

use super::*;

fn repo_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../config")
        .join(name)
}

fn shipped() -> HardwareConfig {
    HardwareConfig::load(&repo_file("hardware.toml")).expect("shipped hardware.toml is valid")
}

const MINIMAL: &str = r#"
[[bus]]
name = "arm"
path = "emulated"
series = ["sts"]

[[joint]]
name = "elbow"
bus = "arm"
id = 1
series = "sts"
gear_ratio = 2.0
zero_ticks = 1000
limits_deg = [0.0, 120.0]
"#;

fn error_of(text: &str) -> String {
    HardwareConfig::parse(text, Path::new("hw.toml"))
        .unwrap_err()
        .to_string()
}

#[test]
fn shipped_config_describes_the_open_arms() {
    let hardware = shipped();
    assert_eq!(hardware.buses.len(), 4);
    // Two boards per arm (pads, potentiometers, girdle) and one for the head (neck, face).
    assert_eq!(hardware.maestros.len(), 5);
    // Neck (3) and face (10) hobby servos on the head board.
    assert_eq!(hardware.pwms.len(), 13);
    assert_eq!(hardware.outputs_on("head").len(), 13);
    // Per arm: 5 single-servo arm joints + 6 fingers; 2 wrists; 4 girdle joints.
    assert_eq!(hardware.joints.len(), 22);
    assert_eq!(hardware.wrists.len(), 2);
    assert_eq!(hardware.girdles.len(), 4);
    // Per hand: 5 pads + 8 potentiometers (16 potentiometers in total).
    assert_eq!(hardware.analogs.len(), 26);
    assert_eq!(hardware.servos_on("R_rs485").len(), 6);
    assert_eq!(hardware.servos_on("R_ttl").len(), 7);
    let pitch = hardware
        .joints
        .iter()
        .find(|joint| joint.name == "R_shoulder_pitch_joint")
        .unwrap();
    assert_eq!(pitch.transmission.ratio, 2.0);
    assert_eq!(pitch.servo.spec.series, Series::Smcl);
    assert!(
        hardware
            .analogs
            .iter()
            .all(|analog| analog.channel.get() < 12)
    );
}

#[test]
fn shipped_config_covers_every_urdf_actuated_joint() {
    let hardware = shipped();
    let mut names: HashSet<String> = hardware
        .joints
        .iter()
        .map(|joint| joint.name.clone())
        .collect();
    for wrist in &hardware.wrists {
        names.insert(wrist.roll_joint.clone());
        names.insert(wrist.pitch_joint.clone());
    }
    for girdle in &hardware.girdles {
        names.insert(girdle.joint.clone());
    }
    // The neck and face hobby servos (issue 12, item 5: the head is in the URDF).
    for pwm in &hardware.pwms {
        names.insert(pwm.joint.clone());
    }
    let urdf = std::fs::read_to_string(repo_file("open_arms.urdf")).unwrap();
    for line in urdf
        .lines()
        .filter(|line| line.contains("type=\"revolute\""))
    {
        let name = line.split('"').nth(1).unwrap();
        let mimic_or_driven =
            names.contains(name) || name.contains("intermediate") || name.contains("distal");
        assert!(mimic_or_driven, "{name} has no actuator in hardware.toml");
    }
}

#[test]
fn minimal_config_loads() {
    let hardware = HardwareConfig::parse(MINIMAL, Path::new("hw.toml")).unwrap();
    assert_eq!(hardware.buses[0].path, DevicePath::Emulated);
    assert_eq!(hardware.buses[0].baud, 1_000_000);
    assert_eq!(hardware.buses[0].options.retries, 2);
}

#[test]
fn errors_name_the_file_and_joint() {
    let text = MINIMAL.replace("gear_ratio = 2.0", "gear_ratio = -2.0");
    assert_eq!(
        error_of(&text),
        "hw.toml: key `joint elbow.gear_ratio`: must be a positive number, got -2"
    );
}

#[test]
fn limits_that_overrun_the_servo_are_rejected() {
    let text = MINIMAL.replace("[0.0, 120.0]", "[0.0, 200.0]");
    let message = error_of(&text);
    assert!(
        message.starts_with("hw.toml: key `joint elbow.limits_deg`: limit 200.0° maps to"),
        "{message}"
    );
}

#[test]
fn unknown_bus_series_and_duplicates_are_rejected() {
    assert!(
        error_of(&MINIMAL.replace("bus = \"arm\"", "bus = \"leg\""))
            .contains("key `joint elbow.bus`: unknown bus \"leg\"")
    );
    assert!(
        error_of(&MINIMAL.replace("series = \"sts\"", "series = \"scs\""))
            .contains("series scs is not listed on bus arm")
    );
    let twice = format!(
        "{MINIMAL}{}",
        &MINIMAL[MINIMAL.find("[[joint]]").unwrap()..].replace("\"elbow\"", "\"wrist\"")
    );
    assert!(error_of(&twice).contains("key `joint wrist.id`: id 1 is used twice on bus arm"));
    assert!(
        error_of(&MINIMAL.replace("gear_ratio = 2.0", "gear_ratio = 2.0\ncolour = 1"))
            .contains("unknown field")
    );
}

#[test]
fn bad_direction_and_baud_are_rejected() {
    let text = MINIMAL.replace("zero_ticks = 1000", "zero_ticks = 1000\ndirection = 2");
    assert!(error_of(&text).contains("key `joint elbow.direction`: direction must be 1 or -1"));
    let text = MINIMAL.replace("series = [\"sts\"]", "series = [\"sts\"]\nbaud = 9600");
    assert!(error_of(&text).contains("9600 is not a Feetech baud rate"));
}

#[test]
fn analog_channels_must_be_analog() {
    let text = format!(
        "{MINIMAL}\n[[maestro]]\nname = \"m\"\npath = \"emulated\"\n\n[[analog]]\nmaestro = \"m\"\nchannel = 14\nkind = \"pressure\"\njoint = \"elbow\"\n"
    );
    assert!(
        error_of(&text).contains("channel 14 is not analog"),
        "{}",
        error_of(&text)
    );
}

#[test]
fn parse_errors_name_the_file() {
    assert!(error_of("[[bus]\n").starts_with("hw.toml: "));
}

#[test]
fn calibration_applies_and_validates() {
    let hardware = HardwareConfig::parse(MINIMAL, Path::new("hw.toml")).unwrap();
    let offsets = [ZeroOffset {
        joint: "elbow".into(),
        bus: "arm".into(),
        id: ServoId::new(1).unwrap(),
        zero_ticks: 900,
    }];
    let text = render_calibration(&offsets);
    let calibrated = apply_calibration_text(&hardware, &text, Path::new("cal.toml")).unwrap();
    assert_eq!(calibrated.joints[0].transmission.mount.zero_ticks, 900);

    let wrong_joint = text.replace("\"elbow\"", "\"knee\"");
    let message = apply_calibration_text(&hardware, &wrong_joint, Path::new("cal.toml"))
        .unwrap_err()
        .to_string();
    assert_eq!(
        message,
        "cal.toml: key `joint knee`: servo arm/1 drives elbow, not knee"
    );

    let overrun = text.replace("900", "3900");
    let message = apply_calibration_text(&hardware, &overrun, Path::new("cal.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        message.starts_with("cal.toml: key `joint elbow.limits_deg`"),
        "{message}"
    );
}

#[test]
fn pwm_outputs_map_angles_linearly_and_reject_bad_pulses() {
    let hardware = shipped();
    let jaw = hardware
        .pwms
        .iter()
        .find(|pwm| pwm.joint == "jaw_joint")
        .unwrap();
    assert_eq!(jaw.to_pulse(0.0).unwrap().get(), 4000);
    assert_eq!(jaw.to_pulse(25f64.to_radians()).unwrap().get(), 7200);
    // Beyond the limit clamps; NaN never produces a pulse.
    assert_eq!(jaw.to_pulse(1.0).unwrap().get(), 7200);
    assert!(jaw.to_pulse(f64::NAN).is_none());
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/hardware.toml"
    ))
    .unwrap();
    let bad = text.replacen(
        "pulse_us = [1000.0, 2000.0]",
        "pulse_us = [100.0, 2000.0]",
        1,
    );
    assert!(error_of(&bad).contains("pulse_us"), "{}", error_of(&bad));
}

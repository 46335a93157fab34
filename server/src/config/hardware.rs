//! `config/hardware.toml` (buses, Maestro boards, per-joint transmissions, analog channels)
//! and `config/calibration.toml` (recorded zero offsets): serde raw structs, then validation
//! into typed settings. Every error names the file and the key or joint.
//!
//! Validation checks values only (no device access): bus and board references exist, IDs and
//! channels are unique and in range, each servo's series is listed on its bus, ratios are
//! positive, directions are ±1, and every joint's limits map into its servo's tick range.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use super::ConfigError;

use crate::devices::maestro::{Channel, QuarterMicros};
use crate::devices::servo::driver::{DEFAULT_BAUD, DriverOptions, ServoSpec};
use crate::devices::servo::reg;
use crate::devices::servo::{Series, ServoId, ServoTicks};
use crate::devices::transmission::{
    CoupledWrist, GirdleTransmission, JointLimits, JointTransmission, L12_STROKE_MM, ServoMount,
};

// ---------------------------------------------------------------------------------------------
// Raw (serde) structs.

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHardware {
    #[serde(default)]
    bus: Vec<RawBus>,
    #[serde(default)]
    maestro: Vec<RawMaestro>,
    #[serde(default)]
    joint: Vec<RawJoint>,
    #[serde(default)]
    wrist: Vec<RawWrist>,
    #[serde(default)]
    girdle: Vec<RawGirdle>,
    #[serde(default)]
    pwm: Vec<RawPwm>,
    #[serde(default)]
    analog: Vec<RawAnalog>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBus {
    name: String,
    path: String,
    #[serde(default = "default_baud")]
    baud: u32,
    series: Vec<String>,
    #[serde(default = "default_retries")]
    retries: u8,
    #[serde(default = "default_margin_us")]
    timeout_margin_us: u64,
}

fn default_baud() -> u32 {
    DEFAULT_BAUD
}
fn default_retries() -> u8 {
    2
}
fn default_margin_us() -> u64 {
    2000
}
fn default_direction() -> i8 {
    1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMaestro {
    name: String,
    path: String,
    #[serde(default)]
    crc: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTendon {
    pulley_radius_mm: f64,
    moment_arm_mm: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    name: String,
    bus: String,
    id: u8,
    series: String,
    #[serde(default)]
    model: String,
    gear_ratio: Option<f64>,
    tendon: Option<RawTendon>,
    #[serde(default = "default_direction")]
    direction: i8,
    zero_ticks: i32,
    limits_deg: [f64; 2],
    #[serde(default)]
    multi_turn: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWristServo {
    id: u8,
    series: String,
    #[serde(default)]
    model: String,
    #[serde(default = "default_direction")]
    direction: i8,
    zero_ticks: i32,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWrist {
    name: String,
    bus: String,
    roll_joint: String,
    pitch_joint: String,
    ratio: f64,
    roll_limits_deg: [f64; 2],
    pitch_limits_deg: [f64; 2],
    a: RawWristServo,
    b: RawWristServo,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGirdle {
    joint: String,
    maestro: String,
    channel: u8,
    lever_mm: f64,
    neutral_stroke_mm: f64,
    #[serde(default = "default_direction")]
    direction: i8,
    #[serde(default = "default_stroke")]
    stroke_mm: f64,
    limits_deg: [f64; 2],
}

fn default_stroke() -> f64 {
    L12_STROKE_MM
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPwm {
    joint: String,
    maestro: String,
    channel: u8,
    /// Pulse widths (µs) at the lower and upper joint limit.
    pulse_us: [f64; 2],
    limits_deg: [f64; 2],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAnalog {
    maestro: String,
    channel: u8,
    kind: String,
    joint: String,
    angle_a_deg: Option<f64>,
    raw_a: Option<u16>,
    angle_b_deg: Option<f64>,
    raw_b: Option<u16>,
}

// ---------------------------------------------------------------------------------------------
// Validated settings.

/// Where a bus or board is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DevicePath {
    /// A device node (`/dev/ttyUSB0`, `/dev/serial/by-id/…`, a pty link).
    Port(String),
    /// An in-process emulator.
    Emulated,
}

/// One Feetech bus.
#[derive(Debug, Clone, PartialEq)]
pub struct BusConfig {
    /// Name joints refer to.
    pub name: String,
    /// Device.
    pub path: DevicePath,
    /// Baud rate.
    pub baud: u32,
    /// Series present on the bus.
    pub series: Vec<Series>,
    /// Driver options.
    pub options: DriverOptions,
}

/// One Maestro board.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaestroConfig {
    /// Name channels refer to.
    pub name: String,
    /// Device (the command port).
    pub path: DevicePath,
    /// CRC enabled in the board's settings.
    pub crc: bool,
}

/// A servo as placed in the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoPlacement {
    /// Bus name.
    pub bus: String,
    /// Address and series.
    pub spec: ServoSpec,
    /// Part name (e.g. `SM60CL`), informational.
    pub model: String,
    /// Whether the servo runs in multi-turn mode (angle limits 0/0 on the servo).
    pub multi_turn: bool,
    /// The joint (or `wrist.a`/`wrist.b`) this servo drives, for messages and calibration.
    pub label: String,
}

/// A joint driven by one servo.
#[derive(Debug, Clone, PartialEq)]
pub struct JointConfig {
    /// URDF joint name.
    pub name: String,
    /// The servo.
    pub servo: ServoPlacement,
    /// Transmission.
    pub transmission: JointTransmission,
}

/// The coupled wrist of one arm.
#[derive(Debug, Clone, PartialEq)]
pub struct WristConfig {
    /// Name (e.g. `R_wrist`).
    pub name: String,
    /// URDF roll joint.
    pub roll_joint: String,
    /// URDF pitch joint.
    pub pitch_joint: String,
    /// Servo A.
    pub a: ServoPlacement,
    /// Servo B.
    pub b: ServoPlacement,
    /// Transmission.
    pub transmission: CoupledWrist,
}

/// A girdle joint on a Maestro output.
#[derive(Debug, Clone, PartialEq)]
pub struct GirdleConfig {
    /// URDF joint.
    pub joint: String,
    /// Board.
    pub maestro: String,
    /// Output channel.
    pub channel: Channel,
    /// Transmission.
    pub transmission: GirdleTransmission,
}

/// A hobby (PWM) servo on a Maestro output: neck and face motors, no position feedback.
#[derive(Debug, Clone, PartialEq)]
pub struct PwmConfig {
    /// Joint name (a neck or face joint of robot.toml).
    pub joint: String,
    /// Board.
    pub maestro: String,
    /// Output channel.
    pub channel: Channel,
    /// Joint range.
    pub limits: JointLimits,
    /// Pulse at the lower limit.
    pub pulse_at_lower: QuarterMicros,
    /// Pulse at the upper limit.
    pub pulse_at_upper: QuarterMicros,
}

impl PwmConfig {
    /// The pulse for `angle_rad` (clamped to the limits), linear between the two end pulses.
    pub fn to_pulse(&self, angle_rad: f64) -> Option<QuarterMicros> {
        if !angle_rad.is_finite() {
            return None;
        }
        let span = self.limits.upper_rad - self.limits.lower_rad;
        let t = if span > 0.0 {
            (self.limits.clamp(angle_rad) - self.limits.lower_rad) / span
        } else {
            0.0
        };
        let (low, high) = (
            f64::from(self.pulse_at_lower.get()),
            f64::from(self.pulse_at_upper.get()),
        );
        QuarterMicros::new((low + t * (high - low)).round() as u16).ok()
    }
}

/// What one analog input measures (the emulator computes the same quantity from its world).
#[derive(Debug, Clone, PartialEq)]
pub enum AnalogModel {
    /// Fingertip pressure pad on the finger driven by `finger_joint`.
    Pressure {
        /// Finger flexion joint.
        finger_joint: String,
    },
    /// Potentiometer following `joint`.
    Potentiometer {
        /// Joint.
        joint: String,
        /// Angle (rad) at which the wiper reads `raw_at_a`.
        angle_a_rad: f64,
        /// Reading at `angle_a_rad`.
        raw_at_a: u16,
        /// Angle (rad) at which the wiper reads `raw_at_b`.
        angle_b_rad: f64,
        /// Reading at `angle_b_rad`.
        raw_at_b: u16,
    },
}

/// An analog input.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalogConfig {
    /// Board.
    pub maestro: String,
    /// Channel (0..=11).
    pub channel: Channel,
    /// What it measures and how the emulator computes it.
    pub model: AnalogModel,
}

/// The validated hardware description.
#[derive(Debug, Clone, PartialEq)]
pub struct HardwareConfig {
    /// File it came from.
    pub file: PathBuf,
    /// Feetech buses.
    pub buses: Vec<BusConfig>,
    /// Maestro boards.
    pub maestros: Vec<MaestroConfig>,
    /// Single-servo joints (arms and fingers).
    pub joints: Vec<JointConfig>,
    /// Coupled wrists.
    pub wrists: Vec<WristConfig>,
    /// Girdle actuators.
    pub girdles: Vec<GirdleConfig>,
    /// PWM servos (neck, face).
    pub pwms: Vec<PwmConfig>,
    /// Analog inputs.
    pub analogs: Vec<AnalogConfig>,
}

struct Checker<'a> {
    file: &'a Path,
}

impl Checker<'_> {
    fn error(&self, key: impl Into<String>, message: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            path: self.file.to_path_buf(),
            key: key.into(),
            message: message.into(),
        }
    }

    fn series(&self, key: &str, text: &str) -> Result<Series, ConfigError> {
        Series::parse(text).ok_or_else(|| {
            self.error(
                key,
                format!("unknown series {text:?} (expected sts, scs or smcl)"),
            )
        })
    }

    fn direction(&self, key: &str, direction: i8) -> Result<f64, ConfigError> {
        match direction {
            1 => Ok(1.0),
            -1 => Ok(-1.0),
            other => Err(self.error(key, format!("direction must be 1 or -1, got {other}"))),
        }
    }

    fn limits(&self, key: &str, limits_deg: [f64; 2]) -> Result<JointLimits, ConfigError> {
        let [lower, upper] = limits_deg;
        if !(lower.is_finite() && upper.is_finite() && lower < upper) {
            return Err(self.error(
                key,
                format!("limits must be finite with lower < upper, got [{lower}, {upper}]"),
            ));
        }
        Ok(JointLimits {
            lower_rad: lower.to_radians(),
            upper_rad: upper.to_radians(),
        })
    }

    fn positive(&self, key: &str, value: f64) -> Result<f64, ConfigError> {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err(self.error(key, format!("must be a positive number, got {value}")))
        }
    }
}

/// Servo tick range for validation: the series' single-turn range, or the sign-magnitude
/// range in multi-turn mode.
pub fn tick_range(series: Series, multi_turn: bool) -> (i32, i32) {
    if multi_turn && series != Series::Scs {
        (-ServoTicks::MAX_MAGNITUDE, ServoTicks::MAX_MAGNITUDE)
    } else {
        (0, i32::from(series.map().position_max))
    }
}

fn ticks_per_rad(series: Series) -> f64 {
    series.map().ticks_per_turn / std::f64::consts::TAU
}

fn device_path(path: &str) -> DevicePath {
    if path == "emulated" {
        DevicePath::Emulated
    } else {
        DevicePath::Port(path.to_owned())
    }
}

impl HardwareConfig {
    /// Reads and validates `file`.
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
            path: file.to_path_buf(),
            source,
        })?;
        Self::parse(&text, file)
    }

    /// Validates TOML `text` (as if read from `file`).
    pub fn parse(text: &str, file: &Path) -> Result<Self, ConfigError> {
        let raw: RawHardware = toml::from_str(text).map_err(|error| ConfigError::Parse {
            path: file.to_path_buf(),
            message: error.to_string(),
        })?;
        validate(raw, file)
    }

    /// The same configuration with every bus and board emulated in-process (demo mode).
    pub fn with_all_emulated(mut self) -> Self {
        for bus in &mut self.buses {
            bus.path = DevicePath::Emulated;
        }
        for board in &mut self.maestros {
            board.path = DevicePath::Emulated;
        }
        self
    }

    /// Every servo placement (joints, then wrists' A and B).
    pub fn servos(&self) -> impl Iterator<Item = &ServoPlacement> {
        self.joints
            .iter()
            .map(|joint| &joint.servo)
            .chain(self.wrists.iter().flat_map(|wrist| [&wrist.a, &wrist.b]))
    }

    /// The servos on one bus, in configuration order.
    pub fn servos_on(&self, bus: &str) -> Vec<&ServoPlacement> {
        self.servos().filter(|servo| servo.bus == bus).collect()
    }

    /// Servo output channels of one Maestro board.
    pub fn outputs_on(&self, maestro: &str) -> Vec<Channel> {
        self.girdles
            .iter()
            .filter(|girdle| girdle.maestro == maestro)
            .map(|girdle| girdle.channel)
            .chain(
                self.pwms
                    .iter()
                    .filter(|pwm| pwm.maestro == maestro)
                    .map(|pwm| pwm.channel),
            )
            .collect()
    }

    /// Sets the zero offset of the servo at (`bus`, `id`).
    fn set_zero(&mut self, bus: &str, id: ServoId, zero_ticks: i32) -> bool {
        for joint in &mut self.joints {
            if joint.servo.bus == bus && joint.servo.spec.id == id {
                joint.transmission.mount.zero_ticks = zero_ticks;
                return true;
            }
        }
        for wrist in &mut self.wrists {
            if wrist.a.bus == bus && wrist.a.spec.id == id {
                wrist.transmission.a.zero_ticks = zero_ticks;
                return true;
            }
            if wrist.b.bus == bus && wrist.b.spec.id == id {
                wrist.transmission.b.zero_ticks = zero_ticks;
                return true;
            }
        }
        false
    }
}

fn validate(raw: RawHardware, file: &Path) -> Result<HardwareConfig, ConfigError> {
    let mut resolver = Resolver {
        check: Checker { file },
        buses: Vec::new(),
        maestros: Vec::new(),
        used_ids: HashSet::new(),
        joint_names: HashSet::new(),
        used_channels: HashSet::new(),
    };
    resolver.buses(&raw.bus)?;
    resolver.maestros(&raw.maestro)?;
    let joints = resolver.joints(&raw.joint)?;
    let wrists = resolver.wrists(&raw.wrist)?;
    let girdles = resolver.girdles(&raw.girdle)?;
    let pwms = resolver.pwms(&raw.pwm)?;
    let analogs = resolver.analogs(&raw.analog)?;
    Ok(HardwareConfig {
        file: file.to_path_buf(),
        buses: resolver.buses,
        maestros: resolver.maestros,
        joints,
        wrists,
        girdles,
        pwms,
        analogs,
    })
}

/// The hardware file's tables, resolved one at a time against what the earlier ones declared
/// (buses and boards first, then the devices on them; each id, joint and channel used once).
struct Resolver<'a> {
    check: Checker<'a>,
    buses: Vec<BusConfig>,
    maestros: Vec<MaestroConfig>,
    used_ids: HashSet<(String, u8)>,
    joint_names: HashSet<String>,
    used_channels: HashSet<(String, u8)>,
}

impl Resolver<'_> {
    /// `[[bus]]`.
    fn buses(&mut self, raw: &[RawBus]) -> Result<(), ConfigError> {
        for (index, bus) in raw.iter().enumerate() {
            let key = format!("bus[{index}] ({})", bus.name);
            if self
                .buses
                .iter()
                .any(|other: &BusConfig| other.name == bus.name)
            {
                return Err(self.check.error(&key, "duplicate bus name"));
            }
            if reg::code_from_baud(bus.baud).is_none() {
                return Err(self.check.error(
                    format!("{key}.baud"),
                    format!("{} is not a Feetech baud rate", bus.baud),
                ));
            }
            if bus.series.is_empty() {
                return Err(self
                    .check
                    .error(format!("{key}.series"), "list at least one series"));
            }
            let series = bus
                .series
                .iter()
                .map(|text| self.check.series(&format!("{key}.series"), text))
                .collect::<Result<Vec<_>, _>>()?;
            if bus.timeout_margin_us == 0 || bus.timeout_margin_us > 1_000_000 {
                return Err(self
                    .check
                    .error(format!("{key}.timeout_margin_us"), "must be 1..=1000000"));
            }
            self.buses.push(BusConfig {
                name: bus.name.clone(),
                path: device_path(&bus.path),
                baud: bus.baud,
                series,
                options: DriverOptions {
                    retries: bus.retries,
                    timeout_margin: std::time::Duration::from_micros(bus.timeout_margin_us),
                    ..DriverOptions::default()
                },
            });
        }
        Ok(())
    }

    /// `[[maestro]]`.
    fn maestros(&mut self, raw: &[RawMaestro]) -> Result<(), ConfigError> {
        for (index, board) in raw.iter().enumerate() {
            if self.maestros.iter().any(|other| other.name == board.name) {
                return Err(self.check.error(
                    format!("maestro[{index}] ({})", board.name),
                    "duplicate maestro name",
                ));
            }
            self.maestros.push(MaestroConfig {
                name: board.name.clone(),
                path: device_path(&board.path),
                crc: board.crc,
            });
        }

        Ok(())
    }

    /// One servo on a known bus, of a series that bus lists, with an id used once on it.
    #[allow(clippy::too_many_arguments)]
    fn place(
        &mut self,
        key: &str,
        bus_name: &str,
        id: u8,
        series_text: &str,
        model: &str,
        multi_turn: bool,
        label: &str,
    ) -> Result<ServoPlacement, ConfigError> {
        let bus = self
            .buses
            .iter()
            .find(|bus| bus.name == bus_name)
            .ok_or_else(|| {
                self.check
                    .error(format!("{key}.bus"), format!("unknown bus {bus_name:?}"))
            })?;
        let series = self.check.series(&format!("{key}.series"), series_text)?;
        if !bus.series.contains(&series) {
            return Err(self.check.error(
                format!("{key}.series"),
                format!("series {series} is not listed on bus {bus_name}"),
            ));
        }
        let servo_id = ServoId::new(id)
            .map_err(|error| self.check.error(format!("{key}.id"), error.to_string()))?;
        if !self.used_ids.insert((bus_name.to_owned(), id)) {
            return Err(self.check.error(
                format!("{key}.id"),
                format!("id {id} is used twice on bus {bus_name}"),
            ));
        }
        Ok(ServoPlacement {
            bus: bus_name.to_owned(),
            spec: ServoSpec {
                id: servo_id,
                series,
            },
            model: model.to_owned(),
            multi_turn,
            label: label.to_owned(),
        })
    }

    /// `[[joint]]`: one servo per joint, through a gear or a tendon.
    fn joints(&mut self, raw: &[RawJoint]) -> Result<Vec<JointConfig>, ConfigError> {
        let mut joints = Vec::new();
        for joint in raw {
            let key = format!("joint {}", joint.name);
            if !self.joint_names.insert(joint.name.clone()) {
                return Err(self.check.error(&key, "joint configured twice"));
            }
            let servo = self.place(
                &key,
                &joint.bus,
                joint.id,
                &joint.series,
                &joint.model,
                joint.multi_turn,
                &joint.name,
            )?;
            let limits = self
                .check
                .limits(&format!("{key}.limits_deg"), joint.limits_deg)?;
            let mount = ServoMount {
                direction: self
                    .check
                    .direction(&format!("{key}.direction"), joint.direction)?,
                zero_ticks: joint.zero_ticks,
                ticks_per_rad: ticks_per_rad(servo.spec.series),
                tick_range: tick_range(servo.spec.series, joint.multi_turn),
            };
            let transmission = match (&joint.gear_ratio, &joint.tendon) {
                (Some(ratio), None) => JointTransmission {
                    ratio: self.check.positive(&format!("{key}.gear_ratio"), *ratio)?,
                    mount,
                    limits,
                },
                (None, Some(tendon)) => JointTransmission::tendon(
                    self.check.positive(
                        &format!("{key}.tendon.pulley_radius_mm"),
                        tendon.pulley_radius_mm,
                    )?,
                    self.check
                        .positive(&format!("{key}.tendon.moment_arm_mm"), tendon.moment_arm_mm)?,
                    mount,
                    limits,
                ),
                _ => {
                    return Err(self
                        .check
                        .error(&key, "set exactly one of gear_ratio or tendon"));
                }
            };
            let config = JointConfig {
                name: joint.name.clone(),
                servo,
                transmission,
            };
            check_joint_fits(&self.check, &config)?;
            joints.push(config);
        }

        Ok(joints)
    }

    /// `[[wrist]]`: two servos driving roll and pitch together.
    fn wrists(&mut self, raw: &[RawWrist]) -> Result<Vec<WristConfig>, ConfigError> {
        let mut wrists = Vec::new();
        for wrist in raw {
            let key = format!("wrist {}", wrist.name);
            for joint in [&wrist.roll_joint, &wrist.pitch_joint] {
                if !self.joint_names.insert(joint.clone()) {
                    return Err(self
                        .check
                        .error(&key, format!("joint {joint} configured twice")));
                }
            }
            let servo = |this: &mut Self,
                         side: &str,
                         raw_servo: &RawWristServo|
             -> Result<(ServoPlacement, ServoMount), ConfigError> {
                let side_key = format!("{key}.{side}");
                let label = format!("{}.{side}", wrist.name);
                let placement = this.place(
                    &side_key,
                    &wrist.bus,
                    raw_servo.id,
                    &raw_servo.series,
                    &raw_servo.model,
                    false,
                    &label,
                )?;
                let mount = ServoMount {
                    direction: this
                        .check
                        .direction(&format!("{side_key}.direction"), raw_servo.direction)?,
                    zero_ticks: raw_servo.zero_ticks,
                    ticks_per_rad: ticks_per_rad(placement.spec.series),
                    tick_range: tick_range(placement.spec.series, false),
                };
                Ok((placement, mount))
            };
            let (a, a_mount) = servo(self, "a", &wrist.a)?;
            let (b, b_mount) = servo(self, "b", &wrist.b)?;
            let transmission = CoupledWrist {
                ratio: self.check.positive(&format!("{key}.ratio"), wrist.ratio)?,
                a: a_mount,
                b: b_mount,
                roll_limits: self
                    .check
                    .limits(&format!("{key}.roll_limits_deg"), wrist.roll_limits_deg)?,
                pitch_limits: self
                    .check
                    .limits(&format!("{key}.pitch_limits_deg"), wrist.pitch_limits_deg)?,
            };
            let config = WristConfig {
                name: wrist.name.clone(),
                roll_joint: wrist.roll_joint.clone(),
                pitch_joint: wrist.pitch_joint.clone(),
                a,
                b,
                transmission,
            };
            check_wrist_fits(&self.check, &config)?;
            wrists.push(config);
        }

        Ok(wrists)
    }

    /// A Maestro output or input: a known board, a valid channel number, used once.
    fn claim_channel(
        &mut self,
        key: &str,
        maestro: &str,
        channel: u8,
    ) -> Result<Channel, ConfigError> {
        if !self.maestros.iter().any(|board| board.name == maestro) {
            return Err(self.check.error(
                format!("{key}.maestro"),
                format!("unknown maestro {maestro:?}"),
            ));
        }
        if !self.used_channels.insert((maestro.to_owned(), channel)) {
            return Err(self.check.error(
                format!("{key}.channel"),
                format!("channel {channel} of {maestro} is used twice"),
            ));
        }
        Channel::new(channel).map_err(|error| {
            self.check
                .error(format!("{key}.channel"), error.to_string())
        })
    }

    /// `[[girdle]]`: linear actuators on Maestro outputs.
    fn girdles(&mut self, raw: &[RawGirdle]) -> Result<Vec<GirdleConfig>, ConfigError> {
        let mut girdles = Vec::new();
        for girdle in raw {
            let key = format!("girdle {}", girdle.joint);
            if !self.joint_names.insert(girdle.joint.clone()) {
                return Err(self.check.error(&key, "joint configured twice"));
            }
            let channel = self.claim_channel(&key, &girdle.maestro, girdle.channel)?;
            let transmission = GirdleTransmission {
                lever_mm: self
                    .check
                    .positive(&format!("{key}.lever_mm"), girdle.lever_mm)?,
                neutral_stroke_mm: girdle.neutral_stroke_mm,
                direction: self
                    .check
                    .direction(&format!("{key}.direction"), girdle.direction)?,
                stroke_mm: self
                    .check
                    .positive(&format!("{key}.stroke_mm"), girdle.stroke_mm)?,
                limits: self
                    .check
                    .limits(&format!("{key}.limits_deg"), girdle.limits_deg)?,
            };
            if !(0.0..=transmission.stroke_mm).contains(&transmission.neutral_stroke_mm) {
                return Err(self.check.error(
                    format!("{key}.neutral_stroke_mm"),
                    "must lie within the actuator stroke",
                ));
            }
            for angle in [transmission.limits.lower_rad, transmission.limits.upper_rad] {
                let stroke = transmission.neutral_stroke_mm
                    + transmission.direction * transmission.lever_mm * angle.sin();
                if !(-0.05..=transmission.stroke_mm + 0.05).contains(&stroke) {
                    return Err(self.check.error(
                        format!("{key}.limits_deg"),
                        format!(
                            "limit {:.1}° needs a stroke of {stroke:.1} mm, outside 0..{} mm",
                            angle.to_degrees(),
                            transmission.stroke_mm
                        ),
                    ));
                }
            }
            girdles.push(GirdleConfig {
                joint: girdle.joint.clone(),
                maestro: girdle.maestro.clone(),
                channel,
                transmission,
            });
        }

        Ok(girdles)
    }

    /// `[[pwm]]`: hobby servos (neck, face) on Maestro outputs.
    fn pwms(&mut self, raw: &[RawPwm]) -> Result<Vec<PwmConfig>, ConfigError> {
        let mut pwms = Vec::new();
        for pwm in raw {
            let key = format!("pwm {}", pwm.joint);
            if !self.joint_names.insert(pwm.joint.clone()) {
                return Err(self.check.error(&key, "joint configured twice"));
            }
            let channel = self.claim_channel(&key, &pwm.maestro, pwm.channel)?;
            let mut pulses = [QuarterMicros::from_micros(1500.0); 2];
            for (slot, pulse_us) in pulses.iter_mut().zip(pwm.pulse_us) {
                if !(pulse_us.is_finite() && (500.0..=2500.0).contains(&pulse_us)) {
                    return Err(self.check.error(
                        format!("{key}.pulse_us"),
                        format!("{pulse_us} µs is outside 500..2500 µs"),
                    ));
                }
                *slot = QuarterMicros::from_micros(pulse_us);
            }
            pwms.push(PwmConfig {
                joint: pwm.joint.clone(),
                maestro: pwm.maestro.clone(),
                channel,
                limits: self
                    .check
                    .limits(&format!("{key}.limits_deg"), pwm.limits_deg)?,
                pulse_at_lower: pulses[0],
                pulse_at_upper: pulses[1],
            });
        }

        Ok(pwms)
    }

    /// `[[analog]]`: pressure pads and potentiometers on Maestro inputs.
    fn analogs(&mut self, raw: &[RawAnalog]) -> Result<Vec<AnalogConfig>, ConfigError> {
        let mut analogs = Vec::new();
        for analog in raw {
            let key = format!(
                "analog {}:{} ({})",
                analog.maestro, analog.channel, analog.joint
            );
            self.claim_channel(&key, &analog.maestro, analog.channel)?;
            let channel = Channel::analog(analog.channel).map_err(|error| {
                self.check
                    .error(format!("{key}.channel"), error.to_string())
            })?;
            if !self.joint_names.contains(&analog.joint) && !is_passive_joint(&analog.joint) {
                return Err(self.check.error(
                    format!("{key}.joint"),
                    format!("unknown joint {:?}", analog.joint),
                ));
            }
            let model = match analog.kind.as_str() {
                "pressure" => AnalogModel::Pressure {
                    finger_joint: analog.joint.clone(),
                },
                "potentiometer" => {
                    let (Some(angle_a), Some(raw_a), Some(angle_b), Some(raw_b)) = (
                        analog.angle_a_deg,
                        analog.raw_a,
                        analog.angle_b_deg,
                        analog.raw_b,
                    ) else {
                        return Err(self.check.error(
                            &key,
                            "a potentiometer needs angle_a_deg, raw_a, angle_b_deg and raw_b",
                        ));
                    };
                    if raw_a > 1023
                        || raw_b > 1023
                        || raw_a == raw_b
                        || !(angle_a - angle_b).is_normal()
                    {
                        return Err(self.check.error(
                            &key,
                            "calibration points must differ and readings be 0..=1023",
                        ));
                    }
                    AnalogModel::Potentiometer {
                        joint: analog.joint.clone(),
                        angle_a_rad: angle_a.to_radians(),
                        raw_at_a: raw_a,
                        angle_b_rad: angle_b.to_radians(),
                        raw_at_b: raw_b,
                    }
                }
                other => {
                    return Err(self.check.error(
                        format!("{key}.kind"),
                        format!("unknown kind {other:?} (pressure or potentiometer)"),
                    ));
                }
            };
            analogs.push(AnalogConfig {
                maestro: analog.maestro.clone(),
                channel,
                model,
            });
        }

        Ok(analogs)
    }
}

/// Joints measured but not driven (none in Open Arms today; kept for sensor-only joints).
fn is_passive_joint(_joint: &str) -> bool {
    false
}

fn check_joint_fits(check: &Checker<'_>, joint: &JointConfig) -> Result<(), ConfigError> {
    let mount = joint.transmission.mount;
    let (low, high) = mount.tick_range;
    let key = format!("joint {}", joint.name);
    if !(low..=high).contains(&mount.zero_ticks) {
        return Err(check.error(
            format!("{key}.zero_ticks"),
            format!(
                "{} is outside the servo range {low}..={high}",
                mount.zero_ticks
            ),
        ));
    }
    for angle in [
        joint.transmission.limits.lower_rad,
        joint.transmission.limits.upper_rad,
    ] {
        let raw = f64::from(mount.zero_ticks)
            + mount.direction * joint.transmission.ratio * angle * mount.ticks_per_rad;
        if raw.round() < f64::from(low) || raw.round() > f64::from(high) {
            return Err(check.error(
                format!("{key}.limits_deg"),
                format!(
                    "limit {:.1}° maps to {:.0} ticks, outside the servo range {low}..={high} (check zero_ticks, gear ratio, or set multi_turn)",
                    angle.to_degrees(),
                    raw
                ),
            ));
        }
    }
    Ok(())
}

fn check_wrist_fits(check: &Checker<'_>, wrist: &WristConfig) -> Result<(), ConfigError> {
    let t = &wrist.transmission;
    for (side, mount) in [("a", t.a), ("b", t.b)] {
        let (low, high) = mount.tick_range;
        let key = format!("wrist {}.{side}", wrist.name);
        if !(low..=high).contains(&mount.zero_ticks) {
            return Err(check.error(
                format!("{key}.zero_ticks"),
                format!(
                    "{} is outside the servo range {low}..={high}",
                    mount.zero_ticks
                ),
            ));
        }
        let extreme = t.ratio
            * (t.roll_limits
                .lower_rad
                .abs()
                .max(t.roll_limits.upper_rad.abs())
                + t.pitch_limits
                    .lower_rad
                    .abs()
                    .max(t.pitch_limits.upper_rad.abs()));
        for horn in [-extreme, extreme] {
            let raw = f64::from(mount.zero_ticks) + horn * mount.ticks_per_rad;
            if raw.round() < f64::from(low) || raw.round() > f64::from(high) {
                return Err(check.error(
                    key.clone(),
                    format!(
                        "combined roll+pitch limits need {raw:.0} ticks, outside {low}..={high}"
                    ),
                ));
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Calibration file.

#[derive(Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct RawCalibration {
    #[serde(default)]
    servo: Vec<RawCalibrationEntry>,
}

#[derive(Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct RawCalibrationEntry {
    joint: String,
    bus: String,
    id: u8,
    zero_ticks: i32,
}

/// One recorded zero offset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZeroOffset {
    /// Joint label (`R_elbow_pitch_joint`, or `R_wrist.a`).
    pub joint: String,
    /// Bus.
    pub bus: String,
    /// Servo.
    pub id: ServoId,
    /// Ticks at joint zero.
    pub zero_ticks: i32,
}

/// Reads `file` and applies its zero offsets to `hardware`, validating each entry (the servo
/// exists and drives the named joint, the offset is in range, the joint limits still fit).
pub fn apply_calibration(
    hardware: &HardwareConfig,
    file: &Path,
) -> Result<HardwareConfig, ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
        path: file.to_path_buf(),
        source,
    })?;
    apply_calibration_text(hardware, &text, file)
}

/// [`apply_calibration`] on already-read text.
pub fn apply_calibration_text(
    hardware: &HardwareConfig,
    text: &str,
    file: &Path,
) -> Result<HardwareConfig, ConfigError> {
    let raw: RawCalibration = toml::from_str(text).map_err(|error| ConfigError::Parse {
        path: file.to_path_buf(),
        message: error.to_string(),
    })?;
    let check = Checker { file };
    let mut calibrated = hardware.clone();
    let mut seen: HashMap<(String, u8), ()> = HashMap::new();
    for entry in &raw.servo {
        let key = format!("joint {}", entry.joint);
        if seen.insert((entry.bus.clone(), entry.id), ()).is_some() {
            return Err(check.error(
                &key,
                format!("servo {}/{} calibrated twice", entry.bus, entry.id),
            ));
        }
        let placement = hardware
            .servos()
            .find(|servo| servo.bus == entry.bus && servo.spec.id.get() == entry.id)
            .ok_or_else(|| {
                check.error(
                    &key,
                    format!(
                        "no servo {} on bus {} in {}",
                        entry.id,
                        entry.bus,
                        hardware.file.display()
                    ),
                )
            })?;
        if placement.label != entry.joint {
            return Err(check.error(
                &key,
                format!(
                    "servo {}/{} drives {}, not {}",
                    entry.bus, entry.id, placement.label, entry.joint
                ),
            ));
        }
        let id = placement.spec.id;
        calibrated.set_zero(&entry.bus, id, entry.zero_ticks);
    }
    for joint in &calibrated.joints {
        check_joint_fits(&check, joint)?;
    }
    for wrist in &calibrated.wrists {
        check_wrist_fits(&check, wrist)?;
    }
    Ok(calibrated)
}

/// Reads a calibration file's entries as they are (each id checked; not matched against a
/// hardware file: [`apply_calibration`] does that). `asha-server check` and `calibrate` use it.
pub fn read_calibration(file: &Path) -> Result<Vec<ZeroOffset>, ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
        path: file.to_path_buf(),
        source,
    })?;
    let raw: RawCalibration = toml::from_str(&text).map_err(|error| ConfigError::Parse {
        path: file.to_path_buf(),
        message: error.to_string(),
    })?;
    raw.servo
        .into_iter()
        .map(|entry| {
            let id = ServoId::new(entry.id).map_err(|error| ConfigError::Invalid {
                path: file.to_path_buf(),
                key: format!("joint {}", entry.joint),
                message: error.to_string(),
            })?;
            Ok(ZeroOffset {
                joint: entry.joint,
                bus: entry.bus,
                id,
                zero_ticks: entry.zero_ticks,
            })
        })
        .collect()
}

/// Renders zero offsets as a calibration file.
pub fn render_calibration(offsets: &[ZeroOffset]) -> String {
    let raw = RawCalibration {
        servo: offsets
            .iter()
            .map(|offset| RawCalibrationEntry {
                joint: offset.joint.clone(),
                bus: offset.bus.clone(),
                id: offset.id.get(),
                zero_ticks: offset.zero_ticks,
            })
            .collect(),
    };
    let body = toml::to_string(&raw).unwrap_or_default();
    format!(
        "# Zero offsets recorded by `asha-server calibrate-zero` (ticks at joint angle zero).\n\n{body}"
    )
}

/// Writes a calibration file.
pub fn write_calibration(file: &Path, offsets: &[ZeroOffset]) -> Result<(), ConfigError> {
    std::fs::write(file, render_calibration(offsets)).map_err(|source| ConfigError::Write {
        path: file.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests;

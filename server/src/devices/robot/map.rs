//! The law's flat joint list mapped onto the devices (pure): joint angles to servo ticks and
//! Maestro pulses, servo states and analog readings back to joint readings and pad grams.
//!
//! [`JointMap::new`] resolves the hardware description against the law's joint order once;
//! [`JointMap::goals`] and [`JointMap::readings`] then convert whole frames per step into
//! preallocated buffers, without allocating. Nothing here touches a device or a thread: the
//! workers ([`super::workers`]) carry the converted frames to and from the buses.

use crate::config::hardware::{AnalogModel, HardwareConfig, PwmConfig};
use crate::devices::maestro::{Channel, QuarterMicros};
use crate::devices::servo::driver::ServoState;
use crate::devices::servo::packet::ErrorFlags;
use crate::devices::servo::{ServoId, ServoTicks};
use crate::devices::transmission::{CoupledWrist, GirdleTransmission, JointTransmission};

/// Where one law joint's command goes.
#[derive(Debug, Clone)]
enum Actuator {
    /// A servo through a geared or tendon transmission.
    Servo {
        bus: usize,
        slot: usize,
        transmission: JointTransmission,
    },
    /// One of the two joints of a coupled wrist (both written together).
    WristRoll { wrist: usize },
    /// See `WristRoll`.
    WristPitch { wrist: usize },
    /// A hobby servo on a Maestro output (neck, face).
    Pwm {
        board: usize,
        slot: usize,
        output: PwmConfig,
    },
    /// A linear actuator on a Maestro output.
    Girdle {
        board: usize,
        slot: usize,
        transmission: GirdleTransmission,
    },
}

#[derive(Debug, Clone)]
struct Wrist {
    bus: usize,
    slot_a: usize,
    slot_b: usize,
    roll_joint: usize,
    pitch_joint: usize,
    transmission: CoupledWrist,
}

/// Measured state of one joint, in joint units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointReading {
    /// Position (rad), when fresh.
    pub position_rad: Option<f64>,
    /// Velocity (rad/s).
    pub velocity_rad_s: f64,
    /// Load, fraction of the rated torque, −1..1.
    pub load: Option<f64>,
    /// Temperature (°C).
    pub temperature_c: Option<f64>,
    /// The servo reports an error or is offline.
    pub fault: bool,
    /// The servo is offline (several missed replies).
    pub offline: bool,
    /// The servo reports overheating.
    pub overheated: bool,
    /// The reading is older than this cycle.
    pub stale: bool,
    /// The joint has no position feedback (open-loop actuator).
    pub open_loop: bool,
}

/// One fingertip pad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PadReading {
    /// Raw 0..1023.
    pub raw: u16,
    /// Calibrated grams.
    pub grams: f64,
}

/// How a pad's raw reading becomes grams: linear from the unloaded reading to full scale at
/// raw 1023. The values are the sensor's calibration, from `robot.toml` `[hands]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadCalibration {
    /// Raw reading of an unloaded pad (0..1022).
    pub rest_raw: u16,
    /// Grams at raw 1023.
    pub full_scale_g: f64,
}

impl PadCalibration {
    /// The reading of `raw` (clamped to the sensor's range).
    pub fn reading(&self, raw: u16) -> PadReading {
        let rest = self.rest_raw.min(1022);
        let span = f64::from(1023 - rest);
        let grams = (f64::from(raw.min(1023).saturating_sub(rest)) / span * self.full_scale_g)
            .clamp(0.0, self.full_scale_g);
        PadReading {
            raw: raw.min(1023),
            grams,
        }
    }
}

/// A joint and the hardware description disagree.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("joint {joint}: {message}")]
pub struct MapError {
    /// Joint (or wrist, girdle, output) name.
    pub joint: String,
    /// What is wrong.
    pub message: String,
}

#[derive(Debug, Clone, Copy)]
struct Pad {
    board: usize,
    slot: usize,
}

/// Hand order of the fingertip pads in the protocol: thumb, index, middle, ring, pinky.
const PAD_FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "pinky"];

/// The protocol's pad index (left thumb..pinky, right thumb..pinky) of a finger joint.
fn pad_index(finger_joint: &str) -> Option<usize> {
    let (side, finger) = if let Some(rest) = finger_joint.strip_prefix("L_") {
        (0, rest)
    } else if let Some(rest) = finger_joint.strip_prefix("R_") {
        (5, rest)
    } else {
        return None;
    };
    let finger = PAD_FINGERS
        .iter()
        .position(|name| finger.starts_with(name))?;
    Some(side + finger)
}

/// One frame of device goals, by bus and by board, reused every step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DeviceGoals {
    /// Position goals per Feetech bus (hardware order).
    pub servo_goals: Vec<Vec<(ServoId, ServoTicks)>>,
    /// Servos to switch torque off, per bus.
    pub torque_off: Vec<Vec<ServoId>>,
    /// Output pulses per Maestro board (0 stops a hobby servo's pulses).
    pub pulses: Vec<Vec<(Channel, QuarterMicros)>>,
}

/// The law's joints resolved against the devices.
#[derive(Debug, Clone)]
pub struct JointMap {
    actuators: Vec<Option<Actuator>>,
    wrists: Vec<Wrist>,
    bus_ids: Vec<Vec<ServoId>>,
    outputs: Vec<Vec<Channel>>,
    analog_channels: Vec<Vec<Channel>>,
    pads: [Option<Pad>; 10],
    pad_calibration: PadCalibration,
}

impl JointMap {
    /// Resolves `hardware` against `joint_names` (the law's joint order). `bus_ids` lists the
    /// servo ids of each bus of `hardware.buses`, in the order its driver reports states.
    /// Joints without an actuator get none (they are open loop); every actuator must belong to a
    /// listed joint.
    pub fn new(
        hardware: &HardwareConfig,
        joint_names: &[String],
        bus_ids: Vec<Vec<ServoId>>,
        pad_calibration: PadCalibration,
    ) -> Result<JointMap, MapError> {
        let joint_idx = |name: &str| -> Result<usize, MapError> {
            joint_names
                .iter()
                .position(|joint| joint == name)
                .ok_or_else(|| {
                    mapping(
                        name,
                        "is in the hardware description but not a controlled joint",
                    )
                })
        };
        let bus_idx = |joint: &str, bus: &str| {
            hardware
                .buses
                .iter()
                .position(|candidate| candidate.name == bus)
                .filter(|idx| *idx < bus_ids.len())
                .ok_or_else(|| mapping(joint, &format!("unknown bus {bus}")))
        };
        let slot_of = |joint: &str, bus: usize, id: ServoId| {
            bus_ids[bus]
                .iter()
                .position(|candidate| *candidate == id)
                .ok_or_else(|| mapping(joint, "servo not on its bus"))
        };
        let mut actuators: Vec<Option<Actuator>> = vec![None; joint_names.len()];
        for joint in &hardware.joints {
            let idx = joint_idx(&joint.name)?;
            let bus = bus_idx(&joint.name, &joint.servo.bus)?;
            let slot = slot_of(&joint.name, bus, joint.servo.spec.id)?;
            actuators[idx] = Some(Actuator::Servo {
                bus,
                slot,
                transmission: joint.transmission,
            });
        }
        let mut wrists = Vec::new();
        for wrist in &hardware.wrists {
            let roll_joint = joint_idx(&wrist.roll_joint)?;
            let pitch_joint = joint_idx(&wrist.pitch_joint)?;
            let bus = bus_idx(&wrist.name, &wrist.a.bus)?;
            let slot_a = slot_of(&wrist.name, bus, wrist.a.spec.id)?;
            let slot_b = slot_of(&wrist.name, bus, wrist.b.spec.id)?;
            let index = wrists.len();
            wrists.push(Wrist {
                bus,
                slot_a,
                slot_b,
                roll_joint,
                pitch_joint,
                transmission: wrist.transmission,
            });
            actuators[roll_joint] = Some(Actuator::WristRoll { wrist: index });
            actuators[pitch_joint] = Some(Actuator::WristPitch { wrist: index });
        }
        let board_idx = |joint: &str, maestro: &str| {
            hardware
                .maestros
                .iter()
                .position(|board| board.name == maestro)
                .ok_or_else(|| mapping(joint, &format!("unknown maestro {maestro}")))
        };
        // Output slots follow `HardwareConfig::outputs_on`: girdles first, then hobby servos.
        let mut outputs: Vec<Vec<Channel>> = vec![Vec::new(); hardware.maestros.len()];
        for girdle in &hardware.girdles {
            let idx = joint_idx(&girdle.joint)?;
            let board = board_idx(&girdle.joint, &girdle.maestro)?;
            outputs[board].push(girdle.channel);
            actuators[idx] = Some(Actuator::Girdle {
                board,
                slot: outputs[board].len() - 1,
                transmission: girdle.transmission,
            });
        }
        for pwm in &hardware.pwms {
            let idx = joint_idx(&pwm.joint)?;
            let board = board_idx(&pwm.joint, &pwm.maestro)?;
            outputs[board].push(pwm.channel);
            actuators[idx] = Some(Actuator::Pwm {
                board,
                slot: outputs[board].len() - 1,
                output: pwm.clone(),
            });
        }
        let mut analog_channels: Vec<Vec<Channel>> = vec![Vec::new(); hardware.maestros.len()];
        let mut pads: [Option<Pad>; 10] = [None; 10];
        for analog in &hardware.analogs {
            let board = board_idx("analog input", &analog.maestro)?;
            let slot = analog_channels[board].len();
            analog_channels[board].push(analog.channel);
            if let AnalogModel::Pressure { finger_joint } = &analog.model
                && let Some(pad) = pad_index(finger_joint)
            {
                pads[pad] = Some(Pad { board, slot });
            }
        }
        Ok(JointMap {
            actuators,
            wrists,
            bus_ids,
            outputs,
            analog_channels,
            pads,
            pad_calibration,
        })
    }

    /// Number of law joints.
    pub fn n_joints(&self) -> usize {
        self.actuators.len()
    }

    /// Servo ids per bus, in state order.
    pub fn bus_ids(&self) -> &[Vec<ServoId>] {
        &self.bus_ids
    }

    /// Analog channels read per Maestro board, in reading order.
    pub fn analog_channels(&self) -> &[Vec<Channel>] {
        &self.analog_channels
    }

    /// Whether joint `joint_idx` has an actuator with position feedback.
    pub fn has_feedback(&self, joint_idx: usize) -> bool {
        matches!(
            self.actuators.get(joint_idx),
            Some(Some(
                Actuator::Servo { .. } | Actuator::WristRoll { .. } | Actuator::WristPitch { .. }
            ))
        )
    }

    /// Whether joint `joint_idx` has any actuator.
    pub fn has_actuator(&self, joint_idx: usize) -> bool {
        matches!(self.actuators.get(joint_idx), Some(Some(_)))
    }

    /// Empty goal buffers sized for these devices (allocated once).
    pub fn goal_buffers(&self) -> DeviceGoals {
        DeviceGoals {
            servo_goals: self
                .bus_ids
                .iter()
                .map(|ids| Vec::with_capacity(ids.len()))
                .collect(),
            torque_off: self
                .bus_ids
                .iter()
                .map(|ids| Vec::with_capacity(ids.len()))
                .collect(),
            pulses: self
                .outputs
                .iter()
                .map(|outputs| Vec::with_capacity(outputs.len()))
                .collect(),
        }
    }

    /// Converts the law's commands (`positions_rad[i]`, `torque[i]` in law order) into device
    /// goals. A joint without torque gets torque off (a hobby servo: pulses off); a non-finite or
    /// unconvertible command never reaches a device (its previous goal stands).
    pub fn goals(&self, positions_rad: &[f64], torque: &[bool], out: &mut DeviceGoals) {
        for list in &mut out.servo_goals {
            list.clear();
        }
        for list in &mut out.torque_off {
            list.clear();
        }
        for list in &mut out.pulses {
            list.clear();
        }
        for (joint_idx, actuator) in self.actuators.iter().enumerate() {
            let Some(actuator) = actuator else { continue };
            let position = positions_rad.get(joint_idx).copied().unwrap_or(f64::NAN);
            let torque_on = torque.get(joint_idx).copied().unwrap_or(false);
            match actuator {
                Actuator::Servo {
                    bus,
                    slot,
                    transmission,
                } => {
                    let id = self.bus_ids[*bus][*slot];
                    if !torque_on {
                        out.torque_off[*bus].push(id);
                    } else if let Ok(ticks) = transmission.to_ticks(position) {
                        out.servo_goals[*bus].push((id, ticks));
                    }
                }
                Actuator::WristRoll { .. } | Actuator::WristPitch { .. } => {}
                Actuator::Girdle {
                    board,
                    slot,
                    transmission,
                } => {
                    if torque_on && let Ok(pulse) = transmission.to_pulse(position) {
                        out.pulses[*board].push((self.outputs[*board][*slot], pulse));
                    }
                }
                Actuator::Pwm {
                    board,
                    slot,
                    output,
                } => {
                    // A hobby servo without torque control: "off" stops its pulses.
                    let pulse = if torque_on {
                        output.to_pulse(position)
                    } else {
                        QuarterMicros::new(0).ok()
                    };
                    if let Some(pulse) = pulse {
                        out.pulses[*board].push((self.outputs[*board][*slot], pulse));
                    }
                }
            }
        }
        for wrist in &self.wrists {
            let ids = &self.bus_ids[wrist.bus];
            let (id_a, id_b) = (ids[wrist.slot_a], ids[wrist.slot_b]);
            let torque_on = torque.get(wrist.roll_joint).copied().unwrap_or(false)
                && torque.get(wrist.pitch_joint).copied().unwrap_or(false);
            let roll = positions_rad
                .get(wrist.roll_joint)
                .copied()
                .unwrap_or(f64::NAN);
            let pitch = positions_rad
                .get(wrist.pitch_joint)
                .copied()
                .unwrap_or(f64::NAN);
            match (torque_on, wrist.transmission.to_ticks(roll, pitch)) {
                (true, Ok((a, b))) => {
                    out.servo_goals[wrist.bus].push((id_a, a));
                    out.servo_goals[wrist.bus].push((id_b, b));
                }
                (false, _) => {
                    out.torque_off[wrist.bus].push(id_a);
                    out.torque_off[wrist.bus].push(id_b);
                }
                // A non-finite command never reaches a servo: the previous goal stands.
                (true, Err(_)) => {}
            }
        }
    }

    /// Converts the latest servo states (`states[bus][slot]`, `None` when the servo has never
    /// answered or is offline) into joint readings in law order. Open-loop joints read back
    /// their command (`commanded_rad`), when finite.
    pub fn readings(
        &self,
        states: &[Vec<Option<ServoState>>],
        commanded_rad: &[f64],
        joints: &mut [JointReading],
    ) {
        let state = |bus: usize, slot: usize| {
            states
                .get(bus)
                .and_then(|states| states.get(slot))
                .copied()
                .flatten()
        };
        for (joint_idx, reading) in joints.iter_mut().enumerate() {
            *reading = JointReading::default();
            match self.actuators.get(joint_idx).and_then(Option::as_ref) {
                Some(Actuator::Servo {
                    bus,
                    slot,
                    transmission,
                }) => {
                    if let Some(state) = state(*bus, *slot) {
                        fill_reading(reading, &state, transmission.to_angle(state.position));
                        reading.velocity_rad_s =
                            transmission.to_angular_speed(state.speed_ticks_per_s);
                    } else {
                        reading.offline = true;
                        reading.fault = true;
                    }
                }
                Some(Actuator::WristRoll { wrist } | Actuator::WristPitch { wrist }) => {
                    let wrist_cfg = &self.wrists[*wrist];
                    let a = state(wrist_cfg.bus, wrist_cfg.slot_a);
                    let b = state(wrist_cfg.bus, wrist_cfg.slot_b);
                    if let (Some(a), Some(b)) = (a, b) {
                        let (roll, pitch) =
                            wrist_cfg.transmission.to_angles(a.position, b.position);
                        let angle = if wrist_cfg.roll_joint == joint_idx {
                            roll
                        } else {
                            pitch
                        };
                        let worse = if a.temperature_c >= b.temperature_c {
                            a
                        } else {
                            b
                        };
                        fill_reading(reading, &worse, angle);
                        reading.stale = !(a.fresh && b.fresh);
                        // Both servos make the angle: one that stopped answering voids it.
                        if !(usable(&a) && usable(&b)) {
                            reading.position_rad = None;
                        }
                        reading.fault = reading.fault || !a.error.is_empty() || !b.error.is_empty();
                    } else {
                        reading.offline = true;
                        reading.fault = true;
                    }
                }
                // The L12-R and hobby servos have no position output, and a joint without an
                // actuator has none either: the command is the best estimate.
                Some(Actuator::Girdle { .. } | Actuator::Pwm { .. }) | None => {
                    reading.open_loop = true;
                    reading.position_rad = commanded_rad
                        .get(joint_idx)
                        .copied()
                        .filter(|value| value.is_finite());
                }
            }
        }
    }

    /// Converts the latest analog readings (`analog[board][slot]`, per
    /// [`Self::analog_channels`]) into the ten fingertip pads; a pad without a sensor reads 0.
    pub fn pads(&self, analog: &[Vec<u16>], pads: &mut [PadReading; 10]) {
        for (pad, reading) in self.pads.iter().zip(pads.iter_mut()) {
            let raw = pad
                .as_ref()
                .and_then(|pad| {
                    analog
                        .get(pad.board)
                        .and_then(|values| values.get(pad.slot))
                })
                .copied()
                .unwrap_or(0);
            *reading = self.pad_calibration.reading(raw);
        }
    }
}

fn mapping(joint: &str, message: &str) -> MapError {
    MapError {
        joint: joint.to_owned(),
        message: message.to_owned(),
    }
}

/// Cycles a servo's last position stays usable after it stopped answering (a dropped reply or
/// two must not make a joint lose feedback).
const STALE_POSITION_CYCLES: u32 = 5;

/// Whether a servo's position can still be used.
fn usable(state: &ServoState) -> bool {
    state.fresh || state.age_cycles < STALE_POSITION_CYCLES
}

fn fill_reading(reading: &mut JointReading, state: &ServoState, angle_rad: f64) {
    reading.position_rad = usable(state).then_some(angle_rad);
    reading.load = Some((f64::from(state.load_permille) / 1000.0).clamp(-1.0, 1.0));
    reading.temperature_c = Some(f64::from(state.temperature_c));
    reading.fault = !state.error.is_empty();
    reading.overheated = state.error.contains(ErrorFlags::OVERHEAT);
    reading.stale = !state.fresh;
}

#[cfg(test)]
mod tests;

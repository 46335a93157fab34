//! The emulated world's hook for analog sensors: joint angles published by the simulation, a
//! virtual grasp object, and the models that turn them into Maestro input readings.
//!
//! Whoever runs the simulated robot (the demo runtime, or a test) calls
//! [`World::set_joint_angle`] with the joint angles it computed from the emulated servos
//! through the transmissions; the Maestro emulator samples [`AnalogSource`] on every Get
//! Position.
//!
//! Pressure model: a virtual object sits in every finger's path. Below its contact flexion the
//! pad reads its rest value; beyond it the reading rises linearly to 1023 (the pad's 500 g full
//! scale) at `contact + full_scale` flexion. The finger is not stopped by the object (a
//! documented simplification: the servo model has no contact constraint).
//! Potentiometer model: the wiper is linear in the joint angle between two calibration points.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

pub use crate::config::hardware::AnalogModel;

/// Something that provides the voltage on a Maestro input channel, 0–1023 for 0–5 V.
pub trait AnalogSource: Send + Sync {
    /// Reading of `channel` (0..=23) now.
    fn sample(&self, channel: u8) -> u16;
}

/// Fixed readings, settable at runtime (the default for a stand-alone Maestro emulator).
#[derive(Debug, Default)]
pub struct FixedInputs {
    values: Mutex<[u16; 24]>,
}

impl FixedInputs {
    /// All channels at `value`.
    pub fn uniform(value: u16) -> Self {
        Self {
            values: Mutex::new([value.min(1023); 24]),
        }
    }

    /// Sets one channel's reading.
    pub fn set(&self, channel: u8, value: u16) {
        if let Some(slot) = self
            .values
            .lock()
            .unwrap_or_else(|poison| poison.into_inner())
            .get_mut(usize::from(channel))
        {
            *slot = value.min(1023);
        }
    }
}

impl AnalogSource for FixedInputs {
    fn sample(&self, channel: u8) -> u16 {
        self.values
            .lock()
            .unwrap_or_else(|poison| poison.into_inner())
            .get(usize::from(channel))
            .copied()
            .unwrap_or(0)
    }
}

/// The object a hand closes on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualObject {
    /// Finger flexion (rad) at which the pad touches the object.
    pub contact_rad: f64,
    /// Extra flexion (rad) beyond contact at which the pad saturates.
    pub full_scale_rad: f64,
}

impl Default for VirtualObject {
    fn default() -> Self {
        Self {
            contact_rad: 0.6,
            full_scale_rad: 0.4,
        }
    }
}

#[derive(Debug, Default)]
struct WorldState {
    joint_angles: HashMap<String, f64>,
    object: Option<VirtualObject>,
}

/// Shared simulated-world state.
#[derive(Debug, Default)]
pub struct World {
    state: Mutex<WorldState>,
}

impl World {
    /// A world with the default virtual object in every hand.
    pub fn new() -> Arc<Self> {
        let world = Self::default();
        world.set_object(Some(VirtualObject::default()));
        Arc::new(world)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, WorldState> {
        self.state
            .lock()
            .unwrap_or_else(|poison| poison.into_inner())
    }

    /// Publishes a joint angle (rad).
    pub fn set_joint_angle(&self, joint: &str, angle_rad: f64) {
        let mut state = self.lock();
        if let Some(slot) = state.joint_angles.get_mut(joint) {
            *slot = angle_rad;
        } else {
            state.joint_angles.insert(joint.to_owned(), angle_rad);
        }
    }

    /// The last published angle of `joint` (0 if never published).
    pub fn joint_angle(&self, joint: &str) -> f64 {
        self.lock().joint_angles.get(joint).copied().unwrap_or(0.0)
    }

    /// Places or removes the grasp object.
    pub fn set_object(&self, object: Option<VirtualObject>) {
        self.lock().object = object;
    }

    /// The current grasp object.
    pub fn object(&self) -> Option<VirtualObject> {
        self.lock().object
    }
}

/// The emulated pad's reading with no contact (the real pads' rest value is calibration:
/// `robot.toml` `[hands] pad_rest_raw`).
pub const PAD_REST_RAW: u16 = 8;

/// The reading `model` gives in `world`: the emulated sensor's physics.
pub fn sample(model: &AnalogModel, world: &World) -> u16 {
    match model {
        AnalogModel::Pressure { finger_joint } => {
            let Some(object) = world.object() else {
                return PAD_REST_RAW;
            };
            let flexion = world.joint_angle(finger_joint);
            let depth = (flexion - object.contact_rad) / object.full_scale_rad.max(1e-6);
            let span = f64::from(1023 - PAD_REST_RAW);
            (f64::from(PAD_REST_RAW) + span * depth.clamp(0.0, 1.0)).round() as u16
        }
        AnalogModel::Potentiometer {
            joint,
            angle_a_rad,
            raw_at_a,
            angle_b_rad,
            raw_at_b,
        } => {
            let angle = world.joint_angle(joint);
            let span = angle_b_rad - angle_a_rad;
            let t = if span.abs() < 1e-9 {
                0.0
            } else {
                (angle - angle_a_rad) / span
            };
            let raw = f64::from(*raw_at_a) + t * (f64::from(*raw_at_b) - f64::from(*raw_at_a));
            raw.round().clamp(0.0, 1023.0) as u16
        }
    }
}

/// A Maestro board's inputs computed from the world, per channel.
#[derive(Debug)]
pub struct WorldAnalog {
    world: Arc<World>,
    channels: Vec<Option<AnalogModel>>,
}

impl WorldAnalog {
    /// Inputs of one board: `channels[i]` models channel `i` (unmodelled channels read 0).
    pub fn new(world: Arc<World>, channels: Vec<(u8, AnalogModel)>) -> Self {
        let mut by_channel: Vec<Option<AnalogModel>> = vec![None; 24];
        for (channel, model) in channels {
            if let Some(slot) = by_channel.get_mut(usize::from(channel)) {
                *slot = Some(model);
            }
        }
        Self {
            world,
            channels: by_channel,
        }
    }
}

impl AnalogSource for WorldAnalog {
    fn sample(&self, channel: u8) -> u16 {
        match self.channels.get(usize::from(channel)) {
            Some(Some(model)) => sample(model, &self.world),
            _ => 0,
        }
    }
}

#[cfg(test)]
mod tests;

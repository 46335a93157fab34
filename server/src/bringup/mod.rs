//! Hardware bring-up tools on the same drivers as `run` (docs/bringup.md): `bus` (one Feetech
//! port: scan, ping, read, write, set-id, set-baud, torque, jog, monitor), `maestro` (scan,
//! monitor, set), `check` (the configured robot against what answers) and `calibrate` (guided
//! zero offsets).
//!
//! The commands write their reports to the writers they are given and take a stop flag
//! (Ctrl-C), so the end-to-end tests drive them exactly as a user does.

pub mod bus;
pub mod calibrate;
pub mod check;
pub mod maestro;
pub mod port;

use std::path::Path;

use anyhow::Context;

use crate::config::hardware::DevicePath;
use crate::config::robot::RobotConfig;
use crate::devices::servo::ServoId;

/// The ticks a jog of servo `id` on `port` may reach: the configured joint's URDF limits
/// through its transmission. Refused for servos the configuration does not name as one
/// joint's (a coupled wrist servo moves two joints).
pub fn jog_range(config: &Path, port: &str, id: ServoId) -> anyhow::Result<(i32, i32)> {
    let robot = RobotConfig::load(config)
        .with_context(|| format!("jog needs the joint's limits from {}", config.display()))?;
    let hardware = &robot.hardware;
    let bus = hardware
        .buses
        .iter()
        .find(|bus| matches!(&bus.path, DevicePath::Port(path) if path == port))
        .with_context(|| {
            format!(
                "no [[bus]] in {} has path {port}: jog moves only configured joints",
                hardware.file.display()
            )
        })?;
    let joint = hardware
        .joints
        .iter()
        .find(|joint| joint.servo.bus == bus.name && joint.servo.spec.id == id)
        .with_context(|| {
            format!(
                "servo {id} on bus {} is not a configured joint's servo (coupled wrist servos are jogged through `run`): jog refused",
                bus.name
            )
        })?;
    let limits = joint.transmission.limits;
    let a = joint.transmission.to_ticks(limits.lower_rad)?.get();
    let b = joint.transmission.to_ticks(limits.upper_rad)?.get();
    Ok((a.min(b), a.max(b)))
}

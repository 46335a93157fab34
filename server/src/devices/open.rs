//! Bringing up the configured devices (second config stage: open real ports or build
//! in-process emulators) and the zero-offset calibration command.
//!
//! An `emulated` bus gets one virtual servo per configured placement, resting at its nominal
//! zero (so the demo robot starts in the URDF zero pose), with multi-turn servos configured
//! with angle limits 0/0 as the real ones must be.

use std::path::Path;
use std::sync::{Arc, Mutex};

use crate::config::hardware::{
    BusConfig, ConfigError, DevicePath, HardwareConfig, MaestroConfig, ZeroOffset,
    write_calibration,
};
use crate::devices::maestro::driver::{MaestroBoard, MaestroError};
use crate::devices::robot::JointReading;
use crate::devices::servo::driver::{DriverError, FeetechBus, ServoSpec};
use crate::sim::clock::SimClock;
use crate::sim::feetech::{EmulatedLink, Faults, FeetechBusEmulator, SharedFeetechBus};
use crate::sim::maestro::{MaestroEmulator, MaestroLink, SharedMaestro};
use crate::sim::world::{World, WorldAnalog};

/// Errors bringing up hardware.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HardwareError {
    /// A Feetech bus failed.
    #[error("bus {bus}")]
    Bus {
        /// Bus name.
        bus: String,
        /// Cause.
        #[source]
        source: DriverError,
    },
    /// A Maestro failed.
    #[error("maestro {board}")]
    Maestro {
        /// Board name.
        board: String,
        /// Cause.
        #[source]
        source: MaestroError,
    },
    /// A configuration problem.
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// An opened Feetech bus, with its emulator when emulated.
#[derive(Debug)]
pub struct OpenedBus {
    /// Bus name.
    pub name: String,
    /// Driver.
    pub driver: FeetechBus,
    /// The in-process emulator, for fault injection and the demo's world model.
    pub emulator: Option<SharedFeetechBus>,
}

/// Builds the in-process emulator for one configured bus.
pub fn emulator_for(hardware: &HardwareConfig, bus: &BusConfig) -> FeetechBusEmulator {
    let mut emulator = FeetechBusEmulator::new(bus.baud);
    for joint in hardware
        .joints
        .iter()
        .filter(|joint| joint.servo.bus == bus.name)
    {
        let servo = emulator.add_servo(joint.servo.spec.id, joint.servo.spec.series);
        if joint.servo.multi_turn {
            servo.set_angle_limits(0, 0);
        }
        servo.set_position(f64::from(joint.transmission.mount.zero_ticks));
    }
    for wrist in hardware
        .wrists
        .iter()
        .filter(|wrist| wrist.a.bus == bus.name)
    {
        for (placement, mount) in [
            (&wrist.a, wrist.transmission.a),
            (&wrist.b, wrist.transmission.b),
        ] {
            let servo = emulator.add_servo(placement.spec.id, placement.spec.series);
            servo.set_position(f64::from(mount.zero_ticks));
        }
    }
    emulator
}

/// The servos of the configured bus `bus_name` as `sim-bus --hardware FILE --bus NAME`
/// emulates them: each at its nominal zero, with its configured model's bytes and multi-turn
/// limits. `None` when the hardware file has no such bus.
pub fn sim_bus_servos(
    hardware: &HardwareConfig,
    bus_name: &str,
) -> Option<Vec<crate::sim::pty::SimServo>> {
    hardware.buses.iter().find(|bus| bus.name == bus_name)?;
    let mut servos = Vec::new();
    for joint in hardware
        .joints
        .iter()
        .filter(|joint| joint.servo.bus == bus_name)
    {
        servos.push(crate::sim::pty::SimServo {
            id: joint.servo.spec.id,
            series: joint.servo.spec.series,
            model: crate::devices::servo::reg::model_bytes(&joint.servo.model),
            position: Some(f64::from(joint.transmission.mount.zero_ticks)),
            multi_turn: joint.servo.multi_turn,
        });
    }
    for wrist in hardware
        .wrists
        .iter()
        .filter(|wrist| wrist.a.bus == bus_name)
    {
        for (placement, mount) in [
            (&wrist.a, wrist.transmission.a),
            (&wrist.b, wrist.transmission.b),
        ] {
            servos.push(crate::sim::pty::SimServo {
                id: placement.spec.id,
                series: placement.spec.series,
                model: crate::devices::servo::reg::model_bytes(&placement.model),
                position: Some(f64::from(mount.zero_ticks)),
                multi_turn: placement.multi_turn,
            });
        }
    }
    servos.sort_by_key(|servo| servo.id);
    Some(servos)
}

/// Opens one bus: the serial port at its path, or an in-process emulator timed by `clock`.
pub fn open_bus(
    hardware: &HardwareConfig,
    bus: &BusConfig,
    clock: Arc<dyn SimClock>,
) -> Result<OpenedBus, HardwareError> {
    let specs: Vec<ServoSpec> = hardware
        .servos_on(&bus.name)
        .iter()
        .map(|servo| servo.spec)
        .collect();
    let wrap = |source| HardwareError::Bus {
        bus: bus.name.clone(),
        source,
    };
    let (driver, emulator) = match &bus.path {
        DevicePath::Port(path) => (
            FeetechBus::open(path, bus.baud, &specs, bus.options.clone()).map_err(wrap)?,
            None,
        ),
        DevicePath::Emulated => {
            let emulator = Arc::new(Mutex::new(emulator_for(hardware, bus)));
            let link = EmulatedLink::new(emulator.clone(), clock);
            let driver =
                FeetechBus::with_link(Box::new(link), &specs, bus.options.clone()).map_err(wrap)?;
            (driver, Some(emulator))
        }
    };
    Ok(OpenedBus {
        name: bus.name.clone(),
        driver,
        emulator,
    })
}

/// An opened Maestro board, with its emulator when emulated.
#[derive(Debug)]
pub struct OpenedMaestro {
    /// Board name.
    pub name: String,
    /// Driver.
    pub driver: MaestroBoard,
    /// The in-process emulator.
    pub emulator: Option<SharedMaestro>,
}

/// The emulators of an emulated robot: the simulated world (joint angles in, pad pressure and
/// potentiometers out) and the Feetech emulators by bus name (for fault injection). Only this
/// module and the process assembly ([`crate::app`]) see the emulators' types.
#[derive(Debug, Clone)]
pub struct Emulation {
    world: Arc<World>,
    feetech: Vec<(String, SharedFeetechBus)>,
}

impl Emulation {
    /// The simulated world (virtual object, joint angles).
    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// The in-process Feetech emulators by bus name.
    pub fn feetech(&self) -> &[(String, SharedFeetechBus)] {
        &self.feetech
    }

    /// Tells the world the measured joint angles (the Maestro emulators' pads and
    /// potentiometers follow them).
    pub fn observe_joints(&self, joint_names: &[String], joints: &[JointReading]) {
        for (name, reading) in joint_names.iter().zip(joints) {
            if let Some(position) = reading.position_rad {
                self.world.set_joint_angle(name, position);
            }
        }
    }
}

/// Faults injected into the emulated Feetech buses (`asha-server demo --bus-drop-replies P
/// --bus-corrupt-bytes P --dead-servo JOINT`); all off by default.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BusFaults {
    /// Probability that a servo's reply is not sent.
    pub drop_reply: f64,
    /// Probability, per reply byte, that one of its bits flips.
    pub corrupt_byte: f64,
}

impl BusFaults {
    /// Whether any fault is injected.
    pub fn any(&self) -> bool {
        self.drop_reply > 0.0 || self.corrupt_byte > 0.0
    }
}

impl Emulation {
    /// Injects `faults` into every emulated Feetech bus, each with its own fixed seed (runs
    /// repeat).
    pub fn inject_bus_faults(&self, faults: &BusFaults) {
        for (index, (_, bus)) in self.feetech.iter().enumerate() {
            if let Ok(mut bus) = bus.lock() {
                bus.set_seed(0x5EED_F00D + index as u64);
                bus.set_faults(Faults {
                    drop_reply: faults.drop_reply,
                    corrupt_byte: faults.corrupt_byte,
                    ..Faults::default()
                });
            }
        }
    }

    /// Makes servo `id` of bus `bus` dead from now on (it never answers and ignores writes,
    /// like a servo whose cable came off); false when there is no such emulated servo.
    pub fn kill_servo(&self, bus: &str, id: u8) -> bool {
        self.feetech
            .iter()
            .filter(|(name, _)| name == bus)
            .any(|(_, emulator)| {
                emulator
                    .lock()
                    .ok()
                    .and_then(|mut emulator| emulator.servo_mut(id).map(|servo| servo.dead = true))
                    .is_some()
            })
    }
}

/// Every configured device, opened (not started), with the emulators when any is emulated.
#[derive(Debug)]
pub struct OpenedDevices {
    /// Feetech buses, in `hardware.buses` order.
    pub buses: Vec<OpenedBus>,
    /// Maestro boards, in `hardware.maestros` order.
    pub boards: Vec<OpenedMaestro>,
    /// The emulators, when any device is emulated.
    pub emulation: Option<Emulation>,
}

/// Opens every bus and board of `hardware`: real ports, or emulators timed by `clock`.
pub fn open_devices(
    hardware: &HardwareConfig,
    clock: Arc<dyn SimClock>,
) -> Result<OpenedDevices, HardwareError> {
    let world = World::new();
    let buses = hardware
        .buses
        .iter()
        .map(|bus| open_bus(hardware, bus, clock.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    let boards = hardware
        .maestros
        .iter()
        .map(|board| open_maestro(hardware, board, &world, clock.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    let feetech: Vec<(String, SharedFeetechBus)> = buses
        .iter()
        .filter_map(|bus| {
            bus.emulator
                .clone()
                .map(|emulator| (bus.name.clone(), emulator))
        })
        .collect();
    let any_emulated = !feetech.is_empty() || boards.iter().any(|board| board.emulator.is_some());
    Ok(OpenedDevices {
        buses,
        boards,
        emulation: any_emulated.then_some(Emulation { world, feetech }),
    })
}

/// Opens one Maestro: its command port, or an emulator whose inputs come from `world`.
pub fn open_maestro(
    hardware: &HardwareConfig,
    board: &MaestroConfig,
    world: &Arc<World>,
    clock: Arc<dyn SimClock>,
) -> Result<OpenedMaestro, HardwareError> {
    let outputs = hardware.outputs_on(&board.name);
    let (mut driver, emulator) = match &board.path {
        DevicePath::Port(path) => (
            MaestroBoard::open(path, &outputs).map_err(|source| HardwareError::Maestro {
                board: board.name.clone(),
                source,
            })?,
            None,
        ),
        DevicePath::Emulated => {
            let models = hardware
                .analogs
                .iter()
                .filter(|analog| analog.maestro == board.name)
                .map(|analog| (analog.channel.get(), analog.model.clone()))
                .collect();
            let inputs = Arc::new(WorldAnalog::new(world.clone(), models));
            let output_bytes: Vec<u8> = outputs.iter().map(|channel| channel.get()).collect();
            let mut emulator = MaestroEmulator::new(&output_bytes, inputs);
            emulator.set_crc(board.crc);
            let emulator = Arc::new(Mutex::new(emulator));
            let link = MaestroLink::new(emulator.clone(), clock);
            (
                MaestroBoard::with_link(Box::new(link), &outputs),
                Some(emulator),
            )
        }
    };
    if board.crc {
        driver.set_encoding(crate::devices::maestro::packet::Encoding {
            framing: crate::devices::maestro::packet::Framing::Compact,
            crc: true,
        });
    }
    Ok(OpenedMaestro {
        name: board.name.clone(),
        driver,
        emulator,
    })
}

/// Reads every configured servo's present position and returns it as its zero offset
/// (the robot must be held in the URDF zero pose). Torque is never enabled.
pub fn record_zero_offsets(
    hardware: &HardwareConfig,
    clock: Arc<dyn SimClock>,
) -> Result<Vec<ZeroOffset>, HardwareError> {
    let mut offsets = Vec::new();
    for bus in &hardware.buses {
        let mut opened = open_bus(hardware, bus, clock.clone())?;
        for servo in hardware.servos_on(&bus.name) {
            let ticks = opened
                .driver
                .read_present_position(servo.spec.id)
                .map_err(|source| HardwareError::Bus {
                    bus: bus.name.clone(),
                    source,
                })?;
            offsets.push(ZeroOffset {
                joint: servo.label.clone(),
                bus: bus.name.clone(),
                id: servo.spec.id,
                zero_ticks: ticks.get(),
            });
        }
    }
    Ok(offsets)
}

/// `asha-server calibrate-zero`: loads the hardware file, records the offsets, validates them
/// against the joint limits, and writes the calibration file.
pub fn calibrate_zero(
    hardware_file: &Path,
    out: &Path,
    clock: Arc<dyn SimClock>,
) -> Result<Vec<ZeroOffset>, HardwareError> {
    let hardware = HardwareConfig::load(hardware_file)?;
    let offsets = record_zero_offsets(&hardware, clock)?;
    let text = crate::config::hardware::render_calibration(&offsets);
    crate::config::hardware::apply_calibration_text(&hardware, &text, out)?;
    write_calibration(out, &offsets)?;
    Ok(offsets)
}

#[cfg(test)]
mod tests;

//! The robot's actuators and sensors as the control thread sees them: one flat joint list.
//!
//! [`RobotHardware`] maps the control law's joints onto the configured devices (Feetech servos
//! through their transmissions, the coupled wrists, the girdle actuators on Maestro outputs) and
//! runs one worker thread per Feetech bus plus one for the Maestro boards, so that buses work in
//! parallel and a slow or dead device never stalls the control step.
//! The control thread hands goals to a worker through a latest-value exchange and wakes it; the
//! worker writes them at once (that write is the end of the input-to-servo latency path), then
//! reads the bus state back for the next step.
//! On stop every worker switches its devices off (torque off, pulses off), even after errors.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::clock::Clock;
use crate::config::hardware::HardwareConfig;
use crate::hardware::{HardwareError, OpenedBus, OpenedMaestro, open_bus, open_maestro};
use crate::latency::LatencyWindow;
use crate::maestro::driver::{MaestroBoard, MaestroError};
use crate::maestro::{Channel, QuarterMicros};
use crate::servo::driver::{BusStats, FeetechBus, ServoHealth, ServoState};
use crate::servo::{ServoId, ServoTicks};
use crate::sim::clock::SimClock;
use crate::sim::feetech::SharedFeetechBus;
use crate::sim::world::{AnalogModel, PAD_REST_RAW, World};
use crate::transmission::{CoupledWrist, GirdleTransmission, JointTransmission};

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
        output: crate::config::hardware::PwmConfig,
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

/// Latest goal handed to a worker.
#[derive(Debug, Default)]
struct Exchange {
    goals: Vec<(ServoId, ServoTicks)>,
    torque_off: Vec<ServoId>,
    generation: u64,
    input_stamp_us: Option<u64>,
    states: Vec<ServoState>,
    health: Vec<(ServoId, ServoHealth)>,
    stats: BusStats,
    write_latency: LatencyWindow,
    errors: u64,
    cycle_hz: f64,
}

#[derive(Debug, Default)]
struct Shared {
    exchange: Mutex<Exchange>,
    wake: Condvar,
    stop: AtomicBool,
}

/// Statistics of one bus, for the status stream.
#[derive(Debug, Clone)]
pub struct BusReport {
    /// Bus name.
    pub name: String,
    /// Driver counters.
    pub stats: BusStats,
    /// Driver-level errors (I/O failures).
    pub errors: u64,
    /// Bus cycles (write + read) per second, over the last half second.
    pub cycle_hz: f64,
    /// Input-to-write latency window (µs): operator stamp to sync-write done.
    pub write_latency: LatencyWindow,
}

/// Reads bus statistics without touching the control thread.
#[derive(Clone)]
pub struct BusReportsHandle {
    buses: Vec<(String, Arc<Shared>)>,
}

impl BusReportsHandle {
    /// Per-bus statistics.
    pub fn reports(&self) -> Vec<BusReport> {
        self.buses
            .iter()
            .filter_map(|(name, shared)| {
                shared.exchange.lock().ok().map(|exchange| BusReport {
                    name: name.clone(),
                    stats: exchange.stats,
                    errors: exchange.errors,
                    cycle_hz: exchange.cycle_hz,
                    write_latency: exchange.write_latency.clone(),
                })
            })
            .collect()
    }
}

struct BusWorker {
    name: String,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    ids: Vec<ServoId>,
}

#[derive(Debug, Default)]
struct AuxExchange {
    targets: Vec<Vec<(Channel, QuarterMicros)>>,
    generation: u64,
    analog: Vec<Vec<u16>>,
    errors: u64,
}

#[derive(Debug, Default)]
struct AuxShared {
    exchange: Mutex<AuxExchange>,
    wake: Condvar,
    stop: AtomicBool,
}

struct Pad {
    board: usize,
    slot: usize,
}

/// The robot's devices behind one flat joint list.
pub struct RobotHardware {
    joint_names: Vec<String>,
    actuators: Vec<Option<Actuator>>,
    wrists: Vec<Wrist>,
    buses: Vec<BusWorker>,
    aux: Arc<AuxShared>,
    aux_thread: Option<JoinHandle<()>>,
    girdle_outputs: Vec<Vec<Channel>>,
    pads: [Option<Pad>; 10],
    pad_full_scale_g: f64,
    world: Arc<World>,
    emulated: bool,
    emulators: Vec<(String, SharedFeetechBus)>,
    goal_scratch: Vec<Vec<(ServoId, ServoTicks)>>,
    torque_scratch: Vec<Vec<ServoId>>,
    girdle_scratch: Vec<Vec<(Channel, QuarterMicros)>>,
    ticks_scratch: Vec<Vec<Option<ServoState>>>,
}

/// Why the robot could not be brought up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RobotError {
    /// A device failed to open or start.
    #[error(transparent)]
    Hardware(#[from] HardwareError),
    /// A Feetech bus failed to start.
    #[error("starting bus {bus}: {source}")]
    Start {
        /// Bus.
        bus: String,
        /// Cause.
        source: crate::servo::driver::DriverError,
    },
    /// A Maestro failed to start.
    #[error("starting maestro {board}: {source}")]
    StartMaestro {
        /// Board.
        board: String,
        /// Cause.
        source: MaestroError,
    },
    /// A control joint has no actuator, or an actuator's joint is not controlled.
    #[error("joint {joint}: {message}")]
    Mapping {
        /// Joint name.
        joint: String,
        /// What is wrong.
        message: String,
    },
}

/// Hand order of the fingertip pads in the protocol: thumb, index, middle, ring, pinky.
const PAD_FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "pinky"];

fn pad_index(finger_joint: &str) -> Option<usize> {
    let side = if finger_joint.starts_with("L_") {
        0
    } else if finger_joint.starts_with("R_") {
        5
    } else {
        return None;
    };
    let finger = PAD_FINGERS
        .iter()
        .position(|finger| finger_joint[2..].starts_with(finger))?;
    Some(side + finger)
}

impl RobotHardware {
    /// Opens every device of `hardware` and maps `joint_names` (the law's joint order) onto them.
    /// Joints without an actuator (neck, face, fixed joints without hardware) get none; every
    /// actuator must belong to a listed joint.
    pub fn open(
        hardware: &HardwareConfig,
        joint_names: &[String],
        pad_full_scale_g: f64,
        sim_clock: Arc<dyn SimClock>,
        clock: Arc<dyn Clock>,
    ) -> Result<RobotHardware, RobotError> {
        let world = World::new();
        let joint_idx = |name: &str| -> Result<usize, RobotError> {
            joint_names
                .iter()
                .position(|joint| joint == name)
                .ok_or_else(|| RobotError::Mapping {
                    joint: name.to_owned(),
                    message: "is in the hardware description but not a controlled joint".to_owned(),
                })
        };
        let mut actuators: Vec<Option<Actuator>> = vec![None; joint_names.len()];
        let mut opened_buses: Vec<OpenedBus> = Vec::new();
        let mut emulated = false;
        for bus in &hardware.buses {
            let mut opened = open_bus(hardware, bus, sim_clock.clone())?;
            emulated |= opened.emulator.is_some();
            opened.driver.start().map_err(|source| RobotError::Start {
                bus: bus.name.clone(),
                source,
            })?;
            opened_buses.push(opened);
        }
        let slot_of = |bus_idx: usize, id: ServoId, buses: &[OpenedBus]| -> Option<usize> {
            buses[bus_idx]
                .driver
                .servos()
                .position(|spec| spec.id == id)
        };
        let bus_idx = |name: &str| hardware.buses.iter().position(|bus| bus.name == name);
        for joint in &hardware.joints {
            let idx = joint_idx(&joint.name)?;
            let bus = bus_idx(&joint.servo.bus).ok_or_else(|| RobotError::Mapping {
                joint: joint.name.clone(),
                message: format!("unknown bus {}", joint.servo.bus),
            })?;
            let slot = slot_of(bus, joint.servo.spec.id, &opened_buses).ok_or_else(|| {
                RobotError::Mapping {
                    joint: joint.name.clone(),
                    message: "servo not on its bus".to_owned(),
                }
            })?;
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
            let bus = bus_idx(&wrist.a.bus).ok_or_else(|| RobotError::Mapping {
                joint: wrist.name.clone(),
                message: format!("unknown bus {}", wrist.a.bus),
            })?;
            let missing = || RobotError::Mapping {
                joint: wrist.name.clone(),
                message: "servo not on its bus".to_owned(),
            };
            let slot_a = slot_of(bus, wrist.a.spec.id, &opened_buses).ok_or_else(missing)?;
            let slot_b = slot_of(bus, wrist.b.spec.id, &opened_buses).ok_or_else(missing)?;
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
        let mut boards: Vec<OpenedMaestro> = Vec::new();
        for board in &hardware.maestros {
            let mut opened = open_maestro(hardware, board, &world, sim_clock.clone())?;
            opened
                .driver
                .start()
                .map_err(|source| RobotError::StartMaestro {
                    board: board.name.clone(),
                    source,
                })?;
            boards.push(opened);
        }
        let board_idx = |name: &str| {
            hardware
                .maestros
                .iter()
                .position(|board| board.name == name)
        };
        let mut girdle_outputs: Vec<Vec<Channel>> = vec![Vec::new(); boards.len()];
        // The next output slot of `maestro` (by name) for `joint`'s `channel`.
        let mut output_slot = |joint: &str, maestro: &str, channel: Channel| {
            let board = board_idx(maestro).ok_or_else(|| RobotError::Mapping {
                joint: joint.to_owned(),
                message: format!("unknown maestro {maestro}"),
            })?;
            girdle_outputs[board].push(channel);
            Ok::<_, RobotError>((board, girdle_outputs[board].len() - 1))
        };
        for girdle in &hardware.girdles {
            let idx = joint_idx(&girdle.joint)?;
            let (board, slot) = output_slot(&girdle.joint, &girdle.maestro, girdle.channel)?;
            actuators[idx] = Some(Actuator::Girdle {
                board,
                slot,
                transmission: girdle.transmission,
            });
        }
        for pwm in &hardware.pwms {
            let idx = joint_idx(&pwm.joint)?;
            let (board, slot) = output_slot(&pwm.joint, &pwm.maestro, pwm.channel)?;
            actuators[idx] = Some(Actuator::Pwm {
                board,
                slot,
                output: pwm.clone(),
            });
        }
        let mut analog_channels: Vec<Vec<Channel>> = vec![Vec::new(); boards.len()];
        let mut pads: [Option<Pad>; 10] = Default::default();
        for analog in &hardware.analogs {
            let Some(board) = board_idx(&analog.maestro) else {
                continue;
            };
            let slot = analog_channels[board].len();
            analog_channels[board].push(analog.channel);
            if let AnalogModel::Pressure { finger_joint } = &analog.model
                && let Some(pad) = pad_index(finger_joint)
            {
                pads[pad] = Some(Pad { board, slot });
            }
        }

        let emulators = opened_buses
            .iter()
            .filter_map(|bus| {
                bus.emulator
                    .clone()
                    .map(|emulator| (bus.name.clone(), emulator))
            })
            .collect();
        let buses = opened_buses
            .into_iter()
            .map(|opened| spawn_bus_worker(opened, clock.clone()))
            .collect::<Vec<_>>();
        let aux = Arc::new(AuxShared::default());
        if let Ok(mut exchange) = aux.exchange.lock() {
            exchange.targets = vec![Vec::new(); boards.len()];
            exchange.analog = analog_channels
                .iter()
                .map(|channels| vec![0; channels.len()])
                .collect();
        }
        let aux_thread = spawn_aux_worker(boards, analog_channels, aux.clone());
        let goal_scratch = buses
            .iter()
            .map(|bus| Vec::with_capacity(bus.ids.len()))
            .collect();
        let torque_scratch = buses
            .iter()
            .map(|bus| Vec::with_capacity(bus.ids.len()))
            .collect();
        let ticks_scratch = buses.iter().map(|bus| vec![None; bus.ids.len()]).collect();
        let girdle_scratch = girdle_outputs
            .iter()
            .map(|outputs| Vec::with_capacity(outputs.len()))
            .collect();
        Ok(RobotHardware {
            joint_names: joint_names.to_vec(),
            actuators,
            wrists,
            buses,
            aux,
            aux_thread: Some(aux_thread),
            girdle_outputs,
            pads,
            pad_full_scale_g,
            world,
            emulated,
            emulators,
            goal_scratch,
            torque_scratch,
            girdle_scratch,
            ticks_scratch,
        })
    }

    /// The simulated world (virtual object, joint angles) of an emulated robot.
    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// The in-process Feetech emulators by bus name (fault injection in tests and demos).
    pub fn emulators(&self) -> &[(String, SharedFeetechBus)] {
        &self.emulators
    }

    /// Whether any device is emulated.
    pub fn is_emulated(&self) -> bool {
        self.emulated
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

    /// Hands new position goals to the workers and wakes them.
    /// `positions_rad[i]` and `torque[i]` follow the law's joint order; `input_stamp_us` is the
    /// operator's wall-clock stamp of the sample these goals answer (for latency statistics).
    pub fn write(&mut self, positions_rad: &[f64], torque: &[bool], input_stamp_us: Option<u64>) {
        for goals in &mut self.goal_scratch {
            goals.clear();
        }
        for off in &mut self.torque_scratch {
            off.clear();
        }
        for targets in &mut self.girdle_scratch {
            targets.clear();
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
                    let id = self.buses[*bus].ids[*slot];
                    if !torque_on {
                        self.torque_scratch[*bus].push(id);
                    } else if let Ok(ticks) = transmission.to_ticks(position) {
                        self.goal_scratch[*bus].push((id, ticks));
                    }
                }
                Actuator::WristRoll { .. } | Actuator::WristPitch { .. } => {}
                Actuator::Girdle {
                    board,
                    slot,
                    transmission,
                } => {
                    if torque_on && let Ok(pulse) = transmission.to_pulse(position) {
                        self.girdle_scratch[*board]
                            .push((self.girdle_outputs[*board][*slot], pulse));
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
                        self.girdle_scratch[*board]
                            .push((self.girdle_outputs[*board][*slot], pulse));
                    }
                }
            }
        }
        for wrist in &self.wrists {
            let ids = &self.buses[wrist.bus].ids;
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
                    self.goal_scratch[wrist.bus].push((id_a, a));
                    self.goal_scratch[wrist.bus].push((id_b, b));
                }
                (false, _) => {
                    self.torque_scratch[wrist.bus].push(id_a);
                    self.torque_scratch[wrist.bus].push(id_b);
                }
                // A non-finite command never reaches a servo: the previous goal stands.
                (true, Err(_)) => {}
            }
        }
        for (bus_idx, bus) in self.buses.iter().enumerate() {
            if let Ok(mut exchange) = bus.shared.exchange.lock() {
                exchange.goals.clear();
                exchange
                    .goals
                    .extend_from_slice(&self.goal_scratch[bus_idx]);
                exchange.torque_off.clear();
                exchange
                    .torque_off
                    .extend_from_slice(&self.torque_scratch[bus_idx]);
                exchange.generation += 1;
                exchange.input_stamp_us = input_stamp_us;
            }
            bus.shared.wake.notify_one();
        }
        if let Ok(mut exchange) = self.aux.exchange.lock() {
            for (board, targets) in self.girdle_scratch.iter().enumerate() {
                if let Some(slot) = exchange.targets.get_mut(board) {
                    slot.clear();
                    slot.extend_from_slice(targets);
                }
            }
            exchange.generation += 1;
        }
        self.aux.wake.notify_one();
    }

    /// Reads the latest measured state of every joint (law order) and the fingertip pads.
    pub fn read(
        &mut self,
        joints: &mut [JointReading],
        pads: &mut [PadReading; 10],
        commanded_rad: &[f64],
    ) {
        for (bus_idx, bus) in self.buses.iter().enumerate() {
            let scratch = &mut self.ticks_scratch[bus_idx];
            if let Ok(exchange) = bus.shared.exchange.lock() {
                for (slot, state) in scratch.iter_mut().zip(exchange.states.iter()) {
                    *slot = Some(*state);
                }
                for (slot, (_, health)) in scratch.iter_mut().zip(exchange.health.iter()) {
                    if !health.online
                        && let Some(state) = slot.as_mut()
                    {
                        state.fresh = false;
                        state.age_cycles = state.age_cycles.max(u32::MAX / 2);
                    }
                }
            }
        }
        for (joint_idx, reading) in joints.iter_mut().enumerate() {
            *reading = JointReading::default();
            match self.actuators.get(joint_idx).and_then(Option::as_ref) {
                Some(Actuator::Servo {
                    bus,
                    slot,
                    transmission,
                }) => {
                    if let Some(state) = self.ticks_scratch[*bus][*slot] {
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
                    let a = self.ticks_scratch[wrist_cfg.bus][wrist_cfg.slot_a];
                    let b = self.ticks_scratch[wrist_cfg.bus][wrist_cfg.slot_b];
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
                        reading.fault = reading.fault || !a.error.is_empty() || !b.error.is_empty();
                    } else {
                        reading.offline = true;
                        reading.fault = true;
                    }
                }
                Some(Actuator::Girdle { .. } | Actuator::Pwm { .. }) => {
                    // The L12-R and hobby servos have no position output: the command is the
                    // best estimate.
                    reading.open_loop = true;
                    reading.position_rad = commanded_rad
                        .get(joint_idx)
                        .copied()
                        .filter(|value| value.is_finite());
                }
                None => {
                    reading.open_loop = true;
                    reading.position_rad = commanded_rad
                        .get(joint_idx)
                        .copied()
                        .filter(|value| value.is_finite());
                }
            }
        }
        if self.emulated {
            for (name, reading) in self.joint_names.iter().zip(joints.iter()) {
                if let Some(position) = reading.position_rad {
                    self.world.set_joint_angle(name, position);
                }
            }
        }
        if let Ok(exchange) = self.aux.exchange.lock() {
            for (pad, reading) in self.pads.iter().zip(pads.iter_mut()) {
                let raw = pad
                    .as_ref()
                    .and_then(|pad| {
                        exchange
                            .analog
                            .get(pad.board)
                            .and_then(|values| values.get(pad.slot))
                    })
                    .copied()
                    .unwrap_or(0);
                let span = f64::from(1023 - PAD_REST_RAW);
                let grams = (f64::from(raw.saturating_sub(PAD_REST_RAW)) / span
                    * self.pad_full_scale_g)
                    .clamp(0.0, self.pad_full_scale_g);
                *reading = PadReading {
                    raw: raw.min(1023),
                    grams,
                };
            }
        }
    }

    /// A handle that reads per-bus statistics from another thread.
    pub fn reports_handle(&self) -> BusReportsHandle {
        BusReportsHandle {
            buses: self
                .buses
                .iter()
                .map(|bus| (bus.name.clone(), bus.shared.clone()))
                .collect(),
        }
    }

    /// Stops every worker; each leaves its devices safe (torque off, pulses off).
    pub fn stop(&mut self) {
        for bus in &mut self.buses {
            bus.shared.stop.store(true, Ordering::SeqCst);
            bus.shared.wake.notify_all();
            if let Some(thread) = bus.thread.take() {
                let _ = thread.join();
            }
        }
        self.aux.stop.store(true, Ordering::SeqCst);
        self.aux.wake.notify_all();
        if let Some(thread) = self.aux_thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for RobotHardware {
    fn drop(&mut self) {
        self.stop();
    }
}

fn fill_reading(reading: &mut JointReading, state: &ServoState, angle_rad: f64) {
    reading.position_rad = state
        .fresh
        .then_some(angle_rad)
        .or(Some(angle_rad).filter(|_| state.age_cycles < 5));
    reading.load = Some((f64::from(state.load_permille) / 1000.0).clamp(-1.0, 1.0));
    reading.temperature_c = Some(f64::from(state.temperature_c));
    reading.fault = !state.error.is_empty();
    reading.overheated = state
        .error
        .contains(crate::servo::packet::ErrorFlags::OVERHEAT);
    reading.stale = !state.fresh;
}

/// Period of a bus worker's read cycle when no new goals arrive.
const IDLE_CYCLE: Duration = Duration::from_millis(5);

fn spawn_bus_worker(opened: OpenedBus, clock: Arc<dyn Clock>) -> BusWorker {
    let shared = Arc::new(Shared::default());
    let ids: Vec<ServoId> = opened.driver.servos().map(|spec| spec.id).collect();
    let name = opened.name.clone();
    let worker_shared = shared.clone();
    let mut driver: FeetechBus = opened.driver;
    // The emulator handle stays alive with the driver's link.
    let thread = std::thread::Builder::new()
        .name(format!("bus-{name}"))
        .spawn(move || bus_worker(&mut driver, &worker_shared, clock.as_ref()))
        .expect("spawning a bus worker thread");
    BusWorker {
        name,
        shared,
        thread: Some(thread),
        ids,
    }
}

fn bus_worker(driver: &mut FeetechBus, shared: &Shared, clock: &dyn Clock) {
    let mut goals: Vec<(ServoId, ServoTicks)> = Vec::with_capacity(64);
    let mut torque_off: Vec<ServoId> = Vec::with_capacity(64);
    let mut torque_is_off: Vec<ServoId> = Vec::with_capacity(64);
    let mut seen_generation = 0;
    let mut window_start_us = clock.monotonic_us();
    let mut window_cycles = 0u32;
    while !shared.stop.load(Ordering::SeqCst) {
        let mut input_stamp_us = None;
        let mut fresh_goals = false;
        if let Ok(guard) = shared.exchange.lock() {
            let (mut exchange, _) = shared
                .wake
                .wait_timeout_while(guard, IDLE_CYCLE, |exchange| {
                    exchange.generation == seen_generation && !shared.stop.load(Ordering::SeqCst)
                })
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            if exchange.generation != seen_generation {
                seen_generation = exchange.generation;
                goals.clear();
                goals.extend_from_slice(&exchange.goals);
                torque_off.clear();
                torque_off.extend_from_slice(&exchange.torque_off);
                input_stamp_us = exchange.input_stamp_us.take();
                fresh_goals = true;
            }
        }
        if shared.stop.load(Ordering::SeqCst) {
            break;
        }
        let mut errors = 0;
        if fresh_goals {
            for id in &torque_off {
                if !torque_is_off.contains(id)
                    && driver
                        .write_register(*id, crate::servo::reg::TORQUE_ENABLE, &[0])
                        .is_ok()
                {
                    torque_is_off.push(*id);
                }
            }
            // A servo whose torque comes back on gets its goal first (written below), then torque.
            let mut index = 0;
            while index < torque_is_off.len() {
                let id = torque_is_off[index];
                if !torque_off.contains(&id) && goals.iter().any(|(goal_id, _)| *goal_id == id) {
                    let _ = driver.write_goals(&goals);
                    if driver
                        .write_register(id, crate::servo::reg::TORQUE_ENABLE, &[1])
                        .is_ok()
                    {
                        torque_is_off.swap_remove(index);
                        continue;
                    }
                }
                index += 1;
            }
            if !goals.is_empty() && driver.write_goals(&goals).is_err() {
                errors += 1;
            }
        }
        let written_us = clock.wall_us();
        if driver.read_states().is_err() {
            errors += 1;
        }
        if let Ok(mut exchange) = shared.exchange.lock() {
            if let Some(stamp_us) = input_stamp_us {
                exchange
                    .write_latency
                    .record(written_us.saturating_sub(stamp_us) as f64);
            }
            exchange.states.clear();
            exchange.states.extend_from_slice(driver.states());
            exchange.health.clear();
            let ids: Vec<ServoId> = driver.servos().map(|spec| spec.id).collect();
            for id in ids {
                if let Some(health) = driver.health(id) {
                    exchange.health.push((id, *health));
                }
            }
            exchange.stats = *driver.stats();
            exchange.errors += errors;
            window_cycles += 1;
            let now_us = clock.monotonic_us();
            if now_us.saturating_sub(window_start_us) >= 500_000 {
                exchange.cycle_hz =
                    f64::from(window_cycles) * 1e6 / (now_us - window_start_us) as f64;
                window_start_us = now_us;
                window_cycles = 0;
            }
        }
    }
    // Every stop path leaves the servos without torque.
    for _ in 0..2 {
        if driver.stop().is_ok() {
            break;
        }
    }
}

/// Period of the Maestro worker (analog reads and girdle targets).
const AUX_CYCLE: Duration = Duration::from_millis(5);

fn spawn_aux_worker(
    boards: Vec<OpenedMaestro>,
    analog_channels: Vec<Vec<Channel>>,
    shared: Arc<AuxShared>,
) -> JoinHandle<()> {
    std::thread::Builder::new()
        .name("maestro".to_owned())
        .spawn(move || {
            let mut drivers: Vec<MaestroBoard> =
                boards.into_iter().map(|board| board.driver).collect();
            aux_worker(&mut drivers, &analog_channels, &shared);
        })
        .expect("spawning the maestro worker thread")
}

fn aux_worker(drivers: &mut [MaestroBoard], analog_channels: &[Vec<Channel>], shared: &AuxShared) {
    let mut targets: Vec<Vec<(Channel, QuarterMicros)>> = vec![Vec::new(); drivers.len()];
    let mut values: Vec<Vec<u16>> = analog_channels
        .iter()
        .map(|channels| vec![0; channels.len()])
        .collect();
    let mut seen_generation = 0;
    while !shared.stop.load(Ordering::SeqCst) {
        let mut fresh = false;
        if let Ok(guard) = shared.exchange.lock() {
            let (exchange, _) = shared
                .wake
                .wait_timeout_while(guard, AUX_CYCLE, |exchange| {
                    exchange.generation == seen_generation && !shared.stop.load(Ordering::SeqCst)
                })
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            if exchange.generation != seen_generation {
                seen_generation = exchange.generation;
                for (local, latest) in targets.iter_mut().zip(exchange.targets.iter()) {
                    local.clear();
                    local.extend_from_slice(latest);
                }
                fresh = true;
            }
        }
        let mut errors = 0;
        for (board_idx, driver) in drivers.iter_mut().enumerate() {
            if fresh
                && !targets[board_idx].is_empty()
                && driver.set_targets(&targets[board_idx]).is_err()
            {
                errors += 1;
            }
            let channels = &analog_channels[board_idx];
            if !channels.is_empty()
                && driver
                    .read_analog(channels, &mut values[board_idx])
                    .is_err()
            {
                errors += 1;
            }
        }
        if let Ok(mut exchange) = shared.exchange.lock() {
            for (latest, local) in exchange.analog.iter_mut().zip(values.iter()) {
                latest.clear();
                latest.extend_from_slice(local);
            }
            exchange.errors += errors;
        }
    }
    for driver in drivers.iter_mut() {
        let _ = driver.stop();
    }
}

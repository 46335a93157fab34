//! The robot's actuators and sensors as the control thread sees them: one flat joint list.
//!
//! [`RobotDevices`] joins three parts: the pure [`map::JointMap`] (law joints ↔ servo ticks,
//! Maestro pulses, pad grams), the [`workers`] (one thread per Feetech bus plus one for the
//! Maestro boards, so that buses work in parallel and a slow or dead device never stalls the
//! control step), and the opened devices from [`crate::devices::open`].
//! On stop every worker switches its devices off (torque off, pulses off), even after errors, and
//! the stop reports say per bus whether the servos confirmed it.

pub mod map;
pub mod workers;

use std::sync::Arc;

use crate::clock::Clock;
use crate::config::hardware::HardwareConfig;
use crate::devices::maestro::driver::MaestroError;
use crate::devices::open::{Emulation, HardwareError, OpenedDevices};
use crate::devices::servo::driver::{DriverError, ServoState};

use self::map::{DeviceGoals, JointMap, MapError, PadCalibration};
pub use self::map::{JointReading, PadReading};
use self::workers::{AuxWorker, BusWorker};
pub use self::workers::{BusReport, BusReportsHandle, StopOutcome, StopReport};

/// Why the robot could not be brought up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RobotError {
    /// A device failed to open.
    #[error(transparent)]
    Hardware(#[from] HardwareError),
    /// A Feetech bus failed to start.
    #[error("starting bus {bus}")]
    Start {
        /// Bus.
        bus: String,
        /// Cause.
        #[source]
        source: DriverError,
    },
    /// A Maestro failed to start.
    #[error("starting maestro {board}")]
    StartMaestro {
        /// Board.
        board: String,
        /// Cause.
        #[source]
        source: MaestroError,
    },
    /// A control joint has no actuator, or an actuator's joint is not controlled.
    #[error(transparent)]
    Mapping(#[from] MapError),
}

/// The robot's devices behind one flat joint list.
pub struct RobotDevices {
    joint_names: Vec<String>,
    map: JointMap,
    buses: Vec<BusWorker>,
    aux: AuxWorker,
    emulation: Option<Emulation>,
    goals: DeviceGoals,
    states: Vec<Vec<Option<ServoState>>>,
    analog: Vec<Vec<u16>>,
    stop_reports: Option<Vec<StopReport>>,
}

impl RobotDevices {
    /// Starts the `opened` devices of `hardware`, maps `joint_names` (the law's joint order)
    /// onto them and spawns the workers. Joints without an actuator (fixed joints without
    /// hardware) get none; every actuator must belong to a listed joint.
    pub fn start(
        hardware: &HardwareConfig,
        joint_names: &[String],
        pad_calibration: PadCalibration,
        opened: OpenedDevices,
        clock: Arc<dyn Clock>,
    ) -> Result<RobotDevices, RobotError> {
        let OpenedDevices {
            buses,
            boards,
            emulation,
        } = opened;
        let bus_ids = buses
            .iter()
            .map(|bus| bus.driver.servos().map(|spec| spec.id).collect())
            .collect();
        let map = JointMap::new(hardware, joint_names, bus_ids, pad_calibration)?;
        let mut started_buses = Vec::with_capacity(buses.len());
        for mut bus in buses {
            bus.driver.start().map_err(|source| RobotError::Start {
                bus: bus.name.clone(),
                source,
            })?;
            started_buses.push(bus);
        }
        let mut started_boards = Vec::with_capacity(boards.len());
        for mut board in boards {
            board
                .driver
                .start()
                .map_err(|source| RobotError::StartMaestro {
                    board: board.name.clone(),
                    source,
                })?;
            started_boards.push((board.name, board.driver));
        }
        let buses: Vec<BusWorker> = started_buses
            .into_iter()
            .map(|bus| BusWorker::spawn(bus.name, bus.driver, clock.clone()))
            .collect();
        let aux = AuxWorker::spawn(started_boards, map.analog_channels().to_vec());
        let states = map
            .bus_ids()
            .iter()
            .map(|ids| vec![None; ids.len()])
            .collect();
        let analog = map
            .analog_channels()
            .iter()
            .map(|channels| vec![0; channels.len()])
            .collect();
        Ok(RobotDevices {
            joint_names: joint_names.to_vec(),
            goals: map.goal_buffers(),
            map,
            buses,
            aux,
            emulation,
            states,
            analog,
            stop_reports: None,
        })
    }

    /// The emulators and simulated world of an emulated robot.
    pub fn emulation(&self) -> Option<&Emulation> {
        self.emulation.as_ref()
    }

    /// Whether joint `joint_idx` has an actuator with position feedback.
    pub fn has_feedback(&self, joint_idx: usize) -> bool {
        self.map.has_feedback(joint_idx)
    }

    /// Whether joint `joint_idx` has any actuator.
    pub fn has_actuator(&self, joint_idx: usize) -> bool {
        self.map.has_actuator(joint_idx)
    }

    /// Hands new position goals to the workers and wakes them.
    /// `positions_rad[i]` and `torque[i]` follow the law's joint order; `input_stamp_us` is the
    /// operator's wall-clock stamp of the sample these goals answer (for latency statistics).
    pub fn write(&mut self, positions_rad: &[f64], torque: &[bool], input_stamp_us: Option<u64>) {
        self.map.goals(positions_rad, torque, &mut self.goals);
        for ((bus, goals), torque_off) in self
            .buses
            .iter()
            .zip(&self.goals.servo_goals)
            .zip(&self.goals.torque_off)
        {
            bus.hand_goals(goals, torque_off, input_stamp_us);
        }
        self.aux.hand_pulses(&self.goals.pulses);
    }

    /// Reads the latest measured state of every joint (law order) and the fingertip pads.
    pub fn read(
        &mut self,
        joints: &mut [JointReading],
        pads: &mut [PadReading; 10],
        commanded_rad: &[f64],
    ) {
        for (bus, states) in self.buses.iter().zip(self.states.iter_mut()) {
            bus.copy_states(states);
        }
        self.map.readings(&self.states, commanded_rad, joints);
        if let Some(emulation) = &self.emulation {
            emulation.observe_joints(&self.joint_names, joints);
        }
        self.aux.copy_analog(&mut self.analog);
        self.map.pads(&self.analog, pads);
    }

    /// A handle that reads per-bus statistics from another thread.
    pub fn reports_handle(&self) -> BusReportsHandle {
        workers::reports_handle(&self.buses)
    }

    /// Stops every worker; each leaves its devices safe (torque off, pulses off) and reports
    /// what the device confirmed. A second call returns the first call's reports.
    pub fn stop(&mut self) -> Vec<StopReport> {
        if let Some(reports) = &self.stop_reports {
            return reports.clone();
        }
        let mut reports: Vec<StopReport> =
            self.buses.iter_mut().filter_map(BusWorker::stop).collect();
        reports.extend(self.aux.stop());
        self.stop_reports = Some(reports.clone());
        reports
    }
}

impl Drop for RobotDevices {
    fn drop(&mut self) {
        self.stop();
    }
}

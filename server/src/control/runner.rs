//! The control thread: a fixed-rate loop outside tokio, also woken by fresh operator samples.
//!
//! Each step: read the latest inputs from the [`InputHub`], run tracking IK per arm seeded with
//! the measured joints, call [`law::step`], hand the goals to the bus workers (which write them
//! at once), step the base, and pass a telemetry frame to the publisher through a bounded
//! channel (dropped and counted when full).
//! Telemetry frames are recycled through a return channel, so steady-state steps do not allocate
//! for telemetry.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use asha_protocol::operator_to_robot::{Calibration, Command, FaceChannel, TrackerFrame};
use asha_protocol::robot_to_operator::CommandOutcome;
use nalgebra::Isometry3;

use super::arm::{ArmController, ArmStep, ElbowSource, isometry};
use super::assembly::{OperatorSamples, Sample, assemble_streams, feedback_from_readings};
use super::commands::{self, EStopState};
use super::law::{
    self, IkTarget, JointActivity, LawConfig, LawState, Mode, Side, StepInputs, StepOutputs, Stream,
};
use super::settings::ControllerSettings;
use crate::app::shutdown::Shutdown;
use crate::clock::Clock;
use crate::devices::base::{BaseDriver, BaseVelocity, Odometry};
use crate::devices::robot::{JointReading, PadReading, RobotDevices, StopReport};
use crate::ik::Stopwatch;
use crate::telemetry::latency::LatencyWindow;
use crate::transport::inputs::{InputHub, QueuedCommand, Received};

fn sample<T>(received: &Received<T>) -> Sample<'_, T> {
    Sample {
        value: &received.value,
        rx_us: received.rx_us,
    }
}

/// Latency windows travel with every this-many-th frame.
pub const LATENCY_EVERY: u64 = 20;

/// One arm's IK outcome for telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmTelemetry {
    /// Stage reached (0, 1, 2).
    pub stage: u8,
    /// Position error (m).
    pub position_error_m: f64,
    /// Orientation error (rad).
    pub orientation_error_rad: f64,
    /// Solve time (µs).
    pub solve_time_us: f64,
    /// Jump-limited.
    pub limited: bool,
    /// Workspace-clamped.
    pub clamped: bool,
    /// The arm had a target this step.
    pub active: bool,
    /// The solution stopped short of a self-collision (see `ik::TrackingSolver::set_collision`).
    pub collision_limited: bool,
    /// The closest checked pair within the barrier's activation distance (link indices into
    /// [`TelemetryFrame::collision_links`]).
    pub closest: Option<crate::ik::ClosestPair>,
    /// The elbow goal came from a fresh elbow tracker (not the wrist-based estimate).
    pub elbow_tracked: bool,
}

/// Everything one step reports, in a reusable frame.
#[derive(Debug, Clone)]
pub struct TelemetryFrame {
    /// Wall-clock stamp (µs since the epoch).
    pub stamp_us: u64,
    /// Step counter.
    pub step: u64,
    /// Measured joints, law order.
    pub readings: Vec<JointReading>,
    /// The law's outputs.
    pub outputs: StepOutputs,
    /// Fingertip pads (left thumb..pinky, right thumb..pinky).
    pub pads: [PadReading; 10],
    /// IK per arm (left, right).
    pub arms: [ArmTelemetry; 2],
    /// Link names of the collision model (empty without one), shared with every frame.
    pub collision_links: std::sync::Arc<Vec<String>>,
    /// Base odometry.
    pub odometry: Odometry,
    /// Commands that were not applied (reason per command).
    pub rejected_commands: u64,
    /// Arm calibrations refused (per arm: an unusable operator calibration on arrival or on
    /// `calibrate`, or the configured default on a pilot change); that arm keeps its previous one.
    pub rejected_calibrations: u64,
    /// Telemetry frames dropped because the publisher was behind.
    pub telemetry_dropped: u64,
    /// Whether the latency windows below are filled in (every [`LATENCY_EVERY`] steps).
    pub with_latency: bool,
    /// IK solve times (µs), per step with an active arm.
    pub ik_latency: LatencyWindow,
    /// Whole-step duration (µs).
    pub step_latency: LatencyWindow,
    /// Step period jitter: |actual − nominal| start-to-start (µs).
    pub period_jitter: LatencyWindow,
    /// Input receive to goal hand-off (µs, server-internal).
    pub input_to_goal: LatencyWindow,
}

/// Counters shared with the status publisher.
#[derive(Debug, Default)]
pub struct ControlCounters {
    /// Steps run.
    pub steps: AtomicU64,
    /// Telemetry frames dropped (publisher behind).
    pub telemetry_dropped: AtomicU64,
}

struct WallStopwatch {
    start: Instant,
}

impl Stopwatch for WallStopwatch {
    fn elapsed_us(&self) -> f64 {
        self.start.elapsed().as_secs_f64() * 1e6
    }
}

/// What the control thread needs.
pub struct ControlParts {
    /// What the configuration resolved for the control thread.
    pub settings: Arc<ControllerSettings>,
    /// Operator inputs.
    pub hub: Arc<InputHub>,
    /// Time.
    pub clock: Arc<dyn Clock>,
    /// Devices.
    pub robot: RobotDevices,
    /// The base driver (simulated) or none (external base controller).
    pub base: Option<Box<dyn BaseDriver>>,
    /// Telemetry out.
    pub telemetry: SyncSender<Box<TelemetryFrame>>,
    /// Frames coming back for reuse.
    pub recycled: Receiver<Box<TelemetryFrame>>,
    /// The process's shutdown (the thread polls its lock-free flag).
    pub shutdown: Shutdown,
    /// Shared counters.
    pub counters: Arc<ControlCounters>,
}

/// Why the control thread could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// The law refused its configuration.
    #[error("control law configuration: {0}")]
    Law(#[from] law::LawConfigError),
    /// An arm could not be set up.
    #[error(transparent)]
    Arm(#[from] super::arm::ArmError),
    /// The command queue was already taken.
    #[error("the command queue is already in use")]
    CommandQueue,
    /// The collision model could not be built.
    #[error(transparent)]
    Collision(#[from] crate::ik::CollisionError),
}

struct ArmSlot {
    controller: ArmController,
    /// Law joint index of each IK joint.
    law_joints: Vec<usize>,
    seed: Vec<f64>,
    solution: Vec<f64>,
    /// The other arm's collision shapes (torso frame), refreshed before each solve.
    other_shapes: Vec<crate::ik::Capsule>,
}

fn face_weight_map(config: &LawConfig) -> Vec<(FaceChannel, usize)> {
    FaceChannel::ALL
        .iter()
        .filter_map(|channel| {
            let name = serde_json::to_value(channel).ok()?.as_str()?.to_owned();
            config.face_weight_idx(&name).map(|idx| (*channel, idx))
        })
        .collect()
}

/// The control thread's state.
pub struct Controller {
    parts: ControlParts,
    law_config: LawConfig,
    law_state: LawState,
    inputs: StepInputs,
    arms: Vec<ArmSlot>,
    commands: Receiver<QueuedCommand>,
    face_map: Vec<(FaceChannel, usize)>,
    readings: Vec<JointReading>,
    pads: [PadReading; 10],
    positions: Vec<f64>,
    torque: Vec<bool>,
    arm_telemetry: [ArmTelemetry; 2],
    collision_links: std::sync::Arc<Vec<String>>,
    odometry: Odometry,
    last_tracker_seq: Option<u64>,
    last_pilot_generation: u64,
    last_calibration_seq: Option<u64>,
    // Boxed frames move through the channels as one pointer.
    #[allow(clippy::vec_box)]
    spare: Vec<Box<TelemetryFrame>>,
    ik_latency: LatencyWindow,
    step_latency: LatencyWindow,
    period_jitter: LatencyWindow,
    input_to_goal: LatencyWindow,
    rejected_commands: u64,
    rejected_calibrations: u64,
    step: u64,
    last_step_us: Option<u64>,
    /// Shutdown was requested: every step asks the law to park.
    shutdown_park: bool,
}

impl Controller {
    /// Builds the control state; nothing moves until [`Controller::run`].
    pub fn new(parts: ControlParts) -> Result<Controller, ControlError> {
        let law_config = LawConfig::new(parts.settings.law.clone())?;
        let commands = parts
            .hub
            .take_command_receiver()
            .ok_or(ControlError::CommandQueue)?;
        let mut arms = Vec::new();
        for arm in &parts.settings.ik.arms {
            let controller = ArmController::new(
                &parts.settings.urdf,
                arm,
                &parts.settings.ik,
                &parts.settings.retarget,
            )?;
            let law_joints = controller
                .joint_names()
                .iter()
                .map(|name| law_config.joint_idx(name).unwrap_or(usize::MAX))
                .collect();
            let dof = controller.dof();
            arms.push(ArmSlot {
                controller,
                law_joints,
                seed: vec![0.0; dof],
                solution: vec![0.0; dof],
                other_shapes: Vec::new(),
            });
        }
        let mut collision_links = Vec::new();
        if let Some(config) = &parts.settings.ik.collision {
            let chains: Vec<(&str, &str)> = parts
                .settings
                .ik
                .arms
                .iter()
                .map(|arm| (arm.base.as_str(), arm.tip.as_str()))
                .collect();
            let root = parts
                .settings
                .ik
                .arms
                .first()
                .map_or("torso_link", |arm| arm.torso.as_str());
            let model = crate::ik::CollisionModel::new(
                &parts.settings.urdf,
                root,
                &chains,
                config.clone(),
            )?;
            let counts: Vec<usize> = (0..arms.len())
                .map(|index| model.arm_shape_count(index))
                .collect();
            for (index, slot) in arms.iter_mut().enumerate() {
                slot.controller.set_collision(model.arm(index));
                let others: usize = counts
                    .iter()
                    .enumerate()
                    .filter(|(other, _)| *other != index)
                    .map(|(_, count)| count)
                    .sum();
                slot.other_shapes =
                    vec![crate::ik::Capsule::sphere(Default::default(), 0.0); others];
            }
            collision_links = model.link_names().to_vec();
        }
        let n_joints = law_config.n_joints();
        let face_map = face_weight_map(&law_config);
        Ok(Controller {
            law_state: LawState::new(&law_config),
            inputs: StepInputs::new(&law_config),
            readings: vec![JointReading::default(); n_joints],
            positions: law_config
                .joints()
                .iter()
                .map(|joint| joint.rest_rad)
                .collect(),
            torque: vec![false; n_joints],
            law_config,
            arms,
            commands,
            face_map,
            pads: [PadReading::default(); 10],
            arm_telemetry: [ArmTelemetry::default(); 2],
            collision_links: std::sync::Arc::new(collision_links),
            odometry: Odometry::default(),
            last_tracker_seq: None,
            last_pilot_generation: 0,
            last_calibration_seq: None,
            spare: Vec::new(),
            ik_latency: LatencyWindow::new(),
            step_latency: LatencyWindow::new(),
            period_jitter: LatencyWindow::new(),
            input_to_goal: LatencyWindow::new(),
            rejected_commands: 0,
            rejected_calibrations: 0,
            step: 0,
            last_step_us: None,
            shutdown_park: false,
            parts,
        })
    }

    /// The law's configuration (joint order of every frame).
    pub fn law_config(&self) -> &LawConfig {
        &self.law_config
    }

    /// Runs until shutdown is requested, then stops every device and returns what each
    /// confirmed.
    pub fn run(mut self) -> Vec<StopReport> {
        let period_us = (1e6 / self.parts.settings.control.rate_hz).round() as u64;
        let min_interval_us = self
            .parts
            .settings
            .control
            .min_step_interval_us
            .min(period_us);
        let wake_on_input = self.parts.settings.control.wake_on_input;
        self.parts.hub.set_waker(std::thread::current());
        let clock = self.parts.clock.clone();
        let mut next_us = clock.monotonic_us();
        while !self.parts.shutdown.is_requested() {
            let now = clock.monotonic_us();
            if now < next_us {
                // A fresh operator sample is served at once, but no sooner than the minimum step
                // interval after the previous step; otherwise wait for the periodic deadline.
                let earliest = self.last_step_us.map_or(now, |last| last + min_interval_us);
                let wake_at = if wake_on_input && self.has_fresh_input() {
                    earliest.min(next_us)
                } else {
                    next_us
                };
                if now < wake_at {
                    let remaining = Duration::from_micros(wake_at - now);
                    if wake_on_input {
                        std::thread::park_timeout(remaining);
                    } else {
                        std::thread::sleep(remaining);
                    }
                    continue;
                }
            }
            let start_us = clock.monotonic_us();
            let periodic = start_us >= next_us;
            if periodic {
                // Jitter: how late the periodic step starts against its deadline.
                self.period_jitter
                    .record(start_us.saturating_sub(next_us) as f64);
            }
            self.step(start_us);
            self.last_step_us = Some(start_us);
            self.step_latency
                .record(clock.monotonic_us().saturating_sub(start_us) as f64);
            if periodic {
                next_us += period_us;
                if next_us <= start_us {
                    // Fell behind by more than a period: restart the schedule instead of bursting.
                    next_us = start_us + period_us;
                }
            } else {
                next_us = next_us.max(start_us + min_interval_us);
            }
        }
        self.park_for_shutdown(period_us);
        let reports = self.parts.robot.stop();
        if let Some(base) = self.parts.base.as_mut() {
            let _ = base.stop();
        }
        reports
    }

    /// On shutdown the arms park before torque goes off, so nothing drops under gravity: the
    /// law gets a park request every step until it reports `parked` (or the e-stop is latched,
    /// or torque is off), for at most `[control] shutdown_park_s`. A second Ctrl-C or SIGTERM
    /// ends the parking at once.
    fn park_for_shutdown(&mut self, period_us: u64) {
        let budget_us = (self.parts.settings.control.shutdown_park_s * 1e6) as u64;
        let clock = self.parts.clock.clone();
        let start_us = clock.monotonic_us();
        self.shutdown_park = true;
        let mut outcome = "budget";
        while clock.monotonic_us().saturating_sub(start_us) < budget_us {
            if self.parts.shutdown.is_urgent() {
                outcome = "urgent";
                break;
            }
            self.step(clock.monotonic_us());
            match self.law_state.mode() {
                Mode::Parked => {
                    outcome = "parked";
                    break;
                }
                Mode::EStop | Mode::TorqueOff | Mode::Idle => {
                    outcome = "not_moving";
                    break;
                }
                _ => {}
            }
            std::thread::sleep(Duration::from_micros(period_us));
        }
        let elapsed_ms = clock.monotonic_us().saturating_sub(start_us) as f64 / 1000.0;
        match outcome {
            "parked" => tracing::info!(elapsed_ms, "shutdown: the arms are parked"),
            "not_moving" => tracing::info!(
                mode = ?self.law_state.mode(),
                "shutdown: nothing to park"
            ),
            "urgent" => tracing::warn!(
                elapsed_ms,
                "shutdown: second stop signal, torque goes off without finishing the park"
            ),
            _ if budget_us == 0 => {}
            _ => tracing::warn!(
                elapsed_ms,
                "shutdown: the arms did not reach their rest pose within control.shutdown_park_s; torque goes off"
            ),
        }
    }

    fn has_fresh_input(&self) -> bool {
        self.parts
            .hub
            .trackers
            .latest()
            .is_some_and(|latest| Some(latest.value.header.seq) != self.last_tracker_seq)
            || self.parts.hub.pilot_generation() != self.last_pilot_generation
    }

    /// Applies the commands queued since the previous step and answers each with its real
    /// outcome: the law's command set for this step, or a refusal ([`commands::admit`]).
    fn drain_commands(&mut self) {
        self.inputs.commands = law::Commands::default();
        let estop = EStopState {
            latched: self.law_state.estop_latched(),
            asserted: self.inputs.estop_asserted,
        };
        while let Ok(queued) = self.commands.try_recv() {
            let outcome = match &queued.request.command {
                Command::Calibrate => self.calibrate_now(),
                command => match commands::admit(command, estop, &mut self.inputs.commands) {
                    Ok(()) => CommandOutcome::Accepted,
                    Err(refusal) => {
                        self.rejected_commands += 1;
                        refusal.outcome()
                    }
                },
            };
            queued.answer(outcome);
        }
    }

    /// `calibrate`: re-applies the pilot's latest calibration to every arm.
    fn calibrate_now(&mut self) -> CommandOutcome {
        let Some(latest) = self.parts.hub.calibration.latest() else {
            self.rejected_commands += 1;
            return CommandOutcome::Rejected {
                code: "invalid".to_owned(),
                reason: "no calibration has been received yet".to_owned(),
            };
        };
        // A refused calibration is counted as such by `apply_calibration`.
        match self.apply_calibration(&latest.value) {
            0 => CommandOutcome::Accepted,
            refused => CommandOutcome::Rejected {
                code: "invalid".to_owned(),
                reason: format!(
                    "{refused} arm(s) refused the calibration and keep their previous one"
                ),
            },
        }
    }

    /// Gives `calibration` to every arm; an arm that refuses it keeps its previous one
    /// (counted in `rejected_calibrations`). Returns how many arms refused it.
    fn apply_calibration(&mut self, calibration: &Calibration) -> u64 {
        let mut refused = 0;
        for arm in &mut self.arms {
            if arm.controller.calibrate(calibration).is_err() {
                refused += 1;
            }
        }
        self.rejected_calibrations += refused;
        self.last_calibration_seq = Some(calibration.header.seq);
        refused
    }

    fn tracker_inputs(&mut self, frame: &TrackerFrame, stopwatch: &WallStopwatch) {
        let chest = isometry(frame.chest.position, frame.chest.orientation);
        for index in 0..self.arms.len() {
            // Both arms are solved in turn: each against the other's latest solution.
            if self.arms.len() == 2 {
                let (first, second) = self.arms.split_at_mut(1);
                let (this, that) = if index == 0 {
                    (&mut first[0], &second[0])
                } else {
                    (&mut second[0], &first[0])
                };
                that.controller
                    .collision_shapes(&that.solution, &mut this.other_shapes);
                this.controller.set_other_arm(&this.other_shapes);
            }
            let arm = &mut self.arms[index];
            let side = arm.controller.side();
            let (wrist, elbow) = match side {
                Side::Left => (&frame.left_wrist, &frame.left_elbow),
                Side::Right => (&frame.right_wrist, &frame.right_elbow),
            };
            let telemetry = &mut self.arm_telemetry[side.index()];
            let target = &mut self.inputs.ik[side.index()];
            if !(frame.chest.valid && wrist.valid) {
                target.valid = false;
                telemetry.active = false;
                continue;
            }
            let wrist_in_chest: Isometry3<f64> =
                chest.inverse() * isometry(wrist.position, wrist.orientation);
            let time_s = frame.header.stamp_us as f64 * 1e-6;
            if let Some(elbow) = elbow.as_ref().filter(|elbow| elbow.valid) {
                // Mapped from the chest frame like the wrist; fresh for the configured age.
                let position = nalgebra::Point3::from(elbow.position);
                arm.controller
                    .observe_elbow_tracker(chest.inverse_transform_point(&position).coords, time_s);
            }
            for (seed, law_idx) in arm.seed.iter_mut().zip(&arm.law_joints) {
                let measured = self
                    .readings
                    .get(*law_idx)
                    .and_then(|reading| reading.position_rad);
                *seed = measured
                    .or_else(|| self.positions.get(*law_idx).copied())
                    .unwrap_or(0.0);
            }
            let started = stopwatch.elapsed_us();
            let result: Result<ArmStep, _> = arm.controller.step(
                &wrist_in_chest,
                time_s,
                &arm.seed,
                &mut arm.solution,
                stopwatch,
            );
            let solve_time_us = stopwatch.elapsed_us() - started;
            self.ik_latency.record(solve_time_us);
            match result {
                Ok(step) => {
                    // Every solve's output is within the joint limits and the jump limit. Below
                    // the tight stage it is the loose solution, the bounded move towards a far
                    // target (`jump_limited`) or, for a hand pose without any exact solution
                    // (a wrist orientation beyond the robot's), the position-first best effort:
                    // follow it (flagged in robot/ik), as the paper's loose-stage fallback, so
                    // the hand keeps following the operator's hand.
                    target.valid = true;
                    for (index, value) in arm.solution.iter().enumerate() {
                        target.positions_rad[index] = *value;
                    }
                    *telemetry = ArmTelemetry {
                        stage: step.report.stage.as_u8(),
                        position_error_m: step.report.position_error_m,
                        orientation_error_rad: step.report.orientation_error_rad,
                        solve_time_us,
                        limited: step.report.jump_limited,
                        clamped: step.clamped,
                        active: true,
                        collision_limited: step.report.collision_limited,
                        closest: step.report.closest,
                        elbow_tracked: step.elbow_source == ElbowSource::Tracker,
                    };
                }
                Err(_) => {
                    target.valid = false;
                    *telemetry = ArmTelemetry {
                        active: false,
                        solve_time_us,
                        ..ArmTelemetry::default()
                    };
                }
            }
        }
    }

    /// Runs IK once per new tracker sample (seeded with the measured joints); between samples
    /// the law keeps ramping towards the last solution. Returns the new sample's operator stamp
    /// and receive time.
    fn trackers_step(
        &mut self,
        latest: Option<&Received<TrackerFrame>>,
        stopwatch: &WallStopwatch,
    ) -> (Option<u64>, Option<u64>) {
        let Some(latest) = latest else {
            self.inputs.sample_us[Stream::Trackers.index()] = None;
            for target in &mut self.inputs.ik {
                *target = IkTarget::default();
            }
            for telemetry in &mut self.arm_telemetry {
                telemetry.active = false;
            }
            return (None, None);
        };
        self.inputs.sample_us[Stream::Trackers.index()] = Some(latest.rx_us);
        if Some(latest.value.header.seq) == self.last_tracker_seq {
            return (None, None);
        }
        self.last_tracker_seq = Some(latest.value.header.seq);
        self.tracker_inputs(&latest.value, stopwatch);
        (Some(latest.value.header.stamp_us), Some(latest.rx_us))
    }

    /// One control step at `now_us` (monotonic µs): read the devices and the latest inputs, run
    /// IK and the law, hand the goals to the devices and send a telemetry frame. [`Self::run`]
    /// calls it at the control rate; tests call it directly.
    pub fn step(&mut self, now_us: u64) {
        let stopwatch = WallStopwatch {
            start: Instant::now(),
        };
        let hub = self.parts.hub.clone();
        self.step += 1;
        self.parts.counters.steps.fetch_add(1, Ordering::Relaxed);
        // Feedback first: it seeds IK.
        self.parts
            .robot
            .read(&mut self.readings, &mut self.pads, &self.positions);
        feedback_from_readings(&self.readings, &mut self.inputs.feedback);
        self.drain_commands();
        if self.shutdown_park {
            // Shutdown overrides whatever the operator asked for this step: park.
            let commands = &mut self.inputs.commands;
            commands.park = true;
            commands.hold = false;
            commands.resume = false;
        }
        let pilot = hub.pilot_state();
        if pilot.generation != self.last_pilot_generation {
            self.last_pilot_generation = pilot.generation;
            self.last_tracker_seq = None;
            // A new pilot (or none): back to the configured operator until it calibrates; its
            // calibration's sequence numbers are its own.
            self.last_calibration_seq = None;
            for arm in &mut self.arms {
                if arm.controller.calibrate_default().is_err() {
                    self.rejected_calibrations += 1;
                }
            }
        }
        self.inputs.operator_present = pilot.alive;
        drop(pilot);
        // A new calibration from the pilot is applied as it arrives (the law's rate limits
        // smooth the change of target); `calibrate` re-applies the latest one.
        if let Some(calibration) = hub.calibration.latest()
            && Some(calibration.value.header.seq) != self.last_calibration_seq
        {
            self.apply_calibration(&calibration.value);
        }

        let trackers = hub.trackers.latest();
        let (input_stamp_us, input_rx_us) = self.trackers_step(trackers.as_deref(), &stopwatch);
        let (gloves, hmd, pedals, face, lips) = (
            hub.gloves.latest(),
            hub.hmd.latest(),
            hub.pedals.latest(),
            hub.face.latest(),
            hub.lips.latest(),
        );
        let samples = OperatorSamples {
            gloves: gloves.as_deref().map(sample),
            hmd: hmd.as_deref().map(sample),
            chest: trackers.as_deref().map(|latest| &latest.value.chest),
            pedals: pedals.as_deref().map(sample),
            face: face.as_deref().map(sample),
            lips: lips.as_deref().map(sample),
        };
        assemble_streams(&samples, &self.face_map, &mut self.inputs);

        let mut outputs = self.take_frame();
        law::step(
            &mut self.law_state,
            &self.inputs,
            &self.law_config,
            now_us,
            &mut outputs.outputs,
        );
        for (joint_idx, command) in outputs.outputs.joints.iter().enumerate() {
            self.positions[joint_idx] = command.position_rad;
            self.torque[joint_idx] =
                command.torque_enabled && command.activity != JointActivity::Limp;
        }
        self.parts
            .robot
            .write(&self.positions, &self.torque, input_stamp_us);
        if let Some(rx_us) = input_rx_us {
            self.input_to_goal
                .record(self.parts.clock.monotonic_us().saturating_sub(rx_us) as f64);
        }

        let dt = self.last_step_us.map_or(Duration::ZERO, |last| {
            Duration::from_micros(now_us.saturating_sub(last))
        });
        let command = if outputs.outputs.base_active {
            outputs.outputs.base
        } else {
            BaseVelocity::default()
        };
        if let Some(base) = self.parts.base.as_mut() {
            if let Ok(odometry) = base.step(command, dt.min(Duration::from_millis(100))) {
                self.odometry = odometry;
            }
        } else {
            self.odometry.velocity = command;
        }
        self.send_frame(outputs);
    }

    fn take_frame(&mut self) -> Box<TelemetryFrame> {
        while let Ok(frame) = self.parts.recycled.try_recv() {
            self.spare.push(frame);
        }
        self.spare.pop().unwrap_or_else(|| {
            Box::new(TelemetryFrame {
                stamp_us: 0,
                step: 0,
                readings: self.readings.clone(),
                outputs: StepOutputs::new(&self.law_config),
                pads: [PadReading::default(); 10],
                arms: [ArmTelemetry::default(); 2],
                collision_links: self.collision_links.clone(),
                odometry: Odometry::default(),
                rejected_commands: 0,
                rejected_calibrations: 0,
                telemetry_dropped: 0,
                with_latency: false,
                ik_latency: LatencyWindow::new(),
                step_latency: LatencyWindow::new(),
                period_jitter: LatencyWindow::new(),
                input_to_goal: LatencyWindow::new(),
            })
        })
    }

    fn send_frame(&mut self, mut frame: Box<TelemetryFrame>) {
        frame.stamp_us = self.parts.clock.wall_us();
        frame.step = self.step;
        frame.readings.clear();
        frame.readings.extend_from_slice(&self.readings);
        frame.pads = self.pads;
        frame.arms = self.arm_telemetry;
        frame.odometry = self.odometry;
        frame.rejected_commands = self.rejected_commands;
        frame.rejected_calibrations = self.rejected_calibrations;
        frame.telemetry_dropped = self
            .parts
            .counters
            .telemetry_dropped
            .load(Ordering::Relaxed);
        frame.with_latency = self.step.is_multiple_of(LATENCY_EVERY);
        if frame.with_latency {
            frame.ik_latency.clone_from(&self.ik_latency);
            frame.step_latency.clone_from(&self.step_latency);
            frame.period_jitter.clone_from(&self.period_jitter);
            frame.input_to_goal.clone_from(&self.input_to_goal);
        }
        match self.parts.telemetry.try_send(frame) {
            Ok(()) => {}
            Err(TrySendError::Full(frame) | TrySendError::Disconnected(frame)) => {
                self.parts
                    .counters
                    .telemetry_dropped
                    .fetch_add(1, Ordering::Relaxed);
                self.spare.push(frame);
            }
        }
    }
}

#[cfg(test)]
mod tests;

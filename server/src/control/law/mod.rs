//! The control law: one pure decision step per control tick.
//!
//! [`step`] turns operator inputs, joint feedback and pending commands into joint commands,
//! a base velocity and a status report, enforcing the safety contract in `docs/safety.md`:
//! position, velocity and acceleration limits on every command ([`filter`]), a staged
//! watchdog per input stream ([`watchdog`]), the e-stop latch, soft starts, parking and
//! per-joint derating ([`health`]).
//!
//! It does no I/O, reads no clock (time arrives as a monotonic `now_us`), does not log and,
//! once [`LawState`], [`StepInputs`] and [`StepOutputs`] are built for a config, does not
//! allocate.
//! Inputs use plain types; the control thread converts from and to `asha-protocol`.

pub mod config;
pub mod face;
pub mod filter;
pub mod hands;
pub mod head;
pub mod health;
pub mod pedals;
pub mod watchdog;

#[cfg(test)]
mod tests;

use crate::devices::base::BaseVelocity;

pub use config::{
    DEFAULT_FACE_WEIGHT_NAMES, JointConfig, JointGroup, JointSource, LawConfig, LawConfigError,
    LawSettings, MAX_IK_JOINTS, ParkConfig, Side, SoftStartConfig, Stream, TorquePolicies,
    TorquePolicy,
};
pub use face::FaceTerm;
pub use filter::{FilterLimits, FilterState};
pub use hands::{CalibrationCurve, GloveInput, HandCalibration, HandChannel};
pub use head::{HmdInput, NeckAngles, NeckAxis};
pub use health::{DerateConfig, HealthCause, JointHealth};
pub use pedals::{BaseMapping, N_PEDAL_AXES, PedalAxisConfig, PedalInput};
pub use watchdog::{WatchdogConfig, WatchdogState};

use health::{HealthSample, HealthTracker};
use pedals::BaseLimiter;
use watchdog::{Offer, Watchdog};

/// Below this speed a joint counts as standing still (rad/s).
const STANDSTILL_RAD_S: f64 = 1e-6;

/// The robot-wide mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// No operator yet since start: hold (torque per `torque.idle`).
    Idle,
    /// Ramping up after connect, e-stop release, torque on or a watchdog hold/park.
    SoftStart,
    /// Following the operator (each stream's joints per that stream's watchdog).
    Teleop,
    /// No stream is fresh (or the operator left), or a hold was requested: hold.
    Hold,
    /// Every stream with data is lost, or a park was requested: moving to the rest pose.
    Parking,
    /// At the rest pose (torque per `torque.parked`).
    Parked,
    /// E-stop latched until an explicit release (torque per `torque.estop`).
    EStop,
    /// Torque switched off by command until torque on.
    TorqueOff,
}

/// One arm's IK solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTarget {
    /// Joint targets (rad), indexed by `JointSource::Ik::index`.
    pub positions_rad: [f64; MAX_IK_JOINTS],
    /// The solution may be followed (its trackers were valid and the solver returned one,
    /// at any stage); an invalid solution makes the arm hold.
    pub valid: bool,
}

impl Default for IkTarget {
    fn default() -> Self {
        Self {
            positions_rad: [0.0; MAX_IK_JOINTS],
            valid: false,
        }
    }
}

/// One joint's feedback for this tick. Non-finite values are rejected and counted.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointFeedback {
    /// Measured position (rad).
    pub position_rad: Option<f64>,
    /// Temperature (°C).
    pub temperature_c: Option<f64>,
    /// Load as a signed fraction of the rated torque.
    pub load: Option<f64>,
    /// The driver reports a fault (error flags, lost replies).
    pub driver_fault: bool,
}

/// A torque request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TorqueRequest {
    /// Torque on (refused while the e-stop is latched).
    On,
    /// Torque off, everywhere, at once.
    Off,
}

/// Commands received since the previous step (each applies once).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Commands {
    /// Latch the e-stop.
    pub estop: bool,
    /// Release the e-stop (refused while an e-stop is requested or asserted).
    pub release: bool,
    /// Switch torque on or off.
    pub torque: Option<TorqueRequest>,
    /// Park now and stay parked until `resume` (cancels a requested hold).
    pub park: bool,
    /// Hold the current pose and ignore operator motion until `resume` (cancels a requested
    /// park).
    pub hold: bool,
    /// Leave a requested park or hold.
    pub resume: bool,
}

/// Everything one step reads. Build with [`StepInputs::new`] and overwrite in place.
#[derive(Debug, Clone, PartialEq)]
pub struct StepInputs {
    /// The operator's liveliness token is present.
    pub operator_present: bool,
    /// Receive time (µs, the `now_us` clock) of the latest sample per stream, by [`Stream::index`].
    pub sample_us: [Option<u64>; Stream::COUNT],
    /// IK solutions per arm, by [`Side::index`] (from the latest tracker sample).
    pub ik: [IkTarget; 2],
    /// Glove samples per hand, by [`Side::index`].
    pub gloves: [GloveInput; 2],
    /// Latest HMD sample.
    pub hmd: HmdInput,
    /// Latest pedal sample.
    pub pedals: PedalInput,
    /// Latest face weights, in the config's face weight order.
    pub face_weights: Vec<f64>,
    /// Feedback per joint, in config order.
    pub feedback: Vec<JointFeedback>,
    /// A level-triggered e-stop source (hardware button, dashboard) is asserted.
    pub estop_asserted: bool,
    /// Pending commands.
    pub commands: Commands,
}

impl StepInputs {
    /// Inputs sized for `config`: no operator, no samples, no feedback.
    pub fn new(config: &LawConfig) -> Self {
        Self {
            operator_present: false,
            sample_us: [None; Stream::COUNT],
            ik: [IkTarget::default(); 2],
            gloves: [GloveInput::default(); 2],
            hmd: HmdInput::default(),
            pedals: PedalInput::default(),
            face_weights: vec![0.0; config.settings().face_weight_names.len()],
            feedback: vec![JointFeedback::default(); config.n_joints()],
            estop_asserted: false,
            commands: Commands::default(),
        }
    }
}

/// What a joint did this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointActivity {
    /// Following its operator target.
    Follow,
    /// Braking to and holding a standstill.
    Hold,
    /// Moving to or holding the rest pose at parking speed.
    Park,
    /// Stopped at once where the command was (e-stop or disabled joint with `Hold` policy).
    Frozen,
    /// Torque off; the command tracks the measured position.
    Limp,
}

/// One joint's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCommand {
    /// Commanded position (rad); always finite.
    pub position_rad: f64,
    /// Commanded velocity (rad/s); always finite.
    pub velocity_rad_s: f64,
    /// Torque on.
    pub torque_enabled: bool,
    /// What the joint did.
    pub activity: JointActivity,
    /// Derate state.
    pub health: JointHealth,
}

/// The kind of an active fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// Temperature at the warning level: reduced speed.
    TemperatureWarning,
    /// Temperature at the critical level: disabled.
    OverTemperature,
    /// Sustained high load: reduced speed.
    LoadWarning,
    /// Sustained overload: disabled.
    Overload,
    /// The driver reports a fault: disabled.
    DriverFault,
    /// A joint with feedback has no valid measured position this step.
    NoFeedback,
}

/// An active fault of one joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Fault {
    /// Index into the config's joint list.
    pub joint_idx: usize,
    /// What is wrong.
    pub kind: FaultKind,
}

/// Cumulative counts of rejected (non-finite or malformed) inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectCounters {
    /// Rejected samples per stream, by [`Stream::index`].
    pub per_stream: [u64; Stream::COUNT],
    /// Rejected feedback values (position, temperature, load).
    pub feedback: u64,
}

/// Per-step flags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepFlags {
    /// A release was refused because an e-stop is requested or asserted.
    pub release_refused: bool,
    /// A torque-on was refused because the e-stop is latched.
    pub torque_on_refused: bool,
    /// `now_us` went backwards; no motion was integrated.
    pub clock_regressed: bool,
    /// The step was longer than `max_step_dt_us`; only that much motion was integrated.
    pub dt_clamped: bool,
    /// The trackers are fresh but this arm's IK solution is invalid, so it holds.
    pub ik_invalid: [bool; 2],
}

/// Everything one step writes. Build with [`StepOutputs::new`] and reuse.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutputs {
    /// The mode after this step.
    pub mode: Mode,
    /// One command per joint, in config order.
    pub joints: Vec<JointCommand>,
    /// Base velocity command.
    pub base: BaseVelocity,
    /// The base follows the pedals (false: commanded zero).
    pub base_active: bool,
    /// Watchdog state per stream as the law acts on it (fresh counts as stale while the
    /// operator is absent), by [`Stream::index`].
    pub watchdogs: [WatchdogState; Stream::COUNT],
    /// Active faults (capacity fixed at construction).
    pub faults: Vec<Fault>,
    /// Faults that did not fit (never expected: the capacity is 4 per joint).
    pub faults_dropped: usize,
    /// Cumulative rejected-input counters.
    pub rejected: RejectCounters,
    /// Per-step flags.
    pub flags: StepFlags,
}

impl StepOutputs {
    /// Outputs sized for `config`.
    pub fn new(config: &LawConfig) -> Self {
        let n_joints = config.n_joints();
        Self {
            mode: Mode::Idle,
            joints: config
                .joints()
                .iter()
                .map(|joint| JointCommand {
                    position_rad: joint.rest_rad,
                    velocity_rad_s: 0.0,
                    torque_enabled: false,
                    activity: JointActivity::Limp,
                    health: JointHealth::Normal,
                })
                .collect(),
            base: BaseVelocity::default(),
            base_active: false,
            watchdogs: [WatchdogState::NoData; Stream::COUNT],
            faults: Vec::with_capacity(4 * n_joints),
            faults_dropped: 0,
            rejected: RejectCounters::default(),
            flags: StepFlags::default(),
        }
    }

    fn push_fault(&mut self, fault: Fault) {
        if self.faults.len() < self.faults.capacity() {
            self.faults.push(fault);
        } else {
            self.faults_dropped += 1;
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct JointState {
    filter: FilterState,
    seeded: bool,
    health: HealthTracker,
    ramp_start_us: Option<u64>,
    restart_ramp: bool,
    previous_activity: JointActivity,
}

/// The law's memory between steps.
#[derive(Debug, Clone, PartialEq)]
pub struct LawState {
    mode: Mode,
    last_now_us: Option<u64>,
    estop_latched: bool,
    torque_on: bool,
    park_latched: bool,
    hold_latched: bool,
    operator_seen: bool,
    soft_start_began_us: u64,
    watchdogs: [Watchdog; Stream::COUNT],
    previous_effective: [WatchdogState; Stream::COUNT],
    joints: Vec<JointState>,
    base: BaseLimiter,
    rejected: RejectCounters,
}

impl LawState {
    /// The state at startup: mode `Idle`, torque on, no e-stop, nothing seeded
    /// (joints without feedback start at their rest pose).
    pub fn new(config: &LawConfig) -> Self {
        Self {
            mode: Mode::Idle,
            last_now_us: None,
            estop_latched: false,
            torque_on: true,
            park_latched: false,
            hold_latched: false,
            operator_seen: false,
            soft_start_began_us: 0,
            watchdogs: [Watchdog::default(); Stream::COUNT],
            previous_effective: [WatchdogState::NoData; Stream::COUNT],
            joints: config.joints().iter().map(new_joint_state).collect(),
            base: BaseLimiter::default(),
            rejected: RejectCounters::default(),
        }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The e-stop is latched.
    pub fn estop_latched(&self) -> bool {
        self.estop_latched
    }

    /// A hold was requested and not yet left with `resume`.
    pub fn hold_requested(&self) -> bool {
        self.hold_latched
    }
}

fn new_joint_state(joint: &JointConfig) -> JointState {
    JointState {
        filter: FilterState::at_rest(joint.rest_rad),
        seeded: !joint.has_feedback,
        health: HealthTracker::default(),
        ramp_start_us: None,
        restart_ramp: false,
        previous_activity: JointActivity::Limp,
    }
}

/// Sanitized per-stream data for one step.
struct StreamData {
    effective: [WatchdogState; Stream::COUNT],
    valid: [bool; Stream::COUNT],
    neck: Option<NeckAngles>,
}

fn finite(value: Option<f64>, rejected: &mut u64) -> Option<f64> {
    match value {
        Some(v) if v.is_finite() => Some(v),
        Some(_) => {
            *rejected += 1;
            None
        }
        None => None,
    }
}

/// One control step at `now_us` (monotonic µs, any epoch).
///
/// `state`, `inputs` and `out` must have been built for `config`; mismatched lengths are
/// repaired (which allocates) rather than trusted.
pub fn step(
    state: &mut LawState,
    inputs: &StepInputs,
    config: &LawConfig,
    now_us: u64,
    out: &mut StepOutputs,
) {
    let settings = config.settings();
    let n_joints = config.n_joints();
    debug_assert_eq!(
        state.joints.len(),
        n_joints,
        "LawState built for another config"
    );
    debug_assert_eq!(
        out.joints.len(),
        n_joints,
        "StepOutputs built for another config"
    );
    if state.joints.len() != n_joints {
        *state = LawState::new(config);
    }
    if out.joints.len() != n_joints {
        *out = StepOutputs::new(config);
    }
    out.flags = StepFlags::default();
    out.faults.clear();
    out.faults_dropped = 0;

    // Time.
    let dt_us = match state.last_now_us {
        Some(last_us) if now_us < last_us => {
            out.flags.clock_regressed = true;
            0
        }
        Some(last_us) => now_us - last_us,
        None => 0,
    };
    state.last_now_us = Some(now_us);
    out.flags.dt_clamped = dt_us > settings.max_step_dt_us;
    let dt_s = dt_us.min(settings.max_step_dt_us) as f64 * 1e-6;

    apply_commands(state, inputs, &mut out.flags);
    let streams = update_streams(state, inputs, config, now_us);
    out.watchdogs = streams.effective;

    // Health, before the mode, so a joint that recovers this step ramps.
    for (joint_state, feedback) in state.joints.iter_mut().zip(inputs.feedback.iter()) {
        let sample = HealthSample {
            temperature_c: finite(feedback.temperature_c, &mut state.rejected.feedback),
            load: finite(feedback.load, &mut state.rejected.feedback),
            driver_fault: feedback.driver_fault,
        };
        joint_state.health.update(&sample, &settings.derate, now_us);
    }

    let previous_mode = state.mode;
    let mode = next_mode(state, &streams, config, now_us);
    if mode == Mode::SoftStart && previous_mode != Mode::SoftStart {
        state.soft_start_began_us = now_us;
        for joint_state in &mut state.joints {
            joint_state.restart_ramp = true;
        }
    }
    for stream in Stream::ALL {
        let became_fresh = streams.effective[stream.index()] == WatchdogState::Fresh
            && state.previous_effective[stream.index()] != WatchdogState::Fresh;
        if became_fresh {
            for (joint_state, joint) in state.joints.iter_mut().zip(config.joints()) {
                if joint.source.stream() == Some(stream) {
                    joint_state.restart_ramp = true;
                }
            }
        }
    }
    state.previous_effective = streams.effective;
    state.mode = mode;
    out.mode = mode;

    let trackers_usable = streams.effective[Stream::Trackers.index()] == WatchdogState::Fresh
        && streams.valid[Stream::Trackers.index()];
    for side in Side::ALL {
        out.flags.ik_invalid[side.index()] = trackers_usable && !inputs.ik[side.index()].valid;
    }

    for joint_idx in 0..n_joints {
        let command = step_joint(
            state,
            inputs,
            config,
            &streams,
            JointStep {
                joint_idx,
                mode,
                now_us,
                dt_s,
            },
        );
        out.joints[joint_idx] = command;
        report_faults(state, inputs, config, joint_idx, out);
    }

    // Base: follows the pedals only in teleop with fresh, valid pedals and the deadman held.
    let pedals = Stream::Pedals.index();
    let base_active = matches!(mode, Mode::Teleop | Mode::SoftStart)
        && streams.effective[pedals] == WatchdogState::Fresh
        && streams.valid[pedals]
        && (inputs.pedals.deadman || !settings.base.require_deadman);
    out.base = if base_active {
        let desired = pedals::pedal_velocity(&inputs.pedals, &settings.base);
        state.base.step(desired, &settings.base, dt_s)
    } else {
        state.base.stop()
    };
    out.base_active = base_active;
    out.rejected = state.rejected;
}

fn apply_commands(state: &mut LawState, inputs: &StepInputs, flags: &mut StepFlags) {
    let commands = &inputs.commands;
    let estop_requested = commands.estop || inputs.estop_asserted;
    if estop_requested {
        state.estop_latched = true;
        if commands.release {
            flags.release_refused = true;
        }
    } else if commands.release {
        state.estop_latched = false;
    }
    match commands.torque {
        Some(TorqueRequest::Off) => state.torque_on = false,
        Some(TorqueRequest::On) if state.estop_latched => flags.torque_on_refused = true,
        Some(TorqueRequest::On) => state.torque_on = true,
        None => {}
    }
    if commands.park {
        state.park_latched = true;
        state.hold_latched = false;
    } else if commands.hold {
        state.hold_latched = true;
        state.park_latched = false;
    } else if commands.resume {
        state.park_latched = false;
        state.hold_latched = false;
    }
}

fn update_streams(
    state: &mut LawState,
    inputs: &StepInputs,
    config: &LawConfig,
    now_us: u64,
) -> StreamData {
    let settings = config.settings();
    let neck = inputs.hmd.neck_angles();
    let ik_valid = Side::ALL.iter().all(|side| {
        let target = &inputs.ik[side.index()];
        !target.valid
            || target.positions_rad[..config.ik_len(*side)]
                .iter()
                .all(|q| q.is_finite())
    });
    let mut valid = [false; Stream::COUNT];
    valid[Stream::Trackers.index()] = ik_valid;
    valid[Stream::Hmd.index()] = neck.is_some();
    valid[Stream::Gloves.index()] = inputs.gloves.iter().all(GloveInput::is_valid);
    valid[Stream::Pedals.index()] = inputs.pedals.is_valid();
    valid[Stream::Face.index()] = face::face_weights_valid(&inputs.face_weights);
    let mut effective = [WatchdogState::NoData; Stream::COUNT];
    for stream in Stream::ALL {
        let idx = stream.index();
        let watchdog = &mut state.watchdogs[idx];
        if watchdog.offer(inputs.sample_us[idx], valid[idx], now_us) == Offer::Rejected {
            state.rejected.per_stream[idx] += 1;
        }
        let raw = watchdog.state(&settings.watchdogs[idx], now_us);
        effective[idx] = if raw == WatchdogState::Fresh && !inputs.operator_present {
            WatchdogState::Stale
        } else {
            raw
        };
    }
    StreamData {
        effective,
        valid,
        neck,
    }
}

fn all_at_rest(state: &LawState, config: &LawConfig) -> bool {
    let tolerance_rad = config.settings().park.tolerance_rad;
    state
        .joints
        .iter()
        .zip(config.joints())
        .filter(|(joint_state, _)| {
            joint_state.seeded && !matches!(joint_state.health.health(), JointHealth::Disabled(_))
        })
        .all(|(joint_state, joint)| {
            (joint_state.filter.position_rad - joint.rest_rad).abs() <= tolerance_rad
                && joint_state.filter.velocity_rad_s.abs() <= STANDSTILL_RAD_S
        })
}

fn next_mode(state: &mut LawState, streams: &StreamData, config: &LawConfig, now_us: u64) -> Mode {
    if state.estop_latched {
        return Mode::EStop;
    }
    if !state.torque_on {
        return Mode::TorqueOff;
    }
    let previous = state.mode;
    let parking_done = previous == Mode::Parking && all_at_rest(state, config);
    let park_or_parked = || {
        if previous == Mode::Parked || parking_done {
            Mode::Parked
        } else {
            Mode::Parking
        }
    };
    if state.park_latched {
        return park_or_parked();
    }
    if state.hold_latched {
        return Mode::Hold;
    }
    let best = streams
        .effective
        .iter()
        .copied()
        .filter(|s| *s != WatchdogState::NoData)
        .min_by_key(|s| s.rank());
    if best == Some(WatchdogState::Fresh) {
        state.operator_seen = true;
    }
    if !state.operator_seen {
        return Mode::Idle;
    }
    match best {
        Some(WatchdogState::Fresh) => match previous {
            Mode::Teleop => Mode::Teleop,
            Mode::SoftStart => {
                let elapsed_us = now_us.saturating_sub(state.soft_start_began_us);
                if elapsed_us >= config.settings().soft_start.duration_us {
                    Mode::Teleop
                } else {
                    Mode::SoftStart
                }
            }
            _ => Mode::SoftStart,
        },
        Some(WatchdogState::Lost) => park_or_parked(),
        Some(WatchdogState::Stale | WatchdogState::NoData) | None => Mode::Hold,
    }
}

struct JointStep {
    joint_idx: usize,
    mode: Mode,
    now_us: u64,
    dt_s: f64,
}

fn policy_activity(policy: TorquePolicy, holding: JointActivity) -> JointActivity {
    match policy {
        TorquePolicy::Hold => holding,
        TorquePolicy::Off => JointActivity::Limp,
    }
}

/// The operator target of one joint, if its stream is usable this step.
fn operator_target(
    joint: &JointConfig,
    inputs: &StepInputs,
    config: &LawConfig,
    streams: &StreamData,
) -> Option<f64> {
    let settings = config.settings();
    let target = match &joint.source {
        JointSource::Ik { side, index } => {
            let ik = &inputs.ik[side.index()];
            ik.valid.then(|| ik.positions_rad[*index])
        }
        JointSource::Hand {
            side,
            channel,
            open_rad,
            closed_rad,
        } => hands::hand_target(
            &inputs.gloves[side.index()],
            &settings.hands[side.index()],
            *channel,
            *open_rad,
            *closed_rad,
        ),
        JointSource::Neck {
            axis,
            gain,
            offset_rad,
        } => streams
            .neck
            .map(|neck| gain * neck.axis(*axis) + offset_rad),
        JointSource::Face { terms, offset_rad } => {
            Some(face::face_target(&inputs.face_weights, terms, *offset_rad))
        }
        JointSource::Fixed => None,
    };
    target.filter(|t| t.is_finite())
}

fn step_joint(
    state: &mut LawState,
    inputs: &StepInputs,
    config: &LawConfig,
    streams: &StreamData,
    joint_step: JointStep,
) -> JointCommand {
    let JointStep {
        joint_idx,
        mode,
        now_us,
        dt_s,
    } = joint_step;
    let settings = config.settings();
    let joint = &config.joints()[joint_idx];
    let joint_state = &mut state.joints[joint_idx];
    let measured = if joint.has_feedback {
        let position = inputs.feedback.get(joint_idx).and_then(|f| f.position_rad);
        finite(position, &mut state.rejected.feedback)
    } else {
        None
    };
    if !joint_state.seeded
        && let Some(position_rad) = measured
    {
        joint_state.filter = FilterState::at_rest(position_rad);
        joint_state.seeded = true;
    }
    let health = joint_state.health.health();

    // What the mode asks of this joint, as (activity, target).
    let (mut activity, mut target) = match mode {
        Mode::EStop if !state.torque_on => (JointActivity::Limp, None),
        Mode::EStop => (
            policy_activity(settings.torque.estop, JointActivity::Frozen),
            None,
        ),
        Mode::TorqueOff => (JointActivity::Limp, None),
        Mode::Idle => (
            policy_activity(settings.torque.idle, JointActivity::Hold),
            None,
        ),
        Mode::Parking => (JointActivity::Park, None),
        // A requested hold: every joint brakes to a standstill, whatever its stream says.
        Mode::Hold if state.hold_latched => (JointActivity::Hold, None),
        Mode::Parked => (
            policy_activity(settings.torque.parked, JointActivity::Park),
            None,
        ),
        Mode::Hold | Mode::SoftStart | Mode::Teleop => match joint.source.stream() {
            None => (JointActivity::Park, None),
            Some(stream) => match streams.effective[stream.index()] {
                WatchdogState::Fresh if streams.valid[stream.index()] => {
                    match operator_target(joint, inputs, config, streams) {
                        Some(t) => (JointActivity::Follow, Some(t)),
                        None => (JointActivity::Hold, None),
                    }
                }
                WatchdogState::Lost => (JointActivity::Park, None),
                _ => (JointActivity::Hold, None),
            },
        },
    };
    // A seeded joint whose feedback is gone (its servo stopped answering: the driver keeps the
    // last reading for a few cycles, then reports none) is treated like a disabled joint: it
    // follows `torque.disabled_joint` instead of being driven blind, and the others go on.
    let feedback_lost = joint.has_feedback && joint_state.seeded && measured.is_none();
    if activity != JointActivity::Limp
        && (feedback_lost || matches!(health, JointHealth::Disabled(_)))
    {
        activity = policy_activity(settings.torque.disabled_joint, JointActivity::Frozen);
        target = None;
    }
    if !joint_state.seeded {
        activity = JointActivity::Limp;
    }

    // Leaving a stop (limp or frozen) always ramps, from the measured pose.
    let stopped = |a: JointActivity| matches!(a, JointActivity::Limp | JointActivity::Frozen);
    if stopped(joint_state.previous_activity) && !stopped(activity) {
        joint_state.restart_ramp = true;
    }
    if joint_state.restart_ramp && !stopped(activity) {
        joint_state.restart_ramp = false;
        joint_state.ramp_start_us = Some(now_us);
        if joint_state.filter.velocity_rad_s.abs() <= STANDSTILL_RAD_S
            && let Some(position_rad) = measured
        {
            joint_state.filter = FilterState::at_rest(position_rad);
        }
    }
    let ramp_scale = match joint_state.ramp_start_us {
        Some(start_us) => {
            let soft_start = &settings.soft_start;
            let elapsed_us = now_us.saturating_sub(start_us);
            if elapsed_us >= soft_start.duration_us {
                joint_state.ramp_start_us = None;
                1.0
            } else {
                let fraction = elapsed_us as f64 / soft_start.duration_us as f64;
                soft_start.initial_velocity_scale
                    + (1.0 - soft_start.initial_velocity_scale) * fraction
            }
        }
        None => 1.0,
    };
    let derate_scale = match health {
        JointHealth::Reduced(_) => settings.derate.reduced_velocity_scale,
        _ => 1.0,
    };
    let park_scale = if activity == JointActivity::Park {
        settings.park.velocity_scale
    } else {
        1.0
    };
    let limits = FilterLimits {
        lower_rad: joint.lower_rad,
        upper_rad: joint.upper_rad,
        max_velocity_rad_s: joint.max_velocity_rad_s * ramp_scale * derate_scale * park_scale,
        max_acceleration_rad_s2: joint.max_acceleration_rad_s2,
    };
    let filter = &mut joint_state.filter;
    match activity {
        JointActivity::Follow => {
            filter.step_towards(target.unwrap_or(filter.position_rad), &limits, dt_s)
        }
        JointActivity::Hold => filter.step_brake(&limits, dt_s),
        JointActivity::Park => filter.step_towards(joint.rest_rad, &limits, dt_s),
        JointActivity::Frozen => filter.freeze(),
        JointActivity::Limp => match measured {
            Some(position_rad) => *filter = FilterState::at_rest(position_rad),
            None => filter.freeze(),
        },
    }
    joint_state.previous_activity = activity;
    JointCommand {
        position_rad: filter.position_rad,
        velocity_rad_s: filter.velocity_rad_s,
        torque_enabled: activity != JointActivity::Limp,
        activity,
        health,
    }
}

fn report_faults(
    state: &LawState,
    inputs: &StepInputs,
    config: &LawConfig,
    joint_idx: usize,
    out: &mut StepOutputs,
) {
    let conditions = state.joints[joint_idx].health.conditions();
    let has_position = inputs
        .feedback
        .get(joint_idx)
        .and_then(|f| f.position_rad)
        .is_some_and(f64::is_finite);
    let no_feedback = config.joints()[joint_idx].has_feedback && !has_position;
    for (active, kind) in [
        (
            conditions.temperature_warning,
            FaultKind::TemperatureWarning,
        ),
        (conditions.over_temperature, FaultKind::OverTemperature),
        (conditions.load_warning, FaultKind::LoadWarning),
        (conditions.overload, FaultKind::Overload),
        (conditions.driver_fault, FaultKind::DriverFault),
        (no_feedback, FaultKind::NoFeedback),
    ] {
        if active {
            out.push_fault(Fault { joint_idx, kind });
        }
    }
}

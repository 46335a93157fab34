//! Tests for the control step: modes, watchdogs, e-stop, soft start, base, derating,
//! rejection of non-finite inputs, random-input bounds and allocation-free steady state.

use proptest::prelude::*;

use super::*;

const DT_US: u64 = 5_000;
const DT_S: f64 = 0.005;
const EPS: f64 = 1e-9;

const R_SHOULDER: usize = 0;
const R_ELBOW: usize = 1;
const L_SHOULDER: usize = 2;
const R_INDEX: usize = 3;
const NECK_YAW: usize = 4;
const NECK_PITCH: usize = 5;
const JAW: usize = 6;
const GIRDLE: usize = 7;

fn joint(name: &str, group: JointGroup, source: JointSource, limits: (f64, f64)) -> JointConfig {
    JointConfig {
        name: name.to_owned(),
        group,
        source,
        lower_rad: limits.0,
        upper_rad: limits.1,
        max_velocity_rad_s: 2.0,
        max_acceleration_rad_s2: 10.0,
        rest_rad: 0.0_f64.clamp(limits.0, limits.1),
        has_feedback: true,
    }
}

fn settings() -> LawSettings {
    let ik = |side, index| JointSource::Ik { side, index };
    let mut joints = vec![
        joint(
            "r_shoulder",
            JointGroup::RightArm,
            ik(Side::Right, 0),
            (-1.0, 2.0),
        ),
        joint(
            "r_elbow",
            JointGroup::RightArm,
            ik(Side::Right, 1),
            (0.0, 2.2),
        ),
        joint(
            "l_shoulder",
            JointGroup::LeftArm,
            ik(Side::Left, 0),
            (-1.0, 2.0),
        ),
        joint(
            "r_index",
            JointGroup::RightHand,
            JointSource::Hand {
                side: Side::Right,
                channel: HandChannel::Index,
                open_rad: 0.0,
                closed_rad: 1.3,
            },
            (0.0, 1.3),
        ),
        joint(
            "neck_yaw",
            JointGroup::Head,
            JointSource::Neck {
                axis: NeckAxis::Yaw,
                gain: 1.0,
                offset_rad: 0.0,
            },
            (-1.0, 1.0),
        ),
        joint(
            "neck_pitch",
            JointGroup::Head,
            JointSource::Neck {
                axis: NeckAxis::Pitch,
                gain: -1.0,
                offset_rad: 0.1,
            },
            (-0.5, 0.5),
        ),
        joint(
            "jaw",
            JointGroup::Face,
            JointSource::Face {
                terms: vec![FaceTerm {
                    weight_idx: 0,
                    gain_rad: 0.5,
                }],
                offset_rad: 0.0,
            },
            (0.0, 0.4),
        ),
        joint(
            "girdle",
            JointGroup::Girdle,
            JointSource::Fixed,
            (-0.2, 0.3),
        ),
    ];
    joints[R_ELBOW].rest_rad = 0.1;
    joints[JAW].has_feedback = false;
    LawSettings::with_joints(
        joints,
        DEFAULT_FACE_WEIGHT_NAMES
            .iter()
            .map(|s| s.to_string())
            .collect(),
    )
}

/// A law plus a perfect simulated servo: with torque on the measured position follows the
/// command; limp joints stay where they are unless a test moves them.
struct Rig {
    config: LawConfig,
    state: LawState,
    inputs: StepInputs,
    out: StepOutputs,
    now_us: u64,
    measured: Vec<f64>,
    /// Joints whose servo does not answer (no measured position).
    silent: Vec<bool>,
    /// Streams that get a new sample every tick.
    feeding: [bool; Stream::COUNT],
}

impl Rig {
    fn new() -> Self {
        Self::with(settings())
    }

    fn with(settings: LawSettings) -> Self {
        let config = LawConfig::new(settings).unwrap();
        let measured: Vec<f64> = config.joints().iter().map(|j| j.rest_rad).collect();
        Self {
            state: LawState::new(&config),
            inputs: StepInputs::new(&config),
            out: StepOutputs::new(&config),
            config,
            now_us: 1_000_000,
            silent: vec![false; measured.len()],
            measured,
            feeding: [false; Stream::COUNT],
        }
    }

    fn connect(&mut self) {
        self.inputs.operator_present = true;
        self.feeding = [true; Stream::COUNT];
        self.inputs.ik[0].valid = true;
        self.inputs.ik[1].valid = true;
        self.inputs.pedals.deadman = true;
    }

    fn tick(&mut self) -> &StepOutputs {
        for (idx, stream) in Stream::ALL.iter().enumerate() {
            if self.feeding[idx] {
                self.inputs.sample_us[stream.index()] = Some(self.now_us);
            }
        }
        for (joint_idx, feedback) in self.inputs.feedback.iter_mut().enumerate() {
            feedback.position_rad = (!self.silent[joint_idx]).then_some(self.measured[joint_idx]);
        }
        step(
            &mut self.state,
            &self.inputs,
            &self.config,
            self.now_us,
            &mut self.out,
        );
        self.inputs.commands = Commands::default();
        for (joint_idx, command) in self.out.joints.iter().enumerate() {
            if command.torque_enabled {
                self.measured[joint_idx] = command.position_rad;
            }
        }
        self.now_us += DT_US;
        &self.out
    }

    fn run(&mut self, n_ticks: usize) {
        for _ in 0..n_ticks {
            self.tick();
        }
    }

    fn run_for_us(&mut self, duration_us: u64) {
        self.run((duration_us / DT_US) as usize);
    }

    fn joint(&self, joint_idx: usize) -> JointCommand {
        self.out.joints[joint_idx]
    }

    fn set_right_arm_target(&mut self, shoulder: f64, elbow: f64) {
        self.inputs.ik[Side::Right.index()].positions_rad[0] = shoulder;
        self.inputs.ik[Side::Right.index()].positions_rad[1] = elbow;
    }
}

fn check_mode(rig: &mut Rig, n_ticks: usize, expected: Mode) {
    rig.run(n_ticks);
    assert_eq!(rig.out.mode, expected, "after {n_ticks} more ticks");
}

// --- Startup and connect ---------------------------------------------------------------

#[test]
fn starts_idle_holding_the_measured_pose() {
    let mut rig = Rig::new();
    rig.measured[R_SHOULDER] = 0.7;
    rig.tick();
    assert_eq!(rig.out.mode, Mode::Idle);
    let shoulder = rig.joint(R_SHOULDER);
    assert_eq!(shoulder.position_rad, 0.7);
    assert_eq!(shoulder.velocity_rad_s, 0.0);
    assert!(shoulder.torque_enabled);
    assert_eq!(shoulder.activity, JointActivity::Hold);
}

#[test]
fn joint_without_measurement_stays_limp_and_reports_no_feedback() {
    let mut rig = Rig::new();
    rig.inputs.feedback[R_ELBOW].position_rad = None;
    step(&mut rig.state, &rig.inputs, &rig.config, 0, &mut rig.out);
    let elbow = rig.out.joints[R_ELBOW];
    assert!(!elbow.torque_enabled);
    assert_eq!(elbow.activity, JointActivity::Limp);
    assert!(rig.out.faults.contains(&Fault {
        joint_idx: R_ELBOW,
        kind: FaultKind::NoFeedback
    }));
    // A joint without feedback (PWM) is seeded at rest and never reports NoFeedback.
    assert!(rig.out.joints[JAW].torque_enabled);
    assert!(!rig.out.faults.iter().any(|f| f.joint_idx == JAW));
}

#[test]
fn operator_without_fresh_data_stays_idle() {
    let mut rig = Rig::new();
    rig.inputs.operator_present = true;
    check_mode(&mut rig, 10, Mode::Idle);
}

#[test]
fn connect_soft_starts_then_teleop() {
    let mut rig = Rig::new();
    rig.run(3);
    rig.connect();
    check_mode(&mut rig, 1, Mode::SoftStart);
    check_mode(&mut rig, 398, Mode::SoftStart);
    check_mode(&mut rig, 2, Mode::Teleop);
}

#[test]
fn soft_start_ramps_from_measured_pose_and_never_jumps() {
    let mut rig = Rig::new();
    rig.measured[R_SHOULDER] = -0.8;
    rig.tick();
    rig.connect();
    rig.set_right_arm_target(1.9, 0.0);
    rig.tick();
    assert!((rig.joint(R_SHOULDER).position_rad + 0.8).abs() <= 0.2 * DT_S + EPS);
    let mut previous = rig.joint(R_SHOULDER);
    let mut peak_in_first_100ms: f64 = 0.0;
    for tick in 0..600 {
        rig.tick();
        let shoulder = rig.joint(R_SHOULDER);
        assert!((shoulder.velocity_rad_s - previous.velocity_rad_s).abs() <= 10.0 * DT_S + EPS);
        assert!((shoulder.position_rad - previous.position_rad).abs() <= 2.0 * DT_S + EPS);
        if tick < 20 {
            peak_in_first_100ms = peak_in_first_100ms.max(shoulder.velocity_rad_s.abs());
        }
        previous = shoulder;
    }
    // The ramp starts at 10 % of 2 rad/s and rises by 0.9·2 rad/s per 2 s.
    assert!(
        peak_in_first_100ms <= 0.2 + 1.8 * 0.1 / 2.0 + EPS,
        "{peak_in_first_100ms}"
    );
    assert!((rig.joint(R_SHOULDER).position_rad - 1.9).abs() < 1e-6);
}

// --- Watchdogs -------------------------------------------------------------------------

fn teleop_rig() -> Rig {
    let mut rig = Rig::new();
    rig.tick();
    rig.connect();
    rig.run(410);
    assert_eq!(rig.out.mode, Mode::Teleop);
    rig
}

#[test]
fn stale_trackers_hold_within_threshold() {
    let mut rig = teleop_rig();
    rig.set_right_arm_target(1.5, 1.5);
    rig.run(40);
    assert!(rig.joint(R_SHOULDER).velocity_rad_s > 1.0);
    rig.feeding[Stream::Trackers.index()] = false;
    // The last sample was at the previous tick: 19 more ticks stay fresh (< 100 ms).
    rig.run(19);
    assert_eq!(rig.joint(R_SHOULDER).activity, JointActivity::Follow);
    rig.tick();
    assert_eq!(
        rig.out.watchdogs[Stream::Trackers.index()],
        WatchdogState::Stale
    );
    assert_eq!(rig.joint(R_SHOULDER).activity, JointActivity::Hold);
    assert_eq!(rig.out.mode, Mode::Teleop, "other streams are fresh");
    // Braking from ≤ 2 rad/s at 10 rad/s² takes ≤ 0.2 s.
    rig.run(41);
    let shoulder = rig.joint(R_SHOULDER);
    assert_eq!(shoulder.velocity_rad_s, 0.0);
    let held = shoulder.position_rad;
    rig.run(100);
    assert_eq!(rig.joint(R_SHOULDER).position_rad, held);
    assert!(held < 1.5, "held short of the target");
}

#[test]
fn lost_trackers_park_the_arms_at_bounded_speed() {
    let mut rig = teleop_rig();
    rig.set_right_arm_target(1.5, 1.5);
    rig.run(400);
    rig.feeding[Stream::Trackers.index()] = false;
    rig.run_for_us(2_000_000 - DT_US);
    assert_eq!(rig.joint(R_SHOULDER).activity, JointActivity::Hold);
    rig.tick();
    assert_eq!(
        rig.out.watchdogs[Stream::Trackers.index()],
        WatchdogState::Lost
    );
    assert_eq!(rig.joint(R_SHOULDER).activity, JointActivity::Park);
    assert_eq!(
        rig.joint(R_INDEX).activity,
        JointActivity::Follow,
        "gloves still fresh"
    );
    for _ in 0..2000 {
        rig.tick();
        assert!(rig.joint(R_SHOULDER).velocity_rad_s.abs() <= 0.25 * 2.0 + EPS);
    }
    assert!(rig.joint(R_SHOULDER).position_rad.abs() < 1e-9);
    assert!((rig.joint(R_ELBOW).position_rad - 0.1).abs() < 1e-9);
}

#[test]
fn operator_absent_holds_at_once() {
    let mut rig = teleop_rig();
    rig.inputs.operator_present = false;
    rig.tick();
    assert_eq!(rig.out.mode, Mode::Hold);
    assert!(rig.out.watchdogs.iter().all(|w| *w == WatchdogState::Stale));
    assert!(
        rig.out
            .joints
            .iter()
            .all(|j| j.activity != JointActivity::Follow)
    );
    assert!(!rig.out.base_active);
}

#[test]
fn all_streams_lost_park_then_parked_then_reconnect_soft_starts() {
    let mut rig = teleop_rig();
    rig.set_right_arm_target(1.0, 1.0);
    rig.run(300);
    rig.feeding = [false; Stream::COUNT];
    check_mode(&mut rig, 20, Mode::Hold);
    rig.run_for_us(2_000_000);
    assert_eq!(rig.out.mode, Mode::Parking);
    rig.run(2000);
    assert_eq!(rig.out.mode, Mode::Parked);
    for (joint_idx, joint) in rig.config.joints().iter().enumerate() {
        assert!((rig.joint(joint_idx).position_rad - joint.rest_rad).abs() < 0.01);
    }
    rig.feeding = [true; Stream::COUNT];
    check_mode(&mut rig, 1, Mode::SoftStart);
}

#[test]
fn hold_then_fresh_soft_starts() {
    let mut rig = teleop_rig();
    rig.feeding = [false; Stream::COUNT];
    check_mode(&mut rig, 25, Mode::Hold);
    rig.feeding = [true; Stream::COUNT];
    check_mode(&mut rig, 1, Mode::SoftStart);
}

#[test]
fn stream_recovery_ramps_its_joints() {
    let mut rig = teleop_rig();
    rig.feeding[Stream::Trackers.index()] = false;
    rig.run(30);
    rig.feeding[Stream::Trackers.index()] = true;
    rig.set_right_arm_target(1.9, 0.0);
    rig.run(20);
    // 100 ms into a fresh ramp the limit is 0.2 + 1.8·0.05 = 0.29 rad/s.
    assert!(rig.joint(R_SHOULDER).velocity_rad_s <= 0.29 + EPS);
}

// --- E-stop and torque -----------------------------------------------------------------

#[test]
fn estop_latches_until_release_then_ramps_from_measured() {
    let mut rig = teleop_rig();
    rig.set_right_arm_target(1.5, 1.5);
    rig.run(40);
    let moving = rig.joint(R_SHOULDER).position_rad;
    rig.inputs.commands.estop = true;
    rig.tick();
    assert_eq!(rig.out.mode, Mode::EStop);
    let frozen = rig.joint(R_SHOULDER);
    assert_eq!(frozen.activity, JointActivity::Frozen);
    assert!(frozen.torque_enabled);
    assert_eq!(frozen.velocity_rad_s, 0.0);
    assert_eq!(frozen.position_rad, moving);
    assert_eq!(rig.out.base, BaseVelocity::default());
    // Fresh inputs, torque-on and park/resume commands do not leave the e-stop.
    rig.inputs.commands.torque = Some(TorqueRequest::On);
    rig.tick();
    assert!(rig.out.flags.torque_on_refused);
    rig.run(1000);
    assert_eq!(rig.out.mode, Mode::EStop);
    assert_eq!(rig.joint(R_SHOULDER).position_rad, moving);
    // The servo was pushed while stopped; the release ramps from where it is.
    rig.measured[R_SHOULDER] = moving - 0.3;
    rig.inputs.commands.release = true;
    rig.tick();
    assert_eq!(rig.out.mode, Mode::SoftStart);
    let resumed = rig.joint(R_SHOULDER);
    assert!((resumed.position_rad - (moving - 0.3)).abs() <= 0.2 * DT_S + EPS);
}

#[test]
fn release_refused_while_estop_asserted() {
    let mut rig = teleop_rig();
    rig.inputs.estop_asserted = true;
    rig.tick();
    rig.inputs.commands.release = true;
    rig.tick();
    assert_eq!(rig.out.mode, Mode::EStop);
    assert!(rig.out.flags.release_refused);
    rig.inputs.estop_asserted = false;
    check_mode(&mut rig, 5, Mode::EStop);
    rig.inputs.commands.release = true;
    check_mode(&mut rig, 1, Mode::SoftStart);
}

#[test]
fn estop_with_off_policy_goes_limp_and_tracks_measured() {
    let mut settings = settings();
    settings.torque.estop = TorquePolicy::Off;
    let mut rig = Rig::with(settings);
    rig.tick();
    rig.connect();
    rig.run(10);
    rig.inputs.commands.estop = true;
    rig.tick();
    assert!(rig.out.joints.iter().all(|j| !j.torque_enabled));
    rig.measured[R_SHOULDER] = -0.6;
    rig.tick();
    assert_eq!(rig.joint(R_SHOULDER).position_rad, -0.6);
    assert_eq!(rig.joint(R_SHOULDER).activity, JointActivity::Limp);
}

#[test]
fn torque_off_during_estop_goes_limp_and_stays_latched() {
    let mut rig = teleop_rig();
    rig.inputs.commands.estop = true;
    rig.tick();
    rig.inputs.commands.torque = Some(TorqueRequest::Off);
    rig.tick();
    assert_eq!(rig.out.mode, Mode::EStop);
    assert!(rig.out.joints.iter().all(|j| !j.torque_enabled));
    rig.inputs.commands.release = true;
    check_mode(&mut rig, 1, Mode::TorqueOff);
}

#[test]
fn torque_off_then_on_ramps_from_measured() {
    let mut rig = teleop_rig();
    rig.inputs.commands.torque = Some(TorqueRequest::Off);
    rig.tick();
    assert_eq!(rig.out.mode, Mode::TorqueOff);
    assert!(rig.out.joints.iter().all(|j| !j.torque_enabled));
    rig.measured[R_ELBOW] = 1.2;
    rig.run(5);
    assert_eq!(rig.joint(R_ELBOW).position_rad, 1.2);
    rig.inputs.commands.torque = Some(TorqueRequest::On);
    rig.tick();
    assert_eq!(rig.out.mode, Mode::SoftStart);
    let elbow = rig.joint(R_ELBOW);
    assert!(elbow.torque_enabled);
    assert!((elbow.position_rad - 1.2).abs() <= 0.2 * DT_S + EPS);
}

#[test]
fn hold_request_holds_every_joint_against_fresh_input_until_resume() {
    let mut rig = teleop_rig();
    rig.inputs.commands.hold = true;
    check_mode(&mut rig, 1, Mode::Hold);
    let held = rig.joint(R_SHOULDER).position_rad;
    // The operator moves: the requested hold ignores it (the brake settles within a few steps).
    rig.inputs.ik[Side::Right.index()].positions_rad[0] = held + 0.8;
    check_mode(&mut rig, 400, Mode::Hold);
    let braked = rig.joint(R_SHOULDER).position_rad;
    assert!((braked - held).abs() < 0.05, "{held} -> {braked}");
    assert!(
        rig.out
            .joints
            .iter()
            .all(|joint| joint.activity == JointActivity::Hold)
    );
    assert!(!rig.out.base_active);
    rig.inputs.commands.resume = true;
    check_mode(&mut rig, 1, Mode::SoftStart);
    check_mode(&mut rig, 400, Mode::Teleop);
    assert!(rig.joint(R_SHOULDER).position_rad > braked + 0.5);
}

#[test]
fn park_and_hold_requests_replace_each_other() {
    let mut rig = teleop_rig();
    rig.inputs.commands.hold = true;
    check_mode(&mut rig, 1, Mode::Hold);
    rig.inputs.commands.park = true;
    check_mode(&mut rig, 1, Mode::Parking);
    rig.inputs.commands.hold = true;
    check_mode(&mut rig, 1, Mode::Hold);
}

#[test]
fn park_request_latches_until_resume() {
    let mut rig = teleop_rig();
    rig.inputs.commands.park = true;
    check_mode(&mut rig, 1, Mode::Parking);
    check_mode(&mut rig, 2000, Mode::Parked);
    rig.inputs.commands.resume = true;
    check_mode(&mut rig, 1, Mode::SoftStart);
}

// --- Base ------------------------------------------------------------------------------

fn driving_rig() -> Rig {
    let mut rig = teleop_rig();
    rig.inputs.pedals.axes = [1.0, 0.0, 1.0];
    rig.run(400);
    assert!(rig.out.base_active);
    assert!((rig.out.base.linear_m_s - 0.5).abs() < 1e-9);
    rig
}

#[test]
fn base_accelerates_within_limits() {
    let mut rig = teleop_rig();
    rig.inputs.pedals.axes = [1.0, 0.0, 0.0];
    rig.tick();
    assert!((rig.out.base.linear_m_s - 0.5 * DT_S).abs() < 1e-12);
}

#[test]
fn stale_pedals_stop_the_base_at_once() {
    let mut rig = driving_rig();
    rig.feeding[Stream::Pedals.index()] = false;
    rig.run(19);
    assert!(rig.out.base_active);
    rig.tick();
    assert!(!rig.out.base_active);
    assert_eq!(rig.out.base, BaseVelocity::default());
    assert_eq!(rig.out.mode, Mode::Teleop);
}

#[test]
fn deadman_release_stops_the_base_at_once() {
    let mut rig = driving_rig();
    rig.inputs.pedals.deadman = false;
    rig.tick();
    assert_eq!(rig.out.base, BaseVelocity::default());
    // Pressing again ramps up from zero.
    rig.inputs.pedals.deadman = true;
    rig.tick();
    assert!((rig.out.base.linear_m_s - 0.5 * DT_S).abs() < 1e-12);
}

#[test]
fn nan_pedals_stop_the_base() {
    let mut rig = driving_rig();
    rig.inputs.pedals.axes[2] = f64::NAN;
    rig.tick();
    assert_eq!(rig.out.base, BaseVelocity::default());
    assert_eq!(rig.out.rejected.per_stream[Stream::Pedals.index()], 1);
}

// --- Derating --------------------------------------------------------------------------

#[test]
fn over_temperature_derates_then_disables_then_recovers_with_ramp() {
    let mut rig = teleop_rig();
    rig.inputs.feedback[R_SHOULDER].temperature_c = Some(62.0);
    rig.set_right_arm_target(1.9, 0.0);
    rig.run(300);
    let shoulder = rig.joint(R_SHOULDER);
    assert_eq!(
        shoulder.health,
        JointHealth::Reduced(HealthCause::Temperature)
    );
    assert!(shoulder.velocity_rad_s <= 1.0 + EPS);
    assert!(rig.out.faults.contains(&Fault {
        joint_idx: R_SHOULDER,
        kind: FaultKind::TemperatureWarning
    }));
    rig.inputs.feedback[R_SHOULDER].temperature_c = Some(71.0);
    rig.tick();
    let shoulder = rig.joint(R_SHOULDER);
    assert_eq!(
        shoulder.health,
        JointHealth::Disabled(HealthCause::Temperature)
    );
    assert!(!shoulder.torque_enabled);
    assert!(rig.out.faults.contains(&Fault {
        joint_idx: R_SHOULDER,
        kind: FaultKind::OverTemperature
    }));
    assert!(
        rig.joint(R_ELBOW).torque_enabled,
        "other joints keep working"
    );
    rig.measured[R_SHOULDER] = 0.4;
    rig.inputs.feedback[R_SHOULDER].temperature_c = Some(64.0);
    rig.tick();
    let shoulder = rig.joint(R_SHOULDER);
    assert_eq!(
        shoulder.health,
        JointHealth::Reduced(HealthCause::Temperature)
    );
    assert!(shoulder.torque_enabled);
    assert!((shoulder.position_rad - 0.4).abs() <= 0.1 * DT_S + EPS);
}

#[test]
fn a_joint_whose_servo_stops_answering_goes_limp_is_flagged_and_ramps_back_from_measured() {
    let mut rig = teleop_rig();
    rig.set_right_arm_target(1.9, 1.0);
    rig.run(40);
    assert_eq!(rig.joint(R_ELBOW).activity, JointActivity::Follow);
    rig.silent[R_ELBOW] = true;
    rig.tick();
    let elbow = rig.joint(R_ELBOW);
    assert_eq!(elbow.activity, JointActivity::Limp, "not driven blind");
    assert!(!elbow.torque_enabled);
    assert!(rig.out.faults.contains(&Fault {
        joint_idx: R_ELBOW,
        kind: FaultKind::NoFeedback
    }));
    rig.run(20);
    assert_eq!(
        rig.joint(R_ELBOW).position_rad,
        elbow.position_rad,
        "frozen"
    );
    let shoulder = rig.joint(R_SHOULDER);
    assert_eq!(shoulder.activity, JointActivity::Follow, "the others go on");
    assert!(shoulder.torque_enabled);
    // It answers again, somewhere else (it was pushed while limp): it ramps from there.
    rig.silent[R_ELBOW] = false;
    rig.measured[R_ELBOW] = elbow.position_rad - 0.2;
    rig.tick();
    let elbow = rig.joint(R_ELBOW);
    assert!(elbow.torque_enabled);
    assert!(
        !rig.out
            .faults
            .iter()
            .any(|fault| fault.joint_idx == R_ELBOW)
    );
    assert!((elbow.position_rad - rig.measured[R_ELBOW]).abs() <= 0.1 * DT_S + EPS);
}

#[test]
fn disabled_joint_with_hold_policy_freezes() {
    let mut settings = settings();
    settings.torque.disabled_joint = TorquePolicy::Hold;
    let mut rig = Rig::with(settings);
    rig.tick();
    rig.connect();
    rig.run(10);
    rig.inputs.feedback[R_ELBOW].driver_fault = true;
    rig.tick();
    let elbow = rig.joint(R_ELBOW);
    assert_eq!(elbow.activity, JointActivity::Frozen);
    assert!(elbow.torque_enabled);
    assert_eq!(
        elbow.health,
        JointHealth::Disabled(HealthCause::DriverFault)
    );
}

// --- Mappings through the step ---------------------------------------------------------

#[test]
fn hand_neck_face_and_fixed_joints_reach_their_targets() {
    let mut rig = teleop_rig();
    rig.inputs.gloves[Side::Right.index()].raw[HandChannel::Index.index()] = 0.5;
    let yaw = 0.4_f64;
    rig.inputs.hmd.orientation_wxyz = [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()];
    rig.inputs.face_weights[0] = 1.0;
    rig.run(400);
    assert!((rig.joint(R_INDEX).position_rad - 0.65).abs() < 1e-9);
    assert!((rig.joint(NECK_YAW).position_rad - 0.4).abs() < 1e-9);
    assert!((rig.joint(NECK_PITCH).position_rad - 0.1).abs() < 1e-9);
    // 1.0 · 0.5 rad is clamped to the jaw's 0.4 rad range.
    assert!((rig.joint(JAW).position_rad - 0.4).abs() < 1e-9);
    assert_eq!(rig.joint(GIRDLE).activity, JointActivity::Park);
    assert_eq!(rig.joint(L_SHOULDER).activity, JointActivity::Follow);
}

#[test]
fn invalid_ik_holds_that_arm_and_flags_it() {
    let mut rig = teleop_rig();
    rig.inputs.ik[Side::Left.index()].valid = false;
    rig.tick();
    assert!(rig.out.flags.ik_invalid[Side::Left.index()]);
    assert!(!rig.out.flags.ik_invalid[Side::Right.index()]);
    assert_eq!(rig.joint(L_SHOULDER).activity, JointActivity::Hold);
    assert_eq!(rig.joint(R_SHOULDER).activity, JointActivity::Follow);
}

// --- Rejected and odd inputs -----------------------------------------------------------

#[test]
fn nan_ik_target_is_rejected_counted_and_held() {
    let mut rig = teleop_rig();
    rig.inputs.ik[Side::Right.index()].positions_rad[1] = f64::NAN;
    rig.run(3);
    assert_eq!(rig.out.rejected.per_stream[Stream::Trackers.index()], 3);
    assert_eq!(rig.joint(R_ELBOW).activity, JointActivity::Hold);
    assert_eq!(rig.joint(R_SHOULDER).activity, JointActivity::Hold);
    assert!(rig.out.joints.iter().all(|j| j.position_rad.is_finite()));
    // Rejected samples do not feed the watchdog: 100 ms later the trackers are stale.
    rig.run(17);
    assert_eq!(
        rig.out.watchdogs[Stream::Trackers.index()],
        WatchdogState::Stale
    );
}

#[test]
fn nan_quaternion_and_face_weights_are_rejected() {
    let mut rig = teleop_rig();
    rig.inputs.hmd.orientation_wxyz = [f64::NAN; 4];
    rig.inputs.face_weights[3] = f64::INFINITY;
    rig.tick();
    assert_eq!(rig.out.rejected.per_stream[Stream::Hmd.index()], 1);
    assert_eq!(rig.out.rejected.per_stream[Stream::Face.index()], 1);
    assert_eq!(rig.joint(NECK_YAW).activity, JointActivity::Hold);
    assert_eq!(rig.joint(JAW).activity, JointActivity::Hold);
}

#[test]
fn nan_feedback_is_rejected_and_counted() {
    let mut rig = teleop_rig();
    rig.inputs.feedback[R_SHOULDER].temperature_c = Some(f64::NAN);
    rig.inputs.feedback[R_SHOULDER].load = Some(f64::INFINITY);
    rig.tick();
    assert_eq!(rig.out.rejected.feedback, 2);
    assert_eq!(rig.joint(R_SHOULDER).health, JointHealth::Normal);
}

#[test]
fn clock_regression_integrates_no_motion() {
    let mut rig = teleop_rig();
    rig.set_right_arm_target(1.5, 1.5);
    rig.run(10);
    let before = rig.joint(R_SHOULDER).position_rad;
    rig.now_us -= 3 * DT_US;
    rig.tick();
    assert!(rig.out.flags.clock_regressed);
    assert_eq!(rig.joint(R_SHOULDER).position_rad, before);
}

#[test]
fn long_gap_is_clamped() {
    let mut rig = teleop_rig();
    rig.set_right_arm_target(1.5, 1.5);
    rig.run(40);
    let before = rig.joint(R_SHOULDER);
    rig.now_us += 60_000;
    rig.tick();
    assert!(rig.out.flags.dt_clamped);
    let after = rig.joint(R_SHOULDER);
    assert!((after.position_rad - before.position_rad).abs() <= 2.0 * 0.05 + EPS);
}

// --- Random inputs ---------------------------------------------------------------------

#[derive(Debug, Clone)]
struct RandomTick {
    present: bool,
    feed: [bool; Stream::COUNT],
    ik: [f64; 2],
    ik_valid: bool,
    glove: f64,
    yaw: f64,
    face: f64,
    pedals: [f64; 3],
    deadman: bool,
    temperature_c: f64,
    load: f64,
    limp_drift: f64,
    command: u8,
}

fn odd_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -3.0f64..3.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
    ]
}

fn random_tick() -> impl Strategy<Value = RandomTick> {
    (
        (
            prop::bool::weighted(0.95),
            prop::array::uniform5(prop::bool::weighted(0.8)),
        ),
        (
            [odd_f64(), odd_f64()],
            prop::bool::weighted(0.9),
            odd_f64(),
            odd_f64(),
            odd_f64(),
        ),
        ([odd_f64(), odd_f64(), odd_f64()], prop::bool::weighted(0.9)),
        (20.0f64..80.0, 0.0f64..1.2, -0.05f64..0.05, 0u8..40),
    )
        .prop_map(
            |(
                (present, feed),
                (ik, ik_valid, glove, yaw, face),
                (pedals, deadman),
                (temperature_c, load, limp_drift, command),
            )| RandomTick {
                present,
                feed,
                ik,
                ik_valid,
                glove,
                yaw,
                face,
                pedals,
                deadman,
                temperature_c,
                load,
                limp_drift,
                command,
            },
        )
}

fn apply_random(rig: &mut Rig, tick: &RandomTick) {
    rig.inputs.operator_present = tick.present;
    rig.feeding = tick.feed;
    for side in 0..2 {
        rig.inputs.ik[side].positions_rad[0] = tick.ik[0];
        rig.inputs.ik[side].positions_rad[1] = tick.ik[1];
        rig.inputs.ik[side].valid = tick.ik_valid;
    }
    rig.inputs.gloves[1].raw[HandChannel::Index.index()] = tick.glove;
    rig.inputs.hmd.orientation_wxyz = [1.0, 0.0, tick.yaw * 0.1, tick.yaw];
    rig.inputs.face_weights[0] = tick.face;
    rig.inputs.pedals.axes = tick.pedals;
    rig.inputs.pedals.deadman = tick.deadman;
    for feedback in &mut rig.inputs.feedback {
        feedback.temperature_c = Some(tick.temperature_c);
        feedback.load = Some(tick.load);
    }
    rig.inputs.commands = match tick.command {
        0 => Commands {
            estop: true,
            ..Commands::default()
        },
        1..=3 => Commands {
            release: true,
            ..Commands::default()
        },
        4 => Commands {
            torque: Some(TorqueRequest::Off),
            ..Commands::default()
        },
        5..=6 => Commands {
            torque: Some(TorqueRequest::On),
            ..Commands::default()
        },
        7 => Commands {
            park: true,
            ..Commands::default()
        },
        8 => Commands {
            resume: true,
            ..Commands::default()
        },
        9 => Commands {
            hold: true,
            ..Commands::default()
        },
        _ => Commands::default(),
    };
    // Limp joints drift (pushed by hand or gravity), staying inside their limits.
    let joints = rig.config.joints().to_vec();
    for (joint_idx, command) in rig.out.joints.iter().enumerate() {
        if !command.torque_enabled {
            let joint = &joints[joint_idx];
            rig.measured[joint_idx] =
                (rig.measured[joint_idx] + tick.limp_drift).clamp(joint.lower_rad, joint.upper_rad);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn random_inputs_never_break_limits_or_propagate_nan(
        ticks in prop::collection::vec(random_tick(), 1..400),
    ) {
        let mut rig = Rig::new();
        let settings = rig.config.settings().clone();
        let mut previous = rig.out.clone();
        for tick in &ticks {
            apply_random(&mut rig, tick);
            rig.tick();
            let out = &rig.out;
            for (joint_idx, (command, joint)) in out.joints.iter().zip(&settings.joints).enumerate() {
                prop_assert!(command.position_rad.is_finite() && command.velocity_rad_s.is_finite());
                prop_assert!(command.position_rad >= joint.lower_rad - EPS, "{joint_idx} {command:?}");
                prop_assert!(command.position_rad <= joint.upper_rad + EPS, "{joint_idx} {command:?}");
                prop_assert!(command.velocity_rad_s.abs() <= joint.max_velocity_rad_s + EPS);
                let before = previous.joints[joint_idx];
                let continuous = before.torque_enabled
                    && command.torque_enabled
                    && before.activity != JointActivity::Frozen
                    && command.activity != JointActivity::Frozen;
                if continuous {
                    let dv = (command.velocity_rad_s - before.velocity_rad_s).abs();
                    prop_assert!(dv <= joint.max_acceleration_rad_s2 * DT_S + EPS,
                        "joint {joint_idx}: dv {dv} {before:?} -> {command:?}");
                    let dq = command.position_rad - before.position_rad;
                    prop_assert!((dq - command.velocity_rad_s * DT_S).abs() <= EPS,
                        "joint {joint_idx} jumped: {before:?} -> {command:?}");
                }
            }
            let base = out.base;
            prop_assert!(base.linear_m_s.abs() <= settings.base.max_linear_m_s + EPS);
            prop_assert!(base.angular_rad_s.abs() <= settings.base.max_angular_rad_s + EPS);
            if out.base_active {
                let dv = (base.linear_m_s - previous.base.linear_m_s).abs();
                prop_assert!(dv <= settings.base.max_linear_acc_m_s2 * DT_S + EPS);
            } else {
                prop_assert_eq!(base, BaseVelocity::default());
            }
            if out.mode == Mode::EStop {
                prop_assert!(!out.base_active);
                prop_assert!(out.joints.iter().all(|j| j.activity == JointActivity::Frozen
                    || (j.activity == JointActivity::Limp && !j.torque_enabled)));
            }
            prop_assert_eq!(out.faults_dropped, 0);
            previous = out.clone();
        }
    }
}

// --- Allocation-free steady state ------------------------------------------------------

mod allocation_counter {
    //! A global allocator that counts allocations made by the current thread while enabled.

    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        static COUNTING: Cell<bool> = const { Cell::new(false) };
        static COUNT: Cell<u64> = const { Cell::new(0) };
    }

    pub(super) struct Counting;

    fn record() {
        let _ = COUNTING.try_with(|counting| {
            if counting.get() {
                let _ = COUNT.try_with(|count| count.set(count.get() + 1));
            }
        });
    }

    // SAFETY: every call is forwarded unchanged to the system allocator; the wrapper only
    // bumps a const-initialized thread-local counter, which itself never allocates.
    #[allow(unsafe_code)]
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            record();
            // SAFETY: same contract as the caller's.
            unsafe { System.alloc(layout) }
        }

        unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
            record();
            // SAFETY: same contract as the caller's.
            unsafe { System.alloc_zeroed(layout) }
        }

        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            record();
            // SAFETY: same contract as the caller's.
            unsafe { System.realloc(ptr, layout, new_size) }
        }

        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: same contract as the caller's.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    /// Runs `f` and returns how many allocations it made on this thread.
    pub(super) fn count_allocations(f: impl FnOnce()) -> u64 {
        COUNT.with(|count| count.set(0));
        COUNTING.with(|counting| counting.set(true));
        f();
        COUNTING.with(|counting| counting.set(false));
        COUNT.with(Cell::get)
    }
}

#[test]
fn steady_state_steps_do_not_allocate() {
    let mut rig = teleop_rig();
    // The counter itself works.
    assert!(allocation_counter::count_allocations(|| drop(std::hint::black_box(vec![1u8]))) >= 1);
    let allocations = allocation_counter::count_allocations(|| {
        for tick in 0..2000u64 {
            let phase = tick as f64 * 0.01;
            rig.set_right_arm_target(phase.sin(), 1.0 + phase.cos());
            rig.inputs.feedback[R_ELBOW].temperature_c = Some(50.0 + (tick % 300) as f64 * 0.1);
            rig.inputs.feedback[R_SHOULDER].driver_fault = tick % 500 < 20;
            rig.inputs.ik[Side::Left.index()].positions_rad[0] =
                if tick % 97 == 0 { f64::NAN } else { 0.3 };
            rig.inputs.pedals.axes = [phase.sin().abs(), 0.0, phase.cos()];
            rig.inputs.commands.estop = tick == 900;
            rig.inputs.commands.release = tick == 1100;
            rig.feeding[Stream::Face.index()] = tick % 400 < 200;
            rig.tick();
        }
    });
    assert_eq!(allocations, 0);
    assert!(rig.out.rejected.per_stream[Stream::Trackers.index()] > 0);
}

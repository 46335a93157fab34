//! Tests of the control thread's step on the emulated robot: what reaches the law and the
//! devices from the hub, a pilot change, and the shutdown park.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::time::Duration;

use asha_operator::script::{Script, ScriptKind};

use super::*;
use crate::app::open_robot_devices;
use crate::clock::SystemClock;
use crate::config::robot::RobotConfig;

const PILOT: &str = "pilot";

struct Rig {
    controller: Controller,
    hub: Arc<InputHub>,
    clock: Arc<dyn Clock>,
    frames: Receiver<Box<TelemetryFrame>>,
    recycle: SyncSender<Box<TelemetryFrame>>,
    shutdown: Shutdown,
    script: Script,
    seq: u64,
    t_s: f64,
}

fn rig(shutdown_park_s: f64) -> Rig {
    let mut config = RobotConfig::builtin_demo().unwrap();
    config.control.shutdown_park_s = shutdown_park_s;
    let law = LawConfig::new(config.law.clone()).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(SystemClock::new());
    let robot = open_robot_devices(&config, &law, clock.clone()).unwrap();
    let hub = Arc::new(InputHub::new());
    let (telemetry, frames) = sync_channel(64);
    let (recycle, recycled) = sync_channel(64);
    let shutdown = Shutdown::new();
    let controller = Controller::new(ControlParts {
        settings: Arc::new(config.controller_settings()),
        hub: hub.clone(),
        clock: clock.clone(),
        robot,
        base: None,
        telemetry,
        recycled,
        shutdown: shutdown.clone(),
        counters: Arc::new(ControlCounters::default()),
    })
    .unwrap();
    Rig {
        controller,
        hub,
        clock,
        frames,
        recycle,
        shutdown,
        script: Script::new(ScriptKind::Demo),
        seq: 0,
        t_s: 0.0,
    }
}

impl Rig {
    fn join(&self, client: &str) {
        self.hub.operator_liveliness(client, true);
        self.hub.take_control(client).unwrap();
    }

    /// Feeds one tracker frame of the script from `client` and steps once; returns the frame.
    fn step_with_trackers(&mut self, client: &str) -> Box<TelemetryFrame> {
        self.seq += 1;
        self.t_s += 0.005;
        let frames = self
            .script
            .frames_at(self.t_s, self.seq, self.clock.wall_us());
        let payload = asha_protocol::encode(&frames.trackers).unwrap();
        let rx_us = self.clock.monotonic_us();
        self.hub
            .ingest(&self.hub.trackers, &payload, Some(client), rx_us)
            .unwrap();
        self.step()
    }

    fn step(&mut self) -> Box<TelemetryFrame> {
        self.controller.step(self.clock.monotonic_us());
        std::thread::sleep(Duration::from_millis(5));
        self.frames.try_recv().expect("one frame per step")
    }

    fn give_back(&self, frame: Box<TelemetryFrame>) {
        let _ = self.recycle.try_send(frame);
    }
}

#[test]
fn a_fresh_tracker_sample_runs_both_arms_and_reaches_the_law() {
    let mut rig = rig(0.0);
    rig.join(PILOT);
    let mut last = None;
    for _ in 0..20 {
        let frame = rig.step_with_trackers(PILOT);
        last = Some((frame.arms, frame.outputs.mode));
        rig.give_back(frame);
    }
    let (arms, mode) = last.unwrap();
    assert!(arms.iter().all(|arm| arm.active), "{arms:?}");
    assert_eq!(mode, Mode::SoftStart);
}

#[test]
fn the_same_tracker_sample_is_solved_once() {
    let mut rig = rig(0.0);
    rig.join(PILOT);
    let frame = rig.step_with_trackers(PILOT);
    assert!(frame.arms[0].solve_time_us > 0.0);
    rig.give_back(frame);
    let ik_before = rig.controller.ik_latency.percentiles(&mut Vec::new()).count;
    let frame = rig.step();
    rig.give_back(frame);
    assert_eq!(
        rig.controller.ik_latency.percentiles(&mut Vec::new()).count,
        ik_before,
        "no new solve without a new sample"
    );
}

#[test]
fn without_a_pilot_nothing_is_followed_and_the_robot_stays_idle() {
    let mut rig = rig(0.0);
    let frame = rig.step();
    assert!(frame.arms.iter().all(|arm| !arm.active));
    assert_eq!(frame.outputs.mode, Mode::Idle);
}

#[test]
fn a_pilot_change_drops_the_old_pilots_tracker_sample() {
    let mut rig = rig(0.0);
    rig.join(PILOT);
    for _ in 0..5 {
        let frame = rig.step_with_trackers(PILOT);
        rig.give_back(frame);
    }
    rig.hub.release_control(PILOT);
    rig.join("second-pilot");
    let frame = rig.step();
    // The slots were cleared with the change: no target until the new pilot sends one.
    assert!(frame.arms.iter().all(|arm| !arm.active), "{:?}", frame.arms);
    rig.give_back(frame);
    let frame = rig.step_with_trackers("second-pilot");
    assert!(frame.arms.iter().all(|arm| arm.active));
}

#[test]
fn shutdown_parks_the_arms_before_the_devices_stop() {
    let mut rig = rig(10.0);
    rig.join(PILOT);
    // Into teleop, arms away from rest.
    for _ in 0..500 {
        let frame = rig.step_with_trackers(PILOT);
        rig.give_back(frame);
    }
    rig.shutdown.cancel();
    let period_us = 5_000;
    rig.controller.park_for_shutdown(period_us);
    assert_eq!(rig.controller.law_state.mode(), Mode::Parked);
    let reports = rig.controller.parts.robot.stop();
    assert_eq!(reports.len(), 4 + 5, "{reports:?}");
    assert!(reports.iter().all(StopReport::is_safe), "{reports:?}");
}

#[test]
fn an_urgent_shutdown_skips_the_park() {
    let mut rig = rig(10.0);
    rig.join(PILOT);
    for _ in 0..500 {
        let frame = rig.step_with_trackers(PILOT);
        rig.give_back(frame);
    }
    rig.shutdown.cancel_urgently();
    rig.controller.park_for_shutdown(5_000);
    assert_ne!(rig.controller.law_state.mode(), Mode::Parked);
}

/// The scripted station's elbow trackers (protocol 1.2) go through the wire codec and the hub
/// and become both arms' elbow goals (reported in telemetry); without them the arms report no
/// tracked elbow.
#[test]
fn the_scripted_stations_elbow_trackers_reach_the_arms_and_are_used() {
    for elbows in [true, false] {
        let mut rig = rig(0.0);
        rig.script = Script::new(ScriptKind::Demo).with_elbows(elbows);
        rig.join(PILOT);
        let mut last = None;
        for _ in 0..10 {
            let frame = rig.step_with_trackers(PILOT);
            last = Some(frame.arms);
            rig.give_back(frame);
        }
        let arms = last.unwrap();
        assert!(arms.iter().all(|arm| arm.active), "{arms:?}");
        assert!(
            arms.iter().all(|arm| arm.elbow_tracked == elbows),
            "elbows sent: {elbows}; {arms:?}"
        );
    }
}

//! Telemetry out: turns the control thread's frames into protocol messages and publishes them.
//!
//! Runs on its own thread, off the control path: it receives frames through a bounded channel,
//! publishes each stream at its configured rate, builds the status (also served by the status
//! queryable) and emits events on mode changes and faults, then hands the frame back for reuse.
//! [`latency`] holds the fixed-size latency windows the control thread fills.
//! In-process readers (the dashboard) get the latest of each stream and the recent events from a
//! [`Latest`] watch, and submit their own events (a dashboard command) through an
//! [`EventSender`]; this thread publishes them with its other events.

pub mod latency;

use std::collections::{BTreeSet, VecDeque};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};

use asha_protocol::Header;
use asha_protocol::robot_to_operator::{
    BaseCommand, BaseMode, BaseState, BusStatistics, ControlStatus, Event, EventLevel,
    Fault as WireFault, FingertipPressure, HealthFlag, IkArmStatus, IkStatus, JointSample,
    JointState, PressurePad, RobotMode, SecurityStatus, StageLatency, Status, StreamHealth,
    WatchdogState as WireWatchdog,
};

use crate::clock::Clock;
use crate::config::robot::RobotConfig;
use crate::control::law::{
    FaultKind, JointActivity, JointHealth, LawConfig, Mode, Stream, WatchdogState,
};
use crate::control::runner::{ArmTelemetry, TelemetryFrame};
use crate::devices::robot::BusReport;
use crate::telemetry::latency::{LatencyWindow, Percentiles};
use crate::transport::inputs::{InputHub, Slot, StreamCounters};
use crate::transport::{QueryReplies, RobotPublishers};

/// How many recent events [`Latest::events`] keeps.
pub const EVENT_LOG: usize = 64;

/// The latest message of each robot stream and the recent events, as published (for in-process
/// readers such as the dashboard; `None` until the first is built).
#[derive(Debug, Clone, Default)]
pub struct Latest {
    /// Joint state.
    pub joint_state: Option<JointState>,
    /// Fingertip pressure.
    pub pressure: Option<FingertipPressure>,
    /// IK status.
    pub ik: Option<IkStatus>,
    /// Base odometry and velocity.
    pub base: Option<BaseState>,
    /// Status.
    pub status: Option<Status>,
    /// The last [`EVENT_LOG`] events, oldest first.
    pub events: VecDeque<Event>,
}

/// An event from another part of the server, published by the telemetry thread with its own.
#[derive(Debug, Clone)]
pub struct ExternalEvent {
    /// Severity.
    pub level: EventLevel,
    /// Subsystem (`dashboard`).
    pub source: String,
    /// Machine-readable code.
    pub code: String,
    /// Fields (snake_case values).
    pub fields: Vec<(String, String)>,
    /// For people.
    pub message: String,
}

/// Events queued for the telemetry thread; beyond this, [`EventSender::send`] drops.
pub const EXTERNAL_EVENT_QUEUE: usize = 256;

/// Where other parts of the server hand events to the telemetry thread (bounded: when it is
/// full the event is dropped, counted and logged, never waited for).
#[derive(Clone)]
pub struct EventSender {
    sender: SyncSender<ExternalEvent>,
    dropped: Arc<std::sync::atomic::AtomicU64>,
}

impl EventSender {
    /// A sender and the receiver the telemetry thread drains.
    pub fn channel() -> (EventSender, Receiver<ExternalEvent>) {
        let (sender, receiver) = std::sync::mpsc::sync_channel(EXTERNAL_EVENT_QUEUE);
        let dropped = Arc::new(std::sync::atomic::AtomicU64::new(0));
        (EventSender { sender, dropped }, receiver)
    }

    /// Queues `event`; logs it at once, so a dropped event still reaches the log.
    pub fn send(&self, event: ExternalEvent) {
        match self.sender.try_send(event) {
            Ok(()) => {}
            Err(TrySendError::Full(event) | TrySendError::Disconnected(event)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    source = event.source,
                    "event not published (queue full or telemetry stopped): {}",
                    event.message
                );
            }
        }
    }

    /// Events dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// What the publisher needs besides the frames.
pub struct TelemetryParts {
    /// Resolved configuration.
    pub config: Arc<RobotConfig>,
    /// Joint order and names.
    pub law_config: LawConfig,
    /// Inputs (for watchdog counters, pilot, echoes).
    pub hub: Arc<InputHub>,
    /// Time.
    pub clock: Arc<dyn Clock>,
    /// Publishers.
    pub publishers: Arc<RobotPublishers>,
    /// Status reply storage.
    pub replies: Arc<QueryReplies>,
    /// Bus statistics source.
    pub bus_reports: Box<dyn Fn() -> Vec<BusReport> + Send>,
    /// Camera counters source.
    pub camera_reports: Box<dyn Fn() -> Vec<asha_protocol::robot_to_operator::CameraStatus> + Send>,
    /// The audio path's counters, when the robot serves audio.
    pub audio_report: Box<dyn Fn() -> Option<asha_protocol::robot_to_operator::AudioStatus> + Send>,
    /// The latest messages, for in-process readers.
    pub latest: tokio::sync::watch::Sender<Latest>,
    /// Events from other parts of the server.
    pub external_events: Receiver<ExternalEvent>,
}

struct Rate {
    interval_us: u64,
    /// When the next sample is due.
    last_us: Option<u64>,
}

impl Rate {
    fn new(hz: f64) -> Self {
        Self {
            interval_us: (1e6 / hz).round() as u64,
            last_us: None,
        }
    }

    fn due(&mut self, now_us: u64) -> bool {
        match self.last_us {
            Some(next) if now_us < next => false,
            Some(next) => {
                // Keep the cadence; after a long gap, restart it instead of bursting.
                let following = next + self.interval_us;
                self.last_us = Some(if following <= now_us {
                    now_us + self.interval_us
                } else {
                    following
                });
                true
            }
            None => {
                self.last_us = Some(now_us + self.interval_us);
                true
            }
        }
    }
}

/// Maps the law's mode onto the wire's.
pub fn wire_mode(mode: Mode) -> RobotMode {
    match mode {
        Mode::Idle => RobotMode::Idle,
        Mode::SoftStart => RobotMode::SoftStart,
        Mode::Teleop => RobotMode::Teleop,
        Mode::Hold => RobotMode::Hold,
        Mode::Parking => RobotMode::Parking,
        Mode::Parked => RobotMode::Parked,
        Mode::EStop => RobotMode::EStop,
        Mode::TorqueOff => RobotMode::TorqueOff,
    }
}

/// Why the law holds, for the mode event: ` (no fresh operator input: trackers stale, …)`, or
/// empty when some stream is still fresh (a requested hold).
pub fn stale_streams(watchdogs: &[WatchdogState; Stream::COUNT]) -> String {
    if watchdogs.contains(&WatchdogState::Fresh) {
        return String::new();
    }
    let streams: Vec<String> = Stream::ALL
        .iter()
        .zip(watchdogs)
        .filter(|(_, state)| **state != WatchdogState::NoData)
        .map(|(stream, state)| {
            let name = match stream {
                Stream::Trackers => "trackers",
                Stream::Hmd => "hmd",
                Stream::Gloves => "gloves",
                Stream::Pedals => "pedals",
                Stream::Face => "face",
            };
            let state = match state {
                WatchdogState::Lost => "lost",
                _ => "stale",
            };
            format!("{name} {state}")
        })
        .collect();
    format!(
        " (no fresh operator input: {}; the robot holds until input is fresh again, then soft-starts)",
        streams.join(", ")
    )
}

fn wire_watchdog(state: WatchdogState) -> WireWatchdog {
    match state {
        WatchdogState::NoData => WireWatchdog::Waiting,
        WatchdogState::Fresh => WireWatchdog::Fresh,
        WatchdogState::Stale => WireWatchdog::Stale,
        WatchdogState::Lost => WireWatchdog::Lost,
    }
}

fn fault_code(kind: FaultKind) -> (&'static str, &'static str) {
    match kind {
        FaultKind::TemperatureWarning => (
            "temperature_warning",
            "temperature at the warning level: speed reduced",
        ),
        FaultKind::OverTemperature => ("overheat", "over temperature: joint disabled"),
        FaultKind::LoadWarning => ("load_warning", "sustained high load: speed reduced"),
        FaultKind::Overload => ("overload", "sustained overload: joint disabled"),
        FaultKind::DriverFault => (
            "driver_fault",
            "the servo reports an error or does not answer: joint disabled",
        ),
        FaultKind::NoFeedback => ("no_feedback", "no valid measured position"),
    }
}

fn percentiles_entry(stage: &str, window: &LatencyWindow, scratch: &mut Vec<f64>) -> StageLatency {
    let Percentiles {
        p50_us,
        p99_us,
        max_us,
        ..
    } = window.percentiles(scratch);
    StageLatency {
        stage: stage.to_owned(),
        p50_us,
        p99_us,
        max_us,
    }
}

fn ik_arm(arm: &ArmTelemetry, links: &[String]) -> IkArmStatus {
    let name = |index: u16| links.get(usize::from(index)).cloned().unwrap_or_default();
    IkArmStatus {
        collision_limited: arm.collision_limited,
        elbow_tracked: arm.elbow_tracked,
        closest_pair: arm
            .closest
            .map(|pair| [name(pair.links[0]), name(pair.links[1])]),
        closest_distance_m: arm
            .closest
            .map(|pair| finite_or(pair.distance_m, 0.0).clamp(-10.0, 10.0)),
        stage: arm.stage.min(2),
        position_error_m: arm.position_error_m.clamp(0.0, 100.0),
        orientation_error_rad: arm.orientation_error_rad.clamp(0.0, 10.0),
        solve_time_us: arm.solve_time_us.clamp(0.0, 1e9),
        limited: arm.limited,
        clamped: arm.clamped,
        active: arm.active,
    }
}

/// A protocol enumeration value as written on the wire (`snake_case`).
pub fn wire_name<T: serde::Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(name)) => name,
        _ => "unknown".to_owned(),
    }
}

/// Input streams reported in `status.watchdogs`: the law's five, then heartbeat, command and
/// operator audio.
const WATCHED_STREAMS: usize = 10;

/// The heartbeat's own freshness threshold: three missed 10 Hz heartbeats.
const HEARTBEAT_STALE_US: u64 = 300_000;

/// The state of a stream the law does not watch, from the age of its latest sample.
fn unwatched_state(
    age_us: Option<u64>,
    stale_after_us: Option<u64>,
    lost_after_us: u64,
) -> WireWatchdog {
    match (age_us, stale_after_us) {
        (None, _) => WireWatchdog::Waiting,
        (Some(age_us), _) if age_us >= lost_after_us => WireWatchdog::Lost,
        (Some(age_us), Some(stale_us)) if age_us >= stale_us => WireWatchdog::Stale,
        _ => WireWatchdog::Fresh,
    }
}

fn finite_or(value: f64, fallback: f64) -> f64 {
    if value.is_finite() { value } else { fallback }
}

struct Publisher {
    parts: TelemetryParts,
    joint_rate: Rate,
    pressure_rate: Rate,
    ik_rate: Rate,
    base_rate: Rate,
    base_command_rate: Rate,
    status_rate: Rate,
    seq: [u64; 8],
    latency: Vec<StageLatency>,
    scratch: Vec<f64>,
    last_mode: Option<Mode>,
    last_rejected_commands: u64,
    last_security: SecurityStatus,
    last_rejected_calibrations: u64,
    last_telemetry_dropped: u64,
    active_faults: BTreeSet<(usize, &'static str)>,
    last_accepted: Vec<u64>,
    last_rate_us: u64,
    rates_hz: Vec<f64>,
    /// Step counter and stamp of the previous status, for the control rate.
    last_status_step: Option<(u64, u64)>,
}

impl Publisher {
    fn next_seq(&mut self, stream: usize) -> u64 {
        let seq = self.seq[stream];
        self.seq[stream] += 1;
        seq
    }

    fn publish<M: asha_protocol::Message>(
        &self,
        publisher: &crate::transport::StreamPublisher,
        message: &M,
    ) {
        match asha_protocol::encode(message) {
            Ok(bytes) => {
                if let Err(error) = publisher.put(bytes) {
                    tracing::debug!(%error, "publish failed");
                }
            }
            Err(error) => tracing::warn!(%error, "telemetry message rejected by the encoder"),
        }
    }

    /// Publishes an event: `message` for people, `code` and `fields` (snake_case values) for
    /// parsers, as documented in docs/protocol.md §7.7.
    fn event(
        &mut self,
        level: EventLevel,
        source: &str,
        code: &str,
        fields: &[(&str, String)],
        message: String,
    ) {
        let header = Header::new(self.next_seq(7), self.parts.clock.wall_us());
        let event = Event {
            header,
            level,
            source: source.to_owned(),
            message,
            code: Some(code.to_owned()),
            fields: fields
                .iter()
                .map(|(name, value)| ((*name).to_owned(), value.clone()))
                .collect(),
        };
        match level {
            EventLevel::Error => tracing::error!(source, "{}", event.message),
            EventLevel::Warn => tracing::warn!(source, "{}", event.message),
            _ => tracing::info!(source, "{}", event.message),
        }
        let publishers = self.parts.publishers.clone();
        self.publish(&publishers.events, &event);
        self.parts.latest.send_modify(|latest| {
            if latest.events.len() >= EVENT_LOG {
                latest.events.pop_front();
            }
            latest.events.push_back(event);
        });
    }

    /// Raises `command_unauthenticated`, `command_forbidden` and `unknown_identity` events when
    /// the transport's security counters grew (docs/security.md).
    fn security_events(&mut self) {
        let now = self.parts.hub.security.snapshot();
        let mut last = std::mem::take(&mut self.last_security);
        if let Some(count) = increase(
            &mut last.unauthenticated_commands,
            now.unauthenticated_commands,
        ) {
            self.event(
                EventLevel::Warn,
                "security",
                "command_unauthenticated",
                &[("count", count.to_string())],
                format!(
                    "{count} command(s) refused: the sender did not prove who it is (attachment or liveliness token)"
                ),
            );
        }
        if let Some(count) = increase(&mut last.forbidden_commands, now.forbidden_commands) {
            self.event(
                EventLevel::Warn,
                "security",
                "command_forbidden",
                &[("count", count.to_string())],
                format!("{count} command(s) refused: the sender's role may not send them"),
            );
        }
        if let Some(count) = increase(&mut last.unknown_identities, now.unknown_identities) {
            self.event(
                EventLevel::Warn,
                "security",
                "unknown_identity",
                &[("count", count.to_string())],
                format!(
                    "{count} connection(s) with a certificate that names no role (access control gives them nothing)"
                ),
            );
        }
        self.last_security = last;
    }

    /// Publishes the events other parts of the server queued (already logged by the sender).
    fn external_events(&mut self) {
        while let Ok(external) = self.parts.external_events.try_recv() {
            let header = Header::new(self.next_seq(7), self.parts.clock.wall_us());
            let event = Event {
                header,
                level: external.level,
                source: external.source,
                message: external.message,
                code: Some(external.code),
                fields: external.fields.into_iter().collect(),
            };
            let publishers = self.parts.publishers.clone();
            self.publish(&publishers.events, &event);
            self.parts.latest.send_modify(|latest| {
                if latest.events.len() >= EVENT_LOG {
                    latest.events.pop_front();
                }
                latest.events.push_back(event);
            });
        }
    }

    fn joint_state(&mut self, frame: &TelemetryFrame) -> JointState {
        let warn_c = self.parts.config.law.derate.temp_warn_c;
        let joints = self
            .parts
            .law_config
            .joints()
            .iter()
            .enumerate()
            .map(|(joint_idx, joint)| {
                let reading = frame.readings.get(joint_idx).copied().unwrap_or_default();
                let command = frame.outputs.joints.get(joint_idx);
                let mut health = Vec::new();
                if reading.offline {
                    health.push(HealthFlag::Timeout);
                }
                if reading.overheated || reading.temperature_c.is_some_and(|t| t >= warn_c) {
                    health.push(HealthFlag::Overheat);
                }
                if reading.stale && !reading.open_loop {
                    health.push(HealthFlag::Stale);
                }
                if let Some(command) = command {
                    match command.health {
                        JointHealth::Normal => {}
                        JointHealth::Reduced(_) => health.push(HealthFlag::Derated),
                        JointHealth::Disabled(_) => health.push(HealthFlag::Disabled),
                    }
                    if !command.torque_enabled || command.activity == JointActivity::Limp {
                        health.push(HealthFlag::TorqueOff);
                    }
                }
                let commanded = command.map_or(joint.rest_rad, |command| command.position_rad);
                JointSample {
                    name: joint.name.clone(),
                    position: finite_or(reading.position_rad.unwrap_or(commanded), commanded),
                    velocity: finite_or(reading.velocity_rad_s, 0.0),
                    effort: finite_or(reading.load.unwrap_or(0.0), 0.0).clamp(-1.0, 1.0),
                    temperature_c: finite_or(reading.temperature_c.unwrap_or(25.0), 25.0)
                        .clamp(-40.0, 200.0),
                    health,
                    commanded: finite_or(commanded, joint.rest_rad),
                }
            })
            .collect();
        JointState {
            header: Header::new(self.next_seq(0), frame.stamp_us),
            joints,
        }
    }

    fn stream_health(&mut self, frame: &TelemetryFrame, now_us: u64) -> Vec<StreamHealth> {
        let hub = self.parts.hub.clone();
        let monotonic = self.parts.clock.monotonic_us();
        let age_us = |rx_us: Option<u64>| rx_us.map(|rx| monotonic.saturating_sub(rx));
        let watchdog = |stream: Stream| &self.parts.config.law.watchdogs[stream.index()];
        fn slot<T>(slot: &Slot<T>) -> (&StreamCounters, Option<u64>) {
            (&slot.counters, slot.latest().map(|sample| sample.rx_us))
        }
        // The law's streams: its watchdog state and rejections.
        let law_stream = |name: &'static str, stream: Stream, (counters, rx_us)| {
            let state = wire_watchdog(frame.outputs.watchdogs[stream.index()]);
            let law_rejected = frame.outputs.rejected.per_stream[stream.index()];
            (name, counters, rx_us, state, law_rejected)
        };
        // Heartbeat, command and audio: counted here, their state from their age.
        let control = watchdog(Stream::Trackers);
        let heartbeat_rx = hub.heartbeat.last_rx_us();
        let audio_rx = hub.audio.last_rx_us();
        let command_rx = hub.command.last_rx_us();
        let hello_rx = hub.hello.last_rx_us();
        let (calibration_counters, calibration_rx) = slot(&hub.calibration);
        let entries: [(&str, &StreamCounters, Option<u64>, WireWatchdog, u64); WATCHED_STREAMS] = [
            law_stream("trackers", Stream::Trackers, slot(&hub.trackers)),
            law_stream("hmd", Stream::Hmd, slot(&hub.hmd)),
            law_stream("gloves", Stream::Gloves, slot(&hub.gloves)),
            law_stream("pedals", Stream::Pedals, slot(&hub.pedals)),
            law_stream("face", Stream::Face, slot(&hub.face)),
            (
                "heartbeat",
                &hub.heartbeat.counters,
                heartbeat_rx,
                unwatched_state(
                    age_us(heartbeat_rx),
                    Some(HEARTBEAT_STALE_US),
                    control.park_after_us,
                ),
                0,
            ),
            (
                "command",
                &hub.command.counters,
                command_rx,
                // On demand: never stale.
                unwatched_state(age_us(command_rx), None, u64::MAX),
                0,
            ),
            (
                "audio",
                &hub.audio.counters,
                audio_rx,
                unwatched_state(
                    age_us(audio_rx),
                    Some(control.hold_after_us),
                    control.park_after_us,
                ),
                0,
            ),
            (
                "hello",
                &hub.hello.counters,
                hello_rx,
                unwatched_state(age_us(hello_rx), None, u64::MAX),
                0,
            ),
            (
                "calibration",
                calibration_counters,
                calibration_rx,
                unwatched_state(age_us(calibration_rx), None, u64::MAX),
                0,
            ),
        ];
        let elapsed_s = (now_us.saturating_sub(self.last_rate_us)) as f64 / 1e6;
        let update_rates = elapsed_s >= 0.5;
        let health = entries
            .iter()
            .enumerate()
            .map(|(idx, (name, counters, rx_us, state, law_rejected))| {
                let accepted = counters.accepted.load(Ordering::Relaxed);
                if update_rates {
                    self.rates_hz[idx] =
                        accepted.saturating_sub(self.last_accepted[idx]) as f64 / elapsed_s;
                    self.last_accepted[idx] = accepted;
                }
                StreamHealth {
                    stream: (*name).to_owned(),
                    state: *state,
                    age_ms: age_us(*rx_us).map(|age| age as f64 / 1000.0),
                    accepted,
                    rejected: counters.rejected.load(Ordering::Relaxed) + law_rejected,
                    not_pilot: Some(counters.not_pilot.load(Ordering::Relaxed)),
                    rate_hz: self.rates_hz[idx],
                }
            })
            .collect();
        if update_rates {
            self.last_rate_us = now_us;
        }
        health
    }

    fn status(&mut self, frame: &TelemetryFrame) -> Status {
        let now_us = frame.stamp_us;
        let watchdogs = self.stream_health(frame, now_us);
        let faults = frame
            .outputs
            .faults
            .iter()
            .map(|fault| {
                let (code, message) = fault_code(fault.kind);
                WireFault {
                    code: code.to_owned(),
                    source: self
                        .parts
                        .law_config
                        .joints()
                        .get(fault.joint_idx)
                        .map(|joint| joint.name.clone()),
                    message: message.to_owned(),
                }
            })
            .collect();
        let reports = (self.parts.bus_reports)();
        let mut latency = self.latency.clone();
        let mut write_latency = LatencyWindow::new();
        let mut buses = Vec::new();
        for report in &reports {
            buses.push(BusStatistics {
                name: report.name.clone(),
                transactions: report.stats.transactions,
                timeouts: report.stats.timeouts,
                checksum_errors: report.stats.checksum_errors + report.stats.bad_frames,
                retries: report.stats.retries,
                cycle_hz: report.cycle_hz,
            });
            if write_latency.percentiles(&mut self.scratch).count
                < report.write_latency.percentiles(&mut self.scratch).count
            {
                write_latency = report.write_latency.clone();
            }
        }
        latency.push(percentiles_entry(
            "input_to_write",
            &write_latency,
            &mut self.scratch,
        ));
        let hub = self.parts.hub.clone();
        let echoes = hub
            .operators()
            .into_values()
            .filter_map(|info| info.echo)
            .collect();
        Status {
            header: Header::new(self.next_seq(4), now_us),
            robot_id: self.parts.config.robot_id.as_str().to_owned(),
            mode: wire_mode(frame.outputs.mode),
            pilot: hub.pilot(),
            watchdogs,
            faults,
            buses,
            latency,
            echoes,
            recording: hub.recording.is_recording(),
            cameras: (self.parts.camera_reports)(),
            recorder: hub.recording.status(),
            security: hub.security.snapshot(),
            control: Some(self.control_status(frame)),
            audio: (self.parts.audio_report)(),
        }
    }

    /// Steps per second since the previous status (0 until there is one).
    fn control_status(&mut self, frame: &TelemetryFrame) -> ControlStatus {
        let rate_hz = match self.last_status_step {
            Some((step, stamp_us)) if frame.stamp_us > stamp_us && frame.step >= step => {
                (frame.step - step) as f64 * 1e6 / (frame.stamp_us - stamp_us) as f64
            }
            _ => 0.0,
        };
        self.last_status_step = Some((frame.step, frame.stamp_us));
        ControlStatus {
            steps: frame.step,
            rate_hz: finite_or(rate_hz, 0.0).clamp(0.0, 1e6),
            telemetry_dropped: frame.telemetry_dropped,
        }
    }

    fn handle(&mut self, frame: &TelemetryFrame) {
        let now_us = frame.stamp_us;
        let publishers = self.parts.publishers.clone();
        self.external_events();
        if frame.with_latency {
            self.latency = vec![
                percentiles_entry("ik", &frame.ik_latency, &mut self.scratch),
                percentiles_entry("step", &frame.step_latency, &mut self.scratch),
                percentiles_entry("period_jitter", &frame.period_jitter, &mut self.scratch),
                percentiles_entry("input_to_goal", &frame.input_to_goal, &mut self.scratch),
            ];
        }
        if self.last_mode != Some(frame.outputs.mode) {
            let previous = self.last_mode.replace(frame.outputs.mode);
            let level = match frame.outputs.mode {
                Mode::EStop => EventLevel::Warn,
                _ => EventLevel::Info,
            };
            let to = wire_name(&wire_mode(frame.outputs.mode));
            let why = match frame.outputs.mode {
                Mode::Hold if self.parts.hub.pilot().is_none() => {
                    " (no pilot: the operator left or released control; the robot parks if nobody takes control)".to_owned()
                }
                Mode::Hold => stale_streams(&frame.outputs.watchdogs),
                _ => String::new(),
            };
            let (fields, message) = match previous {
                Some(previous) => {
                    let from = wire_name(&wire_mode(previous));
                    let message = format!("mode {from} -> {to}{why}");
                    (vec![("from", from), ("to", to)], message)
                }
                None => (vec![("to", to.clone())], format!("mode {to}{why}")),
            };
            self.event(level, "safety", "mode_changed", &fields, message);
        }
        if let Some(count) = increase(&mut self.last_rejected_commands, frame.rejected_commands) {
            self.event(
                EventLevel::Warn,
                "control",
                "commands_refused",
                &[("count", count.to_string())],
                format!("{count} command(s) refused by the control thread"),
            );
        }
        self.security_events();
        if let Some(count) = increase(
            &mut self.last_rejected_calibrations,
            frame.rejected_calibrations,
        ) {
            self.event(
                EventLevel::Warn,
                "calibration",
                "calibration_refused",
                &[("count", count.to_string())],
                format!(
                    "{count} arm calibration(s) refused; those arms keep their previous calibration"
                ),
            );
        }
        if let Some(count) = increase(&mut self.last_telemetry_dropped, frame.telemetry_dropped) {
            self.event(
                EventLevel::Warn,
                "telemetry",
                "telemetry_dropped",
                &[("count", count.to_string())],
                format!(
                    "{count} telemetry frame(s) dropped: publisher behind (telemetry only: the control loop is unaffected; if this repeats, the robot's computer is overloaded)"
                ),
            );
        }
        let current: BTreeSet<(usize, &'static str)> = frame
            .outputs
            .faults
            .iter()
            .map(|fault| (fault.joint_idx, fault_code(fault.kind).0))
            .collect();
        let raised: Vec<_> = current
            .difference(&self.active_faults)
            .map(|fault| (*fault, true))
            .collect();
        let cleared: Vec<_> = self
            .active_faults
            .difference(&current)
            .map(|fault| (*fault, false))
            .collect();
        for ((joint_idx, code), is_raised) in raised.into_iter().chain(cleared) {
            let joint = self
                .parts
                .law_config
                .joints()
                .get(joint_idx)
                .map_or("?", |joint| joint.name.as_str())
                .to_owned();
            let (level, event_code, verb) = if is_raised {
                (EventLevel::Warn, "fault_raised", "on")
            } else {
                (EventLevel::Info, "fault_cleared", "cleared on")
            };
            let message = format!("fault {code} {verb} {joint}");
            self.event(
                level,
                "safety",
                event_code,
                &[("fault", code.to_owned()), ("joint", joint)],
                message,
            );
        }
        self.active_faults = current;

        if self.joint_rate.due(now_us) {
            let state = self.joint_state(frame);
            self.publish(&publishers.joint_state, &state);
            self.parts
                .latest
                .send_modify(|latest| latest.joint_state = Some(state));
        }
        if self.pressure_rate.due(now_us) {
            let pad = |index: usize| PressurePad {
                grams: finite_or(frame.pads[index].grams, 0.0).clamp(0.0, 5000.0),
                raw: frame.pads[index].raw.min(1023),
            };
            let pressure = FingertipPressure {
                header: Header::new(self.next_seq(1), now_us),
                left: [pad(0), pad(1), pad(2), pad(3), pad(4)],
                right: [pad(5), pad(6), pad(7), pad(8), pad(9)],
            };
            self.publish(&publishers.pressure, &pressure);
            self.parts
                .latest
                .send_modify(|latest| latest.pressure = Some(pressure));
        }
        if self.ik_rate.due(now_us) {
            let ik = IkStatus {
                header: Header::new(self.next_seq(2), now_us),
                left: ik_arm(&frame.arms[0], &frame.collision_links),
                right: ik_arm(&frame.arms[1], &frame.collision_links),
            };
            self.publish(&publishers.ik, &ik);
            self.parts.latest.send_modify(|latest| latest.ik = Some(ik));
        }
        if self.base_rate.due(now_us) {
            let odometry = frame.odometry;
            let moving = odometry.velocity.linear_m_s.abs() > 1e-4
                || odometry.velocity.angular_rad_s.abs() > 1e-4;
            let mode = match (frame.outputs.base_active, moving) {
                (true, _) => BaseMode::Driving,
                (false, true) => BaseMode::Braking,
                (false, false) => BaseMode::Stopped,
            };
            let theta = odometry
                .pose
                .theta_rad
                .sin()
                .atan2(odometry.pose.theta_rad.cos());
            let base = BaseState {
                header: Header::new(self.next_seq(3), now_us),
                x_m: finite_or(odometry.pose.x_m, 0.0).clamp(-1e6, 1e6),
                y_m: finite_or(odometry.pose.y_m, 0.0).clamp(-1e6, 1e6),
                theta_rad: finite_or(theta, 0.0),
                linear_mps: finite_or(odometry.velocity.linear_m_s, 0.0).clamp(-10.0, 10.0),
                angular_radps: finite_or(odometry.velocity.angular_rad_s, 0.0).clamp(-20.0, 20.0),
                mode,
            };
            self.publish(&publishers.base, &base);
            self.parts
                .latest
                .send_modify(|latest| latest.base = Some(base));
        }
        if self.base_command_rate.due(now_us) {
            let command = BaseCommand {
                header: Header::new(self.next_seq(5), now_us),
                linear_mps: finite_or(frame.outputs.base.linear_m_s, 0.0).clamp(-10.0, 10.0),
                angular_radps: finite_or(frame.outputs.base.angular_rad_s, 0.0).clamp(-20.0, 20.0),
                enabled: frame.outputs.base_active,
            };
            self.publish(&publishers.base_command, &command);
        }
        if self.status_rate.due(now_us) {
            let status = self.status(frame);
            if let Ok(bytes) = asha_protocol::encode(&status) {
                self.parts.replies.status.store(Arc::new(bytes.clone()));
                if let Err(error) = publishers.status.put(bytes) {
                    tracing::debug!(%error, "status publish failed");
                }
            }
            self.parts
                .latest
                .send_modify(|latest| latest.status = Some(status));
        }
    }
}

/// Runs the publisher until the frame channel closes.
pub fn run(
    parts: TelemetryParts,
    frames: Receiver<Box<TelemetryFrame>>,
    recycle: SyncSender<Box<TelemetryFrame>>,
) {
    let telemetry = parts.config.telemetry;
    let mut publisher = Publisher {
        joint_rate: Rate::new(telemetry.joint_state_hz),
        pressure_rate: Rate::new(telemetry.pressure_hz),
        ik_rate: Rate::new(telemetry.ik_hz),
        base_rate: Rate::new(telemetry.base_hz),
        base_command_rate: Rate::new(telemetry.base_command_hz),
        status_rate: Rate::new(telemetry.status_hz),
        seq: [0; 8],
        latency: Vec::new(),
        scratch: Vec::with_capacity(crate::telemetry::latency::WINDOW),
        last_mode: None,
        last_rejected_commands: 0,
        last_security: SecurityStatus::default(),
        last_status_step: None,
        last_rejected_calibrations: 0,
        last_telemetry_dropped: 0,
        active_faults: BTreeSet::new(),
        last_accepted: vec![0; WATCHED_STREAMS],
        last_rate_us: 0,
        rates_hz: vec![0.0; WATCHED_STREAMS],
        parts,
    };
    while let Ok(frame) = frames.recv() {
        publisher.handle(&frame);
        let _ = recycle.try_send(frame);
    }
}

/// How much a running counter grew since `last` (which it then records); None if it did not.
fn increase(last: &mut u64, current: u64) -> Option<u64> {
    let grown = current.checked_sub(*last).filter(|count| *count > 0)?;
    *last = current;
    Some(grown)
}

#[cfg(test)]
mod tests;

//! `asha-server replay FILE --into-sim`: the recorded operator streams (`operator/trackers`,
//! `hmd`, `gloves`, `pedals`, `face`, `calibration`) drive a robot as its pilot, through the
//! robot's own command path and safety law, and the joint trajectory it produces is compared
//! with the recorded `robot/joint_state`.
//!
//! The robot is the demo's emulated robot started in this process (no scripted station, no
//! camera, no dashboard), or, with `--connect`, whatever robot answers there (a
//! `demo --no-operator`, or a real robot: it eases in from its measured pose with its soft
//! start, and every watchdog and limit applies as for any pilot). The replay says hello,
//! declares its liveliness token, heartbeats and takes control like a station.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use asha_protocol::key::{ClientId, Query};
use asha_protocol::operator_to_robot::{Command, CommandRequest, Heartbeat, OperatorHello, Role};
use asha_protocol::robot_to_operator::{CommandOutcome, JointState};
use asha_protocol::{Header, KeySpace, RobotId};

use super::compare::{self, Comparison, Sample, Trajectory};
use super::plan::TimedMessage;
use super::{load_timeline, refuse_piloted, target_robot};
use crate::app::RobotServer;
use crate::app::shutdown::Shutdown;
use crate::config::robot::RobotConfig;
use crate::transport::RobotWatcher;
use crate::transport::settings::ZenohSettings;

/// The operator streams a replay feeds (the pilot's own hello, heartbeat and commands are
/// generated, not replayed).
pub const FED_TOPICS: [&str; 6] = [
    "operator/trackers",
    "operator/hmd",
    "operator/gloves",
    "operator/pedals",
    "operator/face",
    "operator/calibration",
];
/// The recorded trajectory compared against.
pub const REFERENCE_TOPIC: &str = "robot/joint_state";
/// The client id the replay pilots as.
pub const PILOT_ID: &str = "replay-pilot";
/// The stated tolerance of a reproduction on the emulated robot: RMS over every joint, rad
/// (docs/recording.md "Replay into the simulator").
pub const TOLERANCE_RMS_RAD: f64 = 0.05;
/// Time after the first fed sample left out of the comparison: the robot's soft start from
/// its measured pose, plus settling, is on top of this (read from `query/config`).
pub const SETTLE_AFTER_SOFT_START: Duration = Duration::from_millis(1000);
/// The largest time shift searched when aligning the trajectories.
pub const MAX_LAG: Duration = Duration::from_millis(1000);
const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);
const TAKE_CONTROL_TIMEOUT: Duration = Duration::from_secs(10);
const COMMAND_TIMEOUT: Duration = Duration::from_secs(3);

/// `--into-sim` options.
#[derive(Debug, Clone)]
pub struct IntoSimOptions {
    /// The recording.
    pub file: PathBuf,
    /// Playback speed.
    pub speed: f64,
    /// Start this long after the recording's first message.
    pub from: Duration,
    /// Stop this long after the recording's first message.
    pub to: Option<Duration>,
    /// Robot id (default: the recorded one).
    pub robot: Option<RobotId>,
    /// A robot to drive instead of the in-process emulated one.
    pub connect: Option<String>,
    /// The operator's certificate and login for a secure robot at `connect`.
    pub login: Option<crate::transport::settings::ClientLogin>,
}

/// What a reproduction did and how close it came.
#[derive(Debug, Clone, serde::Serialize)]
pub struct IntoSimReport {
    /// The recording.
    pub file: String,
    /// The robot driven.
    pub robot: String,
    /// `in-process emulated robot`, or the `--connect` endpoint.
    pub target: String,
    /// Operator samples fed, per topic.
    pub fed: BTreeMap<String, u64>,
    /// Recorded joint states in the window.
    pub recorded_samples: usize,
    /// Joint states the driven robot published.
    pub reproduced_samples: usize,
    /// The comparison (none when the trajectories do not overlap).
    pub comparison: Option<Comparison>,
    /// The stated tolerance: RMS over every joint, rad.
    pub tolerance_rms_rad: f64,
    /// Whether the RMS error is within it.
    pub within_tolerance: bool,
}

fn trajectory_sample(state: &JointState, t_s: f64, names: &mut Vec<String>) -> Sample {
    if names.is_empty() {
        names.extend(state.joints.iter().map(|joint| joint.name.clone()));
    }
    Sample {
        t_s,
        positions: state.joints.iter().map(|joint| joint.position).collect(),
    }
}

fn wall_us() -> u64 {
    super::super::now_ns() / 1000
}

struct Pilot {
    watcher: RobotWatcher,
    keys: KeySpace,
    seq: std::sync::atomic::AtomicU64,
}

impl Pilot {
    fn header(&self) -> Header {
        Header::new(
            self.seq.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            wall_us(),
        )
    }

    async fn command(&self, command: Command) -> anyhow::Result<CommandOutcome> {
        let header = self.header();
        let request = CommandRequest {
            request_id: header.seq,
            header,
            client_id: PILOT_ID.to_owned(),
            command,
        };
        Ok(self
            .watcher
            .command(&request, COMMAND_TIMEOUT)
            .await?
            .outcome)
    }

    fn put(&self, topic: &str, bytes: Vec<u8>) -> anyhow::Result<()> {
        let key = format!(
            "{}/{}/{topic}",
            asha_protocol::key::ROOT,
            self.keys.robot().as_str()
        );
        self.watcher.put_as(&key, bytes, PILOT_ID)
    }

    fn hello(&self) -> anyhow::Result<()> {
        let hello = OperatorHello {
            header: self.header(),
            client_id: PILOT_ID.to_owned(),
            role: Role::Pilot,
            software: format!(
                "asha-server replay --into-sim {}",
                env!("CARGO_PKG_VERSION")
            ),
        };
        self.put("operator/hello", asha_protocol::encode(&hello)?)
    }

    fn heartbeat(&self) -> anyhow::Result<()> {
        let heartbeat = Heartbeat {
            header: self.header(),
            client_id: PILOT_ID.to_owned(),
        };
        self.put("operator/heartbeat", asha_protocol::encode(&heartbeat)?)
    }

    async fn take_control(&self) -> anyhow::Result<()> {
        let deadline = Instant::now() + TAKE_CONTROL_TIMEOUT;
        loop {
            self.hello()?;
            match self.command(Command::TakeControl).await {
                Ok(CommandOutcome::Accepted) => return Ok(()),
                Ok(CommandOutcome::Rejected { code, .. }) if code == "not_alive" => {}
                Ok(CommandOutcome::Rejected { code, reason }) => {
                    anyhow::bail!("the robot refused take_control ({code}): {reason}")
                }
                Ok(other) => anyhow::bail!("the robot answered take_control with {other:?}"),
                Err(error) if Instant::now() >= deadline => return Err(error),
                Err(_) => {}
            }
            anyhow::ensure!(Instant::now() < deadline, "take_control: no answer in time");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

/// The in-process emulated robot: the demo's robot without station, camera or dashboard.
async fn start_emulated(
    robot: &RobotId,
    shutdown: Shutdown,
) -> anyhow::Result<(RobotServer, String)> {
    let mut config = RobotConfig::builtin_demo().context("built-in demo configuration")?;
    let endpoint = crate::transport::free_loopback_endpoint().context("a free loopback port")?;
    config.robot_id = robot.clone();
    config.zenoh.listen = vec![endpoint.clone()];
    config.zenoh.connect.clear();
    config.media.cameras.clear();
    config.dashboard = None;
    config.audio.enabled = false;
    let server = RobotServer::start(config, shutdown)
        .await
        .context("starting the emulated robot")?;
    Ok((server, endpoint))
}

/// The robot's soft start, from its `query/config` reply (`safety.soft_start_ms`).
fn soft_start(config_reply: Option<&[u8]>) -> Duration {
    config_reply
        .and_then(|bytes| serde_json::from_slice::<serde_json::Value>(bytes).ok())
        .and_then(|value| value["safety"]["soft_start_ms"].as_f64())
        .filter(|ms| ms.is_finite() && *ms >= 0.0 && *ms < 60_000.0)
        .map_or(Duration::from_millis(1500), |ms| {
            Duration::from_secs_f64(ms / 1000.0)
        })
}

/// Runs the reproduction; `log` gets a line when feeding starts.
pub async fn run(
    options: IntoSimOptions,
    shutdown: Shutdown,
    log: &mut (impl std::io::Write + Send),
) -> anyhow::Result<IntoSimReport> {
    let timeline = load_timeline(
        &options.file,
        |topic| topic == REFERENCE_TOPIC || FED_TOPICS.contains(&topic),
        options.from,
        options.to,
    )
    .await?;
    let (fed, reference): (Vec<&TimedMessage>, Vec<&TimedMessage>) = timeline
        .messages
        .iter()
        .partition(|message| &*message.topic != REFERENCE_TOPIC);
    if !fed
        .iter()
        .any(|message| &*message.topic == "operator/trackers")
    {
        anyhow::bail!(
            "{}: no operator/trackers in that window: nothing to drive the robot with (a recording made before the station connected has no operator streams; docs/recording.md)",
            options.file.display()
        );
    }
    // Joint states are placed at their source stamps (the control step's wall clock), not at
    // their receive times: a loaded robot's telemetry queue delays the publishing, not the motion.
    let mut recorded = Trajectory::default();
    let first_us = timeline.first_ns / 1000;
    for message in &reference {
        if let Ok(state) = asha_protocol::decode::<JointState>(&message.data) {
            let t_s = (state.header.stamp_us as f64 - first_us as f64) / 1e6;
            let sample = trajectory_sample(&state, t_s, &mut recorded.joints);
            recorded.samples.push(sample);
        }
    }
    recorded.samples.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let robot = target_robot(options.robot.as_ref(), &timeline, &options.file)?;
    let keys = KeySpace::new(robot.clone());
    let robot_shutdown = Shutdown::new();
    let (server, endpoint, target) = match &options.connect {
        Some(endpoint) => (None, endpoint.clone(), endpoint.clone()),
        None => {
            let (server, endpoint) = start_emulated(&robot, robot_shutdown.clone()).await?;
            (
                Some(server),
                endpoint,
                "in-process emulated robot".to_owned(),
            )
        }
    };
    let outcome = drive(&options, &keys, &endpoint, &fed, shutdown, log).await;
    if let Some(server) = server {
        robot_shutdown.cancel();
        let _ = tokio::task::spawn_blocking(move || server.shutdown()).await;
    }
    let (fed_counts, reproduced, settle) = outcome?;
    let first_s = fed
        .first()
        .map_or(0.0, |message| message.offset_ns as f64 / 1e9);
    let last_s = fed
        .last()
        .map_or(0.0, |message| message.offset_ns as f64 / 1e9);
    let window = (first_s + settle.as_secs_f64(), last_s);
    let comparison = compare::compare(&recorded, &reproduced, window, MAX_LAG.as_secs_f64(), 0.005);
    let within_tolerance = comparison
        .as_ref()
        .is_some_and(|comparison| comparison.rms_rad <= TOLERANCE_RMS_RAD);
    Ok(IntoSimReport {
        file: options.file.display().to_string(),
        robot: robot.as_str().to_owned(),
        target,
        fed: fed_counts,
        recorded_samples: recorded
            .samples
            .iter()
            .filter(|sample| sample.t_s >= window.0 && sample.t_s <= window.1)
            .count(),
        reproduced_samples: reproduced.samples.len(),
        comparison,
        tolerance_rms_rad: TOLERANCE_RMS_RAD,
        within_tolerance,
    })
}

type Driven = (BTreeMap<String, u64>, Trajectory, Duration);

/// Connects as the pilot, feeds the operator samples on their recorded timing and collects the
/// robot's joint states (times mapped onto the recording's time base).
async fn drive(
    options: &IntoSimOptions,
    keys: &KeySpace,
    endpoint: &str,
    fed: &[&TimedMessage],
    shutdown: Shutdown,
    log: &mut (impl std::io::Write + Send),
) -> anyhow::Result<Driven> {
    let watcher = RobotWatcher::open(
        &ZenohSettings::client_of(endpoint, options.login.as_ref()),
        keys,
    )
    .await?;
    let robot = keys.robot().clone();
    refuse_piloted(&watcher, &robot).await?;
    let settle = soft_start(
        watcher
            .query(Query::Config, COMMAND_TIMEOUT)
            .await
            .as_deref(),
    ) + SETTLE_AFTER_SOFT_START;
    let client = ClientId::new(PILOT_ID).map_err(|error| anyhow::anyhow!("{error}"))?;
    let token = watcher.declare_operator(&client).await?;
    let pilot = std::sync::Arc::new(Pilot {
        watcher,
        keys: keys.clone(),
        seq: std::sync::atomic::AtomicU64::new(1),
    });
    pilot.heartbeat()?;
    pilot.take_control().await?;
    let (states_tx, states_rx) = mpsc::channel::<JointState>();
    let subscriber = pilot
        .watcher
        .watch::<JointState>(move |state| {
            let _ = states_tx.send(state);
        })
        .await?;
    let beat = pilot.clone();
    let heartbeats = tokio::spawn(async move {
        let mut interval = tokio::time::interval(HEARTBEAT_PERIOD);
        loop {
            interval.tick().await;
            let _ = beat.heartbeat();
        }
    });
    let first_ns = fed.first().map_or(0, |message| message.offset_ns);
    let _ = writeln!(
        log,
        "asha-server: piloting robot {} at {endpoint} as {PILOT_ID} with {} recorded operator samples ({:.1} s)",
        robot.as_str(),
        fed.len(),
        fed.last().map_or(0, |message| message.offset_ns - first_ns) as f64 / 1e9 / options.speed,
    );
    let start_wall_us = wall_us();
    let tokio_start = tokio::time::Instant::now();
    let mut fed_counts: BTreeMap<String, u64> = BTreeMap::new();
    let feed = async {
        for message in fed {
            let due = tokio_start
                + Duration::from_secs_f64(
                    (message.offset_ns - first_ns) as f64 / 1e9 / options.speed,
                );
            tokio::time::sleep_until(due).await;
            if pilot.put(&message.topic, message.data.clone()).is_ok() {
                *fed_counts.entry(message.topic.to_string()).or_default() += 1;
            }
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    let stopped_early = tokio::select! {
        () = feed => false,
        () = shutdown.requested() => true,
    };
    heartbeats.abort();
    drop(subscriber);
    let _ = pilot.command(Command::ReleaseControl).await;
    drop(token);
    if stopped_early {
        anyhow::bail!("stopped before the end of the recording");
    }
    let mut reproduced = Trajectory::default();
    let first_s = first_ns as f64 / 1e9;
    for state in states_rx.try_iter() {
        // The driven robot's stamps, mapped onto the recording's time base.
        let since_start_s = (state.header.stamp_us as f64 - start_wall_us as f64) / 1e6;
        let t_s = first_s + since_start_s * options.speed;
        let sample = trajectory_sample(&state, t_s, &mut reproduced.joints);
        reproduced.samples.push(sample);
    }
    reproduced.samples.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok((fed_counts, reproduced, settle))
}

//! `asha-server replay`: republishes a recording's robot streams with their recorded timing, so
//! dashboards and operator stations show the session as if live; `--into-sim` ([`into_sim`])
//! drives an emulated robot with the recorded operator streams instead.
//!
//! [`plan`] (pure) selects the messages; this module checks the target robot, paces the
//! messages on the recorded log times and publishes them through
//! [`crate::transport::RobotWatcher`] (nothing here speaks Zenoh itself).

pub mod compare;
pub mod into_sim;
pub mod media;
pub mod plan;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context as _;
use asha_protocol::key::Query;
use asha_protocol::robot_to_operator::{RobotMode, Status};
use asha_protocol::{KeySpace, RobotId};

use self::plan::{Timeline, TopicPattern};
use super::reader;
use crate::app::shutdown::Shutdown;
use crate::transport::settings::ZenohMode;
use crate::transport::{RobotWatcher, StreamPublisher, ZenohSettings};

/// How long `replay` waits for the target robot's `query/status` reply.
pub const STATUS_QUERY_TIMEOUT: Duration = Duration::from_millis(1500);
/// The fastest `--speed`.
pub const MAX_SPEED: f64 = 100.0;

/// Where the replay's session goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// A client of this endpoint (a robot, a router).
    Connect(String),
    /// A peer listening here (dashboards and stations connect to it).
    Listen(String),
}

impl Endpoint {
    /// The Zenoh settings of this endpoint.
    pub fn settings(&self) -> ZenohSettings {
        match self {
            Self::Connect(endpoint) => ZenohSettings::client_of(endpoint, None),
            Self::Listen(endpoint) => ZenohSettings {
                mode: ZenohMode::Peer,
                connect: Vec::new(),
                listen: vec![endpoint.clone()],
                ..ZenohSettings::default()
            },
        }
    }
}

/// `asha-server replay`'s options.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The recording.
    pub file: PathBuf,
    /// Playback speed (1 = recorded timing).
    pub speed: f64,
    /// Start this long after the recording's first message.
    pub from: Duration,
    /// Stop this long after the recording's first message.
    pub to: Option<Duration>,
    /// Start again at `from` after `to` (until Ctrl-C).
    pub looped: bool,
    /// Republish under this robot id (default: the recorded one).
    pub robot: Option<RobotId>,
    /// The session's endpoint.
    pub endpoint: Endpoint,
    /// Only these topics.
    pub only: Option<TopicPattern>,
}

/// Why the options are unusable (before anything is opened).
pub fn check_speed(speed: f64) -> anyhow::Result<f64> {
    if speed.is_finite() && speed > 0.0 && speed <= MAX_SPEED {
        Ok(speed)
    } else {
        anyhow::bail!("--speed must be a number above 0 and at most {MAX_SPEED}, not {speed}")
    }
}

/// What a replay published.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ReplayReport {
    /// The recording.
    pub file: String,
    /// The robot id the streams were published under.
    pub robot: String,
    /// Messages published.
    pub published: u64,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
    /// Topics not republished (derived channels, a media channel without its geometry).
    pub skipped_topics: Vec<String>,
    /// Media messages left out because they did not rebuild into a frame, per topic.
    pub unrestorable: BTreeMap<String, u64>,
    /// Passes made (more than one with `--loop`).
    pub passes: u64,
    /// The largest lateness of a message against its recorded time, ms.
    pub max_late_ms: f64,
    /// Whether the recording was complete (false: read up to its last flushed chunk).
    pub complete: bool,
}

fn nanos(duration: Duration) -> u64 {
    u64::try_from(duration.as_nanos()).unwrap_or(u64::MAX)
}

/// Reads the recording and selects the messages (`select` on topics), in a blocking task.
pub async fn load_timeline(
    file: &std::path::Path,
    select: impl Fn(&str) -> bool + Send + 'static,
    from: Duration,
    to: Option<Duration>,
) -> anyhow::Result<Timeline> {
    let path = file.to_path_buf();
    let timeline = tokio::task::spawn_blocking(move || {
        let bytes = reader::read_file(&path)?;
        plan::load(&path, &bytes, select, nanos(from), to.map(nanos))
    })
    .await
    .context("the reader thread panicked")??;
    Ok(timeline)
}

/// The robot id to publish under: `--robot`, else the recorded one.
pub fn target_robot(
    robot: Option<&RobotId>,
    timeline: &Timeline,
    file: &std::path::Path,
) -> anyhow::Result<RobotId> {
    if let Some(robot) = robot {
        return Ok(robot.clone());
    }
    let recorded = timeline.robot_id.as_deref().with_context(|| {
        format!(
            "{}: no robot id in the recording's asha metadata; give one with --robot ID",
            file.display()
        )
    })?;
    RobotId::new(recorded).map_err(|error| {
        anyhow::anyhow!(
            "{}: the recorded robot id {recorded:?} is not usable ({error}); give one with --robot ID",
            file.display()
        )
    })
}

/// Refuses a target robot that answers `query/status` in teleop (or soft start) with a pilot:
/// something is driving it, and a replay must not interfere. Returns the live robot's status.
pub async fn refuse_piloted(
    watcher: &RobotWatcher,
    robot: &RobotId,
) -> anyhow::Result<Option<Status>> {
    let Some(reply) = watcher.query(Query::Status, STATUS_QUERY_TIMEOUT).await else {
        return Ok(None);
    };
    let status: Status = asha_protocol::decode(&reply).map_err(|error| {
        anyhow::anyhow!(
            "robot {} is live but its status does not decode ({error}): refusing to replay onto it",
            robot.as_str()
        )
    })?;
    if let Some(pilot) = &status.pilot
        && matches!(status.mode, RobotMode::Teleop | RobotMode::SoftStart)
    {
        anyhow::bail!(
            "robot {} is live and in teleop with pilot {pilot}: refusing to replay onto it (nothing was published; choose another id with --robot ID)",
            robot.as_str()
        );
    }
    Ok(Some(status))
}

/// Replays `options.file` until it ends (or, with `--loop`, until `shutdown`); `log` gets one
/// line when publishing starts.
pub async fn run(
    options: ReplayOptions,
    shutdown: Shutdown,
    log: &mut (impl std::io::Write + Send),
) -> anyhow::Result<ReplayReport> {
    let only = options.only.clone();
    let timeline = load_timeline(
        &options.file,
        move |topic| {
            topic.starts_with("robot/") && only.as_ref().is_none_or(|only| only.matches(topic))
        },
        options.from,
        options.to,
    )
    .await?;
    if timeline.messages.is_empty() {
        anyhow::bail!(
            "{}: no robot stream to replay in that window{}",
            options.file.display(),
            if options.only.is_some() {
                " matching --only"
            } else {
                ""
            }
        );
    }
    let robot = target_robot(options.robot.as_ref(), &timeline, &options.file)?;
    let keys = KeySpace::new(robot.clone());
    let watcher = RobotWatcher::open(&options.endpoint.settings(), &keys).await?;
    if let Some(status) = refuse_piloted(&watcher, &robot).await? {
        tracing::warn!(
            robot = robot.as_str(),
            mode = ?status.mode,
            "the target robot is live: its own streams and the replayed ones mix (use --robot ID for another id)"
        );
    }
    let mut publishers: BTreeMap<&str, StreamPublisher> = BTreeMap::new();
    for message in &timeline.messages {
        if !publishers.contains_key(&*message.topic) {
            let key = format!(
                "{}/{}/{}",
                asha_protocol::key::ROOT,
                robot.as_str(),
                message.topic
            );
            publishers.insert(&message.topic, watcher.publisher(&key).await?);
        }
    }
    let _ = writeln!(
        log,
        "asha-server: replaying {} ({} messages on {} topics, {:.1} s) as robot {} at speed {}{}",
        options.file.display(),
        timeline.messages.len(),
        publishers.len(),
        timeline.messages.last().map_or(0, |last| last
            .offset_ns
            .saturating_sub(timeline.messages[0].offset_ns)) as f64
            / 1e9,
        robot.as_str(),
        options.speed,
        if timeline.complete {
            ""
        } else {
            " (incomplete recording: read up to its last chunk)"
        }
    );
    let mut report = ReplayReport {
        file: options.file.display().to_string(),
        robot: robot.as_str().to_owned(),
        skipped_topics: timeline.skipped_topics.clone(),
        unrestorable: timeline.unrestorable.clone(),
        complete: timeline.complete,
        ..ReplayReport::default()
    };
    let pass = async {
        loop {
            play_pass(&timeline, &publishers, options.speed, &mut report).await;
            report.passes += 1;
            if !options.looped {
                break;
            }
        }
    };
    tokio::select! {
        () = pass => {}
        () = shutdown.requested() => {}
    }
    Ok(report)
}

/// One pass over the timeline, paced on the recorded offsets (scaled by `speed`).
async fn play_pass(
    timeline: &Timeline,
    publishers: &BTreeMap<&str, StreamPublisher>,
    speed: f64,
    report: &mut ReplayReport,
) {
    let Some(first) = timeline.messages.first().map(|message| message.offset_ns) else {
        return;
    };
    let start = tokio::time::Instant::now();
    for message in &timeline.messages {
        let due = start + Duration::from_secs_f64((message.offset_ns - first) as f64 / 1e9 / speed);
        tokio::time::sleep_until(due).await;
        let late = tokio::time::Instant::now().saturating_duration_since(due);
        report.max_late_ms = report.max_late_ms.max(late.as_secs_f64() * 1e3);
        if let Some(publisher) = publishers.get(&*message.topic)
            && publisher.put(message.data.clone()).is_ok()
        {
            report.published += 1;
            *report.topics.entry(message.topic.to_string()).or_default() += 1;
        }
    }
}

//! The operator station's run loop: sources in, robot out, robot streams back to the views and gloves.
//!
//! One task owns the [`Link`] and every piece of state; sources (scripted, bridge, gamepad, replay)
//! run as their own tasks and send [`OperatorSample`]s through one bounded channel; the robot's
//! samples arrive through the link's channel.
//! The loop reacts to one event at a time: a sample to publish, a robot sample, a heartbeat, a
//! haptics tick, a view tick, the end of the run.
//! A lost link shows at once; the Zenoh session reconnects by itself, and when the robot is back
//! the station sends its hello again and takes control again.

use std::time::{Duration, Instant};

use asha_protocol::codec::decode;
use asha_protocol::key::Stream;
use asha_protocol::operator_to_robot::{Calibration, Command, Role};
use asha_protocol::robot_to_operator::{FingertipPressure, GraspDetections, Status};
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;

use crate::bridge::schema::{OperatorSample, stream_name};
use crate::bridge::{Bridge, BridgeError};
use crate::clock::{ClockEstimator, EchoTimes};
use crate::config::{OperatorConfig, SourceKind, Sources};
use crate::haptics::HapticFrame;
use crate::link::monitor::{LinkMonitor, LinkState};
use crate::link::{Link, LinkError, LinkOptions, RobotInput, now_us};
use crate::rate::RateMeter;
use crate::replay::{Replay, ReplayError};
use crate::script::Script;
use crate::tui::{self, StationView};

/// Capacity of the source channel.
pub const SOURCE_CAPACITY: usize = 4096;
/// How often a pilot that does not hold control asks again.
pub const CONTROL_RETRY: Duration = Duration::from_secs(2);

/// Why the station stopped with an error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StationError {
    /// Connecting to the robot failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The bridge could not start.
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    /// The replay file is bad.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// The saved calibration could not be read.
    #[error("cannot use calibration file {path}: {reason}")]
    Calibration {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        reason: String,
    },
    /// A source is not available in this build.
    #[error("{0}")]
    Unavailable(String),
}

/// How the run ends and what it shows.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Stop after this long (otherwise when `shutdown` is cancelled, or on `q`).
    pub duration: Option<Duration>,
    /// The process's shutdown: the binary cancels it on Ctrl-C or SIGTERM
    /// ([`cancel_on_signals`]); the robot's demo hands in its own.
    pub shutdown: CancellationToken,
    /// Write the run's video numbers (latency, decode time, counters) here as JSON at the end.
    pub media_report: Option<std::path::PathBuf>,
}

/// What happened during a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSummary {
    /// Samples published per stream name.
    pub published: Vec<(&'static str, u64)>,
    /// Samples that failed to publish.
    pub publish_errors: u64,
    /// Statuses received.
    pub statuses: u64,
    /// Pressure samples received.
    pub pressures: u64,
    /// Robot samples that failed to decode.
    pub undecodable: u64,
    /// Times the link was lost.
    pub losses: u64,
    /// Times the station rejoined after a loss.
    pub rejoins: u64,
    /// Bridge datagrams accepted and rejected.
    pub bridge: Option<(u64, u64)>,
    /// Latest round-trip time, ms.
    pub rtt_ms: Option<f64>,
    /// Haptic datagrams sent.
    pub haptics_sent: u64,
    /// Audio at the end: packets sent, robot-audio buffer and loss.
    pub audio: Option<String>,
}

/// The software string sent in the hello.
pub fn software() -> String {
    format!("asha-operator {}", env!("CARGO_PKG_VERSION"))
}

fn link_options(config: &OperatorConfig) -> LinkOptions {
    LinkOptions {
        robot: config.robot.clone(),
        client: config.client.clone(),
        role: config.role,
        zenoh: config.zenoh.clone(),
        timing: config.link,
        software: software(),
    }
}

fn wants(sources: &Sources, kind: SourceKind, stream: Stream) -> bool {
    sources
        .entries()
        .iter()
        .any(|(name, source)| *source == kind && *name == stream_name(stream))
}

/// Spawns one task per scripted stream, each at the protocol's nominal rate.
fn spawn_scripted(
    script: Script,
    sources: &Sources,
    start: Instant,
    tx: &mpsc::Sender<OperatorSample>,
) -> Vec<tokio::task::JoinHandle<()>> {
    let mut tasks = Vec::new();
    for stream in [
        Stream::Trackers,
        Stream::Hmd,
        Stream::Gloves,
        Stream::Pedals,
        Stream::Face,
    ] {
        if !wants(sources, SourceKind::Scripted, stream) {
            continue;
        }
        let period = Duration::from_secs_f64(1.0 / asha_protocol::qos::qos(stream).rate_hz);
        let tx = tx.clone();
        tasks.push(tokio::spawn(async move {
            let mut interval = tokio::time::interval(period);
            interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            loop {
                interval.tick().await;
                let t_s = start.elapsed().as_secs_f64();
                let header = asha_protocol::Header::new(0, now_us());
                let sample = match stream {
                    Stream::Trackers => OperatorSample::Trackers(script.trackers_at(t_s, header)),
                    Stream::Hmd => OperatorSample::Hmd(script.hmd_at(t_s, header)),
                    Stream::Gloves => OperatorSample::Gloves(script.gloves_at(t_s, header)),
                    Stream::Pedals => OperatorSample::Pedals(script.pedals_at(t_s, header)),
                    _ => OperatorSample::Face(script.face_at(t_s, header)),
                };
                if tx.send(sample).await.is_err() {
                    return;
                }
            }
        }));
    }
    tasks
}

/// Loads a saved calibration (the JSON the `calibrate` command writes).
pub fn load_calibration(path: &std::path::Path) -> Result<Calibration, StationError> {
    let bytes = std::fs::read(path).map_err(|error| StationError::Calibration {
        path: path.to_owned(),
        reason: error.to_string(),
    })?;
    decode(&bytes).map_err(|error| StationError::Calibration {
        path: path.to_owned(),
        reason: error.to_string(),
    })
}

/// The state the loop keeps between events.
struct State {
    start: Instant,
    monitor: LinkMonitor,
    last_state: LinkState,
    clock: ClockEstimator,
    status: Option<Status>,
    pressure: Option<(FingertipPressure, Instant)>,
    one_way_ms: Option<f64>,
    haptics: HapticFrame,
    sent: Vec<(Stream, RateMeter)>,
    received: Vec<(Stream, RateMeter)>,
    summary: RunSummary,
    refusal: Option<String>,
    last_control_attempt: Instant,
    #[cfg(feature = "media")]
    video: Vec<VideoCamera>,
    audio_line: Option<String>,
    grasp: Option<GraspDetections>,
}

/// A decoded camera and when the station last asked for its keyframe.
#[cfg(feature = "media")]
struct VideoCamera {
    receiver: crate::media::video::VideoReceiver,
    forwarder: Option<crate::media::video::forward::Forwarder>,
    last_request: Option<Instant>,
    /// The desktop window showing this camera, if any (closed on drop).
    #[cfg(feature = "window")]
    _window: Option<crate::media::video::window::VideoWindow>,
}

/// How often a camera's keyframe may be asked for.
#[cfg(feature = "media")]
const KEYFRAME_RETRY: Duration = Duration::from_millis(300);

#[cfg(feature = "media")]
async fn start_video(
    config: &OperatorConfig,
    link: &mut Link,
) -> Result<Vec<VideoCamera>, StationError> {
    use crate::media::video::{VideoReceiver, forward::Forwarder};
    let mut cameras = Vec::new();
    for (idx, camera) in config.video.cameras.iter().enumerate() {
        // The hand-off carries the first camera.
        let forwarder = match config.video.forward.filter(|_| idx == 0) {
            Some(addr) => {
                let forwarder = Forwarder::listen(addr).map_err(|error| {
                    StationError::Unavailable(format!("video hand-off on {addr}: {error}"))
                })?;
                tracing::info!(camera = %camera, listen = %forwarder.local_addr(), "video hand-off listening");
                Some(forwarder)
            }
            None => None,
        };
        // The desktop window shows the first camera.
        let display = config.video.window.filter(|_| idx == 0).map(|view| {
            (
                view,
                std::sync::Arc::new(crate::media::video::display::PictureSlot::default()),
            )
        });
        // The decoder's counters are timed from its start: the window's title reads them so.
        let start = Instant::now();
        let receiver = VideoReceiver::start_with_display(
            camera,
            forwarder.clone(),
            display.as_ref().map(|(_, slot)| slot.clone()),
        )
        .map_err(|error| StationError::Unavailable(format!("video decoder thread: {error}")))?;
        #[cfg(feature = "window")]
        let window = match display {
            Some((view, slot)) => Some(
                crate::media::video::window::VideoWindow::start(
                    camera,
                    view,
                    slot,
                    receiver.stats_handle(),
                    start,
                )
                .map_err(|error| {
                    StationError::Unavailable(format!("video window thread: {error}"))
                })?,
            ),
            None => None,
        };
        #[cfg(not(feature = "window"))]
        let _ = (display, start);
        link.subscribe_video(camera, receiver.sink()).await?;
        cameras.push(VideoCamera {
            receiver,
            forwarder,
            last_request: None,
            #[cfg(feature = "window")]
            _window: window,
        });
    }
    Ok(cameras)
}

/// Asks for the keyframes the decoders or the VR clients need (rate limited per camera).
#[cfg(feature = "media")]
async fn request_keyframes(link: &Link, state: &mut State) {
    for camera in &mut state.video {
        let wanted = camera.receiver.take_keyframe_request()
            | camera
                .forwarder
                .as_ref()
                .is_some_and(|forwarder| forwarder.take_keyframe_request());
        if !wanted
            || camera
                .last_request
                .is_some_and(|last| last.elapsed() < KEYFRAME_RETRY)
        {
            continue;
        }
        camera.last_request = Some(Instant::now());
        camera.receiver.stats().keyframe_requests += 1;
        let command = Command::RequestKeyframe {
            camera: camera.receiver.camera().to_owned(),
        };
        match tokio::time::timeout(
            Duration::from_millis(500),
            link.command(command, "request_keyframe"),
        )
        .await
        {
            Ok(Ok(())) => {}
            Ok(Err(error)) => tracing::warn!(%error, "keyframe request refused"),
            Err(_) => tracing::warn!("keyframe request: no answer within 500 ms"),
        }
    }
}

#[cfg(feature = "media")]
fn video_lines(state: &mut State) -> Vec<tui::VideoLine> {
    let now = state.start.elapsed();
    state
        .video
        .iter_mut()
        .map(|camera| {
            let mut stats = camera.receiver.stats();
            let snapshot = stats.snapshot(now);
            tui::VideoLine {
                camera: camera.receiver.camera().to_owned(),
                fps: snapshot.fps,
                decode_ms: snapshot.decode_ms.p50,
                latency_ms: (snapshot.latency_ms.count > 0)
                    .then_some((snapshot.latency_ms.p50, snapshot.latency_ms.p99)),
                bad: stats.bad_frames + stats.decode_errors,
                dropped: stats.dropped,
            }
        })
        .collect()
}

#[cfg(feature = "media")]
fn video_report(state: &State) -> serde_json::Value {
    let cameras: Vec<serde_json::Value> = state
        .video
        .iter()
        .map(|camera| {
            let stats = camera.receiver.stats();
            let spreads = stats.run_spreads();
            serde_json::json!({
                "camera": camera.receiver.camera(),
                "received": stats.received,
                "decoded": stats.decoded,
                "keyframes": stats.keyframes,
                "bad_frames": stats.bad_frames,
                "decode_errors": stats.decode_errors,
                "dropped": stats.dropped,
                "gaps": stats.gaps,
                "unstamped": stats.unstamped,
                "keyframe_requests": stats.keyframe_requests,
                "size": stats.size,
                "decode_ms": spreads.decode_ms,
                "glass_to_glass_ms": spreads.latency_ms,
                "glass_to_glass_keyframes_ms": spreads.keyframe_latency_ms,
                "warmup_excluded_s": crate::media::video::stats::RUN_WARMUP.as_secs_f64(),
            })
        })
        .collect();
    serde_json::json!({ "cameras": cameras })
}

impl State {
    fn now(&self) -> Duration {
        self.start.elapsed()
    }

    fn meter(meters: &mut [(Stream, RateMeter)], stream: Stream) -> Option<&mut RateMeter> {
        meters
            .iter_mut()
            .find(|(candidate, _)| *candidate == stream)
            .map(|(_, meter)| meter)
    }

    fn in_control(&self, client: &str) -> bool {
        self.status
            .as_ref()
            .and_then(|status| status.pilot.as_deref())
            == Some(client)
    }

    fn view(&mut self, config: &OperatorConfig, bridge: Option<&Bridge>) -> StationView {
        #[cfg(feature = "media")]
        let video = video_lines(self);
        #[cfg(not(feature = "media"))]
        let video = Vec::new();
        let now = self.now();
        let link = self.monitor.state(now);
        let estimate = self.clock.estimate();
        let status = self.status.as_ref();
        StationView {
            robot: config.robot.as_str().to_owned(),
            link,
            mode: status.map(|status| {
                serde_json::to_value(status.mode)
                    .ok()
                    .and_then(|mode| mode.as_str().map(str::to_owned))
                    .unwrap_or_else(|| format!("{:?}", status.mode))
            }),
            pilot: status.and_then(|status| status.pilot.clone()),
            in_control: self.in_control(config.client.as_str()),
            refusal: self.refusal.clone(),
            faults: status
                .map(|status| {
                    status
                        .faults
                        .iter()
                        .map(|fault| format!("{}: {}", fault.code, fault.message))
                        .collect()
                })
                .unwrap_or_default(),
            sent_hz: self
                .sent
                .iter_mut()
                .map(|(stream, meter)| (stream_name(*stream), meter.rate_hz(now)))
                .collect(),
            received_hz: self
                .received
                .iter_mut()
                .map(|(stream, meter)| (stream_name(*stream), meter.rate_hz(now)))
                .collect(),
            rtt_ms: estimate.map(|estimate| estimate.rtt_us / 1000.0),
            offset_ms: estimate.map(|estimate| estimate.offset_us / 1000.0),
            one_way_ms: self.one_way_ms,
            haptics: self.haptics,
            pressure_g: self.pressure.as_ref().filter(|_| self.haptics.fresh).map(
                |(pressure, _)| {
                    [pressure.left, pressure.right].map(|hand| hand.map(|pad| pad.grams))
                },
            ),
            bridge: bridge.map(|bridge| {
                let counters = bridge.counters();
                (counters.total_accepted(), counters.total_rejected())
            }),
            losses: self.summary.losses,
            log: tui::recent_log(4),
            video,
            audio: audio_line(
                self.audio_line.as_deref(),
                status.and_then(|status| status.audio.as_ref()),
            ),
            grasp: self.grasp.as_ref().map(tui::grasp_line),
        }
    }
}

/// The TUI's audio line: the station's own counters, then what the robot's status says of the
/// pilot's audio (received, lost, concealed, late or dropped, refused, its buffer).
fn audio_line(
    station: Option<&str>,
    robot: Option<&asha_protocol::robot_to_operator::AudioStatus>,
) -> Option<String> {
    let robot = robot.map(|audio| {
        format!(
            "robot hears {} lost {} concealed {} late {} dropped {} bad {} buffer {}",
            audio.received,
            audio.lost,
            audio.concealed,
            audio.late,
            audio.dropped,
            audio.rejected + audio.decode_errors,
            audio.buffer_depth
        )
    });
    match (station, robot) {
        (Some(station), Some(robot)) => Some(format!("{station}; {robot}")),
        (Some(station), None) => Some(station.to_owned()),
        (None, robot) => robot,
    }
}

/// Connects to the robot and runs until the duration ends, Ctrl-C, SIGTERM or `q`.
/// An observer watches only: every source is off whatever the config says.
pub async fn run(
    mut config: OperatorConfig,
    options: RunOptions,
) -> Result<RunSummary, StationError> {
    if config.role == Role::Observer {
        config.sources = Sources::all(SourceKind::Off);
    }
    let calibration = match &config.calibration.file {
        Some(path) => Some(load_calibration(path)?),
        None => None,
    };
    let replay = match (&config.replay, config.sources.uses(SourceKind::Replay)) {
        (Some(settings), true) => Some(Replay::load(&settings.file, config.bridge.frame)?),
        _ => None,
    };
    if config.sources.uses(SourceKind::Gamepad) && !cfg!(feature = "gamepad") {
        return Err(StationError::Unavailable(
            "this build has no gamepad support (build with the `gamepad` feature)".into(),
        ));
    }

    // The bridge listens before the robot hears of this station, so no datagram sent after the
    // hello can reach a port that is not bound yet.
    let (tx, mut samples) = mpsc::channel(SOURCE_CAPACITY);
    let bridge = if config.sources.uses(SourceKind::Bridge) || config.bridge.haptics_to.is_some() {
        Some(Bridge::start(&config.bridge, config.sources, tx.clone()).await?)
    } else {
        None
    };
    let mut link = Link::connect(link_options(&config)).await?;
    tracing::info!(
        robot = config.robot.as_str(),
        client = config.client.as_str(),
        "connected"
    );
    if let Some(calibration) = &calibration {
        send_calibration(&mut link, calibration).await?;
    }
    #[cfg(feature = "media")]
    let video = start_video(&config, &mut link).await?;
    #[cfg(feature = "media")]
    let mut audio = crate::media::audio::station::StationAudio::start(
        &link,
        &config.audio_in,
        &config.audio_out,
        config.audio,
    )
    .await
    .map_err(|error| StationError::Unavailable(error.to_string()))?;
    #[cfg(not(feature = "media"))]
    if config.audio_in != "none" || config.audio_out != "none" {
        return Err(StationError::Unavailable(
            "this build has no audio support (build with the `media` feature)".into(),
        ));
    }
    let mut robot_rx = link.take_input().ok_or_else(|| {
        StationError::Unavailable("the link's input channel was already taken".into())
    })?;

    let start = Instant::now();
    let mut tasks = spawn_scripted(
        Script::new(config.script).with_elbows(config.script_elbows),
        &config.sources,
        start,
        &tx,
    );
    if let Some(replay) = replay {
        let sources = config.sources;
        let repeat = config.replay.as_ref().is_some_and(|replay| replay.repeat);
        let tx = tx.clone();
        tasks.push(tokio::spawn(async move {
            replay
                .play(
                    repeat,
                    move |stream| wants(&sources, SourceKind::Replay, stream),
                    tx,
                )
                .await;
        }));
    }
    #[cfg(feature = "gamepad")]
    let _gamepad = if config.sources.pedals == SourceKind::Gamepad {
        Some(crate::gamepad::spawn(config.gamepad.clone(), tx.clone()))
    } else {
        None
    };
    drop(tx);

    let operator_streams = [
        Stream::Trackers,
        Stream::Hmd,
        Stream::Gloves,
        Stream::Pedals,
        Stream::Face,
    ];
    let mut state = State {
        start,
        monitor: LinkMonitor::new(config.link.lost_after),
        last_state: LinkState::Connecting,
        clock: ClockEstimator::new(),
        status: None,
        pressure: None,
        one_way_ms: None,
        haptics: HapticFrame::OFF,
        sent: operator_streams
            .iter()
            .filter(|stream| !wants(&config.sources, SourceKind::Off, **stream))
            .map(|stream| (*stream, RateMeter::default()))
            .collect(),
        received: [Stream::Status, Stream::Pressure, Stream::Grasp]
            .map(|stream| (stream, RateMeter::default()))
            .to_vec(),
        summary: RunSummary::default(),
        refusal: None,
        last_control_attempt: Instant::now(),
        #[cfg(feature = "media")]
        video,
        audio_line: None,
        grasp: None,
    };
    // The handshake saw the token and a status: the link is up from the start.
    state.monitor.server_alive(true);
    state.monitor.status(state.now());

    let mut terminal = if config.tui {
        match tui::Terminal::start() {
            Ok(terminal) => Some(terminal),
            Err(error) => {
                tracing::warn!(%error, "no terminal for the live view; printing summaries");
                None
            }
        }
    } else {
        None
    };
    let mut heartbeat = tokio::time::interval(config.link.heartbeat_period);
    let mut haptics_tick =
        tokio::time::interval(Duration::from_secs_f64(1.0 / config.haptics_rate_hz));
    let view_period = if terminal.is_some() {
        Duration::from_millis(100)
    } else {
        Duration::from_secs(1)
    };
    let mut view_tick =
        tokio::time::interval_at(tokio::time::Instant::now() + view_period, view_period);
    let mut link_tick = tokio::time::interval(Duration::from_millis(20));
    let end = async {
        match options.duration {
            Some(duration) => tokio::time::sleep(duration).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(end);
    let shutdown = options.shutdown.clone();
    let shutdown = shutdown.cancelled();
    tokio::pin!(shutdown);

    loop {
        tokio::select! {
            _ = &mut end => break,
            _ = &mut shutdown => break,
            Some(mut sample) = samples.recv() => {
                let stream = sample.stream();
                sample.header_mut().seq = link.next_seq(stream);
                let result = match &sample {
                    OperatorSample::Trackers(frame) => link.publish(frame).await,
                    OperatorSample::Hmd(frame) => link.publish(frame).await,
                    OperatorSample::Gloves(frame) => link.publish(frame).await,
                    OperatorSample::Pedals(frame) => link.publish(frame).await,
                    OperatorSample::Face(frame) => link.publish(frame).await,
                };
                match result {
                    Ok(()) => {
                        let now = state.now();
                        if let Some(meter) = State::meter(&mut state.sent, stream) {
                            meter.record(now);
                        }
                    }
                    Err(error) => {
                        state.summary.publish_errors += 1;
                        if state.summary.publish_errors.is_power_of_two() {
                            tracing::warn!(%error, "publish failed");
                        }
                    }
                }
            }
            Some(input) = robot_rx.recv() => handle_robot(&mut state, &config, input),
            _ = heartbeat.tick() => {
                if let Err(error) = link.heartbeat().await {
                    tracing::warn!(%error, "heartbeat failed");
                }
            }
            _ = haptics_tick.tick() => {
                let (pressure, age_ms) = match &state.pressure {
                    Some((pressure, at)) => (Some(pressure), at.elapsed().as_secs_f64() * 1000.0),
                    None => (None, f64::INFINITY),
                };
                state.haptics = config.haptics.map(pressure, age_ms);
                if let Some(bridge) = &bridge
                    && bridge.send_haptics(&state.haptics).await
                {
                    state.summary.haptics_sent += 1;
                }
            }
            _ = link_tick.tick() => {
                let link_state = state.monitor.state(state.now());
                if link_state != state.last_state {
                    if link_state.is_up() {
                        if state.last_state != LinkState::Connecting {
                            tracing::warn!("link to robot {} recovered; rejoining", config.robot.as_str());
                            state.summary.rejoins += 1;
                            rejoin(&mut link, &mut state, calibration.as_ref()).await;
                        }
                    } else if state.last_state.is_up() {
                        tracing::warn!("link to robot {} lost: {}", config.robot.as_str(), link_state.label());
                        state.summary.losses += 1;
                        state.pressure = None;
                        state.status = None;
                    }
                    state.last_state = link_state;
                }
                if link_state.is_up()
                    && config.role == Role::Pilot
                    && state.status.is_some()
                    && !state.in_control(config.client.as_str())
                    && state.last_control_attempt.elapsed() >= CONTROL_RETRY
                {
                    state.last_control_attempt = Instant::now();
                    take_control(&link, &mut state).await;
                }
                #[cfg(feature = "media")]
                if link_state.is_up() {
                    request_keyframes(&link, &mut state).await;
                }
            }
            _ = view_tick.tick() => {
                #[cfg(feature = "media")]
                {
                    state.audio_line = audio.as_ref().map(|audio| audio.line());
                }
                let view = state.view(&config, bridge.as_ref());
                match terminal.as_mut() {
                    Some(terminal) => {
                        if terminal.draw(&view).is_err() || terminal.quit_requested() {
                            break;
                        }
                    }
                    None => tui::print_summary(&view),
                }
            }
        }
    }
    drop(terminal);

    if config.role == Role::Pilot && state.in_control(config.client.as_str()) {
        let release = link.command(Command::ReleaseControl, "release_control");
        if let Ok(Err(error)) = tokio::time::timeout(Duration::from_millis(500), release).await {
            tracing::warn!(%error, "release control failed");
        }
    }
    for task in tasks {
        task.abort();
    }
    #[cfg(feature = "media")]
    if let Some(audio) = audio.as_mut() {
        audio.stop();
        tracing::info!("audio: {}", audio.line());
        state.summary.audio = Some(audio.line());
    }
    let now = state.now();
    state.summary.published = state
        .sent
        .iter_mut()
        .map(|(stream, meter)| {
            let _ = meter.rate_hz(now);
            (stream_name(*stream), meter.total())
        })
        .collect();
    state.summary.bridge = bridge.as_ref().map(|bridge| {
        let counters = bridge.counters();
        (counters.total_accepted(), counters.total_rejected())
    });
    if let Some(bridge) = &bridge {
        bridge.stop();
    }
    state.summary.rtt_ms = state
        .clock
        .estimate()
        .map(|estimate| estimate.rtt_us / 1000.0);
    #[cfg(feature = "media")]
    if let Some(path) = &options.media_report {
        let report = video_report(&state);
        if let Err(error) = std::fs::write(path, report.to_string()) {
            tracing::warn!(%error, path = %path.display(), "cannot write the media report");
        }
    }
    link.close().await;
    Ok(state.summary)
}

async fn send_calibration(link: &mut Link, calibration: &Calibration) -> Result<(), LinkError> {
    let mut calibration = calibration.clone();
    calibration.header = link.next_header(Stream::Calibration);
    calibration.client_id = link.client().as_str().to_owned();
    link.publish(&calibration).await
}

async fn take_control(link: &Link, state: &mut State) {
    match link.command(Command::TakeControl, "take_control").await {
        Ok(()) => state.refusal = None,
        Err(LinkError::Refused { code, reason, .. }) => {
            if state.refusal.is_none() {
                tracing::warn!(code, reason, "robot refused control");
            }
            state.refusal = Some(format!("{reason} ({code})"));
        }
        Err(error) => tracing::warn!(%error, "take control failed"),
    }
}

async fn rejoin(link: &mut Link, state: &mut State, calibration: Option<&Calibration>) {
    state.last_control_attempt = Instant::now();
    match link.rejoin().await {
        Ok(()) => state.refusal = None,
        Err(LinkError::Refused { code, reason, .. }) => {
            tracing::warn!(
                code,
                reason,
                "robot refused control after the link came back"
            );
            state.refusal = Some(format!("{reason} ({code})"));
        }
        Err(error) => tracing::warn!(%error, "rejoin failed"),
    }
    if let Some(calibration) = calibration
        && let Err(error) = send_calibration(link, calibration).await
    {
        tracing::warn!(%error, "calibration resend failed");
    }
}

fn handle_robot(state: &mut State, config: &OperatorConfig, input: RobotInput) {
    let now = state.now();
    match input {
        RobotInput::Status(status, rx_us) => {
            state.monitor.status(now);
            state.summary.statuses += 1;
            if let Some(meter) = State::meter(&mut state.received, Stream::Status) {
                meter.record(now);
            }
            if let Some(echo) = status
                .echoes
                .iter()
                .find(|echo| echo.client_id == config.client.as_str())
            {
                state.clock.add(
                    echo.client_seq,
                    EchoTimes {
                        client_tx_us: echo.client_stamp_us,
                        robot_rx_us: echo.robot_rx_us,
                        robot_tx_us: status.header.stamp_us,
                        client_rx_us: rx_us,
                    },
                );
            }
            state.status = Some(*status);
        }
        RobotInput::Pressure(pressure, rx_us) => {
            state.summary.pressures += 1;
            if let Some(meter) = State::meter(&mut state.received, Stream::Pressure) {
                meter.record(now);
            }
            state.one_way_ms = state
                .clock
                .one_way_us(pressure.header.stamp_us, rx_us)
                .map(|latency| latency / 1000.0);
            state.pressure = Some((pressure, Instant::now()));
        }
        RobotInput::Grasp(grasp, _) => {
            if let Some(meter) = State::meter(&mut state.received, Stream::Grasp) {
                meter.record(now);
            }
            state.grasp = Some(*grasp);
        }
        RobotInput::ServerAlive(alive) => state.monitor.server_alive(alive),
        RobotInput::Undecodable { stream, reason } => {
            state.summary.undecodable += 1;
            if state.summary.undecodable.is_power_of_two() {
                tracing::warn!(%stream, reason, "undecodable robot sample");
            }
        }
        RobotInput::Event(event, _) => {
            tracing::info!(level = ?event.level, source = event.source, "robot: {}", event.message);
        }
        _ => {}
    }
}

/// Cancels `shutdown` on Ctrl-C or SIGTERM (spawned on the current runtime): the one place the
/// station listens for signals.
pub fn cancel_on_signals(shutdown: CancellationToken) {
    tokio::spawn(async move {
        tokio::select! {
            () = shutdown_signal() => shutdown.cancel(),
            () = shutdown.cancelled() => {}
        }
    });
}

/// Resolves on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut terminate) => {
                tokio::select! {
                    _ = ctrl_c => {}
                    _ = terminate.recv() => {}
                }
            }
            Err(_) => {
                let _ = ctrl_c.await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = ctrl_c.await;
    }
}

/// Options of the guided calibration.
#[derive(Debug, Clone)]
pub struct CalibrateOptions {
    /// Where the calibration JSON is written.
    pub out: std::path::PathBuf,
    /// Whether to send it to the robot after saving.
    pub send: bool,
}

fn say(text: &str) {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    let _ = writeln!(stdout, "{text}");
    let _ = stdout.flush();
}

/// Collects tracker frames from `samples` for `duration`.
async fn capture(
    samples: &mut mpsc::Receiver<OperatorSample>,
    duration: Duration,
) -> Vec<asha_protocol::operator_to_robot::TrackerFrame> {
    // Drop what arrived before the capture started, and let the operator settle for a moment.
    while samples.try_recv().is_ok() {}
    let start = tokio::time::Instant::now();
    let settle = (duration / 4).min(Duration::from_millis(300));
    let mut frames = Vec::new();
    let deadline = start + duration;
    while let Ok(Some(sample)) = tokio::time::timeout_at(deadline, samples.recv()).await {
        if let OperatorSample::Trackers(frame) = sample
            && start.elapsed() >= settle
        {
            frames.push(frame);
        }
    }
    frames
}

/// The scripted operator holding whichever pose `pose` names, at the trackers' nominal rate.
fn spawn_scripted_calibration(
    tracker_thickness_m: f64,
    pose: tokio::sync::watch::Receiver<crate::calibration::CapturePose>,
    tx: mpsc::Sender<OperatorSample>,
) {
    let period = Duration::from_secs_f64(1.0 / asha_protocol::qos::qos(Stream::Trackers).rate_hz);
    tokio::spawn(async move {
        let mut interval = tokio::time::interval(period);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        for index in 0u64.. {
            interval.tick().await;
            let header = asha_protocol::Header::new(index, now_us());
            let frame = crate::script::calibration_trackers(
                *pose.borrow(),
                tracker_thickness_m,
                index,
                header,
            );
            if tx.send(OperatorSample::Trackers(frame)).await.is_err() {
                return;
            }
        }
    });
}

/// The guided neutral/T-pose capture: prompts on standard output, captures the trackers from the
/// bridge, a replay or the scripted operator (per `sources.trackers`), computes the calibration,
/// saves it and, if asked, sends it to the robot.
pub async fn calibrate(
    config: OperatorConfig,
    options: CalibrateOptions,
) -> Result<Calibration, CalibrateError> {
    let (tx, mut samples) = mpsc::channel(SOURCE_CAPACITY);
    let (pose_tx, pose_rx) = tokio::sync::watch::channel(crate::calibration::CapturePose::Neutral);
    let _bridge = match config.sources.trackers {
        SourceKind::Scripted => {
            say("calibration: trackers from the scripted operator (no one needs to move)");
            spawn_scripted_calibration(config.calibration.tracker_thickness_m, pose_rx, tx.clone());
            None
        }
        SourceKind::Bridge => {
            Some(Bridge::start(&config.bridge, config.sources, tx.clone()).await?)
        }
        SourceKind::Replay => {
            let settings = config.replay.as_ref().ok_or(CalibrateError::NoTrackers)?;
            let replay = Replay::load(&settings.file, config.bridge.frame)?;
            let tx = tx.clone();
            tokio::spawn(async move {
                replay
                    .play(true, |stream| stream == Stream::Trackers, tx)
                    .await;
            });
            None
        }
        _ => return Err(CalibrateError::NoTrackers),
    };
    drop(tx);
    let mut captures = Vec::new();
    for (pose, instruction) in [
        (
            crate::calibration::CapturePose::Neutral,
            "stand upright facing forward, arms hanging straight down, palms against the thighs",
        ),
        (
            crate::calibration::CapturePose::TPose,
            "arms straight out to the sides at shoulder height, palms down",
        ),
    ] {
        let _ = pose_tx.send(pose);
        say(&format!("calibration: {pose}: {instruction}"));
        let mut remaining = config.calibration.countdown.as_secs_f64().ceil() as u64;
        while remaining > 0 {
            say(&format!("calibration: {remaining}"));
            tokio::time::sleep(Duration::from_secs(1).min(config.calibration.countdown)).await;
            remaining -= 1;
        }
        say(&format!("calibration: capturing {pose}; hold still"));
        let frames = capture(&mut samples, config.calibration.capture).await;
        say(&format!(
            "calibration: captured {} tracker frames",
            frames.len()
        ));
        captures.push(frames);
    }
    let header = asha_protocol::Header::new(0, now_us());
    let calibration = crate::calibration::compute(
        &captures[0],
        &captures[1],
        config.calibration.tracker_thickness_m,
        header,
        config.client.as_str(),
    )?;
    let bytes = asha_protocol::encode(&calibration).map_err(LinkError::from)?;
    std::fs::write(&options.out, bytes).map_err(|source| CalibrateError::Write {
        path: options.out.clone(),
        source,
    })?;
    say(&format!(
        "calibration: arms {:.3} m (left) {:.3} m (right); saved to {}",
        calibration.left_arm_length_m,
        calibration.right_arm_length_m,
        options.out.display()
    ));
    if options.send {
        let mut options = link_options(&config);
        options.role = Role::Observer;
        let mut link = Link::connect(options).await?;
        send_calibration(&mut link, &calibration).await?;
        link.close().await;
        say(&format!(
            "calibration: sent to robot {}",
            config.robot.as_str()
        ));
    }
    Ok(calibration)
}

/// Why the guided calibration failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrateError {
    /// Trackers come from neither the bridge, a replay nor the script.
    #[error("calibration needs trackers: use --source bridge (or replay, or scripted)")]
    NoTrackers,
    /// The bridge could not start.
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    /// The replay could not be loaded.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// The captures do not give a calibration.
    #[error(transparent)]
    Compute(#[from] crate::calibration::CalibrationError),
    /// The file could not be written.
    #[error("cannot write calibration file {path}: {source}")]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Sending to the robot failed (the file is saved).
    #[error("calibration saved but not sent: {0}")]
    Link(#[from] LinkError),
}

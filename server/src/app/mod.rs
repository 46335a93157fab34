//! The robot server process: brings up transport, devices, the control thread and telemetry,
//! and tears them down in the safe order on shutdown.
//!
//! Shutdown comes from one future (Ctrl-C, SIGTERM, or the caller's own) and fans out: the
//! control thread stops the devices (torque off) before the transport closes.
//! [`demo`] assembles the same server on emulated devices with a scripted operator station.

pub mod demo;
pub mod shutdown;

use std::sync::Arc;
use std::sync::mpsc::sync_channel;

use anyhow::Context as _;
use arc_swap::ArcSwap;
use asha_protocol::{KeySpace, VERSION};

use self::shutdown::Shutdown;
use crate::clock::{Clock, SystemClock};
use crate::config::robot::{BaseDriverKind, RobotConfig};
use crate::control::law::{BaseMapping, LawConfig};
use crate::control::runner::{ControlCounters, ControlParts, Controller};
use crate::dashboard::{self, DashboardParts, DashboardServer};
use crate::devices::base::{BaseDriver, SimBase, SimBaseConfig};
use crate::devices::open::{Emulation, open_devices};
use crate::devices::robot::{RobotDevices, StopReport};
use crate::media::Media;
use crate::sim::clock::RealClock;
use crate::telemetry::{self, EventSender, Latest, TelemetryParts};
use crate::transport::inputs::InputHub;
use crate::transport::{QueryReplies, Transport};

/// Frames in flight between the control thread and the publisher: 320 ms of steps at 200 Hz,
/// so a publisher stalled by a loaded machine or by Zenoh (a new subscriber joining) catches up
/// instead of dropping frames; frames are allocated only when the queue fills that far.
const TELEMETRY_QUEUE: usize = 64;

/// A running robot server.
pub struct RobotServer {
    /// The input hub (tests and the demo inspect it).
    pub hub: Arc<InputHub>,
    /// The transport (kept open while the server runs).
    pub transport: Transport,
    /// The emulators and simulated world of an emulated robot (none on real hardware).
    pub emulation: Option<Emulation>,
    /// The cameras.
    pub media: Media,
    /// The web dashboard (none without `[dashboard]`).
    pub dashboard: Option<DashboardServer>,
    /// The dashboard's subscriptions (previews, grasps).
    _previews: Option<[zenoh::pubsub::Subscriber<()>; 2]>,
    replies: Arc<QueryReplies>,
    shutdown: Shutdown,
    control: Option<std::thread::JoinHandle<Vec<StopReport>>>,
    publisher: Option<std::thread::JoinHandle<()>>,
    #[cfg(feature = "media")]
    audio: Option<crate::media::audio::robot::RobotAudio>,
    /// The live Foxglove view (`[foxglove]`).
    #[cfg(feature = "foxglove")]
    pub foxglove: Option<crate::foxglove::SessionLiveView>,
    #[cfg(feature = "record")]
    recorder: Option<OnboardRecording>,
    /// Live grasp detection (`[grasp]`).
    #[cfg(feature = "grasp")]
    pub grasp: Option<crate::grasp::runtime::GraspWorker>,
}

/// The robot's session recorder and the subscription that feeds it.
#[cfg(feature = "record")]
struct OnboardRecording {
    recorder: Arc<crate::record::onboard::OnboardRecorder>,
    _subscriber: crate::transport::RobotStreams,
}

/// Registers the session recorder for `start_recording` / `stop_recording` and feeds it every
/// sample of the robot's session (a lock-free load per sample while nothing records).
#[cfg(feature = "record")]
async fn start_onboard_recorder(
    config: &RobotConfig,
    transport: &Transport,
    keys: &KeySpace,
    hub: &InputHub,
    config_reply: &[u8],
) -> anyhow::Result<OnboardRecording> {
    let recorder = Arc::new(crate::record::onboard::OnboardRecorder::new(
        config.record.clone(),
        keys.clone(),
        config.urdf.clone(),
        config_reply.to_vec(),
    ));
    hub.recording.register(recorder.clone());
    let feed = recorder.clone();
    let subscriber =
        crate::transport::subscribe_robot_streams(&transport.session, keys, move |key, payload| {
            feed.offer(key, payload)
        })
        .await?;
    Ok(OnboardRecording {
        recorder,
        _subscriber: subscriber,
    })
}

/// The pedal mapping as the law applies it (docs/safety.md §6): per axis `[left, middle,
/// right]`, its deadband and the velocity one unit of deflection adds.
fn base_json(base: &BaseMapping) -> serde_json::Value {
    let axes: Vec<serde_json::Value> = base
        .axes
        .iter()
        .enumerate()
        .map(|(axis, mapping)| {
            serde_json::json!({
                "axis": axis,
                "deadband": mapping.deadband,
                "linear_m_s": mapping.linear_m_s,
                "angular_rad_s": mapping.angular_rad_s,
            })
        })
        .collect();
    serde_json::json!({
        "pedal_axes": axes,
        "max_linear_m_s": base.max_linear_m_s,
        "max_angular_rad_s": base.max_angular_rad_s,
        "max_linear_acc_m_s2": base.max_linear_acc_m_s2,
        "max_angular_acc_rad_s2": base.max_angular_acc_rad_s2,
        "require_deadman": base.require_deadman,
    })
}

fn config_json(config: &RobotConfig, law: &LawConfig) -> Vec<u8> {
    let joints: Vec<serde_json::Value> = law
        .joints()
        .iter()
        .map(|joint| {
            serde_json::json!({
                "name": joint.name,
                "group": format!("{:?}", joint.group),
                "lower_rad": joint.lower_rad,
                "upper_rad": joint.upper_rad,
                "max_velocity_rad_s": joint.max_velocity_rad_s,
                "max_acceleration_rad_s2": joint.max_acceleration_rad_s2,
                "rest_rad": joint.rest_rad,
            })
        })
        .collect();
    let watchdog = &config.law.watchdogs[0];
    let value = serde_json::json!({
        "robot_id": config.robot_id.as_str(),
        "server_version": env!("CARGO_PKG_VERSION"),
        "protocol_version": { "major": VERSION.major, "minor": VERSION.minor },
        "control_rate_hz": config.control.rate_hz,
        "telemetry": {
            "joint_state_hz": config.telemetry.joint_state_hz,
            "pressure_hz": config.telemetry.pressure_hz,
            "ik_hz": config.telemetry.ik_hz,
            "base_hz": config.telemetry.base_hz,
            "base_command_hz": config.telemetry.base_command_hz,
            "status_hz": config.telemetry.status_hz,
        },
        "safety": {
            "hold_after_ms": watchdog.hold_after_us as f64 / 1000.0,
            "park_after_ms": watchdog.park_after_us as f64 / 1000.0,
            "soft_start_ms": config.law.soft_start.duration_us as f64 / 1000.0,
        },
        "base_driver": config.base.driver,
        "base": base_json(&config.law.base),
        "joints": joints,
    });
    serde_json::to_vec(&value).unwrap_or_default()
}

/// Opens the configured devices (real ports, or emulators per hardware.toml) and starts their
/// worker threads, mapped to the law's joints.
pub fn open_robot_devices(
    config: &RobotConfig,
    law: &LawConfig,
    clock: Arc<dyn Clock>,
) -> anyhow::Result<RobotDevices> {
    let joint_names: Vec<String> = law
        .joints()
        .iter()
        .map(|joint| joint.name.clone())
        .collect();
    let opened = open_devices(&config.hardware, Arc::new(RealClock::new()))
        .context("opening the robot's devices")?;
    RobotDevices::start(
        &config.hardware,
        &joint_names,
        config.hands.pad_calibration(),
        opened,
        clock,
    )
    .context("starting the robot's devices")
}

/// The configuration for `GET /api/config`: the queryable's, plus the Zenoh and dashboard
/// settings with every secret (passwords, token hashes) redacted.
fn redacted_config(config: &RobotConfig, config_json: &[u8]) -> serde_json::Value {
    let mut value: serde_json::Value =
        serde_json::from_slice(config_json).unwrap_or_else(|_| serde_json::json!({}));
    if let Some(object) = value.as_object_mut() {
        let zenoh = &config.zenoh;
        object.insert(
            "zenoh".to_owned(),
            serde_json::json!({
                "mode": zenoh.mode.as_str(),
                "listen": zenoh.listen,
                "connect": zenoh.connect,
                "credentials": zenoh.credentials.as_ref().map(|_| "<redacted>"),
            }),
        );
        if let Some(settings) = &config.dashboard {
            let tokens = |role| format!("<{} redacted>", settings.count(role));
            object.insert(
                "dashboard".to_owned(),
                serde_json::json!({
                    "listen": settings.listen.to_string(),
                    "rate_hz": settings.rate_hz,
                    "client_queue": settings.client_queue,
                    "max_body_bytes": settings.max_body_bytes,
                    "max_failed_logins": settings.max_failed_logins,
                    "lockout_window_s": settings.lockout_window_s,
                    "viewer_tokens": tokens(dashboard::Role::Viewer),
                    "supervisor_tokens": tokens(dashboard::Role::Supervisor),
                }),
            );
        }
    }
    value
}

impl RobotServer {
    /// Starts everything described by `config`; the server stops when `shutdown` is
    /// requested and [`RobotServer::shutdown`] is called (which also requests it).
    pub async fn start(config: RobotConfig, shutdown: Shutdown) -> anyhow::Result<RobotServer> {
        for warning in &config.warnings {
            tracing::warn!("{warning}");
        }
        let config = Arc::new(config);
        let clock: Arc<dyn Clock> = Arc::new(SystemClock::new());
        let law_config = LawConfig::new(config.law.clone()).context("control law configuration")?;
        let hub = Arc::new(InputHub::new());
        let replies = Arc::new(QueryReplies {
            status: ArcSwap::from_pointee(Vec::new()),
            config: config_json(&config, &law_config),
        });
        let keys = KeySpace::new(config.robot_id.clone());
        let mut transport = Transport::open(
            &config.zenoh,
            keys.clone(),
            hub.clone(),
            replies.clone(),
            clock.clone(),
        )
        .await
        .context("opening the zenoh transport")?;
        let media = Media::start(&config.media, &transport.session, &keys, clock.clone()).await;
        hub.keyframes.register(Arc::new(media.handle()));
        let (latest_tx, latest_rx) = tokio::sync::watch::channel(Latest::default());
        #[cfg(feature = "grasp")]
        let latest_for_grasp = latest_rx.clone();
        let (events, external_events) = EventSender::channel();
        let redacted = redacted_config(&config, &replies.config);
        // The dashboard binds before the devices start, so a taken port stops nothing half-way.
        let (dashboard, previews) = match &config.dashboard {
            Some(settings) => {
                let parts = DashboardParts {
                    settings: settings.clone(),
                    hub: hub.clone(),
                    clock: clock.clone(),
                    latest: latest_rx,
                    events,
                    config: redacted,
                    urdf: Arc::from(config.urdf.as_str()),
                };
                let server = dashboard::start(parts, shutdown.child_token())
                    .await
                    .context("starting the dashboard")?;
                let store = server.state.previews.clone();
                let previews = crate::transport::subscribe_previews(
                    &transport.session,
                    &keys,
                    move |camera, payload| {
                        store.ingest(camera, &payload);
                    },
                )
                .await?;
                let store = server.state.grasps.clone();
                let grasps =
                    crate::transport::subscribe_grasps(&transport.session, &keys, move |payload| {
                        store.ingest(&payload);
                    })
                    .await?;
                (Some(server), Some([previews, grasps]))
            }
            None => (None, None),
        };
        #[cfg(feature = "foxglove")]
        let foxglove = match &config.foxglove {
            Some(settings) => Some(
                crate::foxglove::serve_session(settings, &transport.session, &keys, &config.urdf)
                    .await
                    .context("starting the foxglove live view")?,
            ),
            None => None,
        };
        #[cfg(not(feature = "foxglove"))]
        if config.foxglove.is_some() {
            tracing::warn!(
                "[foxglove] is enabled but this build has no `foxglove` feature: no live view"
            );
        }
        #[cfg(feature = "grasp")]
        let grasp = match &config.grasp {
            Some(settings) => crate::grasp::runtime::start(
                settings,
                &config.urdf,
                &media.handle(),
                &transport.session,
                &keys,
                latest_for_grasp,
                clock.clone(),
            )
            .await
            .context("starting grasp detection")?,
            None => None,
        };
        #[cfg(not(feature = "grasp"))]
        if config.grasp.is_some() {
            tracing::warn!(
                "[grasp] is enabled but this build has no `grasp` feature: no robot/grasp"
            );
        }
        #[cfg(feature = "media")]
        let audio = start_audio(&config, &transport, &keys, hub.clone(), clock.clone()).await?;
        #[cfg(not(feature = "media"))]
        let _ = &keys;
        #[cfg(feature = "record")]
        let recorder =
            Some(start_onboard_recorder(&config, &transport, &keys, &hub, &replies.config).await?);

        let robot = open_robot_devices(&config, &law_config, clock.clone())?;
        let emulation = robot.emulation().cloned();
        let base: Option<Box<dyn BaseDriver>> = match config.base.driver {
            BaseDriverKind::Sim => {
                let mut base = SimBase::open(SimBaseConfig {
                    track_width_m: config.base.track_width_m,
                    max_wheel_speed_m_s: config.base.max_wheel_speed_m_s,
                })
                .context("simulated base")?;
                base.start().context("starting the simulated base")?;
                Some(Box::new(base))
            }
            BaseDriverKind::External => None,
        };
        let bus_reports = {
            // The publisher asks the workers for statistics through a shared handle.
            let handle = robot.reports_handle();
            Box::new(move || handle.reports())
                as Box<dyn Fn() -> Vec<crate::devices::robot::BusReport> + Send>
        };

        let (telemetry_tx, telemetry_rx) = sync_channel(TELEMETRY_QUEUE);
        let (recycle_tx, recycle_rx) = sync_channel(TELEMETRY_QUEUE);
        let counters = Arc::new(ControlCounters::default());
        let controller = Controller::new(ControlParts {
            settings: Arc::new(config.controller_settings()),
            hub: hub.clone(),
            clock: clock.clone(),
            robot,
            base,
            telemetry: telemetry_tx,
            recycled: recycle_rx,
            shutdown: shutdown.clone(),
            counters,
        })
        .context("control thread")?;
        let control_placement = config.control.placement();
        let control = std::thread::Builder::new()
            .name("control".to_owned())
            .spawn(move || {
                crate::placement::apply_and_log("control", &control_placement);
                controller.run()
            })
            .context("spawning the control thread")?;
        let publishers = Arc::new(
            transport
                .take_publishers()
                .context("publishers already taken")?,
        );
        let status_replies = replies.clone();
        let telemetry_parts = TelemetryParts {
            config: config.clone(),
            law_config,
            hub: hub.clone(),
            clock: clock.clone(),
            publishers,
            replies,
            bus_reports,
            camera_reports: {
                let media = media.handle();
                Box::new(move || media.reports())
            },
            audio_report: audio_report(
                #[cfg(feature = "media")]
                &audio,
            ),
            latest: latest_tx,
            external_events,
        };
        let publisher = std::thread::Builder::new()
            .name("telemetry".to_owned())
            .spawn(move || telemetry::run(telemetry_parts, telemetry_rx, recycle_tx))
            .context("spawning the telemetry thread")?;
        tracing::info!(robot = config.robot_id.as_str(), listen = ?config.zenoh.listen, "robot server running");
        Ok(RobotServer {
            hub,
            transport,
            emulation,
            media,
            dashboard,
            _previews: previews,
            replies: status_replies,
            shutdown,
            control: Some(control),
            publisher: Some(publisher),
            #[cfg(feature = "media")]
            audio,
            #[cfg(feature = "foxglove")]
            foxglove,
            #[cfg(feature = "record")]
            recorder,
            #[cfg(feature = "grasp")]
            grasp,
        })
    }

    /// The latest encoded status (as served by the status queryable).
    pub fn replies_status(&self) -> Vec<u8> {
        self.replies.status.load().as_ref().clone()
    }

    /// Stops the control thread (devices left safe), then the publisher, and returns what each
    /// device confirmed (also logged, one line per bus and board).
    pub fn shutdown(mut self) -> Vec<StopReport> {
        self.stop_threads()
    }

    /// The audio threads' counters (`robot/audio` out, `operator/audio` in), when running.
    #[cfg(feature = "media")]
    pub fn audio_stats(
        &self,
    ) -> Option<(
        Arc<asha_audio::pipeline::AudioStats>,
        Arc<asha_audio::pipeline::AudioStats>,
    )> {
        self.audio
            .as_ref()
            .map(|audio| (audio.outgoing.clone(), audio.incoming.clone()))
    }

    fn stop_threads(&mut self) -> Vec<StopReport> {
        self.shutdown.cancel();
        #[cfg(feature = "foxglove")]
        if let Some(view) = self.foxglove.take() {
            tracing::info!(report = ?view.report(), "foxglove live view stopped");
        }
        #[cfg(feature = "media")]
        if let Some(mut audio) = self.audio.take() {
            audio.stop();
            tracing::info!("robot/audio: {}", audio.outgoing.summary());
            tracing::info!("operator/audio: {}", audio.incoming.summary());
        }
        let mut reports = Vec::new();
        if let Some(control) = self.control.take() {
            control.thread().unpark();
            match control.join() {
                Ok(stopped) => reports = stopped,
                Err(_) => tracing::error!(
                    "the control thread panicked; the device workers stop their devices on drop"
                ),
            }
        }
        for report in &reports {
            if report.is_safe() {
                tracing::info!("stopped {report}");
            } else {
                tracing::error!("stopped {report}");
            }
        }
        if let Some(publisher) = self.publisher.take() {
            let _ = publisher.join();
        }
        // After the devices are safe, so the park is in the file; the summary is written here.
        #[cfg(feature = "record")]
        if let Some(recording) = self.recorder.take() {
            recording.recorder.shutdown();
        }
        #[cfg(feature = "grasp")]
        if let Some(mut grasp) = self.grasp.take() {
            grasp.stop();
        }
        self.media.stop();
        reports
    }
}

impl Drop for RobotServer {
    fn drop(&mut self) {
        let _ = self.stop_threads();
    }
}

/// The status's audio counters from the running audio threads (none without audio).
#[cfg(feature = "media")]
fn audio_report(
    audio: &Option<crate::media::audio::robot::RobotAudio>,
) -> Box<dyn Fn() -> Option<asha_protocol::robot_to_operator::AudioStatus> + Send> {
    match audio {
        Some(audio) => {
            let (outgoing, incoming) = (audio.outgoing.clone(), audio.incoming.clone());
            Box::new(move || {
                Some(crate::media::audio::robot::audio_status(
                    &outgoing, &incoming,
                ))
            })
        }
        None => Box::new(|| None),
    }
}

/// Without the media feature the robot serves no audio.
#[cfg(not(feature = "media"))]
fn audio_report() -> Box<dyn Fn() -> Option<asha_protocol::robot_to_operator::AudioStatus> + Send> {
    Box::new(|| None)
}

/// Starts the audio threads when `[audio] enabled`: the robot microphone publishes on
/// `robot/audio`, and the hub hands the pilot's `operator/audio` to the playback thread.
#[cfg(feature = "media")]
async fn start_audio(
    config: &RobotConfig,
    transport: &Transport,
    keys: &KeySpace,
    hub: Arc<InputHub>,
    clock: Arc<dyn Clock>,
) -> anyhow::Result<Option<crate::media::audio::robot::RobotAudio>> {
    use asha_protocol::key::Stream;
    if !config.audio.enabled {
        return Ok(None);
    }
    let publisher = crate::transport::declare_publisher(
        &transport.session,
        keys.stream(Stream::RobotAudio),
        Stream::RobotAudio,
    )
    .await?;
    let audio = crate::media::audio::robot::RobotAudio::start(
        &config.audio,
        hub,
        clock,
        Box::new(move |bytes| {
            let _ = publisher.put(bytes);
        }),
    )?;
    tracing::info!("audio: {}", audio.description);
    Ok(Some(audio))
}

/// `asha-server run --config FILE`: runs until a shutdown signal.
pub async fn run(config: RobotConfig) -> anyhow::Result<()> {
    let shutdown = Shutdown::new();
    shutdown.cancel_on_signals();
    let server = RobotServer::start(config, shutdown.clone()).await?;
    shutdown.requested().await;
    tracing::info!("shutting down: stopping the control thread and leaving the actuators safe");
    server.shutdown();
    Ok(())
}

#[cfg(test)]
mod tests;

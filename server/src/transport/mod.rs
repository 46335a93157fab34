//! Zenoh transport: the session, the operator-stream subscribers, the robot-stream publishers,
//! liveliness tokens and the status, config and command queryables.
//!
//! This is an I/O adapter: it decodes into the [`inputs::InputHub`] and encodes what the control
//! thread produces; it makes no control decisions beyond who may command the robot.

pub mod inputs;
pub mod security;
pub mod settings;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use arc_swap::ArcSwap;
use asha_protocol::DecodeError;
use asha_protocol::codec::{RequestIdentity, peek_request};
use asha_protocol::key::{KeyKind, Query};
use asha_protocol::operator_to_robot::{Command, CommandRequest};
use asha_protocol::qos::{self, Congestion, Priority as WirePriority};
use asha_protocol::robot_to_operator::{CommandOutcome, CommandReply};
use asha_protocol::{Header, KeySpace, Stream};
use zenoh::Wait as _;
use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;

pub use self::settings::ZenohSettings;
use crate::clock::Clock;
use inputs::{ControlRefusal, InputHub};

/// Builds the Zenoh configuration from the resolved settings.
pub fn zenoh_config(settings: &ZenohSettings) -> anyhow::Result<zenoh::Config> {
    let mut config = zenoh::Config::default();
    config
        .insert_json5("mode", &json5(settings.mode.as_str()))
        .map_err(|error| anyhow::anyhow!("zenoh mode: {error}"))?;
    config
        .insert_json5("listen/endpoints", &json5(&settings.listen))
        .map_err(|error| anyhow::anyhow!("zenoh listen endpoints: {error}"))?;
    config
        .insert_json5("connect/endpoints", &json5(&settings.connect))
        .map_err(|error| anyhow::anyhow!("zenoh connect endpoints: {error}"))?;
    config
        .insert_json5(
            "scouting/multicast/enabled",
            &json5(&settings.multicast_scouting),
        )
        .map_err(|error| anyhow::anyhow!("zenoh multicast scouting: {error}"))?;
    config
        .insert_json5(
            "scouting/gossip/enabled",
            &json5(&settings.multicast_scouting),
        )
        .map_err(|error| anyhow::anyhow!("zenoh gossip scouting: {error}"))?;
    if let Some(credentials) = &settings.credentials {
        config
            .insert_json5("transport/auth/usrpwd/user", &json5(&credentials.user))
            .map_err(|error| anyhow::anyhow!("zenoh user: {error}"))?;
        config
            .insert_json5(
                "transport/auth/usrpwd/password",
                &json5(&credentials.password),
            )
            .map_err(|error| anyhow::anyhow!("zenoh password: {error}"))?;
    }
    if let Some(tls) = &settings.tls {
        let mut set = |key: &str, path: &std::path::Path| {
            config
                .insert_json5(
                    &format!("transport/link/tls/{key}"),
                    &json5(&path.to_string_lossy()),
                )
                .map_err(|error| anyhow::anyhow!("zenoh tls {key}: {error}"))
        };
        set("root_ca_certificate", &tls.root_ca_certificate)?;
        let files = [
            ("listen_certificate", &tls.listen_certificate),
            ("listen_private_key", &tls.listen_private_key),
            ("connect_certificate", &tls.connect_certificate),
            ("connect_private_key", &tls.connect_private_key),
        ];
        for (key, path) in files {
            if let Some(path) = path {
                set(key, path)?;
            }
        }
        config
            .insert_json5("transport/link/tls/enable_mtls", &json5(&tls.enable_mtls))
            .map_err(|error| anyhow::anyhow!("zenoh tls enable_mtls: {error}"))?;
    }
    if let Some(users) = &settings.users_file {
        config
            .insert_json5(
                "transport/auth/usrpwd/dictionary_file",
                &json5(&users.to_string_lossy()),
            )
            .map_err(|error| anyhow::anyhow!("zenoh usrpwd dictionary: {error}"))?;
    }
    Ok(config)
}

/// [`zenoh_config`] for the robot's own session: adds the access-control block generated for the
/// robot `keys` from `[zenoh.access_control]` (docs/security.md).
pub fn robot_zenoh_config(
    settings: &ZenohSettings,
    keys: &KeySpace,
) -> anyhow::Result<zenoh::Config> {
    let mut config = zenoh_config(settings)?;
    if let Some(access_control) = &settings.access_control {
        let block = security::access_control_json(keys, access_control);
        config
            .insert_json5("access_control", &block.to_string())
            .map_err(|error| anyhow::anyhow!("zenoh access_control: {error}"))?;
    }
    Ok(config)
}

fn json5<T: serde::Serialize + ?Sized>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_else(|_| "null".to_owned())
}

fn congestion(congestion: Congestion) -> CongestionControl {
    match congestion {
        Congestion::Drop => CongestionControl::Drop,
        _ => CongestionControl::Block,
    }
}

fn priority(priority: WirePriority) -> Priority {
    match priority {
        WirePriority::RealTime => Priority::RealTime,
        WirePriority::InteractiveHigh => Priority::InteractiveHigh,
        WirePriority::InteractiveLow => Priority::InteractiveLow,
        WirePriority::DataHigh => Priority::DataHigh,
        WirePriority::Data => Priority::Data,
        WirePriority::DataLow => Priority::DataLow,
        _ => Priority::Background,
    }
}

/// A publisher for one robot stream, configured with the stream's documented QoS.
pub struct StreamPublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
}

impl StreamPublisher {
    /// Publishes encoded bytes.
    pub fn put(&self, bytes: Vec<u8>) -> anyhow::Result<()> {
        self.publisher
            .put(bytes)
            .wait()
            .map_err(|error| anyhow::anyhow!("zenoh put: {error}"))
    }
}

/// Declares a publisher on `key` with the QoS of `stream`.
pub async fn declare_publisher(
    session: &zenoh::Session,
    key: String,
    stream: Stream,
) -> anyhow::Result<StreamPublisher> {
    let qos = qos::qos(stream);
    let encoding = if matches!(
        stream,
        Stream::Video
            | Stream::Depth
            | Stream::Preview
            | Stream::RobotAudio
            | Stream::OperatorAudio
    ) {
        Encoding::APPLICATION_OCTET_STREAM
    } else {
        Encoding::APPLICATION_JSON
    };
    let publisher = session
        .declare_publisher(key.clone())
        .congestion_control(congestion(qos.congestion))
        .priority(priority(qos.priority))
        .express(qos.express)
        .encoding(encoding)
        .await
        .map_err(|error| anyhow::anyhow!("declaring publisher {key}: {error}"))?;
    Ok(StreamPublisher { publisher })
}

/// The publishers of one camera, each with its stream's documented QoS.
pub struct CameraPublishers {
    /// `robot/video/<camera>`.
    pub video: StreamPublisher,
    /// `robot/depth/<camera>`.
    pub depth: StreamPublisher,
    /// `robot/preview/<camera>`.
    pub preview: StreamPublisher,
    /// Never published on: carries the first-viewer matching listener (remote subscribers only).
    _first_viewer_probe: zenoh::pubsub::Publisher<'static>,
}

/// Declares the publishers of `camera`; `on_first_subscriber` runs whenever the video key goes
/// from no remote subscriber to some (a Zenoh matching listener), so a first viewer gets a
/// keyframe at once. Later viewers ask with `request_keyframe`. The listener sits on a probe
/// publisher restricted to remote subscribers: the robot's own subscriptions on its session (the
/// on-board recorder's, the live Foxglove view's) match the video key all the time and would
/// otherwise hide every remote viewer's arrival.
pub async fn declare_camera_publishers(
    session: &zenoh::Session,
    keys: &KeySpace,
    camera: &str,
    on_first_subscriber: Arc<dyn Fn() + Send + Sync>,
) -> anyhow::Result<CameraPublishers> {
    let key = |stream| {
        keys.camera(stream, camera)
            .map_err(|error| anyhow::anyhow!("camera key: {error}"))
    };
    let video = declare_publisher(session, key(Stream::Video)?, Stream::Video).await?;
    let probe = session
        .declare_publisher(key(Stream::Video)?)
        .allowed_destination(zenoh::sample::Locality::Remote)
        .await
        .map_err(|error| anyhow::anyhow!("video probe publisher: {error}"))?;
    probe
        .matching_listener()
        .callback(move |status| {
            if status.matching() {
                on_first_subscriber();
            }
        })
        .background()
        .await
        .map_err(|error| anyhow::anyhow!("video matching listener: {error}"))?;
    Ok(CameraPublishers {
        video,
        depth: declare_publisher(session, key(Stream::Depth)?, Stream::Depth).await?,
        preview: declare_publisher(session, key(Stream::Preview)?, Stream::Preview).await?,
        _first_viewer_probe: probe,
    })
}

/// Shared, latest encoded replies for the status and config queryables.
#[derive(Debug)]
pub struct QueryReplies {
    /// Latest encoded status.
    pub status: ArcSwap<Vec<u8>>,
    /// Encoded read-only configuration.
    pub config: Vec<u8>,
}

/// The server's open Zenoh endpoints; dropping it undeclares everything.
pub struct Transport {
    /// The session.
    pub session: zenoh::Session,
    publishers: Option<RobotPublishers>,
    _token: zenoh::liveliness::LivelinessToken,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _liveliness: zenoh::pubsub::Subscriber<()>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
}

/// One publisher per robot stream.
pub struct RobotPublishers {
    /// Joint state.
    pub joint_state: StreamPublisher,
    /// Fingertip pressure.
    pub pressure: StreamPublisher,
    /// IK status.
    pub ik: StreamPublisher,
    /// Base state.
    pub base: StreamPublisher,
    /// Base command for an external base controller.
    pub base_command: StreamPublisher,
    /// Status.
    pub status: StreamPublisher,
    /// Events.
    pub events: StreamPublisher,
    /// Replies to command samples.
    pub command_reply: StreamPublisher,
}

/// A Zenoh TCP endpoint on a free loopback port (for benchmarks and tests that start a server;
/// the port is released before use, so another process could take it first).
pub fn free_loopback_endpoint() -> std::io::Result<String> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(format!("tcp/127.0.0.1:{}", listener.local_addr()?.port()))
}

fn attachment_client(sample_attachment: Option<&zenoh::bytes::ZBytes>) -> Option<String> {
    let bytes = sample_attachment?.to_bytes();
    let text = std::str::from_utf8(&bytes).ok()?;
    asha_protocol::validate::is_identifier(text).then(|| text.to_owned())
}

/// How long the transport waits for the control thread to answer a queued command before it
/// replies `busy`.
pub const COMMAND_ANSWER_TIMEOUT: Duration = Duration::from_millis(500);

fn rejected(code: &str, reason: String) -> CommandOutcome {
    CommandOutcome::Rejected {
        code: code.to_owned(),
        reason,
    }
}

/// What the transport decided about a command before the control thread sees it.
#[derive(Debug)]
pub enum Admission {
    /// Answered here: control arbitration, recording, or a refusal before queueing.
    Answered(CommandOutcome),
    /// Queued for the control thread, which applies it and sends the real outcome.
    Queued(tokio::sync::oneshot::Receiver<CommandOutcome>),
}

/// Who sends a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Authority {
    /// A Zenoh client: only the pilot commands the robot (anyone may e-stop).
    Client,
    /// The dashboard's supervisor, a person at the robot: commands the robot without holding
    /// control, and `release_control` releases whichever client holds it. Everything else is
    /// the same path: queued for the control thread, which applies its rules.
    Supervisor,
}

/// Decides a command's fate: control arbitration here, everything else queued for the control
/// thread, which answers with the outcome of applying it.
pub fn admit_command(hub: &InputHub, request: CommandRequest, rx_us: u64) -> Admission {
    admit_command_as(hub, request, rx_us, Authority::Client)
}

/// [`admit_command`] for a sender of the given authority.
pub fn admit_command_as(
    hub: &InputHub,
    request: CommandRequest,
    rx_us: u64,
    authority: Authority,
) -> Admission {
    let client = request.client_id.clone();
    let answered = |outcome| Admission::Answered(outcome);
    let supervisor = authority == Authority::Supervisor;
    match &request.command {
        Command::TakeControl => {
            return answered(match hub.take_control(&client) {
                Ok(()) => CommandOutcome::Accepted,
                Err(refusal @ ControlRefusal::NotAlive { .. }) => {
                    rejected("not_alive", refusal.to_string())
                }
                Err(refusal) => rejected("busy", refusal.to_string()),
            });
        }
        Command::ReleaseControl if supervisor => {
            return answered(match hub.pilot() {
                Some(pilot) if hub.release_control(&pilot) => {
                    tracing::info!(pilot, "the supervisor released the pilot's control");
                    CommandOutcome::Accepted
                }
                _ => rejected("not_pilot", "no client holds control".to_owned()),
            });
        }
        Command::ReleaseControl => {
            return answered(if hub.release_control(&client) {
                CommandOutcome::Accepted
            } else {
                rejected("not_pilot", format!("{client} does not hold control"))
            });
        }
        // Anyone may stop the robot.
        Command::EStop => {}
        // Anyone may ask for a keyframe: it moves nothing. The media side answers.
        Command::RequestKeyframe { camera } => {
            return answered(match hub.keyframes.request(camera) {
                Ok(()) => CommandOutcome::Accepted,
                Err(refusal) => rejected("invalid", refusal.to_string()),
            });
        }
        _ if !supervisor && hub.pilot().as_deref() != Some(client.as_str()) => {
            // The pilot check comes first: a non-pilot hears `not_pilot` whatever else is wrong.
            return answered(rejected(
                "not_pilot",
                format!("{client} does not hold control; send take_control first"),
            ));
        }
        // The session recorder answers at once; the control thread never sees these.
        Command::StartRecording { name } => {
            return answered(match hub.recording.start(name.as_deref()) {
                Ok(file) => {
                    tracing::info!(client, file, "recording started");
                    // Its video decodes from the first frames, not from the next periodic key.
                    hub.keyframes.request_all();
                    CommandOutcome::Accepted
                }
                Err(refusal) => rejected(refusal.code(), refusal.to_string()),
            });
        }
        Command::StopRecording => {
            return answered(match hub.recording.stop() {
                Ok(file) => {
                    tracing::info!(client, file, "recording stopped");
                    CommandOutcome::Accepted
                }
                Err(refusal) => rejected(refusal.code(), refusal.to_string()),
            });
        }
        Command::Calibrate if hub.calibration.latest().is_none() => {
            return answered(rejected(
                "invalid",
                "no calibration has been received yet".to_owned(),
            ));
        }
        _ => {}
    }
    match hub.queue_command(request, rx_us) {
        Ok(outcome) => Admission::Queued(outcome),
        Err(full) => answered(rejected("busy", full.to_string())),
    }
}

/// The outcome of an admitted command: at once, or when the control thread answers (`busy` if
/// it does not within `timeout`).
pub async fn command_outcome(admission: Admission, timeout: Duration) -> CommandOutcome {
    match admission {
        Admission::Answered(outcome) => outcome,
        Admission::Queued(receiver) => match tokio::time::timeout(timeout, receiver).await {
            Ok(Ok(outcome)) => outcome,
            Ok(Err(_)) => rejected("busy", "the control thread has stopped".to_owned()),
            Err(_) => rejected(
                "busy",
                format!(
                    "the control thread did not answer within {} ms",
                    timeout.as_millis()
                ),
            ),
        },
    }
}

/// A command payload, read as far as it goes.
enum Incoming {
    /// A valid request of this major version.
    Request(CommandRequest),
    /// Another major version, with a readable sender and request id: answered `version_mismatch`.
    Mismatch(RequestIdentity),
    /// Unreadable: no reply can be addressed.
    Undecodable(DecodeError),
}

fn read_request(payload: &[u8]) -> Incoming {
    match asha_protocol::decode::<CommandRequest>(payload) {
        Ok(request) => Incoming::Request(request),
        Err(error @ DecodeError::UnsupportedVersion { .. }) => match peek_request(payload) {
            Some(identity) => Incoming::Mismatch(identity),
            None => Incoming::Undecodable(error),
        },
        Err(error) => Incoming::Undecodable(error),
    }
}

/// The key a command arrived on: with access control on, it names the sender's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandKey {
    /// `query/command` or `operator/command`: an operator (any client when access control is off).
    Operator,
    /// `query/supervisor_command`: only supervisors may query it (served only with access
    /// control on).
    Supervisor,
}

/// Who sent a command, from the connection rather than from the request's `client_id`
/// (docs/security.md): on the supervisor key the role that access control lets query it; on
/// the operator key the attachment, which must name the request's `client_id` and a client whose
/// liveliness token is present (`e_stop` and `request_keyframe` need neither). Refusals are
/// counted in [`security::SecurityCounters`].
pub fn authenticate(
    hub: &InputHub,
    request: &CommandRequest,
    attachment: Option<&str>,
    key: CommandKey,
    access_control: bool,
) -> Result<Authority, CommandOutcome> {
    let counters = &hub.security;
    let unauthenticated = |reason: String| {
        counters
            .unauthenticated_commands
            .fetch_add(1, Ordering::Relaxed);
        tracing::warn!(client = request.client_id, "command refused: {reason}");
        Err(rejected("unauthenticated", reason))
    };
    let forbidden = |reason: String| {
        counters.forbidden_commands.fetch_add(1, Ordering::Relaxed);
        tracing::warn!(client = request.client_id, "command refused: {reason}");
        Err(rejected("forbidden", reason))
    };
    match key {
        CommandKey::Supervisor if !access_control => {
            forbidden("query/supervisor_command is served only with access control on".to_owned())
        }
        CommandKey::Supervisor if !security::supervisor_may(&request.command) => {
            forbidden("a supervisor may not send this command".to_owned())
        }
        CommandKey::Supervisor => Ok(Authority::Supervisor),
        CommandKey::Operator => match (&request.command, attachment) {
            // Anyone who reaches the command key may stop the robot or ask for a keyframe.
            (Command::EStop | Command::RequestKeyframe { .. }, _) => Ok(Authority::Client),
            (_, None) => unauthenticated(format!(
                "the request carries no attachment; send the client id {:?} as the attachment",
                request.client_id
            )),
            (_, Some(sender)) if sender != request.client_id => unauthenticated(format!(
                "the attachment names {sender:?}, the request {:?}",
                request.client_id
            )),
            // take_control answers `not_alive` itself (a client retries while its token spreads).
            (Command::TakeControl, Some(_)) => Ok(Authority::Client),
            (_, Some(sender)) if !hub.is_alive(sender) => unauthenticated(format!(
                "{sender} has no liveliness token alive/operator/{sender}"
            )),
            _ => Ok(Authority::Client),
        },
    }
}

/// Serves command requests from both paths: counts them, admits them and builds the reply.
#[derive(Clone)]
struct CommandService {
    access_control: bool,
    hub: Arc<InputHub>,
    clock: Arc<dyn Clock>,
    reply_seq: Arc<AtomicU64>,
    runtime: tokio::runtime::Handle,
}

impl CommandService {
    /// Reads, counts and admits a payload; the reply (or the decode error) is awaited later, so
    /// the Zenoh callback never blocks.
    fn admit(
        &self,
        payload: &[u8],
        attachment: Option<&str>,
        key: CommandKey,
    ) -> Result<(String, u64, Admission), DecodeError> {
        let rx_us = self.clock.monotonic_us();
        let counters = &self.hub.command.counters;
        match read_request(payload) {
            Incoming::Request(request) => {
                self.hub.command.accept(rx_us);
                let (client, request_id) = (request.client_id.clone(), request.request_id);
                let admission =
                    match authenticate(&self.hub, &request, attachment, key, self.access_control) {
                        Ok(authority) => admit_command_as(&self.hub, request, rx_us, authority),
                        Err(refusal) => Admission::Answered(refusal),
                    };
                Ok((client, request_id, admission))
            }
            Incoming::Mismatch(identity) => {
                counters.rejected.fetch_add(1, Ordering::Relaxed);
                let outcome = rejected(
                    "version_mismatch",
                    format!(
                        "the request speaks protocol {}, this robot {}",
                        identity.version,
                        asha_protocol::VERSION
                    ),
                );
                Ok((
                    identity.client_id,
                    identity.request_id,
                    Admission::Answered(outcome),
                ))
            }
            Incoming::Undecodable(error) => {
                counters.rejected.fetch_add(1, Ordering::Relaxed);
                Err(error)
            }
        }
    }

    async fn reply(&self, client_id: String, request_id: u64, admission: Admission) -> Vec<u8> {
        let outcome = command_outcome(admission, COMMAND_ANSWER_TIMEOUT).await;
        let reply = CommandReply {
            header: Header::new(
                self.reply_seq.fetch_add(1, Ordering::Relaxed),
                self.clock.wall_us(),
            ),
            client_id,
            request_id,
            outcome,
        };
        asha_protocol::encode(&reply).unwrap_or_else(|error| {
            tracing::warn!(%error, "cannot encode command reply");
            Vec::new()
        })
    }
}

/// Shared state of the operator-stream subscriber.
struct OperatorIngest {
    hub: Arc<InputHub>,
    keys: KeySpace,
    clock: Arc<dyn Clock>,
    commands: CommandService,
    reply_publisher: Arc<StreamPublisher>,
}

impl OperatorIngest {
    fn sample(&self, sample: &zenoh::sample::Sample) {
        let hub = &self.hub;
        let rx_us = self.clock.monotonic_us();
        let payload = sample.payload().to_bytes();
        let sender = attachment_client(sample.attachment());
        let Ok(KeyKind::Stream { stream, .. }) = self.keys.parse(sample.key_expr().as_str()) else {
            hub.hello.counters.rejected.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let sender = sender.as_deref();
        let result = match stream {
            Stream::Trackers => hub.ingest(&hub.trackers, &payload, sender, rx_us),
            Stream::Hmd => hub.ingest(&hub.hmd, &payload, sender, rx_us),
            Stream::Gloves => hub.ingest(&hub.gloves, &payload, sender, rx_us),
            Stream::Pedals => hub.ingest(&hub.pedals, &payload, sender, rx_us),
            Stream::Face => hub.ingest(&hub.face, &payload, sender, rx_us),
            Stream::Calibration => hub.ingest(&hub.calibration, &payload, sender, rx_us),
            Stream::OperatorAudio => hub.ingest_audio(&payload, sender, rx_us),
            Stream::Hello => hub.ingest_hello(&payload, rx_us).map(|_| ()),
            Stream::Heartbeat => hub.ingest_heartbeat(&payload, rx_us, self.clock.wall_us()),
            Stream::Command => {
                match self.commands.admit(&payload, sender, CommandKey::Operator) {
                    Ok((client, request_id, admission)) => {
                        let (commands, publisher) =
                            (self.commands.clone(), self.reply_publisher.clone());
                        self.commands.runtime.spawn(async move {
                            let bytes = commands.reply(client, request_id, admission).await;
                            if !bytes.is_empty() {
                                let _ = publisher.put(bytes);
                            }
                        });
                    }
                    Err(error) => tracing::debug!(%error, "rejected command sample"),
                }
                Ok(())
            }
            // Robot streams are not operator input.
            _ => Ok(()),
        };
        if let Err(error) = result {
            tracing::debug!(stream = %stream, %error, "dropped operator sample");
        }
    }
}

impl Transport {
    /// Hands the robot-stream publishers to the telemetry thread (once).
    pub fn take_publishers(&mut self) -> Option<RobotPublishers> {
        self.publishers.take()
    }

    /// Opens the session and declares every subscriber, publisher, queryable and token.
    pub async fn open(
        settings: &ZenohSettings,
        keys: KeySpace,
        hub: Arc<InputHub>,
        replies: Arc<QueryReplies>,
        clock: Arc<dyn Clock>,
    ) -> anyhow::Result<Transport> {
        let session = zenoh::open(robot_zenoh_config(settings, &keys)?)
            .await
            .map_err(|error| anyhow::anyhow!("opening zenoh: {error}"))?;
        let token = session
            .liveliness()
            .declare_token(keys.server_alive())
            .await
            .map_err(|error| anyhow::anyhow!("declaring liveliness token: {error}"))?;
        let publishers = RobotPublishers::declare(&session, &keys).await?;
        hub.security
            .set_access_control(settings.access_control_on());
        security::watch_connections(
            &session,
            settings.access_control.clone(),
            hub.security.clone(),
        )
        .await?;
        let commands = CommandService {
            access_control: settings.access_control_on(),
            hub: hub.clone(),
            clock: clock.clone(),
            reply_seq: Arc::new(AtomicU64::new(0)),
            runtime: tokio::runtime::Handle::current(),
        };
        let ingest = OperatorIngest {
            hub: hub.clone(),
            keys: keys.clone(),
            clock,
            commands: commands.clone(),
            reply_publisher: Arc::new(
                declare_publisher(
                    &session,
                    keys.stream(Stream::CommandReply),
                    Stream::CommandReply,
                )
                .await?,
            ),
        };
        let subscriber = session
            .declare_subscriber(keys.all_operator_streams())
            .callback(move |sample| ingest.sample(&sample))
            .await
            .map_err(|error| anyhow::anyhow!("declaring operator subscriber: {error}"))?;
        let liveliness = declare_liveliness(&session, &keys, hub).await?;
        let queryables = vec![
            declare_status_queryable(&session, &keys, replies.clone()).await?,
            declare_config_queryable(&session, &keys, replies).await?,
            declare_command_queryable(&session, &keys, commands.clone(), CommandKey::Operator)
                .await?,
            declare_command_queryable(&session, &keys, commands, CommandKey::Supervisor).await?,
        ];
        Ok(Transport {
            session,
            publishers: Some(publishers),
            _token: token,
            _subscriber: subscriber,
            _liveliness: liveliness,
            _queryables: queryables,
        })
    }
}

/// Opens a Zenoh session with the resolved settings (the one place that calls `zenoh::open`,
/// also for the tools).
pub async fn open_session(settings: &ZenohSettings) -> anyhow::Result<zenoh::Session> {
    let config = zenoh_config(settings)?;
    zenoh::open(config)
        .await
        .map_err(|error| anyhow::anyhow!("opening zenoh: {error}"))
}

/// A subscription to one robot stream over a session of its own (for the tools, which watch a
/// robot like any client); dropping it closes both.
pub struct StreamWatcher {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _session: zenoh::Session,
}

/// Opens a session with `settings` and calls `on_message` with every sample of `M`'s stream of
/// the robot `keys` that decodes (the others are dropped).
pub async fn watch_stream<M: asha_protocol::Message + Send + 'static>(
    settings: &ZenohSettings,
    keys: &KeySpace,
    on_message: impl Fn(M) + Send + Sync + 'static,
) -> anyhow::Result<StreamWatcher> {
    let session = open_session(settings).await?;
    let key = keys.stream(M::STREAM);
    let subscriber = session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            if let Ok(message) = asha_protocol::decode::<M>(&sample.payload().to_bytes()) {
                on_message(message);
            }
        })
        .await
        .map_err(|error| anyhow::anyhow!("subscribing to {key}: {error}"))?;
    Ok(StreamWatcher {
        _subscriber: subscriber,
        _session: session,
    })
}

/// A client session watching one robot as a whole (for the recorder): every sample under
/// `asha/<robot>/**`, and the robot's queryables.
pub struct RobotWatcher {
    keys: KeySpace,
    session: zenoh::Session,
    subscriber: Option<RobotStreams>,
}

impl RobotWatcher {
    /// Opens a session with `settings` for the robot `keys` (nothing subscribed yet).
    pub async fn open(settings: &ZenohSettings, keys: &KeySpace) -> anyhow::Result<Self> {
        Ok(Self {
            keys: keys.clone(),
            session: open_session(settings).await?,
            subscriber: None,
        })
    }

    /// The robot's reply to `query` (its payload bytes), or `None` if nothing answered within
    /// `timeout`.
    pub async fn query(&self, query: Query, timeout: Duration) -> Option<Vec<u8>> {
        let replies = self
            .session
            .get(self.keys.query(query))
            .timeout(timeout)
            .await
            .ok()?;
        let reply = replies.recv_async().await.ok()?;
        reply
            .result()
            .ok()
            .map(|sample| sample.payload().to_bytes().into_owned())
    }

    /// Calls `on_sample(key, payload)` for every sample put under `asha/<robot>/**`, on Zenoh's
    /// threads (keep it short: hand the bytes over and return). Deletions are ignored.
    pub async fn subscribe_all(
        &mut self,
        on_sample: impl Fn(&str, &[u8]) + Send + Sync + 'static,
    ) -> anyhow::Result<()> {
        self.subscriber =
            Some(subscribe_robot_streams(&self.session, &self.keys, on_sample).await?);
        Ok(())
    }

    /// A publisher on `key` (a key under this robot's prefix) with the QoS of its stream when
    /// the key is a known stream, else reliable data (for `replay`).
    pub async fn publisher(&self, key: &str) -> anyhow::Result<StreamPublisher> {
        match self.keys.parse(key) {
            Ok(KeyKind::Stream { stream, .. }) => {
                declare_publisher(&self.session, key.to_owned(), stream).await
            }
            _ => {
                let publisher = self
                    .session
                    .declare_publisher(key.to_owned())
                    .await
                    .map_err(|error| anyhow::anyhow!("declaring publisher {key}: {error}"))?;
                Ok(StreamPublisher { publisher })
            }
        }
    }

    /// Declares this session's liveliness token as operator `client` (a pilot's presence; the
    /// robot releases control when it goes away). Dropping the token withdraws it.
    pub async fn declare_operator(
        &self,
        client: &asha_protocol::key::ClientId,
    ) -> anyhow::Result<zenoh::liveliness::LivelinessToken> {
        self.session
            .liveliness()
            .declare_token(self.keys.operator_alive(client))
            .await
            .map_err(|error| anyhow::anyhow!("declaring liveliness token: {error}"))
    }

    /// Puts `bytes` on `key` with `client` as the attachment (how the robot knows an operator
    /// sample's sender).
    pub fn put_as(&self, key: &str, bytes: Vec<u8>, client: &str) -> anyhow::Result<()> {
        self.session
            .put(key, bytes)
            .attachment(client.as_bytes().to_vec())
            .wait()
            .map_err(|error| anyhow::anyhow!("zenoh put {key}: {error}"))
    }

    /// Sends a command request through `query/command`, with its `client_id` as the attachment
    /// (how the robot authenticates it, docs/security.md), and returns the decoded reply.
    pub async fn command(
        &self,
        request: &CommandRequest,
        timeout: Duration,
    ) -> anyhow::Result<CommandReply> {
        let payload = asha_protocol::encode(request)?;
        let replies = self
            .session
            .get(self.keys.query(Query::Command))
            .payload(payload)
            .attachment(request.client_id.as_bytes().to_vec())
            .timeout(timeout)
            .await
            .map_err(|error| anyhow::anyhow!("query/command: {error}"))?;
        let reply = replies
            .recv_async()
            .await
            .map_err(|_| anyhow::anyhow!("query/command: no reply within {timeout:?}"))?;
        let sample = reply
            .result()
            .map_err(|error| anyhow::anyhow!("query/command: error reply {error:?}"))?;
        Ok(asha_protocol::decode(&sample.payload().to_bytes())?)
    }

    /// Calls `on_message` with every sample of `M`'s stream of this robot that decodes, on
    /// Zenoh's threads; dropping the subscriber stops it.
    pub async fn watch<M: asha_protocol::Message + Send + 'static>(
        &self,
        on_message: impl Fn(M) + Send + Sync + 'static,
    ) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
        let key = self.keys.stream(M::STREAM);
        self.session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                if let Ok(message) = asha_protocol::decode::<M>(&sample.payload().to_bytes()) {
                    on_message(message);
                }
            })
            .await
            .map_err(|error| anyhow::anyhow!("subscribing to {key}: {error}"))
    }

    /// Stops the subscription (no more callbacks after this returns).
    pub async fn unsubscribe(&mut self) {
        if let Some(subscriber) = self.subscriber.take() {
            subscriber.undeclare().await;
        }
    }
}

/// Subscribes, on `session`, to every sample put under `asha/<robot>/**` (the robot's own
/// publications included when `session` is the robot's) and calls `on_sample(key, payload)` on
/// Zenoh's threads (keep it short: hand the bytes over and return). Deletions are ignored;
/// dropping the subscriber stops it.
pub async fn subscribe_robot_streams(
    session: &zenoh::Session,
    keys: &KeySpace,
    on_sample: impl Fn(&str, &[u8]) + Send + Sync + 'static,
) -> anyhow::Result<RobotStreams> {
    let on_sample = Arc::new(on_sample);
    let mut families: Vec<&str> = Stream::ALL
        .iter()
        .filter_map(|stream| stream.suffix().split('/').next())
        .collect();
    families.sort_unstable();
    families.dedup();
    let mut subscribers = Vec::with_capacity(families.len());
    for family in families {
        let key = format!(
            "{}/{}/{family}/**",
            asha_protocol::key::ROOT,
            keys.robot().as_str()
        );
        let on_sample = on_sample.clone();
        let subscriber = session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                if sample.kind() == SampleKind::Put {
                    on_sample(sample.key_expr().as_str(), &sample.payload().to_bytes());
                }
            })
            .await
            .map_err(|error| anyhow::anyhow!("subscribing to {key}: {error}"))?;
        subscribers.push(subscriber);
    }
    Ok(RobotStreams { subscribers })
}

/// The subscriptions of [`subscribe_robot_streams`]: one per key family (`asha/<robot>/robot/**`,
/// `asha/<robot>/operator/**`), not one on `asha/<robot>/**`, because Zenoh's access control
/// matches a subscription by inclusion and denies the wider one whole; per family, a viewer's
/// `robot/**` is allowed and only its `operator/**` stays empty (docs/security.md §4).
/// Dropping it unsubscribes.
pub struct RobotStreams {
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl RobotStreams {
    /// Undeclares every subscription (no more callbacks after this returns).
    pub async fn undeclare(self) {
        for subscriber in self.subscribers {
            let _ = subscriber.undeclare().await;
        }
    }
}

/// `asha/<robot>/robot/preview/*`: the JPEG previews of every camera (docs/protocol.md §8).
fn all_previews(keys: &KeySpace) -> String {
    format!("asha/{}/robot/preview/*", keys.robot().as_str())
}

/// Subscribes, on the server's session, to every camera's JPEG preview and calls `on_preview`
/// with the camera name and the payload (the 40-byte media header and the JPEG), undecoded;
/// dropping the subscriber stops it.
pub async fn subscribe_previews(
    session: &zenoh::Session,
    keys: &KeySpace,
    on_preview: impl Fn(&str, Vec<u8>) + Send + Sync + 'static,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let key = all_previews(keys);
    let prefix = key.trim_end_matches('*').to_owned();
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            if let Some(camera) = sample.key_expr().as_str().strip_prefix(prefix.as_str())
                && asha_protocol::validate::is_identifier(camera)
            {
                on_preview(camera, sample.payload().to_bytes().into_owned());
            }
        })
        .await
        .map_err(|error| anyhow::anyhow!("subscribing to {key}: {error}"))
}

/// Subscribes, on the server's session, to `robot/grasp` and calls `on_grasps` with each payload
/// (GraspDetections JSON, undecoded); dropping the subscriber stops it.
pub async fn subscribe_grasps(
    session: &zenoh::Session,
    keys: &KeySpace,
    on_grasps: impl Fn(Vec<u8>) + Send + Sync + 'static,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let key = keys.stream(Stream::Grasp);
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| on_grasps(sample.payload().to_bytes().into_owned()))
        .await
        .map_err(|error| anyhow::anyhow!("subscribing to {key}: {error}"))
}

impl RobotPublishers {
    async fn declare(session: &zenoh::Session, keys: &KeySpace) -> anyhow::Result<Self> {
        let publisher = |stream| declare_publisher(session, keys.stream(stream), stream);
        Ok(RobotPublishers {
            joint_state: publisher(Stream::JointState).await?,
            pressure: publisher(Stream::Pressure).await?,
            ik: publisher(Stream::Ik).await?,
            base: publisher(Stream::Base).await?,
            base_command: publisher(Stream::BaseCommand).await?,
            status: publisher(Stream::Status).await?,
            events: publisher(Stream::Events).await?,
            command_reply: publisher(Stream::CommandReply).await?,
        })
    }
}

async fn declare_liveliness(
    session: &zenoh::Session,
    keys: &KeySpace,
    hub: Arc<InputHub>,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let keys_for_callback = keys.clone();
    session
        .liveliness()
        .declare_subscriber(keys.all_operators_alive())
        .history(true)
        .callback(move |sample| {
            if let Ok(KeyKind::OperatorAlive(client)) =
                keys_for_callback.parse(sample.key_expr().as_str())
            {
                let alive = sample.kind() == SampleKind::Put;
                tracing::info!(client = client.as_str(), alive, "operator liveliness");
                hub.operator_liveliness(client.as_str(), alive);
            }
        })
        .await
        .map_err(|error| anyhow::anyhow!("declaring liveliness subscriber: {error}"))
}

/// The error reply of `query/status` while the robot has no status yet (its first moments).
pub const STATUS_NOT_READY: &str = "starting: no status yet; query again";

async fn declare_status_queryable(
    session: &zenoh::Session,
    keys: &KeySpace,
    replies: Arc<QueryReplies>,
) -> anyhow::Result<zenoh::query::Queryable<()>> {
    let key = keys.query(Query::Status);
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let bytes: Vec<u8> = replies.status.load().as_ref().clone();
            // Before telemetry's first status there is nothing to send: an error reply, which a
            // client retries, not an empty payload it cannot decode (docs/protocol.md §3.3).
            let _ = if bytes.is_empty() {
                query
                    .reply_err(STATUS_NOT_READY.as_bytes().to_vec())
                    .encoding(Encoding::TEXT_PLAIN)
                    .wait()
            } else {
                query
                    .reply(query.key_expr().clone(), bytes)
                    .encoding(Encoding::APPLICATION_JSON)
                    .wait()
            };
        })
        .await
        .map_err(|error| anyhow::anyhow!("declaring {key}: {error}"))
}

async fn declare_config_queryable(
    session: &zenoh::Session,
    keys: &KeySpace,
    replies: Arc<QueryReplies>,
) -> anyhow::Result<zenoh::query::Queryable<()>> {
    let key = keys.query(Query::Config);
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let _ = query
                .reply(query.key_expr().clone(), replies.config.clone())
                .encoding(Encoding::APPLICATION_JSON)
                .wait();
        })
        .await
        .map_err(|error| anyhow::anyhow!("declaring {key}: {error}"))
}

async fn declare_command_queryable(
    session: &zenoh::Session,
    keys: &KeySpace,
    commands: CommandService,
    command_key: CommandKey,
) -> anyhow::Result<zenoh::query::Queryable<()>> {
    let key = keys.query(match command_key {
        CommandKey::Operator => Query::Command,
        CommandKey::Supervisor => Query::SupervisorCommand,
    });
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let payload = query
                .payload()
                .map(|payload| payload.to_bytes().into_owned())
                .unwrap_or_default();
            let sender = attachment_client(query.attachment());
            match commands.admit(&payload, sender.as_deref(), command_key) {
                Ok((client, request_id, admission)) => {
                    let commands = commands.clone();
                    commands.runtime.clone().spawn(async move {
                        let bytes = commands.reply(client, request_id, admission).await;
                        if bytes.is_empty() {
                            let _ = query.reply_err("cannot encode the reply").await;
                        } else {
                            let _ = query
                                .reply(query.key_expr().clone(), bytes)
                                .encoding(Encoding::APPLICATION_JSON)
                                .await;
                        }
                    });
                }
                Err(error) => {
                    let _ = query.reply_err(error.to_string()).wait();
                }
            }
        })
        .await
        .map_err(|error| anyhow::anyhow!("declaring {key}: {error}"))
}

#[cfg(test)]
mod tests;

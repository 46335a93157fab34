//! Zenoh transport: the session, the operator-stream subscribers, the robot-stream publishers,
//! liveliness tokens and the status, config and command queryables.
//!
//! This is an I/O adapter: it decodes into the [`inputs::InputHub`] and encodes what the control
//! thread produces; it makes no control decisions beyond who may command the robot.

pub mod inputs;
pub mod settings;

use std::sync::Arc;

use arc_swap::ArcSwap;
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
use inputs::InputHub;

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
        Stream::Video | Stream::RobotAudio | Stream::OperatorAudio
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

/// Decides a command's fate: control arbitration here, everything else queued for the control thread.
pub fn handle_command(hub: &InputHub, request: CommandRequest, rx_us: u64) -> CommandOutcome {
    let rejected = |code: &str, reason: String| CommandOutcome::Rejected {
        code: code.to_owned(),
        reason,
    };
    let client = request.client_id.clone();
    match &request.command {
        Command::TakeControl => {
            return match hub.take_control(&client) {
                Ok(()) => CommandOutcome::Accepted,
                Err(pilot) => rejected("busy", format!("{pilot} holds control")),
            };
        }
        Command::ReleaseControl => {
            return if hub.release_control(&client) {
                CommandOutcome::Accepted
            } else {
                rejected("not_pilot", format!("{client} does not hold control"))
            };
        }
        Command::StartRecording { .. } | Command::StopRecording => {
            return rejected(
                "unsupported",
                "this server build has no session recorder".to_owned(),
            );
        }
        // Anyone may stop the robot.
        Command::EStop => {}
        // The pilot check comes first: a non-pilot hears `not_pilot` whatever else is wrong.
        Command::Calibrate
            if hub.calibration.latest().is_none()
                && hub.pilot().as_deref() == Some(client.as_str()) =>
        {
            return rejected("invalid", "no calibration has been received yet".to_owned());
        }
        _ => {
            if hub.pilot().as_deref() != Some(client.as_str()) {
                return rejected(
                    "not_pilot",
                    format!("{client} does not hold control; send take_control first"),
                );
            }
        }
    }
    match hub.queue_command(request, rx_us) {
        Ok(()) => CommandOutcome::Accepted,
        Err(full) => rejected("busy", full.to_string()),
    }
}

fn reply_to(
    request: &CommandRequest,
    outcome: CommandOutcome,
    seq: u64,
    stamp_us: u64,
) -> CommandReply {
    CommandReply {
        header: Header::new(seq, stamp_us),
        client_id: request.client_id.clone(),
        request_id: request.request_id,
        outcome,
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
        let config = zenoh_config(settings)?;
        let session = zenoh::open(config)
            .await
            .map_err(|error| anyhow::anyhow!("opening zenoh: {error}"))?;
        let token = session
            .liveliness()
            .declare_token(keys.server_alive())
            .await
            .map_err(|error| anyhow::anyhow!("declaring liveliness token: {error}"))?;

        let reply_seq = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let publishers = RobotPublishers {
            joint_state: declare_publisher(
                &session,
                keys.stream(Stream::JointState),
                Stream::JointState,
            )
            .await?,
            pressure: declare_publisher(&session, keys.stream(Stream::Pressure), Stream::Pressure)
                .await?,
            ik: declare_publisher(&session, keys.stream(Stream::Ik), Stream::Ik).await?,
            base: declare_publisher(&session, keys.stream(Stream::Base), Stream::Base).await?,
            base_command: declare_publisher(
                &session,
                keys.stream(Stream::BaseCommand),
                Stream::BaseCommand,
            )
            .await?,
            status: declare_publisher(&session, keys.stream(Stream::Status), Stream::Status)
                .await?,
            events: declare_publisher(&session, keys.stream(Stream::Events), Stream::Events)
                .await?,
            command_reply: declare_publisher(
                &session,
                keys.stream(Stream::CommandReply),
                Stream::CommandReply,
            )
            .await?,
        };
        let reply_publisher = declare_publisher(
            &session,
            keys.stream(Stream::CommandReply),
            Stream::CommandReply,
        )
        .await?;

        let subscriber = {
            let hub = hub.clone();
            let keys = keys.clone();
            let clock = clock.clone();
            let reply_seq = reply_seq.clone();
            session
                .declare_subscriber(keys.all_operator_streams())
                .callback(move |sample| {
                    let rx_us = clock.monotonic_us();
                    let payload = sample.payload().to_bytes();
                    let sender = attachment_client(sample.attachment());
                    let Ok(KeyKind::Stream { stream, .. }) = keys.parse(sample.key_expr().as_str())
                    else {
                        hub.session_counters
                            .rejected
                            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        return;
                    };
                    let sender = sender.as_deref();
                    let result = match stream {
                        Stream::Trackers => hub.ingest(&hub.trackers, &payload, sender, rx_us),
                        Stream::Hmd => hub.ingest(&hub.hmd, &payload, sender, rx_us),
                        Stream::Gloves => hub.ingest(&hub.gloves, &payload, sender, rx_us),
                        Stream::Pedals => hub.ingest(&hub.pedals, &payload, sender, rx_us),
                        Stream::Face => hub.ingest(&hub.face, &payload, sender, rx_us),
                        Stream::Calibration => {
                            hub.ingest(&hub.calibration, &payload, sender, rx_us)
                        }
                        Stream::Hello => hub.ingest_hello(&payload).map(|_| ()),
                        Stream::Heartbeat => hub.ingest_heartbeat(&payload, clock.wall_us()),
                        Stream::Command => {
                            match asha_protocol::decode::<CommandRequest>(&payload) {
                                Ok(request) => {
                                    let outcome = handle_command(&hub, request.clone(), rx_us);
                                    let seq = reply_seq
                                        .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                    let reply = reply_to(&request, outcome, seq, clock.wall_us());
                                    if let Ok(bytes) = asha_protocol::encode(&reply) {
                                        let _ = reply_publisher.put(bytes);
                                    }
                                }
                                Err(error) => {
                                    hub.session_counters
                                        .rejected
                                        .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                    tracing::debug!(%error, "rejected command sample");
                                }
                            }
                            Ok(())
                        }
                        // Operator audio is not played on this robot yet; it is neither an error nor an input.
                        _ => Ok(()),
                    };
                    if let Err(error) = result {
                        tracing::debug!(stream = %stream, %error, "dropped operator sample");
                    }
                })
                .await
                .map_err(|error| anyhow::anyhow!("declaring operator subscriber: {error}"))?
        };

        let liveliness = {
            let hub = hub.clone();
            let keys = keys.clone();
            session
                .liveliness()
                .declare_subscriber(keys.all_operators_alive())
                .history(true)
                .callback(move |sample| {
                    if let Ok(KeyKind::OperatorAlive(client)) =
                        keys.parse(sample.key_expr().as_str())
                    {
                        let alive = sample.kind() == SampleKind::Put;
                        tracing::info!(client = client.as_str(), alive, "operator liveliness");
                        hub.operator_liveliness(client.as_str(), alive);
                    }
                })
                .await
                .map_err(|error| anyhow::anyhow!("declaring liveliness subscriber: {error}"))?
        };

        let mut queryables = Vec::new();
        {
            let replies = replies.clone();
            let key = keys.query(Query::Status);
            queryables.push(
                session
                    .declare_queryable(key.clone())
                    .callback(move |query| {
                        let bytes: Vec<u8> = replies.status.load().as_ref().clone();
                        let _ = query
                            .reply(query.key_expr().clone(), bytes)
                            .encoding(Encoding::APPLICATION_JSON)
                            .wait();
                    })
                    .await
                    .map_err(|error| anyhow::anyhow!("declaring {key}: {error}"))?,
            );
        }
        {
            let replies = replies.clone();
            let key = keys.query(Query::Config);
            queryables.push(
                session
                    .declare_queryable(key.clone())
                    .callback(move |query| {
                        let _ = query
                            .reply(query.key_expr().clone(), replies.config.clone())
                            .encoding(Encoding::APPLICATION_JSON)
                            .wait();
                    })
                    .await
                    .map_err(|error| anyhow::anyhow!("declaring {key}: {error}"))?,
            );
        }
        {
            let hub = hub.clone();
            let clock = clock.clone();
            let key = keys.query(Query::Command);
            queryables.push(
                session
                    .declare_queryable(key.clone())
                    .callback(move |query| {
                        let payload = query
                            .payload()
                            .map(|payload| payload.to_bytes().into_owned())
                            .unwrap_or_default();
                        let rx_us = clock.monotonic_us();
                        match asha_protocol::decode::<CommandRequest>(&payload) {
                            Ok(request) => {
                                let outcome = handle_command(&hub, request.clone(), rx_us);
                                let seq =
                                    reply_seq.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                let reply = reply_to(&request, outcome, seq, clock.wall_us());
                                match asha_protocol::encode(&reply) {
                                    Ok(bytes) => {
                                        let _ = query
                                            .reply(query.key_expr().clone(), bytes)
                                            .encoding(Encoding::APPLICATION_JSON)
                                            .wait();
                                    }
                                    Err(error) => {
                                        tracing::warn!(%error, "cannot encode command reply")
                                    }
                                }
                            }
                            Err(error) => {
                                hub.session_counters
                                    .rejected
                                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                let _ = query.reply_err(error.to_string()).wait();
                            }
                        }
                    })
                    .await
                    .map_err(|error| anyhow::anyhow!("declaring {key}: {error}"))?,
            );
        }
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

#[cfg(test)]
mod tests;

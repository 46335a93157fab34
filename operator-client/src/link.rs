//! The Zenoh link to one robot: session, liveliness, publishers, queries and the robot's streams.
//!
//! [`Link::connect`] runs the start-up handshake: open the session, wait for the robot's liveliness
//! token, check the protocol version through `query/status`, declare this station's token, publish
//! the hello and, for a pilot, take control.
//! Each failure is a distinct [`LinkError`] with a message an operator can act on.
//! After that the session reconnects by itself; [`monitor`] turns the robot's token and status
//! freshness into the link state, and the station calls [`Link::rejoin`] when the link comes back.
//! Protocol QoS maps to Zenoh QoS in [`zenoh_qos`]; reliability is a wire marker that Zenoh 1.x only
//! exposes behind its `unstable` feature, so it is left at Zenoh's default.

pub mod monitor;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use asha_protocol::codec::{DecodeError, Message, decode, encode};
use asha_protocol::key::{Query, Stream};
use asha_protocol::operator_to_robot::{Command, CommandRequest, Heartbeat, OperatorHello, Role};
use asha_protocol::qos::{Congestion, Priority, qos};
use asha_protocol::robot_to_operator::{
    BaseState, CommandOutcome, CommandReply, Event, FingertipPressure, GraspDetections, IkStatus,
    Status,
};
use asha_protocol::{ClientId, Header, KeySpace, ProtocolVersion, RobotId, VERSION};
use tokio::sync::mpsc;
use zenoh::bytes::Encoding;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::config::{LinkSettings, ZenohMode, ZenohSettings};

/// Capacity of the channel that carries robot samples to the station.
pub const INPUT_CAPACITY: usize = 1024;

/// Why the link could not be set up or used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LinkError {
    /// The Zenoh configuration was refused.
    #[error("invalid zenoh configuration {key}: {reason}")]
    Config {
        /// Configuration key.
        key: &'static str,
        /// Zenoh's message.
        reason: String,
    },
    /// No robot answered within the timeout.
    #[error("robot {robot} not found at {endpoints} within {timeout_ms} ms{detail}")]
    RobotNotFound {
        /// The robot id.
        robot: String,
        /// The endpoints tried, comma-separated.
        endpoints: String,
        /// The timeout.
        timeout_ms: u128,
        /// Extra detail (empty or `: <zenoh error>`).
        detail: String,
    },
    /// The robot speaks another major protocol version.
    #[error("robot {robot} speaks protocol {robot_version}, this client speaks {client_version}")]
    VersionMismatch {
        /// The robot id.
        robot: String,
        /// The robot's version.
        robot_version: ProtocolVersion,
        /// Ours.
        client_version: ProtocolVersion,
    },
    /// The robot refused a command (e.g. take control).
    #[error("robot {robot} refused {command}: {reason} ({code})")]
    Refused {
        /// The robot id.
        robot: String,
        /// The command.
        command: &'static str,
        /// Machine-readable code (`not_pilot`, `busy`, …).
        code: String,
        /// The robot's reason.
        reason: String,
    },
    /// A query got no reply.
    #[error("robot {robot} did not answer query {query} within {timeout_ms} ms")]
    NoReply {
        /// The robot id.
        robot: String,
        /// The query key.
        query: String,
        /// The timeout.
        timeout_ms: u128,
    },
    /// A reply could not be decoded.
    #[error("bad reply to {query}: {source}")]
    BadReply {
        /// The query key.
        query: String,
        /// Why.
        source: DecodeError,
    },
    /// A message to send failed validation.
    #[error("cannot send: {0}")]
    Encode(#[from] asha_protocol::EncodeError),
    /// Zenoh failed.
    #[error("zenoh {operation} failed: {reason}")]
    Zenoh {
        /// What was attempted.
        operation: &'static str,
        /// Zenoh's message.
        reason: String,
    },
}

fn zenoh_error(operation: &'static str) -> impl FnOnce(zenoh::Error) -> LinkError {
    move |error| LinkError::Zenoh {
        operation,
        reason: error.to_string(),
    }
}

/// What the link needs to know.
#[derive(Debug, Clone)]
pub struct LinkOptions {
    /// The robot.
    pub robot: RobotId,
    /// This station.
    pub client: ClientId,
    /// Pilot or observer.
    pub role: Role,
    /// Zenoh session settings.
    pub zenoh: ZenohSettings,
    /// Timing.
    pub timing: LinkSettings,
    /// Software name and version for the hello.
    pub software: String,
}

/// A sample from the robot, with the station time it arrived.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub enum RobotInput {
    /// Status.
    Status(Box<Status>, u64),
    /// Fingertip pressure.
    Pressure(FingertipPressure, u64),
    /// IK status.
    Ik(IkStatus, u64),
    /// Base state.
    Base(BaseState, u64),
    /// Grasps the robot detected (`robot/grasp`).
    Grasp(Box<GraspDetections>, u64),
    /// An event.
    Event(Event, u64),
    /// The robot's liveliness token appeared (`true`) or went away.
    ServerAlive(bool),
    /// A robot sample that failed to decode.
    Undecodable {
        /// The stream.
        stream: Stream,
        /// Why.
        reason: String,
    },
}

/// The protocol QoS of `stream` as Zenoh `(congestion control, priority, express)`.
pub fn zenoh_qos(stream: Stream) -> (CongestionControl, zenoh::qos::Priority, bool) {
    use zenoh::qos::Priority as Z;
    let qos = qos(stream);
    let congestion = match qos.congestion {
        Congestion::Block => CongestionControl::Block,
        _ => CongestionControl::Drop,
    };
    let priority = match qos.priority {
        Priority::RealTime => Z::RealTime,
        Priority::InteractiveHigh => Z::InteractiveHigh,
        Priority::InteractiveLow => Z::InteractiveLow,
        Priority::DataHigh => Z::DataHigh,
        Priority::Data => Z::Data,
        Priority::DataLow => Z::DataLow,
        _ => Z::Background,
    };
    (congestion, priority, qos.express)
}

/// Station clock, µs since the Unix epoch.
pub fn now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|elapsed| elapsed.as_micros() as u64)
        .unwrap_or(0)
}

/// Builds the Zenoh configuration.
pub fn zenoh_config(settings: &ZenohSettings) -> Result<zenoh::Config, LinkError> {
    let mut config = zenoh::Config::default();
    let mut set = |key: &'static str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|error| LinkError::Config {
                key,
                reason: error.to_string(),
            })
    };
    let json = |values: &[String]| serde_json::to_string(values).unwrap_or_else(|_| "[]".into());
    let mode = match settings.mode {
        ZenohMode::Peer => "peer",
        ZenohMode::Client => "client",
    };
    set("mode", format!("{mode:?}"))?;
    set("connect/endpoints", json(&settings.connect))?;
    set("listen/endpoints", json(&settings.listen))?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    // Reconnect quickly after the robot restarts.
    set(
        "connect/retry",
        "{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2.0 }".into(),
    )?;
    if let Some(credentials) = &settings.credentials {
        set("transport/auth/usrpwd/user", json_string(&credentials.user))?;
        set(
            "transport/auth/usrpwd/password",
            json_string(&credentials.password),
        )?;
    }
    if let Some(tls) = &settings.tls {
        let path = |path: &std::path::Path| json_string(&path.to_string_lossy());
        set(
            "transport/link/tls/root_ca_certificate",
            path(&tls.root_ca_certificate),
        )?;
        if let Some((cert, key)) = &tls.client {
            set("transport/link/tls/enable_mtls", "true".into())?;
            set("transport/link/tls/connect_certificate", path(cert))?;
            set("transport/link/tls/connect_private_key", path(key))?;
        }
    }
    Ok(config)
}

fn json_string(text: &str) -> String {
    serde_json::Value::String(text.to_owned()).to_string()
}

/// An open link to one robot.
pub struct Link {
    session: zenoh::Session,
    options: LinkOptions,
    keys: KeySpace,
    publishers: BTreeMap<Stream, Publisher<'static>>,
    seqs: BTreeMap<Stream, u64>,
    request_id: AtomicU64,
    _token: LivelinessToken,
    _subscribers: Vec<Subscriber<()>>,
    input: Option<mpsc::Receiver<RobotInput>>,
    dropped_inputs: Arc<AtomicU64>,
}

/// Called with every `robot/audio` payload, on Zenoh's thread.
#[cfg(feature = "media")]
pub type RobotAudioHandler = Box<dyn Fn(&[u8]) + Send + Sync>;

/// The station's audio streams on the link (dropping it undeclares them).
#[cfg(feature = "media")]
pub struct AudioLink {
    publisher: Publisher<'static>,
    client: Vec<u8>,
    _subscriber: Subscriber<()>,
}

#[cfg(feature = "media")]
impl AudioLink {
    /// Publishes one encoded audio packet on `operator/audio` (from any thread; never awaits).
    pub fn publish(&self, bytes: Vec<u8>) -> Result<(), LinkError> {
        use zenoh::Wait as _;
        self.publisher
            .put(bytes)
            .attachment(self.client.clone())
            .wait()
            .map_err(zenoh_error("publish"))
    }
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link")
            .field("robot", &self.keys.robot())
            .field("client", &self.options.client)
            .finish_non_exhaustive()
    }
}

impl Link {
    /// Runs the start-up handshake (see the module docs) and returns the open link.
    pub async fn connect(options: LinkOptions) -> Result<Link, LinkError> {
        let keys = KeySpace::new(options.robot.clone());
        let deadline = Instant::now() + options.timing.connect_timeout;
        let not_found = |detail: String| LinkError::RobotNotFound {
            robot: options.robot.as_str().to_owned(),
            endpoints: options.zenoh.connect.join(", "),
            timeout_ms: options.timing.connect_timeout.as_millis(),
            detail,
        };
        let config = zenoh_config(&options.zenoh)?;
        let session = match zenoh::open(config).await {
            Ok(session) => session,
            Err(error) if options.zenoh.mode == ZenohMode::Client => {
                return Err(not_found(format!(": {error}")));
            }
            Err(error) => return Err(zenoh_error("open")(error)),
        };

        let (input_tx, input_rx) = mpsc::channel(INPUT_CAPACITY);
        let dropped_inputs = Arc::new(AtomicU64::new(0));
        let (alive_tx, mut alive_rx) = mpsc::unbounded_channel::<bool>();
        let alive_key = keys.server_alive();
        let forward = Forwarder {
            tx: input_tx.clone(),
            dropped: dropped_inputs.clone(),
        };
        let alive_forward = forward.clone();
        let alive_subscriber = session
            .liveliness()
            .declare_subscriber(&alive_key)
            .history(true)
            .callback(move |sample| {
                let alive = sample.kind() == SampleKind::Put;
                let _ = alive_tx.send(alive);
                alive_forward.send(RobotInput::ServerAlive(alive));
            })
            .await
            .map_err(zenoh_error("liveliness subscribe"))?;

        // Wait for the robot's token, asking directly as well in case the subscription is late.
        let mut found = false;
        while !found {
            let now = Instant::now();
            if now >= deadline {
                let _ = session.close().await;
                return Err(not_found(String::new()));
            }
            let wait = (deadline - now).min(Duration::from_millis(200));
            tokio::select! {
                alive = alive_rx.recv() => found = alive == Some(true),
                _ = tokio::time::sleep(wait) => {
                    found = liveliness_present(&session, &alive_key, Duration::from_millis(200)).await;
                }
            }
        }

        let status = query_status(&session, &keys, &options, deadline).await?;
        tracing::info!(
            robot = options.robot.as_str(),
            mode = ?status.mode,
            version = %status.header.version,
            "robot found"
        );

        let token = session
            .liveliness()
            .declare_token(keys.operator_alive(&options.client))
            .await
            .map_err(zenoh_error("liveliness token"))?;

        let mut publishers = BTreeMap::new();
        for stream in [
            Stream::Trackers,
            Stream::Hmd,
            Stream::Gloves,
            Stream::Pedals,
            Stream::Face,
            Stream::Hello,
            Stream::Heartbeat,
            Stream::Calibration,
            Stream::Command,
        ] {
            let (congestion, priority, express) = zenoh_qos(stream);
            let publisher = session
                .declare_publisher(keys.stream(stream))
                .encoding(Encoding::APPLICATION_JSON)
                .congestion_control(congestion)
                .priority(priority)
                .express(express)
                .await
                .map_err(zenoh_error("declare publisher"))?;
            publishers.insert(stream, publisher);
        }

        let mut subscribers = vec![alive_subscriber];
        for stream in [
            Stream::Status,
            Stream::Pressure,
            Stream::Ik,
            Stream::Base,
            Stream::Events,
            Stream::Grasp,
        ] {
            let forward = forward.clone();
            let subscriber = session
                .declare_subscriber(keys.stream(stream))
                .callback(move |sample| {
                    let rx_us = now_us();
                    let bytes = sample.payload().to_bytes();
                    forward.send(decode_robot(stream, &bytes, rx_us));
                })
                .await
                .map_err(zenoh_error("declare subscriber"))?;
            subscribers.push(subscriber);
        }

        let mut link = Link {
            session,
            options,
            keys,
            publishers,
            seqs: BTreeMap::new(),
            request_id: AtomicU64::new(1),
            _token: token,
            _subscribers: subscribers,
            input: Some(input_rx),
            dropped_inputs,
        };
        link.rejoin().await?;
        Ok(link)
    }

    /// Subscribes to `robot/video/<camera>`; `on_frame` gets each sample's bytes (and must not
    /// block: it runs on Zenoh's thread).
    pub async fn subscribe_video(
        &mut self,
        camera: &str,
        on_frame: impl Fn(Vec<u8>) + Send + Sync + 'static,
    ) -> Result<(), LinkError> {
        let key = self.keys.video(camera).map_err(|error| LinkError::Config {
            key: "video.cameras",
            reason: error.to_string(),
        })?;
        let subscriber = self
            .session
            .declare_subscriber(key)
            .callback(move |sample| on_frame(sample.payload().to_bytes().into_owned()))
            .await
            .map_err(zenoh_error("declare subscriber"))?;
        self._subscribers.push(subscriber);
        Ok(())
    }

    /// Publishes the hello and, for a pilot, takes control: after connect and after every recovery.
    pub async fn rejoin(&mut self) -> Result<(), LinkError> {
        let hello = OperatorHello {
            header: self.next_header(Stream::Hello),
            client_id: self.options.client.as_str().to_owned(),
            role: self.options.role,
            software: self.options.software.chars().take(128).collect(),
        };
        self.publish(&hello).await?;
        if self.options.role == Role::Pilot {
            self.command(Command::TakeControl, "take_control").await?;
        }
        Ok(())
    }

    /// Takes the robot's sample receiver (once); later calls return `None`.
    pub fn take_input(&mut self) -> Option<mpsc::Receiver<RobotInput>> {
        self.input.take()
    }

    /// Robot samples dropped because the station fell behind.
    pub fn dropped_inputs(&self) -> u64 {
        self.dropped_inputs.load(Ordering::Relaxed)
    }

    /// The robot's key space.
    pub fn keys(&self) -> &KeySpace {
        &self.keys
    }

    /// This station's client id.
    pub fn client(&self) -> &ClientId {
        &self.options.client
    }

    /// The next header of `stream` (per-stream sequence numbers, station clock).
    pub fn next_header(&mut self, stream: Stream) -> Header {
        let seq = self.seqs.entry(stream).or_insert(0);
        let header = Header::new(*seq, now_us());
        *seq += 1;
        header
    }

    /// The next sequence number of `stream`.
    pub fn next_seq(&mut self, stream: Stream) -> u64 {
        let seq = self.seqs.entry(stream).or_insert(0);
        let value = *seq;
        *seq += 1;
        value
    }

    /// Validates, encodes and publishes `message` on its stream.
    pub async fn publish<M: Message>(&self, message: &M) -> Result<(), LinkError> {
        let bytes = encode(message)?;
        let publisher = self
            .publishers
            .get(&M::STREAM)
            .ok_or_else(|| LinkError::Zenoh {
                operation: "publish",
                reason: format!("no publisher for stream {}", M::STREAM),
            })?;
        // The robot accepts operator samples only when the attachment names the pilot.
        publisher
            .put(bytes)
            .attachment(self.options.client.as_str().as_bytes().to_vec())
            .await
            .map_err(zenoh_error("publish"))
    }

    /// Opens the audio streams: a publisher on `operator/audio` (its samples carry this
    /// station's client id, like every operator sample) and a subscriber on `robot/audio` that
    /// hands every payload to `on_robot_audio` (on Zenoh's thread: it must not block).
    #[cfg(feature = "media")]
    pub async fn open_audio(
        &self,
        on_robot_audio: RobotAudioHandler,
    ) -> Result<AudioLink, LinkError> {
        let (congestion, priority, express) = zenoh_qos(Stream::OperatorAudio);
        let publisher = self
            .session
            .declare_publisher(self.keys.stream(Stream::OperatorAudio))
            .encoding(Encoding::APPLICATION_OCTET_STREAM)
            .congestion_control(congestion)
            .priority(priority)
            .express(express)
            .await
            .map_err(zenoh_error("declare publisher"))?;
        let subscriber = self
            .session
            .declare_subscriber(self.keys.stream(Stream::RobotAudio))
            .callback(move |sample| on_robot_audio(&sample.payload().to_bytes()))
            .await
            .map_err(zenoh_error("declare subscriber"))?;
        Ok(AudioLink {
            publisher,
            client: self.options.client.as_str().as_bytes().to_vec(),
            _subscriber: subscriber,
        })
    }

    /// Sends a heartbeat stamped now; returns its sequence number and stamp.
    pub async fn heartbeat(&mut self) -> Result<Header, LinkError> {
        let header = self.next_header(Stream::Heartbeat);
        let heartbeat = Heartbeat {
            header,
            client_id: self.options.client.as_str().to_owned(),
        };
        self.publish(&heartbeat).await?;
        Ok(header)
    }

    /// Sends `command` through `query/command`; `Accepted` is `Ok`, `Rejected` is [`LinkError::Refused`].
    pub async fn command(&self, command: Command, name: &'static str) -> Result<(), LinkError> {
        let request = CommandRequest {
            header: Header::new(self.request_id.load(Ordering::Relaxed), now_us()),
            client_id: self.options.client.as_str().to_owned(),
            request_id: self.request_id.fetch_add(1, Ordering::Relaxed),
            command,
        };
        let query = self.keys.query(Query::Command);
        let payload = encode(&request)?;
        let timeout = self.options.timing.connect_timeout;
        let reply = get_once(
            &self.session,
            &query,
            Some((payload, &self.options.client)),
            timeout,
        )
        .await?
        .ok_or_else(|| LinkError::NoReply {
            robot: self.keys.robot().as_str().to_owned(),
            query: query.clone(),
            timeout_ms: timeout.as_millis(),
        })?;
        let reply: CommandReply =
            decode(&reply).map_err(|source| self.version_or_bad(&query, source))?;
        match reply.outcome {
            CommandOutcome::Accepted => Ok(()),
            CommandOutcome::Rejected { code, reason } => Err(LinkError::Refused {
                robot: self.keys.robot().as_str().to_owned(),
                command: name,
                code,
                reason,
            }),
            _ => Err(LinkError::Refused {
                robot: self.keys.robot().as_str().to_owned(),
                command: name,
                code: "unknown".into(),
                reason: "the robot replied with an unknown outcome".into(),
            }),
        }
    }

    fn version_or_bad(&self, query: &str, source: DecodeError) -> LinkError {
        version_or_bad(self.keys.robot().as_str(), query, source)
    }

    /// Closes the session (the robot sees this station's token go).
    pub async fn close(self) {
        let _ = self.session.close().await;
    }
}

fn version_or_bad(robot: &str, query: &str, source: DecodeError) -> LinkError {
    match source {
        DecodeError::UnsupportedVersion { got } => LinkError::VersionMismatch {
            robot: robot.to_owned(),
            robot_version: got,
            client_version: VERSION,
        },
        source => LinkError::BadReply {
            query: query.to_owned(),
            source,
        },
    }
}

/// Queries the status until the deadline (the queryable may be declared a little after the token).
async fn query_status(
    session: &zenoh::Session,
    keys: &KeySpace,
    options: &LinkOptions,
    deadline: Instant,
) -> Result<Status, LinkError> {
    let query = keys.query(Query::Status);
    loop {
        let remaining = deadline.saturating_duration_since(Instant::now());
        let attempt = remaining.clamp(Duration::from_millis(50), Duration::from_millis(500));
        // An empty reply (a robot before its first status, older than the error reply it
        // sends now) is asked again like no reply.
        if let Some(bytes) = get_once(session, &query, None, attempt).await?
            && !bytes.is_empty()
        {
            let status: Status = decode(&bytes)
                .map_err(|source| version_or_bad(options.robot.as_str(), &query, source))?;
            return Ok(status);
        }
        if Instant::now() >= deadline {
            let _ = session.close().await;
            return Err(LinkError::NoReply {
                robot: options.robot.as_str().to_owned(),
                query,
                timeout_ms: options.timing.connect_timeout.as_millis(),
            });
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// One `get`; returns the first successful reply's payload.
async fn get_once(
    session: &zenoh::Session,
    key: &str,
    payload: Option<(Vec<u8>, &ClientId)>,
    timeout: Duration,
) -> Result<Option<Vec<u8>>, LinkError> {
    let mut builder = session.get(key).timeout(timeout);
    if let Some((payload, client)) = payload {
        // The robot takes a command's authority from the attachment, which must name the
        // request's client id (docs/security.md).
        builder = builder
            .payload(payload)
            .encoding(Encoding::APPLICATION_JSON)
            .attachment(client.as_str().as_bytes().to_vec());
    }
    let replies = builder.await.map_err(zenoh_error("query"))?;
    let wait = tokio::time::timeout(timeout + Duration::from_millis(100), async {
        while let Ok(reply) = replies.recv_async().await {
            match reply.result() {
                Ok(sample) => return Some(sample.payload().to_bytes().into_owned()),
                Err(error) => {
                    tracing::warn!(key, error = %String::from_utf8_lossy(&error.payload().to_bytes()), "error reply");
                }
            }
        }
        None
    });
    Ok(wait.await.ok().flatten())
}

async fn liveliness_present(session: &zenoh::Session, key: &str, timeout: Duration) -> bool {
    let Ok(replies) = session.liveliness().get(key).timeout(timeout).await else {
        return false;
    };
    let wait = tokio::time::timeout(timeout + Duration::from_millis(100), async {
        while let Ok(reply) = replies.recv_async().await {
            if reply.result().is_ok() {
                return true;
            }
        }
        false
    });
    wait.await.unwrap_or(false)
}

#[derive(Clone)]
struct Forwarder {
    tx: mpsc::Sender<RobotInput>,
    dropped: Arc<AtomicU64>,
}

impl Forwarder {
    fn send(&self, input: RobotInput) {
        if self.tx.try_send(input).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Decodes one robot sample of `stream` (pure).
pub fn decode_robot(stream: Stream, bytes: &[u8], rx_us: u64) -> RobotInput {
    fn or_error<M: Message>(
        stream: Stream,
        bytes: &[u8],
        wrap: impl FnOnce(M) -> RobotInput,
    ) -> RobotInput {
        match decode::<M>(bytes) {
            Ok(message) => wrap(message),
            Err(error) => RobotInput::Undecodable {
                stream,
                reason: error.to_string(),
            },
        }
    }
    match stream {
        Stream::Status => or_error(stream, bytes, |status: Status| {
            RobotInput::Status(Box::new(status), rx_us)
        }),
        Stream::Pressure => or_error(stream, bytes, |pressure| {
            RobotInput::Pressure(pressure, rx_us)
        }),
        Stream::Ik => or_error(stream, bytes, |ik| RobotInput::Ik(ik, rx_us)),
        Stream::Base => or_error(stream, bytes, |base| RobotInput::Base(base, rx_us)),
        Stream::Grasp => or_error(stream, bytes, |grasp: GraspDetections| {
            RobotInput::Grasp(Box::new(grasp), rx_us)
        }),
        Stream::Events => or_error(stream, bytes, |event| RobotInput::Event(event, rx_us)),
        other => RobotInput::Undecodable {
            stream: other,
            reason: "not a robot stream this client reads".into(),
        },
    }
}

#[cfg(test)]
mod tests;

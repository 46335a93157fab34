//! A small fake robot: a zenoh peer on 127.0.0.1 with the server's liveliness token, status and
//! pressure publishers, a command queryable that accepts or refuses, and counters of what arrived.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use asha_operator::link::now_us;
use asha_protocol::codec::{decode, encode};
use asha_protocol::key::{Query, Stream};
use asha_protocol::operator_to_robot::{
    Calibration, Command, CommandRequest, Heartbeat, OperatorHello, TrackerFrame,
};
use asha_protocol::robot_to_operator::{
    CommandOutcome, CommandReply, FingertipPressure, HeartbeatEcho, PressurePad, RobotMode, Status,
};
use asha_protocol::{Header, KeySpace, RobotId};
use zenoh::Wait;

/// A port nothing listens on right now.
pub(crate) fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A UDP port nothing listens on right now.
pub(crate) fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// How the fake behaves.
#[derive(Debug, Clone)]
pub(crate) struct Behaviour {
    /// Refuse take_control with this `(code, reason)`.
    pub(crate) refuse_control: Option<(String, String)>,
    /// Major protocol version in the status.
    pub(crate) major: u16,
    /// Pressure on every left pad, grams.
    pub(crate) left_grams: f64,
}

impl Default for Behaviour {
    fn default() -> Self {
        Self {
            refuse_control: None,
            major: asha_protocol::VERSION.major,
            left_grams: 800.0,
        }
    }
}

/// What the fake saw.
#[derive(Debug, Default)]
pub(crate) struct Seen {
    pub(crate) trackers: Vec<TrackerFrame>,
    pub(crate) samples: BTreeMap<String, u64>,
    pub(crate) undecodable: u64,
    pub(crate) hellos: Vec<OperatorHello>,
    pub(crate) heartbeats: BTreeMap<String, (Heartbeat, u64)>,
    pub(crate) commands: Vec<Command>,
    pub(crate) calibrations: Vec<Calibration>,
    pub(crate) pilot: Option<String>,
    pub(crate) operators_alive: BTreeMap<String, bool>,
}

pub(crate) struct FakeRobot {
    pub(crate) session: zenoh::Session,
    pub(crate) seen: Arc<Mutex<Seen>>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
    _token: zenoh::liveliness::LivelinessToken,
    _queryables: Vec<zenoh::query::Queryable<()>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn status(robot: &str, major: u16, seq: u64, seen: &Seen) -> Status {
    let mut status = Status {
        header: Header::new(seq, now_us()),
        robot_id: robot.to_owned(),
        mode: if seen.pilot.is_some() {
            RobotMode::Teleop
        } else {
            RobotMode::Idle
        },
        pilot: seen.pilot.clone(),
        watchdogs: vec![],
        faults: vec![],
        buses: vec![],
        latency: vec![],
        echoes: seen
            .heartbeats
            .values()
            .map(|(heartbeat, rx_us)| HeartbeatEcho {
                client_id: heartbeat.client_id.clone(),
                client_seq: heartbeat.header.seq,
                client_stamp_us: heartbeat.header.stamp_us,
                robot_rx_us: *rx_us,
            })
            .collect(),
        recording: false,
        cameras: Vec::new(),
        recorder: None,
        security: Default::default(),
        control: None,
        audio: None,
    };
    status.header.version.major = major;
    status
}

impl FakeRobot {
    /// Starts a fake robot `robot` listening on `tcp/127.0.0.1:<port>`.
    pub(crate) async fn start(robot: &str, port: u16, behaviour: Behaviour) -> FakeRobot {
        let mut config = zenoh::Config::default();
        config.insert_json5("mode", r#""peer""#).unwrap();
        config
            .insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        config
            .insert_json5("scouting/gossip/enabled", "false")
            .unwrap();
        config
            .insert_json5("listen/endpoints", &format!(r#"["tcp/127.0.0.1:{port}"]"#))
            .unwrap();
        config.insert_json5("connect/endpoints", "[]").unwrap();
        let session = zenoh::open(config).await.unwrap();
        let keys = KeySpace::new(RobotId::new(robot).unwrap());
        let seen = Arc::new(Mutex::new(Seen::default()));

        let mut subscribers = Vec::new();
        let sink = seen.clone();
        let operator_prefix = format!(
            "{}/",
            keys.stream(Stream::Trackers).rsplit_once('/').unwrap().0
        );
        subscribers.push(
            session
                .declare_subscriber(keys.all_operator_streams())
                .callback(move |sample| {
                    let key = sample.key_expr().as_str().to_owned();
                    let name = key
                        .strip_prefix(&operator_prefix)
                        .unwrap_or(&key)
                        .to_owned();
                    let bytes = sample.payload().to_bytes();
                    let mut seen = sink.lock().unwrap();
                    *seen.samples.entry(name.clone()).or_default() += 1;
                    match name.as_str() {
                        "trackers" => match decode::<TrackerFrame>(&bytes) {
                            Ok(frame) => seen.trackers.push(frame),
                            Err(_) => seen.undecodable += 1,
                        },
                        "hello" => match decode::<OperatorHello>(&bytes) {
                            Ok(hello) => seen.hellos.push(hello),
                            Err(_) => seen.undecodable += 1,
                        },
                        "heartbeat" => match decode::<Heartbeat>(&bytes) {
                            Ok(heartbeat) => {
                                let id = heartbeat.client_id.clone();
                                seen.heartbeats.insert(id, (heartbeat, now_us()));
                            }
                            Err(_) => seen.undecodable += 1,
                        },
                        "calibration" => match decode::<Calibration>(&bytes) {
                            Ok(calibration) => seen.calibrations.push(calibration),
                            Err(_) => seen.undecodable += 1,
                        },
                        _ => {}
                    }
                })
                .await
                .unwrap(),
        );
        let sink = seen.clone();
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber(keys.all_operators_alive())
                .history(true)
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    let id = key.rsplit('/').next().unwrap_or(key).to_owned();
                    let alive = sample.kind() == zenoh::sample::SampleKind::Put;
                    sink.lock().unwrap().operators_alive.insert(id, alive);
                })
                .await
                .unwrap(),
        );

        let mut queryables = Vec::new();
        let state = seen.clone();
        let robot_id = robot.to_owned();
        let major = behaviour.major;
        queryables.push(
            session
                .declare_queryable(keys.query(Query::Status))
                .callback(move |query| {
                    let status = status(&robot_id, major, 0, &state.lock().unwrap());
                    let bytes = encode(&status).unwrap();
                    let _ = query.reply(query.key_expr().clone(), bytes).wait();
                })
                .await
                .unwrap(),
        );
        let state = seen.clone();
        let refuse = behaviour.refuse_control.clone();
        queryables.push(
            session
                .declare_queryable(keys.query(Query::Command))
                .callback(move |query| {
                    let Some(payload) = query.payload() else {
                        return;
                    };
                    let Ok(request) = decode::<CommandRequest>(&payload.to_bytes()) else {
                        return;
                    };
                    let mut seen = state.lock().unwrap();
                    seen.commands.push(request.command.clone());
                    let outcome = match (&request.command, &refuse) {
                        (Command::TakeControl, Some((code, reason))) => CommandOutcome::Rejected {
                            code: code.clone(),
                            reason: reason.clone(),
                        },
                        (Command::TakeControl, None) => {
                            seen.pilot = Some(request.client_id.clone());
                            CommandOutcome::Accepted
                        }
                        (Command::ReleaseControl, _) => {
                            seen.pilot = None;
                            CommandOutcome::Accepted
                        }
                        _ => CommandOutcome::Accepted,
                    };
                    let reply = CommandReply {
                        header: Header::new(request.request_id, now_us()),
                        client_id: request.client_id,
                        request_id: request.request_id,
                        outcome,
                    };
                    let _ = query
                        .reply(query.key_expr().clone(), encode(&reply).unwrap())
                        .wait();
                })
                .await
                .unwrap(),
        );

        let mut tasks = Vec::new();
        let status_publisher = session
            .declare_publisher(keys.stream(Stream::Status))
            .await
            .unwrap();
        let state = seen.clone();
        let robot_id = robot.to_owned();
        tasks.push(tokio::spawn(async move {
            let mut interval = tokio::time::interval(Duration::from_millis(100));
            for seq in 0.. {
                interval.tick().await;
                let status = status(&robot_id, major, seq, &state.lock().unwrap());
                let _ = status_publisher.put(encode(&status).unwrap()).await;
            }
        }));
        let pressure_publisher = session
            .declare_publisher(keys.stream(Stream::Pressure))
            .await
            .unwrap();
        let left_grams = behaviour.left_grams;
        tasks.push(tokio::spawn(async move {
            let mut interval = tokio::time::interval(Duration::from_millis(10));
            for seq in 0.. {
                interval.tick().await;
                let pressure = FingertipPressure {
                    header: Header::new(seq, now_us()),
                    left: [PressurePad {
                        grams: left_grams,
                        raw: 500,
                    }; 5],
                    right: [PressurePad { grams: 0.0, raw: 0 }; 5],
                };
                let _ = pressure_publisher.put(encode(&pressure).unwrap()).await;
            }
        }));
        let token = session
            .liveliness()
            .declare_token(keys.server_alive())
            .await
            .unwrap();
        FakeRobot {
            session,
            seen,
            tasks,
            _token: token,
            _queryables: queryables,
            _subscribers: subscribers,
        }
    }

    /// Stops the fake robot as a crash would look from outside: the session closes.
    pub(crate) async fn stop(self) {
        for task in &self.tasks {
            task.abort();
        }
        let _ = self.session.close().await;
    }

    pub(crate) fn seen<R>(&self, read: impl FnOnce(&Seen) -> R) -> R {
        read(&self.seen.lock().unwrap())
    }

    /// Waits until `condition` holds on what the fake saw, at most `timeout`.
    pub(crate) async fn wait_for(
        &self,
        timeout: Duration,
        condition: impl Fn(&Seen) -> bool,
    ) -> bool {
        let deadline = tokio::time::Instant::now() + timeout;
        while tokio::time::Instant::now() < deadline {
            if self.seen(&condition) {
                return true;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        self.seen(&condition)
    }
}

/// The default operator config text pointing at `port`, with short timeouts and no TUI.
pub(crate) fn operator_toml(robot: &str, port: u16) -> String {
    asha_operator::config::DEFAULT_TOML
        .replacen(r#"id = "asha-1""#, &format!(r#"id = "{robot}""#), 1)
        .replacen("tcp/127.0.0.1:7447", &format!("tcp/127.0.0.1:{port}"), 1)
        .replacen("connect_timeout_ms = 3000", "connect_timeout_ms = 2000", 1)
        .replacen("enabled = true", "enabled = false", 1)
}

/// Resolves an operator config from text.
pub(crate) fn operator_config(
    text: &str,
    overrides: &asha_operator::config::Overrides,
) -> asha_operator::config::OperatorConfig {
    let path = std::path::Path::new("/tmp/asha-operator-test.toml");
    asha_operator::config::RawConfig::parse(text, path)
        .unwrap()
        .resolve(path, overrides, None)
        .unwrap()
}

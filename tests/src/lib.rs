//! Test support for the end-to-end tests: locating the built binaries, free loopback ports,
//! spawning processes that die with the test, and a Zenoh client speaking the protocol.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use asha_protocol::operator_to_robot::{Command as RobotCommand, CommandRequest};
use asha_protocol::robot_to_operator::CommandReply;
use asha_protocol::{ClientId, Header, KeySpace, Message, RobotId, Stream, key::Query};
use zenoh::Wait as _;

/// The robot id of the built-in demo robot.
pub const DEMO_ROBOT: &str = "asha-1";

/// Path of a workspace binary built by `cargo build --workspace --bins`.
pub fn binary(name: &str) -> PathBuf {
    let mut dir = std::env::current_exe().expect("test executable path");
    dir.pop();
    if dir.ends_with("deps") {
        dir.pop();
    }
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is missing: run `cargo build --workspace --bins` first",
        path.display()
    );
    path
}

/// A free TCP port on 127.0.0.1, as a Zenoh endpoint.
pub fn free_endpoint() -> String {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("binding 127.0.0.1:0");
    format!(
        "tcp/127.0.0.1:{}",
        listener.local_addr().expect("local address").port()
    )
}

/// Spawns `asha-server demo --no-operator --no-media` on a free loopback endpoint (stops by
/// itself after `duration_s`); returns the process and the endpoint. The camera is left out so
/// the control-path tests' timing has the machine's cores to itself (`tests/it/video.rs` starts
/// the demo with its camera).
pub fn start_demo_robot(duration_s: u32) -> (Proc, String) {
    start_demo_robot_with(duration_s, &["--no-media"])
}

/// [`start_demo_robot`] with extra arguments instead of `--no-media`.
pub fn start_demo_robot_with(duration_s: u32, extra: &[&str]) -> (Proc, String) {
    let endpoint = free_endpoint();
    let duration = duration_s.to_string();
    let mut args = vec![
        "demo",
        "--no-operator",
        "--listen",
        &endpoint,
        "--duration-s",
        &duration,
    ];
    args.extend_from_slice(extra);
    let robot = Proc::spawn("asha-server", &args);
    (robot, endpoint)
}

/// A child process killed when dropped.
pub struct Proc {
    /// The child.
    pub child: Child,
    /// Where its standard output and standard error go.
    pub log: PathBuf,
}

static SPAWNED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

impl Proc {
    /// Spawns `binary args…` with stdout and stderr captured to a file in the temp dir, and
    /// `RUST_LOG=info,zenoh=warn`.
    pub fn spawn(name: &str, args: &[&str]) -> Proc {
        Proc::spawn_inner(name, args, &[("RUST_LOG", "info,zenoh=warn")], false, None)
    }

    /// Spawns `binary args…` as a user would, in `dir` (or here): without `RUST_LOG`, so the
    /// binary's own default log filter applies, and with its output piped to a file.
    pub fn spawn_as_user(name: &str, args: &[&str], dir: Option<&std::path::Path>) -> Proc {
        Proc::spawn_inner(name, args, &[], true, dir)
    }

    fn spawn_inner(
        name: &str,
        args: &[&str],
        env: &[(&str, &str)],
        no_rust_log: bool,
        dir: Option<&std::path::Path>,
    ) -> Proc {
        let index = SPAWNED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let log =
            std::env::temp_dir().join(format!("asha-it-{name}-{}-{index}.log", std::process::id()));
        let file = std::fs::File::create(&log).expect("log file");
        let mut command = Command::new(binary(name));
        command.args(args);
        if no_rust_log {
            command.env_remove("RUST_LOG");
        }
        if let Some(dir) = dir {
            command.current_dir(dir);
        }
        let child = command
            .envs(env.iter().copied())
            .stdin(Stdio::null())
            .stdout(file.try_clone().expect("log file"))
            .stderr(file)
            .spawn()
            .expect("spawning the binary");
        Proc { child, log }
    }

    /// Everything the process wrote so far (standard output and standard error, interleaved).
    pub fn output(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits up to `timeout` for a line of output containing `needle` and returns it.
    pub fn wait_for_line(&self, needle: &str, timeout: Duration) -> Option<String> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(line) = self.output().lines().find(|line| line.contains(needle)) {
                return Some(line.to_owned());
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Sends SIGKILL: the process cannot clean up (a crashed or unplugged operator station).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Sends SIGTERM and waits up to `timeout` for a clean exit; returns the exit status.
    pub fn terminate(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let _ = Command::new("kill")
            .arg("-TERM")
            .arg(self.child.id().to_string())
            .status();
        self.wait_exit(timeout)
    }

    /// Waits up to `timeout` for the process to exit by itself.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A Zenoh client of one robot.
pub struct Client {
    /// The session.
    pub session: zenoh::Session,
    /// The robot's keys.
    pub keys: KeySpace,
    /// This client's id (sent as the attachment of every operator sample).
    pub client_id: String,
    seq: u64,
    _token: Option<zenoh::liveliness::LivelinessToken>,
}

/// How a [`Client`] authenticates to a secure robot (`demo --secure`'s secrets).
#[derive(Debug, Clone, Default)]
pub struct ClientSecurity {
    /// CA certificate that verifies the robot.
    pub ca: Option<PathBuf>,
    /// Client certificate and key (mTLS).
    pub cert: Option<(PathBuf, PathBuf)>,
    /// usrpwd user and password.
    pub login: Option<(String, String)>,
}

impl ClientSecurity {
    /// Everything `demo --secure` wrote into `dir` for `role`; the login from
    /// `credentials.json`.
    pub fn from_secrets(dir: &std::path::Path, role: &str) -> anyhow::Result<ClientSecurity> {
        let credentials: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("credentials.json"))?)?;
        let field = |name: &str| {
            credentials[role][name]
                .as_str()
                .map(str::to_owned)
                .ok_or_else(|| anyhow::anyhow!("credentials.json has no {role}.{name}"))
        };
        Ok(ClientSecurity {
            ca: Some(dir.join("ca.pem")),
            cert: Some((
                dir.join(format!("{role}.pem")),
                dir.join(format!("{role}-key.pem")),
            )),
            login: Some((field("user")?, field("password")?)),
        })
    }
}

fn json_text(text: &str) -> String {
    serde_json::Value::String(text.to_owned()).to_string()
}

impl Client {
    /// Connects to `endpoint` as `client_id` and declares the liveliness token.
    pub async fn connect(endpoint: &str, client_id: &str) -> anyhow::Result<Client> {
        Client::connect_with(endpoint, client_id, None, true).await
    }

    /// Connects with TLS/mTLS and usrpwd as `security` says (a Zenoh `client`, as a secure robot
    /// wants); declares the liveliness token if `token`.
    pub async fn connect_with(
        endpoint: &str,
        client_id: &str,
        security: Option<&ClientSecurity>,
        token: bool,
    ) -> anyhow::Result<Client> {
        let mut config = zenoh::Config::default();
        let set = |config: &mut zenoh::Config, key: &str, value: &str| {
            config
                .insert_json5(key, value)
                .map_err(|error| anyhow::anyhow!("{key}: {error}"))
        };
        let mode = if security.is_some() { "client" } else { "peer" };
        set(&mut config, "mode", &json_text(mode))?;
        if let Some(security) = security {
            if let Some(ca) = &security.ca {
                set(
                    &mut config,
                    "transport/link/tls/root_ca_certificate",
                    &json_text(&ca.to_string_lossy()),
                )?;
            }
            if let Some((cert, key)) = &security.cert {
                set(&mut config, "transport/link/tls/enable_mtls", "true")?;
                set(
                    &mut config,
                    "transport/link/tls/connect_certificate",
                    &json_text(&cert.to_string_lossy()),
                )?;
                set(
                    &mut config,
                    "transport/link/tls/connect_private_key",
                    &json_text(&key.to_string_lossy()),
                )?;
            }
            if let Some((user, password)) = &security.login {
                set(&mut config, "transport/auth/usrpwd/user", &json_text(user))?;
                set(
                    &mut config,
                    "transport/auth/usrpwd/password",
                    &json_text(password),
                )?;
            }
        }
        set(
            &mut config,
            "connect/endpoints",
            &format!("[\"{endpoint}\"]"),
        )?;
        set(&mut config, "listen/endpoints", "[]")?;
        set(&mut config, "scouting/multicast/enabled", "false")?;
        set(&mut config, "scouting/gossip/enabled", "false")?;
        let session = zenoh::open(config)
            .await
            .map_err(|error| anyhow::anyhow!("open: {error}"))?;
        let keys = KeySpace::new(RobotId::new(DEMO_ROBOT)?);
        let token = if token {
            Some(
                session
                    .liveliness()
                    .declare_token(keys.operator_alive(&ClientId::new(client_id)?))
                    .await
                    .map_err(|error| anyhow::anyhow!("token: {error}"))?,
            )
        } else {
            None
        };
        Ok(Client {
            session,
            keys,
            client_id: client_id.to_owned(),
            seq: 0,
            _token: token,
        })
    }

    /// A header stamped now with the next sequence number.
    pub fn header(&mut self) -> Header {
        self.seq += 1;
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        Header::new(self.seq, stamp)
    }

    /// Publishes raw bytes on an operator stream with this client's attachment.
    pub fn put_raw(&self, stream: Stream, bytes: Vec<u8>) {
        let _ = self
            .session
            .put(self.keys.stream(stream), bytes)
            .attachment(self.client_id.clone().into_bytes())
            .wait();
    }

    /// Encodes and publishes a message on its stream.
    pub fn put<M: Message>(&self, message: &M) {
        self.put_raw(
            M::STREAM,
            asha_protocol::encode(message).expect("test messages are valid"),
        );
    }

    /// Sends a command through the command query (this client's id as the attachment) and
    /// returns the reply.
    pub async fn command(&mut self, command: RobotCommand) -> anyhow::Result<CommandReply> {
        let client = self.client_id.clone();
        self.command_as(Query::Command, Some(&client), &client, command)
            .await
    }

    /// Sends a command on `query` with `attachment` and `body_client` as the request's
    /// `client_id` (for the spoofing tests), and returns the reply.
    pub async fn command_as(
        &mut self,
        query: Query,
        attachment: Option<&str>,
        body_client: &str,
        command: RobotCommand,
    ) -> anyhow::Result<CommandReply> {
        let request = CommandRequest {
            header: self.header(),
            client_id: body_client.to_owned(),
            request_id: self.seq,
            command,
        };
        let mut get = self
            .session
            .get(self.keys.query(query))
            .payload(asha_protocol::encode(&request)?);
        if let Some(attachment) = attachment {
            get = get.attachment(attachment.as_bytes().to_vec());
        }
        let replies = get
            .timeout(Duration::from_secs(5))
            .await
            .map_err(|error| anyhow::anyhow!("get: {error}"))?;
        let reply = replies
            .recv_async()
            .await
            .map_err(|error| anyhow::anyhow!("no reply: {error}"))?;
        let sample = reply
            .result()
            .map_err(|error| anyhow::anyhow!("error reply: {error:?}"))?;
        Ok(asha_protocol::decode(&sample.payload().to_bytes())?)
    }

    /// Sends `payload` as a query on `query` and returns the first reply's payload, or the error
    /// reply's text.
    pub async fn query_raw(
        &self,
        query: Query,
        payload: Vec<u8>,
    ) -> anyhow::Result<Result<Vec<u8>, String>> {
        let replies = self
            .session
            .get(self.keys.query(query))
            .payload(payload)
            .timeout(Duration::from_secs(5))
            .await
            .map_err(|error| anyhow::anyhow!("get: {error}"))?;
        let reply = replies
            .recv_async()
            .await
            .map_err(|error| anyhow::anyhow!("no reply: {error}"))?;
        Ok(match reply.result() {
            Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
            Err(error) => Err(String::from_utf8_lossy(&error.payload().to_bytes()).into_owned()),
        })
    }

    /// Takes control, retrying while the robot does not see this client's liveliness token yet
    /// (`not_alive`) or is still starting; fails on any other refusal.
    pub async fn take_control(&mut self, timeout: Duration) -> anyhow::Result<()> {
        use asha_protocol::robot_to_operator::CommandOutcome;
        let deadline = Instant::now() + timeout;
        loop {
            match self.command(RobotCommand::TakeControl).await {
                Ok(reply) => match reply.outcome {
                    CommandOutcome::Accepted => return Ok(()),
                    CommandOutcome::Rejected { code, .. } if code == "not_alive" => {}
                    other => anyhow::bail!("take_control refused: {other:?}"),
                },
                Err(error) if Instant::now() >= deadline => return Err(error),
                Err(_) => {}
            }
            anyhow::ensure!(Instant::now() < deadline, "take_control: timed out");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Subscribes to a robot stream, decoding into a channel.
    pub async fn subscribe<M: Message + Send + 'static>(&self) -> anyhow::Result<Subscription<M>> {
        let (tx, rx) = std::sync::mpsc::channel();
        let subscriber = self
            .session
            .declare_subscriber(self.keys.stream(M::STREAM))
            .callback(move |sample| {
                if let Ok(message) = asha_protocol::decode::<M>(&sample.payload().to_bytes()) {
                    let _ = tx.send(message);
                }
            })
            .await
            .map_err(|error| anyhow::anyhow!("subscribe: {error}"))?;
        Ok(Subscription {
            rx,
            _subscriber: subscriber,
        })
    }

    /// Drops the liveliness token (the robot sees the operator leave).
    pub fn leave(&mut self) {
        self._token = None;
    }
}

/// Decoded samples of one stream.
pub struct Subscription<M> {
    rx: std::sync::mpsc::Receiver<M>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl<M> Subscription<M> {
    /// The newest sample received so far (draining older ones), waiting up to `timeout` for one.
    pub fn latest(&self, timeout: Duration) -> Option<M> {
        let mut latest = self.rx.recv_timeout(timeout).ok()?;
        while let Ok(next) = self.rx.try_recv() {
            latest = next;
        }
        Some(latest)
    }

    /// Every sample received so far and not yet taken, oldest first.
    pub fn drain(&self) -> Vec<M> {
        self.rx.try_iter().collect()
    }

    /// Waits up to `timeout` for a sample satisfying `check`.
    pub fn wait_for(&self, timeout: Duration, mut check: impl FnMut(&M) -> bool) -> Option<M> {
        let deadline = Instant::now() + timeout;
        while let Some(remaining) = deadline.checked_duration_since(Instant::now()) {
            match self.rx.recv_timeout(remaining) {
                Ok(message) if check(&message) => return Some(message),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
        None
    }
}

/// Publishes tracker frames at 100 Hz from a thread, following whatever pose is set.
pub struct TrackerStreamer {
    pose: std::sync::Arc<std::sync::Mutex<Option<asha_protocol::operator_to_robot::TrackerPose>>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TrackerStreamer {
    /// Starts streaming for `client` (chest at the origin, left wrist invalid); nothing is sent
    /// until a pose is set.
    pub fn start(client: &Client) -> TrackerStreamer {
        use asha_protocol::operator_to_robot::{TrackerFrame, TrackerPose};
        let pose = std::sync::Arc::new(std::sync::Mutex::new(None::<TrackerPose>));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let session = client.session.clone();
        let key = client.keys.stream(Stream::Trackers);
        let attachment = client.client_id.clone().into_bytes();
        let (thread_pose, thread_stop) = (pose.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let mut seq = 1_000_000u64;
            while !thread_stop.load(std::sync::atomic::Ordering::SeqCst) {
                let current = thread_pose.lock().map(|pose| *pose).unwrap_or(None);
                if let Some(right) = current {
                    seq += 1;
                    let stamp = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map(|d| d.as_micros() as u64)
                        .unwrap_or(0);
                    let identity = TrackerPose {
                        position: [0.0; 3],
                        orientation: [0.0, 0.0, 0.0, 1.0],
                        valid: true,
                    };
                    let frame = TrackerFrame {
                        header: Header::new(seq, stamp),
                        chest: identity,
                        left_wrist: TrackerPose {
                            valid: false,
                            ..identity
                        },
                        right_wrist: right,
                        left_elbow: None,
                        right_elbow: None,
                    };
                    if let Ok(bytes) = asha_protocol::encode(&frame) {
                        let _ = session
                            .put(key.clone(), bytes)
                            .attachment(attachment.clone())
                            .wait();
                    }
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        });
        TrackerStreamer {
            pose,
            stop,
            thread: Some(thread),
        }
    }

    /// Follows `pose` from now on (`None` stops sending).
    pub fn set(&self, pose: Option<asha_protocol::operator_to_robot::TrackerPose>) {
        if let Ok(mut current) = self.pose.lock() {
            *current = pose;
        }
    }
}

impl Drop for TrackerStreamer {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Runs end-to-end tests one at a time: each starts a whole robot (emulated buses pace their
/// wire time on the CPU), and timing assertions need the machine's two cores to themselves.
pub async fn serial() -> tokio::sync::MutexGuard<'static, ()> {
    SERIAL.lock().await
}

/// [`serial`] for a plain `#[test]` (not inside a runtime). Every test that runs a whole demo
/// or keeps a core busy for long takes it: a demo with its camera and a browser beside a timing
/// test starved that test's station (CI: the link-fault test saw the robot hold and soft-start
/// again and again, its trackers stale, while the dashboard's browser test ran).
pub fn serial_blocking() -> tokio::sync::MutexGuard<'static, ()> {
    SERIAL.blocking_lock()
}

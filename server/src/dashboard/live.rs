//! The live stream (`/ws`): one broadcaster serialises the latest telemetry once per tick and
//! pushes the frame into every client's bounded queue (full: the oldest frame is dropped and
//! counted), so a slow or stalled client only loses its own frames and never delays the others,
//! the telemetry thread or the robot.
//!
//! A client may ask for fewer frames with `{"rate_hz": N}` (at most the configured rate); any
//! other message is answered with an error frame and counted. The per-client loop is generic
//! over `Sink`/`Stream`, so tests drive it with channels.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use asha_protocol::robot_to_operator::{
    BaseState, Event, FingertipPressure, IkStatus, JointState, Status,
};
use axum::extract::State;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use futures_util::{Sink, SinkExt as _, Stream, StreamExt as _};
use tokio_util::sync::CancellationToken;

use super::AppState;
use super::grasps::GraspOverlay;
use super::previews::PreviewSummary;
use super::settings::DashboardSettings;

/// Largest accepted client message, bytes.
pub const MAX_CLIENT_MESSAGE: usize = 1024;
/// Events sent with each frame (the page keeps its own log, by sequence number).
const EVENTS_PER_FRAME: usize = 20;

/// One client's queue of frames to send.
pub struct ClientQueue {
    frames: std::sync::Mutex<VecDeque<Utf8Bytes>>,
    notify: tokio::sync::Notify,
    capacity: usize,
    /// Frames this client lost because it was too slow.
    pub dropped: AtomicU64,
    /// Smallest interval between two live frames to this client, µs.
    interval_us: AtomicU64,
    next_due: std::sync::Mutex<Option<Instant>>,
    closed: AtomicBool,
}

impl ClientQueue {
    fn new(capacity: usize, interval_us: u64) -> ClientQueue {
        ClientQueue {
            frames: std::sync::Mutex::new(VecDeque::with_capacity(capacity)),
            notify: tokio::sync::Notify::new(),
            capacity: capacity.max(1),
            dropped: AtomicU64::new(0),
            interval_us: AtomicU64::new(interval_us),
            next_due: std::sync::Mutex::new(None),
            closed: AtomicBool::new(false),
        }
    }

    fn queue(&self) -> std::sync::MutexGuard<'_, VecDeque<Utf8Bytes>> {
        self.frames
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Queues `frame`; when the queue is full the oldest frame goes. Returns whether one did.
    pub fn push(&self, frame: Utf8Bytes) -> bool {
        let mut frames = self.queue();
        let dropped = frames.len() >= self.capacity;
        if dropped {
            frames.pop_front();
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        frames.push_back(frame);
        drop(frames);
        self.notify.notify_one();
        dropped
    }

    /// Whether a live frame is due for this client now (and if so, when the next one is).
    fn due(&self, now: Instant) -> bool {
        let mut next_due = self
            .next_due
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if next_due.is_some_and(|due| now < due) {
            return false;
        }
        // A little slack, so a client at the full rate is not skipped by tick jitter.
        let interval = Duration::from_micros(self.interval_us.load(Ordering::Relaxed) * 9 / 10);
        *next_due = Some(now + interval);
        true
    }

    /// The next frame, waiting for one; `None` once closed.
    pub async fn next(&self) -> Option<Utf8Bytes> {
        loop {
            let notified = self.notify.notified();
            if self.closed.load(Ordering::Relaxed) {
                return None;
            }
            if let Some(frame) = self.queue().pop_front() {
                return Some(frame);
            }
            notified.await;
        }
    }

    /// Frames waiting.
    pub fn len(&self) -> usize {
        self.queue().len()
    }

    /// Whether no frame waits.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn close(&self) {
        self.closed.store(true, Ordering::Relaxed);
        self.notify.notify_one();
    }
}

/// The fan-out to every connected client.
pub struct Live {
    clients: std::sync::Mutex<Vec<Arc<ClientQueue>>>,
    capacity: usize,
    rate_hz: f64,
    /// Clients connected since start.
    pub connections: AtomicU64,
    /// Frames dropped for slow clients (all clients, including those gone).
    pub dropped: AtomicU64,
    /// Client messages that were not understood.
    pub malformed: AtomicU64,
    /// Live frames built.
    pub frames: AtomicU64,
}

impl Live {
    /// An empty fan-out with the settings' rate and queue length.
    pub fn new(settings: &DashboardSettings) -> Live {
        Live {
            clients: std::sync::Mutex::new(Vec::new()),
            capacity: settings.client_queue.max(1),
            rate_hz: settings.rate_hz.clamp(0.1, 1000.0),
            connections: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            malformed: AtomicU64::new(0),
            frames: AtomicU64::new(0),
        }
    }

    fn list(&self) -> std::sync::MutexGuard<'_, Vec<Arc<ClientQueue>>> {
        self.clients
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn full_rate_interval_us(&self) -> u64 {
        (1e6 / self.rate_hz) as u64
    }

    /// Registers a client.
    pub fn connect(&self) -> Arc<ClientQueue> {
        let queue = Arc::new(ClientQueue::new(
            self.capacity,
            self.full_rate_interval_us(),
        ));
        self.list().push(queue.clone());
        self.connections.fetch_add(1, Ordering::Relaxed);
        queue
    }

    /// Connected clients.
    pub fn clients(&self) -> usize {
        self.list().len()
    }

    /// Pushes a live frame to every client that is due one; forgets closed clients.
    pub fn fan_out(&self, frame: &Utf8Bytes) {
        let now = Instant::now();
        let mut clients = self.list();
        clients.retain(|client| !client.closed.load(Ordering::Relaxed));
        for client in clients.iter() {
            if client.due(now) && client.push(frame.clone()) {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Handles one message from a client: a rate request, or an error frame back.
    fn client_message(&self, queue: &ClientQueue, text: &str) {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct RateRequest {
            rate_hz: f64,
        }
        match serde_json::from_str::<RateRequest>(text) {
            Ok(RateRequest { rate_hz }) if rate_hz.is_finite() && rate_hz > 0.0 => {
                let rate_hz = rate_hz.min(self.rate_hz);
                queue
                    .interval_us
                    .store((1e6 / rate_hz) as u64, Ordering::Relaxed);
                let _ = queue.push(ack_frame(rate_hz));
            }
            _ => {
                self.malformed.fetch_add(1, Ordering::Relaxed);
                let _ = queue.push(error_frame(
                    "expected {\"rate_hz\": N} with N > 0 (the only message a client may send)",
                ));
            }
        }
    }
}

fn ack_frame(rate_hz: f64) -> Utf8Bytes {
    Utf8Bytes::from(serde_json::json!({ "type": "rate", "rate_hz": rate_hz }).to_string())
}

fn error_frame(message: &str) -> Utf8Bytes {
    Utf8Bytes::from(serde_json::json!({ "type": "error", "message": message }).to_string())
}

/// A connected operator station as the page shows it.
#[derive(Debug, serde::Serialize)]
struct OperatorView {
    client: String,
    alive: bool,
    pilot: bool,
    role: Option<String>,
    software: Option<String>,
}

/// The dashboard's own counters in each frame.
#[derive(Debug, serde::Serialize)]
struct DashboardView {
    clients: usize,
    rate_hz: f64,
    dropped_frames: u64,
    malformed_messages: u64,
    wrong_tokens: u64,
    rate_limited: u64,
    rejected_previews: u64,
    rejected_grasps: u64,
    dropped_events: u64,
}

/// One live frame (JSON text): the latest of each stream, the recent events and the counters.
#[derive(Debug, serde::Serialize)]
struct LiveFrame<'a> {
    r#type: &'static str,
    seq: u64,
    status: Option<&'a Status>,
    joint_state: Option<&'a JointState>,
    pressure: Option<&'a FingertipPressure>,
    ik: Option<&'a IkStatus>,
    base: Option<&'a BaseState>,
    events: Vec<&'a Event>,
    operators: Vec<OperatorView>,
    previews: Vec<PreviewSummary>,
    grasps: Vec<GraspOverlay>,
    recorder: bool,
    dashboard: DashboardView,
}

/// Builds the current frame.
pub fn build_frame(state: &AppState) -> Utf8Bytes {
    let parts = &state.parts;
    let pilot = parts.hub.pilot();
    let operators = parts
        .hub
        .operators()
        .into_iter()
        .map(|(client, info)| OperatorView {
            pilot: pilot.as_deref() == Some(client.as_str()),
            alive: info.alive,
            role: info
                .hello
                .as_ref()
                .map(|hello| crate::telemetry::wire_name(&hello.role)),
            software: info.hello.as_ref().map(|hello| hello.software.clone()),
            client,
        })
        .collect();
    let live = &state.live;
    let dashboard = DashboardView {
        clients: live.clients(),
        rate_hz: live.rate_hz,
        dropped_frames: live.dropped.load(Ordering::Relaxed),
        malformed_messages: live.malformed.load(Ordering::Relaxed),
        wrong_tokens: state.auth.wrong_tokens.load(Ordering::Relaxed),
        rate_limited: state.auth.limited.load(Ordering::Relaxed),
        rejected_previews: state.previews.rejected.load(Ordering::Relaxed),
        rejected_grasps: state.grasps.rejected.load(Ordering::Relaxed),
        dropped_events: parts.events.dropped(),
    };
    let previews = state.previews.summaries();
    let latest = parts.latest.borrow();
    let skip = latest.events.len().saturating_sub(EVENTS_PER_FRAME);
    let frame = LiveFrame {
        r#type: "live",
        seq: live.frames.fetch_add(1, Ordering::Relaxed),
        status: latest.status.as_ref(),
        joint_state: latest.joint_state.as_ref(),
        pressure: latest.pressure.as_ref(),
        ik: latest.ik.as_ref(),
        base: latest.base.as_ref(),
        events: latest.events.iter().skip(skip).collect(),
        operators,
        previews,
        grasps: state.grasps.overlays(),
        recorder: latest
            .status
            .as_ref()
            .is_some_and(|status| status.recorder.is_some()),
        dashboard,
    };
    let text = serde_json::to_string(&frame).unwrap_or_else(|error| {
        tracing::warn!(%error, "cannot serialise a live frame");
        String::from("{\"type\":\"error\",\"message\":\"cannot serialise the live frame\"}")
    });
    drop(latest);
    Utf8Bytes::from(text)
}

/// The broadcaster: one frame per tick at the configured rate while anyone is connected.
pub async fn broadcast(state: Arc<AppState>, shutdown: CancellationToken) {
    let period = Duration::from_secs_f64(1.0 / state.live.rate_hz);
    let mut ticks = tokio::time::interval(period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            () = shutdown.cancelled() => break,
            _ = ticks.tick() => {}
        }
        if state.live.clients() == 0 {
            continue;
        }
        let frame = build_frame(&state);
        state.live.fan_out(&frame);
    }
}

/// `GET /ws`: upgrades to the live stream.
pub async fn upgrade(State(state): State<Arc<AppState>>, upgrade: WebSocketUpgrade) -> Response {
    upgrade
        .max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE)
        .on_upgrade(move |socket: WebSocket| async move {
            let (sink, stream) = socket.split();
            let queue = state.live.connect();
            // A new client sees the current state at once.
            queue.push(build_frame(&state));
            serve_client(sink, stream, &state.live, queue, state.shutdown.clone()).await;
        })
}

/// Sends the queue's frames to `sink` and handles what `stream` receives, until either ends,
/// the server stops or the client goes; then the client is forgotten.
pub async fn serve_client<Tx, Rx, E>(
    mut sink: Tx,
    mut stream: Rx,
    live: &Live,
    queue: Arc<ClientQueue>,
    shutdown: CancellationToken,
) where
    Tx: Sink<Message> + Unpin,
    Rx: Stream<Item = Result<Message, E>> + Unpin,
{
    let send = async {
        while let Some(frame) = queue.next().await {
            if sink.send(Message::Text(frame)).await.is_err() {
                break;
            }
        }
    };
    let receive = async {
        while let Some(Ok(message)) = stream.next().await {
            match message {
                Message::Text(text) => live.client_message(&queue, text.as_str()),
                Message::Binary(_) => live.client_message(&queue, ""),
                Message::Close(_) => break,
                Message::Ping(_) | Message::Pong(_) => {}
            }
        }
    };
    tokio::select! {
        () = send => {}
        () = receive => {}
        () = shutdown.cancelled() => {}
    }
    queue.close();
    // A stalled client does not hold up the server's shutdown.
    let _ = tokio::time::timeout(Duration::from_secs(1), sink.close()).await;
}
